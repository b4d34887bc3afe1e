/* scene.c — scenes of meshes, polylines and markers drawn off-screen with Mesa's OSMesa
 * (legacy OpenGL 1.x fixed-function pipeline: two directional lights, flat shading by face,
 * a 24-bit depth buffer) into a rectangle of an RGBA image (render.h). */
#include "render/render.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#define GL_GLEXT_PROTOTYPES 1 /* glBlendFuncSeparate (OpenGL 1.4) */
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>
#include <dlfcn.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    float *xyz, *nrm, *rgb; /* unindexed: (3 nt, 3) each, a face normal on its three corners */
    int nvert;
    float alpha;
} smesh_t;

typedef struct {
    float *xyz; /* (n, 3) */
    int n;
    float rgba[4], width;
    int dashed, on_top, points, segs; /* segs: pairs of points (GL_LINES), not a strip */
} sline_t;

struct render_scene {
    smesh_t *mesh;
    int n_mesh, cap_mesh;
    sline_t *line;
    int n_line, cap_line;
    double lo[3], hi[3];
    int empty;
};

static const char *view_names[RENDER_N_VIEWS] = {"iso",    "iso-back", "iso-below",
                                                 "top",    "bottom",   "front",
                                                 "back",   "right",    "left"};

int render_view_parse(const char *s, render_view_t *v)
{
    for (int i = 0; i < RENDER_N_VIEWS; i++)
        if (strcmp(s, view_names[i]) == 0) {
            *v = (render_view_t)i;
            return 0;
        }
    return cnc_error_set(CNC_EINVAL, "--view '%s': one of iso, iso-back, iso-below, top, "
                                     "bottom, front, back, right, left", s);
}

const char *render_view_name(render_view_t v)
{
    return (unsigned)v < RENDER_N_VIEWS ? view_names[v] : "?";
}

/* The view's rotation: rows are the screen's right, up and the direction towards the eye. */
static void view_rotation(render_view_t v, double R[9])
{
    double e[3], up[3] = {0, 0, 1};
    switch (v) {
    case RENDER_VIEW_TOP: e[0] = 0, e[1] = 0, e[2] = 1, up[1] = 1, up[2] = 0; break;
    case RENDER_VIEW_BOTTOM: e[0] = 0, e[1] = 0, e[2] = -1, up[1] = -1, up[2] = 0; break;
    case RENDER_VIEW_FRONT: e[0] = 0, e[1] = -1, e[2] = 0; break;
    case RENDER_VIEW_BACK: e[0] = 0, e[1] = 1, e[2] = 0; break;
    case RENDER_VIEW_RIGHT: e[0] = 1, e[1] = 0, e[2] = 0; break;
    case RENDER_VIEW_LEFT: e[0] = -1, e[1] = 0, e[2] = 0; break;
    case RENDER_VIEW_ISO_BACK: e[0] = -1, e[1] = 1, e[2] = 1; break;
    case RENDER_VIEW_ISO_BELOW: e[0] = 1, e[1] = -1, e[2] = -1; break;
    default: e[0] = 1, e[1] = -1, e[2] = 1; break;
    }
    double n = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    for (int a = 0; a < 3; a++)
        e[a] /= n;
    /* right = up x e, then up = e x right (Gram-Schmidt) */
    double r[3] = {up[1] * e[2] - up[2] * e[1], up[2] * e[0] - up[0] * e[2],
                   up[0] * e[1] - up[1] * e[0]};
    n = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    for (int a = 0; a < 3; a++)
        r[a] /= n;
    double u[3] = {e[1] * r[2] - e[2] * r[1], e[2] * r[0] - e[0] * r[2],
                   e[0] * r[1] - e[1] * r[0]};
    for (int a = 0; a < 3; a++) {
        R[a] = r[a];
        R[3 + a] = u[a];
        R[6 + a] = e[a];
    }
}

void render_project(const render_proj_t *pr, const double p[3], double *x, double *y)
{
    double d[3] = {p[0] - pr->c[0], p[1] - pr->c[1], p[2] - pr->c[2]};
    double sx = pr->R[0] * d[0] + pr->R[1] * d[1] + pr->R[2] * d[2];
    double sy = pr->R[3] * d[0] + pr->R[4] * d[1] + pr->R[5] * d[2];
    *x = pr->x0 + pr->px_per_mm * sx;
    *y = pr->y0 - pr->px_per_mm * sy;
}

render_scene_t *render_scene_new(void)
{
    render_scene_t *s = calloc(1, sizeof *s);
    if (!s) {
        cnc_error_set(CNC_ENOMEM, "render: out of memory");
        return NULL;
    }
    s->empty = 1;
    for (int a = 0; a < 3; a++)
        s->lo[a] = INFINITY, s->hi[a] = -INFINITY;
    return s;
}

void render_scene_free(render_scene_t *s)
{
    if (!s)
        return;
    for (int i = 0; i < s->n_mesh; i++) {
        free(s->mesh[i].xyz);
        free(s->mesh[i].nrm);
        free(s->mesh[i].rgb);
    }
    for (int i = 0; i < s->n_line; i++)
        free(s->line[i].xyz);
    free(s->mesh);
    free(s->line);
    free(s);
}

static void grow_box(render_scene_t *s, const double p[3])
{
    for (int a = 0; a < 3; a++) {
        if (p[a] < s->lo[a])
            s->lo[a] = p[a];
        if (p[a] > s->hi[a])
            s->hi[a] = p[a];
    }
    s->empty = 0;
}

int render_scene_add_mesh(render_scene_t *s, const mesh_t *m, const float *rgb,
                          const float base[3], float alpha)
{
    if (m->nt <= 0)
        return 0;
    if (s->n_mesh == s->cap_mesh) {
        int cap = s->cap_mesh ? 2 * s->cap_mesh : 8;
        smesh_t *g = realloc(s->mesh, (size_t)cap * sizeof *g);
        if (!g)
            return cnc_error_set(CNC_ENOMEM, "render: out of memory");
        s->mesh = g;
        s->cap_mesh = cap;
    }
    size_t nv = (size_t)m->nt * 3;
    smesh_t sm = {.xyz = malloc(nv * 3 * sizeof(float)), .nrm = malloc(nv * 3 * sizeof(float)),
                  .rgb = malloc(nv * 3 * sizeof(float)), .nvert = (int)nv, .alpha = alpha};
    if (!sm.xyz || !sm.nrm || !sm.rgb) {
        free(sm.xyz), free(sm.nrm), free(sm.rgb);
        return cnc_error_set(CNC_ENOMEM, "render: a mesh of %d triangles: out of memory", m->nt);
    }
    for (int t = 0; t < m->nt; t++) {
        const double *v[3];
        for (int k = 0; k < 3; k++)
            v[k] = m->v + 3 * (size_t)m->t[3 * t + k];
        double e1[3], e2[3], n[3];
        for (int a = 0; a < 3; a++)
            e1[a] = v[1][a] - v[0][a], e2[a] = v[2][a] - v[0][a];
        n[0] = e1[1] * e2[2] - e1[2] * e2[1];
        n[1] = e1[2] * e2[0] - e1[0] * e2[2];
        n[2] = e1[0] * e2[1] - e1[1] * e2[0];
        double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (l > 0)
            n[0] /= l, n[1] /= l, n[2] /= l;
        for (int k = 0; k < 3; k++) {
            size_t o = (3 * (size_t)t + (size_t)k) * 3;
            int vi = m->t[3 * t + k];
            for (int a = 0; a < 3; a++) {
                sm.xyz[o + a] = (float)v[k][a];
                sm.nrm[o + a] = (float)n[a];
                sm.rgb[o + a] = rgb ? rgb[3 * (size_t)vi + a] : base[a];
            }
            grow_box(s, v[k]);
        }
    }
    s->mesh[s->n_mesh++] = sm;
    return 0;
}

static int add_line(render_scene_t *s, const double *p, int n, const float rgba[4], float width,
                    int dashed, int on_top, int points)
{
    if (n <= 0)
        return 0;
    if (s->n_line == s->cap_line) {
        int cap = s->cap_line ? 2 * s->cap_line : 32;
        sline_t *g = realloc(s->line, (size_t)cap * sizeof *g);
        if (!g)
            return cnc_error_set(CNC_ENOMEM, "render: out of memory");
        s->line = g;
        s->cap_line = cap;
    }
    sline_t L = {.xyz = malloc((size_t)n * 3 * sizeof(float)), .n = n, .width = width,
                 .dashed = dashed, .on_top = on_top, .points = points};
    if (!L.xyz)
        return cnc_error_set(CNC_ENOMEM, "render: out of memory");
    memcpy(L.rgba, rgba, sizeof L.rgba);
    for (int i = 0; i < n; i++) {
        for (int a = 0; a < 3; a++)
            L.xyz[3 * i + a] = (float)p[3 * i + a];
        grow_box(s, p + 3 * i);
    }
    s->line[s->n_line++] = L;
    return 0;
}

int render_scene_add_polyline(render_scene_t *s, const double *p, int n, const float rgba[4],
                              float width, int dashed, int on_top)
{
    return add_line(s, p, n, rgba, width, dashed, on_top, 0);
}

int render_scene_add_points(render_scene_t *s, const double *p, int n, const float rgba[4],
                            float size)
{
    return add_line(s, p, n, rgba, size, 0, 1, 1);
}

typedef struct {
    int a, b, t; /* an edge's vertices (a < b) and its triangle */
} edge_t;

static int edge_cmp(const void *x, const void *y)
{
    const edge_t *e = x, *f = y;
    if (e->a != f->a)
        return e->a < f->a ? -1 : 1;
    if (e->b != f->b)
        return e->b < f->b ? -1 : 1;
    return (e->t > f->t) - (e->t < f->t);
}

static void tri_normal(const mesh_t *m, int t, double n[3])
{
    const double *v0 = m->v + 3 * (size_t)m->t[3 * t], *v1 = m->v + 3 * (size_t)m->t[3 * t + 1],
                 *v2 = m->v + 3 * (size_t)m->t[3 * t + 2];
    double e1[3] = {v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]};
    double e2[3] = {v2[0] - v0[0], v2[1] - v0[1], v2[2] - v0[2]};
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (l > 0)
        n[0] /= l, n[1] /= l, n[2] /= l;
}

int render_scene_add_creases(render_scene_t *s, const mesh_t *m, double angle_deg,
                             const float rgba[4], float width)
{
    if (m->nt <= 0)
        return 0;
    size_t ne = (size_t)m->nt * 3;
    edge_t *e = malloc(ne * sizeof *e);
    double *seg = malloc(ne * 6 * sizeof *seg);
    if (!e || !seg) {
        free(e), free(seg);
        return cnc_error_set(CNC_ENOMEM, "render: out of memory");
    }
    for (int t = 0; t < m->nt; t++)
        for (int k = 0; k < 3; k++) {
            int a = m->t[3 * t + k], b = m->t[3 * t + (k + 1) % 3];
            e[3 * (size_t)t + k] = (edge_t){a < b ? a : b, a < b ? b : a, t};
        }
    qsort(e, ne, sizeof *e, edge_cmp);
    double cmax = cos(angle_deg * M_PI / 180);
    int n = 0;
    for (size_t i = 0; i < ne;) {
        size_t j = i + 1;
        while (j < ne && e[j].a == e[i].a && e[j].b == e[i].b)
            j++;
        int draw = j - i != 2; /* a boundary or non-manifold edge */
        if (!draw) {
            double n1[3], n2[3];
            tri_normal(m, e[i].t, n1);
            tri_normal(m, e[i + 1].t, n2);
            draw = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2] < cmax;
        }
        if (draw) {
            memcpy(seg + 6 * n, m->v + 3 * (size_t)e[i].a, 3 * sizeof *seg);
            memcpy(seg + 6 * n + 3, m->v + 3 * (size_t)e[i].b, 3 * sizeof *seg);
            n++;
        }
        i = j;
    }
    int rc = 0;
    if (n > 0 && (rc = add_line(s, seg, 2 * n, rgba, width, 0, 0, 0)) == 0)
        s->line[s->n_line - 1].segs = 1;
    free(e);
    free(seg);
    return rc;
}

int render_scene_add_box(render_scene_t *s, const double lo[3], const double hi[3],
                         const float rgba[4], float width, int dashed)
{
    /* two rings (bottom, top) and four posts */
    for (int z = 0; z < 2; z++) {
        double zz = z ? hi[2] : lo[2];
        double ring[15] = {lo[0], lo[1], zz, hi[0], lo[1], zz, hi[0], hi[1], zz,
                           lo[0], hi[1], zz, lo[0], lo[1], zz};
        CNC_TRY(add_line(s, ring, 5, rgba, width, dashed, 0, 0));
    }
    for (int k = 0; k < 4; k++) {
        double x = (k == 1 || k == 2) ? hi[0] : lo[0], y = k >= 2 ? hi[1] : lo[1];
        double post[6] = {x, y, lo[2], x, y, hi[2]};
        CNC_TRY(add_line(s, post, 2, rgba, width, dashed, 0, 0));
    }
    return 0;
}

int render_scene_bbox(const render_scene_t *s, double lo[3], double hi[3])
{
    CNC_CHECK(!s->empty, CNC_EINVAL, "render: nothing to draw");
    memcpy(lo, s->lo, 3 * sizeof *lo);
    memcpy(hi, s->hi, 3 * sizeof *hi);
    return 0;
}

/* ---- the GL context ---------------------------------------------------------------------- */
/* OSMesa (with its llvmpipe rasterizer, which brings LLVM) is loaded when the first picture is
 * drawn, not linked: linked, the dynamic loader spends about 0.25 s on LLVM's relocations at
 * every start of the binary, also for commands that draw nothing. Each entry point is looked up
 * once and called through a pointer of the header's own type. */
#define RENDER_OSMESA_LIB "libOSMesa.so.8" /* Debian libosmesa6 */
#define GL_FUNCS(X)                                                                              \
    X(OSMesaCreateContextExt) X(OSMesaMakeCurrent) X(OSMesaDestroyContext) X(glViewport)         \
    X(glClearColor) X(glClear) X(glMatrixMode) X(glLoadIdentity) X(glOrtho) X(glLoadMatrixd)     \
    X(glPushMatrix) X(glPopMatrix) X(glLightfv) X(glLightModelfv) X(glLightModeli)              \
    X(glMaterialfv) X(glMaterialf) X(glColorMaterial) X(glShadeModel) X(glDepthFunc)            \
    X(glBlendFuncSeparate) X(glEnable) X(glDisable) X(glEnableClientState)                      \
    X(glDisableClientState) X(glPolygonOffset) X(glDepthMask) X(glVertexPointer)                \
    X(glNormalPointer) X(glColorPointer) X(glColor4f) X(glColor4fv) X(glDrawArrays)             \
    X(glPointSize) X(glLineWidth) X(glLineStipple) X(glFinish)
#define GL_PTR(f) static __typeof__(f) *p_##f;
GL_FUNCS(GL_PTR)
#undef GL_PTR
static void *gl_lib;

static int gl_load(void)
{
    if (gl_lib)
        return 0;
    void *lib = dlopen(RENDER_OSMESA_LIB, RTLD_NOW | RTLD_LOCAL);
    if (!lib)
        return cnc_error_set(CNC_EIO, "render: cannot load %s (Debian libosmesa6): %s",
                             RENDER_OSMESA_LIB, dlerror());
#define GL_SYM(f)                                                                                \
    if (!(*(void **)&p_##f = dlsym(lib, #f))) {                                                  \
        dlclose(lib);                                                                            \
        return cnc_error_set(CNC_EIO, "render: %s has no %s", RENDER_OSMESA_LIB, #f);            \
    }
    GL_FUNCS(GL_SYM)
#undef GL_SYM
    gl_lib = lib;
    return 0;
}
/* from here on every GL call goes through its pointer */
#define GL_CALL(f) p_##f
#define OSMesaCreateContextExt GL_CALL(OSMesaCreateContextExt)
#define OSMesaMakeCurrent GL_CALL(OSMesaMakeCurrent)
#define OSMesaDestroyContext GL_CALL(OSMesaDestroyContext)
#define glViewport GL_CALL(glViewport)
#define glClearColor GL_CALL(glClearColor)
#define glClear GL_CALL(glClear)
#define glMatrixMode GL_CALL(glMatrixMode)
#define glLoadIdentity GL_CALL(glLoadIdentity)
#define glOrtho GL_CALL(glOrtho)
#define glLoadMatrixd GL_CALL(glLoadMatrixd)
#define glPushMatrix GL_CALL(glPushMatrix)
#define glPopMatrix GL_CALL(glPopMatrix)
#define glLightfv GL_CALL(glLightfv)
#define glLightModelfv GL_CALL(glLightModelfv)
#define glLightModeli GL_CALL(glLightModeli)
#define glMaterialfv GL_CALL(glMaterialfv)
#define glMaterialf GL_CALL(glMaterialf)
#define glColorMaterial GL_CALL(glColorMaterial)
#define glShadeModel GL_CALL(glShadeModel)
#define glDepthFunc GL_CALL(glDepthFunc)
#define glBlendFuncSeparate GL_CALL(glBlendFuncSeparate)
#define glEnable GL_CALL(glEnable)
#define glDisable GL_CALL(glDisable)
#define glEnableClientState GL_CALL(glEnableClientState)
#define glDisableClientState GL_CALL(glDisableClientState)
#define glPolygonOffset GL_CALL(glPolygonOffset)
#define glDepthMask GL_CALL(glDepthMask)
#define glVertexPointer GL_CALL(glVertexPointer)
#define glNormalPointer GL_CALL(glNormalPointer)
#define glColorPointer GL_CALL(glColorPointer)
#define glColor4f GL_CALL(glColor4f)
#define glColor4fv GL_CALL(glColor4fv)
#define glDrawArrays GL_CALL(glDrawArrays)
#define glPointSize GL_CALL(glPointSize)
#define glLineWidth GL_CALL(glLineWidth)
#define glLineStipple GL_CALL(glLineStipple)
#define glFinish GL_CALL(glFinish)

/* One OSMesa context per thread, made on first use; its buffer is made current per drawing. */
static _Thread_local OSMesaContext gl_ctx;
static _Thread_local GLubyte *gl_buf;
static _Thread_local size_t gl_cap;

static int gl_current(int w, int h)
{
    CNC_TRY(gl_load());
    if (!gl_ctx) {
        gl_ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, NULL);
        CNC_CHECK(gl_ctx, CNC_EIO, "render: OSMesa cannot make a GL context (Debian "
                                   "libosmesa6)");
    }
    size_t need = (size_t)w * (size_t)h * 4;
    if (need > gl_cap) {
        GLubyte *b = realloc(gl_buf, need);
        if (!b)
            return cnc_error_set(CNC_ENOMEM, "render: a %dx%d buffer: out of memory", w, h);
        gl_buf = b;
        gl_cap = need;
    }
    CNC_CHECK(OSMesaMakeCurrent(gl_ctx, gl_buf, GL_UNSIGNED_BYTE, w, h), CNC_EIO,
              "render: OSMesa cannot draw %dx%d pixels", w, h);
    return 0;
}

/* (image.c) */
void render_release_fonts(void);

void render_release(void)
{
    if (gl_ctx) {
        OSMesaMakeCurrent(NULL, NULL, 0, 0, 0); /* unbind, so the buffer goes with the context */
        OSMesaDestroyContext(gl_ctx);
    }
    gl_ctx = NULL;
    free(gl_buf);
    gl_buf = NULL;
    gl_cap = 0;
    render_release_fonts();
}

static void draw_lines(const render_scene_t *s, int on_top, int ss)
{
    for (int i = 0; i < s->n_line; i++) {
        const sline_t *L = &s->line[i];
        if (L->on_top != on_top)
            continue;
        glColor4fv(L->rgba);
        glVertexPointer(3, GL_FLOAT, 0, L->xyz);
        if (L->points) {
            glPointSize(L->width * (float)ss);
            glDrawArrays(GL_POINTS, 0, L->n);
            continue;
        }
        glLineWidth(L->width * (float)ss);
        if (L->dashed) {
            glEnable(GL_LINE_STIPPLE);
            glLineStipple(ss * 2, 0x0f0f);
        }
        glDrawArrays(L->segs ? GL_LINES : GL_LINE_STRIP, 0, L->n);
        if (L->dashed)
            glDisable(GL_LINE_STIPPLE);
    }
}

int render_scene_draw(const render_scene_t *s, render_view_t view, const double *fit_lo,
                      const double *fit_hi, int ss, render_image_t *im, int x, int y, int w,
                      int h, render_proj_t *pr)
{
    double lo[3], hi[3];
    CNC_TRY(render_scene_bbox(s, lo, hi));
    if (fit_lo && fit_hi)
        memcpy(lo, fit_lo, sizeof lo), memcpy(hi, fit_hi, sizeof hi);
    CNC_CHECK(w >= 1 && h >= 1 && x >= 0 && y >= 0 && x + w <= im->w && y + h <= im->h,
              CNC_EINVAL, "render: panel %dx%d at %d,%d outside the %dx%d picture", w, h, x, y,
              im->w, im->h);
    ss = ss < 1 ? 1 : ss > 4 ? 4 : ss;
    render_proj_t P;
    view_rotation(view, P.R);
    /* fit: the projected extent of the box's eight corners, and its depth range */
    double c[3], smin[3] = {INFINITY, INFINITY, INFINITY}, smax[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int a = 0; a < 3; a++)
        c[a] = 0.5 * (lo[a] + hi[a]);
    double dlo[3], dhi[3]; /* also the scene's own box, for the depth range */
    CNC_TRY(render_scene_bbox(s, dlo, dhi));
    for (int box = 0; box < 2; box++)
        for (int k = 0; k < 8; k++) {
            const double *bl = box ? dlo : lo, *bh = box ? dhi : hi;
            double q[3] = {(k & 1 ? bh[0] : bl[0]) - c[0], (k & 2 ? bh[1] : bl[1]) - c[1],
                           (k & 4 ? bh[2] : bl[2]) - c[2]};
            for (int r = 0; r < 3; r++) {
                double v = P.R[3 * r] * q[0] + P.R[3 * r + 1] * q[1] + P.R[3 * r + 2] * q[2];
                if (box == 0 || r == 2) {
                    smin[r] = fmin(smin[r], v);
                    smax[r] = fmax(smax[r], v);
                }
            }
        }
    double cx = 0.5 * (smin[0] + smax[0]), cy = 0.5 * (smin[1] + smax[1]);
    for (int a = 0; a < 3; a++) /* the centre of the projected extent, back in the world */
        c[a] += P.R[a] * cx + P.R[3 + a] * cy;
    double ext_x = fmax(smax[0] - smin[0], 1e-9), ext_y = fmax(smax[1] - smin[1], 1e-9);
    P.px_per_mm = 0.92 * fmin(w / ext_x, h / ext_y);
    memcpy(P.c, c, sizeof P.c);
    P.x0 = x + 0.5 * w;
    P.y0 = y + 0.5 * h;
    if (pr)
        *pr = P;

    int W = w * ss, H = h * ss;
    CNC_TRY(gl_current(W, H));
    glViewport(0, 0, W, H);
    /* drawn over transparent black with premultiplied alpha, then composed over the image's
     * own pixels under the panel (OSMesa does not keep what the buffer held before) */
    glClearColor(0, 0, 0, 0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    double hw = 0.5 * W / (P.px_per_mm * ss), hh = 0.5 * H / (P.px_per_mm * ss);
    double depth = fmax(smax[2] - smin[2], 1e-6);
    glOrtho(-hw, hw, -hh, hh, -(smax[2] + 0.05 * depth), -(smin[2] - 0.05 * depth));
    glMatrixMode(GL_MODELVIEW);
    /* modelview = R · translate(-c): column-major */
    GLdouble M[16] = {P.R[0], P.R[3], P.R[6], 0, P.R[1], P.R[4], P.R[7], 0,
                      P.R[2], P.R[5], P.R[8], 0, 0,      0,      0,      1};
    M[12] = -(P.R[0] * c[0] + P.R[1] * c[1] + P.R[2] * c[2]);
    M[13] = -(P.R[3] * c[0] + P.R[4] * c[1] + P.R[5] * c[2]);
    M[14] = -(P.R[6] * c[0] + P.R[7] * c[1] + P.R[8] * c[2]);
    glLoadMatrixd(M);

    /* a key light from the upper left of the viewer, a weaker fill from the lower right, both
     * fixed to the camera (lights are given in eye space: the modelview is pushed to identity) */
    glPushMatrix();
    glLoadIdentity();
    GLfloat key[4] = {-0.45f, 0.6f, 0.66f, 0}, fill[4] = {0.6f, -0.15f, 0.78f, 0};
    GLfloat kd[4] = {0.62f, 0.62f, 0.62f, 1}, fd[4] = {0.42f, 0.42f, 0.44f, 1};
    GLfloat amb[4] = {0.30f, 0.30f, 0.30f, 1}, spec[4] = {0.18f, 0.18f, 0.18f, 1};
    GLfloat none[4] = {0, 0, 0, 1};
    glLightfv(GL_LIGHT0, GL_POSITION, key);
    glLightfv(GL_LIGHT0, GL_DIFFUSE, kd);
    glLightfv(GL_LIGHT0, GL_SPECULAR, spec);
    glLightfv(GL_LIGHT1, GL_POSITION, fill);
    glLightfv(GL_LIGHT1, GL_DIFFUSE, fd);
    glLightfv(GL_LIGHT1, GL_SPECULAR, none);
    glPopMatrix();
    glLightModelfv(GL_LIGHT_MODEL_AMBIENT, amb);
    glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_TRUE);
    glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, spec);
    glMaterialf(GL_FRONT_AND_BACK, GL_SHININESS, 24);
    glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
    glEnable(GL_COLOR_MATERIAL);
    glEnable(GL_LIGHT0);
    glEnable(GL_LIGHT1);
    glEnable(GL_NORMALIZE);
    glShadeModel(GL_SMOOTH);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LEQUAL);
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glEnableClientState(GL_VERTEX_ARRAY);

    /* opaque meshes, pushed back a little so that lines on their surface win the depth test */
    glEnable(GL_POLYGON_OFFSET_FILL);
    glPolygonOffset(1, 1);
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1) { /* translucent ones after, not writing depth */
            glDepthMask(GL_FALSE);
        }
        for (int i = 0; i < s->n_mesh; i++) {
            const smesh_t *m = &s->mesh[i];
            if ((m->alpha < 1) != pass)
                continue;
            glEnable(GL_LIGHTING);
            glEnableClientState(GL_NORMAL_ARRAY);
            glEnableClientState(GL_COLOR_ARRAY);
            glVertexPointer(3, GL_FLOAT, 0, m->xyz);
            glNormalPointer(GL_FLOAT, 0, m->nrm);
            if (m->alpha < 1) {
                glDisableClientState(GL_COLOR_ARRAY);
                glColor4f(m->rgb[0], m->rgb[1], m->rgb[2], m->alpha);
            } else {
                glColorPointer(3, GL_FLOAT, 0, m->rgb);
            }
            glDrawArrays(GL_TRIANGLES, 0, m->nvert);
            glDisableClientState(GL_NORMAL_ARRAY);
            glDisableClientState(GL_COLOR_ARRAY);
        }
        glDepthMask(GL_TRUE);
    }
    glDisable(GL_POLYGON_OFFSET_FILL);
    glDisable(GL_LIGHTING);
    glEnable(GL_LINE_SMOOTH);
    glEnable(GL_POINT_SMOOTH);
    draw_lines(s, 0, ss);
    glDisable(GL_DEPTH_TEST);
    draw_lines(s, 1, ss);
    glDisableClientState(GL_VERTEX_ARRAY);
    glFinish();

    /* back into the image: GL's rows go bottom up; ss x ss boxes averaged */
    for (int j = 0; j < h; j++)
        for (int i = 0; i < w; i++) {
            unsigned acc[4] = {0, 0, 0, 0};
            for (int dj = 0; dj < ss; dj++)
                for (int di = 0; di < ss; di++) {
                    const GLubyte *q = gl_buf + ((size_t)((h - 1 - j) * ss + dj) * (size_t)W +
                                                 (size_t)(i * ss + di)) * 4;
                    acc[0] += q[0], acc[1] += q[1], acc[2] += q[2], acc[3] += q[3];
                }
            uint8_t *d = im->px + ((size_t)(y + j) * (size_t)im->w + (size_t)(x + i)) * 4;
            unsigned n = (unsigned)(ss * ss), a = (acc[3] + n / 2) / n;
            for (int k = 0; k < 3; k++) { /* premultiplied "over" */
                unsigned v = (acc[k] + n / 2) / n + (255 - a) * d[k] / 255;
                d[k] = (uint8_t)(v > 255 ? 255 : v);
            }
            d[3] = 255;
        }
    return 0;
}
