/* gcode.c — the RS274/NGC interpreter (gcode.h). Each line goes through three stages, the way
 * grbl and LinuxCNC's rs274ngc do it: read (characters, comments, words, numbers), check (modal
 * groups, repeats, missing and meaningless words) and only then execute in RS274's order of
 * execution (NIST RS274NGC v3 §3.8: comments, feed mode, F, S, T, M6, spindle, coolant, dwell,
 * plane, units, cutter radius compensation, tool length offset, work offset, path control,
 * distance mode, retract mode, G28/G53, motion, stops). A refused line changes nothing. */
#include "sim/gcode.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_text.h"

#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define MM_PER_INCH 25.4

/* ---- the program and its notes --------------------------------------------------------- */

void gcode_opts_default(gcode_opts_t *o)
{
    memset(o, 0, sizeof *o);
}

void gcode_free(gc_prog_t *p)
{
    for (int i = 0; i < p->n; i++)
        free(p->m[i].text);
    free(p->m);
    free(p->notes);
    memset(p, 0, sizeof *p);
}

gc_note_t *gcode_note_push(gc_note_t **notes, int *n, int *cap, int line, gc_level_t level,
                           const char *kind)
{
    if (*n == *cap) {
        int nc = *cap ? 2 * *cap : 16;
        gc_note_t *g = cnc_realloc(*notes, (size_t)nc, sizeof *g);
        if (!g)
            return NULL;
        *notes = g;
        *cap = nc;
    }
    gc_note_t *g = &(*notes)[(*n)++];
    memset(g, 0, sizeof *g);
    g->line = line;
    g->level = level;
    snprintf(g->kind, sizeof g->kind, "%s", kind);
    return g;
}

int gcode_note(gc_prog_t *p, int line, gc_level_t level, const char *kind, const char *fmt, ...)
{
    /* A bounded list: a 64 MB program of "G43 H7" lines must not make 10 million notes. The
     * last kept note says so and takes the highest level of what it stands for. */
    if (p->n_notes >= GCODE_MAX_NOTES) {
        gc_note_t *last = &p->notes[p->n_notes - 1];
        if (level > last->level)
            last->level = level;
        return 0;
    }
    if (p->n_notes == GCODE_MAX_NOTES - 1) {
        gc_note_t *n = gcode_note_push(&p->notes, &p->n_notes, &p->cap_notes, line, level, "notes");
        if (!n)
            return CNC_ENOMEM;
        snprintf(n->text, sizeof n->text, "more than %d notes while reading; this one and the rest "
                 "are not listed (the first was a '%s')", GCODE_MAX_NOTES - 1, kind);
        return 0;
    }
    gc_note_t *n = gcode_note_push(&p->notes, &p->n_notes, &p->cap_notes, line, level, kind);
    if (!n)
        return CNC_ENOMEM;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(n->text, sizeof n->text, fmt, ap);
    va_end(ap);
    return 0;
}

/* ---- interpreter state ------------------------------------------------------------------ */

typedef struct {
    const gcode_opts_t *o;
    gc_prog_t *p;
    const char *name;
    int line;
    double pos[5];   /* program position of the controlled point: mm, deg */
    int motion;      /* modal motion code ×10 (0, 10, 20, 30, 800..830) */
    int plane;       /* 170, 180, 190 */
    int inch, incremental, retract_r;
    double tlo;      /* active tool length offset, mm */
    double feed;     /* mm/min */
    double speed;
    int tool_sel, tool_loaded;
    int have_cyc_r, have_cyc_z, have_cyc_p, have_cyc_q;
    double cyc_r, cyc_z, cyc_p, cyc_q; /* program units (as LinuxCNC keeps them) */
    int percent_open;
    int zhome;       /* Z is at the machine zero */
    int resync;      /* the previous line changed tools (gcode_opts_t.rs274) */
    int twp;         /* a tilted work plane is active (G68.2) */
    double tw_o[3], tw_E[9]; /* its origin and axes (columns) */
    double printed[5]; /* the end of the last motion pushed */
    int warned_wcs;
    int setup_seen;  /* a (CNCNET SETUP N=k ...) set-up with its own touch-off has been read */
    int warned_long; /* the line of the last long-move note */
    int wcs;         /* 0 = G54 ... 5 = G59 */
    char rot[2];     /* the letters of the rotary slots p[3], p[4] (rot_letter) */
    char rot_or[8];  /* "A or B", for messages */
    long max_moves;
    char allowed_seen[64][8];
    int n_allowed_seen;
} interp_t;

/* Numbers from the input are echoed with %.6g: never 300 digits, whatever the value.
 * num(v).s is a temporary that lives to the end of the full expression (C11 6.2.4p8), long
 * enough for the printf that takes it. */
typedef struct {
    char s[24];
} numtext_t;
static numtext_t num(double v)
{
    numtext_t t;
    snprintf(t.s, sizeof t.s, "%.6g", v);
    return t;
}

/* The letter of rotary slot k (0: p[3], 1: p[4]). Machine files name their two rotary axes A/B
 * (the default), A/C or B/C (machfile_t.rot_letter); GCODE_MACH_ROT_LETTER (gcode.h) switches
 * on reading that field. No machine, or a letter that is not A..C: A, B. */
static char rot_letter(const gcode_opts_t *o, int k)
{
#if GCODE_MACH_ROT_LETTER
    if (o->mach && o->mach->rot_letter[k] >= 'A' && o->mach->rot_letter[k] <= 'C')
        return o->mach->rot_letter[k];
#else
    (void)o;
#endif
    return "AB"[k];
}

static int fail(interp_t *s, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int fail(interp_t *s, const char *fmt, ...)
{
    char msg[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return cnc_error_set(CNC_EFORMAT, "%s:%d: %s", s->name, s->line, msg);
}

/* Plane coordinates q to the work frame with the table at the current A, B. */
static void plane_to_work(const interp_t *s, const double q[3], double w[3])
{
    double Rt[9], v[3];
    machfile_table_rotation(s->o->mach, s->pos[3], s->pos[4], Rt);
    for (int i = 0; i < 3; i++)
        v[i] = s->tw_o[i] + s->tw_E[3 * i] * q[0] + s->tw_E[3 * i + 1] * q[1] +
               s->tw_E[3 * i + 2] * q[2] - s->o->pivot[i];
    for (int i = 0; i < 3; i++)
        w[i] = s->o->pivot[i] + Rt[3 * i] * v[0] + Rt[3 * i + 1] * v[1] + Rt[3 * i + 2] * v[2];
}

/* The inverse: q = Eᵀ (Rtᵀ (w − P) + P − origin). */
static void work_to_plane(const interp_t *s, const double w[3], double q[3])
{
    double Rt[9], v[3], u[3];
    machfile_table_rotation(s->o->mach, s->pos[3], s->pos[4], Rt);
    for (int i = 0; i < 3; i++)
        v[i] = w[i] - s->o->pivot[i];
    for (int i = 0; i < 3; i++)
        u[i] = Rt[i] * v[0] + Rt[3 + i] * v[1] + Rt[6 + i] * v[2] + s->o->pivot[i] - s->tw_o[i];
    for (int i = 0; i < 3; i++)
        q[i] = s->tw_E[i] * u[0] + s->tw_E[3 + i] * u[1] + s->tw_E[6 + i] * u[2];
}

/* The most entries one line can add: a G83 cycle of GCODE_MAX_PECKS pecks (3 moves each) and
 * its approach, and at most one each of the others (message, set-up, tool changes, spindle,
 * coolant, dwell, G53.1, G28's two, a stop). */
#define LINE_MOVES (3 * GCODE_MAX_PECKS + 32)

static gc_move_t *push(interp_t *s, gc_kind_t k)
{
    gc_prog_t *p = s->p;
    if (p->n == p->cap) {
        /* do_line refuses a line that takes the list past max_moves, and one line adds at most
         * LINE_MOVES entries: the list never needs more than this */
        long most = s->max_moves + LINE_MOVES;
        long nc = p->cap ? 2L * p->cap : 1024;
        if (nc > most)
            nc = most;
        if (nc <= p->cap)
            return NULL;
        gc_move_t *m = cnc_realloc(p->m, (size_t)nc, sizeof *m);
        if (!m)
            return NULL;
        p->m = m;
        p->cap = (int)nc;
    }
    gc_move_t *m = &p->m[p->n++];
    memset(m, 0, sizeof *m);
    m->kind = k;
    m->line = s->line;
    m->flags = s->inch ? GC_F_INCH : 0;
    memcpy(m->p, s->pos, sizeof m->p);
    if (s->twp)
        plane_to_work(s, s->pos, m->p);
    if (k == GC_TRAVERSE || k == GC_FEED || k == GC_ARC)
        memcpy(s->printed, s->pos, sizeof s->printed);
    m->f = s->feed;
    m->tool = s->tool_loaded;
    m->wcs = s->wcs;
    if (s->zhome)
        m->flags |= GC_F_HOMEZ;
    return m;
}

/* A feed move of length mm (its path) at the current feed: warn when it alone would take more
 * than GCODE_LONG_MOVE_S (an arc of radius 5e8 at F100: a year), once per line; a feed below
 * GCODE_MIN_FEED was warned about where it was set. */
static int long_move(interp_t *s, double mm)
{
    if (s->feed < GCODE_MIN_FEED || s->warned_long == s->line ||
        mm / s->feed * 60 <= GCODE_LONG_MOVE_S)
        return 0;
    s->warned_long = s->line;
    return gcode_note(s->p, s->line, GC_NOTE_WARNING, "feed",
                      "this move of %s mm at %s mm/min takes %s h", num(mm).s, num(s->feed).s,
                      num(mm / s->feed / 60).s);
}

/* A straight move of the controlled point to t[]. */
static int move_to(interp_t *s, gc_kind_t k, const double t[5], int flags)
{
    if (k == GC_FEED)
        CNC_TRY(long_move(s, sqrt((t[0] - s->pos[0]) * (t[0] - s->pos[0]) +
                                  (t[1] - s->pos[1]) * (t[1] - s->pos[1]) +
                                  (t[2] - s->pos[2]) * (t[2] - s->pos[2]))));
    memcpy(s->pos, t, sizeof s->pos);
    if (flags & GC_F_HOMEZ)
        s->zhome = 1;
    gc_move_t *m = push(s, k);
    if (!m)
        return CNC_ENOMEM;
    m->flags |= flags;
    return 0;
}

/* ---- reading a line --------------------------------------------------------------------- */

enum { W_A, W_B, W_F, W_H, W_I, W_J, W_K, W_N, W_P, W_Q, W_R, W_S, W_T, W_X, W_Y, W_Z, W_COUNT };
static const char word_letters[] = "ABFHIJKNPQRSTXYZ";

#define MAX_CODES 16
#define N_GGROUPS 14
/* modal groups (RS274NGC v3 Table 4): index into block_t.g */
enum { GG_NONMODAL, GG_MOTION, GG_PLANE, GG_DIST, GG_FEEDMODE, GG_UNITS, GG_CUTTER, GG_TLO,
       GG_RETRACT, GG_WCS, GG_PATH, GG_TILT };
enum { MG_STOP, MG_TOOL, MG_SPINDLE, MG_COOLANT, N_MGROUPS };

typedef struct {
    int has[W_COUNT];
    double v[W_COUNT];
    int g[N_GGROUPS]; /* code ×10 per group, -1: none */
    int m[N_MGROUPS];
    int n_comments;
    char msg[GCODE_MAX_LINE + 1];  /* (MSG,...) text */
    int has_msg;
    int setup;
    double setup_ab[2];
    int setup_n;          /* the N= form: set-up k (0: the A= B= form) */
    double setup_rot[3];  /* its RX, RY, RZ, degrees */
    int manual_tool; /* (LOAD T5 ...): a manual tool change (our 3-axis dialects), -1 none */
} block_t;

static int g_group(int c)
{
    switch (c) {
    case 0: case 10: case 20: case 30: case 800: case 810: case 820: case 830: return GG_MOTION;
    case 170: case 180: case 190: return GG_PLANE;
    case 900: case 910: return GG_DIST;
    case 940: return GG_FEEDMODE;
    case 200: case 210: return GG_UNITS;
    case 400: return GG_CUTTER;
    case 430: case 490: return GG_TLO;
    case 980: case 990: return GG_RETRACT;
    case 540: case 550: case 560: case 570: case 580: case 590: return GG_WCS;
    case 610: case 640: return GG_PATH;
    case 40: case 280: case 530: case 531: return GG_NONMODAL;
    case 682: case 690: return GG_TILT;
    default: return -1;
    }
}

static int m_group(int c)
{
    switch (c) {
    case 0: case 1: case 2: case 30: return MG_STOP;
    case 6: return MG_TOOL;
    case 3: case 4: case 5: return MG_SPINDLE;
    case 8: case 9: return MG_COOLANT;
    default: return -1;
    }
}

static void code_name(char letter, int c10, char *buf, size_t n)
{
    if (letter == 'G' && c10 % 10)
        snprintf(buf, n, "G%d.%d", c10 / 10, c10 % 10);
    else
        snprintf(buf, n, "%c%d", letter, letter == 'G' ? c10 / 10 : c10);
}

/* Is code (e.g. "M7", "G64") in the --allow list? */
static int allowed(const interp_t *s, const char *code)
{
    const char *a = s->o->allow;
    if (!a)
        return 0;
    size_t n = strlen(code);
    while (*a) {
        const char *e = strchr(a, ',');
        size_t len = e ? (size_t)(e - a) : strlen(a);
        if (len == n) {
            size_t i = 0;
            while (i < n && toupper((unsigned char)a[i]) == code[i])
                i++;
            if (i == n)
                return 1;
        }
        if (!e)
            break;
        a = e + 1;
    }
    return 0;
}

static int note_allowed(interp_t *s, const char *code)
{
    for (int i = 0; i < s->n_allowed_seen; i++)
        if (strcmp(s->allowed_seen[i], code) == 0)
            return 0;
    if (s->n_allowed_seen < 64)
        snprintf(s->allowed_seen[s->n_allowed_seen++], 8, "%s", code);
    return gcode_note(s->p, s->line, GC_NOTE_WARNING, "ignored-code",
                      "%s is not supported; ignored as --allow asks (first seen here)", code);
}

/* Our set-up comment, after "CNCNET SETUP": KEY=value words separated by blanks, in any order,
 * each once. Two forms:
 *   A=<deg> B=<deg>                     the part turned by hand as the table at A, B would turn
 *                                       it (post --manual-setup)
 *   N=<k> RX=<deg> RY=<deg> RZ=<deg>    set-up k: the part re-clamped by hand, turned by RX, RY,
 *                                       RZ (X first, right-handed, about the part centre)
 *                                       relative to set-up 1
 * Angles within ±3600°, k in 1..999. */
static int setup_comment(interp_t *s, block_t *b, const char *t)
{
    static const char *const keys[6] = {"A", "B", "N", "RX", "RY", "RZ"};
    static const char *const forms =
        "expected (CNCNET SETUP A=<deg> B=<deg>) or (CNCNET SETUP N=<k> RX=<deg> RY=<deg> RZ=<deg>)";
    double v[6] = {0};
    int seen[6] = {0};
    const char *q = t;
    for (;;) {
        while (*q == ' ' || *q == '\t')
            q++;
        if (!*q)
            break;
        size_t kl = 0;
        while (isalpha((unsigned char)q[kl]))
            kl++;
        int ki = -1;
        for (int i = 0; i < 6; i++)
            if (strlen(keys[i]) == kl && strncasecmp(q, keys[i], kl) == 0)
                ki = i;
        if (ki < 0 || q[kl] != '=')
            return fail(s, "bad set-up comment near '%.12s': %s", q, forms);
        if (seen[ki])
            return fail(s, "set-up comment with %s= twice", keys[ki]);
        char *end;
        double x = strtod(q + kl + 1, &end);
        if (end == q + kl + 1 || (*end && *end != ' ' && *end != '\t'))
            return fail(s, "bad number after %s= in a set-up comment: %s", keys[ki], forms);
        if (!isfinite(x) || (ki != 2 && fabs(x) > 3600))
            return fail(s, "set-up comment %s=%s is out of range (at most 3600 in magnitude)",
                        keys[ki], num(x).s);
        seen[ki] = 1;
        v[ki] = x;
        q = end;
    }
    const int old = seen[0] || seen[1], nf = seen[2] || seen[3] || seen[4] || seen[5];
    if (old && nf)
        return fail(s, "set-up comment mixes A=/B= with N=/RX=/RY=/RZ=: %s", forms);
    if (!(old ? seen[0] && seen[1] : seen[2] && seen[3] && seen[4] && seen[5]))
        return fail(s, "incomplete set-up comment: %s", forms);
    if (nf && (v[2] < 1 || v[2] > 999 || v[2] != floor(v[2])))
        return fail(s, "set-up comment N=%s: the set-up number must be a whole number 1..999",
                    num(v[2]).s);
    if (b->setup)
        return fail(s, "two set-up comments on one line");
    b->setup = 1;
    b->setup_ab[0] = v[0], b->setup_ab[1] = v[1];
    b->setup_n = nf ? (int)v[2] : 0;
    for (int i = 0; i < 3; i++)
        b->setup_rot[i] = v[3 + i];
    return 0;
}

/* The post's "doc=<mm>" among a tool's ASSEMBLY tokens: the max_doc its passes were planned
 * with, which the simulator's overload check compares the chip section with (docs/sim.md
 * "Overloads"). 1: it was one, 0: another token, CNC_EFORMAT: a bad value. The range is the tool
 * file's max_doc column's: a depth of cut under a micron or over a metre is no tool's (one deeper
 * than the flutes are long is found with the assembly, sim.c). */
static int header_doc(tool_t *tl, const char *tok, const char *what)
{
    if (strncasecmp(tok, "doc=", 4) != 0)
        return 0;
    double v;
    if (cnc_text_num(tok + 4, &v) < 0 || !(v >= 1e-3 && v <= 1000))
        return cnc_error_set(CNC_EFORMAT, "%s: '%.32s': max depth of cut: expected mm in "
                                          "0.001..1000", what, tok);
    tl->max_doc = v;
    return 1;
}

/* A comment's meaning: (MSG,...), (CNCNET SETUP ...), or a tool-list entry
 * "(T5 mill D6.000 L55.000 ...)" that the post writes in its header. */
static int comment(interp_t *s, block_t *b, const char *c, size_t n)
{
    char t[GCODE_MAX_LINE + 1];
    while (n > 0 && (*c == ' ' || *c == '\t'))
        c++, n--;
    memcpy(t, c, n);
    t[n] = 0;
    while (n > 0 && (t[n - 1] == ' ' || t[n - 1] == '\t'))
        t[--n] = 0;
    if (n >= 4 && strncasecmp(t, "MSG,", 4) == 0) {
        if (b->has_msg)
            return fail(s, "two (MSG,...) comments on one line");
        b->has_msg = 1;
        snprintf(b->msg, sizeof b->msg, "%s", t + 4);
        return 0;
    }
    if (strncasecmp(t, "CNCNET SETUP", 12) == 0)
        return setup_comment(s, b, t + 12);
    /* the plan's hash in our post's header, "(PLAN CRC32 1a2b3c4d)" (either case): exactly 8
     * hex digits, then the end or a blank; anything else is an ordinary comment. First wins. */
    if (strncasecmp(t, "PLAN CRC32", 10) == 0 && (t[10] == ' ' || t[10] == '\t')) {
        const char *h = t + 11;
        while (*h == ' ' || *h == '\t')
            h++;
        int k = 0;
        while (k < 8 && isxdigit((unsigned char)h[k]))
            k++;
        if (k == 8 && (h[8] == 0 || h[8] == ' ' || h[8] == '\t')) {
            if (!s->p->plan_crc_line) {
                s->p->plan_crc = (uint32_t)strtoul(h, NULL, 16);
                s->p->plan_crc_line = s->line;
            }
            return 0;
        }
    }
    int tnum;
    /* a manual tool change as our post writes it for controllers without a changer */
    if (strncasecmp(t, "LOAD T", 6) == 0 && sscanf(t + 6, "%d", &tnum) == 1 && tnum >= 0 &&
        tnum <= 99999) {
        b->manual_tool = tnum;
        return 0;
    }
    /* The assembly of a listed tool, "(T5 ASSEMBLY flute=18 shank=6 holder=28x18,...)" on one
     * or more lines after its entry (tools.h key=value columns): the header alone then describes
     * what must not touch the stock, the vise or the table. A bad token is a bad line. */
    char word[16];
    int used = 0;
    if (!s->o->tools && sscanf(t, "T%d %15s %n", &tnum, word, &used) == 2 &&
        strcasecmp(word, "ASSEMBLY") == 0) {
        tool_t *tl = NULL;
        for (int i = 0; i < s->p->n_tools; i++)
            if (s->p->tools[i].number == tnum)
                tl = &s->p->tools[i];
        if (!tl)
            return fail(s, "(T%d ASSEMBLY ...) before the tool list entry of T%d", tnum, tnum);
        char rest[GCODE_MAX_LINE + 1], what[64];
        snprintf(rest, sizeof rest, "%s", t + used);
        snprintf(what, sizeof what, "T%d assembly", tnum);
        char *save = NULL;
        for (char *tok = strtok_r(rest, " \t", &save); tok; tok = strtok_r(NULL, " \t", &save)) {
            int r = header_doc(tl, tok, what);
            if (r == 0)
                r = tools_parse_assembly_token(tl, tok, what);
            if (r <= 0)
                return fail(s, "%s", r < 0 ? cnc_last_error()
                                           : "expected key=value assembly columns");
        }
        return 0;
    }
    /* tool list: T<n> mill|drill D<diam> L<len> */
    char type[8];
    double d, l;
    if (!s->o->tools && s->p->n_tools < 64 &&
        sscanf(t, "T%d %7s D%lf L%lf", &tnum, type, &d, &l) == 4 && tnum >= 0 && tnum <= 99999 &&
        isfinite(d) && d > 0 && d < 1e4 && isfinite(l) && l >= 0 && l < 1e4 &&
        (strcasecmp(type, "mill") == 0 || strcasecmp(type, "drill") == 0)) {
        for (int i = 0; i < s->p->n_tools; i++)
            if (s->p->tools[i].number == tnum)
                return 0; /* first entry wins */
        tool_t *tl = &s->p->tools[s->p->n_tools++];
        memset(tl, 0, sizeof *tl);
        tl->number = tnum;
        tl->type = strcasecmp(type, "mill") == 0 ? TOOL_MILL : TOOL_DRILL;
        tl->diameter = d;
        tl->length = l;
        tl->line = s->line;
        snprintf(tl->name, sizeof tl->name, "from the program's tool list");
    }
    return 0;
}

/* Read the words of one line (comments already handled; blanks removed, upper case). */
static int read_words(interp_t *s, block_t *b, const char *w, int first_is_n_ok)
{
    int n_g = 0, n_m = 0;
    int gcodes[MAX_CODES], mcodes[MAX_CODES];
    const char *q = w;
    int first = 1;
    while (*q) {
        char L = *q++;
        if (L == '#' || L == '[' || L == ']')
            return fail(s, "parameters and expressions (#, [ ]) are not supported");
        if (L == 'O')
            return fail(s, "O-words (subroutines, loops, conditionals) are not supported");
        if (L == '/')
            return fail(s, "block delete '/' is not supported");
        if (!isupper((unsigned char)L))
            return fail(s, "unexpected character '%c' where a word letter was expected", L);
        /* the number */
        char digs[40];
        int k = 0;
        if (*q == '+' || *q == '-')
            digs[k++] = *q++;
        int digits = 0, dots = 0;
        while (isdigit((unsigned char)*q) || *q == '.') {
            if (*q == '.')
                dots++;
            else
                digits++;
            if (k >= 32)
                return fail(s, "number after '%c' is too long (more than 32 characters)", L);
            digs[k++] = *q++;
        }
        digs[k] = 0;
        if (*q == '#' || *q == '[')
            return fail(s, "parameters and expressions (#, [ ]) are not supported");
        if (digits == 0 || dots > 1)
            return fail(s, "bad number after '%c' ('%s')", L, digs);
        double v = strtod(digs, NULL);
        if (!isfinite(v) || fabs(v) > GCODE_MAX_NUMBER)
            return fail(s, "number %s after '%c' is too large (limit %g)", num(v).s, L,
                        GCODE_MAX_NUMBER);
        if (L == 'G' || L == 'M') {
            double c10 = L == 'G' ? v * 10 : v;
            long ci = lround(c10);
            if (v < 0 || fabs(c10 - ci) > 1e-6 || ci > 9999)
                return fail(s, "bad %c-code %c%s", L, L, digs);
            if (L == 'M' && ci > 199)
                return fail(s, "M-code M%ld is greater than 199", ci);
            if (L == 'G') {
                if (n_g == MAX_CODES)
                    return fail(s, "too many G-codes on one line");
                gcodes[n_g++] = (int)ci;
            } else {
                if (n_m == MAX_CODES)
                    return fail(s, "too many M-codes on one line");
                mcodes[n_m++] = (int)ci;
            }
            first = 0;
            continue;
        }
        int wi;
        if (L == 'A' || L == 'B' || L == 'C') {
            /* rotary words go to their slot: p[3] for the machine's first rotary letter, p[4]
             * for its second (W_A, W_B stand for the slots) */
            if (L == s->rot[0])
                wi = W_A;
            else if (L == s->rot[1])
                wi = W_B;
            else
                return fail(s, "%c: this machine has no %c axis (axes %c, %c)", L, L, s->rot[0],
                            s->rot[1]);
        } else {
            const char *pl = strchr(word_letters, L);
            if (!pl)
                return fail(s, "word '%c' is not supported", L);
            wi = (int)(pl - word_letters);
        }
        if (wi == W_N && (!first || !first_is_n_ok))
            return fail(s, "N word is not at the start of the line");
        if (b->has[wi])
            return fail(s, "repeated %c word", L);
        b->has[wi] = 1;
        b->v[wi] = v;
        first = 0;
    }
    for (int i = 0; i < N_GGROUPS; i++)
        b->g[i] = -1;
    for (int i = 0; i < N_MGROUPS; i++)
        b->m[i] = -1;
    for (int i = 0; i < n_g; i++) {
        char nm[16];
        code_name('G', gcodes[i], nm, sizeof nm);
        int gr = g_group(gcodes[i]);
        if (gr < 0) {
            if (allowed(s, nm)) {
                CNC_TRY(note_allowed(s, nm));
                continue;
            }
            return fail(s, "%s is not supported", nm);
        }
        if (b->g[gr] >= 0) {
            char o[16];
            code_name('G', b->g[gr], o, sizeof o);
            return fail(s, "%s and %s on one line are in the same modal group", o, nm);
        }
        b->g[gr] = gcodes[i];
    }
    for (int i = 0; i < n_m; i++) {
        char nm[16];
        code_name('M', mcodes[i], nm, sizeof nm);
        int gr = m_group(mcodes[i]);
        if (gr < 0) {
            if (allowed(s, nm)) {
                CNC_TRY(note_allowed(s, nm));
                continue;
            }
            return fail(s, "%s is not supported", nm);
        }
        if (b->m[gr] >= 0)
            return fail(s, "M%d and %s on one line are in the same modal group", b->m[gr], nm);
        b->m[gr] = mcodes[i];
    }
    return 0;
}

/* ---- checking a line -------------------------------------------------------------------- */

static int axis_words(const block_t *b)
{
    return b->has[W_X] || b->has[W_Y] || b->has[W_Z] || b->has[W_A] || b->has[W_B];
}

static const tool_t *find_tool(const interp_t *s, int tnum)
{
    const tool_t *t = s->o->tools ? s->o->tools : s->p->tools;
    int n = s->o->tools ? s->o->n_tools : s->p->n_tools;
    for (int i = 0; i < n; i++)
        if (t[i].number == tnum)
            return &t[i];
    return NULL;
}

/* The checks that need no state change; `motion` is the motion code the line will use. */
static int check_block(interp_t *s, const block_t *b, int motion)
{
    const int g0 = b->g[GG_NONMODAL];
    const int moves = axis_words(b) && g0 != 280 && b->g[GG_TILT] != 682;
    if (g0 == 280 && b->g[GG_MOTION] >= 0 && axis_words(b))
        return fail(s, "G28 and a motion code on one line both want the axis words");
    if (moves && motion == 800)
        return fail(s, "axis words with no motion mode (G80 is active): give G0, G1, G2, G3 or "
                       "a cycle");
    if (g0 == 530) {
        if (motion != 0 && motion != 10)
            return fail(s, "G53 needs G0 or G1");
        int incr = b->g[GG_DIST] >= 0 ? b->g[GG_DIST] == 910 : s->incremental;
        if (incr)
            return fail(s, "G53 cannot be used in incremental mode (G91)");
    }
    if (g0 == 40 && !b->has[W_P])
        return fail(s, "G4 needs a P word (dwell seconds)");
    if (b->has[W_P] && b->v[W_P] < 0)
        return fail(s, "negative P word");
    const int arc = (motion == 20 || motion == 30) && (b->g[GG_MOTION] >= 0 || moves);
    const int cyc = motion >= 810 && motion <= 830 && (b->g[GG_MOTION] >= 0 || moves);
    /* words that mean nothing for the command */
    if (b->has[W_P] && !(g0 == 40 || b->g[GG_PATH] == 640 || arc || (cyc && motion == 820)))
        return fail(s, "P word with no G4, G64, G82 or arc to use it");
    if (b->has[W_Q] && !(cyc && motion == 830))
        return fail(s, "Q word with no G83 to use it");
    if (b->has[W_R] && !(arc || cyc))
        return fail(s, "R word with no arc or canned cycle to use it");
    if ((b->has[W_I] || b->has[W_J] || b->has[W_K]) && !arc && b->g[GG_TILT] != 682)
        return fail(s, "I, J or K word with no arc or G68.2 to use it");
    if (b->g[GG_TILT] == 682) {
        if (!s->o->mach)
            return fail(s, "G68.2 (tilted work plane) needs the machine's kinematics");
        if (arc || cyc || (b->g[GG_MOTION] >= 0))
            return fail(s, "G68.2 with a motion code on one line");
        if (s->twp)
            return fail(s, "G68.2 while a tilted work plane is active (G69 first)");
    }
    if (g0 == 531 && !(s->twp || b->g[GG_TILT] == 682))
        return fail(s, "G53.1 with no tilted work plane (G68.2) declared");
    const int tw = b->g[GG_TILT] == 690 ? 0 : (s->twp || b->g[GG_TILT] == 682);
    if (tw && (g0 == 280 || g0 == 530))
        return fail(s, "G28/G53 with a tilted work plane active (cancel it with G69 first)");
    if (tw && (b->has[W_A] || b->has[W_B]))
        return fail(s, "%s word with a tilted work plane active (G53.1 turns the table)",
                    s->rot_or);
    if (tw && arc && (b->g[GG_PLANE] >= 0 ? b->g[GG_PLANE] : s->plane) != 170)
        return fail(s, "arcs in a tilted work plane must be in G17");
    if (b->has[W_H] && b->g[GG_TLO] != 430)
        return fail(s, "H word with no G43 to use it");
    if (b->has[W_H] && (b->v[W_H] < 0 || b->v[W_H] != floor(b->v[W_H])))
        return fail(s, "H word must be a tool number");
    if (b->has[W_T] && (b->v[W_T] < 0 || b->v[W_T] > 99999 || b->v[W_T] != floor(b->v[W_T])))
        return fail(s, "T word must be a tool number 0..99999");
    /* RS274/NGC lets F0 stand until a feed move needs it (LinuxCNC: "Cannot do G1 with zero
     * feed rate"); we refuse it where it is written: no program means a zero feed */
    if (b->has[W_F] && b->v[W_F] <= 0)
        return fail(s, "F%s: the feed rate must be positive", num(b->v[W_F]).s);
    if (b->has[W_S] && b->v[W_S] < 0)
        return fail(s, "negative spindle speed");
    if (b->g[GG_MOTION] == 800 && axis_words(b) && g0 != 280)
        return fail(s, "G80 with axis words");
    if (arc) {
        const int pl = b->g[GG_PLANE] >= 0 ? b->g[GG_PLANE] : s->plane;
        static const int first_w[3] = {W_X, W_Z, W_Y}, second_w[3] = {W_Y, W_X, W_Z};
        static const int off1[3] = {W_I, W_K, W_J}, off2[3] = {W_J, W_I, W_K};
        static const int bad_off[3] = {W_K, W_J, W_I};
        static const char *pn[3] = {"XY", "XZ", "YZ"};
        int pi = (pl - 170) / 10;
        if (b->has[bad_off[pi]])
            return fail(s, "%c word in an arc in the %s plane", word_letters[bad_off[pi]], pn[pi]);
        int ijk = b->has[off1[pi]] || b->has[off2[pi]];
        /* a centre-format arc with no end point is a full circle; a radius arc needs one */
        if (b->has[W_R] && !b->has[first_w[pi]] && !b->has[second_w[pi]])
            return fail(s, "radius arc in the %s plane with no %c or %c end point", pn[pi],
                        word_letters[first_w[pi]], word_letters[second_w[pi]]);
        if (b->has[W_R] && ijk)
            return fail(s, "arc with both R and I/J/K");
        if (!b->has[W_R] && !ijk)
            return fail(s, "arc with neither R nor I/J/K");
        if (b->has[W_R] && b->v[W_R] == 0)
            return fail(s, "arc radius R0");
        if (b->has[W_P] && (b->v[W_P] < 1 || b->v[W_P] != floor(b->v[W_P]) || b->v[W_P] > 1000))
            return fail(s, "arc P word (turns) must be a whole number 1..1000");
        if (b->has[W_A] || b->has[W_B])
            return fail(s, "%s word in an arc: rotary motion during arcs is not supported",
                        s->rot_or);
    }
    if (cyc) {
        const int pl = b->g[GG_PLANE] >= 0 ? b->g[GG_PLANE] : s->plane;
        int incr = b->g[GG_DIST] >= 0 ? b->g[GG_DIST] == 910 : s->incremental;
        if (pl != 170)
            return fail(s, "canned cycles are supported in the XY plane (G17) only");
        if (incr)
            return fail(s, "canned cycles in incremental mode (G91) are not supported");
        if (b->has[W_A] || b->has[W_B])
            return fail(s, "%s word in a canned cycle", s->rot_or);
        if (!b->has[W_R] && !s->have_cyc_r)
            return fail(s, "canned cycle with no R (retract plane) word");
        if (!b->has[W_Z] && !s->have_cyc_z)
            return fail(s, "canned cycle with no Z (bottom) word");
        if (motion == 820 && !b->has[W_P] && !s->have_cyc_p)
            return fail(s, "G82 with no P (dwell) word");
        if (motion == 830 && !b->has[W_Q] && !s->have_cyc_q)
            return fail(s, "G83 with no Q (peck) word");
        if (motion == 830 && b->has[W_Q] && b->v[W_Q] <= 0)
            return fail(s, "G83 Q (peck) must be positive");
        double r = b->has[W_R] ? b->v[W_R] : s->cyc_r, z = b->has[W_Z] ? b->v[W_Z] : s->cyc_z;
        if (r < z)
            return fail(s, "canned cycle R %s is below its Z bottom %s", num(r).s, num(z).s);
        if (motion == 830) {
            /* G83 pecks down from R by Q to Z: rs274's loop (interp_cycles.cc
             * convert_cycle_g83) run here with the same arithmetic, at most once past the cap,
             * so a tiny Q (or one lost in R's rounding, which would loop forever) is refused
             * before any state changes */
            double q = b->has[W_Q] ? b->v[W_Q] : s->cyc_q;
            long n = 0;
            for (double d = r - q; d > z && n <= GCODE_MAX_PECKS; d -= q)
                n++;
            if (n > GCODE_MAX_PECKS) {
                int inch = b->g[GG_UNITS] >= 0 ? b->g[GG_UNITS] == 200 : s->inch;
                return fail(s, "G83 would need %s pecks (Q%s over %s %s); at most %ld",
                            num(ceil((r - z) / q)).s, num(q).s, num(r - z).s, inch ? "in" : "mm",
                            GCODE_MAX_PECKS);
            }
        }
    }
    return 0;
}

/* ---- executing a line ------------------------------------------------------------------- */

static double unit(const interp_t *s)
{
    return s->inch ? MM_PER_INCH : 1;
}

/* The end point of a straight or arc move from the block's axis words. */
static void target(const interp_t *s, const block_t *b, int machine, double t[5])
{
    static const int wi[5] = {W_X, W_Y, W_Z, W_A, W_B};
    memcpy(t, s->pos, 5 * sizeof *t);
    for (int a = 0; a < 5; a++) {
        if (!b->has[wi[a]])
            continue;
        double v = b->v[wi[a]] * (a < 3 ? unit(s) : 1);
        if (machine)
            t[a] = a < 3 ? v + s->o->machine_zero[a] - (a == 2 ? s->tlo : 0) : v;
        else
            t[a] = s->incremental ? s->pos[a] + v : v;
    }
}

static int do_arc(interp_t *s, const block_t *b, int motion)
{
    double t[5];
    target(s, b, 0, t);
    static const int ax[3][3] = {{0, 1, 2}, {2, 0, 1}, {1, 2, 0}}; /* first, second, axis */
    static const int off1[3] = {W_I, W_K, W_J}, off2[3] = {W_J, W_I, W_K};
    const int pi = (s->plane - 170) / 10;
    const int a1 = ax[pi][0], a2 = ax[pi][1];
    const double u = unit(s), axis0 = s->pos[ax[pi][2]];
    /* work in program units, as the controller does, so tolerances are the controller's */
    double x0 = s->pos[a1] / u, y0 = s->pos[a2] / u, x1 = t[a1] / u, y1 = t[a2] / u, cx, cy;
    const int cw = motion == 20;
    const double tol = s->inch ? 0.0005 : 0.005; /* LinuxCNC TOLERANCE_INCH / _MM */
    if (b->has[W_R]) {
        double R = b->v[W_R], ar = fabs(R);
        if (x0 == x1 && y0 == y1)
            return fail(s, "R arc whose end point is its start point");
        double mx = (x0 + x1) / 2, my = (y0 + y1) / 2, half = hypot(mx - x1, my - y1);
        if (half - ar > tol)
            return fail(s, "arc radius %s is too small to reach the end point (needs %s)",
                        num(ar).s, num(half).s);
        if (half / ar > 1 - 1e-12)
            half = ar;
        double th = atan2(y1 - y0, x1 - x0) + ((cw && R > 0) || (!cw && R < 0) ? -M_PI / 2 : M_PI / 2);
        double off = ar * cos(asin(half / ar));
        cx = mx + off * cos(th);
        cy = my + off * sin(th);
    } else {
        cx = x0 + (b->has[off1[pi]] ? b->v[off1[pi]] : 0);
        cy = y0 + (b->has[off2[pi]] ? b->v[off2[pi]] : 0);
        double r1 = hypot(x0 - cx, y0 - cy), r2 = hypot(x1 - cx, y1 - cy);
        double abs_tol = s->inch ? 0.002 : 0.02; /* CENTER_ARC_RADIUS_TOLERANCE_* */
        if (fabs(r1 - r2) > abs_tol && fabs(r1 - r2) > 0.001 * r1)
            return fail(s, "radius to the end of the arc (%s) differs from the radius to its "
                           "start (%s)", num(r2).s, num(r1).s);
        if (r1 < 1e-9)
            return fail(s, "arc with zero radius");
    }
    memcpy(s->pos, t, sizeof s->pos);
    s->zhome = 0;
    gc_move_t *m = push(s, GC_ARC);
    if (!m)
        return CNC_ENOMEM;
    m->c[0] = cx * u;
    m->c[1] = cy * u;
    if (s->twp) { /* the plane is normal to the tool (G53.1 checked it): a rigid map in XY */
        double q[3] = {cx * u, cy * u, s->pos[2]}, w[3];
        plane_to_work(s, q, w);
        m->c[0] = w[0], m->c[1] = w[1];
    }
    m->plane = s->plane / 10;
    int turns = b->has[W_P] ? (int)b->v[W_P] : 1;
    m->turns = cw ? -turns : turns;
    /* one entry whatever the radius and turns (up to GCODE_MAX_NUMBER and 1000): the reader
     * never cuts arcs into chords; its length (helix included) only for the long-move note */
    double r = hypot(x0 - cx, y0 - cy), sweep = atan2(y1 - cy, x1 - cx) - atan2(y0 - cy, x0 - cx);
    if (cw)
        sweep = -sweep;
    if (sweep <= 1e-12)
        sweep += 2 * M_PI; /* rs274: an arc back to its start point is a full circle */
    sweep += 2 * M_PI * (turns - 1);
    return long_move(s, hypot(r * sweep * u, t[ax[pi][2]] - axis0));
}

static int do_cycle(interp_t *s, const block_t *b, int motion, int new_mode)
{
    const double u = unit(s);
    if (b->has[W_R])
        s->cyc_r = b->v[W_R], s->have_cyc_r = 1;
    if (b->has[W_Z])
        s->cyc_z = b->v[W_Z], s->have_cyc_z = 1;
    if (b->has[W_P] && motion == 820)
        s->cyc_p = b->v[W_P], s->have_cyc_p = 1;
    if (b->has[W_Q] && motion == 830)
        s->cyc_q = b->v[W_Q], s->have_cyc_q = 1;
    const double r = s->cyc_r, zb = s->cyc_z;
    double x = b->has[W_X] ? b->v[W_X] * u : s->pos[0];
    double y = b->has[W_Y] ? b->v[W_Y] * u : s->pos[1];
    double t[5];
    memcpy(t, s->pos, sizeof t);
    s->zhome = 0;
    /* LinuxCNC convert_cycle_xy: a new cycle first climbs to R if below it */
    if (new_mode && s->pos[2] < r * u) {
        t[2] = r * u;
        CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_CYCLE));
    }
    const double old_z = s->pos[2] / u; /* program units */
    const double clear = s->retract_r ? r : old_z;
    t[0] = x, t[1] = y;
    CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_CYCLE));
    if (old_z != r) {
        t[2] = r * u;
        CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_CYCLE));
    }
    if (motion == 830) {
        const double q = s->cyc_q, rd = s->inch ? 0.010 : 0.254; /* G83_RAPID_DELTA */
        for (double d = r - q; d > zb; d -= q) {
            t[2] = d * u;
            CNC_TRY(move_to(s, GC_FEED, t, GC_F_CYCLE));
            t[2] = r * u;
            CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_CYCLE));
            t[2] = (d + rd) * u;
            CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_CYCLE));
        }
    }
    t[2] = zb * u;
    CNC_TRY(move_to(s, GC_FEED, t, GC_F_CYCLE));
    if (motion == 820) {
        gc_move_t *m = push(s, GC_DWELL);
        if (!m)
            return CNC_ENOMEM;
        m->s = s->cyc_p;
        m->flags |= GC_F_CYCLE;
    }
    t[2] = clear * u;
    return move_to(s, GC_TRAVERSE, t, GC_F_CYCLE);
}

static int execute(interp_t *s, const block_t *b)
{
    const int g0 = b->g[GG_NONMODAL];
    int motion = b->g[GG_MOTION] >= 0 ? b->g[GG_MOTION] : s->motion;
    CNC_TRY(check_block(s, b, motion));
    gc_move_t *m;
    if (s->resync) {
        memcpy(s->pos, s->printed, sizeof s->pos);
        s->resync = 0;
    }
    if (s->o->rs274 && (b->m[MG_TOOL] == 6 || b->manual_tool >= 0))
        s->resync = 1;
    /* 1. comments, messages and set-up */
    if (b->has_msg) {
        if (!(m = push(s, GC_MESSAGE)) || !(m->text = cnc_calloc(strlen(b->msg) + 1, 1)))
            return CNC_ENOMEM;
        strcpy(m->text, b->msg);
    }
    if (b->setup) {
        if (!(m = push(s, GC_SETUP)))
            return CNC_ENOMEM;
        /* the N= form's turn is in setup_rot: A = B = 0 tells a reader of p[3], p[4] alone
         * that no table-equivalent turn was made */
        m->p[3] = b->setup_ab[0], m->p[4] = b->setup_ab[1];
        m->setup_n = b->setup_n;
        if (b->setup_n >= 2)
            s->setup_seen = 1;
        memcpy(m->setup_rot, b->setup_rot, sizeof m->setup_rot);
    }
    /* 3. feed (G94 units per minute; the units this line leaves in force) */
    int inch = b->g[GG_UNITS] >= 0 ? b->g[GG_UNITS] == 200 : s->inch;
    if (b->has[W_F]) {
        s->feed = b->v[W_F] * (inch ? MM_PER_INCH : 1);
        if (s->feed < GCODE_MIN_FEED)
            CNC_TRY(gcode_note(s->p, s->line, GC_NOTE_WARNING, "feed",
                               "F%s is %s mm/min, below %g mm/min: no machine feeds that slowly "
                               "(a typing error? the cycle time will be huge)",
                               num(b->v[W_F]).s, num(s->feed).s, GCODE_MIN_FEED));
    }
    /* 4. speed, 5. tool select, 6. tool change */
    if (b->has[W_S])
        s->speed = b->v[W_S];
    if (b->has[W_T])
        s->tool_sel = (int)b->v[W_T];
    if (b->manual_tool >= 0) {
        s->tool_sel = s->tool_loaded = b->manual_tool;
        if (!(m = push(s, GC_TOOL_CHANGE)))
            return CNC_ENOMEM;
        m->tool = s->tool_loaded;
        m->dir = 1; /* manual */
    }
    if (b->m[MG_TOOL] == 6) {
        if (s->tool_sel < 0)
            CNC_TRY(gcode_note(s->p, s->line, GC_NOTE_WARNING, "tool-change",
                               "M6 with no tool selected (no T word yet)"));
        s->tool_loaded = s->tool_sel;
        if (!(m = push(s, GC_TOOL_CHANGE)))
            return CNC_ENOMEM;
        m->tool = s->tool_loaded;
    }
    /* 7. spindle, 8. coolant */
    if (b->m[MG_SPINDLE] >= 0) {
        if (!(m = push(s, GC_SPINDLE)))
            return CNC_ENOMEM;
        m->dir = b->m[MG_SPINDLE] == 3 ? 1 : (b->m[MG_SPINDLE] == 4 ? -1 : 0);
        m->s = s->speed;
    }
    if (b->m[MG_COOLANT] >= 0) {
        if (!(m = push(s, GC_COOLANT)))
            return CNC_ENOMEM;
        m->dir = b->m[MG_COOLANT] == 8;
    }
    /* 10. dwell */
    if (g0 == 40) {
        if (!(m = push(s, GC_DWELL)))
            return CNC_ENOMEM;
        m->s = b->v[W_P];
    }
    /* 11. plane, 12. units (positions are kept in mm: nothing moves) */
    if (b->g[GG_PLANE] >= 0)
        s->plane = b->g[GG_PLANE];
    s->inch = inch;
    /* 14. tool length offset: the machine stays, so the program position moves */
    if (b->g[GG_TLO] == 490) {
        s->pos[2] += s->tlo;
        s->tlo = 0;
    } else if (b->g[GG_TLO] == 430) {
        int h = b->has[W_H] ? (int)b->v[W_H] : s->tool_loaded;
        double len = 0;
        if (h > 0) {
            const tool_t *t = find_tool(s, h);
            if (t)
                len = t->length;
            else
                CNC_TRY(gcode_note(s->p, s->line, GC_NOTE_ERROR, "tool-missing",
                                   "G43 H%d: tool %d is not in the tool table (offset 0 used)", h, h));
        }
        if (h != s->tool_loaded)
            CNC_TRY(gcode_note(s->p, s->line, GC_NOTE_WARNING, "tool-offset",
                               "G43 H%d while tool %d is in the spindle", h, s->tool_loaded));
        s->pos[2] += s->tlo - len;
        s->tlo = len;
    }
    /* 15. work offset: the parameter file is not known, so G55..G59 equal G54 here; the
     * entries record which one is in force (gc_move_t.wcs) */
    if (b->g[GG_WCS] >= 540)
        s->wcs = (b->g[GG_WCS] - 540) / 10;
    /* After a set-up comment the operator touched the new offset off at the turned stock's top
     * centre, the set-up's documented zero (docs/sim.md "Set-ups"): nothing is assumed. */
    if (b->g[GG_WCS] > 540 && !s->warned_wcs && !s->setup_seen) {
        s->warned_wcs = 1;
        CNC_TRY(gcode_note(s->p, s->line, GC_NOTE_WARNING, "work-offset",
                           "G%d: work offsets are not known; it is taken equal to G54",
                           b->g[GG_WCS] / 10));
    }
    /* 17. distance mode, 18. retract mode */
    if (b->g[GG_DIST] >= 0)
        s->incremental = b->g[GG_DIST] == 910;
    if (b->g[GG_RETRACT] >= 0)
        s->retract_r = b->g[GG_RETRACT] == 990;
    /* tilted work plane: G69 cancels, G68.2 declares, G53.1 turns the table to it */
    if (b->g[GG_TILT] == 690 && s->twp) {
        double w[3];
        plane_to_work(s, s->pos, w);
        memcpy(s->pos, w, sizeof w);
        s->twp = 0;
    }
    if (b->g[GG_TILT] == 682) {
        const double u = unit(s);
        for (int a = 0; a < 3; a++)
            s->tw_o[a] = b->has[W_X + a] ? b->v[W_X + a] * u : 0;
        double I = (b->has[W_I] ? b->v[W_I] : 0) * M_PI / 180, J = (b->has[W_J] ? b->v[W_J] : 0) * M_PI / 180,
               K = (b->has[W_K] ? b->v[W_K] : 0) * M_PI / 180;
        /* E = Rz(I) Rx(J) Rz(K) */
        double ci = cos(I), si = sin(I), cj = cos(J), sj = sin(J), ck = cos(K), sk = sin(K);
        const double Rzi[9] = {ci, -si, 0, si, ci, 0, 0, 0, 1}, Rxj[9] = {1, 0, 0, 0, cj, -sj, 0, sj, cj};
        const double Rzk[9] = {ck, -sk, 0, sk, ck, 0, 0, 0, 1};
        double T[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                T[3 * i + j] = 0;
                for (int q = 0; q < 3; q++)
                    T[3 * i + j] += Rzi[3 * i + q] * Rxj[3 * q + j];
            }
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                s->tw_E[3 * i + j] = 0;
                for (int q = 0; q < 3; q++)
                    s->tw_E[3 * i + j] += T[3 * i + q] * Rzk[3 * q + j];
            }
        double q[3];
        s->twp = 1;
        work_to_plane(s, s->pos, q);
        memcpy(s->pos, q, sizeof q);
    }
    if (g0 == 531) {
        /* the table angles that bring the plane's Z onto the spindle (machfile_solve_index
         * takes the plan rotation R = Eᵀ) */
        double R[9], ab[2], phi;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                R[3 * i + j] = s->tw_E[3 * j + i];
        if (machfile_solve_index(s->o->mach, R, ab, &phi) < 0)
            return fail(s, "G53.1: %s", cnc_last_error());
        /* the table already there within the printed precision (the post indexes with G0 A B
         * first, both rounded to 3 decimals): no move */
        if (fabs(ab[0] - s->pos[3]) > 0.01 || fabs(ab[1] - s->pos[4]) > 0.01) {
            double w[3];
            plane_to_work(s, s->pos, w);
            s->twp = 0;
            double t[5] = {w[0], w[1], w[2], ab[0], ab[1]};
            CNC_TRY(move_to(s, GC_TRAVERSE, t, 0));
            s->twp = 1;
            work_to_plane(s, w, s->pos);
        }
    }
    /* 19. G28: through the intermediate point to the machine zero, the named axes only
     *     (all of them when none is named) */
    if (g0 == 280) {
        double t[5];
        target(s, b, 0, t);
        CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_MACHINE));
        int all = !axis_words(b);
        static const int wi[5] = {W_X, W_Y, W_Z, W_A, W_B};
        int homez = 0;
        for (int a = 0; a < 5; a++)
            if (all || b->has[wi[a]]) {
                t[a] = a < 3 ? s->o->machine_zero[a] - (a == 2 ? s->tlo : 0) : 0;
                homez |= a == 2;
            }
        CNC_TRY(move_to(s, GC_TRAVERSE, t, GC_F_MACHINE | (homez ? GC_F_HOMEZ : 0)));
    }
    /* 20. motion */
    const int new_mode = motion != s->motion;
    s->motion = motion;
    /* rs274 moves (in place) on an explicit G0/G1 without axis words too */
    const int explicit_motion = b->g[GG_MOTION] >= 0 && b->g[GG_MOTION] != 800;
    if (g0 != 280 && b->g[GG_TILT] != 682 && (axis_words(b) || explicit_motion)) {
        if (motion == 0 || motion == 10) {
            double t[5];
            target(s, b, g0 == 530, t);
            int fl = g0 == 530 ? GC_F_MACHINE : 0;
            if (g0 == 530 && b->has[W_Z] && b->v[W_Z] == 0)
                fl |= GC_F_HOMEZ;
            if (b->has[W_Z])
                s->zhome = 0;
            CNC_TRY(move_to(s, motion == 0 ? GC_TRAVERSE : GC_FEED, t, fl));
        } else if (motion == 20 || motion == 30) {
            CNC_TRY(do_arc(s, b, motion));
        } else if (motion >= 810 && motion <= 830) {
            CNC_TRY(do_cycle(s, b, motion, new_mode));
        }
    }
    /* 21. stops and the end */
    if (b->m[MG_STOP] >= 0) {
        int c = b->m[MG_STOP];
        if (c == 2 || c == 30) {
            if (!push(s, GC_END))
                return CNC_ENOMEM;
            s->p->ended = 1;
            s->p->end_line = s->line;
        } else {
            if (!(m = push(s, GC_STOP)))
                return CNC_ENOMEM;
            m->dir = c == 1;
        }
    }
    return 0;
}

/* The length of the well-formed UTF-8 sequence at l[0..n) that starts with a byte >= 0x80, or
 * 0 (RFC 3629 §4 / Unicode Table 3-7: no overlong forms, no surrogates, nothing past U+10FFFF). */
static size_t utf8_len(const unsigned char *l, size_t n)
{
    unsigned char c = l[0];
    size_t len;
    unsigned char lo = 0x80, hi = 0xbf; /* the second byte's range */
    if (c >= 0xc2 && c <= 0xdf)
        len = 2;
    else if (c >= 0xe0 && c <= 0xef) {
        len = 3;
        if (c == 0xe0)
            lo = 0xa0;
        if (c == 0xed)
            hi = 0x9f;
    } else if (c >= 0xf0 && c <= 0xf4) {
        len = 4;
        if (c == 0xf0)
            lo = 0x90;
        if (c == 0xf4)
            hi = 0x8f;
    } else
        return 0;
    if (n < len || l[1] < lo || l[1] > hi)
        return 0;
    for (size_t i = 2; i < len; i++)
        if (l[i] < 0x80 || l[i] > 0xbf)
            return 0;
    return len;
}

/* Check a comment's bytes l[i..e): printable ASCII, tabs, and UTF-8 (any language's text in
 * comments, as LinuxCNC and grbl pass them through); `col0` is l's column in the file's line. */
static int comment_bytes(interp_t *s, const char *l, size_t i, size_t e, size_t col0)
{
    while (i < e) {
        unsigned char c = (unsigned char)l[i];
        if (c >= 0x80) {
            size_t k = utf8_len((const unsigned char *)l + i, e - i);
            if (!k)
                return fail(s, "bad UTF-8 byte 0x%02x in a comment (column %zu)", c, col0 + i + 1);
            i += k;
            continue;
        }
        if ((c < 32 && c != '\t') || c == 127)
            return fail(s, "bad character 0x%02x in a comment (column %zu)", c, col0 + i + 1);
        i++;
    }
    return 0;
}

/* One source line: characters, comments, words; then execute. `col0`: the bytes before l on the
 * file's line (a byte-order mark), so that columns count the file's bytes. */
static int do_line(interp_t *s, const char *l, size_t n, size_t col0)
{
    char w[GCODE_MAX_LINE + 1];
    size_t k = 0;
    block_t b;
    memset(&b, 0, sizeof b);
    b.manual_tool = -1;
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)l[i];
        if (c == '(') {
            size_t j = i + 1;
            while (j < n && l[j] != ')') {
                if (l[j] == '(')
                    return fail(s, "nested comment");
                j++;
            }
            if (j >= n)
                return fail(s, "comment with no closing ')'");
            CNC_TRY(comment_bytes(s, l, i + 1, j, col0));
            CNC_TRY(comment(s, &b, l + i + 1, j - i - 1));
            i = j;
            continue;
        }
        if (c == ';') {
            CNC_TRY(comment_bytes(s, l, i + 1, n, col0));
            CNC_TRY(comment(s, &b, l + i + 1, n - i - 1));
            break;
        }
        if (c == ' ' || c == '\t')
            continue;
        if (c < 32 || c >= 127)
            return fail(s, "bad character 0x%02x (column %zu)%s", c, col0 + i + 1,
                        c >= 0x80 ? ": non-ASCII text is allowed in comments only" : "");
        if (c == ')')
            return fail(s, "')' with no comment open");
        w[k++] = (char)toupper(c);
    }
    w[k] = 0;
    if (strcmp(w, "%") == 0)
        return 1; /* the caller handles program delimiters */
    if (strchr(w, '%'))
        return fail(s, "'%%' must stand alone on its line");
    /* a program-number line "O1000" (Fanuc, Autodesk posts) */
    if (w[0] == 'O') {
        size_t i = 1;
        while (isdigit((unsigned char)w[i]))
            i++;
        if (i > 1 && w[i] == 0 && i <= 9)
            return 0;
    }
    CNC_TRY(read_words(s, &b, w, 1));
    CNC_TRY(execute(s, &b));
    if (s->p->n > s->max_moves)
        return fail(s, "the program expands to more than %ld motion entries here (the limit)",
                    s->max_moves);
    return 0;
}

int gcode_parse(const char *text, size_t n, const char *name, const gcode_opts_t *o,
                gc_prog_t *prog)
{
    memset(prog, 0, sizeof *prog);
    snprintf(prog->name, sizeof prog->name, "%s", name);
    long maxs = o->max_size > 0 ? o->max_size : GCODE_MAX_FILE;
    if ((long long)n > (long long)maxs)
        return cnc_error_set(CNC_EFORMAT, "%s: %zu bytes is larger than the limit of %ld", name,
                             n, maxs);
    interp_t s = {.o = o, .p = prog, .name = name, .motion = 800, .plane = 170,
                  .tool_sel = -1, .tool_loaded = -1};
    s.max_moves = o->max_moves > 0 && o->max_moves < GCODE_MAX_MOVES ? o->max_moves
                                                                      : GCODE_MAX_MOVES;
    s.rot[0] = rot_letter(o, 0), s.rot[1] = rot_letter(o, 1);
    prog->rot_letter[0] = s.rot[0], prog->rot_letter[1] = s.rot[1];
    snprintf(s.rot_or, sizeof s.rot_or, "%c or %c", s.rot[0], s.rot[1]);
    /* a UTF-8 byte-order mark (editors on Windows write one) opens the first line */
    size_t bom = n >= 3 && memcmp(text, "\xef\xbb\xbf", 3) == 0 ? 3 : 0;
    /* rs274 starts at the origin of the work frame */
    size_t pos = bom;
    int line = 0, seen_content = 0;
    while (pos < n && !prog->ended) {
        size_t e = pos;
        while (e < n && text[e] != '\n')
            e++;
        line++;
        s.line = line;
        size_t len = e - pos;
        if (len > 0 && text[pos + len - 1] == '\r')
            len--;
        if (len > GCODE_MAX_LINE)
            return cnc_error_set(CNC_EFORMAT, "%s:%d: line too long (%zu characters; the limit is %d)",
                                 name, line, len, GCODE_MAX_LINE);
        int rc = do_line(&s, text + pos, len, line == 1 ? bom : 0);
        if (rc < 0) {
            prog->n_lines = line;
            return rc;
        }
        if (rc == 1) { /* a % line */
            if (!seen_content && !s.percent_open) {
                s.percent_open = 1;
            } else {
                if (!push(&s, GC_END))
                    return CNC_ENOMEM;
                prog->ended = 1;
                prog->end_line = line;
            }
        }
        for (size_t i = pos; i < pos + len && !seen_content; i++)
            if (text[i] != ' ' && text[i] != '\t')
                seen_content = 1;
        pos = e + 1;
    }
    prog->n_lines = line;
    return 0;
}

int gcode_read(const char *path, const gcode_opts_t *o, gc_prog_t *prog)
{
    memset(prog, 0, sizeof *prog);
    char *buf;
    size_t got;
    CNC_TRY(cnc_file_read(path, o->max_size > 0 ? o->max_size : GCODE_MAX_FILE, &buf, &got));
    int rc = gcode_parse(buf, got, path, o, prog);
    free(buf);
    return rc;
}

/* ---- the motion as rs274 prints it ------------------------------------------------------- */

int gcode_write_motion(FILE *f, const gc_prog_t *p)
{
    static const int ax[3][3] = {{0, 1, 2}, {2, 0, 1}, {1, 2, 0}};
    /* rs274 prints A, B and C: the rotary slots go to their letters' columns */
    int col[2];
    for (int j = 0; j < 2; j++) {
        char L = p->rot_letter[j] >= 'A' && p->rot_letter[j] <= 'C' ? p->rot_letter[j] : "AB"[j];
        col[j] = L - 'A';
    }
    if (col[0] == col[1])
        col[0] = 0, col[1] = 1;
    for (int i = 0; i < p->n; i++) {
        const gc_move_t *m = &p->m[i];
        const double k = m->flags & GC_F_INCH ? 1 / MM_PER_INCH : 1;
        double abc[3] = {0, 0, 0};
        abc[col[0]] = m->p[3], abc[col[1]] = m->p[4];
        int rc = 0;
        if (m->kind == GC_TRAVERSE || m->kind == GC_FEED)
            rc = fprintf(f, "%s %.6f %.6f %.6f %.6f %.6f %.6f\n",
                         m->kind == GC_TRAVERSE ? "TRAVERSE" : "FEED", m->p[0] * k, m->p[1] * k,
                         m->p[2] * k, abc[0], abc[1], abc[2]);
        else if (m->kind == GC_ARC) {
            const int *a = ax[(m->plane - 17)];
            rc = fprintf(f, "ARC %.6f %.6f %.6f %.6f %d %.6f %.6f %.6f %.6f\n", m->p[a[0]] * k,
                         m->p[a[1]] * k, m->c[0] * k, m->c[1] * k, m->turns, m->p[a[2]] * k,
                         abc[0], abc[1], abc[2]);
        }
        if (rc < 0)
            return cnc_error_set(CNC_EIO, "cannot write the motion file");
    }
    return 0;
}
