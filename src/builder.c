/* Building and validating a system in code: (descriptions) => vt_builder. Nothing is computed
 * here; every error names the body and the field. */
#include "internal.h"
#include <lapacke.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void vt_body_desc_init(vt_body_desc *d) {
    memset(d, 0, sizeof *d);
    d->joint = VT_JOINT_FIXED;
    d->axis[2] = 1;
    d->axis2[2] = 1;
    for (int k = 0; k < 6; k++) d->prim_axis[k][2] = 1;
}

vt_builder *vt_builder_create(void) {
    vt_builder *b = calloc(1, sizeof *b);
    if (!b) return NULL;
    b->gravity[2] = -9.81;
    b->effects = VT_EFFECT_ALL;
    return b;
}

static void free_rec(vt_body_rec *r) {
    free(r->flex);
    free(r->node);
    free((char *)r->d.name);
    free((char *)r->d.joint_name);
    free((char *)r->d.parent);
}

int vt__builder_find(const vt_builder *b, const char *s) {
    return b->nbodies ? vt__map_find(&b->names, &b->bodies[0].d.name, sizeof(vt_body_rec), s) : -1;
}

void vt_builder_free(vt_builder *b) {
    if (!b) return;
    free(b->names.slot);
    for (int i = 0; i < b->nbodies; i++) free_rec(&b->bodies[i]);
    for (int i = 0; i < b->nloops; i++) {
        free(b->loops[i].name);
        free(b->loops[i].body[0]);
        free(b->loops[i].body[1]);
    }
    free(b->bodies);
    free(b->loops);
    free(b->name);
    free(b->warnings);
    free(b);
}

void vt_builder_set_name(vt_builder *b, const char *name) {
    free(b->name);
    b->name = vt__strdup(name);
}

void vt_builder_set_gravity(vt_builder *b, const double g[3]) {
    memcpy(b->gravity, g, sizeof b->gravity);
}

void vt_builder_set_effect(vt_builder *b, int bits, int on) {
    if (on) b->effects |= bits & VT_EFFECT_ALL;
    else b->effects &= ~bits;
}

int vt_builder_effects(const vt_builder *b) { return b->effects; }
const char *vt_builder_warnings(const vt_builder *b) { return b->warnings ? b->warnings : ""; }

void vt__builder_warn(vt_builder *b, const char *fmt, ...) {
    char line[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    size_t old = b->warnings ? strlen(b->warnings) : 0, add = strlen(line);
    char *p = realloc(b->warnings, old + add + 2);
    if (!p) return;
    memcpy(p + old, line, add);
    p[old + add] = '\n';
    p[old + add + 1] = 0;
    b->warnings = p;
}
void vt_builder_set_grain(vt_builder *b, int grain) { b->grain = grain > 0 ? grain : 0; }
void vt_builder_set_rank_tol(vt_builder *b, double tol) { b->rank_tol = tol > 0 ? tol : 0; }
int vt_builder_nbodies(const vt_builder *b) { return b->nbodies; }

int vt__builder_add_body_at(vt_builder *b, const vt_body_desc *d, const char *where, vt_error *err) {
    if (vt__validate_body(d, where, b->lenient, err) != VT_OK) return -1;
    const int dup = vt__builder_find(b, d->name);
    if (dup >= 0) {
        vt__fail(err, VT_E_INPUT, "%s.name: duplicate name '%s' (also bodies[%d])", where, d->name, dup);
        return -1;
    }
    if (b->nbodies == b->cap) {
        int cap = b->cap ? 2 * b->cap : 16;
        vt_body_rec *p = realloc(b->bodies, (size_t)cap * sizeof *p);
        if (!p) { vt__fail(err, VT_E_NOMEM, "out of memory"); return -1; }
        b->bodies = p;
        b->cap = cap;
    }
    vt_body_rec *r = &b->bodies[b->nbodies];
    memset(r, 0, sizeof *r);
    r->d = *d;
    r->d.name = vt__strdup(d->name);
    r->d.joint_name = vt__strdup(d->joint_name ? d->joint_name : d->name);
    r->d.parent = vt__strdup(d->parent ? d->parent : "world");
    if (!r->d.name || !r->d.joint_name || !r->d.parent) {
        free_rec(r);
        vt__fail(err, VT_E_NOMEM, "out of memory");
        return -1;
    }
    if (vt__map_add(&b->names, &b->bodies[0].d.name, sizeof(vt_body_rec), b->nbodies)) {
        free_rec(r);
        vt__fail(err, VT_E_NOMEM, "out of memory");
        return -1;
    }
    return b->nbodies++;
}

int vt_builder_add_body(vt_builder *b, const vt_body_desc *d, vt_error *err) {
    if (!b || !d) { vt__fail(err, VT_E_INPUT, "vt_builder_add_body: NULL %s", b ? "description" : "builder"); return -1; }
    char where[160];
    snprintf(where, sizeof where, "body '%.100s'", d->name ? d->name : "");
    /* vt_body_desc_init leaves q zero whatever the joint: from code, an all-zero quaternion is the
     * identity (a scene's must be given, scene-format.md) */
    vt_body_desc dd = *d;
    double *qt = dd.joint == VT_JOINT_SPHERICAL ? dd.q : dd.joint == VT_JOINT_FREE ? dd.q + 3 : NULL;
    if (qt && qt[0] == 0 && qt[1] == 0 && qt[2] == 0 && qt[3] == 0) qt[0] = 1;
    return vt__builder_add_body_at(b, &dd, where, err);
}

/* smallest eigenvalue of a symmetric n x n matrix and its relative asymmetry; 0 on success */
static int sym_eig_min(int n, const double *A, double *lmin, double *asym) {
    double *W = malloc((size_t)n * n * sizeof(double)), *ev = malloc((size_t)n * sizeof(double));
    if (!W || !ev) { free(W); free(ev); return -1; }
    *asym = 0;
    double scale = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            W[i * n + j] = A[i * n + j];
            double e = fabs(A[i * n + j] - A[j * n + i]);
            if (e > *asym) *asym = e;
            if (fabs(A[i * n + j]) > scale) scale = fabs(A[i * n + j]);
        }
    *asym = scale > 0 ? *asym / scale : *asym;
    int info = LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'N', 'U', n, W, n, ev);
    *lmin = info == 0 ? ev[0] : NAN;
    double lmax = info == 0 ? ev[n - 1] : NAN;
    if (lmax > 0 && *lmin < 0 && *lmin > -1e-12 * lmax) *lmin = 0;
    free(W); free(ev);
    return info;
}

static int all_finite(const double *x, int n) {
    for (int k = 0; k < n; k++)
        if (!isfinite(x[k])) return 0;
    return 1;
}

vt_status vt__builder_set_flex_at(vt_builder *b, int body, int m, const double *Pt, const double *Pr,
                                  const double *Mee, const double *Kee, const double *Dee, const double *eta,
                                  const double *etad, const char *where, vt_error *err) {
    if (body < 0 || body >= b->nbodies) return vt__fail(err, VT_E_INPUT, "%s: no body %d", where, body);
    if (m < 1 || m > VT_MAX_MODES)
        return vt__fail(err, VT_E_INPUT, "%s: %d modes (1 to %d are supported)", where, m, VT_MAX_MODES);
    if (!Pt || !Pr || !Kee) return vt__fail(err, VT_E_INPUT, "%s: Pt, Pr and Kee are required", where);
    double *f = calloc((size_t)VT_FLEX_SIZE(m), sizeof(double));
    if (!f) return vt__fail(err, VT_E_NOMEM, "out of memory");
    memcpy(f + VT_FLEX_PT(m), Pt, sizeof(double) * 3 * (size_t)m);
    memcpy(f + VT_FLEX_PR(m), Pr, sizeof(double) * 3 * (size_t)m);
    for (int i = 0; i < m; i++) f[VT_FLEX_MEE(m) + i * m + i] = 1;
    if (Mee) memcpy(f + VT_FLEX_MEE(m), Mee, sizeof(double) * (size_t)(m * m));
    memcpy(f + VT_FLEX_KEE(m), Kee, sizeof(double) * (size_t)(m * m));
    if (Dee) memcpy(f + VT_FLEX_DEE(m), Dee, sizeof(double) * (size_t)(m * m));
    if (eta) memcpy(f + VT_FLEX_ETA(m), eta, sizeof(double) * (size_t)m);
    if (etad) memcpy(f + VT_FLEX_ETAD(m), etad, sizeof(double) * (size_t)m);
    static const char *const names[] = {"Pt", "Pr", "Mee", "Kee", "Dee", "eta", "etad"};
    const int off[] = {VT_FLEX_PT(m), VT_FLEX_PR(m), VT_FLEX_MEE(m), VT_FLEX_KEE(m), VT_FLEX_DEE(m), VT_FLEX_ETA(m),
                       VT_FLEX_ETAD(m), VT_FLEX_SIZE(m)};
    for (int t = 0; t < 7; t++)
        if (!all_finite(f + off[t], off[t + 1] - off[t])) {
            free(f);
            return vt__fail(err, VT_E_INPUT, "%s.%s: not finite", where, names[t]);
        }
    for (int t = 0; t < 3; t++) {
        double lmin, asym;
        const char *nm = names[2 + t];
        if (sym_eig_min(m, f + off[2 + t], &lmin, &asym)) {
            free(f);
            return vt__fail(err, VT_E_INPUT, "%s.%s: cannot be analysed", where, nm);
        }
        vt_status st = VT_OK;
        if (asym > 1e-12) st = vt__fail(err, VT_E_INPUT, "%s.%s: not symmetric", where, nm);
        else if (t == 0 && !(lmin > 0))
            st = vt__fail(err, VT_E_INPUT, "%s.%s: modal mass not positive definite (eigenvalue %.6g)", where, nm, lmin);
        else if (t > 0 && lmin < 0)
            st = vt__fail(err, VT_E_INPUT, "%s.%s: %s eigenvalue %.6g", where, nm,
                          t == 1 ? "negative stiffness" : "negative damping", lmin);
        if (st != VT_OK) { free(f); return st; }
    }
    vt_body_rec *r = &b->bodies[body];
    free(r->flex);
    r->flex = f;
    r->nm = m;
    return VT_OK;
}

vt_status vt__builder_set_node_at(vt_builder *b, int body, int m, const double *Phi, const double *Psi,
                                  const char *where, vt_error *err) {
    if (body < 0 || body >= b->nbodies) return vt__fail(err, VT_E_INPUT, "%s: no body %d", where, body);
    if (m < 1 || m > VT_MAX_MODES) return vt__fail(err, VT_E_INPUT, "%s: %d modes", where, m);
    double *f = calloc(6 * (size_t)m, sizeof(double));
    if (!f) return vt__fail(err, VT_E_NOMEM, "out of memory");
    if (Phi) memcpy(f, Phi, sizeof(double) * 3 * (size_t)m);
    if (Psi) memcpy(f + 3 * m, Psi, sizeof(double) * 3 * (size_t)m);
    if (!all_finite(f, 6 * m)) { free(f); return vt__fail(err, VT_E_INPUT, "%s: Phi, Psi: not finite", where); }
    vt_body_rec *r = &b->bodies[body];
    free(r->node);
    r->node = f;
    r->node_m = m;
    return VT_OK;
}

static const char *body_where(const vt_builder *b, int body, const char *what, char *buf, size_t n) {
    snprintf(buf, n, "body '%.100s'.%s", body >= 0 && body < b->nbodies ? b->bodies[body].d.name : "?", what);
    return buf;
}

vt_status vt_builder_set_flex(vt_builder *b, int body, int m, const double *Pt, const double *Pr, const double *Mee,
                              const double *Kee, const double *Dee, const double *eta, const double *etad,
                              vt_error *err) {
    char w[160];
    return vt__builder_set_flex_at(b, body, m, Pt, Pr, Mee, Kee, Dee, eta, etad,
                                   body_where(b, body, "flex", w, sizeof w), err);
}

vt_status vt_builder_set_node(vt_builder *b, int body, int m, const double *Phi, const double *Psi, vt_error *err) {
    char w[160];
    return vt__builder_set_node_at(b, body, m, Phi, Psi, body_where(b, body, "joint.node", w, sizeof w), err);
}

int vt__builder_add_loop(vt_builder *b, const vt_loop_desc *l, vt_error *err) {
    if (b->nloops == b->loopcap) {
        int cap = b->loopcap ? 2 * b->loopcap : 8;
        vt_loop_desc *p = realloc(b->loops, (size_t)cap * sizeof *p);
        if (!p) { vt__fail(err, VT_E_NOMEM, "out of memory"); return -1; }
        b->loops = p;
        b->loopcap = cap;
    }
    vt_loop_desc *r = &b->loops[b->nloops];
    *r = *l;
    r->name = vt__strdup(l->name ? l->name : "");
    r->body[0] = vt__strdup(l->body[0] ? l->body[0] : "world");
    r->body[1] = vt__strdup(l->body[1] ? l->body[1] : "world");
    return b->nloops++;
}

int vt_builder_add_loop(vt_builder *b, const char *name, const char *type, const char *body_a, const double xyz_a[3],
                        const double rpy_a[3], const char *body_b, const double xyz_b[3], const double rpy_b[3],
                        double length, vt_error *err) {
    static const char *const types[] = {"ball", "hinge", "weld", "distance"};
    char why[96];
    if (name && vt__check_name(name, why, sizeof why)) { vt__fail(err, VT_E_INPUT, "loop name: %s", why); return -1; }
    vt_loop_desc l;
    memset(&l, 0, sizeof l);
    l.type = -1;
    for (int t = 0; t < 4; t++)
        if (type && strcmp(type, types[t]) == 0) l.type = t;
    if (l.type < 0) { vt__fail(err, VT_E_INPUT, "loop '%s': unknown type '%s'", name ? name : "", type ? type : ""); return -1; }
    if (l.type == VT_LOOP_DISTANCE && !(length > 0)) {
        vt__fail(err, VT_E_INPUT, "loop '%s': a distance loop needs length > 0", name ? name : "");
        return -1;
    }
    l.name = (char *)name;
    l.body[0] = (char *)body_a;
    l.body[1] = (char *)body_b;
    for (int c = 0; c < 3; c++) {
        l.xyz[0][c] = xyz_a ? xyz_a[c] : 0; l.rpy[0][c] = rpy_a ? rpy_a[c] : 0;
        l.xyz[1][c] = xyz_b ? xyz_b[c] : 0; l.rpy[1][c] = rpy_b ? rpy_b[c] : 0;
    }
    l.length = length;
    return vt__builder_add_loop(b, &l, err);
}

int vt_builder_sim_options(const vt_builder *b, vt_sim_options *o, double *t_end, int *output_every) {
    const vt_sim_desc *s = &b->sim;
    memset(o, 0, sizeof *o);
    o->method = VT_INT_RK4;
    o->dt = 1e-3;
    o->rtol = 1e-8;
    o->atol = 1e-10;
    *t_end = 1;
    *output_every = 1;
    if (!s->present) return 0;
    int m = vt_integrator_from_name(s->integrator);
    if (m >= 0) o->method = (vt_integrator)m;
    o->dt = s->dt;
    o->rtol = s->rtol;
    o->atol = s->atol;
    o->stabilization = !strcmp(s->stab_method, "baumgarte") ? 1 : !strcmp(s->stab_method, "projection") ? 2 : 0;
    o->alpha = s->alpha;
    o->beta = s->beta;
    *t_end = s->t_end;
    *output_every = s->output_every;
    return 1;
}

/* ---- named parameters (ensemble overrides, docs/sweep.md) -------------------------------------
 * "gravity[k]", "BODY.mass", "BODY.com[k]", "BODY.inertia[k]", "JOINT.spring_k[k]",
 * "JOINT.spring_d[k]", "JOINT.spring_qref[k]"; [k] may be left off for a joint of one coordinate.
 * The name splits at its last '.', so body and joint names may hold dots. */
vt_status vt__param_resolve(const vt_builder *b, const char *name, vt_param *p, vt_error *err) {
    if (!b || !name || !p) return vt__fail(err, VT_E_INPUT, "vt_builder_set_param: NULL %s", !b ? "builder" : !name ? "name" : "parameter");
    static const char *const fields[] = {"mass", "com", "inertia", "spring_k", "spring_d", "spring_qref", NULL};
    static const int sizes[] = {1, 3, 6, 0, 0, 0};
    memset(p, 0, sizeof *p);
    const char *dot = strrchr(name, '.');
    const char *field = dot ? dot + 1 : name;
    char fname[32];
    size_t flen = strcspn(field, "[");
    if (flen >= sizeof fname) flen = sizeof fname - 1;
    memcpy(fname, field, flen);
    fname[flen] = 0;
    int index = -1;
    if (field[flen] == '[') {
        char *end;
        long k = strtol(field + flen + 1, &end, 10);
        if (end == field + flen + 1 || strcmp(end, "]") != 0 || k < 0 || k > 5)
            return vt__fail(err, VT_E_INPUT, "parameter '%s': expected an index [0..5] after '%s'", name, fname);
        index = (int)k;
    }
    if (!dot) {
        if (strcmp(fname, "gravity") != 0)
            return vt__fail(err, VT_E_INPUT, "parameter '%s': unknown (gravity[k], BODY.mass, BODY.com[k], BODY.inertia[k], "
                            "JOINT.spring_k[k], JOINT.spring_d[k], JOINT.spring_qref[k])", name);
        if (index < 0 || index > 2) return vt__fail(err, VT_E_INPUT, "parameter '%s': gravity needs an index [0..2]", name);
        p->field = VT_PARAM_GRAVITY;
        p->body = -1;
        p->k = index;
        return VT_OK;
    }
    int f = 0;
    while (fields[f] && strcmp(fields[f], fname) != 0) f++;
    if (!fields[f])
        return vt__fail(err, VT_E_INPUT, "parameter '%s': unknown field '%s' (mass, com[k], inertia[k], spring_k[k], "
                        "spring_d[k], spring_qref[k])", name, fname);
    char owner[1100];
    snprintf(owner, sizeof owner, "%.*s", (int)(dot - name < 1024 ? dot - name : 1024), name);
    int body = -1;
    if (sizes[f]) { /* a body's field */
        body = vt__builder_find(b, owner);
        if (body < 0) return vt__fail(err, VT_E_INPUT, "parameter '%s': no body '%s' in the scene", name, owner);
        if (sizes[f] == 1 && index > 0) return vt__fail(err, VT_E_INPUT, "parameter '%s': mass takes no index", name);
        if (sizes[f] > 1 && (index < 0 || index >= sizes[f]))
            return vt__fail(err, VT_E_INPUT, "parameter '%s': %s needs an index [0..%d]", name, fname, sizes[f] - 1);
        if (index < 0) index = 0;
    } else { /* a joint's: the first body whose joint has that name */
        for (int i = 0; i < b->nbodies && body < 0; i++)
            if (strcmp(b->bodies[i].d.joint_name, owner) == 0) body = i;
        if (body < 0) return vt__fail(err, VT_E_INPUT, "parameter '%s': no joint '%s' in the scene", name, owner);
        const vt_body_desc *d = &b->bodies[body].d;
        const int nc = d->joint == VT_JOINT_SPHERICAL || d->joint == VT_JOINT_FREE ? 0 : vt_joint_type_nq(d->joint, d->nprim);
        if (nc == 0)
            return vt__fail(err, VT_E_INPUT, "parameter '%s': joint '%s' (%s) has no scalar coordinates for a spring", name,
                            owner, vt_joint_type_name(d->joint));
        if (index < 0 && nc > 1)
            return vt__fail(err, VT_E_INPUT, "parameter '%s': joint '%s' has %d coordinates: name one ([0..%d])", name, owner,
                            nc, nc - 1);
        if (index < 0) index = 0;
        if (index >= nc)
            return vt__fail(err, VT_E_INPUT, "parameter '%s': joint '%s' has %d coordinate%s", name, owner, nc, nc == 1 ? "" : "s");
    }
    p->field = f + 1;
    p->body = body;
    p->k = index;
    return VT_OK;
}

static double *param_slot(vt_builder *b, const vt_param *p) {
    if (p->field == VT_PARAM_GRAVITY) return &b->gravity[p->k];
    vt_body_desc *d = &b->bodies[p->body].d;
    switch (p->field) {
    case VT_PARAM_MASS: return &d->mass;
    case VT_PARAM_COM: return &d->com[p->k];
    case VT_PARAM_INERTIA: return &d->inertia[p->k];
    case VT_PARAM_SPRING_K: return &d->spring_k[p->k];
    case VT_PARAM_SPRING_D: return &d->spring_d[p->k];
    default: return &d->spring_qref[p->k];
    }
}

double vt__param_get(const vt_builder *b, const vt_param *p) { return *param_slot((vt_builder *)b, p); }
void vt__param_set_raw(vt_builder *b, const vt_param *p, double value) { *param_slot(b, p) = value; }

vt_status vt__param_set(vt_builder *b, const vt_param *p, double value, const char *name, vt_error *err) {
    if (!isfinite(value)) return vt__fail(err, VT_E_INPUT, "parameter '%s': %g is not a finite number", name, value);
    double *slot = param_slot(b, p);
    const double old = *slot;
    *slot = value;
    if (p->field == VT_PARAM_GRAVITY) return VT_OK;
    char where[1200];
    snprintf(where, sizeof where, "parameter '%.1100s'", name);
    if (vt__validate_body(&b->bodies[p->body].d, where, b->lenient, err) != VT_OK) {
        *slot = old;
        return err->code;
    }
    return VT_OK;
}

vt_status vt_builder_set_param(vt_builder *b, const char *name, double value, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    vt_param p;
    if (vt__param_resolve(b, name, &p, err) != VT_OK) return err->code;
    return vt__param_set(b, &p, value, name, err);
}

vt_status vt_builder_get_param(const vt_builder *b, const char *name, double *value, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    vt_param p;
    if (vt__param_resolve(b, name, &p, err) != VT_OK) return err->code;
    if (value) *value = vt__param_get(b, &p);
    return VT_OK;
}
