/* What the peer benchmarks (bench_peer_mujoco.c, bench_peer_bullet.cpp) share: the robots they run,
 * the random joint state they set, vtdyn's model of a robot, and their command line. C and C++. */
#ifndef VT_BENCH_PEER_H
#define VT_BENCH_PEER_H
#include "vtdyn/vtdyn.h"
#include <stdio.h>

/* the robot as vtdyn compiles it (fixed base), or NULL with the reason on stderr */
static inline vt_model *peer_vtdyn_model(const char *path) {
    vt_builder *b;
    vt_error err;
    if (vt_urdf_load(path, 0, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return NULL; }
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) fprintf(stderr, "%s\n", err.msg);
    return m;
}

/* the next coordinate and rate of the random state, both in [-1, 1) (a small LCG: the same state in
 * both benchmarks and on every machine) */
static inline void peer_draw(unsigned *s, double *q, double *v) {
    *s = *s * 1103515245u + 12345u;
    *q = ((*s >> 8) % 20000) / 10000.0 - 1;
    *v = ((*s >> 4) % 20000) / 10000.0 - 1;
}

/* one_robot(path, seconds) on the URDF files given after the seconds, else on the seven robots of
 * data/urdf */
static inline void peer_robots(int argc, char **argv, double sec, void (*one_robot)(const char *, double)) {
    static const char *const def[] = {"double_pendulum", "ur5_robot", "panda", "rbd-iiwa", "rbd-hyq", "solo12", "rbd-atlas"};
    if (argc > 2)
        for (int i = 2; i < argc; i++) one_robot(argv[i], sec);
    else
        for (int i = 0; i < 7; i++) {
            char p[512];
            snprintf(p, sizeof p, "%s/urdf/%s.urdf", VTDYN_DATA_DIR, def[i]);
            one_robot(p, sec);
        }
}
#endif
