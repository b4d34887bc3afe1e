/* tools.c — the tool library (tools.h): parser with line-numbered errors, radius matching, and
 * the LinuxCNC tool-table writer. */
#include "tools.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "post/post_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

const char *tools_type_name(tool_type_t t) { return t == TOOL_DRILL ? "drill" : "mill"; }

void tools_free(tool_lib_t *lib)
{
    free(lib->t);
    lib->t = NULL;
    lib->n = 0;
}

/* The nine numeric columns, in file order, with the range each must lie in. */
static const struct {
    const char *name;
    double lo, hi;
} cols[] = {
    {"number", 1, 99999},       {"type", 0, 0},           {"diameter", 1e-3, 1000},
    {"length", 0, 2000},        {"flutes", 1, 64},        {"max depth of cut", 1e-3, 1000},
    {"feed", 1e-3, 1e6},        {"plunge feed", 1e-3, 1e6}, {"spindle speed", 0, 1e6},
};

int tools_parse(const char *text, const char *name, tool_lib_t *lib)
{
    memset(lib, 0, sizeof *lib);
    snprintf(lib->path, sizeof lib->path, "%s", name);
    const char *pos = text;
    char line[1024];
    int ln = 0, cap = 0;
    while (postio_next_line(&pos, line, sizeof line)) {
        ln++;
        char *tok[64];
        int nt = postio_split(line, tok, 64);
        if (nt == 0)
            continue;
        if (nt < 9) {
            tools_free(lib);
            return cnc_error_set(CNC_EFORMAT,
                                 "%s:%d: expected 9 fields (number type diameter length flutes "
                                 "max_doc feed plunge rpm), found %d",
                                 name, ln, nt);
        }
        tool_t t = {0};
        t.line = ln;
        double v[9];
        for (int c = 0; c < 9; c++) {
            if (c == 1) {
                if (!strcmp(tok[1], "mill"))
                    t.type = TOOL_MILL;
                else if (!strcmp(tok[1], "drill"))
                    t.type = TOOL_DRILL;
                else {
                    tools_free(lib);
                    return cnc_error_set(CNC_EFORMAT,
                                         "%s:%d: type: '%s' is not 'mill' or 'drill'", name, ln,
                                         tok[1]);
                }
                continue;
            }
            if (postio_num(tok[c], &v[c]) < 0 || v[c] < cols[c].lo || v[c] > cols[c].hi) {
                tools_free(lib);
                return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: '%s' is not a number in %g..%g",
                                     name, ln, cols[c].name, tok[c], cols[c].lo, cols[c].hi);
            }
            if ((c == 0 || c == 4) && v[c] != floor(v[c])) {
                tools_free(lib);
                return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: '%s' is not a whole number", name,
                                     ln, cols[c].name, tok[c]);
            }
        }
        t.number = (int)v[0];
        t.diameter = v[2];
        t.length = v[3];
        t.flutes = (int)v[4];
        t.max_doc = v[5];
        t.feed = v[6];
        t.plunge = v[7];
        t.rpm = v[8];
        size_t k = 0;
        for (int i = 9; i < nt && k + 2 < sizeof t.name; i++) {
            k += (size_t)snprintf(t.name + k, sizeof t.name - k, "%s%s", k ? " " : "", tok[i]);
            if (k >= sizeof t.name)
                k = sizeof t.name - 1;
        }
        for (int i = 0; i < lib->n; i++)
            if (lib->t[i].number == t.number) {
                int first = lib->t[i].line;
                tools_free(lib);
                return cnc_error_set(CNC_EFORMAT, "%s:%d: tool number %d already used on line %d",
                                     name, ln, t.number, first);
            }
        if (lib->n == cap) {
            int nc = cap ? 2 * cap : 16;
            tool_t *nt2 = cnc_realloc(lib->t, (size_t)nc, sizeof *nt2);
            if (!nt2) {
                tools_free(lib);
                return CNC_ENOMEM;
            }
            lib->t = nt2;
            cap = nc;
        }
        lib->t[lib->n++] = t;
    }
    if (lib->n == 0)
        return cnc_error_set(CNC_EFORMAT, "%s: no tools in the library", name);
    return 0;
}

int tools_read(const char *path, tool_lib_t *lib)
{
    char *text = NULL;
    CNC_TRY(postio_read_text(path, &text));
    int rc = tools_parse(text, path, lib);
    free(text);
    return rc;
}

int tools_match(const tool_lib_t *lib, tool_type_t type, double radius_mm, double tol_mm,
                const char *what)
{
    int best = -1;
    double bd = INFINITY, near = NAN;
    for (int i = 0; i < lib->n; i++) {
        if (lib->t[i].type != type)
            continue;
        double d = fabs(0.5 * lib->t[i].diameter - radius_mm);
        if (d < bd) {
            bd = d;
            best = i;
            near = lib->t[i].diameter;
        }
    }
    if (best < 0)
        return cnc_error_set(CNC_EINVAL, "%s: the tool library %s has no %s tools", what,
                             lib->path, tools_type_name(type));
    if (bd > tol_mm)
        return cnc_error_set(CNC_EINVAL,
                             "%s: no %s of radius %.4g mm (diameter %.4g) in %s within %g mm "
                             "(nearest: diameter %g)",
                             what, tools_type_name(type), radius_mm, 2 * radius_mm, lib->path,
                             tol_mm, near);
    return best;
}

int tools_write_tbl(FILE *f, const tool_t *tools, int n, int inch)
{
    const double k = inch ? 1 / 25.4 : 1;
    for (int i = 0; i < n; i++) {
        const tool_t *t = &tools[i];
        /* ';' comments may not hold a newline; the name has none (one line per tool). */
        if (fprintf(f, "T%d P%d D%.8f Z%+.8f ;%s %s%s%s\n", t->number, t->number,
                    t->diameter * k, t->length * k, tools_type_name(t->type),
                    inch ? "(inch)" : "(mm)", t->name[0] ? " " : "", t->name) < 0)
            return cnc_error_set(CNC_EIO, "cannot write the tool table");
    }
    return 0;
}

int tools_save_tbl(const char *path, const tool_t *tools, int n, int inch)
{
    cnc_afile_t af;
    CNC_TRY(cnc_afile_open(&af, path, "w"));
    int rc = tools_write_tbl(af.fp, tools, n, inch);
    if (rc < 0) {
        cnc_afile_abort(&af);
        return rc;
    }
    return cnc_afile_commit(&af);
}
