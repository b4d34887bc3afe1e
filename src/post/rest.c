/* rest.c — the in-process stock of the post (rest.h): a byte per cell, 1 while any of the cell
 * may still be material. */
#include "post/rest.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* A segment of a recorded cut's path (rest.h "Swept paths"), output units. */
typedef struct {
    double ax, ay, bx, by; /* the segment */
    double r, z;           /* its cutter's radius, its tip's height */
    int group;             /* the set-up it was cut in (rest_stock_set_group) */
} cutseg_t;

/* A bucket's list of segments: an index into the segments, the next entry (-1: none). */
typedef struct {
    int seg, next;
} cutent_t;

/* A column map of one output frame (rest.h "column maps"): top[i * ny + j], an upper bound on
 * the top of the material over the whole square of bin (i, j) (side b, from lo), +INFINITY
 * where nothing has been said about it. */
typedef struct {
    double M[9], c[3];
    double lo[2], b;
    int nx, ny;
    float *top;
    /* The cuts recorded in this frame, segment by segment (rest.h "Swept paths"), in buckets of
     * side kb over the map's extent: a segment sits in every bucket its box grown by its
     * radius meets, so a query point's own bucket lists every segment that may contain it. */
    cutseg_t *seg;
    long n_seg, cap_seg;
    cutent_t *ent;
    long n_ent, cap_ent;
    int *head, kx, ky;
    double kb;
    int full; /* out of room: this cut and the frame's later ones are not recorded (the bins
               * still answer for them, which holds) */
} colmap_t;

struct rest_stock {
    grid_t g;
    double h[3];   /* cell sizes */
    double margin; /* half a cell diagonal */
    unsigned char *m;
    colmap_t cm[REST_MAX_FRAMES];
    int n_cm;
    long n_seg, n_ent; /* the swept paths' segments and bucket entries, all frames */
    int group;         /* the set-up being emitted (rest_stock_set_group) */
    int naive;         /* the height maps cell by cell, the windows bin by bin (tests) */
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
    for (int f = 0; f < rs->n_cm; f++) {
        free(rs->cm[f].top);
        free(rs->cm[f].seg);
        free(rs->cm[f].ent);
        free(rs->cm[f].head);
    }
    free(rs->m);
    free(rs);
}

double rest_stock_margin(const rest_stock_t *rs) { return rs->margin; }

void rest_stock_set_group(rest_stock_t *rs, int group) { rs->group = group; }

void rest_stock_set_naive(rest_stock_t *rs, int naive) { rs->naive = naive; }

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
    const int az = rs->naive ? -1 : machine_op_grid_axis(op);
    if (az >= 0 && cell_range(rs, blo, bhi, ilo, ihi)) {
        /* the tool along a grid axis: the lateral term once per column along it, the depth
         * term per cell (the same values as machine_op_eval_band's, cell by cell below) */
        const int ny = rs->g.n[1], nz = rs->g.n[2];
        const size_t st[3] = {(size_t)ny * nz, (size_t)nz, 1};
        const int au = az == 0 ? 1 : 0, av = az == 2 ? 1 : 2;
        for (int u = ilo[au]; u <= ihi[au]; u++)
            for (int v = ilo[av]; v <= ihi[av]; v++) {
                int c[3];
                c[au] = u, c[av] = v, c[az] = ilo[az];
                double p[3], lat;
                grid_point(&rs->g, c[0], c[1], c[2], p);
                if (!machine_op_lateral(op, ix, p, &lat) || !(lat < 0))
                    continue;
                for (int t = ilo[az]; t <= ihi[az]; t++) {
                    c[az] = t;
                    unsigned char *cell = &rs->m[c[0] * st[0] + c[1] * st[1] + c[2] * st[2]];
                    if (!*cell)
                        continue;
                    grid_point(&rs->g, c[0], c[1], c[2], p);
                    const double dep =
                        op->depth - (op->R[6] * p[0] + op->R[7] * p[1] + op->R[8] * p[2]);
                    if (dep < 1e-12 && fmax(lat, dep) < 0)
                        *cell = 0;
                }
            }
    } else if (cell_range(rs, blo, bhi, ilo, ihi)) {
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

/* The column map of the output frame (M, c), or NULL; with `make`, a new one when there is none
 * and room for it (NULL: no room, or too many bins; the grid alone answers then). The map covers
 * the stock box's outline in that frame, one bin beyond, in bins of 1/REST_COLUMN_SPLIT of the
 * grid's smallest cell. */
#define REST_COLUMN_SPLIT 3
#define REST_COLUMN_MAX_BINS (4L * 1024 * 1024)
#define REST_COLUMN_TOTAL_BINS (16L * 1024 * 1024) /* all frames' maps: 64 MiB */
static colmap_t *colmap_of(rest_stock_t *rs, const double M[9], const double c[3], double unit,
                           int make)
{
    for (int f = 0; f < rs->n_cm; f++) {
        colmap_t *cm = &rs->cm[f];
        int same = 1;
        for (int i = 0; i < 9 && same; i++)
            same = fabs(cm->M[i] - M[i]) <= 1e-9 * unit;
        for (int i = 0; i < 3 && same; i++)
            same = fabs(cm->c[i] - c[i]) <= 1e-9 * (unit + fabs(c[i]));
        if (same)
            return cm;
    }
    if (!make || rs->n_cm >= REST_MAX_FRAMES)
        return NULL;
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int k = 0; k < 8; k++) {
        const double p[3] = {k & 1 ? rs->g.hi[0] : rs->g.lo[0], k & 2 ? rs->g.hi[1] : rs->g.lo[1],
                             k & 4 ? rs->g.hi[2] : rs->g.lo[2]};
        for (int a = 0; a < 2; a++) {
            const double w = M[3 * a] * p[0] + M[3 * a + 1] * p[1] + M[3 * a + 2] * p[2] + c[a];
            lo[a] = fmin(lo[a], w), hi[a] = fmax(hi[a], w);
        }
    }
    double b = fmin(rs->h[0], fmin(rs->h[1], rs->h[2])) * unit / REST_COLUMN_SPLIT;
    if (!(b > 0) || !isfinite(lo[0] + lo[1] + hi[0] + hi[1]))
        return NULL;
    double bx = (hi[0] - lo[0]) / b + 3, by = (hi[1] - lo[1]) / b + 3;
    if (bx * by > REST_COLUMN_MAX_BINS) { /* coarser bins, still a fine map */
        const double k = sqrt(bx * by / REST_COLUMN_MAX_BINS);
        b *= k, bx = (hi[0] - lo[0]) / b + 3, by = (hi[1] - lo[1]) / b + 3;
    }
    long used = 0;
    for (int f = 0; f < rs->n_cm; f++)
        used += (long)rs->cm[f].nx * rs->cm[f].ny;
    if (used + (long)ceil(bx) * (long)ceil(by) > REST_COLUMN_TOTAL_BINS)
        return NULL; /* no room: the grid alone for this frame */
    colmap_t *cm = &rs->cm[rs->n_cm];
    cm->nx = (int)ceil(bx), cm->ny = (int)ceil(by);
    cm->top = malloc((size_t)cm->nx * cm->ny * sizeof *cm->top);
    if (!cm->top)
        return NULL; /* out of memory: the grid alone, which is still right */
    for (size_t i = 0; i < (size_t)cm->nx * cm->ny; i++)
        cm->top[i] = INFINITY;
    memcpy(cm->M, M, sizeof cm->M);
    memcpy(cm->c, c, sizeof cm->c);
    cm->b = b, cm->lo[0] = lo[0] - b, cm->lo[1] = lo[1] - b;
    rs->n_cm++;
    return cm;
}

/* The map's bin range [i0, i1] x [j0, j1] within r of the segment A-B's box (unclamped when
 * `clamp` is 0). */
static void colmap_box(const colmap_t *cm, const double *A, const double *B, double r, int clamp,
                       int *i0, int *i1, int *j0, int *j1)
{
    *i0 = (int)floor((fmin(A[0], B[0]) - r - cm->lo[0]) / cm->b);
    *i1 = (int)floor((fmax(A[0], B[0]) + r - cm->lo[0]) / cm->b);
    *j0 = (int)floor((fmin(A[1], B[1]) - r - cm->lo[1]) / cm->b);
    *j1 = (int)floor((fmax(A[1], B[1]) + r - cm->lo[1]) / cm->b);
    if (clamp) {
        *i0 = *i0 < 0 ? 0 : *i0, *j0 = *j0 < 0 ? 0 : *j0;
        *i1 = *i1 >= cm->nx ? cm->nx - 1 : *i1, *j1 = *j1 >= cm->ny ? cm->ny - 1 : *j1;
    }
}

/* Swept paths (rest.h): keep the cut's segments, each in the buckets within its radius (a
 * bucket's square within r of the segment: its centre within r plus the square's
 * half-diagonal). A cut that does not fit the budget (REST_SWEPT_MAX_SEGS segments and
 * REST_SWEPT_MAX_ENTRIES bucket entries over all frames: 56 + 64 MiB, about the column maps'
 * bins) or memory is left out, with the frame's later ones (cm->full): the bins still answer
 * for them. Segments wholly outside the map are not kept (no query reaches them). */
#define REST_SWEPT_EPS 1e-9 /* output units: the rounding of the distances */
#define REST_SWEPT_MAX_SEGS (1L * 1024 * 1024)
#define REST_SWEPT_MAX_ENTRIES (8L * 1024 * 1024)
/* A bucket's side, in bins (about 2 mm on a 100 mm stock): a few segments of a raster's lanes
 * per bucket, and few buckets per segment. */
#define REST_SWEPT_BUCKET 16

/* The buckets of cm within g of segment A-B: counted, and with `insert` given segment id. */
static long swept_buckets(colmap_t *cm, const double *A, const double *B, double g, int id,
                          int insert)
{
    /* clamped in floating point before the conversion (a far segment: no bucket) */
    const double f0 = floor((fmin(A[0], B[0]) - g - cm->lo[0]) / cm->kb);
    const double f1 = floor((fmax(A[0], B[0]) + g - cm->lo[0]) / cm->kb);
    const double f2 = floor((fmin(A[1], B[1]) - g - cm->lo[1]) / cm->kb);
    const double f3 = floor((fmax(A[1], B[1]) + g - cm->lo[1]) / cm->kb);
    const int k0 = (int)fmax(0, fmin(cm->kx, f0)), k1 = (int)fmin(cm->kx - 1, fmax(-1, f1));
    const int k2 = (int)fmax(0, fmin(cm->ky, f2)), k3 = (int)fmin(cm->ky - 1, fmax(-1, f3));
    const double reach = g + cm->kb * 0.70710678118654752;
    long count = 0;
    for (int i = k0; i <= k1; i++)
        for (int j = k2; j <= k3; j++) {
            const double cx = cm->lo[0] + (i + 0.5) * cm->kb, cy = cm->lo[1] + (j + 0.5) * cm->kb;
            if (seg_dist2(cx, cy, A, B) > reach * reach)
                continue;
            count++;
            if (insert) {
                int *h = &cm->head[(size_t)i * cm->ky + j];
                cm->ent[cm->n_ent] = (cutent_t){id, *h};
                *h = (int)cm->n_ent++;
            }
        }
    return count;
}

static void record_cut(rest_stock_t *rs, colmap_t *cm, const double *xy, int n, double r,
                       double z)
{
    if (cm->full)
        return;
    if (!cm->head) {
        cm->kb = cm->b * REST_SWEPT_BUCKET;
        cm->kx = cm->nx / REST_SWEPT_BUCKET + 1, cm->ky = cm->ny / REST_SWEPT_BUCKET + 1;
        cm->head = malloc((size_t)cm->kx * cm->ky * sizeof *cm->head);
        if (!cm->head) {
            cm->full = 1;
            return;
        }
        for (long i = 0; i < (long)cm->kx * cm->ky; i++)
            cm->head[i] = -1;
    }
    const int ns = n > 1 ? n - 1 : 1;
    const double g = r + REST_SWEPT_EPS;
    /* count first: a cut goes in whole or not at all */
    long need = 0, keep = 0;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        const long c = swept_buckets(cm, A, B, g, 0, 0);
        need += c, keep += c > 0;
    }
    if (rs->n_ent + need > REST_SWEPT_MAX_ENTRIES || rs->n_seg + keep > REST_SWEPT_MAX_SEGS) {
        cm->full = 1;
        return;
    }
    if (cm->n_seg + keep > cm->cap_seg) {
        long cap = cm->cap_seg ? 2 * cm->cap_seg : 1024;
        while (cap < cm->n_seg + keep)
            cap *= 2;
        cutseg_t *sg = realloc(cm->seg, (size_t)cap * sizeof *sg);
        if (!sg) {
            cm->full = 1;
            return;
        }
        cm->seg = sg, cm->cap_seg = cap;
    }
    if (cm->n_ent + need > cm->cap_ent) {
        long cap = cm->cap_ent ? 2 * cm->cap_ent : 4096;
        while (cap < cm->n_ent + need)
            cap *= 2;
        cutent_t *e = realloc(cm->ent, (size_t)cap * sizeof *e);
        if (!e) {
            cm->full = 1;
            return;
        }
        cm->ent = e, cm->cap_ent = cap;
    }
    const long e0 = cm->n_ent;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        if (swept_buckets(cm, A, B, g, 0, 0) == 0)
            continue;
        const int id = (int)cm->n_seg++;
        cm->seg[id] = (cutseg_t){A[0], A[1], B[0], B[1], r, z, rs->group};
        swept_buckets(cm, A, B, g, id, 1);
    }
    rs->n_seg += keep, rs->n_ent += cm->n_ent - e0;
}

/* Skins (rest.h "The swept paths' skins"): over the recorded cuts of the group whose bucket
 * holds segment A-B's midpoint, how far the disc of radius reach about A-B may stick out of
 * each one's sweep (the farthest of A and B from its segment, less its radius less reach; the
 * stadium is convex, and a disc about a point within r - reach + x of a segment lies within r
 * of it but for a ring at most x wide at its rim): the least such x among the cuts whose tip is
 * at or below zmax (*xmin), and the lowest tip among those with x <= emax (*zlow, and its x).
 * +INFINITY where there is none. */
static void swept_skin(const colmap_t *cm, const double *A, const double *B, double reach,
                       int group, double zmax, double emax, double *xmin, double *zlow,
                       double *xlow)
{
    *xmin = INFINITY, *zlow = INFINITY, *xlow = INFINITY;
    if (!cm || !cm->head)
        return;
    const double mx = 0.5 * (A[0] + B[0]), my = 0.5 * (A[1] + B[1]);
    const int i = (int)floor((mx - cm->lo[0]) / cm->kb), j = (int)floor((my - cm->lo[1]) / cm->kb);
    if (i < 0 || j < 0 || i >= cm->kx || j >= cm->ky)
        return;
    for (int e = cm->head[(size_t)i * cm->ky + j]; e >= 0; e = cm->ent[e].next) {
        const cutseg_t *g = &cm->seg[cm->ent[e].seg];
        if (g->group != group)
            continue;
        const double P[2] = {g->ax, g->ay}, Q[2] = {g->bx, g->by};
        const double d2 = fmax(seg_dist2(A[0], A[1], P, Q), seg_dist2(B[0], B[1], P, Q));
        double x = sqrt(d2) - (g->r - reach);
        x = x <= REST_SWEPT_EPS ? 0 : x;
        if (g->z <= zmax && x < *xmin)
            *xmin = x;
        if (x <= emax && g->z < *zlow)
            *zlow = g->z, *xlow = x;
    }
}

/* The lowest tip among the recorded cuts whose sweep holds the whole disc of radius reach
 * about every point of A-B (swept_skin's x <= 0): the cut left nothing above it there (rest.h
 * "Swept paths"). +INFINITY when none does. */
static double swept_top(const colmap_t *cm, const double *A, const double *B, double reach,
                        int group)
{
    double xmin, z, x;
    swept_skin(cm, A, B, reach, group, -INFINITY, 0, &xmin, &z, &x);
    return z;
}

double rest_swept_ring_ae(double R, double x)
{
    if (!(x > 0))
        return 0;
    if (!(x < R))
        return 2 * R;
    return fmin(2 * R, fmax(2 * x, 2 * sqrt(R * R - (R - x) * (R - x))));
}

int rest_stock_record_sweep(rest_stock_t *rs, const double M[9], const double c[3], double unit,
                            const double *xy, int n, double r, double z)
{
    if (!(unit > 0) || !isfinite(z) || !(r >= 0) || !isfinite(r))
        return cnc_error_set(CNC_EINVAL, "rest stock: bad swept path (unit %g, r %g, z %g)", unit,
                             r, z);
    for (int i = 0; i < 2 * n; i++)
        if (!isfinite(xy[i]))
            return cnc_error_set(CNC_EINVAL, "rest stock: path point %d is not finite", i / 2);
    colmap_t *cm = n > 0 ? colmap_of(rs, M, c, unit, 1) : NULL;
    if (cm)
        record_cut(rs, cm, xy, n, r, z);
    return 0;
}

int rest_stock_carve_columns(rest_stock_t *rs, const double M[9], const double c[3], double unit,
                             const double *xy, int n, double r, double z)
{
    if (!(unit > 0) || !isfinite(z) || !(r >= 0) || !isfinite(r))
        return cnc_error_set(CNC_EINVAL, "rest stock: bad column cut (unit %g, r %g, z %g)", unit,
                             r, z);
    for (int i = 0; i < 2 * n; i++)
        if (!isfinite(xy[i]))
            return cnc_error_set(CNC_EINVAL, "rest stock: path point %d is not finite", i / 2);
    colmap_t *cm = n > 0 ? colmap_of(rs, M, c, unit, 1) : NULL;
    if (!cm)
        return 0;
    /* a bin whose whole square lies in the cutter's sweep: its centre within r less the
     * square's half-diagonal of the path */
    const double br = cm->b * 0.70710678118654752, rin = r - br;
    if (!(rin > 0))
        return 0;
    const float zf = (float)z;
    const int ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        int i0, i1, j0, j1;
        colmap_box(cm, A, B, rin, 1, &i0, &i1, &j0, &j1);
        for (int i = i0; i <= i1; i++)
            for (int j = j0; j <= j1; j++) {
                float *t = &cm->top[(size_t)i * cm->ny + j];
                if (*t <= zf)
                    continue;
                const double px = cm->lo[0] + (i + 0.5) * cm->b, py = cm->lo[1] + (j + 0.5) * cm->b;
                if (seg_dist2(px, py, A, B) <= rin * rin)
                    *t = zf;
            }
    }
    return 0;
}

/* The rest stock's height map over a polyline's box grown by `reach`: the highest material cell
 * centre over each bin (side b), in the output frame w = M p + c. A cell's material lies within
 * `margin` of its centre, a bin's points within bin_r of the bin's centre: both widen the
 * queries. H is NULL (and every answer "material at any height") when the map would have too
 * many bins: a path far beyond the stock, a foil-thin stock. */
typedef struct {
    float *H;
    uint64_t *S; /* with slices (zlo, sh > 0): bit s, material may lie in slice s (rest.h) */
    int nx, ny;
    double lo[2], b, margin, bin_r, grow;
    double zlo, sh;
    int naive; /* the naive twins (rest_stock_set_naive) */
} hmap_t;

/* The slices [zlo + s sh, zlo + (s + 1) sh] that [z0, z1] meets (the last holds all above). */
static uint64_t slice_bits(double zlo, double sh, double z0, double z1)
{
    const double f0 = floor((z0 - zlo) / sh), f1 = floor((z1 - zlo) / sh);
    if (!(f1 >= 0) || !(f0 <= f1))
        return 0;
    const int s0 = f0 < 0 ? 0 : f0 > 63 ? 63 : (int)f0, s1 = f1 > 63 ? 63 : (int)f1;
    const uint64_t hi = s1 >= 63 ? ~(uint64_t)0 : ((uint64_t)1 << (s1 + 1)) - 1;
    return hi & ~(((uint64_t)1 << s0) - 1);
}

/* out = the max of in (and sout the union of sin, when given) over the 2k + 1 bins about each
 * bin of an nx x ny map, along v (along_u 0) or along u: bin by bin (the naive twin), or per
 * line, van Herk's running maxima
 * over blocks of 2k + 1 (a bin's window spans at most two blocks: the suffix maximum of the
 * first from its start and the prefix maximum of the second up to its end), so the cost does
 * not grow with k; the same for the union of the slices. */
static void window_max_naive(const float *in, const uint64_t *sin, float *out, uint64_t *sout,
                             int nx, int ny, int k, int along_u)
{
    const int n = along_u ? nx : ny;
    for (int u = 0; u < nx; u++)
        for (int v = 0; v < ny; v++) {
            float m = -INFINITY;
            uint64_t bits = 0;
            const int at = along_u ? u : v;
            for (int w = at - k; w <= at + k; w++)
                if (w >= 0 && w < n) {
                    const size_t i = along_u ? (size_t)w * ny + v : (size_t)u * ny + w;
                    m = fmaxf(m, in[i]);
                    if (sout)
                        bits |= sin[i];
                }
            out[(size_t)u * ny + v] = m;
            if (sout)
                sout[(size_t)u * ny + v] = bits;
        }
}

static int window_max(const float *in, const uint64_t *sin, float *out, uint64_t *sout, int nx,
                      int ny, int k, int along_u)
{
    const int n = along_u ? nx : ny, lines = along_u ? ny : nx, w = 2 * k + 1;
    /* a line padded with k empty bins each side, rounded up to whole blocks */
    const int m = ((n + 2 * k + w - 1) / w) * w;
    float *g = malloc((size_t)2 * m * sizeof *g), *h = g ? g + m : NULL;
    uint64_t *gs = sout ? malloc((size_t)2 * m * sizeof *gs) : NULL, *hs = gs ? gs + m : NULL;
    if (!g || (sout && !gs)) {
        free(g);
        free(gs);
        return CNC_ENOMEM;
    }
    for (int l = 0; l < lines; l++) {
        for (int t = 0; t < m; t++) {
            const int at = t - k;
            const int inside = at >= 0 && at < n;
            const size_t i = along_u ? (size_t)at * ny + l : (size_t)l * ny + at;
            g[t] = inside ? in[i] : -INFINITY;
            if (sout)
                gs[t] = inside ? sin[i] : 0;
        }
        /* h: the suffix maxima within each block; g: the prefix maxima */
        for (int b0 = 0; b0 < m; b0 += w) {
            h[b0 + w - 1] = g[b0 + w - 1];
            if (sout)
                hs[b0 + w - 1] = gs[b0 + w - 1];
            for (int t = b0 + w - 2; t >= b0; t--) {
                h[t] = fmaxf(g[t], h[t + 1]);
                if (sout)
                    hs[t] = gs[t] | hs[t + 1];
            }
            for (int t = b0 + 1; t < b0 + w; t++) {
                g[t] = fmaxf(g[t], g[t - 1]);
                if (sout)
                    gs[t] |= gs[t - 1];
            }
        }
        for (int at = 0; at < n; at++) {
            /* the window [at - k, at + k] of the line is [at, at + 2k] of the padded one */
            const int a = at, b = at + 2 * k;
            const size_t i = along_u ? (size_t)at * ny + l : (size_t)l * ny + at;
            out[i] = a % w == 0 ? g[b] : fmaxf(h[a], g[b]);
            if (sout)
                sout[i] = a % w == 0 ? gs[b] : hs[a] | gs[b];
        }
    }
    free(g);
    free(gs);
    return 0;
}

/* The grid's bound on the material's top over each map bin, as a map of the height map's bins:
 * D[u * ny + v] = the highest H + margin among the bins whose cells' material may reach a point
 * within `extra` of bin (u, v)'s square (its centre within margin + 2 bin_r + extra). */
static float *hmap_dilate(const hmap_t *hm, double extra, uint64_t **Sd)
{
    float *D = malloc((size_t)hm->nx * hm->ny * sizeof *D);
    float *T = malloc((size_t)hm->nx * hm->ny * sizeof *T);
    uint64_t *S = hm->S ? malloc((size_t)hm->nx * hm->ny * sizeof *S) : NULL;
    uint64_t *ST = hm->S ? malloc((size_t)hm->nx * hm->ny * sizeof *ST) : NULL;
    *Sd = NULL;
    if (!D || !T || (hm->S && (!S || !ST))) {
        free(D);
        free(T);
        free(S);
        free(ST);
        return NULL;
    }
    const int k = (int)ceil((hm->margin + 2 * hm->bin_r + extra) / hm->b);
    /* a square window, a superset of the disc: the max along v, then along u */
    if (hm->naive) {
        window_max_naive(hm->H, hm->S, T, ST, hm->nx, hm->ny, k, 0);
        window_max_naive(T, ST, D, S, hm->nx, hm->ny, k, 1);
    } else if (window_max(hm->H, hm->S, T, ST, hm->nx, hm->ny, k, 0) < 0 ||
               window_max(T, ST, D, S, hm->nx, hm->ny, k, 1) < 0) {
        free(D);
        free(T);
        free(S);
        free(ST);
        return NULL;
    }
    for (size_t i = 0; i < (size_t)hm->nx * hm->ny; i++)
        if (D[i] > -INFINITY)
            D[i] += (float)hm->margin;
    free(T);
    free(ST);
    *Sd = S;
    return D;
}


/* The height map at the column map's resolution (rest.h "Column maps"): over each of its bins
 * within reach of the polyline, the lower of the map's bound and the grid's (the coarse map
 * dilated by the margins and the bin), as a map whose bins carry no margin of their own but
 * their half-diagonal. Where the column map says nothing, the dilation makes it a little
 * coarser than the grid's own map, so the queries take the lower of the two answers, segment by
 * segment. fm->H is NULL when the fine map would be too large. */
#define REST_FINE_MAX_BINS (4L * 1024 * 1024) /* 48 MiB with the slices */
static int hmap_fine(const colmap_t *cm, const double *xy, int n, double reach, const hmap_t *hm,
                     hmap_t *fm)
{
    memset(fm, 0, sizeof *fm);
    const double br = cm->b * 0.70710678118654752, grow = reach + br;
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int i = 0; i < n; i++)
        for (int a = 0; a < 2; a++) {
            lo[a] = fmin(lo[a], xy[2 * i + a] - grow);
            hi[a] = fmax(hi[a], xy[2 * i + a] + grow);
        }
    /* the fine map's bins are the column map's own (i0, j0: its first) */
    const double fi0 = floor((lo[0] - cm->lo[0]) / cm->b), fj0 = floor((lo[1] - cm->lo[1]) / cm->b);
    const double fnx = floor((hi[0] - cm->lo[0]) / cm->b) - fi0 + 1;
    const double fny = floor((hi[1] - cm->lo[1]) / cm->b) - fj0 + 1;
    if (!(fnx * fny <= REST_FINE_MAX_BINS))
        return 0;
    const int i0 = (int)fi0, j0 = (int)fj0, nx = (int)fnx, ny = (int)fny;
    uint64_t *SD = NULL;
    float *D = hmap_dilate(hm, br, &SD);
    float *F = malloc((size_t)nx * ny * sizeof *F);
    uint64_t *FS = hm->S ? malloc((size_t)nx * ny * sizeof *FS) : NULL;
    if (!D || !F || (hm->S && (!SD || !FS))) {
        free(D);
        free(F);
        free(SD);
        free(FS);
        return cnc_error_set(CNC_ENOMEM, "out of memory for a rest height map");
    }
    for (int i = 0; i < nx; i++)
        for (int j = 0; j < ny; j++) {
            const int ci = i0 + i, cj = j0 + j;
            const double px = cm->lo[0] + (ci + 0.5) * cm->b, py = cm->lo[1] + (cj + 0.5) * cm->b;
            const int u = (int)floor((px - hm->lo[0]) / hm->b);
            const int v = (int)floor((py - hm->lo[1]) / hm->b);
            /* beyond the coarse map (no nearer the path than its growth): no material */
            const int in = !(u < 0 || v < 0 || u >= hm->nx || v >= hm->ny);
            float t = in ? D[(size_t)u * hm->ny + v] : -INFINITY;
            if (ci >= 0 && cj >= 0 && ci < cm->nx && cj < cm->ny)
                t = fminf(t, cm->top[(size_t)ci * cm->ny + cj]);
            F[(size_t)i * ny + j] = t;
            /* the slices the grid allows, none above the column's top */
            if (FS)
                FS[(size_t)i * ny + j] =
                    in && t > -INFINITY
                        ? SD[(size_t)u * hm->ny + v] & slice_bits(hm->zlo, hm->sh, -INFINITY, t)
                        : 0;
        }
    free(D);
    free(SD);
    fm->H = F, fm->S = FS, fm->zlo = hm->zlo, fm->sh = hm->sh, fm->nx = nx, fm->ny = ny;
    fm->lo[0] = cm->lo[0] + i0 * cm->b, fm->lo[1] = cm->lo[1] + j0 * cm->b;
    fm->b = cm->b, fm->margin = 0, fm->bin_r = br, fm->grow = grow;
    return 0;
}

static int hmap_build(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                      const double *xy, int n, double reach, double zlo, double sh, hmap_t *hm)
{
    memset(hm, 0, sizeof *hm);
    hm->zlo = zlo, hm->sh = sh, hm->naive = rs->naive;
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
    uint64_t *S = sh > 0 ? calloc((size_t)nx * ny, sizeof *S) : NULL;
    if (!H || (sh > 0 && !S)) {
        free(H);
        free(S);
        return cnc_error_set(CNC_ENOMEM, "out of memory for a rest height map");
    }
    for (size_t i = 0; i < (size_t)nx * ny; i++)
        H[i] = -INFINITY;
    const int gy = rs->g.n[1], gz = rs->g.n[2];
    /* along a row of cells (k) the map coordinates change linearly: only the k within the map
     * (one cell more each side for the rounding) are looked at */
    const double hz = (rs->g.hi[2] - rs->g.lo[2]) / gz;
    const double du = M[2] * hz / b, dv = M[5] * hz / b;
    /* a map axis along one grid axis only (a quarter-turn frame) bounds that axis's cells to
     * the map's window (one cell more each side) */
    int rlo[3] = {0, 0, 0}, rhi[3] = {rs->g.n[0] - 1, gy - 1, gz - 1};
    for (int r = 0; r < 2 && !rs->naive; r++) {
        int axis = -1, count = 0;
        for (int a = 0; a < 3; a++)
            if (fabs(M[3 * r + a]) > 1e-12 * unit)
                axis = a, count++;
        if (count != 1 || axis == 2)
            continue;
        const double wlo = lo[r], whi = lo[r] + (r ? ny : nx) * b;
        double p1 = (wlo - c[r]) / M[3 * r + axis], p2 = (whi - c[r]) / M[3 * r + axis];
        if (p1 > p2) {
            const double tmp = p1;
            p1 = p2, p2 = tmp;
        }
        const double ha = (rs->g.hi[axis] - rs->g.lo[axis]) / rs->g.n[axis];
        const double i1 = floor((p1 - rs->g.lo[axis]) / ha) - 1;
        const double i2 = ceil((p2 - rs->g.lo[axis]) / ha) + 1;
        /* clamped in floating point before the conversion (an empty range stays empty) */
        rlo[axis] = (int)fmin(rs->g.n[axis], fmax(rlo[axis], i1));
        rhi[axis] = (int)fmax(-1, fmin(rhi[axis], i2));
    }
    /* The tool axis along a grid axis t (w0 and w1 do not change along it): a row of cells
     * along t falls in one bin, and a run of material cells in it gives one span of heights,
     * whose slices are those of its cells (their margins, half a diagonal, overlap) */
    int ta = -1;
    for (int a = 0; a < 3 && ta < 0 && !rs->naive; a++)
        if (fabs(M[a]) <= 1e-12 * unit && fabs(M[3 + a]) <= 1e-12 * unit)
            ta = a;
    if (ta >= 0) {
        const int a1 = ta == 0 ? 1 : 0, a2 = ta == 2 ? 1 : 2, nt = rs->g.n[ta];
        const size_t stride[3] = {(size_t)gy * gz, (size_t)gz, 1};
        const double ht = (rs->g.hi[ta] - rs->g.lo[ta]) / nt;
        for (int r1 = rlo[a1]; r1 <= rhi[a1]; r1++)
            for (int r2 = rlo[a2]; r2 <= rhi[a2]; r2++) {
                int ix[3];
                ix[a1] = r1, ix[a2] = r2, ix[ta] = 0;
                double p[3];
                grid_point(&rs->g, ix[0], ix[1], ix[2], p);
                const double w0 = M[0] * p[0] + M[1] * p[1] + M[2] * p[2] + c[0];
                const double w1 = M[3] * p[0] + M[4] * p[1] + M[5] * p[2] + c[1];
                const double u = (w0 - lo[0]) / b, v = (w1 - lo[1]) / b;
                if (!(u >= 0 && v >= 0 && u < nx && v < ny))
                    continue;
                const size_t bi = (size_t)(int)u * ny + (int)v;
                const unsigned char *row =
                    &rs->m[ix[0] * stride[0] + ix[1] * stride[1] + ix[2] * stride[2]];
                const size_t st = stride[ta];
                const double w2b = M[6] * p[0] + M[7] * p[1] + M[8] * p[2] + c[2] -
                                   M[6 + ta] * p[ta];
                for (int q = 0; q < nt; q++) {
                    if (!row[q * st])
                        continue;
                    const int q0 = q;
                    while (q + 1 < nt && row[(q + 1) * st])
                        q++;
                    const double za = w2b + M[6 + ta] * (rs->g.lo[ta] + (q0 + 0.5) * ht);
                    const double zb = w2b + M[6 + ta] * (rs->g.lo[ta] + (q + 0.5) * ht);
                    const double z0 = fmin(za, zb), z1 = fmax(za, zb);
                    if (z1 > H[bi])
                        H[bi] = (float)z1;
                    if (S)
                        S[bi] |= slice_bits(zlo, sh, z0 - hm->margin, z1 + hm->margin);
                }
            }
        hm->H = H, hm->S = S, hm->nx = nx, hm->ny = ny, hm->lo[0] = lo[0], hm->lo[1] = lo[1];
        return 0;
    }
    for (int i = rlo[0]; i <= rhi[0]; i++)
        for (int j = rlo[1]; j <= rhi[1]; j++) {
            const unsigned char *row = &rs->m[((size_t)i * gy + j) * gz];
            double p0[3];
            grid_point(&rs->g, i, j, 0, p0);
            const double u0 = (M[0] * p0[0] + M[1] * p0[1] + M[2] * p0[2] + c[0] - lo[0]) / b;
            const double v0 = (M[3] * p0[0] + M[4] * p0[1] + M[5] * p0[2] + c[1] - lo[1]) / b;
            double klo = 0, khi = gz - 1;
            const double a0[2] = {u0, v0}, da[2] = {du, dv}, lim[2] = {nx, ny};
            for (int q = 0; q < 2 && !rs->naive; q++) {
                if (fabs(da[q]) < 1e-12) {
                    if (a0[q] < -1 || a0[q] > lim[q] + 1)
                        klo = 1, khi = 0;
                    continue;
                }
                double k1 = (-1 - a0[q]) / da[q], k2 = (lim[q] + 1 - a0[q]) / da[q];
                if (k1 > k2) {
                    const double tmp = k1;
                    k1 = k2, k2 = tmp;
                }
                klo = fmax(klo, floor(k1) - 1), khi = fmin(khi, ceil(k2) + 1);
            }
            if (!(klo <= khi)) /* none (klo may be far beyond the row: no conversion) */
                continue;
            for (int k = (int)klo; k <= (int)khi; k++) {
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
                const size_t bi = (size_t)(int)u * ny + (int)v;
                if (w2 > H[bi])
                    H[bi] = (float)w2;
                /* the cell's material lies within the margin of its centre */
                if (S)
                    S[bi] |= slice_bits(zlo, sh, w2 - hm->margin, w2 + hm->margin);
            }
        }
    hm->H = H, hm->S = S, hm->nx = nx, hm->ny = ny, hm->lo[0] = lo[0], hm->lo[1] = lo[1];
    return 0;
}

/* The grid's height map and, where the frame has a column map, the fine one (fm->H NULL when
 * there is none). Both freed by maps_free. */
static int maps_build(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                      const double *xy, int n, double reach, double zlo, double sh, hmap_t *hm,
                      hmap_t *fm)
{
    memset(fm, 0, sizeof *fm);
    CNC_TRY(hmap_build(rs, M, c, unit, xy, n, reach, zlo, sh, hm));
    colmap_t *cm = hm->H ? colmap_of((rest_stock_t *)rs, M, c, unit, 0) : NULL;
    int rc = cm ? hmap_fine(cm, xy, n, reach, hm, fm) : 0;
    if (rc < 0) {
        free(hm->H);
        free(hm->S);
        hm->H = NULL, hm->S = NULL;
    }
    return rc;
}

static void maps_free(hmap_t *hm, hmap_t *fm)
{
    free(hm->H);
    free(hm->S);
    free(fm->H);
    free(fm->S);
    hm->H = fm->H = NULL;
    hm->S = fm->S = NULL;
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

/* Per segment, the highest material over the map's bins within reach (hm->grow) of it. */
static void hm_heights(const hmap_t *hm, const double *xy, int n, double *hseg, uint64_t *mseg)
{
    const int ns = n > 1 ? n - 1 : 1;
    /* each segment: the bins whose centre is within reach + margin + bin_r of it */
    const double r2 = hm->grow * hm->grow;
    for (int s = 0; s < ns; s++) {
        const double *A = &xy[2 * s], *B = n > 1 ? &xy[2 * s + 2] : &xy[2 * s];
        int u0, u1, v0, v1;
        hmap_box(hm, A, B, hm->grow, &u0, &u1, &v0, &v1);
        double top = -INFINITY;
        uint64_t mask = 0;
        for (int u = u0; u <= u1; u++)
            for (int v = v0; v <= v1; v++) {
                const size_t bi = (size_t)u * hm->ny + v;
                const float hv = hm->H[bi];
                if (!(hv > top) && !(mseg && hv > -INFINITY && (hm->S[bi] & ~mask)))
                    continue;
                if (seg_dist2(hm->lo[0] + (u + 0.5) * hm->b, hm->lo[1] + (v + 0.5) * hm->b, A,
                              B) <= r2) {
                    top = fmax(top, hv);
                    if (mseg)
                        mask |= hm->S[bi];
                }
            }
        hseg[s] = top > -INFINITY ? top + hm->margin : top;
        if (mseg)
            mseg[s] = mask;
    }
}

struct rest_view {
    hmap_t hm, fm; /* hm.H NULL: material everywhere, at any height */
    const colmap_t *cm; /* the frame's column map and swept paths, or NULL */
    const rest_stock_t *rs;
    double M[9], c[3], unit;
    double zmin, ztop; /* the stock box's lowest and highest w_z in this frame */
    int group;         /* the set-up whose swept paths it trusts (rest_stock_set_group) */
    double *xy;    /* the polyline (a copy) */
    int n;
    double reach, sweep_reach;
};

int rest_view_new(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                  const double *xy, int n, double reach, double sweep_reach, double zlo,
                  double zhi, rest_view_t **out)
{
    *out = NULL;
    rest_view_t *v = cnc_calloc(1, sizeof *v);
    if (!v)
        return CNC_ENOMEM;
    v->n = n > 0 ? n : 0, v->reach = reach;
    v->sweep_reach = sweep_reach >= 0 && sweep_reach <= reach ? sweep_reach : reach;
    if (n > 0) {
        v->xy = malloc((size_t)2 * n * sizeof *v->xy);
        if (!v->xy) {
            free(v);
            return cnc_error_set(CNC_ENOMEM, "out of memory for a rest view");
        }
        memcpy(v->xy, xy, (size_t)2 * n * sizeof *v->xy);
        const double sh = isfinite(zlo) && isfinite(zhi) && zhi > zlo ? (zhi - zlo) / 64 : 0;
        const int rc = maps_build(rs, M, c, unit, v->xy, n, reach, zlo, sh, &v->hm, &v->fm);
        v->cm = colmap_of((rest_stock_t *)rs, M, c, unit, 0);
        v->rs = rs, v->unit = unit, v->group = rs->group;
        memcpy(v->M, M, sizeof v->M);
        memcpy(v->c, c, sizeof v->c);
        v->zmin = INFINITY, v->ztop = -INFINITY;
        for (int k = 0; k < 8; k++) {
            const double p[3] = {k & 1 ? rs->g.hi[0] : rs->g.lo[0],
                                 k & 2 ? rs->g.hi[1] : rs->g.lo[1],
                                 k & 4 ? rs->g.hi[2] : rs->g.lo[2]};
            const double w = M[6] * p[0] + M[7] * p[1] + M[8] * p[2] + c[2];
            v->zmin = fmin(v->zmin, w), v->ztop = fmax(v->ztop, w);
        }
        if (rc < 0) {
            free(v->xy);
            free(v);
            return rc;
        }
    }
    *out = v;
    return 0;
}

void rest_view_free(rest_view_t *v)
{
    if (!v)
        return;
    maps_free(&v->hm, &v->fm);
    free(v->xy);
    free(v);
}

/* Swept paths of the other set-up orientations (rest.h "Swept paths"): a recorded cut in
 * frame i cleared every point within r of its segment across i's tool axis and above its tip
 * along it. The material within reach of view segment A-B above the view's height z lies in a
 * box (the segment's stadium grown to a rectangle, from z up to zhi, the bound already known,
 * or the stock's top in the view's frame if lower); when the box's 8 corners lie within such a
 * cut (which is convex), so does the box.
 * The lowest z at which one recorded cut holds the box (bisected: a higher box is a smaller
 * one), or zhi when none holds it at zhi. */
#define REST_CROSS_BISECT 24
static int box_in_cut(const cutseg_t *g, const double lo4[4][3], const double hi4[4][3],
                      const double d[3], double z)
{
    const double P[2] = {g->ax, g->ay}, Q[2] = {g->bx, g->by};
    const double r2 = (g->r + REST_SWEPT_EPS) * (g->r + REST_SWEPT_EPS);
    for (int k = 0; k < 8; k++) {
        const double *b = k < 4 ? lo4[k] : hi4[k - 4];
        const double t = k < 4 ? z : 0;
        const double x = b[0] + t * d[0], y = b[1] + t * d[1], w = b[2] + t * d[2];
        if (w < g->z - REST_SWEPT_EPS || seg_dist2(x, y, P, Q) > r2)
            return 0;
    }
    return 1;
}

static double cross_top(const rest_view_t *v, const double *A, const double *B, double zhi)
{
    const rest_stock_t *rs = v->rs;
    if (!rs || !(zhi > v->zmin) || !(zhi < INFINITY))
        return zhi;
    const double R = v->sweep_reach;
    double ux = B[0] - A[0], uy = B[1] - A[1];
    const double L = hypot(ux, uy);
    if (L > 1e-12)
        ux /= L, uy /= L;
    else
        ux = 1, uy = 0;
    const double nx = -uy, ny = ux;
    /* the rectangle's corners in the view's frame (xy), then in the part frame at w_z = 0
     * (base) and along the view's tool axis (e, per unit of w_z): p = M^-1 (w - c) */
    const double u2 = v->unit * v->unit;
    double base[4][3], e[3];
    for (int k = 0; k < 4; k++) {
        const double *E = k < 2 ? A : B;
        const double sgu = k < 2 ? -1 : 1, sgn = k & 1 ? 1 : -1;
        const double w[3] = {E[0] + R * (sgu * ux + sgn * nx) - v->c[0],
                             E[1] + R * (sgu * uy + sgn * ny) - v->c[1], -v->c[2]};
        for (int a = 0; a < 3; a++)
            base[k][a] = (v->M[a] * w[0] + v->M[3 + a] * w[1] + v->M[6 + a] * w[2]) / u2;
    }
    for (int a = 0; a < 3; a++)
        e[a] = v->M[6 + a] / u2;
    double best = zhi;
    for (int f = 0; f < rs->n_cm; f++) {
        const colmap_t *cm = &rs->cm[f];
        if (cm == v->cm || !cm->head)
            continue;
        /* in frame i: the corners at w_z = 0 and ztop, and the axis */
        double lo4[4][3], hi4[4][3], d[3];
        for (int a = 0; a < 3; a++)
            d[a] = cm->M[3 * a] * e[0] + cm->M[3 * a + 1] * e[1] + cm->M[3 * a + 2] * e[2];
        double cx = 0, cy = 0;
        for (int k = 0; k < 4; k++) {
            for (int a = 0; a < 3; a++)
                lo4[k][a] = cm->M[3 * a] * base[k][0] + cm->M[3 * a + 1] * base[k][1] +
                            cm->M[3 * a + 2] * base[k][2] + cm->c[a];
            for (int a = 0; a < 3; a++) /* no material lies above zhi either */
                hi4[k][a] = lo4[k][a] + fmin(v->ztop, zhi) * d[a];
            cx += lo4[k][0] + zhi * d[0] + hi4[k][0], cy += lo4[k][1] + zhi * d[1] + hi4[k][1];
        }
        cx /= 8, cy /= 8;
        /* a cut that holds the box at zhi holds its centre: that bucket lists it */
        const int i = (int)floor((cx - cm->lo[0]) / cm->kb);
        const int j = (int)floor((cy - cm->lo[1]) / cm->kb);
        if (i < 0 || j < 0 || i >= cm->kx || j >= cm->ky)
            continue;
        for (int q = cm->head[(size_t)i * cm->ky + j]; q >= 0; q = cm->ent[q].next) {
            const cutseg_t *g = &cm->seg[cm->ent[q].seg];
            if (g->group != v->group || !box_in_cut(g, lo4, hi4, d, best))
                continue;
            double a = v->zmin, b = best; /* b holds */
            if (box_in_cut(g, lo4, hi4, d, a))
                b = a;
            else
                for (int it = 0; it < REST_CROSS_BISECT && b - a > 1e-6 * (1 + fabs(b)); it++) {
                    const double m = 0.5 * (a + b);
                    if (box_in_cut(g, lo4, hi4, d, m))
                        b = m;
                    else
                        a = m;
                }
            best = b;
        }
    }
    return best;
}

int rest_view_heights(const rest_view_t *v, double *hseg, uint64_t *mseg)
{
    const int n = v->n, ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++) {
        hseg[s] = -INFINITY;
        if (mseg)
            mseg[s] = 0;
    }
    if (n < 1)
        return 0;
    const hmap_t *hm = &v->hm, *fm = &v->fm;
    const int sliced = hm->sh > 0 && mseg;
    if (!hm->H) { /* material everywhere, at any height: every pass from the stock top */
        for (int s = 0; s < ns; s++) {
            hseg[s] = INFINITY;
            if (mseg)
                mseg[s] = ~(uint64_t)0;
        }
        return 0;
    }
    hm_heights(hm, v->xy, n, hseg, sliced ? mseg : NULL);
    if (mseg && !sliced) /* no slices asked for, or a range of no height: every slice */
        for (int s = 0; s < ns; s++)
            mseg[s] = ~(uint64_t)0;
    if (fm->H) {
        double *f = malloc((size_t)ns * sizeof *f);
        uint64_t *fmk = sliced ? malloc((size_t)ns * sizeof *fmk) : NULL;
        if (!f || (sliced && !fmk)) {
            free(f);
            free(fmk);
            return cnc_error_set(CNC_ENOMEM, "out of memory for rest heights");
        }
        hm_heights(fm, v->xy, n, f, fmk);
        /* both maps' bounds hold: the lower height, the slices both allow */
        for (int s = 0; s < ns; s++) {
            hseg[s] = fmin(hseg[s], f[s]);
            if (fmk)
                mseg[s] &= fmk[s];
        }
        free(f);
        free(fmk);
    }
    /* a segment inside the sweep of an earlier cut in this frame: nothing above that cut's tip
     * (the bins cannot say so along the sweep's edge, where the cut left its wall) */
    for (int s = 0; s < ns; s++) {
        const double *A = &v->xy[2 * s], *B = n > 1 ? &v->xy[2 * s + 2] : &v->xy[2 * s];
        double z = swept_top(v->cm, A, B, v->sweep_reach, v->group);
        z = cross_top(v, A, B, fmin(z, hseg[s]));
        if (z < hseg[s]) {
            hseg[s] = z;
            if (sliced)
                mseg[s] &= slice_bits(hm->zlo, hm->sh, -INFINITY, z);
        }
    }
    return 0;
}

int rest_stock_heights_sliced(const rest_stock_t *rs, const double M[9], const double c[3],
                              double unit, const double *xy, int n, double reach, double zlo,
                              double zhi, double *hseg, uint64_t *mseg)
{
    rest_view_t *v;
    /* without a mask asked for, no slices to build */
    CNC_TRY(rest_view_new(rs, M, c, unit, xy, n, reach, reach, mseg ? zlo : NAN, mseg ? zhi : NAN,
                          &v));
    const int rc = rest_view_heights(v, hseg, mseg);
    rest_view_free(v);
    return rc;
}

int rest_stock_heights(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                       const double *xy, int n, double reach, double *hseg)
{
    return rest_stock_heights_sliced(rs, M, c, unit, xy, n, reach, NAN, NAN, hseg, NULL);
}

uint64_t rest_stock_slices(double zlo, double zhi, double z0, double z1)
{
    const double sh = isfinite(zlo) && isfinite(zhi) && zhi > zlo ? (zhi - zlo) / 64 : 0;
    return sh > 0 ? slice_bits(zlo, sh, z0, z1) : ~(uint64_t)0;
}

int rest_stock_clearance(const rest_stock_t *rs, const double M[9], const double c[3],
                         double unit, const double *xy, int n, double reach, double z,
                         double *dmin)
{
    *dmin = INFINITY;
    if (n < 1)
        return 0;
    hmap_t hm;
    CNC_TRY(hmap_build(rs, M, c, unit, xy, n, reach, 0, 0, &hm));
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

/* Per segment, the engagement bound of rest_stock_engagement over one map. */
static void hm_engage(const hmap_t *hm_, const double *xy, int n, double reach, double z,
                      double *eseg)
{
    const hmap_t hm = *hm_;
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
        eseg[s] = fmax(e, ahead);
    }
}

int rest_view_engagement(const rest_view_t *v, double z, double *eseg)
{
    const int n = v->n, ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++)
        eseg[s] = 0;
    if (n < 1)
        return 0;
    if (!v->hm.H) { /* material everywhere */
        for (int s = 0; s < ns; s++)
            eseg[s] = 2 * v->reach;
        return 0;
    }
    hm_engage(&v->hm, v->xy, n, v->reach, z, eseg);
    if (v->fm.H) {
        double *e = malloc((size_t)ns * sizeof *e);
        if (!e)
            return cnc_error_set(CNC_ENOMEM, "out of memory for a rest engagement");
        hm_engage(&v->fm, v->xy, n, v->reach, z, e);
        /* both maps' bounds hold: the lower of them, segment by segment */
        for (int s = 0; s < ns; s++)
            eseg[s] = fmin(eseg[s], e[s]);
        free(e);
    }
    /* Above the tip of a recorded cut (this frame, this set-up) whose sweep the cutter's disc
     * leaves by a ring at most x wide, the material within its reach lies in that ring
     * (rest.h "The swept paths' skins") */
    for (int s = 0; s < ns && v->cm; s++) {
        const double *A = &v->xy[2 * s], *B = n > 1 ? &v->xy[2 * s + 2] : &v->xy[2 * s];
        double x, zl, xl;
        swept_skin(v->cm, A, B, v->sweep_reach, v->group, z, -INFINITY, &x, &zl, &xl);
        if (x < INFINITY)
            eseg[s] = fmin(eseg[s], rest_swept_ring_ae(v->sweep_reach, x));
    }
    return 0;
}

int rest_view_swept(const rest_view_t *v, double emax, double *zseg, double *xseg)
{
    const int n = v->n, ns = n > 1 ? n - 1 : 1;
    for (int s = 0; s < ns; s++) {
        zseg[s] = INFINITY, xseg[s] = INFINITY;
        if (n < 1)
            continue;
        const double *A = &v->xy[2 * s], *B = n > 1 ? &v->xy[2 * s + 2] : &v->xy[2 * s];
        double xm;
        swept_skin(v->cm, A, B, v->sweep_reach, v->group, -INFINITY, emax, &xm, &zseg[s],
                   &xseg[s]);
    }
    return 0;
}

int rest_stock_engagement_seg(const rest_stock_t *rs, const double M[9], const double c[3],
                              double unit, const double *xy, int n, double reach, double z,
                              double *eseg)
{
    rest_view_t *v;
    CNC_TRY(rest_view_new(rs, M, c, unit, xy, n, reach, reach, NAN, NAN, &v));
    const int rc = rest_view_engagement(v, z, eseg);
    rest_view_free(v);
    return rc;
}

int rest_stock_engagement(const rest_stock_t *rs, const double M[9], const double c[3],
                          double unit, const double *xy, int n, double reach, double z,
                          double *ae)
{
    *ae = 0;
    const int ns = n > 1 ? n - 1 : 1;
    double *e = malloc((size_t)ns * sizeof *e);
    if (!e)
        return cnc_error_set(CNC_ENOMEM, "out of memory for a rest engagement");
    int rc = rest_stock_engagement_seg(rs, M, c, unit, xy, n, reach, z, e);
    for (int s = 0; rc == 0 && n > 0 && s < ns; s++)
        *ae = fmax(*ae, e[s]);
    free(e);
    return rc;
}
