/* rest.c — the in-process stock of the post (rest.h): a byte per cell, 1 while any of the cell
 * may still be material. */
#include "post/rest.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

struct rest_stock {
    grid_t g;
    double h[3];   /* cell sizes */
    double margin; /* half a cell diagonal */
    unsigned char *m;
};

rest_stock_t *rest_stock_new(const double half[3], double cell)
{
    double longest = 0;
    for (int a = 0; a < 3; a++) {
        if (!(isfinite(half[a]) && half[a] > 0)) {
            cnc_error_set(CNC_EINVAL, "rest stock: half-extent %g is not positive", half[a]);
            return NULL;
        }
        longest = fmax(longest, 2 * half[a]);
    }
    if (!(isfinite(cell) && cell > 0)) {
        cnc_error_set(CNC_EINVAL, "rest stock: cell size %g is not positive", cell);
        return NULL;
    }
    cell = fmax(cell, longest / REST_MAX_CELLS);
    rest_stock_t *rs = cnc_calloc(1, sizeof *rs);
    if (!rs)
        return NULL;
    int n[3];
    double lo[3], hi[3], d2 = 0;
    for (int a = 0; a < 3; a++) {
        n[a] = (int)ceil(2 * half[a] / cell - 1e-9);
        if (n[a] < 1)
            n[a] = 1;
        lo[a] = -half[a], hi[a] = half[a];
        rs->h[a] = 2 * half[a] / n[a];
        d2 += rs->h[a] * rs->h[a];
    }
    rs->margin = 0.5 * sqrt(d2);
    if (grid_init(&rs->g, lo, hi, n) < 0) {
        free(rs);
        return NULL;
    }
    /* every cell lies in the stock: all material at first */
    rs->m = malloc(grid_count(&rs->g));
    if (!rs->m) {
        cnc_error_set(CNC_ENOMEM, "out of memory for the rest stock (%d x %d x %d cells)", n[0],
                      n[1], n[2]);
        free(rs);
        return NULL;
    }
    memset(rs->m, 1, grid_count(&rs->g));
    return rs;
}

void rest_stock_free(rest_stock_t *rs)
{
    if (!rs)
        return;
    free(rs->m);
    free(rs);
}

double rest_stock_margin(const rest_stock_t *rs) { return rs->margin; }

long rest_stock_count(const rest_stock_t *rs)
{
    long c = 0;
    const size_t n = grid_count(&rs->g);
    for (size_t i = 0; i < n; i++)
        c += rs->m[i];
    return c;
}

/* The cell index range of the part-frame box [blo, bhi], clamped to the grid; 0 when empty. */
static int cell_range(const rest_stock_t *rs, const double blo[3], const double bhi[3],
                      int ilo[3], int ihi[3])
{
    for (int a = 0; a < 3; a++) {
        const double l = (blo[a] - rs->g.lo[a]) / rs->h[a], u = (bhi[a] - rs->g.lo[a]) / rs->h[a];
        if (!(l <= u) || u < 0 || l > rs->g.n[a])
            return 0;
        ilo[a] = l < 0 ? 0 : (int)floor(l);
        ihi[a] = u >= rs->g.n[a] ? rs->g.n[a] - 1 : (int)floor(u);
    }
    return 1;
}

/* Clear the material cells whose centre `op` (the cut shrunk by the caller) holds, O < 0. */
static int clear_cells(rest_stock_t *rs, const machine_op_t *op)
{
    if (!(op->radius > 0))
        return 0;
    /* tau: a positive sliver, so that the band answers for every point with O < 0 */
    machine_reach_t *ix = machine_reach_new(op, 1e-12);
    if (!ix)
        return cnc_error_set(CNC_ENOMEM, "out of memory indexing an operation's path");
    double blo[3], bhi[3];
    int ilo[3], ihi[3];
    machine_reach_bounds(op, ix, rs->g.lo, rs->g.hi, blo, bhi);
    if (cell_range(rs, blo, bhi, ilo, ihi)) {
        const int ny = rs->g.n[1], nz = rs->g.n[2];
        for (int i = ilo[0]; i <= ihi[0]; i++)
            for (int j = ilo[1]; j <= ihi[1]; j++)
                for (int k = ilo[2]; k <= ihi[2]; k++) {
                    unsigned char *c = &rs->m[((size_t)i * ny + j) * nz + k];
                    if (!*c)
                        continue;
                    double p[3], v;
                    grid_point(&rs->g, i, j, k, p);
                    if (!machine_op_eval_band(op, ix, p, &v, NULL) || !(v < 0))
                        continue;
                    *c = 0;
                }
    }
    machine_reach_free(ix);
    return 0;
}

/* The squared distance from (x, y) to the segment a-b. */
static double seg_dist2(double x, double y, const double *a, const double *b)
{
    const double dx = b[0] - a[0], dy = b[1] - a[1], L2 = dx * dx + dy * dy;
    double u = L2 > 0 ? ((x - a[0]) * dx + (y - a[1]) * dy) / L2 : 0;
    u = u < 0 ? 0 : u > 1 ? 1 : u;
    const double ex = x - a[0] - u * dx, ey = y - a[1] - u * dy;
    return ex * ex + ey * ey;
}

/* The rest stock's height map over a polyline's box grown by `reach`: the highest material cell
 * centre over each bin (side b), in the output frame w = M p + c. A cell's material lies within
 * `margin` of its centre, a bin's points within bin_r of the bin's centre: both widen the
 * queries. H is NULL (and every answer "material at any height") when the map would have too
 * many bins: a path far beyond the stock, a foil-thin stock. */
typedef struct {
    float *H;
    int nx, ny;
    double lo[2], b, margin, bin_r, grow;
} hmap_t;

static int hmap_build(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                      const double *xy, int n, double reach, hmap_t *hm)
{
    memset(hm, 0, sizeof *hm);
    if (!(unit > 0) || !(reach >= 0))
        return cnc_error_set(CNC_EINVAL, "rest stock: bad units %g or reach %g", unit, reach);
    hm->margin = rs->margin * unit;
    hm->b = 0.5 * fmin(rs->h[0], fmin(rs->h[1], rs->h[2])) * unit;
    hm->bin_r = hm->b * 0.70710678118654752;
    hm->grow = reach + hm->margin + hm->bin_r;
    const double b = hm->b;
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int i = 0; i < n; i++)
        for (int a = 0; a < 2; a++) {
            if (!isfinite(xy[2 * i + a]))
                return cnc_error_set(CNC_EINVAL, "rest stock: path point %d is not finite", i);
            lo[a] = fmin(lo[a], xy[2 * i + a] - hm->grow);
            hi[a] = fmax(hi[a], xy[2 * i + a] + hm->grow);
        }
    const double bx = (hi[0] - lo[0]) / b, by = (hi[1] - lo[1]) / b;
    if (!(bx * by < 64.0 * 1024 * 1024))
        return 0;
    const int nx = (int)ceil(bx) + 1, ny = (int)ceil(by) + 1;
    float *H = malloc((size_t)nx * ny * sizeof *H);
    if (!H)
        return cnc_error_set(CNC_ENOMEM, "out of memory for a rest height map");
    for (size_t i = 0; i < (size_t)nx * ny; i++)
        H[i] = -INFINITY;
    const int gy = rs->g.n[1], gz = rs->g.n[2];
    for (int i = 0; i < rs->g.n[0]; i++)
        for (int j = 0; j < gy; j++) {
            const unsigned char *row = &rs->m[((size_t)i * gy + j) * gz];
            for (int k = 0; k < gz; k++) {
                if (!row[k])
                    continue;
                double p[3];
                grid_point(&rs->g, i, j, k, p);
                const double w0 = M[0] * p[0] + M[1] * p[1] + M[2] * p[2] + c[0];
                const double w1 = M[3] * p[0] + M[4] * p[1] + M[5] * p[2] + c[1];
                const double w2 = M[6] * p[0] + M[7] * p[1] + M[8] * p[2] + c[2];
                const double u = (w0 - lo[0]) / b, v = (w1 - lo[1]) / b;
                if (!(u >= 0 && v >= 0 && u < nx && v < ny))
                    continue;
                float *cell = &H[(size_t)(int)u * ny + (int)v];
                if (w2 > *cell)
                    *cell = (float)w2;
            }
        }
    hm->H = H, hm->nx = nx, hm->ny = ny, hm->lo[0] = lo[0], hm->lo[1] = lo[1];
    return 0;
}

/* The bins of the map within `r` of the segment A-B: [u0, u1] x [v0, v1], clamped. */
static void hmap_box(const hmap_t *hm, const double *A, const double *B, double r, int *u0,
                     int *u1, int *v0, int *v1)
{
    *u0 = (int)floor((fmin(A[0], B[0]) - r - hm->lo[0]) / hm->b);
    *u1 = (int)floor((fmax(A[0], B[0]) + r - hm->lo[0]) / hm->b);
    *v0 = (int)floor((fmin(A[1], B[1]) - r - hm->lo[1]) / hm->b);
    *v1 = (int)floor((fmax(A[1], B[1]) + r - hm->lo[1]) / hm->b);
    *u0 = *u0 < 0 ? 0 : *u0, *v0 = *v0 < 0 ? 0 : *v0;
    *u1 = *u1 >= hm->nx ? hm->nx - 1 : *u1, *v1 = *v1 >= hm->ny ? hm->ny - 1 : *v1;
}

int rest_stock_heights(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                       const double *xy, int n, double reach, double *hseg)
{
    const int ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++)
        hseg[s] = -INFINITY;
    if (n < 1)
        return 0;
    hmap_t hm;
    CNC_TRY(hmap_build(rs, M, c, unit, xy, n, reach, &hm));
    if (!hm.H) { /* material everywhere, at any height: every pass from the stock top */
        for (int s = 0; s < ns; s++)
            hseg[s] = INFINITY;
        return 0;
    }
    /* each segment: the bins whose centre is within reach + margin + bin_r of it */
    const double r2 = hm.grow * hm.grow;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        int u0, u1, v0, v1;
        hmap_box(&hm, A, B, hm.grow, &u0, &u1, &v0, &v1);
        double top = -INFINITY;
        for (int u = u0; u <= u1; u++)
            for (int v = v0; v <= v1; v++) {
                const float hv = hm.H[(size_t)u * hm.ny + v];
                if (!(hv > top))
                    continue;
                if (seg_dist2(hm.lo[0] + (u + 0.5) * hm.b, hm.lo[1] + (v + 0.5) * hm.b, A, B) <= r2)
                    top = hv;
            }
        hseg[s] = top > -INFINITY ? top + hm.margin : top;
    }
    free(hm.H);
    return 0;
}

int rest_stock_clearance(const rest_stock_t *rs, const double M[9], const double c[3],
                         double unit, const double *xy, int n, double reach, double z,
                         double *dmin)
{
    *dmin = INFINITY;
    if (n < 1)
        return 0;
    hmap_t hm;
    CNC_TRY(hmap_build(rs, M, c, unit, xy, n, reach, &hm));
    if (!hm.H) { /* material everywhere */
        *dmin = 0;
        return 0;
    }
    /* a bin counts when its highest cell's material may reach above z (centre + margin); its
     * material lies no nearer the path than the bin centre's distance less bin_r and margin */
    const double slack = hm.margin + hm.bin_r, r2 = hm.grow * hm.grow;
    double best2 = INFINITY;
    const int ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        int u0, u1, v0, v1;
        hmap_box(&hm, A, B, hm.grow, &u0, &u1, &v0, &v1);
        for (int u = u0; u <= u1; u++)
            for (int v = v0; v <= v1; v++) {
                const float hv = hm.H[(size_t)u * hm.ny + v];
                if (!(hv + hm.margin > z))
                    continue;
                const double d2 =
                    seg_dist2(hm.lo[0] + (u + 0.5) * hm.b, hm.lo[1] + (v + 0.5) * hm.b, A, B);
                if (d2 <= r2 && d2 < best2)
                    best2 = d2;
            }
    }
    free(hm.H);
    if (best2 < INFINITY)
        *dmin = fmax(0, sqrt(best2) - slack);
    return 0;
}

int rest_stock_carve(rest_stock_t *rs, const machine_op_t *op)
{
    /* the cut shrunk by the margin: the cells it holds whole */
    machine_op_t s = *op;
    s.radius = op->radius - rs->margin;
    s.depth = op->depth + rs->margin;
    return clear_cells(rs, &s);
}

#define ENGAGE_CORNER_DEG 30.0
#define ENGAGE_LAT 64

int rest_stock_engagement(const rest_stock_t *rs, const double M[9], const double c[3],
                          double unit, const double *xy, int n, double reach, double z,
                          double *ae)
{
    *ae = 0;
    if (n < 1)
        return 0;
    hmap_t hm;
    CNC_TRY(hmap_build(rs, M, c, unit, xy, n, reach, &hm));
    if (!hm.H) { /* material everywhere */
        *ae = 2 * reach;
        return 0;
    }
    const double slack = hm.margin + hm.bin_r, r2 = hm.grow * hm.grow;
    const int ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        const double ux = B[0] - A[0], uy = B[1] - A[1], len = hypot(ux, uy);
        double best2[2] = {INFINITY, INFINITY}; /* left, right of A -> B */
        /* Beyond the path's ends, and beyond a corner sharper than ENGAGE_CORNER_DEG, the
         * cutter meets material ahead of it: the width it engages across its motion is the
         * lateral extent that material occupies (a skin across the path: its chord across the
         * cutter, up to 2 sqrt(R^2 - d^2), not R - d), each bin widened by the slack. (Along a straight
         * run, material ahead of one piece is beside the next, which counts it.) */
        int open[2] = {s == 0, s == ns - 1}; /* at A, at B */
        const double ct = cos(ENGAGE_CORNER_DEG * M_PI / 180);
        if (n > 2 && len > 0) {
            for (int e2 = 0; e2 < 2 && !open[e2]; e2++) {
                const double *P = e2 ? &xy[2 * s + 2] : &xy[2 * s - 2];
                const double *Q = e2 ? &xy[2 * s + 4] : &xy[2 * s];
                const double wx = Q[0] - P[0], wy = Q[1] - P[1], wl = hypot(wx, wy);
                open[e2] = !(wl > 0) || (ux * wx + uy * wy) / (len * wl) < ct;
            }
        } else if (!(len > 0)) {
            open[0] = open[1] = 1;
        }
        /* the lateral positions across the cutter ([-reach, reach], ENGAGE_LAT cells) that
         * material ahead occupies */
        unsigned char occ[ENGAGE_LAT];
        memset(occ, 0, sizeof occ);
        int any_ahead = 0;
        int u0, u1, v0, v1;
        hmap_box(&hm, A, B, hm.grow, &u0, &u1, &v0, &v1);
        for (int u = u0; u <= u1; u++)
            for (int v = v0; v <= v1; v++) {
                const float hv = hm.H[(size_t)u * hm.ny + v];
                if (!(hv + hm.margin > z))
                    continue;
                const double px = hm.lo[0] + (u + 0.5) * hm.b, py = hm.lo[1] + (v + 0.5) * hm.b;
                const double d2 = seg_dist2(px, py, A, B);
                if (!(d2 <= r2))
                    continue;
                /* the side: by the signed offset from the segment's line; a bin whose material
                 * may lie on either side (within the slack of the line, or a segment of no
                 * length) counts on both */
                const double cr = len > 0 ? (ux * (py - A[1]) - uy * (px - A[0])) / len : 0;
                for (int side = 0; side < 2; side++)
                    if ((side ? cr : -cr) < slack && d2 < best2[side])
                        best2[side] = d2;
                /* ahead of an open end: the along-path position beyond A or B (less slack) */
                const double at = len > 0 ? (ux * (px - A[0]) + uy * (py - A[1])) / len : 0;
                if (((open[0] && at < slack) || (open[1] && at > len - slack)) &&
                    fmax(0, sqrt(d2) - slack) < reach) {
                    const double w = 2 * reach / ENGAGE_LAT;
                    int c0 = (int)floor((cr - slack + reach) / w);
                    int c1 = (int)floor((cr + slack + reach) / w);
                    c0 = c0 < 0 ? 0 : c0;
                    c1 = c1 >= ENGAGE_LAT ? ENGAGE_LAT - 1 : c1;
                    for (int cc = c0; cc <= c1; cc++)
                        occ[cc] = 1;
                    any_ahead = 1;
                }
            }
        double e = 0;
        for (int side = 0; side < 2; side++)
            if (best2[side] < INFINITY)
                e += reach - fmin(reach, fmax(0, sqrt(best2[side]) - slack));
        int n_occ = 0;
        for (int cc = 0; any_ahead && cc < ENGAGE_LAT; cc++)
            n_occ += occ[cc];
        const double ahead = n_occ * 2 * reach / ENGAGE_LAT;
        *ae = fmax(*ae, fmax(e, ahead));
    }
    free(hm.H);
    return 0;
}
