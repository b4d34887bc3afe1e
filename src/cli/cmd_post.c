/* cmd_post.c — `cncnet post PLAN -o part.nc`: a plan (plan.h) through the canonical move stream
 * (canon.h) and a dialect (post.h) into a G-code program and a LinuxCNC tool table. The work is
 * the post job (post_run, post.h); this file parses the options into it and prints the result. */
#include "post/canon.h"
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "workcell/workcell.h"
#include "plan/plan.h"
#include "post/post.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *help =
    "usage: cncnet post PLAN -o PROGRAM [--post NAME] [--machine FILE] [--tools FILE]\n"
    "                   [--output-units mm|in] [options]\n\n"
    "Turns a plan into a G-code program for one controller (3+2 indexed five-axis: the table\n"
    "turns between operations, XYZ are written in the machine frame after indexing), and writes\n"
    "the LinuxCNC tool table of the tools it uses beside it. See docs/posts.md.\n\n"
    "options:\n"
    "  -o, --output FILE     the program (required; written atomically)\n"
    "  --post NAME           dialect: linuxcnc (default), fanuc, haas, mach3, grbl, or a path\n"
    "                        to a .post file\n"
    "  --post-dir DIRS       where to look for NAME.post (':'-separated; default: $CNCNET_POSTS,\n"
    "                        ./posts, and the posts/ folder next to the cncnet binary's folder)\n"
    "  --machine FILE        machine file (default: default.machine from the post folders, else\n"
    "                        the built-in A/C trunnion)\n"
    "  --tools FILE          tool library (default: default.tools from the post folders)\n"
    "  --output-units U      mm (G21, default) or in (G20; lengths and feeds in inches)\n"
    "  --tbl FILE            the tool table (default: PROGRAM with the extension .tbl)\n"
    "  --tbl-units U         mm or in: the tool table's units (default: the program's; Debian\n"
    "                        12's rs274 reads tool tables in inches whatever the program says)\n"
    "  --keep-order          keep the plan's operation order (default: group by rotation, then\n"
    "                        by tool, which needs fewer index moves and tool changes)\n"
    "  --manual-setup        turn operations the machine cannot index to in either set-up (or\n"
    "                        any tilted one on a 3-axis dialect) into an M0 stop with a\n"
    "                        (CNCNET SETUP A=.. B=..) line. Operations reachable only with the\n"
    "                        part turned 180 deg by hand go to set-up 2 (M0, G55) without it\n"
    "  --tool-tolerance MM   how far an operation's radius may be from a library tool's\n"
    "                        (default 0.05)\n"
    "  --work-zero X,Y,Z     the work zero (G54) relative to the stock's top centre, mm\n"
    "                        (default 0,0,0)\n"
    "  --rotation-strategy S dwo: XYZ transformed into the machine frame after indexing (the\n"
    "                        default of most posts; the only one for linuxcnc, which has no\n"
    "                        G68.2); tilted-plane: index, then declare the operation's plane\n"
    "                        (G68.2 .. / G53.1 on fanuc, G268 on haas) and write XYZ in it,\n"
    "                        G69 before the next index, tool change or the end. Default: the\n"
    "                        post's `rotation` key (fanuc: tilted-plane)\n"
    "  --arc-tolerance MM    fit G2/G3 arcs (XY plane, I J centre) to runs of path points that\n"
    "                        stay within MM of the original segments (default 0: lines only;\n"
    "                        0.01 is a good value). Only for posts with `arcs 1`\n"
    "  --angle-tolerance DEG orientations within DEG of each other merge, and within DEG of\n"
    "                        0/90/180 become exact, before grouping (default 0.5)\n"
    "  --ramp-angle DEG      end mills enter each pass on a ramp of DEG degrees along the path\n"
    "                        (default 3; at most 30; 0: plunge straight, as drills do)\n"
    "  --no-rest             every milling pass from the stock top along the whole path, as\n"
    "                        before the rest stock (default: passes start at, and only cut,\n"
    "                        the material the operations before left; docs/posts.md)\n"
    "  --no-light            every milling pass at most the tool's max_doc deep (default: with\n"
    "                        the rest stock, deeper passes where only a ring of the cutter,\n"
    "                        at most half its diameter, meets material: ap x ae <= max_doc x D,\n"
    "                        within the flute length; docs/posts.md \"Light cuts\")\n"
    "  --material NAME       feeds and speeds from NAME's cutting data (aluminium-6061,\n"
    "                        mild-steel, stainless-304, brass, pom, ...): rpm from the cutting\n"
    "                        speed within the machine's spindle_max_rpm, feed = chip load x\n"
    "                        flutes x rpm, depth of cut from the tool and material; tools marked\n"
    "                        feeds=fixed keep their own (default: the tool file's feeds)\n"
    "  --materials FILE      the material table (default: materials.tbl from the post folders)\n"
    "  --engagement F        the radial engagement --material's feeds assume, a fraction of the\n"
    "                        diameter in 0.05..1 (default 1, a full-width slot; below 0.5 the\n"
    "                        feed rises to keep the chip: radial chip thinning)\n"
    "  --setup-sheet FILE    the set-up sheet (default: PROGRAM with the extension .setup.md)\n"
    "  --motion FILE         also write the motion as LinuxCNC's rs274 would print it (tests)\n"
    "  --quiet               print nothing on success\n\n"
    "exit status: 0 written, 2 bad plan, tool, machine, post file or option (no file written),\n"
    "3 I/O failure.\n";

/* The folders searched for posts and default data files. */
void cli_post_dirs(char *out, size_t n, const char *given)
{
    if (given) {
        snprintf(out, n, "%s", given);
        return;
    }
    char exe[2048] = "";
    ssize_t L = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (L > 0) {
        exe[L] = 0;
        char *s = strrchr(exe, '/');
        if (s)
            *s = 0;
    } else
        exe[0] = 0;
    const char *env = getenv("CNCNET_POSTS");
    snprintf(out, n, "%s%sposts%s%s%s", env && *env ? env : "", env && *env ? ":" : "",
             exe[0] ? ":" : "", exe, exe[0] ? "/../posts" : "");
}

static int parse_triple(const char *v, double out[3])
{
    char *e;
    for (int i = 0; i < 3; i++) {
        out[i] = strtod(v, &e);
        if (e == v || !isfinite(out[i]) || (i < 2 && *e != ',') || (i == 2 && *e))
            return -1;
        v = e + 1;
    }
    return 0;
}

int cmd_post(int argc, char **argv)
{
    post_job_t job;
    post_job_default(&job);
    canon_opts_t *opt = &job.opt;
    const char *dir_opt = NULL;
    int quiet = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
#define VAL()                                                                                    \
    do {                                                                                         \
        if (!(v = cli_value("post", argc, argv, &i)))                                            \
            return 2;                                                                            \
    } while (0)
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            VAL();
            job.program = v;
        } else if (!strcmp(a, "--post")) {
            VAL();
            job.post_name = v;
        } else if (!strcmp(a, "--post-dir")) {
            VAL();
            dir_opt = v;
        } else if (!strcmp(a, "--machine")) {
            VAL();
            job.machine_path = v;
        } else if (!strcmp(a, "--tools")) {
            VAL();
            job.tools_path = v;
        } else if (!strcmp(a, "--tbl")) {
            VAL();
            job.tbl = v;
        } else if (!strcmp(a, "--setup-sheet")) {
            VAL();
            job.sheet = v;
        } else if (!strcmp(a, "--angle-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--angle-tolerance", &opt->angle_tol_deg);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt->angle_tol_deg >= 0 && opt->angle_tol_deg <= 45))
                return cli_usage("post", "--angle-tolerance must be in 0..45 degrees, not '%s'", v);
        } else if (!strcmp(a, "--motion")) {
            VAL();
            job.motion = v;
        } else if (!strcmp(a, "--output-units")) {
            VAL();
            if (strcmp(v, "mm") && strcmp(v, "in"))
                return cli_usage("post", "--output-units must be mm or in, not '%s'", v);
            job.inch = !strcmp(v, "in");
        } else if (!strcmp(a, "--tbl-units")) {
            VAL();
            if (strcmp(v, "mm") && strcmp(v, "in"))
                return cli_usage("post", "--tbl-units must be mm or in, not '%s'", v);
            job.tbl_inch = !strcmp(v, "in");
        } else if (!strcmp(a, "--tool-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--tool-tolerance", &opt->tool_tol_mm);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt->tool_tol_mm >= 0))
                return cli_usage("post", "--tool-tolerance must be >= 0, not '%s'", v);
        } else if (!strcmp(a, "--work-zero")) {
            VAL();
            if (parse_triple(v, opt->work_zero) < 0)
                return cli_usage("post", "--work-zero needs X,Y,Z in mm, not '%s'", v);
            for (int k = 0; k < 3; k++) /* plan.h's bound on a plan's own lengths: 1 km */
                if (!(fabs(opt->work_zero[k]) <= PLAN_MAX_MM))
                    return cli_usage("post", "--work-zero must be within %g mm of the stock's "
                                             "top centre, got %.6g", PLAN_MAX_MM, opt->work_zero[k]);
        } else if (!strcmp(a, "--rotation-strategy")) {
            VAL();
            if (strcmp(v, "dwo") && strcmp(v, "tilted-plane"))
                return cli_usage("post", "--rotation-strategy must be dwo or tilted-plane, not '%s'",
                                 v);
            job.rotation = v;
        } else if (!strcmp(a, "--arc-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--arc-tolerance", &opt->arc_tol_mm);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt->arc_tol_mm >= 0 && opt->arc_tol_mm <= 10))
                return cli_usage("post", "--arc-tolerance must be in 0..10 mm, not '%s'", v);
        } else if (!strcmp(a, "--no-rest")) {
            opt->rest = 0;
        } else if (!strcmp(a, "--no-light")) {
            opt->light = 0;
        } else if (!strcmp(a, "--ramp-angle")) {
            VAL();
            int rc = cnc_parse_double(v, "--ramp-angle", &opt->ramp_deg);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt->ramp_deg >= 0 && opt->ramp_deg <= CANON_RAMP_MAX_DEG))
                return cli_usage("post", "--ramp-angle must be in 0..%g degrees, not '%s'",
                                 CANON_RAMP_MAX_DEG, v);
        } else if (!strcmp(a, "--material")) {
            VAL();
            job.material = v;
        } else if (!strcmp(a, "--materials")) {
            VAL();
            job.materials_path = v;
        } else if (!strcmp(a, "--engagement")) {
            VAL();
            int rc = cnc_parse_double(v, "--engagement", &job.engagement);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(job.engagement >= 0.05 && job.engagement <= 1))
                return cli_usage("post", "--engagement must be a fraction of the diameter in "
                                         "0.05..1, not '%s'", v);
        } else if (!strcmp(a, "--keep-order")) {
            opt->keep_order = 1;
        } else if (!strcmp(a, "--manual-setup")) {
            opt->manual_setup = 1;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("post", "unknown option '%s'", a);
        } else if (!job.plan_path) {
            job.plan_path = a;
        } else {
            return cli_usage("post", "unexpected argument '%s'", a);
        }
#undef VAL
    }
    if (!job.plan_path)
        return cli_usage("post", "missing PLAN");
    if (!job.program)
        return cli_usage("post", "missing -o PROGRAM");
    char dirs[8192];
    cli_post_dirs(dirs, sizeof dirs, dir_opt);
    job.post_dirs = dirs;
    post_result_t r;
    int rc = post_run(&job, &r);
    if (rc < 0) {
        post_result_free(&r);
        return r.bad_option ? cli_usage("post", "%s", cnc_last_error()) : cli_fail("post", rc);
    }
    const canon_prog_t *prog = &r.prog;
    if (!quiet) {
        printf("wrote %s (%s, %zu lines), %s (%d tools) and %s\n", r.program, r.dialect, r.lines,
               r.tbl, prog->n_tools, r.sheet);
        printf("operations %d; index moves %d (plan order %d); tool changes %d (plan order %d)",
               prog->n_ops, prog->index_out, prog->index_plan, prog->tc_out, prog->tc_plan);
        if (prog->n_setups == 2)
            printf("; set-ups 2 (the part turned 180 deg about %c)", prog->flip_axis ? 'Y' : 'X');
        if (prog->n_setup_stops)
            printf("; set-up stops %d", prog->n_setup_stops);
        if (prog->n_snapped)
            printf("; orientations snapped %d", prog->n_snapped);
        if (prog->n_arcs)
            printf("; arcs %d", prog->n_arcs);
        if (prog->n_ramps)
            printf("; ramped entries %d", prog->n_ramps);
        if (prog->n_plunges_open)
            printf("; straight entries %d (over open space or a path of no length)",
                   prog->n_plunges_open);
        if (prog->n_rest_lowered || prog->n_rest_skipped || prog->n_passes_saved ||
            prog->n_rest_runs)
            printf("; rest stock: %d operations start below the stock top, %d skipped (nothing "
                   "left), %d passes left out, %d lifts over cleared space",
                   prog->n_rest_lowered, prog->n_rest_skipped, prog->n_passes_saved,
                   prog->n_rest_runs);
        if (prog->n_light)
            printf("; light cuts %d (deeper passes where only a ring of the cutter engages; "
                   "%d piece by piece)",
                   prog->n_light, prog->n_light_mixed);
        printf("; estimated cycle time %.2f min\n", prog->cycle_s / 60);
    }
    post_result_free(&r);
    return 0;
}
