/* Case files of `vtdyn sweep` (docs/sweep.md): CSV with a header row, or JSON lines, one case per
 * line. Everything is read and checked before any work starts, so that a bad line costs nothing
 * but its message: source:line, the column or key, and what was expected. */
#include "../sweep_t.h"
#include <cjson/cJSON.h>
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ID_MAX 256

typedef struct {
    vt_cases *c;
    const vt_model *m;
    vt_builder *b;
    const char *src;
    vt_error *err;
    int cap, pcap, scap;
    double *scratch;        /* a case's old parameter values */
} reader;

static vt_status failf(reader *r, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static vt_status failf(reader *r, int line, const char *fmt, ...) {
    char msg[900];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return vt__fail(r->err, VT_E_INPUT, "%s:%d: %s", r->src, line, msg);
}

void vt__cases_free(vt_cases *c) {
    if (!c) return;
    for (int i = 0; i < c->n; i++) free(c->id[i]);
    for (int k = 0; k < c->nnames; k++) free(c->pname[k]);
    free(c->id);
    free(c->pool);
    free(c->off);
    free(c->pname);
    free(c->param);
    free(c->pbegin);
    free(c->pwhich);
    free(c->pvalue);
    free(c->ids.slot);
    memset(c, 0, sizeof *c);
}

int vt__cases_find(const vt_cases *c, const char *id) {
    return c->n ? vt__map_find(&c->ids, (const char *const *)c->id, sizeof(char *), id) : -1;
}

/* the name's index among the names met (resolved against the builder the first time), or -1 */
static int name_index(reader *r, int line, const char *name) {
    vt_cases *c = r->c;
    for (int k = 0; k < c->nnames; k++)
        if (strcmp(c->pname[k], name) == 0) return k;
    vt_param p;
    vt_error e;
    if (vt__param_resolve(r->b, name, &p, &e) != VT_OK) { failf(r, line, "%s", e.msg); return -1; }
    char **pn = realloc(c->pname, sizeof(char *) * (size_t)(c->nnames + 1));
    if (pn) c->pname = pn;
    vt_param *pp = pn ? realloc(c->param, sizeof(vt_param) * (size_t)(c->nnames + 1)) : NULL;
    if (pp) c->param = pp;
    char *s = pp ? vt__strdup(name) : NULL;
    if (!s) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); return -1; }
    c->pname[c->nnames] = s;
    c->param[c->nnames] = p;
    return c->nnames++;
}

static int add_param(reader *r, int line, int which, double value) {
    vt_cases *c = r->c;
    const int at = c->pbegin[c->n];
    for (int k = at; k < at + (c->pbegin[c->n + 1] - at); k++)
        if (c->pwhich[k] == which) return failf(r, line, "parameter '%s' given twice", c->pname[which]), -1;
    const int np = c->pbegin[c->n + 1];
    if (np == r->pcap) {
        int cap = r->pcap ? 2 * r->pcap : 64;
        int *w = realloc(c->pwhich, sizeof(int) * (size_t)cap);
        if (w) c->pwhich = w;
        double *v = w ? realloc(c->pvalue, sizeof(double) * (size_t)cap) : NULL;
        if (!v) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); return -1; }
        c->pvalue = v;
        r->pcap = cap;
    }
    if (!isfinite(value)) return failf(r, line, "parameter '%s': not a finite number", c->pname[which]), -1;
    c->pwhich[np] = which;
    c->pvalue[np] = value;
    c->pbegin[c->n + 1] = np + 1;
    return 0;
}

/* room for len numbers of vector g (0 q, 1 v, 2 tau) of the case being read: its offset in the pool */
static long reserve(reader *r, int g, int len) {
    vt_cases *c = r->c;
    if (c->npool + (size_t)len > c->poolcap) {
        size_t cap = 2 * c->poolcap + (size_t)len + 1024;
        double *p = realloc(c->pool, sizeof(double) * cap);
        if (!p) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); return -1; }
        c->pool = p;
        c->poolcap = cap;
    }
    const long at = (long)c->npool;
    c->off[3 * c->n + g] = at;
    c->npool += (size_t)len;
    return at;
}

/* room for one more case; its state is the scene's, its parameters none, until the line says */
static int begin_case(reader *r) {
    vt_cases *c = r->c;
    if (c->n + 1 >= r->cap) {
        int cap = r->cap ? 2 * r->cap : 64;
        char **id = realloc(c->id, sizeof(char *) * (size_t)cap);
        if (id) c->id = id;
        long *off = id ? realloc(c->off, sizeof(long) * 3 * (size_t)cap) : NULL;
        if (off) c->off = off;
        int *pb = off ? realloc(c->pbegin, sizeof(int) * (size_t)(cap + 1)) : NULL;
        if (!pb) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); return -1; }
        c->pbegin = pb;
        if (c->n == 0) pb[0] = 0;
        r->cap = cap;
    }
    c->off[3 * c->n] = c->off[3 * c->n + 1] = c->off[3 * c->n + 2] = -1;
    c->pbegin[c->n + 1] = c->pbegin[c->n];
    c->id[c->n] = NULL;
    return 0;
}

/* the case's checks that need the whole line: quaternions, parameter values (set together on the
 * builder, each touched body validated, every value put back), the id unique; then it counts */
static int end_case(reader *r, int line, const char *id) {
    vt_cases *c = r->c;
    double *q = c->off[3 * c->n] >= 0 ? c->pool + c->off[3 * c->n] : NULL;
    int at;
    const char *joint;
    double norm;
    if (q && vt__check_quaternions(r->m, q, &at, &joint, &norm))
        return failf(r, line, "q[%d]: quaternion of joint '%s' has norm %.9g (not within 1e-6 of 1)", at, joint, norm), -1;
    const int p0 = c->pbegin[c->n], p1 = c->pbegin[c->n + 1];
    int bad = 0;
    if (p1 - p0 > r->scap) {
        double *t = realloc(r->scratch, sizeof(double) * (size_t)(p1 - p0));
        if (!t) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); return -1; }
        r->scratch = t;
        r->scap = p1 - p0;
    }
    for (int k = p0; k < p1; k++) { /* set all, raw */
        const vt_param *p = &c->param[c->pwhich[k]];
        r->scratch[k - p0] = vt__param_get(r->b, p);
        vt__param_set_raw(r->b, p, c->pvalue[k]);
    }
    for (int k = p0; k < p1 && !bad; k++) {
        const vt_param *p = &c->param[c->pwhich[k]];
        if (p->field == VT_PARAM_GRAVITY) continue;
        char where[1200];
        snprintf(where, sizeof where, "%s:%d: body '%.1000s' with the case's parameters", r->src, line,
                 r->b->bodies[p->body].d.name);
        bad = vt__validate_body(&r->b->bodies[p->body].d, where, r->b->lenient, r->err) != VT_OK;
    }
    for (int k = p1 - 1; k >= p0; k--) vt__param_set_raw(r->b, &c->param[c->pwhich[k]], r->scratch[k - p0]);
    if (bad) return -1;
    char idbuf[32];
    if (!id) { snprintf(idbuf, sizeof idbuf, "%d", c->n); id = idbuf; }
    char why[96];
    if (!*id) return failf(r, line, "id: empty"), -1;
    if (strlen(id) > ID_MAX) return failf(r, line, "id: longer than %d bytes", ID_MAX), -1;
    if (vt__check_name(id, why, sizeof why)) return failf(r, line, "id: %s", why), -1;
    for (const char *p = id; *p; p++)
        if ((unsigned char)*p < 0x20 || *p == 0x7f) return failf(r, line, "id: a control character (byte %d)", (int)(p - id)), -1;
    const int dup = vt__cases_find(c, id);
    if (dup >= 0) return failf(r, line, "id '%s': also case %d", id, dup), -1;
    c->id[c->n] = vt__strdup(id);
    if (!c->id[c->n] || vt__map_add(&c->ids, (const char *const *)c->id, sizeof(char *), c->n)) {
        free(c->id[c->n]);
        c->id[c->n] = NULL;
        vt__fail(r->err, VT_E_NOMEM, "out of memory");
        return -1;
    }
    c->n++;
    return 0;
}

/* ---- JSON lines: {"id": "a", "q": [...], "v": [...], "tau": [...], "set": {"b3.mass": 2}} ---- */
static int json_vec(reader *r, int line, const cJSON *o, const char *key, int n, double *out) {
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, key);
    if (!x) return 0;
    if (!cJSON_IsArray(x)) return failf(r, line, "%s: expected an array of %d numbers", key, n), -1;
    const int got = cJSON_GetArraySize(x);
    if (got != n) return failf(r, line, "%s: expected %d numbers (the scene's layout), got %d", key, n, got), -1;
    int k = 0;
    for (const cJSON *e = x->child; e; e = e->next, k++) {
        if (!cJSON_IsNumber(e) || !isfinite(e->valuedouble))
            return failf(r, line, "%s[%d]: expected a finite number", key, k), -1;
        out[k] = e->valuedouble;
    }
    return 0;
}

static int json_line(reader *r, int line, const char *text, size_t len) {
    const char *end = NULL;
    cJSON *o = cJSON_ParseWithLengthOpts(text, len, &end, 0);
    if (!o || !cJSON_IsObject(o)) {
        cJSON_Delete(o);
        return failf(r, line, "malformed case (one JSON object per line: {\"id\", \"q\", \"v\", \"tau\", \"set\"})"), -1;
    }
    for (const cJSON *k = o->child; k; k = k->next)
        if (strcmp(k->string, "id") && strcmp(k->string, "q") && strcmp(k->string, "v") && strcmp(k->string, "tau") &&
            strcmp(k->string, "set")) {
            failf(r, line, "unknown key '%s' (id, q, v, tau, set)", k->string);
            cJSON_Delete(o);
            return -1;
        }
    vt_cases *c = r->c;
    int bad = begin_case(r);
    static const char *const vkey[3] = {"q", "v", "tau"};
    for (int g = 0; g < 3 && !bad; g++) {
        if (!cJSON_GetObjectItemCaseSensitive(o, vkey[g])) continue;
        const int len = g == 0 ? c->nq : c->nv;
        const long at = reserve(r, g, len);
        bad = at < 0 || json_vec(r, line, o, vkey[g], len, c->pool + at);
    }
    const cJSON *set = cJSON_GetObjectItemCaseSensitive(o, "set");
    if (!bad && set && !cJSON_IsObject(set)) bad = 1, failf(r, line, "set: expected an object {\"NAME\": number}");
    for (const cJSON *p = set ? set->child : NULL; p && !bad; p = p->next) {
        if (!cJSON_IsNumber(p) || !isfinite(p->valuedouble)) {
            bad = 1, failf(r, line, "set.%s: expected a finite number", p->string);
            break;
        }
        const int w = name_index(r, line, p->string);
        bad = w < 0 || add_param(r, line, w, p->valuedouble);
    }
    const cJSON *id = cJSON_GetObjectItemCaseSensitive(o, "id");
    char num[64];
    const char *ids = NULL;
    if (!bad && id) {
        if (cJSON_IsString(id)) ids = id->valuestring;
        else if (cJSON_IsNumber(id) && id->valuedouble == floor(id->valuedouble) && fabs(id->valuedouble) < 1e15) {
            snprintf(num, sizeof num, "%.0f", id->valuedouble);
            ids = num;
        } else bad = 1, failf(r, line, "id: expected a string or a whole number");
    }
    if (!bad) bad = end_case(r, line, ids);
    cJSON_Delete(o);
    return bad ? -1 : 0;
}

/* ---- CSV: a header (id, q0.., v0.., tau0.., parameter names), then one case per row ---- */
/* splits one line into fields (quotes: "a,b", "" for a quote); the fields point into buf */
static int csv_split(reader *r, int line, const char *text, size_t len, char *buf, char ***fields, int *nf, int *cap) {
    int n = 0;
    size_t i = 0, o = 0;
    for (;;) {
        if (n == *cap) {
            int nc = *cap ? 2 * *cap : 64;
            char **f = realloc(*fields, sizeof(char *) * (size_t)nc);
            if (!f) return vt__fail(r->err, VT_E_NOMEM, "out of memory"), -1;
            *fields = f;
            *cap = nc;
        }
        (*fields)[n++] = buf + o;
        if (i < len && text[i] == '"') {
            i++;
            for (;;) {
                if (i >= len) return failf(r, line, "field %d: unterminated quote", n), -1;
                if (text[i] == '"') {
                    if (i + 1 < len && text[i + 1] == '"') { buf[o++] = '"'; i += 2; continue; }
                    i++;
                    break;
                }
                buf[o++] = text[i++];
            }
            if (i < len && text[i] != ',') return failf(r, line, "field %d: text after the closing quote", n), -1;
        } else {
            while (i < len && text[i] != ',') buf[o++] = text[i++];
        }
        buf[o++] = 0;
        if (i >= len) break;
        i++; /* the comma */
    }
    *nf = n;
    return 0;
}

static int csv_number(reader *r, int line, const char *cell, const char *col, double *out) {
    while (isspace((unsigned char)*cell)) cell++;
    char *end;
    double v = strtod(cell, &end);
    while (isspace((unsigned char)*end)) end++;
    if (end == cell || *end) return failf(r, line, "column '%s': expected a number, got '%.40s'", col, cell), -1;
    if (!isfinite(v)) return failf(r, line, "column '%s': not a finite number", col), -1;
    *out = v;
    return 0;
}

enum { COL_ID = -1, COL_PARAM = -2 };

static int parse_csv(reader *r, const char *const *lines, const size_t *lens, const int *lineno, int nlines) {
    vt_cases *c = r->c;
    char **f = NULL, *buf = NULL;
    int nf = 0, cap = 0, ret = -1;
    size_t maxlen = 0;
    for (int k = 0; k < nlines; k++) maxlen = lens[k] > maxlen ? lens[k] : maxlen;
    buf = malloc(maxlen + 1);
    int *col = NULL, ncol = 0, idcol = -1;
    char **hname = NULL;
    char *seen = calloc((size_t)c->stride + 1, 1);
    if (!buf || !seen) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); goto done; }
    if (csv_split(r, lineno[0], lines[0], lens[0], buf, &f, &nf, &cap)) goto done;
    ncol = nf;
    col = malloc(sizeof(int) * (size_t)ncol);
    hname = calloc((size_t)ncol, sizeof(char *));
    for (int j = 0; hname && j < ncol; j++)
        if (!(hname[j] = vt__strdup(f[j]))) { free(col); col = NULL; break; }
    if (!col || !hname) { vt__fail(r->err, VT_E_NOMEM, "out of memory"); goto done; }
    /* the header: each column's slot in the state (q at 0, v at nq, tau at nq + nv) or a parameter */
    int groups[3] = {0, 0, 0};
    for (int j = 0; j < ncol; j++) {
        const char *h = f[j];
        int slot = -3, g = -1, k = -1;
        char *end;
        if (!strcmp(h, "id")) slot = COL_ID;
        else if (h[0] == 'q' && isdigit((unsigned char)h[1])) { k = (int)strtol(h + 1, &end, 10); g = *end || k >= c->nq ? -2 : 0; }
        else if (h[0] == 'v' && isdigit((unsigned char)h[1])) { k = (int)strtol(h + 1, &end, 10); g = *end || k >= c->nv ? -2 : 1; }
        else if (!strncmp(h, "tau", 3) && isdigit((unsigned char)h[3])) { k = (int)strtol(h + 3, &end, 10); g = *end || k >= c->nv ? -2 : 2; }
        if (g == -2) { failf(r, lineno[0], "column %d '%s': no such coordinate (nq %d, nv %d)", j + 1, h, c->nq, c->nv); goto done; }
        if (g >= 0) slot = (g == 0 ? 0 : g == 1 ? c->nq : c->nq + c->nv) + k;
        if (slot == COL_ID) {
            if (idcol >= 0) { failf(r, lineno[0], "column %d: a second 'id'", j + 1); goto done; }
            idcol = j;
        } else if (slot >= 0) {
            if (seen[slot]) { failf(r, lineno[0], "column %d '%s': given twice", j + 1, h); goto done; }
            seen[slot] = 1;
            groups[g]++;
        } else {
            const int w = name_index(r, lineno[0], h);
            if (w < 0) goto done;
            for (int i = 0; i < j; i++)
                if (col[i] == COL_PARAM - w) { failf(r, lineno[0], "column %d '%s': given twice", j + 1, h); goto done; }
            slot = COL_PARAM - w;
        }
        col[j] = slot;
    }
    /* a vector is given whole or not at all */
    const char *gname[3] = {"q", "v", "tau"};
    const int glen[3] = {c->nq, c->nv, c->nv};
    for (int g = 0; g < 3; g++)
        if (groups[g] && groups[g] != glen[g]) {
            failf(r, lineno[0], "columns %s0..%s%d: %d of the %d are given (all or none)", gname[g], gname[g], glen[g] - 1,
                  groups[g], glen[g]);
            goto done;
        }
    for (int k = 1; k < nlines; k++) {
        if (csv_split(r, lineno[k], lines[k], lens[k], buf, &f, &nf, &cap)) goto done;
        if (nf != ncol) { failf(r, lineno[k], "%d fields, the header has %d", nf, ncol); goto done; }
        if (begin_case(r)) goto done;
        long at[3] = {-1, -1, -1};
        for (int g = 0; g < 3; g++)
            if (groups[g] && (at[g] = reserve(r, g, glen[g])) < 0) goto done;
        for (int j = 0; j < ncol; j++) {
            if (col[j] >= 0) { /* the slot in q | v | tau */
                const int g = col[j] < c->nq ? 0 : col[j] < c->nq + c->nv ? 1 : 2;
                const int e = col[j] - (g == 0 ? 0 : g == 1 ? c->nq : c->nq + c->nv);
                if (csv_number(r, lineno[k], f[j], hname[j], c->pool + at[g] + e)) goto done;
            } else if (col[j] <= COL_PARAM) {
                const int w = COL_PARAM - col[j];
                const char *cell = f[j];
                while (isspace((unsigned char)*cell)) cell++;
                if (!*cell) continue; /* empty: the scene's value */
                double v;
                if (csv_number(r, lineno[k], cell, c->pname[w], &v) || add_param(r, lineno[k], w, v)) goto done;
            }
        }
        if (end_case(r, lineno[k], idcol >= 0 ? f[idcol] : NULL)) goto done;
    }
    ret = 0;
done:
    free(f);
    free(buf);
    free(col);
    free(seen);
    for (int j = 0; hname && j < ncol; j++) free(hname[j]);
    free(hname);
    return ret;
}

vt_status vt__cases_parse(vt_cases *c, const vt_model *m, vt_builder *b, const char *text, size_t len,
                          const char *source, vt_error *err) {
    memset(c, 0, sizeof *c);
    c->nq = m->nq;
    c->nv = m->nv;
    c->stride = m->nq + 2 * m->nv;
    reader r = {c, m, b, source ? source : "<cases>", err, 0, 0, 0, NULL};
    /* the lines that hold a case (blank lines and # comments skipped), numbered from 1 */
    int nl = 0, lcap = 0, bad = 0;
    const char **lines = NULL;
    size_t *lens = NULL;
    int *lineno = NULL;
    int no = 0;
    for (size_t i = 0; i < len && !bad;) {
        size_t j = i;
        while (j < len && text[j] != '\n') j++;
        no++;
        size_t e = j;
        if (e > i && text[e - 1] == '\r') e--;
        size_t a = i;
        while (a < e && isspace((unsigned char)text[a])) a++;
        if (a < e && text[a] != '#') {
            if (nl == lcap) {
                lcap = lcap ? 2 * lcap : 256;
                const char **l2 = realloc(lines, sizeof(char *) * (size_t)lcap);
                if (l2) lines = l2;
                size_t *s2 = l2 ? realloc(lens, sizeof(size_t) * (size_t)lcap) : NULL;
                if (s2) lens = s2;
                int *n2 = s2 ? realloc(lineno, sizeof(int) * (size_t)lcap) : NULL;
                if (!n2) { bad = 1; vt__fail(err, VT_E_NOMEM, "out of memory"); break; }
                lineno = n2;
            }
            if (memchr(text + i, 0, e - i)) { bad = 1; failf(&r, no, "a NUL byte"); break; }
            lines[nl] = text + i;
            lens[nl] = e - i;
            lineno[nl++] = no;
        }
        i = j + 1;
    }
    if (!bad && nl == 0) { bad = 1; vt__fail(err, VT_E_INPUT, "%s: no cases", r.src); }
    if (!bad) {
        const char *a = lines[0];
        while (isspace((unsigned char)*a)) a++;
        if (*a == '{') {
            for (int k = 0; k < nl && !bad; k++) bad = json_line(&r, lineno[k], lines[k], lens[k]) != 0;
        } else {
            bad = parse_csv(&r, lines, lens, lineno, nl) != 0;
            if (!bad && c->n == 0) { bad = 1; vt__fail(err, VT_E_INPUT, "%s: a header and no cases", r.src); }
        }
    }
    free(lines);
    free(lens);
    free(lineno);
    free(r.scratch);
    if (bad) { vt__cases_free(c); return err->code ? err->code : VT_E_INPUT; }
    return VT_OK;
}
