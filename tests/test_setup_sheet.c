/* test_setup_sheet.c — the set-up sheet's minimum stick-out and the drills' tip allowance
 * (docs/posts.md "Set-up sheet", docs/tools.md "Drills"), on hand-written plans whose answers
 * are known in closed form:
 *  - a 6 mm mill cutting 6 mm below the stock's top needs a stick-out of 6 + 2 mm (the default
 *    machine's rapid clearance); with 10 mm it is "above the stock", with 7 mm the sheet flags
 *    it 1 mm short;
 *  - a blind hole whose full diameter reaches d = 8 mm below the top, drilled with a 6 mm 118°
 *    drill, posts Z = -(d + 3 / tan 59°) = -9.803 (three decimals of -9.8026);
 *  - a through hole (the plan's depth at the stock's bottom) is not drilled deeper than the
 *    stock's bottom on a plate, and the sheet says the allowance was clamped; a hole whose full
 *    diameter ends 1 mm above the bottom gets 1 mm of tip; in a vise the floor is the jaws' top,
 *    and a plan already below it is left as planned and flagged. */
#include "post/canon.h"
#include "post/post.h"
#include "plan/plan.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "testlib.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Stock 60 x 40 x 20 mm centred on the part centre (so the stock's top is 10 mm above it, and
 * the work zero, at the top centre, 10 mm above the centre): op 0 mills 6 mm below the top,
 * op 1 drills the full diameter to 8 mm below the top, op 2 to the stock's bottom, op 3 to
 * 1 mm above it. */
static const char *plan_text =
    "{\n"
    "  \"format\": \"cncnet-plan\", \"version\": 1,\n"
    "  \"source\": { \"path\": \"hand-written: test_setup_sheet\", \"mm_per_unit\": 1 },\n"
    "  \"normalization\": { \"center_mm\": [0, 0, 0], \"scale_per_mm\": 0.01 },\n"
    "  \"stock\": { \"size_mm\": [60, 40, 20], \"allowance_mm\": 0 },\n"
    "  \"tools\": { \"milling_radii_mm\": [3], \"drilling_radii_mm\": [3] },\n"
    "  \"operations\": [\n"
    "    { \"type\": \"mill\", \"rotation\": { \"theta_x\": 0, \"theta_y\": 0 },\n"
    "      \"radius_mm\": 3, \"depth_mm\": 4, \"path_mm\": [[-20, 0], [20, 0]] },\n"
    "    { \"type\": \"drill\", \"rotation\": { \"theta_x\": 0, \"theta_y\": 0 },\n"
    "      \"radius_mm\": 3, \"depth_mm\": 2, \"point_mm\": [-15, 10] },\n"
    "    { \"type\": \"drill\", \"rotation\": { \"theta_x\": 0, \"theta_y\": 0 },\n"
    "      \"radius_mm\": 3, \"depth_mm\": -10, \"point_mm\": [0, 10] },\n"
    "    { \"type\": \"drill\", \"rotation\": { \"theta_x\": 0, \"theta_y\": 0 },\n"
    "      \"radius_mm\": 3, \"depth_mm\": -9, \"point_mm\": [15, 10] }\n"
    "  ]\n"
    "}\n";

/* T1: 6 mm mill, gauge 80 in a 70 mm ER16: stick-out 10. T2: 6 mm 118° drill, stick-out 50. */
static const char *lib_ok =
    " 1 mill  6 80  3 2 800 250 12000 flute=9 holder=ER16 6mm end mill\n"
    " 2 drill 6 120 2 6 150 150 3000  flute=40 holder=ER16 point=118 6mm drill\n";
/* The same with a 7 mm stick-out mill (gauge 77). */
static const char *lib_short =
    " 1 mill  6 77  3 2 800 250 12000 flute=6 holder=ER16 6mm end mill\n"
    " 2 drill 6 120 2 6 150 150 3000  flute=40 holder=ER16 point=118 6mm drill\n";

static int read_plan(plan_t *p)
{
    char path[] = "/tmp/cncnet-sheet-plan-XXXXXX";
    int fd = mkstemp(path);
    if (fd < 0)
        return -1;
    FILE *f = fdopen(fd, "w");
    if (!f) {
        close(fd);
        unlink(path);
        return -1;
    }
    fputs(plan_text, f);
    fclose(f);
    int rc = plan_read(path, p);
    unlink(path);
    return rc;
}

/* The bottom Z of the canned drill cycle of plan operation op, or NAN. */
static double drill_z(const canon_prog_t *p, int op)
{
    for (int i = 0; i < p->n; i++)
        if (p->m[i].kind == CANON_DRILL && p->m[i].op == op)
            return p->m[i].p[2];
    return NAN;
}

/* The table row of tool `t` in a set-up sheet ("| T1 | ... |"), copied into row. */
static int tool_row(const char *sheet, int t, char *row, size_t n)
{
    char key[16];
    snprintf(key, sizeof key, "| T%d |", t);
    const char *r = sheet ? strstr(sheet, key) : NULL;
    if (!r)
        return 0;
    const char *e = strchr(r, '\n');
    size_t len = e ? (size_t)(e - r) : strlen(r);
    if (len >= n)
        len = n - 1;
    memcpy(row, r, len);
    row[len] = 0;
    return 1;
}

/* The operations-table row of plan operation `op` ("| k | op | ..."), copied into row. */
static int op_row(const char *sheet, int op, char *row, size_t n)
{
    const char *c = sheet ? strstr(sheet, "### Operations") : NULL;
    while (c && (c = strstr(c, "\n| ")) != NULL) {
        c++;
        int k, o;
        if (sscanf(c, "| %d | %d |", &k, &o) == 2 && o == op) {
            const char *e = strchr(c, '\n');
            size_t len = e ? (size_t)(e - c) : strlen(c);
            if (len >= n)
                len = n - 1;
            memcpy(row, c, len);
            row[len] = 0;
            return 1;
        }
    }
    return 0;
}

static int build(const plan_t *plan, const char *lib_text, const machfile_t *m,
                 canon_prog_t *p, post_buf_t *sheet)
{
    tool_lib_t lib;
    if (tools_parse(lib_text, "sheet.tools", &lib) < 0)
        return -1;
    canon_opts_t o;
    canon_opts_default(&o);
    int rc = canon_build(plan, &lib, m, &o, p);
    tools_free(&lib);
    if (rc < 0)
        return rc;
    post_writer_t w = {post_buf_write, sheet};
    return post_setup_sheet(p, plan, m, NULL, &w);
}

static void test_plate(const plan_t *plan)
{
    machfile_t m;
    machfile_default(&m);
    m.fix.kind = MF_FIX_PLATE; /* the floor is the stock's bottom, Z-20 */
    canon_prog_t p;
    post_buf_t b = {0};
    CHECK(build(plan, lib_ok, &m, &p, &b) == 0, "%s", cnc_last_error());
    const double tip = 3 / tan(59 * M_PI / 180); /* 1.80252 */
    CHECK(fabs(tip - 1.80258) < 1e-5, "tip %.6f", tip);
    /* blind: full diameter 8 mm down, the tip 1.802 below */
    CHECK_NEAR(drill_z(&p, 1), -(8 + tip), 1e-9, "blind hole Z");
    CHECK(p.ops[1].clamped == 0, "blind: not clamped");
    CHECK_NEAR(p.ops[1].tip_mm, tip, 1e-9, "blind: tip allowance");
    /* through: the plan is at the bottom already, no allowance */
    CHECK_NEAR(drill_z(&p, 2), -20, 1e-9, "through hole Z at the stock's bottom");
    CHECK(p.ops[2].clamped == 1 && fabs(p.ops[2].tip_mm) < 1e-9, "through: clamped, tip %.3f",
          p.ops[2].tip_mm);
    /* 1 mm above the bottom: 1 mm of the tip, then the bottom */
    CHECK_NEAR(drill_z(&p, 3), -20, 1e-9, "nearly through: Z at the bottom");
    CHECK(p.ops[3].clamped == 1 && fabs(p.ops[3].tip_mm - 1) < 1e-9, "nearly through: tip %.3f",
          p.ops[3].tip_mm);
    /* the program: the linuxcnc cycles at those depths (G83: deeper than 3 diameters) */
    post_dialect_t d;
    CHECK(post_dialect_find("linuxcnc", "posts", &d) == 0, "%s", cnc_last_error());
    post_info_t info = {"sheet", m.name, "sheet.tools", 0};
    post_buf_t g = {0};
    post_writer_t w = {post_buf_write, &g};
    CHECK(post_emit(&d, &p, plan, &info, &w) == 0, "%s", cnc_last_error());
    CHECK(g.data && strstr(g.data, "G98 G81 X-15.000 Y10.000 Z-9.803 R2.000 F150"),
          "blind G81 at Z-9.803 (8 + 1.8025):\n%s", g.data ? g.data : "");
    CHECK(g.data && strstr(g.data, "G98 G83 X0.000 Y10.000 Z-20.000 R2.000 Q6.000 F150"),
          "through G83 at Z-20");
    CHECK(g.data && strstr(g.data, "(OP 2 DRILL T2 D6.000 Z-20.000 TIP0.000 CLAMPED"),
          "through: the comment says clamped");
    post_buf_free(&g);

    /* the sheet: T1 needs 6 + 2, has 10; T2 goes 20 below the top, needs 22, has 50 */
    char row[512];
    CHECK(b.data && tool_row(b.data, 1, row, sizeof row) &&
              strstr(row, "| 10.000 | 8.000 | 9.000 | 6.000 | above the stock |"),
          "T1 row: %s", b.data ? row : "(no sheet)");
    CHECK(b.data && tool_row(b.data, 2, row, sizeof row) &&
              strstr(row, "| 50.000 | 22.000 | 40.000 | 20.000 | above the stock |"),
          "T2 row: %s", b.data ? row : "(no sheet)");
    CHECK(b.data && strstr(b.data, "+ 2.000 mm (the machine's rapid clearance)"), "margin stated");
    CHECK(b.data && op_row(b.data, 1, row, sizeof row) &&
              strstr(row, "| 9.803 | full diameter to 8.000, tip 1.803 below it |"),
          "op 1 row: %s", row);
    CHECK(b.data && op_row(b.data, 2, row, sizeof row) &&
              strstr(row, "| 20.000 | full diameter to 20.000, tip 0.000 below it; **tip "
                          "allowance clamped at the stock's bottom / fixture top** |"),
          "op 2 row: %s", row);
    post_buf_free(&b);
    canon_free(&p);

    /* a 7 mm stick-out mill: 1 mm short of the 8 it needs */
    CHECK(build(plan, lib_short, &m, &p, &b) == 0, "%s", cnc_last_error());
    CHECK(b.data && tool_row(b.data, 1, row, sizeof row) &&
              strstr(row, "| 7.000 | 8.000 |") &&
              strstr(row, "**below the stock top: in cleared room only** (1.000 mm short"),
          "short T1 row: %s", b.data ? row : "(no sheet)");
    post_buf_free(&b);
    canon_free(&p);
}

static void test_vise(const plan_t *plan)
{
    machfile_t m;
    machfile_default(&m); /* a vise gripping the bottom 5 mm: the floor at Z-15 */
    CHECK(m.fix.kind == MF_FIX_VISE && fabs(m.fix.grip_depth - 5) < 1e-12, "default vise");
    canon_prog_t p;
    post_buf_t b = {0};
    CHECK(build(plan, lib_ok, &m, &p, &b) == 0, "%s", cnc_last_error());
    CHECK_NEAR(drill_z(&p, 1), -(8 + 3 / tan(59 * M_PI / 180)), 1e-9, "vise: blind hole Z");
    /* the plan drills to Z-20, below the jaws' top: left as planned (the simulator reports
     * below-fixture), and said so */
    CHECK_NEAR(drill_z(&p, 2), -20, 1e-9, "vise: through hole as planned");
    CHECK(p.ops[2].clamped == 2, "vise: below the floor flagged (%d)", p.ops[2].clamped);
    char row[512];
    CHECK(b.data && op_row(b.data, 2, row, sizeof row) &&
              strstr(row, "**the plan's depth is below the stock's bottom / fixture top**"),
          "vise: op 2 row: %s", row);
    post_buf_free(&b);
    canon_free(&p);
}

int main(void)
{
    plan_t plan;
    CHECK(read_plan(&plan) == 0, "plan: %s", cnc_last_error());
    if (plan.n_ops == 4) {
        test_plate(&plan);
        test_vise(&plan);
    }
    plan_free(&plan);
    return test_report("test_setup_sheet");
}
