/* Modal bodies: ns per forward-dynamics call on a 1024-body revolute chain (generate --flex M) with
 * M = 0, 1, 2, 4, 8 modes per body, single thread, interleaved rounds so that the machine's drift hits
 * every M alike; the ratio to the rigid chain measured in the same run. CSV on stdout.
 * Usage: bench_modal [n] [seconds] */
#include "bench_util.h"
#include "vtdyn/vtdyn.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NM 5
int main(int argc, char **argv) {
    passive_wait(argv);
    int n = argc > 1 ? atoi(argv[1]) : 1024;
    double sec = argc > 2 ? atof(argv[2]) : 2.0;
    const int modes[NM] = {0, 1, 2, 4, 8};
    vt_model *m[NM];
    vt_data *d[NM];
    for (int k = 0; k < NM; k++) {
        vt_generate_options o = {.kind = "chain", .n = n, .joint = "revolute", .flex = modes[k], .seed = 1};
        vt_error err;
        char *txt = vt_generate(&o, &err);
        vt_builder *b;
        if (!txt || vt_scene_parse(txt, strlen(txt), "chain", &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
        free(txt);
        m[k] = vt_compile(b, &err);
        vt_builder_free(b);
        if (!m[k]) { fprintf(stderr, "%s\n", err.msg); return 1; }
        d[k] = vt_data_create(m[k]);
        vt_data_set_threads(d[k], 1);
        if (vt_forward(m[k], d[k], &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    }
    /* rounds of about 5 ms per model, interleaved, until `sec` seconds: medians */
    long per[NM];
    for (int k = 0; k < NM; k++) {
        vt_error err;
        double t0 = now();
        long c = 0;
        while (now() - t0 < 0.02) { vt_forward(m[k], d[k], &err); c++; }
        per[k] = (long)(c / 4.0) + 1;
    }
    enum { R = 400 };
    static double ns[NM][R];
    int nr = 0;
    double start = now();
    while (nr < R && (nr < 9 || now() - start < sec)) {
        for (int k = 0; k < NM; k++) {
            vt_error err;
            double a = now();
            for (long c = 0; c < per[k]; c++) vt_forward(m[k], d[k], &err);
            ns[k][nr] = (now() - a) * 1e9 / (double)per[k];
        }
        nr++;
    }
    printf("modes,n,dof,ns_per_call,ns_per_body,ratio_to_rigid\n");
    double med[NM];
    for (int k = 0; k < NM; k++) {
        qsort(ns[k], (size_t)nr, sizeof(double), cmp);
        med[k] = ns[k][nr / 2];
        printf("%d,%d,%d,%.0f,%.1f,%.2f\n", modes[k], n, vt_model_nv(m[k]), med[k], med[k] / n, med[k] / med[0]);
    }
    for (int k = 0; k < NM; k++) { vt_data_free(d[k]); vt_model_free(m[k]); }
    return 0;
}
