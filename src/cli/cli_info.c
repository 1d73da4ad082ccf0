/* vtdyn info SCENE [--json]: what the scene is and how the engine will run it. */
#include "cli.h"
#include <string.h>

int cmd_info(int argc, char **argv) {
    cli_common c = {0};
    int json = 0;
    for (int i = 1; i < argc; i++) {
        int r = cli_common_option(&c, argc, argv, &i);
        if (r < 0) return EXIT_USAGE;
        if (r) continue;
        if (!strcmp(argv[i], "--json")) json = 1;
        else if (!strcmp(argv[i], "--help")) { printf("usage: vtdyn info SCENE [--json]\n"); return 0; }
        else if (argv[i][0] != '-' && !c.scene) c.scene = argv[i];
        else { fprintf(stderr, "vtdyn info: unknown option '%s'\n", argv[i]); return EXIT_USAGE; }
    }
    vt_model *m;
    int rc = cli_load_model(&c, &m);
    if (rc) return rc;
    int n = vt_model_nbodies(m), count[VT_JOINT_NTYPES] = {0};
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        count[L.type]++;
    }
    vt_topology_summary T;
    vt_model_topology(m, &T);
    int eff = vt_model_effects(m);
    int threads = c.threads ? c.threads : cli_default_threads();
    int show = T.nbranches < 20 ? T.nbranches : 20;
    if (json) {
        printf("{\n \"name\": ");
        cli_json_string(stdout, vt_model_name(m));
        printf(",\n \"bodies\": %d, \"dof\": %d, \"nq\": %d, \"modal_coordinates\": 0,\n \"joints\": {", n,
               vt_model_nv(m), vt_model_nq(m));
        int first = 1;
        for (int t = 0; t < VT_JOINT_NTYPES; t++)
            if (count[t]) { printf("%s\"%s\": %d", first ? "" : ", ", vt_joint_type_name(t), count[t]); first = 0; }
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
        printf("]},\n \"threads\": %d, \"schedule\": \"serial\",\n \"loops\": [], \"constraint_rows\": 0,\n \"effects\": {", threads);
        for (int k = 0; k < 6; k++)
            printf("%s\"%s\": %s", k ? ", " : "", vt_effect_name(1 << k), (eff >> k) & 1 ? "true" : "false");
        printf("}\n}\n");
    } else {
        printf("scene:        %s (%s)\n", c.scene, vt_model_name(m));
        printf("bodies:       %d\n", n);
        printf("dof:          %d velocity coordinates, %d coordinates, 0 modal\n", vt_model_nv(m), vt_model_nq(m));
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
        printf("threads:      %d requested; the passes run serially in this version\n", threads);
        printf("cut joints:   none (0 constraint rows)\n");
        printf("effects on:  ");
        for (int k = 0; k < 6; k++)
            if ((eff >> k) & 1) printf(" %s", vt_effect_name(1 << k));
        printf("\n");
    }
    vt_model_free(m);
    return 0;
}
