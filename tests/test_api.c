/* The C API for host simulators: loads added by a force callback at each evaluation equal the same
 * loads given as constant applied forces in the description; the callback sees the current state. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct { int body; double F[3], T[3]; int k; double tau; int calls; double seen_q0; } loads;

static void cb(const vt_model *m, vt_data *d, void *user) {
    loads *L = user;
    (void)m;
    L->calls++;
    L->seen_q0 = vt_data_q(d)[0];
    double r[3], E[9];
    vt_data_body_pose(d, L->body, r, E); /* poses are readable inside */
    assert_true(fabs(E[0] * E[0] + E[3] * E[3] + E[6] * E[6] - 1) < 1e-12);
    vt_data_add_body_force(d, L->body, L->F, L->T);
    vt_data_add_joint_force(d, L->k, L->tau);
}

/* 12 bodies: a free root, then spherical, revolute, universal, prismatic ... in two branches of
 * interleaved scene indices (1, 3, 5, ... and 2, 4, 6, ...), so that the pass order is not the
 * scene's and a coordinate's layout index is not its pass-order one (tau_eff is kept in pass
 * order); `loaded` gives body `lb` the constant force/torque and coordinate k the extra tau in the
 * description itself */
static vt_model *system12(int loaded, const loads *L) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    const vt_joint_type types[4] = {VT_JOINT_SPHERICAL, VT_JOINT_REVOLUTE, VT_JOINT_UNIVERSAL, VT_JOINT_PRISMATIC};
    char name[16], parent[16];
    int voff = 0;
    for (int i = 0; i < 12; i++) {
        vt_body_desc d;
        snprintf(name, sizeof name, "b%d", i);
        snprintf(parent, sizeof parent, "b%d", i <= 2 ? 0 : i - 2);
        mixed_body(&d, i, i == 0 ? VT_JOINT_FREE : types[i % 4], name, i ? parent : "world");
        const int nv = vt_joint_type_nv(d.joint, 0);
        if (loaded && i == L->body) { memcpy(d.force, L->F, sizeof d.force); memcpy(d.torque, L->T, sizeof d.torque); }
        if (loaded && L->k >= voff && L->k < voff + nv) d.tau[L->k - voff] = L->tau;
        voff += nv;
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

static void test_callback_equals_constant_loads(void **s) {
    (void)s;
    for (int body = 0; body < 12; body += 3) {
        loads L = {.body = body, .F = {1.5, -0.3, 2.0}, .T = {0.2, 0.1, -0.4}, .k = 2 + body, .tau = 0.7};
        vt_model *m1 = system12(1, &L), *m2 = system12(0, &L);
        assert_int_not_equal(vt_model_seed_number(m1, 2), 3); /* the scene order is not the pass order */
        vt_data *d1 = vt_data_create(m1), *d2 = vt_data_create(m2);
        vt_data_set_force_callback(d2, cb, &L);
        vt_error err;
        assert_int_equal(vt_forward(m1, d1, &err), VT_OK);
        assert_int_equal(vt_forward(m2, d2, &err), VT_OK);
        assert_int_equal(L.calls, 1);
        assert_true(L.seen_q0 == vt_data_q(d2)[0]);
        int nv = vt_model_nv(m1);
        double e = rel_err(vt_data_qdd(d2), vt_data_qdd(d1), nv);
        if (!(e <= 1e-13)) fail_msg("body %d: callback loads vs description loads %.3g", body, e);
        /* a second call adds nothing left over from the first */
        assert_int_equal(vt_forward(m2, d2, &err), VT_OK);
        assert_true(rel_err(vt_data_qdd(d2), vt_data_qdd(d1), nv) <= 1e-13);
        /* with the callback removed the loads are gone */
        vt_data_set_force_callback(d2, NULL, NULL);
        assert_int_equal(vt_forward(m2, d2, &err), VT_OK);
        assert_true(rel_err(vt_data_qdd(d2), vt_data_qdd(d1), nv) > 1e-6);
        vt_data_free(d1); vt_data_free(d2); vt_model_free(m1); vt_model_free(m2);
        L.calls = 0;
    }
}

static void test_version(void **s) {
    (void)s;
    char v[32];
    snprintf(v, sizeof v, "%d.%d.%d", VTDYN_VERSION_MAJOR, VTDYN_VERSION_MINOR, VTDYN_VERSION_PATCH);
    assert_string_equal(vt_version(), v);
}

/* names are looked up by hash (builder, compile, vt_model_body_index): every generated name finds its
 * scene index, "world" and unknown names none, and a duplicate among 20000 is still caught by name */
static void test_name_lookup(void **s) {
    (void)s;
    vt_generate_options o = {.kind = "random", .n = 20000, .joint = "revolute", .seed = 3};
    vt_model *m = generated_model(&o, 0);
    char name[32];
    for (int i = 0; i < 20000; i++) {
        snprintf(name, sizeof name, "b%d", i);
        assert_int_equal(vt_model_body_index(m, name), i);
    }
    assert_int_equal(vt_model_body_index(m, "world"), -1);
    assert_int_equal(vt_model_body_index(m, "b20000"), -1);
    assert_int_equal(vt_model_body_index(m, ""), -1);
    vt_model_free(m);
    vt_builder *b = vt_builder_create();
    vt_error err;
    for (int i = 0; i <= 20000; i++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        snprintf(name, sizeof name, "b%d", i == 20000 ? 12345 : i);
        d.name = name;
        d.mass = 1;
        d.inertia[0] = d.inertia[1] = d.inertia[2] = 0.1;
        int r = vt_builder_add_body(b, &d, &err);
        if (i < 20000) assert_int_equal(r, i);
        else {
            assert_int_equal(r, -1);
            assert_non_null(strstr(err.msg, "duplicate name 'b12345' (also bodies[12345])"));
        }
    }
    vt_builder_free(b);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_callback_equals_constant_loads),
        cmocka_unit_test(test_version),
        cmocka_unit_test(test_name_lookup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
