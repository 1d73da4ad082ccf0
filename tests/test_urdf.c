/* URDF import: the robots of data/urdf against MuJoCo's forward dynamics and the dense
 * reference, and every URDF rule of scene.md (inertial rotation, default axis, continuous,
 * floating base, damping on and off, each warning, each error with its line). */
#include "testutil.h"
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

static int flat(const cJSON *a, double *out, int cap) {
    int n = 0;
    for (const cJSON *x = a ? a->child : NULL; x && n < cap; x = x->next) out[n++] = x->valuedouble;
    return n;
}

static void test_robots_vs_mujoco(void **s) {
    (void)s;
    const char *robots[] = {"double_pendulum", "ur5_robot", "panda", "solo12", "rbd-iiwa", "rbd-hyq", "rbd-atlas"};
    for (int r = 0; r < 7; r++) {
        char path[512];
        snprintf(path, sizeof path, "%s/urdf/%s.urdf", VTDYN_DATA_DIR, robots[r]);
        vt_builder *b;
        vt_error err;
        assert_int_equal(vt_urdf_load(path, 0, &b, &err), VT_OK);
        vt_builder_set_effect(b, VT_EFFECT_SPRINGS, 0); /* MuJoCo ran without joint damping */
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        int nq = vt_model_nq(m), nv = vt_model_nv(m);
        for (int k = 0; k < 3; k++) {
            char sp[512], rp[512];
            snprintf(sp, sizeof sp, "%s/reference/urdf/urdf-%s-%d.state.json", VTDYN_DATA_DIR, robots[r], k);
            snprintf(rp, sizeof rp, "%s/reference/urdf/urdf-%s-%d.json", VTDYN_DATA_DIR, robots[r], k);
            char *st = slurp(sp), *rt = slurp(rp);
            cJSON *S = cJSON_Parse(st), *R = cJSON_Parse(rt);
            assert_int_equal(flat(cJSON_GetObjectItem(S, "q"), vt_data_q(d), nq), nq);
            assert_int_equal(flat(cJSON_GetObjectItem(S, "v"), vt_data_v(d), nv), nv);
            assert_int_equal(vt_forward(m, d, &err), VT_OK);
            double ref[64], dense[64];
            assert_int_equal(flat(cJSON_GetObjectItem(R, "qdd"), ref, 64), nv);
            double e = rel_err(vt_data_qdd(d), ref, nv);
            assert_int_equal(vt_reference_forward(m, d, 1, dense, NULL, &err), VT_OK);
            double e2 = rel_err(vt_data_qdd(d), dense, nv);
            print_message("%s-%d: vs MuJoCo %.2e, vs dense %.2e\n", robots[r], k, e, e2);
            assert_true(e <= 1e-9);
            assert_true(e2 <= 1e-10);
            cJSON_Delete(S); cJSON_Delete(R); free(st); free(rt);
        }
        vt_data_free(d);
        vt_model_free(m);
    }
}

/* each robot written as a scene file (vt_builder_to_json) and read back gives the same dynamics */
static void test_robots_as_scene_files(void **s) {
    (void)s;
    const char *robots[] = {"double_pendulum", "ur5_robot", "panda", "solo12", "rbd-iiwa", "rbd-hyq", "rbd-atlas"};
    for (int r = 0; r < 7; r++) {
        char path[512];
        snprintf(path, sizeof path, "%s/urdf/%s.urdf", VTDYN_DATA_DIR, robots[r]);
        for (int fb = 0; fb < 2; fb++) {
            vt_builder *b, *b2;
            vt_error err;
            if (vt_urdf_load(path, fb, &b, &err) != VT_OK) fail_msg("%s (floating %d): %s", robots[r], fb, err.msg);
            char *json = vt_builder_to_json(b);
            assert_non_null(json);
            if (vt_scene_parse(json, strlen(json), robots[r], &b2, &err) != VT_OK) fail_msg("%s", err.msg);
            vt_model *m = compile_ok(b), *m2 = compile_ok(b2);
            vt_data *d = vt_data_create(m), *d2 = vt_data_create(m2);
            int nq = vt_model_nq(m), nv = vt_model_nv(m);
            assert_int_equal(nq, vt_model_nq(m2));
            rng rr = {(unsigned long long)(r + 1)};
            for (int k = 0; k < nq; k++) vt_data_q(d)[k] = rng_range(&rr, -1, 1);
            for (int k = 0; k < nv; k++) vt_data_v(d)[k] = rng_range(&rr, -1, 1);
            if (fb) { /* a unit quaternion for the free root */
                double *qt = vt_data_q(d) + 3, n = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
                for (int k = 0; k < 4; k++) qt[k] /= n;
            }
            memcpy(vt_data_q(d2), vt_data_q(d), sizeof(double) * (size_t)nq);
            memcpy(vt_data_v(d2), vt_data_v(d), sizeof(double) * (size_t)nv);
            if (vt_forward(m, d, &err) != VT_OK) fail_msg("%s (floating %d): %s", robots[r], fb, err.msg);
            if (vt_forward(m2, d2, &err) != VT_OK) fail_msg("%s (floating %d), scene: %s", robots[r], fb, err.msg);
            double e = rel_err(vt_data_qdd(d2), vt_data_qdd(d), nv);
            if (!(e <= 1e-12)) fail_msg("%s (floating %d): URDF vs its scene file %.3g", robots[r], fb, e);
            vt_data_free(d); vt_data_free(d2); vt_model_free(m); vt_model_free(m2);
            vt_builder_free(b); vt_builder_free(b2);
            free(json);
        }
    }
}

static const char *write_tmp(const char *text) {
    static char path[128];
    snprintf(path, sizeof path, "/tmp/vt_urdf_%d.urdf", (int)getpid());
    FILE *f = fopen(path, "w");
    fputs(text, f);
    fclose(f);
    return path;
}

#define ARM(joint_extra, link_extra)                                                                          \
    "<?xml version=\"1.0\"?>\n<robot name=\"arm\">\n  <link name=\"base\"/>\n"                                \
    "  <link name=\"l1\">\n    <inertial>\n      <origin xyz=\"0.1 0.02 -0.03\" rpy=\"0.4 -0.3 1.2\"/>\n"      \
    "      <mass value=\"2.0\"/>\n      <inertia ixx=\"0.03\" ixy=\"0.001\" ixz=\"-0.002\" iyy=\"0.04\" iyz=\"0.003\" izz=\"0.05\"/>\n" \
    "    </inertial>" link_extra "\n  </link>\n"                                                                \
    "  <joint name=\"j1\" type=\"continuous\">\n    <parent link=\"base\"/>\n    <child link=\"l1\"/>\n"       \
    "    <origin xyz=\"0 0 0.3\" rpy=\"0.1 0.2 0.3\"/>" joint_extra "\n  </joint>\n</robot>\n"

/* the same arm through the API: inertia rotated by hand into link axes, axis x (URDF's default) */
static void hand_built(double damping, double *qdd_out, int springs) {
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_body_desc_init(&d);
    d.name = "l1";
    d.joint_name = "j1";
    d.joint = VT_JOINT_REVOLUTE;
    d.axis[0] = 1; d.axis[1] = 0; d.axis[2] = 0;
    d.origin_xyz[2] = 0.3;
    d.origin_rpy[0] = 0.1; d.origin_rpy[1] = 0.2; d.origin_rpy[2] = 0.3;
    d.mass = 2.0;
    d.com[0] = 0.1; d.com[1] = 0.02; d.com[2] = -0.03;
    double r = 0.4, p = -0.3, y = 1.2;
    double R[9] = {cos(y) * cos(p), cos(y) * sin(p) * sin(r) - sin(y) * cos(r), cos(y) * sin(p) * cos(r) + sin(y) * sin(r),
                   sin(y) * cos(p), sin(y) * sin(p) * sin(r) + cos(y) * cos(r), sin(y) * sin(p) * cos(r) - cos(y) * sin(r),
                   -sin(p), cos(p) * sin(r), cos(p) * cos(r)};
    double I[9] = {0.03, 0.001, -0.002, 0.001, 0.04, 0.003, -0.002, 0.003, 0.05}, O[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0;
            for (int a = 0; a < 3; a++)
                for (int c = 0; c < 3; c++) s += R[3 * i + a] * I[3 * a + c] * R[3 * j + c];
            O[3 * i + j] = s;
        }
    d.inertia[0] = O[0]; d.inertia[1] = O[4]; d.inertia[2] = O[8]; d.inertia[3] = O[1]; d.inertia[4] = O[2]; d.inertia[5] = O[5];
    d.spring_d[0] = damping;
    d.q[0] = 0.7;
    d.v[0] = -1.1;
    vt_error err;
    assert_true(vt_builder_add_body(b, &d, &err) >= 0);
    if (!springs) vt_builder_set_effect(b, VT_EFFECT_SPRINGS, 0);
    vt_model *m = compile_ok(b);
    vt_data *dd = vt_data_create(m);
    assert_int_equal(vt_forward(m, dd, &err), VT_OK);
    *qdd_out = vt_data_qdd(dd)[0];
    vt_data_free(dd); vt_model_free(m); vt_builder_free(b);
}

static double urdf_qdd(const char *text, int springs, int floating, vt_builder **keep) {
    vt_builder *b;
    vt_error err;
    if (vt_urdf_load(write_tmp(text), floating, &b, &err) != VT_OK) fail_msg("%s", err.msg);
    if (!springs) vt_builder_set_effect(b, VT_EFFECT_SPRINGS, 0);
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    int off = floating ? 7 : 0, voff = floating ? 6 : 0;
    vt_data_q(d)[off] = 0.7;
    vt_data_v(d)[voff] = -1.1;
    vt_error e2;
    assert_int_equal(vt_forward(m, d, &e2), VT_OK);
    double q = vt_data_qdd(d)[voff];
    if (floating) { /* the root_joint is a free joint, first in the layout */
        vt_layout L;
        vt_model_layout(m, 0, &L);
        assert_string_equal(L.joint, "root_joint");
        assert_int_equal(L.type, VT_JOINT_FREE);
        assert_int_equal(vt_model_nv(m), 7);
    }
    vt_data_free(d); vt_model_free(m);
    if (keep) *keep = b;
    else vt_builder_free(b);
    return q;
}

static void test_rules(void **s) {
    (void)s;
    double a, h;
    /* inertial rotation, default axis (x), continuous -> revolute */
    a = urdf_qdd(ARM("", ""), 1, 0, NULL);
    hand_built(0, &h, 1);
    assert_true(fabs(a - h) <= 1e-12 * fmax(1, fabs(h)));
    /* damping -> the joint damper, switched by springs */
    a = urdf_qdd(ARM("\n    <dynamics damping=\"0.8\"/>", ""), 1, 0, NULL);
    hand_built(0.8, &h, 1);
    assert_true(fabs(a - h) <= 1e-12 * fmax(1, fabs(h)));
    double a_off = urdf_qdd(ARM("\n    <dynamics damping=\"0.8\"/>", ""), 0, 0, NULL);
    hand_built(0, &h, 1);
    assert_true(fabs(a_off - h) <= 1e-12 * fmax(1, fabs(h)));
    assert_true(fabs(a - a_off) > 1e-3);
    /* floating base: a free root_joint first (the base needs mass of its own to float) */
    const char *fl = "<robot name=\"f\"><link name=\"base\"><inertial><mass value=\"3\"/>"
                     "<inertia ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.2\" iyz=\"0\" izz=\"0.25\"/></inertial></link>"
                     "<link name=\"l1\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>"
                     "<joint name=\"j1\" type=\"revolute\"><parent link=\"base\"/><child link=\"l1\"/><origin xyz=\"0.2 0 0\"/></joint></robot>";
    urdf_qdd(fl, 1, 1, NULL);
}

static void test_warnings(void **s) {
    (void)s;
    char cmd_path[512];
    vt_builder *b;
    urdf_qdd(ARM("\n    <limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/>\n    <dynamics damping=\"0.1\" friction=\"0.5\"/>\n    <mimic joint=\"j0\"/>",
                 "\n    <visual><geometry><box size=\"1 1 1\"/></geometry></visual>\n    <collision><geometry><box size=\"1 1 1\"/></geometry></collision>"),
             1, 0, &b);
    const char *w = vt_builder_warnings(b);
    const char *expect[] = {"ignored limits (1: j1)", "ignored friction (1: j1)", "ignored mimic (1: j1)", "ignored visuals (1: l1)",
                            "ignored collisions (1: l1)"};
    for (int k = 0; k < 5; k++)
        if (!strstr(w, expect[k])) fail_msg("missing warning '%s' in:\n%s", expect[k], w);
    vt_builder_free(b);
    /* non-physical inertia and a massless moving link: accepted, each named */
    const char *odd =
        "<robot name=\"odd\"><link name=\"base\"/>"
        "<link name=\"bad\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"3\"/></inertial></link>"
        "<link name=\"ghost\"/><link name=\"tip\"><inertial><mass value=\"1\"/><inertia ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"/></inertial></link>"
        "<joint name=\"a\" type=\"revolute\"><parent link=\"base\"/><child link=\"bad\"/><axis xyz=\"0 0 1\"/></joint>"
        "<joint name=\"b\" type=\"revolute\"><parent link=\"bad\"/><child link=\"ghost\"/></joint>"
        "<joint name=\"c\" type=\"revolute\"><parent link=\"ghost\"/><child link=\"tip\"/><origin xyz=\"1 0 0\"/><axis xyz=\"0 1 0\"/></joint>"
        "<transmission name=\"t1\"/><gazebo/><sensor name=\"cam\" type=\"camera\"><parent link=\"tip\"/></sensor>"
        "<gazebo reference=\"tip\"><sensor name=\"imu\" type=\"imu\"/></gazebo></robot>";
    vt_error err;
    assert_int_equal(vt_urdf_load(write_tmp(odd), 0, &b, &err), VT_OK);
    w = vt_builder_warnings(b);
    assert_non_null(strstr(w, "link 'bad': inertia not physically possible"));
    assert_non_null(strstr(w, "massless moving link (ghost)"));
    assert_non_null(strstr(w, "ignored transmissions (1: t1)"));
    assert_non_null(strstr(w, "ignored unknown extensions (1: gazebo)"));
    assert_non_null(strstr(w, "ignored sensors (2: cam, gazebo sensor)"));
    /* written as a scene and read back: the same doubles and the same dynamics, the non-physical
     * inertia kept (inertia_unchecked) with its warning, as the header promises (issue 20) */
    char *json = vt_builder_to_json(b);
    assert_non_null(json);
    assert_non_null(strstr(json, "\"inertia_unchecked\": true"));
    vt_builder *b2;
    if (vt_scene_parse(json, strlen(json), "odd.json", &b2, &err) != VT_OK) fail_msg("%s", err.msg);
    assert_non_null(strstr(vt_builder_warnings(b2), "inertia_unchecked"));
    char *json2 = vt_builder_to_json(b2);
    assert_string_equal(json, json2);
    vt_model *m1 = compile_ok(b), *m2 = compile_ok(b2);
    vt_data *d1 = vt_data_create(m1), *d2 = vt_data_create(m2);
    for (int k = 0; k < vt_model_nq(m1); k++) vt_data_q(d1)[k] = vt_data_q(d2)[k] = 0.3 * (k + 1);
    assert_int_equal(vt_forward(m1, d1, &err), VT_OK);
    assert_int_equal(vt_forward(m2, d2, &err), VT_OK);
    assert_memory_equal(vt_data_qdd(d1), vt_data_qdd(d2), sizeof(double) * (size_t)vt_model_nv(m1));
    vt_data_free(d1); vt_data_free(d2); vt_model_free(m1); vt_model_free(m2);
    free(json); free(json2);
    vt_builder_free(b2);
    vt_builder_free(b);
    /* a robot's <limit> and <safety_controller> name its joint once in the warning */
    snprintf(cmd_path, sizeof cmd_path, "%s/urdf/panda.urdf", VTDYN_DATA_DIR);
    assert_int_equal(vt_urdf_load(cmd_path, 0, &b, &err), VT_OK);
    w = vt_builder_warnings(b);
    assert_non_null(strstr(w, "ignored limits"));
    assert_null(strstr(w, "panda_joint1, panda_joint1"));
    vt_builder_free(b);
}

static void test_errors(void **s) {
    (void)s;
    struct { const char *text, *expect; } cases[] = {
        {"<robot name=\"x\">\n<link name=\"a\">\n</robot>\n", ":3: malformed XML"},
        {"<robot name=\"x\">\n<link name=\"a\"/>\n<joint name=\"j\" type=\"fixed\">\n<parent link=\"nope\"/>\n<child link=\"a\"/>\n</joint>\n</robot>\n",
         ":4: joint 'j': parent link 'nope' does not exist"},
        {"<robot name=\"x\">\n<link name=\"a\"/>\n<joint name=\"j\" type=\"fixed\">\n<parent link=\"a\"/>\n<child link=\"b\"/>\n</joint>\n</robot>\n",
         ":5: joint 'j': child link 'b' does not exist"},
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\n"
         "<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"c\"/></joint>\n"
         "<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/>\n<child link=\"c\"/></joint>\n</robot>\n",
         ":5: joint 'j2': link 'c' already has a parent (joint 'j1'): a link with two parents"},
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/>\n"
         "<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n"
         "<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint>\n</robot>\n",
         "no root link: the joints form a cycle"},
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\n<axis xyz=\"0 0 0\"/></joint>\n</robot>\n",
         ":4: joint 'j': zero axis"},
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"helical\"><parent link=\"a\"/><child link=\"b\"/></joint>\n</robot>\n",
         ":3: joint 'j': unknown type 'helical'"},
        {"<model/>\n", "the document is not a <robot>"},
        /* found by fuzzing (issue 20): each once accepted or misreported */
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"fixed\"><parent link=\"a\"/>"
         "<child link=\"b\"/></joint>\n<link name=\"c\"/>\n<joint name=\"j\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>\n</robot>\n",
         ":5: joint 'j' defined twice (also line 3)"},
        {"<robot name=\"x\">\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"fixed\"><parent link=\"b\"/>"
         "\n<child link=\"b\"/></joint>\n</robot>\n",
         ":4: joint 'j': link 'b' is both its parent and its child"},
        {"<?xml version=\"1.0\"?>\n<!DOCTYPE robot [\n<!ENTITY e \"0 0 1\">\n]>\n<robot name=\"x\"><link name=\"a\"/></robot>\n",
         ":2: a document type declaration (<!DOCTYPE)"},
        {"<robot name=\"x\">\n<link name=\"a\"/>\n<link name=\"a\"/>\n</robot>\n", ":3: link 'a' defined twice (also line 2)"},
        /* found by fuzz_urdf: one link and no joint gave a builder without bodies, whose scene did not read back */
        {"<robot name=\"x\">\n<link name=\"a\"/>\n</robot>\n", ":1: the robot has no joint: nothing moves"},
        {"<robot name=\"x\">\n<link name=\"a\"/>\n<link name=\"b\"/><link name=\"c\"/>\n"
         "<joint name=\"j1\" type=\"fixed\"><parent link=\"c\"/><child link=\"b\"/></joint>\n"
         "<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>\n</robot>\n",
         "the joints form a cycle through link"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        vt_builder *b = NULL;
        vt_error err;
        const char *path = write_tmp(cases[k].text);
        assert_int_not_equal(vt_urdf_load(path, 0, &b, &err), VT_OK);
        assert_null(b);
        if (!strstr(err.msg, cases[k].expect) || !strstr(err.msg, path))
            fail_msg("case %zu: '%s', expected '%s'", k, err.msg, cases[k].expect);
    }
    /* through the CLI: exit 2 with the file and line */
    char cmd[512];
    snprintf(cmd, sizeof cmd, "%s accel %s > /dev/null 2>&1", VTDYN_CLI, write_tmp(cases[1].text));
    int st = system(cmd);
    assert_int_equal(WEXITSTATUS(st), 2);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_robots_vs_mujoco),
        cmocka_unit_test(test_robots_as_scene_files),
        cmocka_unit_test(test_rules),
        cmocka_unit_test(test_warnings),
        cmocka_unit_test(test_errors),
    };
    int r = cmocka_run_group_tests(tests, NULL, NULL);
    char path[128];
    snprintf(path, sizeof path, "/tmp/vt_urdf_%d.urdf", (int)getpid());
    remove(path);
    return r;
}
