/* voxel.c — grids and the deterministic inside/outside test (voxel.h).
 *
 * For each axis a, every grid column parallel to a (one per cell of the other two axes) is a ray
 * through the cell centres. Triangles are rasterised onto the plane of the other two axes with
 * the top-left fill rule, so a column that passes exactly through a shared edge or vertex is
 * counted by exactly one of the triangles that share it — the parity is exact for closed meshes
 * without any random perturbation. Each column's crossings are sorted; a cell centre is inside
 * along that axis when an odd number of crossings lies below it. The three axes vote (2 of 3).
 *
 * Cost: O(triangles + columns covered) per axis plus a sort per column, parallel with OpenMP.
 */
#include "voxel/voxel.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int grid_init(grid_t *g, const double lo[3], const double hi[3], const int n[3])
{
    for (int a = 0; a < 3; a++) {
        CNC_CHECK(n[a] >= 1 && n[a] <= VOXEL_MAX_N, CNC_EINVAL,
                  "grid size %d is out of range [1, %d]", n[a], VOXEL_MAX_N);
        CNC_CHECK(isfinite(lo[a]) && isfinite(hi[a]) && hi[a] > lo[a], CNC_EINVAL,
                  "grid box is empty along axis %c", "xyz"[a]);
        g->n[a] = n[a];
        g->lo[a] = lo[a];
        g->hi[a] = hi[a];
    }
    return 0;
}

int grid_init_cube(grid_t *g, const double lo[3], const double hi[3], int n)
{
    int nn[3] = {n, n, n};
    return grid_init(g, lo, hi, nn);
}

size_t grid_count(const grid_t *g)
{
    return (size_t)g->n[0] * (size_t)g->n[1] * (size_t)g->n[2];
}

static inline double grid_coord(const grid_t *g, int a, int i)
{
    return g->lo[a] + ((double)i + 0.5) * (g->hi[a] - g->lo[a]) / g->n[a];
}

void grid_point(const grid_t *g, int i, int j, int k, double p[3])
{
    p[0] = grid_coord(g, 0, i);
    p[1] = grid_coord(g, 1, j);
    p[2] = grid_coord(g, 2, k);
}

int grid_points(const grid_t *g, double *pts)
{
    size_t idx = 0;
    for (int i = 0; i < g->n[0]; i++)
        for (int j = 0; j < g->n[1]; j++)
            for (int k = 0; k < g->n[2]; k++, idx++)
                grid_point(g, i, j, k, pts + 3 * idx);
    return 0;
}

/* ---- column rasterisation -------------------------------------------------------------------- */

/* Top-left rule for a counter-clockwise triangle: a point exactly on an edge belongs to the
 * triangle only if the edge is a "left" edge (going down) or a horizontal "top" edge (going left).
 * The neighbour across the edge traverses it the other way and gets the opposite answer. */
static inline int edge_owns(double w, double ex, double ey)
{
    if (w > 0)
        return 1;
    if (w < 0)
        return 0;
    return ey < 0 || (ey == 0 && ex < 0);
}

/* The edge function of the directed edge p0 -> p1 at (pb, pc): positive to its left. It is
 * always computed from the lexicographically smaller end point and negated for the other
 * direction, so the two triangles sharing an edge get exactly opposite values — otherwise
 * rounding could let a column through the edge hit both triangles or neither. */
static inline double edge_function(const double *p0, const double *p1, int b, int c, double pb,
                                   double pc)
{
    int flip = p0[b] > p1[b] || (p0[b] == p1[b] && p0[c] > p1[c]);
    const double *s = flip ? p1 : p0, *t = flip ? p0 : p1;
    double w = (t[b] - s[b]) * (pc - s[c]) - (t[c] - s[c]) * (pb - s[b]);
    return flip ? -w : w;
}

typedef struct {
    int a, b, c;           /* ray axis a; the column plane is (b, c) */
    const grid_t *g;
    const mesh_t *m;
} axis_ctx_t;

/* Visit the columns covered by triangle t's projection; for each, call back with the crossing
 * coordinate along the ray axis. Returns the number of crossings. `emit` may be NULL (count). */
static int raster_triangle(const axis_ctx_t *x, int t, int *count, size_t *fill, const size_t *off,
                           float *hits)
{
    const grid_t *g = x->g;
    const int *tri = x->m->t + 3 * t;
    double P[3][3];
    for (int v = 0; v < 3; v++)
        for (int d = 0; d < 3; d++)
            P[v][d] = x->m->v[3 * tri[v] + d];
    int a = x->a, b = x->b, c = x->c;
    double area = (P[1][b] - P[0][b]) * (P[2][c] - P[0][c]) - (P[2][b] - P[0][b]) * (P[1][c] - P[0][c]);
    if (area == 0 || !isfinite(area))
        return 0; /* parallel to the ray: never crossed */
    if (area < 0) { /* make it counter-clockwise in (b, c) */
        for (int d = 0; d < 3; d++) {
            double tmp = P[1][d];
            P[1][d] = P[2][d];
            P[2][d] = tmp;
        }
        area = -area;
    }
    double bmin = fmin(P[0][b], fmin(P[1][b], P[2][b])), bmax = fmax(P[0][b], fmax(P[1][b], P[2][b]));
    double cmin = fmin(P[0][c], fmin(P[1][c], P[2][c])), cmax = fmax(P[0][c], fmax(P[1][c], P[2][c]));
    double hb = (g->hi[b] - g->lo[b]) / g->n[b], hc = (g->hi[c] - g->lo[c]) / g->n[c];
    /* column index range whose centres can fall inside the bbox */
    int i0 = (int)ceil((bmin - g->lo[b]) / hb - 0.5), i1 = (int)floor((bmax - g->lo[b]) / hb - 0.5);
    int j0 = (int)ceil((cmin - g->lo[c]) / hc - 0.5), j1 = (int)floor((cmax - g->lo[c]) / hc - 0.5);
    if (i0 < 0) i0 = 0;
    if (j0 < 0) j0 = 0;
    if (i1 >= g->n[b]) i1 = g->n[b] - 1;
    if (j1 >= g->n[c]) j1 = g->n[c] - 1;
    int nh = 0;
    for (int i = i0; i <= i1; i++) {
        double pb = grid_coord(g, b, i);
        for (int j = j0; j <= j1; j++) {
            double pc = grid_coord(g, c, j);
            double w[3];
            int inside = 1;
            for (int e = 0; e < 3 && inside; e++) {
                const double *p0 = P[(e + 1) % 3], *p1 = P[(e + 2) % 3];
                double ex = p1[b] - p0[b], ey = p1[c] - p0[c];
                w[e] = edge_function(p0, p1, b, c, pb, pc);
                inside = edge_owns(w[e], ex, ey);
            }
            if (!inside)
                continue;
            size_t col = (size_t)i * g->n[c] + j;
            nh++;
            if (count) {
#pragma omp atomic
                count[col]++;
            } else {
                size_t slot;
#pragma omp atomic capture
                slot = fill[col]++;
                double s = w[0] + w[1] + w[2];
                hits[off[col] + slot] = (float)((w[0] * P[0][a] + w[1] * P[1][a] + w[2] * P[2][a]) / s);
            }
        }
    }
    return nh;
}

static int cmp_float(const void *pa, const void *pb)
{
    float a = *(const float *)pa, b = *(const float *)pb;
    return (a > b) - (a < b);
}

/* Parity along axis a; adds 1 to votes[idx] for every cell centre inside along this axis. */
static int vote_axis(const mesh_t *m, const grid_t *g, int a, uint8_t *votes)
{
    axis_ctx_t x = {a, (a + 1) % 3, (a + 2) % 3, g, m};
    if (x.b > x.c) { int t = x.b; x.b = x.c; x.c = t; }
    size_t ncol = (size_t)g->n[x.b] * g->n[x.c];
    int *count = cnc_calloc(ncol, sizeof *count);
    size_t *off = cnc_calloc(ncol + 1, sizeof *off);
    size_t *fill = cnc_calloc(ncol, sizeof *fill);
    float *hits = NULL;
    int rc = 0;
    if (!count || !off || !fill) {
        rc = CNC_ENOMEM;
        goto done;
    }
#pragma omp parallel for schedule(dynamic, 256)
    for (int t = 0; t < m->nt; t++)
        raster_triangle(&x, t, count, NULL, NULL, NULL);
    for (size_t col = 0; col < ncol; col++)
        off[col + 1] = off[col] + (size_t)count[col];
    hits = cnc_calloc(off[ncol] ? off[ncol] : 1, sizeof *hits);
    if (!hits) {
        rc = CNC_ENOMEM;
        goto done;
    }
#pragma omp parallel for schedule(dynamic, 256)
    for (int t = 0; t < m->nt; t++)
        raster_triangle(&x, t, NULL, fill, off, hits);

    int na = g->n[a];
    long long s0 = (long long)g->n[1] * g->n[2], s1 = g->n[2]; /* flat strides of axes 0, 1 */
    long long stride[3] = {s0, s1, 1};
#pragma omp parallel for schedule(dynamic, 64)
    for (long long col = 0; col < (long long)ncol; col++) {
        float *h = hits + off[col];
        int nh = count[col];
        if (nh == 0)
            continue;
        qsort(h, (size_t)nh, sizeof *h, cmp_float);
        int ib = (int)(col / g->n[x.c]), ic = (int)(col % g->n[x.c]);
        long long base = ib * stride[x.b] + ic * stride[x.c];
        int below = 0;
        for (int k = 0; k < na; k++) {
            double pa = grid_coord(g, a, k);
            while (below < nh && h[below] < pa)
                below++;
            if (below & 1)
                votes[base + k * stride[a]]++;
        }
    }
done:
    free(count);
    free(off);
    free(fill);
    free(hits);
    return rc ? cnc_error_set(rc, "out of memory while voxelising") : 0;
}

int voxel_inside(const mesh_t *m, const grid_t *g, uint8_t *inside)
{
    size_t n = grid_count(g);
    memset(inside, 0, n);
    for (int a = 0; a < 3; a++)
        CNC_TRY(vote_axis(m, g, a, inside));
#pragma omp parallel for
    for (long long i = 0; i < (long long)n; i++)
        inside[i] = inside[i] >= 2;
    return 0;
}

int voxel_inside_z(const mesh_t *m, const grid_t *g, uint8_t *inside)
{
    memset(inside, 0, grid_count(g));
    return vote_axis(m, g, 2, inside);
}

int voxel_labels(const mesh_t *m, const grid_t *g, float *labels)
{
    size_t n = grid_count(g);
    uint8_t *in = cnc_calloc(n, 1);
    if (!in)
        return CNC_ENOMEM;
    int rc = voxel_inside(m, g, in);
    for (size_t i = 0; rc == 0 && i < n; i++)
        labels[i] = in[i] ? -1.0f : 1.0f; /* paper eq. 7: -1 inside, +1 outside */
    free(in);
    return rc;
}
