/* Inline 3- and 6-vector math: the one place for it (see spatial_t.h for conventions). */
#ifndef VT_SPATIAL_H
#define VT_SPATIAL_H
#include <math.h>

/* the passes depend on these being inlined; -O2 alone does not always do it */
#define VT_INLINE static inline __attribute__((always_inline))

#define VT_REAL double
#define VT_SFX(name) name
#define VT_SIN sin
#define VT_COS cos
#define VT_SQRT sqrt
#include "spatial_t.h"
#undef VT_REAL
#undef VT_SFX
#undef VT_SIN
#undef VT_COS
#undef VT_SQRT

#define VT_REAL long double
#define VT_SFX(name) name##_l
#define VT_SIN sinl
#define VT_COS cosl
#define VT_SQRT sqrtl
#include "spatial_t.h"
#undef VT_REAL
#undef VT_SFX
#undef VT_SIN
#undef VT_COS
#undef VT_SQRT

/* A symmetric 6x6 matrix in blocks [[A, B], [B^T, C]] (A, C symmetric): the shape of every
 * spatial inertia (M_i, M*_i and the articulated inertia handed to a parent). 21 numbers. */
typedef struct {
    double A[6];
    double B[9];
    double C[6];
} sym6;

/* M_i of a rigid body (model.md): A = m E3, B = -m [c]x, C = I_o */
VT_INLINE void sym6_rigid(double m, const double mc[3], const double Io[6], sym6 *M) {
    M->A[0] = m; M->A[1] = m; M->A[2] = m; M->A[3] = 0; M->A[4] = 0; M->A[5] = 0;
    M->B[0] = 0;      M->B[1] = mc[2];  M->B[2] = -mc[1];
    M->B[3] = -mc[2]; M->B[4] = 0;      M->B[5] = mc[0];
    M->B[6] = mc[1];  M->B[7] = -mc[0]; M->B[8] = 0;
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 6; k++) M->C[k] = Io[k];
}

VT_INLINE void sym6_add(sym6 *M, const sym6 *N) {
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 6; k++) M->A[k] += N->A[k];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 9; k++) M->B[k] += N->B[k];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 6; k++) M->C[k] += N->C[k];
}

/* y = M x */
VT_INLINE void sym6_mulv(const sym6 *M, const double x[6], double y[6]) {
    const double *B = M->B;
    double a[3], c[3];
    s3_mulv(M->A, x, a);
    s3_mulv(M->C, x + 3, c);
    y[0] = a[0] + B[0] * x[3] + B[1] * x[4] + B[2] * x[5];
    y[1] = a[1] + B[3] * x[3] + B[4] * x[4] + B[5] * x[5];
    y[2] = a[2] + B[6] * x[3] + B[7] * x[4] + B[8] * x[5];
    y[3] = c[0] + B[0] * x[0] + B[3] * x[1] + B[6] * x[2];
    y[4] = c[1] + B[1] * x[0] + B[4] * x[1] + B[7] * x[2];
    y[5] = c[2] + B[2] * x[0] + B[5] * x[1] + B[8] * x[2];
}

/* column k (0..5) of M */
VT_INLINE void sym6_col(const sym6 *M, int k, double y[6]) {
    double x[6] = {0, 0, 0, 0, 0, 0};
    x[k] = 1;
    sym6_mulv(M, x, y);
}

/* M -= s u u^T */
VT_INLINE void sym6_sub_outer(sym6 *M, const double u[6], double s) {
    double su[6];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 6; k++) su[k] = s * u[k];
    M->A[0] -= su[0] * u[0]; M->A[1] -= su[1] * u[1]; M->A[2] -= su[2] * u[2];
    M->A[3] -= su[0] * u[1]; M->A[4] -= su[0] * u[2]; M->A[5] -= su[1] * u[2];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int j = 0; j < 3; j++) M->B[3 * i + j] -= su[i] * u[3 + j];
    M->C[0] -= su[3] * u[3]; M->C[1] -= su[4] * u[4]; M->C[2] -= su[5] * u[5];
    M->C[3] -= su[3] * u[4]; M->C[4] -= su[3] * u[5]; M->C[5] -= su[4] * u[5];
}

/* ---- rotations about a coordinate axis ------------------------------------------------------
 * A revolute joint with no origin rotation about e_ax (the generated trees' joints, and what
 * Pinocchio specialises as RX/RY/RZ) has E = E3 + sin q [e]x + (1 - cos q) [e]x^2: row and column ax
 * are e_ax. The _ax products below are the generic ones with those structurally zero terms left out
 * and the unit ones taken as they are, in the same left-to-right order: a zero term adds exactly
 * nothing and 1 x = x, so they give the generic products' numbers with a third to a half of the
 * flops. ax is a compile-time constant at every call (always_inline), -1 for a general E, so every
 * test on it folds away. */
/* VT_AX_EYE: E = E3 (a prismatic or fixed joint with no origin rotation): only the shift is left */
#define VT_AX_EYE 8
VT_INLINE int ax_zero(int a, int b, int ax) { return ax == VT_AX_EYE ? a != b : ax >= 0 && ((a == ax) != (b == ax)); }
VT_INLINE int ax_unit(int a, int b, int ax) { return ax == VT_AX_EYE ? a == b : ax >= 0 && a == ax && b == ax; }
/* E[a][b] x */
VT_INLINE double ax_term(const double E[9], int a, int b, int ax, double x) {
    return ax_unit(a, b, ax) ? x : E[3 * a + b] * x;
}
/* t0 + t1 + t2, left to right, over the terms that are not structurally zero */
VT_INLINE double ax_sum3(int z0, double t0, int z1, double t1, int z2, double t2) {
    double s = 0;
    int any = 0;
    if (!z0) { s = t0; any = 1; }
    if (!z1) { s = any ? s + t1 : t1; any = 1; }
    if (!z2) { s = any ? s + t2 : t2; }
    return s;
}
/* symmetric storage index of (a, b) */
VT_INLINE int s3_index(int a, int b) { return a == b ? a : 2 + a + b; }
/* y = E^T x */
VT_INLINE void m3t_mulv_ax(const double E[9], const double x[3], double y[3], const int ax) {
    double t[3];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        t[i] = ax_sum3(ax_zero(0, i, ax), ax_term(E, 0, i, ax, x[0]), ax_zero(1, i, ax), ax_term(E, 1, i, ax, x[1]),
                       ax_zero(2, i, ax), ax_term(E, 2, i, ax, x[2]));
    y[0] = t[0]; y[1] = t[1]; y[2] = t[2];
}
/* C = A E (m3_mul) */
VT_INLINE void m3_mul_ax(const double A[9], const double E[9], double C[9], const int ax) {
    double T[9];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = ax_sum3(ax_zero(0, j, ax), ax_term(E, 0, j, ax, A[3 * i]), ax_zero(1, j, ax),
                                   ax_term(E, 1, j, ax, A[3 * i + 1]), ax_zero(2, j, ax), ax_term(E, 2, j, ax, A[3 * i + 2]));
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 9; k++) C[k] = T[k];
}
/* y = M x for an x with x[ax] = x[3 + ax] = 0 (b_i = v_i x (qd e_ax) of a sparse joint): sym6_mulv
 * without those terms, in its order */
VT_INLINE void sym6_mulv_ax(const sym6 *M, const double x[6], double y[6], const int ax) {
    double a[3], c[3];
    _Pragma("GCC unroll 36")
    for (int r = 0; r < 3; r++) {
        a[r] = ax_sum3(ax == 0, M->A[s3_index(r, 0)] * x[0], ax == 1, M->A[s3_index(r, 1)] * x[1], ax == 2,
                       M->A[s3_index(r, 2)] * x[2]);
        c[r] = ax_sum3(ax == 0, M->C[s3_index(r, 0)] * x[3], ax == 1, M->C[s3_index(r, 1)] * x[4], ax == 2,
                       M->C[s3_index(r, 2)] * x[5]);
    }
    _Pragma("GCC unroll 36")
    for (int r = 0; r < 3; r++) {
        double s = a[r], t = c[r];
        _Pragma("GCC unroll 36")
        for (int k = 0; k < 3; k++)
            if (ax < 0 || k != ax) {
                s += M->B[3 * r + k] * x[3 + k];
                t += M->B[3 * k + r] * x[k];
            }
        y[r] = s;
        y[3 + r] = t;
    }
}
/* Products in pairs, one per lane of a 2-vector (SSE2 on any x86-64, GCC's generic vector code
 * elsewhere): each lane does the scalar product's operations in its order, so the same numbers. */
typedef double vt_v2d __attribute__((vector_size(16)));
VT_INLINE vt_v2d ax_sum3v(int z0, vt_v2d t0, int z1, vt_v2d t1, int z2, vt_v2d t2) {
    vt_v2d s = {0, 0};
    int any = 0;
    if (!z0) { s = t0; any = 1; }
    if (!z1) { s = any ? s + t1 : t1; any = 1; }
    if (!z2) { s = any ? s + t2 : t2; }
    return s;
}
VT_INLINE vt_v2d ax_termv(const double E[9], int a, int b, int ax, vt_v2d x) {
    if (ax_unit(a, b, ax)) return x;
    const vt_v2d e = {E[3 * a + b], E[3 * a + b]};
    return e * x;
}
/* y = E x and z = E w (m3_mulv for each, with the structurally zero terms left out) */
VT_INLINE void m3_mulv2_ax(const double E[9], const double x[3], const double w[3], double y[3], double z[3], const int ax) {
    const vt_v2d X[3] = {{x[0], w[0]}, {x[1], w[1]}, {x[2], w[2]}};
    vt_v2d t[3];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        t[i] = ax_sum3v(ax_zero(i, 0, ax), ax_termv(E, i, 0, ax, X[0]), ax_zero(i, 1, ax), ax_termv(E, i, 1, ax, X[1]),
                        ax_zero(i, 2, ax), ax_termv(E, i, 2, ax, X[2]));
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++) { y[i] = t[i][0]; z[i] = t[i][1]; }
}
/* y = E^T x and z = E^T w (m3t_mulv_ax twice) */
VT_INLINE void m3t_mulv2_ax(const double E[9], const double x[3], const double w[3], double y[3], double z[3], const int ax) {
    const vt_v2d X[3] = {{x[0], w[0]}, {x[1], w[1]}, {x[2], w[2]}};
    vt_v2d t[3];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        t[i] = ax_sum3v(ax_zero(0, i, ax), ax_termv(E, 0, i, ax, X[0]), ax_zero(1, i, ax), ax_termv(E, 1, i, ax, X[1]),
                        ax_zero(2, i, ax), ax_termv(E, 2, i, ax, X[2]));
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++) { y[i] = t[i][0]; z[i] = t[i][1]; }
}
/* a . x for the joint axis a (= e_ax when ax >= 0) */
VT_INLINE double ax_dot(const double a[3], const double x[3], const int ax) {
    return ax >= 0 ? x[ax] : a[0] * x[0] + a[1] * x[1] + a[2] * x[2];
}
/* parent motion vector to child: y = X x (sv_xform_motion) */
VT_INLINE void sv_xform_motion_ax(const double E[9], const double r[3], const double x[6], double y[6], const int ax) {
    double t[3];
    v3_cross(x + 3, r, t); /* w x r */
    t[0] += x[0]; t[1] += x[1]; t[2] += x[2];
    m3t_mulv2_ax(E, t, x + 3, y, y + 3, ax);
}
/* child force to parent: y = X^T f (sv_xform_force_T) */
VT_INLINE void sv_xform_force_T_ax(const double E[9], const double r[3], const double f[6], double y[6], const int ax) {
    double fl[3], fa[3], t[3];
    m3_mulv2_ax(E, f, f + 3, fl, fa, ax);
    v3_cross(r, fl, t);
    y[0] = fl[0]; y[1] = fl[1]; y[2] = fl[2];
    y[3] = fa[0] + t[0]; y[4] = fa[1] + t[1]; y[5] = fa[2] + t[2];
}

/* P' = E P E^T and Q' = E Q E^T for symmetric P, Q, one in each lane: T = E S, then
 * out(a, b) = sum_t T[a][t] E[b][t], each sum left to right without its structurally zero terms */
VT_INLINE void s3_rotate2_ax(const double E[9], const double P[6], const double Q[6], double oP[6], double oQ[6],
                             const int ax) {
    vt_v2d S[6], T[9];
    _Pragma("GCC unroll 36")
    for (int t = 0; t < 6; t++) S[t] = (vt_v2d){P[t], Q[t]};
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int u = 0; u < 3; u++)
            T[3 * i + u] = ax_sum3v(ax_zero(i, 0, ax), ax_termv(E, i, 0, ax, S[s3_index(0, u)]), ax_zero(i, 1, ax),
                                    ax_termv(E, i, 1, ax, S[s3_index(1, u)]), ax_zero(i, 2, ax),
                                    ax_termv(E, i, 2, ax, S[s3_index(2, u)]));
    static const int ra[6] = {0, 1, 2, 0, 0, 1}, rb[6] = {0, 1, 2, 1, 2, 2};
    _Pragma("GCC unroll 36")
    for (int e = 0; e < 6; e++) {
        const int a = ra[e], b = rb[e];
        const vt_v2d o = ax_sum3v(ax_zero(b, 0, ax), ax_termv(E, b, 0, ax, T[3 * a]), ax_zero(b, 1, ax),
                                  ax_termv(E, b, 1, ax, T[3 * a + 1]), ax_zero(b, 2, ax), ax_termv(E, b, 2, ax, T[3 * a + 2]));
        oP[e] = o[0];
        oQ[e] = o[1];
    }
}

/* X^T M X: a child-frame spatial inertia expressed in the parent frame, the child frame being
 * at (E, r) in the parent. The R_ji^T (.) A_ji part of Eq. (34). */
VT_INLINE void sym6_to_parent_ax(const double E[9], const double r[3], const sym6 *M, sym6 *out, const int ax) {
    double A[6], B[9], C[6], T[9];
    s3_rotate2_ax(E, M->A, M->C, A, C, ax);
    /* T = E B, columns 0 and 1 in the two lanes, column 2 alone; then B = T E^T, rows 0 and 1 in the
     * two lanes, row 2 alone: each entry the same sum in the same order as entry by entry */
    const vt_v2d B01[3] = {{M->B[0], M->B[1]}, {M->B[3], M->B[4]}, {M->B[6], M->B[7]}};
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++) {
        const vt_v2d t = ax_sum3v(ax_zero(i, 0, ax), ax_termv(E, i, 0, ax, B01[0]), ax_zero(i, 1, ax),
                                  ax_termv(E, i, 1, ax, B01[1]), ax_zero(i, 2, ax), ax_termv(E, i, 2, ax, B01[2]));
        T[3 * i] = t[0];
        T[3 * i + 1] = t[1];
        T[3 * i + 2] = ax_sum3(ax_zero(i, 0, ax), ax_term(E, i, 0, ax, M->B[2]), ax_zero(i, 1, ax),
                               ax_term(E, i, 1, ax, M->B[5]), ax_zero(i, 2, ax), ax_term(E, i, 2, ax, M->B[8]));
    }
    const vt_v2d T01[3] = {{T[0], T[3]}, {T[1], T[4]}, {T[2], T[5]}};
    _Pragma("GCC unroll 36")
    for (int j = 0; j < 3; j++) {
        const vt_v2d b = ax_sum3v(ax_zero(j, 0, ax), ax_termv(E, j, 0, ax, T01[0]), ax_zero(j, 1, ax),
                                  ax_termv(E, j, 1, ax, T01[1]), ax_zero(j, 2, ax), ax_termv(E, j, 2, ax, T01[2]));
        B[j] = b[0];
        B[3 + j] = b[1];
        B[6 + j] = ax_sum3(ax_zero(j, 0, ax), ax_term(E, j, 0, ax, T[6]), ax_zero(j, 1, ax), ax_term(E, j, 1, ax, T[7]),
                           ax_zero(j, 2, ax), ax_term(E, j, 2, ax, T[8]));
    }
    /* shift by r: Bn = B - A [r]x (row i: b_i - a_i x r); Cn = C + [r]x Bn + ([r]x B)^T */
    double Af[9] = {A[0], A[3], A[4], A[3], A[1], A[5], A[4], A[5], A[2]};
    double Bn[9];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++) {
        double t[3];
        v3_cross(Af + 3 * i, r, t);
        Bn[3 * i + 0] = B[3 * i + 0] - t[0];
        Bn[3 * i + 1] = B[3 * i + 1] - t[1];
        Bn[3 * i + 2] = B[3 * i + 2] - t[2];
    }
    double V[9], W[9]; /* V = [r]x Bn, W = [r]x B, column by column */
    _Pragma("GCC unroll 36")
    for (int j = 0; j < 3; j++) {
        double bn[3] = {Bn[j], Bn[3 + j], Bn[6 + j]}, b[3] = {B[j], B[3 + j], B[6 + j]}, t[3], u[3];
        v3_cross(r, bn, t);
        v3_cross(r, b, u);
        V[j] = t[0]; V[3 + j] = t[1]; V[6 + j] = t[2];
        W[j] = u[0]; W[3 + j] = u[1]; W[6 + j] = u[2];
    }
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 6; k++) out->A[k] = A[k];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 9; k++) out->B[k] = Bn[k];
    out->C[0] = C[0] + V[0] + W[0];
    out->C[1] = C[1] + V[4] + W[4];
    out->C[2] = C[2] + V[8] + W[8];
    out->C[3] = C[3] + V[1] + W[3];
    out->C[4] = C[4] + V[2] + W[6];
    out->C[5] = C[5] + V[5] + W[7];
}
VT_INLINE void sym6_to_parent(const double E[9], const double r[3], const sym6 *M, sym6 *out) {
    sym6_to_parent_ax(E, r, M, out, -1);
}

/* loops over a small count (a factor's size, a modal body's modes) unrolled where the count is a
 * constant; not in sanitizer and fuzzing builds (VT_SANITIZE), where clang's instrumentation of the
 * unrolled code multiplied the compile time */
#ifdef VT_SANITIZE
#define VT_UNROLL_SMALL
#else
#define VT_UNROLL_SMALL _Pragma("GCC unroll 8")
#endif
/* x <- L^-1 x and x <- L^-T x, L lower triangular K x K row-major (the small factors of M'_i) */
VT_INLINE void lower_solve(int K, const double *L, double *x) {
    VT_UNROLL_SMALL
    for (int i = 0; i < K; i++) {
        double s = x[i];
        VT_UNROLL_SMALL
        for (int t = 0; t < i; t++) s -= L[i * K + t] * x[t];
        x[i] = s / L[i * K + i];
    }
}
VT_INLINE void lower_solve_T(int K, const double *L, double *x) {
    VT_UNROLL_SMALL
    for (int i = K - 1; i >= 0; i--) {
        double s = x[i];
        VT_UNROLL_SMALL
        for (int t = i + 1; t < K; t++) s -= L[t * K + i] * x[t];
        x[i] = s / L[i * K + i];
    }
}
/* x <- (L L^T)^-1 x */
VT_INLINE void chol_solve_lower(int K, const double *L, double *x) {
    lower_solve(K, L, x);
    lower_solve_T(K, L, x);
}

/* a force at the centre of mass c (body frame) and a torque, both in world axes (E: body to world),
 * as the wrench [f; n] at the body's origin in body axes: f = E^T F, n = c x f + E^T T */
VT_INLINE void com_load_to_body(const double E[9], const double c[3], const double F[3], const double T[3], double w[6]) {
    double t[3], tq[3];
    m3t_mulv(E, F, w);
    m3t_mulv(E, T, tq);
    v3_cross(c, w, t);
    w[3] = t[0] + tq[0]; w[4] = t[1] + tq[1]; w[5] = t[2] + tq[2];
}

#endif
