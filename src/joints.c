/* Joint types: names, sizes, the primitive form of every scalar-coordinate joint, and the checks
 * of a body description (inertia, axes, quaternions) that scene.md requires before computing. */
#include "joints.h"
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const joint_names[VT_JOINT_NTYPES] = {
    "fixed", "revolute", "prismatic", "cylindrical", "universal", "planar", "compound", "spherical", "free"};

const char *vt_joint_type_name(vt_joint_type t) {
    return (t >= 0 && t < VT_JOINT_NTYPES) ? joint_names[t] : NULL;
}

int vt_joint_type_from_name(const char *name) {
    for (int t = 0; t < VT_JOINT_NTYPES; t++)
        if (name && strcmp(name, joint_names[t]) == 0) return t;
    return -1;
}

int vt_joint_type_nq(vt_joint_type t, int nprim) {
    switch (t) {
    case VT_JOINT_FIXED: return 0;
    case VT_JOINT_REVOLUTE: case VT_JOINT_PRISMATIC: return 1;
    case VT_JOINT_CYLINDRICAL: case VT_JOINT_UNIVERSAL: return 2;
    case VT_JOINT_PLANAR: return 3;
    case VT_JOINT_COMPOUND: return nprim;
    case VT_JOINT_SPHERICAL: return 4;
    case VT_JOINT_FREE: return 7;
    default: return 0;
    }
}

int vt_joint_type_nv(vt_joint_type t, int nprim) {
    switch (t) {
    case VT_JOINT_SPHERICAL: return 3;
    case VT_JOINT_FREE: return 6;
    default: return vt_joint_type_nq(t, nprim);
    }
}

static const char *const effect_names[] = {"gravity", "velocity", "flex", "springs", "loops", "applied"};

const char *vt_effect_name(int bit) {
    for (int k = 0; k < 6; k++)
        if (bit == (1 << k)) return effect_names[k];
    return NULL;
}

int vt_effect_from_name(const char *name) {
    for (int k = 0; k < 6; k++)
        if (name && strcmp(name, effect_names[k]) == 0) return 1 << k;
    return 0;
}

void vt__unit3(const double a[3], double u[3]) {
    double n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    if (n2 > 1e-290 && n2 < 1e290) { /* the common case, and the same bits as always */
        double n = sqrt(n2);
        u[0] = a[0] / n; u[1] = a[1] / n; u[2] = a[2] / n;
        return;
    }
    double s = fmax(fabs(a[0]), fmax(fabs(a[1]), fabs(a[2])));
    double b[3] = {a[0] / s, a[1] / s, a[2] / s}, n = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    u[0] = b[0] / n; u[1] = b[1] / n; u[2] = b[2] / n;
}
#define unit vt__unit3

/* The scalar-coordinate joints as chains of primitives (model.md's pose column), axes normalised. */
void vt__joint_geometry(const vt_body_desc *d, vt_jgeom *g) {
    memset(g, 0, sizeof *g);
    g->type = d->joint;
    static const double ex[3] = {1, 0, 0}, ey[3] = {0, 1, 0}, ez[3] = {0, 0, 1};
    switch (d->joint) {
    case VT_JOINT_REVOLUTE:
        g->nprim = 1; g->prim_kind[0] = VT_PRIM_ROTATION; unit(d->axis, g->prim_axis[0]);
        break;
    case VT_JOINT_PRISMATIC:
        g->nprim = 1; g->prim_kind[0] = VT_PRIM_TRANSLATION; unit(d->axis, g->prim_axis[0]);
        break;
    case VT_JOINT_CYLINDRICAL:
        g->nprim = 2;
        g->prim_kind[0] = VT_PRIM_ROTATION; unit(d->axis, g->prim_axis[0]);
        g->prim_kind[1] = VT_PRIM_TRANSLATION; unit(d->axis, g->prim_axis[1]);
        break;
    case VT_JOINT_UNIVERSAL:
        g->nprim = 2;
        g->prim_kind[0] = VT_PRIM_ROTATION; unit(d->axis, g->prim_axis[0]);
        g->prim_kind[1] = VT_PRIM_ROTATION; unit(d->axis2, g->prim_axis[1]);
        break;
    case VT_JOINT_PLANAR:
        g->nprim = 3;
        g->prim_kind[0] = VT_PRIM_TRANSLATION; memcpy(g->prim_axis[0], ex, sizeof ex);
        g->prim_kind[1] = VT_PRIM_TRANSLATION; memcpy(g->prim_axis[1], ey, sizeof ey);
        g->prim_kind[2] = VT_PRIM_ROTATION; memcpy(g->prim_axis[2], ez, sizeof ez);
        break;
    case VT_JOINT_COMPOUND:
        g->nprim = d->nprim;
        for (int k = 0; k < d->nprim; k++) {
            g->prim_kind[k] = d->prim_kind[k];
            unit(d->prim_axis[k], g->prim_axis[k]);
        }
        break;
    default: break;
    }
}

/* Eigenvalues of a symmetric 3x3 matrix (cyclic Jacobi; exact enough for validation). */
void vt__sym3_eig(const double S[6], double lam[3]) {
    double a[3][3] = {{S[0], S[3], S[4]}, {S[3], S[1], S[5]}, {S[4], S[5], S[2]}};
    for (int sweep = 0; sweep < 50; sweep++) {
        double off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
        if (off == 0) break;
        for (int p = 0; p < 2; p++)
            for (int q = p + 1; q < 3; q++) {
                if (a[p][q] == 0) continue;
                double th = (a[q][q] - a[p][p]) / (2 * a[p][q]);
                double t = (th >= 0 ? 1 : -1) / (fabs(th) + sqrt(th * th + 1));
                double c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < 3; k++) { /* A <- J^T A J */
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - s * akq; a[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < 3; k++) {
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk; a[q][k] = s * apk + c * aqk;
                }
            }
    }
    lam[0] = a[0][0]; lam[1] = a[1][1]; lam[2] = a[2][2];
}

static int finite_n(const double *x, int n) {
    for (int k = 0; k < n; k++)
        if (!isfinite(x[k])) return 0;
    return 1;
}

static int is_zero3(const double a[3]) { return a[0] == 0 && a[1] == 0 && a[2] == 0; }

vt_status vt__check_inertia(const double I[6], const char *where, vt_error *err) {
    double S[6] = {I[0], I[1], I[2], I[3], I[4], I[5]}, lam[3];
    vt__sym3_eig(S, lam);
    double scale = fabs(lam[0]) + fabs(lam[1]) + fabs(lam[2]);
    double tol = 1e-9 * scale;
    for (int k = 0; k < 3; k++)
        if (lam[k] < -tol)
            return vt__fail(err, VT_E_INPUT, "%s.inertia: not positive semi-definite (principal moment %.6g)", where,
                            lam[k]);
    for (int k = 0; k < 3; k++)
        if (lam[(k + 1) % 3] + lam[(k + 2) % 3] < lam[k] - tol)
            return vt__fail(err, VT_E_INPUT,
                            "%s.inertia: principal moments (%.6g, %.6g, %.6g) break the triangle inequality", where,
                            lam[0], lam[1], lam[2]);
    return VT_OK;
}

/* Checks what a single description can tell (scene.md "reported before anything is computed"). */
vt_status vt__validate_body(const vt_body_desc *d, const char *where, int lenient, vt_error *err) {
    if (!d->name || !d->name[0]) return vt__fail(err, VT_E_INPUT, "%s.name: empty", where);
    char why[96];
    if (vt__check_name(d->name, why, sizeof why)) return vt__fail(err, VT_E_INPUT, "%s.name: %s", where, why);
    if (d->joint_name && vt__check_name(d->joint_name, why, sizeof why))
        return vt__fail(err, VT_E_INPUT, "%s: joint name: %s", where, why);
    if (strcmp(d->name, "world") == 0)
        return vt__fail(err, VT_E_INPUT, "%s.name: 'world' is reserved for the inertial frame", where);
    if (!isfinite(d->mass)) return vt__fail(err, VT_E_INPUT, "%s.mass: not a finite number", where);
    if (d->mass < 0) return vt__fail(err, VT_E_INPUT, "%s.mass: negative (%g)", where, d->mass);
    if (!finite_n(d->com, 3)) return vt__fail(err, VT_E_INPUT, "%s.com: not finite", where);
    if (!finite_n(d->inertia, 6)) return vt__fail(err, VT_E_INPUT, "%s.inertia: not finite", where);
    if (!lenient && vt__check_inertia(d->inertia, where, err) != VT_OK) return err->code;
    if (d->joint < 0 || d->joint >= VT_JOINT_NTYPES)
        return vt__fail(err, VT_E_INPUT, "%s.joint.type: unknown joint type", where);
    if (!finite_n(d->origin_xyz, 3) || !finite_n(d->origin_rpy, 3))
        return vt__fail(err, VT_E_INPUT, "%s.joint.origin: not finite", where);
    switch (d->joint) {
    case VT_JOINT_REVOLUTE: case VT_JOINT_PRISMATIC: case VT_JOINT_CYLINDRICAL:
        if (!finite_n(d->axis, 3)) return vt__fail(err, VT_E_INPUT, "%s.joint.axis: not finite", where);
        if (is_zero3(d->axis)) return vt__fail(err, VT_E_INPUT, "%s.joint.axis: zero vector", where);
        break;
    case VT_JOINT_UNIVERSAL:
        if (!finite_n(d->axis, 3) || !finite_n(d->axis2, 3))
            return vt__fail(err, VT_E_INPUT, "%s.joint.axis1: not finite", where);
        if (is_zero3(d->axis)) return vt__fail(err, VT_E_INPUT, "%s.joint.axis1: zero vector", where);
        if (is_zero3(d->axis2)) return vt__fail(err, VT_E_INPUT, "%s.joint.axis2: zero vector", where);
        break;
    case VT_JOINT_COMPOUND: {
        if (d->nprim < 1 || d->nprim > 6)
            return vt__fail(err, VT_E_INPUT, "%s.joint.primitives: %d primitives (1 to 6 allowed)", where,
                            d->nprim);
        int nr = 0, nt = 0;
        for (int k = 0; k < d->nprim; k++) {
            if (d->prim_kind[k] != VT_PRIM_ROTATION && d->prim_kind[k] != VT_PRIM_TRANSLATION)
                return vt__fail(err, VT_E_INPUT, "%s.joint.primitives[%d].kind: unknown", where, k);
            if (!finite_n(d->prim_axis[k], 3))
                return vt__fail(err, VT_E_INPUT, "%s.joint.primitives[%d].axis: not finite", where, k);
            if (is_zero3(d->prim_axis[k]))
                return vt__fail(err, VT_E_INPUT, "%s.joint.primitives[%d].axis: zero vector", where, k);
            if (d->prim_kind[k] == VT_PRIM_ROTATION) nr++; else nt++;
        }
        if (nr > 3 || nt > 3)
            return vt__fail(err, VT_E_INPUT,
                            "%s.joint.primitives: %d rotations and %d translations (at most 3 of each)",
                            where, nr, nt);
        /* independence at q = 0: the Gram matrix of T_ii must be positive definite */
        vt_jgeom g;
        vt__joint_geometry(d, &g);
        double q[6] = {0}, E[9], r[3], S[36];
        prim_chain_kin(g.nprim, g.prim_kind, (const double (*)[3])g.prim_axis, q, NULL, E, r, S, NULL);
        int K = g.nprim;
        double G[36];
        for (int i = 0; i < K; i++)
            for (int j = 0; j < K; j++) {
                double s = 0;
                for (int c = 0; c < 6; c++) s += S[6 * i + c] * S[6 * j + c];
                G[i * K + j] = s;
            }
        for (int j = 0; j < K; j++) { /* Cholesky */
            double s = G[j * K + j];
            for (int k = 0; k < j; k++) s -= G[j * K + k] * G[j * K + k];
            if (s <= 1e-10)
                return vt__fail(err, VT_E_INPUT,
                                "%s.joint.primitives[%d].axis: dependent on the previous primitives at q = 0",
                                where, j);
            G[j * K + j] = sqrt(s);
            for (int i = j + 1; i < K; i++) {
                double t = G[i * K + j];
                for (int k = 0; k < j; k++) t -= G[i * K + k] * G[j * K + k];
                G[i * K + j] = t / G[j * K + j];
            }
        }
        break;
    }
    default: break;
    }
    int nq = vt_joint_type_nq(d->joint, d->nprim), nv = vt_joint_type_nv(d->joint, d->nprim);
    if (!finite_n(d->q, nq)) return vt__fail(err, VT_E_INPUT, "%s.joint.q: not finite", where);
    if (!finite_n(d->v, nv)) return vt__fail(err, VT_E_INPUT, "%s.joint.v: not finite", where);
    if (!finite_n(d->tau, nv)) return vt__fail(err, VT_E_INPUT, "%s.joint.tau: not finite", where);
    if (d->joint == VT_JOINT_SPHERICAL || d->joint == VT_JOINT_FREE) {
        const double *qt = d->q + (d->joint == VT_JOINT_FREE ? 3 : 0);
        double nrm = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        if (fabs(nrm - 1) > 1e-6)
            return vt__fail(err, VT_E_INPUT,
                            "%s.joint.q: quaternion norm %.9g is not within 1e-6 of 1", where, nrm);
        for (int k = 0; k < 6; k++)
            if (d->spring_k[k] != 0 || d->spring_d[k] != 0)
                return vt__fail(err, VT_E_INPUT, "%s.joint.spring: not allowed on a %s joint", where,
                                vt_joint_type_name(d->joint));
    } else {
        if (!finite_n(d->spring_k, nq) || !finite_n(d->spring_d, nq) || !finite_n(d->spring_qref, nq))
            return vt__fail(err, VT_E_INPUT, "%s.joint.spring: not finite", where);
        for (int k = 0; k < nq; k++) {
            if (d->spring_k[k] < 0)
                return vt__fail(err, VT_E_INPUT, "%s.joint.spring.k[%d]: negative stiffness (%g)", where,
                                k, d->spring_k[k]);
            if (d->spring_d[k] < 0)
                return vt__fail(err, VT_E_INPUT, "%s.joint.spring.d[%d]: negative damping (%g)", where, k,
                                d->spring_d[k]);
        }
    }
    if (!finite_n(d->force, 3)) return vt__fail(err, VT_E_INPUT, "%s.force: not finite", where);
    if (!finite_n(d->torque, 3)) return vt__fail(err, VT_E_INPUT, "%s.torque: not finite", where);
    return VT_OK;
}
