/* mesh_decimate.h — error-bounded mesh simplification on OpenMesh's TriMesh.
 *
 * Marching tetrahedra (surface.h) gives millions of small triangles even where the part is
 * flat (a 256-cell result of a 100 mm part: 1.4-1.7 M triangles, 72-84 MB of STL). mesh_decimate
 * collapses halfedges, lowest plane error first, as long as
 *   - every collapse keeps the mesh a closed 2-manifold (the link condition of OpenMesh's
 *     is_collapse_ok, and no tetrahedron folded),
 *   - no face normal turns by more than 60 degrees (as ModNormalFlippingT: no fold-overs) and
 *     no face becomes (nearly) zero-area,
 *   - no vertex gets more than 24 neighbours,
 *   - the kept vertex stays within max_error of the plane of EVERY original face that has been
 *     merged into it (an unweighted plane quadric: Q(p) = sum d_i^2 >= max d_i^2, so binding
 *     Q <= max_error^2 binds each d_i).
 * The plane bound is the usual quadric heuristic, not a strict Hausdorff bound; the tests check
 * the real two-sided distances (a box with a hole; a carved plan). Measured on the bracket's
 * and the demo plate's 256-cell results at 0.01 mm: both ways at most 0.0096 mm, sampled.
 * Collapses are halfedge collapses: the surviving vertices are original vertices, unmoved.
 * Speed: 1-3 s of CPU for the 1.4-1.7 M triangles of a 256-cell result (passes over the
 * vertices, not OpenMesh's DecimaterT heap, which took 88 s for 235 k triangles and did not
 * finish 1.4 M in minutes; mesh_decimate.cpp says why).
 * Serial and deterministic (same input, same output).
 */
#ifndef MESH_DECIMATE_H
#define MESH_DECIMATE_H

#include "mesh/mesh.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Simplify *m in place to within max_error (mm, > 0) of the original surface, never below
 * min_faces triangles (>= 4; a smaller value is taken as 4). *m must be a closed, consistently
 * oriented 2-manifold (as surface_extract produces); an edge or vertex OpenMesh's TriMesh cannot
 * represent gives CNC_EINVAL naming the triangle, and *m is left untouched. max_error <= 0 or
 * not finite: CNC_EINVAL. CNC_ENOMEM when out of memory. On success *n_removed (may be NULL)
 * is the number of triangles removed and the vertex array is compacted (unused vertices are
 * dropped; the order of the survivors is kept). */
int mesh_decimate(mesh_t *m, double max_error, int min_faces, int *n_removed);

/* Result meshes (cncnet plan's NAME.result.stl, cncnet carve) are simplified by default to
 * MESH_DECIMATE_DEFAULT_MM, or to MESH_DECIMATE_DEFAULT_CELLS of a lattice step where that is
 * smaller (a lattice step under 0.2 mm: a stock under 51 mm at 256 cells). The carved
 * surface itself is only within a fraction of a step of the true carved solid, so 1/20 of a
 * step changes IoU by ~1e-6 and stays invisible at any resolution. */
#define MESH_DECIMATE_DEFAULT_MM 0.01
#define MESH_DECIMATE_DEFAULT_CELLS 0.05

/* The default tolerance (mm) for a lattice step of cell_mm mm: min(0.01, 0.05 x cell_mm);
 * 0.01 when cell_mm is not a positive number. */
double mesh_decimate_default_tol(double cell_mm);

/* Simplify a result mesh: tol_mm > 0 to that tolerance, < 0 to the default for a lattice step
 * of cell_mm (mesh_decimate_default_tol), 0 not at all. *used (may be NULL) is the tolerance
 * applied, 0 when the mesh was left whole. Returns 0, or 1 when the mesh could not be
 * simplified (not a closed 2-manifold, out of memory): *m is then left whole and
 * cnc_last_error() says why, for a note; the full mesh is still a correct result. */
int mesh_simplify_result(mesh_t *m, double tol_mm, double cell_mm, double *used);

#ifdef __cplusplus
}
#endif
#endif
