/* test_machfile.c — machine files (workcell.h): the parser (every key, its errors named by file,
 * line and key; the bundled files; the built-in default equal to posts/default.machine), the
 * table kinematics of A/B, A/C, B/C and 4-axis machines against the test's own rotation
 * matrices, closed-form index solutions, and the property that machfile_reachable is exact:
 * every direction it accepts is brought onto the spindle within the limits, and for every one it
 * refuses a brute-force search over the limits finds no angles that do. Then the set-up rule. */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "machine/machine.h"
#include "testlib.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define RAD (M_PI / 180)

/* ---- the test's own kinematics: written out from docs/posts.md, not from machfile.c -------- */

/* Right-handed rotation by ang (radians) about X, Y or Z (letter 'A', 'B', 'C'). */
static void rot_letter(char letter, double ang, double R[9])
{
    double c = cos(ang), s = sin(ang);
    const double Rx[9] = {1, 0, 0, 0, c, -s, 0, s, c};
    const double Ry[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
    const double Rz[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    memcpy(R, letter == 'A' ? Rx : letter == 'B' ? Ry : Rz, sizeof Rx);
}

static void mul(const double A[9], const double B[9], double C[9])
{
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0;
            for (int k = 0; k < 3; k++)
                s += A[3 * i + k] * B[3 * k + j];
            T[3 * i + j] = s;
        }
    memcpy(C, T, sizeof T);
}

static void apply(const double R[9], const double v[3], double o[3])
{
    for (int i = 0; i < 3; i++)
        o[i] = R[3 * i] * v[0] + R[3 * i + 1] * v[1] + R[3 * i + 2] * v[2];
}

/* Rt for slot commands s0, s1 (degrees): the workpiece turns by -sign·s about the slot letter's
 * axis; the carrier (slot 0 when order_ab) is applied last. */
static void ref_table(const machfile_t *m, double s0, double s1, double Rt[9])
{
    double R0[9], R1[9];
    rot_letter(m->rot_letter[0], -m->sign[0] * s0 * RAD, R0);
    rot_letter(m->rot_letter[1], -m->sign[1] * s1 * RAD, R1);
    if (m->order_ab)
        mul(R0, R1, Rt);
    else
        mul(R1, R0, Rt);
}

/* The angle (radians) between Rt·d and +Z, for unit d. */
static double miss(const machfile_t *m, const double d[3], double s0, double s1)
{
    double Rt[9], o[3];
    ref_table(m, s0, s1, Rt);
    apply(Rt, d, o);
    return atan2(hypot(o[0], o[1]), o[2]);
}

static void unit_random(cnc_rng_t *r, double d[3])
{
    double n;
    do {
        for (int i = 0; i < 3; i++)
            d[i] = cnc_rng_range(r, -1, 1);
        n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    } while (n > 1 || n < 1e-3);
    for (int i = 0; i < 3; i++)
        d[i] /= n;
}

/* The range a brute-force search covers for slot k: its limits (a continuous axis: one turn), or
 * 0 for a missing axis. */
static void search_range(const machfile_t *m, int k, double r[2])
{
    r[0] = m->has_axis[MF_A + k] ? fmax(m->lim[MF_A + k][0], -180) : 0;
    r[1] = m->has_axis[MF_A + k] ? fmin(m->lim[MF_A + k][1], 180) : 0;
    if (m->has_axis[MF_A + k] && m->lim[MF_A + k][1] - m->lim[MF_A + k][0] < 360)
        r[0] = m->lim[MF_A + k][0], r[1] = m->lim[MF_A + k][1];
}

/* The least miss over the limits: a 1° grid, then a pattern search (steps halving down to
 * 1e-10°, kept within the limits) from the best grid points. */
static double brute_min(const machfile_t *m, const double d[3])
{
    double r0[2], r1[2];
    search_range(m, 0, r0);
    search_range(m, 1, r1);
    int n0 = (int)floor(r0[1] - r0[0]) + 1, n1 = (int)floor(r1[1] - r1[0]) + 1;
    /* cos(miss) = e_z · Rc Rd d = (Rcᵀ e_z) · (Rd d): one vector per grid angle of each slot. */
    int kc = m->order_ab ? 0 : 1, kd = 1 - kc;
    int nc = kc ? n1 : n0, nd = kd ? n1 : n0;
    const double *rc = kc ? r1 : r0, *rd = kd ? r1 : r0;
    double *wc = malloc(sizeof(double) * 3 * (size_t)nc), *ud = malloc(sizeof(double) * 3 * (size_t)nd);
    for (int i = 0; i < nc; i++) {
        double R[9];
        rot_letter(m->rot_letter[kc], -m->sign[kc] * (rc[0] + i) * RAD, R);
        wc[3 * i] = R[6], wc[3 * i + 1] = R[7], wc[3 * i + 2] = R[8]; /* Rᵀ e_z */
    }
    for (int i = 0; i < nd; i++) {
        double R[9];
        rot_letter(m->rot_letter[kd], -m->sign[kd] * (rd[0] + i) * RAD, R);
        apply(R, d, ud + 3 * i);
    }
    /* The best grid point, then the best outside 10° of those found, four times: one start in
     * each basin the refinement could otherwise miss. */
    enum { K = 4 };
    double at[K][2];
    int nk = 0;
    for (int k = 0; k < K; k++) {
        double top = -2;
        for (int i = 0; i < nc; i++)
            for (int j = 0; j < nd; j++) {
                double c = wc[3 * i] * ud[3 * j] + wc[3 * i + 1] * ud[3 * j + 1] +
                           wc[3 * i + 2] * ud[3 * j + 2];
                if (c <= top)
                    continue;
                double s[2];
                s[kc] = rc[0] + i, s[kd] = rd[0] + j;
                int taken = 0;
                for (int q = 0; q < nk; q++)
                    taken |= fabs(s[0] - at[q][0]) < 10 && fabs(s[1] - at[q][1]) < 10;
                if (taken)
                    continue;
                top = c;
                at[nk][0] = s[0], at[nk][1] = s[1];
            }
        if (top < -1.5)
            break;
        nk++;
    }
    free(wc);
    free(ud);
    double best = INFINITY;
    for (int k = 0; k < nk; k++) {
        double s[2] = {at[k][0], at[k][1]}, f = miss(m, d, s[0], s[1]);
        const double *r[2] = {r0, r1};
        for (double step = 1; step > 1e-10;) {
            int moved = 0;
            for (int a = 0; a < 2; a++)
                for (int sg = -1; sg <= 1; sg += 2) {
                    double t[2] = {s[0], s[1]};
                    t[a] = fmin(fmax(t[a] + sg * step, r[a][0]), r[a][1]);
                    double g = miss(m, d, t[0], t[1]);
                    if (g < f)
                        f = g, s[0] = t[0], s[1] = t[1], moved = 1;
                }
            if (!moved)
                step *= 0.5;
        }
        best = fmin(best, f);
    }
    return best;
}

/* ---- the parser ------------------------------------------------------------------------------ */

static int same_machine(const machfile_t *a, const machfile_t *b)
{
    return !strcmp(a->name, b->name) && a->order_ab == b->order_ab &&
           !memcmp(a->has_axis, b->has_axis, sizeof a->has_axis) &&
           !memcmp(a->sign, b->sign, sizeof a->sign) && a->pivot_at_part == b->pivot_at_part &&
           !memcmp(a->pivot, b->pivot, sizeof a->pivot) && !memcmp(a->lim, b->lim, sizeof a->lim) &&
           a->rapid_xyz == b->rapid_xyz && a->rapid_ab == b->rapid_ab && a->link_feed == b->link_feed &&
           a->tool_change_s == b->tool_change_s && a->index_s == b->index_s &&
           a->clearance_mm == b->clearance_mm && a->rapid_clear_mm == b->rapid_clear_mm &&
           !memcmp(a->rot_letter, b->rot_letter, sizeof a->rot_letter) &&
           !memcmp(a->rot_about, b->rot_about, sizeof a->rot_about) && a->fix.kind == b->fix.kind &&
           a->fix.jaw_width == b->fix.jaw_width && a->fix.jaw_height == b->fix.jaw_height &&
           a->fix.jaw_thickness == b->fix.jaw_thickness &&
           a->fix.grip_depth == b->fix.grip_depth && a->fix.vise_height == b->fix.vise_height &&
           a->fix.plate_height == b->fix.plate_height &&
           a->fix.plate_margin == b->fix.plate_margin &&
           a->fix.table_diameter == b->fix.table_diameter &&
           a->fix.table_thickness == b->fix.table_thickness && a->flip_axis == b->flip_axis &&
           a->spindle_nose_d == b->spindle_nose_d && a->spindle_nose_len == b->spindle_nose_len;
}

static void test_files(void)
{
    machfile_t m, d;
    machfile_default(&d);
    CHECK(machfile_read("posts/default.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(same_machine(&m, &d), "posts/default.machine differs from machfile_default");
    CHECK(!strcmp(d.name, "generic-trunnion-AC") && d.rot_letter[0] == 'A' &&
              d.rot_letter[1] == 'C' && d.rot_about[0] == 0 && d.rot_about[1] == 2 &&
              d.order_ab == 1 && d.lim[MF_A][0] == -120 && d.lim[MF_A][1] == 120 &&
              d.lim[MF_B][0] == -360 && d.lim[MF_B][1] == 360,
          "the default is the A/C trunnion");
    /* An empty file is the default. */
    CHECK(machfile_parse("# nothing\n", "e", &m) == 0 && same_machine(&m, &d), "empty file");

    CHECK(machfile_read("posts/trunnion-ab.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(m.rot_letter[0] == 'A' && m.rot_letter[1] == 'B' && m.rot_about[0] == 0 &&
              m.rot_about[1] == 1 && m.order_ab == 1 && m.has_axis[MF_A] && m.has_axis[MF_B] &&
              m.lim[MF_B][0] == -120 && m.lim[MF_B][1] == 120,
          "trunnion-ab.machine");
    CHECK(machfile_read("posts/trunnion-bc.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(m.rot_letter[0] == 'B' && m.rot_letter[1] == 'C' && m.rot_about[0] == 1 &&
              m.rot_about[1] == 2 && m.order_ab == 1 && m.lim[MF_A][0] == -30 &&
              m.lim[MF_A][1] == 120 && m.lim[MF_B][0] == -MF_CONTINUOUS &&
              m.lim[MF_B][1] == MF_CONTINUOUS && m.flip_axis == 1,
          "trunnion-bc.machine");
}

static void test_parse(void)
{
    machfile_t m;
    /* Per-letter keys are mapped onto the slots whatever their place in the file. */
    CHECK(machfile_parse("c_limits -90 90\nc_sign -1\naxes XYZBC\norder CB\nb_limits -10 100\n",
                         "m", &m) == 0,
          "%s", cnc_last_error());
    CHECK(m.rot_letter[0] == 'B' && m.rot_letter[1] == 'C' && m.order_ab == 0 &&
              m.sign[0] == 1 && m.sign[1] == -1 && m.lim[MF_A][0] == -10 &&
              m.lim[MF_A][1] == 100 && m.lim[MF_B][0] == -90 && m.lim[MF_B][1] == 90,
          "B/C fields");
    CHECK(machfile_parse("axes XYZAB\norder BA\na_sign -1\n", "m", &m) == 0, "%s",
          cnc_last_error());
    CHECK(!m.order_ab && m.sign[0] == -1 && m.rot_letter[1] == 'B' && m.rot_about[1] == 1 &&
              m.lim[MF_B][0] == -360,
          "A/B fields (slot defaults: -120..120, -360..360)");
    CHECK(machfile_parse("order CA\n", "m", &m) == 0 && !m.order_ab, "order CA");
    /* 4-axis machines: the missing slot reaches only 0 and keeps its letter. */
    CHECK(machfile_parse("axes XYZA\n", "m", &m) == 0 && m.has_axis[MF_A] && !m.has_axis[MF_B] &&
              m.rot_letter[1] == 'B' && m.lim[MF_B][0] == 0 && m.lim[MF_B][1] == 0,
          "XYZA");
    CHECK(machfile_parse("axes XYZB\nb_limits -45 90\n", "m", &m) == 0 && !m.has_axis[MF_A] &&
              m.has_axis[MF_B] && m.rot_letter[1] == 'B' && m.lim[MF_B][1] == 90 &&
              m.lim[MF_A][1] == 0,
          "XYZB");
    CHECK(machfile_parse("axes XYZC\nc_limits continuous\n", "m", &m) == 0 &&
              !m.has_axis[MF_A] && m.has_axis[MF_B] && m.rot_letter[0] == 'A' &&
              m.rot_letter[1] == 'C' && m.rot_about[1] == 2 && m.lim[MF_B][1] == MF_CONTINUOUS,
          "XYZC");
    CHECK(machfile_parse("axes XYZ\n", "m", &m) == 0 && !m.has_axis[MF_A] && !m.has_axis[MF_B],
          "XYZ");
    /* Workholding keys. */
    CHECK(machfile_parse("fixture plate\nplate_height 15\nplate_margin 0\ntable_diameter 400\n"
                         "flip_axis Y\nspindle_nose_diameter 90\nspindle_nose_length 80\n"
                         "jaw_height 30\ngrip_depth 8\nvise_height 22\njaw_width 150\n"
                         "jaw_thickness 20\ntable_thickness 50\n",
                         "m", &m) == 0,
          "%s", cnc_last_error());
    CHECK(m.fix.kind == MF_FIX_PLATE && m.fix.plate_height == 15 && m.fix.plate_margin == 0 &&
              m.fix.table_diameter == 400 && m.flip_axis == 1 && m.spindle_nose_d == 90 &&
              m.spindle_nose_len == 80 && m.fix.jaw_height == 30 && m.fix.grip_depth == 8 &&
              m.fix.vise_height == 22 && m.fix.jaw_width == 150 && m.fix.jaw_thickness == 20 &&
              m.fix.table_thickness == 50,
          "workholding fields");
    CHECK(machfile_parse("fixture none\n", "m", &m) == 0 && m.fix.kind == MF_FIX_NONE, "none");

    static const struct {
        const char *text, *expect;
    } bad[] = {
        {"name x\nfoo 1\n", "m:2: unknown key 'foo'"},
        {"a_sign 2\n", "m:1: a_sign: expected 1 or -1"},
        {"c_sign 0\n", "m:1: c_sign: expected 1 or -1"},
        {"a_limits 10 -10\n", "m:1: a_limits: expected two numbers MIN MAX"},
        {"c_limits 10 20\n", "m:1: c_limits: expected MIN <= 0 <= MAX"},
        {"c_limits forever\n", "m:1: c_limits: expected two numbers MIN MAX"},
        {"x_limits continuous\n", "m:1: x_limits: expected two numbers MIN MAX"},
        {"order XY\n", "m:1: order: expected AB, BA, AC, CA, BC or CB"},
        {"order AA\n", "m:1: order: expected AB"},
        {"\norder AB\n", "m:2: order: AB: the machine's rotary axes are A and C (axes XYZAC): "
                         "expected AC (A carries C) or CA"},
        {"order BA\naxes XYZBC\n", "m:1: order: BA: the machine's rotary axes are B and C"},
        {"axes XYZA\norder BC\n", "m:2: order: BC does not name the machine's rotary axis A (axes XYZA)"},
        {"b_limits -10 10\n", "m:1: b_limits: the machine has no B axis (axes XYZAC)"},
        {"b_sign -1\naxes XYZAC\n", "m:1: b_sign: the machine has no B axis (axes XYZAC)"},
        {"axes XYZAB\nc_limits -1 1\n", "m:2: c_limits: the machine has no C axis (axes XYZAB)"},
        {"axes XYZA\nc_limits -1 1\nb_sign 1\n", "m:3: b_sign: the machine has no B axis (axes XYZA)"},
        {"axes XYZCA\n", "m:1: axes: expected XYZAC, XYZBC, XYZAB"},
        {"axes XYZAC extra\n", "m:1: axes:"},
        {"rapid_xyz 0\n", "m:1: rapid_xyz: expected one number > 0"},
        {"clearance_mm 1e300\n", "m:1: clearance_mm: expected a number at most 1e+06"},
        {"index_s -1\n", "m:1: index_s: expected one number >= 0"},
        {"link_feed -1\n", "m:1: link_feed: expected one number >= 0"},
        {"link_feed 12000\n", "m:1: link_feed: link_feed 12000 mm/min must be at most rapid_xyz 10000 mm/min"},
        {"link_feed 4000\nrapid_xyz 3000\n", "m:2: rapid_xyz: link_feed 4000 mm/min must be at most rapid_xyz 3000"},
        {"pivot 1 2\n", "m:1: pivot:"},
        {"kinematics head-head\n", "m:1: kinematics: only 'table-table'"},
        {"fixture clamp\n", "m:1: fixture: expected vise, plate or none"},
        {"jaw_width 0\n", "m:1: jaw_width: expected one number > 0"},
        {"jaw_thickness -25\n", "m:1: jaw_thickness: expected one number > 0"},
        {"vise_height x\n", "m:1: vise_height: expected one number > 0"},
        {"plate_height 0\n", "m:1: plate_height: expected one number > 0"},
        {"plate_margin -1\n", "m:1: plate_margin: expected one number >= 0"},
        {"table_diameter nan\n", "m:1: table_diameter: expected one number > 0"},
        {"table_thickness 0\n", "m:1: table_thickness: expected one number > 0"},
        {"spindle_nose_diameter 0\n", "m:1: spindle_nose_diameter: expected one number > 0"},
        {"spindle_nose_length -1\n", "m:1: spindle_nose_length: expected one number > 0"},
        {"grip_depth 0\n", "m:1: grip_depth: expected one number > 0"},
        {"flip_axis Z\n", "m:1: flip_axis: expected X or Y"},
        /* a grip as deep as the jaws (default 40 mm high) holds nothing at the side */
        {"grip_depth 40\n", "m:1: grip_depth: grip_depth 40 mm must be less than jaw_height 40 mm"},
        {"grip_depth 10\n# x\njaw_height 8\n", "m:3: jaw_height: grip_depth 10 mm must be less"},
        /* the jaws reach 35 mm below the stock (40 − 5): a 20 mm vise body cannot hold them */
        {"vise_height 20\n", "m:1: vise_height: the jaws reach 35 mm below the stock"},
        {"vise_height 30\n\njaw_height 50\n", "m:3: jaw_height: the jaws reach 45 mm below"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        int rc = machfile_parse(bad[i].text, "m", &m);
        CHECK(rc == CNC_EFORMAT && strstr(cnc_last_error(), bad[i].expect), "bad %zu: %s", i,
              cnc_last_error());
        CHECK(!strchr(cnc_last_error(), '\n'), "bad %zu: one line", i);
    }
    /* the default link feed (5000) on a machine whose rapids are slower: the rapid rate; an
     * explicit 0 links at the cutting feed */
    CHECK(machfile_parse("rapid_xyz 3000\n", "m", &m) == 0 && m.link_feed == 3000, "%s %g",
          cnc_last_error(), m.link_feed);
    CHECK(machfile_parse("link_feed 0\n", "m", &m) == 0 && m.link_feed == 0, "%s",
          cnc_last_error());
}

/* ---- the index solver ------------------------------------------------------------------------ */

static void parse_or_fail(const char *text, machfile_t *m)
{
    CHECK(machfile_parse(text, "t", m) == 0, "%s: %s", text, cnc_last_error());
}

/* solve_index for R and the expected slot angles; checks the forward kinematics too. */
static void expect_index(const machfile_t *m, const double R[9], double e0, double e1,
                         const char *what)
{
    double ab[2] = {NAN, NAN}, phi = NAN, Rt[9], RT[9], M[9];
    CHECK(machfile_solve_index(m, R, ab, &phi) == 0, "%s: %s", what, cnc_last_error());
    CHECK(fabs(ab[0] - e0) < 1e-9 && fabs(ab[1] - e1) < 1e-9, "%s: %c%.9g %c%.9g, expected %g %g",
          what, m->rot_letter[0], ab[0], m->rot_letter[1], ab[1], e0, e1);
    /* Rt·Rᵀ = Rz(phi) */
    ref_table(m, ab[0], ab[1], Rt);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            RT[3 * i + j] = R[3 * j + i];
    mul(Rt, RT, M);
    const double Z[9] = {cos(phi), -sin(phi), 0, sin(phi), cos(phi), 0, 0, 0, 1};
    double worst = 0;
    for (int i = 0; i < 9; i++)
        worst = fmax(worst, fabs(M[i] - Z[i]));
    CHECK(worst < 1e-9, "%s: Rt·Rᵀ is Rz(phi) to %.3g", what, worst);
}

static void expect_refused(const machfile_t *m, const double R[9], const char *e1, const char *e2,
                           const char *what)
{
    double ab[2], phi;
    int rc = machfile_solve_index(m, R, ab, &phi);
    CHECK(rc == CNC_EINVAL && strstr(cnc_last_error(), e1) && (!e2 || strstr(cnc_last_error(), e2)),
          "%s: %s", what, cnc_last_error());
}

static void test_index(void)
{
    machfile_t m;
    double R[9];
    machfile_default(&m);
    /* A/C (A carries C, signs +1). Tool axis t = third row of R. */
    machine_rotation(0, 0, R);
    expect_index(&m, R, 0, 0, "AC: vertical");
    machine_rotation(90 * RAD, 0, R); /* t = +Y: tilt the part's +Y side up, A = -90 */
    expect_index(&m, R, -90, 0, "AC: theta_x 90");
    machine_rotation(-90 * RAD, 0, R); /* t = -Y */
    expect_index(&m, R, 90, 0, "AC: theta_x -90");
    /* t = +X: C brings +X round to +Y (C = -90: the part turns +90 about Z), then A = -90; the
     * mirror solution A = 90, C = 90 costs the same, the first found is kept. */
    machine_rotation(0, -90 * RAD, R);
    expect_index(&m, R, -90, -90, "AC: theta_y -90");
    machine_rotation(0, -45 * RAD, R);
    expect_index(&m, R, -45, -90, "AC: theta_y -45");
    machine_rotation(0, 120 * RAD, R); /* at the end of A's travel: reached */
    expect_index(&m, R, -120, 90, "AC: theta_y 120");
    /* past it, and the bottom face: refused, naming the machine's letters and limits */
    machine_rotation(0, 125 * RAD, R);
    expect_refused(&m, R, "needs A=-125.000 C=90.000",
                   "outside generic-trunnion-AC's limits (A -120..120, C -360..360)", "AC: 125");
    machine_rotation(180 * RAD, 0, R);
    expect_refused(&m, R, "C=0.000, outside generic-trunnion-AC's limits", "A=", "AC: bottom");
    m.lim[MF_A][0] = -30, m.lim[MF_A][1] = 30;
    machine_rotation(90 * RAD, 0, R);
    expect_refused(&m, R, "needs A=-90.000 C=0.000", "(A -30..30, C -360..360)", "AC: A ±30");

    /* C carries A: C turns about the spindle and cannot tilt, so A alone must. */
    parse_or_fail("order CA\n", &m);
    machine_rotation(90 * RAD, 0, R);
    expect_index(&m, R, -90, 0, "CA: theta_x 90");
    machine_rotation(0, -90 * RAD, R);
    expect_refused(&m, R, "which generic-trunnion-AC cannot reach at any A, C angles", NULL,
                   "CA: theta_y -90");

    /* A/B tilt-tilt (posts/trunnion-ab.machine): the former closed forms. */
    CHECK(machfile_read("posts/trunnion-ab.machine", &m) == 0, "%s", cnc_last_error());
    machine_rotation(90 * RAD, 0, R);
    expect_index(&m, R, -90, 0, "AB: theta_x 90");
    machine_rotation(0, -90 * RAD, R);
    expect_index(&m, R, 0, 90, "AB: theta_y -90");
    machine_rotation(0, 180 * RAD, R); /* upside down: B = ±180 is past B's travel now */
    expect_refused(&m, R, "B=", "(A -120..120, B -120..120)", "AB: bottom");
    /* order BA is the plan's own convention: A = -theta_x, B = -theta_y (a_sign -1: A = +θx) */
    parse_or_fail("axes XYZAB\norder BA\na_sign -1\n", &m);
    machine_rotation(30 * RAD, 20 * RAD, R);
    expect_index(&m, R, 30, -20, "BA");

    /* B/C swivel (posts/trunnion-bc.machine, B -30..120, C continuous). */
    CHECK(machfile_read("posts/trunnion-bc.machine", &m) == 0, "%s", cnc_last_error());
    machine_rotation(0, -90 * RAD, R); /* t = +X: B = 90 tilts it up */
    expect_index(&m, R, 90, 0, "BC: +X");
    machine_rotation(0, 90 * RAD, R); /* t = -X: B = -90 is past -30, so C turns it round */
    expect_index(&m, R, 90, -180, "BC: -X");
    machine_rotation(90 * RAD, 0, R); /* t = +Y: C = 90 brings +Y round to +X */
    expect_index(&m, R, 90, 90, "BC: +Y");
    machine_rotation(0, -20 * RAD, R); /* small tilts either way are reached with C at 0 */
    expect_index(&m, R, 20, 0, "BC: +X 20");
    machine_rotation(0, 20 * RAD, R);
    expect_index(&m, R, -20, 0, "BC: -X 20");
    machine_rotation(0, 150 * RAD, R);
    expect_refused(&m, R, "needs B=", "(B -30..120, C continuous)", "BC: 150");
    parse_or_fail("axes XYZBC\norder CB\n", &m); /* C carries B: B alone tilts, about Y */
    machine_rotation(0, -90 * RAD, R);
    expect_index(&m, R, 90, 0, "CB: +X");
    machine_rotation(90 * RAD, 0, R);
    expect_refused(&m, R, "cannot reach at any B, C angles", NULL, "CB: +Y");

    /* 4-axis machines. */
    parse_or_fail("axes XYZA\n", &m);
    machine_rotation(-60 * RAD, 0, R);
    expect_index(&m, R, 60, 0, "XYZA: theta_x -60");
    machine_rotation(0, -90 * RAD, R);
    expect_refused(&m, R, "needs A=0.000 B=90.000", "(A -120..120, B missing)", "XYZA: +X");
    parse_or_fail("axes XYZB\n", &m);
    machine_rotation(0, -30 * RAD, R);
    expect_index(&m, R, 0, 30, "XYZB: theta_y -30");
    parse_or_fail("axes XYZC\n", &m);
    const double Rz[9] = {cos(0.5), -sin(0.5), 0, sin(0.5), cos(0.5), 0, 0, 0, 1};
    expect_index(&m, Rz, 0, 0, "XYZC: a turn about the tool axis is phi, C stays 0");
    machine_rotation(10 * RAD, 0, R);
    expect_refused(&m, R, "A missing", NULL, "XYZC: any tilt");
    parse_or_fail("axes XYZ\n", &m);
    machine_rotation(0, 0, R);
    expect_index(&m, R, 0, 0, "XYZ: vertical");
}

/* table_rotation equals the test's own matrices on every machine kind. */
static const char *machines[] = {
    "",                                              /* the default A/C */
    "order CA\n",                                    /* C carries A */
    "axes XYZAC\na_limits -30 110\nc_sign -1\nc_limits continuous\n",
    "axes XYZAB\nb_limits -120 120\n",               /* posts/trunnion-ab.machine */
    "axes XYZAB\norder BA\na_sign -1\nb_limits -90 90\n",
    "axes XYZBC\nb_limits -30 120\nc_limits continuous\n", /* posts/trunnion-bc.machine */
    "axes XYZBC\norder CB\nb_sign -1\nc_limits -200 100\n",
    "axes XYZA\n",
    "axes XYZB\nb_limits -45 90\n",
    "axes XYZC\n",
};
enum { N_MACHINES = sizeof machines / sizeof machines[0] };

static void test_table_rotation(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 11);
    double worst = 0;
    for (int mi = 0; mi < N_MACHINES; mi++) {
        machfile_t m;
        parse_or_fail(machines[mi], &m);
        for (int it = 0; it < 200; it++) {
            double s0 = cnc_rng_range(&rng, -400, 400), s1 = cnc_rng_range(&rng, -400, 400);
            double A[9], B[9];
            machfile_table_rotation(&m, s0, s1, A);
            ref_table(&m, s0, s1, B);
            for (int i = 0; i < 9; i++)
                worst = fmax(worst, fabs(A[i] - B[i]));
        }
    }
    CHECK(worst < 1e-12, "machfile_table_rotation vs the test's matrices: %.3g", worst);
}

/* The property: machfile_reachable is exact. Directions are drawn uniformly on the sphere and,
 * as often, as the tool axis of random in-limit angles (so that 4-axis machines, whose reach is a
 * curve, get reachable ones too). */
static void test_reachable_property(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 2024);
    int total_yes = 0, total_no = 0, near_edge = 0;
    double worst_fwd = 0, worst_lim = 0, closest_no = INFINITY;
    for (int mi = 0; mi < N_MACHINES; mi++) {
        machfile_t m;
        parse_or_fail(machines[mi], &m);
        int yes = 0, no = 0;
        for (int it = 0; it < 600; it++) {
            double d[3], ab[2];
            if (it & 1) {
                unit_random(&rng, d);
            } else {
                double s[2];
                for (int k = 0; k < 2; k++) {
                    double r[2];
                    search_range(&m, k, r);
                    s[k] = cnc_rng_range(&rng, r[0], r[1]);
                }
                double Rt[9];
                ref_table(&m, s[0], s[1], Rt);
                d[0] = Rt[6], d[1] = Rt[7], d[2] = Rt[8]; /* Rtᵀ e_z */
            }
            int r = machfile_reachable(&m, d, ab);
            if (r) {
                yes++;
                for (int k = 0; k < 2; k++) {
                    const double *l = m.lim[MF_A + k];
                    worst_lim = fmax(worst_lim, fmax(l[0] - ab[k], ab[k] - l[1]));
                }
                worst_fwd = fmax(worst_fwd, miss(&m, d, ab[0], ab[1]));
                /* the same angles as the solver's for a plan rotation with this tool axis */
                double R[9], e[3] = {1, 0, 0}, u[3], w[3], ab2[2], phi;
                if (fabs(d[0]) > 0.9)
                    e[0] = 0, e[1] = 1;
                u[0] = e[1] * d[2] - e[2] * d[1], u[1] = e[2] * d[0] - e[0] * d[2],
                u[2] = e[0] * d[1] - e[1] * d[0];
                double un = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
                for (int i = 0; i < 3; i++)
                    u[i] /= un;
                w[0] = d[1] * u[2] - d[2] * u[1], w[1] = d[2] * u[0] - d[0] * u[2],
                w[2] = d[0] * u[1] - d[1] * u[0];
                memcpy(R, u, sizeof u), memcpy(R + 3, w, sizeof w), memcpy(R + 6, d, sizeof u);
                CHECK(machfile_solve_index(&m, R, ab2, &phi) == 0 &&
                          fabs(ab2[0] - ab[0]) < 1e-9 && fabs(ab2[1] - ab[1]) < 1e-9,
                      "machine %d: solve_index agrees with reachable: %s", mi, cnc_last_error());
            } else {
                no++;
                double b = brute_min(&m, d);
                closest_no = fmin(closest_no, b);
                if (b < 1 * RAD)
                    near_edge++;
                CHECK(b > 1e-6, "machine %d: reachable 0 for (%.6f %.6f %.6f), but a search "
                                "over the limits gets within %.3g rad",
                      mi, d[0], d[1], d[2], b);
            }
        }
        CHECK(yes >= 300, "machine %d: %d reachable", mi, yes); /* at least the forward ones */
        total_yes += yes, total_no += no;
    }
    CHECK(worst_fwd < 1e-9, "reachable angles bring d onto +Z: worst miss %.3g rad", worst_fwd);
    CHECK(worst_lim <= 0, "reachable angles within the limits: worst excess %.3g deg", worst_lim);
    CHECK(total_no > 1000 && near_edge > 10, "%d refused (%d within 1 deg of reach)", total_no,
          near_edge);
    printf("reachable: %d yes, %d no (%d within 1 deg of reach, closest %.3g rad), worst miss "
           "%.3g rad\n",
           total_yes, total_no, near_edge, closest_no, worst_fwd);
}

/* Near the poles and the ends of travel, where the closed forms lose precision or tie. */
static void test_reachable_edges(void)
{
    machfile_t m;
    machfile_default(&m);
    double ab[2];
    const double up[3] = {0, 0, 1}, down[3] = {0, 0, -1};
    CHECK(machfile_reachable(&m, up, ab) == 1 && ab[0] == 0 && ab[1] == 0, "up: %g %g", ab[0],
          ab[1]);
    CHECK(machfile_reachable(&m, down, ab) == 0, "down");
    const double zero[3] = {0, 0, 0};
    CHECK(machfile_reachable(&m, zero, ab) == 0, "zero vector");
    double worst = 0;
    for (int e = 4; e <= 15; e++) {
        double eps = pow(10, -e);
        const double d[4][3] = {{eps, 0, 1}, {0, -eps, 1}, {eps, eps, -1}, {1, 0, eps}};
        for (int i = 0; i < 4; i++) {
            int r = machfile_reachable(&m, d[i], ab);
            CHECK(r == (i != 2), "near pole %d, eps %g: %d", i, eps, r);
            if (r) {
                double n = sqrt(d[i][0] * d[i][0] + d[i][1] * d[i][1] + d[i][2] * d[i][2]);
                double u[3] = {d[i][0] / n, d[i][1] / n, d[i][2] / n};
                worst = fmax(worst, miss(&m, u, ab[0], ab[1]));
            }
        }
    }
    CHECK(worst < 1e-9, "near the poles: worst miss %.3g", worst);
    /* exactly at the end of A's travel: a tilt of 120° about X */
    double d120[3] = {0, sin(120 * RAD), cos(120 * RAD)};
    CHECK(machfile_reachable(&m, d120, ab) == 1 && fabs(ab[0] + 120) < 1e-9 && ab[0] >= -120 &&
              fabs(ab[1]) < 1e-9,
          "A at -120: %g %g", ab[0], ab[1]);
}

static void test_setup_for(void)
{
    machfile_t m;
    machfile_default(&m);
    static const double dirs[6][3] = {{0, 0, 1}, {1, 0, 0}, {-1, 0, 0},
                                      {0, 1, 0}, {0, -1, 0}, {0, 0, -1}};
    for (int i = 0; i < 5; i++)
        CHECK(machfile_setup_for(&m, dirs[i]) == 1, "default: direction %d in set-up 1", i);
    CHECK(machfile_setup_for(&m, dirs[5]) == 2, "default: the bottom face goes to set-up 2");
    /* 130° from up: past A's 120 in set-up 1, 50° after the flip */
    double d130[3] = {sin(130 * RAD), 0, cos(130 * RAD)};
    CHECK(machfile_setup_for(&m, d130) == 2, "default: 130 deg → set-up 2");
    double d100[3] = {0, sin(100 * RAD), cos(100 * RAD)};
    CHECK(machfile_setup_for(&m, d100) == 1, "default: an undercut at 100 deg → set-up 1");
    CHECK(machfile_read("posts/trunnion-ab.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(machfile_setup_for(&m, dirs[5]) == 2 && machfile_setup_for(&m, dirs[1]) == 1,
          "trunnion-ab: bottom in set-up 2, +X in 1");
    CHECK(machfile_read("posts/trunnion-bc.machine", &m) == 0, "%s", cnc_last_error());
    CHECK(machfile_setup_for(&m, dirs[5]) == 2 && machfile_setup_for(&m, dirs[2]) == 1,
          "trunnion-bc: bottom in set-up 2 (flip about Y), -X in 1");
    /* A 3-axis machine: only the top, then (after the flip) the bottom; the sides never. */
    parse_or_fail("axes XYZ\n", &m);
    CHECK(machfile_setup_for(&m, dirs[0]) == 1 && machfile_setup_for(&m, dirs[5]) == 2 &&
              machfile_setup_for(&m, dirs[1]) == 0,
          "XYZ: top 1, bottom 2, side 0");
    /* The flip is 180° about the part's X (flip_axis X) or Y; the set-up rotation is proper. */
    double Rs[9], d[3];
    machfile_default(&m);
    machfile_setup_rotation(&m, 2, Rs);
    apply(Rs, dirs[3], d);
    CHECK(d[1] == -1 && d[2] == 0, "flip about X turns +Y to -Y");
    m.flip_axis = 1;
    machfile_setup_rotation(&m, 2, Rs);
    apply(Rs, dirs[1], d);
    CHECK(d[0] == -1 && d[2] == 0, "flip about Y turns +X to -X");
}

/* The vise's grip: grip_depth on a stock at least twice as high, half of a thinner one; the
 * floor and the jaws' top follow it; nothing is gripped on a plate. */
static void test_grip(void)
{
    machfile_t m;
    machfile_default(&m);
    const double thick[3] = {30, 20, 10}, thin[3] = {50, 50, 2.4};
    CHECK_NEAR(machfile_grip(&m, thick), 5, 1e-12, "20 mm stock: the 5 mm grip");
    CHECK_NEAR(machfile_grip(&m, thin), 2.4, 1e-12, "4.8 mm plate: its bottom 2.4 mm");
    CHECK_NEAR(machfile_floor_z(&m, thin), 0, 1e-12, "thin plate: floor at its middle");
    mf_solid_t sol[MF_MAX_SOLIDS];
    int n = machfile_keepout(&m, thin, sol), jaws = 0;
    for (int i = 0; i < n; i++)
        if (strstr(sol[i].name, "jaw")) {
            jaws++;
            CHECK_NEAR(sol[i].hi[2], 0, 1e-12, "a jaw's top is the grip above the bottom");
        }
    CHECK(jaws == 2, "two jaws (%d)", jaws);
    m.fix.kind = MF_FIX_PLATE;
    CHECK_NEAR(machfile_grip(&m, thin), 0, 0, "a plate grips nothing");
}

/* The index clearance holds everything that turns with the table and stands over it: for every
 * A, C on a 10-degree grid within the limits, every corner of the stock, the jaws and the vise
 * body stays below it. The known answer: a 60 x 40 x 20 stock's own sphere about its centre is
 * sqrt(30^2 + 20^2 + 10^2) = 37.4 mm, but A-90 stands the +Y jaw's outer face (20 + 25 mm from
 * the centre) straight up, 45 mm above the pivot: the clearance must be above that. */
static void test_index_height(void)
{
    machfile_t m;
    machfile_default(&m);
    const double stock[3] = {60, 40, 20}, wz[3] = {0, 0, 0}, half[3] = {30, 20, 10};
    workcell_frame_t f;
    CHECK(workcell_frame_init(&f, &m, stock, wz) == 0, "%s", cnc_last_error());
    const double zi = workcell_index_height(&f, &m), pivot_z = -10;
    CHECK(zi > pivot_z + 45 + m.clearance_mm - 1e-9, "index clearance Z%.3f under the jaw turned "
          "up at A-90 (Z%.3f)", zi, pivot_z + 45);
    mf_solid_t s[MF_MAX_SOLIDS];
    const int n = machfile_keepout(&m, half, s);
    int worst_ok = 1;
    double worst = -INFINITY;
    for (int ia = -12; ia <= 12; ia++)
        for (int ic = -18; ic <= 18; ic++) {
            double Rt[9];
            machfile_table_rotation(&m, 10.0 * ia, 10.0 * ic, Rt);
            for (int i = -1; i < n; i++) {
                if (i >= 0 && s[i].what != MF_KEEP_FIXTURE)
                    continue;
                for (int k = 0; k < 8; k++) {
                    double x[3], w[3];
                    for (int a = 0; a < 3; a++)
                        x[a] = i < 0 ? ((k >> a) & 1 ? half[a] : -half[a])
                                     : ((k >> a) & 1 ? s[i].hi[a] : s[i].lo[a]);
                    workcell_frame_place(&f, Rt, x, w);
                    worst = fmax(worst, w[2]);
                    if (w[2] > zi - m.clearance_mm + 1e-9)
                        worst_ok = 0;
                }
            }
        }
    CHECK(worst_ok, "a corner reaches Z%.3f above the index clearance Z%.3f less its margin",
          worst, zi);
}

int main(void)
{
    test_grip();
    test_files();
    test_parse();
    test_index();
    test_index_height();
    test_table_rotation();
    test_reachable_property();
    test_reachable_edges();
    test_setup_for();
    return test_report("test_machfile");
}
