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

/* S' = E S E^T for symmetric S */
VT_INLINE void s3_rotate(const double E[9], const double S[6], double out[6]) {
    double T[9]; /* T = E S */
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++) {
        const double *e = E + 3 * i;
        T[3 * i + 0] = e[0] * S[0] + e[1] * S[3] + e[2] * S[4];
        T[3 * i + 1] = e[0] * S[3] + e[1] * S[1] + e[2] * S[5];
        T[3 * i + 2] = e[0] * S[4] + e[1] * S[5] + e[2] * S[2];
    }
    out[0] = T[0] * E[0] + T[1] * E[1] + T[2] * E[2];
    out[1] = T[3] * E[3] + T[4] * E[4] + T[5] * E[5];
    out[2] = T[6] * E[6] + T[7] * E[7] + T[8] * E[8];
    out[3] = T[0] * E[3] + T[1] * E[4] + T[2] * E[5];
    out[4] = T[0] * E[6] + T[1] * E[7] + T[2] * E[8];
    out[5] = T[3] * E[6] + T[4] * E[7] + T[5] * E[8];
}

/* X^T M X: a child-frame spatial inertia expressed in the parent frame, the child frame being
 * at (E, r) in the parent. The R_ji^T (.) A_ji part of Eq. (34). */
VT_INLINE void sym6_to_parent(const double E[9], const double r[3], const sym6 *M, sym6 *out) {
    double A[6], B[9], C[6], T[9];
    s3_rotate(E, M->A, A);
    s3_rotate(E, M->C, C);
    m3_mul(E, M->B, T);
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int j = 0; j < 3; j++)
            B[3 * i + j] = T[3 * i] * E[3 * j] + T[3 * i + 1] * E[3 * j + 1] + T[3 * i + 2] * E[3 * j + 2];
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

/* x <- (L L^T)^-1 x, L lower triangular K x K row-major (the small factors of M'_i) */
VT_INLINE void chol_solve_lower(int K, const double *L, double *x) {
    for (int i = 0; i < K; i++) {
        double s = x[i];
        for (int t = 0; t < i; t++) s -= L[i * K + t] * x[t];
        x[i] = s / L[i * K + i];
    }
    for (int i = K - 1; i >= 0; i--) {
        double s = x[i];
        for (int t = i + 1; t < K; t++) s -= L[t * K + i] * x[t];
        x[i] = s / L[i * K + i];
    }
}

#endif
