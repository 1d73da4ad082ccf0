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
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int has = i + 1 < argc;
        if (!strcmp(a, "--n") && has) { if (int_arg(a, argv[++i], 1, 10000000, &v)) return EXIT_USAGE; o.n = (int)v; }
        else if (!strcmp(a, "--seed") && has) { if (int_arg(a, argv[++i], 0, 0x7fffffffffffffffLL, &v)) return EXIT_USAGE; o.seed = (unsigned long long)v; }
        else if (!strcmp(a, "--loops") && has) { if (int_arg(a, argv[++i], 0, 1000000, &v)) return EXIT_USAGE; o.loops = (int)v; }
        else if (!strcmp(a, "--flex") && has) { if (int_arg(a, argv[++i], 0, 64, &v)) return EXIT_USAGE; o.flex = (int)v; }
        else if ((!strcmp(a, "--flex-stiffness") || !strcmp(a, "--flex-damping")) && has) {
            char *end;
            double x = strtod(argv[++i], &end);
            if (*end || !(x >= 0) || x > 1e12) { fprintf(stderr, "vtdyn generate: %s needs a number >= 0\n", a); return EXIT_USAGE; }
            if (a[7] == 's') o.flex_stiffness = x;
            else o.flex_damping = x;
        }
        else if (!strcmp(a, "--joint") && has) o.joint = argv[++i];
        else if (!strcmp(a, "--free-base")) o.free_base = 1;
        else if (!strcmp(a, "--help")) {
            printf("usage: vtdyn generate chain|binary|random|comb --n N [--joint revolute|spherical|prismatic|mixed] "
                   "[--free-base] [--seed S] [--loops K] [--flex M [--flex-stiffness R] [--flex-damping ZETA]]\n");
            return 0;
        } else if (a[0] != '-' && !o.kind) o.kind = a;
        else { fprintf(stderr, "vtdyn generate: unknown option '%s'\n", a); return EXIT_USAGE; }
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
