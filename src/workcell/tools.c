/* tools.c — the tool library (tools.h): parser with line-numbered errors, radius matching, and
 * the LinuxCNC tool-table writer. */
#include "workcell/workcell.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_text.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

const char *tools_type_name(tool_type_t t) { return t == TOOL_DRILL ? "drill" : "mill"; }

const char *tools_mat_name(int m) { return m == TOOL_MAT_HSS ? "hss" : "carbide"; }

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
    while (cnc_text_next_line(&pos, line, sizeof line)) {
        ln++;
        char *tok[64];
        int nt = cnc_text_split(line, tok, 64);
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
            if (cnc_text_num(tok[c], &v[c]) < 0 || v[c] < cols[c].lo || v[c] > cols[c].hi) {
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
        /* key=value assembly columns, then the name (tools.h). */
        int first_name = 9;
        char what[1100];
        snprintf(what, sizeof what, "%s:%d", name, ln);
        for (; first_name < nt; first_name++) {
            int r = tools_parse_assembly_token(&t, tok[first_name], what);
            if (r < 0) {
                tools_free(lib);
                return r;
            }
            if (r == 0)
                break;
        }
        int rc_a = tools_default_assembly(&t);
        if (rc_a < 0) {
            char msg[512];
            snprintf(msg, sizeof msg, "%s", cnc_last_error());
            tools_free(lib);
            return cnc_error_set(CNC_EFORMAT, "%s: %s", what, msg);
        }
        size_t k = 0;
        for (int i = first_name; i < nt && k + 2 < sizeof t.name; i++) {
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

/* ---- the assembly (tools.h) ---- */

const char *tools_part_name(int part)
{
    static const char *names[] = {"flutes", "neck", "shank", "holder"};
    return part >= 0 && part < 4 ? names[part] : "tool";
}

/* ER collet holders on an SK40 / BT40 taper, from catalogue figures (DIN 6499 collets, nut
 * outside diameter and height; body to the flange; the flange, 63 mm across, ends at the gauge
 * line): the smallest that takes the shank is the default. Total projection 70 mm. */
static const struct {
    const char *name;
    double max_shank, nut_d, nut_len, body_d0, body_d1, body_len;
} er[] = {
    {"ER11", 7, 19, 13, 22, 35, 42},  {"ER16", 10, 28, 18, 32, 42, 37},
    {"ER20", 13, 34, 20, 36, 45, 35}, {"ER25", 16, 42, 22, 44, 50, 33},
    {"ER32", 20, 50, 24, 50, 55, 31}, {"ER40", 26, 63, 26, 63, 63, 29},
};
#define ER_FLANGE_D 63.0
#define ER_FLANGE_LEN 15.0
#define ER_N ((int)(sizeof er / sizeof er[0]))

/* The stack of ER holder k cut to total length L (a shorter projection: the body shortens
 * first, then the flange, then the nut). */
static void er_stack(tool_t *t, int k, double L)
{
    double nut = fmin(er[k].nut_len, L);
    double fl = fmin(ER_FLANGE_LEN, L - nut);
    double body = L - nut - fl;
    t->n_holder = 0;
    t->holder[t->n_holder++] = (tool_cone_t){er[k].nut_d, er[k].nut_d, nut};
    if (body > 1e-9)
        t->holder[t->n_holder++] = (tool_cone_t){
            er[k].body_d0, er[k].body_d0 + (er[k].body_d1 - er[k].body_d0) * body / er[k].body_len,
            body};
    if (fl > 1e-9)
        t->holder[t->n_holder++] = (tool_cone_t){ER_FLANGE_D, ER_FLANGE_D, fl};
    snprintf(t->holder_name, sizeof t->holder_name, "%s", er[k].name);
}

static int er_find(const char *name)
{
    for (int k = 0; k < ER_N; k++)
        if (!strcasecmp(name, er[k].name))
            return k;
    return -1;
}

static int er_for_shank(double d)
{
    for (int k = 0; k < ER_N; k++)
        if (d <= er[k].max_shank + 1e-9)
            return k;
    return -1;
}

static int bad_val(const char *what, const char *tok, const char *msg)
{
    return cnc_error_set(CNC_EFORMAT, "%s: '%s': %s", what, tok, msg);
}

/* A length or diameter in (0, 2000] mm. */
static int len_num(const char *s, double *v)
{
    return cnc_text_num(s, v) == 0 && *v > 0 && *v <= 2000 ? 0 : -1;
}

int tools_parse_assembly_token(tool_t *t, const char *tok, const char *what)
{
    const char *eq = strchr(tok, '=');
    if (!eq || eq == tok)
        return 0;
    size_t kl = (size_t)(eq - tok);
    const char *v = eq + 1;
    char buf[256];
    if (strlen(v) >= sizeof buf)
        return bad_val(what, tok, "value too long");
    snprintf(buf, sizeof buf, "%s", v);
    double x, y;
    if (kl == 5 && !strncasecmp(tok, "flute", 5)) {
        if (len_num(buf, &x) < 0)
            return bad_val(what, tok, "flute length: expected mm in (0, 2000]");
        t->flute_len = x;
        t->assembly_given |= TOOL_GIVEN_FLUTE;
    } else if (kl == 5 && !strncasecmp(tok, "shank", 5)) {
        if (len_num(buf, &x) < 0)
            return bad_val(what, tok, "shank diameter: expected mm in (0, 2000]");
        t->shank_d = x;
        t->assembly_given |= TOOL_GIVEN_SHANK;
    } else if (kl == 5 && !strncasecmp(tok, "point", 5)) {
        if (cnc_text_num(buf, &x) < 0 || x < 60 || x > 180)
            return bad_val(what, tok, "point angle: expected degrees in 60..180");
        t->point_angle = x;
        t->assembly_given |= TOOL_GIVEN_POINT;
    } else if (kl == 4 && !strncasecmp(tok, "neck", 4)) {
        char *xp = strpbrk(buf, "xX"); /* 'X' too: upper-case program comments */
        if (!xp)
            return bad_val(what, tok, "neck: expected DIAMETERxREACH, e.g. 2.8x20");
        *xp = 0;
        if (len_num(buf, &x) < 0 || len_num(xp + 1, &y) < 0)
            return bad_val(what, tok, "neck: expected DIAMETERxREACH in mm, e.g. 2.8x20");
        t->neck_d = x;
        t->reach = y;
        t->assembly_given |= TOOL_GIVEN_NECK;
    } else if (kl == 8 && !strncasecmp(tok, "material", 8)) {
        if (!strcasecmp(buf, "carbide"))
            t->tool_mat = TOOL_MAT_CARBIDE;
        else if (!strcasecmp(buf, "hss"))
            t->tool_mat = TOOL_MAT_HSS;
        else
            return bad_val(what, tok, "material: expected carbide or hss");
        t->assembly_given |= TOOL_GIVEN_MATERIAL;
    } else if (kl == 5 && !strncasecmp(tok, "feeds", 5)) {
        if (strcasecmp(buf, "fixed"))
            return bad_val(what, tok, "feeds: expected fixed (the file's feeds win over a "
                                      "--material)");
        t->fixed_feeds = 1;
    } else if (kl == 6 && !strncasecmp(tok, "holder", 6)) {
        int k = er_find(buf);
        t->n_holder = 0;
        t->holder_name[0] = 0;
        if (k >= 0) {
            /* Named: the catalogue stack; its length follows the gauge length (default). */
            snprintf(t->holder_name, sizeof t->holder_name, "%s", er[k].name);
        } else {
            /* An explicit stack: D[-D2]xL segments, comma-separated, from the nose up. */
            char *save = NULL;
            for (char *seg = strtok_r(buf, ",", &save); seg; seg = strtok_r(NULL, ",", &save)) {
                if (t->n_holder == TOOL_MAX_HOLDER)
                    return bad_val(what, tok, "holder: at most 4 segments");
                char *xp = strpbrk(seg, "xX");
                if (!xp)
                    return bad_val(what, tok,
                                   "holder: expected ER11..ER40 or segments DxL or D1-D2xL, "
                                   "e.g. 28x18,32-42x37");
                *xp = 0;
                char *dash = strchr(seg, '-');
                double d0, d1, l;
                if (dash)
                    *dash = 0;
                if (len_num(seg, &d0) < 0 || (dash && len_num(dash + 1, &d1) < 0) ||
                    len_num(xp + 1, &l) < 0)
                    return bad_val(what, tok, "holder: a segment's diameters and length must be "
                                              "mm in (0, 2000]");
                if (!dash)
                    d1 = d0;
                t->holder[t->n_holder++] = (tool_cone_t){d0, d1, l};
            }
            if (t->n_holder == 0)
                return bad_val(what, tok, "holder: no segments");
        }
        t->assembly_given |= TOOL_GIVEN_HOLDER;
    } else {
        char key[32];
        snprintf(key, sizeof key, "%.*s", (int)(kl < 31 ? kl : 31), tok);
        return cnc_error_set(CNC_EFORMAT,
                             "%s: unknown tool column '%s' (flute, neck, shank, holder, point, "
                             "material, feeds)",
                             what, key);
    }
    return 1;
}

int tools_default_assembly(tool_t *t)
{
    const double D = t->diameter;
    const char *ty = tools_type_name(t->type);
    if (!(t->assembly_given & TOOL_GIVEN_POINT))
        t->point_angle = t->type == TOOL_DRILL ? 118 : 180;
    /* solid-carbide end mills and HSS jobber drills: what most shops use (default.tools) */
    if (!(t->assembly_given & TOOL_GIVEN_MATERIAL))
        t->tool_mat = t->type == TOOL_DRILL ? TOOL_MAT_HSS : TOOL_MAT_CARBIDE;
    if (!(t->assembly_given & TOOL_GIVEN_SHANK))
        t->shank_d = t->type == TOOL_MILL && D < 6 ? 6 : D;
    if (!(t->assembly_given & TOOL_GIVEN_FLUTE))
        t->flute_len = t->type == TOOL_DRILL ? 5 * D + tools_tip_len(t) : 3 * D;
    /* The holder: a named or default ER holder fills the projection the gauge length leaves
     * after a stick-out of the flutes plus one shank diameter (at least a third of the gauge
     * length); an explicit stack is taken as given. */
    if (t->n_holder == 0) {
        int k = t->holder_name[0] ? er_find(t->holder_name) : er_for_shank(t->shank_d);
        if (k < 0) {
            /* Larger shanks: a side-lock (Weldon) holder, shank + 20 mm across. */
            double so = fmin(t->length, fmax(t->flute_len + t->shank_d, t->length / 3));
            t->holder[0] = (tool_cone_t){t->shank_d + 20, t->shank_d + 20, t->length - so};
            t->n_holder = t->length - so > 1e-9;
            snprintf(t->holder_name, sizeof t->holder_name, "Weldon");
        } else {
            if (t->shank_d > er[k].max_shank + 1e-9)
                return cnc_error_set(CNC_EINVAL, "T%d: a %g mm shank does not fit an %s collet "
                                                 "(at most %g mm)",
                                     t->number, t->shank_d, er[k].name, er[k].max_shank);
            double so = fmin(t->length, fmax(t->flute_len + t->shank_d, t->length / 3));
            double total = er[k].nut_len + er[k].body_len + ER_FLANGE_LEN;
            /* A holder the file names keeps its catalogue projection where the gauge length
             * allows it; a defaulted one leaves the documented stick-out. */
            double L = (t->assembly_given & TOOL_GIVEN_HOLDER)
                           ? fmin(total, t->length - fmax(t->flute_len, t->reach))
                           : fmin(total, t->length - so);
            if (L > 1e-9)
                er_stack(t, k, L);
            else
                t->n_holder = 0;
        }
    }
    t->holder_len = 0;
    for (int i = 0; i < t->n_holder; i++)
        t->holder_len += t->holder[i].len;
    t->stickout = t->length - t->holder_len;
    if (!(t->assembly_given & TOOL_GIVEN_FLUTE) && t->flute_len > t->stickout)
        t->flute_len = t->stickout;
    /* Physical checks: everything below the holder must fit in the stick-out, and a holder's
     * nose must be wider than the shank it grips. */
    if (t->stickout <= 0)
        return cnc_error_set(CNC_EINVAL,
                             "T%d: the holder (%g mm) is as long as the gauge length (%g mm): "
                             "nothing sticks out",
                             t->number, t->holder_len, t->length);
    if (t->flute_len > t->stickout + 1e-9)
        return cnc_error_set(CNC_EINVAL,
                             "T%d: flute length %g mm is longer than the stick-out %g mm "
                             "(gauge length %g − holder %g)",
                             t->number, t->flute_len, t->stickout, t->length, t->holder_len);
    /* A pass cannot cut deeper than the flutes are long; and since everything wider than the
     * cutter starts at or above the flutes' top, a step-down within the flutes keeps the shank
     * and holder clear of the step above it. */
    if (t->type == TOOL_MILL && t->max_doc > t->flute_len + 1e-9)
        return cnc_error_set(CNC_EINVAL,
                             "T%d: max depth of cut %g mm is deeper than the flute length %g mm",
                             t->number, t->max_doc, t->flute_len);
    if (t->reach > 0) {
        if (t->reach < t->flute_len - 1e-9 || t->reach > t->stickout + 1e-9)
            return cnc_error_set(CNC_EINVAL,
                                 "T%d: neck reach %g mm must lie between the flute length %g and "
                                 "the stick-out %g mm",
                                 t->number, t->reach, t->flute_len, t->stickout);
        if (t->neck_d > D + 1e-9 || t->neck_d > t->shank_d + 1e-9)
            return cnc_error_set(CNC_EINVAL,
                                 "T%d: neck diameter %g mm is wider than the cutter (%g) or the "
                                 "shank (%g)",
                                 t->number, t->neck_d, D, t->shank_d);
    }
    if (t->n_holder > 0 && t->holder[0].d_bottom < t->shank_d - 1e-9)
        return cnc_error_set(CNC_EINVAL, "T%d: the holder's nose (%g mm) is narrower than the "
                                         "%s's shank (%g mm)",
                             t->number, t->holder[0].d_bottom, ty, t->shank_d);
    return 0;
}

double tools_tip_len(const tool_t *t)
{
    if (t->point_angle >= 180 - 1e-9 || t->point_angle <= 0)
        return 0;
    return 0.5 * t->diameter / tan(0.5 * t->point_angle * M_PI / 180.0);
}

int tools_profile(const tool_t *t, tool_seg_t seg[TOOL_MAX_SEGS])
{
    int n = 0;
    double z = 0, R = 0.5 * t->diameter;
    seg[n++] = (tool_seg_t){0, t->flute_len, R, R, TOOL_PART_FLUTE};
    z = t->flute_len;
    if (t->reach > z + 1e-9) {
        seg[n++] = (tool_seg_t){z, t->reach, 0.5 * t->neck_d, 0.5 * t->neck_d, TOOL_PART_NECK};
        z = t->reach;
    }
    if (t->stickout > z + 1e-9) {
        seg[n++] = (tool_seg_t){z, t->stickout, 0.5 * t->shank_d, 0.5 * t->shank_d,
                                TOOL_PART_SHANK};
        z = t->stickout;
    }
    for (int i = 0; i < t->n_holder && n < TOOL_MAX_SEGS; i++) {
        seg[n++] = (tool_seg_t){z, z + t->holder[i].len, 0.5 * t->holder[i].d_bottom,
                                0.5 * t->holder[i].d_top, TOOL_PART_HOLDER};
        z += t->holder[i].len;
    }
    return n;
}

double tools_max_radius(const tool_t *t, double z0, double z1)
{
    tool_seg_t seg[TOOL_MAX_SEGS];
    int n = tools_profile(t, seg);
    double r = 0;
    for (int i = 0; i < n; i++) {
        /* A range excludes segments that only touch its ends; a point takes both neighbours. */
        if (z1 > z0 ? (seg[i].z1 <= z0 || seg[i].z0 >= z1) : (seg[i].z1 < z0 || seg[i].z0 > z1))
            continue;
        /* A cone's radius is linear in z: the largest over the overlap is at one of its ends. */
        double a = fmax(z0, seg[i].z0), b = fmin(z1, seg[i].z1);
        double h = seg[i].z1 - seg[i].z0;
        for (int e = 0; e < 2; e++) {
            double zz = e ? b : a;
            double ri = h > 0 ? seg[i].r0 + (seg[i].r1 - seg[i].r0) * (zz - seg[i].z0) / h
                              : fmax(seg[i].r0, seg[i].r1);
            r = fmax(r, ri);
        }
    }
    return r;
}

double tools_radius_at(const tool_t *t, double z)
{
    if (z < 0 || z > t->length + 1e-9)
        return 0;
    return tools_max_radius(t, z, z);
}

double tools_reach_within(const tool_t *t, double clear_r)
{
    tool_seg_t seg[TOOL_MAX_SEGS];
    int n = tools_profile(t, seg);
    for (int i = 0; i < n; i++) {
        if (seg[i].part == TOOL_PART_FLUTE)
            continue;
        if (fmax(seg[i].r0, seg[i].r1) > clear_r + 1e-9) {
            /* The first point of this segment wider than clear_r. */
            if (seg[i].r0 > clear_r + 1e-9 || seg[i].r1 == seg[i].r0)
                return seg[i].z0;
            return seg[i].z0 + (seg[i].z1 - seg[i].z0) * (clear_r - seg[i].r0) /
                                   (seg[i].r1 - seg[i].r0);
        }
    }
    return t->length;
}

int tools_format_assembly(const tool_t *t, char *buf, size_t n)
{
    size_t k = 0;
    int w = snprintf(buf, n, "flute=%g shank=%g", t->flute_len, t->shank_d);
    k = w > 0 ? (size_t)w : 0;
    if (t->reach > 0 && k < n)
        k += (size_t)snprintf(buf + k, n - k, " neck=%gx%g", t->neck_d, t->reach);
    if (t->n_holder > 0 && k < n) {
        k += (size_t)snprintf(buf + k, n - k, " holder=");
        for (int i = 0; i < t->n_holder && k < n; i++) {
            const tool_cone_t *c = &t->holder[i];
            if (c->d_bottom == c->d_top)
                k += (size_t)snprintf(buf + k, n - k, "%s%gx%g", i ? "," : "", c->d_bottom,
                                      c->len);
            else
                k += (size_t)snprintf(buf + k, n - k, "%s%g-%gx%g", i ? "," : "", c->d_bottom,
                                      c->d_top, c->len);
        }
    }
    if (t->type == TOOL_DRILL && k < n)
        k += (size_t)snprintf(buf + k, n - k, " point=%g", t->point_angle);
    return (int)k;
}

int tools_read(const char *path, tool_lib_t *lib)
{
    char *text = NULL;
    CNC_TRY(cnc_text_read(path, &text));
    int rc = tools_parse(text, path, lib);
    free(text);
    return rc;
}

int tools_find(const tool_lib_t *lib, int number)
{
    for (int i = 0; i < lib->n; i++)
        if (lib->t[i].number == number)
            return i;
    return -1;
}

int tools_match(const tool_lib_t *lib, tool_type_t type, double radius_mm, double tol_mm,
                const char *what)
{
    int best = -1;
    double bd = INFINITY, near = NAN;
    for (int i = 0; i < lib->n; i++) {
        const tool_t *t = &lib->t[i];
        if (t->type != type)
            continue;
        double d = fabs(0.5 * t->diameter - radius_mm);
        /* the nearest radius; among tools of that same diameter (different assemblies: a
         * short end mill and a long-reach one) the shortest stick-out, the most rigid; then
         * the first in the file */
        if (d < bd || (best >= 0 && t->diameter == lib->t[best].diameter &&
                       t->stickout < lib->t[best].stickout)) {
            bd = d;
            best = i;
            near = t->diameter;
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
