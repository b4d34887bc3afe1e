/* machfile.h — the machine file: kinematics and limits of a 3+2 machine (docs/posts.md
 * "Machine files"). The default is a table-table A/B trunnion: A turns the table about machine X,
 * B about machine Y.
 *
 * Table rotation. With rotary commands A, B (degrees) the WORKPIECE is turned, right-handed, by
 * alpha = -a_sign * A about X and beta = -b_sign * B about Y (sign +1 is RS274's convention for a
 * table axis: a positive command turns the work the other way round, so that the tool moves
 * positively relative to it). With `order AB` (A carries B) the table rotation is
 * Rt = Rx(alpha) · Ry(beta); with `order BA` (B carries A) Rt = Ry(beta) · Rx(alpha).
 * Both turn about the pivot point.
 */
#ifndef MACHFILE_H
#define MACHFILE_H

enum { MF_X = 0, MF_Y, MF_Z, MF_A, MF_B, MF_AXES };

typedef struct {
    char name[64];
    char path[1024];
    int order_ab;            /* 1: A carries B (Rt = Rx·Ry); 0: B carries A (Rt = Ry·Rx) */
    int has_axis[MF_AXES];   /* rotary axes present (X, Y, Z always 1) */
    double sign[2];          /* a_sign, b_sign: ±1 */
    int pivot_at_part;       /* 1: the axes meet at the part centre (pivot ignored) */
    double pivot[3];         /* pivot, mm, relative to the work zero at A = B = 0 */
    double lim[MF_AXES][2];  /* travel limits: X, Y, Z in mm relative to the work zero; A, B deg */
    double rapid_xyz;        /* linear rapid rate, mm/min */
    double rapid_ab;         /* rotary rapid rate, deg/min */
    double tool_change_s;    /* time of one tool change, s */
    double index_s;          /* extra time of one index (unclamp, settle, clamp), s */
    double clearance_mm;     /* margin above the stock's sweep sphere for indexing */
    double rapid_clear_mm;   /* margin above the stock top for rapids */
} machfile_t;

/* The built-in default (the same as posts/default.machine). */
void machfile_default(machfile_t *m);
int machfile_parse(const char *text, const char *name, machfile_t *m);
int machfile_read(const char *path, machfile_t *m);

/* The table rotation Rt for commands A, B (degrees), row-major. */
void machfile_table_rotation(const machfile_t *m, double a_deg, double b_deg, double Rt[9]);

/* Solve the 3+2 index for a plan rotation R (q = R p): table angles A, B (degrees, within the
 * limits, the solution nearest A = B = 0) that bring the operation's tool axis R^T e_z onto the
 * spindle, and phi (radians), the remaining rotation about the tool axis: Rt = Rz(phi) · R, so
 * the machine-frame path is Rz(phi) applied to the plan's path. Returns 0, or CNC_EINVAL when no
 * solution is within the limits (message names the needed angles and the limits); ab[] then
 * holds the nearest out-of-limit solution. */
int machfile_solve_index(const machfile_t *m, const double R[9], double ab[2], double *phi);

#endif
