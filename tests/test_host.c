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

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_state_edits),
        cmocka_unit_test(test_single_steps),
        cmocka_unit_test(test_callback_time),
        cmocka_unit_test(test_callback_work),
        cmocka_unit_test(test_options_init),
        cmocka_unit_test(test_bad_indices),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
