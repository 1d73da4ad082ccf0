/* Nonrigid (modal) bodies in the seed's passes: a body i with m_i modal coordinates has the body
 * velocity v_i = [v; w; eta_dot] (6 + m_i), T_ii = blockdiag(T_joint, E_m) and v'_i = [rho_i; eta_dot_i];
 * a joint on a node of a modal parent has R_{i,i-1} = [X [E6 | G]; 0] (modal_t.h), so only the
 * 6 x 6 rigid block of the child's articulated inertia and the first 6 entries of its articulated
 * bias reach the parent, and the parent's modal rows receive G^T of them.
 *
 * These kernels (kind VT_K_MODAL) run only for modal bodies and for joints on nodes; the rest of a
 * mixed model keeps the rigid kernels of kinematics.c and articulated.c. With the flex effect off no body runs them: the
 * modal bodies become rigid at their current eta (vt__flex_lock). */
#include "joints.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const double zero6[6] __attribute__((unused)) = {0, 0, 0, 0, 0, 0};

/* a kernel's workspace in data->mws */
typedef struct {
    double *Gp, *Gx, *S, *Ms, *U, *L, *apr, *hx, *hm, *hp;
} mws_t;

static int ws_size(int mp, int nvj, int nb, int nt) {
    return 12 * mp + 6 * nvj + nb * nb + nb * nt + nt * nt + nt + 6 * mp + mp * mp + mp;
}

static inline mws_t ws_of(const vt_model *m, const vt_data *d, const vt_mbody *B) {
    mws_t w;
    const int mp = B->mp, nvj = m->pb[B->body].nv, nb = B->nb, nt = B->nt;
    double *p = d->mws + B->ws;
    w.Gp = p; p += 6 * mp;
    w.Gx = p; p += 6 * mp;
    w.S = p; p += 6 * nvj;
    w.Ms = p; p += nb * nb;
    w.U = p; p += nb * nt;
    w.L = p; p += nt * nt;
    w.apr = p; p += nt;
    w.hx = p; p += 6 * mp;
    w.hm = p; p += mp * mp;
    w.hp = p;
    return w;
}

/* out = T_ii^T [h6; hm] (nt): the joint's columns of T on the rigid part, the identity on the modal
 * one (hm NULL: zero) */
static inline void apply_Tt(const mws_t *ws, int nvj, int nt, const double *h6, const double *hm, double *out) {
    for (int a = 0; a < nt; a++) {
        double s = 0;
        if (a < nvj)
            for (int c = 0; c < 6; c++) s += h6[c] * ws->S[6 * a + c];
        else if (hm)
            s = hm[a - nvj];
        out[a] = s;
    }
}

/* in-place Cholesky of a symmetric n x n (row-major, both triangles set): lower factor; 0 if not PD */
__attribute__((unused)) static int chol_inplace(int n, double *A) {
    for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        for (int t = 0; t < j; t++) s -= A[j * n + t] * A[j * n + t];
        if (!(s > 0) || !isfinite(s)) return 0;
        double l = sqrt(s);
        A[j * n + j] = l;
        for (int i = j + 1; i < n; i++) {
            double x = A[i * n + j];
            for (int t = 0; t < j; t++) x -= A[i * n + t] * A[j * n + t];
            A[i * n + j] = x / l;
        }
    }
    return 1;
}

__attribute__((unused)) static void sym6_to_dense(const sym6 *M, double *D, int ld) {
    const double A[9] = {M->A[0], M->A[3], M->A[4], M->A[3], M->A[1], M->A[5], M->A[4], M->A[5], M->A[2]};
    const double C[9] = {M->C[0], M->C[3], M->C[4], M->C[3], M->C[1], M->C[5], M->C[4], M->C[5], M->C[2]};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            D[i * ld + j] = A[3 * i + j];
            D[i * ld + 3 + j] = M->B[3 * i + j];
            D[(3 + i) * ld + j] = M->B[3 * j + i];
            D[(3 + i) * ld + 3 + j] = C[3 * i + j];
        }
}
__attribute__((unused)) static void dense_to_sym6(const double *D, int ld, sym6 *M) {
    M->A[0] = D[0]; M->A[1] = D[ld + 1]; M->A[2] = D[2 * ld + 2];
    M->A[3] = D[1]; M->A[4] = D[2]; M->A[5] = D[ld + 2];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M->B[3 * i + j] = D[i * ld + 3 + j];
    const double *C = D + 3 * ld + 3;
    M->C[0] = C[0]; M->C[1] = C[ld + 1]; M->C[2] = C[2 * ld + 2];
    M->C[3] = C[1]; M->C[4] = C[2]; M->C[5] = C[ld + 2];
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
            ndata += (size_t)(6 * R->nm + 3 * R->nm * R->nm + 6 * R->node_m);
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
            for (int t = 0; t < 2 * nm * nm; t++) any_strain |= B->Kee[t] != 0;
        }
        if (B->nm) schur_at_rest(P, B);
        memcpy(B->mc0, P->mc, sizeof B->mc0);
        memcpy(B->p00, P->p0, sizeof B->p00);
        memcpy(B->R00, P->R0, sizeof B->R00);
        if (flex) {
            P->kind = VT_K_MODAL;
            B->ws = ws;
            ws += ws_size(B->mp, P->nv, B->nb, B->nt);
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
/* (q, v) => (R_{i,i-1} with the node, G, v_i by Eq. 6 with v_i = R v_{i-1} + T_ii v'_i, b_i by Eq. 8) */
void vt__modal_kin(const vt_model *m, vt_data *d, int k, int want_vel, int want_world, int want_grav) {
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
    if (want_world) {
        static const double eye3[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        const double *Ep = P->parent >= 0 ? d->Ew + 9 * P->parent : eye3;
        m3_mul(Ep, E, d->Ew + 9 * k);
        m3_mulv(Ep, r, t);
        const double *rp = P->parent >= 0 ? d->rw + 3 * P->parent : zero6;
        for (int c = 0; c < 3; c++) d->rw[3 * k + c] = rp[c] + t[c];
    }
    if (want_grav) m3t_mulv(E, P->parent >= 0 ? d->gb + 3 * P->parent : m->gravity, d->gb + 3 * k);
    double gd[6] = {0, 0, 0, 0, 0, 0};
    const double *etad_p = B->mp ? d->v + B->peta_v : NULL;
    if (B->mp) {
        node_rates(B->mp, B->Phi, B->Psi, pn, th, want_vel ? etad_p : NULL, w.Gp, gd);
        for (int i = 0; i < B->mp; i++) sv_xform_motion(E, r, w.Gp + 6 * i, w.Gx + 6 * i);
    }
    if (!want_vel) return;
    const double *vp = P->parent >= 0 ? d->vel + 6 * P->parent : zero6;
    double *v = d->vel + 6 * k, *b = d->bias + 6 * k;
    double u[6] = {0, 0, 0, 0, 0, 0}, n[6] = {0, 0, 0, 0, 0, 0}, ur[6], x[6];
    for (int j = 0; j < P->nv; j++)
        for (int c = 0; c < 6; c++) u[c] += w.S[6 * j + c] * qd[j]; /* T_joint rho */
    for (int i = 0; i < B->mp; i++)
        for (int c = 0; c < 6; c++) n[c] += w.Gx[6 * i + c] * etad_p[i]; /* X G eta_dot_{i-1} */
    sv_xform_motion(E, r, vp, v);
    for (int c = 0; c < 6; c++) { ur[c] = u[c] + n[c]; v[c] += ur[c]; }
    /* b_i = v_i x u_rel + T_dot rho + X G_dot eta_dot_{i-1} - (T rho) x (X G eta_dot_{i-1}) */
    sv_crm(v, ur, x);
    for (int c = 0; c < 6; c++) b[c] = x[c] + cd[c];
    if (B->mp) {
        double g[6], y[6];
        sv_xform_motion(E, r, gd, g);
        sv_crm(u, n, y);
        for (int c = 0; c < 6; c++) b[c] += g[c] - y[c];
    }
}

/* M_i(eta) positive definite: with P = [Pt; Pr], M > 0 iff Mee > 0 (checked on load) and the Schur
 * complement M_rr(eta) - P Mee^-1 P^T > 0. Only the first moment S = m c + Pt eta moves with eta, by
 * -[dS]x and [dS]x in the off-diagonal blocks of M_rr, so the complement at eta = 0 (schur0, from the
 * model) is updated, not recomputed. */
static int modal_mass_pd(const vt_mbody *B, const double *eta) {
    double Sc[36], dS[3] = {0, 0, 0};
    memcpy(Sc, B->schur0, sizeof Sc);
    for (int r = 0; r < 3; r++)
        for (int i = 0; i < B->nm; i++) dS[r] += B->Pt[r * B->nm + i] * eta[i];
    const double X[9] = {0, -dS[2], dS[1], dS[2], 0, -dS[0], -dS[1], dS[0], 0}; /* [dS]x */
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            Sc[r * 6 + 3 + c] -= X[3 * r + c];
            Sc[(3 + r) * 6 + c] += X[3 * r + c];
        }
    return chol_inplace(6, Sc);
}

int vt__modal_mass_ok(const vt_model *m, const vt_data *d, int k) {
    const vt_pbody *P = &m->pb[k];
    if (P->mi < 0 || !m->mb[P->mi].nm || !(m->plan & VT_EFFECT_FLEX)) return 1;
    return modal_mass_pd(&m->mb[P->mi], d->q + m->mb[P->mi].eta_q);
}

/* ---- step 2 ------------------------------------------------------------------------------ */
/* (M_i(eta), f_i, children's shares) => (M*_i, M'_i factor, U = M*_i T_ii, a'_i, the parent's
 * shares), Eqs. 34, 36, 28, 29 with dense (6 + m) blocks. 0: M'_i singular; -1: M_i(eta) not PD. */
int vt__modal_back(const vt_model *m, vt_data *d, int k, int vel, int grav, int app) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t w = ws_of(m, d, B);
    const int nm = B->nm, nb = B->nb, nt = B->nt, nvj = P->nv;
    const double *eta = d->q + B->eta_q, *etad = d->v + B->eta_v;
    double *Ms = w.Ms;
    double p[6 + VT_MAX_MODES];
    modal_mass(nm, P->mass, P->mc, P->Io, B->Pt, B->Pr, B->Mee, eta, Ms);
    if (nm && !modal_mass_pd(B, eta)) return -1;
    for (int c = 0; c < nb; c++) p[c] = 0;
    if (vel) {
        double V[6 + VT_MAX_MODES], MV[6 + VT_MAX_MODES];
        for (int c = 0; c < 6; c++) V[c] = d->vel[6 * k + c];
        for (int i = 0; i < nm; i++) V[6 + i] = etad[i];
        for (int r = 0; r < nb; r++) {
            double s = 0;
            for (int c = 0; c < nb; c++) s += Ms[r * nb + c] * V[c];
            MV[r] = s;
        }
        modal_inertial(nm, B->Pt, V, MV, p);
    }
    if (grav) modal_gravity(nm, P->mass, P->mc, B->Pt, eta, d->gb + 3 * k, p);
    if (nm && (m->plan & VT_EFFECT_SPRINGS) && !d->minv) modal_strain(nm, B->Kee, B->Dee, eta, etad, p + 6);
    if (app)
        for (int c = 0; c < 6; c++) p[c] += d->fext[6 * k + c];
    /* children: R_ji^T M*_j A_ji and R_ji^T (p_j - M*_j a_j), with the node's G on our modal rows */
    for (int c = 0; c < P->nchild; c++) {
        int j = m->children[P->child_begin + c];
        double D[36];
        sym6_to_dense(&d->con[j], D, 6);
        for (int r = 0; r < 6; r++) {
            for (int s = 0; s < 6; s++) Ms[r * nb + s] += D[r * 6 + s];
            p[r] += d->pcon[6 * j + r];
        }
        const int mj = m->pb[j].mi;
        if (mj >= 0 && m->mb[mj].mp) {
            mws_t wj = ws_of(m, d, &m->mb[mj]);
            for (int i = 0; i < nm; i++) {
                for (int r = 0; r < 6; r++) {
                    Ms[r * nb + 6 + i] += wj.hx[6 * i + r];
                    Ms[(6 + i) * nb + r] += wj.hx[6 * i + r];
                }
                for (int l = 0; l < nm; l++) Ms[(6 + i) * nb + 6 + l] += wj.hm[i * nm + l];
                p[6 + i] += wj.hp[i];
            }
        }
    }
    /* U = M* T_ii, T_ii = blockdiag(S, E_m), columns of length nb */
    double *U = w.U, *L = w.L, *S = w.S;
    for (int a = 0; a < nvj; a++)
        for (int r = 0; r < nb; r++) {
            double s = 0;
            for (int c = 0; c < 6; c++) s += Ms[r * nb + c] * S[6 * a + c];
            U[a * nb + r] = s;
        }
    for (int i = 0; i < nm; i++)
        for (int r = 0; r < nb; r++) U[(nvj + i) * nb + r] = Ms[r * nb + 6 + i];
    /* M'_i = T^T U (Eq. 36) */
    for (int a = 0; a < nt; a++)
        for (int c = 0; c < nt; c++) {
            double s;
            if (a < nvj) {
                s = 0;
                for (int t = 0; t < 6; t++) s += S[6 * a + t] * U[c * nb + t];
            } else
                s = U[c * nb + 6 + (a - nvj)];
            L[a * nt + c] = s;
        }
    for (int a = 0; a < nt; a++) /* symmetrise (ERRATA: M* is symmetric in exact arithmetic only) */
        for (int c = a + 1; c < nt; c++) L[a * nt + c] = L[c * nt + a] = 0.5 * (L[a * nt + c] + L[c * nt + a]);
    if (nt && !chol_inplace(nt, L)) return 0;
    const double *b = d->bias + 6 * k, *tqj = d->tau_eff + P->dof, *tqm = d->tau_eff + B->tau_m - nvj;
    double *apr = w.apr;
    for (int a = 0; a < nt; a++) { /* a'_i = M'^-1 (tau + T^T p - U^T b), Eq. 28 */
        double x;
        if (a < nvj) {
            x = tqj[a];
            for (int t = 0; t < 6; t++) x += S[6 * a + t] * p[t];
        } else
            x = tqm[a] + p[6 + a - nvj];
        if (vel)
            for (int t = 0; t < 6; t++) x -= U[a * nb + t] * b[t];
        apr[a] = x;
    }
    if (nt) chol_solve_lower(nt, L, apr);
    if (P->parent < 0) return 1;
    /* p_i - M*_i a_i and M*_i - U M'^-1 U^T, rigid rows and columns only */
    double pa[6], Ia[36], Y[6 * (6 + VT_MAX_MODES)];
    for (int r = 0; r < 6; r++) {
        double x = p[r];
        if (vel)
            for (int c = 0; c < 6; c++) x -= Ms[r * nb + c] * b[c];
        for (int a = 0; a < nt; a++) x -= U[a * nb + r] * apr[a];
        pa[r] = x;
    }
    for (int a = 0; a < nt; a++)
        for (int r = 0; r < 6; r++) {
            double x = U[a * nb + r];
            for (int t = 0; t < a; t++) x -= L[a * nt + t] * Y[6 * t + r];
            Y[6 * a + r] = x / L[a * nt + a];
        }
    for (int r = 0; r < 6; r++)
        for (int c = 0; c < 6; c++) {
            double x = Ms[r * nb + c];
            for (int a = 0; a < nt; a++) x -= Y[6 * a + r] * Y[6 * a + c];
            Ia[r * 6 + c] = x;
        }
    for (int r = 0; r < 6; r++)
        for (int c = r + 1; c < 6; c++) Ia[r * 6 + c] = Ia[c * 6 + r] = 0.5 * (Ia[r * 6 + c] + Ia[c * 6 + r]);
    sym6 Is;
    dense_to_sym6(Ia, 6, &Is);
    const double *E = d->El + 9 * k, *rr = d->rl + 3 * k;
    sym6_to_parent(E, rr, &Is, &d->con[k]);
    sv_xform_force_T(E, rr, pa, d->pcon + 6 * k);
    if (B->mp) { /* R^T Ia R with R = X [E6 | G]: [[C, C G], [G^T C, G^T C G]], G^T of the bias */
        const int mp = B->mp;
        double C[36];
        sym6_to_dense(&d->con[k], C, 6);
        for (int i = 0; i < mp; i++) {
            const double *g = w.Gp + 6 * i;
            for (int r = 0; r < 6; r++) {
                double s = 0;
                for (int c = 0; c < 6; c++) s += C[r * 6 + c] * g[c];
                w.hx[6 * i + r] = s;
            }
            double s = 0;
            for (int c = 0; c < 6; c++) s += g[c] * d->pcon[6 * k + c];
            w.hp[i] = s;
        }
        for (int i = 0; i < mp; i++)
            for (int l = i; l < mp; l++) {
                double s = 0;
                for (int c = 0; c < 6; c++) s += w.Gp[6 * i + c] * w.hx[6 * l + c];
                w.hm[i * mp + l] = w.hm[l * mp + i] = s;
            }
    }
    return 1;
}

/* ---- step 8 ------------------------------------------------------------------------------ */
/* v'_dot_i = a'_i - M'^-1 U^T (R_{i,i-1} v_dot_{i-1}) (Eq. 25); v_dot_i = R v_dot_{i-1} + T_ii v'_dot_i + b_i */
void vt__modal_fwd(const vt_model *m, vt_data *d, int k, int vel, int loops) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t w = ws_of(m, d, B);
    const int nb = B->nb, nt = B->nt, nvj = P->nv;
    double x[6], z[6 + VT_MAX_MODES];
    sv_xform_motion(d->El + 9 * k, d->rl + 3 * k, P->parent >= 0 ? d->acc + 6 * P->parent : zero6, x);
    if (B->mp) {
        const double *ep = d->qdd + B->peta_v;
        for (int i = 0; i < B->mp; i++)
            for (int c = 0; c < 6; c++) x[c] += w.Gx[6 * i + c] * ep[i];
    }
    for (int a = 0; a < nt; a++) {
        double s = 0;
        for (int c = 0; c < 6; c++) s += w.U[a * nb + c] * x[c];
        z[a] = s;
    }
    if (loops && m->act_n[k]) { /* - N'_ii f^Gamma*_i, Eq. 25: z -= T^T f^Gamma* before the solve */
        const double *fm = m->lmoff[k] >= 0 ? d->fG_m + m->lmoff[k] : NULL;
        double tf[6 + VT_MAX_MODES];
        apply_Tt(&w, nvj, nt, d->fG + 6 * k, fm, tf);
        for (int a = 0; a < nt; a++) z[a] -= tf[a];
    }
    if (nt) chol_solve_lower(nt, w.L, z);
    double *qdd = d->qdd + P->voff, *acc = d->acc + 6 * k;
    const double *b = vel ? d->bias + 6 * k : zero6;
    for (int c = 0; c < 6; c++) acc[c] = x[c] + b[c];
    for (int a = 0; a < nt; a++) {
        double qa = w.apr[a] - z[a];
        qdd[a] = qa;
        if (a < nvj)
            for (int c = 0; c < 6; c++) acc[c] += w.S[6 * a + c] * qa;
    }
}

#else
int vt__modal_mass_ok(const vt_model *m, const vt_data *d, int k) { return 1; }
#endif

#ifndef VT_NO_MODAL
/* ---- the loop stage on modal bodies ---------------------------------------------------------- */
/* R_{i,i-1} x for the parent's [x6; xm]: X (x6 + G xm) */
static void through_R(const vt_model *m, const vt_data *d, int k, const double *x6, const double *xm, double out[6]) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t w = ws_of(m, d, B);
    double y[6];
    for (int c = 0; c < 6; c++) y[c] = x6 ? x6[c] : 0;
    if (B->mp && xm)
        for (int i = 0; i < B->mp; i++)
            for (int c = 0; c < 6; c++) y[c] += w.Gp[6 * i + c] * xm[i];
    sv_xform_motion(d->El + 9 * k, d->rl + 3 * k, y, out);
}

/* w_dot_i = R w_dot_{i-1} + b_i + T_ii (a'_i - M'^-1 U^T R w_dot_{i-1}) (Eq. 42), rigid part w, modal wm */
void vt__modal_wdot(const vt_model *m, const vt_data *d, int k, const double *wp, const double *wpm, int vel,
                    double *w, double *wm) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nb = B->nb, nt = B->nt, nvj = P->nv;
    double x[6], z[6 + VT_MAX_MODES];
    through_R(m, d, k, wp, wpm, x);
    for (int a = 0; a < nt; a++) {
        double s = 0;
        for (int c = 0; c < 6; c++) s += ws.U[a * nb + c] * x[c];
        z[a] = s;
    }
    if (nt) chol_solve_lower(nt, ws.L, z);
    for (int c = 0; c < 6; c++) w[c] = x[c] + (vel ? d->bias[6 * k + c] : 0);
    for (int a = 0; a < nt; a++) {
        double qa = ws.apr[a] - z[a];
        if (a < nvj)
            for (int c = 0; c < 6; c++) w[c] += ws.S[6 * a + c] * qa;
        else if (wm)
            wm[a - nvj] = qa;
    }
}

/* g = L^-1 T_ii^T h for a row h over the body's velocity (6 + m): the factor of N_ii in K (Eq. 52) */
int vt__modal_loop_g(const vt_model *m, const vt_data *d, int k, const double *h, double *g) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nt = B->nt, nvj = P->nv;
    apply_Tt(&ws, nvj, nt, h, h + 6, g);
    for (int i = 0; i < nt; i++) {
        double x = g[i];
        for (int t = 0; t < i; t++) x -= ws.L[i * nt + t] * g[t];
        g[i] = x / ws.L[i * nt + i];
    }
    return nt;
}

/* out = h A_{i,i-1} = (h - (h T) M'^-1 U^T) R_{i,i-1}: 6 entries, then the parent's modes through the node */
void vt__modal_through(const vt_model *m, const vt_data *d, int k, const double *h, double *out) {
    const vt_pbody *P = &m->pb[k];
    const vt_mbody *B = &m->mb[P->mi];
    mws_t ws = ws_of(m, d, B);
    const int nb = B->nb, nt = B->nt, nvj = P->nv;
    double y[6 + VT_MAX_MODES], g[6];
    apply_Tt(&ws, nvj, nt, h, h + 6, y);
    if (nt) chol_solve_lower(nt, ws.L, y);
    for (int c = 0; c < 6; c++) { /* the modal rows of R are zero: only g's rigid part goes on */
        double x = h[c];
        for (int a = 0; a < nt; a++) x -= y[a] * ws.U[a * nb + c];
        g[c] = x;
    }
    sv_xform_force_T(d->El + 9 * k, d->rl + 3 * k, g, out);
    for (int i = 0; i < B->mp; i++) {
        double s = 0;
        for (int c = 0; c < 6; c++) s += ws.Gp[6 * i + c] * out[c];
        out[6 + i] = s;
    }
}
/* the smallest pivot of M'_i's factor (diagnostics), nan when v'_i is empty */
double vt__modal_pivot(const vt_model *m, const vt_data *d, int k) {
    const vt_mbody *B = &m->mb[m->pb[k].mi];
    const mws_t w = ws_of(m, d, B);
    double p = B->nt ? INFINITY : NAN;
    for (int i = 0; i < B->nt; i++) p = fmin(p, w.L[i * B->nt + i] * w.L[i * B->nt + i]);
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
