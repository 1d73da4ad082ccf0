/* Branch-parallel speedup T(1 thread) / T(N threads), measured in the same run with the two
 * interleaved round by round (the median of per-round ratios), on generated trees; and the batch
 * API across instances. CSV on stdout. Usage: bench_parallel [threads] [seconds per case] [grain (0: the
 * default)] [only the cases whose label contains this] */
#include "bench_util.h"
#include "vtdyn/vtdyn.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>


static vt_model *gen(const char *kind, int n, int loops, int grain) {
    vt_generate_options o = {.kind = kind, .n = n, .joint = "revolute", .loops = loops, .seed = 1};
    vt_error err;
    char *t = vt_generate(&o, &err);
    vt_builder *b;
    if (!t || vt_scene_parse(t, strlen(t), kind, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    free(t);
    if (grain > 0) vt_builder_set_grain(b, grain);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    return m;
}

/* one round: `calls` forward calls at 1 thread (one) or at N threads (many) */
typedef struct {
    const vt_model *m;
    vt_data *d;
    int threads;
    long calls;
} round_ctx;
static double one_thread(void *p) {
    round_ctx *c = (round_ctx *)p;
    vt_data_set_threads(c->d, 1);
    return forward_ns(c->m, c->d, c->calls);
}
static double n_threads(void *p) {
    round_ctx *c = (round_ctx *)p;
    vt_data_set_threads(c->d, c->threads);
    return forward_ns(c->m, c->d, c->calls);
}

static const char *only; /* run only the cases whose label contains it */
static void model_case(const char *label, const char *kind, vt_model *m, int threads, double seconds) {
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    forward_ns(m, d, 2);
    double t1 = forward_ns(m, d, 3);
    round_ctx c = {m, d, threads, (long)(seconds / 10 / (t1 * 1e-9)) + 1};
    ab_medians r = interleaved(one_thread, n_threads, &c, 7, seconds);
    printf("%s,%s,%d,%d,%d,%.0f,%.0f,%.3f\n", label, kind, vt_model_nbodies(m), threads, vt_model_tasks(m), r.a, r.b,
           r.a_over_b);
    fflush(stdout);
    vt_data_free(d);
    vt_model_free(m);
}
static void one_case(const char *label, const char *kind, int n, int loops, int threads, double seconds, int grain) {
    if (only && !strstr(label, only)) return;
    model_case(label, kind, gen(kind, n, loops, grain), threads, seconds);
}

/* two arms of `each` revolute bodies from one base, their tips welded together where they are (the
 * loop's path spans the whole tree: K's one row block sums over 2 x each bodies) */
static vt_model *two_arms(int each) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "base"; d.joint = VT_JOINT_REVOLUTE; d.mass = 1; d.inertia[0] = d.inertia[1] = d.inertia[2] = 1e-3;
    vt_builder_add_body(b, &d, &err);
    static const double axes[3][3] = {{0, 1, 0}, {0, 0, 1}, {1, 0, 0}};
    char name[32], parent[32];
    for (int a = 0; a < 2; a++)
        for (int i = 0; i < each; i++) {
            vt_body_desc_init(&d);
            snprintf(name, sizeof name, "%c%d", 'a' + a, i);
            snprintf(parent, sizeof parent, "%c%d", 'a' + a, i - 1);
            d.name = name; d.parent = i ? parent : "base"; d.joint = VT_JOINT_REVOLUTE; d.mass = 1;
            d.com[0] = 0.05; d.inertia[0] = 1e-5; d.inertia[1] = d.inertia[2] = 8.3e-4;
            d.origin_xyz[0] = i ? 0.1 : 0;
            d.origin_xyz[1] = i ? 0 : (a ? -0.1 : 0.1);
            memcpy(d.axis, axes[i % 3], sizeof d.axis);
            if (vt_builder_add_body(b, &d, &err) < 0) { fprintf(stderr, "%s\n", err.msg); exit(1); }
        }
    char ta[32], tb[32];
    snprintf(ta, sizeof ta, "a%d", each - 1);
    snprintf(tb, sizeof tb, "b%d", each - 1);
    const double xa[3] = {0.1, -0.1, 0}, xb[3] = {0.1, 0.1, 0}, zero[3] = {0, 0, 0};
    if (vt_builder_add_loop(b, "weld", "weld", ta, xa, zero, tb, xb, zero, 0, &err) < 0) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    return m;
}

/* one round of the batch case: all the states at once, at 1 thread (one) or at N threads (many) */
typedef struct {
    const vt_model *m;
    vt_data **ds;
    int count, threads;
} batch_ctx;
static double batch_ns(const batch_ctx *c, int threads) {
    vt_error err;
    double a = now();
    vt_forward_batch(c->m, c->ds, c->count, threads, NULL, &err);
    return (now() - a) * 1e9;
}
static double batch_one(void *p) { return batch_ns((const batch_ctx *)p, 1); }
static double batch_many(void *p) { return batch_ns((const batch_ctx *)p, ((const batch_ctx *)p)->threads); }

static void batch_case(int n, int count, int threads, double seconds) {
    vt_model *m = gen("binary", n, 0, 0);
    vt_data **ds = malloc(sizeof(vt_data *) * (size_t)count);
    for (int i = 0; i < count; i++) {
        ds[i] = vt_data_create(m);
        vt_data_v(ds[i])[i % vt_model_nv(m)] += 1e-3 * i; /* many states */
    }
    batch_ctx c = {m, ds, count, threads};
    ab_medians r = interleaved(batch_one, batch_many, &c, 7, seconds);
    printf("batch %d states,binary,%d,%d,1,%.0f,%.0f,%.3f\n", count, n, threads, r.a, r.b, r.a_over_b);
    for (int i = 0; i < count; i++) vt_data_free(ds[i]);
    free(ds);
    vt_model_free(m);
}

int main(int argc, char **argv) {
    passive_wait(argv);
    int threads = argc > 1 ? atoi(argv[1]) : 2;
    double sec = argc > 2 ? atof(argv[2]) : 2.0;
    int grain = argc > 3 ? atoi(argv[3]) : 0;
    only = argc > 4 ? argv[4] : NULL;
    vt_bind_threads(threads);
    printf("case,topology,n,threads,tasks,ns_1_thread,ns_n_threads,speedup\n");
    one_case("binary 2^16", "binary", 65536, 0, threads, sec, grain);
    one_case("random 1e5", "random", 100000, 0, threads, sec, grain);
    one_case("binary 2^13", "binary", 8192, 0, threads, sec, grain); /* issue 21: trees that fit the caches */
    one_case("random 2^13", "random", 8192, 0, threads, sec, grain);
    one_case("16-body tree", "binary", 16, 0, threads, sec, grain);
    one_case("chain 4096", "chain", 4096, 0, threads, sec, grain);
    /* the loop stage's steps 3-5 and 7 as tasks, K's row blocks as a task loop (step 6 serial) */
    one_case("binary 2^16 + 100 ball loops", "binary", 65536, 100, threads, sec, grain);
    if (!only || strstr("two 2^14 arms + 1 weld", only)) model_case("two 2^14 arms + 1 weld", "arms", two_arms(16384), threads, sec);
    if (!only || strstr("batch 1000 states", only)) batch_case(64, 1000, threads, sec);
    return 0;
}
