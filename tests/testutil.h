/* Shared helpers of the tests: random systems built through the public API, comparisons. */
#ifndef VT_TESTUTIL_H
#define VT_TESTUTIL_H
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include "vtdyn/vtdyn.h"

typedef struct { unsigned long long s; } rng;
double rng_uniform(rng *r);           /* [0, 1) */
double rng_range(rng *r, double a, double b);
int rng_int(rng *r, int n);           /* [0, n) */

typedef struct {
    int n;
    int free_base;      /* roots get free joints */
    int all_types;      /* every joint type (else revolute only) */
    int effects;        /* VT_EFFECT_* bits switched on */
    double mass_decades;/* masses 10^U(-d/2, d/2) */
    int no_damping;     /* joint springs without dampers (same random draws) */
    int axis_aligned;   /* revolute joints: no origin rotation and a coordinate axis; prismatic and
                           fixed ones: no origin rotation (same random draws) */
    int quarter_turns;  /* with axis_aligned: revolute origins turned by quarter turns instead (pi / 2
                           to double precision, or as URDF files write it, 1.57079632679) */
} rand_opts;

/* a random tree: mixed joints, non-diagonal inertias, rotated joint origins, random states,
 * springs, applied forces; built through vt_builder_add_body */
vt_builder *random_tree(rng *r, const rand_opts *o);
vt_model *compile_ok(vt_builder *b);
/* body j of the small hand-built test systems (test_api, test_simulate), initialised: mass 1 + 0.1 j,
 * an off-centre com, a diagonal inertia, tilted axes, origin 0.1 along x (none for j = 0) turned by
 * 0.2 j about z, q = 0.1 sin(3 j + k) (a quaternion [1, 0.1, 0, 0] or [0.9, 0.1, 0.2, 0.3],
 * normalised), v = 0.3 cos(j + k). name and parent are kept, not copied. */
void mixed_body(vt_body_desc *d, int j, vt_joint_type type, const char *name, const char *parent);
/* nloops cut joints of random types between random bodies "b0".."b{n-1}" (or the world), at random
 * frames: offsets within 0.3, rpy angles within +-rpy; a distance loop's length, or (length < 0)
 * one drawn in [0.2, 1) before the type. Names: prefix and the index. */
void add_random_loops(rng *r, vt_builder *b, int n, int nloops, double rpy, double length, const char *prefix);
/* vt_generate, parsed (a failure fails the test) */
vt_builder *generated_builder(const vt_generate_options *o);
/* vt_generate, parsed and compiled (grain > 0: the parallel schedule's grain) */
vt_model *generated_model(const vt_generate_options *o, int grain);

/* link i (0 crank, 1 coupler, 2 rocker) of a planar four-bar: a rod of length len along x with
 * mass 1 + i, on a revolute joint about z at x = origin_x of its parent (the world, the crank, the
 * world), at angle q and rate v */
void four_bar_link(vt_body_desc *d, int i, double len, double origin_x, double q, double v);

/* max |a - b| / max(1, max |b|) */
double rel_err(const double *a, const double *b, int n);
/* read a whole file (malloc'd) */
char *slurp(const char *path);
/* runs `vtdyn ARGS` (the built CLI, VTDYN_CLI): its standard output and error into the buffers
 * (cut at their size), and its exit status (-1 when it did not exit) */
int run_cli(const char *args, char *out, size_t cap, char *err, size_t ecap);
/* a printf format as an extended regular expression: conversions become patterns of what they
 * print, newlines are dropped (messages are matched line by line); for the tests that find every
 * error format of the sources in some case's message */
void printf_format_regex(const char *f, char *re, size_t cap);
#endif
