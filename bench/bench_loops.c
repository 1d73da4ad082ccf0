/* Cut joints: ns per call on n = 4096 trees with 0, 1, 10, 100 ball loops (vtdyn generate --loops),
 * split into the passes, steps 3-5 (w_H_K: a_i of w_dot, H, G, K and d in one sweep up the paths),
 * step 6 (the solve) and step 7; and the 512-body chain closed by one ball (`vtdyn generate chain
 * --n 512 --loops 1`: a loop from b170 to b341), whose time against Simbody's in the same run is
 * bench_peer_simbody's (1284 ns per body was Simbody's time here when the issue was filed).
 * CSV on stdout; OpenBLAS runs without threads of its own (OPENBLAS_NUM_THREADS=1 unless set).
 * Usage: bench_loops [seconds per case] */
#include "bench_util.h"
#include "vtdyn/vtdyn.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>


static double run_case(const char *kind, int n, int loops, double sec, double split[4]) {
    vt_generate_options o = {.kind = kind, .n = n, .joint = "revolute", .loops = loops, .seed = 1};
    vt_error err;
    char *t = vt_generate(&o, &err);
    vt_builder *b;
    if (!t || vt_scene_parse(t, strlen(t), kind, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    free(t);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    for (int k = 0; k < 3; k++)
        if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    vt_data_set_profile(d, 1);
    vt_data_profile(d, split);
    long calls = 0;
    double a = now();
    while (now() - a < sec) { vt_forward(m, d, &err); calls++; }
    double ns = (now() - a) * 1e9 / (double)calls;
    vt_data_profile(d, split);
    for (int k = 0; k < 4; k++) split[k] /= (double)calls;
    vt_data_free(d);
    vt_model_free(m);
    return ns;
}

int main(int argc, char **argv) {
    single_thread_blas(argv); /* the solve too: single thread means all of it */
    passive_wait(argv);
    double sec = argc > 1 ? atof(argv[1]) : 1.0;
    printf("topology,n,loops,ns_per_call,over_no_loops,passes_ns,w_H_K_ns,solve_ns,step7_ns\n");
    const char *kinds[] = {"binary", "random"};
    for (int k = 0; k < 2; k++) {
        double base = 0;
        const int counts[] = {0, 1, 10, 100};
        for (int c = 0; c < 4; c++) {
            double sp[4];
            double ns = run_case(kinds[k], 4096, counts[c], sec, sp);
            if (c == 0) base = ns;
            printf("%s,4096,%d,%.0f,%.3f,%.0f,%.0f,%.0f,%.0f\n", kinds[k], counts[c], ns, ns / base, sp[0], sp[1], sp[2], sp[3]);
            fflush(stdout);
        }
    }
    double sp[4];
    double ns = run_case("chain", 512, 1, sec, sp);
    printf("chain,512,1,%.0f,,%.0f,%.0f,%.0f,%.0f\n", ns, sp[0], sp[1], sp[2], sp[3]);
    printf("# 512-body chain closed by a ball: %.1f ns per body; against Simbody's 1284 ns per body when the issue was "
           "filed: %.1fx (target >= 10x; bench_peer_simbody times both in one run)\n",
           ns / 512, 1284.0 / (ns / 512));
    return 0;
}
