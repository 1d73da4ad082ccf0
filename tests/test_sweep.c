/* Sweeps (docs/sweep.md) through the library: case files checked whole and refused naming the
 * line; each case's line equal to a lone evaluation on a fresh data (and, with parameters, on a
 * model compiled from the changed builder); failures in place; the same bytes for every thread
 * count; a stopped run resumed to the bytes of the uninterrupted one. The MPI driver is checked by
 * tests/check_sweep_mpi.sh. */
#include "testutil.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static vt_builder *scene(const char *name) {
    char path[512];
    snprintf(path, sizeof path, "%s/reference/%s.json", VTDYN_DATA_DIR, name);
    vt_builder *b;
    vt_error err;
    if (vt_scene_load(path, &b, &err) != VT_OK) fail_msg("%s", err.msg);
    return b;
}

/* JSON lines: n cases at random states (quaternions unit), every third one setting b1's mass */
static char *random_cases(const vt_model *m, rng *r, int n, int with_params, int with_tau) {
    size_t cap = 1 << 20, len = 0;
    char *t = malloc(cap);
    const int nb = vt_model_nbodies(m), nv = vt_model_nv(m);
    for (int c = 0; c < n; c++) {
        len += (size_t)snprintf(t + len, cap - len, "{\"id\": \"case-%d\", \"q\": [", c);
        int first = 1;
        for (int i = 0; i < nb; i++) {
            vt_layout L;
            vt_model_layout(m, i, &L);
            double x[7];
            for (int k = 0; k < L.nq; k++) x[k] = rng_range(r, -1, 1);
            if (L.type == VT_JOINT_SPHERICAL || L.type == VT_JOINT_FREE) {
                double *qt = x + (L.type == VT_JOINT_FREE ? 3 : 0), s = 0;
                for (int k = 0; k < 4; k++) s += qt[k] * qt[k];
                for (int k = 0; k < 4; k++) qt[k] /= sqrt(s);
            }
            for (int k = 0; k < L.nq; k++, first = 0) len += (size_t)snprintf(t + len, cap - len, "%s%.17g", first ? "" : ", ", x[k]);
        }
        len += (size_t)snprintf(t + len, cap - len, "], \"v\": [");
        for (int k = 0; k < nv; k++) len += (size_t)snprintf(t + len, cap - len, "%s%.17g", k ? ", " : "", rng_range(r, -1, 1));
        len += (size_t)snprintf(t + len, cap - len, "]");
        if (with_tau) {
            len += (size_t)snprintf(t + len, cap - len, ", \"tau\": [");
            for (int k = 0; k < nv; k++) len += (size_t)snprintf(t + len, cap - len, "%s%.17g", k ? ", " : "", rng_range(r, -2, 2));
            len += (size_t)snprintf(t + len, cap - len, "]");
        }
        if (with_params && c % 3 == 0)
            len += (size_t)snprintf(t + len, cap - len, ", \"set\": {\"%s.mass\": %.17g, \"gravity[0]\": %.17g}",
                                    vt_model_body_name(m, 1), 1.5 + 0.1 * c, 0.5 * c);
        len += (size_t)snprintf(t + len, cap - len, "}\n");
        assert_true(len < cap - 4096);
    }
    return t;
}

/* line c of a case file (malloc'd, without its line break) */
static char *case_line(const char *text, int c) {
    const char *p = text;
    for (int k = 0; k < c; k++) p = strchr(p, '\n') + 1;
    return strndup(p, (size_t)(strchr(p, '\n') - p));
}

/* a case's JSON line as a state file: without its id and its parameters (malloc'd) */
static char *case_state(const char *line) {
    char *state = strdup(line);
    char *cut = strstr(state, ", \"set\"");
    if (cut) strcpy(cut, "}");
    char *q = strstr(state, "\"q\"");
    memmove(state + 1, q, strlen(q) + 1);
    return state;
}

/* the line a lone vt_forward gives for case c: state from the sweep's parse, fresh data */
static void lone_line(vt_builder *b, const vt_sweep *s, const char *cases_text, int c, char *out, size_t cap) {
    (void)s;
    /* the case's own JSON line, read back as a state and parameters by hand */
    char *line = case_line(cases_text, c);
    /* parameters: "set": {"NAME.mass": x, "gravity[0]": y} */
    double old_mass = 0, old_g = 0, mass = 0, g0 = 0;
    char mname[300] = "";
    const char *set = strstr(line, "\"set\": {\"");
    if (set) {
        sscanf(set, "\"set\": {\"%299[^\"]\": %lf, \"gravity[0]\": %lf", mname, &mass, &g0);
        assert_int_equal(vt_builder_get_param(b, mname, &old_mass, NULL), VT_OK);
        assert_int_equal(vt_builder_get_param(b, "gravity[0]", &old_g, NULL), VT_OK);
        assert_int_equal(vt_builder_set_param(b, mname, mass, NULL), VT_OK);
        assert_int_equal(vt_builder_set_param(b, "gravity[0]", g0, NULL), VT_OK);
    }
    vt_model *m = compile_ok(b);
    vt_data *d = vt_data_create(m);
    char *state = case_state(line);
    vt_error err;
    if (vt_state_parse(m, d, state, strlen(state), "case", &err) != VT_OK) fail_msg("%s", err.msg);
    if (vt_forward(m, d, &err) != VT_OK) fail_msg("%s", err.msg);
    size_t n = (size_t)snprintf(out, cap, "case-%d,ok", c);
    for (int k = 0; k < vt_model_nv(m); k++) n += (size_t)snprintf(out + n, cap - n, ",%.17g", vt_data_qdd(d)[k]);
    snprintf(out + n, cap - n, ",\n");
    vt_data_free(d);
    vt_model_free(m);
    if (set) {
        vt_builder_set_param(b, mname, old_mass, NULL);
        vt_builder_set_param(b, "gravity[0]", old_g, NULL);
    }
    free(state);
    free(line);
}

static void run_all(vt_sweep *s, char **lines) {
    const int n = vt_sweep_ncases(s);
    int *idx = malloc(sizeof(int) * (size_t)n);
    for (int i = 0; i < n; i++) idx[i] = i;
    vt_error err;
    if (vt_sweep_run_cases(s, idx, n, lines, &err) != VT_OK) fail_msg("%s", err.msg);
    free(idx);
}

/* every case's line equals the lone evaluation's, bit for bit (17 digits), on trees, a free base
 * and loops, with parameters; and the lines are the same for 1 and 3 threads */
static void test_cases_equal_lone_evaluations(void **st) {
    (void)st;
    const char *scenes[] = {"tree-all-joint-types-n12", "tree-free-base-n20", "loop-chain6-ball"};
    for (int sc = 0; sc < 3; sc++) {
        vt_builder *b = scene(scenes[sc]);
        vt_model *m = compile_ok(b);
        rng r = {7 + (unsigned)sc};
        char *text = random_cases(m, &r, 24, 1, sc != 1);
        vt_model_free(m);
        char **lines[2];
        for (int t = 0; t < 2; t++) {
            vt_sweep_options o;
            vt_sweep_options_init(&o, b);
            o.threads = t ? 3 : 1;
            vt_error err;
            vt_sweep *s = vt_sweep_create(b, &o, &err);
            if (!s) fail_msg("%s", err.msg);
            if (vt_sweep_parse_cases(s, text, strlen(text), "cases", &err) != VT_OK) fail_msg("%s", err.msg);
            assert_int_equal(vt_sweep_ncases(s), 24);
            assert_string_equal(vt_sweep_case_id(s, 5), "case-5");
            lines[t] = calloc(24, sizeof(char *));
            run_all(s, lines[t]);
            if (t == 0)
                for (int c = 0; c < 24; c++) {
                    char want[65536];
                    lone_line(b, s, text, c, want, sizeof want);
                    if (strcmp(lines[0][c], want)) fail_msg("%s case %d:\n%s\nlone:\n%s", scenes[sc], c, lines[0][c], want);
                }
            vt_sweep_free(s);
        }
        for (int c = 0; c < 24; c++) {
            assert_string_equal(lines[0][c], lines[1][c]);
            free(lines[0][c]);
            free(lines[1][c]);
        }
        free(lines[0]);
        free(lines[1]);
        /* the builder got every value back */
        double g0, g_before;
        vt_model *m2 = compile_ok(b);
        assert_int_equal(vt_builder_get_param(b, "gravity[0]", &g0, NULL), VT_OK);
        vt_builder *fresh = scene(scenes[sc]);
        assert_int_equal(vt_builder_get_param(fresh, "gravity[0]", &g_before, NULL), VT_OK);
        assert_true(g0 == g_before);
        char *j1 = vt_builder_to_json(b), *j2 = vt_builder_to_json(fresh);
        assert_string_equal(j1, j2);
        free(j1);
        free(j2);
        vt_builder_free(fresh);
        vt_model_free(m2);
        free(text);
        vt_builder_free(b);
    }
}

/* a case that fails is an "error" line with its message; the others are untouched */
static void test_failure_in_place(void **st) {
    (void)st;
    vt_builder *b = scene("tree-all-joint-types-n12");
    vt_sweep_options o;
    vt_sweep_options_init(&o, b);
    vt_error err;
    vt_sweep *s = vt_sweep_create(b, &o, &err);
    assert_non_null(s);
    /* a zero-mass, zero-inertia leaf makes the articulated inertia singular (the last body is a leaf) */
    vt_model *m = compile_ok(b);
    const char *leaf = NULL;
    for (int i = vt_model_nbodies(m) - 1; i >= 0 && !leaf; i--) {
        int is_parent = 0;
        for (int j = 0; j < vt_model_nbodies(m); j++) is_parent |= vt_model_body_parent(m, j) == i;
        vt_layout L;
        vt_model_layout(m, i, &L);
        if (!is_parent && L.nv > 0) leaf = vt_model_body_name(m, i);
    }
    assert_non_null(leaf);
    char text[4096];
    snprintf(text, sizeof text,
             "id,%s.mass,%s.inertia[0],%s.inertia[1],%s.inertia[2],%s.inertia[3],%s.inertia[4],%s.inertia[5]\n"
             "good,,,,,,,\nbad,0,0,0,0,0,0,0\nalso-good,2,,,,,,\n", leaf, leaf, leaf, leaf, leaf, leaf, leaf);
    if (vt_sweep_parse_cases(s, text, strlen(text), "cases.csv", &err) != VT_OK) fail_msg("%s", err.msg);
    char *lines[3];
    run_all(s, lines);
    assert_true(!strncmp(lines[0], "good,ok,", 8));
    assert_true(!strncmp(lines[1], "bad,error,", 10));
    assert_non_null(strstr(lines[1], "singular"));
    assert_true(!strncmp(lines[2], "also-good,ok,", 13));
    /* as many fields as the header */
    for (int k = 0; k < 3; k++) {
        int commas = 0, quoted = 0;
        for (const char *p = lines[k]; *p; p++) {
            if (*p == '"') quoted = !quoted;
            commas += *p == ',' && !quoted;
        }
        assert_int_equal(commas, vt_model_nv(m) + 2);
        free(lines[k]);
    }
    vt_model_free(m);
    vt_sweep_free(s);
    vt_builder_free(b);
}

/* bad case files: refused before any work, naming the line and the field */
static void test_bad_case_files(void **st) {
    (void)st;
    vt_builder *b = scene("tree-all-joint-types-n12");
    vt_model *m = compile_ok(b);
    const int nq = vt_model_nq(m);
    vt_sweep_options o;
    vt_sweep_options_init(&o, b);
    vt_sweep *s = vt_sweep_create(b, &o, NULL);
    char good_q[2048] = "";
    {
        vt_data *d = vt_data_create(m);
        size_t n = 0;
        for (int k = 0; k < nq; k++) n += (size_t)snprintf(good_q + n, sizeof good_q - n, "%s%.17g", k ? ", " : "", vt_data_q(d)[k]);
        vt_data_free(d);
    }
    char t1[4096], t2[4096], want_len[128];
    snprintf(want_len, sizeof want_len, "cases:4: q: expected %d numbers (the scene's layout), got 2", nq);
    snprintf(t1, sizeof t1, "{\"id\": 1, \"q\": [%s]}\n\n# a comment\n{\"id\": 2, \"q\": [1, 2]}\n", good_q);
    snprintf(t2, sizeof t2, "{\"id\": 1, \"q\": [%s], \"set\": {\"b1.mass\": 2}}\n{\"id\": 2, \"set\": {\"b1.colour\": 3}}\n", good_q);
    const struct { const char *text, *want; } bad[] = {
        {t1, want_len},
        {t2, "cases:2: parameter 'b1.colour': unknown field 'colour'"},
        {"{\"id\": 1}\n{\"id\": 1}\n", "cases:2: id '1': also case 0"},
        {"{\"id\": 1, \"speed\": 3}\n", "cases:1: unknown key 'speed'"},
        {"{\"id\": 1, \"set\": {\"nobody.mass\": 3}}\n", "cases:1: parameter 'nobody.mass': no body 'nobody' in the scene"},
        {"{\"id\": 1, \"set\": {\"b1.mass\": -3}}\n", "cases:1: body 'b1' with the case's parameters"},
        {"{\"id\": 1, \"v\": [1, 2, 3]\n", "cases:1: malformed case"},
        {"id,v0\na,1\n", "cases:1: columns v0..v"},
        {"id,b1.mass\na,nan\n", "cases:2: column 'b1.mass': not a finite number"},
        {"id,b1.mass\na,inf\n", "cases:2: column 'b1.mass': not a finite number"},
        {"id,b1.mass\na,2,3\n", "cases:2: 3 fields, the header has 2"},
        {"id,b1.mass\na,heavy\n", "cases:2: column 'b1.mass': expected a number, got 'heavy'"},
        {"id,q99\n", "cases:1: column 2 'q99': no such coordinate"},
        {"id,b1.mass,b1.mass\n", "cases:1: column 3 'b1.mass': given twice"},
        {"id,gravity\na,1\n", "gravity needs an index"},
        {"id\n", "cases: a header and no cases"},
        {"# nothing\n\n", "cases: no cases"},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        vt_error err;
        if (vt_sweep_parse_cases(s, bad[k].text, strlen(bad[k].text), "cases", &err) == VT_OK)
            fail_msg("case file %zu accepted", k);
        if (!strstr(err.msg, bad[k].want)) fail_msg("case file %zu: '%s', expected '%s'", k, err.msg, bad[k].want);
        assert_int_equal(vt_sweep_ncases(s), 0);
    }
    /* a quaternion off unit norm */
    {
        vt_data *d = vt_data_create(m);
        double *q = vt_data_q(d);
        int qi = -1;
        for (int i = 0; i < vt_model_nbodies(m) && qi < 0; i++) {
            vt_layout L;
            vt_model_layout(m, i, &L);
            if (L.type == VT_JOINT_SPHERICAL || L.type == VT_JOINT_FREE) qi = L.q_offset + (L.type == VT_JOINT_FREE ? 3 : 0);
        }
        assert_true(qi >= 0);
        q[qi] = 2;
        size_t n = (size_t)snprintf(t1, sizeof t1, "{\"q\": [");
        for (int k = 0; k < nq; k++) n += (size_t)snprintf(t1 + n, sizeof t1 - n, "%s%.17g", k ? ", " : "", q[k]);
        snprintf(t1 + n, sizeof t1 - n, "]}\n");
        vt_error err;
        assert_int_not_equal(vt_sweep_parse_cases(s, t1, strlen(t1), "cases", &err), VT_OK);
        assert_non_null(strstr(err.msg, "cases:1: q["));
        assert_non_null(strstr(err.msg, "quaternion"));
        vt_data_free(d);
    }
    /* the parameter API on its own */
    vt_error err;
    assert_int_equal(vt_builder_set_param(b, "b1.inertia[6]", 1, &err), VT_E_INPUT);
    assert_int_equal(vt_builder_set_param(b, "b1.mass", NAN, &err), VT_E_INPUT);
    assert_int_equal(vt_builder_set_param(b, "b1.mass", -1, &err), VT_E_INPUT);
    double mass;
    vt_builder_get_param(b, "b1.mass", &mass, NULL);
    assert_true(mass > 0); /* kept on a refusal */
    vt_model_free(m);
    vt_sweep_free(s);
    vt_builder_free(b);
}

static char *read_all(const char *path) {
    char *t = slurp(path);
    if (!t) fail_msg("cannot read %s", path);
    return t;
}

/* the output file through the journal: a run stopped after some cases (and one with a torn last
 * line) resumes to the bytes of the uninterrupted run; the journal of other cases is refused */
static void test_stop_and_resume(void **st) {
    (void)st;
    vt_builder *b = scene("tree-free-base-n20");
    vt_model *m = compile_ok(b);
    rng r = {99};
    char *text = random_cases(m, &r, 40, 1, 1);
    vt_model_free(m);
    char ref[256], out[256], jr[300];
    snprintf(ref, sizeof ref, "/tmp/vt_sweep_ref_%d.csv", (int)getpid());
    snprintf(out, sizeof out, "/tmp/vt_sweep_out_%d.csv", (int)getpid());
    snprintf(jr, sizeof jr, "%s.partial", out);
    volatile int stop = 0;
    vt_sweep_options o;
    vt_sweep_options_init(&o, b);
    o.block = 7;
    o.stop = &stop;
    vt_error err;
    vt_sweep *s = vt_sweep_create(b, &o, &err);
    assert_non_null(s);
    assert_int_equal(vt_sweep_parse_cases(s, text, strlen(text), "cases", &err), VT_OK);
    vt_sweep_report rep;
    if (vt_sweep_run_local(s, ref, 0, &rep, &err) != VT_OK) fail_msg("%s", err.msg);
    assert_int_equal((int)rep.run, 40);
    assert_int_equal(access(ref, F_OK), 0);
    char refp[300];
    snprintf(refp, sizeof refp, "%s.partial", ref);
    assert_int_not_equal(access(refp, F_OK), 0); /* the journal is gone once the output is whole */
    char *want = read_all(ref);
    /* stopped before the first block: the journal holds only its tag */
    stop = 15;
    assert_int_equal(vt_sweep_run_local(s, out, 0, &rep, &err), VT_E_IO);
    assert_int_equal(rep.stopped_by, 15);
    assert_non_null(strstr(err.msg, "--resume"));
    assert_int_not_equal(access(out, F_OK), 0);
    stop = 0;
    /* a run that wrote some cases, out of order, and died in the middle of a line */
    assert_int_equal(vt_sweep_output_open(s, out, 1, &err), VT_OK);
    int idx[3] = {17, 3, 30};
    char *lines[3];
    assert_int_equal(vt_sweep_run_cases(s, idx, 3, lines, &err), VT_OK);
    for (int k = 0; k < 3; k++) { assert_int_equal(vt_sweep_output_put(s, idx[k], lines[k], &err), VT_OK); free(lines[k]); }
    vt_sweep_output_abandon(s);
    FILE *f = fopen(jr, "ab");
    fputs("case-9,ok,1.25,3", f); /* torn */
    fclose(f);
    if (vt_sweep_run_local(s, out, 1, &rep, &err) != VT_OK) fail_msg("%s", err.msg);
    assert_int_equal((int)rep.reused, 3);
    assert_int_equal((int)rep.run, 37);
    char *got = read_all(out);
    assert_string_equal(got, want);
    free(got);
    assert_int_not_equal(access(jr, F_OK), 0);
    /* resuming a finished output, or with another case file, is refused */
    assert_int_equal(vt_sweep_run_local(s, out, 1, &rep, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "nothing to resume"));
    stop = 15;
    vt_sweep_run_local(s, out, 0, &rep, &err); /* leaves a journal of these cases */
    stop = 0;
    strstr(text, "\"case-39\"")[6] = '8'; /* another case file: the last id changed */
    assert_int_equal(vt_sweep_parse_cases(s, text, strlen(text), "cases", &err), VT_OK);
    assert_int_equal(vt_sweep_run_local(s, out, 1, &rep, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "is not the journal of this sweep"));
    remove(jr);
    remove(out);
    remove(ref);
    free(want);
    free(text);
    vt_sweep_free(s);
    vt_builder_free(b);
}

/* a stopped --simulate sweep resumes only with the options it ran with: another max_step is another
 * sweep (its journal refused), the same one resumes */
static void test_resume_needs_same_max_step(void **st) {
    (void)st;
    vt_builder *b = scene("loop-chain6-ball");
    vt_model *m = compile_ok(b);
    rng r = {7};
    char *text = random_cases(m, &r, 12, 0, 0);
    vt_model_free(m);
    char out[256], jr[300];
    snprintf(out, sizeof out, "/tmp/vt_sweep_ms_%d.csv", (int)getpid());
    snprintf(jr, sizeof jr, "%s.partial", out);
    volatile int stop = 0;
    vt_sweep *s[3];
    vt_error err;
    for (int k = 0; k < 3; k++) {
        vt_sweep_options o;
        vt_sweep_options_init(&o, b);
        o.simulate = 1;
        o.t_end = 0.02;
        o.sim.method = VT_INT_DOPRI5;
        o.sim.max_step = k == 1 ? 1e-3 : 0;
        o.block = 4;
        o.stop = &stop;
        s[k] = vt_sweep_create(b, &o, &err);
        if (!s[k]) fail_msg("%s", err.msg);
        assert_int_equal(vt_sweep_parse_cases(s[k], text, strlen(text), "cases", &err), VT_OK);
    }
    vt_sweep_report rep;
    stop = 15;
    vt_sweep_run_local(s[0], out, 0, &rep, &err); /* leaves a journal */
    stop = 0;
    assert_int_equal(access(jr, F_OK), 0);
    assert_int_equal(vt_sweep_run_local(s[1], out, 1, &rep, &err), VT_E_INPUT);
    assert_non_null(strstr(err.msg, "is not the journal of this sweep"));
    if (vt_sweep_run_local(s[2], out, 1, &rep, &err) != VT_OK) fail_msg("%s", err.msg);
    assert_int_equal((int)(rep.run + rep.reused), 12);
    remove(jr);
    remove(out);
    for (int k = 0; k < 3; k++) vt_sweep_free(s[k]);
    free(text);
    vt_builder_free(b);
}

/* --simulate cases: the final row of a lone simulation with the same options and stops */
static void test_simulation_cases(void **st) {
    (void)st;
    vt_builder *b = scene("loop-chain6-ball");
    vt_model *m = compile_ok(b);
    rng r = {5};
    char *text = random_cases(m, &r, 6, 0, 0);
    vt_sweep_options o;
    vt_sweep_options_init(&o, b);
    o.simulate = 1;
    o.t_end = 0.05;
    o.sim.method = VT_INT_DOPRI5;
    o.sim.stabilization = 2;
    o.output_dt = 0.01;
    vt_error err;
    vt_sweep *s = vt_sweep_create(b, &o, &err);
    if (!s) fail_msg("%s", err.msg);
    assert_int_equal(vt_sweep_parse_cases(s, text, strlen(text), "cases", &err), VT_OK);
    assert_non_null(strstr(vt_sweep_header(s), ",energy,energy_drift,constraint_error,message\n"));
    char *lines[6];
    run_all(s, lines);
    for (int c = 0; c < 6; c++) {
        /* the state is off the manifold: projection puts it on, dopri5 stops at 0.01, 0.02, ... */
        vt_data *d = vt_data_create(m);
        char *line = case_line(text, c), *state = case_state(line);
        free(line);
        assert_int_equal(vt_state_parse(m, d, state, strlen(state), "case", &err), VT_OK);
        vt_sim *sim = vt_sim_create(m, d, &o.sim, &err);
        assert_non_null(sim);
        for (int k = 1; k <= 5; k++) assert_int_equal(vt_sim_advance(sim, k == 5 ? 0.05 : k * 0.01, &err), VT_OK);
        char head[64];
        snprintf(head, sizeof head, "case-%d,ok,%.17g,%.17g,", c, vt_sim_time(sim), vt_data_q(d)[0]);
        if (strncmp(lines[c], head, strlen(head))) fail_msg("case %d: '%.120s', lone '%s'", c, lines[c], head);
        vt_sim_free(sim);
        vt_data_free(d);
        free(state);
        free(lines[c]);
    }
    vt_sweep_free(s);
    vt_model_free(m);
    free(text);
    vt_builder_free(b);
}

/* the library's own %.17g (src/strbuf.c) writes what snprintf writes, on doubles of every size */
int vt__fmt17g(double x, char *out);
static void test_fmt17g_is_printf(void **st) {
    (void)st;
    rng r = {2024};
    char a[64], b[64];
    long n = 0;
    const double special[] = {1, -1, 0.5, 0.1, 1e-6, 1e-5, 1e-4, 9.9999999999999995e-5, 1e16, 1e17, 9.999999999999999e16,
                              123456789012345678.0, 1e22, 1e38, 1.7e38, 1e-300, 5e-324, 2.2250738585072014e-308, 0.0,
                              -0.0, 1.0 / 3, 2.0 / 3, 100, 1234567, 0.000123, 4503599627370496.5, 9007199254740993.0};
    for (size_t k = 0; k < sizeof special / sizeof special[0]; k++) {
        vt__fmt17g(special[k], a);
        snprintf(b, sizeof b, "%.17g", special[k]);
        if (strcmp(a, b)) fail_msg("%s, printf %s", a, b);
    }
    for (int k = 0; k < 3000000; k++, n++) {
        double x;
        switch (k % 4) {
        case 0: { /* any bit pattern */
            unsigned long long u = (unsigned long long)(rng_uniform(&r) * 4294967296.0) << 32 |
                                   (unsigned long long)(rng_uniform(&r) * 4294967296.0);
            memcpy(&x, &u, sizeof x);
            break;
        }
        case 1: x = rng_range(&r, -1000, 1000); break;                       /* the usual states */
        case 2: x = pow(10, rng_range(&r, -8, 40)) * (rng_uniform(&r) < 0.5 ? -1 : 1); break;
        default: x = floor(rng_range(&r, -1e6, 1e6)) / 64; break;            /* short binary fractions: ties */
        }
        vt__fmt17g(x, a);
        snprintf(b, sizeof b, "%.17g", x);
        if (strcmp(a, b)) fail_msg("%.17g: %s, printf %s", x, a, b);
    }
    print_message("%ld doubles: the same text as printf's %%.17g\n", n);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fmt17g_is_printf),
        cmocka_unit_test(test_cases_equal_lone_evaluations),
        cmocka_unit_test(test_failure_in_place),
        cmocka_unit_test(test_bad_case_files),
        cmocka_unit_test(test_stop_and_resume),
        cmocka_unit_test(test_resume_needs_same_max_step),
        cmocka_unit_test(test_simulation_cases),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
