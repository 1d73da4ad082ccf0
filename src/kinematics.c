/* Step 1 of the seed: the forward kinematics pass, one kernel per joint kind (compile-time runs).
 * (q, v) => (R_{i,i-1} as El, rl and cs; T_ii of multi-DOF joints; v_i, Eq. 6; b_i, Eq. 8; world
 * rotations; gravity in body axes). */
#include "body_ops.h"

/* local pose of body k's frame in its parent's: R_{i,i-1} as (E, r), into E and r (the caller
 * stores them). Writes T_ii (MULTI) and T_dot_ii v' (MULTI, into cd) where asked. */
/* pb: the bodies' geometry (PB_BASE), read once per range so that the calls in the kernels (sin, cos)
 * do not make the compiler reload it */
VT_INLINE void local_pose(const vt_model *m, vt_data *d, const vt_pbody *pb, int kind, const int ax, int k, double *cd,
                          double E[9], double r[3]) {
    const vt_pbody *P = &pb[k];
    const double *q = d->q + P->qoff;
    switch (kind) {
    case VT_K_REV: { /* R0 Rot(a, q) = R0 + sin q R0[a]x + (1 - cos q) R0[a]x^2 */
        double s = sin(q[0]), c1 = 1 - cos(q[0]);
        if (ax >= 0) { /* R0 = E3, a = e_ax: the same sums without their zero terms */
            sparse_rotation(ax, 1 - c1, s, E);
            d->cs[3 * k] = 1 - c1; /* what steps 2 and 8 rebuild it from (compact_pose) */
            d->cs[3 * k + 1] = s;
        } else
            _Pragma("GCC unroll 36")
            for (int t = 0; t < 9; t++) E[t] = P->R0[t] + s * P->RK[t] + c1 * P->RK2[t];
        r[0] = P->p0[0]; r[1] = P->p0[1]; r[2] = P->p0[2];
        break;
    }
    case VT_K_PRI:
        memcpy(E, P->R0, 9 * sizeof(double));
        _Pragma("GCC unroll 36")
        for (int t = 0; t < 3; t++) r[t] = P->p0[t] + P->R0a[t] * q[0];
        break;
    case VT_K_FIXED:
        memcpy(E, P->R0, 9 * sizeof(double));
        memcpy(r, P->p0, 3 * sizeof(double));
        break;
    default: { /* MULTI, SPH, FREE: the generic joint kinematics, then the input frame */
        double Ej[9], rj[3], t[3];
        const double *qd = cd ? d->v + P->voff : NULL;
        double Sdummy[36];
        double *S = (kind == VT_K_MULTI) ? d->S + 6 * P->dof : Sdummy;
        joint_kin(&m->jg[k], q, qd, Ej, rj, S, cd);
        m3_mul(P->R0, Ej, E);
        m3_mulv(P->R0, rj, t);
        r[0] = P->p0[0] + t[0]; r[1] = P->p0[1] + t[1]; r[2] = P->p0[2] + t[2];
        break;
    }
    }
}

/* one body of step 1 */
VT_INLINE void kin_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int axc, const int k, const int want_vel,
                        const int want_world, const int want_grav) {
            const vt_pbody *P = &pb[k];
            /* perm: E = P R, R (E below) about e_ax; a prismatic or fixed joint's ax is VT_AX_EYE or -1 */
            const int perm = kind == VT_K_REV && axc >= 3, ax = kind == VT_K_REV ? sparse_ax(axc) : axc;
            double cd[6] = {0, 0, 0, 0, 0, 0};
            double E[9], r[3];
            local_pose(m, d, pb, kind, ax, k, (want_vel && kind == VT_K_MULTI) ? cd : NULL, E, r);
            /* What steps 2 and 8 read back (compact_pose): a sparse joint's rotation as its two numbers
             * (cs), and r_i only where it moves (a revolute or fixed joint's is p0, set once in rl by
             * vt_data_create). The full E and b_i of a sparse joint are stored too when the loop stage or
             * the world-pose readers want them (want_world: loops, applied loads, vt_kinematics). */
            if (kind == VT_K_REV && ax >= 0) /* with E's two numbers (local_pose): qd for b_i, in pass order */
                d->cs[3 * k + 2] = d->v[P->voff];
            if (perm) perm_rows(P, E, d->El + 9 * k); /* the full P R, for the loop stage and the
                                                        * joint-space functions' general products */
            else if (!(kind == VT_K_REV && ax >= 0) || want_world) memcpy(d->El + 9 * k, E, sizeof E);
            if (kind != VT_K_REV && kind != VT_K_FIXED) memcpy(d->rl + 3 * k, r, sizeof r);
            if (want_world) { /* world pose: rotation and origin */
                const double *Ep = P->parent >= 0 ? d->Ew + 9 * P->parent : eye3;
                if (perm) { /* Ew = (Ep P) R */
                    double EpP[9];
                    perm_cols(P, Ep, EpP);
                    m3_mul_ax(EpP, E, d->Ew + 9 * k, ax);
                } else
                    m3_mul_ax(Ep, E, d->Ew + 9 * k, ax);
                double t[3];
                m3_mulv(Ep, r, t);
                const double *rp = P->parent >= 0 ? d->rw + 3 * P->parent : zero6;
                d->rw[3 * k] = rp[0] + t[0]; d->rw[3 * k + 1] = rp[1] + t[1]; d->rw[3 * k + 2] = rp[2] + t[2];
            }
            if (want_grav) { /* g_b = E^T g_b(parent): gravity in body axes without world rotations */
                const double *gp = P->parent >= 0 ? d->gb + 3 * P->parent : m->gravity;
                double gj[3];
                if (perm) { perm_T3(P, gp, gj); gp = gj; }
                m3t_mulv_ax(E, gp, d->gb + 3 * k, ax);
            }
            if (!want_vel) return;
            const double *vp = P->parent >= 0 ? d->vel + 6 * P->parent : zero6;
            const double *qd = d->v + P->voff;
            double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
            double sq[6] = {0, 0, 0, 0, 0, 0}; /* T_ii v'_i */
            if (perm) perm_motion(P, E, ax, vp, v);
            else sv_xform_motion_ax(E, r, vp, v, ax);
            if (kind == VT_K_REV && ax >= 0) { /* T_ii v'_i = qd e_ax (angular); b_i = v_i x (T_ii v'_i) (sparse_bias), kept only where
                            * the loop stage reads it: steps 2 and 8 form it from v_i again */
                v[3 + ax] += qd[0];
                if (want_world) sparse_bias(v, qd[0], ax, b);
                return;
            }
            switch (kind) {
            case VT_K_REV:
                sq[3] = P->axis[0] * qd[0]; sq[4] = P->axis[1] * qd[0]; sq[5] = P->axis[2] * qd[0];
                break;
            case VT_K_PRI:
                sq[0] = P->axis[0] * qd[0]; sq[1] = P->axis[1] * qd[0]; sq[2] = P->axis[2] * qd[0];
                break;
            case VT_K_MULTI: {
                const double *S = d->S + 6 * P->dof;
                for (int j = 0; j < P->nv; j++)
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++) sq[c] += S[6 * j + c] * qd[j];
                break;
            }
            case VT_K_SPH: sq[3] = qd[0]; sq[4] = qd[1]; sq[5] = qd[2]; break;
            case VT_K_FREE: for (int c = 0; c < 6; c++) sq[c] = qd[c]; break;
            default: break;
            }
            _Pragma("GCC unroll 36")
            for (int c = 0; c < 6; c++) v[c] += sq[c];
            /* b_i = R_dot v_{i-1} + T_dot v' = v_i x (T_ii v'_i) + T_dot_ii v'_i */
            double t[6];
            sv_crm(v, sq, t);
            _Pragma("GCC unroll 36")
            for (int c = 0; c < 6; c++) b[c] = t[c] + cd[c];
        }

VT_INLINE void prefetch_kin(const vt_data *d, const vt_pbody *P) {
    __builtin_prefetch(d->q + P->qoff);
    __builtin_prefetch(d->v + P->voff);
    if (P->parent >= 0) {
        __builtin_prefetch(d->vel + 6 * P->parent);
        __builtin_prefetch(d->vel + 6 * P->parent + 5);
        __builtin_prefetch(d->gb + 3 * P->parent);
    }
}

/* Where the tree outruns the last-level cache (m->stream_kinds, schedule.c), the streams step 1
 * walks in pass order, VT_FAR bodies ahead (as step 2's, articulated.c): the body's geometry (with
 * R0 where the kind reads it), a multi-DOF joint's primitives, and the lines it writes. Only
 * addresses known without a load. On a tree that fits they cost issue slots for nothing, so each run
 * function has both loops (far a constant). */
VT_INLINE void prefetch_far_kin(const vt_model *m, const vt_data *d, const vt_pbody *pb, int kind, int f) {
    const char *q = (const char *)&pb[f];
    __builtin_prefetch(q);
    __builtin_prefetch(d->vel + 6 * f, 1);
    __builtin_prefetch(d->gb + 3 * f, 1);
    if (kind == VT_K_REV) { __builtin_prefetch(d->cs + 3 * f, 1); return; }
    __builtin_prefetch(q + 128);
    __builtin_prefetch(q + 192);
    if (kind == VT_K_PRI) __builtin_prefetch(q + offsetof(vt_pbody, R0a));
    if (kind == VT_K_MULTI) {
        const char *g = (const char *)&m->jg[f];
        __builtin_prefetch(g);
        __builtin_prefetch(g + 64);
        __builtin_prefetch(g + 128);
    }
    __builtin_prefetch(d->bias + 6 * f, 1);
    __builtin_prefetch(d->El + 9 * f, 1);
}

/* step 1 over the pass-order range [b, e), parents first: (q, v) => (R_{i,i-1}, T_ii, v_i by Eq. 6,
 * b_i by Eq. 8; world rotations, gravity in body axes). Dispatch once per run of same-kind bodies. */
/* One function per kernel kind and stage (not inlined into the dispatcher): each is compiled on its
 * own, so that what one kind's code needs (the modal kernels' calls, say) cannot change how another
 * kind's loop is optimised. The call costs once per run of bodies. A revolute run picks the sparse
 * kernels per body (pb.ax) only where most of its bodies have them (run.sparse, topology.c); the
 * others run the general kernel with no per-body choice. Steps 1, 2 and 8 read the same flag, so a
 * body's b_i is written and read by the same kind of kernel. */
#define KIN_BODY(K, AX) kin_body(m, d, pb, K, AX, k, want_vel, world, want_grav)
#define KIN_RUN(K)                                                                                           \
    VT_INLINE void kin_loop_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, int hi, int e,    \
                                int sparse, int want_vel, int want_world, const int *world_at, int want_grav, \
                                const int far) {                                                             \
        for (int k = lo; k < hi; k++) {                                                                      \
            if (k + VT_AHEAD < e) prefetch_kin(d, &pb[k + VT_AHEAD]);                                        \
            if (far && k + VT_FAR < e) prefetch_far_kin(m, d, pb, K, k + VT_FAR);                            \
            const int world = want_world || (world_at && world_at[k]);                                      \
            DISPATCH_AXIS(K, sparse, pb[k].ax, KIN_BODY);                                                    \
        }                                                                                                    \
    }                                                                                                        \
    static __attribute__((noinline)) void kin_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int e, int sparse, int want_vel, int want_world,  \
                                                      const int *world_at, int want_grav) {                  \
        if ((m->stream_kinds >> K) & 1) /* far a constant in each loop */                                    \
            kin_loop_##K(m, d, pb, lo, hi, e, sparse, want_vel, want_world, world_at, want_grav, 1);         \
        else kin_loop_##K(m, d, pb, lo, hi, e, sparse, want_vel, want_world, world_at, want_grav, 0);        \
    }
KIN_RUN(VT_K_FIXED) KIN_RUN(VT_K_REV) KIN_RUN(VT_K_PRI) KIN_RUN(VT_K_MULTI) KIN_RUN(VT_K_SPH) KIN_RUN(VT_K_FREE)

void vt__kin_range(const vt_model *m, vt_data *d, int b, int e, int want_vel, int want_world, int want_grav) {
    const vt_pbody *const pb = PB_BASE(m, d);
    /* VT_WORLD_PATHS: the loop stage reads world poses, E and b_i at the loop ends and up their paths
     * alone (act_n[k] > 0: k is an ancestor-or-self of an end), so the rest of the tree skips them */
    const int *const world_at = want_world == VT_WORLD_PATHS ? m->act_n : NULL;
    want_world = want_world == VT_WORLD_ALL;
    for (int ru = m->run_of[b]; ru < m->nruns && m->runs[ru].begin < e; ru++) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
#define LOOP(K) kin_run_##K(m, d, pb, lo, hi, e, m->runs[ru].sparse, want_vel, want_world, world_at, want_grav)
#define MODAL_LOOP                                                                                           \
    for (int k = lo; k < hi; k++) vt__modal_kin(m, d, k, want_vel, want_world || (world_at && world_at[k]), want_grav)
        DISPATCH_KIND(m->runs[ru].kind);
#undef LOOP
#undef MODAL_LOOP
    }
}

void vt__kinematics_pass(const vt_model *m, vt_data *d, int want_vel, int want_world, int want_grav) {
    vt__kin_range(m, d, 0, m->n, want_vel, want_world, want_grav);
}
