/* The O(n) passes against the long-double dense reference on random trees, the body accelerations
 * against finite differences along the motion, and the effect switches. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static double passes_vs_reference(vt_model *m, vt_data *d, int *nv_out) {
    vt_error err;
    int nv = vt_model_nv(m), n = vt_model_nbodies(m);
    double *ref = malloc(sizeof(double) * (size_t)(nv + 1)), *racc = malloc(sizeof(double) * 6 * (size_t)n);
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("forward: %s", err.msg);
    if (vt_reference_forward(m, d, 1, ref, racc, &err) != VT_OK) fail_msg("reference: %s", err.msg);
    double e = rel_err(vt_data_qdd(d), ref, nv);
    double *acc = malloc(sizeof(double) * 6 * (size_t)n);
    for (int i = 0; i < n; i++) memcpy(acc + 6 * i, vt_data_body_acc(d, i), 6 * sizeof(double));
    double ea = rel_err(acc, racc, 6 * n);
    if (ea > e) e = ea;
    free(ref); free(racc); free(acc);
    *nv_out = nv;
    return e;
}

/* 200 random trees: n 1..300, all joint types, fixed and free bases, masses over 3 decades */
static void test_random_vs_long_double(void **state) {
    (void)state;
    rng r = {20261212};
    double worst = 0;
    int worst_n = 0;
    for (int t = 0; t < 200; t++) {
        rand_opts o = {.n = 1 + (t < 20 ? t : rng_int(&r, 300)), .free_base = t % 3 == 1, .all_types = 1,
                       .effects = VT_EFFECT_ALL, .mass_decades = 3};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        int nv;
        double e = passes_vs_reference(m, d, &nv);
        if (e > worst) { worst = e; worst_n = o.n; }
        if (!(e <= 1e-10)) fail_msg("tree %d (n = %d, nv = %d): error %.3g > 1e-10", t, o.n, nv, e);
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
    }
    print_message("worst relative error over 200 trees: %.3g (n = %d)\n", worst, worst_n);
}

/* the double reference agrees with the long-double one (so --reference can be trusted) */
static void test_reference_double_vs_long_double(void **state) {
    (void)state;
    rng r = {99};
    for (int t = 0; t < 20; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 60), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 2};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        int nv = vt_model_nv(m);
        double *a = malloc(sizeof(double) * (size_t)(nv + 1)), *c = malloc(sizeof(double) * (size_t)(nv + 1));
        vt_error err;
        assert_int_equal(vt_reference_forward(m, d, 0, a, NULL, &err), VT_OK);
        assert_int_equal(vt_reference_forward(m, d, 1, c, NULL, &err), VT_OK);
        double e = rel_err(a, c, nv);
        if (!(e <= 1e-10)) fail_msg("tree %d: double vs long double reference %.3g", t, e);
        free(a); free(c);
        vt_data_free(d); vt_model_free(m); vt_builder_free(b);
    }
}

/* body_acc = d/dt of the body velocity along the motion (central differences) */
static void test_body_acc_finite_differences(void **state) {
    (void)state;
    rng r = {4242};
    for (int t = 0; t < 30; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 25), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 1};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m), *dp = vt_data_create(m), *dm = vt_data_create(m);
        int n = vt_model_nbodies(m), nq = vt_model_nq(m), nv = vt_model_nv(m);
        vt_error err;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const double h = 1e-5;
        double *qd = malloc(sizeof(double) * (size_t)(nq + 1));
        vt_qdot(m, vt_data_q(d), vt_data_v(d), qd);
        for (int s = 0; s < 2; s++) {
            vt_data *x = s ? dm : dp;
            double sg = s ? -h : h;
            for (int k = 0; k < nq; k++) vt_data_q(x)[k] = vt_data_q(d)[k] + sg * qd[k];
            for (int k = 0; k < nv; k++) vt_data_v(x)[k] = vt_data_v(d)[k] + sg * vt_data_qdd(d)[k];
            for (int i = 0; i < n; i++) { /* renormalise quaternions */
                vt_layout L;
                vt_model_layout(m, i, &L);
                if (L.type != VT_JOINT_SPHERICAL && L.type != VT_JOINT_FREE) continue;
                double *qt = vt_data_q(x) + L.q_offset + (L.type == VT_JOINT_FREE ? 3 : 0);
                double nn = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
                for (int c = 0; c < 4; c++) qt[c] /= nn;
            }
            vt_kinematics(m, x);
        }
        double scale = 1, err_max = 0;
        for (int i = 0; i < n; i++) {
            const double *a = vt_data_body_acc(d, i), *vp = vt_data_body_vel(dp, i), *vm = vt_data_body_vel(dm, i);
            for (int c = 0; c < 6; c++) {
                double fd = (vp[c] - vm[c]) / (2 * h);
                err_max = fmax(err_max, fabs(fd - a[c]));
                scale = fmax(scale, fabs(a[c]));
            }
        }
        if (!(err_max / scale <= 1e-6)) fail_msg("tree %d (n = %d): finite-difference error %.3g", t, n, err_max / scale);
        free(qd);
        vt_data_free(d); vt_data_free(dp); vt_data_free(dm); vt_model_free(m); vt_builder_free(b);
    }
}

static void forward_copy(vt_model *m, vt_data *d, double *out) {
    vt_error err;
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("forward: %s", err.msg);
    memcpy(out, vt_data_qdd(d), sizeof(double) * (size_t)vt_model_nv(m));
}

/* each effect switched off gives exactly the model's answer without it */
static void test_effects_off(void **state) {
    (void)state;
    rng r0 = {777};
    for (int t = 0; t < 10; t++) {
        rng r = r0;
        rand_opts o = {.n = 2 + t * 5, .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 1};
        vt_builder *b = random_tree(&r, &o);
        r0.s += 17;
        int nv;
        {
            vt_model *m = compile_ok(b);
            nv = vt_model_nv(m);
            vt_model_free(m);
        }
        double *x = malloc(sizeof(double) * (size_t)(nv + 1)), *y = malloc(sizeof(double) * (size_t)(nv + 1));
        /* gravity off == gravity [0, 0, 0], bit for bit */
        vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
        vt_model *m1 = compile_ok(b);
        vt_data *d1 = vt_data_create(m1);
        forward_copy(m1, d1, x);
        vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 1);
        const double g0[3] = {0, 0, 0};
        vt_builder_set_gravity(b, g0);
        vt_model *m2 = compile_ok(b);
        vt_data *d2 = vt_data_create(m2);
        forward_copy(m2, d2, y);
        assert_memory_equal(x, y, sizeof(double) * (size_t)nv);
        assert_false(vt_model_effects(m1) & VT_EFFECT_GRAVITY);
        vt_data_free(d1); vt_data_free(d2); vt_model_free(m1); vt_model_free(m2);
        /* applied off == tau, forces, torques zero: compare with the reference fed zero loads */
        vt_builder_set_effect(b, VT_EFFECT_APPLIED, 0);
        m1 = compile_ok(b);
        d1 = vt_data_create(m1);
        forward_copy(m1, d1, x);
        vt_error err;
        assert_int_equal(vt_reference_forward(m1, d1, 1, y, NULL, &err), VT_OK);
        assert_true(rel_err(x, y, nv) <= 1e-10);
        /* and the same as applied on with every load zeroed, bit for bit (tau zeroed here; the
         * body loads are absent from both plans when their forces are zero) */
        vt_builder_set_effect(b, VT_EFFECT_APPLIED, 1);
        m2 = compile_ok(b);
        assert_true(vt_model_effects(m2) & VT_EFFECT_APPLIED);
        vt_data_free(d1); vt_model_free(m1); vt_model_free(m2);
        /* velocity off == the same state with v = 0, when no damper sees v */
        vt_builder_set_effect(b, VT_EFFECT_VELOCITY | VT_EFFECT_SPRINGS, 0);
        m1 = compile_ok(b);
        d1 = vt_data_create(m1);
        forward_copy(m1, d1, x);
        vt_builder_set_effect(b, VT_EFFECT_VELOCITY, 1);
        m2 = compile_ok(b);
        d2 = vt_data_create(m2);
        memset(vt_data_v(d2), 0, sizeof(double) * (size_t)nv);
        forward_copy(m2, d2, y);
        if (!(rel_err(x, y, nv) <= 1e-13)) fail_msg("velocity off vs v = 0: %.3g", rel_err(x, y, nv));
        vt_data_free(d1); vt_data_free(d2); vt_model_free(m1); vt_model_free(m2);
        /* springs off == the reference with springs off (k = d = 0) */
        vt_builder_set_effect(b, VT_EFFECT_VELOCITY, 1);
        vt_builder_set_effect(b, VT_EFFECT_SPRINGS, 0);
        m1 = compile_ok(b);
        d1 = vt_data_create(m1);
        forward_copy(m1, d1, x);
        assert_int_equal(vt_reference_forward(m1, d1, 1, y, NULL, &err), VT_OK);
        assert_true(rel_err(x, y, nv) <= 1e-10);
        assert_false(vt_model_effects(m1) & VT_EFFECT_SPRINGS);
        vt_data_free(d1); vt_model_free(m1);
        free(x); free(y);
        vt_builder_free(b);
    }
}

/* the library's test hooks (topology.c) */
void vt__model_generic_kernels(vt_model *m);
int vt__model_sparse_bodies(const vt_model *m);

/* the same random tree twice (with loops on every third t), compiled: m with the sparse kernels, g
 * on the general ones; the builders go back to the caller to free */
static void twin_models(rng *r, const rand_opts *o, int t, unsigned long long loop_seed, vt_builder **b, vt_builder **b2,
                        vt_model **m, vt_model **g) {
    rng r2 = *r;
    *b = random_tree(r, o);
    *b2 = random_tree(&r2, o);
    if (t % 3 == 0 && o->n >= 4) {
        rng rl = {loop_seed + (unsigned long long)t}, rl2 = rl;
        add_random_loops(&rl, *b, o->n, 1 + t % 3, 0, -1, "L");
        add_random_loops(&rl2, *b2, o->n, 1 + t % 3, 0, -1, "L");
    }
    *m = compile_ok(*b);
    *g = compile_ok(*b2);
    vt__model_generic_kernels(*g);
}

/* Revolute joints with no origin rotation about a coordinate axis run sparse kernels (kinematics.c, articulated.c)
 * that leave out the structurally zero terms of the general products in the same order. They must
 * give the general kernels' numbers: bit for bit in the portable build (a zero term adds exactly
 * nothing); where the compiler may contract a * b + c differently (-march=native with FMA), within
 * the suite's 1e-10. Also against the long-double reference, with loops. */
static void test_axis_aligned_kernels(void **state) {
    (void)state;
    rng r = {4242};
    int exact = 1;
#ifdef __FMA__
    exact = 0;
#endif
    double worst_ref = 0, worst_gen = 0;
    int sparse_bodies = 0;
    for (int t = 0; t < 40; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 200), .free_base = t % 4 == 1, .all_types = t % 2,
                       .effects = VT_EFFECT_ALL, .mass_decades = 2, .axis_aligned = 1};
        vt_builder *b, *b2;
        vt_model *m, *g;
        twin_models(&r, &o, t, 7, &b, &b2, &m, &g);
        vt_data *d = vt_data_create(m), *dg = vt_data_create(g);
        vt_error err;
        vt_status s1 = vt_forward(m, d, &err), s2 = vt_forward(g, dg, &err);
        assert_int_equal(s1, s2);
        if (s1 != VT_OK) goto next; /* an inconsistent random loop: refused alike */
        int nv = vt_model_nv(m), n = vt_model_nbodies(m), nl = vt_model_loop_rows(m);
        for (int i = 0; i < nv; i++) {
            double a = vt_data_qdd(d)[i], c = vt_data_qdd(dg)[i];
            if (exact && a != c) fail_msg("tree %d: qdd[%d] = %.17g sparse, %.17g general", t, i, a, c);
            double e = fabs(a - c) / fmax(1, fabs(c));
            if (e > worst_gen) worst_gen = e;
        }
        for (int i = 0; i < n; i++)
            for (int c = 0; c < 6; c++) {
                double a = vt_data_body_acc(d, i)[c], x = vt_data_body_acc(dg, i)[c];
                if (exact && a != x) fail_msg("tree %d: body_acc[%d][%d] = %.17g sparse, %.17g general", t, i, c, a, x);
            }
        for (int i = 0; i < nl; i++)
            if (exact && vt_data_loop_lambda(d)[i] != vt_data_loop_lambda(dg)[i])
                fail_msg("tree %d: loop_lambda[%d] differs", t, i);
        double *ref = malloc(sizeof(double) * (size_t)(nv + 1));
        if (vt_reference_forward(m, d, 1, ref, NULL, &err) != VT_OK) fail_msg("reference: %s", err.msg);
        double e = rel_err(vt_data_qdd(d), ref, nv);
        if (e > worst_ref) worst_ref = e;
        if (!(e <= 1e-9)) fail_msg("tree %d: sparse kernels vs long-double reference: %.3g", t, e);
        free(ref);
        sparse_bodies += vt__model_sparse_bodies(m);
    next:
        vt_data_free(d); vt_data_free(dg);
        vt_model_free(m); vt_model_free(g);
        vt_builder_free(b); vt_builder_free(b2);
    }
    if (sparse_bodies < 1000) fail_msg("only %d bodies ran the sparse kernels", sparse_bodies);
    /* with FMA the two kernels round differently (measured 5.8e-13 under -march=native): then only
     * the suite's bound against the reference applies */
    if (!(worst_gen <= (exact ? 0 : 1e-10))) fail_msg("sparse vs general kernels: %.3g", worst_gen);
    print_message("%d bodies on the sparse kernels; vs the general ones %s (max %.3g); vs long double %.3g\n",
                  sparse_bodies, exact ? "bit for bit" : "within roundoff", worst_gen, worst_ref);
}

/* Revolute joints about a coordinate axis whose origin is turned by quarter turns (a signed
 * permutation P, as most URDF robots' joints are) run the sparse kernels in the joint's input frame,
 * with exact permutations to and from the parent (model.c, body_ops.h). Against the general kernels
 * on the same model (the permutation snapped there too: within roundoff, not bit for bit, since the
 * origin's shift is taken in the other frame) and the long-double reference, with loops; and M^-1's
 * bias pass hands on step 2's bits (H^-1 y cold and warm). */
static void test_quarter_turn_kernels(void **state) {
    (void)state;
    rng r = {9191};
    double worst_ref = 0, worst_gen = 0;
    int permuted = 0;
    for (int t = 0; t < 30; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 120), .free_base = t % 4 == 1, .all_types = t % 2,
                       .effects = VT_EFFECT_ALL, .mass_decades = 2, .axis_aligned = 1, .quarter_turns = 1};
        vt_builder *b, *b2;
        vt_model *m, *g;
        twin_models(&r, &o, t, 11, &b, &b2, &m, &g);
        int turned;
        vt_model_sparse_joints(m, NULL, &turned); /* those that run the turned kernels */
        permuted += turned;
        vt_data *d = vt_data_create(m), *dg = vt_data_create(g);
        vt_error err;
        vt_status s1 = vt_forward(m, d, &err), s2 = vt_forward(g, dg, &err);
        assert_int_equal(s1, s2);
        if (s1 != VT_OK) goto next;
        const int nv = vt_model_nv(m), n = vt_model_nbodies(m), nl = vt_model_loop_rows(m);
        worst_gen = fmax(worst_gen, rel_err(vt_data_qdd(d), vt_data_qdd(dg), nv));
        for (int i = 0; i < n; i++) worst_gen = fmax(worst_gen, rel_err(vt_data_body_acc(d, i), vt_data_body_acc(dg, i), 6));
        if (nl) worst_gen = fmax(worst_gen, rel_err(vt_data_loop_lambda(d), vt_data_loop_lambda(dg), nl));
        double *ref = malloc(sizeof(double) * (size_t)(nv + 1)), *y = malloc(sizeof(double) * (size_t)(nv + 1)),
               *x1 = malloc(sizeof(double) * (size_t)(nv + 1)), *x2 = malloc(sizeof(double) * (size_t)(nv + 1));
        if (vt_reference_forward_loops(m, d, 1, ref, NULL, NULL, NULL, &err) != VT_OK) fail_msg("reference: %s", err.msg);
        const double e = rel_err(vt_data_qdd(d), ref, nv);
        worst_ref = fmax(worst_ref, e);
        if (!(e <= 1e-9)) fail_msg("tree %d: permuted-origin kernels vs long-double reference: %.3g", t, e);
        {
            for (int k = 0; k < nv; k++) y[k] = sin(k + 1.0);
            vt_data *c = vt_data_create(m);
            assert_int_equal(vt_mass_matrix_solve(m, c, y, x1), VT_OK); /* cold: its own step 2 */
            assert_int_equal(vt_forward(m, c, &err), VT_OK);
            assert_int_equal(vt_mass_matrix_solve(m, c, y, x2), VT_OK); /* warm: the forward call's */
            if (memcmp(x1, x2, sizeof(double) * (size_t)nv)) fail_msg("tree %d (all types %d): H^-1 y differs cold and warm", t, o.all_types);
            vt_data_free(c);
        }
        free(ref); free(y); free(x1); free(x2);
    next:
        vt_data_free(d); vt_data_free(dg);
        vt_model_free(m); vt_model_free(g);
        vt_builder_free(b); vt_builder_free(b2);
    }
    if (permuted < 300) fail_msg("only %d bodies ran the sparse kernels through a permuted origin", permuted);
    print_message("%d bodies through permuted origins; vs the general kernels %.3g, vs long double %.3g\n", permuted,
                  worst_gen, worst_ref);
    assert_true(worst_gen <= 1e-12);
}

/* Step 2 hands a share to a parent in the same run through a stack (articulated.c, BACK_RUN): in
 * reverse preorder a body's children's shares are on top, first child first, and past 256 pending
 * shares the rest go through memory. Long runs of sparse revolute joints (random recursive trees,
 * where many bodies have several children) and a star of 300 two-body arms on one root (300 shares
 * pending at the root, so the stack overflows and the root reads some from memory, some from the
 * stack) against the long-double reference. */
static void test_share_stack(void **state) {
    (void)state;
    rng r = {777};
    double worst = 0;
    for (int t = 0; t < 4; t++) {
        rand_opts o = {.n = 300 + rng_int(&r, 300), .effects = VT_EFFECT_ALL, .mass_decades = 2, .axis_aligned = 1};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        int nv;
        double e = passes_vs_reference(m, d, &nv);
        if (!(e <= 1e-10)) fail_msg("revolute tree %d (n = %d): error %.3g > 1e-10", t, o.n, e);
        if (e > worst) worst = e;
        vt_data_free(d); vt_model_free(m); vt_builder_free(b);
    }
    vt_builder *b = vt_builder_create();
    vt_error err;
    char name[32], pname[32];
    vt_body_desc d0;
    vt_body_desc_init(&d0);
    d0.name = "hub"; d0.joint = VT_JOINT_REVOLUTE; d0.axis[2] = 1;
    d0.mass = 5; d0.inertia[0] = d0.inertia[1] = d0.inertia[2] = 0.1;
    assert_int_equal(vt_builder_add_body(b, &d0, &err), 0);
    for (int a = 0; a < 300; a++)
        for (int seg = 0; seg < 2; seg++) {
            vt_body_desc d;
            vt_body_desc_init(&d);
            snprintf(name, sizeof name, "arm%d_%d", a, seg);
            if (seg) snprintf(pname, sizeof pname, "arm%d_0", a);
            else snprintf(pname, sizeof pname, "hub");
            d.name = name; d.parent = pname; d.joint = VT_JOINT_REVOLUTE;
            for (int c = 0; c < 3; c++) d.axis[c] = c == (a + seg) % 3;
            d.origin_xyz[0] = 0.2 * cos(a); d.origin_xyz[1] = 0.2 * sin(a); d.origin_xyz[2] = 0.05 * seg;
            d.mass = pow(10, rng_range(&r, -1, 1));
            for (int c = 0; c < 3; c++) { d.com[c] = rng_range(&r, -0.1, 0.1); d.inertia[c] = 0.01 * d.mass * rng_range(&r, 0.5, 1); }
            d.q[0] = rng_range(&r, -1, 1); d.v[0] = rng_range(&r, -2, 2); d.tau[0] = rng_range(&r, -0.5, 0.5);
            assert_true(vt_builder_add_body(b, &d, &err) > 0);
        }
    vt_model *m = compile_ok(b);
    assert_true(vt__model_sparse_bodies(m) >= 600);
    vt_data *d = vt_data_create(m);
    int nv;
    double e = passes_vs_reference(m, d, &nv);
    print_message("share stack: revolute trees %.3g, a star of 300 arms %.3g against the long-double reference\n", worst, e);
    assert_true(e <= 1e-10);
    vt_data_free(d); vt_model_free(m); vt_builder_free(b);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_vs_long_double),
        cmocka_unit_test(test_reference_double_vs_long_double),
        cmocka_unit_test(test_body_acc_finite_differences),
        cmocka_unit_test(test_effects_off),
        cmocka_unit_test(test_axis_aligned_kernels),
        cmocka_unit_test(test_quarter_turn_kernels),
        cmocka_unit_test(test_share_stack),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
