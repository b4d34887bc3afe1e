/* tools.h — the tool library: the cutters a shop owns, one line each (docs/posts.md "Tool
 * files"), matched to a plan's radii, and written as a LinuxCNC tool table.
 *
 *   # T  type   diam  length  flutes  max_doc  feed  plunge  rpm    name...
 *     1  mill   6     50      2       3        800   300     12000  6mm flat end mill
 *
 * All lengths in mm, feeds in mm/min, speed in rev/min. '#' starts a comment.
 */
#ifndef TOOLS_H
#define TOOLS_H

#include <stdio.h>

typedef enum { TOOL_MILL = 0, TOOL_DRILL = 1 } tool_type_t;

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
} tool_t;

typedef struct {
    char path[1024];
    int n;
    tool_t *t;         /* owned */
} tool_lib_t;

/* Parse a library from text; `name` is used in messages ("shop.tools:7: ..."). */
int tools_parse(const char *text, const char *name, tool_lib_t *lib);
int tools_read(const char *path, tool_lib_t *lib);
void tools_free(tool_lib_t *lib);

/* The library tool of `type` whose radius is nearest to radius_mm, within tol_mm; its index, or
 * CNC_EINVAL with a message naming `what` (e.g. "operation 3") and the radius. */
int tools_match(const tool_lib_t *lib, tool_type_t type, double radius_mm, double tol_mm,
                const char *what);

/* A LinuxCNC tool table ("T1 P1 D6.000000 Z+50.000000 ;name") for tools[0..n), lengths in
 * mm, or in inches when `inch` (Debian 12's rs274 reads tables in inches). */
int tools_write_tbl(FILE *f, const tool_t *tools, int n, int inch);
/* The same, written atomically to `path`. */
int tools_save_tbl(const char *path, const tool_t *tools, int n, int inch);

const char *tools_type_name(tool_type_t t);

#endif
