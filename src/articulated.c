/* Steps 2 and 8 of the seed for rigid bodies, one kernel per joint kind (compile-time runs); modal
 * bodies run modal.c's kernels from the same dispatch.
 *
 * Step 2 is written in the articulated-bias form of ERRATA.md: p_i = f_i + sum_j R_ji^T (p_j - M*_j a_j)
 * and a'_i = N'_ii (p_i - M*_i b_i) replace Eqs. 20, 28 and 35 (same algebra, no cancellation between
 * f*_i and the g*_j). M*_i is kept in symmetric storage, so it is symmetric by construction.
 * Each body hands its parent R^T M* A (Eq. 34's summand) and R^T (p - M* a); the parent adds its
 * children's in the fixed order of its child set S_{i+1}: the grouping of every sum depends on the
 * topology alone. */
#include "body_ops.h"
#include <string.h>

VT_INLINE void prefetch_fwd(const vt_data *d, const vt_pbody *P) {
    __builtin_prefetch(d->qdd + P->voff, 1);
    if (P->parent >= 0) {
        __builtin_prefetch(d->acc + 6 * P->parent);
        __builtin_prefetch(d->acc + 6 * P->parent + 5);
    }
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
    int lo, hi;              /* the bodies it serves: a child hands its share here when its parent is
                              * at or above lo, and a parent finds its children below hi here */
} share_stack;
/* GCC cannot see that who[top - 1] was written by the push that raised top: no entry is read
 * before it is pushed (share_stack starts empty), so its "may be used uninitialized" is silenced
 * here instead of clearing the stack on every run */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
/* one body of step 2; 0 when M'_i is singular */
VT_INLINE int back_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int axc, const int k, const int vel, const int grav,
                        const int app, share_stack *st) {
            const vt_pbody *P = &pb[k];
            const int ax = own_ax(kind, axc); /* the body's own axes: a permuted origin only moves the hand-off */
            if (kind == VT_K_FIXED && P->parent < 0) { /* welded to the world (or merged, pb_back): its M*_i
                                                        * would go nowhere; drop what its children handed it */
                for (int c = 0; c < P->nchild; c++) /* first child on top */
                    if (st->top > 0 && st->who[st->top - 1] == m->children[P->child_begin + c]) st->top--;
                return 1;
            }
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
                if (d->arm) D += d->arm[P->dof]; /* (M + A)^-1: an implicit step's shift (dynamics.c) */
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
                /* a ball's T_ii = [0; E3]: U its columns of M*, M'_i the block C, T^T p the angular
                 * part (the general products' numbers: their other terms are exact zeros) */
                const int sph = kind == VT_K_SPH, K = sph ? 3 : P->nv;
                const double *S = d->S + 6 * P->dof;
                double *U = d->U + 6 * P->dof, *L = d->L + P->d2;
                double Dm[36], rhs[6];
                if (sph)
                    _Pragma("GCC unroll 3")
                    for (int j = 0; j < 3; j++)
                        _Pragma("GCC unroll 3")
                        for (int i = 0; i < 3; i++) {
                            U[6 * j + i] = Ms.B[3 * i + j];
                            U[6 * j + 3 + i] = Ms.C[s3_index(i, j)];
                            if (i <= j) Dm[i * 3 + j] = Ms.C[s3_index(i, j)];
                        }
                else {
                    for (int j = 0; j < K; j++) sym6_mulv(&Ms, S + 6 * j, U + 6 * j);
                    for (int i = 0; i < K; i++)
                        for (int j = i; j < K; j++) {
                            const double *s = S + 6 * i, *u = U + 6 * j;
                            Dm[i * K + j] = s[0] * u[0] + s[1] * u[1] + s[2] * u[2] + s[3] * u[3] + s[4] * u[4] + s[5] * u[5];
                        }
                }
                if (d->arm)
                    for (int i = 0; i < K; i++) Dm[i * K + i] += d->arm[P->dof + i];
                if (!chol(K, Dm, L)) return 0;
                for (int i = 0; i < K; i++) {
                    const double *s = S + 6 * i, *u = U + 6 * i;
                    double x = tq[i];
                    if (sph) x += p[3 + i];
                    else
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
                for (int c = 0; c < 6; c++) /* M*_i's upper triangle, read off its blocks */
                    _Pragma("GCC unroll 36")
                    for (int r2 = 0; r2 <= c; r2++)
                        Dm[r2 * 6 + c] = c < 3 ? Ms.A[s3_index(r2, c)]
                                         : r2 < 3 ? Ms.B[3 * r2 + c - 3] : Ms.C[s3_index(r2 - 3, c - 3)];
                if (!chol(6, Dm, L)) return 0;
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) rhs[c] = tq[c] + p[c] - Mb[c];
                chol_solve_lower(6, L, rhs);
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) d->apr[P->dof + c] = rhs[c];
                /* con[k] stays zero; p - M* a = -tau exactly: the joint force's reaction on the parent */
                if (P->parent < 0) return 1;
                if (m->plan & VT_EFFECT_APPLIED || m->plan & VT_EFFECT_SPRINGS || d->tau_extra || d->minv) {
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
            share *out = NULL;
            if (kind != VT_K_FREE && P->parent >= st->lo && st->top < VT_SHARE_STACK) {
                st->who[st->top] = k;
                out = &st->s[st->top++];
            }
            inertia_to_parent(d, P, kind, axc, k, Ia, out ? &out->con : &d->con[k]);
            force_to_parent(d, P, kind, axc, k, pa, out ? out->pcon : d->pcon + 6 * k);
            return 1;
}

/* step 2 over [b, e), children first: (R_{i,i-1}, T_ii, b_i, M_i, f_i) => (M*_i, M'_i factor, N'_ii
 * via U, a'_i, and the parent's shares R^T M* A and R^T (p - M* a)), Eqs. 34, 36, 29, 28, 27.
 * Returns the largest pass index whose M'_i is singular (the first one a serial sweep meets), or -1. */
/* Body p's children outside the stack's bodies [p, hi) handed their shares through memory, maybe a
 * whole subtree ago: ask for them a few bodies ahead. */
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
 * (through pb[k - 16].voff, a scattered tau's address, it cost more than the whole gain). With far
 * (the tree outruns the last-level cache, m->stream_kinds) also the full pose and b_i of the kinds
 * that store them, and VT_AHEAD bodies ahead (pb[k - 8] is in by then) the per-dof lines. */
/* the full pose and b_i that step 1 stores for the kinds other than a sparse revolute joint */
VT_INLINE void prefetch_full_pose(const vt_data *d, int kind, int f) {
    __builtin_prefetch(d->El + 9 * f);
    __builtin_prefetch(d->bias + 6 * f);
    if (kind != VT_K_FIXED) __builtin_prefetch(d->rl + 3 * f);
}
VT_INLINE void prefetch_far_back(const vt_data *d, const vt_pbody *pb, int kind, int far, int f) {
    const char *q = (const char *)&pb[f];
    __builtin_prefetch(q);
    __builtin_prefetch(q + 64);
    __builtin_prefetch(q + 128);
    __builtin_prefetch(d->vel + 6 * f);
    __builtin_prefetch(d->cs + 3 * f);
    __builtin_prefetch(d->gb + 3 * f);
    if (kind != VT_K_REV && far) prefetch_full_pose(d, kind, f);
}
/* a multi-DOF joint's T_ii, its three lines (S exists only where a model has multi-DOF joints) */
VT_INLINE void prefetch_S(const vt_data *d, const vt_pbody *P) {
    const double *S = d->S + 6 * P->dof;
    __builtin_prefetch(S);
    __builtin_prefetch(S + 8);
    __builtin_prefetch(S + 16);
}
/* the per-dof lines of a body whose geometry is in: T_ii (multi-DOF), U, a' and M'_i's factor it writes */
VT_INLINE void prefetch_back_dof(const vt_data *d, const vt_pbody *P, int kind) {
    const double *U = d->U + 6 * P->dof, *L = d->L + P->d2;
    if (kind == VT_K_MULTI) prefetch_S(d, P);
    __builtin_prefetch(U, 1);
    __builtin_prefetch(d->apr + P->dof, 1);
    __builtin_prefetch(L, 1);
    if (kind == VT_K_MULTI || kind == VT_K_SPH) { /* up to 3 columns of U and a 3 x 3 factor */
        __builtin_prefetch(U + 8, 1);
        __builtin_prefetch(U + 16, 1);
        __builtin_prefetch(L + 8, 1);
    }
}
/* A body whose parent is in the same range (the same run where modal kernels run) hands its share
 * through a stack on the C stack, not through con/pcon. In reverse preorder the shares a body waits
 * for are on top of it, first child first: the children of p are p + 1 < c2 < ..., and the subtree
 * of each later child is done before the earlier ones. So the stack stays a few dozen entries deep
 * (108 at most on a 65536-body random tree; past 256, memory) and its top in L1: on a tree larger
 * than the caches no share goes to memory and back, where a non-first child's share waited a whole
 * subtree. A free joint hands nothing (con stays zero) and keeps memory. The same numbers are added
 * in the same order either way, so a range split differently by the parallel schedule moves a share
 * between stack and memory but never changes a bit. */
#define BACK_BODY(K, AX) ok = back_body(m, d, pb, K, AX, k, vel, grav, app, st)
#define BACK_RUN(K)                                                                                          \
    VT_INLINE int back_loop_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, int hi, int b,    \
                                int sparse, int vel, int grav, int app, share_stack *st, const int far) {   \
        for (int k = hi - 1; k >= lo; k--) {                                                                 \
            if (k - VT_AHEAD >= b) prefetch_shares(m, d, k - VT_AHEAD, st->hi);                              \
            if (k - VT_FAR >= b) prefetch_far_back(d, pb, K, far, k - VT_FAR);                               \
            if (far && k - VT_AHEAD >= b) prefetch_back_dof(d, &pb[k - VT_AHEAD], K);                        \
            int ok;                                                                                          \
            DISPATCH_AXIS(K, sparse, pb[k].ax, BACK_BODY);                                                   \
            if (!ok) return k;                                                                               \
        }                                                                                                    \
        return -1;                                                                                           \
    }                                                                                                        \
    static __attribute__((noinline)) int back_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int b, int sparse, int vel, int grav, int app, \
                                                      share_stack *st) {                                     \
        if ((m->stream_kinds >> K) & 1) /* far a constant in each loop */                                    \
            return back_loop_##K(m, d, pb, lo, hi, b, sparse, vel, grav, app, st, 1);                        \
        return back_loop_##K(m, d, pb, lo, hi, b, sparse, vel, grav, app, st, 0);                             \
    }
BACK_RUN(VT_K_FIXED) BACK_RUN(VT_K_REV) BACK_RUN(VT_K_PRI) BACK_RUN(VT_K_MULTI) BACK_RUN(VT_K_SPH) BACK_RUN(VT_K_FREE)
#pragma GCC diagnostic pop

int vt__back_range(const vt_model *m, vt_data *d, int b, int e) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) && !d->minv;
    const int grav = (m->plan & VT_EFFECT_GRAVITY) && !d->minv;
    const int loads = m->napplied > 0 || vt__host_loads(m, d), app = loads && !d->minv;
    /* with no body loads, the copy in which fixed joints cost nothing (topology.c); chosen by the
     * loads the data has, not by whether this sweep adds them, so that M^-1's own factors and a
     * forward call's are the same bits */
    const vt_pbody *const pb = m->pb_back && !loads ? m->pb_back : PB_BASE(m, d);
    /* Without modal kernels one stack serves the whole range: on a tree of mixed joints, whose runs
     * are a body or two long, a stack per run would send nearly every share through memory. The
     * modal kernels read every share from memory, so where they run each run keeps its own. */
    const int per_run = (m->plan & VT_EFFECT_FLEX) != 0;
    share_stack st;
    st.top = 0;
    st.lo = b;
    st.hi = e;
    for (int ru = m->run_of[e - 1]; ru >= 0 && m->runs[ru].end > b; ru--) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
        int bad = -1;
        if (per_run) { st.top = 0; st.lo = lo; st.hi = hi; }
#define LOOP(K) bad = back_run_##K(m, d, pb, lo, hi, b, m->runs[ru].sparse, vel, grav, app, &st)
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
VT_INLINE void fwd_body(const vt_model *m, vt_data *d, const vt_pbody *pb, const int kind, const int axc, const int k,
                        const int vel, const int loops) {
            const vt_pbody *P = &pb[k];
            const int ax = own_ax(kind, axc);
            const double *b = vel ? d->bias + 6 * k : zero6;
            double bs[6];
            if (kind == VT_K_REV && ax >= 0 && vel) { sparse_bias(d->vel + 6 * k, d->cs[3 * k + 2], ax, bs); b = bs; }
            const double *ap = P->parent >= 0 ? d->acc + 6 * P->parent : zero6;
            double *acc = d->acc + 6 * k, *qdd = d->qdd + P->voff;
            double x[6]; /* R_{i,i-1} v_dot_{i-1} */
            motion_from_parent(d, P, kind, axc, k, ap, x);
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
                const int sph = kind == VT_K_SPH, K = sph ? 3 : P->nv; /* a ball: T_ii = [0; E3] (step 2) */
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
                        zf[i] = sph ? f[3 + i]
                                    : sc[0] * f[0] + sc[1] * f[1] + sc[2] * f[2] + sc[3] * f[3] + sc[4] * f[4] + sc[5] * f[5];
                    }
                    chol_solve_lower(K, L, zf);
                }
                _Pragma("GCC unroll 36")
                for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
                for (int i = 0; i < K; i++) {
                    double qa = d->apr[P->dof + i] - z[i] + zf[i];
                    qdd[i] = qa;
                    if (sph) acc[3 + i] += qa;
                    else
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

/* Where the tree outruns the last-level cache (m->stream_kinds), the streams step 8 walks in pass
 * order, VT_FAR bodies ahead (as step 2's): the body's geometry, its pose (the compact one of a sparse
 * joint) and b_i, and the line of v_dot_i it writes; the per-dof lines follow from pb
 * (prefetch_fwd_dof, VT_AHEAD bodies ahead, once it is in). */
VT_INLINE void prefetch_far_fwd(const vt_data *d, const vt_pbody *pb, int kind, int f) {
    __builtin_prefetch(&pb[f]);
    if (kind == VT_K_PRI || kind == VT_K_REV) __builtin_prefetch((const char *)&pb[f] + 128); /* the axis */
    __builtin_prefetch(d->acc + 6 * f, 1);
    if (kind == VT_K_REV) { __builtin_prefetch(d->cs + 3 * f); __builtin_prefetch(d->vel + 6 * f); return; }
    prefetch_full_pose(d, kind, f);
}
VT_INLINE void prefetch_fwd_dof(const vt_data *d, const vt_pbody *P, int kind) {
    const double *U = d->U + 6 * P->dof;
    __builtin_prefetch(U);
    __builtin_prefetch(d->apr + P->dof);
    __builtin_prefetch(d->L + P->d2);
    __builtin_prefetch(d->qdd + P->voff, 1);
    if (kind == VT_K_MULTI || kind == VT_K_SPH) { __builtin_prefetch(U + 8); __builtin_prefetch(U + 16); }
    if (kind == VT_K_MULTI) prefetch_S(d, P);
}

/* step 8 over [b, e), parents first: (A'_{i,i-1}, a'_i, v_dot_{i-1}) => v'_dot_i (Eq. 25), v_dot_i (Eq. 7):
 * v'_dot_i = a'_i - M'^-1 U^T (R_{i,i-1} v_dot_{i-1}),  v_dot_i = R_{i,i-1} v_dot_{i-1} + T_ii v'_dot_i + b_i */
#define FWD_BODY(K, AX) fwd_body(m, d, pb, K, AX, k, vel, loops)
#define FWD_RUN(K)                                                                                           \
    VT_INLINE void fwd_loop_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, int hi, int e,    \
                                int sparse, int vel, int loops, const int far) {                            \
        for (int k = lo; k < hi; k++) {                                                                      \
            if (k + VT_AHEAD < e) prefetch_fwd(d, &pb[k + VT_AHEAD]);                                        \
            if (far && k + VT_AHEAD < e) prefetch_fwd_dof(d, &pb[k + VT_AHEAD], K);                          \
            if (far && k + VT_FAR < e) prefetch_far_fwd(d, pb, K, k + VT_FAR);                               \
            DISPATCH_AXIS(K, sparse, pb[k].ax, FWD_BODY);                                                    \
        }                                                                                                    \
    }                                                                                                        \
    static __attribute__((noinline)) void fwd_run_##K(const vt_model *m, vt_data *d, const vt_pbody *pb, int lo, \
                                                      int hi, int e, int sparse, int vel, int loops) {       \
        if ((m->stream_kinds >> K) & 1) fwd_loop_##K(m, d, pb, lo, hi, e, sparse, vel, loops, 1);            \
        else fwd_loop_##K(m, d, pb, lo, hi, e, sparse, vel, loops, 0);                                       \
    }
FWD_RUN(VT_K_FIXED) FWD_RUN(VT_K_REV) FWD_RUN(VT_K_PRI) FWD_RUN(VT_K_MULTI) FWD_RUN(VT_K_SPH) FWD_RUN(VT_K_FREE)

void vt__fwd_range(const vt_model *m, vt_data *d, int b, int e) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) && !d->minv, loops = (m->plan & VT_EFFECT_LOOPS) && d->minv != 1;
    /* the same geometry as steps 1 and 2 read: with flex off, a joint on a node has the node's frame
     * at the current eta, and its pb.ax (the sparse kernels' flag) is that frame's, not the rest one's */
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int ru = m->run_of[b]; ru < m->nruns && m->runs[ru].begin < e; ru++) {
        const int lo = m->runs[ru].begin > b ? m->runs[ru].begin : b, hi = m->runs[ru].end < e ? m->runs[ru].end : e;
#define LOOP(K) fwd_run_##K(m, d, pb, lo, hi, e, m->runs[ru].sparse, vel, loops)
#define MODAL_LOOP for (int k = lo; k < hi; k++) vt__modal_fwd(m, d, k, vel, loops)
        DISPATCH_KIND(m->runs[ru].kind);
#undef LOOP
#undef MODAL_LOOP
    }
}
