/* mesh.c — mesh_t basics, file checks before OpenMesh sees a file, welding and statistics
 * (include/mesh/mesh.h). The OpenMesh calls themselves live in mesh_openmesh.cpp (mesh_om.h).
 *
 * Why the pre-checks: OpenMesh trusts headers. A binary STL whose header claims 2^31 triangles
 * is "not binary-sized" to OpenMesh, so it is parsed as ASCII and yields garbage; an OFF whose
 * header claims more vertices than the file holds is read to EOF in silence; and "nan" in a
 * text file silently becomes 0. So every file is looked at here first, cheaply (no allocation
 * driven by a claim), and gets one clear line naming what is wrong.
 */
#include "mesh/mesh.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh_om.h"

#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- basics ------------------------------------------------------------------------------ */
void mesh_read_opts_default(mesh_read_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->mm_per_unit = 1.0;
    o->weld_tol = -1.0;
}

int mesh_units_parse(const char *s, double *mm_per_unit)
{
    static const struct {
        const char *name;
        double mm;
    } units[] = {{"mm", 1.0}, {"cm", 10.0}, {"m", 1000.0}, {"in", 25.4}};
    for (size_t i = 0; s && i < sizeof units / sizeof units[0]; i++)
        if (strcmp(s, units[i].name) == 0) {
            *mm_per_unit = units[i].mm;
            return 0;
        }
    return cnc_error_set(CNC_EINVAL, "units: '%s' is not one of mm, cm, m, in", s ? s : "");
}

int mesh_alloc(mesh_t *m, int nv, int nt)
{
    memset(m, 0, sizeof *m);
    CNC_CHECK(nv >= 0 && nt >= 0, CNC_EINVAL, "mesh_alloc: negative size (%d, %d)", nv, nt);
    m->v = cnc_calloc((size_t)nv * 3, sizeof(double));
    m->t = cnc_calloc((size_t)nt * 3, sizeof(int));
    if (!m->v || !m->t) {
        mesh_free(m);
        return CNC_ENOMEM;
    }
    m->nv = nv;
    m->nt = nt;
    return 0;
}

void mesh_free(mesh_t *m)
{
    if (!m)
        return;
    free(m->v);
    free(m->t);
    memset(m, 0, sizeof *m);
}

int mesh_append(mesh_t *a, const mesh_t *b)
{
    CNC_CHECK((long long)a->nv + b->nv <= INT_MAX && (long long)a->nt + b->nt <= INT_MAX,
              CNC_ENOMEM, "mesh_append: more than 2^31 vertices or triangles");
    double *v = cnc_realloc(a->v, (size_t)(a->nv + b->nv) * 3, sizeof(double));
    if (!v)
        return CNC_ENOMEM;
    a->v = v;
    int *t = cnc_realloc(a->t, (size_t)(a->nt + b->nt) * 3, sizeof(int));
    if (!t)
        return CNC_ENOMEM;
    a->t = t;
    if (b->nv)
        memcpy(a->v + 3 * (size_t)a->nv, b->v, (size_t)b->nv * 3 * sizeof(double));
    for (size_t i = 0; i < (size_t)b->nt * 3; i++)
        a->t[3 * (size_t)a->nt + i] = b->t[i] + a->nv;
    a->nv += b->nv;
    a->nt += b->nt;
    return 0;
}

void mesh_bbox(const mesh_t *m, double lo[3], double hi[3])
{
    for (int k = 0; k < 3; k++) {
        lo[k] = m->nv ? INFINITY : 0.0;
        hi[k] = m->nv ? -INFINITY : 0.0;
    }
    for (int i = 0; i < m->nv; i++)
        for (int k = 0; k < 3; k++) {
            double x = m->v[3 * i + k];
            if (x < lo[k])
                lo[k] = x;
            if (x > hi[k])
                hi[k] = x;
        }
}

/* ---- welding: a spatial hash of cells of size >= tol ------------------------------------ */
/* A vertex joins the nearest earlier representative within tol found in the 27 cells around
 * it, else becomes a representative itself. Expected O(n); deterministic (input order). */
typedef struct {
    int64_t key[3];
    int head; /* first representative in this cell, -1 if the slot is empty */
} weld_slot_t;

static uint64_t weld_hash(const int64_t k[3])
{
    uint64_t h = (uint64_t)k[0] * 0x9e3779b97f4a7c15ULL;
    h ^= (uint64_t)k[1] * 0xc2b2ae3d27d4eb4fULL + (h << 6) + (h >> 2);
    h ^= (uint64_t)k[2] * 0x165667b19e3779f9ULL + (h << 6) + (h >> 2);
    return h ^ (h >> 29);
}

static weld_slot_t *weld_find(weld_slot_t *tab, size_t mask, const int64_t k[3])
{
    size_t i = (size_t)weld_hash(k) & mask;
    while (tab[i].head >= 0 &&
           (tab[i].key[0] != k[0] || tab[i].key[1] != k[1] || tab[i].key[2] != k[2]))
        i = (i + 1) & mask;
    return &tab[i];
}

int mesh_weld(mesh_t *m, double tol)
{
    CNC_CHECK(tol >= 0 && isfinite(tol), CNC_EINVAL, "weld tolerance %g must be >= 0", tol);
    int nv = m->nv;
    if (nv == 0)
        return 0;
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        CNC_CHECK(m->t[i] >= 0 && m->t[i] < nv, CNC_EINVAL,
                  "mesh_weld: triangle %zu refers to vertex %d of %d", i / 3, m->t[i], nv);
    for (size_t i = 0; i < (size_t)nv * 3; i++)
        CNC_CHECK(isfinite(m->v[i]), CNC_EINVAL, "mesh_weld: vertex %zu is not finite", i / 3);

    /* Cell size: tol, but coarse enough that cell coordinates fit int64 comfortably. With
     * tol == 0 the cells are the exact coordinates (bit patterns), so only equals merge. */
    double lo[3], hi[3], maxabs = 0;
    mesh_bbox(m, lo, hi);
    for (int k = 0; k < 3; k++)
        maxabs = fmax(maxabs, fmax(fabs(lo[k]), fabs(hi[k])));
    double cell = tol;
    if (cell > 0 && maxabs / cell > 1e15)
        cell = maxabs / 1e15;
    int exact = !(cell > 0);

    size_t cap = 16;
    while (cap < (size_t)nv * 2)
        cap <<= 1;
    weld_slot_t *tab = cnc_calloc(cap, sizeof *tab);
    int *next = cnc_calloc((size_t)nv, sizeof(int)); /* chain of representatives per cell */
    int *map = cnc_calloc((size_t)nv, sizeof(int));  /* old vertex -> representative */
    int *newid = cnc_calloc((size_t)nv, sizeof(int));
    if (!tab || !next || !map || !newid) {
        free(tab), free(next), free(map), free(newid);
        return CNC_ENOMEM;
    }
    for (size_t i = 0; i < cap; i++)
        tab[i].head = -1;

    const double tol2 = tol * tol;
    int merged = 0;
    for (int i = 0; i < nv; i++) {
        const double *p = m->v + 3 * i;
        int64_t c[3];
        for (int k = 0; k < 3; k++) {
            if (exact) {
                double x = p[k] + 0.0; /* -0.0 -> +0.0 so both land in one cell */
                memcpy(&c[k], &x, sizeof x);
            } else {
                c[k] = (int64_t)floor(p[k] / cell);
            }
        }
        int best = -1;
        double bestd = INFINITY;
        int r = exact ? 0 : 1;
        for (int dx = -r; dx <= r; dx++)
            for (int dy = -r; dy <= r; dy++)
                for (int dz = -r; dz <= r; dz++) {
                    int64_t q[3] = {c[0] + dx, c[1] + dy, c[2] + dz};
                    weld_slot_t *s = weld_find(tab, cap - 1, q);
                    for (int j = s->head; j >= 0; j = next[j]) {
                        const double *o = m->v + 3 * j;
                        double d2 = (p[0] - o[0]) * (p[0] - o[0]) + (p[1] - o[1]) * (p[1] - o[1]) +
                                    (p[2] - o[2]) * (p[2] - o[2]);
                        if (d2 <= tol2 && (d2 < bestd || (d2 == bestd && j < best))) {
                            bestd = d2;
                            best = j;
                        }
                    }
                }
        if (best >= 0) {
            map[i] = best;
            merged++;
        } else {
            map[i] = i;
            weld_slot_t *s = weld_find(tab, cap - 1, c);
            if (s->head < 0)
                memcpy(s->key, c, sizeof c);
            next[i] = s->head;
            s->head = i;
        }
    }

    /* Remap triangles, then keep only representatives that a triangle uses (in input order). */
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        m->t[i] = map[m->t[i]];
    for (int i = 0; i < nv; i++)
        newid[i] = -1;
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        newid[m->t[i]] = 0;
    int n = 0;
    for (int i = 0; i < nv; i++)
        if (newid[i] == 0) {
            newid[i] = n;
            memmove(m->v + 3 * (size_t)n, m->v + 3 * (size_t)i, 3 * sizeof(double));
            n++;
        }
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        m->t[i] = newid[m->t[i]];
    m->nv = n;
    free(tab), free(next), free(map), free(newid);
    return merged;
}

/* ---- statistics ------------------------------------------------------------------------- */
typedef struct {
    uint64_t key; /* (min vertex << 32) | max vertex */
    uint32_t tf;  /* triangle << 1 | (1 if traversed min -> max) */
} edge_rec_t;

/* LSD radix sort on key, 11-bit digits, skipping digits above the highest key bit: O(n). */
static int edge_sort(edge_rec_t *e, size_t n, uint64_t maxkey)
{
    edge_rec_t *tmp = cnc_calloc(n, sizeof *tmp);
    if (!tmp)
        return CNC_ENOMEM;
    edge_rec_t *src = e, *dst = tmp;
    for (int shift = 0; shift < 64 && (maxkey >> shift) != 0; shift += 11) {
        size_t cnt[2048] = {0};
        for (size_t i = 0; i < n; i++)
            cnt[(src[i].key >> shift) & 2047]++;
        size_t sum = 0;
        for (int d = 0; d < 2048; d++) {
            size_t c = cnt[d];
            cnt[d] = sum;
            sum += c;
        }
        for (size_t i = 0; i < n; i++)
            dst[cnt[(src[i].key >> shift) & 2047]++] = src[i];
        edge_rec_t *sw = src;
        src = dst;
        dst = sw;
    }
    if (src != e)
        memcpy(e, src, n * sizeof *e);
    free(tmp);
    return 0;
}

static int uf_find(int *parent, int x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]]; /* path halving */
        x = parent[x];
    }
    return x;
}

static void uf_union(int *parent, int a, int b)
{
    a = uf_find(parent, a);
    b = uf_find(parent, b);
    if (a != b) {
        if (a < b)
            parent[b] = a;
        else
            parent[a] = b;
    }
}

/* A triangle is degenerate when twice its area is below 1e-10 of its longest edge squared
 * (height < 1e-10 x length): repeated corners after welding and exactly collinear corners. */
static int tri_geometry(const double *a, const double *b, const double *c, double *area2,
                        double *det)
{
    double u[3], w[3], x[3];
    for (int k = 0; k < 3; k++) {
        u[k] = b[k] - a[k];
        w[k] = c[k] - a[k];
    }
    x[0] = u[1] * w[2] - u[2] * w[1];
    x[1] = u[2] * w[0] - u[0] * w[2];
    x[2] = u[0] * w[1] - u[1] * w[0];
    *area2 = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    *det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
    double l0 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    double l1 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    double l2 = (c[0] - b[0]) * (c[0] - b[0]) + (c[1] - b[1]) * (c[1] - b[1]) +
                (c[2] - b[2]) * (c[2] - b[2]);
    double lmax = fmax(l0, fmax(l1, l2));
    return *area2 <= 1e-10 * lmax;
}

int mesh_compute_stats(const mesh_t *m, mesh_stats_t *s)
{
    memset(s, 0, sizeof *s);
    s->nv_raw = s->nv = m->nv;
    s->nt_raw = s->nt = m->nt;
    mesh_bbox(m, s->bbmin, s->bbmax);
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        CNC_CHECK(m->t[i] >= 0 && m->t[i] < m->nv, CNC_EINVAL,
                  "mesh stats: triangle %zu refers to vertex %d of %d", i / 3, m->t[i], m->nv);
    if (m->nt == 0)
        return 0;
    CNC_CHECK((size_t)m->nt < ((size_t)1 << 30), CNC_EINVAL, "mesh stats: too many triangles");

    /* Area and signed volume (divergence theorem: V = sum over faces of a.(b x c) / 6),
     * taken about the bounding-box centre so that float noise far from the origin cancels. */
    double ctr[3];
    for (int k = 0; k < 3; k++)
        ctr[k] = 0.5 * (s->bbmin[k] + s->bbmax[k]);
    double area2 = 0, det6 = 0;
    for (int f = 0; f < m->nt; f++) {
        double p[3][3], a2, det;
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                p[j][k] = m->v[3 * m->t[3 * f + j] + k] - ctr[k];
        s->n_degenerate += tri_geometry(p[0], p[1], p[2], &a2, &det);
        area2 += a2;
        det6 += det;
    }
    s->area = 0.5 * area2;
    s->volume = det6 / 6.0;

    /* Edges: sort the 3 nt directed edges by undirected key; each run of equal keys is one
     * edge, used by run-length triangles. Repeated-corner edges (a == b) are no edges. */
    size_t ne = 0;
    edge_rec_t *e = cnc_calloc((size_t)m->nt * 3, sizeof *e);
    int *parent = cnc_calloc((size_t)m->nt, sizeof(int));
    if (!e || !parent) {
        free(e), free(parent);
        return CNC_ENOMEM;
    }
    uint64_t maxkey = 0;
    for (int f = 0; f < m->nt; f++) {
        parent[f] = f;
        for (int k = 0; k < 3; k++) {
            uint32_t a = (uint32_t)m->t[3 * f + k], b = (uint32_t)m->t[3 * f + (k + 1) % 3];
            if (a == b)
                continue;
            uint32_t lo = a < b ? a : b, hi = a < b ? b : a;
            e[ne].key = ((uint64_t)lo << 32) | hi;
            e[ne].tf = ((uint32_t)f << 1) | (a < b);
            if (e[ne].key > maxkey)
                maxkey = e[ne].key;
            ne++;
        }
    }
    int rc = edge_sort(e, ne, maxkey);
    if (rc < 0) {
        free(e), free(parent);
        return rc;
    }
    for (size_t i = 0; i < ne;) {
        size_t j = i + 1;
        while (j < ne && e[j].key == e[i].key)
            j++;
        size_t run = j - i;
        if (run == 1)
            s->n_boundary_edges++;
        else if (run >= 3)
            s->n_nonmanifold_edges++;
        else if ((e[i].tf & 1) == (e[i + 1].tf & 1))
            s->n_inconsistent_edges++; /* both faces walk it the same way: a flipped face */
        for (size_t k = i + 1; k < j; k++)
            uf_union(parent, (int)(e[i].tf >> 1), (int)(e[k].tf >> 1));
        i = j;
    }
    for (int f = 0; f < m->nt; f++)
        s->n_components += uf_find(parent, f) == f;
    free(e), free(parent);
    return 0;
}

/* ---- pre-checks on the file ------------------------------------------------------------- */
typedef enum { FMT_STL, FMT_OBJ, FMT_OFF, FMT_PLY } mesh_fmt_t;

/* A byte that can appear in a text mesh file (UTF-8 names included). */
static int is_text_byte(unsigned char c)
{
    return c >= 0x20 ? c != 0x7f : (c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v');
}

static int read_head(const char *path, unsigned char *buf, size_t n, size_t *got)
{
    *got = 0;
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    *got = fread(buf, 1, n, f);
    int bad = ferror(f);
    fclose(f);
    CNC_CHECK(!bad, CNC_EIO, "%s: read error", path);
    return 0;
}

/* Binary STL: every corner coordinate must be finite. Checked here because OpenMesh's reader
 * merges corners through an ordered map, where a NaN compares equal to everything: the facet
 * would vanish as "degenerate" instead of being reported. (Normals are not used: not checked.) */
static int stl_check_finite(const char *path, uint64_t n)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    unsigned char buf[50 * 1024];
    int rc = fseek(f, 84, SEEK_SET) == 0 ? 0 : cnc_error_set(CNC_EIO, "%s: cannot seek", path);
    for (uint64_t done = 0; rc == 0 && done < n;) {
        size_t want = (size_t)(n - done < 1024 ? n - done : 1024);
        if (fread(buf, 50, want, f) != want) {
            rc = cnc_error_set(CNC_EIO, "%s: read error", path);
            break;
        }
        for (size_t i = 0; i < want && rc == 0; i++)
            for (int k = 3; k < 12; k++) {
                uint32_t u = (uint32_t)buf[50 * i + 4 * k] | (uint32_t)buf[50 * i + 4 * k + 1] << 8 |
                             (uint32_t)buf[50 * i + 4 * k + 2] << 16 |
                             (uint32_t)buf[50 * i + 4 * k + 3] << 24;
                if ((u & 0x7f800000u) == 0x7f800000u) { /* exponent all ones: inf or NaN */
                    float x;
                    memcpy(&x, &u, sizeof x);
                    rc = cnc_error_set(CNC_EFORMAT,
                                       "%s: triangle %llu has a non-finite coordinate (%g)", path,
                                       (unsigned long long)(done + i + 1), (double)x);
                    break;
                }
            }
        done += want;
    }
    fclose(f);
    return rc;
}

/* STL: decide binary vs ASCII by content, and check a binary header against the file size
 * before OpenMesh reads it (84-byte header + 50 bytes per triangle). *facets = the triangle
 * count the file claims (binary), or -1 (ASCII: counted by the text scan). */
static int stl_precheck(const char *path, long long size, int *binary, long long *facets)
{
    unsigned char head[1024];
    size_t got;
    CNC_TRY(read_head(path, head, sizeof head, &got));
    int text = 1;
    for (size_t i = 0; i < got; i++)
        text = text && is_text_byte(head[i]);
    size_t p = 0;
    while (p < got && isspace(head[p]))
        p++;
    int solid = got - p >= 5 && strncmp((const char *)head + p, "solid", 5) == 0;
    uint64_t n = 0;
    if (got >= 84)
        n = (uint64_t)head[80] | (uint64_t)head[81] << 8 | (uint64_t)head[82] << 16 |
            (uint64_t)head[83] << 24;
    uint64_t need = 84 + 50 * n;
    /* Many binary exporters start the 80-byte header with "solid" too: those are told apart
     * by the binary triangle data (non-text bytes) right after it. */
    if (text && solid) {
        *binary = 0;
        *facets = -1;
        return 0;
    }
    if (text && !(got >= 84 && need == (uint64_t)size))
        return cnc_error_set(CNC_EFORMAT,
                             "%s: not an STL file: text that does not start with 'solid'", path);
    *binary = 1;
    if (size < 84)
        return cnc_error_set(CNC_EFORMAT,
                             "%s: truncated binary STL: %lld bytes, shorter than the 84-byte header",
                             path, size);
    if (need > (uint64_t)size)
        return cnc_error_set(CNC_EFORMAT,
                             "%s: truncated binary STL: header claims %llu triangles (%llu bytes) "
                             "but the file holds %lld bytes (%lld whole triangles)",
                             path, (unsigned long long)n, (unsigned long long)need, size,
                             (size - 84) / 50);
    if (n == 0)
        return cnc_error_set(CNC_EFORMAT, "%s: no triangles (binary STL header says 0)", path);
    *facets = (long long)n;
    return stl_check_finite(path, n);
}

/* Scan a text mesh file: every number on a coordinate line must be finite ("nan", "inf",
 * "1e999" would otherwise become 0 in OpenMesh's stream parsing, or poison every later figure).
 * Data lines: STL "vertex", OBJ "v"; for PLY everything after "end_header", for OFF everything
 * after the first line; '#' comments never. For ASCII STL also counts "endloop" lines (= the
 * facets in the file, to tell how many OpenMesh's reader skipped). */
static int text_scan(const char *path, mesh_fmt_t fmt, long long *facets)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    char *line = NULL;
    size_t cap = 0;
    ssize_t len;
    long lineno = 0;
    long long loops = 0;
    int in_header = fmt == FMT_PLY;
    int rc = 0;
    while (rc == 0 && (len = getline(&line, &cap, f)) >= 0) {
        lineno++;
        char *s = line;
        while (*s == ' ' || *s == '\t')
            s++;
        if (in_header) {
            if (strncmp(s, "end_header", 10) == 0)
                in_header = 0;
            continue;
        }
        if (*s == '#' || *s == 0 || *s == '\n' || *s == '\r')
            continue;
        if (fmt == FMT_STL) {
            if (strncmp(s, "endloop", 7) == 0)
                loops++;
            if (strncmp(s, "vertex", 6) != 0)
                continue;
            s += 6;
        } else if (fmt == FMT_OBJ) {
            if (!(s[0] == 'v' && (s[1] == ' ' || s[1] == '\t')))
                continue; /* names, groups, materials, normals: not coordinates */
            s += 1;
        } else if (fmt == FMT_OFF && lineno == 1) {
            continue; /* "OFF" (or "OFF n m k" on one line: counts, checked elsewhere) */
        }
        /* Each token that strtod consumes entirely must be finite. */
        while (*s) {
            while (*s && isspace((unsigned char)*s))
                s++;
            if (!*s)
                break;
            char *tok = s;
            while (*s && !isspace((unsigned char)*s))
                s++;
            char save = *s;
            *s = 0;
            if (strpbrk(tok, "nNiIeE")) { /* only these can spell inf/nan or overflow */
                char *end;
                double x = strtod(tok, &end);
                if (end != tok && *end == 0 && !isfinite(x))
                    rc = cnc_error_set(CNC_EFORMAT, "%s:%ld: non-finite coordinate '%s'", path,
                                       lineno, tok);
            }
            *s = save;
            if (rc)
                break;
        }
    }
    int bad = ferror(f);
    free(line);
    fclose(f);
    if (rc)
        return rc;
    CNC_CHECK(!bad, CNC_EIO, "%s: read error", path);
    if (facets)
        *facets = loops;
    return 0;
}

/* Counts whitespace-separated tokens from byte offset `from` to the end, ignoring '#' comment
 * lines (OFF). Cheap: one pass, no allocation. */
static int count_tokens(const char *path, long long from, long long *ntok)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    if (fseek(f, (long)from, SEEK_SET) != 0) {
        fclose(f);
        return cnc_error_set(CNC_EIO, "%s: cannot seek", path);
    }
    long long n = 0;
    int c, in_tok = 0, comment = 0, bol = 1;
    while ((c = getc(f)) != EOF) {
        if (bol && c == '#')
            comment = 1;
        bol = c == '\n';
        if (comment) {
            comment = c != '\n';
            continue;
        }
        int sp = isspace(c);
        if (!sp && !in_tok)
            n++;
        in_tok = !sp;
    }
    fclose(f);
    *ntok = n;
    return 0;
}

/* A plain text "OFF" whose counts share the header's line ("OFF 432 880 0", as OpenSCAD and
 * others write it): OpenMesh's reader takes the first vertex line for the counts and reads
 * garbage, so such a file is read here. Is this one? */
static int off_counts_inline(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return 0;
    char line[256];
    int yes = 0;
    if (fgets(line, sizeof line, f)) {
        char w[16];
        long long a, b;
        yes = sscanf(line, " %15s %lld %lld", w, &a, &b) == 3 && strcmp(w, "OFF") == 0;
    }
    fclose(f);
    return yes;
}

/* The next line that is not blank or a '#' comment, into buf; 0 at the end of the file. */
static int off_next_line(FILE *f, char *buf, int n)
{
    while (fgets(buf, n, f)) {
        const char *p = buf;
        while (isspace((unsigned char)*p))
            p++;
        if (*p && *p != '#')
            return 1;
    }
    return 0;
}

/* Read a plain text OFF with the counts on its header line (off_counts_inline; off_precheck
 * has checked the counts against the file): vertices (extra values on a line, e.g. colours,
 * ignored), faces fan-triangulated, a face with fewer than 3 corners or a corner out of range
 * counted in rep->n_bad_faces and skipped, as OpenMesh's importer does. */
static int off_read_inline(const char *path, mesh_t *out, mesh_om_report_t *rep)
{
    memset(out, 0, sizeof *out);
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    char line[65536];
    long long nv = 0, nf = 0;
    int rc = 0;
    if (!off_next_line(f, line, sizeof line) || sscanf(line, " OFF %lld %lld", &nv, &nf) != 2) {
        fclose(f);
        return cnc_error_set(CNC_EFORMAT, "%s: OFF header: expected vertex, face and edge counts",
                             path);
    }
    /* at most 3 triangles a face on average is what a fan of the counted corners gives; grow
     * when a face has more */
    long long cap_t = nf > 0 ? nf : 1;
    out->v = cnc_calloc((size_t)(nv > 0 ? nv : 1), 3 * sizeof *out->v);
    out->t = cnc_calloc((size_t)cap_t, 3 * sizeof *out->t);
    if (!out->v || !out->t) {
        fclose(f);
        mesh_free(out);
        return CNC_ENOMEM;
    }
    for (long long i = 0; rc == 0 && i < nv; i++) {
        double *p = out->v + 3 * i;
        if (!off_next_line(f, line, sizeof line) ||
            sscanf(line, "%lf %lf %lf", &p[0], &p[1], &p[2]) != 3)
            rc = cnc_error_set(CNC_EFORMAT, "%s: OFF vertex %lld: expected three numbers", path,
                               i + 1);
    }
    out->nv = (int)nv;
    long long nt = 0;
    for (long long i = 0; rc == 0 && i < nf; i++) {
        if (!off_next_line(f, line, sizeof line)) {
            rc = cnc_error_set(CNC_EFORMAT, "%s: OFF face %lld: missing", path, i + 1);
            break;
        }
        char *p = line, *e;
        long k = strtol(p, &e, 10);
        if (e == p || k < 3 || k > 65536) {
            rep->n_bad_faces++;
            continue;
        }
        p = e;
        /* every corner checked before any triangle of the face is kept */
        int bad = 0;
        const char *q0 = p;
        for (long c = 0; c < k && !bad; c++) {
            long x = strtol(p, &e, 10);
            bad = e == p || x < 0 || x >= nv;
            p = e;
        }
        if (bad) {
            rep->n_bad_faces++;
            continue;
        }
        rep->n_polygons++;
        p = (char *)q0;
        long first = -1, prev = -1;
        for (long c = 0; rc == 0 && c < k; c++) {
            long x = strtol(p, &e, 10);
            p = e;
            if (c == 0)
                first = x;
            else if (c >= 2) {
                if (nt >= cap_t) {
                    cap_t *= 2;
                    int *t = realloc(out->t, (size_t)cap_t * 3 * sizeof *t);
                    if (!t) {
                        rc = CNC_ENOMEM;
                        break;
                    }
                    out->t = t;
                }
                out->t[3 * nt] = (int)first;
                out->t[3 * nt + 1] = (int)prev;
                out->t[3 * nt + 2] = (int)x;
                nt++;
            }
            prev = x;
        }
    }
    fclose(f);
    out->nt = (int)nt;
    if (rc)
        mesh_free(out);
    return rc;
}

/* OFF: "[ST][C][N][4][n]OFF [BINARY]" then "nV nF nE". Check that the file can hold what the
 * header claims (>= 3 numbers per vertex, >= 4 per face; binary: 12 and 16 bytes) before
 * OpenMesh loops over the claim. Sets *binary for the text scan. */
static int off_precheck(const char *path, long long size, int *binary)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    char word[64] = "";
    int rc = 0;
    if (fscanf(f, " %63s", word) != 1 || strlen(word) < 3 ||
        strcmp(word + strlen(word) - 3, "OFF") != 0) {
        fclose(f);
        return cnc_error_set(CNC_EFORMAT, "%s: not an OFF file: first word '%.20s', expected 'OFF'",
                             path, word);
    }
    int ndim = strchr(word, 'n') != NULL; /* nOFF: the vertex dimension comes first */
    /* The rest of the first line: "BINARY" or counts. Skip '#' lines before the counts. */
    long long cnt[4] = {0, 0, 0, 0};
    int want = 3 + ndim;
    *binary = 0;
    int c;
    long pos = ftell(f);
    char w2[16] = "";
    if (fscanf(f, " %15s", w2) == 1 && strcmp(w2, "BINARY") == 0) {
        *binary = 1;
        while ((c = getc(f)) != EOF && c != '\n')
            ;
        unsigned char b[16];
        size_t got = fread(b, 1, (size_t)want * 4, f);
        if (got < (size_t)want * 4)
            rc = cnc_error_set(CNC_EFORMAT, "%s: truncated binary OFF header", path);
        for (int i = 0; rc == 0 && i < want; i++)
            cnt[i] = (long long)(int32_t)((uint32_t)b[4 * i] | (uint32_t)b[4 * i + 1] << 8 |
                                          (uint32_t)b[4 * i + 2] << 16 | (uint32_t)b[4 * i + 3] << 24);
    } else {
        fseek(f, pos, SEEK_SET);
        for (int i = 0; rc == 0 && i < want; i++) {
            while ((c = getc(f)) != EOF && isspace(c))
                ;
            while (c == '#') { /* comment line */
                while ((c = getc(f)) != EOF && c != '\n')
                    ;
                while ((c = getc(f)) != EOF && isspace(c))
                    ;
            }
            if (c != EOF)
                ungetc(c, f);
            if (fscanf(f, "%lld", &cnt[i]) != 1)
                rc = cnc_error_set(CNC_EFORMAT,
                                   "%s: OFF header: expected vertex, face and edge counts", path);
        }
    }
    long long data_at = ftell(f);
    fclose(f);
    if (rc)
        return rc;
    long long nv = cnt[ndim], nf = cnt[ndim + 1];
    CNC_CHECK(nv >= 0 && nf >= 0 && nv <= INT_MAX && nf <= INT_MAX, CNC_EFORMAT,
              "%s: OFF header counts out of range: %lld vertices, %lld faces", path, nv, nf);
    if (*binary) {
        long long need = 12 * nv + 16 * nf;
        CNC_CHECK(size - data_at >= need, CNC_EFORMAT,
                  "%s: truncated: header claims %lld vertices and %lld faces (at least %lld bytes) "
                  "but the file holds %lld bytes after the header",
                  path, nv, nf, need, size - data_at);
    } else {
        long long ntok;
        CNC_TRY(count_tokens(path, data_at, &ntok));
        long long need = 3 * nv + 4 * nf;
        CNC_CHECK(ntok >= need, CNC_EFORMAT,
                  "%s: truncated: header claims %lld vertices and %lld faces (at least %lld "
                  "numbers) but the file holds %lld",
                  path, nv, nf, need, ntok);
    }
    return 0;
}

static int ply_type_size(const char *t)
{
    static const struct {
        const char *name;
        int size;
    } types[] = {{"char", 1},   {"uchar", 1},   {"int8", 1},    {"uint8", 1},  {"short", 2},
                 {"ushort", 2}, {"int16", 2},   {"uint16", 2},  {"int", 4},    {"uint", 4},
                 {"int32", 4},  {"uint32", 4},  {"float", 4},   {"float32", 4}, {"double", 8},
                 {"float64", 8}};
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        if (strcmp(t, types[i].name) == 0)
            return types[i].size;
    return 0;
}

/* PLY: parse the header's elements and properties, and check that the body can hold the
 * claimed vertices and faces (faces counted with >= 3 indices each). */
static int ply_precheck(const char *path, long long size, int *binary)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_EIO, "%s: cannot open: %s", path, strerror(errno));
    char line[512];
    int rc = 0, lineno = 0, ended = 0;
    long long nv = 0, nf = 0, min_bytes = 0, min_tok = 0, cur_n = 0;
    int cur_is_face = 0;
    *binary = 0;
    while (rc == 0 && fgets(line, sizeof line, f)) {
        lineno++;
        char a[64] = "", b[64] = "", c3[64] = "", d[64] = "";
        int nw = sscanf(line, "%63s %63s %63s %63s", a, b, c3, d);
        if (lineno == 1) {
            if (nw < 1 || strcmp(a, "ply") != 0)
                rc = cnc_error_set(CNC_EFORMAT, "%s: not a PLY file: first line is not 'ply'",
                                   path);
            continue;
        }
        if (nw < 1)
            continue;
        if (strcmp(a, "end_header") == 0) {
            ended = 1;
            break;
        }
        if (strcmp(a, "format") == 0) {
            *binary = strcmp(b, "ascii") != 0;
        } else if (strcmp(a, "element") == 0) {
            char *end;
            errno = 0;
            cur_n = nw >= 3 ? strtoll(c3, &end, 10) : -1;
            if (nw < 3 || *end || errno || cur_n < 0 || cur_n > INT_MAX) {
                rc = cnc_error_set(CNC_EFORMAT, "%s:%d: bad element count '%s'", path, lineno, c3);
                break;
            }
            cur_is_face = strcmp(b, "face") == 0;
            if (strcmp(b, "vertex") == 0)
                nv = cur_n;
            if (cur_is_face)
                nf = cur_n;
        } else if (strcmp(a, "property") == 0) {
            /* per element: scalar = 1 number; list = count + (3 items for faces, else 0) */
            int items = 0, sz = ply_type_size(b), isz = 0;
            if (strcmp(b, "list") == 0) {
                sz = ply_type_size(c3);
                isz = ply_type_size(d);
                items = cur_is_face ? 3 : 0;
            }
            if (!sz || (strcmp(b, "list") == 0 && !isz)) {
                rc = cnc_error_set(CNC_EFORMAT, "%s:%d: unknown PLY property type", path, lineno);
                break;
            }
            min_bytes += cur_n * (sz + items * isz);
            min_tok += cur_n * (1 + items);
        }
    }
    long long data_at = ftell(f);
    fclose(f);
    if (rc)
        return rc;
    CNC_CHECK(ended, CNC_EFORMAT, "%s: PLY header has no 'end_header' line", path);
    if (*binary) {
        CNC_CHECK(size - data_at >= min_bytes, CNC_EFORMAT,
                  "%s: truncated: header claims %lld vertices and %lld faces (at least %lld bytes) "
                  "but the file holds %lld bytes after the header",
                  path, nv, nf, min_bytes, size - data_at);
    } else {
        long long ntok;
        CNC_TRY(count_tokens(path, data_at, &ntok));
        CNC_CHECK(ntok >= min_tok, CNC_EFORMAT,
                  "%s: truncated: header claims %lld vertices and %lld faces (at least %lld "
                  "numbers) but the file holds %lld",
                  path, nv, nf, min_tok, ntok);
    }
    return 0;
}

/* ---- reading ---------------------------------------------------------------------------- */
int mesh_read(const char *path, const mesh_read_opts_t *opts, mesh_t *out, mesh_stats_t *stats)
{
    memset(out, 0, sizeof *out);
    mesh_read_opts_t o;
    mesh_read_opts_default(&o);
    if (opts)
        o = *opts;
    if (o.mm_per_unit == 0)
        o.mm_per_unit = 1;
    CNC_CHECK(isfinite(o.mm_per_unit) && o.mm_per_unit > 0, CNC_EINVAL,
              "units: factor %g to mm must be positive", o.mm_per_unit);
    CNC_CHECK(isfinite(o.scale_to_mm) && o.scale_to_mm >= 0 && o.scale_to_mm <= 1e5, CNC_EINVAL,
              "scale-to: %g mm must be in [0, 100000] (0: as read)", o.scale_to_mm);
    CNC_CHECK(isfinite(o.weld_tol), CNC_EINVAL, "weld tolerance %g is not finite", o.weld_tol);

    long long size;
    CNC_TRY(cnc_file_check(path, &size)); /* missing file, directory, not a regular file */
    char ext[16];
    cnc_path_ext(path, ext, sizeof ext);
    mesh_fmt_t fmt;
    if (strcmp(ext, "stl") == 0)
        fmt = FMT_STL;
    else if (strcmp(ext, "obj") == 0)
        fmt = FMT_OBJ;
    else if (strcmp(ext, "off") == 0)
        fmt = FMT_OFF;
    else if (strcmp(ext, "ply") == 0)
        fmt = FMT_PLY;
    else
        return cnc_error_set(CNC_EINVAL,
                             "%s: unknown mesh extension '%s%s' (expected .stl, .obj, .off or .ply)",
                             path, ext[0] ? "." : "", ext[0] ? ext : "(none)");
    CNC_CHECK(size > 0, CNC_EFORMAT, "%s: empty file (0 bytes)", path);

    int binary = 0;
    long long facets = -1; /* faces the file claims, where known (STL) */
    if (fmt == FMT_STL)
        CNC_TRY(stl_precheck(path, size, &binary, &facets));
    else if (fmt == FMT_OFF)
        CNC_TRY(off_precheck(path, size, &binary));
    else if (fmt == FMT_PLY)
        CNC_TRY(ply_precheck(path, size, &binary));
    if (!binary)
        CNC_TRY(text_scan(path, fmt, fmt == FMT_STL ? &facets : NULL));

    mesh_om_report_t rep = {0, 0, 0};
    if (fmt == FMT_OFF && !binary && off_counts_inline(path))
        CNC_TRY(off_read_inline(path, out, &rep));
    else
        CNC_TRY(mesh_om_read(path, ext, binary, out, &rep));

    int rc = 0;
    int nv_raw = out->nv, nt_raw = out->nt;
    int dropped = rep.n_bad_faces;
    if (fmt == FMT_STL && facets > rep.n_polygons)
        dropped += (int)(facets - rep.n_polygons); /* OpenMesh skips repeated-corner facets */
    for (int i = 0; rc == 0 && i < out->nv; i++) {
        const double *p = out->v + 3 * i;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
            rc = cnc_error_set(CNC_EFORMAT, "%s: vertex %d has a non-finite coordinate (%g, %g, %g)",
                               path, i + 1, p[0], p[1], p[2]);
    }
    if (rc == 0 && out->nt == 0) {
        if (fmt == FMT_STL && facets > 0)
            rc = cnc_error_set(CNC_EFORMAT,
                               "%s: all %lld triangles are degenerate (repeated corners, zero area)",
                               path, facets);
        else if (rep.n_bad_faces > 0)
            rc = cnc_error_set(CNC_EFORMAT,
                               "%s: no usable triangles (%d faces refer to missing vertices)", path,
                               rep.n_bad_faces);
        else if (out->nv > 0)
            rc = cnc_error_set(CNC_EFORMAT, "%s: no triangles: %d vertices but no faces", path,
                               out->nv);
        else
            rc = cnc_error_set(CNC_EFORMAT,
                               "%s: no triangles: nothing in the file reads as a vertex or a face",
                               path);
    }
    if (rc) {
        mesh_free(out);
        return rc;
    }

    /* Into mm first, so the tolerance and every later figure are in mm. */
    for (size_t i = 0; i < (size_t)out->nv * 3; i++)
        out->v[i] *= o.mm_per_unit;
    double lo[3], hi[3];
    mesh_bbox(out, lo, hi);
    if (o.scale_to_mm > 0) {
        const double longest = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
        if (!(longest > 0) || !isfinite(longest)) {
            mesh_free(out);
            return cnc_error_set(CNC_EINVAL, "%s: cannot scale an empty bounding box to %g mm",
                                 path, o.scale_to_mm);
        }
        const double k = o.scale_to_mm / longest;
        for (size_t i = 0; i < (size_t)out->nv * 3; i++)
            out->v[i] *= k;
        /* the weld tolerance scales with the part: given in file units, it follows them */
        if (o.weld_tol > 0)
            o.weld_tol *= k;
        mesh_bbox(out, lo, hi);
    }
    double diag = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                       (hi[2] - lo[2]) * (hi[2] - lo[2]));
    double tol = o.weld_tol < 0 ? 1e-6 * diag : o.weld_tol * o.mm_per_unit;
    int merged = mesh_weld(out, tol);
    if (merged < 0) {
        mesh_free(out);
        return merged;
    }
    mesh_stats_t st;
    rc = mesh_compute_stats(out, &st);
    if (rc == 0 && st.n_degenerate == st.nt)
        rc = cnc_error_set(CNC_EFORMAT, "%s: all %d triangles have zero area", path, st.nt);
    if (rc) {
        mesh_free(out);
        return rc;
    }
    st.nv_raw = nv_raw;
    st.nt_raw = nt_raw;
    st.n_welded = merged;
    st.n_reader_warnings = rep.n_warnings;
    st.n_dropped = dropped;
    st.weld_tol = tol;
    if (stats)
        *stats = st;
    return 0;
}

/* ---- writing ---------------------------------------------------------------------------- */
int mesh_write(const char *path, const mesh_t *m, int ascii)
{
    char ext[16];
    cnc_path_ext(path, ext, sizeof ext);
    CNC_CHECK(strcmp(ext, "stl") == 0 || strcmp(ext, "obj") == 0 || strcmp(ext, "off") == 0 ||
                  strcmp(ext, "ply") == 0,
              CNC_EINVAL, "%s: unknown mesh extension '.%s' (expected .stl, .obj, .off or .ply)",
              path, ext);
    /* Refuse what no reader could use rather than write it: an empty mesh (a plan
     * that cuts the whole stock away), and vertices that are not finite -- or that OpenMesh's
     * single-precision writers would turn into infinities (|x| > FLT_MAX, e.g. a centre at
     * 1e308 mm): the file would be valid but its part unreadable (mesh_read refuses it). */
    CNC_CHECK(m->nt > 0 && m->nv > 0, CNC_EINVAL, "refusing to write %s: the mesh has no triangles",
              path);
    for (size_t i = 0; i < (size_t)m->nt * 3; i++)
        CNC_CHECK(m->t[i] >= 0 && m->t[i] < m->nv, CNC_EINVAL,
                  "refusing to write %s: triangle %zu refers to vertex %d of %d", path, i / 3,
                  m->t[i], m->nv);
    for (size_t i = 0; i < (size_t)m->nv * 3; i++)
        CNC_CHECK(isfinite(m->v[i]) && fabs(m->v[i]) <= FLT_MAX, CNC_EINVAL,
                  "refusing to write %s: vertex %zu is not finite (%g%s)", path, i / 3, m->v[i],
                  isfinite(m->v[i]) ? " overflows the file's 32-bit floats" : "");

    /* OpenMesh picks its writer by extension, so the temporary keeps one: x.stl.tmp.PID.stl */
    char tmp[4200];
    CNC_TRY(cnc_tmp_path(tmp, sizeof tmp - 8, path));
    strcat(tmp, ".");
    strcat(tmp, ext);
    FILE *probe = fopen(tmp, "wb"); /* a clear message for an unwritable place */
    if (!probe)
        return cnc_error_set(CNC_EIO, "%s: cannot create: %s", path, strerror(errno));
    fclose(probe);
    int rc = mesh_om_write(tmp, ext, m, strcmp(ext, "stl") == 0 && !ascii, NULL);
    if (rc < 0) {
        remove(tmp);
        return rc;
    }
    return cnc_rename_commit(tmp, path);
}

/* ---- checks for the planner: is the part solid, are its units plausible? ------------------ */
int mesh_check_solid(const mesh_t *m, char *why, size_t n)
{
    if (why && n)
        why[0] = 0;
    if (!m || m->nt == 0) {
        if (why && n)
            snprintf(why, n, "the mesh has no triangles");
        return 0;
    }
    mesh_stats_t s;
    CNC_TRY(mesh_compute_stats(m, &s));
    if (s.n_boundary_edges > 0) {
        if (why && n)
            snprintf(why, n,
                     "the mesh is not closed (%d boundary edge%s, %d non-manifold): it has no "
                     "inside, so nothing of it can be machined or measured (IoU 0); close its holes",
                     s.n_boundary_edges, s.n_boundary_edges == 1 ? "" : "s",
                     s.n_nonmanifold_edges);
        return 0;
    }
    if (why && n && (s.n_nonmanifold_edges > 0 || s.n_inconsistent_edges > 0))
        snprintf(why, n, "closed, but with %d non-manifold and %d inconsistently oriented edges",
                 s.n_nonmanifold_edges, s.n_inconsistent_edges);
    return 1;
}

const char *mesh_units_hint(const double size_mm[3])
{
    static _Thread_local char buf[256];
    double big = 0;
    for (int a = 0; a < 3; a++)
        if (isfinite(size_mm[a]) && size_mm[a] > big)
            big = size_mm[a];
    if (big >= MESH_UNITS_MIN_MM && big <= MESH_UNITS_MAX_MM)
        return NULL;
    if (big < MESH_UNITS_MIN_MM) {
        /* the file's numbers were read as mm: name the larger units that bring the part into
         * the plausible range (0.1 "mm" -> 100 mm in m, 2.54 mm in inches) */
        static const struct {
            const char *name;
            double mm;
        } u[] = {{"cm", 10}, {"m", 1000}, {"in", 25.4}};
        char list[96] = "";
        int k = 0;
        for (int i = 0; i < 3; i++)
            if (big * u[i].mm >= MESH_UNITS_MIN_MM && big * u[i].mm <= MESH_UNITS_MAX_MM) {
                size_t l = strlen(list);
                snprintf(list + l, sizeof list - l, "%s--units %s", k ? " or " : "", u[i].name);
                k++;
            }
        if (k)
            snprintf(buf, sizeof buf, "the part is %.3g mm across: did you mean %s?", big, list);
        else
            snprintf(buf, sizeof buf, "the part is %.3g mm across: are the file's units right?",
                     big);
    } else {
        snprintf(buf, sizeof buf,
                 "the part is %.3g mm across: did you mean --units mm (the default), or is the "
                 "file in a smaller unit than mm?", big);
    }
    return buf;
}
