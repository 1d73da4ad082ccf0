/* Cut joints: the O(n) passes with loops against the long-double dense reference on random looped
 * systems; phi_ddot = 0 along the motion by finite differences; four-bars (spatial, planar with
 * redundant hinge rows), a parallelogram closed twice, a closed chain of 50 bodies, near-toggle
 * four-bars, and the loop wrenches as external loads on the cut system. */
#include "testutil.h"
#include "internal.h" /* loop_eigen_only: the rank-deficient solve by eigenvalues, to compare */
#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- random looped systems -------------------------------------------------------------- */
static vt_builder *random_looped(rng *r, int n, int nloops, int free_base) {
    rand_opts o = {.n = n, .free_base = free_base, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 2};
    vt_builder *b = random_tree(r, &o);
    add_random_loops(r, b, n, nloops, 1, -1, "L");
    return b;
}

static void test_random_looped_vs_long_double(void **s) {
    (void)s;
    rng r = {8080};
    int compared = 0, refused = 0, attempts = 0, illcond = 0, disagree = 0;
    double worst = 0;
    while (compared < 100 && attempts < 600) {
        attempts++;
        int n = 2 + (attempts < 40 ? rng_int(&r, 30) : rng_int(&r, 299));
        int nl = 1 + rng_int(&r, 20);
        if (nl > n) nl = n;
        vt_builder *b = random_looped(&r, n, nl, attempts % 2);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        vt_error err, err2;
        int nv = vt_model_nv(m);
        double *ref = malloc(sizeof(double) * (size_t)(nv + 1));
        vt_status st = vt_forward(m, d, &err);
        vt_status st2 = vt_reference_forward(m, d, 1, ref, NULL, &err2);
        if (st == VT_OK && st2 == VT_OK && vt_data_loop_condition(d) > 1e6) {
            /* an ill-conditioned K (random ends at random states can nearly align constraints): the
             * error bound scales with the condition; counted apart, the hard-case suite's business */
            double e = rel_err(vt_data_qdd(d), ref, nv);
            if (!(e <= 1e-15 * vt_data_loop_condition(d) * 100)) fail_msg("system %d: error %.3g with cond(K) %.3g", attempts, e, vt_data_loop_condition(d));
            illcond++;
        } else if (st == VT_OK && st2 == VT_OK) {
            double e = rel_err(vt_data_qdd(d), ref, nv);
            if (e > worst) worst = e;
            if (!(e <= 1e-9)) {
                double *r0 = malloc(sizeof(double) * (size_t)(nv + 1));
                vt_reference_forward(m, d, 0, r0, NULL, &err2);
                fail_msg("system %d (n = %d, %d loops, rank %d of %d): error %.3g (double reference: %.3g)", attempts, n, nl,
                         vt_data_loop_rank(d), vt_model_loop_rows(m), e, rel_err(r0, ref, nv));
            }
            compared++;
        } else {
            /* random loops can over-constrain a few joints inconsistently: both methods must say so */
            refused++;
            if (st == VT_OK || st2 == VT_OK) { /* a borderline rank decision: both solvers near the tolerance */
                print_message("system %d: O(n) '%s', reference '%s'\n", attempts, st == VT_OK ? "ok" : err.msg,
                              st2 == VT_OK ? "ok" : err2.msg);
                disagree++;
            } else {
                assert_int_equal(st, VT_E_SINGULAR);
                assert_non_null(strstr(err.msg, "loop"));
            }
        }
        free(ref);
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
    }
    print_message("%d looped systems compared (worst %.3g), %d more with cond(K) > 1e6, %d refused as inconsistent "
                  "(%d of them by one solver only)\n", compared, worst, illcond, refused, disagree);
    assert_true(compared >= 100);
    assert_true(disagree <= 3);
}

/* phi_dot = C v by differences of phi, and phi_ddot = 0 by differences of phi_dot, along the motion */
static void test_phi_ddot_zero(void **s) {
    (void)s;
    rng r = {606};
    int checked = 0;
    for (int t = 0; t < 60 && checked < 25; t++) {
        int n = 3 + rng_int(&r, 20);
        vt_builder *b = random_looped(&r, n, 1 + rng_int(&r, 3), t % 2);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m), *x = vt_data_create(m);
        vt_error err;
        /* phi_ddot = 0 is exact for a regular K; redundant sets are the four-bar tests' business */
        if (vt_forward(m, d, &err) != VT_OK || vt_data_loop_rank(d) < vt_model_loop_rows(m)) goto next;
        int nq = vt_model_nq(m), nv = vt_model_nv(m), rows = vt_model_loop_rows(m);
        double *qd = malloc(sizeof(double) * (size_t)(nq + 1));
        double *ph[2], *pd[2], *pd0 = malloc(sizeof(double) * (size_t)rows);
        for (int k = 0; k < 2; k++) { ph[k] = malloc(sizeof(double) * (size_t)rows); pd[k] = malloc(sizeof(double) * (size_t)rows); }
        vt_qdot(m, vt_data_q(d), vt_data_v(d), qd);
        vt_loop_rates(m, d, NULL, pd0);
        const double h = 1e-5;
        for (int k = 0; k < 2; k++) {
            double sg = k ? -h : h;
            memcpy(vt_data_q(x), vt_data_q(d), sizeof(double) * (size_t)nq);
            vt_integrate_q(m, vt_data_q(x), vt_data_v(d), sg); /* q(t +- h) to first order */
            for (int c = 0; c < nv; c++) vt_data_v(x)[c] = vt_data_v(d)[c] + sg * vt_data_qdd(d)[c];
            vt_loop_rates(m, x, ph[k], pd[k]);
        }
        double scale = 1, e1 = 0, e2 = 0;
        for (int i = 0; i < rows; i++) {
            scale = fmax(scale, fabs(pd0[i]));
            e1 = fmax(e1, fabs((ph[0][i] - ph[1][i]) / (2 * h) - pd0[i]));
            e2 = fmax(e2, fabs((pd[0][i] - pd[1][i]) / (2 * h)));
        }
        /* the scale of phi_ddot's terms: |C| |v_dot| ~ the largest body acceleration */
        double ascale = 1;
        for (int i = 0; i < vt_model_nbodies(m); i++)
            for (int c = 0; c < 6; c++) ascale = fmax(ascale, fabs(vt_data_body_acc(d, i)[c]));
        if (!(e1 / scale <= 1e-6)) fail_msg("system %d: phi_dot vs differences %.3g", t, e1 / scale);
        if (!(e2 / ascale <= 1e-6)) fail_msg("system %d: phi_ddot %.3g (scale %.3g), rank %d of %d", t, e2, ascale, vt_data_loop_rank(d), rows);
        checked++;
        free(qd); free(pd0);
        for (int k = 0; k < 2; k++) { free(ph[k]); free(pd[k]); }
    next:
        vt_data_free(d); vt_data_free(x); vt_model_free(m); vt_builder_free(b);
    }
    assert_true(checked >= 25);
}

/* ---- four-bars ----------------------------------------------------------------------------- */
/* planar four-bar in the xy plane: ground O-D (length g), crank OA (a), coupler AB (c), rocker DB
 * (r), all revolute about z; the coupler's tip closed onto the rocker's tip by `type` (twice when
 * `twice`). theta: crank angle. Velocities from a crank rate 1.3, consistent with the closure. */
static vt_model *four_bar(double g, double a, double c, double rr, double theta, const char *type, int twice,
                          double *rates_out, vt_builder **bout) {
    double A[2] = {a * cos(theta), a * sin(theta)}, D[2] = {g, 0};
    double dx = D[0] - A[0], dy = D[1] - A[1], dd = sqrt(dx * dx + dy * dy);
    double l = (c * c - rr * rr + dd * dd) / (2 * dd), hh = sqrt(fmax(0, c * c - l * l));
    double B[2] = {A[0] + l * dx / dd - hh * dy / dd, A[1] + l * dy / dd + hh * dx / dd};
    double phc = atan2(B[1] - A[1], B[0] - A[0]), phr = atan2(B[1] - D[1], B[0] - D[0]);
    /* rates: crank w1, coupler w2 (absolute), rocker w3 from the closure's velocity equations */
    double w1 = 1.3;
    double vA[2] = {-a * sin(theta) * w1, a * cos(theta) * w1};
    double ec[2] = {-c * sin(phc), c * cos(phc)}, er[2] = {-rr * sin(phr), rr * cos(phr)};
    /* vA + w2 ec = w3 er */
    double det = ec[0] * (-er[1]) - (-er[0]) * ec[1];
    double w2 = (-vA[0] * (-er[1]) - (-er[0]) * (-vA[1])) / det;
    double w3 = (ec[0] * (-vA[1]) - (-vA[0]) * ec[1]) / det;
    vt_builder *b = vt_builder_create();
    vt_error err;
    const double lens[3] = {a, c, rr};
    double qs[3] = {theta, phc - theta, phr}, vs[3] = {w1, w2 - w1, w3}, ox[3] = {0, a, g};
    for (int i = 0; i < 3; i++) {
        vt_body_desc d;
        four_bar_link(&d, i, lens[i], ox[i], qs[i], vs[i]);
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    double g3[3] = {0, -9.81, 0}; /* gravity in the plane */
    vt_builder_set_gravity(b, g3);
    double xa[3] = {c, 0, 0}, xb[3] = {rr, 0, 0};
    for (int t = 0; t < (twice ? 2 : 1); t++)
        if (vt_builder_add_loop(b, t ? "again" : "close", type, "coupler", xa, NULL, "rocker", xb, NULL, 1, &err) < 0)
            fail_msg("%s", err.msg);
    if (rates_out) { rates_out[0] = w1; rates_out[1] = w2; rates_out[2] = w3; }
    vt_model *m = compile_ok(b);
    if (bout) *bout = b;
    else vt_builder_free(b);
    return m;
}

static void forward_ok(vt_model *m, vt_data *d) {
    vt_error err;
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("%s", err.msg);
}

static void check_reference(vt_model *m, vt_data *d, double tol) {
    vt_error err;
    int nv = vt_model_nv(m);
    double ref[64];
    assert_true(nv <= 64);
    assert_int_equal(vt_reference_forward(m, d, 1, ref, NULL, &err), VT_OK);
    double e = rel_err(vt_data_qdd(d), ref, nv);
    if (!(e <= tol)) fail_msg("against the reference: %.3g", e);
}

/* spatial four-bar: the same linkage with the rocker's axis tilted, closed by a ball */
static void test_spatial_four_bar(void **s) {
    (void)s;
    vt_builder *b;
    vt_model *m0 = four_bar(1.0, 0.4, 1.2, 0.8, 0.7, "ball", 0, NULL, &b);
    vt_model_free(m0);
    vt_builder_free(b);
    /* tilt: build again by hand with a rocker axis out of the plane */
    vt_builder *bb = vt_builder_create();
    vt_error err;
    const char *names[3] = {"crank", "coupler", "rocker"}, *parents[3] = {"world", "crank", "world"};
    for (int i = 0; i < 3; i++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = names[i];
        d.parent = parents[i];
        d.mass = 1 + i;
        d.com[0] = 0.3;
        d.inertia[0] = 1e-3; d.inertia[1] = d.inertia[2] = 0.05;
        d.joint = i == 1 ? VT_JOINT_SPHERICAL : VT_JOINT_REVOLUTE;
        d.axis[0] = i == 2 ? 0.3 : 0; d.axis[1] = 0; d.axis[2] = 1;
        if (i == 1) { d.origin_xyz[0] = 0.4; d.q[0] = 1; }
        if (i == 2) d.origin_xyz[0] = 1.0;
        d.q[0] = i == 1 ? 1 : 0.3 * i + 0.5;
        d.v[0] = 0.7 - 0.2 * i;
        if (vt_builder_add_body(bb, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    double xa[3] = {1.1, 0, 0}, xb[3] = {0.7, 0, 0};
    assert_true(vt_builder_add_loop(bb, "ball", "ball", "coupler", xa, NULL, "rocker", xb, NULL, 1, &err) >= 0);
    vt_model *m = compile_ok(bb);
    vt_data *d = vt_data_create(m);
    forward_ok(m, d);
    assert_int_equal(vt_data_loop_rank(d), 3);
    assert_string_equal(vt_data_loop_solver(d), "cholesky");
    check_reference(m, d, 1e-10);
    /* the bound settled the rank, so the condition estimate is formed when asked for, from the factor
     * the solve left: dpocon's number on K's own factor (as the solve formed it before), the same on
     * a second query, and K's eigenvalue ratio within the estimate's looseness (K row-major is its
     * upper triangle, so column-major its lower: the solve's storage) */
    const double cond = vt_data_loop_condition(d);
    assert_true(isnan(d->k_cond));
    assert_true(vt_data_loop_condition(d) == cond);
    double K[9], Kc[9], ev[3], rc = 0;
    memcpy(K, d->K, sizeof K);
    memcpy(Kc, d->K, sizeof K);
    const double anorm = LAPACKE_dlansy(LAPACK_COL_MAJOR, '1', 'L', 3, K, 3);
    assert_int_equal(LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'L', 3, K, 3), 0);
    assert_int_equal(LAPACKE_dpocon(LAPACK_COL_MAJOR, 'L', 3, K, 3, anorm, &rc), 0);
    assert_int_equal(LAPACKE_dsyev(LAPACK_COL_MAJOR, 'N', 'L', 3, Kc, 3, ev), 0);
    print_message("four-bar ball: cond %.6e, dpocon on K %.6e, eigenvalue ratio %.3e\n", cond, 1 / rc, ev[2] / ev[0]);
    assert_true(fabs(cond * rc - 1) <= 1e-12);
    assert_true(cond > 0.1 * ev[2] / ev[0] && cond < 100 * ev[2] / ev[0]);
    vt_data_free(d); vt_model_free(m); vt_builder_free(bb);
}

/* planar four-bar closed by a hinge: rows z_a.x_b, z_a.y_b and the ball's z row are redundant in
 * the plane (rank 2 of 5); the accelerations equal those of the ball closure (rank 2 of 3) and of
 * the reference; the rocker follows the closure's kinematics */
static void test_planar_four_bar_redundant(void **s) {
    (void)s;
    double w[3];
    vt_model *mh = four_bar(1.0, 0.4, 1.2, 0.8, 0.7, "hinge", 0, w, NULL);
    vt_model *mb = four_bar(1.0, 0.4, 1.2, 0.8, 0.7, "ball", 0, NULL, NULL);
    vt_data *dh = vt_data_create(mh), *db = vt_data_create(mb);
    forward_ok(mh, dh);
    forward_ok(mb, db);
    assert_int_equal(vt_data_loop_rank(dh), 2);
    assert_int_equal(vt_data_loop_rank(db), 2);
    assert_string_equal(vt_data_loop_solver(dh), "pivoted cholesky, certified rank");
    assert_true(rel_err(vt_data_qdd(dh), vt_data_qdd(db), 3) <= 1e-10);
    check_reference(mh, dh, 1e-10);
    /* the minimum-norm multipliers carry nothing on the redundant rows */
    const double *lh = vt_data_loop_lambda(dh);
    for (int i = 2; i < 5; i++) assert_true(fabs(lh[i]) <= 1e-9 * (fabs(lh[0]) + fabs(lh[1])));
    vt_data_free(dh); vt_data_free(db); vt_model_free(mh); vt_model_free(mb);
}

/* a parallelogram closed twice by the same ball: the rank stays 2, accelerations as closed once */
static void test_parallelogram_closed_twice(void **s) {
    (void)s;
    vt_model *m2 = four_bar(1.0, 0.5, 1.0, 0.5, 1.1, "ball", 1, NULL, NULL);
    vt_model *m1 = four_bar(1.0, 0.5, 1.0, 0.5, 1.1, "ball", 0, NULL, NULL);
    vt_data *d2 = vt_data_create(m2), *d1 = vt_data_create(m1);
    forward_ok(m2, d2);
    forward_ok(m1, d1);
    assert_int_equal(vt_model_loop_rows(m2), 6);
    assert_int_equal(vt_data_loop_rank(d2), 2);
    assert_true(rel_err(vt_data_qdd(d2), vt_data_qdd(d1), 3) <= 1e-10);
    /* the two identical loops share the load equally (minimum norm) */
    const double *l2 = vt_data_loop_lambda(d2), *l1 = vt_data_loop_lambda(d1);
    for (int i = 0; i < 3; i++) assert_true(fabs(l2[i] - 0.5 * l1[i]) <= 1e-9 * (1 + fabs(l1[i])));
    vt_data_free(d2); vt_data_free(d1); vt_model_free(m2); vt_model_free(m1);
}

/* forward on d with the rank-deficient K solved by pivoted Cholesky, then by eigenvalues: the same
 * rank and minimum-norm multipliers, and both sets of accelerations as near the long-double
 * reference as K's condition allows; the worst errors over that allowance into *eq, the multipliers'
 * difference into *el */
static void pivoted_vs_eigen(vt_model *m, vt_data *d, const char *what, double *eq, double *el) {
    const int nv = vt_model_nv(m), r = vt_model_loop_rows(m);
    double *q1 = malloc(sizeof(double) * (size_t)(2 * nv + r)), *ref = q1 + nv + r;
    vt_error err;
    d->loop_eigen_only = 0;
    forward_ok(m, d);
    const int rank = vt_data_loop_rank(d);
    assert_true(rank < r);
    assert_string_equal(vt_data_loop_solver(d), "pivoted cholesky, certified rank");
    memcpy(q1, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    memcpy(q1 + nv, vt_data_loop_lambda(d), sizeof(double) * (size_t)r);
    const double cond = vt_data_loop_condition(d);
    assert_true(vt_data_loop_condition(d) == cond);
    assert_int_equal(vt_reference_forward(m, d, 1, ref, NULL, &err), VT_OK);
    d->loop_eigen_only = 1;
    forward_ok(m, d);
    assert_string_equal(vt_data_loop_solver(d), "eigen");
    assert_int_equal(vt_data_loop_rank(d), rank);
    const double allow = fmax(1e-13, 1e-15 * vt_data_loop_condition(d) * 100);
    const double ep = rel_err(q1, ref, nv), ee = rel_err(vt_data_qdd(d), ref, nv);
    const double dl = rel_err(q1 + nv, vt_data_loop_lambda(d), r);
    print_message("%-34s rank %2d of %d, cond %.1e (eigen %.1e): qdd error %.1e pivoted, %.1e eigen; lambda differ by %.1e\n",
                  what, rank, r, cond, vt_data_loop_condition(d), ep, ee, dl);
    /* the pivoted estimate is formed when asked for, from the factor the solve left: the same
     * number on a second query, and the eigenvalue ratio within the estimate's looseness */
    assert_true(isfinite(cond));
    assert_true(cond > 0.1 * vt_data_loop_condition(d) && cond < 100 * vt_data_loop_condition(d));
    *eq = fmax(*eq, fmax(ep, ee) / allow);
    *el = fmax(*el, dl / fmax(1e-6, 1e-15 * vt_data_loop_condition(d) * 100));
    d->loop_eigen_only = 0;
    free(q1);
}

/* Redundant loops solved without K's eigenvalues: the pivoted Cholesky's certified rank and its
 * minimum-norm multipliers equal the eigen-decomposition's on the planar four-bar closed by a hinge,
 * the parallelogram closed twice, and random trees of 20 to 200 bodies anchored to the world at
 * 4 to 10 bodies each (rows shared by the anchors' common joints) */
static void test_pivoted_matches_eigen(void **s) {
    (void)s;
    double eq = 0, el = 0;
    vt_model *mh = four_bar(1.0, 0.4, 1.2, 0.8, 0.7, "hinge", 0, NULL, NULL);
    vt_model *m2 = four_bar(1.0, 0.5, 1.0, 0.5, 1.1, "ball", 1, NULL, NULL);
    vt_data *dh = vt_data_create(mh), *d2 = vt_data_create(m2);
    pivoted_vs_eigen(mh, dh, "four-bar closed by a hinge", &eq, &el);
    pivoted_vs_eigen(m2, d2, "parallelogram closed twice", &eq, &el);
    vt_data_free(dh); vt_data_free(d2); vt_model_free(mh); vt_model_free(m2);
    const int sizes[6][2] = {{20, 4}, {50, 6}, {100, 10}, {200, 10}, {100, 10}, {300, 20}};
    for (int c = 0; c < 6; c++) {
        const int n = sizes[c][0], nl = sizes[c][1];
        vt_generate_options o = {.kind = "random", .n = n, .joint = c % 2 ? "mixed" : "revolute", .seed = 3u + c};
        vt_builder *b = generated_builder(&o);
        vt_model *m0 = compile_ok(b);
        vt_data *d0 = vt_data_create(m0);
        vt_kinematics(m0, d0);
        vt_error err;
        for (int l = 0; l < nl; l++) {
            const int k = n - 1 - l * n / nl;
            double r[3], E[9];
            const double zero[3] = {0, 0, 0};
            vt_data_body_pose(d0, k, r, E);
            char name[16];
            snprintf(name, sizeof name, "anchor%d", l);
            assert_true(vt_builder_add_loop(b, name, "ball", vt_model_body_name(m0, k), zero, NULL, "world", r, NULL, 1, &err) >= 0);
        }
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        assert_int_equal(vt_project_state(m, d, 0, NULL, NULL, &err), VT_OK); /* C v = 0: d in K's range */
        char what[64];
        snprintf(what, sizeof what, "random %s, n %d, %d anchors", o.joint, n, nl);
        pivoted_vs_eigen(m, d, what, &eq, &el);
        vt_data_free(d); vt_data_free(d0); vt_model_free(m); vt_model_free(m0); vt_builder_free(b);
    }
    assert_true(eq <= 1); /* within 1e-13, or 1e-13 cond(K) */
    assert_true(el <= 1); /* within 1e-6, or 1e-13 cond(K) */
}

/* a chain of 50 bodies closed onto the world where its tip is */
static void test_closed_chain_50(void **s) {
    (void)s;
    vt_generate_options o = {.kind = "chain", .n = 50, .joint = "revolute"};
    vt_error err;
    vt_builder *b = generated_builder(&o);
    vt_model *m0 = compile_ok(b);
    vt_data *d0 = vt_data_create(m0);
    vt_kinematics(m0, d0);
    double rt[3], Et[9], tip[3];
    vt_data_body_pose(d0, 49, rt, Et);
    for (int c = 0; c < 3; c++) tip[c] = rt[c] + Et[3 * c] * 0.1;
    double xa[3] = {0.1, 0, 0};
    assert_true(vt_builder_add_loop(b, "close", "ball", "b49", xa, NULL, "world", tip, NULL, 1, &err) >= 0);
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    forward_ok(m, d);
    double phi[3];
    vt_loop_rates(m, d, phi, NULL);
    for (int c = 0; c < 3; c++) assert_true(fabs(phi[c]) < 1e-12);
    forward_ok(m, d);
    assert_int_equal(vt_data_loop_rank(d), 3);
    check_reference(m, d, 1e-9);
    vt_data_free(d); vt_data_free(d0); vt_model_free(m); vt_model_free(m0); vt_builder_free(b);
}

/* near toggle (crank and coupler folded to within 1e-6 rad): finite and equal to the reference,
 * or a clear error naming the loop; never NaN */
static void test_near_toggle(void **s) {
    (void)s;
    /* toggle when |D - A| = c - a: with g = 1, a = 0.4, c = 1.2 that is A on the far side of O */
    const double g = 1.0, a = 0.4, c = 1.2, rr = 0.9;
    /* |D - A|^2 = g^2 + a^2 - 2 g a cos(theta) = (c - a)^2 -> cos(theta) */
    double ct = (g * g + a * a - (c - a) * (c - a)) / (2 * g * a);
    double th0 = acos(fmax(-1, fmin(1, ct)));
    for (int k = 0; k < 3; k++) {
        double eps = k == 0 ? 1e-3 : k == 1 ? 1e-6 : 1e-9;
        vt_model *m = four_bar(g, a, c, rr, th0 + eps, "ball", 0, NULL, NULL);
        vt_data *d = vt_data_create(m);
        vt_error err;
        vt_status st = vt_forward(m, d, &err);
        if (st == VT_OK) {
            for (int i = 0; i < 3; i++) assert_true(isfinite(vt_data_qdd(d)[i]));
            check_reference(m, d, 1e-6);
        } else {
            assert_non_null(strstr(err.msg, "loop"));
        }
        vt_data_free(d);
        vt_model_free(m);
    }
}

/* the reaction wrench applied as external loads to the cut system gives the same accelerations;
 * at rest and in equilibrium both are zero */
/* Ill-conditioned Ks of full rank (1e8 < cond < 1e10): the solve must call them full rank, not by the
 * cheap condition estimate (too near the tolerance) but by a certificate, and solve them by Cholesky;
 * the accelerations agree with the long-double reference. The first (150 rows, condition estimate
 * 2.8e8) is too near the tolerance for the bound on ||K^-1|| from the factor, so K - sigma I is
 * factored; the second (90 rows, 2.6e8) is settled by the bound alone. */
static void test_ill_conditioned_full_rank(void **s) {
    (void)s;
    const struct { int n, loops, seed; const char *solver; } cases[2] = {
        {1000, 50, 1, "cholesky, certified"}, {500, 30, 2, "cholesky, certified by a bound"}};
    for (int c = 0; c < 2; c++) {
        vt_generate_options o = {.kind = "random", .n = cases[c].n, .joint = "revolute", .loops = cases[c].loops,
                                 .seed = (unsigned)cases[c].seed};
        vt_model *m = generated_model(&o, 0);
        vt_data *d = vt_data_create(m);
        vt_error err;
        const int nv = vt_model_nv(m), rows = vt_model_loop_rows(m);
        double *a = malloc(sizeof(double) * (size_t)nv);
        int rank = -1;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        assert_int_equal(vt_reference_forward_loops(m, d, 1, a, NULL, NULL, &rank, &err), VT_OK);
        const double cond = vt_data_loop_condition(d), e = rel_err(vt_data_qdd(d), a, nv);
        print_message("ill-conditioned K: %d rows, rank %d (reference %d), cond %.2e, %s, qdd error %.2e\n", rows,
                      vt_data_loop_rank(d), rank, cond, vt_data_loop_solver(d), e);
        assert_int_equal(vt_data_loop_rank(d), rows);
        assert_int_equal(rank, rows);
        assert_true(cond > 1e8 && cond < 1e10); /* between the estimate's margin and the tolerance */
        assert_string_equal(vt_data_loop_solver(d), cases[c].solver);
        assert_true(e <= 1e-10);                 /* measured 8.5e-12 and 2.1e-14 */
        free(a);
        vt_data_free(d);
        vt_model_free(m);
    }
}

static void test_wrench_as_external_loads(void **s) {
    (void)s;
    for (int rest = 0; rest < 2; rest++) {
        vt_builder *b;
        vt_model *m = four_bar(1.0, 0.4, 1.2, 0.8, 0.9, "hinge", 0, NULL, &b);
        vt_data *d = vt_data_create(m);
        if (rest) memset(vt_data_v(d), 0, 3 * sizeof(double));
        forward_ok(m, d);
        double w[6];
        vt_data_loop_wrench(d, 0, w);
        vt_kinematics(m, d);
        /* the same bodies, no loop, loads at the centres of mass: on the rocker (B) the wrench moved
         * from p_b, on the coupler (A) its opposite from p_a (= p_b, the loop is closed) */
        vt_builder *cut = vt_builder_create();
        vt_error err;
        const double g3[3] = {0, -9.81, 0};
        vt_builder_set_gravity(cut, g3);
        const double lens[3] = {0.4, 1.2, 0.8};
        double rp[3], Ep[9], pb[3], com[3];
        vt_data_body_pose(d, 2, rp, Ep);
        for (int c = 0; c < 3; c++) pb[c] = rp[c] + Ep[3 * c] * 0.8;
        for (int i = 0; i < 3; i++) {
            vt_body_desc bd;
            const double ox[3] = {0, 0.4, 1.0};
            four_bar_link(&bd, i, lens[i], ox[i], vt_data_q(d)[i], vt_data_v(d)[i]);
            double r[3], E[9];
            vt_data_body_pose(d, i, r, E);
            for (int c = 0; c < 3; c++) com[c] = r[c] + E[3 * c] * lens[i] / 2;
            if (i > 0) {
                double sg = i == 2 ? 1 : -1, arm[3] = {pb[0] - com[0], pb[1] - com[1], pb[2] - com[2]}, F[3], x[3];
                for (int c = 0; c < 3; c++) F[c] = sg * w[c];
                x[0] = arm[1] * F[2] - arm[2] * F[1]; x[1] = arm[2] * F[0] - arm[0] * F[2]; x[2] = arm[0] * F[1] - arm[1] * F[0];
                for (int c = 0; c < 3; c++) { bd.force[c] = F[c]; bd.torque[c] = sg * w[3 + c] + x[c]; }
            }
            assert_true(vt_builder_add_body(cut, &bd, &err) >= 0);
        }
        vt_model *mc = compile_ok(cut);
        vt_data *dc = vt_data_create(mc);
        forward_ok(mc, dc);
        double e = rel_err(vt_data_qdd(dc), vt_data_qdd(d), 3);
        if (!(e <= 1e-10)) fail_msg("cut system with the wrench as loads: %.3g", e);
        vt_data_free(dc); vt_model_free(mc); vt_builder_free(cut);
        vt_data_free(d); vt_model_free(m); vt_builder_free(b);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_looped_vs_long_double),
        cmocka_unit_test(test_phi_ddot_zero),
        cmocka_unit_test(test_spatial_four_bar),
        cmocka_unit_test(test_planar_four_bar_redundant),
        cmocka_unit_test(test_parallelogram_closed_twice),
        cmocka_unit_test(test_pivoted_matches_eigen),
        cmocka_unit_test(test_closed_chain_50),
        cmocka_unit_test(test_near_toggle),
        cmocka_unit_test(test_ill_conditioned_full_rank),
        cmocka_unit_test(test_wrench_as_external_loads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
