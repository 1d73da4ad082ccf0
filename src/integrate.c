/* Integrators: (q, v, t) => (q, v, t + T). The right-hand side is y = [q; v; W] with
 * q_dot = G(q) v, v_dot = vt_forward's qdd and W_dot the power of the applied forces minus the
 * dampers' (so that E - E0 - W is the energy drift). Semi-implicit Euler and RK4 are our own;
 * Dormand-Prince 5(4) is SUNDIALS' ARKODE (ERKStep) and the implicit method CVODE's BDF, whose
 * Newton solves are dense (a Jacobian by differences) for small systems and matrix-free GMRES with
 * an articulated-body preconditioner for large ones. */
#include "body_ops.h"
#include <arkode/arkode_erkstep.h>
#include <cvode/cvode.h>
#include <float.h>
#include <math.h>
#include <nvector/nvector_serial.h>
#include "nvec.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunlinsol/sunlinsol_spgmr.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>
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
    int lsolver;          /* BDF: VT_LS_DENSE or VT_LS_GMRES */
    double *arm, *pw;     /* GMRES's preconditioner: the armature (nv, pass order); w, delta (nv), G z (nq) */
    SUNNonlinearSolver fp; /* symplectic Euler: v* = v_n + h a2(v*) by Anderson-accelerated fixed point */
    N_Vector fpv;
    double fp_h, fp_best, fp_dmax, fp_smax; /* the step; the smallest change so far, the last, v*'s size */
    int fp_it, fp_best_it;
    vt_status fp_st;
    vt_error *fp_err;
    int stiff;            /* the model has springs or modal stiffness for the preconditioner to shift by */
    long proj[2];         /* projection's corrections after steps: full ones, chord steps */
};

/* One mass-weighted least-squares correction onto the constraint manifold: with J = C^Gamma T
 * and H the mass matrix at the data's q, x = -H^-1 J^T (J H^-1 J^T)^+ e (minimum norm over K's
 * eigenvalues above the rank tolerance). Dense, O(nv^3), allocating: the reference that the O(n)
 * correction through the loop stage (vt__constraint_correction_posed) is tested against. */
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

/* what |phi| can be driven to: 1e-12, or 64 ulp of the largest world coordinate on the loops' paths
 * where that is more (world positions carry rounding that grows with the distance from the origin:
 * a straight 10^5-body chain, 6.6 km long, bottoms out at 1e-11 to 4e-11 and Gauss-Newton steps below
 * that only stir the noise, two or three wasted iterations a step) */
static double phi_floor(const vt_model *m, const vt_data *d) {
    double R = 0;
    for (int p = 0; p < m->npath; p++) {
        const double *r = d->rw + 3 * m->path_bodies[p];
        R = fmax(R, fmax(fabs(r[0]), fmax(fabs(r[1]), fabs(r[2]))));
    }
    return fmax(1e-12, 64 * DBL_EPSILON * R);
}

/* positions by Gauss-Newton onto phi(q) = 0 (until |phi| is at phi_floor, or an iteration that does
 * not decrease it), then velocities onto phi_dot = J v = 0, each step
 * x = -H^-1 J^T K^+ e: through the loop stage (O(n) per iteration, no allocation: the data's pwork;
 * once a correction is small, the next ones with its operator) or, dense, by the reference; returns
 * the largest corrections. after_forward: the data's factors are a vt_forward's at a q near d->q (an
 * integrator's last stage), so the first step can be a chord step with them. */
static vt_status project_with(const vt_model *m, vt_data *d, int dense, int after_forward, long counts[2], double *dq_out,
                              double *dv_out, vt_error *err) {
    const int nv = m->nv, r = m->nrows;
    double *phi = d->pwork, *phidot = d->pwork + r, *x = d->pwork + 2 * r + 1;
    double dq = 0, dv = 0, e_prev = INFINITY, floor = 1e-12;
    vt_status (*const correction)(const vt_model *, vt_data *, const double *, double *, vt_error *) =
        dense ? manifold_step_dense : vt__constraint_correction_posed; /* each right after rates */
    /* the passes' corrections read world poses up the loops' paths alone; the dense reference, every body's */
    void (*const rates)(const vt_model *, vt_data *, double *, double *) = dense ? vt_loop_rates : vt__loop_rates_paths;
    vt_status st = VT_OK;
    double last = INFINITY; /* the largest coordinate change of the last correction */
    int chord = 0;          /* and whether it was a chord step */
    for (int it = 0; it < 20 && st == VT_OK; it++) {
        rates(m, d, phi, phidot); /* phi_dot too: where the loop ends, it is that of the final q */
        double e = 0;
        for (int i = 0; i < r; i++) e = fmax(e, fabs(phi[i]));
        if (it == 0) floor = phi_floor(m, d);
        /* converged, or at the floor of rounding: an iteration that did not decrease |phi| (after a
         * chord step, its stale operator may be to blame: a full step from here) */
        if (e <= floor || (e >= e_prev && !chord)) break;
        /* a chord step (no step 1 or 2, K not re-assembled: the operator of an earlier q) contracts
         * |phi| by about how far that q is: first, with the integrator's last forward call's
         * operator where it is near; after a full correction below 1e-4 (rad or m), with its
         * operator; after a chord step that contracted |phi| tenfold or more, with the same again */
        const int again = chord ? e <= 0.1 * e_prev : last <= 1e-4;
        e_prev = e;
        chord = !dense && (it == 0 ? after_forward : again);
        st = !chord ? correction(m, d, phi, x, err)
             : it == 0 ? vt__constraint_correction_after_forward(m, d, phi, x, err)
                       : vt__constraint_correction_again(m, d, phi, x, err);
        if (counts) counts[chord]++;
        if (st != VT_OK) break;
        last = 0;
        for (int i = 0; i < nv; i++) last = fmax(last, fabs(x[i]));
        dq = fmax(dq, last);
        vt_integrate_q(m, d->q, x, 1.0);
        if (it == 19) rates(m, d, NULL, phidot);
    }
    if (st == VT_OK) {
        st = correction(m, d, phidot, x, err);
        if (counts) counts[0]++;
        for (int i = 0; st == VT_OK && i < nv; i++) { d->v[i] += x[i]; dv = fmax(dv, fabs(x[i])); }
    }
    if (dq_out) *dq_out = dq;
    if (dv_out) *dv_out = dv;
    return st;
}
static vt_status project(const vt_model *m, vt_data *d, double *dq_out, double *dv_out, vt_error *err) {
    return project_with(m, d, 0, 0, NULL, dq_out, dv_out, err);
}

vt_status vt_project_state(const vt_model *m, vt_data *d, int dense, double *dq, double *dv, vt_error *err) {
    if (!m || !d) return vt__fail(err, VT_E_INPUT, "vt_project_state: NULL %s", m ? "data" : "model");
    if (d->m != m) return vt__fail(err, VT_E_INPUT, "vt_project_state: the data was made for another model");
    if (dq) *dq = 0;
    if (dv) *dv = 0;
    if (!m->nloops || !(m->plan & VT_EFFECT_LOOPS)) return VT_OK;
    return project_with(m, d, dense != 0, 0, NULL, dq, dv, err);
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

/* GMRES's preconditioner P^-1 r for the Newton matrix I - gamma J: J taken with the springs' and
 * the modal bodies' stiffness K and damping D only, q_dot = G v, v_dot = -M^-1 (K dq + D v):
 *   z_v = (M + gamma D + gamma^2 K)^-1 (M r_v - gamma K r_q) = r_v - (M + A)^-1 (gamma D r_v + gamma K (gamma r_v + r_q)),
 *   z_q = r_q + gamma G z_v, z_W = r_W,
 * with A = gamma D + gamma^2 K as armature in the articulated passes (vt__shifted_solve): no mass matrix
 * formed, one O(n) solve. Exact for a linear spring-mass system; the velocity and gravity terms left
 * out are what GMRES's few iterations make up. Without springs P = [[I, -gamma G], [0, I]]. */
static int sun_psetup(sunrealtype t, N_Vector y, N_Vector fy, sunbooleantype jok, sunbooleantype *jcur, sunrealtype gamma,
                      void *user) {
    (void)t; (void)y; (void)fy; (void)jok; (void)gamma; (void)user;
    *jcur = SUNTRUE; /* nothing kept: each solve works at its own y and gamma */
    return 0;
}

static int sun_psolve(sunrealtype t, N_Vector yv, N_Vector fy, N_Vector rv, N_Vector zv, sunrealtype gamma,
                      sunrealtype delta, int lr, void *user) {
    (void)t; (void)fy; (void)delta; (void)lr;
    vt_sim *s = user;
    const vt_model *m = s->m;
    vt_data *d = s->d;
    const int nq = m->nq, nv = m->nv;
    const double *y = N_VGetArrayPointer(yv), *r = N_VGetArrayPointer(rv), *rq = r, *rvv = r + nq;
    double *z = N_VGetArrayPointer(zv), *zq = z, *zvv = z + nq, *w = s->pw, *dl = s->pw + nv, *gz = s->pw + 2 * nv;
    memcpy(zvv, rvv, sizeof(double) * (size_t)nv);
    memcpy(d->q, y, sizeof(double) * (size_t)nq);
    if (s->stiff) {
        memset(w, 0, sizeof(double) * (size_t)nv);
        memset(s->arm, 0, sizeof(double) * (size_t)nv);
        for (int k = 0; k < m->nsprings; k++) {
            const vt_spring *sp = &m->springs[k];
            w[sp->v] += gamma * sp->d * rvv[sp->v] + gamma * sp->k * (gamma * rvv[sp->v] + rq[sp->q]);
            s->arm[sp->t] += gamma * sp->d + gamma * gamma * sp->k;
        }
        for (int i = 0; i < m->nmb && !m->flex_locked; i++) {
            const vt_mbody *B = &m->mb[i];
            const int nm = B->nm, ev = B->eta_v, eq = B->eta_q;
            for (int a = 0; a < nm; a++) {
                double x = 0;
                for (int c = 0; c < nm; c++)
                    x += gamma * B->Dee[a * nm + c] * rvv[ev + c] + gamma * B->Kee[a * nm + c] * (gamma * rvv[ev + c] + rq[eq + c]);
                w[ev + a] += x;
            }
        }
        vt_status st = vt__shifted_solve(m, d, s->arm, gamma, gamma * gamma, w, dl);
        if (st != VT_OK) return 1; /* recoverable: CVODE retries with a fresh setup or a smaller step */
        for (int k = 0; k < nv; k++) zvv[k] -= dl[k];
    }
    vt_qdot(m, y, zvv, gz);
    for (int k = 0; k < nq; k++) zq[k] = rq[k] + gamma * gz[k];
    z[nq + nv] = r[nq + nv];
    return 0;
}

/* a serial N_Vector whose arithmetic is nvec.c's (the solvers' work vectors are its clones) */
static N_Vector new_vector(sunindextype n, SUNContext ctx) {
    N_Vector v = N_VNew_Serial(n, ctx);
    if (v) vt__nvec_compiled_ops(v);
    return v;
}

void vt_sim_free(vt_sim *s) {
    if (!s) return;
    if (s->mem) {
        if (s->o.method == VT_INT_DOPRI5) ERKStepFree(&s->mem);
        else CVodeFree(&s->mem);
    }
    if (s->LS) SUNLinSolFree(s->LS);
    if (s->fp) SUNNonlinSolFree(s->fp);
    if (s->fpv) N_VDestroy(s->fpv);
    if (s->A) SUNMatDestroy(s->A);
    if (s->nv) N_VDestroy(s->nv);
    if (s->ctx) SUNContext_Free(&s->ctx);
    free(s->y); free(s->k1); free(s->k2); free(s->k3); free(s->k4); free(s->tmp); free(s->y_int); free(s->qv_out);
    free(s->pp); free(s->pm); free(s->vs); free(s->qs); free(s->arm); free(s->pw);
    free(s);
}

static int fp_sys(N_Vector x, N_Vector g, void *user);
static int fp_test(SUNNonlinearSolver nls, N_Vector x, N_Vector del, sunrealtype tol, N_Vector w, void *user);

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
    if (!(o->max_step >= 0 && isfinite(o->max_step))) {
        vt__fail(err, VT_E_INPUT, "simulate: max_step must be a finite number >= 0, 0 for no bound (got %g)", o->max_step);
        return NULL;
    }
    if (o->linear_solver < VT_LS_AUTO || o->linear_solver > VT_LS_GMRES) {
        vt__fail(err, VT_E_INPUT, "simulate: linear solver %d (VT_LS_AUTO, VT_LS_DENSE or VT_LS_GMRES)", o->linear_solver);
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
        if (SUNContext_Create(NULL, &s->ctx) != 0 || !(s->fpv = new_vector(m->nv, s->ctx)) ||
            !(s->fp = SUNNonlinSol_FixedPoint(s->fpv, 5, s->ctx)) || SUNNonlinSolSetSysFn(s->fp, fp_sys) ||
            SUNNonlinSolSetConvTestFn(s->fp, fp_test, s) || SUNNonlinSolSetMaxIters(s->fp, 60) || SUNNonlinSolInitialize(s->fp)) {
            vt_sim_free(s);
            vt__fail(err, VT_E_NOMEM, "simulate: SUNDIALS could not start");
            return NULL;
        }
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
        if (SUNContext_Create(NULL, &s->ctx) != 0 || !(s->nv = new_vector(s->ny, s->ctx))) {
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
            if (!flag && o->max_step > 0) flag = ERKStepSetMaxStep(s->mem, o->max_step);
        } else {
            s->mem = CVodeCreate(CV_BDF, s->ctx);
            flag = s->mem ? CVodeInit(s->mem, sun_rhs, 0.0, s->nv) : -1;
            if (!flag) flag = CVodeSStolerances(s->mem, o->rtol, o->atol);
            if (!flag) flag = CVodeSetUserData(s->mem, s);
            if (!flag) flag = CVodeSetErrHandlerFn(s->mem, sun_quiet, NULL);
            if (!flag) flag = CVodeSetMaxNumSteps(s->mem, 100000000L);
            if (!flag && o->dt > 0) flag = CVodeSetInitStep(s->mem, o->dt);
            if (!flag && o->max_step > 0) flag = CVodeSetMaxStep(s->mem, o->max_step);
            s->lsolver = o->linear_solver == VT_LS_DENSE || o->linear_solver == VT_LS_GMRES ? o->linear_solver
                         : m->nq + m->nv <= VT_LS_DENSE_MAX                                ? VT_LS_DENSE
                                                                                           : VT_LS_GMRES;
            if (!flag && s->lsolver == VT_LS_DENSE) {
                s->A = SUNDenseMatrix(s->ny, s->ny, s->ctx);
                s->LS = s->A ? SUNLinSol_Dense(s->nv, s->A, s->ctx) : NULL;
                flag = s->LS ? CVodeSetLinearSolver(s->mem, s->LS, s->A) : -1;
            } else if (!flag) { /* J w by CVODE's own directional difference: one right-hand side */
                s->stiff = (m->plan & VT_EFFECT_SPRINGS) && (m->nsprings > 0 || (m->nmb > 0 && !m->flex_locked));
                s->arm = calloc((size_t)m->nv + 1, sizeof(double));
                s->pw = calloc(2 * (size_t)m->nv + (size_t)m->nq + 1, sizeof(double));
                s->LS = s->arm && s->pw ? SUNLinSol_SPGMR(s->nv, SUN_PREC_LEFT, 0, s->ctx) : NULL;
                flag = s->LS ? CVodeSetLinearSolver(s->mem, s->LS, NULL) : -1;
                if (!flag) flag = CVodeSetPreconditioner(s->mem, sun_psetup, sun_psolve);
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
 * dynamics at (q_n, v*) with M_dot v* added as a generalized force, by an Anderson-accelerated fixed
 * point (SUNDIALS). M_dot v by central differences of M(q (+) e v) v (O(n) momentum passes), until v*
 * settles. Then v_{n+1} = M(q_{n+1})^-1 p_{n+1} as the difference of two forward dynamics. */

/* Spherical and free joints carry quasi-velocities (body angular velocity w, and for a free joint the
 * body-axes linear velocity u), and p = M v is then not the momentum canonical to any coordinates: the
 * scheme above in p drifts. The step is taken instead in canonical coordinates of a chart centred at
 * q_n (R = R_n exp(theta^), and for a free joint r = r_n + R_n x), where at theta = x = 0 the
 * velocities and momenta coincide with w, u and p, and the chart's generalized force is that of
 * M v_dot + M_dot v plus (Hamel's equations against the chart's Lagrange equations, first order in
 * theta): 1/2 w x p_w on the rotation, w x p_u on a free joint's translation. After the step the
 * chart's momenta go back to quasi-momenta at q_{n+1} through the chart's Jacobian (chart_momenta).
 * Both maps are canonical, so the step stays symplectic. p* = M(q_n) v* is the mean of the two
 * momenta of the M_dot difference (to O(e^2)). */
static void chart_force(const vt_model *m, const double *v, const double *pp, const double *pm, double *f) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        if (L->type != VT_JOINT_SPHERICAL && L->type != VT_JOINT_FREE) continue;
        const int o = L->v_offset, a = L->type == VT_JOINT_FREE ? o + 3 : o; /* the rotation's rows */
        double pw[3], t[3];
        for (int k = 0; k < 3; k++) pw[k] = 0.5 * (pp[a + k] + pm[a + k]);
        v3_cross(v + a, pw, t);
        for (int k = 0; k < 3; k++) f[a + k] += 0.5 * t[k];
        if (L->type == VT_JOINT_FREE) {
            double pu[3];
            for (int k = 0; k < 3; k++) pu[k] = 0.5 * (pp[o + k] + pm[o + k]);
            v3_cross(v + a, pu, t);
            for (int k = 0; k < 3; k++) f[o + k] += t[k];
        }
    }
}

/* the chart's momenta p (at q_n) as quasi-momenta at q_{n+1} = q_n (+) h v: p_w = J_r(theta)^-T p_theta
 * with theta = h w (J_r the right Jacobian of SO(3): w = J_r theta_dot), p_u = exp(-theta^) p_x */
static void chart_momenta(const vt_model *m, const double *v, double h, double *p) {
    for (int i = 0; i < m->n; i++) {
        const vt_layout *L = &m->layout[i];
        if (L->type != VT_JOINT_SPHERICAL && L->type != VT_JOINT_FREE) continue;
        const int o = L->v_offset, a = L->type == VT_JOINT_FREE ? o + 3 : o;
        double th[3] = {h * v[a], h * v[a + 1], h * v[a + 2]}, t1[3], t2[3];
        const double n2 = v3_dot(th, th), n = sqrt(n2);
        /* J_r^-T = I - 1/2 theta^ + c theta^2, c = 1/n^2 - (1 + cos n) / (2 n sin n) (series below 1e-4) */
        const double c = n < 1e-4 ? 1.0 / 12 + n2 / 720 : 1 / n2 - (1 + cos(n)) / (2 * n * sin(n));
        double *pw = p + a;
        v3_cross(th, pw, t1);
        v3_cross(th, t1, t2);
        for (int k = 0; k < 3; k++) pw[k] += -0.5 * t1[k] + c * t2[k];
        if (L->type == VT_JOINT_FREE) { /* exp(-theta^) = I - sin n / n theta^ + (1 - cos n) / n^2 theta^2 */
            const double s1 = n < 1e-4 ? 1 - n2 / 6 : sin(n) / n, s2 = n < 1e-4 ? 0.5 - n2 / 24 : (1 - cos(n)) / n2;
            double *pu = p + o;
            v3_cross(th, pu, t1);
            v3_cross(th, t1, t2);
            for (int k = 0; k < 3; k++) pu[k] += -s1 * t1[k] + s2 * t2[k];
        }
    }
}

/* the fixed-point map g(v*) = v_n + h a2(v*) (SUNDIALS' fixed-point solver calls it with the sim) */
static int fp_sys(N_Vector x, N_Vector g, void *user) {
    vt_sim *s = user;
    const vt_model *m = s->m;
    vt_data *d = s->d;
    const int nq = m->nq, nv = m->nv;
    const double *q = s->y, *v = s->y + nq, *vs = N_VGetArrayPointer(x);
    double *out = N_VGetArrayPointer(g);
    double vmax = 0;
    for (int k = 0; k < nv; k++) vmax = fmax(vmax, fabs(vs[k]));
    if (!isfinite(vmax)) return 1; /* diverging: reported as not converging */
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
        chart_force(m, vs, s->pp, s->pm, s->tmp);
    }
    memcpy(d->q, q, sizeof(double) * (size_t)nq);
    memcpy(d->v, vs, sizeof(double) * (size_t)nv);
    d->tau_extra = s->tmp;
    s->fp_st = vt_forward(m, d, s->fp_err);
    d->tau_extra = NULL;
    s->evals++;
    if (s->fp_st == VT_E_NUMERIC && s->fp_it > 0) { s->fp_st = VT_OK; return 1; } /* an iterate run off: diverging */
    if (s->fp_st != VT_OK) return -1;
    for (int k = 0; k < nv; k++) out[k] = v[k] + s->fp_h * d->qdd[k];
    return 0;
}

/* settled: the change below 1e-10 of v*'s size, or at the differences' noise (1e-9) once an
 * iteration no longer betters it; no longer improving for 6 iterations: settled if the best change
 * was within the 1e-6 floor of M_dot's differences, else stalled or diverging (a failure the step
 * reports by name) */
static int fp_test(SUNNonlinearSolver nls, N_Vector x, N_Vector del, sunrealtype tol, N_Vector w, void *user) {
    (void)nls; (void)tol; (void)w;
    vt_sim *s = user;
    const double *vs = N_VGetArrayPointer(x), *dv = N_VGetArrayPointer(del);
    double dmax = 0, smax = 0;
    for (int k = 0; k < s->m->nv; k++) {
        dmax = fmax(dmax, fabs(dv[k]));
        smax = fmax(smax, fabs(vs[k]));
    }
    s->fp_dmax = dmax;
    s->fp_smax = smax;
    const int it = s->fp_it++;
    if (dmax < s->fp_best) { s->fp_best = dmax; s->fp_best_it = it; }
    if (it > 0 && dmax <= 1e-10 * (1 + smax)) return 0;
    if (it > 0 && s->fp_best <= 1e-9 * (1 + smax) && it > s->fp_best_it) return 0;
    /* Anderson's changes need not fall every iteration: stalled when 6 have not bettered the best */
    if (it - s->fp_best_it >= 6 || !(dmax < 1e6 * (1 + smax))) return s->fp_best <= 1e-6 * (1 + smax) ? 0 : SUN_NLS_CONV_RECVR;
    return SUN_NLS_CONTINUE;
}

static vt_status symplectic_step(vt_sim *s, double h, vt_error *err) {
    const vt_model *m = s->m;
    vt_data *d = s->d;
    d->time = s->t;
    const int nq = m->nq, nv = m->nv;
    double *q = s->y, *v = s->y + nq, *vs = s->vs;
    vt_status st = VT_OK;
    /* v* = v_n + h a2(v*), Anderson-accelerated (depth 5) from v_n: plain sweeps contract by about
     * h |d a2 / d v*| and stall where a long thin body on a spherical joint makes that near 1 */
    double *x = N_VGetArrayPointer(s->fpv);
    memcpy(x, v, sizeof(double) * (size_t)nv);
    s->fp_h = h;
    s->fp_it = 0;
    s->fp_best = INFINITY;
    s->fp_best_it = 0;
    s->fp_dmax = INFINITY;
    s->fp_smax = 0;
    s->fp_st = VT_OK;
    s->fp_err = err;
    const int r = SUNNonlinSolSolve(s->fp, s->fpv, s->fpv, s->fpv, 0, SUNFALSE, s);
    if (s->fp_st != VT_OK) return s->fp_st;
    /* out of iterations at the noise of M_dot's differences: as settled as the differences allow */
    if (r != 0 && !(s->fp_best <= 1e-6 * (1 + s->fp_smax)))
        return vt__fail(err, VT_E_NUMERIC,
                        "simulate: symplectic-euler: the fixed-point iteration for the step's velocity does not converge at "
                        "t = %.9g (the change %.3g after %d sweeps): the step is too large for this system; reduce dt or use "
                        "rk4 or euler",
                        s->t, s->fp_dmax, s->fp_it);
    memcpy(vs, x, sizeof(double) * (size_t)nv);
    /* the work of the non-conservative forces over the step, at (q_n, v*) */
    memcpy(d->v, vs, sizeof(double) * (size_t)nv);
    if (!(m->plan & VT_EFFECT_VELOCITY) || m->napplied) vt_kinematics(m, d);
    s->W += h * power(m, d);
    /* p_{n+1} = M(q_n) v*, q_{n+1} = q_n (+) h v*, v_{n+1} = M(q_{n+1})^-1 p_{n+1} */
    momentum(m, d, s->pp);
    chart_momenta(m, vs, h, s->pp);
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
                /* the projection's first step with the last stage's operator (loops
                 * on, a step that ended on a forward call): d->q is still that stage's. Where the
                 * step went far, that step contracts little and the next is a full one (a coiled
                 * 10^5-body chain at dt 1e-4 moves 0.11-0.13 rad a step, and the chord still paid) */
                int after_forward = (m->plan & VT_EFFECT_LOOPS) && s->o.method != VT_INT_SYMPLECTIC;
                for (int j = 0; after_forward && j < nq; j++) after_forward = fabs(s->y[j] - s->d->q[j]) <= 0.25;
                memcpy(s->d->q, s->y, sizeof(double) * (size_t)nq);
                memcpy(s->d->v, s->y + nq, sizeof(double) * (size_t)nv);
                if ((st = project_with(m, s->d, 0, after_forward, s->proj, NULL, NULL, err)) != VT_OK) break;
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

void vt_sim_projection_stats(const vt_sim *s, long *full, long *chord) {
    if (full) *full = s ? s->proj[0] : 0;
    if (chord) *chord = s ? s->proj[1] : 0;
}

void vt_sim_newton_stats(const vt_sim *s, long *newton_iters, long *newton_fails, long *linear_iters, int *solver) {
    long ni = 0, nf = 0, li = 0;
    if (s && s->mem && s->o.method == VT_INT_BDF) {
        CVodeGetNumNonlinSolvIters(s->mem, &ni);
        CVodeGetNumNonlinSolvConvFails(s->mem, &nf);
        if (s->lsolver == VT_LS_GMRES) CVodeGetNumLinIters(s->mem, &li);
    }
    if (newton_iters) *newton_iters = ni;
    if (newton_fails) *newton_fails = nf;
    if (linear_iters) *linear_iters = li;
    if (solver) *solver = s && s->o.method == VT_INT_BDF ? s->lsolver : 0;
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
