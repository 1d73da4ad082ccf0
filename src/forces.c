/* The force elements, as stages of a forward call: step 0 (the joint forces) and the applied body
 * loads in body coordinates (after step 1, which gives the world rotations they need). */
#include "body_ops.h"

/* step 0: (tau, q, v) => tau_eff: applied joint forces plus joint spring-dampers */
void vt__joint_forces(const vt_model *m, vt_data *d) {
    /* gathered into pass order here, in one tight loop whose scattered reads overlap, rather than
     * one scattered read per body in step 2 */
    const int *src = m->tau_src;
    if (m->plan & VT_EFFECT_APPLIED)
        for (int i = 0; i < m->nv; i++) d->tau_eff[i] = d->tau[src[i]];
    else memset(d->tau_eff, 0, (size_t)m->nv * sizeof(double));
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s = 0; s < m->nsprings; s++) {
            const vt_spring *sp = &m->springs[s];
            d->tau_eff[sp->t] += -sp->k * (d->q[sp->q] - sp->qref) - sp->d * d->v[sp->v];
        }
    if (d->tau_extra)
        for (int i = 0; i < m->nv; i++) d->tau_eff[i] += d->tau_extra[src[i]];
}

/* applied body loads in body coordinates: force at the centre of mass, torque, both given in world
 * axes (model.md) */
void vt__applied_loads(const vt_model *m, vt_data *d) {
    for (int a = 0; a < m->napplied; a++) {
        const vt_applied *A = &m->applied[a];
        const double *E = d->Ew + 9 * A->body, *c = m->com + 3 * A->body;
        double *f = d->fext + 6 * A->body, t[3], tq[3];
        m3t_mulv(E, A->force, f);
        m3t_mulv(E, A->torque, tq);
        v3_cross(c, f, t);
        f[3] = t[0] + tq[0]; f[4] = t[1] + tq[1]; f[5] = t[2] + tq[2];
    }
}
