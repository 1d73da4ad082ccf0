/* vtdyn: the command line (cli.md). */
#include "cli.h"
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int cmd_demo(int argc, char **argv);
int cmd_project(int argc, char **argv);
/* OpenBLAS (the dense reference) would otherwise keep a spinning thread per core beside the
 * passes being timed */
void openblas_set_num_threads(int);

/* not under valgrind, whose client a re-exec of /proc/self/exe would leave (valgrind preloads its
 * own libraries into the client: LD_PRELOAD names them) */
static int may_exec_again(void) {
    const char *p = getenv("LD_PRELOAD");
    return !(p && strstr(p, "vgpreload"));
}

int main(int argc, char **argv) {
    /* Idle OpenMP threads must sleep rather than spin: on shared and virtualised machines a spinning
     * waiter slows the working threads (measured here: no speedup at all with spinning waits, 1.8x
     * with passive ones). libgomp reads the policy once, at start-up, so set it and start again.
     * OpenBLAS likewise: its server threads, started when the library loads, spin in sched_yield
     * for about 0.1 s, which on a 2-core machine took a core from the first 0.1 s of every command
     * (a sweep of 1024-body simulations ran at 0.71-0.85 of the batch API on two threads). The CLI
     * uses one BLAS thread anyway; with OPENBLAS_NUM_THREADS=1 none is started. */
    int again = 0;
    if (!getenv("OMP_WAIT_POLICY")) { setenv("OMP_WAIT_POLICY", "passive", 1); again = 1; }
    if (!getenv("OPENBLAS_NUM_THREADS")) { setenv("OPENBLAS_NUM_THREADS", "1", 1); again = 1; }
    if (again && may_exec_again()) execv("/proc/self/exe", argv);
    if (argc < 2) { cli_print_usage(stderr); return EXIT_USAGE; }
    openblas_set_num_threads(1);
    const char *c = argv[1];
    if (!strcmp(c, "--help") || !strcmp(c, "-h")) { cli_print_usage(stdout); return 0; }
    if (!strcmp(c, "help")) { /* help [COMMAND | --man] */
        const cli_command *k = argc > 2 ? cli_command_by_name(argv[2]) : NULL;
        if (argc > 2 && !strcmp(argv[2], "--man")) cli_print_man(stdout);
        else if (k) cli_print_help(stdout, k->id);
        else if (argc > 2) { fprintf(stderr, "vtdyn help: unknown command '%s'\n", argv[2]); cli_print_usage(stderr); return EXIT_USAGE; }
        else cli_print_usage(stdout);
        return fflush(stdout) == 0 ? 0 : EXIT_COMPUTE;
    }
    if (!strcmp(c, "--version")) { cli_print_version(stdout); return 0; }
    if (!strcmp(c, "info")) return cmd_info(argc - 1, argv + 1);
    if (!strcmp(c, "accel")) return cmd_accel(argc - 1, argv + 1);
    if (!strcmp(c, "bench")) return cmd_bench(argc - 1, argv + 1);
    if (!strcmp(c, "generate")) return cmd_generate(argc - 1, argv + 1);
    if (!strcmp(c, "demo")) return cmd_demo(argc - 1, argv + 1);
    if (!strcmp(c, "simulate")) return cmd_simulate(argc - 1, argv + 1);
    if (!strcmp(c, "project")) return cmd_project(argc - 1, argv + 1);
    if (!strcmp(c, "sweep")) return cmd_sweep(argc - 1, argv + 1);
    fprintf(stderr, "vtdyn: unknown command '%s'\n", c);
    cli_print_usage(stderr);
    return EXIT_USAGE;
}
