/* vtdyn info SCENE [--json]: what the scene is and how the engine will run it. */
#include "cli.h"
#include <math.h>
#include <string.h>
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
#include <malloc.h>
/* the heap bytes in use, as glibc's allocator counts them; 0 where it cannot tell (a sanitizer's
 * allocator answers zeros) */
static size_t heap_in_use(void) { return mallinfo2().uordblks; }
#else
static size_t heap_in_use(void) { return 0; }
#endif

/* loop l: name, type, end bodies by name ("world"); returns its rows */
static int loop_of(const vt_model *m, int l, const char **name, const char **type, const char **body_a,
                   const char **body_b) {
    int rows, e[2];
    vt_model_loop(m, l, name, type, &rows, &e[0], &e[1]);
    const char **out[2] = {body_a, body_b};
    for (int k = 0; k < 2; k++) {
        vt_layout L;
        if (e[k] >= 0) vt_model_layout(m, e[k], &L);
        *out[k] = e[k] >= 0 ? L.body : "world";
    }
    return rows;
}

int cmd_info(int argc, char **argv) {
    cli_common c = {.cmd = CMD_INFO};
    int json = 0, diag = 0;
    cli_args a = {CMD_INFO, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        if (id == OPT_JSON) json = 1;
        else if (id == OPT_DIAGNOSTICS) diag = 1;
    }
    if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE;
    vt_model *m;
    /* what a model and one data hold: the heap's growth over loading (the builder is freed by then)
     * and over vt_data_create */
    const size_t heap0 = heap_in_use();
    int rc = cli_load_model(&c, &m);
    if (rc) return rc;
    const size_t heap1 = heap_in_use();
    vt_data *probe = vt_data_create(m);
    const size_t heap2 = heap_in_use();
    vt_data_free(probe);
    const long model_bytes = heap0 && heap1 > heap0 ? (long)(heap1 - heap0) : -1;
    const long data_bytes = probe && heap1 && heap2 > heap1 ? (long)(heap2 - heap1) : -1;
    int n = vt_model_nbodies(m), count[VT_JOINT_NTYPES] = {0}, nmodal = 0, nmbodies = 0;
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        count[L.type]++;
        nmodal += L.nm;
        nmbodies += L.nm > 0;
    }
    vt_topology_summary T;
    vt_model_topology(m, &T);
    int eff = vt_model_effects(m);
    int threads = c.threads ? c.threads : vt_default_threads();
    int show = T.nbranches < 20 ? T.nbranches : 20;
    if (json) {
        printf("{\n \"name\": ");
        cli_json_string(stdout, vt_model_name(m));
        printf(",\n \"bodies\": %d, \"dof\": %d, \"nq\": %d, \"modal_coordinates\": %d, \"modal_bodies\": %d,\n \"joints\": {", n,
               vt_model_nv(m), vt_model_nq(m), nmodal, nmbodies);
        int first = 1;
        for (int t = 0; t < VT_JOINT_NTYPES; t++)
            if (count[t]) { printf("%s\"%s\": %d", first ? "" : ", ", vt_joint_type_name(t), count[t]); first = 0; }
        int welded, merged;
        vt_model_fixed_bodies(m, &welded, &merged);
        int plain, turned;
        vt_model_sparse_joints(m, &plain, &turned);
        printf("},\n \"fixed_bodies\": {\"welded\": %d, \"merged\": %d", welded, merged);
        printf("},\n \"sparse_joints\": {\"plain\": %d, \"turned\": %d", plain, turned);
        printf("},\n \"topology\": {\"roots\": %d, \"branches\": %d, \"depth\": %d, \"leaves\": %d, \"max_children\": %d,\n  \"branch_list\": [",
               T.nroots, T.nbranches, T.depth, T.nleaves, T.max_children);
        for (int k = 0; k < T.nbranches; k++) {
            int f, len, sub;
            vt_model_branch(m, k, &f, &len, &sub);
            vt_layout L;
            vt_model_layout(m, f, &L);
            printf("%s{\"first\": ", k ? ", " : "");
            cli_json_string(stdout, L.body);
            printf(", \"length\": %d, \"subtree\": %d}", len, sub);
        }
        printf("]},\n \"threads\": %d, \"tasks\": %d,\n \"loops\": [", threads, vt_model_tasks(m));
        for (int l = 0; l < vt_model_nloops(m); l++) {
            const char *ln, *lt, *ba, *bb;
            int rows = loop_of(m, l, &ln, &lt, &ba, &bb);
            printf("%s{\"name\": ", l ? ", " : "");
            cli_json_string(stdout, ln);
            printf(", \"type\": \"%s\", \"rows\": %d, \"a\": ", lt, rows);
            cli_json_string(stdout, ba);
            printf(", \"b\": ");
            cli_json_string(stdout, bb);
            printf("}");
        }
        printf("], \"constraint_rows\": %d,\n \"effects\": {", vt_model_loop_rows(m));
        for (int k = 0; k < 6; k++)
            printf("%s\"%s\": %s", k ? ", " : "", vt_effect_name(1 << k), (eff >> k) & 1 ? "true" : "false");
        printf("},\n \"memory\": {\"model_bytes\": ");
        if (model_bytes >= 0) printf("%ld, \"model_bytes_per_body\": %.0f", model_bytes, (double)model_bytes / n);
        else printf("null, \"model_bytes_per_body\": null");
        printf(", \"data_bytes\": ");
        if (data_bytes >= 0) printf("%ld, \"data_bytes_per_body\": %.0f", data_bytes, (double)data_bytes / n);
        else printf("null, \"data_bytes_per_body\": null");
        printf("}\n}\n");
    } else {
        printf("scene:        %s (%s)\n", c.scene, vt_model_name(m));
        printf("bodies:       %d\n", n);
        printf("dof:          %d velocity coordinates, %d coordinates, %d modal (on %d bodies)\n", vt_model_nv(m),
               vt_model_nq(m), nmodal, nmbodies);
        printf("joints:      ");
        for (int t = 0; t < VT_JOINT_NTYPES; t++)
            if (count[t]) printf(" %s %d", vt_joint_type_name(t), count[t]);
        printf("\ntopology:     %d root%s, depth %d, %d leaves, at most %d children, %d branches\n", T.nroots,
               T.nroots == 1 ? "" : "s", T.depth, T.nleaves, T.max_children, T.nbranches);
        for (int k = 0; k < show; k++) {
            int f, len, sub;
            vt_model_branch(m, k, &f, &len, &sub);
            vt_layout L;
            vt_model_layout(m, f, &L);
            printf("  branch %-4d from %-16s %6d bodies, subtree %d\n", k, L.body, len, sub);
        }
        if (show < T.nbranches) printf("  ... %d more branches\n", T.nbranches - show);
        printf("threads:      %d; the schedule has %d task%s (the fewest that balance the default threads, "
               "none under the L2 cache's grain)%s\n", threads, vt_model_tasks(m), vt_model_tasks(m) == 1 ? "" : "s", vt_model_nloops(m) ? "; the cut joints' steps 3-5 and 7 run as tasks too, the solve (step 6) on one thread" : "");
        if (!vt_model_nloops(m)) printf("cut joints:   none (0 constraint rows)\n");
        else {
            printf("cut joints:   %d, %d constraint rows\n", vt_model_nloops(m), vt_model_loop_rows(m));
            for (int l = 0; l < vt_model_nloops(m) && l < 20; l++) {
                const char *ln, *lt, *ba, *bb;
                int rows = loop_of(m, l, &ln, &lt, &ba, &bb);
                printf("  %-16s %-8s %d rows  %s -> %s\n", ln[0] ? ln : "(unnamed)", lt, rows, ba, bb);
            }
        }
        int welded, merged;
        vt_model_fixed_bodies(m, &welded, &merged);
        if (welded + merged)
            printf("fixed joints: %d bodies welded to the world, %d merged into their parents (the backward pass "
                   "skips them where no body load acts)\n", welded, merged);
        int plain, turned;
        vt_model_sparse_joints(m, &plain, &turned);
        if (plain + turned)
            printf("sparse axes:  %d revolute joints about a coordinate axis run the sparse kernels, %d of them "
                   "through an origin turned by quarter turns\n", plain + turned, turned);
        printf("effects on:  ");
        for (int k = 0; k < 6; k++)
            if ((eff >> k) & 1) printf(" %s", vt_effect_name(1 << k));
        printf("\n");
        if (model_bytes >= 0 && data_bytes >= 0)
            printf("memory:       model %ld bytes (%.0f per body), one data %ld bytes (%.0f per body)\n", model_bytes,
                   (double)model_bytes / n, data_bytes, (double)data_bytes / n);
        else printf("memory:       unknown (the allocator does not say)\n");
    }
    if (diag) { /* why a scene is hard: pivots of M'_i, K's condition, mass ratios, at the scene's state */
        vt_data *d = vt_data_create(m);
        vt_error err;
        vt_status st = vt_forward(m, d, &err);
        double lo, hi;
        vt_model_mass_ratios(m, &lo, &hi);
        printf("diagnostics at the scene's state:\n");
        printf("  mass ratio child/parent: %.3g ... %.3g\n", lo, hi);
        if (st != VT_OK && st != VT_E_NUMERIC) printf("  forward dynamics: %s\n", err.msg);
        else {
            int b;
            double p = vt_data_min_pivot(d, &b);
            vt_layout L;
            if (b >= 0) {
                vt_model_layout(m, b, &L);
                printf("  smallest pivot of M'_i: %.3g at joint '%s'\n", p, L.joint);
            }
            for (int i = 0; i < n && i < 40; i++) {
                vt_model_layout(m, i, &L);
                double pi = vt_data_body_pivot(d, i);
                if (!isnan(pi)) printf("    %-24s %.6g\n", L.joint, pi);
            }
            if (n > 40) printf("    ... %d more\n", n - 40);
            if (vt_model_nloops(m))
                printf("  K: %d rows, rank %d, condition estimate %.3g, solved by %s\n", vt_model_loop_rows(m),
                       vt_data_loop_rank(d), vt_data_loop_condition(d), vt_data_loop_solver(d));
        }
        vt_data_free(d);
    }
    vt_model_free(m);
    return 0;
}
