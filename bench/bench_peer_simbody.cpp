/* vtdyn against Simbody (Debian's libsimbody-dev), timed on this machine in the same run, on the
 * scenes of bench_loops: `vtdyn generate chain --n 512 --loops 1` (a 512-body revolute chain closed
 * by one ball, the case of the loops issue) and the same chain without its loop. This file reads the
 * scene JSON that vt_generate writes (cJSON) and builds the Simbody system from it: a Pin mobilizer
 * per revolute joint (Simbody's Pin turns about the common z of its F and M frames, so both frames are
 * turned to bring z onto the joint axis), Slider for prismatic, Weld for fixed, Constraint::Ball per
 * ball loop, Force::UniformGravity. Simbody's accelerations are compared with vtdyn's joint by joint
 * before the times mean anything. A Simbody call is what a host does per step: change q and u
 * (which invalidates every cached stage) and realize the Acceleration stage (kinematics, articulated
 * inertias, the loop multipliers, the accelerations). The two are timed in interleaved rounds and the
 * ratio is the per-round median. CSV on stdout.
 * Built only where Simbody is installed. Usage: bench_peer_simbody [seconds per case]; exit status 1
 * when the accelerations differ by more than 1e-9 (relative to max(1, max |qdd|); ctest runs it so
 * where Simbody is installed) */
#include "bench_util.h"
#include "vtdyn/vtdyn.h"
#include <Simbody.h>
#include <algorithm>
#include <cjson/cJSON.h>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

using namespace SimTK;

namespace {

Vec3 vec3(const cJSON *a, Vec3 def) {
    if (!cJSON_IsArray(a) || cJSON_GetArraySize(a) != 3) return def;
    return Vec3(cJSON_GetArrayItem(a, 0)->valuedouble, cJSON_GetArrayItem(a, 1)->valuedouble,
                cJSON_GetArrayItem(a, 2)->valuedouble);
}

/* URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll), a space-fixed X, Y, Z sequence */
Rotation rpy(const cJSON *origin) {
    Vec3 r = vec3(origin ? cJSON_GetObjectItem(origin, "rpy") : nullptr, Vec3(0));
    return Rotation(SpaceRotationSequence, r[0], XAxis, r[1], YAxis, r[2], ZAxis);
}

struct Peer {
    MultibodySystem system;
    SimbodyMatterSubsystem matter{system};
    GeneralForceSubsystem forces{system};
    std::vector<MobilizedBody> mob; /* scene order */
    std::vector<int> nu;            /* 1 or 0 per body */
    State state;
    std::vector<double> q0, u0;
};

/* the Simbody system of a scene of revolute, prismatic and fixed joints and ball loops; false (with
 * the reason on stderr) for anything else */
bool build(Peer &P, const char *text) {
    cJSON *s = cJSON_Parse(text);
    if (!s) { fprintf(stderr, "bench_peer_simbody: bad JSON\n"); return false; }
    Force::UniformGravity(P.forces, P.matter, vec3(cJSON_GetObjectItem(s, "gravity"), Vec3(0, 0, -9.81)));
    std::map<std::string, int> index;
    const cJSON *bodies = cJSON_GetObjectItem(s, "bodies"), *b;
    cJSON_ArrayForEach(b, bodies) {
        const std::string name = cJSON_GetObjectItem(b, "name")->valuestring;
        const cJSON *j = cJSON_GetObjectItem(b, "joint"), *in = cJSON_GetObjectItem(b, "inertia");
        const double mass = cJSON_GetObjectItem(b, "mass")->valuedouble;
        const Vec3 com = vec3(cJSON_GetObjectItem(b, "com"), Vec3(0));
        double I[6];
        for (int c = 0; c < 6; c++) I[c] = cJSON_GetArrayItem(in, c)->valuedouble;
        /* scene.md: about the centre of mass; Simbody wants it about the body origin */
        const Inertia Ib = Inertia(Vec3(I[0], I[1], I[2]), Vec3(I[3], I[4], I[5])) + Inertia(com, mass);
        Body::Rigid body(MassProperties(mass, com, Ib));
        const std::string type = cJSON_GetObjectItem(j, "type")->valuestring;
        const char *parent = cJSON_GetObjectItem(j, "parent")->valuestring;
        if (strcmp(parent, "world") && !index.count(parent)) {
            fprintf(stderr, "bench_peer_simbody: %s: parent after child\n", name.c_str());
            return false;
        }
        MobilizedBody &pm = strcmp(parent, "world") ? P.mob[(size_t)index[parent]] : P.matter.updGround();
        const cJSON *origin = cJSON_GetObjectItem(j, "origin");
        const Vec3 p0 = vec3(origin ? cJSON_GetObjectItem(origin, "xyz") : nullptr, Vec3(0));
        const Rotation R0 = rpy(origin);
        double q = 0, v = 0;
        const cJSON *jq = cJSON_GetObjectItem(j, "q"), *jv = cJSON_GetObjectItem(j, "v");
        if (jq) q = cJSON_GetArrayItem(jq, 0)->valuedouble;
        if (jv) v = cJSON_GetArrayItem(jv, 0)->valuedouble;
        if (type == "revolute" || type == "prismatic") {
            const Vec3 axis = vec3(cJSON_GetObjectItem(j, "axis"), Vec3(0, 0, 1));
            /* F and M turned alike, so that X_PB = (p0, R0 Rot(axis, q)): vtdyn's joint */
            const Rotation Ra(UnitVec3(axis), type == "revolute" ? CoordinateAxis(ZAxis) : CoordinateAxis(XAxis));
            const Transform X_PF(R0 * Ra, p0), X_BM(Ra, Vec3(0));
            if (type == "revolute") P.mob.push_back(MobilizedBody::Pin(pm, X_PF, body, X_BM));
            else P.mob.push_back(MobilizedBody::Slider(pm, X_PF, body, X_BM));
            P.nu.push_back(1);
        } else if (type == "fixed") {
            P.mob.push_back(MobilizedBody::Weld(pm, Transform(R0, p0), body, Transform()));
            P.nu.push_back(0);
        } else {
            fprintf(stderr, "bench_peer_simbody: %s: joint type %s not built here\n", name.c_str(), type.c_str());
            return false;
        }
        P.q0.push_back(q);
        P.u0.push_back(v);
        index[name] = (int)P.mob.size() - 1;
    }
    const cJSON *loops = cJSON_GetObjectItem(s, "loops"), *l;
    cJSON_ArrayForEach(l, loops) {
        if (strcmp(cJSON_GetObjectItem(l, "type")->valuestring, "ball")) {
            fprintf(stderr, "bench_peer_simbody: only ball loops are built here\n");
            return false;
        }
        const cJSON *e[2] = {cJSON_GetObjectItem(l, "a"), cJSON_GetObjectItem(l, "b")};
        MobilizedBody *mb[2];
        Vec3 x[2];
        for (int k = 0; k < 2; k++) {
            const char *bn = cJSON_GetObjectItem(e[k], "body")->valuestring;
            mb[k] = strcmp(bn, "world") ? &P.mob[(size_t)index[bn]] : &P.matter.updGround();
            x[k] = vec3(cJSON_GetObjectItem(e[k], "xyz"), Vec3(0));
        }
        Constraint::Ball(*mb[0], x[0], *mb[1], x[1]);
    }
    cJSON_Delete(s);
    P.state = P.system.realizeTopology();
    for (size_t k = 0; k < P.mob.size(); k++)
        if (P.nu[k]) {
            P.mob[k].setOneQ(P.state, 0, P.q0[k]);
            P.mob[k].setOneU(P.state, 0, P.u0[k]);
        }
    return true;
}

struct Case {
    Peer *peer;
    const vt_model *m;
    vt_data *d;
    long calls, vt_calls; /* per round: about 20 ms of each, so that each runs warm */
};

double time_vtdyn(void *c) {
    Case *C = (Case *)c;
    return forward_ns(C->m, C->d, C->vt_calls);
}

double time_simbody(void *c) {
    Case *C = (Case *)c;
    Peer &P = *C->peer;
    double a = now();
    for (long k = 0; k < C->calls; k++) {
        /* a host's step: new q and u (the same values: the state's stages are invalidated all the same) */
        P.mob[0].setOneQ(P.state, 0, P.q0[0]);
        P.mob[0].setOneU(P.state, 0, P.u0[0]);
        P.system.realize(P.state, Stage::Acceleration);
    }
    return (now() - a) * 1e9 / (double)C->calls;
}

/* one scene: agreement, then interleaved timing; returns 0 when they agree */
int one_case(const char *label, int loops, double sec) {
    vt_generate_options o = {};
    o.kind = "chain";
    o.n = 512;
    o.joint = "revolute";
    o.loops = loops;
    o.seed = 1;
    vt_error err;
    char *t = vt_generate(&o, &err);
    vt_builder *b;
    if (!t || vt_scene_parse(t, strlen(t), label, &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    Peer P;
    if (!build(P, t)) exit(1);
    free(t);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); exit(1); }
    P.system.realize(P.state, Stage::Acceleration);
    /* joint by joint: the generated chain is in scene order, one coordinate per body */
    const double *qdd = vt_data_qdd(d);
    const int n = vt_model_nbodies(m);
    double scale = 1, diff = 0;
    for (int k = 0; k < n; k++) scale = std::fmax(scale, std::fabs(qdd[k]));
    for (int k = 0; k < n; k++) diff = std::fmax(diff, std::fabs(qdd[k] - P.mob[(size_t)k].getOneUDot(P.state, 0)));
    const double rel = diff / scale;
    Case C = {&P, m, d, 1, 1};
    const double ts = time_simbody(&C), tv = time_vtdyn(&C);
    C.calls = std::max(1L, (long)(2e7 / ts));
    C.vt_calls = std::max(1L, (long)(2e7 / tv));
    ab_medians r = interleaved(time_vtdyn, time_simbody, &C, 5, sec);
    printf("%s,%d,%d,%.1f,%.1f,%.2f,%.1e\n", label, n, loops, r.a / n, r.b / n, r.b_over_a, rel);
    fflush(stdout);
    vt_data_free(d);
    vt_model_free(m);
    return rel <= 1e-9 ? 0 : 1;
}

} // namespace

int main(int argc, char **argv) {
    single_thread_blas(argv);
    passive_wait(argv);
    const double sec = argc > 1 ? atof(argv[1]) : 2.0;
    printf("scene,n,loops,vtdyn_ns_per_body,simbody_ns_per_body,simbody_over_vtdyn,max_rel_qdd_diff\n");
    int bad = one_case("chain512-ball", 1, sec);
    bad |= one_case("chain512", 0, sec);
    if (bad) fprintf(stderr, "bench_peer_simbody: accelerations differ from vtdyn's by more than 1e-9\n");
    return bad;
}
