/* canon.h — the canonical move stream: plan operations lowered to machine moves in the spirit of
 * RS274's canonical machining functions (traverse, feed, arc, tool change, spindle, coolant,
 * rotary index, canned drill, comment, dwell, stop), independent of any controller's dialect.
 *
 * All positions are tool-tip positions in mm in the work frame (G54: by default the stock's top
 * centre at A = B = 0), XYZ already transformed into the machine frame after indexing (FreeCAD's
 * "post-transform" / DWO style), angles in degrees, feeds in mm/min. The post (post.h) turns the
 * stream into text.
 *
 * Safety rules the stream obeys (tests/test_post.c checks each one):
 *  - before every index and tool change the tool is at the index clearance (above the sphere
 *    the stock sweeps turning about the pivot) or at machine Z0 (G53);
 *  - rapids across XY happen only at or above the rapid height (rotated stock top + margin); a
 *    rapid down stops there, or at the margin above the level the operation's previous pass
 *    cut at that point of its path;
 *  - each milling pass is at most the tool's max depth of cut below the previous one;
 *  - an end mill enters a pass on a ramp along its own path (canon_opts_t.ramp_deg), never
 *    straight down into material, except over open space or along a path of no length.
 */
#ifndef CANON_H
#define CANON_H

#include <stdint.h>
#include "workcell/workcell.h"
#include "plan/plan.h"

typedef enum {
    CANON_COMMENT = 0,
    CANON_TRAVERSE,     /* G0 to p[] (XYZ; A, B unchanged) */
    CANON_FEED,         /* G1 to p[] at f */
    CANON_ARC,          /* G2/G3 in XY (G17): end p[], centre c[], dir +1 ccw (G3), -1 cw (G2), at f;
                         * produced by arc fitting (canon_opts_t.arc_tol_mm > 0) */
    CANON_HOME_Z,       /* G53 G0 Z0: retract to the machine's top */
    CANON_TOOL_CHANGE,  /* tool (index into canon_prog_t.tools) */
    CANON_SPINDLE,      /* s rev/min clockwise, or off when s == 0 */
    CANON_COOLANT,      /* on = 1 flood, 0 off */
    CANON_INDEX,        /* G0 A B to p[3], p[4] */
    CANON_DRILL,        /* canned drill at p[] (bottom), retract plane r, peck q (0: G81) */
    CANON_DWELL,        /* s seconds */
    CANON_STOP,         /* M0 program stop (manual set-up: text says how to turn the part; NULL
                         * text: a bare M0 after (MSG, ...) comments) */
    CANON_WORK_OFFSET,  /* select the work offset of set-up `on` (1: G54, 2: the dialect's
                         * work_offset_2, G55) */
} canon_kind_t;

typedef struct {
    canon_kind_t kind;
    double p[5];        /* x y z a b (the full state after the move) */
    double c[2];        /* arc centre */
    double f;           /* feed, mm/min */
    double r, q;        /* drill retract plane (z) and peck depth */
    double s;           /* spindle speed / dwell seconds */
    int on, dir;
    int tool;           /* tool change: index into prog->tools */
    int op;             /* plan operation index (-1 for set-up moves) */
    int setup;          /* the set-up (1 or 2) the move belongs to */
    char *text;         /* comments and stops (owned) */
} canon_move_t;

typedef struct {
    int keep_order;      /* 1: the plan's order; 0: group by rotation, then by tool */
    int rotary;          /* the controller drives A/B (else tilted ops need manual_setup) */
    int manual_setup;    /* unreachable / non-rotary tilts become M0 set-up stops */
    double tool_tol_mm;  /* radius tolerance when matching tools (default 0.05) */
    double work_zero[3]; /* work zero relative to the stock's top centre, mm */
    double merge_tol_mm; /* collinear merge tolerance (default 1e-4 mm) */
    double arc_tol_mm;   /* > 0: fit G2/G3 arcs to runs of path points within this distance
                          * (docs/posts.md "Arc fitting"); 0 (default): straight lines only */
    double angle_tol_deg;/* orientation snapping (canon_snap_plan) before grouping (default
                          * 0.5; values below CANON_MIN_ANGLE_TOL are taken as that) */
    double ramp_deg;     /* entry ramp angle of a milling pass, degrees (docs/posts.md "Entry
                          * moves"; default CANON_RAMP_DEG; 0: plunge straight, as drills do) */
    int rest;            /* 1 (default): passes start at the material the operations before left
                          * (post/rest.h; docs/posts.md "Rest-aware passes"); 0: from the stock top */
    int light;           /* 1 (default): with the rest stock, deeper passes where only a ring of
                          * the cutter engages (docs/posts.md "Light cuts"); 0: max_doc always */
    int light_pieces;    /* 0 (default): light pieces beside full-depth ones cut piece by piece
                          * where the estimate says it is quicker; 1: wherever an operation has
                          * any (the tests' way to exercise it); -1: never */
} canon_opts_t;

/* The default entry ramp angle, degrees, and the largest accepted: a ramp steeper than this is
 * no longer a ramp for a flat end mill (the simulator calls a descent steeper than 45 degrees
 * into material a plunge). */
#define CANON_RAMP_DEG 3.0
#define CANON_RAMP_MAX_DEG 30.0

/* The smallest snapping tolerance, degrees: two tool directions this far apart always differ
 * in a table angle printed with three decimals. */
#define CANON_MIN_ANGLE_TOL 0.01

/* The tilted work plane of one operation (G68.2 output, docs/posts.md "Tilted-plane output").
 * The plane's coordinates q are the plan's machine-frame coordinates (mm, relative to the part
 * centre, after the plan's rotation R): a part point at q in the plane is, with the table at
 * A = B = 0, at origin + E q in the work frame (E = R^T: its columns are the plane's axes), and
 * after indexing at d + Rz(phi) q (the DWO output, canon_plan_to_work). */
typedef struct {
    int tilted;          /* 1: the table is turned (A, B not both 0) and no manual set-up */
    double origin[3];    /* the plane's origin in the work frame at A = B = 0: the part centre */
    double E[9];         /* row-major; the plane's X, Y, Z axes are its columns */
    double d[3], phi;    /* the origin after indexing, and the residual turn about the tool */
    double ab[2];        /* the table angles, degrees */
} canon_plane_t;

/* One operation as the program runs it. */
typedef struct {
    int setup;           /* 1: as clamped; 2: turned by hand (machfile_setup_rotation) */
    int tool;            /* index into canon_prog_t.tools */
    int manual;          /* a manual set-up stop turns the part for it (--manual-setup) */
    double ab[2];        /* the table angles (slots 0, 1: canon_prog_t.axis_letter), degrees */
    double top;          /* the turned stock's top in the work frame (mm) */
    double depth;        /* the deepest the tool tip goes below `top`, mm (0: stays above); a
                          * drill's programmed tip, full-diameter depth + tip allowance */
    double tip_mm;       /* drills: the tip allowance added below the plan's full-diameter depth
                          * (tools_tip_len, or less where the floor cut it short), mm */
    int clamped;         /* drills: 1 the allowance was cut short at the stock's bottom or the
                          * fixture's top along the axis; 2 the plan's depth itself is below
                          * that floor (left as planned: the simulator reports it) */
    int order;           /* position in the output order (0 first) */
    double start;        /* milling: the level its first pass steps down from, work frame (mm):
                          * `top`, or lower where the operations before it (in this order) left
                          * no material within its reach above (canon_opts_t.rest) */
    int skipped;         /* 1: nothing left within its reach, so not emitted (a comment only) */
    double light_ap;     /* milling: a light cut's largest pass depth above light_zl, mm (0:
                          * every pass at most max_doc; docs/posts.md "Light cuts") */
    double light_zl;     /* the floor slab's top, work frame: passes below it are max_doc */
    double light_ap_s;   /* a skin's pass depth above light_zs, mm (0: none; docs/posts.md
                          * "Skins"), before the light_ap / max_doc passes below it */
    double light_zs;
} canon_opinfo_t;

typedef struct {
    int n, cap;
    canon_move_t *m;
    int n_tools;
    tool_t tools[64];       /* the tools used, in order of first use */
    int n_ops;
    int index_plan, index_out;  /* index moves in the plan's order / in the output */
    int tc_plan, tc_out;        /* tool changes in the plan's order / in the output */
    int n_setup_stops;
    double cycle_s;         /* estimated cycle time */
    double stock_mm[3];     /* stock size */
    double part_centre[3];  /* the part centre in the work frame at A = B = 0, mm */
    double index_z;         /* index clearance height (work frame) */
    canon_plane_t *planes;  /* n_ops: the tilted plane of each operation (owned) */
    int n_arcs;             /* G2/G3 moves produced by arc fitting */
    int n_rest_lowered;     /* milling operations whose passes start below the stock top */
    int n_rest_skipped;     /* operations with nothing left within reach, not emitted */
    int n_passes_saved;     /* step-down passes the rest stock left out */
    int n_rest_runs;        /* passes lifted out over cleared space and entered again */
    int n_light;            /* milling operations cut in deeper light passes (docs/posts.md
                             * "Light cuts") */
    int n_light_mixed;      /* of them, light piece by piece beside full-depth pieces (docs/posts.md
                             * "Light cuts") */
    int n_ramps;            /* milling passes entered on a ramp along the path (docs/posts.md
                             * "Entry moves") */
    int n_plunges_open;     /* passes entered straight down: over open space (clear of the
                             * stock), or on a path of no length (canon_opts_t.ramp_deg > 0) */
    canon_opinfo_t *ops;    /* n_ops, per plan operation (owned) */
    int n_setups;           /* 1, or 2 when some operations need the part turned by hand */
    double setup_cycle_s[2];/* cycle_s split by set-up (the stop between them in set-up 1) */
    int n_orientations;     /* distinct table orientations (both set-ups) */
    int n_snapped;          /* operations whose orientation canon_snap_plan changed */
    double angle_tol_deg;   /* the snapping tolerance used */
    double work_zero[3];    /* canon_opts_t.work_zero */
    char axis_letter[2];    /* the rotary axes' letters (machfile_t.rot_letter: 'A','B' / 'A','C') */
    int flip_axis;          /* set-up 2: the part turned 180 deg about part X (0) or Y (1) */
} canon_prog_t;

void canon_opts_default(canon_opts_t *o);

/* Snap a plan's orientations before grouping (docs/posts.md "Orientation snapping"), so that
 * carve, post and sim agree on them. An operation's orientation is its tool direction
 * d = R^T e_z (the third row of R; the turn about the tool is folded into the path's XY). With
 * tol = max(tol_deg, CANON_MIN_ANGLE_TOL) degrees:
 *  1. each direction's plan angles (theta_y = asin(-d_x) in [-90, 90], theta_x = atan2(d_y, d_z))
 *     within tol of 0, ±90 or 180 become exact (theta_y = ±90: theta_x = 0);
 *  2. directions within tol of each other (the angle between them) merge into their weighted
 *     mean (then step 1 again), until no two are within tol;
 *  3. an operation whose direction moved gets theta_x, theta_y (the representation nearest its
 *     old angles) and R = Ry·Rx recomputed (machine_op_update_rotation), and its path and depth
 *     mapped by M = R_new R_old^T: path XY = (M q)_xy; depth = the highest (M q)_z over its
 *     points, so no path point cuts deeper along the new tool axis than before.
 * An operation whose direction does not move is left untouched. Returns the number of
 * operations changed (>= 0), or CNC_EINVAL for a tolerance that is not a number in [0, 45]. */
int canon_snap_plan(plan_t *p, double tol_deg);

/* The plan's hash, as the post writes it in the program's header, "(PLAN CRC32 1a2b3c4d)", and
 * the simulator checks it against --plan (docs/posts.md "What the program does", docs/sim.md
 * "plan-mismatch"): the CRC-32 (cnc_crc32) of the plan's canonical content as read (plan_read),
 * before any snapping: every number that decides what is cut, printed with %.17g (exact for a
 * double) in a fixed order: the normalisation (centre, scale), the allowance, the stock, the
 * tool sets, and per operation its type, theta_x, theta_y, radius, depth, library tool number
 * and path. The source mesh's path, its units and the file's layout (white space, key order, the
 * mm twins) are not hashed, so a plan moved, renamed or reformatted keeps its hash, and any
 * change to what it cuts changes it. */
uint32_t canon_plan_crc32(const plan_t *p);

/* Lower a plan (a copy, snapped with opt->angle_tol_deg: canon_snap_plan). Set-ups: an
 * operation whose tool direction the machine cannot index to with the part as clamped
 * (set-up 1) but can after the hand flip of set-up 2 (machfile_setup_rotation: solved with
 * R·Rs^T) goes to set-up 2; set-up 1's operations come first, then the change-over (retract,
 * spindle and coolant off, table back to 0 0, (MSG, ...) + M0, the (CNCNET SETUP N=2 RX=.. RY=..
 * RZ=..) comment, the second work offset). Errors (an op's radius with no tool, a rotation
 * reachable in neither set-up, a tilted op on a 3-axis controller) name the operation. */
int canon_build(const plan_t *plan, const tool_lib_t *lib, const machfile_t *mach,
                const canon_opts_t *opt, canon_prog_t *prog);
void canon_free(canon_prog_t *prog);

/* The index clearance: the top of the sphere (about the pivot) that holds the whole stock in
 * every orientation, plus the machine's margin, in the work frame (the one "retracted" rule the
 * simulator shares). */
double canon_index_height(const plan_t *plan, const machfile_t *mach, const double work_zero[3]);
/* The rapid height for one table orientation: the top of the turned stock plus the margin. */
double canon_rapid_height(const plan_t *plan, const machfile_t *mach, const double work_zero[3],
                          double a_deg, double b_deg);

/* Map a plan machine-frame point q (mm, relative to the part centre, after the plan's rotation R)
 * to the work frame for table angles A, B and residual phi (machfile_solve_index). */
void canon_plan_to_work(const plan_t *plan, const machfile_t *mach, const double work_zero[3],
                        double a_deg, double b_deg, double phi, const double q[3], double w[3]);

/* Work-frame point w (after indexing) in the plane's coordinates: q = Rz(-phi) (w - d). */
void canon_work_to_plane(const canon_plane_t *pl, const double w[3], double q[3]);

/* Fit arcs to a 2-D polyline xy[0..n) (n points): a greedy left-to-right cover by runs of at
 * least 3 points that lie on one circle, such that every point of every original segment is
 * within tol of the arc (radial error plus the chord's sagitta), sweeping less than 350 deg with
 * a radius of at most 5000 mm. seg[k] describes the motion from the k-th kept point to the next:
 * end index into xy, and for an arc its centre and dir (+1 ccw, -1 cw; 0: a line); seg needs
 * room for n-1 entries. Returns the number of segments (<= n-1). */
typedef struct {
    int end, dir;
    double c[2];
} canon_seg_t;
int canon_fit_arcs(const double *xy, int n, double tol, canon_seg_t *seg);

/* The motion as rs274 prints it, one line per move "TRAVERSE|FEED x y z a b" or
 * "ARC x y z a b cx cy dir" (centre as the controller reads it), in mm or inches:
 * canned cycles expanded the way LinuxCNC does and G53 moves given relative to the tool length
 * offset (rs274 prints tool-tip positions). Cycle pecks are derived from R, Q and Z rounded to
 * `dec` decimals (what the controller reads; dec < 0: unrounded). For the acceptance tests. */
int canon_write_motion(FILE *f, const canon_prog_t *prog, int inch, int dec);

#endif
