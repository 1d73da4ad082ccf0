/* Cut-joint kinematics (model.md "Cut joints") as a precision template: phi, its Jacobians on the
 * two bodies' velocities (C^Gamma, Eq. 12, acting on body-coordinate v_A, v_B) and the velocity
 * product C_dot v of phi_ddot = C v_dot + C_dot v. Shared by loops.c and the dense reference.
 *
 * An end X (frame at rho, Rl in body X, whose pose is E, r and velocity v = [v; w]):
 *   p = r + E rho, R = E Rl, p_dot = J_p v with J_p = E [E3, -[rho]x], omega = E w (J_w = E [0, E3]),
 *   p_ddot = J_p v_dot + E (w x (v + w x rho)) (the second term: its velocity product).
 * With D = p_b - p_a:
 *   ball:     phi = R_a^T D; phi_ddot = R_a^T [D_dd - omega_a_dot x D - 2 omega_a x D_dot
 *                                               + omega_a x (omega_a x D)]
 *   hinge:    + z_a . x_b, z_a . y_b; d/dt (z_a . x_b) = (z_a x x_b) . (omega_a - omega_b)
 *   weld:     + vee(Q - Q^T) / 2 with Q = R_a^T R_b; its rate is 1/2 (tr(Q) E3 - Q) u,
 *             u = R_a^T (omega_b - omega_a)  (from [u]x Q + Q^T [u]x = [(tr(Q) E3 - Q) u]x)
 *   distance: |D| - length; rate n . D_dot, n = D / |D|.
 */
#define R_ VT_REAL
#define F_ VT_SFX

typedef struct {
    R_ E[9], r[3], v[6]; /* pose and body velocity of the end's body (identity, zero: the world) */
} F_(loop_end);

typedef struct {
    R_ p[3], R[9];          /* frame origin and rotation in the world */
    R_ pd[3], om[3], avp[3];/* p_dot, omega, the velocity product of p_ddot */
    R_ Jp[18], Jw[18];      /* 3 x 6, row-major */
} F_(end_kin);

static void F_(end_eval)(const F_(loop_end) *X, const double rho_d[3], const double Rl_d[9], F_(end_kin) *K) {
    R_ rho[3] = {rho_d[0], rho_d[1], rho_d[2]}, Rl[9], t[3], u[3];
    for (int k = 0; k < 9; k++) Rl[k] = Rl_d[k];
    F_(m3_mulv)(X->E, rho, t);
    for (int k = 0; k < 3; k++) K->p[k] = X->r[k] + t[k];
    F_(m3_mul)(X->E, Rl, K->R);
    /* J_p = E [E3, -[rho]x], J_w = E [0, E3] */
    R_ rx[9] = {0, -rho[2], rho[1], rho[2], 0, -rho[0], -rho[1], rho[0], 0}, Er[9];
    F_(m3_mul)(X->E, rx, Er);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            K->Jp[6 * i + j] = X->E[3 * i + j];
            K->Jp[6 * i + 3 + j] = -Er[3 * i + j];
            K->Jw[6 * i + j] = 0;
            K->Jw[6 * i + 3 + j] = X->E[3 * i + j];
        }
    const R_ *v = X->v, *w = X->v + 3;
    F_(v3_cross)(w, rho, t);
    for (int k = 0; k < 3; k++) t[k] += v[k];
    F_(m3_mulv)(X->E, t, K->pd);
    F_(m3_mulv)(X->E, w, K->om);
    F_(v3_cross)(w, t, u);
    F_(m3_mulv)(X->E, u, K->avp);
}

/* rows x 6 += M (rows x 3) J (3 x 6) */
static void F_(mat_3x6)(int rows, const R_ *M, const R_ *J, R_ *out, R_ s) {
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < 6; j++)
            out[6 * i + j] += s * (M[3 * i] * J[j] + M[3 * i + 1] * J[6 + j] + M[3 * i + 2] * J[12 + j]);
}

static int F_(loop_rows)(int type) { return type == VT_LOOP_BALL ? 3 : type == VT_LOOP_HINGE ? 5 : type == VT_LOOP_WELD ? 6 : 1; }

/* phi (rows), C_A and C_B (rows x 6, row-major, zeroed here), C_dot v (rows; zero when !vel).
 * Returns 0 when the constraint is singular at this state (a distance loop of zero length). */
static int F_(loop_eval)(int type, double length, const double rho[2][3], const double Rl[2][9],
                         const F_(loop_end) *A, const F_(loop_end) *B, int vel, R_ *phi, R_ *CA, R_ *CB, R_ *cdv) {
    F_(end_kin) a, b;
    F_(end_eval)(A, rho[0], Rl[0], &a);
    F_(end_eval)(B, rho[1], Rl[1], &b);
    int rows = F_(loop_rows)(type);
    for (int k = 0; k < 6 * rows; k++) CA[k] = CB[k] = 0;
    R_ D[3], Dd[3], t[3], s[3];
    for (int k = 0; k < 3; k++) { D[k] = b.p[k] - a.p[k]; Dd[k] = b.pd[k] - a.pd[k]; }
    R_ RaT[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) RaT[3 * i + j] = a.R[3 * j + i];
    if (type == VT_LOOP_DISTANCE) {
        R_ L = VT_SQRT(F_(v3_dot)(D, D));
        if (!(L > 0)) return 0;
        R_ n[3] = {D[0] / L, D[1] / L, D[2] / L};
        phi[0] = L - length;
        F_(mat_3x6)(1, n, b.Jp, CB, 1);
        F_(mat_3x6)(1, n, a.Jp, CA, -1);
        R_ nd = F_(v3_dot)(n, Dd);
        cdv[0] = vel ? n[0] * (b.avp[0] - a.avp[0]) + n[1] * (b.avp[1] - a.avp[1]) + n[2] * (b.avp[2] - a.avp[2]) +
                           (F_(v3_dot)(Dd, Dd) - nd * nd) / L
                     : 0;
        return 1;
    }
    /* ball rows */
    F_(m3t_mulv)(a.R, D, phi);
    F_(mat_3x6)(3, RaT, b.Jp, CB, 1);
    F_(mat_3x6)(3, RaT, a.Jp, CA, -1);
    { /* + R_a^T [D]x J_w,a on A */
        R_ Dx[9] = {0, -D[2], D[1], D[2], 0, -D[0], -D[1], D[0], 0}, M[9];
        F_(m3_mul)(RaT, Dx, M);
        F_(mat_3x6)(3, M, a.Jw, CA, 1);
    }
    if (vel) {
        R_ x[3];
        F_(v3_cross)(a.om, Dd, t);
        F_(v3_cross)(a.om, D, s);
        F_(v3_cross)(a.om, s, x);
        for (int k = 0; k < 3; k++) s[k] = b.avp[k] - a.avp[k] - 2 * t[k] + x[k];
        F_(m3t_mulv)(a.R, s, cdv);
    } else cdv[0] = cdv[1] = cdv[2] = 0;
    if (type == VT_LOOP_HINGE) {
        R_ za[3] = {a.R[2], a.R[5], a.R[8]};
        R_ dw[3] = {a.om[0] - b.om[0], a.om[1] - b.om[1], a.om[2] - b.om[2]};
        for (int r = 0; r < 2; r++) {
            R_ xb[3] = {b.R[r], b.R[3 + r], b.R[6 + r]}, n[3], c1[3], c2[3], c3[3];
            phi[3 + r] = F_(v3_dot)(za, xb);
            F_(v3_cross)(za, xb, n);
            F_(mat_3x6)(1, n, a.Jw, CA + 6 * (3 + r), 1);
            F_(mat_3x6)(1, n, b.Jw, CB + 6 * (3 + r), -1);
            if (vel) {
                F_(v3_cross)(a.om, za, c1);
                F_(v3_cross)(c1, xb, c2);
                F_(v3_cross)(b.om, xb, c1);
                F_(v3_cross)(za, c1, c3);
                cdv[3 + r] = (c2[0] + c3[0]) * dw[0] + (c2[1] + c3[1]) * dw[1] + (c2[2] + c3[2]) * dw[2];
            } else cdv[3 + r] = 0;
        }
    } else if (type == VT_LOOP_WELD) {
        R_ Q[9];
        F_(m3t_mul)(a.R, b.R, Q);
        phi[3] = (Q[7] - Q[5]) / 2;
        phi[4] = (Q[2] - Q[6]) / 2;
        phi[5] = (Q[3] - Q[1]) / 2;
        R_ tr = Q[0] + Q[4] + Q[8], G[9], M[9];
        for (int k = 0; k < 9; k++) G[k] = (k % 4 == 0 ? tr : 0) - Q[k];
        F_(m3_mul)(G, RaT, M);
        for (int k = 0; k < 9; k++) M[k] *= (R_)0.5;
        F_(mat_3x6)(3, M, b.Jw, CB + 18, 1);
        F_(mat_3x6)(3, M, a.Jw, CA + 18, -1);
        if (vel) {
            R_ dw[3] = {b.om[0] - a.om[0], b.om[1] - a.om[1], b.om[2] - a.om[2]}, u[3], ux[9], Qd[9], c[3], m1[3];
            F_(m3t_mulv)(a.R, dw, u);
            R_ uxx[9] = {0, -u[2], u[1], u[2], 0, -u[0], -u[1], u[0], 0};
            for (int k = 0; k < 9; k++) ux[k] = uxx[k];
            F_(m3_mul)(ux, Q, Qd);
            R_ trd = Qd[0] + Qd[4] + Qd[8], Gd[9], gu[3];
            for (int k = 0; k < 9; k++) Gd[k] = (k % 4 == 0 ? trd : 0) - Qd[k];
            F_(m3_mulv)(Gd, u, gu);
            F_(v3_cross)(a.om, dw, c);
            F_(m3_mulv)(M, c, m1);
            for (int k = 0; k < 3; k++) cdv[3 + k] = (R_)0.5 * gu[k] - m1[k];
        } else cdv[3] = cdv[4] = cdv[5] = 0;
    }
    return 1;
}

#undef R_
#undef F_
