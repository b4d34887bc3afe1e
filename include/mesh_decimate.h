/* mesh_decimate.h — error-bounded mesh simplification (OpenMesh's decimater, thin adapter).
 *
 * Marching tetrahedra (surface.h) gives millions of small triangles even where the part is
 * flat. mesh_decimate collapses edges greedily (Garland–Heckbert quadric order) as long as
 *   - every collapse keeps the mesh a closed 2-manifold (OpenMesh's link-condition test),
 *   - no face normal turns by more than 60 degrees (ModNormalFlippingT: no fold-overs),
 *   - the kept vertex stays within max_error of the plane of EVERY original face that has been
 *     merged into it (an unweighted plane quadric: Q(p) = sum d_i^2 >= max d_i^2, so binding
 *     Q <= max_error^2 binds each d_i; OpenMesh's ModQuadricT weights planes by face area,
 *     which makes its bound depend on triangle size, so we use our own module).
 * The plane bound is the usual quadric heuristic, not a strict Hausdorff bound; the tests check
 * the real distances on a box with a hole. Speed: OpenMesh's decimater is slow here — about
 * 5-9 s for 90 k triangles and ~40 s for 360 k on one core (a 2-core box shared with other jobs),
 * superlinear; the 1.4 M-triangle demo plate at 256 cells did not finish in 2 minutes.
 * Collapses are halfedge collapses: the surviving vertices are original vertices, unmoved.
 * Serial and deterministic (same input, same output).
 */
#ifndef MESH_DECIMATE_H
#define MESH_DECIMATE_H

#include "mesh.h"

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

#ifdef __cplusplus
}
#endif
#endif
