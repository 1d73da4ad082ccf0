/* The hard-case suite (issue 7): each case asserts a bound set from what was measured (about 10x
 * above it), and prints what it measured; README's table of hard cases lists them. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <lapacke.h>

static vt_model *gen(const char *kind, int n, const char *joint, int free_base) {
    vt_generate_options o = {.kind = kind, .n = n, .joint = joint, .free_base = free_base, .seed = 11};
    return generated_model(&o, 0);
}

/* qdd of the passes against a long-double check: the dense method (LD_DENSE), Featherstone's
 * articulated-body algorithm (LD_ABA) or the passes' own algebra in long double (LD_PASSES):
 * max |a - b| / max(1, max |b|) */
enum { LD_DENSE, LD_ABA, LD_PASSES, QUAD_PASSES };
#ifdef VTDYN_HAVE_QUADMATH
int quad_reference_articulated(const vt_model *m, const vt_data *d, int form, double *qdd); /* quad_ref.c */
#else /* no __float128 here: the passes' algebra in long double arbitrates instead */
static int quad_reference_articulated(const vt_model *m, const vt_data *d, int form, double *qdd) {
    vt_error err;
    return vt_reference_articulated(m, d, form, qdd, NULL, &err) != VT_OK;
}
#endif
/* that check's qdd at the data's state, malloc'd (nv) */
static double *reference_qdd(vt_model *m, vt_data *d, int check) {
    vt_error err;
    double *ref = malloc(sizeof(double) * (size_t)(vt_model_nv(m) + 1));
    vt_status st = check == QUAD_PASSES ? (quad_reference_articulated(m, d, 1, ref) ? VT_E_SINGULAR : VT_OK)
                   : check == LD_DENSE  ? vt_reference_forward(m, d, 1, ref, NULL, &err)
                                        : vt_reference_articulated(m, d, check == LD_PASSES, ref, NULL, &err);
    if (st != VT_OK) fail_msg("reference: %s", check == QUAD_PASSES ? "quad check failed" : err.msg);
    return ref;
}
/* the passes' qdd at the data's state (forward dynamics run on d) */
static const double *passes_qdd(vt_model *m, vt_data *d) {
    vt_error err;
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("forward: %s", err.msg);
    return vt_data_qdd(d);
}
static double err_vs_ld(vt_model *m, vt_data *d, int check) {
    const double *qdd = passes_qdd(m, d);
    double *ref = reference_qdd(m, d, check);
    double e = rel_err(qdd, ref, vt_model_nv(m));
    free(ref);
    return e;
}

/* Long chains: the error of the passes as n grows; 2000 bodies against the dense method, up to 10^5
 * against the passes' algebra run in long double and in quad precision. The long-double check's own
 * rounding error is about 2^-11 of the double passes', so their difference is the passes' error; the
 * quad run confirms it. Featherstone's textbook form in long double is printed beside it: from 10^4
 * bodies on, its own error (its I^a c cancels) is what shows, and the quad run shows that too. */
static void test_long_chains(void **s) {
    (void)s;
    const int ns[] = {10, 100, 1000, 2000, 10000, 100000};
    for (int t = 0; t < 6; t++) {
        vt_model *m = gen("chain", ns[t], "revolute", 0);
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m);
        const double *qdd = passes_qdd(m, d);
        double *lp = reference_qdd(m, d, LD_PASSES), *la = reference_qdd(m, d, LD_ABA), *qq = reference_qdd(m, d, QUAD_PASSES);
        double e = rel_err(qdd, lp, nv), eq = rel_err(qdd, qq, nv);
        double ed = ns[t] <= 2000 ? err_vs_ld(m, d, LD_DENSE) : -1;
        /* the long-double checks themselves against quad precision */
        double elq = rel_err(lp, qq, nv), eaq = rel_err(la, qq, nv);
        free(lp); free(la); free(qq);
        print_message("chain n = %6d: qdd error %.2e vs the passes in long double (%.2e vs quad); long-double checks "
                      "vs quad: passes' algebra %.2e, ABA %.2e%s", ns[t], e, eq, elq, eaq, ed >= 0 ? "" : "\n");
        if (ed >= 0) print_message("; %.2e vs long-double dense\n", ed);
        /* measured 1.0e-15 ... 2.4e-13 up to 10^4, 3.0e-11 at 10^5; the issue asks 1e-9 */
        assert_true(e <= (ns[t] <= 10000 ? 3e-12 : 3e-10));
        assert_true(eq <= (ns[t] <= 10000 ? 3e-12 : 3e-10));
        assert_true(elq <= 1e-13); /* measured 1.1e-14 at 10^5 */
        if (ed >= 0) assert_true(ed <= 1e-9);
        vt_data_free(d);
        vt_model_free(m);
    }
    /* both articulated-body checks against the dense one, on random trees of every joint type */
    rng r = {2718};
    for (int t = 0; t < 20; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 60), .free_base = t % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 2};
        vt_builder *b = random_tree(&r, &o);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        const int nv = vt_model_nv(m);
        double *a = malloc(sizeof(double) * (size_t)(nv + 1)), *c = malloc(sizeof(double) * (size_t)(nv + 1));
        vt_error err;
        assert_int_equal(vt_reference_forward(m, d, 1, c, NULL, &err), VT_OK);
        for (int form = 0; form < 2; form++) {
            assert_int_equal(vt_reference_articulated(m, d, form, a, NULL, &err), VT_OK);
            assert_true(rel_err(a, c, nv) <= 1e-12);
        }
        assert_int_equal(vt_reference_aba(m, d, a, NULL, &err), VT_OK);
        assert_true(rel_err(a, c, nv) <= 1e-12);
        free(a); free(c);
        vt_data_free(d);
        vt_model_free(m);
    }
}

/* a chain of n revolute rods whose masses and inertias follow mass(i) */
static vt_model *ratio_chain(int n, double (*mass)(int), double ixx_small) {
    vt_builder *b = vt_builder_create();
    char name[32], parent[32];
    for (int i = 0; i < n; i++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        snprintf(name, sizeof name, "b%d", i);
        snprintf(parent, sizeof parent, "b%d", i - 1);
        d.name = name;
        d.parent = i ? parent : "world";
        d.joint = i % 3 == 2 ? VT_JOINT_SPHERICAL : VT_JOINT_REVOLUTE;
        d.axis[1] = i % 2 ? 0 : 1;
        d.axis[2] = i % 2 ? 1 : 0;
        d.origin_xyz[0] = i ? 0.3 : 0;
        d.mass = mass(i);
        d.com[0] = 0.15;
        d.inertia[0] = ixx_small > 0 ? ixx_small * d.mass : 1e-3 * d.mass;
        d.inertia[1] = d.inertia[2] = 0.0075 * d.mass;
        if (d.joint == VT_JOINT_SPHERICAL) {
            double qt[4] = {0.9, 0.1 * i, -0.2, 0.3};
            double nq = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
            for (int c = 0; c < 4; c++) d.q[c] = qt[c] / nq;
            d.v[0] = 0.5; d.v[1] = -0.3; d.v[2] = 0.8;
        } else {
            d.q[0] = 0.3 * sin(i + 1);
            d.v[0] = cos(i + 1);
        }
        vt_error err;
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}
static double alt_1e6(int i) { return i % 2 ? 1e-3 : 1e3; }        /* neighbours 1e6 apart */
static double heavy_arm_light_tip(int i) { return i < 5 ? 1e3 : 1e-9; }
static double light_to_heavy(int i) { return pow(10, -6 + 12 * (i / 11.0)); } /* 1e-6 .. 1e6 along the chain */
static double unit(int i) { (void)i; return 1; }

/* the 2-norm condition number of the joint-space mass matrix at the data's state */
static double mass_matrix_cond(const vt_model *m, const vt_data *d) {
    const int nv = vt_model_nv(m);
    double *H = malloc(sizeof(double) * (size_t)(nv * nv)), *w = malloc(sizeof(double) * (size_t)nv);
    vt_error err;
    assert_int_equal(vt_reference_mass_matrix(m, d, H, &err), VT_OK);
    assert_int_equal(LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'N', 'U', nv, H, nv, w), 0);
    double c = w[nv - 1] / w[0];
    free(H); free(w);
    return c;
}

/* The passes against quad precision at every state one ulp away in one coordinate of q (how large
 * the double error gets near this state, not only at it), given the error at the state itself: the
 * worst of max |a - b| / max(1, max |b|). */
static double worst_near_state(vt_model *m, vt_data *d, double at_state) {
    const int nq = vt_model_nq(m);
    double *q = vt_data_q(d), worst = at_state;
    for (int j = 0; j < nq; j++) {
        const double keep = q[j];
        q[j] = nextafter(keep, INFINITY);
        double e = err_vs_ld(m, d, QUAD_PASSES);
        if (e > worst) worst = e;
        q[j] = keep;
    }
    passes_qdd(m, d); /* the data back at the state (the pivots printed after come from it) */
    return worst;
}

static void test_mass_ratios(void **s) {
    (void)s;
    /* bound: 1e-13 or, for an ill-conditioned joint-space mass matrix, 1e-15 cond(H) (double's
     * roundoff times the conditioning, with a margin of 10). The arbiter is quad precision: in two
     * of these cases the long-double checks carry errors of 1e-9 .. 3e-8 themselves (printed). */
    struct { const char *what; vt_model *m; } c[] = {
        {"neighbours 1e6 apart (12 bodies)", ratio_chain(12, alt_1e6, 0)},
        {"1e-9 kg tip on a 1e3 kg arm", ratio_chain(6, heavy_arm_light_tip, 0)},
        {"masses 1e-6 .. 1e6 along the chain", ratio_chain(12, light_to_heavy, 0)},
        {"Ixx = 1e-12 next to Iyy = Izz ~ 1e-2", ratio_chain(12, unit, 1e-12)},
    };
    for (int k = 0; k < 4; k++) {
        vt_data *d = vt_data_create(c[k].m);
        const int nv = vt_model_nv(c[k].m);
        double *qq = reference_qdd(c[k].m, d, QUAD_PASSES);
        double eq = rel_err(passes_qdd(c[k].m, d), qq, nv), en = worst_near_state(c[k].m, d, eq);
        /* the long-double checks against quad at the state */
        const int checks[3] = {LD_ABA, LD_PASSES, LD_DENSE};
        double el[3];
        for (int f = 0; f < 3; f++) {
            double *l = reference_qdd(c[k].m, d, checks[f]);
            el[f] = rel_err(l, qq, nv);
            free(l);
        }
        free(qq);
        double lo, hi, piv, cond = mass_matrix_cond(c[k].m, d);
        int body;
        vt_model_mass_ratios(c[k].m, &lo, &hi);
        piv = vt_data_min_pivot(d, &body);
        print_message("%-38s: qdd error vs quad %.2e at the state, %.2e worst one ulp away; cond(H) %.1e, mass ratios "
                      "%.0e .. %.0e, smallest pivot %.1e; long-double checks vs quad: ABA %.2e, passes' algebra "
                      "%.2e, dense %.2e\n", c[k].what, eq, en, cond, lo, hi, piv, el[0], el[1], el[2]);
        assert_true(en <= fmax(1e-13, 1e-15 * cond));
        vt_data_free(d);
        vt_model_free(c[k].m);
    }
}

/* massless links inside a chain are fine while the subtree below carries mass */
static double massless_inner(int i) { return i % 3 == 1 ? 0 : 1; }
static void test_massless_links(void **s) {
    (void)s;
    vt_model *m = ratio_chain(9, massless_inner, 0);
    vt_data *d = vt_data_create(m);
    double e = err_vs_ld(m, d, LD_DENSE);
    print_message("massless inner links: qdd error %.2e\n", e);
    assert_true(e <= 1e-12);
    vt_data_free(d);
    vt_model_free(m);
    /* a massless leaf on a revolute joint moves no inertia: an error naming the joint (the CLI's exit
     * status 1 is tested in test_scene_errors) */
    vt_builder *b = vt_builder_create();
    vt_body_desc a;
    vt_body_desc_init(&a);
    a.name = "arm"; a.joint = VT_JOINT_REVOLUTE; a.mass = 1; a.inertia[0] = a.inertia[1] = a.inertia[2] = 0.01;
    vt_error err;
    vt_builder_add_body(b, &a, &err);
    a.name = "ghost"; a.parent = "arm"; a.mass = 0; a.inertia[0] = a.inertia[1] = a.inertia[2] = 0;
    vt_builder_add_body(b, &a, &err);
    m = compile_ok(b);
    d = vt_data_create(m);
    assert_int_equal(vt_forward(m, d, &err), VT_E_SINGULAR);
    assert_non_null(strstr(err.msg, "'ghost'"));
    vt_data_free(d);
    vt_model_free(m);
    vt_builder_free(b);
}

/* spherical and free joints at orientations where Euler angles are singular (pitch +-90 degrees, and
 * every axis-aligned half turn): quaternions have no such points */
static void test_quaternion_orientations(void **s) {
    (void)s;
    const double h = sqrt(0.5);
    const double quats[][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}, {h, 0, h, 0}, {h, 0, -h, 0},
                               {0.5, 0.5, 0.5, 0.5}, {h, h, 0, 0}, {0.5, -0.5, 0.5, -0.5}, {0, h, h, 0}};
    double worst = 0;
    for (int qk = 0; qk < 10; qk++)
        for (int jt = 0; jt < 2; jt++) {
            vt_builder *b = vt_builder_create();
            for (int i = 0; i < 4; i++) {
                vt_body_desc d;
                vt_body_desc_init(&d);
                char name[8], parent[8];
                snprintf(name, sizeof name, "b%d", i);
                snprintf(parent, sizeof parent, "b%d", i - 1);
                d.name = name;
                d.parent = i ? parent : "world";
                d.joint = (i == 0 && jt) ? VT_JOINT_FREE : VT_JOINT_SPHERICAL;
                double *qt = d.joint == VT_JOINT_FREE ? d.q + 3 : d.q;
                for (int c = 0; c < 4; c++) qt[c] = quats[(qk + i) % 10][c];
                for (int c = 0; c < 6; c++) d.v[c] = 0.7 * cos(3 * i + c);
                d.origin_xyz[0] = i ? 0.4 : 0;
                d.mass = 1 + i;
                d.com[0] = 0.2; d.com[1] = 0.05;
                d.inertia[0] = 0.01; d.inertia[1] = 0.03; d.inertia[2] = 0.04; d.inertia[3] = 0.002;
                vt_error err;
                if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
            }
            vt_model *m = compile_ok(b);
            vt_data *dd = vt_data_create(m);
            double e = err_vs_ld(m, dd, LD_DENSE);
            if (e > worst) worst = e;
            vt_data_free(dd);
            vt_model_free(m);
            vt_builder_free(b);
        }
    print_message("quaternion joints at Euler-singular orientations: worst qdd error %.2e\n", worst);
    assert_true(worst <= 1e-13);
}


/* Fast spin: a free body at 1e3 rad/s about its intermediate axis (it flips every few ms) and a
 * symmetric top on a spherical joint under gravity; DOPRI at rtol 1e-12: energy and the conserved
 * momenta (all of L for the free body; L_z and the spin about the symmetry axis for the top) */
static void test_fast_spin(void **s) {
    (void)s;
    for (int top = 0; top < 2; top++) {
        vt_builder *b = vt_builder_create();
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = top ? "top" : "plate";
        d.mass = 1;
        if (top) {
            d.joint = VT_JOINT_SPHERICAL;
            d.com[2] = 0.1;
            d.inertia[0] = d.inertia[1] = 0.004; d.inertia[2] = 0.002;
            const double tilt = 0.3;
            d.q[0] = cos(tilt / 2); d.q[1] = sin(tilt / 2);
            d.v[2] = 1e3; d.v[0] = 0.5;
        } else {
            d.joint = VT_JOINT_FREE;
            d.q[3] = 1;
            d.inertia[0] = 1; d.inertia[1] = 2; d.inertia[2] = 3;
            d.v[3] = 1e-2; d.v[4] = 1e3; d.v[5] = 1e-2;
            const double g0[3] = {0, 0, 0};
            vt_builder_set_gravity(b, g0);
        }
        vt_error err;
        assert_true(vt_builder_add_body(b, &d, &err) >= 0);
        vt_model *m = compile_ok(b);
        vt_data *dd = vt_data_create(m);
        vt_sim_options o = {.method = VT_INT_DOPRI5, .rtol = 1e-12, .atol = 1e-14};
        vt_sim *sim = vt_sim_create(m, dd, &o, &err);
        assert_non_null(sim);
        double T, V, E0 = 0, L0[3] = {0}, worst_e = 0, worst_l = 0;
        const double t_end = top ? 0.5 : 0.05;
        for (int k = 0; k <= 50; k++) {
            if (k) assert_int_equal(vt_sim_advance(sim, t_end * k / 50, &err), VT_OK);
            vt_energy(m, dd, &T, &V);
            double E[9], r[3], L[3], Iw[3];
            vt_data_body_pose(dd, 0, r, E);
            const double *w = vt_data_v(dd) + (top ? 0 : 3);
            /* angular momentum about the pivot / the centre of mass, world axes */
            double Io[3] = {d.inertia[0] + (top ? d.mass * d.com[2] * d.com[2] : 0),
                            d.inertia[1] + (top ? d.mass * d.com[2] * d.com[2] : 0), d.inertia[2]};
            for (int c = 0; c < 3; c++) Iw[c] = Io[c] * w[c];
            for (int c = 0; c < 3; c++) L[c] = E[3 * c] * Iw[0] + E[3 * c + 1] * Iw[1] + E[3 * c + 2] * Iw[2];
            double q0[3];
            if (top) { /* conserved: L_z (world) and the spin w_z (body) */
                q0[0] = L[2]; q0[1] = w[2]; q0[2] = 0;
            } else memcpy(q0, L, sizeof q0);
            if (k == 0) { E0 = T + V; memcpy(L0, q0, sizeof L0); }
            worst_e = fmax(worst_e, fabs(T + V - E0) / fabs(E0));
            double ln = fmax(fabs(L0[0]), fmax(fabs(L0[1]), fabs(L0[2])));
            for (int c = 0; c < 3; c++) worst_l = fmax(worst_l, fabs(q0[c] - L0[c]) / ln);
        }
        print_message("%s at 1e3 rad/s, %.2f s, DOPRI 1e-12: energy %.2e, momentum %.2e (%ld steps)\n",
                      top ? "spinning top (spherical joint, gravity)" : "free body about its intermediate axis",
                      t_end, worst_e, worst_l, vt_sim_steps(sim));
        assert_true(worst_e <= 1e-8);
        assert_true(worst_l <= 1e-8);
        vt_sim_free(sim);
        vt_data_free(dd);
        vt_model_free(m);
        vt_builder_free(b);
    }
}

/* A change-point four-bar (crank a = 0.3, coupler b = 0.6, rocker c = 0.7, ground g = 1: a + g = b + c)
 * closed by a ball at the coupler's end, at rest, with the crank at pi - eps: at eps = 0 all four
 * pivots lie on one line, the in-plane rows of the loop's Jacobian become parallel and K loses rank
 * (the toggle); near it cond(K) grows as 1 / eps^2 */
static vt_model *toggle_four_bar(double eps) {
    const double a = 0.3, bl = 0.6, c = 0.7, g = 1.0, th = M_PI - eps;
    double Ax = a * cos(th), Ay = a * sin(th), dx = g - Ax, dy = -Ay, dd = sqrt(dx * dx + dy * dy);
    double cosb = (bl * bl + dd * dd - c * c) / (2 * bl * dd);
    double beta = atan2(dy, dx) + acos(fmax(-1, fmin(1, cosb)));
    double Bx = Ax + bl * cos(beta), By = Ay + bl * sin(beta), gamma = atan2(By, Bx - g);
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_error err;
    four_bar_link(&d, 0, a, 0, th, 0);
    vt_builder_add_body(b, &d, &err);
    four_bar_link(&d, 1, bl, a, beta - th, 0);
    vt_builder_add_body(b, &d, &err);
    four_bar_link(&d, 2, c, g, gamma, 0);
    vt_builder_add_body(b, &d, &err);
    const double pa[3] = {bl, 0, 0}, pb[3] = {c, 0, 0}, z[3] = {0, 0, 0};
    vt_builder_add_loop(b, "closure", "ball", "coupler", pa, z, "rocker", pb, z, 0, &err);
    const double g3[3] = {0, -9.81, 0}; /* in the plane of the linkage */
    vt_builder_set_gravity(b, g3);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

/* the passes against the long-double reference with loops; prints and returns the error, or -1 when
 * the engine reported the system as singular or inconsistent */
static double loop_case(const char *what, vt_model *m, double bound) {
    vt_data *d = vt_data_create(m);
    vt_error err;
    const int nv = vt_model_nv(m);
    double *ref = malloc(sizeof(double) * (size_t)(nv + 1));
    int rank = 0;
    vt_status st = vt_forward(m, d, &err);
    double e = -1;
    if (st == VT_OK) {
        assert_int_equal(vt_reference_forward_loops(m, d, 1, ref, NULL, NULL, &rank, &err), VT_OK);
        e = rel_err(vt_data_qdd(d), ref, nv);
        print_message("%-40s cond(K) %.1e, rank %d (reference %d), qdd error %.2e\n", what, vt_data_loop_condition(d),
                      vt_data_loop_rank(d), rank, e);
        if (!(e <= bound)) fail_msg("%s: %.3g > %.3g", what, e, bound);
    } else {
        print_message("%-40s refused: %s\n", what, err.msg);
        assert_int_equal(st, VT_E_SINGULAR);
        assert_non_null(strstr(err.msg, "closure"));
    }
    free(ref);
    vt_data_free(d);
    return e;
}

static void test_loops_near_singular(void **s) {
    (void)s;
    const double eps[] = {1e-3, 1e-6, 1e-9, 1e-13};
    for (int k = 0; k < 4; k++) {
        char what[64];
        snprintf(what, sizeof what, "four-bar %.0e from toggle:", eps[k]);
        vt_model *m = toggle_four_bar(eps[k]);
        loop_case(what, m, 1e-8);
        vt_model_free(m);
    }
    /* a 1000-body revolute chain whose tip is held at its place by a ball (generate --loops 1 puts
     * one loop from a body to the world) */
    vt_generate_options o = {.kind = "chain", .n = 1000, .joint = "revolute", .loops = 1, .seed = 2};
    vt_model *m = generated_model(&o, 0);
    loop_case("1000-body chain held by a ball:", m, 1e-9);
    vt_model_free(m);
}

/* The output guard: states that make the problem ill-posed give an error, never numbers */
static void test_output_guard(void **s) {
    (void)s;
    vt_model *m = gen("chain", 20, "mixed", 1);
    vt_data *d = vt_data_create(m);
    vt_error err;
    double *v = vt_data_v(d);
    const int nv = vt_model_nv(m);
    for (int k = 0; k < nv; k++) v[k] = 1e200; /* velocity products overflow */
    assert_int_equal(vt_forward(m, d, &err), VT_E_NUMERIC);
    assert_non_null(strstr(err.msg, "not finite"));
    vt_data_reset(m, d);
    vt_data_q(d)[7] = NAN; /* a NaN in the state */
    assert_int_equal(vt_forward(m, d, &err), VT_E_NUMERIC);
    assert_non_null(strstr(err.msg, "q[7]"));
    vt_data_reset(m, d);
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    vt_data_free(d);
    vt_model_free(m);
    /* an inconsistent loop set: a bar held at two of its points by balls (one redundant row, along the
     * bar) while it turns about z: a rigid bar gives (p2 - p1).(a2 - a1) = -|v2 - v1|^2 != 0, the
     * loops demand a1 = a2 = 0 */
    vt_builder *b = vt_builder_create();
    vt_body_desc a;
    vt_body_desc_init(&a);
    a.name = "bar"; a.joint = VT_JOINT_FREE; a.q[3] = 1; a.mass = 1; a.inertia[0] = a.inertia[1] = a.inertia[2] = 0.1;
    a.v[5] = 1;
    vt_builder_add_body(b, &a, &err);
    const double z[3] = {0, 0, 0}, p1[3] = {0, 0, 0}, p2[3] = {0.5, 0, 0};
    vt_builder_add_loop(b, "closure", "ball", "bar", p1, z, "world", p1, z, 0, &err);
    vt_builder_add_loop(b, "closure2", "ball", "bar", p2, z, "world", p2, z, 0, &err);
    m = compile_ok(b);
    d = vt_data_create(m);
    vt_status st = vt_forward(m, d, &err);
    print_message("contradicting loops: %s\n", err.msg);
    assert_int_equal(st, VT_E_SINGULAR);
    vt_data_free(d);
    vt_model_free(m);
    vt_builder_free(b);
}

/* Stiff modal bodies integrated with the implicit method without blow-up: the stiff arm (modes at
 * 1e4 x the rigid frequency, 5% damping) for 2 s with BDF; the energy only decreases (damping) */
static void test_stiff_modal_implicit(void **s) {
    (void)s;
    vt_generate_options g = {.kind = "chain", .n = 3, .joint = "revolute", .flex = 2, .flex_stiffness = 1e4,
                             .flex_damping = 0.05};
    vt_error err;
    vt_model *m = generated_model(&g, 0);
    vt_data *d = vt_data_create(m);
    vt_data_q(d)[0] = 1.2;
    vt_sim_options o = {.method = VT_INT_BDF, .rtol = 1e-8, .atol = 1e-11};
    vt_sim *sim = vt_sim_create(m, d, &o, &err);
    double T, V, E0, Emax, drift = 0;
    vt_energy(m, d, &T, &V);
    E0 = Emax = T + V;
    for (int k = 1; k <= 100; k++) {
        if (vt_sim_advance(sim, 0.02 * k, &err) != VT_OK) fail_msg("%s", err.msg);
        vt_energy(m, d, &T, &V);
        Emax = fmax(Emax, T + V);
        drift = fmax(drift, fabs(T + V - E0 - vt_sim_work(sim)) / fmax(1, fabs(E0)));
    }
    print_message("stiff modal arm, BDF 2 s: %ld steps, %ld evaluations, energy rise %.1e, balance drift %.1e\n",
                  vt_sim_steps(sim), vt_sim_evaluations(sim), (Emax - E0) / fmax(1, fabs(E0)), drift);
    assert_true((Emax - E0) / fmax(1, fabs(E0)) <= 1e-6);
    assert_true(drift <= 1e-5);
    vt_sim_free(sim);
    vt_data_free(d);
    vt_model_free(m);
}

/* A 1000-body spatial chain (revolute joints about alternating x and y axes, coiled by 0.2 rad per
 * joint) closed to the world by a ball at its tip, moving for 10 s in zero gravity with light joint
 * dampers: RK4 at dt 1e-3 with projection after every step (through the loop stage, O(n) per
 * iteration) keeps phi and C v at rounding level, and the energy balance closes. */
static void test_long_looped_chain(void **st) {
    (void)st;
    const int n = 1000;
    const double l = 0.05;
    vt_builder *b = vt_builder_create();
    vt_error err;
    char nm[32], par[32];
    for (int k = 0; k < n; k++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        snprintf(nm, sizeof nm, "b%d", k);
        snprintf(par, sizeof par, "b%d", k - 1);
        d.name = nm;
        d.parent = k ? par : "world";
        d.joint = VT_JOINT_REVOLUTE;
        d.mass = 0.1;
        d.com[2] = -l / 2;
        d.inertia[0] = d.inertia[1] = 0.1 * l * l / 12;
        d.inertia[2] = 1e-6;
        d.origin_xyz[2] = k ? -l : 0;
        d.axis[0] = k % 2; d.axis[1] = 1 - k % 2; d.axis[2] = 0;
        d.q[0] = 0.2 + 0.05 * sin(0.1 * k);
        d.v[0] = 0.005 * sin(M_PI * k / n);
        d.spring_d[0] = 1e-3;
        assert_true(vt_builder_add_body(b, &d, &err) >= 0);
    }
    const double g0[3] = {0, 0, 0};
    vt_builder_set_gravity(b, g0);
    vt_model *m0 = compile_ok(b);
    vt_data *d0 = vt_data_create(m0);
    const double *X = vt_data_xpos(d0) + 3 * (n - 1), *E = vt_data_xmat(d0) + 9 * (n - 1);
    const double tip[3] = {0, 0, -l}, at[3] = {X[0] - l * E[2], X[1] - l * E[5], X[2] - l * E[8]};
    snprintf(nm, sizeof nm, "b%d", n - 1);
    assert_true(vt_builder_add_loop(b, "tip", "ball", nm, tip, NULL, "world", at, NULL, 1, &err) >= 0);
    vt_data_free(d0);
    vt_model_free(m0);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_sim_options o;
    vt_sim_options_init(&o);
    o.stabilization = 2;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) fail_msg("%s", err.msg);
    double T0, V0, T1, V1, phi[3], pd[3], worst = 0;
    vt_energy(m, d, &T0, &V0);
    for (int i = 1; i <= 100; i++) {
        if (vt_sim_advance(s, 0.1 * i, &err) != VT_OK) fail_msg("%s", err.msg);
        vt_loop_rates(m, d, phi, pd);
        for (int k = 0; k < 3; k++) worst = fmax(worst, fmax(fabs(phi[k]), fabs(pd[k])));
    }
    vt_energy(m, d, &T1, &V1);
    const double balance = (T1 + V1) - (T0 + V0) - vt_sim_work(s);
    long full = 0, chord = 0;
    vt_sim_projection_stats(s, &full, &chord);
    const double steps = (double)vt_sim_steps(s);
    print_message("1000-body chain closed by a ball, 10 s, RK4 1e-3 with projection: max |phi|, |C v| %.1e; energy %.4f J, "
                  "balance %.1e J; per step %.2f full corrections, %.2f chord steps\n", worst, T0 + V0, balance,
                  full / steps, chord / steps);
    assert_true(worst <= 1e-10);
    assert_true(full >= steps); /* RK4 drifts little: the velocity's correction, a full one, most steps */
    assert_true(fabs(balance) <= 1e-3 * (T0 + V0));
    vt_sim_free(s);
    vt_data_free(d);
    /* Euler drifts every step: the positions' first correction is a chord step with the last
     * stage's operator, enough on its own in most steps (without it: 2 full corrections a step) */
    d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    o.method = VT_INT_EULER;
    s = vt_sim_create(m, d, &o, &err);
    if (!s) fail_msg("%s", err.msg);
    worst = 0;
    for (int i = 1; i <= 10; i++) {
        if (vt_sim_advance(s, 0.05 * i, &err) != VT_OK) fail_msg("%s", err.msg);
        vt_loop_rates(m, d, phi, pd);
        for (int k = 0; k < 3; k++) worst = fmax(worst, fmax(fabs(phi[k]), fabs(pd[k])));
    }
    vt_sim_projection_stats(s, &full, &chord);
    const double esteps = (double)vt_sim_steps(s);
    print_message("the same, Euler 1e-3, 0.5 s: max |phi|, |C v| %.1e; per step %.2f full corrections, %.2f chord steps\n",
                  worst, full / esteps, chord / esteps);
    assert_true(worst <= 1e-10);
    assert_true(chord >= esteps && full <= 1.2 * esteps);
    vt_sim_free(s);
    vt_data_free(d);
    vt_model_free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_long_chains),
        cmocka_unit_test(test_mass_ratios),
        cmocka_unit_test(test_massless_links),
        cmocka_unit_test(test_quaternion_orientations),
        cmocka_unit_test(test_fast_spin),
        cmocka_unit_test(test_loops_near_singular),
        cmocka_unit_test(test_output_guard),
        cmocka_unit_test(test_stiff_modal_implicit),
        cmocka_unit_test(test_long_looped_chain),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
