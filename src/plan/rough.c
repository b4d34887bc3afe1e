/* rough.c — the classical roughing plan that warm-starts the training stage (rough.h). */
#include "plan/rough.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/voxel.h"
#include "workcell/workcell.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define NEG (-1e30f)
/* no NaN here: a plain max, which the compiler keeps inline (fmaxf is a libm call) */
#define FMAX(a, b) ((a) > (b) ? (a) : (b))
#define MAX_LEVELS 16 /* floor levels per direction */
#define ROUGH_REACH_LEVELS 8 /* levels at the tools' depth limits a direction (add_reach_levels) */

void rough_opts_default(rough_opts_t *o)
{
    memset(o, 0, sizeof *o); /* every field not set here is off */
    o->cells = 256;
    o->max_ops = 30;
    o->rotations = 1;
    o->min_volume = 2e-4;
    o->walks = 1;
    o->edge_lanes = 1;
    o->tools = NULL;
    o->fixture = NULL;
    o->deadline = 0;
    o->report = NULL;
}

const char *rough_dir_name(int k)
{
    static const char *n[6] = {"top", "-x side", "+x side", "+y side", "-y side", "bottom"};
    return k >= 0 && k < 6 ? n[k] : "?";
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
    /* the set-up (rough_fixture_t): floor_axis = the machine axis along the set-up's z (2: the
     * tool tip's level is bounded; 0, 1: the centre's coordinate), floor_sign its sign */
    int fix, floor_axis, floor_sign, n_box;
    double floor;
    double box_lo[ROUGH_MAX_BOXES][3], box_hi[ROUGH_MAX_BOXES][3]; /* machine frame */
} dir_t;

typedef struct {
    machine_op_t op;
    int slot;
    int dir;    /* its direction (k of rough_plan's dirs) */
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

static int dir_init(dir_t *d, const vol_t *g, double tx, double ty, double rmax,
                    const rough_fixture_t *fx, int setup)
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
    d->fix = fx && fx->use;
    d->n_box = 0;
    if (!d->fix)
        return 0;
    /* set-up frame -> machine frame: M = R Rs^T, an axis permutation with signs */
    const double *Rs = fx->Rs[setup];
    double M[9];
    for (int m = 0; m < 3; m++)
        for (int a = 0; a < 3; a++) {
            M[3 * m + a] = 0;
            for (int b = 0; b < 3; b++)
                M[3 * m + a] += R[3 * m + b] * Rs[3 * a + b];
        }
    int ax[3], sg[3];
    for (int m = 0; m < 3; m++)
        for (int a = 0; a < 3; a++)
            if (fabs(M[3 * m + a]) > 0.5) {
                ax[m] = a;
                sg[m] = M[3 * m + a] > 0 ? 1 : -1;
                if (a == 2) {
                    d->floor_axis = m;
                    d->floor_sign = sg[m];
                }
            }
    d->floor = fx->floor_z[setup];
    if (d->floor_axis == 2 && d->floor_sign < 0)
        return cnc_error_set(CNC_EINVAL, "rough: direction (%g, %g) points up in its set-up", tx,
                             ty);
    for (int b = 0; b < fx->n_box[setup] && b < ROUGH_MAX_BOXES; b++) {
        for (int m = 0; m < 3; m++) {
            double lo = sg[m] * fx->box_lo[setup][b][ax[m]], hi = sg[m] * fx->box_hi[setup][b][ax[m]];
            d->box_lo[d->n_box][m] = fmin(lo, hi);
            d->box_hi[d->n_box][m] = fmax(lo, hi);
        }
        d->n_box++;
    }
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

#define EDT_INF 1e30

/* Scratch of the distance transform. */
typedef struct {
    double *f, *o, *z, *tmp;
    int *v;
} edt_ws_t;

static int edt_ws_new(edt_ws_t *w, int NX, int NY)
{
    int n = NX > NY ? NX : NY;
    w->f = cnc_calloc((size_t)n, sizeof *w->f);
    w->o = cnc_calloc((size_t)n, sizeof *w->o);
    w->z = cnc_calloc((size_t)n + 1, sizeof *w->z);
    w->v = cnc_calloc((size_t)n, sizeof *w->v);
    w->tmp = cnc_calloc((size_t)NX * NY, sizeof *w->tmp);
    return w->f && w->o && w->z && w->v && w->tmp ? 0 : CNC_ENOMEM;
}

static void edt_ws_free(edt_ws_t *w)
{
    free(w->f);
    free(w->o);
    free(w->z);
    free(w->v);
    free(w->tmp);
}

/* The lower envelope of the parabolas f[p] + h^2 (x - p)^2 at x = 0..n-1 (Felzenszwalb and
 * Huttenlocher): the 1-D squared distance transform. Cells at EDT_INF add no parabola. */
static void dt1d(const double *f, double *out, int n, double h, int *v, double *z)
{
    int k = -1;
    double h2 = h * h;
    for (int q = 0; q < n; q++) {
        if (f[q] >= EDT_INF)
            continue;
        double fq = f[q] + h2 * (double)q * q;
        while (k >= 0) {
            int p = v[k];
            double sx = (fq - (f[p] + h2 * (double)p * p)) / (2 * h2 * (q - p));
            if (sx <= z[k]) {
                k--;
                continue;
            }
            v[++k] = q;
            z[k] = sx;
            break;
        }
        if (k < 0) {
            k = 0;
            v[0] = q;
            z[0] = -INFINITY;
        }
    }
    if (k < 0) {
        for (int q = 0; q < n; q++)
            out[q] = EDT_INF;
        return;
    }
    z[k + 1] = INFINITY;
    for (int q = 0, j = 0; q < n; q++) {
        while (z[j + 1] < q)
            j++;
        double dq = (q - v[j]) * h;
        out[q] = dq * dq + f[v[j]];
    }
}

/* d2 = the squared distance (cell size hx, hy) from every cell centre to the nearest centre of
 * a cell with obs set (EDT_INF if none): exact, in O(cells) whatever the distances. */
static void edt(const uint8_t *obs, double *d2, int NX, int NY, double hx, double hy, edt_ws_t *w)
{
    for (int Y = 0; Y < NY; Y++) {
        for (int X = 0; X < NX; X++)
            w->f[X] = obs[(size_t)Y * NX + X] ? 0 : EDT_INF;
        dt1d(w->f, w->tmp + (size_t)Y * NX, NX, hx, w->v, w->z);
    }
    for (int X = 0; X < NX; X++) {
        for (int Y = 0; Y < NY; Y++)
            w->f[Y] = w->tmp[(size_t)Y * NX + X];
        dt1d(w->f, w->o, NY, hy, w->v, w->z);
        for (int Y = 0; Y < NY; Y++)
            d2[(size_t)Y * NX + X] = fmin(w->o[Y], EDT_INF);
    }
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
    int a0, a1; /* the run of A (safe centres) the interval lies in */
} lane_t;

/* A lone safe centre: one cell, its run of A no longer (plan_pass emits no chain of it alone). */
static int lane_lone(const lane_t *c) { return c->x0 == c->x1 && c->a0 == c->a1; }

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

/* The columns [c[0], c[1]) x [c[2], c[3]) of direction d that may lie within `margin` of op's
 * path (its box, a cell wider on each side, clipped to the stock). */
static void path_cols(const dir_t *d, const machine_op_t *op, double margin, int c[4])
{
    double lo[2], hi[2];
    machine_op_path_box(op, margin, lo, hi);
    c[0] = (int)floor((lo[0] + d->Hx) / d->hx) - 1;
    c[1] = (int)ceil((hi[0] + d->Hx) / d->hx) + 1;
    c[2] = (int)floor((lo[1] + d->Hy) / d->hy) - 1;
    c[3] = (int)ceil((hi[1] + d->Hy) / d->hy) + 1;
    c[0] = c[0] < 0 ? 0 : c[0];
    c[2] = c[2] < 0 ? 0 : c[2];
    c[1] = c[1] > d->nx ? d->nx : c[1];
    c[3] = c[3] > d->ny ? d->ny : c[3];
}

/* Remove what op takes from the part grid (cell centres above its depth within r of its path in
 * this direction's frame); returns the cells newly removed (dry: only counts them). */
static long carve_op(vol_t *g, const dir_t *d, const machine_op_t *op, float *mt, int dry)
{
    long removed = 0;
    double r2 = op->radius * op->radius;
    /* only the columns within r of the path's box */
    int cb[4];
    path_cols(d, op, op->radius, cb);
    const int ux0 = cb[0], ux1 = cb[1], uy0 = cb[2], uy1 = cb[3];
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

#define WALK_MIN_SECTION 0.05

static int cmp_int_asc(const void *a, const void *b)
{
    const int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* A chain's vertices (nv tool centres, one continuous cut) as milling operations of at most
 * n_path vertices, consecutive ones sharing their end vertex; a piece that removes less than
 * vmin_op (a sliver, or lanes over what earlier passes took) is not worth an operation. */
static int emit_chain(vol_t *g, const dir_t *d, const double *verts, int nv, double r, int slot,
                      double z, int n_path, double vmin_op, float *mt, oplist_t *out)
{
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
        if (!p.op.path)
            return CNC_ENOMEM;
        if (carve_op(g, d, &p.op, mt, 1) < vmin_op) {
            free(p.op.path);
        } else {
            p.value = carve_op(g, d, &p.op, mt, 0);
            int rc = push_op(out, &p);
            if (rc < 0) {
                free(p.op.path);
                return rc;
            }
        }
        if (s0 + cnt >= nv)
            break;
        s0 += cnt - 1;
    }
    return 0;
}


#define LANE_GAP_R 4.0
/* The next lane interval of row a (safe centres) / u (needed cells) from *X on: within a run of A,
 * from a needed cell to the last one before a stretch of more than `gap` cells that need none
 * (a lane across what earlier passes cleared would feed through air: two intervals, chained
 * apart). *f, *l: the interval; *r0, *r1: the run of A it lies in. 0 when there is none. */
static int next_interval(const uint8_t *a, const uint8_t *u, int NX, int gap, int *X, int *f,
                         int *l, int *r0, int *r1)
{
    while (*X < NX) {
        if (!a[*X]) {
            (*X)++;
            continue;
        }
        int x = *X, run0 = x;
        while (run0 > 0 && a[run0 - 1])
            run0--;
        int ff = -1, ll = -1;
        while (x < NX && a[x]) {
            if (u[x]) {
                if (ff >= 0 && x - ll > gap + 1)
                    break; /* a long stretch without need: the interval ends at ll */
                ff = ff < 0 ? x : ff;
                ll = x;
            }
            x++;
        }
        int run1 = x;
        while (run1 < NX && a[run1])
            run1++;
        *X = x;
        if (ff < 0)
            continue;
        *f = ff, *l = ll, *r0 = run0, *r1 = run1 - 1;
        return 1;
    }
    return 0;
}

/* The lane cells (rows with lane[] set: within each run of A, the cells from its first needed
 * cell to its last) as a mask. */
static void lane_mask(const dir_t *d, const uint8_t *A, const uint8_t *lane, const uint8_t *need,
                      int gap, uint8_t *mask)
{
    const int NX = d->NX, NY = d->NY;
    memset(mask, 0, (size_t)NX * NY);
    for (int Y = 0; Y < NY; Y++) {
        if (!lane[Y])
            continue;
        const uint8_t *a = A + (size_t)Y * NX, *u = need + (size_t)Y * NX;
        int X = 0, f, l, r0, r1;
        while (next_interval(a, u, NX, gap, &X, &f, &l, &r0, &r1))
            for (int k = f; k <= l; k++)
                mask[(size_t)Y * NX + k] = 1;
    }
}

/* plan_pass's coverage of the material (see there): adds lane rows and needed cells. */
static int lanes_reach(const dir_t *d, const uint8_t *A, const uint8_t *U, const float *mt,
                       double z, double r, int gap, uint8_t *lane, uint8_t *need)
{
    const int NX = d->NX, NY = d->NY;
    const size_t nc = (size_t)NX * NY;
    uint8_t *mask = cnc_calloc(nc, 1);
    double *d2l = cnc_calloc(nc, sizeof *d2l), *d2u = cnc_calloc(nc, sizeof *d2u);
    int rc = 0;
    if (!mask || !d2l || !d2u) {
        rc = CNC_ENOMEM;
        goto out;
    }
    lane_mask(d, A, lane, need, gap, mask);
    if ((rc = rough_sq_distance(mask, d2l, NX, NY, d->hx, d->hy)) < 0 ||
        (rc = rough_sq_distance(U, d2u, NX, NY, d->hx, d->hy)) < 0)
        goto out;
    const double r2 = r * r;
    const int wx = (int)ceil(r / d->hx), wy = (int)ceil(r / d->hy);
    for (int Y = 0; Y < NY; Y++)
        for (int X = 0; X < NX; X++) {
            const size_t k = (size_t)Y * NX + X;
            if (!(mt[k] > z + 0.5 * d->hz) || !(d2u[k] <= r2) || d2l[k] <= r2)
                continue;
            /* the nearest safe centre within r on a lane already there (usually its interval
             * reaches a little farther; beyond `gap` of it, or in another run of A, it is an
             * interval of its own), else the nearest U centre, a lane through it */
            int bx = -1, by = -1;
            for (int pass = 0; pass < 2 && bx < 0; pass++) {
                double bd = INFINITY;
                for (int y = Y - wy; y <= Y + wy; y++)
                    for (int x = X - wx; x <= X + wx; x++) {
                        if (y < 0 || y >= NY || x < 0 || x >= NX)
                            continue;
                        const size_t q = (size_t)y * NX + x;
                        if (pass == 0 ? !(lane[y] && A[q]) : !U[q])
                            continue;
                        const double dx = (x - X) * d->hx, dy = (y - Y) * d->hy;
                        const double dd = dx * dx + dy * dy;
                        if (dd <= r2 && dd < bd)
                            bd = dd, bx = x, by = y;
                    }
            }
            if (bx < 0)
                continue; /* d2u says there is one; rounding at the window's edge */
            lane[by] = 1;
            need[(size_t)by * NX + bx] = 1;
            /* what that centre covers */
            for (int y = by - wy; y <= by + wy; y++)
                for (int x = bx - wx; x <= bx + wx; x++) {
                    if (y < 0 || y >= NY || x < 0 || x >= NX)
                        continue;
                    const double dx = (x - bx) * d->hx, dy = (y - by) * d->hy;
                    double *q = &d2l[(size_t)y * NX + x];
                    *q = fmin(*q, dx * dx + dy * dy);
                }
        }
out:
    free(mask);
    free(d2l);
    free(d2u);
    return rc;
}

/* Lanes over U, chained boustrophedon while the links stay in A; each chain becomes one or more
 * operations at depth z with tool `slot`. */
static int plan_pass(vol_t *g, const dir_t *d, const uint8_t *A, const uint8_t *U, double r, int slot,
                     double z, int n_path, double vmin_op, int walks, int edge_lanes, float *mt,
                     oplist_t *out)
{
    int NX = d->NX, NY = d->NY, rc = 0;
    int ls = (int)floor(1.5 * r / d->hy);
    ls = ls < 1 ? 1 : ls;
    int cov = (int)floor(0.75 * r / d->hy);
    /* a lane is split where LANE_GAP_R radii of it would need nothing */
    const int gap = (int)ceil(LANE_GAP_R * r / d->hx);
    uint8_t *lane = cnc_calloc((size_t)NY, 1), *need = NULL;
    lane_t *ln = NULL;
    double *verts = NULL, *svert = NULL;
    int *chain = NULL, *side_v = NULL, *side_n = NULL;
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
    /* Every U cell is cut from a lane within `cov` rows (0.75 r: the disk covers its centre)
     * that passes through its column: need[] marks the lane cells that must be on a lane's
     * interval. A lane row whose cell there is a safe centre (A) takes it, so that a lane
     * reaches past its own row's U cells to the ends of its neighbours' (a ragged edge, a
     * wedge); trimming the lanes to their own rows' U cells added a lane at every row along a
     * slanted edge: lanes a cell apart. */
    need = cnc_calloc((size_t)NX * NY, 1);
    if (!need) {
        rc = CNC_ENOMEM;
        goto done;
    }
    /* First the regular lanes (1.5 r apart) take what they can; then a cell none of them can
     * take goes to the nearest lane row added so far, or adds its own row. Added in one pass,
     * a row added for a few cells past a slanted edge took its next row's cells along the whole
     * lane, and the next row's its own: full lanes a cell apart over what the regular lane had
     * cut (nist_ctc_01: 50 mm rows of a 25 mm cutter through air, 0.39 mm apart). */
    uint8_t *took = cnc_calloc((size_t)NX * NY + NY, 1);
    if (!took) {
        rc = CNC_ENOMEM;
        goto done;
    }
    uint8_t *lane0 = took + (size_t)NX * NY;
    memcpy(lane0, lane, (size_t)NY);
    for (int pass = 0; pass < 2; pass++)
        for (int Y = ymin; Y <= ymax; Y++)
            for (int X = 0; X < NX; X++) {
                const size_t k = (size_t)Y * NX + X;
                if (!U[k] || took[k])
                    continue;
                const uint8_t *ln_ok = pass ? lane : lane0;
                int best = -1;
                for (int dy = 0; dy <= cov && best < 0; dy++)
                    for (int sg = -1; sg <= 1 && best < 0; sg += 2) {
                        const int Yy = Y + sg * dy;
                        if (Yy >= 0 && Yy < NY && ln_ok[Yy] && A[(size_t)Yy * NX + X])
                            best = Yy;
                    }
                if (best < 0 && pass == 0)
                    continue;
                if (best < 0)
                    lane[best = Y] = 1; /* U lies in A */
                need[(size_t)best * NX + X] = 1;
                took[k] = 1;
            }
    free(took);
    /* The lanes must reach the material, not only the centres: every cell whose material lies
     * above z within r of a centre of U (what this pass could cut) must lie within r of a lane's
     * interval. Where one does not, a lane reaches out to the nearest safe centre within r on
     * its row, or where no lane can, the U centre nearest it joins the lanes (its row a lane,
     * the cell needed); the disk about it counts as covered from then on. */
    if ((rc = lanes_reach(d, A, U, mt, z, r, gap, lane, need)) < 0)
        goto done;
    /* intervals: runs of A holding needed cells, trimmed to them */
    for (int Y = ymin; Y <= ymax; Y++) {
        if (!lane[Y])
            continue;
        const uint8_t *a = A + (size_t)Y * NX, *u = need + (size_t)Y * NX;
        int X = 0, f, l, run0, run1;
        while (next_interval(a, u, NX, gap, &X, &f, &l, &run0, &run1)) {
            if (nln == capln) {
                capln = capln ? 2 * capln : 64;
                lane_t *nl = realloc(ln, (size_t)capln * sizeof *nl);
                if (!nl) {
                    rc = CNC_ENOMEM;
                    goto done;
                }
                ln = nl;
            }
            ln[nln++] = (lane_t){Y, f, l, 0, run0, run1};
        }
    }
    /* A lane on the first or last row that cuts nothing the other lanes' intervals do not
     * (every cell of material above z within r of it lies within r of another interval: the
     * first row lies where a centre first reaches material, a radius out along an open edge,
     * and nicks a sliver that the next lane, 1.5 r on, cuts too) is left out. A lone safe
     * centre (one cell, its run of A no longer) is not counted on: a chain of it alone is not
     * emitted. As for every chain, emit_chain may still drop a remaining one that removes less
     * than vmin_op. */
    if (edge_lanes && nln > 1) {
        const size_t nc = (size_t)NX * NY;
        uint8_t *mk = cnc_calloc(nc, 1);
        double *dd = cnc_calloc(nc, sizeof *dd);
        if (!mk || !dd) {
            free(mk);
            free(dd);
            rc = CNC_ENOMEM;
            goto done;
        }
        for (int i = 0; i < nln; i++)
            if (!lane_lone(&ln[i]))
                for (int x = ln[i].x0; x <= ln[i].x1; x++)
                    mk[(size_t)ln[i].Y * NX + x] = 1;
        const double r2 = r * r;
        const int wx = (int)ceil(r / d->hx), wy = (int)ceil(r / d->hy);
        for (int i = 0; i < nln && rc == 0; i++) {
            if ((ln[i].Y != ymin && ln[i].Y != ymax) || lane_lone(&ln[i]))
                continue;
            for (int x = ln[i].x0; x <= ln[i].x1; x++)
                mk[(size_t)ln[i].Y * NX + x] = 0;
            if ((rc = rough_sq_distance(mk, dd, NX, NY, d->hx, d->hy)) < 0)
                break;
            int alone = 0;
            for (int y = ln[i].Y - wy; y <= ln[i].Y + wy && !alone; y++)
                for (int x = ln[i].x0 - wx; x <= ln[i].x1 + wx && !alone; x++) {
                    if (y < 0 || y >= NY || x < 0 || x >= NX)
                        continue;
                    const size_t k = (size_t)y * NX + x;
                    if (!(mt[k] > z + 0.5 * d->hz))
                        continue;
                    const double ex = x < ln[i].x0 ? (ln[i].x0 - x) * d->hx
                                      : x > ln[i].x1 ? (x - ln[i].x1) * d->hx : 0;
                    const double ey = (y - ln[i].Y) * d->hy;
                    /* the safe side of both roundings: within r of it, not within r of another */
                    alone = ex * ex + ey * ey <= r2 * (1 + 1e-9) && !(dd[k] <= r2 * (1 - 1e-9));
                }
            if (alone)
                for (int x = ln[i].x0; x <= ln[i].x1; x++)
                    mk[(size_t)ln[i].Y * NX + x] = 1;
            else
                ln[i].used = 1; /* left out: the chains skip it */
        }
        free(mk);
        free(dd);
        if (rc < 0)
            goto done;
    }
    /* room for a chain (two points a lane) */
    verts = cnc_calloc((size_t)(2 * nln + 2) * 2, sizeof *verts);
    svert = cnc_calloc((size_t)(2 * nln + 2) * 2, sizeof *svert);
    chain = cnc_calloc((size_t)nln + 1, sizeof *chain);
    side_v = cnc_calloc((size_t)(4 * nln + 4) * 2, sizeof *side_v); /* ends and corners */
    side_n = cnc_calloc((size_t)(2 * nln + 2), sizeof *side_n);
    if (!verts || !svert || !chain || !side_v || !side_n) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int start = 0; start < nln; start++) {
        if (ln[start].used)
            continue;
        int nv = 0, cur = start, fwd = 1, nch = 0;
        for (;;) {
            lane_t *c = &ln[cur];
            c->used = 1;
            chain[nch++] = cur;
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
        /* A chain of one point is an end mill plunging straight down, which the post cannot
         * ramp (docs/posts.md "Entry moves"): grow it along its row inside A (safe centres) to
         * a tool radius, or as far as A goes, so that the cut has a line to ramp along; a lone
         * safe centre (a bore the tool's own size) is left to a smaller tool or to the hole
         * stage's helix (rough_holes.c). */
        if (nv == 1) {
            const lane_t *c = &ln[start];
            int f = c->x0, l = c->x1;
            const int want = (int)ceil(r / d->hx);
            while (l - f < want && (f > c->a0 || l < c->a1)) {
                if (f > c->a0)
                    f--;
                if (l - f < want && l < c->a1)
                    l++;
            }
            if (l == f)
                continue;
            verts[0] = cell_x(d, f), verts[1] = cell_y(d, c->Y);
            verts[2] = cell_x(d, l), verts[3] = cell_y(d, c->Y);
            nv = 2;
        }
        /* Zig-zag links join each pair of neighbouring lanes at one end only, so at the other
         * end the lanes' round ends leave cusps against a wall (a 25 mm cutter on lanes 1.5 r
         * apart leaves 4 mm), which a smaller tool then had to clear at its own depth of cut.
         * Walk each side of the chain along its lanes' ends (a contour of the lanes' region,
         * where straight moves between the ends stay inside A), each side an operation of its
         * own after the chain, kept where it removes enough for its length. Stretches over
         * space already cut cost little: the post cuts against the rest stock. */
        int ns_tot = 0;
        if (walks && nch >= 2) {
            qsort(chain, (size_t)nch, sizeof *chain, cmp_int_asc); /* lanes are in Y order */
            /* a walk is worth it where two neighbouring lanes' round ends leave a cusp
             * r - sqrt(r^2 - (dy/2)^2) higher than a cell, on lanes at least a diameter long
             * (a strip narrower than that is walked by its own chain) */
            const double cusp_min = fmax(d->hx, d->hy);
            int used = 0; /* points of side_v in the walks so far */
            for (int side = 0; side < 2; side++) {
                int m = 0, worth = 0;
                for (int q = 0; q <= nch; q++) {
                    int *sv = side_v + 2 * used;
                    const lane_t *c = q < nch ? &ln[chain[q]] : NULL;
                    const int X = c ? (side ? c->x1 : c->x0) : 0;
                    const int py0 = m > 0 ? sv[2 * m - 1] : 0; /* the previous lane's row */
                    int ok = c && m > 0 && c->Y - py0 <= 2 * ls;
                    if (ok && !link_ok(d, A, sv[2 * m - 2], sv[2 * m - 1], X, c->Y)) {
                        /* round a corner of A (a wall's end, where the lanes beyond the stock
                         * come closer): along one lane's row to the other's end, then across */
                        const int px = sv[2 * m - 2], py = sv[2 * m - 1];
                        ok = 0;
                        for (int e2 = 0; e2 < 2 && !ok; e2++) {
                            const int cx = e2 ? px : X, cy = e2 ? c->Y : py;
                            if (link_ok(d, A, px, py, cx, cy) && link_ok(d, A, cx, cy, X, c->Y)) {
                                sv[2 * m] = cx, sv[2 * m + 1] = cy;
                                m++;
                                ok = 1;
                            }
                        }
                    }
                    if (m > 0 && !ok) {
                        if (m >= 2 && worth)
                            side_n[ns_tot++] = m, used += m;
                        m = 0, worth = 0;
                        sv = side_v + 2 * used;
                    }
                    if (!c)
                        break;
                    if (m > 0 && (c->x1 - c->x0) * d->hx >= 2 * r) {
                        /* from the previous lane's row, not a corner's just added */
                        const double h2 = 0.5 * (c->Y - py0) * d->hy;
                        worth |= (h2 < r ? r - sqrt(r * r - h2 * h2) : r) > cusp_min;
                    }
                    sv[2 * m] = X, sv[2 * m + 1] = c->Y;
                    m++;
                }
            }
        }
        if ((rc = emit_chain(g, d, verts, nv, r, slot, z, n_path, vmin_op, mt, out)) < 0)
            goto done;
        for (int w = 0, off = 0; w < ns_tot; off += side_n[w], w++) {
            const int m = side_n[w];
            if (m < 2)
                continue;
            for (int q = 0; q < m; q++) {
                svert[2 * q] = cell_x(d, side_v[2 * (off + q)]);
                svert[2 * q + 1] = cell_y(d, side_v[2 * (off + q) + 1]);
            }
            /* worth its passes only where it removes, on average, a cross-section of at
             * least WALK_MIN_SECTION r^2 along its length (the cusps, not a cell's sliver
             * along lane ends in open space or in what a smaller tool cuts anyway) */
            double len = 0;
            for (int q = 1; q < m; q++)
                len += hypot(svert[2 * q] - svert[2 * q - 2], svert[2 * q + 1] - svert[2 * q - 1]);
            const double vmin_walk =
                fmax(vmin_op, WALK_MIN_SECTION * r * r * len / (d->hx * d->hy * d->hz));
            if ((rc = emit_chain(g, d, svert, m, r, slot, z, n_path, vmin_walk, mt, out)) < 0)
                goto done;
        }
    }
done:
    free(verts);
    free(svert);
    free(chain);
    free(side_v);
    free(side_n);
    free(ln);
    free(lane);
    free(need);
    return rc;
}

static int cmp_desc(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? 1 : (x > y ? -1 : 0);
}

/* What plan_direction needs beyond the direction: the tools, the budget, the report. */
typedef struct {
    const rough_tool_t *tools; /* n_mills, as radii */
    const int *order;
    int n_mills, n_path, kdir, walks, edge_lanes;
    int phase;                 /* 0: the direction's floor levels; 1: its reach levels */
    double vmin, r_small, deadline;
    uint8_t *reach;            /* per part-grid cell: directions whose tools could not reach it */
    int timed_out;
    int levels_done, levels_total;
    double left_depth;
} pdctx_t;

static int past_deadline(pdctx_t *cx)
{
    if (cx->deadline > 0 && cnc_now() > cx->deadline)
        cx->timed_out = 1;
    return cx->timed_out;
}

/* The tool-centre cell's coordinate along machine axis m (0 x, 1 y). */
static double cell_c(const dir_t *d, int m, int X, int Y)
{
    return m == 0 ? cell_x(d, X) : cell_y(d, Y);
}

/* Clear A where the assembly of tool t, its tip at level z, would meet the fixture or the table
 * (keep-out boxes: any segment, the flutes included, whose height range overlaps a box and
 * whose disk, widened by `mg`, meets the box's rectangle) or put its cutter below the set-up's
 * floor. */
static void fixture_mask(const dir_t *d, const rough_tool_t *t, double z, double mg, uint8_t *A)
{
    if (!d->fix)
        return;
    int NX = d->NX, NY = d->NY;
    if (d->floor_axis < 2) { /* a side direction: the cutter's lowest point above the floor */
        for (int Y = 0; Y < NY; Y++)
            for (int X = 0; X < NX; X++)
                if (d->floor_sign * cell_c(d, d->floor_axis, X, Y) - t->radius - mg < d->floor)
                    A[(size_t)Y * NX + X] = 0;
    }
    for (int b = 0; b < d->n_box; b++) {
        const double *lo = d->box_lo[b], *hi = d->box_hi[b];
        for (int sgi = -1; sgi < t->n_seg; sgi++) {
            double z0 = sgi < 0 ? 0 : t->seg_z0[sgi];
            double z1 = sgi < 0 ? (t->n_seg ? t->seg_z0[0] : 1e30) : t->seg_z1[sgi];
            double r = (sgi < 0 ? t->radius : t->seg_r[sgi]) + mg;
            if (!(z + z0 < hi[2] - 1e-9 && z + z1 > lo[2] + 1e-9))
                continue;
            int X0 = (int)floor((lo[0] - r + d->Hx) / d->hx - 0.5) + d->E - 1;
            int X1 = (int)ceil((hi[0] + r + d->Hx) / d->hx - 0.5) + d->E + 1;
            int Y0 = (int)floor((lo[1] - r + d->Hy) / d->hy - 0.5) + d->E - 1;
            int Y1 = (int)ceil((hi[1] + r + d->Hy) / d->hy - 0.5) + d->E + 1;
            X0 = X0 < 0 ? 0 : X0;
            Y0 = Y0 < 0 ? 0 : Y0;
            X1 = X1 >= NX ? NX - 1 : X1;
            Y1 = Y1 >= NY ? NY - 1 : Y1;
            for (int Y = Y0; Y <= Y1; Y++)
                for (int X = X0; X <= X1; X++) {
                    double x = cell_x(d, X), y = cell_y(d, Y);
                    double dx = x < lo[0] ? lo[0] - x : (x > hi[0] ? x - hi[0] : 0);
                    double dy = y < lo[1] ? lo[1] - y : (y > hi[1] ? y - hi[1] : 0);
                    if (dx * dx + dy * dy <= r * r)
                        A[(size_t)Y * NX + X] = 0;
                }
        }
    }
}

/* How deep below the material's top the tool can cut: the bottom of its lowest segment wider
 * than the cutter (neck, shank or holder, already seen ROUGH_ASSEMBLY_CLEAR_MM low); INFINITY
 * for a tool no wider than its cutter anywhere (bare cylinders, or a shank of the cutter's
 * diameter all the way up). */
static double tool_depth_limit(const rough_tool_t *t)
{
    double s = INFINITY;
    for (int i = 0; i < t->n_seg; i++)
        if (t->seg_r[i] > t->radius * (1 + 1e-6))
            s = fmin(s, t->seg_z0[i]);
    return s;
}

/* A tool that may cut at a reach level: fast enough (ROUGH_REACH_MIN_MRR, or not known). */
static int reach_tool(const rough_tool_t *t)
{
    return !(t->mrr > 0) || t->mrr >= ROUGH_REACH_MIN_MRR;
}

/* Reach levels (docs/training.md, "Warm start: what the machine can reach"). The levels are the
 * part's floors; a floor deeper below the material than a tool's depth limit got nothing from
 * that tool, since its holder would meet the stock around the pass: a deep slot, window or
 * through profile that no tool reaches to its floor was left whole (an MFCAD block at 100 mm:
 * its 100 mm deep notch and side window uncut from every side). One more level at each tool's
 * limit below the stock's top (and below the part's highest floor, where the part's top lies
 * lower) lets it clear the depth it reaches there, if it is fast enough (reach_tool). They
 * come after the floor levels of every direction (appended to levels[0..nl), highest first, at
 * most ROUGH_REACH_LEVELS, in rough_plan's second visit of the direction), so that they only
 * take what no tool reached from a floor and never hold back a floor under a deadline. Taken
 * among the floors from the top down, each became an intermediate level of every tool that
 * reaches deeper (on the bracket sample the 25 mm mill cleared its pocket in 8 slabs instead of
 * one pass: cycle time 24 -> 51 min). Only between the part's top and its deepest floor, at
 * least a cell from every other level. Returns the new count. */
static int add_reach_levels(const dir_t *d, const pdctx_t *cx, float maxht, double *levels, int nl)
{
    double deepest = INFINITY;
    for (int k = 0; k < nl; k++)
        deepest = fmin(deepest, levels[k]);
    if (!(deepest < INFINITY))
        return nl;
    double tops[2] = {d->Hz, maxht > NEG ? (double)maxht : d->Hz};
    int n0 = nl;
    for (int oi = 0; oi < cx->n_mills && nl < n0 + ROUGH_REACH_LEVELS; oi++) {
        if (!reach_tool(&cx->tools[cx->order[oi]]))
            continue;
        double s = tool_depth_limit(&cx->tools[cx->order[oi]]);
        for (int ti = 0; ti < 2 && isfinite(s); ti++) {
            if (ti == 1 && tops[1] > tops[0] - d->hz)
                break; /* the part's top is the stock's */
            double z = tops[ti] - s + 0.5 * d->hz; /* the segment's bottom half a cell above */
            /* (deepest is at or above the fixture's floor: the floors were raised to it) */
            int near = !(z > deepest + d->hz && z < tops[ti] - d->hz);
            for (int k = 0; k < nl && !near; k++)
                near = fabs(levels[k] - z) < d->hz;
            if (!near && nl < n0 + ROUGH_REACH_LEVELS)
                levels[nl++] = z;
        }
    }
    qsort(levels + n0, (size_t)(nl - n0), sizeof *levels, cmp_desc);
    return nl;
}

/* Every pass of one direction: the floor levels from the top down, then the reach levels from
 * the top down; at each, mills largest first (rest machining), then longer tools where the
 * assemblies of the ones used could not reach. */
static int plan_direction(vol_t *g, const dir_t *d, pdctx_t *cx, oplist_t *out)
{
    const rough_tool_t *tools = cx->tools;
    const int *order = cx->order;
    int n_mills = cx->n_mills, n_path = cx->n_path;
    double vmin = cx->vmin;
    size_t nc = (size_t)d->NX * d->NY;
    int rc = 0;
    float *ht = cnc_calloc(nc, sizeof *ht), *mt = cnc_calloc(nc, sizeof *mt);
    float *dm = cnc_calloc(nc, sizeof *dm), *du = cnc_calloc(nc, sizeof *du);
    float *fm = cnc_calloc(nc, sizeof *fm);
    double *d2L = cnc_calloc(nc, sizeof *d2L), *d2 = cnc_calloc(nc, sizeof *d2);
    float *dm_tool[64] = {0};
    uint8_t *A = cnc_calloc(nc, 1), *U = cnc_calloc(nc, 1), *ob = cnc_calloc(nc, 1);
    uint8_t *Aused = cnc_calloc(nc, 1), *Aall = cnc_calloc(nc, 1), *Abare = cnc_calloc(nc, 1);
    double *levels = cnc_calloc((size_t)d->nz + 2 + ROUGH_REACH_LEVELS, sizeof *levels);
    long *lcount = cnc_calloc((size_t)d->nz + 2 + ROUGH_REACH_LEVELS, sizeof *lcount);
    float *fl = cnc_calloc((size_t)d->nx * d->ny + 1, sizeof *fl);
    edt_ws_t ws = {0};
    if (!ht || !mt || !dm || !du || !fm || !d2L || !d2 || !A || !U || !ob || !Aused || !Aall ||
        !Abare || !levels || !lcount || !fl || edt_ws_new(&ws, d->NX, d->NY) < 0) {
        rc = CNC_ENOMEM;
        goto done;
    }
    dir_floors(g, d, ht);
    dir_tops(g, d, 1, mt); /* kept up to date by carve_op */
    /* floor levels: the part's column floors, clustered within half a cell (each cluster's
     * highest, so that no column of it is cut below its floor), and "through" for the columns
     * it leaves empty */
    long nfl = 0, empty = 0;
    float maxht = NEG;
    for (int uy = 0; uy < d->ny; uy++)
        for (int ux = 0; ux < d->nx; ux++) {
            float t = ht[(size_t)(uy + d->E) * d->NX + ux + d->E];
            maxht = FMAX(maxht, t);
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
    if (d->fix && d->floor_axis == 2) /* the tip never below the fixture's top */
        for (int k = 0; k < nl; k++)
            levels[k] = fmax(levels[k], d->floor);
    qsort(levels, (size_t)nl, sizeof *levels, cmp_desc);
    {
        int k = 0;
        for (int i = 0; i < nl; i++)
            if (!k || levels[i] < levels[k - 1] - 1e-9)
                levels[k++] = levels[i];
        nl = k;
    }
    /* the reach levels after the floors, as rest machining (add_reach_levels), in a second
     * visit of the direction (cx->phase) */
    const int n_floor = nl;
    if (cx->phase)
        nl = add_reach_levels(d, cx, maxht, levels, nl);
    const int l0 = cx->phase ? n_floor : 0;
    /* margin of 1.5 cells: a path point lies up to 0.71 cells from the tool-centre cell it was
     * planned on, and the part's surface between column centres is bounded by the floors of
     * the columns around it (0.71 cells more) */
    double mg = 1.5 * fmax(d->hx, d->hy);
    cx->levels_total += nl - l0;
    int version = 1; /* bumped whenever a pass removes material */
    int dm_version[64] = {0};
    for (int li = l0; li < nl && !cx->timed_out; li++) {
        double z = levels[li], last_r = INFINITY, last_reach = -1, level_vol = 0;
        int level_version = 0, used = 0, all_seen = 0;
        /* where the part's floors are above z: one exact distance transform per level */
        for (size_t k = 0; k < nc; k++)
            ob[k] = ht[k] > z + 1e-9;
        edt(ob, d2L, d->NX, d->NY, d->hx, d->hy, &ws);
        memset(Aused, 0, nc);
        memset(Aall, 0, nc);
        {
            double rb = cx->r_small + mg;
            for (size_t k = 0; k < nc; k++)
                Abare[k] = d2L[k] > rb * rb * (1 + 1e-9);
        }
        for (int oi = 0;; oi++) {
            if (oi == n_mills) {
                all_seen = 1;
                break;
            }
            if (past_deadline(cx))
                break;
            int slot = order[oi];
            const rough_tool_t *t = &tools[slot];
            double r = t->radius;
            if (li >= n_floor && !reach_tool(t))
                continue;
            if (level_version != version) { /* all the material above z, whatever reaches it */
                level_vol = 0;
                for (size_t k = 0; k < nc; k++)
                    if (mt[k] > z)
                        level_vol += (mt[k] - z) / d->hz;
                level_version = version;
            }
            if (level_vol < vmin)
                break;
            /* A: the flutes' disk sees no part floor above z ... */
            double rr = (r + mg) * (r + mg) * (1 + 1e-9);
            long na = 0;
            for (size_t k = 0; k < nc; k++)
                na += (A[k] = d2L[k] > rr);
            if (!na)
                continue;
            /* ... the fixture and the table are clear, and the cutter above the floor ... */
            fixture_mask(d, t, z, mg, A);
            /* ... every segment above the flutes sees no part floor above its bottom ... */
            for (int sgi = 0; sgi < t->n_seg; sgi++) {
                double zb = z + t->seg_z0[sgi], rs = t->seg_r[sgi] + mg;
                if (maxht <= zb)
                    continue;
                for (size_t k = 0; k < nc; k++)
                    ob[k] = ht[k] > zb;
                edt(ob, d2, d->NX, d->NY, d->hx, d->hy, &ws);
                for (size_t k = 0; k < nc; k++)
                    A[k] &= d2[k] > rs * rs * (1 + 1e-9);
            }
            /* ... and no material this pass leaves (farther than r from every centre of A) is
             * above a segment's bottom within its radius: a fixed point, since dropping a
             * centre leaves more material */
            if (t->n_seg) {
                float maxmt = NEG;
                for (size_t k = 0; k < nc; k++)
                    maxmt = FMAX(maxmt, mt[k]);
                int conv = maxmt <= z + t->seg_z0[0];
                for (int it = 0; it < ROUGH_REACH_ITERS && !conv && !past_deadline(cx); it++) {
                    edt(A, d2, d->NX, d->NY, d->hx, d->hy, &ws);
                    float maxfm = NEG;
                    for (size_t k = 0; k < nc; k++) {
                        fm[k] = d2[k] <= r * r * (1 + 1e-9) ? NEG : mt[k];
                        maxfm = FMAX(maxfm, fm[k]);
                    }
                    int changed = 0;
                    for (int sgi = 0; sgi < t->n_seg; sgi++) {
                        double zb = z + t->seg_z0[sgi], rs = t->seg_r[sgi];
                        if (maxfm <= zb)
                            continue;
                        for (size_t k = 0; k < nc; k++)
                            ob[k] = fm[k] > zb;
                        edt(ob, d2, d->NX, d->NY, d->hx, d->hy, &ws);
                        for (size_t k = 0; k < nc; k++)
                            if (A[k] && d2[k] <= rs * rs * (1 + 1e-9)) {
                                A[k] = 0;
                                changed = 1;
                            }
                    }
                    conv = !changed;
                }
                if (cx->timed_out)
                    break;
                if (!conv) /* not settled: this tool does not go to z here */
                    memset(A, 0, nc);
            }
            na = 0;
            for (size_t k = 0; k < nc; k++) {
                na += A[k];
                Aall[k] |= A[k];
            }
            if (!na)
                continue;
            /* rest machining: a smaller tool (at most 0.6 of the last radius), or a longer one
             * that reaches centres the tools used at this level could not */
            int rest = !used || r <= 0.6 * last_r, longer = used && t->reach > last_reach + 1e-9;
            if ((!rest && !longer) || used >= 5)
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
                U[k] = A[k] && dmt[k] > z + 0.5 * d->hz && (rest || !Aused[k]);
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
            if ((rc = plan_pass(g, d, A, U, r, slot, z, n_path, 0.25 * vmin, cx->walks,
                                cx->edge_lanes, mt, out)) < 0)
                goto done;
            for (size_t k = 0; k < nc; k++)
                Aused[k] |= A[k];
            version++;
            used++;
            last_r = r;
            last_reach = fmax(last_reach, t->reach);
        }
        if (cx->timed_out)
            continue;
        cx->levels_done++;
        /* the floor levels mark what no assembly reaches (a reach level's slow tools are
         * skipped, not refused: its marks would over-count; what it removes is gone either way) */
        if (!cx->reach || li >= n_floor)
            continue;
        /* what the bare cutter of the smallest mill could reach and no assembly can: note the
         * material left there (within its radius, above z) for the report */
        if (!all_seen)
            continue; /* the level stopped early (nothing worth a pass is left) */
        long nb = 0;
        for (size_t k = 0; k < nc; k++)
            nb += (ob[k] = Abare[k] && !Aall[k]);
        if (!nb)
            continue;
        edt(ob, d2, d->NX, d->NY, d->hx, d->hy, &ws);
        double rs2 = cx->r_small * cx->r_small * (1 + 1e-9);
        long marked = 0;
        for (int uy = 0; uy < d->ny; uy++)
            for (int ux = 0; ux < d->nx; ux++) {
                size_t k = (size_t)(uy + d->E) * d->NX + ux + d->E;
                if (d2[k] > rs2 || mt[k] <= z)
                    continue;
                for (int uz = d->nz - 1; uz >= 0; uz--) {
                    if (-d->Hz + (uz + 0.5) * d->hz <= z)
                        break;
                    size_t vi = dir_vidx(g, d, ux, uy, uz);
                    if (!g->part[vi] && !g->gone[vi]) {
                        cx->reach[vi] |= (uint8_t)(1 << cx->kdir);
                        marked++;
                    }
                }
            }
        if (marked)
            cx->left_depth = fmax(cx->left_depth, d->Hz - z);
    }
done:
    for (int k = 0; k < 64; k++)
        free(dm_tool[k]);
    edt_ws_free(&ws);
    free(ht);
    free(mt);
    free(dm);
    free(du);
    free(fm);
    free(d2L);
    free(d2);
    free(A);
    free(U);
    free(ob);
    free(Aused);
    free(Aall);
    free(Abare);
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

/* 1 if the assembly of tool t (its segments above the flutes) clears the material mt (column
 * tops of direction d) all along op's path, at op's depth, once op has taken what is within its
 * radius of the path: the test plan_direction makes against the centres it may use, made here
 * against the path itself and the material the kept passes before it leave. */
static int pass_clear(const dir_t *d, const rough_tool_t *t, const machine_op_t *op, const float *mt)
{
    if (!t->n_seg)
        return 1;
    double rs = 0, z0min = INFINITY, z = op->depth, r2 = op->radius * op->radius;
    for (int s = 0; s < t->n_seg; s++) {
        rs = fmax(rs, t->seg_r[s]);
        z0min = fmin(z0min, t->seg_z0[s]);
    }
    int cb[4];
    path_cols(d, op, rs, cb);
    const int ux0 = cb[0], ux1 = cb[1], uy0 = cb[2], uy1 = cb[3];
    for (int uy = uy0; uy < uy1; uy++)
        for (int ux = ux0; ux < ux1; ux++) {
            float top = mt[(size_t)(uy + d->E) * d->NX + ux + d->E];
            if (top <= z + z0min)
                continue;
            double d2 = machine_path_dist2(op, -d->Hx + (ux + 0.5) * d->hx, -d->Hy + (uy + 0.5) * d->hy);
            if (d2 <= r2 * (1 + 1e-9))
                continue; /* the pass itself takes it */
            for (int s = 0; s < t->n_seg; s++)
                if (top > z + t->seg_z0[s] && d2 <= t->seg_r[s] * t->seg_r[s] * (1 + 1e-9))
                    return 0;
        }
    return 1;
}

/* Replay the passes marked in[] in planning order on the part grid (from the full stock) and
 * unmark each one whose assembly would meet what the kept passes before it leave (pass_clear);
 * *dropped counts them. What stays marked is safe as a sequence: each pass was checked against
 * exactly the passes kept before it. */
static int replay_safe(vol_t *g, const dir_t *D, const rough_tool_t *tools, const oplist_t *L,
                       const int *seq, int n_seq, uint8_t *in, int *dropped)
{
    *dropped = 0;
    memset(g->gone, 0, (size_t)g->n[0] * g->n[1] * g->n[2]);
    float *mt = NULL;
    int cur = -1;
    for (int s = 0; s < n_seq; s++) {
        int i = seq ? seq[s] : s;
        if (!in[i])
            continue;
        const planned_t *p = &L->v[i];
        const dir_t *d = &D[p->dir];
        if (p->dir != cur) {
            free(mt);
            if (!(mt = cnc_calloc((size_t)d->NX * d->NY, sizeof *mt)))
                return CNC_ENOMEM;
            dir_tops(g, d, 1, mt);
            cur = p->dir;
        }
        if (!pass_clear(d, &tools[p->slot], &p->op, mt)) {
            in[i] = 0;
            (*dropped)++;
            continue;
        }
        carve_op(g, d, &p->op, mt, 0);
    }
    free(mt);
    return 0;
}

/* Which passes to keep (in[]): the max_ops that removed the most when they were planned, then
 * checked as a sequence (replay_safe). A pass may rely on an earlier one to clear room for its
 * holder: leaving that one out under the cap would put the holder into the material (a crash
 * `cncnet sim` reports as holder-collision). Such a pass is left out too, and its place goes to
 * the next by value, for a few rounds; the last round's replay only drops. */
#define ROUGH_SELECT_ROUNDS 4
/* A stable sort of the planned passes by direction (a counting sort: 6 directions). */
static int sort_by_dir(oplist_t *L)
{
    if (L->n < 2)
        return 0;
    planned_t *tmp = cnc_calloc((size_t)L->n, sizeof *tmp);
    if (!tmp)
        return CNC_ENOMEM;
    int at[7] = {0};
    for (int i = 0; i < L->n; i++)
        at[L->v[i].dir + 1]++;
    for (int k = 1; k < 7; k++)
        at[k] += at[k - 1];
    for (int i = 0; i < L->n; i++)
        tmp[at[L->v[i].dir]++] = L->v[i]; /* the path's ownership moves with it */
    memcpy(L->v, tmp, (size_t)L->n * sizeof *tmp);
    free(tmp);
    return 0;
}

static int select_safe(vol_t *g, const dir_t *D, const rough_tool_t *tools, const oplist_t *L,
                       int max_ops, int value_only, double deadline, uint8_t *in, int *dropped)
{
    uint8_t *bad = cnc_calloc((size_t)L->n + 1, 1), *sel = cnc_calloc((size_t)L->n + 1, 1);
    double *val = cnc_calloc((size_t)L->n + 1, sizeof *val);
    int *idx = cnc_calloc((size_t)L->n + 1, sizeof *idx);
    int rc = 0;
    if (!bad || !sel || !val || !idx) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int i = 0; i < L->n; i++) {
        val[i] = (double)L->v[i].value;
        idx[i] = i;
    }
    g_val_key = val;
    qsort(idx, (size_t)L->n, sizeof *idx, cmp_value);
    for (int round = 0; round < (value_only ? 1 : ROUGH_SELECT_ROUNDS); round++) {
        memset(sel, 0, (size_t)L->n);
        for (int j = 0, k = 0; j < L->n && k < max_ops; j++)
            if (!bad[idx[j]]) {
                sel[idx[j]] = 1;
                k++;
            }
        memcpy(in, sel, (size_t)L->n);
        if (value_only)
            break;
        int nd = 0;
        if ((rc = replay_safe(g, D, tools, L, NULL, L->n, in, &nd)) < 0)
            goto done;
        for (int i = 0; i < L->n; i++)
            bad[i] |= (uint8_t)(sel[i] && !in[i]);
        if (!nd || (deadline > 0 && cnc_now() > deadline))
            break; /* past the deadline: the places left free stay free (this replay is safe) */
    }
    *dropped = 0;
    for (int i = 0; i < L->n; i++)
        *dropped += bad[i];
done:
    free(bad);
    free(sel);
    free(val);
    free(idx);
    return rc;
}

/* 1 if b lies on the segment a-c (within eps): a padding midpoint or a straight run's vertex. */
static int on_segment(const double *a, const double *b, const double *c, double eps)
{
    double ux = c[0] - a[0], uy = c[1] - a[1], vx = b[0] - a[0], vy = b[1] - a[1];
    double l2 = ux * ux + uy * uy;
    if (l2 < 1e-30)
        return fabs(vx) < eps && fabs(vy) < eps;
    double t = (ux * vx + uy * vy) / l2, cr = ux * vy - uy * vx;
    return t >= -1e-12 && t <= 1 + 1e-12 && cr * cr <= eps * eps * l2;
}

/* What a tail pass would do now (before carving it): *removed cells of material it takes, and
 * the share of its swept volume (the columns within its radius, from its depth up to the
 * highest material among them: what the post's step-downs feed through) that is material. */
static double pass_fill(const vol_t *g, const dir_t *d, const machine_op_t *op, const float *mt,
                        long *removed)
{
    *removed = 0;
    double r2 = op->radius * op->radius;
    int cb[4];
    path_cols(d, op, op->radius, cb);
    const int ux0 = cb[0], ux1 = cb[1], uy0 = cb[2], uy1 = cb[3];
    long cols = 0;
    float top = NEG;
    for (int uy = uy0; uy < uy1; uy++)
        for (int ux = ux0; ux < ux1; ux++) {
            if (machine_path_dist2(op, -d->Hx + (ux + 0.5) * d->hx, -d->Hy + (uy + 0.5) * d->hy) > r2)
                continue;
            cols++;
            float t = mt[(size_t)(uy + d->E) * d->NX + ux + d->E];
            top = FMAX(top, t);
            for (int uz = d->nz - 1; uz >= 0; uz--) {
                if (-d->Hz + (uz + 0.5) * d->hz <= op->depth)
                    break;
                size_t vi = dir_vidx(g, d, ux, uy, uz);
                if (!g->gone[vi] && !g->part[vi])
                    (*removed)++;
            }
        }
    double h = (double)top - op->depth;
    if (!cols || !(h > 0))
        return 0;
    return (double)*removed * d->hz / ((double)cols * h);
}

/* The tail (rough_tail_t): the passes not kept, replayed after the kept ones; a pass is kept in
 * the tail only if it is safe there, still removes at least vmin_op cells, and at least
 * ROUGH_TAIL_MIN_FILL of what it sweeps is material (else its step-downs mostly feed through
 * air the kept passes already cleared: time for little); then joined where consecutive pieces
 * of one chain meet. */
static int build_tail(vol_t *g, const dir_t *D, const rough_tool_t *tools, oplist_t *L,
                      const uint8_t *kept, double vmin_op, double deadline, rough_tail_t *T)
{
    memset(T, 0, sizeof *T);
    int *seq = cnc_calloc((size_t)L->n + 1, sizeof *seq);
    uint8_t *in = cnc_calloc((size_t)L->n + 1, 1);
    float *mt = NULL;
    int rc = 0, ns = 0, nt = 0, cur = -1;
    if (!seq || !in) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int i = 0; i < L->n; i++)
        if (kept[i])
            seq[ns++] = i;
    for (int i = 0; i < L->n; i++)
        if (!kept[i])
            seq[ns++] = i;
    memset(g->gone, 0, (size_t)g->n[0] * g->n[1] * g->n[2]);
    for (int k = 0; k < ns; k++) {
        int i = seq[k];
        const planned_t *p = &L->v[i];
        const dir_t *d = &D[p->dir];
        if (p->dir != cur) {
            free(mt);
            if (!(mt = cnc_calloc((size_t)d->NX * d->NY, sizeof *mt))) {
                rc = CNC_ENOMEM;
                goto done;
            }
            dir_tops(g, d, 1, mt);
            cur = p->dir;
        }
        if (!pass_clear(d, &tools[p->slot], &p->op, mt)) {
            /* a kept pass cannot fail here: the kept ones come first, as select_safe replayed
             * them; a tail pass can */
            T->dropped += !kept[i];
            continue;
        }
        if (!kept[i] && deadline > 0 && cnc_now() > deadline) {
            T->cut = 1; /* the rest of the tail is not judged, so not machined */
            break;
        }
        if (!kept[i]) {
            long removed = 0;
            double fill = pass_fill(g, d, &p->op, mt, &removed);
            if (removed < vmin_op || fill < ROUGH_TAIL_MIN_FILL) {
                T->thin++;
                continue;
            }
            in[i] = 1;
            nt++;
        }
        carve_op(g, d, &p->op, mt, 0);
    }
    if (!nt)
        goto done;
    T->ops = cnc_calloc((size_t)nt, sizeof *T->ops);
    T->slots = cnc_calloc((size_t)nt, sizeof *T->slots);
    if (!T->ops || !T->slots) {
        rc = CNC_ENOMEM;
        goto done;
    }
    double eps = 1e-9;
    for (int i = 0; i < L->n; i++) {
        if (!in[i])
            continue;
        planned_t *p = &L->v[i];
        machine_op_t *last = T->n ? &T->ops[T->n - 1] : NULL;
        int join = last && T->slots[T->n - 1] == p->slot && last->depth == p->op.depth &&
                   last->theta[0] == p->op.theta[0] && last->theta[1] == p->op.theta[1] &&
                   last->n_path + p->op.n_path <= PLAN_MAX_PATH &&
                   fabs(last->path[2 * last->n_path - 2] - p->op.path[0]) < eps &&
                   fabs(last->path[2 * last->n_path - 1] - p->op.path[1]) < eps;
        if (join) {
            double *np = realloc(last->path, (size_t)(last->n_path + p->op.n_path) * 2 * sizeof *np);
            if (!np) {
                rc = CNC_ENOMEM;
                goto done;
            }
            memcpy(np + 2 * last->n_path, p->op.path + 2, (size_t)(p->op.n_path - 1) * 2 * sizeof *np);
            last->path = np;
            last->n_path += p->op.n_path - 1;
            free(p->op.path);
        } else {
            T->ops[T->n] = p->op;
            T->slots[T->n++] = p->slot;
        }
        p->op.path = NULL;
    }
    for (int k = 0; k < T->n; k++) { /* the padding and straight runs' inner vertices out */
        machine_op_t *op = &T->ops[k];
        int m = 1;
        for (int j = 1; j < op->n_path; j++) {
            const double *b = op->path + 2 * j;
            if (j + 1 < op->n_path && on_segment(op->path + 2 * (m - 1), b, b + 2, eps))
                continue;
            op->path[2 * m] = b[0];
            op->path[2 * m + 1] = b[1];
            m++;
        }
        op->n_path = op->n_path > 1 ? m : 1;
    }
done:
    if (rc < 0) {
        rough_ops_free(T->ops, T->n);
        free(T->slots);
        memset(T, 0, sizeof *T);
    }
    free(seq);
    free(in);
    free(mt);
    return rc;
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
    for (int a = 0; a < 3; a++) /* a degenerate stock would give cells of size 0 */
        CNC_CHECK(isfinite(half[a]) && half[a] > 1e-9 && half[a] < 1e9, CNC_EINVAL,
                  "rough: stock half-extent %g is degenerate", half[a]);
    if (o->report)
        memset(o->report, 0, sizeof *o->report);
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
    rough_tool_t bare[64];
    uint8_t *reach = o->report ? cnc_calloc(nv, 1) : NULL;
    oplist_t L = {0};
    if (!g.part || !g.gone || (o->report && !reach)) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = voxel_inside(part_unit, &gr, g.part)) < 0)
        goto done;
    n_mills = n_mills > 64 ? 64 : n_mills;
    const rough_tool_t *tools = o->tools;
    if (!tools) { /* bare cylinders of unlimited length */
        for (int i = 0; i < n_mills; i++) {
            memset(&bare[i], 0, sizeof bare[i]);
            bare[i].radius = mill_radii[i];
            bare[i].flute_len = bare[i].reach = 1e30;
        }
        tools = bare;
    }
    /* mills by radius, largest first (the shorter first on a tie); a mill larger than the part
     * is left out: it could only face the stock, and its tool-centre maps would grow with
     * (radius / cell)^2 */
    double rmax = 0, rsmall = INFINITY;
    int nm = 0;
    for (int i = 0; i < n_mills; i++) {
        if (!(mill_radii[i] > 0) || mill_radii[i] > ROUGH_MAX_TOOL_RATIO * side) {
            if (o->report)
                o->report->skipped_tools++;
            continue;
        }
        order[nm++] = i;
        rmax = fmax(rmax, mill_radii[i]);
        rsmall = fmin(rsmall, mill_radii[i]);
    }
    n_mills = nm;
#define TOOL_BEFORE(a, b)                                                                          \
    (mill_radii[a] > mill_radii[b] || (mill_radii[a] == mill_radii[b] && tools[a].reach < tools[b].reach))
    for (int i = 1; i < n_mills; i++)
        for (int j = i; j > 0 && TOOL_BEFORE(order[j], order[j - 1]); j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    /* top first, then the four sides, then the bottom (Rot = Ry(θy) Rx(θx), machine.h) */
    static const double dirs[6][2] = {{0, 0},         {0, -M_PI / 2}, {0, M_PI / 2},
                                      {M_PI / 2, 0},  {-M_PI / 2, 0}, {M_PI, 0}};
    int nd = o->rotations ? 6 : 1;
    double vmin = o->min_volume * (double)nv;
    pdctx_t cx = {.tools = tools, .order = order, .n_mills = n_mills, .n_path = n_path,
                  .vmin = vmin, .r_small = rsmall, .deadline = o->deadline, .reach = reach,
                  .walks = o->walks, .edge_lanes = o->edge_lanes};
    int dirs_done = 0, n_init = 0;
    dir_t D[6];
    /* every direction's floor levels first, then every direction's reach levels
     * (add_reach_levels), so that under a deadline the six directions' floors come before any
     * reach level. The passes are then put in the order of their directions (sort_by_dir),
     * the program's, before the sequence checks. */
    for (int ph = 0; ph < 2; ph++)
        for (int k = 0; k < nd && n_mills > 0 && !past_deadline(&cx); k++) {
            if (ph == 0) { /* the bottom is set-up 2 (the part flipped by hand), the others 1 */
                if ((rc = dir_init(&D[k], &g, dirs[k][0], dirs[k][1], rmax + 2 * hh, o->fixture,
                                   k == 5 ? 1 : 0)) < 0)
                    goto done;
                n_init = k + 1;
            } else if (k >= n_init) {
                break;
            }
            cx.kdir = k;
            cx.phase = ph;
            int n0 = L.n;
            if ((rc = plan_direction(&g, &D[k], &cx, &L)) < 0)
                goto done;
            for (int i = n0; i < L.n; i++)
                L.v[i].dir = k;
            if (ph == 1) /* a direction is done with its reach levels (the report's count) */
                dirs_done += !cx.timed_out;
        }
    if (o->report) { /* what no assembly could reach and is still there */
        rough_report_t *rp = o->report;
        rp->timed_out = cx.timed_out;
        rp->dirs_done = n_mills > 0 ? dirs_done : nd;
        rp->dirs_total = nd;
        rp->levels_done = cx.levels_done;
        rp->levels_total = cx.levels_total;
        rp->left_depth = cx.left_depth;
        for (int a = 0; a < 3; a++) {
            rp->left_lo[a] = INFINITY;
            rp->left_hi[a] = -INFINITY;
        }
        for (int i0 = 0; i0 < g.n[0]; i0++)
            for (int i1 = 0; i1 < g.n[1]; i1++)
                for (int i2 = 0; i2 < g.n[2]; i2++) {
                    int ii[3] = {i0, i1, i2};
                    size_t vi = vidx(&g, ii);
                    if (!reach[vi] || g.part[vi] || g.gone[vi])
                        continue;
                    rp->left_cells++;
                    rp->left_dirs |= reach[vi];
                    for (int a = 0; a < 3; a++) {
                        double c = -half[a] + (ii[a] + 0.5) * g.h[a];
                        rp->left_lo[a] = fmin(rp->left_lo[a], c - 0.5 * g.h[a]);
                        rp->left_hi[a] = fmax(rp->left_hi[a], c + 0.5 * g.h[a]);
                    }
                }
        rp->left_volume = (double)rp->left_cells * g.h[0] * g.h[1] * g.h[2];
        if (!rp->left_cells)
            for (int a = 0; a < 3; a++)
                rp->left_lo[a] = rp->left_hi[a] = 0;
    }
    /* the passes in the order of their directions, each direction's floors before its reach
     * levels: the order the post runs them in (set-up 1's orientations, then set-up 2), so that
     * the sequence checks below (select_safe, the tail's replay) judge each reach pass after
     * the passes that run before it, not after the other directions' floors it was planned
     * after */
    if ((rc = sort_by_dir(&L)) < 0)
        goto done;
    /* keep the max_ops that removed the most, in the order they were planned, as a sequence
     * whose every pass is safe without the ones left out (select_safe) */
    uint8_t *in = cnc_calloc((size_t)L.n + 1, 1);
    int dropped = 0;
    if (!in) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = select_safe(&g, D, tools, &L, o->max_ops, o->value_only, o->deadline, in, &dropped)) < 0) {
        free(in);
        goto done;
    }
    int keep = 0;
    for (int i = 0; i < L.n; i++)
        keep += in[i];
    if (o->report) {
        o->report->dropped_unsafe = dropped;
        o->report->candidates = L.n;
    }
    machine_op_t *ops = cnc_calloc((size_t)keep + 1, sizeof *ops);
    int *slots = cnc_calloc((size_t)keep + 1, sizeof *slots);
    if (!ops || !slots) {
        free(ops);
        free(slots);
        free(in);
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int i = 0, j = 0; i < L.n; i++)
        if (in[i]) {
            ops[j] = L.v[i].op;
            slots[j++] = L.v[i].slot;
        }
    if (o->tail && (rc = build_tail(&g, D, tools, &L, in, 0.25 * vmin, o->tail_deadline, o->tail)) < 0) {
        free(ops);
        free(slots);
        free(in);
        goto done;
    }
    for (int i = 0; i < L.n; i++)
        if (in[i])
            L.v[i].op.path = NULL;
    free(in);
    *ops_out = ops;
    *slots_out = slots;
    *n_out = keep;
done:
    for (int i = 0; i < L.n; i++)
        free(L.v[i].op.path);
    free(L.v);
    free(g.part);
    free(g.gone);
    free(reach);
    return rc;
}

/* A library tool as the roughing planner sees it (rough.h), normalised by `scale`. */
void rough_tool_from(const tool_t *t, const machfile_t *m, double scale, rough_tool_t *o)
{
    tool_seg_t seg[TOOL_MAX_SEGS];
    int n = tools_profile(t, seg);
    memset(o, 0, sizeof *o);
    o->radius = 0.5 * t->diameter * scale;
    o->flute_len = t->flute_len * scale;
    o->reach = tools_reach_within(t, 0.5 * t->diameter) * scale;
    o->mrr = t->diameter * t->max_doc * t->feed;
    for (int i = 0; i < n && o->n_seg < ROUGH_MAX_SEGS; i++) {
        if (seg[i].part == TOOL_PART_FLUTE)
            continue;
        /* a segment no wider than the cutter rides inside the column it cut: no clearance */
        double rs = fmax(seg[i].r0, seg[i].r1);
        const double c = rs > 0.5 * t->diameter + 1e-9 ? ROUGH_ASSEMBLY_CLEAR_MM : 0;
        o->seg_z0[o->n_seg] = fmax(seg[i].z0 - c, 0.5 * t->flute_len) * scale;
        o->seg_z1[o->n_seg] = seg[i].z1 * scale;
        o->seg_r[o->n_seg] = (rs + c) * scale;
        o->n_seg++;
    }
    /* the spindle nose above the gauge line: the simulator's keep-out too (sim.c), so a deep
     * pass with a short tool is refused here rather than found as a crash there */
    if (m && m->spindle_nose_d > 0 && m->spindle_nose_len > 0 && t->length > 0 &&
        o->n_seg < ROUGH_MAX_SEGS) {
        const double c = ROUGH_ASSEMBLY_CLEAR_MM;
        o->seg_z0[o->n_seg] = fmax(t->length - c, 0.5 * t->flute_len) * scale;
        o->seg_z1[o->n_seg] = (t->length + m->spindle_nose_len) * scale;
        o->seg_r[o->n_seg] = (0.5 * m->spindle_nose_d + c) * scale;
        o->n_seg++;
    }
}

void rough_fixture_from(const machfile_t *mach, const double half[3], double sc,
                        rough_fixture_t *fx)
{
    double hmm[3];
    for (int a = 0; a < 3; a++)
        hmm[a] = half[a] / sc;
    memset(fx, 0, sizeof *fx);
    fx->use = 1;
    mf_solid_t sol[MF_MAX_SOLIDS];
    int ns = machfile_keepout(mach, hmm, sol);
    for (int s = 0; s < 2; s++) {
        /* set-up 2 turns the part 180 degrees about X (or Y): the same half-extents */
        fx->floor_z[s] = machfile_floor_z(mach, hmm) * sc;
        machfile_setup_rotation(mach, s + 1, fx->Rs[s]);
        for (int i = 0; i < ns && fx->n_box[s] < ROUGH_MAX_BOXES; i++) {
            int b = fx->n_box[s]++;
            for (int a = 0; a < 3; a++) {
                double lo = sol[i].lo[a], hi = sol[i].hi[a];
                if (sol[i].shape == MF_SOLID_CYL && a < 2) { /* its bounding box */
                    lo = -sol[i].r;
                    hi = sol[i].r;
                }
                fx->box_lo[s][b][a] = lo * sc;
                fx->box_hi[s][b][a] = hi * sc;
            }
        }
    }
}


/* The fixture as rough_plan's A sets see it (fixture_mask), at one tool centre: for planners
 * that place a tool off the roughing grid (plan/finish.h). */
static int fixture_dir(const rough_fixture_t *fx, double tx, double ty, int setup, dir_t *d)
{
    vol_t g;
    memset(&g, 0, sizeof g);
    for (int a = 0; a < 3; a++) {
        g.n[a] = 1;
        g.h[a] = g.half[a] = 1;
    }
    return dir_init(d, &g, tx, ty, 0, fx, setup);
}

int rough_assembly_clear(const rough_fixture_t *fx, double tx, double ty, int setup,
                         const rough_tool_t *t, double z, double x, double y, double mg)
{
    if (!fx || !fx->use)
        return 1;
    dir_t d;
    if (fixture_dir(fx, tx, ty, setup, &d) < 0)
        return 0;
    if (d.floor_axis < 2) { /* a side direction: the cutter's lowest point above the floor */
        if (d.floor_sign * (d.floor_axis == 0 ? x : y) - t->radius - mg < d.floor)
            return 0;
    } else if (z < d.floor - 1e-12) {
        return 0;
    }
    for (int b = 0; b < d.n_box; b++) {
        const double *lo = d.box_lo[b], *hi = d.box_hi[b];
        for (int sgi = -1; sgi < t->n_seg; sgi++) {
            double z0 = sgi < 0 ? 0 : t->seg_z0[sgi];
            double z1 = sgi < 0 ? (t->n_seg ? t->seg_z0[0] : 1e30) : t->seg_z1[sgi];
            double r = (sgi < 0 ? t->radius : t->seg_r[sgi]) + mg;
            if (!(z + z0 < hi[2] - 1e-9 && z + z1 > lo[2] + 1e-9))
                continue;
            double dx = x < lo[0] ? lo[0] - x : (x > hi[0] ? x - hi[0] : 0);
            double dy = y < lo[1] ? lo[1] - y : (y > hi[1] ? y - hi[1] : 0);
            if (dx * dx + dy * dy <= r * r)
                return 0;
        }
    }
    return 1;
}

double rough_tip_floor(const rough_fixture_t *fx, double tx, double ty, int setup)
{
    dir_t d;
    if (!fx || !fx->use || fixture_dir(fx, tx, ty, setup, &d) < 0 || d.floor_axis < 2)
        return -INFINITY;
    return d.floor;
}

int rough_sq_distance(const uint8_t *obs, double *d2, int NX, int NY, double hx, double hy)
{
    edt_ws_t w = {0};
    int rc = edt_ws_new(&w, NX, NY);
    if (rc == 0)
        edt(obs, d2, NX, NY, hx, hy, &w);
    edt_ws_free(&w);
    return rc;
}
