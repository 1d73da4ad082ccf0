/* One instance: its state and workspace, allocated once here from the sizes the stages declared in
 * the model (model.c, vt__ws_declare), and the accessors that read them. No stage is called here. */
#include "internal.h"
#include <stdlib.h>
#include <math.h>
#include <string.h>

vt_data *vt_data_create(const vt_model *m) {
    if (!m) return NULL;
    vt_data *d = calloc(1, sizeof *d);
    if (!d) return NULL;
    size_t n = (size_t)m->n, nv = (size_t)m->nv + 1, nq = (size_t)m->nq + 1;
    d->m = m;
    d->q = calloc(nq, sizeof(double));
    d->v = calloc(nv, sizeof(double));
    d->tau = calloc(nv, sizeof(double));
    d->qdd = calloc(nv, sizeof(double));
    d->tau_eff = calloc(nv, sizeof(double));
    d->El = calloc(9 * n, sizeof(double));
    d->rl = calloc(3 * n, sizeof(double));
    d->cs = calloc(3 * n, sizeof(double));
    d->Ew = calloc(9 * n, sizeof(double));
    d->rw = calloc(3 * n, sizeof(double));
    d->gb = calloc(3 * n, sizeof(double));
    d->vel = calloc(6 * n, sizeof(double));
    d->bias = calloc(6 * n, sizeof(double));
    d->pcon = calloc(6 * n, sizeof(double));
    d->con = calloc(n, sizeof(sym6));
    d->acc = calloc(6 * n, sizeof(double));
    d->fext = calloc(6 * n, sizeof(double));
    d->xfrc = calloc(6 * n + 1, sizeof(double));
    d->xout = calloc(16 * n + 1, sizeof(double));
    d->S = calloc(6 * nv, sizeof(double));
    d->U = calloc(6 * nv, sizeof(double));
    d->L = calloc((size_t)m->ndof2 + 1, sizeof(double));
    d->apr = calloc(nv, sizeof(double));
    d->dyn_acc = calloc(6 * n + 1, sizeof(double));
    d->dyn_f = calloc(6 * n + 1, sizeof(double));
    d->dyn_ic = calloc(n + 1, sizeof(sym6));
    d->qfact = calloc(nq, sizeof(double));
    d->pwork = calloc(nv + 2 * (size_t)m->nrows + 1, sizeof(double));
    if (!d->pwork || !d->qfact || !d->dyn_acc || !d->dyn_f || !d->dyn_ic || !d->q || !d->v || !d->tau || !d->qdd || !d->tau_eff || !d->El || !d->rl || !d->cs || !d->Ew || !d->rw || !d->gb ||
        !d->vel || !d->bias || !d->pcon || !d->con || !d->acc || !d->fext || !d->xfrc || !d->xout || !d->S || !d->U || !d->L ||
        !d->apr) {
        vt_data_free(d);
        return NULL;
    }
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
    d->mws = calloc((size_t)m->mws_size + 1, sizeof(double));
    d->acc_out = calloc(6 + VT_MAX_MODES, sizeof(double));
    if (!d->mws || !d->acc_out) { vt_data_free(d); return NULL; }
    d->task_bad = malloc(sizeof(int) * (size_t)(m->ntasks + 1));
    if (!d->task_bad) { vt_data_free(d); return NULL; }
    d->threads = m->default_threads;
    for (int w = 0; w < m->nws; w++) { /* what the stages declared (vt__ws_declare) */
        void *p = calloc(m->ws[w].count, m->ws[w].size);
        if (!p) { vt_data_free(d); return NULL; }
        memcpy((char *)d + m->ws[w].field, &p, sizeof p);
    }
    vt_data_reset(m, d);
    return d;
}

void vt_data_free(vt_data *d) {
    if (!d) return;
    free(d->q); free(d->v); free(d->tau); free(d->qdd); free(d->tau_eff);
    free(d->El); free(d->rl); free(d->cs); free(d->Ew); free(d->rw); free(d->gb); free(d->vel); free(d->bias);
    free(d->pcon); free(d->con); free(d->acc); free(d->fext); free(d->xfrc); free(d->xout); free(d->S); free(d->U); free(d->L);
    free(d->apr); free(d->qfact); free(d->pwork); free(d->dyn_acc); free(d->dyn_f); free(d->dyn_ic); free(d->task_bad); free(d->pbl); free(d->mws); free(d->acc_out);
    for (int w = 0; w < d->m->nws; w++) {
        void *p;
        memcpy(&p, (char *)d + d->m->ws[w].field, sizeof p);
        free(p);
    }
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

