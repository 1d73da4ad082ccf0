/* What a host asks of one instance beyond a forward call, from the stages below: world poses (step 1
 * alone), energy, the loops' constraint errors, the pivots of the articulated inertias. */
#include "body_ops.h"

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

/* 1/2 v_i^T M_i v_i of a rigid body */
static inline double rigid_kinetic(const vt_pbody *P, const double *v) {
    double h[6];
    rb_momentum(P->mass, P->mc, P->Io, v, h);
    return 0.5 * (v[0] * h[0] + v[1] * h[1] + v[2] * h[2] + v[3] * h[3] + v[4] * h[4] + v[5] * h[5]);
}

/* (q, v) => kinetic energy 1/2 sum v_i^T M_i v_i; potential of gravity and springs that are on */
void vt_energy(const vt_model *m, vt_data *d, double *kinetic, double *potential) {
    double T = 0, V = 0;
    const int grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    if (m->nmb) { /* modal bodies: their energy reads the world poses */
        vt_kinematics(m, d);
        for (int k = 0; k < m->n; k++) {
            if (m->pb[k].mi >= 0 && m->mb[m->pb[k].mi].nm) {
                vt__modal_energy(m, d, k, &T, &V);
                continue;
            }
            const vt_pbody *P = &d->pb[k];
            T += rigid_kinetic(P, d->vel + 6 * k);
            if (grav) {
                double c[3];
                m3_mulv(d->Ew + 9 * k, m->com + 3 * k, c);
                for (int t = 0; t < 3; t++) c[t] += d->rw[3 * k + t];
                V -= P->mass * v3_dot(m->gravity, c);
            }
        }
    } else {
        /* Rigid bodies need no world rotations: with gravity in body axes (g_i = E_i^T g, what the
         * forward call's step 1 forms), the height g . r_i of a body's origin is g . r_p + g_p . r_i
         * (r_i its origin in the parent's axes), and that of its centre of mass g . r_i + g_i . c_i.
         * Step 1 with velocities and gravity, no world poses: about half of vt_kinematics, and the
         * world poses left as the last vt_kinematics left them (vtdyn.h). The heights go through
         * pcon, the backward pass's scratch. */
        vt__kinematics_pass(m, d, 1, 0, grav);
        double *ht = d->pcon;
        for (int k = 0; k < m->n; k++) {
            const vt_pbody *P = &d->pb[k];
            T += rigid_kinetic(P, d->vel + 6 * k);
            if (grav) {
                const int p = P->parent;
                const double *r = d->rl + 3 * k;
                ht[k] = p < 0 ? v3_dot(m->gravity, r) : ht[p] + v3_dot(d->gb + 3 * p, r);
                V -= P->mass * (ht[k] + v3_dot(d->gb + 3 * k, m->com + 3 * k));
            }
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

/* vt_loop_rates for the projection: step 1 makes world poses only up the loops' paths (what phi and
 * phi_dot read at the ends, and what its corrections' loop stage reads), not every body's, and the
 * data's world poses are then not whole (vt_data_body_pose reads what vt_kinematics left) */
void vt__loop_rates_paths(const vt_model *m, vt_data *d, double *phi, double *phidot) {
    if (!m->nloops) return;
    if (m->flex_locked) vt__flex_lock(m, d);
    vt__kin_range(m, d, 0, m->n, 1, VT_WORLD_PATHS, 0);
    d->have_world_pos = 0;
    vt__loop_rates_at(m, d, phi, phidot);
}

double vt_data_body_pivot(const vt_data *d, int body) {
    if (!vt__has_body(d, body)) return NAN;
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


/* the world poses at the data's q (inside a callback they are current already) */
static void current_poses(vt_data *d) {
    if (!d->in_cb) vt_kinematics(d->m, d);
}

/* unit quaternion [w, x, y, z], w >= 0, of a rotation matrix (row-major), by the largest of the
 * four candidates for the divisor (Shepperd), so that no division is by a small number */
static void mat_to_quat(const double E[9], double q[4]) {
    const double t = E[0] + E[4] + E[8];
    if (t >= E[0] && t >= E[4] && t >= E[8]) {
        const double s = 2 * sqrt(1 + t);
        q[0] = s / 4; q[1] = (E[7] - E[5]) / s; q[2] = (E[2] - E[6]) / s; q[3] = (E[3] - E[1]) / s;
    } else if (E[0] >= E[4] && E[0] >= E[8]) {
        const double s = 2 * sqrt(1 + E[0] - E[4] - E[8]);
        q[0] = (E[7] - E[5]) / s; q[1] = s / 4; q[2] = (E[1] + E[3]) / s; q[3] = (E[2] + E[6]) / s;
    } else if (E[4] >= E[8]) {
        const double s = 2 * sqrt(1 + E[4] - E[0] - E[8]);
        q[0] = (E[2] - E[6]) / s; q[1] = (E[1] + E[3]) / s; q[2] = s / 4; q[3] = (E[5] + E[7]) / s;
    } else {
        const double s = 2 * sqrt(1 + E[8] - E[0] - E[4]);
        q[0] = (E[3] - E[1]) / s; q[1] = (E[2] + E[6]) / s; q[2] = (E[5] + E[7]) / s; q[3] = s / 4;
    }
    const double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), sg = q[0] < 0 ? -1 : 1;
    for (int c = 0; c < 4; c++) q[c] *= sg / n;
}

/* xout = [xpos (3 n) | xquat (4 n) | xmat (9 n)], scene order */
static const double *world_arrays(vt_data *d, int which) {
    if (!d) return NULL;
    const vt_model *m = d->m;
    const size_t n = (size_t)m->n;
    current_poses(d);
    double *out = d->xout + (which == 0 ? 0 : which == 1 ? 3 * n : 7 * n);
    for (int i = 0; i < m->n; i++) {
        const int k = m->pass_of_scene[i];
        if (which == 0) memcpy(out + 3 * i, d->rw + 3 * k, 3 * sizeof(double));
        else if (which == 1) mat_to_quat(d->Ew + 9 * k, out + 4 * i);
        else memcpy(out + 9 * i, d->Ew + 9 * k, 9 * sizeof(double));
    }
    return out;
}
const double *vt_data_xpos(vt_data *d) { return world_arrays(d, 0); }
const double *vt_data_xquat(vt_data *d) { return world_arrays(d, 1); }
const double *vt_data_xmat(vt_data *d) { return world_arrays(d, 2); }

void vt_data_body_vel_world(vt_data *d, int body, double out[6]) {
    if (!out) return;
    if (!vt__has_body(d, body)) { memset(out, 0, 6 * sizeof(double)); return; }
    current_poses(d);
    const int k = d->m->pass_of_scene[body];
    m3_mulv(d->Ew + 9 * k, d->vel + 6 * k, out);
    m3_mulv(d->Ew + 9 * k, d->vel + 6 * k + 3, out + 3);
}

void vt_data_body_acc_world(const vt_data *d, int body, double out[6]) {
    if (!out) return;
    if (!vt__has_body(d, body)) { memset(out, 0, 6 * sizeof(double)); return; }
    const int k = d->m->pass_of_scene[body];
    /* d/dt (E v) = E (v_dot + w x v): the body-axes derivative plus the frame's turning */
    const double *v = d->vel + 6 * k, *a = d->acc + 6 * k;
    double wv[3], t[3];
    v3_cross(v + 3, v, wv);
    for (int c = 0; c < 3; c++) t[c] = a[c] + wv[c];
    m3_mulv(d->Ew + 9 * k, t, out);
    m3_mulv(d->Ew + 9 * k, a + 3, out + 3);
}

/* per body: its mass, centre of mass in the world and that point's velocity (world axes) */
static void body_com(const vt_model *m, const vt_data *d, int k, double *mass, double x[3], double xd[3]) {
    const double *E = d->Ew + 9 * k, *c = m->com + 3 * k, *v = d->vel + 6 * k;
    double t[3], vc[3];
    *mass = m->pb[k].mass;
    m3_mulv(E, c, t);
    for (int j = 0; j < 3; j++) x[j] = d->rw[3 * k + j] + t[j];
    v3_cross(v + 3, c, t);
    for (int j = 0; j < 3; j++) vc[j] = v[j] + t[j];
    m3_mulv(E, vc, xd);
}

vt_status vt_data_add_force_at(vt_data *d, int body, const double point[3], const double force[3], vt_error *err) {
    if (!d || !point || !force)
        return vt__fail(err, VT_E_INPUT, "vt_data_add_force_at: NULL %s", !d ? "data" : !point ? "point" : "force");
    if (!vt__has_body(d, body))
        return vt__fail(err, VT_E_INPUT, "vt_data_add_force_at: no body %d (the model has %d)", body, d->m->n);
    current_poses(d);
    const vt_model *m = d->m;
    double mass, x[3], xd[3], r[3], t[3]; /* the centre of mass in the world, the lever arm, the torque about it */
    body_com(m, d, m->pass_of_scene[body], &mass, x, xd);
    for (int j = 0; j < 3; j++) r[j] = point[j] - x[j];
    v3_cross(r, force, t);
    vt_data_add_body_force(d, body, force, t);
    return VT_OK;
}

void vt_com(const vt_model *m, vt_data *d, double com[3], double vcom[3]) {
    double M = 0, s[3] = {0, 0, 0}, sv[3] = {0, 0, 0};
    if (m && d && d->m == m) {
        current_poses(d);
        for (int k = 0; k < m->n; k++) {
            double mk, x[3], xd[3];
            body_com(m, d, k, &mk, x, xd);
            M += mk;
            for (int j = 0; j < 3; j++) { s[j] += mk * x[j]; sv[j] += mk * xd[j]; }
        }
    }
    for (int j = 0; j < 3; j++) {
        if (com) com[j] = M > 0 ? s[j] / M : 0;
        if (vcom) vcom[j] = M > 0 ? sv[j] / M : 0;
    }
}

void vt_momentum(const vt_model *m, vt_data *d, double h[6]) {
    double p[3] = {0, 0, 0}, L[3] = {0, 0, 0};
    if (m && d && d->m == m) {
        current_poses(d);
        for (int k = 0; k < m->n; k++) {
            double mk, x[3], xd[3], t[3], Iw[3], Iw_w[3];
            body_com(m, d, k, &mk, x, xd);
            const double *I = m->inertia_c + 6 * k, *w = d->vel + 6 * k + 3;
            /* spin: E (I_c w) with w in body axes; orbit: x times m xd */
            Iw[0] = I[0] * w[0] + I[3] * w[1] + I[4] * w[2];
            Iw[1] = I[3] * w[0] + I[1] * w[1] + I[5] * w[2];
            Iw[2] = I[4] * w[0] + I[5] * w[1] + I[2] * w[2];
            m3_mulv(d->Ew + 9 * k, Iw, Iw_w);
            v3_cross(x, xd, t);
            for (int j = 0; j < 3; j++) { p[j] += mk * xd[j]; L[j] += mk * t[j] + Iw_w[j]; }
        }
    }
    if (h)
        for (int j = 0; j < 3; j++) { h[j] = p[j]; h[3 + j] = L[j]; }
}
