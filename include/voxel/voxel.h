/* voxel.h — regular grids and the inside/outside test of a mesh at cell centres.
 *
 * A grid spans the box [lo, hi] with n[0] x n[1] x n[2] cells. Samples sit at cell centres,
 *     p(i,j,k) = lo + (idx + 0.5) * (hi - lo) / n,
 * so the grid is symmetric about the box centre and covers both min and max faces equally
 * (unlike the reference code's grid, which starts on the min faces). The flat index is
 * (i * n[1] + j) * n[2] + k: x slowest, z fastest (the reference's i·4096 + j·64 + k).
 *
 * Inside test: ray parity along the grid's own columns in x, y and z; each cell centre takes the
 * majority of the three votes. Deterministic (fixed directions, no random frame) and tolerant of
 * small holes: a leak spoils one direction's parity along a few columns, not the vote.
 */
#ifndef VOXEL_H
#define VOXEL_H

#include <stddef.h>
#include <stdint.h>
#include "mesh/mesh.h"

#define VOXEL_MAX_N 1024

typedef struct {
    int n[3];
    double lo[3], hi[3];
} grid_t;

/* A grid of n[0..2] cells over [lo, hi]; CNC_EINVAL if a size is < 1 or > VOXEL_MAX_N or the box
 * is empty. */
int grid_init(grid_t *g, const double lo[3], const double hi[3], const int n[3]);
/* An N³ grid over [lo, hi]. */
int grid_init_cube(grid_t *g, const double lo[3], const double hi[3], int n);
size_t grid_count(const grid_t *g);
void grid_point(const grid_t *g, int i, int j, int k, double p[3]);
/* All cell centres, (count, 3), x slowest. */
int grid_points(const grid_t *g, double *pts);

/* inside[idx] = 1 if the cell centre is inside the mesh, else 0. The mesh is in the grid's frame. */
int voxel_inside(const mesh_t *m, const grid_t *g, uint8_t *inside);
/* Paper eq. 7 labels: -1 inside the part, +1 outside. */
int voxel_labels(const mesh_t *m, const grid_t *g, float *labels);
/* Single-direction parity along z only (for tests against the vote). */
int voxel_inside_z(const mesh_t *m, const grid_t *g, uint8_t *inside);

#endif
