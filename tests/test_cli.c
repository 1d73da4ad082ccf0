/* The command line explains itself: every option the parser accepts is in the help, every option
 * in the help is accepted, and the manual page and docs/cli.md list them all. Also the messages
 * (the command named once) and --reference's loop outputs. */
#include "testutil.h"
#include <ctype.h>
#include <dirent.h>
#include <regex.h>
#include <unistd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const commands[] = {"info", "accel", "bench", "simulate", "generate", "demo", "project", "sweep"};
#define NCMD (int)(sizeof commands / sizeof commands[0])
enum { BIG = 1 << 16 };

/* the options of a help text: words starting with '-' at the start of its option lines
 * ("  -o, --output FILE   ..."); returns their count */
static int help_options(const char *help, char opts[][32], int cap) {
    int n = 0;
    const char *p = strstr(help, "\noptions:\n");
    assert_non_null(p);
    for (p = strchr(p + 1, '\n'); p && *p; p = strchr(p + 1, '\n')) {
        const char *l = p + 1;
        if (strncmp(l, "  -", 3) != 0) continue;
        l += 2;
        while (*l == '-') { /* "-o, --output FILE" */
            int k = 0;
            while (l[k] && l[k] != ' ' && l[k] != ',' && k < 31) k++;
            assert_true(n < cap);
            memcpy(opts[n], l, (size_t)k);
            opts[n++][k] = 0;
            l += k;
            if (*l == ',') l += 2;
            else break;
        }
    }
    return n;
}

/* every option in a command's help is accepted by its parser */
static void test_help_options_accepted(void **s) {
    (void)s;
    static char out[BIG], err[BIG];
    char opts[64][32], args[256];
    int total = 0;
    for (int c = 0; c < NCMD; c++) {
        snprintf(args, sizeof args, "%s --help", commands[c]);
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
        assert_non_null(strstr(out, "usage: vtdyn"));
        int n = help_options(out, opts, 64);
        assert_true(n >= 3);
        for (int k = 0; k < n; k++) {
            /* the option with a value that is valid for none of them, and no scene: the parser must
             * take the option (and its value) and fail on something else, or print and exit 0 */
            snprintf(args, sizeof args, "%s %s 0", commands[c], opts[k]);
            int st = run_cli(args, out, sizeof out, err, sizeof err);
            if (strstr(err, "unknown option") || (st != 0 && st != 2 && st != 1))
                fail_msg("vtdyn %s: %s is in the help but refused: status %d, '%s'", commands[c], opts[k], st, err);
            total++;
        }
    }
    print_message("%d help entries accepted by their commands\n", total);
    /* and the parser refuses what is not there */
    assert_int_equal(run_cli("accel --no-such-option", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "vtdyn accel: unknown option '--no-such-option'"));
}

/* every option string in the CLI's sources is in some command's help, and in docs/cli.md and the
 * manual page: an option cannot be added to the code without its documentation */
static void test_source_options_documented(void **s) {
    (void)s;
    static char out[BIG], err[BIG], helps[8 * BIG], man[4 * BIG];
    assert_int_equal(run_cli("--help", helps, BIG, err, sizeof err), 0);
    char args[64];
    for (int c = 0; c < NCMD; c++) {
        snprintf(args, sizeof args, "%s --help", commands[c]);
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
        strcat(helps, out);
    }
    assert_int_equal(run_cli("help --man", man, sizeof man, err, sizeof err), 0);
    assert_non_null(strstr(man, ".TH VTDYN 1"));
    char path[512];
    snprintf(path, sizeof path, "%s/cli.md", VTDYN_DOCS_DIR);
    char *doc = slurp(path);
    assert_non_null(doc);
    DIR *dir = opendir(VTDYN_SOURCE_DIR "/src/cli");
    assert_non_null(dir);
    int found = 0;
    for (struct dirent *e; (e = readdir(dir));) {
        size_t len = strlen(e->d_name);
        if (len < 3 || strcmp(e->d_name + len - 2, ".c")) continue;
        snprintf(path, sizeof path, "%s/src/cli/%s", VTDYN_SOURCE_DIR, e->d_name);
        char *src = slurp(path);
        assert_non_null(src);
        /* string literals that are options: "--word" or "-x" */
        for (char *p = src; (p = strstr(p, "\"-")); p++) {
            int k = 1;
            while (p[k] == '-') k++;
            int start = k;
            if (!isalpha((unsigned char)p[k])) continue;
            while (isalnum((unsigned char)p[k]) || (p[k] == '-' && k > start)) k++;
            if (p[k] != '"' || k == start || (k - 1 > 2 && p[2] != '-')) continue; /* "-o" or "--word" */
            char opt[64], spaced[72], man_opt[128];
            snprintf(opt, sizeof opt, "%.*s", k - 1, p + 1);
            snprintf(spaced, sizeof spaced, " %s", opt);
            /* roff writes '-' as '\-' */
            int j = 0;
            for (const char *q = opt; *q && j < 120; q++) {
                if (*q == '-') man_opt[j++] = '\\';
                man_opt[j++] = *q;
            }
            man_opt[j] = 0;
            if (!strstr(helps, spaced)) fail_msg("%s: option %s is in no command's --help", e->d_name, opt);
            if (!strstr(man, man_opt)) fail_msg("%s: option %s is not in the manual page", e->d_name, opt);
            char ticked[72];
            snprintf(ticked, sizeof ticked, "`%s", opt);
            if (!strstr(doc, ticked) && !strstr(doc, spaced)) fail_msg("%s: option %s is not in docs/cli.md", e->d_name, opt);
            found++;
        }
        free(src);
    }
    closedir(dir);
    /* and the other way: every option docs/cli.md names is one that some command offers */
    int named = 0;
    for (char *p = doc; (p = strstr(p, "`--")); p++) {
        int k = 3;
        while (isalnum((unsigned char)p[k]) || p[k] == '-') k++;
        char spaced[72];
        snprintf(spaced, sizeof spaced, " %.*s", k - 1, p + 1);
        if (!strstr(helps, spaced)) fail_msg("docs/cli.md names%s, which no command's --help lists", spaced);
        named++;
    }
    assert_true(named >= 25);
    free(doc);
    print_message("%d option literals in src/cli, each in the help, the manual page and docs/cli.md\n", found);
    assert_true(found >= 25);
}

/* vtdyn info's memory: the model's and one data's bytes grow linearly in n (two chains, 512 and 1024
 * bodies), and a rigid revolute body needs between 200 bytes and 8 KB of each; null only where a
 * sanitizer's allocator hides the heap */
static double json_number(const char *txt, const char *key) {
    const char *p = strstr(txt, key);
    assert_non_null(p);
    p += strlen(key);
    while (*p == '"' || *p == ':' || *p == ' ') p++;
    if (!strncmp(p, "null", 4)) return -1;
    return strtod(p, NULL);
}
static void test_info_memory(void **s) {
    (void)s;
    static char out[BIG], err[BIG], gen[16 * BIG];
    double model[2], data[2];
    for (int k = 0; k < 2; k++) {
        char path[128], args[256];
        snprintf(path, sizeof path, "/tmp/vt_cli_mem_%d_%d.json", (int)getpid(), k);
        snprintf(args, sizeof args, "generate chain --n %d", 512 << k);
        assert_int_equal(run_cli(args, gen, sizeof gen, err, sizeof err), 0);
        FILE *f = fopen(path, "w");
        assert_non_null(f);
        fputs(gen, f);
        fclose(f);
        snprintf(args, sizeof args, "info %s --json", path);
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
        remove(path);
        model[k] = json_number(out, "\"model_bytes\"");
        data[k] = json_number(out, "\"data_bytes\"");
        double per = json_number(out, "\"data_bytes_per_body\"");
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
        if (model[k] < 0 || data[k] < 0) return;
#endif
        assert_true(model[k] > 0 && data[k] > 0);
        assert_true(per > 200 && per < 8000);
        assert_true(model[k] / (512 << k) > 200 && model[k] / (512 << k) < 8000);
    }
    printf("info memory: model %.0f -> %.0f bytes, data %.0f -> %.0f bytes for 512 -> 1024 bodies\n", model[0], model[1],
           data[0], data[1]);
    assert_true(data[1] / data[0] > 1.8 && data[1] / data[0] < 2.2);
    assert_true(model[1] / model[0] > 1.8 && model[1] / model[0] < 2.2);
}

/* vtdyn project: a state pushed off a looped scene's manifold comes back onto it (both ways), and
 * accel reads the written state */
static void test_project(void **s) {
    (void)s;
    static char out[BIG], err[BIG];
    char scene[512], st[128], pr[128], args[1024];
    snprintf(scene, sizeof scene, "%s/reference/loop-chain6-ball.json", VTDYN_DATA_DIR);
    snprintf(st, sizeof st, "/tmp/vt_cli_off_%d.json", (int)getpid());
    snprintf(pr, sizeof pr, "/tmp/vt_cli_proj_%d.json", (int)getpid());
    vt_builder *b;
    vt_error e0;
    assert_int_equal(vt_scene_load(scene, &b, &e0), VT_OK);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    vt_data *d = vt_data_create(m);
    FILE *f = fopen(st, "w");
    fputs("{\"q\": [", f);
    for (int i = 0, k = 0; i < vt_model_nbodies(m); i++) { /* scalar coordinates moved by 0.1 */
        vt_layout L;
        vt_model_layout(m, i, &L);
        for (int c = 0; c < L.nq; c++, k++)
            fprintf(f, "%s%.17g", k ? ", " : "", vt_data_q(d)[k] + (L.type == VT_JOINT_SPHERICAL ? 0 : 0.1));
    }
    fputs("]}", f);
    fclose(f);
    vt_data_free(d);
    vt_model_free(m);
    for (int ref = 0; ref <= 1; ref++) {
        snprintf(args, sizeof args, "project %s --state %s%s", scene, st, ref ? " --reference" : "");
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
        double dq = -1, dv, e = 1, ed = 1;
        const char *line = strstr(err, "project: largest correction");
        assert_non_null(line);
        assert_int_equal(sscanf(line, "project: largest correction %lf in q, %lf in v; now |phi| %lf, |C v| %lf", &dq, &dv, &e, &ed), 4);
        print_message("project%s: corrections %.3g (q), %.3g (v); |phi| %.1e, |C v| %.1e left\n", ref ? " --reference" : "", dq, dv,
                      e, ed);
        assert_true(dq > 1e-3 && e < 1e-10 && ed < 1e-10);
        f = fopen(pr, "w");
        fputs(out, f);
        fclose(f);
        snprintf(args, sizeof args, "accel %s --state %s", scene, pr);
        assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
    }
    remove(st);
    remove(pr);
}

/* simulate's output for people: rows every N steps or every T seconds, columns named by joint, body
 * positions; and a run stopped by a signal keeps its rows and says where it stopped */
static void test_simulate_output(void **s) {
    (void)s;
    static char out[BIG], err[BIG];
    char args[1024], urdf[512], path[128];
    snprintf(urdf, sizeof urdf, "%s/urdf/solo12.urdf", VTDYN_DATA_DIR);
    snprintf(args, sizeof args, "simulate %s --floating-base --t-end 0.02 --dt 1e-3 --every 5 --names --bodies FL_FOOT,base_link",
             urdf);
    assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
    int rows = 0, fields0 = 0;
    for (char *line = out; *line;) {
        char *nl = strchr(line, '\n');
        if (!nl) break;
        int fields = 1;
        for (char *p = line; p < nl; p++) fields += *p == ',';
        if (rows == 0) {
            fields0 = fields;
            *nl = 0;
            assert_non_null(strstr(line, "t,root_joint.q[0],root_joint.q[1],root_joint.q[2]"));
            assert_non_null(strstr(line, ",root_joint.v[5],"));
            assert_non_null(strstr(line, "FL_HAA.q,"));
            assert_non_null(strstr(line, "constraint_error,FL_FOOT.x,FL_FOOT.y,FL_FOOT.z,base_link.x,base_link.y,base_link.z"));
            *nl = '\n';
        } else assert_int_equal(fields, fields0);
        rows++;
        line = nl + 1;
    }
    assert_int_equal(rows, 1 + 5); /* the header, t = 0 and every 5 ms to 20 ms */
    assert_non_null(strstr(err, "ns of it per body per evaluation, final relative drift"));
    /* --output-dt: the same rows */
    snprintf(args, sizeof args, "simulate %s --floating-base --t-end 0.02 --dt 1e-3 --output-dt 0.005", urdf);
    assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
    rows = 0;
    for (char *p = out; *p; p++) rows += *p == '\n';
    assert_int_equal(rows, 6);
    /* a long run stopped by SIGINT: its rows stay, status 130, the message names the time */
    snprintf(path, sizeof path, "/tmp/vt_cli_sig_%d.csv", (int)getpid());
    snprintf(args, sizeof args, "timeout --preserve-status -s INT 1 %s simulate %s --floating-base --t-end 1e4 -o %s --quiet 2>%s.err; echo $? > %s.rc",
             VTDYN_CLI, urdf, path, path, path);
    assert_int_equal(system(args), 0);
    char rcp[160], errp[160];
    snprintf(rcp, sizeof rcp, "%s.rc", path);
    snprintf(errp, sizeof errp, "%s.err", path);
    char *rc = slurp(rcp), *msg = slurp(errp), *csv = slurp(path);
    assert_non_null(rc);
    assert_int_equal(atoi(rc), 130);
    assert_non_null(strstr(msg, "stopped by signal 2 at t = "));
    int lines = 0;
    for (char *p = csv; *p; p++) lines += *p == '\n';
    print_message("simulate stopped by SIGINT: %d rows kept, '%.80s'\n", lines - 1, strstr(msg, "stopped"));
    assert_true(lines > 10 && csv[strlen(csv) - 1] == '\n');
    free(rc); free(msg); free(csv);
    remove(path); remove(rcp); remove(errp);
}

/* --checkpoint / --resume: a run stopped by a signal and resumed from its checkpoint writes the same
 * bytes as the uninterrupted run (rk4, a fixed step) */
static void test_checkpoint_resume(void **s) {
    (void)s;
    char urdf[512], dir[128], cmd[4096];
    snprintf(urdf, sizeof urdf, "%s/urdf/solo12.urdf --floating-base", VTDYN_DATA_DIR);
    snprintf(dir, sizeof dir, "/tmp/vt_cli_ck_%d", (int)getpid());
    snprintf(cmd, sizeof cmd,
             "set -e; mkdir -p %s; cd %s; V=%s; "
             "timeout --preserve-status -s INT 0.5 $V simulate %s --t-end 1e4 -o part.csv --checkpoint ck.json "
             "--checkpoint-every 50 --quiet 2>/dev/null || test $? = 130; "
             "R=$(sed -n 's/.*\"rows\": \\([0-9]*\\).*/\\1/p' ck.json); T=$(awk \"BEGIN{print ($R + 300) / 1000}\"); "
             "$V simulate %s --t-end $T -o full.csv --quiet 2>/dev/null; "
             "$V simulate %s --t-end $T -o part.csv --resume ck.json --quiet 2>/dev/null; "
             "cmp full.csv part.csv; echo $R > rows",
             dir, dir, VTDYN_CLI, urdf, urdf, urdf);
    assert_int_equal(system(cmd), 0);
    char rp[160];
    snprintf(rp, sizeof rp, "%s/rows", dir);
    char *rows = slurp(rp);
    assert_non_null(rows);
    print_message("stopped after %d rows by SIGINT, resumed from the checkpoint: the same bytes as the uninterrupted run\n",
                  atoi(rows));
    assert_true(atoi(rows) >= 50);
    free(rows);
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    assert_int_equal(system(cmd), 0);
}

/* each message names the command once; --version names the build */
static void test_messages(void **s) {
    (void)s;
    static char out[BIG], err[BIG];
    assert_int_equal(run_cli("generate spiral --n 3", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "vtdyn generate: unknown kind 'spiral'"));
    assert_null(strstr(err, "generate: generate"));
    assert_int_equal(run_cli("accel --state", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "vtdyn accel: --state needs a value"));
    assert_int_equal(run_cli("bench x.json --threads 65536", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "--threads: expected an integer in 1..4096, got '65536'"));
    assert_int_equal(run_cli("info", out, sizeof out, err, sizeof err), 2);
    assert_non_null(strstr(err, "vtdyn info: no SCENE given"));
    assert_int_equal(run_cli("--version", out, sizeof out, err, sizeof err), 0);
    assert_non_null(strstr(out, vt_version()));
    assert_non_null(strstr(out, "modal="));
    assert_non_null(strstr(out, "native="));
    assert_non_null(strstr(out, "openmp="));
    assert_int_equal(run_cli("simulate --version", out, sizeof out, err, sizeof err), 0);
    assert_non_null(strstr(out, "build: "));
    assert_int_equal(run_cli("help frobnicate", out, sizeof out, err, sizeof err), 2);
}

/* --reference gives the loops' multipliers, rank and wrenches from the dense method too (they were
 * once printed from memory nobody had written) */
static void test_reference_loops(void **s) {
    (void)s;
    static char out[BIG], out2[BIG], err[BIG];
    char args[512];
    snprintf(args, sizeof args, "accel %s/reference/loop-chain6-ball.json --reference", VTDYN_DATA_DIR);
    assert_int_equal(run_cli(args, out, sizeof out, err, sizeof err), 0);
    snprintf(args, sizeof args, "accel %s/reference/loop-chain6-ball.json", VTDYN_DATA_DIR);
    assert_int_equal(run_cli(args, out2, sizeof out2, err, sizeof err), 0);
    const char *keys[] = {"\"loop_lambda\": [", "\"loop_wrench\": [\n  ["};
    for (int k = 0; k < 2; k++) {
        const char *a = strstr(out, keys[k]), *b = strstr(out2, keys[k]);
        assert_non_null(a);
        assert_non_null(b);
        a += strlen(keys[k]);
        b += strlen(keys[k]);
        double x[6], y[6];
        int n = 0;
        for (char *ea, *eb; n < 6; n++) {
            x[n] = strtod(a, &ea);
            y[n] = strtod(b, &eb);
            if (ea == a || eb == b) break;
            a = ea + strspn(ea, ", ");
            b = eb + strspn(eb, ", ");
        }
        assert_int_equal(n, k ? 6 : 3);
        double e = rel_err(x, y, n);
        print_message("%s dense against O(n): %.2e\n", k ? "loop_wrench" : "loop_lambda", e);
        assert_true(e <= 1e-9);
    }
    assert_non_null(strstr(out, "\"loop_rank\": 3"));
}

/* every integrator name the command line takes is one the scene's simulate section takes, with the
 * same meaning */
static void test_scene_integrators(void **s) {
    (void)s;
    const char *names[] = {"euler", "symplectic-euler", "rk4", "dopri5", "implicit", "bdf"};
    for (int k = 0; k < 6; k++) {
        char text[512];
        snprintf(text, sizeof text,
                 "{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": "
                 "{\"type\": \"revolute\", \"parent\": \"world\"}}], \"simulate\": {\"integrator\": \"%s\"}}", names[k]);
        vt_builder *b;
        vt_error err;
        if (vt_scene_parse(text, strlen(text), "integrator", &b, &err) != VT_OK) fail_msg("%s: %s", names[k], err.msg);
        vt_sim_options o;
        double t_end;
        int every;
        assert_int_equal(vt_builder_sim_options(b, &o, &t_end, &every), 1);
        assert_int_equal((int)o.method, vt_integrator_from_name(names[k]));
        /* the table's name of the method reads back as the same method ("bdf" is "implicit") */
        assert_int_equal(vt_integrator_from_name(vt_integrator_name(o.method)), (int)o.method);
        assert_string_equal(vt_integrator_name(o.method), k == 5 ? "implicit" : names[k]);
        vt_builder_free(b);
    }
    assert_int_equal(vt_integrator_from_name("rk5"), -1);
    assert_string_equal(vt_integrator_name((vt_integrator)99), "");
}

/* ---- every message of the command line has its case: one table of invocations (exit status and
 * message), and a check that each fprintf(stderr, ...) format in src/cli/ matches the message of some
 * case, so that a message cannot be added without its test. {S}: a tree scene, {L}: a looped one,
 * {U}: a URDF robot, {M}: a massless leaf, {C}: a joint cycle, {B}: a bad state file, {K}: a case file of {S}. ---- */
static const struct { const char *args, *expect; int status; } cli_cases[] = {
    {"frobnicate", "vtdyn: unknown command 'frobnicate'", 2},
    {"help frobnicate", "vtdyn help: unknown command 'frobnicate'", 2},
    {"accel --bogus", "vtdyn accel: unknown option '--bogus' (vtdyn accel --help lists them)", 2},
    {"accel --state", "vtdyn accel: --state needs a value (FILE)", 2},
    {"accel {S} --threads 0", "vtdyn accel: --threads: expected an integer in 1..4096, got '0'", 2},
    {"accel {S} --effect gravity", "vtdyn accel: --effect gravity: expected NAME=on|off", 2},
    {"accel {S} --effect gravity=maybe", "vtdyn accel: --effect gravity=maybe: expected on or off", 2},
    {"accel {S} --effect magic=on", "vtdyn accel: --effect magic=on: unknown effect 'magic'", 2},
    {"info", "vtdyn info: no SCENE given (vtdyn info --help)", 2},
    {"accel {S} {S}", "vtdyn accel: one operand expected, got a second", 2},
    {"accel /nonexistent/scene.json", "vtdyn accel: /nonexistent/scene.json: cannot open: No such file", 2},
    {"accel {C}", "vtdyn accel: ", 2}, /* the file, then the compile error (a cycle) */
    {"accel {M}", "vtdyn: ", 1},       /* the file, then "joint 'leaf'" */
    {"accel {S} --state {B}", "vtdyn: ", 2},
    {"accel {U} --effect springs=off", "vtdyn accel: warning: ", 0},
    {"accel {S} >/dev/full", "vtdyn: cannot write the output", 1},
    {"bench {S} --calls 0", "vtdyn bench: --calls: expected an integer in 1..1e12, got '0'", 2},
    {"bench {S} --min-time 0", "vtdyn bench: --min-time: expected seconds in (0, 3600], got '0'", 2},
    {"demo --n 0", "vtdyn demo: --n: expected an integer in 1..100000, got '0'", 2},
    {"demo x", "vtdyn demo: takes no operand, got 'x'", 2},
    {"generate chain --n 3 --flex-damping -1", "vtdyn generate: --flex-damping: expected a number in [0, 1e12], got '-1'", 2},
    {"generate chain --n 0", "vtdyn generate: --n: expected an integer in [1, 10000000], got '0'", 2},
    {"generate spiral --n 3", "vtdyn generate: unknown kind 'spiral'", 2},
    {"generate chain", "vtdyn generate: --n N is required", 2},
    {"generate --n 3", "vtdyn generate: KIND missing (chain, binary, random, comb)", 2},
    {"generate chain binary --n 3", "vtdyn generate: one KIND expected, got a second: 'binary'", 2},
    {"simulate {S} --dt 0", "vtdyn simulate: --dt: expected a number > 0, got '0'", 2},
    {"simulate {S} --integrator dopri5 --max-step -1", "vtdyn simulate: --max-step: expected a number > 0, got '-1'", 2},
    {"simulate {S} --integrator leapfrog", "vtdyn simulate: --integrator: unknown 'leapfrog'", 2},
    {"simulate {S} --stabilization magic", "vtdyn simulate: --stabilization: unknown 'magic'", 2},
    {"simulate {S} --linear-solver lu", "vtdyn simulate: --linear-solver: unknown 'lu' (auto, dense, gmres)", 2},
    {"simulate {S} --t-end 0.01 --integrator implicit --linear-solver gmres", "simulate: implicit, gmres Newton solves: ", 0},
    {"simulate {S} --dt 1e-300", "rows and 1e+300 steps (at most 1e9 rows and 1e15 steps)", 2},
    {"simulate {S} -o /nonexistent/dir/out.csv", "vtdyn simulate: /nonexistent/dir/out.csv: cannot write (No such file", 2},
    {"simulate {L} --integrator symplectic-euler", "vtdyn simulate: simulate: symplectic-euler handles rigid trees without loops", 2},
    {"simulate {M} --t-end 0.01", "vtdyn simulate: ", 1}, /* the file, then the singular joint */
    {"simulate {S} --t-end 0.002 --dt 1e-3 >/dev/full", "vtdyn simulate: cannot write the output", 1},
    {"simulate {L} --t-end 0.002 --stabilization projection --progress", "simulate: initial state projected onto the constraints", 0},
    {"project {L}", "project: largest correction ", 0},
    {"simulate {S} --every 1.5", "vtdyn simulate: --every: expected a whole number of steps in 1..1e9, got '1.5'", 2},
    {"simulate {S} --bodies b1,nobody", "vtdyn simulate: --bodies: no body 'nobody' in the scene", 2},
    {"simulate {S} --checkpoint-every 0.5", "vtdyn simulate: --checkpoint-every: expected a whole number of rows in 1..1e9, got '0.5'", 2},
    {"simulate {S} --resume {S}", "vtdyn simulate: --resume ", 2},
    {"simulate {S} --t-end 0.01 --checkpoint /nonexistent/dir/ck.json --checkpoint-every 2", "vtdyn simulate: --checkpoint /nonexistent/dir/ck.json: cannot write", 1},
    {"project {S} >/dev/full", "vtdyn: cannot write the output", 1},
    {"sweep {S}", "vtdyn sweep: --cases FILE is required", 2},
    {"sweep {S} --cases {K} --block 0", "vtdyn sweep: --block: expected a whole number of cases in 1..1e6, got '0'", 2},
    {"sweep {S} --cases {K} --resume /tmp/a.csv -o /tmp/b.csv",
     "vtdyn sweep: --resume /tmp/a.csv and -o /tmp/b.csv: the run resumed writes the output it started", 2},
    {"sweep {S} --cases {B}", "vtdyn sweep: /tmp/vt_cli_state_", 2},
    {"sweep {S} --cases {K} --simulate --t-end 0.001", "sweep: 12 cases (12 run now, 0 from the journal), 1 failed", 0},
};
static const struct { const char *format, *why; } cli_unreachable[] = {
    {"\n", "the end of the progress bar"},
    {"vtdyn: out of memory\n", "allocation failures"},
    {"vtdyn demo: %s\n", "the built-in scene failing to generate, parse or compile"},
    {"vtdyn generate: %s\n", "the library's refusal, covered by 'unknown kind' (the generic format)"},
    {"vtdyn simulate: %s: stopped by signal %d at t = %.9g after %ld rows (the rows so far are written)\n",
     "a signal: test_simulate_output sends one"},
    {"vtdyn sweep: this vtdyn was built without MPI (VTDYN_MPI): every rank would run every case\n",
     "a build without MPI started by mpirun (the MPI builds are tested by tests/check_sweep_mpi.sh)"},
};

static void expand(const char *args, char *out, size_t cap, const char *const subst[7]) {
    static const char keys[] = "SLUMCBK";
    size_t k = 0;
    for (const char *p = args; *p && k + 1 < cap; p++) {
        const char *key = p[0] == '{' && p[1] && p[2] == '}' ? strchr(keys, p[1]) : NULL;
        if (key) {
            k += (size_t)snprintf(out + k, cap - k, "%s", subst[key - keys]);
            p += 2;
        } else out[k++] = *p;
    }
    out[k < cap ? k : cap - 1] = 0;
}


static void test_every_message_has_a_case(void **s) {
    (void)s;
    const char *dir = "/tmp";
    char m[128], c[128], b[128], lp[512], sp[512], up[512];
    snprintf(m, sizeof m, "%s/vt_cli_massless_%d.json", dir, (int)getpid());
    snprintf(c, sizeof c, "%s/vt_cli_cycle_%d.json", dir, (int)getpid());
    snprintf(b, sizeof b, "%s/vt_cli_state_%d.json", dir, (int)getpid());
    snprintf(sp, sizeof sp, "%s/reference/tree-free-base-n20.json", VTDYN_DATA_DIR);
    snprintf(lp, sizeof lp, "%s/reference/loop-chain6-ball.json", VTDYN_DATA_DIR);
    snprintf(up, sizeof up, "%s/urdf/panda.urdf", VTDYN_DATA_DIR);
    FILE *f = fopen(m, "w");
    fputs("{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"revolute\", "
          "\"parent\": \"world\"}}, {\"name\": \"leaf\", \"mass\": 0, \"inertia\": [0, 0, 0, 0, 0, 0], \"joint\": {\"type\": "
          "\"revolute\", \"parent\": \"a\", \"origin\": {\"xyz\": [1, 0, 0]}}}]}", f);
    fclose(f);
    f = fopen(c, "w");
    fputs("{\"bodies\": [{\"name\": \"a\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", "
          "\"parent\": \"b\"}}, {\"name\": \"b\", \"mass\": 1, \"inertia\": [1, 1, 1, 0, 0, 0], \"joint\": {\"type\": \"fixed\", "
          "\"parent\": \"a\"}}]}", f);
    fclose(f);
    f = fopen(b, "w");
    fputs("{\"q\": [1, 2]}", f);
    fclose(f);
    char kp[512];
    snprintf(kp, sizeof kp, "%s/sweep/tree-free-base-n20.cases.csv", VTDYN_DATA_DIR);
    const char *subst[7] = {sp, lp, up, m, c, b, kp};
    enum { NC = sizeof cli_cases / sizeof cli_cases[0] };
    static char out[BIG], err[NC][4096];
    for (int k = 0; k < NC; k++) {
        char args[2048];
        expand(cli_cases[k].args, args, sizeof args, subst);
        int st = run_cli(args, out, sizeof out, err[k], sizeof err[k]);
        if (st != cli_cases[k].status || !strstr(err[k], cli_cases[k].expect))
            fail_msg("vtdyn %s: status %d, '%s'; expected %d and '%s'", args, st, err[k], cli_cases[k].status, cli_cases[k].expect);
        /* a failure prints no result; simulate keeps the rows it wrote before a step failed (cli.md) */
        if (st && out[0] && !strstr(args, "/dev/full") && !(st == 1 && !strncmp(args, "simulate", 8)))
            fail_msg("vtdyn %s failed (%d) but printed to stdout: '%.200s'", args, st, out);
    }
    remove(m); remove(c); remove(b);
    /* every fprintf(stderr, ...) format of src/cli matches a line of some case's messages */
    DIR *d = opendir(VTDYN_SOURCE_DIR "/src/cli");
    assert_non_null(d);
    int nf = 0, missing = 0;
    for (struct dirent *e; (e = readdir(d));) {
        size_t len = strlen(e->d_name);
        if (len < 3 || strcmp(e->d_name + len - 2, ".c")) continue;
        char path[512];
        snprintf(path, sizeof path, "%s/src/cli/%s", VTDYN_SOURCE_DIR, e->d_name);
        char *src = slurp(path);
        for (char *p = src; (p = strstr(p, "fprintf(stderr, \"")); p++) {
            char fmt[512];
            size_t k = 0;
            /* the joined literals of the format */
            for (char *q = p + 16; *q == '"' && k < sizeof fmt - 1;) {
                for (q++; *q && *q != '"' && k < sizeof fmt - 1; q++) {
                    if (*q == '\\') { q++; fmt[k++] = *q == 'n' ? '\n' : *q == 'r' ? '\r' : *q; }
                    else fmt[k++] = *q;
                }
                q++;
                while (*q == ' ' || *q == '\n') q++;
            }
            fmt[k] = 0;
            if (fmt[0] == '\r' || !strncmp(fmt, "simulate: %ld steps", 19)) continue; /* progress and the summary */
            int skip = 0;
            for (size_t u = 0; u < sizeof cli_unreachable / sizeof cli_unreachable[0]; u++)
                skip |= !strcmp(fmt, cli_unreachable[u].format);
            nf++;
            if (skip) continue;
            char re[1024];
            printf_format_regex(fmt, re, sizeof re);
            regex_t rx;
            if (regcomp(&rx, re, REG_EXTENDED | REG_NOSUB | REG_NEWLINE)) fail_msg("%s: cannot compile '%s'", e->d_name, re);
            int hit = 0;
            for (int j = 0; j < NC && !hit; j++) hit = regexec(&rx, err[j], 0, NULL, 0) == 0;
            regfree(&rx);
            if (!hit) { print_message("%s: no case prints \"%s\"\n", e->d_name, fmt); missing++; }
        }
        free(src);
    }
    closedir(d);
    print_message("%d invocations; %d stderr formats in src/cli, %d without a case\n", NC, nf, missing);
    assert_true(nf >= 30);
    assert_int_equal(missing, 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_help_options_accepted),
        cmocka_unit_test(test_source_options_documented),
        cmocka_unit_test(test_messages),
        cmocka_unit_test(test_reference_loops),
        cmocka_unit_test(test_scene_integrators),
        cmocka_unit_test(test_project),
        cmocka_unit_test(test_info_memory),
        cmocka_unit_test(test_simulate_output),
        cmocka_unit_test(test_checkpoint_resume),
        cmocka_unit_test(test_every_message_has_a_case),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
