/* tools.h — the tool library: the cutters a shop owns, one line each (docs/posts.md "Tool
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
#ifndef TOOLS_H
#define TOOLS_H

#include <stdio.h>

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
    int assembly_given;/* bit mask of the key=value columns the file gave (TOOL_GIVEN_*) */
} tool_t;

enum {
    TOOL_GIVEN_FLUTE = 1, TOOL_GIVEN_NECK = 2, TOOL_GIVEN_SHANK = 4, TOOL_GIVEN_HOLDER = 8,
    TOOL_GIVEN_POINT = 16,
};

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

#endif
