/* test_post.c — the post-processor: tool library and machine file parsers, the 3+2 index
 * solver (closed-form angles and the property that the machine-frame path maps back onto the
 * plan's path), the safety rules of the canonical stream, grouping counts, and the dialects. */
#include "post/canon.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "plan/plan.h"
#include "post/post.h"
#include "testlib.h"

#include <math.h>
#include <stdio.h>
#include <unistd.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#define DEG (M_PI / 180)

static const char *lib_text =
    "# comment line\n"
    "  1 mill 6 50 3 1.5 800 250 12000 6mm flat   # trailing comment\n"
    "\n"
    "  2 mill 10 70 3 2.5 1000 300 9000\n"
    " 25 drill 4 55 2 4 170 170 6000 4mm drill\n";

/* An A/B trunnion (A about X carrying B about Y, A ±120, B ±360: the default before the A/C
 * one): the closed forms and kinematic properties below are written for it. */
static void machine_ab(machfile_t *m)
{
    int rc = machfile_parse("name generic-trunnion-AB\naxes XYZAB\norder AB\na_limits -120 120\n"
                            "b_limits -360 360\n", "ab.machine", m);
    CHECK(rc == 0, "A/B machine: %s", cnc_last_error());
}

/* The A/B trunnion in the variant that the low bits of it pick: bit 0 the order, bits 1 and 2
 * the axes' signs, bit 3 a pivot away from the part drawn from rng (property tests). */
static void machine_ab_variant(machfile_t *m, int it, cnc_rng_t *rng)
{
    machine_ab(m);
    m->order_ab = it & 1;
    m->sign[0] = (it & 2) ? -1 : 1;
    m->sign[1] = (it & 4) ? -1 : 1;
    if (it & 8) {
        m->pivot_at_part = 0;
        m->pivot[0] = cnc_rng_range(rng, -50, 50);
        m->pivot[1] = cnc_rng_range(rng, -50, 50);
        m->pivot[2] = cnc_rng_range(rng, -80, 0);
    }
}

/* A text that a parser must refuse (CNC_EFORMAT) with a message containing expect. */
typedef struct {
    const char *text, *expect;
} refusal_t;

static int parse_tools(const char *text, const char *name)
{
    tool_lib_t lib;
    int rc = tools_parse(text, name, &lib);
    if (rc == 0)
        tools_free(&lib);
    return rc;
}

static int parse_machine(const char *text, const char *name)
{
    machfile_t m;
    return machfile_parse(text, name, &m);
}

static void check_refusals(int (*parse)(const char *text, const char *name), const char *name,
                           const refusal_t *bad, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        int rc = parse(bad[i].text, name);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[i].expect), "bad %zu: %s", i,
              cnc_last_error());
    }
}

static void test_tools(void)
{
    tool_lib_t lib;
    CHECK(tools_parse(lib_text, "t.tools", &lib) == 0, "%s", cnc_last_error());
    CHECK(lib.n == 3, "n %d", lib.n);
    CHECK(lib.t[0].number == 1 && lib.t[0].type == TOOL_MILL && lib.t[0].diameter == 6 &&
              lib.t[0].length == 50 && lib.t[0].flutes == 3 && lib.t[0].max_doc == 1.5 &&
              lib.t[0].feed == 800 && lib.t[0].plunge == 250 && lib.t[0].rpm == 12000,
          "tool 1 fields");
    CHECK(!strcmp(lib.t[0].name, "6mm flat"), "name '%s'", lib.t[0].name);
    CHECK(lib.t[1].line == 4 && lib.t[1].name[0] == 0, "line %d", lib.t[1].line);
    /* nearest of the right type within the tolerance */
    CHECK(tools_match(&lib, TOOL_MILL, 3.02, 0.05, "op 0") == 0, "match 3.02");
    CHECK(tools_match(&lib, TOOL_MILL, 4.99, 0.05, "op 0") == 1, "match 4.99");
    CHECK(tools_match(&lib, TOOL_DRILL, 2.0, 0.05, "op 0") == 2, "match drill");
    int rc = tools_match(&lib, TOOL_MILL, 4.0, 0.05, "operation 7");
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 7") &&
              strstr(cnc_last_error(), "radius 4 mm"),
          "no-match message: %s", cnc_last_error());
    /* the LinuxCNC table in inches: 6 mm = 0.23622047 in, 50 mm = 1.96850394 in */
    post_buf_t b = {0};
    FILE *f = tmpfile();
    tools_write_tbl(f, lib.t, 1, 1);
    rewind(f);
    char line[256] = "";
    CHECK(fgets(line, sizeof line, f) != NULL, "tbl line");
    CHECK(!strncmp(line, "T1 P1 D0.23622047 Z+1.96850394 ;", 32), "tbl '%s'", line);
    fclose(f);
    post_buf_free(&b);
    tools_free(&lib);

    static const refusal_t bad[] = {
        {"1 mill 6 50 3 1.5 800 250\n", "t.tools:1: expected 9 fields"},
        {"\n\n1 lathe 6 50 3 1.5 800 250 100\n", "t.tools:3: type: 'lathe'"},
        {"1 mill 6 50 2.5 1.5 800 250 100\n", "t.tools:1: flutes: '2.5' is not a whole number"},
        {"1 mill -6 50 2 1.5 800 250 100\n", "t.tools:1: diameter: '-6'"},
        {"1 mill nan 50 2 1.5 800 250 100\n", "t.tools:1: diameter: 'nan'"},
        {"1 mill 6 50 2 1.5 800 250 100\n1 drill 3 50 2 1.5 800 250 100\n",
         "t.tools:2: tool number 1 already used on line 1"},
        {"# nothing\n", "t.tools: no tools"},
    };
    check_refusals(parse_tools, "t.tools", bad, sizeof bad / sizeof bad[0]);
}

static void test_machfile(void)
{
    machfile_t m, d;
    char *text = NULL;
    FILE *f = fopen("posts/default.machine", "rb");
    CHECK(f != NULL, "posts/default.machine");
    if (f) {
        text = calloc(1 << 16, 1);
        size_t n = fread(text, 1, (1 << 16) - 1, f);
        text[n] = 0;
        fclose(f);
        CHECK(machfile_parse(text, "default.machine", &m) == 0, "%s", cnc_last_error());
        machfile_default(&d);
        /* the bundled file and the built-in default agree */
        CHECK(!strcmp(m.name, d.name) && m.order_ab == d.order_ab && m.sign[0] == d.sign[0] &&
                  m.sign[1] == d.sign[1] && m.pivot_at_part == d.pivot_at_part &&
                  !memcmp(m.lim, d.lim, sizeof m.lim) && m.rapid_xyz == d.rapid_xyz &&
                  m.rapid_ab == d.rapid_ab && m.clearance_mm == d.clearance_mm &&
                  m.rapid_clear_mm == d.rapid_clear_mm && m.tool_change_s == d.tool_change_s,
              "default.machine differs from machfile_default");
        free(text);
    }
    CHECK(machfile_parse("name x\naxes XYZAB\npivot 1 2 3\norder BA\na_sign -1\n", "m", &m) == 0, "%s",
          cnc_last_error());
    CHECK(!m.pivot_at_part && m.pivot[2] == 3 && !m.order_ab && m.sign[0] == -1, "fields");
    static const refusal_t bad[] = {
        {"name x\nfoo 1\n", "m:2: unknown key 'foo'"},
        {"a_sign 2\n", "m:1: a_sign: expected 1 or -1"},
        {"a_limits 10 -10\n", "m:1: a_limits: expected two numbers MIN MAX"},
        {"order XY\n", "m:1: order:"},
        {"rapid_xyz 0\n", "m:1: rapid_xyz: expected one number > 0"},
        {"pivot 1 2\n", "m:1: pivot:"},
        {"kinematics head-head\n", "m:1: kinematics: only 'table-table'"},
    };
    check_refusals(parse_machine, "m", bad, sizeof bad / sizeof bad[0]);
}

/* The table rotation written out independently of machfile.c: the workpiece turns by
 * -sign·A about X and -sign·B about Y, A carrying B (AB) or B carrying A (BA). */
static void table_rot(int order_ab, double sa, double sb, double A, double B, double Rt[9])
{
    double al = -sa * A * DEG, be = -sb * B * DEG;
    double Rx[9] = {1, 0, 0, 0, cos(al), -sin(al), 0, sin(al), cos(al)};
    double Ry[9] = {cos(be), 0, sin(be), 0, 1, 0, -sin(be), 0, cos(be)};
    const double *L = order_ab ? Rx : Ry, *Rr = order_ab ? Ry : Rx;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0;
            for (int k = 0; k < 3; k++)
                s += L[3 * i + k] * Rr[3 * k + j];
            Rt[3 * i + j] = s;
        }
}

/* Rotation about X (0), Y (1) or Z (2) by deg degrees, right-handed (the test's own). */
static void rot_axis(int axis, double deg, double M[9])
{
    const double c = cos(deg * DEG), s = sin(deg * DEG);
    const int i = (axis + 1) % 3, j = (axis + 2) % 3;
    memset(M, 0, 9 * sizeof *M);
    M[4 * axis] = 1;
    M[3 * i + i] = c, M[3 * i + j] = -s, M[3 * j + i] = s, M[3 * j + j] = c;
}

static void test_index(void)
{
    machfile_t m;
    machine_ab(&m);
    double R[9], ab[2], phi;
    /* theta_x = +90: the part turns +90 about X; RS274 sign +1 means A = -90 (closed form). */
    machine_rotation(90 * DEG, 0, R);
    CHECK(machfile_solve_index(&m, R, ab, &phi) == 0, "%s", cnc_last_error());
    CHECK_NEAR(ab[0], -90, 1e-9, "A for theta_x 90");
    CHECK_NEAR(ab[1], 0, 1e-9, "B for theta_x 90");
    CHECK_NEAR(phi, 0, 1e-9, "phi");
    /* theta_y = -90: tool axis is part +X; B = +90 */
    machine_rotation(0, -90 * DEG, R);
    CHECK(machfile_solve_index(&m, R, ab, &phi) == 0, "%s", cnc_last_error());
    CHECK_NEAR(ab[0], 0, 1e-9, "A for theta_y -90");
    CHECK_NEAR(ab[1], 90, 1e-9, "B for theta_y -90");
    /* order BA matches the plan's R = Ry·Rx exactly: A = -theta_x, B = -theta_y, phi = 0;
     * with a_sign -1, A = +theta_x. */
    m.order_ab = 0;
    m.sign[0] = -1;
    machine_rotation(30 * DEG, 20 * DEG, R);
    CHECK(machfile_solve_index(&m, R, ab, &phi) == 0, "%s", cnc_last_error());
    CHECK_NEAR(ab[0], 30, 1e-9, "BA: A");
    CHECK_NEAR(ab[1], -20, 1e-9, "BA: B");
    CHECK_NEAR(phi, 0, 1e-9, "BA: phi");
    /* unreachable: A limited to ±30 */
    machine_ab(&m);
    m.lim[MF_A][0] = -30, m.lim[MF_A][1] = 30;
    machine_rotation(90 * DEG, 0, R);
    int rc = machfile_solve_index(&m, R, ab, &phi);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "A=-90.000") &&
              strstr(cnc_last_error(), "outside"),
          "unreachable: %s", cnc_last_error());

    /* Property: for random rotations within the limits and both orders and signs, the
     * machine-frame path maps back onto the plan's path: a part point p that the plan puts at
     * q = R p is where the table puts it, P + Rt (c0 + p − P), with Rt from the test's own
     * kinematics. */
    plan_t plan;
    CHECK(plan_read("tests/data/post/asym.json", &plan) == 0, "%s", cnc_last_error());
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 4);
    double worst = 0;
    int fails = 0;
    for (int it = 0; it < 400; it++) {
        machine_ab_variant(&m, it, &rng);
        double tx = cnc_rng_range(&rng, -85, 85) * DEG, ty = cnc_rng_range(&rng, -85, 85) * DEG;
        machine_rotation(tx, ty, R);
        if (machfile_solve_index(&m, R, ab, &phi) < 0) {
            fails++;
            continue;
        }
        CHECK(ab[0] >= m.lim[MF_A][0] && ab[0] <= m.lim[MF_A][1], "A %g in limits", ab[0]);
        double Rt[9];
        table_rot(m.order_ab, m.sign[0], m.sign[1], ab[0], ab[1], Rt);
        double wz[3] = {0, 0, 0}, c0[3] = {0, 0, -10}; /* stock 20 high: centre 10 below zero */
        double P[3];
        memcpy(P, m.pivot_at_part ? c0 : m.pivot, sizeof P);
        for (int k = 0; k < 4; k++) {
            double p[3] = {cnc_rng_range(&rng, -30, 30), cnc_rng_range(&rng, -20, 20),
                           cnc_rng_range(&rng, -10, 10)};
            double q[3], w[3], ref[3];
            for (int i = 0; i < 3; i++)
                q[i] = R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2];
            canon_plan_to_work(&plan, &m, wz, ab[0], ab[1], phi, q, w);
            double v[3] = {c0[0] + p[0] - P[0], c0[1] + p[1] - P[1], c0[2] + p[2] - P[2]};
            for (int i = 0; i < 3; i++) {
                ref[i] = P[i] + Rt[3 * i] * v[0] + Rt[3 * i + 1] * v[1] + Rt[3 * i + 2] * v[2];
                worst = fmax(worst, fabs(ref[i] - w[i]));
            }
        }
    }
    CHECK(fails == 0, "%d rotations within ±85° unreachable", fails);
    CHECK(worst < 1e-9, "machine-frame path maps back onto the plan's: worst %.3g mm", worst);

    /* The same on the default A/C trunnion (A about X carrying C about Z, RS274 signs), with the
     * test's own table rotation Rt = Rx(-A)·Rz(-C): every tilt up to 85 deg from the spindle in
     * any direction. */
    machfile_default(&m);
    worst = 0;
    fails = 0;
    for (int it = 0; it < 200; it++) {
        double tx = cnc_rng_range(&rng, -60, 60) * DEG, ty = cnc_rng_range(&rng, -60, 60) * DEG;
        machine_rotation(tx, ty, R);
        if (machfile_solve_index(&m, R, ab, &phi) < 0) {
            fails++;
            continue;
        }
        double Rx[9], Rz[9], Rt[9];
        rot_axis(0, -ab[0], Rx);
        rot_axis(2, -ab[1], Rz);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                Rt[3 * i + j] = Rx[3 * i] * Rz[j] + Rx[3 * i + 1] * Rz[3 + j] + Rx[3 * i + 2] * Rz[6 + j];
        const double wz[3] = {0, 0, 0}, c0[3] = {0, 0, -10};
        for (int k = 0; k < 4; k++) {
            double p[3] = {cnc_rng_range(&rng, -30, 30), cnc_rng_range(&rng, -20, 20),
                           cnc_rng_range(&rng, -10, 10)};
            double q[3], w[3];
            for (int i = 0; i < 3; i++)
                q[i] = R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2];
            canon_plan_to_work(&plan, &m, wz, ab[0], ab[1], phi, q, w);
            for (int i = 0; i < 3; i++)
                worst = fmax(worst, fabs(c0[i] + Rt[3 * i] * p[0] + Rt[3 * i + 1] * p[1] +
                                         Rt[3 * i + 2] * p[2] - w[i]));
        }
    }
    CHECK(fails == 0, "A/C: %d rotations within ±60° unreachable", fails);
    CHECK(worst < 1e-9, "A/C: machine-frame path maps back onto the plan's: worst %.3g mm", worst);
    plan_free(&plan);
}

/* The safety rules of the canonical stream (canon.h), checked move by move. */
static void check_safety(const plan_t *plan, const machfile_t *m, const canon_opts_t *o,
                         const canon_prog_t *p, const tool_lib_t *lib)
{
    double z = NAN, x = NAN, y = NAN; /* z NAN: at the machine top */
    int tool = -1, bad_rapid = 0, bad_index = 0, bad_tc = 0, bad_doc = 0, bad_tool = 0;
    double ab[2] = {0, 0};
    int last_op = -1, bad_same = 0, bad_plunge = 0;
    /* per operation: the level its passes have cleared over the whole path (the stock top
     * before the first) */
    double level = NAN;
    for (int i = 0; i < p->n; i++) {
        const canon_move_t *mv = &p->m[i];
        /* no index to the orientation the table is already at */
        if (mv->kind == CANON_INDEX) {
            bad_same += fabs(mv->p[3] - ab[0]) < 1e-9 && fabs(mv->p[4] - ab[1]) < 1e-9;
            ab[0] = mv->p[3], ab[1] = mv->p[4];
        }
        const double zr = canon_rapid_height(plan, m, o->work_zero, mv->p[3], mv->p[4]);
        const double top = zr - m->rapid_clear_mm;
        if (mv->op != last_op && mv->op >= 0) {
            last_op = mv->op;
            /* the rest stock's start (checked against the exact model in test_rest_passes) */
            level = p->ops[mv->op].start > -INFINITY && p->ops[mv->op].start < top
                        ? p->ops[mv->op].start
                        : top;
        }
        if (mv->kind == CANON_TRAVERSE) {
            int moves_xy = i > 0 && (fabs(mv->p[0] - p->m[i - 1].p[0]) > 1e-12 ||
                                     fabs(mv->p[1] - p->m[i - 1].p[1]) > 1e-12);
            /* rapids only through air: across XY both ends above the rapid height; down only
             * to the rapid height */
            if (moves_xy && ((!isnan(z) && z < zr - 1e-9) || (!isnan(mv->p[2]) && mv->p[2] < zr - 1e-9)))
                bad_rapid++;
            /* ... or to the rapid clearance above a level the operation's previous pass cut
             * right there: over one of its straight cuts at that level */
            int into_cleared = 0;
            if (!moves_xy && mv->p[2] >= level + m->rapid_clear_mm - 1e-9)
                for (int j = i - 1; j > 0 && p->m[j].op == mv->op && !into_cleared; j--) {
                    const canon_move_t *a = &p->m[j - 1], *b = &p->m[j];
                    if (b->kind == CANON_FEED && fabs(a->p[2] - level) < 1e-12 &&
                        fabs(b->p[2] - level) < 1e-12) {
                        const double d[2] = {b->p[0] - a->p[0], b->p[1] - a->p[1]};
                        const double L2 = d[0] * d[0] + d[1] * d[1];
                        double u = L2 > 0 ? ((mv->p[0] - a->p[0]) * d[0] +
                                             (mv->p[1] - a->p[1]) * d[1]) / L2 : 0;
                        u = u < 0 ? 0 : u > 1 ? 1 : u;
                        into_cleared = hypot(mv->p[0] - a->p[0] - u * d[0],
                                             mv->p[1] - a->p[1] - u * d[1]) < 1e-6;
                    }
                }
            /* ... or, on the first pass of an operation the rest stock lowered, to the rapid
             * clearance above its start: nothing is left above that within reach
             * (docs/posts.md "Rest-aware passes") */
            const double st = mv->op >= 0 ? p->ops[mv->op].start : NAN;
            if (!moves_xy && st < top - 1e-9 && fabs(level - st) < 1e-12 &&
                mv->p[2] >= st + m->rapid_clear_mm - 1e-9)
                into_cleared = 1;
            if (!isnan(mv->p[2]) && mv->p[2] < zr - 1e-9 && (isnan(z) || mv->p[2] < z) &&
                !into_cleared)
                bad_rapid++;
        }
        if (mv->kind == CANON_FEED && tool >= 0 && p->tools[tool].type == TOOL_MILL &&
            !isnan(z) && z - mv->p[2] > 1e-9 && mv->p[2] < level - 1e-9 &&
            z - mv->p[2] > hypot(mv->p[0] - x, mv->p[1] - y))
            bad_plunge++; /* steeper than 45 degrees below what is cleared */
        if ((mv->kind == CANON_FEED || mv->kind == CANON_ARC) && !isnan(z) &&
            fabs(mv->p[2] - z) < 1e-12 && mv->p[2] < level - 1e-9) {
            /* a horizontal cut below the level: a new pass */
            const canon_opinfo_t *oi = mv->op >= 0 ? &p->ops[mv->op] : NULL;
            const tool_t *tt = &p->tools[tool];
            /* a light cut (docs/posts.md "Light cuts"): deeper, never past 0.9 of the flutes,
             * and max_doc again in the floor slab */
            double lim = oi && oi->light_ap > 0 && mv->p[2] >= oi->light_zl - 1e-9
                             ? oi->light_ap
                             : tt->max_doc;
            /* a skin's passes above light_zs (docs/posts.md "Skins") */
            if (oi && oi->light_ap_s > 0 && mv->p[2] >= oi->light_zs - 1e-9)
                lim = fmax(lim, oi->light_ap_s);
            if (level - mv->p[2] > lim + 1e-9 ||
                (oi && oi->light_ap > 0.9 * tt->flute_len + 1e-9) ||
                (oi && oi->light_ap_s > 0.9 * tt->flute_len + 1e-9))
                bad_doc++;
            level = mv->p[2];
        }
        if (mv->kind == CANON_INDEX && !isnan(z) && z < p->index_z - 1e-9)
            bad_index++;
        if (mv->kind == CANON_TOOL_CHANGE) {
            if (!isnan(z))
                bad_tc++;
            tool = mv->tool;
            int found = 0;
            for (int k = 0; k < lib->n; k++)
                found |= lib->t[k].number == p->tools[tool].number &&
                         lib->t[k].diameter == p->tools[tool].diameter;
            bad_tool += !found;
        }
        if (mv->kind == CANON_DRILL)
            z = mv->r;
        else if (mv->kind == CANON_TRAVERSE || mv->kind == CANON_FEED || mv->kind == CANON_ARC ||
                 mv->kind == CANON_HOME_Z)
            z = mv->p[2], x = mv->p[0], y = mv->p[1];
    }
    /* the only straight plunges below a cleared level are the ones over open space */
    CHECK(bad_plunge <= p->n_plunges_open, "%d straight plunges of an end mill (%d over open "
          "space)", bad_plunge, p->n_plunges_open);
    CHECK(bad_rapid == 0, "%d rapids below the rapid height", bad_rapid);
    CHECK(bad_index == 0, "%d index moves below the index clearance", bad_index);
    CHECK(bad_tc == 0, "%d tool changes not at the machine top", bad_tc);
    CHECK(bad_doc == 0, "%d passes deeper than the max depth of cut", bad_doc);
    CHECK(bad_tool == 0, "%d tools not in the library", bad_tool);
    CHECK(bad_same == 0, "%d index moves to the orientation the table is at", bad_same);
}

/* The test plan tests/data/post/asym.json, the default tool library and machine. */
static void asym_load(plan_t *plan, tool_lib_t *lib, machfile_t *m)
{
    CHECK(plan_read("tests/data/post/asym.json", plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", lib) == 0, "%s", cnc_last_error());
    machfile_default(m);
}

/* Only the plan's first n operations (the tests then set them). */
static void asym_keep(plan_t *plan, int n)
{
    for (int i = n; i < plan->n_ops; i++)
        free(plan->ops[i].path), plan->ops[i].path = NULL;
    plan->n_ops = n;
}

static void test_canon(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    canon_opts_t o;
    canon_prog_t p;
    asym_load(&plan, &lib, &m);
    canon_opts_default(&o);
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    /* Counted by hand from the plan (tests/data/post/asym.json): orientations in order 0, X90,
     * 0, Y-90, (30,20), X90: 5 index moves, 5 tool changes (T5 T25 T7 T5 T25 T25); grouped:
     * 3 index moves (each orientation once; the first is A0 B0), tool changes T5 T7 | T25 |
     * T25 | T5 = 4. */
    CHECK(p.n_ops == 6, "ops %d", p.n_ops);
    CHECK(p.index_plan == 5 && p.tc_plan == 5, "plan order: %d index, %d tc", p.index_plan,
          p.tc_plan);
    CHECK(p.index_out == 3 && p.tc_out == 4, "grouped: %d index, %d tc", p.index_out, p.tc_out);
    int n_index = 0, n_tc = 0, n_g83 = 0, n_g81 = 0, op_seen[6] = {0}, feeds_op0 = 0;
    for (int i = 0; i < p.n; i++) {
        n_index += p.m[i].kind == CANON_INDEX && p.m[i].op >= 0;
        n_tc += p.m[i].kind == CANON_TOOL_CHANGE;
        if (p.m[i].kind == CANON_DRILL) {
            n_g83 += p.m[i].q > 0;
            n_g81 += p.m[i].q == 0;
        }
        if (p.m[i].kind == CANON_COMMENT && p.m[i].op >= 0)
            op_seen[p.m[i].op]++;
        feeds_op0 += p.m[i].kind == CANON_FEED && p.m[i].op == 0;
    }
    CHECK(n_index == 3, "index moves in the stream %d", n_index);
    CHECK(n_tc == 4, "tool changes in the stream %d", n_tc);
    for (int i = 0; i < 6; i++)
        CHECK(op_seen[i] == 1, "op %d emitted %d times", i, op_seen[i]);
    /* op 1: 15 mm deep (stock top 20 above the part centre after the X turn, depth 5) with a
     * 4 mm drill: > 3 diameters, so G83; op 5 is 5 mm deep: G81; op 4 (30°, 20°) is deep. */
    CHECK(n_g83 == 2 && n_g81 == 1, "G83 %d, G81 %d", n_g83, n_g81);
    /* op 0: 5 mm deep, max depth of cut 1.5 → 4 passes of 1.25 mm; its 5 points merge to 4
     * (one is on a straight segment): legs of 20, 15, 15 mm, starting inside the stock. A 3°
     * ramp for 1.25 mm is 1.25 / tan 3° = 23.85 mm: it starts 3.85 mm into the second leg and
     * comes down over the corner to the start, then the path. Each pass: the feed down to the
     * level (the stock top, then the level the previous pass left), 2 ramp moves, 3 segments =
     * 6 feeds; 4 × 6 = 24. */
    CHECK(feeds_op0 == 24, "op 0 feeds %d", feeds_op0);
    int ramp0 = 0;
    for (int i = 1; i < p.n; i++)
        ramp0 += p.m[i].op == 0 && p.m[i].kind == CANON_FEED && p.m[i].p[2] < p.m[i - 1].p[2] &&
                 hypot(p.m[i].p[0] - p.m[i - 1].p[0], p.m[i].p[1] - p.m[i - 1].p[1]) > 1e-9;
    CHECK(ramp0 == 8 && p.n_plunges_open == 0, "op 0 ramp moves %d, open plunges %d", ramp0,
          p.n_plunges_open);
    check_safety(&plan, &m, &o, &p, &lib);

    /* the plan's order kept */
    canon_prog_t k;
    o.keep_order = 1;
    CHECK(canon_build(&plan, &lib, &m, &o, &k) == 0, "%s", cnc_last_error());
    CHECK(k.index_out == 5 && k.tc_out == 5, "keep order: %d %d", k.index_out, k.tc_out);
    check_safety(&plan, &m, &o, &k, &lib);
    canon_free(&k);
    o.keep_order = 0;

    /* a 3-axis controller refuses tilted operations, or makes set-up stops */
    o.rotary = 0;
    int rc = canon_build(&plan, &lib, &m, &o, &k);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 1") &&
              strstr(cnc_last_error(), "no rotary axes"),
          "3-axis: %s", cnc_last_error());
    o.manual_setup = 1;
    CHECK(canon_build(&plan, &lib, &m, &o, &k) == 0, "%s", cnc_last_error());
    CHECK(k.n_setup_stops == 3, "set-up stops %d", k.n_setup_stops);
    canon_free(&k);
    o.rotary = 1, o.manual_setup = 0;
    /* unreachable rotation */
    machfile_t lim = m;
    lim.lim[MF_A][0] = -30, lim.lim[MF_A][1] = 30;
    rc = canon_build(&plan, &lib, &lim, &o, &k);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 1 (theta_x=90.000 deg"),
          "unreachable: %s", cnc_last_error());
    /* unknown tool */
    plan.ops[2].radius = 4.4 * plan.norm.scale;
    rc = canon_build(&plan, &lib, &m, &o, &k);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 2") &&
              strstr(cnc_last_error(), "radius 4.4 mm"),
          "unknown tool: %s", cnc_last_error());

    /* dialects into a memory buffer */
    post_dialect_t d;
    post_info_t info = {"asym.json", m.name, "default.tools", 0};
    static const char *names[] = {"linuxcnc", "fanuc", "haas", "mach3"};
    for (int i = 0; i < 4; i++) {
        CHECK(post_dialect_find(names[i], "posts", &d) == 0, "%s", cnc_last_error());
        post_buf_t b = {0};
        post_writer_t w = {post_buf_write, &b};
        CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
        /* fanuc.post's strategy is tilted-plane (G68.2 .. G53.1 .. G69); the others are DWO */
        const int twp = !strcmp(names[i], "fanuc");
        CHECK(b.data && !strstr(b.data, "G68.2") == !twp && !strstr(b.data, "G69") == !twp,
              "%s: TWP %d", names[i], twp);
        /* the default machine is the A/C trunnion: theta_x = 90 is A-90 C0 */
        CHECK(b.data && strstr(b.data, "G0 A-90.000 C0.000"), "%s: index line", names[i]);
        int longest = 0, len = 0;
        for (size_t c = 0; b.data && c < b.n; c++) {
            len = b.data[c] == '\n' ? 0 : len + 1;
            longest = len > longest ? len : longest;
        }
        CHECK(longest <= d.max_line, "%s: line of %d characters", names[i], longest);
        if (!strcmp(names[i], "fanuc"))
            CHECK(b.data && !strncmp(b.data, "%\nO1000\n", 8), "fanuc starts with %% and O1000");
        if (!strcmp(names[i], "linuxcnc"))
            CHECK(b.data && !strncmp(b.data, "%\n(", 3), "linuxcnc starts with %%");
        post_buf_free(&b);
    }
    CHECK(post_dialect_find("nosuch", "posts", &d) == CNC_EINVAL &&
              strstr(cnc_last_error(), "unknown post 'nosuch'"),
          "unknown post: %s", cnc_last_error());
    CHECK(post_dialect_parse("name x\n\nfoo bar\n", "x.post", &d) == CNC_EFORMAT &&
              strstr(cnc_last_error(), "x.post:3: unknown key 'foo'"),
          "post syntax: %s", cnc_last_error());
    CHECK(post_dialect_parse("name x\nrotary 2\n", "x.post", &d) == CNC_EFORMAT &&
              strstr(cnc_last_error(), "x.post:2: rotary: '2' is not 0 or 1"),
          "post value: %s", cnc_last_error());
    canon_free(&p);
    tools_free(&lib);
    plan_free(&plan);
}

/* The test's own rotations (rot_axis above) and C = A·B. */
static void mul3(const double A[9], const double B[9], double C[9])
{
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    memcpy(C, T, sizeof T);
}
/* What a Fanuc-style controller does with G68.2 I J K: intrinsic Rz(I)·Ra(J)·Rz(K), a = X for
 * ZXZ, Y for ZYZ. */
static void euler_compose(int zxz, const double a[3], double E[9])
{
    double A[9], B[9], C[9];
    rot_axis(2, a[0], A);
    rot_axis(zxz ? 0 : 1, a[1], B);
    rot_axis(2, a[2], C);
    mul3(A, B, E);
    mul3(E, C, E);
}

/* The grouping keeps the planning phases in order within a set-up (the holes and the finishing
 * passes were judged on the stock the earlier phases leave): op 0 (orientation 0, T5, which the
 * grouping otherwise emits first) made a finishing pass and op 5 (X90) a hole must come after
 * every main-phase operation of their set-up, and the finishing pass after the hole. */
static void test_phase_order(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    canon_opts_t o;
    canon_prog_t p;
    asym_load(&plan, &lib, &m);
    canon_opts_default(&o);
    plan.ops[0].phase = MACHINE_PHASE_FINISH;
    plan.ops[5].phase = MACHINE_PHASE_HOLES;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_ops == 6, "ops %d", p.n_ops);
    int bad = 0, first_main = -1;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            if (p.ops[i].setup == p.ops[j].setup && plan.ops[i].phase < plan.ops[j].phase &&
                p.ops[i].order > p.ops[j].order)
                bad++;
    for (int i = 0; i < 6; i++)
        if (p.ops[i].order == 0)
            first_main = i;
    CHECK(bad == 0, "%d pairs out of phase order", bad);
    CHECK(first_main != 0 && first_main != 5, "op %d emitted first", first_main);
    CHECK(p.ops[0].order > p.ops[5].order || p.ops[0].setup != p.ops[5].setup,
          "the finishing pass (order %d) before the hole (order %d)", p.ops[0].order,
          p.ops[5].order);
    canon_free(&p);
    /* a plan file keeps the phase (the post reads the plan the job wrote) */
    char path[] = "/tmp/cncnet-phase-XXXXXX";
    int fd = mkstemp(path);
    CHECK(fd >= 0, "mkstemp");
    if (fd >= 0)
        close(fd);
    CHECK(plan_write(path, &plan) == 0, "%s", cnc_last_error());
    plan_t back;
    CHECK(plan_read(path, &back) == 0, "%s", cnc_last_error());
    CHECK(back.n_ops == 6 && back.ops[0].phase == MACHINE_PHASE_FINISH &&
              back.ops[5].phase == MACHINE_PHASE_HOLES && back.ops[1].phase == 0,
          "phases after a round trip: %d %d %d", back.ops[0].phase, back.ops[5].phase,
          back.ops[1].phase);
    plan_free(&back);
    remove(path);
    plan_free(&plan);
    tools_free(&lib);
}

/* Rest-aware passes (docs/posts.md "Rest-aware passes") on a plan of four 6 mm operations in
 * the 60 x 40 x 20 stock of asym.json, top down, in plan order:
 *   A clears the left half (x < 0) to 8 mm below the top, on rows 3.8 mm apart;
 *   B, a square inside A's floor, goes to 12 mm: its passes must start at A's floor (to within
 *     the rest grid), not at the top; the exact model says nothing is left above that start;
 *   C, a line inside A, only to 6 mm: nothing left for it, so it is skipped;
 *   D, a line across the whole stock at y = 0 to 10 mm: above A's floor its passes cut only the
 *     right half, so it feeds less than without the rest stock. */
static void set_op(machine_op_t *o, double s, const double *xy_mm, int n, double cz_mm)
{
    free(o->path);
    memset(o, 0, sizeof *o);
    o->type = MACHINE_OP_MILL;
    machine_rotation(0, 0, o->R);
    o->radius = 3 * s;
    o->tool = 5;
    o->depth = cz_mm * s;
    o->n_path = n;
    o->path = calloc((size_t)n, 2 * sizeof *o->path);
    for (int i = 0; i < 2 * n; i++)
        o->path[i] = xy_mm[i] * s;
}

static double op_feed_mm(const canon_prog_t *p, int op)
{
    double L = 0;
    for (int i = 1; i < p->n; i++)
        if (p->m[i].op == op && p->m[i].kind == CANON_FEED)
            L += sqrt(pow(p->m[i].p[0] - p->m[i - 1].p[0], 2) +
                      pow(p->m[i].p[1] - p->m[i - 1].p[1], 2) +
                      pow(p->m[i].p[2] - p->m[i - 1].p[2], 2));
    return L;
}

/* A zig-zag of `rows` lanes from y0 to y1, the first from xs to xe, the next back: 2 rows
 * points into a (x, y pairs, mm). Returns the number of points. */
static int zigzag(double *a, int rows, double y0, double y1, double xs, double xe)
{
    int n = 0;
    for (int r = 0; r < rows; r++) {
        const double y = y0 + r * (y1 - y0) / (rows - 1);
        a[2 * n] = r & 1 ? xe : xs, a[2 * n + 1] = y, n++;
        a[2 * n] = r & 1 ? xs : xe, a[2 * n + 1] = y, n++;
    }
    return n;
}

static void test_rest_passes(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale, half[3] = {30 * s, 20 * s, 10 * s};
    /* the part centre is 10 mm below the stock's top: c_z = 10 - depth below the top */
    double a[2 * 20];
    /* rows y = -17 .. 17 (the stock's +-20 less the radius) */
    const int na = zigzag(a, 10, -17, 17, -30, -3);
    const double b[10] = {-20, -8, -12, -8, -12, 8, -20, 8, -20, -8};
    const double c[4] = {-22, 0, -10, 0};
    const double d[4] = {-28, 0, 28, 0};
    asym_keep(&plan, 4);
    set_op(&plan.ops[0], s, a, na, 10 - 8);
    set_op(&plan.ops[1], s, b, 5, 10 - 12);
    set_op(&plan.ops[2], s, c, 2, 10 - 6);
    set_op(&plan.ops[3], s, d, 2, 10 - 10);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p, q;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    o.rest = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    CHECK(p.ops[0].start == 0 && q.ops[1].start == 0, "A starts at the top: %g", p.ops[0].start);
    CHECK(p.ops[1].start >= -8 && p.ops[1].start < -8 + 2.5, "B starts at Z%.3f (A's floor Z-8)",
          p.ops[1].start);
    CHECK(p.ops[2].skipped && !q.ops[2].skipped && p.n_rest_skipped == 1, "C skipped %d (%d)",
          p.ops[2].skipped, p.n_rest_skipped);
    int c_moves = 0;
    for (int i = 0; i < p.n; i++)
        c_moves += p.m[i].op == 2 && p.m[i].kind != CANON_COMMENT;
    CHECK(c_moves == 0, "C has %d moves", c_moves);
    /* the exact model (eq. 9, A alone): no material above B's start within its cutter's
     * reach; the work frame is the part frame less the part centre (0, 0, -10) at A0 C0 */
    int above = 0;
    for (int k = 0; k < 4; k++)
        for (int i = 0; i <= 16; i++)
            for (int j = 0; j < 12; j++) {
                const double u = i / 16.0, ang = j * M_PI / 6, rr = 2.99;
                const double x = b[2 * k] + u * (b[2 * k + 2] - b[2 * k]) + rr * cos(ang);
                const double y = b[2 * k + 1] + u * (b[2 * k + 3] - b[2 * k + 1]) + rr * sin(ang);
                for (double z = p.ops[1].start + 0.01; z <= 0; z += 0.1) {
                    const double pp[3] = {x * s, y * s, (z + 10) * s};
                    above += machine_eval_point(half, plan.ops, 1, pp) < 0;
                }
            }
    CHECK(above == 0, "%d points of material above B's start", above);
    /* B: fewer passes; D: less feed; the same final depths */
    const double fb = op_feed_mm(&p, 1), fbq = op_feed_mm(&q, 1);
    const double fd = op_feed_mm(&p, 3), fdq = op_feed_mm(&q, 3);
    CHECK(fb < 0.5 * fbq, "B feeds %.1f mm, %.1f without the rest stock", fb, fbq);
    CHECK(fd < 0.9 * fdq, "D feeds %.1f mm, %.1f without the rest stock", fd, fdq);
    double zmin_p = 0, zmin_q = 0;
    for (int i = 0; i < p.n; i++)
        if (p.m[i].op == 3 && p.m[i].kind == CANON_FEED)
            zmin_p = fmin(zmin_p, p.m[i].p[2]);
    for (int i = 0; i < q.n; i++)
        if (q.m[i].op == 3 && q.m[i].kind == CANON_FEED)
            zmin_q = fmin(zmin_q, q.m[i].p[2]);
    CHECK(fabs(zmin_p - zmin_q) < 1e-9 && fabs(zmin_p + 10) < 1e-9, "D's floor %.3f / %.3f",
          zmin_p, zmin_q);
    CHECK(p.cycle_s < q.cycle_s, "cycle %.1f s, %.1f s without", p.cycle_s, q.cycle_s);
    printf("rest passes: B %.0f -> %.0f mm fed, D %.0f -> %.0f mm, cycle %.1f -> %.1f s, %d lifts\n",
           fbq, fb, fdq, fd, q.cycle_s, p.cycle_s, p.n_rest_runs);
    canon_free(&p);
    canon_free(&q);
    plan_free(&plan);
    tools_free(&lib);
}

/* Links at depth (docs/posts.md "Links at depth") on two 6 mm operations in asym.json's stock:
 *   A, a pocket x -8..8, y -10..10 (rows 4 mm apart), 8 mm deep;
 *   B, a line y = 0 across the stock, x -28..28, 6 mm deep: every pass has material at both
 *     ends and A's pocket between, which it feeds through at the machine's link feed.
 * The exact model (eq. 9, A alone) checks that nothing lies within the cutter over any link;
 * with link_feed 0 the same gap is fed at the cutting feed, and the program is slower. */
static void test_rest_links(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale, half[3] = {30 * s, 20 * s, 10 * s};
    double a[2 * 12];
    const int na = zigzag(a, 6, -10, 10, -8, 8);
    const double b[4] = {-28, 0, 28, 0};
    asym_keep(&plan, 2);
    set_op(&plan.ops[0], s, a, na, 10 - 8);
    set_op(&plan.ops[1], s, b, 2, 10 - 6);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p, q;
    CHECK(m.link_feed == 5000, "the default link feed %g", m.link_feed);
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    int links = 0, near = 0;
    double link_mm = 0;
    for (int i = 1; i < p.n; i++) {
        const canon_move_t *a0 = &p.m[i - 1], *mv = &p.m[i];
        if (mv->kind != CANON_FEED || !(mv->f >= m.link_feed))
            continue;
        links++;
        CHECK(mv->op == 1 && fabs(mv->p[2] - a0->p[2]) < 1e-9, "link %d: op %d, Z%.3f to Z%.3f",
              i, mv->op, a0->p[2], mv->p[2]);
        const double L = hypot(mv->p[0] - a0->p[0], mv->p[1] - a0->p[1]);
        link_mm += L;
        for (int k = 0; k <= 32; k++)
            for (int j = 0; j < 16; j++) {
                const double u = k / 32.0, ang = j * M_PI / 8, rr = 2.99;
                const double x = a0->p[0] + u * (mv->p[0] - a0->p[0]) + rr * cos(ang);
                const double y = a0->p[1] + u * (mv->p[1] - a0->p[1]) + rr * sin(ang);
                for (double z = mv->p[2] + 0.01; z <= 0; z += 0.1) {
                    const double pp[3] = {x * s, y * s, (z + 10) * s};
                    near += machine_eval_point(half, plan.ops, 1, pp) < 0;
                }
            }
    }
    CHECK(links >= 3 && link_mm > 3 * 8, "%d links, %.1f mm (B's passes through A's pocket)",
          links, link_mm);
    CHECK(near == 0, "%d points of material within the cutter over a link", near);
    m.link_feed = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    int fast = 0;
    for (int i = 0; i < q.n; i++)
        fast += q.m[i].kind == CANON_FEED && q.m[i].f > 2000;
    CHECK(fast == 0 && q.cycle_s > p.cycle_s, "link_feed 0: %d fast feeds, cycle %.1f s (%.1f)",
          fast, q.cycle_s, p.cycle_s);
    /* the set-up sheet says so (and not with link_feed 0) */
    post_buf_t sb = {0}, sb0 = {0};
    post_writer_t w = {post_buf_write, &sb}, w0 = {post_buf_write, &sb0};
    m.link_feed = 5000;
    CHECK(post_setup_sheet(&p, &plan, &m, NULL, &w) == 0 && sb.data &&
              strstr(sb.data, "| links at depth | 4 feed moves at F5000 mm/min"),
          "set-up sheet: %s", cnc_last_error());
    m.link_feed = 0;
    CHECK(post_setup_sheet(&q, &plan, &m, NULL, &w0) == 0 && sb0.data &&
              !strstr(sb0.data, "links at depth"),
          "set-up sheet with link_feed 0");
    post_buf_free(&sb);
    post_buf_free(&sb0);
    printf("rest links: %d links, %.1f mm; cycle %.1f s, %.1f s without\n", links, link_mm,
           p.cycle_s, q.cycle_s);
    canon_free(&p);
    canon_free(&q);
    plan_free(&plan);
    tools_free(&lib);
}

/* Swept paths (rest.h) and the entry after air (docs/posts.md "Rest-aware passes", "Entry over
 * cleared space") on three 6 mm operations in asym.json's stock, in plan order:
 *   A, a slot along y = 0 from x = -10 to 10, 8 mm deep;
 *   B, the same slot again to 12 mm: nothing is left above A's floor within its cutter, and
 *     its passes start there (the rest grid's bins alone, which leave a band along A's walls,
 *     started them at the stock's top: the wall lies within the cutter's reach and margins);
 *   C, from inside A's slot (x = 0) out to x = 25 at A's depth: its pieces inside the slot are
 *     air down to its final depth, so every pass comes down over them by a rapid and a plunge
 *     in air and feeds into the material from the side (before: a ramp into it at x = 10).
 * The exact model (eq. 9) checks B's start and C's descents. */
static void test_rest_swept(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale, half[3] = {30 * s, 20 * s, 10 * s};
    const double a[4] = {-10, 0, 10, 0}, c[4] = {0, 0, 25, 0};
    asym_keep(&plan, 3);
    set_op(&plan.ops[0], s, a, 2, 10 - 8);
    set_op(&plan.ops[1], s, a, 2, 10 - 12);
    set_op(&plan.ops[2], s, c, 2, 10 - 8);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p, q;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    o.rest = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    CHECK(fabs(p.ops[1].start + 8) < 1e-6, "B starts at Z%.4f (A's floor, Z-8)", p.ops[1].start);
    const double fb = op_feed_mm(&p, 1), fbq = op_feed_mm(&q, 1);
    CHECK(fb < 0.5 * fbq, "B feeds %.1f mm, %.1f without the rest stock", fb, fbq);
    /* nothing above B's start within its cutter (radius 3, tested at 2.999) of its path */
    int above = 0;
    for (int i = 0; i <= 40; i++)
        for (int j = 0; j < 24; j++)
            for (double z = p.ops[1].start + 0.01; z <= 0; z += 0.25) {
                const double x = -10 + 0.5 * i + 2.999 * cos(j * M_PI / 12);
                const double y = 2.999 * sin(j * M_PI / 12);
                const double pp[3] = {x * s, y * s, (z + 10) * s};
                above += machine_eval_point(half, plan.ops, 1, pp) < 0;
            }
    CHECK(above == 0, "%d points of material above B's start", above);
    /* C: no ramp (no descending feed that moves across); each descent inside A's slot, the
     * column under the cutter there free of material (A and B cut before it) from the top
     * down to where the descent ends */
    int ramps = 0, descents = 0, solid = 0;
    double minx = INFINITY, zmin = 0;
    for (int i = 1; i < p.n; i++) {
        const canon_move_t *mv = &p.m[i], *pv = &p.m[i - 1];
        if (mv->op != 2 || isnan(pv->p[2]) || !(mv->p[2] < pv->p[2] - 1e-9))
            continue;
        if (mv->kind == CANON_FEED && hypot(mv->p[0] - pv->p[0], mv->p[1] - pv->p[1]) > 1e-9)
            ramps++;
        if (mv->p[2] >= 0)
            continue;
        descents++;
        minx = fmin(minx, mv->p[0]);
        zmin = fmin(zmin, mv->p[2]);
        for (int j = 0; j < 24; j++)
            for (double rr = 0; rr <= 2.999; rr += 0.75)
                for (double z = mv->p[2] + 0.01; z <= 0; z += 0.25) {
                    const double pp[3] = {(mv->p[0] + rr * cos(j * M_PI / 12)) * s,
                                          (mv->p[1] + rr * sin(j * M_PI / 12)) * s,
                                          (z + 10) * s};
                    solid += machine_eval_point(half, plan.ops, 2, pp) < 0;
                }
    }
    CHECK(ramps == 0, "C ramps %d times (its entries lie in A's slot)", ramps);
    CHECK(descents >= 3 && minx < 10 && fabs(zmin + 8) < 1e-6,
          "C: %d descents into the slot, at x >= %.3f, to Z%.3f", descents, minx, zmin);
    CHECK(solid == 0, "%d points of material under C's descents", solid);
    CHECK(p.cycle_s < q.cycle_s, "cycle %.1f s, %.1f s without", p.cycle_s, q.cycle_s);
    printf("rest swept: B %.0f -> %.0f mm fed, C %d descents in air, cycle %.1f -> %.1f s\n",
           fbq, fb, descents, q.cycle_s, p.cycle_s);
    canon_free(&p);
    canon_free(&q);
    plan_free(&plan);
    tools_free(&lib);
}

/* Skins (docs/posts.md "Skins"): A, T5 (6 mm), a slot along y = 0 from x = -10 to 10, 8 mm
 * deep; B, T3 (4 mm, max_doc 1, flutes 12), along y = 1.02 to 12 mm: above A's floor its disc
 * leaves A's sweep by a ring 0.02 mm wide (1.02 - (3 - 2)), so those passes may be deep
 * (max_doc x D / the ring's engagement, at most 2 D), and below it max_doc again; no pass
 * deeper than that (check_safety), and fewer passes than --no-light's. */
static void test_rest_skin(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    const double a[4] = {-10, 0, 10, 0}, b[4] = {-10, 1.02, 10, 1.02};
    asym_keep(&plan, 2);
    set_op(&plan.ops[0], s, a, 2, 10 - 8);
    set_op(&plan.ops[1], s, b, 2, 10 - 12);
    plan.ops[1].tool = 3, plan.ops[1].radius = 2 * s;
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p, q;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    o.light = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    const canon_opinfo_t *oi = &p.ops[1];
    CHECK(oi->light_ap_s > 1 + 1e-9 && oi->light_ap_s <= 8 + 1e-9 && fabs(oi->light_zs + 8) < 1e-6,
          "B's skin: passes of %.3f mm above Z%.3f (more than max_doc 1, above A's floor Z-8)",
          oi->light_ap_s, oi->light_zs);
    int passes_p = 0, passes_q = 0;
    double zp = 0, zq = 0;
    for (int i = 1; i < p.n; i++)
        if (p.m[i].op == 1 && p.m[i].kind == CANON_FEED && p.m[i].p[2] < zp - 1e-9)
            zp = p.m[i].p[2], passes_p++;
    for (int i = 1; i < q.n; i++)
        if (q.m[i].op == 1 && q.m[i].kind == CANON_FEED && q.m[i].p[2] < zq - 1e-9)
            zq = q.m[i].p[2], passes_q++;
    CHECK(fabs(zp + 12) < 1e-9 && fabs(zq + 12) < 1e-9, "B's floor Z%.3f / Z%.3f (Z-12)", zp, zq);
    CHECK(p.cycle_s < q.cycle_s, "cycle %.1f s, %.1f s without light cuts", p.cycle_s, q.cycle_s);
    printf("skin: B's passes %.2f mm deep above Z%.1f, cycle %.1f -> %.1f s\n", oi->light_ap_s,
           oi->light_zs, q.cycle_s, p.cycle_s);
    canon_free(&p);
    canon_free(&q);
    plan_free(&plan);
    tools_free(&lib);
}

/* Light cuts (docs/posts.md "Light cuts"): A, T5 (6 mm, max_doc 1.5, flutes 18), clears a
 * 24 x 34 mm field 10 mm deep on rows 3 mm apart ending 0.3 mm short of x = 0; B, the same
 * tool along x = -3, takes the skin and the lane ends' cusps (under a millimetre) off the wall
 * that A left. A meets the full width and keeps its 7 passes of at most 1.5; B meets only a
 * ring of its cutter: fewer, deeper passes (at most 0.9 x the flutes, max_doc again in the
 * floor slab: check_safety), the same floor; --no-light (o.light = 0) gives it max_doc's 7. */
static int op_levels(const canon_prog_t *p, int op)
{
    double lv[256];
    int n = 0;
    for (int i = 0; i < p->n; i++) {
        const canon_move_t *m = &p->m[i];
        if (m->op != op || m->kind != CANON_FEED || i == 0 || p->m[i - 1].op != op ||
            fabs(p->m[i - 1].p[2] - m->p[2]) > 1e-9)
            continue;
        int seen = 0;
        for (int k = 0; k < n; k++)
            seen |= fabs(lv[k] - m->p[2]) < 1e-9;
        if (!seen && n < 256)
            lv[n++] = m->p[2];
    }
    return n;
}

static void test_light_cuts(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    double a[2 * 24];
    const int na = zigzag(a, 12, -17, 16, -27, -3.3); /* rows y = -17 .. 16, 3 mm apart */
    const double b[4] = {-3, -14, -3, 13}; /* ends inside what A cleared */
    asym_keep(&plan, 2);
    set_op(&plan.ops[0], s, a, na, 10 - 10);
    set_op(&plan.ops[1], s, b, 2, 10 - 10);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p, q;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    o.light = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &q, &lib);
    const int la = op_levels(&p, 0), lb = op_levels(&p, 1), lbq = op_levels(&q, 1);
    CHECK(p.ops[0].light_ap == 0 && la == 7, "A: light ap %.3f, %d levels (7)", p.ops[0].light_ap,
          la);
    CHECK(p.ops[1].light_ap > 1.5 && p.ops[1].light_ap <= 0.9 * 18 + 1e-9 && p.n_light == 1,
          "B: light ap %.3f (max_doc 1.5, flutes 18), %d light", p.ops[1].light_ap, p.n_light);
    CHECK(lb < lbq && lbq == 7, "B: %d levels, %d without light cuts", lb, lbq);
    CHECK(q.ops[1].light_ap == 0 && q.n_light == 0, "no light cuts with light = 0");
    double zb = 0;
    for (int i = 0; i < p.n; i++)
        if (p.m[i].op == 1 && p.m[i].kind == CANON_FEED)
            zb = fmin(zb, p.m[i].p[2]);
    CHECK(fabs(zb + 10) < 1e-9, "B's floor Z%.3f (Z-10)", zb);
    CHECK(p.cycle_s < q.cycle_s, "cycle %.1f s, %.1f s without light cuts", p.cycle_s, q.cycle_s);
    /* the set-up sheet tells the machinist the blank must be squared to size */
    for (int k = 0; k < 2; k++) {
        char path[] = "/tmp/cncnet_light_XXXXXX";
        int fd = mkstemp(path);
        CHECK(fd >= 0, "mkstemp");
        if (fd < 0)
            break;
        close(fd);
        CHECK(post_write_setup_sheet(k ? &q : &p, &plan, &m, NULL, path) == 0, "%s",
              cnc_last_error());
        char buf[16384] = "";
        FILE *f = fopen(path, "r");
        size_t nr = f ? fread(buf, 1, sizeof buf - 1, f) : 0;
        buf[nr] = '\0';
        if (f)
            fclose(f);
        unlink(path);
        const int says = strstr(buf, "squared to the stock size") != NULL &&
                         strstr(buf, "--no-light") != NULL;
        CHECK(says == !k, "set-up sheet %s: the blank row %s", k ? "without light cuts" : "with",
              says ? "present" : "absent");
    }
    printf("light cuts: B %d -> %d levels (ap %.2f mm), cycle %.1f -> %.1f s\n", lbq, lb,
           p.ops[1].light_ap, q.cycle_s, p.cycle_s);
    canon_free(&p);
    canon_free(&q);
    plan_free(&plan);
    tools_free(&lib);
}

/* A light cut must count the material on both sides of its path: A, T2 (3 mm), slots along
 * y = 0 10 mm deep; B, T7 (10 mm, max_doc 2.5), follows the same line. Each side's material is
 * only 1.5 mm off the path (a ring 3.5 mm wide), but B meets it on both sides at once: 7 mm of
 * its 10 mm width, a near-full slot, which must stay at max_doc. */
static void test_light_two_sided(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    const double a[4] = {-27, 0, -6, 0};
    asym_keep(&plan, 2);
    set_op(&plan.ops[0], s, a, 2, 0);
    plan.ops[0].tool = 2, plan.ops[0].radius = 1.5 * s;
    set_op(&plan.ops[1], s, a, 2, 0);
    plan.ops[1].tool = 7, plan.ops[1].radius = 5 * s;
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.ops[1].light_ap == 0, "B in A's slot: a light cut of ap %.3f (max_doc 2.5) with "
          "material on both sides", p.ops[1].light_ap);
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

/* An engagement the planner proved (machine_op_t.ae_max, a finishing contour's band) bounds the
 * rest stock's: B (T3, 4 mm) along A's slot (T1, 2 mm), 26 mm long, which the rest stock sees
 * as 3 of its 4 mm and keeps at max_doc, is cut light (piece by piece) when its plan says it
 * meets at most 0.5 mm, away from its ends (where the cutter meets what lies ahead head-on); the field
 * holds only where the program keeps the plan's order before it (B run before A: not light);
 * it round-trips through the plan file (asym.json's own operations), and an engagement wider than the tool is refused. */
static void test_light_proved(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    const double a[4] = {-27, 0, -1, 0};
    asym_keep(&plan, 2);
    set_op(&plan.ops[0], s, a, 2, 0);
    plan.ops[0].tool = 1, plan.ops[0].radius = 1.0 * s;
    set_op(&plan.ops[1], s, a, 2, 0);
    plan.ops[1].tool = 3, plan.ops[1].radius = 2 * s;
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    o.light_pieces = 1; /* piece by piece always: the ends are not light */
    canon_prog_t p, q;
    CHECK(canon_build(&plan, &lib, &m, &o, &q) == 0, "%s", cnc_last_error());
    plan.ops[1].ae_max = 0.5 * s;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    const int lq = op_levels(&q, 1), lp = op_levels(&p, 1);
    CHECK(p.n_light == 1 && q.n_light == 0,
          "B with ae_max 0.5 mm: light cuts %d (%d without), cycle %.1f s (%.1f without; %d and "
          "%d levels)", p.n_light, q.n_light, p.cycle_s, q.cycle_s, lp, lq);
    printf("light cut with a proved engagement of 0.5 mm: B light in its middle (%d light cuts, "
           "%d without)\n", p.n_light, q.n_light);
    /* within 4 bands of its start and 3 of its end (head-on: the cutter may meet the band
     * ahead across its width) a pass deeper than max_doc is fed at feed x max_doc / ap, and
     * at the tool's feed between (canon.c corner_feed) */
    {
        const tool_t *t3 = NULL;
        for (int i = 0; i < p.n_tools; i++) /* the program's: its feeds are the ones cut */
            if (p.tools[i].number == 3)
                t3 = &p.tools[i];
        double fmin_ = INFINITY, fmax_ = 0, ratio = INFINITY;
        for (int i = 1; i < p.n && t3; i++) {
            const canon_move_t *mv = &p.m[i], *pv = &p.m[i - 1];
            if (mv->op != 1 || mv->kind != CANON_FEED || fabs(mv->p[2] - pv->p[2]) > 1e-9 ||
                hypot(mv->p[0] - pv->p[0], mv->p[1] - pv->p[1]) < 1e-6)
                continue; /* level moves only: the cuts along the path */
            fmin_ = fmin(fmin_, mv->f), fmax_ = fmax(fmax_, mv->f);
            ratio = fmin(ratio, mv->f / t3->feed);
        }
        const double want = t3 ? t3->max_doc / p.ops[1].light_ap : 0;
        CHECK(t3 && fmax_ == t3->feed && fmin_ < t3->feed && ratio >= want * (1 - 1e-6),
              "B's feeds %.1f .. %.1f mm/min (the tool's %.0f; head-on at least x %.3f = "
              "max_doc / ap %.2f)", fmin_, fmax_, t3 ? t3->feed : 0, want, p.ops[1].light_ap);
    }
    canon_free(&q);
    canon_free(&p);
    /* the proof holds only in the plan's order: with A a finishing pass (phase 2) and B a main
     * one, the program runs B first, into the full stock, where its 1 mm proof is void (it
     * was made after A): B must stay at max_doc */
    plan.ops[0].phase = MACHINE_PHASE_FINISH;
    o.keep_order = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    int b_first = 0;
    for (int i = 0; i < p.n; i++)
        if (p.m[i].op == 0 || p.m[i].op == 1) {
            b_first = p.m[i].op == 1;
            break;
        }
    CHECK(b_first && p.ops[1].light_ap == 0,
          "B run %s A: light ap %.3f with a proof made after A", b_first ? "before" : "after",
          p.ops[1].light_ap);
    canon_free(&p);
    plan_free(&plan);
    /* the plan file keeps it; one wider than the tool is refused with its field named */
    CHECK(plan_read("tests/data/post/asym.json", &plan) == 0, "%s", cnc_last_error());
    char path[] = "/tmp/cncnet_ae_XXXXXX";
    int fd = mkstemp(path);
    CHECK(fd >= 0, "mkstemp");
    if (fd >= 0 && plan.n_ops >= 2) {
        close(fd);
        const double ae = 0.5 * plan.ops[1].radius;
        plan.ops[1].ae_max = ae;
        CHECK(plan_write(path, &plan) == 0, "%s", cnc_last_error());
        plan_t back;
        CHECK(plan_read(path, &back) == 0, "%s", cnc_last_error());
        CHECK(back.n_ops == plan.n_ops && fabs(back.ops[1].ae_max - ae) < 1e-12 &&
                  back.ops[0].ae_max == 0,
              "ae_max read back %g (wrote %g), op 0 %g", back.n_ops > 1 ? back.ops[1].ae_max : -1,
              ae, back.n_ops > 1 ? back.ops[0].ae_max : -1);
        plan_free(&back);
        plan.ops[1].ae_max = 2.2 * plan.ops[1].radius;
        CHECK(plan_write(path, &plan) == 0, "%s", cnc_last_error());
        CHECK(plan_read(path, &back) < 0 && strstr(cnc_last_error(), "ae_max"),
              "an ae_max wider than the tool: %s", cnc_last_error());
        unlink(path);
    }
    plan_free(&plan);
    tools_free(&lib);
}

/* A set-up 2 whose first operation the rest stock skips: the set-up change restarts the
 * spindle only for the tool that comes next, so it must be the next one emitted. A (set-up 1,
 * T5) cuts the left half through; B (set-up 2, from below, T3) lies inside it: skipped; C
 * (set-up 2, T5, the tool still in the spindle: no tool change) must cut with the spindle and
 * coolant on. */
static void test_rest_skip_setup(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    double a[2 * 20];
    const int na = zigzag(a, 10, -17, 17, -30, -3);
    const double b[4] = {-20, 0, -12, 0}, c[4] = {10, 0, 20, 0};
    asym_keep(&plan, 3);
    set_op(&plan.ops[0], s, a, na, -10.5);
    set_op(&plan.ops[1], s, b, 2, 8);
    set_op(&plan.ops[2], s, c, 2, 8);
    for (int i = 1; i <= 2; i++) { /* from below: set-up 2 */
        plan.ops[i].theta[0] = M_PI;
        machine_op_update_rotation(&plan.ops[i]);
    }
    plan.ops[1].radius = 2 * s, plan.ops[1].tool = 3;
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_setups == 2 && p.ops[1].skipped && !p.ops[2].skipped, "set-ups %d, skipped %d %d",
          p.n_setups, p.ops[1].skipped, p.ops[2].skipped);
    int spindle = 0, coolant = 0, off = 0, cuts = 0;
    for (int i = 0; i < p.n; i++) {
        const canon_move_t *mv = &p.m[i];
        if (mv->kind == CANON_SPINDLE)
            spindle = mv->s > 0;
        if (mv->kind == CANON_COOLANT)
            coolant = mv->on;
        if (mv->kind == CANON_FEED || mv->kind == CANON_ARC || mv->kind == CANON_DRILL) {
            cuts += mv->op == 2;
            off += !spindle || !coolant;
        }
    }
    CHECK(cuts > 0 && off == 0, "%d feed moves with the spindle or coolant off (%d of C)", off,
          cuts);
    /* the header's counts are the program's: the skipped operation's tool is never loaded */
    int tcs = 0;
    for (int i = 0; i < p.n; i++)
        tcs += p.m[i].kind == CANON_TOOL_CHANGE;
    CHECK(p.tc_out == tcs, "tool changes: header %d, program %d", p.tc_out, tcs);
    check_safety(&plan, &m, &o, &p, &lib);
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

/* The index clearance holds the vise (asym: Z129.3), above a machine whose Z travel ends at
 * Z100 over the work zero: the post indexes at the machine top (G53 Z0) instead of sending Z
 * past the travel, and every index still happens retracted. */
static void test_index_above_travel(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    m.lim[MF_Z][1] = 100;
    canon_opts_t o;
    canon_opts_default(&o);
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.index_z > 100, "index clearance Z%.3f (the test wants it above the travel)",
          p.index_z);
    int over = 0, indexes = 0, low = 0;
    double z = NAN;
    for (int i = 0; i < p.n; i++) {
        const canon_move_t *mv = &p.m[i];
        if (mv->kind == CANON_TRAVERSE || mv->kind == CANON_FEED || mv->kind == CANON_ARC ||
            mv->kind == CANON_HOME_Z)
            z = mv->p[2];
        if (mv->kind == CANON_DRILL)
            z = mv->r;
        over += !isnan(z) && z > 100 + 1e-9;
        if (mv->kind == CANON_INDEX) {
            indexes++;
            low += !isnan(z);
        }
    }
    CHECK(indexes > 0 && over == 0 && low == 0, "%d moves past Z100, %d of %d indexes not at the "
          "machine top", over, low, indexes);
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

static void test_euler(void)
{
    double E[9], a[3];
    /* closed forms: Rx(-90) (the plane of theta_x = +90) is ZXZ (0, -90, 0); Ry(90) is
     * Rz(90)·Rx(90)·Rz(-90) (a turn about X conjugated by 90° about Z turns about Y), ZYZ (0, 90, 0) */
    rot_axis(0, -90, E);
    CHECK(post_euler_angles(E, "ZXZ", a) == 0, "ZXZ");
    CHECK(fabs(a[0]) < 1e-9 && fabs(a[1] + 90) < 1e-9 && fabs(a[2]) < 1e-9, "Rx(-90): %g %g %g",
          a[0], a[1], a[2]);
    rot_axis(1, 90, E);
    CHECK(post_euler_angles(E, "ZXZ", a) == 0 && fabs(a[0] - 90) < 1e-9 &&
              fabs(a[1] - 90) < 1e-9 && fabs(a[2] + 90) < 1e-9,
          "Ry(90) ZXZ: %g %g %g", a[0], a[1], a[2]);
    CHECK(post_euler_angles(E, "ZYZ", a) == 0 && fabs(a[0]) < 1e-9 && fabs(a[1] - 90) < 1e-9 &&
              fabs(a[2]) < 1e-9,
          "Ry(90) ZYZ: %g %g %g", a[0], a[1], a[2]);
    rot_axis(2, 30, E); /* J = 0: all of it in I */
    CHECK(post_euler_angles(E, "ZXZ", a) == 0 && fabs(a[0] - 30) < 1e-9 && fabs(a[1]) < 1e-9 &&
              a[2] == 0,
          "Rz(30): %g %g %g", a[0], a[1], a[2]);
    CHECK(post_euler_angles(E, "XYZ", a) == CNC_EINVAL, "unknown convention");
    /* random rotations (and the J = 180 case) compose back */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 11);
    double worst = 0;
    for (int it = 0; it < 2000; it++) {
        double g[3] = {cnc_rng_range(&rng, -180, 180), cnc_rng_range(&rng, 0, 180),
                       cnc_rng_range(&rng, -180, 180)};
        if (it == 0)
            g[1] = 180;
        const int zxz = it & 1;
        double F[9];
        euler_compose(zxz, g, E);
        CHECK(post_euler_angles(E, zxz ? "ZXZ" : "ZYZ", a) == 0, "angles");
        euler_compose(zxz, a, F);
        for (int i = 0; i < 9; i++)
            worst = fmax(worst, fabs(E[i] - F[i]));
    }
    CHECK(worst < 1e-9, "Euler angles compose back: worst %.3g", worst);
}

/* Parse the XYZ positions a program commands, as the controller would see them in the work frame
 * (G54 at the table's current A, B): G68.2 X Y Z I J K declares origin + Euler ZXZ plane, G69
 * cancels; a position in the plane is origin + E q at A = B = 0, turned by the table about the
 * pivot (the test's own table_rot). Repeats in place are dropped. Returns the count. */
static int program_positions(const char *text, int order_ab, const double sign[2],
                             const double P[3], double (*out)[4], int max)
{
    int n = 0, plane = 0;
    double E[9], org[3], ab[2] = {0, 0}, v[3] = {0, 0, NAN};
    for (const char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
        char line[256];
        size_t L = strcspn(l, "\n");
        snprintf(line, sizeof line, "%.*s", (int)L, l);
        char *s = line;
        if (*s == 'N')
            s = strchr(s, ' ') ? strchr(s, ' ') + 1 : s + strlen(s);
        if (*s == '(' || *s == '%' || *s == 'O')
            continue;
        double w[6] = {NAN, NAN, NAN, NAN, NAN, NAN}; /* X Y Z I J K words */
        for (char *c = s; *c; c++)
            if (strchr("XYZIJKAB", *c) && (c == s || c[-1] == ' ')) {
                const char *at = strchr("XYZIJKAB", *c);
                double val = atof(c + 1);
                if (at - "XYZIJKAB" < 6)
                    w[at - "XYZIJKAB"] = val;
                else
                    ab[at - "XYZIJKAB" - 6] = val;
            }
        if (strstr(s, "G68.2")) {
            euler_compose(1, w + 3, E);
            memcpy(org, w, sizeof org);
            plane = 1;
            continue;
        }
        if (strstr(s, "G69")) {
            plane = 0;
            continue;
        }
        if (strstr(s, "G28") || strstr(s, "G53")) {
            v[2] = NAN; /* the machine top */
            continue;
        }
        if (!strstr(s, "X") && !strstr(s, "Y") && !strstr(s, "Z"))
            continue;
        for (int a = 0; a < 3; a++)
            if (!isnan(w[a]))
                v[a] = w[a];
        double p[3] = {v[0], v[1], isnan(v[2]) ? 0 : v[2]}, x[3], Rt[9];
        if (plane) { /* the plane at A = B = 0, then the table */
            for (int i = 0; i < 3; i++)
                x[i] = org[i] + E[3 * i] * p[0] + E[3 * i + 1] * p[1] + E[3 * i + 2] * p[2];
            table_rot(order_ab, sign[0], sign[1], ab[0], ab[1], Rt);
            for (int i = 0; i < 3; i++)
                p[i] = P[i] + Rt[3 * i] * (x[0] - P[0]) + Rt[3 * i + 1] * (x[1] - P[1]) +
                       Rt[3 * i + 2] * (x[2] - P[2]);
        }
        double q[4] = {p[0], p[1], isnan(v[2]) ? NAN : p[2], hypot(hypot(v[0], v[1]), p[2])};
        /* positions closer than the printed step (0.001 mm, twice for the rounding of both)
         * are one: a move shorter than that (a closed path's end 0.4 µm from its start, and
         * the next pass's rapid to the start) prints as none in one output and as 0.001 in
         * the other */
        if (n > 0 && fabs(out[n - 1][0] - q[0]) < 2e-3 && fabs(out[n - 1][1] - q[1]) < 2e-3 &&
            (isnan(q[2]) ? isnan(out[n - 1][2]) : fabs(out[n - 1][2] - q[2]) < 2e-3))
            continue;
        if (n < max)
            memcpy(out[n], q, sizeof q);
        n++;
    }
    return n;
}

/* Property: applying the G68.2 transform, as a Fanuc controller would, to the
 * tilted-plane coordinates gives the machine coordinates of the DWO output, for random rotations,
 * orders, signs and pivots: exactly for the stream (canon_work_to_plane + post_euler_angles, the
 * test's own Euler composition and table rotation), and within the printed precision for the
 * programs themselves. */
static void test_tilted_plane(void)
{
    plan_t plan;
    tool_lib_t lib;
    CHECK(plan_read("tests/data/post/asym.json", &plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    post_dialect_t twp, dwo;
    CHECK(post_dialect_find("fanuc", "posts", &twp) == 0, "%s", cnc_last_error());
    CHECK(!strcmp(twp.rotation, "tilted-plane") && !strcmp(twp.euler, "ZXZ"), "fanuc strategy");
    dwo = twp;
    CHECK(post_dialect_set_rotation(&dwo, "dwo") == 0, "%s", cnc_last_error());
    post_dialect_t lc;
    CHECK(post_dialect_find("linuxcnc", "posts", &lc) == 0, "%s", cnc_last_error());
    CHECK(post_dialect_set_rotation(&lc, "tilted-plane") == CNC_EINVAL &&
              strstr(cnc_last_error(), "post linuxcnc has no tilted-plane output"),
          "linuxcnc refuses: %s", cnc_last_error());
    CHECK(post_dialect_parse("name x\nrotation tilted-plane\ntilted_plane G68.2 X{X} I{I}\n",
                             "x.post", &lc) == CNC_EFORMAT &&
              strstr(cnc_last_error(), "x.post: tilted_plane: the template must contain"),
          "template check: %s", cnc_last_error());
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 68);
    double worst = 0, worst_txt = 0;
    int bad_count = 0, n_planes = 0;
    static double pa[4096][4], pb[4096][4];
    for (int it = 0; it < 60; it++) {
        machfile_t m;
        machine_ab_variant(&m, it, &rng);
        for (int i = 0; i < plan.n_ops; i++) {
            plan.ops[i].theta[0] = cnc_rng_range(&rng, -85, 85) * DEG;
            plan.ops[i].theta[1] = cnc_rng_range(&rng, -85, 85) * DEG;
            machine_rotation(plan.ops[i].theta[0], plan.ops[i].theta[1], plan.ops[i].R);
        }
        canon_opts_t o;
        canon_opts_default(&o);
        canon_prog_t p;
        if (canon_build(&plan, &lib, &m, &o, &p) < 0) {
            CHECK(0, "%s", cnc_last_error());
            continue;
        }
        const double *P = m.pivot_at_part ? p.part_centre : m.pivot;
        for (int i = 0; i < p.n; i++) {
            const canon_move_t *mv = &p.m[i];
            if ((mv->kind != CANON_TRAVERSE && mv->kind != CANON_FEED) || mv->op < 0 ||
                isnan(mv->p[2]))
                continue;
            const canon_plane_t *pl = &p.planes[mv->op];
            if (!pl->tilted)
                continue;
            n_planes++;
            double q[3], a[3], E[9], x[3], Rt[9];
            canon_work_to_plane(pl, mv->p, q);
            CHECK(post_euler_angles(pl->E, "ZXZ", a) == 0, "angles");
            euler_compose(1, a, E);
            for (int k = 0; k < 3; k++)
                x[k] = pl->origin[k] + E[3 * k] * q[0] + E[3 * k + 1] * q[1] + E[3 * k + 2] * q[2];
            table_rot(m.order_ab, m.sign[0], m.sign[1], mv->p[3], mv->p[4], Rt);
            for (int k = 0; k < 3; k++) {
                double wk = P[k] + Rt[3 * k] * (x[0] - P[0]) + Rt[3 * k + 1] * (x[1] - P[1]) +
                            Rt[3 * k + 2] * (x[2] - P[2]);
                worst = fmax(worst, fabs(wk - mv->p[k]));
            }
        }
        /* the two programs, read back */
        post_info_t info = {"asym.json", m.name, "default.tools", 0};
        post_buf_t ba = {0}, bb = {0};
        post_writer_t wa = {post_buf_write, &ba}, wb = {post_buf_write, &bb};
        CHECK(post_emit(&twp, &p, &plan, &info, &wa) == 0, "%s", cnc_last_error());
        CHECK(post_emit(&dwo, &p, &plan, &info, &wb) == 0, "%s", cnc_last_error());
        int na = program_positions(ba.data, m.order_ab, m.sign, P, pa, 4096);
        int nb = program_positions(bb.data, m.order_ab, m.sign, P, pb, 4096);
        CHECK(na == nb && na <= 4096, "positions: tilted-plane %d, DWO %d", na, nb);
        for (int i = 0; i < na && i < nb && i < 4096; i++) {
            /* printed precision: 0.0005 mm per word on both sides and in the origin, 0.0005° per
             * Euler and table angle times the distance from the pivot */
            const double tol = 4 * 0.0005 * sqrt(3) + 5 * 0.0005 * DEG * (pa[i][3] + 200);
            for (int k = 0; k < 3; k++) {
                if (isnan(pa[i][k]) != isnan(pb[i][k])) {
                    bad_count++;
                    continue;
                }
                if (isnan(pa[i][k]))
                    continue;
                double d = fabs(pa[i][k] - pb[i][k]);
                worst_txt = fmax(worst_txt, d);
                bad_count += d > tol;
            }
        }
        CHECK(strstr(ba.data, "G68.2") && strstr(ba.data, "G53.1") && !strstr(bb.data, "G53.1"),
              "G68.2 and G53.1 only in the tilted-plane program");
        post_buf_free(&ba);
        post_buf_free(&bb);
        canon_free(&p);
    }
    CHECK(n_planes > 100, "%d moves in tilted planes", n_planes);
    CHECK(worst < 1e-9, "G68.2 plane → machine = DWO: worst %.3g mm", worst);
    CHECK(bad_count == 0, "%d program positions differ beyond the printed precision (worst %.4f mm)",
          bad_count, worst_txt);
    printf("tilted plane: stream worst %.2e mm, programs worst %.4f mm\n", worst, worst_txt);
    tools_free(&lib);
    plan_free(&plan);
}

/* Distance from x to the arc from a around c in direction dir to b (the test's own). */
static double dist_arc(const double x[2], const double a[2], const double b[2], const double c[2],
                       int dir)
{
    const double r = hypot(a[0] - c[0], a[1] - c[1]);
    double t0 = atan2(a[1] - c[1], a[0] - c[0]), t1 = atan2(b[1] - c[1], b[0] - c[0]);
    double tx = atan2(x[1] - c[1], x[0] - c[0]);
    double sweep = dir * (t1 - t0), at = dir * (tx - t0);
    while (sweep <= 0)
        sweep += 2 * M_PI;
    while (at < 0)
        at += 2 * M_PI;
    while (at >= 2 * M_PI)
        at -= 2 * M_PI;
    if (at <= sweep)
        return fabs(hypot(x[0] - c[0], x[1] - c[1]) - r);
    return fmin(hypot(x[0] - a[0], x[1] - a[1]), hypot(x[0] - b[0], x[1] - b[1]));
}
static double dist_seg(const double x[2], const double a[2], const double b[2])
{
    const double dx = b[0] - a[0], dy = b[1] - a[1], L2 = dx * dx + dy * dy;
    double t = L2 > 0 ? ((x[0] - a[0]) * dx + (x[1] - a[1]) * dy) / L2 : 0;
    t = fmax(0, fmin(1, t));
    return hypot(x[0] - a[0] - t * dx, x[1] - a[1] - t * dy);
}

static void test_arcs(void)
{
    /* closed form: 10 points on the circle of radius 10 about (3, 4), 90° ccw in 10° steps
     * (sagitta 10(1 - cos 5°) = 0.038 mm): one G3 with tolerance 0.05, centre (3, 4); none with
     * 0.01; a right-angle corner never */
    double xy[64], c0[2] = {3, 4};
    canon_seg_t seg[32];
    for (int k = 0; k < 10; k++)
        xy[2 * k] = c0[0] + 10 * cos(k * 10 * DEG), xy[2 * k + 1] = c0[1] + 10 * sin(k * 10 * DEG);
    int ns = canon_fit_arcs(xy, 10, 0.05, seg);
    CHECK(ns == 1 && seg[0].end == 9 && seg[0].dir == 1 && fabs(seg[0].c[0] - 3) < 1e-9 &&
              fabs(seg[0].c[1] - 4) < 1e-9,
          "quarter circle: %d segs, end %d dir %d c (%g %g)", ns, seg[0].end, seg[0].dir,
          seg[0].c[0], seg[0].c[1]);
    ns = canon_fit_arcs(xy, 10, 0.01, seg);
    CHECK(ns == 9 && seg[0].dir == 0, "sagitta 0.038 > 0.01: lines (%d)", ns);
    for (int k = 0; k < 10; k++) /* reversed: clockwise */
        xy[2 * k] = c0[0] + 10 * cos((90 - k * 10) * DEG), xy[2 * k + 1] = c0[1] + 10 * sin((90 - k * 10) * DEG);
    ns = canon_fit_arcs(xy, 10, 0.05, seg);
    CHECK(ns == 1 && seg[0].dir == -1, "clockwise: %d segs dir %d", ns, seg[0].dir);
    double corner[6] = {0, 0, 10, 0, 10, 10};
    CHECK(canon_fit_arcs(corner, 3, 0.5, seg) == 2 && seg[0].dir == 0 && seg[1].dir == 0,
          "corner: lines");

    /* Property: for random arcs, lines and noise through the whole chain (tilted operations
     * too), every original path point, and every point along each original segment, lies within
     * the tolerance of the emitted arc/line motion of the final pass. */
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    CHECK(plan_read("tests/data/post/arcs.json", &plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    machfile_default(&m);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 23);
    const double tol = 0.01, mm = 1 / plan.norm.scale;
    double worst = 0;
    int n_arcs = 0, n_lines = 0, n_plain = 0;
    for (int it = 0; it < 40; it++) {
        /* op 0: a random chain of arcs (radius 3..20, sweep ±20..180°, steps of 1..6°) and
         * straight legs, with radial noise up to tol/4 */
        machine_op_t *op = &plan.ops[0];
        int n = 0, cap = op->n_path;
        double x = cnc_rng_range(&rng, -10, 10), y = cnc_rng_range(&rng, -10, 10), h = 0;
        double path[2 * 400];
        path[n++] = x, path[n++] = y;
        while (n < 2 * 380) {
            if (cnc_rng_range(&rng, 0, 1) < 0.3) {
                x += 8 * cos(h), y += 8 * sin(h);
                path[n++] = x, path[n++] = y;
            } else {
                double r = cnc_rng_range(&rng, 3, 20), sw = cnc_rng_range(&rng, 20, 180) * DEG;
                int dir = cnc_rng_range(&rng, 0, 1) < 0.5 ? 1 : -1;
                int steps = (int)(sw / (cnc_rng_range(&rng, 1, 6) * DEG)) + 1;
                double cx = x - dir * r * sin(h), cy = y + dir * r * cos(h); /* tangent start */
                double t0 = atan2(y - cy, x - cx);
                for (int k = 1; k <= steps && n < 2 * 380; k++) {
                    double t = t0 + dir * sw * k / steps, e = cnc_rng_range(&rng, -0.25, 0.25) * tol;
                    x = cx + (r + e) * cos(t), y = cy + (r + e) * sin(t);
                    path[n++] = x, path[n++] = y;
                }
                h += dir * sw;
            }
        }
        if (n / 2 > cap) {
            double *np = realloc(op->path, (size_t)n * sizeof *np);
            if (!np) {
                CHECK(0, "realloc");
                break;
            }
            op->path = np;
        }
        for (int k = 0; k < n; k++)
            op->path[k] = path[k] * plan.norm.scale;
        op->n_path = n / 2;
        /* random tilt of op 0 */
        op->theta[0] = cnc_rng_range(&rng, -60, 60) * DEG * (it & 1);
        op->theta[1] = cnc_rng_range(&rng, -60, 60) * DEG * (it & 1);
        machine_rotation(op->theta[0], op->theta[1], op->R);
        m.lim[MF_X][0] = m.lim[MF_Y][0] = m.lim[MF_Z][0] = -5000;
        m.lim[MF_X][1] = m.lim[MF_Y][1] = m.lim[MF_Z][1] = 5000;
        canon_opts_t o;
        canon_opts_default(&o);
        o.arc_tol_mm = tol;
        o.keep_order = 1;
        o.rest = 0; /* every pass the whole path (it strays off the stock, where rest trims) */
        canon_prog_t p, q0;
        if (canon_build(&plan, &lib, &m, &o, &p) < 0) {
            CHECK(0, "%s", cnc_last_error());
            continue;
        }
        o.arc_tol_mm = 0;
        CHECK(canon_build(&plan, &lib, &m, &o, &q0) == 0, "%s", cnc_last_error());
        /* the final pass of op 0: from the last plunge to the next traverse */
        int last = -1;
        for (int i = 1; i < p.n; i++)
            if (p.m[i].op == 0 && p.m[i].kind == CANON_FEED && p.m[i - 1].kind == CANON_TRAVERSE)
                last = i;
        CHECK(last > 0, "op 0 has a pass");
        int end = last;
        while (end + 1 < p.n && (p.m[end + 1].kind == CANON_FEED || p.m[end + 1].kind == CANON_ARC))
            end++;
        const canon_plane_t *pl = &p.planes[0];
        int moves = 0;
        for (int i = last + 1; i <= end; i++) {
            moves++;
            n_arcs += p.m[i].kind == CANON_ARC;
            n_lines += p.m[i].kind == CANON_FEED;
        }
        for (int i = 0; i < q0.n; i++)
            n_plain += q0.m[i].op == 0 && q0.m[i].kind == CANON_FEED;
        /* every original point and 8 points along each original segment, in the work frame */
        for (int k = 0; k + 1 < op->n_path; k++)
            for (int s = 0; s <= 8; s++) {
                double u = s / 8.0, qa[3], w[3];
                qa[0] = ((1 - u) * op->path[2 * k] + u * op->path[2 * k + 2]) * mm;
                qa[1] = ((1 - u) * op->path[2 * k + 1] + u * op->path[2 * k + 3]) * mm;
                qa[2] = op->depth * mm;
                canon_plan_to_work(&plan, &m, o.work_zero, pl->ab[0], pl->ab[1], pl->phi, qa, w);
                double best = INFINITY;
                for (int i = last + 1; i <= end; i++) {
                    const double *a = p.m[i - 1].p, *b = p.m[i].p;
                    best = fmin(best, p.m[i].kind == CANON_ARC
                                          ? dist_arc(w, a, b, p.m[i].c, p.m[i].dir)
                                          : dist_seg(w, a, b));
                }
                worst = fmax(worst, best);
            }
        canon_free(&p);
        canon_free(&q0);
    }
    CHECK(worst <= tol + 1e-9, "path within the arc tolerance: worst %.5f mm (tol %.3f)", worst,
          tol);
    CHECK(n_arcs > 100, "%d arcs fitted", n_arcs);
    printf("arcs: final passes %d arcs + %d lines (op 0 without arcs: %d feeds over all passes), "
           "worst distance %.5f mm\n", n_arcs, n_lines, n_plain, worst);
    tools_free(&lib);
    plan_free(&plan);
}

/* ---- orientation snapping, set-up 2, the set-up sheet, the header's assemblies ------------- */

/* The asym plan's frame (stock 60 x 40 x 20 mm, part centre at the stock centre) with its
 * operations removed. */
static int frame_plan(plan_t *plan)
{
    if (plan_read("tests/data/post/asym.json", plan) < 0)
        return -1;
    for (int i = 0; i < plan->n_ops; i++)
        free(plan->ops[i].path);
    free(plan->ops);
    plan->ops = NULL;
    plan->n_ops = 0;
    return 0;
}

/* Add an op: tilt (degrees), radius and depth (the tip's height in the plan's machine frame
 * above the part centre) in mm, path in mm. */
static void add_op(plan_t *plan, int drill, double tx, double ty, double r_mm, double z_mm,
                   const double *xy_mm, int n)
{
    const double s = plan->norm.scale;
    double path[16];
    for (int i = 0; i < 2 * n; i++)
        path[i] = xy_mm[i] * s;
    CHECK(plan_add_op(plan, drill ? MACHINE_OP_DRILL : MACHINE_OP_MILL, tx * DEG, ty * DEG,
                      r_mm * s, z_mm * s, path, n) == 0,
          "add op: %s", cnc_last_error());
}

static void op_dir(const machine_op_t *op, double d[3])
{
    d[0] = op->R[6], d[1] = op->R[7], d[2] = op->R[8];
}

static double angle_deg(const double a[3], const double b[3])
{
    double c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    double x[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    return atan2(sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]), c) / DEG;
}

/* Property: however the directions chain, no operation is turned by more than the tolerance
 * (these are far from 0/90/180, so no axis snap adds to it): a merged centre that drifted away
 * from a member leaves that member at its own direction. */
static void test_snap_bounded(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 7);
    const double line[4] = {-20, -10, 20, 10};
    double worst = 0;
    for (int trial = 0; trial < 40; trial++) {
        plan_t plan;
        CHECK(frame_plan(&plan) == 0, "%s", cnc_last_error());
        for (int i = 0; i < 30; i++) /* a 2-degree spread about a compound direction */
            add_op(&plan, 0, 30 + cnc_rng_range(&rng, -1, 1), 20 + cnc_rng_range(&rng, -1, 1), 3,
                   5, line, 2);
        double d0[30][3];
        for (int i = 0; i < 30; i++)
            for (int a = 0; a < 3; a++)
                d0[i][a] = plan.ops[i].R[6 + a];
        CHECK(canon_snap_plan(&plan, 0.5) >= 0, "%s", cnc_last_error());
        for (int i = 0; i < 30; i++) {
            double c = 0;
            for (int a = 0; a < 3; a++)
                c += d0[i][a] * plan.ops[i].R[6 + a];
            worst = fmax(worst, acos(fmin(1, c)) / DEG);
        }
        plan_free(&plan);
    }
    CHECK(worst <= 0.5 + 1e-6, "an operation was turned by %.4f deg (tolerance 0.5)", worst);
}

static void test_snap(void)
{
    plan_t plan;
    tool_lib_t lib;
    CHECK(frame_plan(&plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    const double line[4] = {-20, -10, 20, 10}, pt[2] = {5, 5};
    add_op(&plan, 0, 0.3, 0, 3, 7, line, 2);    /* 0: a 0.3 deg tilt on a plain plate */
    add_op(&plan, 0, 45.2, 0, 3, 5, line, 2);   /* 1, 2: 0.2 deg apart */
    add_op(&plan, 0, 45.4, 0, 3, 5, line, 2);
    add_op(&plan, 1, 89.7, 0, 2, 5, pt, 1);     /* 3: nearly a side */
    add_op(&plan, 1, 0, 0.2, 2, 5, pt, 1);      /* 4 */
    add_op(&plan, 0, 30, 20, 5, 5, line, 2);    /* 5: a real compound angle, untouched */
    /* keep the old rotations and paths to check the depth rule */
    machine_op_t old[6];
    double oldpath[6][4];
    for (int i = 0; i < 6; i++) {
        old[i] = plan.ops[i];
        memcpy(oldpath[i], plan.ops[i].path, (size_t)plan.ops[i].n_path * 2 * sizeof(double));
    }
    int changed = canon_snap_plan(&plan, 0.5);
    CHECK(changed == 5, "snapped %d operations, expected 5", changed);
    CHECK(plan.ops[0].theta[0] == 0 && plan.ops[0].theta[1] == 0, "0.3 deg -> 0: %g %g",
          plan.ops[0].theta[0] / DEG, plan.ops[0].theta[1] / DEG);
    CHECK_NEAR(plan.ops[1].theta[0] / DEG, 45.3, 1e-9, "45.2 and 45.4 -> 45.3");
    CHECK_NEAR(plan.ops[2].theta[0] / DEG, 45.3, 1e-9, "45.4 and 45.2 -> 45.3");
    CHECK(plan.ops[1].theta[0] == plan.ops[2].theta[0], "one orientation");
    CHECK_NEAR(plan.ops[3].theta[0] / DEG, 90, 1e-12, "89.7 -> 90");
    CHECK(plan.ops[4].theta[0] == 0 && plan.ops[4].theta[1] == 0, "theta_y 0.2 -> 0");
    CHECK(plan.ops[5].theta[0] == old[5].theta[0] && plan.ops[5].theta[1] == old[5].theta[1] &&
              !memcmp(plan.ops[5].path, oldpath[5], 4 * sizeof(double)) &&
              plan.ops[5].depth == old[5].depth,
          "an orientation away from the others is untouched");
    /* R follows theta (plan_read's rule) */
    for (int i = 0; i < 6; i++) {
        double R[9];
        machine_rotation(plan.ops[i].theta[0], plan.ops[i].theta[1], R);
        CHECK(!memcmp(R, plan.ops[i].R, sizeof R), "op %d: R recomputed", i);
    }
    /* the depth rule: each path point's tip, in the part frame, moved only up the new tool axis
     * (never deeper), and by at most the path's extent times the snap */
    for (int i = 0; i < 6; i++) {
        const machine_op_t *a = &old[i], *b = &plan.ops[i];
        double d[3];
        op_dir(b, d);
        for (int k = 0; k < b->n_path; k++) {
            const double qa[3] = {oldpath[i][2 * k], oldpath[i][2 * k + 1], a->depth};
            const double qb[3] = {b->path[2 * k], b->path[2 * k + 1], b->depth};
            double pa[3], pb[3];
            for (int r = 0; r < 3; r++) {
                pa[r] = a->R[r] * qa[0] + a->R[3 + r] * qa[1] + a->R[6 + r] * qa[2];
                pb[r] = b->R[r] * qb[0] + b->R[3 + r] * qb[1] + b->R[6 + r] * qb[2];
            }
            const double v[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
            const double t = v[0] * d[0] + v[1] * d[1] + v[2] * d[2];
            const double off = sqrt(fmax(0, v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - t * t));
            CHECK(t >= -1e-12 && off < 1e-12 && t / plan.norm.scale < 50 * sin(0.5 * DEG),
                  "op %d point %d: moved %g along the tool axis, %g across", i, k, t, off);
        }
    }
    CHECK(canon_snap_plan(&plan, -1) == CNC_EINVAL && canon_snap_plan(&plan, NAN) == CNC_EINVAL,
          "bad tolerance refused");
    CHECK(canon_snap_plan(&plan, 0.5) == 0, "snapping twice changes nothing");

    /* through canon_build (a copy of the plan is snapped: the caller's is not touched): a plate
     * drilled 22 times at a tiny learned tilt has no index move at all, and grbl takes it */
    plan_t plate;
    CHECK(frame_plan(&plate) == 0, "%s", cnc_last_error());
    for (int k = 0; k < 22; k++) {
        const double h[2] = {-25 + 2.2 * k, (k % 3) * 5.0};
        add_op(&plate, 1, -0.048 + 0.002 * (k % 2), 0.015, 2, 5, h, 1);
    }
    machfile_t m;
    machfile_default(&m);
    canon_opts_t o;
    canon_opts_default(&o);
    CHECK(o.angle_tol_deg == 0.5, "default tolerance 0.5");
    canon_prog_t p;
    CHECK(canon_build(&plate, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    int n_index = 0;
    for (int i = 0; i < p.n; i++)
        n_index += p.m[i].kind == CANON_INDEX;
    CHECK(n_index == 0 && p.index_out == 0 && p.n_orientations == 1 && p.n_snapped == 22,
          "drilled plate: %d index moves, %d orientations, %d snapped", n_index,
          p.n_orientations, p.n_snapped);
    CHECK(plate.ops[0].theta[0] != 0, "canon_build leaves the caller's plan alone");
    check_safety(&plate, &m, &o, &p, &lib);
    canon_free(&p);
    o.rotary = 0; /* grbl: no rotary axes, and no --manual-setup needed */
    CHECK(canon_build(&plate, &lib, &m, &o, &p) == 0, "3-axis plate: %s", cnc_last_error());
    canon_free(&p);
    o.rotary = 1;
    /* tolerance 0 is CANON_MIN_ANGLE_TOL (0.01 deg): the ops 0.002 and 0.004 deg apart are
     * still one orientation, now off 0 (0.047 deg is beyond it): one index */
    plate.ops[1].theta[0] = plate.ops[0].theta[0] + 0.004 * DEG;
    machine_op_update_rotation(&plate.ops[1]);
    o.angle_tol_deg = 0;
    CHECK(canon_build(&plate, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_orientations == 1 && p.index_out == 1, "tolerance 0: %d orientations, %d index",
          p.n_orientations, p.index_out);
    check_safety(&plate, &m, &o, &p, &lib);
    canon_free(&p);
    o.angle_tol_deg = 0.5;

    /* Property: for random plans of clustered and scattered orientations, no two orientations
     * of the program are within the tolerance, every op of one orientation shares its table
     * angles exactly, and no index goes to where the table is. */
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 45);
    int close_pairs = 0, n_checked = 0;
    for (int it = 0; it < 30; it++) {
        plan_t rp;
        CHECK(frame_plan(&rp) == 0, "%s", cnc_last_error());
        const double tol = cnc_rng_range(&rng, 0.1, 3);
        double cx[4], cy[4];
        for (int c = 0; c < 4; c++)
            cx[c] = cnc_rng_range(&rng, -80, 80), cy[c] = cnc_rng_range(&rng, -60, 60);
        for (int k = 0; k < 40; k++) {
            const int c = k % 5;
            double tx = c < 4 ? cx[c] + cnc_rng_range(&rng, -tol, tol) : cnc_rng_range(&rng, -80, 80);
            double ty = c < 4 ? cy[c] + cnc_rng_range(&rng, -tol, tol) : cnc_rng_range(&rng, -60, 60);
            if (k % 7 == 0)
                tx = 90 * round(tx / 90) + cnc_rng_range(&rng, -tol, tol);
            add_op(&rp, 1, tx, ty, 2, 3, pt, 1);
        }
        canon_opts_t ro;
        canon_opts_default(&ro);
        ro.angle_tol_deg = tol;
        if (canon_build(&rp, &lib, &m, &ro, &p) < 0) {
            CHECK(0, "%s", cnc_last_error());
            plan_free(&rp);
            continue;
        }
        check_safety(&rp, &m, &ro, &p, &lib);
        /* the snapped directions: the planes' E = R^T, third column */
        for (int i = 0; i < rp.n_ops; i++)
            for (int j = i + 1; j < rp.n_ops; j++) {
                if (p.ops[i].setup != p.ops[j].setup)
                    continue;
                const double *Ei = p.planes[i].E, *Ej = p.planes[j].E;
                const double di[3] = {Ei[2], Ei[5], Ei[8]}, dj[3] = {Ej[2], Ej[5], Ej[8]};
                const int same = p.ops[i].ab[0] == p.ops[j].ab[0] && p.ops[i].ab[1] == p.ops[j].ab[1];
                const double a = angle_deg(di, dj);
                n_checked++;
                if (!same && a <= tol)
                    close_pairs++;
                if (same && a > 1e-9)
                    close_pairs++;
            }
        canon_free(&p);
        plan_free(&rp);
    }
    CHECK(close_pairs == 0 && n_checked > 1000, "%d pairs of orientations within the tolerance "
                                                "(of %d)", close_pairs, n_checked);
    plan_free(&plate);
    plan_free(&plan);
    tools_free(&lib);
}

/* Set-up 2: operations from below (-Z) on the A/C trunnion (A ±120) need the part turned by
 * hand 180 deg about X. */
static void test_setup2(void)
{
    plan_t plan;
    tool_lib_t lib;
    CHECK(frame_plan(&plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    const double sq[8] = {-10, -5, 10, -5, 10, 5, -10, 5}, pt[2] = {4, -3};
    add_op(&plan, 0, 0, 0, 3, 7, sq, 4);     /* 0: top, T5 */
    add_op(&plan, 1, 180, 0, 2, 5, pt, 1);   /* 1: a hole from below (-Z), T25 */
    add_op(&plan, 1, 90, 0, 2, 15, pt, 1);   /* 2: a side hole, T25, A-90 */
    add_op(&plan, 0, 180, 0, 3, 8, sq, 4);   /* 3: a pocket from below, T5 */
    machfile_t m;
    machfile_default(&m);
    CHECK(m.rot_letter[0] == 'A' && m.rot_letter[1] == 'C' && m.lim[MF_A][1] < 180,
          "the default machine is the A/C trunnion with A short of 180");
    canon_opts_t o;
    canon_opts_default(&o);
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_setups == 2, "set-ups %d", p.n_setups);
    CHECK(p.ops[1].setup == 2 && p.ops[3].setup == 2 && p.ops[0].setup == 1 && p.ops[2].setup == 1,
          "set-ups of the ops: %d %d %d %d", p.ops[0].setup, p.ops[1].setup, p.ops[2].setup,
          p.ops[3].setup);
    CHECK(p.ops[1].ab[0] == 0 && p.ops[1].ab[1] == 0, "from -Z in set-up 2: A0 C0 (%g %g)",
          p.ops[1].ab[0], p.ops[1].ab[1]);
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            if (p.ops[i].setup == 1 && p.ops[j].setup == 2)
                CHECK(p.ops[i].order < p.ops[j].order, "set-up 1 first: op %d before op %d", i, j);
    /* the change-over in the stream: retract, M5, M9 and machine top before the stop, the table
     * level (it was at A-90), then the set-up comment and G55; nothing of set-up 2 before it */
    int stop = -1, woff = -1, setup_comment = -1, level = -1, spindle_off = -1, home = -1;
    for (int i = 0; i < p.n; i++) {
        const canon_move_t *mv = &p.m[i];
        if (mv->kind == CANON_STOP && stop < 0)
            stop = i;
        if (stop < 0) {
            if (mv->kind == CANON_SPINDLE && mv->s == 0)
                spindle_off = i;
            if (mv->kind == CANON_HOME_Z)
                home = i;
            if (mv->kind == CANON_INDEX && mv->p[3] == 0 && mv->p[4] == 0)
                level = i;
            CHECK(mv->op < 0 || p.ops[mv->op].setup == 1, "move %d of op %d before the stop", i,
                  mv->op);
            CHECK(mv->setup == 1, "move %d: set-up %d before the stop", i, mv->setup);
        } else {
            if (mv->kind == CANON_COMMENT && mv->text && !strcmp(mv->text, "CNCNET SETUP N=2 RX=180 RY=0 RZ=0"))
                setup_comment = i;
            if (mv->kind == CANON_WORK_OFFSET && mv->on == 2)
                woff = i;
            CHECK(mv->op < 0 || p.ops[mv->op].setup == 2, "move %d of op %d after the stop", i,
                  mv->op);
            CHECK(i == stop || mv->setup == 2, "move %d: set-up %d after the stop", i, mv->setup);
        }
    }
    CHECK(stop > 0 && spindle_off > 0 && home > spindle_off && level > home && stop > level &&
              setup_comment > stop && woff > setup_comment,
          "change-over order: spindle off %d, home %d, level %d, M0 %d, comment %d, G55 %d",
          spindle_off, home, level, stop, setup_comment, woff);
    CHECK(isnan(p.m[stop].p[2]), "M0 with the tool at the machine top");
    check_safety(&plan, &m, &o, &p, &lib);
    CHECK(fabs(p.setup_cycle_s[0] + p.setup_cycle_s[1] - p.cycle_s) < 1e-9 &&
              p.setup_cycle_s[0] > 0 && p.setup_cycle_s[1] > 0,
          "cycle time split %g + %g = %g", p.setup_cycle_s[0], p.setup_cycle_s[1], p.cycle_s);
    /* The set-up-2 path maps back onto the part turned by hand: a part point p the plan puts at
     * q = R p is where the table (at the op's A, C) puts the flipped part's point Rs p. */
    {
        double Rs[9], Rt[9], worst = 0;
        machfile_setup_rotation(&m, 2, Rs);
        CHECK(Rs[0] == 1 && Rs[4] == -1 && Rs[8] == -1, "set-up 2 is 180 deg about X");
        const double *R = plan.ops[3].R, *c0 = p.part_centre;
        machfile_table_rotation(&m, p.ops[3].ab[0], p.ops[3].ab[1], Rt);
        cnc_rng_t rng;
        cnc_rng_seed(&rng, 2);
        for (int k = 0; k < 20; k++) {
            double x[3] = {cnc_rng_range(&rng, -30, 30), cnc_rng_range(&rng, -20, 20),
                           cnc_rng_range(&rng, -10, 10)}, q[3], w[3], xs[3], ref[3];
            for (int r = 0; r < 3; r++) {
                q[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2];
                xs[r] = Rs[3 * r] * x[0] + Rs[3 * r + 1] * x[1] + Rs[3 * r + 2] * x[2];
            }
            for (int r = 0; r < 3; r++)
                ref[r] = c0[r] + Rt[3 * r] * xs[0] + Rt[3 * r + 1] * xs[1] + Rt[3 * r + 2] * xs[2];
            canon_plan_to_work(&plan, &m, o.work_zero, p.ops[3].ab[0], p.ops[3].ab[1],
                               p.planes[3].phi, q, w);
            for (int r = 0; r < 3; r++)
                worst = fmax(worst, fabs(w[r] - ref[r]));
        }
        CHECK(worst < 1e-9, "set-up 2 path maps onto the flipped part: worst %g mm", worst);
    }
    /* the program */
    post_dialect_t d;
    CHECK(post_dialect_find("linuxcnc", "posts", &d) == 0, "%s", cnc_last_error());
    CHECK(!strcmp(d.work_offset_2, "G55"), "work_offset_2 %s", d.work_offset_2);
    post_info_t info = {"setup2", m.name, "default.tools", 0};
    post_buf_t b = {0};
    post_writer_t w = {post_buf_write, &b};
    CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
    const char *msg = b.data ? strstr(b.data, "(MSG, SET-UP 2: turn the part 180 deg about X, "
                                              "clamp the other end)\n") : NULL;
    const char *m0 = msg ? strstr(msg, "\nM0\n(CNCNET SETUP N=2 RX=180 RY=0 RZ=0)\nG55\n") : NULL;
    CHECK(msg && m0, "change-over lines:\n%s", b.data ? b.data : "");
    const char *op1 = b.data ? strstr(b.data, "(OP 1 DRILL") : NULL;
    const char *op3 = b.data ? strstr(b.data, "(OP 3 MILL") : NULL;
    const char *op2 = b.data ? strstr(b.data, "(OP 2 DRILL") : NULL;
    CHECK(m0 && op1 > m0 && op3 > m0 && op2 && op2 < msg, "set-up 2's ops after G55");
    CHECK(b.data && strstr(b.data, "G0 A0.000 C0.000\n(MSG, SET-UP 2"), "table level before M0");
    CHECK(m0 && !strstr(m0, "G0 A0.000 C0.000\n(OP"), "no index to A0 C0 after the flip");
    CHECK(b.data && strstr(b.data, "(SET-UP 2: G55, THE PART TURNED 180 DEG ABOUT X"),
          "header names set-up 2");
    post_buf_free(&b);

    /* the set-up sheet of it: two set-ups, G55, the tools each one uses */
    w.ctx = &b;
    CHECK(post_setup_sheet(&p, &plan, &m, &d, &w) == 0, "%s", cnc_last_error());
    const char *s2 = b.data ? strstr(b.data, "## Set-up 2 of 2") : NULL;
    CHECK(b.data && strstr(b.data, "## Set-up 1 of 2") && s2 && strstr(s2, "G55 at the stock's top centre") &&
              strstr(s2, "turned 180 deg about the part's X axis"),
          "sheet set-up 2:\n%s", b.data ? b.data : "");
    /* set-up 2: the hole (T25) 5 mm below centre from below -> full diameter 5 mm below the
     * top, the tip 1.202 deeper (4 mm at 118 deg: 2 / tan 59); the pocket (T5) at 8 mm: stock
     * half-height 10, so 2 mm below the top */
    CHECK(s2 && strstr(s2, "| T5 |") && strstr(s2, "| 2.000 | above the stock |") && strstr(s2, "| T25 |") &&
              strstr(s2, "| 6.202 | above the stock |"),
          "set-up 2 tools:\n%s", s2 ? s2 : "");
    post_buf_free(&b);
    canon_free(&p);

    /* flip about Y: RY=180 */
    m.flip_axis = 1;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    int ry = 0;
    for (int i = 0; i < p.n; i++)
        ry += p.m[i].kind == CANON_COMMENT && p.m[i].text &&
              !strcmp(p.m[i].text, "CNCNET SETUP N=2 RX=0 RY=180 RZ=0");
    CHECK(ry == 1, "flip about Y: %d RY=180 comments", ry);
    canon_free(&p);
    m.flip_axis = 0;

    /* the A/B machine with its B short of 180 too: the same op goes to set-up 2 */
    machfile_t ab;
    machine_ab(&ab);
    ab.lim[MF_B][0] = -120, ab.lim[MF_B][1] = 120;
    CHECK(canon_build(&plan, &lib, &ab, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_setups == 2 && p.ops[1].setup == 2 && p.ops[1].ab[0] == 0 && p.ops[1].ab[1] == 0,
          "A/B: set-ups %d", p.n_setups);
    check_safety(&plan, &ab, &o, &p, &lib);
    canon_free(&p);
    /* the default A/B (B ±360) reaches -Z at B180 in set-up 1: no flip */
    machine_ab(&ab);
    CHECK(canon_build(&plan, &lib, &ab, &o, &p) == 0 && p.n_setups == 1, "A/B B±360: %d set-ups",
          p.n_setups);
    canon_free(&p);
    /* a 3-axis post: the ops from below are vertical in set-up 2, the side hole is not */
    o.rotary = 0;
    int rc = canon_build(&plan, &lib, &m, &o, &p);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 2") &&
              strstr(cnc_last_error(), "no rotary axes"),
          "3-axis: %s", cnc_last_error());
    plan.ops[2].theta[0] = 0;
    machine_op_update_rotation(&plan.ops[2]);
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0 && p.n_setups == 2, "3-axis with a flip: %s",
          cnc_last_error());
    canon_free(&p);
    o.rotary = 1;
    /* reachable in neither set-up: a clear error naming the op */
    plan.ops[2].theta[0] = 90 * DEG;
    machine_op_update_rotation(&plan.ops[2]);
    m.lim[MF_A][0] = -30, m.lim[MF_A][1] = 30;
    rc = canon_build(&plan, &lib, &m, &o, &p);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), "operation 2 (theta_x=90.000 deg") &&
              strstr(cnc_last_error(), "in set-up 2"),
          "unreachable in both: %s", cnc_last_error());
    plan_free(&plan);
    tools_free(&lib);
}

/* The set-up sheet's deepest tip: for each tool the deepest its tip goes below the turned
 * stock's top, by hand from the plan (the top of a box of half-extents h turned so that the
 * tool axis is d is h·|d| summed over the axes). */
static void test_setup_sheet(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    canon_opts_t o;
    canon_opts_default(&o);
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    const double h[3] = {30, 20, 10}, mm = 1 / plan.norm.scale;
    double need[3] = {0, 0, 0}; /* T5, T25, T7 */
    for (int i = 0; i < plan.n_ops; i++) {
        const machine_op_t *op = &plan.ops[i];
        double top = h[0] * fabs(op->R[6]) + h[1] * fabs(op->R[7]) + h[2] * fabs(op->R[8]);
        double depth = top - op->depth * mm;
        int t = op->type == MACHINE_OP_DRILL ? 1 : fabs(op->radius * mm - 3) < 0.1 ? 0 : 2;
        /* a drill's tip goes 2 / tan 59 deg below its full-diameter depth (T25: 4 mm, 118 deg) */
        if (t == 1)
            depth += 2 / tan(59 * DEG);
        need[t] = fmax(need[t], depth);
    }
    /* asym.json: T5 5 mm (op 0 at the top, op 3 on the side), T7 2 mm, T25 17.796 + 1.202 mm
     * (op 4 at theta (30, 20): top 30 sin20 + 20 cos20 sin30 + 10 cos20 cos30 = 27.796 above
     * the centre, the full diameter 10 above it, the tip 1.202 below that) */
    CHECK_NEAR(need[0], 5, 1e-9, "T5 by hand");
    CHECK_NEAR(need[2], 2, 1e-9, "T7 by hand");
    CHECK_NEAR(need[1], 30 * sin(20 * DEG) + 20 * cos(20 * DEG) * sin(30 * DEG) +
                            10 * cos(20 * DEG) * cos(30 * DEG) - 10 + 2 / tan(59 * DEG), 1e-9,
               "T25 by hand");
    post_buf_t b = {0};
    post_writer_t w = {post_buf_write, &b};
    CHECK(post_setup_sheet(&p, &plan, &m, NULL, &w) == 0, "%s", cnc_last_error());
    static const int num[3] = {5, 25, 7};
    for (int t = 0; t < 3; t++) {
        char row[32], val[48];
        snprintf(row, sizeof row, "| T%d |", num[t]);
        snprintf(val, sizeof val, "| %.3f | above the stock |", need[t]);
        const char *r = b.data ? strstr(b.data, row) : NULL;
        const char *e = r ? strchr(r, '\n') : NULL;
        const char *v = r ? strstr(r, val) : NULL;
        CHECK(r && v && v < e, "T%d: deepest tip %s in\n%s", num[t], val, b.data ? b.data : "");
    }
    CHECK(b.data && strstr(b.data, "## Set-up 1 of 1") && !strstr(b.data, "Set-up 2") &&
              strstr(b.data, "G54 at the stock's top centre") &&
              strstr(b.data, "vise, jaws 125.0 mm wide and 40.0 mm high") &&
              strstr(b.data, "60.000 x 40.000 x 20.000 mm") && strstr(b.data, "ER16"),
          "sheet:\n%s", b.data ? b.data : "");
    /* every op once, in program order */
    int rows = 0;
    for (const char *c = b.data ? strstr(b.data, "### Operations") : NULL; c && (c = strstr(c, "\n| ")); c++)
        rows++;
    CHECK(rows == 1 + plan.n_ops, "operation rows %d", rows - 1);
    /* a tool whose holder goes below the stock's top: flagged */
    p.ops[0].depth = p.tools[p.ops[0].tool].stickout + 1;
    post_buf_t b2 = {0};
    w.ctx = &b2;
    CHECK(post_setup_sheet(&p, &plan, &m, NULL, &w) == 0 && b2.data && strstr(b2.data, "**below the stock top: in cleared room only**"),
          "holder below the stock top");
    post_buf_free(&b2);
    /* written atomically, the same text */
    char path[] = "/tmp/cncnet-sheet-XXXXXX";
    int fd = mkstemp(path);
    CHECK(fd >= 0, "mkstemp");
    if (fd >= 0) {
        close(fd);
        p.ops[0].depth = need[0];
        CHECK(post_write_setup_sheet(&p, &plan, &m, NULL, path) == 0, "%s", cnc_last_error());
        char *text = NULL;
        CHECK(cnc_file_read(path, 0, &text, NULL) == 0 && text && b.data && !strcmp(text, b.data),
              "the file is the sheet");
        free(text);
        remove(path);
    }
    post_buf_free(&b);
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

/* The header's tool list: the first line as before, then "T<n> ASSEMBLY key=value..." lines
 * that tools_parse_assembly_token reads back into the same assembly, within the line limit, in
 * upper case too; a mill's max_doc as one doc= token among them. */
static void test_header_assembly(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    CHECK(frame_plan(&plan) == 0, "%s", cnc_last_error());
    CHECK(tools_parse("1 mill 6 138 3 0.9 600 200 12000 flute=12 neck=5.7x60 shank=6 holder=ER16 "
                      "6mm long-reach end mill\n"
                      "2 drill 4 120 2 4 170 170 6000 flute=43 holder=19x13,22-35x42,63x15 4mm drill\n",
                      "h.tools", &lib) == 0,
          "%s", cnc_last_error());
    const double line[4] = {-20, -10, 20, 10}, pt[2] = {5, 5};
    add_op(&plan, 0, 0, 0, 3, 7, line, 2);
    add_op(&plan, 1, 0, 0, 2, 5, pt, 1);
    machfile_default(&m);
    canon_opts_t o;
    canon_opts_default(&o);
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    static const char *posts[3] = {"name short\nmax_line 44\n", "name upper\ncomment_upper 1\n",
                                   "name semi\ncomment_style semicolon\nline_numbers 1\n"};
    for (int k = 0; k < 3; k++) {
        post_dialect_t d;
        CHECK(post_dialect_parse(posts[k], "h.post", &d) == 0, "%s", cnc_last_error());
        post_info_t info = {"h", m.name, "h.tools", 0};
        post_buf_t b = {0};
        post_writer_t w = {post_buf_write, &b};
        CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
        for (int ti = 0; ti < p.n_tools; ti++) {
            const tool_t *t = &p.tools[ti];
            tool_t back = *t;
            back.n_holder = 0, back.reach = back.neck_d = back.flute_len = back.shank_d = 0;
            back.point_angle = 0, back.holder_name[0] = 0, back.assembly_given = 0;
            char tag[32], first[32];
            snprintf(tag, sizeof tag, "T%d ASSEMBLY ", t->number);
            snprintf(first, sizeof first, "T%d %s D", t->number, k == 1 ? "MILL" : "mill");
            int n_lines = 0, bad = 0, longest = 0, n_doc = 0;
            double doc = 0;
            for (const char *l = b.data; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
                size_t L = strcspn(l, "\n");
                longest = (int)L > longest ? (int)L : longest;
                char ln[512];
                snprintf(ln, sizeof ln, "%.*s", (int)L, l);
                char *c = strstr(ln, tag);
                if (!c)
                    continue;
                n_lines++;
                char *e = strrchr(c, ')');
                if (e)
                    *e = 0;
                char *save = NULL;
                for (char *tok = strtok_r(c + strlen(tag), " ", &save); tok;
                     tok = strtok_r(NULL, " ", &save)) {
                    /* the pass depth the simulator's overload check takes (gcode.c) */
                    if (!strncasecmp(tok, "doc=", 4)) {
                        n_doc++;
                        doc = strtod(tok + 4, NULL);
                        continue;
                    }
                    bad += tools_parse_assembly_token(&back, tok, "header") != 1;
                }
            }
            CHECK(n_lines >= 1 && bad == 0, "post %d T%d: %d assembly lines, %d bad tokens: %s", k,
                  t->number, n_lines, bad, cnc_last_error());
            /* a mill's max_doc once (0.9 for T1), none for the drill */
            CHECK(t->type == TOOL_MILL ? n_doc == 1 && fabs(doc - t->max_doc) < 1e-9 &&
                                             (t->number != 1 || fabs(doc - 0.9) < 1e-12)
                                       : n_doc == 0,
                  "post %d T%d: %d doc= tokens, doc %g (max_doc %g)", k, t->number, n_doc, doc,
                  t->max_doc);
            CHECK(longest <= d.max_line, "post %d: line of %d > %d", k, longest, d.max_line);
            CHECK(tools_default_assembly(&back) == 0, "%s", cnc_last_error());
            CHECK(fabs(back.flute_len - t->flute_len) < 1e-9 && fabs(back.shank_d - t->shank_d) < 1e-9 &&
                      fabs(back.reach - t->reach) < 1e-9 && fabs(back.neck_d - t->neck_d) < 1e-9 &&
                      fabs(back.holder_len - t->holder_len) < 1e-9 &&
                      fabs(back.stickout - t->stickout) < 1e-9 && back.n_holder == t->n_holder &&
                      fabs(back.point_angle - t->point_angle) < 1e-9,
                  "post %d T%d: the assembly read back differs", k, t->number);
            if (k == 0)
                CHECK(t->number != 1 || n_lines >= 2, "max_line 44: the long-reach mill's assembly "
                                                      "needs two lines (%d)", n_lines);
        }
        post_buf_free(&b);
    }
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

/* Tool identity from the plan (machine_op_t.tool): an operation planned for the long-reach T12
 * is posted with T12 even though the short T2 has the same diameter; a number that is not in
 * the library, is the wrong type or the wrong diameter is refused naming the operation and the
 * tool; without a number, ties on the radius go to the shortest stick-out. */
static void test_tool_numbers(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    CHECK(frame_plan(&plan) == 0, "%s", cnc_last_error());
    /* the long-reach mill first in the file: file order alone would pick it */
    CHECK(tools_parse("12 mill 3 108 2 0.5 400 120 16000 flute=6 neck=2.8x30 shank=6 holder=ER16 "
                      "3mm long-reach end mill\n"
                      " 2 mill 3 92 2 0.8 500 150 16000 flute=9 neck=2.8x14 shank=6 holder=ER16 "
                      "3mm flat end mill\n"
                      " 3 mill 4 95 2 1 600 180 14000 flute=12 shank=6 holder=ER16 4mm end mill\n"
                      "25 drill 4 120 2 4 170 170 6000 flute=43 holder=ER11 4mm drill\n",
                      "shop.tools", &lib) == 0,
          "%s", cnc_last_error());
    CHECK(lib.n == 4 && lib.t[0].stickout > lib.t[1].stickout, "stick-outs %g %g",
          lib.t[0].stickout, lib.t[1].stickout);
    /* tools_match: equal radius, the shortest stick-out */
    CHECK(tools_match(&lib, TOOL_MILL, 1.5, 0.05, "op") == 1, "tie on 3 mm goes to T2");
    CHECK(tools_match(&lib, TOOL_MILL, 1.98, 0.05, "op") == 2, "4 mm: T3");
    const double line[4] = {-20, -10, 20, 10}, pt[2] = {5, 5};
    add_op(&plan, 0, 0, 0, 1.5, 7, line, 2); /* 0: planned for T12 */
    add_op(&plan, 0, 0, 0, 1.5, 6, line, 2); /* 1: no number: T2 */
    add_op(&plan, 1, 0, 0, 2, 5, pt, 1);     /* 2: no number: T25 */
    add_op(&plan, 0, 0, 0, 1.5, 5, line, 2); /* 3: planned for T2 */
    plan.ops[0].tool = 12;
    plan.ops[3].tool = 2;
    machfile_default(&m);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    const int want[4] = {12, 2, 25, 2};
    for (int i = 0; i < 4 && p.ops; i++)
        CHECK(p.tools[p.ops[i].tool].number == want[i], "operation %d posted with T%d, want T%d", i,
              p.tools[p.ops[i].tool].number, want[i]);
    /* the G-code changes to T12 for operation 0 */
    post_dialect_t d;
    CHECK(post_dialect_read("posts/linuxcnc.post", &d) == 0, "%s", cnc_last_error());
    post_info_t info = {"t", m.name, "shop.tools", 0};
    post_buf_t b = {0};
    post_writer_t w = {post_buf_write, &b};
    CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
    const char *t12 = b.data ? strstr(b.data, "T12 M6") : NULL;
    const char *t2 = b.data ? strstr(b.data, "T2 M6") : NULL;
    CHECK(t12 && t2 && t12 < t2, "T12 M6 then T2 M6 in the program");
    post_buf_free(&b);
    canon_free(&p);

    /* the three errors, one line naming the operation and the tool */
    static const struct {
        int op, tool;
        const char *expect;
    } bad[] = {
        {1, 7, "operation 1: T7 is not in shop.tools"},
        {0, 25, "operation 0: T25 is a drill, the operation is a mill"},
        {2, 2, "operation 2: T2 is a mill, the operation is a drill"},
        {3, 3, "operation 3: T3 has diameter 4, the operation needs 3"},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        int keep = plan.ops[bad[k].op].tool;
        plan.ops[bad[k].op].tool = bad[k].tool;
        int rc = canon_build(&plan, &lib, &m, &o, &p);
        CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), bad[k].expect) &&
                  !strchr(cnc_last_error(), '\n'),
              "T%d on op %d: rc %d '%s'", bad[k].tool, bad[k].op, rc, cnc_last_error());
        if (rc == 0)
            canon_free(&p);
        plan.ops[bad[k].op].tool = keep;
    }
    /* within the tool tolerance is fine: 3.04 mm planned for T2 */
    plan.ops[3].radius = 1.52 * plan.norm.scale;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "1.52 mm for T2: %s", cnc_last_error());
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

/* N words past the control's limit (line_number_max, line_number_wrap). A dialect with
 * step 1000 and max 9999 passes its limit every 10 lines: with wrap the numbers restart at
 * line_start, without it the lines after the max carry no N word; no N word is ever past the max.
 * The keys' defaults (99999, wrap) leave the bundled posts' programs as they were. */
static void test_line_numbers(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    canon_opts_t o;
    canon_prog_t p;
    if (plan_read("tests/data/post/asym.json", &plan) < 0 || tools_read("posts/default.tools", &lib) < 0) {
        CHECK(0, "%s", cnc_last_error());
        return;
    }
    machfile_default(&m);
    canon_opts_default(&o);
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    post_dialect_t d;
    CHECK(post_dialect_find("fanuc", "posts", &d) == 0 && d.line_max == 99999 && d.line_wrap == 1,
          "fanuc defaults: max %d wrap %d", d.line_max, d.line_wrap);
    post_info_t info = {"asym.json", m.name, "default.tools", 0};
    for (int wrap = 0; wrap <= 1; wrap++) {
        char text[256];
        snprintf(text, sizeof text, "name n\nline_numbers 1\nline_start 1000\nline_step 1000\n"
                                    "line_number_max 9999\nline_number_wrap %d\n", wrap);
        CHECK(post_dialect_parse(text, "n.post", &d) == 0, "%s", cnc_last_error());
        post_buf_t b = {0};
        post_writer_t w = {post_buf_write, &b};
        CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
        int lines = 0, numbered = 0, over = 0, wraps = 0, bad_seq = 0, prev = 0, unnumbered_after = 0;
        for (const char *s = b.data; s && *s; s = strchr(s, '\n') ? strchr(s, '\n') + 1 : s + strlen(s)) {
            lines++;
            if (*s == '%')
                continue;
            if (*s != 'N') {
                unnumbered_after += numbered > 0;
                continue;
            }
            int v = atoi(s + 1);
            numbered++;
            over += v > 9999;
            if (prev && v < prev)
                wraps++, bad_seq += v != 1000;
            else if (prev)
                bad_seq += v != prev + 1000;
            prev = v;
        }
        CHECK(over == 0, "wrap %d: %d N words past 9999", wrap, over);
        CHECK(bad_seq == 0, "wrap %d: %d breaks in the sequence 1000, 2000, ...", wrap, bad_seq);
        if (wrap)
            CHECK(numbered == lines && wraps == (numbered - 1) / 9, "wrap: %d numbered of %d "
                  "lines, %d wraps (expected %d)", numbered, lines, wraps, (numbered - 1) / 9);
        else
            CHECK(numbered == 9 && wraps == 0 && unnumbered_after == lines - 9,
                  "no wrap: %d numbered, %d wraps, %d unnumbered after", numbered, wraps,
                  unnumbered_after);
        post_buf_free(&b);
    }
    /* the comment room follows the N word's width: max_line 40 with 8-digit numbers */
    CHECK(post_dialect_parse("name n\nline_numbers 1\nline_number_max 99999999\nmax_line 40\n",
                             "n.post", &d) == 0, "%s", cnc_last_error());
    {
        post_buf_t b = {0};
        post_writer_t w = {post_buf_write, &b};
        CHECK(post_emit(&d, &p, &plan, &info, &w) == 0, "%s", cnc_last_error());
        int longest = 0;
        for (const char *s = b.data; s && *s;) {
            const char *e = strchr(s, '\n');
            int L = (int)(e ? e - s : (long)strlen(s));
            const char *c = strchr(s, '(');
            if (s[0] == 'N' && c && c < s + L) /* the comment, whatever the N word's width */
                longest = (int)(s + L - c) > longest ? (int)(s + L - c) : longest;
            s = e ? e + 1 : s + L;
        }
        CHECK(longest == 40 - 10, "8-digit room: longest comment %d, not 40 - 10 (N99999999 + blank)",
              longest);
        post_buf_free(&b);
    }
    /* bad values */
    CHECK(post_dialect_parse("name n\nline_number_max 0\n", "n.post", &d) == CNC_EFORMAT,
          "line_number_max 0 accepted");
    CHECK(post_dialect_parse("name n\nline_number_wrap 2\n", "n.post", &d) == CNC_EFORMAT,
          "line_number_wrap 2 accepted");
    CHECK(post_dialect_parse("name n\nline_numbers 1\nline_start 100\nline_number_max 99\n",
                             "n.post", &d) == CNC_EFORMAT && strstr(cnc_last_error(), "line_start"),
          "line_start above the max: %s", cnc_last_error());
    canon_free(&p);
    tools_free(&lib);
    plan_free(&plan);
}

/* Entry moves (docs/posts.md "Entry moves"): a ramp at the asked angle along the path itself,
 * between the two levels, ending at the pass's start; a start over open space plunges;
 * --ramp-angle 0 plunges everywhere. Known answers from the geometry. */
static const char *ramp_plan =
    "{\"format\": \"cncnet-plan\", \"version\": 1,\n"
    " \"normalization\": {\"center_mm\": [0, 0, 0], \"scale_per_mm\": 0.01},\n"
    " \"stock\": {\"size_mm\": [60, 40, 20], \"allowance_mm\": 0},\n"
    " \"tools\": {\"milling_radii_mm\": [3], \"drilling_radii_mm\": [2]},\n"
    " \"operations\": [\n"
    "  {\"type\": \"mill\", \"rotation\": {\"theta_x\": 0, \"theta_y\": 0}, \"radius_mm\": 3,\n"
    "   \"depth_mm\": 7, \"path_mm\": [[-10, -10], [10, -10], [10, 10], [-10, 10], [-10, -10]]},\n"
    "  {\"type\": \"mill\", \"rotation\": {\"theta_x\": 0, \"theta_y\": 0}, \"radius_mm\": 3,\n"
    "   \"depth_mm\": 7, \"path_mm\": [[-40, 0], [0, 0]]},\n"
    "  {\"type\": \"mill\", \"rotation\": {\"theta_x\": 0, \"theta_y\": 0}, \"radius_mm\": 3,\n"
    "   \"depth_mm\": 8.5, \"path_mm\": [[0, 5], [4, 5]]}]}\n";

static double seg_dist2(const double p[2], const double a[2], const double b[2])
{
    const double dx = b[0] - a[0], dy = b[1] - a[1], L2 = dx * dx + dy * dy;
    double t = L2 > 0 ? ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2 : 0;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    return hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
}

static void test_ramp(void)
{
    char path[] = "/tmp/cncnet-ramp-XXXXXX";
    int fd = mkstemp(path);
    CHECK(fd >= 0, "temp file");
    if (fd < 0)
        return;
    CHECK(write(fd, ramp_plan, strlen(ramp_plan)) == (ssize_t)strlen(ramp_plan), "write");
    close(fd);
    plan_t plan;
    int rc = plan_read(path, &plan);
    unlink(path);
    CHECK(rc == 0, "%s", cnc_last_error());
    if (rc < 0)
        return;
    tool_lib_t lib;
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    machfile_t m;
    machfile_default(&m);
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 1;
    CHECK(o.ramp_deg == 3, "default ramp %g", o.ramp_deg);
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    check_safety(&plan, &m, &o, &p, &lib);
    /* The stock top is work z 0; op 0 is 3 mm deep (depth 7 above the centre, top 10) with
     * T5 (6 mm, max_doc 1.5): 2 passes of 1.5 mm round its closed square. Op 1 starts at x = -40, 10 mm outside the stock's
     * -30 edge (more than the 3 mm radius): it plunges, twice. Op 2 is 1.5 mm deep on a 4 mm
     * path: a 1.5 / tan 3° = 28.6 mm ramp zig-zags 7.2 times along it. */
    CHECK(p.n_ramps == 3 && p.n_plunges_open == 2, "ramps %d, open plunges %d", p.n_ramps,
          p.n_plunges_open);
    const double sq[5][2] = {{-10, -10}, {10, -10}, {10, 10}, {-10, 10}, {-10, -10}};
    const double slope = tan(3 * DEG);
    int up0 = 0, ramp_moves = 0, off_path = 0, bad_slope = 0, steep = 0, zig = 0;
    double prev[3] = {0, 0, NAN}, zmin0 = 0;
    for (int i = 0; i < p.n; i++) {
        const canon_move_t *mv = &p.m[i];
        if (mv->op == 0 && mv->kind == CANON_TRAVERSE && mv->p[2] > prev[2] + 1e-9)
            up0++;
        if (mv->op == 0 && mv->kind == CANON_FEED) {
            const double dz = prev[2] - mv->p[2], dxy = hypot(mv->p[0] - prev[0], mv->p[1] - prev[1]);
            double best = INFINITY;
            for (int k = 0; k < 4; k++)
                best = fmin(best, seg_dist2(mv->p, sq[k], sq[k + 1]));
            off_path += best > 1e-9;
            if (dz > 1e-9 && dxy > 1e-9) {
                ramp_moves++;
                bad_slope += fabs(dz / dxy - slope) > 1e-9;
            }
            zmin0 = fmin(zmin0, mv->p[2]);
        }
        if (mv->op == 2 && mv->kind == CANON_FEED && prev[2] - mv->p[2] > 1e-9) {
            const double dz = prev[2] - mv->p[2], dxy = hypot(mv->p[0] - prev[0], mv->p[1] - prev[1]);
            steep += dxy > 0 && dz / dxy > slope + 1e-9;
            zig += dxy > 0;
        }
        if (mv->kind != CANON_COMMENT && !isnan(mv->p[2]))
            memcpy(prev, mv->p, sizeof prev);
    }
    /* op 0: the ramp of 1.5 / tan 3° = 28.62 mm ends at the square's start (-10,-10) in the
     * path's own direction: it starts 8.62 mm along the top from (-10, 10), at (-1.38, 10):
     * 2 moves at 3°, each pass; every feed on the square; 3 mm deep; a retract after each
     * pass */
    CHECK(up0 == 2, "op 0 retracts %d times", up0);
    int q_seen = 0;
    for (int i = 0; i < p.n; i++)
        q_seen += p.m[i].op == 0 && p.m[i].kind == CANON_TRAVERSE &&
                  fabs(p.m[i].p[0] - (-10 + (1.5 / slope - 20))) < 1e-9 &&
                  fabs(p.m[i].p[1] - 10) < 1e-9;
    CHECK(q_seen >= 2, "op 0: the ramps start at (-1.379, 10): %d rapids there", q_seen);
    CHECK(ramp_moves == 4 && bad_slope == 0, "op 0 ramp moves %d, %d not at 3 deg", ramp_moves,
          bad_slope);
    CHECK(off_path == 0, "op 0: %d feeds off the path", off_path);
    CHECK(fabs(zmin0 + 3) < 1e-9, "op 0 depth %g", zmin0);
    /* op 2: 28.62 mm over 4 mm legs = 8 ramp moves (7 whole legs and a part), none steeper */
    CHECK(zig == 8 && steep == 0, "op 2: %d ramp moves, %d steeper than 3 deg", zig, steep);
    canon_free(&p);
    /* --ramp-angle 0: straight plunges, as drills; the old stream */
    o.ramp_deg = 0;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    CHECK(p.n_ramps == 0 && p.n_plunges_open == 0, "no ramps: %d %d", p.n_ramps,
          p.n_plunges_open);
    canon_free(&p);
    tools_free(&lib);
    plan_free(&plan);
}

/* Inside a set-up the finishing passes keep the plan's order (canon.c group_order): a main
 * operation with the 6 mm mill (T5), then finishing at one level with the 12 mm (T8) and the
 * 6 mm, then at the next level the 12 mm again. The tool-change saving would run the 6 mm's
 * finishing first (T5 is in the spindle), or group the two 12 mm passes before it, so that a
 * smaller mill takes the whole margin and the larger one cuts air (cgal_cross at 100 mm, top
 * side only: 4 finishing passes of T8 with nothing to cut), and the proofs of engagement made
 * in the plan's order no longer hold. */
static void test_finish_order(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    asym_load(&plan, &lib, &m);
    const double s = plan.norm.scale;
    const double a[4] = {-20, 0, 0, 0}, b[4] = {-20, 5, 0, 5}, c[4] = {-20, 10, 0, 10},
                 d[4] = {-20, 15, 0, 15};
    asym_keep(&plan, 4);
    set_op(&plan.ops[0], s, a, 2, 8);
    set_op(&plan.ops[1], s, b, 2, 8);
    plan.ops[1].tool = 8, plan.ops[1].radius = 6 * s, plan.ops[1].phase = MACHINE_PHASE_FINISH;
    set_op(&plan.ops[2], s, c, 2, 8);
    plan.ops[2].phase = MACHINE_PHASE_FINISH;
    set_op(&plan.ops[3], s, d, 2, 6);
    plan.ops[3].tool = 8, plan.ops[3].radius = 6 * s, plan.ops[3].phase = MACHINE_PHASE_FINISH;
    canon_opts_t o;
    canon_opts_default(&o);
    o.keep_order = 0;
    canon_prog_t p;
    CHECK(canon_build(&plan, &lib, &m, &o, &p) == 0, "%s", cnc_last_error());
    int seq[4], ns = 0;
    for (int i = 0; i < p.n && ns < 4; i++)
        if (p.m[i].op >= 0 && (ns == 0 || seq[ns - 1] != p.m[i].op))
            seq[ns++] = p.m[i].op;
    CHECK(ns == 4 && seq[0] == 0 && seq[1] == 1 && seq[2] == 2 && seq[3] == 3,
          "the program runs the operations %d %d %d %d (the plan's 0 1 2 3)",
          ns > 0 ? seq[0] : -1, ns > 1 ? seq[1] : -1, ns > 2 ? seq[2] : -1, ns > 3 ? seq[3] : -1);
    canon_free(&p);
    plan_free(&plan);
    tools_free(&lib);
}

int main(void)
{
    test_line_numbers();
    test_tools();
    test_machfile();
    test_index();
    test_canon();
    test_phase_order();
    test_rest_passes();
    test_rest_links();
    test_rest_swept();
    test_rest_skin();
    test_light_cuts();
    test_light_two_sided();
    test_light_proved();
    test_finish_order();
    test_rest_skip_setup();
    test_index_above_travel();
    test_euler();
    test_tilted_plane();
    test_arcs();
    test_snap();
    test_snap_bounded();
    test_setup2();
    test_setup_sheet();
    test_header_assembly();
    test_tool_numbers();
    test_ramp();
    return test_report("test_post");
}
