/* machine.c — the CNC machining model (machine.h; CNC-Net §3.1, eqs. 1–6 and 9). */
#include "machine/machine.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- rotation (eq. 6) ------------------------------------------------------------------------ */

/* Counter-clockwise about X by tx, then about Y by ty (fixed machine axes): R = Ry · Rx. */
void machine_rotation(double tx, double ty, double R[9])
{
    double cx = cos(tx), sx = sin(tx), cy = cos(ty), sy = sin(ty);
    /* Rx = [1 0 0; 0 cx -sx; 0 sx cx],  Ry = [cy 0 sy; 0 1 0; -sy 0 cy] */
    R[0] = cy;  R[1] = sy * sx; R[2] = sy * cx;
    R[3] = 0;   R[4] = cx;      R[5] = -sx;
    R[6] = -sy; R[7] = cy * sx; R[8] = cy * cx;
}

void machine_op_update_rotation(machine_op_t *op)
{
    machine_rotation(op->theta[0], op->theta[1], op->R);
}

static inline void rotate(const double R[9], const double p[3], double q[3])
{
    q[0] = R[0] * p[0] + R[1] * p[1] + R[2] * p[2];
    q[1] = R[3] * p[0] + R[4] * p[1] + R[5] * p[2];
    q[2] = R[6] * p[0] + R[7] * p[1] + R[8] * p[2];
}

/* A drill's point (MACHINE_DRILL_TIP_RATIO): how far below the full-diameter depth c_z its
 * cone reaches at squared distance d2 from the axis (0 for a mill, and beyond the radius). */
static inline double drill_tip(const machine_op_t *op)
{
    return op->type == MACHINE_OP_DRILL && op->radius > 0 ? op->radius * MACHINE_DRILL_TIP_RATIO
                                                           : 0;
}

static inline double cone_drop(const machine_op_t *op, double d2)
{
    const double tip = drill_tip(op);
    if (!(tip > 0))
        return 0;
    const double d = sqrt(fmax(d2, 0));
    return d < op->radius ? tip * (1 - d / op->radius) : 0;
}

/* ---- primitives (eqs. 1, 2, 4, 5) ---------------------------------------------------------- */

double machine_stock_eval(const double half[3], const double p[3])
{
    double a = fabs(p[0]) - half[0], b = fabs(p[1]) - half[1], c = fabs(p[2]) - half[2];
    return fmax(a, fmax(b, c));
}

/* Squared xy distance from (px, py) to the segment [a, b]; *u is the closest point's parameter. */
static inline double seg_dist2(double px, double py, const double *a, const double *b, double *u)
{
    double dx = b[0] - a[0], dy = b[1] - a[1];
    double L2 = dx * dx + dy * dy;
    double t = 0;
    if (L2 > 0) {
        t = ((px - a[0]) * dx + (py - a[1]) * dy) / L2;
        t = t < 0 ? 0 : (t > 1 ? 1 : t);
    }
    double ex = a[0] + t * dx - px, ey = a[1] + t * dy - py;
    *u = t;
    return ex * ex + ey * ey;
}

/* Smallest squared distance from (px, py) to the path's segments (or its single point). */
static double path_dist2(const machine_op_t *op, double px, double py, int *seg, double *u)
{
    double best = INFINITY, t;
    *seg = 0;
    *u = 0;
    if (op->n_path == 1)
        return seg_dist2(px, py, op->path, op->path, u);
    for (int k = 0; k + 1 < op->n_path; k++) {
        double d2 = seg_dist2(px, py, op->path + 2 * k, op->path + 2 * k + 2, &t);
        if (d2 < best) {
            best = d2;
            *seg = k;
            *u = t;
        }
    }
    return best;
}

double machine_path_dist2(const machine_op_t *op, double x, double y)
{
    int seg;
    double u;
    return path_dist2(op, x, y, &seg, &u);
}

double machine_op_eval(const machine_op_t *op, const double p[3], machine_hit_t *hit)
{
    double q[3];
    int seg;
    double u;
    rotate(op->R, p, q);
    const double d2 = path_dist2(op, q[0], q[1], &seg, &u);
    double lat = d2 - op->radius * op->radius;
    double dep = op->depth - cone_drop(op, d2) - q[2];
    if (hit) {
        hit->term = dep > lat;
        hit->seg = seg;
        hit->u = u;
        memcpy(hit->q, q, sizeof q);
    }
    return fmax(lat, dep);
}

double machine_eval_point(const double half[3], const machine_op_t *ops, int n_ops,
                          const double p[3])
{
    double s = machine_stock_eval(half, p);
    for (int i = 0; i < n_ops; i++)
        s = fmax(s, -machine_op_eval(ops + i, p, NULL)); /* eq. 9: subtraction */
    return s;
}

/* ---- the exact gouge check ------------------------------------------------------------------ */

void machine_op_path_box(const machine_op_t *op, double margin, double lo[2], double hi[2])
{
    double bx0 = INFINITY, bx1 = -INFINITY, by0 = INFINITY, by1 = -INFINITY;
    for (int k = 0; k < op->n_path; k++) {
        bx0 = fmin(bx0, op->path[2 * k]);
        bx1 = fmax(bx1, op->path[2 * k]);
        by0 = fmin(by0, op->path[2 * k + 1]);
        by1 = fmax(by1, op->path[2 * k + 1]);
    }
    lo[0] = bx0 - margin;
    hi[0] = bx1 + margin;
    lo[1] = by0 - margin;
    hi[1] = by1 + margin;
}

static double cross2(const double o[2], const double a[2], const double b[2])
{
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
}

/* Squared distance between segments ab and cd (0 if they cross). */
static double seg_seg_d2(const double a[2], const double b[2], const double c[2], const double d[2])
{
    double d1 = cross2(a, b, c), d2 = cross2(a, b, d), d3 = cross2(c, d, a), d4 = cross2(c, d, b);
    if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0)))
        return 0;
    double u, m = seg_dist2(c[0], c[1], a, b, &u);
    m = fmin(m, seg_dist2(d[0], d[1], a, b, &u));
    m = fmin(m, seg_dist2(a[0], a[1], c, d, &u));
    return fmin(m, seg_dist2(b[0], b[1], c, d, &u));
}

/* Is p inside the convex polygon P (n vertices, either orientation)? */
static int in_convex(const double (*P)[2], int n, const double p[2])
{
    int pos = 0, neg = 0;
    for (int i = 0; i < n; i++) {
        double c = cross2(P[i], P[(i + 1) % n], p);
        pos += c > 0;
        neg += c < 0;
    }
    return !(pos && neg);
}

int machine_op_gouges(const machine_op_t *op, const double *tri, int nt, double tol)
{
    if (!tri || nt <= 0 || op->n_path < 1 || !(op->radius > 0) || !isfinite(op->depth))
        return 0;
    const double *R = op->R;
    /* a drill's cone is checked as the cylinder that holds it, down to its point: never a
     * gouge passed, at worst a drill refused that would have just missed a floor */
    double r = op->radius - tol, zc = op->depth - drill_tip(op) + tol;
    if (r <= 0)
        return 0;
    double blo[2], bhi[2];
    machine_op_path_box(op, 0, blo, bhi);
    if (!isfinite(blo[0] + bhi[0] + blo[1] + bhi[1]))
        return 0;
    double bx0 = blo[0] - r, bx1 = bhi[0] + r, by0 = blo[1] - r, by1 = bhi[1] + r;
    for (int i = 0; i < nt; i++) {
        double q[3][3];
        const double *p = tri + 9 * (size_t)i;
        double zmax = -INFINITY;
        for (int v = 0; v < 3; v++) {
            rotate(R, p + 3 * v, q[v]);
            zmax = fmax(zmax, q[v][2]);
        }
        if (zmax <= zc)
            continue;
        /* the triangle above the tool's tip, clipped (Sutherland-Hodgman against z > zc) */
        double P[4][2];
        int n = 0;
        for (int v = 0; v < 3; v++) {
            const double *a = q[v], *b = q[(v + 1) % 3];
            int ia = a[2] > zc, ib = b[2] > zc;
            if (ia) {
                P[n][0] = a[0];
                P[n++][1] = a[1];
            }
            if (ia != ib) {
                double u = (zc - a[2]) / (b[2] - a[2]);
                P[n][0] = a[0] + u * (b[0] - a[0]);
                P[n++][1] = a[1] + u * (b[1] - a[1]);
            }
        }
        double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
        for (int k = 0; k < n; k++) {
            x0 = fmin(x0, P[k][0]);
            x1 = fmax(x1, P[k][0]);
            y0 = fmin(y0, P[k][1]);
            y1 = fmax(y1, P[k][1]);
        }
        if (x1 < bx0 || x0 > bx1 || y1 < by0 || y0 > by1)
            continue;
        double r2 = r * r;
        int ns = op->n_path > 1 ? op->n_path - 1 : 1;
        for (int k = 0; k < ns; k++) {
            const double *a = op->path + 2 * k, *b = op->path + 2 * (op->n_path > 1 ? k + 1 : k);
            if (fmax(a[0], b[0]) + r < x0 || fmin(a[0], b[0]) - r > x1 ||
                fmax(a[1], b[1]) + r < y0 || fmin(a[1], b[1]) - r > y1)
                continue;
            if (n >= 3 && in_convex((const double (*)[2])P, n, a))
                return 1;
            for (int e = 0; e < n; e++)
                if (seg_seg_d2(a, b, P[e], P[(e + 1) % n]) < r2)
                    return 1;
        }
    }
    return 0;
}

/* ---- banded evaluation: an operation's reach ------------------------------------------------ */

/* A 2D bucket grid over an operation's path in the machine xy plane: each bucket lists the
 * segments that pass within `reach` of it, so a point looks only at nearby segments.
 *
 * Robustness: the trainer hands this code raw network outputs, and a plan file may
 * hold anything plan_read lets through, so no number here is trusted to fit an int. Every
 * double is clamped BEFORE it is converted (a cast of NaN or of a value outside int's range is
 * undefined behaviour; on x86 it gives INT_MIN, which once indexed an array from a path point at
 * 1e10 mm). Two fallbacks keep the index small and correct whatever the input:
 *  - `none`: an operation with a NaN or infinite parameter (or no path) cuts nothing;
 *  - `all`:  one bucket holding every segment, when the bucket geometry is not finite (a radius
 *            so large that r² overflows) or the index would exceed MACHINE_REACH_MAX_ENTRIES
 *            (a long zig-zag path): slower, but exact and bounded in memory. */
struct machine_reach {
    double tau, reach2, r2;
    double lo[2], cell;
    int nx, ny;
    int none, all;
    int *start; /* (nx*ny + 1) CSR offsets */
    int *segs;  /* segment indices */
};

#define MACHINE_REACH_MAX_BUCKETS 256       /* per axis; the grid is built with at most 130 */
#define MACHINE_REACH_MAX_ENTRIES (1 << 24) /* 64 MiB of segment indices per operation */

/* x clamped to [lo, hi] and then converted; NaN gives nan_to. */
static inline int clamp_int(double x, int lo, int hi, int nan_to)
{
    if (isnan(x))
        return nan_to;
    if (x <= lo)
        return lo;
    if (x >= hi)
        return hi;
    return (int)x;
}

void machine_reach_free(machine_reach_t *ix)
{
    if (!ix)
        return;
    free(ix->start);
    free(ix->segs);
    free(ix);
}

static int op_is_finite(const machine_op_t *op)
{
    if (!op->path || op->n_path < 1 || !isfinite(op->radius) || !isfinite(op->depth) ||
        !isfinite(op->theta[0]) || !isfinite(op->theta[1]))
        return 0;
    for (int k = 0; k < 9; k++)
        if (!isfinite(op->R[k]))
            return 0;
    for (long k = 0; k < 2L * op->n_path; k++)
        if (!isfinite(op->path[k]))
            return 0;
    return 1;
}

/* The `all` fallback: one bucket listing every segment. */
static machine_reach_t *reach_all(machine_reach_t *ix, int ns)
{
    free(ix->start);
    free(ix->segs);
    ix->all = 1;
    ix->nx = ix->ny = 1;
    ix->lo[0] = ix->lo[1] = -INFINITY;
    ix->cell = INFINITY;
    ix->start = cnc_calloc(2, sizeof *ix->start);
    ix->segs = cnc_calloc((size_t)ns, sizeof *ix->segs);
    if (!ix->start || !ix->segs) {
        machine_reach_free(ix);
        return NULL;
    }
    ix->start[1] = ns;
    for (int s = 0; s < ns; s++)
        ix->segs[s] = s;
    return ix;
}

machine_reach_t *machine_reach_new(const machine_op_t *op, double tau)
{
    machine_reach_t *ix = cnc_calloc(1, sizeof *ix);
    if (!ix)
        return NULL;
    ix->tau = tau;
    if (!op_is_finite(op) || !(tau > 0)) {
        ix->none = 1; /* cuts nothing: machine_op_eval_band always answers "O >= tau" */
        ix->nx = ix->ny = 1;
        ix->start = cnc_calloc(2, sizeof *ix->start);
        if (!ix->start) {
            machine_reach_free(ix);
            return NULL;
        }
        return ix;
    }
    ix->r2 = op->radius * op->radius;
    double reach = sqrt(ix->r2 + tau); /* beyond it d² − r² ≥ tau */
    ix->reach2 = reach * reach;
    int ns = op->n_path > 1 ? op->n_path - 1 : 1;
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int k = 0; k < op->n_path; k++)
        for (int a = 0; a < 2; a++) {
            lo[a] = fmin(lo[a], op->path[2 * k + a]);
            hi[a] = fmax(hi[a], op->path[2 * k + a]);
        }
    for (int a = 0; a < 2; a++) {
        lo[a] -= reach;
        hi[a] += reach;
    }
    double ext = fmax(hi[0] - lo[0], hi[1] - lo[1]);
    ix->cell = fmax(reach, ext / 128.0);
    double fnx = ceil((hi[0] - lo[0]) / ix->cell) + 1, fny = ceil((hi[1] - lo[1]) / ix->cell) + 1;
    if (!isfinite(ext) || !isfinite(ix->cell) || !(ix->cell > 0) || !isfinite(lo[0]) ||
        !isfinite(lo[1]) || !(fnx <= MACHINE_REACH_MAX_BUCKETS) ||
        !(fny <= MACHINE_REACH_MAX_BUCKETS))
        return reach_all(ix, ns);
    ix->nx = clamp_int(fnx, 1, MACHINE_REACH_MAX_BUCKETS, 1);
    ix->ny = clamp_int(fny, 1, MACHINE_REACH_MAX_BUCKETS, 1);
    ix->lo[0] = lo[0];
    ix->lo[1] = lo[1];
    size_t nb = (size_t)ix->nx * ix->ny;
    ix->start = cnc_calloc(nb + 1, sizeof *ix->start);
    if (!ix->start) {
        machine_reach_free(ix);
        return NULL;
    }
    /* two passes: count, then fill */
    size_t total = 0;
    for (int pass = 0; pass < 2; pass++) {
        int *fill = NULL;
        if (pass == 1) {
            for (size_t b = 0; b < nb; b++)
                ix->start[b + 1] += ix->start[b];
            ix->segs = cnc_calloc((size_t)ix->start[nb] + 1, sizeof *ix->segs);
            fill = cnc_calloc(nb, sizeof *fill);
            if (!ix->segs || !fill) {
                free(fill);
                machine_reach_free(ix);
                return NULL;
            }
        }
        for (int s = 0; s < ns; s++) {
            const double *a = op->path + 2 * s, *b = op->path + 2 * (op->n_path > 1 ? s + 1 : s);
            int x0 = clamp_int(floor((fmin(a[0], b[0]) - reach - lo[0]) / ix->cell), 0, ix->nx - 1, 0);
            int x1 = clamp_int(floor((fmax(a[0], b[0]) + reach - lo[0]) / ix->cell), 0, ix->nx - 1,
                               ix->nx - 1);
            int y0 = clamp_int(floor((fmin(a[1], b[1]) - reach - lo[1]) / ix->cell), 0, ix->ny - 1, 0);
            int y1 = clamp_int(floor((fmax(a[1], b[1]) + reach - lo[1]) / ix->cell), 0, ix->ny - 1,
                               ix->ny - 1);
            for (int x = x0; x <= x1; x++)
                for (int y = y0; y <= y1; y++) {
                    /* skip buckets farther than reach from the segment (test on the bucket
                     * centre, padded by the bucket's half-diagonal) */
                    double cx = lo[0] + (x + 0.5) * ix->cell, cy = lo[1] + (y + 0.5) * ix->cell, u;
                    double lim = reach + 0.7072 * ix->cell;
                    if (seg_dist2(cx, cy, a, b, &u) > lim * lim)
                        continue;
                    size_t bi = (size_t)x * ix->ny + y;
                    if (pass == 0) {
                        ix->start[bi + 1]++;
                        total++;
                    } else {
                        ix->segs[ix->start[bi] + fill[bi]++] = s;
                    }
                }
            if (pass == 0 && total > MACHINE_REACH_MAX_ENTRIES)
                return reach_all(ix, ns); /* before any count can overflow an int */
        }
        free(fill);
    }
    return ix;
}

/* The lateral term of eq. 4 at machine-frame (x, y): the nearest segment of the bucket and
 * d² − r², or 0 when no segment is within reach (then O ≥ tau wherever the depth term is). */
static int op_lateral(const machine_op_t *op, const machine_reach_t *ix, double x, double y,
                      double *lat, int *seg, double *useg)
{
    size_t bi = 0;
    if (!ix->all) {
        /* the bucket in double first: a far point must not be cast to int */
        double fx = floor((x - ix->lo[0]) / ix->cell), fy = floor((y - ix->lo[1]) / ix->cell);
        if (!(fx >= 0 && fy >= 0 && fx < ix->nx && fy < ix->ny))
            return 0;
        bi = (size_t)fx * ix->ny + (size_t)fy;
    }
    double best = ix->reach2, u, bu = 0;
    int bs = -1;
    for (int s = ix->start[bi]; s < ix->start[bi + 1]; s++) {
        int k0 = ix->segs[s];
        const double *a = op->path + 2 * k0;
        const double *b = op->n_path > 1 ? a + 2 : a;
        double d2 = seg_dist2(x, y, a, b, &u);
        if (d2 < best || (d2 == best && bs >= 0 && k0 < bs)) { /* ties: lowest segment */
            best = d2;
            bs = k0;
            bu = u;
        }
    }
    if (bs < 0)
        return 0;
    *lat = best - ix->r2;
    *seg = bs;
    *useg = bu;
    return 1;
}

/* O_s within the band; with cone, a drill's point below c_z as the carver and the simulator
 * see it, without, the flat-bottomed hole the training stage's carving differentiates. */
static int eval_band(const machine_op_t *op, const machine_reach_t *ix, const double p[3],
                     double *value, machine_hit_t *hit, int cone)
{
    if (ix->none)
        return 0;
    double q[3];
    rotate(op->R, p, q);
    double dep = op->depth - q[2];
    if (!(dep - (cone ? drill_tip(op) : 0) < ix->tau))
        return 0; /* below the tool tip by more than the band (or not a number) */
    double lat, bu;
    int bs;
    if (!op_lateral(op, ix, q[0], q[1], &lat, &bs, &bu))
        return 0;
    if (cone)
        dep -= cone_drop(op, lat + ix->r2);
    *value = fmax(lat, dep);
    if (hit) {
        hit->term = dep > lat;
        hit->seg = bs;
        hit->u = bu;
        memcpy(hit->q, q, sizeof q);
    }
    return 1;
}

int machine_op_eval_band(const machine_op_t *op, const machine_reach_t *ix, const double p[3],
                         double *value, machine_hit_t *hit)
{
    return eval_band(op, ix, p, value, hit, 0);
}

static int tool_grid_axis(const double R[9]);

int machine_op_lateral(const machine_op_t *op, const machine_reach_t *ix, const double p[3],
                       double *lat)
{
    if (ix->none)
        return 0;
    double q[3], bu;
    int bs;
    rotate(op->R, p, q);
    return op_lateral(op, ix, q[0], q[1], lat, &bs, &bu);
}

int machine_op_grid_axis(const machine_op_t *op) { return tool_grid_axis(op->R); }

void machine_reach_bounds(const machine_op_t *op, const machine_reach_t *ix, const double lo[3],
                          const double hi[3], double blo[3], double bhi[3])
{
    if (ix->none) { /* an empty box: lo > hi on every axis */
        for (int a = 0; a < 3; a++) {
            blo[a] = hi[a];
            bhi[a] = lo[a];
        }
        return;
    }
    /* the machine-frame box (path xy box ± reach) × [c_z − tau, top of the box], whose corners
     * are turned back to the part frame with Rᵀ */
    double mlo[3] = {ix->lo[0], ix->lo[1], op->depth - ix->tau - drill_tip(op)};
    double mhi[3] = {ix->lo[0] + ix->nx * ix->cell, ix->lo[1] + ix->ny * ix->cell, -INFINITY};
    for (int c = 0; c < 8; c++) { /* highest machine z of the box */
        double p[3] = {c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]};
        mhi[2] = fmax(mhi[2], op->R[6] * p[0] + op->R[7] * p[1] + op->R[8] * p[2]);
    }
    /* an unbounded machine box (the `all` index, a huge radius) would give 0 · ∞ = NaN below,
     * which fmin/fmax would silently drop: the whole box is the only safe answer */
    for (int a = 0; a < 3; a++)
        if (!isfinite(mlo[a]) || !isfinite(mhi[a])) {
            memcpy(blo, lo, 3 * sizeof *lo);
            memcpy(bhi, hi, 3 * sizeof *hi);
            return;
        }
    for (int a = 0; a < 3; a++) {
        double l = INFINITY, h = -INFINITY;
        for (int c = 0; c < 8; c++) {
            double q[3] = {c & 1 ? mhi[0] : mlo[0], c & 2 ? mhi[1] : mlo[1], c & 4 ? mhi[2] : mlo[2]};
            double v = op->R[a] * q[0] + op->R[3 + a] * q[1] + op->R[6 + a] * q[2]; /* (Rᵀ q)_a */
            l = fmin(l, v);
            h = fmax(h, v);
        }
        blo[a] = fmax(lo[a], l);
        bhi[a] = fmin(hi[a], h);
    }
}

/* ---- fast carving on a grid ------------------------------------------------------------------ */

static inline float clampf(double v, double tau)
{
    return (float)(v < -tau ? -tau : (v > tau ? tau : v));
}

/* The grid axis the tool axis lies along, when the rotation is a signed permutation to within
 * 1e-12 (every direction snapped to 0/±90/180°: machine_rotation leaves cos 90° ≈ 6e-17 terms),
 * else -1. */
static int tool_grid_axis(const double R[9])
{
    int az = -1;
    for (int r = 0; r < 3; r++) {
        int c = -1;
        for (int k = 0; k < 3; k++) {
            const double v = fabs(R[3 * r + k]);
            if (fabs(v - 1) < 1e-12) {
                if (c >= 0)
                    return -1;
                c = k;
            } else if (!(v < 1e-12)) {
                return -1;
            }
        }
        if (c < 0)
            return -1;
        if (r == 2)
            az = c;
    }
    return az;
}

static void cell_update(float *cell, double o, double tau)
{
    const float c = clampf(-o, tau);
    if (c > *cell)
        *cell = c;
}

/* Apply one operation to the clamped field (tau finite). Along a grid axis, the lateral term
 * of eq. 4 (the distance to the path, the costly part) does not change along a grid column
 * parallel to the tool: it is found once per column and only the depth term is evaluated per
 * cell (the per-cell evaluation, machine_op_eval_band, is the twin tests compare against). */
static int carve_op_banded(const machine_op_t *op, const grid_t *g, double tau, float *field)
{
    machine_reach_t *ix = machine_reach_new(op, tau);
    if (!ix)
        return cnc_error_set(CNC_ENOMEM, "out of memory carving an operation");
    const int ny = g->n[1], nz = g->n[2];
    double blo[3], bhi[3];
    machine_reach_bounds(op, ix, g->lo, g->hi, blo, bhi);
    /* cell ranges, clamped to the grid in double before the cast (a box far outside the grid
     * gives an empty range; a NaN bound, the whole axis) */
    int ilo[3], ihi[3];
    for (int a = 0; a < 3; a++) {
        double h = (g->hi[a] - g->lo[a]) / g->n[a];
        ilo[a] = clamp_int(floor((blo[a] - g->lo[a]) / h - 1), 0, g->n[a], 0);
        ihi[a] = clamp_int(ceil((bhi[a] - g->lo[a]) / h + 1), -1, g->n[a] - 1, g->n[a] - 1);
    }
    const int az = ix->none ? -1 : tool_grid_axis(op->R);
    if (az >= 0) {
        const size_t st[3] = {(size_t)ny * nz, (size_t)nz, 1};
        const int au = az == 0 ? 1 : 0, av = az == 2 ? 1 : 2;
#pragma omp parallel for schedule(dynamic, 1)
        for (int u = ilo[au]; u <= ihi[au]; u++) {
            int c[3];
            double p[3], q[3], lat, bu;
            int bs;
            c[au] = u;
            for (int v = ilo[av]; v <= ihi[av]; v++) {
                c[av] = v;
                c[az] = ilo[az];
                grid_point(g, c[0], c[1], c[2], p);
                rotate(op->R, p, q);
                if (!op_lateral(op, ix, q[0], q[1], &lat, &bs, &bu) || !(lat < tau))
                    continue; /* O ≥ tau all along the column: nothing changes */
                const double drop = cone_drop(op, lat + ix->r2);
                for (int t = ilo[az]; t <= ihi[az]; t++) {
                    c[az] = t;
                    float *cell = field + c[0] * st[0] + c[1] * st[1] + c[2] * st[2];
                    if (*cell >= tau)
                        continue;
                    grid_point(g, c[0], c[1], c[2], p);
                    const double dep =
                        op->depth - drop - (op->R[6] * p[0] + op->R[7] * p[1] + op->R[8] * p[2]);
                    if (dep < tau)
                        cell_update(cell, fmax(lat, dep), tau);
                }
            }
        }
        machine_reach_free(ix);
        return 0;
    }
#pragma omp parallel for schedule(dynamic, 1)
    for (int i = ilo[0]; i <= ihi[0]; i++) {
        double p[3], o;
        for (int j = ilo[1]; j <= ihi[1]; j++) {
            float *row = field + ((size_t)i * ny + j) * nz;
            for (int k = ilo[2]; k <= ihi[2]; k++) {
                if (row[k] >= tau)
                    continue; /* already air beyond the band */
                grid_point(g, i, j, k, p);
                if (!eval_band(op, ix, p, &o, NULL, 1))
                    continue; /* O ≥ tau: −O ≤ −tau changes nothing */
                cell_update(row + k, o, tau);
            }
        }
    }
    machine_reach_free(ix);
    return 0;
}

int machine_carve_grid(const double half[3], const machine_op_t *ops, int n_ops, const grid_t *g,
                       double tau, float *field)
{
    CNC_CHECK(tau > 0, CNC_EINVAL, "carving band must be positive");
    CNC_CHECK(g && field && n_ops >= 0 && (ops || n_ops == 0), CNC_EINVAL,
              "machine_carve_grid: no grid, field or operations");
    for (int a = 0; a < 3; a++)
        CNC_CHECK(isfinite(half[a]) && half[a] >= 0, CNC_EINVAL,
                  "machine_carve_grid: stock half-extent %g is not a finite size", half[a]);
    const int ny = g->n[1], nz = g->n[2];
#pragma omp parallel for schedule(static)
    for (int i = 0; i < g->n[0]; i++) {
        double p[3];
        for (int j = 0; j < ny; j++)
            for (int k = 0; k < nz; k++) {
                grid_point(g, i, j, k, p);
                double s = machine_stock_eval(half, p);
                if (isinf(tau)) /* exact: the naive evaluator */
                    s = machine_eval_point(half, ops, n_ops, p);
                field[((size_t)i * ny + j) * nz + k] = isinf(tau) ? (float)s : clampf(s, tau);
            }
    }
    if (isinf(tau))
        return 0;
    for (int o = 0; o < n_ops; o++)
        CNC_TRY(carve_op_banded(ops + o, g, tau, field));
    return 0;
}
