/* Generic joint kinematics as a precision template (see spatial_t.h for how it is included).
 * Used by the multi-DOF kernel of the passes and by the dense reference; the 1-DOF kernels of
 * kinematics.c and articulated.c have their own specialised forms, which the reference therefore checks. */
#define R_ VT_REAL
#define F_ VT_SFX

/* A chain of primitives (model.md "compound"): frames F_0 = beta_I, ..., F_K = beta_O; primitive k
 * moves F_{k+1} relative to F_k about / along its axis, given in F_k. Column k of T_ii is the
 * primitive's unit motion carried to beta_O: X(F_K <- F_{k+1}) s_k. The derivative of a motion
 * vector fixed in F_{k+1}, seen from beta_O, is -(v_rel x) with v_rel the motion of beta_O relative
 * to F_{k+1}, which gives T_dot_ii v' (a term of b_i, Eq. 8). */
static inline void F_(prim_chain_kin)(int K, const int *kind, const double (*axis)[3], const R_ *q,
                                      const R_ *qd, R_ E[9], R_ r[3], R_ *S, R_ cdot[6]) {
    R_ Ea[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, ra[3] = {0, 0, 0};
    for (int k = K - 1; k >= 0; k--) {
        R_ a[3] = {axis[k][0], axis[k][1], axis[k][2]};
        R_ s[6] = {0, 0, 0, 0, 0, 0};
        if (kind[k] == VT_PRIM_ROTATION) { s[3] = a[0]; s[4] = a[1]; s[5] = a[2]; }
        else { s[0] = a[0]; s[1] = a[1]; s[2] = a[2]; }
        F_(sv_xform_motion)(Ea, ra, s, S + 6 * k);
        /* pose of beta_O in F_k */
        if (kind[k] == VT_PRIM_ROTATION) {
            R_ Ek[9], t[3];
            F_(rot_axis)(a, q[k], Ek);
            F_(m3_mul)(Ek, Ea, Ea);
            F_(m3_mulv)(Ek, ra, t);
            ra[0] = t[0]; ra[1] = t[1]; ra[2] = t[2];
        } else {
            ra[0] += a[0] * q[k]; ra[1] += a[1] * q[k]; ra[2] += a[2] * q[k];
        }
    }
    for (int k = 0; k < 9; k++) E[k] = Ea[k];
    r[0] = ra[0]; r[1] = ra[1]; r[2] = ra[2];
    if (cdot) {
        R_ vrel[6] = {0, 0, 0, 0, 0, 0};
        for (int k = 0; k < 6; k++) cdot[k] = 0;
        for (int k = K - 1; k >= 0; k--) {
            R_ sq[6], t[6];
            for (int c = 0; c < 6; c++) sq[c] = S[6 * k + c] * qd[k];
            F_(sv_crm)(vrel, sq, t);
            for (int c = 0; c < 6; c++) { cdot[c] -= t[c]; vrel[c] += sq[c]; }
        }
    }
}

static inline void F_(quat_normalized_mat)(const R_ *qt, R_ E[9]) {
    R_ n = VT_SQRT(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
    R_ u[4] = {qt[0] / n, qt[1] / n, qt[2] / n, qt[3] / n};
    F_(quat_to_mat)(u, E);
}

/* (q, qd) => pose (E, r) of beta_O in beta_I, T_ii (6 x nv, column k at S + 6k) and
 * T_dot_ii v' (cdot, only when qd and cdot are given) */
static inline void F_(joint_kin)(const vt_jgeom *g, const R_ *q, const R_ *qd, R_ E[9], R_ r[3],
                                 R_ *S, R_ cdot[6]) {
    if (cdot)
        for (int k = 0; k < 6; k++) cdot[k] = 0;
    switch (g->type) {
    case VT_JOINT_FIXED:
        for (int k = 0; k < 9; k++) E[k] = (k % 4 == 0);
        r[0] = r[1] = r[2] = 0;
        break;
    case VT_JOINT_SPHERICAL:
        F_(quat_normalized_mat)(q, E);
        r[0] = r[1] = r[2] = 0;
        for (int k = 0; k < 18; k++) S[k] = 0;
        S[3] = S[6 + 4] = S[12 + 5] = 1;
        break;
    case VT_JOINT_FREE:
        F_(quat_normalized_mat)(q + 3, E);
        r[0] = q[0]; r[1] = q[1]; r[2] = q[2];
        for (int k = 0; k < 36; k++) S[k] = (k % 7 == 0);
        break;
    default:
        F_(prim_chain_kin)(g->nprim, g->prim_kind, (const double (*)[3])g->prim_axis, q, qd, E, r, S,
                           qd ? cdot : NULL);
        break;
    }
}

#undef R_
#undef F_
