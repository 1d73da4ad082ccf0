/* The dense reference as a precision template (see reference.c): composite-rigid-body mass
 * matrix H = T^T M T and Newton-Euler bias forces from the same joint kinematics, no recursion
 * shared with passes.c. Fills H (nv x nv, row-major) and rhs = tau_eff - C(q, v); keeps what is
 * needed to recover the body accelerations afterwards. */
#define R_ VT_REAL
#define F_ VT_SFX

typedef struct {
    R_ *El, *rl, *Ew, *vel, *bias, *S, *Ic, *F, *H, *rhs, *acc;
} F_(ref_ws);

static void F_(ref_ws_free)(F_(ref_ws) *w) {
    free(w->El); free(w->rl); free(w->Ew); free(w->vel); free(w->bias); free(w->S);
    free(w->Ic); free(w->F); free(w->H); free(w->rhs); free(w->acc);
}

static int F_(ref_ws_alloc)(F_(ref_ws) *w, int n, int nv) {
    size_t N = (size_t)n, V = (size_t)nv + 1;
    w->El = calloc(9 * N, sizeof(R_)); w->rl = calloc(3 * N, sizeof(R_)); w->Ew = calloc(9 * N, sizeof(R_));
    w->vel = calloc(6 * N, sizeof(R_)); w->bias = calloc(6 * N, sizeof(R_)); w->S = calloc(6 * V, sizeof(R_));
    w->Ic = calloc(36 * N, sizeof(R_)); w->F = calloc(6 * N, sizeof(R_)); w->H = calloc(V * V, sizeof(R_));
    w->rhs = calloc(V, sizeof(R_)); w->acc = calloc(6 * N, sizeof(R_));
    return w->El && w->rl && w->Ew && w->vel && w->bias && w->S && w->Ic && w->F && w->H && w->rhs && w->acc;
}

/* dense X = [[E^T, -E^T [r]x], [0, E^T]] */
static void F_(ref_X)(const R_ E[9], const R_ r[3], R_ X[36]) {
    R_ rx[9] = {0, -r[2], r[1], r[2], 0, -r[0], -r[1], r[0], 0}, T[9];
    F_(m3t_mul)(E, rx, T);
    for (int k = 0; k < 36; k++) X[k] = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            X[6 * i + j] = E[3 * j + i];
            X[6 * (i + 3) + j + 3] = E[3 * j + i];
            X[6 * i + j + 3] = -T[3 * i + j];
        }
}

static void F_(ref_body_M)(const vt_pbody *P, R_ M[36]) {
    sym6 S_;
    sym6_rigid(P->mass, P->mc, P->Io, &S_);
    const sym6 *S = &S_;
    R_ A[9] = {S->A[0], S->A[3], S->A[4], S->A[3], S->A[1], S->A[5], S->A[4], S->A[5], S->A[2]};
    R_ C[9] = {S->C[0], S->C[3], S->C[4], S->C[3], S->C[1], S->C[5], S->C[4], S->C[5], S->C[2]};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            M[6 * i + j] = A[3 * i + j];
            M[6 * i + j + 3] = S->B[3 * i + j];
            M[6 * (i + 3) + j] = S->B[3 * j + i];
            M[6 * (i + 3) + j + 3] = C[3 * i + j];
        }
}

static void F_(ref_mv6)(const R_ M[36], const R_ x[6], R_ y[6]) {
    for (int i = 0; i < 6; i++) {
        R_ s = 0;
        for (int j = 0; j < 6; j++) s += M[6 * i + j] * x[j];
        y[i] = s;
    }
}
static void F_(ref_mtv6)(const R_ M[36], const R_ x[6], R_ y[6]) {
    for (int i = 0; i < 6; i++) {
        R_ s = 0;
        for (int j = 0; j < 6; j++) s += M[6 * j + i] * x[j];
        y[i] = s;
    }
}

static void F_(ref_assemble)(const vt_model *m, const vt_data *d, F_(ref_ws) *w) {
    const int n = m->n, nv = m->nv;
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int app = (m->plan & VT_EFFECT_APPLIED) != 0;
    /* tau_eff */
    for (int k = 0; k < nv; k++) w->rhs[k] = app ? (R_)d->tau[k] : 0;
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s = 0; s < m->nsprings; s++) {
            const vt_spring *sp = &m->springs[s];
            w->rhs[sp->v] += -(R_)sp->k * ((R_)d->q[sp->q] - (R_)sp->qref) - (R_)sp->d * (R_)d->v[sp->v];
        }
    /* kinematics, velocities, b_i; Newton-Euler with v'_dot = 0: a0_i, f_i = M a0 - f_ext */
    for (int k = 0; k < n; k++) {
        const vt_pbody *P = &m->pb[k];
        R_ q[7], qd[6], Ej[9], rj[3], cd[6], R0[9], p0[3], t[3];
        for (int c = 0; c < P->nq; c++) q[c] = d->q[P->qoff + c];
        for (int c = 0; c < P->nv; c++) qd[c] = vel ? d->v[P->voff + c] : 0;
        R_ *S = w->S + 6 * P->dof;
        F_(joint_kin)(&m->jg[k], q, qd, Ej, rj, S, cd);
        for (int c = 0; c < 9; c++) R0[c] = P->R0[c];
        for (int c = 0; c < 3; c++) p0[c] = P->p0[c];
        R_ *E = w->El + 9 * k, *r = w->rl + 3 * k;
        F_(m3_mul)(R0, Ej, E);
        F_(m3_mulv)(R0, rj, t);
        for (int c = 0; c < 3; c++) r[c] = p0[c] + t[c];
        if (P->parent >= 0) F_(m3_mul)(w->Ew + 9 * P->parent, E, w->Ew + 9 * k);
        else for (int c = 0; c < 9; c++) w->Ew[9 * k + c] = E[c];
        R_ zero[6] = {0, 0, 0, 0, 0, 0}, sq[6] = {0, 0, 0, 0, 0, 0}, x[6];
        R_ *v = w->vel + 6 * k, *b = w->bias + 6 * k, *a0 = w->acc + 6 * k;
        F_(sv_xform_motion)(E, r, P->parent >= 0 ? w->vel + 6 * P->parent : zero, v);
        for (int j = 0; j < P->nv; j++)
            for (int c = 0; c < 6; c++) sq[c] += S[6 * j + c] * qd[j];
        for (int c = 0; c < 6; c++) v[c] += sq[c];
        F_(sv_crm)(v, sq, x);
        for (int c = 0; c < 6; c++) b[c] = vel ? x[c] + cd[c] : 0;
        F_(sv_xform_motion)(E, r, P->parent >= 0 ? w->acc + 6 * P->parent : zero, a0);
        for (int c = 0; c < 6; c++) a0[c] += b[c];
        R_ M[36], h[6], f[6];
        F_(ref_body_M)(P, M);
        F_(ref_mv6)(M, a0, f);
        if (vel) {
            F_(ref_mv6)(M, v, h);
            F_(sv_crf)(v, h, x);
            for (int c = 0; c < 6; c++) f[c] += x[c];
        }
        R_ mc[3] = {P->mc[0], P->mc[1], P->mc[2]}, mass = P->mass;
        if (grav) {
            R_ g[3] = {m->gravity[0], m->gravity[1], m->gravity[2]}, gb[3];
            F_(m3t_mulv)(w->Ew + 9 * k, g, gb);
            F_(v3_cross)(mc, gb, t);
            for (int c = 0; c < 3; c++) { f[c] -= mass * gb[c]; f[3 + c] -= t[c]; }
        }
        for (int a = 0; a < m->napplied; a++)
            if (m->applied[a].body == k) {
                R_ F[3] = {m->applied[a].force[0], m->applied[a].force[1], m->applied[a].force[2]};
                R_ T[3] = {m->applied[a].torque[0], m->applied[a].torque[1], m->applied[a].torque[2]};
                R_ cm[3] = {m->com[3 * k], m->com[3 * k + 1], m->com[3 * k + 2]}, Fb[3], Tb[3];
                F_(m3t_mulv)(w->Ew + 9 * k, F, Fb);
                F_(m3t_mulv)(w->Ew + 9 * k, T, Tb);
                F_(v3_cross)(cm, Fb, t);
                for (int c = 0; c < 3; c++) { f[c] -= Fb[c]; f[3 + c] -= t[c] + Tb[c]; }
            }
        for (int c = 0; c < 6; c++) w->F[6 * k + c] = f[c];
        for (int c = 0; c < 36; c++) w->Ic[36 * k + c] = M[c];
    }
    /* backward: C = T^T f (Newton-Euler), composite inertias; then the columns of H */
    for (int k = n - 1; k >= 0; k--) {
        const vt_pbody *P = &m->pb[k];
        const R_ *S = w->S + 6 * P->dof, *f = w->F + 6 * k;
        for (int j = 0; j < P->nv; j++) {
            R_ s = 0;
            for (int c = 0; c < 6; c++) s += S[6 * j + c] * f[c];
            w->rhs[P->voff + j] -= s;
        }
        if (P->parent < 0) continue;
        R_ X[36], t[6], XtI[36];
        F_(ref_X)(w->El + 9 * k, w->rl + 3 * k, X);
        F_(ref_mtv6)(X, f, t);
        for (int c = 0; c < 6; c++) w->F[6 * P->parent + c] += t[c];
        const R_ *Ik = w->Ic + 36 * k;
        R_ *Ip = w->Ic + 36 * P->parent;
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 6; j++) {
                R_ s = 0;
                for (int l = 0; l < 6; l++) s += X[6 * l + i] * Ik[6 * l + j];
                XtI[6 * i + j] = s;
            }
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 6; j++) {
                R_ s = 0;
                for (int l = 0; l < 6; l++) s += XtI[6 * i + l] * X[6 * l + j];
                Ip[6 * i + j] += s;
            }
    }
    for (int k = 0; k < n; k++) {
        const vt_pbody *P = &m->pb[k];
        const R_ *S = w->S + 6 * P->dof;
        for (int j = 0; j < P->nv; j++) {
            R_ Fc[6];
            F_(ref_mv6)(w->Ic + 36 * k, S + 6 * j, Fc);
            int b = k, col = P->voff + j;
            for (;;) {
                const vt_pbody *B = &m->pb[b];
                const R_ *Sb = w->S + 6 * B->dof;
                for (int i = 0; i < B->nv; i++) {
                    R_ s = 0;
                    for (int c = 0; c < 6; c++) s += Sb[6 * i + c] * Fc[c];
                    w->H[(size_t)(B->voff + i) * nv + col] = s;
                    w->H[(size_t)col * nv + B->voff + i] = s;
                }
                if (B->parent < 0) break;
                R_ X[36], t[6];
                F_(ref_X)(w->El + 9 * b, w->rl + 3 * b, X);
                F_(ref_mtv6)(X, Fc, t);
                for (int c = 0; c < 6; c++) Fc[c] = t[c];
                b = B->parent;
            }
        }
    }
}

/* after the solve: v_dot_i = X v_dot_{i-1} + T_ii v'_dot_i + b_i */
static void F_(ref_body_acc)(const vt_model *m, F_(ref_ws) *w, const R_ *qdd) {
    for (int k = 0; k < m->n; k++) {
        const vt_pbody *P = &m->pb[k];
        R_ zero[6] = {0, 0, 0, 0, 0, 0};
        R_ *a = w->acc + 6 * k;
        const R_ *S = w->S + 6 * P->dof;
        F_(sv_xform_motion)(w->El + 9 * k, w->rl + 3 * k, P->parent >= 0 ? w->acc + 6 * P->parent : zero, a);
        for (int c = 0; c < 6; c++) a[c] += w->bias[6 * k + c];
        for (int j = 0; j < P->nv; j++)
            for (int c = 0; c < 6; c++) a[c] += S[6 * j + c] * qdd[P->voff + j];
    }
}

#undef R_
#undef F_
