/* URDF files (scene.md "URDF files") with libxml2: (robot.urdf) => vt_builder. Errors carry the
 * file and line; what vtdyn ignores is named in one warning per kind. */
#include "../internal.h"
#include <libxml/parser.h>
#include <libxml/tree.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const char *path;
    vt_error *err;
    vt_builder *b;
    /* ignored kinds: count and the first names */
    int nign[8];
    char ign_names[8][200];
    char ign_last[8][64]; /* the last name added: a joint's <limit> and <safety_controller> name it once */
} uctx;

enum { IGN_FRICTION, IGN_LIMIT, IGN_MIMIC, IGN_TRANSMISSION, IGN_VISUAL, IGN_COLLISION, IGN_SENSOR, IGN_OTHER };
static const char *const ign_kind[8] = {"friction", "limits", "mimic", "transmissions", "visuals", "collisions",
                                        "sensors", "unknown extensions"};

static void ignore(uctx *c, int kind, const char *what) {
    if (!strncmp(c->ign_last[kind], what, sizeof c->ign_last[kind] - 1)) return;
    snprintf(c->ign_last[kind], sizeof c->ign_last[kind], "%s", what);
    c->nign[kind]++;
    size_t len = strlen(c->ign_names[kind]);
    if (len < sizeof c->ign_names[kind] - 40)
        snprintf(c->ign_names[kind] + len, sizeof c->ign_names[kind] - len, "%s%s", len ? ", " : "", what);
    else if (!strstr(c->ign_names[kind], "..."))
        snprintf(c->ign_names[kind] + len, sizeof c->ign_names[kind] - len, ", ...");
}

static vt_status fail_at(uctx *c, const xmlNode *n, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static vt_status fail_at(uctx *c, const xmlNode *n, const char *fmt, ...) {
    char msg[700];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return vt__fail(c->err, VT_E_INPUT, "%s:%ld: %s", c->path, n ? xmlGetLineNo(n) : 0L, msg);
}

static int is(const xmlNode *n, const char *name) {
    return n->type == XML_ELEMENT_NODE && strcmp((const char *)n->name, name) == 0;
}

static char *attr(const xmlNode *n, const char *name) { return (char *)xmlGetProp(n, (const xmlChar *)name); }

static const xmlNode *child(const xmlNode *n, const char *name) {
    for (const xmlNode *x = n->children; x; x = x->next)
        if (is(x, name)) return x;
    return NULL;
}

/* "x y z" into v (n numbers); absent: defaults stay */
static int numbers(uctx *c, const xmlNode *n, const char *name, double *v, int cnt) {
    char *s = attr(n, name);
    if (!s) return 0;
    char *p = s, *end;
    for (int k = 0; k < cnt; k++) {
        v[k] = strtod(p, &end);
        if (end == p || !isfinite(v[k])) {
            fail_at(c, n, "<%s %s=\"%s\">: expected %d finite numbers", (const char *)n->name, name, s, cnt);
            xmlFree(s);
            return -1;
        }
        p = end;
    }
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    if (*p) {
        fail_at(c, n, "<%s %s=\"%s\">: expected %d numbers", (const char *)n->name, name, s, cnt);
        xmlFree(s);
        return -1;
    }
    xmlFree(s);
    return 1;
}

static int origin(uctx *c, const xmlNode *parent, double xyz[3], double rpy[3]) {
    const xmlNode *o = child(parent, "origin");
    if (!o) return 0;
    if (numbers(c, o, "xyz", xyz, 3) < 0 || numbers(c, o, "rpy", rpy, 3) < 0) return -1;
    return 0;
}

typedef struct {
    char *name;
    const xmlNode *node;
    int parent_joint; /* index of the joint whose child it is, -1 */
} ulink;

/* links by name in O(1): a 10^5-link file loads in linear time */
static int find_link(const vt_name_map *mp, const ulink *L, const char *name) {
    return vt__map_find(mp, (const char *const *)&L[0].name, sizeof *L, name);
}

/* the link's inertial data in link axes; 0 when it has none */
static int inertial(uctx *c, const ulink *l, vt_body_desc *d) {
    const xmlNode *in = child(l->node, "inertial");
    d->mass = 0;
    memset(d->com, 0, sizeof d->com);
    memset(d->inertia, 0, sizeof d->inertia);
    if (!in) return 0;
    double xyz[3] = {0, 0, 0}, rpy[3] = {0, 0, 0};
    if (origin(c, in, xyz, rpy) < 0) return -1;
    const xmlNode *m = child(in, "mass"), *I = child(in, "inertia");
    if (m && numbers(c, m, "value", &d->mass, 1) < 0) return -1;
    if (d->mass < 0) { fail_at(c, m, "link '%s': negative mass", l->name); return -1; }
    double ixx = 0, ixy = 0, ixz = 0, iyy = 0, iyz = 0, izz = 0;
    if (I) {
        if (numbers(c, I, "ixx", &ixx, 1) < 0 || numbers(c, I, "ixy", &ixy, 1) < 0 || numbers(c, I, "ixz", &ixz, 1) < 0 ||
            numbers(c, I, "iyy", &iyy, 1) < 0 || numbers(c, I, "iyz", &iyz, 1) < 0 || numbers(c, I, "izz", &izz, 1) < 0)
            return -1;
    }
    /* rotate from the inertial frame into link axes: I_link = R I R^T */
    double R[9], In[9] = {ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz}, T[9], O[9];
    rpy_to_mat(rpy, R);
    m3_mul(R, In, T);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) O[3 * i + j] = T[3 * i] * R[3 * j] + T[3 * i + 1] * R[3 * j + 1] + T[3 * i + 2] * R[3 * j + 2];
    d->inertia[0] = O[0]; d->inertia[1] = O[4]; d->inertia[2] = O[8];
    d->inertia[3] = 0.5 * (O[1] + O[3]); d->inertia[4] = 0.5 * (O[2] + O[6]); d->inertia[5] = 0.5 * (O[5] + O[7]);
    memcpy(d->com, xyz, sizeof xyz);
    return 1;
}

VT_HIDDEN void vt__sym3_eig(const double S[6], double lam[3]);

static void check_inertia(uctx *c, const char *link, const vt_body_desc *d) {
    double lam[3];
    vt__sym3_eig(d->inertia, lam);
    double s = fabs(lam[0]) + fabs(lam[1]) + fabs(lam[2]), tol = 1e-9 * s;
    int bad = lam[0] < -tol || lam[1] < -tol || lam[2] < -tol;
    for (int k = 0; k < 3; k++) bad |= lam[(k + 1) % 3] + lam[(k + 2) % 3] < lam[k] - tol;
    if (bad)
        vt__builder_warn(c->b, "%s: link '%s': inertia not physically possible (principal moments %.6g, %.6g, %.6g): kept as given",
                         c->path, link, lam[0], lam[1], lam[2]);
}

static vt_status build(uctx *c, xmlNode *robot, int floating_base) {
    int nl = 0, nj = 0;
    for (xmlNode *x = robot->children; x; x = x->next) {
        if (is(x, "link")) nl++;
        else if (is(x, "joint")) nj++;
    }
    if (nl == 0) return fail_at(c, robot, "<robot> has no <link>");
    ulink *L = calloc((size_t)nl, sizeof *L);
    vt_name_map links = {0, 0, NULL}, joints = {0, 0, NULL};
    char **jname = calloc((size_t)nj + 1, sizeof *jname);
    const xmlNode **J = calloc((size_t)nj + 1, sizeof *J);
    int *jparent = calloc((size_t)nj + 1, sizeof(int)), *jchild = calloc((size_t)nj + 1, sizeof(int));
    vt_status st = VT_OK;
    if (!L || !J || !jparent || !jchild || !jname) { st = vt__fail(c->err, VT_E_NOMEM, "out of memory"); goto done; }
    int il = 0, ij = 0;
    for (xmlNode *x = robot->children; x && st == VT_OK; x = x->next) {
        if (x->type != XML_ELEMENT_NODE) continue;
        if (is(x, "link")) {
            char *nm = attr(x, "name");
            if (!nm || !nm[0]) { xmlFree(nm); st = fail_at(c, x, "<link> without a name"); break; }
            int twice = find_link(&links, L, nm);
            if (twice >= 0) {
                st = fail_at(c, x, "link '%s' defined twice (also line %ld)", nm, xmlGetLineNo(L[twice].node));
                xmlFree(nm);
                break;
            }
            L[il].name = nm;
            if (vt__map_add(&links, (const char *const *)&L[0].name, sizeof *L, il)) {
                st = vt__fail(c->err, VT_E_NOMEM, "out of memory");
                break;
            }
            L[il].node = x;
            L[il].parent_joint = -1;
            for (const xmlNode *y = x->children; y; y = y->next) {
                if (is(y, "visual")) ignore(c, IGN_VISUAL, L[il].name);
                else if (is(y, "collision")) ignore(c, IGN_COLLISION, L[il].name);
                else if (y->type == XML_ELEMENT_NODE && !is(y, "inertial")) ignore(c, IGN_OTHER, (const char *)y->name);
            }
            il++;
        } else if (is(x, "joint")) {
            J[ij++] = x;
        } else if (is(x, "transmission")) {
            char *nm = attr(x, "name");
            ignore(c, IGN_TRANSMISSION, nm ? nm : "transmission");
            xmlFree(nm);
        } else if (is(x, "material")) {
            /* a named colour for visuals */
        } else if (is(x, "sensor")) { /* URDF's sensor element (cameras, rays, ...) */
            char *nm = attr(x, "name");
            ignore(c, IGN_SENSOR, nm ? nm : "sensor");
            xmlFree(nm);
        } else if (is(x, "gazebo") && child(x, "sensor")) {
            ignore(c, IGN_SENSOR, "gazebo sensor");
        } else {
            ignore(c, IGN_OTHER, (const char *)x->name);
        }
    }
    if (st != VT_OK) goto done;
    /* joints: parent and child links, one parent per link */
    for (int j = 0; j < nj && st == VT_OK; j++) {
        char *nm = attr(J[j], "name"), *pl = NULL, *cl = NULL;
        const xmlNode *p = child(J[j], "parent"), *ch = child(J[j], "child");
        int twice = nm && nm[0] ? vt__map_find(&joints, (const char *const *)jname, sizeof *jname, nm) : -1;
        if (!nm || !nm[0]) st = fail_at(c, J[j], "<joint> without a name");
        else if (twice >= 0) st = fail_at(c, J[j], "joint '%s' defined twice (also line %ld)", nm, xmlGetLineNo(J[twice]));
        else if (!p || !(pl = attr(p, "link"))) st = fail_at(c, J[j], "joint '%s': missing <parent link=...>", nm);
        else if (!ch || !(cl = attr(ch, "link"))) st = fail_at(c, J[j], "joint '%s': missing <child link=...>", nm);
        else if ((jparent[j] = find_link(&links, L, pl)) < 0) st = fail_at(c, p, "joint '%s': parent link '%s' does not exist", nm, pl);
        else if ((jchild[j] = find_link(&links, L, cl)) < 0) st = fail_at(c, ch, "joint '%s': child link '%s' does not exist", nm, cl);
        else if (jchild[j] == jparent[j]) st = fail_at(c, ch, "joint '%s': link '%s' is both its parent and its child", nm, cl);
        else if (L[jchild[j]].parent_joint >= 0) {
            char *other = attr(J[L[jchild[j]].parent_joint], "name");
            st = fail_at(c, ch, "joint '%s': link '%s' already has a parent (joint '%s'): a link with two parents", nm, cl,
                         other ? other : "?");
            xmlFree(other);
        } else L[jchild[j]].parent_joint = j;
        if (st == VT_OK) {
            jname[j] = nm;
            nm = NULL;
            if (vt__map_add(&joints, (const char *const *)jname, sizeof *jname, j)) st = vt__fail(c->err, VT_E_NOMEM, "out of memory");
        }
        xmlFree(nm); xmlFree(pl); xmlFree(cl);
    }
    if (st != VT_OK) goto done;
    /* the root, and no cycle */
    int root = -1;
    for (int i = 0; i < nl && st == VT_OK; i++) {
        if (L[i].parent_joint >= 0) continue;
        if (root >= 0) st = fail_at(c, L[i].node, "links '%s' and '%s' are both roots (not connected by joints)", L[root].name, L[i].name);
        root = i;
    }
    if (st == VT_OK && root < 0) st = fail_at(c, robot, "no root link: the joints form a cycle");
    /* each link's path to the root walked once (linear time): 0 not seen, 1 on the path being
     * walked, 2 known to reach the root */
    unsigned char *seen = st == VT_OK ? calloc((size_t)nl, 1) : NULL;
    if (st == VT_OK && !seen) st = vt__fail(c->err, VT_E_NOMEM, "out of memory");
    for (int i = 0; i < nl && st == VT_OK; i++) {
        int k = i;
        while (!seen[k] && L[k].parent_joint >= 0) { seen[k] = 1; k = jparent[L[k].parent_joint]; }
        if (seen[k] == 1) st = fail_at(c, J[L[k].parent_joint], "the joints form a cycle through link '%s'", L[k].name);
        for (int r = i; st == VT_OK && seen[r] != 2;) { /* the walked path reaches the root */
            seen[r] = 2;
            if (L[r].parent_joint < 0) break;
            r = jparent[L[r].parent_joint];
        }
    }
    free(seen);
    if (st != VT_OK) goto done;
    /* A root link named "world" is the world frame itself (the ROS convention): its children hang
     * from the world. With a floating base its one child becomes the floating root, the free joint
     * taking the place (and origin) of the joint that fixed it. */
    int world_root = strcmp(L[root].name, "world") == 0, skip_joint = -1, float_link = root;
    if (floating_base && world_root) {
        int nch = 0;
        for (int j = 0; j < nj; j++)
            if (jparent[j] == root) { skip_joint = j; nch++; }
        if (nch != 1) { st = fail_at(c, L[root].node, "--floating-base: the root link 'world' has %d children (one is needed to float)", nch); goto done; }
        float_link = jchild[skip_joint];
    }
    if (floating_base) { /* a free joint to the world carries the root link */
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = L[float_link].name;
        d.joint_name = "root_joint";
        d.joint = VT_JOINT_FREE;
        d.parent = "world";
        d.q[3] = 1;
        if (skip_joint >= 0 && origin(c, J[skip_joint], d.origin_xyz, d.origin_rpy) < 0) { st = c->err->code; goto done; }
        if (inertial(c, &L[float_link], &d) < 0) { st = c->err->code; goto done; }
        check_inertia(c, L[float_link].name, &d);
        if (vt__builder_add_body_at(c->b, &d, "root_joint", c->err) < 0) { st = c->err->code; goto done; }
    }
    int nmassless = 0;
    char massless[300] = "";
    for (int j = 0; j < nj && st == VT_OK; j++) {
        if (j == skip_joint) continue;
        const xmlNode *x = J[j];
        char *nm = attr(x, "name"), *type = attr(x, "type");
        const ulink *cl = &L[jchild[j]], *pl = &L[jparent[j]];
        vt_body_desc d;
        vt_body_desc_init(&d);
        d.name = cl->name;
        d.joint_name = nm;
        d.parent = (jparent[j] == root && (!floating_base || world_root)) ? "world" : pl->name;
        d.axis[0] = 1; d.axis[1] = 0; d.axis[2] = 0; /* URDF's default axis */
        if (!type) { st = fail_at(c, x, "joint '%s': missing type", nm); goto next; }
        if (!strcmp(type, "revolute") || !strcmp(type, "continuous")) d.joint = VT_JOINT_REVOLUTE;
        else if (!strcmp(type, "prismatic")) d.joint = VT_JOINT_PRISMATIC;
        else if (!strcmp(type, "fixed")) d.joint = VT_JOINT_FIXED;
        else if (!strcmp(type, "floating")) { d.joint = VT_JOINT_FREE; d.q[3] = 1; }
        else if (!strcmp(type, "planar")) d.joint = VT_JOINT_COMPOUND;
        else { st = fail_at(c, x, "joint '%s': unknown type '%s'", nm, type); goto next; }
        if (origin(c, x, d.origin_xyz, d.origin_rpy) < 0) { st = c->err->code; goto next; }
        const xmlNode *ax = child(x, "axis");
        if (ax && numbers(c, ax, "xyz", d.axis, 3) < 0) { st = c->err->code; goto next; }
        if (d.joint != VT_JOINT_FIXED && d.joint != VT_JOINT_FREE && d.axis[0] == 0 && d.axis[1] == 0 && d.axis[2] == 0) {
            st = fail_at(c, ax, "joint '%s': zero axis", nm);
            goto next;
        }
        if (d.joint == VT_JOINT_COMPOUND) { /* planar about the axis: two translations across it, a rotation about it */
            double a[3], e[3] = {1, 0, 0}, u[3], w[3];
            vt__unit3(d.axis, a);
            if (fabs(a[0]) > 0.9) { e[0] = 0; e[1] = 1; }
            v3_cross(a, e, u);
            double un = sqrt(v3_dot(u, u));
            for (int k = 0; k < 3; k++) u[k] /= un;
            v3_cross(a, u, w);
            d.nprim = 3;
            d.prim_kind[0] = VT_PRIM_TRANSLATION; memcpy(d.prim_axis[0], u, sizeof u);
            d.prim_kind[1] = VT_PRIM_TRANSLATION; memcpy(d.prim_axis[1], w, sizeof w);
            d.prim_kind[2] = VT_PRIM_ROTATION; memcpy(d.prim_axis[2], a, sizeof a);
        }
        const xmlNode *dyn = child(x, "dynamics");
        if (dyn) {
            double damping = 0, friction = 0;
            if (numbers(c, dyn, "damping", &damping, 1) < 0 || numbers(c, dyn, "friction", &friction, 1) < 0) { st = c->err->code; goto next; }
            if (damping < 0) { st = fail_at(c, dyn, "joint '%s': negative damping", nm); goto next; }
            if (d.joint != VT_JOINT_FREE && d.joint != VT_JOINT_FIXED)
                for (int k = 0; k < vt_joint_type_nv(d.joint, d.nprim); k++) d.spring_d[k] = damping;
            if (friction != 0) ignore(c, IGN_FRICTION, nm);
        }
        for (const xmlNode *y = x->children; y; y = y->next) {
            if (is(y, "limit") || is(y, "safety_controller")) ignore(c, IGN_LIMIT, nm);
            else if (is(y, "mimic")) ignore(c, IGN_MIMIC, nm);
            else if (y->type == XML_ELEMENT_NODE && !is(y, "parent") && !is(y, "child") && !is(y, "origin") &&
                     !is(y, "axis") && !is(y, "dynamics"))
                ignore(c, IGN_OTHER, (const char *)y->name);
        }
        if (inertial(c, cl, &d) < 0) { st = c->err->code; goto next; }
        check_inertia(c, cl->name, &d);
        if (d.mass == 0 && d.joint != VT_JOINT_FIXED) {
            nmassless++;
            size_t len = strlen(massless);
            if (len < sizeof massless - 40) snprintf(massless + len, sizeof massless - len, "%s%s", len ? ", " : "", cl->name);
        }
        {
            char where[256];
            snprintf(where, sizeof where, "%s:%ld: joint '%s'", c->path, xmlGetLineNo(x), nm);
            if (vt__builder_add_body_at(c->b, &d, where, c->err) < 0) st = c->err->code;
        }
    next:
        xmlFree(nm);
        xmlFree(type);
    }
    /* a scene has at least one body (scene-format.md): a lone fixed root link moves nothing */
    if (st == VT_OK && c->b->nbodies == 0)
        st = fail_at(c, robot, "the robot has no joint: nothing moves (--floating-base makes the root link '%s' free)",
                     L[root].name);
    if (nmassless)
        vt__builder_warn(c->b, "%s: %d massless moving link%s (%s): accepted; forward dynamics needs mass in their subtrees",
                         c->path, nmassless, nmassless == 1 ? "" : "s", massless);
    for (int k = 0; k < 8; k++)
        if (c->nign[k])
            vt__builder_warn(c->b, "%s: ignored %s (%d: %s)", c->path, ign_kind[k], c->nign[k], c->ign_names[k]);
done:
    if (L)
        for (int i = 0; i < nl; i++) xmlFree(L[i].name);
    if (jname)
        for (int j = 0; j < nj; j++) xmlFree(jname[j]);
    free(L); free(J); free(jparent); free(jchild); free(jname);
    free(links.slot); free(joints.slot);
    return st;
}

/* the first error libxml2 meets (its last one is often only "premature end of data") */
typedef struct {
    int have, line;
    char msg[300];
} first_error;

static void keep_first(void *user, xmlErrorPtr e) {
    first_error *f = user;
    if (f->have || !e || e->level < XML_ERR_ERROR) return;
    f->have = 1;
    f->line = e->line;
    snprintf(f->msg, sizeof f->msg, "%s", e->message ? e->message : "");
    size_t n = strlen(f->msg);
    while (n && (f->msg[n - 1] == '\n' || f->msg[n - 1] == ' ')) f->msg[--n] = 0;
}

vt_status vt_urdf_load(const char *path, int floating_base, vt_builder **out, vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (out) *out = NULL;
    if (!path || !out) return vt__fail(err, VT_E_INPUT, "vt_urdf_load: NULL %s", path ? "out" : "path");
    size_t len = 0;
    char *text = vt__read_file(path, &len, err);
    if (!text) return err->code;
    vt_status st = vt_urdf_parse(text, len, path, floating_base, out, err);
    free(text);
    return st;
}

vt_status vt_urdf_parse(const char *text, size_t len, const char *source, int floating_base, vt_builder **out,
                        vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    if (out) *out = NULL;
    if (!text || !out) return vt__fail(err, VT_E_INPUT, "vt_urdf_parse: NULL %s", text ? "out" : "text");
    const char *path = source ? source : "<urdf>";
    if (len > (size_t)VT_MAX_INPUT_BYTES)
        return vt__fail(err, VT_E_INPUT, "%s: larger than %ld MiB (the limit for an input file)", path, VT_MAX_INPUT_BYTES >> 20);
    /* No DTD at all: URDF has none, and an entity declared in one and repeated inside an attribute
     * makes reading that attribute quadratic in libxml2 (a 22 KB file took 38 s). Looked for in the
     * text first, to name the line; a document in an encoding this scan cannot read is caught after
     * parsing, by its internal subset. */
    for (const char *p = text; (p = memchr(p, '<', len - (size_t)(p - text))); p++) {
        const size_t left = len - (size_t)(p - text);
        if (!(left >= 9 && !memcmp(p, "<!DOCTYPE", 9)) && !(left >= 8 && !memcmp(p, "<!ENTITY", 8))) continue;
        long line = 1;
        for (const char *q = text; q < p; q++) line += *q == '\n';
        return vt__fail(err, VT_E_INPUT, "%s:%ld: a document type declaration (%.*s): URDF files have none, "
                        "and vtdyn reads no DTD or entity", path, line, p[2] == 'D' ? 9 : 8, p);
    }
    xmlParserCtxtPtr ctx = xmlNewParserCtxt();
    if (!ctx) return vt__fail(err, VT_E_NOMEM, "out of memory");
    /* libxml2's error handlers are per thread: capture the first error, then restore */
    first_error fe = {0, 0, ""};
    xmlSetStructuredErrorFunc(&fe, keep_first);
    xmlDocPtr doc = len > (size_t)INT_MAX ? NULL
                  : xmlCtxtReadMemory(ctx, text, (int)len, path, NULL, XML_PARSE_NONET | XML_PARSE_NOERROR | XML_PARSE_NOWARNING);
    xmlSetStructuredErrorFunc(NULL, NULL);
    if (doc && (doc->intSubset || doc->extSubset)) {
        xmlFreeDoc(doc);
        xmlFreeParserCtxt(ctx);
        return vt__fail(err, VT_E_INPUT, "%s: a document type declaration: URDF files have none, and vtdyn reads no DTD or entity",
                        path);
    }
    if (!doc) {
        const xmlError *e = xmlCtxtGetLastError(ctx);
        vt_status st;
        if (fe.have) st = vt__fail(err, VT_E_INPUT, "%s:%d: malformed XML: %s", path, fe.line, fe.msg);
        else st = vt__fail(err, VT_E_INPUT, "%s:%d: malformed XML", path, e ? e->line : 0);
        xmlFreeParserCtxt(ctx);
        return st;
    }
    xmlNode *root = xmlDocGetRootElement(doc);
    vt_builder *b = vt_builder_create();
    uctx c;
    memset(&c, 0, sizeof c);
    c.path = path;
    c.err = err;
    c.b = b;
    vt_status st = VT_OK;
    if (!b) st = vt__fail(err, VT_E_NOMEM, "out of memory");
    else if (!root || !is(root, "robot")) st = fail_at(&c, root, "the document is not a <robot>");
    else {
        b->lenient = 1;
        char *nm = attr(root, "name");
        if (nm) vt_builder_set_name(b, nm);
        xmlFree(nm);
        st = build(&c, root, floating_base);
        b->lenient = 0;
    }
    xmlFreeDoc(doc);
    xmlFreeParserCtxt(ctx);
    if (st != VT_OK) {
        vt_builder_free(b);
        return st;
    }
    *out = b;
    return VT_OK;
}
