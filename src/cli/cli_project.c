/* vtdyn project SCENE [--state STATE] [--reference]: the state moved onto the cut joints' constraint
 * manifold (vt_project_state), written as a state file that `accel --state` and `simulate` read. */
#include "cli.h"
#include <math.h>
#include <stdlib.h>
#include <string.h>

int cmd_project(int argc, char **argv) {
    cli_common c = {.cmd = CMD_PROJECT};
    const char *state = NULL;
    int reference = 0;
    cli_args a = {CMD_PROJECT, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        if (id == OPT_STATE) state = a.value;
        else if (id == OPT_REFERENCE) reference = 1;
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    vt_data *d;
    const int rc = cli_load(&c, state, &m, &d);
    if (rc) return rc;
    vt_error err;
    double dq = 0, dv = 0;
    if (vt_project_state(m, d, reference, &dq, &dv, &err) != VT_OK) {
        fprintf(stderr, "vtdyn: %s: %s\n", c.scene, err.msg);
        vt_data_free(d);
        vt_model_free(m);
        return EXIT_COMPUTE;
    }
    const int r = vt_model_loop_rows(m), nq = vt_model_nq(m), nv = vt_model_nv(m);
    double *phi = calloc((size_t)r + 1, sizeof(double)), *phidot = calloc((size_t)r + 1, sizeof(double)), e = 0, ed = 0;
    vt_loop_rates(m, d, phi, phidot);
    for (int i = 0; i < r; i++) { e = fmax(e, fabs(phi[i])); ed = fmax(ed, fabs(phidot[i])); }
    FILE *f = stdout;
    fputs("{\"q\": ", f);
    cli_json_numbers(f, vt_data_q(d), nq);
    fputs(",\n \"v\": ", f);
    cli_json_numbers(f, vt_data_v(d), nv);
    fputs(",\n \"tau\": ", f);
    cli_json_numbers(f, vt_data_tau(d), nv);
    fputs("}\n", f);
    fprintf(stderr, "project: largest correction %.3g in q, %.3g in v; now |phi| %.3g, |C v| %.3g (%s)\n", dq, dv, e, ed,
            reference ? "dense reference" : "through the loop stage");
    free(phi);
    free(phidot);
    vt_data_free(d);
    vt_model_free(m);
    if (fflush(f) != 0 || ferror(f)) { fprintf(stderr, "vtdyn: cannot write the output\n"); return EXIT_COMPUTE; }
    return 0;
}
