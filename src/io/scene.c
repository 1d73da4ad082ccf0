/* Scene files (scene.md) with cJSON: (JSON text) => vt_builder. Strict: every field is checked for
 * type, shape and finiteness, unknown or repeated keys are rejected, and each error names the file
 * and the JSON path. */
#include "../internal.h"
#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>


typedef struct {
    const char *src;
    vt_error *err;
    vt_status st;
} ctx;

#define PATH_MAX_ 256

static int failf(ctx *c, const char *path, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int failf(ctx *c, const char *path, const char *fmt, ...) {
    char msg[700];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    c->st = vt__fail(c->err, VT_E_INPUT, "%s: %s: %s", c->src, path, msg);
    return -1;
}

static const char *type_name(const cJSON *x) {
    if (cJSON_IsNumber(x)) return "a number";
    if (cJSON_IsString(x)) return "a string";
    if (cJSON_IsBool(x)) return "a boolean";
    if (cJSON_IsNull(x)) return "null";
    if (cJSON_IsArray(x)) return "an array";
    if (cJSON_IsObject(x)) return "an object";
    return "invalid";
}

/* every key known and none repeated */
static int check_keys(ctx *c, const cJSON *obj, const char *path, const char *const *allowed) {
    if (!cJSON_IsObject(obj)) return failf(c, path, "expected an object, got %s", type_name(obj));
    for (const cJSON *it = obj->child; it; it = it->next) {
        int ok = 0;
        for (const char *const *a = allowed; *a; a++)
            if (strcmp(it->string, *a) == 0) ok = 1;
        if (!ok) {
            char sub[PATH_MAX_];
            snprintf(sub, sizeof sub, "%s%s%s", path, path[0] ? "." : "", it->string);
            return failf(c, sub, "unknown field");
        }
        for (const cJSON *jt = obj->child; jt != it; jt = jt->next)
            if (strcmp(it->string, jt->string) == 0) {
                char sub[PATH_MAX_];
                snprintf(sub, sizeof sub, "%s%s%s", path, path[0] ? "." : "", it->string);
                return failf(c, sub, "field given twice");
            }
    }
    return 0;
}

static void subpath(char *out, const char *path, const char *key) {
    snprintf(out, PATH_MAX_, "%s%s%s", path, path[0] ? "." : "", key);
}

static int num(ctx *c, const cJSON *x, const char *path, double *out) {
    if (!cJSON_IsNumber(x)) return failf(c, path, "expected a number, got %s", type_name(x));
    if (!isfinite(x->valuedouble)) return failf(c, path, "not a finite number");
    *out = x->valuedouble;
    return 0;
}

/* an array of exactly n numbers */
static int vecn(ctx *c, const cJSON *x, const char *path, int n, double *out) {
    if (!cJSON_IsArray(x)) return failf(c, path, "expected an array of %d numbers, got %s", n, type_name(x));
    int len = cJSON_GetArraySize(x);
    if (len != n) return failf(c, path, "expected %d numbers, got %d", n, len);
    int k = 0;
    for (const cJSON *it = x->child; it; it = it->next, k++) {
        char sub[PATH_MAX_];
        snprintf(sub, sizeof sub, "%s[%d]", path, k);
        if (num(c, it, sub, &out[k])) return -1;
    }
    return 0;
}

static int opt_vec(ctx *c, const cJSON *obj, const char *path, const char *key, int n, double *out) {
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!x) return 0;
    char sub[PATH_MAX_];
    subpath(sub, path, key);
    return vecn(c, x, sub, n, out);
}

static int string_of(ctx *c, const cJSON *x, const char *path, const char **out) {
    if (!cJSON_IsString(x)) return failf(c, path, "expected a string, got %s", type_name(x));
    /* cJSON passes bytes through: what is not UTF-8 would reach the JSON that vtdyn writes */
    char why[96];
    if (vt__check_name(x->valuestring, why, sizeof why)) return failf(c, path, "%s", why);
    *out = x->valuestring;
    return 0;
}

/* matrix given as an array of `rows` rows of equal length; cols = -1: any (returned) */
static int matrix(ctx *c, const cJSON *x, const char *path, int rows, int *cols, double *out, int maxn) {
    if (!cJSON_IsArray(x)) return failf(c, path, "expected an array of rows, got %s", type_name(x));
    int nr = cJSON_GetArraySize(x);
    if (nr != rows) return failf(c, path, "expected %d rows, got %d", rows, nr);
    int r = 0;
    for (const cJSON *row = x->child; row; row = row->next, r++) {
        char sub[PATH_MAX_];
        snprintf(sub, sizeof sub, "%s[%d]", path, r);
        if (!cJSON_IsArray(row)) return failf(c, sub, "expected a row (array), got %s", type_name(row));
        int nc = cJSON_GetArraySize(row);
        if (*cols < 0) {
            if (nc < 1) return failf(c, sub, "a row needs at least one column");
            *cols = nc;
        }
        if (nc != *cols) return failf(c, sub, "expected %d columns, got %d", *cols, nc);
        if (rows * nc > maxn) return failf(c, sub, "too many columns (%d)", nc);
        if (vecn(c, row, sub, nc, out + r * nc)) return -1;
    }
    return 0;
}

/* flex: shapes checked here (JSON paths); the values go through the builder, which checks the
 * matrices (symmetry, definiteness) and reports them at the same paths */
static int parse_flex(ctx *c, const cJSON *fx, const char *path, int *nm, double **out) {
    static const char *const keys[] = {"Pt", "Pr", "Mee", "Kee", "Dee", "eta", "etad", NULL};
    if (check_keys(c, fx, path, keys)) return -1;
    char sub[PATH_MAX_];
    double buf[3 * VT_MAX_MODES];
    const cJSON *Pt = cJSON_GetObjectItemCaseSensitive(fx, "Pt");
    subpath(sub, path, "Pt");
    if (!Pt) return failf(c, sub, "missing (it sets the number of modes)");
    int m = -1;
    if (matrix(c, Pt, sub, 3, &m, buf, 3 * VT_MAX_MODES)) return -1;
    double *f = calloc((size_t)VT_FLEX_SIZE(m) + 1, sizeof(double));
    if (!f) { c->st = vt__fail(c->err, VT_E_NOMEM, "out of memory"); return -1; }
    memcpy(f + VT_FLEX_PT(m), buf, sizeof(double) * 3 * (size_t)m);
    for (int i = 0; i < m; i++) f[VT_FLEX_MEE(m) + i * m + i] = 1;
    const cJSON *Pr = cJSON_GetObjectItemCaseSensitive(fx, "Pr");
    subpath(sub, path, "Pr");
    if (!Pr) { free(f); return failf(c, sub, "missing"); }
    if (matrix(c, Pr, sub, 3, &m, f + VT_FLEX_PR(m), 3 * VT_MAX_MODES)) { free(f); return -1; }
    static const char *const mats[] = {"Mee", "Kee", "Dee"};
    const int off[] = {VT_FLEX_MEE(m), VT_FLEX_KEE(m), VT_FLEX_DEE(m)};
    for (int t = 0; t < 3; t++) {
        const cJSON *X = cJSON_GetObjectItemCaseSensitive(fx, mats[t]);
        subpath(sub, path, mats[t]);
        if (!X) {
            if (t == 1) { free(f); return failf(c, sub, "missing"); }
            continue;
        }
        int cols = m;
        if (matrix(c, X, sub, m, &cols, f + off[t], m * m)) { free(f); return -1; }
    }
    if (opt_vec(c, fx, path, "eta", m, f + VT_FLEX_ETA(m)) || opt_vec(c, fx, path, "etad", m, f + VT_FLEX_ETAD(m))) {
        free(f);
        return -1;
    }
    *nm = m;
    *out = f;
    return 0;
}

static int parse_origin(ctx *c, const cJSON *o, const char *path, double xyz[3], double rpy[3]) {
    static const char *const keys[] = {"xyz", "rpy", NULL};
    if (check_keys(c, o, path, keys)) return -1;
    return opt_vec(c, o, path, "xyz", 3, xyz) || opt_vec(c, o, path, "rpy", 3, rpy);
}

static int parse_joint(ctx *c, const cJSON *j, const char *path, vt_body_desc *d, int *node_modes, double *node) {
    static const char *const keys[] = {"type", "parent", "origin", "axis", "axis1", "axis2", "primitives",
                                       "q", "v", "spring", "tau", "node", NULL};
    if (check_keys(c, j, path, keys)) return -1;
    char sub[PATH_MAX_];
    const char *s = NULL;
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(j, "type");
    subpath(sub, path, "type");
    if (!x) return failf(c, sub, "missing");
    if (string_of(c, x, sub, &s)) return -1;
    int t = vt_joint_type_from_name(s);
    if (t < 0)
        return failf(c, sub, "unknown joint type '%s' (fixed, revolute, prismatic, cylindrical, universal, "
                             "planar, compound, spherical, free)", s);
    d->joint = (vt_joint_type)t;
    x = cJSON_GetObjectItemCaseSensitive(j, "parent");
    subpath(sub, path, "parent");
    if (!x) return failf(c, sub, "missing (a body name or \"world\")");
    if (string_of(c, x, sub, &d->parent)) return -1;
    if ((x = cJSON_GetObjectItemCaseSensitive(j, "origin"))) {
        subpath(sub, path, "origin");
        if (parse_origin(c, x, sub, d->origin_xyz, d->origin_rpy)) return -1;
    }
    int uses_axis = t == VT_JOINT_REVOLUTE || t == VT_JOINT_PRISMATIC || t == VT_JOINT_CYLINDRICAL;
    static const char *const axkeys[] = {"axis", "axis1", "axis2"};
    for (int a = 0; a < 3; a++) {
        x = cJSON_GetObjectItemCaseSensitive(j, axkeys[a]);
        if (!x) continue;
        subpath(sub, path, axkeys[a]);
        int ok = a == 0 ? uses_axis : t == VT_JOINT_UNIVERSAL;
        if (!ok) return failf(c, sub, "not used by a %s joint", vt_joint_type_name(d->joint));
        if (vecn(c, x, sub, 3, a == 2 ? d->axis2 : d->axis)) return -1;
    }
    x = cJSON_GetObjectItemCaseSensitive(j, "primitives");
    subpath(sub, path, "primitives");
    if (t == VT_JOINT_COMPOUND) {
        if (!x) return failf(c, sub, "missing (a compound joint lists 1 to 6 primitives)");
        if (!cJSON_IsArray(x)) return failf(c, sub, "expected an array, got %s", type_name(x));
        int np = cJSON_GetArraySize(x);
        if (np < 1 || np > 6) return failf(c, sub, "%d primitives (1 to 6 allowed)", np);
        d->nprim = np;
        int k = 0;
        for (const cJSON *p = x->child; p; p = p->next, k++) {
            char ps[PATH_MAX_], ks[PATH_MAX_];
            snprintf(ps, sizeof ps, "%s[%d]", sub, k);
            static const char *const pkeys[] = {"kind", "axis", NULL};
            if (check_keys(c, p, ps, pkeys)) return -1;
            const cJSON *kd = cJSON_GetObjectItemCaseSensitive(p, "kind");
            subpath(ks, ps, "kind");
            if (!kd) return failf(c, ks, "missing (\"rotation\" or \"translation\")");
            const char *kn = NULL;
            if (string_of(c, kd, ks, &kn)) return -1;
            if (strcmp(kn, "rotation") == 0) d->prim_kind[k] = VT_PRIM_ROTATION;
            else if (strcmp(kn, "translation") == 0) d->prim_kind[k] = VT_PRIM_TRANSLATION;
            else return failf(c, ks, "unknown kind '%s' (rotation or translation)", kn);
            const cJSON *ax = cJSON_GetObjectItemCaseSensitive(p, "axis");
            subpath(ks, ps, "axis");
            if (!ax) return failf(c, ks, "missing");
            if (vecn(c, ax, ks, 3, d->prim_axis[k])) return -1;
        }
    } else if (x) {
        return failf(c, sub, "not used by a %s joint", vt_joint_type_name(d->joint));
    }
    int nq = vt_joint_type_nq(d->joint, d->nprim), nv = vt_joint_type_nv(d->joint, d->nprim);
    if (t == VT_JOINT_SPHERICAL) d->q[0] = 1;
    if (t == VT_JOINT_FREE) d->q[3] = 1;
    if (opt_vec(c, j, path, "q", nq, d->q) || opt_vec(c, j, path, "v", nv, d->v) ||
        opt_vec(c, j, path, "tau", nv, d->tau))
        return -1;
    if ((x = cJSON_GetObjectItemCaseSensitive(j, "spring"))) {
        subpath(sub, path, "spring");
        if (t == VT_JOINT_SPHERICAL || t == VT_JOINT_FREE)
            return failf(c, sub, "not allowed on a %s joint (its coordinates are not all scalar)",
                         vt_joint_type_name(d->joint));
        static const char *const skeys[] = {"k", "d", "q_ref", NULL};
        if (check_keys(c, x, sub, skeys)) return -1;
        if (opt_vec(c, x, sub, "k", nq, d->spring_k) || opt_vec(c, x, sub, "d", nq, d->spring_d) ||
            opt_vec(c, x, sub, "q_ref", nq, d->spring_qref))
            return -1;
    }
    if ((x = cJSON_GetObjectItemCaseSensitive(j, "node"))) {
        subpath(sub, path, "node");
        static const char *const nkeys[] = {"Phi", "Psi", NULL};
        if (check_keys(c, x, sub, nkeys)) return -1;
        int m = -1;
        char s2[PATH_MAX_];
        static const char *const mats[] = {"Phi", "Psi"};
        double tmp[3 * VT_MAX_MODES];
        for (int t = 0; t < 2; t++) {
            const cJSON *X = cJSON_GetObjectItemCaseSensitive(x, mats[t]);
            subpath(s2, sub, mats[t]);
            if (!X) return failf(c, s2, "missing");
            if (matrix(c, X, s2, 3, &m, t ? tmp : node, 3 * VT_MAX_MODES)) return -1;
        }
        memcpy(node + 3 * m, tmp, sizeof(double) * 3 * (size_t)m);
        *node_modes = m;
    }
    return 0;
}

static int parse_body(ctx *c, vt_builder *b, const cJSON *o, int i, int *node_modes) {
    char path[PATH_MAX_], sub[PATH_MAX_];
    snprintf(path, sizeof path, "bodies[%d]", i);
    static const char *const keys[] = {"name", "mass", "com", "inertia", "inertia_unchecked", "joint", "flex", "force",
                                       "torque", NULL};
    if (check_keys(c, o, path, keys)) return -1;
    vt_body_desc d;
    vt_body_desc_init(&d);
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, "name");
    subpath(sub, path, "name");
    if (!x) return failf(c, sub, "missing");
    if (string_of(c, x, sub, &d.name)) return -1;
    x = cJSON_GetObjectItemCaseSensitive(o, "mass");
    subpath(sub, path, "mass");
    if (!x) return failf(c, sub, "missing");
    if (num(c, x, sub, &d.mass)) return -1;
    subpath(sub, path, "inertia");
    if (!cJSON_GetObjectItemCaseSensitive(o, "inertia")) return failf(c, sub, "missing");
    if (opt_vec(c, o, path, "com", 3, d.com) || opt_vec(c, o, path, "inertia", 6, d.inertia) ||
        opt_vec(c, o, path, "force", 3, d.force) || opt_vec(c, o, path, "torque", 3, d.torque))
        return -1;
    x = cJSON_GetObjectItemCaseSensitive(o, "joint");
    subpath(sub, path, "joint");
    if (!x) return failf(c, sub, "missing");
    double node[6 * VT_MAX_MODES];
    if (parse_joint(c, x, sub, &d, node_modes, node)) return -1;
    int nm = 0;
    double *flex = NULL;
    if ((x = cJSON_GetObjectItemCaseSensitive(o, "flex"))) {
        subpath(sub, path, "flex");
        if (parse_flex(c, x, sub, &nm, &flex)) return -1;
    }
    /* an extension: a body that keeps an inertia which is not physically possible (a URDF's, written
     * back as a scene) is loaded as the URDF was, with a warning */
    int unchecked = 0;
    if ((x = cJSON_GetObjectItemCaseSensitive(o, "inertia_unchecked"))) {
        subpath(sub, path, "inertia_unchecked");
        if (!cJSON_IsBool(x)) return failf(c, sub, "expected a boolean, got %s", type_name(x));
        unchecked = cJSON_IsTrue(x);
    }
    vt_error e2;
    if (unchecked && vt__check_inertia(d.inertia, path, &e2) != VT_OK)
        vt__builder_warn(b, "%s: %s: %s: kept as given (inertia_unchecked)", c->src, path, e2.msg);
    b->lenient = unchecked;
    int k = vt__builder_add_body_at(b, &d, path, &e2);
    b->lenient = 0;
    if (k >= 0 && nm > 0) {
        int m = nm;
        if (vt__builder_set_flex_at(b, k, m, flex + VT_FLEX_PT(m), flex + VT_FLEX_PR(m), flex + VT_FLEX_MEE(m),
                                    flex + VT_FLEX_KEE(m), flex + VT_FLEX_DEE(m), flex + VT_FLEX_ETA(m),
                                    flex + VT_FLEX_ETAD(m), sub, &e2) != VT_OK)
            k = -1;
    }
    free(flex);
    if (k >= 0 && *node_modes) {
        char np[PATH_MAX_];
        snprintf(np, sizeof np, "%s.joint.node", path);
        if (vt__builder_set_node_at(b, k, *node_modes, node, node + 3 * *node_modes, np, &e2) != VT_OK) k = -1;
    }
    if (k < 0) {
        c->st = vt__fail(c->err, e2.code, "%s: %s", c->src, e2.msg);
        return -1;
    }
    return 0;
}

static int parse_loop(ctx *c, vt_builder *b, const cJSON *o, int i) {
    char path[PATH_MAX_], sub[PATH_MAX_];
    snprintf(path, sizeof path, "loops[%d]", i);
    static const char *const keys[] = {"name", "type", "a", "b", "length", NULL};
    if (check_keys(c, o, path, keys)) return -1;
    vt_loop_desc l;
    memset(&l, 0, sizeof l);
    const char *s = NULL;
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, "name");
    if (x) {
        subpath(sub, path, "name");
        if (string_of(c, x, sub, &s)) return -1;
        l.name = (char *)s;
    }
    x = cJSON_GetObjectItemCaseSensitive(o, "type");
    subpath(sub, path, "type");
    if (!x) return failf(c, sub, "missing");
    if (string_of(c, x, sub, &s)) return -1;
    static const char *const types[] = {"ball", "hinge", "weld", "distance"};
    l.type = -1;
    for (int t = 0; t < 4; t++)
        if (strcmp(s, types[t]) == 0) l.type = t;
    if (l.type < 0) return failf(c, sub, "unknown loop type '%s' (ball, hinge, weld, distance)", s);
    for (int e = 0; e < 2; e++) {
        const char *key = e ? "b" : "a";
        x = cJSON_GetObjectItemCaseSensitive(o, key);
        subpath(sub, path, key);
        if (!x) return failf(c, sub, "missing");
        static const char *const ekeys[] = {"body", "xyz", "rpy", NULL};
        if (check_keys(c, x, sub, ekeys)) return -1;
        const cJSON *bd = cJSON_GetObjectItemCaseSensitive(x, "body");
        char bs[PATH_MAX_];
        subpath(bs, sub, "body");
        if (!bd) return failf(c, bs, "missing (a body name or \"world\")");
        if (string_of(c, bd, bs, &s)) return -1;
        l.body[e] = (char *)s;
        if (opt_vec(c, x, sub, "xyz", 3, l.xyz[e]) || opt_vec(c, x, sub, "rpy", 3, l.rpy[e])) return -1;
    }
    x = cJSON_GetObjectItemCaseSensitive(o, "length");
    subpath(sub, path, "length");
    if (l.type == VT_LOOP_DISTANCE) {
        if (!x) return failf(c, sub, "missing (a distance loop needs length > 0)");
        if (num(c, x, sub, &l.length)) return -1;
        if (!(l.length > 0)) return failf(c, sub, "must be > 0 (got %g)", l.length);
    } else if (x) {
        return failf(c, sub, "only a distance loop has a length");
    }
    vt_error e2;
    if (vt__builder_add_loop(b, &l, &e2) < 0) {
        c->st = vt__fail(c->err, e2.code, "%s: %s", c->src, e2.msg);
        return -1;
    }
    return 0;
}

static int parse_simulate(ctx *c, vt_builder *b, const cJSON *o) {
    static const char *const keys[] = {"t_end", "dt", "integrator", "rtol", "atol", "stabilization",
                                       "output_every", NULL};
    if (check_keys(c, o, "simulate", keys)) return -1;
    vt_sim_desc *s = &b->sim;
    s->present = 1;
    s->t_end = 1; s->dt = 1e-3; s->rtol = 1e-8; s->atol = 1e-10; s->output_every = 1;
    snprintf(s->integrator, sizeof s->integrator, "rk4");
    snprintf(s->stab_method, sizeof s->stab_method, "none");
    static const char *const pos[] = {"t_end", "dt", "rtol", "atol"};
    double *dst[] = {&s->t_end, &s->dt, &s->rtol, &s->atol};
    for (int k = 0; k < 4; k++) {
        const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, pos[k]);
        if (!x) continue;
        char sub[PATH_MAX_];
        subpath(sub, "simulate", pos[k]);
        if (num(c, x, sub, dst[k])) return -1;
        if (!(*dst[k] > 0)) return failf(c, sub, "must be > 0 (got %g)", *dst[k]);
    }
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, "integrator");
    if (x) {
        const char *name = NULL;
        if (string_of(c, x, "simulate.integrator", &name)) return -1;
        /* the integrators' own table decides, so that a name the scene accepts is one that runs */
        if (vt_integrator_from_name(name) < 0)
            return failf(c, "simulate.integrator",
                         "unknown integrator '%s' (euler, symplectic-euler, rk4, dopri5, implicit or bdf)", name);
        snprintf(s->integrator, sizeof s->integrator, "%s", name);
    }
    if ((x = cJSON_GetObjectItemCaseSensitive(o, "output_every"))) {
        double v;
        if (num(c, x, "simulate.output_every", &v)) return -1;
        if (v < 1 || v != floor(v) || v > 1e9)
            return failf(c, "simulate.output_every", "must be a positive integer (got %g)", v);
        s->output_every = (int)v;
    }
    if ((x = cJSON_GetObjectItemCaseSensitive(o, "stabilization"))) {
        static const char *const skeys[] = {"method", "alpha", "beta", NULL};
        if (check_keys(c, x, "simulate.stabilization", skeys)) return -1;
        const cJSON *m = cJSON_GetObjectItemCaseSensitive(x, "method");
        if (!m) return failf(c, "simulate.stabilization.method", "missing (none, baumgarte, projection)");
        const char *name = NULL;
        if (string_of(c, m, "simulate.stabilization.method", &name)) return -1;
        if (strcmp(name, "none") && strcmp(name, "baumgarte") && strcmp(name, "projection"))
            return failf(c, "simulate.stabilization.method", "unknown method '%s' (none, baumgarte, projection)", name);
        snprintf(s->stab_method, sizeof s->stab_method, "%s", name);
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(x, "alpha"), *bb = cJSON_GetObjectItemCaseSensitive(x, "beta");
        if (a && num(c, a, "simulate.stabilization.alpha", &s->alpha)) return -1;
        if (bb && num(c, bb, "simulate.stabilization.beta", &s->beta)) return -1;
        if (s->alpha < 0 || s->beta < 0) return failf(c, "simulate.stabilization", "alpha and beta must be >= 0");
    }
    return 0;
}

static void line_col(const char *text, size_t off, int *line, int *col) {
    *line = 1; *col = 1;
    for (size_t k = 0; k < off && text[k]; k++) {
        if (text[k] == '\n') { (*line)++; *col = 1; }
        else (*col)++;
    }
}

/* the offset of an escaped NUL (\u0000) in the text, or -1: cJSON would decode it and cut the
 * string short there, silently. Outside strings a backslash is malformed JSON anyway. */
static long escaped_nul(const char *text, size_t len) {
    for (size_t k = 0; k + 6 <= len; k++) {
        if (text[k] != '\\') continue;
        size_t run = 0;
        while (k + run < len && text[k + run] == '\\') run++;
        size_t u = k + run - 1; /* the last backslash of the run escapes what follows */
        k += run - 1;
        if (run % 2 == 0 || u + 6 > len) continue;
        if ((text[u + 1] == 'u' || text[u + 1] == 'U') && text[u + 2] == '0' && text[u + 3] == '0' && text[u + 4] == '0' &&
            text[u + 5] == '0')
            return (long)u;
    }
    return -1;
}

vt_status vt_scene_parse(const char *text, size_t len, const char *source, vt_builder **out, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    *out = NULL;
    ctx c = {source ? source : "<scene>", err, VT_OK};
    if (len > (size_t)VT_MAX_INPUT_BYTES)
        return vt__fail(err, VT_E_INPUT, "%s: larger than %ld MiB (the limit for a scene)", c.src, VT_MAX_INPUT_BYTES >> 20);
    long nul = escaped_nul(text, len);
    if (nul >= 0) {
        int line, col;
        line_col(text, (size_t)nul, &line, &col);
        return vt__fail(err, VT_E_INPUT, "%s: line %d, column %d: \\u0000 in a string (names and strings cannot hold NUL)",
                        c.src, line, col);
    }
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(text, len, &end, 0);
    if (!root) {
        int line, col;
        size_t off = end && end >= text ? (size_t)(end - text) : 0;
        line_col(text, off, &line, &col);
        return vt__fail(err, VT_E_INPUT, "%s: line %d, column %d: malformed JSON", c.src, line, col);
    }
    /* trailing garbage after the document */
    for (const char *p = end; p && (size_t)(p - text) < len && *p; p++)
        if (*p != ' ' && *p != '\n' && *p != '\r' && *p != '\t') {
            int line, col;
            line_col(text, (size_t)(p - text), &line, &col);
            cJSON_Delete(root);
            return vt__fail(err, VT_E_INPUT, "%s: line %d, column %d: malformed JSON (text after the document)",
                            c.src, line, col);
        }
    vt_builder *b = vt_builder_create();
    if (!b) { cJSON_Delete(root); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    static const char *const keys[] = {"name", "gravity", "effects", "bodies", "loops", "simulate", NULL};
    int bad = 0;
    if (!cJSON_IsObject(root)) bad = failf(&c, "(document)", "expected an object, got %s", type_name(root));
    if (!bad) bad = check_keys(&c, root, "", keys);
    const cJSON *x;
    if (!bad && (x = cJSON_GetObjectItemCaseSensitive(root, "name"))) {
        const char *s = NULL;
        if (!(bad = string_of(&c, x, "name", &s))) vt_builder_set_name(b, s);
    }
    if (!bad) bad = opt_vec(&c, root, "", "gravity", 3, b->gravity);
    if (!bad && (x = cJSON_GetObjectItemCaseSensitive(root, "effects"))) {
        if (!cJSON_IsObject(x)) bad = failf(&c, "effects", "expected an object, got %s", type_name(x));
        for (const cJSON *e = bad ? NULL : x->child; e && !bad; e = e->next) {
            char sub[PATH_MAX_];
            subpath(sub, "effects", e->string);
            int bit = vt_effect_from_name(e->string);
            if (!bit) bad = failf(&c, sub, "unknown effect (gravity, velocity, flex, springs, loops, applied)");
            else if (!cJSON_IsBool(e)) bad = failf(&c, sub, "expected a boolean, got %s", type_name(e));
            else {
                for (const cJSON *f = x->child; f != e; f = f->next)
                    if (strcmp(f->string, e->string) == 0) bad = failf(&c, sub, "field given twice");
                if (!bad) vt_builder_set_effect(b, bit, cJSON_IsTrue(e));
            }
        }
    }
    const cJSON *bodies = bad ? NULL : cJSON_GetObjectItemCaseSensitive(root, "bodies");
    if (!bad && !bodies) bad = failf(&c, "bodies", "missing");
    if (!bad && !cJSON_IsArray(bodies)) bad = failf(&c, "bodies", "expected an array, got %s", type_name(bodies));
    if (!bad && cJSON_GetArraySize(bodies) < 1) bad = failf(&c, "bodies", "at least one body is required");
    int nb = bad ? 0 : cJSON_GetArraySize(bodies);
    int *node_modes = nb ? calloc((size_t)nb, sizeof(int)) : NULL;
    if (nb && !node_modes) bad = -1, c.st = vt__fail(err, VT_E_NOMEM, "out of memory");
    int i = 0;
    for (const cJSON *o = bad ? NULL : bodies->child; o && !bad; o = o->next, i++) {
        char path[PATH_MAX_];
        snprintf(path, sizeof path, "bodies[%d]", i);
        if (!cJSON_IsObject(o)) bad = failf(&c, path, "expected an object, got %s", type_name(o));
        else bad = parse_body(&c, b, o, i, &node_modes[i]);
    }
    /* a node needs a modal parent */
    for (i = 0; !bad && i < nb; i++) {
        if (!node_modes[i]) continue;
        const char *p = b->bodies[i].d.parent;
        const int pi = vt__builder_find(b, p);
        char path[PATH_MAX_];
        snprintf(path, sizeof path, "bodies[%d].joint.node", i);
        if (pi < 0 || b->bodies[pi].nm == 0)
            bad = failf(&c, path, "the parent '%s' has no flex (an attachment node needs a modal parent)", p);
        else if (b->bodies[pi].nm != node_modes[i])
            bad = failf(&c, path, "Phi and Psi have %d columns, the parent '%s' has %d modes", node_modes[i], p,
                        b->bodies[pi].nm);
    }
    free(node_modes);
    if (!bad && (x = cJSON_GetObjectItemCaseSensitive(root, "loops"))) {
        if (!cJSON_IsArray(x)) bad = failf(&c, "loops", "expected an array, got %s", type_name(x));
        i = 0;
        for (const cJSON *o = bad ? NULL : x->child; o && !bad; o = o->next, i++) {
            char path[PATH_MAX_];
            snprintf(path, sizeof path, "loops[%d]", i);
            if (!cJSON_IsObject(o)) bad = failf(&c, path, "expected an object, got %s", type_name(o));
            else bad = parse_loop(&c, b, o, i);
        }
        /* loop ends must exist: checked here so that a bad scene is an input error */
        for (int l = 0; !bad && l < b->nloops; l++)
            for (int e = 0; e < 2 && !bad; e++) {
                const char *s = b->loops[l].body[e];
                const int found = strcmp(s, "world") == 0 || vt__builder_find(b, s) >= 0;
                if (!found) {
                    char path[PATH_MAX_];
                    snprintf(path, sizeof path, "loops[%d].%s.body", l, e ? "b" : "a");
                    bad = failf(&c, path, "unknown body '%s'", s);
                }
            }
    }
    if (!bad && (x = cJSON_GetObjectItemCaseSensitive(root, "simulate"))) bad = parse_simulate(&c, b, x);
    cJSON_Delete(root);
    if (bad) {
        vt_builder_free(b);
        return c.st != VT_OK ? c.st : VT_E_INPUT;
    }
    *out = b;
    return VT_OK;
}


vt_status vt_scene_load(const char *path, vt_builder **out, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    *out = NULL;
    size_t len = 0;
    char *buf = vt__read_file(path, &len, err);
    if (!buf) return err->code;
    if (strlen(buf) != len) { free(buf); return vt__fail(err, VT_E_INPUT, "%s: contains a NUL byte (not a JSON text)", path); }
    vt_status st = vt_scene_parse(buf, len, path, out, err);
    free(buf);
    return st;
}

/* ---- writing: (vt_builder) => scene JSON, so that a URDF (or a system built in code) becomes a
 * scene file. Numbers with 17 significant digits: reading it back gives the same doubles. ---- */
static void wstr(vt_strbuf *b, const char *s) {
    vt__sput(b, "\"");
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') vt__sput(b, "\\%c", c);
        else if (c < 0x20) vt__sput(b, "\\u%04x", c);
        else vt__sput(b, "%c", c);
    }
    vt__sput(b, "\"");
}

char *vt_builder_to_json(const vt_builder *bl) {
    vt_strbuf b = {0};
    static const char *const loop_types[] = {"ball", "hinge", "weld", "distance"};
    vt__sput(&b, "{\n \"name\": ");
    wstr(&b, bl->name ? bl->name : "");
    vt__sput(&b, ",\n \"gravity\": ");
    vt__sputv(&b, bl->gravity, 3);
    vt__sput(&b, ",\n \"effects\": {");
    for (int k = 0; k < 6; k++) vt__sput(&b, "%s\"%s\": %s", k ? ", " : "", vt_effect_name(1 << k), (bl->effects >> k) & 1 ? "true" : "false");
    vt__sput(&b, "},\n \"bodies\": [");
    for (int i = 0; i < bl->nbodies; i++) {
        const vt_body_desc *d = &bl->bodies[i].d;
        int nq = vt_joint_type_nq(d->joint, d->nprim), nv = vt_joint_type_nv(d->joint, d->nprim);
        vt__sput(&b, "%s\n  {\"name\": ", i ? "," : "");
        wstr(&b, d->name);
        vt__sput(&b, ", \"mass\": %.17g, \"com\": ", d->mass);
        vt__sputv(&b, d->com, 3);
        vt__sput(&b, ", \"inertia\": ");
        vt__sputv(&b, d->inertia, 6);
        vt_error e;
        if (vt__check_inertia(d->inertia, "", &e) != VT_OK) vt__sput(&b, ", \"inertia_unchecked\": true");
        vt__sput(&b, ", \"force\": ");
        vt__sputv(&b, d->force, 3);
        vt__sput(&b, ", \"torque\": ");
        vt__sputv(&b, d->torque, 3);
        vt__sput(&b, ",\n   \"joint\": {\"type\": \"%s\", \"parent\": ", vt_joint_type_name(d->joint));
        wstr(&b, d->parent);
        vt__sput(&b, ", \"origin\": {\"xyz\": ");
        vt__sputv(&b, d->origin_xyz, 3);
        vt__sput(&b, ", \"rpy\": ");
        vt__sputv(&b, d->origin_rpy, 3);
        vt__sput(&b, "}");
        if (d->joint == VT_JOINT_REVOLUTE || d->joint == VT_JOINT_PRISMATIC || d->joint == VT_JOINT_CYLINDRICAL) {
            vt__sput(&b, ", \"axis\": ");
            vt__sputv(&b, d->axis, 3);
        } else if (d->joint == VT_JOINT_UNIVERSAL) {
            vt__sput(&b, ", \"axis1\": ");
            vt__sputv(&b, d->axis, 3);
            vt__sput(&b, ", \"axis2\": ");
            vt__sputv(&b, d->axis2, 3);
        } else if (d->joint == VT_JOINT_COMPOUND) {
            vt__sput(&b, ", \"primitives\": [");
            for (int k = 0; k < d->nprim; k++) {
                vt__sput(&b, "%s{\"kind\": \"%s\", \"axis\": ", k ? ", " : "", d->prim_kind[k] == VT_PRIM_ROTATION ? "rotation" : "translation");
                vt__sputv(&b, d->prim_axis[k], 3);
                vt__sput(&b, "}");
            }
            vt__sput(&b, "]");
        }
        if (nq) {
            vt__sput(&b, ", \"q\": ");
            vt__sputv(&b, d->q, nq);
            vt__sput(&b, ", \"v\": ");
            vt__sputv(&b, d->v, nv);
            vt__sput(&b, ", \"tau\": ");
            vt__sputv(&b, d->tau, nv);
        }
        if (nq && d->joint != VT_JOINT_SPHERICAL && d->joint != VT_JOINT_FREE) {
            vt__sput(&b, ", \"spring\": {\"k\": ");
            vt__sputv(&b, d->spring_k, nq);
            vt__sput(&b, ", \"d\": ");
            vt__sputv(&b, d->spring_d, nq);
            vt__sput(&b, ", \"q_ref\": ");
            vt__sputv(&b, d->spring_qref, nq);
            vt__sput(&b, "}");
        }
        const vt_body_rec *R = &bl->bodies[i];
        if (R->node_m) {
            vt__sput(&b, ", \"node\": {\"Phi\": ");
            vt__sputm(&b, R->node, 3, R->node_m);
            vt__sput(&b, ", \"Psi\": ");
            vt__sputm(&b, R->node + 3 * R->node_m, 3, R->node_m);
            vt__sput(&b, "}");
        }
        vt__sput(&b, "}");
        if (R->nm) {
            const int m = R->nm;
            const double *f = R->flex;
            vt__sput(&b, ",\n   \"flex\": {\"Pt\": ");
            vt__sputm(&b, f + VT_FLEX_PT(m), 3, m);
            vt__sput(&b, ", \"Pr\": ");
            vt__sputm(&b, f + VT_FLEX_PR(m), 3, m);
            vt__sput(&b, ", \"Mee\": ");
            vt__sputm(&b, f + VT_FLEX_MEE(m), m, m);
            vt__sput(&b, ", \"Kee\": ");
            vt__sputm(&b, f + VT_FLEX_KEE(m), m, m);
            vt__sput(&b, ", \"Dee\": ");
            vt__sputm(&b, f + VT_FLEX_DEE(m), m, m);
            vt__sput(&b, ", \"eta\": ");
            vt__sputv(&b, f + VT_FLEX_ETA(m), m);
            vt__sput(&b, ", \"etad\": ");
            vt__sputv(&b, f + VT_FLEX_ETAD(m), m);
            vt__sput(&b, "}");
        }
        vt__sput(&b, "}");
    }
    vt__sput(&b, "\n ]");
    if (bl->nloops) {
        vt__sput(&b, ",\n \"loops\": [");
        for (int l = 0; l < bl->nloops; l++) {
            const vt_loop_desc *L = &bl->loops[l];
            vt__sput(&b, "%s\n  {\"name\": ", l ? "," : "");
            wstr(&b, L->name);
            vt__sput(&b, ", \"type\": \"%s\"", loop_types[L->type]);
            for (int e = 0; e < 2; e++) {
                vt__sput(&b, ", \"%s\": {\"body\": ", e ? "b" : "a");
                wstr(&b, L->body[e]);
                vt__sput(&b, ", \"xyz\": ");
                vt__sputv(&b, L->xyz[e], 3);
                vt__sput(&b, ", \"rpy\": ");
                vt__sputv(&b, L->rpy[e], 3);
                vt__sput(&b, "}");
            }
            if (L->type == VT_LOOP_DISTANCE) vt__sput(&b, ", \"length\": %.17g", L->length);
            vt__sput(&b, "}");
        }
        vt__sput(&b, "\n ]");
    }
    vt__sput(&b, "\n}\n");
    if (b.oom) { free(b.s); return NULL; }
    return b.s;
}

/* ---- state files (`vtdyn accel --state`): {"q": [...], "v": [...], "tau": [...]}, each optional,
 * in the layout's order. All or nothing: the data changes only when the whole file is valid. ---- */
vt_status vt_state_parse(const vt_model *m, vt_data *d, const char *text, size_t len, const char *source, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!m || !d || !text) return vt__fail(err, VT_E_INPUT, "vt_state_parse: NULL %s", !m ? "model" : !d ? "data" : "text");
    ctx c = {source ? source : "<state>", err, VT_OK};
    if (len > (size_t)VT_MAX_INPUT_BYTES) return vt__fail(err, VT_E_INPUT, "%s: larger than the input limit", c.src);
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(text, len, &end, 0);
    if (!root || !cJSON_IsObject(root)) {
        cJSON_Delete(root);
        return vt__fail(err, VT_E_INPUT, "%s: malformed state (a JSON object {\"q\", \"v\", \"tau\"} expected)", c.src);
    }
    static const char *const keys[] = {"q", "v", "tau", NULL};
    const int nq = m->nq, nv = m->nv;
    double *q = malloc(sizeof(double) * (size_t)(nq + 2 * nv + 1));
    if (!q) { cJSON_Delete(root); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    double *v = q + nq, *tau = v + nv;
    memcpy(q, d->q, sizeof(double) * (size_t)nq);
    memcpy(v, d->v, sizeof(double) * (size_t)nv);
    memcpy(tau, d->tau, sizeof(double) * (size_t)nv);
    /* the scene's own vectors: exactly the layout's length, every number finite */
    int bad = check_keys(&c, root, "", keys) || opt_vec(&c, root, "", "q", nq, q) || opt_vec(&c, root, "", "v", nv, v) ||
              opt_vec(&c, root, "", "tau", nv, tau);
    cJSON_Delete(root);
    /* quaternions: within 1e-6 of unit norm, then normalised (as in a scene) */
    int at;
    const char *joint;
    double norm;
    if (!bad && vt__check_quaternions(m, q, &at, &joint, &norm)) {
        vt__fail(err, VT_E_INPUT, "%s: q[%d]: quaternion of joint '%s' has norm %.9g (not within 1e-6 of 1)", c.src, at, joint,
                 norm);
        bad = 1;
    }
    if (!bad) {
        memcpy(d->q, q, sizeof(double) * (size_t)nq);
        memcpy(d->v, v, sizeof(double) * (size_t)nv);
        memcpy(d->tau, tau, sizeof(double) * (size_t)nv);
    }
    free(q);
    return bad ? err->code : VT_OK;
}

vt_status vt_state_load(const vt_model *m, vt_data *d, const char *path, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (!path) return vt__fail(err, VT_E_INPUT, "vt_state_load: NULL path");
    size_t len = 0;
    char *text = vt__read_file(path, &len, err);
    if (!text) return err->code;
    vt_status st = vt_state_parse(m, d, text, len, path, err);
    free(text);
    return st;
}
