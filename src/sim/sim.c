/* sim.c — the dry-run simulator (sim.h): per-orientation height maps of the lowest tool tip,
 * the checks read at the time of each move, and the final part on the cell-centre grid. */
#include "sim/sim.h"
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "surface/surface.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#define MAX_ORIENT 64
#define MAX_SETUPS 16
#define SIM_EPS 1e-4 /* mm: material thinner than this along a column is no collision */
#define CRASH_TOL 0.005 /* mm: the crash checks (assembly, fixture, floor) report only deeper
                          penetrations: the G-code's rounding (3 decimals in mm, 4 in inches) must
                          not turn a tool placed exactly at a limit into a finding */
#define CRASH_NS 64   /* samples along a column for the crash checks' material where other
                         orientations have cut (every half cell up to this many) */
#define CYCLE_WARN_S 86400.0 /* a cycle time over this (24 h) is warned about */

/* One set-up: how the part sits on the table and where the fixture is. Part point x goes to the
 * work frame at table angles ab by w = P + Rt(ab + add) (cm + Rm x − P) (the material), and a
 * set-up-frame point s (machfile_keepout's frame: origin at the part centre, z up, table angles
 * 0) by w = P + Rt(ab) (cf + s − P), with s = Rs x. Set-up 1: Rm = Rs = I, cm = cf = c0. The
 * (CNCNET SETUP A= B=) form: add = (A, B), Rm = I, cm = c0 (today's rule: the angles add to the
 * table's), Rs = Rt(add), cf = P + Rt(add) (c0 − P). The N= form: add = 0, Rm = Rs = Rz·Ry·Rx,
 * cf = the rotated stock's centre with its top at the work zero (the operator touches off the
 * new top). */
typedef struct {
    int form;            /* 0: set-up 1, 1: A= B= form, 2: N= form */
    double key[4];       /* form 1: add; form 2: n, rx, ry, rz */
    double add[2];
    double Rm[9], cm[3];
    double Rs[9], cf[3];
    double Sh[3];        /* the stock's half sizes in the set-up frame (its bounding box) */
    int nsol;
    mf_solid_t sol[MF_MAX_SOLIDS];
    double floor_z;      /* machfile_floor_z: the lowest tip z inside the stock's footprint */
} setup_t;

/* One table orientation and its height map: H[j] is the lowest tool-tip height (work z) over
 * every feed sweep whose cutter covered the column centre j; the points above it are gone. */
typedef struct {
    double ab[2];
    int su;              /* its set-up */
    double Rt[9], d[3];  /* w = Rt x + d (x part frame, w work frame) */
    double Rf[9], df[3]; /* w = Rf s + df (s the set-up frame: the fixture) */
    double top;          /* highest work z of the stock in this orientation */
    double lo[3], hi[3]; /* the stock's bounding box in the work frame */
    double flo[MF_MAX_SOLIDS][3], fhi[MF_MAX_SOLIDS][3]; /* the keep-outs' work-frame boxes */
    double fulo[3], fuhi[3]; /* their union */
    int fix_z;           /* +1 / -1: the set-up z is ± the work z (exact tests); 0: tilted */
    double u0[2], s[2];  /* column centres u0 + j s */
    int n[2];
    float *H;
    int *ln;             /* the line that set H */
    int *stamp_s, *stamp_h; /* the last move whose shank / holder touched a column (volumes) */
    float *clear;        /* crash checks: no material above clear[k] in column k (material only
                            ever goes, so this stays true; lowered as queries prove it) */
    int used;
} orient_t;

struct sim_state {
    int n;
    orient_t o[MAX_ORIENT];
    int n_su;
    setup_t su[MAX_SETUPS];
    double S[3];         /* stock half sizes */
    double c0[3], P[3];  /* part centre at A = B = 0 and pivot, work frame */
};

void sim_opts_default(sim_opts_t *o)
{
    memset(o, 0, sizeof *o);
    machfile_default(&o->mach);
    o->res = 256;
    o->map_refine = 2;
    o->max_per_kind = 20;
}

void sim_gcode_opts(const sim_opts_t *o, gcode_opts_t *go)
{
    gcode_opts_default(go);
    go->tools = o->tools;
    go->n_tools = o->n_tools;
    /* the machine's Z zero is the top of its Z travel */
    go->machine_zero[2] = o->mach.lim[MF_Z][1];
    /* tilted planes turn about the table's pivot (the set-up frame, workcell_frame_init) */
    go->mach = &o->mach;
    double size[3];
    if (o->plan)
        plan_stock_size_mm(o->plan, size);
    else
        memcpy(size, o->stock_mm, sizeof size);
    if (o->mach.pivot_at_part) {
        go->pivot[0] = -o->origin[0], go->pivot[1] = -o->origin[1];
        go->pivot[2] = -0.5 * size[2] - o->origin[2];
    } else {
        memcpy(go->pivot, o->mach.pivot, sizeof go->pivot);
    }
}

static void free_state(sim_state_t *st)
{
    if (!st)
        return;
    for (int i = 0; i < st->n; i++) {
        free(st->o[i].H);
        free(st->o[i].ln);
        free(st->o[i].stamp_s);
        free(st->o[i].stamp_h);
        free(st->o[i].clear);
    }
    free(st);
}

void sim_free(sim_result_t *r)
{
    free(r->notes);
    free(r->occ);
    free(r->field);
    free(r->move_end_s);
    free_state(r->st);
    memset(r, 0, sizeof *r);
}

/* Append a finding; beyond max_per_kind (> 0) findings of one kind it is only counted. */
static int vnote(sim_result_t *r, int max_per_kind, int line, gc_level_t level, const char *kind,
                 const double *pos, double volume, double depth, const char *fmt, va_list ap)
{
    if (level == GC_NOTE_ERROR)
        r->n_errors++;
    else if (level == GC_NOTE_WARNING)
        r->n_warnings++;
    int same = 0;
    for (int i = r->n_notes - 1; i >= 0 && max_per_kind > 0 && same < max_per_kind; i--)
        same += strcmp(r->notes[i].kind, kind) == 0;
    if (max_per_kind > 0 && same >= max_per_kind) {
        r->n_suppressed++;
        return 0;
    }
    gc_note_t *n = gcode_note_push(&r->notes, &r->n_notes, &r->cap_notes, line, level, kind);
    if (!n)
        return CNC_ENOMEM;
    if (pos) {
        n->has_pos = 1;
        memcpy(n->pos, pos, sizeof n->pos);
    }
    n->volume = volume;
    n->depth = depth;
    vsnprintf(n->text, sizeof n->text, fmt, ap);
    return 0;
}

int sim_note(sim_result_t *r, int line, gc_level_t level, const char *kind, const double *pos,
             const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int rc = vnote(r, 0, line, level, kind, pos, 0, 0, fmt, ap);
    va_end(ap);
    return rc;
}

static int note(sim_result_t *r, int max_per_kind, int line, gc_level_t level, const char *kind,
                const double *pos, double volume, double depth, const char *fmt, ...)
    __attribute__((format(printf, 9, 10)));
static int note(sim_result_t *r, int max_per_kind, int line, gc_level_t level, const char *kind,
                const double *pos, double volume, double depth, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int rc = vnote(r, max_per_kind, line, level, kind, pos, volume, depth, fmt, ap);
    va_end(ap);
    return rc;
}

/* ---- frames and orientations ---------------------------------------------------------------- */

static void mat_vec(const double M[9], const double v[3], double o[3])
{
    for (int i = 0; i < 3; i++)
        o[i] = M[3 * i] * v[0] + M[3 * i + 1] * v[1] + M[3 * i + 2] * v[2];
}

static double dist3(const double a[3], const double b[3])
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

static void to_work(const orient_t *o, const double x[3], double w[3])
{
    mat_vec(o->Rt, x, w);
    for (int a = 0; a < 3; a++)
        w[a] += o->d[a];
}

static void to_part(const orient_t *o, const double w[3], double x[3])
{
    double v[3] = {w[0] - o->d[0], w[1] - o->d[1], w[2] - o->d[2]};
    for (int a = 0; a < 3; a++)
        x[a] = o->Rt[a] * v[0] + o->Rt[3 + a] * v[1] + o->Rt[6 + a] * v[2];
}

typedef struct {
    const sim_opts_t *o;
    sim_result_t *r;
    sim_state_t *st;
    double h;
    const grid_t *g;
    double cone;  /* the loaded tool's point: height above the tip per mm of radius
                     (tools_tip_len / radius; 0 for a flat end mill) */
} ctx_t;

static void mat_mul(const double A[9], const double B[9], double C[9])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static const double ident[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

/* Rz(rz)·Ry(ry)·Rx(rx), degrees, right-handed. */
static void rot_xyz(const double r[3], double R[9])
{
    double c[3], sn[3];
    for (int i = 0; i < 3; i++)
        c[i] = cos(r[i] * M_PI / 180), sn[i] = sin(r[i] * M_PI / 180);
    const double Rx[9] = {1, 0, 0, 0, c[0], -sn[0], 0, sn[0], c[0]};
    const double Ry[9] = {c[1], 0, sn[1], 0, 1, 0, -sn[1], 0, c[1]};
    const double Rz[9] = {c[2], -sn[2], 0, sn[2], c[2], 0, 0, 0, 1};
    double T[9];
    mat_mul(Ry, Rx, T);
    mat_mul(Rz, T, R);
    /* exact quarter turns stay exact (the map lattice follows the grid then) */
    for (int i = 0; i < 9; i++)
        if (fabs(R[i]) < 1e-12)
            R[i] = 0;
        else if (fabs(fabs(R[i]) - 1) < 1e-12)
            R[i] = R[i] > 0 ? 1 : -1;
}

/* The set-up of the given form and key, made on first use (setup_t). */
static int setup_find(ctx_t *c, int form, const double key[4])
{
    sim_state_t *st = c->st;
    for (int i = 0; i < st->n_su; i++) {
        int same = st->su[i].form == form;
        for (int k = 0; k < 4 && same; k++)
            same = fabs(st->su[i].key[k] - key[k]) < 1e-9;
        if (same)
            return i;
    }
    if (st->n_su == MAX_SETUPS)
        return cnc_error_set(CNC_EINVAL, "more than %d set-ups", MAX_SETUPS);
    setup_t *u = &st->su[st->n_su];
    memset(u, 0, sizeof *u);
    u->form = form;
    memcpy(u->key, key, sizeof u->key);
    memcpy(u->Rm, ident, sizeof ident);
    memcpy(u->Rs, ident, sizeof ident);
    memcpy(u->cm, st->c0, sizeof u->cm);
    memcpy(u->cf, st->c0, sizeof u->cf);
    if (form == 1) {
        u->add[0] = key[0], u->add[1] = key[1];
        machfile_table_rotation(&c->o->mach, key[0], key[1], u->Rs);
        double v[3] = {st->c0[0] - st->P[0], st->c0[1] - st->P[1], st->c0[2] - st->P[2]};
        mat_vec(u->Rs, v, u->cf);
        for (int a = 0; a < 3; a++)
            u->cf[a] += st->P[a];
    } else if (form == 2) {
        rot_xyz(key + 1, u->Rs);
        memcpy(u->Rm, u->Rs, sizeof u->Rm);
    }
    for (int a = 0; a < 3; a++)
        u->Sh[a] = fabs(u->Rs[3 * a]) * st->S[0] + fabs(u->Rs[3 * a + 1]) * st->S[1] +
                   fabs(u->Rs[3 * a + 2]) * st->S[2];
    if (form == 2) {
        const double *org = c->o->origin;
        u->cf[0] = -org[0], u->cf[1] = -org[1], u->cf[2] = -u->Sh[2] - org[2];
        memcpy(u->cm, u->cf, sizeof u->cm);
    }
    u->nsol = machfile_keepout(&c->o->mach, u->Sh, u->sol);
    if (u->nsol < 0)
        u->nsol = 0;
    if (u->nsol > MF_MAX_SOLIDS)
        u->nsol = MF_MAX_SOLIDS;
    u->floor_z = machfile_floor_z(&c->o->mach, u->Sh);
    return st->n_su++;
}

/* The orientation for table angles ab in set-up su, made on first use. Its map lattice matches
 * the cell centres' projections where the rotation maps a grid axis onto a work axis (so a
 * 3-axis or quarter-turn program is evaluated exactly at the cell centres, as plan_occupancy
 * does), and is map_refine times finer elsewhere. */
static int orientation(ctx_t *c, const double ab[2], int su)
{
    sim_state_t *st = c->st;
    for (int i = 0; i < st->n; i++)
        if (st->o[i].su == su && fabs(st->o[i].ab[0] - ab[0]) < 1e-9 &&
            fabs(st->o[i].ab[1] - ab[1]) < 1e-9)
            return i;
    if (st->n == MAX_ORIENT)
        return cnc_error_set(CNC_EINVAL, "more than %d table orientations", MAX_ORIENT);
    const setup_t *u = &st->su[su];
    orient_t *o = &st->o[st->n];
    memset(o, 0, sizeof *o);
    o->ab[0] = ab[0], o->ab[1] = ab[1];
    o->su = su;
    double Rab[9];
    machfile_table_rotation(&c->o->mach, ab[0] + u->add[0], ab[1] + u->add[1], Rab);
    mat_mul(Rab, u->Rm, o->Rt);
    double v[3] = {u->cm[0] - st->P[0], u->cm[1] - st->P[1], u->cm[2] - st->P[2]};
    mat_vec(Rab, v, o->d);
    for (int a = 0; a < 3; a++)
        o->d[a] += st->P[a];
    /* the fixture turns with the table only */
    machfile_table_rotation(&c->o->mach, ab[0], ab[1], o->Rf);
    double vf[3] = {u->cf[0] - st->P[0], u->cf[1] - st->P[1], u->cf[2] - st->P[2]};
    mat_vec(o->Rf, vf, o->df);
    for (int a = 0; a < 3; a++)
        o->df[a] += st->P[a];
    o->fix_z = fabs(o->Rf[8] - 1) < 1e-12 ? 1 : fabs(o->Rf[8] + 1) < 1e-12 ? -1 : 0;
    for (int a = 0; a < 3; a++)
        o->fulo[a] = INFINITY, o->fuhi[a] = -INFINITY;
    for (int q = 0; q < u->nsol; q++) {
        for (int a = 0; a < 3; a++)
            o->flo[q][a] = INFINITY, o->fhi[q][a] = -INFINITY;
        for (int k = 0; k < 8; k++) {
            double sp[3], w[3];
            for (int a = 0; a < 3; a++)
                sp[a] = (k >> a) & 1 ? u->sol[q].hi[a] : u->sol[q].lo[a];
            mat_vec(o->Rf, sp, w);
            for (int a = 0; a < 3; a++) {
                w[a] += o->df[a];
                o->flo[q][a] = fmin(o->flo[q][a], w[a]), o->fhi[q][a] = fmax(o->fhi[q][a], w[a]);
            }
        }
        for (int a = 0; a < 3; a++)
            o->fulo[a] = fmin(o->fulo[a], o->flo[q][a]), o->fuhi[a] = fmax(o->fuhi[a], o->fhi[q][a]);
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int k = 0; k < 8; k++) {
        double x[3], w[3];
        for (int a = 0; a < 3; a++)
            x[a] = ((k >> a) & 1 ? 1 : -1) * st->S[a];
        to_work(o, x, w);
        for (int a = 0; a < 3; a++)
            lo[a] = fmin(lo[a], w[a]), hi[a] = fmax(hi[a], w[a]);
    }
    o->top = hi[2];
    memcpy(o->lo, lo, sizeof lo);
    memcpy(o->hi, hi, sizeof hi);
    const double h = c->h;
    for (int r = 0; r < 2; r++) {
        int al = -1;
        for (int a = 0; a < 3; a++)
            if (fabs(fabs(o->Rt[3 * r + a]) - 1) < 1e-12)
                al = a;
        double s = al >= 0 ? h : h / c->o->map_refine;
        double phase = 0;
        if (al >= 0)
            phase = o->Rt[3 * r + al] * (c->g->lo[al] + 0.5 * h) + o->d[r];
        double u0 = phase + floor((lo[r] - 2 * h - phase) / s) * s;
        o->u0[r] = u0;
        o->s[r] = s;
        o->n[r] = (int)ceil((hi[r] + 2 * h - u0) / s) + 1;
    }
    size_t nc = (size_t)o->n[0] * o->n[1];
    o->H = cnc_calloc(nc, sizeof *o->H);
    o->ln = cnc_calloc(nc, sizeof *o->ln);
    if (!o->H || !o->ln) {
        free(o->H);
        free(o->ln);
        return CNC_ENOMEM;
    }
    for (size_t i = 0; i < nc; i++)
        o->H[i] = INFINITY;
    return st->n++;
}

/* Column index of work xy, or -1 outside the map. */
static inline long column(const orient_t *o, double u, double v)
{
    /* lround's result where it matters (x > -0.5: half away from zero = half up), without its
     * library call */
    const double x = (u - o->u0[0]) / o->s[0], y = (v - o->u0[1]) / o->s[1];
    if (!(x > -0.5) || !(y > -0.5) || x >= o->n[0] - 0.5 || y >= o->n[1] - 0.5)
        return -1;
    const long i = (long)(x + 0.5), j = (long)(y + 0.5);
    if (i >= o->n[0] || j >= o->n[1])
        return -1;
    return i * o->n[1] + j;
}

/* Is part point x removed by orientation o (above its height map)? */
static inline int removed_by(const orient_t *o, const double x[3], long *col)
{
    double w[3];
    to_work(o, x, w);
    long k = column(o, w[0], w[1]);
    if (col)
        *col = k;
    return k >= 0 && w[2] > o->H[k];
}

/* Material in the column through work (u, v) of orientation oi strictly between zlo and zhi
 * (work z)? Stock box, this map and every other orientation's map. */
static int material_in_column(const sim_state_t *st, int oi, double u, double v, double zlo,
                              double zhi, double h, int max_ns, double *len)
{
    const orient_t *o = &st->o[oi];
    double w0[3] = {u, v, 0}, x0[3];
    to_part(o, w0, x0);
    const double e[3] = {o->Rt[6], o->Rt[7], o->Rt[8]}; /* Rtᵀ e_z */
    double a = zlo, b = zhi;
    for (int k = 0; k < 3; k++) {
        if (fabs(e[k]) < 1e-15) {
            if (fabs(x0[k]) >= st->S[k])
                return 0;
            continue;
        }
        double t1 = (-st->S[k] - x0[k]) / e[k], t2 = (st->S[k] - x0[k]) / e[k];
        a = fmax(a, fmin(t1, t2));
        b = fmin(b, fmax(t1, t2));
    }
    if (!(b > a + SIM_EPS))
        return 0;
    int others = 0;
    for (int i = 0; i < st->n; i++)
        others += i != oi && st->o[i].used;
    if (!others) {
        if (len)
            *len = b - a;
        return 1;
    }
    int found = 0;
    double step = 0.5 * h, l = 0;
    int ns = (int)ceil((b - a) / step);
    if (ns > max_ns)
        ns = max_ns;
    for (int k = 0; k < ns; k++) {
        double z = a + (k + 0.5) * (b - a) / ns, x[3];
        for (int q = 0; q < 3; q++)
            x[q] = x0[q] + z * e[q];
        int gone = 0;
        for (int i = 0; i < st->n && !gone; i++)
            if (i != oi && st->o[i].used)
                gone = removed_by(&st->o[i], x, NULL);
        if (!gone) {
            found = 1;
            l += (b - a) / ns;
        }
    }
    if (len)
        *len = l;
    return found;
}

/* The lowest height over a column at p − a = (pu, pv) (work xy) of a pointed tool's cutting
 * surface, z = tip + k·ρ (ρ the column's distance from the tool axis; k = c->cone, a drill's
 * cone: docs/tools.md "Drills"), as the tip moves from a (t = 0) by (dx, dy, dz) (t = 1),
 * over the t-interval [tlo, thi] where the column is within the cutter's radius.
 * f(t) = a_z + t dz + k ρ(t) is convex (a line plus a norm of an affine map), so its minimum
 * over the interval is the unconstrained one, clamped: with ρ(t)² = A (t − t*)² + d²,
 * s = √A (t − t*) and g = dz / (√A k), f'(t) = 0 at s = −g d / √(1 − g²) when |g| < 1; for
 * |g| >= 1 f is monotone and the minimum is at an end. */
static double cone_low(double az, double pu, double pv, double dx, double dy, double dz,
                       double A, double k, double tlo, double thi)
{
    const double P2 = pu * pu + pv * pv;
    double t;
    if (A < 1e-24) {
        t = dz >= 0 ? 0 : 1; /* plunge or lift: the column's distance is fixed */
    } else {
        const double B = pu * dx + pv * dy, sA = sqrt(A), ts = B / A;
        const double d = sqrt(fmax(0, P2 - B * ts)), g = dz / (sA * k);
        if (g >= 1)
            t = tlo;
        else if (g <= -1)
            t = thi;
        else
            t = ts - g * d / sqrt(1 - g * g) / sA;
        t = t < tlo ? tlo : t > thi ? thi : t;
    }
    const double ex = pu - t * dx, ey = pv - t * dy;
    return az + t * dz + k * sqrt(ex * ex + ey * ey);
}

/* The removed volume of a feed chord cut into ld->np equal pieces along it (the overload check,
 * "Overloads" below): a column's material goes to the piece in which the cutter first covers it
 * (t = tlo), where a flat end mill moving across meets it; its length there is the engagement's
 * depth, and the piece keeps the deepest. */
#define LOAD_MAX_PIECES 256
typedef struct {
    int np;
    double vol[LOAD_MAX_PIECES], deep[LOAD_MAX_PIECES];
} load_t;

/* The sweep of a flat end mill of radius r (or, with c->cone > 0, a pointed drill: cone_low)
 * whose tip moves from a to b (work frame) over the columns of orientation oi. mode 0: carve
 * (lower the map; with ld, also the volume it removes, per piece into ld: the overload check);
 * 1: report whether it would cut material; 2: the volume of material it passes through
 * (rapids). For a column centre p the tip
 * covers it while |p − a − t (b − a)|xy < r: a t-interval from a quadratic, and since the tip
 * height is linear in t the lowest covering tip is at an end of that interval (exact for lines;
 * arcs arrive as chords). */
static double sweep(ctx_t *c, int oi, const double a[3], const double b[3], double r, int line,
                    int mode, double first[3], load_t *ld)
{
    sim_state_t *st = c->st;
    orient_t *o = &st->o[oi];
    const double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
    const double A = dx * dx + dy * dy, r2 = r * r;
    long i0 = (long)floor((fmin(a[0], b[0]) - r - o->u0[0]) / o->s[0]);
    long i1 = (long)ceil((fmax(a[0], b[0]) + r - o->u0[0]) / o->s[0]);
    long j0 = (long)floor((fmin(a[1], b[1]) - r - o->u0[1]) / o->s[1]);
    long j1 = (long)ceil((fmax(a[1], b[1]) + r - o->u0[1]) / o->s[1]);
    i0 = i0 < 0 ? 0 : i0, j0 = j0 < 0 ? 0 : j0;
    i1 = i1 >= o->n[0] ? o->n[0] - 1 : i1, j1 = j1 >= o->n[1] ? o->n[1] - 1 : j1;
    double total = 0;
    int have_first = 0;
    for (long i = i0; i <= i1; i++) {
        const double pu = o->u0[0] + i * o->s[0] - a[0];
        for (long j = j0; j <= j1; j++) {
            const double pv = o->u0[1] + j * o->s[1] - a[1];
            const double C = pu * pu + pv * pv - r2;
            double tlo, thi;
            if (A < 1e-24) {
                if (!(C < 0))
                    continue;
                tlo = 0, thi = 1;
            } else {
                const double B = pu * dx + pv * dy, disc = B * B - A * C;
                if (!(disc > 0))
                    continue;
                const double sq = sqrt(disc);
                tlo = (B - sq) / A, thi = (B + sq) / A;
                if (tlo >= 1 || thi <= 0)
                    continue;
                tlo = tlo < 0 ? 0 : tlo;
                thi = thi > 1 ? 1 : thi;
            }
            const double z = c->cone > 0
                                 ? cone_low(a[2], pu, pv, dx, dy, dz, A, c->cone, tlo, thi)
                                 : a[2] + (dz >= 0 ? tlo : thi) * dz;
            const long k = i * o->n[1] + j;
            if (mode == 0 && !(z < o->H[k]))
                continue;
            /* EPS: the map holds floats, and a retract out of a slot starts exactly at its floor */
            const double hi = fmin((double)o->H[k], o->top);
            double len = 0;
            if ((mode != 0 || ld) && z < hi - SIM_EPS &&
                material_in_column(st, oi, o->u0[0] + i * o->s[0], o->u0[1] + j * o->s[1], z, hi,
                                   c->h, 4096, &len)) {
                if (!have_first && first) {
                    first[0] = o->u0[0] + i * o->s[0], first[1] = o->u0[1] + j * o->s[1];
                    first[2] = z;
                    have_first = 1;
                }
                if (mode == 1)
                    return 1;
                total += len * o->s[0] * o->s[1];
                if (ld) {
                    int q = (int)(tlo * ld->np);
                    q = q < 0 ? 0 : q >= ld->np ? ld->np - 1 : q;
                    ld->vol[q] += len * o->s[0] * o->s[1];
                    ld->deep[q] = fmax(ld->deep[q], len);
                }
            }
            if (mode == 0) {
                /* a column's material is read before it is carved, and a sweep reads no other
                 * column of this map: measuring while carving (ld) is measuring before */
                o->H[k] = (float)z;
                o->ln[k] = line;
                o->used = 1;
            }
        }
    }
    return total;
}

/* ---- the tool assembly: holder, shank, flute length, fixture ------------------------------- */

#define ASM_MAX_CYL 48
#define PART_NOSE 4 /* after TOOL_PART_*: the machine's spindle nose above the gauge line */

/* The assembly as cylinders along the tool axis, z above the tip (tools_profile; cones become a
 * few steps of the smaller radius of each step, so a step never reaches outside the cone). */
typedef struct {
    double z0, z1, r;
    int part;
} cyl_t;

typedef struct {
    int ok;              /* the assembly is known (else: the cutter alone, no flute check) */
    double R, flute;     /* cutter radius, flute length */
    int n, n_shank;      /* c[0]: the flutes; c[1..n_shank): neck, shank; c[n_shank..n): holder
                            and spindle nose */
    cyl_t c[ASM_MAX_CYL];
    double rmax, ztop;   /* widest radius; top of the stack above the tip */
    double stickout;
    char holder[16];
} assembly_t;

static const char *part_name(int part)
{
    return part == PART_NOSE ? "spindle nose" : tools_part_name(part);
}

static void add_cyl(assembly_t *as, double z0, double z1, double r, int part)
{
    if (as->n >= ASM_MAX_CYL || !(z1 > z0) || !(r > 0))
        return;
    as->c[as->n++] = (cyl_t){z0, z1, r, part};
    as->rmax = fmax(as->rmax, r);
    as->ztop = fmax(as->ztop, z1);
}

/* The assembly of tool t (its defaults filled when the table did not give them: a program's
 * own tool list) on machine m. */
static void build_assembly(const tool_t *t, const machfile_t *m, assembly_t *as)
{
    memset(as, 0, sizeof *as);
    tool_t tt = *t;
    /* the pass depth is not the assembly's: a header's doc= deeper than the flutes (which
     * tools_default_assembly refuses) must not cost the holder and shank checks; the overload
     * check judges it on its own, at the tool change */
    tt.max_doc = 0;
    as->R = 0.5 * tt.diameter;
    as->ok = tt.stickout > 0 && tt.flute_len > 0;
    if (!as->ok) {
        as->ok = tools_default_assembly(&tt) == 0 && tt.stickout > 0 && tt.flute_len > 0;
    }
    if (!as->ok) {
        /* unknown: the cutter alone up to the gauge line */
        as->flute = INFINITY;
        add_cyl(as, 0, fmax(tt.length, 1e-3), as->R, TOOL_PART_FLUTE);
        as->n_shank = as->n;
    } else {
        as->flute = tt.flute_len;
        as->stickout = tt.stickout;
        snprintf(as->holder, sizeof as->holder, "%s", tt.holder_name);
        tool_seg_t seg[TOOL_MAX_SEGS];
        int ns = tools_profile(&tt, seg);
        as->n_shank = -1;
        for (int i = 0; i < ns; i++) {
            const tool_seg_t *g = &seg[i];
            if (g->part == TOOL_PART_HOLDER && as->n_shank < 0)
                as->n_shank = as->n;
            if (g->part != TOOL_PART_HOLDER || fabs(g->r1 - g->r0) < 1e-9) {
                add_cyl(as, g->z0, g->z1, fmax(g->r0, g->r1), g->part);
                continue;
            }
            int k = (int)ceil(fabs(g->r1 - g->r0) / 1.0);
            k = k < 1 ? 1 : k > 8 ? 8 : k;
            for (int j = 0; j < k; j++) {
                double za = g->z0 + (g->z1 - g->z0) * j / k, zb = g->z0 + (g->z1 - g->z0) * (j + 1) / k;
                double ra = g->r0 + (g->r1 - g->r0) * j / k, rb = g->r0 + (g->r1 - g->r0) * (j + 1) / k;
                add_cyl(as, za, zb, fmin(ra, rb), g->part);
            }
        }
        if (as->n_shank < 0)
            as->n_shank = as->n;
    }
    if (m->spindle_nose_d > 0 && m->spindle_nose_len > 0 && tt.length > 0)
        add_cyl(as, tt.length, tt.length + m->spindle_nose_len, 0.5 * m->spindle_nose_d, PART_NOSE);
}

/* The findings of one move, gathered over its chords and reported once. */
enum { HIT_HOLDER = 0, HIT_SHANK, HIT_FLUTE, HIT_FIXTURE, HIT_BELOW, HIT_N };
typedef struct {
    int hit;
    double depth, vol, pos[3];
    int part;
    char what[24];
    double aux;          /* below-fixture: the floor's work z (NAN when tilted) */
    int quick;           /* this kind has had its max_per_kind findings: only whether it
                            happens counts (the first hit ends the search) */
    int n_noted;         /* findings of this kind so far */
} hit_t;

static void hit_add(hit_t *ht, double depth, double vol, const double pos[3], int part,
                    const char *what)
{
    ht->vol += vol;
    if (!ht->hit || depth > ht->depth) {
        ht->depth = depth;
        memcpy(ht->pos, pos, sizeof ht->pos);
        ht->part = part;
        if (what)
            snprintf(ht->what, sizeof ht->what, "%s", what);
    }
    ht->hit = 1;
}

/* The t-interval (clamped to [0, 1]) in which the axis a + t (b − a) passes within sqrt(r2) of
 * the column at p − a = (pu, pv); 0 when never. */
static inline int cover(double pu, double pv, double dx, double dy, double A, double r2,
                        double *tlo, double *thi)
{
    const double C = pu * pu + pv * pv - r2;
    if (A < 1e-24) {
        if (!(C < 0))
            return 0;
        *tlo = 0, *thi = 1;
        return 1;
    }
    const double B = pu * dx + pv * dy, disc = B * B - A * C;
    if (!(disc > 0))
        return 0;
    const double sq = sqrt(disc);
    double lo = (B - sq) / A, hi = (B + sq) / A;
    if (lo >= 1 || hi <= 0)
        return 0;
    *tlo = lo < 0 ? 0 : lo;
    *thi = hi > 1 ? 1 : hi;
    return 1;
}

/* Material in column k (at work u, v) of orientation oi strictly between zlo and zhi, for the
 * crash checks: material_in_column with the column's clear[] bound, which a query that reaches up
 * to where the column is known empty lowers when it finds nothing (a holder passing over cleared
 * ground again costs a comparison). */
static int crash_material(ctx_t *c, int oi, long k, double u, double v, double zlo, double zhi,
                          double *len)
{
    orient_t *o = &c->st->o[oi];
    const double empty = fmin((double)o->H[k], fmin(o->top, (double)o->clear[k]));
    const double hi = fmin(zhi, empty);
    if (!(zlo < hi - CRASH_TOL))
        return 0;
    if (material_in_column(c->st, oi, u, v, zlo, hi, c->h, CRASH_NS, len) && *len > CRASH_TOL)
        return 1;
    if (zhi >= empty && zlo < o->clear[k])
        o->clear[k] = (float)zlo;
    return 0;
}

/* Material the assembly above the flutes touches, and material above tip + flute length inside
 * the cutter's footprint, for the tip moving from a to b (work frame) in orientation oi, read
 * before this chord lowers the map. pass 0: flutes (feeds only) and neck/shank outside the
 * footprint; pass 1: holder and spindle nose. */
static void material_pass(ctx_t *c, int oi, const double a[3], const double b[3],
                          const assembly_t *as, int pass, int flute, double rr, int stride,
                          int stamp, hit_t *hits)
{
    sim_state_t *st = c->st;
    orient_t *o = &st->o[oi];
    const double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
    const double A = dx * dx + dy * dy, R2 = as->R * as->R;
    const double lim = o->top - CRASH_TOL, zmin = fmin(a[2], b[2]);
    if (fmax(a[0], b[0]) + rr < o->lo[0] || fmin(a[0], b[0]) - rr > o->hi[0] ||
        fmax(a[1], b[1]) + rr < o->lo[1] || fmin(a[1], b[1]) - rr > o->hi[1])
        return;
    int idx[ASM_MAX_CYL], ni = 0;
    const int c0 = pass == 0 ? 1 : as->n_shank, c1 = pass == 0 ? as->n_shank : as->n;
    for (int q = c0; q < c1; q++)
        if ((pass == 1 || as->c[q].r > as->R + 1e-9) && zmin + as->c[q].z0 < lim)
            idx[ni++] = q;
    if (!ni && !flute)
        return;
    hit_t *hf = &hits[HIT_FLUTE], *hs = &hits[pass == 0 ? HIT_SHANK : HIT_HOLDER];
    /* the lowest any part of this pass comes: a column known empty above it is skipped */
    double lowest = flute ? zmin + as->flute : INFINITY;
    for (int q = 0; q < ni; q++)
        lowest = fmin(lowest, zmin + as->c[idx[q]].z0);
    int *sp = pass == 0 ? o->stamp_s : o->stamp_h;
    long i0 = (long)floor((fmin(a[0], b[0]) - rr - o->u0[0]) / o->s[0]);
    long i1 = (long)ceil((fmax(a[0], b[0]) + rr - o->u0[0]) / o->s[0]);
    long j0 = (long)floor((fmin(a[1], b[1]) - rr - o->u0[1]) / o->s[1]);
    long j1 = (long)ceil((fmax(a[1], b[1]) + rr - o->u0[1]) / o->s[1]);
    i0 = i0 < 0 ? 0 : i0, j0 = j0 < 0 ? 0 : j0;
    i1 = i1 >= o->n[0] ? o->n[0] - 1 : i1, j1 = j1 >= o->n[1] ? o->n[1] - 1 : j1;
    if (stride > 1) {
        i0 -= i0 % stride;
        j0 -= j0 % stride;
    }
    const double cell = o->s[0] * o->s[1] * stride * stride;
    for (long i = i0; i <= i1; i += stride) {
        const double u = o->u0[0] + i * o->s[0], pu = u - a[0];
        if (hs->quick && hs->hit && (!flute || (hf->quick && hf->hit)))
            return;
        for (long j = j0; j <= j1; j += stride) {
            const double v = o->u0[1] + j * o->s[1], pv = v - a[1];
            const long k = i * o->n[1] + j;
            const double Hk = fmin((double)o->H[k], o->top);
            if (!(lowest < fmin(Hk, (double)o->clear[k]) - CRASH_TOL))
                continue;
            double tlo, thi, len = 0;
            if (pass == 0 && cover(pu, pv, dx, dy, A, R2, &tlo, &thi)) {
                if (!flute || (hf->quick && hf->hit))
                    continue;
                const double zb = a[2] + (dz >= 0 ? tlo : thi) * dz + as->flute;
                if (zb < Hk - CRASH_TOL && crash_material(c, oi, k, u, v, zb, Hk, &len)) {
                    double pos[3] = {u, v, zb};
                    hit_add(&hits[HIT_FLUTE], len, len * cell, pos, TOOL_PART_FLUTE, NULL);
                }
                continue;
            }
            if (hs->quick && hs->hit)
                continue;
            double zb = INFINITY, zt = -INFINITY;
            int part = -1;
            for (int q = 0; q < ni; q++) {
                const cyl_t *cy = &as->c[idx[q]];
                if (!cover(pu, pv, dx, dy, A, cy->r * cy->r, &tlo, &thi))
                    continue;
                const double tl = a[2] + (dz >= 0 ? tlo : thi) * dz;
                const double th = a[2] + (dz >= 0 ? thi : tlo) * dz;
                if (tl + cy->z0 < zb)
                    zb = tl + cy->z0, part = cy->part;
                zt = fmax(zt, th + cy->z1);
            }
            const double hi = fmin(zt, Hk);
            if (part < 0 || !(zb < hi - CRASH_TOL))
                continue;
            if (crash_material(c, oi, k, u, v, zb, hi, &len)) {
                double pos[3] = {u, v, zb};
                int fresh = sp[k] != stamp;
                sp[k] = stamp;
                hit_add(hs, len, fresh ? len * cell : 0, pos, part, NULL);
            }
        }
    }
}

static int ensure_stamps(orient_t *o)
{
    if (o->stamp_s)
        return 0;
    size_t nc = (size_t)o->n[0] * o->n[1];
    o->stamp_s = cnc_calloc(nc, sizeof *o->stamp_s);
    o->stamp_h = cnc_calloc(nc, sizeof *o->stamp_h);
    o->clear = cnc_calloc(nc, sizeof *o->clear);
    if (!o->stamp_s || !o->stamp_h || !o->clear)
        return CNC_ENOMEM;
    for (size_t k = 0; k < nc; k++)
        o->clear[k] = INFINITY;
    return 0;
}

/* Material checks of one chord (cheap bounding tests first: only parts whose bottom comes below
 * the stock's top in this orientation are swept). */
static int material_checks(ctx_t *c, int oi, const double a[3], const double b[3],
                           const assembly_t *as, int feed, int stamp, hit_t *hits)
{
    orient_t *o = &c->st->o[oi];
    const double lim = o->top - CRASH_TOL, zmin = fmin(a[2], b[2]);
    const int flute = feed && as->ok && zmin + as->flute < lim;
    double rs = flute ? as->R : 0, rh = 0;
    for (int q = 1; q < as->n_shank; q++)
        if (as->c[q].r > as->R + 1e-9 && zmin + as->c[q].z0 < lim)
            rs = fmax(rs, as->c[q].r);
    for (int q = as->n_shank; q < as->n; q++)
        if (zmin + as->c[q].z0 < lim)
            rh = fmax(rh, as->c[q].r);
    if (rs <= 0 && rh <= 0)
        return 0;
    if (hits[HIT_HOLDER].quick && hits[HIT_HOLDER].hit)
        rh = 0;
    if (hits[HIT_SHANK].quick && hits[HIT_SHANK].hit && (!flute || (hits[HIT_FLUTE].quick && hits[HIT_FLUTE].hit)))
        rs = 0;
    if (rs <= 0 && rh <= 0)
        return 0;
    CNC_TRY(ensure_stamps(o));
    if (rs > 0)
        material_pass(c, oi, a, b, as, 0, flute, fmax(rs, as->R), 1, stamp, hits);
    if (rh > 0) {
        /* the holder: every few columns (24 across its radius at least) */
        int stride = (int)(rh / (24 * fmax(o->s[0], o->s[1])));
        material_pass(c, oi, a, b, as, 1, 0, rh, stride < 1 ? 1 : stride, stamp, hits);
    }
    return 0;
}

static inline int boxes_overlap(const double alo[3], const double ahi[3], const double blo[3],
                                const double bhi[3])
{
    for (int k = 0; k < 3; k++)
        if (ahi[k] <= blo[k] + CRASH_TOL || alo[k] >= bhi[k] - CRASH_TOL)
            return 0;
    return 1;
}

/* Penetration of a set-up-frame point into a solid (> 0 inside): the distance to its surface. */
static double point_pen(const mf_solid_t *so, const double p[3])
{
    double pen = fmin(p[2] - so->lo[2], so->hi[2] - p[2]);
    if (so->shape == MF_SOLID_CYL)
        return fmin(pen, so->r - hypot(p[0], p[1]));
    for (int k = 0; k < 2; k++)
        pen = fmin(pen, fmin(p[k] - so->lo[k], so->hi[k] - p[k]));
    return pen;
}

/* Penetration of a cylinder about the set-up z (axis through (x, y), z from zl to zh, radius r)
 * into a solid: the smaller of the overlap along z and across; <= 0: apart. */
static double zcyl_pen(const mf_solid_t *so, double x, double y, double zl, double zh, double r)
{
    const double oz = fmin(zh, so->hi[2]) - fmax(zl, so->lo[2]);
    if (!(oz > 0))
        return 0;
    double pxy;
    if (so->shape == MF_SOLID_CYL) {
        pxy = r + so->r - hypot(x, y);
    } else {
        const double ex = fmax(fmax(so->lo[0] - x, 0), x - so->hi[0]);
        const double ey = fmax(fmax(so->lo[1] - y, 0), y - so->hi[1]);
        if (ex > 0 || ey > 0)
            pxy = r - hypot(ex, ey);
        else
            pxy = r + fmin(fmin(x - so->lo[0], so->hi[0] - x), fmin(y - so->lo[1], so->hi[1] - y));
    }
    return fmin(oz, pxy);
}

static inline void to_setup(const orient_t *o, const double w[3], double s[3])
{
    double v[3] = {w[0] - o->df[0], w[1] - o->df[1], w[2] - o->df[2]};
    for (int a = 0; a < 3; a++)
        s[a] = o->Rf[a] * v[0] + o->Rf[3 + a] * v[1] + o->Rf[6 + a] * v[2];
}

/* Any part of the assembly (flutes included) inside a fixture or table solid, stepping the tip
 * from a to b at about a cell: exact for cylinders about the set-up z (table untilted or turned
 * half a turn), sampled discs (rings of 12 and 6 points and the axis, every 2 mm or less along
 * the axis) when tilted. */
static void fixture_check(ctx_t *c, int oi, const double a[3], const double b[3],
                          const assembly_t *as, hit_t *hits)
{
    const sim_state_t *st = c->st;
    const orient_t *o = &st->o[oi];
    const setup_t *u = &st->su[o->su];
    if (!u->nsol || (hits[HIT_FIXTURE].quick && hits[HIT_FIXTURE].hit))
        return;
    double lo[3], hi[3];
    for (int k = 0; k < 2; k++)
        lo[k] = fmin(a[k], b[k]) - as->rmax, hi[k] = fmax(a[k], b[k]) + as->rmax;
    lo[2] = fmin(a[2], b[2]), hi[2] = fmax(a[2], b[2]) + as->ztop;
    if (!boxes_overlap(lo, hi, o->fulo, o->fuhi))
        return;
    int cand[MF_MAX_SOLIDS], nc = 0;
    for (int q = 0; q < u->nsol; q++)
        if (boxes_overlap(lo, hi, o->flo[q], o->fhi[q]))
            cand[nc++] = q;
    if (!nc)
        return;
    const double L = dist3(a, b);
    int ns = (int)ceil(L / (o->fix_z ? c->h : fmax(c->h, 1.0)));
    ns = ns < 1 ? 1 : ns > 4096 ? 4096 : ns;
    for (int k = 0; k <= ns; k++) {
        const double t = (double)k / ns;
        const double w[3] = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
        for (int ci = 0; ci < as->n; ci++) {
            const cyl_t *cy = &as->c[ci];
            const double clo[3] = {w[0] - cy->r, w[1] - cy->r, w[2] + cy->z0};
            const double chi[3] = {w[0] + cy->r, w[1] + cy->r, w[2] + cy->z1};
            for (int qi = 0; qi < nc; qi++) {
                const int q = cand[qi];
                if (!boxes_overlap(clo, chi, o->flo[q], o->fhi[q]))
                    continue;
                const mf_solid_t *so = &u->sol[q];
                double pen = 0;
                if (o->fix_z) {
                    double s[3];
                    to_setup(o, w, s);
                    double za = s[2] + o->fix_z * cy->z0, zb = s[2] + o->fix_z * cy->z1;
                    pen = zcyl_pen(so, s[0], s[1], fmin(za, zb), fmax(za, zb), cy->r);
                } else {
                    int nz = (int)ceil((cy->z1 - cy->z0) / fmin(2.0, fmax(cy->r, 0.5)));
                    nz = nz < 1 ? 1 : nz > 64 ? 64 : nz;
                    for (int iz = 0; iz <= nz; iz++) {
                        const double z = cy->z0 + (cy->z1 - cy->z0) * iz / nz;
                        for (int ip = 0; ip < 19; ip++) {
                            /* the rim as the 12-gon around the circle (r / cos 15 deg), so
                             * that a box corner between two samples is never missed */
                            const double rr = ip == 0    ? 0
                                              : ip <= 12 ? cy->r / cos(M_PI / 12)
                                                         : 0.5 * cy->r;
                            const double ph = ip <= 12 ? ip * M_PI / 6 : (ip - 13) * M_PI / 3;
                            const double p[3] = {w[0] + rr * cos(ph), w[1] + rr * sin(ph), w[2] + z};
                            double s[3];
                            to_setup(o, p, s);
                            pen = fmax(pen, point_pen(so, s));
                        }
                    }
                }
                if (pen > CRASH_TOL) {
                    hit_add(&hits[HIT_FIXTURE], pen, 0, w, cy->part, so->name);
                    if (hits[HIT_FIXTURE].quick)
                        return;
                }
            }
        }
    }
}

/* The tip below the fixture's floor (machfile_floor_z, set-up frame) while the cutter's disc
 * overlaps the stock's footprint there: a cut into the grip. Skipped with no fixture. */
static void below_check(ctx_t *c, int oi, const double a[3], const double b[3], double R,
                        hit_t *hits)
{
    if (c->o->mach.fix.kind == MF_FIX_NONE)
        return;
    const orient_t *o = &c->st->o[oi];
    const setup_t *u = &c->st->su[o->su];
    double sa[3], sb[3];
    to_setup(o, a, sa);
    to_setup(o, b, sb);
    const double fz = u->floor_z;
    if (fmin(sa[2], sb[2]) >= fz - CRASH_TOL)
        return;
    double t0 = 0, t1 = 1;
    if (sa[2] > fz)
        t0 = (sa[2] - fz) / (sa[2] - sb[2]);
    if (sb[2] > fz)
        t1 = (fz - sa[2]) / (sb[2] - sa[2]);
    const double R2 = fmax(R, 1e-6) * fmax(R, 1e-6);
    const int ns = fabs(sa[0] - sb[0]) + fabs(sa[1] - sb[1]) > 1e-9 ? 32 : 1;
    for (int k = 0; k <= ns; k++) {
        const double t = t0 + (t1 - t0) * k / ns;
        double p[3];
        for (int q = 0; q < 3; q++)
            p[q] = sa[q] + t * (sb[q] - sa[q]);
        const double ex = fmax(fabs(p[0]) - u->Sh[0], 0), ey = fmax(fabs(p[1]) - u->Sh[1], 0);
        if (ex * ex + ey * ey >= R2 || !(p[2] < fz - CRASH_TOL))
            continue;
        double w[3];
        for (int q = 0; q < 3; q++)
            w[q] = a[q] + t * (b[q] - a[q]);
        hit_add(&hits[HIT_BELOW], fz - p[2], 0, w, TOOL_PART_FLUTE, NULL);
        hits[HIT_BELOW].aux = o->fix_z == 1 ? o->df[2] + fz : NAN;
    }
}

/* Report a move's gathered findings, one per kind. */
static int report_hits(ctx_t *c, int line, int tool, const assembly_t *as, const double *fz,
                       hit_t *hits)
{
    sim_result_t *r = c->r;
    const int mpk = c->o->max_per_kind;
    hit_t *h = &hits[HIT_HOLDER];
    if (h->hit)
        CNC_TRY(note(r, mpk, line, GC_NOTE_ERROR, "holder-collision", h->pos, h->vol, h->depth,
                     "the %s%s%s of T%d enters the material %.3f mm deep at X%.3f Y%.3f Z%.3f "
                     "(about %.3g mm³; stick-out %.3f mm)",
                     h->part == PART_NOSE ? "spindle nose" : "holder",
                     h->part != PART_NOSE && as->holder[0] ? " " : "",
                     h->part != PART_NOSE ? as->holder : "", tool, h->depth, h->pos[0], h->pos[1],
                     h->pos[2], h->vol, as->stickout));
    h = &hits[HIT_SHANK];
    if (h->hit)
        CNC_TRY(note(r, mpk, line, GC_NOTE_ERROR, "shank-collision", h->pos, h->vol, h->depth,
                     "the %s of T%d rubs the material above the flutes, %.3f mm deep at X%.3f "
                     "Y%.3f Z%.3f (about %.3g mm³)",
                     part_name(h->part), tool, h->depth, h->pos[0], h->pos[1], h->pos[2], h->vol));
    h = &hits[HIT_FLUTE];
    if (h->hit)
        CNC_TRY(note(r, mpk, line, GC_NOTE_ERROR, "flute-length", h->pos, h->vol, h->depth,
                     "T%d engages %.3f mm more than its flute length %.3f mm at X%.3f Y%.3f Z%.3f "
                     "(about %.3g mm³ above the flutes, simulated as cut)",
                     tool, h->depth, as->flute, h->pos[0], h->pos[1], h->pos[2], h->vol));
    h = &hits[HIT_FIXTURE];
    if (h->hit)
        CNC_TRY(note(r, mpk, line, GC_NOTE_ERROR, "fixture-collision", h->pos, 0, h->depth,
                     "the %s of T%d %s the %s, %.3f mm deep (tip at X%.3f Y%.3f Z%.3f)",
                     part_name(h->part), tool, h->part == TOOL_PART_FLUTE ? "hit" : "hits",
                     h->what, h->depth, h->pos[0], h->pos[1], h->pos[2]));
    h = &hits[HIT_BELOW];
    if (h->hit) {
        char where[48];
        if (isfinite(h->aux))
            snprintf(where, sizeof where, "Z%.3f", h->aux);
        else
            snprintf(where, sizeof where, "Z%.3f in the set-up frame", fz ? *fz : 0);
        CNC_TRY(note(r, mpk, line, GC_NOTE_ERROR, "below-fixture", h->pos, 0, h->depth,
                     "the tip of T%d goes %.3f mm below %s (%s) inside the stock's footprint, "
                     "a cut into the grip, at X%.3f Y%.3f Z%.3f",
                     tool, h->depth,
                     c->o->mach.fix.kind == MF_FIX_VISE ? "the vise jaws' top" : "the stock's bottom",
                     where, h->pos[0], h->pos[1], h->pos[2]));
    }
    for (int k = 0; k < HIT_N; k++) {
        int nn = hits[k].n_noted + hits[k].hit;
        memset(&hits[k], 0, sizeof hits[k]);
        hits[k].n_noted = nn;
        hits[k].quick = mpk > 0 && nn >= mpk;
    }
    return 0;
}

/* ---- overloads: the chip section against max_doc x D ---------------------------------------- */

/* A tool file's max_doc is the depth of a full-width slot; a pass of width ae may go to
 * ap = max_doc x D / ae at the same chip section and cutting force (Sandvik's side-milling rule,
 * the post's light cuts, docs/posts.md). So an end mill is overloaded where the cross-section it
 * removes, volume per length fed, exceeds max_doc x D, whatever wrote the program. The volume is
 * what each feed chord's carve removes, a column's material counted where the cutter first
 * covers it, as a mill moving across meets it: a steady cut gives exactly ap x ae per mm (the
 * cutter's disc at a chord's start is always clear: the move that brought it there cut it), and
 * since a column loses at most its depth below the final tip, a ramp down to ap measures at
 * most D x ap, at its end (the bottom's share, what the mill's end takes off a column while it
 * sinks over it, is in the column's depth). Pieces of a chord (at most half a diameter long) are
 * summed in a window of consecutive cutting pieces of the same tool until it holds a diameter of
 * feed, so that the lattice along a short chord's ends weighs little. Pieces that meet no
 * material (air) add neither volume nor length: a window that crossed a gap would otherwise
 * average an overload away. Rapids, index moves, set-ups and tool changes close the window (what
 * is left, under a diameter of feed, is not judged). A window averages: an inside corner's
 * momentary engagement, which rises for a fraction of a diameter, is not what it measures. */
typedef struct {
    double doc, D;        /* the loaded mill's max_doc and diameter, mm (doc 0: no check) */
    int tu;               /* its sim_tool_use_t */
    double v, l, deep;    /* the open window: volume, feed length, deepest engagement (ap) */
    int line0;            /* the window's first line */
    /* the worst overloaded window closed during the current move: one finding per move */
    int hit, hline0;
    double hsec, hlen, hvol, hdeep, hlim, hpos[3];
} load_win_t;

static void load_close(load_win_t *w)
{
    w->v = w->l = w->deep = 0;
    w->line0 = 0;
}

/* The limit on a window's section (mm²): max_doc x D x (1 + SIM_OVERLOAD_TOL), plus
 * SIM_OVERLOAD_SLACK_ROWS rows of map columns (spacing s) across the deepest engagement: the
 * lattice quantizes the width of a section (the columns within a cutter's radius, or between a
 * wall and the cutter's edge, are a whole number of rows: less than one row off) and the window's
 * two ends (the columns along the cutter's front arc, here or in the next window), each by up to
 * one row of columns ap deep. */
static double load_limit(const load_win_t *w, double s)
{
    return w->doc * w->D * (1 + SIM_OVERLOAD_TOL) + SIM_OVERLOAD_SLACK_ROWS * s * w->deep;
}

/* One feed chord a -> b of the loaded mill, carved: the volume it removed (returned: > 0 exactly
 * when sweep mode 1 would have said it cuts), measured piece by piece into the window, which is
 * judged each time it holds a diameter of feed. */
static double load_chord(ctx_t *c, int oi, const double a[3], const double b[3], double radius,
                         int line, load_win_t *w, load_t *ld)
{
    const double L = dist3(a, b);
    int np = (int)ceil(L / (0.5 * w->D));
    np = np < 1 ? 1 : np > LOAD_MAX_PIECES ? LOAD_MAX_PIECES : np;
    ld->np = np;
    memset(ld->vol, 0, (size_t)np * sizeof *ld->vol);
    memset(ld->deep, 0, (size_t)np * sizeof *ld->deep);
    const double vol = sweep(c, oi, a, b, radius, line, 0, NULL, ld);
    if (!(vol > 0) || !(L > 0))
        return vol; /* air, or a move of no length: nothing for the window */
    const orient_t *o = &c->st->o[oi];
    const double s = fmax(o->s[0], o->s[1]), allowed = w->doc * w->D;
    sim_result_t *r = c->r;
    for (int k = 0; k < np; k++) {
        if (!(ld->vol[k] > 0))
            continue;
        if (w->l == 0)
            w->line0 = line;
        w->v += ld->vol[k];
        w->l += L / np;
        w->deep = fmax(w->deep, ld->deep[k]);
        if (w->l < w->D * (1 - 1e-9))
            continue;
        const double sec = w->v / w->l, lim = load_limit(w, s);
        if (sec / allowed > r->max_load) {
            r->max_load = sec / allowed;
            r->max_load_line = line;
        }
        if (w->tu >= 0 && sec / allowed > r->tool[w->tu].max_load)
            r->tool[w->tu].max_load = sec / allowed;
        if (sec > lim && (!w->hit || sec > w->hsec)) {
            w->hit = 1;
            w->hline0 = w->line0;
            w->hsec = sec, w->hlen = w->l, w->hvol = w->v, w->hdeep = w->deep, w->hlim = lim;
            const double f = (double)(k + 1) / np;
            for (int q = 0; q < 3; q++)
                w->hpos[q] = a[q] + f * (b[q] - a[q]);
        }
        load_close(w);
    }
    return vol;
}

/* The move's worst overloaded window as its one "overload" finding. */
static int load_report(ctx_t *c, int line, int tool, load_win_t *w)
{
    if (!w->hit)
        return 0;
    w->hit = 0;
    sim_result_t *r = c->r;
    r->n_overloads++;
    if (w->tu >= 0)
        r->tool[w->tu].n_overloads++;
    char lines[32];
    if (w->hline0 > 0 && w->hline0 != line)
        snprintf(lines, sizeof lines, "lines %d-%d", w->hline0, line);
    else
        snprintf(lines, sizeof lines, "this line");
    return note(r, c->o->max_per_kind, line, GC_NOTE_WARNING, "overload", w->hpos, w->hvol,
                w->hdeep,
                "T%d (D%.3f, max_doc %.3f) removes a section of %.2f mm² (ap up to %.3f mm) over "
                "%.1f mm fed (%s): over max_doc x D = %.2f mm² (limit %.2f with the tolerance "
                "and the grid)",
                tool, w->D, w->doc, w->hsec, w->hdeep, w->hlen, lines, w->doc * w->D, w->hlim);
}

/* ---- the run -------------------------------------------------------------------------------- */

static const tool_t *find_tool(const tool_t *t, int n, int num)
{
    for (int i = 0; i < n; i++)
        if (t[i].number == num)
            return &t[i];
    return NULL;
}

static int tool_use(sim_result_t *r, int number, double dia)
{
    for (int i = 0; i < r->n_tools; i++)
        if (r->tool[i].number == number)
            return i;
    if (r->n_tools == 64)
        return -1;
    r->tool[r->n_tools].number = number;
    r->tool[r->n_tools].diameter = dia;
    return r->n_tools++;
}

static const char *axname = "XYZAB";

/* The move's end against the travel and rotary limits; 1 when it noted one. */
static int check_limits(ctx_t *c, const gc_move_t *m)
{
    const machfile_t *mf = &c->o->mach;
    for (int a = 0; a < 5; a++) {
        if (a >= 3 && !mf->has_axis[a]) {
            if (fabs(m->p[a]) > 1e-9) {
                CNC_TRY(note(c->r, c->o->max_per_kind, m->line, GC_NOTE_ERROR, "limit", m->p, 0, 0,
                             "%c%.3f: %s has no %c axis", axname[a], m->p[a], mf->name, axname[a]));
                return 1;
            }
            continue;
        }
        if (m->p[a] < mf->lim[a][0] - 1e-6 || m->p[a] > mf->lim[a][1] + 1e-6) {
            CNC_TRY(note(c->r, c->o->max_per_kind, m->line, GC_NOTE_ERROR, "limit", m->p, 0, 0,
                         "%c%.3f %s is outside %s's %c travel (%g..%g%s)", axname[a], m->p[a],
                         a < 3 ? "mm" : "deg", mf->name, axname[a], mf->lim[a][0], mf->lim[a][1],
                         a < 3 ? " mm from the work zero" : " deg"));
            return 1;
        }
    }
    return 0;
}

/* An arc's (or helix's) inside against the X/Y/Z travel: the in-plane extremes are where the
 * angle passes a quarter turn (the radius taken linearly from r1 to r2 along the sweep, as the
 * chords are), the helical axis is linear (its ends were checked). */
static int check_arc_limits(ctx_t *c, const gc_move_t *m, const double pos[3], const int pa[3],
                            double a0, double sweepang, double r1, double r2)
{
    const machfile_t *mf = &c->o->mach;
    if (!(fabs(sweepang) > 1e-12))
        return 0;
    const double lo = fmin(a0, a0 + sweepang), hi = fmax(a0, a0 + sweepang);
    long k0 = (long)ceil(lo / (M_PI / 2)), k1 = (long)floor(hi / (M_PI / 2));
    for (long k = k0; k <= k1; k++) {
        /* several turns: the extremes repeat; the first and the last turn hold the largest
         * radius of a spiral */
        if (k1 - k0 > 7 && k == k0 + 4)
            k = k1 - 3;
        const double th = k * (M_PI / 2), f = (th - a0) / sweepang, rr = r1 + f * (r2 - r1);
        double q[3];
        q[pa[0]] = m->c[0] + rr * cos(th);
        q[pa[1]] = m->c[1] + rr * sin(th);
        q[pa[2]] = pos[pa[2]] + f * (m->p[pa[2]] - pos[pa[2]]);
        for (int a = 0; a < 3; a++)
            if (q[a] < mf->lim[a][0] - 1e-6 || q[a] > mf->lim[a][1] + 1e-6) {
                CNC_TRY(note(c->r, c->o->max_per_kind, m->line, GC_NOTE_ERROR, "limit", q, 0, 0,
                             "the arc reaches %c%.3f mm on its way (at X%.3f Y%.3f Z%.3f), "
                             "outside %s's %c travel (%g..%g mm from the work zero)",
                             axname[a], q[a], q[0], q[1], q[2], mf->name, axname[a],
                             mf->lim[a][0], mf->lim[a][1]));
                return 1;
            }
    }
    return 0;
}

/* The retracted rule shared with the post (workcell_index_height): before an index or a tool
 * change the tip is above the sphere the stock and its workholding sweep about the pivot, or at
 * the machine top. */
static int check_retract(ctx_t *c, const double pos[5], int at_top, double idx_h, int line,
                         const char *what)
{
    if (at_top || pos[2] >= idx_h - 1e-3)
        return 0;
    return note(c->r, c->o->max_per_kind, line, GC_NOTE_ERROR, "no-retract", pos, 0, 0,
                "%s with the tool at Z%.3f, below the index clearance Z%.3f (retract first: "
                "G53 G0 Z0)", what, pos[2], idx_h);
}

int sim_run(const gc_prog_t *prog, const sim_opts_t *o, sim_result_t *r)
{
    memset(r, 0, sizeof *r);
    double t_start = cnc_now();
    CNC_CHECK(o->res >= 8 && o->res <= VOXEL_MAX_N - 4, CNC_EINVAL,
              "resolution %d is out of range [8, %d]", o->res, VOXEL_MAX_N - 4);
    CNC_CHECK(o->map_refine >= 1 && o->map_refine <= 8, CNC_EINVAL,
              "map refinement %g is out of range [1, 8]", o->map_refine);
    sim_state_t *st = cnc_calloc(1, sizeof *st);
    if (!st)
        return CNC_ENOMEM;
    r->st = st;
    /* the stock and the set-up frame (workcell_frame_init, as the post places it) */
    double size[3];
    if (o->plan)
        plan_stock_size_mm(o->plan, size);
    else
        memcpy(size, o->stock_mm, sizeof size);
    workcell_frame_t frame;
    CNC_TRY(workcell_frame_init(&frame, &o->mach, size, o->origin));
    for (int a = 0; a < 3; a++)
        st->S[a] = 0.5 * size[a];
    memcpy(st->c0, frame.c0, sizeof st->c0);
    memcpy(st->P, frame.pivot, sizeof st->P);
    const double idx_h = workcell_index_height(&frame, &o->mach);
    if (o->plan)
        memcpy(r->out_offset, o->plan->norm.center, sizeof r->out_offset);
    else
        memcpy(r->out_offset, st->c0, sizeof r->out_offset);
    /* the grid: isotropic cells, res along the longest side, one cell of air around */
    const double h = fmax(size[0], fmax(size[1], size[2])) / o->res;
    int n[3];
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        n[a] = (int)ceil(size[a] / h - 1e-9) + 2;
        lo[a] = -0.5 * n[a] * h, hi[a] = 0.5 * n[a] * h;
    }
    CNC_TRY(grid_init(&r->g, lo, hi, n));
    r->h = h;
    r->gouge_tol = o->gouge_tol_mm > 0 ? o->gouge_tol_mm : 1.01 * h;
    ctx_t c = {.o = o, .r = r, .st = st, .h = h, .g = &r->g};
    const tool_t *tools = o->tools ? o->tools : prog->tools;
    const int n_tools = o->tools ? o->n_tools : prog->n_tools;
    const char *tname = o->tools ? (o->tools_name ? o->tools_name : "the tool table")
                                 : "the program's tool list";
    const int mpk = o->max_per_kind;
    const double arc_tol = 0.05 * h;

    /* interpreter notes come first */
    for (int i = 0; i < prog->n_notes; i++) {
        const gc_note_t *gn = &prog->notes[i];
        CNC_TRY(note(r, mpk, gn->line, gn->level, gn->kind, NULL, 0, 0, "%s", gn->text));
    }
    /* the plan the program was posted from (its header's hash) against the plan given */
    if (o->plan) {
        const uint32_t crc = canon_plan_crc32(o->plan);
        if (prog->plan_crc_line > 0 && prog->plan_crc != crc)
            CNC_TRY(note(r, mpk, prog->plan_crc_line, GC_NOTE_WARNING, "plan-mismatch", NULL, 0, 0,
                         "the program was posted from another plan (CRC-32 %08x; the plan given "
                         "has %08x): its stock, and the comparisons with it, may not be this "
                         "program's", (unsigned)prog->plan_crc, (unsigned)crc));
        else if (prog->plan_crc_line == 0)
            CNC_TRY(note(r, mpk, 0, GC_NOTE_INFO, "plan-unverified", NULL, 0, 0,
                         "the program carries no (PLAN CRC32 ...) line, so it is not checked "
                         "against the plan given (CRC-32 %08x)", (unsigned)crc));
    }
    /* the machine starts homed: at its Z top (the program's first move starts there) */
    double pos[5] = {0, 0, o->mach.lim[MF_Z][1], 0, 0};
    int at_top = 1, spindle = 0, tool = -1, tu = -1;
    double radius = 0, tool_feed = 0; /* the loaded tool's; its feed from the table (0: none) */
    int have_tool = 0, warned_notool = 0, mill = 0;
    assembly_t as;
    memset(&as, 0, sizeof as);
    hit_t hits[HIT_N];
    memset(hits, 0, sizeof hits);
    load_win_t lw;
    memset(&lw, 0, sizeof lw);
    lw.tu = -1;
    load_t ld;
    const double zero4[4] = {0, 0, 0, 0};
    int su = setup_find(&c, 0, zero4);
    if (su < 0)
        return su;
    double ab0[2] = {0, 0};
    int cur = orientation(&c, ab0, su);
    if (cur < 0)
        return cur;
    r->move_end_s = cnc_calloc((size_t)(prog->n > 0 ? prog->n : 1), sizeof *r->move_end_s);
    if (!r->move_end_s)
        return CNC_ENOMEM;
    r->n_timeline = prog->n;
    /* the time of each line (the cycle-time warning names the largest) */
    int max_line = prog->n_lines;
    for (int mi = 0; mi < prog->n; mi++)
        max_line = prog->m[mi].line > max_line ? prog->m[mi].line : max_line;
    double *line_s = cnc_calloc((size_t)max_line + 1, sizeof *line_s);
    if (!line_s)
        return CNC_ENOMEM;
    double t_prev = 0;
    int rc = 0;
#define TRY(x)                                                                                   \
    do {                                                                                         \
        if ((rc = (x)) < 0)                                                                      \
            goto out;                                                                            \
    } while (0)
    for (int mi = 0; mi < prog->n; mi++) {
        const gc_move_t *m = &prog->m[mi];
        const double *fz = &st->su[st->o[cur].su].floor_z;
        switch (m->kind) {
        case GC_TRAVERSE:
        case GC_FEED:
        case GC_ARC: {
            r->n_moves++;
            TRY(check_limits(&c, m));
            const int lim_noted = rc > 0;
            const int rot = fabs(m->p[3] - pos[3]) > 1e-9 || fabs(m->p[4] - pos[4]) > 1e-9;
            const double L = dist3(pos, m->p);
            if (rot || m->kind == GC_TRAVERSE)
                load_close(&lw);
            if (rot) {
                TRY(check_retract(&c, pos, at_top, idx_h, m->line, "index move"));
                r->n_index++;
                double rt = fmax(fabs(m->p[3] - pos[3]), fabs(m->p[4] - pos[4])) / o->mach.rapid_ab * 60;
                if (m->kind == GC_TRAVERSE) {
                    double t = fmax(rt, L / o->mach.rapid_xyz * 60) + o->mach.index_s;
                    r->index_s += t;
                    r->rapid_mm += L;
                } else {
                    TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "rotary-feed", m->p, 0, 0,
                             "feed move with simultaneous A/B motion: its cut is not simulated "
                             "(3+2 only)"));
                    double t = m->f > 0 ? L / m->f * 60 : 0;
                    r->feed_s += fmax(t, rt);
                    r->feed_mm += L;
                }
                double ab[2] = {m->p[3], m->p[4]};
                if ((cur = orientation(&c, ab, st->o[cur].su)) < 0) {
                    rc = cur;
                    goto out;
                }
                break;
            }
            if (m->kind == GC_TRAVERSE) {
                r->rapid_s += L / o->mach.rapid_xyz * 60;
                if (tu >= 0)
                    r->tool[tu].rapid_s += L / o->mach.rapid_xyz * 60;
                r->rapid_mm += L;
                if (!at_top && !(m->flags & GC_F_HOMEZ) && fmin(pos[2], m->p[2]) < st->o[cur].top &&
                    L > 0) {
                    double first[3] = {0, 0, 0};
                    double rr = have_tool ? radius : 0;
                    double vol = sweep(&c, cur, pos, m->p, rr, m->line, 2, first, NULL);
                    if (vol > 0)
                        TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "rapid-in-material", first, vol,
                                 0, "rapid move through material (about %.3g mm³) at X%.3f "
                                    "Y%.3f Z%.3f", vol, first[0], first[1], first[2]));
                    if (have_tool && radius > 0)
                        TRY(material_checks(&c, cur, pos, m->p, &as, 0, mi + 1, hits));
                }
                if (have_tool && radius > 0 && L > 0) {
                    fixture_check(&c, cur, pos, m->p, &as, hits);
                    below_check(&c, cur, pos, m->p, radius, hits);
                }
                TRY(report_hits(&c, m->line, tool, &as, fz, hits));
                break;
            }
            /* feed: a line, or an arc cut into chords */
            double len = L;
            if (m->f <= 0)
                TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "zero-feed", m->p, 0, 0,
                         "feed move with no feed rate (F0 or no F yet)"));
            int nseg = 1;
            double a0 = 0, sweepang = 0, r1 = 0, r2 = 0;
            static const int ax[3][3] = {{0, 1, 2}, {2, 0, 1}, {1, 2, 0}};
            const int *pa = ax[m->kind == GC_ARC ? m->plane - 17 : 0];
            if (m->kind == GC_ARC) {
                double sx = pos[pa[0]] - m->c[0], sy = pos[pa[1]] - m->c[1];
                double ex = m->p[pa[0]] - m->c[0], ey = m->p[pa[1]] - m->c[1];
                r1 = hypot(sx, sy), r2 = hypot(ex, ey);
                a0 = atan2(sy, sx);
                double a1 = atan2(ey, ex), dth = a1 - a0;
                int tn = abs(m->turns);
                if (m->turns > 0) {
                    while (dth <= 1e-12)
                        dth += 2 * M_PI;
                } else {
                    while (dth >= -1e-12)
                        dth -= 2 * M_PI;
                }
                sweepang = dth + (m->turns > 0 ? 1 : -1) * 2 * M_PI * (tn - 1);
                double rm = fmax(r1, r2);
                double step = rm > arc_tol ? 2 * acos(1 - arc_tol / rm) : M_PI / 2;
                nseg = (int)ceil(fabs(sweepang) / fmin(step, M_PI / 8));
                if (nseg < 1)
                    nseg = 1;
                if (nseg > 100000)
                    nseg = 100000;
                double rmean = 0.5 * (r1 + r2), dax = m->p[pa[2]] - pos[pa[2]];
                len = hypot(fabs(sweepang) * rmean, dax);
                if (!lim_noted)
                    TRY(check_arc_limits(&c, m, pos, pa, a0, sweepang, r1, r2));
            }
            r->feed_mm += len;
            double t = m->f > 0 ? len / m->f * 60 : 0;
            r->feed_s += t;
            if (tu >= 0) {
                r->tool[tu].cut_mm += len;
                r->tool[tu].feed_s += t;
            }
            double prev[3] = {pos[0], pos[1], pos[2]};
            int spindle_noted = 0, link_noted = 0;
            /* a link: a straight feed at the machine's link feed, to within the F word's
             * rounding (an inch program's whole in/min: 12.7 mm/min), and faster than the
             * tool's own feed where its table gives one (docs/sim.md "Links") */
            const double link_tol = fmax(13, 0.005 * o->mach.link_feed);
            const int link = m->kind == GC_FEED && o->mach.link_feed > 0 &&
                             m->f >= o->mach.link_feed - link_tol &&
                             !(tool_feed > 0 && m->f <= tool_feed * (1 + 1e-9));
            /* A straight plunge: an end mill fed down steeper than SIM_PLUNGE_DEG into material
             * (deeper than SIM_PLUNGE_TOL_MM: a descent onto the stock's top, rounded to the
             * program's decimals, is none). Drills plunge; mills ramp (docs/sim.md "Plunges"). */
            if (have_tool && radius > 0 && mill && m->kind == GC_FEED &&
                pos[2] - m->p[2] > SIM_PLUNGE_TOL_MM &&
                pos[2] - m->p[2] > tan(SIM_PLUNGE_DEG / 180 * M_PI) * hypot(m->p[0] - pos[0],
                                                                            m->p[1] - pos[1])) {
                const double qt[3] = {m->p[0], m->p[1], m->p[2] + SIM_PLUNGE_TOL_MM};
                double first[3] = {0, 0, 0};
                if (sweep(&c, cur, pos, qt, radius, m->line, 1, first, NULL) > 0) {
                    r->n_plunges++;
                    if (tu >= 0)
                        r->tool[tu].n_plunges++;
                    TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "plunge", first, 0,
                             pos[2] - m->p[2],
                             "T%d, an end mill, plunges straight into material (Z%.3f to Z%.3f, "
                             "%.3f mm across): ramp in, or plunge over open space or a drilled "
                             "hole", tool, pos[2], m->p[2], hypot(m->p[0] - pos[0],
                                                                  m->p[1] - pos[1])));
                }
            }
            for (int k = 1; k <= nseg; k++) {
                double q[3];
                if (m->kind == GC_ARC) {
                    double f = (double)k / nseg, th = a0 + f * sweepang, rr = r1 + f * (r2 - r1);
                    q[pa[0]] = m->c[0] + rr * cos(th);
                    q[pa[1]] = m->c[1] + rr * sin(th);
                    q[pa[2]] = pos[pa[2]] + f * (m->p[pa[2]] - pos[pa[2]]);
                    if (k == nseg)
                        memcpy(q, m->p, sizeof q);
                } else {
                    memcpy(q, m->p, sizeof q);
                }
                if (!have_tool && tool < 0 && !warned_notool) {
                    warned_notool = 1;
                    TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "no-tool", q, 0, 0,
                             "feed move with no tool loaded (no M6 yet): not simulated"));
                }
                if (have_tool && radius > 0) {
                    /* With a known max_doc the carve measures the volume the chord removes, for
                     * the overload check (which leaves descents steeper than SIM_PLUNGE_DEG to
                     * the plunge check); else whether it cuts is asked before (mode 1). The
                     * assembly checks read the maps before either carves. */
                    const double across = hypot(q[0] - prev[0], q[1] - prev[1]);
                    const int measured =
                        lw.doc > 0 && prev[2] - q[2] <= tan(SIM_PLUNGE_DEG / 180 * M_PI) * across;
                    int cuts =
                        !measured && sweep(&c, cur, prev, q, radius, m->line, 1, NULL, NULL) > 0;
                    if (fmin(prev[2], q[2]) < st->o[cur].top)
                        TRY(material_checks(&c, cur, prev, q, &as, 1, mi + 1, hits));
                    fixture_check(&c, cur, prev, q, &as, hits);
                    below_check(&c, cur, prev, q, radius, hits);
                    if (measured)
                        cuts = load_chord(&c, cur, prev, q, radius, m->line, &lw, &ld) > 0;
                    else
                        sweep(&c, cur, prev, q, radius, m->line, 0, NULL, NULL);
                    /* air: the chord removed nothing; at the link feed, a link */
                    if (!cuts && link) {
                        const double la = len / nseg, ta = t / nseg;
                        r->link_mm += la, r->link_s += ta;
                        if (tu >= 0)
                            r->tool[tu].link_mm += la, r->tool[tu].link_s += ta;
                    } else if (!cuts) {
                        const double la = len / nseg, ta = t / nseg;
                        r->air_mm += la, r->air_s += ta;
                        if (tu >= 0)
                            r->tool[tu].air_mm += la, r->tool[tu].air_s += ta;
                    } else if (link && !link_noted) {
                        link_noted = 1;
                        r->n_link_cuts++;
                        TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "link-cut", q, 0, 0,
                                 "T%d removes material at F%.0f, at or above the machine's link "
                                 "feed (%.0f mm/min): a link through stock that is not cleared",
                                 tool, m->f, o->mach.link_feed));
                    }
                    if (!spindle && !spindle_noted && cuts) {
                        spindle_noted = 1;
                        TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "spindle-off", q, 0, 0,
                                 "cutting with the spindle off"));
                    }
                }
                memcpy(prev, q, sizeof prev);
            }
            TRY(load_report(&c, m->line, tool, &lw));
            TRY(report_hits(&c, m->line, tool, &as, fz, hits));
            break;
        }
        case GC_DWELL: r->dwell_s += m->s; break;
        case GC_TOOL_CHANGE: {
            TRY(check_retract(&c, pos, at_top, idx_h, m->line, "tool change"));
            r->n_tool_changes++;
            r->tool_change_s += o->mach.tool_change_s;
            tool = m->tool;
            const tool_t *tl = find_tool(tools, n_tools, tool);
            have_tool = tl != NULL;
            radius = tl ? 0.5 * tl->diameter : 0;
            tool_feed = tl && tl->feed > 0 ? tl->feed : 0;
            /* A drill cuts with its cone: the full diameter only tools_tip_len above its tip
             * (docs/sim.md "Cutting"). */
            c.cone = tl && radius > 0 ? tools_tip_len(tl) / radius : 0;
            if (tl)
                build_assembly(tl, &o->mach, &as);
            else
                memset(&as, 0, sizeof as);
            tu = tool_use(r, tool, tl ? tl->diameter : 0);
            mill = tl && tl->type == TOOL_MILL;
            if (tu >= 0)
                r->tool[tu].tool_change_s += o->mach.tool_change_s;
            if (!tl && tool != 0)
                TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "tool-missing", NULL, 0, 0,
                         "T%d is not in %s: its cuts are not simulated", tool, tname));
            if (tl && !as.ok)
                TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "tool-assembly", NULL, 0, 0,
                         "T%d (D%.3f L%.3f) has no usable assembly: its holder, shank and flute "
                         "length are not checked", tool, tl->diameter, tl->length));
            /* the overload check's data: an end mill's max_doc (a tool file's column, a
             * header's doc=); one deeper than the flutes are long is no tool's (a tool file
             * refuses it: tools_default_assembly) */
            load_close(&lw);
            lw.doc = mill && tl->max_doc > 0 && tl->diameter > 0 ? tl->max_doc : 0;
            lw.D = tl ? tl->diameter : 0;
            lw.tu = tu;
            if (lw.doc > 0 && as.ok && lw.doc > as.flute + 1e-9) {
                TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "tool-assembly", NULL, 0, 0,
                         "T%d: its max depth of cut %.4g mm is deeper than its flute length "
                         "%.4g mm: its cuts are not checked for overloads", tool, lw.doc,
                         as.flute));
                lw.doc = 0;
            }
            if (tu >= 0)
                r->tool[tu].max_doc = lw.doc;
            break;
        }
        case GC_SPINDLE: spindle = m->dir != 0 && m->s > 0; break;
        case GC_SETUP: {
            load_close(&lw);
            TRY(check_retract(&c, pos, at_top, idx_h, m->line, "manual set-up"));
            if (spindle)
                TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "setup-spindle", NULL, 0, 0,
                         "manual set-up with the spindle running"));
            double key[4] = {m->p[3], m->p[4], 0, 0};
            int form = 1;
            if (m->setup_n > 0) {
                /* set-up k; unturned (set-up 1 itself, or clamped again the same way) is the
                 * first set-up's geometry */
                form = 2;
                key[0] = m->setup_n;
                memcpy(key + 1, m->setup_rot, 3 * sizeof *key);
                if (fabs(key[1]) < 1e-9 && fabs(key[2]) < 1e-9 && fabs(key[3]) < 1e-9)
                    form = 0, memset(key, 0, sizeof key);
            }
            if ((su = setup_find(&c, form, key)) < 0 ||
                (cur = orientation(&c, pos + 3, su)) < 0) {
                rc = su < 0 ? su : cur;
                goto out;
            }
            break;
        }
        default: break;
        }
        if (m->kind == GC_TRAVERSE || m->kind == GC_FEED || m->kind == GC_ARC)
            memcpy(pos, m->p, sizeof pos);
        at_top = (m->flags & GC_F_HOMEZ) != 0;
        /* summed in cycle_s's order, so the last entry is cycle_s exactly */
        r->move_end_s[mi] = r->feed_s + r->rapid_s + r->tool_change_s + r->index_s + r->dwell_s;
        if (m->line >= 0 && m->line <= max_line)
            line_s[m->line] += r->move_end_s[mi] - t_prev;
        t_prev = r->move_end_s[mi];
    }
    {
        const double cyc = r->feed_s + r->rapid_s + r->tool_change_s + r->index_s + r->dwell_s;
        if (cyc > CYCLE_WARN_S) {
            int worst = 0;
            for (int l = 1; l <= max_line; l++)
                worst = line_s[l] > line_s[worst] ? l : worst;
            TRY(note(r, mpk, worst, GC_NOTE_WARNING, "cycle-time", NULL, 0, 0,
                     "the estimated cycle time is %.4g h (over 24 h); line %d takes the most, "
                     "%.4g h", cyc / 3600, worst, line_s[worst] / 3600));
        }
    }
#undef TRY
out:
    free(line_s);
    if (rc < 0)
        return rc;
    if (!prog->ended)
        CNC_TRY(note(r, mpk, 0, GC_NOTE_ERROR, "no-end",
                     NULL, 0, 0, "the program has no end (M2, M30 or a closing %%)"));
    r->cycle_s = r->feed_s + r->rapid_s + r->tool_change_s + r->index_s + r->dwell_s;
    r->n_orient = st->n;

    /* the part at the cell centres */
    const size_t nc = grid_count(&r->g);
    r->occ = cnc_calloc(nc, 1);
    r->field = cnc_calloc(nc, sizeof *r->field);
    if (!r->occ || !r->field)
        return CNC_ENOMEM;
    long long n_stock = 0, n_mat = 0;
    const float clampv = (float)(2 * h);
#pragma omp parallel for schedule(static) reduction(+ : n_stock, n_mat)
    for (int i = 0; i < n[0]; i++) {
        double x[3];
        for (int j = 0; j < n[1]; j++)
            for (int k = 0; k < n[2]; k++) {
                grid_point(&r->g, i, j, k, x);
                double f = fmax(fabs(x[0]) - st->S[0], fmax(fabs(x[1]) - st->S[1], fabs(x[2]) - st->S[2]));
                int inside = f < 0, gone = 0;
                for (int q = 0; q < st->n; q++) {
                    const orient_t *oq = &st->o[q];
                    if (!oq->used)
                        continue;
                    double w[3];
                    to_work(oq, x, w);
                    long col = column(oq, w[0], w[1]);
                    if (col < 0)
                        continue;
                    double v = w[2] - oq->H[col];
                    if (v > 0)
                        gone = 1;
                    f = fmax(f, v);
                }
                size_t idx = ((size_t)i * n[1] + j) * n[2] + k;
                int mat = inside && !gone;
                r->occ[idx] = (uint8_t)mat;
                /* keep the field's sign equal to the occupancy */
                float fv = (float)(f < -clampv ? -clampv : (f > clampv ? clampv : f));
                if (mat && !(fv < 0))
                    fv = -1e-6f * clampv;
                if (!mat && fv < 0)
                    fv = 1e-6f * clampv;
                r->field[idx] = fv;
                n_stock += inside;
                n_mat += mat;
            }
    }
    const double cv = h * h * h;
    r->stock_mm3 = 8 * st->S[0] * st->S[1] * st->S[2];
    r->machined_mm3 = (double)n_mat * cv;
    r->removed_mm3 = (double)(n_stock - n_mat) * cv;
    r->seconds = cnc_now() - t_start;
    return 0;
}

int sim_mesh(const sim_result_t *r, mesh_t *out)
{
    const double h = r->h;
    double origin[3] = {r->g.lo[0] + 0.5 * h, r->g.lo[1] + 0.5 * h, r->g.lo[2] + 0.5 * h};
    double step[3] = {h, h, h};
    CNC_TRY(surface_extract(r->field, r->g.n, origin, step, 0.0f, out));
    for (int i = 0; i < out->nv; i++)
        for (int a = 0; a < 3; a++)
            out->v[3 * i + a] += r->out_offset[a];
    return 0;
}

/* ---- the target ----------------------------------------------------------------------------- */

/* 1D squared distance transform (Felzenszwalb & Huttenlocher 2012) of f[0..n): the lower
 * envelope of the parabolas (q − p)² + f[p] over the finite sites p. */
static void edt1(float *f, int n, int *v, double *z)
{
    int k = -1;
    for (int q = 0; q < n; q++) {
        if (isinf(f[q]))
            continue;
        const double fq = f[q] + (double)q * q;
        double s = -INFINITY;
        while (k >= 0) {
            int p = v[k];
            s = (fq - (f[p] + (double)p * p)) / (2.0 * (q - p));
            if (s <= z[k])
                k--;
            else
                break;
        }
        k++;
        v[k] = q;
        z[k] = k == 0 ? -INFINITY : s;
    }
    if (k < 0)
        return; /* no site: all stay infinite */
    z[k + 1] = INFINITY;
    int j = 0;
    float *out = (float *)(z + k + 2); /* scratch after the envelope (z has room for 2n + 2) */
    for (int q = 0; q < n; q++) {
        while (z[j + 1] < q)
            j++;
        double d = q - v[j];
        out[q] = (float)(d * d + f[v[j]]);
    }
    memcpy(f, out, (size_t)n * sizeof *f);
}

/* Squared distance (in cells) from every cell to the nearest cell with set[idx] == want. */
static int edt3(const uint8_t *set, int want, const int n[3], float *D)
{
    size_t nc = (size_t)n[0] * n[1] * n[2];
    for (size_t i = 0; i < nc; i++)
        D[i] = set[i] == want ? 0.0f : INFINITY;
    int m = n[0] > n[1] ? n[0] : n[1];
    m = m > n[2] ? m : n[2];
    int rc = 0;
#pragma omp parallel
    {
        float *f = malloc((size_t)m * sizeof *f);
        double *z = malloc((size_t)(2 * m + 4) * sizeof *z);
        int *v = malloc((size_t)m * sizeof *v);
        if (!f || !z || !v) {
#pragma omp atomic write
            rc = CNC_ENOMEM;
        }
        for (int axis = 0; axis < 3; axis++) {
            int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
            size_t stride[3] = {(size_t)n[1] * n[2], (size_t)n[2], 1};
#pragma omp for schedule(static)
            for (int p = 0; p < n[a1]; p++) {
                if (!f || !z || !v)
                    continue;
                for (int q = 0; q < n[a2]; q++) {
                    size_t base = (size_t)p * stride[a1] + (size_t)q * stride[a2];
                    for (int t = 0; t < n[axis]; t++)
                        f[t] = D[base + (size_t)t * stride[axis]];
                    edt1(f, n[axis], v, z);
                    for (int t = 0; t < n[axis]; t++)
                        D[base + (size_t)t * stride[axis]] = f[t];
                }
            }
        }
        free(f);
        free(z);
        free(v);
    }
    return rc;
}

int sim_check_target(sim_result_t *r, const mesh_t *target, sim_target_t *t)
{
    memset(t, 0, sizeof *t);
    mesh_t pm = {0};
    CNC_TRY(mesh_alloc(&pm, target->nv, target->nt));
    for (int i = 0; i < target->nv; i++)
        for (int a = 0; a < 3; a++)
            pm.v[3 * i + a] = target->v[3 * i + a] - r->out_offset[a];
    memcpy(pm.t, target->t, (size_t)target->nt * 3 * sizeof *pm.t);
    const size_t nc = grid_count(&r->g);
    uint8_t *tin = cnc_calloc(nc, 1);
    float *D = cnc_calloc(nc, sizeof *D);
    int rc = 0;
    if (!tin || !D) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = voxel_inside(&pm, &r->g, tin)) < 0)
        goto done;
    const sim_state_t *st = r->st;
    const double h = r->h, cv = h * h * h;
    /* over-cut depth: distance from a target cell to the nearest cell outside the target */
    if ((rc = edt3(tin, 0, r->g.n, D)) < 0)
        goto done;
    int maxline = 1;
    for (int q = 0; q < st->n; q++)
        for (size_t k = 0; k < (size_t)st->o[q].n[0] * st->o[q].n[1]; k++)
            maxline = st->o[q].ln[k] > maxline ? st->o[q].ln[k] : maxline;
    double *lvol = cnc_calloc((size_t)maxline + 1, sizeof *lvol);
    double *ldep = cnc_calloc((size_t)maxline + 1, sizeof *ldep);
    double *lpos = cnc_calloc((size_t)maxline + 1, 3 * sizeof *lpos);
    if (!lvol || !ldep || !lpos) {
        free(lvol), free(ldep), free(lpos);
        rc = CNC_ENOMEM;
        goto done;
    }
    const int *n = r->g.n;
    for (int i = 0; i < n[0]; i++)
        for (int j = 0; j < n[1]; j++)
            for (int k = 0; k < n[2]; k++) {
                size_t idx = ((size_t)i * n[1] + j) * n[2] + k;
                double x[3];
                grid_point(&r->g, i, j, k, x);
                int in_stock = fabs(x[0]) < st->S[0] && fabs(x[1]) < st->S[1] && fabs(x[2]) < st->S[2];
                if (!tin[idx])
                    continue;
                if (!in_stock) {
                    t->missing_mm3 += cv;
                    continue;
                }
                if (r->occ[idx])
                    continue;
                /* gouged: which line took it (the first orientation that removes it) */
                int line = 0;
                for (int q = 0; q < st->n && !line; q++) {
                    long col;
                    if (st->o[q].used && removed_by(&st->o[q], x, &col))
                        line = st->o[q].ln[col];
                }
                /* depth below the surface: the distance to the nearest cell outside the target */
                double dep = sqrt((double)D[idx]) * h;
                if (dep <= r->gouge_tol)
                    continue;
                t->gouge_mm3 += cv;
                if (line >= 0 && line <= maxline) {
                    lvol[line] += cv;
                    if (dep > ldep[line]) {
                        ldep[line] = dep;
                        for (int a = 0; a < 3; a++)
                            lpos[3 * line + a] = x[a] + r->out_offset[a];
                    }
                }
                if (dep > t->max_overcut_mm) {
                    t->max_overcut_mm = dep;
                    t->overcut_line = line;
                    for (int a = 0; a < 3; a++)
                        t->overcut_pos[a] = x[a] + r->out_offset[a];
                }
            }
    for (int l = 0; l <= maxline && rc == 0; l++)
        if (lvol[l] > 0)
            rc = note(r, 0, l, GC_NOTE_ERROR, "gouge", lpos + 3 * l, lvol[l], ldep[l],
                      "cuts %.3g mm³ into the target part (up to %.3f mm deep at X%.3f Y%.3f Z%.3f)",
                      lvol[l], ldep[l], lpos[3 * l], lpos[3 * l + 1], lpos[3 * l + 2]);
    free(lvol), free(ldep), free(lpos);
    if (rc < 0)
        goto done;
    /* material left: distance from a machined cell outside the target to the target */
    if ((rc = edt3(tin, 1, r->g.n, D)) < 0)
        goto done;
    for (size_t idx = 0; idx < nc; idx++) {
        if (!r->occ[idx] || tin[idx] || isinf(D[idx]))
            continue;
        double dl = sqrt((double)D[idx]) * h;
        if (dl > t->max_left_mm) {
            t->max_left_mm = dl;
            int i = (int)(idx / ((size_t)n[1] * n[2])), j = (int)(idx / n[2] % n[1]), k = (int)(idx % n[2]);
            double x[3];
            grid_point(&r->g, i, j, k, x);
            for (int a = 0; a < 3; a++)
                t->left_pos[a] = x[a] + r->out_offset[a];
        }
    }
done:
    mesh_free(&pm);
    free(tin);
    free(D);
    return rc;
}

int sim_iou_vs_plan(const sim_result_t *r, const plan_t *plan, double *iou)
{
    grid_t g;
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        lo[a] = r->g.lo[a] * plan->norm.scale;
        hi[a] = r->g.hi[a] * plan->norm.scale;
    }
    CNC_TRY(grid_init(&g, lo, hi, r->g.n));
    size_t nc = grid_count(&g);
    uint8_t *p = cnc_calloc(nc, 1);
    if (!p)
        return CNC_ENOMEM;
    int rc = plan_occupancy(plan, &g, p);
    if (rc == 0) {
        size_t in = 0, un = 0;
        for (size_t i = 0; i < nc; i++) {
            in += p[i] && r->occ[i];
            un += p[i] || r->occ[i];
        }
        *iou = un ? (double)in / un : 1;
    }
    free(p);
    return rc;
}
