/* BDF's two Newton solvers against n on the stiff modal arm (generate chain --n N --flex 2
 * --flex-stiffness 1e4 --flex-damping 0.05: two bending modes per link, 1e4 times faster than the
 * rigid motion, 5% damping), released from rest: the wall time each needs to reach the same accuracy.
 * For each n, a reference (rk4 at dt 2e-6, below its stability limit; where n > REFMAX, gmres at
 * rtol 1e-12 instead), then for each solver the rtol ladder 1e-5, 1e-6, ... until every q and v is
 * within TARGET of the reference at t = T; that point is run ROUNDS times and the fastest kept (the
 * two solvers differ by whole factors, well above this host's noise). dense is skipped where its Jacobian (nq + nv right-hand sides and an (nq + nv)^2 LU)
 * was already over DENSE_CAP seconds at a smaller n. One thread. CSV on stdout:
 *   n,unknowns,solver,rtol,wall_s,steps,evaluations,newton,newton_fails,linear,error,ns_per_body_step
 *   bench_bdf [NLIST] [T] [TARGET] [ROUNDS] [REFMAX] [DENSE_CAP] [RTOL0]
 *   (defaults "3,10,30,100,300,1000" 0.02 1e-6 3 300 120 1e-5; RTOL0 the ladder's first rung) */
#include "bench_util.h"
#include <math.h>

static void die(const char *what, const vt_error *err) {
    fprintf(stderr, "bench_bdf: %s: %s\n", what, err ? err->msg : "failed");
    exit(1);
}

static vt_model *stiff_arm(int n) {
    vt_generate_options g = {.kind = "chain", .n = n, .joint = "revolute", .flex = 2, .flex_stiffness = 1e4, .flex_damping = 0.05};
    vt_error err;
    char *json = vt_generate(&g, &err);
    if (!json) die("generate", &err);
    vt_builder *b = NULL;
    const vt_status st = vt_scene_parse(json, strlen(json), "stiffarm", &b, &err);
    free(json);
    if (st != VT_OK) die("parse", &err);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) die("compile", &err);
    return m;
}

typedef struct {
    double wall, err;
    long steps, evals, newton, fails, lin;
} run_t;

/* one run from the scene's initial state to T; the final q, v into y */
static run_t run(const vt_model *m, vt_integrator method, int solver, double dt, double rtol, double T, double *y) {
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_sim_options o;
    vt_sim_options_init(&o);
    o.method = method;
    o.dt = dt;
    o.rtol = rtol;
    o.atol = rtol * 1e-3;
    o.linear_solver = solver;
    vt_error err;
    run_t r = {0};
    const double t0 = now();
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s || vt_sim_advance(s, T, &err) != VT_OK) die("simulate", &err);
    r.wall = now() - t0;
    r.steps = vt_sim_steps(s);
    r.evals = vt_sim_evaluations(s);
    vt_sim_newton_stats(s, &r.newton, &r.fails, &r.lin, NULL);
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    memcpy(y, vt_data_q(d), sizeof(double) * (size_t)nq);
    memcpy(y + nq, vt_data_v(d), sizeof(double) * (size_t)nv);
    vt_sim_free(s);
    vt_data_free(d);
    return r;
}

int main(int argc, char **argv) {
    single_thread_blas(argv);
    const char *list = argc > 1 ? argv[1] : "3,10,30,100,300,1000";
    const double T = argc > 2 ? atof(argv[2]) : 0.02, target = argc > 3 ? atof(argv[3]) : 1e-6;
    const int rounds = argc > 4 ? atoi(argv[4]) : 3, refmax = argc > 5 ? atoi(argv[5]) : 300;
    const double dense_cap = argc > 6 ? atof(argv[6]) : 120, rtol0 = argc > 7 ? atof(argv[7]) : 1e-5;
    printf("# %s; stiff modal arm, t = %g s, error <= %g\n", cpu_label(), T, target);
    printf("n,unknowns,solver,rtol,wall_s,steps,evaluations,newton,newton_fails,linear,error,ns_per_body_step\n");
    int dense_off = 0;
    for (const char *p = list; *p;) {
        const int n = atoi(p);
        while (*p && *p != ',') p++;
        if (*p) p++;
        vt_model *m = stiff_arm(n);
        const int ny = vt_model_nq(m) + vt_model_nv(m);
        double *ref = malloc(sizeof(double) * (size_t)ny), *y = malloc(sizeof(double) * (size_t)ny);
        if (n <= refmax) run(m, VT_INT_RK4, 0, 2e-6, 0, T, ref);
        else run(m, VT_INT_BDF, VT_LS_GMRES, 0, 1e-12, T, ref);
        for (int s = 0; s < 2; s++) {
            const int solver = s ? VT_LS_GMRES : VT_LS_DENSE;
            if (!s && dense_off) { printf("%d,%d,dense,,,,,,,,,(skipped: over %g s at a smaller n)\n", n, ny, dense_cap); continue; }
            for (double rtol = rtol0; rtol >= 1e-11; rtol *= 0.1) {
                run_t best = run(m, VT_INT_BDF, solver, 0, rtol, T, y);
                double e = 0;
                for (int k = 0; k < ny; k++) e = fmax(e, fabs(y[k] - ref[k]));
                if (e > target && rtol > 1.5e-11) continue;
                for (int r = 1; r < rounds && best.wall < 30; r++) {
                    run_t again = run(m, VT_INT_BDF, solver, 0, rtol, T, y);
                    if (again.wall < best.wall) best = again;
                }
                printf("%d,%d,%s,%.0e,%.4g,%ld,%ld,%ld,%ld,%ld,%.2e,%.0f\n", n, ny, s ? "gmres" : "dense", rtol, best.wall,
                       best.steps, best.evals, best.newton, best.fails, best.lin, e, 1e9 * best.wall / (double)best.steps / n);
                fflush(stdout);
                if (!s && best.wall > dense_cap) dense_off = 1;
                break;
            }
        }
        free(ref);
        free(y);
        vt_model_free(m);
    }
    return 0;
}
