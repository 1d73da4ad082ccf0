/* The soak: a looped modal scene simulated with projection for 10^6 steps (RK4, dt 1e-3, 1000 s of
 * simulated time): no NaN, the constraint error within the simulation tests' projection bound
 * (1e-10), and resident memory constant (sampled every 10^4 steps over the whole run; no growth
 * after the first sample). The energy balance is reported and held to 1e-2 only: projection takes
 * energy out at every step (about 1e-6 of it per simulated second here), so the 1e-5 of the tests'
 * runs without projection does not apply.
 * The scene: `vtdyn generate chain --n 3 --loops 1 --flex 1 --flex-stiffness 100 --flex-damping 0.05`
 * (three modal links, one ball loop, damped modes at 990 rad/s). Softer modes (stiffness 20) grow
 * past the small-deformation range after 2-3 s on such chains, loop or no loop.
 * CSV of the samples on stdout, the verdict last; exit status 1 when a check fails.
 * Usage: bench_soak [steps] */
#include "bench_util.h"
#include <math.h>
#include <string.h>

static long resident_kb(void) {
    long pages = 0, rss = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f && fscanf(f, "%ld %ld", &pages, &rss) != 2) rss = 0;
    if (f) fclose(f);
    return rss * (sysconf(_SC_PAGESIZE) / 1024);
}

int main(int argc, char **argv) {
    passive_wait(argv);
    long steps = argc > 1 ? atol(argv[1]) : 1000000;
    if (steps < 10000) steps = 10000;
    vt_generate_options g = {.kind = "chain", .n = 3, .loops = 1, .flex = 1, .flex_stiffness = 100, .flex_damping = 0.05};
    vt_error err;
    char *text = vt_generate(&g, &err);
    vt_builder *b;
    if (!text || vt_scene_parse(text, strlen(text), "soak", &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    free(text);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); return 1; }
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    const double dt = 1e-3;
    vt_sim_options o = {.method = VT_INT_RK4, .dt = dt, .rtol = 1e-8, .atol = 1e-10, .stabilization = 2};
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) { fprintf(stderr, "%s\n", err.msg); return 1; }
    const int nr = vt_model_loop_rows(m), nq = vt_model_nq(m), nv = vt_model_nv(m);
    double *phi = malloc(sizeof(double) * (size_t)nr), ke, pe;
    vt_energy(m, d, &ke, &pe);
    const double e0 = ke + pe, scale = fmax(1, fabs(e0));
    printf("# %s; %d bodies, %d loop rows, %d modal coordinates; RK4, dt %g, projection; %ld steps\n", cpu_label(),
           vt_model_nbodies(m), nr, nv - 4, dt, steps);
    printf("step,t,energy_drift,max_phi,resident_kb\n");
    double worst_drift = 0, worst_phi = 0, wall0 = now();
    long rss_first = 0, rss_max = 0, rss_min = 0;
    int finite = 1;
    for (long k = 1; k <= steps; k++) {
        if (vt_sim_advance(s, (double)k * dt, &err) != VT_OK) { fprintf(stderr, "step %ld: %s\n", k, err.msg); return 1; }
        if (k % 1000 && k != steps) continue;
        const double *q = vt_data_q(d), *v = vt_data_v(d);
        for (int i = 0; i < nq; i++) finite &= isfinite(q[i]);
        for (int i = 0; i < nv; i++) finite &= isfinite(v[i]);
        vt_energy(m, d, &ke, &pe);
        vt_loop_rates(m, d, phi, NULL);
        double drift = (ke + pe - e0 - vt_sim_work(s)) / scale, mp = 0;
        for (int i = 0; i < nr; i++) mp = fmax(mp, fabs(phi[i]));
        worst_drift = fmax(worst_drift, fabs(drift));
        worst_phi = fmax(worst_phi, mp);
        if (k % 10000 == 0 || k == steps) {
            long rss = resident_kb();
            if (!rss_first) rss_first = rss_min = rss_max = rss;
            rss_max = rss > rss_max ? rss : rss_max;
            rss_min = rss < rss_min ? rss : rss_min;
            printf("%ld,%.3f,%.3e,%.3e,%ld\n", k, (double)k * dt, drift, mp, rss);
        }
    }
    const int ok = finite && worst_phi <= 1e-10 && worst_drift <= 1e-2 && rss_max == rss_first;
    printf("# %ld steps in %.1f s: %s; max |energy drift| %.3e (bound 1e-2), max |phi| %.3e (bound 1e-10), resident "
           "%ld..%ld KB (first sample %ld KB): %s\n",
           steps, now() - wall0, finite ? "no NaN" : "NON-FINITE STATE", worst_drift, worst_phi, rss_min, rss_max, rss_first,
           ok ? "PASS" : "FAIL");
    free(phi);
    vt_sim_free(s);
    vt_data_free(d);
    vt_model_free(m);
    return ok ? 0 : 1;
}
