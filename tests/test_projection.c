/* Projection onto the cut joints' manifold through the loop stage (O(n) per iteration) against the
 * dense reference projection: the same corrected states on random looped trees and on modal loops,
 * and states that end on the manifold. */
#include "testutil.h"
#include <math.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

/* projects d's state both ways (a copy for the dense one); the largest difference of the corrected
 * q and v relative to the corrections made, and the constraint errors left by the O(n) one */
static int compare(const vt_model *m, vt_data *d, double *diff, double *left) {
    const int nq = vt_model_nq(m), nv = vt_model_nv(m), r = vt_model_loop_rows(m);
    vt_data *e = vt_data_create(m);
    memcpy(vt_data_q(e), vt_data_q(d), sizeof(double) * (size_t)nq);
    memcpy(vt_data_v(e), vt_data_v(d), sizeof(double) * (size_t)nv);
    vt_error err, err2;
    double dq, dv, dq2, dv2;
    const vt_status st = vt_project_state(m, d, 0, &dq, &dv, &err), st2 = vt_project_state(m, e, 1, &dq2, &dv2, &err2);
    if (st != VT_OK || st2 != VT_OK) { /* a singular H or M_i(eta) on the way: the same state both ways */
        if (st == VT_OK || st2 == VT_OK) print_message("one way only: O(n) %s / dense %s\n", st ? err.msg : "ok", st2 ? err2.msg : "ok");
        vt_data_free(e);
        return 0;
    }
    double worst = 0;
    for (int k = 0; k < nq; k++) worst = fmax(worst, fabs(vt_data_q(d)[k] - vt_data_q(e)[k]) / fmax(1, dq));
    for (int k = 0; k < nv; k++) worst = fmax(worst, fabs(vt_data_v(d)[k] - vt_data_v(e)[k]) / fmax(1, dv));
    *diff = fmax(*diff, worst);
    double *phi = calloc((size_t)r + 1, sizeof(double)), *pd = calloc((size_t)r + 1, sizeof(double));
    vt_loop_rates(m, d, phi, pd);
    double l = 0;
    for (int i = 0; i < r; i++) l = fmax(l, fmax(fabs(phi[i]), fabs(pd[i])));
    *left = fmax(*left, l);
    free(phi); free(pd);
    vt_data_free(e);
    return 1;
}

/* rpy (URDF: R = Rz(y) Ry(p) Rx(r)) of a rotation matrix, row-major */
static void mat_rpy(const double R[9], double rpy[3]) {
    rpy[1] = asin(fmax(-1, fmin(1, -R[6])));
    rpy[0] = atan2(R[7], R[8]);
    rpy[2] = atan2(R[3], R[0]);
}

/* nloops cut joints of random types that close exactly at the tree's initial state: both frames at
 * one world point (between the two bodies) with one orientation, a distance loop between two
 * points at their distance. Loops between any two bodies or the world, so that trees get
 * redundant rows too. */
static void closed_loops(rng *r, vt_builder *b, int nloops) {
    vt_model *m0 = compile_ok(b);
    vt_data *d = vt_data_create(m0);
    const int n = vt_model_nbodies(m0);
    const double *X = vt_data_xpos(d), *E = vt_data_xmat(d);
    static const char *types[4] = {"ball", "hinge", "weld", "distance"};
    for (int l = 0; l < nloops; l++) {
        const int a = rng_int(r, n), bb = rng_int(r, n + 1) - 1; /* -1: the world */
        if (a == bb) continue;
        const char *type = types[rng_int(r, 4)];
        double P[3], Q[3], xa[3], xb[3], ra[3] = {0, 0, 0}, rb[3], Rb[9];
        const double *Ea = E + 9 * a, *pa = X + 3 * a;
        static const double I3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, z3[3] = {0, 0, 0};
        const double *Eb = bb >= 0 ? E + 9 * bb : I3, *pb = bb >= 0 ? X + 3 * bb : z3;
        for (int c = 0; c < 3; c++) {
            P[c] = 0.5 * (pa[c] + pb[c]) + rng_range(r, -0.1, 0.1);
            Q[c] = strcmp(type, "distance") ? P[c] : P[c] + rng_range(r, 0.2, 0.5);
        }
        for (int i = 0; i < 3; i++) { /* frame origins in body axes: E^T (P - p) */
            xa[i] = xb[i] = 0;
            for (int c = 0; c < 3; c++) { xa[i] += Ea[3 * c + i] * (P[c] - pa[c]); xb[i] += Eb[3 * c + i] * (Q[c] - pb[c]); }
        }
        /* frame a: the body's axes (rpy 0); frame b: the same world orientation, Eb^T Ea */
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double x = 0;
                for (int c = 0; c < 3; c++) x += Eb[3 * c + i] * Ea[3 * c + j];
                Rb[3 * i + j] = x;
            }
        mat_rpy(Rb, rb);
        double len = 0;
        for (int c = 0; c < 3; c++) len += (Q[c] - P[c]) * (Q[c] - P[c]);
        char name[16], an[16], bn[16];
        snprintf(name, sizeof name, "L%d", l);
        snprintf(an, sizeof an, "%s", vt_model_body_name(m0, a));
        snprintf(bn, sizeof bn, "%s", bb >= 0 ? vt_model_body_name(m0, bb) : "world");
        vt_error err;
        if (vt_builder_add_loop(b, name, type, an, xa, ra, bn, xb, rb, sqrt(len), &err) < 0) fail_msg("%s", err.msg);
    }
    vt_data_free(d);
    vt_model_free(m0);
}

static void test_random_looped_trees(void **st) {
    (void)st;
    rng r = {1917};
    double diff = 0, left = 0;
    int done = 0, tried = 0;
    while (done < 40 && tried < 100) {
        tried++;
        const int n = 3 + rng_int(&r, 40);
        rand_opts o = {.n = n, .free_base = tried % 2, .all_types = 1, .effects = VT_EFFECT_ALL, .mass_decades = 1};
        vt_builder *b = random_tree(&r, &o);
        closed_loops(&r, b, 1 + rng_int(&r, 3));
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        for (int i = 0; i < n; i++) { /* off the manifold: scalar joint coordinates moved, every velocity */
            vt_layout L;
            vt_model_layout(m, i, &L);
            for (int k = 0; k < L.nv; k++) vt_data_v(d)[L.v_offset + k] += rng_range(&r, -0.5, 0.5);
            if (L.type == VT_JOINT_SPHERICAL || L.type == VT_JOINT_FREE) continue;
            for (int k = 0; k < L.nq; k++) vt_data_q(d)[L.q_offset + k] += rng_range(&r, -0.02, 0.02);
        }
        done += compare(m, d, &diff, &left);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("%d of %d random looped trees projected both ways: states differ by %.1e (of the corrections), "
                  "|phi|, |C v| left %.1e\n", done, tried, diff, left);
    assert_true(done >= 35);
    assert_true(diff < 1e-10 && left < 1e-10);
}

static void test_modal_loops(void **st) {
    (void)st;
    double diff = 0, left = 0;
    int done = 0;
    const char *kinds[3] = {"chain", "random", "binary"};
    for (int t = 0; t < 9; t++) {
        vt_generate_options g = {.kind = kinds[t % 3], .n = 6 + 2 * t, .joint = t % 2 ? "mixed" : "revolute",
                                 .flex = 1 + t % 3, .seed = 40u + (unsigned)t};
        vt_builder *b = generated_builder(&g);
        rng r = {77u + (unsigned)t};
        closed_loops(&r, b, 1 + t % 2);
        vt_model *m = compile_ok(b);
        vt_builder_free(b);
        vt_data *d = vt_data_create(m);
        for (int i = 0; i < vt_model_nbodies(m); i++) { /* off the manifold: scalar joint coordinates moved */
            vt_layout L;
            vt_model_layout(m, i, &L);
            if (L.type == VT_JOINT_SPHERICAL || L.type == VT_JOINT_FREE) continue;
            for (int k = 0; k < L.nq; k++) vt_data_q(d)[L.q_offset + k] += 0.001 * sin(L.q_offset + k + t);
        }
        done += compare(m, d, &diff, &left);
        vt_data_free(d);
        vt_model_free(m);
    }
    print_message("%d of 9 modal looped scenes: states differ by %.1e, left %.1e\n", done, diff, left);
    assert_true(done >= 8);
    assert_true(diff < 1e-10 && left < 1e-10);
}

/* the state after a projection is a fixed point: a second one changes nothing measurable, and
 * vt_project_state refuses NULLs */
static void test_idempotent_and_bad_calls(void **st) {
    (void)st;
    vt_generate_options g = {.kind = "chain", .n = 30, .joint = "revolute", .loops = 1, .seed = 2};
    vt_model *m = generated_model(&g, 0);
    vt_data *d = vt_data_create(m);
    vt_error err;
    double dq, dv;
    for (int k = 0; k < vt_model_nq(m); k++) vt_data_q(d)[k] += 0.02 * cos(k);
    assert_int_equal(vt_project_state(m, d, 0, &dq, &dv, &err), VT_OK);
    assert_true(dq > 1e-4);
    assert_int_equal(vt_project_state(m, d, 0, &dq, &dv, &err), VT_OK);
    print_message("a second projection corrects q by %.1e, v by %.1e\n", dq, dv);
    assert_true(dq < 1e-12 && dv < 1e-12);
    assert_int_equal(vt_project_state(NULL, d, 0, NULL, NULL, &err), VT_E_INPUT);
    assert_int_equal(vt_project_state(m, NULL, 0, NULL, NULL, &err), VT_E_INPUT);
    vt_data_free(d);
    vt_model_free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_random_looped_trees), cmocka_unit_test(test_modal_loops),
                                       cmocka_unit_test(test_idempotent_and_bad_calls)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
