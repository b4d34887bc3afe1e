/* finish.c — wall-finishing passes from the part's exact shadows (finish.h). */
#include "plan/finish.h"
#include "clip.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/voxel.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define NEG (-1e30f)
#define Z_EPS 1e-7 /* a face at the level is the floor, not a wall above it */

void finish_opts_default(finish_opts_t *o, const plan_t *p, int rough_cells)
{
    double sc = p->norm.scale;
    double side = 2 * fmax(p->stock_half[0], fmax(p->stock_half[1], p->stock_half[2]));
    memset(o, 0, sizeof *o);
    o->cells = 192;
    o->tol = FINISH_TOL_MM * sc;
    o->arc_tol = FINISH_ARC_TOL_MM * sc;
    /* the roughing keeps 1.5 of its cells from the walls (rough.h); a sliver is that, and two
     * cells of the in-process grid for where a grid cell's centre falls */
    o->band = 1.5 * side / (rough_cells > 0 ? rough_cells : 256) + 2 * side / o->cells;
    o->max_ops = 400;
}

/* ---- one direction's frame ------------------------------------------------------------- */

typedef struct {
    double th[2], R[9];
    int setup;
    int pa[3], sg[3];       /* machine axis m is part axis pa[m] with sign sg[m] */
    int nx, ny, nz;
    double hx, hy, hz, Hx, Hy, Hz;
    double *tq;             /* the triangles in the machine frame (nt, 9) */
    int nt;
} fdir_t;

typedef struct {
    int n[3];
    double h[3], half[3];
    uint8_t *occ;           /* in-process stock: 1 = material (the part included) */
} vol_t;

/* Axis-permutation rotations only (the six directions); 0 if R is not one. */
static int perm_of(const double R[9], int pa[3], int sg[3])
{
    for (int m = 0; m < 3; m++) {
        int found = 0;
        for (int a = 0; a < 3; a++) {
            double v = R[3 * m + a];
            if (fabs(fabs(v) - 1) < 1e-9) {
                pa[m] = a;
                sg[m] = v > 0 ? 1 : -1;
                found++;
            } else if (fabs(v) > 1e-9) {
                return 0;
            }
        }
        if (found != 1)
            return 0;
    }
    return 1;
}

static int fdir_init(fdir_t *d, const mesh_t *m, double tx, double ty, const vol_t *v)
{
    memset(d, 0, sizeof *d);
    d->th[0] = tx;
    d->th[1] = ty;
    machine_rotation(tx, ty, d->R);
    if (v) {
        if (!perm_of(d->R, d->pa, d->sg))
            return cnc_error_set(CNC_EINVAL, "finish: direction (%g, %g) is not an axis", tx, ty);
        d->nx = v->n[d->pa[0]];
        d->ny = v->n[d->pa[1]];
        d->nz = v->n[d->pa[2]];
        d->hx = v->h[d->pa[0]];
        d->hy = v->h[d->pa[1]];
        d->hz = v->h[d->pa[2]];
        d->Hx = v->half[d->pa[0]];
        d->Hy = v->half[d->pa[1]];
        d->Hz = v->half[d->pa[2]];
    }
    d->setup = d->R[8] < -0.5; /* the tool from the part's bottom: the part flipped (rough.h) */
    d->nt = m->nt;
    d->tq = cnc_calloc((size_t)m->nt * 9 + 1, sizeof *d->tq);
    if (!d->tq)
        return CNC_ENOMEM;
    for (int t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            const double *p = m->v + 3 * (size_t)m->t[3 * t + k];
            for (int a = 0; a < 3; a++)
                d->tq[9 * (size_t)t + 3 * k + a] =
                    d->R[3 * a] * p[0] + d->R[3 * a + 1] * p[1] + d->R[3 * a + 2] * p[2];
        }
    return 0;
}

/* Clip the polygon (n points, 3D) to z >= z0 (keep_above) or z <= z0: Sutherland-Hodgman. */
static int clip_z(const double *in, int n, double z0, int keep_above, double *out)
{
    int k = 0;
    for (int i = 0; i < n; i++) {
        const double *a = in + 3 * i, *b = in + 3 * ((i + 1) % n);
        int ina = keep_above ? a[2] >= z0 : a[2] <= z0;
        int inb = keep_above ? b[2] >= z0 : b[2] <= z0;
        if (ina) {
            memcpy(out + 3 * k, a, 3 * sizeof *a);
            k++;
        }
        if (ina != inb) {
            double u = (z0 - a[2]) / (b[2] - a[2]);
            for (int c = 0; c < 3; c++)
                out[3 * k + c] = a[c] + u * (b[c] - a[c]);
            out[3 * k + 2] = z0;
            k++;
        }
    }
    return k;
}

/* Triangle t clipped to the slab z0 <= z <= z1: at most 5 points (3D). */
static int tri_slab(const fdir_t *d, int t, double z0, double z1, double *poly)
{
    double a[15], b[15];
    memcpy(a, d->tq + 9 * (size_t)t, 9 * sizeof *a);
    int n = clip_z(a, 3, z0, 1, b);
    if (n < 3)
        return 0;
    if (z1 < INFINITY)
        n = clip_z(b, n, z1, 0, a);
    else
        memcpy(a, b, (size_t)n * 3 * sizeof *a);
    if (n < 3)
        return 0;
    memcpy(poly, a, (size_t)n * 3 * sizeof *a);
    return n;
}

/* shadow := shadow ∪ the projection of the part between z0 and z1 (z1 = INFINITY: above z0).
 * The projection of the solid above z0 is that of its faces above z0 (a vertical ray from any
 * point of the solid leaves it through one), so the union of the clipped faces is exact. */
static int shadow_add(const fdir_t *d, double z0, double z1, clip_paths_t *shadow)
{
    clip_paths_t b = {0};
    int cap = 0, rc = 0;
    size_t npt = 0, cappt = 0;
    for (int t = 0; t < d->nt; t++) {
        const double *q = d->tq + 9 * (size_t)t;
        double zmax = fmax(q[2], fmax(q[5], q[8])), zmin = fmin(q[2], fmin(q[5], q[8]));
        if (zmax <= z0 || zmin >= z1)
            continue;
        double poly[15];
        int n = tri_slab(d, t, z0, z1, poly);
        double area = 0;
        for (int i = 0; i < n; i++) {
            const double *p0 = poly + 3 * i, *p1 = poly + 3 * ((i + 1) % n);
            area += p0[0] * p1[1] - p1[0] * p0[1];
        }
        if (n < 3 || fabs(area) < 1e-16)
            continue; /* seen edge-on: a wall, whose outline the faces beside it give */
        if (b.n == cap) {
            cap = cap ? 2 * cap : 1024;
            int *l = realloc(b.len, (size_t)cap * sizeof *l);
            if (!l) {
                rc = CNC_ENOMEM;
                goto done;
            }
            b.len = l;
        }
        if (npt + (size_t)n > cappt) {
            cappt = cappt ? 2 * cappt : 4096;
            double *x = realloc(b.xy, cappt * 2 * sizeof *x);
            if (!x) {
                rc = CNC_ENOMEM;
                goto done;
            }
            b.xy = x;
        }
        for (int i = 0; i < n; i++) {
            b.xy[2 * (npt + i)] = poly[3 * i];
            b.xy[2 * (npt + i) + 1] = poly[3 * i + 1];
        }
        npt += (size_t)n;
        b.len[b.n++] = n;
    }
    if (b.n) {
        clip_paths_t u;
        if ((rc = clip_union(shadow, &b, &u)) < 0)
            goto done;
        clip_paths_free(shadow);
        *shadow = u;
    }
done:
    clip_paths_free(&b);
    return rc;
}

/* Every ring reversed: Clipper's outer rings run counter-clockwise around the grown shadow;
 * climb milling with a clockwise (M3) spindle keeps the part on the tool's right, i.e. the
 * grown region is run clockwise (and its holes, the pockets, counter-clockwise). */
static void reverse_rings(clip_paths_t *c)
{
    size_t k = 0;
    for (int i = 0; i < c->n; i++) {
        double *p = c->xy + 2 * k;
        for (int a = 0, b = c->len[i] - 1; a < b; a++, b--)
            for (int j = 0; j < 2; j++) {
                double t = p[2 * a + j];
                p[2 * a + j] = p[2 * b + j];
                p[2 * b + j] = t;
            }
        k += (size_t)c->len[i];
    }
}

/* ---- the public contour and its naive twin ------------------------------------------------ */

void finish_rings_free(finish_rings_t *r)
{
    if (!r)
        return;
    free(r->len);
    free(r->xy);
    memset(r, 0, sizeof *r);
}

int finish_contours(const mesh_t *part_unit, double tx, double ty, double z, double offset,
                    double arc_tol, finish_rings_t *out)
{
    memset(out, 0, sizeof *out);
    fdir_t d;
    clip_paths_t s = {0}, c = {0};
    int rc = fdir_init(&d, part_unit, tx, ty, NULL);
    if (rc == 0)
        rc = shadow_add(&d, z + Z_EPS, INFINITY, &s);
    if (rc == 0 && s.n)
        rc = clip_offset(&s, offset + arc_tol, arc_tol, &c);
    if (rc == 0) {
        reverse_rings(&c);
        out->n = c.n;
        out->len = c.len;
        out->xy = c.xy;
        c.len = NULL;
        c.xy = NULL;
    }
    clip_paths_free(&s);
    clip_paths_free(&c);
    free(d.tq);
    return rc;
}

static double seg_dist2(double px, double py, const double *a, const double *b)
{
    double dx = b[0] - a[0], dy = b[1] - a[1], l2 = dx * dx + dy * dy;
    double u = l2 > 0 ? ((px - a[0]) * dx + (py - a[1]) * dy) / l2 : 0;
    u = u < 0 ? 0 : (u > 1 ? 1 : u);
    double ex = a[0] + u * dx - px, ey = a[1] + u * dy - py;
    return ex * ex + ey * ey;
}

double finish_shadow_distance_naive(const mesh_t *part_unit, double tx, double ty, double z,
                                    double x, double y)
{
    double R[9], best = INFINITY;
    machine_rotation(tx, ty, R);
    for (int t = 0; t < part_unit->nt; t++) {
        double q[9], a[15], poly[15];
        for (int k = 0; k < 3; k++) {
            const double *p = part_unit->v + 3 * (size_t)part_unit->t[3 * t + k];
            for (int c = 0; c < 3; c++)
                q[3 * k + c] = R[3 * c] * p[0] + R[3 * c + 1] * p[1] + R[3 * c + 2] * p[2];
        }
        memcpy(a, q, sizeof q);
        int n = clip_z(a, 3, z + Z_EPS, 1, poly);
        if (n < 2)
            continue;
        /* inside the projected polygon (convex: the same side of every edge); one seen
         * edge-on is a segment, only its distance counts */
        int pos = 0, neg = 0;
        double area = 0;
        for (int i = 0; i < n; i++) {
            const double *p0 = poly + 3 * i, *p1 = poly + 3 * ((i + 1) % n);
            double cr = (p1[0] - p0[0]) * (y - p0[1]) - (p1[1] - p0[1]) * (x - p0[0]);
            area += p0[0] * p1[1] - p1[0] * p0[1];
            pos += cr > 0;
            neg += cr < 0;
            double d2 = seg_dist2(x, y, p0, p1);
            best = d2 < best ? d2 : best;
        }
        if (n >= 3 && fabs(area) > 1e-16 && (!pos || !neg))
            return 0;
    }
    return sqrt(best);
}

/* ---- the in-process stock ------------------------------------------------------------------ */

static size_t vidx(const vol_t *v, const int i[3])
{
    return ((size_t)i[0] * v->n[1] + i[1]) * v->n[2] + i[2];
}

static size_t dvidx(const vol_t *v, const fdir_t *d, int ux, int uy, int uz)
{
    int u[3] = {ux, uy, uz}, i[3];
    for (int m = 0; m < 3; m++) {
        int a = d->pa[m];
        i[a] = d->sg[m] > 0 ? u[m] : v->n[a] - 1 - u[m];
    }
    return vidx(v, i);
}

static double col_x(const fdir_t *d, int ux) { return -d->Hx + (ux + 0.5) * d->hx; }
static double col_y(const fdir_t *d, int uy) { return -d->Hy + (uy + 0.5) * d->hy; }
static double cell_z(const fdir_t *d, int uz) { return -d->Hz + (uz + 0.5) * d->hz; }

/* top[k] = the top face of the highest material cell of column k whose centre is above z
 * (NEG: none), over columns [ux0, ux1) x [uy0, uy1). */
static void top_map(const vol_t *v, const fdir_t *d, double z, float *top, int ux0, int ux1,
                    int uy0, int uy1)
{
    ux0 = ux0 < 0 ? 0 : ux0;
    uy0 = uy0 < 0 ? 0 : uy0;
    ux1 = ux1 > d->nx ? d->nx : ux1;
    uy1 = uy1 > d->ny ? d->ny : uy1;
    for (int uy = uy0; uy < uy1; uy++)
        for (int ux = ux0; ux < ux1; ux++) {
            float t = NEG;
            for (int uz = d->nz - 1; uz >= 0 && cell_z(d, uz) > z; uz--)
                if (v->occ[dvidx(v, d, ux, uy, uz)]) {
                    t = (float)(cell_z(d, uz) + 0.5 * d->hz);
                    break;
                }
            top[(size_t)uy * d->nx + ux] = t;
        }
}

/* The columns whose cells may meet the box [x0, x1] x [y0, y1], pad columns more on each
 * side, clamped to the grid: ux in [w[0], w[1]), uy in [w[2], w[3]). */
static void col_window(const fdir_t *d, double x0, double y0, double x1, double y1, int pad,
                       int w[4])
{
    w[0] = (int)floor((x0 + d->Hx) / d->hx) - pad, w[1] = (int)ceil((x1 + d->Hx) / d->hx) + pad;
    w[2] = (int)floor((y0 + d->Hy) / d->hy) - pad, w[3] = (int)ceil((y1 + d->Hy) / d->hy) + pad;
    w[0] = w[0] < 0 ? 0 : w[0];
    w[2] = w[2] < 0 ? 0 : w[2];
    w[1] = w[1] > d->nx ? d->nx : w[1];
    w[3] = w[3] > d->ny ? d->ny : w[3];
}

/* The cells of material op cuts (cell centres inside the tool: above its tip, within r of its
 * path), removed when `remove`; their count. w: the columns looked at (col_window). */
static size_t carve_cells(vol_t *v, const fdir_t *d, const machine_op_t *op, int remove,
                          int w[4])
{
    double lo[2], hi[2], r2 = op->radius * op->radius;
    machine_op_path_box(op, op->radius, lo, hi);
    col_window(d, lo[0], lo[1], hi[0], hi[1], 1, w);
    size_t n = 0;
    for (int uy = w[2]; uy < w[3]; uy++)
        for (int ux = w[0]; ux < w[1]; ux++) {
            if (machine_path_dist2(op, col_x(d, ux), col_y(d, uy)) > r2)
                continue;
            for (int uz = d->nz - 1; uz >= 0 && cell_z(d, uz) > op->depth; uz--) {
                uint8_t *c = &v->occ[dvidx(v, d, ux, uy, uz)];
                n += *c != 0;
                if (remove)
                    *c = 0;
            }
        }
    return n;
}

/* Remove what op cuts from the grid and refresh the top map there. */
static void carve_op(vol_t *v, const fdir_t *d, const machine_op_t *op, double ztop, float *top)
{
    int w[4];
    carve_cells(v, d, op, 1, w);
    top_map(v, d, ztop, top, w[0], w[1], w[2], w[3]);
}

/* mask[k] = 1 where column k's centre is inside the rings (even-odd; the rings of a Clipper
 * result do not cross). */
static void raster(const clip_paths_t *c, const fdir_t *d, uint8_t *mask, double *xs)
{
    memset(mask, 0, (size_t)d->nx * d->ny);
    for (int uy = 0; uy < d->ny; uy++) {
        double y = col_y(d, uy);
        int nxs = 0;
        size_t k = 0;
        for (int i = 0; i < c->n; i++) {
            const double *p = c->xy + 2 * k;
            int n = c->len[i];
            for (int j = 0; j < n; j++) {
                const double *a = p + 2 * j, *b = p + 2 * ((j + 1) % n);
                if ((a[1] <= y) != (b[1] <= y))
                    xs[nxs++] = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            }
            k += (size_t)n;
        }
        /* insertion sort: a row crosses few edges */
        for (int i = 1; i < nxs; i++)
            for (int j = i; j > 0 && xs[j] < xs[j - 1]; j--) {
                double t = xs[j];
                xs[j] = xs[j - 1];
                xs[j - 1] = t;
            }
        for (int i = 0; i + 1 < nxs; i += 2) {
            int a = (int)ceil((xs[i] + d->Hx) / d->hx - 0.5);
            int b = (int)floor((xs[i + 1] + d->Hx) / d->hx - 0.5);
            a = a < 0 ? 0 : a;
            b = b >= d->nx ? d->nx - 1 : b;
            for (int ux = a; ux <= b; ux++)
                mask[(size_t)uy * d->nx + ux] = 1;
        }
    }
}

static size_t ring_edges(const clip_paths_t *c)
{
    size_t n = 0;
    for (int i = 0; i < c->n; i++)
        n += (size_t)c->len[i];
    return n;
}

/* ---- one contour pass ---------------------------------------------------------------------- */

typedef struct {
    const fdir_t *d;
    vol_t *v;
    float *top;               /* material above zp per column */
    const uint8_t *inS, *inSw;
    const rough_tool_t *t;
    const rough_fixture_t *fx;
    double zp, r, flute, slack, hmin;
    double rdeep;             /* material outside the band must lie this far from the centre */
    int run_deep;             /* the run being emitted meets such material (emit_one's ae_max) */
    double mat_in;            /* material counts as taken this far inside the cutter's edge */
    int naive;                /* the brute-force disk scans (the maps' twin) */
    /* the maps (pass_maps): squared distances from each column centre to the nearest column
     * whose material the cutter may not meet (bad: above the flutes), may meet only at its
     * edge (deep: outside the band), may take (mat), or a wider assembly segment may not meet
     * (seg) */
    uint8_t *ob;
    double *d2bad, *d2deep, *d2mat, *d2seg[ROUGH_MAX_SEGS];
    float hmax;               /* the highest material of the sliver zone */
} pass_t;

static int pass_alloc(pass_t *P, size_t nc)
{
    P->ob = cnc_calloc(nc, 1);
    P->d2bad = cnc_calloc(nc, sizeof(double));
    P->d2deep = cnc_calloc(nc, sizeof(double));
    P->d2mat = cnc_calloc(nc, sizeof(double));
    int ok = P->ob && P->d2bad && P->d2deep && P->d2mat;
    for (int s = 0; s < ROUGH_MAX_SEGS; s++)
        ok &= (P->d2seg[s] = cnc_calloc(nc, sizeof(double))) != NULL;
    return ok ? 0 : CNC_ENOMEM;
}

static void pass_release(pass_t *P)
{
    free(P->ob);
    free(P->d2bad);
    free(P->d2deep);
    free(P->d2mat);
    for (int s = 0; s < ROUGH_MAX_SEGS; s++)
        free(P->d2seg[s]);
}

/* The maps of the pass at its depth, from the top map. */
static int pass_maps(pass_t *P)
{
    const fdir_t *d = P->d;
    size_t nc = (size_t)d->nx * d->ny;
    P->hmax = NEG;
    for (size_t k = 0; k < nc; k++) {
        float tp = P->top[k];
        P->ob[k] = tp > P->zp && !P->inS[k] && tp > P->zp + P->flute;
        if (tp > P->zp && !P->inS[k] && P->inSw[k] && tp > P->hmax)
            P->hmax = tp;
    }
    CNC_TRY(rough_sq_distance(P->ob, P->d2bad, d->nx, d->ny, d->hx, d->hy));
    for (size_t k = 0; k < nc; k++)
        P->ob[k] = P->top[k] > P->zp && !P->inS[k] && !P->inSw[k];
    CNC_TRY(rough_sq_distance(P->ob, P->d2deep, d->nx, d->ny, d->hx, d->hy));
    for (size_t k = 0; k < nc; k++)
        P->ob[k] = P->top[k] > P->zp && !P->inS[k];
    CNC_TRY(rough_sq_distance(P->ob, P->d2mat, d->nx, d->ny, d->hx, d->hy));
    for (int s = 0; s < P->t->n_seg && s < ROUGH_MAX_SEGS; s++) {
        if (P->t->seg_r[s] <= P->r)
            continue;
        for (size_t k = 0; k < nc; k++)
            P->ob[k] = P->top[k] > P->zp + P->t->seg_z0[s];
        CNC_TRY(rough_sq_distance(P->ob, P->d2seg[s], d->nx, d->ny, d->hx, d->hy));
    }
    return 0;
}

/* The column holding (x, y), clamped to the grid, and the distance e from (x, y) to its centre. */
static size_t col_of(const fdir_t *d, double x, double y, double *e)
{
    int ux = (int)floor((x + d->Hx) / d->hx), uy = (int)floor((y + d->Hy) / d->hy);
    ux = ux < 0 ? 0 : (ux >= d->nx ? d->nx - 1 : ux);
    uy = uy < 0 ? 0 : (uy >= d->ny ? d->ny - 1 : uy);
    *e = hypot(x - col_x(d, ux), y - col_y(d, uy));
    return (size_t)uy * d->nx + ux;
}

/* Material the cutter at (x, y) takes: a column outside the part's shadow, with material above
 * the pass, whose centre lies within rin of (x, y). The roughing leaves its margin (1.5 of its
 * cells, rough.h) along every wall, and the in-process grid holds it in columns whose centres
 * are 0 to one cell from the wall; a bound widened by the column's half-diagonal missed most of
 * them (cgal_P's stem wall, 0.4-0.9 mm thick, was never finished), so the ambiguous cases are
 * scanned exactly. */
static int mat_scan(const pass_t *P, double x, double y, double rin)
{
    const fdir_t *d = P->d;
    int w[4];
    col_window(d, x - rin, y - rin, x + rin, y + rin, 0, w);
    const int ux0 = w[0], ux1 = w[1], uy0 = w[2], uy1 = w[3];
    double rin2 = rin * rin;
    for (int uy = uy0; uy < uy1; uy++) {
        double dy = col_y(d, uy) - y;
        for (int ux = ux0; ux < ux1; ux++) {
            size_t k = (size_t)uy * d->nx + ux;
            double dx = col_x(d, ux) - x;
            if (P->top[k] > P->zp && !P->inS[k] && dx * dx + dy * dy <= rin2)
                return 1;
        }
    }
    return 0;
}

/* The brute-force twin of sample_ok: every column within reach scanned. */
static int sample_ok_naive(const pass_t *P, double x, double y, int *mat, int *deep)
{
    const fdir_t *d = P->d;
    double rho = P->r + P->slack, rin = P->r - P->mat_in;
    for (int s = 0; s < P->t->n_seg; s++)
        rho = P->t->seg_r[s] > P->r ? fmax(rho, P->t->seg_r[s] + P->slack) : rho;
    int w[4];
    col_window(d, x - rho, y - rho, x + rho, y + rho, 0, w);
    const int ux0 = w[0], ux1 = w[1], uy0 = w[2], uy1 = w[3];
    double rc2 = (P->r + P->slack) * (P->r + P->slack), rin2 = rin > 0 ? rin * rin : 0;
    for (int uy = uy0; uy < uy1; uy++) {
        double dy = col_y(d, uy) - y;
        for (int ux = ux0; ux < ux1; ux++) {
            size_t k = (size_t)uy * d->nx + ux;
            float tp = P->top[k];
            if (tp <= P->zp)
                continue;
            double dx = col_x(d, ux) - x, d2 = dx * dx + dy * dy;
            /* wider segments of the assembly: no material at all above their bottom */
            for (int s = 0; s < P->t->n_seg; s++) {
                double rs = P->t->seg_r[s];
                if (rs > P->r && tp > P->zp + P->t->seg_z0[s] &&
                    d2 <= (rs + P->slack) * (rs + P->slack))
                    return 0;
            }
            if (d2 > rc2 || P->inS[k])
                continue; /* the part's own columns: the contour keeps r + tol from them */
            if (tp > P->zp + P->flute || (!P->inSw[k] && d2 < P->rdeep * P->rdeep))
                return 0; /* above the flutes, or deeper than a sliver */
            if (!P->inSw[k])
                *deep = 1;
            if (d2 <= rin2)
                *mat = 1;
        }
    }
    return 1;
}

/* Is the cutter at (x, y) usable (1), does it take material (*mat), and does its disk meet
 * material beyond the band (*deep, at its edge)? The maps' distances are from column centres,
 * so each bound is widened by the distance e from (x, y) to its column's centre (the triangle
 * inequality). */
static int sample_ok(const pass_t *P, double x, double y, int *mat, int *deep)
{
    const fdir_t *d = P->d;
    if (!rough_assembly_clear(P->fx, d->th[0], d->th[1], d->setup, P->t, P->zp, x, y, P->slack))
        return 0;
    if (P->naive)
        return sample_ok_naive(P, x, y, mat, deep);
    double e;
    size_t k = col_of(d, x, y, &e);
    double rb = P->r + P->slack + e;
    if (P->d2bad[k] <= rb * rb)
        return 0;
    const double rd = P->rdeep + e;
    if (P->d2deep[k] < rd * rd)
        return 0;
    if (P->d2deep[k] <= rb * rb)
        *deep = 1;
    for (int s = 0; s < P->t->n_seg && s < ROUGH_MAX_SEGS; s++) {
        double rs = P->t->seg_r[s] + P->slack + e;
        if (P->t->seg_r[s] > P->r && P->d2seg[s][k] <= rs * rs)
            return 0;
    }
    double rin = P->r - P->mat_in;
    if (rin > 0 && !*mat) {
        double dm = sqrt(P->d2mat[k]);
        if (dm + e <= rin || (dm - e <= rin && mat_scan(P, x, y, rin)))
            *mat = 1;
    }
    return 1;
}

/* No material in the cutter's disk at (x, y) above zp: a plunge there cuts air. */
static int air_at(const pass_t *P, double x, double y)
{
    const fdir_t *d = P->d;
    double rho = P->r + P->slack;
    if (!P->naive) {
        double e;
        size_t k = col_of(d, x, y, &e);
        return P->d2mat[k] > (rho + e) * (rho + e);
    }
    int w[4];
    col_window(d, x - rho, y - rho, x + rho, y + rho, 0, w);
    const int ux0 = w[0], ux1 = w[1], uy0 = w[2], uy1 = w[3];
    for (int uy = uy0; uy < uy1; uy++)
        for (int ux = ux0; ux < ux1; ux++) {
            size_t k = (size_t)uy * d->nx + ux;
            double dx = col_x(d, ux) - x, dy = col_y(d, uy) - y;
            if (P->top[k] > P->zp && !P->inS[k] && dx * dx + dy * dy <= rho * rho)
                return 0;
        }
    return 1;
}

typedef struct {
    double *xy;     /* samples along the ring */
    double *tx;     /* unit tangent at each */
    uint8_t *ok, *mat, *deep;
    int n, cap;
} samples_t;

static int sample_ring(const double *p, int n, double hs, samples_t *S)
{
    S->n = 0;
    for (int j = 0; j < n; j++) {
        const double *a = p + 2 * j, *b = p + 2 * ((j + 1) % n);
        double dx = b[0] - a[0], dy = b[1] - a[1], l = sqrt(dx * dx + dy * dy);
        if (!(l > 0))
            continue;
        int k = (int)ceil(l / hs);
        if (S->n + k > S->cap) {
            int cap = S->cap * 2 > S->n + k ? S->cap * 2 : S->n + k + 1024;
            double *xy = realloc(S->xy, (size_t)cap * 2 * sizeof *xy);
            if (xy)
                S->xy = xy;
            double *tx = realloc(S->tx, (size_t)cap * 2 * sizeof *tx);
            if (tx)
                S->tx = tx;
            uint8_t *ok = realloc(S->ok, (size_t)cap);
            if (ok)
                S->ok = ok;
            uint8_t *mat = realloc(S->mat, (size_t)cap);
            if (mat)
                S->mat = mat;
            uint8_t *dp = realloc(S->deep, (size_t)cap);
            if (dp)
                S->deep = dp;
            if (!xy || !tx || !ok || !mat || !dp)
                return CNC_ENOMEM;
            S->cap = cap;
        }
        for (int i = 0; i < k; i++) {
            double u = (double)i / k;
            S->xy[2 * S->n] = a[0] + u * dx;
            S->xy[2 * S->n + 1] = a[1] + u * dy;
            S->tx[2 * S->n] = dx / l;
            S->tx[2 * S->n + 1] = dy / l;
            S->n++;
        }
    }
    return 0;
}

/* What finish_plan keeps while it runs. */
typedef struct {
    const mesh_t *mesh;
    plan_t *plan;
    const finish_opts_t *o;
    finish_report_t *rep;
    double *tri;      /* scratch for the exact gouge check: part-frame triangles */
    double *path;     /* scratch path, FINISH_MAX_PATH + 2 points */
} fctx_t;

/* The part-frame triangles that op (in direction d) could touch, for machine_op_gouges. */
static int near_tris(const fctx_t *F, const fdir_t *d, const machine_op_t *op, double reach)
{
    double lo[2], hi[2];
    machine_op_path_box(op, reach, lo, hi);
    int n = 0;
    for (int t = 0; t < d->nt; t++) {
        const double *q = d->tq + 9 * (size_t)t;
        double x0 = fmin(q[0], fmin(q[3], q[6])), x1 = fmax(q[0], fmax(q[3], q[6]));
        double y0 = fmin(q[1], fmin(q[4], q[7])), y1 = fmax(q[1], fmax(q[4], q[7]));
        double z1 = fmax(q[2], fmax(q[5], q[8]));
        if (x1 < lo[0] || x0 > hi[0] || y1 < lo[1] || y0 > hi[1] || z1 <= op->depth)
            continue;
        for (int k = 0; k < 3; k++)
            memcpy(F->tri + 9 * (size_t)n + 3 * k, F->mesh->v + 3 * (size_t)F->mesh->t[3 * t + k],
                   3 * sizeof(double));
        n++;
    }
    return n;
}

/* One operation along path (m <= FINISH_MAX_PATH points): checked exactly, appended, carved
 * into the stock. 1: emitted, 0: refused. */
static int emit_one(fctx_t *F, const fdir_t *d, const pass_t *P, int slot, const double *path,
                    int m)
{
    if (F->rep->ops >= F->o->max_ops || F->plan->n_ops >= PLAN_MAX_OPS)
        return 0;
    machine_op_t op;
    memset(&op, 0, sizeof op);
    op.type = MACHINE_OP_MILL;
    op.theta[0] = d->th[0];
    op.theta[1] = d->th[1];
    machine_op_update_rotation(&op);
    op.radius = F->plan->mill_radii[slot];
    op.depth = P->zp;
    op.n_path = m;
    op.path = (double *)path;
    /* exact: the cutter, and every assembly segment wider than it as a cylinder from its
     * bottom up (the machining model's tool solid, eq. 2), against the part's triangles */
    double reach = op.radius;
    for (int s = 0; s < P->t->n_seg; s++)
        reach = fmax(reach, P->t->seg_r[s]);
    int nt = near_tris(F, d, &op, reach + F->o->tol);
    int bad = machine_op_gouges(&op, F->tri, nt, 0.25 * F->o->tol);
    for (int s = 0; s < P->t->n_seg && !bad; s++) {
        if (P->t->seg_r[s] <= op.radius)
            continue;
        machine_op_t h = op;
        h.radius = P->t->seg_r[s];
        h.depth = op.depth + P->t->seg_z0[s];
        bad = machine_op_gouges(&h, F->tri, nt, 0.25 * F->o->tol);
    }
    if (bad) {
        F->rep->refused++;
        return 0;
    }
    /* Worth its time? A smaller mill after the larger ones may find only the few cells they
     * left in a corner's arc along a long run (cgal_P at 100 mm, top side only: eight such
     * passes of 2-4 mm mills, 1-2 mm3 each, 80 s of the 860): a pass taking less than
     * FINISH_MIN_SECTION_MM2 per mm of its path on the in-process grid is left out. */
    const double sc = F->plan->norm.scale;
    double len = 0;
    for (int i = 0; i + 1 < m; i++)
        len += hypot(path[2 * i + 2] - path[2 * i], path[2 * i + 3] - path[2 * i + 1]);
    int w[4];
    const double vol = (double)carve_cells(P->v, d, &op, 0, w) * d->hx * d->hy * d->hz;
    if (vol / (sc * sc * sc) < FINISH_MIN_SECTION_MM2 * len / sc) {
        F->rep->thin++;
        return 0;
    }
    CNC_TRY(plan_add_op(F->plan, MACHINE_OP_MILL, d->th[0], d->th[1], op.radius, op.depth,
                        path, m));
    F->plan->ops[F->plan->n_ops - 1].tool = F->o->tool_numbers ? F->o->tool_numbers[slot] : 0;
    F->plan->ops[F->plan->n_ops - 1].phase = MACHINE_PHASE_FINISH;
    /* the material its disk meets lies within the band of the shadow (item 4): the band bounds
     * its radial engagement, which the post's light cuts may use (canon.c light_cut). A run
     * that meets material beyond the band (an inside corner's, at the cutter's edge, up to
     * r - rdeep inside it and a column's half-diagonal more) may meet it on either side of the
     * path, on top of the band's: that is added */
    const double hd = 0.71 * fmax(d->hx, d->hy);
    F->plan->ops[F->plan->n_ops - 1].ae_max =
        fmin(F->o->band + (P->run_deep ? P->r - P->rdeep + hd : 0), 2 * op.radius);
    F->rep->ops++;
    for (int i = 0; i + 1 < m; i++)
        F->rep->length += hypot(path[2 * i + 2] - path[2 * i], path[2 * i + 3] - path[2 * i + 1]);
    carve_op(P->v, d, &op, P->zp, P->top);
    return 1;
}

/* Operations along the n points pts: straight runs merged, then pieces of FINISH_MAX_PATH
 * points, each starting where the last ended (a point its cutter has just swept: the plunge
 * there cuts air). A refused piece ends the run. Returns the operations emitted. */
static int emit(fctx_t *F, const fdir_t *d, const pass_t *P, int slot, const double *pts, int n)
{
    double *path = F->path;
    int m = 0;
    for (int i = 0; i < n; i++) {
        if (m >= 2) {
            const double *a = path + 2 * (m - 2), *b = path + 2 * (m - 1), *c = pts + 2 * i;
            double cr = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            double dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1]);
            double l = hypot(c[0] - a[0], c[1] - a[1]);
            if (fabs(cr) <= 1e-9 * l && dot > 0)
                m--; /* b lies on the segment a-c */
        }
        path[2 * m] = pts[2 * i];
        path[2 * m + 1] = pts[2 * i + 1];
        m++;
    }
    int done = 0;
    for (int s0 = 0; s0 + 1 < m;) {
        int cnt = m - s0 < FINISH_MAX_PATH ? m - s0 : FINISH_MAX_PATH;
        int rc = emit_one(F, d, P, slot, path + 2 * s0, cnt);
        if (rc <= 0)
            return rc < 0 ? rc : done;
        done++;
        s0 += cnt - 1;
    }
    return done;
}

/* Does the straight move a -> b of the cutter stay off the part (exactly)? */
static int move_clear(fctx_t *F, const fdir_t *d, const pass_t *P, int slot, const double a[2],
                      const double b[2])
{
    double path[4] = {a[0], a[1], b[0], b[1]};
    machine_op_t op;
    memset(&op, 0, sizeof op);
    op.type = MACHINE_OP_MILL;
    op.theta[0] = d->th[0];
    op.theta[1] = d->th[1];
    machine_op_update_rotation(&op);
    op.radius = F->plan->mill_radii[slot];
    op.depth = P->zp;
    op.n_path = 2;
    op.path = path;
    int nt = near_tris(F, d, &op, op.radius + F->o->tol);
    return !machine_op_gouges(&op, F->tri, nt, 0.25 * F->o->tol);
}

/* The entry of a run at sample j: 1 and *lead = 0 if the cutter's disk there meets no
 * material (the plunge cuts air); 1 and *lead = 1 with the point p0 if a lead-in along the
 * outward normal (to the left of the travel: the part is on the right) starts in air; else 0. */
static int entry_at(fctx_t *F, const fdir_t *d, const pass_t *P, int slot, const samples_t *S,
                    int j, int *lead, int *lead_deep, double p0[2])
{
    const double *c = S->xy + 2 * j, *t = S->tx + 2 * j;
    *lead = 0;
    *lead_deep = 0;
    if (air_at(P, c[0], c[1]))
        return 1;
    double nl[2] = {-t[1], t[0]};
    for (int k = 1; k <= 3; k++) {
        double L = k * (F->o->band + P->hmin);
        double q[2] = {c[0] + L * nl[0], c[1] + L * nl[1]}, mid[2] = {0.5 * (q[0] + c[0]), 0.5 * (q[1] + c[1])};
        int mat = 0;
        int deep = 0;
        if (!air_at(P, q[0], q[1]) || !sample_ok(P, q[0], q[1], &mat, &deep) ||
            !sample_ok(P, mid[0], mid[1], &mat, &deep) || !move_clear(F, d, P, slot, q, c))
            continue;
        p0[0] = q[0];
        p0[1] = q[1];
        *lead = 1;
        *lead_deep = deep; /* the lead-in is part of the run's path */
        return 1;
    }
    return 0;
}

/* One ring of one pass: its usable runs that take material, as operations. dry: only *hmax
 * (the highest material the usable samples take). */
/* One run's piece, samples s..e of the ring from a (cyclic, N samples): its entry, then its
 * operations. */
static int run_piece(fctx_t *F, const fdir_t *d, pass_t *P, int slot, const samples_t *S, int a,
                     int N, int s, int e, double **buf, int *bufcap, int *emitted)
{
    /* the entry: the first of up to 32 samples from s on where the plunge or a lead-in
     * is in air */
    int step = (e - s) / 32 > 1 ? (e - s) / 32 : 1, lead = 0, lead_deep = 0, found = -1;
    double p0[2] = {0, 0};
    for (int k = s; k < e && found < 0; k += step)
        if (entry_at(F, d, P, slot, S, (a + k) % N, &lead, &lead_deep, p0))
            found = k;
    if (found < 0)
        return 0;
    int np = 0;
    double *pts = *buf;
    if (lead) {
        pts[0] = p0[0];
        pts[1] = p0[1];
        np = 1;
    }
    P->run_deep = lead && lead_deep;
    for (int k = found; k <= e && np < *bufcap; k++) {
        int j = (a + k) % N;
        pts[2 * np] = S->xy[2 * j];
        pts[2 * np + 1] = S->xy[2 * j + 1];
        P->run_deep |= S->deep[j];
        np++;
    }
    int rc = emit(F, d, P, slot, pts, np);
    if (rc < 0)
        return rc;
    *emitted += rc;
    if (rc > 0 && !P->naive) /* the stock changed */
        CNC_TRY(pass_maps(P));
    return 0;
}

static int run_ring(fctx_t *F, const fdir_t *d, pass_t *P, int slot, const double *ring, int n,
                    samples_t *S, double **buf, int *bufcap, int dry, float *hmax, int *emitted)
{
    CNC_TRY(sample_ring(ring, n, 0.5 * P->hmin, S));
    int N = S->n, nok = 0, nmat = 0;
    if (N < 2)
        return 0;
    for (int j = 0; j < N; j++) {
        int mat = 0, deep = 0;
        S->ok[j] = (uint8_t)sample_ok(P, S->xy[2 * j], S->xy[2 * j + 1], &mat, &deep);
        S->mat[j] = (uint8_t)(S->ok[j] && mat);
        S->deep[j] = (uint8_t)(S->ok[j] && deep);
        nok += S->ok[j];
        nmat += S->mat[j];
    }
    if (nmat && P->hmax > *hmax)
        *hmax = P->hmax;
    if (dry || !nmat)
        return 0;
    if (*bufcap < N + 8) {
        double *b = realloc(*buf, (size_t)(N + 8) * 2 * sizeof *b);
        double *p = realloc(F->path, (size_t)(N + 8) * 2 * sizeof *p);
        if (b)
            *buf = b;
        if (p)
            F->path = p;
        if (!b || !p)
            return CNC_ENOMEM;
        *bufcap = N + 8;
    }
    /* runs of usable samples, cyclic; a ring usable all round is one run that closes */
    int j0 = 0;
    if (nok < N)
        while (S->ok[j0])
            j0++;
    int closed = nok == N;
    for (int off = 0; off < N;) {
        int a = (j0 + off) % N;
        if (!closed && !S->ok[a]) {
            off++;
            continue;
        }
        int len = 0;
        while (len < N && (closed || S->ok[(a + len) % N]))
            len++;
        off += len;
        /* trim to the samples that take material (two more on each side); a closed ring
         * skips its longest stretch of air */
        int s = -1, e = -1;
        if (closed) {
            int best = 0, bstart = 0, cur = 0;
            for (int k = 0; k < 2 * N; k++) {
                if (!S->mat[(a + k) % N]) {
                    if (++cur > best) {
                        best = cur > N ? N : cur;
                        bstart = k - cur + 1;
                    }
                } else {
                    cur = 0;
                }
            }
            if (best >= N)
                continue;
            if (best < 8) { /* all round, back to the start and two samples on */
                for (s = 0; s < N && !S->mat[(a + s) % N]; s++)
                    ;
                e = s + N + 2;
            } else {
                s = bstart + best - 2;
                e = bstart + N + 2;
                if (e - s > N + 2)
                    e = s + N + 2;
            }
        } else {
            for (int k = 0; k < len; k++)
                if (S->mat[(a + k) % N]) {
                    s = s < 0 ? k : s;
                    e = k;
                }
            if (s < 0)
                continue;
            s = s - 2 < 0 ? 0 : s - 2;
            e = e + 2 >= len ? len - 1 : e + 2;
        }
        /* Split at stretches of air longer than FINISH_GAP_D diameters (and FINISH_GAP_MM): a
         * smaller mill after the larger ones finds material in the corners they left, and one
         * run from corner to corner feeds the walls between them, cut already, at every pass
         * (cgal_P, a 8 mm mill: 255 of its 257 mm). Each piece has its own entry in air. */
        const double gap = fmax(FINISH_GAP_D * 2 * P->r, FINISH_GAP_MM * F->plan->norm.scale);
        for (int k0 = s; k0 <= e;) {
            int k = k0, last = k0, split = 0;
            double air = 0; /* the length since the last sample that takes material */
            while (k < e) {
                const double *p0 = S->xy + 2 * ((a + k) % N), *p1 = S->xy + 2 * ((a + k + 1) % N);
                k++;
                if (S->mat[(a + k) % N]) {
                    last = k, air = 0;
                } else if ((air += hypot(p1[0] - p0[0], p1[1] - p0[1])) > gap) {
                    split = 1;
                    break;
                }
            }
            const int pe = split ? (last + 2 < e ? last + 2 : e) : e;
            CNC_TRY(run_piece(F, d, P, slot, S, a, N, k0, pe, buf, bufcap, emitted));
            if (!split)
                break;
            /* the next piece: from two samples before its first material */
            while (k <= e && !S->mat[(a + k) % N])
                k++;
            if (k > e)
                break;
            k0 = k - 2 > pe ? k - 2 : pe + 1;
        }
        if (closed)
            break;
    }
    return 0;
}

/* ---- levels and the whole plan --------------------------------------------------------------- */

typedef struct {
    double z, area;
} lvl_t;

static int cmp_lvl_z(const void *a, const void *b)
{
    double x = ((const lvl_t *)a)->z, y = ((const lvl_t *)b)->z;
    return x < y ? 1 : (x > y ? -1 : 0);
}

static int cmp_lvl_area(const void *a, const void *b)
{
    double x = ((const lvl_t *)a)->area, y = ((const lvl_t *)b)->area;
    return x < y ? 1 : (x > y ? -1 : 0);
}

/* The part's levels seen along the tool axis: its flat faces (within 1e-7 rad of level,
 * clustered within a micrometre or so, each cluster at its highest), the FINISH_MAX_LEVELS
 * largest, and the stock's bottom; none below the set-up's floor; from the top down. */
static int dir_levels(const fdir_t *d, const rough_fixture_t *fx, double *lv)
{
    lvl_t *f = cnc_calloc((size_t)d->nt + 2, sizeof *f);
    if (!f)
        return CNC_ENOMEM;
    int nf = 0;
    double ztop = -INFINITY;
    for (int t = 0; t < d->nt; t++) {
        const double *q = d->tq + 9 * (size_t)t;
        double u[3], w[3];
        for (int a = 0; a < 3; a++) {
            u[a] = q[3 + a] - q[a];
            w[a] = q[6 + a] - q[a];
        }
        double nx = u[1] * w[2] - u[2] * w[1], ny = u[2] * w[0] - u[0] * w[2];
        double nz = u[0] * w[1] - u[1] * w[0], nn = sqrt(nx * nx + ny * ny + nz * nz);
        ztop = fmax(ztop, fmax(q[2], fmax(q[5], q[8])));
        if (!(nn > 0) || fabs(nz) < (1 - 1e-7) * nn)
            continue;
        f[nf].z = fmax(q[2], fmax(q[5], q[8]));
        f[nf++].area = 0.5 * nn;
    }
    qsort(f, (size_t)nf, sizeof *f, cmp_lvl_z);
    int nc = 0;
    for (int i = 0; i < nf;) {
        int j = i;
        double a = 0;
        while (j < nf && f[j].z >= f[i].z - 1e-5) {
            a += f[j].area;
            j++;
        }
        if (f[i].z < ztop - 1e-6) /* the top face: nothing above it */
            f[nc++] = (lvl_t){f[i].z, a};
        i = j;
    }
    qsort(f, (size_t)nc, sizeof *f, cmp_lvl_area);
    nc = nc > FINISH_MAX_LEVELS ? FINISH_MAX_LEVELS : nc;
    f[nc++] = (lvl_t){-d->Hz - 0.25 * d->hz, 0};
    double floor = rough_tip_floor(fx, d->th[0], d->th[1], d->setup);
    for (int i = 0; i < nc; i++)
        f[i].z = fmax(f[i].z, floor);
    qsort(f, (size_t)nc, sizeof *f, cmp_lvl_z);
    int n = 0;
    for (int i = 0; i < nc; i++)
        if (!n || f[i].z < lv[n - 1] - 0.5 * d->hz)
            lv[n++] = f[i].z;
    free(f);
    return n;
}

static int past(const finish_opts_t *o, finish_report_t *rep)
{
    if (o->deadline > 0 && cnc_now() > o->deadline)
        rep->timed_out = 1;
    return rep->timed_out;
}

/* dst = a copy of src (dst empty before). */
static int paths_copy(const clip_paths_t *src, clip_paths_t *dst)
{
    memset(dst, 0, sizeof *dst);
    if (!src->n)
        return 0;
    const size_t np = ring_edges(src);
    dst->len = cnc_calloc((size_t)src->n, sizeof *dst->len);
    dst->xy = cnc_calloc(np * 2 + 1, sizeof *dst->xy); /* + 1: rings of no points */
    if (!dst->len || !dst->xy) {
        free(dst->len);
        free(dst->xy);
        memset(dst, 0, sizeof *dst);
        return CNC_ENOMEM;
    }
    memcpy(dst->len, src->len, (size_t)src->n * sizeof *dst->len);
    memcpy(dst->xy, src->xy, np * 2 * sizeof *dst->xy);
    dst->n = src->n;
    return 0;
}

/* Every level of one direction: the shadows from the top down, the passes from the bottom up. */
static int finish_direction(fctx_t *F, vol_t *v, double tx, double ty, const int *order, int nm)
{
    const finish_opts_t *o = F->o;
    fdir_t d;
    int rc = fdir_init(&d, F->mesh, tx, ty, v);
    if (rc < 0) {
        free(d.tq);
        return rc;
    }
    size_t nc = (size_t)d.nx * d.ny;
    double lv[FINISH_MAX_LEVELS + 2];
    float *top = cnc_calloc(nc, sizeof *top);
    uint8_t *inS = cnc_calloc(nc, 1), *inSw = cnc_calloc(nc, 1);
    clip_paths_t shadow = {0}, sw = {0}, C = {0}, lvS[FINISH_MAX_LEVELS + 2];
    memset(lvS, 0, sizeof lvS);
    samples_t S = {0};
    pass_t P = {0};
    double *xs = NULL, *buf = NULL;
    int bufcap = 0, nl = 0;
    /* the smallest radius the plan's main operations mill with from this side, and of the
     * mills of that radius the first in `order` (the shortest reach: a long-reach mill that
     * roughed a deep corner is slower, and comes later in the order where the other cannot
     * reach); -1: none */
    double rmin_r = INFINITY;
    for (int i = 0; i < F->plan->n_ops; i++) {
        const machine_op_t *op = &F->plan->ops[i];
        if (op->type == MACHINE_OP_MILL && op->phase == MACHINE_PHASE_MAIN &&
            fabs(op->theta[0] - tx) <= 1e-9 && fabs(op->theta[1] - ty) <= 1e-9)
            rmin_r = fmin(rmin_r, op->radius);
    }
    int rmin = -1;
    for (int k = 0; k < nm && rmin < 0 && isfinite(rmin_r); k++)
        if (fabs(F->plan->mill_radii[order[k]] - rmin_r) <= 1e-9 * fmax(1, rmin_r))
            rmin = order[k];
    if (!top || !inS || !inSw) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((nl = dir_levels(&d, o->fixture, lv)) < 0) {
        rc = nl;
        goto done;
    }
    double hmin = fmin(d.hx, d.hy), zprev = INFINITY, top_z = NAN;
    double side = 2 * fmax(v->half[0], fmax(v->half[1], v->half[2]));
    P = (pass_t){.d = &d, .v = v, .top = top, .inS = inS, .inSw = inSw, .fx = o->fixture,
                 .slack = 0.25 * hmin + 0.71 * fmax(d.hx, d.hy), .hmin = hmin,
                 .mat_in = FINISH_MAT_MM * F->plan->norm.scale,
                 .naive = o->naive};
    if ((rc = pass_alloc(&P, nc)) < 0)
        goto done;
    /* The shadows, from the top down (each adds the slab below the level above); then the
     * passes from the bottom up: a wall that runs down past several levels keeps the same
     * contour at each, and the pass at the lowest of them takes it whole, up to the top in
     * step-downs, so that the levels above find no material along it and leave it (from the
     * top down, each level re-ran the whole contour to take one more strip of the wall). */
    int nbuilt = 0; /* the time budget may stop the shadows: the passes take the levels built */
    for (int li = 0; li < nl && !past(o, F->rep); li++, nbuilt++) {
        double zL = lv[li];
        if ((rc = shadow_add(&d, zL + Z_EPS, zprev < INFINITY ? zprev + Z_EPS : INFINITY,
                             &shadow)) < 0)
            goto done;
        zprev = zL;
        if ((rc = paths_copy(&shadow, &lvS[li])) < 0)
            goto done;
    }
    for (int li = nbuilt - 1; li >= 0 && !past(o, F->rep); li--) {
        double zL = lv[li];
        const clip_paths_t *sh = &lvS[li];
        if (!sh->n)
            continue;
        F->rep->levels++;
        clip_paths_free(&sw);
        if ((rc = clip_offset(sh, o->band, o->arc_tol, &sw)) < 0)
            goto done;
        size_t ne = ring_edges(&sw) + ring_edges(sh) + 16;
        double *nxs = realloc(xs, ne * sizeof *xs);
        if (!nxs) {
            rc = CNC_ENOMEM;
            goto done;
        }
        xs = nxs;
        raster(sh, &d, inS, xs);
        raster(&sw, &d, inSw, xs);
        /* The largest mill that fits first (the longest walls in the fewest passes), then the
         * smallest the roughing used from this side: it reached every corner it could to its
         * own radius and margin, so what the largest left there lies within the band and one
         * pass of it takes it all, where the mills in between would each take a strip of it
         * in an operation of its own (cgal_P at 100 mm: six mills in every inside corner).
         * Then the others largest first, and the roughing's smallest once more for what they
         * freed. */
        int seq[2 * PLAN_MAX_TOOLS + 2], ns = 0, first = -1;
        for (int oi = 0; oi < nm && first < 0; oi++)
            if (!(F->plan->mill_radii[order[oi]] > ROUGH_MAX_TOOL_RATIO * side))
                first = order[oi];
        if (first >= 0) {
            seq[ns++] = first;
            if (rmin >= 0 && rmin != first)
                seq[ns++] = rmin;
            for (int oi = 0; oi < nm; oi++)
                if (order[oi] != first && order[oi] != rmin)
                    seq[ns++] = order[oi];
            if (rmin >= 0 && rmin != first)
                seq[ns++] = rmin;
        }
        int used = 0;
        for (int oi = 0; oi < ns && used < FINISH_MAX_TOOLS && !past(o, F->rep); oi++) {
            int slot = seq[oi];
            const rough_tool_t *t = &o->tools[slot];
            double r = F->plan->mill_radii[slot];
            if (r > ROUGH_MAX_TOOL_RATIO * side)
                continue;
            clip_paths_free(&C);
            if ((rc = clip_offset(sh, r + o->tol + o->arc_tol, o->arc_tol, &C)) < 0)
                goto done;
            reverse_rings(&C);
            P.t = t;
            P.zp = zL;
            P.r = r;
            /* Material beyond the band (item 4) is met only at the cutter's edge, at most
             * min(band, r/2) inside it: the radial depth a sliver of the band would give. An
             * inside corner keeps more than the band from its walls where the roughing's disk
             * turned (its margin along both walls), and asking for the band there left every
             * corner to the larger tool before (cgal_cross: 78 mm^3 of a 12 mm mill's corner
             * in each of four inside corners that the 6 mm mill's contour stopped short of). */
            P.rdeep = fmax(r - o->band, 0.5 * r);
            P.flute = INFINITY;
            if (top_z != zL) /* carve_op keeps it up to date at its depth */
                top_map(v, &d, top_z = zL, top, 0, d.nx, 0, d.ny);
            if (!P.naive && (rc = pass_maps(&P)) < 0)
                goto done;
            float hmax = NEG;
            int em = 0;
            size_t k = 0;
            for (int i = 0; i < C.n; i++) {
                if ((rc = run_ring(F, &d, &P, slot, C.xy + 2 * k, C.len[i], &S, &buf, &bufcap, 1,
                                   &hmax, &em)) < 0)
                    goto done;
                k += (size_t)C.len[i];
            }
            if (hmax == NEG)
                continue; /* nothing this tool may take at this level */
            /* step-downs of the flute length less two cells (the grid's heights are cell
             * faces), from the top */
            double fs = t->flute_len - 2 * d.hz;
            fs = fs < 0.5 * t->flute_len ? 0.5 * t->flute_len : fs;
            int K = 0;
            if (hmax > zL + fs && isfinite(fs) && fs > 0)
                K = (int)ceil((hmax - zL) / fs) - 1;
            K = K > FINISH_MAX_STEPS ? FINISH_MAX_STEPS : K;
            for (int ks = K; ks >= 0 && !past(o, F->rep); ks--) {
                P.zp = ks ? zL + ks * fs : zL; /* fs may be infinite */
                P.flute = t->flute_len - d.hz;
                if (top_z != P.zp)
                    top_map(v, &d, top_z = P.zp, top, 0, d.nx, 0, d.ny);
                if (!P.naive && (rc = pass_maps(&P)) < 0)
                    goto done;
                F->rep->passes++;
                k = 0;
                for (int i = 0; i < C.n; i++) {
                    float hm = NEG;
                    if ((rc = run_ring(F, &d, &P, slot, C.xy + 2 * k, C.len[i], &S, &buf,
                                       &bufcap, 0, &hm, &em)) < 0)
                        goto done;
                    k += (size_t)C.len[i];
                }
            }
            used += em > 0;
        }
    }
done:
    pass_release(&P);
    for (int li = 0; li < FINISH_MAX_LEVELS + 2; li++)
        clip_paths_free(&lvS[li]);
    clip_paths_free(&shadow);
    clip_paths_free(&sw);
    clip_paths_free(&C);
    free(S.xy);
    free(S.tx);
    free(S.ok);
    free(S.mat);
    free(S.deep);
    free(xs);
    free(buf);
    free(top);
    free(inS);
    free(inSw);
    free(d.tq);
    return rc;
}

int finish_plan(const mesh_t *part_unit, plan_t *plan, const finish_opts_t *o,
                finish_report_t *rep)
{
    finish_report_t own;
    rep = rep ? rep : &own;
    memset(rep, 0, sizeof *rep);
    CNC_CHECK(o && part_unit && plan, CNC_EINVAL, "finish: a part, a plan and options are needed");
    CNC_CHECK(o->cells >= 8 && o->cells <= VOXEL_MAX_N, CNC_EINVAL,
              "finish: grid of %d cells (8..%d)", o->cells, VOXEL_MAX_N);
    CNC_CHECK(o->tol > 0 && o->arc_tol > 0 && o->band > 0 && isfinite(o->band) &&
                  o->tol < 0.1 && o->arc_tol < 0.1 && o->band < 1,
              CNC_EINVAL, "finish: tolerance %g, arc tolerance %g, band %g out of range", o->tol,
              o->arc_tol, o->band);
    if (plan->n_mill_tools < 1 || part_unit->nt < 1)
        return 0;
    /* the axis directions the plan mills from, each with its first operation's angles */
    double dth[24][2], dR[24][9];
    int nd = 0;
    for (int i = 0; i < plan->n_ops; i++) {
        const machine_op_t *op = &plan->ops[i];
        int pa[3], sg[3], seen = 0;
        if (op->type != MACHINE_OP_MILL || !perm_of(op->R, pa, sg))
            continue;
        for (int k = 0; k < nd && !seen; k++) {
            seen = 1;
            for (int e = 0; e < 9; e++)
                seen &= fabs(dR[k][e] - op->R[e]) < 1e-9;
        }
        if (!seen && nd < 24) {
            dth[nd][0] = op->theta[0];
            dth[nd][1] = op->theta[1];
            memcpy(dR[nd++], op->R, sizeof dR[0]);
        }
    }
    if (!nd)
        return 0;
    /* the mills, largest first, the shorter first on a tie (rough.c's order) */
    rough_tool_t bare[PLAN_MAX_TOOLS];
    int order[PLAN_MAX_TOOLS], nm = 0;
    finish_opts_t oo = *o;
    if (!oo.tools) {
        for (int i = 0; i < plan->n_mill_tools; i++) {
            memset(&bare[i], 0, sizeof bare[i]);
            bare[i].radius = plan->mill_radii[i];
            bare[i].flute_len = bare[i].reach = INFINITY;
        }
        oo.tools = bare;
    }
    for (int i = 0; i < plan->n_mill_tools && i < PLAN_MAX_TOOLS; i++) {
        order[nm++] = i;
        for (int j = nm - 1; j > 0; j--) {
            int a = order[j], b = order[j - 1];
            double ra = plan->mill_radii[a], rb = plan->mill_radii[b];
            if (!(ra > rb || (ra == rb && oo.tools[a].reach < oo.tools[b].reach)))
                break;
            order[j] = b;
            order[j - 1] = a;
        }
    }
    /* the in-process stock after the plan's operations */
    vol_t v;
    memset(&v, 0, sizeof v);
    const double *half = plan->stock_half;
    double side = 2 * fmax(half[0], fmax(half[1], half[2])), hh = side / o->cells, lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        v.n[a] = (int)lround(2 * half[a] / hh);
        v.n[a] = v.n[a] < 1 ? 1 : v.n[a];
        v.h[a] = 2 * half[a] / v.n[a];
        v.half[a] = half[a];
        lo[a] = -half[a];
        hi[a] = half[a];
    }
    grid_t g;
    CNC_TRY(grid_init(&g, lo, hi, v.n));
    fctx_t F = {.mesh = part_unit, .plan = plan, .o = &oo, .rep = rep};
    v.occ = cnc_calloc(grid_count(&g), 1);
    F.tri = cnc_calloc((size_t)part_unit->nt * 9 + 1, sizeof *F.tri);
    int rc = v.occ && F.tri ? 0 : CNC_ENOMEM;
    if (rc == 0)
        rc = plan_occupancy(plan, &g, v.occ);
    for (int k = 0; k < nd && rc == 0 && !past(o, rep); k++) {
        rep->dirs++;
        rc = finish_direction(&F, &v, dth[k][0], dth[k][1], order, nm);
    }
    free(v.occ);
    free(F.tri);
    free(F.path);
    return rc;
}
