/* machfile.h — the machine file: kinematics and limits of a 3+2 machine (docs/posts.md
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
#ifndef MACHFILE_H
#define MACHFILE_H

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
    double tool_change_s;    /* time of one tool change, s */
    double index_s;          /* extra time of one index (unclamp, settle, clamp), s */
    double clearance_mm;     /* margin above the stock's sweep sphere for indexing */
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

/* The lowest z (set-up frame, mm) a tool tip may reach in a set-up: the jaws' top for a vise
 * (stock bottom + grip depth), the stock's bottom on a plate or with no fixture. */
double machfile_floor_z(const machfile_t *m, const double stock_half[3]);

/* Set-up rotation Rs (row-major, part frame -> set-up frame): identity for set-up 1; for set-up
 * 2 the hand flip, 180° about flip_axis. */
void machfile_setup_rotation(const machfile_t *m, int setup, double Rs[9]);

#endif
