/* ns per body of one forward-dynamics call, single thread, on generated chains, binary trees and
 * random trees, n = 16 ... 65536; the dense reference timed in the same run (up to n = 2048).
 * CSV on stdout, then ratios. Usage: bench_scaling [max_n] [seconds_per_point] [rounds]
 *
 * The O(n) cases are timed in `rounds` interleaved rounds (every case once per round, seconds /
 * rounds each), and each case keeps its fastest round. On a shared machine a slow phase lasts
 * seconds and would otherwise fall on a few consecutive n and read as a trend in n; interleaving
 * spreads it over all cases, and the fastest round drops it. */
#include "bench_util.h"
#include "vtdyn/vtdyn.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

void openblas_set_num_threads(int);


/* median over rounds of ns per call */
static double time_calls(const vt_model *m, vt_data *d, int reference, double seconds) {
    vt_error err;
    int nv = vt_model_nv(m);
    double *qdd = malloc(sizeof(double) * (size_t)(nv + 1));
    double t0 = now();
    long calls = 0;
    do {
        if ((reference ? vt_reference_forward(m, d, 0, qdd, NULL, &err) : vt_forward(m, d, &err)) != VT_OK) {
            fprintf(stderr, "bench: %s\n", err.msg);
            exit(1);
        }
        calls++;
    } while (now() - t0 < 0.1 * seconds);
    long per_round = (long)(calls / (0.1 * seconds) * seconds / 15) + 1;
    double r[64];
    int nr = 0;
    t0 = now();
    while (nr < 64 && (nr < 5 || now() - t0 < seconds)) {
        double a = now();
        for (long k = 0; k < per_round; k++)
            reference ? vt_reference_forward(m, d, 0, qdd, NULL, &err) : vt_forward(m, d, &err);
        r[nr++] = (now() - a) * 1e9 / (double)per_round;
    }
    qsort(r, (size_t)nr, sizeof(double), cmp);
    free(qdd);
    return r[nr / 2];
}

int main(int argc, char **argv) {
    passive_wait(argv);
    int max_n = argc > 1 ? atoi(argv[1]) : 65536;
    double sec = argc > 2 ? atof(argv[2]) : 0.5;
    int rounds = argc > 3 ? atoi(argv[3]) : 5;
    if (rounds < 1) rounds = 1;
    int ref_max = 2048;
    openblas_set_num_threads(1);
    const char *kinds[] = {"chain", "binary", "random"};
    enum { MAXC = 64 };
    struct { int k, n; vt_model *m; vt_data *d; double t, tr; } c[MAXC];
    int nc = 0;
    for (int k = 0; k < 3; k++)
        for (int n = 16; n <= max_n && nc < MAXC; n *= 4) {
            vt_generate_options o = {.kind = kinds[k], .n = n, .joint = "revolute", .seed = 1};
            vt_error err;
            char *txt = vt_generate(&o, &err);
            vt_builder *b;
            if (!txt || vt_scene_parse(txt, strlen(txt), kinds[k], &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
            free(txt);
            c[nc].m = vt_compile(b, &err);
            vt_builder_free(b);
            if (!c[nc].m) { fprintf(stderr, "%s\n", err.msg); return 1; }
            c[nc].d = vt_data_create(c[nc].m);
            vt_data_set_threads(c[nc].d, 1);
            c[nc].k = k;
            c[nc].n = n;
            c[nc].t = INFINITY;
            c[nc].tr = n <= ref_max ? time_calls(c[nc].m, c[nc].d, 1, sec) : NAN;
            nc++;
        }
    for (int r = 0; r < rounds; r++)
        for (int i = 0; i < nc; i++) c[i].t = fmin(c[i].t, time_calls(c[i].m, c[i].d, 0, sec / rounds));
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {0, 0, 0}, at1024[3] = {0, 0, 0};
    int chain_faster = 1;
    printf("topology,n,dof,ns_per_call,ns_per_body,reference_ns_per_call,reference_over_on\n");
    for (int i = 0; i < nc; i++) {
        const int k = c[i].k, n = c[i].n;
        const double t = c[i].t, tr = c[i].tr;
        printf("%s,%d,%d,%.1f,%.2f,%.1f,%.2f\n", kinds[k], n, vt_model_nv(c[i].m), t, t / n, tr, tr / t);
        if (n >= 64) { lo[k] = fmin(lo[k], t / n); hi[k] = fmax(hi[k], t / n); }
        if (n == 1024) at1024[k] = t / n;
        if (k == 0 && n <= ref_max && !(tr > t)) chain_faster = 0;
        vt_data_free(c[i].d);
        vt_model_free(c[i].m);
    }
    for (int k = 0; k < 3; k++)
        printf("# %s: ns/body max/min over n = 64..%d: %.3f (target <= 1.3); at n = 1024: %.1f ns/body (target <= 120)\n",
               kinds[k], max_n, hi[k] / lo[k], at1024[k]);
    printf("# O(n) faster than the dense reference on every chain with n >= 16: %s\n", chain_faster ? "yes" : "no");
    printf("# O(n) times: the fastest of %d interleaved rounds of %.2f s per case; reference: one median of %.2f s\n",
           rounds, sec / rounds, sec);
    return 0;
}
