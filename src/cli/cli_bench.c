/* vtdyn bench SCENE: forward dynamics timed like MuJoCo's testspeed (warm-up, rounds, median). */
#include "cli.h"
#include <stdlib.h>
#include <string.h>

typedef struct {
    long long calls;
    double median, min, max; /* ns per call */
} bench_result;

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Rounds of `per_round` calls until min_time has passed (at least 5 rounds). 0 or an exit code. */
int bench_run(const vt_model *m, vt_data *d, int reference, double min_time, long long per_round, bench_result *out);
int bench_run(const vt_model *m, vt_data *d, int reference, double min_time, long long per_round, bench_result *out) {
    vt_error err;
    int nv = vt_model_nv(m);
    double *qdd = reference ? malloc(sizeof(double) * (size_t)(nv + 1)) : NULL;
#define ONE_CALL() (reference ? vt_reference_forward(m, d, 0, qdd, NULL, &err) : vt_forward(m, d, &err))
    /* warm-up, and calibration of the round size to about min_time / 20 */
    double t0 = cli_now();
    long long w = 0;
    while (w < 3 || cli_now() - t0 < 0.05 * min_time) {
        if (ONE_CALL() != VT_OK) { fprintf(stderr, "vtdyn: %s\n", err.msg); free(qdd); return EXIT_COMPUTE; }
        w++;
    }
    double per_call = (cli_now() - t0) / (double)w;
    if (per_round <= 0) {
        per_round = (long long)(min_time / 20 / per_call);
        if (per_round < 1) per_round = 1;
    }
    int cap = 1024, nr = 0;
    double *ns = malloc(sizeof(double) * (size_t)cap);
    double start = cli_now();
    long long total = 0;
    while (nr < 5 || cli_now() - start < min_time) {
        double a = cli_now();
        for (long long k = 0; k < per_round; k++)
            if (ONE_CALL() != VT_OK) { fprintf(stderr, "vtdyn: %s\n", err.msg); free(ns); free(qdd); return EXIT_COMPUTE; }
        double b = cli_now();
        if (nr == cap) ns = realloc(ns, sizeof(double) * (size_t)(cap *= 2));
        ns[nr++] = (b - a) * 1e9 / (double)per_round;
        total += per_round;
    }
#undef ONE_CALL
    qsort(ns, (size_t)nr, sizeof(double), cmp_d);
    out->calls = total;
    out->median = nr % 2 ? ns[nr / 2] : 0.5 * (ns[nr / 2 - 1] + ns[nr / 2]);
    out->min = ns[0];
    out->max = ns[nr - 1];
    free(ns);
    free(qdd);
    return 0;
}

int cmd_bench(int argc, char **argv) {
    cli_common c = {.cmd = CMD_BENCH};
    long long calls = 0;
    double min_time = 0.5;
    int reference = 0;
    cli_args a = {CMD_BENCH, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        char *end;
        if (id == OPT_CALLS) {
            calls = strtoll(a.value, &end, 10);
            if (!*a.value || *end || calls < 1 || calls > 1000000000000LL) {
                fprintf(stderr, "vtdyn bench: --calls: expected an integer in 1..1e12, got '%s'\n", a.value);
                return EXIT_USAGE;
            }
        } else if (id == OPT_MIN_TIME) {
            min_time = strtod(a.value, &end);
            if (!*a.value || *end || !(min_time > 0) || min_time > 3600) {
                fprintf(stderr, "vtdyn bench: --min-time: expected seconds in (0, 3600], got '%s'\n", a.value);
                return EXIT_USAGE;
            }
        } else if (id == OPT_REFERENCE) reference = 1;
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    vt_data *d;
    int rc = cli_load(&c, NULL, &m, &d);
    if (rc) return rc;
    bench_result r;
    rc = bench_run(m, d, reference, min_time, calls, &r);
    if (!rc) {
        int n = vt_model_nbodies(m);
        printf("{\"bodies\": %d, \"dof\": %d, \"threads\": %d, \"calls\": %lld, \"ns_per_call\": %.1f, \"ns_per_body\": %.2f, "
               "\"min_ns_per_call\": %.1f, \"max_ns_per_call\": %.1f%s}\n",
               n, vt_model_nv(m), vt_data_threads(d), r.calls, r.median, r.median / n, r.min, r.max, reference ? ", \"method\": \"reference\"" : "");
    }
    vt_data_free(d);
    vt_model_free(m);
    return rc;
}
