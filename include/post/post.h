/* post.h — dialects: the canonical stream (canon.h) written as G-code for one controller, driven
 * by a post file posts/<name>.post (data, not code: docs/posts.md "Post files").
 *
 * Output goes through a writer callback, so the same emitter fills a file, a memory buffer (the
 * tests) or a stream.
 */
#ifndef POST_H
#define POST_H

#include <stddef.h>
#include <stdio.h>
#include "post/canon.h"

typedef int (*post_write_fn)(void *ctx, const char *data, size_t n);
typedef struct {
    post_write_fn fn;
    void *ctx;
} post_writer_t;

/* A growable memory buffer (data is NUL-terminated, owned). */
typedef struct {
    char *data;
    size_t n, cap;
} post_buf_t;
int post_buf_write(void *ctx, const char *data, size_t n); /* ctx: post_buf_t* */
int post_file_write(void *ctx, const char *data, size_t n); /* ctx: FILE* */
void post_buf_free(post_buf_t *b);

#define POST_TXT 96

typedef struct {
    char name[64], path[1024], description[POST_TXT];
    int percent;               /* '%' first and last line */
    int program_number;        /* O number (0: none) */
    int line_numbers, line_start, line_step;
    int line_max;              /* the largest N word (line_number_max, default 99999: Fanuc's five
                                * digits; some controls take 8) */
    int line_wrap;             /* past line_max: 1 restart at line_start (default), 0 stop
                                * numbering (line_number_wrap) */
    int comment_paren;         /* 1: (...)  0: ; ... */
    int comment_upper;
    int max_line;              /* longest line (comments are cut to fit) */
    int dec_mm, dec_in, dec_angle, dec_feed;
    int rotary;                /* drives A and B */
    int canned;                /* G81/G83 (else expanded to G0/G1) */
    int arcs;                  /* G2/G3 */
    int atc;                   /* automatic tool changer: T M6 (else a manual M0 stop) */
    int tlo;                   /* G43 H after a tool change */
    int coolant;               /* M8/M9 */
    int modal;                 /* omit unchanged axis words and repeated G0/G1 */
    char safe_start[POST_TXT]; /* e.g. "G17 G90 G94 G40 G49 G80" */
    char work_offset[16];      /* "G54" */
    char work_offset_2[16];    /* set-up 2 (the part turned by hand): "G55" */
    char home_z[POST_TXT];     /* retract to the machine top, e.g. "G53 G0 Z0" */
    char tool_change[POST_TXT];/* template: {T} tool number, e.g. "T{T} M6" */
    char program_end[16];      /* "M2" or "M30" */
    char rotation[16];         /* "dwo" (transformed XYZ + G0 A B), "tilted-plane" (G0 A B, then
                                * G68.2-style plane, XYZ in the plane) or "none" */
    char euler[8];             /* the plane's Euler convention: "ZXZ" (Fanuc G68.2) or "ZYZ" */
    char tilted_plane[POST_TXT];     /* template with {X} {Y} {Z} {I} {J} {K}, "" = none */
    char tilted_plane_on[POST_TXT];  /* after the plane, e.g. "G53.1" ('|' separates lines) */
    char tilted_plane_off[POST_TXT]; /* cancel, e.g. "G69" */
} post_dialect_t;

/* The dialect named `name`: a path if it contains '/' or ends in ".post", else
 * <dir>/<name>.post for dir in `dirs` (a ':'-separated list). */
int post_dialect_find(const char *name, const char *dirs, post_dialect_t *d);
int post_dialect_parse(const char *text, const char *fname, post_dialect_t *d);
int post_dialect_read(const char *path, post_dialect_t *d);

/* Choose the rotation strategy ("dwo" or "tilted-plane", --rotation-strategy). CNC_EINVAL, with
 * a message naming the post, when it drives no rotary axes or has no tilted-plane template. */
int post_dialect_set_rotation(post_dialect_t *d, const char *strategy);

/* Euler angles (degrees) of the rotation E (row-major, columns = the plane's axes) in convention
 * conv ("ZXZ": E = Rz(I)·Rx(J)·Rz(K), each about the rotated axes; "ZYZ": Rz·Ry·Rz), with
 * I, K in (-180, 180], J in [-180, 180]: of the two equivalent triples the one with the smaller
 * |I| + |K| (K = 0 when J is 0 or 180). CNC_EINVAL for another conv. */
int post_euler_angles(const double E[9], const char *conv, double deg[3]);

typedef struct {
    const char *plan_path;
    const char *machine_name;
    const char *tools_path;
    int inch;                  /* --output-units in: G20, lengths and feeds in inches */
} post_info_t;

/* Emit the program. */
int post_emit(const post_dialect_t *d, const canon_prog_t *prog, const plan_t *plan,
              const post_info_t *info, post_writer_t *w);

/* The set-up sheet (docs/posts.md "Set-up sheet"), Markdown: per set-up the orientation, the
 * workholding, the work offset and where it is, the stock, every tool with its holder,
 * stick-out, the minimum stick-out the program needs (the deepest its tip goes below the turned
 * stock's top, canon_opinfo_t.depth, plus the machine's rapid clearance: the stick-out that
 * keeps the holder above the whole stock; a shorter one flagged), flute length and that
 * deepest tip, the set-up's cycle time and its operations (drills: the full-diameter depth
 * and the tip allowance, and whether it was clamped). d gives the work offsets' names (NULL: G54, G55); plan the source part and
 * allowance; m the fixture. post_setup_sheet writes through w; post_write_setup_sheet writes
 * `path` atomically (cnc_afile_*). */
int post_setup_sheet(const canon_prog_t *prog, const plan_t *plan, const machfile_t *m,
                     const post_dialect_t *d, post_writer_t *w);
int post_write_setup_sheet(const canon_prog_t *prog, const plan_t *plan, const machfile_t *m,
                           const post_dialect_t *d, const char *path);

/* ---- The post job: what `cncnet post` and `cncnet plan` run -------------------------------
 * A plan file (or a plan in memory) with a dialect, a machine file and a tool library into a
 * program, its tool table and its set-up sheet (and, for the tests, the rs274 motion). The
 * command line only parses options into a post_job_t and prints the post_result_t. */
typedef struct {
    const char *plan_path;    /* the plan file: read unless `plan` is given; named in the header */
    const plan_t *plan;       /* a plan in memory (NULL: read plan_path) */
    const char *post_name;    /* dialect name or .post path (NULL: "linuxcnc") */
    const char *post_dirs;    /* ':'-separated folders of NAME.post, default.machine and
                               * default.tools (cncnet's --post-dir search list) */
    const char *machine_path; /* NULL: default.machine from post_dirs, else the built-in one */
    const char *tools_path;   /* NULL: default.tools from post_dirs (required) */
    const char *program;      /* the program (required; written atomically) */
    const char *tbl;          /* tool table (NULL: program with the extension .tbl) */
    const char *sheet;        /* set-up sheet (NULL: program with the extension .setup.md) */
    const char *motion;       /* also the motion as rs274 prints it (NULL: none) */
    const char *rotation;     /* "dwo" or "tilted-plane" (NULL: the post's own) */
    int inch;                 /* G20: lengths and feeds in inches */
    int tbl_inch;             /* the tool table's units: 1 in, 0 mm, -1 the program's */
    const char *material;     /* feeds and speeds from this material's cutting data (NULL: the
                               * tool file's; docs/tools.md "Feeds and speeds from a material") */
    const char *materials_path; /* the material table (NULL: materials.tbl from post_dirs) */
    double engagement;        /* radial engagement the feeds assume, a fraction of the diameter
                               * (default 1: a full-width slot; below 0.5 the chip thins) */
    canon_opts_t opt;         /* canon_opts_default, then the options (rotary is the post's) */
} post_job_t;

typedef struct {
    char dialect[64];         /* the post's name */
    char program[4096], tbl[4096], sheet[4096]; /* the files written */
    size_t lines;             /* lines of the program */
    canon_prog_t prog;        /* the canonical program behind them (its counts: operations,
                               * index moves, tool changes, set-ups, cycle time); owned, freed by
                               * post_result_free */
    int bad_option;           /* set with CNC_EINVAL when the job's options, not its files, are
                               * wrong (no default.tools, arcs asked of a post without them, an
                               * output path too long): the command line calls that a usage error */
} post_result_t;

/* The first readable DIR/name for DIR in the ':'-separated list dirs (1, the path in out), else
 * 0: how the post, the plan and their defaults (default.machine, default.tools) are found. */
int post_find_in_dirs(const char *dirs, const char *name, char *out, size_t n);

/* post_job_t with its defaults: linuxcnc, the program's table units, canon_opts_default. */
void post_job_default(post_job_t *job);

/* Run the job: the tool table and the set-up sheet first, the program last, so a failure part-way
 * never leaves a new program beside an old table or sheet. 0, or CNC_E* (nothing of the program
 * written) with the stored message; out is filled as far as the job got, and is freed with
 * post_result_free either way. */
int post_run(const post_job_t *job, post_result_t *out);
void post_result_free(post_result_t *out);
/* ---- end of the post job ---------------------------------------------------------------- */

#endif
