/* Compiling a builder into a model: (vt_builder) => (vt_model: seed numbering, child sets S_{i+1},
 * branches, kernel runs, force-element lists, effect plan). Runs once; the model is read-only after. */
#include "joints.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void vt_model_free(vt_model *m) {
    if (!m) return;
    if (m->body_name)
        for (int i = 0; i < m->n; i++) { free(m->body_name[i]); free(m->joint_name[i]); }
    free(m->body_name); free(m->joint_name); free(m->layout); free(m->names.slot); free(m->jnames.slot); free(m->inertia_c);
    free(m->pass_of_scene); free(m->scene_of_pass);
    free(m->q0); free(m->v0); free(m->tau0); free(m->com);
    free(m->pb); free(m->pb_back); free(m->jg); free(m->children); free(m->runs); free(m->run_of);
    free(m->tasks); free(m->sched_bodies); free(m->sched_ranges); free(m->sched_spawn);
    free(m->subtree_size); free(m->seed_number); free(m->tau_src); free(m->tau_dst);
    free(m->springs); free(m->applied);
    free(m->branch_first); free(m->branch_len);
    if (m->loop_name)
        for (int l = 0; l < m->nloops; l++) free(m->loop_name[l]);
    free(m->loops); free(m->loop_name); free(m->act_begin); free(m->act_n); free(m->act_loop);
    free(m->act_off); free(m->act_par); free(m->path_bodies); free(m->fpath_bodies);
    free(m->act_body); free(m->act_grow); free(m->grow_lambda); free(m->act_hout); free(m->act_end); free(m->act_cbegin); free(m->act_child);
    free(m->lslot_begin); free(m->lslot); free(m->range_path);
    free(m->kchunk_begin); free(m->kchunk_slot); free(m->kpart_off); free(m->dpart_off); free(m->act_kchunk);
    free(m->mb); free(m->modal_data); free(m->lmoff);
    free(m->ws);
    free(m->name);
    free(m);
}


static int joint_kind(const vt_jgeom *g) {
    switch (g->type) {
    case VT_JOINT_FIXED: return VT_K_FIXED;
    case VT_JOINT_SPHERICAL: return VT_K_SPH;
    case VT_JOINT_FREE: return VT_K_FREE;
    default:
        if (g->nprim == 1) return g->prim_kind[0] == VT_PRIM_ROTATION ? VT_K_REV : VT_K_PRI;
        return VT_K_MULTI;
    }
}

/* Parents resolved, cycles reported with the bodies in them. parent[i] = scene index or -1. */
static vt_status resolve_parents(const vt_builder *b, int *parent, vt_error *err) {
    int n = b->nbodies;
    vt_status st = VT_OK;
    for (int i = 0; i < n && st == VT_OK; i++) {
        const char *p = b->bodies[i].d.parent;
        if (strcmp(p, "world") == 0) { parent[i] = -1; continue; }
        parent[i] = vt__builder_find(b, p);
        if (parent[i] < 0)
            st = vt__fail(err, VT_E_INPUT, "bodies[%d].joint.parent: unknown body '%s'", i, p);
        else if (parent[i] == i)
            st = vt__fail(err, VT_E_INPUT, "bodies[%d].joint.parent: '%s' is its own parent", i, p);
    }
    for (int i = 0; i < b->nloops && st == VT_OK; i++)
        for (int e = 0; e < 2 && st == VT_OK; e++) {
            const char *s = b->loops[i].body[e];
            if (strcmp(s, "world") != 0 && vt__builder_find(b, s) < 0)
                st = vt__fail(err, VT_E_INPUT, "loops[%d].%s.body: unknown body '%s'", i, e ? "b" : "a", s);
        }
    if (st != VT_OK) return st;
    /* cycle detection: 0 unvisited, 1 on the current walk, 2 reaches the world */
    unsigned char *state = calloc((size_t)n, 1);
    if (!state) return vt__fail(err, VT_E_NOMEM, "out of memory");
    for (int i = 0; i < n && st == VT_OK; i++) {
        int j = i;
        while (j >= 0 && state[j] == 0) { state[j] = 1; j = parent[j]; }
        if (j >= 0 && state[j] == 1) { /* j is on a cycle */
            char msg[600];
            size_t len = 0;
            int k = j, count = 0;
            do {
                len += (size_t)snprintf(msg + len, sizeof msg - len > 0 ? sizeof msg - len : 0, "%s -> ",
                                        b->bodies[k].d.name);
                if (len >= sizeof msg - 1) break;
                k = parent[k];
                count++;
            } while (k != j && count < 64);
            if (len < sizeof msg) snprintf(msg + len, sizeof msg - len, "%s", b->bodies[j].d.name);
            st = vt__fail(err, VT_E_INPUT, "bodies[%d].joint.parent: the joints form a cycle: %s", j, msg);
        }
        for (int t = i; t >= 0 && state[t] == 1; t = parent[t]) state[t] = 2;
    }
    free(state);
    return st;
}

/* Fixed joints in step 2 (m->pb_back). A body welded to the world never moves: its articulated
 * inertia and bias would go to the world, so step 2 skips it, and its moving children hand it
 * nothing. A fixed leaf moves with its parent, so it is the parent's mass: merged at compile time
 * (mass, first moment and inertia about the parent's origin, in the parent's axes), its step 2 is
 * skipped, and its inertial force and weight come out of the parent's own (X^T (-(X v) x* M X v) =
 * -v x* (X^T M X) v for the constant transform X). A fixed body whose children are all merged is a
 * leaf too, so fixed subtrees merge bottom-up. Steps 1 and 8 still run on every body (poses,
 * velocities, accelerations are outputs). Rigid models only: modal kernels read their children's
 * shares themselves. */
static vt_status fixed_bodies_compile(vt_model *m) {
    const int n = m->n;
    m->nstatic = m->nmerged = 0;
    if (m->nmb > 0) return VT_OK;
    char *tag = calloc((size_t)n, 1); /* 1 welded to the world, 2 merged into its parent */
    if (!tag) return VT_E_NOMEM;
    for (int k = 0; k < n; k++) {
        const vt_pbody *P = &m->pb[k];
        if (P->kind == VT_K_FIXED && (P->parent < 0 || tag[P->parent] == 1)) { tag[k] = 1; m->nstatic++; }
    }
    for (int k = n - 1; k >= 0; k--) { /* children first */
        const vt_pbody *P = &m->pb[k];
        if (P->kind != VT_K_FIXED || tag[k] || P->parent < 0) continue;
        int leaf = 1;
        for (int c = 0; c < P->nchild; c++) leaf &= tag[m->children[P->child_begin + c]] == 2;
        if (leaf) { tag[k] = 2; m->nmerged++; }
    }
    if (!m->nstatic && !m->nmerged) { free(tag); return VT_OK; }
    m->pb_back = aligned_alloc(64, (size_t)n * sizeof *m->pb_back);
    /* pb's child lists take at most n entries, and so do pb_back's new ones (a body is in its
     * parent's list alone) */
    int *ch = realloc(m->children, (size_t)(2 * n + 1) * sizeof(int));
    if (!m->pb_back || !ch) { free(tag); return VT_E_NOMEM; }
    m->children = ch;
    memcpy(m->pb_back, m->pb, (size_t)n * sizeof *m->pb);
    int top = n;
    for (int k = n - 1; k >= 0; k--) {
        vt_pbody *B = &m->pb_back[k];
        const vt_pbody *P = &m->pb[k];
        if (tag[k] == 2) { /* k's (merged) mass into its parent's, about the parent's origin */
            vt_pbody *Q = &m->pb_back[P->parent];
            const double *E = P->R0, *r = P->p0, mk = B->mass;
            double h[3], J[6], J2[6];
            m3_mulv(E, B->mc, h);                     /* first moment about k's origin, parent axes */
            s3_rotate2_ax(E, B->Io, B->Io, J, J2, -1); /* E I_o E^T (one lane of the pair used) */
            const double rr = v3_dot(r, r), rh = v3_dot(r, h);
            for (int a = 0; a < 3; a++)
                for (int b = a; b < 3; b++) /* the shift from k's origin to the parent's */
                    Q->Io[s3_index(a, b)] += J[s3_index(a, b)] + (a == b ? mk * rr + 2 * rh : 0) -
                                             (mk * r[a] * r[b] + r[a] * h[b] + h[a] * r[b]);
            for (int a = 0; a < 3; a++) Q->mc[a] += mk * r[a] + h[a];
            Q->mass += mk;
        }
        if (tag[k] || (P->parent >= 0 && tag[P->parent] == 1)) B->parent = -1; /* hands nothing up */
        int merged_children = 0;
        for (int c = 0; c < P->nchild; c++) merged_children += tag[m->children[P->child_begin + c]] == 2;
        if (!merged_children || tag[k]) continue;
        B->child_begin = top;
        B->nchild = 0;
        for (int c = 0; c < P->nchild; c++) {
            const int j = m->children[P->child_begin + c];
            if (tag[j] != 2) { m->children[top++] = j; B->nchild++; }
        }
    }
    free(tag);
    return VT_OK;
}

vt_model *vt_compile(const vt_builder *b, vt_error *err) {
    int n = b->nbodies;
    if (n < 1) { vt__fail(err, VT_E_INPUT, "bodies: at least one body is required"); return NULL; }
    vt_model *m = calloc(1, sizeof *m);
    int *parent = malloc((size_t)n * sizeof *parent);
    int *nch = calloc((size_t)n + 1, sizeof *nch);
    int *cbeg = malloc((size_t)(n + 2) * sizeof *cbeg);
    int *clist = malloc((size_t)n * sizeof *clist);
    int *stack = malloc((size_t)n * sizeof *stack);
    if (!m || !parent || !nch || !cbeg || !clist || !stack) goto nomem;
    if (resolve_parents(b, parent, err) != VT_OK) goto fail;

    m->n = n;
    m->name = vt__strdup(b->name ? b->name : "");
    memcpy(m->gravity, b->gravity, sizeof m->gravity);
    m->effects = b->effects;
    m->body_name = calloc((size_t)n, sizeof(char *));
    m->joint_name = calloc((size_t)n, sizeof(char *));
    m->layout = calloc((size_t)n, sizeof *m->layout);
    m->pass_of_scene = malloc((size_t)n * sizeof(int));
    m->scene_of_pass = malloc((size_t)n * sizeof(int));
    m->pb = aligned_alloc(64, (size_t)n * sizeof *m->pb); /* vt_pbody's cache-line layout */
    if (m->pb) memset(m->pb, 0, (size_t)n * sizeof *m->pb);
    m->jg = calloc((size_t)n, sizeof *m->jg);
    m->children = malloc((size_t)n * sizeof(int));
    m->runs = malloc((size_t)n * sizeof *m->runs);
    m->subtree_size = malloc((size_t)n * sizeof(int));
    m->seed_number = malloc((size_t)n * sizeof(int));
    m->com = malloc((size_t)n * 3 * sizeof(double));
    m->inertia_c = malloc((size_t)n * 6 * sizeof(double));
    m->branch_first = malloc((size_t)n * sizeof(int));
    m->branch_len = malloc((size_t)n * sizeof(int));
    if (!m->body_name || !m->joint_name || !m->layout || !m->pass_of_scene || !m->scene_of_pass || !m->pb ||
        !m->jg || !m->children || !m->runs || !m->subtree_size || !m->seed_number || !m->com || !m->inertia_c ||
        !m->branch_first || !m->branch_len)
        goto nomem;

    /* layout in scene order */
    int nq = 0, nv = 0;
    for (int i = 0; i < n; i++) {
        const vt_body_desc *d = &b->bodies[i].d;
        m->body_name[i] = vt__strdup(d->name);
        m->joint_name[i] = vt__strdup(d->joint_name);
        if (!m->body_name[i] || !m->joint_name[i]) goto nomem;
        if (vt__map_add(&m->names, (const char *const *)m->body_name, sizeof(char *), i)) goto nomem;
        if (vt__map_find(&m->jnames, (const char *const *)m->joint_name, sizeof(char *), m->joint_name[i]) < 0 &&
            vt__map_add(&m->jnames, (const char *const *)m->joint_name, sizeof(char *), i))
            goto nomem;
        vt_layout *L = &m->layout[i];
        L->body = m->body_name[i];
        L->joint = m->joint_name[i];
        L->type = d->joint;
        L->parent = parent[i];
        L->nq = vt_joint_type_nq(d->joint, d->nprim);
        L->nv = vt_joint_type_nv(d->joint, d->nprim);
        L->nm = b->bodies[i].nm;
        L->q_offset = nq;
        L->v_offset = nv;
        nq += L->nq + L->nm;
        nv += L->nv + L->nm;
    }
    m->nq = nq;
    m->nv = nv;

    /* children in scene order (CSR over parent+1, slot 0 = the world) */
    for (int i = 0; i < n; i++) nch[parent[i] + 1]++;
    cbeg[0] = 0;
    for (int k = 0; k <= n; k++) cbeg[k + 1] = cbeg[k] + nch[k];
    {
        int *fill = calloc((size_t)n + 1, sizeof(int));
        if (!fill) goto nomem;
        for (int i = 0; i < n; i++) {
            int p = parent[i] + 1;
            clist[cbeg[p] + fill[p]++] = i;
        }
        free(fill);
    }
    /* numbering by paths (Fig. 2): depth-first preorder from the world, children in scene order */
    {
        int sp = 0, k = 0;
        for (int c = cbeg[1] - 1; c >= cbeg[0]; c--) stack[sp++] = clist[c];
        while (sp) {
            int i = stack[--sp];
            m->pass_of_scene[i] = k;
            m->scene_of_pass[k++] = i;
            for (int c = cbeg[i + 2] - 1; c >= cbeg[i + 1]; c--) stack[sp++] = clist[c];
        }
    }
    for (int i = 0; i < n; i++) m->seed_number[i] = m->pass_of_scene[i] + 1;

    /* pass-order bodies */
    int dof = 0, d2 = 0, ci = 0;
    for (int k = 0; k < n; k++) {
        int i = m->scene_of_pass[k];
        const vt_body_desc *d = &b->bodies[i].d;
        vt_pbody *P = &m->pb[k];
        vt_jgeom *g = &m->jg[k];
        vt__joint_geometry(d, g);
        P->parent = parent[i] < 0 ? -1 : m->pass_of_scene[parent[i]];
        P->kind = joint_kind(g);
        P->nq = m->layout[i].nq;
        P->nv = m->layout[i].nv;
        P->qoff = m->layout[i].q_offset;
        P->voff = m->layout[i].v_offset;
        P->dof = dof;
        P->d2 = d2;
        dof += P->nv;
        d2 += P->nv * P->nv;
        P->child_begin = ci;
        P->nchild = nch[i + 1];
        for (int c = cbeg[i + 1]; c < cbeg[i + 2]; c++) m->children[ci++] = m->pass_of_scene[clist[c]];
        P->mi = -1;
        if (g->nprim >= 1) memcpy(P->axis, g->prim_axis[0], sizeof P->axis);
        double R0[9];
        rpy_to_mat(d->origin_rpy, R0);
        vt__pbody_frame(P, d->origin_xyz, R0);
        /* M_i: I_o = I_c + m (c.c E3 - c c^T) */
        double mass = d->mass, c[3] = {d->com[0], d->com[1], d->com[2]};
        double cc = v3_dot(c, c);
        double Io[6] = {d->inertia[0] + mass * (cc - c[0] * c[0]), d->inertia[1] + mass * (cc - c[1] * c[1]),
                        d->inertia[2] + mass * (cc - c[2] * c[2]), d->inertia[3] - mass * c[0] * c[1],
                        d->inertia[4] - mass * c[0] * c[2], d->inertia[5] - mass * c[1] * c[2]};
        double mc[3] = {mass * c[0], mass * c[1], mass * c[2]};
        memcpy(P->Io, Io, sizeof Io);
        P->mass = mass;
        memcpy(P->mc, mc, sizeof mc);
        memcpy(m->com + 3 * k, c, sizeof c);
        memcpy(m->inertia_c + 6 * k, d->inertia, 6 * sizeof(double));
    }
    m->ndof2 = d2;
    /* subtree sizes (reverse preorder) */
    for (int k = n - 1; k >= 0; k--) {
        m->subtree_size[k] = 1;
        for (int c = 0; c < m->pb[k].nchild; c++) m->subtree_size[k] += m->subtree_size[m->children[m->pb[k].child_begin + c]];
    }
    /* branches: maximal unbranched paths, contiguous in preorder */
    {
        vt_topology_summary *T = &m->topo;
        memset(T, 0, sizeof *T);
        int *depth = stack; /* reuse */
        for (int k = 0; k < n; k++) {
            const vt_pbody *P = &m->pb[k];
            depth[k] = P->parent < 0 ? 1 : depth[P->parent] + 1;
            if (depth[k] > T->depth) T->depth = depth[k];
            if (P->parent < 0) T->nroots++;
            if (P->nchild == 0) T->nleaves++;
            if (P->nchild > T->max_children) T->max_children = P->nchild;
            if (P->parent < 0 || m->pb[P->parent].nchild != 1) {
                int len = 1, j = k;
                while (m->pb[j].nchild == 1) { j++; len++; }
                m->branch_first[T->nbranches] = k;
                m->branch_len[T->nbranches] = len;
                T->nbranches++;
            }
        }
    }
    /* initial state, quaternions normalised (scene.md) */
    m->q0 = calloc((size_t)nq + 1, sizeof(double));
    m->v0 = calloc((size_t)nv + 1, sizeof(double));
    m->tau0 = calloc((size_t)nv + 1, sizeof(double));
    m->springs = malloc(((size_t)nv + 1) * sizeof *m->springs);
    m->applied = malloc(((size_t)n + 1) * sizeof *m->applied);
    if (!m->q0 || !m->v0 || !m->tau0 || !m->springs || !m->applied) goto nomem;
    for (int i = 0; i < n; i++) {
        const vt_body_desc *d = &b->bodies[i].d;
        const vt_layout *L = &m->layout[i];
        memcpy(m->q0 + L->q_offset, d->q, (size_t)L->nq * sizeof(double));
        memcpy(m->v0 + L->v_offset, d->v, (size_t)L->nv * sizeof(double));
        memcpy(m->tau0 + L->v_offset, d->tau, (size_t)L->nv * sizeof(double));
        if (L->nm) {
            const double *f = b->bodies[i].flex;
            memcpy(m->q0 + L->q_offset + L->nq, f + VT_FLEX_ETA(L->nm), (size_t)L->nm * sizeof(double));
            memcpy(m->v0 + L->v_offset + L->nv, f + VT_FLEX_ETAD(L->nm), (size_t)L->nm * sizeof(double));
        }
        if (d->joint != VT_JOINT_SPHERICAL && d->joint != VT_JOINT_FREE) {
            for (int k = 0; k < L->nq; k++)
                if (d->spring_k[k] != 0 || d->spring_d[k] != 0) {
                    vt_spring *s = &m->springs[m->nsprings++];
                    s->q = L->q_offset + k;
                    s->v = L->v_offset + k;
                    s->k = d->spring_k[k];
                    s->d = d->spring_d[k];
                    s->qref = d->spring_qref[k];
                }
        }
    }
    vt__normalise_quaternions(m, m->q0);
    for (int k = 0; k < n; k++) { /* applied body loads, pass order */
        const vt_body_desc *d = &b->bodies[m->scene_of_pass[k]].d;
        int any = 0;
        for (int c = 0; c < 3; c++) any |= d->force[c] != 0 || d->torque[c] != 0;
        if (!any) continue;
        vt_applied *a = &m->applied[m->napplied++];
        a->body = k;
        memcpy(a->force, d->force, sizeof a->force);
        memcpy(a->torque, d->torque, sizeof a->torque);
    }
    /* the plan: effects that are on and have something to act on */
    m->plan = 0;
    int e = m->effects;
    if ((e & VT_EFFECT_GRAVITY) && (m->gravity[0] != 0 || m->gravity[1] != 0 || m->gravity[2] != 0))
        m->plan |= VT_EFFECT_GRAVITY;
    if (e & VT_EFFECT_VELOCITY) m->plan |= VT_EFFECT_VELOCITY;
    if ((e & VT_EFFECT_SPRINGS) && m->nsprings > 0) m->plan |= VT_EFFECT_SPRINGS;
    if (e & VT_EFFECT_APPLIED) m->plan |= VT_EFFECT_APPLIED;
    if (!(m->plan & VT_EFFECT_APPLIED)) m->napplied = 0;
    if (vt__modal_compile(m, b, err) != VT_OK) goto fail; /* kinds of modal bodies; flex, springs */
    m->tau_src = calloc((size_t)nv + 1, sizeof(int));
    m->tau_dst = malloc(((size_t)nv + 1) * sizeof(int));
    if (!m->tau_src || !m->tau_dst) goto nomem;
    for (int k = 0; k < n; k++)
        for (int c = 0; c < m->pb[k].nv; c++) m->tau_src[m->pb[k].dof + c] = m->pb[k].voff + c;
    for (int i = 0, t = dof; i < m->nmb; i++) { /* after the joint coordinates, 0..dof */
        vt_mbody *B = &m->mb[i];
        B->tau_m = t;
        for (int c = 0; c < B->nm; c++) m->tau_src[t++] = B->eta_v + c;
    }
    for (int i = 0; i < nv; i++) m->tau_dst[i] = -1;
    for (int i = 0; i < nv; i++) m->tau_dst[m->tau_src[i]] = i;
    for (int i = 0; i < nv; i++) /* every layout coordinate has a pass-order place (so exactly one) */
        if (m->tau_dst[i] < 0) {
            vt__fail(err, VT_E_INPUT, "body '%s': velocity coordinate %d has no place in the passes' order "
                     "(an inconsistent description)", m->body_name[vt__body_of_coord(m, i, 0)], i);
            goto fail;
        }
    for (int s = 0; s < m->nsprings; s++) m->springs[s].t = m->tau_dst[m->springs[s].v];
    /* kernel runs */
    m->run_of = malloc((size_t)n * sizeof(int));
    if (!m->run_of) goto nomem;
    m->nruns = 0;
    for (int k = 0; k < n; k++) {
        if (m->nruns == 0 || m->runs[m->nruns - 1].kind != m->pb[k].kind) {
            m->runs[m->nruns].kind = m->pb[k].kind;
            m->runs[m->nruns].begin = k;
            m->runs[m->nruns].sparse = 0;
            m->nruns++;
        }
        m->runs[m->nruns - 1].end = k + 1;
        m->runs[m->nruns - 1].sparse += m->pb[k].ax >= 0;
        m->run_of[k] = m->nruns - 1;
    }
    /* A revolute run chooses kernels per body only where at least 3/4 of its bodies are sparse: the
     * per-body choice costs more than the sparse products save when they are a minority (measured on
     * the URDF robots: UR5, 4 of 6 sparse, 5-20% slower with it; Atlas, 24 of 30, 7-12% faster). Either
     * kernel gives the same numbers. */
    for (int ru = 0; ru < m->nruns; ru++) {
        m->runs[ru].sparse = 4 * m->runs[ru].sparse >= 3 * (m->runs[ru].end - m->runs[ru].begin);
        for (int k = m->runs[ru].begin; m->runs[ru].sparse && k < m->runs[ru].end; k++)
            if (m->pb[k].kind == VT_K_REV && m->pb[k].ax >= 3) m->runs[ru].sparse = 2; /* turned origins */
    }

    if (fixed_bodies_compile(m) != VT_OK) goto nomem;
    m->grain = b->grain;
    vt__schedule_build(m);
    if (!m->tasks) goto nomem;
    if (vt__loops_compile(m, b, err) != VT_OK) goto fail;
    free(parent); free(nch); free(cbeg); free(clist); free(stack);
    return m;
nomem:
    vt__fail(err, VT_E_NOMEM, "out of memory");
fail:
    free(parent); free(nch); free(cbeg); free(clist); free(stack);
    vt_model_free(m);
    return NULL;
}
