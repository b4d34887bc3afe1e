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

#include "mesh.h"

int surface_extract(const float *field, const int n[3], const double origin[3],
                    const double step[3], float iso, mesh_t *out);

#endif
