/* S, U and D^-1 products of one body, as steps 2 and 8 left its factors (body_ops.h). */
#include "body_ops.h"

/* T_ii, 6 x nv, column j at S + 6 j */
void vt__body_S(const vt_model *m, const vt_data *d, int k, double *S) {
    const vt_pbody *P = &m->pb[k];
    for (int c = 0; c < 6 * P->nv; c++) S[c] = 0;
    switch (P->kind) {
    case VT_K_REV: S[3] = P->axis[0]; S[4] = P->axis[1]; S[5] = P->axis[2]; break;
    case VT_K_PRI: S[0] = P->axis[0]; S[1] = P->axis[1]; S[2] = P->axis[2]; break;
    case VT_K_MULTI: case VT_K_SPH: memcpy(S, d->S + 6 * P->dof, sizeof(double) * 6 * (size_t)P->nv); break;
    case VT_K_FREE: for (int c = 0; c < 6; c++) S[7 * c] = 1; break;
    default: break;
    }
}

/* z = M'^-1 U^T x (nv): minus A'_{i,i-1} applied to R_{i,i-1}-transported x */
void vt__apply_DinvUt(const vt_model *m, const vt_data *d, int k, const double x[6], double *z) {
    const vt_pbody *P = &m->pb[k];
    const double *U = d->U + 6 * P->dof;
    switch (P->kind) {
    case VT_K_REV: case VT_K_PRI:
        z[0] = d->L[P->d2] * (U[0] * x[0] + U[1] * x[1] + U[2] * x[2] + U[3] * x[3] + U[4] * x[4] + U[5] * x[5]);
        break;
    case VT_K_MULTI: case VT_K_SPH:
        for (int i = 0; i < P->nv; i++) {
            const double *u = U + 6 * i;
            z[i] = u[0] * x[0] + u[1] * x[1] + u[2] * x[2] + u[3] * x[3] + u[4] * x[4] + u[5] * x[5];
        }
        chol_solve_lower(P->nv, d->L + P->d2, z);
        break;
    case VT_K_FREE: for (int c = 0; c < 6; c++) z[c] = x[c]; break;
    default: break;
    }
}

/* out = U y (U = M*_i T_ii; for a free joint U = M*_i, recovered from its factor) */
void vt__apply_U(const vt_model *m, const vt_data *d, int k, const double *y, double out[6]) {
    const vt_pbody *P = &m->pb[k];
    for (int c = 0; c < 6; c++) out[c] = 0;
    if (P->kind == VT_K_FREE) { /* M* = L L^T */
        const double *L = d->L + P->d2;
        double t[6];
        for (int i = 0; i < 6; i++) { double x = 0; for (int j = i; j < 6; j++) x += L[j * 6 + i] * y[j]; t[i] = x; }
        for (int i = 0; i < 6; i++) { double x = 0; for (int j = 0; j <= i; j++) x += L[i * 6 + j] * t[j]; out[i] = x; }
        return;
    }
    const double *U = d->U + 6 * P->dof;
    for (int i = 0; i < P->nv; i++)
        for (int c = 0; c < 6; c++) out[c] += U[6 * i + c] * y[i];
}
