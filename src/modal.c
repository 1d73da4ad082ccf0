/* Nonrigid (modal) bodies in the seed's passes: a body i with m_i modal coordinates has the body
 * velocity v_i = [v; w; eta_dot] (6 + m_i), T_ii = blockdiag(T_joint, E_m) and v'_i = [rho_i; eta_dot_i];
 * a joint on a node of a modal parent has R_{i,i-1} = [X [E6 | G]; 0] (modal_t.h), so only the
 * 6 x 6 rigid block of the child's articulated inertia and the first 6 entries of its articulated
 * bias reach the parent, and the parent's modal rows receive G^T of them.
 *
 * These kernels (kind VT_K_MODAL) run only for modal bodies and for joints on nodes; the rest of a
 * mixed model keeps the rigid kernels of kinematics.c and articulated.c. With the flex effect off no body runs them: the
 * modal bodies become rigid at their current eta (vt__flex_lock). */
#include "body_ops.h"
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* a kernel's workspace in data->mws. Step 2 condenses the modes out of M*_i before the joint
 * (M'_i = T^T M*_i T is factored in blocks, eta first): with M*_i = [[A, B], [B^T, C]] (A 6 x 6,
 * B 6 x m, C m x m), C = Lc Lc^T, W = Lc^-1 B^T and A~ = A - W^T W, the joint sees the rigid
 * A~ (its As = A~ S, D = S^T A~ S = Ld Ld^T), and M'_i = L L^T with L = [[Lc, 0], [(W S)^T, Ld]].
 * What step 8 and the loop stage need of a'_i: rho' (joint part) and z (the modes' part before Lc^-T). */
/* rd holds the factors' reciprocal pivots, 1 / Lc_ii then 1 / Ld_aa: the solves multiply by them, so
 * that no division sits on the passes' chain of dependent operations (step 8's eta'' of a body feeds
 * its children's accelerations at once). */
typedef struct {
    double *Gp, *S, *Lc, *W, *WS, *As, *Ld, *rho, *z, *hx, *hm, *hp, *rd;
} mws_t;

static int ws_size(int mp, int nvj, int nm) {
    return 6 * mp + 6 * nvj + nm * nm + 6 * nm + nm * nvj + 6 * nvj + nvj * nvj + nvj + nm + 6 * mp + mp * mp + mp +
           nm + nvj;
}

/* the workspace of a body with mp node modes, nvj joint and nm own coordinates (constants where
 * the caller's are) */
static inline __attribute__((always_inline)) mws_t ws_at(const vt_data *d, const vt_mbody *B, const int mp,
                                                          const int nvj, const int nm) {
    mws_t w;
    double *p = d->mws + B->ws;
    w.Gp = p; p += 6 * mp;
    w.S = p; p += 6 * nvj;
    w.Lc = p; p += nm * nm;
    w.W = p; p += 6 * nm;
    w.WS = p; p += nm * nvj;
    w.As = p; p += 6 * nvj;
    w.Ld = p; p += nvj * nvj;
    w.rho = p; p += nvj;
    w.z = p; p += nm;
    w.hx = p; p += 6 * mp;
    w.hm = p; p += mp * mp;
    w.hp = p; p += mp;
    w.rd = p;
    return w;
}

static inline mws_t ws_of(const vt_model *m, const vt_data *d, const vt_mbody *B) {
    return ws_at(d, B, B->mp, m->pb[B->body].nv, B->nm);
}

/* the loops over a body's modes: fully unrolled where step 2's dispatch makes their count a constant
 * (VT_UNROLL_SMALL). Sanitizer and fuzzing builds (VT_SANITIZE) compile the generic kernel alone, not
 * unrolled: the unrolled instances under clang's instrumentation took a quarter of an hour to compile. */
#define UNROLL VT_UNROLL_SMALL
/* the outer loop of a nest over the modes (the factor's columns, W's rows, node_share's G^T C G, the
 * node's G columns) is left to the compiler: unrolled too, the 8-mode step 2 was about 50 KB of
 * code, more than the first-level instruction cache, and ran 12% slower */
#define UNROLL_OUTER
#ifdef VT_SANITIZE
#define MODAL_INSTANCES 0
#else
#define MODAL_INSTANCES 1
#endif

static inline double dot6(const double *a, const double *b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

/* Cholesky of a symmetric n x n (row-major, its lower triangle read) from A into L (L = A allowed):
 * the lower factor, and its reciprocal pivots in rd where given; 0 if not PD. One division a
 * column, not one an entry. */
static inline __attribute__((always_inline)) int chol_into(int n, const double *A, double *L, double *rd) {
    UNROLL_OUTER for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        UNROLL for (int t = 0; t < j; t++) s -= L[j * n + t] * L[j * n + t];
        if (!(s > 0) || !isfinite(s)) return 0;
        const double l = sqrt(s), inv = 1 / l;
        L[j * n + j] = l;
        if (rd) rd[j] = inv;
        UNROLL_OUTER for (int i = j + 1; i < n; i++) {
            double x = A[i * n + j];
            UNROLL for (int t = 0; t < j; t++) x -= L[i * n + t] * L[j * n + t];
            L[i * n + j] = x * inv;
        }
    }
    return 1;
}
static inline __attribute__((always_inline)) int chol_inplace(int n, double *A) { return chol_into(n, A, A, NULL); }

/* x <- L^-1 x and x <- L^-T x with the reciprocal pivots rd (chol_into) */
static inline __attribute__((always_inline)) void lower_solve_rd(int K, const double *L, const double *rd, double *x) {
    UNROLL for (int i = 0; i < K; i++) {
        double s = x[i];
        UNROLL for (int t = 0; t < i; t++) s -= L[i * K + t] * x[t];
        x[i] = s * rd[i];
    }
}
static inline __attribute__((always_inline)) void lower_solve_T_rd(int K, const double *L, const double *rd, double *x) {
    UNROLL for (int i = K - 1; i >= 0; i--) {
        double s = x[i];
        UNROLL for (int t = i + 1; t < K; t++) s -= L[t * K + i] * x[t];
        x[i] = s * rd[i];
    }
}
static inline __attribute__((always_inline)) void chol_solve_rd(int K, const double *L, const double *rd, double *x) {
    lower_solve_rd(K, L, rd, x);
    lower_solve_T_rd(K, L, rd, x);
}

/* schur0 = M_rr(0) - P Mee^-1 P^T (Mee positive definite: checked when the flex data was set) */
static void schur_at_rest(const vt_pbody *P, vt_mbody *B) {
    const int nm = B->nm, nb = B->nb;
    double M[(6 + VT_MAX_MODES) * (6 + VT_MAX_MODES)], L[VT_MAX_MODES * VT_MAX_MODES], X[6 * VT_MAX_MODES];
    const double zero[VT_MAX_MODES] = {0};
    modal_mass(nm, P->mass, P->mc, P->Io, B->Pt, B->Pr, B->Mee, zero, M);
    for (int i = 0; i < nm; i++)
        for (int j = 0; j < nm; j++) L[i * nm + j] = M[(6 + i) * nb + 6 + j];
    chol_inplace(nm, L);
    for (int r = 0; r < 6; r++) /* X row r = L^-1 P^T column r */
        for (int i = 0; i < nm; i++) {
            double s = M[r * nb + 6 + i];
            for (int t = 0; t < i; t++) s -= L[i * nm + t] * X[r * nm + t];
            X[r * nm + i] = s / L[i * nm + i];
        }
    for (int r = 0; r < 6; r++)
        for (int c = 0; c < 6; c++) {
            double s = M[r * nb + c];
            for (int i = 0; i < nm; i++) s -= X[r * nm + i] * X[c * nm + i];
            B->schur0[r * 6 + c] = s;
        }
    /* pd_gain: with schur0 = L0 L0^T and the change E(dS) = sum_k dS_k E_k, the complement is
     * L0 (I + F(dS)) L0^T, F = sum_k dS_k L0^-1 E_k L0^-T, positive definite while ||F||_2 < 1; and
     * ||F||_2 <= sum_k |dS_k| ||F_k||_2, the gains pd_gain[k] = ||F_k||_2 (the triangle inequality
     * per axis: never looser than |dS| sqrt(sum_k ||F_k||_2^2), and on the 8-mode beam of bench_modal
     * it holds where that failed at every body). (The plain Weyl bound |dS| <
     * lambda_min(schur0) is useless on a beam whose modes carry almost all of its transverse mass.) */
    double L0[36], gk[3];
    memcpy(L0, B->schur0, sizeof L0);
    for (int k = 0; k < 3; k++) B->pd_gain[k] = INFINITY;
    if (!chol_inplace(6, L0)) return;
    for (int k = 0; k < 3; k++) {
        double dS[3] = {0, 0, 0}, F[36], ev[6];
        dS[k] = 1;
        const double X[9] = {0, -dS[2], dS[1], dS[2], 0, -dS[0], -dS[1], dS[0], 0};
        memset(F, 0, sizeof F);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) { F[r * 6 + 3 + c] = -X[3 * r + c]; F[(3 + r) * 6 + c] = X[3 * r + c]; }
        for (int c = 0; c < 6; c++) /* L0^-1 E, column by column */
            for (int i = 0; i < 6; i++) {
                double x = F[i * 6 + c];
                for (int t = 0; t < i; t++) x -= L0[i * 6 + t] * F[t * 6 + c];
                F[i * 6 + c] = x / L0[i * 6 + i];
            }
        for (int r = 0; r < 6; r++) lower_solve(6, L0, F + 6 * r); /* (L0^-1 (L0^-1 E)^T)^T = L0^-1 E L0^-T */
        if (LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'N', 'U', 6, F, 6, ev) != 0) return;
        gk[k] = fmax(fabs(ev[0]), fabs(ev[5]));
    }
    for (int k = 0; k < 3; k++)
        if (isfinite(gk[k])) B->pd_gain[k] = 1.001 * gk[k];
}

/* ---- compile --------------------------------------------------------------------------- */
vt_status vt__modal_compile(vt_model *m, const vt_builder *b, vt_error *err) {
    int nmb = 0, nmodal = 0;
    size_t ndata = 0;
    for (int k = 0; k < m->n; k++) {
        const vt_body_rec *R = &b->bodies[m->scene_of_pass[k]];
        if (R->nm) nmodal++;
        if (R->node_m) {
            int p = m->pb[k].parent;
            const vt_body_rec *RP = p >= 0 ? &b->bodies[m->scene_of_pass[p]] : NULL;
            if (!RP || RP->nm == 0)
                return vt__fail(err, VT_E_INPUT, "body '%s'.joint.node: the parent '%s' has no flex (an attachment node "
                                "needs a modal parent)", R->d.name, R->d.parent);
            if (RP->nm != R->node_m)
                return vt__fail(err, VT_E_INPUT, "body '%s'.joint.node: Phi and Psi have %d columns, the parent '%s' has "
                                "%d modes", R->d.name, R->node_m, R->d.parent, RP->nm);
        }
        if (R->nm || R->node_m) {
            nmb++;
            ndata += (size_t)(12 * R->nm + 3 * R->nm * R->nm + 6 * R->node_m);
        }
    }
    m->nmodal = nmodal;
    if (!nmb) return VT_OK;
#ifdef VT_NO_MODAL
    for (int k = 0; k < m->n; k++) {
        const vt_body_rec *R = &b->bodies[m->scene_of_pass[k]];
        if (R->nm || R->node_m)
            return vt__fail(err, VT_E_UNSUPPORTED, "body '%s': modal bodies and nodes need a build with VTDYN_MODAL=ON",
                            R->d.name);
    }
#endif
    m->mb = calloc((size_t)nmb, sizeof *m->mb);
    m->modal_data = calloc(ndata + 1, sizeof(double));
    if (!m->mb || !m->modal_data) return vt__fail(err, VT_E_NOMEM, "out of memory");
    const int flex = (m->effects & VT_EFFECT_FLEX) != 0;
    double *dp = m->modal_data;
    int ws = 0, any_strain = 0;
    for (int k = 0; k < m->n; k++) {
        const vt_body_rec *R = &b->bodies[m->scene_of_pass[k]];
        if (!R->nm && !R->node_m) continue;
        vt_pbody *P = &m->pb[k];
        vt_mbody *B = &m->mb[m->nmb];
        P->mi = m->nmb++;
        B->body = k;
        B->nm = R->nm;
        B->nb = 6 + R->nm;
        B->nt = P->nv + R->nm;
        B->mp = R->node_m;
        B->eta_q = P->qoff + P->nq;
        B->eta_v = P->voff + P->nv;
        if (B->mp) {
            const vt_pbody *PP = &m->pb[P->parent];
            B->peta_q = PP->qoff + PP->nq;
            B->peta_v = PP->voff + PP->nv;
            memcpy(dp, R->node, sizeof(double) * 6 * (size_t)B->mp);
            B->Phi = dp;
            B->Psi = dp + 3 * B->mp;
            dp += 6 * B->mp;
        }
        if (B->nm) {
            const int nm = B->nm;
            memcpy(dp, R->flex, sizeof(double) * (size_t)(6 * nm + 3 * nm * nm));
            B->Pt = dp + VT_FLEX_PT(nm);
            B->Pr = dp + VT_FLEX_PR(nm);
            B->Mee = dp + VT_FLEX_MEE(nm);
            B->Kee = dp + VT_FLEX_KEE(nm);
            B->Dee = dp + VT_FLEX_DEE(nm);
            dp += 6 * nm + 3 * nm * nm;
            double *P6 = dp; /* P = [Pt; Pr] by columns, as step 2 reads it */
            for (int i = 0; i < nm; i++)
                for (int r = 0; r < 3; r++) { P6[6 * i + r] = B->Pt[r * nm + i]; P6[6 * i + 3 + r] = B->Pr[r * nm + i]; }
            B->P6 = P6;
            dp += 6 * nm;
            for (int t = 0; t < 2 * nm * nm; t++) any_strain |= B->Kee[t] != 0;
            B->strain_diag = 1;
            for (int i = 0; i < nm; i++)
                for (int j = 0; j < nm; j++) B->strain_diag &= i == j || (B->Kee[i * nm + j] == 0 && B->Dee[i * nm + j] == 0);
        }
        if (B->nm) schur_at_rest(P, B);
        const vt_jgeom *g = &m->jg[k];
        B->jrev = g->type != VT_JOINT_FIXED && g->type != VT_JOINT_SPHERICAL && g->type != VT_JOINT_FREE &&
                  g->nprim == 1 && g->prim_kind[0] == VT_PRIM_ROTATION;
        if (B->jrev) memcpy(B->ja, g->prim_axis[0], sizeof B->ja);
        B->r0_eye = 1;
        for (int t = 0; t < 9; t++) B->r0_eye &= P->R0[t] == (t % 4 == 0);
        memcpy(B->mc0, P->mc, sizeof B->mc0);
        memcpy(B->p00, P->p0, sizeof B->p00);
        memcpy(B->R00, P->R0, sizeof B->R00);
        if (flex) {
            P->kind = VT_K_MODAL;
            B->ws = ws;
            ws += ws_size(B->mp, P->nv, B->nm);
        }
    }
    m->mws_size = ws;
    if (flex && nmodal) m->plan |= VT_EFFECT_FLEX;
    if (!flex) m->flex_locked = 1;
    if ((m->effects & VT_EFFECT_SPRINGS) && any_strain) m->plan |= VT_EFFECT_SPRINGS;
    return VT_OK;
}

/* ---- flex off: rigid at the current eta ------------------------------------------------- */
/* data->pbl <- the geometry at the current eta: first moments S = m c + Pt eta, node frames moved */
void vt__flex_lock(const vt_model *m, vt_data *d) {
    for (int i = 0; i < m->nmb; i++) {
        const vt_mbody *B = &m->mb[i];
        vt_pbody *P = &d->pbl[B->body];
        if (B->nm) {
            const double *eta = d->q + B->eta_q;
            for (int r = 0; r < 3; r++) {
                double x = B->mc0[r];
                for (int j = 0; j < B->nm; j++) x += B->Pt[r * B->nm + j] * eta[j];
                P->mc[r] = x;
            }
        }
        if (B->mp) {
            double pn[3], Rn[9], th[3];
            node_pose(B->mp, B->Phi, B->Psi, d->q + B->peta_q, B->p00, B->R00, pn, Rn, th);
            vt__pbody_frame(P, pn, Rn);
            memcpy(d->rl + 3 * B->body, P->p0, sizeof P->p0); /* r_i of a revolute or fixed joint: step 1 skips it */
        }
    }
}

#ifndef VT_NO_MODAL
/* ---- step 1 ------------------------------------------------------------------------------ */
/* The node's pose and velocity matrix at once (modal_t.h's node_pose and node_rates, whose numbers
 * the reference checks): the SO(3) coefficients taken once, exp([th]x) as E3 + sinc [th]x + alpha
 * (th th^T - |th|^2 E3) without a matrix product, R0 skipped where it is E3, the mode count MP a
 * constant. => pn, Rn, G (6 x MP) and, when etad is given, G_dot eta_dot. */
static inline __attribute__((always_inline)) void node_kin(const int MP, const vt_mbody *B, const double *eta,
                                                            const double *etad, const double p0[3], const double R0[9],
                                                            double pn[3], double Rn[9], double *G, double gd[6]) {
    const double *Phi = B->Phi, *Psi = B->Psi;
    double th[3];
    UNROLL for (int r = 0; r < 3; r++) {
        double x = p0[r], t = 0;
        UNROLL for (int i = 0; i < MP; i++) { x += Phi[r * MP + i] * eta[i]; t += Psi[r * MP + i] * eta[i]; }
        pn[r] = x;
        th[r] = t;
    }
    const double a2 = v3_dot(th, th);
    double sinc, al, be, da, db;
    so3_coeffs(a2, &sinc, &al, &be, &da, &db);
    const double c0 = 1 - al * a2;
    double En[9] = {c0 + al * th[0] * th[0], al * th[0] * th[1] - sinc * th[2], al * th[0] * th[2] + sinc * th[1],
                    al * th[1] * th[0] + sinc * th[2], c0 + al * th[1] * th[1], al * th[1] * th[2] - sinc * th[0],
                    al * th[2] * th[0] - sinc * th[1], al * th[2] * th[1] + sinc * th[0], c0 + al * th[2] * th[2]};
    if (B->r0_eye) memcpy(Rn, En, sizeof En);
    else m3_mul(En, R0, Rn);
    UNROLL_OUTER for (int i = 0; i < MP; i++) {
        const double sv[3] = {Psi[i], Psi[MP + i], Psi[2 * MP + i]};
        double t1[3], t2[3], w[3], lin[3];
        v3_cross(th, sv, t1);
        v3_cross(th, t1, t2);
        UNROLL for (int r = 0; r < 3; r++) w[r] = sv[r] + al * t1[r] + be * t2[r]; /* J_l Psi_i */
        v3_cross(pn, w, lin);
        double *g = G + 6 * i;
        UNROLL for (int r = 0; r < 3; r++) { g[r] = Phi[r * MP + i] + lin[r]; g[3 + r] = w[r]; }
    }
    if (!etad) return;
    double thd[3] = {0, 0, 0}, pd[3] = {0, 0, 0};
    UNROLL for (int r = 0; r < 3; r++)
        UNROLL for (int i = 0; i < MP; i++) { thd[r] += Psi[r * MP + i] * etad[i]; pd[r] += Phi[r * MP + i] * etad[i]; }
    double t1[3], t2[3], t3[3], wn[3], dw[3], a[3], b[3];
    v3_cross(th, thd, t1);
    v3_cross(th, t1, t2);
    v3_cross(thd, t1, t3);
    const double tt = v3_dot(th, thd);
    UNROLL for (int r = 0; r < 3; r++) {
        wn[r] = thd[r] + al * t1[r] + be * t2[r];
        dw[r] = da * tt * t1[r] + db * tt * t2[r] + be * t3[r];
    }
    v3_cross(pd, wn, a);
    v3_cross(pn, dw, b);
    UNROLL for (int r = 0; r < 3; r++) { gd[r] = a[r] + b[r]; gd[3 + r] = dw[r]; }
}

/* step 1's world pose (rotation, origin) and gravity in body axes of body k from its (E, r) */
static inline __attribute__((always_inline)) void world_and_gravity(const vt_model *m, vt_data *d, int k,
                                                                     const double E[9], const double r[3],
                                                                     int want_world, int want_grav) {
    const int parent = m->pb[k].parent;
    if (want_world) {
        const double *Ep = parent >= 0 ? d->Ew + 9 * parent : eye3;
        double t[3];
        m3_mul(Ep, E, d->Ew + 9 * k);
        m3_mulv(Ep, r, t);
        const double *rp = parent >= 0 ? d->rw + 3 * parent : zero6;
        for (int c = 0; c < 3; c++) d->rw[3 * k + c] = rp[c] + t[c];
    }
    if (want_grav) m3t_mulv(E, parent >= 0 ? d->gb + 3 * parent : m->gravity, d->gb + 3 * k);
}

/* v_i and b_i (Eqs. 6, 8) of a joint on a node of mp modes (none: mp = 0), u = T_joint rho in the
 * body's axes, gd = G_dot eta_dot_{i-1}. With n = X G eta_dot_{i-1}, v_i = X v_{i-1} + n + u and
 * b_i = v_i x (u + n) + X G_dot eta_dot_{i-1} - u x n (T_dot rho, a multi-primitive joint's, is the
 * caller's). Write y = v_{i-1} + G eta_dot_{i-1} (parent axes), so that X y = X v_{i-1} + n: b_i =
 * (X y) x u + (X y) x n + X G_dot eta_dot, and as X carries motion cross products, (X y) x n =
 * X (y x G eta_dot): b_i = (X y) x u + X (y x G eta_dot + G_dot eta_dot). Two transforms instead
 * of three. U_ANG: u's linear part is zero (one rotation), left out of (X y) x u. */
static inline __attribute__((always_inline)) void node_motion(const double E[9], const double r[3], const double vp[6],
                                                               const double *Gp, const double *etad_p,
                                                               const double gd[6], const int mp, const double u[6],
                                                               const int U_ANG, double v[6], double b[6]) {
    double y[6], xy[6];
    UNROLL for (int c = 0; c < 6; c++) y[c] = vp[c];
    if (mp) {
        double gs[6] = {0, 0, 0, 0, 0, 0}, t[6];
        UNROLL for (int i = 0; i < mp; i++)
            UNROLL for (int c = 0; c < 6; c++) gs[c] += Gp[6 * i + c] * etad_p[i];
        UNROLL for (int c = 0; c < 6; c++) y[c] += gs[c];
        sv_crm(y, gs, t);
        UNROLL for (int c = 0; c < 6; c++) t[c] += gd[c];
        sv_xform_motion(E, r, t, b); /* X (y x G eta_dot + G_dot eta_dot) */
    } else
        UNROLL for (int c = 0; c < 6; c++) b[c] = 0;
    sv_xform_motion(E, r, y, xy);
    if (U_ANG) {
        double t1[3], t2[3];
        v3_cross(xy, u + 3, t1);     /* (X y)_lin x u_ang */
        v3_cross(xy + 3, u + 3, t2); /* (X y)_ang x u_ang */
        UNROLL for (int c = 0; c < 3; c++) {
            b[c] += t1[c];
            b[3 + c] += t2[c];
            v[c] = xy[c];
            v[3 + c] = xy[3 + c] + u[3 + c];
        }
    } else {
        double t[6];
        sv_crm(xy, u, t);
        UNROLL for (int c = 0; c < 6; c++) {
            b[c] += t[c];
            v[c] = xy[c] + u[c];
        }
    }
}

/* step 1 of a modal body or node whose joint is one rotation about ja (B->jrev): T_joint = [0; ja]
 * and r_j = 0, so E = Rn Rot(ja, q), r = pn and T_joint rho = [0; ja qd]; MP (the node's modes) a
 * constant. The same quantities as the generic kernel below. */
static inline __attribute__((always_inline)) void modal_kin_rev(const vt_model *m, vt_data *d, int k, int want_vel,
                                                                 int want_world, int want_grav, const int MP) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    double *const Gp = d->mws + B->ws, *const S = Gp + 6 * MP; /* the workspace's first two (ws_of) */
    const double *a = B->ja;
    S[0] = S[1] = S[2] = 0;
    S[3] = a[0]; S[4] = a[1]; S[5] = a[2];
    double Ej[9], pn[3], Rn[9], gd[6] = {0, 0, 0, 0, 0, 0};
    rot_axis(a, d->q[P->qoff], Ej);
    const double *etad_p = MP ? d->v + B->peta_v : NULL;
    if (MP) node_kin(MP, B, d->q + B->peta_q, want_vel ? etad_p : NULL, P->p0, P->R0, pn, Rn, Gp, gd);
    double *E = d->El + 9 * k, *r = d->rl + 3 * k;
    m3_mul(MP ? Rn : P->R0, Ej, E);
    memcpy(r, MP ? pn : P->p0, sizeof pn);
    world_and_gravity(m, d, k, E, r, want_world, want_grav);
    if (!want_vel) return;
    const double qd = d->v[P->voff];
    const double *vp = P->parent >= 0 ? d->vel + 6 * P->parent : zero6;
    double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
    const double u[6] = {0, 0, 0, a[0] * qd, a[1] * qd, a[2] * qd}; /* T_joint rho */
    node_motion(E, r, vp, Gp, etad_p, gd, MP, u, 1, v, b);
}

/* (q, v) => (R_{i,i-1} with the node, G, v_i by Eq. 6 with v_i = R v_{i-1} + T_ii v'_i, b_i by Eq. 8) */
void vt__modal_kin(const vt_model *m, vt_data *d, int k, int want_vel, int want_world, int want_grav) {
#if MODAL_INSTANCES
    const vt_mbody *Bk = &m->mb[m->pb[k].mi];
    if (Bk->jrev && Bk->mp <= 8) {
        /* (instances per axis e_0..e_2 as well, Rot and T_joint with their zeros left out, saved 130
         * instructions a body and no time that this host could resolve: not kept) */
#define KIN_CASE(MP) case MP: modal_kin_rev(m, d, k, want_vel, want_world, want_grav, MP); return;
        switch (Bk->mp) {
        KIN_CASE(0) KIN_CASE(1) KIN_CASE(2) KIN_CASE(3) KIN_CASE(4) KIN_CASE(5) KIN_CASE(6) KIN_CASE(7) KIN_CASE(8)
        default: break;
        }
#undef KIN_CASE
    }
#endif
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t w = ws_of(m, d, B);
    const double *qd = d->v + P->voff;
    double Ej[9], rj[3], cd[6] = {0, 0, 0, 0, 0, 0}, pn[3], Rn[9], th[3];
    joint_kin(&m->jg[k], d->q + P->qoff, want_vel ? qd : NULL, Ej, rj, w.S, want_vel ? cd : NULL);
    if (B->mp) node_pose(B->mp, B->Phi, B->Psi, d->q + B->peta_q, P->p0, P->R0, pn, Rn, th);
    else { memcpy(pn, P->p0, sizeof pn); memcpy(Rn, P->R0, sizeof Rn); }
    double *E = d->El + 9 * k, *r = d->rl + 3 * k, t[3];
    m3_mul(Rn, Ej, E);
    m3_mulv(Rn, rj, t);
    r[0] = pn[0] + t[0]; r[1] = pn[1] + t[1]; r[2] = pn[2] + t[2];
    world_and_gravity(m, d, k, E, r, want_world, want_grav);
    double gd[6] = {0, 0, 0, 0, 0, 0};
    const double *etad_p = B->mp ? d->v + B->peta_v : NULL;
    if (B->mp) {
        node_rates(B->mp, B->Phi, B->Psi, pn, th, want_vel ? etad_p : NULL, w.Gp, gd);
    }
    if (!want_vel) return;
    const double *vp = P->parent >= 0 ? d->vel + 6 * P->parent : zero6;
    double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
    double u[6] = {0, 0, 0, 0, 0, 0};
    for (int j = 0; j < P->nv; j++)
        for (int c = 0; c < 6; c++) u[c] += w.S[6 * j + c] * qd[j]; /* T_joint rho */
    node_motion(E, r, vp, w.Gp, etad_p, gd, B->mp, u, 0, v, b);
    for (int c = 0; c < 6; c++) b[c] += cd[c]; /* + T_dot rho */
}

/* M_i(eta) positive definite: with P = [Pt; Pr], M > 0 iff Mee > 0 (checked on load) and the Schur
 * complement M_rr(eta) - P Mee^-1 P^T > 0. Only the first moment S = m c + Pt eta moves with eta, by
 * -[dS]x and [dS]x in the off-diagonal blocks of M_rr; while sum_k |dS_k| pd_gain_k < 1 (schur_at_rest) the
 * complement is positive definite without a factorisation. */
static int modal_mass_pd(const vt_mbody *B, const double dS[3]) {
    if (fabs(dS[0]) * B->pd_gain[0] + fabs(dS[1]) * B->pd_gain[1] + fabs(dS[2]) * B->pd_gain[2] < 1) return 1;
    double Sc[36];
    memcpy(Sc, B->schur0, sizeof Sc);
    const double X[9] = {0, -dS[2], dS[1], dS[2], 0, -dS[0], -dS[1], dS[0], 0}; /* [dS]x */
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            Sc[r * 6 + 3 + c] -= X[3 * r + c];
            Sc[(3 + r) * 6 + c] += X[3 * r + c];
        }
    return chol_inplace(6, Sc);
}

static inline void first_moment_change(const vt_mbody *B, const double *eta, double dS[3]) {
    const int nm = B->nm;
    for (int r = 0; r < 3; r++) {
        double x = 0;
        UNROLL for (int i = 0; i < nm; i++) x += B->Pt[r * nm + i] * eta[i];
        dS[r] = x;
    }
}

int vt__modal_mass_ok(const vt_model *m, const vt_data *d, int k) {
    const vt_pbody *P = &m->pb[k];
    if (P->mi < 0 || !m->mb[P->mi].nm || !(m->plan & VT_EFFECT_FLEX)) return 1;
    const vt_mbody *B = &m->mb[P->mi];
    double dS[3];
    first_moment_change(B, d->q + B->eta_q, dS);
    return modal_mass_pd(B, dS);
}

/* a joint on a node: R^T Ia R with R = X [E6 | G] is [[C, C G], [G^T C, G^T C G]] (C the share
 * already in the parent's axes) and G^T of the bias: the parent's modal rows and columns (of the
 * symmetric G^T C G its lower triangle, what the parent's factor reads) */
static inline __attribute__((always_inline)) void node_share(const mws_t *w, const sym6 *C, const double *pc,
                                                              const int mp) {
    UNROLL_OUTER for (int i = 0; i < mp; i++) {
        sym6_mulv(C, w->Gp + 6 * i, w->hx + 6 * i);
        w->hp[i] = dot6(w->Gp + 6 * i, pc);
    }
    UNROLL_OUTER for (int i = 0; i < mp; i++)
        UNROLL for (int l = 0; l <= i; l++) w->hm[i * mp + l] = dot6(w->Gp + 6 * i, w->hx + 6 * l);
}

/* ---- step 2 ------------------------------------------------------------------------------ */
/* (M_i(eta), f_i, children's shares) => (M*_i, M'_i's block factor, a'_i, the parent's shares),
 * Eqs. 34, 36, 28, 29. The modes are condensed first (the workspace's comment): with
 * p = [p6; pm] the force and b the bias, z0 = Lc^-1 (tau_m + pm), p~ = p6 - W^T z0 - A~ b and
 * z = z0 - W b, the joint part is rho' = D^-1 (tau_j + S^T p~), the modes' eta' = Lc^-T (z - W S rho'),
 * and the parent gets p~ - As rho' and A~ - As D^-1 As^T: the rigid joint's step on A~.
 * 0: M'_i singular; -1: M_i(eta) not PD. */
/* MPC: the node's modes as a constant (-1: B->mp); JREV: the joint is one rotation (B->jrev, nvj 1),
 * T_joint = [0; ja], so that A~ T_joint, D and T^T p read three columns and rows */
static inline __attribute__((always_inline)) int modal_back(const vt_model *m, vt_data *d, int k, int vel, int grav,
                                                             int app, const int nm, const int nvj, const int MPC,
                                                             const int JREV) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    const int mp = MPC >= 0 ? MPC : B->mp;
    mws_t w = ws_at(d, B, mp, nvj, nm);
    const double *eta = d->q + B->eta_q, *etad = d->v + B->eta_v;
    double dS[3], S3[3];
    first_moment_change(B, eta, dS);
    if (nm && !modal_mass_pd(B, dS)) return -1;
    for (int r = 0; r < 3; r++) S3[r] = P->mc[r] + dS[r];
    sym6 A; /* M_rr(eta), then M*_i's rigid block, then A~ */
    sym6_rigid(P->mass, S3, P->Io, &A);
    double p[6 + VT_MAX_MODES], Bm[6 * VT_MAX_MODES];
    UNROLL for (int c = 0; c < 6 + nm; c++) p[c] = 0;
    /* M*_i's B = P = [Pt; Pr] (column i at 6 i) and C = Mee, read from the model until a child on a
     * node adds to them: then Bm and the workspace's Lc hold the sums (no copies of P and Mee) */
    const double *Bc = B->P6, *Cc = B->Mee;
    double *Lc = w.Lc, *W = w.W, *z = w.z;
    if (vel) { /* the inertial force reads (M V)'s rigid rows only: M_rr v + P eta_dot */
        double V[6 + VT_MAX_MODES], MV[6];
        for (int c = 0; c < 6; c++) V[c] = d->vel[6 * k + c];
        UNROLL for (int i = 0; i < nm; i++) V[6 + i] = etad[i];
        rb_momentum(P->mass, S3, P->Io, V, MV); /* M_rr v, M_rr's zeros left out */
        UNROLL for (int i = 0; i < nm; i++)
            UNROLL for (int c = 0; c < 6; c++) MV[c] += Bc[6 * i + c] * etad[i];
        modal_inertial(nm, B->Pt, V, MV, p);
    }
    if (grav) {
        const double *gb = d->gb + 3 * k;
        double t[3];
        v3_cross(S3, gb, t);
        for (int r = 0; r < 3; r++) { p[r] += P->mass * gb[r]; p[3 + r] += t[r]; }
        UNROLL for (int i = 0; i < nm; i++) p[6 + i] += Bc[6 * i] * gb[0] + Bc[6 * i + 1] * gb[1] + Bc[6 * i + 2] * gb[2];
    }
    if (nm && (m->plan & VT_EFFECT_SPRINGS) && !d->minv) {
        if (B->strain_diag)
            UNROLL for (int i = 0; i < nm; i++) p[6 + i] -= B->Kee[i * (nm + 1)] * eta[i] + B->Dee[i * (nm + 1)] * etad[i];
        else
            modal_strain(nm, B->Kee, B->Dee, eta, etad, p + 6);
    }
    if (app)
        for (int c = 0; c < 6; c++) p[c] += d->fext[6 * k + c];
    /* children: R_ji^T M*_j A_ji and R_ji^T (p_j - M*_j a_j), with the node's G on our modal rows */
    for (int c = 0; c < P->nchild; c++) {
        int j = m->children[P->child_begin + c];
        sym6_add(&A, &d->con[j]);
        for (int r = 0; r < 6; r++) p[r] += d->pcon[6 * j + r];
        const int mj = m->pb[j].mi;
        if (mj >= 0 && m->mb[mj].mp) {
            mws_t wj = ws_of(m, d, &m->mb[mj]);
            UNROLL for (int i = 0; i < nm * 6; i++) Bm[i] = Bc[i] + wj.hx[i];
            UNROLL_OUTER for (int i = 0; i < nm; i++) /* the lower triangles: all that chol_into reads */
                UNROLL for (int l = 0; l <= i; l++) Lc[i * nm + l] = Cc[i * nm + l] + wj.hm[i * nm + l];
            UNROLL for (int i = 0; i < nm; i++) p[6 + i] += wj.hp[i];
            Bc = Bm;
            Cc = Lc;
        }
    }
    /* condense the modes: Lc, W, A~ = A - W^T W, z0 and p6 - W^T z0 */
    if (nm && d->arm && (m->plan & VT_EFFECT_SPRINGS)) { /* (M + g1 D + g2 K)^-1: an implicit step's shift */
        for (int i = 0; i < nm; i++)
            for (int l = 0; l <= i; l++)
                Lc[i * nm + l] = Cc[i * nm + l] + d->arm_g1 * B->Dee[i * nm + l] + d->arm_g2 * B->Kee[i * nm + l];
        Cc = Lc;
    }
    if (nm) {
        double *const rd = w.rd;
        if (!chol_into(nm, Cc, Lc, rd)) return 0;
        UNROLL_OUTER for (int i = 0; i < nm; i++) {
            double x[6], *wi = W + 6 * i;
            UNROLL for (int c = 0; c < 6; c++) x[c] = Bc[6 * i + c];
            UNROLL for (int t = 0; t < i; t++) {
                const double l = Lc[i * nm + t];
                UNROLL for (int c = 0; c < 6; c++) x[c] -= l * W[6 * t + c];
            }
            const double inv = rd[i];
            UNROLL for (int c = 0; c < 6; c++) wi[c] = x[c] * inv;
            sym6_sub_outer(&A, wi, 1.0);
        }
        const double *tqm = d->tau_eff + B->tau_m;
        UNROLL for (int i = 0; i < nm; i++) z[i] = tqm[i] + p[6 + i];
        lower_solve_rd(nm, Lc, rd, z);
        UNROLL for (int i = 0; i < nm; i++)
            UNROLL for (int c = 0; c < 6; c++) p[c] -= W[6 * i + c] * z[i];
    }
    const double *b = d->bias + 6 * k;
    if (vel) {
        double Ab[6];
        sym6_mulv(&A, b, Ab);
        for (int c = 0; c < 6; c++) p[c] -= Ab[c];
        UNROLL for (int i = 0; i < nm; i++) z[i] -= dot6(W + 6 * i, b);
    }
    /* the joint on A~ */
    const double *S = w.S, *tqj = d->tau_eff + P->dof;
    double *As = w.As, *Ld = w.Ld, *rho = w.rho;
    double Dj = 1; /* JREV: D */
    if (JREV) { /* A~ [0; a] = [B a; C a]; D = a . (C a); T^T p = a . p_w; (W S)_i = a . W_i,w */
        const double *ja = B->ja, *Bb = A.B;
        As[0] = Bb[0] * ja[0] + Bb[1] * ja[1] + Bb[2] * ja[2];
        As[1] = Bb[3] * ja[0] + Bb[4] * ja[1] + Bb[5] * ja[2];
        As[2] = Bb[6] * ja[0] + Bb[7] * ja[1] + Bb[8] * ja[2];
        s3_mulv(A.C, ja, As + 3);
        double D = ja[0] * As[3] + ja[1] * As[4] + ja[2] * As[5];
        if (d->arm) D += d->arm[P->dof];
        if (!(D > 0) || !isfinite(D)) return 0;
        Ld[0] = sqrt(D);
        w.rd[nm] = 1 / Ld[0];
        Dj = D;
        rho[0] = (tqj[0] + (ja[0] * p[3] + ja[1] * p[4] + ja[2] * p[5])) / D;
        UNROLL for (int i = 0; i < nm; i++) w.WS[i] = ja[0] * W[6 * i + 3] + ja[1] * W[6 * i + 4] + ja[2] * W[6 * i + 5];
    } else {
        for (int a = 0; a < nvj; a++) sym6_mulv(&A, S + 6 * a, As + 6 * a);
        for (int a = 0; a < nvj; a++)
            for (int c = 0; c <= a; c++) /* symmetrised (ERRATA: M* is symmetric in exact arithmetic only) */
                Ld[a * nvj + c] = Ld[c * nvj + a] = 0.5 * (dot6(S + 6 * a, As + 6 * c) + dot6(S + 6 * c, As + 6 * a));
        if (d->arm)
            for (int a = 0; a < nvj; a++) Ld[a * nvj + a] += d->arm[P->dof + a];
        if (nvj && !chol_into(nvj, Ld, Ld, w.rd + nm)) return 0;
        for (int a = 0; a < nvj; a++) rho[a] = tqj[a] + dot6(S + 6 * a, p);
        if (nvj) chol_solve_rd(nvj, Ld, w.rd + nm, rho);
        UNROLL for (int i = 0; i < nm; i++)
            UNROLL for (int a = 0; a < nvj; a++) w.WS[i * nvj + a] = dot6(W + 6 * i, S + 6 * a);
    }
    if (P->parent < 0) return 1;
    double pa[6], Y[6 * 6];
    for (int c = 0; c < 6; c++) {
        double x = p[c];
        for (int a = 0; a < nvj; a++) x -= As[6 * a + c] * rho[a];
        pa[c] = x;
    }
    if (JREV) /* A~ - As As^T / D, as the rigid revolute kernel: one division, not six */
        sym6_sub_outer(&A, As, 1.0 / Dj);
    else
        for (int a = 0; a < nvj; a++) { /* Y = Ld^-1 As^T: A~ - Y^T Y */
            for (int c = 0; c < 6; c++) {
                double x = As[6 * a + c];
                for (int t = 0; t < a; t++) x -= Ld[a * nvj + t] * Y[6 * t + c];
                Y[6 * a + c] = x * w.rd[nm + a];
            }
            sym6_sub_outer(&A, Y + 6 * a, 1.0);
        }
    const double *E = d->El + 9 * k, *rr = d->rl + 3 * k;
    sym6_to_parent(E, rr, &A, &d->con[k]);
    sv_xform_force_T(E, rr, pa, d->pcon + 6 * k);
#if MODAL_INSTANCES
    if (MPC >= 0) {
        if (MPC) node_share(&w, &d->con[k], d->pcon + 6 * k, MPC);
    } else
        switch (mp) {
        case 0: break;
        case 1: node_share(&w, &d->con[k], d->pcon + 6 * k, 1); break;
        case 2: node_share(&w, &d->con[k], d->pcon + 6 * k, 2); break;
        case 4: node_share(&w, &d->con[k], d->pcon + 6 * k, 4); break;
        case 8: node_share(&w, &d->con[k], d->pcon + 6 * k, 8); break;
        default: node_share(&w, &d->con[k], d->pcon + 6 * k, mp); break;
        }
#else
    node_share(&w, &d->con[k], d->pcon + 6 * k, mp);
#endif
    return 1;
}

/* the revolute instances of steps 2 and 8: 1 to 8 own modes on no node or on a node of as many (a
 * chain of flexible links). A jrev joint is one primitive, so nv = 1. */
static inline int rev_instance(const vt_mbody *B) {
    return B->jrev && B->nm >= 1 && B->nm <= 8 && (B->mp == 0 || B->mp == B->nm);
}

int vt__modal_back(const vt_model *m, vt_data *d, int k, int vel, int grav, int app) {
    const vt_mbody *B = &m->mb[m->pb[k].mi];
    const int nm = B->nm;
#if MODAL_INSTANCES
    /* the revolute instances, and a rigid body on a node on a revolute joint: every bound a constant */
    if (B->jrev && nm == 0)
        switch (B->mp) {
        case 1: return modal_back(m, d, k, vel, grav, app, 0, 1, 1, 1);
        case 2: return modal_back(m, d, k, vel, grav, app, 0, 1, 2, 1);
        case 4: return modal_back(m, d, k, vel, grav, app, 0, 1, 4, 1);
        case 8: return modal_back(m, d, k, vel, grav, app, 0, 1, 8, 1);
        default: return modal_back(m, d, k, vel, grav, app, 0, 1, -1, 1);
        }
    if (rev_instance(B)) {
#define REV_CASE(N) case N: return B->mp == 0 ? modal_back(m, d, k, vel, grav, app, N, 1, 0, 1) \
                                           : modal_back(m, d, k, vel, grav, app, N, 1, N, 1);
        switch (nm) {
        REV_CASE(1) REV_CASE(2) REV_CASE(3) REV_CASE(4) REV_CASE(5) REV_CASE(6) REV_CASE(7) REV_CASE(8)
        default: break;
        }
#undef REV_CASE
    }
    if (m->pb[k].nv == 1) /* a 1-DOF joint with a few modes unrolled: the loops' bounds are constants */
        switch (nm) {
        case 0: return modal_back(m, d, k, vel, grav, app, 0, 1, -1, 0);
        case 1: return modal_back(m, d, k, vel, grav, app, 1, 1, -1, 0);
        case 2: return modal_back(m, d, k, vel, grav, app, 2, 1, -1, 0);
        case 3: return modal_back(m, d, k, vel, grav, app, 3, 1, -1, 0);
        case 4: return modal_back(m, d, k, vel, grav, app, 4, 1, -1, 0);
        case 5: return modal_back(m, d, k, vel, grav, app, 5, 1, -1, 0);
        case 6: return modal_back(m, d, k, vel, grav, app, 6, 1, -1, 0);
        case 7: return modal_back(m, d, k, vel, grav, app, 7, 1, -1, 0);
        case 8: return modal_back(m, d, k, vel, grav, app, 8, 1, -1, 0);
        default: break;
        }
#endif
    return modal_back(m, d, k, vel, grav, app, nm, m->pb[k].nv, -1, 0);
}

/* M'_i y = [rj; rm] by the block factor: zz = Lc^-1 rm, Ld Ld^T yj = rj - (W S)^T zz, ym = Lc^-T (zz - W S yj) */
static void solve_Mp(const mws_t *w, int nvj, int nm, const double *rj, const double *rm, double *yj, double *ym) {
    UNROLL for (int i = 0; i < nm; i++) ym[i] = rm ? rm[i] : 0;
    lower_solve_rd(nm, w->Lc, w->rd, ym);
    for (int a = 0; a < nvj; a++) {
        double x = rj[a];
        UNROLL for (int i = 0; i < nm; i++) x -= w->WS[i * nvj + a] * ym[i];
        yj[a] = x;
    }
    if (nvj) chol_solve_rd(nvj, w->Ld, w->rd + nm, yj);
    UNROLL for (int i = 0; i < nm; i++)
        UNROLL for (int a = 0; a < nvj; a++) ym[i] -= w->WS[i * nvj + a] * yj[a];
    lower_solve_T_rd(nm, w->Lc, w->rd, ym);
}

/* v'_dot_i = a'_i - M'^-1 U^T x for x = R_{i,i-1} v_dot_{i-1}: rho1 = rho' - D^-1 As^T x and
 * eta1 = Lc^-T (z - W (x + S rho1)); acc = x + b + S rho1. JREV: S = [0; ja] (nvj 1). */
static inline __attribute__((always_inline)) void accel_from_t(const mws_t *w, const vt_mbody *B, const int nvj,
                                                                const int nm, const int JREV, const double x[6],
                                                                double *rho1, double *eta1) {
    double y[6], u[6];
    for (int a = 0; a < nvj; a++) y[a] = dot6(w->As + 6 * a, x);
    if (nvj) chol_solve_rd(nvj, w->Ld, w->rd + nm, y);
    for (int c = 0; c < 6; c++) u[c] = x[c];
    if (JREV) {
        rho1[0] = w->rho[0] - y[0];
        UNROLL for (int c = 0; c < 3; c++) u[3 + c] += B->ja[c] * rho1[0];
    } else
        for (int a = 0; a < nvj; a++) {
            rho1[a] = w->rho[a] - y[a];
            for (int c = 0; c < 6; c++) u[c] += w->S[6 * a + c] * rho1[a];
        }
    UNROLL for (int i = 0; i < nm; i++) eta1[i] = w->z[i] - dot6(w->W + 6 * i, u);
    lower_solve_T_rd(nm, w->Lc, w->rd, eta1);
}
static void accel_from(const mws_t *w, const vt_mbody *B, int nvj, int nm, const double x[6], double *rho1, double *eta1) {
    accel_from_t(w, B, nvj, nm, 0, x, rho1, eta1);
}

/* R_{i,i-1} x for the parent's [x6; xm]: X (x6 + G xm), mp the node's modes */
static inline __attribute__((always_inline)) void through_R_t(const vt_data *d, int k, const mws_t *w, const int mp,
                                                               const double *x6, const double *xm, double out[6]) {
    double y[6];
    const double *x = x6 ? x6 : zero6; /* (the choice once, not per entry: 48 instructions a body) */
    for (int c = 0; c < 6; c++) y[c] = x[c];
    if (mp && xm)
        UNROLL for (int i = 0; i < mp; i++)
            UNROLL for (int c = 0; c < 6; c++) y[c] += w->Gp[6 * i + c] * xm[i];
    sv_xform_motion(d->El + 9 * k, d->rl + 3 * k, y, out);
}
static void through_R(const vt_model *m, const vt_data *d, int k, const double *x6, const double *xm, double out[6]) {
    const vt_mbody *B = &m->mb[m->pb[k].mi];
    const mws_t w = ws_of(m, d, B);
    through_R_t(d, k, &w, B->mp, x6, xm, out);
}

/* ---- step 8 ------------------------------------------------------------------------------ */
/* v'_dot_i = a'_i - M'^-1 U^T R_{i,i-1} v_dot_{i-1} + N'_ii f^Gamma*_i, N'_ii = M'^-1 T^T (Eq. 25);
 * v_dot_i = R v_dot_{i-1} + T_ii v'_dot_i + b_i */
static inline __attribute__((always_inline)) void modal_fwd(const vt_model *m, vt_data *d, int k, int vel, int loops,
                                                             const int nm, const int nvj, const int MPC, const int JREV) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    const int mp = MPC >= 0 ? MPC : B->mp;
    const mws_t w = ws_at(d, B, mp, nvj, nm);
    double x[6];
    through_R_t(d, k, &w, mp, P->parent >= 0 ? d->acc + 6 * P->parent : NULL, mp ? d->qdd + B->peta_v : NULL, x);
    double *qdd = d->qdd + P->voff, *acc = d->acc + 6 * k;
    accel_from_t(&w, B, nvj, nm, JREV, x, qdd, qdd + nvj);
    if (loops && m->act_n[k]) { /* + N'_ii f^Gamma*_i */
        const double *f6 = d->fG + 6 * k, *fm = m->lmoff[k] >= 0 ? d->fG_m + m->lmoff[k] : NULL;
        double rj[6], yj[6], ym[VT_MAX_MODES];
        for (int a = 0; a < nvj; a++) rj[a] = dot6(w.S + 6 * a, f6);
        solve_Mp(&w, nvj, nm, rj, fm, yj, ym);
        for (int a = 0; a < nvj; a++) qdd[a] += yj[a];
        for (int i = 0; i < nm; i++) qdd[nvj + i] += ym[i];
    }
    const double *b = vel ? d->bias + 6 * k : zero6;
    for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
    if (JREV)
        UNROLL for (int c = 0; c < 3; c++) acc[3 + c] += B->ja[c] * qdd[0];
    else
        for (int a = 0; a < nvj; a++)
            for (int c = 0; c < 6; c++) acc[c] += w.S[6 * a + c] * qdd[a];
}

void vt__modal_fwd(const vt_model *m, vt_data *d, int k, int vel, int loops) {
    const vt_mbody *B = &m->mb[m->pb[k].mi];
    const int nm = B->nm;
#if MODAL_INSTANCES
    if (rev_instance(B)) {
#define REV_CASE(N) case N: { if (B->mp == 0) modal_fwd(m, d, k, vel, loops, N, 1, 0, 1); \
                              else modal_fwd(m, d, k, vel, loops, N, 1, N, 1); } return;
        switch (nm) {
        REV_CASE(1) REV_CASE(2) REV_CASE(3) REV_CASE(4) REV_CASE(5) REV_CASE(6) REV_CASE(7) REV_CASE(8)
        default: break;
        }
#undef REV_CASE
    }
#endif
    modal_fwd(m, d, k, vel, loops, nm, m->pb[k].nv, -1, 0);
}

/* a'_i of every modal body zeroed (rho', and z, the modes' part): step 2's factors then serve a pass
 * whose forces are all zero, as a'_i = 0 does for the rigid bodies (the projection's chord step with
 * a forward call's operator) */
void vt__modal_zero_accel_terms(const vt_model *m, vt_data *d) {
    if (m->flex_locked) return; /* flex off: rigid kernels on the bodies, and no modal workspace */
    for (int i = 0; i < m->nmb; i++) {
        const vt_mbody *B = &m->mb[i];
        const mws_t w = ws_of(m, d, B);
        memset(w.rho, 0, sizeof(double) * (size_t)m->pb[B->body].nv);
        memset(w.z, 0, sizeof(double) * (size_t)B->nm);
    }
}

#else
int vt__modal_mass_ok(const vt_model *m, const vt_data *d, int k) { return 1; }
void vt__modal_zero_accel_terms(const vt_model *m, vt_data *d) {}
#endif

#ifndef VT_NO_MODAL
/* ---- the loop stage on modal bodies ---------------------------------------------------------- */
/* w_dot_i = R w_dot_{i-1} + b_i + T_ii (a'_i - M'^-1 U^T R w_dot_{i-1}) (Eq. 42), rigid part w, modal wm */
void vt__modal_wdot(const vt_model *m, const vt_data *d, int k, const double *wp, const double *wpm, int vel,
                    double *w, double *wm) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nm = B->nm, nvj = P->nv;
    double x[6], rho1[6], eta1[VT_MAX_MODES];
    through_R(m, d, k, wp, wpm, x);
    accel_from(&ws, B, nvj, nm, x, rho1, eta1);
    for (int c = 0; c < 6; c++) w[c] = x[c] + (vel ? d->bias[6 * k + c] : 0);
    for (int a = 0; a < nvj; a++)
        for (int c = 0; c < 6; c++) w[c] += ws.S[6 * a + c] * rho1[a];
    if (wm)
        for (int i = 0; i < nm; i++) wm[i] = eta1[i];
}

/* g = L^-1 T_ii^T h for a row h over the body's velocity (6 + m): the factor of N_ii in K (Eq. 52).
 * With the block factor (eta first): g_m = Lc^-1 h_m, g_j = Ld^-1 (S^T h6 - (W S)^T g_m); K reads
 * only products g . g' of one body's rows, so g is stored joint part first. */
int vt__modal_loop_g(const vt_model *m, const vt_data *d, int k, const double *h, double *g) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nm = B->nm, nvj = P->nv;
    double *gm = g + nvj;
    for (int i = 0; i < nm; i++) gm[i] = h[6 + i];
    lower_solve_rd(nm, ws.Lc, ws.rd, gm);
    for (int a = 0; a < nvj; a++) {
        double x = dot6(h, ws.S + 6 * a);
        for (int i = 0; i < nm; i++) x -= ws.WS[i * nvj + a] * gm[i];
        g[a] = x;
    }
    lower_solve_rd(nvj, ws.Ld, ws.rd + nm, g);
    return nvj + nm;
}

/* out = h A_{i,i-1} = (h - (h T) M'^-1 U^T) R_{i,i-1}: with the modes condensed, the rigid
 * p~ = h6 - W^T Lc^-1 h_m less As D^-1 S^T p~, carried to the parent; then the parent's modes
 * through the node */
void vt__modal_through(const vt_model *m, const vt_data *d, int k, const double *h, double *out) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nm = B->nm, nvj = P->nv;
    double zm[VT_MAX_MODES], pt[6], y[6];
    for (int i = 0; i < nm; i++) zm[i] = h[6 + i];
    lower_solve_rd(nm, ws.Lc, ws.rd, zm);
    for (int c = 0; c < 6; c++) {
        double x = h[c];
        for (int i = 0; i < nm; i++) x -= ws.W[6 * i + c] * zm[i];
        pt[c] = x;
    }
    for (int a = 0; a < nvj; a++) y[a] = dot6(ws.S + 6 * a, pt);
    if (nvj) chol_solve_rd(nvj, ws.Ld, ws.rd + nm, y);
    for (int a = 0; a < nvj; a++)
        for (int c = 0; c < 6; c++) pt[c] -= ws.As[6 * a + c] * y[a];
    sv_xform_force_T(d->El + 9 * k, d->rl + 3 * k, pt, out);
    for (int i = 0; i < B->mp; i++) out[6 + i] = dot6(ws.Gp + 6 * i, out);
}
/* the smallest pivot of M'_i's block factor (diagnostics), nan when v'_i is empty */
double vt__modal_pivot(const vt_model *m, const vt_data *d, int k) {
    const vt_mbody *B = &m->mb[m->pb[k].mi];
    const mws_t w = ws_of(m, d, B);
    const int nvj = m->pb[k].nv;
    double p = B->nt ? INFINITY : NAN;
    for (int i = 0; i < B->nm; i++) p = fmin(p, w.Lc[i * B->nm + i] * w.Lc[i * B->nm + i]);
    for (int a = 0; a < nvj; a++) p = fmin(p, w.Ld[a * nvj + a] * w.Ld[a * nvj + a]);
    return p;
}
#else
/* built without modal bodies: no body runs these (modal models do not compile) */
double vt__modal_pivot(const vt_model *m, const vt_data *d, int k) { return NAN; }
void vt__modal_wdot(const vt_model *m, const vt_data *d, int k, const double *wp, const double *wpm, int vel,
                    double *w, double *wm) {}
int vt__modal_loop_g(const vt_model *m, const vt_data *d, int k, const double *h, double *g) { return 0; }
void vt__modal_through(const vt_model *m, const vt_data *d, int k, const double *h, double *out) {}
#endif

/* kinetic 1/2 V^T M(eta) V, gravity -g . (m r + R S), strain 1/2 eta^T Kee eta (effects that are on) */
void vt__modal_energy(const vt_model *m, vt_data *d, int k, double *T, double *V) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    const int nm = (m->plan & VT_EFFECT_FLEX) ? B->nm : 0, nb = 6 + nm;
    const double *eta = d->q + B->eta_q, *etad = d->v + B->eta_v;
    double M[(6 + VT_MAX_MODES) * (6 + VT_MAX_MODES)], Vb[6 + VT_MAX_MODES];
    modal_mass(nm, P->mass, B->mc0, P->Io, B->Pt, B->Pr, B->Mee, eta, M);
    if (!nm && B->nm) { /* locked: the rigid block with S at eta */
        double S[3];
        for (int r = 0; r < 3; r++) {
            S[r] = B->mc0[r];
            for (int j = 0; j < B->nm; j++) S[r] += B->Pt[r * B->nm + j] * eta[j];
        }
        double tmp[36];
        modal_mass(0, P->mass, S, P->Io, NULL, NULL, NULL, NULL, tmp);
        memcpy(M, tmp, sizeof tmp);
    }
    for (int c = 0; c < 6; c++) Vb[c] = d->vel[6 * k + c];
    for (int i = 0; i < nm; i++) Vb[6 + i] = etad[i];
    double t = 0;
    for (int r = 0; r < nb; r++)
        for (int c = 0; c < nb; c++) t += Vb[r] * M[r * nb + c] * Vb[c];
    *T += 0.5 * t;
    if (m->plan & VT_EFFECT_GRAVITY) {
        double S[3], Sw[3];
        for (int r = 0; r < 3; r++) {
            S[r] = B->mc0[r];
            for (int j = 0; j < B->nm; j++) S[r] += B->Pt[r * B->nm + j] * eta[j];
        }
        m3_mulv(d->Ew + 9 * k, S, Sw);
        *V -= P->mass * v3_dot(m->gravity, d->rw + 3 * k) + v3_dot(m->gravity, Sw);
    }
    if ((m->plan & VT_EFFECT_SPRINGS) && B->nm) {
        double e = 0;
        for (int i = 0; i < B->nm; i++)
            for (int j = 0; j < B->nm; j++) e += eta[i] * B->Kee[i * B->nm + j] * eta[j];
        *V += 0.5 * e;
    }
}
