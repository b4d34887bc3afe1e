/* cmd_render.c — `cncnet render INPUT -o OUT.png`: a picture of a mesh, a plan or a G-code
 * program (render.h, docs/render.md). This file parses the options into a render_job_t and
 * reports; the work is render_job_run. */
#include "cli.h"
#include "render/render.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *help =
    "usage: cncnet render INPUT -o OUT.png [--view V] [--size WxH] [options]\n\n"
    "Draws a picture, off-screen (Mesa OSMesa), as PNG. INPUT is:\n"
    "  a mesh (.stl .obj .off .ply)  shaded from one view; with --target, the mesh is taken as\n"
    "                                a machined result and coloured by its deviation in mm\n"
    "                                (material left blue, over-cut yellow to red) in 4 views\n"
    "  a plan (.json)                its carve against its source part (deviation colours);\n"
    "                                with --ops, one panel per operation: path, shape after\n"
    "  a training curve (.csv)       the loss terms and IoU against the iteration\n"
    "  a G-code program (any other)  its toolpaths over the stock, one panel per set-up and\n"
    "                                table orientation (needs --plan or --stock, as `sim`);\n"
    "                                with --machined, the simulated machined part instead\n"
    "See docs/render.md.\n\n"
    "options:\n"
    "  -o, --output FILE  the PNG to write (atomic)\n"
    "  --view V           iso (default), iso-back, iso-below, top, bottom, front, back, right,\n"
    "                     left\n"
    "  --size WxH         picture size in pixels (default 1600x1200; 64..8192 each)\n"
    "  --supersample N    N x N samples per pixel (1..4, default 2)\n"
    "  --target FILE      the part to compare with (deviation colours)\n"
    "  --units U          the target's units: mm (default), cm, m or in\n"
    "  --mesh-units U     a mesh INPUT's units (default mm)\n"
    "  --tol MM           deviation within +-MM is on size (default: 1/256 of the largest side)\n"
    "  --range MM         the deviation legend's end (default: the largest deviation)\n"
    "  --res N            a plan's carve, cells along the longest side (default 96)\n"
    "  --ops              a plan: the contact sheet of its operations\n"
    "  --plan FILE        a program's stock and placement from a plan (as `sim --plan`)\n"
    "  --stock X,Y,Z      a program's stock box in mm (as `sim --stock`)\n"
    "  --origin X,Y,Z     the work zero relative to the stock's top centre, mm (default 0,0,0)\n"
    "  --machine FILE     machine file (default: the built-in machine)\n"
    "  --tools FILE       tool library (default: the program's own tool list)\n"
    "  --machined         a program: simulate it and draw the machined part\n"
    "  --sim-res N        the simulation's cells along the stock's longest side (default 256)\n\n"
    "exit status: 0 written, 2 bad input or option, 3 I/O or GL failure.\n";


int cmd_render(int argc, char **argv)
{
    const char *cmd = "render";
    render_job_t job;
    render_job_default(&job);
    const char *stock_s = NULL, *origin_s = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = NULL;
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        }
#define VAL()                                                                                    \
    do {                                                                                         \
        if (!(v = cli_value(cmd, argc, argv, &i)))                                               \
            return 2;                                                                            \
    } while (0)
        if (strcmp(a, "-o") == 0 || strcmp(a, "--output") == 0) {
            VAL();
            job.output = v;
        } else if (strcmp(a, "--view") == 0) {
            VAL();
            if (render_view_parse(v, &job.ro.view) < 0)
                return cli_usage(cmd, "%s", cnc_last_error());
        } else if (strcmp(a, "--size") == 0) {
            VAL();
            int w, h;
            char extra;
            if (sscanf(v, "%dx%d%c", &w, &h, &extra) != 2 || w < 64 || h < 64 ||
                w > RENDER_MAX_SIZE || h > RENDER_MAX_SIZE)
                return cli_usage(cmd, "--size must be WxH with 64..%d pixels each, got '%s'",
                                 RENDER_MAX_SIZE, v);
            job.ro.w = w, job.ro.h = h;
        } else if (strcmp(a, "--supersample") == 0) {
            long n;
            VAL();
            if (cnc_parse_int(v, "--supersample", 1, 4, &n) < 0)
                return cli_usage(cmd, "%s", cnc_last_error());
            job.ro.ss = (int)n;
        } else if (strcmp(a, "--target") == 0) {
            VAL();
            job.target_path = v;
        } else if (strcmp(a, "--units") == 0) {
            VAL();
            if (mesh_units_parse(v, &job.target_mm_per_unit) < 0)
                return cli_usage(cmd, "%s", cnc_last_error());
        } else if (strcmp(a, "--mesh-units") == 0) {
            VAL();
            if (mesh_units_parse(v, &job.mm_per_unit) < 0)
                return cli_usage(cmd, "%s", cnc_last_error());
        } else if (strcmp(a, "--tol") == 0 || strcmp(a, "--range") == 0) {
            double d;
            VAL();
            if (cnc_parse_double(v, a, &d) < 0 || !(d > 0 && d <= PLAN_MAX_MM))
                return cli_usage(cmd, "%s must be a length > 0 in mm, got '%s'", a, v);
            *(a[2] == 't' ? &job.ro.tol_mm : &job.ro.range_mm) = d;
        } else if (strcmp(a, "--res") == 0 || strcmp(a, "--sim-res") == 0) {
            long r;
            VAL();
            int rc = cnc_parse_res(v, &r);
            if (rc < 0)
                return cli_fail(cmd, rc);
            if (a[2] == 'r')
                job.res = (int)r;
            else
                job.sim.opts.res = (int)r;
        } else if (strcmp(a, "--plan") == 0) {
            VAL();
            job.sim.plan_path = v;
        } else if (strcmp(a, "--stock") == 0) {
            VAL();
            stock_s = v;
        } else if (strcmp(a, "--origin") == 0) {
            VAL();
            origin_s = v;
        } else if (strcmp(a, "--machine") == 0) {
            VAL();
            job.sim.machine_path = v;
        } else if (strcmp(a, "--tools") == 0) {
            VAL();
            job.sim.tools_path = v;
        } else if (strcmp(a, "--ops") == 0) {
            job.ops = 1;
        } else if (strcmp(a, "--machined") == 0) {
            job.machined = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage(cmd, "unknown option '%s'", a);
        } else if (!job.input) {
            job.input = a;
        } else {
            return cli_usage(cmd, "unexpected argument '%s'", a);
        }
#undef VAL
    }
    if (!job.input)
        return cli_usage(cmd, "no input given");
    if (!job.output)
        return cli_usage(cmd, "no output given (-o OUT.png)");
    if (job.sim.plan_path && stock_s)
        return cli_usage(cmd, "--plan and --stock both give the stock: use one");
    if (stock_s) {
        if (cli_parse_vec3(stock_s, "--stock", job.sim.opts.stock_mm) < 0)
            return cli_usage(cmd, "%s", cnc_last_error());
        for (int a = 0; a < 3; a++)
            if (!(job.sim.opts.stock_mm[a] > 0 && job.sim.opts.stock_mm[a] <= PLAN_MAX_MM))
                return cli_usage(cmd, "--stock sizes must be positive and at most %g mm, got "
                                      "%.6g", PLAN_MAX_MM, job.sim.opts.stock_mm[a]);
    }
    if (origin_s) {
        if (cli_parse_vec3(origin_s, "--origin", job.sim.opts.origin) < 0)
            return cli_usage(cmd, "%s", cnc_last_error());
        for (int a = 0; a < 3; a++)
            if (!(fabs(job.sim.opts.origin[a]) <= PLAN_MAX_MM))
                return cli_usage(cmd, "--origin must be within %g mm of the stock's top centre, "
                                      "got %.6g", PLAN_MAX_MM, job.sim.opts.origin[a]);
    }
    if (render_input_kind(job.input) == RENDER_IN_PROGRAM && !job.sim.plan_path && !stock_s)
        return cli_usage(cmd, "a program needs its stock: --plan PLAN or --stock X,Y,Z");
    int rc = render_job_run(&job);
    if (rc < 0)
        return cli_fail(cmd, rc);
    return 0;
}
