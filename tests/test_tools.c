/* test_tools.c — tool assemblies (workcell.h): the documented defaults for old-format libraries,
 * the key=value assembly columns and their errors, the outline (profile, radius at a height,
 * reach within a clearance), the drill tip, and the header round trip (format, then parse). */
#include "util/cnc_error.h"
#include "testlib.h"
#include "workcell/workcell.h"

#include <math.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static void test_old_format_defaults(void)
{
    /* Nine columns only: the defaults of workcell.h / docs/posts.md "Tool assemblies". */
    tool_lib_t lib;
    int rc = tools_parse("1 mill 6 55 3 1.5 800 250 12000 6mm\n"
                         "2 mill 3 45 2 0.8 500 150 16000\n"
                         "25 drill 4 55 2 4 170 170 6000 4mm drill\n",
                         "old.tools", &lib);
    CHECK(rc == 0, "%s", cnc_last_error());
    if (rc < 0)
        return;
    const tool_t *m6 = &lib.t[0], *m3 = &lib.t[1], *d4 = &lib.t[2];
    /* 6 mm mill: shank 6, flutes 3×D = 18, stick-out max(18 + 6, 55/3) = 24, holder the rest
     * (31 mm of the smallest ER holder that takes a 6 mm shank, an ER11: its 13 mm nut, 3 mm
     * of its body and its 15 mm flange). */
    CHECK_NEAR(m6->shank_d, 6, 1e-12, "m6 shank");
    CHECK_NEAR(m6->flute_len, 18, 1e-12, "m6 flute");
    CHECK_NEAR(m6->stickout, 24, 1e-12, "m6 stick-out");
    CHECK_NEAR(m6->holder_len, 31, 1e-12, "m6 holder length");
    CHECK(!strcmp(m6->holder_name, "ER11"), "m6 holder %s", m6->holder_name);
    CHECK_NEAR(m6->holder[0].d_bottom, 19, 1e-12, "ER11 nut diameter");
    CHECK_NEAR(tools_radius_at(m6, 24 + 14), 0.5 * (22 + (35 - 22) / 42.0), 1e-9,
               "a shortened ER11 body keeps its cone (22 -> 35 mm over 42 mm): 1 mm into it");
    CHECK(!strcmp(m6->name, "6mm"), "name '%s'", m6->name);
    /* 3 mm mill on a 6 mm shank (DIN 6535 below 6 mm): flutes 9, stick-out max(15, 15) = 15. */
    CHECK_NEAR(m3->shank_d, 6, 1e-12, "m3 shank");
    CHECK_NEAR(m3->flute_len, 9, 1e-12, "m3 flute");
    CHECK_NEAR(m3->stickout, 15, 1e-12, "m3 stick-out");
    /* Drill: point 118°, tip 2 / tan(59°) = 1.2017 mm, flutes 5×D + tip. */
    CHECK_NEAR(d4->point_angle, 118, 1e-12, "drill point");
    CHECK_NEAR(tools_tip_len(d4), 2.0 / tan(59 * M_PI / 180), 1e-12, "drill tip");
    CHECK_NEAR(d4->flute_len, 20 + 2.0 / tan(59 * M_PI / 180), 1e-9, "drill flute");
    CHECK_NEAR(d4->shank_d, 4, 1e-12, "drill shank");
    CHECK_NEAR(tools_tip_len(m6), 0, 0, "flat mill has no tip");
    tools_free(&lib);
}

static void test_assembly_columns(void)
{
    tool_lib_t lib;
    int rc = tools_parse("12 mill 3 108 2 0.5 400 120 16000 flute=6 neck=2.8x30 shank=6 "
                         "holder=ER16 3mm long reach\n"
                         "7 mill 10 100 3 2 900 300 9000 flute=22 holder=28x18,32-42x37,63x15\n"
                         "30 drill 10 165 2 10 140 140 3000 flute=87 point=135 holder=ER16\n",
                         "new.tools", &lib);
    CHECK(rc == 0, "%s", cnc_last_error());
    if (rc < 0)
        return;
    const tool_t *lr = &lib.t[0], *m10 = &lib.t[1], *d10 = &lib.t[2];
    CHECK(!strcmp(lr->name, "3mm long reach"), "name '%s'", lr->name);
    CHECK_NEAR(lr->holder_len, 70, 1e-12, "ER16 catalogue projection");
    CHECK_NEAR(lr->stickout, 38, 1e-12, "stick-out = 108 - 70");
    CHECK_NEAR(lr->neck_d, 2.8, 1e-12, "neck diameter");
    CHECK_NEAR(lr->reach, 30, 1e-12, "reach");
    /* Outline from the tip: flutes r 1.5 to 6, neck r 1.4 to 30, shank r 3 to 38, holder. */
    tool_seg_t seg[TOOL_MAX_SEGS];
    int n = tools_profile(lr, seg);
    CHECK(n == 6, "segments %d", n);
    CHECK(seg[0].part == TOOL_PART_FLUTE && seg[1].part == TOOL_PART_NECK &&
              seg[2].part == TOOL_PART_SHANK && seg[3].part == TOOL_PART_HOLDER,
          "parts");
    CHECK_NEAR(seg[n - 1].z1, 108, 1e-9, "the outline ends at the gauge line");
    CHECK_NEAR(tools_radius_at(lr, 3), 1.5, 1e-12, "radius in the flutes");
    CHECK_NEAR(tools_radius_at(lr, 20), 1.4, 1e-12, "radius in the neck");
    CHECK_NEAR(tools_radius_at(lr, 35), 3, 1e-12, "radius on the shank");
    CHECK_NEAR(tools_radius_at(lr, 40), 14, 1e-12, "radius of the ER16 nut");
    CHECK_NEAR(tools_radius_at(lr, 200), 0, 0, "above the gauge line");
    /* Cone: the ER16 body widens 32 -> 42 over 37 mm starting 18 mm above the nose. */
    CHECK_NEAR(tools_radius_at(lr, 38 + 18 + 18.5), 0.5 * 37, 1e-9, "mid-cone radius");
    CHECK_NEAR(tools_max_radius(lr, 0, 30), 1.5, 1e-12, "max radius below the reach");
    /* In a 2 mm-radius slot the shank (r 3) is the first part that does not fit: 30 mm deep;
     * in a 5 mm one the holder's nut (r 14) at the stick-out, 38 mm. */
    CHECK_NEAR(tools_reach_within(lr, 2), 30, 1e-12, "reach within r 2");
    CHECK_NEAR(tools_reach_within(lr, 5), 38, 1e-12, "reach within r 5");
    CHECK_NEAR(tools_reach_within(lr, 40), 108, 1e-12, "reach when open");
    CHECK(m10->n_holder == 3 && m10->holder_name[0] == 0, "explicit stack");
    CHECK_NEAR(m10->holder[1].d_top, 42, 1e-12, "cone top");
    CHECK_NEAR(m10->stickout, 30, 1e-12, "stick-out of the explicit stack");
    CHECK_NEAR(d10->point_angle, 135, 1e-12, "point");
    CHECK_NEAR(d10->stickout, 95, 1e-12, "drill stick-out");
    /* Round trip through the header form. */
    for (int i = 0; i < lib.n; i++) {
        char buf[256];
        tools_format_assembly(&lib.t[i], buf, sizeof buf);
        tool_t t = lib.t[i];
        tool_t u = {0};
        u.number = t.number, u.type = t.type, u.diameter = t.diameter, u.length = t.length;
        char *save = NULL;
        int ok = 1;
        for (char *tok = strtok_r(buf, " ", &save); tok; tok = strtok_r(NULL, " ", &save))
            ok &= tools_parse_assembly_token(&u, tok, "hdr") == 1;
        CHECK(ok && tools_default_assembly(&u) == 0, "T%d round trip: %s", t.number,
              cnc_last_error());
        CHECK_NEAR(u.stickout, t.stickout, 1e-9, "round-trip stick-out");
        CHECK_NEAR(u.flute_len, t.flute_len, 1e-9, "round-trip flute");
        CHECK_NEAR(u.reach, t.reach, 1e-9, "round-trip reach");
        CHECK_NEAR(tools_radius_at(&u, t.stickout + 1), tools_radius_at(&t, t.stickout + 1),
                   1e-9, "round-trip holder");
    }
    tools_free(&lib);
}

static void test_bad_assemblies(void)
{
    static const struct {
        const char *text, *expect;
    } bad[] = {
        {"1 mill 6 100 3 1.5 800 250 1 flute=0\n", "t.tools:1: 'flute=0': flute length"},
        {"1 mill 6 100 3 1.5 800 250 1 flute=nan\n", "t.tools:1: 'flute=nan'"},
        {"1 mill 6 100 3 1.5 800 250 1 neck=2.8\n", "neck: expected DIAMETERxREACH"},
        {"1 mill 6 100 3 1.5 800 250 1 holder=ER99x\n", "t.tools:1: 'holder=ER99x': holder:"},
        {"1 mill 6 100 3 1.5 800 250 1 holder=1,2,3,4,5\n", "holder"},
        {"1 mill 6 100 3 1.5 800 250 1 point=20\n", "point angle"},
        {"1 mill 6 100 3 1.5 800 250 1 colour=red\n", "unknown tool column 'colour'"},
        /* physically impossible assemblies, named by tool and line */
        {"1 mill 6 80 3 1.5 800 250 1 flute=18 holder=28x70\n", "T1: flute length 18 mm is longer"},
        {"1 mill 6 60 3 1.5 800 250 1 holder=28x60\n", "nothing sticks out"},
        {"1 mill 6 100 3 1.5 800 250 1 neck=7x20\n", "neck diameter 7 mm is wider"},
        {"1 mill 6 100 3 1.5 800 250 1 flute=18 neck=5x10\n", "neck reach 10 mm"},
        {"1 mill 16 100 3 1.5 800 250 1 holder=ER16\n", "does not fit an ER16"},
        {"1 mill 6 100 3 1.5 800 250 1 holder=5x30\n", "narrower than the mill's shank"},
        {"1 mill 6 100 3 20 800 250 1 flute=18\n", "T1: max depth of cut 20 mm is deeper than"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        tool_lib_t lib;
        int rc = tools_parse(bad[i].text, "t.tools", &lib);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[i].expect), "bad %zu: rc %d %s",
              i, rc, cnc_last_error());
    }
}

static void test_default_library(void)
{
    tool_lib_t lib;
    int rc = tools_read("posts/default.tools", &lib);
    CHECK(rc == 0, "%s", cnc_last_error());
    if (rc < 0)
        return;
    int long_reach = 0;
    for (int i = 0; i < lib.n; i++) {
        const tool_t *t = &lib.t[i];
        CHECK(t->assembly_given & TOOL_GIVEN_HOLDER, "T%d names its holder", t->number);
        /* Catalogue ranges: flutes 2-4×D for mills (long-reach: short flutes, long necks),
         * a jobber drill's flutes longer than 8×D. */
        if (t->type == TOOL_MILL && t->reach == 0)
            CHECK(t->flute_len >= 2 * t->diameter - 1e-9 && t->flute_len <= 4 * t->diameter,
                  "T%d flute %g", t->number, t->flute_len);
        if (t->type == TOOL_DRILL)
            CHECK(t->flute_len >= 8 * t->diameter, "T%d drill flute %g", t->number, t->flute_len);
        long_reach += t->reach > 4 * t->diameter;
        CHECK(t->stickout > t->flute_len, "T%d stick-out %g", t->number, t->stickout);
    }
    CHECK(long_reach >= 3, "long-reach mills: %d", long_reach);
    tools_free(&lib);
}

int main(void)
{
    test_old_format_defaults();
    test_assembly_columns();
    test_bad_assemblies();
    test_default_library();
    return test_report("test_tools");
}
