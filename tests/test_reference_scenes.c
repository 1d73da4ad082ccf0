/* The scenes of data/reference against independent engines (Simbody 3.7, a dense reference
 * of the spec), through the public scene loader: qdd, body_acc, energy to 1e-9 (their README). */
#include "testutil.h"
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int flat(const cJSON *a, double *out, int cap) {
    int n = 0;
    for (const cJSON *x = a ? a->child : NULL; x; x = x->next) {
        if (cJSON_IsArray(x)) n += flat(x, out + n, cap - n);
        else if (n < cap) out[n++] = x->valuedouble;
    }
    return n;
}

static void check_scene(const char *name, int expect_supported) {
    (void)expect_supported;
    char path[512], refp[512];
    snprintf(path, sizeof path, "%s/reference/%s.json", VTDYN_DATA_DIR, name);
    snprintf(refp, sizeof refp, "%s/reference/%s.ref.json", VTDYN_DATA_DIR, name);
    vt_builder *b;
    vt_error err;
    assert_int_equal(vt_scene_load(path, &b, &err), VT_OK);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) fail_msg("%s: %s", name, err.msg);
    vt_data *d = vt_data_create(m);
    assert_int_equal(vt_forward(m, d, &err), VT_OK);
    char *txt = slurp(refp);
    assert_non_null(txt);
    cJSON *ref = cJSON_Parse(txt);
    free(txt);
    int n = vt_model_nbodies(m), nv = vt_model_nv(m);
    /* body_acc: 6 per body, 6 + modes for modal bodies */
    int nacc = 0;
    for (int k = 0; k < n; k++) {
        vt_layout L;
        vt_model_layout(m, k, &L);
        nacc += 6 + L.nm;
    }
    double *buf = malloc(sizeof(double) * (size_t)(nacc + nv + 8));
    /* layout */
    const cJSON *lay = cJSON_GetObjectItem(ref, "layout");
    assert_int_equal(cJSON_GetArraySize(lay), n);
    int i = 0;
    for (const cJSON *e = lay->child; e; e = e->next, i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        assert_string_equal(L.body, cJSON_GetObjectItem(e, "body")->valuestring);
        assert_int_equal(L.nq, cJSON_GetObjectItem(e, "nq")->valueint);
        assert_int_equal(L.nv, cJSON_GetObjectItem(e, "nv")->valueint);
        assert_int_equal(L.q_offset, cJSON_GetObjectItem(e, "q_offset")->valueint);
        assert_int_equal(L.v_offset, cJSON_GetObjectItem(e, "v_offset")->valueint);
        assert_int_equal(L.nm, cJSON_GetObjectItem(e, "nm")->valueint);
    }
    assert_int_equal(flat(cJSON_GetObjectItem(ref, "qdd"), buf, nv), nv);
    double e1 = rel_err(vt_data_qdd(d), buf, nv);
    assert_int_equal(flat(cJSON_GetObjectItem(ref, "body_acc"), buf, nacc), nacc);
    double *acc = malloc(sizeof(double) * (size_t)nacc);
    for (int k = 0, o = 0; k < n; k++) {
        vt_layout L;
        vt_model_layout(m, k, &L);
        memcpy(acc + o, vt_data_body_acc(d, k), sizeof(double) * (size_t)(6 + L.nm));
        o += 6 + L.nm;
    }
    double e2 = rel_err(acc, buf, nacc);
    const cJSON *en = cJSON_GetObjectItem(ref, "energy");
    double ke, pe, rk = cJSON_GetObjectItem(en, "kinetic")->valuedouble, rp = cJSON_GetObjectItem(en, "potential")->valuedouble;
    vt_energy(m, d, &ke, &pe);
    double e3 = fmax(fabs(ke - rk) / fmax(1, fabs(rk)), fabs(pe - rp) / fmax(1, fabs(rp)));
    double e4 = 0;
    int nl = vt_model_nloops(m);
    if (nl) { /* the reaction wrenches, and the rank */
        assert_int_equal(vt_data_loop_rank(d), cJSON_GetObjectItem(ref, "loop_rank")->valueint);
        double *w = malloc(sizeof(double) * 6 * (size_t)nl);
        for (int l = 0; l < nl; l++) vt_data_loop_wrench(d, l, w + 6 * l);
        assert_int_equal(flat(cJSON_GetObjectItem(ref, "loop_wrench"), buf, 6 * nl), 6 * nl);
        e4 = rel_err(w, buf, 6 * nl);
        free(w);
    }
    print_message("%s: qdd %.2e, body_acc %.2e, energy %.2e, loop_wrench %.2e\n", name, e1, e2, e3, e4);
    assert_true(e4 <= 1e-9);
    assert_true(e1 <= 1e-9);
    assert_true(e2 <= 1e-9);
    assert_true(e3 <= 1e-9);
    /* the dense reference agrees too */
    double *rq = malloc(sizeof(double) * (size_t)(nv + 1));
    assert_int_equal(vt_reference_forward(m, d, 0, rq, NULL, &err), VT_OK);
    assert_true(rel_err(rq, vt_data_qdd(d), nv) <= 1e-10);
    free(rq); free(acc); free(buf);
    cJSON_Delete(ref);
    vt_data_free(d);
    vt_model_free(m);
}

static void test_tree_all_joint_types(void **s) { (void)s; check_scene("tree-all-joint-types-n12", 1); }
static void test_tree_effects_off(void **s) { (void)s; check_scene("tree-effects-off-n15", 1); }
static void test_tree_free_base(void **s) { (void)s; check_scene("tree-free-base-n20", 1); }
static void test_loop_chain6_ball(void **s) { (void)s; check_scene("loop-chain6-ball", 1); }
static void test_loop_chain8_weld(void **s) { (void)s; check_scene("loop-chain8-weld", 1); }
static void test_flex_mixed_n06(void **s) { (void)s; check_scene("flex-mixed-n06", 1); }
static void test_flex_mixed_n12(void **s) { (void)s; check_scene("flex-mixed-n12", 1); }

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tree_all_joint_types),
        cmocka_unit_test(test_tree_effects_off),
        cmocka_unit_test(test_tree_free_base),
        cmocka_unit_test(test_loop_chain6_ball),
        cmocka_unit_test(test_loop_chain8_weld),
        cmocka_unit_test(test_flex_mixed_n06),
        cmocka_unit_test(test_flex_mixed_n12),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
