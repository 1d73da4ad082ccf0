/* Small fixed-size math (3-vectors, 3x3, spatial 6-vectors) as a precision template.
 *
 * Included once per precision: define VT_REAL (the scalar), VT_SFX(name) (the function name
 * for that precision), VT_SIN, VT_COS and VT_SQRT first. spatial.h instantiates it for double
 * (plain names) and long double (suffix _l) so that the O(n) passes and the dense reference
 * share conventions but not arithmetic.
 *
 * Conventions (model.md): 3x3 matrices row-major; a rotation E maps child to parent coordinates;
 * spatial vectors are [linear; angular]; a transform (E, r) is the pose of a child frame in its
 * parent (origin r, rotation E), and X = [[E^T, -E^T [r]x], [0, E^T]] maps parent motion vectors
 * to child coordinates. Symmetric 3x3 matrices are stored as [xx, yy, zz, xy, xz, yz].
 */
#define R_ VT_REAL
#define F_ VT_SFX

VT_INLINE void F_(v3_cross)(const R_ a[3], const R_ b[3], R_ c[3]) {
    R_ x = a[1] * b[2] - a[2] * b[1];
    R_ y = a[2] * b[0] - a[0] * b[2];
    R_ z = a[0] * b[1] - a[1] * b[0];
    c[0] = x; c[1] = y; c[2] = z;
}
VT_INLINE R_ F_(v3_dot)(const R_ a[3], const R_ b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
/* y = E x */
VT_INLINE void F_(m3_mulv)(const R_ E[9], const R_ x[3], R_ y[3]) {
    R_ a = E[0] * x[0] + E[1] * x[1] + E[2] * x[2];
    R_ b = E[3] * x[0] + E[4] * x[1] + E[5] * x[2];
    R_ c = E[6] * x[0] + E[7] * x[1] + E[8] * x[2];
    y[0] = a; y[1] = b; y[2] = c;
}
/* y = E^T x */
VT_INLINE void F_(m3t_mulv)(const R_ E[9], const R_ x[3], R_ y[3]) {
    R_ a = E[0] * x[0] + E[3] * x[1] + E[6] * x[2];
    R_ b = E[1] * x[0] + E[4] * x[1] + E[7] * x[2];
    R_ c = E[2] * x[0] + E[5] * x[1] + E[8] * x[2];
    y[0] = a; y[1] = b; y[2] = c;
}
/* C = A B */
VT_INLINE void F_(m3_mul)(const R_ A[9], const R_ B[9], R_ C[9]) {
    R_ T[9];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 9; k++) C[k] = T[k];
}
/* C = A^T B */
VT_INLINE void F_(m3t_mul)(const R_ A[9], const R_ B[9], R_ C[9]) {
    R_ T[9];
    _Pragma("GCC unroll 36")
    for (int i = 0; i < 3; i++)
        _Pragma("GCC unroll 36")
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
    _Pragma("GCC unroll 36")
    for (int k = 0; k < 9; k++) C[k] = T[k];
}
/* y = S x for symmetric S */
VT_INLINE void F_(s3_mulv)(const R_ S[6], const R_ x[3], R_ y[3]) {
    R_ a = S[0] * x[0] + S[3] * x[1] + S[4] * x[2];
    R_ b = S[3] * x[0] + S[1] * x[1] + S[5] * x[2];
    R_ c = S[4] * x[0] + S[5] * x[1] + S[2] * x[2];
    y[0] = a; y[1] = b; y[2] = c;
}
/* rotation by angle q about unit axis a (Rodrigues) */
VT_INLINE void F_(rot_axis)(const R_ a[3], R_ q, R_ E[9]) {
    R_ s = VT_SIN(q), c = VT_COS(q), t = 1 - c;
    E[0] = c + t * a[0] * a[0];       E[1] = t * a[0] * a[1] - s * a[2]; E[2] = t * a[0] * a[2] + s * a[1];
    E[3] = t * a[0] * a[1] + s * a[2]; E[4] = c + t * a[1] * a[1];       E[5] = t * a[1] * a[2] - s * a[0];
    E[6] = t * a[0] * a[2] - s * a[1]; E[7] = t * a[1] * a[2] + s * a[0]; E[8] = c + t * a[2] * a[2];
}
/* unit Hamilton quaternion [w, x, y, z] to rotation matrix */
VT_INLINE void F_(quat_to_mat)(const R_ qt[4], R_ E[9]) {
    R_ w = qt[0], x = qt[1], y = qt[2], z = qt[3];
    E[0] = 1 - 2 * (y * y + z * z); E[1] = 2 * (x * y - w * z);     E[2] = 2 * (x * z + w * y);
    E[3] = 2 * (x * y + w * z);     E[4] = 1 - 2 * (x * x + z * z); E[5] = 2 * (y * z - w * x);
    E[6] = 2 * (x * z - w * y);     E[7] = 2 * (y * z + w * x);     E[8] = 1 - 2 * (x * x + y * y);
}
/* rpy = [roll, pitch, yaw]: E = Rz(yaw) Ry(pitch) Rx(roll) (URDF) */
VT_INLINE void F_(rpy_to_mat)(const R_ rpy[3], R_ E[9]) {
    R_ cr = VT_COS(rpy[0]), sr = VT_SIN(rpy[0]);
    R_ cp = VT_COS(rpy[1]), sp = VT_SIN(rpy[1]);
    R_ cy = VT_COS(rpy[2]), sy = VT_SIN(rpy[2]);
    E[0] = cy * cp; E[1] = cy * sp * sr - sy * cr; E[2] = cy * sp * cr + sy * sr;
    E[3] = sy * cp; E[4] = sy * sp * sr + cy * cr; E[5] = sy * sp * cr - cy * sr;
    E[6] = -sp;     E[7] = cp * sr;                E[8] = cp * cr;
}

/* child motion vector from parent motion vector: y = X x */
VT_INLINE void F_(sv_xform_motion)(const R_ E[9], const R_ r[3], const R_ x[6], R_ y[6]) {
    R_ t[3];
    F_(v3_cross)(x + 3, r, t); /* w x r */
    t[0] += x[0]; t[1] += x[1]; t[2] += x[2];
    F_(m3t_mulv)(E, t, y);
    F_(m3t_mulv)(E, x + 3, y + 3);
}
/* parent force from child force: y = X^T f */
VT_INLINE void F_(sv_xform_force_T)(const R_ E[9], const R_ r[3], const R_ f[6], R_ y[6]) {
    R_ fl[3], fa[3], t[3];
    F_(m3_mulv)(E, f, fl);
    F_(m3_mulv)(E, f + 3, fa);
    F_(v3_cross)(r, fl, t);
    y[0] = fl[0]; y[1] = fl[1]; y[2] = fl[2];
    y[3] = fa[0] + t[0]; y[4] = fa[1] + t[1]; y[5] = fa[2] + t[2];
}
/* motion cross product: y = v x u = [w x u_l + v x u_a; w x u_a] */
VT_INLINE void F_(sv_crm)(const R_ v[6], const R_ u[6], R_ y[6]) {
    R_ a[3], b[3], c[3];
    F_(v3_cross)(v + 3, u, a);
    F_(v3_cross)(v, u + 3, b);
    F_(v3_cross)(v + 3, u + 3, c);
    y[0] = a[0] + b[0]; y[1] = a[1] + b[1]; y[2] = a[2] + b[2];
    y[3] = c[0]; y[4] = c[1]; y[5] = c[2];
}
/* force cross product: y = v x* f = [w x f_l; v x f_l + w x f_a] */
VT_INLINE void F_(sv_crf)(const R_ v[6], const R_ f[6], R_ y[6]) {
    R_ a[3], b[3], c[3];
    F_(v3_cross)(v + 3, f, a);
    F_(v3_cross)(v, f, b);
    F_(v3_cross)(v + 3, f + 3, c);
    y[0] = a[0]; y[1] = a[1]; y[2] = a[2];
    y[3] = b[0] + c[0]; y[4] = b[1] + c[1]; y[5] = b[2] + c[2];
}
/* rigid body momentum [p; h] = M_i v (model.md), from mass m, first moment mc = m c and
 * inertia about the origin Io (symmetric) */
VT_INLINE void F_(rb_momentum)(R_ m, const R_ mc[3], const R_ Io[6], const R_ v[6], R_ y[6]) {
    R_ t[3], u[3];
    F_(v3_cross)(v + 3, mc, t); /* w x mc = -[mc]x w */
    y[0] = m * v[0] + t[0]; y[1] = m * v[1] + t[1]; y[2] = m * v[2] + t[2];
    F_(v3_cross)(mc, v, t);     /* mc x v */
    F_(s3_mulv)(Io, v + 3, u);
    y[3] = t[0] + u[0]; y[4] = t[1] + u[1]; y[5] = t[2] + u[2];
}

#undef R_
#undef F_
