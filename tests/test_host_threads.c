/* A host that steps many instances on its own threads: 8 POSIX threads, each with its own data on one
 * shared model (Solo12 on a floating base), each stepping with a penalty-contact callback (forces at
 * points), a teleport, and the joint-space calls between steps. The results must be bit for bit
 * those of the same runs done one after another. CI also runs this program under ThreadSanitizer. */
#include "testutil.h"
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NJOBS 8
#define NSTEPS 300

typedef struct {
    int feet[4];
} scene_feet;
typedef struct job job;

static const scene_feet *job_feet(const job *J);
static void job_touch(job *J);
/* a ground at z = 0 with a spring-damper under each foot, at the foot's origin */
static void contact(const vt_model *m, vt_data *d, void *user) {
    (void)m;
    job *J = user;
    const scene_feet *S = job_feet(J);
    const double *x = vt_data_xpos(d);
    for (int f = 0; f < 4; f++) {
        const int b = S->feet[f];
        const double z = x[3 * b + 2];
        if (z >= 0) continue;
        double vw[6];
        vt_data_body_vel_world(d, b, vw);
        const double F[3] = {-30 * vw[0], -30 * vw[1], fmax(0, -2e4 * z - 50 * vw[2])};
        vt_data_add_force_at(d, b, x + 3 * b, F, NULL);
        job_touch(J);
    }
    vt_data_add_joint_force(d, 6, 0.2 * sin(10 * vt_data_time(d))); /* a time-dependent drive */
}

struct job {
    const vt_model *m;
    scene_feet *feet;
    int seed;
    long contacts;           /* callback evaluations with a foot in the ground */
    double q[64], v[64], tau[64], H0, J0, work;
    vt_status st;
    char msg[256];
};

static const scene_feet *job_feet(const job *J) { return J->feet; }
/* VTDYN_TSAN_CONTROL=1: every callback also bumps one shared counter without synchronisation, a
 * data race that ThreadSanitizer must report (scripts/test.sh checks that it does) */
static long shared_touches;
static int control;
static void job_touch(job *J) {
    J->contacts++;
    if (control) shared_touches++;
}

static void *run(void *arg) {
    job *J = arg;
    const vt_model *m = J->m;
    const int nq = vt_model_nq(m), nv = vt_model_nv(m);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_data_set_force_callback(d, contact, J);
    vt_data_q(d)[2] = 0.315 + 0.002 * J->seed; /* the base's height */
    for (int k = 6; k < nv; k++) vt_data_v(d)[k] = 0.1 * sin(J->seed + k);
    vt_sim_options o;
    vt_sim_options_init(&o);
    o.method = J->seed % 2 ? VT_INT_RK4 : VT_INT_EULER;
    o.dt = 5e-4;
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    J->st = s ? VT_OK : err.code;
    double H[64 * 64], Jac[6 * 64], qdd[64];
    const double pt[3] = {0, 0, 0};
    for (int i = 0; i < NSTEPS && J->st == VT_OK; i++) {
        if ((J->st = vt_sim_step(s, &err)) != VT_OK) break;
        if (i == NSTEPS / 2) vt_data_q(d)[0] += 0.5; /* a teleport */
        if (i % 25 == 0) {
            if ((J->st = vt_forward(m, d, &err)) != VT_OK) break;
            memcpy(qdd, vt_data_qdd(d), sizeof(double) * (size_t)nv);
            if ((J->st = vt_inverse_dynamics(m, d, qdd, J->tau, &err)) != VT_OK) break;
            vt_mass_matrix(m, d, H);
            vt_mass_matrix_solve(m, d, J->tau, qdd);
            vt_body_jacobian(m, d, J->feet->feet[J->seed % 4], pt, Jac);
            J->H0 += H[7 * nv + 7];
            J->J0 += Jac[5 * nv + 7];
        }
    }
    if (J->st != VT_OK) snprintf(J->msg, sizeof J->msg, "%s", err.msg);
    memcpy(J->q, vt_data_q(d), sizeof(double) * (size_t)nq);
    memcpy(J->v, vt_data_v(d), sizeof(double) * (size_t)nv);
    J->work = s ? vt_sim_work(s) : 0;
    vt_sim_free(s);
    vt_data_free(d);
    return NULL;
}

static void test_host_threads(void **st) {
    (void)st;
    control = getenv("VTDYN_TSAN_CONTROL") != NULL;
    char path[1024];
    snprintf(path, sizeof path, "%s/urdf/solo12.urdf", VTDYN_DATA_DIR);
    vt_builder *b;
    vt_error err;
    assert_int_equal(vt_urdf_load(path, 1, &b, &err), VT_OK);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    assert_true(vt_model_nq(m) <= 64 && vt_model_nv(m) <= 64);
    scene_feet feet;
    const char *names[4] = {"FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"};
    for (int f = 0; f < 4; f++) assert_true((feet.feet[f] = vt_model_body_index(m, names[f])) >= 0);
    static job par[NJOBS], ser[NJOBS];
    pthread_t th[NJOBS];
    for (int j = 0; j < NJOBS; j++) {
        memset(&par[j], 0, sizeof par[j]);
        par[j].m = m;
        par[j].feet = &feet;
        par[j].seed = j;
        ser[j] = par[j];
    }
    for (int j = 0; j < NJOBS; j++) assert_int_equal(pthread_create(&th[j], NULL, run, &par[j]), 0);
    for (int j = 0; j < NJOBS; j++) pthread_join(th[j], NULL);
    for (int j = 0; j < NJOBS; j++) run(&ser[j]);
    int touched = 0;
    for (int j = 0; j < NJOBS; j++) {
        if (par[j].st != VT_OK) fail_msg("job %d: %s", j, par[j].msg);
        assert_int_equal(ser[j].st, VT_OK);
        assert_memory_equal(par[j].q, ser[j].q, sizeof par[j].q);
        assert_memory_equal(par[j].v, ser[j].v, sizeof par[j].v);
        assert_memory_equal(par[j].tau, ser[j].tau, sizeof par[j].tau);
        assert_memory_equal(&par[j].H0, &ser[j].H0, sizeof(double));
        assert_memory_equal(&par[j].J0, &ser[j].J0, sizeof(double));
        assert_memory_equal(&par[j].work, &ser[j].work, sizeof(double));
        assert_int_equal(par[j].contacts, ser[j].contacts);
        touched += par[j].contacts > 0;
    }
    /* the runs did something: every robot met the ground, and the runs differ */
    assert_true(touched == NJOBS);
    assert_true(memcmp(par[0].q, par[1].q, sizeof par[0].q) != 0);
    print_message("%d host threads x %d steps with contact callbacks: bit-identical to the serial runs\n", NJOBS, NSTEPS);
    vt_model_free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_host_threads)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
