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

/* --loops K: every generated looped scene evaluates, its initial state on the manifold (phi and C v
 * below 1e-12): every kind and joint mix, n from 3 to 50, 1 to 3 loops, 20 seeds each */
static void test_looped_scenes_evaluate(void **s) {
    (void)s;
    const char *kinds[] = {"chain", "binary", "random", "comb"}, *joints[] = {"revolute", "spherical", "prismatic", "mixed"};
    const int ns[] = {3, 4, 6, 10, 17, 30, 50};
    int count = 0, redundant = 0, by_joint[4] = {0, 0, 0, 0};
    double worst = 0;
    for (int k = 0; k < 4; k++)
        for (int j = 0; j < 4; j++)
            for (int a = 0; a < 7; a++)
                for (int L = 1; L <= 3; L++)
                    for (int seed = 1; seed <= 20; seed++) {
                        if (strcmp(kinds[k], "random") && seed > 1) continue; /* only random trees have seeds */
                        vt_generate_options o = {.kind = kinds[k], .n = ns[a], .joint = joints[j], .loops = L, .seed = (unsigned)seed,
                                                 .free_base = seed % 2 == 0};
                        vt_model *m = generated_model(&o, 0);
                        vt_data *d = vt_data_create(m);
                        vt_error err;
                        if (vt_forward(m, d, &err) != VT_OK)
                            fail_msg("generate %s --n %d --joint %s --loops %d --seed %d%s: %s", kinds[k], ns[a], joints[j], L, seed,
                                     o.free_base ? " --free-base" : "", err.msg);
                        const int r = vt_model_loop_rows(m);
                        double phi[18], pd[18];
                        vt_loop_rates(m, d, phi, pd);
                        for (int i = 0; i < r; i++) worst = fmax(worst, fmax(fabs(phi[i]), fabs(pd[i])));
                        redundant += vt_data_loop_rank(d) < r;
                        by_joint[j] += vt_data_loop_rank(d) < r;
                        count++;
                        vt_data_free(d);
                        vt_model_free(m);
                    }
    print_message("%d generated looped scenes evaluate (%d with redundant rows: revolute %d, spherical %d, prismatic %d, "
                  "mixed %d); |phi|, |C v| at the start %.1e\n", count, redundant, by_joint[0], by_joint[1], by_joint[2],
                  by_joint[3], worst);
    assert_true(worst < 1e-12);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_deterministic_and_loadable),
        cmocka_unit_test(test_cli_bytes),
        cmocka_unit_test(test_prescribed_state),
        cmocka_unit_test(test_looped_scenes_evaluate),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
