/* rough.c — the classical roughing plan that warm-starts the training stage (rough.h). */
#include "rough.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "voxel.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define NEG (-1e30f)
/* no NaN here: a plain max, which the compiler keeps inline (fmaxf is a libm call) */
#define FMAX(a, b) ((a) > (b) ? (a) : (b))
#define MAX_LEVELS 16 /* floor levels per direction */

void rough_opts_default(rough_opts_t *o)
{
    o->cells = 256;
    o->max_ops = 30;
    o->rotations = 1;
    o->min_volume = 2e-4;
}

void rough_ops_free(machine_op_t *ops, int n)
{
    for (int i = 0; ops && i < n; i++)
        free(ops[i].path);
    free(ops);
}

/* The part grid: occupancy of the part and of what the plan has removed so far. */
typedef struct {
    int n[3];
    double h[3], half[3];
    uint8_t *part, *gone;
    const mesh_t *mesh;
} vol_t;

/* One tool direction: machine axis m is part axis pa[m] with sign sg[m] (an axis permutation);
 * the tool-centre maps extend E cells beyond the stock on every side. */
typedef struct {
    double theta[2];
    int pa[3], sg[3];
    int nx, ny, nz, E, NX, NY;
    double hx, hy, hz, Hx, Hy, Hz;
} dir_t;

typedef struct {
    machine_op_t op;
    int slot;
    long value; /* part-grid cells it removed when it was planned */
} planned_t;

typedef struct {
    planned_t *v;
    int n, cap;
} oplist_t;

static size_t vidx(const vol_t *g, const int i[3])
{
    return ((size_t)i[0] * g->n[1] + i[1]) * g->n[2] + i[2];
}

/* The part-grid index of machine cell (ux, uy, uz) of direction d. */
static size_t dir_vidx(const vol_t *g, const dir_t *d, int ux, int uy, int uz)
{
    int u[3] = {ux, uy, uz}, i[3];
    for (int m = 0; m < 3; m++) {
        int a = d->pa[m];
        i[a] = d->sg[m] > 0 ? u[m] : g->n[a] - 1 - u[m];
    }
    return vidx(g, i);
}

static int dir_init(dir_t *d, const vol_t *g, double tx, double ty, double rmax)
{
    double R[9];
    machine_rotation(tx, ty, R);
    d->theta[0] = tx;
    d->theta[1] = ty;
    for (int m = 0; m < 3; m++) {
        int found = 0;
        for (int a = 0; a < 3; a++)
            if (fabs(R[3 * m + a]) > 0.5) {
                d->pa[m] = a;
                d->sg[m] = R[3 * m + a] > 0 ? 1 : -1;
                found++;
            }
        if (found != 1)
            return cnc_error_set(CNC_EINVAL, "rough: direction (%g, %g) is not an axis permutation",
                                 tx, ty);
    }
    d->nx = g->n[d->pa[0]];
    d->ny = g->n[d->pa[1]];
    d->nz = g->n[d->pa[2]];
    d->hx = g->h[d->pa[0]];
    d->hy = g->h[d->pa[1]];
    d->hz = g->h[d->pa[2]];
    d->Hx = g->half[d->pa[0]];
    d->Hy = g->half[d->pa[1]];
    d->Hz = g->half[d->pa[2]];
    d->E = (int)ceil(rmax / fmin(d->hx, d->hy)) + 2;
    d->NX = d->nx + 2 * d->E;
    d->NY = d->ny + 2 * d->E;
    return 0;
}

/* Column tops in the machine frame: for the part (which = 0) the centre of its highest cell, for
 * the material still there outside the part (which = 1) the top face of its highest cell. NEG
 * where there is none. */
static void dir_tops(const vol_t *g, const dir_t *d, int which, float *top)
{
    for (size_t k = 0; k < (size_t)d->NX * d->NY; k++)
        top[k] = NEG;
    for (int uy = 0; uy < d->ny; uy++)
        for (int ux = 0; ux < d->nx; ux++) {
            for (int uz = d->nz - 1; uz >= 0; uz--) {
                size_t vi = dir_vidx(g, d, ux, uy, uz);
                int hit = which ? (!g->part[vi] && !g->gone[vi]) : g->part[vi];
                if (hit) {
                    top[(size_t)(uy + d->E) * d->NX + ux + d->E] =
                        (float)(-d->Hz + (uz + (which ? 1.0 : 0.5)) * d->hz);
                    break;
                }
            }
        }
}

/* The part's floors seen along the tool axis: at each column centre the highest crossing of the
 * part's surface (its top there, exactly: flat faces give flat floors), and at least the centre
 * of the column's highest part cell (a mesh with holes may miss a column its voxels fill); NEG
 * where neither. */
static void dir_floors(const vol_t *g, const dir_t *d, float *top)
{
    dir_tops(g, d, 0, top);
    const mesh_t *m = g->mesh;
    for (int t = 0; t < m->nt; t++) {
        double q[3][3];
        for (int v = 0; v < 3; v++) {
            const double *p = m->v + 3 * (size_t)m->t[3 * t + v];
            for (int a = 0; a < 3; a++)
                q[v][a] = d->sg[a] * p[d->pa[a]];
        }
        double area = (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
        if (fabs(area) < 1e-14)
            continue; /* seen edge-on: a wall, whose top edge the faces beside it give */
        double x0 = fmin(q[0][0], fmin(q[1][0], q[2][0])), x1 = fmax(q[0][0], fmax(q[1][0], q[2][0]));
        double y0 = fmin(q[0][1], fmin(q[1][1], q[2][1])), y1 = fmax(q[0][1], fmax(q[1][1], q[2][1]));
        int ux0 = (int)ceil((x0 + d->Hx) / d->hx - 0.5 - 1e-9), ux1 = (int)floor((x1 + d->Hx) / d->hx - 0.5 + 1e-9);
        int uy0 = (int)ceil((y0 + d->Hy) / d->hy - 0.5 - 1e-9), uy1 = (int)floor((y1 + d->Hy) / d->hy - 0.5 + 1e-9);
        ux0 = ux0 < 0 ? 0 : ux0;
        uy0 = uy0 < 0 ? 0 : uy0;
        ux1 = ux1 >= d->nx ? d->nx - 1 : ux1;
        uy1 = uy1 >= d->ny ? d->ny - 1 : uy1;
        for (int uy = uy0; uy <= uy1; uy++) {
            double y = -d->Hy + (uy + 0.5) * d->hy;
            for (int ux = ux0; ux <= ux1; ux++) {
                double x = -d->Hx + (ux + 0.5) * d->hx;
                double w0 = ((q[1][0] - x) * (q[2][1] - y) - (q[2][0] - x) * (q[1][1] - y)) / area;
                double w1 = ((q[2][0] - x) * (q[0][1] - y) - (q[0][0] - x) * (q[2][1] - y)) / area;
                double w2 = 1 - w0 - w1;
                if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9)
                    continue;
                float z = (float)(w0 * q[0][2] + w1 * q[1][2] + w2 * q[2][2] + 1e-6);
                float *o = &top[(size_t)(uy + d->E) * d->NX + ux + d->E];
                *o = z > *o ? z : *o;
            }
        }
    }
}

static int cmp_fdesc(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return x < y ? 1 : (x > y ? -1 : 0);
}

/* dst = the max of src over the cells whose centres are within r of each cell centre. Row range
 * maxima come from a sparse table, so the cost is (2 r / hy + 1) lookups per cell. */
static int disk_max(const float *src, float *dst, int NX, int NY, double hx, double hy, double r)
{
    int L = 1;
    while ((1 << L) <= NX)
        L++;
    float *st = cnc_calloc((size_t)L * NX * NY, sizeof *st);
    if (!st)
        return CNC_ENOMEM;
    for (int Y = 0; Y < NY; Y++) {
        float *t0 = st + (size_t)Y * L * NX;
        memcpy(t0, src + (size_t)Y * NX, (size_t)NX * sizeof *t0);
        for (int l = 1; l < L; l++) {
            const float *a = t0 + (size_t)(l - 1) * NX;
            float *b = t0 + (size_t)l * NX;
            for (int X = 0; X + (1 << l) <= NX; X++)
                b[X] = FMAX(a[X], a[X + (1 << (l - 1))]);
        }
    }
    int Ry = (int)floor(r / hy + 1e-9);
    int *wx = cnc_calloc((size_t)(2 * Ry + 1), sizeof *wx);
    if (!wx) {
        free(st);
        return CNC_ENOMEM;
    }
    for (int dy = -Ry; dy <= Ry; dy++) {
        double rem = r * r - (dy * hy) * (dy * hy);
        wx[dy + Ry] = rem > 0 ? (int)floor(sqrt(rem) / hx + 1e-9) : 0;
    }
    for (int Y = 0; Y < NY; Y++)
        for (int X = 0; X < NX; X++) {
            float m = NEG;
            for (int dy = -Ry; dy <= Ry; dy++) {
                int Yy = Y + dy;
                if (Yy < 0 || Yy >= NY)
                    continue;
                int a = X - wx[dy + Ry], b = X + wx[dy + Ry];
                a = a < 0 ? 0 : a;
                b = b >= NX ? NX - 1 : b;
                int l = 0;
                while ((2 << l) <= b - a + 1)
                    l++;
                const float *t = st + ((size_t)Yy * L + l) * NX;
                float v = FMAX(t[a], t[b - (1 << l) + 1]);
                m = v > m ? v : m;
            }
            dst[(size_t)Y * NX + X] = m;
        }
    free(wx);
    free(st);
    return 0;
}

/* 1-D running max over [i − k, i + k] (van Herk / Gil-Werman: two passes over blocks of
 * 2k + 1), n values at stride `st`; g and h are scratch of n floats. */
static void run_max(const float *in, float *out, int n, size_t st, int k, float *g, float *h)
{
    int w = 2 * k + 1;
    for (int i = 0; i < n; i++)
        g[i] = i % w ? FMAX(g[i - 1], in[i * st]) : in[i * st];
    for (int i = n - 1; i >= 0; i--)
        h[i] = (i % w == w - 1 || i == n - 1) ? in[i * st] : FMAX(h[i + 1], in[i * st]);
    for (int i = 0; i < n; i++) {
        int a = i - k < 0 ? 0 : i - k, b = i + k >= n ? n - 1 : i + k;
        /* [a, b] spans at most two blocks: the suffix max of a's block and prefix max up to b */
        out[i * st] = a / w == b / w ? (a % w == 0 ? g[b] : h[a]) : FMAX(h[a], g[b]);
    }
}

/* dst = the max of src over the square of half-side r about each cell: a superset of the disk,
 * for the estimates where over-reaching only costs a little cutting time. */
static int square_max(const float *src, float *dst, int NX, int NY, double hx, double hy, double r)
{
    int nmax = NX > NY ? NX : NY;
    float *g = cnc_calloc((size_t)nmax * 2, sizeof *g), *tmp = cnc_calloc((size_t)NX * NY, sizeof *tmp);
    if (!g || !tmp) {
        free(g);
        free(tmp);
        return CNC_ENOMEM;
    }
    int kx = (int)floor(r / hx + 1e-9), ky = (int)floor(r / hy + 1e-9);
    for (int Y = 0; Y < NY; Y++)
        run_max(src + (size_t)Y * NX, tmp + (size_t)Y * NX, NX, 1, kx, g, g + nmax);
    for (int X = 0; X < NX; X++)
        run_max(tmp + X, dst + X, NY, (size_t)NX, ky, g, g + nmax);
    free(g);
    free(tmp);
    return 0;
}

static double cell_x(const dir_t *d, double X) { return -d->Hx + (X - d->E + 0.5) * d->hx; }
static double cell_y(const dir_t *d, double Y) { return -d->Hy + (Y - d->E + 0.5) * d->hy; }

/* Is the straight move between two tool-centre cells inside A (sampled every half cell)? */
static int link_ok(const dir_t *d, const uint8_t *A, int X0, int Y0, int X1, int Y1)
{
    double dx = (X1 - X0) * d->hx, dy = (Y1 - Y0) * d->hy;
    int ns = (int)ceil(2 * sqrt(dx * dx + dy * dy) / fmin(d->hx, d->hy)) + 1;
    for (int k = 0; k <= ns; k++) {
        double f = (double)k / ns;
        int X = (int)lround(X0 + f * (X1 - X0)), Y = (int)lround(Y0 + f * (Y1 - Y0));
        if (!A[(size_t)Y * d->NX + X])
            return 0;
    }
    return 1;
}

typedef struct {
    int Y, x0, x1, used;
} lane_t;

static int push_op(oplist_t *L, const planned_t *p)
{
    if (L->n == L->cap) {
        int cap = L->cap ? 2 * L->cap : 32;
        planned_t *v = realloc(L->v, (size_t)cap * sizeof *v);
        if (!v)
            return CNC_ENOMEM;
        L->v = v;
        L->cap = cap;
    }
    L->v[L->n++] = *p;
    return 0;
}

/* Exactly n_path points from the nv vertices (nv <= n_path): vertices kept, the longest segment
 * split at its middle until there are enough. */
static double *pad_path(const double *v, int nv, int n_path)
{
    double *p = cnc_calloc((size_t)n_path * 2, sizeof *p);
    if (!p)
        return NULL;
    memcpy(p, v, (size_t)nv * 2 * sizeof *p);
    int n = nv;
    if (n == 1)
        for (; n < n_path; n++) {
            p[2 * n] = p[0];
            p[2 * n + 1] = p[1];
        }
    while (n < n_path) {
        int best = 0;
        double bl = -1;
        for (int k = 0; k + 1 < n; k++) {
            double dx = p[2 * k + 2] - p[2 * k], dy = p[2 * k + 3] - p[2 * k + 1];
            double l = dx * dx + dy * dy;
            if (l > bl) {
                bl = l;
                best = k;
            }
        }
        memmove(p + 2 * (best + 2), p + 2 * (best + 1), (size_t)(n - best - 1) * 2 * sizeof *p);
        p[2 * (best + 1)] = 0.5 * (p[2 * best] + p[2 * (best + 2)]);
        p[2 * (best + 1) + 1] = 0.5 * (p[2 * best + 1] + p[2 * (best + 2) + 1]);
        n++;
    }
    return p;
}

/* Remove what op takes from the part grid (cell centres above its depth within r of its path in
 * this direction's frame); returns the cells newly removed (dry: only counts them). */
static long carve_op(vol_t *g, const dir_t *d, const machine_op_t *op, float *mt, int dry)
{
    long removed = 0;
    double r2 = op->radius * op->radius;
    double bx0 = INFINITY, bx1 = -INFINITY, by0 = INFINITY, by1 = -INFINITY;
    for (int k = 0; k < op->n_path; k++) {
        bx0 = fmin(bx0, op->path[2 * k]);
        bx1 = fmax(bx1, op->path[2 * k]);
        by0 = fmin(by0, op->path[2 * k + 1]);
        by1 = fmax(by1, op->path[2 * k + 1]);
    }
    /* only the columns within r of the path's box */
    int ux0 = (int)floor((bx0 - op->radius + d->Hx) / d->hx) - 1;
    int ux1 = (int)ceil((bx1 + op->radius + d->Hx) / d->hx) + 1;
    int uy0 = (int)floor((by0 - op->radius + d->Hy) / d->hy) - 1;
    int uy1 = (int)ceil((by1 + op->radius + d->Hy) / d->hy) + 1;
    ux0 = ux0 < 0 ? 0 : ux0;
    uy0 = uy0 < 0 ? 0 : uy0;
    ux1 = ux1 > d->nx ? d->nx : ux1;
    uy1 = uy1 > d->ny ? d->ny : uy1;
    for (int uy = uy0; uy < uy1; uy++) {
        double y = -d->Hy + (uy + 0.5) * d->hy;
        for (int ux = ux0; ux < ux1; ux++) {
            double x = -d->Hx + (ux + 0.5) * d->hx;
            double best = machine_path_dist2(op, x, y);
            if (best > r2)
                continue;
            int uz = d->nz - 1;
            for (; uz >= 0; uz--) {
                double z = -d->Hz + (uz + 0.5) * d->hz;
                if (z <= op->depth)
                    break;
                size_t vi = dir_vidx(g, d, ux, uy, uz);
                if (!g->gone[vi] && !g->part[vi])
                    removed++;
                if (!dry)
                    g->gone[vi] = 1;
            }
            if (dry)
                continue;
            /* this column's highest remaining material, for the next passes */
            float top = NEG;
            for (; uz >= 0 && top == NEG; uz--) {
                size_t vi = dir_vidx(g, d, ux, uy, uz);
                if (!g->part[vi] && !g->gone[vi])
                    top = (float)(-d->Hz + (uz + 1) * d->hz);
            }
            mt[(size_t)(uy + d->E) * d->NX + ux + d->E] = top;
        }
    }
    return removed;
}

/* Lanes over U, chained boustrophedon while the links stay in A; each chain becomes one or more
 * operations at depth z with tool `slot`. */
static int plan_pass(vol_t *g, const dir_t *d, const uint8_t *A, const uint8_t *U, double r, int slot,
                     double z, int n_path, double vmin_op, float *mt, oplist_t *out)
{
    int NX = d->NX, NY = d->NY, rc = 0;
    int ls = (int)floor(1.5 * r / d->hy);
    ls = ls < 1 ? 1 : ls;
    int cov = (int)floor(0.75 * r / d->hy);
    uint8_t *lane = cnc_calloc((size_t)NY, 1);
    lane_t *ln = NULL;
    double *verts = NULL;
    int nln = 0, capln = 0;
    if (!lane)
        return CNC_ENOMEM;
    int ymin = -1, ymax = -1;
    for (int Y = 0; Y < NY; Y++)
        for (int X = 0; X < NX; X++)
            if (U[(size_t)Y * NX + X]) {
                ymin = ymin < 0 ? Y : ymin;
                ymax = Y;
                break;
            }
    if (ymin < 0)
        goto done;
    for (int Y = ymin; Y <= ymax; Y += ls)
        lane[Y] = 1;
    lane[ymax] = 1;
    /* every U cell within `cov` rows of a lane through its column; add rows where it is not */
    for (int Y = ymin; Y <= ymax; Y++)
        for (int X = 0; X < NX; X++) {
            if (!U[(size_t)Y * NX + X])
                continue;
            int ok = 0;
            for (int dy = -cov; dy <= cov && !ok; dy++) {
                int Yy = Y + dy;
                ok = Yy >= 0 && Yy < NY && lane[Yy] && U[(size_t)Yy * NX + X];
            }
            if (!ok)
                lane[Y] = 1;
        }
    /* intervals: runs of A holding U cells, trimmed to their U cells */
    for (int Y = ymin; Y <= ymax; Y++) {
        if (!lane[Y])
            continue;
        const uint8_t *a = A + (size_t)Y * NX, *u = U + (size_t)Y * NX;
        for (int X = 0; X < NX;) {
            if (!a[X]) {
                X++;
                continue;
            }
            int f = -1, l = -1;
            while (X < NX && a[X]) {
                if (u[X]) {
                    f = f < 0 ? X : f;
                    l = X;
                }
                X++;
            }
            if (f < 0)
                continue;
            if (nln == capln) {
                capln = capln ? 2 * capln : 64;
                lane_t *nl = realloc(ln, (size_t)capln * sizeof *nl);
                if (!nl) {
                    rc = CNC_ENOMEM;
                    goto done;
                }
                ln = nl;
            }
            ln[nln++] = (lane_t){Y, f, l, 0};
        }
    }
    verts = cnc_calloc((size_t)(2 * nln + 2) * 2, sizeof *verts);
    if (!verts) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int start = 0; start < nln; start++) {
        if (ln[start].used)
            continue;
        int nv = 0, cur = start, fwd = 1;
        for (;;) {
            lane_t *c = &ln[cur];
            c->used = 1;
            int xa = fwd ? c->x0 : c->x1, xb = fwd ? c->x1 : c->x0;
            verts[2 * nv] = cell_x(d, xa);
            verts[2 * nv + 1] = cell_y(d, c->Y);
            nv++;
            if (xb != xa) {
                verts[2 * nv] = cell_x(d, xb);
                verts[2 * nv + 1] = cell_y(d, c->Y);
                nv++;
            }
            /* the nearest unused interval on a later lane that a straight link inside A reaches */
            int next = -1, nfwd = 1;
            double bd = INFINITY;
            for (int k = cur + 1; k < nln; k++) {
                lane_t *q = &ln[k];
                if (q->used || q->Y == c->Y)
                    continue;
                if ((q->Y - c->Y) * d->hy > bd || q->Y - c->Y > 2 * ls)
                    break; /* links only to the next lanes: a long one would rarely stay in A */
                for (int e = 0; e < 2; e++) {
                    int xq = e ? q->x1 : q->x0;
                    double dx = (xq - xb) * d->hx, dy = (q->Y - c->Y) * d->hy;
                    double dd = sqrt(dx * dx + dy * dy);
                    if (dd < bd && link_ok(d, A, xb, c->Y, xq, q->Y)) {
                        bd = dd;
                        next = k;
                        nfwd = !e;
                    }
                }
            }
            if (next < 0)
                break;
            cur = next;
            fwd = nfwd;
        }
        /* one operation per n_path vertices (consecutive ones share their end vertex) */
        for (int s0 = 0; s0 < nv;) {
            int cnt = nv - s0 < n_path ? nv - s0 : n_path;
            planned_t p;
            memset(&p, 0, sizeof p);
            p.op.type = MACHINE_OP_MILL;
            p.op.theta[0] = d->theta[0];
            p.op.theta[1] = d->theta[1];
            machine_op_update_rotation(&p.op);
            p.op.radius = r;
            p.op.depth = z;
            p.op.n_path = n_path;
            p.op.path = pad_path(verts + 2 * s0, cnt, n_path);
            p.slot = slot;
            if (!p.op.path) {
                rc = CNC_ENOMEM;
                goto done;
            }
            if (carve_op(g, d, &p.op, mt, 1) < vmin_op) { /* a sliver, or lanes over what
                                                            earlier passes took: not worth it */
                free(p.op.path);
            } else {
                p.value = carve_op(g, d, &p.op, mt, 0);
                if ((rc = push_op(out, &p)) < 0) {
                    free(p.op.path);
                    goto done;
                }
            }
            if (s0 + cnt >= nv)
                break;
            s0 += cnt - 1;
        }
    }
done:
    free(verts);
    free(ln);
    free(lane);
    return rc;
}

static int cmp_desc(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? 1 : (x > y ? -1 : 0);
}

/* Every pass of one direction: levels from the top down, mills largest first (rest machining). */
static int plan_direction(vol_t *g, const dir_t *d, const double *radii, const int *order,
                          int n_mills, double vmin, int n_path, oplist_t *out)
{
    size_t nc = (size_t)d->NX * d->NY;
    int rc = 0;
    float *ht = cnc_calloc(nc, sizeof *ht), *mt = cnc_calloc(nc, sizeof *mt);
    float *dm = cnc_calloc(nc, sizeof *dm), *du = cnc_calloc(nc, sizeof *du);
    float *dh_tool[64] = {0}, *dm_tool[64] = {0};
    uint8_t *A = cnc_calloc(nc, 1), *U = cnc_calloc(nc, 1);
    double *levels = cnc_calloc((size_t)d->nz + 2, sizeof *levels);
    long *lcount = cnc_calloc((size_t)d->nz + 2, sizeof *lcount);
    float *fl = cnc_calloc((size_t)d->nx * d->ny + 1, sizeof *fl);
    if (!ht || !mt || !dm || !du || !A || !U || !levels || !lcount || !fl) {
        rc = CNC_ENOMEM;
        goto done;
    }
    dir_floors(g, d, ht);
    dir_tops(g, d, 1, mt); /* kept up to date by carve_op */
    /* floor levels: the part's column floors, clustered within half a cell (each cluster's
     * highest, so that no column of it is cut below its floor), and "through" for the columns
     * it leaves empty */
    long nfl = 0, empty = 0;
    for (int uy = 0; uy < d->ny; uy++)
        for (int ux = 0; ux < d->nx; ux++) {
            float t = ht[(size_t)(uy + d->E) * d->NX + ux + d->E];
            if (t == NEG)
                empty++;
            else if (t < d->Hz - 0.5 * d->hz) /* else no cell centre above it to cut */
                fl[nfl++] = t;
        }
    qsort(fl, (size_t)nfl, sizeof *fl, cmp_fdesc);
    long minc = (long)fmax(4, 0.001 * d->nx * d->ny);
    int nl = 0;
    for (long i = 0; i < nfl && nl < d->nz;) {
        long j = i;
        while (j < nfl && fl[j] >= fl[i] - 0.5 * d->hz)
            j++;
        if (j - i >= minc) {
            levels[nl] = fl[i];
            lcount[nl++] = j - i;
        }
        i = j;
    }
    /* a curved face seen from the side is a staircase of small levels: keep the MAX_LEVELS
     * largest (flat faces, whose floors matter most), which also bounds the time */
    while (nl > MAX_LEVELS) {
        int w = 0;
        for (int k = 1; k < nl; k++)
            w = lcount[k] < lcount[w] ? k : w;
        memmove(levels + w, levels + w + 1, (size_t)(nl - w - 1) * sizeof *levels);
        memmove(lcount + w, lcount + w + 1, (size_t)(nl - w - 1) * sizeof *lcount);
        nl--;
    }
    if (empty)
        levels[nl++] = -d->Hz - 0.5 * d->hz;
    qsort(levels, (size_t)nl, sizeof *levels, cmp_desc);
    int version = 1; /* bumped whenever a pass removes material */
    int dm_version[64] = {0};
    for (int li = 0; li < nl; li++) {
        double z = levels[li], last_r = INFINITY, level_vol = 0;
        int level_version = 0;
        int used = 0;
        for (int oi = 0; oi < n_mills && used < 3; oi++) {
            int slot = order[oi];
            double r = radii[slot];
            if (used && r > 0.6 * last_r)
                continue;
            /* A: the tool sees no part above z, with a margin of 1.5 cells: a path point lies up
             * to 0.71 cells from the tool-centre cell it was planned on, and the part's surface
             * between column centres is bounded by the floors of the columns around it (0.71
             * cells more); its disk maxima of the
             * part's tops are computed once per tool, those of the material once per change */
            if (!dh_tool[oi]) {
                if (!(dh_tool[oi] = cnc_calloc(nc, sizeof(float)))) {
                    rc = CNC_ENOMEM;
                    goto done;
                }
                if ((rc = disk_max(ht, dh_tool[oi], d->NX, d->NY, d->hx, d->hy,
                                   r + 1.5 * fmax(d->hx, d->hy))) < 0)
                    goto done;
            }
            if (level_version != version) { /* all the material above z, whatever reaches it */
                level_vol = 0;
                for (size_t k = 0; k < nc; k++)
                    if (mt[k] > z)
                        level_vol += (mt[k] - z) / d->hz;
                level_version = version;
            }
            if (level_vol < vmin)
                break;
            const float *dh = dh_tool[oi];
            long na = 0;
            for (size_t k = 0; k < nc; k++)
                na += (A[k] = dh[k] <= z + 1e-9);
            if (!na)
                continue;
            if (!dm_tool[oi] && !(dm_tool[oi] = cnc_calloc(nc, sizeof(float)))) {
                rc = CNC_ENOMEM;
                goto done;
            }
            if (dm_version[oi] != version) {
                if ((rc = square_max(mt, dm_tool[oi], d->NX, d->NY, d->hx, d->hy, r)) < 0)
                    goto done;
                dm_version[oi] = version;
            }
            const float *dmt = dm_tool[oi];
            long nu = 0;
            for (size_t k = 0; k < nc; k++) {
                U[k] = A[k] && dmt[k] > z + 0.5 * d->hz;
                du[k] = U[k] ? 1.0f : 0.0f;
                nu += U[k];
            }
            if (!nu)
                continue;
            /* what the pass could take: material above z within r of U */
            if ((rc = square_max(du, dm, d->NX, d->NY, d->hx, d->hy, r)) < 0)
                goto done;
            double vol = 0;
            for (size_t k = 0; k < nc; k++)
                if (dm[k] > 0.5f && mt[k] > z)
                    vol += (mt[k] - z) / d->hz;
            if (vol < vmin)
                continue;
            if ((rc = plan_pass(g, d, A, U, r, slot, z, n_path, 0.25 * vmin, mt, out)) < 0)
                goto done;
            version++;
            used++;
            last_r = r;
        }
    }
done:
    for (int k = 0; k < 64; k++) {
        free(dh_tool[k]);
        free(dm_tool[k]);
    }
    free(ht);
    free(mt);
    free(dm);
    free(du);
    free(A);
    free(U);
    free(levels);
    free(lcount);
    free(fl);
    return rc;
}

static const double *g_val_key;
static int cmp_value(const void *a, const void *b)
{
    int i = *(const int *)a, j = *(const int *)b;
    double x = g_val_key[i], y = g_val_key[j];
    return x < y ? 1 : (x > y ? -1 : (i - j));
}
static int cmp_int(const void *a, const void *b)
{
    return *(const int *)a - *(const int *)b;
}

int rough_plan(const mesh_t *part_unit, const double half[3], const double *mill_radii,
               int n_mills, const rough_opts_t *o, int n_path, machine_op_t **ops_out,
               int **slots_out, int *n_out)
{
    *ops_out = NULL;
    *slots_out = NULL;
    *n_out = 0;
    CNC_CHECK(o->cells >= 8 && o->cells <= VOXEL_MAX_N, CNC_EINVAL,
              "rough: --rough-cells %d must be in 8..%d", o->cells, VOXEL_MAX_N);
    CNC_CHECK(n_path >= 2 && n_mills >= 1, CNC_EINVAL, "rough: needs mills and n_path >= 2");
    vol_t g;
    memset(&g, 0, sizeof g);
    double side = 2 * fmax(half[0], fmax(half[1], half[2])), hh = side / o->cells;
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        g.n[a] = (int)lround(2 * half[a] / hh);
        g.n[a] = g.n[a] < 1 ? 1 : g.n[a];
        g.h[a] = 2 * half[a] / g.n[a];
        g.half[a] = half[a];
        lo[a] = -half[a];
        hi[a] = half[a];
    }
    grid_t gr;
    int rc = grid_init(&gr, lo, hi, g.n);
    if (rc < 0)
        return rc;
    size_t nv = grid_count(&gr);
    g.part = cnc_calloc(nv, 1);
    g.gone = cnc_calloc(nv, 1);
    g.mesh = part_unit;
    int order[64];
    oplist_t L = {0};
    double *val = NULL;
    int *idx = NULL;
    if (!g.part || !g.gone) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = voxel_inside(part_unit, &gr, g.part)) < 0)
        goto done;
    n_mills = n_mills > 64 ? 64 : n_mills;
    double rmax = 0;
    for (int i = 0; i < n_mills; i++) { /* mills by radius, largest first */
        order[i] = i;
        rmax = fmax(rmax, mill_radii[i]);
    }
    for (int i = 1; i < n_mills; i++)
        for (int j = i; j > 0 && mill_radii[order[j]] > mill_radii[order[j - 1]]; j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    /* top first, then the four sides, then the bottom (Rot = Ry(θy) Rx(θx), machine.h) */
    static const double dirs[6][2] = {{0, 0},         {0, -M_PI / 2}, {0, M_PI / 2},
                                      {M_PI / 2, 0},  {-M_PI / 2, 0}, {M_PI, 0}};
    int nd = o->rotations ? 6 : 1;
    double vmin = o->min_volume * (double)nv;
    for (int k = 0; k < nd; k++) {
        dir_t d;
        if ((rc = dir_init(&d, &g, dirs[k][0], dirs[k][1], rmax + 2 * hh)) < 0)
            goto done;
        if ((rc = plan_direction(&g, &d, mill_radii, order, n_mills, vmin, n_path, &L)) < 0)
            goto done;
    }
    /* keep the max_ops that removed the most, in the order they were planned */
    int keep = L.n < o->max_ops ? L.n : o->max_ops;
    val = cnc_calloc((size_t)L.n + 1, sizeof *val);
    idx = cnc_calloc((size_t)L.n + 1, sizeof *idx);
    machine_op_t *ops = cnc_calloc((size_t)keep + 1, sizeof *ops);
    int *slots = cnc_calloc((size_t)keep + 1, sizeof *slots);
    if (!val || !idx || !ops || !slots) {
        free(ops);
        free(slots);
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int i = 0; i < L.n; i++) {
        val[i] = (double)L.v[i].value;
        idx[i] = i;
    }
    g_val_key = val;
    qsort(idx, (size_t)L.n, sizeof *idx, cmp_value);
    qsort(idx, (size_t)keep, sizeof *idx, cmp_int);
    for (int i = 0; i < keep; i++) {
        ops[i] = L.v[idx[i]].op;
        slots[i] = L.v[idx[i]].slot;
        L.v[idx[i]].op.path = NULL;
    }
    *ops_out = ops;
    *slots_out = slots;
    *n_out = keep;
done:
    for (int i = 0; i < L.n; i++)
        free(L.v[i].op.path);
    free(L.v);
    free(val);
    free(idx);
    free(g.part);
    free(g.gone);
    return rc;
}
