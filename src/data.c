/* One instance: state, workspace (allocated once, here), poses and energy. */
#include "internal.h"
#include <stdlib.h>
#include <string.h>

vt_data *vt_data_create(const vt_model *m) {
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
    d->Ew = calloc(9 * n, sizeof(double));
    d->rw = calloc(3 * n, sizeof(double));
    d->vel = calloc(6 * n, sizeof(double));
    d->bias = calloc(6 * n, sizeof(double));
    d->pcon = calloc(6 * n, sizeof(double));
    d->con = calloc(n, sizeof(sym6));
    d->acc = calloc(6 * n, sizeof(double));
    d->fext = calloc(6 * n, sizeof(double));
    d->S = calloc(6 * nv, sizeof(double));
    d->U = calloc(6 * nv, sizeof(double));
    d->L = calloc((size_t)m->ndof2 + 1, sizeof(double));
    d->apr = calloc(nv, sizeof(double));
    if (!d->q || !d->v || !d->tau || !d->qdd || !d->tau_eff || !d->El || !d->rl || !d->Ew || !d->rw ||
        !d->vel || !d->bias || !d->pcon || !d->con || !d->acc || !d->fext || !d->S || !d->U || !d->L ||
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
    vt_data_reset(m, d);
    return d;
}

void vt_data_free(vt_data *d) {
    if (!d) return;
    free(d->q); free(d->v); free(d->tau); free(d->qdd); free(d->tau_eff);
    free(d->El); free(d->rl); free(d->Ew); free(d->rw); free(d->vel); free(d->bias);
    free(d->pcon); free(d->con); free(d->acc); free(d->fext); free(d->S); free(d->U); free(d->L);
    free(d->apr);
    free(d);
}

void vt_data_reset(const vt_model *m, vt_data *d) {
    memcpy(d->q, m->q0, (size_t)m->nq * sizeof(double));
    memcpy(d->v, m->v0, (size_t)m->nv * sizeof(double));
    memcpy(d->tau, m->tau0, (size_t)m->nv * sizeof(double));
}

double *vt_data_q(vt_data *d) { return d->q; }
double *vt_data_v(vt_data *d) { return d->v; }
double *vt_data_tau(vt_data *d) { return d->tau; }
const double *vt_data_qdd(const vt_data *d) { return d->qdd; }
const double *vt_data_body_acc(const vt_data *d, int body) { return d->acc + 6 * d->m->pass_of_scene[body]; }
const double *vt_data_body_vel(const vt_data *d, int body) { return d->vel + 6 * d->m->pass_of_scene[body]; }

/* (q) => world poses of every body frame */
void vt_kinematics(const vt_model *m, vt_data *d) {
    vt__kinematics_pass(m, d, 1, 1);
    for (int k = 0; k < m->n; k++) {
        int p = m->pb[k].parent;
        double *r = d->rw + 3 * k;
        if (p < 0) { memcpy(r, d->rl + 3 * k, 3 * sizeof(double)); continue; }
        double t[3];
        m3_mulv(d->Ew + 9 * p, d->rl + 3 * k, t);
        for (int c = 0; c < 3; c++) r[c] = d->rw[3 * p + c] + t[c];
    }
    d->have_world_pos = 1;
}

void vt_data_body_pose(const vt_data *d, int body, double r[3], double E[9]) {
    int k = d->m->pass_of_scene[body];
    if (r) memcpy(r, d->rw + 3 * k, 3 * sizeof(double));
    if (E) memcpy(E, d->Ew + 9 * k, 9 * sizeof(double));
}

/* (q, v) => kinetic energy 1/2 sum v_i^T M_i v_i; potential of gravity and springs that are on */
void vt_energy(const vt_model *m, vt_data *d, double *kinetic, double *potential) {
    vt_kinematics(m, d);
    double T = 0, V = 0;
    for (int k = 0; k < m->n; k++) {
        const vt_pbody *P = &m->pb[k];
        const double *v = d->vel + 6 * k;
        double h[6];
        sym6_mulv(&P->M, v, h);
        T += 0.5 * (v[0] * h[0] + v[1] * h[1] + v[2] * h[2] + v[3] * h[3] + v[4] * h[4] + v[5] * h[5]);
        if (m->plan & VT_EFFECT_GRAVITY) {
            double c[3];
            m3_mulv(d->Ew + 9 * k, m->com + 3 * k, c);
            for (int t = 0; t < 3; t++) c[t] += d->rw[3 * k + t];
            V -= P->mass * v3_dot(m->gravity, c);
        }
    }
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s = 0; s < m->nsprings; s++) {
            const vt_spring *sp = &m->springs[s];
            double e = d->q[sp->q] - sp->qref;
            V += 0.5 * sp->k * e * e;
        }
    if (kinetic) *kinetic = T;
    if (potential) *potential = V;
}
