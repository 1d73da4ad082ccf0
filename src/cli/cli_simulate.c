/* vtdyn simulate SCENE: integrate from the scene's state, CSV out (cli.md). */
#include "cli.h"
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int num_arg(const char *opt, const char *s, double *out) {
    char *end;
    double v = strtod(s, &end);
    if (!*s || *end || !isfinite(v) || !(v > 0)) {
        fprintf(stderr, "vtdyn simulate: %s: expected a number > 0, got '%s'\n", opt, s);
        return -1;
    }
    *out = v;
    return 0;
}

int cmd_simulate(int argc, char **argv) {
    cli_common c = {.cmd = CMD_SIMULATE};
    const char *out = NULL, *integ = NULL, *stab = NULL;
    double t_end = -1, dt = -1, rtol = -1, atol = -1;
    int progress = -1;
    cli_args a = {CMD_SIMULATE, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        const char *opt = argv[a.i - 1], *v = a.value;
        if (id == OPT_OUTPUT) out = v;
        else if (id == OPT_T_END) { if (num_arg(opt, v, &t_end)) return EXIT_USAGE; }
        else if (id == OPT_DT) { if (num_arg(opt, v, &dt)) return EXIT_USAGE; }
        else if (id == OPT_RTOL) { if (num_arg(opt, v, &rtol)) return EXIT_USAGE; }
        else if (id == OPT_ATOL) { if (num_arg(opt, v, &atol)) return EXIT_USAGE; }
        else if (id == OPT_INTEGRATOR) integ = v;
        else if (id == OPT_STABILIZATION) stab = v;
        else if (id == OPT_PROGRESS) progress = 1;
        else if (id == OPT_QUIET) progress = 0;
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    int rc = cli_load_model(&c, &m);
    if (rc) return rc;
    vt_sim_options o = c.sim;
    if (t_end > 0) c.t_end = t_end;
    if (dt > 0) o.dt = dt;
    if (rtol > 0) o.rtol = rtol;
    if (atol > 0) o.atol = atol;
    if (integ) {
        int k = vt_integrator_from_name(integ);
        if (k < 0) {
            fprintf(stderr, "vtdyn simulate: --integrator: unknown '%s' (euler, symplectic-euler, rk4, dopri5, implicit)\n", integ);
            vt_model_free(m);
            return EXIT_USAGE;
        }
        o.method = (vt_integrator)k;
    }
    if (stab) {
        if (!strcmp(stab, "none")) o.stabilization = 0;
        else if (!strcmp(stab, "baumgarte")) {
            o.stabilization = 1;
            if (o.alpha == 0 && o.beta == 0) o.alpha = o.beta = 10; /* the scene's, else 10 and 10 */
        } else if (!strcmp(stab, "projection")) o.stabilization = 2;
        else {
            fprintf(stderr, "vtdyn simulate: --stabilization: unknown '%s' (none, baumgarte, projection)\n", stab);
            vt_model_free(m);
            return EXIT_USAGE;
        }
    }
    const int fixed_step = o.method != VT_INT_DOPRI5 && o.method != VT_INT_BDF;
    double h_out = o.dt * c.output_every;
    if (o.method == VT_INT_DOPRI5 || o.method == VT_INT_BDF) h_out = fmax(h_out, 1e-12);
    /* output rows counted before anything is written: a count past what a long holds (--dt 1e-300,
     * --t-end 1e308) is refused rather than converted */
    const double rows = ceil(c.t_end / h_out - 1e-9), steps = fixed_step ? c.t_end / o.dt : 0;
    if (!(rows <= 1e9) || !(steps <= 1e15)) {
        fprintf(stderr, "vtdyn simulate: --t-end %g with --dt %g and output every %d step%s: %.3g rows and %.3g steps "
                "(at most 1e9 rows and 1e15 steps)\n", c.t_end, o.dt, c.output_every, c.output_every == 1 ? "" : "s", rows, steps);
        vt_model_free(m);
        return EXIT_USAGE;
    }
    FILE *f = out ? fopen(out, "w") : stdout;
    if (!f) { fprintf(stderr, "vtdyn simulate: %s: cannot write (%s)\n", out, strerror(errno)); vt_model_free(m); return EXIT_USAGE; }
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, c.threads ? c.threads : vt_model_default_threads(m));
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) { fprintf(stderr, "vtdyn simulate: %s\n", err.msg); vt_data_free(d); vt_model_free(m); if (out) fclose(f); return EXIT_USAGE; }
    int nq = vt_model_nq(m), nv = vt_model_nv(m), nr = vt_model_loop_rows(m);
    if (o.stabilization == 2 && nr) {
        double dq, dv;
        vt_sim_initial_correction(s, &dq, &dv);
        fprintf(stderr, "simulate: initial state projected onto the constraints (max |dq| %.3g, max |dv| %.3g)\n", dq, dv);
    }
    double *phi = malloc(sizeof(double) * (size_t)(nr + 1));
    fprintf(f, "t");
    for (int k = 0; k < nq; k++) fprintf(f, ",q%d", k);
    for (int k = 0; k < nv; k++) fprintf(f, ",v%d", k);
    fprintf(f, ",energy,energy_drift,constraint_error\n");
    double ke, pe;
    vt_energy(m, d, &ke, &pe);
    const double e0 = ke + pe, scale = fmax(1, fabs(e0));
    long nout = (long)rows;
    double drift = 0;
    if (progress < 0) progress = isatty(2);
    double wall0 = cli_now();
    for (long i = 0; i <= nout; i++) {
        double t = i == nout ? c.t_end : i * h_out;
        if (i > 0 && vt_sim_advance(s, t, &err) != VT_OK) {
            if (progress) fprintf(stderr, "\n");
            fprintf(stderr, "vtdyn simulate: %s: %s\n", c.scene, err.msg);
            free(phi); vt_sim_free(s); vt_data_free(d); vt_model_free(m);
            if (out) fclose(f);
            return EXIT_COMPUTE;
        }
        vt_energy(m, d, &ke, &pe);
        double cerr = 0;
        if (nr) {
            vt_loop_rates(m, d, phi, NULL);
            for (int k = 0; k < nr; k++) cerr = fmax(cerr, fabs(phi[k]));
        }
        drift = (ke + pe - e0 - vt_sim_work(s)) / scale;
        fprintf(f, "%.17g", vt_sim_time(s));
        for (int k = 0; k < nq; k++) fprintf(f, ",%.17g", vt_data_q(d)[k]);
        for (int k = 0; k < nv; k++) fprintf(f, ",%.17g", vt_data_v(d)[k]);
        fprintf(f, ",%.17g,%.17g,%.17g\n", ke + pe, drift, cerr);
        if (progress && (i % 64 == 0 || i == nout)) {
            int w = (int)(40.0 * (double)i / (double)(nout ? nout : 1));
            fprintf(stderr, "\r[%-40.*s] t = %.4g / %.4g", w, "========================================", vt_sim_time(s), c.t_end);
        }
    }
    if (progress) fprintf(stderr, "\n");
    fprintf(stderr, "simulate: %ld steps, %ld evaluations, %.3f s wall, final drift %.3g\n", vt_sim_steps(s),
            vt_sim_evaluations(s), cli_now() - wall0, drift);
    free(phi);
    vt_sim_free(s);
    vt_data_free(d);
    vt_model_free(m);
    int bad = fflush(f) != 0 || ferror(f);
    if (out && fclose(f) != 0) bad = 1;
    if (bad) { fprintf(stderr, "vtdyn simulate: cannot write the output\n"); return EXIT_COMPUTE; }
    return 0;
}
