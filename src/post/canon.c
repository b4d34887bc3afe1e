/* canon.c — plan operations lowered to the canonical move stream (canon.h): tool matching, 3+2
 * indexing (machfile_solve_index), grouping, clearance rules, step-down passes, drilling. */
#include "post/rest.h"
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (180.0 / M_PI)

void canon_opts_default(canon_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->rotary = 1;
    o->tool_tol_mm = 0.05;
    o->merge_tol_mm = 1e-4;
    o->angle_tol_deg = 0.5;
    o->ramp_deg = CANON_RAMP_DEG;
    o->rest = 1;
    o->light = 1;
}

void canon_free(canon_prog_t *prog)
{
    for (int i = 0; i < prog->n; i++)
        free(prog->m[i].text);
    free(prog->m);
    free(prog->planes);
    free(prog->ops);
    memset(prog, 0, sizeof *prog);
}

/* ---- geometry -------------------------------------------------------------------------- */

/* The set-up frame of a plan's stock (workcell_frame_init). A plan's stock size is positive
 * and the work zero finite (both validated when read), so the frame always exists. */
static void frame_of(const plan_t *plan, const machfile_t *m, const double wz[3],
                     workcell_frame_t *f)
{
    double size[3];
    plan_stock_size_mm(plan, size);
    if (workcell_frame_init(f, m, size, wz) < 0)
        memset(f, 0, sizeof *f);
}

double canon_index_height(const plan_t *plan, const machfile_t *mach, const double wz[3])
{
    workcell_frame_t f;
    frame_of(plan, mach, wz, &f);
    return workcell_index_height(&f, mach);
}

double canon_rapid_height(const plan_t *plan, const machfile_t *mach, const double wz[3],
                          double a_deg, double b_deg)
{
    workcell_frame_t f;
    frame_of(plan, mach, wz, &f);
    return workcell_rapid_height(&f, mach, a_deg, b_deg);
}

void canon_plan_to_work(const plan_t *plan, const machfile_t *mach, const double wz[3],
                        double a_deg, double b_deg, double phi, const double q[3], double w[3])
{
    /* Rt = Rz(phi)·R, so Rt p = Rz(phi) q for the plan's q = R p: w = Rz(phi) q + P + Rt(c0 − P). */
    workcell_frame_t f;
    double Rt[9], zero[3] = {0, 0, 0}, d[3];
    frame_of(plan, mach, wz, &f);
    machfile_table_rotation(mach, a_deg, b_deg, Rt);
    workcell_frame_place(&f, Rt, zero, d);
    double c = cos(phi), s = sin(phi);
    w[0] = c * q[0] - s * q[1] + d[0];
    w[1] = s * q[0] + c * q[1] + d[1];
    w[2] = q[2] + d[2];
}

void canon_work_to_plane(const canon_plane_t *pl, const double w[3], double q[3])
{
    /* The inverse of w = Rz(phi) q + d (canon_plan_to_work): a rigid map, so rapid heights,
     * arcs and canned-cycle planes keep their meaning in the plane's coordinates. */
    const double c = cos(pl->phi), s = sin(pl->phi);
    const double v[3] = {w[0] - pl->d[0], w[1] - pl->d[1], w[2] - pl->d[2]};
    q[0] = c * v[0] + s * v[1];
    q[1] = -s * v[0] + c * v[1];
    q[2] = v[2];
}

/* The tilted plane of an operation: origin c0 (the part centre: the plan rotates the part about
 * it, machining-model.md), axes E = R^T, and where the table puts the origin. */
static void plane_setup(const plan_t *plan, const machfile_t *m, const double wz[3],
                        const double R[9], const double ab[2], double phi, int setup,
                        canon_plane_t *pl)
{
    workcell_frame_t f;
    double Rt[9], zero[3] = {0, 0, 0};
    memset(pl, 0, sizeof *pl);
    frame_of(plan, m, wz, &f);
    memcpy(pl->origin, f.c0, sizeof pl->origin);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            pl->E[3 * i + j] = R[3 * j + i];
    machfile_table_rotation(m, ab[0], ab[1], Rt);
    workcell_frame_place(&f, Rt, zero, pl->d);
    pl->phi = phi;
    pl->ab[0] = ab[0], pl->ab[1] = ab[1];
    /* A manual set-up has no table angles the controller knows of: those ops stay DWO. */
    pl->tilted = !setup && (fabs(ab[0]) > 1e-9 || fabs(ab[1]) > 1e-9 || fabs(phi) > 1e-12);
}

/* ---- orientation snapping (canon_snap_plan) --------------------------------------------- */

/* sin and cos of a multiple of 90 degrees exactly, else from the radians. */
static void sincos_deg(double deg, double *s, double *c)
{
    const double k = deg / 90;
    if (k == floor(k)) {
        static const double S[4] = {0, 1, 0, -1}, C[4] = {1, 0, -1, 0};
        const int i = (int)(((long)k % 4 + 4) % 4);
        *s = S[i], *c = C[i];
        return;
    }
    *s = sin(deg / DEG), *c = cos(deg / DEG);
}

/* The tool direction d = R^T e_z of R = Ry(ty)·Rx(tx) (degrees): the third row of R. */
static void angles_dir(double tx, double ty, double d[3])
{
    double sx, cx, sy, cy;
    sincos_deg(tx, &sx, &cx);
    sincos_deg(ty, &sy, &cy);
    d[0] = -sy, d[1] = cy * sx, d[2] = cy * cx;
}

/* Plan angles (degrees) of a direction: theta_y in [-90, 90], theta_x in (-180, 180]. */
static void dir_angles(const double d[3], double *tx, double *ty)
{
    *ty = asin(fmax(-1, fmin(1, -d[0]))) * DEG;
    *tx = atan2(d[1], d[2]) * DEG;
    if (*tx <= -180)
        *tx += 360;
}

/* The angle between two unit vectors, degrees (atan2: exact for small angles too). */
static double dir_angle(const double a[3], const double b[3])
{
    const double c[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                         a[0] * b[1] - a[1] * b[0]};
    return atan2(sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]),
                 a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * DEG;
}

static double snap90(double a, double tol)
{
    const double k = 90 * round(a / 90);
    return fabs(a - k) <= tol ? k : a;
}

/* Step 1 of canon_snap_plan: plan angles within tol of 0, ±90, 180 become exact. */
static void snap_dir(double d[3], double tol)
{
    double tx, ty;
    dir_angles(d, &tx, &ty);
    double sy = snap90(ty, tol), sx = fabs(sy) == 90 ? 0 : snap90(tx, tol);
    if (sx == -180)
        sx = 180;
    if (sx != tx || sy != ty || fabs(sy) == 90)
        angles_dir(sx, sy, d);
}

static void unit(double v[3])
{
    const double L = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (L > 0)
        v[0] /= L, v[1] /= L, v[2] /= L;
}

typedef struct {
    double sum[3]; /* sum of the members' unit directions */
    double d[3];   /* the snapped mean direction */
    int alive;
} snap_cl_t;

static void cluster_centre(snap_cl_t *c, double tol)
{
    memcpy(c->d, c->sum, sizeof c->d);
    unit(c->d);
    snap_dir(c->d, tol);
}

#define CANON_HOLE_SNAP_DEG 0.005 /* a hole op turns at most this far (0.004 mm over 50 mm) */
int canon_snap_plan(plan_t *p, double tol_deg)
{
    if (!(tol_deg >= 0 && tol_deg <= 45))
        return cnc_error_set(CNC_EINVAL, "angle tolerance must be in 0..45 degrees, not %g",
                             tol_deg);
    const double tol = fmax(tol_deg, CANON_MIN_ANGLE_TOL);
    const int n = p->n_ops;
    if (n == 0)
        return 0;
    snap_cl_t *cl = cnc_calloc((size_t)n, sizeof *cl);
    int *memb = cnc_calloc((size_t)n, sizeof *memb);
    if (!cl || !memb) {
        free(cl);
        free(memb);
        return CNC_ENOMEM;
    }
    /* Leader clustering in plan order (each direction joins the nearest centre within tol),
     * then merge centres until no two are within tol (merging moves a centre). */
    int nc = 0;
    for (int i = 0; i < n; i++) {
        double d[3] = {p->ops[i].R[6], p->ops[i].R[7], p->ops[i].R[8]};
        unit(d);
        snap_dir(d, tol);
        int best = -1;
        double bd = INFINITY;
        for (int k = 0; k < nc; k++) {
            const double a = dir_angle(d, cl[k].d);
            if (a <= tol && a < bd)
                bd = a, best = k;
        }
        if (best < 0) {
            best = nc++;
            cl[best].alive = 1;
        }
        for (int a = 0; a < 3; a++)
            cl[best].sum[a] += d[a];
        cluster_centre(&cl[best], tol);
        memb[i] = best;
    }
    /* Merge scans (a centre moves when it takes another in), until a scan merges nothing;
     * into[k]: the cluster k was merged into (-1: alive). */
    int *into = cnc_calloc((size_t)nc, sizeof *into);
    if (!into) {
        free(cl);
        free(memb);
        return CNC_ENOMEM;
    }
    for (int k = 0; k < nc; k++)
        into[k] = -1;
    for (int merged = 1; merged;) {
        merged = 0;
        for (int i = 0; i < nc; i++)
            for (int j = i + 1; j < nc && cl[i].alive; j++) {
                if (!cl[j].alive || dir_angle(cl[i].d, cl[j].d) > tol)
                    continue;
                for (int a = 0; a < 3; a++)
                    cl[i].sum[a] += cl[j].sum[a];
                cl[j].alive = 0;
                into[j] = i;
                cluster_centre(&cl[i], tol);
                merged = 1;
            }
    }
    for (int i = 0; i < n; i++)
        while (into[memb[i]] >= 0)
            memb[i] = into[memb[i]];
    free(into);
    int changed = 0;
    for (int i = 0; i < n; i++) {
        machine_op_t *op = &p->ops[i];
        const double *dn = cl[memb[i]].d;
        const double d0[3] = {op->R[6], op->R[7], op->R[8]};
        /* Merging moves a centre, so a chain of close directions could drag a member farther
         * than the tolerance: such a member keeps its own (axis-snapped) direction instead, so
         * that no operation is ever turned by more than the tolerance plus the axis snap. */
        double ds[3] = {d0[0], d0[1], d0[2]};
        unit(ds);
        snap_dir(ds, tol);
        if (dir_angle(ds, dn) > tol * (1 + 1e-9))
            dn = ds;
        if (fabs(dn[0] - d0[0]) + fabs(dn[1] - d0[1]) + fabs(dn[2] - d0[2]) < 1e-12)
            continue; /* already there: untouched */
        /* A hole's operation was checked on the hole's own axis (rough_holes.c): turning it
         * by up to the tolerance would tilt a drill off that axis or a mill into the wall
         * (0.5 degree is 0.44 mm over 50 mm), so it moves only within the finder's own
         * precision and otherwise keeps its exact axis as an orientation of its own. */
        if (op->phase == MACHINE_PHASE_HOLES && dir_angle(ds, d0) > CANON_HOLE_SNAP_DEG &&
            dir_angle(dn, d0) > CANON_HOLE_SNAP_DEG)
            continue;
        if (op->phase == MACHINE_PHASE_HOLES && dir_angle(dn, d0) > CANON_HOLE_SNAP_DEG)
            dn = ds; /* the exact axis it is within the finder's precision of */
        /* The representation of dn nearest the old angles: (tx, ty) or (tx + 180, 180 - ty),
         * each within 180 degrees of the old; theta_y = ±90 leaves theta_x free (kept). */
        const double ox = op->theta[0] * DEG, oy = op->theta[1] * DEG;
        double tx, ty;
        dir_angles(dn, &tx, &ty);
        tx = snap90(tx, 1e-9), ty = snap90(ty, 1e-9);
        double cand[2][2] = {{tx, ty}, {tx + 180, 180 - ty}}, bx = ox, by = oy, bc = INFINITY;
        for (int c = 0; c < 2; c++) {
            double x = fabs(ty) == 90 ? ox : cand[c][0], y = cand[c][1];
            x = ox + remainder(x - ox, 360.0);
            y = oy + remainder(y - oy, 360.0);
            const double cost = fabs(x - ox) + fabs(y - oy);
            if (cost < bc - 1e-12)
                bc = cost, bx = x, by = y;
        }
        double Ro[9], M[9];
        memcpy(Ro, op->R, sizeof Ro);
        if (dir_angle(dn, d0) > 1e-6) /* turned: an engagement proved on the old axis is void */
            op->ae_max = 0;
        op->theta[0] = bx / DEG;
        op->theta[1] = by / DEG;
        machine_op_update_rotation(op);
        /* q_new = R_new p = R_new R_old^T q_old */
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                M[3 * r + c] = op->R[3 * r] * Ro[3 * c] + op->R[3 * r + 1] * Ro[3 * c + 1] +
                               op->R[3 * r + 2] * Ro[3 * c + 2];
        double zmax = -INFINITY;
        for (int k = 0; k < op->n_path; k++) {
            const double q[3] = {op->path[2 * k], op->path[2 * k + 1], op->depth}, *m = M;
            op->path[2 * k] = m[0] * q[0] + m[1] * q[1] + m[2] * q[2];
            op->path[2 * k + 1] = m[3] * q[0] + m[4] * q[1] + m[5] * q[2];
            zmax = fmax(zmax, m[6] * q[0] + m[7] * q[1] + m[8] * q[2]);
        }
        if (op->n_path > 0)
            op->depth = zmax;
        changed++;
    }
    free(cl);
    free(memb);
    return changed;
}

/* ---- arc fitting ----------------------------------------------------------------------- */

/* The circle through a, b, c; 0 when they are (nearly) collinear. dir: +1 when a → b → c turns
 * counter-clockwise. */
static int circle3(const double *a, const double *b, const double *c, double o[2], double *r,
                   int *dir)
{
    const double bx = b[0] - a[0], by = b[1] - a[1], cx = c[0] - a[0], cy = c[1] - a[1];
    const double den = 2 * (bx * cy - by * cx);
    const double b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
    if (fabs(den) <= 1e-12 * (b2 + c2))
        return 0;
    const double ux = (cy * b2 - by * c2) / den, uy = (bx * c2 - cx * b2) / den;
    o[0] = a[0] + ux, o[1] = a[1] + uy;
    *r = hypot(ux, uy);
    *dir = den > 0 ? 1 : -1;
    return 1;
}

#define ARC_MAX_R 5000.0              /* mm: beyond this a run is as good as straight */
#define ARC_MAX_SWEEP (350.0 / DEG)   /* keeps IJK arcs clear of the full-circle ambiguity */

/* Does one arc from point i to point j (through the circle of i, the middle point and j) stay
 * within tol of every segment between them? */
static int arc_run_ok(const double *xy, int i, int j, double tol, double c[2], int *dir)
{
    double r;
    const int mid = (i + j) / 2;
    if (!circle3(xy + 2 * i, xy + 2 * mid, xy + 2 * j, c, &r, dir) || r > ARC_MAX_R)
        return 0;
    double sweep = 0, e_prev = 0; /* point i is on the circle by construction */
    for (int k = i + 1; k <= j; k++) {
        const double ux = xy[2 * (k - 1)] - c[0], uy = xy[2 * (k - 1) + 1] - c[1];
        const double vx = xy[2 * k] - c[0], vy = xy[2 * k + 1] - c[1];
        const double e = fabs(hypot(vx, vy) - r);
        /* the turn from k-1 to k, counted in the arc's direction: must go forward, < 180° */
        const double dth = *dir * atan2(ux * vy - uy * vx, ux * vx + uy * vy);
        if (!(dth > 0))
            return 0;
        /* A chord point is at most the larger end error plus the sagitta r(1 − cos(dθ/2)) from
         * the arc, and its angle lies inside the arc's: the whole segment is within tol. */
        if (fmax(e, e_prev) + r * (1 - cos(0.5 * dth)) > tol)
            return 0;
        sweep += dth;
        e_prev = e;
    }
    return sweep < ARC_MAX_SWEEP;
}

int canon_fit_arcs(const double *xy, int n, double tol, canon_seg_t *seg)
{
    int ns = 0, i = 0;
    while (i < n - 1) {
        int best = -1, bdir = 0;
        double bc[2] = {0, 0};
        /* Greedy: grow the run while one arc still fits (O(L²) for a run of L points). */
        for (int j = i + 2; j < n; j++) {
            double c[2];
            int dir;
            if (!arc_run_ok(xy, i, j, tol, c, &dir))
                break;
            best = j, bdir = dir, bc[0] = c[0], bc[1] = c[1];
        }
        if (best < 0) {
            seg[ns++] = (canon_seg_t){.end = i + 1, .dir = 0};
            i++;
        } else {
            seg[ns++] = (canon_seg_t){.end = best, .dir = bdir, .c = {bc[0], bc[1]}};
            i = best;
        }
    }
    return ns;
}

/* ---- the stream ------------------------------------------------------------------------ */

typedef struct {
    canon_prog_t *p;
    double st[5];   /* current x y z a b; z = NAN at the machine top (after G53 Z0) */
    int tool;       /* current tool (index into p->tools), -1 none */
    int spindle, coolant;
    int setup;      /* the set-up the moves belong to */
} em_t;

static canon_move_t *push(em_t *e, canon_kind_t k, int op)
{
    canon_prog_t *p = e->p;
    if (p->n == p->cap) {
        int nc = p->cap ? 2 * p->cap : 256;
        canon_move_t *m = cnc_realloc(p->m, (size_t)nc, sizeof *m);
        if (!m)
            return NULL;
        p->m = m;
        p->cap = nc;
    }
    canon_move_t *m = &p->m[p->n++];
    memset(m, 0, sizeof *m);
    m->kind = k;
    m->op = op;
    m->setup = e->setup;
    memcpy(m->p, e->st, sizeof m->p);
    return m;
}

static int push_text(em_t *e, canon_kind_t k, int op, const char *text)
{
    canon_move_t *m = push(e, k, op);
    if (!m || !(m->text = cnc_calloc(strlen(text) + 1, 1)))
        return CNC_ENOMEM;
    strcpy(m->text, text);
    return 0;
}

static int move_to(em_t *e, canon_kind_t k, int op, double x, double y, double z, double f)
{
    e->st[0] = x, e->st[1] = y, e->st[2] = z;
    canon_move_t *m = push(e, k, op);
    if (!m)
        return CNC_ENOMEM;
    m->f = f;
    return 0;
}

typedef struct {
    int op, tool, group;
    int phase;      /* MACHINE_PHASE_*: kept in order within a set-up */
    int setup;      /* 1 or 2 (the hand flip) */
    int manual;     /* a manual set-up stop turns the part (--manual-setup) */
    int ae_ok;      /* the engagement its planner proved (machine_op_t.ae_max, judged on the
                       stock the plan's operations before it leave) holds in the program: each
                       of those the program runs after it cuts apart from it (op_box), and
                       more removed before only lowers an engagement */
    double ab[2], phi;
} opinfo_t;

/* Drop points that lie on the segment between their neighbours (within tol) and repeats: the
 * cutter sweeps the same volume (machining-model.md: the sweep is the union over segments). */
static int merge_collinear(double *xy, int n, double tol)
{
    int k = 0;
    for (int i = 0; i < n; i++) {
        double x = xy[2 * i], y = xy[2 * i + 1];
        if (k > 0 && fabs(x - xy[2 * (k - 1)]) <= tol && fabs(y - xy[2 * (k - 1) + 1]) <= tol)
            continue;
        if (k >= 2) {
            double ax = xy[2 * (k - 2)], ay = xy[2 * (k - 2) + 1];
            double bx = xy[2 * (k - 1)], by = xy[2 * (k - 1) + 1];
            double dx = x - ax, dy = y - ay, L = hypot(dx, dy);
            double dist = L > 0 ? fabs((bx - ax) * dy - (by - ay) * dx) / L : hypot(bx - ax, by - ay);
            double fwd = (bx - ax) * (x - bx) + (by - ay) * (y - by);
            if (dist <= tol && fwd >= 0)
                k--; /* b is on [a, c]: replace it by c */
        }
        xy[2 * k] = x, xy[2 * k + 1] = y;
        k++;
    }
    return k;
}

static int check_limits(const machfile_t *m, int op, const double w[3])
{
    static const char ax[] = "XYZ";
    for (int a = 0; a < 3; a++)
        if (w[a] < m->lim[a][0] - 1e-9 || w[a] > m->lim[a][1] + 1e-9)
            return cnc_error_set(CNC_EINVAL,
                                 "operation %d: %c=%.6g mm is outside %s's %c travel (%g..%g mm "
                                 "from the work zero)",
                                 op, ax[a], w[a], m->name, ax[a], m->lim[a][0], m->lim[a][1]);
    return 0;
}

static int same_ab(const double a[2], const double b[2])
{
    return fabs(a[0] - b[0]) < 1e-6 && fabs(a[1] - b[1]) < 1e-6;
}

/* Index moves and tool changes when the ops run in order `ord`. */
static void count_changes(const opinfo_t *oi, const int *ord, int n, int *idx, int *tc)
{
    double ab[2] = {0, 0};
    int tool = -1;
    *idx = *tc = 0;
    int setup = 1;
    for (int i = 0; i < n; i++) {
        const opinfo_t *o = &oi[ord[i]];
        if (o->setup != setup) { /* the table goes back to 0 0 for the hand flip */
            ab[0] = ab[1] = 0;
            setup = o->setup;
        }
        if (!same_ab(o->ab, ab))
            (*idx)++;
        if (o->tool != tool)
            (*tc)++;
        memcpy(ab, o->ab, sizeof ab);
        tool = o->tool;
    }
}

static int tool_slot(canon_prog_t *p, const tool_t *t)
{
    for (int i = 0; i < p->n_tools; i++)
        if (p->tools[i].number == t->number)
            return i;
    if (p->n_tools == (int)(sizeof p->tools / sizeof p->tools[0]))
        return cnc_error_set(CNC_EINVAL, "more than %d different tools in one program",
                             (int)(sizeof p->tools / sizeof p->tools[0]));
    p->tools[p->n_tools] = *t;
    return p->n_tools++;
}

/* Order ops so that each orientation is visited once per block (fewest index moves), choosing
 * greedily the next orientation and the tool order inside it to save tool changes: the next
 * group is the first (in order of first appearance) that uses the current tool, else the first
 * left; inside a group the current tool goes first, the others follow in order of first
 * appearance; the finishing passes keep the plan's order inside a group. The blocks are
 * set-up 1 then set-up 2 (one flip), and within a set-up the planning phases in order
 * (machine.h): the holes and the finishing passes were judged on the stock the
 * earlier phases leave, so none of them may run before those. The carved part does not depend
 * on the order (eq. 9 takes a max); the load on the tool does. */
static int group_order(const opinfo_t *oi, int n, int *ord)
{
    int n_groups = 0, n_tools = 0;
    for (int i = 0; i < n; i++) {
        n_groups = oi[i].group + 1 > n_groups ? oi[i].group + 1 : n_groups;
        n_tools = oi[i].tool + 1 > n_tools ? oi[i].tool + 1 : n_tools;
    }
    char *done = cnc_calloc((size_t)n_groups + 1, 1);
    int *tl = cnc_calloc((size_t)n_tools + 1, sizeof *tl);
    if (!done || !tl) {
        free(done);
        free(tl);
        return CNC_ENOMEM;
    }
    int cur = -1, k = 0;
    for (int su = 1; su <= 2; su++)
        for (int ph = 0; ph <= MACHINE_PHASE_MAX; ph++) {
            memset(done, 0, (size_t)n_groups + 1);
#define IN_BLOCK(i) (oi[i].setup == su && oi[i].phase == ph)
            for (;;) {
                int g = -1;
                /* the finishing passes' orientations in the plan's order too: they share the
                 * in-process stock the finishing stage carved (finish.c) */
                for (int i = 0; i < n && g < 0 && ph != MACHINE_PHASE_FINISH; i++)
                    if (IN_BLOCK(i) && !done[oi[i].group] && oi[i].tool == cur)
                        g = oi[i].group;
                for (int i = 0; i < n && g < 0; i++)
                    if (IN_BLOCK(i) && !done[oi[i].group])
                        g = oi[i].group;
                if (g < 0)
                    break;
                done[g] = 1;
                if (ph == MACHINE_PHASE_FINISH) {
                    /* the finishing passes in the plan's order: a pass takes what the passes
                     * before it left, level by level and mill by mill (finish.c), so a smaller
                     * mill run before a larger one would take the whole margin and leave the
                     * larger cutting air; the proofs (ae_max) also hold only in that order */
                    for (int i = 0; i < n; i++)
                        if (IN_BLOCK(i) && oi[i].group == g)
                            ord[k++] = i, cur = oi[i].tool;
                    continue;
                }
                int nr = 0;
                for (int i = 0; i < n; i++)
                    if (IN_BLOCK(i) && oi[i].group == g && oi[i].tool == cur) {
                        tl[nr++] = cur;
                        break;
                    }
                for (int i = 0; i < n; i++) {
                    if (!IN_BLOCK(i) || oi[i].group != g)
                        continue;
                    int seen = 0;
                    for (int j = 0; j < nr; j++)
                        seen |= tl[j] == oi[i].tool;
                    if (!seen)
                        tl[nr++] = oi[i].tool;
                }
                for (int r = 0; r < nr; r++)
                    for (int i = 0; i < n; i++)
                        if (IN_BLOCK(i) && oi[i].group == g && oi[i].tool == tl[r])
                            ord[k++] = i; /* plan order inside (group, tool) */
                cur = tl[nr - 1];
            }
#undef IN_BLOCK
        }
    free(done);
    free(tl);
    return k == n ? 0 : cnc_error_set(CNC_EINTERNAL, "grouping lost operations");
}

/* Coolant off, spindle off, then the tool to the machine's Z top (G53 Z0): what comes before
 * a tool change and a hand set-up alike. */
static int stop_and_home(em_t *e)
{
    canon_move_t *mv;
    if (e->coolant) {
        if (!(mv = push(e, CANON_COOLANT, -1)))
            return CNC_ENOMEM;
        mv->on = e->coolant = 0;
    }
    if (e->spindle) {
        if (!(mv = push(e, CANON_SPINDLE, -1)))
            return CNC_ENOMEM;
        mv->s = e->spindle = 0;
    }
    e->st[2] = NAN;
    if (!push(e, CANON_HOME_Z, -1))
        return CNC_ENOMEM;
    return 0;
}

static int emit_tool_change(em_t *e, int slot)
{
    /* retract (G53 Z0), M9, M5, T M6, G43 H, S M3, M8 (docs/posts.md "What the program does",
     * item 1). */
    canon_move_t *mv;
    CNC_TRY(stop_and_home(e));
    if (!(mv = push(e, CANON_TOOL_CHANGE, -1)))
        return CNC_ENOMEM;
    mv->tool = slot;
    e->tool = slot;
    const tool_t *t = &e->p->tools[slot];
    if (!(mv = push(e, CANON_SPINDLE, -1)))
        return CNC_ENOMEM;
    mv->s = t->rpm;
    e->spindle = t->rpm > 0;
    if (!(mv = push(e, CANON_COOLANT, -1)))
        return CNC_ENOMEM;
    mv->on = e->coolant = 1;
    return 0;
}

/* Bring the tool up to z (no-op when already above, or at the machine top). */
static int retract_to(em_t *e, double z)
{
    if (isnan(e->st[2]) || e->st[2] >= z - 1e-9)
        return 0;
    return move_to(e, CANON_TRAVERSE, -1, e->st[0], e->st[1], z, 0);
}

/* The lowest work z a drill's tip may reach on the vertical (tool-axis) line through work
 * (wx, wy) at table angles ab: where the line leaves the stock box going down, with the box's
 * bottom raised to the fixture's top (machfile_floor_z: the vise's jaws, a plate, or the
 * stock's bottom with no fixture; docs/posts.md "Drilling"). A manual set-up's fixture is not
 * known, so there only the box counts. The set-up frame is workcell_frame_place's:
 * w = P + Rt (c0 + y − P), so y = Rtᵀ (w − P) + P − c0 and the line's direction there is Rtᵀ e_z.
 * -INFINITY when the line misses the stock (nothing to stop at). */
static double drill_floor(const plan_t *plan, const machfile_t *mach, const double wz[3],
                          const double ab[2], int manual, double wx, double wy)
{
    workcell_frame_t f;
    double Rt[9];
    frame_of(plan, mach, wz, &f);
    machfile_table_rotation(mach, ab[0], ab[1], Rt);
    const double h[3] = {0.5 * f.stock[0], 0.5 * f.stock[1], 0.5 * f.stock[2]};
    const double lo[3] = {-h[0], -h[1], manual ? -h[2] : machfile_floor_z(mach, h)};
    const double v[3] = {wx - f.pivot[0], wy - f.pivot[1], -f.pivot[2]};
    double zlo = -INFINITY, zhi = INFINITY;
    for (int i = 0; i < 3; i++) {
        const double y0 = Rt[i] * v[0] + Rt[3 + i] * v[1] + Rt[6 + i] * v[2] + f.pivot[i] - f.c0[i];
        const double g = Rt[6 + i];
        if (fabs(g) < 1e-12) {
            if (y0 < lo[i] || y0 > h[i])
                return -INFINITY;
            continue;
        }
        const double t1 = (lo[i] - y0) / g, t2 = (h[i] - y0) / g;
        zlo = fmax(zlo, fmin(t1, t2));
        zhi = fmin(zhi, fmax(t1, t2));
    }
    return zlo <= zhi ? zlo : -INFINITY;
}

/* ---- entry moves (docs/posts.md "Entry moves") ----------------------------------------- */

/* The most path traversals one ramp may take (a zig-zag on a short path); past it the ramp is
 * steeper than asked (and the simulator judges it). */
#define RAMP_MAX_LEGS 64
#define RAMP_MAX_MOVES 4096

/* Is the tool's column over work (wx, wy), tip from zlo up to zhi, clear of the stock box at
 * table angles ab? The distance from the axis segment to the box (in the set-up frame, where
 * the box is axis-aligned) is convex along the segment, so a ternary search finds its minimum;
 * clear when it exceeds the radius (the capsule around the axis holds the cylinder) plus a
 * margin. A manual set-up (its turn is the operator's) is never called clear. */
static int start_in_air(const plan_t *plan, const machfile_t *mach, const double wz[3],
                        const double ab[2], int manual, double wx, double wy, double zlo,
                        double zhi, double r)
{
    if (manual)
        return 0;
    workcell_frame_t f;
    double Rt[9];
    frame_of(plan, mach, wz, &f);
    machfile_table_rotation(mach, ab[0], ab[1], Rt);
    const double h[3] = {0.5 * f.stock[0], 0.5 * f.stock[1], 0.5 * f.stock[2]};
    double ya[3], yb[3];
    for (int e = 0; e < 2; e++) {
        const double v[3] = {wx - f.pivot[0], wy - f.pivot[1], (e ? zhi : zlo) - f.pivot[2]};
        double *y = e ? yb : ya;
        for (int i = 0; i < 3; i++)
            y[i] = Rt[i] * v[0] + Rt[3 + i] * v[1] + Rt[6 + i] * v[2] + f.pivot[i] - f.c0[i];
    }
    double lo = 0, hi = 1, best = INFINITY;
    for (int it = 0; it < 80; it++) {
        double t[2] = {lo + (hi - lo) / 3, hi - (hi - lo) / 3}, d[2];
        for (int c = 0; c < 2; c++) {
            double s = 0;
            for (int i = 0; i < 3; i++) {
                const double y = ya[i] + t[c] * (yb[i] - ya[i]);
                const double g = fmax(0, fabs(y) - h[i]);
                s += g * g;
            }
            d[c] = sqrt(s);
            best = fmin(best, d[c]);
        }
        if (d[0] < d[1])
            hi = t[1];
        else
            lo = t[0];
    }
    return best > r + 0.01;
}

/* The walk of a ramp along the polyline xy[0..n) (merged points, work frame) from its first
 * point, `need` mm long: an open path forward, turning at its ends (a zig-zag on a short path),
 * a closed one backwards round the loop. pts[] gets the points passed (the first point first,
 * the far end Q of the walk last) and dist[] the walked length to each; returns their count
 * (1: a path of no length). The ramp runs it backwards, from Q down to the first point, so it
 * ends where the pass starts, and a closed path is ramped in its own direction. Every point
 * lies on the path, so the ramp, between the two levels over the path, cuts nothing the pass
 * at the lower level would not (machining-model.md eq. 2: a flat end mill removes everything
 * above its tip within its radius of the path). */
/* The longest walk ramp_walk makes on the polyline xy (n points). */
static double ramp_reach(const double *xy, int n)
{
    double L = 0;
    for (int i = 1; i < n; i++)
        L += hypot(xy[2 * i] - xy[2 * i - 2], xy[2 * i + 1] - xy[2 * i - 1]);
    int legs_max = RAMP_MAX_MOVES / (n > 1 ? n - 1 : 1);
    legs_max = legs_max < 1 ? 1 : legs_max > RAMP_MAX_LEGS ? RAMP_MAX_LEGS : legs_max;
    return legs_max * L;
}

static int ramp_walk(const double *xy, int n, int closed, double need, double *pts, double *dist)
{
    double L = 0;
    for (int i = 1; i < n; i++)
        L += hypot(xy[2 * i] - xy[2 * i - 2], xy[2 * i + 1] - xy[2 * i - 1]);
    pts[0] = xy[0], pts[1] = xy[1], dist[0] = 0;
    if (!(L > 1e-6))
        return 1;
    int legs_max = RAMP_MAX_MOVES / (n > 1 ? n - 1 : 1);
    legs_max = legs_max < 1 ? 1 : legs_max > RAMP_MAX_LEGS ? RAMP_MAX_LEGS : legs_max;
    if (need > legs_max * L)
        need = legs_max * L; /* a steeper ramp: the simulator judges it */
    int np = 1, i = closed ? n - 1 : 0, dir = closed ? -1 : 1;
    double w = 0;
    for (;;) {
        if (closed && i == 0)
            i = n - 1; /* the same point: round the loop */
        if (!closed && (i + dir < 0 || i + dir >= n))
            dir = -dir;
        const int j = i + dir;
        const double sl = hypot(xy[2 * j] - xy[2 * i], xy[2 * j + 1] - xy[2 * i + 1]);
        if (w + sl >= need - 1e-9) {
            const double t = sl > 0 ? fmin(1, (need - w) / sl) : 1;
            pts[2 * np] = xy[2 * i] + t * (xy[2 * j] - xy[2 * i]);
            pts[2 * np + 1] = xy[2 * i + 1] + t * (xy[2 * j + 1] - xy[2 * i + 1]);
            dist[np++] = w + t * sl;
            return np;
        }
        w += sl;
        pts[2 * np] = xy[2 * j], pts[2 * np + 1] = xy[2 * j + 1];
        dist[np++] = w;
        i = j;
    }
}

/* The map w = M p + c from the part frame (normalised) to the work frame (mm) of an operation:
 * q = R p, then canon_plan_to_work, which is affine in q. */
static int rest_frame(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                      const opinfo_t *o, double M[9], double c[3])
{
    const machine_op_t *op = &plan->ops[o->op];
    const double mm = 1 / plan->norm.scale, zero[3] = {0, 0, 0};
    canon_plan_to_work(plan, mach, opt->work_zero, o->ab[0], o->ab[1], o->phi, zero, c);
    for (int a = 0; a < 3; a++) {
        /* column a: the image of the part axis e_a, q = mm R e_a */
        const double q[3] = {mm * op->R[a], mm * op->R[3 + a], mm * op->R[6 + a]};
        double w[3];
        canon_plan_to_work(plan, mach, opt->work_zero, o->ab[0], o->ab[1], o->phi, q, w);
        for (int i = 0; i < 3; i++)
            M[3 * i + a] = w[i] - c[i];
    }
    for (int i = 0; i < 9; i++)
        if (!isfinite(M[i]))
            return cnc_error_set(CNC_EINVAL, "operation %d: its frame is not finite", o->op);
    return 0;
}

/* How far from its path the rest stock is asked about a cutter: its radius, widened by the
 * tolerances by which the emitted moves may stray from the points. */
static double rest_reach(const canon_opts_t *opt, const tool_t *t)
{
    return 0.5 * t->diameter + opt->arc_tol_mm + opt->merge_tol_mm;
}

/* The rest stock's heights over the polyline xy (n work-frame points) of operation o, cut by
 * tool t: within the cutter's radius of it, widened by the tolerances by which the emitted
 * moves may stray from the points (rest_stock_heights; h has max(n - 1, 1) entries). */
static int rest_heights(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                        const opinfo_t *o, const tool_t *t, const rest_stock_t *rest,
                        const double *xy, int n, double zlo, double zhi, double *h,
                        uint64_t *mask)
{
    double M[9], c[3];
    CNC_TRY(rest_frame(plan, mach, opt, o, M, c));
    return rest_stock_heights_sliced(rest, M, c, 1 / plan->norm.scale, xy, n,
                                     rest_reach(opt, t), zlo, zhi, h, mask);
}

/* rest_heights' view of the rest stock (rest_view_new), with the slices of [zlo, zhi]. */
static int rest_op_view(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                        const opinfo_t *o, const tool_t *t, const rest_stock_t *rest,
                        const double *xy, int n, double zlo, double zhi, rest_view_t **view)
{
    double M[9], c[3];
    CNC_TRY(rest_frame(plan, mach, opt, o, M, c));
    /* the pieces are the moves, but for fitted arcs' stray: the swept paths' reach (rest.h) */
    return rest_view_new(rest, M, c, 1 / plan->norm.scale, xy, n, rest_reach(opt, t),
                         0.5 * t->diameter + fmax(opt->arc_tol_mm, 0), zlo, zhi, view);
}

/* Operation o's path points in the work frame (xy, mm) at its depth; the depth's work z. */
static double op_work_path(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                           const opinfo_t *o, double *xy)
{
    const machine_op_t *op = &plan->ops[o->op];
    const double mm = 1 / plan->norm.scale;
    double w[3];
    for (int i = 0; i < op->n_path; i++) {
        const double q[3] = {op->path[2 * i] * mm, op->path[2 * i + 1] * mm, op->depth * mm};
        canon_plan_to_work(plan, mach, opt->work_zero, o->ab[0], o->ab[1], o->phi, q, w);
        xy[2 * i] = w[0], xy[2 * i + 1] = w[1];
    }
    const double q0[3] = {0, 0, op->depth * mm};
    canon_plan_to_work(plan, mach, opt->work_zero, o->ab[0], o->ab[1], o->phi, q0, w);
    return w[2];
}

/* The path of a milling operation cut into pieces (emit_op): xy (n points, n - 1 pieces; one
 * point and one "piece" for a path of no length), of[j] the emitted segment (seg[]) piece j
 * belongs to, h[j] the rest stock's height over it (NULL without one). A straight segment is
 * cut into pieces no longer than `len`; an arc keeps the merged points it spans, which stay
 * within the arc tolerance of it. */
typedef struct {
    int n;
    double *xy, *h;
    uint64_t *mask; /* the slices of [zlo, zhi] that may hold material (rest_stock_heights_sliced) */
    double zlo, zhi;
    double h0;       /* the rest stock's height within the cutter's reach of the path's first
                      * point (NAN: no rest stock) */
    double *ap, *zl; /* light cuts: piece j's deepest pass above zl[j], mm (0: max_doc) */
    double *ap0, *zl0; /* light_cut's own figures, before light_classes groups them */
    double *lev;     /* emit_passes: the level piece j's material is cut down to */
    unsigned char *st; /* emit_passes: piece j's state at the pass (PIECE_*) */
    unsigned char *lk; /* emit_passes: piece j may be a link (piece_feed): over the stock */
    unsigned char *slow; /* light_cut: piece j is light by a proved band where the cutter may
                          * meet material ahead across its width (head-on): its feed scales
                          * down with the pass's depth (emit_passes, corner_feed) */
    int *of;
    double *ramp; /* room for a run's vertices (n points) */
} pieces_t;

static void pieces_free(pieces_t *pc)
{
    free(pc->xy);
    free(pc->h);
    free(pc->mask);
    free(pc->ap);
    free(pc->zl);
    free(pc->ap0);
    free(pc->zl0);
    free(pc->lev);
    free(pc->st);
    free(pc->lk);
    free(pc->slow);
    free(pc->of);
    free(pc->ramp);
    memset(pc, 0, sizeof *pc);
}

static int pieces_build(pieces_t *pc, const double *xy, int n, const canon_seg_t *seg, int ns,
                        double len)
{
    memset(pc, 0, sizeof *pc);
    size_t cap = 1;
    for (int s = 0; s < ns; s++) {
        const int a = s == 0 ? 0 : seg[s - 1].end, b = seg[s].end;
        if (seg[s].dir)
            cap += (size_t)(b - a);
        else {
            const double L = hypot(xy[2 * b] - xy[2 * a], xy[2 * b + 1] - xy[2 * a + 1]);
            const double k = isfinite(len) && len > 0 ? ceil(L / len) : 1;
            if (!(k < 1e6))
                return cnc_error_set(CNC_EINVAL, "a path segment of %g mm", L);
            cap += k < 1 ? 1 : (size_t)k;
        }
    }
    pc->xy = cnc_calloc(cap, 2 * sizeof *pc->xy);
    pc->h = cnc_calloc(cap, sizeof *pc->h);
    pc->mask = cnc_calloc(cap, sizeof *pc->mask);
    pc->ap = cnc_calloc(cap, sizeof *pc->ap);
    pc->zl = cnc_calloc(cap, sizeof *pc->zl);
    pc->ap0 = cnc_calloc(cap, sizeof *pc->ap0);
    pc->zl0 = cnc_calloc(cap, sizeof *pc->zl0);
    pc->lev = cnc_calloc(cap, sizeof *pc->lev);
    pc->st = cnc_calloc(cap, sizeof *pc->st);
    pc->lk = cnc_calloc(cap, sizeof *pc->lk);
    pc->slow = cnc_calloc(cap, sizeof *pc->slow);
    pc->of = cnc_calloc(cap, sizeof *pc->of);
    pc->ramp = cnc_calloc(cap, 2 * sizeof *pc->ramp);
    if (!pc->xy || !pc->h || !pc->mask || !pc->ap || !pc->zl || !pc->ap0 || !pc->zl0 || !pc->lev ||
        !pc->st || !pc->lk || !pc->slow || !pc->of || !pc->ramp) {
        pieces_free(pc);
        return CNC_ENOMEM;
    }
    pc->xy[0] = xy[0], pc->xy[1] = xy[1];
    int m = 1;
    for (int s = 0; s < ns; s++) {
        const int a = s == 0 ? 0 : seg[s - 1].end, b = seg[s].end;
        if (seg[s].dir) {
            for (int j = a + 1; j <= b; j++) {
                pc->xy[2 * m] = xy[2 * j], pc->xy[2 * m + 1] = xy[2 * j + 1];
                pc->of[m - 1] = s;
                m++;
            }
        } else {
            const double L = hypot(xy[2 * b] - xy[2 * a], xy[2 * b + 1] - xy[2 * a + 1]);
            int k = isfinite(len) && len > 0 ? (int)ceil(L / len) : 1;
            k = k < 1 ? 1 : k;
            for (int i = 1; i <= k; i++) {
                const double u = (double)i / k;
                pc->xy[2 * m] = i == k ? xy[2 * b] : xy[2 * a] + u * (xy[2 * b] - xy[2 * a]);
                pc->xy[2 * m + 1] =
                    i == k ? xy[2 * b + 1] : xy[2 * a + 1] + u * (xy[2 * b + 1] - xy[2 * a + 1]);
                pc->of[m - 1] = s;
                m++;
            }
        }
    }
    pc->n = m;
    return 0;
}

/* An arc is cut whole or not at all: its pieces take the highest height among them. */
static void pieces_join_arcs(pieces_t *pc, const canon_seg_t *seg)
{
    for (int j = 0; j + 1 < pc->n;) {
        int k = j;
        double h = -INFINITY;
        uint64_t m = 0;
        while (k + 1 < pc->n && pc->of[k] == pc->of[j]) {
            m |= pc->mask[k];
            h = fmax(h, pc->h[k++]);
        }
        if (seg[pc->of[j]].dir)
            for (int i = j; i < k; i++)
                pc->h[i] = h, pc->mask[i] = m;
        j = k;
    }
}

/* Light cuts (docs/posts.md "Light cuts"). The tool file's max_doc is a full-width slot's
 * depth of cut. Where the rest stock shows that the cutter meets material only in an outer ring,
 * ae wide radially (ae <= LIGHT_MAX_AE x D, side milling), it may go deeper at the same chip
 * section and cutting force, ap x ae <= max_doc x D (Sandvik Coromant, side milling: ap and ae
 * trade against each other at a constant load), within LIGHT_FLUTE_SHARE of the flute length
 * (the neck and shank must not cut) and LIGHT_MAX_AP_D diameters. ae is the rest stock's
 * conservative figure (rest_stock_engagement_seg: the grid's margin counts against the cut;
 * both sides of the path added), piece by piece: a path that slots into a corner's material at
 * its ends and skims a wall between them is light along the wall only. The rest stock may hold
 * material up to its margin above the floor under the whole path, so a piece's light passes
 * stop at zl[j], i max_doc above the final depth (i < LIGHT_SLAB_PASSES, the least that makes
 * the piece light), and the slab below is cut in passes of max_doc. pc->ap[j] = 0: not light. */
#define LIGHT_MAX_AE 0.5
#define LIGHT_MIN_AE 0.05
#define LIGHT_FLUTE_SHARE 0.9
#define LIGHT_MAX_AP_D 2.0
#define LIGHT_SLAB_PASSES 4
/* the steepest ramp into a ring (emit_passes) */
#define LIGHT_RAMP_MAX_DEG 20.0
/* sub-steps of a max_doc pass at which light pieces may be cut (emit_passes) */
#define LIGHT_SUBSTEPS 8
typedef struct {
    double ap;    /* the whole operation light: its passes' largest step, mm (0: not light) */
    double zl;    /* where they stop: zc, or a slab of max_doc passes above it */
    double ap_mx; /* the light pieces' largest ap (pc->ap0), mm (0: none) */
    double ap_s;  /* a skin above zs (rest.h "The swept paths' skins"): passes of at most ap_s
                   * from the start down to zs, then those above (0: none) */
    double zs;
} light_t;

static int light_cut(const tool_t *t, const rest_view_t *view, double ae_cap,
                     pieces_t *pc, const canon_seg_t *seg, double zc, double start, light_t *lc)
{
    lc->ap = 0, lc->zl = zc, lc->ap_mx = 0, lc->ap_s = 0, lc->zs = zc;
    const int np = pc->n > 1 ? pc->n - 1 : 1;
    for (int j = 0; j < np; j++)
        pc->ap[j] = 0, pc->zl[j] = zc, pc->slow[j] = 0;
    const double D = t->diameter;
    const double cap = fmin(LIGHT_FLUTE_SHARE * t->flute_len, LIGHT_MAX_AP_D * D);
    if (!(t->type == TOOL_MILL && t->max_doc > 0 && cap > t->max_doc * (1 + 1e-9)))
        return 0;
    double *ae = cnc_calloc((size_t)np, sizeof *ae), *aw = cnc_calloc((size_t)np, sizeof *aw);
    double *s = cnc_calloc((size_t)np, sizeof *s);
    unsigned char *done = cnc_calloc((size_t)np, 1), *head_on = cnc_calloc((size_t)np, 1);
    if (!ae || !aw || !s || !done || !head_on) {
        free(ae);
        free(aw);
        free(s);
        free(done);
        free(head_on);
        return CNC_ENOMEM;
    }
    /* the pieces' midpoints along the path; pieces with nothing above the final depth within
     * reach are no light cut (they are air at every pass) */
    int rc = 0, left = np;
    double prev = 0;
    for (int j = 0; j < np; j++) {
        const double L = pc->n > 1 ? hypot(pc->xy[2 * j + 2] - pc->xy[2 * j],
                                           pc->xy[2 * j + 3] - pc->xy[2 * j + 1])
                                   : 0;
        s[j] = (j > 0 ? s[j - 1] + 0.5 * (prev + L) : 0.5 * L);
        prev = L;
        if (!(pc->h[j] > zc + 1e-6))
            done[j] = 1, left--;
    }
    /* head_on[j]: within a diameter of the path's ends or of a turn sharper than 30 degrees,
     * where the cutter meets what lies ahead of it across its width (rest_stock_engagement's
     * chord): a band proved beside the path (ae_cap) does not bound that. At an inside corner
     * the band of the wall ahead meets the cutter's front: up to its whole width for a
     * fraction of a diameter, a slot as deep as the pass. Such a piece is light by the band
     * only at a feed that keeps a slot's chip section, max_doc x D at the tool's feed
     * (corner_feed: feed x max_doc / ap, the corner slow-down of CAM finishing passes). */
    /* With a proved band b the material ahead lies within b of the wall ahead: the cutter's
     * front crosses it in the last b / sin(turn) of the travel (and b after the turn), within
     * the lead-in of the start (1 to 3 times b and a grid cell long, finish.c: 5 b), within
     * 3 b of the end; never more than a diameter */
    const double zt = ae_cap > 0 ? fmin(D, 3 * ae_cap) : D, zs = ae_cap > 0 ? 5 * ae_cap : D;
    if (ae_cap > 0 && np > 1) {
        const double total = s[np - 1] + 0.5 * prev;
        for (int j = 0; j < np; j++)
            head_on[j] = s[j] < zs || s[j] > total - zt;
        for (int k = 1; k + 1 < pc->n; k++) {
            const double ux = pc->xy[2 * k] - pc->xy[2 * k - 2], uy = pc->xy[2 * k + 1] - pc->xy[2 * k - 1];
            const double vx = pc->xy[2 * k + 2] - pc->xy[2 * k], vy = pc->xy[2 * k + 3] - pc->xy[2 * k + 1];
            const double lu = hypot(ux, uy), lv = hypot(vx, vy);
            if (!(lu > 1e-12 && lv > 1e-12) || (ux * vx + uy * vy) / (lu * lv) >= cos(M_PI / 6))
                continue;
            const double sk = s[k - 1] + 0.5 * lu; /* the joint between pieces k - 1 and k */
            /* b / sin(turn) of travel before the turn (and as much after it, the safe side); a
             * turn past 90 degrees meets the band sooner again, a hairpin within a diameter. A
             * piece is in the zone when any of it is (its midpoint within half its length) */
            const double st = sqrt(fmax(0, 1 - pow((ux * vx + uy * vy) / (lu * lv), 2)));
            const double zk = ae_cap > 0 ? fmin(D, ae_cap + ae_cap / fmax(st, 1e-3)) : D;
            for (int j = 0; j < np; j++) {
                const double lj = hypot(pc->xy[2 * j + 2] - pc->xy[2 * j],
                                        pc->xy[2 * j + 3] - pc->xy[2 * j + 1]);
                if (fabs(s[j] - sk) < zk + 0.5 * lj)
                    head_on[j] = 1;
            }
        }
    } else if (ae_cap > 0) {
        head_on[0] = 1;
    }
    for (int i = 0; i < LIGHT_SLAB_PASSES && (left > 0 || lc->ap == 0) &&
                    start - (zc + i * t->max_doc) > t->max_doc + 1e-9;
         i++) {
        const double zi = zc + i * t->max_doc;
        /* both sides of the path at once: a cutter between two walls meets both */
        if ((rc = rest_view_engagement(view, zi + 1e-6, ae)) < 0)
            break;
        /* an engagement the planner proved (machine_op_t.ae_max: a finishing contour's band,
         * trusted only in an order that keeps it: opinfo_t.ae_ok) bounds the rest stock's,
         * which counts the grid's margin and the cells partial cuts leave whole beside a wall
         * against the cut */
        if (ae_cap > 0)
            for (int j = 0; j < np; j++)
                if (ae_cap < ae[j]) {
                    ae[j] = ae_cap;
                    pc->slow[j] |= head_on[j];
                }
        /* the whole operation: light at the first level where all of it is */
        double amax = 0;
        for (int j = 0; j < np; j++)
            amax = fmax(amax, ae[j]);
        if (lc->ap == 0 && amax <= LIGHT_MAX_AE * D) {
            const double ap = fmin(cap, t->max_doc * D / fmax(amax, LIGHT_MIN_AE * D));
            if (ap > t->max_doc * (1 + 1e-9))
                lc->ap = ap, lc->zl = zi;
        }
        /* A piece's engagement counts material ahead of it only at the path's ends and sharp
         * corners: along a straight run what lies ahead of one piece is beside the next, whose
         * engagement the whole operation's maximum then holds. Piece by piece, each takes the
         * largest engagement of the pieces within a diameter along the path. */
        for (int j = 0, a = 0, b = 0; j < np; j++) {
            while (s[a] < s[j] - D)
                a++;
            while (b + 1 < np && s[b + 1] <= s[j] + D)
                b++;
            aw[j] = 0;
            for (int k = a; k <= b; k++)
                aw[j] = fmax(aw[j], ae[k]);
        }
        for (int j = 0; j < np; j++) {
            if (done[j] || !(aw[j] <= LIGHT_MAX_AE * D))
                continue;
            done[j] = 1, left--;
            const double ap = fmin(cap, t->max_doc * D / fmax(aw[j], LIGHT_MIN_AE * D));
            if (ap > t->max_doc * (1 + 1e-9))
                pc->ap[j] = ap, pc->zl[j] = zi;
        }
    }
    /* Skins (rest.h "The swept paths' skins"): above the tip of an earlier cut in this frame
     * whose sweep this cutter's disc leaves only by a thin ring, that ring is all it meets. The
     * highest such tip among the pieces with material: where every piece's engagement (which
     * then holds the ring's bound for those pieces, the bins' for the others) is within a
     * ring, the whole operation's passes above it may be as deep as that ring allows. */
    if (rc == 0 && cap > t->max_doc * (1 + 1e-9)) {
        const double R = 0.5 * D, amx = LIGHT_MAX_AE * D;
        const double emax = fmin(0.5 * amx, R - sqrt(fmax(0, R * R - 0.25 * amx * amx)));
        double *zk = cnc_calloc((size_t)np, sizeof *zk), *xk = cnc_calloc((size_t)np, sizeof *xk);
        double zskin = -INFINITY;
        if (!zk || !xk)
            rc = CNC_ENOMEM;
        else
            rc = rest_view_swept(view, emax, zk, xk);
        for (int j = 0; rc == 0 && j < np; j++)
            if (pc->h[j] > zc + 1e-6 && zk[j] < INFINITY)
                zskin = fmax(zskin, zk[j]);
        free(zk);
        free(xk);
        const double below = lc->ap > 0 ? lc->zl : zc;
        if (rc == 0 && zskin > below + t->max_doc && start - zskin > t->max_doc + 1e-9 &&
            (rc = rest_view_engagement(view, zskin + 1e-6, ae)) == 0) {
            double amax = 0;
            for (int j = 0; j < np; j++)
                amax = fmax(amax, ae[j]);
            const double ap = fmin(cap, t->max_doc * D / fmax(amax, LIGHT_MIN_AE * D));
            if (amax <= amx && ap > fmax(lc->ap, t->max_doc) * (1 + 1e-9))
                lc->ap_s = ap, lc->zs = zskin;
        }
    }
    free(ae);
    free(aw);
    free(s);
    free(done);
    free(head_on);
    if (rc < 0)
        return rc;
    /* an arc is cut whole or not at all: its pieces take the least ap and highest slab */
    for (int j = 0; j + 1 < pc->n;) {
        int k = j;
        double ap = INFINITY, zl = -INFINITY;
        while (k + 1 < pc->n && pc->of[k] == pc->of[j]) {
            ap = fmin(ap, pc->ap[k]);
            zl = fmax(zl, pc->zl[k]);
            k++;
        }
        if (seg[pc->of[j]].dir)
            for (int i = j; i < k; i++)
                pc->ap[i] = ap, pc->zl[i] = zl;
        j = k;
    }
    for (int j = 0; j < np; j++) {
        pc->ap0[j] = pc->ap[j], pc->zl0[j] = pc->zl[j];
        if (pc->ap[j] > 0)
            lc->ap_mx = fmax(lc->ap_mx, pc->ap[j]);
    }
    return 0;
}

/* Light pieces in at most two classes (emit_op tries several `cut`s): those whose own ap is at
 * least cut take cut, the others the least ap among them; each class the highest slab of its
 * pieces. Pieces of one class are then due at the same passes, and a run is not broken at
 * every piece whose ap differs from its neighbour's. The largest ap given, or 0. */
static double light_classes(pieces_t *pc, double cut)
{
    const int np = pc->n > 1 ? pc->n - 1 : 1;
    double lo = INFINITY, zlo = -INFINITY, zhi = -INFINITY, mx = 0;
    for (int j = 0; j < np; j++) {
        if (!(pc->ap0[j] > 0))
            continue;
        if (pc->ap0[j] >= cut)
            zhi = fmax(zhi, pc->zl0[j]);
        else
            lo = fmin(lo, pc->ap0[j]), zlo = fmax(zlo, pc->zl0[j]);
    }
    for (int j = 0; j < np; j++) {
        pc->ap[j] = !(pc->ap0[j] > 0) ? 0 : pc->ap0[j] >= cut ? cut : lo;
        pc->zl[j] = !(pc->ap0[j] > 0) ? pc->zl0[j] : pc->ap0[j] >= cut ? zhi : zlo;
        mx = fmax(mx, pc->ap[j]);
    }
    return mx;
}

/* Piece states at a pass (emit_passes). */
enum { PIECE_AIR, PIECE_DEFER, PIECE_CUT };

/* The milling passes of one operation (docs/posts.md "Entry moves", "Rest-aware passes").
 * Step-down passes no deeper than the tool's max depth of cut, from `start` (the turned stock
 * top, or the highest material the rest stock says is left in reach). Entry: an end mill does
 * not plunge into material. A run of pieces is entered where the passes before left its
 * material: the tool goes down to that level over the run's start (air or cleared) and ramps
 * from there to the pass's depth along the path itself; a closed path cut whole needs no
 * retract between passes. A start over open space (the column clear of the stock box) plunges
 * straight.
 *
 * With a rest stock (pc->h), a pass cuts only the runs of pieces with material between its
 * depth and the piece's level; an air gap between two runs is fed through at the pass's depth
 * when that is quicker than lifting out, crossing at rapid and entering again on a ramp. A
 * pass with nothing to cut anywhere along the path is left out. Light pieces (pc->ap) wait
 * until their next step would be deeper than their ap: the passes then run at LIGHT_SUBSTEPS
 * sub-steps of the max_doc schedule, the other pieces cut at every LIGHT_SUBSTEPS-th. */
static double move_time(const canon_move_t *mv, double pos[5], const machfile_t *m);

/* The feed of piece i cut from `top` down to z: the tool's, or for a head-on piece that is
 * light only by a proved band (pc->slow, light_cut) and cut deeper than max_doc, scaled by
 * max_doc / ap so that a slot's depth of material at the front keeps a max_doc slot's chip
 * section per tooth (ap x fz <= max_doc x fz at the full width). */
static double corner_feed(const tool_t *t, const pieces_t *pc, int i, double top, double z)
{
    const double ap = top - z;
    if (!pc->slow[i] || !(ap > t->max_doc * (1 + 1e-9)))
        return t->feed;
    return t->feed * t->max_doc / ap;
}

/* The feed of piece i (of np) in a run at depth z. A straight piece with nothing left above z
 * within the cutter's reach (PIECE_AIR: the rest stock's conservative heights), over the stock
 * (pc->lk: space the program has cleared, not beside a blank that may be larger than modelled,
 * nor after a manual turn), between two other such pieces (the first after material and the
 * last before it are fed at the cutting feed: the tool meets material at that feed whatever the
 * control's deceleration, and a piece's margin on either side of a link holds the simulator's
 * own rounding of the cuts beside it) is a link: at the machine's link feed, a G1, which stays on the path on every
 * control (docs/posts.md "Links at depth"). */
static double piece_feed(const machfile_t *mach, const tool_t *t, const pieces_t *pc,
                         const canon_seg_t *seg, int i, int np, double top, double z)
{
    const double f = corner_feed(t, pc, i, top, z);
    const int link = pc->st[i] == PIECE_AIR && pc->lk[i] && !seg[pc->of[i]].dir &&
                     i + 1 < np && pc->st[i + 1] == PIECE_AIR && pc->lk[i + 1] && i > 0 &&
                     pc->st[i - 1] == PIECE_AIR && pc->lk[i - 1];
    return link && mach->link_feed > f ? mach->link_feed : f;
}

/* Does the cutter's column over work point xy, tip from zlo up to zhi, meet the stock box? */
static int over_stock(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                      const opinfo_t *o, const double *xy, double zlo, double zhi, double d)
{
    return !start_in_air(plan, mach, opt->work_zero, o->ab, 0, xy[0], xy[1], zlo, zhi, 0.5 * d);
}

static int emit_passes(em_t *e, const machfile_t *mach, const canon_opts_t *opt,
                       const plan_t *plan, const opinfo_t *o, const tool_t *t, double top,
                       double start, double zc, double zr, const double *scratch, int n,
                       const canon_seg_t *seg, pieces_t *pc, double rest_margin_mm,
                       const light_t *lc, int mixed, int *short_ramps, double *rpts,
                       double *rdist)
{
    const int np_all = pc->n > 1 ? pc->n - 1 : 0; /* pieces; 0: a path of no length */
    const int np = np_all > 0 ? np_all : 1;       /* entries of the per-piece arrays */
    /* The passes' depths. The whole operation at once: passes of at most max_doc from start
     * to zc; a light cut's of at most lc->ap down to lc->zl, then the floor slab's of at most
     * max_doc (light_t). Mixed (light pieces, pc->ap, beside others): every max_doc pass in q
     * sub-steps, at which the light pieces that may wait do. */
    const double zl = !mixed && lc->ap > 0 ? lc->zl : zc;
    /* a skin above zs (light_t): its passes first, of at most ap_s, down to zs (at least zl) */
    const double zs = !mixed && lc->ap_s > 0 && start > fmax(lc->zs, zl) + 1e-9 ? fmax(lc->zs, zl)
                                                                               : start;
    int levels = start > zc ? (int)ceil((start - zc) / t->max_doc - 1e-9) : 0;
    if (levels < 1)
        levels = 1;
    const int q = mixed ? LIGHT_SUBSTEPS : 1;
    const int slab = !mixed && zl > zc + 1e-9 ? (int)ceil((zl - zc) / t->max_doc - 1e-9) : 0;
    const int n0 = zs < start ? (int)ceil((start - zs) / lc->ap_s - 1e-9) : 0;
    int nl = mixed ? levels * q
             : zs > zl ? (int)ceil((zs - zl) / (lc->ap > 0 ? lc->ap : t->max_doc) - 1e-9) : 0;
    if (nl < 1 && !slab && !n0)
        nl = 1;
    const int passes = n0 + nl + slab;
#define PASS_Z(k)                                                                                 \
    ((k) >= passes ? zc                                                                           \
     : (k) <= n0   ? start - (k) * (start - zs) / n0                                              \
     : (k) <= n0 + nl ? zs - ((k) - n0) * (zs - zl) / nl                                          \
                      : zl - ((k) - n0 - nl) * (zl - zc) / slab)
    const int lowered = start < top - 1e-9;
    if (lowered) {
        const int full = top > zc ? (int)ceil((top - zc) / t->max_doc - 1e-9) : 1;
        e->p->n_rest_lowered++;
        e->p->n_passes_saved += (full > 1 ? full : 1) - (mixed ? levels : passes);
    }
    /* Above the rest start nothing is left over the whole cutter along the path, to within the
     * rest grid's margin (which holds the arc tolerance of the cuts before): a rapid may come
     * down to the clearance above it, as into a level this operation cut itself. */
    const int rest_rapid = lowered && !(opt->arc_tol_mm >= rest_margin_mm);
    const double slope = opt->ramp_deg > 0 ? tan(opt->ramp_deg / DEG) : 0;
    const int closed = n > 2 && fabs(scratch[0] - scratch[2 * (n - 1)]) <= opt->merge_tol_mm &&
                       fabs(scratch[1] - scratch[2 * (n - 1) + 1]) <= opt->merge_tol_mm;
    /* a ramp runs at the full-width feed (tools.h entry_feed): it cuts the cutter's whole width */
    const double f_full = t->entry_feed > 0 ? fmin(t->entry_feed, t->feed) : t->feed;
    const double *h = pc->h;
    for (int j = 0; j < np; j++)
        pc->lev[j] = start;
    /* the pieces that may be links: both ends' cutter columns meet the stock box */
    memset(pc->lk, 0, (size_t)np);
    if (h && mach->link_feed > 0 && !o->manual && np_all > 0) {
        int over_a = over_stock(plan, mach, opt, o, pc->xy, zc, top, t->diameter);
        for (int j = 0; j < np_all; j++) {
            const int over_b = over_stock(plan, mach, opt, o, pc->xy + 2 * (j + 1), zc, top,
                                          t->diameter);
            pc->lk[j] = over_a && over_b;
            over_a = over_b;
        }
    }
    int prev_whole = 1; /* the previous pass cut all of the path */
    for (int k = 1; k <= passes; k++) {
        const double z = PASS_Z(k), zn = k == passes ? -INFINITY : PASS_Z(k + 1);
        /* Piece j: material may lie between z and its level (nothing is left above that: the
         * passes before cut the pieces with material above their depths, and the others had
         * none there), by the rest stock's heights and slices, so that below a floor cut from
         * this side a space cleared from another is not fed through at every level. It is cut
         * now unless it is light and may wait for a deeper pass within its ap. */
        int n_cut = 0;
        for (int j = 0; j < np; j++) {
            const double lv = pc->lev[j];
            const int has =
                !h || (h[j] > z + 1e-6 &&
                       (!pc->mask || (pc->mask[j] & rest_stock_slices(pc->zlo, pc->zhi, z, lv))));
            if (!has) {
                pc->st[j] = PIECE_AIR;
                continue;
            }
            const int light = mixed && pc->ap[j] > 0 && z >= pc->zl[j] - 1e-9;
            const double allow = light ? pc->ap[j] : t->max_doc;
            const int force = !mixed || k == passes || lv - zn > allow + 1e-9 ||
                              (light && zn < pc->zl[j] - 1e-9);
            pc->st[j] = force ? PIECE_CUT : PIECE_DEFER;
            n_cut += force;
        }
        int j = 0, whole = 1, any = 0;
        while (n_cut > 0) {
            /* the next run of pieces [j0, j1] */
            int j0 = j, j1, lead_in = 0;
            if (np_all == 0) {
                if (j > 0 || pc->st[0] != PIECE_CUT)
                    break;
                j1 = -1;
            } else {
                while (j0 < np_all && pc->st[j0] != PIECE_CUT)
                    j0++;
                if (j0 >= np_all)
                    break;
                j1 = j0;
                for (;;) {
                    int g = j1 + 1;
                    while (g < np_all && pc->st[g] == PIECE_CUT)
                        g++;
                    j1 = g - 1; /* the run's last piece to cut */
                    double gap = 0, t_feed = 0;
                    while (g < np_all && pc->st[g] != PIECE_CUT) {
                        const double L = hypot(pc->xy[2 * g + 2] - pc->xy[2 * g],
                                               pc->xy[2 * g + 3] - pc->xy[2 * g + 1]);
                        gap += L;
                        t_feed += L / piece_feed(mach, t, pc, seg, g, np_all, pc->lev[g], z);
                        g++;
                    }
                    if (g >= np_all)
                        break; /* trailing air: the run ends */
                    /* feed through the gap (a waiting light piece in it is cut within its ap),
                     * or lift out and enter again: the time of each */
                    const double t_lift = (2 * (zr - z) + gap) / mach->rapid_xyz +
                                          (slope > 0 ? (pc->lev[g] - z) / slope / f_full : 0) +
                                          1.0 / 60;
                    if (t_feed <= t_lift) {
                        j1 = g; /* through the gap, on to the next run */
                        continue;
                    }
                    break;
                }
                if (j0 > 0 || j1 < np_all - 1)
                    whole = 0;
                /* A run after air: where the piece before it has nothing left within the
                 * cutter's reach down to the final depth (rest.h), the tool comes down there,
                 * over cleared space, and feeds into the run's material from the side instead
                 * of ramping into it (docs/posts.md "Entry over cleared space"). */
                if (h && j0 > j && !o->manual && pc->st[j0 - 1] == PIECE_AIR &&
                    !(h[j0 - 1] > zc + 1e-6)) {
                    j0--;
                    lead_in = 1;
                }
            }
            /* the run's level: the highest its pieces' material may reach; a ramp at the
             * cutting feed where all of them are light (it cuts no more than the ring) */
            double run_level = -INFINITY;
            int all_light = mixed;
            for (int i = j0; i <= (np_all ? j1 : 0); i++) {
                run_level = fmax(run_level, pc->lev[i]);
                all_light &= pc->ap[i] > 0 && z >= pc->zl[i] - 1e-9;
            }
            const int ring = all_light || (!mixed && ((n0 > 0 && k <= n0) ||
                                                      (lc->ap > 0 && k > n0 && k <= n0 + nl)));
            /* a ramp into a ring that crosses a head-on piece at most at that piece's feed */
            double f_ramp = ring ? t->feed : f_full;
            for (int i = j0; i <= (np_all ? j1 : 0); i++)
                f_ramp = fmin(f_ramp, corner_feed(t, pc, i, pc->lev[i], z));
            /* A ramp into a ring ae wide removes ae / D of a full-width ramp's section: it may
             * be that much steeper for the same section, within LIGHT_RAMP_MAX_DEG. ae is
             * bounded by max_doc D / ap (light_cut: ap = max_doc D / ae, or less). */
            double rslope = slope;
            if (ring && slope > 0) {
                double ae = 0;
                for (int i = j0; i <= (np_all ? j1 : 0); i++)
                    ae = fmax(ae, t->max_doc * t->diameter /
                                      (mixed ? pc->ap[i] : k <= n0 ? lc->ap_s : lc->ap));
                rslope = fmin(tan(LIGHT_RAMP_MAX_DEG / DEG),
                              fmax(slope, slope * t->diameter / fmax(ae, LIGHT_MIN_AE * t->diameter)));
            }
            if (any)
                e->p->n_rest_runs++; /* lifted out over cleared space, entering again */
            any = 1;
            /* the run's points for the ramp: its start, the path's own vertices inside it (the
             * ends of its segments, an arc's merged points), its end */
            double *sub = pc->ramp;
            int nsub = 1;
            sub[0] = pc->xy[2 * j0], sub[1] = pc->xy[2 * j0 + 1];
            for (int i = j0 + 1; i <= j1 + 1 && np_all > 0; i++)
                if (i == j1 + 1 || pc->of[i - 1] != pc->of[i] || seg[pc->of[i]].dir) {
                    sub[2 * nsub] = pc->xy[2 * i], sub[2 * nsub + 1] = pc->xy[2 * i + 1];
                    nsub++;
                }
            const int run_closed = closed && j0 == 0 && j1 == np_all - 1;
            /* the start in air down to the final depth: outside the stock, or (the path's
             * first point: a finishing contour's lead-in, finish.c) where the rest stock has
             * nothing left within the cutter's reach above it */
            const int rest_clear =
                lead_in || (j0 == 0 && !o->manual && !isnan(pc->h0) && !(pc->h0 > zc + 1e-6));
            const int out_of_stock = (slope > 0 || rest_clear) &&
                                     start_in_air(plan, mach, opt->work_zero, o->ab, o->manual,
                                                  sub[0], sub[1], fmin(zc, top), zr,
                                                  0.5 * t->diameter);
            const int rest_open = rest_clear && !out_of_stock;
            const int open_start = slope > 0 && (rest_open || out_of_stock);
            /* A run too short for its ramp within ramp_walk's traversals (which would make
             * the ramp steeper) is cut in as many shallower passes as it needs, each ramped
             * from the one before: at most RAMP_MAX_LEGS of them, past which the ramp is
             * steeper (the simulator judges it). */
            int nmini = 1;
            if (slope > 0 && !open_start && z < run_level - 1e-9) {
                const double cap = ramp_reach(sub, nsub), need = (run_level - z) / rslope;
                /* a run shorter than the cutter into more than a ring: its ramp walks inside
                 * its own footprint, the centre in material (a ring leaves the centre clear) */
                if (cap / RAMP_MAX_LEGS < t->diameter && !ring)
                    (*short_ramps)++;
                if (cap > 1e-6 && need > cap * (1 + 1e-9))
                    nmini = (int)fmin(RAMP_MAX_LEGS, ceil(need / cap - 1e-9));
            }
            for (int mi = 1; mi <= nmini; mi++) {
                const double zt = run_level - (mi - 1) * (run_level - z) / nmini;
                const double zi = mi == nmini ? z : run_level - mi * (run_level - z) / nmini;
                int nr = 1;
                if (slope > 0 && !open_start && zi < zt - 1e-9)
                    nr = ramp_walk(sub, nsub, run_closed, (zt - zi) / rslope, rpts, rdist);
                /* Q: where the ramp starts (the run's first point when there is none) */
                const double qx = nr > 1 ? rpts[2 * (nr - 1)] : sub[0];
                const double qy = nr > 1 ? rpts[2 * (nr - 1) + 1] : sub[1];
                CNC_TRY(move_to(e, CANON_TRAVERSE, o->op, qx, qy, e->st[2], 0));
                CNC_TRY(move_to(e, CANON_TRAVERSE, o->op, qx, qy, zr, 0));
                if (nr > 1) {
                    /* Down to the level over Q: at the plunge feed through the air above the stock
                     * (it may be larger than modelled); into what pass k-1 cleared over the whole
                     * cutter (it swept all of the path at that level), a rapid down to the rapid
                     * clearance above the level, then the cutting feed; the same over the first
                     * pass's start where the rest stock has nothing left above it. Then the ramp,
                     * back along the walk. */
                    const double zfast = zt + mach->rapid_clear_mm;
                    /* Fitted arcs stray up to arc_tol from the path, so Q, on the path, is cleared
                     * only to within that: the feed all the way down there. With the rest stock's
                     * heights, nothing is left above a piece's level: the passes before cut the
                     * pieces with material above their depths, and the others had none. */
                    const int first = mi == 1 && run_level >= start - 1e-9;
                    const int fast = first ? rest_rapid
                                           : (mi > 1 || prev_whole || h) && !(opt->arc_tol_mm > 0);
                    if (fast && e->st[2] > zfast + 1e-9)
                        CNC_TRY(move_to(e, CANON_TRAVERSE, o->op, qx, qy, zfast, 0));
                    if (e->st[2] > zt + 1e-9)
                        CNC_TRY(move_to(e, CANON_FEED, o->op, qx, qy, zt,
                                        first && !lowered ? t->plunge : t->feed));
                    for (int i = nr - 2; i >= 0; i--)
                        CNC_TRY(move_to(e, CANON_FEED, o->op, rpts[2 * i], rpts[2 * i + 1],
                                        zi + (zt - zi) * rdist[i] / rdist[nr - 1], f_ramp));
                    e->p->n_ramps++;
                } else {
                    /* over cleared space, a rapid down to the clearance above the level */
                    const double zfast = zi + mach->rapid_clear_mm;
                    if (rest_open && e->st[2] > zfast + 1e-9)
                        CNC_TRY(move_to(e, CANON_TRAVERSE, o->op, sub[0], sub[1], zfast, 0));
                    CNC_TRY(move_to(e, CANON_FEED, o->op, sub[0], sub[1], zi, t->plunge));
                    if (slope > 0 && zi < zt - 1e-9)
                        e->p->n_plunges_open++; /* over open space, or a path of no length */
                }
                /* the run's moves: a line to where its segment leaves the run or its feed
                 * changes (corner_feed), an arc whole at its slowest piece's feed */
                double f_move = INFINITY;
                for (int i = j0; i <= j1; i++) {
                    const int s = pc->of[i];
                    f_move = fmin(f_move,
                                  piece_feed(mach, t, pc, seg, i, np_all, fmin(pc->lev[i], zt), zi));
                    if (i < j1 && pc->of[i + 1] == s &&
                        (seg[s].dir || piece_feed(mach, t, pc, seg, i + 1, np_all,
                                                  fmin(pc->lev[i + 1], zt), zi) == f_move))
                        continue;
                    const double f_cut = f_move;
                    f_move = INFINITY;
                    CNC_TRY(move_to(e, seg[s].dir ? CANON_ARC : CANON_FEED, o->op,
                                    pc->xy[2 * i + 2], pc->xy[2 * i + 3], zi, f_cut));
                    if (seg[s].dir) {
                        canon_move_t *m = &e->p->m[e->p->n - 1];
                        m->c[0] = seg[s].c[0], m->c[1] = seg[s].c[1];
                        m->dir = seg[s].dir;
                        e->p->n_arcs++;
                    }
                }
                CNC_TRY(move_to(e, CANON_TRAVERSE, o->op, e->st[0], e->st[1], zr, 0));
            }
            /* cut down to z; a waiting light piece fed through keeps its level (it is then
             * due with the others, its material seen as higher than it is: the safe side) */
            for (int i = j0; i <= (np_all ? j1 : 0); i++)
                if (pc->st[i] != PIECE_DEFER)
                    pc->st[i] = PIECE_AIR;
            j = j1 + 1;
            if (np_all == 0)
                break;
        }
        for (int i = 0; i < np; i++)
            if (pc->st[i] == PIECE_AIR)
                pc->lev[i] = fmin(pc->lev[i], z);
        if (!any) {
            if (k % q == 0)
                e->p->n_passes_saved++;
            whole = 0;
        }
        prev_whole = whole;
    }
#undef PASS_Z
    return 0;
}

/* 1 when the rest stock has material above a milling operation's final depth within its
 * cutter's reach of its path, 0 when it has none (the operation would cut only air), or an
 * error. scratch receives the path in the work frame. */
static int rest_has_material(const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                             const opinfo_t *o, const tool_t *t, const rest_stock_t *rest,
                             double *scratch)
{
    const int n = plan->ops[o->op].n_path;
    if (n < 1)
        return 1;
    const double zc = op_work_path(plan, mach, opt, o, scratch);
    double *hp = cnc_calloc((size_t)(n > 1 ? n - 1 : 1), sizeof *hp);
    if (!hp)
        return CNC_ENOMEM;
    int rc = rest_heights(plan, mach, opt, o, t, rest, scratch, n, NAN, NAN, hp, NULL);
    int left = 0;
    for (int j = 0; rc == 0 && j < (n > 1 ? n - 1 : 1); j++)
        left |= hp[j] > zc + 1e-6;
    free(hp);
    return rc < 0 ? rc : left;
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Light pieces cut piece by piece must save this share of the operation's time. */
#define LIGHT_MIXED_GAIN 0.02

/* Undo the passes emitted since e0, c0 (the moves and the counters emit_passes keeps). */
static void passes_rollback(em_t *e, const em_t *e0, const canon_prog_t *c0)
{
    canon_prog_t *p = e->p;
    p->n = c0->n;
    p->n_arcs = c0->n_arcs;
    p->n_rest_lowered = c0->n_rest_lowered;
    p->n_passes_saved = c0->n_passes_saved;
    p->n_rest_runs = c0->n_rest_runs;
    p->n_ramps = c0->n_ramps;
    p->n_plunges_open = c0->n_plunges_open;
    *e = *e0;
}

/* The box, in the part frame (normalised), that holds all an operation can cut: its path grown
 * by its radius, from its depth up to ztop along its tool axis (a drill: its point's length
 * deeper), turned back by R^T (machine.h: q = R p). */
static void op_box(const machine_op_t *op, double ztop, double lo[3], double hi[3])
{
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    for (int k = 0; k < op->n_path; k++) {
        x0 = fmin(x0, op->path[2 * k]), x1 = fmax(x1, op->path[2 * k]);
        y0 = fmin(y0, op->path[2 * k + 1]), y1 = fmax(y1, op->path[2 * k + 1]);
    }
    const double r = op->radius * 1.05 + 1e-3; /* the matched tool and the path's tolerances */
    const double z0 = op->depth - (op->type == MACHINE_OP_DRILL ? op->radius * MACHINE_DRILL_TIP_RATIO : 0);
    const double q[2][3] = {{x0 - r, y0 - r, z0 - 1e-9}, {x1 + r, y1 + r, fmax(ztop, z0)}};
    for (int a = 0; a < 3; a++)
        lo[a] = INFINITY, hi[a] = -INFINITY;
    for (int c = 0; c < 8; c++) {
        const double m[3] = {q[c & 1][0], q[(c >> 1) & 1][1], q[(c >> 2) & 1][2]};
        for (int a = 0; a < 3; a++) {
            const double v = op->R[a] * m[0] + op->R[3 + a] * m[1] + op->R[6 + a] * m[2];
            lo[a] = fmin(lo[a], v), hi[a] = fmax(hi[a], v);
        }
    }
}

static int boxes_meet(const double *alo, const double *ahi, const double *blo, const double *bhi)
{
    for (int a = 0; a < 3; a++)
        if (ahi[a] < blo[a] || bhi[a] < alo[a])
            return 0;
    return 1;
}

static int emit_op(em_t *e, const plan_t *plan, const machfile_t *mach, const canon_opts_t *opt,
                   const opinfo_t *o, const rest_stock_t *rest, double rest_margin_mm,
                   double *scratch, canon_seg_t *seg, double *rpts, double *rdist)
{
    const machine_op_t *op = &plan->ops[o->op];
    const tool_t *t = &e->p->tools[o->tool];
    double zr = canon_rapid_height(plan, mach, opt->work_zero, o->ab[0], o->ab[1]);
    double top = zr - mach->rapid_clear_mm; /* the turned stock's top */
    int n = op->n_path;
    /* A milling op's tip depth; a drill's full-diameter depth (docs/tools.md "Drills"). */
    double zc = op_work_path(plan, mach, opt, o, scratch);
    for (int i = 0; i < n; i++) {
        const double w[3] = {scratch[2 * i], scratch[2 * i + 1], zc};
        CNC_TRY(check_limits(mach, o->op, w));
        if (i == 0) {
            const double wz[3] = {w[0], w[1], zr};
            CNC_TRY(check_limits(mach, o->op, wz));
        }
    }
    canon_opinfo_t *po = &e->p->ops[o->op];
    po->tip_mm = 0;
    po->clamped = 0;
    if (op->type == MACHINE_OP_DRILL) {
        /* The drill's point is below the full diameter by tools_tip_len: program the tip that
         * much deeper, but never below the stock's bottom or the fixture's top on the drill's
         * axis (a through hole stops there, its last tip_len not full diameter). A plan whose
         * depth is already below that floor is left as planned: moving it up would cut less
         * than the plan says, unseen; the simulator reports the tip in the fixture. */
        const double tip = tools_tip_len(t);
        const double zf = drill_floor(plan, mach, opt->work_zero, o->ab, o->manual, scratch[0],
                                      scratch[1]);
        double zt = zc - tip;
        if (zc < zf - 1e-9) {
            zt = zc;
            po->clamped = 2;
        } else if (zt < zf) {
            zt = zf;
            po->clamped = 1;
        }
        po->tip_mm = zc - zt;
        zc = zt;
        const double wt[3] = {scratch[0], scratch[1], zc};
        CNC_TRY(check_limits(mach, o->op, wt));
    }
    /* the deepest the tip goes below the turned stock's top: what the stick-out must clear */
    po->top = top;
    po->depth = fmax(0, top - zc);
    const int mill = op->type == MACHINE_OP_MILL;
    int ns = 0;
    if (mill) {
        n = merge_collinear(scratch, n, opt->merge_tol_mm);
        /* Arcs (G2/G3) replace runs of the merged points when they stay within the tolerance;
         * the collinear merge comes first, so straight runs stay single lines. */
        if (opt->arc_tol_mm > 0)
            ns = canon_fit_arcs(scratch, n, opt->arc_tol_mm, seg);
        else
            for (ns = 0; ns < n - 1; ns++)
                seg[ns] = (canon_seg_t){.end = ns + 1, .dir = 0};
    }
    /* Rest-aware passes (docs/posts.md "Rest-aware passes"): the path cut into pieces (a
     * straight segment into pieces of twice a rest cell's diagonal, an arc into the merged
     * points it spans), and hp[j], the highest material the operations before this one left
     * within the cutter's reach of piece j, as a work z; the passes start at the highest of
     * them, and each pass cuts only the runs of pieces with material above its level. */
    pieces_t pc = {0};
    light_t lc = {0, zc, 0, 0, zc};
    double start = top;
    if (mill) {
        const double len = rest ? fmax(4 * rest_margin_mm, 0.5) : INFINITY;
        int rc = pieces_build(&pc, scratch, n, seg, ns, len);
        pc.zlo = zc, pc.zhi = top;
        /* one view of the rest stock over the pieces for the heights and every light-cut level */
        rest_view_t *view = NULL;
        if (rc == 0 && rest)
            rc = rest_op_view(plan, mach, opt, o, t, rest, pc.xy, pc.n, zc, top, &view);
        if (rc == 0 && rest)
            rc = rest_view_heights(view, pc.h, pc.mask);
        pc.h0 = NAN;
        if (rc == 0 && rest)
            rc = rest_heights(plan, mach, opt, o, t, rest, pc.xy, 1, NAN, NAN, &pc.h0, NULL);
        if (rc == 0 && rest) {
            pieces_join_arcs(&pc, seg);
            start = -INFINITY;
            for (int j = 0; j < (pc.n > 1 ? pc.n - 1 : 1); j++)
                start = fmax(start, pc.h[j]);
            start = fmax(zc, fmin(top, start));
            if (opt->light)
                rc = light_cut(t, view,
                               op->ae_max > 0 && o->ae_ok ? op->ae_max / plan->norm.scale : 0,
                               &pc, seg, zc, start, &lc);
        }
        rest_view_free(view);
        if (rc < 0) {
            pieces_free(&pc);
            return rc;
        }
        if (!rest) { /* every piece material: no heights */
            free(pc.h);
            free(pc.mask);
            pc.h = NULL;
            pc.mask = NULL;
        }
    }
    po->start = start;

    char buf[160];
    /* Drills: Z is the programmed tip; TIP says how far below the full diameter it is. */
    char tipbuf[48] = "";
    if (op->type == MACHINE_OP_DRILL)
        snprintf(tipbuf, sizeof tipbuf, " TIP%.3f%s", po->tip_mm,
                 po->clamped == 1 ? " CLAMPED" : po->clamped == 2 ? " BELOW FLOOR" : "");
    snprintf(buf, sizeof buf, "OP %d %s T%d D%.3f Z%.3f%s %c%.3f %c%.3f%s", o->op,
             op->type == MACHINE_OP_MILL ? "MILL" : "DRILL", t->number, t->diameter, zc, tipbuf,
             e->p->axis_letter[0], o->ab[0], e->p->axis_letter[1], o->ab[1],
             o->setup == 2 ? " SET-UP 2" : "");
    int rc = push_text(e, CANON_COMMENT, o->op, buf);
    if (rc == 0 && op->type == MACHINE_OP_DRILL) {
        canon_move_t *m;
        if ((rc = move_to(e, CANON_TRAVERSE, o->op, scratch[0], scratch[1], e->st[2], 0)) < 0 ||
            (rc = move_to(e, CANON_TRAVERSE, o->op, scratch[0], scratch[1], zr, 0)) < 0)
            return rc;
        if (!(m = push(e, CANON_DRILL, o->op)))
            return CNC_ENOMEM;
        m->p[2] = zc;
        m->r = zr;
        m->f = t->plunge;
        /* Peck (G83) when the hole is deeper than 3 diameters. */
        m->q = (top - zc) > 3 * t->diameter ? fmin(t->max_doc, t->diameter) : 0;
        return 0; /* G98 with the initial level at zr: the drill ends at zr */
    }
    /* The whole operation's passes; where light pieces lie beside others, also theirs piece
     * by piece (emit_passes, mixed), light_classes cut at the least, the quartiles and the
     * largest of the pieces' ap: the quickest by the estimate is kept, the whole operation's
     * unless another saves LIGHT_MIXED_GAIN of its time (all are safe). */
    const int force = opt->light_pieces > 0;
    const int try_mixed = opt->light_pieces >= 0 &&
                          lc.ap_mx > (force ? 0 : lc.ap * (1 + LIGHT_MIXED_GAIN) + 1e-9);
    int mixed = 0, sh_whole = 0, sh = 0;
    double mixed_ap = 0;
    if (rc == 0) {
        const em_t e0 = *e;
        const canon_prog_t c0 = *e->p;
        rc = emit_passes(e, mach, opt, plan, o, t, top, start, zc, zr, scratch, n, seg, &pc,
                         rest_margin_mm, &lc, 0, &sh_whole, rpts, rdist);
        if (rc == 0 && lc.ap_s > 0) {
            /* the skin's deeper passes are kept only where they are quicker by the estimate:
             * on a short path they may be slowed at its ends (corner_feed) more than they
             * save */
            const double z0 = isnan(e0.st[2]) ? mach->lim[MF_Z][1] : e0.st[2];
            double t_skin = 0, t_plain = 0, pos[5] = {e0.st[0], e0.st[1], z0, e0.st[3], e0.st[4]};
            for (int m = c0.n; m < e->p->n; m++)
                t_skin += move_time(&e->p->m[m], pos, mach);
            passes_rollback(e, &e0, &c0);
            light_t plain = lc;
            plain.ap_s = 0, plain.zs = zc;
            int sh_plain = 0;
            rc = emit_passes(e, mach, opt, plan, o, t, top, start, zc, zr, scratch, n, seg, &pc,
                             rest_margin_mm, &plain, 0, &sh_plain, rpts, rdist);
            double pos2[5] = {e0.st[0], e0.st[1], z0, e0.st[3], e0.st[4]};
            for (int m = c0.n; rc == 0 && m < e->p->n; m++)
                t_plain += move_time(&e->p->m[m], pos2, mach);
            if (rc == 0 && t_skin < t_plain) {
                passes_rollback(e, &e0, &c0);
                sh_whole = 0;
                rc = emit_passes(e, mach, opt, plan, o, t, top, start, zc, zr, scratch, n, seg,
                                 &pc, rest_margin_mm, &lc, 0, &sh_whole, rpts, rdist);
            } else {
                lc = plain, sh_whole = sh_plain;
            }
        }
        if (rc == 0 && try_mixed) {
            /* from where the tool is (z NAN: the machine's Z top, as estimate_time has it) */
            const double z0 = isnan(e0.st[2]) ? mach->lim[MF_Z][1] : e0.st[2];
            double best = 0, best_cut = -1, pos0[5] = {e0.st[0], e0.st[1], z0, e0.st[3], e0.st[4]};
            for (int m = c0.n; m < e->p->n; m++)
                best += move_time(&e->p->m[m], pos0, mach);
            best = force ? INFINITY : best * (1 - LIGHT_MIXED_GAIN);
            /* the cuts: the least ap, its quartiles and the largest (sorted copies) */
            const int npc = pc.n > 1 ? pc.n - 1 : 1;
            double *v = cnc_calloc((size_t)npc, sizeof *v);
            int nv = 0;
            for (int j = 0; v && j < npc; j++)
                if (pc.ap0[j] > 0)
                    v[nv++] = pc.ap0[j];
            if (!v)
                rc = CNC_ENOMEM;
            if (nv > 1)
                qsort(v, (size_t)nv, sizeof *v, cmp_double);
            double cuts[5];
            int nc = 0;
            for (int qi = 0; qi < 5 && nv > 0; qi++) {
                const double cv = v[qi == 4 ? nv - 1 : (nv - 1) * qi / 4];
                if (nc == 0 || cv > cuts[nc - 1] * (1 + 1e-9))
                    cuts[nc++] = cv;
            }
            free(v);
            for (int ci = 0; rc == 0 && ci < nc; ci++) {
                passes_rollback(e, &e0, &c0);
                light_classes(&pc, cuts[ci]);
                sh = 0;
                rc = emit_passes(e, mach, opt, plan, o, t, top, start, zc, zr, scratch, n, seg,
                                 &pc, rest_margin_mm, &lc, 1, &sh, rpts, rdist);
                double tm = 0, pos[5] = {e0.st[0], e0.st[1], z0, e0.st[3], e0.st[4]};
                for (int m = c0.n; rc == 0 && m < e->p->n; m++)
                    tm += move_time(&e->p->m[m], pos, mach);
                /* no more ramps on runs shorter than the cutter, into more than a ring, than the
                 * whole operation's: such a ramp walks inside its own footprint with the
                 * cutter's centre in material, little better than a plunge */
                if (rc == 0 && tm < best && (force || sh <= sh_whole))
                    best = tm, best_cut = cuts[ci];
            }
            if (rc == 0 && (best_cut < 0 || best_cut != cuts[nc - 1])) {
                /* not the last one emitted: again, the best */
                passes_rollback(e, &e0, &c0);
                if (best_cut >= 0)
                    mixed_ap = light_classes(&pc, best_cut);
                rc = emit_passes(e, mach, opt, plan, o, t, top, start, zc, zr, scratch, n, seg,
                                 &pc, rest_margin_mm, &lc, best_cut >= 0, &sh, rpts, rdist);
            } else if (rc == 0)
                mixed_ap = light_classes(&pc, best_cut);
            mixed = rc == 0 && best_cut >= 0;
        }
    }
    po->light_ap = mixed ? mixed_ap : lc.ap;
    if (mixed) { /* the lowest slab among the light pieces */
        po->light_zl = INFINITY;
        for (int j = 0; j < (pc.n > 1 ? pc.n - 1 : 1); j++)
            if (pc.ap[j] > 0)
                po->light_zl = fmin(po->light_zl, pc.zl[j]);
    } else
        po->light_zl = lc.zl;
    po->light_ap_s = mixed ? 0 : lc.ap_s, po->light_zs = lc.zs;
    if (po->light_ap > 0 || po->light_ap_s > 0) {
        e->p->n_light++;
        e->p->n_light_mixed += mixed;
    }
    pieces_free(&pc);
    return rc;
}

/* The time of one move from pos (x y z a b, updated to its end), s. */
static double move_time(const canon_move_t *mv, double pos[5], const machfile_t *m)
{
    double t = 0;
    {
        double z = isnan(mv->p[2]) ? m->lim[MF_Z][1] : mv->p[2];
        double d = sqrt((mv->p[0] - pos[0]) * (mv->p[0] - pos[0]) +
                        (mv->p[1] - pos[1]) * (mv->p[1] - pos[1]) + (z - pos[2]) * (z - pos[2]));
        switch (mv->kind) {
        case CANON_TRAVERSE:
        case CANON_HOME_Z: t += d / m->rapid_xyz * 60; break;
        case CANON_FEED: t += d / mv->f * 60; break;
        case CANON_ARC: {
            /* length r·sweep, the sweep counted from the start in the arc's direction */
            const double ux = pos[0] - mv->c[0], uy = pos[1] - mv->c[1];
            const double vx = mv->p[0] - mv->c[0], vy = mv->p[1] - mv->c[1];
            double sw = mv->dir * atan2(ux * vy - uy * vx, ux * vx + uy * vy);
            if (sw <= 0)
                sw += 2 * M_PI;
            t += hypot(ux, uy) * sw / mv->f * 60;
            break;
        }
        case CANON_INDEX:
            t += fmax(fabs(mv->p[3] - pos[3]), fabs(mv->p[4] - pos[4])) / m->rapid_ab * 60 +
                 m->index_s;
            break;
        case CANON_TOOL_CHANGE: t += m->tool_change_s; break;
        case CANON_DRILL: {
            double depth = mv->r - mv->p[2];
            int pecks = mv->q > 0 ? (int)ceil(depth / mv->q) : 1;
            t += depth / mv->f * 60 + pecks * 2 * depth / m->rapid_xyz * 60;
            z = mv->r;
            break;
        }
        default: break;
        }
        pos[0] = mv->p[0], pos[1] = mv->p[1], pos[2] = z, pos[3] = mv->p[3], pos[4] = mv->p[4];
    }
    return t;
}

static double estimate_time(canon_prog_t *p, const machfile_t *m)
{
    double t = 0, pos[5] = {0, 0, m->lim[MF_Z][1], 0, 0};
    p->setup_cycle_s[0] = p->setup_cycle_s[1] = 0;
    for (int i = 0; i < p->n; i++) {
        const double dt = move_time(&p->m[i], pos, m);
        t += dt;
        p->setup_cycle_s[p->m[i].setup == 2 ? 1 : 0] += dt;
    }
    return t;
}

/* Can the machine cut along rotation R (q = R p) in a set-up: the index solves within the
 * limits and, on a controller without rotary axes, needs no tilt. 0 or CNC_EINVAL (message). */
static int reach(const machfile_t *m, const canon_opts_t *opt, const double R[9], double ab[2],
                 double *phi)
{
    int rc = machfile_solve_index(m, R, ab, phi);
    if (rc < 0)
        return rc;
    if (!opt->rotary && !same_ab(ab, (double[2]){0, 0}))
        return cnc_error_set(CNC_EINVAL, "the post drives no rotary axes");
    return 0;
}

static void rot_times_transpose(const double A[9], const double B[9], double C[9])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] +
                           A[3 * i + 2] * B[3 * j + 2];
}

/* The change-over to set-up `to` (2): the tool up and stopped, the table level, the operator's
 * messages and M0, the machine-readable set-up comment, the second work offset; then spindle and
 * coolant on again when the next operation keeps the tool. */
static int emit_setup_change(em_t *e, const machfile_t *mach, const canon_opts_t *opt, int to,
                             int next_tool)
{
    canon_prog_t *p = e->p;
    canon_move_t *mv;
    /* (an index clearance above the Z travel: straight to the machine top below) */
    if (p->index_z <= mach->lim[MF_Z][1] + 1e-9)
        CNC_TRY(retract_to(e, p->index_z));
    CNC_TRY(stop_and_home(e));
    if (opt->rotary && !same_ab(e->st + 3, (double[2]){0, 0})) {
        e->st[3] = e->st[4] = 0; /* level, for the operator */
        if (!push(e, CANON_INDEX, -1))
            return CNC_ENOMEM;
    }
    const char ax = p->flip_axis == 1 ? 'Y' : 'X';
    char msg[160];
    snprintf(msg, sizeof msg, "MSG, SET-UP %d: turn the part 180 deg about %c, clamp the other end",
             to, ax);
    CNC_TRY(push_text(e, CANON_COMMENT, -1, msg));
    snprintf(msg, sizeof msg, "MSG, touch off G55 at the stock top centre, then cycle start");
    CNC_TRY(push_text(e, CANON_COMMENT, -1, msg));
    if (!push(e, CANON_STOP, -1))
        return CNC_ENOMEM;
    p->n_setup_stops++;
    e->setup = to;
    snprintf(msg, sizeof msg, "CNCNET SETUP N=%d RX=%d RY=%d RZ=0", to, ax == 'X' ? 180 : 0,
             ax == 'Y' ? 180 : 0);
    CNC_TRY(push_text(e, CANON_COMMENT, -1, msg));
    if (!(mv = push(e, CANON_WORK_OFFSET, -1)))
        return CNC_ENOMEM;
    mv->on = to;
    if (e->tool >= 0 && next_tool == e->tool) {
        if (!(mv = push(e, CANON_SPINDLE, -1)))
            return CNC_ENOMEM;
        mv->s = p->tools[e->tool].rpm;
        e->spindle = mv->s > 0;
        if (!(mv = push(e, CANON_COOLANT, -1)))
            return CNC_ENOMEM;
        mv->on = e->coolant = 1;
    }
    return 0;
}

int canon_build(const plan_t *plan_in, const tool_lib_t *lib, const machfile_t *mach,
                const canon_opts_t *opt, canon_prog_t *prog)
{
    memset(prog, 0, sizeof *prog);
    plan_t wp;
    CNC_TRY(plan_copy(plan_in, &wp));
    const plan_t *plan = &wp;
    const int n = plan->n_ops;
    const double mm = 1 / plan->norm.scale;
    plan_stock_size_mm(plan, prog->stock_mm);
    workcell_frame_t frame;
    int rc = workcell_frame_init(&frame, mach, prog->stock_mm, opt->work_zero);
    if (rc < 0) {
        plan_free(&wp);
        return rc;
    }
    memcpy(prog->part_centre, frame.c0, sizeof prog->part_centre);
    prog->index_z = workcell_index_height(&frame, mach);
    prog->n_ops = n;
    prog->n_setups = 1;
    prog->angle_tol_deg = fmax(opt->angle_tol_deg, CANON_MIN_ANGLE_TOL);
    memcpy(prog->work_zero, opt->work_zero, sizeof prog->work_zero);
    prog->axis_letter[0] = mach->rot_letter[0] ? mach->rot_letter[0] : 'A';
    prog->axis_letter[1] = mach->rot_letter[1] ? mach->rot_letter[1] : 'B';
    prog->flip_axis = mach->flip_axis == 1 ? 1 : 0;
    opinfo_t *oi = NULL;
    rest_stock_t *rest = NULL;
    int *ord = NULL;
    double *scratch = NULL, *rpts = NULL, *rdist = NULL;
    canon_seg_t *seg = NULL;
    rc = 0;
    if (n == 0) {
        rc = cnc_error_set(CNC_EINVAL, "the plan has no operations");
        goto done;
    }
    if ((rc = canon_snap_plan(&wp, opt->angle_tol_deg)) < 0)
        goto done;
    prog->n_snapped = rc;
    rc = 0;
    oi = cnc_calloc((size_t)n, sizeof *oi);
    ord = cnc_calloc((size_t)n, sizeof *ord);
    int maxpath = 1;
    for (int i = 0; i < n; i++)
        maxpath = plan->ops[i].n_path > maxpath ? plan->ops[i].n_path : maxpath;
    scratch = cnc_calloc((size_t)maxpath, 2 * sizeof *scratch);
    /* an entry ramp's walk: at most RAMP_MAX_MOVES points, or one traversal of the path */
    const size_t nramp = (size_t)(maxpath > RAMP_MAX_MOVES ? maxpath : RAMP_MAX_MOVES) + 2;
    rpts = cnc_calloc(nramp, 2 * sizeof *rpts);
    rdist = cnc_calloc(nramp, sizeof *rdist);
    seg = cnc_calloc((size_t)maxpath, sizeof *seg);
    prog->planes = cnc_calloc((size_t)n, sizeof *prog->planes);
    prog->ops = cnc_calloc((size_t)n, sizeof *prog->ops);
    if (!oi || !ord || !scratch || !seg || !rpts || !rdist || !prog->planes || !prog->ops) {
        rc = CNC_ENOMEM;
        goto done;
    }
    int n_groups = 0;
    for (int i = 0; i < n && rc == 0; i++) {
        const machine_op_t *op = &plan->ops[i];
        char what[160];
        snprintf(what, sizeof what, "operation %d (%s, radius %.4g mm)", i,
                 op->type == MACHINE_OP_MILL ? "mill" : "drill", op->radius * mm);
        const tool_type_t want = op->type == MACHINE_OP_MILL ? TOOL_MILL : TOOL_DRILL;
        int ti;
        if (op->tool > 0) { /* the library tool the planner chose: that one, or an error */
            ti = tools_find(lib, op->tool);
            const tool_t *lt = ti >= 0 ? &lib->t[ti] : NULL;
            if (!lt)
                ti = cnc_error_set(CNC_EINVAL, "operation %d: T%d is not in %s", i, op->tool,
                                   lib->path);
            else if (lt->type != want)
                ti = cnc_error_set(CNC_EINVAL, "operation %d: T%d is a %s, the operation is a %s",
                                   i, op->tool, tools_type_name(lt->type), tools_type_name(want));
            else if (!(fabs(0.5 * lt->diameter - op->radius * mm) <= opt->tool_tol_mm))
                ti = cnc_error_set(CNC_EINVAL,
                                   "operation %d: T%d has diameter %.4g, the operation needs %.4g "
                                   "(%s, within %g mm on the radius)",
                                   i, op->tool, lt->diameter, 2 * op->radius * mm, lib->path,
                                   opt->tool_tol_mm);
        } else {
            ti = tools_match(lib, want, op->radius * mm, opt->tool_tol_mm, what);
        }
        if (ti < 0) {
            rc = ti;
            break;
        }
        if ((rc = tool_slot(prog, &lib->t[ti])) < 0)
            break;
        oi[i].op = i;
        oi[i].tool = rc;
        oi[i].phase = plan->ops[i].phase;
        oi[i].setup = 1;
        /* Set-up 1 (as clamped), else set-up 2 (the hand flip Rs: the op is solved with
         * R·Rs^T, machfile_setup_rotation), else a manual set-up stop or an error. */
        double Ruse[9];
        memcpy(Ruse, op->R, sizeof Ruse);
        rc = reach(mach, opt, op->R, oi[i].ab, &oi[i].phi);
        if (rc < 0) {
            char why1[512], why2[512];
            snprintf(why1, sizeof why1, "%s", cnc_last_error());
            const int no_rotary = strstr(why1, "no rotary axes") != NULL;
            double Rs[9], R2[9], ab2[2], phi2;
            machfile_setup_rotation(mach, 2, Rs);
            rot_times_transpose(op->R, Rs, R2);
            if (reach(mach, opt, R2, ab2, &phi2) == 0) {
                oi[i].setup = 2;
                oi[i].ab[0] = ab2[0], oi[i].ab[1] = ab2[1];
                oi[i].phi = phi2;
                memcpy(Ruse, R2, sizeof Ruse);
                prog->n_setups = 2;
                rc = 0;
            } else if (!opt->manual_setup) {
                snprintf(why2, sizeof why2, "%s", cnc_last_error());
                const char ax = mach->flip_axis == 1 ? 'Y' : 'X';
                if (no_rotary)
                    rc = cnc_error_set(CNC_EINVAL,
                                       "operation %d (theta_x=%.3f deg, theta_y=%.3f deg): the post "
                                       "drives no rotary axes and the operation is tilted in both "
                                       "set-ups (as clamped, and turned 180 deg about %c) "
                                       "(--manual-setup turns tilted operations into set-up stops)",
                                       i, op->theta[0] * DEG, op->theta[1] * DEG, ax);
                else
                    rc = cnc_error_set(CNC_EINVAL,
                                       "operation %d (theta_x=%.3f deg, theta_y=%.3f deg): %s; in "
                                       "set-up 2 (the part turned 180 deg about %c): %s "
                                       "(--manual-setup turns it into a set-up stop)",
                                       i, op->theta[0] * DEG, op->theta[1] * DEG, why1, ax, why2);
                break;
            } else {
                /* A manual set-up: the operator turns the part as the table would. Recompute
                 * phi for the requested (out-of-limit) angles with unlimited axes. */
                machfile_t free_m = *mach;
                free_m.has_axis[MF_A] = free_m.has_axis[MF_B] = 1;
                free_m.lim[MF_A][0] = free_m.lim[MF_B][0] = -360;
                free_m.lim[MF_A][1] = free_m.lim[MF_B][1] = 360;
                if ((rc = machfile_solve_index(&free_m, op->R, oi[i].ab, &oi[i].phi)) < 0)
                    break;
                oi[i].manual = 1;
            }
        }
        rc = 0;
        plane_setup(plan, mach, opt->work_zero, Ruse, oi[i].ab, oi[i].phi, oi[i].manual,
                    &prog->planes[i]);
        oi[i].group = -1;
        for (int j = 0; j < i; j++)
            if (same_ab(oi[j].ab, oi[i].ab) && oi[j].manual == oi[i].manual &&
                oi[j].setup == oi[i].setup) {
                oi[i].group = oi[j].group;
                break;
            }
        if (oi[i].group < 0)
            oi[i].group = n_groups++;
        ord[i] = i;
    }
    if (rc < 0)
        goto done;
    /* A hand turn (--manual-setup) leaves the part turned, and the set-up-2 flip is stated
     * relative to set-up 1's clamping: one program cannot ask the operator for both without
     * the two disagreeing about where the part is. */
    for (int i = 0; i < n && rc == 0; i++)
        for (int j = 0; j < n && rc == 0; j++)
            if (oi[i].manual && oi[j].setup == 2)
                rc = cnc_error_set(CNC_EINVAL,
                                   "operation %d needs a hand turn (--manual-setup) and operation "
                                   "%d the set-up-2 flip: one program cannot do both; post the "
                                   "plan for a machine that reaches operation %d's direction",
                                   i, j, i);
    if (rc < 0)
        goto done;
    prog->n_orientations = n_groups;
    /* The plan's order, with set-up 2's operations after set-up 1's (one flip). */
    {
        int k = 0;
        for (int s = 1; s <= 2; s++)
            for (int i = 0; i < n; i++)
                if (oi[i].setup == s)
                    ord[k++] = i;
    }
    count_changes(oi, ord, n, &prog->index_plan, &prog->tc_plan);
    if (!opt->keep_order && (rc = group_order(oi, n, ord)) < 0)
        goto done;
    count_changes(oi, ord, n, &prog->index_out, &prog->tc_out);

    /* The first operation always starts with a tool change, whose G53 Z0 retract is the
     * program's first move. */
    em_t e = {.p = prog, .tool = -1, .setup = 1};
    e.st[2] = NAN;
    /* The in-process stock, in the output order (docs/posts.md "Rest-aware passes"): a cell
     * about 1/256 of the stock's longest side (its margin, half a cell's diagonal, is what a
     * later cutter beside an earlier cut's wall in another orientation is asked about too). */
    if (opt->rest) {
        double half[3];
        for (int a = 0; a < 3; a++)
            half[a] = 0.5 * prog->stock_mm[a] / mm;
        const double longest = 2 * fmax(half[0], fmax(half[1], half[2]));
        if (!(rest = rest_stock_new(half, longest / 256))) {
            rc = CNC_ENOMEM;
            goto done;
        }
    }
    const double rest_margin_mm = rest ? rest_stock_margin(rest) * mm : 0;
    { /* ae_ok: no operation before it in the plan that the program runs after it can have
       * changed what it meets (op_box: their swept boxes are apart) */
        int *pos = cnc_calloc((size_t)n + 1, sizeof *pos);
        double *bx = cnc_calloc((size_t)n * 6 + 1, sizeof *bx);
        if (!pos || !bx) {
            free(pos);
            free(bx);
            rc = CNC_ENOMEM;
            goto done;
        }
        const double ztop = sqrt(plan->stock_half[0] * plan->stock_half[0] +
                                 plan->stock_half[1] * plan->stock_half[1] +
                                 plan->stock_half[2] * plan->stock_half[2]);
        for (int k = 0; k < n; k++)
            pos[oi[ord[k]].op] = k;
        for (int i = 0; i < n; i++)
            op_box(&plan->ops[i], ztop, bx + 6 * i, bx + 6 * i + 3);
        for (int i = 0; i < n; i++) { /* oi[i].op == i */
            oi[i].ae_ok = plan->ops[i].ae_max > 0;
            for (int j = 0; j < i && oi[i].ae_ok; j++)
                if (pos[j] > pos[i] && boxes_meet(bx + 6 * i, bx + 6 * i + 3, bx + 6 * j, bx + 6 * j + 3))
                    oi[i].ae_ok = 0;
        }
        free(pos);
        free(bx);
    }
    for (int k = 0; k < n && rc == 0; k++) {
        const opinfo_t *o = &oi[ord[k]];
        canon_opinfo_t *po = &prog->ops[o->op];
        po->setup = o->setup;
        po->tool = o->tool;
        po->manual = o->manual;
        po->ab[0] = o->ab[0], po->ab[1] = o->ab[1];
        po->order = k;
        const machine_op_t *mop = &plan->ops[o->op];
        if (rest && mop->type == MACHINE_OP_MILL) {
            int left = rest_has_material(plan, mach, opt, o, &prog->tools[o->tool], rest, scratch);
            if (left < 0) {
                rc = left;
                break;
            }
            if (!left) {
                /* Nothing of the stock is left within its reach: no set-up change, tool change,
                 * index or pass for it, a comment in its place. */
                char msg[120];
                snprintf(msg, sizeof msg, "OP %d MILL T%d SKIPPED: NO MATERIAL LEFT IN ITS REACH",
                         o->op, prog->tools[o->tool].number);
                po->skipped = 1;
                prog->n_rest_skipped++;
                rc = push_text(&e, CANON_COMMENT, o->op, msg);
                continue;
            }
        }
        /* The set-up change after the skip test: it restarts the spindle for the tool it is
         * told comes next, which must be the next operation emitted, and a set-up whose
         * operations are all skipped needs no flip. */
        if (o->setup != e.setup && (rc = emit_setup_change(&e, mach, opt, o->setup, o->tool)) < 0)
            break;
        if (o->tool != e.tool && (rc = emit_tool_change(&e, o->tool)) < 0)
            break;
        if (!same_ab(o->ab, e.st + 3)) {
            /* An index clearance above the machine's Z travel (a tall vise on a short Z): the
             * machine top instead, the highest the tool goes, which the simulator also counts
             * as retracted (docs/sim.md no-retract); its swept checks judge the turn. */
            if (prog->index_z > mach->lim[MF_Z][1] + 1e-9) {
                const int up = !isnan(e.st[2]);
                e.st[2] = NAN;
                if (up && !push(&e, CANON_HOME_Z, -1)) {
                    rc = CNC_ENOMEM;
                    break;
                }
            } else if ((rc = retract_to(&e, prog->index_z)) < 0)
                break;
            if (o->manual) {
                char msg[160];
                /* Spindle off and tool up before anyone reaches into the machine. */
                canon_move_t *mv;
                if (!(mv = push(&e, CANON_COOLANT, -1)) || !(mv->on = 0, mv = push(&e, CANON_SPINDLE, -1))) {
                    rc = CNC_ENOMEM;
                    break;
                }
                mv->s = 0;
                e.st[2] = NAN;
                e.st[3] = o->ab[0], e.st[4] = o->ab[1];
                if (!push(&e, CANON_HOME_Z, -1)) {
                    rc = CNC_ENOMEM;
                    break;
                }
                snprintf(msg, sizeof msg, "CNCNET SETUP A=%.3f B=%.3f", o->ab[0], o->ab[1]);
                if ((rc = push_text(&e, CANON_COMMENT, o->op, msg)) < 0)
                    break;
                snprintf(msg, sizeof msg,
                         "SET UP: TURN THE PART AS A TABLE AT %c=%.3f %c=%.3f WOULD, THEN RESUME",
                         prog->axis_letter[0], o->ab[0], prog->axis_letter[1], o->ab[1]);
                if ((rc = push_text(&e, CANON_STOP, o->op, msg)) < 0)
                    break;
                prog->n_setup_stops++;
                if (!(mv = push(&e, CANON_SPINDLE, -1))) {
                    rc = CNC_ENOMEM;
                    break;
                }
                mv->s = prog->tools[e.tool].rpm;
                if (!(mv = push(&e, CANON_COOLANT, -1))) {
                    rc = CNC_ENOMEM;
                    break;
                }
                mv->on = 1;
            } else {
                e.st[3] = o->ab[0], e.st[4] = o->ab[1];
                if (!push(&e, CANON_INDEX, o->op)) {
                    rc = CNC_ENOMEM;
                    break;
                }
            }
        }
        if (rest)
            rest_stock_set_group(rest, o->setup); /* swept paths: not across a manual turn */
        rc = emit_op(&e, plan, mach, opt, o, rest, rest_margin_mm, scratch, seg, rpts, rdist);
        if (rc == 0 && rest) {
            /* Carve what the program cuts, not the plan's op: the matched tool may be up to
             * tool_tol_mm smaller than the plan's radius, the emitted path strays up to
             * merge_tol (+ arc_tol) from the plan's, and a drill whose tip the post raised
             * (clamped to the floor, or a plan already below it) has its full diameter that
             * much higher than the plan's depth. */
            machine_op_t cut = *mop;
            const tool_t *t = &prog->tools[o->tool];
            cut.radius = fmin(mop->radius, 0.5 * t->diameter / mm);
            if (mop->type == MACHINE_OP_MILL)
                cut.radius -= (fmax(opt->arc_tol_mm, 0) + fmax(opt->merge_tol_mm, 0)) / mm;
            else
                cut.depth += fmax(0, tools_tip_len(t) - po->tip_mm) / mm;
            rc = rest_stock_carve(rest, &cut);
            /* the same cut in this frame's column map, from the merged path emit_op cut (the
             * emitted moves stray from it by no more than the radius taken off above) */
            if (rc == 0 && mop->type == MACHINE_OP_MILL && !po->skipped) {
                double M[9], c[3];
                const double zc = op_work_path(plan, mach, opt, o, scratch);
                /* as emit_op merges it: the swept-path records (rest.h) then match a later
                 * operation's pieces along the same lines segment for segment */
                const int nm = merge_collinear(scratch, mop->n_path, opt->merge_tol_mm);
                if ((rc = rest_frame(plan, mach, opt, o, M, c)) == 0)
                    rc = rest_stock_carve_columns(rest, M, c, 1 / plan->norm.scale, scratch, nm,
                                                  cut.radius * mm, zc);
                /* the merged path is the moves emitted (lines through its points; arcs stray up
                 * to arc_tol), the cutter the tool's own or the plan's radius if smaller */
                const double r_swept =
                    fmin(mop->radius * mm, 0.5 * t->diameter) - fmax(opt->arc_tol_mm, 0);
                if (rc == 0 && r_swept > 0)
                    rc = rest_stock_record_sweep(rest, M, c, 1 / plan->norm.scale, scratch, nm,
                                                 r_swept, zc);
            }
        }
    }
    if (rc < 0)
        goto done;
    {
        canon_move_t *mv;
        if (!(mv = push(&e, CANON_COOLANT, -1)) || (mv->on = 0, !(mv = push(&e, CANON_SPINDLE, -1)))) {
            rc = CNC_ENOMEM;
            goto done;
        }
        mv->s = 0;
        e.st[2] = NAN;
        if (!push(&e, CANON_HOME_Z, -1)) {
            rc = CNC_ENOMEM;
            goto done;
        }
        if (opt->rotary && !same_ab(e.st + 3, (double[2]){0, 0})) {
            e.st[3] = e.st[4] = 0;
            if (!push(&e, CANON_INDEX, -1)) {
                rc = CNC_ENOMEM;
                goto done;
            }
        }
    }
    /* The output's counts without the operations the rest stock skipped: the header and the
     * set-up sheet describe the program as written. */
    if (prog->n_rest_skipped) {
        int k = 0;
        for (int i = 0; i < n; i++)
            if (!prog->ops[oi[ord[i]].op].skipped)
                ord[k++] = ord[i];
        count_changes(oi, ord, k, &prog->index_out, &prog->tc_out);
    }
    prog->cycle_s = estimate_time(prog, mach);
done:
    rest_stock_free(rest);
    free(oi);
    free(ord);
    free(scratch);
    free(seg);
    free(rpts);
    free(rdist);
    plan_free(&wp);
    if (rc < 0)
        canon_free(prog);
    return rc < 0 ? rc : 0;
}

/* ---- the motion as rs274 prints it ----------------------------------------------------- */

static int motion_line(FILE *f, const char *kind, const double s[5], double k)
{
    return fprintf(f, "%s %.6f %.6f %.6f %.6f %.6f\n", kind, s[0] * k, s[1] * k, s[2] * k, s[3],
                   s[4]) < 0
               ? cnc_error_set(CNC_EIO, "cannot write the motion file")
               : 0;
}

/* v (mm) as the controller reads it back from a word printed with dec decimals in unit 1/k. */
static double as_printed(double v, double k, int dec)
{
    if (dec < 0)
        return v;
    double s = pow(10, dec);
    return round(v * k * s) / s / k;
}

int canon_write_motion(FILE *f, const canon_prog_t *prog, int inch, int dec)
{
    /* rs274 starts at the origin, prints tool-tip positions in the work frame (so machine Z0
     * after G53 shows as minus the active tool length) and expands canned cycles
     * (interp_cycles.cc: G81 feed/retract; G83 pecks with G83_RAPID_DELTA = 0.010 in). */
    const double k = inch ? 1 / 25.4 : 1;
    double s[5] = {0, 0, 0, 0, 0}, tl = 0;
    int home = 1; /* at machine Z0: a new tool length offset moves the printed Z with it */
    for (int i = 0; i < prog->n; i++) {
        const canon_move_t *m = &prog->m[i];
        switch (m->kind) {
        case CANON_TRAVERSE:
        case CANON_FEED:
            s[0] = m->p[0], s[1] = m->p[1], s[2] = isnan(m->p[2]) ? -tl : m->p[2];
            home = isnan(m->p[2]);
            CNC_TRY(motion_line(f, m->kind == CANON_FEED ? "FEED" : "TRAVERSE", s, k));
            break;
        case CANON_HOME_Z:
            s[2] = -tl;
            home = 1;
            CNC_TRY(motion_line(f, "TRAVERSE", s, k));
            break;
        case CANON_ARC: {
            /* The controller's centre is the printed start plus the printed I, J. */
            const double cx = as_printed(s[0], k, dec) + as_printed(m->c[0] - s[0], k, dec);
            const double cy = as_printed(s[1], k, dec) + as_printed(m->c[1] - s[1], k, dec);
            s[0] = m->p[0], s[1] = m->p[1], s[2] = m->p[2];
            home = 0;
            if (fprintf(f, "ARC %.6f %.6f %.6f %.6f %.6f %.6f %.6f %d\n", s[0] * k, s[1] * k,
                        s[2] * k, s[3], s[4], cx * k, cy * k, m->dir) < 0)
                return cnc_error_set(CNC_EIO, "cannot write the motion file");
            break;
        }
        case CANON_TOOL_CHANGE:
            tl = prog->tools[m->tool].length;
            if (home)
                s[2] = -tl;
            break;
        case CANON_INDEX:
            s[3] = m->p[3], s[4] = m->p[4];
            CNC_TRY(motion_line(f, "TRAVERSE", s, k));
            break;
        case CANON_DRILL: {
            /* The cycle's pecks are computed by the controller from the printed R, Q and Z. */
            const double r = as_printed(m->r, k, dec), zb = as_printed(m->p[2], k, dec);
            const double q = as_printed(m->q, k, dec);
            s[0] = m->p[0], s[1] = m->p[1];
            CNC_TRY(motion_line(f, "TRAVERSE", s, k));
            s[2] = fmax(s[2], r);
            CNC_TRY(motion_line(f, "TRAVERSE", (double[5]){s[0], s[1], r, s[3], s[4]}, k));
            const double old = s[2];
            if (q > 0)
                for (double d = r - q; d > zb; d -= q) {
                    s[2] = d;
                    CNC_TRY(motion_line(f, "FEED", s, k));
                    s[2] = r;
                    CNC_TRY(motion_line(f, "TRAVERSE", s, k));
                    s[2] = d + 0.254;
                    CNC_TRY(motion_line(f, "TRAVERSE", s, k));
                }
            s[2] = zb;
            CNC_TRY(motion_line(f, "FEED", s, k));
            s[2] = old; /* G98: back to the initial level (= R here) */
            CNC_TRY(motion_line(f, "TRAVERSE", s, k));
            break;
        }
        default: break;
        }
    }
    return 0;
}

/* ---- the plan's hash --------------------------------------------------------------------- */

typedef struct {
    uint32_t crc;
} hash_t;

static void hash_num(hash_t *h, double v)
{
    char b[40];
    int n = snprintf(b, sizeof b, "%.17g;", v);
    h->crc = cnc_crc32(h->crc, b, (size_t)(n > 0 && n < (int)sizeof b ? n : 0));
}

uint32_t canon_plan_crc32(const plan_t *p)
{
    hash_t h = {0};
    h.crc = cnc_crc32(h.crc, "cncnet-plan-hash 1;", 19);
    for (int a = 0; a < 3; a++)
        hash_num(&h, p->norm.center[a]);
    hash_num(&h, p->norm.scale);
    hash_num(&h, p->allowance_mm);
    for (int a = 0; a < 3; a++)
        hash_num(&h, p->stock_half[a]);
    hash_num(&h, p->n_mill_tools);
    for (int i = 0; i < p->n_mill_tools && i < PLAN_MAX_TOOLS; i++)
        hash_num(&h, p->mill_radii[i]);
    hash_num(&h, p->n_drill_tools);
    for (int i = 0; i < p->n_drill_tools && i < PLAN_MAX_TOOLS; i++)
        hash_num(&h, p->drill_radii[i]);
    hash_num(&h, p->n_ops);
    for (int i = 0; i < p->n_ops; i++) {
        const machine_op_t *op = &p->ops[i];
        hash_num(&h, op->type);
        hash_num(&h, op->theta[0]);
        hash_num(&h, op->theta[1]);
        hash_num(&h, op->radius);
        hash_num(&h, op->depth);
        hash_num(&h, op->tool);
        hash_num(&h, op->n_path);
        for (int k = 0; k < 2 * op->n_path && op->path; k++)
            hash_num(&h, op->path[k]);
    }
    return h.crc;
}
