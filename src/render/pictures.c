/* pictures.c — the pictures `cncnet plan`, `sim --png` and `render` write (render.h,
 * docs/render.md): the deviation overview, the toolpaths per set-up, the operations' contact
 * sheet, the training curve and a plan's carve. */
#include "render/render.h"
#include "machine/machine.h"
#include "mesh/mesh_decimate.h"
#include "metrics/metrics.h"
#include "surface/surface.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "voxel/norm.h"
#include "voxel/voxel.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const uint8_t BG[3] = {246, 246, 243}, PANEL[3] = {255, 255, 255};
static const uint8_t INK[3] = {30, 30, 34}, GREY[3] = {110, 110, 118};
static const float PART_RGB[3] = {0.62f, 0.66f, 0.72f};
static const float STOCK_EDGE[4] = {0.25f, 0.25f, 0.3f, 0.9f};
static const float CREASE[4] = {0.12f, 0.12f, 0.16f, 0.85f};
#define CREASE_DEG 40 /* CAD edges, not the facets of a cylinder (10-20 degrees apart) */

void render_opts_default(render_opts_t *o)
{
    *o = (render_opts_t){.w = 1600, .h = 1200, .ss = 2, .max_panels = 48, .ops_res = 48,
                         .view = RENDER_VIEW_ISO};
}

/* Where panel k's projection goes (render_opts_t.proj), or NULL. */
static render_proj_t *proj_slot(const render_opts_t *o, int k)
{
    return o->proj && k < o->n_proj ? o->proj + k : NULL;
}

static double clamp01(double t)
{
    return t < 0 ? 0 : t > 1 ? 1 : t;
}

static void mix3(const float a[3], const float b[3], double t, float out[3])
{
    for (int k = 0; k < 3; k++)
        out[k] = (float)(a[k] + t * (b[k] - a[k]));
}

/* Colour ramps in the convention of machining verification tools: on size neutral, excess
 * stock blue, gouges warm. */
void render_deviation_rgb(double d, double tol, double range, float rgb[3])
{
    static const float on[3] = {0.62f, 0.78f, 0.60f};
    static const float left0[3] = {0.62f, 0.80f, 1.00f}, left1[3] = {0.05f, 0.18f, 0.65f};
    static const float over0[3] = {1.00f, 0.88f, 0.20f}, over1[3] = {0.95f, 0.45f, 0.05f},
                       over2[3] = {0.80f, 0.02f, 0.05f};
    if (!isfinite(d) || fabs(d) <= tol) {
        memcpy(rgb, on, sizeof on);
        return;
    }
    double t = clamp01((fabs(d) - tol) / fmax(range - tol, 1e-9));
    if (d > 0)
        mix3(left0, left1, t, rgb);
    else if (t < 0.5)
        mix3(over0, over1, 2 * t, rgb);
    else
        mix3(over1, over2, 2 * t - 1, rgb);
}

static void rgb8(const float f[3], uint8_t out[3])
{
    for (int k = 0; k < 3; k++)
        out[k] = (uint8_t)lrint(255 * clamp01(f[k]));
}

/* A panel: a white rectangle with a thin frame and a label at its top left. */
static int panel(render_image_t *im, int x, int y, int w, int h, const char *label, double fs)
{
    static const uint8_t frame[3] = {214, 214, 210};
    render_fill_rect(im, x, y, w, h, frame);
    render_fill_rect(im, x + 1, y + 1, w - 2, h - 2, PANEL);
    if (label && *label) {
        /* a label wider than its panel is set smaller (down to 0.6 of the size), not cut */
        int tw = render_text(NULL, 0, 0, fs, 0, INK, label);
        CNC_TRY(tw);
        double room = w - 1.2 * fs, px = fs;
        if (tw > room && tw > 0)
            px = fmax(0.6 * fs, fs * room / tw);
        CNC_TRY(render_text(im, x + (int)(0.6 * fs), y + (int)(1.4 * fs), px, 0, INK, label));
    }
    return 0;
}

static int title_bar(render_image_t *im, const char *title, const char *sub, double fs)
{
    CNC_TRY(render_text(im, (int)fs, (int)(1.6 * fs), 1.35 * fs, 1, INK, title ? title : ""));
    if (sub && *sub)
        CNC_TRY(render_text(im, (int)fs, (int)(2.9 * fs), 0.9 * fs, 0, GREY, sub));
    return 0;
}

/* A vertical colour bar from value v0 (bottom) to v1 (top) with ticks. */
static int legend_bar(render_image_t *im, int x, int y, int w, int h, double v0, double v1,
                      double tol, double range, int sign, const char *label, double fs)
{
    CNC_TRY(render_text(im, x, y - (int)(0.5 * fs), 0.85 * fs, 1, INK, label));
    for (int j = 0; j < h; j++) {
        double v = v1 + (v0 - v1) * (j + 0.5) / h;
        float c[3];
        uint8_t c8[3];
        render_deviation_rgb(sign * v, tol, range, c);
        rgb8(c, c8);
        render_fill_rect(im, x, y + j, w, 1, c8);
    }
    for (int k = 0; k <= 4; k++) {
        double v = v0 + (v1 - v0) * k / 4.0;
        int yy = y + h - (int)lrint(h * k / 4.0);
        render_fill_rect(im, x + w, yy, (int)(0.4 * fs), 1, INK);
        char t[32];
        snprintf(t, sizeof t, "%.3g", v);
        CNC_TRY(render_text(im, x + w + (int)(0.6 * fs), yy + (int)(0.3 * fs), 0.75 * fs, 0, INK, t));
    }
    return 0;
}

/* The result's vertices' signed distances to the target (metrics_mesh_distance: + outside). */
static int deviations(const mesh_t *target, const mesh_t *result, double **sd)
{
    *sd = malloc((size_t)(result->nv > 0 ? result->nv : 1) * sizeof **sd);
    if (!*sd)
        return cnc_error_set(CNC_ENOMEM, "render: out of memory");
    int rc = metrics_mesh_distance(target, result->v, result->nv, 0, *sd);
    if (rc < 0) {
        free(*sd);
        *sd = NULL;
    }
    return rc;
}

/* The colours are per vertex, so a large triangle of a simplified result mesh (a flat face is
 * two triangles) would show only its corners' deviations blended across it: a slot the program
 * never cut would look on size. Each triangle is split uniformly into k x k smaller ones, k =
 * ceil(longest edge / L), and L grown until the whole has at most max_v vertices (the distance
 * query's cost). */
#define REFINE_MAX_K 64
static int refine_k(const mesh_t *m, int t, double L)
{
    double e = 0;
    for (int k = 0; k < 3; k++) {
        const double *a = m->v + 3 * (size_t)m->t[3 * t + k];
        const double *b = m->v + 3 * (size_t)m->t[3 * t + (k + 1) % 3];
        e = fmax(e, sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                         (a[2] - b[2]) * (a[2] - b[2])));
    }
    int k = (int)ceil(e / L);
    return k < 1 ? 1 : k > REFINE_MAX_K ? REFINE_MAX_K : k;
}

static int refine_mesh(const mesh_t *in, double L, long max_v, mesh_t *out)
{
    long nv = 0, nt = 0;
    for (int pass = 0; pass < 20; pass++) {
        nv = nt = 0;
        for (int t = 0; t < in->nt; t++) {
            long k = refine_k(in, t, L);
            nv += (k + 1) * (k + 2) / 2;
            nt += k * k;
        }
        if (nv <= max_v || nv <= 3L * in->nt)
            break;
        L *= 1.05 * sqrt((double)nv / (double)max_v);
    }
    if (nv > 3L * in->nt && nv > max_v) /* no L fits: the triangles as they are */
        L = INFINITY;
    if (nv > 0x7fffffffL / 3 || nt > 0x7fffffffL / 3)
        return cnc_error_set(CNC_ENOMEM, "render: the refined mesh would be too large");
    CNC_TRY(mesh_alloc(out, (int)nv, (int)nt));
    int v = 0, f = 0;
    for (int t = 0; t < in->nt; t++) {
        int k = isfinite(L) ? refine_k(in, t, L) : 1, base = v;
        const double *a = in->v + 3 * (size_t)in->t[3 * t], *b = in->v + 3 * (size_t)in->t[3 * t + 1],
                     *c = in->v + 3 * (size_t)in->t[3 * t + 2];
        /* vertex (i, j), i + j <= k, at a + i/k (b - a) + j/k (c - a), row i by row */
        for (int i = 0; i <= k; i++)
            for (int j = 0; j <= k - i; j++, v++)
                for (int x = 0; x < 3; x++)
                    out->v[3 * (size_t)v + x] =
                        a[x] + (b[x] - a[x]) * i / k + (c[x] - a[x]) * j / k;
        /* the index of (i, j): rows before i hold (k + 1) + k + ... + (k - i + 2) vertices */
#define VID(i, j) (base + (i) * (k + 1) - (i) * ((i) - 1) / 2 + (j))
        for (int i = 0; i < k; i++)
            for (int j = 0; j < k - i; j++) {
                int *q = out->t + 3 * (size_t)f++;
                q[0] = VID(i, j), q[1] = VID(i + 1, j), q[2] = VID(i, j + 1);
                if (j + 1 < k - i) {
                    q = out->t + 3 * (size_t)f++;
                    q[0] = VID(i + 1, j), q[1] = VID(i + 1, j + 1), q[2] = VID(i, j + 1);
                }
            }
#undef VID
    }
    out->nv = v;
    out->nt = f;
    return 0;
}

/* ---- the overview ---------------------------------------------------------------------------- */
int render_picture_overview(const char *path, const mesh_t *target, const mesh_t *result,
                            const double *stock_lo, const double *stock_hi, const char *title,
                            const render_opts_t *o, double *max_left, double *max_over)
{
    render_image_t im = {0};
    render_scene_t *sp = NULL, *sr = NULL;
    double *sd = NULL;
    float *rgb = NULL;
    mesh_t fine = {0};
    const mesh_t *orig = result; /* its creases: the refined mesh has T-junctions */
    int rc;
    double lo[3], hi[3], vmax_left = 0, vmax_over = 0;
    mesh_bbox(result, lo, hi);
    if (stock_lo && stock_hi)
        for (int a = 0; a < 3; a++)
            lo[a] = fmin(lo[a], stock_lo[a]), hi[a] = fmax(hi[a], stock_hi[a]);
    double span = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    double tol = o->tol_mm > 0 ? o->tol_mm : span / 256; /* one cell of the default --res */
    double rl = 0, ro = 0;
    if ((rc = render_image_init(&im, o->w, o->h, BG)) < 0)
        goto done;
    if (target) { /* the result refined to about 1/120 of its size, at most 120k vertices */
        if ((rc = refine_mesh(result, span / 120, 120000, &fine)) < 0)
            goto done;
        result = &fine;
        if ((rc = deviations(target, result, &sd)) < 0)
            goto done;
        rgb = malloc((size_t)result->nv * 3 * sizeof *rgb);
        if (!rgb) {
            rc = cnc_error_set(CNC_ENOMEM, "render: out of memory");
            goto done;
        }
        for (int i = 0; i < result->nv; i++) {
            vmax_left = fmax(vmax_left, sd[i]);
            vmax_over = fmax(vmax_over, -sd[i]);
        }
        rl = o->range_mm > 0 ? o->range_mm : fmax(vmax_left, 4 * tol);
        ro = o->range_mm > 0 ? o->range_mm : fmax(vmax_over, 4 * tol);
        for (int i = 0; i < result->nv; i++)
            render_deviation_rgb(sd[i], tol, sd[i] > 0 ? rl : ro, rgb + 3 * i);
    }
    if (!(sr = render_scene_new()) || (target && !(sp = render_scene_new()))) {
        rc = CNC_ENOMEM;
        goto done;
    }
    if ((rc = render_scene_add_mesh(sr, result, rgb, PART_RGB, 1)) < 0)
        goto done;
    if (sp && ((rc = render_scene_add_mesh(sp, target, NULL, PART_RGB, 1)) < 0 ||
               (rc = render_scene_add_creases(sp, target, CREASE_DEG, CREASE, 1.0f)) < 0))
        goto done;
    if ((rc = render_scene_add_creases(sr, orig, CREASE_DEG, CREASE, 1.0f)) < 0)
        goto done;
    if (stock_lo && stock_hi) {
        if ((rc = render_scene_add_box(sr, stock_lo, stock_hi, STOCK_EDGE, 1.2f, 1)) < 0 ||
            (sp && (rc = render_scene_add_box(sp, stock_lo, stock_hi, STOCK_EDGE, 1.2f, 1)) < 0))
            goto done;
    }
    double fs = fmax(11, o->h / 50.0);
    int top = (int)(3.6 * fs), legend = target ? (int)(11 * fs) : 0, gap = (int)(0.5 * fs);
    int pw = (o->w - legend - 3 * gap) / 2, ph = (o->h - top - 3 * gap) / 2;
    char sub[256];
    if (target)
        snprintf(sub, sizeof sub, "deviation of the machined part from the target: material left "
                 "up to %.3f mm, over-cut up to %.3f mm (on size within %.3f mm)", vmax_left,
                 vmax_over, tol);
    else
        snprintf(sub, sizeof sub, "the machined part (no target to compare with)");
    if ((rc = title_bar(&im, title, sub, fs)) < 0)
        goto done;
    CNC_CHECK(pw >= 16 && ph >= 16, CNC_EINVAL, "render: %dx%d is too small for the overview",
              o->w, o->h);
    struct {
        render_scene_t *s;
        render_view_t v;
        const char *label;
    } cell[4] = {{sp ? sp : sr, o->view, sp ? "target part" : "machined"},
                 {sr, o->view, "machined, deviation"},
                 {sr, RENDER_VIEW_TOP, "machined, from above"},
                 {sr, RENDER_VIEW_ISO_BACK, "machined, from the back"}};
    if (!sp)
        cell[1].v = RENDER_VIEW_ISO_BELOW, cell[1].label = "machined, from below";
    for (int k = 0; k < 4; k++) {
        int x = gap + (k % 2) * (pw + gap), y = top + gap + (k / 2) * (ph + gap);
        char lab[128];
        snprintf(lab, sizeof lab, "%s (%s)", cell[k].label, render_view_name(cell[k].v));
        if ((rc = panel(&im, x, y, pw, ph, lab, fs)) < 0 ||
            (rc = render_scene_draw(cell[k].s, cell[k].v, lo, hi, o->ss, &im, x + 1,
                                    y + (int)(2 * fs), pw - 2, ph - (int)(2 * fs) - 1,
                                    proj_slot(o, k))) < 0)
            goto done;
    }
    if (target) {
        int lx = o->w - legend + gap, bh = (ph - (int)(4 * fs)) * 2 / 2;
        int by = top + gap + (int)(2.5 * fs);
        if ((rc = legend_bar(&im, lx, by, (int)(1.6 * fs), bh / 2 - (int)(2 * fs), tol, rl, tol,
                             rl, 1, "material left, mm", fs)) < 0 ||
            (rc = legend_bar(&im, lx, by + bh / 2 + (int)(1.5 * fs), (int)(1.6 * fs),
                             bh / 2 - (int)(2 * fs), tol, ro, tol, ro, -1, "over-cut, mm",
                             fs)) < 0)
            goto done;
        float c[3];
        uint8_t c8[3];
        render_deviation_rgb(0, tol, rl, c);
        rgb8(c, c8);
        int yy = by + 2 * bh / 2 + (int)(2 * fs);
        render_fill_rect(&im, lx, yy, (int)(1.6 * fs), (int)(1.2 * fs), c8);
        char t[64];
        snprintf(t, sizeof t, "on size: +-%.3g", tol);
        if ((rc = render_text(&im, lx + (int)(2.2 * fs), yy + (int)fs, 0.75 * fs, 0, INK, t)) < 0)
            goto done;
        if ((rc = render_text(&im, lx, yy + (int)(3 * fs), 0.75 * fs, 0, GREY,
                              "- - stock outline")) < 0)
            goto done;
    }
    rc = render_png_write(path, &im);
done:
    if (max_left)
        *max_left = vmax_left;
    if (max_over)
        *max_over = vmax_over;
    render_scene_free(sp);
    render_scene_free(sr);
    render_image_free(&im);
    mesh_free(&fine);
    free(sd);
    free(rgb);
    return rc < 0 ? rc : 0;
}

/* ---- toolpaths -------------------------------------------------------------------------------- */
/* Colours for tools in the order the program first uses them (distinct, dark enough on white). */
static const float TOOL_RGB[10][3] = {
    {0.12f, 0.47f, 0.71f}, {0.84f, 0.15f, 0.16f}, {0.17f, 0.63f, 0.17f}, {0.58f, 0.40f, 0.74f},
    {1.00f, 0.50f, 0.05f}, {0.55f, 0.34f, 0.29f}, {0.89f, 0.47f, 0.76f}, {0.09f, 0.75f, 0.81f},
    {0.74f, 0.74f, 0.13f}, {0.30f, 0.30f, 0.30f}};

#define MAX_PANELS 16

typedef struct {
    int setup;           /* 1-based */
    double ab[2];        /* slot angles, degrees */
    double Rs[9];        /* the set-up's hand rotation */
    render_scene_t *s;
    double flo[3], fhi[3]; /* the box to fit: the stock and the feeds */
    int n_feed, n_rapid, n_plunge, n_drill;
    int tools[16], n_tools;
} opanel_t;

static void rot_xyz(const double deg[3], double R[9])
{
    double c[3], s[3];
    for (int a = 0; a < 3; a++)
        c[a] = cos(deg[a] * M_PI / 180), s[a] = sin(deg[a] * M_PI / 180);
    double Rx[9] = {1, 0, 0, 0, c[0], -s[0], 0, s[0], c[0]};
    double Ry[9] = {c[1], 0, s[1], 0, 1, 0, -s[1], 0, c[1]};
    double Rz[9] = {c[2], -s[2], 0, s[2], c[2], 0, 0, 0, 1};
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            T[3 * i + j] = 0;
            for (int k = 0; k < 3; k++)
                T[3 * i + j] += Ry[3 * i + k] * Rx[3 * k + j];
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] = 0;
            for (int k = 0; k < 3; k++)
                R[3 * i + j] += Rz[3 * i + k] * T[3 * k + j];
        }
}

static void grow(double lo[3], double hi[3], const double p[3])
{
    for (int a = 0; a < 3; a++)
        lo[a] = fmin(lo[a], p[a]), hi[a] = fmax(hi[a], p[a]);
}

/* The stock of one panel: its box as the set-up clamps it, turned by the table. */
static int panel_stock(opanel_t *P, const machfile_t *mach, const double stock_mm[3],
                       const double work_zero[3])
{
    double size[3];
    for (int a = 0; a < 3; a++) /* the turned box's extents (quarter turns: a permutation) */
        size[a] = fabs(P->Rs[3 * a]) * stock_mm[0] + fabs(P->Rs[3 * a + 1]) * stock_mm[1] +
                  fabs(P->Rs[3 * a + 2]) * stock_mm[2];
    workcell_frame_t fr;
    CNC_TRY(workcell_frame_init(&fr, mach, size, work_zero));
    double Rt[9];
    machfile_table_rotation(mach, P->ab[0], P->ab[1], Rt);
    double w[8][3];
    for (int k = 0; k < 8; k++) {
        double x[3] = {(k & 1 ? 0.5 : -0.5) * size[0], (k & 2 ? 0.5 : -0.5) * size[1],
                       (k & 4 ? 0.5 : -0.5) * size[2]};
        workcell_frame_place(&fr, Rt, x, w[k]);
        grow(P->flo, P->fhi, w[k]);
    }
    /* a translucent box: 12 triangles, outward */
    static const int quad[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                   {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    mesh_t m = {0};
    CNC_TRY(mesh_alloc(&m, 8, 12));
    memcpy(m.v, w, sizeof w);
    for (int f = 0; f < 6; f++) {
        int *t = m.t + 6 * f;
        t[0] = quad[f][0], t[1] = quad[f][1], t[2] = quad[f][2];
        t[3] = quad[f][0], t[4] = quad[f][2], t[5] = quad[f][3];
    }
    static const float stock_rgb[3] = {0.80f, 0.78f, 0.70f};
    int rc = render_scene_add_mesh(P->s, &m, NULL, stock_rgb, 0.28f);
    mesh_free(&m);
    CNC_TRY(rc);
    static const int edge[12][2] = {{0, 1}, {1, 3}, {3, 2}, {2, 0}, {4, 5}, {5, 7},
                                    {7, 6}, {6, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
    for (int e = 0; e < 12; e++) {
        double seg[6];
        memcpy(seg, w[edge[e][0]], sizeof w[0]);
        memcpy(seg + 3, w[edge[e][1]], sizeof w[0]);
        CNC_TRY(render_scene_add_polyline(P->s, seg, 2, STOCK_EDGE, 1.2f, 0, 0));
    }
    return 0;
}

/* An arc's points (gcode.h: centre c in the plane's first/second axes, turns signed) from a to
 * b, about 5 degrees apart; the third axis moves linearly (a helix). Returns the count. */
static int arc_points(const gc_move_t *m, const double a[3], double *out, int max)
{
    int i0 = 0, i1 = 1, i2 = 2; /* G17: X, Y; axis Z */
    if (m->plane == 18)
        i0 = 2, i1 = 0, i2 = 1; /* G18: Z, X; axis Y */
    else if (m->plane == 19)
        i0 = 1, i1 = 2, i2 = 0; /* G19: Y, Z; axis X */
    double r0 = hypot(a[i0] - m->c[0], a[i1] - m->c[1]);
    double r1 = hypot(m->p[i0] - m->c[0], m->p[i1] - m->c[1]);
    double t0 = atan2(a[i1] - m->c[1], a[i0] - m->c[0]);
    double t1 = atan2(m->p[i1] - m->c[1], m->p[i0] - m->c[0]);
    double sweep;
    int turns = m->turns ? m->turns : 1;
    if (turns > 0) { /* counter-clockwise */
        sweep = t1 - t0;
        while (sweep <= 1e-12)
            sweep += 2 * M_PI;
        sweep += 2 * M_PI * (turns - 1);
    } else {
        sweep = t1 - t0;
        while (sweep >= -1e-12)
            sweep -= 2 * M_PI;
        sweep -= 2 * M_PI * (-turns - 1);
    }
    int n = (int)ceil(fabs(sweep) / (5 * M_PI / 180));
    if (n < 1)
        n = 1;
    if (n > max)
        n = max;
    for (int k = 1; k <= n; k++) {
        double u = (double)k / n, t = t0 + u * sweep, r = r0 + u * (r1 - r0);
        double *q = out + 3 * (k - 1);
        q[i0] = m->c[0] + r * cos(t);
        q[i1] = m->c[1] + r * sin(t);
        q[i2] = a[i2] + u * (m->p[i2] - a[i2]);
    }
    memcpy(out + 3 * (n - 1), m->p, 3 * sizeof *out); /* end exactly where the move ends */
    return n;
}

/* A polyline being collected: consecutive moves of one kind and tool. */
typedef struct {
    double *p;
    int n, cap;
} pbuf_t;

static int pbuf_push(pbuf_t *b, const double q[3])
{
    if (b->n == b->cap) {
        int cap = b->cap ? 2 * b->cap : 256;
        double *g = realloc(b->p, (size_t)cap * 3 * sizeof *g);
        if (!g)
            return cnc_error_set(CNC_ENOMEM, "render: out of memory");
        b->p = g;
        b->cap = cap;
    }
    memcpy(b->p + 3 * b->n++, q, 3 * sizeof *q);
    return 0;
}

static int tool_slot(const gc_prog_t *prog, int tool, int *order, int *n_order)
{
    for (int i = 0; i < *n_order; i++)
        if (order[i] == tool)
            return i;
    if (*n_order < 64)
        order[(*n_order)++] = tool;
    (void)prog;
    return *n_order - 1;
}

int render_picture_paths(const char *path, const gc_prog_t *prog, const machfile_t *mach,
                         const double stock_mm[3], const double work_zero[3], const char *title,
                         const render_opts_t *o)
{
    opanel_t P[MAX_PANELS];
    int np = 0, cur = -1, setup = 1, rc = 0, order[64], n_order = 0, dropped = 0;
    double Rs[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    render_image_t im = {0};
    pbuf_t buf = {0};
    int buf_kind = -1, buf_tool = -1, buf_panel = -1;
    double pos[3] = {0, 0, 0};
    int have_pos = 0;
    memset(P, 0, sizeof P);
    static const float rapid_rgba[4] = {0.45f, 0.45f, 0.5f, 0.55f};
    static const float plunge_rgba[4] = {0.9f, 0.1f, 0.6f, 1}, drill_rgba[4] = {0.05f, 0.05f, 0.05f, 1};
/* flush the collected polyline into its panel */
#define FLUSH()                                                                               \
    do {                                                                                      \
        if (buf.n >= 2 && buf_panel >= 0) {                                                   \
            float c[4] = {0, 0, 0, 1};                                                        \
            if (buf_kind == GC_TRAVERSE)                                                      \
                memcpy(c, rapid_rgba, sizeof c);                                              \
            else                                                                              \
                memcpy(c, TOOL_RGB[buf_tool % 10], 3 * sizeof(float));                        \
            rc = render_scene_add_polyline(P[buf_panel].s, buf.p, buf.n, c,                   \
                                           buf_kind == GC_TRAVERSE ? 1.0f : 1.6f,             \
                                           buf_kind == GC_TRAVERSE, 0);                       \
            if (rc < 0)                                                                       \
                goto done;                                                                    \
        }                                                                                     \
        buf.n = 0;                                                                            \
    } while (0)

    for (int i = 0; i < prog->n; i++) {
        const gc_move_t *m = &prog->m[i];
        if (m->kind == GC_SETUP) {
            FLUSH();
            if (m->setup_n > 0) {
                setup = m->setup_n;
                rot_xyz(m->setup_rot, Rs);
            }
            cur = -1;
            have_pos = 0; /* the work frame changed with the set-up */
            continue;
        }
        if (m->kind != GC_TRAVERSE && m->kind != GC_FEED && m->kind != GC_ARC)
            continue;
        /* the panel of this set-up and orientation (rotary moves start or join one) */
        int k = -1;
        for (int j = 0; j < np; j++)
            if (P[j].setup == setup && fabs(P[j].ab[0] - m->p[3]) < 1e-6 &&
                fabs(P[j].ab[1] - m->p[4]) < 1e-6)
                k = j;
        if (k < 0) {
            if (np == MAX_PANELS) {
                dropped++;
                continue;
            }
            k = np++;
            P[k].setup = setup;
            P[k].ab[0] = m->p[3];
            P[k].ab[1] = m->p[4];
            memcpy(P[k].Rs, Rs, sizeof Rs);
            for (int a = 0; a < 3; a++)
                P[k].flo[a] = INFINITY, P[k].fhi[a] = -INFINITY;
            if (!(P[k].s = render_scene_new())) {
                rc = CNC_ENOMEM;
                goto done;
            }
            if ((rc = panel_stock(&P[k], mach, stock_mm, work_zero)) < 0)
                goto done;
        }
        if (k != cur) { /* the table turned: no line across the index */
            FLUSH();
            cur = k;
            have_pos = 0;
        }
        int tool = m->kind == GC_TRAVERSE ? -1 : tool_slot(prog, m->tool, order, &n_order);
        int kind = m->kind == GC_TRAVERSE ? GC_TRAVERSE : GC_FEED;
        if (!have_pos) {
            memcpy(pos, m->p, sizeof pos);
            have_pos = 1;
            continue;
        }
        if (kind != buf_kind || tool != buf_tool || buf_panel != k) {
            FLUSH();
            buf_kind = kind, buf_tool = tool, buf_panel = k;
        }
        if (buf.n == 0 && (rc = pbuf_push(&buf, pos)) < 0)
            goto done;
        if (m->kind == GC_ARC) {
            double q[3 * 400];
            int n = arc_points(m, pos, q, 400);
            for (int j = 0; j < n; j++)
                if ((rc = pbuf_push(&buf, q + 3 * j)) < 0)
                    goto done;
        } else if ((rc = pbuf_push(&buf, m->p)) < 0) {
            goto done;
        }
        opanel_t *pp = &P[k];
        if (kind == GC_FEED) {
            pp->n_feed++;
            grow(pp->flo, pp->fhi, m->p);
            int seen = 0;
            for (int j = 0; j < pp->n_tools; j++)
                seen |= pp->tools[j] == m->tool;
            if (!seen && pp->n_tools < 16)
                pp->tools[pp->n_tools++] = m->tool;
            double dz = m->p[2] - pos[2], dxy = hypot(m->p[0] - pos[0], m->p[1] - pos[1]);
            if (m->kind == GC_FEED && dz < 0 && dxy < 0.1 * -dz) {
                int cycle = (m->flags & GC_F_CYCLE) != 0;
                /* drill points: the deepest feed of a canned cycle at its XY (a peck cycle's
                 * earlier pecks are not marked: the search ends at the first deeper one);
                 * any other straight-down feed (into material or not: the picture knows no
                 * stock; cncnet sim counts the plunges into material) */
                int bottom = 1;
                for (int j = i + 1; cycle && j < prog->n; j++) {
                    const gc_move_t *q = &prog->m[j];
                    if (!(q->flags & GC_F_CYCLE) || fabs(q->p[0] - m->p[0]) > 1e-6 ||
                        fabs(q->p[1] - m->p[1]) > 1e-6)
                        break;
                    if (q->p[2] < m->p[2] - 1e-9) {
                        bottom = 0;
                        break;
                    }
                }
                if (bottom) {
                    if ((rc = render_scene_add_points(pp->s, m->p, 1, cycle ? drill_rgba : plunge_rgba,
                                                      cycle ? 7.0f : 5.0f)) < 0)
                        goto done;
                    if (cycle)
                        pp->n_drill++;
                    else
                        pp->n_plunge++;
                }
            }
        } else {
            pp->n_rapid++;
        }
        memcpy(pos, m->p, sizeof pos);
    }
    FLUSH();
#undef FLUSH
    CNC_CHECK(np > 0, CNC_EINVAL, "%s: the program has no moves to draw", prog->name);
    double fs = fmax(11, o->h / 50.0);
    int top = (int)(3.6 * fs), bottom = (int)(2.4 * fs), gap = (int)(0.5 * fs);
    int cols = np == 1 ? 1 : np <= 4 ? 2 : np <= 9 ? 3 : 4, rows = (np + cols - 1) / cols;
    int pw = (o->w - (cols + 1) * gap) / cols, ph = (o->h - top - bottom - (rows + 1) * gap) / rows;
    CNC_CHECK(pw >= 16 && ph >= 16, CNC_EINVAL, "render: %dx%d is too small for %d panels", o->w,
              o->h, np);
    if ((rc = render_image_init(&im, o->w, o->h, BG)) < 0)
        goto done;
    char sub[256];
    snprintf(sub, sizeof sub, "%d moves; %d set-up/orientation panel%s%s; work frame, tool along "
             "-Z; rapids dashed, straight-down feeds and drill points marked", prog->n, np, np == 1 ? "" : "s",
             dropped ? " (more orientations than panels: the rest left out)" : "");
    if ((rc = title_bar(&im, title, sub, fs)) < 0)
        goto done;
    for (int k = 0; k < np; k++) {
        int x = gap + (k % cols) * (pw + gap), y = top + gap + (k / cols) * (ph + gap);
        char lab[160];
        snprintf(lab, sizeof lab, "set-up %d  %c%.3f %c%.3f   %d feeds, %d rapids%s", P[k].setup,
                 prog->rot_letter[0] ? prog->rot_letter[0] : 'A', P[k].ab[0],
                 prog->rot_letter[1] ? prog->rot_letter[1] : 'B', P[k].ab[1], P[k].n_feed,
                 P[k].n_rapid, P[k].n_drill ? ", drilled" : "");
        if ((rc = panel(&im, x, y, pw, ph, lab, 0.85 * fs)) < 0)
            goto done;
        /* fit the stock and the feeds, not the retracts high above */
        double lo[3], hi[3];
        for (int a = 0; a < 3; a++) {
            double pad = 0.06 * (P[k].fhi[a] - P[k].flo[a]);
            lo[a] = P[k].flo[a] - pad, hi[a] = P[k].fhi[a] + pad;
        }
        if ((rc = render_scene_draw(P[k].s, o->view, lo, hi, o->ss, &im, x + 1,
                                    y + (int)(1.9 * fs), pw - 2, ph - (int)(1.9 * fs) - 1,
                                    proj_slot(o, k))) < 0)
            goto done;
    }
    { /* the tools' colours, as many as fit beside the marks' legend (measured: im NULL) */
        int x = gap, y = o->h - (int)(0.8 * fs);
        const int w_feed = render_text(NULL, 0, 0, 0.8 * fs, 0, INK, "feed straight down");
        const int w_drill = render_text(NULL, 0, 0, 0.8 * fs, 0, INK, "drill point");
        const int w_rapid = render_text(NULL, 0, 0, 0.8 * fs, 0, GREY, "- - - rapid");
        if (w_feed < 0 || w_drill < 0 || w_rapid < 0) {
            rc = w_feed < 0 ? w_feed : w_drill < 0 ? w_drill : w_rapid;
            goto done;
        }
        const int x_marks = o->w - gap - (int)(7 * fs) - w_feed - w_drill - w_rapid;
        const int w_more = render_text(NULL, 0, 0, 0.8 * fs, 0, GREY, "+99 more");
        for (int i = 0; i < n_order; i++) {
            char t[96] = "";
            const tool_t *tt = NULL;
            for (int j = 0; j < prog->n_tools; j++)
                if (prog->tools[j].number == order[i])
                    tt = &prog->tools[j];
            if (tt)
                snprintf(t, sizeof t, "T%d %s D%.3g", tt->number,
                         tt->type == TOOL_DRILL ? "drill" : "mill", tt->diameter);
            else
                snprintf(t, sizeof t, "T%d", order[i]);
            const int wt = render_text(NULL, 0, 0, 0.8 * fs, 0, INK, t);
            if (wt < 0) {
                rc = wt;
                goto done;
            }
            /* room for this one, and for saying how many are left out after it */
            if (x + (int)(2 * fs) + wt + (i + 1 < n_order ? (int)(3.5 * fs) + w_more : 0) >
                x_marks) {
                char more[32];
                snprintf(more, sizeof more, "+%d more", n_order - i);
                if ((rc = render_text(&im, x, y, 0.8 * fs, 0, GREY, more)) < 0)
                    goto done;
                x += rc + (int)(2.5 * fs);
                break;
            }
            uint8_t c8[3];
            rgb8(TOOL_RGB[i % 10], c8);
            render_fill_rect(&im, x, y - (int)(0.8 * fs), (int)(1.6 * fs), (int)(0.8 * fs), c8);
            int adv = render_text(&im, x + (int)(2 * fs), y, 0.8 * fs, 0, INK, t);
            if (adv < 0) {
                rc = adv;
                goto done;
            }
            x += adv + (int)(3.5 * fs);
        }
        uint8_t c8[3];
        rgb8(plunge_rgba, c8);
        render_fill_rect(&im, x, y - (int)(0.7 * fs), (int)(0.6 * fs), (int)(0.6 * fs), c8);
        if ((rc = render_text(&im, x + (int)fs, y, 0.8 * fs, 0, INK, "feed straight down")) < 0)
            goto done;
        x += rc + (int)(2.5 * fs);
        render_fill_rect(&im, x, y - (int)(0.7 * fs), (int)(0.6 * fs), (int)(0.6 * fs), INK);
        if ((rc = render_text(&im, x + (int)fs, y, 0.8 * fs, 0, INK, "drill point")) < 0)
            goto done;
        x += rc + (int)(2.5 * fs);
        if ((rc = render_text(&im, x, y, 0.8 * fs, 0, GREY, "- - - rapid")) < 0)
            goto done;
    }
    rc = render_png_write(path, &im);
done:
    for (int k = 0; k < np; k++)
        render_scene_free(P[k].s);
    free(buf.p);
    render_image_free(&im);
    return rc < 0 ? rc : 0;
}

/* ---- the operations' contact sheet -------------------------------------------------------- */
/* An op's path in the part frame, mm: q = (c_x, c_y, depth) in the machine frame, p = R^T q
 * (machine.h), then norm_to_mm. */
static void op_point_mm(const plan_t *p, const machine_op_t *op, int k, double out[3])
{
    double q[3] = {op->path[2 * k], op->path[2 * k + 1], op->depth}, x[3];
    for (int a = 0; a < 3; a++)
        x[a] = op->R[a] * q[0] + op->R[3 + a] * q[1] + op->R[6 + a] * q[2];
    norm_to_mm(&p->norm, x, out);
}

int render_picture_ops(const char *path, const plan_t *plan, const char *title,
                       const render_opts_t *o)
{
    int rc = 0, n = plan->n_ops;
    render_image_t im = {0};
    float *acc = NULL, *one = NULL;
    double *pts = NULL;
    CNC_CHECK(n > 0, CNC_EINVAL, "render: the plan has no operations");
    int shown = n < o->max_panels ? n : o->max_panels;
    int cols = (int)ceil(sqrt(shown * (double)o->w / o->h * 0.9));
    if (cols < 1)
        cols = 1;
    if (cols > shown)
        cols = shown;
    int rows = (shown + cols - 1) / cols;
    double fs = fmax(11, o->h / 50.0), lfs = fmax(10, fmin(fs, (double)o->h / rows / 12));
    int top = (int)(3.6 * fs), gap = (int)(0.4 * fs);
    int pw = (o->w - (cols + 1) * gap) / cols, ph = (o->h - top - (rows + 1) * gap) / rows;
    CNC_CHECK(pw >= 16 && ph >= 16, CNC_EINVAL, "render: %dx%d is too small for %d panels", o->w,
              o->h, shown);
    /* the coarse carving lattice, as plan_carve_mesh lays it out */
    int res = o->ops_res < 8 ? 8 : o->ops_res;
    double hmax = fmax(plan->stock_half[0], fmax(plan->stock_half[1], plan->stock_half[2]));
    double h = 2 * hmax / res, lo[3], hi[3];
    int nn[3];
    for (int a = 0; a < 3; a++) {
        nn[a] = (int)ceil(2 * plan->stock_half[a] / h) + 4;
        lo[a] = -0.5 * nn[a] * h;
        hi[a] = 0.5 * nn[a] * h;
    }
    grid_t g;
    CNC_TRY(grid_init(&g, lo, hi, nn));
    size_t cnt = grid_count(&g);
    acc = malloc(cnt * sizeof *acc);
    one = malloc(cnt * sizeof *one);
    int maxp = 0;
    for (int i = 0; i < n; i++)
        maxp = plan->ops[i].n_path > maxp ? plan->ops[i].n_path : maxp;
    pts = malloc((size_t)(maxp + 2) * 3 * sizeof *pts);
    if (!acc || !one || !pts) {
        rc = cnc_error_set(CNC_ENOMEM, "render: out of memory");
        goto done;
    }
    if ((rc = machine_carve_grid(plan->stock_half, NULL, 0, &g, 4 * h, acc)) < 0 ||
        (rc = render_image_init(&im, o->w, o->h, BG)) < 0)
        goto done;
    char sub[200];
    snprintf(sub, sizeof sub, "%d operations%s: each panel the shape after the operation "
             "(a %d-cell carve) and its tool path", n,
             shown < n ? " (an even selection shown)" : "", res);
    if ((rc = title_bar(&im, title, sub, fs)) < 0)
        goto done;
    double slo[3], shi[3], mm_lo[3], mm_hi[3];
    for (int a = 0; a < 3; a++)
        slo[a] = -plan->stock_half[a], shi[a] = plan->stock_half[a];
    norm_to_mm(&plan->norm, slo, mm_lo);
    norm_to_mm(&plan->norm, shi, mm_hi);
    int next = 0; /* panels in order; op i shown when it is the next of the even selection */
    for (int i = 0; i < n && next < shown; i++) {
        const machine_op_t *op = &plan->ops[i];
        if ((rc = machine_carve_grid(plan->stock_half, op, 1, &g, 4 * h, one)) < 0)
            goto done;
        for (size_t c = 0; c < cnt; c++) /* eq. 9: S_s = max(S_s-1, -O_s), one op at a time */
            acc[c] = acc[c] > one[c] ? acc[c] : one[c];
        int want = shown == n ? i : (int)((long)next * (n - 1) / (shown > 1 ? shown - 1 : 1));
        if (i != want)
            continue;
        mesh_t m = {0};
        double origin[3] = {lo[0] + 0.5 * h, lo[1] + 0.5 * h, lo[2] + 0.5 * h}, step[3] = {h, h, h};
        if ((rc = surface_extract(acc, nn, origin, step, 0.0f, &m)) < 0)
            goto done;
        norm_mesh_to_mm(&plan->norm, &m);
        render_scene_t *s = render_scene_new();
        if (!s) {
            mesh_free(&m);
            rc = CNC_ENOMEM;
            goto done;
        }
        rc = render_scene_add_mesh(s, &m, NULL, PART_RGB, 1);
        if (rc == 0)
            rc = render_scene_add_creases(s, &m, CREASE_DEG, CREASE, 1.0f);
        mesh_free(&m);
        if (rc == 0)
            rc = render_scene_add_box(s, mm_lo, mm_hi, STOCK_EDGE, 1.0f, 1);
        int np = op->n_path;
        for (int k = 0; rc == 0 && k < np; k++)
            op_point_mm(plan, op, k, pts + 3 * k);
        const float *tc = TOOL_RGB[(op->type == MACHINE_OP_DRILL ? 5 : 0) + (op->tool % 5)];
        float c4[4] = {tc[0], tc[1], tc[2], 1};
        if (rc == 0 && np >= 2)
            rc = render_scene_add_polyline(s, pts, np, c4, 1.6f, 0, 1);
        if (rc == 0) { /* the tool's axis at the path's start: where it comes in from */
            double ax[3] = {op->R[6], op->R[7], op->R[8]}, top2[6];
            double len = 0.25 * (mm_hi[2] - mm_lo[2] + mm_hi[0] - mm_lo[0]);
            memcpy(top2, pts, 3 * sizeof *pts);
            for (int a = 0; a < 3; a++)
                top2[3 + a] = pts[a] + len * ax[a];
            static const float axis_rgba[4] = {0.1f, 0.1f, 0.1f, 0.8f};
            rc = render_scene_add_polyline(s, top2, 2, axis_rgba, 1.0f, 1, 1);
            if (rc == 0)
                rc = render_scene_add_points(s, pts, np == 1 ? 1 : 1, c4, 6.0f);
        }
        int x = gap + (next % cols) * (pw + gap), y = top + gap + (next / cols) * (ph + gap);
        char lab[160];
        snprintf(lab, sizeof lab, "%d %s r%.3g %+.0f/%+.0f°", i + 1,
                 op->type == MACHINE_OP_DRILL ? "drill" : "mill", op->radius / plan->norm.scale,
                 op->theta[0] * 180 / M_PI, op->theta[1] * 180 / M_PI);
        if (rc == 0)
            rc = panel(&im, x, y, pw, ph, lab, lfs);
        if (rc == 0)
            rc = render_scene_draw(s, o->view, mm_lo, mm_hi, o->ss > 1 ? 2 : 1, &im, x + 1,
                                   y + (int)(1.8 * lfs), pw - 2, ph - (int)(1.8 * lfs) - 1,
                                   proj_slot(o, next));
        render_scene_free(s);
        if (rc < 0)
            goto done;
        next++;
    }
    rc = render_png_write(path, &im);
done:
    free(acc);
    free(one);
    free(pts);
    render_image_free(&im);
    return rc < 0 ? rc : 0;
}

/* ---- the training curve ------------------------------------------------------------------- */
#define CURVE_MAX_ROWS 1000000

/* The next comma-separated field of *s (NULL at the end); *s moves past it (strsep). */
static char *next_field(char **s)
{
    char *f = *s;
    if (!f)
        return NULL;
    char *c = strchr(f, ',');
    if (c)
        *c = 0, *s = c + 1;
    else
        *s = NULL;
    return f;
}

int render_picture_curve(const char *path, const char *csv_path, const char *title,
                         const render_opts_t *o)
{
    char *text = NULL;
    size_t len = 0;
    CNC_TRY(cnc_file_read(csv_path, 256LL << 20, &text, &len));
    /* columns by name from the header (trainer.h's curve: iter, seconds, loss, loss_m, ...) */
    static const char *want[] = {"iter", "loss", "loss_m", "loss_d", "loss_s", "loss_c",
                                 "train_iou", "best_iou"};
    enum { NW = 8 };
    int col[NW];
    for (int k = 0; k < NW; k++)
        col[k] = -1;
    double *v = NULL;
    int nrow = 0, cap = 0, rc = 0, line = 1;
    render_image_t im = {0};
    char *save = NULL, *ln = strtok_r(text, "\n", &save);
    if (!ln) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: empty curve", csv_path);
        goto done;
    }
    { /* the header */
        int c = 0;
        for (char *s = ln, *f; (f = next_field(&s)); c++)
            for (int k = 0; k < NW; k++)
                if (strcmp(f, want[k]) == 0)
                    col[k] = c;
        if (col[0] < 0 || col[1] < 0) {
            rc = cnc_error_set(CNC_EFORMAT, "%s:1: not a training curve (no iter and loss "
                                            "columns)", csv_path);
            goto done;
        }
    }
    while ((ln = strtok_r(NULL, "\n", &save))) {
        line++;
        if (nrow == CURVE_MAX_ROWS)
            break;
        if (nrow == cap) {
            cap = cap ? 2 * cap : 256;
            double *g = realloc(v, (size_t)cap * NW * sizeof *g);
            if (!g) {
                rc = cnc_error_set(CNC_ENOMEM, "render: out of memory");
                goto done;
            }
            v = g;
        }
        double *r = v + (size_t)nrow * NW;
        for (int k = 0; k < NW; k++)
            r[k] = NAN;
        int c = 0;
        for (char *s = ln, *f; (f = next_field(&s)); c++)
            for (int k = 0; k < NW; k++)
                if (col[k] == c) {
                    char *e;
                    r[k] = strtod(f, &e);
                    if (e == f || *e || !isfinite(r[k])) {
                        rc = cnc_error_set(CNC_EFORMAT, "%s:%d: column %s: bad number '%s'",
                                           csv_path, line, want[k], f);
                        goto done;
                    }
                }
        nrow++;
    }
    if ((rc = render_image_init(&im, o->w, o->h, BG)) < 0)
        goto done;
    double fs = fmax(11, o->h / 50.0);
    char sub[160];
    snprintf(sub, sizeof sub, "%d iterations: the loss terms (log scale, left) and the IoU "
             "(right)", nrow);
    if ((rc = title_bar(&im, title, sub, fs)) < 0)
        goto done;
    int top = (int)(3.6 * fs), gap = (int)(0.5 * fs), pw = (o->w - 3 * gap) / 2;
    int ph = o->h - top - 2 * gap;
    double xmax = 2;
    for (int i = 0; i < nrow; i++)
        xmax = fmax(xmax, v[(size_t)i * NW]);
    for (int side = 0; side < 2; side++) {
        int x = gap + side * (pw + gap), y = top + gap;
        if ((rc = panel(&im, x, y, pw, ph, side ? "IoU" : "loss terms", fs)) < 0)
            goto done;
        int ax = x + (int)(5 * fs), ay = y + (int)(2.5 * fs), aw = pw - (int)(6.5 * fs);
        int ah = ph - (int)(6 * fs);
        int k0 = side ? 6 : 1, k1 = side ? 8 : 6;
        double ymin = INFINITY, ymax = -INFINITY;
        for (int i = 0; i < nrow; i++)
            for (int k = k0; k < k1; k++) {
                double y0 = v[(size_t)i * NW + k];
                if (!isfinite(y0) || (!side && y0 <= 0))
                    continue;
                y0 = side ? y0 : log10(y0);
                ymin = fmin(ymin, y0), ymax = fmax(ymax, y0);
            }
        if (!isfinite(ymin))
            ymin = 0, ymax = 1;
        if (side) /* IoU: up to 1, from 0.5 or the tenth below the lowest */
            ymin = fmin(0.5, floor(ymin * 10) / 10), ymax = 1;
        if (!side)
            ymin = floor(ymin), ymax = ceil(ymax);
        if (ymax - ymin < 1e-9)
            ymax = ymin + 1;
        static const uint8_t axis[3] = {150, 150, 150}, grid[3] = {232, 232, 232};
        for (int t = 0; t <= 5; t++) { /* the value axis: 5 divisions */
            double yv = ymin + (ymax - ymin) * t / 5;
            int yy = ay + ah - (int)lrint(ah * t / 5.0);
            render_fill_rect(&im, ax, yy, aw, 1, grid);
            char s[32];
            if (side)
                snprintf(s, sizeof s, "%.3f", yv);
            else
                snprintf(s, sizeof s, "%.2g", pow(10, yv));
            if ((rc = render_text(&im, x + (int)(0.4 * fs), yy + (int)(0.3 * fs), 0.75 * fs, 0,
                                  INK, s)) < 0)
                goto done;
        }
        int nt = xmax - 1 < 4 ? (int)(xmax - 1) : 4; /* whole iterations only */
        for (int t = 0; t <= nt; t++) {
            double xv = 1 + (xmax - 1) * t / nt;
            int xx = ax + (int)lrint(aw * t / (double)nt);
            render_fill_rect(&im, xx, ay + ah, 1, (int)(0.4 * fs), axis);
            char s[32];
            snprintf(s, sizeof s, "%.0f", xv);
            if ((rc = render_text(&im, xx - (int)(0.5 * fs), ay + ah + (int)(1.4 * fs), 0.75 * fs,
                                  0, INK, s)) < 0)
                goto done;
        }
        if ((rc = render_text(&im, ax + aw / 2 - (int)(2 * fs), ay + ah + (int)(2.8 * fs),
                              0.8 * fs, 0, GREY, "iteration")) < 0)
            goto done;
        render_fill_rect(&im, ax, ay + ah, aw, 1, axis);
        render_fill_rect(&im, ax, ay, 1, ah, axis);
        if (nrow == 0 && (rc = render_text(&im, ax + (int)(2 * fs), ay + ah / 2, fs, 0, GREY,
                                           "no training iteration was run")) < 0)
            goto done;
        int lx = ax + (int)fs;
        for (int k = k0; k < k1; k++) {
            if (col[k] < 0)
                continue;
            uint8_t c8[3];
            rgb8(TOOL_RGB[k - k0], c8);
            double px = NAN, py = NAN;
            for (int i = 0; i < nrow; i++) {
                double xv = v[(size_t)i * NW], yv = v[(size_t)i * NW + k];
                if (!side) {
                    if (!(yv > 0)) {
                        px = NAN;
                        continue;
                    }
                    yv = log10(yv);
                }
                double X = ax + aw * (xmax > 1 ? (xv - 1) / (xmax - 1) : 0.5);
                double Y = ay + ah - ah * (yv - ymin) / (ymax - ymin);
                if (isfinite(px))
                    render_line2d(&im, px, py, X, Y, c8, 2);
                else if (nrow == 1)
                    render_line2d(&im, X - 3, Y, X + 3, Y, c8, 3);
                px = X, py = Y;
            }
            render_fill_rect(&im, lx, ay + (int)(0.3 * fs), (int)(1.4 * fs), (int)(0.35 * fs), c8);
            int adv = render_text(&im, lx + (int)(1.8 * fs), ay + (int)(0.8 * fs), 0.75 * fs, 0,
                                  INK, want[k]);
            if (adv < 0) {
                rc = adv;
                goto done;
            }
            lx += adv + (int)(3 * fs);
        }
    }
    rc = render_png_write(path, &im);
done:
    free(text);
    free(v);
    render_image_free(&im);
    return rc < 0 ? rc : 0;
}

/* ---- a plan ------------------------------------------------------------------------------- */
int render_picture_plan(const char *path, const plan_t *plan, int res, const render_opts_t *o)
{
    mesh_t result = {0}, part = {0};
    int have_part = 0;
    CNC_TRY(plan_carve_mesh(plan, res, &result));
    { /* simplified as `cncnet carve` does (the deviation is sampled on it, refined): the
       * lattice's own triangles would cost a distance query each */
        double ssz[3];
        plan_stock_size_mm(plan, ssz);
        (void)mesh_simplify_result(&result, -1, fmax(ssz[0], fmax(ssz[1], ssz[2])) / res, NULL);
    }
    if (plan->source[0]) {
        mesh_read_opts_t ro;
        mesh_read_opts_default(&ro);
        ro.mm_per_unit = plan->mm_per_unit > 0 ? plan->mm_per_unit : 1;
        have_part = mesh_read(plan->source, &ro, &part, NULL) == 0;
    }
    double slo[3], shi[3], lo[3], hi[3];
    for (int a = 0; a < 3; a++)
        slo[a] = -plan->stock_half[a], shi[a] = plan->stock_half[a];
    norm_to_mm(&plan->norm, slo, lo);
    norm_to_mm(&plan->norm, shi, hi);
    char title[1200];
    snprintf(title, sizeof title, "%s: %d operations", plan->source[0] ? plan->source : "plan",
             plan->n_ops);
    int rc = render_picture_overview(path, have_part ? &part : NULL, &result, lo, hi, title, o,
                                     NULL, NULL);
    mesh_free(&result);
    mesh_free(&part);
    return rc;
}

int render_picture_mesh(const char *path, const mesh_t *m, const char *title,
                        const render_opts_t *o)
{
    render_image_t im = {0};
    render_scene_t *s = render_scene_new();
    if (!s)
        return CNC_ENOMEM;
    int rc = render_scene_add_mesh(s, m, NULL, PART_RGB, 1);
    if (rc == 0)
        rc = render_scene_add_creases(s, m, CREASE_DEG, CREASE, 1.2f);
    double fs = fmax(11, o->h / 50.0);
    int top = (int)(2.6 * fs);
    if (rc == 0)
        rc = render_image_init(&im, o->w, o->h, PANEL);
    if (rc == 0 && o->h > 3 * top) {
        char sub[160];
        double lo[3], hi[3];
        mesh_bbox(m, lo, hi);
        snprintf(sub, sizeof sub, "%s view, %d triangles, %.3f x %.3f x %.3f mm",
                 render_view_name(o->view), m->nt, hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
        rc = render_text(&im, (int)fs, (int)(1.5 * fs), 1.1 * fs, 1, INK, title ? title : "");
        if (rc >= 0)
            rc = render_text(&im, (int)fs, (int)(2.5 * fs), 0.8 * fs, 0, GREY, sub);
    } else {
        top = 0;
    }
    if (rc >= 0)
        rc = render_scene_draw(s, o->view, NULL, NULL, o->ss, &im, 0, top, o->w, o->h - top,
                               proj_slot(o, 0));
    if (rc >= 0)
        rc = render_png_write(path, &im);
    render_scene_free(s);
    render_image_free(&im);
    return rc < 0 ? rc : 0;
}
