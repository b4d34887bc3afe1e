/* norm.h — the normalisation of a part, as the paper's data (CNC-Net §4.1, CAPRI-Net):
 * centre on the bounding-box centre, scale to unit bounding-box diagonal.
 *
 *     p_norm = (p_mm - center) * scale,   scale = 1 / |bbmax - bbmin|
 *
 * The transform is kept in every plan, so each figure can be given back in mm.
 */
#ifndef NORM_H
#define NORM_H

#include "mesh/mesh.h"

typedef struct {
    double center[3]; /* bounding-box centre of the part (mm) */
    double scale;     /* normalised units per mm (1 / bbox diagonal in mm) */
    double half[3];   /* half-extents of the bounding box in normalised units (eq. 1's l, w, h) */
} norm_t;

/* Fit the transform to a mesh's bounding box; CNC_EFORMAT if the box has zero diagonal. */
int norm_from_mesh(const mesh_t *m, norm_t *n);
void norm_to_unit(const norm_t *n, const double p_mm[3], double out[3]);
void norm_to_mm(const norm_t *n, const double p[3], double out_mm[3]);
/* Transform every vertex of a mesh in place. */
void norm_mesh_to_unit(const norm_t *n, mesh_t *m);
void norm_mesh_to_mm(const norm_t *n, mesh_t *m);

#endif
