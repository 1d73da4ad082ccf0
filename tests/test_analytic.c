/* Closed-form cases, to 1e-12. */
#include "testutil.h"
#include <math.h>
#include <string.h>

#define NEAR(a, b) assert_true(fabs((a) - (b)) <= 1e-12 * fmax(1, fabs(b)))

static vt_model *one_body(vt_body_desc *d, const double g[3]) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    vt_builder_set_gravity(b, g);
    if (vt_builder_add_body(b, d, &err) < 0) fail_msg("%s", err.msg);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

/* a point mass on a massless rod: theta_dd = -(g / L) sin theta */
static void test_simple_pendulum(void **s) {
    (void)s;
    const double L = 0.7, g0 = 9.81;
    for (int k = 0; k < 7; k++) {
        double th = -2.5 + 0.8 * k, thd = 0.3 * k - 1;
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = "bob";
        d.mass = 2.5;
        d.com[2] = -L;
        d.joint = VT_JOINT_REVOLUTE;
        d.axis[0] = 0; d.axis[1] = 1; d.axis[2] = 0;
        d.q[0] = th;
        d.v[0] = thd;
        double g[3] = {0, 0, -g0};
        vt_model *m = one_body(&d, g);
        vt_data *dd = vt_data_create(m);
        vt_error err;
        assert_int_equal(vt_forward(m, dd, &err), VT_OK);
        double expect = -(g0 / L) * sin(th);
        NEAR(vt_data_qdd(dd)[0], expect);
        vt_data_free(dd);
        vt_model_free(m);
    }
}

/* torque-free rigid body in zero gravity: Euler's equations, and v_dot = -w x v (body axes) */
static void test_euler_equations(void **s) {
    (void)s;
    const double I1 = 0.3, I2 = 0.7, I3 = 0.9;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "top";
    d.mass = 1.7;
    d.inertia[0] = I1; d.inertia[1] = I2; d.inertia[2] = I3;
    d.joint = VT_JOINT_FREE;
    double q[7] = {0.1, -0.2, 0.3, 0.5, 0.5, -0.5, 0.5};
    double v[6] = {0.4, -1.1, 0.7, 2.0, -3.0, 1.5};
    memcpy(d.q, q, sizeof q);
    memcpy(d.v, v, sizeof v);
    double g[3] = {0, 0, 0};
    vt_model *m = one_body(&d, g);
    vt_data *dd = vt_data_create(m);
    vt_error err;
    assert_int_equal(vt_forward(m, dd, &err), VT_OK);
    const double *a = vt_data_body_acc(dd, 0), *w = v + 3;
    double wd[3] = {(I2 - I3) * w[1] * w[2] / I1, (I3 - I1) * w[2] * w[0] / I2, (I1 - I2) * w[0] * w[1] / I3};
    double vd[3] = {-(w[1] * v[2] - w[2] * v[1]), -(w[2] * v[0] - w[0] * v[2]), -(w[0] * v[1] - w[1] * v[0])};
    for (int c = 0; c < 3; c++) {
        NEAR(a[3 + c], wd[c]);
        NEAR(a[c], vd[c]);
        /* a free joint to the world: qdd is the body acceleration itself */
        NEAR(vt_data_qdd(dd)[3 + c], wd[c]);
    }
    vt_data_free(dd);
    vt_model_free(m);
}

/* a slider on a tilted axis: q_dd = g . (R0 a), whatever the mass and inertia */
static void test_tilted_prismatic(void **s) {
    (void)s;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "slider";
    d.mass = 3.1;
    d.com[0] = 0.2; d.com[1] = -0.1;
    d.inertia[0] = 0.02; d.inertia[1] = 0.03; d.inertia[2] = 0.04; d.inertia[3] = 0.001;
    d.joint = VT_JOINT_PRISMATIC;
    d.axis[0] = 1; d.axis[1] = 2; d.axis[2] = 2; /* normalised on load: (1, 2, 2) / 3 */
    d.origin_rpy[0] = 0.3; d.origin_rpy[1] = -0.4; d.origin_rpy[2] = 1.1;
    d.q[0] = 0.5;
    d.v[0] = -0.7;
    double g[3] = {0.5, -1.0, -9.81};
    vt_model *m = one_body(&d, g);
    vt_data *dd = vt_data_create(m);
    vt_error err;
    assert_int_equal(vt_forward(m, dd, &err), VT_OK);
    double cr = cos(0.3), sr = sin(0.3), cp = cos(-0.4), sp = sin(-0.4), cy = cos(1.1), sy = sin(1.1);
    double R[9] = {cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, sy * cp, sy * sp * sr + cy * cr,
                   sy * sp * cr - cy * sr, -sp, cp * sr, cp * cr};
    double a[3] = {1.0 / 3, 2.0 / 3, 2.0 / 3}, aw[3];
    for (int i = 0; i < 3; i++) aw[i] = R[3 * i] * a[0] + R[3 * i + 1] * a[1] + R[3 * i + 2] * a[2];
    double expect = g[0] * aw[0] + g[1] * aw[1] + g[2] * aw[2];
    NEAR(vt_data_qdd(dd)[0], expect);
    vt_data_free(dd);
    vt_model_free(m);
}

/* a spinning body falling: v_dot = g_b - w x v, w_dot from Euler's equations (non-diagonal I) */
static void test_free_fall(void **s) {
    (void)s;
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "stone";
    d.mass = 0.8;
    double I[6] = {0.5, 0.6, 0.7, 0.05, -0.02, 0.03};
    memcpy(d.inertia, I, sizeof I);
    d.joint = VT_JOINT_FREE;
    double q[7] = {1, 2, 3, 0.8, 0.2, -0.4, 0.4}; /* normalised on load */
    double n = sqrt(0.64 + 0.04 + 0.16 + 0.16);
    double v[6] = {0.3, 0.2, -0.1, 1.0, -0.5, 2.0};
    memcpy(d.q, q, sizeof q);
    memcpy(d.v, v, sizeof v);
    double g[3] = {0, 0, -9.81};
    vt_model *m = one_body(&d, g);
    vt_data *dd = vt_data_create(m);
    vt_error err;
    assert_int_equal(vt_forward(m, dd, &err), VT_OK);
    double w0 = 0.8 / n, x = 0.2 / n, y = -0.4 / n, z = 0.4 / n;
    double E[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w0 * z), 2 * (x * z + w0 * y),
                   2 * (x * y + w0 * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w0 * x),
                   2 * (x * z - w0 * y), 2 * (y * z + w0 * x), 1 - 2 * (x * x + y * y)};
    double gb[3];
    for (int i = 0; i < 3; i++) gb[i] = E[i] * g[0] + E[3 + i] * g[1] + E[6 + i] * g[2];
    const double *w = v + 3, *a = vt_data_body_acc(dd, 0);
    double Iw[3] = {I[0] * w[0] + I[3] * w[1] + I[4] * w[2], I[3] * w[0] + I[1] * w[1] + I[5] * w[2],
                    I[4] * w[0] + I[5] * w[1] + I[2] * w[2]};
    double tq[3] = {-(w[1] * Iw[2] - w[2] * Iw[1]), -(w[2] * Iw[0] - w[0] * Iw[2]), -(w[0] * Iw[1] - w[1] * Iw[0])};
    /* w_dot = I^-1 tq, checked as I w_dot = tq */
    const double *wd = a + 3;
    double Iwd[3] = {I[0] * wd[0] + I[3] * wd[1] + I[4] * wd[2], I[3] * wd[0] + I[1] * wd[1] + I[5] * wd[2],
                     I[4] * wd[0] + I[5] * wd[1] + I[2] * wd[2]};
    double vd[3] = {gb[0] - (w[1] * v[2] - w[2] * v[1]), gb[1] - (w[2] * v[0] - w[0] * v[2]), gb[2] - (w[0] * v[1] - w[1] * v[0])};
    for (int c = 0; c < 3; c++) {
        NEAR(Iwd[c], tq[c]);
        NEAR(a[c], vd[c]);
    }
    vt_data_free(dd);
    vt_model_free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_simple_pendulum),
        cmocka_unit_test(test_euler_equations),
        cmocka_unit_test(test_tilted_prismatic),
        cmocka_unit_test(test_free_fall),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
