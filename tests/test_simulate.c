/* Integrators: measured orders of convergence, Dormand-Prince against its tolerance, energy
 * conservation and bounded drift, loop stabilization, and the spinning body through its
 * intermediate-axis flip. */
#include "internal.h" /* vt__shifted_solve, the preconditioner's solve, checked against a dense one */
#include "testutil.h"
#include "nvec.h" /* the N_Vector arithmetic compiled with the library, against the library's */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static vt_model *chain(int n, const char *joint, int free_base) {
    vt_generate_options o = {.kind = "chain", .n = n, .joint = joint, .free_base = free_base};
    return generated_model(&o, 0);
}

/* the state at t_end from the initial state: q and v concatenated into out */
static void run(vt_model *m, vt_integrator method, double dt, double rtol, double t_end, double *out, long *evals) {
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_data_q(d)[0] += M_PI / 2; /* hanging down, swinging (see test_energy) */
    vt_sim_options o = {.method = method, .dt = dt, .rtol = rtol, .atol = rtol * 1e-3};
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    assert_non_null(s);
    if (vt_sim_advance(s, t_end, &err) != VT_OK) fail_msg("%s", err.msg);
    int nq = vt_model_nq(m), nv = vt_model_nv(m);
    memcpy(out, vt_data_q(d), sizeof(double) * (size_t)nq);
    memcpy(out + nq, vt_data_v(d), sizeof(double) * (size_t)nv);
    if (evals) *evals = vt_sim_evaluations(s);
    vt_sim_free(s);
    vt_data_free(d);
}

static double max_diff(const double *a, const double *b, int n) {
    double e = 0;
    for (int k = 0; k < n; k++) e = fmax(e, fabs(a[k] - b[k]));
    return e;
}

/* The stiff modal arm: two flexible links (2 bending modes each) whose first modal frequency is 1e4
 * times the rigid scale sqrt(g / L), with 5% modal damping, released from rest. At the same accuracy
 * (every q and v within 1e-7 of an RK4 reference at t = 0.2 s) the implicit BDF needs at least 10x
 * fewer right-hand sides than Dormand-Prince, whose steps the fast modes hold at their stability
 * limit whatever the tolerance. Jacobians by finite differences count as right-hand sides. */
static void test_stiff_modal_arm(void **s) {
    (void)s;
    vt_generate_options g = {.kind = "chain", .n = 2, .joint = "revolute", .flex = 2, .flex_stiffness = 1e4,
                             .flex_damping = 0.05};
    vt_model *m = generated_model(&g, 0);
    const int ny = vt_model_nq(m) + vt_model_nv(m);
    const double T = 0.2, target = 1e-7;
    double *ref = malloc(sizeof(double) * (size_t)ny), *y = malloc(sizeof(double) * (size_t)ny);
    long ev;
    run(m, VT_INT_RK4, 2e-6, 0, T, ref, NULL);
    long best[2] = {-1, -1};
    double err_at[2] = {0, 0};
    const vt_integrator methods[2] = {VT_INT_DOPRI5, VT_INT_BDF};
    for (int k = 0; k < 2; k++)
        for (double rtol = 1e-4; rtol >= 1e-12 && best[k] < 0; rtol *= 0.1) {
            run(m, methods[k], 0, rtol, T, y, &ev);
            double e = max_diff(y, ref, ny);
            if (e <= target) { best[k] = ev; err_at[k] = e; }
        }
    print_message("stiff modal arm, error <= %.0e at t = %.1f: DOPRI %ld evaluations (error %.1e), BDF %ld (%.1e): %.0fx\n",
                  target, T, best[0], err_at[0], best[1], err_at[1], (double)best[0] / (double)best[1]);
    assert_true(best[0] > 0 && best[1] > 0);
    assert_true(best[0] >= 10 * best[1]);
    free(ref); free(y);
    vt_model_free(m);
}

/* (H + A) x = y through the articulated passes with armature (the matrix-free BDF's preconditioner)
 * against the dense H + A: armature on every joint coordinate but a free joint's, g1 Dee + g2 Kee on
 * the modal ones; a tree of every joint type with a free base and the stiff modal arm; one and two
 * threads give the same bits */
static void test_shifted_solve(void **st) {
    (void)st;
    vt_generate_options gs[2] = {{.kind = "random", .n = 25, .joint = "mixed", .free_base = 1, .seed = 3},
                                 {.kind = "chain", .n = 5, .joint = "revolute", .flex = 2, .flex_stiffness = 1e4, .flex_damping = 0.05}};
    for (int c = 0; c < 2; c++) {
        vt_model *m = generated_model(&gs[c], 0);
        const int nv = m->nv;
        vt_data *d = vt_data_create(m), *d2 = vt_data_create(m);
        vt_data_set_threads(d, 1);
        vt_data_set_threads(d2, 2);
        for (int k = 0; k < m->nq; k++) /* small on the arm: large eta leaves M(eta) indefinite */
            vt_data_q(d)[k] = vt_data_q(d2)[k] = vt_data_q(d)[k] + (c ? 1e-3 : 0.1) * sin(1.7 * k);
        double *arm = calloc((size_t)nv, sizeof(double)), *y = malloc(sizeof(double) * (size_t)nv),
               *x = malloc(sizeof(double) * (size_t)nv), *x2 = malloc(sizeof(double) * (size_t)nv),
               *H = malloc(sizeof(double) * (size_t)nv * (size_t)nv);
        for (int i = 0; i < nv; i++) arm[i] = 0.3 + 0.2 * cos(0.9 * i);
        for (int k = 0; k < m->n; k++) /* a free joint's and the modal coordinates take none */
            if (m->pb[k].kind == VT_K_FREE) memset(arm + m->pb[k].dof, 0, 6 * sizeof(double));
        for (int i = 0; i < m->nmb; i++) memset(arm + m->mb[i].tau_m, 0, sizeof(double) * (size_t)m->mb[i].nm);
        for (int i = 0; i < nv; i++) y[i] = sin(2.3 * i + 1);
        const double g1 = 3e-3, g2 = 9e-6;
        vt_error err;
        assert_int_equal(vt_reference_mass_matrix(m, d, H, &err), VT_OK);
        for (int i = 0; i < nv; i++) H[m->tau_src[i] * nv + m->tau_src[i]] += arm[i];
        int modal = 0;
        for (int i = 0; i < m->nmb && (m->plan & VT_EFFECT_SPRINGS); i++) {
            const vt_mbody *B = &m->mb[i];
            for (int a = 0; a < B->nm; a++)
                for (int b = 0; b < B->nm; b++)
                    H[(B->eta_v + a) * nv + B->eta_v + b] += g1 * B->Dee[a * B->nm + b] + g2 * B->Kee[a * B->nm + b];
            modal += B->nm;
        }
        assert_true(c == 0 || modal == 10);
        assert_int_equal(vt__shifted_solve(m, d, arm, g1, g2, y, x), VT_OK);
        assert_int_equal(vt__shifted_solve(m, d2, arm, g1, g2, y, x2), VT_OK);
        assert_memory_equal(x, x2, sizeof(double) * (size_t)nv);
        double res = 0, ny = 0;
        for (int i = 0; i < nv; i++) {
            double r = -y[i];
            for (int j = 0; j < nv; j++) r += H[i * nv + j] * x[j];
            res = fmax(res, fabs(r));
            ny = fmax(ny, fabs(y[i]));
        }
        print_message("shifted solve, %s: |(H + A) x - y| = %.1e of |y|\n", c ? "stiff modal arm" : "mixed tree, free base", res / ny);
        assert_true(res <= 1e-11 * ny);
        /* the shift is the solve's alone: the next plain solve is H^-1 y again */
        assert_int_equal(vt_mass_matrix_solve(m, d, y, x2), VT_OK);
        assert_true(fabs(x2[0] - x[0]) > 1e-9 * fabs(x[0]) || nv == 0);
        free(arm); free(y); free(x); free(x2); free(H);
        vt_data_free(d);
        vt_data_free(d2);
        vt_model_free(m);
    }
}

/* BDF with matrix-free GMRES against the dense Newton solver: the stiff modal arm (6 links, 2 modes
 * each) and a looped tree of mixed joints with a free base, both against an rk4 reference; the same
 * trajectory to the tolerance, and no more Newton convergence failures */
static void test_bdf_gmres_matches_dense(void **st) {
    (void)st;
    vt_generate_options gs[2] = {{.kind = "chain", .n = 6, .joint = "revolute", .flex = 2, .flex_stiffness = 1e4, .flex_damping = 0.05},
                                 {.kind = "random", .n = 12, .joint = "mixed", .free_base = 1, .loops = 1, .seed = 2}};
    const double T[2] = {0.05, 0.3}, dt_ref[2] = {2e-6, 1e-4};
    for (int c = 0; c < 2; c++) {
        vt_model *m = generated_model(&gs[c], 0);
        const int nq = vt_model_nq(m), ny = nq + vt_model_nv(m);
        double *y[3];
        long fails[2];
        for (int k = 0; k < 3; k++) y[k] = malloc(sizeof(double) * (size_t)ny);
        for (int k = 0; k < 3; k++) {
            vt_data *d = vt_data_create(m);
            vt_data_set_threads(d, 1);
            vt_sim_options o;
            vt_sim_options_init(&o);
            o.method = k == 2 ? VT_INT_RK4 : VT_INT_BDF;
            o.dt = k == 2 ? dt_ref[c] : 0;
            o.rtol = 1e-9;
            o.atol = 1e-12;
            o.linear_solver = k == 0 ? VT_LS_DENSE : VT_LS_GMRES;
            vt_error err;
            vt_sim *s = vt_sim_create(m, d, &o, &err);
            assert_non_null(s);
            if (vt_sim_advance(s, T[c], &err) != VT_OK) fail_msg("%s", err.msg);
            memcpy(y[k], vt_data_q(d), sizeof(double) * (size_t)nq);
            memcpy(y[k] + nq, vt_data_v(d), sizeof(double) * (size_t)(ny - nq));
            if (k < 2) {
                long ni, li;
                int ls;
                vt_sim_newton_stats(s, &ni, &fails[k], &li, &ls);
                assert_int_equal(ls, k == 0 ? VT_LS_DENSE : VT_LS_GMRES);
                assert_true(k == 0 ? li == 0 : li > 0);
                print_message("%s: %s, %ld steps, %ld evaluations, %ld Newton iterations, %ld failures, %ld linear iterations\n",
                              c ? "looped mixed tree" : "stiff modal arm", k ? "gmres" : "dense", vt_sim_steps(s),
                              vt_sim_evaluations(s), ni, fails[k], li);
            }
            vt_sim_free(s);
            vt_data_free(d);
        }
        const double e0 = max_diff(y[0], y[2], ny), e1 = max_diff(y[1], y[2], ny), e01 = max_diff(y[0], y[1], ny);
        print_message("  against rk4: dense %.1e, gmres %.1e; between them %.1e\n", e0, e1, e01);
        assert_true(e0 <= 1e-6 && e1 <= 1e-6 && e01 <= 1e-6);
        assert_true(fails[1] <= fails[0]);
        for (int k = 0; k < 3; k++) free(y[k]);
        vt_model_free(m);
    }
    /* auto: dense up to VT_LS_DENSE_MAX unknowns, gmres above */
    for (int n = 4; n <= 40; n += 36) {
        vt_model *m = generated_model(&(vt_generate_options){.kind = "chain", .n = n, .joint = "revolute"}, 0);
        vt_data *d = vt_data_create(m);
        vt_sim_options o;
        vt_sim_options_init(&o);
        o.method = VT_INT_BDF;
        vt_sim *s = vt_sim_create(m, d, &o, NULL);
        int ls;
        vt_sim_newton_stats(s, NULL, NULL, NULL, &ls);
        assert_int_equal(ls, 2 * n <= VT_LS_DENSE_MAX ? VT_LS_DENSE : VT_LS_GMRES);
        vt_sim_free(s);
        vt_data_free(d);
        vt_model_free(m);
    }
}

static void test_orders(void **s) {
    (void)s;
    vt_model *m = chain(5, "revolute", 0);
    int ny = vt_model_nq(m) + vt_model_nv(m);
    double *ref = malloc(sizeof(double) * (size_t)ny), *y1 = malloc(sizeof(double) * (size_t)ny),
           *y2 = malloc(sizeof(double) * (size_t)ny);
    const double T = 0.5;
    /* three steps h, h/2, h/4: the order from the ratio of successive differences (no reference
     * solution's own error in the way) */
    run(m, VT_INT_RK4, 2e-3, 0, T, y1, NULL);
    run(m, VT_INT_RK4, 1e-3, 0, T, y2, NULL);
    run(m, VT_INT_RK4, 5e-4, 0, T, ref, NULL);
    double p4 = log2(max_diff(y1, y2, ny) / max_diff(y2, ref, ny));
    run(m, VT_INT_DOPRI5, 1e-4, 1e-13, T, ref, NULL);
    print_message("RK4 order %.3f\n", p4);
    assert_true(p4 >= 3.8 && p4 <= 4.2);
    /* semi-implicit Euler */
    run(m, VT_INT_EULER, 2e-4, 0, T, y1, NULL);
    run(m, VT_INT_EULER, 1e-4, 0, T, y2, NULL);
    double p1 = log2(max_diff(y1, ref, ny) / max_diff(y2, ref, ny));
    print_message("semi-implicit Euler order %.3f\n", p1);
    assert_true(p1 >= 0.9 && p1 <= 1.1);
    run(m, VT_INT_SYMPLECTIC, 2e-4, 0, T, y1, NULL);
    run(m, VT_INT_SYMPLECTIC, 1e-4, 0, T, y2, NULL);
    double ps = log2(max_diff(y1, ref, ny) / max_diff(y2, ref, ny));
    print_message("symplectic (momentum) Euler order %.3f\n", ps);
    assert_true(ps >= 0.9 && ps <= 1.1);
    free(ref); free(y1); free(y2);
    vt_model_free(m);
}

/* the 10-link pendulum chain, swinging for 2 s: global error <= 10 rtol (measured: 0.6-0.9 rtol at
 * 1e-6, 1e-8, 1e-10; the same chain released horizontally, falling and whipping, gives 18-28 rtol:
 * there the motion itself amplifies the local errors DOPRI controls) */
static void test_dopri_meets_tolerance(void **s) {
    (void)s;
    vt_model *m = chain(10, "revolute", 0);
    int ny = vt_model_nq(m) + vt_model_nv(m);
    double *ref = malloc(sizeof(double) * (size_t)ny), *y = malloc(sizeof(double) * (size_t)ny);
    run(m, VT_INT_RK4, 2e-5, 0, 2.0, ref, NULL); /* error ~1e-14 */
    for (int k = 0; k < 3; k++) {
        double rtol = k == 0 ? 1e-6 : k == 1 ? 1e-8 : 1e-10;
        long ev;
        run(m, VT_INT_DOPRI5, 1e-3, rtol, 2.0, y, &ev);
        double scale = 1;
        for (int i = 0; i < ny; i++) scale = fmax(scale, fabs(ref[i]));
        double e = max_diff(y, ref, ny) / scale;
        print_message("dopri5 rtol %.0e: global error %.2e (%ld evaluations)\n", rtol, e, ev);
        assert_true(e <= 10 * rtol);
    }
    free(ref); free(y);
    vt_model_free(m);
}

/* max_step bounds the adaptive methods' steps: a 10-body chain swinging for 1 s at rtol 1e-6 takes
 * at least 1 / max_step steps with it and fewer without; a negative or non-finite bound is refused */
static void test_max_step(void **st) {
    (void)st;
    vt_model *m = chain(10, "revolute", 0);
    const vt_integrator methods[2] = {VT_INT_DOPRI5, VT_INT_BDF};
    for (int k = 0; k < 2; k++) {
        long steps[2];
        for (int b = 0; b < 2; b++) {
            vt_data *d = vt_data_create(m);
            vt_data_set_threads(d, 1);
            vt_data_q(d)[0] += M_PI / 2;
            vt_sim_options o = {.method = methods[k], .dt = 1e-3, .rtol = 1e-6, .atol = 1e-9, .max_step = b ? 2e-3 : 0};
            vt_error err;
            vt_sim *s = vt_sim_create(m, d, &o, &err);
            if (!s) fail_msg("%s", err.msg);
            if (vt_sim_advance(s, 1.0, &err) != VT_OK) fail_msg("%s", err.msg);
            steps[b] = vt_sim_steps(s);
            vt_sim_free(s);
            vt_data_free(d);
        }
        print_message("%s over 1 s: %ld steps, %ld with max_step 2e-3\n", vt_integrator_name(methods[k]), steps[0], steps[1]);
        assert_true(steps[1] >= 500 && steps[0] < steps[1]);
    }
    const double bad[3] = {-1, INFINITY, NAN};
    for (int k = 0; k < 3; k++) {
        vt_data *d = vt_data_create(m);
        vt_sim_options o = {.method = VT_INT_BDF, .dt = 1e-3, .rtol = 1e-6, .atol = 1e-9, .max_step = bad[k]};
        vt_error err;
        assert_null(vt_sim_create(m, d, &o, &err));
        assert_int_equal(err.code, VT_E_INPUT);
        assert_non_null(strstr(err.msg, "max_step"));
        vt_data_free(d);
    }
    vt_model_free(m);
}

static double energy_of(vt_model *m, vt_data *d) {
    double ke, pe;
    vt_energy(m, d, &ke, &pe);
    return ke + pe;
}

/* A chain of n revolute rods hanging down (the generated chain lies along x and would fall, whipping
 * its tip: there RK4 at 1e-4 drifts 2e-7 over 10 s, scaling as h^4 until 5e-5), integrated for 10 s
 * at dt = 1e-4 by `method`: the energy balance |E - E0 - W| / max(1, |E0|) at every 0.1 s, its max
 * over the first tenth, the last tenth and the whole run */
static void hanging_chain_drift(int n, vt_integrator method, double *first, double *last, double *worst) {
    vt_model *m = chain(n, "revolute", 0);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_data_q(d)[0] += M_PI / 2;
    double e0 = energy_of(m, d), scale = fmax(1, fabs(e0));
    vt_sim_options o = {.method = method, .dt = 1e-4};
    vt_error err;
    vt_sim *sim = vt_sim_create(m, d, &o, &err);
    assert_non_null(sim);
    *first = *last = *worst = 0;
    for (int i = 1; i <= 100; i++) {
        assert_int_equal(vt_sim_advance(sim, 0.1 * i, &err), VT_OK);
        double dr = fabs(energy_of(m, d) - e0 - vt_sim_work(sim)) / scale;
        *worst = fmax(*worst, dr);
        if (i <= 10) *first = fmax(*first, dr);
        if (i > 90) *last = fmax(*last, dr);
    }
    assert_int_equal(vt_sim_steps(sim), 100000);
    vt_sim_free(sim);
    vt_data_free(d);
    vt_model_free(m);
}

/* a conservative 20-body chain, 10 s, RK4 at dt = 1e-4: |drift| <= 1e-8. Semi-implicit Euler over
 * 1e5 steps on a pendulum: no secular growth (max over the last tenth <= 2 x max over the first). */
static void test_energy(void **s) {
    (void)s;
    double first, last, worst;
    hanging_chain_drift(20, VT_INT_RK4, &first, &last, &worst);
    print_message("RK4, 10 s at 1e-4: max |drift| %.2e\n", worst);
    assert_true(worst <= 1e-8);
    hanging_chain_drift(1, VT_INT_EULER, &first, &last, &worst);
    print_message("semi-implicit Euler, 1e5 steps: max drift first tenth %.3g, last tenth %.3g\n", first, last);
    assert_true(last <= 2 * first);
}

/* Semi-implicit Euler on the conservative 20-body chain, 10^5 steps: in the velocities (euler) the
 * drift grows secularly, because with a q-dependent mass matrix that scheme is not symplectic; in the
 * momenta p = M(q) v (symplectic-euler) it stays bounded: the max over the last tenth is within 2x the
 * max over the first tenth (measured 1.7e-6 and 1.6e-6; euler: 5.5e-6 and 5.7e-5) */
static void test_symplectic_euler_bounded(void **s) {
    (void)s;
    double fl[2][2], worst;
    hanging_chain_drift(20, VT_INT_EULER, &fl[0][0], &fl[0][1], &worst);
    hanging_chain_drift(20, VT_INT_SYMPLECTIC, &fl[1][0], &fl[1][1], &worst);
    print_message("20-body chain, 1e5 steps of 1e-4: drift first / last tenth: euler %.2e / %.2e, symplectic-euler %.2e / %.2e\n",
                  fl[0][0], fl[0][1], fl[1][0], fl[1][1]);
    assert_true(fl[1][1] <= 2 * fl[1][0]);
    assert_true(fl[0][1] > 2 * fl[0][0]); /* the velocity form does drift: the test can tell them apart */
}

/* symplectic-euler on joints with quasi-velocities (spherical: body angular velocity; free: body-axes
 * linear and angular velocity), where p = M v is not a canonical momentum and the step runs in the
 * chart of canonical coordinates about q_n: a random tree of every joint type on a free base and a
 * spherical chain, both in zero gravity (under gravity a free base falls, and symplectic Euler's
 * energy error in free fall grows as m g^2 h t / 2 by construction). 10^5 steps of 1e-3: no secular
 * drift, and the order against rk4 between 0.9 and 1.1. */
static void test_symplectic_quasi_velocities(void **st) {
    (void)st;
    vt_generate_options gs[2] = {{.kind = "random", .n = 6, .joint = "mixed", .free_base = 1, .seed = 2},
                                 {.kind = "chain", .n = 4, .joint = "spherical"}};
    for (int c = 0; c < 2; c++) {
        vt_builder *b = generated_builder(&gs[c]);
        vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        int sph = 0, fre = 0;
        for (int k = 0; k < vt_model_nbodies(m); k++) {
            sph += m->layout[k].type == VT_JOINT_SPHERICAL;
            fre += m->layout[k].type == VT_JOINT_FREE;
        }
        assert_true(sph > 0 && (c == 1 || fre == 1));
        vt_data *d = vt_data_create(m);
        vt_data_set_threads(d, 1);
        const double e0 = energy_of(m, d), scale = fmax(1, fabs(e0));
        vt_sim_options o = {.method = VT_INT_SYMPLECTIC, .dt = 1e-3};
        vt_error err;
        vt_sim *sim = vt_sim_create(m, d, &o, &err);
        assert_non_null(sim);
        double first = 0, last = 0, worst = 0;
        for (int i = 1; i <= 100; i++) {
            if (vt_sim_advance(sim, 1.0 * i, &err) != VT_OK) fail_msg("%s", err.msg);
            const double dr = fabs(energy_of(m, d) - e0 - vt_sim_work(sim)) / scale;
            worst = fmax(worst, dr);
            if (i <= 10) first = fmax(first, dr);
            if (i > 90) last = fmax(last, dr);
        }
        assert_int_equal(vt_sim_steps(sim), 100000);
        vt_sim_free(sim);
        vt_data_free(d);
        /* the order: dt 4e-4 and 2e-4 against rk4 at 1e-5, 0.2 s */
        const int ny = vt_model_nq(m) + vt_model_nv(m);
        double *y[3];
        const double dts[3] = {1e-5, 4e-4, 2e-4};
        for (int k = 0; k < 3; k++) {
            y[k] = malloc(sizeof(double) * (size_t)ny);
            vt_data *dk = vt_data_create(m);
            vt_data_set_threads(dk, 1);
            vt_sim_options ok = {.method = k ? VT_INT_SYMPLECTIC : VT_INT_RK4, .dt = dts[k]};
            vt_sim *sk = vt_sim_create(m, dk, &ok, &err);
            if (vt_sim_advance(sk, 0.2, &err) != VT_OK) fail_msg("%s", err.msg);
            memcpy(y[k], vt_data_q(dk), sizeof(double) * (size_t)vt_model_nq(m));
            memcpy(y[k] + vt_model_nq(m), vt_data_v(dk), sizeof(double) * (size_t)vt_model_nv(m));
            vt_sim_free(sk);
            vt_data_free(dk);
        }
        const double p = log2(max_diff(y[1], y[0], ny) / max_diff(y[2], y[0], ny));
        print_message("symplectic-euler, %s, zero gravity, 1e5 steps of 1e-3: drift first / last tenth %.2e / %.2e (max %.2e); order %.3f\n",
                      c ? "spherical chain" : "mixed tree on a free base", first, last, worst, p);
        /* the tree: bounded, no growth; the chain's error wanders (1e-8 to 1e-6) but stays under 2e-6,
         * where the same step in p = M v without the chart's terms drifts steadily to 1.6e-5 */
        assert_true(c ? worst <= 2e-6 : last <= 2 * first && worst <= 5e-5);
        assert_true(p >= 0.9 && p <= 1.1);
        for (int k = 0; k < 3; k++) free(y[k]);
        vt_model_free(m);
    }
}

/* a four-bar under gravity, 10 s: Baumgarte keeps phi bounded, no stabilization lets it grow */
static void test_loop_stabilization(void **s) {
    (void)s;
    double err_none = 0, err_baum = 0, err_proj = 0;
    for (int stab = 0; stab < 3; stab++) {
        vt_builder *b = vt_builder_create();
        vt_error err;
        const double lens[3] = {0.4, 1.2, 0.8};
        /* a closed configuration: crank at 90 degrees */
        double A[2] = {0, 0.4}, D[2] = {1.0, 0}, dx = D[0] - A[0], dy = D[1] - A[1], dd = sqrt(dx * dx + dy * dy);
        double l = (1.44 - 0.64 + dd * dd) / (2 * dd), h = sqrt(1.44 - l * l);
        double B[2] = {A[0] + l * dx / dd - h * dy / dd, A[1] + l * dy / dd + h * dx / dd};
        double q[3] = {M_PI / 2, atan2(B[1] - A[1], B[0] - A[0]) - M_PI / 2, atan2(B[1], B[0] - 1.0)};
        for (int i = 0; i < 3; i++) {
            vt_body_desc d;
            const double ox[3] = {0, 0.4, 1.0};
            four_bar_link(&d, i, lens[i], ox[i], q[i], 0);
            assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        }
        double g3[3] = {0, -9.81, 0}, xa[3] = {1.2, 0, 0}, xb[3] = {0.8, 0, 0};
        vt_builder_set_gravity(b, g3);
        assert_true(vt_builder_add_loop(b, "close", "ball", "coupler", xa, NULL, "rocker", xb, NULL, 1, &err) >= 0);
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        double phi[3];
        vt_loop_rates(m, d, phi, NULL);
        assert_true(fabs(phi[0]) + fabs(phi[1]) < 1e-12);
        vt_sim_options o = {.method = VT_INT_RK4, .dt = 1e-3, .stabilization = stab, .alpha = 10, .beta = 10};
        vt_sim *sim = vt_sim_create(m, d, &o, &err);
        double worst = 0;
        for (int i = 1; i <= 100; i++) {
            assert_int_equal(vt_sim_advance(sim, 0.1 * i, &err), VT_OK);
            vt_loop_rates(m, d, phi, NULL);
            for (int k = 0; k < 3; k++) worst = fmax(worst, fabs(phi[k]));
        }
        if (stab == 2) err_proj = worst;
        else if (stab) err_baum = worst;
        else err_none = worst;
        vt_sim_free(sim); vt_data_free(d); vt_model_free(m); vt_builder_free(b);
    }
    print_message("four-bar, 10 s, RK4 1e-3: max |phi| none %.2e, Baumgarte %.2e, projection %.2e\n", err_none, err_baum, err_proj);
    assert_true(err_proj <= 1e-10);
    assert_true(err_baum <= 1e-6);
    assert_true(err_none > 10 * err_baum);
}

/* The projection's chord step with a forward call's operator (its factors, H rows and K, a'_i
 * zeroed) against the full correction, both at the q that forward call ran at: the same operator,
 * so the same x to rounding. On a modal model a'_i also lives in the modal kernels' workspace (rho'
 * and z); a bias term left there would show as an O(1) difference. Rigid: a mixed random tree with
 * two loops; modal: a chain of flexible links with one. The states are moved off the manifold. */
static void test_chord_after_forward(void **st) {
    (void)st;
    const vt_generate_options cases[3] = {{.kind = "random", .n = 40, .joint = "mixed", .loops = 2, .seed = 3},
                                          {.kind = "chain", .n = 30, .flex = 2, .loops = 1, .seed = 5},
                                          {.kind = "chain", .n = 30, .flex = 2, .loops = 1, .seed = 5}};
    static const char *const what[3] = {"mixed random tree, 40 bodies, 2 loops", "modal chain, 30 links, 1 loop",
                                        "the same, flex off (rigid at its eta)"};
    for (int c = 0; c < 3; c++) {
        vt_builder *b = generated_builder(&cases[c]);
        if (c == 2) vt_builder_set_effect(b, VT_EFFECT_FLEX, 0); /* no modal workspace to zero */
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        vt_data_set_threads(d, 1);
        const int nq = vt_model_nq(m), nv = vt_model_nv(m), r = vt_model_loop_rows(m);
        /* (the modal chain less: its links' modes leave the small-deformation model near 4e-3) */
        for (int k = 0; k < nq; k++) vt_data_q(d)[k] += (c == 1 ? 1e-5 : 1e-3) * sin(k + 1.0);
        vt__normalise_quaternions(m, vt_data_q(d));
        double *phi = malloc(sizeof(double) * (size_t)r), *x1 = malloc(sizeof(double) * (size_t)nv),
               *x2 = malloc(sizeof(double) * (size_t)nv);
        vt_error err;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        vt_loop_rates(m, d, phi, NULL); /* step 1 at the same q: the forward call's factors stay */
        double e = 0;
        for (int i = 0; i < r; i++) e = fmax(e, fabs(phi[i]));
        assert_true(e > 1e-8);
        if (vt__constraint_correction_after_forward(m, d, phi, x1, &err) != VT_OK) fail_msg("%s", err.msg);
        vt_loop_rates(m, d, phi, NULL);
        if (vt__constraint_correction_posed(m, d, phi, x2, &err) != VT_OK) fail_msg("%s", err.msg);
        double dx = 0, xn = 0;
        for (int k = 0; k < nv; k++) { dx = fmax(dx, fabs(x1[k] - x2[k])); xn = fmax(xn, fabs(x2[k])); }
        print_message("%s: |phi| %.1e, |x| %.1e, chord step with the forward call's operator against the full one: %.1e\n",
                      what[c], e, xn, dx / xn);
        assert_true(xn > 0 && dx <= 1e-9 * xn);
        free(phi); free(x1); free(x2);
        vt_data_free(d);
        vt_model_free(m);
    }
}

/* a free body spinning about its intermediate axis (with a small perturbation) flips over;
 * energy and world angular momentum stay to 1e-8 with DOPRI at rtol 1e-12 */
static void test_intermediate_axis(void **s) {
    (void)s;
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "tbar";
    d.mass = 1;
    d.inertia[0] = 1; d.inertia[1] = 2; d.inertia[2] = 3;
    d.joint = VT_JOINT_FREE;
    d.q[3] = 1;
    d.v[3] = 1e-3; d.v[4] = 5; d.v[5] = 1e-3; /* about y, the intermediate axis */
    vt_error err;
    assert_true(vt_builder_add_body(b, &d, &err) >= 0);
    const double g0[3] = {0, 0, 0};
    vt_builder_set_gravity(b, g0);
    vt_model *m = compile_ok(b);
    vt_data *dd = vt_data_create(m);
    double e0 = energy_of(m, dd), L0[3], w0y = 5;
    {
        double E[9], r[3];
        vt_kinematics(m, dd);
        vt_data_body_pose(dd, 0, r, E);
        const double *w = vt_data_v(dd) + 3;
        double Iw[3] = {1 * w[0], 2 * w[1], 3 * w[2]};
        for (int i = 0; i < 3; i++) L0[i] = E[3 * i] * Iw[0] + E[3 * i + 1] * Iw[1] + E[3 * i + 2] * Iw[2];
    }
    vt_sim_options o = {.method = VT_INT_DOPRI5, .dt = 1e-3, .rtol = 1e-12, .atol = 1e-14};
    vt_sim *sim = vt_sim_create(m, dd, &o, &err);
    double worst_e = 0, worst_L = 0, min_wy = 1e9;
    for (int i = 1; i <= 200; i++) {
        assert_int_equal(vt_sim_advance(sim, 0.05 * i, &err), VT_OK);
        double E[9], r[3];
        vt_kinematics(m, dd);
        vt_data_body_pose(dd, 0, r, E);
        const double *w = vt_data_v(dd) + 3;
        double Iw[3] = {1 * w[0], 2 * w[1], 3 * w[2]};
        for (int k = 0; k < 3; k++) {
            double L = E[3 * k] * Iw[0] + E[3 * k + 1] * Iw[1] + E[3 * k + 2] * Iw[2];
            worst_L = fmax(worst_L, fabs(L - L0[k]) / 10);
        }
        worst_e = fmax(worst_e, fabs(energy_of(m, dd) - e0) / fabs(e0));
        min_wy = fmin(min_wy, w[1]);
    }
    print_message("intermediate axis, 10 s: min w_y %.3f (flipped from %.1f), energy %.2e, angular momentum %.2e\n", min_wy,
                  w0y, worst_e, worst_L);
    assert_true(min_wy < -4); /* it did flip */
    assert_true(worst_e <= 1e-8);
    assert_true(worst_L <= 1e-8);
    vt_sim_free(sim); vt_data_free(dd); vt_model_free(m); vt_builder_free(b);
}

/* Two branches of 8 bodies on one root (revolute, universal, prismatic, spherical, with springs and
 * dampers and applied joint forces), the bodies listed branch by branch (the scene order is the pass
 * order) or interleaved (it is not): the same system in two layouts. */
static vt_model *two_branches(int interleaved) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    const vt_joint_type types[4] = {VT_JOINT_REVOLUTE, VT_JOINT_UNIVERSAL, VT_JOINT_PRISMATIC, VT_JOINT_SPHERICAL};
    char name[16], parent[16];
    for (int t = 0; t < 17; t++) {
        /* body j: 0 the root, 1..8 branch A, 9..16 branch B */
        int j = !interleaved || t == 0 ? t : (t % 2 ? 1 + t / 2 : 9 + (t - 1) / 2);
        vt_body_desc d;
        snprintf(name, sizeof name, "b%d", j);
        if (j == 0) snprintf(parent, sizeof parent, "world");
        else snprintf(parent, sizeof parent, "b%d", j == 1 || j == 9 ? 0 : j - 1);
        mixed_body(&d, j, types[j % 4], name, parent);
        d.origin_xyz[1] = j >= 9 ? 0.05 : 0;
        const int nq = vt_joint_type_nq(d.joint, 0), nv = vt_joint_type_nv(d.joint, 0);
        for (int k = 0; k < nv; k++) d.tau[k] = 0.05 * sin(2 * j + k);
        if (d.joint != VT_JOINT_SPHERICAL)
            for (int k = 0; k < nq; k++) { d.spring_k[k] = 2 + j; d.spring_d[k] = 0.01 * j; d.spring_qref[k] = 0.05; }
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

/* Every integrator gives the same motion for the same system in either layout (bit for bit with a
 * fixed step, the pass order being the same): the passes keep joint forces in pass order internally, and the
 * symplectic step hands its momentum correction to vt_forward in the layout, so a slip in either
 * mapping shows here; on a chain the two orders coincide and it cannot. */
static void test_layout_invariance(void **s) {
    (void)s;
    vt_model *a = two_branches(0), *b = two_branches(1);
    assert_int_not_equal(vt_model_seed_number(b, 2), 3); /* interleaved: not the pass order */
    const vt_integrator methods[4] = {VT_INT_EULER, VT_INT_RK4, VT_INT_SYMPLECTIC, VT_INT_DOPRI5};
    const int nq = vt_model_nq(a), n = vt_model_nbodies(a);
    double *xa = malloc(sizeof(double) * (size_t)nq);
    for (int t = 0; t < 4; t++) {
        double worst = 0, moved = 0;
        vt_data *da = vt_data_create(a), *db = vt_data_create(b);
        memcpy(xa, vt_data_q(da), sizeof(double) * (size_t)nq); /* the initial q */
        vt_sim_options o = {.method = methods[t], .dt = 1e-3, .rtol = 1e-10, .atol = 1e-12};
        vt_error err;
        vt_sim *sa = vt_sim_create(a, da, &o, &err), *sb = vt_sim_create(b, db, &o, &err);
        assert_non_null(sa); assert_non_null(sb);
        if (vt_sim_advance(sa, 0.2, &err) != VT_OK || vt_sim_advance(sb, 0.2, &err) != VT_OK) fail_msg("%s", err.msg);
        for (int i = 0; i < n; i++) {
            vt_layout la, lb;
            vt_model_layout(a, i, &la);
            vt_model_layout(b, vt_model_body_index(b, la.body), &lb);
            for (int k = 0; k < la.nq; k++) {
                worst = fmax(worst, fabs(vt_data_q(da)[la.q_offset + k] - vt_data_q(db)[lb.q_offset + k]));
                moved = fmax(moved, fabs(vt_data_q(da)[la.q_offset + k] - xa[la.q_offset + k]));
            }
            for (int k = 0; k < la.nv; k++)
                worst = fmax(worst, fabs(vt_data_v(da)[la.v_offset + k] - vt_data_v(db)[lb.v_offset + k]));
        }
        print_message("method %d: the two layouts differ by %.3g after 0.2 s (q moved by up to %.3g)\n", t, worst, moved);
        /* fixed steps: the same operations on the same numbers; dopri5's error norm and the symplectic
         * step's Anderson least squares sum in layout order */
        const double tol = methods[t] == VT_INT_DOPRI5 ? 1e-9 : methods[t] == VT_INT_SYMPLECTIC ? 1e-8 : 0;
        if (!(worst <= tol)) fail_msg("method %d: layouts differ by %.3g", t, worst);
        assert_true(moved > 1e-2);
        vt_sim_free(sa); vt_sim_free(sb); vt_data_free(da); vt_data_free(db);
    }
    free(xa);
    vt_model_free(a); vt_model_free(b);
}

/* symplectic Euler converges or says it does not: on a tree of thin rods on spherical joints (axial
 * inertia 1e-5 against 8e-4: M^-1 M_dot large) its fixed-point sweeps diverge at dt 1e-3, and the
 * step is refused by name (it used to run into "not finite" or a "massless subtree"); at dt 1e-5 it
 * runs and agrees with RK4 to first order */
static void test_symplectic_converges_or_says_so(void **st) {
    (void)st;
    vt_generate_options g = {.kind = "chain", .n = 5, .joint = "spherical"};
    vt_builder *b = generated_builder(&g);
    vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    const int nq = vt_model_nq(m);
    vt_error err;
    double qr[64], qs[2][64];
    for (int k = 0; k < 3; k++) {
        vt_data *d = vt_data_create(m);
        vt_sim_options o;
        vt_sim_options_init(&o);
        o.method = k == 0 ? VT_INT_RK4 : VT_INT_SYMPLECTIC;
        o.dt = k == 0 ? 1e-4 : k == 1 ? 5e-3 : 2e-5; /* 1e-3 converges (error 7e-3), 2e-3 does not */
        vt_sim *s = vt_sim_create(m, d, &o, &err);
        const vt_status r = vt_sim_advance(s, 0.1, &err);
        if (k == 1) {
            assert_int_equal(r, VT_E_NUMERIC);
            assert_non_null(strstr(err.msg, "does not converge"));
            print_message("symplectic-euler, thin spherical rods, dt 5e-3: '%.100s...'\n", err.msg);
        } else {
            if (r != VT_OK) fail_msg("%s", err.msg);
            memcpy(k == 0 ? qr : qs[1], vt_data_q(d), sizeof(double) * (size_t)nq);
        }
        vt_sim_free(s);
        vt_data_free(d);
    }
    const double e = rel_err(qs[1], qr, nq);
    print_message("symplectic-euler at dt 2e-5 against rk4: %.1e\n", e);
    assert_true(e < 1e-3);
    vt_model_free(m);
}

/* nvec.c's N_Vector arithmetic against libsundials' own serial functions, on vectors of mixed signs
 * and magnitudes, with coefficients off the library's special cases (a, b not 1, -1 or equal):
 * the same definitions with the same order of operations, so the same bits */
static void test_nvec_ops_match_library(void **st) {
    (void)st;
    SUNContext ctx;
    assert_int_equal(SUNContext_Create(NULL, &ctx), 0);
    const sunindextype n = 37;
    N_Vector x = N_VNew_Serial(n, ctx), y = N_VNew_Serial(n, ctx), w = N_VNew_Serial(n, ctx), id = N_VNew_Serial(n, ctx);
    N_Vector z1 = N_VNew_Serial(n, ctx), z2 = N_VNew_Serial(n, ctx), t = N_VNew_Serial(n, ctx);
    vt__nvec_compiled_ops(z2);
    N_Vector f = N_VClone(z2); /* a clone carries the table */
    assert_ptr_equal(f->ops->nvlinearsum, z2->ops->nvlinearsum);
    assert_ptr_not_equal(f->ops->nvlinearsum, z1->ops->nvlinearsum);
    double *xd = N_VGetArrayPointer(x), *yd = N_VGetArrayPointer(y), *wd = N_VGetArrayPointer(w), *idd = N_VGetArrayPointer(id);
    for (sunindextype i = 0; i < n; i++) {
        xd[i] = sin(1.3 * (double)i + 0.2) * pow(10.0, (double)(i % 7) - 3);
        yd[i] = cos(0.7 * (double)i) * 3.1 - 0.4;
        wd[i] = 1 / (1e-6 + 1e-3 * fabs(yd[i]));
        idd[i] = i % 3 ? 1 : 0;
    }
    /* f's entries are z2's data; run each op on f (ours) and the library's on z1, compare bits */
#define SAME() assert_memory_equal(N_VGetArrayPointer(z1), N_VGetArrayPointer(f), sizeof(double) * (size_t)n)
    N_VLinearSum_Serial(0.3, x, -1.7, y, z1); N_VLinearSum(0.3, x, -1.7, y, f); SAME();
    N_VConst_Serial(2.5, z1); N_VConst(2.5, f); SAME();
    N_VProd_Serial(x, y, z1); N_VProd(x, y, f); SAME();
    N_VDiv_Serial(x, y, z1); N_VDiv(x, y, f); SAME();
    N_VScale_Serial(-0.37, x, z1); N_VScale(-0.37, x, f); SAME();
    N_VAbs_Serial(y, z1); N_VAbs(y, f); SAME();
    N_VInv_Serial(y, z1); N_VInv(y, f); SAME();
    N_VAddConst_Serial(x, 0.9, z1); N_VAddConst(x, 0.9, f); SAME();
    N_VCompare_Serial(0.05, x, z1); N_VCompare(0.05, x, f); SAME();
    /* the reductions: the vector f's table decides which runs (x's is the library's) */
    memcpy(N_VGetArrayPointer(f), xd, sizeof(double) * (size_t)n);
    assert_true(N_VDotProd_Serial(x, y) == N_VDotProd(f, y));
    assert_true(N_VMaxNorm_Serial(x) == N_VMaxNorm(f));
    assert_true(N_VWrmsNorm_Serial(x, w) == N_VWrmsNorm(f, w));
    assert_true(N_VWrmsNormMask_Serial(x, w, id) == N_VWrmsNormMask(f, w, id));
    assert_true(N_VWL2Norm_Serial(x, w) == N_VWL2Norm(f, w));
    assert_true(N_VWSqrSumLocal_Serial(x, w) == N_VWSqrSumLocal(f, w));
    assert_true(N_VWSqrSumMaskLocal_Serial(x, w, id) == N_VWSqrSumMaskLocal(f, w, id));
    assert_true(N_VDotProd_Serial(x, y) == N_VDotProdLocal(f, y)); /* the library's local forms are its global ones */
    assert_true(N_VMaxNorm_Serial(x) == N_VMaxNormLocal(f));
    /* the fused ones: z = sum c_k X_k with z one of the X_k too, and Z_k = a_k x + Y_k */
    double c[3] = {0.3, -1.1, 2.9};
    N_Vector X1[3] = {x, y, w};
    assert_int_equal(N_VLinearCombination_Serial(3, c, X1, z1), 0);
    assert_int_equal(f->ops->nvlinearcombination(3, c, X1, f), 0);
    SAME();
    memcpy(N_VGetArrayPointer(t), xd, sizeof(double) * (size_t)n);
    memcpy(N_VGetArrayPointer(f), xd, sizeof(double) * (size_t)n);
    N_Vector X2[3] = {t, y, w}, X3[3] = {f, y, w};
    assert_int_equal(N_VLinearCombination_Serial(3, c, X2, t), 0);
    assert_int_equal(f->ops->nvlinearcombination(3, c, X3, f), 0);
    assert_memory_equal(N_VGetArrayPointer(t), N_VGetArrayPointer(f), sizeof(double) * (size_t)n);
    N_Vector Y[2] = {y, w}, Z1[2] = {z1, t}, Z2[2] = {f, z2};
    double a[2] = {0.7, -2.3};
    assert_int_equal(N_VScaleAddMulti_Serial(2, a, x, Y, Z1), 0);
    assert_int_equal(f->ops->nvscaleaddmulti(2, a, x, Y, Z2), 0);
    SAME();
    assert_memory_equal(N_VGetArrayPointer(t), N_VGetArrayPointer(z2), sizeof(double) * (size_t)n);
#undef SAME
    N_Vector all[] = {x, y, w, id, z1, z2, t, f};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) N_VDestroy(all[i]);
    SUNContext_Free(&ctx);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_orders),
        cmocka_unit_test(test_dopri_meets_tolerance),
        cmocka_unit_test(test_max_step),
        cmocka_unit_test(test_stiff_modal_arm),
        cmocka_unit_test(test_shifted_solve),
        cmocka_unit_test(test_bdf_gmres_matches_dense),
        cmocka_unit_test(test_symplectic_euler_bounded),
        cmocka_unit_test(test_symplectic_converges_or_says_so),
        cmocka_unit_test(test_symplectic_quasi_velocities),
        cmocka_unit_test(test_energy),
        cmocka_unit_test(test_loop_stabilization),
        cmocka_unit_test(test_chord_after_forward),
        cmocka_unit_test(test_intermediate_axis),
        cmocka_unit_test(test_layout_invariance),
        cmocka_unit_test(test_nvec_ops_match_library),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
