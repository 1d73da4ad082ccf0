/* Generic joint kinematics in double and long double (joints_t.h). */
#ifndef VT_JOINTS_H
#define VT_JOINTS_H
#include "internal.h"

#define VT_REAL double
#define VT_SFX(name) name
#define VT_SQRT sqrt
#define VT_SIN sin
#define VT_COS cos
#include "joints_t.h"
#include "modal_t.h"
#undef VT_SIN
#undef VT_COS
#undef VT_REAL
#undef VT_SFX
#undef VT_SQRT

#define VT_REAL long double
#define VT_SFX(name) name##_l
#define VT_SQRT sqrtl
#define VT_SIN sinl
#define VT_COS cosl
#include "joints_t.h"
#include "modal_t.h"
#undef VT_SIN
#undef VT_COS
#undef VT_REAL
#undef VT_SFX
#undef VT_SQRT

VT_HIDDEN void vt__joint_geometry(const vt_body_desc *d, vt_jgeom *g);
VT_HIDDEN void vt__sym3_eig(const double S[6], double lam[3]);
#endif
