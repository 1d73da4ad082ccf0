/* The compiled model's queries and the helpers that read the model alone (no data, no stage):
 * what the layers above all share. */
#include "internal.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* R within 1e-11 of a signed permutation (one entry of each row and column near +-1, the others
 * near 0): R set to it exactly, 1; else R untouched, 0. URDF files write quarter and half turns as
 * 1.57079632679 or 3.14159265359, 5e-12 and 2e-13 away from them. */
static int snap_permutation(double R[9]) {
    double S[9];
    int rows[3] = {0, 0, 0}, cols[3] = {0, 0, 0};
    for (int t = 0; t < 9; t++) {
        if (fabs(R[t]) <= 1e-11) S[t] = 0;
        else if (fabs(fabs(R[t]) - 1) <= 1e-11) { S[t] = R[t] > 0 ? 1 : -1; rows[t / 3]++; cols[t % 3]++; }
        else return 0;
    }
    for (int i = 0; i < 3; i++)
        if (rows[i] != 1 || cols[i] != 1) return 0;
    memcpy(R, S, sizeof S);
    return 1;
}

/* the joint's input frame (p0, R0) and what the 1-DOF kernels precompute from it */
void vt__pbody_frame(vt_pbody *P, const double p0[3], const double R0_in[9]) {
    double R0[9];
    memcpy(R0, R0_in, sizeof R0);
    const int perm = (P->kind == VT_K_REV || P->kind == VT_K_PRI || P->kind == VT_K_FIXED) && snap_permutation(R0);
    memcpy(P->p0, p0, sizeof P->p0);
    memcpy(P->R0, R0, sizeof P->R0);
    if (P->kind == VT_K_REV) { /* R0 [a]x and R0 [a]x^2 */
        const double *a = P->axis;
        double K[9] = {0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0}, K2[9];
        m3_mul(K, K, K2);
        m3_mul(P->R0, K, P->RK);
        m3_mul(P->R0, K2, P->RK2);
    }
    if (P->kind == VT_K_PRI) m3_mulv(P->R0, P->axis, P->R0a);
    P->ax = -1;
    int unit_R0 = 1; /* exactly E3 (by value: rpy_to_mat writes -0 for some zeros) */
    for (int t = 0; t < 9; t++) unit_R0 &= R0[t] == (t % 4 == 0 ? 1.0 : 0.0);
    if ((P->kind == VT_K_PRI || P->kind == VT_K_FIXED) && unit_R0) { P->ax = VT_AX_EYE; return; } /* E = E3 */
    int t_axis = -1;
    for (int t = 0; t < 3; t++)
        if (P->axis[t] == 1 && P->axis[(t + 1) % 3] == 0 && P->axis[(t + 2) % 3] == 0) t_axis = t;
    if (P->kind != VT_K_REV || t_axis < 0) return;
    if (unit_R0) { P->ax = t_axis; return; }
    if (!perm) return;
    /* E = P Rot(e_t, q): the sparse kernels run in the joint's input frame, between exact
     * permutations of what comes from the parent and goes back to it */
    P->ax = 3 + t_axis;
    P->psign = P->qsign = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (R0[3 * i + j] != 0) {
                P->pi[i] = (signed char)j;
                P->qi[j] = (signed char)i;
                if (R0[3 * i + j] < 0) { P->psign |= (unsigned char)(1u << i); P->qsign |= (unsigned char)(1u << j); }
            }
    m3t_mulv(R0, p0, P->pJ); /* exact: one nonzero term per entry */
}

/* tests only: every body on the general kernels, to check the sparse ones against them (before any
 * data exists) */
void vt__model_generic_kernels(vt_model *m) {
    for (int k = 0; k < m->n; k++) m->pb[k].ax = -1;
    if (m->pb_back)
        for (int k = 0; k < m->n; k++) m->pb_back[k].ax = -1;
}
int vt__model_sparse_bodies(const vt_model *m) {
    int c = 0;
    for (int k = 0; k < m->n; k++) c += m->pb[k].ax >= 0;
    return c;
}

/* ---- queries -------------------------------------------------------------------------------- */
int vt_model_nbodies(const vt_model *m) { return m->n; }
int vt_model_nq(const vt_model *m) { return m->nq; }
int vt_model_nv(const vt_model *m) { return m->nv; }
int vt_model_effects(const vt_model *m) { return m->plan; }
const char *vt_model_name(const vt_model *m) { return m->name; }
void vt_model_layout(const vt_model *m, int body, vt_layout *out) {
    if (!out) return;
    if (m && body >= 0 && body < m->n) *out = m->layout[body];
    else { /* no such body: an empty layout, parent -2 */
        memset(out, 0, sizeof *out);
        out->body = out->joint = "";
        out->parent = -2;
    }
}
int vt_model_body_index(const vt_model *m, const char *name) {
    return m && name ? vt__map_find(&m->names, (const char *const *)m->body_name, sizeof(char *), name) : -1;
}
static int has(const vt_model *m, int body) { return m && body >= 0 && body < m->n; }
const char *vt_model_body_name(const vt_model *m, int body) { return has(m, body) ? m->body_name[body] : NULL; }
const char *vt_model_joint_name(const vt_model *m, int joint) { return has(m, joint) ? m->joint_name[joint] : NULL; }
int vt_model_body_parent(const vt_model *m, int body) { return has(m, body) ? m->layout[body].parent : -2; }
int vt_model_joint_index(const vt_model *m, const char *name) {
    return m && name ? vt__map_find(&m->jnames, (const char *const *)m->joint_name, sizeof(char *), name) : -1;
}
int vt_model_body_inertia(const vt_model *m, int body, double *mass, double com[3], double inertia[6]) {
    const int ok = has(m, body), k = ok ? m->pass_of_scene[body] : 0;
    if (mass) *mass = ok ? m->pb[k].mass : 0;
    for (int c = 0; c < 3; c++)
        if (com) com[c] = ok ? m->com[3 * k + c] : 0;
    for (int c = 0; c < 6; c++)
        if (inertia) inertia[c] = ok ? m->inertia_c[6 * k + c] : 0;
    return ok ? 0 : -1;
}
void vt_model_topology(const vt_model *m, vt_topology_summary *out) { *out = m->topo; }
void vt_model_branch(const vt_model *m, int k, int *first, int *len, int *subtree) {
    if (!m || k < 0 || k >= m->topo.nbranches) {
        if (first) *first = -1;
        if (len) *len = 0;
        if (subtree) *subtree = 0;
        return;
    }
    int f = m->branch_first[k];
    if (first) *first = m->scene_of_pass[f];
    if (len) *len = m->branch_len[k];
    if (subtree) *subtree = m->subtree_size[f];
}
int vt_model_seed_number(const vt_model *m, int body) { return m && body >= 0 && body < m->n ? m->seed_number[body] : -1; }
void vt_model_sparse_joints(const vt_model *m, int *plain, int *turned) {
    int a = 0, b = 0;
    for (int k = 0; m && k < m->n; k++) {
        const int ax = m->pb[k].ax;
        if (m->pb[k].kind != VT_K_REV || ax < 0 || !m->runs[m->run_of[k]].sparse) continue;
        if (ax < 3) a++;
        else b++;
    }
    if (plain) *plain = a;
    if (turned) *turned = b;
}
void vt_model_fixed_bodies(const vt_model *m, int *welded, int *merged) {
    if (welded) *welded = m ? m->nstatic : 0;
    if (merged) *merged = m ? m->nmerged : 0;
}

int vt_model_nloops(const vt_model *m) { return m->nloops; }
int vt_model_loop_rows(const vt_model *m) { return m->nrows; }

void vt_model_loop(const vt_model *m, int l, const char **name, const char **type, int *rows, int *body_a, int *body_b) {
    static const char *const types[] = {"ball", "hinge", "weld", "distance"};
    if (!m || l < 0 || l >= m->nloops) { /* no such loop */
        if (name) *name = "";
        if (type) *type = "";
        if (rows) *rows = 0;
        if (body_a) *body_a = -2;
        if (body_b) *body_b = -2;
        return;
    }
    const vt_mloop *L = &m->loops[l];
    if (name) *name = m->loop_name[l];
    if (type) *type = types[L->type];
    if (rows) *rows = L->rows;
    if (body_a) *body_a = L->body[0] >= 0 ? m->scene_of_pass[L->body[0]] : -1;
    if (body_b) *body_b = L->body[1] >= 0 ? m->scene_of_pass[L->body[1]] : -1;
}

int vt_model_default_threads(const vt_model *m) { return m->default_threads; }
int vt_model_tasks(const vt_model *m) { return m->ntasks; }

void vt_model_mass_ratios(const vt_model *m, double *mn, double *mx) {
    double lo = 1, hi = 1;
    int any = 0;
    for (int k = 0; k < m->n; k++) {
        int p = m->pb[k].parent;
        if (p < 0 || m->pb[p].mass <= 0 || m->pb[k].mass <= 0) continue;
        double r = m->pb[k].mass / m->pb[p].mass;
        if (!any) { lo = hi = r; any = 1; }
        lo = fmin(lo, r);
        hi = fmax(hi, r);
    }
    *mn = lo;
    *mx = hi;
}

int vt__body_of_coord(const vt_model *m, int k, int in_q) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        const int off = in_q ? L->q_offset : L->v_offset, len = (in_q ? L->nq : L->nv) + L->nm;
        if (k >= off && k < off + len) return i;
    }
    return 0;
}

/* every spherical and free joint's quaternion in q to unit length */
void vt__normalise_quaternions(const vt_model *m, double *q) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        if (L->type != VT_JOINT_SPHERICAL && L->type != VT_JOINT_FREE) continue;
        double *qt = q + L->q_offset + (L->type == VT_JOINT_FREE ? 3 : 0);
        double s = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        if (s > 0)
            for (int k = 0; k < 4; k++) qt[k] /= s;
    }
}

/* a state file's or a case's quaternions: each within 1e-6 of unit norm, then normalised; else -1
 * with the first one's offset in q, its joint and its norm (q is then left part normalised) */
int vt__check_quaternions(const vt_model *m, double *q, int *at, const char **joint, double *norm) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        if (L->type != VT_JOINT_SPHERICAL && L->type != VT_JOINT_FREE) continue;
        double *qt = q + L->q_offset + (L->type == VT_JOINT_FREE ? 3 : 0);
        const double s = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        if (!(fabs(s - 1) <= 1e-6)) {
            *at = (int)(qt - q);
            *joint = L->joint;
            *norm = s;
            return -1;
        }
        for (int k = 0; k < 4; k++) qt[k] /= s;
    }
    return 0;
}

/* a workspace array of every data, declared by a stage at compile time: count elements of size
 * bytes at the pointer field (offsetof(vt_data, ...)); vt_data_create allocates it, zeroed, and
 * vt_data_free frees it. 0 out of memory. */
int vt__ws_declare(vt_model *m, size_t field, size_t count, size_t size) {
    if (m->nws == m->wscap) {
        const int cap = m->wscap ? 2 * m->wscap : 16;
        vt_ws_decl *p = realloc(m->ws, (size_t)cap * sizeof *p);
        if (!p) return 0;
        m->ws = p;
        m->wscap = cap;
    }
    m->ws[m->nws++] = (vt_ws_decl){field, count ? count : 1, size};
    return 1;
}
