/* test_render.c — the pictures (render.h): silhouettes against their projections' exact areas,
 * a program's paths on the pixels their coordinates map to, the over-cut colour exactly where a
 * plan cuts 1 mm into its part, every picture decodes and is not blank, and bad inputs. */
#include "render/render.h"
#include "plan/plan.h"
#include "sim/gcode.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

static const char *tmp(const char *name)
{
    static char buf[4][512];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
    return buf[k];
}

/* A closed prism: the polygon poly (n, 2; counter-clockwise) extruded from z0 to z1. */
static void prism(const double *poly, int n, double z0, double z1, mesh_t *m)
{
    /* fan triangulation: poly must be star-shaped from its first vertex */
    mesh_alloc(m, 2 * n, 2 * (n - 2) + 2 * n);
    for (int i = 0; i < n; i++) {
        double *a = m->v + 3 * i, *b = m->v + 3 * (n + i);
        a[0] = b[0] = poly[2 * i];
        a[1] = b[1] = poly[2 * i + 1];
        a[2] = z0;
        b[2] = z1;
    }
    int t = 0;
    for (int i = 1; i + 1 < n; i++) {
        int *q = m->t + 3 * t++;
        q[0] = 0, q[1] = i + 1, q[2] = i; /* bottom, facing down */
        q = m->t + 3 * t++;
        q[0] = n, q[1] = n + i, q[2] = n + i + 1; /* top */
    }
    for (int i = 0; i < n; i++) {
        int j = (i + 1) % n;
        int *q = m->t + 3 * t++;
        q[0] = i, q[1] = j, q[2] = n + j;
        q = m->t + 3 * t++;
        q[0] = i, q[1] = n + j, q[2] = n + i;
    }
}

static int is_bg(const uint8_t *p, const uint8_t bg[3])
{
    return abs(p[0] - bg[0]) + abs(p[1] - bg[1]) + abs(p[2] - bg[2]) < 6;
}

/* The top-view silhouette of a mesh, in mm², counted pixel by pixel (one sample per pixel:
 * a pixel is covered when its centre is, GL's rasterization rule). */
static double silhouette_mm2(const mesh_t *m, render_view_t view, int w, int h)
{
    render_image_t im;
    static const uint8_t bg[3] = {255, 255, 255};
    render_image_init(&im, w, h, bg);
    render_scene_t *s = render_scene_new();
    static const float c[3] = {0.2f, 0.3f, 0.9f};
    render_scene_add_mesh(s, m, NULL, c, 1);
    render_proj_t pr;
    int rc = render_scene_draw(s, view, NULL, NULL, 1, &im, 0, 0, w, h, &pr);
    CHECK(rc == 0, "draw: %s", cnc_last_error());
    long n = 0;
    for (int i = 0; i < w * h; i++)
        n += !is_bg(im.px + 4 * i, bg);
    render_scene_free(s);
    render_image_free(&im);
    return n / (pr.px_per_mm * pr.px_per_mm);
}

static void test_silhouette(void)
{
    /* an L (asymmetric, so a mirrored or swapped axis shows): 40 x 30 minus 28 x 20, area
     * 40*30 - 28*20 = 640 mm² */
    static const double L[] = {0, 0, 40, 0, 40, 10, 12, 10, 12, 30, 0, 30};
    mesh_t m = {0};
    prism(L, 6, -5, 7, &m);
    double a = silhouette_mm2(&m, RENDER_VIEW_TOP, 400, 300);
    printf("silhouettes (mm²): L top %.2f (exact 640)", a);
    CHECK(fabs(a - 640) <= 0.01 * 640, "L top: %.2f mm² vs 640", a);
    /* the front view of the same prism: 40 x 12 */
    a = silhouette_mm2(&m, RENDER_VIEW_FRONT, 400, 300);
    printf(", front %.2f (480)", a);
    CHECK(fabs(a - 480) <= 0.01 * 480, "L front: %.2f mm² vs 480", a);
    /* right view: 30 x 12 = 360 */
    a = silhouette_mm2(&m, RENDER_VIEW_RIGHT, 300, 400);
    printf(", right %.2f (360)", a);
    CHECK(fabs(a - 360) <= 0.01 * 360, "L right: %.2f mm² vs 360", a);
    mesh_free(&m);
    /* a regular 24-gon of circumradius 10: area 0.5 * 24 * 100 * sin(15°) */
    double poly[48];
    for (int i = 0; i < 24; i++)
        poly[2 * i] = 10 * cos(2 * M_PI * i / 24), poly[2 * i + 1] = 10 * sin(2 * M_PI * i / 24);
    prism(poly, 24, 0, 3, &m);
    double want = 0.5 * 24 * 100 * sin(2 * M_PI / 24);
    a = silhouette_mm2(&m, RENDER_VIEW_TOP, 320, 320);
    printf(", 24-gon top %.2f (%.2f)\n", a, want);
    CHECK(fabs(a - want) <= 0.01 * want, "24-gon top: %.2f mm² vs %.2f", a, want);
    /* the projection mapping itself: a corner of the L lands where render_project says */
    mesh_free(&m);
}

/* Pixel (x, y)'s colour is near rgb (0..1) within tol (0..255 per channel, summed). */
static int near_rgb(const render_image_t *im, double x, double y, const float rgb[3], int tol)
{
    int i = (int)floor(x), j = (int)floor(y);
    if (i < 0 || j < 0 || i >= im->w || j >= im->h)
        return 0;
    const uint8_t *p = im->px + 4 * ((size_t)j * im->w + i);
    int d = 0;
    for (int k = 0; k < 3; k++)
        d += abs(p[k] - (int)lrint(255 * rgb[k]));
    return d <= tol;
}

static void test_paths(void)
{
    /* a square of feeds at Z-2 with tool 1 on a 40 x 30 x 10 stock, the work zero at its top
     * centre; then a drill point */
    const char *prog = "(T1 mill D6.000 L50.000)\n"
                       "G21 G90 G17\nT1 M6\nG43 H1\nM3 S1000\n"
                       "G0 X-12 Y-9 Z5\nG1 Z-2 F100\nG1 X14\nG1 Y8\nG1 X-12\nG1 Y-9\n"
                       "G0 Z5\nM5\nM30\n";
    gcode_opts_t go;
    gcode_opts_default(&go);
    go.machine_zero[2] = 500;
    gc_prog_t p;
    int rc = gcode_parse(prog, strlen(prog), "sq.nc", &go, &p);
    CHECK(rc == 0, "parse: %s", cnc_last_error());
    machfile_t mach;
    machfile_default(&mach);
    render_opts_t o;
    render_opts_default(&o);
    o.w = 640, o.h = 480, o.view = RENDER_VIEW_TOP;
    render_proj_t pr[4];
    o.proj = pr, o.n_proj = 4;
    double stock[3] = {40, 30, 10}, zero[3] = {0, 0, 0};
    const char *png = tmp("paths.png");
    rc = render_picture_paths(png, &p, &mach, stock, zero, "square", &o);
    CHECK(rc == 0, "paths: %s", cnc_last_error());
    render_image_t im;
    CHECK(render_png_read(png, &im) == 0, "read back: %s", cnc_last_error());
    /* every point along the square's sides, 0.5 mm apart, is in the first tool's colour */
    static const float tool1[3] = {0.12f, 0.47f, 0.71f}; /* the palette's first colour */
    static const double sq[5][2] = {{-12, -9}, {14, -9}, {14, 8}, {-12, 8}, {-12, -9}};
    int hit = 0, n = 0;
    for (int s = 0; s < 4; s++) {
        double L = hypot(sq[s + 1][0] - sq[s][0], sq[s + 1][1] - sq[s][1]);
        for (double u = 1.0; u < L - 1.0; u += 0.5, n++) { /* not at the plunge's marker */
            double q[3] = {sq[s][0] + (sq[s + 1][0] - sq[s][0]) * u / L,
                           sq[s][1] + (sq[s + 1][1] - sq[s][1]) * u / L, -2}, x, y;
            render_project(&pr[0], q, &x, &y);
            hit += near_rgb(&im, x, y, tool1, 60);
        }
    }
    CHECK(hit == n && n > 150, "path pixels in the tool's colour: %d of %d", hit, n);
    /* and nowhere near: the square's inside, 3 mm from every side */
    int miss = 0, m2 = 0;
    for (double xx = -9; xx <= 11; xx += 1)
        for (double yy = -6; yy <= 5; yy += 1, m2++) {
            double q[3] = {xx, yy, -2}, x, y;
            render_project(&pr[0], q, &x, &y);
            miss += !near_rgb(&im, x, y, tool1, 90);
        }
    CHECK(miss == m2, "inside the square, away from the path: %d of %d clear", miss, m2);
    /* a mirrored axis would put the path elsewhere: the corner (14, 8) maps up and right of
     * (-12, -9) */
    double x0, y0, x1, y1, a[3] = {-12, -9, -2}, b[3] = {14, 8, -2};
    render_project(&pr[0], a, &x0, &y0);
    render_project(&pr[0], b, &x1, &y1);
    CHECK(x1 > x0 && y1 < y0, "top view: +X right, +Y up (%.0f,%.0f -> %.0f,%.0f)", x0, y0, x1,
          y1);
    render_image_free(&im);
    gcode_free(&p);
}

/* The hue classes of the deviation colours, independently of the ramps' exact values and the
 * lighting: warm (over-cut), neutral green (on size), blue (left). */
static int warm(const uint8_t *p)
{
    return p[0] > p[2] + 60 && p[0] + 10 >= p[1];
}
static int greenish(const uint8_t *p)
{
    return p[1] > p[0] + 10 && p[1] > p[2] + 10;
}

static void test_overcut(void)
{
    /* the target: a 40 x 30 x 20 box; the plan: a slot cut 1 mm into its top, along y = 0 from
     * x = -10 to x = 8 with a 4 mm radius tool (the machine frame is the part frame: no
     * rotation) */
    static const double box[] = {-20, -15, 20, -15, 20, 15, -20, 15};
    mesh_t part = {0}, result = {0};
    prism(box, 4, -10, 10, &part);
    plan_t p;
    memset(&p, 0, sizeof p);
    CHECK(plan_init_for_mesh(&p, &part, "", 1, 0) == 0, "plan: %s", cnc_last_error());
    double s = p.norm.scale;
    double path[4] = {-10 * s, 0, 8 * s, 0};
    p.mill_radii[0] = 4 * s;
    CHECK(plan_add_op(&p, MACHINE_OP_MILL, 0, 0, 4 * s, (10 - 1) * s, path, 2) == 0, "op: %s",
          cnc_last_error());
    CHECK(plan_carve_mesh(&p, 96, &result) == 0, "carve: %s", cnc_last_error());
    render_opts_t o;
    render_opts_default(&o);
    o.w = 900, o.h = 700;
    o.tol_mm = 0.25;
    render_proj_t pr[4];
    o.proj = pr, o.n_proj = 4;
    const char *png = tmp("overcut.png");
    double lo[3] = {-20, -15, -10}, hi[3] = {20, 15, 10}, max_left, max_over;
    int rc = render_picture_overview(png, &part, &result, lo, hi, "over-cut", &o, &max_left,
                                     &max_over);
    CHECK(rc == 0, "overview: %s", cnc_last_error());
    CHECK_NEAR(max_over, 1.0, 0.2, "deepest over-cut (mm)");
    render_image_t im;
    CHECK(render_png_read(png, &im) == 0, "read back: %s", cnc_last_error());
    /* panel 2 is the top view (render.h): the slot's floor, 1 mm below the top, is warm
     * everywhere 1.5 mm inside its edge; the top face 2 mm or more outside it is on size */
    int n_in = 0, w_in = 0, n_out = 0, g_out = 0;
    for (double x = -19; x <= 19; x += 0.5)
        for (double y = -14; y <= 14; y += 0.5) {
            double dx = x < -10 ? x + 10 : x > 8 ? x - 8 : 0, d = hypot(dx, y); /* to the path */
            int inside = d < 4 - 1.5, outside = d > 4 + 2 && fabs(x) < 18 && fabs(y) < 13;
            if (!inside && !outside)
                continue;
            double q[3] = {x, y, inside ? 9 : 10}, px, py;
            render_project(&pr[2], q, &px, &py);
            const uint8_t *c = im.px + 4 * ((size_t)(int)py * im.w + (int)px);
            if (inside)
                n_in++, w_in += warm(c);
            else
                n_out++, g_out += greenish(c) && !warm(c);
        }
    CHECK(n_in > 50 && w_in == n_in, "slot floor in the over-cut colour: %d of %d", w_in, n_in);
    CHECK(n_out > 500 && g_out == n_out, "top face on size: %d of %d", g_out, n_out);
    render_image_free(&im);
    /* the roles swapped: the box (12 triangles, its top face two of them) as the result of a
     * program that never cut the slot, the slotted part as the target: the slot shows as
     * material left (blue) on every pixel 1.5 mm inside it, although no vertex of the box's
     * top lies there (the colours are per vertex of the refined result) */
    const char *png2 = tmp("left.png");
    rc = render_picture_overview(png2, &result, &part, lo, hi, "left", &o, &max_left, &max_over);
    CHECK(rc == 0, "overview (left): %s", cnc_last_error());
    CHECK_NEAR(max_left, 1.0, 0.2, "thickest material left (mm)");
    CHECK(render_png_read(png2, &im) == 0, "read back: %s", cnc_last_error());
    n_in = w_in = n_out = g_out = 0;
    for (double x = -19; x <= 19; x += 0.5)
        for (double y = -14; y <= 14; y += 0.5) {
            double dx = x < -10 ? x + 10 : x > 8 ? x - 8 : 0, d = hypot(dx, y);
            int inside = d < 4 - 1.5, outside = d > 4 + 2 && fabs(x) < 18 && fabs(y) < 13;
            if (!inside && !outside)
                continue;
            double q[3] = {x, y, 10}, px, py;
            render_project(&pr[2], q, &px, &py);
            const uint8_t *c = im.px + 4 * ((size_t)(int)py * im.w + (int)px);
            if (inside)
                n_in++, w_in += c[2] > c[0] + 60 && c[2] > c[1];
            else
                n_out++, g_out += greenish(c);
        }
    CHECK(n_in > 50 && w_in == n_in, "uncut slot in the material-left colour: %d of %d", w_in,
          n_in);
    CHECK(n_out > 500 && g_out == n_out, "top face on size: %d of %d", g_out, n_out);
    render_image_free(&im);
    /* the colour function itself: on size inside +-tol, warm below, blue above */
    float c[3];
    render_deviation_rgb(0.1, 0.25, 2, c);
    CHECK(c[1] > c[0] && c[1] > c[2], "on size is green-grey");
    render_deviation_rgb(-1, 0.25, 2, c);
    CHECK(c[0] > c[2] + 0.3, "over-cut is warm");
    render_deviation_rgb(1, 0.25, 2, c);
    CHECK(c[2] > c[0] + 0.3, "material left is blue");
    /* the contact sheet of the same plan */
    const char *ops = tmp("ops.png");
    rc = render_picture_ops(ops, &p, "ops", &o);
    CHECK(rc == 0, "ops: %s", cnc_last_error());
    plan_free(&p);
    mesh_free(&part);
    mesh_free(&result);
}

/* Decodes, the size asked for, and not blank: at least 5% of the pixels differ from the
 * corner's colour and there are many colours (shading, text). */
static void check_png(const char *path, int w, int h)
{
    render_image_t im;
    int rc = render_png_read(path, &im);
    CHECK(rc == 0, "%s: %s", path, cnc_last_error());
    if (rc)
        return;
    CHECK(im.w == w && im.h == h, "%s: %dx%d, asked %dx%d", path, im.w, im.h, w, h);
    long diff = 0;
    int seen[64] = {0}, n_col = 0;
    for (long i = 0; i < (long)im.w * im.h; i++) {
        const uint8_t *p = im.px + 4 * i;
        diff += !is_bg(p, im.px);
        int k = (p[0] >> 6) * 16 + (p[1] >> 6) * 4 + (p[2] >> 6);
        n_col += !seen[k];
        seen[k] = 1;
    }
    CHECK(diff > 0.05 * im.w * im.h, "%s: only %ld pixels drawn", path, diff);
    CHECK(n_col >= 4, "%s: only %d colour classes", path, n_col);
    render_image_free(&im);
}

static void test_pictures_decode(void)
{
    check_png(tmp("paths.png"), 640, 480);
    check_png(tmp("overcut.png"), 900, 700);
    check_png(tmp("ops.png"), 900, 700);
    /* a curve of three rows */
    const char *csv = tmp("c.curve.csv");
    FILE *f = fopen(csv, "w");
    fputs("iter,seconds,loss,loss_m,loss_d,loss_s,loss_c,train_iou,n_mill,n_drill,infer_iou,"
          "best_iou\n1,1,4.1,0.03,4,0.01,0.08,0.96,8,1,0.96,0.96\n"
          "2,2,3.1,0.02,3,0.01,0.07,0.97,8,1,0.9,0.97\n3,3,2.5,0.02,2.4,0.01,0.05,0.975,8,1,"
          "0.975,0.975\n", f);
    fclose(f);
    render_opts_t o;
    render_opts_default(&o);
    o.w = 800, o.h = 500;
    CHECK(render_picture_curve(tmp("c.png"), csv, "curve", &o) == 0, "curve: %s",
          cnc_last_error());
    check_png(tmp("c.png"), 800, 500);
    /* the HTML embeds them */
    render_report_t rep = {.title = "t", .png = {tmp("c.png"), tmp("ops.png")}, .n_png = 2};
    CHECK(render_report_html(tmp("r.html"), &rep) == 0, "html: %s", cnc_last_error());
    char *text = NULL;
    size_t n = 0;
    CHECK(cnc_file_read(tmp("r.html"), 0, &text, &n) == 0, "read html");
    int imgs = 0;
    for (const char *q = text; q && (q = strstr(q, "src=\"data:image/png;base64,iVBORw0KGgo")); q++)
        imgs++; /* "iVBORw0KGgo" is the PNG signature in base64 */
    CHECK(imgs == 2, "embedded PNGs: %d", imgs);
    CHECK(text && !strstr(text, "http"), "no network reference");
    free(text);
}

static void test_bad_inputs(void)
{
    render_view_t v;
    CHECK(render_view_parse("diagonal", &v) == CNC_EINVAL &&
              strstr(cnc_last_error(), "diagonal"), "bad view: %s", cnc_last_error());
    render_image_t im;
    static const uint8_t bg[3] = {0, 0, 0};
    CHECK(render_image_init(&im, 0, 10, bg) == CNC_EINVAL, "0 wide");
    CHECK(render_image_init(&im, 10, RENDER_MAX_SIZE + 1, bg) == CNC_EINVAL, "too tall");
    /* a curve with a bad number names its line */
    const char *csv = tmp("bad.curve.csv");
    FILE *f = fopen(csv, "w");
    fputs("iter,seconds,loss\n1,1,4.1\n2,2,nan\n", f);
    fclose(f);
    render_opts_t o;
    render_opts_default(&o);
    int rc = render_picture_curve(tmp("bad.png"), csv, "c", &o);
    CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), ":3:"), "bad row: %d %s", rc,
          cnc_last_error());
    CHECK(access(tmp("bad.png"), F_OK) != 0, "no half-written picture");
    f = fopen(csv, "w");
    fputs("a,b\n1,2\n", f);
    fclose(f);
    rc = render_picture_curve(tmp("bad.png"), csv, "c", &o);
    CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), "not a training curve"), "no columns: %s",
          cnc_last_error());
    /* not a PNG */
    CHECK(render_png_read(csv, &im) == CNC_EFORMAT, "not a PNG: %s", cnc_last_error());
    CHECK(render_png_read(tmp("missing.png"), &im) == CNC_ENOENT, "missing");
    /* a truncated PNG */
    char *data = NULL;
    size_t n = 0;
    if (cnc_file_read(tmp("c.png"), 0, &data, &n) == 0) {
        f = fopen(tmp("trunc.png"), "wb");
        fwrite(data, 1, n / 2, f);
        fclose(f);
        CHECK(render_png_read(tmp("trunc.png"), &im) == CNC_EFORMAT, "truncated: %s",
              cnc_last_error());
    }
    free(data);
    /* an empty scene */
    render_scene_t *s = render_scene_new();
    render_image_init(&im, 10, 10, bg);
    CHECK(render_scene_draw(s, RENDER_VIEW_ISO, NULL, NULL, 1, &im, 0, 0, 10, 10, NULL) ==
              CNC_EINVAL, "empty scene");
    render_scene_free(s);
    render_image_free(&im);
    /* a program with no moves */
    gc_prog_t p;
    gcode_opts_t go;
    gcode_opts_default(&go);
    CHECK(gcode_parse("M30\n", 4, "e.nc", &go, &p) == 0, "parse");
    machfile_t mach;
    machfile_default(&mach);
    double stock[3] = {10, 10, 10}, zero[3] = {0, 0, 0};
    rc = render_picture_paths(tmp("e.png"), &p, &mach, stock, zero, "e", &o);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "no moves"), "no moves: %s",
          cnc_last_error());
    gcode_free(&p);
}

int main(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cncnet-test-render-%d", (int)getpid());
    char cmd[600];
    snprintf(cmd, sizeof cmd, "mkdir -p %s", tmpdir);
    if (system(cmd) != 0)
        return 2;
    test_silhouette();
    test_paths();
    test_overcut();
    test_pictures_decode();
    test_bad_inputs();
    render_release();
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    if (system(cmd) != 0)
        printf("could not remove %s\n", tmpdir);
    return test_report("test_render");
}
