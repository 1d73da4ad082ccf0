/* One instance: its state and workspace, allocated once here from the sizes the stages declared in
 * the model (model.c, vt__ws_declare), and the accessors that read them. No stage is called here. */
#include "internal.h"
#include <stdlib.h>
#include <math.h>
#include <string.h>

/* The state and the per-body arrays come from one block, each on a cache line of its own, and each
 * large one at its own offset modulo 4 KiB. Allocated one by one, the large arrays landed wherever
 * the heap's history put them: glibc maps each anew, so that they began within a few hundred bytes
 * of one another modulo 4 KiB (El at 32, vel at 128, bias at 144, pcon at 160, acc at 192 in one
 * run), and which entries of vel, bias, pcon and acc shared their address bits below 4 KiB (what
 * store-to-load forwarding compares first) depended on what the process had allocated before. One
 * block makes the layout the model's alone; it is also one allocation and one free instead of 30.
 * The modal kernels' and the stages' declared workspaces (vt__ws_declare) come from it too. */
typedef struct {
    char *base;
    size_t off;
    int nlarge;
} arena_t;
static void *carve(arena_t *a, size_t count, size_t size) {
    const size_t bytes = count * size;
    size_t off = (a->off + 63) & ~(size_t)63;
    if (bytes >= 16384) { /* 4 KiB of padding at most, where the array is four times that or more */
        const size_t want = (size_t)(a->nlarge++ * 3 % 64) * 64;
        off += (want - off % 4096 + 4096) % 4096;
    }
    a->off = off + bytes;
    return a->base ? a->base + off : NULL;
}
/* carves the arrays from a (a sizing pass where a->base is NULL) */
static void carve_all(vt_data *d, const vt_model *m, arena_t *a) {
    size_t n = (size_t)m->n, nv = (size_t)m->nv + 1, nq = (size_t)m->nq + 1;
    d->q = carve(a, nq, sizeof(double));
    d->v = carve(a, nv, sizeof(double));
    d->tau = carve(a, nv, sizeof(double));
    d->qdd = carve(a, nv, sizeof(double));
    d->tau_eff = carve(a, nv, sizeof(double));
    d->El = carve(a, 9 * n, sizeof(double));
    d->rl = carve(a, 3 * n, sizeof(double));
    d->cs = carve(a, 3 * n, sizeof(double));
    d->Ew = carve(a, 9 * n, sizeof(double));
    d->rw = carve(a, 3 * n, sizeof(double));
    d->gb = carve(a, 3 * n, sizeof(double));
    d->vel = carve(a, 6 * n, sizeof(double));
    d->bias = carve(a, 6 * n, sizeof(double));
    d->pcon = carve(a, 6 * n, sizeof(double));
    d->con = carve(a, n, sizeof(sym6));
    d->acc = carve(a, 6 * n, sizeof(double));
    d->fext = carve(a, 6 * n, sizeof(double));
    d->xfrc = carve(a, 6 * n + 1, sizeof(double));
    d->xout = carve(a, 16 * n + 1, sizeof(double));
    d->S = carve(a, 6 * nv, sizeof(double));
    d->U = carve(a, 6 * nv, sizeof(double));
    d->L = carve(a, (size_t)m->ndof2 + 1, sizeof(double));
    d->apr = carve(a, nv, sizeof(double));
    d->dyn_acc = carve(a, 6 * n + 1, sizeof(double));
    d->dyn_f = carve(a, 6 * n + 1, sizeof(double));
    d->dyn_ic = carve(a, n + 1, sizeof(sym6));
    d->qfact = carve(a, nq, sizeof(double));
    d->pwork = carve(a, nv + 2 * (size_t)m->nrows + 1, sizeof(double));
    d->mws = carve(a, (size_t)m->mws_size + 1, sizeof(double));
    d->acc_out = carve(a, 6 + VT_MAX_MODES, sizeof(double));
    for (int w = 0; w < m->nws; w++) { /* what the stages declared (vt__ws_declare) */
        void *p = carve(a, m->ws[w].count, m->ws[w].size);
        memcpy((char *)d + m->ws[w].field, &p, sizeof p);
    }
}

vt_data *vt_data_create(const vt_model *m) {
    if (!m) return NULL;
    vt_data *d = calloc(1, sizeof *d);
    if (!d) return NULL;
    size_t n = (size_t)m->n;
    d->m = m;
    arena_t a = {NULL, 0, 0};
    carve_all(d, m, &a);
    const size_t bytes = (a.off + 63) & ~(size_t)63;
    if (!(d->arena = aligned_alloc(64, bytes))) {
        vt_data_free(d);
        return NULL;
    }
    memset(d->arena, 0, bytes);
    a = (arena_t){d->arena, 0, 0};
    carve_all(d, m, &a);
    /* spherical joints: T_ii = [0; E3] is constant */
    for (int k = 0; k < m->n; k++)
        if (m->pb[k].kind == VT_K_SPH) {
            double *S = d->S + 6 * m->pb[k].dof;
            S[3] = S[6 + 4] = S[12 + 5] = 1;
        }
    d->pb = m->pb;
    if (m->flex_locked) {
        d->pbl = aligned_alloc(64, sizeof(vt_pbody) * n);
        if (!d->pbl) { vt_data_free(d); return NULL; }
        memcpy(d->pbl, m->pb, sizeof(vt_pbody) * n);
        d->pb = d->pbl;
    }
    for (int k = 0; k < m->n; k++) /* r_i of a joint that only turns or does not move (step 1 skips it) */
        if (d->pb[k].kind == VT_K_REV || d->pb[k].kind == VT_K_FIXED) memcpy(d->rl + 3 * k, d->pb[k].p0, 3 * sizeof(double));
    d->task_bad = malloc(sizeof(int) * (size_t)(m->ntasks + 1));
    if (!d->task_bad) { vt_data_free(d); return NULL; }
    d->threads = m->default_threads;
    vt_data_reset(m, d);
    return d;
}

void vt_data_free(vt_data *d) {
    if (!d) return;
    free(d->arena); free(d->task_bad); free(d->pbl);
    free(d);
}

void vt_data_reset(const vt_model *m, vt_data *d) {
    memcpy(d->q, m->q0, (size_t)m->nq * sizeof(double));
    memcpy(d->v, m->v0, (size_t)m->nv * sizeof(double));
    memcpy(d->tau, m->tau0, (size_t)m->nv * sizeof(double));
}

void vt_data_set_threads(vt_data *d, int threads) { d->threads = threads > 0 ? threads : d->m->default_threads; }
int vt_data_threads(const vt_data *d) { return d->threads; }
void vt_data_set_profile(vt_data *d, int on) { d->profile = on; }
void vt_data_profile(vt_data *d, double ns[4]) {
    for (int k = 0; k < 4; k++) { ns[k] = d->prof_ns[k]; d->prof_ns[k] = 0; }
}
double *vt_data_q(vt_data *d) { return d->q; }
double *vt_data_v(vt_data *d) { return d->v; }
double *vt_data_tau(vt_data *d) { return d->tau; }
const double *vt_data_qdd(const vt_data *d) { return d->qdd; }
/* a body index the data's model has (the accessors answer NULL, zeros or NaN otherwise) */

const double *vt_data_body_acc(const vt_data *d, int body) {
    if (!vt__has_body(d, body)) return NULL;
    const vt_model *m = d->m;
    const int k = m->pass_of_scene[body];
    const vt_layout *L = &m->layout[body];
    if (!L->nm) return d->acc + 6 * k;
    /* a modal body: [v_dot; w_dot; eta_ddot] */
    memcpy(d->acc_out, d->acc + 6 * k, 6 * sizeof(double));
    memcpy(d->acc_out + 6, d->qdd + L->v_offset + L->nv, sizeof(double) * (size_t)L->nm);
    return d->acc_out;
}
const double *vt_data_body_vel(const vt_data *d, int body) {
    return vt__has_body(d, body) ? d->vel + 6 * d->m->pass_of_scene[body] : NULL;
}

void vt_data_body_pose(const vt_data *d, int body, double r[3], double E[9]) {
    if (!vt__has_body(d, body)) { /* zeros: no pose to give */
        if (r) memset(r, 0, 3 * sizeof(double));
        if (E) memset(E, 0, 9 * sizeof(double));
        return;
    }
    int k = d->m->pass_of_scene[body];
    if (r) memcpy(r, d->rw + 3 * k, 3 * sizeof(double));
    if (E) memcpy(E, d->Ew + 9 * k, 9 * sizeof(double));
}

void vt_qdot(const vt_model *m, const double *q, const double *v, double *qdot) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        const double *qi = q + L->q_offset, *vi = v + L->v_offset;
        double *o = qdot + L->q_offset;
        const double *w = vi;
        const double *qt = qi;
        switch (L->type) {
        case VT_JOINT_FREE: {
            double E[9];
            quat_to_mat(qi + 3, E);
            m3_mulv(E, vi, o);
            w = vi + 3;
            qt = qi + 3;
            o += 3;
        } /* fall through */
        case VT_JOINT_SPHERICAL: /* 1/2 q (x) [0, w] */
            o[0] = 0.5 * (-qt[1] * w[0] - qt[2] * w[1] - qt[3] * w[2]);
            o[1] = 0.5 * (qt[0] * w[0] + qt[2] * w[2] - qt[3] * w[1]);
            o[2] = 0.5 * (qt[0] * w[1] + qt[3] * w[0] - qt[1] * w[2]);
            o[3] = 0.5 * (qt[0] * w[2] + qt[1] * w[1] - qt[2] * w[0]);
            break;
        default:
            for (int k = 0; k < L->nq; k++) o[k] = vi[k];
            break;
        }
        /* eta_dot; locked (flex off) modal coordinates stay where they are */
        for (int k = 0; k < L->nm; k++) qdot[L->q_offset + L->nq + k] = m->flex_locked ? 0 : vi[L->nv + k];
    }
}

/* q (x) exp(h w / 2) for a body-frame rate w */
static void quat_step(double *qt, const double *w, double h) {
    double r[3] = {h * w[0], h * w[1], h * w[2]};
    double th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    double c = cos(th / 2), s = th > 1e-300 ? sin(th / 2) / th : 0.5;
    double dq[4] = {c, s * r[0], s * r[1], s * r[2]}, o[4];
    o[0] = qt[0] * dq[0] - qt[1] * dq[1] - qt[2] * dq[2] - qt[3] * dq[3];
    o[1] = qt[0] * dq[1] + qt[1] * dq[0] + qt[2] * dq[3] - qt[3] * dq[2];
    o[2] = qt[0] * dq[2] - qt[1] * dq[3] + qt[2] * dq[0] + qt[3] * dq[1];
    o[3] = qt[0] * dq[3] + qt[1] * dq[2] - qt[2] * dq[1] + qt[3] * dq[0];
    double n = sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]);
    for (int k = 0; k < 4; k++) qt[k] = o[k] / n;
}

void vt_integrate_q(const vt_model *m, double *q, const double *v, double h) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        double *qi = q + L->q_offset;
        const double *vi = v + L->v_offset;
        if (L->type == VT_JOINT_SPHERICAL) quat_step(qi, vi, h);
        else if (L->type == VT_JOINT_FREE) {
            /* position along the mid-step orientation: second order, exact for constant rates
             * only in the limit; the integrators' order comes from their stages */
            double E[9], t[3];
            quat_to_mat(qi + 3, E);
            m3_mulv(E, vi, t);
            for (int k = 0; k < 3; k++) qi[k] += h * t[k];
            quat_step(qi + 3, vi + 3, h);
        } else
            for (int k = 0; k < L->nq; k++) qi[k] += h * vi[k];
        if (!m->flex_locked)
            for (int k = 0; k < L->nm; k++) qi[L->nq + k] += h * vi[L->nv + k];
    }
}

void vt_data_set_force_callback(vt_data *d, vt_force_callback cb, void *user) {
    d->cb = cb;
    d->cb_user = user;
}

/* a force at the centre of mass and a torque, world axes: into body coordinates at the origin */
void vt_data_add_body_force(vt_data *d, int body, const double force[3], const double torque[3]) {
    if (!vt__has_body(d, body)) return;
    if (!d->in_cb) { /* outside a callback: onto the persistent loads */
        double *x = d->xfrc + 6 * body;
        for (int c = 0; c < 3; c++) {
            if (force) x[c] += force[c];
            if (torque) x[3 + c] += torque[c];
        }
        d->has_xfrc = 1;
        return;
    }
    const vt_model *m = d->m;
    const int k = m->pass_of_scene[body];
    static const double zero[3] = {0, 0, 0};
    double w[6];
    com_load_to_body(d->Ew + 9 * k, m->com + 3 * k, force ? force : zero, torque ? torque : zero, w);
    double *o = d->fext + 6 * k;
    const double *vel = d->vel + 6 * k;
    for (int i = 0; i < 6; i++) {
        o[i] += w[i];
        d->cb_power += w[i] * vel[i]; /* the wrench at the origin against the origin's velocity: its power */
    }
}

void vt_data_set_body_wrench(vt_data *d, int body, const double force[3], const double torque[3]) {
    if (!vt__has_body(d, body)) return;
    double *x = d->xfrc + 6 * body;
    for (int c = 0; c < 3; c++) {
        x[c] = force ? force[c] : 0;
        x[3 + c] = torque ? torque[c] : 0;
    }
    d->has_xfrc = 1;
}
void vt_data_clear_body_wrenches(vt_data *d) {
    if (!d) return;
    memset(d->xfrc, 0, sizeof(double) * 6 * (size_t)d->m->n);
    d->has_xfrc = 0;
}
void vt_data_body_wrench(const vt_data *d, int body, double w[6]) {
    if (!w) return;
    for (int c = 0; c < 6; c++) w[c] = vt__has_body(d, body) ? d->xfrc[6 * body + c] : 0;
}

void vt_data_add_joint_force(vt_data *d, int k, double tau) {
    if (!d || k < 0 || k >= d->m->nv) return;
    if (!d->in_cb) { /* outside a callback: onto the applied joint forces, which persist */
        d->tau[k] += tau;
        return;
    }
    d->tau_eff[d->m->tau_dst[k]] += tau;
    d->cb_power += tau * d->v[k];
}

double vt_data_time(const vt_data *d) { return d ? d->time : 0; }
void vt_data_set_time(vt_data *d, double t) {
    if (d) d->time = t;
}

void vt_data_set_baumgarte(vt_data *d, double alpha, double beta) {
    d->baum_alpha = alpha;
    d->baum_beta = beta;
}

