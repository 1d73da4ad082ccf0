/* What every benchmark needs: a monotonic clock, a comparison for medians, timed forward calls,
 * interleaved rounds of two things timed against each other, and idle OpenMP threads that sleep (see
 * src/cli/main.c: libgomp reads OMP_WAIT_POLICY once, at start-up). C and C++. */
#ifndef VT_BENCH_UTIL_H
#define VT_BENCH_UTIL_H
#define _POSIX_C_SOURCE 200809L
#include "vtdyn/vtdyn.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static inline double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* "AMD EPYC (family 26), 2 cores": the CPU that figures were measured on, from /proc/cpuinfo
 * (lscpu's "Model name"), for the CSVs and plots to name */
static inline const char *cpu_label(void) {
    static char label[160];
    char line[256], model[96] = "unknown CPU", family[16] = "?";
    FILE *f = fopen("/proc/cpuinfo", "r");
    while (f && fgets(line, sizeof line, f)) {
        char *colon = strchr(line, ':');
        if (!colon) continue;
        char *v = colon + 1 + (colon[1] == ' ');
        v[strcspn(v, "\n")] = 0;
        if (!strncmp(line, "model name", 10)) snprintf(model, sizeof model, "%s", v);
        else if (!strncmp(line, "cpu family", 10)) snprintf(family, sizeof family, "%s", v);
    }
    if (f) fclose(f);
    snprintf(label, sizeof label, "%s (family %s), %ld cores", model, family, sysconf(_SC_NPROCESSORS_ONLN));
    return label;
}

static inline int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* ns per call of `calls` forward-dynamics calls; a failing call ends the benchmark */
static inline double forward_ns(const vt_model *m, vt_data *d, long calls) {
    vt_error err;
    double a = now();
    for (long k = 0; k < calls; k++)
        if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    return (now() - a) * 1e9 / (double)calls;
}

/* Two things timed against each other in interleaved rounds, a then b in every round (each returns
 * the time of its round), at least min_rounds and then until `seconds` have passed, at most 400:
 * the medians of a's and b's times and of the per-round ratios a/b and b/a. Ratios taken round by
 * round cancel the drift of a shared, noisy machine. */
typedef struct {
    double a, b, a_over_b, b_over_a;
} ab_medians;
static inline ab_medians interleaved(double (*a)(void *), double (*b)(void *), void *ctx, int min_rounds, double seconds) {
    enum { MAX_ROUNDS = 400 };
    static double ta[MAX_ROUNDS], tb[MAX_ROUNDS], rab[MAX_ROUNDS], rba[MAX_ROUNDS];
    int nr = 0;
    double start = now();
    while (nr < MAX_ROUNDS && (nr < min_rounds || now() - start < seconds)) {
        ta[nr] = a(ctx);
        tb[nr] = b(ctx);
        rab[nr] = ta[nr] / tb[nr];
        rba[nr] = tb[nr] / ta[nr];
        nr++;
    }
    qsort(ta, (size_t)nr, sizeof(double), cmp);
    qsort(tb, (size_t)nr, sizeof(double), cmp);
    qsort(rab, (size_t)nr, sizeof(double), cmp);
    qsort(rba, (size_t)nr, sizeof(double), cmp);
    ab_medians out = {ta[nr / 2], tb[nr / 2], rab[nr / 2], rba[nr / 2]};
    return out;
}

/* and (benchmarks that claim one thread) OpenBLAS without threads of its own: it reads the variable
 * when it is loaded, so the program starts itself again with it set */
static inline void single_thread_blas(char **argv) {
    if (!getenv("OPENBLAS_NUM_THREADS")) {
        setenv("OPENBLAS_NUM_THREADS", "1", 1);
        if (!getenv("OMP_WAIT_POLICY")) setenv("OMP_WAIT_POLICY", "passive", 1);
        execv("/proc/self/exe", argv);
    }
}

static inline void passive_wait(char **argv) {
    if (!getenv("OMP_WAIT_POLICY")) {
        setenv("OMP_WAIT_POLICY", "passive", 1);
        execv("/proc/self/exe", argv);
    }
}
#endif
