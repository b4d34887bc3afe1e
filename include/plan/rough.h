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
 *           above z, and where the whole assembly fits (below): the tool can go down to z
 *           there without cutting the part or meeting material, fixture or table
 *       U = cells of A within r of material that is still there above z
 *       zig-zag lanes over U (1.5 r apart; each U centre served by the nearest lane within
 *       0.75 r safe in its column, each cell of material within r of U within r of a lane,
 *       lanes reaching out or added where not: docs/training.md "Warm start"), chained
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

#include "workcell/workcell.h"
#include "feature/holes.h"
#include "machine/machine.h"
#include "mesh/mesh.h"
#include "plan/plan.h"

/* The machine (docs/training.md, "Warm start: what the machine can reach"). With tools == NULL
 * and no fixture the planner models bare cylinders of unlimited length around a floating part
 * (the old model).
 *
 * A tool assembly seen by the planner, normalised units: the cutting radius, then the segments
 * above the flutes (neck, shank, holder stack: from height z0 above the tip, radius r = the
 * segment's largest). The tool may go to level L at a centre only if
 *   - the flutes' disk (radius + 1.5 cells) sees no part floor above L (exact: a Euclidean
 *     distance transform of the "floor above L" set per level, so the cost does not depend on
 *     the radius in cells);
 *   - every segment's disk (r + 1.5 cells) sees no part floor above L + z0, and (r, exactly)
 *     no in-process material above L + z0 that this pass cannot clear (material farther than
 *     the cutting radius from every centre the tool may use at L: a fixed point, since
 *     dropping centres leaves more material; not converged in ROUGH_REACH_ITERS rounds: the
 *     tool is not used at L). With a neck or shank no wider than the cutter this never binds,
 *     otherwise it bounds the depth below the material to the flute length or the reach
 *     (the reach levels, taken after the floors, let it clear that depth over a floor it
 *     cannot reach: rough.c add_reach_levels);
 *   - no segment (flutes included) enters a keep-out box of its set-up (vise jaws, body,
 *     table), and in the set-up frame nothing of the cutter is below floor_z (the jaws' top);
 *     the bottom direction is set-up 2 (the part flipped 180 degrees about X).
 * Mills whose radius exceeds the stock's longest side are skipped (ROUGH_MAX_TOOL_RATIO). */
#define ROUGH_MAX_SEGS 8
#define ROUGH_REACH_ITERS 6
#define ROUGH_MAX_TOOL_RATIO 1.0 /* skip a mill of radius > this x the stock's longest side */
#define ROUGH_MAX_BOXES 8
/* Clearance kept between the non-cutting assembly (neck, shank, holder) and the stock, mm: the
 * segments wider than the cutter are seen 1 mm wider and 1 mm lower than they are, so that column sampling and the
 * post's rounding can never turn a holder placed exactly at the stock's top into a rub. */
#define ROUGH_ASSEMBLY_CLEAR_MM 1.0

typedef struct {
    double radius;                  /* cutting radius (== the mill's entry in mill_radii) */
    int n_seg;                      /* segments above the flutes */
    double seg_z0[ROUGH_MAX_SEGS];  /* height of the segment's bottom above the tip */
    double seg_z1[ROUGH_MAX_SEGS];  /* its top */
    double seg_r[ROUGH_MAX_SEGS];   /* its largest radius */
    double flute_len;
    double reach;                   /* height up to which the tool is no wider than its cutter
                                       (tools_reach_within(radius)): ties on the radius are
                                       broken by it, and a longer tool may rest-machine where a
                                       shorter one of the same radius could not reach */
    double mrr;                     /* slotting removal rate from the library, mm^3/min: diameter
                                       x max_doc x feed (0: not known); the reach levels are cut
                                       only by tools of at least ROUGH_REACH_MIN_MRR */
} rough_tool_t;
/* The slowest tool that may cut at a reach level (rough.c add_reach_levels), mm^3/min: a 3 mm
 * mill at 0.5 mm a pass and 400 mm/min removes 600; on the bracket sample such tools took the
 * rest of a deep pocket that nothing else reached in 16 more minutes, for IoU +0.009. */
#define ROUGH_REACH_MIN_MRR 2000.0

typedef struct {
    int use;                        /* 0: no fixture (floating part) */
    double floor_z[2];              /* set-up 1 and 2: lowest z of the cutter, set-up frame */
    double Rs[2][9];                /* part frame -> set-up frame (machfile_setup_rotation) */
    int n_box[2];
    double box_lo[2][ROUGH_MAX_BOXES][3], box_hi[2][ROUGH_MAX_BOXES][3]; /* set-up frame */
} rough_fixture_t;

/* What the planner could not do, for the report (NULL: not wanted). */
typedef struct {
    long left_cells;        /* stock cells left because no tool assembly could reach them */
    double left_volume;     /* their volume (normalised units cubed) */
    double left_lo[3], left_hi[3]; /* their bounding box (part frame, normalised) */
    int left_dirs;          /* bit k: direction k (rough_dir_name) blocked some of them */
    double left_depth;      /* deepest blocked floor level below its direction's stock top
                               (the reach levels may since have cleared some of it) */
    int timed_out;          /* the deadline stopped the planner (what was done is kept) */
    int dirs_done, dirs_total;     /* directions finished, and planned (6, or 1) */
    int levels_done, levels_total; /* levels (floors and reach levels) finished, and found in
                                      the directions started (the others are not counted) */
    int skipped_tools;      /* mills left out for being larger than the part */
    int dropped_unsafe;     /* passes left out because, without passes the cap left out, their
                               assembly would meet the material those passes would have taken */
    int candidates;         /* passes planned before the cap (max_ops) chose among them */
} rough_report_t;

/* The passes the cap left out (rough_opts_t.tail), as a sequence safe after the kept ones: in
 * planning order, each replayed after all the kept passes and the tail before it (an earlier
 * pass only ever removes material, so each holder meets at most what it met when planned),
 * one that would meet material left out, and one that would mostly sweep air left out too
 * (ROUGH_TAIL_MIN_FILL); the pieces of one chain (n_path vertices each) joined
 * again into one operation, straight runs' padding removed. ops[i].n_path varies (1..
 * PLAN_MAX_PATH); free with rough_ops_free(ops, n) and free(slots). */
typedef struct {
    machine_op_t *ops;
    int *slots;         /* the mill index of each */
    int n;
    int dropped;        /* left out: unsafe after the kept passes and the tail before them */
    int thin;           /* left out: less than ROUGH_TAIL_MIN_FILL of what it sweeps is material
                           (or under the planner's smallest piece) once the others have run */
    int cut;            /* the deadline stopped the tail's replay: the passes after are left out */
} rough_tail_t;
#define ROUGH_TAIL_MIN_FILL 0.1

typedef struct {
    int cells;          /* grid cells along the stock's longest side (256) */
    int max_ops;        /* cap on the operations (30) */
    int rotations;      /* 0: only the top direction (no workpiece rotation) */
    double min_volume;  /* skip a pass removing less than this fraction of the stock (2e-4) */
    int walks;          /* 1 (default): walk each zig-zag chain's sides along its lanes' ends
                           (docs/training.md "Warm start"); 0: the chains alone (for tests) */
    int edge_lanes;     /* 1 (default): a lane on a pass's first or last row that cuts nothing
                           the other lanes do not is left out (docs/training.md "Warm start");
                           0: kept (for tests) */
    const rough_tool_t *tools;   /* n_mills assemblies, as mill_radii (NULL: bare cylinders) */
    const rough_fixture_t *fixture; /* NULL: floating part */
    double deadline;    /* cnc_now() time after which no pass, level or direction is begun
                           (0: none); checked before every mill at every level */
    rough_report_t *report;      /* filled when not NULL */
    rough_tail_t *tail; /* when not NULL: filled with the passes the cap left out */
    double tail_deadline; /* cnc_now() time after which the tail's replay stops (0: none); later
                             than deadline, so that passes planned in time are not lost */
    int value_only;     /* fault injection for the tests of the program's gate (job.h): keep
                           the max_ops that removed the most without replaying them as a
                           sequence, as before select_safe (0: always, outside tests) */
} rough_opts_t;

void rough_opts_default(rough_opts_t *o);
/* A library tool's assembly (workcell.h) as the planner sees it, normalised by scale (per mm),
 * the segments above the flutes that are wider than the cutter grown by
 * ROUGH_ASSEMBLY_CLEAR_MM; with a machine file (may be NULL), its spindle nose above the gauge
 * line as one more segment, grown the same way. */
void rough_tool_from(const tool_t *t, const machfile_t *m, double scale, rough_tool_t *o);
/* A machine's workholding (machfile.h) for both set-ups: the floor (machfile_floor_z), the
 * keep-out solids (a cylinder as its bounding box) and the set-up rotations, for a stock of
 * normalised half-extents `half` and scale (normalised units per mm). */
void rough_fixture_from(const machfile_t *mach, const double half[3], double scale,
                        rough_fixture_t *fx);
/* "top", "-x side", ...: the six directions in planning order (k = 0..5). */
const char *rough_dir_name(int k);

/* Plan milling operations for the part (normalised, centred in the stock of half-extents `half`)
 * with the given mills (normalised radii). Each operation's path has exactly n_path points
 * (vertices kept, long segments subdivided). On success *ops (each path owned: free with
 * rough_ops_free), *slots (the mill index of each operation) and *n are set; n may be 0. */
int rough_plan(const mesh_t *part_unit, const double half[3], const double *mill_radii,
               int n_mills, const rough_opts_t *o, int n_path, machine_op_t **ops, int **slots,
               int *n);
/* For planners that place a tool off the roughing grid (the finishing passes, plan/finish.h):
 * 1 if tool t's assembly, its tip at level z and its centre at (x, y) in the machine frame of
 * direction (tx, ty) in set-up `setup` (0: the first, 1: the part flipped), keeps out of the
 * fixture's keep-out boxes and its cutter above the set-up's floor, each seen mg wider, as
 * rough_plan decides it; 1 also with no fixture (fx NULL or unused). */
int rough_assembly_clear(const rough_fixture_t *fx, double tx, double ty, int setup,
                         const rough_tool_t *t, double z, double x, double y, double mg);
/* The lowest tool-tip level the set-up allows in direction (tx, ty), machine frame; -INFINITY
 * where the floor does not bound the tip (a side direction, or no fixture). */
double rough_tip_floor(const rough_fixture_t *fx, double tx, double ty, int setup);
/* d2[k] = the squared distance from cell k's centre to the nearest centre of a cell with obs
 * set (1e30 if none), on an NX x NY grid of cells hx x hy (row-major, x fastest): the exact
 * distance transform rough_plan uses (Felzenszwalb and Huttenlocher). */
int rough_sq_distance(const uint8_t *obs, double *d2, int NX, int NY, double hx, double hy);
void rough_ops_free(machine_op_t *ops, int n);

/* ---- holes as holes (src/plan/rough_holes.c; docs/drilling.md) ------------------------------
 * Every cylindrical hole holes_find sees in the part becomes operations on its own axis:
 *  - drilled with the library drill of its diameter (within -ROUGH_HOLE_DRILL_UNDER (at least
 *    ROUGH_HOLE_DRILL_UNDER_MM) and +ROUGH_HOLE_DRILL_OVER_MM of it): a through hole to
 *    ROUGH_HOLE_BREAK_MM past its exit at full diameter (the point beyond), a blind one to the
 *    deepest full-diameter depth whose point cuts nothing of the part (a drilled cone: the wall's
 *    end; a flat floor: the point touching it);
 *  - otherwise (no drill of that size, or a flat floor the drill's point would leave a ring on)
 *    milled: the end mill at most the hole's diameter less 2 ROUGH_HOLE_MILL_GAP_MM that makes
 *    the most of its length, one that orbits first (ROUGH_HOLE_MIN_ORBIT), then the largest, on
 *    a spiral from the axis out to the wall at the hole's depth (the plan's milling operation is
 *    at one depth: the post steps it down by the mill's max_doc; there is no helix in the plan
 *    format);
 *  - from an entry whose direction the machine reaches (set-up 1, else set-up 2); a through hole
 *    that no one entry covers (the vise's jaws bound the point's depth, machfile_floor_z) is
 *    finished from its other end;
 *  - only where the whole assembly clears the part (neck, shank and holder wider than the hole
 *    ROUGH_ASSEMBLY_CLEAR_MM off it, exactly against the triangles with machine_op_gouges), only
 *    the flutes go below the stock's surface along the axis, the assembly stays out of the
 *    set-up's keep-out boxes (vise, table), and the cutter cuts no part material beyond the
 *    tessellation's chord error (hole_t.sag).
 * A hole none of this can make is left, with the reason. */
#define ROUGH_HOLE_DRILL_UNDER 0.01   /* a drill up to 1 % ... */
#define ROUGH_HOLE_DRILL_UNDER_MM 0.05 /* ... or 0.05 mm under the hole's diameter */
#define ROUGH_HOLE_DRILL_OVER_MM 0.01  /* ... or 0.01 mm over it matches */
#define ROUGH_HOLE_BREAK_MM 0.5        /* a through drill's full diameter past the exit */
#define ROUGH_HOLE_MILL_GAP_MM 0.05    /* a hole-milling end mill at least this off the wall */
#define ROUGH_HOLE_MIN_ORBIT 0.1       /* a mill that orbits: spiral radius / its diameter (a
                                        * hole of at least 1.2 D + 2 gaps); preferred at equal
                                        * reach */
#define ROUGH_HOLE_FACET_CUT_MM 0.05   /* the deepest a hole's cut goes into the mesh's own wall
                                        * facets (their chord error, as a CAD export's STL
                                        * tolerance): a coarser hole is cut to within this of
                                        * its facets, not to its fitted circle */

typedef enum {
    ROUGH_HOLE_DRILLED = 0,
    ROUGH_HOLE_MILLED,
    ROUGH_HOLE_PARTIAL, /* some of its length made (the rest: why) */
    ROUGH_HOLE_LEFT,
} rough_hole_action_t;

typedef struct {
    hole_t hole;          /* mm, part frame */
    rough_hole_action_t action;
    int tool;             /* the library tool's number (0: none) */
    double tool_d;        /* its diameter, mm */
    int n_ops;            /* operations appended for it */
    int setup;            /* the set-up of its first operation (0: none) */
    char why[160];        /* for PARTIAL and LEFT: the reason; else "" */
} rough_hole_t;

typedef struct {
    const tool_lib_t *lib;         /* the library whose drills and mills may be used */
    const machfile_t *mach;        /* reach (machfile_setup_for) */
    const rough_fixture_t *fixture;/* the floor per set-up (NULL: none) */
    int use_drill, use_mill;
    int top_only;                  /* rotations off (--no-rotation): every hole from +Z, as the
                                    * roughing's one direction, or not at all */
    const holes_opts_t *find;      /* NULL: holes_opts_default */
} rough_holes_opts_t;

/* Find the holes of part_mm (the part as read, mm; norm its normalisation in plan) and append
 * their operations to plan (library tool numbers set, each tool's radius added to the plan's
 * tool sets). *out (free()) receives one entry per hole found, *n their count. 0, or CNC_E*
 * (CNC_EINVAL: the plan's tool set is full, naming the tool; CNC_ENOMEM). */
int rough_plan_holes(const mesh_t *part_mm, const rough_holes_opts_t *o, plan_t *plan,
                     rough_hole_t **out, int *n);
const char *rough_hole_action_name(rough_hole_action_t a);

/* The training stage's drilling warm start (docs/training.md, "Drilling warm start"): one
 * drilling operation per hole holes_find sees in part_mm (mm, the part as read; nm its
 * normalisation), largest first, at most max: on the hole's axis through its entry (a through
 * hole from its end facing +Z when it has one), with the widest of the n_radii drill radii
 * (normalised) that fits inside its facets (the fitted radius less hole_t.sag), at the full
 * diameter's depth (a through hole's exit plus
 * ROUGH_HOLE_BREAK_MM, a drilled bottom's wall end, a flat floor less the drill's point).
 * Holes narrower than every drill are skipped, and so are holes whose axis the plan may not
 * use: rotations 0 allows +Z only (as the roughing plan's); else mach (NULL: any direction)
 * must reach it in a set-up (machfile_setup_for), a through hole from either end. No reach of
 * the drill is checked: the training stage's depth limits bound it (model.h). *ops (rough_ops_free; each path one point, in
 * the operation's frame), *slots (free(): the radius index of each) and *n; n may be 0. */
int rough_drill_priors(const mesh_t *part_mm, const norm_t *nm, const double *radii, int n_radii,
                       int max, int rotations, const machfile_t *mach, machine_op_t **ops,
                       int **slots, int *n);

#endif
