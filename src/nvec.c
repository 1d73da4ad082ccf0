/* The serial N_Vector's arithmetic for SUNDIALS (CVODE's BDF, ARKODE's dopri5, the fixed-point
 * solver), compiled here. Debian's libsundials 6.4 ships nvector_serial built without optimisation:
 * its N_VLinearSum_Serial reloads the loop index and the array pointers from the stack for every
 * entry (objdump), 26 instructions an entry, and on BDF over a 100-body looped chain the vector
 * operations were a fifth of all instructions (callgrind). Same definitions as nvector_serial.c
 * (SUNDIALS 6.4), plain loops over the data; only the rounding of a few of its special cases
 * differs (it forms a (x + y) where a = b, these a x + b y). The vector's other operations
 * (cloning, the array ones, the queries) stay the library's. */
#include "nvec.h"
#include <math.h>

#define LEN(v) NV_LENGTH_S(v)
#define DAT(v) NV_DATA_S(v)

static void linear_sum(realtype a, N_Vector x, realtype b, N_Vector y, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *yd = DAT(y);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = a * xd[i] + b * yd[i];
}
static void const_(realtype c, N_Vector z) {
    const sunindextype n = LEN(z);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = c;
}
static void prod(N_Vector x, N_Vector y, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *yd = DAT(y);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = xd[i] * yd[i];
}
static void div_(N_Vector x, N_Vector y, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *yd = DAT(y);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = xd[i] / yd[i];
}
static void scale(realtype c, N_Vector x, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = c * xd[i];
}
static void abs_(N_Vector x, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = fabs(xd[i]);
}
static void inv(N_Vector x, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = 1 / xd[i];
}
static void add_const(N_Vector x, realtype b, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = xd[i] + b;
}
static realtype dot_prod(N_Vector x, N_Vector y) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *yd = DAT(y);
    realtype s = 0;
    for (sunindextype i = 0; i < n; i++) s += xd[i] * yd[i];
    return s;
}
static realtype max_norm(N_Vector x) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype m = 0;
    for (sunindextype i = 0; i < n; i++) m = fabs(xd[i]) > m ? fabs(xd[i]) : m;
    return m;
}
static realtype wsqr_sum(N_Vector x, N_Vector w) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *wd = DAT(w);
    realtype s = 0;
    for (sunindextype i = 0; i < n; i++) {
        const realtype p = xd[i] * wd[i];
        s += p * p;
    }
    return s;
}
static realtype wsqr_sum_mask(N_Vector x, N_Vector w, N_Vector id) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x), *wd = DAT(w), *idd = DAT(id);
    realtype s = 0;
    for (sunindextype i = 0; i < n; i++)
        if (idd[i] > 0) {
            const realtype p = xd[i] * wd[i];
            s += p * p;
        }
    return s;
}
static realtype wrms_norm(N_Vector x, N_Vector w) { return sqrt(wsqr_sum(x, w) / (realtype)LEN(x)); }
static realtype wrms_norm_mask(N_Vector x, N_Vector w, N_Vector id) {
    return sqrt(wsqr_sum_mask(x, w, id) / (realtype)LEN(x));
}
static realtype wl2_norm(N_Vector x, N_Vector w) { return sqrt(wsqr_sum(x, w)); }
static void compare(realtype c, N_Vector x, N_Vector z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    realtype *zd = DAT(z);
    for (sunindextype i = 0; i < n; i++) zd[i] = fabs(xd[i]) >= c ? 1 : 0;
}
/* z = sum_k c_k X_k, entry by entry (z may be one of the X_k: each entry is read before it is written) */
static int linear_combination(int nvec, realtype *c, N_Vector *X, N_Vector z) {
    const sunindextype n = LEN(z);
    realtype *zd = DAT(z);
    if (nvec < 1) return -1;
    for (sunindextype i = 0; i < n; i++) {
        realtype s = c[0] * DAT(X[0])[i];
        for (int k = 1; k < nvec; k++) s += c[k] * DAT(X[k])[i];
        zd[i] = s;
    }
    return 0;
}
/* Z_k = a_k x + Y_k */
static int scale_add_multi(int nvec, realtype *a, N_Vector x, N_Vector *Y, N_Vector *Z) {
    const sunindextype n = LEN(x);
    const realtype *xd = DAT(x);
    if (nvec < 1) return -1;
    for (int k = 0; k < nvec; k++) {
        const realtype *yd = DAT(Y[k]);
        realtype *zd = DAT(Z[k]);
        for (sunindextype i = 0; i < n; i++) zd[i] = a[k] * xd[i] + yd[i];
    }
    return 0;
}

void vt__nvec_compiled_ops(N_Vector v) {
    N_Vector_Ops o = v->ops;
    o->nvlinearsum = linear_sum;
    o->nvconst = const_;
    o->nvprod = prod;
    o->nvdiv = div_;
    o->nvscale = scale;
    o->nvabs = abs_;
    o->nvinv = inv;
    o->nvaddconst = add_const;
    o->nvdotprod = dot_prod;
    o->nvmaxnorm = max_norm;
    o->nvwrmsnorm = wrms_norm;
    o->nvwrmsnormmask = wrms_norm_mask;
    o->nvwl2norm = wl2_norm;
    o->nvcompare = compare;
    o->nvlinearcombination = linear_combination;
    o->nvscaleaddmulti = scale_add_multi;
    /* the local forms (what the norms above are made of, for a parallel vector) */
    o->nvdotprodlocal = dot_prod;
    o->nvmaxnormlocal = max_norm;
    o->nvwsqrsumlocal = wsqr_sum;
    o->nvwsqrsummasklocal = wsqr_sum_mask;
}
