/* workcell.h — the machine as it is, shared by the planner, the post, the simulator and the
 * controller: the tool library with each tool's assembly (tools_*), the machine file with its
 * kinematics, limits and workholding (machfile_*), and the set-up frame that places the stock on
 * the table (workcell_frame_*). One module (src/workcell), one header.
 */
#ifndef WORKCELL_H
#define WORKCELL_H

#include <stdio.h>

/* ---- the tool library (src/workcell/tools.c) ----------------------------------------------
 * The cutters a shop owns, one line each (docs/posts.md "Tool
 * files"), matched to a plan's radii, and written as a LinuxCNC tool table.
 *
 *   # T  type   diam  length  flutes  max_doc  feed  plunge  rpm    [key=value...] name...
 *     5  mill   6     85      3       1.5      800   250     12000  flute=18 holder=ER16 6mm end mill
 *
 * All lengths in mm, feeds in mm/min, speed in rev/min. '#' starts a comment.
 *
 * The assembly. A tool is the cutter in a holder in the spindle. Measured from the tip upward:
 * the flutes (cutting diameter, flute length), an optional reduced neck (long-reach mills: neck
 * diameter up to the reach length), the shank up to the holder's nose, then the holder (a short
 * stack of cylinders or cones, e.g. an ER collet nut and its body) up to the gauge line, which is
 * `length` above the tip (the tool length offset). stick-out = length − holder length is what
 * shows below the holder; the holder and the shank must never touch material, fixture or table.
 * Optional key=value columns (after the nine numbers, before the name) describe it; a file
 * without them still loads, with the documented defaults (tools_default_assembly).
 */

typedef enum { TOOL_MILL = 0, TOOL_DRILL = 1 } tool_type_t;

#define TOOL_MAX_HOLDER 4

/* One holder segment: a cylinder (d_bottom == d_top) or a cone frustum, bottom up. */
typedef struct {
    double d_bottom, d_top, len;  /* mm */
} tool_cone_t;

typedef struct {
    int number;        /* T and H number, 1..99999 */
    tool_type_t type;
    double diameter;   /* mm */
    double length;     /* gauge length (tool length offset), mm */
    int flutes;
    double max_doc;    /* maximum depth of cut per pass, mm (drills: peck depth) */
    double feed;       /* cutting feed, mm/min */
    double plunge;     /* plunge (and drilling) feed, mm/min */
    double rpm;        /* spindle speed */
    char name[64];     /* free text after the numbers ("" if none) */
    int line;          /* line in the library file */
    /* The assembly (tools.h header comment); filled by tools_default_assembly when not given. */
    double flute_len;  /* cutting length from the tip, mm */
    double neck_d;     /* reduced neck diameter above the flutes, mm (0: no neck) */
    double reach;      /* the neck ends `reach` mm above the tip (0: no neck) */
    double shank_d;    /* shank diameter, mm */
    int n_holder;
    tool_cone_t holder[TOOL_MAX_HOLDER]; /* from the holder's nose (tool end) up to the gauge line */
    double holder_len; /* sum of holder[].len, mm */
    double stickout;   /* length − holder_len: tip to the holder's nose, mm */
    double point_angle;/* included point angle, degrees (drills 118 by default; mills 180) */
    char holder_name[16]; /* "ER16", ... or "" for an explicit stack */
    int tool_mat;      /* TOOL_MAT_*: `material=carbide|hss` (default: mills carbide, drills HSS) */
    int fixed_feeds;   /* `feeds=fixed`: the file's feed, plunge, rpm and max_doc win over a
                        * --material's cutting data */
    double entry_feed; /* the feed of an entry ramp, a full-width cut, mm/min (0: feed) */
    int assembly_given;/* bit mask of the key=value columns the file gave (TOOL_GIVEN_*) */
} tool_t;

enum {
    TOOL_GIVEN_FLUTE = 1, TOOL_GIVEN_NECK = 2, TOOL_GIVEN_SHANK = 4, TOOL_GIVEN_HOLDER = 8,
    TOOL_GIVEN_POINT = 16, TOOL_GIVEN_MATERIAL = 32,
};

typedef enum { TOOL_MAT_CARBIDE = 0, TOOL_MAT_HSS = 1 } tool_mat_t;
const char *tools_mat_name(int tool_mat); /* "carbide", "hss" */

/* The assembly's outline as segments from the tip up (radius r0 at z0 to r1 at z1, z above the
 * tip, mm); the last ends at the gauge line. */
enum { TOOL_PART_FLUTE = 0, TOOL_PART_NECK, TOOL_PART_SHANK, TOOL_PART_HOLDER };
#define TOOL_MAX_SEGS (3 + TOOL_MAX_HOLDER)
typedef struct {
    double z0, z1, r0, r1;
    int part;          /* TOOL_PART_* */
} tool_seg_t;

typedef struct {
    char path[1024];
    int n;
    tool_t *t;         /* owned */
} tool_lib_t;

/* Parse a library from text; `name` is used in messages ("shop.tools:7: ..."). */
int tools_parse(const char *text, const char *name, tool_lib_t *lib);
int tools_read(const char *path, tool_lib_t *lib);
void tools_free(tool_lib_t *lib);

/* The library tool of `type` whose radius is nearest to radius_mm, within tol_mm; among tools of
 * that same diameter the one with the shortest stick-out (the most rigid assembly), then the
 * first in the file. Its index, or CNC_EINVAL with a message naming `what` (e.g.
 * "operation 3") and the radius. */
int tools_match(const tool_lib_t *lib, tool_type_t type, double radius_mm, double tol_mm,
                const char *what);
/* The index of the library tool numbered `number` (its T number), or -1. */
int tools_find(const tool_lib_t *lib, int number);

/* A LinuxCNC tool table ("T1 P1 D6.000000 Z+50.000000 ;name") for tools[0..n), lengths in
 * mm, or in inches when `inch` (Debian 12's rs274 reads tables in inches). */
int tools_write_tbl(FILE *f, const tool_t *tools, int n, int inch);
/* The same, written atomically to `path`. */
int tools_save_tbl(const char *path, const tool_t *tools, int n, int inch);

const char *tools_type_name(tool_type_t t);
const char *tools_part_name(int part);  /* "flutes", "neck", "shank", "holder" */

/* Fill the assembly columns the file did not give (docs/posts.md "Tool assemblies"): flute
 * length 3×D (drills: 5×D + tip) capped to the stick-out, shank = D (mills under 6 mm: a 6 mm
 * shank, DIN 6535), the ER holder that takes the shank, stick-out = length − holder, point angle
 * 118° (drills) or 180°; then check the assembly is physically possible. CNC_EINVAL naming the
 * tool (and file line) otherwise. */
int tools_default_assembly(tool_t *t);

/* Parse one key=value assembly token into t (flute=, neck=DxREACH, shank=, holder=NAME or
 * D[-D2]xL[,...], point=). 1: it was one, 0: not a key=value token (part of the name),
 * CNC_EFORMAT: a bad value (message names `what`, e.g. "shop.tools:7"). */
int tools_parse_assembly_token(tool_t *t, const char *tok, const char *what);
/* The assembly as key=value tokens (what tools_parse_assembly_token reads back), for the
 * program header's tool list; returns the length written (truncated to n like snprintf). */
int tools_format_assembly(const tool_t *t, char *buf, size_t n);

/* The outline (at most TOOL_MAX_SEGS segments); returns the count. */
int tools_profile(const tool_t *t, tool_seg_t seg[TOOL_MAX_SEGS]);
/* The assembly's radius at height z above the tip (0 <= z <= length; the largest radius where
 * two segments meet); 0 above the gauge line (the spindle is the machine's). */
double tools_radius_at(const tool_t *t, double z);
/* The largest radius of the assembly anywhere between z0 and z1 above the tip. */
double tools_max_radius(const tool_t *t, double z0, double z1);
/* How deep below a surface the tool can cut at a spot where the material around it is open for
 * radius `clear_r` (a pocket or a hole of that radius): the height above the tip of the first
 * part of the assembly wider than clear_r (flutes excluded: they cut). For a wide-open spot,
 * the stick-out; cutting engagement is bounded by flute_len separately. */
double tools_reach_within(const tool_t *t, double clear_r);
/* Drills: the length of the conical tip, 0.5 D / tan(point/2) (0 for a flat tool). */
double tools_tip_len(const tool_t *t);

/* ---- the machine file (src/workcell/machfile.c) -------------------------------------------
 * The machine file: kinematics and limits of a 3+2 machine (docs/posts.md
 * "Machine files", "Kinematics", "Workholding"). The default is a table-table A/C trunnion: the A
 * trunnion tilts about machine X and carries a C rotary table turning about machine Z.
 *
 * Rotary slots. The machine's two rotary axes live in slots 0 (MF_A) and 1 (MF_B) of has_axis,
 * sign and lim and of the programs' p[3], p[4], in letter order: A/B, A/C or B/C (rot_letter);
 * slot k turns about machine axis rot_about[k] (0 X, 1 Y, 2 Z). A 4-axis machine has one slot
 * missing (has_axis 0, limits 0..0): XYZA and XYZB use the A/B slots, XYZC the A/C ones.
 *
 * Table rotation. With slot commands s0, s1 (degrees) the WORKPIECE is turned, right-handed, by
 * -sign[k] * s_k about machine axis rot_about[k] (sign +1 is RS274's convention for a table axis:
 * a positive command turns the work the other way round, so that the tool moves positively
 * relative to it). The carrier's rotation is applied last: with order_ab = 1 (`order AB`, `AC`,
 * `BC`: slot 0 carries slot 1) Rt = R0 · R1; with order_ab = 0 (`BA`, `CA`, `CB`) Rt = R1 · R0.
 * Both turn about the pivot point.
 */

enum { MF_X = 0, MF_Y, MF_Z, MF_A, MF_B, MF_AXES };

/* The limits of a rotary axis written `continuous` (it turns without end): any angle reaches. */
#define MF_CONTINUOUS 1e9

/* Workholding (docs/posts.md "Workholding"): how the stock is held on the table in a set-up.
 * Geometry in the set-up frame: origin at the stock's centre, z up, table angles 0; the stock's
 * bottom is at z = -stock_half[2].
 *  - vise (default): two jaws grip the bottom `grip_depth` mm of the stock across Y (each jaw
 *    `jaw_thickness` thick, `jaw_width` long along X, its top `grip_depth` above the stock's
 *    bottom); the vise body fills the space from the stock's bottom down `vise_height` mm to the
 *    table; the tool must stay above the jaws' top inside the grip;
 *  - plate: the stock sits (bolted) on a fixture plate `plate_height` thick, `plate_margin` mm
 *    wider than the stock on every side; nothing is gripped;
 *  - none: the stock floats (the old model): no keep-out at all, not even the table.
 * The table (a C table of `table_diameter`) is below the vise or plate. */
typedef enum { MF_FIX_VISE = 0, MF_FIX_PLATE = 1, MF_FIX_NONE = 2 } mf_fixture_kind_t;

typedef struct {
    mf_fixture_kind_t kind;
    double jaw_width, jaw_height, jaw_thickness, grip_depth, vise_height;
    double plate_height, plate_margin;
    double table_diameter, table_thickness;
} mf_fixture_t;

/* A keep-out solid in the set-up frame: an axis-aligned box, or a cylinder about z (centre at
 * x = y = 0, radius r) from lo[2] to hi[2]. */
enum { MF_SOLID_BOX = 0, MF_SOLID_CYL = 1 };
enum { MF_KEEP_FIXTURE = 0, MF_KEEP_TABLE = 1 };
typedef struct {
    int shape;   /* MF_SOLID_* */
    int what;    /* MF_KEEP_*: a jaw / the vise body / the plate, or the table */
    double lo[3], hi[3];
    double r;    /* cylinders */
    char name[24];
} mf_solid_t;
#define MF_MAX_SOLIDS 8

typedef struct {
    char name[64];
    char path[1024];
    int order_ab;            /* 1: slot 0 carries slot 1 (Rt = R0·R1); 0: slot 1 carries slot 0 */
    int has_axis[MF_AXES];   /* rotary slots present (X, Y, Z always 1) */
    double sign[2];          /* the slots' a_sign / b_sign / c_sign: ±1 */
    int pivot_at_part;       /* 1: the axes meet at the part centre (pivot ignored) */
    double pivot[3];         /* pivot, mm, relative to the work zero at A = B = 0 */
    double lim[MF_AXES][2];  /* travel limits: X, Y, Z in mm relative to the work zero; the rotary
                                slots in degrees (±MF_CONTINUOUS: continuous) */
    double rapid_xyz;        /* linear rapid rate, mm/min */
    double rapid_ab;         /* rotary rapid rate, deg/min */
    double link_feed;        /* G1 feed through cleared space at depth, mm/min (0: the cutting
                                feed); at most rapid_xyz */
    double tool_change_s;    /* time of one tool change, s */
    double spindle_max_rpm;  /* the spindle's top speed, rev/min (materials_cut_data stays below) */
    double index_s;          /* extra time of one index (unclamp, settle, clamp), s */
    double clearance_mm;     /* margin above the sphere the stock and its workholding sweep */
    double rapid_clear_mm;   /* margin above the stock top for rapids */
    /* Rotary axes: slot 0 (MF_A) and slot 1 (MF_B) of every rotary array above and of the
     * programs' p[3], p[4] hold the machine's two rotary axes, named rot_letter[] ('A','C' by
     * default, an A/C trunnion; 'A','B' on an A/B one, 'B','C' on a B/C one; always in letter
     * order, a missing slot keeping its letter) turning about machine axis rot_about[] (0 X,
     * 1 Y, 2 Z; the letter's own axis); order_ab = 1: slot 0 carries slot 1 (Rt = R0 · R1). */
    char rot_letter[2];
    int rot_about[2];
    mf_fixture_t fix;        /* workholding */
    int flip_axis;           /* set-up 2: the part is turned by hand 180° about this part axis
                                (0 X, 1 Y) and clamped again on its other end */
    double spindle_nose_d;   /* the spindle nose above the gauge line (a keep-out), mm */
    double spindle_nose_len;
} machfile_t;

/* The built-in default (the same as posts/default.machine). */
void machfile_default(machfile_t *m);
int machfile_parse(const char *text, const char *name, machfile_t *m);
int machfile_read(const char *path, machfile_t *m);

/* The table rotation Rt (row-major) for slot commands s0, s1 (degrees; A, B on an A/B machine,
 * A, C on an A/C one, B, C on a B/C one). */
void machfile_table_rotation(const machfile_t *m, double a_deg, double b_deg, double Rt[9]);

/* Solve the 3+2 index for a plan rotation R (q = R p): slot angles ab[] (degrees, within the
 * limits, of the in-limit solutions the one nearest 0, 0) that bring the operation's tool axis
 * R^T e_z onto the spindle, and phi (radians), the remaining rotation about the tool axis:
 * Rt = Rz(phi) · R, so the machine-frame path is Rz(phi) applied to the plan's path. Returns 0,
 * or CNC_EINVAL when no solution is within the limits (the message names the needed angles with
 * the machine's letters, and its limits); ab[] then holds the nearest out-of-limit solution. */
int machfile_solve_index(const machfile_t *m, const double R[9], double ab[2], double *phi);

/* 1 when the tool direction d (set-up frame, from the part towards the spindle: d = R^T e_z, the
 * third row of a plan rotation R; need not be unit) can be indexed within the limits, ab[]
 * receiving the slot angles machfile_solve_index would choose; else 0 (ab[] then holds the
 * nearest out-of-limit solution). Sets no error message. */
int machfile_reachable(const machfile_t *m, const double d[3], double ab[2]);

/* Which set-up machines tool direction d (part frame): 1 when it is reachable as the part is
 * first clamped; 2 when it is not but is after the set-up-2 hand flip (d' = Rs d with
 * machfile_setup_rotation(m, 2, Rs)); 0 when neither. On the default A/C trunnion (A ±120) the
 * bottom face (d = -Z, needing A = ±180) goes to set-up 2. */
int machfile_setup_for(const machfile_t *m, const double d[3]);

/* The keep-out solids of one set-up for a stock of half-extents stock_half (mm): fixture parts
 * and the table, in the set-up frame (mf_fixture_t). Returns the count (<= MF_MAX_SOLIDS). */
int machfile_keepout(const machfile_t *m, const double stock_half[3], mf_solid_t *solid);

/* How deep the vise grips a stock of half-extents stock_half (mm): grip_depth, but at most half
 * the stock's height (a thin plate on parallels); 0 on a plate or with no fixture. */
double machfile_grip(const machfile_t *m, const double stock_half[3]);
/* The lowest z (set-up frame, mm) a tool tip may reach in a set-up: the jaws' top for a vise
 * (stock bottom + machfile_grip), the stock's bottom on a plate or with no fixture. */
double machfile_floor_z(const machfile_t *m, const double stock_half[3]);

/* Set-up rotation Rs (row-major, part frame -> set-up frame): identity for set-up 1; for set-up
 * 2 the hand flip, 180° about flip_axis. */
void machfile_setup_rotation(const machfile_t *m, int setup, double Rs[9]);

/* ---- cutting data (src/workcell/materials.c) ----------------------------------------------
 * The material table (docs/tools.md "Feeds and speeds from a material"; posts/materials.tbl):
 * per work material, tool material (carbide, HSS) and tool kind (mill, drill) a cutting speed
 * vc, an axial depth of cut per diameter, and a chip load per tooth at each of the table's
 * diameters:
 *
 *   diameters  2      3      6      10     16     25
 *   # material      tool     kind   vc    ap/D   fz (mm/tooth) at each diameter
 *   aluminium-6061  carbide  mill   300   0.5    0.012  0.018  0.035  0.055  0.080  0.100
 *
 * Every number is checked against what is physically possible; errors name the file and line. */
#define MAT_MAX_D 16
#define MAT_NAME 32

typedef struct {
    char name[MAT_NAME];
    int tool_mat;           /* TOOL_MAT_* */
    tool_type_t kind;
    double vc;              /* cutting speed, m/min */
    double ap_d;            /* axial depth of cut / diameter (mills) */
    double fz[MAT_MAX_D];   /* chip load per tooth at diameters[k], mm */
    int line;
} mat_row_t;

typedef struct {
    char path[1024];
    int n_d;
    double d[MAT_MAX_D];    /* the diameters, mm, increasing */
    int n;
    mat_row_t *row;         /* owned */
} mat_table_t;

int materials_parse(const char *text, const char *name, mat_table_t *mt);
int materials_read(const char *path, mat_table_t *mt);
void materials_free(mat_table_t *mt);

/* What one tool gets in one material (materials_cut_data). */
typedef struct {
    double vc;         /* the table's cutting speed, m/min */
    double rpm;        /* 1000 vc / (pi D), at most the spindle's top speed */
    int rpm_limited;   /* 1: the spindle's limit lowered it (and with it the feed) */
    double fz;         /* the table's chip load at D (linear between its diameters) */
    double thinning;   /* the radial chip-thinning factor applied to fz (1: none) */
    double feed;       /* fz x thinning x flutes x rpm, mm/min */
    double entry_feed; /* fz x flutes x rpm: a full-width cut (ramps) */
    double plunge;     /* mills: half the full-width feed; drills: the drilling feed */
    double max_doc;    /* mills: min(ap/D x D, the tool's max_doc); drills: the tool's peck */
} cut_data_t;

/* The radial chip-thinning factor for a radial engagement ae of a cutter of diameter D: below
 * half the diameter the chip is thinner than the feed per tooth, h = fz 2 sqrt(ae (D - ae)) / D,
 * so fz is raised by D / (2 sqrt(ae (D - ae))) to keep the table's chip (1 at ae >= D/2). */
double materials_thinning(double ae_over_d);

/* The cutting data of tool t in `material` on machine m at radial engagement ae_over_d (a
 * fraction of the diameter, 0.05..1; 1: a full-width slot). CNC_EINVAL naming the material
 * (and the table's materials) when the table has no row for it with t's tool material and
 * kind. */
int materials_cut_data(const mat_table_t *mt, const char *material, const tool_t *t,
                       const machfile_t *m, double ae_over_d, cut_data_t *cd);

/* Replace every tool's feed, plunge, rpm and max_doc (and entry_feed) in lib by its cutting
 * data, except a tool marked `feeds=fixed`. */
int materials_apply(const mat_table_t *mt, const char *material, const machfile_t *m,
                    double ae_over_d, tool_lib_t *lib);

/* ---- the set-up frame (src/workcell/frame.c) ----------------------------------------------
 * Where the stock sits in the work frame at table angles 0: the part (= stock) centre c0, the
 * rotary pivot, and the stock's size. The work frame's origin is the work zero (G54/G55), given
 * relative to the stock's top centre (docs/posts.md `--work-zero`, default 0,0,0, so c0 is H/2
 * below it). The post (canon) and the simulator both place the stock with it, so "retracted"
 * and "clear of the stock" mean the same to both. */
typedef struct {
    double stock[3];  /* stock size, mm */
    double c0[3];     /* the part centre in the work frame, table angles 0 */
    double pivot[3];  /* the rotary pivot in the work frame (the part centre for pivot_at_part) */
} workcell_frame_t;

/* Fill f for a stock of stock_mm (each > 0) and the work zero (mm from the stock's top centre);
 * CNC_EINVAL naming a non-positive or non-finite value. */
int workcell_frame_init(workcell_frame_t *f, const machfile_t *m, const double stock_mm[3],
                        const double work_zero[3]);
/* Where the table (rotation Rt, machfile_table_rotation) puts a point x given relative to the
 * part centre: w = P + Rt (c0 + x - P). */
void workcell_frame_place(const workcell_frame_t *f, const double Rt[9], const double x[3],
                          double w[3]);
/* The index clearance: the top of the sphere about the pivot that holds the whole stock and the
 * workholding on it (jaws, vise body, plate; not the table) in every orientation, plus the
 * machine's clearance (the one "retracted" rule). */
double workcell_index_height(const workcell_frame_t *f, const machfile_t *m);
/* The rapid height for one orientation (slot angles, degrees): the turned stock's top plus the
 * machine's rapid clearance. */
double workcell_rapid_height(const workcell_frame_t *f, const machfile_t *m, double s0_deg,
                             double s1_deg);

#endif
