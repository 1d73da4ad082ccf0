/* Ensembles (docs/sweep.md): the cases of one scene run in blocks, each case serially by one
 * thread, so that a case's output line is the same bytes whatever the deal of cases to processes
 * and threads; the output goes through a journal (completed lines in any order, flushed per block)
 * and is written whole, in case order, at the end. The MPI driver (mpi/sweep_mpi.c) uses the same
 * calls. */
#include "sweep_t.h"
#include <errno.h>
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

struct vt_sweep {
    vt_builder *b;
    vt_sweep_options o;
    vt_model *m;
    vt_cases cases;
    char *header;
    unsigned long long fp_scene, fp_cases, fp_options;
    int ncols;                  /* number cells of a line (between the status and the message) */
    vt_data **pool;             /* base-model datas for a block's forward evaluations */
    int npool;
    /* the output */
    char *out_path;             /* NULL: stdout, in case order */
    FILE *journal;
    long *joff;                 /* case -> its line's offset in the journal, -1: not there */
    int *jlen;
    char **held;                /* stdout: lines waiting for the ones before them */
    int next_out;               /* stdout: the next case to write */
    long ndone, nfailed;
};

void vt_sweep_options_init(vt_sweep_options *o, const vt_builder *b) {
    memset(o, 0, sizeof *o);
    vt_sim_options_init(&o->sim);
    o->t_end = 1;
    o->output_every = 1;
    if (b) vt_builder_sim_options(b, &o->sim, &o->t_end, &o->output_every);
}

static void put_name(vt_strbuf *sb, const char *s) { /* a CSV field, quoted where it must be */
    if (!strpbrk(s, ",\"\r\n")) { vt__sput(sb, "%s", s); return; }
    vt__sput(sb, "\"");
    for (const char *p = s; *p; p++) {
        if (*p == '"') vt__sput(sb, "\"\"");
        else vt__sput(sb, "%c", *p);
    }
    vt__sput(sb, "\"");
}

vt_sweep *vt_sweep_create(vt_builder *b, const vt_sweep_options *o, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!b || !o) { vt__fail(err, VT_E_INPUT, "vt_sweep_create: NULL %s", b ? "options" : "builder"); return NULL; }
    if (o->simulate && !(o->t_end > 0 && isfinite(o->t_end))) {
        vt__fail(err, VT_E_INPUT, "vt_sweep_create: t_end %g (a simulation needs t_end > 0)", o->t_end);
        return NULL;
    }
    vt_sweep *s = calloc(1, sizeof *s);
    if (!s) { vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    s->b = b;
    s->o = *o;
    if (s->o.output_every < 1) s->o.output_every = 1;
    s->m = vt_compile(b, err);
    if (!s->m) { free(s); return NULL; }
    if (s->o.simulate) { /* the integrator's own checks, before any case */
        vt_data *d = vt_data_create(s->m);
        vt_sim *sim = d ? vt_sim_create(s->m, d, &s->o.sim, err) : NULL;
        const int ok = sim != NULL;
        if (!d) vt__fail(err, VT_E_NOMEM, "out of memory");
        vt_sim_free(sim);
        vt_data_free(d);
        if (!ok) { vt_model_free(s->m); free(s); return NULL; }
    }
    char *json = vt_builder_to_json(b);
    if (!json) { vt_model_free(s->m); free(s); vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    s->fp_scene = vt__hash_bytes(VT_FNV_OFFSET, json, strlen(json));
    free(json);
    char ob[512];
    const int nob = snprintf(ob, sizeof ob, "%d %d %.17g %.17g %.17g %d %.17g %.17g %.17g %.17g %d %d", s->o.simulate,
                             (int)s->o.sim.method, s->o.sim.dt, s->o.sim.rtol, s->o.sim.atol, s->o.sim.stabilization,
                             s->o.sim.alpha, s->o.sim.beta, s->o.t_end, s->o.output_dt, s->o.output_every,
                             s->o.sim.linear_solver);
    /* max_step only where set: journals written before it keep their fingerprint (twelve numbers
     * above and this one fill at most 350 of the 512 bytes) */
    const int nms =
        s->o.sim.max_step > 0 ? snprintf(ob + nob, sizeof ob - (size_t)nob, " max_step %.17g", s->o.sim.max_step) : 0;
    s->fp_options = vt__hash_bytes(VT_FNV_OFFSET, ob, (size_t)(nob + nms));
    /* the header */
    const int nq = s->m->nq, nv = s->m->nv;
    vt_strbuf sb = {0};
    vt__sput(&sb, "id,status");
    if (!s->o.simulate) {
        for (int k = 0; k < nv; k++) vt__sput(&sb, ",qdd%d", k);
        s->ncols = nv;
    } else {
        vt__sput(&sb, ",t");
        for (int k = 0; k < nq; k++) vt__sput(&sb, ",q%d", k);
        for (int k = 0; k < nv; k++) vt__sput(&sb, ",v%d", k);
        vt__sput(&sb, ",energy,energy_drift,constraint_error");
        s->ncols = 1 + nq + nv + 3;
    }
    vt__sput(&sb, ",message\n");
    if (sb.oom) { free(sb.s); vt_model_free(s->m); free(s); vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    s->header = sb.s;
    return s;
}

static void output_close(vt_sweep *s) {
    if (s->journal) fclose(s->journal);
    s->journal = NULL;
    for (int i = 0; s->held && i < s->cases.n; i++) free(s->held[i]);
    free(s->held);
    free(s->joff);
    free(s->jlen);
    free(s->out_path);
    s->held = NULL;
    s->joff = NULL;
    s->jlen = NULL;
    s->out_path = NULL;
}

void vt_sweep_free(vt_sweep *s) {
    if (!s) return;
    output_close(s);
    for (int i = 0; i < s->npool; i++) vt_data_free(s->pool[i]);
    free(s->pool);
    vt__cases_free(&s->cases);
    free(s->header);
    vt_model_free(s->m);
    free(s);
}

vt_status vt_sweep_parse_cases(vt_sweep *s, const char *text, size_t len, const char *source, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s || !text) return vt__fail(err, VT_E_INPUT, "vt_sweep_parse_cases: NULL %s", s ? "text" : "sweep");
    output_close(s);
    vt__cases_free(&s->cases);
    if (vt__cases_parse(&s->cases, s->m, s->b, text, len, source, err) != VT_OK) return err->code;
    s->fp_cases = vt__hash_bytes(VT_FNV_OFFSET, text, len);
    return VT_OK;
}

vt_status vt_sweep_load_cases(vt_sweep *s, const char *path, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s || !path) return vt__fail(err, VT_E_INPUT, "vt_sweep_load_cases: NULL %s", s ? "path" : "sweep");
    size_t len = 0;
    char *text = vt__read_file(path, &len, err);
    if (!text) return err->code;
    vt_status st = vt_sweep_parse_cases(s, text, len, path, err);
    free(text);
    return st;
}

int vt_sweep_stopped(const vt_sweep *s) { return s && s->o.stop ? *s->o.stop : 0; }
int vt_sweep_ncases(const vt_sweep *s) { return s ? s->cases.n : 0; }
const char *vt_sweep_case_id(const vt_sweep *s, int i) { return s && i >= 0 && i < s->cases.n ? s->cases.id[i] : NULL; }
const char *vt_sweep_header(const vt_sweep *s) { return s ? s->header : NULL; }

/* ---- running cases ------------------------------------------------------------------------ */
static char *line_ok(const vt_sweep *s, int i, const double *x) {
    /* sized once: a %.17g number is at most 24 bytes, the id at most twice its length quoted */
    const size_t cap = 2 * strlen(s->cases.id[i]) + 48 + 25 * (size_t)s->ncols;
    char *line = malloc(cap);
    if (!line) return NULL;
    size_t n;
    if (!strpbrk(s->cases.id[i], ",\"\r\n")) n = (size_t)snprintf(line, cap, "%s,ok", s->cases.id[i]);
    else {
        vt_strbuf sb = {0};
        put_name(&sb, s->cases.id[i]);
        n = sb.oom ? 0 : (size_t)snprintf(line, cap, "%s,ok", sb.s);
        free(sb.s);
        if (!n) { free(line); return NULL; }
    }
    for (int k = 0; k < s->ncols; k++) { /* (the library's %.17g, three times printf's speed) */
        line[n++] = ',';
        n += (size_t)vt__fmt17g(x[k], line + n);
    }
    snprintf(line + n, cap - n, ",\n");
    return line;
}

static char *line_error(const vt_sweep *s, int i, const char *msg) {
    vt_strbuf sb = {0};
    put_name(&sb, s->cases.id[i]);
    vt__sput(&sb, ",error");
    for (int k = 0; k < s->ncols; k++) vt__sput(&sb, ",");
    vt__sput(&sb, ",");
    char clean[sizeof(((vt_error *)0)->msg)];
    snprintf(clean, sizeof clean, "%s", msg);
    for (char *p = clean; *p; p++)
        if (*p == '\n' || *p == '\r') *p = ' ';
    put_name(&sb, clean[0] ? clean : "failed");
    vt__sput(&sb, "\n");
    if (sb.oom) { free(sb.s); return NULL; }
    return sb.s;
}

static void set_state(const vt_sweep *s, int i, const vt_model *m, vt_data *d) {
    const vt_cases *c = &s->cases;
    const long *off = c->off + 3 * (size_t)i;
    /* each vector once: the case's, or the scene's (what vt_data_reset would put) */
    memcpy(vt_data_q(d), off[0] >= 0 ? c->pool + off[0] : m->q0, sizeof(double) * (size_t)c->nq);
    memcpy(vt_data_v(d), off[1] >= 0 ? c->pool + off[1] : m->v0, sizeof(double) * (size_t)c->nv);
    memcpy(vt_data_tau(d), off[2] >= 0 ? c->pool + off[2] : m->tau0, sizeof(double) * (size_t)c->nv);
}

/* one simulation, stopping on the grid of `vtdyn simulate` (vt_sim_output_grid), so that adaptive
 * methods take the same steps and the final row is that run's last */
static char *run_simulation(const vt_sweep *s, int i, const vt_model *m, vt_data *given, double *row) {
    vt_error err;
    vt_data *own = given ? NULL : vt_data_create(m), *d = given ? given : own;
    if (!d) return line_error(s, i, "out of memory");
    vt_data_set_threads(d, 1);
    set_state(s, i, m, d);
    vt_sim_options o = s->o.sim;
    vt_sim *sim = vt_sim_create(m, d, &o, &err);
    if (!sim) { vt_data_free(own); return line_error(s, i, err.msg); }
    const int fixed = o.method != VT_INT_DOPRI5 && o.method != VT_INT_BDF;
    int every = s->o.output_every;
    double h_out;
    const double rows = vt_sim_output_grid(&o, s->o.t_end, s->o.output_dt, &every, &h_out);
    char *line = NULL;
    if (!(rows <= 1e9) || !(fixed ? s->o.t_end / o.dt <= 1e15 : 1)) {
        line = line_error(s, i, "too many steps (at most 1e9 rows and 1e15 steps, as vtdyn simulate)");
    } else {
        double ke, pe;
        vt_energy(m, d, &ke, &pe);
        const double e0 = ke + pe, scale = fmax(1, fabs(e0));
        const long nout = (long)rows;
        vt_status st = VT_OK;
        for (long k = 1; k <= nout && st == VT_OK; k++) st = vt_sim_advance(sim, k == nout ? s->o.t_end : k * h_out, &err);
        if (st != VT_OK) line = line_error(s, i, err.msg);
        else {
            const int nq = m->nq, nv = m->nv, nr = vt_model_loop_rows(m);
            vt_energy(m, d, &ke, &pe);
            double cerr = 0;
            if (nr) {
                double *phi = malloc(sizeof(double) * (size_t)nr);
                if (phi) {
                    vt_loop_rates(m, d, phi, NULL);
                    for (int k = 0; k < nr; k++) cerr = fmax(cerr, fabs(phi[k]));
                }
                free(phi);
            }
            row[0] = vt_sim_time(sim);
            memcpy(row + 1, vt_data_q(d), sizeof(double) * (size_t)nq);
            memcpy(row + 1 + nq, vt_data_v(d), sizeof(double) * (size_t)nv);
            row[1 + nq + nv] = ke + pe;
            row[2 + nq + nv] = (ke + pe - e0 - vt_sim_work(sim)) / scale;
            row[3 + nq + nv] = cerr;
            line = line_ok(s, i, row);
        }
    }
    vt_sim_free(sim);
    vt_data_free(own);
    return line;
}

static char *run_forward(const vt_sweep *s, int i, const vt_model *m, vt_data *d) {
    vt_error err;
    vt_data *own = d ? NULL : vt_data_create(m);
    if (!d && !own) return line_error(s, i, "out of memory");
    if (own) {
        d = own;
        vt_data_set_threads(d, 1);
        set_state(s, i, m, d);
    }
    char *line = vt_forward(m, d, &err) == VT_OK ? line_ok(s, i, vt_data_qdd(d)) : line_error(s, i, err.msg);
    vt_data_free(own);
    return line;
}

/* datas of the scene's model held for a block: at least one per thread, and for forward batches as
 * many as fit in about 16 MB (a data is about 3 KB per body), so that a large model does not make a
 * block allocate and zero a data per case */
static int pool_size(const vt_sweep *s, int threads, int count) {
    const long per = 3072L * (vt_model_nbodies(s->m) + 1), fit = (16L << 20) / per;
    long n = fit < count ? fit : count;
    return (int)(n > threads ? n : threads);
}

vt_status vt_sweep_run_cases(vt_sweep *s, const int *idx, int count, char **lines, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s || (count > 0 && (!idx || !lines))) return vt__fail(err, VT_E_INPUT, "vt_sweep_run_cases: NULL argument");
    for (int k = 0; k < count; k++) {
        lines[k] = NULL;
        if (idx[k] < 0 || idx[k] >= s->cases.n) return vt__fail(err, VT_E_INPUT, "vt_sweep_run_cases: no case %d", idx[k]);
    }
    if (count <= 0) return VT_OK;
    const int threads = s->o.threads > 0 ? s->o.threads : vt_model_default_threads(s->m);
    /* the cases that set parameters get a model of their own, compiled here, one after another (they
     * change the builder); a model that does not compile is that case's error */
    vt_model **own = calloc((size_t)count, sizeof *own);
    char **why = calloc((size_t)count, sizeof *why);
    int *fwd = malloc(sizeof(int) * (size_t)count), nfwd = 0;
    if (!own || !why || !fwd) { free(own); free(why); free(fwd); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    const vt_cases *c = &s->cases;
    for (int k = 0; k < count; k++) {
        const int i = idx[k], p0 = c->pbegin[i], p1 = c->pbegin[i + 1];
        if (p0 == p1) { if (!s->o.simulate) fwd[nfwd++] = k; continue; }
        double old[64], *o = p1 - p0 <= 64 ? old : malloc(sizeof(double) * (size_t)(p1 - p0));
        if (!o) { why[k] = vt__strdup("out of memory"); continue; }
        for (int j = p0; j < p1; j++) {
            o[j - p0] = vt__param_get(s->b, &c->param[c->pwhich[j]]);
            vt__param_set_raw(s->b, &c->param[c->pwhich[j]], c->pvalue[j]);
        }
        vt_error e;
        own[k] = vt_compile(s->b, &e);
        for (int j = p1 - 1; j >= p0; j--) vt__param_set_raw(s->b, &c->param[c->pwhich[j]], o[j - p0]);
        if (o != old) free(o);
        if (!own[k]) why[k] = vt__strdup(e.msg);
    }
    vt_status ret = VT_OK;
    const int npool = pool_size(s, threads, nfwd);
    if (npool > s->npool) {
        vt_data **p = realloc(s->pool, sizeof(vt_data *) * (size_t)npool);
        if (p) {
            s->pool = p;
            while (s->npool < npool && (p[s->npool] = vt_data_create(s->m))) vt_data_set_threads(p[s->npool++], 1);
        }
    }
    vt_status *status = malloc(sizeof(vt_status) * (size_t)npool);
    double *rows = malloc(sizeof(double) * (size_t)threads * (size_t)(s->ncols + 1));
    if (npool > s->npool || !status || !rows) ret = vt__fail(err, VT_E_NOMEM, "out of memory");
    /* forward evaluations of the scene's own model: batch calls over chunks of the pool
     * (vt_forward_batch: parallel across cases, each serial, each equal to a lone vt_forward) */
    for (int c0 = 0; c0 < nfwd && ret == VT_OK; c0 += npool) {
        const int cn = nfwd - c0 < npool ? nfwd - c0 : npool;
        for (int j = 0; j < cn; j++) set_state(s, idx[fwd[c0 + j]], s->m, s->pool[j]);
        vt_forward_batch(s->m, s->pool, cn, threads, status, NULL);
#pragma omp parallel for schedule(static) num_threads(threads) if (cn > 1)
        for (int j = 0; j < cn; j++) { /* a failure's message: the same call again (deterministic) */
            const int k = fwd[c0 + j];
            lines[k] = status[j] == VT_OK ? line_ok(s, idx[k], vt_data_qdd(s->pool[j])) : run_forward(s, idx[k], s->m, s->pool[j]);
        }
    }
    /* the rest, one case per thread at a time: simulations (on the thread's data of the pool where
     * the case has the scene's model), cases with a model of their own, refusals */
    if (ret == VT_OK) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (count > 1)
        for (int k = 0; k < count; k++) {
            if (lines[k]) continue;
            const int i = idx[k], t = omp_get_thread_num();
            double *row = rows + (size_t)t * (size_t)(s->ncols + 1);
            if (why[k]) lines[k] = line_error(s, i, why[k]);
            else if (s->o.simulate) lines[k] = run_simulation(s, i, own[k] ? own[k] : s->m, own[k] ? NULL : s->pool[t], row);
            else lines[k] = run_forward(s, i, own[k], NULL);
        }
        for (int k = 0; k < count && ret == VT_OK; k++)
            if (!lines[k]) ret = vt__fail(err, VT_E_NOMEM, "out of memory");
    }
    if (ret != VT_OK)
        for (int k = 0; k < count; k++) { free(lines[k]); lines[k] = NULL; }
    for (int k = 0; k < count; k++) { vt_model_free(own[k]); free(why[k]); }
    free(own);
    free(why);
    free(fwd);
    free(status);
    free(rows);
    return ret;
}

/* ---- the output ----------------------------------------------------------------------------
 * The journal, out_path.partial: the header, then completed lines in the order they came; beside
 * it out_path.partial.id, one line that fingerprints the scene, the cases and the options. When the
 * lines came in case order (one process, or rank 0 keeping blocks in order), the journal is the
 * output and is renamed to it; otherwise the output is copied from it in case order. */
static void journal_tag(const vt_sweep *s, char *buf, size_t n) {
    snprintf(buf, n, "#vtdyn-sweep-journal 1 %016llx %016llx %016llx %d\n", s->fp_scene, s->fp_cases, s->fp_options,
             s->cases.n);
}

/* the id at the start of a line (CSV-unquoted) into buf; the length of the field, or -1 */
static long line_id(const char *line, size_t len, char *buf, size_t n) {
    size_t i = 0, o = 0;
    if (len && line[0] == '"') {
        for (i = 1; i < len; i++) {
            if (line[i] == '"') {
                if (i + 1 < len && line[i + 1] == '"') { if (o + 1 < n) buf[o++] = '"'; i++; continue; }
                i++;
                break;
            }
            if (o + 1 < n) buf[o++] = line[i];
        }
    } else {
        while (i < len && line[i] != ',') { if (o + 1 < n) buf[o++] = line[i]; i++; }
    }
    buf[o] = 0;
    return i < len && line[i] == ',' ? (long)i : -1;
}

static int line_failed(const char *line, size_t len) {
    char id[300];
    const long e = line_id(line, len, id, sizeof id);
    return e >= 0 && (size_t)e + 7 <= len && !strncmp(line + e, ",error,", 7);
}

/* resume: the journal's lines indexed; a torn last line (a run killed in the middle of a write) is cut off */
static vt_status journal_read(vt_sweep *s, const char *jpath, const char *idpath, vt_error *err) {
    size_t len = 0;
    vt_error e;
    char tag[200];
    journal_tag(s, tag, sizeof tag);
    char *id = vt__read_file(idpath, &len, &e);
    const int same = id && len == strlen(tag) && memcmp(id, tag, len) == 0;
    free(id);
    if (!same)
        return vt__fail(err, VT_E_INPUT, "--resume: %s is not the journal of this sweep (%s)", jpath,
                        id ? "another scene, case file or options" : "its .id file cannot be read");
    char *text = vt__read_file(jpath, &len, &e);
    if (!text) return vt__fail(err, VT_E_IO, "--resume: %s: cannot read the journal of the earlier run (%s)", jpath, e.msg);
    const size_t tl = strlen(s->header);
    if (len < tl || memcmp(text, s->header, tl) != 0) {
        free(text);
        return vt__fail(err, VT_E_INPUT, "--resume: %s is not the journal of this sweep (another header)", jpath);
    }
    size_t good = tl;
    for (size_t i = tl; i < len;) {
        const char *nl = memchr(text + i, '\n', len - i);
        if (!nl) break; /* torn */
        const size_t ll = (size_t)(nl - (text + i)) + 1;
        char id[300];
        const int c = line_id(text + i, ll, id, sizeof id) >= 0 ? vt__cases_find(&s->cases, id) : -1;
        if (c < 0) {
            free(text);
            return vt__fail(err, VT_E_INPUT, "--resume: %s: byte %zu: a line of no case of this sweep", jpath, i);
        }
        if (s->joff[c] < 0) {
            s->joff[c] = (long)i;
            s->jlen[c] = (int)ll;
            s->ndone++;
            s->nfailed += line_failed(text + i, ll);
        }
        i += ll;
        good = i;
    }
    free(text);
    if (truncate(jpath, (off_t)good) != 0)
        return vt__fail(err, VT_E_IO, "--resume: %s: cannot cut off its torn last line (%s)", jpath, strerror(errno));
    return VT_OK;
}

vt_status vt_sweep_output_open(vt_sweep *s, const char *out_path, int resume, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s) return vt__fail(err, VT_E_INPUT, "vt_sweep_output_open: NULL sweep");
    output_close(s);
    s->ndone = s->nfailed = 0;
    s->next_out = 0;
    const int n = s->cases.n;
    s->joff = malloc(sizeof(long) * (size_t)(n + 1));
    s->jlen = malloc(sizeof(int) * (size_t)(n + 1));
    if (!s->joff || !s->jlen) { output_close(s); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    for (int i = 0; i < n; i++) s->joff[i] = -1;
    if (!out_path) {
        if (resume) { output_close(s); return vt__fail(err, VT_E_INPUT, "--resume needs the output file (-o OUT)"); }
        s->held = calloc((size_t)(n + 1), sizeof(char *));
        if (!s->held) { output_close(s); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
        if (fputs(s->header, stdout) == EOF) { output_close(s); return vt__fail(err, VT_E_IO, "cannot write the output"); }
        return VT_OK;
    }
    s->out_path = vt__strdup(out_path);
    char *jpath = s->out_path ? malloc(strlen(out_path) + 16) : NULL, *idpath = jpath ? malloc(strlen(out_path) + 16) : NULL;
    if (!idpath) { free(jpath); output_close(s); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    sprintf(jpath, "%s.partial", out_path);
    sprintf(idpath, "%s.partial.id", out_path);
    vt_status st = VT_OK;
    if (resume) {
        struct stat sb;
        if (stat(jpath, &sb) != 0 && stat(out_path, &sb) == 0)
            st = vt__fail(err, VT_E_INPUT, "--resume: %s is complete (no %s): nothing to resume", out_path, jpath);
        else st = journal_read(s, jpath, idpath, err);
    } else { /* the fingerprint first: a journal without its .id is never resumed */
        char tag[200];
        journal_tag(s, tag, sizeof tag);
        FILE *f = fopen(idpath, "wb");
        int bad = !f || fputs(tag, f) == EOF;
        if (f && fclose(f) != 0) bad = 1;
        if (bad) st = vt__fail(err, VT_E_IO, "%s: cannot write (%s)", idpath, strerror(errno));
    }
    if (st == VT_OK) {
        s->journal = fopen(jpath, resume ? "ab" : "wb");
        if (!s->journal) st = vt__fail(err, VT_E_IO, "%s: cannot write (%s)", jpath, strerror(errno));
    }
    if (st == VT_OK && !resume && (fputs(s->header, s->journal) == EOF || fflush(s->journal) != 0))
        st = vt__fail(err, VT_E_IO, "%s: cannot write (%s)", jpath, strerror(errno));
    free(jpath);
    free(idpath);
    if (st != VT_OK) output_close(s);
    return st;
}

int vt_sweep_output_has(const vt_sweep *s, int i) { return s && s->joff && i >= 0 && i < s->cases.n && s->joff[i] >= 0; }
long vt_sweep_output_done(const vt_sweep *s) { return s ? s->ndone : 0; }
long vt_sweep_output_failed(const vt_sweep *s) { return s ? s->nfailed : 0; }

vt_status vt_sweep_output_put(vt_sweep *s, int i, const char *line, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s || !s->joff || !line || i < 0 || i >= s->cases.n)
        return vt__fail(err, VT_E_INPUT, "vt_sweep_output_put: %s", !s || !s->joff ? "no output open" : "bad case or line");
    if (s->joff[i] >= 0) return VT_OK; /* (a resumed case: its line is the journal's) */
    const size_t len = strlen(line);
    s->nfailed += line_failed(line, len);
    s->ndone++;
    if (!s->out_path) { /* stdout: in case order */
        s->joff[i] = 0;
        s->held[i] = vt__strdup(line);
        if (!s->held[i]) return vt__fail(err, VT_E_NOMEM, "out of memory");
        while (s->next_out < s->cases.n && s->held[s->next_out]) {
            if (fputs(s->held[s->next_out], stdout) == EOF) return vt__fail(err, VT_E_IO, "cannot write the output");
            free(s->held[s->next_out]);
            s->held[s->next_out] = NULL;
            s->next_out++;
        }
        return VT_OK;
    }
    const long off = ftell(s->journal);
    if (off < 0 || fwrite(line, 1, len, s->journal) != len)
        return vt__fail(err, VT_E_IO, "%s.partial: cannot write (%s)", s->out_path, strerror(errno));
    s->joff[i] = off;
    s->jlen[i] = (int)len;
    return VT_OK;
}

vt_status vt_sweep_output_flush(vt_sweep *s, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    FILE *f = s && s->out_path ? s->journal : stdout;
    if (f && fflush(f) != 0) return vt__fail(err, VT_E_IO, "cannot write the output (%s)", strerror(errno));
    return VT_OK;
}

void vt_sweep_output_abandon(vt_sweep *s) {
    if (!s) return;
    if (s->journal) fflush(s->journal);
    output_close(s);
}

/* every case's line there: the output whole, in case order, through out_path.tmp renamed */
vt_status vt_sweep_output_finish(vt_sweep *s, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!s || !s->joff) return vt__fail(err, VT_E_INPUT, "vt_sweep_output_finish: no output open");
    if (s->ndone < s->cases.n) return vt__fail(err, VT_E_INPUT, "vt_sweep_output_finish: %ld of %d cases", s->ndone, s->cases.n);
    if (!s->out_path) {
        vt_status st = vt_sweep_output_flush(s, err);
        output_close(s);
        return st;
    }
    const size_t pl = strlen(s->out_path) + 16;
    char *jpath = malloc(pl), *tmp = malloc(pl), *idpath = malloc(pl);
    vt_status st = VT_OK;
    if (!jpath || !tmp || !idpath) st = vt__fail(err, VT_E_NOMEM, "out of memory");
    if (st == VT_OK) {
        snprintf(jpath, pl, "%s.partial", s->out_path);
        snprintf(tmp, pl, "%s.tmp", s->out_path);
        snprintf(idpath, pl, "%s.partial.id", s->out_path);
        if (fflush(s->journal) != 0) st = vt__fail(err, VT_E_IO, "%s: cannot write (%s)", jpath, strerror(errno));
    }
    /* the lines in case order, one after another from the header on: the journal is the output */
    long pos = (long)strlen(s->header);
    int in_order = 1;
    for (int i = 0; i < s->cases.n && in_order; i++) {
        in_order = s->joff[i] == pos;
        pos += s->jlen[i];
    }
    if (st == VT_OK && in_order && ftell(s->journal) == pos) {
        const int bad = fclose(s->journal) != 0;
        s->journal = NULL;
        if (bad) st = vt__fail(err, VT_E_IO, "%s: cannot write", jpath);
        else if (rename(jpath, s->out_path) != 0)
            st = vt__fail(err, VT_E_IO, "%s: cannot rename to %s (%s)", jpath, s->out_path, strerror(errno));
        if (st == VT_OK) remove(idpath);
        free(jpath);
        free(tmp);
        free(idpath);
        output_close(s);
        return st;
    }
    /* the journal mapped, the rows copied out in case order (the journal is in arrival order) */
    const int fd = st == VT_OK ? open(jpath, O_RDONLY) : -1;
    struct stat sb;
    const char *map = NULL;
    if (st == VT_OK && (fd < 0 || fstat(fd, &sb) != 0)) st = vt__fail(err, VT_E_IO, "%s: cannot read (%s)", jpath, strerror(errno));
    if (st == VT_OK && sb.st_size > 0) {
        void *p = mmap(NULL, (size_t)sb.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
        if (p == MAP_FAILED) st = vt__fail(err, VT_E_IO, "%s: cannot map (%s)", jpath, strerror(errno));
        else map = p;
    }
    FILE *out = st == VT_OK ? fopen(tmp, "wb") : NULL;
    if (st == VT_OK && !out) st = vt__fail(err, VT_E_IO, "%s: cannot write (%s)", tmp, strerror(errno));
    if (st == VT_OK && fputs(s->header, out) == EOF) st = vt__fail(err, VT_E_IO, "%s: cannot write", tmp);
    for (int i = 0; i < s->cases.n && st == VT_OK; i++) {
        const size_t n = (size_t)s->jlen[i];
        if (!map || s->joff[i] < 0 || (off_t)s->joff[i] + (off_t)n > sb.st_size) st = vt__fail(err, VT_E_IO, "%s: shorter than its index", jpath);
        else if (fwrite(map + s->joff[i], 1, n, out) != n) st = vt__fail(err, VT_E_IO, "%s: cannot write", tmp);
    }
    if (out && fclose(out) != 0 && st == VT_OK) st = vt__fail(err, VT_E_IO, "%s: cannot write", tmp);
    if (map) munmap((void *)map, (size_t)sb.st_size);
    if (fd >= 0) close(fd);
    if (st == VT_OK && rename(tmp, s->out_path) != 0)
        st = vt__fail(err, VT_E_IO, "%s: cannot rename to %s (%s)", tmp, s->out_path, strerror(errno));
    if (st == VT_OK) { remove(jpath); remove(idpath); }
    else if (tmp) remove(tmp);
    free(jpath);
    free(tmp);
    free(idpath);
    output_close(s);
    return st;
}

/* the cases a run still owes, in case order */
int *vt_sweep_todo(const vt_sweep *s, int *count) {
    int *t = malloc(sizeof(int) * (size_t)(s->cases.n + 1)), n = 0;
    for (int i = 0; t && i < s->cases.n; i++)
        if (!vt_sweep_output_has(s, i)) t[n++] = i;
    *count = n;
    return t;
}

int vt_sweep_block(const vt_sweep *s, int todo, int ranks) {
    if (s->o.block > 0) return s->o.block;
    const int threads = s->o.threads > 0 ? s->o.threads : vt_model_default_threads(s->m);
    /* at least 32 blocks per rank, so that the slowest rank's last block is a small part of its share;
     * a multiple of the threads, so that a block of equal cases keeps every thread busy to its end */
    long b = ((long)todo + 32L * ranks - 1) / (32L * ranks);
    b = (b + threads - 1) / threads * threads;
    return (int)(b > 1024 ? (1024 / threads > 0 ? 1024 / threads * threads : threads) : b);
}

vt_status vt_sweep_run_local(vt_sweep *s, const char *out_path, int resume, vt_sweep_report *rep, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    vt_sweep_report r0;
    if (!rep) rep = &r0;
    memset(rep, 0, sizeof *rep);
    if (!s) return vt__fail(err, VT_E_INPUT, "vt_sweep_run_local: NULL sweep");
    if (vt_sweep_output_open(s, out_path, resume, err) != VT_OK) return err->code;
    rep->cases = s->cases.n;
    rep->reused = s->ndone;
    int ntodo;
    int *todo = vt_sweep_todo(s, &ntodo);
    const int B = vt_sweep_block(s, ntodo, 1);
    char **lines = malloc(sizeof(char *) * (size_t)B);
    vt_status st = todo && lines ? VT_OK : vt__fail(err, VT_E_NOMEM, "out of memory");
    for (int at = 0; at < ntodo && st == VT_OK; at += B) {
        if (s->o.stop && *s->o.stop) { rep->stopped_by = *s->o.stop; break; }
        const int nb = ntodo - at < B ? ntodo - at : B;
        st = vt_sweep_run_cases(s, todo + at, nb, lines, err);
        const int ran = st == VT_OK;
        for (int k = 0; k < nb && ran; k++) {
            if (st == VT_OK) st = vt_sweep_output_put(s, todo[at + k], lines[k], err);
            free(lines[k]);
        }
        if (ran) rep->run += nb;
        if (st == VT_OK) st = vt_sweep_output_flush(s, err);
    }
    free(lines);
    free(todo);
    rep->failed = s->nfailed;
    if (st == VT_OK && rep->stopped_by) {
        vt_sweep_output_abandon(s);
        return vt__fail(err, VT_E_IO, "stopped by signal %d after %ld of %ld cases (%ld this run)%s%s%s", rep->stopped_by,
                        rep->reused + rep->run, rep->cases, rep->run, out_path ? "; the journal " : "",
                        out_path ? out_path : "", out_path ? ".partial holds them: --resume completes the run" : "");
    }
    if (st == VT_OK) return vt_sweep_output_finish(s, err);
    vt_sweep_output_abandon(s);
    return st;
}
