/* What a host simulator does between and inside steps: edits of the state between calls are
 * honoured by every integrator, single steps, the time of each evaluation in the callback, and the
 * energy balance with the callback's forces. */
#include "testutil.h"
#include <math.h>
#include <string.h>

static const vt_integrator methods[] = {VT_INT_EULER, VT_INT_SYMPLECTIC, VT_INT_RK4, VT_INT_DOPRI5, VT_INT_BDF};
static const char *const names[] = {"euler", "symplectic-euler", "rk4", "dopri5", "bdf"};

/* a 4-body revolute/spherical tree under gravity, with springs and dampers */
static vt_model *tree(void) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    const vt_joint_type types[4] = {VT_JOINT_REVOLUTE, VT_JOINT_SPHERICAL, VT_JOINT_REVOLUTE, VT_JOINT_PRISMATIC};
    const char *nm[4] = {"b0", "b1", "b2", "b3"}, *par[4] = {"world", "b0", "b1", "b0"};
    for (int j = 0; j < 4; j++) {
        vt_body_desc d;
        mixed_body(&d, j, types[j], nm[j], par[j]);
        if (types[j] == VT_JOINT_REVOLUTE || types[j] == VT_JOINT_PRISMATIC) { d.spring_k[0] = 2; d.spring_d[0] = 0.1; }
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

static vt_sim *sim_of(const vt_model *m, vt_data *d, int k) {
    vt_sim_options o;
    vt_sim_options_init(&o);
    o.method = methods[k];
    o.dt = 1e-3;
    o.rtol = 1e-10;
    o.atol = 1e-12;
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) fail_msg("%s: %s", names[k], err.msg);
    return s;
}

/* a body teleported mid-run continues from its new state: the run equals a fresh one started there */
static void test_state_edits(void **st) {
    (void)st;
    vt_model *m = tree();
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    vt_error err;
    for (int k = 0; k < 5; k++) {
        vt_data *a = vt_data_create(m), *b = vt_data_create(m);
        vt_sim *sa = sim_of(m, a, k);
        assert_int_equal(vt_sim_advance(sa, 0.3, &err), VT_OK);
        /* the teleport: every joint somewhere else, moving differently */
        double q[32], v[32];
        memcpy(q, vt_data_q(a), sizeof(double) * (size_t)nq);
        for (int i = 0; i < nq; i++) q[i] += 0.05 * (i + 1);
        for (int i = 0; i < nv; i++) v[i] = 0.3 * cos(i + 2.0);
        memcpy(vt_data_q(a), q, sizeof(double) * (size_t)nq);
        memcpy(vt_data_v(a), v, sizeof(double) * (size_t)nv);
        assert_int_equal(vt_sim_advance(sa, 0.6, &err), VT_OK);
        assert_int_equal(vt_sim_restarts(sa), 1);
        /* the same state given to a fresh sim at t = 0.3 */
        memcpy(vt_data_q(b), q, sizeof(double) * (size_t)nq);
        memcpy(vt_data_v(b), v, sizeof(double) * (size_t)nv);
        vt_sim *sb = sim_of(m, b, k);
        assert_int_equal(vt_sim_set_time(sb, 0.3, &err), VT_OK);
        assert_int_equal(vt_sim_advance(sb, 0.6, &err), VT_OK);
        double e = fmax(rel_err(vt_data_q(a), vt_data_q(b), nq), rel_err(vt_data_v(a), vt_data_v(b), nv));
        print_message("%-16s after a teleport at t = 0.3: %.2e from a fresh run started there\n", names[k], e);
        /* fixed steps: the same arithmetic, bit for bit; adaptive: both restarted there, within tolerance */
        if (k <= 2) assert_true(e == 0);
        else assert_true(e <= 1e-7);
        assert_true(fabs(vt_sim_time(sa) - 0.6) < 1e-12);
        vt_sim_free(sa); vt_sim_free(sb);
        vt_data_free(a); vt_data_free(b);
    }
    vt_model_free(m);
}

/* vt_sim_step: fixed steps land on the grid, adaptive ones move on by one internal step */
static void test_single_steps(void **st) {
    (void)st;
    vt_model *m = tree();
    vt_error err;
    for (int k = 0; k < 5; k++) {
        vt_data *d = vt_data_create(m);
        vt_sim *s = sim_of(m, d, k);
        double t = 0;
        for (int i = 1; i <= 20; i++) {
            assert_int_equal(vt_sim_step(s, &err), VT_OK);
            assert_true(vt_sim_time(s) > t);
            t = vt_sim_time(s);
            if (k <= 2) assert_true(t == i * 1e-3);
            assert_int_equal(vt_sim_steps(s), i);
        }
        vt_sim_free(s);
        vt_data_free(d);
    }
    vt_model_free(m);
}

/* a mass on a prismatic joint pushed by F = sin(t) through the callback, no gravity:
 * x(t) = t - sin t. The callback must see the time of every stage. */
typedef struct { double tmin, tmax; long calls; } seen;
static void push(const vt_model *m, vt_data *d, void *user) {
    (void)m;
    seen *w = user;
    double t = vt_data_time(d);
    w->tmin = fmin(w->tmin, t);
    w->tmax = fmax(w->tmax, t);
    w->calls++;
    vt_data_add_joint_force(d, 0, sin(t));
}

static void test_callback_time(void **st) {
    (void)st;
    vt_builder *b = vt_builder_create();
    vt_error err;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "slider";
    d.mass = 1;
    d.inertia[0] = d.inertia[1] = d.inertia[2] = 0.1;
    d.joint = VT_JOINT_PRISMATIC;
    d.axis[0] = 1; d.axis[2] = 0;
    assert_true(vt_builder_add_body(b, &d, &err) >= 0);
    vt_builder_set_effect(b, VT_EFFECT_GRAVITY, 0);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    for (int k = 2; k < 5; k++) {
        vt_data *dd = vt_data_create(m);
        seen w = {1e9, -1e9, 0};
        vt_data_set_force_callback(dd, push, &w);
        vt_sim *s = sim_of(m, dd, k);
        assert_int_equal(vt_sim_advance(s, 1.0, &err), VT_OK);
        double x = vt_data_q(dd)[0], e = fabs(x - (1 - sin(1.0)));
        double ke, pe;
        vt_energy(m, dd, &ke, &pe);
        /* the callback's work is the kinetic energy gained: int sin(t) (1 - cos t) dt over [0, 1] */
        double W = vt_sim_work(s), Wexact = (1 - cos(1.0)) - 0.25 * (1 - cos(2.0));
        print_message("%-8s x(1) error %.2e; callback saw t in [%g, %g] over %ld calls; work %.12f (exact %.12f), "
                      "balance %.2e\n", names[k], e, w.tmin, w.tmax, w.calls, W, Wexact, ke + pe - W);
        assert_true(e <= 1e-8);
        assert_true(w.tmin == 0 && w.tmax >= 1.0 - 1e-12);
        assert_true(fabs(W - Wexact) <= 1e-8);
        assert_true(fabs(ke + pe - W) <= 1e-8);
        vt_sim_free(s);
        vt_data_free(dd);
    }
    vt_model_free(m);
}

/* the case: a 19.62 N lift on a falling 1 kg body, through the callback at the centre of
 * mass: the energy balance closes (it reported 0 J of work) */
static void lift(const vt_model *m, vt_data *d, void *user) {
    (void)m; (void)user;
    const double f[3] = {0, 0, 19.62};
    vt_data_add_body_force(d, 0, f, NULL);
}

static void test_callback_work(void **st) {
    (void)st;
    vt_builder *b = vt_builder_create();
    vt_error err;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "box";
    d.mass = 1;
    d.com[0] = 0.1;
    d.inertia[0] = 0.1; d.inertia[1] = 0.2; d.inertia[2] = 0.25;
    d.joint = VT_JOINT_FREE;
    d.q[3] = 1;
    d.v[3] = 0.5; d.v[4] = -0.2; d.v[0] = 0.3;
    assert_true(vt_builder_add_body(b, &d, &err) >= 0);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    for (int k = 0; k < 5; k++) {
        vt_data *dd = vt_data_create(m);
        vt_data_set_force_callback(dd, lift, NULL);
        double ke, pe;
        vt_energy(m, dd, &ke, &pe);
        const double e0 = ke + pe;
        vt_sim *s = sim_of(m, dd, k);
        assert_int_equal(vt_sim_advance(s, 1.0, &err), VT_OK);
        vt_energy(m, dd, &ke, &pe);
        /* relative to the work: the first-order methods integrate it to their own O(h) */
        double W = vt_sim_work(s), bal = (ke + pe - e0 - W) / fmax(1, fabs(W));
        print_message("%-16s lift: work %.9f J, energy change %.9f J, balance %.2e\n", names[k], W, ke + pe - e0, bal);
        assert_true(W > 5); /* 19.62 N over the body's rise of about 4.9 m */
        assert_true(fabs(bal) <= (k <= 1 ? 5e-3 : 1e-9));
        vt_sim_free(s);
        vt_data_free(dd);
    }
    vt_model_free(m);
}

static void test_options_init(void **st) {
    (void)st;
    vt_sim_options o;
    memset(&o, 0x5a, sizeof o);
    vt_sim_options_init(&o);
    assert_int_equal(o.method, VT_INT_RK4);
    assert_true(o.dt == 1e-3 && o.rtol == 1e-8 && o.atol == 1e-10 && o.stabilization == 0);
    vt_model *m = tree();
    vt_data *d = vt_data_create(m);
    vt_error err;
    o.method = VT_INT_DOPRI5;
    o.atol = 0;
    assert_null(vt_sim_create(m, d, &o, &err));
    assert_non_null(strstr(err.msg, "atol"));
    vt_data_free(d);
    vt_model_free(m);
}

/* every call that takes an index or a pointer checks it (CI runs this under ASan): no read out of
 * bounds, the documented answer instead */
static void test_bad_indices(void **st) {
    (void)st;
    vt_model *m = tree();
    vt_data *d = vt_data_create(m);
    vt_error err;
    const int n = vt_model_nbodies(m);
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    const int bad[] = {-1, n, 99, -1000000};
    for (int k = 0; k < 4; k++) {
        double r[3] = {7, 7, 7}, E[9] = {7}, w[6] = {7};
        vt_data_body_pose(d, bad[k], r, E);
        assert_true(r[0] == 0 && r[2] == 0 && E[0] == 0 && E[8] == 0);
        assert_null(vt_data_body_vel(d, bad[k]));
        assert_null(vt_data_body_acc(d, bad[k]));
        assert_true(isnan(vt_data_body_pivot(d, bad[k])));
        vt_layout L;
        vt_model_layout(m, bad[k], &L);
        assert_int_equal(L.parent, -2);
        assert_string_equal(L.body, "");
        assert_int_equal(vt_model_seed_number(m, bad[k]), -1);
        int f, len, sub;
        vt_model_branch(m, bad[k], &f, &len, &sub);
        assert_int_equal(f, -1);
        const char *nm, *ty;
        int rows, a, b;
        vt_model_loop(m, bad[k], &nm, &ty, &rows, &a, &b);
        assert_int_equal(rows, 0);
        vt_data_loop_wrench(d, bad[k], w);
        assert_true(w[0] == 0);
        const double f3[3] = {1, 2, 3};
        vt_data_add_body_force(d, bad[k], f3, f3); /* ignored */
        vt_data_add_joint_force(d, bad[k] < 0 ? bad[k] : vt_model_nv(m) + bad[k], 1.0);
    }
    assert_null(vt_data_create(NULL));
    assert_int_equal(vt_forward(NULL, d, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "NULL model"));
    assert_int_equal(vt_forward(m, NULL, &err), VT_E_INPUT);
    assert_int_equal(vt_model_body_index(m, NULL), -1);
    assert_int_equal(vt_model_body_index(NULL, "b0"), -1);
    assert_int_equal(vt_sim_step(NULL, &err), VT_E_INPUT);
    assert_int_equal(vt_sim_advance(NULL, 1, &err), VT_E_INPUT);
    assert_int_equal(vt_builder_add_body(NULL, NULL, &err), -1);
    vt_model *m2 = tree();
    assert_int_equal(vt_forward(m2, d, &err), VT_E_INPUT); /* a data of another model */
    assert_non_null(strstr(err.msg, "another model"));
    vt_model_free(m2);
    vt_data_free(d);
    vt_model_free(m);
    /* a free body described with vt_body_desc_init alone: its zero quaternion is the identity */
    vt_builder *b = vt_builder_create();
    vt_body_desc bd;
    vt_body_desc_init(&bd);
    bd.name = "floater";
    bd.mass = 1;
    bd.inertia[0] = bd.inertia[1] = bd.inertia[2] = 0.1;
    bd.joint = VT_JOINT_FREE;
    if (vt_builder_add_body(b, &bd, &err) < 0) fail_msg("%s", err.msg);
    vt_model *mf = compile_ok(b);
    vt_builder_free(b);
    vt_data *df = vt_data_create(mf);
    assert_true(vt_data_q(df)[3] == 1 && vt_data_q(df)[4] == 0);
    assert_int_equal(vt_forward(mf, df, &err), VT_OK);
    assert_true(fabs(vt_data_qdd(df)[2] + 9.81) < 1e-12); /* free fall: linear acceleration along z */
    vt_data_free(df);
    vt_model_free(mf);
}


/* ---- model queries, persistent loads, world arrays, com and momentum ---------------------- */
static void test_model_queries(void **st) {
    (void)st;
    vt_builder *b = vt_builder_create();
    vt_error err;
    const char *nm[3] = {"base", "arm", "hand"}, *jn[3] = {"j_base", "j_arm", "j_hand"}, *par[3] = {"world", "base", "arm"};
    for (int j = 0; j < 3; j++) {
        vt_body_desc d;
        mixed_body(&d, j, VT_JOINT_REVOLUTE, nm[j], par[j]);
        d.joint_name = jn[j];
        d.inertia[3] = 1e-4 * (j + 1); /* a product of inertia, to see it come back */
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    for (int j = 0; j < 3; j++) {
        assert_string_equal(vt_model_body_name(m, j), nm[j]);
        assert_string_equal(vt_model_joint_name(m, j), jn[j]);
        assert_int_equal(vt_model_joint_index(m, jn[j]), j);
        assert_int_equal(vt_model_body_index(m, jn[j]), -1); /* joints are not bodies */
        assert_int_equal(vt_model_body_parent(m, j), j - 1);
        vt_body_desc d;
        mixed_body(&d, j, VT_JOINT_REVOLUTE, nm[j], par[j]);
        double mass, com[3], I[6];
        assert_int_equal(vt_model_body_inertia(m, j, &mass, com, I), 0);
        assert_true(mass == d.mass);
        for (int c = 0; c < 3; c++) assert_true(com[c] == d.com[c]);
        for (int c = 0; c < 6; c++) assert_true(I[c] == (c == 3 ? 1e-4 * (j + 1) : d.inertia[c]));
    }
    double mass = 7, com[3] = {1, 1, 1}, I[6] = {1, 1, 1, 1, 1, 1};
    for (int bad = -1; bad <= 3; bad += 4) {
        assert_null(vt_model_body_name(m, bad));
        assert_null(vt_model_joint_name(m, bad));
        assert_int_equal(vt_model_body_parent(m, bad), -2);
        assert_int_equal(vt_model_body_inertia(m, bad, &mass, com, I), -1);
        assert_true(mass == 0 && com[0] == 0 && I[5] == 0);
    }
    assert_int_equal(vt_model_joint_index(m, "nope"), -1);
    assert_int_equal(vt_model_joint_index(m, NULL), -1);
    assert_int_equal(vt_model_joint_index(NULL, "j_arm"), -1);
    assert_null(vt_model_body_name(NULL, 0));
    assert_int_equal(vt_model_body_inertia(NULL, 0, NULL, NULL, NULL), -1);
    vt_builder_free(b);
    vt_model_free(m);
}

static void lift_at(const vt_model *m, vt_data *d, void *user) {
    (void)m;
    const double *pf = user; /* point, force */
    vt_error err;
    if (vt_data_add_force_at(d, 2, pf, pf + 3, &err) != VT_OK) fail_msg("%s", err.msg);
}

/* persistent loads give the same accelerations as the same forces from a callback; a force at a
 * point is the force at the com and its moment; their work closes the energy balance */
static void test_persistent_loads(void **st) {
    (void)st;
    vt_model *m = tree();
    vt_error err;
    vt_data *a = vt_data_create(m), *b = vt_data_create(m), *c = vt_data_create(m);
    vt_data_set_threads(a, 1);
    const double pf[6] = {0.3, -0.2, 0.5, 1.5, -2.0, 9.0}; /* a point (world) and a force */
    vt_data_set_force_callback(a, lift_at, (void *)pf);
    assert_int_equal(vt_forward(m, a, &err), VT_OK);
    /* outside a callback: onto the persistent loads, at the pose of the data's q */
    assert_int_equal(vt_data_add_force_at(b, 2, pf, pf + 3, &err), VT_OK);
    assert_int_equal(vt_forward(m, b, &err), VT_OK);
    for (int i = 0; i < vt_model_nv(m); i++) assert_true(fabs(vt_data_qdd(a)[i] - vt_data_qdd(b)[i]) <= 1e-12 * (1 + fabs(vt_data_qdd(a)[i])));
    /* the same wrench set by hand: force at the com, torque (p - x_c) x f */
    double w[6], xc[3];
    vt_data_body_wrench(b, 2, w);
    for (int k = 0; k < 3; k++) assert_true(w[k] == pf[3 + k]);
    vt_kinematics(m, c);
    double r[3], E[9], com[3];
    vt_data_body_pose(c, 2, r, E);
    vt_model_body_inertia(m, 2, NULL, com, NULL);
    for (int k = 0; k < 3; k++) xc[k] = r[k] + E[3 * k] * com[0] + E[3 * k + 1] * com[1] + E[3 * k + 2] * com[2];
    const double l[3] = {pf[0] - xc[0], pf[1] - xc[1], pf[2] - xc[2]};
    const double t[3] = {l[1] * pf[5] - l[2] * pf[4], l[2] * pf[3] - l[0] * pf[5], l[0] * pf[4] - l[1] * pf[3]};
    for (int k = 0; k < 3; k++) assert_true(fabs(w[3 + k] - t[k]) <= 1e-14 * 10);
    vt_data_set_body_wrench(c, 2, pf + 3, t);
    assert_int_equal(vt_forward(m, c, &err), VT_OK);
    for (int i = 0; i < vt_model_nv(m); i++) assert_true(fabs(vt_data_qdd(c)[i] - vt_data_qdd(b)[i]) <= 1e-12 * (1 + fabs(vt_data_qdd(b)[i])));
    /* cleared: back to the unloaded accelerations */
    vt_data *u = vt_data_create(m);
    assert_int_equal(vt_forward(m, u, &err), VT_OK);
    vt_data_clear_body_wrenches(c);
    assert_int_equal(vt_forward(m, c, &err), VT_OK);
    assert_memory_equal(vt_data_qdd(c), vt_data_qdd(u), sizeof(double) * (size_t)vt_model_nv(m));
    /* bad indices and NULLs change nothing */
    vt_data_set_body_wrench(c, 9, pf, pf);
    vt_data_set_body_wrench(NULL, 0, pf, pf);
    vt_data_body_wrench(c, -1, w);
    assert_true(w[0] == 0 && w[5] == 0);
    assert_int_equal(vt_data_add_force_at(c, 4, pf, pf, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "no body 4"));
    assert_int_equal(vt_data_add_force_at(c, 0, NULL, pf, &err), VT_E_INPUT);
    assert_int_equal(vt_data_add_force_at(NULL, 0, pf, pf, &err), VT_E_INPUT);
    assert_int_equal(vt_forward(m, c, &err), VT_OK);
    assert_memory_equal(vt_data_qdd(c), vt_data_qdd(u), sizeof(double) * (size_t)vt_model_nv(m));
    /* energy balance with a persistent load (rk4): its work is counted */
    vt_data *e = vt_data_create(m);
    vt_data_set_body_wrench(e, 0, pf + 3, NULL);
    double ke, pe;
    vt_energy(m, e, &ke, &pe);
    const double e0 = ke + pe;
    vt_sim *s = sim_of(m, e, 2);
    assert_int_equal(vt_sim_advance(s, 0.5, &err), VT_OK);
    vt_energy(m, e, &ke, &pe);
    const double W = vt_sim_work(s);
    print_message("persistent load: work %.9f J, energy change %.9f J\n", W, ke + pe - e0);
    /* the springs' dampers take energy too (counted in W): the balance closes to rk4's accuracy */
    assert_true(fabs(ke + pe - e0 - W) <= 1e-7 * fmax(1, fabs(W)));
    vt_sim_free(s);
    vt_data_free(a); vt_data_free(b); vt_data_free(c); vt_data_free(u); vt_data_free(e);
    vt_model_free(m);
}

/* p and q at the states t + h and t - h along d's motion after a forward call:
 * q(t +- h) = q (+) (+-h) v, v(t +- h) = v +- h qdd */
static void states_around(const vt_model *m, const vt_data *d, vt_data *p, vt_data *q, double h) {
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    const double *q0 = vt_data_q((vt_data *)d), *v0 = vt_data_v((vt_data *)d), *qdd = vt_data_qdd(d);
    memcpy(vt_data_q(p), q0, sizeof(double) * (size_t)nq);
    memcpy(vt_data_q(q), q0, sizeof(double) * (size_t)nq);
    vt_integrate_q(m, vt_data_q(p), v0, h);
    vt_integrate_q(m, vt_data_q(q), v0, -h);
    for (int k = 0; k < nv; k++) { vt_data_v(p)[k] = v0[k] + h * qdd[k]; vt_data_v(q)[k] = v0[k] - h * qdd[k]; }
}

/* skew part of (E+ - E-) / (2h) E^T: the angular velocity in world axes */
static void omega_of(const double *Ep, const double *Em, const double *E, double h, double w[3]) {
    double Wm[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double x = 0;
            for (int k = 0; k < 3; k++) x += (Ep[3 * i + k] - Em[3 * i + k]) / (2 * h) * E[3 * j + k];
            Wm[3 * i + j] = x;
        }
    w[0] = 0.5 * (Wm[7] - Wm[5]); w[1] = 0.5 * (Wm[2] - Wm[6]); w[2] = 0.5 * (Wm[3] - Wm[1]);
}

static vt_model *free_tree(int seed, int gravity, int applied) {
    rng r = {(unsigned long)seed};
    rand_opts o = {0};
    o.n = 12; o.free_base = 1; o.all_types = 1;
    o.effects = VT_EFFECT_VELOCITY | (gravity ? VT_EFFECT_GRAVITY | VT_EFFECT_SPRINGS : 0);
    vt_builder *b = random_tree(&r, &o);
    if (!gravity) vt_builder_set_effect(b, VT_EFFECT_GRAVITY | VT_EFFECT_SPRINGS, 0);
    vt_builder_set_effect(b, VT_EFFECT_APPLIED, applied);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

/* the world arrays agree with the poses, the quaternions with the matrices; world velocities and
 * accelerations are the central differences of the poses and of the velocities along the motion */
static void test_world_arrays(void **st) {
    (void)st;
    for (int seed = 1; seed <= 3; seed++) {
        vt_model *m = free_tree(seed, 1, 1);
        const int n = vt_model_nbodies(m);
        vt_data *d = vt_data_create(m), *p = vt_data_create(m), *q = vt_data_create(m);
        vt_error err;
        assert_int_equal(vt_forward(m, d, &err), VT_OK);
        const double *xp = vt_data_xpos(d), *xq = vt_data_xquat(d), *xm = vt_data_xmat(d);
        for (int i = 0; i < n; i++) {
            double r[3], E[9];
            vt_data_body_pose(d, i, r, E);
            assert_memory_equal(xp + 3 * i, r, sizeof r);
            assert_memory_equal(xm + 9 * i, E, sizeof E);
            const double *u = xq + 4 * i, w = u[0], x = u[1], y = u[2], z = u[3];
            const double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                                 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                                 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
            assert_true(w >= 0 && fabs(w * w + x * x + y * y + z * z - 1) < 1e-14);
            for (int c = 0; c < 9; c++) assert_true(fabs(R[c] - E[c]) < 1e-14);
        }
        const double h = 1e-5;
        states_around(m, d, p, q, h);
        double worst_v = 0, worst_a = 0;
        for (int i = 0; i < n; i++) {
            double vw[6], aw[6], vp[6], vm[6], fd[6];
            vt_data_body_vel_world(d, i, vw);
            vt_data_body_acc_world(d, i, aw);
            const double *xpp = vt_data_xpos(p) + 3 * i, *xpm = vt_data_xpos(q) + 3 * i;
            for (int c = 0; c < 3; c++) fd[c] = (xpp[c] - xpm[c]) / (2 * h);
            omega_of(vt_data_xmat(p) + 9 * i, vt_data_xmat(q) + 9 * i, vt_data_xmat(d) + 9 * i, h, fd + 3);
            for (int c = 0; c < 6; c++) worst_v = fmax(worst_v, fabs(fd[c] - vw[c]) / (1 + fabs(vw[c])));
            vt_data_body_vel_world(p, i, vp);
            vt_data_body_vel_world(q, i, vm);
            for (int c = 0; c < 6; c++) worst_a = fmax(worst_a, fabs((vp[c] - vm[c]) / (2 * h) - aw[c]) / (1 + fabs(aw[c])));
        }
        print_message("seed %d: world velocity vs differences %.1e, acceleration %.1e\n", seed, worst_v, worst_a);
        assert_true(worst_v < 1e-6 && worst_a < 1e-6);
        vt_data_free(d); vt_data_free(p); vt_data_free(q);
        vt_model_free(m);
    }
    assert_null(vt_data_xpos(NULL));
    assert_null(vt_data_xquat(NULL));
    double z[6] = {1, 1, 1, 1, 1, 1};
    vt_data_body_vel_world(NULL, 0, z);
    assert_true(z[0] == 0 && z[5] == 0);
}

/* the momentum rate [dp/dt; dL/dt] from central differences along the motion of d's state */
static void momentum_rate(const vt_model *m, vt_data *d, vt_data *p, vt_data *q, double rate[6], double h0[6]) {
    vt_error err;
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    vt_momentum(m, d, h0);
    const double h = 1e-5;
    states_around(m, d, p, q, h);
    double hp[6], hm[6];
    vt_momentum(m, p, hp);
    vt_momentum(m, q, hm);
    for (int c = 0; c < 6; c++) rate[c] = (hp[c] - hm[c]) / (2 * h);
}

/* momentum: conserved without external loads in zero gravity (its rate along the forward
 * accelerations is zero); a persistent wrench changes the rate by exactly that wrench (about the
 * origin); the linear momentum is the total mass times the com's velocity */
static void test_com_momentum(void **st) {
    (void)st;
    for (int seed = 4; seed <= 6; seed++) {
        for (int applied = 0; applied <= 1; applied++) {
            vt_model *m = free_tree(seed, 0, applied);
            const int n = vt_model_nbodies(m);
            double M = 0;
            for (int i = 0; i < n; i++) { double mi; vt_model_body_inertia(m, i, &mi, NULL, NULL); M += mi; }
            vt_data *d = vt_data_create(m), *p = vt_data_create(m), *q = vt_data_create(m);
            double rate0[6], h0[6], com[3], vcom[3];
            momentum_rate(m, d, p, q, rate0, h0);
            vt_com(m, d, com, vcom);
            double scale = 1;
            for (int c = 0; c < 6; c++) scale = fmax(scale, fabs(h0[c]));
            for (int c = 0; c < 3; c++) assert_true(fabs(h0[c] - M * vcom[c]) <= 1e-12 * scale);
            double worst = 0;
            if (!applied) { /* nothing external: conserved */
                for (int c = 0; c < 6; c++) worst = fmax(worst, fabs(rate0[c]) / scale);
            } else { /* the model's own applied loads act too: the persistent wrench adds to them */
                const double F[3] = {0.7, -1.1, 2.3}, T[3] = {0.2, 0.05, -0.4};
                const int body = n - 1;
                vt_data_set_body_wrench(d, body, F, T);
                vt_data_set_body_wrench(p, body, F, T);
                vt_data_set_body_wrench(q, body, F, T);
                double rate1[6], h1[6], r[3], E[9], c0[3], xc[3], want[6];
                momentum_rate(m, d, p, q, rate1, h1);
                vt_kinematics(m, d);
                vt_data_body_pose(d, body, r, E);
                vt_model_body_inertia(m, body, NULL, c0, NULL);
                for (int k = 0; k < 3; k++) xc[k] = r[k] + E[3 * k] * c0[0] + E[3 * k + 1] * c0[1] + E[3 * k + 2] * c0[2];
                for (int k = 0; k < 3; k++) want[k] = F[k];
                want[3] = xc[1] * F[2] - xc[2] * F[1] + T[0];
                want[4] = xc[2] * F[0] - xc[0] * F[2] + T[1];
                want[5] = xc[0] * F[1] - xc[1] * F[0] + T[2];
                for (int c = 0; c < 6; c++) worst = fmax(worst, fabs(rate1[c] - rate0[c] - want[c]) / scale);
            }
            print_message("seed %d %s: momentum rate against the external wrench %.1e (|h| %.2f)\n", seed,
                          applied ? "with a persistent wrench" : "free, zero gravity", worst, scale);
            assert_true(worst < 1e-6);
            vt_data_free(d); vt_data_free(p); vt_data_free(q);
            vt_model_free(m);
        }
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_state_edits),
        cmocka_unit_test(test_single_steps),
        cmocka_unit_test(test_callback_time),
        cmocka_unit_test(test_callback_work),
        cmocka_unit_test(test_options_init),
        cmocka_unit_test(test_bad_indices),
        cmocka_unit_test(test_model_queries),
        cmocka_unit_test(test_persistent_loads),
        cmocka_unit_test(test_world_arrays),
        cmocka_unit_test(test_com_momentum),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
