/* vtdyn demo: the README's first command. A built-in 1000-body random tree with mixed joints:
 * its topology, the O(n) passes against the dense reference, and the time per body. */
#include "cli.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct { long long calls; double median, min, max; } bench_result;
int bench_run(const vt_model *m, vt_data *d, int reference, double min_time, long long per_round, bench_result *out);

int cmd_demo(int argc, char **argv) {
    int n = 1000;
    cli_common c = {.cmd = CMD_DEMO};
    cli_args a = {CMD_DEMO, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        if (id == OPT_N) {
            char *end;
            long v = strtol(a.value, &end, 10);
            if (!*a.value || *end || v < 1 || v > 100000) {
                fprintf(stderr, "vtdyn demo: --n: expected an integer in 1..100000, got '%s'\n", a.value);
                return EXIT_USAGE;
            }
            n = (int)v;
        }
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    if (c.scene) { fprintf(stderr, "vtdyn demo: takes no operand, got '%s'\n", c.scene); return EXIT_USAGE; }
    vt_generate_options o = {.kind = "random", .n = n, .joint = "mixed", .free_base = 1, .seed = 7};
    vt_error err;
    char *text = vt_generate(&o, &err);
    vt_builder *b = NULL;
    if (!text || vt_scene_parse(text, strlen(text), "<demo>", &b, &err) != VT_OK) {
        fprintf(stderr, "vtdyn demo: %s\n", err.msg);
        free(text);
        return EXIT_COMPUTE;
    }
    free(text);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "vtdyn demo: %s\n", err.msg); return EXIT_COMPUTE; }
    cli_place_threads(c.threads);
    vt_data *d = vt_data_create(m);
    if (c.threads) vt_data_set_threads(d, c.threads);
    vt_topology_summary T;
    vt_model_topology(m, &T);
    int nv = vt_model_nv(m);
    printf("vtdyn %s demo: random tree, %d bodies, mixed joints, free base (vtdyn generate random --n %d --joint mixed --free-base --seed 7)\n",
           vt_version(), n, n);
    printf("  %d velocity coordinates, depth %d, %d leaves, %d branches (maximal unbranched paths)\n", nv, T.depth,
           T.nleaves, T.nbranches);
    if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "vtdyn demo: %s\n", err.msg); return EXIT_COMPUTE; }
    double *ref = malloc(sizeof(double) * (size_t)nv);
    if (vt_reference_forward(m, d, 0, ref, NULL, &err) != VT_OK) { fprintf(stderr, "vtdyn demo: %s\n", err.msg); return EXIT_COMPUTE; }
    const double *qdd = vt_data_qdd(d);
    double e = 0, s = 1;
    for (int k = 0; k < nv; k++) { e = fmax(e, fabs(qdd[k] - ref[k])); s = fmax(s, fabs(ref[k])); }
    printf("  first accelerations (O(n) | dense reference):\n");
    for (int k = 0; k < nv && k < 6; k++) printf("    qdd[%d] = %+.12e | %+.12e\n", k, qdd[k], ref[k]);
    printf("  max |qdd - qdd_ref| / max(1, |qdd_ref|) = %.2e\n", e / s);
    double ke, pe;
    vt_energy(m, d, &ke, &pe);
    printf("  energy: kinetic %.6f J, potential %.6f J\n", ke, pe);
    bench_result r1, r2;
    if (bench_run(m, d, 0, 0.3, 0, &r1) || bench_run(m, d, 1, 0.3, 0, &r2)) return EXIT_COMPUTE;
    printf("  O(n) passes:     %10.1f us per call, %6.1f ns per body\n", r1.median / 1e3, r1.median / n);
    printf("  dense reference: %10.1f us per call (%.0fx slower)\n", r2.median / 1e3, r2.median / r1.median);
    free(ref);
    vt_data_free(d);
    vt_model_free(m);
    return 0;
}
