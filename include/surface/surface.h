/* surface.h — iso-surface extraction from a sampled continuous field.
 *
 * The field is sampled at lattice nodes  p(i,j,k) = origin + (i,j,k) * step, stored x slowest
 * ((i * n[1] + j) * n[2] + k). Material is where field < iso. The surface is extracted on the
 * continuous field (linear interpolation along lattice edges), not on a ±1 occupancy, so flat
 * faces come out flat instead of as stairs. Each cube is split into six tetrahedra around its
 * main diagonal (marching tetrahedra), which needs no case table and gives a watertight,
 * consistently oriented mesh; vertices on shared edges are shared. Triangles face outward (from
 * field < iso towards field > iso). Nodes on the lattice border are treated as outside, so the
 * result is closed even when material reaches the border.
 */
#ifndef SURFACE_H
#define SURFACE_H

#include "mesh/mesh.h"

/* Extract the iso-surface field == iso into *out (caller frees with mesh_free), in the lattice's
 * coordinates. n[a] >= 2, step[a] > 0. A border node with a material value v < iso is taken as
 * iso + |v - iso| (outside), so the closing cap passes between the border layer and the next
 * one; a value within 1e-7 × (largest |field - iso|) of iso is moved to just outside, so no
 * triangle collapses onto a node. CNC_EINVAL on a NaN or infinite field value (naming the
 * node) or a bad size/step; CNC_ENOMEM if the mesh would not fit. Serial and deterministic:
 * 257³ takes about 0.2 s for a typical part surface (~1 M triangles). */
int surface_extract(const float *field, const int n[3], const double origin[3],
                    const double step[3], float iso, mesh_t *out);

#endif
