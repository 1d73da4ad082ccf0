/* Build a double pendulum in code, no JSON, and step it (semi-implicit Euler) for one second. */
#include <stdio.h>
#include <vtdyn/vtdyn.h>

int main(void) {
    vt_error err;
    vt_builder *b = vt_builder_create();
    for (int i = 0; i < 2; i++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = i ? "lower" : "upper";
        d.parent = i ? "upper" : "world";
        d.mass = 1.0;
        d.com[2] = -0.5;                       /* a rod hanging along -z */
        d.inertia[0] = d.inertia[1] = 1.0 / 12; /* m L^2 / 12 */
        d.joint = VT_JOINT_REVOLUTE;
        d.axis[0] = 0; d.axis[1] = 1; d.axis[2] = 0;
        d.origin_xyz[2] = i ? -1.0 : 0.0;
        d.q[0] = i ? 0.0 : 1.0;                /* upper arm raised 1 rad */
        if (vt_builder_add_body(b, &d, &err) < 0) { fprintf(stderr, "%s\n", err.msg); return 1; }
    }
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); return 1; }
    vt_data *d = vt_data_create(m);
    double ke, pe, e0 = 0;
    const double h = 1e-4;
    for (int step = 0; step <= 10000; step++) {
        if (step % 2500 == 0) {
            vt_energy(m, d, &ke, &pe);
            if (step == 0) e0 = ke + pe;
            printf("t = %.2f  q = [%+.6f, %+.6f]  energy %.6f J (drift %+.2e)\n", step * h, vt_data_q(d)[0],
                   vt_data_q(d)[1], ke + pe, ke + pe - e0);
        }
        if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
        for (int k = 0; k < vt_model_nv(m); k++) vt_data_v(d)[k] += h * vt_data_qdd(d)[k];
        vt_integrate_q(m, vt_data_q(d), vt_data_v(d), h);
    }
    vt_data_free(d);
    vt_model_free(m);
    return 0;
}
