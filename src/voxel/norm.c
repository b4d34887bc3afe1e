/* norm.c — the paper's normalisation: bounding-box centre to the origin, unit bbox diagonal. */
#include "voxel/norm.h"
#include "util/cnc_error.h"

#include <math.h>

int norm_from_mesh(const mesh_t *m, norm_t *n)
{
    double lo[3], hi[3];
    CNC_CHECK(m && m->nv > 0, CNC_EFORMAT, "mesh has no vertices");
    mesh_bbox(m, lo, hi);
    double d2 = 0;
    for (int a = 0; a < 3; a++)
        d2 += (hi[a] - lo[a]) * (hi[a] - lo[a]);
    CNC_CHECK(d2 > 0 && isfinite(d2), CNC_EFORMAT, "mesh bounding box has zero size");
    n->scale = 1.0 / sqrt(d2);
    for (int a = 0; a < 3; a++) {
        n->center[a] = 0.5 * (lo[a] + hi[a]);
        n->half[a] = 0.5 * (hi[a] - lo[a]) * n->scale;
    }
    return 0;
}

void norm_to_unit(const norm_t *n, const double p[3], double out[3])
{
    for (int a = 0; a < 3; a++)
        out[a] = (p[a] - n->center[a]) * n->scale;
}

void norm_to_mm(const norm_t *n, const double p[3], double out[3])
{
    for (int a = 0; a < 3; a++)
        out[a] = p[a] / n->scale + n->center[a];
}

void norm_mesh_to_unit(const norm_t *n, mesh_t *m)
{
    for (int i = 0; i < m->nv; i++)
        norm_to_unit(n, m->v + 3 * i, m->v + 3 * i);
}

void norm_mesh_to_mm(const norm_t *n, mesh_t *m)
{
    for (int i = 0; i < m->nv; i++)
        norm_to_mm(n, m->v + 3 * i, m->v + 3 * i);
}
