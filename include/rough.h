/* rough.h — a classical 3+2 roughing plan, the training stage's warm start (docs/training.md,
 * "Warm start").
 *
 * Learning a part's operations from scratch with the paper's losses is slow: with σ = tanh(w·x)
 * and w = 1000 an operation only feels the voxels within ~0.02 of its tool, so a pass that misses
 * the material learns nothing and the plan grows from the edges of the cuts inward, a voxel at a
 * time. `cncnet plan` therefore starts from a plan made the way a CAM programmer roughs a
 * prismatic part, and the network learns corrections to it (rough ops + head outputs; model.h):
 *
 *   for each of the six axis directions (top first, then the four sides, then the bottom):
 *     floors of the part seen along the tool axis: the highest crossing of its surface at each
 *     column centre (exact for flat faces)
 *     for each floor level z (floors clustered within half a cell; the 16 largest), from the top
 *     down, and each mill, largest first (then at most two smaller ones, rest machining):
 *       A = tool-centre cells whose tool disk (radius r plus 1.5 cells of margin) sees no floor
 *           above z: the tool can go down to z there without cutting the part
 *       U = cells of A within r of material that is still there above z
 *       zig-zag lanes over U (1.5 r apart, plus the first and last row of every run), chained
 *       boustrophedon while the link between two lanes stays inside A; each chain is one
 *       milling operation at depth z (more if it has more than n_path vertices)
 *   passes that would remove less than a quarter of min_volume are dropped; the plan is capped
 *   at max_ops operations, keeping those that remove the most material.
 *
 * Everything is on a grid of `cells` cells along the stock's longest side (near-cubic cells over
 * the stock), in the model's frame (normalised units, machine.h). The cut never enters the part
 * (tests check it on a grid 2.3 times finer); it may leave up to about two cells of material on
 * walls and none on flat floors, which the training then refines. */
#ifndef ROUGH_H
#define ROUGH_H

#include "machine.h"
#include "mesh.h"

typedef struct {
    int cells;          /* grid cells along the stock's longest side (256) */
    int max_ops;        /* cap on the operations (30) */
    int rotations;      /* 0: only the top direction (no workpiece rotation) */
    double min_volume;  /* skip a pass removing less than this fraction of the stock (2e-4) */
} rough_opts_t;

void rough_opts_default(rough_opts_t *o);

/* Plan milling operations for the part (normalised, centred in the stock of half-extents `half`)
 * with the given mills (normalised radii). Each operation's path has exactly n_path points
 * (vertices kept, long segments subdivided). On success *ops (each path owned: free with
 * rough_ops_free), *slots (the mill index of each operation) and *n are set; n may be 0. */
int rough_plan(const mesh_t *part_unit, const double half[3], const double *mill_radii,
               int n_mills, const rough_opts_t *o, int n_path, machine_op_t **ops, int **slots,
               int *n);
void rough_ops_free(machine_op_t *ops, int n);

#endif
