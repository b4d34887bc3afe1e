/* holes.h — cylindrical holes found from a part's own triangles (docs/drilling.md).
 *
 * A tessellated CAD hole is a ring of wall facets whose normals are all perpendicular to one
 * axis, and whose vertices lie on one circle about it. holes_find groups the wall triangles by
 * that shared axis (neighbouring facets meeting along an edge parallel to n1 x n2, the axis),
 * fits a circle to their vertices in the plane across the axis, and keeps the groups that
 *  - are concave: every facet faces the axis (a hole, not a boss or a shaft),
 *  - go all the way round: the facets cover at least min_coverage of the circle (a fillet or a
 *    rounded pocket corner covers a quarter),
 *  - fit: every vertex within fit_tol of the circle.
 * For each it gives the axis (any direction), the centre line, diameter, the wall's extent
 * along the axis, and which ends open into air (probed just past each end, inside the circle):
 * both ends open = a through hole, one = a blind hole entered from its open end, and for a
 * blind hole whether its bottom is flat (material on the axis just past the wall's end) or a
 * drill point. A coaxial, wider hole whose floor this one starts in is its counterbore (parent).
 *
 * Lengths are in the mesh's units. The mesh must be closed and consistently oriented (normals
 * outward), as mesh_read's output of a solid is.
 */
#ifndef HOLES_H
#define HOLES_H

#include "mesh/mesh.h"

typedef struct {
    double axis[3];     /* unit: from the hole out through its entry end, towards the tool */
    double entry[3];    /* the axis point where the wall begins at the entry end */
    double diameter;
    double depth;       /* the wall's length along the axis, from the entry end */
    int through;        /* both ends open into air (entry: the end towards +axis) */
    int flat_bottom;    /* blind, with material on the axis just past the wall's end */
    double sag;         /* the deepest a wall facet lies inside the fitted circle: the chord
                         * error of the tessellation (a cutter of exactly `diameter` cuts the
                         * facets by this much) */
    double fit_error;   /* the largest distance of a wall vertex from the fitted circle */
    double coverage;    /* share of the circle's angle the wall facets span (0..1] */
    int n_tri;          /* wall triangles */
    int parent;         /* the counterbore: index of the coaxial wider hole whose floor this
                         * one's entry end lies in; -1 when none */
} hole_t;

typedef struct {
    double min_coverage;  /* 0.9 */
    double axis_tol_deg;  /* wall facets' normals within this of perpendicular to the axis (2) */
    double fit_tol_rel;   /* vertex-to-circle tolerance, a share of the radius (0.01) ... */
    double fit_tol_abs;   /* ... or this length, whichever is larger (1e-3) */
    double min_diameter;  /* smaller holes are ignored (0: none) */
    double max_diameter;  /* larger ones are ignored (0: none) */
    double snap_deg;      /* an axis within this of a coordinate axis becomes exactly it (0.05):
                           * float noise of the file, not a designed angle */
} holes_opts_t;

void holes_opts_default(holes_opts_t *o);

/* The holes of mesh m (o NULL: the defaults). *out (owned by the caller, free()) receives *n
 * holes, sorted by diameter, largest first, then by position. 0 on success (also when there are
 * none: *out NULL, *n 0); CNC_EINVAL for an empty mesh or bad options, CNC_ENOMEM. */
int holes_find(const mesh_t *m, const holes_opts_t *o, hole_t **out, int *n);

/* 1 if point p is inside the closed mesh m (the majority of three ray parities), else 0. */
int holes_point_inside(const mesh_t *m, const double p[3]);

#endif
