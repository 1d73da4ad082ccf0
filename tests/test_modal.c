/* Nonrigid (modal) bodies (model.md "Nonrigid (modal) body"): the O(n) passes against the
 * long-double dense reference on random mixed trees; conservation (dE/dt along the motion, by
 * central differences; momentum of a free-floating modal body); a welded modal body; the stiff limit;
 * the flex effect switched off against the same system built rigid by hand; errors. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* random invariants of m modes for a body of mass about `scale`: Mee SPD, Kee (and Dee when asked)
 * SPSD, Pt and Pr of size `amp` */
typedef struct {
    int m;
    double Pt[3 * 6], Pr[3 * 6], Mee[36], Kee[36], Dee[36], eta[6], etad[6];
} modes;

static void spd(rng *r, int m, double s, double diag, double *A) {
    double B[36];
    for (int k = 0; k < m * m; k++) B[k] = rng_range(r, -1, 1);
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) {
            double x = 0;
            for (int t = 0; t < m; t++) x += B[i * m + t] * B[j * m + t];
            A[i * m + j] = s * (x / m + (i == j ? diag : 0));
        }
}

static void random_modes(rng *r, modes *M, int m, double amp, int damped) {
    M->m = m;
    for (int k = 0; k < 3 * m; k++) { M->Pt[k] = amp * rng_range(r, -1, 1); M->Pr[k] = 0.3 * amp * rng_range(r, -1, 1); }
    spd(r, m, 1, 0.5, M->Mee);
    spd(r, m, rng_range(r, 10, 400), 0.2, M->Kee);
    if (damped) spd(r, m, rng_range(r, 0.1, 2), 0.1, M->Dee);
    else memset(M->Dee, 0, sizeof M->Dee);
    for (int k = 0; k < m; k++) { M->eta[k] = rng_range(r, -0.02, 0.02); M->etad[k] = rng_range(r, -1, 1); }
}

static int set_modes(vt_builder *b, int body, const modes *M) {
    vt_error err;
    return vt_builder_set_flex(b, body, M->m, M->Pt, M->Pr, M->Mee, M->Kee, M->Dee, M->eta, M->etad, &err) == VT_OK;
}

typedef struct {
    int types_modal[VT_JOINT_NTYPES];  /* joint types of modal bodies met */
    int types_parent[VT_JOINT_NTYPES]; /* joint types of modal parents that carry a node */
    int nodes;
} coverage;

/* a random tree (testutil) with modes on about half of the bodies (1 to 6 each) and a node on half
 * of the joints whose parent is modal; Pt shrunk until every M_i(eta) is positive definite */
static vt_model *random_modal_loops(rng *r, const rand_opts *o, int damped, coverage *cov, int nloops);
static vt_model *random_modal(rng *r, const rand_opts *o, int damped, coverage *cov) {
    return random_modal_loops(r, o, damped, cov, 0);
}

/* the same with nloops cut joints of random types between random bodies (or the world), at random
 * frames (phi need not vanish: the accelerations are defined all the same) */
static vt_model *random_modal_loops(rng *r, const rand_opts *o, int damped, coverage *cov, int nloops) {
    vt_builder *b = random_tree(r, o);
    vt_model *m0 = compile_ok(b);
    const int n = vt_model_nbodies(m0);
    int *nm = calloc((size_t)n, sizeof(int)), *parent = malloc(sizeof(int) * (size_t)n);
    modes *M = calloc((size_t)n, sizeof(modes));
    vt_joint_type *type = malloc(sizeof(vt_joint_type) * (size_t)n);
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m0, i, &L);
        parent[i] = L.parent;
        type[i] = L.type;
        if (rng_uniform(r) < 0.5) nm[i] = 1 + rng_int(r, 6);
        if (nm[i]) random_modes(r, &M[i], nm[i], 0.05, damped);
    }
    vt_model_free(m0);
    for (int i = 0; i < n; i++) {
        if (nm[i]) assert_true(set_modes(b, i, &M[i]));
        int p = parent[i];
        if (p >= 0 && nm[p] && rng_uniform(r) < 0.5) {
            double Phi[18], Psi[18];
            for (int k = 0; k < 3 * nm[p]; k++) { Phi[k] = rng_range(r, -0.3, 0.3); Psi[k] = rng_range(r, -2, 2); }
            vt_error err;
            assert_int_equal(vt_builder_set_node(b, i, nm[p], Phi, Psi, &err), VT_OK);
            if (cov) { cov->types_parent[type[p]]++; cov->nodes++; }
        }
        if (cov && nm[i]) cov->types_modal[type[i]]++;
    }
    add_random_loops(r, b, n, nloops, 3, 0.5, "loop");
    vt_model *m = NULL;
    for (int tries = 0; tries < 30; tries++) {
        m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        vt_error err;
        vt_status st = vt_forward(m, d, &err);
        vt_data_free(d);
        if (st == VT_OK || (nloops && !strstr(err.msg, "modal mass matrix"))) break;
        assert_non_null(strstr(err.msg, "modal mass matrix")); /* the only failure expected here */
        vt_model_free(m);
        m = NULL;
        for (int i = 0; i < n; i++)
            if (nm[i]) {
                for (int k = 0; k < 3 * nm[i]; k++) { M[i].Pt[k] *= 0.5; M[i].Pr[k] *= 0.5; }
                assert_true(set_modes(b, i, &M[i]));
            }
    }
    assert_non_null(m);
    vt_builder_free(b);
    free(nm); free(parent); free(M); free(type);
    return m;
}

static void test_random_modal_trees(void **s) {
    (void)s;
    rng r = {4242};
    coverage cov = {{0}, {0}, 0};
    double worst = 0, worst_acc = 0;
    int nmodal = 0;
    for (int t = 0; t < 100; t++) {
        rand_opts o = {.n = 1 + rng_int(&r, 40), .free_base = t % 3 == 0, .all_types = 1, .effects = VT_EFFECT_ALL,
                       .mass_decades = 2};
        vt_model *m = random_modal(&r, &o, t % 2, &cov);
        vt_data *d = vt_data_create(m);
        vt_error err;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const int nv = vt_model_nv(m), n = vt_model_nbodies(m);
        double *ref = malloc(sizeof(double) * (size_t)(nv + 1)), *acc = malloc(sizeof(double) * 6 * (size_t)n);
        if (vt_reference_forward(m, d, 1, ref, acc, &err) != VT_OK) fail_msg("reference: %s", err.msg);
        double e = rel_err(vt_data_qdd(d), ref, nv);
        double ea = 0;
        for (int i = 0; i < n; i++) ea = fmax(ea, rel_err(vt_data_body_acc(d, i), acc + 6 * i, 6));
        for (int i = 0; i < n; i++) { /* modal accelerations close body_acc */
            vt_layout L;
            vt_model_layout(m, i, &L);
            nmodal += L.nm > 0;
            for (int k = 0; k < L.nm; k++)
                assert_true(vt_data_body_acc(d, i)[6 + k] == vt_data_qdd(d)[L.v_offset + L.nv + k]);
            /* the diagnostics' pivots read modal bodies' factors too: positive wherever v'_i is not empty */
            const double piv = vt_data_body_pivot(d, i);
            if (L.nv + L.nm > 0) assert_true(piv > 0 && isfinite(piv));
        }
        if (e > worst) worst = e;
        if (ea > worst_acc) worst_acc = ea;
        if (e > 1e-10) fail_msg("tree %d (n = %d): qdd error %.3g against the long-double reference", t, n, e);
        free(ref); free(acc);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("100 mixed rigid/modal trees (%d modal bodies, %d nodes): worst qdd %.2e, body_acc %.2e\n", nmodal,
                  cov.nodes, worst, worst_acc);
    assert_true(worst_acc <= 1e-10);
    for (int t = 0; t < VT_JOINT_NTYPES; t++) {
        if (!cov.types_modal[t]) fail_msg("no modal body on a %s joint", vt_joint_type_name((vt_joint_type)t));
        if (!cov.types_parent[t]) fail_msg("no node on a modal parent of joint type %s", vt_joint_type_name((vt_joint_type)t));
    }
}

/* loops through modal bodies and nodes: the O(n) passes with steps 3-7 in (6 + m) rows against the
 * long-double reference's full constrained system */
static void test_random_modal_loops(void **s) {
    (void)s;
    rng r = {9090};
    int compared = 0, illcond = 0, refused = 0;
    double worst = 0;
    for (int t = 0; t < 60; t++) {
        rand_opts o = {.n = 2 + rng_int(&r, 25), .free_base = t % 4 == 0, .all_types = 1, .effects = VT_EFFECT_ALL,
                       .mass_decades = 1};
        vt_model *m = random_modal_loops(&r, &o, t % 2, NULL, 1 + rng_int(&r, 3));
        vt_data *d = vt_data_create(m);
        vt_error err, err2;
        const int nv = vt_model_nv(m), rows = vt_model_loop_rows(m);
        double *ref = malloc(sizeof(double) * (size_t)(nv + 1)), *lam = malloc(sizeof(double) * (size_t)(rows + 1));
        int rank = 0;
        vt_status st = vt_forward(m, d, &err);
        vt_status sr = vt_reference_forward_loops(m, d, 1, ref, NULL, lam, &rank, &err2);
        if (st != VT_OK || sr != VT_OK) { /* both must see an ill-posed system */
            if ((st == VT_OK) != (sr == VT_OK) && vt_data_loop_condition(d) < 1e8)
                fail_msg("tree %d: O(n) says '%s', the reference '%s'", t, st == VT_OK ? "ok" : err.msg, sr == VT_OK ? "ok" : err2.msg);
            refused++;
        } else {
            double e = rel_err(vt_data_qdd(d), ref, nv), cond = vt_data_loop_condition(d);
            if (cond <= 1e6) {
                compared++;
                if (e > worst) worst = e;
                if (e > 1e-9) fail_msg("tree %d (n = %d): qdd error %.3g, cond(K) %.3g", t, vt_model_nbodies(m), e, cond);
                assert_int_equal(vt_data_loop_rank(d), rank);
            } else {
                illcond++;
                if (e > 1e-13 * cond) fail_msg("tree %d: ill-conditioned (%.3g) and error %.3g", t, cond, e);
            }
        }
        free(ref); free(lam);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("modal trees with loops: %d compared (worst qdd %.2e), %d with cond(K) > 1e6, %d refused by both\n",
                  compared, worst, illcond, refused);
    assert_true(compared >= 30);
}

/* E and the damping power at the state moved by s along the motion: q (+) s v, v + s v_dot */
static void energy_at(const vt_model *m, vt_data *d, const double *q0, const double *v0, const double *a0, double s,
                      double *E) {
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    double *q = vt_data_q(d), *v = vt_data_v(d);
    memcpy(q, q0, sizeof(double) * (size_t)nq);
    for (int k = 0; k < nv; k++) v[k] = v0[k] + s * a0[k];
    vt_integrate_q(m, q, v0, s);
    double T, V;
    vt_energy(m, d, &T, &V);
    *E = T + V;
}

/* dE/dt = dE/ds at s = 0, central differences with one Richardson step (error O(h^4)) */
static double energy_rate(const vt_model *m, vt_data *d, double *scale) {
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    vt_error err;
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    double *q0 = malloc(sizeof(double) * (size_t)nq), *v0 = malloc(sizeof(double) * (size_t)nv);
    double *a0 = malloc(sizeof(double) * (size_t)nv);
    memcpy(q0, vt_data_q(d), sizeof(double) * (size_t)nq);
    memcpy(v0, vt_data_v(d), sizeof(double) * (size_t)nv);
    memcpy(a0, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    double T, V;
    vt_energy(m, d, &T, &V);
    *scale = fabs(T) + fabs(V);
    const double h = 1e-4;
    double Ep, Em, Ep2, Em2;
    energy_at(m, d, q0, v0, a0, h, &Ep);
    energy_at(m, d, q0, v0, a0, -h, &Em);
    energy_at(m, d, q0, v0, a0, h / 2, &Ep2);
    energy_at(m, d, q0, v0, a0, -h / 2, &Em2);
    double D1 = (Ep - Em) / (2 * h), D2 = (Ep2 - Em2) / h;
    memcpy(vt_data_q(d), q0, sizeof(double) * (size_t)nq);
    memcpy(vt_data_v(d), v0, sizeof(double) * (size_t)nv);
    free(q0); free(v0); free(a0);
    return (4 * D2 - D1) / 3;
}

/* damping power of the joint dampers and Dee at the data's state, from the scene text */
static void test_energy_rate(void **s) {
    (void)s;
    rng r = {777};
    double worst = 0, worst_d = 0;
    for (int t = 0; t < 20; t++) {
        /* undamped, unforced: E is conserved */
        rand_opts o = {.n = 2 + rng_int(&r, 12), .free_base = t % 2, .all_types = 1,
                       .effects = VT_EFFECT_GRAVITY | VT_EFFECT_VELOCITY | VT_EFFECT_FLEX | VT_EFFECT_SPRINGS,
                       .mass_decades = 1, .no_damping = 1};
        vt_model *m = random_modal(&r, &o, 0, NULL);
        vt_data *d = vt_data_create(m);
        double scale, rate = energy_rate(m, d, &scale);
        double e = fabs(rate) / scale;
        if (e > worst) worst = e;
        if (e > 1e-7) fail_msg("tree %d: dE/dt = %.3g (energy scale %.3g)", t, rate, scale);
        vt_data_free(d);
        vt_model_free(m);
    }
    for (int t = 0; t < 10; t++) {
        /* modal damping only (joint springs undamped): dE/dt = -etad^T Dee etad, summed over bodies */
        rand_opts o = {.n = 2 + rng_int(&r, 8), .all_types = 1,
                       .effects = VT_EFFECT_GRAVITY | VT_EFFECT_VELOCITY | VT_EFFECT_FLEX | VT_EFFECT_SPRINGS,
                       .mass_decades = 1, .no_damping = 1};
        vt_builder *b = random_tree(&r, &o);
        const int n = vt_builder_nbodies(b);
        modes *M = calloc((size_t)n, sizeof(modes));
        double P = 0;
        for (int i = 0; i < n; i++) {
            random_modes(&r, &M[i], 1 + rng_int(&r, 4), 0.01, 1);
            assert_true(set_modes(b, i, &M[i]));
            for (int a = 0; a < M[i].m; a++)
                for (int c = 0; c < M[i].m; c++) P += M[i].etad[a] * M[i].Dee[a * M[i].m + c] * M[i].etad[c];
        }
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        double scale, rate = energy_rate(m, d, &scale);
        double e = fabs(rate + P) / fmax(P, scale);
        if (e > worst_d) worst_d = e;
        if (e > 1e-7) fail_msg("damped tree %d: dE/dt = %.6g, minus the damping power %.6g", t, rate, -P);
        assert_true(P > 1e-3 * scale); /* the damping is not negligible */
        free(M);
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
    }
    print_message("dE/dt: undamped worst %.2e of the energy scale; damped: equals -P_damp to %.2e\n", worst, worst_d);
}

static void quat_mat(const double *qt, double E[9]) {
    double w = qt[0], x = qt[1], y = qt[2], z = qt[3];
    E[0] = 1 - 2 * (y * y + z * z); E[1] = 2 * (x * y - w * z); E[2] = 2 * (x * z + w * y);
    E[3] = 2 * (x * y + w * z); E[4] = 1 - 2 * (x * x + z * z); E[5] = 2 * (y * z - w * x);
    E[6] = 2 * (x * z - w * y); E[7] = 2 * (y * z + w * x); E[8] = 1 - 2 * (x * x + y * y);
}
static void cross(const double *a, const double *b, double *c) {
    c[0] = a[1] * b[2] - a[2] * b[1]; c[1] = a[2] * b[0] - a[0] * b[2]; c[2] = a[0] * b[1] - a[1] * b[0];
}

/* world linear momentum and angular momentum about the world origin of one free modal body */
static void momentum(const modes *M, double mass, const double *mc, const double Io[9], const double *q, const double *v,
                     double *out) {
    const int m = M->m;
    double S[3], pe[3] = {0, 0, 0}, re[3] = {0, 0, 0}, p[3], h[3], t[3], E[9];
    for (int r = 0; r < 3; r++) {
        S[r] = mc[r];
        for (int i = 0; i < m; i++) {
            S[r] += M->Pt[r * m + i] * q[7 + i];
            pe[r] += M->Pt[r * m + i] * v[6 + i];
            re[r] += M->Pr[r * m + i] * v[6 + i];
        }
    }
    const double *lv = v, *w = v + 3;
    cross(w, S, t);
    for (int r = 0; r < 3; r++) p[r] = mass * lv[r] + t[r] + pe[r];
    cross(S, lv, t);
    for (int r = 0; r < 3; r++) h[r] = t[r] + Io[3 * r] * w[0] + Io[3 * r + 1] * w[1] + Io[3 * r + 2] * w[2] + re[r];
    quat_mat(q + 3, E);
    double P[3], H[3];
    for (int r = 0; r < 3; r++) {
        P[r] = E[3 * r] * p[0] + E[3 * r + 1] * p[1] + E[3 * r + 2] * p[2];
        H[r] = E[3 * r] * h[0] + E[3 * r + 1] * h[1] + E[3 * r + 2] * h[2];
    }
    cross(q, P, t);
    for (int r = 0; r < 3; r++) { out[r] = P[r]; out[3 + r] = H[r] + t[r]; }
}

static void test_free_floating_momentum(void **s) {
    (void)s;
    rng r = {99};
    double worst = 0;
    for (int t = 0; t < 10; t++) {
        vt_builder *b = vt_builder_create();
        vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = "plate";
        d.joint = VT_JOINT_FREE;
        d.mass = 2;
        for (int c = 0; c < 3; c++) d.com[c] = rng_range(&r, -0.1, 0.1);
        d.inertia[0] = 0.05; d.inertia[1] = 0.07; d.inertia[2] = 0.1; d.inertia[3] = 0.01;
        for (int c = 0; c < 3; c++) d.q[c] = rng_range(&r, -1, 1);
        double qt[4] = {rng_range(&r, -1, 1), rng_range(&r, -1, 1), rng_range(&r, -1, 1), rng_range(&r, -1, 1)};
        double nq = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        for (int c = 0; c < 4; c++) d.q[3 + c] = qt[c] / nq;
        for (int c = 0; c < 6; c++) d.v[c] = rng_range(&r, -2, 2);
        vt_error err;
        assert_int_equal(vt_builder_add_body(b, &d, &err), 0);
        modes M;
        random_modes(&r, &M, 1 + t % 4, 0.1, t % 2);
        assert_true(set_modes(b, 0, &M));
        vt_model *m = compile_ok(b);
        vt_data *dd = vt_data_create(m);
        assert_int_equal(vt_forward(m, dd, &err), VT_OK);
        const int nq2 = vt_model_nq(m), nv = vt_model_nv(m);
        double q0[13], v0[12], a0[12], q[13], v[12], mc[3], Io[9];
        memcpy(q0, vt_data_q(dd), sizeof(double) * (size_t)nq2);
        memcpy(v0, vt_data_v(dd), sizeof(double) * (size_t)nv);
        memcpy(a0, vt_data_qdd(dd), sizeof(double) * (size_t)nv);
        double cc = d.com[0] * d.com[0] + d.com[1] * d.com[1] + d.com[2] * d.com[2];
        double Ic[9] = {d.inertia[0], d.inertia[3], d.inertia[4], d.inertia[3], d.inertia[1], d.inertia[5], d.inertia[4], d.inertia[5], d.inertia[2]};
        for (int i = 0; i < 3; i++) {
            mc[i] = d.mass * d.com[i];
            for (int j = 0; j < 3; j++) Io[3 * i + j] = Ic[3 * i + j] + d.mass * ((i == j) * cc - d.com[i] * d.com[j]);
        }
        /* d/ds of the momenta along the motion, Richardson-extrapolated central differences */
        double rate[6], hs[2] = {1e-3, 5e-4}, D[2][6], scale = 0;
        for (int k = 0; k < 2; k++) {
            double pp[6], pm[6];
            for (int sg = -1; sg <= 1; sg += 2) {
                memcpy(q, q0, sizeof q);
                for (int c = 0; c < nv; c++) v[c] = v0[c] + sg * hs[k] * a0[c];
                vt_integrate_q(m, q, v0, sg * hs[k]);
                momentum(&M, d.mass, mc, Io, q, v, sg > 0 ? pp : pm);
            }
            for (int c = 0; c < 6; c++) D[k][c] = (pp[c] - pm[c]) / (2 * hs[k]);
        }
        double p0[6];
        momentum(&M, d.mass, mc, Io, q0, v0, p0);
        for (int c = 0; c < 6; c++) { rate[c] = (4 * D[1][c] - D[0][c]) / 3; scale = fmax(scale, fabs(p0[c])); }
        double e = 0;
        for (int c = 0; c < 6; c++) e = fmax(e, fabs(rate[c]) / fmax(1, scale));
        if (e > worst) worst = e;
        /* the modal coordinates really move: a test of the coupling, not of a rigid body */
        double an = 0;
        for (int c = 6; c < nv; c++) an = fmax(an, fabs(a0[c]));
        assert_true(an > 1e-2);
        if (e > 1e-10) fail_msg("case %d: momentum rate %.3g (momentum scale %.3g)", t, e, scale);
        vt_data_free(dd);
        vt_model_free(m);
        vt_builder_free(b);
    }
    print_message("free-floating modal body: worst momentum rate %.2e\n", worst);
}

/* x <- A^-1 x by Gaussian elimination (A, n x n row-major, destroyed): the tests' own small solve */
static void gauss_solve(int n, double *A, double *x) {
    for (int c = 0; c < n; c++)
        for (int i = c + 1; i < n; i++) {
            double f = A[i * n + c] / A[c * n + c];
            for (int j = c; j < n; j++) A[i * n + j] -= f * A[c * n + j];
            x[i] -= f * x[c];
        }
    for (int i = n - 1; i >= 0; i--) {
        for (int j = i + 1; j < n; j++) x[i] -= A[i * n + j] * x[j];
        x[i] /= A[i * n + i];
    }
}

static void test_welded_modal_body(void **s) {
    (void)s;
    rng r = {5};
    for (int t = 0; t < 6; t++) {
        vt_builder *b = vt_builder_create();
        vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = "beam";
        d.mass = 3;
        d.com[0] = 0.4;
        d.inertia[0] = 0.01; d.inertia[1] = d.inertia[2] = 0.2;
        for (int c = 0; c < 3; c++) { d.origin_xyz[c] = rng_range(&r, -1, 1); d.origin_rpy[c] = rng_range(&r, -3, 3); }
        vt_error err;
        assert_int_equal(vt_builder_add_body(b, &d, &err), 0);
        modes M;
        const int m = 1 + t;
        random_modes(&r, &M, m, 0.05, 1);
        assert_true(set_modes(b, 0, &M));
        vt_model *mo = compile_ok(b);
        vt_data *dd = vt_data_create(mo);
        if (vt_forward(mo, dd, &err) != VT_OK) fail_msg("%s", err.msg);
        /* eta_ddot = -Mee^-1 (Kee eta + Dee etad), by Gaussian elimination here */
        double A[36], x[6];
        memcpy(A, M.Mee, sizeof(double) * (size_t)(m * m));
        for (int i = 0; i < m; i++) {
            x[i] = 0;
            for (int j = 0; j < m; j++) x[i] -= M.Kee[i * m + j] * M.eta[j] + M.Dee[i * m + j] * M.etad[j];
        }
        gauss_solve(m, A, x);
        double e = rel_err(vt_data_qdd(dd), x, m);
        if (e > 1e-13) fail_msg("welded, %d modes: %.3g", m, e);
        const double *acc = vt_data_body_acc(dd, 0);
        for (int c = 0; c < 6; c++) assert_true(acc[c] == 0);
        vt_data_free(dd);
        vt_model_free(mo);
        vt_builder_free(b);
    }
}

/* a pendulum: a beam on a revolute joint, with (flex) or without modes */
static vt_builder *pendulum(const modes *M, double kscale) {
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "beam";
    d.mass = 2;
    d.com[0] = 0.5;
    d.com[2] = 0.02;
    d.inertia[0] = 0.01; d.inertia[1] = d.inertia[2] = 0.17;
    d.joint = VT_JOINT_REVOLUTE;
    d.axis[0] = 0; d.axis[1] = 1; d.axis[2] = 0;
    d.q[0] = 0.7;
    d.v[0] = 1.3;
    vt_error err;
    assert_int_equal(vt_builder_add_body(b, &d, &err), 0);
    if (M) {
        modes K = *M;
        for (int k = 0; k < K.m * K.m; k++) K.Kee[k] *= kscale;
        for (int k = 0; k < K.m; k++) K.eta[k] = K.etad[k] = 0;
        assert_true(set_modes(b, 0, &K));
    }
    return b;
}

/* Stiff limit: with Kee scaled by 1e8, at its quasi-static deflection (eta_ddot = 0, eta_dot = 0)
 * the flexible pendulum's joint acceleration is the rigid one's */
static double stiff_gap(const modes *M, double kscale, double rigid_qdd) {
    vt_builder *b = pendulum(M, kscale);
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    vt_error err;
    const int nm = M->m;
    double *q = vt_data_q(d);
    for (int it = 0; it < 50; it++) { /* eta <- eta + (kscale Kee)^-1 Mee eta_ddot */
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const double *a = vt_data_qdd(d) + 1;
        double y[6], A[36], amax = 0;
        for (int i = 0; i < nm; i++) {
            y[i] = 0;
            for (int j = 0; j < nm; j++) y[i] += M->Mee[i * nm + j] * a[j];
            amax = fmax(amax, fabs(a[i]));
        }
        if (amax < 1e-12) break;
        for (int k = 0; k < nm * nm; k++) A[k] = kscale * M->Kee[k];
        gauss_solve(nm, A, y);
        for (int i = 0; i < nm; i++) q[1 + i] += y[i];
    }
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    double gap = fabs(vt_data_qdd(d)[0] - rigid_qdd) / fmax(1, fabs(rigid_qdd));
    vt_data_free(d);
    vt_model_free(m);
    vt_builder_free(b);
    return gap;
}

static void test_stiff_limit(void **s) {
    (void)s;
    rng r = {8};
    modes M;
    random_modes(&r, &M, 3, 0.3, 0);
    vt_builder *b = pendulum(NULL, 1);
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    vt_error err;
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    double rigid = vt_data_qdd(d)[0];
    vt_data_free(d);
    vt_model_free(m);
    vt_builder_free(b);
    double soft = stiff_gap(&M, 1, rigid), stiff = stiff_gap(&M, 1e8, rigid);
    print_message("stiff limit: |qdd - qdd_rigid| relative %.2e with Kee, %.2e with 1e8 Kee\n", soft, stiff);
    assert_true(stiff <= 1e-6);
    assert_true(soft > 1e-4); /* the modes matter when soft: the check above can fail */
}

static void rpy_of(const double E[9], double rpy[3]) {
    rpy[1] = -asin(E[6]);
    rpy[0] = atan2(E[7], E[8]);
    rpy[2] = atan2(E[3], E[0]);
}

/* flex off: the modal bodies move rigidly at their current eta; the same system built rigid by
 * hand (first moment m c + Pt eta, joint frames moved and turned by the node) gives the same numbers */
static void test_flex_off(void **s) {
    (void)s;
    rng r = {1234};
    const double mass = 1.5, com[3] = {0.3, 0.05, -0.02}, Ic[6] = {0.02, 0.05, 0.06, 0.003, -0.002, 0.001};
    modes M;
    random_modes(&r, &M, 3, 0.2, 1);
    double Phi[9], Psi[9];
    for (int k = 0; k < 9; k++) { Phi[k] = rng_range(&r, -0.3, 0.3); Psi[k] = rng_range(&r, -2, 2); }
    const double p0[3] = {0.6, 0.1, 0}, rpy0[3] = {0.3, -0.2, 0.5};
    /* the flexible description, flex off */
    vt_builder *bf = vt_builder_create();
    vt_builder_set_effect(bf, VT_EFFECT_FLEX, 0);
    vt_body_desc a, c;
    vt_body_desc_init(&a);
    a.name = "arm"; a.joint = VT_JOINT_REVOLUTE; a.axis[2] = 0; a.axis[1] = 1;
    a.mass = mass; memcpy(a.com, com, sizeof com); memcpy(a.inertia, Ic, sizeof Ic);
    a.q[0] = 0.4; a.v[0] = -0.7;
    vt_body_desc_init(&c);
    c.name = "hand"; c.parent = "arm"; c.joint = VT_JOINT_UNIVERSAL;
    c.axis[0] = 1; c.axis[2] = 0; c.axis2[1] = 1; c.axis2[2] = 0;
    c.mass = 0.5; c.com[0] = 0.1; c.inertia[0] = c.inertia[1] = c.inertia[2] = 0.004;
    memcpy(c.origin_xyz, p0, sizeof p0); memcpy(c.origin_rpy, rpy0, sizeof rpy0);
    c.q[0] = 0.2; c.q[1] = -0.3; c.v[0] = 0.5; c.v[1] = 0.9;
    vt_error err;
    assert_int_equal(vt_builder_add_body(bf, &a, &err), 0);
    assert_int_equal(vt_builder_add_body(bf, &c, &err), 1);
    assert_true(set_modes(bf, 0, &M));
    assert_int_equal(vt_builder_set_node(bf, 1, 3, Phi, Psi, &err), VT_OK);
    vt_model *mf = compile_ok(bf);
    assert_false(vt_model_effects(mf) & VT_EFFECT_FLEX);
    /* by hand: com' = c + Pt eta / m, I_c' about com' keeping I_o; origin p0 + Phi eta, rotation exp(Psi eta) R0 */
    double S[3], dP[3] = {0, 0, 0}, th[3] = {0, 0, 0};
    for (int k = 0; k < 3; k++) {
        S[k] = mass * com[k];
        for (int i = 0; i < 3; i++) { S[k] += M.Pt[k * 3 + i] * M.eta[i]; dP[k] += Phi[k * 3 + i] * M.eta[i]; th[k] += Psi[k * 3 + i] * M.eta[i]; }
    }
    double c2[3] = {S[0] / mass, S[1] / mass, S[2] / mass}, cc0 = 0, cc2 = 0;
    for (int k = 0; k < 3; k++) { cc0 += com[k] * com[k]; cc2 += c2[k] * c2[k]; }
    const int ix[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};
    vt_body_desc a2 = a, c3 = c;
    for (int k = 0; k < 3; k++) a2.com[k] = c2[k];
    for (int t = 0; t < 6; t++) {
        int i = ix[t][0], j = ix[t][1];
        double Io = Ic[t] + mass * ((i == j) * cc0 - com[i] * com[j]);
        a2.inertia[t] = Io - mass * ((i == j) * cc2 - c2[i] * c2[j]);
    }
    double an = sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2]), K[9] = {0, -th[2], th[1], th[2], 0, -th[0], -th[1], th[0], 0};
    double Ex[9], R0[9], Rn[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double k2 = 0;
            for (int t = 0; t < 3; t++) k2 += K[3 * i + t] * K[3 * t + j];
            Ex[3 * i + j] = (i == j) + sin(an) / an * K[3 * i + j] + (1 - cos(an)) / (an * an) * k2;
        }
    double cr = cos(rpy0[0]), sr = sin(rpy0[0]), cp = cos(rpy0[1]), sp = sin(rpy0[1]), cy = cos(rpy0[2]), sy = sin(rpy0[2]);
    double R0v[9] = {cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, sy * cp, sy * sp * sr + cy * cr,
                     sy * sp * cr - cy * sr, -sp, cp * sr, cp * cr};
    memcpy(R0, R0v, sizeof R0);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Rn[3 * i + j] = Ex[3 * i] * R0[j] + Ex[3 * i + 1] * R0[3 + j] + Ex[3 * i + 2] * R0[6 + j];
    for (int k = 0; k < 3; k++) c3.origin_xyz[k] = p0[k] + dP[k];
    rpy_of(Rn, c3.origin_rpy);
    vt_builder *br = vt_builder_create();
    assert_int_equal(vt_builder_add_body(br, &a2, &err), 0);
    assert_int_equal(vt_builder_add_body(br, &c3, &err), 1);
    vt_model *mr = compile_ok(br);
    vt_data *df = vt_data_create(mf), *dr = vt_data_create(mr);
    assert_int_equal(vt_forward(mf, df, &err), VT_OK);
    assert_int_equal(vt_forward(mr, dr, &err), VT_OK);
    const double *qf = vt_data_qdd(df), *qr = vt_data_qdd(dr);
    double x[3] = {qf[0], qf[4], qf[5]};
    double e = rel_err(x, qr, 3);
    print_message("flex off vs the rigid system by hand: %.2e\n", e);
    assert_true(e <= 1e-12);
    for (int k = 1; k <= 3; k++) assert_true(qf[k] == 0); /* eta_ddot reported 0 */
    double ef = rel_err(vt_data_body_acc(df, 1), vt_data_body_acc(dr, 1), 6);
    assert_true(ef <= 1e-12);
    /* kinetic energy with eta_dot taken as 0; the potential adds the strain energy */
    double Tf, Vf, Tr, Vr, strain = 0;
    vt_energy(mf, df, &Tf, &Vf);
    vt_energy(mr, dr, &Tr, &Vr);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) strain += 0.5 * M.eta[i] * M.Kee[i * 3 + j] * M.eta[j];
    assert_true(fabs(Tf - Tr) <= 1e-12 * fmax(1, Tr));
    assert_true(fabs(Vf - Vr - strain) <= 1e-12 * fmax(1, fabs(Vr)));
    /* the reference agrees, and the locked coordinates do not move */
    double rq[6], qdot[7];
    assert_int_equal(vt_reference_forward(mf, df, 1, rq, NULL, &err), VT_OK);
    assert_true(rel_err(rq, qf, vt_model_nv(mf)) <= 1e-12);
    vt_qdot(mf, vt_data_q(df), vt_data_v(df), qdot);
    for (int k = 1; k <= 3; k++) assert_true(qdot[k] == 0);
    vt_data_free(df); vt_data_free(dr);
    vt_model_free(mf); vt_model_free(mr);
    vt_builder_free(bf); vt_builder_free(br);
}

/* flex off with the bodies deformed, on `vtdyn generate --flex`'s beams: each joint sits on its
 * parent's tip node with R0 = E3 and an axis along y or z, so at rest it runs the sparse axis kernels;
 * at eta != 0 the node turns the frame and every pass must take the general kernel for it. Against
 * the long-double reference, without and with a loop (the loop stage reads the same flag). */
static void test_flex_off_deformed_nodes(void **s) {
    (void)s;
    for (int loops = 0; loops <= 1; loops++) {
        vt_generate_options o = {.kind = "chain", .n = 6, .joint = "revolute", .flex = 2, .seed = 3};
        vt_error err;
        vt_builder *b = generated_builder(&o);
        vt_builder_set_effect(b, VT_EFFECT_FLEX, 0);
        if (loops) { /* the tip to a point of the world (3 independent rows at this state) */
            const double xa[3] = {0.1, 0, 0}, xb[3] = {0.3, 0.2, 0}, zero[3] = {0, 0, 0};
            assert_true(vt_builder_add_loop(b, "tip", "ball", "b5", xa, zero, "world", xb, zero, 0, &err) >= 0);
        }
        vt_model *m = compile_ok(b);
        vt_data *d = vt_data_create(m);
        double *q = vt_data_q(d);
        int deformed = 0;
        for (int i = 0; i < vt_model_nbodies(m); i++) {
            vt_layout L;
            vt_model_layout(m, i, &L);
            for (int j = 0; j < L.nm; j++, deformed++) q[L.q_offset + L.nq + j] = j ? -0.002 : 0.003;
        }
        assert_true(deformed >= 10);
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const int nv = vt_model_nv(m);
        double *rq = malloc(sizeof(double) * (size_t)nv);
        assert_int_equal(vt_reference_forward(m, d, 1, rq, NULL, &err), VT_OK);
        double e = rel_err(vt_data_qdd(d), rq, nv);
        print_message("flex off, deformed nodes, %d loop(s): %.2e against the long-double reference\n", loops, e);
        assert_true(e <= 1e-10);
        free(rq);
        vt_data_free(d);
        vt_model_free(m);
        vt_builder_free(b);
    }
}

/* M_i(eta)'s positive-definiteness test (modal.c) skips its factorisation while a bound says the
 * matrix stays definite. A body whose two modes carry all but 1e-6 of its transverse mass (the
 * beam's case, where the plain eigenvalue bound is useless) is stepped along eta up to and beyond
 * where M(eta) stops being definite: vt_forward must refuse exactly where a dense factorisation of
 * M(eta), formed here from the scene's numbers, fails. */
static int dense_pd(int n, double *A) {
    for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        for (int t = 0; t < j; t++) s -= A[j * n + t] * A[j * n + t];
        if (!(s > 1e-12)) return s > -1e-12 ? -1 : 0; /* -1: too near the boundary to call */
        const double l = sqrt(s);
        A[j * n + j] = l;
        for (int i = j + 1; i < n; i++) {
            double x = A[i * n + j];
            for (int t = 0; t < j; t++) x -= A[i * n + t] * A[j * n + t];
            A[i * n + j] = x / l;
        }
    }
    return 1;
}

static void test_mass_pd_boundary(void **s) {
    (void)s;
    const double mass = 1, eps = 1e-6, c = sqrt(mass * (1 - eps));
    const double mc[3] = {0.5, 0, 0}, Io[3] = {0.02, 0.4, 0.4};
    const double Pt[6] = {0, 0, c, 0, 0, c}, Pr[6] = {0, 0, 0, -0.5 / c, 0.5 / c, 0}, Mee[4] = {1, 0, 0, 1},
                 Kee[4] = {100, 0, 0, 100};
    const double dirs[3][2] = {{1, 0}, {0.6, 0.8}, {-0.3, 1}};
    int ok = 0, refused = 0;
    for (int di = 0; di < 3; di++)
        for (int st = 0; st <= 60; st++) {
            const double t = 1e-8 * pow(10, st / 6.0);
            const double eta[2] = {t * dirs[di][0], t * dirs[di][1]};
            vt_builder *b = vt_builder_create();
            vt_body_desc d;
            vt_body_desc_init(&d);
            d.name = "beam"; d.joint = VT_JOINT_REVOLUTE; d.mass = mass;
            memcpy(d.com, mc, sizeof d.com);
            d.inertia[0] = Io[0]; d.inertia[1] = Io[1]; d.inertia[2] = Io[2];
            vt_error err;
            assert_int_equal(vt_builder_add_body(b, &d, &err), 0);
            assert_int_equal(vt_builder_set_flex(b, 0, 2, Pt, Pr, Mee, Kee, NULL, eta, NULL, &err), VT_OK);
            vt_model *m = compile_ok(b);
            vt_data *dd = vt_data_create(m);
            const vt_status got = vt_forward(m, dd, &err);
            /* M(eta) = [[m E3, -[S]x, Pt], [[S]x, I_o, Pr], [Pt^T, Pr^T, Mee]], S = m c + Pt eta */
            double S[3], M[64] = {0};
            for (int r = 0; r < 3; r++) S[r] = mass * mc[r] + Pt[2 * r] * eta[0] + Pt[2 * r + 1] * eta[1];
            const double X[9] = {0, -S[2], S[1], S[2], 0, -S[0], -S[1], S[0], 0};
            for (int r = 0; r < 3; r++) {
                M[r * 8 + r] = mass;
                M[(3 + r) * 8 + 3 + r] = Io[r];
                for (int q = 0; q < 3; q++) { M[r * 8 + 3 + q] = -X[3 * r + q]; M[(3 + r) * 8 + q] = X[3 * r + q]; }
                for (int i = 0; i < 2; i++) {
                    M[r * 8 + 6 + i] = M[(6 + i) * 8 + r] = Pt[2 * r + i];
                    M[(3 + r) * 8 + 6 + i] = M[(6 + i) * 8 + 3 + r] = Pr[2 * r + i];
                }
            }
            for (int i = 0; i < 2; i++)
                for (int l = 0; l < 2; l++) M[(6 + i) * 8 + 6 + l] = Mee[2 * i + l];
            const int pd = dense_pd(8, M);
            if (pd == 1) { assert_int_equal(got, VT_OK); ok++; }
            if (pd == 0) {
                assert_int_equal(got, VT_E_SINGULAR);
                assert_non_null(strstr(err.msg, "modal mass matrix"));
                refused++;
            }
            vt_data_free(dd);
            vt_model_free(m);
            vt_builder_free(b);
        }
    printf("M(eta) definite at %d amplitudes, refused at %d, as a dense factorisation says\n", ok, refused);
    assert_true(ok > 20 && refused > 20);
}

/* the scene writer keeps modal data: the same bits back */
static void test_roundtrip_and_errors(void **s) {
    (void)s;
    vt_generate_options o = {.kind = "random", .n = 30, .joint = "mixed", .flex = 3, .seed = 5};
    vt_error err;
    vt_builder *b = generated_builder(&o);
    char *j = vt_builder_to_json(b);
    vt_builder *b2;
    assert_int_equal(vt_scene_parse(j, strlen(j), "roundtrip", &b2, &err), VT_OK);
    free(j);
    vt_model *m1 = compile_ok(b), *m2 = compile_ok(b2);
    vt_data *d1 = vt_data_create(m1), *d2 = vt_data_create(m2);
    assert_int_equal(vt_forward(m1, d1, &err), VT_OK);
    assert_int_equal(vt_forward(m2, d2, &err), VT_OK);
    assert_memory_equal(vt_data_qdd(d1), vt_data_qdd(d2), sizeof(double) * (size_t)vt_model_nv(m1));
    /* a deformation too large for the small-deformation model: an error naming the body */
    vt_layout L;
    vt_model_layout(m1, 7, &L);
    for (int k = 0; k < L.nm; k++) vt_data_q(d1)[L.q_offset + L.nq + k] = 0.5;
    assert_int_equal(vt_forward(m1, d1, &err), VT_E_SINGULAR);
    assert_non_null(strstr(err.msg, "body 'b7'"));
    assert_non_null(strstr(err.msg, "modal mass matrix"));
    vt_data_free(d1); vt_data_free(d2);
    vt_model_free(m1); vt_model_free(m2);
    /* a node whose columns do not match the parent's modes; a node on a rigid parent */
    double Phi[6] = {0}, Psi[6] = {0};
    assert_int_equal(vt_builder_set_node(b2, 3, 2, Phi, Psi, &err), VT_OK);
    assert_null(vt_compile(b2, &err));
    assert_non_null(strstr(err.msg, "body 'b3'.joint.node"));
    vt_builder_free(b2);
    vt_builder_free(b);
    vt_builder *b3 = vt_builder_create();
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "a"; d.mass = 1; d.inertia[0] = d.inertia[1] = d.inertia[2] = 1;
    assert_int_equal(vt_builder_add_body(b3, &d, &err), 0);
    d.name = "b"; d.parent = "a";
    assert_int_equal(vt_builder_add_body(b3, &d, &err), 1);
    assert_int_equal(vt_builder_set_node(b3, 1, 1, Phi, Psi, &err), VT_OK);
    assert_null(vt_compile(b3, &err));
    assert_non_null(strstr(err.msg, "has no flex"));
    /* Mee not positive definite, through the API */
    double Pt[3] = {0, 0, 1}, Pr[3] = {0}, Mee[1] = {-1}, Kee[1] = {1};
    assert_int_equal(vt_builder_set_flex(b3, 0, 1, Pt, Pr, Mee, Kee, NULL, NULL, NULL, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "body 'a'.flex.Mee: modal mass not positive definite"));
    double z[3] = {0, 0, 0};
    vt_builder_free(b3);
    /* a loop through a modal body and its node, flex on and off: a flexible arm and a hand on its
     * tip node, the hand's tip held by a ball where it is */
    vt_builder *b4 = vt_builder_create();
    vt_body_desc_init(&d);
    d.name = "arm"; d.joint = VT_JOINT_REVOLUTE; d.mass = 1; d.com[0] = 0.25;
    d.inertia[0] = 0.01; d.inertia[1] = d.inertia[2] = 0.02; d.v[0] = 0.5;
    assert_int_equal(vt_builder_add_body(b4, &d, &err), 0);
    vt_body_desc_init(&d);
    d.name = "hand"; d.parent = "arm"; d.joint = VT_JOINT_REVOLUTE; d.origin_xyz[0] = 0.5; d.mass = 0.5;
    d.com[0] = 0.15; d.inertia[0] = 0.002; d.inertia[1] = d.inertia[2] = 0.004; d.q[0] = 0.8;
    assert_int_equal(vt_builder_add_body(b4, &d, &err), 1);
    double Pt4[3] = {0, 0.3, 0}, Pr4[3] = {0, 0, 0.05}, K4[1] = {100}, Phi4[3] = {0, 1, 0}, Psi4[3] = {0, 0, 2};
    assert_int_equal(vt_builder_set_flex(b4, 0, 1, Pt4, Pr4, NULL, K4, NULL, NULL, NULL, &err), VT_OK);
    assert_int_equal(vt_builder_set_node(b4, 1, 1, Phi4, Psi4, &err), VT_OK);
    const double tip[3] = {0.3, 0, 0}, at[3] = {0.5 + 0.3 * cos(0.8), 0.3 * sin(0.8), 0};
    assert_true(vt_builder_add_loop(b4, "l", "ball", "hand", tip, z, "world", at, z, 0, &err) >= 0);
    for (int flex = 1; flex >= 0; flex--) {
        vt_builder_set_effect(b4, VT_EFFECT_FLEX, flex);
        vt_model *m3 = compile_ok(b4);
        vt_data *d3 = vt_data_create(m3);
        double q3[4];
        if (vt_forward(m3, d3, &err) != VT_OK) fail_msg("flex %d: %s", flex, err.msg);
        assert_int_equal(vt_reference_forward_loops(m3, d3, 1, q3, NULL, NULL, NULL, &err), VT_OK);
        assert_true(rel_err(vt_data_qdd(d3), q3, vt_model_nv(m3)) <= 1e-12);
        assert_int_equal(vt_data_loop_rank(d3), 2); /* the out-of-plane row is redundant */
        vt_data_free(d3);
        vt_model_free(m3);
    }
    vt_builder_free(b4);
}

/* the example scene of scene.md (a crank, a flexible beam, a tip on the beam's node, a ball loop to
 * the world): what a user reading the spec runs first */
static void test_spec_example(void **s) {
    (void)s;
    char path[512];
    snprintf(path, sizeof path, "%s/scene-format.md", VTDYN_DOCS_DIR);
    char *md = slurp(path);
    assert_non_null(md);
    char *a = strstr(md, "```json\n"), *e = a ? strstr(a + 8, "```") : NULL;
    assert_non_null(a);
    assert_non_null(e);
    a += 8;
    *e = 0;
    vt_builder *b;
    vt_error err;
    if (vt_scene_parse(a, strlen(a), "scene.md example", &b, &err) != VT_OK) fail_msg("%s", err.msg);
    free(md);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m);
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("%s", err.msg);
    const int nv = vt_model_nv(m);
    double ref[16];
    int rank = 0;
    assert_int_equal(vt_reference_forward_loops(m, d, 1, ref, NULL, NULL, &rank, &err), VT_OK);
    double e1 = rel_err(vt_data_qdd(d), ref, nv);
    print_message("scene.md example: qdd error %.2e against the long-double reference, rank %d of %d\n", e1,
                  vt_data_loop_rank(d), vt_model_loop_rows(m));
    assert_true(e1 <= 1e-12);
    assert_int_equal(rank, vt_data_loop_rank(d));
    vt_data_free(d);
    vt_model_free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_modal_trees),
        cmocka_unit_test(test_random_modal_loops),
        cmocka_unit_test(test_energy_rate),
        cmocka_unit_test(test_free_floating_momentum),
        cmocka_unit_test(test_welded_modal_body),
        cmocka_unit_test(test_stiff_limit),
        cmocka_unit_test(test_flex_off),
        cmocka_unit_test(test_flex_off_deformed_nodes),
        cmocka_unit_test(test_roundtrip_and_errors),
        cmocka_unit_test(test_spec_example),
        cmocka_unit_test(test_mass_pd_boundary),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
