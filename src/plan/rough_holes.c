/* rough_holes.c — holes as holes: each cylindrical hole of the part drilled or milled on its
 * own axis (rough.h, docs/drilling.md). */
#include "plan/rough.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846
#define BISECT_STEPS 24
#define MILL_CHORD_MM 0.002 /* the spiral's chord error at the wall */

const char *rough_hole_action_name(rough_hole_action_t a)
{
    static const char *n[] = {"drilled", "milled", "partial", "left"};
    return a >= 0 && a <= ROUGH_HOLE_LEFT ? n[a] : "?";
}

typedef struct {
    const rough_holes_opts_t *o;
    plan_t *plan;
    double sc;       /* normalised units per mm */
    double *tri;     /* (nt, 9) the part's triangles, normalised */
    int nt;
    double *sub;     /* the triangles near the current hole's axis */
    int nsub;
} hctx_t;

/* +Z, the one direction of a plan without rotations (the roughing plan's, rough.c) */
static int from_top(const double a[3]) { return a[2] > 1 - 1e-9; }

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void basis(const double a[3], double u[3], double v[3])
{
    double h[3] = {0, 0, 0};
    h[fabs(a[0]) < 0.6 ? 0 : (fabs(a[1]) < 0.6 ? 1 : 2)] = 1;
    u[0] = a[1] * h[2] - a[2] * h[1];
    u[1] = a[2] * h[0] - a[0] * h[2];
    u[2] = a[0] * h[1] - a[1] * h[0];
    double L = sqrt(dot3(u, u));
    for (int i = 0; i < 3; i++)
        u[i] /= L;
    v[0] = a[1] * u[2] - a[2] * u[1];
    v[1] = a[2] * u[0] - a[0] * u[2];
    v[2] = a[0] * u[1] - a[1] * u[0];
}

/* The plan angles whose tool direction R^T e_z (the third row of R = Ry(ty) Rx(tx), machine.h)
 * is the unit vector a: (-sin ty, cos ty sin tx, cos ty cos tx) = a. */
static void dir_to_theta(const double a[3], double *tx, double *ty)
{
    *ty = asin(fmax(-1, fmin(1, -a[0])));
    *tx = atan2(a[1], a[2]);
}

/* An operation on axis a (unit, towards the tool) through the normalised point p0 (on the
 * entry plane), tip (mill) or full-diameter depth (drill) t below p0 along the axis; the path
 * is p0 + x u + y v for the nxy points xy (NULL: p0 itself). */
static void make_op(machine_op_t *op, double *path_buf, machine_op_type_t type, const double a[3],
                    const double p0[3], double t, double radius, const double *xy, int nxy)
{
    memset(op, 0, sizeof *op);
    op->type = type;
    dir_to_theta(a, &op->theta[0], &op->theta[1]);
    machine_op_update_rotation(op);
    double u[3], v[3];
    basis(a, u, v);
    int n = xy ? nxy : 1;
    for (int k = 0; k < n; k++) {
        double p[3];
        for (int i = 0; i < 3; i++)
            p[i] = p0[i] + (xy ? xy[2 * k] * u[i] + xy[2 * k + 1] * v[i] : 0);
        path_buf[2 * k] = op->R[0] * p[0] + op->R[1] * p[1] + op->R[2] * p[2];
        path_buf[2 * k + 1] = op->R[3] * p[0] + op->R[4] * p[1] + op->R[5] * p[2];
    }
    op->depth = op->R[6] * p0[0] + op->R[7] * p0[1] + op->R[8] * p0[2] - t;
    op->radius = radius;
    op->n_path = n;
    op->path = path_buf;
}

/* The part's triangles within reach of the axis line (p0, a): those whose bounding sphere comes
 * within rmax of it, into c->sub. */
static void near_axis(hctx_t *c, const double p0[3], const double a[3], double rmax)
{
    c->nsub = 0;
    for (int t = 0; t < c->nt; t++) {
        const double *q = c->tri + 9 * (size_t)t;
        double cen[3], rb = 0;
        for (int i = 0; i < 3; i++)
            cen[i] = (q[i] + q[3 + i] + q[6 + i]) / 3;
        for (int k = 0; k < 3; k++) {
            double d[3] = {q[3 * k] - cen[0], q[3 * k + 1] - cen[1], q[3 * k + 2] - cen[2]};
            rb = fmax(rb, sqrt(dot3(d, d)));
        }
        double d[3] = {cen[0] - p0[0], cen[1] - p0[1], cen[2] - p0[2]};
        double s = dot3(d, a), o2 = dot3(d, d) - s * s;
        if (sqrt(fmax(0, o2)) <= rmax + rb)
            memcpy(c->sub + 9 * (size_t)c->nsub++, q, 9 * sizeof *q);
    }
}

/* The spiral of a hole-milling pass: from the axis out to radius cr in turns at most `pitch`
 * apart, then one full turn at cr (normalised, in the plane's u, v). Returns the point count
 * (xy NULL: count only). */
static int spiral(double cr, double pitch, double chord, double *xy)
{
    double dth = 2 * acos(fmax(-1, 1 - chord / fmax(cr, 1e-12)));
    dth = fmin(dth, PI / 8);
    int n = 0;
    double th = 0, turns = ceil(cr / pitch - 1e-9);
    double end = 2 * PI * (turns + 1);
    for (;; th += dth) {
        if (th > end)
            th = end;
        double rho = fmin(cr, cr * th / (2 * PI * turns));
        if (xy) {
            xy[2 * n] = rho * cos(th);
            xy[2 * n + 1] = rho * sin(th);
        }
        n++;
        if (th >= end)
            break;
    }
    return n;
}

/* The tool's index of `type` in the plan's tool set for radius r, adding it if missing. */
static int plan_tool_slot(plan_t *p, machine_op_type_t type, double r, const tool_t *tl)
{
    double *set = type == MACHINE_OP_MILL ? p->mill_radii : p->drill_radii;
    int *n = type == MACHINE_OP_MILL ? &p->n_mill_tools : &p->n_drill_tools;
    for (int i = 0; i < *n; i++)
        if (set[i] == r)
            return i;
    if (*n >= PLAN_MAX_TOOLS)
        return PLAN_MAX_TOOLS; /* full: the hole is left (emit), the run goes on */
    set[*n] = r;
    return (*n)++;
}

/* One way into a hole: its entry point (normalised), the direction towards the tool, the set-up
 * that reaches it, and the deepest the tip may go there for the fixture (normalised, along -a
 * from the entry; INFINITY: no bound). */
typedef struct {
    double p0[3], a[3];
    int setup;
    double floor_t;
    double out_t;   /* from p0 along +a to where the axis leaves the stock (normalised) */
} entry_t;

static void entry_init(const hctx_t *c, entry_t *e, const double p_mm[3], const double a[3])
{
    const plan_t *p = c->plan;
    norm_to_unit(&p->norm, p_mm, e->p0);
    memcpy(e->a, a, sizeof e->a);
    /* without rotations the plan has one orientation: an entry along any axis but +Z would
     * be a second set-up (a through hole's lower end turned up) that the plan may not have */
    e->setup = c->o->top_only && !from_top(a) ? 0 : machfile_setup_for(c->o->mach, a);
    e->floor_t = INFINITY;
    e->out_t = INFINITY;
    for (int i = 0; i < 3; i++)
        if (fabs(a[i]) > 1e-12)
            e->out_t = fmin(e->out_t, ((a[i] > 0 ? 1 : -1) * p->stock_half[i] - e->p0[i]) / a[i]);
    e->out_t = fmax(0, e->out_t);
    const rough_fixture_t *fx = c->o->fixture;
    if (e->setup > 0 && fx && fx->use) {
        /* the set-up frame's z of p0 - t a must stay at or above floor_z for a tool axis within
         * 45 degrees of the set-up's vertical (as the training stage's limits, model.h) */
        const double *Rs = fx->Rs[e->setup - 1];
        double az = Rs[6] * a[0] + Rs[7] * a[1] + Rs[8] * a[2];
        double pz = Rs[6] * e->p0[0] + Rs[7] * e->p0[1] + Rs[8] * e->p0[2];
        if (az >= cos(PI / 4))
            e->floor_t = (pz - fx->floor_z[e->setup - 1]) / az;
    }
}

/* One tool on one entry of a hole: what the depth search varies. */
typedef struct {
    const hctx_t *c;
    const tool_t *tl;
    const entry_t *e;
    double r, tol, R_hole, tip; /* normalised: cutter radius, cut tolerance, hole radius, point */
    machine_op_type_t type;
    const double *xy;           /* the milling spiral (u, v about the axis); NULL: a drill */
    int nxy;
    double *buf, *buf2;         /* path scratch */
} probe_t;

/* May the tool go to depth t (a drill's full diameter, a mill's tip; normalised, below the
 * entry along the axis)? The cutter cuts no part beyond tol, and every segment of the assembly
 * above the flutes, swept along the same path, stays clear: one no wider than the hole rides
 * inside it (tol), a wider one keeps the planner's clearance (ROUGH_ASSEMBLY_CLEAR_MM). */
static int probe_ok(const probe_t *pr, double t)
{
    const hctx_t *c = pr->c;
    machine_op_t op;
    make_op(&op, pr->buf, pr->type, pr->e->a, pr->e->p0, t, pr->r, pr->xy, pr->nxy);
    if (machine_op_gouges(&op, c->sub, c->nsub, pr->tol))
        return 0;
    /* The gouge check cuts the machining model's 118 degree point (MACHINE_DRILL_TIP_RATIO); a
     * drill of a sharper point reaches deeper on its axis: checked again with the model's cone
     * lowered until its tip is the drill's own (a wider cone over the same tip: conservative). */
    const double extra = pr->type == MACHINE_OP_DRILL
                             ? fmax(0, pr->tip - pr->r * MACHINE_DRILL_TIP_RATIO) : 0;
    if (extra > 0) {
        make_op(&op, pr->buf, pr->type, pr->e->a, pr->e->p0, t + extra, pr->r, pr->xy, pr->nxy);
        if (machine_op_gouges(&op, c->sub, c->nsub, pr->tol))
            return 0;
    }
    const double t_tip = t + pr->tip;
    tool_seg_t seg[TOOL_MAX_SEGS];
    int ns = tools_profile(pr->tl, seg);
    /* the fixture and the table of its set-up: the assembly's outline (widened by the spiral
     * and the planner's clearance), sampled every mm from the tip to the spindle nose, stays out
     * of every keep-out box (set-up frame) */
    const rough_fixture_t *fx = c->o->fixture;
    if (fx && fx->use && pr->e->setup > 0) {
        const int su = pr->e->setup - 1;
        const double *Rs = fx->Rs[su];
        const machfile_t *mf = c->o->mach;
        double top = pr->tl->length + (mf->spindle_nose_len > 0 ? mf->spindle_nose_len : 0);
        double off = 0;
        for (int k = 0; k < pr->nxy; k++)
            off = fmax(off, hypot(pr->xy[2 * k], pr->xy[2 * k + 1]));
        double as[3]; /* the axis in the set-up frame: a disc across it of radius R spans
                       * R sqrt(1 - as_i^2) along set-up axis i */
        for (int i = 0; i < 3; i++)
            as[i] = Rs[3 * i] * pr->e->a[0] + Rs[3 * i + 1] * pr->e->a[1] + Rs[3 * i + 2] * pr->e->a[2];
        for (double z = 0; z <= top + 1e-9; z += 1.0) {
            /* the cutting part may reach as far as its radius; the rest keeps the clearance */
            double rad = z <= pr->tl->length ? tools_radius_at(pr->tl, z)
                                             : 0.5 * mf->spindle_nose_d;
            double cl = z > pr->tl->flute_len ? ROUGH_ASSEMBLY_CLEAR_MM : 0;
            double R = (rad + cl) * c->sc + off, p[3], q[3];
            for (int i = 0; i < 3; i++)
                p[i] = pr->e->p0[i] - (t_tip - z * c->sc) * pr->e->a[i];
            for (int i = 0; i < 3; i++)
                q[i] = Rs[3 * i] * p[0] + Rs[3 * i + 1] * p[1] + Rs[3 * i + 2] * p[2];
            for (int b = 0; b < fx->n_box[su]; b++) {
                int in = 1;
                for (int i = 0; i < 3 && in; i++) {
                    double e = R * sqrt(fmax(0, 1 - as[i] * as[i]));
                    in = q[i] > fx->box_lo[su][b][i] - e && q[i] < fx->box_hi[su][b][i] + e;
                }
                if (in)
                    return 0;
            }
        }
    }
    for (int i = 0; i < ns; i++) {
        if (seg[i].part == TOOL_PART_FLUTE)
            continue;
        double rs = fmax(seg[i].r0, seg[i].r1);
        int wide = rs * c->sc > pr->R_hole + 1e-12;
        double cl = wide ? ROUGH_ASSEMBLY_CLEAR_MM : 0;
        machine_op_t s;
        make_op(&s, pr->buf2, MACHINE_OP_MILL, pr->e->a, pr->e->p0, t_tip - (seg[i].z0 - cl) * c->sc,
                (rs + cl) * c->sc, pr->xy, pr->nxy);
        if (machine_op_gouges(&s, c->sub, c->nsub, wide ? 1e-9 : pr->tol))
            return 0;
    }
    return 1;
}

/* The deepest depth in [0, tmax] that probe_ok accepts (deeper never fits better), -1 if none. */
static double deepest(const probe_t *pr, double tmax)
{
    if (!(tmax > 0))
        return -1;
    if (probe_ok(pr, tmax))
        return tmax;
    double lo = 0, hi = tmax;
    if (!probe_ok(pr, lo))
        return -1;
    for (int k = 0; k < BISECT_STEPS; k++) {
        double mid = 0.5 * (lo + hi);
        if (probe_ok(pr, mid))
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

/* Append the operation of pr at depth t to the plan. */
static int emit(hctx_t *c, const probe_t *pr, double t)
{
    machine_op_t op;
    make_op(&op, pr->buf, pr->type, pr->e->a, pr->e->p0, t, pr->r, pr->xy, pr->nxy);
    if (c->plan->n_ops >= PLAN_MAX_OPS || op.n_path > PLAN_MAX_PATH ||
        plan_tool_slot(c->plan, pr->type, pr->r, pr->tl) >= PLAN_MAX_TOOLS)
        return 1; /* no room in the plan: not an error of the run */
    CNC_TRY(plan_add_op(c->plan, op.type, op.theta[0], op.theta[1], op.radius, op.depth, op.path,
                        op.n_path));
    c->plan->ops[c->plan->n_ops - 1].tool = pr->tl->number;
    c->plan->ops[c->plan->n_ops - 1].phase = MACHINE_PHASE_HOLES;
    return 0;
}

/* Does end mill tl orbit in hole h: its spiral out to at least ROUGH_HOLE_MIN_ORBIT of its
 * diameter (make_with's spiral radius, without the facet allowance)? */
static int hole_orbits(const hole_t *h, const tool_t *tl)
{
    const double cr = 0.5 * (h->diameter - tl->diameter) - ROUGH_HOLE_MILL_GAP_MM;
    return cr >= ROUGH_HOLE_MIN_ORBIT * tl->diameter;
}

/* Make hole h (mm) with tool tl from its entries: the deepest the tool goes from the first
 * entry, then (through) the rest from the other. Sets *covered (share of the length made) and
 * appends the ops when emit_ops; returns the ops (or would-be ops) count, or CNC_E*. */
static int make_with(hctx_t *c, const hole_t *h, const tool_t *tl, int emit_ops, double *covered,
                     int *setup, char *why, size_t nwhy)
{
    /* The wall's facets lie up to sag + fit_error inside the fitted circle. The mesh is the
     * part we are judged against (cncnet sim --target): cut into them by at most
     * ROUGH_HOLE_FACET_CUT_MM (a fine tessellation of a round CAD hole: the drill of its
     * diameter), and on a coarser one aim inside the circle by the rest, so that no cut goes
     * deeper into the facets than that (a 10.8 mm hole milled to its circle cut 0.8 mm into
     * its flats on a real part). */
    const double facet = h->sag + h->fit_error;
    const double over = fmax(0, facet - ROUGH_HOLE_FACET_CUT_MM);
    const double sc = c->sc, R = (0.5 * h->diameter - over) * sc, L = h->depth * sc;
    const int drill = tl->type == TOOL_DRILL;
    const double tol = (fmin(facet, ROUGH_HOLE_FACET_CUT_MM) + 0.002) * sc;
    entry_t e[2];
    int ne = 0;
    double back[3], na[3] = {-h->axis[0], -h->axis[1], -h->axis[2]};
    for (int i = 0; i < 3; i++)
        back[i] = h->entry[i] - h->depth * h->axis[i];
    entry_init(c, &e[ne++], h->entry, h->axis);
    if (h->through)
        entry_init(c, &e[ne++], back, na);
    if (ne == 2 && e[0].setup != 1 && e[1].setup == 1) { /* set-up 1 first */
        entry_t t = e[0];
        e[0] = e[1];
        e[1] = t;
    }
    probe_t pr = {.c = c, .tl = tl, .r = 0.5 * tl->diameter * sc, .tol = tol, .R_hole = R,
                  .type = drill ? MACHINE_OP_DRILL : MACHINE_OP_MILL};
    pr.tip = drill ? tools_tip_len(tl) * sc : 0;
    double *xy = NULL;
    int nxy = 0;
    if (!drill) {
        double cr = R - pr.r - ROUGH_HOLE_MILL_GAP_MM * sc;
        if (!(cr > 0)) {
            snprintf(why, nwhy, "T%d is too wide to move in the hole", tl->number);
            return 0;
        }
        nxy = spiral(cr, fmin(pr.r, cr), MILL_CHORD_MM * sc, NULL);
        xy = cnc_calloc((size_t)nxy * 2, sizeof *xy);
        if (!xy)
            return CNC_ENOMEM;
        spiral(cr, fmin(pr.r, cr), MILL_CHORD_MM * sc, xy);
    }
    pr.xy = xy;
    pr.nxy = nxy;
    double *buf = cnc_calloc((size_t)(nxy > 1 ? nxy : 1) * 4, sizeof *buf);
    if (!buf) {
        free(xy);
        return CNC_ENOMEM;
    }
    pr.buf = buf;
    pr.buf2 = buf + 2 * (nxy > 1 ? nxy : 1);
    const double brk = h->through ? ROUGH_HOLE_BREAK_MM * sc : 0;
    double done = 0; /* full-diameter length made from the first entry */
    int nops = 0, rc = 0;
    *setup = 0;
    why[0] = 0;
    for (int k = 0; k < ne && rc == 0; k++) {
        const entry_t *en = &e[k];
        double need = k == 0 ? L + brk : L - done + 0.2 * sc; /* the second overlaps a little */
        if (done >= L - 1e-9 * sc)
            break;
        if (en->setup == 0) {
            snprintf(why, nwhy, "%s", c->o->top_only
                                          ? "rotations are off: only from the top"
                                          : "the machine cannot index to the hole's axis from "
                                            "this side");
            continue;
        }
        /* the tip above the floor, and only the flutes below the stock's surface along the axis:
         * whatever the milling passes left round the entry, only the cutting part meets it */
        double tmax = fmin(need, en->floor_t - pr.tip);
        double flute_t = (tl->flute_len - (drill ? 0.5 : 0)) * sc - en->out_t - pr.tip;
        tmax = fmin(tmax, flute_t);
        if (tmax < need - 1e-9 * sc)
            snprintf(why, nwhy, "%s", en->floor_t - pr.tip < need
                                          ? "the vise's jaws bound the depth"
                                          : "deeper below the stock's surface than the flutes");
        pr.e = en;
        double t = deepest(&pr, tmax);
        if (t < 0.05 * L) {
            snprintf(why, nwhy, "T%d's assembly would touch the part", tl->number);
            continue;
        }
        if (t < tmax - 1e-6 * sc)
            snprintf(why, nwhy, "T%d's assembly would touch the part deeper", tl->number);
        if (emit_ops && (rc = emit(c, &pr, t)) != 0) {
            if (rc > 0) {
                snprintf(why, nwhy, "no room in the plan for T%d's operation (%d tools or %d "
                                    "operations or %d path points at most)",
                         tl->number, PLAN_MAX_TOOLS, PLAN_MAX_OPS, PLAN_MAX_PATH);
                rc = 0;
            }
            break;
        }
        if (!*setup)
            *setup = en->setup;
        nops++;
        done = fmin(L, done + t);
    }
    free(xy);
    free(buf);
    *covered = L > 0 ? fmin(1, done / L) : 0;
    return rc < 0 ? rc : nops;
}

int rough_plan_holes(const mesh_t *part_mm, const rough_holes_opts_t *o, plan_t *plan,
                     rough_hole_t **out, int *n_out)
{
    *out = NULL;
    *n_out = 0;
    CNC_CHECK(o && o->lib && o->mach && plan, CNC_EINVAL, "holes: a tool library and a machine");
    hole_t *h = NULL;
    int nh = 0;
    CNC_TRY(holes_find(part_mm, o->find, &h, &nh));
    if (nh == 0)
        return 0;
    hctx_t c = {.o = o, .plan = plan, .sc = plan->norm.scale, .nt = part_mm->nt};
    c.tri = cnc_calloc((size_t)part_mm->nt * 9, sizeof *c.tri);
    c.sub = cnc_calloc((size_t)part_mm->nt * 9, sizeof *c.sub);
    rough_hole_t *res = cnc_calloc((size_t)nh, sizeof *res);
    int rc = 0;
    if (!c.tri || !c.sub || !res) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int t = 0; t < part_mm->nt; t++)
        for (int k = 0; k < 3; k++)
            norm_to_unit(&plan->norm, part_mm->v + 3 * (size_t)part_mm->t[3 * t + k],
                         c.tri + 9 * (size_t)t + 3 * k);
    /* the widest assembly in the library: what can touch the part near a hole's axis */
    double rmax_mm = 0;
    for (int i = 0; i < o->lib->n; i++) {
        tool_seg_t seg[TOOL_MAX_SEGS];
        int ns = tools_profile(&o->lib->t[i], seg);
        for (int k = 0; k < ns; k++)
            rmax_mm = fmax(rmax_mm, fmax(seg[k].r0, seg[k].r1));
    }
    rmax_mm += ROUGH_ASSEMBLY_CLEAR_MM + 1;
    for (int i = 0; i < nh && rc == 0; i++) {
        const hole_t *H = &h[i];
        rough_hole_t *r = &res[i];
        r->hole = *H;
        r->action = ROUGH_HOLE_LEFT;
        double p0[3];
        norm_to_unit(&plan->norm, H->entry, p0);
        near_axis(&c, p0, H->axis, rmax_mm * c.sc);
        const double D = H->diameter;
        /* the drill of its diameter (the nearest within the tolerance; the shortest assembly) */
        int best_d = -1;
        if (o->use_drill)
            for (int k = 0; k < o->lib->n; k++) {
                const tool_t *t = &o->lib->t[k];
                if (t->type != TOOL_DRILL || t->diameter > D + ROUGH_HOLE_DRILL_OVER_MM ||
                    t->diameter < D - fmax(ROUGH_HOLE_DRILL_UNDER_MM, ROUGH_HOLE_DRILL_UNDER * D))
                    continue;
                const tool_t *b = best_d >= 0 ? &o->lib->t[best_d] : NULL;
                if (!b || fabs(t->diameter - D) < fabs(b->diameter - D) ||
                    (t->diameter == b->diameter && t->stickout < b->stickout))
                    best_d = k;
            }
        double cov = 0, cov_d = 0;
        int setup = 0, got = 0;
        char why[160] = "", why_d[160] = "";
        if (best_d >= 0) {
            /* a flat floor: the drill's point may only touch it (the deepest depth that cuts
             * nothing), leaving a ring an end mill would not; so a mill is tried first */
            const tool_t *t = &o->lib->t[best_d];
            if ((got = make_with(&c, H, t, 0, &cov_d, &setup, why_d, sizeof why_d)) < 0) {
                rc = got;
                break;
            }
            if (got == 0)
                cov_d = 0;
            if (got > 0 && cov_d >= 0.999 && !H->flat_bottom) {
                if ((rc = make_with(&c, H, t, 1, &cov, &setup, why, sizeof why)) < 0)
                    break;
                r->action = cov >= 0.999 ? ROUGH_HOLE_DRILLED
                                         : cov > 0 ? ROUGH_HOLE_PARTIAL : ROUGH_HOLE_LEFT;
                r->tool = t->number;
                r->tool_d = t->diameter;
                r->n_ops = rc;
                r->setup = setup;
                if (r->action == ROUGH_HOLE_DRILLED)
                    r->why[0] = 0;
                else
                    snprintf(r->why, sizeof r->why, "%s", why);
                rc = 0;
                continue;
            }
        }
        /* milled: the end mill that makes the most of its length, then one that orbits (a
         * spiral out to at least ROUGH_HOLE_MIN_ORBIT of its diameter: a mill that barely fits
         * would enter on a spiral of hundredths of a millimetre, a plunge in all but name, that
         * the post's ramp crawls down), then the widest */
        int best_m = -1;
        double best_cov = 0;
        char best_why[160] = "";
        if (o->use_mill)
            for (int k = 0; k < o->lib->n; k++) {
                const tool_t *t = &o->lib->t[k];
                if (t->type != TOOL_MILL || t->diameter > D - 2 * ROUGH_HOLE_MILL_GAP_MM)
                    continue;
                if (best_m >= 0 && t->diameter < o->lib->t[best_m].diameter && best_cov >= 0.999 &&
                    hole_orbits(H, &o->lib->t[best_m]))
                    continue;
                double cv = 0;
                int st = 0;
                char w2[160] = "";
                int g = make_with(&c, H, t, 0, &cv, &st, w2, sizeof w2);
                if (g < 0) {
                    rc = g;
                    break;
                }
                /* the most of its length, then the widest, then the shortest assembly */
                const tool_t *b = best_m >= 0 ? &o->lib->t[best_m] : NULL;
                if (g == 0 && best_m < 0)
                    snprintf(best_why, sizeof best_why, "%s", w2); /* why no mill does */
                const int orb = hole_orbits(H, t), orb_b = b && hole_orbits(H, b);
                if (g > 0 && (!b || cv > best_cov + 1e-9 ||
                              (cv > best_cov - 1e-9 &&
                               (orb > orb_b ||
                                (orb == orb_b &&
                                 (t->diameter > b->diameter ||
                                  (t->diameter == b->diameter && t->stickout < b->stickout))))))) {
                    best_cov = cv;
                    best_m = k;
                    snprintf(best_why, sizeof best_why, "%s", w2);
                }
            }
        if (rc < 0)
            break;
        if ((best_m >= 0 && best_cov > 0) || cov_d > 0) {
            int use_drill = cov_d > best_cov + 1e-9; /* the drill makes more of it */
            const tool_t *t = &o->lib->t[use_drill ? best_d : best_m];
            if ((rc = make_with(&c, H, t, 1, &cov, &setup, why, sizeof why)) < 0)
                break;
            r->n_ops = rc;
            rc = 0;
            r->action = cov >= 0.999 ? (use_drill ? ROUGH_HOLE_DRILLED : ROUGH_HOLE_MILLED)
                                     : ROUGH_HOLE_PARTIAL;
            r->tool = t->number;
            r->tool_d = t->diameter;
            r->setup = setup;
            if (r->action == ROUGH_HOLE_PARTIAL)
                snprintf(r->why, sizeof r->why, "%.0f %% of its depth with T%d: %s", 100 * cov,
                         t->number, use_drill ? (H->flat_bottom ? "a drill's point on a flat floor"
                                                                : why_d)
                                              : best_why);
            continue;
        }
        if (best_why[0] && !why[0])
            snprintf(why, sizeof why, "%s", best_why);
        if (!why[0])
            snprintf(why, sizeof why, "%s", best_d < 0 && !o->use_mill ? "no drill of its diameter"
                                            : "no drill of its diameter and no end mill fits");
        snprintf(r->why, sizeof r->why, "%s", why);
    }
done:
    free(c.tri);
    free(c.sub);
    free(h);
    if (rc < 0) {
        free(res);
        return rc;
    }
    *out = res;
    *n_out = nh;
    return 0;
}

/* ---- the training stage's drilling warm start -------------------------------------------------- */

/* One drilling step per hole, on the hole's own axis (docs/training.md, "Drilling warm start"):
 * what the milling phase's roughing plan is to the milling steps. A through hole is entered
 * from its end facing the part's +Z (the first set-up) when it has one; the depth is the
 * full diameter's: a through hole's exit plus ROUGH_HOLE_BREAK_MM, a drilled (cone) bottom's
 * wall end, a flat floor less the point (which then only touches it). */
int rough_drill_priors(const mesh_t *part_mm, const norm_t *nm, const double *radii, int n_radii,
                       int max, int rotations, const machfile_t *mach, machine_op_t **ops,
                       int **slots, int *n)
{
    *ops = NULL;
    *slots = NULL;
    *n = 0;
    CNC_CHECK(n_radii >= 0 && max >= 0, CNC_EINVAL, "holes: %d drills, at most %d steps", n_radii,
              max);
    if (n_radii == 0 || max == 0)
        return 0;
    hole_t *h = NULL;
    int nh = 0;
    CNC_TRY(holes_find(part_mm, NULL, &h, &nh));
    machine_op_t *o = cnc_calloc((size_t)(nh ? nh : 1), sizeof *o);
    int *sl = cnc_calloc((size_t)(nh ? nh : 1), sizeof *sl);
    if (!o || !sl) {
        free(h);
        free(o);
        free(sl);
        return CNC_ENOMEM;
    }
    const double sc = nm->scale;
    int k = 0;
    for (int i = 0; i < nh && k < max; i++) { /* largest first (holes_find's order) */
        const hole_t *H = &h[i];
        /* the widest drill that fits inside the hole's facets: one of the fitted circle's
         * diameter would cut their chords by the sag, which the training stage's exact gouge
         * check refuses (the hole stage, allowed ROUGH_HOLE_FACET_CUT_MM, uses it) */
        const double R = (0.5 * H->diameter - H->sag) * sc;
        int best = -1;
        for (int j = 0; j < n_radii; j++)
            if (radii[j] <= R && (best < 0 || radii[j] > radii[best]))
                best = j;
        if (best < 0)
            continue; /* narrower than every drill */
        double a[3], e_mm[3];
        memcpy(a, H->axis, sizeof a);
        memcpy(e_mm, H->entry, sizeof e_mm);
        if (H->through && a[2] < -1e-9) { /* enter from the other, upper end */
            for (int q = 0; q < 3; q++) {
                e_mm[q] -= H->depth * a[q];
                a[q] = -a[q];
            }
        }
        /* a direction the plan may use: +Z only without rotations (as the roughing plan's),
         * else one the machine reaches in a set-up; a through hole may take its other end */
        int ok = rotations ? (!mach || machfile_setup_for(mach, a) > 0) : from_top(a);
        if (!ok && H->through) {
            double b[3] = {-a[0], -a[1], -a[2]};
            if (rotations ? (!mach || machfile_setup_for(mach, b) > 0) : from_top(b)) {
                for (int q = 0; q < 3; q++) {
                    e_mm[q] -= H->depth * a[q];
                    a[q] = b[q];
                }
                ok = 1;
            }
        }
        if (!ok)
            continue;
        const double r = radii[best], tip = r * MACHINE_DRILL_TIP_RATIO;
        double t = H->depth * sc;
        if (H->through)
            t += ROUGH_HOLE_BREAK_MM * sc;
        else if (H->flat_bottom)
            t = fmax(0, t - tip);
        double p0[3];
        norm_to_unit(nm, e_mm, p0);
        double *buf = cnc_calloc(2, sizeof *buf);
        if (!buf) {
            free(h);
            rough_ops_free(o, k);
            free(sl);
            return CNC_ENOMEM;
        }
        make_op(&o[k], buf, MACHINE_OP_DRILL, a, p0, t, r, NULL, 0);
        sl[k++] = best;
    }
    free(h);
    *ops = o;
    *slots = sl;
    *n = k;
    return 0;
}
