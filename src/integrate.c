/* Integrators: (q, v, t) => (q, v, t + T). The right-hand side is y = [q; v; W] with
 * q_dot = G(q) v, v_dot = vt_forward's qdd and W_dot the power of the applied forces minus the
 * dampers' (so that E - E0 - W is the energy drift). Semi-implicit Euler and RK4 are our own;
 * Dormand-Prince 5(4) is SUNDIALS' ARKODE (ERKStep) and the implicit method CVODE's BDF with a
 * dense Newton solver. */
#include "body_ops.h"
#include <arkode/arkode_erkstep.h>
#include <cvode/cvode.h>
#include <math.h>
#include <nvector/nvector_serial.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <lapacke.h>

struct vt_sim {
    const vt_model *m;
    vt_data *d;
    vt_sim_options o;
    double t, W;
    long steps, evals;
    int ny;
    double *y, *k1, *k2, *k3, *k4, *tmp;
    vt_error last;   /* the dynamics' error inside a SUNDIALS right-hand side */
    double dq0, dv0; /* the initial projection's corrections (max norms) */
    int failed;
    long steps_base;  /* steps taken before the last restart of the adaptive integrator */
    double t0;        /* fixed steps: the time the step grid starts from (0, or vt_sim_set_time's) */
    long kstep;       /* fixed steps: whole steps since t0 */
    long restarts;    /* restarts after the host changed the state or the time */
    double *qv_out;   /* the q and v this sim last wrote into the data: a change is the host's edit */
    double *y_int, t_int; /* DOPRI: its last accepted (internal) state and time */
    double *pp, *pm, *vs, *qs; /* symplectic Euler: momenta, v*, a shifted q */
    SUNContext ctx;
    N_Vector nv;
    void *mem;
    SUNMatrix A;
    SUNLinearSolver LS;
};

/* One mass-weighted least-squares correction onto the constraint manifold: with J = C^Gamma T
 * and H the mass matrix at the data's q, x = -H^-1 J^T (J H^-1 J^T)^+ e (minimum norm over K's
 * eigenvalues above the rank tolerance). Dense, O(nv^3), allocating: the reference that the O(n)
 * correction through the loop stage (vt__constraint_correction) is tested against. */
static vt_status manifold_step_dense(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err) {
    const int nv = m->nv, r = m->nrows;
    double *H = malloc(sizeof(double) * (size_t)nv * nv), *J = malloc(sizeof(double) * (size_t)r * nv);
    double *X = malloc(sizeof(double) * (size_t)nv * r), *K = malloc(sizeof(double) * (size_t)r * r);
    double *ev = malloc(sizeof(double) * (size_t)r), *mu = malloc(sizeof(double) * (size_t)r);
    vt_status st = VT_OK;
    if (!H || !J || !X || !K || !ev || !mu) { st = vt__fail(err, VT_E_NOMEM, "out of memory"); goto out; }
    if ((st = vt__mass_and_constraint_jacobian(m, d, H, J, err)) != VT_OK) goto out;
    for (int i = 0; i < nv; i++) /* X = J^T, then H^-1 J^T */
        for (int a = 0; a < r; a++) X[(size_t)i * r + a] = J[(size_t)a * nv + i];
    if (LAPACKE_dposv(LAPACK_ROW_MAJOR, 'L', nv, r, H, nv, X, r) != 0) {
        st = vt__fail(err, VT_E_SINGULAR, "projection: the mass matrix is singular");
        goto out;
    }
    for (int a = 0; a < r; a++)
        for (int c = 0; c < r; c++) {
            double s = 0;
            for (int i = 0; i < nv; i++) s += J[(size_t)a * nv + i] * X[(size_t)i * r + c];
            K[(size_t)a * r + c] = s;
        }
    if (LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'V', 'U', r, K, r, ev) != 0) { st = vt__fail(err, VT_E_NUMERIC, "projection: eigen-decomposition failed"); goto out; }
    double emax = 0;
    for (int i = 0; i < r; i++) emax = fmax(emax, fabs(ev[i]));
    for (int j = 0; j < r; j++) { /* mu = V diag(1/e) V^T e */
        double s = 0;
        for (int i = 0; i < r; i++) s += K[(size_t)i * r + j] * e[i];
        ev[j] = fabs(ev[j]) > m->rank_tol * emax ? s / ev[j] : 0;
    }
    for (int i = 0; i < r; i++) {
        double s = 0;
        for (int j = 0; j < r; j++) s += K[(size_t)i * r + j] * ev[j];
        mu[i] = s;
    }
    for (int i = 0; i < nv; i++) {
        double s = 0;
        for (int a = 0; a < r; a++) s += X[(size_t)i * r + a] * mu[a];
        x[i] = -s;
    }
out:
    free(H); free(J); free(X); free(K); free(ev); free(mu);
    return st;
}

/* positions by Gauss-Newton onto phi(q) = 0 (until |phi| <= 1e-12, or an iteration that does not
 * decrease it: the floor of rounding), then velocities onto phi_dot = J v = 0, each step
 * x = -H^-1 J^T K^+ e: through the loop stage (O(n) per iteration, no allocation: the data's pwork)
 * or, dense, by the reference; returns the largest corrections */
static vt_status project_with(const vt_model *m, vt_data *d, int dense, double *dq_out, double *dv_out, vt_error *err) {
    const int nv = m->nv, r = m->nrows;
    double *phi = d->pwork, *phidot = d->pwork + r, *x = d->pwork + 2 * r + 1;
    double dq = 0, dv = 0, e_prev = INFINITY;
    vt_status (*const correction)(const vt_model *, vt_data *, const double *, double *, vt_error *) =
        dense ? manifold_step_dense : vt__constraint_correction;
    vt_status st = VT_OK;
    for (int it = 0; it < 20 && st == VT_OK; it++) {
        vt_loop_rates(m, d, phi, phidot); /* phi_dot too: where the loop ends, it is that of the final q */
        double e = 0;
        for (int i = 0; i < r; i++) e = fmax(e, fabs(phi[i]));
        /* converged, or at the floor of rounding: an iteration that did not decrease |phi| */
        if (e <= 1e-12 || e >= e_prev) break;
        e_prev = e;
        st = correction(m, d, phi, x, err);
        if (st != VT_OK) break;
        for (int i = 0; i < nv; i++) dq = fmax(dq, fabs(x[i]));
        vt_integrate_q(m, d->q, x, 1.0);
        if (it == 19) vt_loop_rates(m, d, NULL, phidot);
    }
    if (st == VT_OK) {
        st = correction(m, d, phidot, x, err);
        for (int i = 0; st == VT_OK && i < nv; i++) { d->v[i] += x[i]; dv = fmax(dv, fabs(x[i])); }
    }
    if (dq_out) *dq_out = dq;
    if (dv_out) *dv_out = dv;
    return st;
}
static vt_status project(const vt_model *m, vt_data *d, double *dq_out, double *dv_out, vt_error *err) {
    return project_with(m, d, 0, dq_out, dv_out, err);
}

vt_status vt_project_state(const vt_model *m, vt_data *d, int dense, double *dq, double *dv, vt_error *err) {
    if (!m || !d) return vt__fail(err, VT_E_INPUT, "vt_project_state: NULL %s", m ? "data" : "model");
    if (d->m != m) return vt__fail(err, VT_E_INPUT, "vt_project_state: the data was made for another model");
    if (dq) *dq = 0;
    if (dv) *dv = 0;
    if (!m->nloops || !(m->plan & VT_EFFECT_LOOPS)) return VT_OK;
    return project_with(m, d, dense != 0, dq, dv, err);
}

/* the power of the non-conservative forces: applied joint forces and body loads minus dampers */
static double power(const vt_model *m, vt_data *d) {
    double P = 0;
    if (m->plan & VT_EFFECT_APPLIED) {
        for (int k = 0; k < m->nv; k++) P += d->tau[k] * d->v[k];
        for (int a = 0; a < m->napplied; a++) { /* F . v_com + T . omega, in body axes */
            const vt_applied *A = &m->applied[a];
            const double *E = d->Ew + 9 * A->body, *v = d->vel + 6 * A->body, *c = m->com + 3 * A->body;
            double F[3], T[3], t[3];
            m3t_mulv(E, A->force, F);
            m3t_mulv(E, A->torque, T);
            v3_cross(v + 3, c, t);
            P += F[0] * (v[0] + t[0]) + F[1] * (v[1] + t[1]) + F[2] * (v[2] + t[2]) + v3_dot(T, v + 3);
        }
    }
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s = 0; s < m->nsprings; s++) P -= m->springs[s].d * d->v[m->springs[s].v] * d->v[m->springs[s].v];
    P += d->cb_power; /* the host's callback forces (zero when there is none) */
    for (int i = 0; i < m->nmb; i++) { /* modal bodies: Dee's dissipation; locked ones do not move */
        const vt_mbody *B = &m->mb[i];
        const double *ed = d->v + B->eta_v;
        if (m->flex_locked) {
            if (m->plan & VT_EFFECT_APPLIED)
                for (int k = 0; k < B->nm; k++) P -= d->tau[B->eta_v + k] * ed[k];
            continue;
        }
        if (!(m->plan & VT_EFFECT_SPRINGS)) continue;
        for (int a = 0; a < B->nm; a++)
            for (int c = 0; c < B->nm; c++) P -= ed[a] * B->Dee[a * B->nm + c] * ed[c];
    }
    return P;
}

/* ydot = f(t, y); 0 or an error */
static vt_status rhs(vt_sim *s, double t, const double *y, double *yd, vt_error *err) {
    const vt_model *m = s->m;
    vt_data *d = s->d;
    d->time = t;
    memcpy(d->q, y, sizeof(double) * (size_t)m->nq);
    memcpy(d->v, y + m->nq, sizeof(double) * (size_t)m->nv);
    vt_status st = vt_forward(m, d, err);
    s->evals++;
    if (st != VT_OK) return st;
    vt_qdot(m, d->q, d->v, yd);
    memcpy(yd + m->nq, d->qdd, sizeof(double) * (size_t)m->nv);
    if (!(m->plan & VT_EFFECT_VELOCITY) || m->napplied) vt_kinematics(m, d); /* velocities for the power */
    yd[m->nq + m->nv] = power(m, d);
    return VT_OK;
}

/* SUNDIALS reports through our status and message, never on stderr (the library does not print) */
static void sun_quiet(int code, const char *module, const char *function, char *msg, void *user) {
    (void)code; (void)module; (void)function; (void)msg; (void)user;
}

static int sun_rhs(sunrealtype t, N_Vector y, N_Vector yd, void *user) {
    vt_sim *s = user;
    vt_status st = rhs(s, t, N_VGetArrayPointer(y), N_VGetArrayPointer(yd), &s->last);
    if (st == VT_OK) return 0;
    s->failed = 1;
    /* a trial stage outside where the model holds (a modal mass no longer positive definite, a
     * non-finite result): recoverable, the solver retries with a smaller step and reports the last
     * reason if it cannot get past */
    return st == VT_E_SINGULAR || st == VT_E_NUMERIC ? 1 : -1;
}

void vt_sim_free(vt_sim *s) {
    if (!s) return;
    if (s->mem) {
        if (s->o.method == VT_INT_DOPRI5) ERKStepFree(&s->mem);
        else CVodeFree(&s->mem);
    }
    if (s->LS) SUNLinSolFree(s->LS);
    if (s->A) SUNMatDestroy(s->A);
    if (s->nv) N_VDestroy(s->nv);
    if (s->ctx) SUNContext_Free(&s->ctx);
    free(s->y); free(s->k1); free(s->k2); free(s->k3); free(s->k4); free(s->tmp); free(s->y_int); free(s->qv_out);
    free(s->pp); free(s->pm); free(s->vs); free(s->qs);
    free(s);
}

vt_sim *vt_sim_create(const vt_model *m, vt_data *d, const vt_sim_options *o, vt_error *err) {
    if (o->method == VT_INT_SYMPLECTIC && ((m->plan & VT_EFFECT_LOOPS) || (m->plan & VT_EFFECT_FLEX))) {
        vt__fail(err, VT_E_UNSUPPORTED, "simulate: symplectic-euler handles rigid trees without loops");
        return NULL;
    }
    const int fixed = o->method == VT_INT_EULER || o->method == VT_INT_RK4 || o->method == VT_INT_SYMPLECTIC;
    if (fixed && !(o->dt > 0 && isfinite(o->dt))) {
        vt__fail(err, VT_E_INPUT, "simulate: dt must be a finite number > 0 (got %g)", o->dt);
        return NULL;
    }
    if (!fixed && (!(o->rtol > 0 && o->rtol < 1) || !(o->atol > 0 && isfinite(o->atol)) || !(o->dt >= 0 && isfinite(o->dt)))) {
        vt__fail(err, VT_E_INPUT, "simulate: rtol must be in (0, 1), atol > 0 and the first step dt >= 0 (got rtol %g, atol %g, dt %g)",
                 o->rtol, o->atol, o->dt);
        return NULL;
    }
    vt_sim *s = calloc(1, sizeof *s);
    if (!s) { vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    s->m = m;
    s->d = d;
    s->o = *o;
    s->ny = m->nq + m->nv + 1;
    size_t n = (size_t)s->ny;
    s->y = calloc(n, sizeof(double)); s->k1 = calloc(n, sizeof(double)); s->k2 = calloc(n, sizeof(double));
    s->k3 = calloc(n, sizeof(double)); s->k4 = calloc(n, sizeof(double)); s->tmp = calloc(n, sizeof(double));
    s->y_int = calloc(n, sizeof(double));
    s->qv_out = calloc(n, sizeof(double));
    if (o->method == VT_INT_SYMPLECTIC) {
        s->pp = calloc((size_t)m->nv + 1, sizeof(double));
        s->pm = calloc((size_t)m->nv + 1, sizeof(double));
        s->vs = calloc((size_t)m->nv + 1, sizeof(double));
        s->qs = calloc((size_t)m->nq + 1, sizeof(double));
        if (!s->pp || !s->pm || !s->vs || !s->qs) { vt_sim_free(s); vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    }
    if (!s->y || !s->k1 || !s->k2 || !s->k3 || !s->k4 || !s->tmp || !s->y_int || !s->qv_out) { vt_sim_free(s); vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    vt_data_set_baumgarte(d, o->stabilization == 1 ? o->alpha : 0, o->stabilization == 1 ? o->beta : 0);
    if (o->stabilization == 2 && m->nloops) { /* the initial state onto the manifold first */
        if (project(m, d, &s->dq0, &s->dv0, err) != VT_OK) { vt_sim_free(s); return NULL; }
    }
    memcpy(s->y, d->q, sizeof(double) * (size_t)m->nq);
    memcpy(s->y + m->nq, d->v, sizeof(double) * (size_t)m->nv);
    memcpy(s->qv_out, s->y, sizeof(double) * (size_t)(m->nq + m->nv));
    if (o->method == VT_INT_DOPRI5 || o->method == VT_INT_BDF) {
        if (SUNContext_Create(NULL, &s->ctx) != 0 || !(s->nv = N_VNew_Serial(s->ny, s->ctx))) {
            vt_sim_free(s);
            vt__fail(err, VT_E_NOMEM, "simulate: SUNDIALS could not start");
            return NULL;
        }
        memcpy(N_VGetArrayPointer(s->nv), s->y, sizeof(double) * n);
        memcpy(s->y_int, s->y, sizeof(double) * n);
        int flag;
        if (o->method == VT_INT_DOPRI5) {
            s->mem = ERKStepCreate(sun_rhs, 0.0, s->nv, s->ctx);
            flag = s->mem ? ERKStepSetTableNum(s->mem, ARKODE_DORMAND_PRINCE_7_4_5) : -1;
            if (!flag) flag = ERKStepSStolerances(s->mem, o->rtol, o->atol);
            if (!flag) flag = ERKStepSetUserData(s->mem, s);
            if (!flag) flag = ERKStepSetErrHandlerFn(s->mem, sun_quiet, NULL);
            if (!flag) flag = ERKStepSetMaxNumSteps(s->mem, 100000000L);
            if (!flag && o->dt > 0) flag = ERKStepSetInitStep(s->mem, o->dt);
        } else {
            s->mem = CVodeCreate(CV_BDF, s->ctx);
            flag = s->mem ? CVodeInit(s->mem, sun_rhs, 0.0, s->nv) : -1;
            if (!flag) flag = CVodeSStolerances(s->mem, o->rtol, o->atol);
            if (!flag) flag = CVodeSetUserData(s->mem, s);
            if (!flag) flag = CVodeSetErrHandlerFn(s->mem, sun_quiet, NULL);
            if (!flag) flag = CVodeSetMaxNumSteps(s->mem, 100000000L);
            if (!flag && o->dt > 0) flag = CVodeSetInitStep(s->mem, o->dt);
            if (!flag) {
                s->A = SUNDenseMatrix(s->ny, s->ny, s->ctx);
                s->LS = s->A ? SUNLinSol_Dense(s->nv, s->A, s->ctx) : NULL;
                flag = s->LS ? CVodeSetLinearSolver(s->mem, s->LS, s->A) : -1;
            }
        }
        if (flag) {
            vt_sim_free(s);
            vt__fail(err, VT_E_INPUT, "simulate: the integrator could not be set up (SUNDIALS flag %d)", flag);
            return NULL;
        }
    }
    return s;
}

/* p = M(q) v at the data's (q, v), by Newton-Euler without H (vt_mass_matrix_mul; O(n)) */
static void momentum(const vt_model *m, vt_data *d, double *p) { (void)vt_mass_matrix_mul(m, d, d->v, p); }

/* One step of semi-implicit Euler in the momenta (symplectic for a q-dependent mass matrix):
 *   p_{n+1} = p_n + h p_dot(q_n, v*),  v* = M(q_n)^-1 p_{n+1},  q_{n+1} = q_n (+) h v*,
 * with p_dot = M v_dot + M_dot v (the equations of motion, dampers and applied forces included).
 * Since v_n = M(q_n)^-1 p_n: v* = v_n + h a2(v*), a2 = M^-1 (M v_dot + M_dot v*) = the forward
 * dynamics at (q_n, v*) with M_dot v* added as a generalized force, by fixed-point sweeps. M_dot v
 * by central differences of M(q (+) e v) v (O(n) momentum passes); sweeps until v* settles. Then v_{n+1} = M(q_{n+1})^-1 p_{n+1}
 * as the difference of two forward dynamics. */
static vt_status symplectic_step(vt_sim *s, double h, vt_error *err) {
    const vt_model *m = s->m;
    vt_data *d = s->d;
    d->time = s->t;
    const int nq = m->nq, nv = m->nv;
    double *q = s->y, *v = s->y + nq, *vs = s->vs;
    memcpy(vs, v, sizeof(double) * (size_t)nv);
    vt_status st = VT_OK;
    /* the sweeps contract by about h |d a2 / d v*| each; they run until v* settles (to 1e-12 of its
     * size, or to the noise of the differences for M_dot, 1e-6, where they stop contracting), and a
     * step whose sweeps stall or diverge above that is refused by name: a long thin body on a
     * spherical joint (M^-1 M_dot large) needs a small step here, where rk4 or euler do not */
    double prev = INFINITY, dmax = INFINITY, smax = 0;
    int settled = 0, it = 0;
    for (; it < 40 && st == VT_OK && !settled; it++) {
        double vmax = 0;
        for (int k = 0; k < nv; k++) vmax = fmax(vmax, fabs(vs[k]));
        const double e = vmax > 0 ? 1e-5 / vmax : 0;
        memset(s->tmp, 0, sizeof(double) * (size_t)nv);
        if (e > 0) { /* M_dot v* = (M(q (+) e v*) - M(q (-) e v*)) v* / 2e */
            for (int sg = -1; sg <= 1; sg += 2) {
                memcpy(s->qs, q, sizeof(double) * (size_t)nq);
                vt_integrate_q(m, s->qs, vs, sg * e);
                memcpy(d->q, s->qs, sizeof(double) * (size_t)nq);
                memcpy(d->v, vs, sizeof(double) * (size_t)nv);
                momentum(m, d, sg > 0 ? s->pp : s->pm);
            }
            for (int k = 0; k < nv; k++) s->tmp[k] = (s->pp[k] - s->pm[k]) / (2 * e);
        }
        memcpy(d->q, q, sizeof(double) * (size_t)nq);
        memcpy(d->v, vs, sizeof(double) * (size_t)nv);
        d->tau_extra = s->tmp;
        st = vt_forward(m, d, err);
        d->tau_extra = NULL;
        s->evals++;
        if (st != VT_OK) break;
        dmax = 0;
        smax = 0;
        for (int k = 0; k < nv; k++) {
            const double x = v[k] + h * d->qdd[k];
            dmax = fmax(dmax, fabs(x - vs[k]));
            smax = fmax(smax, fabs(x));
            vs[k] = x;
        }
        settled = it > 0 && dmax <= 1e-12 * (1 + smax);
        if (!settled && it >= 2 && dmax > 0.9 * prev) { /* no longer contracting: */
            settled = dmax <= 1e-6 * (1 + smax); /* at the noise of M_dot's differences, or */
            break;                                /* stalled or diverging */
        }
        prev = dmax;
    }
    if (st != VT_OK) return st;
    if (!settled && dmax > 1e-6 * (1 + smax))
        return vt__fail(err, VT_E_NUMERIC,
                        "simulate: symplectic-euler: the fixed-point iteration for the step's velocity does not converge at "
                        "t = %.9g (the change %.3g after %d sweeps): the step is too large for this system; reduce dt or use "
                        "rk4 or euler",
                        s->t, dmax, it);
    /* the work of the non-conservative forces over the step, at (q_n, v*) */
    memcpy(d->v, vs, sizeof(double) * (size_t)nv);
    if (!(m->plan & VT_EFFECT_VELOCITY) || m->napplied) vt_kinematics(m, d);
    s->W += h * power(m, d);
    /* p_{n+1} = M(q_n) v*, q_{n+1} = q_n (+) h v*, v_{n+1} = M(q_{n+1})^-1 p_{n+1} */
    momentum(m, d, s->pp);
    vt_integrate_q(m, q, vs, h);
    memcpy(d->q, q, sizeof(double) * (size_t)nq);
    memcpy(d->v, vs, sizeof(double) * (size_t)nv);
    momentum(m, d, s->pm);
    for (int k = 0; k < nv; k++) s->tmp[k] = s->pp[k] - s->pm[k]; /* p_{n+1} - M(q_{n+1}) v* */
    if ((st = vt_forward(m, d, err)) != VT_OK) return st;
    memcpy(s->k1, d->qdd, sizeof(double) * (size_t)nv);
    d->tau_extra = s->tmp;
    st = vt_forward(m, d, err);
    d->tau_extra = NULL;
    s->evals += 2;
    if (st != VT_OK) return st;
    for (int k = 0; k < nv; k++) v[k] = vs[k] + (d->qdd[k] - s->k1[k]);
    return VT_OK;
}

static vt_status diverged(vt_sim *s, vt_error *err) {
    for (int k = 0; k < s->m->nq + s->m->nv; k++)
        if (!isfinite(s->y[k]))
            return vt__fail(err, VT_E_NUMERIC, "simulate: the integration diverged at t = %.9g (a non-finite state)", s->t);
    return VT_OK;
}

static int fixed_step(const vt_sim *s) {
    return s->o.method == VT_INT_EULER || s->o.method == VT_INT_RK4 || s->o.method == VT_INT_SYMPLECTIC;
}

/* the adaptive integrator starts again from s->y at s->t (its history, step size and order are
 * dropped; the step count carries on) */
static void restart_adaptive(vt_sim *s) {
    if (fixed_step(s)) return;
    memcpy(N_VGetArrayPointer(s->nv), s->y, sizeof(double) * (size_t)s->ny);
    s->steps_base = s->steps;
    if (s->o.method == VT_INT_DOPRI5) {
        ERKStepReInit(s->mem, sun_rhs, s->t, s->nv);
        memcpy(s->y_int, s->y, sizeof(double) * (size_t)s->ny);
        s->t_int = s->t;
    } else CVodeReInit(s->mem, s->t, s->nv);
}

/* The host may change q and v between calls (a teleport, a reset, an impulse): what the data holds
 * now, where it differs from what this sim wrote, is the state to go on from. */
static void adopt_edits(vt_sim *s) {
    if (!memcmp(s->qv_out, s->d->q, sizeof(double) * (size_t)s->m->nq) &&
        !memcmp(s->qv_out + s->m->nq, s->d->v, sizeof(double) * (size_t)s->m->nv))
        return;
    memcpy(s->y, s->d->q, sizeof(double) * (size_t)s->m->nq);
    memcpy(s->y + s->m->nq, s->d->v, sizeof(double) * (size_t)s->m->nv);
    s->restarts++;
    restart_adaptive(s);
}

/* the data holds the state at s->t, and the sim remembers what it wrote */
static void write_back(vt_sim *s) {
    const int nq = s->m->nq, nv = s->m->nv;
    memcpy(s->d->q, s->y, sizeof(double) * (size_t)nq);
    vt__normalise_quaternions(s->m, s->d->q);
    memcpy(s->d->v, s->y + nq, sizeof(double) * (size_t)nv);
    memcpy(s->qv_out, s->d->q, sizeof(double) * (size_t)nq);
    memcpy(s->qv_out + nq, s->d->v, sizeof(double) * (size_t)nv);
}

vt_status vt_sim_advance(vt_sim *s, double t_out, vt_error *err) {
    if (!s) return vt__fail(err, VT_E_INPUT, "vt_sim_advance: NULL sim");
    const vt_model *m = s->m;
    const int ny = s->ny, nq = m->nq, nv = m->nv;
    vt_status st = VT_OK;
    char msg[900];
    adopt_edits(s);
    if (fixed_step(s)) {
        /* whole steps since t0 counted as integers (summing h drifts and leaves slivers), then a
         * partial one */
        const double whole = floor((t_out - s->t0) / s->o.dt + 1e-9);
        if (!(whole < VT_MAX_STEPS) || !isfinite(t_out))
            return vt__fail(err, VT_E_INPUT, "simulate: t = %g at dt = %g is %.3g steps (at most %.0e)", t_out, s->o.dt, whole,
                            VT_MAX_STEPS);
        long target = (long)whole;
        while (s->kstep < target || s->t < t_out - 1e-9 * s->o.dt) {
            /* a whole step to the next point of the grid (from an earlier partial step: the rest of
             * it), or the partial step to t_out */
            const int whole_step = s->kstep < target;
            const double grid = s->t0 + (double)s->kstep * s->o.dt;
            double h = !whole_step ? t_out - s->t : s->t == grid ? s->o.dt : grid + s->o.dt - s->t;
            if (s->o.method == VT_INT_SYMPLECTIC) {
                if ((st = symplectic_step(s, h, err)) != VT_OK) break;
            } else if (s->o.method == VT_INT_EULER) { /* v_{n+1} = v_n + h a(q_n, v_n); q_{n+1} = q_n (+) h v_{n+1} */
                if ((st = rhs(s, s->t, s->y, s->k1, err)) != VT_OK) break;
                for (int k = 0; k < nv; k++) s->y[nq + k] += h * s->k1[nq + k];
                vt_integrate_q(m, s->y, s->y + nq, h);
                s->W += h * s->k1[nq + nv];
            } else {
                double *k[4] = {s->k1, s->k2, s->k3, s->k4};
                const double c[4] = {0, 0.5, 0.5, 1};
                for (int i = 0; i < 4 && st == VT_OK; i++) {
                    for (int j = 0; j < ny; j++) s->tmp[j] = s->y[j] + (i ? c[i] * h * k[i - 1][j] : 0);
                    st = rhs(s, s->t + c[i] * h, s->tmp, k[i], err);
                }
                if (st != VT_OK) break;
                for (int j = 0; j < ny; j++) s->y[j] += h / 6 * (k[0][j] + 2 * k[1][j] + 2 * k[2][j] + k[3][j]);
                s->W = s->y[nq + nv];
                vt__normalise_quaternions(m, s->y);
            }
            s->steps++;
            if (whole_step) s->kstep++;
            s->t = whole_step ? s->t0 + (double)s->kstep * s->o.dt : t_out;
            if (s->o.stabilization == 2 && m->nloops) { /* onto the manifold after every step */
                memcpy(s->d->q, s->y, sizeof(double) * (size_t)nq);
                memcpy(s->d->v, s->y + nq, sizeof(double) * (size_t)nv);
                if ((st = project(m, s->d, NULL, NULL, err)) != VT_OK) break;
                memcpy(s->y, s->d->q, sizeof(double) * (size_t)nq);
                memcpy(s->y + nq, s->d->v, sizeof(double) * (size_t)nv);
            }
            if ((st = diverged(s, err)) != VT_OK) break;
        }
        if (st != VT_OK && st != VT_E_NUMERIC) {
            snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
            st = vt__fail(err, st, "simulate: the step at t = %.9g failed: %s", s->t, msg);
        }
    } else {
        double tr = s->t;
        int flag;
        if (s->o.method == VT_INT_DOPRI5) {
            /* one internal step at a time until t_out is passed, keeping the last accepted state, then
             * the dense output at t_out (steps are not cut at output times). When a stage steps
             * outside where the model holds (a too long trial step on a stiff system: a modal mass no
             * longer positive definite), ERKStep cannot shrink that step itself: we restart from the
             * last accepted state with a quarter of the last step. */
            double *keep = s->y_int, tin = s->t_int;
            int restarts = 0;
            flag = 0;
            while (tin < t_out) {
                s->failed = 0;
                s->last.code = VT_OK;
                double tn;
                flag = ERKStepEvolve(s->mem, t_out, s->nv, &tn, ARK_ONE_STEP);
                long ns = 0;
                ERKStepGetNumSteps(s->mem, &ns);
                s->steps = s->steps_base + ns;
                if (flag >= 0) {
                    tin = tn;
                    memcpy(keep, N_VGetArrayPointer(s->nv), sizeof(double) * (size_t)ny);
                    continue;
                }
                if (!s->failed || s->last.code == VT_OK || ++restarts > 50) break;
                double h = 0;
                ERKStepGetLastStep(s->mem, &h);
                if (!(h > 0)) ERKStepGetCurrentStep(s->mem, &h);
                if (!(h > 0)) h = s->o.dt > 0 ? s->o.dt : 1e-3;
                s->steps_base = s->steps;
                memcpy(N_VGetArrayPointer(s->nv), keep, sizeof(double) * (size_t)ny);
                if (ERKStepReInit(s->mem, sun_rhs, tin, s->nv) != 0 || ERKStepSetInitStep(s->mem, h / 4) != 0) break;
            }
            s->t_int = tin;
            if (flag >= 0 && tin > t_out) {
                if (ERKStepGetDky(s->mem, t_out, 0, s->nv) != 0) memcpy(N_VGetArrayPointer(s->nv), keep, sizeof(double) * (size_t)ny);
                else tr = t_out;
            } else {
                memcpy(N_VGetArrayPointer(s->nv), keep, sizeof(double) * (size_t)ny);
                tr = tin;
            }
        } else {
            flag = CVode(s->mem, t_out, s->nv, &tr, CV_NORMAL);
            long ns = 0;
            CVodeGetNumSteps(s->mem, &ns);
            s->steps = s->steps_base + ns;
        }
        memcpy(s->y, N_VGetArrayPointer(s->nv), sizeof(double) * (size_t)ny);
        s->W = s->y[nq + nv];
        if (flag < 0) {
            s->t = tr;
            if (s->failed && s->last.code != VT_OK) st = vt__fail(err, s->last.code, "simulate: the step at t = %.9g failed: %s", tr, s->last.msg);
            else st = vt__fail(err, VT_E_NUMERIC, "simulate: the integrator failed at t = %.9g (SUNDIALS flag %d: %s)", tr, flag,
                               flag == -3 || flag == -4 ? "the error test or the corrector failed repeatedly: stiff or diverging" : "see SUNDIALS");
        } else {
            s->t = tr;
            st = diverged(s, err);
            if (st == VT_OK && s->o.stabilization == 2 && m->nloops) { /* at each output time, then restart */
                memcpy(s->d->q, s->y, sizeof(double) * (size_t)nq);
                memcpy(s->d->v, s->y + nq, sizeof(double) * (size_t)nv);
                if ((st = project(m, s->d, NULL, NULL, err)) == VT_OK) {
                    memcpy(s->y, s->d->q, sizeof(double) * (size_t)nq);
                    memcpy(s->y + nq, s->d->v, sizeof(double) * (size_t)nv);
                    restart_adaptive(s);
                }
            }
        }
    }
    write_back(s);
    return st;
}

vt_status vt_sim_step(vt_sim *s, vt_error *err) {
    if (!s) return vt__fail(err, VT_E_INPUT, "vt_sim_step: NULL sim");
    if (fixed_step(s)) { /* to the next point of the step grid */
        adopt_edits(s);
        return vt_sim_advance(s, s->t0 + (double)(s->kstep + 1) * s->o.dt, err);
    }
    /* one internal step of the adaptive method, from its own last state */
    adopt_edits(s);
    const vt_model *m = s->m;
    const int ny = s->ny;
    double tr = s->t;
    int flag;
    s->failed = 0;
    s->last.code = VT_OK;
    if (s->o.method == VT_INT_DOPRI5) {
        memcpy(N_VGetArrayPointer(s->nv), s->y_int, sizeof(double) * (size_t)ny);
        flag = ERKStepEvolve(s->mem, s->t_int + 1e9, s->nv, &tr, ARK_ONE_STEP);
        long ns = 0;
        ERKStepGetNumSteps(s->mem, &ns);
        s->steps = s->steps_base + ns;
        if (flag >= 0) {
            memcpy(s->y_int, N_VGetArrayPointer(s->nv), sizeof(double) * (size_t)ny);
            s->t_int = tr;
        }
    } else {
        flag = CVode(s->mem, s->t + 1e9, s->nv, &tr, CV_ONE_STEP);
        long ns = 0;
        CVodeGetNumSteps(s->mem, &ns);
        s->steps = s->steps_base + ns;
    }
    vt_status st = VT_OK;
    if (flag < 0) {
        if (s->failed && s->last.code != VT_OK) st = vt__fail(err, s->last.code, "simulate: the step at t = %.9g failed: %s", s->t, s->last.msg);
        else st = vt__fail(err, VT_E_NUMERIC, "simulate: the integrator failed at t = %.9g (SUNDIALS flag %d)", s->t, flag);
        return st; /* the data keeps the last state reached */
    }
    memcpy(s->y, N_VGetArrayPointer(s->nv), sizeof(double) * (size_t)ny);
    s->W = s->y[m->nq + m->nv];
    s->t = tr;
    st = diverged(s, err);
    if (st == VT_OK && s->o.stabilization == 2 && m->nloops) {
        write_back(s);
        if ((st = project(m, s->d, NULL, NULL, err)) == VT_OK) {
            memcpy(s->y, s->d->q, sizeof(double) * (size_t)m->nq);
            memcpy(s->y + m->nq, s->d->v, sizeof(double) * (size_t)m->nv);
            restart_adaptive(s);
        }
    }
    write_back(s);
    return st;
}

vt_status vt_sim_set_time(vt_sim *s, double t, vt_error *err) {
    if (!s) return vt__fail(err, VT_E_INPUT, "vt_sim_set_time: NULL sim");
    if (!isfinite(t)) return vt__fail(err, VT_E_INPUT, "vt_sim_set_time: t must be finite (got %g)", t);
    adopt_edits(s);
    s->t = s->t0 = t;
    s->kstep = 0;
    s->restarts++;
    restart_adaptive(s);
    return VT_OK;
}

/* the checkpoint: [t, t0, W, kstep, steps, evaluations, restarts, last step, y (nq + nv + 1)]; the
 * integers are exact as doubles (< 2^53) */
#define VT_SIM_HEAD 8
int vt_sim_state_size(const vt_sim *s) { return s ? VT_SIM_HEAD + s->ny : 0; }

vt_status vt_sim_save(const vt_sim *s, double *buf) {
    if (!s || !buf) return VT_E_INPUT;
    double h = 0;
    if (s->o.method == VT_INT_DOPRI5) ERKStepGetLastStep(s->mem, &h);
    else if (s->o.method == VT_INT_BDF) CVodeGetLastStep(s->mem, &h);
    const double head[VT_SIM_HEAD] = {s->t, s->t0, s->W, (double)s->kstep, (double)s->steps, (double)s->evals,
                                      (double)s->restarts, h};
    memcpy(buf, head, sizeof head);
    memcpy(buf + VT_SIM_HEAD, s->y, sizeof(double) * (size_t)s->ny);
    return VT_OK;
}

vt_status vt_sim_load(vt_sim *s, const double *buf, vt_error *err) {
    if (!s || !buf) return vt__fail(err, VT_E_INPUT, "vt_sim_load: NULL %s", s ? "state" : "sim");
    for (int k = 0; k < VT_SIM_HEAD + s->ny; k++)
        if (!isfinite(buf[k])) return vt__fail(err, VT_E_INPUT, "vt_sim_load: entry %d is not finite", k);
    if (buf[3] < 0 || buf[4] < 0 || buf[5] < 0 || buf[6] < 0 || buf[3] >= VT_MAX_STEPS || buf[4] >= VT_MAX_STEPS ||
        buf[5] >= VT_MAX_STEPS || buf[6] >= VT_MAX_STEPS || buf[7] < 0)
        return vt__fail(err, VT_E_INPUT, "vt_sim_load: the counts are not those of a saved state");
    s->t = buf[0];
    s->t0 = buf[1];
    s->W = buf[2];
    s->kstep = (long)buf[3];
    s->steps = (long)buf[4];
    s->evals = (long)buf[5];
    s->restarts = (long)buf[6];
    memcpy(s->y, buf + VT_SIM_HEAD, sizeof(double) * (size_t)s->ny);
    write_back(s); /* the data as the run that saved it had it */
    if (!fixed_step(s)) {
        restart_adaptive(s);
        s->steps = (long)buf[4]; /* restart_adaptive keeps the count as the base */
        s->steps_base = s->steps;
        if (buf[7] > 0) {
            if (s->o.method == VT_INT_DOPRI5) ERKStepSetInitStep(s->mem, buf[7]);
            else CVodeSetInitStep(s->mem, buf[7]);
        }
    }
    return VT_OK;
}

long vt_sim_restarts(const vt_sim *s) { return s ? s->restarts : 0; }

void vt_sim_options_init(vt_sim_options *o) {
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->method = VT_INT_RK4;
    o->dt = 1e-3;
    o->rtol = 1e-8;
    o->atol = 1e-10;
    o->stabilization = 0;
    o->alpha = o->beta = 10;
}

double vt_sim_time(const vt_sim *s) { return s->t; }
long vt_sim_steps(const vt_sim *s) { return s->steps; }
long vt_sim_evaluations(const vt_sim *s) { return s->evals; }
double vt_sim_work(const vt_sim *s) { return s->W; }
void vt_sim_initial_correction(const vt_sim *s, double *dq, double *dv) { *dq = s->dq0; *dv = s->dv0; }

double vt_sim_output_grid(const vt_sim_options *o, double t_end, double output_dt, int *every, double *h_out) {
    const int fixed = o->method != VT_INT_DOPRI5 && o->method != VT_INT_BDF;
    if (*every < 1) *every = 1;
    if (output_dt > 0) *every = fixed ? (int)fmax(1, fmin(1e9, round(output_dt / o->dt))) : 1;
    double h = output_dt > 0 && !fixed ? output_dt : o->dt * *every;
    if (!fixed) h = fmax(h, 1e-12);
    *h_out = h;
    return ceil(t_end / h - 1e-9);
}
