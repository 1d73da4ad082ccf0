/* Load a URDF robot and run forward dynamics at a state: urdf_arm ROBOT.urdf */
#include <stdio.h>
#include <vtdyn/vtdyn.h>

int main(int argc, char **argv) {
    if (argc < 2) { fprintf(stderr, "usage: urdf_arm ROBOT.urdf\n"); return 2; }
    vt_error err;
    vt_builder *b;
    if (vt_urdf_load(argv[1], 0, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 2; }
    fputs(vt_builder_warnings(b), stderr);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); return 1; }
    vt_data *d = vt_data_create(m);
    for (int k = 0; k < vt_model_nq(m); k++) vt_data_q(d)[k] = 0.1 * (k + 1);
    if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    printf("%s: %d bodies, %d dof (vtdyn %s)\n", vt_model_name(m), vt_model_nbodies(m), vt_model_nv(m), vt_version());
    for (int i = 0; i < vt_model_nbodies(m); i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        for (int k = 0; k < L.nv; k++) printf("  %-24s qdd = %+.9f\n", L.joint, vt_data_qdd(d)[L.v_offset + k]);
    }
    vt_data_free(d);
    vt_model_free(m);
    return 0;
}
