/* The force elements, as stages of a forward call: step 0 (the joint forces) and the applied body
 * loads in body coordinates (after step 1, which gives the world rotations they need). */
#include "body_ops.h"

/* the joint spring-dampers that are on, added into tau_eff (pass order) */
void vt__spring_forces(const vt_model *m, vt_data *d) {
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s = 0; s < m->nsprings; s++) {
            const vt_spring *sp = &m->springs[s];
            d->tau_eff[sp->t] += -sp->k * (d->q[sp->q] - sp->qref) - sp->d * d->v[sp->v];
        }
}

/* step 0: (tau, q, v) => tau_eff: applied joint forces plus joint spring-dampers */
void vt__joint_forces(const vt_model *m, vt_data *d) {
    /* gathered into pass order here, in one tight loop whose scattered reads overlap, rather than
     * one scattered read per body in step 2 */
    const int *src = m->tau_src;
    if (m->plan & VT_EFFECT_APPLIED)
        for (int i = 0; i < m->nv; i++) d->tau_eff[i] = d->tau[src[i]];
    else memset(d->tau_eff, 0, (size_t)m->nv * sizeof(double));
    vt__spring_forces(m, d);
    if (d->tau_extra)
        for (int i = 0; i < m->nv; i++) d->tau_eff[i] += d->tau_extra[src[i]];
}

/* applied body loads in body coordinates: force at the centre of mass, torque, both given in world
 * axes (model.md) */
void vt__applied_loads(const vt_model *m, vt_data *d) {
    for (int a = 0; a < m->napplied; a++) {
        const vt_applied *A = &m->applied[a];
        com_load_to_body(d->Ew + 9 * A->body, m->com + 3 * A->body, A->force, A->torque, d->fext + 6 * A->body);
    }
}

/* the persistent loads (vt_data_set_body_wrench) onto fext, in body coordinates at the origin, and
 * their power into cb_power (vt_sim_work): after step 1's world rotations and velocities */
void vt__persistent_loads(const vt_model *m, vt_data *d) {
    for (int i = 0; i < m->n; i++) {
        const double *x = d->xfrc + 6 * i;
        if (x[0] == 0 && x[1] == 0 && x[2] == 0 && x[3] == 0 && x[4] == 0 && x[5] == 0) continue;
        const int k = m->pass_of_scene[i];
        const double *vel = d->vel + 6 * k;
        double w[6];
        com_load_to_body(d->Ew + 9 * k, m->com + 3 * k, x, x + 3, w);
        for (int j = 0; j < 6; j++) {
            d->fext[6 * k + j] += w[j];
            d->cb_power += w[j] * vel[j];
        }
    }
}

/* The body loads of one evaluation into fext, after step 1 (world poses and velocities): the scene's
 * applied loads and, where the host adds loads (vt__host_loads), fext cleared first, the persistent
 * loads and then the callback's forces (into fext and tau_eff). The order a forward call and inverse
 * dynamics both apply them in. */
void vt__body_loads(const vt_model *m, vt_data *d) {
    const int host = vt__host_loads(m, d);
    if (host) memset(d->fext, 0, sizeof(double) * 6 * (size_t)m->n);
    if (m->napplied) vt__applied_loads(m, d);
    if (host && d->has_xfrc) vt__persistent_loads(m, d);
    if (d->cb && (m->plan & VT_EFFECT_APPLIED)) {
        d->have_world_pos = 1;
        d->in_cb = 1;
        d->cb(m, d, d->cb_user);
        d->in_cb = 0;
    }
}
