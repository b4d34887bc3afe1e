/* gen_internal.h — shared between the files of the gen module only (not a public header). */
#ifndef GEN_INTERNAL_H
#define GEN_INTERNAL_H

/* Triangulate a planar polygon with holes given in 2D.
 *
 * The polygon's loops are concatenated in xy (n points, x y pairs): loop k spans the points
 * [start[k], start[k+1]); loop 0 is the outer boundary, the others are holes strictly inside it
 * and disjoint from each other. Orientation of the input loops does not matter. key[i] names
 * the mesh vertex behind point i (points with equal keys are the same vertex).
 *
 * Every input point is used and no point is added, so an edge of a loop appears in exactly one
 * output triangle: a face triangulated here meets its neighbours without T-junctions.
 * Output: tri (room for n + 2 * (n_loops - 1) - 2 triangles, 3 ints each) receives point
 * positions (indices into xy), counter-clockwise in the xy frame. Returns the number of
 * triangles, or CNC_EINTERNAL if the input was not a valid polygon with holes. */
int gen_tri_polygon(const double *xy, const int *key, const int *start, int n_loops, int *tri);

#endif
