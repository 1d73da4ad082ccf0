/* vtdyn: an O(n) forward-dynamics engine for multibody trees, after the velocity-transformation
 * formulation of the seed paper. The mechanical model (frames, units, layouts, effects) is docs/model.md
 * and the guide for host simulators docs/api.md, installed in share/doc/vtdyn.
 *
 * The shape of the API (MuJoCo/Pinocchio style):
 *   vt_builder  a system being described (bodies, joints, effects), validated as it is filled;
 *   vt_model    compiled once from a builder; read-only afterwards, shareable between threads;
 *   vt_data     one instance's state (q, v, tau) and workspace; any number per model.
 * No call keeps global state; calls on distinct datas may run concurrently. Dynamics calls do not
 * allocate. Every call that can fail returns a vt_status and fills a vt_error when one is given;
 * the library never prints and never exits.
 *
 * Layout of the state (model.md): bodies in the order they were added (the scene's order); per
 * body its joint's coordinates, then (modal bodies) its modal ones. vt_model_layout() tells where
 * each body's coordinates sit in q and in v.
 */
#ifndef VTDYN_VTDYN_H
#define VTDYN_VTDYN_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(VTDYN_BUILDING) && defined(__GNUC__)
#define VT_API __attribute__((visibility("default")))
#else
#define VT_API
#endif

#define VTDYN_VERSION_MAJOR 0
#define VTDYN_VERSION_MINOR 1
#define VTDYN_VERSION_PATCH 0

/* ---- status and errors -------------------------------------------------------------------- */
typedef enum {
    VT_OK = 0,
    VT_E_INPUT = 1,       /* bad description or scene: the message names the place */
    VT_E_SINGULAR = 2,    /* the system is ill-posed at this state: the message names the joint */
    VT_E_NUMERIC = 3,     /* a result was not finite */
    VT_E_UNSUPPORTED = 4, /* a feature this build does not implement */
    VT_E_NOMEM = 5,
    VT_E_IO = 6
} vt_status;

typedef struct {
    vt_status code;
    char msg[1024];
} vt_error;

/* "major.minor.patch" of the library actually linked */
VT_API const char *vt_version(void);
/* How the linked library was built, as space-separated key=value words: "modal=on native=off
 * sanitize=off openmp=201511 compiler=gcc-12.2.0" (static storage; never freed) */
VT_API const char *vt_build_options(void);

/* ---- description ------------------------------------------------------------------------ */
typedef enum {
    VT_JOINT_FIXED = 0,
    VT_JOINT_REVOLUTE,
    VT_JOINT_PRISMATIC,
    VT_JOINT_CYLINDRICAL,
    VT_JOINT_UNIVERSAL,
    VT_JOINT_PLANAR,
    VT_JOINT_COMPOUND,
    VT_JOINT_SPHERICAL,
    VT_JOINT_FREE,
    VT_JOINT_NTYPES
} vt_joint_type;

typedef enum { VT_PRIM_ROTATION = 0, VT_PRIM_TRANSLATION = 1 } vt_prim_kind;

/* Effects (model.md "Effects"), as bits. */
enum {
    VT_EFFECT_GRAVITY = 1 << 0,
    VT_EFFECT_VELOCITY = 1 << 1,
    VT_EFFECT_FLEX = 1 << 2,
    VT_EFFECT_SPRINGS = 1 << 3,
    VT_EFFECT_LOOPS = 1 << 4,
    VT_EFFECT_APPLIED = 1 << 5,
    VT_EFFECT_ALL = (1 << 6) - 1
};
/* "gravity", "velocity", ... ; NULL for an unknown bit */
VT_API const char *vt_effect_name(int effect_bit);
/* the bit of a name, or 0 */
VT_API int vt_effect_from_name(const char *name);
VT_API const char *vt_joint_type_name(vt_joint_type t);
/* the type of a model.md name ("revolute", ...), or -1 */
VT_API int vt_joint_type_from_name(const char *name);
/* coordinates and velocity coordinates of a joint type (compound: pass its primitive count) */
VT_API int vt_joint_type_nq(vt_joint_type t, int nprim);
VT_API int vt_joint_type_nv(vt_joint_type t, int nprim);

/* One body and the joint to its parent. vt_body_desc_init() fills the defaults of the scene format
 * (z axes, zero state); set what differs. q stays all zero whatever the joint type: for a spherical
 * or free joint vt_builder_add_body reads an all-zero quaternion as the identity. */
typedef struct {
    const char *name;        /* unique, non-empty, not "world" */
    const char *joint_name;  /* NULL: the body's name */
    double mass;             /* >= 0 */
    double com[3];           /* centre of mass in body axes */
    double inertia[6];       /* [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about the centre of mass */
    vt_joint_type joint;
    const char *parent;      /* a body added before or after, or NULL / "world" */
    double origin_xyz[3], origin_rpy[3];
    double axis[3];          /* revolute, prismatic, cylindrical; universal: axis1 */
    double axis2[3];         /* universal */
    int nprim;               /* compound: 1..6 primitives, each axis in the frame left by the previous */
    vt_prim_kind prim_kind[6];
    double prim_axis[6][3];
    double q[7];             /* initial coordinates (free: x, y, z, qw, qx, qy, qz) */
    double v[6];             /* initial velocity coordinates */
    double spring_k[6], spring_d[6], spring_qref[6]; /* per coordinate; scalar-coordinate joints */
    double tau[6];           /* constant applied generalized force per velocity coordinate */
    double force[3], torque[3]; /* constant applied force (at the centre of mass), torque; world axes */
} vt_body_desc;

typedef struct vt_builder vt_builder;
typedef struct vt_model vt_model;
typedef struct vt_data vt_data;

VT_API void vt_body_desc_init(vt_body_desc *d);
VT_API vt_builder *vt_builder_create(void);
VT_API void vt_builder_free(vt_builder *b);
/* Validates the description (field by field; the message names the body and the field) and
 * appends it. Returns the body's index in scene order, or -1 (also for a NULL builder or
 * description). */
VT_API int vt_builder_add_body(vt_builder *b, const vt_body_desc *d, vt_error *err);
VT_API void vt_builder_set_name(vt_builder *b, const char *name);
VT_API void vt_builder_set_gravity(vt_builder *b, const double g[3]);
/* switch effects on or off (default: all on) */
VT_API void vt_builder_set_effect(vt_builder *b, int effect_bits, int on);
VT_API int vt_builder_effects(const vt_builder *b);
/* The parallel schedule's grain: a subtree of at least this many bodies becomes a task of its own
 * (0, the default: the largest of n / (k threads), k = 1..4, that splits the tree within 2% of
 * evenly over the default threads, else a floor from the L2 cache size hwloc reports). Results do
 * not depend on it. */
VT_API void vt_builder_set_grain(vt_builder *b, int grain);
/* Cut joints (model.md "Cut joints"): a loop closing frame a on body_a (or "world") to frame b on
 * body_b. type: "ball", "hinge", "weld", "distance" (length > 0 for distance). Returns its index. */
VT_API int vt_builder_add_loop(vt_builder *b, const char *name, const char *type, const char *body_a,
                               const double xyz_a[3], const double rpy_a[3], const char *body_b,
                               const double xyz_b[3], const double rpy_b[3], double length, vt_error *err);
/* A nonrigid (modal) body (model.md "Nonrigid (modal) body"): m modal coordinates with the
 * invariants Pt, Pr (3 x m), Mee, Kee, Dee (m x m), all row-major in body axes; Mee NULL: identity,
 * Dee NULL: zero; eta, etad (initial modal coordinates and rates) NULL: zero. Mee must be symmetric
 * positive definite, Kee and Dee symmetric positive semi-definite. body: its index. */
VT_API vt_status vt_builder_set_flex(vt_builder *b, int body, int m, const double *Pt, const double *Pr,
                                     const double *Mee, const double *Kee, const double *Dee, const double *eta,
                                     const double *etad, vt_error *err);
/* An attachment node for body's joint on its modal parent: Phi, Psi (3 x m, m = the parent's modes,
 * row-major, parent axes): the joint frame moves by Phi eta and turns by exp([Psi eta]x). */
VT_API vt_status vt_builder_set_node(vt_builder *b, int body, int m, const double *Phi, const double *Psi,
                                     vt_error *err);
/* The rank tolerance of K: singular values above tol times the largest count (default 1e-10). */
VT_API void vt_builder_set_rank_tol(vt_builder *b, double tol);
VT_API int vt_builder_nbodies(const vt_builder *b);
/* Named scene parameters, for ensembles that vary a model (docs/sweep.md): "gravity[k]",
 * "BODY.mass", "BODY.com[k]", "BODY.inertia[k]" ([Ixx, Iyy, Izz, Ixy, Ixz, Iyz]),
 * "JOINT.spring_k[k]", "JOINT.spring_d[k]", "JOINT.spring_qref[k]" ([k] may be left off for a joint
 * of one coordinate). Set validates the body as vt_builder_add_body does and keeps the old value on
 * a refusal; the message names the parameter. A model compiled before is not changed. */
VT_API vt_status vt_builder_set_param(vt_builder *b, const char *name, double value, vt_error *err);
VT_API vt_status vt_builder_get_param(const vt_builder *b, const char *name, double *value, vt_error *err);

/* Resolves parents (cycles and unknown parents are errors naming the bodies), numbers the bodies
 * by paths (the seed's Fig. 2), splits the tree into branches and plans the kernels. */
VT_API vt_model *vt_compile(const vt_builder *b, vt_error *err);
VT_API void vt_model_free(vt_model *m);

/* ---- the compiled model (read-only) ----------------------------------------------------- */
typedef struct {
    const char *body, *joint;
    vt_joint_type type;
    int parent;              /* scene index of the parent body, -1 for the world */
    int nq, nv, nm;
    int q_offset, v_offset;
} vt_layout;

VT_API int vt_model_nbodies(const vt_model *m);
VT_API int vt_model_nq(const vt_model *m);
VT_API int vt_model_nv(const vt_model *m);
/* the effects that are on and present (what the plan computes) */
VT_API int vt_model_effects(const vt_model *m);
VT_API const char *vt_model_name(const vt_model *m);
VT_API void vt_model_layout(const vt_model *m, int body, vt_layout *out);
/* index of a body by name, or -1 (also for a NULL model or name). A URDF's root link on a fixed base
 * is the world itself, not a body: -1; on a floating base it is body 0, moved by joint "root_joint". */
VT_API int vt_model_body_index(const vt_model *m, const char *name);
/* Body and joint queries; body and joint indices are the same (body i's joint connects it to its
 * parent). A bad index or a NULL model: NULL names, parent -2, -1 from the inertia query (outputs
 * zeroed). No allocation; safe from any thread. */
VT_API const char *vt_model_body_name(const vt_model *m, int body);
/* the parent's scene index, -1 for the world */
VT_API int vt_model_body_parent(const vt_model *m, int body);
/* mass (kg), centre of mass (m, body frame) and inertia about the centre of mass, body axes,
 * [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (kg m^2, tensor entries), as the scene gave them; any output may be
 * NULL. A modal body's are its undeformed rigid part's. 0, or -1 for a bad index. */
VT_API int vt_model_body_inertia(const vt_model *m, int body, double *mass, double com[3], double inertia[6]);
/* index of the joint (= its body) by joint name, or -1 */
VT_API int vt_model_joint_index(const vt_model *m, const char *name);
VT_API const char *vt_model_joint_name(const vt_model *m, int joint);

/* The topology analysis (seed Fig. 2). Branches are maximal unbranched paths. */
typedef struct {
    int nroots;              /* bodies attached to the world */
    int nbranches;
    int depth;               /* longest root-to-leaf path, in bodies */
    int nleaves;
    int max_children;
} vt_topology_summary;
VT_API void vt_model_topology(const vt_model *m, vt_topology_summary *out);
/* branch k: its first body (scene index), its length, and its subtree's size in bodies */
VT_API void vt_model_branch(const vt_model *m, int k, int *first_body, int *length, int *subtree_size);
/* the seed's number (1-based path numbering) of a body given by scene index */
VT_API int vt_model_seed_number(const vt_model *m, int body);
/* bodies on fixed joints that step 2 (the backward pass) skips in a rigid model: welded, to the world
 * or to a welded body (they never move); merged, fixed leaves and fixed subtrees whose mass the
 * compiled model carries in their parent's. Both still get poses, velocities and accelerations.
 * Calls with body loads (applied forces, a host's callback or forces) run every body instead. */
VT_API void vt_model_fixed_bodies(const vt_model *m, int *welded, int *merged);
/* revolute joints about a coordinate axis of their body that run the sparse kernels (the structural
 * zeros of the rotation left out): plain, with no origin rotation; turned, whose origin rotation is
 * a signed permutation (quarter turns), taken as exact where it is within 1e-11 of one (URDF files
 * write pi / 2 as 1.57079632679). A run of revolute joints takes them only where at least 3/4 of its
 * bodies qualify. */
VT_API void vt_model_sparse_joints(const vt_model *m, int *plain, int *turned);

/* ---- one instance ------------------------------------------------------------------------ */
/* NULL for a NULL model or when out of memory. The accessors below that take a body or loop index
 * answer NULL (pointers), zeros (filled arrays), NaN (numbers) or an empty layout with parent -2 for
 * an index the model does not have, and never read out of bounds. */
VT_API vt_data *vt_data_create(const vt_model *m);
VT_API void vt_data_free(vt_data *d);
/* the state in the layout order: q (nq), v (nv), tau (nv, applied generalized forces). Writable. */
VT_API double *vt_data_q(vt_data *d);
VT_API double *vt_data_v(vt_data *d);
VT_API double *vt_data_tau(vt_data *d);
/* Threads for this data's passes: 1 runs serially; the default is the model's
 * (vt_model_default_threads: the cores hwloc reports, or OMP_NUM_THREADS where it is set). Results
 * are bit for bit the same for every count. Advice for hosts:
 *  - A data called from inside the host's own OpenMP parallel region runs serially: it never opens
 *    a nested team. A host that runs many datas on its own threads (POSIX threads, a pool) must call
 *    vt_data_set_threads(d, 1) on each, or every data opens a team as wide as the machine.
 *  - Branch-parallel passes pay off on trees of hundreds of bodies and more; a robot of 10 to 50
 *    bodies is fastest serially. vt_forward_batch runs many datas in parallel, each serially.
 *  - libgomp's idle threads spin before they sleep: a host that does its own work between vtdyn calls
 *    sets OMP_WAIT_POLICY=passive (or GOMP_SPINCOUNT) so they do not steal its cores.
 *  - Placement: vt_bind_threads pins vtdyn's OpenMP threads, for programs that own the machine; a
 *    host with its own placement sets OMP_PLACES / OMP_PROC_BIND instead and does not call it. */
VT_API void vt_data_set_threads(vt_data *d, int threads);
VT_API int vt_data_threads(const vt_data *d);
/* Stage timing for benchmarks: when on, vt_forward adds to ns[0] the passes (steps 1, 2, 8), ns[1]
 * steps 3-5 (w_dot, H, K), ns[2] step 6 (solve), ns[3] step 7; vt_data_profile reads and clears. */
VT_API void vt_data_set_profile(vt_data *d, int on);
VT_API void vt_data_profile(vt_data *d, double ns[4]);
/* Pins the program's OpenMP threads to cores, compactly, with hwloc (thread k on the k-th core the
 * process may run on), when threads >= those cores; with fewer it pins nothing, so that processes
 * run side by side spread over the cores. For programs that own their process (the CLI,
 * benchmarks); returns 1 when threads were pinned. */
VT_API int vt_bind_threads(int threads);
/* the model's default thread count: vt_default_threads when it was compiled */
VT_API int vt_model_default_threads(const vt_model *m);
/* the thread count a new model takes as its default: the cores hwloc reports that the process may
 * run on (its CPU binding: taskset -c, mpirun --bind-to, a cpuset; 1 when hwloc cannot tell), or
 * the OpenMP default (omp_get_max_threads) where OMP_NUM_THREADS is set */
VT_API int vt_default_threads(void);
/* tasks in the compiled parallel schedule (1: the passes cannot run branch-parallel) */
VT_API int vt_model_tasks(const vt_model *m);
/* reset q, v and tau to the description's initial state */
VT_API void vt_data_reset(const vt_model *m, vt_data *d);

/* Forward dynamics at the data's state: (q, v, tau) => (qdd, body_acc).
 * The O(n) passes of the seed (steps 1, 2 and 8). No allocation. */
VT_API vt_status vt_forward(const vt_model *m, vt_data *d, vt_error *err);
/* Forward dynamics for many instances of one model at once (ensembles, RL, MPC), parallel across
 * instances with `threads` threads (0: the model's default); each data is computed serially, so
 * every result equals a single vt_forward. status[i] (may be NULL) receives each call's status;
 * returns the first failure in index order, or VT_OK. */
VT_API vt_status vt_forward_batch(const vt_model *m, vt_data *const *datas, int count, int threads,
                                  vt_status *status, vt_error *err);
/* User forces: a callback that vt_forward calls at every evaluation, after the positions and
 * velocities are known (vt_data_body_pose / vt_data_body_vel / vt_data_q / vt_data_v may be read
 * inside) and before the dynamics, so a host can add contact, aerodynamics or control. Inside it,
 * vt_data_add_body_force adds a force at the body's centre of mass and a torque (world axes) and
 * vt_data_add_joint_force adds a generalized force to velocity coordinate k (outside a callback it
 * adds to vt_data_tau, which persists). They count as the `applied` effect. NULL removes the callback. Never runs branch-parallel (it may touch any body). */
typedef void (*vt_force_callback)(const vt_model *m, vt_data *d, void *user);
/* The time of the evaluation in progress: an integrator sets it before each right-hand side (the
 * stage's time); a host calling vt_forward itself sets it with vt_data_set_time (default 0). A
 * callback reads it for time-dependent forces. */
VT_API double vt_data_time(const vt_data *d);
VT_API void vt_data_set_time(vt_data *d, double t);
VT_API void vt_data_set_force_callback(vt_data *d, vt_force_callback cb, void *user);
VT_API void vt_data_add_body_force(vt_data *d, int body, const double force[3], const double torque[3]);
VT_API void vt_data_add_joint_force(vt_data *d, int k, double tau);
/* Persistent body loads, like MuJoCo's xfrc_applied: a force at the body's centre of mass and a
 * torque, world axes (N, N m), applied at every evaluation until changed or cleared. They count as
 * the `applied` effect (off: ignored). vt_data_add_body_force called outside a callback adds to them.
 * A data with persistent loads or a callback runs its passes serially. NULL force or torque: zero.
 * A bad body index or a NULL data: nothing is changed. No allocation. */
VT_API void vt_data_set_body_wrench(vt_data *d, int body, const double force[3], const double torque[3]);
VT_API void vt_data_clear_body_wrenches(vt_data *d);
/* the persistent load of a body, [force; torque] world axes (zeros for a bad index) */
VT_API void vt_data_body_wrench(const vt_data *d, int body, double wrench[6]);
/* a force (world axes, N) at a point (world coordinates, m) of a body: inside a callback it is added
 * to this evaluation's loads, outside to the persistent loads, as the equivalent force at the
 * centre of mass and torque at the pose of the data's q (outside a callback it runs the kinematics
 * pass for that pose). VT_E_INPUT for a bad body, NULL data or NULL point or force. */
VT_API vt_status vt_data_add_force_at(vt_data *d, int body, const double point[3], const double force[3], vt_error *err);
/* Baumgarte stabilisation of the loops for integration: phi_ddot + 2 alpha phi_dot + beta^2 phi = 0
 * instead of phi_ddot = 0 (0, 0: exact accelerations, the default, what accel reports). */
VT_API void vt_data_set_baumgarte(vt_data *d, double alpha, double beta);

/* ---- simulation (integrate.c) --------------------------------------------------------------- */
typedef enum { VT_INT_EULER = 0, VT_INT_RK4, VT_INT_DOPRI5, VT_INT_BDF, VT_INT_SYMPLECTIC } vt_integrator;
/* "euler" (semi-implicit, in velocities: v_{n+1} = v_n + h a(q_n, v_n), q_{n+1} = q_n (+) h v_{n+1}),
 * "symplectic-euler" (semi-implicit Euler in the momenta p = M(q) v, which stays symplectic when the
 * mass matrix depends on q: p_{n+1} = p_n + h p_dot(q_n, v*), v* = M(q_n)^-1 p_{n+1} by fixed-point
 * iteration (Anderson-accelerated), q_{n+1} = q_n (+) h v*; spherical and free joints in canonical
 * coordinates of a chart about q_n; rigid trees without loops; 10-30 passes per step),
 * "rk4" (fixed step), "dopri5" (adaptive Dormand-Prince 5(4), ARKODE), "implicit" or "bdf"
 * (variable-order BDF, CVODE, with the Newton solver of vt_sim_options.linear_solver); -1 if unknown */
VT_API int vt_integrator_from_name(const char *name);
/* the name of a method ("implicit" for VT_INT_BDF); "" if unknown */
VT_API const char *vt_integrator_name(vt_integrator method);
typedef struct {
    vt_integrator method;
    double dt;          /* the step (euler, rk4) or the first step (adaptive) */
    double rtol, atol;  /* adaptive methods */
    int stabilization;  /* 0 none, 1 Baumgarte, 2 projection onto phi = 0 and J v = 0 after each step
                           (fixed-step methods) or each output time (adaptive ones): vt_project_state,
                           O(n) per Gauss-Newton iteration */
    double alpha, beta;
    /* BDF's Newton solves: VT_LS_AUTO (0, the default) picks dense up to VT_LS_DENSE_MAX unknowns
     * (nq + nv), GMRES above; VT_LS_DENSE: a dense Jacobian by differences (nq + nv evaluations)
     * and its LU; VT_LS_GMRES: matrix-free GMRES, J w by one directional difference of the
     * right-hand side, preconditioned by (M + gamma D + gamma^2 K)^-1 (springs and modal stiffness
     * and damping as armature in the articulated passes, O(n)) */
    int linear_solver;
    /* adaptive methods: the largest step they may take (0, the default: no bound). A bound makes
     * their costs per step comparable across models and keeps the output of a slow system from
     * being interpolated over steps of seconds. */
    double max_step;
} vt_sim_options;
enum { VT_LS_AUTO = 0, VT_LS_DENSE = 1, VT_LS_GMRES = 2, VT_LS_DENSE_MAX = 40 };
/* "auto", "dense", "gmres" => VT_LS_*; -1 if unknown */
VT_API int vt_linear_solver_from_name(const char *name);
typedef struct vt_sim vt_sim;
/* The defaults: rk4, dt 1e-3, rtol 1e-8, atol 1e-10, no stabilisation (alpha = beta = 10 for when
 * Baumgarte is chosen). Start from these and set what differs. */
VT_API void vt_sim_options_init(vt_sim_options *o);
/* Integrates the data's state (q, v) from t = 0; the data keeps the state at the last time reached.
 * q_dot = G(q) v (vt_qdot), v_dot from vt_forward; quaternions are renormalised after each step.
 * Bad options (dt <= 0 for fixed steps, rtol outside (0, 1), atol <= 0) are refused here, named. */
VT_API vt_sim *vt_sim_create(const vt_model *m, vt_data *d, const vt_sim_options *o, vt_error *err);
/* Advance to time t; an error (with the time and the reason) when a step fails or the state
 * diverges. Both this and vt_sim_step start from whatever q and v the data holds when called: a host
 * may change q, v, tau or the callback's loads between calls (a teleport, a reset, an impulse). A
 * changed q or v restarts an adaptive method's history (step size, BDF order) at the current time;
 * vt_sim_restarts counts such restarts. Fixed-step methods keep their step grid from t0. */
VT_API vt_status vt_sim_advance(vt_sim *s, double t, vt_error *err);
/* One step: fixed-step methods to the next point of their grid (t0 + k dt), adaptive ones one
 * internal step of their own choosing. */
VT_API vt_status vt_sim_step(vt_sim *s, vt_error *err);
/* Sets the current time (the fixed-step grid starts again there) and restarts an adaptive method. */
VT_API vt_status vt_sim_set_time(vt_sim *s, double t, vt_error *err);
VT_API long vt_sim_restarts(const vt_sim *s);
/* Checkpoints: vt_sim_save writes the integrator's whole state (time, step grid, work, counts, the
 * state vector as it integrates it) into buf, vt_sim_state_size(s) doubles; vt_sim_load puts it back
 * into a sim made with the same model and options, and the data's q and v with it. Fixed-step
 * methods then continue bit for bit as the run that saved it; adaptive ones restart at the saved
 * time with the saved last step size (their history is not saved). Written with 17 significant
 * digits, the numbers round-trip exactly (vtdyn simulate --checkpoint). No allocation. */
VT_API int vt_sim_state_size(const vt_sim *s);
VT_API vt_status vt_sim_save(const vt_sim *s, double *buf);
VT_API vt_status vt_sim_load(vt_sim *s, const double *buf, vt_error *err);
VT_API double vt_sim_time(const vt_sim *s);
VT_API long vt_sim_steps(const vt_sim *s);
VT_API long vt_sim_evaluations(const vt_sim *s);
/* BDF's solver counts so far (0 for other methods): Newton iterations, Newton convergence failures,
 * linear (GMRES) iterations, and the linear solver in use (VT_LS_DENSE or VT_LS_GMRES) */
VT_API void vt_sim_newton_stats(const vt_sim *s, long *newton_iters, long *newton_fails, long *linear_iters, int *solver);
/* Projection's corrections after the steps of fixed-step methods so far (0 without it): full ones
 * (steps 1-8 at the current q, about a forward call each) and chord steps (steps 6-8 with an earlier
 * q's operator: the last stage's or a small correction's). Counted from vt_sim_create; a loaded
 * checkpoint does not carry them. */
VT_API void vt_sim_projection_stats(const vt_sim *s, long *full, long *chord);
/* work done so far by applied forces (the scene's tau and body loads, and the forces a callback adds)
 * minus the energy the dampers took: total energy - initial energy - work stays 0 for an exact
 * integration (the energy balance) */
VT_API double vt_sim_work(const vt_sim *s);
VT_API void vt_sim_free(vt_sim *s);
/* Projects the data's state onto the cut joints' constraint manifold: q by Gauss-Newton on phi(q) = 0
 * (at most 20 iterations, to |phi| <= max(1e-12, 64 eps R), R the largest world coordinate on the loops'
 * paths: rounding's floor, or until an iteration no longer decreases it), then v onto
 * phi_dot = C v = 0, each correction the
 * mass-weighted least-squares one, -H^-1 C^T K^+ e with K = C H^-1 C^T (its rank and minimum-norm
 * solve as in vt_forward). dense 0: through the loop stage, O(n) per iteration, no allocation (what
 * stabilization 2 runs); 1: the dense O(nv^3) reference (allocates). dq, dv (may be NULL): the
 * largest corrections. Nothing to do without loops. */
VT_API vt_status vt_project_state(const vt_model *m, vt_data *d, int dense, double *dq, double *dv, vt_error *err);
/* with projection: the largest corrections made to q and v when the initial state was projected */
VT_API void vt_sim_initial_correction(const vt_sim *s, double *dq, double *dv);
/* The times `vtdyn simulate` writes rows at, and a sweep's simulations stop at: every *every steps
 * of dt for fixed-step methods (output_dt > 0: *every becomes the whole number of steps nearest it,
 * 1 to 1e9), every output_dt (else *every dt) seconds for adaptive ones; *h_out gets the spacing.
 * Returns the rows after the first, ceil(t_end / h_out - 1e-9): row k at k h_out, the last at t_end. */
VT_API double vt_sim_output_grid(const vt_sim_options *o, double t_end, double output_dt, int *every, double *h_out);
/* the scene's `simulate` section (scene.md), defaults where absent: rk4, dt 1e-3, t_end 1,
 * rtol 1e-8, atol 1e-10, no stabilization, every step written. Returns 1 when the scene has one. */
VT_API int vt_builder_sim_options(const vt_builder *b, vt_sim_options *o, double *t_end, int *output_every);

/* after vt_forward: relative accelerations v'_dot (nv, layout order) */
VT_API const double *vt_data_qdd(const vt_data *d);
/* after vt_forward: d/dt v_i of body `body` (scene index): 6 numbers, [v_dot; w_dot] in body axes;
 * 6 + m for a modal body ([v_dot; w_dot; eta_ddot], assembled in the data: valid until the next call
 * of this function on the same data) */
VT_API const double *vt_data_body_acc(const vt_data *d, int body);
/* Cut joints: count, constraint rows; after vt_forward: the multipliers (rows, loop by loop, in
 * model.md's row order), the rank found for K, phi at the state, and loop l's reaction: the wrench
 * [force; torque] the constraint applies to body B at the origin of frame b, world axes. */
VT_API int vt_model_nloops(const vt_model *m);
VT_API int vt_model_loop_rows(const vt_model *m);
/* loop l: its name ("" when none), type ("ball", ...), rows, and its end bodies (scene index, -1 world) */
VT_API void vt_model_loop(const vt_model *m, int l, const char **name, const char **type, int *rows, int *body_a,
                          int *body_b);
VT_API const double *vt_data_loop_lambda(const vt_data *d);
VT_API const double *vt_data_loop_phi(const vt_data *d);
VT_API int vt_data_loop_rank(const vt_data *d);
/* after vt_forward: the condition estimate of K (over its retained eigenvalues when rank-deficient) */
VT_API double vt_data_loop_condition(const vt_data *d);
/* after vt_forward: how K lambda = d was solved: "cholesky" (full rank with a wide margin: by a
 * rigorous bound on ||K^-1|| from the factor, or else by the condition estimate),
 * "cholesky, certified by a bound" (an estimate near the rank tolerance, but a rigorous bound on
 * ||K^-1|| from the factor shows full rank), "cholesky, certified" (the bound could not tell;
 * K - tol ||K||_1 I factored too, so full rank for certain), "pivoted cholesky, certified rank"
 * (rank-deficient for certain: the rank from a pivoted factor whose dropped and kept pivots prove it,
 * minimum-norm lambda by QR), "eigen" (rank-deficient or too near the tolerance where that proof
 * fails: minimum-norm lambda from the eigenvalues), or "" without loops */
VT_API const char *vt_data_loop_solver(const vt_data *d);
VT_API void vt_data_loop_wrench(const vt_data *d, int loop, double wrench[6]);
/* The same for other multipliers (all rows, e.g. the dense reference's), at the geometry of the
 * last vt_forward on this data. */
VT_API void vt_data_loop_wrench_of(const vt_data *d, int loop, const double *lambda, double wrench[6]);
/* phi and phi_dot = C^Gamma v of every loop row at the data's (q, v) (either may be NULL) */
VT_API void vt_loop_rates(const vt_model *m, vt_data *d, double *phi, double *phidot);
/* Conditioning diagnostics after vt_forward: the smallest pivot of any M'_i (Eq. 36; its scene
 * body in *body) and, per body, the smallest pivot of its own M'_i (nan for 0-DOF joints). */
VT_API double vt_data_min_pivot(const vt_data *d, int *body);
VT_API double vt_data_body_pivot(const vt_data *d, int body);
/* the extremes of child mass / parent mass over the joints between two bodies (1, 1 if none) */
VT_API void vt_model_mass_ratios(const vt_model *m, double *min_ratio, double *max_ratio);
/* after vt_forward (or vt_kinematics): body velocity v_i, body coordinates */
VT_API const double *vt_data_body_vel(const vt_data *d, int body);

/* Positions: world pose of every body frame at the data's q (rotation E row-major: body to world).
 * vt_data_body_pose reads what the last vt_kinematics (or a forward call on a scene with loops,
 * applied loads or a callback) left: after vt_sim_advance, call vt_kinematics first. */
VT_API void vt_kinematics(const vt_model *m, vt_data *d);
VT_API void vt_data_body_pose(const vt_data *d, int body, double r[3], double E[9]);
/* World poses of every body frame as arrays in scene order, at the data's current q and v: each call
 * runs the kinematics pass first (O(n), no allocation; not inside a callback, where the poses are
 * current anyway), so they are never stale. xpos: nbodies x 3 (m), xquat: nbodies x 4 unit
 * quaternions [w, x, y, z] with w >= 0, xmat: nbodies x 9 (row-major, body to world). Valid until
 * the next call on this data that changes q; NULL for a NULL data. */
VT_API const double *vt_data_xpos(vt_data *d);
VT_API const double *vt_data_xquat(vt_data *d);
VT_API const double *vt_data_xmat(vt_data *d);
/* A body's velocity in world axes at the data's (q, v): [linear velocity of the body frame's origin;
 * angular velocity] (m/s, rad/s); runs the kinematics pass. Its acceleration in world axes after a
 * forward call: [d/dt of that linear velocity; angular acceleration], from vt_data_body_acc and the
 * velocities of that call. Zeros for a bad index or NULL data. */
VT_API void vt_data_body_vel_world(vt_data *d, int body, double vel[6]);
VT_API void vt_data_body_acc_world(const vt_data *d, int body, double acc[6]);
/* Centre of mass of the whole system (world, m) and its velocity (m/s); momentum [linear (kg m/s);
 * angular about the world origin (kg m^2/s)], world axes. O(n); run the kinematics pass. Modal
 * bodies count with their undeformed rigid part. Outputs may be NULL. */
VT_API void vt_com(const vt_model *m, vt_data *d, double com[3], double vcom[3]);
VT_API void vt_momentum(const vt_model *m, vt_data *d, double h[6]);

/* ---- joint-space dynamics (dynamics.c) ---------------------------------------------------- */
/* The equations of motion in the generalized velocities (layout order, nv):
 *     H(q) qdd + c(q, v) = tau + J^T lambda
 * H is the tree's joint-space mass matrix (cut joints do not enter it), c the bias forces: velocity
 * products, gravity, joint springs and dampers, and every body load a forward call applies (the
 * scene's, the persistent ones, the callback's; the loads and the callback count only with the
 * `applied` effect on), all with a minus sign where they push. The loops' J^T lambda uses the data's
 * multipliers. Effects that are off are left out, as in vt_forward. All of these run at the data's
 * q (and v), are O(n) or O(n d) (d: the tree's depth) by recursions over the tree (no dense
 * factorisation), do not allocate, and use only the data's workspace: calls on distinct datas may
 * run concurrently, calls on one data may not. They leave vt_data_qdd and vt_data_body_acc of the
 * last forward call as they were. Inside a force callback they refuse to run (VT_E_INPUT). Modal
 * bodies with the flex effect on are supported by vt_mass_matrix_solve alone (VT_E_UNSUPPORTED
 * from the others); with flex off their modal coordinates are locked: H has 1 on their diagonal and
 * c 0. A NULL model, data or array, or a data of another model: VT_E_INPUT. */
/* Recursive Newton-Euler: tau (nv, N and N m) such that vt_forward at the data's (q, v) with these
 * joint forces gives qdd (nv, rad/s^2 and m/s^2): tau = H qdd + c - J^T lambda. With cut joints,
 * lambda is the data's (the last forward call's, or vt_data_set_loop_lambda's). The callback, when
 * set, is called once (its forces count; they do not enter vt_sim_work). VT_E_NUMERIC on a
 * non-finite result, naming the joint. */
VT_API vt_status vt_inverse_dynamics(const vt_model *m, vt_data *d, const double *qdd, double *tau, vt_error *err);
/* c (nv): vt_inverse_dynamics with qdd = 0, so H qdd + c = tau (+ J^T lambda) */
VT_API vt_status vt_bias_forces(const vt_model *m, vt_data *d, double *c);
/* the multipliers (vt_model_loop_rows numbers) that inverse dynamics applies, until the next
 * forward call overwrites them */
VT_API vt_status vt_data_set_loop_lambda(vt_data *d, const double *lambda);
/* H (nv x nv, row-major, kg and kg m^2) by composite rigid bodies: only the entries of joint pairs
 * on one path to the root are computed, the rest of the array is set to zero first */
VT_API vt_status vt_mass_matrix(const vt_model *m, vt_data *d, double *H);
/* y = H x without forming H (Newton-Euler with no velocity, gravity or loads); x and y must not be
 * the same array */
VT_API vt_status vt_mass_matrix_mul(const vt_model *m, vt_data *d, const double *x, double *y);
/* x = H^-1 y by one articulated-body sweep of the passes (steps 1, 2, 8 with y as the only force),
 * no H formed; branch-parallel like vt_forward on a data with threads; x may be y. VT_E_SINGULAR
 * when an articulated inertia is singular. */
VT_API vt_status vt_mass_matrix_solve(const vt_model *m, vt_data *d, const double *y, double *x);
/* The Jacobian of a point fixed in a body: J (6 x nv, row-major, world axes) with rows
 * [angular velocity (rad/s); linear velocity of the point (m/s)] = J v. Note the order: angular
 * first, as in Pinocchio and MuJoCo's jac (vt_data_body_vel_world gives [linear; angular]).
 * point_body: the point in the body's frame (m). Runs the kinematics pass (world poses). Columns
 * of joints not on the body's path to the root are zero. VT_E_INPUT for a bad body. */
VT_API vt_status vt_body_jacobian(const vt_model *m, vt_data *d, int body, const double point_body[3], double *J);

/* q_dot = G(q) v: scalar coordinates take their velocity; a quaternion q takes 1/2 q (x) [0, w]
 * (w in the joint's output frame); a free joint's position takes E(q) times its linear part. */
VT_API void vt_qdot(const vt_model *m, const double *q, const double *v, double *qdot);
/* q <- q (+) h v: exact for every joint type (quaternions by the exponential map, then normalised),
 * the state-space step integrators use */
VT_API void vt_integrate_q(const vt_model *m, double *q, const double *v, double h);

/* Kinetic and potential energy at the data's state (potential: gravity, springs; only effects
 * that are on count). */
VT_API void vt_energy(const vt_model *m, vt_data *d, double *kinetic, double *potential);

/* Dense reference (O(n^3)): joint-space mass matrix by composite bodies, bias forces by
 * Newton-Euler, solved by Cholesky. precision: 0 double (LAPACK), 1 long double.
 * qdd (nv) and body_acc (6 per body, scene order) may be NULL. Allocates its own workspace. */
VT_API vt_status vt_reference_forward(const vt_model *m, const vt_data *d, int precision,
                                      double *qdd, double *body_acc, vt_error *err);
/* The same with cut joints' multipliers (rows) and the rank found for K; either may be NULL. */
VT_API vt_status vt_reference_forward_loops(const vt_model *m, const vt_data *d, int precision, double *qdd,
                                            double *body_acc, double *lambda, int *rank, vt_error *err);
/* An O(n) check in long double for trees too large for the dense method: Featherstone's
 * articulated-body algorithm (dense 6 x 6 blocks, its own code), rigid trees without loops.
 * qdd (nv) and body_acc (6 per body, scene order) may be NULL. */
VT_API vt_status vt_reference_aba(const vt_model *m, const vt_data *d, double *qdd, double *body_acc, vt_error *err);
/* The same in a chosen form of the bias handed to the parent. form 0: Featherstone's
 * p^a = p^A + I^a c + U D^-1 u (what vt_reference_aba runs). form 1: the algebra of the passes
 * (ERRATA.md's articulated-bias form p^A + I^A c + U D^-1 (u - U^T c), I^a kept symmetric), which has
 * no I^a c to cancel and so stays accurate on long curled chains: the long-double build of the passes'
 * algebra that the hard-case suite checks 10^5-body chains against. */
VT_API vt_status vt_reference_articulated(const vt_model *m, const vt_data *d, int form, double *qdd,
                                          double *body_acc, vt_error *err);
/* The joint-space mass matrix T^T M T (nv x nv, row-major) at the data's q, in double. */
VT_API vt_status vt_reference_mass_matrix(const vt_model *m, const vt_data *d, double *H, vt_error *err);

/* ---- scenes ------------------------------------------------------------------------------ */
/* Parse a scene (scene.md) from a file or from text. `source` names the text in messages.
 * On success *out is a new builder holding the description and its initial state. */
VT_API vt_status vt_scene_load(const char *path, vt_builder **out, vt_error *err);
VT_API vt_status vt_scene_parse(const char *text, size_t len, const char *source, vt_builder **out,
                                vt_error *err);

/* A URDF file (scene.md "URDF files") with libxml2: joints in file order, the root link fixed to
 * the world unless floating_base (then a free joint "root_joint" comes first), inertias rotated
 * into link axes, <dynamics damping> as joint dampers. Ignored elements and non-physical inertias
 * give warnings (vt_builder_warnings); malformed files an error with file and line. */
VT_API vt_status vt_urdf_load(const char *path, int floating_base, vt_builder **out, vt_error *err);
/* The same from text in memory (len bytes, no NUL needed); `source` names it in messages. A
 * document type declaration (<!DOCTYPE, <!ENTITY) is refused; nothing is fetched. */
VT_API vt_status vt_urdf_parse(const char *text, size_t len, const char *source, int floating_base, vt_builder **out,
                               vt_error *err);
/* A state file (`vtdyn accel --state`): {"q": [...], "v": [...], "tau": [...]}, each optional, in
 * the layout's order, replacing the data's. Quaternions within 1e-6 of unit norm are normalised,
 * others refused. All or nothing: on an error (naming the field and index) the data is unchanged. */
VT_API vt_status vt_state_parse(const vt_model *m, vt_data *d, const char *text, size_t len, const char *source,
                                vt_error *err);
VT_API vt_status vt_state_load(const vt_model *m, vt_data *d, const char *path, vt_error *err);
/* warnings collected while building (one per line; "" when none) */
VT_API const char *vt_builder_warnings(const vt_builder *b);

/* The description as a scene file (scene.md; malloc'd, free() it): a URDF or a system built in
 * code becomes a scene; read back it gives the same doubles. Joint names other than the bodies'
 * (URDF) are not part of the scene format and are not written. NULL when out of memory. */
VT_API char *vt_builder_to_json(const vt_builder *b);

/* `vtdyn generate` (cli.md): the scene as JSON text (malloc'd; free() it). kind: "chain",
 * "binary", "random", "comb"; joint: "revolute", "spherical", "prismatic", "mixed". */
typedef struct {
    const char *kind;
    int n;
    const char *joint;
    int free_base;
    int loops;
    int flex;                /* modes per body: a uniform cantilever's bending modes, tip nodes */
    unsigned long long seed;
    double flex_stiffness;   /* > 0: first modal frequency = this times sqrt(g / L), modes at rest
                                (0: 2000 rad/s, small initial deformation) */
    double flex_damping;     /* modal damping ratio (Dee = 2 zeta omega Mee), default 0 */
} vt_generate_options;
VT_API char *vt_generate(const vt_generate_options *o, vt_error *err);

/* ---- Ensembles: `vtdyn sweep` (docs/sweep.md) ---------------------------------------------------
 * A sweep runs many cases of one scene: each case sets q, v, tau (each optional: the scene's) and
 * named parameters (vt_builder_set_param), then makes one forward evaluation or one simulation. A
 * case's output line depends only on the case, so any deal of the cases to ranks and threads gives
 * the same bytes. The MPI driver is vt_sweep_run in vtdyn_mpi.h; vt_sweep_run_local is the same
 * without MPI. */
typedef struct vt_sweep vt_sweep;
typedef struct {
    int simulate;           /* 0: one forward evaluation per case (qdd); 1: one simulation (final row) */
    vt_sim_options sim;     /* simulate: from vt_builder_sim_options, then the caller's changes */
    double t_end;           /* simulate: > 0 */
    int output_every;       /* simulate: steps between rows of `vtdyn simulate` (the grid the run stops on) */
    double output_dt;       /* simulate: > 0 replaces output_every as in `vtdyn simulate --output-dt` */
    int threads;            /* OpenMP threads inside one process (0: the model's default) */
    int block;              /* cases per block of the deal (0: from the count, the ranks and the threads) */
    volatile int *stop;     /* non-NULL: a driver stops between blocks once *stop is non-zero (a signal
                               handler's flag; *stop is reported as the signal) */
} vt_sweep_options;
/* the scene's simulate section (or its defaults) into o, forward evaluations */
VT_API void vt_sweep_options_init(vt_sweep_options *o, const vt_builder *b);
/* b is borrowed, not copied: cases that set parameters change it while they compile their model and
 * put every value back; the caller keeps it alive and unused while the sweep runs. */
VT_API vt_sweep *vt_sweep_create(vt_builder *b, const vt_sweep_options *o, vt_error *err);
VT_API void vt_sweep_free(vt_sweep *s);
/* A case file (CSV with a header, or JSON lines; docs/sweep.md), read and checked whole before any
 * work: an error names the file, the line and the field. Replaces the cases held. */
VT_API vt_status vt_sweep_load_cases(vt_sweep *s, const char *path, vt_error *err);
VT_API vt_status vt_sweep_parse_cases(vt_sweep *s, const char *text, size_t len, const char *source, vt_error *err);
VT_API int vt_sweep_ncases(const vt_sweep *s);
/* the options' stop flag (0: go on) */
VT_API int vt_sweep_stopped(const vt_sweep *s);
VT_API const char *vt_sweep_case_id(const vt_sweep *s, int i);
/* the output's first line (CSV header, with its line break) */
VT_API const char *vt_sweep_header(const vt_sweep *s);
/* Runs cases idx[0..count) with the sweep's threads (parallel across cases, each case serial) and
 * gives each one's output line (malloc'd, ending in a line break; free() them). A case that fails
 * gives a line with status "error" and the message; the call fails only out of memory. */
VT_API vt_status vt_sweep_run_cases(vt_sweep *s, const int *idx, int count, char **lines, vt_error *err);
/* What a driver did (vt_sweep_run_local, vt_sweep_run): cases in the file, run now, taken from
 * the journal of an earlier run (resume), failed (in the output with status "error"). */
typedef struct {
    long cases, run, reused, failed;
    int stopped_by;         /* a signal that stopped the run (SIGINT, SIGTERM), else 0 */
    int ranks_lost;         /* MPI driver: ranks found gone */
} vt_sweep_report;
/* Every case, in blocks, with the output written to out_path: completed lines go to the journal
 * out_path.partial (the header, then lines as they come, flushed after each block; the fingerprint
 * in out_path.partial.id), and at the end the journal is renamed to out_path when its lines are in
 * case order, else the output is written in case order to out_path.tmp and renamed. resume: the journal
 * of an earlier run of the same scene, cases and options is read and only the cases it lacks run.
 * SIGINT / SIGTERM stop it after the block in progress (report->stopped_by; the journal stays). */
VT_API vt_status vt_sweep_run_local(vt_sweep *s, const char *out_path, int resume, vt_sweep_report *report,
                                    vt_error *err);
/* The output, for drivers (vt_sweep_run_local, the MPI driver): open (out_path NULL: stdout, no
 * journal; resume: read the journal, cut off a torn last line), put case i's line (any order; for
 * stdout, written once the lines before it are there), flush the journal, finish (every case there:
 * the output file written and the journal removed) or abandon (the journal kept for --resume). */
VT_API vt_status vt_sweep_output_open(vt_sweep *s, const char *out_path, int resume, vt_error *err);
VT_API int vt_sweep_output_has(const vt_sweep *s, int i);
VT_API vt_status vt_sweep_output_put(vt_sweep *s, int i, const char *line, vt_error *err);
VT_API vt_status vt_sweep_output_flush(vt_sweep *s, vt_error *err);
VT_API vt_status vt_sweep_output_finish(vt_sweep *s, vt_error *err);
VT_API void vt_sweep_output_abandon(vt_sweep *s);
/* lines in the output so far (the journal's and those put), and those of them with status "error" */
VT_API long vt_sweep_output_done(const vt_sweep *s);
VT_API long vt_sweep_output_failed(const vt_sweep *s);
/* the cases the open output lacks, in case order (malloc'd; count out) */
VT_API int *vt_sweep_todo(const vt_sweep *s, int *count);
/* cases per block for todo cases over `ranks` processes: the option, else at least 32 blocks per
 * rank, a multiple of the threads, at most 1024 */
VT_API int vt_sweep_block(const vt_sweep *s, int todo, int ranks);

#ifdef __cplusplus
}
#endif
#endif
