/* vtdyn generate KIND --n N [options]: a scene for scaling benchmarks and tests. */
#include "cli.h"
#include <stdlib.h>
#include <string.h>

static int int_arg(const char *opt, const char *s, long long lo, long long hi, long long *out) {
    char *end;
    long long v = strtoll(s, &end, 10);
    if (!*s || *end || v < lo || v > hi) {
        fprintf(stderr, "vtdyn generate: %s: expected an integer in [%lld, %lld], got '%s'\n", opt, lo, hi, s);
        return -1;
    }
    *out = v;
    return 0;
}

int cmd_generate(int argc, char **argv) {
    vt_generate_options o = {0};
    o.n = -1;
    long long v;
    cli_args A = {CMD_GENERATE, argc, argv, 0, NULL};
    for (int id; (id = cli_next(&A)) != OPT_END;) {
        const char *a = argv[A.i - 1], *val = A.value;
        if (id == OPT_EXIT) return 0;
        if (id == OPT_ERROR) return EXIT_USAGE;
        if (id == OPT_N) { if (int_arg(a, val, 1, 10000000, &v)) return EXIT_USAGE; o.n = (int)v; }
        else if (id == OPT_SEED) { if (int_arg(a, val, 0, 0x7fffffffffffffffLL, &v)) return EXIT_USAGE; o.seed = (unsigned long long)v; }
        else if (id == OPT_LOOPS) { if (int_arg(a, val, 0, 1000000, &v)) return EXIT_USAGE; o.loops = (int)v; }
        else if (id == OPT_FLEX) { if (int_arg(a, val, 0, 64, &v)) return EXIT_USAGE; o.flex = (int)v; }
        else if (id == OPT_FLEX_STIFFNESS || id == OPT_FLEX_DAMPING) {
            char *end;
            double x = strtod(val, &end);
            if (!*val || *end || !(x >= 0) || x > 1e12) {
                fprintf(stderr, "vtdyn generate: %s: expected a number in [0, 1e12], got '%s'\n", a, val);
                return EXIT_USAGE;
            }
            if (id == OPT_FLEX_STIFFNESS) o.flex_stiffness = x;
            else o.flex_damping = x;
        }
        else if (id == OPT_JOINT) o.joint = val;
        else if (id == OPT_FREE_BASE) o.free_base = 1;
        else if (id == OPT_OPERAND) {
            if (o.kind) { fprintf(stderr, "vtdyn generate: one KIND expected, got a second: '%s'\n", val); return EXIT_USAGE; }
            o.kind = val;
        }
    }
    if (!o.kind) { fprintf(stderr, "vtdyn generate: KIND missing (chain, binary, random, comb)\n"); return EXIT_USAGE; }
    if (o.n < 0) { fprintf(stderr, "vtdyn generate: --n N is required\n"); return EXIT_USAGE; }
    vt_error err;
    char *s = vt_generate(&o, &err);
    if (!s) { fprintf(stderr, "vtdyn generate: %s\n", err.msg); return EXIT_USAGE; }
    fputs(s, stdout);
    free(s);
    return fflush(stdout) == 0 ? 0 : EXIT_COMPUTE;
}
