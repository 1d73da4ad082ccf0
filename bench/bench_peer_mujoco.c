/* vtdyn against MuJoCo (Debian's libmujoco-dev), timed on this machine in the same run: the same URDF
 * robots, fixed base, one random state, forward dynamics per call. MuJoCo loads each URDF itself
 * (meshes stripped, static bodies kept, contacts and the constraint solver off, so that mj_forward is
 * the smooth dynamics M qacc = tau - c of a tree); its qacc is compared with vtdyn's qdd joint by joint
 * (the two must be the same physics before their times mean anything). CSV on stdout.
 * Built only where MuJoCo is installed. Usage: bench_peer_mujoco [seconds per robot] [URDF ...]; exit status 1 when a robot's
 * qacc differs from vtdyn's qdd by more than 1e-7. (Debian's MuJoCo 2.2.2 differs by up to 4e-8 on the
 * robots whose URDF has products of inertia; at the states of data/reference/urdf it differs by
 * the same amount from the MuJoCo 2.2.2 results stored there, which vtdyn matches to 1e-15: the
 * difference is that build's, not vtdyn's.) */
#define _GNU_SOURCE /* mkstemps */
#include "bench_util.h"
#include "bench_peer.h"
#include "vtdyn/vtdyn.h"
#include <libxml/parser.h>
#include <libxml/tree.h>
#include <math.h>
#include <mujoco/mujoco.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the URDF without visual and collision elements (their meshes are absent) and with MuJoCo's compiler
 * options, written to `out` */
static int strip_urdf(const char *in, const char *out) {
    xmlDocPtr doc = xmlReadFile(in, NULL, XML_PARSE_NONET | XML_PARSE_NOBLANKS);
    if (!doc) return 0;
    xmlNodePtr robot = xmlDocGetRootElement(doc);
    for (xmlNodePtr link = robot->children; link; link = link->next) {
        if (link->type != XML_ELEMENT_NODE || xmlStrcmp(link->name, BAD_CAST "link")) continue;
        xmlNodePtr c = link->children;
        while (c) {
            xmlNodePtr next = c->next;
            if (c->type == XML_ELEMENT_NODE &&
                (!xmlStrcmp(c->name, BAD_CAST "visual") || !xmlStrcmp(c->name, BAD_CAST "collision"))) {
                xmlUnlinkNode(c);
                xmlFreeNode(c);
            }
            c = next;
        }
    }
    xmlNodePtr mj = xmlNewChild(robot, NULL, BAD_CAST "mujoco", NULL);
    xmlNodePtr comp = xmlNewChild(mj, NULL, BAD_CAST "compiler", NULL);
    xmlNewProp(comp, BAD_CAST "fusestatic", BAD_CAST "false");
    xmlNewProp(comp, BAD_CAST "discardvisual", BAD_CAST "true");
    int ok = xmlSaveFile(out, doc) > 0;
    xmlFreeDoc(doc);
    return ok;
}

/* one round: `calls` calls of vtdyn (a) or of MuJoCo (b) */
typedef struct {
    const vt_model *vm;
    vt_data *vd;
    const mjModel *mm;
    mjData *md;
    long calls;
} round_ctx;
static double round_vt(void *p) {
    round_ctx *c = (round_ctx *)p;
    return forward_ns(c->vm, c->vd, c->calls);
}
static double round_mj(void *p) {
    round_ctx *c = (round_ctx *)p;
    double a = now();
    for (long k = 0; k < c->calls; k++) mj_forward(c->mm, c->md);
    return (now() - a) * 1e9 / (double)c->calls;
}

static int disagree; /* robots whose qacc differs from vtdyn's qdd by more than 1e-7 */

static void one_robot(const char *path, double sec) {
    const char *name = strrchr(path, '/') ? strrchr(path, '/') + 1 : path;
    vt_model *vm = peer_vtdyn_model(path);
    if (!vm) return;
    vt_error err;
    char tmp[] = "/tmp/vtdyn-mujoco-XXXXXX.urdf";
    int fd = mkstemps(tmp, 5);
    if (fd < 0 || !strip_urdf(path, tmp)) { fprintf(stderr, "%s: cannot prepare the URDF for MuJoCo\n", name); vt_model_free(vm); return; }
    close(fd);
    char msg[1000] = "";
    mjModel *mm = mj_loadXML(tmp, NULL, msg, sizeof msg);
    remove(tmp);
    if (!mm) { printf("%s,,,,,,,MuJoCo refused it: %s\n", name, msg); disagree++; vt_model_free(vm); return; }
    mm->opt.disableflags |= mjDSBL_CONSTRAINT | mjDSBL_CONTACT;
    mjData *md = mj_makeData(mm);
    vt_data *vd = vt_data_create(vm);
    vt_data_set_threads(vd, 1);
    /* one random state, joint by joint by name (hinge and slide joints: one coordinate each); the
     * pairs (vtdyn's velocity offset, MuJoCo's dof) for the comparison */
    double *q = vt_data_q(vd), *v = vt_data_v(vd);
    unsigned s = 12345;
    int matched = 0, nb = vt_model_nbodies(vm);
    int *vt_dof = malloc(sizeof(int) * (size_t)nb), *mj_dof = malloc(sizeof(int) * (size_t)nb);
    for (int i = 0; i < nb; i++) {
        vt_layout L;
        vt_model_layout(vm, i, &L);
        if (L.nv != 1) continue;
        int j = mj_name2id(mm, mjOBJ_JOINT, L.joint);
        if (j < 0) continue;
        double qi, vi;
        peer_draw(&s, &qi, &vi);
        q[L.q_offset] = qi;
        v[L.v_offset] = vi;
        md->qpos[mm->jnt_qposadr[j]] = qi;
        md->qvel[mm->jnt_dofadr[j]] = vi;
        vt_dof[matched] = L.v_offset;
        mj_dof[matched] = mm->jnt_dofadr[j];
        matched++;
    }
    vt_forward(vm, vd, &err);
    mj_forward(mm, md);
    const double *qdd = vt_data_qdd(vd);
    double diff = 0, scale = 1;
    for (int k = 0; k < matched; k++) {
        diff = fmax(diff, fabs(qdd[vt_dof[k]] - md->qacc[mj_dof[k]]));
        scale = fmax(scale, fabs(qdd[vt_dof[k]]));
    }
    free(vt_dof);
    free(mj_dof);
    /* interleaved rounds; the median of the per-round ratios */
    double t1 = forward_ns(vm, vd, 1000);
    round_ctx c = {vm, vd, mm, md, (long)(0.02 / (t1 * 1e-9)) + 1};
    ab_medians r = interleaved(round_vt, round_mj, &c, 9, sec);
    printf("%s,%d,%d,%d,%.0f,%.0f,%.2f,%.1e\n", name, nb, mm->nv, matched, r.a, r.b, r.b_over_a, diff / scale);
    fflush(stdout);
    if (!(diff / scale <= 1e-7)) disagree++;
    mj_deleteData(md);
    mj_deleteModel(mm);
    vt_data_free(vd);
    vt_model_free(vm);
}

int main(int argc, char **argv) {
    passive_wait(argv);
    double sec = argc > 1 ? atof(argv[1]) : 2.0;
    printf("robot,bodies,mujoco_nv,joints_compared,vtdyn_ns,mujoco_ns,mujoco_over_vtdyn,qacc_difference\n");
    peer_robots(argc, argv, sec, one_robot);
    printf("# MuJoCo %s, mj_forward with contacts and constraints off; vtdyn vt_forward; one thread each\n", mj_versionString());
    printf("# qacc agrees to 1e-7 on every robot: %s\n", disagree ? "no" : "yes");
    return disagree ? 1 : 0;
}
