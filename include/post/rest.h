/* rest.h — the in-process stock the post cuts against (docs/posts.md "Rest-aware passes").
 *
 * The post emits each milling operation as step-down passes from the turned stock's top. When
 * earlier operations (in the program's order, after grouping) have already removed the material
 * over an operation's path, those upper passes cut nothing but air. The rest stock is a voxel
 * grid of the material left, in the part frame (normalised units, as the plan), that tells the
 * post the highest point of material an operation can still reach, so that its passes start
 * there, and that is carved by each operation once it is emitted.
 *
 * Conservative by construction (it may say "material" where there is none, never the reverse):
 * a cell counts as removed only when an operation's cut holds the whole cell (the cut shrunk by
 * the cell's half-diagonal), and a height asked for is that of the highest cell centre within
 * the reach grown by the cell's and the height map's half-diagonals, plus the margin. The cuts
 * are those of the machining model (machine.h eq. 4; a drill flat-bottomed at its full-diameter
 * depth, which is less than it cuts). */
#ifndef REST_H
#define REST_H

#include "machine/machine.h"

#include <stdint.h>

typedef struct rest_stock rest_stock_t;

/* A rest stock for a box stock of half-extents half[] (normalised), the full stock, in cells of
 * about `cell` (normalised; at most REST_MAX_CELLS along the longest side). NULL with the error
 * stored when out of memory or the sizes are not positive and finite. */
#define REST_MAX_CELLS 256
rest_stock_t *rest_stock_new(const double half[3], double cell);
void rest_stock_free(rest_stock_t *rs);
/* The grid's margin: half the diagonal of a cell (normalised). */
double rest_stock_margin(const rest_stock_t *rs);

/* Per segment of a polyline xy (n points, n - 1 segments; one "segment" for n == 1) in an
 * output frame w = M p + c of the part frame p (M: a rotation times `unit`, the output units
 * per normalised unit; the tool along -w_z), the highest w_z of material left within `reach`
 * (output units) of the segment laterally, with the grid's margin added; -INFINITY where there
 * is none. hseg has max(n - 1, 1) entries. 0, or CNC_ENOMEM / CNC_EINVAL. */
int rest_stock_heights(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                       const double *xy, int n, double reach, double *hseg);

/* rest_stock_heights, and per segment a mask of the 64 slices of [zlo, zhi] (output z, each
 * (zhi - zlo) / 64 high, the last also holding all above) in which material may lie within
 * reach (bit s: slice s; a superset). A milling operation's passes from the stock's top to its
 * depth need not touch a segment over the bands where the mask has no material, such as the
 * space that a cut from the other side cleared below a floor it left (docs/posts.md "Rest-aware
 * passes"). Every bit set when zhi <= zlo. mseg has max(n - 1, 1) entries. */
int rest_stock_heights_sliced(const rest_stock_t *rs, const double M[9], const double c[3],
                              double unit, const double *xy, int n, double reach, double zlo,
                              double zhi, double *hseg, uint64_t *mseg);
/* The slices of [zlo, zhi] (as rest_stock_heights_sliced's) that the band [z0, z1] meets. */
uint64_t rest_stock_slices(double zlo, double zhi, double z0, double z1);

/* The nearest, laterally, that material left above the output height z may lie to the polyline
 * xy (same frame, units and segments as rest_stock_heights), looking no farther than `reach`:
 * a lower bound (the grid's margin and the height map's bin taken off), 0 at the least;
 * INFINITY when there is no such material within reach. A cutter of radius R on the path
 * engages at most R - dmin of the material above z radially (docs/posts.md "Light cuts").
 * 0, or CNC_ENOMEM / CNC_EINVAL. */
int rest_stock_clearance(const rest_stock_t *rs, const double M[9], const double c[3],
                         double unit, const double *xy, int n, double reach, double z,
                         double *dmin);

/* A conservative bound on the radial engagement of a cutter of radius `reach` on the polyline xy
 * in the material left above z (same frame and units as rest_stock_clearance): the largest,
 * over the segments, of the ring widths reach - d its material leaves on the segment's left
 * and on its right, added (a cutter between two walls meets both at once; a bin that may hold
 * material on either side counts on both); 0 with no such material within reach, 2 reach
 * when the map has too many bins. 0, or CNC_ENOMEM / CNC_EINVAL. */
int rest_stock_engagement(const rest_stock_t *rs, const double M[9], const double c[3],
                          double unit, const double *xy, int n, double reach, double z,
                          double *ae);

/* rest_stock_engagement segment by segment: eseg[s] bounds the radial engagement of the cutter
 * on segment s alone (eseg has max(n - 1, 1) entries). */
int rest_stock_engagement_seg(const rest_stock_t *rs, const double M[9], const double c[3],
                              double unit, const double *xy, int n, double reach, double z,
                              double *eseg);

/* A view of the rest stock over one polyline: the height maps that rest_stock_heights_sliced
 * and rest_stock_engagement_seg build, built once (same arguments as theirs; zlo, zhi NAN for
 * no slices) and asked many times while the stock is not carved: an operation's heights and
 * then its engagement at several levels. Answers equal to the one-off calls'. The view copies
 * xy. sweep_reach (at most reach; NAN: reach) is the cutter's own reach about xy as it will be
 * cut, for the swept paths (below), where `reach` may hold a slack for moves that stray from
 * xy. 0, or CNC_ENOMEM / CNC_EINVAL. */
typedef struct rest_view rest_view_t;
int rest_view_new(const rest_stock_t *rs, const double M[9], const double c[3], double unit,
                  const double *xy, int n, double reach, double sweep_reach, double zlo,
                  double zhi, rest_view_t **out);
void rest_view_free(rest_view_t *v);
/* rest_stock_heights_sliced's answer (mseg may be NULL; every bit set without slices). */
int rest_view_heights(const rest_view_t *v, double *hseg, uint64_t *mseg);
/* rest_stock_engagement_seg's answer at level z. */
int rest_view_engagement(const rest_view_t *v, double z, double *eseg);

/* Remove what the operation cuts (only the cells its cut holds whole). 0, or CNC_ENOMEM. */
int rest_stock_carve(rest_stock_t *rs, const machine_op_t *op);

/* Column maps (docs/posts.md "Rest-aware passes"). The grid's cells are coarse (1/256 of the
 * stock), and a cell counts as removed only when a cut holds it whole, so along every wall a
 * cut leaves a band of cells, up to a cell deep, that may hold material at any height. The next
 * tool that follows the same wall (a smaller one cleaning its corners) finds that band within
 * its reach all the way up, and feeds every pass along the whole wall in air. An output frame's
 * column map keeps, per bin of 1/REST_COLUMN_SPLIT of a cell, an upper bound on the material's
 * top that the cuts made in that frame set exactly: a flat end mill whose tip is at z, swept
 * along a path, leaves nothing above z over every bin whose whole square it covers.
 * rest_stock_heights answers the lower of the map's and the grid's bounds, both of which hold.
 * Up to REST_MAX_FRAMES frames (one per set-up and orientation); beyond, the grid alone.
 *
 * Record such a cut: the polyline xy (n points, output frame w = M p + c as above), a cutter of
 * radius r (output units) whose tip is at w_z = z. 0, or CNC_EINVAL (a bad number; out of
 * memory for a new map only leaves the frame without one). */
#define REST_MAX_FRAMES 16
int rest_stock_carve_columns(rest_stock_t *rs, const double M[9], const double c[3], double unit,
                             const double *xy, int n, double r, double z);
/* Swept paths. The bins cannot see a later cutter that follows the same line with the same
 * radius (the next level of a column the planner cuts level after level, a rest pass along a
 * larger tool's lane): the bins along the sweep's edge are never wholly covered, and the wall
 * beyond them lies within the later cutter's reach, so that it would feed every pass from the
 * stock's top through the air above the earlier floor. A frame's map therefore also keeps the
 * cuts' polylines themselves (up to 4 M bucket entries per frame; the rest are left to the
 * bins): a query segment that lies within r - sweep_reach of one recorded segment of radius r,
 * at both of its ends, has nothing above that cut's tip within sweep_reach of it (the stadium
 * about the recorded segment is convex, and a disc of radius sweep_reach about a point within
 * r - sweep_reach of it lies within r of it). Exact, to the rounding of the distances: record
 * the polyline as it was cut and the cutter's own radius (less any stray of the moves from
 * it), and ask with the reach of the cutter about the polyline as it will be cut.
 * Record a cut as rest_stock_carve_columns does (same arguments and errors). */
int rest_stock_record_sweep(rest_stock_t *rs, const double M[9], const double c[3], double unit,
                            const double *xy, int n, double r, double z);
/* The set-up the cuts recorded and the views made from now on belong to (0 at first): a view
 * trusts only its own set-up's swept paths. After a manual turn the part may not sit exactly
 * where the model puts it, which the bins' margin of half a cell absorbs and the swept paths,
 * exact, would not. */
void rest_stock_set_group(rest_stock_t *rs, int group);
/* The swept paths' skins. Where the cutter's disc about a view's segment leaves a recorded cut's
 * sweep (this frame, this set-up) by a ring at most x wide (a smaller mill along a larger
 * one's wall a little nearer to it, a finishing pass along a roughing one), the material above
 * that cut's tip within its reach lies in that ring: rest_view_engagement's bound there is at
 * most rest_swept_ring_ae(sweep_reach, x), the larger of 2 x (both sides) and the ring's chord
 * across the cutter (what lies ahead of it at the path's ends and corners); 0 for x <= 0.
 * rest_view_swept gives per segment of the view the lowest such tip with x <= emax (zseg,
 * +INFINITY where none) and its x (xseg). 0. */
double rest_swept_ring_ae(double R, double x);
int rest_view_swept(const rest_view_t *v, double emax, double *zseg, double *xseg);
/* The naive twins of the quick kernels, for tests: the height maps built cell by cell, their
 * windows bin by bin; the answers are the same. */
void rest_stock_set_naive(rest_stock_t *rs, int naive);

/* The material cells left (for tests). */
long rest_stock_count(const rest_stock_t *rs);

#endif
