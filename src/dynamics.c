/* The joint-space quantities a host asks for besides forward dynamics, each by a recursion over the
 * tree (no dense matrix is factored anywhere):
 *
 *   inverse dynamics   recursive Newton-Euler: a_i = R_{i,i-1} a_{i-1} + T_ii v'_dot_i + b_i (Eq. 7)
 *                      down, f_i = M_i a_i + v_i x* M_i v_i - f_ext,i up, tau_i = T_ii^T f_i  O(n)
 *   bias forces        the same with v'_dot = 0
 *   mass matrix        composite rigid bodies: M^c_i = M_i + sum_j R_ji^T M^c_j R_ji, then H's
 *                      entries T_jj^T R^T ... M^c_i T_ii up the path of each body                O(n d)
 *   H x                Newton-Euler with no velocity, gravity or loads                         O(n)
 *   H^-1 y             steps 1, 2 and 8 of the passes with tau_eff = y and nothing else
 *                      (data->minv): one articulated-body sweep, no H formed                 O(n)
 *   body Jacobian      the columns T_jj of the joints on the body's path, in world axes     O(n + d)
 *
 * H is the tree's joint-space mass matrix: cut joints do not enter it (they are forces, J^T lambda,
 * in inverse dynamics). Modal bodies with the flex effect on are not handled here except by H^-1 y
 * (the passes' modal kernels); with flex off their modal coordinates are locked, as in the dense
 * reference: H has 1 on their diagonal, and inverse dynamics gives them tau = v'_dot. */
#include "body_ops.h"
#include <stdio.h>

/* the pass's choice of kernel for body k: a sparse revolute axis (0..2, 3..5 through a permuted
 * origin: sparse_ax) or -1, as DISPATCH_AXIS */
static inline int kernel_ax(const vt_model *m, const vt_pbody *P, int k) {
    return P->kind == VT_K_REV && m->runs[m->run_of[k]].sparse ? P->ax : -1;
}

static vt_status check_call(const vt_model *m, const vt_data *d, const char *what, int rigid, vt_error *err) {
    if (!m || !d) return vt__fail(err, VT_E_INPUT, "%s: NULL %s", what, m ? "data" : "model");
    if (d->m != m) return vt__fail(err, VT_E_INPUT, "%s: the data was made for another model", what);
    if (d->in_cb) return vt__fail(err, VT_E_INPUT, "%s: not inside a force callback (the data is mid-evaluation)", what);
    if (rigid && (m->plan & VT_EFFECT_FLEX))
        return vt__fail(err, VT_E_UNSUPPORTED,
                        "%s: models with modal bodies and the flex effect on are not supported (switch flex off, "
                        "or use vt_mass_matrix_solve / the dense reference)",
                        what);
    return VT_OK;
}

/* x . (T_ii column i) of body k, without forming T_ii */
static inline double s_dot(const vt_data *d, const vt_pbody *P, int i, const double x[6]) {
    switch (P->kind) {
    case VT_K_REV: return P->axis[0] * x[3] + P->axis[1] * x[4] + P->axis[2] * x[5];
    case VT_K_PRI: return P->axis[0] * x[0] + P->axis[1] * x[1] + P->axis[2] * x[2];
    case VT_K_FREE: return x[i];
    case VT_K_SPH: return x[3 + i];
    default: {
        const double *s = d->S + 6 * (P->dof + i);
        return s[0] * x[0] + s[1] * x[1] + s[2] * x[2] + s[3] * x[3] + s[4] * x[4] + s[5] * x[5];
    }
    }
}
/* a += T_ii y (y: the joint's nv numbers) */
static inline void s_add(const vt_data *d, const vt_pbody *P, const double *y, double a[6]) {
    switch (P->kind) {
    case VT_K_REV: for (int c = 0; c < 3; c++) a[3 + c] += P->axis[c] * y[0]; break;
    case VT_K_PRI: for (int c = 0; c < 3; c++) a[c] += P->axis[c] * y[0]; break;
    case VT_K_FREE: for (int c = 0; c < 6; c++) a[c] += y[c]; break;
    case VT_K_SPH: for (int c = 0; c < 3; c++) a[3 + c] += y[c]; break;
    case VT_K_FIXED: break;
    default:
        for (int i = 0; i < P->nv; i++)
            for (int c = 0; c < 6; c++) a[c] += d->S[6 * (P->dof + i) + c] * y[i];
        break;
    }
}

/* the locked modal coordinates (flex off): the identity rows of H */
static void locked_modal(const vt_model *m, const double *x, double *y) {
    if (!m->flex_locked) return;
    for (int i = 0; i < m->n; i++)
        for (int k = 0; k < m->layout[i].nm; k++) {
            const int c = m->layout[i].v_offset + m->layout[i].nv + k;
            y[c] = x ? x[c] : 0;
        }
}

typedef struct {
    int vel, grav, ext, loops;
    const double *other; /* joint forces besides tau (pass order: springs, the callback's), or NULL */
} ne_terms;

/* Newton-Euler after step 1: tau (layout order) = T^T f - other for the accelerations qdd (NULL:
 * zero), with the terms asked for. dyn_f must hold the loop forces' negatives when t->loops. */
static void newton_euler(const vt_model *m, vt_data *d, const double *qdd, const ne_terms *t, double *tau) {
    const vt_pbody *const pb = PB_BASE(m, d);
    const int n = m->n;
    for (int k = 0; k < n; k++) { /* a_i down (Eq. 7), f_i at once */
        const vt_pbody *P = &pb[k];
        const int ax = kernel_ax(m, P, k);
        double Eb[9], *a = d->dyn_acc + 6 * k, *f = d->dyn_f + 6 * k, bs[6], h[6], x[6];
        const double *E, *r;
        compact_pose(d, P, P->kind, ax, k, Eb, &E, &r);
        if (P->parent >= 0) sv_xform_motion(E, r, d->dyn_acc + 6 * P->parent, a);
        else for (int c = 0; c < 6; c++) a[c] = 0;
        if (qdd) s_add(d, P, qdd + P->voff, a);
        if (t->vel) { /* b_i, and the gyroscopic v x* M v */
            const double *b = d->bias + 6 * k, *v = d->vel + 6 * k;
            if (ax >= 0) { sparse_bias(v, d->cs[3 * k + 2], sparse_ax(ax), bs); b = bs; }
            for (int c = 0; c < 6; c++) a[c] += b[c];
            rb_momentum(P->mass, P->mc, P->Io, v, h);
            sv_crf(v, h, x);
        } else
            for (int c = 0; c < 6; c++) x[c] = 0;
        rb_momentum(P->mass, P->mc, P->Io, a, h);
        for (int c = 0; c < 6; c++) x[c] += h[c];
        if (t->grav) { /* m g_b at the centre of mass */
            const double *gb = d->gb + 3 * k;
            double g[3];
            v3_cross(P->mc, gb, g);
            for (int c = 0; c < 3; c++) { x[c] -= P->mass * gb[c]; x[3 + c] -= g[c]; }
        }
        if (t->ext)
            for (int c = 0; c < 6; c++) x[c] -= d->fext[6 * k + c];
        if (t->loops) for (int c = 0; c < 6; c++) f[c] += x[c];
        else for (int c = 0; c < 6; c++) f[c] = x[c];
    }
    for (int k = n - 1; k >= 0; k--) { /* tau_i = T_ii^T f_i, f_{i-1} += R^T f_i, children in descending order */
        const vt_pbody *P = &pb[k];
        const double *f = d->dyn_f + 6 * k;
        for (int i = 0; i < P->nv; i++) tau[P->voff + i] = s_dot(d, P, i, f) - (t->other ? t->other[P->dof + i] : 0);
        if (P->parent < 0) continue;
        double Eb[9], y[6];
        const double *E, *r;
        compact_pose(d, P, P->kind, kernel_ax(m, P, k), k, Eb, &E, &r);
        sv_xform_force_T(E, r, f, y);
        double *fp = d->dyn_f + 6 * P->parent;
        for (int c = 0; c < 6; c++) fp[c] += y[c];
    }
}

/* Inverse dynamics with every force the forward call applies: springs and dampers, the scene's and
 * the persistent body loads, the callback's forces, and (with loops) J^T lambda of the data's
 * multipliers. qdd NULL: the bias forces. */
static vt_status inverse(const vt_model *m, vt_data *d, const double *qdd, double *tau, const char *what, vt_error *err) {
    vt_status st = check_call(m, d, what, 1, err);
    if (st != VT_OK) return st;
    if (!tau) return vt__fail(err, VT_E_INPUT, "%s: NULL output", what);
    if (m->flex_locked) vt__flex_lock(m, d);
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int loops = (m->plan & VT_EFFECT_LOOPS) != 0, host = vt__host_loads(m, d);
    vt__kin_range(m, d, 0, m->n, vel || host, vt__world_wanted(m, loops, host), grav);
    /* the joint forces other than tau, into tau_eff (a forward call rebuilds it) */
    memset(d->tau_eff, 0, (size_t)m->nv * sizeof(double));
    vt__spring_forces(m, d);
    const double power = d->cb_power; /* the integrators' account of the host's forces stays theirs */
    vt__body_loads(m, d);
    d->cb_power = power;
    if (loops) {
        memset(d->dyn_f, 0, sizeof(double) * 6 * (size_t)m->n);
        vt__loop_body_forces(m, d, d->lambda, d->dyn_f);
        for (int c = 0; c < 6 * m->n; c++) d->dyn_f[c] = -d->dyn_f[c];
    }
    const ne_terms t = {vel, grav, m->napplied > 0 || host, loops, d->tau_eff};
    newton_euler(m, d, qdd, &t, tau);
    locked_modal(m, qdd, tau);
    for (int k = 0; k < m->nv; k++)
        if (!isfinite(tau[k]))
            return vt__fail(err, VT_E_NUMERIC, "%s: joint '%s': the force is not finite", what,
                            m->joint_name[vt__body_of_coord(m, k, 0)]);
    return VT_OK;
}

vt_status vt_inverse_dynamics(const vt_model *m, vt_data *d, const double *qdd, double *tau, vt_error *err) {
    if (m && d && !qdd) return vt__fail(err, VT_E_INPUT, "vt_inverse_dynamics: NULL qdd");
    return inverse(m, d, qdd, tau, "vt_inverse_dynamics", err);
}

vt_status vt_bias_forces(const vt_model *m, vt_data *d, double *c) { return inverse(m, d, NULL, c, "vt_bias_forces", NULL); }

vt_status vt_data_set_loop_lambda(vt_data *d, const double *lambda) {
    if (!d || !lambda) return VT_E_INPUT;
    memcpy(d->lambda, lambda, sizeof(double) * (size_t)d->m->nrows);
    return VT_OK;
}

vt_status vt_mass_matrix(const vt_model *m, vt_data *d, double *H) {
    vt_status st = check_call(m, d, "vt_mass_matrix", 1, NULL);
    if (st != VT_OK || !H) return st != VT_OK ? st : VT_E_INPUT;
    if (m->flex_locked) vt__flex_lock(m, d);
    const vt_pbody *const pb = PB_BASE(m, d);
    const int n = m->n, nv = m->nv;
    vt__kin_range(m, d, 0, n, 0, 0, 0);
    memset(H, 0, sizeof(double) * (size_t)nv * (size_t)nv);
    for (int k = 0; k < n; k++) sym6_rigid(pb[k].mass, pb[k].mc, pb[k].Io, &d->dyn_ic[k]); /* M_i */
    for (int k = n - 1; k >= 0; k--) { /* M^c_i complete: its children (higher indices) are in */
        const vt_pbody *P = &pb[k];
        double Eb[9];
        const double *E, *r;
        compact_pose(d, P, P->kind, kernel_ax(m, P, k), k, Eb, &E, &r);
        for (int j = 0; j < P->nv; j++) {
            double F[6], s[6] = {0, 0, 0, 0, 0, 0}, y[6];
            double unit[6] = {0, 0, 0, 0, 0, 0};
            unit[j] = 1;
            s_add(d, P, unit, s);
            sym6_mulv(&d->dyn_ic[k], s, F); /* M^c_i T_ii column j */
            const int col = P->voff + j;
            for (int i = 0; i < P->nv; i++) H[(size_t)(P->voff + i) * nv + col] = s_dot(d, P, i, F);
            /* up the path: F carried into each ancestor's axes, H_{b,k} = T_bb^T F */
            const vt_pbody *B = P;
            int b = k;
            const double *Eu = E, *ru = r;
            double Ebu[9];
            while (B->parent >= 0) {
                sv_xform_force_T(Eu, ru, F, y);
                memcpy(F, y, sizeof F);
                b = B->parent;
                B = &pb[b];
                for (int i = 0; i < B->nv; i++) {
                    const double h = s_dot(d, B, i, F);
                    H[(size_t)(B->voff + i) * nv + col] = h;
                    H[(size_t)col * nv + B->voff + i] = h;
                }
                compact_pose(d, B, B->kind, kernel_ax(m, B, b), b, Ebu, &Eu, &ru);
            }
        }
        if (P->parent >= 0) {
            sym6 t;
            sym6_to_parent(E, r, &d->dyn_ic[k], &t);
            sym6_add(&d->dyn_ic[P->parent], &t);
        }
    }
    if (m->flex_locked)
        for (int i = 0; i < n; i++)
            for (int k = 0; k < m->layout[i].nm; k++) {
                const size_t c = (size_t)(m->layout[i].v_offset + m->layout[i].nv + k);
                H[c * nv + c] = 1;
            }
    return VT_OK;
}

vt_status vt_mass_matrix_mul(const vt_model *m, vt_data *d, const double *x, double *y) {
    vt_status st = check_call(m, d, "vt_mass_matrix_mul", 1, NULL);
    if (st != VT_OK || !x || !y) return st != VT_OK ? st : VT_E_INPUT;
    if (x == y) return VT_E_INPUT; /* Newton-Euler reads x down the tree while it writes y up */
    if (m->flex_locked) vt__flex_lock(m, d);
    vt__kin_range(m, d, 0, m->n, 0, 0, 0);
    const ne_terms t = {0, 0, 0, 0, NULL};
    newton_euler(m, d, x, &t, y);
    locked_modal(m, x, y);
    return VT_OK;
}

/* H^-1 y, like MuJoCo's mj_solveM on the factor of mj_forward: the articulated factors of step 2
 * (U = M*_i T_ii and the factor of M'_i, which depend on q alone) are taken from the last forward
 * call or solve when it ran at the same q, else made by steps 1 and 2 of the passes in the data's
 * minv mode (no velocity, gravity, loads, strain; branch-parallel like a forward call). Then two light
 * sweeps with y as the only force: up, a'_i = M'^-1 (y_i + T^T p_i) and R^T (p_i - U a'_i) to the
 * parent (Eq. 28 and the articulated bias of ERRATA.md, with b_i = 0); down, step 8 itself. Where
 * step 2 had to run, it made the first sweep's numbers itself. Modal bodies with flex on always run
 * the whole minv passes (their factors live in the modal kernels' workspace). */
static void minv_kin(const vt_model *m, vt_data *d, int b, int e, const void *a) { vt__kin_range(m, d, b, e, 0, 0, 0); }
static int minv_back(const vt_model *m, vt_data *d, int b, int e, const void *a) { return vt__back_range(m, d, b, e); }
static void minv_fwd(const vt_model *m, vt_data *d, int b, int e, const void *a) { vt__fwd_range(m, d, b, e); }
typedef struct {
    int factors, bad;
} minv_job;
static void minv_fwd_region(const vt_model *m, vt_data *d, void *arg) { vt__exec_down(m, d, minv_fwd, NULL); }
static void minv_tasks(const vt_model *m, vt_data *d, void *arg) {
    minv_job *J = arg;
    if (J->factors) J->bad = vt__exec_up(m, d, minv_kin, NULL, minv_back, NULL);
    else vt__exec_down(m, d, minv_kin, NULL);
}

/* the sweep up with y (in tau_eff) as the only force, from the factors at hand: a'_i and the shares
 * handed to the parents (in dyn_f). Each expression is step 2's in the minv mode (articulated.c's
 * back_body with no velocity, gravity or loads: its zero terms dropped, which changes no bit), so a
 * solve that had to make the factors, and took a'_i and the shares from step 2 itself, gives the
 * same bits as one that found them. */
static void minv_bias_up(const vt_model *m, vt_data *d) {
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int k = m->n - 1; k >= 0; k--) {
        const vt_pbody *P = &pb[k];
        const int ax = kernel_ax(m, P, k);
        double p[6] = {0, 0, 0, 0, 0, 0}, pa[6];
        for (int c = 0; c < P->nchild; c++) {
            const double *pj = d->dyn_f + 6 * m->children[P->child_begin + c];
            for (int t = 0; t < 6; t++) p[t] += pj[t];
        }
        const double *tq = d->tau_eff + P->dof, *a = P->axis;
        double *ap = d->apr + P->dof;
        switch (P->kind) {
        case VT_K_REV: case VT_K_PRI: {
            const double *u = d->U + 6 * P->dof;
            const double sp = P->kind == VT_K_REV ? ax_dot(a, p + 3, sparse_ax(ax)) : a[0] * p[0] + a[1] * p[1] + a[2] * p[2];
            ap[0] = (tq[0] + sp) * d->L[P->d2];
            for (int c = 0; c < 6; c++) pa[c] = p[c] - u[c] * ap[0];
            break;
        }
        case VT_K_MULTI: case VT_K_SPH: {
            const int K = P->nv;
            const double *S = d->S + 6 * P->dof, *U = d->U + 6 * P->dof;
            for (int i = 0; i < K; i++) {
                double x = tq[i];
                for (int c = 0; c < 6; c++) x += S[6 * i + c] * p[c];
                ap[i] = x;
            }
            chol_solve_lower(K, d->L + P->d2, ap);
            for (int c = 0; c < 6; c++) {
                double x = p[c];
                for (int i = 0; i < K; i++) x -= U[6 * i + c] * ap[i];
                pa[c] = x;
            }
            break;
        }
        case VT_K_FREE: /* M'_i = M*_i: p - M* a = -y exactly, carried by the general transform */
            for (int c = 0; c < 6; c++) ap[c] = tq[c] + p[c];
            chol_solve_lower(6, d->L + P->d2, ap);
            if (P->parent < 0) continue;
            for (int c = 0; c < 6; c++) pa[c] = -tq[c];
            sv_xform_force_T(d->El + 9 * k, d->rl + 3 * k, pa, d->dyn_f + 6 * k);
            continue;
        default: memcpy(pa, p, sizeof pa); break;
        }
        if (P->parent < 0) continue;
        force_to_parent(d, P, P->kind, ax, k, pa, d->dyn_f + 6 * k); /* step 2's hand-off: its bits */
    }
}

/* x = (H + A)^-1 y; arm NULL: A = 0 and the factors of the last call at the same q are used */
static vt_status minv_solve(const vt_model *m, vt_data *d, const double *arm, double g1, double g2, const double *y, double *x) {
    if (m->flex_locked) vt__flex_lock(m, d);
    const int modal = (m->plan & VT_EFFECT_FLEX) != 0, par = vt__exec_parallel(m, d);
    /* from now on forward calls record where their factors are (a copy of q, nothing for others) */
    if (!arm && !d->want_fact) { d->want_fact = 1; d->fact_ok = 0; }
    const int factors = arm || modal || !d->fact_ok || memcmp(d->qfact, d->q, sizeof(double) * (size_t)m->nq) != 0;
    d->arm = arm;
    d->arm_g1 = g1;
    d->arm_g2 = g2;
    for (int i = 0; i < m->nv; i++) d->tau_eff[i] = y[m->tau_src[i]];
    locked_modal(m, y, x); /* before anything writes x: y may be x */
    double *qdd = d->qdd, *acc = d->acc;
    d->qdd = x;
    d->acc = d->dyn_acc; /* the last forward call's accelerations stay readable */
    d->minv = 1;
    minv_job J = {factors, -1};
    if (par) vt__exec_region(m, d, minv_tasks, &J); /* step 1, and step 2 where the factors are made */
    else {
        vt__kin_range(m, d, 0, m->n, 0, 0, 0);
        if (factors) J.bad = vt__back_range(m, d, 0, m->n);
    }
    if (J.bad < 0) {
        if (factors) vt__factors_at_q(m, d, !arm); /* shifted factors are nobody else's */
        else minv_bias_up(m, d); /* where step 2 ran, it did this itself */
        if (par) vt__exec_region(m, d, minv_fwd_region, NULL);
        else vt__fwd_range(m, d, 0, m->n);
    } else
        vt__factors_at_q(m, d, 0);
    d->minv = 0;
    d->arm = NULL;
    d->qdd = qdd;
    d->acc = acc;
    if (J.bad >= 0) return VT_E_SINGULAR;
    for (int k = 0; k < m->nv; k++)
        if (!isfinite(x[k])) return VT_E_NUMERIC;
    return VT_OK;
}

vt_status vt_mass_matrix_solve(const vt_model *m, vt_data *d, const double *y, double *x) {
    vt_status st = check_call(m, d, "vt_mass_matrix_solve", 0, NULL);
    if (st != VT_OK || !x || !y) return st != VT_OK ? st : VT_E_INPUT;
    return minv_solve(m, d, NULL, 0, 0, y, x);
}

/* (H + A) x = y with A = diag(arm) on the joint coordinates (pass order, nv) and g1 Dee + g2 Kee on
 * each modal body's coordinates: the articulated passes with A as armature, O(n). What an implicit
 * step's Newton matrix M + gamma D + gamma^2 K needs (integrate.c's preconditioner). */
vt_status vt__shifted_solve(const vt_model *m, vt_data *d, const double *arm, double g1, double g2, const double *y, double *x) {
    vt_status st = check_call(m, d, "vt__shifted_solve", 0, NULL);
    if (st != VT_OK) return st;
    return minv_solve(m, d, arm, g1, g2, y, x);
}

vt_status vt_body_jacobian(const vt_model *m, vt_data *d, int body, const double point_body[3], double *J) {
    vt_status st = check_call(m, d, "vt_body_jacobian", 1, NULL);
    if (st != VT_OK || !J || !point_body || !vt__has_body(d, body)) return st != VT_OK ? st : VT_E_INPUT;
    if (m->flex_locked) vt__flex_lock(m, d);
    vt__kin_range(m, d, 0, m->n, 0, 1, 0); /* world poses */
    d->have_world_pos = 1;
    const int nv = m->nv, k0 = m->pass_of_scene[body];
    memset(J, 0, sizeof(double) * 6 * (size_t)nv);
    double p[3]; /* the point, world */
    m3_mulv(d->Ew + 9 * k0, point_body, p);
    for (int c = 0; c < 3; c++) p[c] += d->rw[3 * k0 + c];
    const vt_pbody *const pb = PB_BASE(m, d);
    for (int k = k0; k >= 0; k = pb[k].parent) {
        const vt_pbody *P = &pb[k];
        const double *E = d->Ew + 9 * k, *r = d->rw + 3 * k;
        const double rel[3] = {p[0] - r[0], p[1] - r[1], p[2] - r[2]};
        for (int j = 0; j < P->nv; j++) {
            double s[6] = {0, 0, 0, 0, 0, 0}, unit[6] = {0, 0, 0, 0, 0, 0}, w[3], v[3], t[3];
            unit[j] = 1;
            s_add(d, P, unit, s);
            m3_mulv(E, s + 3, w); /* angular, world */
            m3_mulv(E, s, v);     /* the joint frame's origin, world */
            v3_cross(w, rel, t);
            const size_t col = (size_t)(P->voff + j);
            for (int c = 0; c < 3; c++) {
                J[(size_t)c * nv + col] = w[c];
                J[(size_t)(3 + c) * nv + col] = v[c] + t[c];
            }
        }
    }
    return VT_OK;
}

/* A correction onto the constraint manifold, x = -M^-1 C^T K^+ e, by the forward call's own stages
 * with y = 0 (minv mode 2): step 1 (positions, world poses for the loop ends), step 2 (the factors;
 * a'_i = 0), steps 3-7 with d = -e (K = C M^-1 C^T, its rank and minimum-norm solve, least squares
 * where e is outside K's range), step 8 (x = M^-1 C^T lambda). O(n + rows^3), serial, no allocation;
 * the dense reference's manifold step (integrate.c) computes the same.
 * how: POSED, where vt_kinematics has just run at d->q (vt_loop_rates: step 1 is not repeated, the
 * only way the projection calls it); AGAIN, a chord step of Gauss-Newton: the last correction's operator (its articulated
 * factors, H rows and K, at the q it ran at; K's solve redone, rows^3 / 3) on new errors, with the
 * poses of the current q in step 8: x = -M0^-1 C0^T K0^+ e, steps 6-8 only. For the iterations after
 * a small correction, where the operator's change, O(|dq|), only slows the convergence by that
 * factor; the data's passes must not have run since that correction (positions may).
 * FORWARD, the same chord with the last forward call's operator: that call's a'_i carry gravity,
 * velocity terms and loads, the correction's are zero (d->apr, and on modal bodies rho' and z in the
 * modal workspace, vt__modal_zero_accel_terms). */
enum { CORR_POSED, CORR_AGAIN, CORR_FORWARD };
static vt_status correction(const vt_model *m, vt_data *d, const double *e, double *x, int how, vt_error *err) {
    memset(d->tau_eff, 0, sizeof(double) * (size_t)m->nv);
    locked_modal(m, NULL, x);
    double *qdd = d->qdd, *acc = d->acc;
    d->qdd = x;
    d->acc = d->dyn_acc;
    d->minv = 2;
    d->proj_e = e;
    vt__factors_at_q(m, d, 0);
    vt_status st = VT_OK;
    if (how != CORR_POSED) {
        if (how == CORR_FORWARD) {
            memset(d->apr, 0, sizeof(double) * (size_t)m->nv);
            if (m->nmb) vt__modal_zero_accel_terms(m, d);
        }
        for (int i = 0; i < m->nrows; i++) d->dvec[i] = -e[i];
    } else {
        const int bad = vt__back_range(m, d, 0, m->n);
        if (bad >= 0) {
            const int i = m->scene_of_pass[bad];
            st = !vt__modal_mass_ok(m, d, bad)
                     ? vt__fail(err, VT_E_SINGULAR, "projection: body '%s': the modal mass matrix M_i(eta) is not positive definite",
                                m->body_name[i])
                     : vt__fail(err, VT_E_SINGULAR, "projection: joint '%s' (body '%s'): the articulated inertia is singular",
                                m->joint_name[i], m->body_name[i]);
        }
        if (st == VT_OK) st = vt__loop_ends(m, d, err);
        if (st == VT_OK) {
            for (int q = m->npath - 1; q >= 0; q--) vt__loop_h_body(m, d, m->path_bodies[q], 1);
            vt__loop_k_reduce(m, d);
        }
    }
    if (st == VT_OK) st = vt__loop_solve(m, d, err);
    if (st == VT_OK) {
        for (int q = 0; q < m->nfpath; q++) vt__loop_f_body(m, d, m->fpath_bodies[q]);
        vt__fwd_range(m, d, 0, m->n);
        if (how == CORR_POSED) vt__factors_at_q(m, d, 1); /* a chord's factors are not at d->q */
    }
    d->minv = 0;
    d->proj_e = NULL;
    d->qdd = qdd;
    d->acc = acc;
    for (int k = 0; st == VT_OK && k < m->nv; k++)
        if (!isfinite(x[k])) st = vt__fail(err, VT_E_NUMERIC, "projection: the correction is not finite");
    return st;
}
vt_status vt__constraint_correction_posed(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err) {
    return correction(m, d, e, x, CORR_POSED, err);
}
vt_status vt__constraint_correction_again(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err) {
    return correction(m, d, e, x, CORR_AGAIN, err);
}
vt_status vt__constraint_correction_after_forward(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err) {
    return correction(m, d, e, x, CORR_FORWARD, err);
}
