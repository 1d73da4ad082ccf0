/* vtdyn accel SCENE [--state STATE] [--reference]: forward dynamics as one JSON object. */
#include "cli.h"
#include <stdlib.h>
#include <string.h>

int cmd_accel(int argc, char **argv) {
    cli_common c = {.cmd = CMD_ACCEL};
    const char *state = NULL;
    int reference = 0;
    cli_args a = {CMD_ACCEL, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        if (id == OPT_STATE) state = a.value;
        else if (id == OPT_REFERENCE) reference = 1;
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    vt_data *d;
    int rc = cli_load(&c, state, &m, &d);
    if (rc) return rc;
    int n = vt_model_nbodies(m), nv = vt_model_nv(m);
    /* body_acc: 6 numbers per body, 6 + modes for a modal body ([v_dot; w_dot; eta_ddot]) */
    int *aoff = malloc(sizeof(int) * (size_t)(n + 1)), *alen = malloc(sizeof(int) * (size_t)(n + 1));
    if (!aoff || !alen) { free(aoff); free(alen); vt_data_free(d); vt_model_free(m); return EXIT_COMPUTE; }
    aoff[0] = 0;
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        alen[i] = 6 + L.nm;
        aoff[i + 1] = aoff[i] + alen[i];
    }
    double *qdd = malloc(sizeof(double) * (size_t)(nv + 1)), *acc = malloc(sizeof(double) * (size_t)aoff[n]);
    vt_error err;
    vt_status st;
    int nloops = vt_model_nloops(m), rank = 0;
    double *lambda = malloc(sizeof(double) * (size_t)(vt_model_loop_rows(m) + 1));
    double *wrench = malloc(sizeof(double) * 6 * (size_t)(nloops + 1));
    if (reference) {
        /* the loops' wrenches need the constraint rows at this state, which a forward call lays out */
        st = nloops ? vt_forward(m, d, &err) : VT_OK;
        if (st == VT_OK) st = vt_reference_forward_loops(m, d, 0, qdd, acc, lambda, &rank, &err);
        for (int l = 0; l < nloops && st == VT_OK; l++) vt_data_loop_wrench_of(d, l, lambda, wrench + 6 * l);
        for (int i = n - 1; i >= 0 && st == VT_OK; i--) { /* 6 per body -> the layout above */
            vt_layout L;
            vt_model_layout(m, i, &L);
            memmove(acc + aoff[i], acc + 6 * i, 6 * sizeof(double));
            memcpy(acc + aoff[i] + 6, qdd + L.v_offset + L.nv, sizeof(double) * (size_t)L.nm);
        }
    } else {
        st = vt_forward(m, d, &err);
        if (st == VT_OK) {
            memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
            for (int i = 0; i < n; i++) memcpy(acc + aoff[i], vt_data_body_acc(d, i), sizeof(double) * (size_t)alen[i]);
            if (nloops) memcpy(lambda, vt_data_loop_lambda(d), sizeof(double) * (size_t)vt_model_loop_rows(m));
            for (int l = 0; l < nloops; l++) vt_data_loop_wrench(d, l, wrench + 6 * l);
            rank = vt_data_loop_rank(d);
        }
    }
    if (st != VT_OK) {
        fprintf(stderr, "vtdyn: %s: %s\n", c.scene, err.msg);
        free(qdd); free(acc); free(lambda); free(wrench); free(aoff); free(alen); vt_data_free(d); vt_model_free(m);
        return EXIT_COMPUTE;
    }
    double ke, pe;
    vt_energy(m, d, &ke, &pe);
    FILE *f = stdout;
    fprintf(f, "{\n \"layout\": [");
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        fprintf(f, "%s\n  {\"body\": ", i ? "," : "");
        cli_json_string(f, L.body);
        fprintf(f, ", \"joint\": ");
        cli_json_string(f, L.joint);
        fprintf(f, ", \"nq\": %d, \"nv\": %d, \"nm\": %d, \"q_offset\": %d, \"v_offset\": %d}", L.nq, L.nv, L.nm,
                L.q_offset, L.v_offset);
    }
    fprintf(f, "\n ],\n \"qdd\": ");
    cli_json_numbers(f, qdd, nv);
    fprintf(f, ",\n \"body_acc\": [");
    for (int i = 0; i < n; i++) {
        fprintf(f, "%s\n  ", i ? "," : "");
        cli_json_numbers(f, acc + aoff[i], alen[i]);
    }
    int nl = vt_model_nloops(m), nr = vt_model_loop_rows(m);
    fprintf(f, "\n ],\n \"loop_lambda\": ");
    cli_json_numbers(f, lambda, nr);
    fprintf(f, ",\n \"loop_wrench\": [");
    for (int l = 0; l < nl; l++) {
        fprintf(f, "%s\n  ", l ? "," : "");
        cli_json_numbers(f, wrench + 6 * l, 6);
    }
    fprintf(f, "%s],\n \"loop_rank\": %d,\n", nl ? "\n " : "", rank);
    fprintf(f, " \"energy\": {\"kinetic\": %.17g, \"potential\": %.17g}\n}\n", ke, pe);
    free(qdd); free(acc); free(lambda); free(wrench); free(aoff); free(alen); vt_data_free(d); vt_model_free(m);
    if (fflush(f) != 0 || ferror(f)) { fprintf(stderr, "vtdyn: cannot write the output\n"); return EXIT_COMPUTE; }
    return 0;
}
