/* Private layouts of the builder, the compiled model and the per-instance data. */
#ifndef VT_INTERNAL_H
#define VT_INTERNAL_H

#include "vtdyn/vtdyn.h"
#include "spatial.h"
#include <stdarg.h>
#include <string.h>

#define VT_HIDDEN __attribute__((visibility("hidden")))

/* error helpers (error.c) */
VT_HIDDEN vt_status vt__fail(vt_error *err, vt_status code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
VT_HIDDEN char *vt__strdup(const char *s);
/* a unit vector along a (non-zero, finite): scaled by its largest component first where the plain
 * sum of squares would under- or overflow ([1e-300, 0, 0], [1e300, 1e300, 0]) */
VT_HIDDEN void vt__unit3(const double a[3], double u[3]);
/* The limits on what vtdyn reads (docs/scene-format.md): a scene, URDF or state file, and a name. */
#define VT_MAX_INPUT_BYTES (1L << 30)
#define VT_MAX_NAME_BYTES 1024
/* the most fixed steps one simulation takes (a step count that fits a long, and 10^15 steps is
 * beyond any run anyway) */
#define VT_MAX_STEPS 1e15
/* a whole file, NUL-terminated (malloc'd), refused past VT_MAX_INPUT_BYTES; NULL with err set */
VT_HIDDEN char *vt__read_file(const char *path, size_t *len, vt_error *err);
/* 0 when s is valid UTF-8 (no overlong forms, no surrogates, at most U+10FFFF) of at most
 * VT_MAX_NAME_BYTES bytes; else a message into why (what is wrong, and at which byte) and -1 */
VT_HIDDEN int vt__check_name(const char *s, char *why, size_t len);
/* strbuf.c: growable text; oom set (and further writes dropped) when memory runs out */
typedef struct {
    char *s;
    size_t len, cap;
    int oom;
} vt_strbuf;
VT_HIDDEN void vt__sput(vt_strbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
VT_HIDDEN void vt__sputv(vt_strbuf *b, const double *x, int n);
VT_HIDDEN void vt__sputm(vt_strbuf *b, const double *A, int rows, int cols);
/* x as printf's "%.17g" writes it, into out (at least 32 bytes); its length */
VT_HIDDEN int vt__fmt17g(double x, char *out);

/* ---- builder ---------------------------------------------------------------------------- */
typedef struct {
    char *name;      /* loop name */
    int type;        /* VT_LOOP_* */
    char *body[2];   /* a, b: body names or "world" */
    double xyz[2][3], rpy[2][3];
    double length;
} vt_loop_desc;
enum { VT_LOOP_BALL = 0, VT_LOOP_HINGE, VT_LOOP_WELD, VT_LOOP_DISTANCE };

typedef struct {
    vt_body_desc d;  /* strings below are owned copies */
    int nm;          /* modal coordinates (flex) */
    double *flex;    /* owned, nm > 0: Pt (3 x nm), Pr (3 x nm), Mee, Kee, Dee (nm x nm), eta, etad (nm) */
    int node_m;      /* the joint's attachment node on a modal parent: its modes (0: no node) */
    double *node;    /* owned: Phi (3 x node_m), Psi (3 x node_m) */
} vt_body_rec;
#define VT_MAX_MODES 64
#define VT_K_CHUNK 512 /* slots of a loop's path summed into one partial of K (loops.c) */
/* offsets in vt_body_rec.flex */
#define VT_FLEX_PT(m) 0
#define VT_FLEX_PR(m) (3 * (m))
#define VT_FLEX_MEE(m) (6 * (m))
#define VT_FLEX_KEE(m) (6 * (m) + (m) * (m))
#define VT_FLEX_DEE(m) (6 * (m) + 2 * (m) * (m))
#define VT_FLEX_ETA(m) (6 * (m) + 3 * (m) * (m))
#define VT_FLEX_ETAD(m) (7 * (m) + 3 * (m) * (m))
#define VT_FLEX_SIZE(m) (8 * (m) + 3 * (m) * (m))

typedef struct {
    int present;
    double t_end, dt, rtol, atol;
    char integrator[32];
    char stab_method[32];
    double alpha, beta;
    int output_every;
} vt_sim_desc;

/* name -> index, open addressing (FNV-1a): the scene's names looked up in O(1), so that a 10^5-body
 * scene loads and compiles in linear time. names[i] is the name of index i. */
typedef struct {
    int cap, n;
    int *slot;
} vt_name_map;
/* FNV-1a of n bytes, continuing from h (VT_FNV_OFFSET to start) */
#define VT_FNV_OFFSET 14695981039346656037ULL
VT_HIDDEN unsigned long long vt__hash_bytes(unsigned long long h, const void *p, size_t n);
VT_HIDDEN unsigned long vt__hash_str(const char *s);
/* index of s, or -1 */
VT_HIDDEN int vt__map_find(const vt_name_map *mp, const char *const *names, size_t stride, const char *s);
/* add index i (names[i] not yet in the map); -1 out of memory */
VT_HIDDEN int vt__map_add(vt_name_map *mp, const char *const *names, size_t stride, int i);

struct vt_builder {
    char *name;
    double gravity[3];
    int effects;
    int nbodies, cap;
    vt_body_rec *bodies;
    int nloops, loopcap;
    vt_loop_desc *loops;
    vt_sim_desc sim;
    int grain;       /* 0: from the machine (schedule.c) */
    double rank_tol; /* 0: model.md's 1e-10 */
    int lenient;     /* URDF: non-physical inertias are warnings, not errors */
    char *warnings;  /* one line per warning (URDF import) */
    vt_name_map names; /* body names -> index (bodies[i].d.name) */
};
/* index of the body named s, or -1 */
VT_HIDDEN int vt__builder_find(const vt_builder *b, const char *s);
VT_HIDDEN int vt__builder_add_loop(vt_builder *b, const vt_loop_desc *l, vt_error *err);

/* Semantic check of one body description; `where` prefixes messages (a JSON path or a body). */
/* the inertia tensor [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] is physically possible (positive semi-definite,
 * principal moments obeying the triangle inequalities, to 1e-9 of their sum); else VT_E_INPUT
 * naming where */
VT_HIDDEN vt_status vt__check_inertia(const double I[6], const char *where, vt_error *err);
VT_HIDDEN vt_status vt__validate_body(const vt_body_desc *d, const char *where, int lenient, vt_error *err);
VT_HIDDEN void vt__builder_warn(vt_builder *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
VT_HIDDEN int vt__builder_add_body_at(vt_builder *b, const vt_body_desc *d, const char *where, vt_error *err);
/* flex and node data with `where` naming the place in messages (a JSON path or a body) */
VT_HIDDEN vt_status vt__builder_set_flex_at(vt_builder *b, int body, int m, const double *Pt, const double *Pr,
                                            const double *Mee, const double *Kee, const double *Dee,
                                            const double *eta, const double *etad, const char *where, vt_error *err);
/* A named parameter resolved against a builder (vt_builder_set_param): the field, the body (scene
 * index; -1 for gravity) and the component. */
enum { VT_PARAM_GRAVITY = 0, VT_PARAM_MASS, VT_PARAM_COM, VT_PARAM_INERTIA, VT_PARAM_SPRING_K, VT_PARAM_SPRING_D,
       VT_PARAM_SPRING_QREF };
typedef struct { int field, body, k; } vt_param;
VT_HIDDEN vt_status vt__param_resolve(const vt_builder *b, const char *name, vt_param *p, vt_error *err);
VT_HIDDEN double vt__param_get(const vt_builder *b, const vt_param *p);
/* no checks (a case sets several, then validates the bodies once) */
VT_HIDDEN void vt__param_set_raw(vt_builder *b, const vt_param *p, double value);
/* sets and validates the body (the old value stays on a refusal); name for messages */
VT_HIDDEN vt_status vt__param_set(vt_builder *b, const vt_param *p, double value, const char *name, vt_error *err);
VT_HIDDEN vt_status vt__builder_set_node_at(vt_builder *b, int body, int m, const double *Phi, const double *Psi,
                                            const char *where, vt_error *err);


/* ---- model ------------------------------------------------------------------------------- */
/* Kernel kinds: one per joint class that pays for its own code (articulated.c). */
enum {
    VT_K_FIXED = 0, /* 0 dof */
    VT_K_REV,       /* 1 dof rotation: M'_i scalar, N'_ii a 6-vector */
    VT_K_PRI,       /* 1 dof translation */
    VT_K_MULTI,     /* 2..6 dof chain of primitives (universal, planar, cylindrical, compound) */
    VT_K_SPH,       /* spherical: T_ii = [0; E3] */
    VT_K_FREE,      /* free: T_ii = E6 */
    VT_K_MODAL,     /* a modal body, or a joint on a modal parent's node: dense (6+m) code (modal.c) */
    VT_K_COUNT
};

/* per body, in pass (seed) order: what the passes read */
/* The fields the rigid kernels read on every body come first, laid out for the sparse revolute
 * kernels: step 1 and step 8 read line 0 alone (p0 and the ints), step 2 lines 0-2 (the inertia);
 * R0 and its products, which only the general-axis and prismatic kernels read, come last. On trees
 * larger than the caches the passes stream this array, so each line a pass skips is traffic saved. */
typedef struct __attribute__((aligned(64))) {
    /* line 0 */
    double p0[3];        /* joint input frame in the parent: origin */
    int parent;          /* pass index, -1: the world (frame N) */
    int kind;
    int nv;              /* the joint's (modal coordinates follow them in the layout) */
    int qoff, voff;      /* into q and v/qdd/tau (layout order) */
    int dof;             /* pass-order dof offset: S, U, a' */
    int d2;              /* offset of the nv x nv factor of M'_i */
    int child_begin, nchild; /* into model->children (pass indices, scene order) */
    int ax;              /* REV with a = e_t: t (0..2) where R0 = E3, 3 + t where R0 is a signed
                          * permutation P (the sparse kernels, through P); PRI and FIXED with
                          * R0 = E3: VT_AX_EYE; else -1 */
    /* line 1 */
    int nq;
    int mi;              /* index in model->mb (a modal body or a joint on a node), -1 */
    double mass, mc[3];  /* m, m c */
    double Io[6];        /* I_o: M_i = [[m E3, -[mc]x], [[mc]x, I_o]] (sym6_rigid) */
    double axis[3];      /* REV, PRI */
    double R0[9];        /* joint input frame in the parent: rotation */
    double RK[9], RK2[9];/* REV: R0 [a]x and R0 [a]x^2 (Rodrigues about a, premultiplied by R0) */
    double R0a[3];       /* PRI: R0 a */
    /* ax >= 3: the origin in the joint's input frame (R0^T p0), and P as (P x)_i = s_i x_{pi_i},
     * (P^T x)_j = s'_j x_{qi_j}, the signs' bits (1: -1) in psign and qsign */
    double pJ[3];
    signed char pi[3], qi[3];
    unsigned char psign, qsign;
} vt_pbody;

/* joint geometry for the generic kinematics (joints_t.h), pass order */
typedef struct {
    int type;
    int nprim;
    int prim_kind[6];
    double prim_axis[6][3];
} vt_jgeom;

typedef struct {
    int kind, begin, end; /* a run of consecutive pass-order bodies sharing a kernel */
    int sparse;           /* most bodies in it have the sparse axis kernels (pb.ax >= 0): choose per body;
                           * 2 where some of them have turned origins (pb.ax >= 3) */
} vt_run;

/* A task of the branch-parallel schedule (schedule.c): a chain of bodies run in this task, the light
 * subtrees hanging off it (contiguous preorder ranges), and the heavy subtrees it spawns. */
typedef struct {
    int body_begin, nbody;   /* into model->sched_bodies: the chain, top-down */
    int range_begin, nrange; /* into model->sched_ranges: [begin, end) pairs */
    int spawn_begin, nspawn; /* into model->sched_spawn: task indices */
} vt_task;

/* a cut joint (loops.c): frame a on body[0], frame b on body[1] (pass indices, -1 the world) */
typedef struct {
    int type, rows, row;     /* row: offset of its rows in lambda */
    int body[2];
    double rho[2][3], Rl[2][9];
    double length;
} vt_mloop;

/* A modal body or a joint on a modal parent's node (modal.c). Pointers into model->modal_data. */
typedef struct {
    int body;            /* pass index */
    int nm, nb, nt;      /* own modes, 6 + nm (body velocity), nv + nm (v'_i) */
    int mp;              /* the parent's modes that the node couples; 0: no node */
    int eta_q, eta_v;    /* own eta in q, eta_dot in v (layout) */
    int tau_m;           /* its modal coordinates' forces in data->tau_eff (pass order) */
    int peta_q, peta_v;  /* the parent's */
    const double *Pt, *Pr, *Mee, *Kee, *Dee; /* own invariants (nm > 0) */
    const double *P6;    /* [Pt; Pr] by columns (6 x nm) */
    const double *Phi, *Psi;                 /* the node (mp > 0) */
    double mc0[3], p00[3], R00[9];           /* undeformed first moment and joint frame (flex off) */
    double schur0[36];   /* M_rr - P Mee^-1 P^T at eta = 0 (P = [Pt; Pr]): only S moves it with eta */
    double pd_gain[3];   /* M_i(eta) is positive definite while sum_k |(Pt eta)_k| pd_gain_k < 1 (modal.c) */
    int ws;              /* its workspace in data->mws (flex on) */
    int jrev;            /* the joint is one rotation (T_joint = [0; ja], r_j = 0): step 1's revolute kernel */
    int r0_eye;          /* the joint's input frame is not rotated (R0 = E3): the node's pose skips R0 */
    int strain_diag;     /* Kee and Dee are diagonal (the usual modal basis): step 2's strain reads m each */
    double ja[3];        /* jrev: the axis */
} vt_mbody;

typedef struct {
    int v, q;            /* indices into v and q (layout order) */
    int t;               /* and into data->tau_eff (pass order) */
    double k, d, qref;
} vt_spring;

typedef struct {
    int body;            /* pass index */
    double force[3], torque[3];
} vt_applied;

/* a pointer field of vt_data (its offset) and what it points to: count elements of size bytes */
typedef struct {
    size_t field, count, size;
} vt_ws_decl;

struct vt_model {
    char *name;
    int n, nq, nv;
    int ndof2;           /* sum of nv^2 */
    double gravity[3];
    int effects;         /* effects that are on (as switched) */
    int plan;            /* effects the plan computes (on and present) */
    /* scene order */
    char **body_name, **joint_name;
    vt_name_map names;        /* body_name -> scene index */
    vt_name_map jnames;       /* joint_name -> scene index (the first body of a repeated name) */
    vt_layout *layout;
    int *pass_of_scene, *scene_of_pass;
    double *q0, *v0, *tau0;   /* initial state (layout order) */
    double *com;              /* 3 per body, pass order */
    double *inertia_c;        /* 6 per body, pass order: the inertia about the com as the scene gave it */
    /* pass order */
    vt_pbody *pb;
    /* step 2's copy of pb where fixed joints let it do less (topology.c, rigid models only; NULL
     * where none do): a body welded to the world, a fixed leaf (or fixed subtree) and each child of
     * a welded body have parent -1 there (they hand nothing up), and a leaf's parent carries the
     * leaf's mass in its own (mass, mc, Io) with the leaf out of its child list. Valid only where no
     * body load enters step 2 (a leaf's load would have to reach its parent). */
    vt_pbody *pb_back;
    int nstatic, nmerged;     /* bodies welded to the world, fixed leaves merged into their parent */
    vt_jgeom *jg;
    int *children;            /* then pb_back's child lists, where they differ */
    vt_run *runs;
    int nruns;
    int *run_of;              /* pass index -> its run */
    /* the parallel schedule (task 0: the world's) */
    vt_task *tasks;
    int ntasks;
    int *sched_bodies, *sched_ranges, *sched_spawn;
    int grain;                /* subtree size from which a subtree is a task */
    int default_threads;      /* cores reported by hwloc */
    long l2_bytes;
    /* the kernel kinds (bit VT_K_*) whose steps 1, 2 and 8 prefetch every stream of a body VT_FAR
     * bodies ahead: where the passes' streams outrun the last-level cache (schedule.c); on a tree that
     * fits it costs issue slots for nothing */
    int stream_kinds;
    int *subtree_size;
    /* data->tau_eff is in pass order, so that step 2 streams it: the joint coordinates at pb.dof,
     * then each modal body's at mb.tau_m; tau_src[i] is entry i's index in the layout, tau_dst its
     * inverse */
    int *tau_src, *tau_dst;
    int *seed_number;         /* scene index -> 1-based seed number */
    /* force elements */
    vt_spring *springs;
    int nsprings;
    vt_applied *applied;
    int napplied;
    /* cut joints: the loops, and for every body on a path from a loop end to its root the loops
     * whose ends lie in its subtree (CSR, loop ids ascending) with their H slots (Eq. 50) */
    vt_mloop *loops;
    char **loop_name;
    int nloops, nrows;
    double rank_tol;
    int *act_begin, *act_n, *act_loop, *act_off, *act_par;
    int nact, hsize;
    int *path_bodies, npath;  /* preorder */
    int *fpath_bodies, nfpath; /* the path bodies whose step 8 reads f^Gamma* (not fixed, not 1-DOF) */
    int *lmoff, lmsize;       /* modal path bodies: offset of their modal part in data->wacc_m, fG_m (-1) */
    int gstride;              /* row stride of data->Gs: the largest v'_i on a path (6 when rigid) */
    /* the loop stage's traversal (loops.c, exec.c): every body pulls its children's shares in a
     * fixed order (descending pass index), so that steps 4-5 and 7 can run as tasks */
    int *act_body;            /* slot -> body */
    int *act_grow;            /* slot -> its first row in data->Gall (rows of G_i = H_i T_ii L^-T) */
    int *grow_lambda;         /* a row of Gall (and Zall) -> its constraint row (of lambda) */
    int *act_hout, houtsize;  /* slot -> offset of H_ai A_{i,i-1} in data->Hout (rows of the parent's width),
                                 -1 where it goes straight into the parent's H (its only child) */
    int *act_end;             /* slot -> which end of its loop the body is (0, 1), -1 */
    int *act_cbegin, *act_child; /* slot -> the children's slots of the same loop, descending body */
    int *lslot_begin, *lslot; /* loop -> its slots, descending body (K's row blocks, Eq. 52) */
    /* K's row block of a loop with more than VT_K_CHUNK slots is summed in chunks of consecutive slots
     * of lslot, each into a partial of its own in data->Kpart (rows x (nrows - the loop's first row))
     * and data->dpart, and the partials are added in chunk order (vt__loop_k_reduce): a loop whose path
     * spans the tree no longer sums serially. A loop of one chunk adds straight into K (offset -1). */
    int nkchunks;
    int *kchunk_begin;        /* loop -> its first chunk (nloops + 1) */
    int *kchunk_slot;         /* chunk -> its first index into lslot (nkchunks + 1) */
    long *kpart_off, *dpart_off; /* chunk -> its partials, -1: none */
    int *act_kchunk;          /* slot -> its chunk */
    long kpartsize, dpartsize;
    int *range_path;          /* schedule range -> [begin, end) of the path bodies inside it */
    /* modal bodies and node joints; flex_locked: modal bodies present, the flex effect off (they
     * run the rigid kernels with their geometry at the current eta, data->pb) */
    vt_mbody *mb;
    int nmb, nmodal, flex_locked, mws_size;
    double *modal_data;
    /* topology */
    vt_topology_summary topo;
    int *branch_first, *branch_len; /* pass indices */
    /* the stages' workspace in every data (vt__ws_declare) */
    vt_ws_decl *ws;
    int nws, wscap;
    int nlwork, niwork;       /* the loop stage's LAPACK workspace lengths */
};

/* ---- data -------------------------------------------------------------------------------- */
struct vt_data {
    const vt_model *m;
    const vt_pbody *pb;  /* model->pb, or (flex off) pbl: the rigid kernels' geometry at the current eta */
    vt_pbody *pbl;
    double *mws;         /* modal kernels' workspace */
    double *acc_out;     /* 6 + modes: vt_data_body_acc of a modal body */
    double *q, *v, *tau, *qdd;
    double *tau_eff;     /* tau + springs (pass order: model->tau_src) */
    const double *tau_extra; /* an extra generalized force, whatever the effects (integrators' M^-1 y) */
    /* pass order workspace */
    double *El, *rl;     /* R_{i,i-1} as (E, r): body i's frame in its parent's. rl of a revolute or fixed
                          * joint is p0, set once (vt_data_create, vt__flex_lock); El of a sparse revolute
                          * joint and its bias are stored only when the loop stage or the world poses need
                          * them (kinematics.c, kin_body) */
    double *cs;          /* sparse revolute joints: E's two numbers (1 - (1 - cos q), sin q) and qd, steps 2 and 8 */
    double *Ew, *rw;     /* world pose */
    double *gb;          /* gravity in body axes */
    double *vel, *bias;  /* v_i (Eq. 6), b_i (Eq. 8) */
    double *pcon;        /* X^T (p_i - M*_i a_i): articulated bias handed to the parent */
    sym6 *con;           /* R^T M*_i A_{i,i-1}: articulated inertia handed to the parent, Eq. (34) */
    double *acc;         /* v_dot_i */
    double *fext;        /* applied body loads in body coordinates (bodies that have them) */
    double *S, *U;       /* per dof: T_ii columns (MULTI, SPH), U = M*_i T_ii */
    double *L;           /* per body nv x nv: Cholesky factor of M'_i (or 1/M'_i for 1 dof) */
    double *apr;         /* a'_i, Eq. (28) */
    int have_world_pos;
    double *xfrc;        /* persistent body loads (scene order): force, torque at the com, world axes */
    int has_xfrc;
    double *xout;        /* vt_data_xpos, xquat, xmat: 3 + 4 + 9 per body, scene order */
    /* cut joints (loops.c) */
    double *Kpart, *dpart; /* K's and d's partial sums, chunk by chunk (model->kpart_off) */
    double *H, *K, *Kf, *dvec, *lambda, *phi, *CA, *CB, *cdv, *wacc, *fG, *Gs, *ev, *lwork;
    double *wacc_m, *fG_m; /* the modal parts of w_dot_i and f^Gamma*_i on modal path bodies */
    /* fG: f^Gamma*_i (6 per body; not formed on 1-DOF joints, whose step 8 needs only the sum of
     * Zall's z = M'^-1 a^T h times lambda over the rows of H_i) */
    double *Zall;
    double *Gall, *Hout; /* per slot: G rows; H A to a parent slot with more than one child */
    int *iwork;
    int loop_rank;
    int profile;         /* time the stages (vt_data_set_profile) */
    double prof_ns[4];   /* passes, steps 3-5 (a_i, H, G, K, d), step 6 (solve), step 7 */
    double baum_alpha, baum_beta; /* Baumgarte terms in d (integration only) */
    int loop_solver;     /* how K lambda = d was solved last: 0 Cholesky, 1 certified by the shifted factor, 2 eigen,
                          * 3 certified by the bound, 4 pivoted Cholesky of certified rank */
    int loop_eigen_only; /* tests: rank-deficient Ks by their eigenvalues (no pivoted certificate) */
    double k_cond;       /* condition estimate of K (1 / rcond, or the eigenvalue ratio); NaN after a
                          * Cholesky solve whose bound settled the rank: formed when asked for */
    double k_anorm;      /* ||K||_1 of the last full-rank Cholesky solve (that estimate's input) */
    double k_cond_wf;    /* loop_solver 4: ||W||_F^2 of the last pivoted solve; k_cond is formed from it and
                          * the factor Kf when asked for (vt_data_loop_condition), not on every call */
    vt_force_callback cb;
    void *cb_user;
    int in_cb;
    double time;         /* the time of the evaluation (integrators set it; vt_data_time) */
    double cb_power;     /* the power of the forces the callback added, this evaluation (vt_sim_work) */
    int threads;         /* 1: serial */
    int *task_bad;       /* per task: largest singular body it met, -1 */
    /* dynamics.c: M^-1 y runs steps 1, 2 and 8 with tau_eff = y and nothing else (no velocity
     * products, gravity, loads, strain or loops), into the caller's x and dyn_acc (minv 1); a
     * constraint correction -M^-1 C^T K^+ e runs them with y = 0 and the loop stage, whose d is -e
     * (minv 2, proj_e) */
    int minv;
    /* minv 1 with a shift, (M + A)^-1 y (an implicit step's Newton matrix, integrate.c): arm adds to
     * each joint coordinate's M'_i diagonal (pass order), g1 Dee + g2 Kee to each modal block; NULL
     * otherwise */
    const double *arm;
    double arm_g1, arm_g2;
    const double *proj_e;
    double *pwork;       /* the projection's phi and correction (integrate.c): nv + 2 rows */
    /* the articulated factors (U, L of step 2) are those of q = qfact when fact_ok; recorded only once
     * a host has asked for H^-1 y (want_fact), so that nobody else pays for the copy */
    int want_fact, fact_ok;
    double *qfact;
    double *dyn_acc, *dyn_f; /* 6 per body: a_i and f_i of Newton-Euler, accelerations of M^-1 y */
    sym6 *dyn_ic;        /* composite inertias (the mass matrix) */
    void *arena;         /* the block that the state and the per-body arrays above are carved from (data.c) */
};

/* a body index the data's model has (d may be NULL) */
static inline int vt__has_body(const vt_data *d, int body) { return d && body >= 0 && body < d->m->n; }
/* the host adds loads to this evaluation (a callback or persistent loads) and the plan applies them:
 * the passes then run serially, with fext cleared and refilled */
static inline int vt__host_loads(const vt_model *m, const vt_data *d) {
    return (d->cb != NULL || d->has_xfrc) && (m->plan & VT_EFFECT_APPLIED);
}

/* The layers (docs/design.md; scripts/check_layers.sh checks them on the compiled objects): a file
 * calls only files of lower layers; the executor reaches the stages only through the function
 * pointers the pipeline hands it. */

/* ---- layer 0: the machine (hw.c) ---- */
VT_HIDDEN void vt__hw_query(int *cores, long *l2, long *llc);

/* ---- layer 1: the model alone (model.c) ---- */
/* the body (scene index) whose coordinates hold q[k] (in_q) or v[k] / qdd[k] / tau[k] */
VT_HIDDEN int vt__body_of_coord(const vt_model *m, int k, int in_q);
VT_HIDDEN void vt__normalise_quaternions(const vt_model *m, double *q);
VT_HIDDEN int vt__check_quaternions(const vt_model *m, double *q, int *at, const char **joint, double *norm);
VT_HIDDEN void vt__pbody_frame(vt_pbody *P, const double p0[3], const double R0[9]);
VT_HIDDEN void vt__model_generic_kernels(vt_model *m);
VT_HIDDEN int vt__model_sparse_bodies(const vt_model *m);
VT_HIDDEN int vt__ws_declare(vt_model *m, size_t field, size_t count, size_t size);

/* ---- layer 2: the schedule (schedule.c) and the executor (exec.c) ---- */
VT_HIDDEN void vt__schedule_build(vt_model *m);
/* a stage over the pass-order bodies [b, e); the up form returns the largest singular body, or -1 */
typedef void (*vt_range_fn)(const vt_model *m, vt_data *d, int b, int e, const void *arg);
typedef int (*vt_range_up_fn)(const vt_model *m, vt_data *d, int b, int e, const void *arg);
/* a stage on one item: a body, a loop, an index into a list */
typedef void (*vt_item_fn)(const vt_model *m, vt_data *d, int i, const void *arg);
typedef void (*vt_exec_region_fn)(const vt_model *m, vt_data *d, void *arg);
typedef int (*vt_each_fn)(void *arg, int i);
/* bodies closed upwards (a member's parent is a member): member[k] != 0 for a member, list the
 * members in preorder, range_list[2 r], [2 r + 1] the part of list inside schedule range r */
typedef struct {
    const int *member, *list, *range_list;
} vt_body_subset;
/* whether a forward call on d runs as tasks: threads and a schedule of more than one task */
VT_HIDDEN int vt__exec_parallel(const vt_model *m, const vt_data *d);
/* fn once, on one thread of a parallel region of d->threads threads: the traversals below run in it */
VT_HIDDEN void vt__exec_region(const vt_model *m, vt_data *d, vt_exec_region_fn fn, void *arg);
VT_HIDDEN void vt__exec_down(const vt_model *m, vt_data *d, vt_range_fn fn, const void *arg);
/* pre (NULL: none) top-down and up bottom-up on each task's bodies; the largest singular body or -1 */
VT_HIDDEN int vt__exec_up(const vt_model *m, vt_data *d, vt_range_fn pre, const void *pre_arg, vt_range_up_fn up,
                          const void *up_arg);
VT_HIDDEN void vt__exec_up_subset(const vt_model *m, vt_data *d, const vt_body_subset *S, vt_item_fn fn,
                                  const void *arg);
VT_HIDDEN void vt__exec_for(const vt_model *m, vt_data *d, int count, int grain, vt_item_fn fn, const void *arg);
/* fn(arg, i) for i < count on `threads` threads, each call serial; the first i whose fn returned
 * non-zero, or count */
VT_HIDDEN int vt__exec_each(int count, int threads, vt_each_fn fn, void *arg);

/* ---- layer 3: modal bodies (modal.c), below the stages that dispatch to them ---- */
VT_HIDDEN vt_status vt__modal_compile(vt_model *m, const vt_builder *b, vt_error *err);
VT_HIDDEN void vt__modal_kin(const vt_model *m, vt_data *d, int k, int want_vel, int want_world, int want_grav);
VT_HIDDEN int vt__modal_back(const vt_model *m, vt_data *d, int k, int vel, int grav, int app);
VT_HIDDEN void vt__modal_fwd(const vt_model *m, vt_data *d, int k, int vel, int loops);
VT_HIDDEN void vt__flex_lock(const vt_model *m, vt_data *d);
VT_HIDDEN int vt__modal_mass_ok(const vt_model *m, const vt_data *d, int k);
VT_HIDDEN double vt__modal_pivot(const vt_model *m, const vt_data *d, int k);
VT_HIDDEN void vt__modal_zero_accel_terms(const vt_model *m, vt_data *d);
/* the loop stage on a body running the modal kernels (loops.c): w_dot_i (Eq. 42); g = L^-1 T^T h
 * (nt) for K (Eq. 52); h A_{i,i-1} (6 + the parent's modes) for Eqs. 51 and 37 */
VT_HIDDEN void vt__modal_wdot(const vt_model *m, const vt_data *d, int k, const double *wp, const double *wpm, int vel,
                              double *w, double *wm);
VT_HIDDEN int vt__modal_loop_g(const vt_model *m, const vt_data *d, int k, const double *h, double *g);
VT_HIDDEN void vt__modal_through(const vt_model *m, const vt_data *d, int k, const double *h, double *out);
VT_HIDDEN void vt__modal_energy(const vt_model *m, vt_data *d, int k, double *T, double *V);

/* ---- layer 4: the stages, over ranges of pass-order bodies ---- */
/* forces.c: step 0, (tau, q, v) => tau_eff; applied loads, (Ew) => fext */
VT_HIDDEN void vt__joint_forces(const vt_model *m, vt_data *d);
VT_HIDDEN void vt__spring_forces(const vt_model *m, vt_data *d);
VT_HIDDEN void vt__applied_loads(const vt_model *m, vt_data *d);
VT_HIDDEN void vt__persistent_loads(const vt_model *m, vt_data *d);
VT_HIDDEN void vt__body_loads(const vt_model *m, vt_data *d);
/* kinematics.c: step 1; want_world: VT_WORLD_* (world poses, and E and b_i of the sparse joints) */
enum { VT_WORLD_NONE = 0, VT_WORLD_ALL = 1, VT_WORLD_PATHS = 2 /* on the loops' paths only */ };
/* the world poses the dynamics' step 1 makes: every body's for the applied loads and the host's forces
 * (which turn world forces into body axes), the loop paths' alone for the loop stage */
static inline int vt__world_wanted(const vt_model *m, int loops, int host) {
    return m->napplied > 0 || host ? VT_WORLD_ALL : loops ? VT_WORLD_PATHS : VT_WORLD_NONE;
}
VT_HIDDEN void vt__kin_range(const vt_model *m, vt_data *d, int b, int e, int want_vel, int want_world, int want_grav);
VT_HIDDEN void vt__kinematics_pass(const vt_model *m, vt_data *d, int want_vel, int want_world, int want_grav);
/* articulated.c: step 2 (the largest singular body of the range, or -1) and step 8 */
VT_HIDDEN int vt__back_range(const vt_model *m, vt_data *d, int b, int e);
VT_HIDDEN void vt__fwd_range(const vt_model *m, vt_data *d, int b, int e);
/* loops.c: steps 3-7 */
VT_HIDDEN vt_status vt__loops_compile(vt_model *m, const vt_builder *b, vt_error *err);
VT_HIDDEN vt_status vt__loop_ends(const vt_model *m, vt_data *d, vt_error *err);
/* one body of steps 4-5 (a_i, H, G, H A to the parent; sum_k: its shares of K and d too) */
VT_HIDDEN void vt__loop_h_body(const vt_model *m, vt_data *d, int k, int sum_k);
VT_HIDDEN void vt__loop_k_chunk(const vt_model *m, vt_data *d, int c);
VT_HIDDEN void vt__loop_k_reduce(const vt_model *m, vt_data *d);
VT_HIDDEN vt_status vt__loop_solve(const vt_model *m, vt_data *d, vt_error *err);
/* one body of step 7: f^Gamma* = H^T lambda */
VT_HIDDEN void vt__loop_f_body(const vt_model *m, vt_data *d, int k);
VT_HIDDEN void vt__loop_rates_at(const vt_model *m, vt_data *d, double *phi, double *phidot);
VT_HIDDEN void vt__loop_body_forces(const vt_model *m, const vt_data *d, const double *lambda, double *f);

/* ---- layer 5: the pipeline (forward.c), the dense method (reference.c), the hosts' queries
 * (quantities.c) ---- */
/* vt_loop_rates with world poses up the loops' paths only (the projection's iterations) */
VT_HIDDEN void vt__loop_rates_paths(const vt_model *m, vt_data *d, double *phi, double *phidot);
/* after a step 2 that ran at d->q: its factors are at hand for H^-1 y (dynamics.c) */
static inline void vt__factors_at_q(const vt_model *m, vt_data *d, int ok) {
    if (!d->want_fact) return;
    d->fact_ok = ok;
    if (ok) memcpy(d->qfact, d->q, sizeof(double) * (size_t)m->nq);
}
VT_HIDDEN vt_status vt__forward_impl(const vt_model *m, vt_data *d, int allow_parallel, vt_error *err);
/* dynamics.c: x = -M^-1 C^T K^+ e (nv) for constraint errors e (rows): one mass-weighted
 * least-squares correction onto the manifold, through the loop stage (K's rank and minimum-norm
 * solve), O(n + rows^3), where vt_kinematics has just run at d->q (vt_loop_rates: its step 1 is not
 * repeated) */
VT_HIDDEN vt_status vt__constraint_correction_posed(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err);
/* dynamics.c: the same with the last correction's operator (a chord step; see there), where the
 * data's passes have not run since it */
VT_HIDDEN vt_status vt__constraint_correction_again(const vt_model *m, vt_data *d, const double *e, double *x, vt_error *err);
/* dynamics.c: the same with the last vt_forward's operator, where the data's passes have not run
 * since that call and the model has no modal bodies (an integrator's projection after its step) */
VT_HIDDEN vt_status vt__constraint_correction_after_forward(const vt_model *m, vt_data *d, const double *e, double *x,
                                                            vt_error *err);
/* dynamics.c: (H + A) x = y, A = diag(arm) on the joint coordinates (pass order) and g1 Dee + g2 Kee
 * on the modal ones (springs on): the articulated passes with A as armature, O(n), no allocation.
 * arm may not be NULL; free joints take no armature (no springs act on them). */
VT_HIDDEN vt_status vt__shifted_solve(const vt_model *m, vt_data *d, const double *arm, double g1, double g2,
                                      const double *y, double *x);
VT_HIDDEN vt_status vt__mass_and_constraint_jacobian(const vt_model *m, const vt_data *d, double *H, double *J,
                                                     vt_error *err);

#endif
