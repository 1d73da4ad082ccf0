/* vtdyn simulate SCENE: integrate from the scene's state, CSV out (cli.md). */
#include "cli.h"
#include <errno.h>
#include <math.h>
#include <cjson/cJSON.h>
#include <signal.h>
#include <stdio.h>
#include <sys/types.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* SIGINT / SIGTERM: the run stops after the row in progress, the rows so far stay */
static volatile sig_atomic_t stop_signal;
static void on_signal(int sig) { stop_signal = sig; }

/* The checkpoint file: {"vtdyn_checkpoint": 1, "rows": rows written, "csv_bytes": the output's
 * length then (-1: not a file), "energy0": the initial energy, "state": vt_sim_save's numbers}. Written
 * to FILE.tmp and renamed over FILE, so that a run stopped at any moment leaves the last whole one. */
static int write_checkpoint(const char *path, const vt_sim *s, long rows, long bytes, double e0) {
    const int n = vt_sim_state_size(s);
    double *buf = malloc(sizeof(double) * (size_t)n);
    char tmp[1200];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *f = buf ? fopen(tmp, "w") : NULL;
    if (!f) { free(buf); return -1; }
    vt_sim_save(s, buf);
    fprintf(f, "{\"vtdyn_checkpoint\": 1, \"rows\": %ld, \"csv_bytes\": %ld, \"energy0\": %.17g,\n \"state\": ", rows, bytes, e0);
    cli_json_numbers(f, buf, n);
    fputs("}\n", f);
    free(buf);
    int bad = fflush(f) != 0 || ferror(f);
    bad |= fclose(f) != 0;
    if (bad || rename(tmp, path) != 0) { remove(tmp); return -1; }
    return 0;
}

/* --resume: the checkpoint into the sim; rows, bytes and e0 out. 0, or -1 with why */
static int read_checkpoint(const char *path, vt_sim *s, long *rows, long *bytes, double *e0, char *why, size_t len) {
    FILE *f = fopen(path, "rb");
    if (!f) { snprintf(why, len, "%s", strerror(errno)); return -1; }
    char *text = NULL;
    size_t n = 0, cap = 0;
    for (int ch; (ch = fgetc(f)) != EOF && n < (1u << 30);) {
        if (n + 1 >= cap) {
            char *t = realloc(text, cap = cap ? 2 * cap : 4096);
            if (!t) break;
            text = t;
        }
        text[n++] = (char)ch;
    }
    fclose(f);
    if (!text) { snprintf(why, len, "empty"); return -1; }
    text[n] = 0;
    cJSON *j = cJSON_Parse(text);
    free(text);
    const cJSON *tag = cJSON_GetObjectItemCaseSensitive(j, "vtdyn_checkpoint"), *st = cJSON_GetObjectItemCaseSensitive(j, "state");
    const cJSON *r = cJSON_GetObjectItemCaseSensitive(j, "rows"), *b = cJSON_GetObjectItemCaseSensitive(j, "csv_bytes");
    const cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "energy0");
    int ok = cJSON_IsNumber(tag) && tag->valuedouble == 1 && cJSON_IsArray(st) && cJSON_IsNumber(r) && cJSON_IsNumber(b) &&
             cJSON_IsNumber(e) && r->valuedouble >= 1 && r->valuedouble <= 1e9 && b->valuedouble >= -1;
    const int want = vt_sim_state_size(s);
    if (ok && cJSON_GetArraySize(st) != want) {
        snprintf(why, len, "its state has %d numbers, this run's %d", cJSON_GetArraySize(st), want);
        cJSON_Delete(j);
        return -1;
    }
    if (!ok) { snprintf(why, len, "no vtdyn_checkpoint, rows, csv_bytes, energy0 and state"); cJSON_Delete(j); return -1; }
    double *buf = malloc(sizeof(double) * (size_t)want);
    int k = 0;
    for (const cJSON *x = st->child; x && buf; x = x->next, k++) {
        if (!cJSON_IsNumber(x)) { ok = 0; break; }
        buf[k] = x->valuedouble;
    }
    vt_error err;
    if (!buf || !ok || vt_sim_load(s, buf, &err) != VT_OK) {
        snprintf(why, len, "%s", buf && ok ? err.msg : "a state entry is not a number");
        free(buf);
        cJSON_Delete(j);
        return -1;
    }
    *rows = (long)r->valuedouble;
    *bytes = (long)b->valuedouble;
    *e0 = e->valuedouble;
    free(buf);
    cJSON_Delete(j);
    return 0;
}

/* a CSV header field, quoted where the name holds a comma, a quote or a line break */
static void csv_name(FILE *f, const char *name, const char *what, int k, int indexed) {
    const int quote = strpbrk(name, ",\"\n\r") != NULL;
    fputc(',', f);
    if (quote) fputc('"', f);
    for (const char *p = name; *p; p++) {
        if (*p == '"') fputc('"', f);
        fputc(*p, f);
    }
    if (indexed) fprintf(f, ".%s[%d]", what, k);
    else fprintf(f, ".%s", what);
    if (quote) fputc('"', f);
}

/* the header's coordinate columns: q0.. v0.., or named by joint (and body, for modal coordinates) */
static void header_coords(FILE *f, const vt_model *m, int named, int velocity) {
    const int n = vt_model_nbodies(m);
    if (!named) {
        const int c = velocity ? vt_model_nv(m) : vt_model_nq(m);
        for (int k = 0; k < c; k++) fprintf(f, ",%s%d", velocity ? "v" : "q", k);
        return;
    }
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        const int nj = velocity ? L.nv : L.nq;
        for (int k = 0; k < nj; k++) csv_name(f, L.joint, velocity ? "v" : "q", k, nj > 1);
        for (int k = 0; k < L.nm; k++) csv_name(f, L.body, velocity ? "etad" : "eta", k, 1);
    }
}

int cmd_simulate(int argc, char **argv) {
    cli_common c = {.cmd = CMD_SIMULATE};
    const char *out = NULL, *bodies = NULL, *ckpt = NULL, *resume = NULL, *state = NULL;
    double ck_every = 100;
    int progress = -1, named = 0;
    cli_sim_args sa;
    cli_sim_args_init(&sa);
    cli_args a = {CMD_SIMULATE, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        const char *opt = argv[a.i - 1], *v = a.value;
        const int taken = cli_sim_arg(CMD_SIMULATE, &sa, id, opt, v);
        if (taken < 0) return EXIT_USAGE;
        if (taken) continue;
        if (id == OPT_OUTPUT) out = v;
        else if (id == OPT_PROGRESS) progress = 1;
        else if (id == OPT_QUIET) progress = 0;
        else if (id == OPT_NAMES) named = 1;
        else if (id == OPT_BODIES) bodies = v;
        else if (id == OPT_CHECKPOINT) ckpt = v;
        else if (id == OPT_RESUME) resume = v;
        else if (id == OPT_STATE) state = v;
        else if (id == OPT_CHECKPOINT_EVERY) {
            if (cli_positive_arg(CMD_SIMULATE, opt, v, &ck_every)) return EXIT_USAGE;
            if (ck_every != floor(ck_every) || ck_every > 1e9) {
                fprintf(stderr, "vtdyn simulate: --checkpoint-every: expected a whole number of rows in 1..1e9, got '%s'\n", v);
                return EXIT_USAGE;
            }
        }
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    int rc = cli_load_model(&c, &m);
    if (rc) return rc;
    vt_sim_options o;
    if (cli_sim_apply(CMD_SIMULATE, &sa, &c, &o)) { vt_model_free(m); return EXIT_USAGE; }
    const double output_dt = sa.output_dt;
    /* --bodies: the names, checked before anything is written */
    const int nbodies = vt_model_nbodies(m);
    int *track = malloc(sizeof(int) * (size_t)(nbodies + 1)), ntrack = 0;
    for (const char *p = bodies; p && *p && track;) {
        const char *q = strchr(p, ',');
        const size_t len = q ? (size_t)(q - p) : strlen(p);
        char name[1100];
        snprintf(name, sizeof name, "%.*s", (int)(len < 1024 ? len : 1024), p);
        const int b = vt_model_body_index(m, name);
        if (b < 0 || ntrack >= nbodies) { /* (a list longer than the bodies repeats one) */
            fprintf(stderr, "vtdyn simulate: --bodies: no body '%s' in the scene\n", name);
            free(track);
            vt_model_free(m);
            return EXIT_USAGE;
        }
        track[ntrack++] = b;
        p = q ? q + 1 : p + len;
    }
    const int fixed_step = o.method != VT_INT_DOPRI5 && o.method != VT_INT_BDF;
    /* output rows counted before anything is written: a count past what a long holds (--dt 1e-300,
     * --t-end 1e308) is refused rather than converted */
    double h_out;
    const double rows = vt_sim_output_grid(&o, c.t_end, output_dt, &c.output_every, &h_out),
                 steps = fixed_step ? c.t_end / o.dt : 0;
    if (!(rows <= 1e9) || !(steps <= 1e15)) {
        fprintf(stderr, "vtdyn simulate: --t-end %g with --dt %g and output every %d step%s: %.3g rows and %.3g steps "
                "(at most 1e9 rows and 1e15 steps)\n", c.t_end, o.dt, c.output_every, c.output_every == 1 ? "" : "s", rows, steps);
        free(track);
        vt_model_free(m);
        return EXIT_USAGE;
    }
    /* --state: checked before the output is touched */
    vt_data *d = vt_data_create(m);
    if (state && (rc = cli_apply_state(m, d, state)) != 0) {
        free(track);
        vt_data_free(d);
        vt_model_free(m);
        return rc;
    }
    /* resuming into -o FILE: the file is kept and cut back to the checkpoint's rows below */
    FILE *f = out ? fopen(out, resume ? "r+" : "w") : stdout;
    if (!f && out && resume) f = fopen(out, "w");
    if (!f) { fprintf(stderr, "vtdyn simulate: %s: cannot write (%s)\n", out, strerror(errno)); free(track); vt_data_free(d); vt_model_free(m); return EXIT_USAGE; }
    vt_data_set_threads(d, c.threads ? c.threads : vt_model_default_threads(m));
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) { fprintf(stderr, "vtdyn simulate: %s\n", err.msg); free(track); vt_data_free(d); vt_model_free(m); if (out) fclose(f); return EXIT_USAGE; }
    int nq = vt_model_nq(m), nv = vt_model_nv(m), nr = vt_model_loop_rows(m);
    if (o.stabilization == 2 && nr) {
        double dq, dv;
        vt_sim_initial_correction(s, &dq, &dv);
        fprintf(stderr, "simulate: initial state projected onto the constraints (max |dq| %.3g, max |dv| %.3g)\n", dq, dv);
    }
    double *phi = malloc(sizeof(double) * (size_t)(nr + 1));
    long first = 0, ck_bytes = -1;
    double e0_saved = 0;
    if (resume) {
        char why[600];
        if (read_checkpoint(resume, s, &first, &ck_bytes, &e0_saved, why, sizeof why) != 0) {
            fprintf(stderr, "vtdyn simulate: --resume %s: not a checkpoint of this run (%s)\n", resume, why);
            free(phi); free(track); vt_sim_free(s); vt_data_free(d); vt_model_free(m);
            if (out) fclose(f);
            return EXIT_USAGE;
        }
        if (out && ck_bytes >= 0 && ftruncate(fileno(f), (off_t)ck_bytes) == 0) fseek(f, 0, SEEK_END);
    }
    if (!resume) fprintf(f, "t");
    if (!resume) {
        header_coords(f, m, named, 0);
        header_coords(f, m, named, 1);
        fprintf(f, ",energy,energy_drift,constraint_error");
        for (int b = 0; b < ntrack; b++) {
            const char *name = vt_model_body_name(m, track[b]);
            csv_name(f, name, "x", 0, 0);
            csv_name(f, name, "y", 0, 0);
            csv_name(f, name, "z", 0, 0);
        }
        fprintf(f, "\n");
    }
    stop_signal = 0;
    void (*old_int)(int) = signal(SIGINT, on_signal), (*old_term)(int) = signal(SIGTERM, on_signal);
    double ke, pe;
    vt_energy(m, d, &ke, &pe);
    const double e0 = resume ? e0_saved : ke + pe, scale = fmax(1, fabs(e0));
    long nout = (long)rows;
    double drift = 0;
    if (progress < 0) progress = isatty(2);
    double wall0 = cli_now();
    int status = -1; /* an exit status where the run stops early; -1: it ran to t_end */
    for (long i = first; i <= nout && status < 0; i++) {
        double t = i == nout ? c.t_end : i * h_out;
        if (i > 0 && vt_sim_advance(s, t, &err) != VT_OK) {
            if (progress) fprintf(stderr, "\n");
            fprintf(stderr, "vtdyn simulate: %s: %s\n", c.scene, err.msg);
            status = EXIT_COMPUTE;
            break;
        }
        vt_energy(m, d, &ke, &pe);
        double cerr = 0;
        if (nr) {
            vt_loop_rates(m, d, phi, NULL);
            for (int k = 0; k < nr; k++) cerr = fmax(cerr, fabs(phi[k]));
        }
        drift = (ke + pe - e0 - vt_sim_work(s)) / scale;
        fprintf(f, "%.17g", vt_sim_time(s));
        for (int k = 0; k < nq; k++) fprintf(f, ",%.17g", vt_data_q(d)[k]);
        for (int k = 0; k < nv; k++) fprintf(f, ",%.17g", vt_data_v(d)[k]);
        fprintf(f, ",%.17g,%.17g,%.17g", ke + pe, drift, cerr);
        if (ntrack) {
            const double *x = vt_data_xpos(d);
            for (int b = 0; b < ntrack; b++) fprintf(f, ",%.17g,%.17g,%.17g", x[3 * track[b]], x[3 * track[b] + 1], x[3 * track[b] + 2]);
        }
        fputc('\n', f);
        if (ckpt && (i + 1) % (long)ck_every == 0 && i < nout) { /* the rows so far, then the state after them */
            fflush(f);
            const long bytes = out ? ftell(f) : -1;
            if (write_checkpoint(ckpt, s, i + 1, bytes, e0) != 0) {
                fprintf(stderr, "vtdyn simulate: --checkpoint %s: cannot write (%s)\n", ckpt, strerror(errno));
                status = EXIT_COMPUTE;
                break;
            }
        }
        if (stop_signal && i < nout) { /* the rows so far are the run's; the status says how it ended */
            if (progress) fprintf(stderr, "\n");
            fflush(f);
            fprintf(stderr, "vtdyn simulate: %s: stopped by signal %d at t = %.9g after %ld rows (the rows so far are written)\n",
                    c.scene, (int)stop_signal, vt_sim_time(s), i + 1);
            status = 128 + (int)stop_signal;
            break;
        }
        if (progress && (i % 64 == 0 || i == nout)) {
            int w = (int)(40.0 * (double)i / (double)(nout ? nout : 1));
            fprintf(stderr, "\r[%-40.*s] t = %.4g / %.4g", w, "========================================", vt_sim_time(s), c.t_end);
        }
    }
    if (status < 0) {
        if (progress) fprintf(stderr, "\n");
        const double wall = cli_now() - wall0, evals = (double)vt_sim_evaluations(s);
        fprintf(stderr, "simulate: %ld steps, %ld evaluations, %.3f s wall, %.0f ns of it per body per evaluation, final "
                "relative drift %.3g\n", vt_sim_steps(s), vt_sim_evaluations(s), wall, evals > 0 ? 1e9 * wall / evals / nbodies : 0,
                drift);
        long ni, nf, li;
        int ls;
        vt_sim_newton_stats(s, &ni, &nf, &li, &ls);
        if (ls)
            fprintf(stderr, "simulate: implicit, %s Newton solves: %ld iterations, %ld convergence failures, %ld linear iterations\n",
                    ls == VT_LS_GMRES ? "gmres" : "dense", ni, nf, li);
    }
    signal(SIGINT, old_int);
    signal(SIGTERM, old_term);
    free(phi);
    free(track);
    vt_sim_free(s);
    vt_data_free(d);
    vt_model_free(m);
    if (status >= 0) { /* stopped early: the rows so far are in f, the message said why */
        if (out) fclose(f);
        return status;
    }
    int bad = fflush(f) != 0 || ferror(f);
    if (out && fclose(f) != 0) bad = 1;
    if (bad) { fprintf(stderr, "vtdyn simulate: cannot write the output\n"); return EXIT_COMPUTE; }
    return 0;
}
