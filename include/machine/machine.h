/* machine.h — the CNC machining model of CNC-Net §3.1 (eqs. 1–6 and 9), as exact implicit
 * functions that can be evaluated at any point: the 256³ evaluation, the simulator, and the
 * carving state that the training stage differentiates.
 *
 * Frames and sign conventions (docs/machining-model.md):
 *  - Part frame: normalised units (norm.h), origin at the part's bounding-box centre.
 *  - An operation first rotates the WORKPIECE by Rot(θx, θy) = Ry(θy) · Rx(θx): counter-clockwise
 *    (right-hand rule) by θx about the machine X axis, then by θy about the machine Y axis, both
 *    about the part centre. A part point p sits at q = R p in the machine frame during the cut.
 *    The tool points down machine −Z and cuts from above. After the cut the inverse rotation Rᵀ
 *    restores the orientation (eq. 9), so in the part frame the tool axis is Rᵀ e_z.
 *  - Field values: negative is material, positive is air (the paper's S_s).
 *
 *   stock  (eq. 1):  S_0(p) = max(|p_x| − l, |p_y| − w, |p_z| − h), l, w, h HALF-extents (the
 *                    paper's max(|x/l|, |y/w|, |z/h|) − 1 scaled per axis: same zero set, but in
 *                    length units so it is 1-Lipschitz like the depth term)
 *   tool   (eq. 2):  T(c, r)(q) = max(d² − r², c_z − q_z), d the xy distance from q to c
 *   mill   (eq. 4):  O(q) = max(min_k dseg_k(q)² − r², c_z − q_z), dseg_k the xy distance to the
 *                    path SEGMENT [c_k, c_k+1]: the continuous sweep of the cutter, not a union of
 *                    cylinders at the path points (equal to eq. 4's min over all t in [0,1] for a
 *                    piecewise-linear path)
 *   drill  (eq. 5):  O(q) = T(c, r)(q), a path of one point
 *   carve  (eq. 9):  S_s(p) = max(S_{s−1}(p), −O_s(R_s p))
 * The tool solid runs from its tip upward without end, so a cut never undercuts.
 */
#ifndef MACHINE_H
#define MACHINE_H

#include <stddef.h>
#include "voxel/voxel.h"

typedef enum { MACHINE_OP_MILL = 0, MACHINE_OP_DRILL = 1 } machine_op_type_t;

typedef struct {
    machine_op_type_t type;
    double theta[2]; /* θx, θy in radians (eq. 6) */
    double R[9];     /* Rot(θx, θy), row-major: q = R p (machine_rotation) */
    double radius;   /* tool radius r (normalised) */
    double depth;    /* c_z, the tool-tip height in the machine frame (normalised) */
    int n_path;      /* path points; 1 for a drill */
    double *path;    /* (n_path, 2): c_x, c_y in the machine frame (normalised) */
    int tool;        /* the library tool number (tools.h, 1..99999) the planner chose for this
                      * operation, or 0: none (the post matches a tool by radius). The carver
                      * ignores it. */
    int phase;       /* the planning stage that made it: MACHINE_PHASE_*. The stages after
                      * training judge their passes on the stock the earlier phases leave, so
                      * the post keeps the phases in order within each set-up. */
    double ae_max;   /* the largest radial engagement the planner proved for this operation
                      * (normalised; 0: none proved): a finishing contour meets the band of
                      * material its stage checked, and beyond it only at the cutter's edge
                      * (docs/finishing.md items 4 and 5), which the
                      * post's light cuts may trust over its own coarser rest stock. The
                      * carver ignores it. */
} machine_op_t;
#define MACHINE_PHASE_MAIN 0   /* the warm start and the trained operations */
#define MACHINE_PHASE_HOLES 1  /* holes drilled or milled on their own axes (rough_holes.c) */
#define MACHINE_PHASE_FINISH 2 /* wall-finishing contours (finish.c) */
#define MACHINE_PHASE_MAX 2

/* A drill's point: the machining model's drill has a 118° point (the library's default,
 * docs/tools.md), so below its full-diameter depth c_z its cone reaches r / tan 59° deeper on
 * the axis. The plan's drill depth is the full diameter's; the exact evaluator, the carver and
 * the gouge check cut the cone too (as the simulator cuts the drill's own point); the training
 * stage's banded evaluation (machine_op_eval_band) keeps the flat-bottomed hole of eq. 5. */
#define MACHINE_DRILL_TIP_RATIO 0.60086061902756041 /* 1 / tan(59°) */

/* Where an operation's value came from, for the training stage's subgradients. */
typedef struct {
    int term;    /* 0: lateral term (d² − r²) is the max; 1: depth term (c_z − q_z) */
    int seg;     /* closest segment k (its end points are path[k], path[k+1]); 0 for a point */
    double u;    /* closest point = (1−u) c_k + u c_k+1 */
    double q[3]; /* the point in the machine frame */
} machine_hit_t;

/* R = Ry(ty) · Rx(tx), row-major. */
void machine_rotation(double tx, double ty, double R[9]);
/* Fill op->R from op->theta. */
void machine_op_update_rotation(machine_op_t *op);

/* Eq. 1 with half-extents `half`. */
double machine_stock_eval(const double half[3], const double p[3]);
/* O_s at a part-frame point p (the rotation is applied inside). hit may be NULL. */
double machine_op_eval(const machine_op_t *op, const double p[3], machine_hit_t *hit);
/* The squared xy distance from (x, y) to the op's path (its segments; a point for a drill), in
 * the machine frame: the lateral term of eq. 4 before − r². */
double machine_path_dist2(const machine_op_t *op, double x, double y);
/* S_n(p) after all n ops, exactly, with no index or clamping: the naive reference. */
double machine_eval_point(const double half[3], const machine_op_t *ops, int n_ops,
                          const double p[3]);

/* The box of the op's path points in the machine xy plane, grown by margin on every side:
 * x in [lo[0], hi[0]], y in [lo[1], hi[1]] (what a tool of radius margin can touch, laterally). A
 * non-finite path point gives a non-finite bound; no path, an empty box (lo = +inf, hi = -inf). */
void machine_op_path_box(const machine_op_t *op, double margin, double lo[2], double hi[2]);
/* 1 if op cuts into the solid bounded by the nt triangles tri ((nt, 9): three part-frame vertices
 * each) by more than tol, exactly against the triangles: some triangle, clipped above the tool's
 * tip (c_z + tol), comes within r − tol of the path's segments (eq. 4's sweep, the tool running
 * from its tip upward without end). Else 0, also for an op with no path, no radius or a depth
 * that is not finite, or no triangles. */
int machine_op_gouges(const machine_op_t *op, const double *tri, int nt, double tol);

/* An operation's reach for banded evaluation: a bucket index of its path segments, so that
 * O_s can be found quickly wherever O_s < tau, which is all that a clamped field or a loss of
 * tanh(w·O) needs (beyond tau = ~20/w, tanh is ±1 and its derivative 0). */
typedef struct machine_reach machine_reach_t;
/* Any input is safe (the trainer passes raw network outputs): an operation with a NaN or
 * infinite parameter, or no path, cuts nothing; huge finite values never overflow an index. */
machine_reach_t *machine_reach_new(const machine_op_t *op, double tau); /* NULL: out of memory */
void machine_reach_free(machine_reach_t *rx);
/* If O_s(p) < tau: store it (and the hit) and return 1. Otherwise return 0: O_s(p) >= tau.
 * A drill is flat-bottomed here (the training's carving, eq. 5); machine_carve_grid adds its
 * point. */
int machine_op_eval_band(const machine_op_t *op, const machine_reach_t *rx, const double p[3],
                         double *value, machine_hit_t *hit);
/* Eq. 4's lateral term for the column through p along the tool, which does not change along
 * it (machine_op_eval_band's value is the larger of it and the depth term, op->depth less the
 * tool-axis height): 1 and *lat, or 0 where the column lies beyond the reach (O >= tau all
 * along). machine_op_grid_axis: the part-frame grid axis the tool lies along when op->R is a
 * signed permutation (a quarter-turn set-up), else -1. For column-wise carving. */
int machine_op_lateral(const machine_op_t *op, const machine_reach_t *rx, const double p[3],
                       double *lat);
int machine_op_grid_axis(const machine_op_t *op);
/* The part-frame box of the points where O_s can be < tau, clipped to [lo, hi]. */
void machine_reach_bounds(const machine_op_t *op, const machine_reach_t *rx, const double lo[3],
                          const double hi[3], double blo[3], double bhi[3]);

/* The carved field at the cell centres of grid g, clamped to [−tau, tau] (tau = INFINITY for
 * exact values). Clamping is exact where |S| < tau, since clamp(max(a, b)) = max(clamp a,
 * clamp b); it lets each operation touch only the points within reach of its path, which makes
 * 256³ carving fast. field has grid_count(g) floats, x slowest. */
int machine_carve_grid(const double half[3], const machine_op_t *ops, int n_ops, const grid_t *g,
                       double tau, float *field);

#endif
