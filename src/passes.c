/* The seed's steps 1, 2 and 8 for rigid trees, one kernel per joint kind (compile-time runs).
 *
 * Step 2 is written in the articulated-bias form of ERRATA.md: p_i = f_i + sum_j R_ji^T (p_j - M*_j a_j)
 * and a'_i = N'_ii (p_i - M*_i b_i) replace Eqs. 20, 28 and 35 (same algebra, no cancellation between
 * f*_i and the g*_j). M*_i is kept in symmetric storage, so it is symmetric by construction.
 * Each body hands its parent R^T M* A (Eq. 34's summand) and R^T (p - M* a); the parent adds its
 * children's in the fixed order of its child set S_{i+1}: the grouping of every sum depends on the
 * topology alone. */
#include "joints.h"
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

static const double zero6[6] = {0, 0, 0, 0, 0, 0};
static const double eye3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

/* run LOOP(K) with K the run's joint kind as a compile-time constant: one loop per kind, so that
 * every kernel is specialised and no body branches on its joint type */
#define DISPATCH_KIND(kind)                                                                                  \
    switch (kind) {                                                                                          \
    case VT_K_FIXED: LOOP(VT_K_FIXED); break;                                                                \
    case VT_K_REV: LOOP(VT_K_REV); break;                                                                    \
    case VT_K_PRI: LOOP(VT_K_PRI); break;                                                                    \
    case VT_K_MULTI: LOOP(VT_K_MULTI); break;                                                                \
    case VT_K_SPH: LOOP(VT_K_SPH); break;                                                                    \
    DISPATCH_MODAL                                                                                           \
    }
#ifdef VT_NO_MODAL /* built without modal bodies: the rigid kernels alone, reading the model's geometry */
#define DISPATCH_MODAL default: LOOP(VT_K_FREE); break;
#define PB_BASE(m, d) ((m)->pb)
#else
#define DISPATCH_MODAL case VT_K_FREE: LOOP(VT_K_FREE); break; default: MODAL_LOOP; break;
#define PB_BASE(m, d) ((d)->pb) /* the geometry at the current eta when flex is off */
#endif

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

/* b_i = v_i x (qd e_ax) of a sparse revolute joint, its zero terms left out (i, j != ax: v[3 + ax]
 * does not enter). Step 1 and steps 2 and 8 form it with this one expression, so the same bits. */
VT_INLINE void sparse_bias(const double v[6], const double w, const int ax, double b[6]) {
    const int i = (ax + 1) % 3, j = (ax + 2) % 3;
    b[ax] = 0; b[i] = v[j] * w; b[j] = -(v[i] * w);
    b[3 + ax] = 0; b[3 + i] = v[3 + j] * w; b[3 + j] = -(v[3 + i] * w);
}

/* E of a sparse revolute joint about e_ax: E3 off the plane of rotation, e on its diagonal (e = 1 -
 * (1 - cos q), Rodrigues' sum without its zero terms), -s / s off it. Step 1 forms it from q, steps 2
 * and 8 from the two numbers step 1 kept (cs): the same numbers. */
VT_INLINE void sparse_rotation(const int ax, const double e, const double s, double E[9]) {
    const int i = (ax + 1) % 3, j = (ax + 2) % 3;
    _Pragma("GCC unroll 36")
    for (int t = 0; t < 9; t++) E[t] = 0;
    E[4 * ax] = 1;
    E[4 * i] = e; E[4 * j] = e;
    E[3 * i + j] = -s; E[3 * j + i] = s;
}

/* steps 2 and 8: R_{i,i-1} of body k as step 1 left it. A sparse revolute joint's E is rebuilt from
 * cs in registers (E3 off the plane of rotation, e = 1 - (1 - cos q), s = sin q: step 1's numbers);
 * a revolute or fixed joint's r is p0. On trees larger than the caches this is most of what the
 * passes would stream: 24 bytes for a sparse joint (with qd for b_i) against 144 for (E, r, b_i). */
VT_INLINE void compact_pose(const vt_data *d, const vt_pbody *P, const int kind, const int ax, const int k, double Eb[9],
                            const double **E, const double **r) {
    if (kind == VT_K_REV && ax >= 0) {
        sparse_rotation(ax, d->cs[3 * k], d->cs[3 * k + 1], Eb);
        *E = Eb;
    } else
        *E = d->El + 9 * k;
    *r = (kind == VT_K_REV || kind == VT_K_FIXED) ? P->p0 : d->rl + 3 * k;
}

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
VT_INLINE void kin_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int ax, const int k, const int want_vel,
                        const int want_world, const int want_grav) {
            const vt_pbody *P = &pb[k];
            double cd[6] = {0, 0, 0, 0, 0, 0};
            double E[9], r[3];
            local_pose(m, d, pb, kind, ax, k, (want_vel && kind == VT_K_MULTI) ? cd : NULL, E, r);
            /* What steps 2 and 8 read back (compact_pose): a sparse joint's rotation as its two numbers
             * (cs), and r_i only where it moves (a revolute or fixed joint's is p0, set once in rl by
             * vt_data_create). The full E and b_i of a sparse joint are stored too when the loop stage or
             * the world-pose readers want them (want_world: loops, applied loads, vt_kinematics). */
            if (kind == VT_K_REV && ax >= 0) /* with E's two numbers (local_pose): qd for b_i, in pass order */
                d->cs[3 * k + 2] = d->v[P->voff];
            if (!(kind == VT_K_REV && ax >= 0) || want_world) memcpy(d->El + 9 * k, E, sizeof E);
            if (kind != VT_K_REV && kind != VT_K_FIXED) memcpy(d->rl + 3 * k, r, sizeof r);
            if (want_world) { /* world pose: rotation and origin */
                const double *Ep = P->parent >= 0 ? d->Ew + 9 * P->parent : eye3;
                m3_mul_ax(Ep, E, d->Ew + 9 * k, ax);
                double t[3];
                m3_mulv(Ep, r, t);
                const double *rp = P->parent >= 0 ? d->rw + 3 * P->parent : zero6;
                d->rw[3 * k] = rp[0] + t[0]; d->rw[3 * k + 1] = rp[1] + t[1]; d->rw[3 * k + 2] = rp[2] + t[2];
            }
            if (want_grav) /* g_b = E^T g_b(parent): gravity in body axes without world rotations */
                m3t_mulv_ax(E, P->parent >= 0 ? d->gb + 3 * P->parent : m->gravity, d->gb + 3 * k, ax);
            if (!want_vel) return;
            const double *vp = P->parent >= 0 ? d->vel + 6 * P->parent : zero6;
            const double *qd = d->v + P->voff;
            double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
            double sq[6] = {0, 0, 0, 0, 0, 0}; /* T_ii v'_i */
            sv_xform_motion_ax(E, r, vp, v, ax);
            if (ax >= 0) { /* T_ii v'_i = qd e_ax (angular); b_i = v_i x (T_ii v'_i) (sparse_bias), kept only where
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

/* On trees whose scene order is not the pass order (random and binary trees, say) q, v and qdd are
 * read at scattered places (layout order; tau_eff is gathered into pass order by step 0), and a
 * parent other than k - 1 was visited a whole subtree ago: ask for body k's of those a few bodies
 * ahead, so the misses overlap the work. */
#define VT_AHEAD 8
#define VT_FAR 16 /* the streams of step 2 (prefetch_far_back) */
VT_INLINE void prefetch_kin(const vt_data *d, const vt_pbody *P) {
    __builtin_prefetch(d->q + P->qoff);
    __builtin_prefetch(d->v + P->voff);
    if (P->parent >= 0) {
        __builtin_prefetch(d->vel + 6 * P->parent);
        __builtin_prefetch(d->vel + 6 * P->parent + 5);
        __builtin_prefetch(d->gb + 3 * P->parent);
    }
}
VT_INLINE void prefetch_fwd(const vt_data *d, const vt_pbody *P) {
    __builtin_prefetch(d->qdd + P->voff, 1);
    if (P->parent >= 0) {
        __builtin_prefetch(d->acc + 6 * P->parent);
        __builtin_prefetch(d->acc + 6 * P->parent + 5);
    }
}

/* step 1 over the pass-order range [b, e), parents first: (q, v) => (R_{i,i-1}, T_ii, v_i by Eq. 6,
 * b_i by Eq. 8; world rotations, gravity in body axes). Dispatch once per run of same-kind bodies. */
/* One function per kernel kind and stage (not inlined into the dispatcher): each is compiled on its
 * own, so that what one kind's code needs (the modal kernels' calls, say) cannot change how another
 * kind's loop is optimised. The call costs once per run of bodies. A revolute run picks the sparse
 * kernels per body (pb.ax) only where most of its bodies have them (run.sparse, topology.c); the
 * others run the general kernel with no per-body choice. Steps 1, 2 and 8 read the same flag, so a
 * body's b_i is written and read by the same kind of kernel. */
#define KIN_BODY(K, AX) kin_body(m, d, pb, K, AX, k, want_vel, want_world, want_grav)
#define KIN_RUN(K)                                                                                           \
    static __attribute__((noinline)) void kin_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int sparse, int want_vel, int want_world, int want_grav) { \
        for (int k = lo; k < hi; k++) {                                                                      \
            if (k + VT_AHEAD < hi) prefetch_kin(d, &pb[k + VT_AHEAD]);                                       \
            if (K != VT_K_REV || !sparse) KIN_BODY(K, -1);                                                   \
            else                                                                                             \
                switch (pb[k].ax) {                                                                          \
                case 0: KIN_BODY(K, 0); break;                                                               \
                case 1: KIN_BODY(K, 1); break;                                                               \
                case 2: KIN_BODY(K, 2); break;                                                               \
                default: KIN_BODY(K, -1); break;                                                             \
                }                                                                                            \
        }                                                                                                    \
    }
KIN_RUN(VT_K_FIXED) KIN_RUN(VT_K_REV) KIN_RUN(VT_K_PRI) KIN_RUN(VT_K_MULTI) KIN_RUN(VT_K_SPH) KIN_RUN(VT_K_FREE)

void vt__kin_range(const vt_model *m, vt_data *d, int b, int e, int want_vel, int want_world, int want_grav) {
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int ru = m->run_of[b]; ru < m->nruns && m->runs[ru].begin < e; ru++) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
#define LOOP(K) kin_run_##K(m, d, pb, lo, hi, m->runs[ru].sparse, want_vel, want_world, want_grav)
#define MODAL_LOOP for (int k = lo; k < hi; k++) vt__modal_kin(m, d, k, want_vel, want_world, want_grav)
        DISPATCH_KIND(m->runs[ru].kind);
#undef LOOP
#undef MODAL_LOOP
    }
}

/* Cholesky of a symmetric K x K (upper triangle of A read), lower factor into L. 0 if not PD. */
static inline int chol(int K, const double *A, double *L) {
    for (int j = 0; j < K; j++) {
        double s = A[j * K + j];
        for (int t = 0; t < j; t++) s -= L[j * K + t] * L[j * K + t];
        if (!(s > 0)) return 0;
        L[j * K + j] = sqrt(s);
        for (int i = j + 1; i < K; i++) {
            double x = A[j * K + i];
            for (int t = 0; t < j; t++) x -= L[i * K + t] * L[j * K + t];
            L[i * K + j] = x / L[j * K + j];
        }
        for (int i = 0; i < j; i++) L[i * K + j] = 0;
    }
    return 1;
}

static vt_status singular(const vt_model *m, const vt_data *d, int k, vt_error *err) {
    int i = m->scene_of_pass[k];
    if (!vt__modal_mass_ok(m, d, k))
        return vt__fail(err, VT_E_SINGULAR,
                        "body '%s': the modal mass matrix M_i(eta) is not positive definite at this eta (the "
                        "deformation is too large for the small-deformation model)",
                        m->body_name[i]);
    return vt__fail(err, VT_E_SINGULAR,
                    "joint '%s' (body '%s'): the articulated inertia M'_i (Eq. 36) is singular: the joint "
                    "moves no inertia (massless subtree?)",
                    m->joint_name[i], m->body_name[i]);
}

/* what a body hands its parent (Eq. 34's summand R^T M* A, and R^T (p - M* a)), and the stack of
 * them that a run keeps (see BACK_RUN) */
typedef struct {
    sym6 con;
    double pcon[6];
} share;
#define VT_SHARE_STACK 256
typedef struct {
    share s[VT_SHARE_STACK];
    int who[VT_SHARE_STACK]; /* the body whose share it is */
    int top;
    int lo;                  /* the run's first body: a parent below it is in another run */
} share_stack;
/* GCC cannot see that who[top - 1] was written by the push that raised top: no entry is read
 * before it is pushed (share_stack starts empty), so its "may be used uninitialized" is silenced
 * here instead of clearing the stack on every run */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
/* one body of step 2; 0 when M'_i is singular */
VT_INLINE int back_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int ax, const int k, const int vel, const int grav,
                        const int app, share_stack *st) {
            const vt_pbody *P = &pb[k];
            sym6 Ms;          /* M*_i, Eq. (34) */
            sym6_rigid(P->mass, P->mc, P->Io, &Ms);
            double p[6] = {0, 0, 0, 0, 0, 0}; /* p_i: f_i plus the children's articulated bias */
            const double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
            double bs[6];
            if (kind == VT_K_REV && ax >= 0 && vel) { sparse_bias(v, d->cs[3 * k + 2], ax, bs); b = bs; }
            if (vel) { /* f_inertial = -v x* (M v) */
                double h[6], t[6];
                rb_momentum(P->mass, P->mc, P->Io, v, h);
                sv_crf(v, h, t);
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) p[c] = -t[c];
            }
            if (grav) { /* m g_b at the centre of mass: torque mc x g_b */
                double t[3];
                const double *gb = d->gb + 3 * k;
                const double m0 = P->mass;
                v3_cross(P->mc, gb, t);
                p[0] += m0 * gb[0]; p[1] += m0 * gb[1]; p[2] += m0 * gb[2];
                p[3] += t[0]; p[4] += t[1]; p[5] += t[2];
            }
            if (app)
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) p[c] += d->fext[6 * k + c];
            for (int c = 0; c < P->nchild; c++) {
                int j = m->children[P->child_begin + c];
                /* the children on the stack are on top, first child first (reverse preorder) */
                const share *sj = st->top > 0 && st->who[st->top - 1] == j ? &st->s[--st->top] : NULL;
                sym6_add(&Ms, sj ? &sj->con : &d->con[j]);
                const double *pj = sj ? sj->pcon : d->pcon + 6 * j;
                _Pragma("GCC unroll 36")
                for (int t = 0; t < 6; t++) p[t] += pj[t];
            }
            const double *tq = d->tau_eff + P->dof;
            double Mb[6] = {0, 0, 0, 0, 0, 0};
            if (vel) sym6_mulv_ax(&Ms, b, Mb, ax); /* b[ax] = b[3 + ax] = 0 on a sparse joint */
            double pa[6]; /* p_i - M*_i a_i, a_i = b_i + T_ii a'_i (Eq. 32) */
            sym6 *Ia = &Ms; /* becomes the articulated inertia in place, once U and M* b are taken */
            switch (kind) {
            case VT_K_REV: case VT_K_PRI: {
                const double *a = P->axis;
                double *u = d->U + 6 * P->dof; /* M*_i T_ii */
                if (kind == VT_K_REV && ax >= 0) { /* a = e_ax: column ax of [B; C] */
                    const double *B = Ms.B;
                    u[0] = B[ax]; u[1] = B[3 + ax]; u[2] = B[6 + ax];
                    u[3] = Ms.C[s3_index(0, ax)]; u[4] = Ms.C[s3_index(1, ax)]; u[5] = Ms.C[s3_index(2, ax)];
                } else if (kind == VT_K_REV) { /* [B a; C a] */
                    const double *B = Ms.B;
                    u[0] = B[0] * a[0] + B[1] * a[1] + B[2] * a[2];
                    u[1] = B[3] * a[0] + B[4] * a[1] + B[5] * a[2];
                    u[2] = B[6] * a[0] + B[7] * a[1] + B[8] * a[2];
                    s3_mulv(Ms.C, a, u + 3);
                } else { /* [A a; B^T a] */
                    const double *B = Ms.B;
                    s3_mulv(Ms.A, a, u);
                    u[3] = B[0] * a[0] + B[3] * a[1] + B[6] * a[2];
                    u[4] = B[1] * a[0] + B[4] * a[1] + B[7] * a[2];
                    u[5] = B[2] * a[0] + B[5] * a[1] + B[8] * a[2];
                }
                double D = kind == VT_K_REV ? ax_dot(a, u + 3, ax) : a[0] * u[0] + a[1] * u[1] + a[2] * u[2]; /* M'_i, Eq. 36 */
                if (!(D > 0) || !isfinite(D)) return 0;
                double Dinv = 1.0 / D;
                double sp = kind == VT_K_REV ? ax_dot(a, p + 3, ax) : a[0] * p[0] + a[1] * p[1] + a[2] * p[2];
                double rhs = tq[0] + sp;
                if (vel && ax >= 0) {
                    double ub = 0;
                    int first = 1;
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++)
                        if (c != ax && c != 3 + ax) { ub = first ? u[c] * b[c] : ub + u[c] * b[c]; first = 0; }
                    rhs -= ub;
                } else if (vel)
                    rhs -= u[0] * b[0] + u[1] * b[1] + u[2] * b[2] + u[3] * b[3] + u[4] * b[4] + u[5] * b[5];
                double ap = rhs * Dinv; /* a'_i, Eq. 28 */
                d->L[P->d2] = Dinv;
                d->apr[P->dof] = ap;
                if (P->parent < 0) break;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) pa[c] = p[c] - Mb[c] - u[c] * ap;
                sym6_sub_outer(Ia, u, Dinv);
                break;
            }
            case VT_K_MULTI: case VT_K_SPH: {
                const int K = P->nv;
                const double *S = d->S + 6 * P->dof;
                double *U = d->U + 6 * P->dof, *L = d->L + P->d2;
                double Dm[36], rhs[6];
                for (int j = 0; j < K; j++) sym6_mulv(&Ms, S + 6 * j, U + 6 * j);
                for (int i = 0; i < K; i++)
                    for (int j = i; j < K; j++) {
                        const double *s = S + 6 * i, *u = U + 6 * j;
                        Dm[i * K + j] = s[0] * u[0] + s[1] * u[1] + s[2] * u[2] + s[3] * u[3] + s[4] * u[4] + s[5] * u[5];
                    }
                if (!chol(K, Dm, L)) return 0;
                for (int i = 0; i < K; i++) {
                    const double *s = S + 6 * i, *u = U + 6 * i;
                    double x = tq[i];
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++) x += s[c] * p[c];
                    if (vel)
                        _Pragma("GCC unroll 36")
                        for (int c = 0; c < 6; c++) x -= u[c] * b[c];
                    rhs[i] = x;
                }
                chol_solve_lower(K, L, rhs);
                for (int i = 0; i < K; i++) d->apr[P->dof + i] = rhs[i];
                if (P->parent < 0) break;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) {
                    double x = p[c] - Mb[c];
                    for (int i = 0; i < K; i++) x -= U[6 * i + c] * rhs[i];
                    pa[c] = x;
                }
                /* M* - U M'^-1 U^T = M* - Y^T Y with Y = L^-1 U^T */
                double Y[36];
                for (int i = 0; i < K; i++)
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++) {
                        double x = U[6 * i + c];
                        for (int t = 0; t < i; t++) x -= L[i * K + t] * Y[6 * t + c];
                        Y[6 * i + c] = x / L[i * K + i];
                    }
                for (int i = 0; i < K; i++) sym6_sub_outer(Ia, Y + 6 * i, 1.0);
                break;
            }
            case VT_K_FREE: {
                /* T_ii = E6: M'_i = M*_i, and nothing is handed to the parent (A' = -R exactly) */
                double *L = d->L + P->d2, Dm[36], rhs[6];
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) {
                    double col[6];
                    sym6_col(&Ms, c, col);
                    for (int r2 = 0; r2 <= c; r2++) Dm[r2 * 6 + c] = col[r2];
                }
                if (!chol(6, Dm, L)) return 0;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) rhs[c] = tq[c] + p[c] - Mb[c];
                chol_solve_lower(6, L, rhs);
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) d->apr[P->dof + c] = rhs[c];
                /* con[k] stays zero; p - M* a = -tau exactly: the joint force's reaction on the parent */
                if (P->parent < 0) return 1;
                if (m->plan & VT_EFFECT_APPLIED || m->plan & VT_EFFECT_SPRINGS) {
                    double mt[6];
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++) mt[c] = -tq[c];
                    sv_xform_force_T(d->El + 9 * k, d->rl + 3 * k, mt, d->pcon + 6 * k);
                }
                return 1;
            }
            default: /* FIXED: b_i = 0, the whole M*_i goes to the parent */
                if (P->parent < 0) break;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) pa[c] = p[c];
                break;
            }
            if (P->parent < 0) return 1;
            double Eb[9];
            const double *E, *r;
            compact_pose(d, P, kind, ax, k, Eb, &E, &r);
            share *out = NULL;
            if (kind != VT_K_FREE && P->parent >= st->lo && st->top < VT_SHARE_STACK) {
                st->who[st->top] = k;
                out = &st->s[st->top++];
            }
            sym6_to_parent_ax(E, r, Ia, out ? &out->con : &d->con[k], ax);
            sv_xform_force_T_ax(E, r, pa, out ? out->pcon : d->pcon + 6 * k, ax);
            return 1;
}

/* step 2 over [b, e), children first: (R_{i,i-1}, T_ii, b_i, M_i, f_i) => (M*_i, M'_i factor, N'_ii
 * via U, a'_i, and the parent's shares R^T M* A and R^T (p - M* a)), Eqs. 34, 36, 29, 28, 27.
 * Returns the largest pass index whose M'_i is singular (the first one a serial sweep meets), or -1. */
/* Body p's children in other runs handed their shares through memory, maybe a whole subtree ago
 * (the ones in p's run are on the stack): ask for them a few bodies ahead. */
VT_INLINE void prefetch_shares(const vt_model *m, const vt_data *d, int p, int hi) {
    if (p + m->subtree_size[p] <= hi) return; /* its whole subtree is in the run: nothing in memory */
    const vt_pbody *P = &m->pb[p];
    for (int c = 0; c < P->nchild; c++) {
        const int j = m->children[P->child_begin + c];
        if (j < hi) continue;
        const char *a = (const char *)&d->con[j];
        __builtin_prefetch(a);
        __builtin_prefetch(a + 64);
        __builtin_prefetch(a + 128);
        __builtin_prefetch(d->pcon + 6 * j);
    }
}
/* The streams step 2 walks in pass order, VT_FAR bodies ahead: on trees larger than the caches the
 * hardware prefetcher alone falls behind on them, mostly on the three lines of pb. Only addresses
 * known without a load: a prefetch whose address waits on a missing line holds up retirement
 * (through pb[k - 16].voff, a scattered tau's address, it cost more than the whole gain). */
VT_INLINE void prefetch_far_back(const vt_data *d, const vt_pbody *pb, int f) {
    const char *q = (const char *)&pb[f];
    __builtin_prefetch(q);
    __builtin_prefetch(q + 64);
    __builtin_prefetch(q + 128);
    __builtin_prefetch(d->vel + 6 * f);
    __builtin_prefetch(d->cs + 3 * f);
    __builtin_prefetch(d->gb + 3 * f);
}
/* A body whose parent is in the same run hands its share through a stack on the C stack, not through
 * con/pcon. In reverse preorder the shares a body waits for are on top of it, first child first:
 * the children of p are p + 1 < c2 < ..., and the subtree of each later child is done before the
 * earlier ones. So the stack stays a few dozen entries deep (108 at most on a 65536-body random
 * tree; past 256, memory) and its top in L1: on a tree larger than the caches no share goes to
 * memory and back, where a non-first child's share waited a whole subtree. A free joint hands
 * nothing (con stays zero) and keeps memory. The same numbers are added in the same order either
 * way, so a range split differently by the parallel schedule moves a share between stack and memory
 * but never changes a bit. */
#define BACK_BODY(K, AX) back_body(m, d, pb, K, AX, k, vel, grav, app, &st)
#define BACK_RUN(K)                                                                                          \
    static __attribute__((noinline)) int back_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int sparse, int vel, int grav, int app) {      \
        share_stack st;                                                                                      \
        st.top = 0;                                                                                          \
        st.lo = lo;                                                                                          \
        for (int k = hi - 1; k >= lo; k--) {                                                                 \
            if (k - VT_AHEAD >= lo) prefetch_shares(m, d, k - VT_AHEAD, hi);                                 \
            if (k - VT_FAR >= lo) prefetch_far_back(d, pb, k - VT_FAR);                                      \
            int ok;                                                                                          \
            if (K != VT_K_REV || !sparse) ok = BACK_BODY(K, -1);                                             \
            else                                                                                             \
                switch (pb[k].ax) {                                                                          \
                case 0: ok = BACK_BODY(K, 0); break;                                                         \
                case 1: ok = BACK_BODY(K, 1); break;                                                         \
                case 2: ok = BACK_BODY(K, 2); break;                                                         \
                default: ok = BACK_BODY(K, -1); break;                                                       \
                }                                                                                            \
            if (!ok) return k;                                                                               \
        }                                                                                                    \
        return -1;                                                                                           \
    }
BACK_RUN(VT_K_FIXED) BACK_RUN(VT_K_REV) BACK_RUN(VT_K_PRI) BACK_RUN(VT_K_MULTI) BACK_RUN(VT_K_SPH) BACK_RUN(VT_K_FREE)
#pragma GCC diagnostic pop

int vt__back_range(const vt_model *m, vt_data *d, int b, int e) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0;
    const int grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int app = m->napplied > 0 || (d->cb != NULL && (m->plan & VT_EFFECT_APPLIED));
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int ru = m->run_of[e - 1]; ru >= 0 && m->runs[ru].end > b; ru--) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
        int bad = -1;
#define LOOP(K) bad = back_run_##K(m, d, pb, lo, hi, m->runs[ru].sparse, vel, grav, app)
#define MODAL_LOOP                                                                                           \
    for (int k = hi - 1; k >= lo && bad < 0; k--)                                                            \
        if (vt__modal_back(m, d, k, vel, grav, app) <= 0) bad = k
        DISPATCH_KIND(m->runs[ru].kind);
#undef LOOP
#undef MODAL_LOOP
        if (bad >= 0) return bad;
    }
    return -1;
}

/* one body of step 8 */
VT_INLINE void fwd_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int ax, const int k,
                        const int vel, const int loops) {
            const vt_pbody *P = &pb[k];
            const double *b = vel ? d->bias + 6 * k : zero6;
            double bs[6];
            if (kind == VT_K_REV && ax >= 0 && vel) { sparse_bias(d->vel + 6 * k, d->cs[3 * k + 2], ax, bs); b = bs; }
            const double *ap = P->parent >= 0 ? d->acc + 6 * P->parent : zero6;
            double *acc = d->acc + 6 * k, *qdd = d->qdd + P->voff;
            double x[6]; /* R_{i,i-1} v_dot_{i-1} */
            double Eb[9];
            const double *E, *r;
            compact_pose(d, P, kind, ax, k, Eb, &E, &r);
            sv_xform_motion_ax(E, r, ap, x, ax);
            switch (kind) {
            case VT_K_REV: case VT_K_PRI: {
                const double *u = d->U + 6 * P->dof, *a = P->axis;
                double z = u[0] * x[0] + u[1] * x[1] + u[2] * x[2] + u[3] * x[3] + u[4] * x[4] + u[5] * x[5];
                double qa = d->apr[P->dof] - d->L[P->d2] * z;
                if (loops) { /* + N'_ii f^Gamma*_i (Eq. 25): f^Gamma*_i = H_i^T lambda (Eq. 37 in closed form),
                              * so M'^-1 a^T H_i^T lambda = sum of z lambda, z = M'^-1 a^T h per row of H_i */
                    double sf = 0; /* the body's rows are contiguous in Zall */
                    for (int j = m->act_grow[m->act_begin[k]], je = m->act_grow[m->act_begin[k + 1]]; j < je; j++)
                        sf += d->Zall[j] * d->lambda[m->grow_lambda[j]];
                    qa += sf;
                }
                qdd[0] = qa;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
                if (kind == VT_K_REV && ax >= 0) acc[3 + ax] += qa;
                else if (kind == VT_K_REV) { acc[3] += a[0] * qa; acc[4] += a[1] * qa; acc[5] += a[2] * qa; }
                else { acc[0] += a[0] * qa; acc[1] += a[1] * qa; acc[2] += a[2] * qa; }
                break;
            }
            case VT_K_MULTI: case VT_K_SPH: {
                const int K = P->nv;
                const double *U = d->U + 6 * P->dof, *S = d->S + 6 * P->dof, *L = d->L + P->d2;
                double z[6];
                for (int i = 0; i < K; i++) {
                    const double *u = U + 6 * i;
                    z[i] = u[0] * x[0] + u[1] * x[1] + u[2] * x[2] + u[3] * x[3] + u[4] * x[4] + u[5] * x[5];
                }
                chol_solve_lower(K, L, z);
                double zf[6] = {0, 0, 0, 0, 0, 0};
                if (loops) { /* N'_ii f^Gamma*_i */
                    const double *f = d->fG + 6 * k;
                    for (int i = 0; i < K; i++) {
                        const double *sc = S + 6 * i;
                        zf[i] = sc[0] * f[0] + sc[1] * f[1] + sc[2] * f[2] + sc[3] * f[3] + sc[4] * f[4] + sc[5] * f[5];
                    }
                    chol_solve_lower(K, L, zf);
                }
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
                for (int i = 0; i < K; i++) {
                    double qa = d->apr[P->dof + i] - z[i] + zf[i];
                    qdd[i] = qa;
                    _Pragma("GCC unroll 36")
                    for (int c = 0; c < 6; c++) acc[c] += S[6 * i + c] * qa;
                }
                break;
            }
            case VT_K_FREE: { /* T_ii = E6, M'^-1 U^T = E6 */
                double zf[6] = {0, 0, 0, 0, 0, 0};
                if (loops) {
                    for (int c = 0; c < 6; c++) zf[c] = d->fG[6 * k + c];
                    chol_solve_lower(6, d->L + P->d2, zf);
                }
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) {
                    double a1 = d->apr[P->dof + c] + zf[c];
                    qdd[c] = a1 - x[c];
                    acc[c] = a1 + b[c];
                }
                break;
            }
            default:
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
                break;
            }
        }

/* step 8 over [b, e), parents first: (A'_{i,i-1}, a'_i, v_dot_{i-1}) => v'_dot_i (Eq. 25), v_dot_i (Eq. 7):
 * v'_dot_i = a'_i - M'^-1 U^T (R_{i,i-1} v_dot_{i-1}),  v_dot_i = R_{i,i-1} v_dot_{i-1} + T_ii v'_dot_i + b_i */
#define FWD_BODY(K, AX) fwd_body(m, d, pb, K, AX, k, vel, loops)
#define FWD_RUN(K)                                                                                           \
    static __attribute__((noinline)) void fwd_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int sparse, int vel, int loops) {              \
        for (int k = lo; k < hi; k++) {                                                                      \
            if (k + VT_AHEAD < hi) prefetch_fwd(d, &pb[k + VT_AHEAD]);                                       \
            if (K != VT_K_REV || !sparse) FWD_BODY(K, -1);                                                   \
            else                                                                                             \
                switch (pb[k].ax) {                                                                          \
                case 0: FWD_BODY(K, 0); break;                                                               \
                case 1: FWD_BODY(K, 1); break;                                                               \
                case 2: FWD_BODY(K, 2); break;                                                               \
                default: FWD_BODY(K, -1); break;                                                             \
                }                                                                                            \
        }                                                                                                    \
    }
FWD_RUN(VT_K_FIXED) FWD_RUN(VT_K_REV) FWD_RUN(VT_K_PRI) FWD_RUN(VT_K_MULTI) FWD_RUN(VT_K_SPH) FWD_RUN(VT_K_FREE)

void vt__fwd_range(const vt_model *m, vt_data *d, int b, int e) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, loops = (m->plan & VT_EFFECT_LOOPS) != 0;
    /* the same geometry as steps 1 and 2 read: with flex off, a joint on a node has the node's frame
     * at the current eta, and its pb.ax (the sparse kernels' flag) is that frame's, not the rest one's */
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int ru = m->run_of[b]; ru < m->nruns && m->runs[ru].begin < e; ru++) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
#define LOOP(K) fwd_run_##K(m, d, pb, lo, hi, m->runs[ru].sparse, vel, loops)
#define MODAL_LOOP for (int k = lo; k < hi; k++) vt__modal_fwd(m, d, k, vel, loops)
        DISPATCH_KIND(m->runs[ru].kind);
#undef LOOP
#undef MODAL_LOOP
    }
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

void vt__kinematics_pass(const vt_model *m, vt_data *d, int want_vel, int want_world, int want_grav) {
    vt__kin_range(m, d, 0, m->n, want_vel, want_world, want_grav);
}

/* on a failure only (nothing is paid when all is well): a non-finite number in the state itself is
 * the cause to report, naming the coordinate and its joint */
static vt_status bad_state(const vt_model *m, const vt_data *d, vt_error *err) {
    const struct { const double *x; int n; const char *name; } arr[3] = {{d->q, m->nq, "q"}, {d->v, m->nv, "v"}, {d->tau, m->nv, "tau"}};
    for (int a = 0; a < 3; a++)
        for (int k = 0; k < arr[a].n; k++)
            if (!isfinite(arr[a].x[k]))
                return vt__fail(err, VT_E_NUMERIC, "the state is not finite: %s[%d] = %g (joint '%s')", arr[a].name, k,
                                arr[a].x[k], m->joint_name[vt__body_of_coord(m, k, a == 0)]);
    return VT_OK;
}

/* the output guard: never hand out a non-finite number as a result */
static vt_status check_finite(const vt_model *m, const vt_data *d, vt_error *err) {
    for (int k = 0; k < m->nv; k++)
        if (!isfinite(d->qdd[k]))
            return vt__fail(err, VT_E_NUMERIC,
                            "joint '%s': the acceleration is not finite (ill-posed or overflowing state)",
                            m->joint_name[vt__body_of_coord(m, k, 0)]);
    return VT_OK;
}

/* (q, v, tau) => (qdd, body_acc): steps 0, 1, 2, 8, serially or branch-parallel (parallel.c); the
 * same numbers either way */
vt_status vt__forward_impl(const vt_model *m, vt_data *d, int allow_parallel, vt_error *err) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    struct timespec t0, t1;
    if (d->profile) clock_gettime(CLOCK_MONOTONIC, &t0);
    vt__joint_forces(m, d);
    if (m->flex_locked) vt__flex_lock(m, d);
    d->have_world_pos = 0;
    int bad;
    const int loops = (m->plan & VT_EFFECT_LOOPS) != 0, cb = d->cb != NULL && (m->plan & VT_EFFECT_APPLIED);
    if (allow_parallel && !cb && vt__use_parallel(m, d)) {
        vt_status st = VT_OK;
        bad = vt__forward_parallel(m, d, &st, err);
        if (bad < 0 && st != VT_OK) return st;
    } else {
        vt__kin_range(m, d, 0, m->n, vel || cb, m->napplied > 0 || loops || cb, grav);
        if (cb) memset(d->fext, 0, sizeof(double) * 6 * (size_t)m->n);
        if (m->napplied) vt__applied_loads(m, d);
        d->cb_power = 0;
        if (cb) { /* the host's forces, into fext and tau_eff */
            d->have_world_pos = 1;
            d->in_cb = 1;
            d->cb(m, d, d->cb_user);
            d->in_cb = 0;
        }
        bad = vt__back_range(m, d, 0, m->n);
        if (bad < 0 && loops) { /* steps 3-7 */
            vt_status st = vt__loops_solve(m, d, 0, err);
            if (st != VT_OK) return st;
        }
        if (bad < 0) vt__fwd_range(m, d, 0, m->n);
    }
    if (d->profile) {
        clock_gettime(CLOCK_MONOTONIC, &t1);
        d->prof_ns[0] += 1e9 * (double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec);
    }
    if (bad >= 0) return bad_state(m, d, err) != VT_OK ? VT_E_NUMERIC : singular(m, d, bad, err);
    vt_status st = check_finite(m, d, err);
    if (st != VT_OK && bad_state(m, d, err) != VT_OK) return VT_E_NUMERIC;
    return st;
}

vt_status vt_forward(const vt_model *m, vt_data *d, vt_error *err) {
    if (!m || !d) return vt__fail(err, VT_E_INPUT, "vt_forward: NULL %s", m ? "data" : "model");
    if (d->m != m) return vt__fail(err, VT_E_INPUT, "vt_forward: the data was made for another model");
    return vt__forward_impl(m, d, 1, err);
}

/* ---- the operators of one body that steps 3-7 need (loops.c); not in the hot path ---------- */

/* T_ii, 6 x nv, column j at S + 6 j */
void vt__body_S(const vt_model *m, const vt_data *d, int k, double *S) {
    const vt_pbody *P = &m->pb[k];
    for (int c = 0; c < 6 * P->nv; c++) S[c] = 0;
    switch (P->kind) {
    case VT_K_REV: S[3] = P->axis[0]; S[4] = P->axis[1]; S[5] = P->axis[2]; break;
    case VT_K_PRI: S[0] = P->axis[0]; S[1] = P->axis[1]; S[2] = P->axis[2]; break;
    case VT_K_MULTI: case VT_K_SPH: memcpy(S, d->S + 6 * P->dof, sizeof(double) * 6 * (size_t)P->nv); break;
    case VT_K_FREE: for (int c = 0; c < 6; c++) S[7 * c] = 1; break;
    default: break;
    }
}

/* z = M'^-1 U^T x (nv): minus A'_{i,i-1} applied to R_{i,i-1}-transported x */
void vt__apply_DinvUt(const vt_model *m, const vt_data *d, int k, const double x[6], double *z) {
    const vt_pbody *P = &m->pb[k];
    const double *U = d->U + 6 * P->dof;
    switch (P->kind) {
    case VT_K_REV: case VT_K_PRI:
        z[0] = d->L[P->d2] * (U[0] * x[0] + U[1] * x[1] + U[2] * x[2] + U[3] * x[3] + U[4] * x[4] + U[5] * x[5]);
        break;
    case VT_K_MULTI: case VT_K_SPH:
        for (int i = 0; i < P->nv; i++) {
            const double *u = U + 6 * i;
            z[i] = u[0] * x[0] + u[1] * x[1] + u[2] * x[2] + u[3] * x[3] + u[4] * x[4] + u[5] * x[5];
        }
        chol_solve_lower(P->nv, d->L + P->d2, z);
        break;
    case VT_K_FREE: for (int c = 0; c < 6; c++) z[c] = x[c]; break;
    default: break;
    }
}

/* z = M'^-1 T^T f (nv): N'_ii f */
void vt__apply_DinvSt(const vt_model *m, const vt_data *d, int k, const double f[6], double *z) {
    const vt_pbody *P = &m->pb[k];
    double S[36];
    if (P->nv == 0) return;
    vt__body_S(m, d, k, S);
    for (int i = 0; i < P->nv; i++) {
        const double *s = S + 6 * i;
        z[i] = s[0] * f[0] + s[1] * f[1] + s[2] * f[2] + s[3] * f[3] + s[4] * f[4] + s[5] * f[5];
    }
    if (P->kind == VT_K_REV || P->kind == VT_K_PRI) z[0] *= d->L[P->d2];
    else chol_solve_lower(P->nv, d->L + P->d2, z);
}

/* out = U y (U = M*_i T_ii; for a free joint U = M*_i, recovered from its factor) */
void vt__apply_U(const vt_model *m, const vt_data *d, int k, const double *y, double out[6]) {
    const vt_pbody *P = &m->pb[k];
    for (int c = 0; c < 6; c++) out[c] = 0;
    if (P->kind == VT_K_FREE) { /* M* = L L^T */
        const double *L = d->L + P->d2;
        double t[6];
        for (int i = 0; i < 6; i++) { double x = 0; for (int j = i; j < 6; j++) x += L[j * 6 + i] * y[j]; t[i] = x; }
        for (int i = 0; i < 6; i++) { double x = 0; for (int j = 0; j <= i; j++) x += L[i * 6 + j] * t[j]; out[i] = x; }
        return;
    }
    const double *U = d->U + 6 * P->dof;
    for (int i = 0; i < P->nv; i++)
        for (int c = 0; c < 6; c++) out[c] += U[6 * i + c] * y[i];
}
