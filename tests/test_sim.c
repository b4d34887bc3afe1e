/* test_sim.c — the G-code interpreter (gcode.h) and the dry-run simulator (sim.h): motion
 * against hand-computed values, line-numbered refusals, known-answer cuts against their closed
 * forms (slot, pocket, arc, drilled hole, rotated cut), each check found on its line, the whole
 * chain plan → post → sim against carving the plan directly, and a fuzz of mutated programs. */
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "sim/gcode.h"
#include "gen/gen.h"
#include "workcell/workcell.h"
#include "plan/plan.h"
#include "post/post.h"
#include "sim/sim.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A tool table: T1 6 mm mill (length 50), T2 4 mm drill, T3 10 mm mill. */
static const char *tools_text =
    "1 mill 6 50 2 2 800 200 12000 six\n"
    "2 drill 4 60 2 4 150 150 6000 four\n"
    "3 mill 10 70 3 3 900 300 9000 ten\n";

static int parse(const char *prog, const tool_lib_t *lib, gc_prog_t *p)
{
    gcode_opts_t o;
    gcode_opts_default(&o);
    if (lib) {
        o.tools = lib->t;
        o.n_tools = lib->n;
    }
    o.machine_zero[2] = 500; /* the default machine's Z top */
    return gcode_parse(prog, strlen(prog), "t.nc", &o, p);
}

/* Expect a refusal on `line` whose message contains `what`. */
static void refuse(const char *prog, int line, const char *what)
{
    gc_prog_t p;
    int rc = parse(prog, NULL, &p);
    char tag[32];
    snprintf(tag, sizeof tag, "t.nc:%d:", line);
    CHECK(rc == CNC_EFORMAT, "'%s' accepted", prog);
    CHECK(strstr(cnc_last_error(), tag) != NULL, "'%s': expected %s, got '%s'", prog, tag,
          cnc_last_error());
    CHECK(strstr(cnc_last_error(), what) != NULL, "'%s': expected '%s', got '%s'", prog, what,
          cnc_last_error());
    gcode_free(&p);
}

static const gc_move_t *nth_motion(const gc_prog_t *p, int k)
{
    for (int i = 0; i < p->n; i++)
        if (p->m[i].kind == GC_TRAVERSE || p->m[i].kind == GC_FEED || p->m[i].kind == GC_ARC)
            if (k-- == 0)
                return &p->m[i];
    return NULL;
}

static void test_interpreter(const tool_lib_t *lib)
{
    gc_prog_t p;
    /* units, incremental moves, a radius arc (centre by hand: from (10,0) to (0,10) with R10
     * clockwise... counter-clockwise G3 R10 around the origin), inches */
    const char *prog = "%\n"
                       "G21 G90 G17\n"
                       "G0 X10 Y0 Z5\n"
                       "G3 X0 Y10 R10 F100\n"
                       "G91 G1 X-5 Y-5 Z-1\n"
                       "G90 G20 G1 X1 Y2\n"
                       "G21 T1 M6\n"
                       "G43 H1\n"
                       "G0 X0\n"
                       "M30\n%\n";
    CHECK(parse(prog, lib, &p) == 0, "%s", cnc_last_error());
    const gc_move_t *m = nth_motion(&p, 1);
    CHECK(m && m->kind == GC_ARC, "arc");
    if (m) {
        CHECK_NEAR(m->c[0], 0, 1e-9, "R arc centre x");
        CHECK_NEAR(m->c[1], 0, 1e-9, "R arc centre y");
        CHECK(m->turns == 1, "G3 turns %d", m->turns);
        CHECK(m->line == 4, "arc line %d", m->line);
    }
    m = nth_motion(&p, 2);
    CHECK(m && fabs(m->p[0] + 5) < 1e-12 && fabs(m->p[1] - 5) < 1e-12 && fabs(m->p[2] - 4) < 1e-12,
          "G91 move");
    m = nth_motion(&p, 3);
    CHECK(m && fabs(m->p[0] - 25.4) < 1e-12 && fabs(m->p[1] - 50.8) < 1e-12 && (m->flags & GC_F_INCH),
          "G20 move in inches");
    /* G43 H1 (50 mm): the machine stays, the program Z drops by 50 */
    m = nth_motion(&p, 4);
    CHECK(m && fabs(m->p[2] - (4 - 50)) < 1e-12, "G43 shifts Z: %g", m ? m->p[2] : NAN);
    CHECK(p.ended && p.end_line == 10, "end at M30 line %d", p.end_line);
    gcode_free(&p);

    /* canned cycle G81 expanded as LinuxCNC does (G98 from Z5 with R2) */
    CHECK(parse("G21 G90\nG0 X0 Y0 Z5\nG98 G81 X5 Y5 Z-6 R2 F150\nX15\nG80\nM2\n", lib, &p) == 0,
          "%s", cnc_last_error());
    int nf = 0, nt = 0;
    for (int i = 0; i < p.n; i++)
        nf += p.m[i].kind == GC_FEED, nt += p.m[i].kind == GC_TRAVERSE;
    CHECK(nf == 2 && nt == 1 + 2 * 3, "G81: %d feeds, %d traverses", nf, nt);
    m = nth_motion(&p, 3);
    CHECK(m && m->kind == GC_FEED && m->p[2] == -6 && m->line == 3, "G81 feed to the bottom");
    m = nth_motion(&p, 4);
    CHECK(m && m->kind == GC_TRAVERSE && m->p[2] == 5, "G98 back to the initial Z");
    gcode_free(&p);

    /* refusals, each on its line */
    refuse("G21\nG0 G1 X1\n", 2, "same modal group");
    refuse("G21\nG0 X1 Y2 X3\n", 2, "repeated X word");
    refuse("G21\nG41 X1\n", 2, "G41 is not supported");
    refuse("G0 X1\nM7\n", 2, "M7 is not supported");
    refuse("X10\n", 1, "no motion mode");
    refuse("G0 X1 P5\n", 1, "P word with no");
    refuse("G1 X1 F10 Q2\n", 1, "Q word with no G83");
    refuse("G0 X1\nG4\n", 2, "G4 needs a P word");
    refuse("G0 X0 Y0\nG2 X10 Y0 I1 J0\n", 2, "differs from the radius");
    refuse("G17 G2 X1 Y1 I1 K1 F10\n", 1, "K word in an arc in the XY plane");
    refuse("G0 X1\nG81 X1 Y1 Z-1 F10\n", 2, "no R");
    refuse("G0 X#1\n", 1, "parameters");
    refuse("o100 sub\n", 1, "O-words");
    refuse("G0 X1..2\n", 1, "bad number");
    refuse("G0 X1e5\n", 1, "word 'E' is not supported");
    refuse("G0 X99999999999\n", 1, "too large");
    refuse("G0 X1 (open\n", 1, "no closing");
    refuse("G0 X1\nG0 \x01X2\n", 2, "bad character 0x01");
    refuse("G0 X1\nG1.5 X2\n", 2, "G1.5 is not supported");
    refuse("G0 X1\nG68.2 X0 Y0 Z0 I0 J45 K0\n", 2, "tilted work plane");
    refuse("G91 G53 G0 Z0\n", 1, "incremental");
    refuse("G0 X1\nM200\n", 2, "greater than 199");
    refuse("G0 N10 X1\n", 1, "N word is not at the start");
    char *longl = malloc(300);
    memset(longl, 'X', 299);
    longl[0] = 'G', longl[1] = '0', longl[299] = 0;
    refuse(longl, 1, "line too long (299 characters");
    free(longl);

    /* --allow downgrades a code to a warning */
    gcode_opts_t o;
    gcode_opts_default(&o);
    o.allow = "m7,G61.1";
    const char *pa = "G0 X1\nM7\nG61.1\nM2\n";
    CHECK(gcode_parse(pa, strlen(pa), "a.nc", &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_notes == 2 && p.notes[0].line == 2 && p.notes[1].line == 3, "allow notes %d", p.n_notes);
    gcode_free(&p);
}

/* ---- the simulator ------------------------------------------------------------------------- */

/* Parse prog and simulate it with the options so. */
static int run_opts(const char *prog, sim_opts_t *so, sim_result_t *r)
{
    gc_prog_t p;
    gcode_opts_t go;
    sim_gcode_opts(so, &go);
    int rc = gcode_parse(prog, strlen(prog), "k.nc", &go, &p);
    if (rc == 0)
        rc = sim_run(&p, so, r);
    gcode_free(&p);
    return rc;
}

/* fix: the machine's workholding (MF_FIX_VISE is the default; MF_FIX_NONE where a test is about
 * something else and its cut would legitimately reach the vise); lib NULL: the program's own
 * tool list */
static int run_fix(const char *prog, const tool_lib_t *lib, double sx, double sy, double sz,
                   int fix, sim_result_t *r)
{
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach.fix.kind = (mf_fixture_kind_t)fix;
    so.stock_mm[0] = sx, so.stock_mm[1] = sy, so.stock_mm[2] = sz;
    if (lib) { /* else the tool list in the program's comments, as the post writes it */
        so.tools = lib->t;
        so.n_tools = lib->n;
    }
    return run_opts(prog, &so, r);
}

/* run_fix without a fixture, on a machine whose link feed is `link` mm/min (0: none). */
static int run_link(const char *prog, const tool_lib_t *lib, double link, sim_result_t *r)
{
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach.fix.kind = MF_FIX_NONE;
    so.mach.link_feed = link;
    so.stock_mm[0] = 40, so.stock_mm[1] = 20, so.stock_mm[2] = 10;
    so.tools = lib->t;
    so.n_tools = lib->n;
    return run_opts(prog, &so, r);
}

static int run(const char *prog, const tool_lib_t *lib, double sx, double sy, double sz,
               sim_result_t *r)
{
    return run_fix(prog, lib, sx, sy, sz, MF_FIX_VISE, r);
}

static int has_finding(const sim_result_t *r, const char *kind, int line)
{
    for (int i = 0; i < r->n_notes; i++)
        if (strcmp(r->notes[i].kind, kind) == 0 && r->notes[i].line == line)
            return 1;
    return 0;
}

/* Is the part point x (mm from the stock centre) still material? */
static int material_at(const sim_result_t *r, double x, double y, double z)
{
    const double h = r->h;
    int i = (int)floor((x - r->g.lo[0]) / h), j = (int)floor((y - r->g.lo[1]) / h);
    int k = (int)floor((z - r->g.lo[2]) / h);
    return r->occ[((size_t)i * r->g.n[1] + j) * r->g.n[2] + k];
}

#define START "%\nG21 G90 G17 G94\nG53 G0 Z0\n"

/* The grid samples cell centres, so a cut from work Z `zb` up to `zt` (stock top at work Z0,
 * part-frame top at +sz/2) holds as many cells as there are centres in between: the closed-form
 * thickness as the grid sees it. */
static double cells_between(const sim_result_t *r, double sz, double zb, double zt)
{
    int c = 0;
    for (int k = 0; k < r->g.n[2]; k++) {
        double z = r->g.lo[2] + (k + 0.5) * r->h - 0.5 * sz; /* work z */
        c += z > zb && z < zt;
    }
    return c * r->h;
}

static void test_known_answers(const tool_lib_t *lib)
{
    sim_result_t r;
    /* a slot: 6 mm cutter, 20 mm long, 2 mm deep: (20·6 + π·3²)·2 mm³ (stock 40x20x10, top at
     * Z0; cell 40/256 mm, so the voxel count is within ~1%) */
    const char *slot = START "T1 M6\nG43 H1\nS12000 M3\nG0 X-10 Y0\nZ2\nG1 Z-2 F200\nX10 F800\n"
                             "G0 Z2\nM5\nG53 G0 Z0\nM30\n%\n";
    CHECK(run(slot, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    double v = (20 * 6 + M_PI * 9) * cells_between(&r, 10, -2, 0);
    CHECK(fabs(r.removed_mm3 - v) < 0.02 * v, "slot: removed %.2f mm³, closed form %.2f", r.removed_mm3, v);
    CHECK(r.n_errors == 0, "slot: %d errors (%s)", r.n_errors, r.n_notes ? r.notes[0].text : "");
    /* cycle time: rapids at 10000 mm/min, feeds at F, one tool change of 6 s */
    double feed_t = 4.0 / 200 * 60 + 20.0 / 800 * 60;
    CHECK_NEAR(r.feed_s, feed_t, 1e-9, "slot: feed time");
    CHECK_NEAR(r.tool_change_s, 6, 1e-12, "slot: tool change time");
    CHECK(r.n_tools == 1 && fabs(r.tool[0].cut_mm - 24) < 1e-9, "slot: cut length");
    sim_free(&r);

    /* a pocket: a 6 mm cutter around a 10x6 mm rectangle of tool centres, then its middle line,
     * 1 mm deep, cleans a (10+6)x(6+6) box with corners rounded to r=3:
     * area = 16·12 − (4 − π)·9 */
    const char *pocket = START "T1 M6\nG43 H1\nS12000 M3\nG0 X-5 Y-3\nZ1\nG1 Z-1 F200\n"
                               "X5 F800\nY3\nX-5\nY-3\nG1 Y0\nX5\nG0 Z2\nM5\nG53 G0 Z0\nM30\n";
    CHECK(run(pocket, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    v = (16 * 12 - (4 - M_PI) * 9) * cells_between(&r, 10, -1, 0);
    CHECK(fabs(r.removed_mm3 - v) < 0.03 * v, "pocket: removed %.2f, closed form %.2f", r.removed_mm3, v);
    sim_free(&r);

    /* an arc: a full circle of radius 5 (G2 with I) at depth 1 with a 6 mm cutter makes an
     * annulus π(8² − 2²) */
    const char *arc = START "T1 M6\nG43 H1\nS12000 M3\nG0 X5 Y0\nZ1\nG1 Z-1 F200\n"
                            "G2 X5 Y0 I-5 J0 F800\nG0 Z2\nM5\nG53 G0 Z0\nM30\n";
    CHECK(run(arc, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    v = M_PI * (64 - 4) * cells_between(&r, 10, -1, 0);
    CHECK(fabs(r.removed_mm3 - v) < 0.02 * v, "arc: removed %.2f, closed form %.2f", r.removed_mm3, v);
    CHECK(!material_at(&r, 0, 7.5, 4.5) && material_at(&r, 0, 0, 4.5) && material_at(&r, 0, 8.5, 4.5),
          "arc: the annulus is cut between radii 2 and 8");
    CHECK_NEAR(r.feed_s, 2.0 / 200 * 60 + 2 * M_PI * 5 / 800 * 60, 1e-9, "arc: feed time");
    sim_free(&r);

    /* a drilled hole: G81 with a 4 mm 118° drill, its tip at Z-5: the full diameter down to
     * Z-5 + tip (tip = 2 / tan 59° = 1.2017, docs/tools.md "Drills"), the cone below it:
     * π·2²·(5 − tip) + π·2²·tip / 3 */
    const char *drill = START "T2 M6\nG43 H2\nS6000 M3\nG0 X3 Y2\nZ5\nG98 G81 X3 Y2 Z-5 R2 F150\n"
                              "G80\nM5\nG53 G0 Z0\nM30\n";
    CHECK(run(drill, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    const double tip = 2 / tan(59 * M_PI / 180);
    v = M_PI * 4 * (cells_between(&r, 10, -5 + tip, 0) + tip / 3);
    CHECK(fabs(r.removed_mm3 - v) < 0.03 * v, "drill: removed %.2f, closed form %.2f", r.removed_mm3, v);
    CHECK(!material_at(&r, 3, 2, 5 - 4.9) && material_at(&r, 3, 2, 5 - 5.1), "drill: tip at -5");
    /* 1.8 mm off the axis the cone is 1.8·tip/2 = 1.08 mm above the tip: material at Z-4.5,
     * none at Z-3.5 (a flat drill would have cut both) */
    CHECK(material_at(&r, 4.8, 2, 5 - 4.5) && !material_at(&r, 4.8, 2, 5 - 3.5),
          "drill: the cone's flank");
    CHECK(r.n_errors == 0, "drill: %d errors", r.n_errors);
    sim_free(&r);

    /* a rotated cut: A-90 turns the part +90° about X (RS274 table sign), its +Y face (y = 10)
     * comes up to work Z5 (the pivot is the part centre at Z-5); a 2 mm deep slot along X at
     * work Y0 then cuts the band y > 8, |z| < 3 of the part, the same closed form as the slot */
    const char *rot = START "G0 A-90\nT1 M6\nG43 H1\nS12000 M3\nG0 X-10 Y0\nZ7\nG1 Z3 F200\n"
                            "X10 F800\nG0 Z7\nM5\nG53 G0 Z0\nG0 A0\nM30\n";
    /* no fixture: turned a quarter turn, the vise's +Y jaw (125 mm long, beside the gripped
     * face) would stand above the new top face, in the tool's way (a fixture-collision, rightly:
     * tests/test_sim_crash.c) */
    CHECK(run_fix(rot, lib, 40, 20, 10, MF_FIX_NONE, &r) == 0, "%s", cnc_last_error());
    v = (20 * 6 + M_PI * 9) * 2;
    CHECK(fabs(r.removed_mm3 - v) < 0.02 * v, "rotated: removed %.2f, closed form %.2f", r.removed_mm3, v);
    CHECK(!material_at(&r, 0, 9, 0) && material_at(&r, 0, 9, 4) && material_at(&r, 0, 7, 0),
          "rotated: the slot is in the +Y face");
    CHECK(r.n_index == 2 && r.n_errors == 0, "rotated: %d index moves, %d errors", r.n_index, r.n_errors);
    sim_free(&r);
}

static void test_findings(const tool_lib_t *lib)
{
    sim_result_t r;
    /* line 8: a rapid through the stock (Z-1 across the part); line 7 comes down outside it */
    const char *crash = START "T1 M6\nG43 H1\nS12000 M3\nG0 X-30 Y0 Z-1\nX30\nG53 G0 Z0\nM30\n";
    CHECK(run(crash, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(has_finding(&r, "rapid-in-material", 8) && !has_finding(&r, "rapid-in-material", 7),
          "crash on line 8 (only there)");
    CHECK(r.n_errors == 1, "errors %d", r.n_errors);
    /* the volume passed through: the tool's 6 mm wide, 1 mm deep track across the 40 mm stock
     * (measured along the columns, not on the grid) */
    CHECK(r.n_notes >= 1 && fabs(r.notes[0].volume - 6 * 40 * 1) < 0.05 * 240,
          "crash volume %.2f mm³", r.n_notes ? r.notes[0].volume : 0);
    sim_free(&r);
    /* a rapid over a slot already cut at its depth is no crash */
    const char *clean = START "T1 M6\nG43 H1\nS12000 M3\nG0 X-25 Y0\nZ2\nG1 Z-1 F200\nX25 F800\n"
                              "G0 X-25\nG53 G0 Z0\nM30\n";
    CHECK(run(clean, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(r.n_errors == 0, "rapid back along the slot: %d errors (%s)", r.n_errors,
          r.n_notes ? r.notes[0].text : "");
    sim_free(&r);
    /* travel limit (X600) on line 7, index without retract on line 8, tool change low on 9 */
    const char *lim = START "T1 M6\nG43 H1\nS12000 M3\nG0 X600 Y0 Z10\nG0 X0 Z10 A45\nT3 M6\nM30\n";
    CHECK(run(lim, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(has_finding(&r, "limit", 7), "limit on line 7");
    CHECK(has_finding(&r, "no-retract", 8), "index without retract on line 8");
    CHECK(has_finding(&r, "no-retract", 9), "tool change without retract on line 9");
    sim_free(&r);
    /* A beyond the machine's -120..120 */
    CHECK(run(START "G0 A130\nM30\n", lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(has_finding(&r, "limit", 4), "rotary limit on line 4");
    sim_free(&r);
    /* spindle off while cutting (line 8), zero feed (line 7: no F yet), tool not in the table
     * (line 4), missing end */
    const char *misc = START "T9 M6\nT1 M6\nG0 X0 Y0 Z1\nG1 Z-1\nX5 F100\nM30\n";
    CHECK(run(misc, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(has_finding(&r, "tool-missing", 4), "tool 9 not in the table on line 4");
    CHECK(has_finding(&r, "zero-feed", 7), "zero feed on line 7");
    CHECK(has_finding(&r, "spindle-off", 8), "spindle off on line 8");
    sim_free(&r);
    CHECK(run("G21\nG0 X1\n", lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    CHECK(has_finding(&r, "no-end", 0), "missing program end");
    sim_free(&r);

    /* a gouge: the target is the stock minus a 1 mm layer on top (a box 40x20x9 centred 0.5 mm
     * below the stock centre); a slot 2 mm deep cuts 1 mm into it on line 9:
     * (20·6 + 9π)·1 mm³, 1 mm deep */
    const char *gouge = START "T1 M6\nG43 H1\nS12000 M3\nG0 X-10 Y0\nZ2\nG1 Z-1 F200\nX10 Z-2 F800\n"
                              "X-10\nG0 Z2\nG53 G0 Z0\nM30\n";
    CHECK(run(gouge, lib, 40, 20, 10, &r) == 0, "%s", cnc_last_error());
    mesh_t box = {0};
    /* the box in the work frame at A = B = 0 (the output frame of --stock): z from -10 to -1 */
    static const double bv[8][3] = {{-20, -10, -10}, {20, -10, -10}, {20, 10, -10}, {-20, 10, -10},
                                    {-20, -10, -1}, {20, -10, -1}, {20, 10, -1}, {-20, 10, -1}};
    static const int bt[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                                  {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
    CHECK(mesh_alloc(&box, 8, 12) == 0, "alloc");
    memcpy(box.v, bv, sizeof bv);
    memcpy(box.t, bt, sizeof bt);
    sim_target_t tg;
    CHECK(sim_check_target(&r, &box, &tg) == 0, "%s", cnc_last_error());
    /* the ramp on line 9 goes from depth 1 to 2: the first sweep cuts at most 1 mm into the
     * target; line 10 (X-10 at Z-2) cuts the full 1 mm slab (20·6 + 9π) less what 9 took */
    CHECK(has_finding(&r, "gouge", 10), "gouge on line 10");
    /* the layer of target cells next to its surface is not counted (sim_opts_t.gouge_tol_mm) */
    double v = (20 * 6 + 9 * M_PI) * (cells_between(&r, 10, -2, -1) - r.h);
    CHECK(fabs(tg.gouge_mm3 - v) < 0.03 * v, "gouge volume %.2f, closed form %.2f", tg.gouge_mm3, v);
    CHECK(fabs(tg.max_overcut_mm - 1) < 0.2, "over-cut %.3f mm, closed form 1", tg.max_overcut_mm);
    CHECK(fabs(tg.max_left_mm - 1) < 0.2, "material left %.3f mm (the 1 mm layer)", tg.max_left_mm);
    mesh_free(&box);
    sim_free(&r);
}

/* ---- the whole chain: plan → canon → post → interpreter → simulator vs the plan ------------- */

static void chain(const plan_t *plan, const tool_lib_t *lib, const char *post_name, const char *what)
{
    machfile_t mach;
    machfile_default(&mach);
    canon_opts_t co;
    canon_opts_default(&co);
    post_dialect_t d;
    if (post_dialect_find(post_name, "posts", &d) < 0) {
        CHECK(0, "%s: %s", what, cnc_last_error());
        return;
    }
    co.rotary = d.rotary;
    co.manual_setup = !d.rotary;
    canon_prog_t cp;
    if (canon_build(plan, lib, &mach, &co, &cp) < 0) {
        CHECK(0, "%s: %s", what, cnc_last_error());
        return;
    }
    post_buf_t buf = {0};
    post_writer_t w = {post_buf_write, &buf};
    post_info_t info = {"plan", "default", "tools", 0};
    CHECK(post_emit(&d, &cp, plan, &info, &w) == 0, "%s: %s", what, cnc_last_error());
    sim_opts_t so;
    sim_opts_default(&so);
    /* No fixture: this chain measures the simulator's fidelity to the plan. With the default vise
     * the posted programs do meet it, rightly (through-drilling into the vise body, side
     * orientations that stand the 125 mm jaws above a shorter part): the planner's and the post's
     * business, reported by tests/test_sim_crash.c's rules. */
    so.mach.fix.kind = MF_FIX_NONE;
    so.plan = plan;
    so.tools = lib->t;
    so.n_tools = lib->n;
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    gc_prog_t gp;
    sim_result_t r;
    memset(&r, 0, sizeof r);
    int rc = gcode_parse(buf.data, buf.n, what, &go, &gp);
    CHECK(rc == 0, "%s: %s", what, cnc_last_error());
    if (rc == 0 && (rc = sim_run(&gp, &so, &r)) == 0) {
        double iou = 0;
        CHECK(sim_iou_vs_plan(&r, plan, &iou) == 0, "iou");
        CHECK(iou >= 0.99, "%s (%s): IoU vs the plan %.5f < 0.99", what, post_name, iou);
        CHECK(r.n_errors == 0, "%s (%s): %d errors, first: line %d %s", what, post_name, r.n_errors,
              r.n_notes ? r.notes[0].line : 0, r.n_notes ? r.notes[0].text : "");
        /* the program carries its plan's hash, and it is this plan's */
        CHECK(gp.plan_crc_line > 0 && gp.plan_crc == canon_plan_crc32(plan),
              "%s (%s): plan hash line %d, %08x vs %08x", what, post_name, gp.plan_crc_line,
              (unsigned)gp.plan_crc, (unsigned)canon_plan_crc32(plan));
        for (int i = 0; i < r.n_notes; i++)
            CHECK(strncmp(r.notes[i].kind, "plan-", 5) != 0, "%s (%s): line %d: %s [%s]", what,
                  post_name, r.notes[i].line, r.notes[i].text, r.notes[i].kind);
        printf("chain %-28s %-8s IoU %.5f, %d moves, %d orientations, cycle %.1f s (post: %.1f s)\n",
               what, post_name, iou, r.n_moves, r.n_orient, r.cycle_s, cp.cycle_s);
    }
    sim_free(&r);
    gcode_free(&gp);
    post_buf_free(&buf);
    canon_free(&cp);
}

/* `sim --plan` with a plan that is not the program's. The post writes the plan's hash
 * (canon_plan_crc32) in the header, "(PLAN CRC32 1a2b3c4d)"; the simulator compares it with the
 * plan given: a plan-mismatch warning on that line when they differ, nothing when they agree, an
 * info note when the program carries no hash. */
static int count_kind(const sim_result_t *r, const char *kind)
{
    int k = 0;
    for (int i = 0; i < r->n_notes; i++)
        k += strcmp(r->notes[i].kind, kind) == 0;
    return k;
}

static void hash_sim(const char *text, const plan_t *plan, sim_result_t *r, gc_prog_t *gp)
{
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach.fix.kind = MF_FIX_NONE;
    so.plan = plan;
    so.res = 32;
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    memset(r, 0, sizeof *r);
    CHECK(gcode_parse(text, strlen(text), "hash.nc", &go, gp) == 0, "%s", cnc_last_error());
    CHECK(sim_run(gp, &so, r) == 0, "%s", cnc_last_error());
}

static void test_plan_hash(void)
{
    plan_t a, a2, b;
    if (plan_read("tests/data/post/asym.json", &a) < 0 || plan_read("tests/data/post/asym.json", &a2) < 0 ||
        plan_read("tests/data/plans/good.json", &b) < 0) {
        CHECK(0, "%s", cnc_last_error());
        return;
    }
    const uint32_t ha = canon_plan_crc32(&a);
    CHECK(ha == canon_plan_crc32(&a2), "the same file read twice: %08x vs %08x", (unsigned)ha,
          (unsigned)canon_plan_crc32(&a2));
    CHECK(ha != canon_plan_crc32(&b), "two plans, one hash %08x", (unsigned)ha);
    /* the source path is not hashed; any number that decides the cut is */
    snprintf(a2.source, sizeof a2.source, "elsewhere/part.stl");
    CHECK(canon_plan_crc32(&a2) == ha, "the source path changed the hash");
    a2.ops[a2.n_ops - 1].path[0] += 1e-9;
    CHECK(canon_plan_crc32(&a2) != ha, "a path point moved by 1e-9: same hash");
    a2.ops[a2.n_ops - 1].path[0] -= 1e-9;
    a2.ops[0].depth = nextafter(a2.ops[0].depth, 1);
    CHECK(canon_plan_crc32(&a2) != ha, "a depth one ulp deeper: same hash");

    /* a program posted from plan A, simulated with A and with B */
    tool_lib_t lib;
    machfile_t mach;
    machfile_default(&mach);
    canon_opts_t co;
    canon_opts_default(&co);
    post_dialect_t d;
    canon_prog_t cp;
    post_buf_t buf = {0};
    post_writer_t w = {post_buf_write, &buf};
    post_info_t info = {"asym.json", mach.name, "default.tools", 0};
    if (tools_read("posts/default.tools", &lib) < 0 || post_dialect_find("fanuc", "posts", &d) < 0 ||
        canon_build(&a, &lib, &mach, &co, &cp) < 0) {
        CHECK(0, "%s", cnc_last_error());
        plan_free(&a), plan_free(&a2), plan_free(&b);
        return;
    }
    CHECK(post_emit(&d, &cp, &a, &info, &w) == 0, "%s", cnc_last_error());
    char want[40];
    snprintf(want, sizeof want, "N40 (PLAN CRC32 %08X)\n", (unsigned)ha);
    CHECK(buf.data && strstr(buf.data, want), "fanuc header lacks '%s'", want);
    sim_result_t r;
    gc_prog_t gp;
    hash_sim(buf.data ? buf.data : "", &a, &r, &gp);
    CHECK(gp.plan_crc_line == 6 && gp.plan_crc == ha, "hash line %d, %08x", gp.plan_crc_line,
          (unsigned)gp.plan_crc);
    CHECK(count_kind(&r, "plan-mismatch") == 0 && count_kind(&r, "plan-unverified") == 0,
          "the program's own plan: %d mismatch, %d unverified", count_kind(&r, "plan-mismatch"),
          count_kind(&r, "plan-unverified"));
    const int w_own = r.n_warnings, e_own = r.n_errors;
    sim_free(&r);
    gcode_free(&gp);
    hash_sim(buf.data ? buf.data : "", &b, &r, &gp);
    CHECK(has_finding(&r, "plan-mismatch", 6) && count_kind(&r, "plan-mismatch") == 1,
          "another plan: no plan-mismatch warning on line 6");
    for (int i = 0; i < r.n_notes; i++)
        if (!strcmp(r.notes[i].kind, "plan-mismatch"))
            CHECK(r.notes[i].level == GC_NOTE_WARNING, "plan-mismatch is not a warning");
    CHECK(r.n_warnings >= 1, "another plan: %d warnings (own plan %d, errors %d)", r.n_warnings,
          w_own, e_own);
    sim_free(&r);
    gcode_free(&gp);
    /* a hand-written program: an info note, no warning */
    hash_sim("G0 X0 Y0 Z5\nM2\n", &a, &r, &gp);
    CHECK(count_kind(&r, "plan-unverified") == 1 && r.n_warnings == 0 && r.n_errors == 0,
          "no hash: %d plan-unverified, %d warnings", count_kind(&r, "plan-unverified"),
          r.n_warnings);
    sim_free(&r);
    gcode_free(&gp);
    /* not a hash: 7 digits, 9 digits, a non-hex digit; lower case is one */
    const char *odd[] = {"(PLAN CRC32 1234567)\nM2\n", "(PLAN CRC32 123456789)\nM2\n",
                         "(PLAN CRC32 1234567G)\nM2\n", "(plan crc32 0000abcd)\nM2\n"};
    for (int k = 0; k < 4; k++) {
        hash_sim(odd[k], &a, &r, &gp);
        CHECK(gp.plan_crc_line == (k == 3 ? 1 : 0), "'%s': hash line %d", odd[k], gp.plan_crc_line);
        CHECK(count_kind(&r, k == 3 ? "plan-mismatch" : "plan-unverified") == 1,
              "'%s': no %s note", odd[k], k == 3 ? "plan-mismatch" : "plan-unverified");
        sim_free(&r);
        gcode_free(&gp);
    }
    post_buf_free(&buf);
    canon_free(&cp);
    tools_free(&lib);
    plan_free(&a), plan_free(&a2), plan_free(&b);
}

static void test_chain(void)
{
    tool_lib_t lib;
    if (tools_read("posts/default.tools", &lib) < 0) {
        CHECK(0, "%s", cnc_last_error());
        return;
    }
    const char *plans[] = {"tests/data/post/asym.json", "tests/data/plans/good.json",
                           "samples/demo-plate.plan.json"};
    for (int i = 0; i < 3; i++) {
        plan_t p;
        if (plan_read(plans[i], &p) < 0) {
            CHECK(0, "%s", cnc_last_error());
            continue;
        }
        chain(&p, &lib, "linuxcnc", plans[i]);
        chain(&p, &lib, "fanuc", plans[i]);
        chain(&p, &lib, "grbl", plans[i]);
        plan_free(&p);
    }
    /* generated parts with hand-made plans: mills and drills from the top, a side and a
     * compound tilt (the map is finer than the grid there) */
    const char *kinds[] = {"plate", "bracket"};
    for (int i = 0; i < 2; i++) {
        mesh_t part = {0};
        plan_t p;
        if (gen_part(kinds[i], 7 + i, &part) < 0 || plan_init_for_mesh(&p, &part, "gen", 1, 2) < 0) {
            CHECK(0, "gen %s: %s", kinds[i], cnc_last_error());
            mesh_free(&part);
            continue;
        }
        /* the plan's tool sets: library tools (6 and 10 mm mills, 4 mm drill) */
        p.n_mill_tools = 2, p.n_drill_tools = 1;
        p.mill_radii[0] = 3 * p.norm.scale, p.mill_radii[1] = 5 * p.norm.scale;
        p.drill_radii[0] = 2 * p.norm.scale;
        const double *H = p.stock_half;
        double path[8] = {-0.6 * H[0], -0.3 * H[1], 0.5 * H[0], -0.3 * H[1], 0.5 * H[0], 0.4 * H[1],
                          -0.2 * H[0], 0.1 * H[1]};
        plan_add_op(&p, MACHINE_OP_MILL, 0, 0, p.mill_radii[1], 0.6 * H[2], path, 4);
        double pt[2] = {0.3 * H[0], 0.2 * H[1]};
        plan_add_op(&p, MACHINE_OP_DRILL, 0, 0, p.drill_radii[0], -0.2 * H[2], pt, 1);
        double side[4] = {-0.5 * H[0], 0, 0.5 * H[0], 0.2 * H[2]};
        plan_add_op(&p, MACHINE_OP_MILL, M_PI / 2, 0, p.mill_radii[0], 0.8 * H[1], side, 2);
        double tilt[4] = {-0.2 * H[0], -0.1 * H[1], 0.2 * H[0], 0.1 * H[1]};
        plan_add_op(&p, MACHINE_OP_MILL, 0.4, -0.3, p.mill_radii[1], 0.5 * H[2], tilt, 2);
        char what[64];
        snprintf(what, sizeof what, "gen %s seed %d", kinds[i], 7 + i);
        chain(&p, &lib, "linuxcnc", what);
        plan_free(&p);
        mesh_free(&part);
    }
    tools_free(&lib);
}

/* ---- robustness: mutated programs never crash and always name a line ------------------------ */

static void test_fuzz(const tool_lib_t *lib)
{
    const char *base = "%\nO1000\nN10 G21 G90 G17 G94 (start)\nN20 T1 M6 ; tool\nN30 G43 H1\n"
                       "N40 S12000 M3\nN50 G0 X-10 Y0 Z2\nN60 G1 Z-1 F200\nN70 G2 X10 Y0 R10 F800\n"
                       "N80 G98 G83 X0 Y0 Z-5 R2 Q1\nN90 G80\nN100 G53 G0 Z0\nN110 M30\n%\n";
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 12345);
    size_t bn = strlen(base);
    char *buf = malloc(bn + 64);
    int n_ok = 0, n_bad = 0, n_noline = 0;
    for (int it = 0; it < 3000; it++) {
        memcpy(buf, base, bn + 1);
        size_t n = bn;
        int kind = it % 5;
        if (kind == 0) /* truncate */
            n = (size_t)cnc_rng_int(&rng, 0, (int)bn);
        else if (kind == 1) { /* random bytes, binary junk included */
            for (int k = 0; k < 3; k++)
                buf[cnc_rng_int(&rng, 0, (int)bn - 1)] = (char)cnc_rng_int(&rng, 0, 255);
        } else if (kind == 2) { /* a huge or odd number in place of a digit */
            const char *nums[] = {"99999999999999999999", "1e308", "nan", "inf", "-0", ".", "-",
                                  "1.2.3", "00000000000000000000000000000000000001"};
            const char *s = nums[cnc_rng_int(&rng, 0, 8)];
            size_t at = (size_t)cnc_rng_int(&rng, 0, (int)bn - 1), sl = strlen(s);
            memmove(buf + at + sl, buf + at, bn - at + 1);
            memcpy(buf + at, s, sl);
            n = bn + sl;
        } else if (kind == 3) { /* delete a character */
            size_t at = (size_t)cnc_rng_int(&rng, 0, (int)bn - 1);
            memmove(buf + at, buf + at + 1, bn - at);
            n = bn - 1;
        } else { /* swap two characters */
            size_t a = (size_t)cnc_rng_int(&rng, 0, (int)bn - 1), b = (size_t)cnc_rng_int(&rng, 0, (int)bn - 1);
            char t = buf[a];
            buf[a] = buf[b];
            buf[b] = t;
        }
        gc_prog_t p;
        gcode_opts_t o;
        gcode_opts_default(&o);
        o.tools = lib->t;
        o.n_tools = lib->n;
        int rc = gcode_parse(buf, n, "f.nc", &o, &p);
        if (rc == 0) {
            n_ok++;
            sim_opts_t so;
            sim_opts_default(&so);
            so.stock_mm[0] = 40, so.stock_mm[1] = 20, so.stock_mm[2] = 10;
            so.res = 32;
            so.tools = lib->t;
            so.n_tools = lib->n;
            sim_result_t r;
            CHECK(sim_run(&p, &so, &r) == 0, "sim of a mutated program: %s", cnc_last_error());
            sim_free(&r);
        } else {
            n_bad++;
            n_noline += strncmp(cnc_last_error(), "f.nc:", 5) != 0;
            CHECK(rc == CNC_EFORMAT, "fuzz rc %d: %s", rc, cnc_last_error());
        }
        gcode_free(&p);
    }
    CHECK(n_noline == 0, "%d refusals without a line number", n_noline);
    printf("fuzz: %d accepted, %d refused with a line number\n", n_ok, n_bad);
    free(buf);
    /* a 1 MB line */
    size_t big = 1 << 20;
    char *l = malloc(big + 16);
    memcpy(l, "G0 X1\n", 6);
    memset(l + 6, '1', big);
    l[6 + big] = '\n';
    gc_prog_t p;
    gcode_opts_t o;
    gcode_opts_default(&o);
    CHECK(gcode_parse(l, big + 7, "big.nc", &o, &p) == CNC_EFORMAT &&
              strstr(cnc_last_error(), "big.nc:2: line too long") != NULL,
          "1 MB line: %s", cnc_last_error());
    gcode_free(&p);
    free(l);
}

/* Links (docs/sim.md "Links"): a straight feed at the machine's link feed that removes nothing
 * is a link, apart from air; one that removes material is a "link-cut" finding. Known answers
 * from the program's geometry, with the link feed at 5000 mm/min and with none. */
static void test_links(const tool_lib_t *lib)
{
    const char *prog = START                  /* lines 1-3 */
        "T1 M6\nG43 H1\nS12000 M3\n"          /* 4-6 */
        "G0 X-25 Y0\nZ2\n"                     /* 7-8: outside the stock (x -20..20) */
        "G1 Z-1 F200\n"                         /* 9: down beside the stock: air, 3 mm */
        "X15 F800\n"                            /* 10: a slot 1 mm deep, cutting */
        "X-25 F5000\n"                          /* 11: back along it: a link, 40 mm */
        "Y3\n"                                  /* 12: beside the stock: a link, 3 mm */
        "X0\n"                                  /* 13: into the stock at 5000: a link-cut */
        "G0 Z2\nM5\nG53 G0 Z0\nM30\n";         /* 14-17 */
    sim_result_t r;
    CHECK(run_link(prog, lib, 5000, &r) == 0, "%s", cnc_last_error());
    CHECK_NEAR(r.link_mm, 43, 1e-9, "link length");
    CHECK_NEAR(r.link_s, 43.0 / 5000 * 60, 1e-9, "link time");
    CHECK_NEAR(r.air_mm, 3, 1e-9, "air length (the links apart)");
    CHECK(r.n_link_cuts == 1 && has_finding(&r, "link-cut", 13) && !has_finding(&r, "link-cut", 11),
          "link-cuts %d (line 13)", r.n_link_cuts);
    CHECK(r.n_errors == 0, "%d errors", r.n_errors);
    if (r.n_tools == 1)
        CHECK_NEAR(r.tool[0].link_mm, 43, 1e-9, "T1 link length");
    sim_free(&r);
    /* a link feed the F word rounds below (an inch program's F197 is 5003.8 mm/min, F196
     * 4978.4): within the rounding, the same links */
    CHECK(run_link(prog, lib, 5010, &r) == 0, "%s", cnc_last_error());
    CHECK_NEAR(r.link_mm, 43, 1e-9, "link length (link feed 5010)");
    sim_free(&r);
    /* no link feed: the same moves are air, and line 13 a cut like any other */
    CHECK(run_link(prog, lib, 0, &r) == 0, "%s", cnc_last_error());
    CHECK(r.link_mm == 0 && r.n_link_cuts == 0, "links %g mm, %d link-cuts", r.link_mm,
          r.n_link_cuts);
    CHECK_NEAR(r.air_mm, 3 + 43, 1e-9, "air length (no link feed)");
    sim_free(&r);
}

/* Plunges and air (docs/sim.md "Plunges", "Air"): known answers from the program's geometry. */
static void test_plunge_air(const tool_lib_t *lib)
{
    sim_result_t r;
    const char *prog = START                  /* lines 1-3 */
        "T1 M6\nG43 H1\nS12000 M3\n"          /* 4-6 */
        "G0 X-10 Y0\nZ2\n"                     /* 7-8 */
        "G1 Z-2 F200\n"                         /* 9: straight into the stock: a plunge */
        "X0 F800\n"                             /* 10: a slot, cutting */
        "G0 Z2\nX-10\n"                        /* 11-12 */
        "G1 Z-2 F200\n"                         /* 13: down into the slot: air, 4 mm */
        "X0 F800\n"                             /* 14: along the slot: air, 10 mm */
        "X10 Z-3\n"                             /* 15: a 5.7 deg ramp into material */
        "X12 Z-6\n"                             /* 16: 56 deg down into material: a plunge */
        "G0 Z2\nM5\nG53 G0 Z0\n"               /* 17-19 */
        "T2 M6\nG43 H2\nS6000 M3\nG0 X5 Y5\nZ2\n" /* 20-24 */
        "G1 Z-4 F150\n"                         /* 25: a drill plunges: no finding */
        "G0 Z5\nM5\nG53 G0 Z0\n"               /* 26-28 */
        "T3 M6\nG43 H3\nS9000 M3\nG0 X-10 Y5\nZ2\n" /* 29-33 */
        "G1 Z1 F300\n"                          /* 34: above the stock: air, 1 mm */
        "G0 Z5\nM5\nG53 G0 Z0\nM30\n";         /* 35-38 */
    CHECK(run_fix(prog, lib, 40, 20, 10, MF_FIX_NONE, &r) == 0, "%s", cnc_last_error());
    CHECK(r.n_plunges == 2 && has_finding(&r, "plunge", 9) && has_finding(&r, "plunge", 16),
          "plunges %d (lines 9 and 16)", r.n_plunges);
    CHECK(!has_finding(&r, "plunge", 13) && !has_finding(&r, "plunge", 15) &&
              !has_finding(&r, "plunge", 25),
          "no plunge into the slot, on the ramp or by the drill");
    CHECK(r.n_errors == 0, "%d errors (%s)", r.n_errors, r.n_notes ? r.notes[0].text : "");
    CHECK_NEAR(r.air_mm, 4 + 10 + 1, 1e-9, "air length");
    CHECK_NEAR(r.air_s, 4.0 / 200 * 60 + 10.0 / 800 * 60 + 1.0 / 300 * 60, 1e-9, "air time");
    const double feed1 = 4 + 10 + 4 + 10 + hypot(10, 1) + hypot(2, 3);
    CHECK_NEAR(r.feed_mm, feed1 + 6 + 1, 1e-9, "feed length");
    /* the tool table's max_doc (T1: 2 mm, D6) is the overload check's: line 15 ramps from the
     * slot's floor, 2 mm deep, to 3 mm in the full stock; a column ahead loses 2 mm plus
     * tan 5.71° = 0.1 mm per mm of descent while the cutter passes over it, (2 + 0.1 (p + 2c))
     * across the front, 12 + 0.1 (6 p + π·3²) per mm at p: over its first 7.5 mm (the window; the
     * rest, under a diameter, is closed by the G0) 12 + 0.1 (22.5 + 28.3) = 17.1 mm² and more
     * (the start disc), against 12, limit 1.25·12 plus the grid's two rows of 0.156 mm 3 mm deep
     * = 15.9: an overload; the 2 mm slot (12 mm²) and the plunges (the plunge check's) are
     * none */
    CHECK(r.n_overloads == 1 && has_finding(&r, "overload", 15), "overloads %d (line 15)",
          r.n_overloads);
    CHECK(r.n_tools == 3, "tools %d", r.n_tools);
    if (r.n_tools == 3) {
        CHECK(r.tool[0].n_overloads == 1 && r.tool[0].max_doc == 2 && r.tool[1].max_doc == 0 &&
                  r.tool[2].max_doc == 3,
              "T1 overloads %d, max_doc %g %g %g", r.tool[0].n_overloads, r.tool[0].max_doc,
              r.tool[1].max_doc, r.tool[2].max_doc);
        CHECK(r.tool[0].number == 1 && r.tool[0].n_plunges == 2, "T1 plunges %d", r.tool[0].n_plunges);
        CHECK_NEAR(r.tool[0].air_mm, 14, 1e-9, "T1 air");
        CHECK_NEAR(r.tool[1].air_mm, 0, 1e-12, "T2 air");
        CHECK_NEAR(r.tool[2].air_s, 0.2, 1e-9, "T3 air time");
        CHECK_NEAR(r.tool[2].tool_change_s, 6, 1e-12, "T3 tool change time");
        CHECK(r.tool[1].n_plunges == 0, "T2 plunges %d", r.tool[1].n_plunges);
    }
    sim_free(&r);
}

/* sim_check_program, the dry run `cncnet plan` makes of the program it writes: a generated
 * plate with a mill from the top (clean on the default machine and vise) and then with a side
 * mill added, whose A-90 orientation stands the vise's 40 mm jaws above the 20 mm part (see
 * chain above): the jaws are in the tool's way, an error the dry run must name. */
static void test_check_program(void)
{
    tool_lib_t lib;
    if (tools_read("posts/default.tools", &lib) < 0) {
        CHECK(0, "%s", cnc_last_error());
        return;
    }
    machfile_t mach;
    machfile_default(&mach);
    post_dialect_t d;
    mesh_t part = {0};
    if (post_dialect_find("linuxcnc", "posts", &d) < 0 || gen_part("plate", 7, &part) < 0) {
        CHECK(0, "%s", cnc_last_error());
        tools_free(&lib);
        return;
    }
    int errs[2] = {-1, -1}, warns[2];
    char first[2][320];
    for (int k = 0; k < 2; k++) {
        plan_t p;
        if (plan_init_for_mesh(&p, &part, "gen", 1, 2) < 0) {
            CHECK(0, "%s", cnc_last_error());
            break;
        }
        p.n_mill_tools = 2, p.n_drill_tools = 1;
        p.mill_radii[0] = 3 * p.norm.scale, p.mill_radii[1] = 5 * p.norm.scale;
        p.drill_radii[0] = 2 * p.norm.scale;
        const double *H = p.stock_half;
        double path[8] = {-0.6 * H[0], -0.3 * H[1], 0.5 * H[0], -0.3 * H[1], 0.5 * H[0], 0.4 * H[1],
                          -0.2 * H[0], 0.1 * H[1]};
        plan_add_op(&p, MACHINE_OP_MILL, 0, 0, p.mill_radii[1], 0.6 * H[2], path, 4);
        double side[4] = {-0.5 * H[0], 0, 0.5 * H[0], 0.2 * H[2]};
        if (k == 1)
            plan_add_op(&p, MACHINE_OP_MILL, M_PI / 2, 0, p.mill_radii[0], 0.8 * H[1], side, 2);
        canon_opts_t co;
        canon_opts_default(&co);
        co.rotary = d.rotary;
        canon_prog_t cp;
        char path_nc[] = "/tmp/cncnet_check_XXXXXX";
        int fd = mkstemp(path_nc);
        FILE *f = fd >= 0 ? fdopen(fd, "w") : NULL;
        CHECK(f != NULL, "temp file");
        if (f && canon_build(&p, &lib, &mach, &co, &cp) == 0) {
            post_writer_t w = {post_file_write, f};
            post_info_t info = {"plan", "default", "tools", 0};
            CHECK(post_emit(&d, &cp, &p, &info, &w) == 0, "%s", cnc_last_error());
            fclose(f);
            f = NULL;
            CHECK(sim_check_program(path_nc, &mach, &p, 0, &errs[k], &warns[k], first[k],
                                    sizeof first[k]) == 0,
                  "%s", cnc_last_error());
            canon_free(&cp);
        } else
            CHECK(0, "%s", cnc_last_error());
        if (f)
            fclose(f);
        remove(path_nc);
        plan_free(&p);
    }
    CHECK(errs[0] == 0, "top mill only: %d errors (%s)", errs[0], first[0]);
    CHECK(errs[0] != 0 || first[0][0] == 0, "no error, but a first one named: %s", first[0]);
    CHECK(errs[1] > 0 && !strncmp(first[1], "line ", 5) && strstr(first[1], "collision"),
          "side mill under the jaws: %d errors, first '%s'", errs[1], first[1]);
    /* bad input: no such program */
    plan_t p;
    int e, w;
    char fe[64];
    if (plan_init_for_mesh(&p, &part, "gen", 1, 2) == 0) {
        CHECK(sim_check_program("/nonexistent/x.nc", &mach, &p, 0, &e, &w, fe, sizeof fe) < 0,
              "a missing program is an error");
        plan_free(&p);
    }
    printf("dry run: top mill %d errors; with the side mill %d errors, first: %s\n", errs[0],
           errs[1], first[1]);
    mesh_free(&part);
    tools_free(&lib);
}

/* Overloads (docs/sim.md "Overloads"): a 10 mm end mill with max_doc 2 (the post's header: the
 * tool list and its ASSEMBLY line with doc=) in a 60 x 40 x 20 stock, top at Z0, its sides at
 * X±30 and Y±20, each cut entering from outside the stock at its depth. Allowed: 2·10 = 20 mm².
 * The expected sections are the cut's width as the grid holds it (the rows of cell centres in the
 * engaged band, the lattice the simulator's map uses for a 3-axis program) times its depth. */
static int run_header(const char *prog, sim_result_t *r)
{
    return run_fix(prog, NULL, 60, 40, 20, MF_FIX_NONE, r); /* the tools: the program's header */
}

/* The width (mm) of the rows of cell centres at y in (y0, y1), part frame = work frame in y. */
static double grid_width(const sim_result_t *r, double y0, double y1)
{
    int n = 0;
    for (int j = 0; j < r->g.n[1]; j++) {
        const double y = r->g.lo[1] + (j + 0.5) * r->h;
        n += y > y0 && y < y1;
    }
    return n * r->h;
}

#define OV_HEAD "%%\n(T1 mill D10.000 L80.000 F800 S9000 ten)\n(T1 ASSEMBLY flute=25%s)\n" \
                "G21 G90 G17 G94\nG53 G0 Z0\nT1 M6\nG43 H1\nS9000 M3\n"
/* lines 1-8; then 9-10: over the start outside the stock, 11: down there (air), 12: the cut */
#define OV_CUT(y, z) "G0 X-50 Y" #y "\nZ5\nG1 Z" #z " F300\nG1 X50 F800\nG0 Z5\nM5\nG53 G0 Z0\nM30\n%%\n"

static void test_overload(void)
{
    sim_result_t r;
    char prog[1024];
    /* (a) a full-width slot 2 mm deep: 20 mm² = max_doc x D, no overload */
    snprintf(prog, sizeof prog, OV_HEAD OV_CUT(0, -2), " doc=2");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    double want = grid_width(&r, -5, 5) * 2 / 20;
    CHECK(r.n_overloads == 0 && count_kind(&r, "overload") == 0 && r.n_errors == 0,
          "slot 2 mm: %d overloads, %d errors (%s)", r.n_overloads, r.n_errors,
          r.n_notes ? r.notes[0].text : "");
    CHECK(fabs(r.max_load - want) < 0.02 * want && fabs(want - 1) < 0.03,
          "slot 2 mm: load %.4f, by hand %.4f", r.max_load, want);
    CHECK(r.n_tools == 1 && r.tool[0].max_doc == 2, "slot 2 mm: max_doc %g",
          r.n_tools ? r.tool[0].max_doc : -1);
    sim_free(&r);

    /* (b) the same slot 4 mm deep in one pass: 40 mm² against 20, one finding on line 12 */
    snprintf(prog, sizeof prog, OV_HEAD OV_CUT(0, -4), " doc=2");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    want = grid_width(&r, -5, 5) * 4 / 20;
    CHECK(r.n_overloads == 1 && count_kind(&r, "overload") == 1 && has_finding(&r, "overload", 12),
          "slot 4 mm: %d overloads (line 12)", r.n_overloads);
    CHECK(fabs(r.max_load - want) < 0.02 * want && fabs(want - 2) < 0.06 && r.max_load_line == 12,
          "slot 4 mm: load %.4f (line %d), by hand %.4f", r.max_load, r.max_load_line, want);
    for (int i = 0; i < r.n_notes; i++)
        if (!strcmp(r.notes[i].kind, "overload")) {
            const gc_note_t *n = &r.notes[i];
            double sec = 0;
            const char *q = strstr(n->text, "a section of ");
            CHECK(q && sscanf(q, "a section of %lf", &sec) == 1 && fabs(sec - 20 * want) < 0.02 * 20 * want,
                  "slot 4 mm: '%s'", n->text);
            CHECK(n->level == GC_NOTE_WARNING && strstr(n->text, "T1 ") &&
                      strstr(n->text, "max_doc x D = 20.00 mm"),
                  "slot 4 mm: '%s'", n->text);
            CHECK_NEAR(n->depth, 4, 1e-6, "slot 4 mm: depth (ap)");
            /* at least a diameter's window of the slot: 10 mm x 40 mm² */
            CHECK(n->volume > 0.98 * 10 * 20 * want, "slot 4 mm: volume %.1f", n->volume);
        }
    CHECK(r.n_tools == 1 && r.tool[0].n_overloads == 1, "slot 4 mm: per tool");
    sim_free(&r);

    /* (c) a wall skim: the cutter's edge 1 mm into the +Y side (path at Y24, the side at Y20),
     * 15 mm deep: ae 1 x ap 15 = 15 mm² < 20, none (a light cut, docs/posts.md) */
    snprintf(prog, sizeof prog, OV_HEAD OV_CUT(24, -15), " doc=2");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    want = grid_width(&r, 19, 20) * 15 / 20;
    CHECK(r.n_overloads == 0 && r.n_errors == 0, "skim: %d overloads, %d errors (%s)",
          r.n_overloads, r.n_errors, r.n_notes ? r.notes[0].text : "");
    CHECK(fabs(r.max_load - want) < 0.03 * want && fabs(want - 0.75) < 0.2,
          "skim: load %.4f, by hand %.4f", r.max_load, want);
    sim_free(&r);

    /* (d) a ramp at 3° into a 2 mm slot: from the top at X-25 down to Z-2 over 2 / tan 3° =
     * 38.162 mm (line 12), then along at Z-2 (line 13). The mill sinks as it goes, so it takes
     * more per mm than its periphery meets (D·depth + π·5²·tan 3° = 24.1 mm² just before the
     * end, as it moves), but a column loses at most its depth below the final tip, 2 mm, and the
     * front is D wide: counted where the cutter first meets each column, no window exceeds the
     * slot's 20 mm²; none */
    snprintf(prog, sizeof prog,
             OV_HEAD "G0 X-25 Y0\nZ5\nG1 Z0 F300\nG1 X13.162 Z-2 F800\nX50\nG0 Z5\nM5\n"
                     "G53 G0 Z0\nM30\n%%\n",
             " doc=2");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    want = grid_width(&r, -5, 5) * 2 / 20;
    CHECK(r.n_overloads == 0 && r.n_plunges == 0 && r.n_errors == 0,
          "ramp: %d overloads, %d plunges, %d errors", r.n_overloads, r.n_plunges, r.n_errors);
    CHECK(fabs(r.max_load - want) < 0.02 * want, "ramp: load %.4f (line %d), the slot's %.4f",
          r.max_load, r.max_load_line, want);
    sim_free(&r);

    /* a ramp at 6° down to 4 mm (4 / tan 6° = 38.058 mm): its last diameter takes 10 x (4 −
     * 10 tan 6° / 2) = 34.7 mm² or more, the slot after it 40: an overload on each line */
    snprintf(prog, sizeof prog,
             OV_HEAD "G0 X-25 Y0\nZ5\nG1 Z0 F300\nG1 X13.058 Z-4 F800\nX50\nG0 Z5\nM5\n"
                     "G53 G0 Z0\nM30\n%%\n",
             " doc=2");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    CHECK(r.n_overloads == 2 && has_finding(&r, "overload", 12) && has_finding(&r, "overload", 13),
          "ramp to 4 mm: %d overloads (lines 12, 13)", r.n_overloads);
    sim_free(&r);

    /* (e) the 4 mm slot of a program without doc= (an older post, a hand-written list): no
     * max_doc, no check */
    snprintf(prog, sizeof prog, OV_HEAD OV_CUT(0, -4), "");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    CHECK(r.n_overloads == 0 && count_kind(&r, "overload") == 0 && r.max_load == 0 &&
              r.n_tools == 1 && r.tool[0].max_doc == 0 && r.n_warnings == 0,
          "no doc=: %d overloads, load %g, %d warnings", r.n_overloads, r.max_load, r.n_warnings);
    sim_free(&r);

    /* a doc= deeper than the flutes (no tool's): a warning at the tool change, no check, and the
     * assembly is still checked (the 4 mm slot has no other finding) */
    snprintf(prog, sizeof prog, OV_HEAD OV_CUT(0, -4), " doc=30");
    CHECK(run_header(prog, &r) == 0, "%s", cnc_last_error());
    CHECK(r.n_overloads == 0 && count_kind(&r, "tool-assembly") == 1 && has_finding(&r, "tool-assembly", 6) &&
              r.n_warnings == 1 && r.tool[0].max_doc == 0,
          "doc=30: %d overloads, %d tool-assembly, %d warnings", r.n_overloads,
          count_kind(&r, "tool-assembly"), r.n_warnings);
    for (int i = 0; i < r.n_notes; i++)
        CHECK(strcmp(r.notes[i].kind, "tool-assembly") || strstr(r.notes[i].text, "deeper than its flute"),
              "doc=30: '%s'", r.notes[i].text);
    sim_free(&r);
}

/* Light cuts piece by piece (docs/posts.md "Light cuts"), forced (canon_opts_t.light_pieces = 1)
 * so that the variant is exercised whatever the estimate says, judged by the simulator, which
 * knows nothing of how the post chose its passes: a 10 mm mill slots along x (half the stock's
 * height), then a 6 mm mill follows the slot's +y wall 0.5 mm inside it (a ring of 2.5 mm)
 * from beyond the slot's end (fresh stock there: full width) and, for a second plan, back round
 * the slot's other end. No overload (section over max_doc x D by a quarter), no error, no
 * plunge, the plan's shape; the same with piece by piece off. */
static void test_light_pieces(void)
{
    tool_lib_t lib;
    mesh_t part = {0};
    post_dialect_t d;
    if (tools_read("posts/default.tools", &lib) < 0) {
        CHECK(0, "%s", cnc_last_error());
        return;
    }
    if (post_dialect_find("linuxcnc", "posts", &d) < 0 || gen_part("plate", 7, &part) < 0) {
        CHECK(0, "%s", cnc_last_error());
        tools_free(&lib);
        return;
    }
    machfile_t mach;
    machfile_default(&mach);
    int mixed_seen = 0;
    for (int variant = 0; variant < 2; variant++)
        for (int mode = 1; mode >= -1; mode -= 2) {
            plan_t p;
            if (plan_init_for_mesh(&p, &part, "gen", 1, 2) < 0) {
                CHECK(0, "%s", cnc_last_error());
                continue;
            }
            const double k = p.norm.scale, *H = p.stock_half;
            p.n_mill_tools = 2, p.n_drill_tools = 1;
            p.mill_radii[0] = 3 * k, p.mill_radii[1] = 5 * k;
            p.drill_radii[0] = 2 * k;
            const double depth = H[2] - H[2]; /* half the stock's height */
            double slot[4] = {-0.5 * H[0], 0, 0.5 * H[0], 0};
            plan_add_op(&p, MACHINE_OP_MILL, 0, 0, p.mill_radii[1], depth, slot, 2);
            const double y = 4.5 * k;
            double wall[6] = {-0.5 * H[0] - 8 * k, y, 0.5 * H[0], y, 0.5 * H[0] + 8 * k, -y};
            plan_add_op(&p, MACHINE_OP_MILL, 0, 0, p.mill_radii[0], depth, wall, variant ? 3 : 2);
            canon_opts_t co;
            canon_opts_default(&co);
            co.rotary = d.rotary;
            co.light_pieces = mode;
            canon_prog_t cp;
            post_buf_t buf = {0};
            if (canon_build(&p, &lib, &mach, &co, &cp) < 0) {
                CHECK(0, "%s", cnc_last_error());
                plan_free(&p);
                continue;
            }
            if (mode == 1)
                mixed_seen += cp.n_light_mixed;
            CHECK(mode == 1 || cp.n_light_mixed == 0, "light_pieces -1: %d piece by piece",
                  cp.n_light_mixed);
            post_writer_t w = {post_buf_write, &buf};
            post_info_t info = {"plan", "default", "tools", 0};
            CHECK(post_emit(&d, &cp, &p, &info, &w) == 0, "%s", cnc_last_error());
            sim_opts_t so;
            sim_opts_default(&so);
            so.mach.fix.kind = MF_FIX_NONE; /* the cuts, not the vise (test_check_program) */
            so.plan = &p;
            so.tools = lib.t;
            so.n_tools = lib.n;
            gcode_opts_t go;
            sim_gcode_opts(&so, &go);
            gc_prog_t gp;
            sim_result_t r;
            memset(&r, 0, sizeof r);
            if (gcode_parse(buf.data, buf.n, "light pieces", &go, &gp) == 0 &&
                sim_run(&gp, &so, &r) == 0) {
                double iou = 0;
                CHECK(sim_iou_vs_plan(&r, &p, &iou) == 0 && iou >= 0.99,
                      "variant %d light_pieces %d: IoU vs the plan %.4f", variant, mode, iou);
                CHECK(r.n_overloads == 0 && r.n_errors == 0 && r.n_plunges == 0,
                      "variant %d light_pieces %d: %d overloads (load %.2f on line %d), %d "
                      "errors, %d plunges",
                      variant, mode, r.n_overloads, r.max_load, r.max_load_line, r.n_errors,
                      r.n_plunges);
                CHECK(r.max_load > 0.3, "variant %d: the check judged nothing (load %.2f)",
                      variant, r.max_load);
                /* and within the tolerance alone: the grid's slack grows with the depth of cut,
                 * and these passes are deep (light pieces' ap twice as deep measure 1.8) */
                CHECK(r.max_load <= 1 + SIM_OVERLOAD_TOL,
                      "variant %d light_pieces %d: section %.2f x max_doc x D on line %d",
                      variant, mode, r.max_load, r.max_load_line);
                printf("light pieces: variant %d light_pieces %+d: %d piece by piece, cycle "
                       "%.1f s, load %.2f (line %d)\n",
                       variant, mode, cp.n_light_mixed, r.cycle_s, r.max_load, r.max_load_line);

            } else
                CHECK(0, "%s", cnc_last_error());
            sim_free(&r);
            gcode_free(&gp);
            free(buf.data);
            canon_free(&cp);
            plan_free(&p);
        }
    CHECK(mixed_seen > 0, "light_pieces 1 never cut piece by piece: the test exercises nothing");
    mesh_free(&part);
    tools_free(&lib);
}

int main(void)
{
    tool_lib_t lib;
    if (tools_parse(tools_text, "t.tools", &lib) < 0) {
        printf("%s\n", cnc_last_error());
        return 1;
    }
    test_interpreter(&lib);
    test_known_answers(&lib);
    test_findings(&lib);
    test_plunge_air(&lib);
    test_links(&lib);
    test_overload();
    test_plan_hash();
    test_chain();
    test_check_program();
    test_light_pieces();
    test_fuzz(&lib);
    tools_free(&lib);
    return test_report("test_sim");
}
