/* vtdyn generate: deterministic bytes, scenes that load, and the state cli.md prescribes. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void test_deterministic_and_loadable(void **s) {
    (void)s;
    const char *kinds[] = {"chain", "binary", "random", "comb"}, *joints[] = {"revolute", "spherical", "prismatic", "mixed"};
    for (int k = 0; k < 4; k++)
        for (int j = 0; j < 4; j++)
            for (int fb = 0; fb < 2; fb++) {
                vt_generate_options o = {.kind = kinds[k], .n = 37, .joint = joints[j], .free_base = fb, .seed = 5};
                vt_error err;
                char *a = vt_generate(&o, &err), *b = vt_generate(&o, &err);
                assert_non_null(a);
                assert_string_equal(a, b);
                vt_builder *bl;
                assert_int_equal(vt_scene_parse(a, strlen(a), "gen", &bl, &err), VT_OK);
                vt_model *m = compile_ok(bl);
                assert_int_equal(vt_model_nbodies(m), 37);
                vt_data *d = vt_data_create(m);
                assert_int_equal(vt_forward(m, d, &err), VT_OK);
                vt_data_free(d); vt_model_free(m); vt_builder_free(bl);
                free(a); free(b);
            }
    /* another seed gives another random tree */
    vt_generate_options o1 = {.kind = "random", .n = 50, .seed = 1}, o2 = {.kind = "random", .n = 50, .seed = 2};
    vt_error err;
    char *a = vt_generate(&o1, &err), *b = vt_generate(&o2, &err);
    assert_true(strcmp(a, b) != 0);
    free(a); free(b);
}

/* the command line prints the library's bytes */
static void test_cli_bytes(void **s) {
    (void)s;
    char cmd[512], path[64];
    snprintf(path, sizeof path, "/tmp/vt_gen_%d.json", (int)getpid()); /* ctest runs copies at once */
    snprintf(cmd, sizeof cmd, "%s generate random --n 20 --joint mixed --free-base --seed 9 > %s", VTDYN_CLI, path);
    assert_int_equal(system(cmd), 0);
    char *a = slurp(path);
    vt_generate_options o = {.kind = "random", .n = 20, .joint = "mixed", .free_base = 1, .seed = 9};
    vt_error err;
    char *b = vt_generate(&o, &err);
    assert_string_equal(a, b);
    free(a); free(b);
    remove(path);
}

/* rods of 1 kg and 0.1 m, children at the tip, axes y, z, y, ...; v_k = 0.2 cos(k+1), q_k = 0.1 sin(k+1) */
static void test_prescribed_state(void **s) {
    (void)s;
    vt_generate_options o = {.kind = "chain", .n = 6, .joint = "revolute", .free_base = 1};
    vt_error err;
    char *a = vt_generate(&o, &err);
    vt_builder *bl;
    assert_int_equal(vt_scene_parse(a, strlen(a), "gen", &bl, &err), VT_OK);
    vt_model *m = compile_ok(bl);
    vt_data *d = vt_data_create(m);
    int nv = vt_model_nv(m);
    assert_int_equal(nv, 6 + 5);
    for (int k = 0; k < nv; k++) assert_true(fabs(vt_data_v(d)[k] - 0.2 * cos(k + 1)) < 1e-15);
    for (int k = 6; k < nv; k++) assert_true(fabs(vt_data_q(d)[k + 1] - 0.1 * sin(k + 1)) < 1e-15);
    /* the free root: position 0.1 sin(1..3), rotation by the vector 0.1 sin(4..6) */
    for (int k = 0; k < 3; k++) assert_true(fabs(vt_data_q(d)[k] - 0.1 * sin(k + 1)) < 1e-15);
    double r[3] = {0.1 * sin(4), 0.1 * sin(5), 0.1 * sin(6)}, th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    assert_true(fabs(vt_data_q(d)[3] - cos(th / 2)) < 1e-15);
    assert_true(fabs(vt_data_q(d)[4] - r[0] / th * sin(th / 2)) < 1e-15);
    assert_non_null(strstr(a, "\"axis\": [0, 0, 1]"));
    assert_non_null(strstr(a, "\"axis\": [0, 1, 0]"));
    assert_non_null(strstr(a, "\"inertia\": [1.0000000000000001e-05, 0.0008333333333333335, 0.0008333333333333335, 0, 0, 0]"));
    vt_data_free(d); vt_model_free(m); vt_builder_free(bl);
    free(a);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_deterministic_and_loadable),
        cmocka_unit_test(test_cli_bytes),
        cmocka_unit_test(test_prescribed_state),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
