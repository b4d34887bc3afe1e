/* cmd_sim.c — `cncnet sim PROGRAM`: the dry-run simulator (sim.h) on a G-code program read by
 * our interpreter (gcode.h): what it cut, what it hit and how long it took. The work is the
 * simulation job (sim_job_run, sim.h); this file parses the options into it and prints the
 * report. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "mesh/mesh.h"
#include "plan/plan.h"
#include "render/render.h"
#include "sim/sim.h"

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
    "  --png FILE         also draw the program's toolpaths over the stock, one panel per set-up\n"
    "                     and table orientation, as a PNG (docs/render.md)\n"
    "  --png-part FILE    also draw the machined part as a PNG (with --target: coloured by its\n"
    "                     deviation from it, in mm)\n"
    "  --quiet            print nothing but errors\n\n"
    "exit status: 0 no error-level finding, 1 error-level findings (crashes and collisions,\n"
    "gouges, limits, ...), 2 unreadable program or bad option, 3 I/O failure.\n";


int cmd_sim(int argc, char **argv)
{
    const char *cmd = "sim";
    const char *prog_path = NULL, *plan_path = NULL, *stock_s = NULL, *origin_s = NULL;
    const char *target_path = NULL, *units_s = NULL, *machine_path = NULL, *tools_path = NULL;
    const char *out_path = NULL, *motion_path = NULL, *allow = NULL, *gouge_s = NULL;
    const char *fixture_s = NULL, *png_path = NULL, *png_part = NULL;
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
        else if (strcmp(a, "--png") == 0) VAL(png_path);
        else if (strcmp(a, "--png-part") == 0) VAL(png_part);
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

    sim_job_t job;
    sim_job_default(&job);
    sim_opts_t *so = &job.opts;
    so->res = (int)res;
    so->max_per_kind = (int)maxf;
    job.program = prog_path;
    job.plan_path = plan_path;
    job.target_path = target_path;
    job.machine_path = machine_path;
    job.tools_path = tools_path;
    job.output_path = out_path;
    job.motion_path = motion_path;
    job.allow = allow;
    if (stock_s && cli_parse_vec3(stock_s, "--stock", so->stock_mm) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    /* the plan file's bounds (plan.h PLAN_MAX_MM, 1 km): beyond them a number is a unit
     * mistake or garbage, and the grid's cell would be kilometres */
    for (int a = 0; stock_s && a < 3; a++)
        if (!(so->stock_mm[a] > 0 && so->stock_mm[a] <= PLAN_MAX_MM))
            return cli_usage(cmd, "--stock sizes must be positive and at most %g mm, got %.6g",
                             PLAN_MAX_MM, so->stock_mm[a]);
    if (origin_s && cli_parse_vec3(origin_s, "--origin", so->origin) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    for (int a = 0; origin_s && a < 3; a++)
        if (!(fabs(so->origin[a]) <= PLAN_MAX_MM))
            return cli_usage(cmd, "--origin must be within %g mm of the stock's top centre, got "
                                  "%.6g", PLAN_MAX_MM, so->origin[a]);
    if (gouge_s && (cnc_parse_double(gouge_s, "--gouge-tol", &so->gouge_tol_mm) < 0 ||
                    so->gouge_tol_mm < 0))
        return cli_usage(cmd, "--gouge-tol must be a length >= 0 in mm, got '%s'", gouge_s);
    if (units_s && mesh_units_parse(units_s, &job.target_mm_per_unit) < 0)
        return cli_usage(cmd, "%s", cnc_last_error());
    if (fixture_s) {
        if (strcmp(fixture_s, "vise") == 0)
            job.fixture = MF_FIX_VISE;
        else if (strcmp(fixture_s, "plate") == 0)
            job.fixture = MF_FIX_PLATE;
        else if (strcmp(fixture_s, "none") == 0)
            job.fixture = MF_FIX_NONE;
        else
            return cli_usage(cmd, "--fixture must be vise, plate or none, got '%s'", fixture_s);
    }
    sim_report_t rep;
    int rc = sim_job_run(&job, &rep), status = 0;
    if (rc < 0) {
        status = cli_fail(cmd, rc);
        sim_report_free(&rep);
        return status;
    }
    /* the findings first: a picture that cannot be drawn must not hide a crash */
    if (json) {
        char *s = sim_report_json(&job, &rep);
        if (s)
            puts(s);
        free(s);
    } else if (!quiet) {
        sim_report_print(stdout, &job, &rep);
    }
    status = rep.r.n_errors > 0 ? 1 : 0;
    if (png_path || png_part) {
        render_opts_t ro;
        render_opts_default(&ro);
        rc = render_sim_pictures(&job, &rep, png_path, png_part, &ro);
        if (rc < 0)
            status = cli_fail(cmd, rc); /* 3 (or 2), worse than a finding's 1 */
    }
    sim_report_free(&rep);
    return status;
}
