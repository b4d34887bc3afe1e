/* test_sim_crash.c — the simulator's crash checks (docs/sim.md "Crashes: the tool assembly and
 * the fixture"): known answers for a holder entering the wall of a deep narrow pocket, a shank
 * rubbing above the flutes, a side cut into the vise, a tip below the jaws' top (vise, plate, no
 * fixture), a tilted table standing a jaw in the tool's way, arcs crossing a travel limit whose
 * ends are inside (and a program passing close to every limit without touching one), a cycle
 * time over 24 h, a second set-up turned by hand, and a program's own tool list getting default
 * assemblies. Each finding is looked for on its line, with its penetration depth. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "sim/gcode.h"
#include "workcell/workcell.h"
#include "sim/sim.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* T1: a long 8 mm mill (stick-out 102, flutes 40); T2: a short 8 mm mill (stick-out 32 under a
 * 28 mm holder nut); T3: a 3 mm mill, flutes 9, a 2.8 mm neck to 14, a 6 mm shank, stick-out
 * 42; T4: a 6 mm mill, flutes 18, stick-out 42. */
static const char *tools_text =
    "1 mill 8 120 3 2 800 200 10000 flute=40 shank=8 holder=28x18 long 8mm\n"
    "2 mill 8 50  3 2 800 200 10000 flute=20 shank=8 holder=28x18 short 8mm\n"
    "3 mill 3 60  2 1 500 150 16000 flute=9 neck=2.8x14 shank=6 holder=28x18 3mm necked\n"
    "4 mill 6 60  3 2 800 200 12000 flute=18 shank=6 holder=28x18 6mm\n";

/* Parse and simulate prog on a sx x sy x sz stock held by fixture fix; a failure of either is a
 * failed check (with the stored message). */
static int run(const char *prog, const tool_lib_t *lib, double sx, double sy, double sz, int fix,
               sim_result_t *r)
{
    gc_prog_t p;
    sim_opts_t so;
    sim_opts_default(&so);
    so.mach.fix.kind = (mf_fixture_kind_t)fix;
    so.stock_mm[0] = sx, so.stock_mm[1] = sy, so.stock_mm[2] = sz;
    if (lib) {
        so.tools = lib->t;
        so.n_tools = lib->n;
    }
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    memset(r, 0, sizeof *r);
    int rc = gcode_parse(prog, strlen(prog), "c.nc", &go, &p);
    if (rc == 0)
        rc = sim_run(&p, &so, r);
    gcode_free(&p);
    CHECK(rc == 0, "%s", cnc_last_error());
    return rc;
}

/* The line of the first program line holding `mark`. */
static int line_of(const char *prog, const char *mark)
{
    const char *at = strstr(prog, mark);
    if (!at)
        return -1;
    int line = 1;
    for (const char *q = prog; q < at; q++)
        line += *q == '\n';
    return line;
}

static const gc_note_t *finding(const sim_result_t *r, const char *kind, int line)
{
    for (int i = 0; i < r->n_notes; i++)
        if (strcmp(r->notes[i].kind, kind) == 0 && r->notes[i].line == line)
            return &r->notes[i];
    return NULL;
}

static int count(const sim_result_t *r, const char *kind)
{
    int n = 0;
    for (int i = 0; i < r->n_notes; i++)
        n += strcmp(r->notes[i].kind, kind) == 0;
    return n;
}

static int errors_on(const sim_result_t *r, int line)
{
    int n = 0;
    for (int i = 0; i < r->n_notes; i++)
        n += r->notes[i].line == line && r->notes[i].level == GC_NOTE_ERROR;
    return n;
}

static void dump(const sim_result_t *r)
{
    for (int i = 0; i < r->n_notes; i++)
        printf("    c.nc:%d: %s [%s] depth %.4f volume %.4g\n", r->notes[i].line, r->notes[i].text,
               r->notes[i].kind, r->notes[i].depth, r->notes[i].volume);
}

/* Expect a finding of `kind` on the line marked `mark`, `depth` deep within tol. */
static const gc_note_t *expect(const sim_result_t *r, const char *prog, const char *kind,
                               const char *mark, double depth, double tol)
{
    int line = line_of(prog, mark);
    const gc_note_t *n = finding(r, kind, line);
    CHECK(n != NULL, "%s on line %d (%s)", kind, line, mark);
    if (n) {
        CHECK(n->level == GC_NOTE_ERROR, "%s is an error", kind);
        CHECK(fabs(n->depth - depth) <= tol, "%s on line %d: depth %.4f, expected %.4f", kind, line,
              n->depth, depth);
        CHECK(n->has_pos, "%s has a position", kind);
        if (fabs(n->depth - depth) > tol)
            dump(r);
    } else {
        dump(r);
    }
    return n;
}

/* expect(), and where found its point's z (within 0.01) and volume (within 10 %) as closed
 * forms give them. */
static const gc_note_t *expect_solid(const sim_result_t *r, const char *prog, const char *kind,
                                     const char *mark, double depth, double z, double volume,
                                     const char *what)
{
    const gc_note_t *n = expect(r, prog, kind, mark, depth, 0.01);
    if (n) {
        CHECK_NEAR(n->pos[2], z, 0.01, what);
        CHECK(fabs(n->volume - volume) < 0.1 * volume, "%s: %.1f mm³, closed form %.1f", what,
              n->volume, volume);
    }
    return n;
}

#define START "%\nG21 G90 G17 G94\nG53 G0 Z0\n"
#define END "M5\nG53 G0 Z0\nM30\n%\n"

/* (a) The long tool cuts a pocket of radius 10, 34 deep; the short one goes into it: at Z-30 its
 * holder nut (radius 14, 32 above the tip) stays 2 mm above the top; at Z-34 the nut enters the
 * pocket's rim 2 mm deep, on a feed and on a rapid. */
static void test_holder(const tool_lib_t *lib)
{
    const char *prog = START "T1 M6\nG43 H1\nS10000 M3\nG0 X0 Y0\nZ2\nG1 Z-34 F200 (POCKET)\n"
                             "X6 F800\nG3 X6 Y0 I-6 J0\nG1 X0\nG0 Z2\nM5\nG53 G0 Z0\n"
                             "T2 M6\nG43 H2\nS10000 M3\nG0 X0 Y0\nZ2\nG1 Z-30 F200 (OK30)\n"
                             "G0 Z2 (UP30)\nG1 Z-34 F200 (DEEP)\nG0 Z2 (OUT)\nG0 Z-34 (RAPID)\n"
                             "G0 Z2\n" END;
    sim_result_t r;
    run(prog, lib, 60, 60, 50, MF_FIX_VISE, &r);
    for (int l = 1; l < line_of(prog, "(DEEP)"); l++)
        CHECK(errors_on(&r, l) == 0, "holder: no error before the deep plunge (line %d)", l);
    /* the nut's bottom at Z-2, the ring between its radius and the pocket's 2 mm into the rim */
    const gc_note_t *n = expect_solid(&r, prog, "holder-collision", "(DEEP)", 2.0, -2,
                                      M_PI * (14 * 14 - 10 * 10) * 2, "holder");
    if (n)
        CHECK(strstr(n->text, "holder") != NULL, "holder: message '%s'", n->text);
    expect(&r, prog, "holder-collision", "(OUT)", 2.0, 0.01);
    expect(&r, prog, "holder-collision", "(RAPID)", 2.0, 0.01);
    CHECK(count(&r, "shank-collision") == 0 && count(&r, "flute-length") == 0 &&
              count(&r, "rapid-in-material") == 0,
          "holder: only the holder touches");
    CHECK(count(&r, "cycle-time") == 0, "holder: no cycle-time warning");
    sim_free(&r);
}

/* (b) The 3 mm mill (flutes 9, neck 2.8 to 14, shank 6) plunges 9, 12 and 30 mm into solid
 * stock: at 9 nothing, at 12 the engagement exceeds the flutes by 3, at 30 by 21 and the shank
 * (radius 3, wider than the cutter) rubs 30 − 14 = 16 mm deep. The columns still count as cut. */
static void test_shank(const tool_lib_t *lib)
{
    const char *prog = START "T3 M6\nG43 H3\nS16000 M3\nG0 X-10 Y0\nZ2\nG1 Z-9 F100 (N9)\nG0 Z2\n"
                             "X10 Y0\nG1 Z-12 F100 (N12)\nG0 Z2\nX0 Y10\nG1 Z-30 F100 (N30)\n"
                             "G0 Z2\n" END;
    sim_result_t r;
    run(prog, lib, 40, 40, 50, MF_FIX_VISE, &r);
    CHECK(errors_on(&r, line_of(prog, "(N9)")) == 0, "shank: a plunge of the flute length is fine");
    expect(&r, prog, "flute-length", "(N12)", 3.0, 0.01);
    CHECK(!finding(&r, "shank-collision", line_of(prog, "(N12)")), "shank: not yet at 12");
    /* the flutes end at Z-21 (the cutter's column above them); the shank's bottom at Z-16 (the
     * ring between the shank and the cutter) */
    expect_solid(&r, prog, "flute-length", "(N30)", 21.0, -21, M_PI * 1.5 * 1.5 * 21,
                 "flute-length");
    const gc_note_t *s = expect_solid(&r, prog, "shank-collision", "(N30)", 16.0, -16,
                                      M_PI * (3 * 3 - 1.5 * 1.5) * 16, "shank");
    if (s)
        CHECK(strstr(s->text, "shank") != NULL, "shank: message '%s'", s->text);
    CHECK(count(&r, "holder-collision") == 0, "shank: the holder stays out (12 mm above the top)");
    /* the removal rule: each move still removes its column (docs/sim.md) */
    double v = M_PI * 1.5 * 1.5 * (9 + 12 + 30);
    CHECK(fabs(r.removed_mm3 - v) < 0.06 * v, "shank: removed %.1f mm³, the three holes %.1f",
          r.removed_mm3, v);
    sim_free(&r);
}

/* (c) A side cut along the stock's +Y face with the 6 mm mill at y = 12 (cutter 9..15): at Z-7
 * it runs 2 mm below the +Y jaw's top (Z-5: the jaws grip the bottom 5 mm of the 10 mm stock) and
 * into it; at Z-4.9 it passes 0.1 mm above. Coming down at X-70 (beyond the 125 mm jaws) is
 * fine. */
static void test_vise_side(const tool_lib_t *lib)
{
    const char *prog = START "T4 M6\nG43 H4\nS12000 M3\nG0 X-70 Y12\nZ2\nG1 Z-7 F200 (DOWN)\n"
                             "X0 F800 (SIDE)\nG0 Z2 (LEAVE)\nX-70 Y12\nG1 Z-4.9 F200 (DOWN2)\n"
                             "X0 F800 (SIDE2)\nG0 Z2\n" END;
    sim_result_t r;
    run(prog, lib, 40, 20, 10, MF_FIX_VISE, &r);
    CHECK(errors_on(&r, line_of(prog, "(DOWN)")) == 0, "vise: down outside the jaws is fine");
    const gc_note_t *n = expect(&r, prog, "fixture-collision", "(SIDE)", 2.0, 0.01);
    if (n)
        CHECK(strstr(n->text, "vise jaw (+Y)") && strstr(n->text, "flutes"), "vise: message '%s'",
              n->text);
    expect(&r, prog, "below-fixture", "(SIDE)", 2.0, 0.01);
    CHECK(errors_on(&r, line_of(prog, "(DOWN2)")) == 0 && errors_on(&r, line_of(prog, "(SIDE2)")) == 0,
          "vise: 0.1 mm above the jaws is fine");
    /* the retract starts inside the jaw: the move that leaves is reported too */
    expect(&r, prog, "fixture-collision", "(LEAVE)", 2.0, 0.01);
    expect(&r, prog, "below-fixture", "(LEAVE)", 2.0, 0.01);
    CHECK(r.n_errors == 4, "vise: %d errors, expected 4", r.n_errors);
    sim_free(&r);
}

/* (d) Plunges in the middle of the 40x20x10 stock: in a vise (jaws' top at Z-5) Z-7 is 2 mm into
 * the grip and Z-11 6 mm, and Z-11 also enters the vise body under the stock 1 mm; on a plate
 * (floor: the stock's bottom, Z-10) Z-9 is fine and Z-10.5 cuts 0.5 mm into the plate; with no
 * fixture Z-11 is fine. */
static void test_floor(const tool_lib_t *lib)
{
    const char *prog = START "T4 M6\nG43 H4\nS12000 M3\nG0 X0 Y0\nZ2\nG1 Z-7 F200 (F7)\nG0 Z2\n"
                             "X10 Y0\nG1 Z-11 F200 (F11)\nG0 Z2\n" END;
    sim_result_t r;
    run(prog, lib, 40, 20, 10, MF_FIX_VISE, &r);
    expect(&r, prog, "below-fixture", "(F7)", 2.0, 0.01);
    CHECK(!finding(&r, "fixture-collision", line_of(prog, "(F7)")), "floor: Z-7 hits no solid");
    expect(&r, prog, "below-fixture", "(F11)", 6.0, 0.01);
    const gc_note_t *n = expect(&r, prog, "fixture-collision", "(F11)", 1.0, 0.01);
    if (n)
        CHECK(strstr(n->text, "vise body") != NULL, "floor: message '%s'", n->text);
    sim_free(&r);

    const char *plate = START "T4 M6\nG43 H4\nS12000 M3\nG0 X0 Y0\nZ2\nG1 Z-9 F200 (P9)\nG0 Z2\n"
                              "X10 Y0\nG1 Z-10.5 F200 (P105)\nG0 Z2\n" END;
    run(plate, lib, 40, 20, 10, MF_FIX_PLATE, &r);
    CHECK(errors_on(&r, line_of(plate, "(P9)")) == 0, "plate: 1 mm above the plate is fine");
    n = expect(&r, plate, "fixture-collision", "(P105)", 0.5, 0.01);
    if (n)
        CHECK(strstr(n->text, "fixture plate") != NULL, "plate: message '%s'", n->text);
    expect(&r, plate, "below-fixture", "(P105)", 0.5, 0.01);
    sim_free(&r);

    run(prog, lib, 40, 20, 10, MF_FIX_NONE, &r);
    CHECK(r.n_errors == 0, "no fixture: %d errors", r.n_errors);
    sim_free(&r);
}

/* (c, tilted) A-90 turns the part a quarter turn about X: its +Y face comes up to Z5, and the +Y
 * jaw, beside that face and 125 mm long, now stands from Z5 to Z30 over work y 0..40. The 6 mm
 * mill coming down at Y0 overlaps it by its radius, 3 mm. A tilted cylinder is sampled on the
 * 12-gon around its rim (docs/sim.md "Crashes"): a ring point lies at y = 3 / cos 15 deg, so the
 * depth is reported at most 3.5 % of the radius deep, never shallow: 3.106 here. */
static void test_vise_tilted(const tool_lib_t *lib)
{
    const char *prog = START "G0 A-90\nT4 M6\nG43 H4\nS12000 M3\nG0 X-10 Y0\nZ7 (TZ7)\n" END;
    sim_result_t r;
    run(prog, lib, 40, 20, 10, MF_FIX_VISE, &r);
    const gc_note_t *n = expect(&r, prog, "fixture-collision", "(TZ7)", 3.0 / cos(M_PI / 12), 0.01);
    if (n)
        CHECK(strstr(n->text, "vise jaw (+Y)") != NULL, "tilted: message '%s'", n->text);
    sim_free(&r);
    run(prog, lib, 40, 20, 10, MF_FIX_NONE, &r);
    CHECK(r.n_errors == 0, "tilted, no fixture: %d errors", r.n_errors);
    sim_free(&r);
}

/* (e) Travel limits (±500 mm) along arcs: a full circle of radius 400 from X0 reaches X800, a ZX
 * arc from Z300 with its centre 150 above reaches Z600, both with their ends inside; a program
 * passing within 0.1..1 mm of every limit (a circle and a helix of radius 499, a ZX arc reaching
 * Z499.8, Z499.9, a corner at Y-499.9) has no finding. */
static void test_limits(const tool_lib_t *lib)
{
    const char *over = START "T4 M6\nG43 H4\nG0 X0 Y0 Z50\nG2 X0 Y0 I400 J0 F5000 (CIRCLE)\n"
                             "G0 Z300\nG18 G2 X0 Z300 I0 K150 (ZX)\nG17\n" END;
    sim_result_t r;
    run(over, lib, 40, 20, 10, MF_FIX_VISE, &r);
    int lc = line_of(over, "(CIRCLE)"), lz = line_of(over, "(ZX)");
    const gc_note_t *n = finding(&r, "limit", lc);
    CHECK(n && n->level == GC_NOTE_ERROR, "limit on the circle's line %d", lc);
    if (n) {
        CHECK(strstr(n->text, "X800.000") != NULL, "limit: message '%s'", n->text);
        CHECK_NEAR(n->pos[0], 800, 1e-6, "limit: at X800");
    }
    n = finding(&r, "limit", lz);
    CHECK(n && n->level == GC_NOTE_ERROR, "limit on the ZX arc's line %d", lz);
    if (n)
        CHECK_NEAR(n->pos[2], 600, 1e-6, "limit: at Z600");
    CHECK(r.n_errors == 2, "limits: %d errors, expected 2", r.n_errors);
    if (r.n_errors != 2)
        dump(&r);
    sim_free(&r);

    const char *near = START "T4 M6\nG43 H4\nG0 X0 Y0 Z50\nG1 X499 F5000\nG2 X499 Y0 I-499 J0\n"
                             "G3 X499 Y0 Z60 I-499 J0 P2\nG1 X0 Y0\nG0 Z499.9\nG0 Z300\n"
                             "G18 G2 X0 Z300 I0 K99.9\nG17\nG0 Z450\nG1 X-499.9 Y-499.9\n"
                             "G1 X499.9 Y499.9\n" END;
    run(near, lib, 40, 20, 10, MF_FIX_VISE, &r);
    CHECK(r.n_errors == 0, "close to the limits: %d errors", r.n_errors);
    if (r.n_errors)
        dump(&r);
    sim_free(&r);
}

/* (f) A cycle time over 24 h: a full circle of radius 5e8 at F0.000001 (and, reaching X1e9, a
 * limit); the warning names the arc's line, not the 60 s line before it. */
static void test_cycle_time(const tool_lib_t *lib)
{
    const char *prog = START "T4 M6\nG43 H4\nG0 X0 Y0 Z50\nG1 X1 F1 (SHORT)\n"
                             "G2 X1 Y0 I500000000 J0 F0.000001 (LONG)\n" END;
    sim_result_t r;
    run(prog, lib, 40, 20, 10, MF_FIX_VISE, &r);
    const gc_note_t *n = finding(&r, "cycle-time", line_of(prog, "(LONG)"));
    CHECK(n && n->level == GC_NOTE_WARNING, "cycle-time warning on the arc's line");
    if (n)
        CHECK(strstr(n->text, "24 h") != NULL, "cycle-time: message '%s'", n->text);
    CHECK(count(&r, "cycle-time") == 1, "one cycle-time warning");
    CHECK(finding(&r, "limit", line_of(prog, "(LONG)")) != NULL, "the arc also leaves the travel");
    CHECK(r.cycle_s > 86400, "cycle %.3g s", r.cycle_s);
    CHECK(r.seconds < 5, "the huge arc simulated in %.2f s", r.seconds);
    sim_free(&r);
}

/* Set-ups: a slot 2 deep at Y0 in set-up 1, then the part turned by hand 180° about X (set-up 2):
 * a slot 2 deep at Y5 cuts the old bottom at part y = -5; the material carries over; in set-up
 * 2 the vise grips the new bottom (the old top), so a plunge to Z-7 cuts into the grip. */
static void test_setups(const tool_lib_t *lib)
{
    const char *prog = START "T4 M6\nG43 H4\nS12000 M3\nG0 X-10 Y0\nZ2\nG1 Z-2 F200\nX10 F800\n"
                             "G0 Z2\nM5\nG53 G0 Z0\n(CNCNET SETUP N=2 RX=180 RY=0 RZ=0)\n"
                             "S12000 M3\nG0 X-10 Y5\nZ2\nG1 Z-2 F200 (S2CUT)\nX10 F800\nG0 Z2\n"
                             "X0 Y0\nG1 Z-7 F200 (S2LOW)\nG0 Z2\n" END;
    sim_result_t r;
    run(prog, lib, 40, 20, 10, MF_FIX_VISE, &r);
    CHECK(errors_on(&r, line_of(prog, "(S2CUT)")) == 0, "set-up 2: the slot is fine");
    expect(&r, prog, "below-fixture", "(S2LOW)", 2.0, 0.01);
    /* the part (origin at its centre, 10 high): set-up 1's slot in the top, set-up 2's in the
     * bottom at y = -5 */
    const double h = r.h;
    int ok = r.occ != NULL;
#define MAT(x, y, z)                                                                             \
    (r.occ[((size_t)(int)floor(((x) - r.g.lo[0]) / h) * r.g.n[1] +                              \
            (int)floor(((y) - r.g.lo[1]) / h)) * r.g.n[2] + (int)floor(((z) - r.g.lo[2]) / h)])
    if (ok) {
        CHECK(!MAT(0, 0, 4.2), "set-up 1's slot in the top");
        CHECK(MAT(0, 5, 4.2) && MAT(0, -5, 4.2), "beside set-up 1's slot");
        CHECK(!MAT(0, -5, -4.2), "set-up 2's slot in the old bottom at y = -5");
        CHECK(MAT(0, 5, -4.2), "and not at y = +5");
    }
#undef MAT
    CHECK(r.n_orient == 2, "two orientations (one per set-up): %d", r.n_orient);
    sim_free(&r);
}

/* The program's own tool list (no --tools): "(T1 mill D3.000 L45.000)" gets the default assembly
 * (tools_default_assembly: flutes 9, a 6 mm shank from 9 to 15, an ER11 holder from 15). The
 * reported case, cut 58 mm deep: the engagement exceeds the flutes by 49, the shank's bottom goes
 * 49 mm and the holder's 43 mm below the top. */
static void test_header_tools(void)
{
    const char *prog = "%\n(T1 mill D3.000 L45.000 3mm mill)\nG21 G90 G17 G94\nG53 G0 Z0\nT1 M6\n"
                       "G43 H1\nS16000 M3\nG0 X0 Y0\nZ2\nG1 Z-58 F100 (DEEP)\nG0 Z2\n" END;
    sim_result_t r;
    run(prog, NULL, 40, 40, 70, MF_FIX_VISE, &r);
    expect(&r, prog, "flute-length", "(DEEP)", 49.0, 0.01);
    expect(&r, prog, "shank-collision", "(DEEP)", 49.0, 0.01);
    expect(&r, prog, "holder-collision", "(DEEP)", 43.0, 0.01);
    CHECK(count(&r, "below-fixture") == 0 && count(&r, "fixture-collision") == 0,
          "header tools: the 70 mm stock's grip is below Z-58");
    sim_free(&r);
}

int main(void)
{
    tool_lib_t lib;
    if (tools_parse(tools_text, "c.tools", &lib) < 0) {
        printf("%s\n", cnc_last_error());
        return 1;
    }
    test_holder(&lib);
    test_shank(&lib);
    test_vise_side(&lib);
    test_floor(&lib);
    test_vise_tilted(&lib);
    test_limits(&lib);
    test_cycle_time(&lib);
    test_setups(&lib);
    test_header_tools();
    tools_free(&lib);
    return test_report("test_sim_crash");
}
