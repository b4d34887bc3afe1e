/* gen.c — procedural CAD-like parts (docs/gen.md), built as exact polyhedral B-reps.
 *
 * A part is a BASE — a rectilinear profile in the xz plane (rectangle, L, staircase) extruded
 * along y — plus a tree of FEATURES. Each feature is a prism: a convex outline (circle, rounded
 * rectangle, obround slot) on a planar face, swept along the face's normal, into the material
 * (hole, pocket, slot, window: blind with a floor, or through to the opposite face) or out of it
 * (boss). A feature can sit on the floor of a pocket or on the top of a boss (counterbores,
 * holes in bosses, islands). Features never touch each other or the base's edges: every outline
 * is strictly inside its face with a wall margin, and the features' boxes are kept apart.
 *
 * Because features do not interact, the surface is known exactly, face by face: every planar
 * face is its outline with the outlines of the features that pierce it as holes, triangulated
 * without adding vertices (gen_tri.c), and every feature wall is a band of quads between two
 * copies of its outline. Neighbouring faces share vertex indices along their common loops, so
 * each edge is used by exactly two triangles in opposite directions: the mesh is watertight by
 * construction, flat faces are exactly flat, edges exactly sharp, and cylinders are n-gons with
 * a chord error of at most GEN_CHORD_TOL.
 */
#include "gen/gen.h"

#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "gen/gen_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GEN_CHORD_TOL 0.02 /* mm: largest gap between a true circle and its polygon */
#define MAX_PROFILE 16
#define MAX_FACES (MAX_PROFILE + 2)
#define MAX_OUTLINE 104 /* points of one outline: 4 corners x (96/4 + 1) */
#define WALL 1.5        /* mm: thinnest wall left between features or to an edge */
#define FLOOR_MIN 1.0   /* mm: thinnest floor under a blind feature */

enum { SH_CIRCLE, SH_RRECT };

typedef struct {
    const char *type; /* "hole", "counterbore", "pocket", "slot", "boss", "window" */
    int shape;
    double hx, hy, rc, ang; /* circle: radius hx; rounded rectangle: half sizes, corner radius,
                               rotation (rad) in the face's uv frame */
    int additive, through;
    double depth; /* blind depth or boss height (mm); < 0: -depth is the fraction of the
                     material below the start level (blind features only) */
} spec_t;

typedef struct {
    spec_t sp;
    int face, parent, exit_face;
    double cu, cv;          /* outline centre in the root face's uv frame */
    double level0, level1; /* start and end levels along the root face's outward normal */
    double lo[3], hi[3];   /* bounding box of the feature's volume */
    int np;
    double uv[2 * MAX_OUTLINE];
    int ring0, ring1; /* first vertex of each copy of the outline */
} feat_t;

typedef struct {
    double o[3], U[3], V[3], N[3]; /* origin on the face, in-plane axes, outward normal */
    int edge;                      /* profile edge index, or -1 for the two caps */
    int nout, out[MAX_PROFILE];    /* outer loop (vertex indices) */
    double ouv[2 * MAX_PROFILE];   /* the same loop in uv */
} face_t;

typedef struct {
    cnc_rng_t rng;
    const char *base;
    int np;
    double px[MAX_PROFILE], pz[MAX_PROFILE], W;
    int nface;
    face_t face[MAX_FACES];
    int nf;
    feat_t f[GEN_MAX_FEATURES];
    double *v;
    int nv, cap_v;
    int *t;
    int nt, cap_t;
} gen_t;

/* ---- small vector helpers ------------------------------------------------------------------ */
static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static void cross3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}
static double rng_r(gen_t *g, double lo, double hi)
{
    return hi > lo ? cnc_rng_range(&g->rng, lo, hi) : lo;
}
static int rng_i(gen_t *g, int lo, int hi)
{
    return hi > lo ? cnc_rng_int(&g->rng, lo, hi) : lo;
}
static int chance(gen_t *g, double p)
{
    return cnc_rng_uniform(&g->rng) < p;
}

/* ---- the kinds ----------------------------------------------------------------------------- */
typedef int (*recipe_fn)(gen_t *g);
static int recipe_plate(gen_t *g);
static int recipe_holes(gen_t *g);
static int recipe_pocket(gen_t *g);
static int recipe_slot(gen_t *g);
static int recipe_boss(gen_t *g);
static int recipe_step(gen_t *g);
static int recipe_bracket(gen_t *g);
static int recipe_side(gen_t *g);
static int recipe_mixed(gen_t *g);
static int recipe_chamfer(gen_t *g);
static int recipe_angled(gen_t *g);

static const struct {
    const char *name, *help;
    recipe_fn fn;
} kinds[] = {
    {"plate", "flat plate with 4 or 6 through clearance holes of one diameter", recipe_plate},
    {"holes", "block with 2-8 through, blind and counterbored holes, diameters 3-20 mm",
     recipe_holes},
    {"pocket", "plate with 1-3 rounded-rectangle or circular blind pockets, some with a hole or "
               "an island in the floor",
     recipe_pocket},
    {"slot", "plate with 1-4 obround slots, through or blind, straight or at an angle",
     recipe_slot},
    {"boss", "plate with 1-4 cylindrical or rounded-rectangle bosses, some with a hole",
     recipe_boss},
    {"step", "stepped block (2-4 steps) with holes on the treads", recipe_step},
    {"bracket", "L-bracket: holes in the foot, holes or a slot through the upright (a rotation)",
     recipe_bracket},
    {"side", "block with holes, slots and pockets on its side faces (need rotations)",
     recipe_side},
    {"mixed", "random base (plate, block, step, bracket) with 3-10 random features on any face",
     recipe_mixed},
    {"chamfer", "block with a chamfered and a filleted top edge; holes, counterbores and pockets "
                "on top, holes normal to the chamfer (a tilted tool)",
     recipe_chamfer},
    {"angled", "block with a sloped face at 10-40 degrees: holes and a pocket normal to the slope "
               "(a 3+2 tilt), holes on the flat top and the sides",
     recipe_angled},
};
#define N_KINDS (sizeof kinds / sizeof kinds[0])

const char *const *gen_kinds(void)
{
    static const char *names[N_KINDS + 1];
    if (!names[0]) /* filled once; the table is constant so a race writes the same values */
        for (size_t i = 0; i < N_KINDS; i++)
            names[i] = kinds[i].name;
    return names;
}

const char *gen_kind_help(const char *kind)
{
    for (size_t i = 0; i < N_KINDS; i++)
        if (kind && strcmp(kind, kinds[i].name) == 0)
            return kinds[i].help;
    return NULL;
}

/* ---- base ---------------------------------------------------------------------------------- */
static void base_profile(gen_t *g, const char *name, int n, const double *x, const double *z,
                         double W)
{
    g->base = name;
    g->np = n;
    memcpy(g->px, x, (size_t)n * sizeof *x);
    memcpy(g->pz, z, (size_t)n * sizeof *z);
    g->W = W;
}

static void base_box(gen_t *g, const char *name, double L, double W, double H)
{
    const double x[4] = {0, L, L, 0}, z[4] = {0, 0, H, H};
    base_profile(g, name, 4, x, z, W);
}

/* Faces of the extruded profile: one per profile edge, then the caps y = 0 and y = W. Each
 * frame is right-handed (U x V = N), so counter-clockwise in uv means facing outward. The
 * profile vertices are the first 2 * np mesh vertices: (x, 0, z) then (x, W, z). */
static void faces_build(gen_t *g)
{
    int n = g->np;
    g->nface = n + 2;
    for (int i = 0; i < n; i++) {
        face_t *f = &g->face[i];
        int j = (i + 1) % n;
        double dx = g->px[j] - g->px[i], dz = g->pz[j] - g->pz[i], len = hypot(dx, dz);
        double o[3] = {g->px[i], 0, g->pz[i]}, U[3] = {dx / len, 0, dz / len},
               N[3] = {dz / len + 0.0, 0, -dx / len + 0.0}; /* + 0.0: no -0 */
        memcpy(f->o, o, sizeof o);
        memcpy(f->U, U, sizeof U);
        memcpy(f->N, N, sizeof N);
        cross3(N, U, f->V);
        f->edge = i;
        f->nout = 4;
        f->out[0] = i;
        f->out[1] = j;
        f->out[2] = n + j;
        f->out[3] = n + i;
    }
    for (int c = 0; c < 2; c++) {
        face_t *f = &g->face[n + c];
        double o[3] = {0, c ? g->W : 0, 0}, U[3] = {1, 0, 0}, N[3] = {0, c ? 1 : -1, 0};
        memcpy(f->o, o, sizeof o);
        memcpy(f->U, U, sizeof U);
        memcpy(f->N, N, sizeof N);
        cross3(N, U, f->V);
        f->edge = -1;
        f->nout = n;
        for (int i = 0; i < n; i++)
            f->out[i] = c * n + i;
    }
    for (int k = 0; k < g->nface; k++) {
        face_t *f = &g->face[k];
        for (int i = 0; i < f->nout; i++) {
            int vi = f->out[i] % n;
            double p[3] = {g->px[vi] - f->o[0], (f->out[i] >= n ? g->W : 0) - f->o[1],
                           g->pz[vi] - f->o[2]};
            f->ouv[2 * i] = dot3(p, f->U);
            f->ouv[2 * i + 1] = dot3(p, f->V);
        }
    }
}

/* A face whose outward normal is (nx, ny, nz); among several, the `which`-th (in face order). */
static int face_find(const gen_t *g, double nx, double ny, double nz, int which)
{
    for (int k = 0; k < g->nface; k++) {
        const double *N = g->face[k].N;
        if (fabs(N[0] - nx) < 1e-9 && fabs(N[1] - ny) < 1e-9 && fabs(N[2] - nz) < 1e-9 &&
            which-- == 0)
            return k;
    }
    return -1;
}

static void face_point(const face_t *f, double u, double v, double level, double p[3])
{
    for (int a = 0; a < 3; a++)
        p[a] = f->o[a] + u * f->U[a] + v * f->V[a] + level * f->N[a];
}

static void face_uv(const face_t *f, const double p[3], double *u, double *v)
{
    double d[3] = {p[0] - f->o[0], p[1] - f->o[1], p[2] - f->o[2]};
    *u = dot3(d, f->U);
    *v = dot3(d, f->V);
}

/* ---- outlines ------------------------------------------------------------------------------ */
/* Segments for a full circle of radius r with chord error <= GEN_CHORD_TOL, a multiple of 4
 * (so the extreme points are vertices and the bounding box is exact), 16..96. */
static int circle_segments(double r)
{
    double c = 1 - GEN_CHORD_TOL / r;
    int n = c <= 0 ? 16 : (int)ceil(M_PI / acos(c));
    n = (n + 3) / 4 * 4;
    return n < 16 ? 16 : n > 96 ? 96 : n;
}

/* The outline as a counter-clockwise polygon centred on the origin. */
static int outline_polygon(const spec_t *s, double *uv)
{
    int n = 0;
    if (s->shape == SH_CIRCLE) {
        int m = circle_segments(s->hx);
        for (int i = 0; i < m; i++) {
            uv[2 * n] = s->hx * cos(2 * M_PI * i / m);
            uv[2 * n + 1] = s->hx * sin(2 * M_PI * i / m);
            n++;
        }
        return n;
    }
    int k = circle_segments(s->rc) / 4;
    double ax = s->hx - s->rc, ay = s->hy - s->rc, ca = cos(s->ang), sa = sin(s->ang);
    static const int sx[4] = {1, -1, -1, 1}, sy[4] = {1, 1, -1, -1};
    for (int c = 0; c < 4; c++)
        for (int j = 0; j <= k; j++) {
            double a = M_PI / 2 * (c + (double)j / k);
            double x = sx[c] * ax + s->rc * cos(a), y = sy[c] * ay + s->rc * sin(a);
            double u = ca * x - sa * y, v = sa * x + ca * y;
            /* An obround's corner arcs meet without a straight edge: drop the repeat. */
            if (n > 0 && hypot(u - uv[2 * n - 2], v - uv[2 * n - 1]) < 1e-9)
                continue;
            uv[2 * n] = u;
            uv[2 * n + 1] = v;
            n++;
        }
    if (hypot(uv[0] - uv[2 * n - 2], uv[1] - uv[2 * n - 1]) < 1e-9)
        n--;
    return n;
}

/* Signed distance from (u, v) to the exact outline of spec s centred at (cu, cv). */
static double outline_sd(const spec_t *s, double cu, double cv, double u, double v)
{
    double du = u - cu, dv = v - cv;
    if (s->shape == SH_CIRCLE)
        return hypot(du, dv) - s->hx;
    double ca = cos(s->ang), sa = sin(s->ang);
    double x = fabs(ca * du + sa * dv) - (s->hx - s->rc);
    double y = fabs(-sa * du + ca * dv) - (s->hy - s->rc);
    return hypot(fmax(x, 0), fmax(y, 0)) + fmin(fmax(x, y), 0) - s->rc;
}

static double seg_dist(double px, double py, double ax, double ay, double bx, double by)
{
    double ex = bx - ax, ey = by - ay, l2 = ex * ex + ey * ey;
    double t = l2 > 0 ? ((px - ax) * ex + (py - ay) * ey) / l2 : 0;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    return hypot(px - ax - t * ex, py - ay - t * ey);
}

static int point_in_poly(const double *p, int n, double u, double v)
{
    int in = 0;
    for (int i = 0, j = n - 1; i < n; j = i++) {
        double yi = p[2 * i + 1], yj = p[2 * j + 1];
        if ((yi > v) != (yj > v) &&
            u < p[2 * j] + (v - yj) * (p[2 * i] - p[2 * j]) / (yi - yj))
            in = !in;
    }
    return in;
}

/* Outline (polygon uv, n points, exact shape s at cu, cv) inside the face's outline with at
 * least `wall` to spare. The outline is convex, so its vertices inside the face polygon and
 * no face corner near the outline suffice for the rectilinear profiles used here. */
static int inside_face(const face_t *f, const spec_t *s, double cu, double cv, const double *uv,
                       int n, double wall)
{
    for (int i = 0; i < n; i++) {
        double u = uv[2 * i], v = uv[2 * i + 1];
        if (!point_in_poly(f->ouv, f->nout, u, v))
            return 0;
        for (int a = 0; a < f->nout; a++) {
            int b = (a + 1) % f->nout;
            if (seg_dist(u, v, f->ouv[2 * a], f->ouv[2 * a + 1], f->ouv[2 * b],
                         f->ouv[2 * b + 1]) < wall)
                return 0;
        }
    }
    for (int a = 0; a < f->nout; a++)
        if (outline_sd(s, cu, cv, f->ouv[2 * a], f->ouv[2 * a + 1]) < wall)
            return 0;
    return 1;
}

/* ---- material along a face's normal ---------------------------------------------------------
 * For an outline on root face k, how much material lies under it (inward) and how much free
 * space over it (outward), and whether a through cut would exit cleanly on one opposite face.
 * Caps: the extrusion length W, exiting on the other cap. Profile edges: sweep the outline's
 * extent along the edge (plus the wall margin) as a strip into the profile polygon and find the
 * first profile edge that crosses the strip. */
static double material(const gen_t *g, int k, double u1, double u2, int inward, int *exit_face)
{
    const face_t *f = &g->face[k];
    *exit_face = -1;
    if (f->edge < 0) {
        if (inward)
            *exit_face = (k == g->np) ? g->np + 1 : g->np;
        return inward ? g->W : INFINITY;
    }
    int n = g->np, i = f->edge;
    double ux = f->U[0], uz = f->U[2], nx = f->N[0], nz = f->N[2], sg = inward ? -1 : 1;
    double s1 = u1 - WALL, s2 = u2 + WALL, D = INFINITY;
    int hit = -1, n_hit = 0, covers = 0;
    for (int j = 0; j < n; j++) {
        if (j == i)
            continue;
        int j2 = (j + 1) % n;
        double ax = g->px[j] - g->px[i], az = g->pz[j] - g->pz[i];
        double bx = g->px[j2] - g->px[i], bz = g->pz[j2] - g->pz[i];
        double sa = ax * ux + az * uz, ta = sg * (ax * nx + az * nz);
        double sb = bx * ux + bz * uz, tb = sg * (bx * nx + bz * nz);
        /* Clip the edge to s in [s1, s2]. */
        double lo = fmin(sa, sb), hi = fmax(sa, sb);
        if (hi < s1 || lo > s2)
            continue;
        double ta2 = ta, tb2 = tb;
        int full = lo <= s1 && hi >= s2;
        if (sb != sa) {
            double c1 = fmax(s1, lo), c2 = fmin(s2, hi);
            ta2 = ta + (tb - ta) * (c1 - sa) / (sb - sa);
            tb2 = ta + (tb - ta) * (c2 - sa) / (sb - sa);
        }
        /* t is the distance along the sweep direction; the edge blocks the strip at its
         * nearest point inside it. An edge entirely at t <= 0 lies behind the face. */
        double tmin = fmin(ta2, tb2), tmax = fmax(ta2, tb2);
        if (tmax <= 1e-9)
            continue; /* behind the face */
        if (tmin <= 1e-9)
            return 0; /* touches the strip at the face itself: no room */
        if (tmin < D - 1e-9) {
            D = tmin;
            hit = j;
            n_hit = 1;
            covers = full && fabs(ta2 - tb2) < 1e-9;
        } else if (tmin <= D + 1e-9) {
            n_hit++;
        }
    }
    /* A through cut exits cleanly only onto one edge parallel to the start face that spans
     * the whole strip: then its exit outline lies inside that face and becomes a hole in it.
     * Anything else (a corner, a step in the way) allows blind cuts only. */
    if (inward && hit >= 0 && n_hit == 1 && covers)
        *exit_face = hit;
    return D;
}

/* ---- features ------------------------------------------------------------------------------ */
static int is_ancestor(const gen_t *g, int a, int f)
{
    for (int p = g->f[f].parent; p >= 0; p = g->f[p].parent)
        if (p == a)
            return 1;
    return 0;
}

/* Try to add a feature with outline spec sp centred at (cu, cv) on root face `face` (parent
 * < 0) or on the floor / top of feature `parent`. Returns its index, or -1 if it does not fit. */
static int place(gen_t *g, int face, int parent, const spec_t *sp, double cu, double cv)
{
    if (g->nf >= GEN_MAX_FEATURES)
        return -1;
    feat_t *F = &g->f[g->nf];
    memset(F, 0, sizeof *F);
    F->sp = *sp;
    F->parent = parent;
    F->cu = cu;
    F->cv = cv;
    F->exit_face = -1;
    if (parent >= 0) {
        const feat_t *P = &g->f[parent];
        if (P->sp.through || (P->sp.additive && sp->additive))
            return -1;
        face = P->face;
    }
    F->face = face;
    const face_t *fc = &g->face[face];
    F->np = outline_polygon(sp, F->uv);
    double u1 = INFINITY, u2 = -INFINITY;
    for (int i = 0; i < F->np; i++) {
        F->uv[2 * i] += cu;
        F->uv[2 * i + 1] += cv;
        u1 = fmin(u1, F->uv[2 * i]);
        u2 = fmax(u2, F->uv[2 * i]);
    }
    /* The outline must lie inside its host with a wall to spare. */
    if (parent < 0) {
        if (!inside_face(fc, sp, cu, cv, F->uv, F->np, WALL))
            return -1;
        F->level0 = 0;
    } else {
        const feat_t *P = &g->f[parent];
        for (int i = 0; i < F->np; i++)
            if (outline_sd(&P->sp, P->cu, P->cv, F->uv[2 * i], F->uv[2 * i + 1]) > -WALL)
                return -1;
        F->level0 = P->level1;
    }
    /* The material it cuts into, or the free space it grows into. */
    int exit_face;
    if (sp->additive) {
        if (sp->depth <= 0)
            return -1;
        F->level1 = F->level0 + sp->depth;
        if (parent < 0) {
            if (F->level1 > material(g, face, u1, u2, 0, &exit_face) - WALL)
                return -1;
        } else if (F->level1 > -FLOOR_MIN) {
            return -1; /* an island stays below the face its pocket is cut from */
        }
    } else {
        double D = material(g, face, u1, u2, 1, &exit_face);
        if (sp->through) {
            if (exit_face < 0)
                return -1;
            F->level1 = -D;
            F->exit_face = exit_face;
        } else {
            double depth = sp->depth < 0 ? -sp->depth * (F->level0 + D) : sp->depth;
            F->level1 = F->level0 - depth;
            if (depth <= 0.2 || F->level1 < -D + FLOOR_MIN)
                return -1;
        }
    }
    /* Keep its volume clear of every other feature (its own ancestors excepted). Boxes are
     * conservative (they reject some placements that would fit) but they make
     * "non-interacting" certain, and the exact face-by-face meshing depends on it: two
     * features that touched would need real boolean operations. */
    for (int a = 0; a < 3; a++) {
        F->lo[a] = INFINITY;
        F->hi[a] = -INFINITY;
    }
    for (int i = 0; i < F->np; i++)
        for (int l = 0; l < 2; l++) {
            double p[3];
            face_point(fc, F->uv[2 * i], F->uv[2 * i + 1], l ? F->level1 : F->level0, p);
            for (int a = 0; a < 3; a++) {
                F->lo[a] = fmin(F->lo[a], p[a]);
                F->hi[a] = fmax(F->hi[a], p[a]);
            }
        }
    for (int o = 0; o < g->nf; o++) {
        if (is_ancestor(g, o, g->nf))
            continue;
        const feat_t *Q = &g->f[o];
        int apart = 0;
        for (int a = 0; a < 3; a++)
            if (F->lo[a] > Q->hi[a] + WALL || Q->lo[a] > F->hi[a] + WALL)
                apart = 1;
        if (!apart)
            return -1;
    }
    return g->nf++;
}

/* Place with the centre drawn uniformly where the outline's box fits its host; `tries` draws. */
static int place_random(gen_t *g, int face, int parent, const spec_t *sp, int tries)
{
    double uv[2 * MAX_OUTLINE], e[4] = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    int n = outline_polygon(sp, uv);
    for (int i = 0; i < n; i++) {
        e[0] = fmin(e[0], uv[2 * i]);
        e[1] = fmax(e[1], uv[2 * i]);
        e[2] = fmin(e[2], uv[2 * i + 1]);
        e[3] = fmax(e[3], uv[2 * i + 1]);
    }
    double b[4] = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    if (parent >= 0) {
        const feat_t *P = &g->f[parent];
        for (int i = 0; i < P->np; i++) {
            b[0] = fmin(b[0], P->uv[2 * i]);
            b[1] = fmax(b[1], P->uv[2 * i]);
            b[2] = fmin(b[2], P->uv[2 * i + 1]);
            b[3] = fmax(b[3], P->uv[2 * i + 1]);
        }
    } else {
        const face_t *f = &g->face[face];
        for (int i = 0; i < f->nout; i++) {
            b[0] = fmin(b[0], f->ouv[2 * i]);
            b[1] = fmax(b[1], f->ouv[2 * i]);
            b[2] = fmin(b[2], f->ouv[2 * i + 1]);
            b[3] = fmax(b[3], f->ouv[2 * i + 1]);
        }
    }
    double ulo = b[0] - e[0] + WALL, uhi = b[1] - e[1] - WALL;
    double vlo = b[2] - e[2] + WALL, vhi = b[3] - e[3] - WALL;
    if (ulo > uhi || vlo > vhi)
        return -1;
    for (int t = 0; t < tries; t++) {
        double cu = rng_r(g, ulo, uhi), cv = rng_r(g, vlo, vhi);
        int r = place(g, face, parent, sp, cu, cv);
        if (r >= 0)
            return r;
    }
    return -1;
}

/* Place at a world position (x, y, z) projected onto the face. */
static int place_at(gen_t *g, int face, int parent, const spec_t *sp, double x, double y,
                    double z)
{
    double p[3] = {x, y, z}, u, v;
    face_uv(&g->face[parent >= 0 ? g->f[parent].face : face], p, &u, &v);
    return place(g, face, parent, sp, u, v);
}

static spec_t spec_hole(double d, int through, double depth)
{
    return (spec_t){"hole", SH_CIRCLE, d / 2, d / 2, 0, 0, 0, through, depth};
}
static spec_t spec_rrect(const char *type, double hx, double hy, double rc, double ang,
                         int through, double depth)
{
    /* Straight edges between the corner arcs are either absent or at least 1 mm long: a
     * sliver of an edge would make needle triangles. Snapping moves a side by < 0.5 mm. */
    if (hy > hx - 0.5 && hy < hx + 0.5)
        hy = hx;
    double m = fmin(hx, hy);
    if (rc > m - 0.5)
        rc = m;
    return (spec_t){type, SH_RRECT, hx, hy, rc, ang, 0, through, depth};
}

/* ---- meshing ------------------------------------------------------------------------------- */
static int add_vertex(gen_t *g, const double p[3])
{
    if (g->nv == g->cap_v) {
        int cap = g->cap_v ? 2 * g->cap_v : 1024;
        double *v = cnc_realloc(g->v, (size_t)cap * 3, sizeof *v);
        if (!v)
            return CNC_ENOMEM;
        g->v = v;
        g->cap_v = cap;
    }
    memcpy(g->v + 3 * g->nv, p, 3 * sizeof *p);
    return g->nv++;
}

static int add_tri(gen_t *g, int a, int b, int c)
{
    if (g->nt == g->cap_t) {
        int cap = g->cap_t ? 2 * g->cap_t : 2048;
        int *t = cnc_realloc(g->t, (size_t)cap * 3, sizeof *t);
        if (!t)
            return CNC_ENOMEM;
        g->t = t;
        g->cap_t = cap;
    }
    g->t[3 * g->nt] = a;
    g->t[3 * g->nt + 1] = b;
    g->t[3 * g->nt + 2] = c;
    g->nt++;
    return 0;
}

/* A planar face: loops of vertex indices (loop 0 outer, others holes), triangulated in the
 * frame of face fr so that the triangles face along fr's normal. */
typedef struct {
    int n_loops, n_pts, cap_loops, cap_pts;
    int *start, *ids;
} loops_t;

static int loops_add(loops_t *L, int first, int count, const int *list)
{
    if (L->n_loops + 2 > L->cap_loops) {
        int cap = L->cap_loops ? 2 * L->cap_loops : 16;
        int *s = cnc_realloc(L->start, (size_t)cap, sizeof *s);
        if (!s)
            return CNC_ENOMEM;
        L->start = s;
        L->cap_loops = cap;
    }
    if (L->n_pts + count > L->cap_pts) {
        int cap = L->cap_pts ? 2 * L->cap_pts : 256;
        while (cap < L->n_pts + count)
            cap *= 2;
        int *s = cnc_realloc(L->ids, (size_t)cap, sizeof *s);
        if (!s)
            return CNC_ENOMEM;
        L->ids = s;
        L->cap_pts = cap;
    }
    L->start[L->n_loops] = L->n_pts;
    for (int i = 0; i < count; i++)
        L->ids[L->n_pts++] = list ? list[i] : first + i;
    L->n_loops++;
    L->start[L->n_loops] = L->n_pts;
    return 0;
}

static int emit_face(gen_t *g, const face_t *fr, const loops_t *L)
{
    int n = L->n_pts, rc = 0;
    double *xy = cnc_calloc((size_t)n * 2, sizeof *xy);
    int *tri = cnc_calloc(((size_t)n + 2 * (size_t)L->n_loops) * 3, sizeof *tri);
    if (!xy || !tri) {
        free(xy);
        free(tri);
        return CNC_ENOMEM;
    }
    for (int i = 0; i < n; i++)
        face_uv(fr, g->v + 3 * L->ids[i], &xy[2 * i], &xy[2 * i + 1]);
    int nt = gen_tri_polygon(xy, L->ids, L->start, L->n_loops, tri);
    if (nt < 0)
        rc = nt;
    for (int i = 0; i < nt && rc == 0; i++)
        rc = add_tri(g, L->ids[tri[3 * i]], L->ids[tri[3 * i + 1]], L->ids[tri[3 * i + 2]]);
    free(xy);
    free(tri);
    return rc;
}

/* Vertices: the profile corners (2 np), then two copies of each feature outline (start and
 * end level). Triangles: feature walls, then every planar face. A loop's vertices are created
 * once and referenced by both faces that meet there, which is what makes the mesh closed. */
static int build_mesh(gen_t *g)
{
    int n = g->np, rc = 0;
    for (int c = 0; c < 2; c++)
        for (int i = 0; i < n; i++) {
            double p[3] = {g->px[i], c ? g->W : 0, g->pz[i]};
            CNC_TRY(add_vertex(g, p));
        }
    for (int k = 0; k < g->nf; k++) {
        feat_t *F = &g->f[k];
        const face_t *fc = &g->face[F->face];
        for (int l = 0; l < 2; l++) {
            int first = g->nv;
            for (int i = 0; i < F->np; i++) {
                double p[3];
                face_point(fc, F->uv[2 * i], F->uv[2 * i + 1], l ? F->level1 : F->level0, p);
                CNC_TRY(add_vertex(g, p));
            }
            *(l ? &F->ring1 : &F->ring0) = first;
        }
        /* The wall: with the outline counter-clockwise about N, (a0, b0, b1) faces away from
         * the material both for a cut (ring1 below ring0) and for a boss (ring1 above). */
        for (int i = 0; i < F->np; i++) {
            int j = (i + 1) % F->np;
            CNC_TRY(add_tri(g, F->ring0 + i, F->ring0 + j, F->ring1 + j));
            CNC_TRY(add_tri(g, F->ring0 + i, F->ring1 + j, F->ring1 + i));
        }
    }
    loops_t L = {0};
    /* Root faces: their outline, pierced by the features that start or exit on them. */
    for (int k = 0; k < g->nface && rc == 0; k++) {
        const face_t *fc = &g->face[k];
        L.n_loops = L.n_pts = 0;
        rc = loops_add(&L, 0, fc->nout, fc->out);
        for (int q = 0; q < g->nf && rc == 0; q++) {
            const feat_t *F = &g->f[q];
            if (F->parent < 0 && F->face == k)
                rc = loops_add(&L, F->ring0, F->np, NULL);
            else if (F->sp.through && F->exit_face == k)
                rc = loops_add(&L, F->ring1, F->np, NULL);
        }
        if (rc == 0)
            rc = emit_face(g, fc, &L);
    }
    /* Floors of blind cuts and tops of bosses, pierced by the features sitting on them. */
    for (int k = 0; k < g->nf && rc == 0; k++) {
        const feat_t *F = &g->f[k];
        if (F->sp.through)
            continue;
        L.n_loops = L.n_pts = 0;
        rc = loops_add(&L, F->ring1, F->np, NULL);
        for (int q = 0; q < g->nf && rc == 0; q++)
            if (g->f[q].parent == k)
                rc = loops_add(&L, g->f[q].ring0, g->f[q].np, NULL);
        if (rc == 0)
            rc = emit_face(g, &g->face[F->face], &L);
    }
    free(L.start);
    free(L.ids);
    return rc;
}

/* ---- recipes ------------------------------------------------------------------------------- */
/* Stock twist-drill diameters (mm): tap drills for M4..M10 (3.3 rounded, 5, 6.8, 8.5) and the
 * common whole sizes, so holes look like a shop's and the learning stage sees diameters that
 * repeat across parts, as real tool sets do. */
static const double drill_d[] = {3, 4, 5, 6, 6.8, 8, 8.5, 10, 12, 14, 16, 18, 20};
#define N_DRILL (int)(sizeof drill_d / sizeof drill_d[0])

/* A drill diameter no larger than dmax (the smallest one if none is). */
static double pick_drill(gen_t *g, double dmax)
{
    int n = 0;
    while (n < N_DRILL && drill_d[n] <= dmax)
        n++;
    return drill_d[n ? rng_i(g, 0, n - 1) : 0];
}

static int top_face(const gen_t *g)
{
    return face_find(g, 0, 0, 1, 0);
}

/* A random cut or boss of type t on root face k (or on feature parent's floor / top).
 * `scale` is the smaller extent of the host, used to size the outline. */
static int random_feature(gen_t *g, int k, int parent, const char *t, double scale)
{
    spec_t s;
    double lim = fmin(scale, 100);
    if (!strcmp(t, "hole")) {
        s = spec_hole(pick_drill(g, fmin(20, lim / 3)), chance(g, 0.5), -rng_r(g, 0.3, 0.8));
    } else if (!strcmp(t, "counterbore")) {
        double d = pick_drill(g, fmin(14, lim / 5));
        s = spec_hole(d * rng_r(g, 1.6, 2.0), 0, -rng_r(g, 0.2, 0.4));
        s.type = "counterbore";
        int c = place_random(g, k, parent, &s, 20);
        if (c < 0)
            return -1;
        spec_t h = spec_hole(d, chance(g, 0.7), -rng_r(g, 0.4, 0.8));
        if (place(g, k, c, &h, g->f[c].cu, g->f[c].cv) < 0) {
            g->nf--; /* the pair goes in together or not at all */
            return -1;
        }
        return c;
    } else if (!strcmp(t, "pocket")) {
        if (chance(g, 0.3)) {
            s = spec_hole(2 * rng_r(g, 5, fmax(5, lim / 4)), 0, -rng_r(g, 0.2, 0.6));
            s.type = "pocket";
        } else {
            /* Corner radius 2-6 mm: an end mill leaves its own radius in an inside corner,
             * so a CAD pocket meant to be milled never has sharp ones. */
            s = spec_rrect("pocket", rng_r(g, 5, fmax(5, 0.3 * lim)),
                           rng_r(g, 5, fmax(5, 0.3 * lim)), rng_r(g, 2, 6), 0, 0,
                           -rng_r(g, 0.2, 0.6));
        }
    } else if (!strcmp(t, "slot")) {
        double w = rng_r(g, 4, fmin(16, lim / 3));
        double l = fmin(w * rng_r(g, 2, 6), fmin(80, 0.8 * lim));
        double ang = chance(g, 0.5) ? 0 : chance(g, 0.5) ? M_PI / 2 : rng_r(g, 0, M_PI);
        s = spec_rrect("slot", l / 2, w / 2, w / 2, ang, chance(g, 0.5), -rng_r(g, 0.3, 0.8));
    } else if (!strcmp(t, "window")) {
        s = spec_rrect("window", rng_r(g, 5, fmax(5, 0.25 * lim)),
                       rng_r(g, 5, fmax(5, 0.25 * lim)), rng_r(g, 2, 6), 0, 1, 0);
    } else { /* boss */
        if (chance(g, 0.7)) {
            s = spec_hole(2 * rng_r(g, 4, fmax(4, fmin(20, lim / 4))), 0, rng_r(g, 3, 25));
        } else {
            s = spec_rrect("boss", rng_r(g, 5, fmax(5, fmin(25, lim / 4))),
                           rng_r(g, 5, fmax(5, fmin(25, lim / 4))), rng_r(g, 1, 4), 0, 0,
                           rng_r(g, 3, 25));
        }
        s.type = "boss";
        s.additive = 1;
        s.through = 0;
    }
    return place_random(g, k, parent, &s, 20);
}

/* The smaller side of face k's outline box. */
static double face_scale(const gen_t *g, int k)
{
    const face_t *f = &g->face[k];
    double b[4] = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    for (int i = 0; i < f->nout; i++) {
        b[0] = fmin(b[0], f->ouv[2 * i]);
        b[1] = fmax(b[1], f->ouv[2 * i]);
        b[2] = fmin(b[2], f->ouv[2 * i + 1]);
        b[3] = fmax(b[3], f->ouv[2 * i + 1]);
    }
    return fmin(b[1] - b[0], b[3] - b[2]);
}

/* plate: L 40-150, W 30-min(L,120), T 4-16; 4 (or 6 when L >= 90) through holes of one
 * clearance diameter (ISO 273 medium: M3..M10), inset from the corners. */
static int recipe_plate(gen_t *g)
{
    static const double clear_d[] = {3.4, 4.5, 5.5, 6.6, 9.0, 11.0};
    double L = rng_r(g, 40, 150), W = rng_r(g, 30, fmin(L, 120)), T = rng_r(g, 4, 16);
    base_box(g, "plate", L, W, T);
    faces_build(g);
    int n = 0;
    while (n < 6 && clear_d[n] <= W / 5)
        n++;
    double d = clear_d[rng_i(g, 0, n - 1)];
    /* Inset at least d/2 + 3 leaves a 3 mm wall to the edge; at most W/4 keeps neighbouring
     * centres >= W/2 apart across y, >= L/2 along x, and >= 45 - W/4 >= 15 from the middle
     * pair: all more than d + WALL for every allowed d (<= W/5, <= 11). So the pattern always
     * fits and a plate has exactly 4 or 6 holes (the volume test relies on it). This recipe's draws must not change: samples/demo-plate.plan.json is written
     * against plate seed 1. */
    double e = rng_r(g, d / 2 + 3, W / 4);
    spec_t s = spec_hole(d, 1, 0);
    int k = top_face(g), six = L >= 90 && chance(g, 0.5);
    double xs[3] = {e, L - e, L / 2};
    for (int i = 0; i < (six ? 3 : 2); i++)
        for (int j = 0; j < 2; j++)
            if (place_at(g, k, -1, &s, xs[i], j ? W - e : e, T) < 0)
                return cnc_error_set(CNC_EINTERNAL, "gen: plate: hole pattern does not fit");
    return 0;
}

/* holes: block L 40-150, W 30-120, T 10-40 with 2-8 holes on top. */
static int recipe_holes(gen_t *g)
{
    double L = rng_r(g, 40, 150), W = rng_r(g, 30, 120), T = rng_r(g, 10, 40);
    base_box(g, "block", L, W, T);
    faces_build(g);
    int k = top_face(g), n = rng_i(g, 2, 8), placed = 0;
    for (int i = 0; placed < n && i < 4 * n; i++)
        placed += random_feature(g, k, -1, chance(g, 0.25) ? "counterbore" : "hole",
                                 fmin(fmin(L, W), 3 * T)) >= 0;
    if (!placed) /* always at least one: a small through hole in the middle fits any block */
        if (place_at(g, k, -1, &(spec_t){"hole", SH_CIRCLE, 2.5, 2.5, 0, 0, 0, 1, 0}, L / 2,
                     W / 2, T) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: holes: nothing fits");
    return 0;
}

/* pocket: plate L 50-150, W 40-120, T 10-30 with 1-3 pockets; a pocket may get a through hole
 * or an island in its floor. */
static int recipe_pocket(gen_t *g)
{
    double L = rng_r(g, 50, 150), W = rng_r(g, 40, 120), T = rng_r(g, 10, 30);
    base_box(g, "plate", L, W, T);
    faces_build(g);
    int k = top_face(g), n = rng_i(g, 1, 3), placed = 0;
    for (int i = 0; placed < n && i < 4 * n; i++) {
        int p = random_feature(g, k, -1, "pocket", fmin(L, W));
        if (p < 0)
            continue;
        placed++;
        if (chance(g, 0.4)) {
            const feat_t *P = &g->f[p];
            double room = P->sp.shape == SH_CIRCLE ? P->sp.hx : fmin(P->sp.hx, P->sp.hy);
            if (chance(g, 0.5))
                random_feature(g, k, p, "hole", 2 * room);
            else {
                spec_t s = spec_hole(2 * rng_r(g, 2, fmax(2, room / 2)), 0,
                                     rng_r(g, 0.3, 0.8) * (P->level0 - P->level1));
                s.type = "boss";
                s.additive = 1;
                place_random(g, k, p, &s, 20);
            }
        }
    }
    if (!placed) {
        spec_t s = spec_rrect("pocket", L / 4, W / 4, 3, 0, 0, -0.5);
        if (place_at(g, k, -1, &s, L / 2, W / 2, T) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: pocket: nothing fits");
    }
    return 0;
}

/* slot: plate L 50-150, W 40-120, T 6-25 with 1-4 obround slots. */
static int recipe_slot(gen_t *g)
{
    double L = rng_r(g, 50, 150), W = rng_r(g, 40, 120), T = rng_r(g, 6, 25);
    base_box(g, "plate", L, W, T);
    faces_build(g);
    int k = top_face(g), n = rng_i(g, 1, 4), placed = 0;
    for (int i = 0; placed < n && i < 4 * n; i++)
        placed += random_feature(g, k, -1, "slot", fmin(L, W)) >= 0;
    if (!placed) {
        spec_t s = spec_rrect("slot", L / 4, 4, 4, 0, 1, 0);
        if (place_at(g, k, -1, &s, L / 2, W / 2, T) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: slot: nothing fits");
    }
    return 0;
}

/* boss: plate L 40-150, W 30-120, T 5-16 with 1-4 bosses (height 3-25), some with a hole. */
static int recipe_boss(gen_t *g)
{
    double L = rng_r(g, 40, 150), W = rng_r(g, 30, 120), T = rng_r(g, 5, 16);
    base_box(g, "plate", L, W, T);
    faces_build(g);
    int k = top_face(g), n = rng_i(g, 1, 4), placed = 0;
    for (int i = 0; placed < n && i < 4 * n; i++) {
        int b = random_feature(g, k, -1, "boss", fmin(L, W));
        if (b < 0)
            continue;
        placed++;
        const feat_t *B = &g->f[b];
        double room = B->sp.shape == SH_CIRCLE ? B->sp.hx : fmin(B->sp.hx, B->sp.hy);
        if (chance(g, 0.6) && room > 4) {
            double d = pick_drill(g, 2 * (room - WALL) - 0.5);
            spec_t s = spec_hole(d, chance(g, 0.5), -rng_r(g, 0.4, 0.9));
            place(g, k, b, &s, B->cu, B->cv);
        }
    }
    if (!placed) {
        spec_t s = spec_hole(12, 0, 8);
        s.type = "boss";
        s.additive = 1;
        if (place_at(g, k, -1, &s, L / 2, W / 2, T) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: boss: nothing fits");
    }
    return 0;
}

/* A staircase profile: k treads of heights h_1 < ... < h_k = H, the lowest at the x = L end.
 * Vertices (0,0), (L,0), then (x_{i-1}, h_i), (x_i, h_i) with x_0 = L > x_1 > ... > x_k = 0.
 * Every rise is >= 4 mm and every tread >= 10 mm: k <= H/5 and k <= L/12 leave room for that
 * minimum, and the rest is shared out at random. */
static void base_steps(gen_t *g, double L, double W, double H)
{
    int k = rng_i(g, 2, (int)fmin(4, fmin(H / 5, L / 12)));
    double w[4], hs[4], sw = 0, sh = 0;
    for (int i = 0; i < k; i++) {
        w[i] = rng_r(g, 0.6, 1.4);
        hs[i] = rng_r(g, 0.6, 1.4);
        sw += w[i];
        sh += hs[i];
    }
    double x[MAX_PROFILE], z[MAX_PROFILE], xp = L, h = 0;
    int n = 0;
    x[n] = 0, z[n++] = 0;
    x[n] = L, z[n++] = 0;
    for (int i = 0; i < k; i++) {
        h = (i == k - 1) ? H : h + 4 + (H - 4 * k) * hs[i] / sh;
        double xn = (i == k - 1) ? 0 : xp - (10 + (L - 10 * k) * w[i] / sw);
        x[n] = xp, z[n++] = h;
        x[n] = xn, z[n++] = h;
        xp = xn;
    }
    base_profile(g, "step", n, x, z, W);
}

/* step: stepped block L 40-150, W 30-100, H 15-60, 2-4 steps, 1-3 holes, counterbores or
 * slots on the treads. */
static int recipe_step(gen_t *g)
{
    double L = rng_r(g, 40, 150), W = rng_r(g, 30, 100), H = rng_r(g, 15, 60);
    base_steps(g, L, W, H);
    faces_build(g);
    static const char *types[4] = {"hole", "hole", "counterbore", "slot"};
    int n = rng_i(g, 1, 3), ntread = 0;
    while (face_find(g, 0, 0, 1, ntread) >= 0)
        ntread++;
    for (int i = 0, placed = 0; placed < n && i < 4 * n; i++) {
        int k = face_find(g, 0, 0, 1, rng_i(g, 0, ntread - 1));
        placed += random_feature(g, k, -1, types[rng_i(g, 0, 3)], face_scale(g, k)) >= 0;
    }
    /* At least one: a small blind hole on the widest tread always fits (tread >= 10 mm). */
    for (int i = 0; g->nf == 0 && i < ntread; i++) {
        int k = face_find(g, 0, 0, 1, i);
        spec_t s = spec_hole(4, 0, -0.5);
        place_random(g, k, -1, &s, 20);
    }
    return g->nf ? 0 : cnc_error_set(CNC_EINTERNAL, "gen: step: nothing fits");
}

/* bracket: L-profile, foot length L 40-120, height H 30-100, width W 20-100, thickness
 * t 5-15. Through holes in the foot (from the top) and holes or a slot through the upright (from
 * its inner or outer face: a horizontal axis, so they need a rotation). */
static int recipe_bracket(gen_t *g)
{
    double L = rng_r(g, 40, 120), H = rng_r(g, 30, 100), W = rng_r(g, 20, 100);
    double t = rng_r(g, 5, fmin(15, fmin(L, H) / 4));
    const double x[6] = {0, L, L, t, t, 0}, z[6] = {0, 0, t, t, H, H};
    base_profile(g, "bracket", 6, x, z, W);
    faces_build(g);
    int foot = face_find(g, 0, 0, 1, 0); /* (L,t)-(t,t), the first +z face in profile order */
    int leg = chance(g, 0.5) ? face_find(g, 1, 0, 0, 1) : face_find(g, -1, 0, 0, 0);
    int nf = rng_i(g, 1, 4), nl = rng_i(g, 1, 3), placed_leg = 0;
    for (int i = 0; i < nf; i++) {
        spec_t s = spec_hole(pick_drill(g, fmin(12, fmin(W, L - t) / 3)), 1, 0);
        place_random(g, foot, -1, &s, 20);
    }
    for (int i = 0; i < nl; i++) {
        double sc = fmin(W, H - t);
        if (chance(g, 0.3)) {
            double w = rng_r(g, 4, fmin(12, sc / 3));
            spec_t s = spec_rrect("slot", fmin(w * rng_r(g, 1.5, 4), 0.35 * sc), w / 2, w / 2,
                                  chance(g, 0.5) ? 0 : M_PI / 2, 1, 0);
            placed_leg += place_random(g, leg, -1, &s, 20) >= 0;
        } else {
            spec_t s = spec_hole(pick_drill(g, fmin(12, sc / 3)), 1, 0);
            placed_leg += place_random(g, leg, -1, &s, 20) >= 0;
        }
    }
    if (!placed_leg) {
        spec_t s = spec_hole(4, 1, 0);
        if (place_at(g, leg, -1, &s, 0, W / 2, (t + H) / 2) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: bracket: no hole fits the upright");
    }
    return 0;
}

/* side: block L 40-120, W 30-100, T 20-60; 1-4 holes, slots or pockets on its four vertical
 * faces (each needs a rotation), 0-2 holes on top. */
static int recipe_side(gen_t *g)
{
    double L = rng_r(g, 40, 120), W = rng_r(g, 30, 100), T = rng_r(g, 20, 60);
    base_box(g, "block", L, W, T);
    faces_build(g);
    static const double nrm[4][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}};
    static const char *types[4] = {"hole", "hole", "slot", "pocket"};
    int n = rng_i(g, 1, 4), placed = 0;
    for (int i = 0; placed < n && i < 4 * n; i++) {
        const double *d = nrm[rng_i(g, 0, 3)];
        int k = face_find(g, d[0], d[1], d[2], 0);
        placed += random_feature(g, k, -1, types[rng_i(g, 0, 3)], face_scale(g, k)) >= 0;
    }
    if (!placed) {
        int k = face_find(g, -1, 0, 0, 0);
        spec_t s = spec_hole(fmin(8, T / 3), 0, -0.5);
        if (place_at(g, k, -1, &s, 0, W / 2, T / 2) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: side: nothing fits");
    }
    int nt = rng_i(g, 0, 2);
    for (int i = 0; i < nt; i++)
        random_feature(g, top_face(g), -1, "hole", fmin(L, W));
    return 0;
}

/* mixed: a random base with 3-10 random features on random faces (bosses on upward faces
 * only), and sometimes a feature inside a pocket or on a boss. */
static int recipe_mixed(gen_t *g)
{
    int b = rng_i(g, 0, 3);
    double L = rng_r(g, 40, 150), W = rng_r(g, 30, 120);
    if (b == 0) {
        base_box(g, "plate", L, W, rng_r(g, 5, 20));
    } else if (b == 1) {
        base_box(g, "block", L, W, rng_r(g, 20, 60));
    } else if (b == 2) {
        base_steps(g, L, fmin(W, 100), rng_r(g, 15, 60));
    } else {
        double H = rng_r(g, 30, 100), t = rng_r(g, 5, fmin(15, fmin(L, H) / 4));
        L = fmin(L, 120);
        const double x[6] = {0, L, L, t, t, 0}, z[6] = {0, 0, t, t, H, H};
        base_profile(g, "bracket", 6, x, z, fmin(W, 100));
    }
    faces_build(g);
    static const char *cuts[6] = {"hole", "hole", "counterbore", "pocket", "slot", "window"};
    int n = rng_i(g, 3, 10), placed = 0;
    for (int i = 0; placed < n && i < 5 * n; i++) {
        int k = rng_i(g, 0, g->nface - 1);
        double up = g->face[k].N[2];
        /* Favour the faces a top-down tool reaches: most real parts are mostly machined
         * from one side, and a redraw keeps side and bottom features common but fewer. */
        if (up < 0.5 && chance(g, 0.4))
            k = rng_i(g, 0, g->nface - 1);
        up = g->face[k].N[2];
        const char *t = (up > 0.5 && chance(g, 0.2)) ? "boss" : cuts[rng_i(g, 0, 5)];
        int f = random_feature(g, k, -1, t, face_scale(g, k));
        placed += f >= 0;
        if (f >= 0 && chance(g, 0.3) && !g->f[f].sp.through && strcmp(t, "counterbore")) {
            const feat_t *P = &g->f[f];
            double room = P->sp.shape == SH_CIRCLE ? P->sp.hx : fmin(P->sp.hx, P->sp.hy);
            random_feature(g, k, f, "hole", 2 * room);
        }
    }
    if (g->nf == 0) { /* every draw collided: one 5 mm hole on the largest upward face */
        int k = top_face(g);
        spec_t s = spec_hole(5, 1, 0);
        if (place_random(g, k, -1, &s, 50) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: mixed: nothing fits");
    }
    return 0;
}

/* The k-th face whose profile edge runs from profile vertex i (a face of the extrusion). */
static int face_of_edge(const gen_t *g, int i)
{
    for (int k = 0; k < g->nface; k++)
        if (g->face[k].edge == i)
            return k;
    return -1;
}

/* chamfer: block L 40-120, W 30-100, H 15-50 whose top edge at x = L is chamfered (c 2-8 mm
 * at 30, 45 or 60 degrees) and whose top edge at x = 0 is a fillet (radius 3-10 mm, a 4-facet
 * arc: what a CAD export of a rounded edge looks like at coarse tessellation). 1-4 holes,
 * counterbores or pockets on the flat top; a hole normal to the chamfer when it is wide enough;
 * sometimes a hole in a side face. Angled faces and the facets of a fillet are what real parts
 * have and the other kinds do not (no face here but the chamfer is at a right angle). */
static int recipe_chamfer(gen_t *g)
{
    double L = rng_r(g, 40, 120), W = rng_r(g, 30, 100), H = rng_r(g, 15, 50);
    static const double angs[3] = {30, 45, 60};
    double a = angs[rng_i(g, 0, 2)] * M_PI / 180; /* the chamfer face's angle to the top */
    double c = rng_r(g, 2, fmin(8, H / 3)), cx = c * cos(a) / fmax(cos(a), sin(a)),
           cz = c * sin(a) / fmax(cos(a), sin(a)); /* the longer leg is c */
    double rf = rng_r(g, 3, fmin(10, H / 3));
    double x[MAX_PROFILE], z[MAX_PROFILE];
    int n = 0;
    x[n] = 0, z[n++] = 0;
    x[n] = L, z[n++] = 0;
    x[n] = L, z[n++] = H - cz;
    x[n] = L - cx, z[n++] = H;
    for (int j = 0; j <= 4; j++) { /* the fillet from (rf, H) to (0, H - rf) */
        double t = M_PI / 2 * (1 + j / 4.0);
        x[n] = rf + rf * cos(t), z[n++] = H - rf + rf * sin(t);
    }
    x[n - 5] = rf, z[n - 5] = H; /* exact end points: no round-off at the tangent points */
    x[n - 1] = 0, z[n - 1] = H - rf;
    base_profile(g, "block", n, x, z, W);
    faces_build(g);
    int top = face_of_edge(g, 3), cham = face_of_edge(g, 2);
    static const char *types[4] = {"hole", "hole", "counterbore", "pocket"};
    int nt = rng_i(g, 1, 4), placed = 0;
    for (int i = 0; placed < nt && i < 4 * nt; i++)
        placed += random_feature(g, top, -1, types[rng_i(g, 0, 3)], face_scale(g, top)) >= 0;
    if (face_scale(g, cham) >= 3 + 2 * WALL + 0.5 && chance(g, 0.8)) {
        spec_t s = spec_hole(pick_drill(g, fmin(8, face_scale(g, cham) - 2 * WALL - 0.5)), 0,
                             -rng_r(g, 0.3, 0.6));
        place_random(g, cham, -1, &s, 20);
    }
    if (chance(g, 0.4)) {
        int k = face_find(g, 0, chance(g, 0.5) ? 1 : -1, 0, 0);
        random_feature(g, k, -1, "hole", face_scale(g, k));
    }
    if (!placed) {
        spec_t s = spec_hole(4, 0, -0.5);
        if (place_random(g, top, -1, &s, 50) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: chamfer: nothing fits");
    }
    return 0;
}

/* angled: block L 50-130, W 30-100 with a flat top at H 25-60 over x in [0, a] and a slope at
 * 10-40 degrees down to x = L. 1-3 holes (blind or through to the bottom when the exit is clean)
 * and sometimes a pocket normal to the slope: only a tilted tool reaches them square; 0-2 holes
 * on the flat top, sometimes one in a side face. */
static int recipe_angled(gen_t *g)
{
    double L = rng_r(g, 50, 130), W = rng_r(g, 30, 100), H = rng_r(g, 25, 60);
    double th = rng_r(g, 10, 40) * M_PI / 180, a = rng_r(g, 0.2, 0.4) * L;
    double h1 = H - (L - a) * tan(th);
    if (h1 < 8) { /* too steep for the length: shorten the slope's run to keep an 8 mm end */
        a = L - (H - 8) / tan(th);
        h1 = 8;
    }
    if (a < 10)
        a = 10, h1 = H - (L - a) * tan(th);
    if (h1 < 5)
        return cnc_error_set(CNC_EINTERNAL, "gen: angled: no room for the slope");
    const double x[5] = {0, L, L, a, 0}, z[5] = {0, 0, h1, H, H};
    base_profile(g, "block", 5, x, z, W);
    faces_build(g);
    int slope = face_of_edge(g, 2), top = face_of_edge(g, 3);
    int ns = rng_i(g, 1, 3), placed = 0;
    for (int i = 0; placed < ns && i < 5 * ns; i++) {
        const char *t = chance(g, 0.25) ? "pocket" : chance(g, 0.3) ? "counterbore" : "hole";
        placed += random_feature(g, slope, -1, t, face_scale(g, slope)) >= 0;
    }
    int nt = rng_i(g, 0, 2);
    for (int i = 0; i < nt; i++)
        random_feature(g, top, -1, "hole", face_scale(g, top));
    if (chance(g, 0.3)) {
        int k = face_find(g, 0, chance(g, 0.5) ? 1 : -1, 0, 0);
        random_feature(g, k, -1, "hole", face_scale(g, k));
    }
    if (!placed) {
        spec_t s = spec_hole(5, 0, -0.5);
        if (place_random(g, slope, -1, &s, 50) < 0)
            return cnc_error_set(CNC_EINTERNAL, "gen: angled: nothing fits on the slope");
    }
    return 0;
}

/* ---- public -------------------------------------------------------------------------------- */
static uint64_t kind_hash(const char *s)
{
    uint64_t h = 1469598103934665603ull; /* FNV-1a: a stable per-kind stream offset */
    for (; *s; s++)
        h = (h ^ (unsigned char)*s) * 1099511628211ull;
    return h;
}

static void fill_info(const gen_t *g, const char *kind, uint64_t seed, gen_info_t *info)
{
    memset(info, 0, sizeof *info);
    info->kind = kind;
    info->seed = seed;
    info->base = g->base;
    for (int i = 0; i < g->np; i++) {
        info->base_size[0] = fmax(info->base_size[0], g->px[i]);
        info->base_size[2] = fmax(info->base_size[2], g->pz[i]);
    }
    info->base_size[1] = g->W;
    info->n_features = g->nf;
    for (int k = 0; k < g->nf; k++) {
        const feat_t *F = &g->f[k];
        const face_t *fc = &g->face[F->face];
        gen_feature_t *o = &info->feat[k];
        o->type = F->sp.type;
        o->shape = F->sp.shape == SH_CIRCLE ? "circle"
                   : F->sp.rc >= fmin(F->sp.hx, F->sp.hy) - 1e-12 ? "obround"
                                                                   : "rect";
        o->parent = F->parent;
        o->through = F->sp.through;
        o->additive = F->sp.additive;
        face_point(fc, F->cu, F->cv, F->level0, o->center);
        memcpy(o->normal, fc->N, sizeof o->normal);
        o->size[0] = 2 * F->sp.hx;
        o->size[1] = F->sp.shape == SH_CIRCLE ? 2 * F->sp.hx : 2 * F->sp.hy;
        o->corner_r = F->sp.shape == SH_CIRCLE ? F->sp.hx : F->sp.rc;
        o->angle_deg = F->sp.ang * 180 / M_PI;
        o->depth = fabs(F->level1 - F->level0);
        o->segments = F->np;
        o->needs_rotation = !(fc->N[2] > 1 - 1e-9); /* a tilted face too: its axis is not +z */
    }
}

int gen_part_info(const char *kind, uint64_t seed, mesh_t *out, gen_info_t *info)
{
    size_t ki = N_KINDS;
    for (size_t i = 0; i < N_KINDS; i++)
        if (kind && strcmp(kind, kinds[i].name) == 0)
            ki = i;
    if (ki == N_KINDS) {
        char list[256] = "";
        for (size_t i = 0; i < N_KINDS; i++) {
            strcat(list, i ? ", " : "");
            strcat(list, kinds[i].name);
        }
        return cnc_error_set(CNC_EINVAL, "unknown kind '%s' (kinds: %s)", kind ? kind : "",
                             list);
    }
    gen_t *g = cnc_calloc(1, sizeof *g);
    if (!g)
        return CNC_ENOMEM;
    cnc_rng_seed(&g->rng, seed ^ kind_hash(kinds[ki].name));
    int rc = kinds[ki].fn(g);
    if (rc == 0)
        rc = build_mesh(g);
    if (rc == 0 && info)
        fill_info(g, kinds[ki].name, seed, info);
    if (rc == 0 && (rc = mesh_alloc(out, g->nv, g->nt)) == 0) {
        memcpy(out->v, g->v, (size_t)g->nv * 3 * sizeof *g->v);
        memcpy(out->t, g->t, (size_t)g->nt * 3 * sizeof *g->t);
    }
    free(g->v);
    free(g->t);
    free(g);
    return rc;
}

int gen_part(const char *kind, uint64_t seed, mesh_t *out)
{
    return gen_part_info(kind, seed, out, NULL);
}
