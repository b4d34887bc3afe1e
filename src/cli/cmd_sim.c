/* cmd_sim.c — `cncnet sim PROGRAM`: the dry-run simulator (sim.h) on a G-code program read by
 * our interpreter (gcode.h): what it cut, what it hit and how long it took. */
#include "post/canon.h"
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "sim/gcode.h"
#include "workcell/workcell.h"
#include "mesh/mesh.h"
#include "metrics/metrics.h"
#include "plan/plan.h"
#include "sim/sim.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *help =
    "usage: cncnet sim PROGRAM [--plan PLAN | --stock X,Y,Z] [--target PART] [--machine FILE]\n"
    "                  [--tools FILE] [-o MACHINED] [--json] [options]\n\n"
    "Machines a G-code program virtually on a 3+2 machine (an A/C, A/B or B/C table with the\n"
    "stock in a vise; the cut is simulated in every table orientation and set-up) and reports\n"
    "what it cut, what it hit (holder, shank, vise, table, limits) and how long it took. See\n"
    "docs/sim.md.\n\n"
    "options:\n"
    "  --plan FILE        take the stock (and its placement) from a plan, and compare the result\n"
    "                     with the plan's own predicted part (iou_vs_plan)\n"
    "  --stock X,Y,Z      a stock box in mm, its top centre at the work zero (G54) at A = B = 0\n"
    "  --origin X,Y,Z     the work zero relative to the stock's top centre, mm (default 0,0,0)\n"
    "  --target FILE      the part the program should make (mesh; with --plan in the plan's\n"
    "                     source placement, with --stock in the work frame at A = B = 0):\n"
    "                     gouges, over-cut, material left, IoU/F1/CD/NC\n"
    "  --units U          the target's units: mm (default), cm, m or in\n"
    "  --machine FILE     machine file (kinematics, limits, rapid rates, tool-change and index\n"
    "                     times, workholding; default: the built-in machine =\n"
    "                     posts/default.machine)\n"
    "  --fixture KIND     the workholding, overriding the machine file's: vise (default),\n"
    "                     plate or none (the stock floats: no fixture checks)\n"
    "  --tools FILE       tool library (default: the tool list in the program's comments, as\n"
    "                     our post writes it: (T5 mill D6.000 L55.000 ...))\n"
    "  -o, --output FILE  write the machined part as a mesh (.stl .obj .off .ply; atomic)\n"
    "  --res N            cells along the stock's longest side (8..1016, default 256)\n"
    "  --allow CODES      comma-separated codes to ignore with a warning instead of refusing\n"
    "                     the program (e.g. M7,M48)\n"
    "  --motion FILE      write the motion as LinuxCNC's rs274 prints it, in program units\n"
    "                     (TRAVERSE/FEED x y z a b, ARC e1 e2 c1 c2 rot axis a b; for tests)\n"
    "  --gouge-tol MM     count a cut into the target as a gouge only deeper than MM below its\n"
    "                     surface (default: just over one cell, so the target's own surface\n"
    "                     sampling is no gouge)\n"
    "  --max-findings N   findings listed per kind (default 20; the rest are counted)\n"
    "  --json             print one JSON object instead of the summary (keys: iou_vs_plan,\n"
    "                     iou_vs_plan_grid, iou_vs_target, f1_vs_target, cd_vs_target,\n"
    "                     nc_vs_target, max_overcut_mm, max_material_left_mm, gouge_mm3,\n"
    "                     removed_mm3, cycle_time_s, tools, findings, ...)\n"
    "  --quiet            print nothing but errors\n\n"
    "exit status: 0 no error-level finding, 1 error-level findings (crashes and collisions,\n"
    "gouges, limits, ...), 2 unreadable program or bad option, 3 I/O failure.\n";

static int parse_vec3(const char *s, const char *what, double v[3])
{
    char extra;
    if (sscanf(s, "%lf,%lf,%lf%c", &v[0], &v[1], &v[2], &extra) != 3 || !isfinite(v[0]) ||
        !isfinite(v[1]) || !isfinite(v[2]))
        return cnc_error_set(CNC_EINVAL, "%s must be X,Y,Z in mm, got '%s'", what, s);
    return 0;
}

static const char *level_name(gc_level_t l)
{
    return l == GC_NOTE_ERROR ? "error" : (l == GC_NOTE_WARNING ? "warning" : "info");
}

static void add_vec(cJSON *o, const char *k, const double *v)
{
    cJSON *a = cJSON_AddArrayToObject(o, k);
    for (int i = 0; i < 3; i++)
        cJSON_AddItemToArray(a, cJSON_CreateNumber(round(v[i] * 1e4) / 1e4));
}

static void add_num(cJSON *o, const char *k, int have, double v)
{
    if (have && isfinite(v))
        cJSON_AddNumberToObject(o, k, v);
    else
        cJSON_AddNullToObject(o, k);
}

int cmd_sim(int argc, char **argv)
{
    const char *cmd = "sim";
    const char *prog_path = NULL, *plan_path = NULL, *stock_s = NULL, *origin_s = NULL;
    const char *target_path = NULL, *units_s = NULL, *machine_path = NULL, *tools_path = NULL;
    const char *out_path = NULL, *motion_path = NULL, *allow = NULL, *gouge_s = NULL;
    const char *fixture_s = NULL;
    int json = 0, quiet = 0;
    long res = 256, maxf = 20;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        }
#define VAL(var)                                                                                 \
    do {                                                                                         \
        if (!((var) = cli_value(cmd, argc, argv, &i)))                                           \
            return 2;                                                                            \
    } while (0)
        if (strcmp(a, "--plan") == 0) VAL(plan_path);
        else if (strcmp(a, "--stock") == 0) VAL(stock_s);
        else if (strcmp(a, "--origin") == 0) VAL(origin_s);
        else if (strcmp(a, "--target") == 0) VAL(target_path);
        else if (strcmp(a, "--units") == 0) VAL(units_s);
        else if (strcmp(a, "--machine") == 0) VAL(machine_path);
        else if (strcmp(a, "--tools") == 0) VAL(tools_path);
        else if (strcmp(a, "--fixture") == 0) VAL(fixture_s);
        else if (strcmp(a, "-o") == 0 || strcmp(a, "--output") == 0) VAL(out_path);
        else if (strcmp(a, "--motion") == 0) VAL(motion_path);
        else if (strcmp(a, "--allow") == 0) VAL(allow);
        else if (strcmp(a, "--gouge-tol") == 0) VAL(gouge_s);
        else if (strcmp(a, "--res") == 0) {
            const char *v;
            VAL(v);
            int r = cnc_parse_res(v, &res);
            if (r < 0)
                return cli_fail(cmd, r); /* the message every command gives for --res */
        } else if (strcmp(a, "--max-findings") == 0) {
            const char *v;
            VAL(v);
            if (cnc_parse_int(v, "--max-findings", 0, 1000000, &maxf) < 0)
                return cli_usage(cmd, "%s", cnc_last_error());
        } else if (strcmp(a, "--json") == 0) json = 1;
        else if (strcmp(a, "--quiet") == 0) quiet = 1;
        else if (a[0] == '-' && a[1])
            return cli_usage(cmd, "unknown option '%s'", a);
        else if (!prog_path)
            prog_path = a;
        else
            return cli_usage(cmd, "unexpected argument '%s'", a);
#undef VAL
    }
    if (!prog_path)
        return cli_usage(cmd, "no program given");
    if (!plan_path && !stock_s)
        return cli_usage(cmd, "give the stock: --plan PLAN or --stock X,Y,Z");
    if (plan_path && stock_s)
        return cli_usage(cmd, "--plan and --stock both give the stock: use one");

    sim_opts_t so;
    sim_opts_default(&so);
    so.res = (int)res;
    so.max_per_kind = (int)maxf;
    plan_t plan;
    memset(&plan, 0, sizeof plan);
    tool_lib_t lib;
    memset(&lib, 0, sizeof lib);
    mesh_t target = {0}, machined = {0}, plan_mesh = {0};
    gc_prog_t prog;
    memset(&prog, 0, sizeof prog);
    sim_result_t r;
    memset(&r, 0, sizeof r);
    int rc = 0, status = 0;
    double mm_per_unit = 1;
    if (stock_s && (rc = parse_vec3(stock_s, "--stock", so.stock_mm)) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    /* the plan file's bounds (plan.h PLAN_MAX_MM, 1 km): beyond them a number is a unit
     * mistake or garbage, and the grid's cell would be kilometres */
    for (int a = 0; stock_s && a < 3; a++)
        if (!(so.stock_mm[a] > 0 && so.stock_mm[a] <= PLAN_MAX_MM))
            return cli_usage(cmd, "--stock sizes must be positive and at most %g mm, got %.6g",
                             PLAN_MAX_MM, so.stock_mm[a]);
    if (origin_s && (rc = parse_vec3(origin_s, "--origin", so.origin)) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    for (int a = 0; origin_s && a < 3; a++)
        if (!(fabs(so.origin[a]) <= PLAN_MAX_MM))
            return cli_usage(cmd, "--origin must be within %g mm of the stock's top centre, got "
                                  "%.6g", PLAN_MAX_MM, so.origin[a]);
    if (gouge_s && (cnc_parse_double(gouge_s, "--gouge-tol", &so.gouge_tol_mm) < 0 || so.gouge_tol_mm < 0))
        return cli_usage(cmd, "--gouge-tol must be a length >= 0 in mm, got '%s'", gouge_s);
    if (units_s && mesh_units_parse(units_s, &mm_per_unit) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    if (machine_path && (rc = machfile_read(machine_path, &so.mach)) < 0)
        return cli_fail(cmd, rc);
    if (fixture_s) {
        if (strcmp(fixture_s, "vise") == 0)
            so.mach.fix.kind = MF_FIX_VISE;
        else if (strcmp(fixture_s, "plate") == 0)
            so.mach.fix.kind = MF_FIX_PLATE;
        else if (strcmp(fixture_s, "none") == 0)
            so.mach.fix.kind = MF_FIX_NONE;
        else
            return cli_usage(cmd, "--fixture must be vise, plate or none, got '%s'", fixture_s);
    }
    if (tools_path) {
        if ((rc = tools_read(tools_path, &lib)) < 0)
            return cli_fail(cmd, rc);
        so.tools = lib.t;
        so.n_tools = lib.n;
        so.tools_name = tools_path;
    }
    if (plan_path) {
        if ((rc = plan_read(plan_path, &plan)) < 0) {
            status = cli_fail(cmd, rc);
            goto done;
        }
        so.plan = &plan;
    }
    if (target_path) {
        mesh_read_opts_t mo;
        mesh_read_opts_default(&mo);
        mo.mm_per_unit = mm_per_unit;
        if ((rc = mesh_read(target_path, &mo, &target, NULL)) < 0) {
            status = cli_fail(cmd, rc);
            goto done;
        }
    }
    gcode_opts_t go;
    sim_gcode_opts(&so, &go);
    go.allow = allow;
    if (motion_path) {
        /* rs274's frame: the machine zero at the work zero (an empty parameter file) */
        gcode_opts_t g2 = go;
        memset(g2.machine_zero, 0, sizeof g2.machine_zero);
        g2.rs274 = 1;
        gc_prog_t p2;
        rc = gcode_read(prog_path, &g2, &p2);
        if (rc < 0) {
            gcode_free(&p2);
            status = cli_fail(cmd, rc);
            goto done;
        }
        cnc_afile_t af;
        if ((rc = cnc_afile_open(&af, motion_path, "w")) == 0) {
            rc = gcode_write_motion(af.fp, &p2);
            rc = rc < 0 ? (cnc_afile_abort(&af), rc) : cnc_afile_commit(&af);
        }
        gcode_free(&p2);
        if (rc < 0) {
            status = cli_fail(cmd, rc);
            goto done;
        }
    }
    if ((rc = gcode_read(prog_path, &go, &prog)) < 0) {
        status = cli_fail(cmd, rc);
        goto done;
    }
    if ((rc = sim_run(&prog, &so, &r)) < 0) {
        status = cli_fail(cmd, rc);
        goto done;
    }
    sim_target_t tg;
    memset(&tg, 0, sizeof tg);
    metrics_t mt = {0}, mp = {0};
    int have_mt = 0, have_mp = 0, have_grid = 0;
    double iou_grid = NAN;
    if (out_path || target_path || plan_path) {
        if ((rc = sim_mesh(&r, &machined)) < 0) {
            status = cli_fail(cmd, rc);
            goto done;
        }
    }
    if (out_path && (rc = mesh_write(out_path, &machined, 0)) < 0) {
        status = cli_fail(cmd, rc);
        goto done;
    }
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    if (target_path) {
        if ((rc = sim_check_target(&r, &target, &tg)) < 0 ||
            (machined.nt > 0 && (rc = metrics_eval(&target, &machined, &mo, &mt)) < 0)) {
            status = cli_fail(cmd, rc);
            goto done;
        }
        have_mt = machined.nt > 0;
    }
    if (plan_path) {
        if ((rc = sim_iou_vs_plan(&r, &plan, &iou_grid)) < 0 ||
            (rc = plan_carve_mesh(&plan, so.res, &plan_mesh)) < 0) {
            status = cli_fail(cmd, rc);
            goto done;
        }
        have_grid = 1;
        if (plan_mesh.nt > 0 && machined.nt > 0) {
            if ((rc = metrics_eval(&plan_mesh, &machined, &mo, &mp)) < 0) {
                status = cli_fail(cmd, rc);
                goto done;
            }
            have_mp = 1;
        }
    }

    if (json) {
        cJSON *j = cJSON_CreateObject();
        cJSON_AddStringToObject(j, "program", prog_path);
        cJSON_AddNumberToObject(j, "lines", prog.n_lines);
        cJSON_AddNumberToObject(j, "moves", r.n_moves);
        cJSON_AddNumberToObject(j, "res", so.res);
        cJSON_AddNumberToObject(j, "cell_mm", r.h);
        add_num(j, "iou_vs_plan", have_mp, mp.iou);
        add_num(j, "f1_vs_plan", have_mp, mp.f1);
        add_num(j, "cd_vs_plan", have_mp, mp.cd);
        add_num(j, "nc_vs_plan", have_mp, mp.nc);
        add_num(j, "iou_vs_plan_grid", have_grid, iou_grid);
        char hx[16];
        if (plan_path) {
            snprintf(hx, sizeof hx, "%08x", (unsigned)canon_plan_crc32(&plan));
            cJSON_AddStringToObject(j, "plan_crc32", hx);
        } else
            cJSON_AddNullToObject(j, "plan_crc32");
        if (prog.plan_crc_line > 0) {
            snprintf(hx, sizeof hx, "%08x", (unsigned)prog.plan_crc);
            cJSON_AddStringToObject(j, "program_plan_crc32", hx);
        } else
            cJSON_AddNullToObject(j, "program_plan_crc32");
        add_num(j, "iou_vs_target", have_mt, mt.iou);
        add_num(j, "f1_vs_target", have_mt, mt.f1);
        add_num(j, "cd_vs_target", have_mt, mt.cd);
        add_num(j, "nc_vs_target", have_mt, mt.nc);
        add_num(j, "max_overcut_mm", target_path != NULL, tg.max_overcut_mm);
        if (target_path)
            add_vec(j, "max_overcut_at", tg.overcut_pos);
        add_num(j, "max_material_left_mm", target_path != NULL, tg.max_left_mm);
        if (target_path)
            add_vec(j, "max_material_left_at", tg.left_pos);
        add_num(j, "gouge_mm3", target_path != NULL, tg.gouge_mm3);
        cJSON_AddNumberToObject(j, "stock_mm3", r.stock_mm3);
        cJSON_AddNumberToObject(j, "removed_mm3", r.removed_mm3);
        cJSON_AddNumberToObject(j, "machined_mm3", r.machined_mm3);
        cJSON_AddNumberToObject(j, "cycle_time_s", r.cycle_s);
        cJSON *tb = cJSON_AddObjectToObject(j, "time_s");
        cJSON_AddNumberToObject(tb, "feed", r.feed_s);
        cJSON_AddNumberToObject(tb, "rapid", r.rapid_s);
        cJSON_AddNumberToObject(tb, "tool_change", r.tool_change_s);
        cJSON_AddNumberToObject(tb, "index", r.index_s);
        cJSON_AddNumberToObject(tb, "dwell", r.dwell_s);
        cJSON_AddNumberToObject(j, "feed_mm", r.feed_mm);
        cJSON_AddNumberToObject(j, "rapid_mm", r.rapid_mm);
        cJSON_AddNumberToObject(j, "tool_changes", r.n_tool_changes);
        cJSON_AddNumberToObject(j, "index_moves", r.n_index);
        cJSON_AddNumberToObject(j, "orientations", r.n_orient);
        cJSON *ta = cJSON_AddArrayToObject(j, "tools");
        for (int i = 0; i < r.n_tools; i++) {
            cJSON *t = cJSON_CreateObject();
            cJSON_AddNumberToObject(t, "tool", r.tool[i].number);
            cJSON_AddNumberToObject(t, "diameter_mm", r.tool[i].diameter);
            cJSON_AddNumberToObject(t, "cut_length_mm", r.tool[i].cut_mm);
            cJSON_AddNumberToObject(t, "feed_time_s", r.tool[i].feed_s);
            cJSON_AddItemToArray(ta, t);
        }
        cJSON_AddNumberToObject(j, "errors", r.n_errors);
        cJSON_AddNumberToObject(j, "warnings", r.n_warnings);
        cJSON_AddNumberToObject(j, "findings_not_listed", r.n_suppressed);
        cJSON *fa = cJSON_AddArrayToObject(j, "findings");
        for (int i = 0; i < r.n_notes; i++) {
            const gc_note_t *n = &r.notes[i];
            cJSON *f = cJSON_CreateObject();
            cJSON_AddNumberToObject(f, "line", n->line);
            cJSON_AddStringToObject(f, "level", level_name(n->level));
            cJSON_AddStringToObject(f, "kind", n->kind);
            cJSON_AddStringToObject(f, "message", n->text);
            if (n->has_pos)
                add_vec(f, "at", n->pos);
            if (n->volume > 0)
                cJSON_AddNumberToObject(f, "volume_mm3", n->volume);
            if (n->depth > 0)
                cJSON_AddNumberToObject(f, "depth_mm", n->depth);
            cJSON_AddItemToArray(fa, f);
        }
        cJSON_AddNumberToObject(j, "sim_seconds", r.seconds);
        char *s = cJSON_Print(j);
        if (s)
            puts(s);
        free(s);
        cJSON_Delete(j);
    } else if (!quiet) {
        for (int i = 0; i < r.n_notes; i++) {
            const gc_note_t *n = &r.notes[i];
            if (n->line > 0)
                printf("%s:%d: %s: %s [%s]\n", prog_path, n->line, level_name(n->level), n->text,
                       n->kind);
            else
                printf("%s: %s: %s [%s]\n", prog_path, level_name(n->level), n->text, n->kind);
        }
        if (r.n_suppressed)
            printf("(%d more findings not listed; --max-findings raises the limit)\n", r.n_suppressed);
        printf("%s: %d lines, %d moves, %d tool changes, %d index moves, %d orientations\n",
               prog_path, prog.n_lines, r.n_moves, r.n_tool_changes, r.n_index, r.n_orient);
        printf("cycle time %.1f s (%.2f min): feed %.1f s, rapid %.1f s, tool changes %.1f s, "
               "index %.1f s, dwell %.1f s\n",
               r.cycle_s, r.cycle_s / 60, r.feed_s, r.rapid_s, r.tool_change_s, r.index_s, r.dwell_s);
        for (int i = 0; i < r.n_tools; i++)
            printf("  T%d (D%.3f): cut length %.1f mm, %.1f s at feed\n", r.tool[i].number,
                   r.tool[i].diameter, r.tool[i].cut_mm, r.tool[i].feed_s);
        printf("removed %.1f mm³ of %.1f mm³ stock (grid %d x %d x %d, cell %.4f mm)\n", r.removed_mm3,
               r.stock_mm3, r.g.n[0], r.g.n[1], r.g.n[2], r.h);
        if (have_grid)
            printf("vs the plan's part: IoU %.4f on the grid%s", iou_grid, have_mp ? "" : "\n");
        if (have_mp)
            printf(", mesh IoU %.4f F1 %.4f CD %.4f NC %.4f\n", mp.iou, mp.f1, mp.cd, mp.nc);
        if (target_path) {
            if (have_mt)
                printf("vs the target: IoU %.4f F1 %.4f CD %.4f NC %.4f\n", mt.iou, mt.f1, mt.cd, mt.nc);
            printf("gouges %.3f mm³; largest over-cut %.3f mm", tg.gouge_mm3, tg.max_overcut_mm);
            if (tg.max_overcut_mm > 0)
                printf(" at X%.3f Y%.3f Z%.3f (line %d)", tg.overcut_pos[0], tg.overcut_pos[1],
                       tg.overcut_pos[2], tg.overcut_line);
            printf("; most material left %.3f mm at X%.3f Y%.3f Z%.3f\n", tg.max_left_mm,
                   tg.left_pos[0], tg.left_pos[1], tg.left_pos[2]);
        }
        printf("%d errors, %d warnings (simulated in %.2f s)\n", r.n_errors, r.n_warnings, r.seconds);
    }
    status = r.n_errors > 0 ? 1 : 0;
done:
    sim_free(&r);
    gcode_free(&prog);
    plan_free(&plan);
    tools_free(&lib);
    mesh_free(&target);
    mesh_free(&machined);
    mesh_free(&plan_mesh);
    return status;
}
