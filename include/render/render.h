/* render.h — pictures a machinist looks at before cutting (docs/render.md): shaded, lit images
 * of meshes, toolpaths and plots, rendered off-screen with Mesa's OSMesa (the legacy OpenGL
 * pipeline: a real rasterizer with a depth buffer, no display), text set with FreeType in
 * DejaVu Sans, and written as PNG with libpng (atomically: a temporary file, then rename).
 *
 * Three layers:
 *  - images (render_image_t, a caller-owned RGBA buffer, row 0 at the top): fill, 2D lines,
 *    text, PNG out and in;
 *  - scenes (render_scene_t, opaque): meshes with a colour per vertex or one colour, polylines
 *    (solid or dashed) and point markers, drawn into a rectangle of an image from a named view
 *    with an orthographic camera fitted to the scene; render_proj_t says where a point lands,
 *    so tests can check pixels against coordinates;
 *  - pictures: the overview with the deviation colours, the toolpaths of a G-code program per
 *    set-up and orientation, the contact sheet of a plan's operations, the training curve and
 *    the self-contained HTML report that `cncnet plan` writes.
 *
 * Frames: everything is in mm in the caller's frame, +Z up on the screen except in the top
 * and bottom views. A GL context is made once per thread on first use (OSMesa keeps it; it is
 * not shared between threads).
 */
#ifndef RENDER_H
#define RENDER_H

#include <stddef.h>
#include <stdint.h>
#include "mesh/mesh.h"
#include "plan/plan.h"
#include "sim/sim.h"
#include "workcell/workcell.h"

#define RENDER_MAX_SIZE 8192 /* pixels along either side of one picture */
#ifndef RENDER_FONT
#define RENDER_FONT "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf" /* fonts-dejavu-core */
#endif
#ifndef RENDER_FONT_BOLD
#define RENDER_FONT_BOLD "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf"
#endif

/* ---- images -------------------------------------------------------------------------------- */
typedef struct {
    int w, h;
    uint8_t *px; /* (h, w, 4) RGBA, row 0 at the top; owned */
} render_image_t;

/* A w x h image filled with rgb (opaque). 1 <= w, h <= RENDER_MAX_SIZE, else CNC_EINVAL. */
int render_image_init(render_image_t *im, int w, int h, const uint8_t rgb[3]);
void render_image_free(render_image_t *im); /* NULL or empty is fine */
void render_fill_rect(render_image_t *im, int x, int y, int w, int h, const uint8_t rgb[3]);
/* A straight line of the given width (pixels) from (x0, y0) to (x1, y1), clipped. */
void render_line2d(render_image_t *im, double x0, double y0, double x1, double y1,
                   const uint8_t rgb[3], double width);
/* Text in DejaVu Sans (bold != 0: DejaVu Sans Bold) of `px` pixels, its baseline at y, starting
 * at x; returns its advance width in pixels (>= 0) or CNC_EIO when the font cannot be loaded.
 * im NULL: only measures. UTF-8. */
int render_text(render_image_t *im, int x, int y, double px, int bold, const uint8_t rgb[3],
                const char *text);
/* Write a PNG (8-bit RGB) atomically. CNC_EIO naming the file. */
int render_png_write(const char *path, const render_image_t *im);
/* Read a PNG into RGBA (for tests and the report). CNC_ENOENT, CNC_EFORMAT naming the file. */
int render_png_read(const char *path, render_image_t *im);

/* ---- scenes --------------------------------------------------------------------------------- */
typedef enum {
    RENDER_VIEW_ISO = 0, /* from the front right, above: eye along (1, -1, 1) */
    RENDER_VIEW_ISO_BACK,/* from the back left, above: (-1, 1, 1) */
    RENDER_VIEW_ISO_BELOW, /* from the front right, below: (1, -1, -1) */
    RENDER_VIEW_TOP,     /* looking down -Z: +X right, +Y up */
    RENDER_VIEW_BOTTOM,  /* looking up +Z: +X right, -Y up */
    RENDER_VIEW_FRONT,   /* from -Y: +X right, +Z up */
    RENDER_VIEW_BACK,    /* from +Y: -X right, +Z up */
    RENDER_VIEW_RIGHT,   /* from +X: +Y right, +Z up */
    RENDER_VIEW_LEFT,    /* from -X: -Y right, +Z up */
    RENDER_N_VIEWS
} render_view_t;

/* "iso", "iso-back", "iso-below", "top", "bottom", "front", "back", "right", "left";
 * CNC_EINVAL naming the value otherwise. */
int render_view_parse(const char *s, render_view_t *v);
const char *render_view_name(render_view_t v);

typedef struct render_scene render_scene_t;

/* Where a scene drawing put the world: pixel (x, y) of the image (x right, y down, pixel
 * centres at +0.5) of a point p is render_project(pr, p). */
typedef struct {
    double R[9];      /* world -> view rotation, rows: screen right, screen up, towards the eye */
    double c[3];      /* the world point at the rectangle's centre */
    double px_per_mm;
    double x0, y0;    /* the rectangle's centre in image pixels */
} render_proj_t;
void render_project(const render_proj_t *pr, const double p[3], double *x, double *y);

render_scene_t *render_scene_new(void); /* NULL: out of memory */
void render_scene_free(render_scene_t *s);
/* A mesh (copied), lit and shaded by face: rgb (nv, 3) in [0, 1] per vertex, or NULL for one
 * colour `base`. alpha < 1 draws it translucent after the opaque ones. */
int render_scene_add_mesh(render_scene_t *s, const mesh_t *m, const float *rgb,
                          const float base[3], float alpha);
/* A polyline of n points (n, 3) (copied), width in pixels, dashed or solid, unlit; on_top != 0
 * draws it over every surface (no depth test). */
int render_scene_add_polyline(render_scene_t *s, const double *p, int n, const float rgba[4],
                              float width, int dashed, int on_top);
/* Markers (round points of `size` pixels) at n points (n, 3), drawn over every surface. */
int render_scene_add_points(render_scene_t *s, const double *p, int n, const float rgba[4],
                            float size);
/* The mesh's feature lines: edges whose two faces meet at more than angle_deg, and boundary
 * edges (drawn depth-tested, over the surfaces they lie on). */
int render_scene_add_creases(render_scene_t *s, const mesh_t *m, double angle_deg,
                             const float rgba[4], float width);
/* The 12 edges of the box [lo, hi] (a stock outline), as polylines. */
int render_scene_add_box(render_scene_t *s, const double lo[3], const double hi[3],
                         const float rgba[4], float width, int dashed);
/* Everything's bounding box; 0, or CNC_EINVAL for an empty scene. */
int render_scene_bbox(const render_scene_t *s, double lo[3], double hi[3]);

/* Draw the scene from `view` into the rectangle (x, y, w, h) of im over its background,
 * fitting the box [fit_lo, fit_hi] (NULL: the scene's box) with a margin of 4%, supersampled
 * ss x ss (1..4) for smooth edges; pr (may be NULL) receives the projection. CNC_EINVAL for an
 * empty scene or a rectangle outside im, CNC_EIO when no GL context can be made. */
int render_scene_draw(const render_scene_t *s, render_view_t view, const double *fit_lo,
                      const double *fit_hi, int ss, render_image_t *im, int x, int y, int w,
                      int h, render_proj_t *pr);

/* Free this thread's GL context, drawing buffer and fonts (made again by the next drawing), so
 * that a leak checker sees nothing left at exit. */
void render_release(void);

/* ---- deviation colours ------------------------------------------------------------------------ */
/* The colour of a signed deviation d (mm; > 0 material left outside the target, < 0 over-cut
 * into it): within +-tol a neutral green-grey; material left a ramp from light to deep blue,
 * over-cut from yellow through orange to red, each saturating at range (> tol). */
void render_deviation_rgb(double d, double tol, double range, float rgb[3]);

/* ---- pictures ------------------------------------------------------------------------------- */
typedef struct {
    int w, h;         /* picture size (default 1600 x 1200) */
    int ss;           /* supersampling (default 2) */
    double tol_mm;    /* deviation within +-tol is "on size" (default 0: automatic, about a
                         result cell) */
    double range_mm;  /* the deviation legend's end (0: automatic from the deviations) */
    int max_panels;   /* operations on a contact sheet (default 48; beyond, evenly chosen) */
    int ops_res;      /* the contact sheet's carving grid, cells along the longest side (48) */
    render_view_t view; /* the main view (iso) */
    render_proj_t *proj;/* if not NULL: the projection of each panel drawn, in drawing order, */
    int n_proj;         /* at most n_proj of them (for tests that look at pixels) */
} render_opts_t;
void render_opts_default(render_opts_t *o);

/* The overview: target (may be NULL) and result meshes in the same frame (mm), the result
 * coloured by its signed distance to the target (render_deviation_rgb), a legend with the
 * scale, the stock box [stock_lo, stock_hi] (may be NULL) outlined; three views. With no
 * target the result is shown plain. Deviation figures go to *max_left, *max_over (may be
 * NULL). */
int render_picture_overview(const char *path, const mesh_t *target, const mesh_t *result,
                            const double *stock_lo, const double *stock_hi, const char *title,
                            const render_opts_t *o, double *max_left, double *max_over);

/* The toolpaths of a program (read by gcode_read): one panel per set-up and table orientation
 * in program order, each the stock of size stock_mm (work zero work_zero from its top centre)
 * as the table turns it (workcell_frame_place) with the moves in the work frame: feeds
 * coloured by tool, rapids faint and dashed, plunges and drill points marked, labelled with
 * the set-up and the machine's slot letters and angles. */
int render_picture_paths(const char *path, const gc_prog_t *prog, const machfile_t *mach,
                         const double stock_mm[3], const double work_zero[3], const char *title,
                         const render_opts_t *o);

/* The contact sheet of a plan: one panel per operation, the shape after it (the plan's carve
 * up to it on a coarse grid, eq. 9) with its path drawn in the part frame, labelled. */
int render_picture_ops(const char *path, const plan_t *plan, const char *title,
                       const render_opts_t *o);

/* The training curve NAME.curve.csv (trainer.h's columns): the loss terms (log scale) and the
 * IoU against the iteration. CNC_EFORMAT naming the line of a bad row. */
int render_picture_curve(const char *path, const char *csv_path, const char *title,
                         const render_opts_t *o);

/* A plan as a picture: its carve (plan_carve_mesh at res) against its source part when that
 * can be read (deviation colours), else plain. */
int render_picture_plan(const char *path, const plan_t *plan, int res, const render_opts_t *o);

/* One self-contained HTML page: the report JSON's figures, the pictures embedded as base64
 * data URIs (so it opens from disk with no network), the set-up sheet (markdown) and tool
 * table shown as text. Paths that are NULL or missing are left out; a picture that cannot be
 * read is an error. */
typedef struct {
    const char *title;
    const char *report_json; /* NAME.report.json */
    const char *setup_md;    /* NAME.setup.md */
    const char *tool_table;  /* NAME.tbl */
    const char *png[8];      /* the pictures, in order */
    const char *caption[8];
    int n_png;
} render_report_t;
int render_report_html(const char *path, const render_report_t *rep);

/* One mesh from one view, shaded, filling the picture, with a title. */
int render_picture_mesh(const char *path, const mesh_t *m, const char *title,
                        const render_opts_t *o);

/* ---- the render job: what `cncnet render` runs -------------------------------------------- */

typedef enum { RENDER_IN_MESH, RENDER_IN_PLAN, RENDER_IN_CURVE, RENDER_IN_PROGRAM } render_input_t;

typedef struct {
    const char *input;        /* a mesh (.stl .obj .off .ply), a plan (.json), a training
                                 curve (.csv) or a program (anything else) */
    const char *output;       /* the PNG */
    render_opts_t ro;         /* size, view, supersampling, deviation scale */
    const char *target_path;  /* compare with this part: deviation colours (mesh, program with
                                 machined) */
    double target_mm_per_unit;/* its units (1: mm) */
    double mm_per_unit;       /* a mesh input's units (1: mm) */
    int res;                  /* a plan's carve, cells along the longest side (default 96) */
    int ops;                  /* a plan: the contact sheet of its operations instead */
    int machined;             /* a program: simulate it and show the machined part (with
                                 target_path: its deviation) instead of its toolpaths */
    sim_job_t sim;            /* a program: --plan / --stock / --origin / --machine / --tools as
                                 `cncnet sim` takes them (sim_job_default, then the options) */
} render_job_t;

void render_job_default(render_job_t *job);
/* The kind of input from the file name's extension. */
render_input_t render_input_kind(const char *path);
/* Render the input to the output. 0, or CNC_E* with the stored message (a bad input names the
 * file, line or value). */
int render_job_run(const render_job_t *job);

/* The pictures of a finished simulation (sim_job_run): the program's toolpaths per set-up
 * (paths_png, may be NULL) and the machined part coloured by its deviation from the job's
 * target when it has one (part_png, may be NULL). */
int render_sim_pictures(const sim_job_t *job, const sim_report_t *rep, const char *paths_png,
                        const char *part_png, const render_opts_t *o);

#endif
