/* The host's memory bandwidth on 1 and 2 threads (or the counts given), STREAM's four kernels
 * (McCalpin's copy, scale, add, triad) over arrays far larger than the caches, so that a speed-up on
 * a bandwidth-bound tree can be read against what the memory itself gains with the second thread.
 * Thread counts alternate round by round and each keeps its fastest round (STREAM's rule: the best
 * of the repetitions), bytes counted as STREAM counts them (no write-allocate traffic).
 * CSV on stdout: kernel, threads, GB/s, ratio to the first thread count.
 * Usage: bench_stream [doubles per array (default 2^24: 3 x 128 MiB)] [rounds (10)] [threads... (1 2)] */
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>

enum { COPY, SCALE, ADD, TRIAD, NK };
static const char *names[NK] = {"copy", "scale", "add", "triad"};
static const double words[NK] = {2, 2, 3, 3};

static double run(int k, long n, int threads, double *a, double *b, double *c) {
    const double s = 3.0;
    double t0 = omp_get_wtime();
#pragma omp parallel for schedule(static) num_threads(threads)
    for (long i = 0; i < n; i++) {
        switch (k) {
        case COPY: c[i] = a[i]; break;
        case SCALE: b[i] = s * c[i]; break;
        case ADD: c[i] = a[i] + b[i]; break;
        default: a[i] = b[i] + s * c[i]; break;
        }
    }
    return omp_get_wtime() - t0;
}

int main(int argc, char **argv) {
    long n = argc > 1 ? atol(argv[1]) : 1L << 24;
    int rounds = argc > 2 ? atoi(argv[2]) : 10, nt = argc > 3 ? argc - 3 : 2, tc[16] = {1, 2};
    for (int i = 0; i < nt && i < 16; i++) tc[i] = argc > 3 ? atoi(argv[3 + i]) : tc[i];
    if (nt > 16) nt = 16;
    if (n < 1000 || rounds < 1) { fprintf(stderr, "usage: bench_stream [doubles >= 1000] [rounds >= 1] [threads...]\n"); return 2; }
    int tmax = 1;
    for (int i = 0; i < nt; i++) {
        if (tc[i] < 1) { fprintf(stderr, "bench_stream: thread counts must be >= 1\n"); return 2; }
        if (tc[i] > tmax) tmax = tc[i];
    }
    double *a = malloc(sizeof(double) * (size_t)n), *b = malloc(sizeof(double) * (size_t)n),
           *c = malloc(sizeof(double) * (size_t)n);
    if (!a || !b || !c) { fprintf(stderr, "bench_stream: out of memory\n"); return 1; }
#pragma omp parallel for schedule(static) num_threads(tmax) /* first touch where the threads will read */
    for (long i = 0; i < n; i++) { a[i] = 1; b[i] = 2; c[i] = 0; }
    double best[16][NK];
    for (int i = 0; i < nt; i++)
        for (int k = 0; k < NK; k++) best[i][k] = 1e30;
    for (int r = 0; r < rounds; r++)
        for (int i = 0; i < nt; i++)
            for (int k = 0; k < NK; k++) {
                double t = run(k, n, tc[i], a, b, c);
                if (t < best[i][k]) best[i][k] = t;
            }
    printf("kernel,threads,GB_per_s,ratio_to_%d_thread%s\n", tc[0], tc[0] == 1 ? "" : "s");
    for (int k = 0; k < NK; k++)
        for (int i = 0; i < nt; i++) {
            double gbs = words[k] * 8.0 * (double)n / best[i][k] * 1e-9, g0 = words[k] * 8.0 * (double)n / best[0][k] * 1e-9;
            printf("%s,%d,%.2f,%.2f\n", names[k], tc[i], gbs, gbs / g0);
        }
    free(a); free(b); free(c);
    return 0;
}
