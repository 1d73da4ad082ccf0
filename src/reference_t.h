/* The dense reference as a precision template (see reference.c): composite-rigid-body mass
 * matrix H = T^T M T and Newton-Euler bias forces from the same joint kinematics, no recursion
 * shared with the passes (articulated.c). Fills H (nv x nv, row-major) and rhs = tau_eff - C(q, v); keeps what is
 * needed to recover the body accelerations afterwards. */
#define R_ VT_REAL
#define F_ VT_SFX

typedef struct {
    R_ *El, *rl, *Ew, *vel, *bias, *S, *Ic, *F, *H, *rhs, *acc, *rw, *a0;
    const R_ *Jm;  /* modal models: the body Jacobians (rows jo[k] .. jo[k] + 5 rigid), else NULL */
    const int *jo;
} F_(ref_ws);

static void F_(ref_ws_free)(F_(ref_ws) *w) {
    free(w->El); free(w->rl); free(w->Ew); free(w->vel); free(w->bias); free(w->S);
    free(w->Ic); free(w->F); free(w->H); free(w->rhs); free(w->acc); free(w->rw); free(w->a0);
}

static int F_(ref_ws_alloc)(F_(ref_ws) *w, int n, int nv) {
    size_t N = (size_t)n, V = (size_t)nv + 1;
    w->Jm = NULL;
    w->jo = NULL;
    w->El = calloc(9 * N, sizeof(R_)); w->rl = calloc(3 * N, sizeof(R_)); w->Ew = calloc(9 * N, sizeof(R_));
    w->vel = calloc(6 * N, sizeof(R_)); w->bias = calloc(6 * N, sizeof(R_)); w->S = calloc(6 * V, sizeof(R_));
    w->Ic = calloc(36 * N, sizeof(R_)); w->F = calloc(6 * N, sizeof(R_)); w->H = calloc(V * V, sizeof(R_));
    w->rhs = calloc(V, sizeof(R_)); w->acc = calloc(6 * N, sizeof(R_));
    w->rw = calloc(3 * N, sizeof(R_)); w->a0 = calloc(6 * N, sizeof(R_));
    return w->El && w->rl && w->Ew && w->vel && w->bias && w->S && w->Ic && w->F && w->H && w->rhs && w->acc &&
           w->rw && w->a0;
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

/* Ip += X^T Ik X: a child's 6 x 6 inertia carried into its parent's coordinates and added there */
static void F_(ref_add_to_parent)(const R_ X[36], const R_ Ik[36], R_ Ip[36]) {
    R_ XtI[36];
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

/* body k placed from its joint frame (Rn, pn) and the joint's pose (Ej, rj): E = Rn Ej, r = pn + Rn rj
 * in its parent, then the world pose Ew (and rw, when given) from the parent's */
static void F_(ref_place)(int k, int parent, const R_ Rn[9], const R_ pn[3], const R_ Ej[9], const R_ rj[3], R_ E[9],
                          R_ r[3], R_ *Ew, R_ *rw) {
    R_ t[3];
    F_(m3_mul)(Rn, Ej, E);
    F_(m3_mulv)(Rn, rj, t);
    for (int c = 0; c < 3; c++) r[c] = pn[c] + t[c];
    if (parent >= 0) {
        F_(m3_mul)(Ew + 9 * parent, E, Ew + 9 * k);
        if (rw) {
            F_(m3_mulv)(Ew + 9 * parent, r, t);
            for (int c = 0; c < 3; c++) rw[3 * k + c] = rw[3 * parent + c] + t[c];
        }
    } else {
        for (int c = 0; c < 9; c++) Ew[9 * k + c] = E[c];
        if (rw)
            for (int c = 0; c < 3; c++) rw[3 * k + c] = r[c];
    }
}

/* the applied loads on body k (force at the undeformed centre of mass, torque; world axes) as a body
 * wrench [F; c x F + T] at the origin, added times sign into f */
static void F_(ref_applied)(const vt_model *m, int k, const R_ Ew[9], R_ sign, R_ f[6]) {
    for (int a = 0; a < m->napplied; a++)
        if (m->applied[a].body == k) {
            R_ F[3] = {m->applied[a].force[0], m->applied[a].force[1], m->applied[a].force[2]};
            R_ T[3] = {m->applied[a].torque[0], m->applied[a].torque[1], m->applied[a].torque[2]};
            R_ cm[3] = {m->com[3 * k], m->com[3 * k + 1], m->com[3 * k + 2]}, Fb[3], Tb[3], t[3];
            F_(m3t_mulv)(Ew, F, Fb);
            F_(m3t_mulv)(Ew, T, Tb);
            F_(v3_cross)(cm, Fb, t);
            for (int c = 0; c < 3; c++) { f[c] += sign * Fb[c]; f[3 + c] += sign * (t[c] + Tb[c]); }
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
        const vt_pbody *P = &d->pb[k]; /* the geometry at the current eta when flex is off */
        R_ q[7], qd[6], Ej[9], rj[3], cd[6], R0[9], p0[3], t[3];
        for (int c = 0; c < P->nq; c++) q[c] = d->q[P->qoff + c];
        for (int c = 0; c < P->nv; c++) qd[c] = vel ? d->v[P->voff + c] : 0;
        R_ *S = w->S + 6 * P->dof;
        F_(joint_kin)(&m->jg[k], q, qd, Ej, rj, S, cd);
        for (int c = 0; c < 9; c++) R0[c] = P->R0[c];
        for (int c = 0; c < 3; c++) p0[c] = P->p0[c];
        R_ *E = w->El + 9 * k, *r = w->rl + 3 * k;
        F_(ref_place)(k, P->parent, R0, p0, Ej, rj, E, r, w->Ew, w->rw);
        R_ zero[6] = {0, 0, 0, 0, 0, 0}, sq[6] = {0, 0, 0, 0, 0, 0}, x[6];
        R_ *v = w->vel + 6 * k, *b = w->bias + 6 * k, *a0 = w->acc + 6 * k;
        F_(sv_xform_motion)(E, r, P->parent >= 0 ? w->vel + 6 * P->parent : zero, v);
        for (int j = 0; j < P->nv; j++)
            for (int c = 0; c < 6; c++) sq[c] += S[6 * j + c] * qd[j];
        for (int c = 0; c < 6; c++) v[c] += sq[c];
        F_(sv_crm)(v, sq, x);
        for (int c = 0; c < 6; c++) b[c] = vel ? x[c] + cd[c] : 0;
        F_(sv_xform_motion)(E, r, P->parent >= 0 ? w->acc + 6 * P->parent : zero, a0);
        for (int c = 0; c < 6; c++) { a0[c] += b[c]; w->a0[6 * k + c] = a0[c]; }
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
        F_(ref_applied)(m, k, w->Ew + 9 * k, -1, f);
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
        R_ X[36], t[6];
        F_(ref_X)(w->El + 9 * k, w->rl + 3 * k, X);
        F_(ref_mtv6)(X, f, t);
        for (int c = 0; c < 6; c++) w->F[6 * P->parent + c] += t[c];
        F_(ref_add_to_parent)(X, w->Ic + 36 * k, w->Ic + 36 * P->parent);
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
    /* modal coordinates locked (flex off): eta_ddot = 0 */
    for (int i = 0; i < n; i++)
        for (int k = 0; k < m->layout[i].nm; k++) {
            const int c = m->layout[i].v_offset + m->layout[i].nv + k;
            w->H[(size_t)c * nv + c] = 1;
            w->rhs[c] = 0;
        }
}

/* Models with modal bodies (flex on): body Jacobians J_i ((6 + m_i) x nv, V_i = J_i v) and bias
 * accelerations c_i (V_dot_i = J_i v_dot + c_i) by the recursion V_i = R_{i,i-1} V_{i-1} + T_ii v'_i,
 * then H = sum J_i^T M_i(eta) J_i and rhs = tau_eff + sum J_i^T (f_i - M_i c_i): the joint-space
 * equations assembled from model.md's definitions, without the passes' recursion. J (sum of
 * (6 + m_i) rows, nv columns) and the per-body node matrices G are the caller's. */
static void F_(ref_assemble_modal)(const vt_model *m, const vt_data *d, F_(ref_ws) *w, R_ *J, R_ *G, const int *jo,
                                   const int *go) {
    const int n = m->n, nv = m->nv;
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int app = (m->plan & VT_EFFECT_APPLIED) != 0, spr = (m->plan & VT_EFFECT_SPRINGS) != 0;
    R_ *V = calloc((size_t)nv + 1, sizeof(R_)), *Q = calloc((size_t)m->nq + 1, sizeof(R_));
    R_ *c = calloc((size_t)jo[n] + 1, sizeof(R_));
    int *cols = malloc(sizeof(int) * ((size_t)nv + 1));
    for (int k = 0; k < nv; k++) V[k] = (R_)d->v[k];
    for (int k = 0; k < m->nq; k++) Q[k] = (R_)d->q[k];
    for (int k = 0; k < nv; k++) w->rhs[k] = app ? (R_)d->tau[k] : 0;
    for (int k = 0; k < nv * nv; k++) w->H[k] = 0;
    if (spr)
        for (int s = 0; s < m->nsprings; s++) {
            const vt_spring *sp = &m->springs[s];
            w->rhs[sp->v] += -(R_)sp->k * ((R_)d->q[sp->q] - (R_)sp->qref) - (R_)sp->d * (R_)d->v[sp->v];
        }
    for (int k = 0; k < n; k++) {
        const vt_pbody *P = &m->pb[k];
        const vt_mbody *B = P->mi >= 0 ? &m->mb[P->mi] : NULL;
        const int nm = B ? B->nm : 0, mp = B ? B->mp : 0, nb = 6 + nm;
        R_ q[7], qd[6], Ej[9], rj[3], cd[6], pn[3], Rn[9], th[3], gd[6] = {0, 0, 0, 0, 0, 0};
        for (int i = 0; i < P->nq; i++) q[i] = (R_)d->q[P->qoff + i];
        for (int i = 0; i < P->nv; i++) qd[i] = vel ? (R_)d->v[P->voff + i] : 0;
        R_ *S = w->S + 6 * P->dof, *Gk = G + go[k];
        F_(joint_kin)(&m->jg[k], q, qd, Ej, rj, S, cd);
        if (mp) {
            R_ ep[VT_MAX_MODES], epd[VT_MAX_MODES];
            for (int i = 0; i < mp; i++) { ep[i] = Q[B->peta_q + i]; epd[i] = vel ? V[B->peta_v + i] : 0; }
            F_(node_pose)(mp, B->Phi, B->Psi, ep, P->p0, P->R0, pn, Rn, th);
            F_(node_rates)(mp, B->Phi, B->Psi, pn, th, epd, Gk, gd);
        } else {
            for (int i = 0; i < 3; i++) pn[i] = (R_)P->p0[i];
            for (int i = 0; i < 9; i++) Rn[i] = (R_)P->R0[i];
        }
        R_ *E = w->El + 9 * k, *r = w->rl + 3 * k;
        F_(ref_place)(k, P->parent, Rn, pn, Ej, rj, E, r, w->Ew, w->rw);
        /* J_k = [X (J_p,rigid + G J_p,modal); 0] + T_kk at its own columns */
        R_ *Jk = J + (size_t)jo[k] * nv, *ck = c + jo[k];
        for (int i = 0; i < nb * nv; i++) Jk[i] = 0;
        R_ base[6] = {0, 0, 0, 0, 0, 0}, cpar[6] = {0, 0, 0, 0, 0, 0}, x[6];
        if (P->parent >= 0) {
            const R_ *Jp = J + (size_t)jo[P->parent] * nv, *cp = c + jo[P->parent];
            for (int col = 0; col < nv; col++) {
                R_ y[6];
                for (int a = 0; a < 6; a++) {
                    R_ s = Jp[(size_t)a * nv + col];
                    for (int i = 0; i < mp; i++) s += Gk[6 * i + a] * Jp[(size_t)(6 + i) * nv + col];
                    y[a] = s;
                }
                F_(sv_xform_motion)(E, r, y, x);
                for (int a = 0; a < 6; a++) Jk[(size_t)a * nv + col] = x[a];
            }
            for (int a = 0; a < 6; a++) {
                R_ s = cp[a];
                for (int i = 0; i < mp; i++) s += Gk[6 * i + a] * cp[6 + i];
                cpar[a] = s;
            }
            F_(sv_xform_motion)(E, r, cpar, base);
        }
        for (int j = 0; j < P->nv; j++)
            for (int a = 0; a < 6; a++) Jk[(size_t)a * nv + P->voff + j] += S[6 * j + a];
        for (int i = 0; i < nm; i++) Jk[(size_t)(6 + i) * nv + B->eta_v + i] = 1;
        /* V_k = J_k v; c_k = X c_p' + b_k, b_k = V x u_rel - u x n + X G_dot eta_dot_p + T_dot rho */
        R_ Vk[6 + VT_MAX_MODES];
        for (int a = 0; a < nb; a++) {
            R_ s = 0;
            for (int col = 0; col < nv; col++) s += Jk[(size_t)a * nv + col] * V[col];
            Vk[a] = s;
        }
        for (int a = 0; a < nb; a++) ck[a] = 0;
        if (vel) {
            R_ u[6] = {0, 0, 0, 0, 0, 0}, nn[6] = {0, 0, 0, 0, 0, 0}, ur[6], g2[6], y[6];
            for (int j = 0; j < P->nv; j++)
                for (int a = 0; a < 6; a++) u[a] += S[6 * j + a] * qd[j];
            for (int i = 0; i < mp; i++) {
                R_ gi[6];
                F_(sv_xform_motion)(E, r, Gk + 6 * i, gi);
                for (int a = 0; a < 6; a++) nn[a] += gi[a] * V[B->peta_v + i];
            }
            for (int a = 0; a < 6; a++) ur[a] = u[a] + nn[a];
            F_(sv_crm)(Vk, ur, x);
            F_(sv_xform_motion)(E, r, gd, g2);
            F_(sv_crm)(u, nn, y);
            for (int a = 0; a < 6; a++) ck[a] = base[a] + x[a] + cd[a] + (mp ? g2[a] - y[a] : 0);
        } else
            for (int a = 0; a < 6; a++) ck[a] = base[a];
        for (int a = 0; a < 6; a++) { w->bias[6 * k + a] = ck[a]; w->a0[6 * k + a] = ck[a]; w->vel[6 * k + a] = Vk[a]; }
        /* M_k(eta) and f_k */
        R_ eta[VT_MAX_MODES], M[(6 + VT_MAX_MODES) * (6 + VT_MAX_MODES)], f[6 + VT_MAX_MODES], MV[6 + VT_MAX_MODES];
        for (int i = 0; i < nm; i++) eta[i] = Q[B->eta_q + i];
        F_(modal_mass)(nm, P->mass, P->mc, P->Io, B ? B->Pt : NULL, B ? B->Pr : NULL, B ? B->Mee : NULL, eta, M);
        for (int a = 0; a < nb; a++) f[a] = 0;
        if (vel) {
            for (int a = 0; a < nb; a++) {
                R_ s = 0;
                for (int b2 = 0; b2 < nb; b2++) s += M[a * nb + b2] * Vk[b2];
                MV[a] = s;
            }
            F_(modal_inertial)(nm, B ? B->Pt : NULL, Vk, MV, f);
        }
        if (grav) {
            R_ g[3] = {m->gravity[0], m->gravity[1], m->gravity[2]}, gb[3];
            F_(m3t_mulv)(w->Ew + 9 * k, g, gb);
            F_(modal_gravity)(nm, P->mass, P->mc, B ? B->Pt : NULL, eta, gb, f);
        }
        if (spr && nm) {
            R_ ed[VT_MAX_MODES];
            for (int i = 0; i < nm; i++) ed[i] = (R_)d->v[B->eta_v + i];
            F_(modal_strain)(nm, B->Kee, B->Dee, eta, ed, f + 6);
        }
        F_(ref_applied)(m, k, w->Ew + 9 * k, 1, f);
        for (int a = 0; a < nb; a++) { /* f - M c */
            R_ s = 0;
            for (int b2 = 0; b2 < nb; b2++) s += M[a * nb + b2] * ck[b2];
            f[a] -= s;
        }
        /* the columns where J_k is nonzero, then H += J^T M J, rhs += J^T (f - M c) */
        int nc = 0;
        for (int col = 0; col < nv; col++) {
            int nz = 0;
            for (int a = 0; a < nb && !nz; a++) nz = Jk[(size_t)a * nv + col] != 0;
            if (nz) cols[nc++] = col;
        }
        for (int ia = 0; ia < nc; ia++) {
            const int ca = cols[ia];
            R_ MJ[6 + VT_MAX_MODES];
            for (int a = 0; a < nb; a++) {
                R_ s = 0;
                for (int b2 = 0; b2 < nb; b2++) s += M[a * nb + b2] * Jk[(size_t)b2 * nv + ca];
                MJ[a] = s;
            }
            for (int ib = 0; ib < nc; ib++) {
                const int cb = cols[ib];
                R_ s = 0;
                for (int a = 0; a < nb; a++) s += Jk[(size_t)a * nv + cb] * MJ[a];
                w->H[(size_t)cb * nv + ca] += s;
            }
            R_ s = 0;
            for (int a = 0; a < nb; a++) s += Jk[(size_t)a * nv + ca] * f[a];
            w->rhs[ca] += s;
        }
    }
    free(V); free(Q); free(c); free(cols);
}

/* after the solve, modal models: v_dot_i = J_i rigid rows qdd + c_i */
static void F_(ref_body_acc_modal)(const vt_model *m, F_(ref_ws) *w, const R_ *qdd, const R_ *J, const int *jo) {
    for (int k = 0; k < m->n; k++) {
        const R_ *Jk = J + (size_t)jo[k] * m->nv;
        for (int a = 0; a < 6; a++) {
            R_ s = w->bias[6 * k + a];
            for (int col = 0; col < m->nv; col++) s += Jk[(size_t)a * m->nv + col] * qdd[col];
            w->acc[6 * k + a] = s;
        }
    }
}

/* An O(n) check in this precision, independent of the passes (articulated.c): Featherstone's articulated-body
 * algorithm with dense 6 x 6 blocks (I^A, p^A = v x* I v - f_ext, U = I^A S, D = S^T U,
 * u = tau - S^T p^A), rigid trees without loops. For the long chains of the hard-case suite, where
 * the dense method is out of reach. form 0 hands the parent Featherstone's p^a = p^A + I^a c + U D^-1 u;
 * form 1 the same quantity in ERRATA's articulated-bias form p^A + I^A c + U D^-1 (u - U^T c) (the
 * passes' algebra: no I^a c, whose cancellation grows with the subtree) with I^a symmetrised.
 * Writes qdd (nv) and the body accelerations (6 per body, pass order); 1 + the pass index of a
 * singular D, or 0. */
__attribute__((unused)) static int F_(ref_aba)(const vt_model *m, const vt_data *d, int form, R_ *qdd, R_ *acc) {
    const int n = m->n, nv = m->nv;
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int app = (m->plan & VT_EFFECT_APPLIED) != 0;
    R_ *E = malloc(sizeof(R_) * 9 * (size_t)n), *r = malloc(sizeof(R_) * 3 * (size_t)n), *Ew = malloc(sizeof(R_) * 9 * (size_t)n);
    R_ *v = malloc(sizeof(R_) * 6 * (size_t)n), *c = malloc(sizeof(R_) * 6 * (size_t)n), *S = malloc(sizeof(R_) * 6 * ((size_t)nv + 1));
    R_ *IA = malloc(sizeof(R_) * 36 * (size_t)n), *pA = malloc(sizeof(R_) * 6 * (size_t)n), *tau = malloc(sizeof(R_) * ((size_t)nv + 1));
    R_ *U = malloc(sizeof(R_) * 6 * ((size_t)nv + 1)), *Dinv = malloc(sizeof(R_) * 36 * (size_t)n), *u = malloc(sizeof(R_) * ((size_t)nv + 1));
    int bad = 0;
    for (int k = 0; k < nv; k++) tau[k] = app ? (R_)d->tau[k] : 0;
    if (m->plan & VT_EFFECT_SPRINGS)
        for (int s2 = 0; s2 < m->nsprings; s2++) {
            const vt_spring *sp = &m->springs[s2];
            tau[sp->v] += -(R_)sp->k * ((R_)d->q[sp->q] - (R_)sp->qref) - (R_)sp->d * (R_)d->v[sp->v];
        }
    for (int k = 0; k < n; k++) { /* kinematics, velocities, bias accelerations, Ik^A = M, p^A */
        const vt_pbody *P = &d->pb[k];
        R_ q[7], qd[6], Ej[9], rj[3], cd[6], R0[9], t[3], sq[6] = {0, 0, 0, 0, 0, 0}, zero[6] = {0, 0, 0, 0, 0, 0};
        for (int i = 0; i < P->nq; i++) q[i] = (R_)d->q[P->qoff + i];
        for (int i = 0; i < P->nv; i++) qd[i] = vel ? (R_)d->v[P->voff + i] : 0;
        R_ *Sk = S + 6 * P->dof;
        F_(joint_kin)(&m->jg[k], q, qd, Ej, rj, Sk, cd);
        R_ p0[3] = {P->p0[0], P->p0[1], P->p0[2]};
        for (int i = 0; i < 9; i++) R0[i] = (R_)P->R0[i];
        F_(ref_place)(k, P->parent, R0, p0, Ej, rj, E + 9 * k, r + 3 * k, Ew, NULL);
        F_(sv_xform_motion)(E + 9 * k, r + 3 * k, P->parent >= 0 ? v + 6 * P->parent : zero, v + 6 * k);
        for (int j = 0; j < P->nv; j++)
            for (int a = 0; a < 6; a++) sq[a] += Sk[6 * j + a] * qd[j];
        for (int a = 0; a < 6; a++) v[6 * k + a] += sq[a];
        R_ x[6];
        F_(sv_crm)(v + 6 * k, sq, x);
        for (int a = 0; a < 6; a++) c[6 * k + a] = vel ? x[a] + cd[a] : 0;
        R_ *Ik = IA + 36 * k, h[6], f[6];
        F_(ref_body_M)(P, Ik);
        F_(ref_mv6)(Ik, v + 6 * k, h);
        F_(sv_crf)(v + 6 * k, h, f);
        for (int a = 0; a < 6; a++) pA[6 * k + a] = vel ? f[a] : 0;
        if (grav) {
            R_ g[3] = {m->gravity[0], m->gravity[1], m->gravity[2]}, gb[3], mc[3] = {P->mc[0], P->mc[1], P->mc[2]};
            F_(m3t_mulv)(Ew + 9 * k, g, gb);
            F_(v3_cross)(mc, gb, t);
            for (int i = 0; i < 3; i++) { pA[6 * k + i] -= (R_)P->mass * gb[i]; pA[6 * k + 3 + i] -= t[i]; }
        }
        F_(ref_applied)(m, k, Ew + 9 * k, -1, pA + 6 * k);
    }
    for (int k = n - 1; k >= 0 && !bad; k--) { /* children first */
        const vt_pbody *P = &m->pb[k];
        const int K = P->nv;
        R_ *Ik = IA + 36 * k, *p = pA + 6 * k, *Uk = U + 6 * P->dof, *Sk = S + 6 * P->dof, *Di = Dinv + 36 * k;
        R_ D[36], Ia[36], pa[6], Dm[36];
        for (int j = 0; j < K; j++) F_(ref_mv6)(Ik, Sk + 6 * j, Uk + 6 * j);
        for (int i = 0; i < K; i++) {
            for (int j = 0; j < K; j++) {
                R_ x = 0;
                for (int a = 0; a < 6; a++) x += Sk[6 * i + a] * Uk[6 * j + a];
                D[i * K + j] = x;
            }
            R_ x = tau[P->voff + i];
            for (int a = 0; a < 6; a++) x -= Sk[6 * i + a] * p[a];
            u[P->voff + i] = x;
        }
        /* D^-1 by Gauss-Jordan with partial pivoting (K <= 6) */
        for (int i = 0; i < K * K; i++) { Dm[i] = D[i]; Di[i] = (i % (K + 1) == 0); }
        for (int col = 0; col < K && !bad; col++) {
            int piv = col;
            for (int i = col + 1; i < K; i++) if (VT_FABS(Dm[i * K + col]) > VT_FABS(Dm[piv * K + col])) piv = i;
            if (!(VT_FABS(Dm[piv * K + col]) > 0)) { bad = k + 1; break; }
            for (int j = 0; j < K; j++) {
                R_ t1 = Dm[col * K + j]; Dm[col * K + j] = Dm[piv * K + j]; Dm[piv * K + j] = t1;
                R_ t2 = Di[col * K + j]; Di[col * K + j] = Di[piv * K + j]; Di[piv * K + j] = t2;
            }
            R_ dd = Dm[col * K + col];
            for (int j = 0; j < K; j++) { Dm[col * K + j] /= dd; Di[col * K + j] /= dd; }
            for (int i = 0; i < K; i++)
                if (i != col) {
                    R_ f = Dm[i * K + col];
                    for (int j = 0; j < K; j++) { Dm[i * K + j] -= f * Dm[col * K + j]; Di[i * K + j] -= f * Di[col * K + j]; }
                }
        }
        if (bad || P->parent < 0) continue;
        /* Ik^a = Ik^A - U D^-1 U^T; p^a = p^A + Ik^a c + U D^-1 u */
        R_ W[36], y[6];
        for (int a = 0; a < 6; a++)
            for (int j = 0; j < K; j++) {
                R_ x = 0;
                for (int l = 0; l < K; l++) x += Uk[6 * l + a] * Di[l * K + j];
                W[a * 6 + j] = x; /* U D^-1 */
            }
        for (int a = 0; a < 6; a++)
            for (int b = 0; b < 6; b++) {
                R_ x = Ik[a * 6 + b];
                for (int j = 0; j < K; j++) x -= W[a * 6 + j] * Uk[6 * j + b];
                Ia[a * 6 + b] = x;
            }
        if (form == 0) {
            F_(ref_mv6)(Ia, c + 6 * k, y);
            for (int a = 0; a < 6; a++) {
                R_ x = p[a] + y[a];
                for (int j = 0; j < K; j++) x += W[a * 6 + j] * u[P->voff + j];
                pa[a] = x;
            }
        } else {
            R_ w6[6], al[6];
            for (int a = 0; a < 6; a++)
                for (int b = 0; b < a; b++) Ia[a * 6 + b] = Ia[b * 6 + a] = (Ia[a * 6 + b] + Ia[b * 6 + a]) / 2;
            for (int j = 0; j < K; j++) {
                R_ x = u[P->voff + j];
                for (int a = 0; a < 6; a++) x -= Uk[6 * j + a] * c[6 * k + a];
                w6[j] = x;
            }
            for (int i = 0; i < K; i++) {
                R_ x = 0;
                for (int j = 0; j < K; j++) x += Di[i * K + j] * w6[j];
                al[i] = x;
            }
            F_(ref_mv6)(Ik, c + 6 * k, y);
            for (int a = 0; a < 6; a++) {
                R_ x = p[a] + y[a];
                for (int j = 0; j < K; j++) x += Uk[6 * j + a] * al[j];
                pa[a] = x;
            }
        }
        R_ X[36], t6[6];
        F_(ref_X)(E + 9 * k, r + 3 * k, X);
        F_(ref_add_to_parent)(X, Ia, IA + 36 * P->parent);
        F_(ref_mtv6)(X, pa, t6);
        for (int a = 0; a < 6; a++) pA[6 * P->parent + a] += t6[a];
    }
    for (int k = 0; k < n && !bad; k++) { /* parents first */
        const vt_pbody *P = &m->pb[k];
        const int K = P->nv;
        R_ ap[6], zero[6] = {0, 0, 0, 0, 0, 0}, w[6];
        F_(sv_xform_motion)(E + 9 * k, r + 3 * k, P->parent >= 0 ? acc + 6 * P->parent : zero, ap);
        for (int a = 0; a < 6; a++) ap[a] += c[6 * k + a];
        const R_ *Uk = U + 6 * P->dof, *Sk = S + 6 * P->dof, *Di = Dinv + 36 * k;
        for (int i = 0; i < K; i++) {
            R_ x = u[P->voff + i];
            for (int a = 0; a < 6; a++) x -= Uk[6 * i + a] * ap[a];
            w[i] = x;
        }
        for (int i = 0; i < K; i++) {
            R_ x = 0;
            for (int j = 0; j < K; j++) x += Di[i * K + j] * w[j];
            qdd[P->voff + i] = x;
        }
        for (int a = 0; a < 6; a++) {
            R_ x = ap[a];
            for (int j = 0; j < K; j++) x += Sk[6 * j + a] * qdd[P->voff + j];
            acc[6 * k + a] = x;
        }
    }
    free(E); free(r); free(Ew); free(v); free(c); free(S); free(IA); free(pA); free(tau); free(U); free(Dinv); free(u);
    return bad;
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


/* symmetric r x r (row-major, destroyed): eigenvalues ev, eigenvectors in V's columns (cyclic Jacobi) */
static void F_(ref_jacobi)(int r, R_ *A, R_ *V, R_ *ev) {
    for (int i = 0; i < r * r; i++) V[i] = (i % (r + 1) == 0);
    for (int sweep = 0; sweep < 100; sweep++) {
        R_ off = 0, on = 0;
        for (int i = 0; i < r; i++)
            for (int j = 0; j < r; j++) { if (i != j) off += A[i * r + j] * A[i * r + j]; else on += A[i * r + j] * A[i * r + j]; }
        if (off <= on * (R_)1e-36 || off == 0) break;
        for (int p = 0; p < r - 1; p++)
            for (int q = p + 1; q < r; q++) {
                R_ apq = A[p * r + q];
                if (apq == 0) continue;
                R_ th = (A[q * r + q] - A[p * r + p]) / (2 * apq);
                R_ t = (th >= 0 ? 1 : -1) / ((th >= 0 ? th : -th) + VT_SQRT(th * th + 1));
                R_ c = 1 / VT_SQRT(t * t + 1), sn = t * c;
                for (int k = 0; k < r; k++) {
                    R_ akp = A[k * r + p], akq = A[k * r + q];
                    A[k * r + p] = c * akp - sn * akq; A[k * r + q] = sn * akp + c * akq;
                }
                for (int k = 0; k < r; k++) {
                    R_ apk = A[p * r + k], aqk = A[q * r + k];
                    A[p * r + k] = c * apk - sn * aqk; A[q * r + k] = sn * apk + c * aqk;
                }
                for (int k = 0; k < r; k++) {
                    R_ vkp = V[k * r + p], vkq = V[k * r + q];
                    V[k * r + p] = c * vkp - sn * vkq; V[k * r + q] = sn * vkp + c * vkq;
                }
            }
    }
    for (int i = 0; i < r; i++) ev[i] = A[i * r + i];
}

/* The loops in the dense reference: with H = L L^T (L in H's lower triangle) and qdd = the free
 * accelerations, J = C^Gamma T (rows x nv), K = J H^-1 J^T, d = -(C_dot v + C a0) - J qdd;
 * minimum-norm lambda over the eigenvalues above tol; qdd += H^-1 J^T lambda. The Schur complement
 * of [[H, -J^T], [J, 0]]. Returns 0, or 1 + the loop index when the system is inconsistent. */
/* J = C^Gamma T (rows x nv, row-major, zeroed here) and cd = C_dot v + C a0 (rows) at the
 * workspace's kinematics (after ref_assemble) */
static void F_(ref_loop_jacobian)(const vt_model *m, F_(ref_ws) *w, R_ *J, R_ *cd) {
    const int nv = m->nv, vel = (m->plan & VT_EFFECT_VELOCITY) != 0;
    for (int k = 0; k < m->nrows * nv; k++) J[k] = 0;
    R_ *Tb = calloc((size_t)6 * nv + 1, sizeof(R_));
    for (int l = 0; l < m->nloops; l++) {
        const vt_mloop *L = &m->loops[l];
        F_(loop_end) ends[2];
        for (int e = 0; e < 2; e++) {
            int k = L->body[e];
            memset(&ends[e], 0, sizeof ends[e]);
            if (k < 0) { ends[e].E[0] = ends[e].E[4] = ends[e].E[8] = 1; continue; }
            for (int c = 0; c < 9; c++) ends[e].E[c] = w->Ew[9 * k + c];
            for (int c = 0; c < 3; c++) ends[e].r[c] = w->rw[3 * k + c];
            for (int c = 0; c < 6; c++) ends[e].v[c] = w->vel[6 * k + c];
        }
        R_ phi[6], CA[36], CB[36], cdv[6];
        F_(loop_eval)(L->type, L->length, (const double (*)[3])L->rho, (const double (*)[9])L->Rl, &ends[0], &ends[1], vel,
                      phi, CA, CB, cdv);
        for (int i = 0; i < L->rows; i++) cd[L->row + i] = cdv[i];
        for (int e = 0; e < 2; e++) {
            int k0 = L->body[e];
            if (k0 < 0) continue;
            const R_ *C = e ? CB : CA;
            /* body Jacobian of k0: columns X(k0 <- j) T_jj up the path */
            R_ T[36], X[36], T2[36];
            for (int c = 0; c < 36; c++) T[c] = (c % 7 == 0);
            for (int c = 0; c < 6 * nv; c++) Tb[c] = 0;
            if (w->Jm) /* modal models: the rigid rows of the stored body Jacobian (nodes included) */
                for (int q = 0; q < nv; q++)
                    for (int a = 0; a < 6; a++) Tb[(size_t)6 * q + a] = w->Jm[(size_t)(w->jo[k0] + a) * nv + q];
            for (int k = k0; k >= 0 && !w->Jm; k = m->pb[k].parent) {
                const vt_pbody *P = &m->pb[k];
                const R_ *S = w->S + 6 * P->dof;
                for (int j = 0; j < P->nv; j++)
                    for (int c = 0; c < 6; c++) {
                        R_ x = 0;
                        for (int t = 0; t < 6; t++) x += T[6 * c + t] * S[6 * j + t];
                        Tb[(size_t)6 * (P->voff + j) + c] = x;
                    }
                F_(ref_X)(w->El + 9 * k, w->rl + 3 * k, X);
                for (int i = 0; i < 6; i++)
                    for (int j = 0; j < 6; j++) {
                        R_ x = 0;
                        for (int t = 0; t < 6; t++) x += T[6 * i + t] * X[6 * t + j];
                        T2[6 * i + j] = x;
                    }
                for (int c = 0; c < 36; c++) T[c] = T2[c];
            }
            for (int i = 0; i < L->rows; i++) {
                for (int q = 0; q < nv; q++) {
                    R_ x = 0;
                    for (int c = 0; c < 6; c++) x += C[6 * i + c] * Tb[(size_t)6 * q + c];
                    J[(size_t)(L->row + i) * nv + q] += x;
                }
                for (int c = 0; c < 6; c++) cd[L->row + i] += C[6 * i + c] * w->a0[6 * k0 + c];
            }
        }
    }
    free(Tb);
}

static int F_(ref_loops)(const vt_model *m, F_(ref_ws) *w, R_ *qdd, double *lambda_out, int *rank_out) {
    const int nv = m->nv, r = m->nrows;
    R_ *J = calloc((size_t)r * nv + 1, sizeof(R_)), *cd = calloc((size_t)r + 1, sizeof(R_));
    R_ *Y = calloc((size_t)r * nv + 1, sizeof(R_)), *K = calloc((size_t)r * r + 1, sizeof(R_));
    R_ *V = calloc((size_t)r * r + 1, sizeof(R_)), *ev = calloc((size_t)r + 1, sizeof(R_));
    R_ *dd = calloc((size_t)r + 1, sizeof(R_)), *lam = calloc((size_t)r + 1, sizeof(R_));
    int bad = 0;
    F_(ref_loop_jacobian)(m, w, J, cd);
    /* Y = L^-1 J^T (column by row of J), K = Y^T Y, d = -cd - J qdd */
    for (int a = 0; a < r; a++) {
        R_ *y = Y + (size_t)a * nv;
        for (int i = 0; i < nv; i++) {
            R_ x = J[(size_t)a * nv + i];
            for (int t = 0; t < i; t++) x -= w->H[(size_t)i * nv + t] * y[t];
            y[i] = x / w->H[(size_t)i * nv + i];
        }
        R_ s = -cd[a];
        for (int q = 0; q < nv; q++) s -= J[(size_t)a * nv + q] * qdd[q];
        dd[a] = s;
    }
    for (int a = 0; a < r; a++)
        for (int c = 0; c < r; c++) {
            R_ x = 0;
            for (int q = 0; q < nv; q++) x += Y[(size_t)a * nv + q] * Y[(size_t)c * nv + q];
            K[a * r + c] = x;
        }
    R_ *K0 = calloc((size_t)r * r + 1, sizeof(R_));
    for (int i = 0; i < r * r; i++) K0[i] = K[i];
    /* clearly regular (every Cholesky pivot far above the rank tolerance): solve directly */
    int regular = 1;
    R_ dmax = 0;
    for (int i = 0; i < r; i++) dmax = K[i * r + i] > dmax ? K[i * r + i] : dmax;
    for (int j = 0; j < r && regular; j++) {
        R_ x = K[j * r + j];
        for (int t = 0; t < j; t++) x -= K[j * r + t] * K[j * r + t];
        if (!(x > (R_)1e4 * (R_)m->rank_tol * dmax)) { regular = 0; break; }
        x = VT_SQRT(x);
        K[j * r + j] = x;
        for (int i = j + 1; i < r; i++) {
            R_ y = K[i * r + j];
            for (int t = 0; t < j; t++) y -= K[i * r + t] * K[j * r + t];
            K[i * r + j] = y / x;
        }
    }
    if (regular) {
        for (int i = 0; i < r; i++) {
            R_ x = dd[i];
            for (int t = 0; t < i; t++) x -= K[i * r + t] * lam[t];
            lam[i] = x / K[i * r + i];
        }
        for (int i = r - 1; i >= 0; i--) {
            R_ x = lam[i];
            for (int t = i + 1; t < r; t++) x -= K[t * r + i] * lam[t];
            lam[i] = x / K[i * r + i];
        }
        if (rank_out) *rank_out = r;
        goto apply;
    }
    for (int i = 0; i < r * r; i++) K[i] = K0[i];
    F_(ref_jacobi)(r, K, V, ev);
    R_ emax = 0;
    for (int i = 0; i < r; i++) emax = ev[i] > emax ? ev[i] : (-ev[i] > emax ? -ev[i] : emax);
    R_ tol = (R_)m->rank_tol * emax;
    int rank = 0;
    for (int j = 0; j < r; j++) {
        R_ x = 0;
        for (int i = 0; i < r; i++) x += V[i * r + j] * dd[i];
        int keep = (ev[j] > tol || -ev[j] > tol);
        rank += keep;
        ev[j] = keep ? x / ev[j] : 0;
    }
    for (int i = 0; i < r; i++) {
        R_ x = 0;
        for (int j = 0; j < r; j++) x += V[i * r + j] * ev[j];
        lam[i] = x;
    }
    R_ res = 0, dn = 0, ln = 0;
    for (int i = 0; i < r; i++) {
        R_ x = -dd[i];
        for (int j = 0; j < r; j++) x += K0[i * r + j] * lam[j];
        res = (x > res ? x : (-x > res ? -x : res));
        dn = dd[i] > dn ? dd[i] : (-dd[i] > dn ? -dd[i] : dn);
        ln = lam[i] > ln ? lam[i] : (-lam[i] > ln ? -lam[i] : ln);
    }
    if (res > (R_)1e-8 * dn + (R_)1e-14 * emax * ln + (R_)1e-300) bad = 1;
    if (rank_out) *rank_out = rank;
apply:;
    /* qdd += H^-1 J^T lambda */
    R_ *g = calloc((size_t)nv + 1, sizeof(R_));
    for (int q = 0; q < nv; q++) {
        R_ x = 0;
        for (int a = 0; a < r; a++) x += J[(size_t)a * nv + q] * lam[a];
        g[q] = x;
    }
    for (int i = 0; i < nv; i++) {
        R_ x = g[i];
        for (int t = 0; t < i; t++) x -= w->H[(size_t)i * nv + t] * g[t];
        g[i] = x / w->H[(size_t)i * nv + i];
    }
    for (int i = nv - 1; i >= 0; i--) {
        R_ x = g[i];
        for (int t = i + 1; t < nv; t++) x -= w->H[(size_t)t * nv + i] * g[t];
        g[i] = x / w->H[(size_t)i * nv + i];
    }
    for (int q = 0; q < nv; q++) qdd[q] += g[q];
    if (lambda_out) for (int a = 0; a < r; a++) lambda_out[a] = (double)lam[a];
    free(J); free(cd); free(Y); free(K); free(V); free(ev); free(dd); free(lam); free(K0); free(g);
    return bad;
}

#undef R_
#undef F_
