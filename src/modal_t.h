/* Modal-body kinematics and forces (model.md "Nonrigid (modal) body") as a precision template,
 * instantiated in joints.h for double (the passes, modal.c) and long double (the dense reference).
 *
 * A node on a modal parent moves the joint's input frame to p0 + Phi eta and turns it by
 * exp([Psi eta]x) in parent axes. Its velocity in parent coordinates, at the parent's origin, is
 * G eta_dot with column i  G_i = [Phi_i + p_n x (J_l Psi_i); J_l Psi_i]  (p_n the moved origin,
 * J_l the left Jacobian of SO(3) at theta = Psi eta); the part of its time derivative that does not
 * come from eta_ddot is G_dot eta_dot = [(Phi eta_dot) x w_n + p_n x dw; dw], w_n = J_l theta_dot,
 * dw = (d/dt J_l) theta_dot. These enter the seed's R_{i,i-1} (Eq. 6) and b_i (Eq. 8). */
#define R_ VT_REAL
#define F_ VT_SFX

/* alpha = (1 - cos a) / a^2, beta = (a - sin a) / a^3, sinc = sin a / a and the derivatives
 * alpha'(a) / a, beta'(a) / a, by series below a = 0.1 (the closed forms cancel there) */
VT_INLINE void F_(so3_coeffs)(R_ a2, R_ *sinc, R_ *alpha, R_ *beta, R_ *dalpha, R_ *dbeta) {
    if (a2 < (R_)0.01) { /* the series' divisors as reciprocals folded at compile time: no division here */
        R_ x = a2;
#define INV_(c) ((R_)1 / (R_)(c))
        *sinc = 1 - x * INV_(6) * (1 - x * INV_(20) * (1 - x * INV_(42) * (1 - x * INV_(72))));
        *alpha = (R_)0.5 * (1 - x * INV_(12) * (1 - x * INV_(30) * (1 - x * INV_(56) * (1 - x * INV_(90)))));
        *beta = (1 - x * INV_(20) * (1 - x * INV_(42) * (1 - x * INV_(72) * (1 - x * INV_(110))))) * INV_(6);
        *dalpha = -INV_(12) + x * INV_(180) - x * x * INV_(6720) + x * x * x * INV_(453600);
        *dbeta = -INV_(60) + x * INV_(1260) - x * x * INV_(60480) + x * x * x * INV_(4989600);
#undef INV_
        return;
    }
    R_ a = VT_SQRT(a2), s = VT_SIN(a), c1 = 1 - VT_COS(a);
    *sinc = s / a;
    *alpha = c1 / a2;
    *beta = (a - s) / (a2 * a);
    *dalpha = (a * s - 2 * c1) / (a2 * a2);
    *dbeta = (a * c1 - 3 * (a - s)) / (a2 * a2 * a);
}

/* E = exp([th]x) */
static inline void F_(so3_exp)(const R_ th[3], R_ E[9]) {
    R_ sinc, al, be, da, db;
    F_(so3_coeffs)(F_(v3_dot)(th, th), &sinc, &al, &be, &da, &db);
    R_ K[9] = {0, -th[2], th[1], th[2], 0, -th[0], -th[1], th[0], 0}, K2[9];
    F_(m3_mul)(K, K, K2);
    for (int t = 0; t < 9; t++) E[t] = (t % 4 == 0) + sinc * K[t] + al * K2[t];
}

/* the node's pose: (Phi, Psi, eta_p, p0, R0) => moved origin pn and rotation Rn = exp([Psi eta]x) R0;
 * theta = Psi eta. Phi, Psi row-major 3 x mp. */
static inline void F_(node_pose)(int mp, const double *Phi, const double *Psi, const R_ *eta, const double p0[3],
                                 const double R0[9], R_ pn[3], R_ Rn[9], R_ th[3]) {
    for (int r = 0; r < 3; r++) {
        R_ x = (R_)p0[r], t = 0;
        for (int i = 0; i < mp; i++) { x += (R_)Phi[r * mp + i] * eta[i]; t += (R_)Psi[r * mp + i] * eta[i]; }
        pn[r] = x;
        th[r] = t;
    }
    R_ E[9], R0r[9];
    F_(so3_exp)(th, E);
    for (int t = 0; t < 9; t++) R0r[t] = (R_)R0[t];
    F_(m3_mul)(E, R0r, Rn);
}

/* the node's velocity matrix G (6 x mp, column i at G + 6 i, parent coordinates at the parent's
 * origin) and, when etad is given, G_dot eta_dot (6) */
static inline void F_(node_rates)(int mp, const double *Phi, const double *Psi, const R_ pn[3], const R_ th[3],
                                  const R_ *etad, R_ *G, R_ gdot[6]) {
    R_ sinc, al, be, da, db;
    F_(so3_coeffs)(F_(v3_dot)(th, th), &sinc, &al, &be, &da, &db);
    for (int i = 0; i < mp; i++) {
        R_ s[3] = {(R_)Psi[i], (R_)Psi[mp + i], (R_)Psi[2 * mp + i]}, t1[3], t2[3], w[3], lin[3];
        F_(v3_cross)(th, s, t1);
        F_(v3_cross)(th, t1, t2);
        for (int r = 0; r < 3; r++) w[r] = s[r] + al * t1[r] + be * t2[r]; /* J_l Psi_i */
        F_(v3_cross)(pn, w, lin);
        R_ *g = G + 6 * i;
        for (int r = 0; r < 3; r++) { g[r] = (R_)Phi[r * mp + i] + lin[r]; g[3 + r] = w[r]; }
    }
    if (!etad) return;
    R_ thd[3] = {0, 0, 0}, pd[3] = {0, 0, 0};
    for (int r = 0; r < 3; r++)
        for (int i = 0; i < mp; i++) { thd[r] += (R_)Psi[r * mp + i] * etad[i]; pd[r] += (R_)Phi[r * mp + i] * etad[i]; }
    /* w_n = J_l thd; dw = (alpha'/a)(th.thd) th x thd + (beta'/a)(th.thd) th x (th x thd) + beta thd x (th x thd) */
    R_ t1[3], t2[3], t3[3], wn[3], dw[3], a[3], b[3];
    F_(v3_cross)(th, thd, t1);
    F_(v3_cross)(th, t1, t2);
    F_(v3_cross)(thd, t1, t3);
    R_ tt = F_(v3_dot)(th, thd);
    for (int r = 0; r < 3; r++) {
        wn[r] = thd[r] + al * t1[r] + be * t2[r];
        dw[r] = da * tt * t1[r] + db * tt * t2[r] + be * t3[r];
    }
    F_(v3_cross)(pd, wn, a);
    F_(v3_cross)(pn, dw, b);
    for (int r = 0; r < 3; r++) { gdot[r] = a[r] + b[r]; gdot[3 + r] = dw[r]; }
}

/* M_i(eta), dense nb x nb (nb = 6 + m), row-major: [[m E3, -[S]x, Pt], [[S]x, I_o, Pr], [Pt^T, Pr^T, Mee]],
 * S = m c + Pt eta. m = 0 gives the rigid mass matrix with first moment S. */
static inline void F_(modal_mass)(int m, double mass, const double mc[3], const double Io[6], const double *Pt,
                                  const double *Pr, const double *Mee, const R_ *eta, R_ *M) {
    const int nb = 6 + m;
    R_ S[3];
    for (int r = 0; r < 3; r++) {
        R_ x = (R_)mc[r];
        for (int i = 0; i < m; i++) x += (R_)Pt[r * m + i] * eta[i];
        S[r] = x;
    }
    for (int t = 0; t < nb * nb; t++) M[t] = 0;
    R_ Sx[9] = {0, -S[2], S[1], S[2], 0, -S[0], -S[1], S[0], 0};
    R_ I[9] = {Io[0], Io[3], Io[4], Io[3], Io[1], Io[5], Io[4], Io[5], Io[2]};
    for (int r = 0; r < 3; r++) {
        M[r * nb + r] = (R_)mass;
        for (int c = 0; c < 3; c++) {
            M[r * nb + 3 + c] = -Sx[3 * r + c];
            M[(3 + r) * nb + c] = Sx[3 * r + c];
            M[(3 + r) * nb + 3 + c] = I[3 * r + c];
        }
        for (int i = 0; i < m; i++) {
            M[r * nb + 6 + i] = M[(6 + i) * nb + r] = (R_)Pt[r * m + i];
            M[(3 + r) * nb + 6 + i] = M[(6 + i) * nb + 3 + r] = (R_)Pr[r * m + i];
        }
    }
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) M[(6 + i) * nb + 6 + j] = (R_)Mee[i * m + j];
}

/* f_inertial (model.md, Boltzmann-Hamel in body coordinates) of body velocity V = [v; w; etad]
 * given M V = [p; h; pi]: -[w x p + w x (Pt etad); w x h + v x p + (Pt etad) x v; -Pt^T (v x w)].
 * Adds into f (nb). */
static inline __attribute__((always_inline)) void F_(modal_inertial)(int m, const double *Pt, const R_ *V, const R_ *MV, R_ *f) {
    const R_ *v = V, *w = V + 3, *etad = V + 6, *p = MV, *h = MV + 3;
    R_ pe[3] = {0, 0, 0}, t[3], u[3], vw[3];
    for (int r = 0; r < 3; r++)
        for (int i = 0; i < m; i++) pe[r] += (R_)Pt[r * m + i] * etad[i];
    R_ pp[3] = {p[0] + pe[0], p[1] + pe[1], p[2] + pe[2]};
    F_(v3_cross)(w, pp, t);
    for (int r = 0; r < 3; r++) f[r] -= t[r];
    F_(v3_cross)(w, h, t);
    F_(v3_cross)(v, p, u);
    R_ x[3];
    F_(v3_cross)(pe, v, x);
    for (int r = 0; r < 3; r++) f[3 + r] -= t[r] + u[r] + x[r];
    F_(v3_cross)(v, w, vw);
    for (int i = 0; i < m; i++) f[6 + i] += (R_)Pt[i] * vw[0] + (R_)Pt[m + i] * vw[1] + (R_)Pt[2 * m + i] * vw[2];
}

/* gravity with g_b in body axes: [m g_b; S x g_b; Pt^T g_b], S = m c + Pt eta. Adds into f. */
static inline void F_(modal_gravity)(int m, double mass, const double mc[3], const double *Pt, const R_ *eta,
                                     const R_ gb[3], R_ *f) {
    R_ S[3], t[3];
    for (int r = 0; r < 3; r++) {
        R_ x = (R_)mc[r];
        for (int i = 0; i < m; i++) x += (R_)Pt[r * m + i] * eta[i];
        S[r] = x;
    }
    F_(v3_cross)(S, gb, t);
    for (int r = 0; r < 3; r++) { f[r] += (R_)mass * gb[r]; f[3 + r] += t[r]; }
    for (int i = 0; i < m; i++) f[6 + i] += (R_)Pt[i] * gb[0] + (R_)Pt[m + i] * gb[1] + (R_)Pt[2 * m + i] * gb[2];
}

/* internal forces on the modal coordinates: f_eta -= Kee eta (stiff) + Dee etad (damp) */
static inline void F_(modal_strain)(int m, const double *Kee, const double *Dee, const R_ *eta, const R_ *etad,
                                    R_ *feta) {
    for (int i = 0; i < m; i++) {
        R_ x = 0;
        for (int j = 0; j < m; j++) x += (R_)Kee[i * m + j] * eta[j] + (R_)Dee[i * m + j] * etad[j];
        feta[i] -= x;
    }
}

#undef R_
#undef F_
