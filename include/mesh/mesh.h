/* mesh.h — triangle meshes in and out (OpenMesh adapter), welding, statistics.
 *
 * A mesh_t is a plain indexed triangle soup owned by the caller: vertices in millimetres once
 * read (mesh_read applies the --units factor), triangles as vertex index triples. Reading goes
 * through OpenMesh's readers (STL ASCII/binary, OBJ, OFF, PLY) into our own importer, so no
 * face is dropped for being non-manifold and OpenMesh's warnings are counted, not printed.
 * Vertices are then welded within a tolerance. All output is written atomically.
 */
#ifndef MESH_H
#define MESH_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" { /* included by the C++ OpenMesh adapter */
#endif

typedef struct {
    int nv;    /* number of vertices */
    int nt;    /* number of triangles */
    double *v; /* (nv, 3) vertex positions */
    int *t;    /* (nt, 3) vertex indices, counter-clockwise seen from outside */
} mesh_t;

typedef struct {
    double mm_per_unit; /* file units → mm: 1 (mm), 10 (cm), 1000 (m), 25.4 (in). 0 means 1 */
    double weld_tol;    /* weld distance in file units; < 0: automatic (1e-6 × bbox diagonal);
                           0: exact duplicates only */
    double scale_to_mm; /* > 0: after the units, scale uniformly (about the origin) so that the
                           longest side of the bounding box is this many mm; 0: as read */
} mesh_read_opts_t;

typedef struct {
    int nv_raw, nt_raw;        /* as read from the file, before welding and cleanup */
    int nv, nt;                /* after welding */
    int n_welded;              /* vertices merged by welding */
    int n_degenerate;          /* zero-area triangles (kept in the mesh; counted) */
    int n_boundary_edges;      /* edges used by exactly one triangle */
    int n_nonmanifold_edges;   /* edges used by three or more triangles ("complex edges") */
    int n_inconsistent_edges;  /* edges whose two triangles traverse it the same way */
    int n_components;          /* edge-connected components */
    int n_reader_warnings;     /* lines OpenMesh wrote to its error/log streams, suppressed */
    double bbmin[3], bbmax[3]; /* bounding box (mm) */
    double area;               /* surface area (mm²) */
    double volume;             /* signed enclosed volume (mm³), meaningful when closed */
    /* Added by the mesh module (filled by mesh_read; 0 from mesh_compute_stats): */
    int n_dropped;             /* faces the reader discarded: STL facets with a repeated corner
                                  (OpenMesh's STL reader skips them), faces with bad indices */
    double weld_tol;           /* weld tolerance actually used (mm) */
} mesh_stats_t;

/* Default options: mm, automatic weld tolerance. */
void mesh_read_opts_default(mesh_read_opts_t *o);

/* Parse "mm", "cm", "m" or "in" into a factor to mm; CNC_EINVAL naming the value otherwise. */
int mesh_units_parse(const char *s, double *mm_per_unit);

/* Read a mesh file into *out (caller frees with mesh_free). The format comes from the
 * extension (.stl .obj .off .ply, any case). Fails with one clear line and CNC_ENOENT,
 * CNC_EFORMAT or CNC_EINVAL on: missing file, directory, empty file, unknown extension,
 * truncated binary STL (or a header claiming more triangles than the file holds), no
 * triangles, NaN/inf coordinates, zero total area. If stats is non-NULL it is filled in. */
int mesh_read(const char *path, const mesh_read_opts_t *opts, mesh_t *out, mesh_stats_t *stats);

/* Write a mesh (coordinates as they are, i.e. mm for our outputs). Format from the extension;
 * STL is binary unless ascii != 0. Atomic: temp file, then rename. */
int mesh_write(const char *path, const mesh_t *m, int ascii);

/* Compute statistics of a mesh already in memory (nv_raw/nt_raw = nv/nt). */
int mesh_compute_stats(const mesh_t *m, mesh_stats_t *s);

/* Merge vertices closer than tol (absolute), remap triangles, drop unused vertices.
 * Returns the number of merged vertices (>= 0) or a negative error. */
int mesh_weld(mesh_t *m, double tol);

/* Bounding box of the vertices. */
void mesh_bbox(const mesh_t *m, double lo[3], double hi[3]);

/* Allocate nv vertices and nt triangles (zeroed). */
int mesh_alloc(mesh_t *m, int nv, int nt);
/* Append b's triangles to a (a grows). */
int mesh_append(mesh_t *a, const mesh_t *b);
void mesh_free(mesh_t *m); /* frees and zeroes; NULL or empty is fine */

/* Is the mesh a solid, i.e. closed (no boundary edges)? 1: closed (why, if non-NULL, is "" or
 * notes non-manifold / inconsistently oriented edges); 0: open or empty, with why saying so in
 * one line ("the mesh is not closed (12 boundary edges, ...)"); < 0: an error. An open mesh has
 * no inside: it voxelises to 0 inside cells, so a plan for it carves nothing (IoU 0).
 * The same edge counts as `cncnet info` (mesh_compute_stats). why may be NULL. */
int mesh_check_solid(const mesh_t *m, char *why, size_t n);

/* A plausible part is 2 mm to 2000 mm across (its largest side). Outside that range, a one-line
 * hint about --units (thread-local storage, valid until the next call on this thread), e.g.
 * "the part is 0.1 mm across: did you mean --units m or --units in?"; NULL inside it. */
#define MESH_UNITS_MIN_MM 2.0
#define MESH_UNITS_MAX_MM 2000.0
const char *mesh_units_hint(const double size_mm[3]);

#ifdef __cplusplus
}
#endif
#endif
