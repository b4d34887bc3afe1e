/* test_gcode_bounds.c — the reader's hardening: bounded canned-cycle expansion and
 * motion list, huge arcs kept as one entry, UTF-8 (a byte-order mark, comments) and non-ASCII
 * bytes outside comments, short messages for huge numbers, work offsets G54..G59 and the N=
 * set-up comment, rotary axis letters, feed warnings and the bounded note list. Every refusal is
 * checked for its line. */
#include "util/cnc_error.h"
#include "sim/gcode.h"
#include "workcell/workcell.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PRE "%\nG21 G90 G17\nG0 X0 Y0 Z5\nS1000 M3\n" /* 4 lines */

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int parse_o(const char *prog, size_t n, const gcode_opts_t *o, gc_prog_t *p)
{
    return gcode_parse(prog, n, "t.nc", o, p);
}

static int parse(const char *prog, gc_prog_t *p)
{
    gcode_opts_t o;
    gcode_opts_default(&o);
    return parse_o(prog, strlen(prog), &o, p);
}

/* Expect a refusal on `line` whose message contains every one of the `what` strings (NULL
 * ends them), one line, shorter than 200 characters. */
static void refuse_o(const char *prog, size_t n, const gcode_opts_t *o, int line, const char *what,
                     const char *what2)
{
    gc_prog_t p;
    int rc = parse_o(prog, n, o, &p);
    char tag[32];
    snprintf(tag, sizeof tag, "t.nc:%d: ", line);
    const char *e = cnc_last_error();
    CHECK(rc == CNC_EFORMAT, "'%.60s' accepted (rc %d)", prog, rc);
    if (rc == CNC_EFORMAT) {
        CHECK(strncmp(e, tag, strlen(tag)) == 0, "'%.60s': expected %s, got '%s'", prog, tag, e);
        CHECK(strstr(e, what) != NULL, "'%.60s': expected '%s', got '%s'", prog, what, e);
        CHECK(!what2 || strstr(e, what2) != NULL, "'%.60s': expected '%s', got '%s'", prog, what2,
              e);
        CHECK(strlen(e) < 200 && !strchr(e, '\n'), "message too long or not one line: '%s'", e);
    }
    gcode_free(&p);
}

static void refuse(const char *prog, int line, const char *what, const char *what2)
{
    gcode_opts_t o;
    gcode_opts_default(&o);
    refuse_o(prog, strlen(prog), &o, line, what, what2);
}

static int count_kind(const gc_prog_t *p, gc_kind_t k)
{
    int n = 0;
    for (int i = 0; i < p->n; i++)
        n += p->m[i].kind == k;
    return n;
}

static const gc_note_t *find_note(const gc_prog_t *p, const char *kind, int line)
{
    for (int i = 0; i < p->n_notes; i++)
        if (strcmp(p->notes[i].kind, kind) == 0 && (line < 0 || p->notes[i].line == line))
            return &p->notes[i];
    return NULL;
}

/* 1. canned cycles: the peck cap, its exact boundary, the per-program cap */
static void test_cycles(void)
{
    /* a line of 5e8 pecks (once 4 GB and a minute): refused at once */
    double t0 = now_s();
    refuse(PRE "G83 X0 Y0 Z-500 R1 Q0.000001 F100\nM30\n", 5, "G83 would need 5.01e+08 pecks",
           "(Q1e-06 over 501 mm); at most 10000");
    double dt = now_s() - t0;
    CHECK(dt < 1.0, "G83 with 5e8 pecks took %.3f s", dt);
    /* the same in inches names inches */
    refuse(PRE "G20\nG83 X0 Y0 Z-10 R0.1 Q0.00001 F4\nM30\n", 6, "over 10.1 in", "at most 10000");
    /* a Q lost in R's rounding would never move d: refused, and quickly */
    t0 = now_s();
    refuse(PRE "G83 X0 Y0 Z999999999.9 R1000000000 Q0.0000001 F100\nM30\n", 5, "G83 would need",
           NULL);
    CHECK(now_s() - t0 < 1.0, "G83 with a Q below R's rounding");
    /* the cap is the loop count: 10000 pecks pass, 10001 do not */
    gc_prog_t p;
    int rc = parse(PRE "G83 X0 Y0 Z-10000 R1 Q1 F100\nG80\nM30\n", &p);
    CHECK(rc == 0, "10000 pecks: %s", cnc_last_error());
    /* each peck: feed down, rapid out to R, rapid back to just above; then the last feed */
    CHECK(count_kind(&p, GC_FEED) == 10000 + 1, "10000 pecks: %d feeds", count_kind(&p, GC_FEED));
    gcode_free(&p);
    refuse(PRE "G83 X0 Y0 Z-10001 R1 Q1 F100\nM30\n", 5, "G83 would need 10002 pecks",
           "at most 10000");
    /* the modal cycle repeats on later lines: the per-program cap names the line that passes it
     * (max_moves lowered to 100,000 for the test; 9,000 pecks = 27,000+ entries a hole) */
    gcode_opts_t o;
    gcode_opts_default(&o);
    o.max_moves = 100000;
    const char *many = PRE "G83 X0 Y0 Z-8999 R1 Q1 F100\nX1\nX2\nX3\nX4\nX5\nG80\nM30\n";
    t0 = now_s();
    refuse_o(many, strlen(many), &o, 8, "more than 100000 motion entries", NULL);
    CHECK(now_s() - t0 < 2.0, "the program cap");
    /* the same program fits the default cap */
    rc = parse(many, &p);
    CHECK(rc == 0 && p.n > 100000 && p.n < 200000, "6 holes: rc %d, %d entries", rc, p.n);
    gcode_free(&p);
    /* unsupported expansions stay refused: G73, L repeats */
    refuse(PRE "G73 X0 Y0 Z-5 R1 Q1 F100\nM30\n", 5, "G73 is not supported", NULL);
    refuse(PRE "G81 X0 Y0 Z-5 R1 L1000000 F100\nM30\n", 5, "word 'L' is not supported", NULL);
}

/* 2. arcs: one entry each, whatever the radius and turns */
static void test_arcs(void)
{
    gc_prog_t p;
    int rc = parse(PRE "G1 F100\nG2 X0 Y0 I400\nM30\n", &p);
    CHECK(rc == 0, "I400: %s", cnc_last_error());
    CHECK(count_kind(&p, GC_ARC) == 1, "I400: %d arcs", count_kind(&p, GC_ARC));
    for (int i = 0; i < p.n; i++)
        if (p.m[i].kind == GC_ARC)
            CHECK(p.m[i].c[0] == 400 && p.m[i].c[1] == 0 && p.m[i].turns == -1 &&
                      p.m[i].p[0] == 0 && p.m[i].p[1] == 0 && p.m[i].line == 6,
                  "I400: centre %g %g turns %d", p.m[i].c[0], p.m[i].c[1], p.m[i].turns);
    gcode_free(&p);
    /* the largest number, 1000 turns, in inches: still one entry, read at once */
    double t0 = now_s();
    rc = parse(PRE "G20 G1 F4\nG3 X0 Y0 Z-1 I1000000000 P1000\nM30\n", &p);
    CHECK(rc == 0 && now_s() - t0 < 0.5, "I1e9 P1000: %s", cnc_last_error());
    CHECK(count_kind(&p, GC_ARC) == 1 && p.n < 16, "I1e9: %d arcs, %d entries",
          count_kind(&p, GC_ARC), p.n);
    for (int i = 0; i < p.n; i++)
        if (p.m[i].kind == GC_ARC)
            CHECK(fabs(p.m[i].c[0] - 2.54e10) < 1 && p.m[i].turns == 1000 &&
                      fabs(p.m[i].p[2] + 25.4) < 1e-9,
                  "I1e9 in: centre %g turns %d z %g", p.m[i].c[0], p.m[i].turns, p.m[i].p[2]);
    /* 1000 turns of 2.54e10 mm radius at 101.6 mm/min: warned about */
    CHECK(find_note(&p, "feed", 6) != NULL, "no long-move note on line 6");
    gcode_free(&p);
    /* a radius arc of the largest radius: the centre is far, the data exact enough */
    rc = parse(PRE "G1 F100\nG2 X10 Y0 R1000000000\nM30\n", &p);
    CHECK(rc == 0 && count_kind(&p, GC_ARC) == 1, "R1e9: %s", cnc_last_error());
    for (int i = 0; i < p.n; i++)
        if (p.m[i].kind == GC_ARC)
            CHECK(fabs(p.m[i].c[0] - 5) < 1e-6 && fabs(p.m[i].c[1] + 1e9) < 1,
                  "R1e9: centre %g %g", p.m[i].c[0], p.m[i].c[1]);
    CHECK(!find_note(&p, "feed", -1), "a 10 mm arc warned about");
    gcode_free(&p);
    /* huge values in arc messages come out in %g */
    refuse(PRE "G2 X900000000 Y0 I1 J0 F100\nM30\n", 5, "differs from the radius", "(9e+08)");
    refuse(PRE "G2 X900000000 Y0 R2 F100\nM30\n", 5, "arc radius 2 is too small",
           "(needs 4.5e+08)");
}

/* 3. UTF-8: a byte-order mark, comments in any language; non-ASCII outside comments refused */
static void test_utf8(void)
{
    gc_prog_t p;
    const char *bom = "\xef\xbb\xbf" PRE "G1 X1 F100\nM30\n";
    int rc = parse(bom, &p);
    CHECK(rc == 0 && p.ended, "BOM: %s", cnc_last_error());
    gcode_free(&p);
    /* the lines still count from the mark's line; the column counts the file's bytes */
    refuse("\xef\xbb\xbf" "G0 X1 \xc3\xa9\nM30\n", 1, "bad character 0xc3 (column 10)",
           "comments only");
    refuse("\xef\xbb\xbf" "%\nG21\nG0 Q\nM30\n", 3, "Q", NULL);
    /* a mark anywhere else is a stray byte */
    refuse(PRE "\xef\xbb\xbf" "G0 X1\nM30\n", 5, "bad character 0xef (column 1)", NULL);
    /* UTF-8 in both comment kinds, and in a message (kept) */
    const char *u = PRE "(Fräser Ø6 — 工具 😀)\nG1 X1 F100 ; Schlichten: Zeile 6 ✓\n"
                        "(MSG,Bitte Späne entfernen)\nM30\n";
    rc = parse(u, &p);
    CHECK(rc == 0 && p.ended, "UTF-8 comments: %s", cnc_last_error());
    int msg = 0;
    for (int i = 0; i < p.n; i++)
        if (p.m[i].kind == GC_MESSAGE)
            msg = p.m[i].text && strcmp(p.m[i].text, "Bitte Späne entfernen") == 0;
    CHECK(msg, "the UTF-8 message");
    gcode_free(&p);
    /* a non-ASCII byte in a word, in a number, at the line's start */
    refuse(PRE "G1 X1\xc2\xb5 F100\nM30\n", 5, "bad character 0xc2 (column 6)", "comments only");
    refuse(PRE "G1 X1 F1\xc3\x9f\nM30\n", 5, "bad character 0xc3", NULL);
    refuse(PRE "\xe2\x80\x8bG1 X1\nM30\n", 5, "bad character 0xe2 (column 1)", NULL);
    /* ill-formed UTF-8 in comments: a Latin-1 byte, an overlong '/', a surrogate, a cut
     * sequence, past U+10FFFF, DEL */
    refuse(PRE "(Fr\xe4ser)\nM30\n", 5, "bad UTF-8 byte 0xe4 in a comment (column 4)", NULL);
    refuse(PRE "; \xc0\xaf\nM30\n", 5, "bad UTF-8 byte 0xc0", NULL);
    refuse(PRE "(\xed\xa0\x80)\nM30\n", 5, "bad UTF-8 byte 0xed", NULL);
    refuse(PRE "; ab\xe2\x82\nM30\n", 5, "bad UTF-8 byte 0xe2 in a comment (column 5)", NULL);
    refuse(PRE "(\xf4\x90\x80\x80)\nM30\n", 5, "bad UTF-8 byte 0xf4", NULL);
    refuse(PRE "(a\x7f)\nM30\n", 5, "bad character 0x7f in a comment (column 3)", NULL);
    /* a NUL is still refused with its column */
    const char nul[] = PRE "G0 X1\0\nM30\n";
    gcode_opts_t o;
    gcode_opts_default(&o);
    refuse_o(nul, sizeof nul - 1, &o, 5, "bad character 0x00 (column 6)", NULL);
}

/* 4. huge numbers: short messages with %g */
static void test_numbers(void)
{
    char prog[512];
    /* "X1e300" written out: 301 digits, longer than a number may be */
    char digits[302];
    digits[0] = '1';
    memset(digits + 1, '0', 300);
    digits[301] = 0;
    snprintf(prog, sizeof prog, "%sG0 X%.240s\nM30\n", PRE, digits);
    refuse(prog, 5, "number after 'X' is too long", NULL);
    /* 31 digits fit the number syntax but not GCODE_MAX_NUMBER: echoed as 1e+30 */
    snprintf(prog, sizeof prog, "%sG0 Y%.31s\nM30\n", PRE, digits);
    refuse(prog, 5, "number 1e+30 after 'Y' is too large (limit 1e+09)", NULL);
    snprintf(prog, sizeof prog, "%sG1 F-%.31s\nM30\n", PRE, digits);
    refuse(prog, 5, "is too large", NULL);
    /* RS274 numbers have no exponent: 1e300 is X1 and a word E */
    refuse(PRE "G0 X1e300\nM30\n", 5, "word 'E' is not supported", NULL);
    /* the set-up comment's numbers are strtod's: 1e300 is read and echoed short */
    refuse(PRE "(CNCNET SETUP N=2 RX=1e300 RY=0 RZ=0)\nM30\n", 5, "RX=1e+300 is out of range",
           NULL);
    refuse(PRE "(CNCNET SETUP N=1e300 RX=0 RY=0 RZ=0)\nM30\n", 5, "N=1e+300", "1..999");
    refuse(PRE "G81 X0 Y0 Z900000000 R-900000000 F100\nM30\n", 5,
           "canned cycle R -9e+08 is below its Z bottom 9e+08", NULL);
}

/* 5. work offsets and set-ups */
static void test_wcs_setup(void)
{
    gc_prog_t p;
    int rc = parse(PRE "G1 X1 F100\nG55 G1 X2\nG59 X3\nG54 X4\n"
                       "(CNCNET SETUP A=90 B=-45)\n(CNCNET SETUP N=2 RX=90 RY=0 RZ=-45)\n"
                       "(cncnet setup rz=30 n=3 ry=-7.5 rx=0)\nM30\n",
                   &p);
    CHECK(rc == 0, "wcs/setup: %s", cnc_last_error());
    int checked = 0, setups = 0;
    for (int i = 0; i < p.n; i++) {
        const gc_move_t *m = &p.m[i];
        if (m->kind == GC_FEED) {
            int want = m->line == 6 ? 1 : m->line == 7 ? 5 : 0;
            CHECK(m->wcs == want, "line %d: wcs %d, expected %d", m->line, m->wcs, want);
            checked++;
        }
        if (m->kind == GC_SETUP) {
            setups++;
            if (m->line == 9)
                CHECK(m->setup_n == 0 && m->p[3] == 90 && m->p[4] == -45, "A=/B= form");
            if (m->line == 10)
                CHECK(m->setup_n == 2 && m->setup_rot[0] == 90 && m->setup_rot[1] == 0 &&
                          m->setup_rot[2] == -45 && m->p[3] == 0 && m->p[4] == 0,
                      "N=2: n %d rot %g %g %g", m->setup_n, m->setup_rot[0], m->setup_rot[1],
                      m->setup_rot[2]);
            if (m->line == 11)
                CHECK(m->setup_n == 3 && m->setup_rot[0] == 0 && m->setup_rot[1] == -7.5 &&
                          m->setup_rot[2] == 30,
                      "N=3 in lower case and any order");
        }
    }
    CHECK(checked == 4 && setups == 3, "%d feeds, %d set-ups", checked, setups);
    CHECK(find_note(&p, "work-offset", 6) != NULL, "the G55 warning");
    gcode_free(&p);
    refuse(PRE "(CNCNET SETUP N=2 RX=90 RY=0)\nM30\n", 5, "incomplete set-up comment", NULL);
    refuse(PRE "(CNCNET SETUP N=2 RX=90 RY=0 RZ=0 A=5)\nM30\n", 5, "mixes A=/B=", NULL);
    refuse(PRE "(CNCNET SETUP N=0 RX=0 RY=0 RZ=0)\nM30\n", 5, "N=0", "1..999");
    refuse(PRE "(CNCNET SETUP N=2.5 RX=0 RY=0 RZ=0)\nM30\n", 5, "N=2.5", NULL);
    refuse(PRE "(CNCNET SETUP N=2 RX=4000 RY=0 RZ=0)\nM30\n", 5, "RX=4000 is out of range",
           NULL);
    refuse(PRE "(CNCNET SETUP N=2 RX=1 RX=2 RY=0 RZ=0)\nM30\n", 5, "RX= twice", NULL);
    refuse(PRE "(CNCNET SETUP N=2 RX=nan RY=0 RZ=0)\nM30\n", 5, "RX=nan is out of range", NULL);
    refuse(PRE "(CNCNET SETUP N=2 RX=9deg RY=0 RZ=0)\nM30\n", 5, "bad number after RX=", NULL);
    refuse(PRE "(CNCNET SETUP A=1)\nM30\n", 5, "incomplete set-up comment", NULL);
    refuse(PRE "(CNCNET SETUP C=1 B=2)\nM30\n", 5, "bad set-up comment near 'C=1", NULL);
    refuse(PRE "(CNCNET SETUP A=0 B=0)(CNCNET SETUP N=2 RX=0 RY=0 RZ=0)\nM30\n", 5,
           "two set-up comments", NULL);
}

/* 6. rotary letters */
static void test_rotary(void)
{
    gc_prog_t p;
    int rc = parse(PRE "G0 A30 B-20\nM30\n", &p);
    CHECK(rc == 0, "A B: %s", cnc_last_error());
    const gc_move_t *m = &p.m[p.n - 2];
    CHECK(m->kind == GC_TRAVERSE && m->p[3] == 30 && m->p[4] == -20, "A -> p[3], B -> p[4]");
    gcode_free(&p);
    refuse(PRE "G0 C10\nM30\n", 5, "C: this machine has no C axis (axes A, B)", NULL);
    refuse(PRE "G0 A1 A2\nM30\n", 5, "repeated A word", NULL);
    /* a machine file on an A/B machine: the same */
    machfile_t mf;
    machfile_default(&mf);
    gcode_opts_t o;
    gcode_opts_default(&o);
    o.mach = &mf;
#if GCODE_MACH_ROT_LETTER
    mf.rot_letter[0] = 'A', mf.rot_letter[1] = 'B';
#endif
    const char *c = PRE "G0 X1\nG0 C10\nM30\n";
    refuse_o(c, strlen(c), &o, 6, "C: this machine has no C axis (axes A, B)", NULL);
    const char *ab = PRE "G0 B10 A-5\nM30\n";
    rc = parse_o(ab, strlen(ab), &o, &p);
    CHECK(rc == 0 && p.m[p.n - 2].p[3] == -5 && p.m[p.n - 2].p[4] == 10, "A/B machine: %s",
          cnc_last_error());
    gcode_free(&p);
#if GCODE_MACH_ROT_LETTER
    /* an A/C machine: C goes to p[4], B is refused */
    mf.rot_letter[0] = 'A', mf.rot_letter[1] = 'C';
    const char *ac = PRE "G0 A30 C-20\nM30\n";
    rc = parse_o(ac, strlen(ac), &o, &p);
    CHECK(rc == 0 && p.m[p.n - 2].p[3] == 30 && p.m[p.n - 2].p[4] == -20, "A/C: %s",
          cnc_last_error());
    /* the motion as rs274 prints it: x y z a b c, C in its own column */
    FILE *f = tmpfile();
    char buf[4096] = "";
    if (f) {
        CHECK(gcode_write_motion(f, &p) == 0, "write motion");
        rewind(f);
        size_t got = fread(buf, 1, sizeof buf - 1, f);
        buf[got] = 0;
        fclose(f);
    }
    CHECK(strstr(buf, "TRAVERSE 0.000000 0.000000 5.000000 30.000000 0.000000 -20.000000\n"),
          "A/C motion: %s", buf);
    gcode_free(&p);
    const char *b = PRE "G0 B10\nM30\n";
    refuse_o(b, strlen(b), &o, 5, "B: this machine has no B axis (axes A, C)", NULL);
    const char *arc = PRE "G2 X1 Y0 I0.5 C3 F100\nM30\n";
    refuse_o(arc, strlen(arc), &o, 5, "A or C word in an arc", NULL);
    mf.rot_letter[0] = 'B', mf.rot_letter[1] = 'C';
    const char *bc = PRE "G0 B30 C-20\nM30\n";
    rc = parse_o(bc, strlen(bc), &o, &p);
    CHECK(rc == 0 && p.m[p.n - 2].p[3] == 30 && p.m[p.n - 2].p[4] == -20, "B/C: %s",
          cnc_last_error());
    gcode_free(&p);
    const char *a = PRE "G0 A10\nM30\n";
    refuse_o(a, strlen(a), &o, 5, "A: this machine has no A axis (axes B, C)", NULL);
#else
    printf("rotary letters from the machine file: not switched on (GCODE_MACH_ROT_LETTER 0)\n");
#endif
}

/* 7. feeds: warned below GCODE_MIN_FEED, refused at zero or below */
static void test_feeds(void)
{
    gc_prog_t p;
    int rc = parse(PRE "G1 X1 F0.000001\nG1 X2 F0.1\nG20\nG1 X0.1 F0.001\nM30\n", &p);
    CHECK(rc == 0, "slow feeds: %s", cnc_last_error());
    const gc_note_t *n = find_note(&p, "feed", 5);
    CHECK(n && n->level == GC_NOTE_WARNING && strstr(n->text, "F1e-06") &&
              strstr(n->text, "below 0.1 mm/min"),
          "F0.000001: %s", n ? n->text : "no note");
    CHECK(!find_note(&p, "feed", 6), "F0.1 warned about");
    n = find_note(&p, "feed", 8);
    CHECK(n && strstr(n->text, "0.0254 mm/min"), "G20 F0.001: %s", n ? n->text : "no note");
    gcode_free(&p);
    refuse(PRE "G1 X1 F0\nM30\n", 5, "F0: the feed rate must be positive", NULL);
    refuse(PRE "G1 X1 F-5\nM30\n", 5, "F-5: the feed rate must be positive", NULL);
    refuse(PRE "G1 X1 F-0\nM30\n", 5, "must be positive", NULL);
    /* a refused line changes nothing (grbl): the moves before it stand, none from it */
    rc = parse(PRE "G1 X1 F100\nG1 X2 F0\nM30\n", &p);
    CHECK(rc == CNC_EFORMAT && p.n > 0 && p.m[p.n - 1].line == 5, "refused line left moves");
    gcode_free(&p);
    /* one long straight move: 1e9 mm at 1 mm/min */
    rc = parse(PRE "G1 X1000000000 F1\nG1 X0 F1000000\nM30\n", &p);
    CHECK(rc == 0 && find_note(&p, "feed", 5) && !find_note(&p, "feed", 6), "long move note");
    gcode_free(&p);
}

/* the reader's note list is bounded */
static void test_notes(void)
{
    const int lines = 3 * GCODE_MAX_NOTES;
    size_t cap = (size_t)lines * 8 + 64, n = 0;
    char *prog = malloc(cap);
    CHECK(prog != NULL, "malloc");
    if (!prog)
        return;
    n += (size_t)snprintf(prog + n, cap - n, "T2 M6\n");
    for (int i = 0; i < lines; i++)
        n += (size_t)snprintf(prog + n, cap - n, "G43 H1\n"); /* a warning and an error each */
    n += (size_t)snprintf(prog + n, cap - n, "M30\n");
    gc_prog_t p;
    gcode_opts_t o;
    gcode_opts_default(&o);
    int rc = parse_o(prog, n, &o, &p);
    CHECK(rc == 0, "notes: %s", cnc_last_error());
    CHECK(p.n_notes == GCODE_MAX_NOTES, "%d notes kept", p.n_notes);
    const gc_note_t *last = &p.notes[p.n_notes - 1];
    CHECK(strcmp(last->kind, "notes") == 0 && last->level == GC_NOTE_ERROR &&
              strstr(last->text, "are not listed"),
          "last note: %s %d %s", last->kind, last->level, last->text);
    gcode_free(&p);
    free(prog);
}

/* The header's tool list with assembly lines (post.c writes them; workcell.h columns): the reader
 * gives the listed tool its flutes, neck, shank and holder stack, and a mill its max_doc (doc=);
 * a bad column or an assembly of an unlisted tool is a bad line. */
static void test_header_assembly(void)
{
    gc_prog_t p;
    int rc = parse("(T12 mill D3.000 L108.000 F400 S16000 3mm long reach)\n"
                   "(T12 ASSEMBLY flute=6 shank=6 neck=2.8x30)\n"
                   "(T12 ASSEMBLY holder=28x18,32-42x37,63x15)\n"
                   "G21 G90 G17\nM30\n",
                   &p);
    CHECK(rc == 0, "%s", cnc_last_error());
    CHECK(p.n_tools == 1, "tools %d", p.n_tools);
    if (rc == 0 && p.n_tools == 1) {
        tool_t t = p.tools[0];
        CHECK(tools_default_assembly(&t) == 0, "%s", cnc_last_error());
        CHECK_NEAR(t.flute_len, 6, 0, "flute from the header");
        CHECK_NEAR(t.reach, 30, 0, "neck reach from the header");
        CHECK_NEAR(t.holder_len, 70, 1e-12, "holder stack from the header");
        CHECK_NEAR(t.stickout, 38, 1e-12, "stick-out from the header");
    }
    gcode_free(&p);
    refuse("(T12 mill D3.000 L108.000)\n(T12 ASSEMBLY flute=-1)\nM30\n", 2, "flute", NULL);
    refuse("(T12 mill D3.000 L108.000)\n(T12 ASSEMBLY colour=red)\nM30\n", 2,
           "unknown tool column", NULL);
    refuse("(T12 mill D3.000 L108.000)\n(T7 ASSEMBLY flute=6)\nM30\n", 2,
           "before the tool list entry of T7", NULL);
    /* the post's doc= (a mill's max_doc, for the overload check): read in either case, absent
     * in older programs (0: no check); a depth that is no number, not positive or past 1 m is a
     * bad line */
    rc = parse("(T12 mill D3.000 L108.000)\n(T12 ASSEMBLY flute=6 doc=0.5)\n"
               "(T3 MILL D4.000 L95.000)\n(T3 ASSEMBLY FLUTE=12 DOC=1)\n"
               "(T5 mill D6.000 L100.000)\n(T5 ASSEMBLY flute=18)\nM30\n",
               &p);
    CHECK(rc == 0 && p.n_tools == 3, "doc=: %s", cnc_last_error());
    if (rc == 0 && p.n_tools == 3)
        CHECK(p.tools[0].max_doc == 0.5 && p.tools[1].max_doc == 1 && p.tools[2].max_doc == 0,
              "doc= read: %g %g %g", p.tools[0].max_doc, p.tools[1].max_doc, p.tools[2].max_doc);
    gcode_free(&p);
    static const char *bad_doc[] = {"doc=0", "doc=-1", "doc=nan", "doc=inf", "doc=1e300",
                                    "doc=1001", "doc=", "doc=2mm", "DOC=0.0001"};
    for (size_t i = 0; i < sizeof bad_doc / sizeof *bad_doc; i++) {
        char prog[160];
        snprintf(prog, sizeof prog, "(T12 mill D3.000 L108.000)\n(T12 ASSEMBLY flute=6 %s)\nM30\n",
                 bad_doc[i]);
        refuse(prog, 2, "max depth of cut: expected mm in 0.001..1000", NULL);
    }
}

/* A work offset after a set-up comment is that set-up's own touch-off: no assumption to warn
 * about (docs/sim.md "Set-ups"); before one it is (it is taken equal to G54). */
static void test_setup_offset(void)
{
    gc_prog_t p;
    int rc = parse(PRE "G53 G0 Z0\nM5\n(CNCNET SETUP N=2 RX=180 RY=0 RZ=0)\nG55\nM3 S1000\n"
                       "G1 X5 F100\nM30\n",
                   &p);
    CHECK(rc == 0, "%s", cnc_last_error());
    CHECK(find_note(&p, "work-offset", -1) == NULL, "no work-offset warning after a set-up");
    gcode_free(&p);
}

int main(void)
{
    test_cycles();
    test_arcs();
    test_utf8();
    test_numbers();
    test_wcs_setup();
    test_rotary();
    test_feeds();
    test_notes();
    test_header_assembly();
    test_setup_offset();
    return test_report("test_gcode_bounds");
}
