/* What the stages of a forward call share, below them all: the dispatch of a run of same-kind
 * bodies to its specialised kernel, the compact pose that steps 2 and 8 read back from step 1, the
 * small factorisations of M'_i, and (body_ops.c) the S, U and D^-1 products of one body that the loop
 * stage and the integrators need. Header-inline where a pass inlines it into every body. */
#ifndef VT_BODY_OPS_H
#define VT_BODY_OPS_H
#include "joints.h"
#include <math.h>
#include <string.h>

static const double zero6[6] __attribute__((unused)) = {0, 0, 0, 0, 0, 0};
static const double eye3[9] __attribute__((unused)) = {1, 0, 0, 0, 1, 0, 0, 0, 1};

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
/* one body k of a run of kind K: BODY(K, AX) with AX the sparse kernels' choice as a compile-time
 * constant where the run has them (run.sparse: 1, or 2 with turned origins; pb[k].ax in 0..5 on a
 * revolute joint, sparse_ax, or VT_AX_EYE on a prismatic or fixed one), else -1 */
#define DISPATCH_AXIS(K, sparse, ax, BODY)                                                                    \
    do {                                                                                                     \
        if ((K) == VT_K_PRI || (K) == VT_K_FIXED) {                                                          \
            if ((sparse) && (ax) == VT_AX_EYE) BODY(K, VT_AX_EYE);                                           \
            else BODY(K, -1);                                                                                \
        } else if ((K) != VT_K_REV || !(sparse)) BODY(K, -1);                                                \
        else if ((sparse) == 1) /* no turned origins in the run: the shorter switch (a longer one cost a */ \
            switch (ax) {        /* random tree's revolute run 10%) */                                       \
            case 0: BODY(K, 0); break;                                                                       \
            case 1: BODY(K, 1); break;                                                                       \
            case 2: BODY(K, 2); break;                                                                       \
            default: BODY(K, -1); break;                                                                     \
            }                                                                                                \
        else                                                                                                 \
            switch (ax) {                                                                                    \
            case 0: BODY(K, 0); break;                                                                       \
            case 1: BODY(K, 1); break;                                                                       \
            case 2: BODY(K, 2); break;                                                                       \
            default:                                                                                         \
                if ((ax) < 3) BODY(K, -1);                                                                   \
                else if ((ax) == 3) BODY(K, 3);                                                              \
                else if ((ax) == 4) BODY(K, 4);                                                              \
                else BODY(K, 5);                                                                             \
                break;                                                                                       \
            }                                                                                                \
    } while (0)
#ifdef VT_NO_MODAL /* built without modal bodies: the rigid kernels alone, reading the model's geometry */
#define DISPATCH_MODAL default: LOOP(VT_K_FREE); break;
#define PB_BASE(m, d) ((m)->pb)
#else
#define DISPATCH_MODAL case VT_K_FREE: LOOP(VT_K_FREE); break; default: MODAL_LOOP; break;
#define PB_BASE(m, d) ((d)->pb) /* the geometry at the current eta when flex is off */
#endif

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
    if (kind == VT_K_REV && ax >= 0 && ax < 3) {
        sparse_rotation(ax, d->cs[3 * k], d->cs[3 * k + 1], Eb);
        *E = Eb;
    } else /* a permuted origin's full P R too (step 1 stores it), for the general products */
        *E = d->El + 9 * k;
    *r = (kind == VT_K_REV || kind == VT_K_FIXED) ? P->p0 : d->rl + 3 * k;
}

/* The sparse axis of a kernel choice ax (DISPATCH_AXIS): 0..2, also for an origin rotated by a
 * signed permutation P (ax 3..5), or -1. Through such an origin E = P Rot(e_t, q): the kernels run
 * the sparse products in the joint's input frame, with the origin there (pJ = P^T p0), and what
 * comes from the parent or goes back to it is permuted exactly (sign flips and moves, no rounding):
 * x_J = P^T x for motion vectors, P f and P M P^T for forces and inertias. */
VT_INLINE int sparse_ax(const int ax) { return ax >= 3 ? ax - 3 : ax; }
/* the axis a kernel's own-frame products of body kind `kind` use: a revolute joint's sparse axis,
 * else -1 (a prismatic or fixed joint's VT_AX_EYE shapes only its transforms) */
VT_INLINE int own_ax(const int kind, const int ax) { return kind == VT_K_REV ? sparse_ax(ax) : -1; }
static const double vt_sign[2] __attribute__((unused)) = {1.0, -1.0};
/* y = P^T x (3-vectors; y may not be x) */
VT_INLINE void perm_T3(const vt_pbody *P, const double x[3], double y[3]) {
    _Pragma("GCC unroll 3")
    for (int j = 0; j < 3; j++) y[j] = vt_sign[(P->qsign >> j) & 1] * x[P->qi[j]];
}
/* y = P x */
VT_INLINE void perm_3(const vt_pbody *P, const double x[3], double y[3]) {
    _Pragma("GCC unroll 3")
    for (int i = 0; i < 3; i++) y[i] = vt_sign[(P->psign >> i) & 1] * x[P->pi[i]];
}
/* out = P R (R's rows moved and signed) and out = A P (A's columns moved and signed), 3 x 3 */
VT_INLINE void perm_rows(const vt_pbody *P, const double R[9], double out[9]) {
    _Pragma("GCC unroll 3")
    for (int i = 0; i < 3; i++) {
        const double si = vt_sign[(P->psign >> i) & 1];
        const double *Ri = R + 3 * P->pi[i];
        out[3 * i] = si * Ri[0]; out[3 * i + 1] = si * Ri[1]; out[3 * i + 2] = si * Ri[2];
    }
}
VT_INLINE void perm_cols(const vt_pbody *P, const double A[9], double out[9]) {
    _Pragma("GCC unroll 3")
    for (int j = 0; j < 3; j++) {
        const double sj = vt_sign[(P->qsign >> j) & 1];
        const int c = P->qi[j];
        out[j] = sj * A[c]; out[3 + j] = sj * A[3 + c]; out[6 + j] = sj * A[6 + c];
    }
}
/* y = X x through a turned origin, R the sparse rotation about e_sa: x_J = P^T x, then the sparse
 * product in the joint's input frame (origin pJ) */
VT_INLINE void perm_motion(const vt_pbody *P, const double R[9], const int sa, const double xp[6], double y[6]) {
    double xj[6];
    perm_T3(P, xp, xj);
    perm_T3(P, xp + 3, xj + 3);
    sv_xform_motion_ax(R, P->pJ, xj, y, sa);
}
/* out = P M P^T blockwise (A, B, C each P X P^T) */
VT_INLINE void perm_sym6(const vt_pbody *P, const sym6 *M, sym6 *out) {
    double s[3];
    _Pragma("GCC unroll 3")
    for (int i = 0; i < 3; i++) s[i] = vt_sign[(P->psign >> i) & 1];
    _Pragma("GCC unroll 3")
    for (int a = 0; a < 3; a++)
        _Pragma("GCC unroll 3")
        for (int b = 0; b < 3; b++) {
            const double sab = s[a] * s[b];
            const int pa = P->pi[a], pb = P->pi[b];
            out->B[3 * a + b] = sab * M->B[3 * pa + pb];
            if (b < a) continue;
            out->A[s3_index(a, b)] = sab * M->A[s3_index(pa, pb)];
            out->C[s3_index(a, b)] = sab * M->C[s3_index(pa, pb)];
        }
}
/* y = X x: a parent's motion vector in body k's axes, for the kernel choice ax (steps 1 and 8) */
VT_INLINE void motion_from_parent(const vt_data *d, const vt_pbody *P, const int kind, const int ax, const int k,
                                  const double xp[6], double y[6]) {
    double Eb[9];
    if (kind == VT_K_REV && ax >= 3) {
        sparse_rotation(ax - 3, d->cs[3 * k], d->cs[3 * k + 1], Eb);
        perm_motion(P, Eb, ax - 3, xp, y);
        return;
    }
    const double *E, *r;
    compact_pose(d, P, kind, ax, k, Eb, &E, &r);
    sv_xform_motion_ax(E, r, xp, y, ax);
}
/* y = X^T f: body k's force in its parent's axes (steps 2, and M^-1's bias pass) */
VT_INLINE void force_to_parent(const vt_data *d, const vt_pbody *P, const int kind, const int ax, const int k,
                               const double f[6], double y[6]) {
    double Eb[9];
    if (kind == VT_K_REV && ax >= 3) {
        double t[6];
        sparse_rotation(ax - 3, d->cs[3 * k], d->cs[3 * k + 1], Eb);
        sv_xform_force_T_ax(Eb, P->pJ, f, t, ax - 3);
        perm_3(P, t, y);
        perm_3(P, t + 3, y + 3);
        return;
    }
    const double *E, *r;
    compact_pose(d, P, kind, ax, k, Eb, &E, &r);
    sv_xform_force_T_ax(E, r, f, y, ax);
}
/* out = X^T M X: body k's articulated inertia in its parent's axes (step 2) */
VT_INLINE void inertia_to_parent(const vt_data *d, const vt_pbody *P, const int kind, const int ax, const int k,
                                 const sym6 *M, sym6 *out) {
    double Eb[9];
    if (kind == VT_K_REV && ax >= 3) {
        sym6 t;
        sparse_rotation(ax - 3, d->cs[3 * k], d->cs[3 * k + 1], Eb);
        sym6_to_parent_ax(Eb, P->pJ, M, &t, ax - 3);
        perm_sym6(P, &t, out);
        return;
    }
    const double *E, *r;
    compact_pose(d, P, kind, ax, k, Eb, &E, &r);
    sym6_to_parent_ax(E, r, M, out, ax);
}

/* On trees whose scene order is not the pass order (random and binary trees, say) q, v and qdd are
 * read at scattered places (layout order; tau_eff is gathered into pass order by step 0), and a
 * parent other than k - 1 was visited a whole subtree ago: ask for body k's of those a few bodies
 * ahead, so the misses overlap the work. */
#define VT_AHEAD 8
#define VT_FAR 16 /* the pass-order streams of step 2, and of steps 1, 2 and 8 past the last-level cache */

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


/* the operators of one body that steps 3-7 and the integrators need (body_ops.c); not on the hot path */
/* T_ii, 6 x nv, column j at S + 6 j */
VT_HIDDEN void vt__body_S(const vt_model *m, const vt_data *d, int k, double *S);
/* z = M'^-1 U^T x (nv): minus A'_{i,i-1} applied to R_{i,i-1}-transported x */
VT_HIDDEN void vt__apply_DinvUt(const vt_model *m, const vt_data *d, int k, const double x[6], double *z);
/* out = U y (U = M*_i T_ii; for a free joint U = M*_i, recovered from its factor) */
VT_HIDDEN void vt__apply_U(const vt_model *m, const vt_data *d, int k, const double *y, double out[6]);
#endif
