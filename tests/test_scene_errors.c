/* Every error class of scene.md through the command line: exit status 2, the file and the JSON
 * path in the message, nothing on standard output. Also runs under ASan+UBSan in CI. */
#include "testutil.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#define BODY(extra) "{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", \"parent\": \"world\"" extra "}}"

typedef struct {
    const char *json;
    const char *expect; /* substring of the message */
    int status;
} bad_case;

static const bad_case cases[] = {
    {"{\"bodies\": [" BODY("") ",]}", "malformed JSON", 2},
    {"{\"bodies\": [" BODY("") "]", "line 1, column", 2},
    {"{\"bodies\": [" BODY("") "]} x", "text after the document", 2},
    {"[1, 2]", "(document): expected an object", 2},
    {"{}", "bodies: missing", 2},
    {"{\"bodies\": []}", "bodies: at least one body", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": \"heavy\", \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].mass: expected a number, got a string", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1e999, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].mass: not a finite number", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": -1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].mass: negative", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 3, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].inertia: principal moments", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 2, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].inertia: not positive semi-definite", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].inertia: expected 6 numbers, got 3", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"com\": [0, 0], \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].com: expected 3 numbers, got 2", 2},
    {"{\"bodies\": [" BODY(", \"axis\": [0, 0, 0]") "]}", "bodies[0].joint.axis: zero vector", 2},
    {"{\"bodies\": [" BODY(", \"axes\": [0, 0, 1]") "]}", "bodies[0].joint.axes: unknown field", 2},
    {"{\"bodies\": [" BODY(", \"q\": [1, 2]") "]}", "bodies[0].joint.q: expected 1 numbers, got 2", 2},
    {"{\"bodies\": [" BODY(", \"axis\": [0, 0, 1], \"axis\": [1, 0, 0]") "]}", "bodies[0].joint.axis: field given twice", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"hinge\", \"parent\": \"world\"}}]}",
     "bodies[0].joint.type: unknown joint type 'hinge'", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"spherical\", \"parent\": \"world\", \"q\": [1, 1, 0, 0]}}]}",
     "bodies[0].joint.q: quaternion norm", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"free\", \"parent\": \"world\", \"spring\": {\"k\": [1]}}}]}",
     "bodies[0].joint.spring: not allowed on a free joint", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"compound\", \"parent\": \"world\", \"primitives\": [{\"kind\": \"rotation\", \"axis\": [0, 0, 1]}, {\"kind\": \"rotation\", \"axis\": [0, 0, 2]}]}}]}",
     "bodies[0].joint.primitives[1].axis: dependent", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"compound\", \"parent\": \"world\", \"primitives\": [{\"kind\": \"screw\", \"axis\": [0, 0, 1]}]}}]}",
     "bodies[0].joint.primitives[0].kind: unknown kind 'screw'", 2},
    {"{\"bodies\": [" BODY("") ", {\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"a\"}}]}",
     "bodies[1].name: duplicate name 'a'", 2},
    {"{\"bodies\": [{\"name\": \"world\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].name: 'world' is reserved", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"nobody\"}}]}",
     "bodies[0].joint.parent: unknown body 'nobody'", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"c\"}},"
     "{\"name\": \"b\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"a\"}},"
     "{\"name\": \"c\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"b\"}}]}",
     "the joints form a cycle: a -> c -> b -> a", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\"}}]}",
     "bodies[0].joint.parent: missing", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": [{\"type\": \"ball\", \"a\": {\"body\": \"a\"}, \"b\": {\"body\": \"ghost\"}}]}",
     "loops[0].b.body: unknown body 'ghost'", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": [{\"type\": \"distance\", \"a\": {\"body\": \"a\"}, \"b\": {\"body\": \"world\"}, \"length\": 0}]}",
     "loops[0].length: must be > 0", 2},
    {"{\"bodies\": [" BODY("") "], \"effects\": {\"gravity\": 1}}", "effects.gravity: expected a boolean", 2},
    {"{\"bodies\": [" BODY("") "], \"effects\": {\"magnetism\": true}}", "effects.magnetism: unknown effect", 2},
    {"{\"bodies\": [" BODY("") "], \"gravity\": [0, 0]}", "gravity: expected 3 numbers", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"dt\": -1}}", "simulate.dt: must be > 0", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"integrator\": \"leapfrog\"}}", "simulate.integrator: unknown integrator", 2},
    /* a name the scene accepts must be one that runs (sdirk was accepted, then run as rk4) */
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"integrator\": \"sdirk\"}}", "simulate.integrator: unknown integrator 'sdirk'", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"},"
     " \"flex\": {\"Pt\": [[0, 0], [0, 0], [1, 1]], \"Pr\": [[0, 0], [0, 0], [0, 0]], \"Mee\": [[1, 0]], \"Kee\": [[1, 0], [0, 1]]}}]}",
     "bodies[0].flex.Mee: expected 2 rows, got 1", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"},"
     " \"flex\": {\"Pt\": [[0], [0], [1]], \"Pr\": [[0], [0], [0]], \"Mee\": [[-1]], \"Kee\": [[1]]}}]}",
     "bodies[0].flex.Mee: modal mass not positive definite", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"},"
     " \"flex\": {\"Pt\": [[0, 0], [0, 0], [1, 1]], \"Pr\": [[0, 0], [0, 0], [0, 0]], \"Kee\": [[1, 0], [0, -2]]}}]}",
     "bodies[0].flex.Kee: negative stiffness eigenvalue", 2},
    {"{\"bodies\": [" BODY("") ", {\"name\": \"b\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"a\", \"node\": {\"Phi\": [[0], [0], [1]], \"Psi\": [[0], [0], [0]]}}}]}",
     "bodies[1].joint.node: the parent 'a' has no flex", 2},
    {"{\"bodies\": [" BODY("") ", {\"name\": \"b\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"a\", \"node\": {\"Phi\": [[0], [0], [1]]}}}]}",
     "bodies[1].joint.node.Psi: missing", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", \"parent\": \"world\"},"
     " \"flex\": {\"Pt\": [[0, 0], [0, 0], [0.1, 0]], \"Pr\": [[0, 0], [0, 0], [0, 0]], \"Kee\": [[1, 0], [0, 1]]}},"
     " {\"name\": \"b\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"a\", \"node\": {\"Phi\": [[0], [0], [1]], \"Psi\": [[0], [0], [0]]}}}]}",
     "bodies[1].joint.node: Phi and Psi have 1 columns, the parent 'a' has 2 modes", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", \"parent\": \"world\"},"
     " \"flex\": {\"Pt\": [[0], [0], [0.1]], \"Pr\": [[0], [0], [0]], \"Kee\": [[1]], \"Dee\": [[-1]]}}]}",
     "bodies[0].flex.Dee: negative damping eigenvalue", 2},
};

static void test_bad_scenes(void **s) {
    (void)s;
    char path[128], args[256], out[4096], err[4096];
    snprintf(path, sizeof path, "/tmp/vt_bad_%d.json", (int)getpid());
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        FILE *f = fopen(path, "w");
        fputs(cases[k].json, f);
        fclose(f);
        snprintf(args, sizeof args, "accel %s", path);
        int st = run_cli(args, out, sizeof out, err, sizeof err);
        if (st != cases[k].status || !strstr(err, cases[k].expect) || !strstr(err, path) || out[0])
            fail_msg("case %zu: status %d, message '%s', stdout '%s'; expected status %d and '%s'", k, st, err, out,
                     cases[k].status, cases[k].expect);
    }
    remove(path);
}

static void test_bad_usage(void **s) {
    (void)s;
    char out[4096], err[4096], args[512];
    assert_int_equal(run_cli("accel /nonexistent/scene.json", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "/nonexistent/scene.json: cannot open"));
    assert_int_equal(run_cli("frobnicate", out, sizeof out, err, sizeof err), 2);
    snprintf(args, sizeof args, "accel %s/reference/tree-free-base-n20.json --effect gravity=maybe", VTDYN_DATA_DIR);
    assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "expected on or off"));
    assert_int_equal(run_cli("generate spiral --n 3", out, sizeof out, err, sizeof err), 2);
    assert_int_equal(run_cli("generate chain", out, sizeof out, err, sizeof err), 2);
    /* a state of the wrong size */
    char sp[64];
    snprintf(sp, sizeof sp, "/tmp/vt_state_bad_%d.json", (int)getpid());
    FILE *f = fopen(sp, "w");
    fputs("{\"q\": [1, 2]}", f);
    fclose(f);
    snprintf(args, sizeof args, "accel %s/reference/tree-free-base-n20.json --state %s", VTDYN_DATA_DIR, sp);
    assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "q: expected"));
    assert_string_equal(out, "");
    remove(sp);
}

/* a joint that moves no inertia: exit 1 naming the joint, nothing printed as a result */
static void test_massless_leaf(void **s) {
    (void)s;
    char out[4096], err[4096];
    char mp[64], cmd[128];
    snprintf(mp, sizeof mp, "/tmp/vt_massless_%d.json", (int)getpid());
    FILE *f = fopen(mp, "w");
    fputs("{\"bodies\": [" BODY("") ", {\"name\": \"leaf\", \"mass\": 0, \"inertia\": [0, 0, 0, 0, 0, 0], "
          "\"joint\": {\"type\": \"revolute\", \"parent\": \"a\", \"origin\": {\"xyz\": [1, 0, 0]}}}]}", f);
    fclose(f);
    snprintf(cmd, sizeof cmd, "accel %s", mp);
    assert_int_equal(run_cli(cmd, out, sizeof out, err, sizeof err), 1);
    assert_non_null(strstr(err, "joint 'leaf'"));
    assert_string_equal(out, "");
    remove(mp);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_scenes),
        cmocka_unit_test(test_bad_usage),
        cmocka_unit_test(test_massless_leaf),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
