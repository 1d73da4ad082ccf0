/* The single-process baseline of a sweep (bench/bench_sweep.sh, docs/sweep.md): the same cases run
 * by the library alone, no formatting or files, so that the sweep's cases per second can be read
 * against it.
 *   bench_sweep cases SCENE N [SEED]          N random cases of SCENE as JSON lines (stdout)
 *   bench_sweep batch SCENE CASES THREADS [T_END DT [ROUNDS]]
 *       forward evaluations by vt_forward_batch (T_END 0 or absent), or one rk4 simulation per case
 *       in an OpenMP loop; prints "cases_per_s X" of the fastest of ROUNDS rounds (5). bench_sweep.sh
 *       asks for 1, so that the batch and the sweep are each the fastest of the same alternated
 *       rounds (the fastest of 5 per round would favour the batch by the host's noise). */
#include "bench_util.h"
#include <math.h>
#include <omp.h>

static vt_builder *load(const char *path) {
    vt_builder *b;
    vt_error err;
    size_t n = strlen(path);
    vt_status st = n > 5 && !strcmp(path + n - 5, ".urdf") ? vt_urdf_load(path, 0, &b, &err) : vt_scene_load(path, &b, &err);
    if (st != VT_OK) { fprintf(stderr, "bench_sweep: %s\n", err.msg); exit(2); }
    return b;
}

static double urand(unsigned long long *s) {
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*s >> 11) / 9007199254740992.0;
}

int main(int argc, char **argv) {
    if (argc >= 4 && !strcmp(argv[1], "cases")) {
        vt_builder *b = load(argv[2]);
        vt_model *m = vt_compile(b, NULL);
        if (!m) return 2;
        const int n = atoi(argv[3]), nb = vt_model_nbodies(m), nv = vt_model_nv(m);
        unsigned long long s = argc > 4 ? strtoull(argv[4], NULL, 10) : 1;
        vt_data *d = vt_data_create(m);
        for (int c = 0; c < n; c++) {
            printf("{\"id\": \"c%d\", \"q\": [", c);
            int first = 1;
            for (int i = 0; i < nb; i++) {
                vt_layout L;
                vt_model_layout(m, i, &L);
                double x[7];
                for (int k = 0; k < L.nq; k++) x[k] = vt_data_q(d)[L.q_offset + k] + 0.5 * (urand(&s) - 0.5);
                if (L.type == VT_JOINT_SPHERICAL || L.type == VT_JOINT_FREE) {
                    double *qt = x + (L.type == VT_JOINT_FREE ? 3 : 0), r = 0;
                    for (int k = 0; k < 4; k++) r += qt[k] * qt[k];
                    for (int k = 0; k < 4; k++) qt[k] /= sqrt(r);
                }
                for (int k = 0; k < L.nq; k++, first = 0) printf("%s%.17g", first ? "" : ", ", x[k]);
            }
            printf("], \"v\": [");
            for (int k = 0; k < nv; k++) printf("%s%.17g", k ? ", " : "", urand(&s) - 0.5);
            printf("]}\n");
        }
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
        return 0;
    }
    if (argc < 5 || strcmp(argv[1], "batch")) {
        fprintf(stderr, "usage: bench_sweep cases SCENE N [SEED] | batch SCENE CASES THREADS [T_END DT]\n");
        return 2;
    }
    vt_builder *b = load(argv[2]);
    vt_model *m = vt_compile(b, NULL);
    const int threads = atoi(argv[4]);
    const double t_end = argc > 6 ? atof(argv[5]) : 0, dt = argc > 6 ? atof(argv[6]) : 0;
    const int rounds = argc > 7 && atoi(argv[7]) > 0 ? atoi(argv[7]) : 5;
    char *text = NULL;
    size_t len = 0;
    FILE *f = fopen(argv[3], "rb");
    if (!f || !m) return 2;
    text = malloc(1 << 28);
    len = fread(text, 1, (1 << 28) - 1, f);
    fclose(f);
    text[len] = 0;
    int n = 0;
    for (size_t i = 0; i < len; i++) n += text[i] == '\n';
    vt_data **ds = malloc(sizeof(vt_data *) * (size_t)n);
    char *p = text;
    for (int c = 0; c < n; c++) {
        char *e = strchr(p, '\n');
        *e = 0;
        char *q = strstr(p, "\"q\""); /* the state file form: drop the id */
        q[-1] = '{';
        ds[c] = vt_data_create(m);
        vt_data_set_threads(ds[c], 1);
        vt_error err;
        if (vt_state_parse(m, ds[c], q - 1, strlen(q - 1), "case", &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 2; }
        p = e + 1;
    }
    double *q0 = malloc(sizeof(double) * (size_t)n * (size_t)(vt_model_nq(m) + vt_model_nv(m)));
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    for (int c = 0; c < n; c++) {
        memcpy(q0 + (size_t)c * (size_t)(nq + nv), vt_data_q(ds[c]), sizeof(double) * (size_t)nq);
        memcpy(q0 + (size_t)c * (size_t)(nq + nv) + nq, vt_data_v(ds[c]), sizeof(double) * (size_t)nv);
    }
    double best = 1e300;
    for (int round = 0; round < rounds; round++) {
        const double t0 = now();
        if (t_end <= 0) {
            vt_forward_batch(m, ds, n, threads, NULL, NULL);
        } else {
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
            for (int c = 0; c < n; c++) { /* one data per thread, as the sweep does */
                vt_data *d = ds[omp_get_thread_num()];
                memcpy(vt_data_q(d), q0 + (size_t)c * (size_t)(nq + nv), sizeof(double) * (size_t)nq);
                memcpy(vt_data_v(d), q0 + (size_t)c * (size_t)(nq + nv) + nq, sizeof(double) * (size_t)nv);
                vt_sim_options o;
                vt_sim_options_init(&o);
                o.method = VT_INT_RK4;
                o.dt = dt;
                vt_sim *s = vt_sim_create(m, d, &o, NULL);
                if (s) vt_sim_advance(s, t_end, NULL);
                vt_sim_free(s);
            }
        }
        const double t = now() - t0;
        if (t < best) best = t;
    }
    printf("cases_per_s %.6g\n", n / best);
    for (int c = 0; c < n; c++) vt_data_free(ds[c]);
    free(ds);
    free(q0);
    free(text);
    vt_model_free(m);
    vt_builder_free(b);
    return 0;
}
