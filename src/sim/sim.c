/* sim.c — the dry-run simulator (sim.h): per-orientation height maps of the lowest tool tip,
 * the checks read at the time of each move, and the final part on the cell-centre grid. */
#include "sim.h"
#include "canon.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "surface.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#define MAX_ORIENT 64
#define SIM_EPS 1e-4 /* mm: material thinner than this along a column is no collision */

/* One table orientation and its height map: H[j] is the lowest tool-tip height (work z) over
 * every feed sweep whose cutter covered the column centre j; the points above it are gone. */
typedef struct {
    double ab[2];
    double Rt[9], d[3];  /* w = Rt x + d (x part frame, w work frame) */
    double top;          /* highest work z of the stock in this orientation */
    double u0[2], s[2];  /* column centres u0 + j s */
    int n[2];
    float *H;
    int *ln;             /* the line that set H */
    int used;
} orient_t;

struct sim_state {
    int n;
    orient_t o[MAX_ORIENT];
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
    /* tilted planes turn about the table's pivot (canon.c frame_setup) */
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
} ctx_t;

/* The orientation for table angles ab, made on first use. Its map lattice matches the cell
 * centres' projections where the rotation maps a grid axis onto a work axis (so a 3-axis or
 * quarter-turn program is evaluated exactly at the cell centres, as plan_occupancy does), and is
 * map_refine times finer elsewhere. */
static int orientation(ctx_t *c, const double ab[2])
{
    sim_state_t *st = c->st;
    for (int i = 0; i < st->n; i++)
        if (fabs(st->o[i].ab[0] - ab[0]) < 1e-9 && fabs(st->o[i].ab[1] - ab[1]) < 1e-9)
            return i;
    if (st->n == MAX_ORIENT)
        return cnc_error_set(CNC_EINVAL, "more than %d table orientations", MAX_ORIENT);
    orient_t *o = &st->o[st->n];
    memset(o, 0, sizeof *o);
    o->ab[0] = ab[0], o->ab[1] = ab[1];
    machfile_table_rotation(&c->o->mach, ab[0], ab[1], o->Rt);
    double v[3] = {st->c0[0] - st->P[0], st->c0[1] - st->P[1], st->c0[2] - st->P[2]};
    mat_vec(o->Rt, v, o->d);
    for (int a = 0; a < 3; a++)
        o->d[a] += st->P[a];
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
    long i = lround((u - o->u0[0]) / o->s[0]), j = lround((v - o->u0[1]) / o->s[1]);
    if (i < 0 || j < 0 || i >= o->n[0] || j >= o->n[1])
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
                              double zhi, double h, double *len)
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
    if (ns > 4096)
        ns = 4096;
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

/* The sweep of a flat end mill of radius r whose tip moves from a to b (work frame) over the
 * columns of orientation oi. mode 0: carve (lower the map); 1: report whether it would cut
 * material; 2: the volume of material it passes through (rapids). For a column centre p the tip
 * covers it while |p − a − t (b − a)|xy < r: a t-interval from a quadratic, and since the tip
 * height is linear in t the lowest covering tip is at an end of that interval (exact for lines;
 * arcs arrive as chords). */
static double sweep(ctx_t *c, int oi, const double a[3], const double b[3], double r, int line,
                    int mode, double first[3])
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
            const double z = a[2] + (dz >= 0 ? tlo : thi) * dz;
            const long k = i * o->n[1] + j;
            if (mode == 0) {
                if (z < o->H[k]) {
                    o->H[k] = (float)z;
                    o->ln[k] = line;
                    o->used = 1;
                }
                continue;
            }
            /* EPS: the map holds floats, and a retract out of a slot starts exactly at its floor */
            double hi = fmin((double)o->H[k], o->top);
            if (!(z < hi - SIM_EPS))
                continue;
            double len = 0;
            if (material_in_column(st, oi, o->u0[0] + i * o->s[0], o->u0[1] + j * o->s[1], z, hi,
                                   c->h, &len)) {
                if (!have_first && first) {
                    first[0] = o->u0[0] + i * o->s[0], first[1] = o->u0[1] + j * o->s[1];
                    first[2] = z;
                    have_first = 1;
                }
                if (mode == 1)
                    return 1;
                total += len * o->s[0] * o->s[1];
            }
        }
    }
    return total;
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

static double dist3(const double a[3], const double b[3])
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

static const char *axname = "XYZAB";

static int check_limits(ctx_t *c, const gc_move_t *m)
{
    const machfile_t *mf = &c->o->mach;
    for (int a = 0; a < 5; a++) {
        if (a >= 3 && !mf->has_axis[a]) {
            if (fabs(m->p[a]) > 1e-9)
                return note(c->r, c->o->max_per_kind, m->line, GC_NOTE_ERROR, "limit", m->p, 0, 0,
                            "%c%.3f: %s has no %c axis", axname[a], m->p[a], mf->name, axname[a]);
            continue;
        }
        if (m->p[a] < mf->lim[a][0] - 1e-6 || m->p[a] > mf->lim[a][1] + 1e-6)
            return note(c->r, c->o->max_per_kind, m->line, GC_NOTE_ERROR, "limit", m->p, 0, 0,
                        "%c%.3f %s is outside %s's %c travel (%g..%g%s)", axname[a], m->p[a],
                        a < 3 ? "mm" : "deg", mf->name, axname[a], mf->lim[a][0], mf->lim[a][1],
                        a < 3 ? " mm from the work zero" : " deg");
    }
    return 0;
}

/* The retracted rule shared with the post (canon_index_height): before an index or a tool
 * change the tip is above the sphere the stock sweeps about the pivot, or at the machine top. */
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
    /* the stock and the frames (canon.c frame_setup) */
    double size[3];
    plan_t fake;
    const plan_t *pl = o->plan;
    if (pl) {
        plan_stock_size_mm(pl, size);
    } else {
        memset(&fake, 0, sizeof fake);
        fake.norm.scale = 1;
        for (int a = 0; a < 3; a++) {
            CNC_CHECK(isfinite(o->stock_mm[a]) && o->stock_mm[a] > 0, CNC_EINVAL,
                      "stock size %g mm must be positive", o->stock_mm[a]);
            size[a] = o->stock_mm[a];
            fake.stock_half[a] = 0.5 * size[a];
        }
        pl = &fake;
    }
    for (int a = 0; a < 3; a++)
        st->S[a] = 0.5 * size[a];
    st->c0[0] = -o->origin[0], st->c0[1] = -o->origin[1];
    st->c0[2] = -0.5 * size[2] - o->origin[2];
    if (o->mach.pivot_at_part)
        memcpy(st->P, st->c0, sizeof st->P);
    else
        memcpy(st->P, o->mach.pivot, sizeof st->P);
    const double idx_h = canon_index_height(pl, &o->mach, o->origin);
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
    /* the machine starts homed: at its Z top (the program's first move starts there) */
    double pos[5] = {0, 0, o->mach.lim[MF_Z][1], 0, 0}, setup[2] = {0, 0};
    int at_top = 1, spindle = 0, tool = -1, tu = -1;
    double radius = 0;
    int have_tool = 0, warned_notool = 0;
    double ab0[2] = {0, 0};
    int cur = orientation(&c, ab0);
    if (cur < 0)
        return cur;
    r->move_end_s = cnc_calloc((size_t)(prog->n > 0 ? prog->n : 1), sizeof *r->move_end_s);
    if (!r->move_end_s)
        return CNC_ENOMEM;
    r->n_timeline = prog->n;
    for (int mi = 0; mi < prog->n; mi++) {
        const gc_move_t *m = &prog->m[mi];
        switch (m->kind) {
        case GC_TRAVERSE:
        case GC_FEED:
        case GC_ARC: {
            r->n_moves++;
            CNC_TRY(check_limits(&c, m));
            const int rot = fabs(m->p[3] - pos[3]) > 1e-9 || fabs(m->p[4] - pos[4]) > 1e-9;
            const double L = dist3(pos, m->p);
            if (rot) {
                CNC_TRY(check_retract(&c, pos, at_top, idx_h, m->line, "index move"));
                r->n_index++;
                double rt = fmax(fabs(m->p[3] - pos[3]), fabs(m->p[4] - pos[4])) / o->mach.rapid_ab * 60;
                if (m->kind == GC_TRAVERSE) {
                    double t = fmax(rt, L / o->mach.rapid_xyz * 60) + o->mach.index_s;
                    r->index_s += t;
                    r->rapid_mm += L;
                } else {
                    CNC_TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "rotary-feed", m->p, 0, 0,
                                 "feed move with simultaneous A/B motion: its cut is not simulated "
                                 "(3+2 only)"));
                    double t = m->f > 0 ? L / m->f * 60 : 0;
                    r->feed_s += fmax(t, rt);
                    r->feed_mm += L;
                }
                double ab[2] = {m->p[3] + setup[0], m->p[4] + setup[1]};
                if ((cur = orientation(&c, ab)) < 0)
                    return cur;
                break;
            }
            if (m->kind == GC_TRAVERSE) {
                r->rapid_s += L / o->mach.rapid_xyz * 60;
                r->rapid_mm += L;
                if (!at_top && !(m->flags & GC_F_HOMEZ) && fmin(pos[2], m->p[2]) < st->o[cur].top &&
                    L > 0) {
                    double first[3] = {0, 0, 0};
                    double rr = have_tool ? radius : 0;
                    double vol = sweep(&c, cur, pos, m->p, rr, m->line, 2, first);
                    if (vol > 0)
                        CNC_TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "rapid-in-material", first, vol,
                                     0, "rapid move through material (about %.3g mm³) at X%.3f "
                                        "Y%.3f Z%.3f", vol, first[0], first[1], first[2]));
                }
                break;
            }
            /* feed: a line, or an arc cut into chords */
            double len = L;
            if (m->f <= 0)
                CNC_TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "zero-feed", m->p, 0, 0,
                             "feed move with no feed rate (F0 or no F yet)"));
            double pts[5] = {0};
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
            }
            (void)pts;
            r->feed_mm += len;
            double t = m->f > 0 ? len / m->f * 60 : 0;
            r->feed_s += t;
            if (tu >= 0) {
                r->tool[tu].cut_mm += len;
                r->tool[tu].feed_s += t;
            }
            double prev[3] = {pos[0], pos[1], pos[2]};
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
                    CNC_TRY(note(r, mpk, m->line, GC_NOTE_WARNING, "no-tool", q, 0, 0,
                                 "feed move with no tool loaded (no M6 yet): not simulated"));
                }
                if (have_tool && radius > 0) {
                    if (!spindle && sweep(&c, cur, prev, q, radius, m->line, 1, NULL) > 0) {
                        CNC_TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "spindle-off", q, 0, 0,
                                     "cutting with the spindle off"));
                    }
                    sweep(&c, cur, prev, q, radius, m->line, 0, NULL);
                }
                memcpy(prev, q, sizeof prev);
            }
            break;
        }
        case GC_DWELL: r->dwell_s += m->s; break;
        case GC_TOOL_CHANGE: {
            CNC_TRY(check_retract(&c, pos, at_top, idx_h, m->line, "tool change"));
            r->n_tool_changes++;
            r->tool_change_s += o->mach.tool_change_s;
            tool = m->tool;
            const tool_t *tl = find_tool(tools, n_tools, tool);
            have_tool = tl != NULL;
            radius = tl ? 0.5 * tl->diameter : 0;
            tu = tool_use(r, tool, tl ? tl->diameter : 0);
            if (!tl && tool != 0)
                CNC_TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "tool-missing", NULL, 0, 0,
                             "T%d is not in %s: its cuts are not simulated", tool, tname));
            break;
        }
        case GC_SPINDLE: spindle = m->dir != 0 && m->s > 0; break;
        case GC_SETUP: {
            CNC_TRY(check_retract(&c, pos, at_top, idx_h, m->line, "manual set-up"));
            if (spindle)
                CNC_TRY(note(r, mpk, m->line, GC_NOTE_ERROR, "setup-spindle", NULL, 0, 0,
                             "manual set-up with the spindle running"));
            setup[0] = m->p[3], setup[1] = m->p[4];
            double ab[2] = {pos[3] + setup[0], pos[4] + setup[1]};
            if ((cur = orientation(&c, ab)) < 0)
                return cur;
            break;
        }
        default: break;
        }
        if (m->kind == GC_TRAVERSE || m->kind == GC_FEED || m->kind == GC_ARC)
            memcpy(pos, m->p, sizeof pos);
        at_top = (m->flags & GC_F_HOMEZ) != 0;
        /* summed in cycle_s's order, so the last entry is cycle_s exactly */
        r->move_end_s[mi] = r->feed_s + r->rapid_s + r->tool_change_s + r->index_s + r->dwell_s;
    }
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
