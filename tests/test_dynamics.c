/* The joint-space quantities against independent references: inverse dynamics against the forward
 * passes (round trips), the mass matrix against the dense reference, H x and H^-1 y against that H,
 * the Jacobian against central differences of the world poses and the world velocities. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static double *vec(int n) { return calloc((size_t)n + 1, sizeof(double)); }

static double max_abs(const double *x, int n) {
    double s = 0;
    for (int i = 0; i < n; i++) s = fmax(s, fabs(x[i]));
    return s;
}

/* max |a - b| / max(1, max |b|): the errors below are relative to the vector's size */
static double err_of(const double *a, const double *b, int n) { return rel_err(a, b, n); }

/* the backward error of x as a solution of H x = y: |H x - y| / (|H| |x|), infinity norms (what a
 * stable solver keeps near eps whatever H's condition) */
static double backward_err(const double *H, int n, const double *x, const double *y) {
    double r = 0, hn = 0;
    for (int i = 0; i < n; i++) {
        double s = 0, a = 0;
        for (int j = 0; j < n; j++) { s += H[(size_t)i * n + j] * x[j]; a += fabs(H[(size_t)i * n + j]); }
        r = fmax(r, fabs(s - y[i]));
        hn = fmax(hn, a);
    }
    return r / fmax(1e-300, hn * max_abs(x, n));
}

/* y = H x, dense */
static void dense_mul(const double *H, int n, const double *x, double *y) {
    for (int i = 0; i < n; i++) {
        double s = 0;
        for (int j = 0; j < n; j++) s += H[(size_t)i * n + j] * x[j];
        y[i] = s;
    }
}

typedef struct {
    double id, hc, h, mul, solve;
} round_errs;

/* the round trips at d's state (tau set): qdd = forward(tau); ID(qdd) = tau; H qdd + c = tau;
 * H = the dense reference's; H x and H^-1 y against H */
static void round_trip(const vt_model *m, vt_data *d, rng *r, round_errs *e) {
    const int nv = vt_model_nv(m);
    vt_error err;
    double *qdd = vec(nv), *tau = vec(nv), *c = vec(nv), *H = vec(nv * nv), *Hr = vec(nv * nv), *x = vec(nv),
           *y = vec(nv), *z = vec(nv);
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("forward: %s", err.msg);
    memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    if (vt_inverse_dynamics(m, d, qdd, tau, &err) != VT_OK) fail_msg("inverse dynamics: %s", err.msg);
    /* qdd and the body accelerations of the forward call are untouched */
    assert_memory_equal(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    e->id = fmax(e->id, err_of(tau, vt_data_tau(d), nv));
    assert_int_equal(vt_bias_forces(m, d, c), VT_OK);
    assert_int_equal(vt_mass_matrix(m, d, H), VT_OK);
    dense_mul(H, nv, qdd, y);
    for (int k = 0; k < nv; k++) y[k] += c[k];
    const int loops = vt_model_nloops(m) > 0 && (vt_model_effects(m) & VT_EFFECT_LOOPS);
    if (!loops) e->hc = fmax(e->hc, err_of(y, vt_data_tau(d), nv)); /* with loops: + J^T lambda (its own test) */
    if (vt_reference_mass_matrix(m, d, Hr, &err) != VT_OK) fail_msg("reference: %s", err.msg);
    e->h = fmax(e->h, err_of(H, Hr, nv * nv));
    for (int k = 0; k < nv; k++) x[k] = rng_range(r, -1, 1);
    assert_int_equal(vt_mass_matrix_mul(m, d, x, y), VT_OK);
    dense_mul(Hr, nv, x, z);
    e->mul = fmax(e->mul, err_of(y, z, nv));
    /* H^-1 y: H (H^-1 x) = x, and H^-1 (H x) = x */
    assert_int_equal(vt_mass_matrix_solve(m, d, x, y), VT_OK);
    e->solve = fmax(e->solve, backward_err(Hr, nv, y, x));
    assert_int_equal(vt_mass_matrix_mul(m, d, x, y), VT_OK);
    memcpy(z, y, sizeof(double) * (size_t)nv);
    assert_int_equal(vt_mass_matrix_solve(m, d, y, y), VT_OK); /* in place */
    e->solve = fmax(e->solve, backward_err(Hr, nv, y, z));
    free(qdd); free(tau); free(c); free(H); free(Hr); free(x); free(y); free(z);
}

/* random trees of every joint type, fixed and free bases, springs, dampers and applied loads, with
 * and without gravity and velocity products */
static void test_round_trips_trees(void **st) {
    (void)st;
    rng r = {20261217};
    round_errs e = {0};
    int count = 0;
    for (int t = 0; t < 60; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 40), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL,
                       .mass_decades = 2};
        vt_builder *b = random_tree(&r, &o);
        if (t % 5 == 3) vt_builder_set_effect(b, VT_EFFECT_VELOCITY, 0);
        if (t % 7 == 4) vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m);
        for (int k = 0; k < nv; k++) vt_data_tau(d)[k] = rng_range(&r, -2, 2);
        vt_data_set_threads(d, 1 + t % 2);
        round_trip(m, d, &r, &e);
        count++;
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
    }
    print_message("%d trees: ID(forward(tau)) - tau %.1e, H qdd + c - tau %.1e, H - dense H %.1e, H x %.1e, "
                  "H^-1 y (backward error) %.1e\n", count, e.id, e.hc, e.h, e.mul, e.solve);
    assert_true(e.id < 1e-10 && e.hc < 1e-10 && e.h < 1e-12 && e.mul < 1e-12 && e.solve < 1e-14);
}

/* with cut joints: ID applies J^T lambda of the forward call's multipliers; other multipliers
 * (vt_data_set_loop_lambda) change tau by exactly J^T (lambda' - lambda) */
static void test_round_trips_loops(void **st) {
    (void)st;
    rng r = {777};
    double worst = 0, worst_j = 0;
    for (int t = 0; t < 20; t++) {
        const int n = 4 + rng_int(&r, 20);
        rand_opts o = {.n = n, .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 1};
        vt_builder *b = random_tree(&r, &o);
        add_random_loops(&r, b, n, 1 + rng_int(&r, 3), 1, -1, "L");
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m), rows = vt_model_loop_rows(m);
        vt_error err;
        for (int k = 0; k < nv; k++) vt_data_tau(d)[k] = rng_range(&r, -2, 2);
        if (vt_forward(m, d, &err) != VT_OK) { vt_data_free(d); vt_model_free(m); continue; }
        double *qdd = vec(nv), *tau = vec(nv), *tau2 = vec(nv), *lam = vec(rows), *dl = vec(rows), *J = vec(rows * nv);
        memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
        assert_int_equal(vt_inverse_dynamics(m, d, qdd, tau, &err), VT_OK);
        worst = fmax(worst, err_of(tau, vt_data_tau(d), nv));
        /* a second set of multipliers: tau2 - tau = -J^T (lambda2 - lambda), checked through the
         * constraint rows' power: (tau - tau2) . v = (lambda2 - lambda) . phi_dot */
        memcpy(lam, vt_data_loop_lambda(d), sizeof(double) * (size_t)rows);
        for (int i = 0; i < rows; i++) { dl[i] = rng_range(&r, -1, 1); lam[i] += dl[i]; }
        assert_int_equal(vt_data_set_loop_lambda(d, lam), VT_OK);
        assert_int_equal(vt_inverse_dynamics(m, d, qdd, tau2, &err), VT_OK);
        double *phidot = vec(rows);
        vt_loop_rates(m, d, NULL, phidot);
        double p1 = 0, p2 = 0, sc = 1e-300;
        for (int k = 0; k < nv; k++) { p1 += (tau[k] - tau2[k]) * vt_data_v(d)[k]; sc += fabs((tau[k] - tau2[k]) * vt_data_v(d)[k]); }
        for (int i = 0; i < rows; i++) p2 += dl[i] * phidot[i];
        worst_j = fmax(worst_j, fabs(p1 - p2) / fmax(1, sc));
        free(phidot); free(qdd); free(tau); free(tau2); free(lam); free(dl); free(J);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("loops: ID(forward(tau)) - tau %.1e; J^T lambda against the constraint power %.1e\n", worst, worst_j);
    assert_true(worst < 1e-9 && worst_j < 1e-9);
}

/* modal bodies: flex off (locked: the dense reference's H, identity on the modal rows), and flex on
 * (H^-1 y against the dense reference's H; the other calls say they do not support it) */
static void test_modal(void **st) {
    (void)st;
    rng r = {99};
    round_errs e = {0};
    double worst_on = 0;
    for (int t = 0; t < 6; t++) {
        vt_generate_options g = {.kind = t % 2 ? "random" : "chain", .n = 6 + t, .joint = "mixed", .free_base = t % 3 == 0,
                                 .flex = 1 + t % 3, .seed = 5u + (unsigned)t};
        for (int flex = 0; flex <= 1; flex++) {
            vt_builder *b = generated_builder(&g);
            vt_builder_set_effect(b, VT_EFFECT_FLEX, flex);
            vt_model *m = compile_ok(b);
            vt_builder_free(b);
            vt_data *d = vt_data_create(m);
            const int nv = vt_model_nv(m);
            for (int k = 0; k < nv; k++) vt_data_tau(d)[k] = rng_range(&r, -1, 1);
            for (int i = 0; i < vt_model_nbodies(m) && !flex; i++) { /* locked: no force moves them */
                vt_layout L;
                vt_model_layout(m, i, &L);
                for (int k = 0; k < L.nm; k++) vt_data_tau(d)[L.v_offset + L.nv + k] = 0;
            }
            if (!flex) round_trip(m, d, &r, &e);
            else {
                vt_error err;
                double *H = vec(nv * nv), *x = vec(nv), *y = vec(nv), *z = vec(nv);
                assert_int_equal(vt_reference_mass_matrix(m, d, H, &err), VT_OK);
                for (int k = 0; k < nv; k++) x[k] = rng_range(&r, -1, 1);
                assert_int_equal(vt_mass_matrix_solve(m, d, x, y), VT_OK);
                worst_on = fmax(worst_on, backward_err(H, nv, y, x));
                assert_int_equal(vt_mass_matrix(m, d, H), VT_E_UNSUPPORTED);
                assert_int_equal(vt_inverse_dynamics(m, d, x, y, &err), VT_E_UNSUPPORTED);
                assert_non_null(strstr(err.msg, "flex"));
                free(H); free(x); free(y); free(z);
            }
            vt_data_free(d);
            vt_model_free(m);
        }
    }
    print_message("modal, flex off: ID %.1e, H qdd + c %.1e, H %.1e, H x %.1e, H^-1 y %.1e; flex on: H^-1 y %.1e\n", e.id,
                  e.hc, e.h, e.mul, e.solve, worst_on);
    assert_true(e.id < 1e-10 && e.hc < 1e-10 && e.h < 1e-12 && e.mul < 1e-12 && e.solve < 1e-14 && worst_on < 1e-14);
}

/* the callback's and the persistent loads count in inverse dynamics as in the forward call */
static void push(const vt_model *m, vt_data *d, void *user) {
    (void)user;
    const int n = vt_model_nbodies(m);
    const double F[3] = {1.5, -0.5, 2.0};
    const double *x = vt_data_xpos(d) + 3 * (n - 1);
    const double p[3] = {x[0] + 0.05, x[1], x[2] - 0.02};
    vt_data_add_force_at(d, n - 1, p, F, NULL);
    vt_data_add_joint_force(d, 0, 0.3 * vt_data_time(d));
}
static void test_host_loads(void **st) {
    (void)st;
    rng r = {4242};
    double worst = 0;
    for (int t = 0; t < 10; t++) {
        rand_opts o = {.n = 3 + rng_int(&r, 15), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m);
        vt_data_set_force_callback(d, push, NULL);
        vt_data_set_time(d, 0.7);
        const double F[3] = {0.3, 0.2, -0.9}, T[3] = {0.1, -0.2, 0.05};
        vt_data_set_body_wrench(d, 0, F, T);
        for (int k = 0; k < nv; k++) vt_data_tau(d)[k] = rng_range(&r, -1, 1);
        const double t0 = vt_data_tau(d)[0];
        vt_data_add_joint_force(d, 0, 0.25); /* outside a callback: onto tau, which persists */
        assert_true(vt_data_tau(d)[0] == t0 + 0.25);
        vt_error err;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        double *qdd = vec(nv), *tau = vec(nv);
        memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
        assert_int_equal(vt_inverse_dynamics(m, d, qdd, tau, &err), VT_OK);
        worst = fmax(worst, err_of(tau, vt_data_tau(d), nv));
        free(qdd); free(tau);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("callback forces, forces at points and persistent loads: ID(forward(tau)) - tau %.1e\n", worst);
    assert_true(worst < 1e-10);
}

/* J: the central differences of the point's world position and of the body's rotation along random
 * velocities (J v = d/dt [angle; point]); J v at the origin = vt_data_body_vel_world (reordered) */
static void test_jacobian(void **st) {
    (void)st;
    rng r = {31337};
    double worst_fd = 0, worst_v = 0;
    for (int t = 0; t < 12; t++) {
        rand_opts o = {.n = 2 + rng_int(&r, 20), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        const int n = vt_model_nbodies(m), nv = vt_model_nv(m), nq = vt_model_nq(m);
        vt_data *d = vt_data_create(m), *p = vt_data_create(m), *q = vt_data_create(m);
        double *J = vec(6 * nv), *v = vec(nv);
        for (int k = 0; k < nv; k++) v[k] = rng_range(&r, -1, 1);
        memcpy(vt_data_v(d), v, sizeof(double) * (size_t)nv);
        const double h = 1e-6;
        for (int i = 0; i < n; i++) {
            const double pt[3] = {rng_range(&r, -0.3, 0.3), rng_range(&r, -0.3, 0.3), rng_range(&r, -0.3, 0.3)};
            assert_int_equal(vt_body_jacobian(m, d, i, pt, J), VT_OK);
            double Jv[6];
            for (int a = 0; a < 6; a++) {
                double s = 0;
                for (int k = 0; k < nv; k++) s += J[(size_t)a * nv + k] * v[k];
                Jv[a] = s;
            }
            memcpy(vt_data_q(p), vt_data_q(d), sizeof(double) * (size_t)nq);
            memcpy(vt_data_q(q), vt_data_q(d), sizeof(double) * (size_t)nq);
            vt_integrate_q(m, vt_data_q(p), v, h);
            vt_integrate_q(m, vt_data_q(q), v, -h);
            double xp[3], xm[3], Ep[9], Em[9], E[9];
            memcpy(Ep, vt_data_xmat(p) + 9 * i, sizeof Ep);
            memcpy(Em, vt_data_xmat(q) + 9 * i, sizeof Em);
            memcpy(E, vt_data_xmat(d) + 9 * i, sizeof E);
            for (int c = 0; c < 3; c++) {
                xp[c] = vt_data_xpos(p)[3 * i + c] + Ep[3 * c] * pt[0] + Ep[3 * c + 1] * pt[1] + Ep[3 * c + 2] * pt[2];
                xm[c] = vt_data_xpos(q)[3 * i + c] + Em[3 * c] * pt[0] + Em[3 * c + 1] * pt[1] + Em[3 * c + 2] * pt[2];
            }
            double W[9], w[3]; /* (E+ - E-) / 2h E^T, its skew part */
            for (int a = 0; a < 3; a++)
                for (int c = 0; c < 3; c++) {
                    double s = 0;
                    for (int k = 0; k < 3; k++) s += (Ep[3 * a + k] - Em[3 * a + k]) / (2 * h) * E[3 * c + k];
                    W[3 * a + c] = s;
                }
            w[0] = 0.5 * (W[7] - W[5]); w[1] = 0.5 * (W[2] - W[6]); w[2] = 0.5 * (W[3] - W[1]);
            for (int c = 0; c < 3; c++) {
                worst_fd = fmax(worst_fd, fabs(w[c] - Jv[c]) / (1 + fabs(Jv[c])));
                worst_fd = fmax(worst_fd, fabs((xp[c] - xm[c]) / (2 * h) - Jv[3 + c]) / (1 + fabs(Jv[3 + c])));
            }
            const double origin[3] = {0, 0, 0};
            double vw[6];
            assert_int_equal(vt_body_jacobian(m, d, i, origin, J), VT_OK);
            for (int a = 0; a < 6; a++) {
                double s = 0;
                for (int k = 0; k < nv; k++) s += J[(size_t)a * nv + k] * v[k];
                Jv[a] = s;
            }
            vt_data_body_vel_world(d, i, vw);
            for (int c = 0; c < 3; c++) {
                worst_v = fmax(worst_v, fabs(vw[c] - Jv[3 + c]) / (1 + max_abs(vw, 6)));
                worst_v = fmax(worst_v, fabs(vw[3 + c] - Jv[c]) / (1 + max_abs(vw, 6)));
            }
        }
        free(J); free(v);
        vt_data_free(d); vt_data_free(p); vt_data_free(q);
        vt_model_free(m);
    }
    print_message("Jacobian: against central differences %.1e, J v against the world velocity %.1e\n", worst_fd, worst_v);
    assert_true(worst_fd < 1e-7 && worst_v < 1e-13);
}

/* H^-1 y reuses the factors of a forward call at the same q and makes them where q moved: the same
 * bits either way, at every thread count, and the right answer after q changed */
static void test_solve_factors(void **st) {
    (void)st;
    vt_generate_options g = {.kind = "random", .n = 300, .joint = "mixed", .free_base = 1, .seed = 3};
    vt_model *m = generated_model(&g, 8);
    const int nv = vt_model_nv(m), nq = vt_model_nq(m);
    rng r = {8};
    double *y = vec(nv), *x1 = vec(nv), *x2 = vec(nv), *x3 = vec(nv), *H = vec(nv * nv);
    for (int k = 0; k < nv; k++) y[k] = rng_range(&r, -1, 1);
    vt_data *a = vt_data_create(m), *b = vt_data_create(m);
    vt_data_set_threads(a, 1);
    vt_data_set_threads(b, 4);
    vt_error err;
    assert_int_equal(vt_mass_matrix_solve(m, a, y, x1), VT_OK);          /* cold: factors made */
    assert_int_equal(vt_forward(m, b, &err), VT_OK);
    assert_int_equal(vt_mass_matrix_solve(m, b, y, x2), VT_OK);          /* first solve on b: made */
    assert_int_equal(vt_forward(m, b, &err), VT_OK);
    assert_int_equal(vt_mass_matrix_solve(m, b, y, x3), VT_OK);          /* warm: the forward call's */
    assert_memory_equal(x1, x2, sizeof(double) * (size_t)nv);
    assert_memory_equal(x1, x3, sizeof(double) * (size_t)nv);
    /* q moved since the factors were made: they are made again */
    for (int k = 0; k < nq; k++) vt_data_q(b)[k] += 0.01 * sin(k + 1.0);
    vt_data_reset(m, a);
    memcpy(vt_data_q(a), vt_data_q(b), sizeof(double) * (size_t)nq);
    assert_int_equal(vt_mass_matrix_solve(m, b, y, x2), VT_OK);
    assert_int_equal(vt_reference_mass_matrix(m, b, H, &err), VT_OK);
    const double be = backward_err(H, nv, x2, y);
    assert_int_equal(vt_mass_matrix_solve(m, a, y, x3), VT_OK);
    assert_memory_equal(x2, x3, sizeof(double) * (size_t)nv);
    print_message("H^-1 y on a 300-body tree: same bits cold, warm and at 1 and 4 threads; after q moved, backward "
                  "error %.1e\n", be);
    assert_true(be < 1e-14);
    free(y); free(x1); free(x2); free(x3); free(H);
    vt_data_free(a); vt_data_free(b);
    vt_model_free(m);
}

/* kinetic energy against the dense reference's H (1/2 v^T H v), and the momentum against its sum
 * over the bodies from their own Jacobians and the scene's inertias: m v_c and c x m v_c + I_w w */
static void test_momentum_against_references(void **st) {
    (void)st;
    rng r = {2718};
    double worst_T = 0, worst_h = 0, worst_V = 0;
    for (int t = 0; t < 10; t++) {
        /* springs off: the potential is gravity's alone, checked against the world poses below */
        rand_opts o = {.n = 2 + rng_int(&r, 20), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL & ~VT_EFFECT_SPRINGS};
        vt_builder *b = random_tree(&r, &o);
        double g[3];
        for (int a = 0; a < 3; a++) {
            char name[16];
            snprintf(name, sizeof name, "gravity[%d]", a);
            assert_int_equal(vt_builder_get_param(b, name, &g[a], NULL), VT_OK);
        }
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        double Vg = 0;
        const int n = vt_model_nbodies(m), nv = vt_model_nv(m);
        vt_data *d = vt_data_create(m);
        vt_error err;
        double *H = vec(nv * nv), *Hv = vec(nv), *J = vec(6 * nv), T, V, h[6], hs[6] = {0, 0, 0, 0, 0, 0};
        const double *v = vt_data_v(d);
        assert_int_equal(vt_reference_mass_matrix(m, d, H, &err), VT_OK);
        dense_mul(H, nv, v, Hv);
        double vHv = 0;
        for (int k = 0; k < nv; k++) vHv += v[k] * Hv[k];
        vt_energy(m, d, &T, &V);
        worst_T = fmax(worst_T, fabs(T - 0.5 * vHv) / fmax(1, fabs(T)));
        vt_momentum(m, d, h);
        for (int i = 0; i < n; i++) {
            double mass, c[3], I[6];
            vt_model_body_inertia(m, i, &mass, c, I);
            assert_int_equal(vt_body_jacobian(m, d, i, c, J), VT_OK);
            double w[3] = {0, 0, 0}, vc[3] = {0, 0, 0};
            for (int k = 0; k < nv; k++)
                for (int a = 0; a < 3; a++) { w[a] += J[(size_t)a * nv + k] * v[k]; vc[a] += J[(size_t)(3 + a) * nv + k] * v[k]; }
            const double *E = vt_data_xmat(d) + 9 * i, *x = vt_data_xpos(d) + 3 * i;
            double xc[3], wb[3], Iw_b[3], Iw[3];
            for (int a = 0; a < 3; a++) xc[a] = x[a] + E[3 * a] * c[0] + E[3 * a + 1] * c[1] + E[3 * a + 2] * c[2];
            Vg -= mass * (g[0] * xc[0] + g[1] * xc[1] + g[2] * xc[2]);
            for (int a = 0; a < 3; a++) wb[a] = E[a] * w[0] + E[3 + a] * w[1] + E[6 + a] * w[2]; /* E^T w */
            Iw_b[0] = I[0] * wb[0] + I[3] * wb[1] + I[4] * wb[2];
            Iw_b[1] = I[3] * wb[0] + I[1] * wb[1] + I[5] * wb[2];
            Iw_b[2] = I[4] * wb[0] + I[5] * wb[1] + I[2] * wb[2];
            for (int a = 0; a < 3; a++) Iw[a] = E[3 * a] * Iw_b[0] + E[3 * a + 1] * Iw_b[1] + E[3 * a + 2] * Iw_b[2];
            for (int a = 0; a < 3; a++) hs[a] += mass * vc[a];
            hs[3] += mass * (xc[1] * vc[2] - xc[2] * vc[1]) + Iw[0];
            hs[4] += mass * (xc[2] * vc[0] - xc[0] * vc[2]) + Iw[1];
            hs[5] += mass * (xc[0] * vc[1] - xc[1] * vc[0]) + Iw[2];
        }
        worst_h = fmax(worst_h, err_of(h, hs, 6));
        worst_V = fmax(worst_V, fabs(V - Vg) / fmax(1, fabs(Vg)));
        free(H); free(Hv); free(J);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("kinetic energy against 1/2 v^T H v (dense) %.1e; potential against -sum m g . x_com (world poses) %.1e; "
                  "momentum against the bodies' sum %.1e\n", worst_T, worst_V, worst_h);
    assert_true(worst_T < 1e-12 && worst_V < 1e-12 && worst_h < 1e-12);
}

/* bad calls: NULLs, a data of another model, bad bodies, inside a callback */
static int in_cb_status[4];
static void inside(const vt_model *m, vt_data *d, void *user) {
    (void)user;
    double x[64] = {0}, y[64];
    vt_error err;
    in_cb_status[0] = vt_inverse_dynamics(m, d, x, y, &err);
    in_cb_status[1] = vt_mass_matrix_solve(m, d, x, y);
    in_cb_status[2] = vt_bias_forces(m, d, y);
    in_cb_status[3] = vt_mass_matrix(m, d, y);
}
static void test_bad_calls(void **st) {
    (void)st;
    rng r = {5};
    rand_opts o = {.n = 4, .all_types = 0, .effects = VT_EFFECT_ALL};
    vt_builder *b = random_tree(&r, &o);
    vt_model *m = compile_ok(b), *m2 = compile_ok(b);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m), *d2 = vt_data_create(m2);
    double x[64] = {0}, y[64], J[6 * 64], pt[3] = {0, 0, 0};
    vt_error err;
    assert_int_equal(vt_inverse_dynamics(NULL, d, x, y, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "NULL model"));
    assert_int_equal(vt_inverse_dynamics(m, NULL, x, y, &err), VT_E_INPUT);
    assert_int_equal(vt_inverse_dynamics(m, d, NULL, y, &err), VT_E_INPUT);
    assert_int_equal(vt_inverse_dynamics(m, d, x, NULL, &err), VT_E_INPUT);
    assert_int_equal(vt_inverse_dynamics(m, d2, x, y, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "another model"));
    assert_int_equal(vt_bias_forces(m, NULL, y), VT_E_INPUT);
    assert_int_equal(vt_bias_forces(m, d, NULL), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix(NULL, d, y), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix(m, d, NULL), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix_mul(m, d, NULL, y), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix_mul(m, d, x, x), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix_mul(m, d2, x, y), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix_solve(m, d, x, NULL), VT_E_INPUT);
    assert_int_equal(vt_mass_matrix_solve(NULL, NULL, x, y), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, d, -1, pt, J), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, d, 4, pt, J), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, d, 0, NULL, J), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, d, 0, pt, NULL), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, NULL, 0, pt, J), VT_E_INPUT);
    assert_int_equal(vt_data_set_loop_lambda(NULL, x), VT_E_INPUT);
    assert_int_equal(vt_body_jacobian(m, d, 3, pt, J), VT_OK);
    vt_data_set_force_callback(d, inside, NULL);
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    for (int k = 0; k < 4; k++) assert_int_equal(in_cb_status[k], VT_E_INPUT);
    vt_data_free(d); vt_data_free(d2);
    vt_model_free(m); vt_model_free(m2);
}

/* Fixed joints that step 2 skips (vt_model_fixed_bodies): bodies welded to the world, and fixed
 * leaves and subtrees whose mass the model carries in their parent's. The passes' accelerations
 * against the dense reference, and against the same data with a zero body load, which runs step 2 on
 * every body (the uncompressed path), joint and body accelerations alike; with a loop through a
 * merged leaf too. */
static void test_fixed_bodies(void **st) {
    (void)st;
    /* name, joint, parent; a free root and a tree under two welded bodies */
    static const struct { const char *name; vt_joint_type t; const char *parent; } spec[] = {
        {"w0", VT_JOINT_FIXED, "world"}, {"w1", VT_JOINT_FIXED, "w0"},   {"a", VT_JOINT_REVOLUTE, "w1"},
        {"f1", VT_JOINT_FIXED, "a"},     {"b", VT_JOINT_SPHERICAL, "a"}, {"f2", VT_JOINT_FIXED, "b"},
        {"f3", VT_JOINT_FIXED, "f2"},    {"c", VT_JOINT_REVOLUTE, "b"},  {"f4", VT_JOINT_FIXED, "c"},
        {"e", VT_JOINT_PRISMATIC, "f4"}, {"g", VT_JOINT_REVOLUTE, "a"},  {"gl", VT_JOINT_FIXED, "g"},
        {"base", VT_JOINT_FREE, "world"}, {"fb", VT_JOINT_FIXED, "base"}, {"h", VT_JOINT_REVOLUTE, "base"},
    };
    const int nb = (int)(sizeof spec / sizeof spec[0]);
    for (int looped = 0; looped < 2; looped++) {
        vt_builder *b = vt_builder_create();
        vt_error err;
        for (int j = 0; j < nb; j++) {
            vt_body_desc d;
            mixed_body(&d, j, spec[j].t, spec[j].name, spec[j].parent);
            d.origin_rpy[0] = 0.3 + 0.1 * j; /* frames turned about two axes, off-diagonal inertias */
            d.origin_xyz[1] = 0.02 * j;
            d.com[2] = -0.03;
            d.inertia[3] = 1e-4; d.inertia[4] = -2e-4; d.inertia[5] = 3e-4;
            if (!strcmp(spec[j].name, "g")) { /* massless: its leaf carries the mass */
                d.mass = 0;
                for (int c = 0; c < 6; c++) d.inertia[c] = 0;
            }
            assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        }
        const double x0[3] = {0.01, 0.02, 0.03}, x1[3] = {0.2, -0.1, 0.3};
        if (looped) assert_true(vt_builder_add_loop(b, "tie", "ball", "f3", x0, NULL, "fb", x1, NULL, 0, &err) >= 0);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        int welded = -1, merged = -1;
        vt_model_fixed_bodies(m, &welded, &merged);
        assert_int_equal(welded, 2);            /* w0, w1 */
        assert_int_equal(merged, 5);            /* f1, f2 with f3, gl, fb; not f4 (e moves on it) */
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m);
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        double *qdd = vec(nv), *ref = vec(nv), acc[6 * 15];
        memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
        for (int k = 0; k < nb; k++) memcpy(acc + 6 * k, vt_data_body_acc(d, k), 6 * sizeof(double));
        if (looped) assert_int_equal(vt_reference_forward_loops(m, d, 1, ref, NULL, NULL, NULL, &err), VT_OK);
        else assert_int_equal(vt_reference_forward(m, d, 1, ref, NULL, &err), VT_OK);
        const double e_ref = rel_err(qdd, ref, nv);
        { /* M^-1 y: its own sweep's factors (cold) and the forward call's (warm) give the same bits */
            double *y = vec(nv), *x1 = vec(nv), *x2 = vec(nv), *H = vec(nv * nv);
            for (int k = 0; k < nv; k++) y[k] = cos(k + 0.5);
            vt_data *c = vt_data_create(m);
            assert_int_equal(vt_mass_matrix_solve(m, c, y, x1), VT_OK);
            assert_int_equal(vt_forward(m, c, &err), VT_OK);
            assert_int_equal(vt_mass_matrix_solve(m, c, y, x2), VT_OK);
            assert_memory_equal(x1, x2, sizeof(double) * (size_t)nv);
            assert_int_equal(vt_reference_mass_matrix(m, c, H, &err), VT_OK);
            assert_true(backward_err(H, nv, x1, y) < 1e-14);
            vt_data_free(c);
            free(y); free(x1); free(x2); free(H);
        }
        const double zero[3] = {0, 0, 0};
        vt_data_set_body_wrench(d, 3, zero, zero); /* a (zero) load on f1: every body through step 2 */
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const double e_full = rel_err(qdd, vt_data_qdd(d), nv);
        double e_acc = 0;
        for (int k = 0; k < nb; k++) e_acc = fmax(e_acc, rel_err(acc + 6 * k, vt_data_body_acc(d, k), 6));
        print_message("fixed bodies%s: qdd vs dense %.1e, vs every body in step 2 %.1e, body accelerations %.1e\n",
                      looped ? " (loop through a merged leaf)" : "", e_ref, e_full, e_acc);
        assert_true(e_ref < 1e-11);
        assert_true(e_full < 1e-13);
        assert_true(e_acc < 1e-13);
        free(qdd); free(ref);
        vt_data_free(d);
        vt_model_free(m);
    }
    { /* a star: 50000 fixed leaves on one revolute body (their parent's child lists rebuilt once) */
        vt_builder *b = vt_builder_create();
        vt_error err;
        vt_body_desc d;
        mixed_body(&d, 1, VT_JOINT_REVOLUTE, "hub", "world");
        assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        char name[32];
        for (int j = 0; j < 50000; j++) {
            snprintf(name, sizeof name, "leaf%d", j);
            mixed_body(&d, 2 + j % 7, VT_JOINT_FIXED, name, "hub");
            assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        }
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        int welded = -1, merged = -1;
        vt_model_fixed_bodies(m, &welded, &merged);
        assert_int_equal(welded, 0);
        assert_int_equal(merged, 50000);
        vt_data *dd = vt_data_create(m);
        double ref[2];
        assert_int_equal(vt_forward(m, dd, &err), VT_OK);
        assert_int_equal(vt_reference_forward(m, dd, 1, ref, NULL, &err), VT_OK);
        const double e = rel_err(vt_data_qdd(dd), ref, 1);
        print_message("a hub with 50000 merged leaves: qdd vs dense %.1e\n", e);
        assert_true(e < 1e-11);
        vt_data_free(dd);
        vt_model_free(m);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trips_trees), cmocka_unit_test(test_round_trips_loops), cmocka_unit_test(test_modal),
        cmocka_unit_test(test_host_loads),        cmocka_unit_test(test_jacobian),          cmocka_unit_test(test_bad_calls),
        cmocka_unit_test(test_solve_factors),     cmocka_unit_test(test_momentum_against_references),
        cmocka_unit_test(test_fixed_bodies),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
