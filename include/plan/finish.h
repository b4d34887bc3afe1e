/* finish.h — wall-finishing passes after the roughing and training stages (docs/finishing.md).
 *
 * The roughing planner (rough.h) works on a grid and keeps 1.5 cells from the part, so every
 * vertical wall keeps a sliver of about one cell. The finishing planner removes it to the
 * tolerance of the surface, not of a voxel, with contours computed from the mesh itself:
 *
 *   for each axis direction the plan already mills from (no new set-up), and each level of the
 *   part seen along the tool axis (its flat faces, clustered, and the stock's bottom clamped to
 *   the fixture's floor), the shadows from the top down and the passes from the bottom up (a
 *   wall that runs past several levels is taken whole at the lowest, docs/finishing.md):
 *     S = the exact shadow of the part above the level: every triangle clipped to the half-space
 *         above it, projected along the tool axis, unioned (Clipper)
 *     for each mill, largest first (rest machining: a smaller one only where material is left):
 *       C = the boundary of S grown by r + tol (round joins, within arc_tol inside the true arcs,
 *           so grown by arc_tol more): tool-centre contours that touch the walls and never cut
 *           the part (the tool is a cylinder from its tip upward, machine.h)
 *       climb milling: C run with the part on the tool's right (M3)
 *       a point of C is used only where, in the in-process stock (the plan's operations carved
 *       on a grid of `cells`, updated after every finishing pass):
 *         - all the material the cutter's disk meets lies within `band` of S (a thin sliver:
 *           radial engagement at most band) and at most flute_len - 2 cells above the tip
 *           (deeper walls are taken in step-downs of that length, from the top);
 *         - no assembly segment wider than the cutter meets material above its bottom;
 *         - the assembly keeps out of the fixture (rough_assembly_clear);
 *       runs of usable points that remove material become milling operations at the level,
 *       entered from a point where the cutter's disk meets no material (the run's start, or a
 *       lead-in along the outward normal), at most FINISH_MAX_PATH points each;
 *       every operation is checked exactly against the triangles (machine_op_gouges) for the
 *       cutter and for every assembly segment wider than it, and dropped if either cuts.
 *
 * All in normalised units (the plan's frame, machine.h). */
#ifndef FINISH_H
#define FINISH_H

#include "plan/plan.h"
#include "plan/rough.h"

#define FINISH_TOL_MM 0.02       /* clearance to the part beyond the tool radius */
#define FINISH_ARC_TOL_MM 0.005  /* chord error of the contours' round joins */
#define FINISH_MAT_MM 0.05       /* material this far inside the cutter counts as taken */
#define FINISH_MAX_PATH 4000     /* points per finishing operation */
#define FINISH_MAX_LEVELS 16     /* levels per direction (the largest flat faces) */
#define FINISH_MAX_STEPS 8       /* step-downs per level */
#define FINISH_MAX_TOOLS 4       /* mills that cut at one level */
#define FINISH_MIN_SECTION_MM2 0.25 /* least material per mm of path worth a pass */
#define FINISH_GAP_D 2.0         /* a run is split at air longer than this many diameters */
#define FINISH_GAP_MM 20.0       /* and than this */

typedef struct {
    int cells;                      /* in-process stock grid along the stock's longest side */
    double tol, arc_tol;            /* normalised (FINISH_TOL_MM, FINISH_ARC_TOL_MM) */
    double band;                    /* the widest sliver a pass may take off a wall, normalised:
                                       the roughing margin (1.5 of its cells) and 2 cells of
                                       this grid (finish_opts_default) */
    const rough_tool_t *tools;      /* per plan mill slot (NULL: bare cylinders, no limit) */
    const int *tool_numbers;        /* library T number per mill slot (NULL: 0) */
    const rough_fixture_t *fixture; /* NULL: floating part */
    double deadline;                /* cnc_now() after which no pass is begun (0: none) */
    int max_ops;                    /* finishing operations at most */
    int naive;                      /* brute-force disk scans instead of distance maps (the
                                       twin the tests compare with; slow) */
} finish_opts_t;

typedef struct {
    int ops;            /* finishing operations appended */
    int dirs, levels;   /* directions and (direction, level) pairs visited */
    int passes;         /* (level, tool, step) contour passes examined */
    int refused;        /* operations dropped by the exact gouge checks */
    int thin;           /* left out: less than FINISH_MIN_SECTION_MM2 of section on average */
    int timed_out;      /* the deadline stopped the planner (what was done is kept) */
    double length;      /* total path length, normalised */
} finish_report_t;

/* Defaults for a plan of `scale` normalised units per mm, whose roughing used rough_cells cells
 * along the stock's longest side. */
void finish_opts_default(finish_opts_t *o, const plan_t *p, int rough_cells);

/* Append the finishing operations to the plan (part_unit: the part in the plan's normalised
 * frame). rep may be NULL. */
int finish_plan(const mesh_t *part_unit, plan_t *plan, const finish_opts_t *o,
                finish_report_t *rep);

/* The tool-centre contours of one level, for tests: the part's shadow above z in direction
 * (tx, ty) grown by offset (round joins within arc_tol), each ring with the part on its right
 * (climb milling). out: n rings, len[i] points each, xy concatenated; free with
 * finish_rings_free. */
typedef struct {
    int n;
    int *len;
    double *xy;
} finish_rings_t;
int finish_contours(const mesh_t *part_unit, double tx, double ty, double z, double offset,
                    double arc_tol, finish_rings_t *out);
void finish_rings_free(finish_rings_t *r);
/* The naive twin of the shadow: the distance in the machine xy plane from (x, y) to the part
 * above z (every triangle clipped above z and projected, one by one; 0 inside one). */
double finish_shadow_distance_naive(const mesh_t *part_unit, double tx, double ty, double z,
                                    double x, double y);

#endif
