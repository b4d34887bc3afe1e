/* test_post.c — the post-processor: tool library and machine file parsers, the 3+2 index
 * solver (closed-form angles and the property that the machine-frame path maps back onto the
 * plan's path), the safety rules of the canonical stream, grouping counts, and the dialects. */
#include "canon.h"
#include "cnc_error.h"
#include "cnc_util.h"
#include "machfile.h"
#include "plan.h"
#include "post.h"
#include "testlib.h"
#include "tools.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180)

static const char *lib_text =
    "# comment line\n"
    "  1 mill 6 50 3 1.5 800 250 12000 6mm flat   # trailing comment\n"
    "\n"
    "  2 mill 10 70 3 2.5 1000 300 9000\n"
    " 25 drill 4 55 2 4 170 170 6000 4mm drill\n";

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

    static const struct {
        const char *text, *expect;
    } bad[] = {
        {"1 mill 6 50 3 1.5 800 250\n", "t.tools:1: expected 9 fields"},
        {"\n\n1 lathe 6 50 3 1.5 800 250 100\n", "t.tools:3: type: 'lathe'"},
        {"1 mill 6 50 2.5 1.5 800 250 100\n", "t.tools:1: flutes: '2.5' is not a whole number"},
        {"1 mill -6 50 2 1.5 800 250 100\n", "t.tools:1: diameter: '-6'"},
        {"1 mill nan 50 2 1.5 800 250 100\n", "t.tools:1: diameter: 'nan'"},
        {"1 mill 6 50 2 1.5 800 250 100\n1 drill 3 50 2 1.5 800 250 100\n",
         "t.tools:2: tool number 1 already used on line 1"},
        {"# nothing\n", "t.tools: no tools"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        rc = tools_parse(bad[i].text, "t.tools", &lib);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[i].expect), "bad %zu: %s", i,
              cnc_last_error());
    }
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
    CHECK(machfile_parse("name x\npivot 1 2 3\norder BA\na_sign -1\n", "m", &m) == 0, "%s",
          cnc_last_error());
    CHECK(!m.pivot_at_part && m.pivot[2] == 3 && !m.order_ab && m.sign[0] == -1, "fields");
    static const struct {
        const char *text, *expect;
    } bad[] = {
        {"name x\nfoo 1\n", "m:2: unknown key 'foo'"},
        {"a_sign 2\n", "m:1: a_sign: expected 1 or -1"},
        {"a_limits 10 -10\n", "m:1: a_limits: expected two numbers MIN MAX"},
        {"order XY\n", "m:1: order:"},
        {"rapid_xyz 0\n", "m:1: rapid_xyz: expected one number > 0"},
        {"pivot 1 2\n", "m:1: pivot:"},
        {"kinematics head-head\n", "m:1: kinematics: only 'table-table'"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        int rc = machfile_parse(bad[i].text, "m", &m);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[i].expect), "bad %zu: %s", i,
              cnc_last_error());
    }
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

static void test_index(void)
{
    machfile_t m;
    machfile_default(&m);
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
    machfile_default(&m);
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
        machfile_default(&m);
        m.order_ab = it & 1;
        m.sign[0] = (it & 2) ? -1 : 1;
        m.sign[1] = (it & 4) ? -1 : 1;
        if (it & 8) {
            m.pivot_at_part = 0;
            m.pivot[0] = cnc_rng_range(&rng, -50, 50);
            m.pivot[1] = cnc_rng_range(&rng, -50, 50);
            m.pivot[2] = cnc_rng_range(&rng, -80, 0);
        }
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
    plan_free(&plan);
}

/* The safety rules of the canonical stream (canon.h), checked move by move. */
static void check_safety(const plan_t *plan, const machfile_t *m, const canon_opts_t *o,
                         const canon_prog_t *p, const tool_lib_t *lib)
{
    double z = NAN; /* NAN: at the machine top */
    int tool = -1, bad_rapid = 0, bad_index = 0, bad_tc = 0, bad_doc = 0, bad_tool = 0;
    double last_pass = NAN;
    int last_op = -1;
    for (int i = 0; i < p->n; i++) {
        const canon_move_t *mv = &p->m[i];
        const double zr = canon_rapid_height(plan, m, o->work_zero, mv->p[3], mv->p[4]);
        if (mv->kind == CANON_TRAVERSE) {
            int moves_xy = i > 0 && (fabs(mv->p[0] - p->m[i - 1].p[0]) > 1e-12 ||
                                     fabs(mv->p[1] - p->m[i - 1].p[1]) > 1e-12);
            /* rapids only through air: across XY both ends above the rapid height; down only
             * to the rapid height */
            if (moves_xy && ((!isnan(z) && z < zr - 1e-9) || (!isnan(mv->p[2]) && mv->p[2] < zr - 1e-9)))
                bad_rapid++;
            if (!isnan(mv->p[2]) && mv->p[2] < zr - 1e-9 && (isnan(z) || mv->p[2] < z))
                bad_rapid++;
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
        if (mv->kind == CANON_FEED && i > 0 && p->m[i - 1].kind == CANON_TRAVERSE) {
            /* a plunge: the start of a pass */
            double top = zr - m->rapid_clear_mm;
            double prev = (mv->op == last_op) ? last_pass : top;
            if (prev - mv->p[2] > p->tools[tool].max_doc + 1e-9 && top > mv->p[2])
                bad_doc++;
            last_pass = mv->p[2];
            last_op = mv->op;
        }
        if (mv->kind == CANON_DRILL)
            z = mv->r;
        else if (mv->kind == CANON_TRAVERSE || mv->kind == CANON_FEED || mv->kind == CANON_HOME_Z)
            z = mv->p[2];
    }
    CHECK(bad_rapid == 0, "%d rapids below the rapid height", bad_rapid);
    CHECK(bad_index == 0, "%d index moves below the index clearance", bad_index);
    CHECK(bad_tc == 0, "%d tool changes not at the machine top", bad_tc);
    CHECK(bad_doc == 0, "%d passes deeper than the max depth of cut", bad_doc);
    CHECK(bad_tool == 0, "%d tools not in the library", bad_tool);
}

static void test_canon(void)
{
    plan_t plan;
    tool_lib_t lib;
    machfile_t m;
    canon_opts_t o;
    canon_prog_t p;
    CHECK(plan_read("tests/data/post/asym.json", &plan) == 0, "%s", cnc_last_error());
    CHECK(tools_read("posts/default.tools", &lib) == 0, "%s", cnc_last_error());
    machfile_default(&m);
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
    /* op 0: 5 mm deep, max depth of cut 1.5 → 4 passes; its 5 points merge to 4 (one is on
     * a straight segment): 4 × (plunge + 3 segments) feeds */
    CHECK(feeds_op0 == 16, "op 0 feeds %d", feeds_op0);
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
        CHECK(b.data && strstr(b.data, "G0 A-90.000 B0.000"), "%s: index line", names[i]);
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


/* The test's own rotations: about X, Y, Z by degrees, and C = A·B. */
static void rot_axis(int axis, double deg, double M[9])
{
    const double c = cos(deg * DEG), s = sin(deg * DEG);
    const int i = (axis + 1) % 3, j = (axis + 2) % 3;
    memset(M, 0, 9 * sizeof *M);
    M[4 * axis] = 1;
    M[3 * i + i] = c, M[3 * i + j] = -s, M[3 * j + i] = s, M[3 * j + j] = c;
}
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
        if (n > 0 && fabs(out[n - 1][0] - q[0]) < 1e-6 && fabs(out[n - 1][1] - q[1]) < 1e-6 &&
            (isnan(q[2]) ? isnan(out[n - 1][2]) : fabs(out[n - 1][2] - q[2]) < 1e-6))
            continue;
        if (n < max)
            memcpy(out[n], q, sizeof q);
        n++;
    }
    return n;
}

/* Property (issue 4 §2): applying the G68.2 transform, as a Fanuc controller would, to the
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
        machfile_default(&m);
        m.order_ab = it & 1;
        m.sign[0] = (it & 2) ? -1 : 1;
        m.sign[1] = (it & 4) ? -1 : 1;
        if (it & 8) {
            m.pivot_at_part = 0;
            m.pivot[0] = cnc_rng_range(&rng, -50, 50);
            m.pivot[1] = cnc_rng_range(&rng, -50, 50);
            m.pivot[2] = cnc_rng_range(&rng, -80, 0);
        }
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

int main(void)
{
    test_tools();
    test_machfile();
    test_index();
    test_canon();
    test_euler();
    test_tilted_plane();
    test_arcs();
    return test_report("test_post");
}
