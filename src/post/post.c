/* post.c — dialect files and the G-code emitter (post.h). */
#include "post.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "post/post_internal.h"

#include <ctype.h>
#include <math.h>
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
    d->comment_paren = 1;
    d->comment_upper = 1;
    d->max_line = 80;
    d->dec_mm = 3, d->dec_in = 4, d->dec_angle = 3, d->dec_feed = 0;
    d->rotary = d->canned = d->atc = d->tlo = d->coolant = 1;
    snprintf(d->safe_start, sizeof d->safe_start, "G17 G90 G94 G40 G49 G80");
    snprintf(d->work_offset, sizeof d->work_offset, "G54");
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
    while (postio_next_line(&pos, line, sizeof line)) {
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
            if (postio_int(v, &x) < 0 || x < keys[i].lo || x > keys[i].hi)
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
    CNC_TRY(postio_read_text(path, &text));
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
    double k;                  /* mm → output length unit */
    int have[6];               /* modal state known: x y z a b f */
    double last[6];
    int last_g;                /* 0, 1, or -1 unknown */
    int twp;                   /* rotation strategy tilted-plane */
    const canon_plane_t *pl;   /* the declared tilted plane (NULL: none, XYZ in the work frame) */
    int tool_number;           /* the loaded tool (0: none) */
} out_t;

static void emit_line(out_t *o, const char *text)
{
    if (o->rc < 0)
        return;
    char buf[512];
    int n;
    if (o->d->line_numbers && text[0] != '%' && text[0] != 'O') {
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
    int room = o->d->max_line - 2 - (o->d->line_numbers ? 7 : 0);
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

static void header(out_t *o, const canon_prog_t *p, const plan_t *plan, const post_info_t *in)
{
    char b[1200];
    emit_comment(o, "GENERATED BY CNCNET POST");
    snprintf(b, sizeof b, "POST: %s - %s", o->d->name, o->d->description);
    emit_comment(o, b);
    snprintf(b, sizeof b, "PLAN: %s", in->plan_path ? in->plan_path : "-");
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
    }
    snprintf(b, sizeof b, "STOCK: X%.3f Y%.3f Z%.3f MM", p->stock_mm[0], p->stock_mm[1],
             p->stock_mm[2]);
    emit_comment(o, b);
    char c[3][64];
    for (int a = 0; a < 3; a++)
        fmtnum(c[a], sizeof c[a], p->part_centre[a], 3);
    snprintf(b, sizeof b, "WORK ZERO: %s, PART CENTRE AT X%s Y%s Z%s MM (AT A0 B0)",
             o->d->work_offset, c[0], c[1], c[2]);
    emit_comment(o, b);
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
    snprintf(b, sizeof b, "IN PLAN ORDER: INDEX MOVES %d, TOOL CHANGES %d", p->index_plan,
             p->tc_plan);
    emit_comment(o, b);
    if (p->n_setup_stops) {
        snprintf(b, sizeof b, "MANUAL SET-UP STOPS: %d", p->n_setup_stops);
        emit_comment(o, b);
    }
    snprintf(b, sizeof b, "ESTIMATED CYCLE TIME: %.2f MIN", p->cycle_s / 60);
    emit_comment(o, b);
}

int post_emit(const post_dialect_t *d, const canon_prog_t *p, const plan_t *plan,
              const post_info_t *in, post_writer_t *w)
{
    out_t o = {.d = d, .w = w, .inch = in->inch, .lineno = d->line_start, .k = in->inch ? 1 / 25.4 : 1,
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
                             cm->kind == CANON_TOOL_CHANGE || cm->kind == CANON_STOP))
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
                snprintf(b, sizeof b, "G0 A%s B%s", na, nb);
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
            emit_comment(&o, m->text);
            emit_line(&o, "M0");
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
