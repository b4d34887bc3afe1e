/* sim.h — the dry-run simulator: machine a G-code program (gcode.h) virtually on a 3+2 machine
 * (machfile.h) and say what it cut, what it hit and how long it took (docs/sim.md).
 *
 * Frames. The part frame is the one of machine.h in mm: origin at the stock's centre (which is
 * the part centre of a plan). The work frame is the program's (G54): with the post's convention
 * its zero is the stock's top centre at A = B = 0, shifted by `origin`. A table orientation A, B
 * puts a part point x at w = P + Rt (c0 + x − P) (machfile_table_rotation, pivot P, c0 the part
 * centre in the work frame at A = B = 0: canon.c's frame), and the tool always points down the
 * work −Z. So after undoing the table rotation every move is a tool moving along a straight or
 * circular path with a fixed axis, and the cutter (a flat end mill, solid from its tip upward
 * without end, machine.h eq. 2) removes, per orientation, exactly the points above the lowest
 * tip height over its sweep: a height map in the work xy plane. Each orientation keeps one such
 * map; a part point is removed when it lies above the map of any orientation (eq. 9: the carve
 * is a max, so the order of cuts does not matter for the final part; the checks read the maps as
 * they are at the time of each move).
 *
 * Crashes (docs/sim.md "Crashes"). The tool is its assembly (tools.h: flutes, neck, shank,
 * holder; then the machine's spindle nose), from sim_opts_t.tools or the program's tool list
 * (defaults by tools_default_assembly). Against the material left at each move: the holder and
 * nose ("holder-collision"), a neck or shank wider than the cutter beside its path
 * ("shank-collision"), material above tip + flute length in the cutter's footprint
 * ("flute-length"; the move still removes its column). Against the workholding of mach.fix
 * (machfile_keepout, in the set-up frame, turned with the table): any part of the tool
 * ("fixture-collision"), the tip under machfile_floor_z inside the stock's footprint
 * ("below-fixture"; none with MF_FIX_NONE). Each with its line, position, depth and volume in
 * gc_note_t. A set-up (CNCNET SETUP N=k RX RY RZ) turns the part by Rz·Ry·Rx about its centre for
 * the moves after it; the maps are kept per set-up and orientation, so the material carries over.
 */
#ifndef SIM_H
#define SIM_H

#include <stdint.h>
#include "sim/gcode.h"
#include "workcell/workcell.h"
#include "mesh/mesh.h"
#include "plan/plan.h"
#include "voxel/voxel.h"

typedef struct {
    machfile_t mach;       /* kinematics, limits, times, workholding (mach.fix.kind = MF_FIX_NONE:
                              the stock floats, no fixture checks) */
    const tool_t *tools;   /* the tool table (NULL: the program's own tool list) */
    int n_tools;
    const char *tools_name;/* for messages */
    const plan_t *plan;    /* stock and frame from a plan (NULL: stock_mm) */
    double stock_mm[3];    /* stock box (full sizes) when plan is NULL */
    double origin[3];      /* the work zero relative to the stock's top centre, mm */
    int res;               /* cells along the stock's longest side (default 256) */
    double map_refine;     /* height-map columns per cell for tilted orientations (default 2) */
    int max_per_kind;      /* findings listed per kind (default 20; the rest are counted) */
    double gouge_tol_mm;   /* a target cell counts as gouged only deeper than this below the
                              target's surface (0: 1.01 cells, i.e. all but the surface layer of
                              cells, where the target's own sampling decides) */
} sim_opts_t;

typedef struct {
    int number;
    double diameter;
    double cut_mm;         /* feed length with this tool */
    double feed_s;         /* time at feed */
    double air_mm, air_s;  /* the part of it that removed nothing (docs/sim.md "Air") */
    double link_mm, link_s; /* ... at the machine's link feed: links, not air ("Links") */
    double rapid_s;        /* rapids with this tool in the spindle */
    double tool_change_s;  /* the changes that loaded it */
    int n_plunges;         /* straight plunges into material (an end mill's) */
    double max_doc;        /* the max_doc its overload check used, mm (0: none: a drill, or a
                              program's tool list without doc=) */
    int n_overloads;       /* "overload" findings */
    double max_load;       /* the largest section / (max_doc x D) of its judged windows (0: none) */
} sim_tool_use_t;

/* A feed move of an end mill steeper than this below the horizontal that meets material is a
 * straight plunge ("plunge" warning); PLUNGE_TOL_MM of material is below the G-code's rounding. */
#define SIM_PLUNGE_DEG 45.0
#define SIM_PLUNGE_TOL_MM 0.01

/* Overloads (docs/sim.md "Overloads"): an end mill whose max_doc is known (a tool table's column,
 * or a program's doc=) that removes, over a window of a diameter of feed, a cross-section (volume
 * per length) above max_doc x D x (1 + SIM_OVERLOAD_TOL) + SIM_OVERLOAD_SLACK_ROWS x (map column
 * spacing) x (deepest engagement) ("overload" warning). The tolerance: max_doc is the tool
 * file's rule-of-thumb depth for a full-width slot, not a breaking load, and a section within a
 * quarter of it is the programmer's call (about one step of the usual series of depths, 2 to
 * 2.5 mm); a pass 1.3 times too deep, a doubled pass or a light cut whose ae was misjudged by a
 * third is found. The post's own passes measure at most max_doc x D plus the grid (equal steps
 * of at most max_doc; light cuts planned with an ae at least the true one), and so does a
 * full-width ramp down to max_doc, at its end. The slack is the grid's (sim.c load_limit). */
#define SIM_OVERLOAD_TOL 0.25
#define SIM_OVERLOAD_SLACK_ROWS 2.0

typedef struct sim_state sim_state_t;

typedef struct {
    int n_notes, cap_notes;
    gc_note_t *notes;      /* findings, in program order (then the target checks) */
    int n_errors, n_warnings, n_suppressed;
    double cycle_s, feed_s, rapid_s, tool_change_s, index_s, dwell_s;
    double feed_mm, rapid_mm;
    double air_mm, air_s;  /* feed moves (parts of moves, for arcs' chords) that removed nothing */
    double link_mm, link_s; /* straight feed moves at or above the machine's link_feed that
                               removed nothing: links over cleared space, apart from air */
    int n_link_cuts;       /* "link-cut" findings: such a move that removed material */
    int n_plunges;         /* "plunge" findings: an end mill fed straight down into material */
    int n_overloads;       /* "overload" findings: an end mill's section over max_doc x D */
    double max_load;       /* the largest window section / (max_doc x D) (0: no window judged) */
    int max_load_line;     /* the line that closed that window */
    double stock_mm3, machined_mm3, removed_mm3;
    int n_moves, n_tool_changes, n_index, n_orient;
    int n_tools;
    sim_tool_use_t tool[64];
    /* the machined part on the grid (part frame, mm): occupancy at the cell centres */
    grid_t g;
    double h;
    uint8_t *occ;
    float *field;          /* material < 0, for the surface */
    double out_offset[3];  /* part frame + out_offset = output frame (plan: the source part's
                              placement; --stock: the work frame at A = B = 0) */
    sim_state_t *st;       /* the height maps (for the target checks) */
    double seconds;        /* wall time of sim_run */
    double gouge_tol;      /* mm (sim_opts_t.gouge_tol_mm resolved) */
    /* The timeline (for a controller that replays the run in real time): move_end_s[i] is the
     * time from the program's start at which prog->m[i] ends, by the cycle time model above, so
     * move i takes move_end_s[i] - move_end_s[i-1] and the last one equals cycle_s. n_timeline
     * = prog->n. The machine starts homed at X0 Y0, Z at its travel's top, A0 B0. */
    int n_timeline;
    double *move_end_s;
} sim_result_t;

typedef struct {
    double gouge_mm3;      /* target volume cut away deeper than the tolerance */
    double max_overcut_mm; /* deepest cut into the target */
    double overcut_pos[3]; /* where (output frame) */
    int overcut_line;
    double max_left_mm;    /* thickest material left outside the target */
    double left_pos[3];
    double missing_mm3;    /* target volume outside the stock (cannot be made) */
} sim_target_t;

void sim_opts_default(sim_opts_t *o);

/* The interpreter options that go with a machine (G53/G28 reach the machine's Z top). */
void sim_gcode_opts(const sim_opts_t *o, gcode_opts_t *go);

/* Simulate the program. Findings (with lines) go into r->notes; CNC_E* only for bad options or
 * resources. */
int sim_run(const gc_prog_t *prog, const sim_opts_t *o, sim_result_t *r);

/* The machined part as a closed mesh in the output frame (mm). */
int sim_mesh(const sim_result_t *r, mesh_t *out);

/* Compare with the target part (a mesh in the output frame): gouges become findings, one per
 * program line that made them (with the volume cut), and the largest over-cut / material left. */
int sim_check_target(sim_result_t *r, const mesh_t *target, sim_target_t *t);

/* Volumetric IoU of the machined occupancy against the plan's own carve (plan_occupancy) at the
 * same cell centres. */
int sim_iou_vs_plan(const sim_result_t *r, const plan_t *plan, double *iou);

/* Append a finding (counted in n_errors / n_warnings; beyond max_per_kind of a kind only
 * counted). */
int sim_note(sim_result_t *r, int line, gc_level_t level, const char *kind, const double *pos,
             const char *fmt, ...) __attribute__((format(printf, 6, 7)));

void sim_free(sim_result_t *r);

/* ---- The simulation job: what `cncnet sim` runs ------------------------------------------
 * A program file read, simulated on its stock (a plan's or a box), written as a mesh and judged
 * against the plan's own part and a target, then reported as JSON or text. The command line only
 * parses options into a sim_job_t and prints the report. */
#include "metrics/metrics.h"

typedef struct {
    const char *program;      /* the G-code file (required) */
    const char *plan_path;    /* the stock and frame from a plan, compared with its carve (NULL:
                               * opts.stock_mm) */
    const char *target_path;  /* the part the program should make (NULL: none) */
    double target_mm_per_unit;/* its units (1: mm) */
    const char *machine_path; /* machine file (NULL: opts.mach as it is) */
    int fixture;              /* MF_FIX_* overriding the machine file's, -1: the file's */
    const char *tools_path;   /* tool library (NULL: the program's own tool list) */
    const char *output_path;  /* the machined part as a mesh (NULL: none) */
    const char *motion_path;  /* the motion as rs274 prints it (NULL: none) */
    const char *allow;        /* codes warned about instead of refused (gcode_opts_t.allow) */
    sim_opts_t opts;          /* sim_opts_default, then res, max_per_kind, stock, origin, gouge */
} sim_job_t;

typedef struct {
    sim_result_t r;           /* the run */
    gc_prog_t prog;           /* the program as read */
    plan_t plan;              /* with plan_path */
    tool_lib_t lib;           /* with tools_path */
    sim_target_t tg;          /* with target_path */
    int have_target;
    metrics_t mt, mp;         /* vs the target, vs the plan's carve */
    int have_mt, have_mp, have_grid;
    double iou_grid;          /* vs the plan's occupancy on the simulator's grid */
} sim_report_t;

/* sim_job_t with its defaults (sim_opts_default, the file's fixture, mm). */
void sim_job_default(sim_job_t *job);

/* Run the job and fill rep (free it with sim_report_free, whatever this returns). 0, or CNC_E*
 * for an unreadable program or file, bad options or resources; findings are not failures (they
 * are in rep->r.notes, and rep->r.n_errors decides the exit status). */
int sim_job_run(const sim_job_t *job, sim_report_t *rep);

/* The report as one JSON object (docs/sim.md "--json"), malloc'ed text without a final newline;
 * NULL when out of memory. */
char *sim_report_json(const sim_job_t *job, const sim_report_t *rep);

/* The report as the text summary `cncnet sim` prints: findings, counts, times, tools, volumes,
 * the comparisons. */
void sim_report_print(FILE *f, const sim_job_t *job, const sim_report_t *rep);

void sim_report_free(sim_report_t *rep);

/* The dry run `cncnet plan` makes of the program it has just written (docs/training.md "The
 * program's dry run"): the program read and simulated on the plan's stock, in the post's frame,
 * on the machine and workholding given, with the program's own tool list, at res cells along
 * the stock's longest side (0: sim_opts_default's); no target. Its
 * errors and warnings counted; the first error as "line N: kind: text" in first (n bytes; ""
 * when none). 0, or CNC_E* for an unreadable program or resources. */
int sim_check_program(const char *program, const machfile_t *mach, const plan_t *plan, int res,
                      int *errors, int *warnings, char *first, size_t n);
/* The same dry run, and where its errors are: bad[i] = 1 (plan->n_ops entries) for each plan
 * operation whose block (from the post's "OP i" comment to the next) holds an error, *n_bad of
 * them; *n_unplaced errors lie before the first operation. Every finding is counted and placed
 * (no max_per_kind). bad, n_bad and n_unplaced may be NULL (then as sim_check_program). */
int sim_check_program_ops(const char *program, const machfile_t *mach, const plan_t *plan,
                          int res, int *errors, int *warnings, char *first, size_t n,
                          uint8_t *bad, int *n_bad, int *n_unplaced);
/* ---- end of the simulation job ---------------------------------------------------------- */

#endif
