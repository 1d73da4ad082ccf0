/* Every error class of scene.md through the command line: exit status 2, the file and the JSON
 * path in the message, nothing on standard output. Also runs under ASan+UBSan in CI. */
#include "testutil.h"
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include <ctype.h>
#include <regex.h>

/* a fixed body with modes Pt, Pr, Kee; a body with joint fields; a rotation primitive; 64 zeros */
#define FLEXBODY(pt, pr, kee) "{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}, \"flex\": {\"Pt\": " pt ", \"Pr\": " pr ", \"Kee\": " kee "}}"
#define JOINT(fields) "{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {" fields "}}"
#define ROT(axis) "{\"kind\": \"rotation\", \"axis\": [" axis "]}"
#define Z8 "0, 0, 0, 0, 0, 0, 0, 0, "
#define Z64 Z8 Z8 Z8 Z8 Z8 Z8 Z8 Z8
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
    /* one case per check of the loader and the validation (test_every_check_has_a_case) */
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"com\": \"centre\", \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].com: expected an array of 3 numbers, got a string", 2},
    {"{\"bodies\": [{\"name\": 5, \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].name: expected a string, got a number", 2},
    {"{\"bodies\": [{\"name\": \"\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "bodies[0].name: empty", 2},
    {"{\"bodies\": [{\"name\": \"a\\u0000\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}}]}",
     "line 1, column 24: \\u0000 in a string", 2},
    {"{\"bodies\": 5}", "bodies: expected an array, got a number", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": {}}", "loops: expected an array, got an object", 2},
    {"{\"bodies\": [" FLEXBODY("[1, 2, 3]", "[[0], [0], [0]]", "[[1]]") "]}", "bodies[0].flex.Pt[0]: expected a row (array), got a number", 2},
    {"{\"bodies\": [" FLEXBODY("[[], [], []]", "[[0], [0], [0]]", "[[1]]") "]}", "bodies[0].flex.Pt[0]: a row needs at least one column", 2},
    {"{\"bodies\": [" FLEXBODY("[[0, 0], [0], [1, 1]]", "[[0], [0], [0]]", "[[1]]") "]}", "bodies[0].flex.Pt[1]: expected 2 columns, got 1", 2},
    {"{\"bodies\": [" FLEXBODY("[[" Z64 "0], [" Z64 "0], [" Z64 "0]]", "[[0], [0], [0]]", "[[1]]") "]}",
     "bodies[0].flex.Pt[0]: too many columns (65)", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\"}, \"flex\": {}}]}",
     "bodies[0].flex.Pt: missing (it sets the number of modes)", 2},
    {"{\"bodies\": [" FLEXBODY("[[0, 0], [0, 0], [1, 1]]", "[[0, 0], [0, 0], [0, 0]]", "[[1, 0.5], [0, 1]]") "]}",
     "bodies[0].flex.Kee: not symmetric", 2},
    {"{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", \"parent\": \"world\", \"axis\": [0, 0, 1]}}]}",
     "bodies[0].joint.axis: not used by a fixed joint", 2},
    {"{\"bodies\": [" BODY(", \"primitives\": []") "]}", "bodies[0].joint.primitives: not used by a revolute joint", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\"") "]}",
     "bodies[0].joint.primitives: missing (a compound joint lists 1 to 6 primitives)", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\", \"primitives\": 5") "]}",
     "bodies[0].joint.primitives: expected an array, got a number", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\", \"primitives\": []") "]}",
     "bodies[0].joint.primitives: 0 primitives (1 to 6 allowed)", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\", \"primitives\": [{\"axis\": [0, 0, 1]}]") "]}",
     "bodies[0].joint.primitives[0].kind: missing (\"rotation\" or \"translation\")", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\", \"primitives\": [{\"kind\": \"rotation\", \"axis\": [0, 0, 0]}]") "]}",
     "bodies[0].joint.primitives[0].axis: zero vector", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"compound\", \"parent\": \"world\", \"primitives\": [" ROT("1, 0, 0") ", " ROT("0, 1, 0") ", "
     ROT("0, 0, 1") ", " ROT("1, 1, 0") "]") "]}",
     "bodies[0].joint.primitives: 4 rotations and 0 translations (at most 3 of each)", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"universal\", \"parent\": \"world\", \"axis1\": [0, 0, 0]") "]}",
     "bodies[0].joint.axis1: zero vector", 2},
    {"{\"bodies\": [" JOINT("\"type\": \"universal\", \"parent\": \"world\", \"axis2\": [0, 0, 0]") "]}",
     "bodies[0].joint.axis2: zero vector", 2},
    {"{\"bodies\": [" BODY(", \"spring\": {\"k\": [-1]}") "]}", "bodies[0].joint.spring.k[0]: negative stiffness", 2},
    {"{\"bodies\": [" BODY(", \"spring\": {\"d\": [-1]}") "]}", "bodies[0].joint.spring.d[0]: negative damping", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": [{\"type\": \"slider\", \"a\": {\"body\": \"a\"}, \"b\": {\"body\": \"world\"}}]}",
     "loops[0].type: unknown loop type 'slider'", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": [{\"type\": \"distance\", \"a\": {\"body\": \"a\"}, \"b\": {\"body\": \"world\"}}]}",
     "loops[0].length: missing (a distance loop needs length > 0)", 2},
    {"{\"bodies\": [" BODY("") "], \"loops\": [{\"type\": \"ball\", \"a\": {\"body\": \"a\"}, \"b\": {\"body\": \"world\"}, \"length\": 1}]}",
     "loops[0].length: only a distance loop has a length", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"output_every\": 0.5}}", "simulate.output_every: must be a positive integer", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"stabilization\": {}}}",
     "simulate.stabilization.method: missing (none, baumgarte, projection)", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"stabilization\": {\"method\": \"magic\"}}}",
     "simulate.stabilization.method: unknown method 'magic'", 2},
    {"{\"bodies\": [" BODY("") "], \"simulate\": {\"stabilization\": {\"method\": \"baumgarte\", \"alpha\": -1}}}",
     "simulate.stabilization: alpha and beta must be >= 0", 2},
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

/* ---- every check has its case: each error format of the scene loader and the body, modal and loop
 * validation (failf / vt__fail in the files below) must match the message of some case above, so a
 * check cannot be added without its test. Formats that no scene text can reach are listed, each
 * with the reason. ---- */
static const char *const checked_files[] = {"src/io/scene.c", "src/joints.c", "src/builder.c"};
static const struct { const char *format, *why; } unreachable[] = {
    {"%s: %s: %s", "the wrapper of a builder message (the builder formats below are checked)"},
    {"%s: %s", "the same wrapper"},
    {"%s", "a message made elsewhere (string_of passes vt__check_name's)"},
    {"%s: cannot open: %s", "file level: test_scene_errors test_bad_usage"},
    {"%s: %s, not a file", "file level: test_hostile test_input_limits"},
    {"%s: %lld MiB, larger than %ld MiB (the limit for an input file)", "file level: test_hostile"},
    {"%s: larger than %ld MiB (the limit for an input file)", "a pipe past 1 GiB: measured by hand (docs)"},
    {"%s: larger than %ld MiB (the limit for a scene)", "text in memory past 1 GiB"},
    {"%s: read error: %s", "an I/O error"},
    {"%s: contains a NUL byte (not a JSON text)", "file level (a text in memory ends at its length)"},
    {"vt_state_parse: NULL %s", "API misuse"},
    {"vt_state_load: NULL path", "API misuse"},
    {"%s: larger than the input limit", "state text past 1 GiB"},
    {"%s: malformed state (a JSON object {\"q\", \"v\", \"tau\"} expected)", "state files: test_scene_errors test_bad_usage"},
    {"%s: q[%d]: quaternion of joint '%s' has norm %.9g (not within 1e-6 of 1)", "state files: the fuzz regression"},
    {"expected an array of rows, got %s", ""},
    {"%s: no body %d", "API misuse: a body index the scene loader never passes"},
    {"vt_builder_add_body: NULL %s", "API misuse: NULL arguments (test_host test_bad_indices)"},
    {"%s: %d modes", "API: vt_builder_set_node with a bad mode count (the scene checks it first)"},
    {"%s: %d modes (1 to %d are supported)", "API: the scene reader refuses past 64 columns first"},
    {"%s: Pt, Pr and Kee are required", "API: the scene reader checks the fields first"},
    {"%s.%s: cannot be analysed", "LAPACK failing on a finite symmetric matrix"},
    {"%s: Phi, Psi: not finite", "API: the scene reader refuses non-finite numbers first"},
    {"%s.joint.type: unknown joint type", "API: the scene reader refuses unknown names first"},
    {"%s.joint.primitives[%d].kind: unknown", "API: the same"},
    {"loop '%s': unknown type '%s'", "API: the same"},
    {"loop '%s': a distance loop needs length > 0", "API: the same"},
    {"loop name: %s", "API: the scene reader checks names first"},
    {"%s: joint name: %s", "URDF joint names: test_hostile"},
    /* the validation's own finiteness checks: a scene's numbers are refused as non-finite before */
    {"%s.com: not finite", "a scene's numbers are refused as not finite first (bodies[0].mass case)"},
    {"%s.inertia: not finite", "the same"}, {"%s.joint.origin: not finite", "the same"},
    {"%s.joint.axis: not finite", "the same"}, {"%s.joint.axis1: not finite", "the same"},
    {"%s.joint.primitives[%d].axis: not finite", "the same"}, {"%s.joint.q: not finite", "the same"},
    {"%s.joint.v: not finite", "the same"}, {"%s.joint.tau: not finite", "the same"},
    {"%s.joint.spring: not finite", "the same"}, {"%s.force: not finite", "the same"},
    {"%s.torque: not finite", "the same"}, {"%s.%s: not finite", "the same (modal matrices)"},
    {"%s.joint.primitives: %d primitives (1 to 6 allowed)", "API: the scene reader counts the primitives first"},
};

/* the format in argument `argi` of every call of fn( in text: its string literals joined */
static int formats_in(const char *text, const char *fn, int argi, char out[][256], int cap, int n) {
    const size_t fl = strlen(fn);
    for (const char *p = text; (p = strstr(p, fn)); p += fl) {
        if (p > text && (isalnum((unsigned char)p[-1]) || p[-1] == '_')) continue;
        const char *q = p + fl;
        int depth = 1, arg = 0, len = 0, skip = 0;
        char buf[256] = "";
        while (*q && depth > 0) {
            if (*q == '"') {
                for (q++; *q && *q != '"'; q++) {
                    char ch = *q;
                    if (ch == '\\') {
                        q++;
                        ch = *q == 'n' ? '\n' : *q;
                    }
                    if (arg == argi && len < 255) buf[len++] = ch;
                }
                q++;
                continue;
            }
            if (*q == '(' || *q == '[' || *q == '{') depth++;
            else if (*q == ')' || *q == ']' || *q == '}') depth--;
            else if (*q == ',' && depth == 1) arg++;
            if (arg == 1 && depth == 1 && !strncmp(q, "VT_E_NOMEM", 10)) skip = 1;
            if (arg == 1 && depth == 1 && !strncmp(q, "VT_E_IO", 7)) skip = 1;
            q++;
        }
        buf[len] = 0;
        if (!skip && len && n < cap) snprintf(out[n++], 256, "%s", buf);
    }
    return n;
}


/* named parameters (vt_builder_set_param), on a scene with a revolute body a, a spherical s and a
 * universal u: each refusal's name and value */
static const struct { const char *name; double value; } param_cases[] = {
    {NULL, 1}, {"a.mass[9]", 1}, {"colour", 1}, {"gravity", 1}, {"a.colour", 1}, {"nobody.mass", 1}, {"a.mass[1]", 1},
    {"a.com", 1}, {"nojoint.spring_k", 1}, {"s.spring_k", 1}, {"u.spring_k", 1}, {"a.spring_k[3]", 1}, {"a.mass", NAN},
};
static const char param_scene[] =
    "{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", "
    "\"parent\": \"world\"}}, {\"name\": \"s\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": "
    "\"spherical\", \"parent\": \"a\", \"q\": [1, 0, 0, 0]}}, {\"name\": \"u\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], "
    "\"joint\": {\"type\": \"universal\", \"parent\": \"a\"}}]}";

static void test_every_check_has_a_case(void **s) {
    (void)s;
    /* the messages of every case, from the loader itself */
    enum { NSCENE = sizeof cases / sizeof cases[0], NPARAM = sizeof param_cases / sizeof param_cases[0],
           NCASES = NSCENE + NPARAM };
    static char msgs[NCASES][1024];
    vt_builder *pb = NULL;
    vt_error perr;
    if (vt_scene_parse(param_scene, strlen(param_scene), "params.json", &pb, &perr) != VT_OK) fail_msg("%s", perr.msg);
    for (size_t k = 0; k < NPARAM; k++) {
        if (vt_builder_set_param(pb, param_cases[k].name, param_cases[k].value, &perr) == VT_OK)
            fail_msg("parameter %s accepted", param_cases[k].name ? param_cases[k].name : "NULL");
        snprintf(msgs[NSCENE + k], sizeof msgs[0], "%s", perr.msg);
    }
    vt_builder_free(pb);
    for (size_t k = 0; k < NSCENE; k++) {
        vt_builder *b = NULL;
        vt_error err;
        vt_status st = vt_scene_parse(cases[k].json, strlen(cases[k].json), "case.json", &b, &err);
        if (st == VT_OK) { /* errors found when compiling (cycles, unknown parents) */
            vt_model *m = vt_compile(b, &err);
            vt_builder_free(b);
            vt_model_free(m);
            if (m) err.msg[0] = 0;
        }
        snprintf(msgs[k], sizeof msgs[k], "%s", err.msg);
    }
    static char formats[400][256];
    int nf = 0;
    for (size_t f = 0; f < sizeof checked_files / sizeof checked_files[0]; f++) {
        char path[512];
        snprintf(path, sizeof path, "%s/%s", VTDYN_SOURCE_DIR, checked_files[f]);
        char *text = slurp(path);
        assert_non_null(text);
        nf = formats_in(text, "failf(", 2, formats, 400, nf);
        nf = formats_in(text, "vt__fail(", 2, formats, 400, nf);
        free(text);
    }
    int missing = 0, exempt = 0;
    for (int i = 0; i < nf; i++) {
        int skip = 0;
        for (size_t u = 0; u < sizeof unreachable / sizeof unreachable[0]; u++) skip |= !strcmp(formats[i], unreachable[u].format);
        if (skip) { exempt++; continue; }
        char re[1024];
        printf_format_regex(formats[i], re, sizeof re);
        regex_t rx;
        assert_int_equal(regcomp(&rx, re, REG_EXTENDED | REG_NOSUB), 0);
        int hit = 0;
        for (size_t k = 0; k < NCASES && !hit; k++) hit = regexec(&rx, msgs[k], 0, NULL, 0) == 0;
        regfree(&rx);
        if (!hit) { print_message("no case produces: \"%s\"\n", formats[i]); missing++; }
    }
    print_message("%d error formats in the scene loader and the validation: %d exempt (listed with reasons), %d without a case\n",
                  nf, exempt, missing);
    assert_true(nf >= 100);
    assert_int_equal(missing, 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_scenes),
        cmocka_unit_test(test_bad_usage),
        cmocka_unit_test(test_massless_leaf),
        cmocka_unit_test(test_every_check_has_a_case),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
