/* Hostile inputs (issue 20's findings), each answered quickly with a located error or the right
 * result: entity-expansion URDFs, huge URDFs, degenerate axes, names that are not UTF-8 or hold NUL,
 * step counts past what a long holds, inputs past the size limit. */
#include "testutil.h"
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#if defined(__SANITIZE_ADDRESS__)
#define SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SANITIZED 1
#endif
#endif
#ifndef SANITIZED
#define SANITIZED 0
#endif

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static char tmp_path[128];
static const char *tmp_file(const char *ext) {
    snprintf(tmp_path, sizeof tmp_path, "/tmp/vt_hostile_%d%s", (int)getpid(), ext);
    return tmp_path;
}

/* an inline DTD whose entity repeats inside an attribute: refused before libxml2 expands anything,
 * in well under a second per MB, naming the line */
static void test_urdf_entities(void **s) {
    (void)s;
    const char *path = tmp_file(".urdf");
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("<?xml version=\"1.0\"?>\n<!DOCTYPE robot [\n<!ENTITY a \"", f);
    for (int k = 0; k < 1000; k++) fputs("0123456789", f);
    fputs("\">\n]>\n<robot name=\"", f);
    for (int k = 0; k < 100000; k++) fputs("&a;", f); /* 300 KB of references to a 10 KB entity */
    fputs("\"><link name=\"x\" extra=\"", f);
    for (int k = 0; k < 230000; k++) fputs("&a;", f);
    fputs("\"/></robot>\n", f);
    long size = ftell(f);
    fclose(f);
    assert_true(size > 1000000);
    vt_builder *b = NULL;
    vt_error err;
    double t0 = now();
    vt_status st = vt_urdf_load(path, 0, &b, &err);
    double t = now() - t0;
    print_message("%.2f MB entity file refused in %.3f s: %s\n", (double)size / 1e6, t, err.msg);
    assert_int_equal(st, VT_E_INPUT);
    assert_null(b);
    assert_non_null(strstr(err.msg, ":2: a document type declaration"));
    assert_true(t < (double)size / 1e6);
    remove(path);
}

/* a 40000-link URDF chain loads in linear time: under 1 s per MB, and 4x the links take well under
 * 16x (quadratic) the time (both sizes past the caches, so that the ratio is not the cache's) */
static double load_chain(int n, long *bytes) {
    const char *path = tmp_file(".urdf");
    FILE *f = fopen(path, "w");
    fputs("<robot name=\"long\">\n<link name=\"l0\"/>\n", f);
    for (int i = 1; i <= n; i++)
        fprintf(f,
                "<link name=\"l%d\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" "
                "iyz=\"0\" izz=\"0.01\"/></inertial></link>\n<joint name=\"j%d\" type=\"revolute\"><parent link=\"l%d\"/>"
                "<child link=\"l%d\"/><origin xyz=\"0.1 0 0\"/><axis xyz=\"0 %d 1\"/></joint>\n",
                i, i, i - 1, i, i % 2);
    fputs("</robot>\n", f);
    *bytes = ftell(f);
    fclose(f);
    vt_builder *b = NULL;
    vt_error err;
    double best = 1e9;
    for (int r = 0; r < 2; r++) { /* the faster of two: a busy host */
        double t0 = now();
        if (vt_urdf_load(path, 0, &b, &err) != VT_OK) fail_msg("%s", err.msg);
        double t = now() - t0;
        if (t < best) best = t;
        assert_int_equal(vt_builder_nbodies(b), n);
        vt_builder_free(b);
    }
    remove(path);
    return best;
}

static void test_urdf_large(void **s) {
    (void)s;
    long small_bytes, big_bytes;
    double t_small = load_chain(10000, &small_bytes), t_big = load_chain(40000, &big_bytes);
    print_message("URDF chains: 10000 links (%.1f MB) %.3f s, 40000 links (%.1f MB) %.3f s, ratio %.2f\n",
                  (double)small_bytes / 1e6, t_small, (double)big_bytes / 1e6, t_big, t_big / t_small);
    assert_true(t_big / t_small < 10); /* linear: 4; quadratic: 16 */
    if (!SANITIZED) assert_true(t_big < (double)big_bytes / 1e6);
}

/* axes whose squares under- or overflow are normalised by scaling first: the same model as the
 * plain axis, bit for bit (they were refused as a "massless subtree" later) */
static vt_model *two_body(const double ax0[3], const double ax1[3]) {
    vt_builder *b = vt_builder_create();
    vt_error err;
    for (int i = 0; i < 2; i++) {
        vt_body_desc d;
        mixed_body(&d, i, VT_JOINT_REVOLUTE, i ? "b1" : "b0", i ? "b0" : "world");
        memcpy(d.axis, i ? ax1 : ax0, sizeof d.axis);
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("%s", err.msg);
    }
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

static void test_degenerate_axes(void **s) {
    (void)s;
    const double tiny[3] = {1e-300, 0, 0}, unit_x[3] = {1, 0, 0}, huge[3] = {1e300, 1e300, 0}, diag[3] = {1, 1, 0};
    const double sub[3] = {-5e-200, 0, 5e-200}, plain[3] = {-1, 0, 1};
    const double *pairs[3][2] = {{tiny, unit_x}, {huge, diag}, {sub, plain}};
    vt_error err;
    for (int k = 0; k < 3; k++) {
        vt_model *a = two_body(pairs[k][0], pairs[k][0]), *b = two_body(pairs[k][1], pairs[k][1]);
        vt_data *da = vt_data_create(a), *db = vt_data_create(b);
        if (vt_forward(a, da, &err) != VT_OK) fail_msg("axis pair %d: %s", k, err.msg);
        assert_int_equal(vt_forward(b, db, &err), VT_OK);
        double e = rel_err(vt_data_qdd(da), vt_data_qdd(db), 2);
        print_message("axis [%g, %g, %g] against [%g, %g, %g]: %.1e\n", pairs[k][0][0], pairs[k][0][1], pairs[k][0][2],
                      pairs[k][1][0], pairs[k][1][1], pairs[k][1][2], e);
        assert_true(e <= 1e-15);
        vt_data_free(da); vt_data_free(db); vt_model_free(a); vt_model_free(b);
    }
    /* a URDF planar joint with such an axis loads (it said "primitives[0].axis: not finite") */
    const char *path = tmp_file(".urdf");
    FILE *f = fopen(path, "w");
    fputs("<robot name=\"p\"><link name=\"a\"/><link name=\"b\"><inertial><mass value=\"1\"/><inertia ixx=\"1\" ixy=\"0\" "
          "ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link><joint name=\"j\" type=\"planar\"><parent link=\"a\"/>"
          "<child link=\"b\"/><axis xyz=\"1e300 1e300 0\"/></joint></robot>", f);
    fclose(f);
    vt_builder *b;
    if (vt_urdf_load(path, 0, &b, &err) != VT_OK) fail_msg("%s", err.msg);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    vt_model_free(m);
    remove(path);
}

/* names: UTF-8 without NUL, at most 1024 bytes, else a located error; the output stays valid JSON */
static void test_names(void **s) {
    (void)s;
    struct { const char *name, *expect; } bad[] = {
        {"b\xff", "bodies[0].name: not valid UTF-8 (byte 1)"},
        {"\xc0\x80", "bodies[0].name: not valid UTF-8 (byte 0)"},         /* an overlong NUL */
        {"x\xed\xa0\x80", "bodies[0].name: not valid UTF-8 (byte 1)"},     /* a UTF-16 surrogate */
        {"a\\u0000b", "line 1, column 24: \\u0000 in a string"},
    };
    vt_builder *b;
    vt_error err;
    char text[4096];
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        snprintf(text, sizeof text,
                 "{\"bodies\": [{\"name\": \"%s\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": "
                 "\"revolute\", \"parent\": \"world\"}}]}",
                 bad[k].name);
        b = NULL;
        assert_int_equal(vt_scene_parse(text, strlen(text), "names.json", &b, &err), VT_E_INPUT);
        assert_null(b);
        if (!strstr(err.msg, bad[k].expect)) fail_msg("case %zu: '%s', expected '%s'", k, err.msg, bad[k].expect);
    }
    /* too long */
    char name[1100];
    memset(name, 'n', sizeof name - 1);
    name[sizeof name - 1] = 0;
    snprintf(text, sizeof text, "{\"bodies\": [{\"name\": \"%s\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": "
             "{\"type\": \"revolute\", \"parent\": \"world\"}}]}", name);
    assert_int_equal(vt_scene_parse(text, strlen(text), "long.json", &b, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "bodies[0].name: longer than 1024 bytes"));
    /* an escaped backslash before u0000 is text, and UTF-8 passes through to the output unchanged */
    const char *ok = "{\"name\": \"Gelenkkette \xc3\xbc \\\\u0000\", \"bodies\": [{\"name\": \"Glied \xc3\xbc \xe2\x82\xac "
                     "\xf0\x9f\x98\x80\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", "
                     "\"parent\": \"world\"}}]}";
    if (vt_scene_parse(ok, strlen(ok), "ok.json", &b, &err) != VT_OK) fail_msg("%s", err.msg);
    vt_builder_free(b);
    const char *path = tmp_file(".json");
    FILE *f = fopen(path, "w");
    fputs(ok, f);
    fclose(f);
    static char out[1 << 16], errbuf[4096];
    char args[256];
    snprintf(args, sizeof args, "accel %s", path);
    assert_int_equal(run_cli(args, out, sizeof out, errbuf, sizeof errbuf), 0);
    assert_non_null(strstr(out, "\"body\": \"Glied \xc3\xbc \xe2\x82\xac \xf0\x9f\x98\x80\""));
    remove(path);
}

/* step and row counts past what a long holds are refused before any output */
static void test_simulate_ranges(void **s) {
    (void)s;
    const char *path = tmp_file(".json");
    FILE *f = fopen(path, "w");
    fputs("{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", "
          "\"parent\": \"world\", \"origin\": {\"xyz\": [0, 0, 0]}}, \"com\": [0.1, 0, 0]}]}", f);
    fclose(f);
    static char out[1 << 16], err[4096];
    char args[256];
    const char *opts[] = {"--dt 1e-300", "--t-end 1e308", "--integrator dopri5 --t-end 1e300"};
    for (int k = 0; k < 3; k++) {
        snprintf(args, sizeof args, "simulate %s %s", path, opts[k]);
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 2);
        assert_string_equal(out, "");
        if (!strstr(err, "at most 1e9 rows and 1e15 steps")) fail_msg("%s: '%s'", opts[k], err);
    }
    /* the library refuses them too, and bad tolerances at creation (not "SUNDIALS flag -22" later) */
    vt_builder *b;
    vt_error e;
    assert_int_equal(vt_scene_load(path, &b, &e), VT_OK);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m);
    vt_sim_options o = {.method = VT_INT_RK4, .dt = 1e-300};
    vt_sim *sim = vt_sim_create(m, d, &o, &e);
    assert_non_null(sim);
    assert_int_equal(vt_sim_advance(sim, 1.0, &e), VT_E_INPUT);
    assert_non_null(strstr(e.msg, "steps (at most 1e+15)"));
    vt_sim_free(sim);
    vt_sim_options bad = {.method = VT_INT_DOPRI5, .dt = 1e-3, .rtol = 0, .atol = 1e-10};
    assert_null(vt_sim_create(m, d, &bad, &e));
    assert_non_null(strstr(e.msg, "rtol must be in (0, 1)"));
    vt_data_free(d);
    vt_model_free(m);
    remove(path);
}

/* inputs past the limit, devices, directories: refused at once */
static void test_input_limits(void **s) {
    (void)s;
    vt_builder *b = NULL;
    vt_error err;
    double t0 = now();
    assert_int_equal(vt_scene_load("/dev/zero", &b, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "/dev/zero: a device, not a file"));
    assert_int_equal(vt_urdf_load("/dev/zero", 0, &b, &err), VT_E_INPUT);
    assert_int_equal(vt_scene_load("/tmp", &b, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "a directory"));
    /* a sparse file of 1.5 GiB: its size is known, nothing is read */
    const char *path = tmp_file(".big.json");
    int fd = open(path, O_CREAT | O_TRUNC | O_WRONLY, 0600);
    assert_true(fd >= 0);
    assert_int_equal(ftruncate(fd, 3L << 29), 0);
    close(fd);
    assert_int_equal(vt_scene_load(path, &b, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "larger than 1024 MiB"));
    assert_int_equal(vt_urdf_load(path, 0, &b, &err), VT_E_INPUT);
    assert_null(b);
    remove(path);
    double t = now() - t0;
    print_message("devices, directories and a 1.5 GiB file refused in %.3f s\n", t);
    assert_true(t < 1);
    /* the reason a file cannot be opened is given */
    assert_int_equal(vt_urdf_load("/nonexistent/robot.urdf", 0, &b, &err), VT_E_IO);
    assert_non_null(strstr(err.msg, "cannot open: No such file or directory"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_urdf_entities),
        cmocka_unit_test(test_urdf_large),
        cmocka_unit_test(test_degenerate_axes),
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_simulate_ranges),
        cmocka_unit_test(test_input_limits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
