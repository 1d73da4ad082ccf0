/* What a host asks of one instance beyond a forward call, from the stages below: world poses (step 1
 * alone), energy, the loops' constraint errors, the pivots of the articulated inertias. */
#include "body_ops.h"

static int has_body(const vt_data *d, int body) { return d && body >= 0 && body < d->m->n; }

/* (q) => world poses of every body frame */
void vt_kinematics(const vt_model *m, vt_data *d) {
    if (m->flex_locked) vt__flex_lock(m, d);
    vt__kinematics_pass(m, d, 1, 1, 0);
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

/* (q, v) => kinetic energy 1/2 sum v_i^T M_i v_i; potential of gravity and springs that are on */
void vt_energy(const vt_model *m, vt_data *d, double *kinetic, double *potential) {
    vt_kinematics(m, d);
    double T = 0, V = 0;
    for (int k = 0; k < m->n; k++) {
        if (m->pb[k].mi >= 0 && m->mb[m->pb[k].mi].nm) {
            vt__modal_energy(m, d, k, &T, &V);
            continue;
        }
        const vt_pbody *P = &d->pb[k];
        const double *v = d->vel + 6 * k;
        double h[6];
        rb_momentum(P->mass, P->mc, P->Io, v, h);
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

/* (q, v) => phi and phi_dot = C^Gamma v of every loop row: constraint errors for integrators and
 * tests. Runs the kinematics pass; no dynamics. */
void vt_loop_rates(const vt_model *m, vt_data *d, double *phi, double *phidot) {
    if (!m->nloops) return;
    vt_kinematics(m, d);
    vt__loop_rates_at(m, d, phi, phidot);
}

double vt_data_body_pivot(const vt_data *d, int body) {
    if (!has_body(d, body)) return NAN;
    const vt_model *m = d->m;
    const int k = m->pass_of_scene[body];
    const vt_pbody *P = &m->pb[k];
    if (P->kind == VT_K_MODAL) return vt__modal_pivot(m, d, k); /* its factor is in the modal workspace */
    if (P->nv == 0) return NAN;
    if (P->kind == VT_K_REV || P->kind == VT_K_PRI) return 1.0 / d->L[P->d2];
    double p = INFINITY;
    for (int i = 0; i < P->nv; i++) {
        double l = d->L[P->d2 + i * P->nv + i];
        p = fmin(p, l * l);
    }
    return p;
}

double vt_data_min_pivot(const vt_data *d, int *body) {
    double p = INFINITY;
    int b = -1;
    for (int i = 0; i < d->m->n; i++) {
        double x = vt_data_body_pivot(d, i);
        if (x < p) { p = x; b = i; }
    }
    if (body) *body = b;
    return p;
}

