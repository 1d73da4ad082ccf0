/* What accuracy costs in time: the work-precision study.
 *
 * Part 1 (integrators): fixed problems, each through every integrator over a ladder of steps or
 * tolerances; per run the error at t_end (max over q and v against a converged reference run of
 * another method), the energy drift (corrected for applied work and damping), the largest loop
 * error, right-hand-side evaluations (finite-difference Jacobians included) and wall time.
 *   pendulum10  a 10-link revolute chain hanging and swinging, 2 s
 *   fourbar     a spatial RSSR four-bar (crank, spherical coupler, rocker, a ball loop) under gravity, 2 s
 *   stiffarm    two flexible links, first modes at 1e4 x the rigid frequency, 5% modal damping, 0.2 s
 *   spinner     a free body spinning about its intermediate axis (it flips), 20 s, no gravity
 *   tree1000    a 1000-body random tree (generate random), 0.2 s
 * Integrators: euler (semi-implicit, in velocities), symplectic-euler (in momenta; rigid trees without
 * loops), rk4, dopri5, bdf.
 * Part 2 (the dynamics itself): chains of 10 to 10^4 bodies, the O(n) passes and the dense method in
 * double and long double: error against the long-double dense method and time per call.
 *
 * CSV on stdout (two tables, each after a header line starting with "table,"); plots with
 * bench/plot_accuracy.sh. Usage: bench_accuracy [quick]  (quick: shorter ladders, for smoke tests) */
#include "bench_util.h"
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#include "vtdyn/vtdyn.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void openblas_set_num_threads(int);

static vt_model *from_text(char *txt, const char *name) {
    vt_error err;
    vt_builder *b;
    if (!txt || vt_scene_parse(txt, strlen(txt), name, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    free(txt);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s: %s\n", name, err.msg); exit(1); }
    return m;
}

static vt_model *generated(const char *kind, int n, int flex, double stiff, double zeta) {
    vt_generate_options o = {.kind = kind, .n = n, .joint = "revolute", .flex = flex, .seed = 1,
                             .flex_stiffness = stiff, .flex_damping = zeta};
    vt_error err;
    return from_text(vt_generate(&o, &err), kind);
}

/* RSSR: crank about z at the origin (tip (0.3, 0, 0)), a coupler on a spherical joint at the crank tip
 * reaching (0, 1, 0.5) in its frame, a rocker about x at (0.3, 1, 0) with its tip 0.5 up, and a ball
 * loop joining coupler end and rocker tip (closed at q = 0) */
static vt_model *fourbar(void) {
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_error err;
    vt_body_desc_init(&d);
    d.name = "crank"; d.joint = VT_JOINT_REVOLUTE; d.mass = 1; d.com[0] = 0.15;
    d.inertia[0] = 1e-3; d.inertia[1] = d.inertia[2] = 0.0075; d.v[0] = 2;
    vt_builder_add_body(b, &d, &err);
    vt_body_desc_init(&d);
    d.name = "coupler"; d.parent = "crank"; d.joint = VT_JOINT_SPHERICAL; d.origin_xyz[0] = 0.3; d.mass = 2;
    d.com[1] = 0.5; d.com[2] = 0.25; d.q[0] = 1;
    d.inertia[0] = 0.2; d.inertia[1] = 0.01; d.inertia[2] = 0.2; d.inertia[5] = -0.02;
    vt_builder_add_body(b, &d, &err);
    vt_body_desc_init(&d);
    d.name = "rocker"; d.joint = VT_JOINT_REVOLUTE; d.axis[0] = 1; d.axis[2] = 0; d.mass = 1.5;
    d.origin_xyz[0] = 0.3; d.origin_xyz[1] = 1; d.com[2] = 0.25;
    d.inertia[0] = d.inertia[1] = 0.03; d.inertia[2] = 1e-3;
    vt_builder_add_body(b, &d, &err);
    const double pa[3] = {0, 1, 0.5}, pb[3] = {0, 0, 0.5}, z[3] = {0, 0, 0};
    vt_builder_add_loop(b, "closure", "ball", "coupler", pa, z, "rocker", pb, z, 0, &err);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "fourbar: %s\n", err.msg); exit(1); }
    return m;
}

static vt_model *spinner(void) {
    vt_builder *b = vt_builder_create();
    vt_body_desc d;
    vt_error err;
    vt_body_desc_init(&d);
    d.name = "tbar"; d.mass = 1; d.inertia[0] = 1; d.inertia[1] = 2; d.inertia[2] = 3;
    d.joint = VT_JOINT_FREE; d.q[3] = 1;
    d.v[3] = 1e-3; d.v[4] = 5; d.v[5] = 1e-3;
    vt_builder_add_body(b, &d, &err);
    const double g0[3] = {0, 0, 0};
    vt_builder_set_gravity(b, g0);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    return m;
}

typedef struct {
    const char *name, *what; /* what: the scene in words, for the plots */
    vt_model *m;
    double t_end, hang; /* hang: added to q[0] (a chain hanging down, swinging) */
    int stab;           /* loop stabilization: projection for the fixed-step methods */
    vt_integrator ref_method;
    double ref_param;   /* the reference run: rtol (adaptive) or dt */
    double h0;          /* largest fixed step of the ladder */
} problem;

typedef struct {
    double err, drift, cerr, wall;
    long evals;
    int ok;
} result;

static result run(const problem *P, vt_integrator method, double param, double *y_out) {
    result r = {0};
    vt_data *d = vt_data_create(P->m);
    vt_data_set_threads(d, 1);
    vt_data_q(d)[0] += P->hang;
    const int adaptive = method == VT_INT_DOPRI5 || method == VT_INT_BDF;
    vt_sim_options o = {.method = method, .dt = adaptive ? 0 : param, .rtol = adaptive ? param : 0,
                        .atol = adaptive ? param * 1e-3 : 0, .stabilization = P->stab ? 2 : 0};
    vt_error err;
    double T0, V0, T1, V1;
    double t0 = now();
    vt_sim *s = vt_sim_create(P->m, d, &o, &err);
    if (!s) { fprintf(stderr, "%s: %s\n", P->name, err.msg); exit(1); }
    vt_energy(P->m, d, &T0, &V0); /* after the initial projection onto the loops, if any */
    /* 50 output times: the largest loop error over them */
    r.ok = 1;
    for (int k = 1; k <= 50 && r.ok; k++) {
        if (vt_sim_advance(s, P->t_end * k / 50, &err) != VT_OK) { r.ok = 0; break; }
        if (vt_model_nloops(P->m)) {
            int rows = vt_model_loop_rows(P->m);
            double *phi = malloc(sizeof(double) * (size_t)rows);
            vt_loop_rates(P->m, d, phi, NULL);
            for (int i = 0; i < rows; i++) r.cerr = fmax(r.cerr, fabs(phi[i]));
            free(phi);
        }
    }
    r.wall = now() - t0;
    r.evals = vt_sim_evaluations(s);
    vt_energy(P->m, d, &T1, &V1);
    r.drift = (T1 + V1 - T0 - V0 - vt_sim_work(s)) / fmax(1, fabs(T0 + V0));
    const int nq = vt_model_nq(P->m), nv = vt_model_nv(P->m);
    if (y_out) {
        memcpy(y_out, vt_data_q(d), sizeof(double) * (size_t)nq);
        memcpy(y_out + nq, vt_data_v(d), sizeof(double) * (size_t)nv);
    }
    vt_sim_free(s);
    vt_data_free(d);
    return r;
}

static const char *method_name(vt_integrator m) {
    return m == VT_INT_EULER ? "euler" : m == VT_INT_SYMPLECTIC ? "symplectic-euler" : m == VT_INT_RK4 ? "rk4"
         : m == VT_INT_DOPRI5 ? "dopri5" : "bdf";
}

static void part1(int quick) {
    problem P[5] = {
        {"pendulum10", "10-link revolute chain swinging from horizontal", generated("chain", 10, 0, 0, 0), 2.0, M_PI / 2,
         0, VT_INT_DOPRI5, 1e-13, 4e-3},
        {"fourbar", "spatial four-bar closed by a ball, projection", fourbar(), 2.0, 0, 1, VT_INT_RK4, 2.5e-5, 4e-3},
        {"stiffarm", "two modal links, modes 1e4 x rigid, 5% damping", generated("chain", 2, 2, 1e4, 0.05), 0.2,
         M_PI / 2, 0, VT_INT_RK4, 2e-6, 1.6e-5},
        {"spinner", "free body spinning about its intermediate axis", spinner(), 20.0, 0, 0, VT_INT_DOPRI5, 1e-13, 4e-2},
        {"tree1000", "1000-body random tree (generate random --n 1000)", generated("random", 1000, 0, 0, 0), 0.2, 0, 0,
         VT_INT_DOPRI5, 1e-12, 4e-3},
    };
    /* what the plots name: the machine, and each problem's scene and time span */
    /* (the value last: it may hold commas) */
    printf("table,key,t_end,value\nmeta,cpu,,%s\n", cpu_label());
    for (int p = 0; p < 5; p++) printf("meta,%s,%g,%s\n", P[p].name, P[p].t_end, P[p].what);
    printf("table,problem,method,param,error,energy_drift,constraint_error,evaluations,wall_s\n");
    for (int p = 0; p < 5; p++) {
        const int ny = vt_model_nq(P[p].m) + vt_model_nv(P[p].m);
        double *ref = malloc(sizeof(double) * (size_t)ny), *y = malloc(sizeof(double) * (size_t)ny);
        result rr = run(&P[p], P[p].ref_method, P[p].ref_param, ref);
        if (!rr.ok) { fprintf(stderr, "%s: the reference run failed\n", P[p].name); exit(1); }
        const vt_integrator methods[5] = {VT_INT_EULER, VT_INT_RK4, VT_INT_DOPRI5, VT_INT_BDF, VT_INT_SYMPLECTIC};
        for (int k = 0; k < 5; k++) {
            /* symplectic Euler: rigid trees without loops only */
            if (k == 4 && (vt_model_nloops(P[p].m) || (vt_model_effects(P[p].m) & VT_EFFECT_FLEX))) continue;
            const int adaptive = k == 2 || k == 3, steps = quick ? 3 : (adaptive ? (k == 3 && p == 4 ? 4 : 8) : 6);
            for (int s = 0; s < steps; s++) {
                double param = adaptive ? pow(10, -3 - s) : P[p].h0 / pow(2, s);
                /* explicit fixed steps on the stiff arm: only those under the stability limit */
                if (!adaptive && !strcmp(P[p].name, "stiffarm") && param > 2e-5) continue;
                result r = run(&P[p], methods[k], param, y);
                double e = 0;
                for (int i = 0; i < ny; i++) e = fmax(e, fabs(y[i] - ref[i]));
                if (!r.ok || !isfinite(e)) { printf("run,%s,%s,%.3g,failed,,,%ld,%.4f\n", P[p].name, method_name(methods[k]), param, r.evals, r.wall); continue; }
                printf("run,%s,%s,%.3g,%.3e,%.3e,%.3e,%ld,%.4f\n", P[p].name, method_name(methods[k]), param, e, r.drift, r.cerr,
                       r.evals, r.wall);
                fflush(stdout);
            }
        }
        free(ref); free(y);
        vt_model_free(P[p].m);
    }
}

/* time per call of one method, median of rounds */
static double time_call(const vt_model *m, vt_data *d, int which, double *qdd) {
    vt_error err;
    double r[15];
    long per = 1;
    for (;;) { /* rounds of at least 20 ms */
        double a = now();
        for (long k = 0; k < per; k++)
            which == 0 ? vt_forward(m, d, &err) : vt_reference_forward(m, d, which - 1, qdd, NULL, &err);
        if (now() - a > 0.02 || per > (1L << 24)) break;
        per *= 2;
    }
    int nr = which == 2 ? 3 : 9;
    for (int i = 0; i < nr; i++) {
        double a = now();
        for (long k = 0; k < per; k++)
            which == 0 ? vt_forward(m, d, &err) : vt_reference_forward(m, d, which - 1, qdd, NULL, &err);
        r[i] = (now() - a) / (double)per;
    }
    qsort(r, (size_t)nr, sizeof(double), cmp);
    return r[nr / 2];
}

static void part2(int quick) {
    printf("table,n,method,error_vs_long_double,ns_per_call\n");
    const int ns[] = {10, 30, 100, 300, 1000, 3000, 10000};
    for (int t = 0; t < 7; t++) {
        const int n = ns[t];
        if (quick && n > 300) break;
        vt_model *m = generated("chain", n, 0, 0, 0);
        vt_data *d = vt_data_create(m);
        vt_data_set_threads(d, 1);
        const int nv = vt_model_nv(m);
        double *ql = malloc(sizeof(double) * (size_t)nv), *qd = malloc(sizeof(double) * (size_t)nv);
        vt_error err;
        const int have_ld = n <= 1000, have_dense = n <= 3000;
        if (have_ld && vt_reference_forward(m, d, 1, ql, NULL, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
        const char *names[3] = {"O(n) passes (double)", "dense (double)", "dense (long double)"};
        for (int which = 0; which < 3; which++) {
            if ((which == 1 && !have_dense) || (which == 2 && !have_ld)) continue;
            double ns_call = 1e9 * time_call(m, d, which, qd);
            if (which == 0) memcpy(qd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
            else vt_reference_forward(m, d, which - 1, qd, NULL, &err);
            double e = 0, s = 1;
            for (int i = 0; i < nv && have_ld; i++) { e = fmax(e, fabs(qd[i] - ql[i])); s = fmax(s, fabs(ql[i])); }
            if (have_ld) printf("dyn,%d,%s,%.3e,%.0f\n", n, names[which], e / s, ns_call);
            else printf("dyn,%d,%s,,%.0f\n", n, names[which], ns_call);
            fflush(stdout);
        }
        free(ql); free(qd);
        vt_data_free(d);
        vt_model_free(m);
    }
}

int main(int argc, char **argv) {
    passive_wait(argv);
    openblas_set_num_threads(1);
    int quick = argc > 1 && !strcmp(argv[1], "quick");
    part1(quick);
    part2(quick);
    return 0;
}
