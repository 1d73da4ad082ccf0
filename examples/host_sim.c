/* A host simulator around vtdyn: host_sim ROBOT.urdf [T_END]
 *
 * The robot on a floating base falls onto a ground at z = 0 modelled by penalty springs under its
 * feet (the leaves of the tree), applied through the force callback as forces at points. A PD
 * controller holds the joints through tau, set between steps. Half-way the host teleports the robot
 * back up and stops it (a reset): the integrator continues from the new state. At the end the motion's
 * inverse dynamics gives back the controller's torques, and the energy balance closes: total energy
 * minus its value at the start of the segment minus the work of the non-conservative forces (the
 * controller, the contact springs and dampers, the joint dampers) stays at the integrator's error.
 * Exits 1 when either check fails. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <vtdyn/vtdyn.h>

typedef struct {
    int nfeet, feet[16];
    double k, c;    /* ground stiffness (N/m) and damping (N s/m) */
} ground;

/* the callback: inside it the world arrays are the current evaluation's */
static void contact(const vt_model *m, vt_data *d, void *user) {
    const ground *g = user;
    const double *x = vt_data_xpos(d);
    (void)m;
    for (int f = 0; f < g->nfeet; f++) {
        const int b = g->feet[f];
        const double z = x[3 * b + 2];
        if (z >= 0) continue;
        double vw[6]; /* [linear; angular], world */
        vt_data_body_vel_world(d, b, vw);
        const double F[3] = {-g->c * vw[0], -g->c * vw[1], fmax(0, -g->k * z - g->c * vw[2])};
        vt_data_add_force_at(d, b, x + 3 * b, F, NULL);
    }
}

static double energy(const vt_model *m, vt_data *d) {
    double T, V;
    vt_energy(m, d, &T, &V);
    return T + V;
}

int main(int argc, char **argv) {
    if (argc < 2) { fprintf(stderr, "usage: host_sim ROBOT.urdf [T_END]\n"); return 2; }
    const double t_end = argc > 2 ? atof(argv[2]) : 1.0;
    vt_error err;
    vt_builder *b;
    if (vt_urdf_load(argv[1], 1, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 2; }
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); return 2; }
    const int n = vt_model_nbodies(m), nv = vt_model_nv(m), nq = vt_model_nq(m);
    ground g = {0, {0}, 2e4, 80};
    for (int i = 0; i < n && g.nfeet < 16; i++) { /* the feet: bodies that are nobody's parent */
        int leaf = 1;
        for (int j = 0; j < n && leaf; j++) leaf = vt_model_body_parent(m, j) != i;
        if (leaf) g.feet[g.nfeet++] = i;
    }
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1); /* a small robot: threads would cost more than they save */
    vt_data_set_force_callback(d, contact, &g);
    /* start with the lowest foot 2 cm above the ground */
    double zmin = INFINITY;
    for (int f = 0; f < g.nfeet; f++) zmin = fmin(zmin, vt_data_xpos(d)[3 * g.feet[f] + 2]);
    const int base = vt_model_joint_index(m, "root_joint");
    vt_layout L;
    vt_model_layout(m, base, &L);
    vt_data_q(d)[L.q_offset + 2] += 0.02 - zmin;
    double *q_ref = malloc(sizeof(double) * (size_t)nq);
    memcpy(q_ref, vt_data_q(d), sizeof(double) * (size_t)nq);

    vt_sim_options o;
    vt_sim_options_init(&o);
    o.method = VT_INT_RK4;
    o.dt = 2e-4;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) { fprintf(stderr, "%s\n", err.msg); return 1; }
    printf("%s: %d bodies, %d dof, %d feet; rk4, dt %g s\n", vt_model_name(m), n, nv, g.nfeet, o.dt);
    int ok = 1;
    double E0 = energy(m, d), W0 = 0, scale = fabs(E0) + 1;
    for (int seg = 0; seg < 2; seg++) {
        const double t1 = (seg + 1) * t_end / 2;
        while (vt_sim_time(s) < t1 - 1e-12) {
            /* the controller: PD on the joints (the base is free), held over the step */
            for (int i = 0; i < n; i++) {
                vt_layout J;
                vt_model_layout(m, i, &J);
                if (i == base || J.nv != 1) continue;
                vt_data_tau(d)[J.v_offset] = 4 * (q_ref[J.q_offset] - vt_data_q(d)[J.q_offset]) - 0.1 * vt_data_v(d)[J.v_offset];
            }
            if (vt_sim_step(s, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
        }
        const double E = energy(m, d), W = vt_sim_work(s) - W0;
        const double bal = E - E0 - W;
        double com[3];
        vt_com(m, d, com, NULL);
        printf("t = %.3f s: com height %.4f m, energy %+.6f J, work %+.6f J, balance %+.2e J\n", vt_sim_time(s), com[2],
               E, W, bal);
        ok &= fabs(bal) < 1e-4 * scale;
        if (seg == 0) { /* the teleport: back to the start, at rest; the next step starts there */
            memcpy(vt_data_q(d), q_ref, sizeof(double) * (size_t)nq);
            memset(vt_data_v(d), 0, sizeof(double) * (size_t)nv);
            E0 = energy(m, d);
            W0 = vt_sim_work(s);
            printf("teleported back to the start at rest\n");
        }
    }
    /* inverse dynamics of the motion: the accelerations of the last state give back the torques */
    double *qdd = malloc(sizeof(double) * (size_t)nv), *tau = malloc(sizeof(double) * (size_t)nv);
    if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
    if (vt_inverse_dynamics(m, d, qdd, tau, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    double worst = 0, tmax = 0;
    for (int k = 0; k < nv; k++) {
        worst = fmax(worst, fabs(tau[k] - vt_data_tau(d)[k]));
        tmax = fmax(tmax, fabs(vt_data_tau(d)[k]));
    }
    printf("inverse dynamics of the motion: the controller's torques (largest %.3f N m) back to %.1e N m\n", tmax,
           worst);
    ok &= worst < 1e-8 * (1 + tmax);
    printf("%s\n", ok ? "host_sim: energy balance and inverse dynamics check out" : "host_sim: FAILED");
    free(qdd); free(tau); free(q_ref);
    vt_sim_free(s);
    vt_data_free(d);
    vt_model_free(m);
    return ok ? 0 : 1;
}
