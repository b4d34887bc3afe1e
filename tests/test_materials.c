/* test_materials.c — the material table and feeds and speeds from the chip load (workcell.h
 * "cutting data"): known answers worked by hand from the formulas (n = 1000 vc / (pi D), f =
 * fz z n, chip thinning D / (2 sqrt(ae (D - ae)))), the shipped table, the precedence of
 * feeds=fixed, the tool file's new columns, the machine's spindle limit, and bad inputs with
 * their messages. */
#include "workcell/workcell.h"
#include "util/cnc_error.h"
#include "testlib.h"

#include <math.h>
#include <string.h>

static int tool_of(const tool_lib_t *lib, int number)
{
    const int i = tools_find(lib, number);
    CHECK(i >= 0, "T%d in the library", number);
    return i < 0 ? 0 : i;
}

static void test_shipped(void)
{
    mat_table_t mt;
    CHECK(materials_read("posts/materials.tbl", &mt) == 0, "%s", cnc_last_error());
    /* 5 materials x {carbide, hss} x {mill, drill} */
    CHECK(mt.n == 20 && mt.n_d == 6, "rows %d, diameters %d", mt.n, mt.n_d);
    tool_lib_t lib;
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    machfile_t m;
    CHECK(machfile_read("posts/default.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(m.spindle_max_rpm == 24000, "spindle limit %g", m.spindle_max_rpm);
    cut_data_t cd;
    /* T5: 6 mm 3-flute carbide end mill, max_doc 1.5, in aluminium (vc 300, fz 0.035 at D6,
     * ap/D 0.5): n = floor(300000 / (6 pi)) = 15915; f = 0.035 x 3 x 15915 = 1671.075;
     * ap = min(3, 1.5) = 1.5; plunge half the full-width feed */
    const tool_t *t5 = &lib.t[tool_of(&lib, 5)];
    CHECK(t5->tool_mat == TOOL_MAT_CARBIDE, "default: mills are carbide");
    CHECK(materials_cut_data(&mt, "aluminium-6061", t5, &m, 1, &cd) == 0, "%s", cnc_last_error());
    CHECK(cd.rpm == 15915 && !cd.rpm_limited, "T5 Al rpm %g", cd.rpm);
    CHECK_NEAR(cd.feed, 1671.075, 1e-9, "T5 Al feed");
    CHECK_NEAR(cd.plunge, 835.5375, 1e-9, "T5 Al plunge");
    CHECK_NEAR(cd.max_doc, 1.5, 1e-12, "T5 Al depth of cut");
    /* stainless (vc 80, fz 0.020, ap/D 0.2): n = floor(80000 / (6 pi)) = 4244, f = 254.64,
     * ap = min(1.2, 1.5) = 1.2; case does not matter in the name */
    CHECK(materials_cut_data(&mt, "Stainless-304", t5, &m, 1, &cd) == 0, "%s", cnc_last_error());
    CHECK(cd.rpm == 4244, "T5 stainless rpm %g", cd.rpm);
    CHECK_NEAR(cd.feed, 0.020 * 3 * 4244, 1e-9, "T5 stainless feed");
    CHECK_NEAR(cd.max_doc, 1.2, 1e-12, "T5 stainless depth of cut");
    /* T2: 3 mm 2-flute in aluminium needs floor(300000 / (3 pi)) = 31830: the spindle's 24000
     * instead, f = 0.018 x 2 x 24000 = 864 */
    const tool_t *t2 = &lib.t[tool_of(&lib, 2)];
    CHECK(materials_cut_data(&mt, "aluminium-6061", t2, &m, 1, &cd) == 0, "%s", cnc_last_error());
    CHECK(cd.rpm == 24000 && cd.rpm_limited, "T2 Al rpm %g (limited %d)", cd.rpm, cd.rpm_limited);
    CHECK_NEAR(cd.feed, 864, 1e-9, "T2 Al feed");
    /* T3, 4 mm: fz between D3 (0.018) and D6 (0.035), a third of the way: 0.0236667 */
    const tool_t *t3 = &lib.t[tool_of(&lib, 3)];
    CHECK(materials_cut_data(&mt, "aluminium-6061", t3, &m, 1, &cd) == 0, "%s", cnc_last_error());
    CHECK_NEAR(cd.fz, 0.018 + (0.035 - 0.018) / 3, 1e-12, "T3 chip load");
    /* chip thinning at 20 % of D: 1 / (2 sqrt(0.2 x 0.8)) = 1.25; the entry feed stays */
    CHECK(materials_cut_data(&mt, "aluminium-6061", t5, &m, 0.2, &cd) == 0, "%s", cnc_last_error());
    CHECK_NEAR(cd.thinning, 1.25, 1e-12, "thinning at 0.2");
    CHECK_NEAR(cd.feed, 1.25 * 1671.075, 1e-9, "thinned feed");
    CHECK_NEAR(cd.entry_feed, 1671.075, 1e-9, "entry feed");
    CHECK_NEAR(materials_thinning(0.1), 1 / 0.6, 1e-12, "thinning at 0.1");
    CHECK(materials_thinning(0.5) == 1 && materials_thinning(1) == 1, "no thinning at D/2 or more");
    /* T27: 6 mm HSS drill (the default for drills) in mild steel (vc 25, fz 0.050 at D6):
     * n = floor(25000 / (6 pi)) = 1326, feed 0.05 x 2 x 1326 = 132.6 for both, peck kept (6) */
    const tool_t *t27 = &lib.t[tool_of(&lib, 27)];
    CHECK(t27->tool_mat == TOOL_MAT_HSS, "default: drills are HSS");
    CHECK(materials_cut_data(&mt, "mild-steel", t27, &m, 0.2, &cd) == 0, "%s", cnc_last_error());
    CHECK(cd.rpm == 1326, "T27 steel rpm %g", cd.rpm);
    CHECK_NEAR(cd.feed, 132.6, 1e-9, "T27 steel feed (no thinning for drills)");
    CHECK_NEAR(cd.plunge, 132.6, 1e-9, "T27 steel drilling feed");
    CHECK_NEAR(cd.max_doc, 6, 1e-12, "T27 peck");
    /* an unknown material names the table's */
    CHECK(materials_cut_data(&mt, "titanium", t5, &m, 1, &cd) == CNC_EINVAL &&
              strstr(cnc_last_error(), "'titanium' is not in posts/materials.tbl") &&
              strstr(cnc_last_error(), "aluminium-6061, mild-steel, stainless-304, brass, pom"),
          "unknown material: %s", cnc_last_error());
    /* the whole library: every tool changed, T5 as above */
    CHECK(materials_apply(&mt, "aluminium-6061", &m, 1, &lib) == 0, "%s", cnc_last_error());
    t5 = &lib.t[tool_of(&lib, 5)];
    CHECK(t5->rpm == 15915 && fabs(t5->feed - 1671.075) < 1e-9 && t5->entry_feed == t5->feed,
          "applied T5: %g rpm %g mm/min", t5->rpm, t5->feed);
    tools_free(&lib);
    materials_free(&mt);
}

static void test_precedence(void)
{
    mat_table_t mt;
    const char *table = "diameters 3 6\n"
                        "alu carbide mill 300 0.5 0.02 0.04\n";
    CHECK(materials_parse(table, "t.tbl", &mt) == 0, "%s", cnc_last_error());
    tool_lib_t lib;
    const char *tools = "1 mill 6 100 3 1.5 800 250 12000 feeds=fixed mine\n"
                        "2 mill 6 100 3 1.5 800 250 12000 material=CARBIDE theirs\n"
                        "3 mill 6 100 3 1.5 800 250 12000 material=hss hss mill\n";
    CHECK(tools_parse(tools, "t.tools", &lib) == 0, "%s", cnc_last_error());
    CHECK(lib.t[0].fixed_feeds && !lib.t[1].fixed_feeds, "feeds=fixed read");
    CHECK(!strcmp(lib.t[0].name, "mine") && !strcmp(lib.t[2].name, "hss mill"), "names %s / %s",
          lib.t[0].name, lib.t[2].name);
    machfile_t m;
    machfile_default(&m);
    /* T3 is HSS: the table has no HSS row: an error naming the tool and its line */
    CHECK(materials_apply(&mt, "alu", &m, 1, &lib) == CNC_EINVAL &&
              strstr(cnc_last_error(), "no cutting data for alu in hss mill (T3, line 3"),
          "missing row: %s", cnc_last_error());
    lib.n = 2;
    CHECK(materials_apply(&mt, "alu", &m, 1, &lib) == 0, "%s", cnc_last_error());
    /* T1 keeps its file's figures; T2 takes n = floor(300000 / (6 pi)) = 15915,
     * f = 0.04 x 3 x 15915 = 1909.8 */
    CHECK(lib.t[0].feed == 800 && lib.t[0].rpm == 12000 && lib.t[0].plunge == 250,
          "fixed: %g %g", lib.t[0].feed, lib.t[0].rpm);
    CHECK(lib.t[1].rpm == 15915 && fabs(lib.t[1].feed - 1909.8) < 1e-9, "T2: %g %g",
          lib.t[1].rpm, lib.t[1].feed);
    /* a lower spindle limit lowers the feed with the speed */
    m.spindle_max_rpm = 10000;
    lib.t[1].max_doc = 1.5;
    cut_data_t cd;
    CHECK(materials_cut_data(&mt, "alu", &lib.t[1], &m, 1, &cd) == 0, "%s", cnc_last_error());
    CHECK(cd.rpm == 10000 && fabs(cd.feed - 1200) < 1e-9, "limited: %g %g", cd.rpm, cd.feed);
    lib.n = 3;
    tools_free(&lib);
    materials_free(&mt);
}

static void bad_table(const char *text, const char *want)
{
    mat_table_t mt;
    int rc = materials_parse(text, "bad.tbl", &mt);
    CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), want), "'%s': rc %d, %s (want '%s')",
          text, rc, cnc_last_error(), want);
    if (rc == 0)
        materials_free(&mt);
}

static void test_bad(void)
{
    const char *D = "diameters 3 6\n";
    char buf[512];
    bad_table("alu carbide mill 300 0.5 0.02 0.04\n",
              "bad.tbl:1: a 'diameters' line must come before the materials");
    bad_table("diameters 6 3\n", "bad.tbl:1: diameters: '3' is not a diameter in (0, 1000] mm");
    bad_table("diameters 0\n", "bad.tbl:1: diameters: '0'");
    bad_table("diameters\n", "bad.tbl:1: diameters: expected 1 to 16");
    bad_table("# nothing\n", "bad.tbl: no materials in the table");
    const struct {
        const char *row, *want;
    } rows[] = {
        {"alu carbide mill 300 0.5 0.02\n", "bad.tbl:2: expected 7 fields"},
        {"alu ceramic mill 300 0.5 0.02 0.04\n", "bad.tbl:2: tool material 'ceramic'"},
        {"alu carbide lathe 300 0.5 0.02 0.04\n", "bad.tbl:2: kind 'lathe'"},
        {"alu carbide mill 3000 0.5 0.02 0.04\n", "bad.tbl:2: cutting speed '3000' is not m/min in (0, 2000]"},
        {"alu carbide mill -1 0.5 0.02 0.04\n", "bad.tbl:2: cutting speed '-1'"},
        {"alu carbide mill nan 0.5 0.02 0.04\n", "bad.tbl:2: cutting speed 'nan'"},
        {"alu carbide mill 300 5 0.02 0.04\n", "bad.tbl:2: depth of cut per diameter '5'"},
        {"alu carbide mill 300 0.5 0.02 0\n", "bad.tbl:2: chip load '0' at D6 is not mm per tooth in (0, 1]"},
        {"alu carbide mill 300 0.5 2 0.04\n", "bad.tbl:2: chip load '2' at D3"},
        {"al/u carbide mill 300 0.5 0.02 0.04\n", "bad.tbl:2: material name 'al/u'"},
    };
    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {
        snprintf(buf, sizeof buf, "%s%s", D, rows[i].row);
        bad_table(buf, rows[i].want);
    }
    snprintf(buf, sizeof buf, "%salu carbide mill 300 0.5 0.02 0.04\nALU carbide mill 200 0.5 "
             "0.02 0.04\n", D);
    bad_table(buf, "bad.tbl:3: ALU carbide mill already given on line 2");
    /* the tool file's new columns */
    tool_lib_t lib;
    CHECK(tools_parse("1 mill 6 100 3 1.5 800 250 12000 material=ceramic x\n", "t.tools", &lib) ==
                  CNC_EFORMAT &&
              strstr(cnc_last_error(), "t.tools:1") && strstr(cnc_last_error(), "carbide or hss"),
          "material=ceramic: %s", cnc_last_error());
    CHECK(tools_parse("1 mill 6 100 3 1.5 800 250 12000 feeds=auto x\n", "t.tools", &lib) ==
              CNC_EFORMAT && strstr(cnc_last_error(), "feeds: expected fixed"),
          "feeds=auto: %s", cnc_last_error());
    /* the machine's spindle limit */
    machfile_t m;
    CHECK(machfile_parse("spindle_max_rpm 300000\n", "m.machine", &m) < 0 &&
              strstr(cnc_last_error(), "m.machine:1") && strstr(cnc_last_error(), "200000"),
          "spindle 300000: %s", cnc_last_error());
    CHECK(machfile_parse("spindle_max_rpm 0\n", "m.machine", &m) < 0, "spindle 0 refused");
    CHECK(machfile_parse("spindle_max_rpm 8000\n", "m.machine", &m) == 0 &&
              m.spindle_max_rpm == 8000, "spindle 8000: %s", cnc_last_error());
    /* an engagement outside 0.01..1 */
    mat_table_t mt;
    CHECK(materials_parse("diameters 6\nalu carbide mill 300 0.5 0.04\n", "t.tbl", &mt) == 0,
          "%s", cnc_last_error());
    CHECK(tools_parse("1 mill 6 100 3 1.5 800 250 12000\n", "t.tools", &lib) == 0, "%s",
          cnc_last_error());
    cut_data_t cd;
    machfile_default(&m);
    CHECK(materials_cut_data(&mt, "alu", &lib.t[0], &m, 0, &cd) == CNC_EINVAL &&
              strstr(cnc_last_error(), "radial engagement 0"),
          "engagement 0: %s", cnc_last_error());
    tools_free(&lib);
    materials_free(&mt);
}

int main(void)
{
    test_shipped();
    test_precedence();
    test_bad();
    return test_report("test_materials");
}
