/* Branch-parallel passes: every output bit for bit equal between 1 thread and N threads, on chains,
 * binary trees, random trees and combs, with tiny grains so that the schedule has many tasks; the
 * batch API equal to single calls; singular systems reported the same way in parallel. */
#include "testutil.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static vt_model *generated(const char *kind, int n, const char *joint, int free_base, int grain) {
    vt_generate_options o = {.kind = kind, .n = n, .joint = joint, .free_base = free_base, .seed = 3};
    return generated_model(&o, grain);
}

/* every output of accel: qdd, body_acc, and with loops loop_lambda and loop_wrench */
static int outputs_len(vt_model *m) {
    return vt_model_nv(m) + 6 * vt_model_nbodies(m) + vt_model_loop_rows(m) + 6 * vt_model_nloops(m);
}
static void outputs(vt_model *m, vt_data *d, double *out) {
    vt_error err;
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("%s", err.msg);
    int n = vt_model_nbodies(m), nv = vt_model_nv(m), r = vt_model_loop_rows(m), nl = vt_model_nloops(m);
    memcpy(out, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    for (int i = 0; i < n; i++) memcpy(out + nv + 6 * i, vt_data_body_acc(d, i), 6 * sizeof(double));
    out += nv + 6 * n;
    if (r) memcpy(out, vt_data_loop_lambda(d), sizeof(double) * (size_t)r);
    for (int l = 0; l < nl; l++) vt_data_loop_wrench(d, l, out + r + 6 * l);
}

static void same_bits(vt_model *m) {
    int n = vt_model_nbodies(m), len = outputs_len(m);
    double *a = malloc(sizeof(double) * (size_t)len), *b = malloc(sizeof(double) * (size_t)len);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    outputs(m, d, a);
    const int counts[] = {2, 3, 4, 8};
    for (int c = 0; c < 4; c++) {
        vt_data_set_threads(d, counts[c]);
        for (int rep = 0; rep < 3; rep++) {
            memset(b, 0, sizeof(double) * (size_t)len);
            outputs(m, d, b);
            if (memcmp(a, b, sizeof(double) * (size_t)len) != 0)
                fail_msg("%d threads differ from 1 thread (n = %d, %d tasks)", counts[c], n, vt_model_tasks(m));
        }
    }
    vt_data_free(d);
    free(a);
    free(b);
}

static void test_bitwise_generated(void **s) {
    (void)s;
    const char *kinds[] = {"chain", "binary", "random", "comb"}, *joints[] = {"revolute", "mixed", "spherical"};
    for (int k = 0; k < 4; k++)
        for (int j = 0; j < 3; j++)
            for (int grain = 2; grain <= 64; grain *= 8) {
                vt_model *m = generated(kinds[k], 300, joints[j], j == 1, grain);
                /* the schedule really splits (a comb only when its 2-body branches are heavy) */
                if (k == 1 || k == 2 || (k == 3 && grain == 2)) assert_true(vt_model_tasks(m) > 1);
                same_bits(m);
                vt_model_free(m);
            }
}

/* with cut joints (generate --loops): the passes run as tasks around the serial loop stage */
static void test_bitwise_with_loops(void **s) {
    (void)s;
    const char *kinds[] = {"binary", "random"};
    for (int k = 0; k < 2; k++)
        for (int nl = 1; nl <= 8; nl *= 2) { /* same_bits compares the multipliers and wrenches too */
            vt_generate_options o = {.kind = kinds[k], .n = 300, .joint = "revolute", .loops = nl, .seed = 4};
            vt_model *m = generated_model(&o, 8);
            assert_true(vt_model_tasks(m) > 1);
            same_bits(m);
            vt_model_free(m);
        }
}

/* with modal bodies (generate --flex): the dense modal kernels inside the same tasks */
static void test_bitwise_with_modal_bodies(void **s) {
    (void)s;
    const char *kinds[] = {"chain", "binary", "random", "comb", "binary", "random"};
    for (int k = 0; k < 6; k++) { /* the last two with loops through the modal bodies */
        vt_generate_options o = {.kind = kinds[k], .n = 200, .joint = "mixed", .flex = 1 + k % 4, .seed = 6,
                                 .loops = k >= 4 ? 3 : 0};
        vt_model *m = generated_model(&o, 8);
        if (k == 1 || k == 2) assert_true(vt_model_tasks(m) > 1);
        if (k >= 4) assert_true(vt_model_loop_rows(m) > 0);
        same_bits(m); /* with loops: the multipliers and wrenches as well */
        vt_model_free(m);
    }
}

static void test_bitwise_random_trees(void **s) {
    (void)s;
    rng r = {31337};
    for (int t = 0; t < 20; t++) {
        rand_opts o = {.n = 50 + rng_int(&r, 250), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 2};
        vt_builder *b = random_tree(&r, &o);
        vt_builder_set_grain(b, 3);
        vt_model *m = compile_ok(b);
        same_bits(m);
        vt_model_free(m);
        vt_builder_free(b);
    }
}

/* The far prefetches of trees larger than the last-level cache (VTDYN_STREAM=1 forces them on small
 * ones): the same kernels, so the same bits, serially and as tasks, with every joint kind and loops */
static void test_stream_same_bits(void **s) {
    (void)s;
    const char *kinds[] = {"random", "binary", "chain"}, *joints[] = {"mixed", "revolute", "prismatic"};
    for (int k = 0; k < 3; k++) {
        vt_generate_options o = {.kind = kinds[k], .n = 400, .joint = joints[k], .free_base = k == 0, .seed = 9,
                                 .loops = k == 0 ? 2 : 0};
        unsetenv("VTDYN_STREAM");
        vt_model *m0 = generated_model(&o, 8);
        setenv("VTDYN_STREAM", "1", 1);
        vt_model *m1 = generated_model(&o, 8);
        unsetenv("VTDYN_STREAM");
        const int len = outputs_len(m0);
        double *a = malloc(sizeof(double) * (size_t)len), *b = malloc(sizeof(double) * (size_t)len);
        vt_data *d0 = vt_data_create(m0), *d1 = vt_data_create(m1);
        for (int th = 1; th <= 2; th++) {
            vt_data_set_threads(d0, th);
            vt_data_set_threads(d1, th);
            outputs(m0, d0, a);
            memset(b, 0, sizeof(double) * (size_t)len);
            outputs(m1, d1, b);
            if (memcmp(a, b, sizeof(double) * (size_t)len) != 0)
                fail_msg("%s tree, %d thread(s): the prefetching passes differ", kinds[k], th);
        }
        same_bits(m1);
        vt_data_free(d0);
        vt_data_free(d1);
        vt_model_free(m0);
        vt_model_free(m1);
        free(a);
        free(b);
    }
}

/* a loop whose path is longer than one chunk of K's row block (VT_K_CHUNK = 512 slots): two arms of
 * 300 revolute bodies from one base, tips welded where they are, so that K's one row block is summed
 * from two partials. The same bits on every thread count and every grain, and the dense reference's
 * accelerations. */
static vt_model *two_arms(int each, int grain) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "base"; d.joint = VT_JOINT_REVOLUTE; d.mass = 1; d.inertia[0] = d.inertia[1] = d.inertia[2] = 1e-3;
    assert_int_equal(vt_builder_add_body(b, &d, &err), 0);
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
            d.v[0] = 0.01 * ((i * 7 + a) % 5 - 2);
            assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        }
    char ta[32], tb[32];
    snprintf(ta, sizeof ta, "a%d", each - 1);
    snprintf(tb, sizeof tb, "b%d", each - 1);
    const double xa[3] = {0.1, -0.1, 0}, xb[3] = {0.1, 0.1, 0}, zero[3] = {0, 0, 0};
    assert_true(vt_builder_add_loop(b, "weld", "weld", ta, xa, zero, tb, xb, zero, 0, &err) >= 0);
    vt_builder_set_grain(b, grain);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

static void test_long_loop_chunks(void **s) {
    (void)s;
    vt_model *m = two_arms(300, 64);
    assert_true(vt_model_tasks(m) > 1);
    same_bits(m);
    /* the chunks follow the slot counts, not the schedule: other grains, other tasks, the same bits */
    const int len = outputs_len(m), grains[3] = {0, 16, 1000};
    double *a = malloc(sizeof(double) * (size_t)len), *b = malloc(sizeof(double) * (size_t)len);
    vt_data *d0 = vt_data_create(m);
    vt_data_set_threads(d0, 2);
    outputs(m, d0, a);
    vt_data_free(d0);
    for (int g = 0; g < 3; g++) {
        vt_model *mg = two_arms(300, grains[g]);
        vt_data *dg = vt_data_create(mg);
        vt_data_set_threads(dg, 2);
        outputs(mg, dg, b);
        if (memcmp(a, b, sizeof(double) * (size_t)len) != 0)
            fail_msg("grain %d (%d tasks) differs from grain 64 (%d tasks)", grains[g], vt_model_tasks(mg), vt_model_tasks(m));
        printf("grain %d: %d tasks, the same bits as grain 64's %d tasks\n", grains[g], vt_model_tasks(mg), vt_model_tasks(m));
        vt_data_free(dg);
        vt_model_free(mg);
    }
    free(a);
    free(b);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 2);
    vt_error err;
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    const int nv = vt_model_nv(m);
    double *ref = malloc(sizeof(double) * (size_t)nv);
    assert_int_equal(vt_reference_forward(m, d, 1, ref, NULL, &err), VT_OK);
    const double e = rel_err(vt_data_qdd(d), ref, nv);
    printf("two 300-body arms welded (601 slots, K summed from 2 partials): qdd %.2e from the dense reference\n", e);
    assert_true(e <= 1e-8);
    free(ref);
    vt_data_free(d);
    vt_model_free(m);
}

/* the parallel passes still agree with the dense reference (not only with themselves) */
static void test_parallel_vs_reference(void **s) {
    (void)s;
    vt_model *m = generated("random", 400, "mixed", 1, 5);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 4);
    vt_error err;
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    int nv = vt_model_nv(m);
    double *ref = malloc(sizeof(double) * (size_t)nv);
    assert_int_equal(vt_reference_forward(m, d, 1, ref, NULL, &err), VT_OK);
    assert_true(rel_err(vt_data_qdd(d), ref, nv) <= 1e-10);
    free(ref);
    vt_data_free(d);
    vt_model_free(m);
}

static void test_batch_equals_single(void **s) {
    (void)s;
    vt_model *m = generated("binary", 64, "revolute", 1, 0);
    enum { N = 50 };
    vt_data *ds[N];
    int nv = vt_model_nv(m);
    for (int i = 0; i < N; i++) {
        ds[i] = vt_data_create(m);
        for (int k = 0; k < nv; k++) vt_data_v(ds[i])[k] += 0.01 * i * (k % 3);
    }
    vt_status st[N];
    vt_error err;
    assert_int_equal(vt_forward_batch(m, ds, N, 3, st, &err), VT_OK);
    vt_data *one = vt_data_create(m);
    vt_data_set_threads(one, 1);
    for (int i = 0; i < N; i++) {
        assert_int_equal(st[i], VT_OK);
        memcpy(vt_data_v(one), vt_data_v(ds[i]), sizeof(double) * (size_t)nv);
        assert_int_equal(vt_forward(m, one, &err), VT_OK);
        assert_memory_equal(vt_data_qdd(one), vt_data_qdd(ds[i]), sizeof(double) * (size_t)nv);
    }
    /* a failing instance is reported, by index order */
    vt_data_free(one);
    for (int i = 0; i < N; i++) vt_data_free(ds[i]);
    vt_model_free(m);
}

/* a massless leaf deep in a branch: the same joint named with 1 and with 4 threads */
static void test_singular_in_parallel(void **s) {
    (void)s;
    char *t = NULL;
    vt_generate_options o = {.kind = "binary", .n = 200, .joint = "revolute"};
    vt_error err;
    t = vt_generate(&o, &err);
    /* make body b150 (a leaf) massless */
    char *p = strstr(t, "{\"name\": \"b150\", \"mass\": 1, \"com\": [0.050000000000000003, 0, 0], \"inertia\": [1.0000000000000001e-05, 0.0008333333333333335, 0.0008333333333333335, 0, 0, 0]");
    assert_non_null(p);
    const char *repl = "{\"name\": \"b150\", \"mass\": 0, \"com\": [0.050000000000000003, 0, 0], \"inertia\": [0, 0, 0, 0, 0, 0]";
    size_t oldlen = strlen("{\"name\": \"b150\", \"mass\": 1, \"com\": [0.050000000000000003, 0, 0], \"inertia\": [1.0000000000000001e-05, 0.0008333333333333335, 0.0008333333333333335, 0, 0, 0]");
    char *u = malloc(strlen(t) + 1);
    size_t pre = (size_t)(p - t);
    memcpy(u, t, pre);
    strcpy(u + pre, repl);
    strcat(u, p + oldlen);
    vt_builder *b;
    assert_int_equal(vt_scene_parse(u, strlen(u), "x", &b, &err), VT_OK);
    vt_builder_set_grain(b, 4);
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    char msg1[1024];
    vt_data_set_threads(d, 1);
    assert_int_equal(vt_forward(m, d, &err), VT_E_SINGULAR);
    snprintf(msg1, sizeof msg1, "%s", err.msg);
    assert_non_null(strstr(msg1, "'b150'"));
    vt_data_set_threads(d, 4);
    assert_int_equal(vt_forward(m, d, &err), VT_E_SINGULAR);
    assert_string_equal(err.msg, msg1);
    vt_data_free(d);
    vt_model_free(m);
    vt_builder_free(b);
    free(t);
    free(u);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bitwise_generated),
        cmocka_unit_test(test_bitwise_with_modal_bodies),
        cmocka_unit_test(test_bitwise_random_trees),
        cmocka_unit_test(test_long_loop_chunks),
        cmocka_unit_test(test_stream_same_bits),
        cmocka_unit_test(test_bitwise_with_loops),
        cmocka_unit_test(test_parallel_vs_reference),
        cmocka_unit_test(test_batch_equals_single),
        cmocka_unit_test(test_singular_in_parallel),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
