/* gcode.h — an RS274/NGC interpreter for the subset that our dialects emit and that common
 * hand-written and CAM programs use (docs/sim.md "Supported G-code"), grbl-style: every line is
 * read and validated whole (modal-group conflicts, repeated words, missing words, words that mean
 * nothing for the command) before it changes any state, and the first problem stops the run with
 * "file:line: message". The result is a canonical motion list in the spirit of LinuxCNC's
 * canonical machining functions (rs274 prints the same traverses, feeds and arcs: the tests
 * compare the two, cam-and-gcode-notes §1.3).
 *
 * Positions follow rs274: the tool-tip (controlled point) position in the active work frame in
 * mm, i.e. the machine position minus the work offset minus the active tool length offset, angles
 * in degrees. Canned cycles are expanded as LinuxCNC expands them (interp_cycles.cc). Only G53
 * and G28 moves depend on where the machine zero is: gcode_opts_t.machine_zero says where it
 * sits in the work frame (rs274 with an empty parameter file: the work zero itself).
 *
 * Tilted work planes (Fanuc G68.2 X Y Z I J K, Euler ZXZ: E = Rz(I)·Rx(J)·Rz(K), origin X Y Z in
 * the work frame at A = B = 0; G53.1 turns the table so the tool is normal to the plane; G69
 * cancels): program coordinates q are then the plane's, and the moves are recorded in the work
 * frame, w = P + Rt (origin + E q − P), with the table rotation Rt of the current A, B (the
 * convention of our post, canon.h canon_plane_t).
 */
#ifndef GCODE_H
#define GCODE_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include "workcell/workcell.h"

#define GCODE_MAX_LINE 256                 /* characters per line, without the newline */
#define GCODE_MAX_FILE (64L * 1024 * 1024) /* bytes per program */
#define GCODE_MAX_NUMBER 1e9               /* largest magnitude of any number word */
/* Bounds on what one program may expand to, so that a short program cannot make the reader (and
 * the simulator after it) run for minutes or take gigabytes: */
#define GCODE_MAX_PECKS 10000L       /* pecks of one G83 cycle: (R - Z) / Q, rs274's loop count */
#define GCODE_MAX_MOVES 5000000L     /* motion-list entries per program (gc_prog_t.n), about
                                        150 bytes each: ~0.75 GB at the limit */
#define GCODE_MAX_NOTES 10000        /* reader notes kept; one last note says the rest were
                                        dropped */
#define GCODE_MIN_FEED 0.1           /* mm/min: a feed below this is legal but warned about
                                        (note kind "feed"): no machine moves that slowly */
#define GCODE_LONG_MOVE_S 86400.0    /* one feed move taking longer than this (s) is warned
                                        about (note kind "feed") */
/* Rotary words: the machine file's first rotary letter (machfile_t.rot_letter[0]) goes to p[3],
 * its second to p[4]: A/B by default, A/C or B/C; with no machine (gcode_opts_t.mach NULL) A and
 * B. A rotary letter the machine does not have is refused ("C: this machine has no C axis (axes
 * A, B)"). 0 here ignores the machine file's letters (always A, B). */
#ifndef GCODE_MACH_ROT_LETTER
#define GCODE_MACH_ROT_LETTER 1
#endif

typedef enum {
    GC_TRAVERSE = 0, /* G0 (also G28/G53 G0 and the rapid parts of canned cycles) */
    GC_FEED,         /* G1 (and canned-cycle feeds) at f */
    GC_ARC,          /* G2/G3 at f: centre c[], turns (signed: + counter-clockwise), plane */
    GC_DWELL,        /* G4 / G82: s seconds */
    GC_TOOL_CHANGE,  /* M6: tool = the selected T number; dir 1: a manual change "(LOAD T5 ...)" */
    GC_SPINDLE,      /* M3/M4/M5: dir +1 cw, -1 ccw, 0 off; s rev/min */
    GC_COOLANT,      /* M8 (dir 1) / M9 (dir 0) */
    GC_STOP,         /* M0 / M1 (dir 1: optional) */
    GC_END,          /* M2 / M30 / closing % */
    GC_SETUP,        /* (CNCNET SETUP A=.. B=..): the part was turned by hand as a table at
                        a = p[3], b = p[4] would turn it (grbl dialect, post --manual-setup);
                        setup_n = 0. (CNCNET SETUP N=k RX=.. RY=.. RZ=..): set-up k, the part
                        re-clamped by hand turned by setup_rot[] relative to set-up 1 (see
                        gc_move_t.setup_rot); p[3] = p[4] = 0 */
    GC_MESSAGE,      /* (MSG,...) */
} gc_kind_t;

enum {
    GC_F_INCH = 1,    /* the program was in inches (G20) for this move */
    GC_F_MACHINE = 2, /* a G53 / G28 home move (machine coordinates) */
    GC_F_HOMEZ = 4,   /* the move ended with Z at the machine zero (fully retracted) */
    GC_F_CYCLE = 8,   /* part of an expanded canned cycle */
};

typedef struct {
    gc_kind_t kind;
    int line;        /* 1-based source line */
    int flags;       /* GC_F_* */
    double p[5];     /* end position: x y z (mm) a b (deg), tool tip in the work frame */
    double c[2];     /* arc centre in the plane's (first, second) axes, mm */
    int plane;       /* 17, 18 or 19 (rs274: XY, ZX, YZ) */
    int turns;       /* arcs: +n counter-clockwise, -n clockwise (rs274's rotation) */
    double f;        /* feed, mm/min (0: none set) */
    double s;        /* spindle speed or dwell seconds */
    int dir;         /* spindle direction, coolant on, optional stop */
    int tool;        /* tool change: tool number; every move: the tool in the spindle (-1) */
    char *text;      /* message text (owned) */
    int wcs;         /* every entry: the work offset in force, 0 = G54, 1 = G55, ... 5 = G59 */
    int setup_n;     /* GC_SETUP: the set-up number k >= 1 of the N= form; 0: the A= B= form */
    double setup_rot[3]; /* GC_SETUP with setup_n > 0: RX, RY, RZ in degrees, applied in that
                            order (X first), right-handed, about the part centre, relative to
                            set-up 1: a part point at x in set-up 1 is now at
                            c + Rz(RZ)·Ry(RY)·Rx(RX)·(x − c), c the part centre (the reader
                            records the angles; the simulator knows c) */
} gc_move_t;

typedef enum { GC_NOTE_INFO = 0, GC_NOTE_WARNING = 1, GC_NOTE_ERROR = 2 } gc_level_t;

typedef struct {
    int line;         /* 0: the whole program */
    gc_level_t level;
    char kind[24];    /* short tag: "rapid-in-material", "gouge", "limit", ... */
    char text[240];
    int has_pos;
    double pos[3];    /* where (work frame or output frame, as text says) */
    double volume;    /* mm³ (gouges, collisions) */
    double depth;     /* mm */
} gc_note_t;

typedef struct {
    const tool_t *tools;   /* the tool table for G43 H lookups (NULL: the program's own list) */
    int n_tools;
    double machine_zero[3];/* where the machine zero (G53 X0 Y0 Z0 with no tool offset) is in
                              the work frame, mm; rs274 with an empty .var file: 0 0 0 */
    const char *allow;     /* codes downgraded from errors to ignored-with-a-warning, e.g.
                              "M7,G64" (comma-separated, NULL: none) */
    long max_size;         /* bytes (0: GCODE_MAX_FILE) */
    const machfile_t *mach;/* kinematics for Fanuc tilted work planes (G68.2 / G53.1 / G69):
                              NULL refuses them */
    double pivot[3];       /* the table's pivot in the work frame at A = B = 0, mm */
    int rs274;             /* reproduce the standalone rs274's position resync after M6: the
                              line after a tool change starts from the last printed position,
                              losing a G43 given on the M6 line (saicanon reports the position
                              without the new offset). Off: the physical machine's behaviour */
    long max_moves;        /* motion-list entries per program (0: GCODE_MAX_MOVES) */
} gcode_opts_t;

typedef struct {
    char name[1024];
    int n, cap;
    gc_move_t *m;
    int n_lines;            /* lines read */
    int ended;              /* M2/M30 or a closing % was reached */
    int end_line;
    int n_notes, cap_notes;
    gc_note_t *notes;       /* warnings from reading (downgraded codes, assumptions) */
    int n_tools;            /* the program's own tool list: "(T5 mill D6.000 L55.000 ...)" */
    tool_t tools[64];
    char rot_letter[2];     /* the letters of the rotary slots p[3], p[4] it was read with ('A',
                               'B' without a machine file; 'A','C' ...) */
    int plan_crc_line;      /* the line of the first "(PLAN CRC32 1a2b3c4d)" comment (our post's
                               header: canon_plan_crc32 of the plan it was posted from), 0: none */
    uint32_t plan_crc;      /* its value */
} gc_prog_t;

void gcode_opts_default(gcode_opts_t *o);

/* Interpret a whole program held in text[0..n) (need not be NUL-terminated). `name` is used in
 * messages ("part.nc:12: ..."). On the first bad line: CNC_EFORMAT and that line's message; the
 * moves read so far stay in prog (free it either way). */
int gcode_parse(const char *text, size_t n, const char *name, const gcode_opts_t *o,
                gc_prog_t *prog);
/* The same for a file (size bounded by max_size). CNC_ENOENT / CNC_EIO / CNC_EFORMAT. */
int gcode_read(const char *path, const gcode_opts_t *o, gc_prog_t *prog);
void gcode_free(gc_prog_t *prog);

/* Append a zeroed note with its line, level and kind to a growable note list (the reader's and
 * the simulator's share it); NULL (CNC_ENOMEM recorded) if it cannot grow. */
gc_note_t *gcode_note_push(gc_note_t **notes, int *n, int *cap, int line, gc_level_t level,
                           const char *kind);
/* Append a note (message formatted with printf). CNC_ENOMEM on allocation failure. */
int gcode_note(gc_prog_t *prog, int line, gc_level_t level, const char *kind, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

/* The motion as rs274 prints it, in program units: "TRAVERSE x y z a b c", "FEED x y z a b c",
 * "ARC e1 e2 c1 c2 rot axis_end a b c" (rs274's ARC_FEED order for the plane); p[3] and p[4] go
 * to the columns of their letters (prog->rot_letter), the third rotary column is 0. */
int gcode_write_motion(FILE *f, const gc_prog_t *prog);

#endif
