/* post.c — dialect files and the G-code emitter (post.h). */
#include "post/post.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_text.h"

#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* ---- writers --------------------------------------------------------------------------- */

int post_buf_write(void *ctx, const char *data, size_t n)
{
    post_buf_t *b = ctx;
    if (b->n + n + 1 > b->cap) {
        size_t nc = b->cap ? b->cap : 4096;
        while (nc < b->n + n + 1)
            nc *= 2;
        char *d = cnc_realloc(b->data, nc, 1);
        if (!d)
            return CNC_ENOMEM;
        b->data = d;
        b->cap = nc;
    }
    memcpy(b->data + b->n, data, n);
    b->n += n;
    b->data[b->n] = 0;
    return 0;
}

int post_file_write(void *ctx, const char *data, size_t n)
{
    if (fwrite(data, 1, n, (FILE *)ctx) != n)
        return cnc_error_set(CNC_EIO, "cannot write the program");
    return 0;
}

void post_buf_free(post_buf_t *b)
{
    free(b->data);
    memset(b, 0, sizeof *b);
}

/* ---- dialect files --------------------------------------------------------------------- */

typedef enum { K_INT, K_BOOL, K_STR } ktype_t;
static const struct {
    const char *key;
    ktype_t type;
    size_t off, size;
    long lo, hi;
} keys[] = {
#define I(k, f, lo, hi) {k, K_INT, offsetof(post_dialect_t, f), 0, lo, hi}
#define B(k, f) {k, K_BOOL, offsetof(post_dialect_t, f), 0, 0, 1}
#define S(k, f) {k, K_STR, offsetof(post_dialect_t, f), sizeof(((post_dialect_t *)0)->f), 0, 0}
    S("name", name),
    S("description", description),
    B("percent", percent),
    I("program_number", program_number, 0, 99999),
    B("line_numbers", line_numbers),
    I("line_start", line_start, 0, 99999),
    I("line_step", line_step, 1, 1000),
    I("line_number_max", line_max, 1, 99999999),
    B("line_number_wrap", line_wrap),
    B("comment_upper", comment_upper),
    I("max_line", max_line, 20, 252),
    I("decimals_mm", dec_mm, 0, 6),
    I("decimals_in", dec_in, 0, 6),
    I("decimals_angle", dec_angle, 0, 6),
    I("decimals_feed", dec_feed, 0, 4),
    B("rotary", rotary),
    B("canned_cycles", canned),
    B("arcs", arcs),
    B("tool_changer", atc),
    B("tool_length_offset", tlo),
    B("coolant", coolant),
    B("modal", modal),
    S("safe_start", safe_start),
    S("work_offset", work_offset),
    S("work_offset_2", work_offset_2),
    S("home_z", home_z),
    S("tool_change", tool_change),
    S("program_end", program_end),
    S("rotation", rotation),
    S("euler", euler),
    S("tilted_plane", tilted_plane),
    S("tilted_plane_on", tilted_plane_on),
    S("tilted_plane_off", tilted_plane_off),
#undef I
#undef B
#undef S
};

static void dialect_default(post_dialect_t *d)
{
    memset(d, 0, sizeof *d);
    d->line_start = 10;
    d->line_step = 10;
    d->line_max = 99999;
    d->line_wrap = 1;
    d->comment_paren = 1;
    d->comment_upper = 1;
    d->max_line = 80;
    d->dec_mm = 3, d->dec_in = 4, d->dec_angle = 3, d->dec_feed = 0;
    d->rotary = d->canned = d->atc = d->tlo = d->coolant = 1;
    snprintf(d->safe_start, sizeof d->safe_start, "G17 G90 G94 G40 G49 G80");
    snprintf(d->work_offset, sizeof d->work_offset, "G54");
    snprintf(d->work_offset_2, sizeof d->work_offset_2, "G55");
    snprintf(d->home_z, sizeof d->home_z, "G53 G0 Z0");
    snprintf(d->tool_change, sizeof d->tool_change, "T{T} M6");
    snprintf(d->program_end, sizeof d->program_end, "M30");
    snprintf(d->rotation, sizeof d->rotation, "dwo");
    snprintf(d->euler, sizeof d->euler, "ZXZ");
    snprintf(d->tilted_plane_off, sizeof d->tilted_plane_off, "G69");
}

int post_dialect_parse(const char *text, const char *fname, post_dialect_t *d)
{
    dialect_default(d);
    snprintf(d->path, sizeof d->path, "%s", fname);
    const char *pos = text;
    char line[512];
    int ln = 0;
    while (cnc_text_next_line(&pos, line, sizeof line)) {
        ln++;
        char *s = line;
        while (isspace((unsigned char)*s))
            s++;
        if (!*s)
            continue;
        char *k = s;
        while (*s && !isspace((unsigned char)*s))
            s++;
        if (*s)
            *s++ = 0;
        while (isspace((unsigned char)*s))
            s++;
        const char *v = s;
        if (!strcmp(k, "comment_style")) {
            if (strcmp(v, "paren") && strcmp(v, "semicolon"))
                return cnc_error_set(CNC_EFORMAT, "%s:%d: comment_style: expected paren or "
                                                  "semicolon, not '%s'", fname, ln, v);
            d->comment_paren = !strcmp(v, "paren");
            continue;
        }
        size_t i;
        for (i = 0; i < sizeof keys / sizeof keys[0]; i++)
            if (!strcmp(k, keys[i].key))
                break;
        if (i == sizeof keys / sizeof keys[0])
            return cnc_error_set(CNC_EFORMAT, "%s:%d: unknown key '%s'", fname, ln, k);
        if (!*v)
            return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: missing value", fname, ln, k);
        char *dst = (char *)d + keys[i].off;
        if (keys[i].type == K_STR) {
            if (strlen(v) >= keys[i].size)
                return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: value longer than %zu characters",
                                     fname, ln, k, keys[i].size - 1);
            memcpy(dst, v, strlen(v) + 1);
        } else {
            long x;
            if (cnc_text_int(v, &x) < 0 || x < keys[i].lo || x > keys[i].hi)
                return cnc_error_set(CNC_EFORMAT, "%s:%d: %s: '%s' is not %s", fname, ln, k, v,
                                     keys[i].type == K_BOOL ? "0 or 1" : "a whole number in range");
            *(int *)dst = (int)x;
        }
    }
    if (!d->name[0])
        return cnc_error_set(CNC_EFORMAT, "%s: missing key 'name'", fname);
    if (strcmp(d->rotation, "dwo") && strcmp(d->rotation, "tilted-plane") &&
        strcmp(d->rotation, "none"))
        return cnc_error_set(CNC_EFORMAT, "%s: rotation: '%s' is not dwo, tilted-plane or none",
                             fname, d->rotation);
    if (!strcmp(d->rotation, "none"))
        d->rotary = 0;
    if (strcmp(d->euler, "ZXZ") && strcmp(d->euler, "ZYZ"))
        return cnc_error_set(CNC_EFORMAT, "%s: euler: '%s' is not ZXZ or ZYZ", fname, d->euler);
    if (d->tilted_plane[0])
        for (const char *w = "XYZIJK"; *w; w++) {
            char tag[4] = {'{', *w, '}', 0};
            if (!strstr(d->tilted_plane, tag))
                return cnc_error_set(CNC_EFORMAT, "%s: tilted_plane: the template must contain "
                                                  "{X} {Y} {Z} {I} {J} {K} (no %s)", fname, tag);
        }
    if (!strcmp(d->rotation, "tilted-plane")) {
        if (post_dialect_set_rotation(d, "tilted-plane") < 0) {
            char why[512]; /* cnc_last_error() is the buffer cnc_error_set writes */
            snprintf(why, sizeof why, "%s", cnc_last_error());
            return cnc_error_set(CNC_EFORMAT, "%s: rotation: %s", fname, why);
        }
    }
    if (!strstr(d->tool_change, "{T}"))
        return cnc_error_set(CNC_EFORMAT, "%s: tool_change: the template must contain {T}", fname);
    if (d->line_numbers && d->line_start > d->line_max)
        return cnc_error_set(CNC_EFORMAT, "%s: line_start %d is above line_number_max %d", fname,
                             d->line_start, d->line_max);
    return 0;
}

int post_dialect_set_rotation(post_dialect_t *d, const char *strategy)
{
    if (strcmp(strategy, "dwo") && strcmp(strategy, "tilted-plane"))
        return cnc_error_set(CNC_EINVAL, "rotation strategy must be dwo or tilted-plane, not '%s'",
                             strategy);
    if (!d->rotary)
        return cnc_error_set(CNC_EINVAL, "post %s drives no rotary axes, so it has no rotation "
                                         "strategy (%s)", d->name, strategy);
    if (!strcmp(strategy, "tilted-plane") && !d->tilted_plane[0])
        return cnc_error_set(CNC_EINVAL, "post %s has no tilted-plane output (its .post has no "
                                         "tilted_plane key%s): use dwo", d->name,
                             !strcmp(d->name, "linuxcnc") ? "; LinuxCNC has no G68.2" : "");
    snprintf(d->rotation, sizeof d->rotation, "%s", strategy);
    return 0;
}

int post_euler_angles(const double E[9], const char *conv, double deg[3])
{
    /* Intrinsic rotations: E = Rz(I)·Ra(J)·Rz(K), a = X (ZXZ) or Y (ZYZ). Multiplied out, the
     * third column is (sI sJ, -cI sJ, cJ) for ZXZ, (cI sJ, sI sJ, cJ) for ZYZ, and the third
     * row (sJ sK, sJ cK, cJ) resp. (-sJ cK, sJ sK, cJ). */
    const int zxz = !strcmp(conv, "ZXZ");
    if (!zxz && strcmp(conv, "ZYZ"))
        return cnc_error_set(CNC_EINVAL, "Euler convention '%s' is not ZXZ or ZYZ", conv);
    const double sj = hypot(E[2], E[5]);
    double I, J = atan2(sj, E[8]), K;
    if (sj > 1e-9) {
        I = zxz ? atan2(E[2], -E[5]) : atan2(E[5], E[2]);
        K = zxz ? atan2(E[6], E[7]) : atan2(E[7], -E[6]);
    } else {
        /* J = 0: E = Rz(I + K); J = 180: the upper-left block is [[cI, sI], [sI, -cI]] (ZXZ)
         * or [[-cI, -sI], [-sI, cI]] (ZYZ). Either way K = 0 carries no information. */
        K = 0;
        I = E[8] > 0 ? atan2(E[3], E[0]) : zxz ? atan2(E[3], E[0]) : atan2(-E[3], -E[0]);
        J = E[8] > 0 ? 0 : M_PI;
    }
    /* (I, J, K) and (I + 180, -J, K + 180) are the same rotation (Rz(180)·Ra(J)·Rz(180) =
     * Ra(-J)); write the one with the smaller turns about Z, so that a plain tilt about X reads
     * I0 J-90 K0 rather than I180 J90 K180. */
    double c[2][3] = {{I, J, K}, {I + M_PI, -J, K + M_PI}}, cost[2];
    for (int s = 0; s < 2; s++) {
        for (int i = 0; i < 3; i += 2)
            c[s][i] = -remainder(-c[s][i], 2 * M_PI); /* into (-pi, pi] */
        cost[s] = fabs(c[s][0]) + fabs(c[s][2]);
    }
    const int s = (cost[1] < cost[0] - 1e-9) ? 1 : 0;
    for (int i = 0; i < 3; i++)
        deg[i] = c[s][i] * 180 / M_PI;
    return 0;
}

int post_dialect_read(const char *path, post_dialect_t *d)
{
    char *text = NULL;
    CNC_TRY(cnc_text_read(path, &text));
    int rc = post_dialect_parse(text, path, d);
    free(text);
    return rc;
}

int post_dialect_find(const char *name, const char *dirs, post_dialect_t *d)
{
    size_t L = strlen(name);
    if (strchr(name, '/') || (L > 5 && !strcmp(name + L - 5, ".post")))
        return post_dialect_read(name, d);
    for (const char *c = name; *c; c++)
        if (!isalnum((unsigned char)*c) && *c != '_' && *c != '-')
            return cnc_error_set(CNC_EINVAL, "unknown post '%s'", name);
    const char *s = dirs ? dirs : "posts";
    char path[2048];
    while (*s) {
        const char *e = strchr(s, ':');
        size_t n = e ? (size_t)(e - s) : strlen(s);
        if (n > 0 && n < 1024) {
            snprintf(path, sizeof path, "%.*s/%s.post", (int)n, s, name);
            FILE *f = fopen(path, "r");
            if (f) {
                fclose(f);
                return post_dialect_read(path, d);
            }
        }
        s += n;
        if (*s == ':')
            s++;
    }
    return cnc_error_set(CNC_EINVAL, "unknown post '%s' (no %s.post in %s)", name, name,
                         dirs ? dirs : "posts");
}

/* ---- the emitter ----------------------------------------------------------------------- */

typedef struct {
    const post_dialect_t *d;
    post_writer_t *w;
    int inch, lineno, rc;
    int numbering;             /* N words still written (line_number_wrap 0 stops them) */
    double k;                  /* mm → output length unit */
    int have[6];               /* modal state known: x y z a b f */
    double last[6];
    int last_g;                /* 0, 1, or -1 unknown */
    int twp;                   /* rotation strategy tilted-plane */
    const canon_plane_t *pl;   /* the declared tilted plane (NULL: none, XYZ in the work frame) */
    int tool_number;           /* the loaded tool (0: none) */
} out_t;

/* The room an N word takes at the start of a line: "N" + the digits of line_max + a blank (7 for
 * N99999), 0 without line numbers. */
static int n_width(const post_dialect_t *d)
{
    if (!d->line_numbers)
        return 0;
    int k = 1;
    for (int v = d->line_max; v >= 10; v /= 10)
        k++;
    return k + 2;
}

static void emit_line(out_t *o, const char *text)
{
    if (o->rc < 0)
        return;
    char buf[512];
    int n;
    if (o->numbering && o->lineno > o->d->line_max) {
        /* past the control's largest N word: restart the sequence, or stop numbering */
        if (o->d->line_wrap)
            o->lineno = o->d->line_start;
        else
            o->numbering = 0;
    }
    if (o->numbering && text[0] != '%' && text[0] != 'O') {
        n = snprintf(buf, sizeof buf, "N%d %s\n", o->lineno, text);
        o->lineno += o->d->line_step;
    } else
        n = snprintf(buf, sizeof buf, "%s\n", text);
    if (n >= (int)sizeof buf)
        n = (int)sizeof buf - 1;
    o->rc = o->w->fn(o->w->ctx, buf, (size_t)n);
}

static void emit_comment(out_t *o, const char *text)
{
    char c[256];
    size_t k = 0;
    int room = o->d->max_line - 2 - n_width(o->d);
    for (const char *s = text; *s && k + 1 < sizeof c && (int)k < room; s++) {
        char ch = *s;
        if (ch == '(' )
            ch = '[';
        else if (ch == ')')
            ch = ']';
        else if (ch == '\n' || ch == '\r' || ch == '%' || (unsigned char)ch < 32)
            ch = ' ';
        if (o->d->comment_upper)
            ch = (char)toupper((unsigned char)ch);
        c[k++] = ch;
    }
    c[k] = 0;
    char line[320];
    if (o->d->comment_paren)
        snprintf(line, sizeof line, "(%s)", c);
    else
        snprintf(line, sizeof line, "; %s", c);
    emit_line(o, line);
}

/* A number with `dec` decimals; "-0.000" is printed as "0.000". */
static void fmtnum(char *buf, size_t n, double v, int dec)
{
    snprintf(buf, n, "%.*f", dec, v);
    int zero = 1;
    for (const char *s = buf; *s; s++)
        if (*s >= '1' && *s <= '9')
            zero = 0;
    if (zero && buf[0] == '-')
        memmove(buf, buf + 1, strlen(buf));
}

/* Append a word (X, Y, ...) when it changed (or always when the dialect is not modal). */
static void word(out_t *o, char *line, size_t n, char letter, int slot, double v, int dec)
{
    char num[64];
    fmtnum(num, sizeof num, v, dec);
    double printed = atof(num);
    if (o->d->modal && o->have[slot] && o->last[slot] == printed)
        return;
    size_t L = strlen(line);
    snprintf(line + L, n - L, " %c%s", letter, num);
    o->have[slot] = 1;
    o->last[slot] = printed;
}

static void motion(out_t *o, int g, double x, double y, double z, double f)
{
    char line[256] = "";
    int lin = o->inch ? o->d->dec_in : o->d->dec_mm;
    if (!o->d->modal || o->last_g != g)
        snprintf(line, sizeof line, "G%d", g);
    word(o, line, sizeof line, 'X', 0, x * o->k, lin);
    word(o, line, sizeof line, 'Y', 1, y * o->k, lin);
    if (!isnan(z))
        word(o, line, sizeof line, 'Z', 2, z * o->k, lin);
    if (g == 1)
        word(o, line, sizeof line, 'F', 5, f * o->k, o->d->dec_feed);
    if (!line[0])
        return; /* nothing changed */
    if (line[0] == ' ') {
        char g_line[256];
        snprintf(g_line, sizeof g_line, "G%d%s", g, line);
        if (!o->d->modal)
            memcpy(line, g_line, strlen(g_line) + 1);
        else
            memmove(line, line + 1, strlen(line));
    }
    o->last_g = g;
    emit_line(o, line);
}

static void forget_modal(out_t *o)
{
    memset(o->have, 0, sizeof o->have);
    o->last_g = -1;
}

static void emit_multi(out_t *o, const char *spec)
{
    /* '|' separates lines in a post file value ("G91 G28 Z0|G90"). */
    char buf[POST_TXT];
    snprintf(buf, sizeof buf, "%s", spec);
    for (char *s = buf, *e; s; s = e) {
        e = strchr(s, '|');
        if (e)
            *e++ = 0;
        if (*s)
            emit_line(o, s);
    }
}

/* A canned drill cycle expanded into moves, the way LinuxCNC's interpreter does it (G98 with
 * the initial level at the retract plane R, so the tool ends at R). */
static void expand_drill(out_t *o, const canon_move_t *m, double *z_now)
{
    const double x = m->p[0], y = m->p[1], r = m->r, zb = m->p[2];
    if (*z_now < r)
        motion(o, 0, x, y, r, 0);
    if (m->q > 0) {
        /* G83: feed down by q, rapid back to R, rapid down to just above the last depth. */
        const double delta = 0.254; /* LinuxCNC's G83_RAPID_DELTA: 0.010 inch */
        for (double d = r - m->q; d > zb; d -= m->q) {
            motion(o, 1, x, y, d, m->f);
            motion(o, 0, x, y, r, 0);
            motion(o, 0, x, y, d + delta, 0);
        }
    }
    motion(o, 1, x, y, zb, m->f);
    motion(o, 0, x, y, r, 0);
    *z_now = r;
}

/* An arc (G2/G3, XY plane): X, Y, I, J always written (some controllers misread modal arcs or
 * omitted centre words), never K in G17. (x0, y0) is the start, in the output frame. */
static void arc_motion(out_t *o, int dir, double x0, double y0, double x, double y, double cx,
                       double cy, double f)
{
    char line[256], i[64], j[64];
    int lin = o->inch ? o->d->dec_in : o->d->dec_mm;
    snprintf(line, sizeof line, "G%d", dir > 0 ? 3 : 2);
    o->have[0] = o->have[1] = 0;
    word(o, line, sizeof line, 'X', 0, x * o->k, lin);
    word(o, line, sizeof line, 'Y', 1, y * o->k, lin);
    fmtnum(i, sizeof i, (cx - x0) * o->k, lin);
    fmtnum(j, sizeof j, (cy - y0) * o->k, lin);
    size_t L = strlen(line);
    snprintf(line + L, sizeof line - L, " I%s J%s", i, j);
    word(o, line, sizeof line, 'F', 5, f * o->k, o->d->dec_feed);
    o->last_g = dir > 0 ? 3 : 2;
    emit_line(o, line);
}

/* Replace {c} tags in tpl by vals[k] for the letter tags[k]. */
static void subst(const char *tpl, const char *tags, char vals[][64], char *out, size_t n)
{
    size_t k = 0;
    for (const char *s = tpl; *s && k + 1 < n;) {
        const char *hit = s[0] == '{' && s[1] && s[2] == '}' ? strchr(tags, s[1]) : NULL;
        if (hit) {
            k += (size_t)snprintf(out + k, n - k, "%s", vals[hit - tags]);
            if (k >= n)
                k = n - 1;
            s += 3;
        } else
            out[k++] = *s++;
    }
    out[k] = 0;
}

static void plane_cancel(out_t *o)
{
    if (!o->pl)
        return;
    emit_multi(o, o->d->tilted_plane_off);
    o->pl = NULL;
    forget_modal(o); /* the coordinates change frame: every word must be written again */
}

static int same_plane(const canon_plane_t *a, const canon_plane_t *b)
{
    for (int i = 0; i < 9; i++)
        if (fabs(a->E[i] - b->E[i]) > 1e-12)
            return 0;
    for (int i = 0; i < 3; i++)
        if (fabs(a->origin[i] - b->origin[i]) > 1e-12 || fabs(a->d[i] - b->d[i]) > 1e-12)
            return 0;
    return fabs(a->phi - b->phi) <= 1e-12;
}

/* Declare the tilted work plane (G68.2 X Y Z I J K, then G53.1): origin in the work frame at
 * A = B = 0, Euler angles of E in the post's convention (docs/posts.md "Tilted-plane output"). */
static void plane_enter(out_t *o, const canon_plane_t *pl)
{
    if (o->pl && same_plane(o->pl, pl))
        return;
    plane_cancel(o);
    double ang[3];
    if ((o->rc = o->rc < 0 ? o->rc : post_euler_angles(pl->E, o->d->euler, ang)) < 0)
        return;
    char vals[6][64], line[2 * POST_TXT + 6 * 64];
    int lin = o->inch ? o->d->dec_in : o->d->dec_mm;
    for (int a = 0; a < 3; a++) {
        fmtnum(vals[a], sizeof vals[a], pl->origin[a] * o->k, lin);
        fmtnum(vals[3 + a], sizeof vals[3 + a], ang[a], o->d->dec_angle);
    }
    subst(o->d->tilted_plane, "XYZIJK", vals, line, sizeof line);
    emit_line(o, line);
    emit_multi(o, o->d->tilted_plane_on);
    /* The length offset follows the tool axis in the plane; Fanuc-style posts (Autodesk's)
     * re-state it after the plane, before the first move. */
    if (o->d->tlo && o->tool_number > 0) {
        snprintf(line, sizeof line, "G43 H%d", o->tool_number);
        emit_line(o, line);
    }
    o->pl = pl;
    forget_modal(o);
}

/* A work-frame point in the output frame (the declared plane's, or the work frame). */
static void out_xyz(const out_t *o, double x, double y, double z, double q[3])
{
    const double w[3] = {x, y, isnan(z) ? 0 : z};
    if (o->pl)
        canon_work_to_plane(o->pl, w, q);
    else
        memcpy(q, w, sizeof w);
    if (isnan(z))
        q[2] = NAN;
}

static char axis_letter(const canon_prog_t *p, int slot)
{
    return p->axis_letter[slot] ? p->axis_letter[slot] : "AB"[slot];
}

/* The tool's assembly (tools_format_assembly's key=value tokens) as "T<n> ASSEMBLY ..." comment
 * lines after its tool-list line, as many as the dialect's line length needs (whole tokens per
 * line). A mill's max_doc (the one the passes were planned with, after --material) follows as
 * doc=<mm>: the simulator checks the chip section against max_doc x D ("overload",
 * docs/sim.md); it is the program's, not the assembly's, so tools_format_assembly leaves it out
 * (a tool file gives it as its max_doc column). */
static void tool_assembly_lines(out_t *o, const tool_t *t)
{
    char a[512], line[600];
    int na = tools_format_assembly(t, a, sizeof a);
    if (t->type == TOOL_MILL && t->max_doc > 0 && na >= 0 && (size_t)na < sizeof a)
        snprintf(a + na, sizeof a - (size_t)na, " doc=%g", t->max_doc);
    const int room = o->d->max_line - 2 - n_width(o->d); /* as emit_comment */
    int n = snprintf(line, sizeof line, "T%d ASSEMBLY", t->number);
    const int head = n;
    for (char *s = a, *e; *s; s = e) {
        while (*s == ' ')
            s++;
        if (!*s)
            break;
        e = strchr(s, ' ');
        if (!e)
            e = s + strlen(s);
        const int L = (int)(e - s);
        if (n > head && n + 1 + L > room) {
            emit_comment(o, line);
            n = snprintf(line, sizeof line, "T%d ASSEMBLY", t->number);
        }
        if (n + 1 + L < (int)sizeof line)
            n += snprintf(line + n, sizeof line - (size_t)n, " %.*s", L, s);
    }
    if (n > head)
        emit_comment(o, line);
}

static void header(out_t *o, const canon_prog_t *p, const plan_t *plan, const post_info_t *in)
{
    char b[1200];
    emit_comment(o, "GENERATED BY CNCNET POST");
    snprintf(b, sizeof b, "POST: %s - %s", o->d->name, o->d->description);
    emit_comment(o, b);
    snprintf(b, sizeof b, "PLAN: %s", in->plan_path ? in->plan_path : "-");
    emit_comment(o, b);
    /* the plan's hash on a line of its own (never cut by max_line), which `cncnet sim --plan`
     * compares with the plan it is given (canon_plan_crc32) */
    snprintf(b, sizeof b, "PLAN CRC32 %08x", (unsigned)canon_plan_crc32(plan));
    emit_comment(o, b);
    snprintf(b, sizeof b, "SOURCE PART: %s", plan->source[0] ? plan->source : "-");
    emit_comment(o, b);
    snprintf(b, sizeof b, "MACHINE: %s", in->machine_name ? in->machine_name : "-");
    emit_comment(o, b);
    snprintf(b, sizeof b, "TOOLS FROM: %s", in->tools_path ? in->tools_path : "-");
    emit_comment(o, b);
    for (int i = 0; i < p->n_tools; i++) {
        const tool_t *t = &p->tools[i];
        snprintf(b, sizeof b, "T%d %s D%.3f L%.3f F%.0f S%.0f %s", t->number,
                 tools_type_name(t->type), t->diameter, t->length, t->feed, t->rpm, t->name);
        emit_comment(o, b);
        tool_assembly_lines(o, t);
    }
    snprintf(b, sizeof b, "STOCK: X%.3f Y%.3f Z%.3f MM", p->stock_mm[0], p->stock_mm[1],
             p->stock_mm[2]);
    emit_comment(o, b);
    char c[3][64];
    for (int a = 0; a < 3; a++)
        fmtnum(c[a], sizeof c[a], p->part_centre[a], 3);
    snprintf(b, sizeof b, "WORK ZERO: %s, PART CENTRE AT X%s Y%s Z%s MM (AT %c0 %c0)",
             o->d->work_offset, c[0], c[1], c[2], axis_letter(p, 0), axis_letter(p, 1));
    emit_comment(o, b);
    if (p->n_setups == 2) {
        snprintf(b, sizeof b, "SET-UP 2: %s, THE PART TURNED 180 DEG ABOUT %c, SAME PLACE",
                 o->d->work_offset_2, p->flip_axis == 1 ? 'Y' : 'X');
        emit_comment(o, b);
    }
    snprintf(b, sizeof b, "UNITS: %s", o->inch ? "INCH" : "MM");
    emit_comment(o, b);
    if (!o->d->rotary)
        snprintf(b, sizeof b, "ROTATION: NONE, NO ROTARY AXES");
    else if (o->twp)
        snprintf(b, sizeof b, "ROTATION: TILTED-PLANE, EULER %s, XYZ IN THE TILTED PLANE",
                 o->d->euler);
    else
        snprintf(b, sizeof b, "ROTATION: DWO, XYZ IN THE MACHINE FRAME AFTER INDEXING");
    emit_comment(o, b);
    if (p->n_arcs) {
        snprintf(b, sizeof b, "ARCS: %d G2/G3 FITTED", p->n_arcs);
        emit_comment(o, b);
    }
    snprintf(b, sizeof b, "OPERATIONS: %d, INDEX MOVES %d, TOOL CHANGES %d", p->n_ops,
             p->index_out, p->tc_out);
    emit_comment(o, b);
    snprintf(b, sizeof b, "ORIENTATIONS: %d, SNAPPED WITHIN %g DEG: %d OPERATIONS", p->n_orientations,
             p->angle_tol_deg, p->n_snapped);
    emit_comment(o, b);
    snprintf(b, sizeof b, "IN PLAN ORDER: INDEX MOVES %d, TOOL CHANGES %d", p->index_plan,
             p->tc_plan);
    emit_comment(o, b);
    if (p->n_setup_stops) {
        snprintf(b, sizeof b, "MANUAL SET-UP STOPS: %d", p->n_setup_stops);
        emit_comment(o, b);
    }
    snprintf(b, sizeof b, "ESTIMATED CYCLE TIME: %.2f MIN", p->cycle_s / 60);
    if (p->n_setups == 2) {
        size_t L = strlen(b);
        snprintf(b + L, sizeof b - L, " (SET-UP 1 %.2f, SET-UP 2 %.2f)", p->setup_cycle_s[0] / 60,
                 p->setup_cycle_s[1] / 60);
    }
    emit_comment(o, b);
}

int post_emit(const post_dialect_t *d, const canon_prog_t *p, const plan_t *plan,
              const post_info_t *in, post_writer_t *w)
{
    out_t o = {.d = d, .w = w, .inch = in->inch, .lineno = d->line_start,
               .numbering = d->line_numbers, .k = in->inch ? 1 / 25.4 : 1,
               .last_g = -1, .twp = d->rotary && !strcmp(d->rotation, "tilted-plane")};
    if (o.twp && !p->planes)
        return cnc_error_set(CNC_EINVAL, "post %s: tilted-plane output needs the operations' planes",
                             d->name);
    char b[512];
    if (d->percent)
        emit_line(&o, "%");
    if (d->program_number) {
        snprintf(b, sizeof b, "O%04d", d->program_number);
        emit_line(&o, b);
    }
    header(&o, p, plan, in);
    emit_line(&o, d->safe_start);
    emit_line(&o, o.inch ? "G20" : "G21");
    emit_line(&o, d->work_offset);
    double z_now = NAN, prev[3] = {0, 0, 0};
    for (int i = 0; i < p->n && o.rc == 0; i++) {
        const canon_move_t *cm = &p->m[i];
        canon_move_t mv = *cm; /* XYZ (and the arc centre, the drill's R) in the output frame */
        const canon_move_t *m = &mv;
        const int moves = cm->kind == CANON_TRAVERSE || cm->kind == CANON_FEED ||
                          cm->kind == CANON_ARC || cm->kind == CANON_DRILL;
        if (o.twp && moves && cm->op >= 0) {
            /* An operation's first move declares its plane; set-up moves (op < 0: the retract
             * before an index) stay in the plane they follow. */
            if (p->planes[cm->op].tilted)
                plane_enter(&o, &p->planes[cm->op]);
            else
                plane_cancel(&o);
        } else if (o.twp && (cm->kind == CANON_HOME_Z || cm->kind == CANON_INDEX ||
                             cm->kind == CANON_TOOL_CHANGE || cm->kind == CANON_STOP ||
                             cm->kind == CANON_WORK_OFFSET))
            plane_cancel(&o); /* G69 before every retract to the top, index, tool change, stop */
        if (moves) {
            double q[3];
            out_xyz(&o, cm->p[0], cm->p[1], cm->p[2], q);
            memcpy(mv.p, q, sizeof q);
            if (cm->kind == CANON_ARC) {
                out_xyz(&o, cm->c[0], cm->c[1], cm->p[2], q);
                mv.c[0] = q[0], mv.c[1] = q[1];
            }
            if (cm->kind == CANON_DRILL) {
                out_xyz(&o, cm->p[0], cm->p[1], cm->r, q);
                mv.r = q[2];
            }
        }
        switch (m->kind) {
        case CANON_COMMENT: emit_comment(&o, m->text); break;
        case CANON_TRAVERSE: motion(&o, 0, m->p[0], m->p[1], m->p[2], 0); break;
        case CANON_FEED: motion(&o, 1, m->p[0], m->p[1], m->p[2], m->f); break;
        case CANON_ARC:
            if (!d->arcs)
                return cnc_error_set(CNC_EINVAL, "post %s: this dialect takes no arcs", d->name);
            arc_motion(&o, m->dir, prev[0], prev[1], m->p[0], m->p[1], m->c[0], m->c[1], m->f);
            break;
        case CANON_HOME_Z:
            emit_multi(&o, d->home_z);
            forget_modal(&o);
            break;
        case CANON_TOOL_CHANGE: {
            const tool_t *t = &p->tools[m->tool];
            o.tool_number = t->number;
            snprintf(b, sizeof b, "T%d %s D%.3f %s", t->number, tools_type_name(t->type),
                     t->diameter, t->name);
            emit_comment(&o, b);
            if (d->atc) {
                char tn[16], out[POST_TXT + 32];
                snprintf(tn, sizeof tn, "%d", t->number);
                const char *s = d->tool_change, *at = strstr(s, "{T}");
                snprintf(out, sizeof out, "%.*s%s%s", (int)(at - s), s, tn, at + 3);
                emit_line(&o, out);
            } else {
                snprintf(b, sizeof b, "LOAD T%d %s D%.3f, THEN RESUME", t->number,
                         tools_type_name(t->type), t->diameter);
                emit_comment(&o, b);
                emit_line(&o, "M0");
            }
            if (d->tlo) {
                snprintf(b, sizeof b, "G43 H%d", t->number);
                emit_line(&o, b);
            }
            forget_modal(&o);
            break;
        }
        case CANON_SPINDLE:
            if (m->s > 0) {
                snprintf(b, sizeof b, "S%.0f M3", m->s);
                emit_line(&o, b);
            } else
                emit_line(&o, "M5");
            break;
        case CANON_COOLANT:
            if (d->coolant)
                emit_line(&o, m->on ? "M8" : "M9");
            break;
        case CANON_INDEX:
            if (!d->rotary)
                break;
            {
                char na[64], nb[64];
                fmtnum(na, sizeof na, m->p[3], d->dec_angle);
                fmtnum(nb, sizeof nb, m->p[4], d->dec_angle);
                snprintf(b, sizeof b, "G0 %c%s %c%s", axis_letter(p, 0), na, axis_letter(p, 1), nb);
                emit_line(&o, b);
                o.last_g = 0;
            }
            break;
        case CANON_DRILL:
            if (d->canned) {
                char x[64], y[64], z[64], r[64], q[64], f[64];
                int lin = o.inch ? d->dec_in : d->dec_mm;
                fmtnum(x, sizeof x, m->p[0] * o.k, lin);
                fmtnum(y, sizeof y, m->p[1] * o.k, lin);
                fmtnum(z, sizeof z, m->p[2] * o.k, lin);
                fmtnum(r, sizeof r, m->r * o.k, lin);
                fmtnum(q, sizeof q, m->q * o.k, lin);
                fmtnum(f, sizeof f, m->f * o.k, d->dec_feed);
                if (m->q > 0)
                    snprintf(b, sizeof b, "G98 G83 X%s Y%s Z%s R%s Q%s F%s", x, y, z, r, q, f);
                else
                    snprintf(b, sizeof b, "G98 G81 X%s Y%s Z%s R%s F%s", x, y, z, r, f);
                emit_line(&o, b);
                emit_line(&o, "G80");
                forget_modal(&o);
            } else {
                /* the climb to R is decided in the work frame (z_now), where it is tracked */
                double zn = isnan(z_now) || z_now >= cm->r ? INFINITY : -INFINITY;
                expand_drill(&o, m, &zn);
            }
            break;
        case CANON_DWELL:
            snprintf(b, sizeof b, "G4 P%.3f", m->s);
            emit_line(&o, b);
            break;
        case CANON_STOP:
            if (m->text && m->text[0])
                emit_comment(&o, m->text);
            emit_line(&o, "M0");
            break;
        case CANON_WORK_OFFSET:
            emit_line(&o, m->on == 2 ? d->work_offset_2 : d->work_offset);
            forget_modal(&o);
            break;
        }
        z_now = (cm->kind == CANON_DRILL) ? cm->r : cm->p[2];
        if (moves) /* the output-frame start of the next arc */
            prev[0] = m->p[0], prev[1] = m->p[1], prev[2] = cm->kind == CANON_DRILL ? m->r : m->p[2];
    }
    plane_cancel(&o);
    emit_line(&o, d->program_end);
    if (d->percent)
        emit_line(&o, "%");
    return o.rc;
}

/* ---- the set-up sheet ------------------------------------------------------------------- */

typedef struct {
    post_writer_t *w;
    int rc;
} sheet_t;

static void sh(sheet_t *s, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sh(sheet_t *s, const char *fmt, ...)
{
    if (s->rc < 0)
        return;
    char buf[2048];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (n < 0)
        return;
    if (n >= (int)sizeof buf)
        n = (int)sizeof buf - 1;
    s->rc = s->w->fn(s->w->ctx, buf, (size_t)n);
}

static void holder_text(const tool_t *t, char *buf, size_t n)
{
    if (t->holder_name[0]) {
        snprintf(buf, n, "%s (%.1f mm)", t->holder_name, t->holder_len);
        return;
    }
    size_t k = (size_t)snprintf(buf, n, "stack");
    for (int i = 0; i < t->n_holder && k < n; i++) {
        const tool_cone_t *c = &t->holder[i];
        if (c->d_bottom == c->d_top)
            k += (size_t)snprintf(buf + k, n - k, " %gx%g", c->d_bottom, c->len);
        else
            k += (size_t)snprintf(buf + k, n - k, " %g-%gx%g", c->d_bottom, c->d_top, c->len);
    }
    if (k < n)
        snprintf(buf + k, n - k, " (%.1f mm)", t->holder_len);
}

int post_setup_sheet(const canon_prog_t *p, const plan_t *plan, const machfile_t *m,
                     const post_dialect_t *d, post_writer_t *w)
{
    sheet_t s = {w, 0};
    const char *wo[2] = {d ? d->work_offset : "G54", d ? d->work_offset_2 : "G55"};
    const char ax = p->flip_axis == 1 ? 'Y' : 'X';
    const char la = axis_letter(p, 0), lb = axis_letter(p, 1);
    sh(&s, "# Set-up sheet\n\n");
    sh(&s, "| | |\n|---|---|\n");
    sh(&s, "| part | %s |\n", plan && plan->source[0] ? plan->source : "-");
    sh(&s, "| machine | %s |\n", m ? m->name : "-");
    sh(&s, "| stock | %.3f x %.3f x %.3f mm (X x Y x Z) |\n", p->stock_mm[0], p->stock_mm[1],
       p->stock_mm[2]);
    if (plan)
        sh(&s, "| part in the stock | centred, %.3f mm allowance on every side |\n",
           plan->allowance_mm);
    if (p->n_light)
        sh(&s, "| blank | squared to the stock size: %d operations take deeper light passes "
               "where only a ring of the cutter meets the modelled stock (docs/posts.md "
               "\"Light cuts\"); for an oversize blank post with `--no-light` |\n",
           p->n_light);
    if (m && m->link_feed > 0) {
        /* the program's links at depth (docs/posts.md "Links at depth"): feeds at the link feed */
        int nl = 0;
        for (int i = 0; i < p->n; i++)
            nl += p->m[i].kind == CANON_FEED && p->m[i].f >= m->link_feed;
        if (nl)
            sh(&s, "| links at depth | %d feed moves at F%.0f mm/min (the machine's `link_feed`) "
                   "through space the program has cleared inside its passes (docs/posts.md "
                   "\"Links at depth\"); a machine file with `link_feed 0` feeds them at the "
                   "cutting feed |\n",
               nl, m->link_feed);
    }
    sh(&s, "| set-ups | %d |\n", p->n_setups);
    sh(&s, "| operations | %d, %d orientations (snapped within %g deg: %d operations) |\n",
       p->n_ops, p->n_orientations, p->angle_tol_deg, p->n_snapped);
    sh(&s, "| estimated cycle time | %.2f min |\n", p->cycle_s / 60);
    for (int su = 1; su <= p->n_setups; su++) {
        sh(&s, "\n## Set-up %d of %d\n\n", su, p->n_setups);
        if (su == 1)
            sh(&s, "- **Orientation**: as drawn, top up (the stock's +Z towards the spindle).\n");
        else
            sh(&s, "- **Orientation**: turned 180 deg about the part's %c axis from set-up 1 "
                   "(the old bottom up), clamped on the other end; the program says "
                   "`(CNCNET SETUP N=2 RX=%d RY=%d RZ=0)` and stops (M0) for it.\n",
               ax, ax == 'X' ? 180 : 0, ax == 'Y' ? 180 : 0);
        if (m) {
            const mf_fixture_t *f = &m->fix;
            if (f->kind == MF_FIX_VISE)
                sh(&s, "- **Fixture**: vise, jaws %.1f mm wide and %.1f mm high (%.1f mm thick), "
                       "gripping the bottom %.1f mm of the stock across Y; the tool stays above "
                       "the jaws' top.\n",
                   f->jaw_width, f->jaw_height, f->jaw_thickness,
                   machfile_grip(m, (const double[3]){0.5 * p->stock_mm[0], 0.5 * p->stock_mm[1],
                                                      0.5 * p->stock_mm[2]}));
            else if (f->kind == MF_FIX_PLATE)
                sh(&s, "- **Fixture**: fixture plate %.1f mm thick, %.1f mm wider than the stock "
                       "on every side; the stock bolted to it.\n",
                   f->plate_height, f->plate_margin);
            else
                sh(&s, "- **Fixture**: none modelled.\n");
        }
        char c[3][32];
        for (int a = 0; a < 3; a++)
            fmtnum(c[a], sizeof c[a], p->part_centre[a], 3);
        char at[96] = "";
        if (p->work_zero[0] != 0 || p->work_zero[1] != 0 || p->work_zero[2] != 0)
            snprintf(at, sizeof at, " X%.3f Y%.3f Z%.3f mm from", p->work_zero[0],
                     p->work_zero[1], p->work_zero[2]);
        sh(&s, "- **Work offset**: %s at%s the stock's top centre%s; the part centre is at X%s "
               "Y%s Z%s mm from it at %c0 %c0.\n",
           wo[su - 1], at, su == 2 ? " as now clamped" : "", c[0], c[1], c[2], la, lb);
        sh(&s, "- **Stock**: %.3f x %.3f x %.3f mm.\n", p->stock_mm[0], p->stock_mm[1],
           p->stock_mm[2]);
        sh(&s, "- **Cycle time**: %.2f min (estimated).\n\n",
           (p->n_setups == 1 ? p->cycle_s : p->setup_cycle_s[su - 1]) / 60);
        sh(&s, "### Tools\n\n");
        /* The minimum stick-out this program needs (docs/posts.md "Set-up sheet"): the deepest
         * the tool's tip goes below the top of the stock as turned for each of its operations
         * (the rapid plane's stock top, workcell_rapid_height less its clearance; a drill's
         * programmed tip, its full-diameter depth + tip allowance) plus the machine's rapid
         * clearance as the margin the holder's nose keeps above it. With at least that much
         * below the holder, the holder clears the whole stock whatever was cut; a shorter one is
         * fine only where earlier passes cleared room for the holder, which the sheet cannot see
         * but `cncnet sim` checks (holder-collision). */
        const double margin = m ? m->rapid_clear_mm : 2.0;
        sh(&s, "| T | tool | holder | stick-out mm | minimum stick-out mm | flute length mm | "
               "deepest tip below stock top mm | holder |\n|---|---|---|---|---|---|---|---|\n");
        for (int ti = 0; ti < p->n_tools; ti++) {
            double deep = -1;
            for (int i = 0; i < p->n_ops; i++)
                if (p->ops[i].setup == su && p->ops[i].tool == ti)
                    deep = fmax(deep, p->ops[i].depth);
            if (deep < 0)
                continue;
            const tool_t *t = &p->tools[ti];
            const double need = deep + margin;
            char h[160], chk[160];
            holder_text(t, h, sizeof h);
            /* "above the stock": the whole stick-out needed is there */
            if (t->stickout + 1e-9 >= need)
                snprintf(chk, sizeof chk, "above the stock");
            else
                snprintf(chk, sizeof chk,
                         "**below the stock top: in cleared room only** (%.3f mm short; "
                         "`cncnet sim` checks the holder)",
                         need - t->stickout);
            sh(&s, "| T%d | %s D%.3f %s | %s | %.3f | %.3f | %.3f | %.3f | %s |\n", t->number,
               tools_type_name(t->type), t->diameter, t->name, h, t->stickout, need,
               t->flute_len, deep, chk);
        }
        sh(&s, "\nMinimum stick-out = the deepest tip below the turned stock's top + %.3f mm "
               "(the machine's rapid clearance).\n",
           margin);
        sh(&s, "\n### Operations (in program order)\n\n");
        sh(&s, "| # | op | type | T | orientation | depth below stock top mm | note |\n"
               "|---|---|---|---|---|---|---|\n");
        int k = 0;
        for (int ord = 0; ord < p->n_ops; ord++)
            for (int i = 0; i < p->n_ops; i++) {
                const canon_opinfo_t *o = &p->ops[i];
                if (o->order != ord || o->setup != su)
                    continue;
                char oa[32], ob[32];
                fmtnum(oa, sizeof oa, o->ab[0], 3);
                fmtnum(ob, sizeof ob, o->ab[1], 3);
                const int drill = plan && i < plan->n_ops &&
                                  plan->ops[i].type == MACHINE_OP_DRILL;
                /* Drills: the depth is the programmed tip's; the full diameter reaches tip_mm
                 * less (docs/tools.md "Drills"). */
                char note[200] = "";
                if (drill)
                    snprintf(note, sizeof note, "full diameter to %.3f, tip %.3f below it%s",
                             o->depth - o->tip_mm, o->tip_mm,
                             o->clamped == 1
                                 ? "; **tip allowance clamped at the stock's bottom / fixture top**"
                             : o->clamped == 2
                                 ? "; **the plan's depth is below the stock's bottom / fixture "
                                   "top**"
                                 : "");
                else if (o->skipped)
                    snprintf(note, sizeof note, "**skipped**: the operations before left nothing "
                                                "in its reach (docs/posts.md \"Rest-aware passes\")");
                else if (o->start < o->top - 1e-9)
                    snprintf(note, sizeof note, "passes start %.3f below the stock top, at the "
                                                "material left", o->top - o->start);
                sh(&s, "| %d | %d | %s | T%d | %c%s %c%s%s | %.3f | %s |\n", ++k, i,
                   drill ? "drill" : "mill", p->tools[o->tool].number, la, oa, lb, ob,
                   o->manual ? " (turned by hand)" : "", o->depth, note);
            }
    }
    return s.rc;
}

int post_write_setup_sheet(const canon_prog_t *prog, const plan_t *plan, const machfile_t *m,
                           const post_dialect_t *d, const char *path)
{
    post_buf_t b = {0};
    post_writer_t w = {post_buf_write, &b};
    int rc = post_setup_sheet(prog, plan, m, d, &w);
    if (rc == 0) {
        cnc_afile_t af;
        rc = cnc_afile_open(&af, path, "w");
        if (rc == 0) {
            if (b.n && fwrite(b.data, 1, b.n, af.fp) != b.n) {
                cnc_afile_abort(&af);
                rc = cnc_error_set(CNC_EIO, "%s: write failed", path);
            } else
                rc = cnc_afile_commit(&af);
        }
    }
    post_buf_free(&b);
    return rc;
}
