/* vtdyn: the command line (cli.md). */
#include "cli.h"
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int cmd_demo(int argc, char **argv);
/* OpenBLAS (the dense reference) would otherwise keep a spinning thread per core beside the
 * passes being timed */
void openblas_set_num_threads(int);

static void usage(FILE *f) {
    fprintf(f,
            "usage: vtdyn COMMAND [options]\n"
            "  info SCENE [--json]                        topology, joints, effects\n"
            "  accel SCENE [--state FILE] [--reference]   forward dynamics as JSON\n"
            "  bench SCENE [--calls N] [--min-time S] [--reference]\n"
            "  simulate SCENE [-o FILE] [--t-end T] [--dt H] [--integrator euler|rk4|dopri5|implicit]\n"
            "           [--rtol R] [--atol A] [--stabilization none|baumgarte] [--progress|--quiet]\n"
            "  generate KIND --n N [--joint J] [--free-base] [--seed S] [--loops K] [--flex M]\n"
            "  demo [--n N]                               a built-in 1000-body random tree: summary and timing\n"
            "common options: --threads N, --effect NAME=on|off, --help, --version\n");
}

int main(int argc, char **argv) {
    /* Idle OpenMP threads must sleep rather than spin: on shared and virtualised machines a spinning
     * waiter slows the working threads (measured here: no speedup at all with spinning waits, 1.8x
     * with passive ones). libgomp reads the policy once, at start-up, so set it and start again. */
    if (!getenv("OMP_WAIT_POLICY")) {
        setenv("OMP_WAIT_POLICY", "passive", 1);
        execv("/proc/self/exe", argv);
    }
    if (argc < 2) { usage(stderr); return EXIT_USAGE; }
    openblas_set_num_threads(1);
    vt_bind_threads(cli_default_threads());
    const char *c = argv[1];
    if (!strcmp(c, "--help") || !strcmp(c, "-h") || !strcmp(c, "help")) { usage(stdout); return 0; }
    if (!strcmp(c, "--version")) { printf("vtdyn %s\n", vt_version()); return 0; }
    if (!strcmp(c, "info")) return cmd_info(argc - 1, argv + 1);
    if (!strcmp(c, "accel")) return cmd_accel(argc - 1, argv + 1);
    if (!strcmp(c, "bench")) return cmd_bench(argc - 1, argv + 1);
    if (!strcmp(c, "generate")) return cmd_generate(argc - 1, argv + 1);
    if (!strcmp(c, "demo")) return cmd_demo(argc - 1, argv + 1);
    if (!strcmp(c, "simulate")) return cmd_simulate(argc - 1, argv + 1);
    fprintf(stderr, "vtdyn: unknown command '%s'\n", c);
    usage(stderr);
    return EXIT_USAGE;
}
