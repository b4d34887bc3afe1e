/* cmd_post.c — `cncnet post PLAN -o part.nc`: a plan (plan.h) through the canonical move stream
 * (canon.h) and a dialect (post.h) into a G-code program and a LinuxCNC tool table. */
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

/* The first DIR/name that exists, or 0. */
int cli_find_in_dirs(const char *dirs, const char *name, char *out, size_t n)
{
    const char *s = dirs;
    while (*s) {
        const char *e = strchr(s, ':');
        size_t k = e ? (size_t)(e - s) : strlen(s);
        if (k > 0) {
            snprintf(out, n, "%.*s/%s", (int)k, s, name);
            if (access(out, R_OK) == 0)
                return 1;
        }
        s += k;
        if (*s == ':')
            s++;
    }
    return 0;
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
    const char *plan_path = NULL, *out = NULL, *post_name = "linuxcnc", *mach_path = NULL,
               *tools_path = NULL, *tbl = NULL, *motion = NULL, *dir_opt = NULL,
               *strategy = NULL, *sheet = NULL;
    int inch = 0, quiet = 0, tbl_inch = -1;
    canon_opts_t opt;
    canon_opts_default(&opt);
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
            out = v;
        } else if (!strcmp(a, "--post")) {
            VAL();
            post_name = v;
        } else if (!strcmp(a, "--post-dir")) {
            VAL();
            dir_opt = v;
        } else if (!strcmp(a, "--machine")) {
            VAL();
            mach_path = v;
        } else if (!strcmp(a, "--tools")) {
            VAL();
            tools_path = v;
        } else if (!strcmp(a, "--tbl")) {
            VAL();
            tbl = v;
        } else if (!strcmp(a, "--setup-sheet")) {
            VAL();
            sheet = v;
        } else if (!strcmp(a, "--angle-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--angle-tolerance", &opt.angle_tol_deg);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt.angle_tol_deg >= 0 && opt.angle_tol_deg <= 45))
                return cli_usage("post", "--angle-tolerance must be in 0..45 degrees, not '%s'", v);
        } else if (!strcmp(a, "--motion")) {
            VAL();
            motion = v;
        } else if (!strcmp(a, "--output-units")) {
            VAL();
            if (strcmp(v, "mm") && strcmp(v, "in"))
                return cli_usage("post", "--output-units must be mm or in, not '%s'", v);
            inch = !strcmp(v, "in");
        } else if (!strcmp(a, "--tbl-units")) {
            VAL();
            if (strcmp(v, "mm") && strcmp(v, "in"))
                return cli_usage("post", "--tbl-units must be mm or in, not '%s'", v);
            tbl_inch = !strcmp(v, "in");
        } else if (!strcmp(a, "--tool-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--tool-tolerance", &opt.tool_tol_mm);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt.tool_tol_mm >= 0))
                return cli_usage("post", "--tool-tolerance must be >= 0, not '%s'", v);
        } else if (!strcmp(a, "--work-zero")) {
            VAL();
            if (parse_triple(v, opt.work_zero) < 0)
                return cli_usage("post", "--work-zero needs X,Y,Z in mm, not '%s'", v);
            for (int k = 0; k < 3; k++) /* plan.h's bound on a plan's own lengths: 1 km */
                if (!(fabs(opt.work_zero[k]) <= PLAN_MAX_MM))
                    return cli_usage("post", "--work-zero must be within %g mm of the stock's "
                                             "top centre, got %.6g", PLAN_MAX_MM, opt.work_zero[k]);
        } else if (!strcmp(a, "--rotation-strategy")) {
            VAL();
            if (strcmp(v, "dwo") && strcmp(v, "tilted-plane"))
                return cli_usage("post", "--rotation-strategy must be dwo or tilted-plane, not '%s'",
                                 v);
            strategy = v;
        } else if (!strcmp(a, "--arc-tolerance")) {
            VAL();
            int rc = cnc_parse_double(v, "--arc-tolerance", &opt.arc_tol_mm);
            if (rc < 0)
                return cli_fail("post", rc);
            if (!(opt.arc_tol_mm >= 0 && opt.arc_tol_mm <= 10))
                return cli_usage("post", "--arc-tolerance must be in 0..10 mm, not '%s'", v);
        } else if (!strcmp(a, "--keep-order")) {
            opt.keep_order = 1;
        } else if (!strcmp(a, "--manual-setup")) {
            opt.manual_setup = 1;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("post", "unknown option '%s'", a);
        } else if (!plan_path) {
            plan_path = a;
        } else {
            return cli_usage("post", "unexpected argument '%s'", a);
        }
#undef VAL
    }
    if (!plan_path)
        return cli_usage("post", "missing PLAN");
    if (!out)
        return cli_usage("post", "missing -o PROGRAM");
    char tbl_buf[4096], sheet_buf[4096];
    if (!tbl || !sheet) {
        /* PROGRAM with its extension replaced by .tbl / .setup.md */
        char stem[4096];
        snprintf(stem, sizeof stem, "%s", out);
        char *slash = strrchr(stem, '/'), *dot = strrchr(stem, '.');
        if (dot && (!slash || dot > slash))
            *dot = 0;
        if (strlen(stem) + 10 > sizeof stem)
            return cli_usage("post", "output path too long");
        snprintf(tbl_buf, sizeof tbl_buf, "%s.tbl", stem);
        snprintf(sheet_buf, sizeof sheet_buf, "%s.setup.md", stem);
        if (!tbl)
            tbl = tbl_buf;
        if (!sheet)
            sheet = sheet_buf;
    }
    char dirs[8192], path_buf[4096], tools_buf[4096];
    cli_post_dirs(dirs, sizeof dirs, dir_opt);

    post_dialect_t d;
    int rc = post_dialect_find(post_name, dirs, &d);
    if (rc < 0)
        return cli_fail("post", rc);
    if (strategy && (rc = post_dialect_set_rotation(&d, strategy)) < 0)
        return cli_fail("post", rc); /* exit 2: CNC_EINVAL is bad input */
    if (opt.arc_tol_mm > 0 && !d.arcs)
        return cli_usage("post", "--arc-tolerance: post %s takes no arcs (arcs 0 in %s)", d.name,
                         d.path);
    machfile_t mach;
    if (mach_path)
        rc = machfile_read(mach_path, &mach);
    else if (cli_find_in_dirs(dirs, "default.machine", path_buf, sizeof path_buf))
        rc = machfile_read(path_buf, &mach);
    else
        machfile_default(&mach);
    if (rc < 0)
        return cli_fail("post", rc);
    if (!tools_path) {
        if (!cli_find_in_dirs(dirs, "default.tools", tools_buf, sizeof tools_buf))
            return cli_usage("post", "no default.tools in %s: give --tools FILE", dirs);
        tools_path = tools_buf;
    }
    tool_lib_t lib;
    if ((rc = tools_read(tools_path, &lib)) < 0)
        return cli_fail("post", rc);
    plan_t plan;
    if ((rc = plan_read(plan_path, &plan)) < 0) {
        tools_free(&lib);
        return cli_fail("post", rc);
    }
    opt.rotary = d.rotary;
    canon_prog_t prog;
    post_buf_t buf = {0};
    rc = canon_build(&plan, &lib, &mach, &opt, &prog);
    if (rc == 0) {
        post_info_t info = {plan_path, mach.name, tools_path, inch};
        post_writer_t w = {post_buf_write, &buf};
        rc = post_emit(&d, &prog, &plan, &info, &w);
    }
    /* The tool table and the set-up sheet first, the program last: a failure part-way never
     * leaves a new program beside an old table or sheet (each file is itself atomic). */
    if (rc == 0)
        rc = tools_save_tbl(tbl, prog.tools, prog.n_tools, tbl_inch < 0 ? inch : tbl_inch);
    if (rc == 0)
        rc = post_write_setup_sheet(&prog, &plan, &mach, &d, sheet);
    if (rc == 0) {
        cnc_afile_t af;
        rc = cnc_afile_open(&af, out, "w");
        if (rc == 0) {
            if (fwrite(buf.data, 1, buf.n, af.fp) != buf.n) {
                cnc_afile_abort(&af);
                rc = cnc_error_set(CNC_EIO, "%s: write failed", out);
            } else
                rc = cnc_afile_commit(&af);
        }
    }
    if (rc == 0 && motion) {
        cnc_afile_t af;
        rc = cnc_afile_open(&af, motion, "w");
        if (rc == 0 && (rc = canon_write_motion(af.fp, &prog, inch, inch ? d.dec_in : d.dec_mm)) < 0)
            cnc_afile_abort(&af);
        else if (rc == 0)
            rc = cnc_afile_commit(&af);
    }
    if (rc == 0 && !quiet) {
        size_t lines = 0;
        for (size_t i = 0; i < buf.n; i++)
            lines += buf.data[i] == '\n';
        printf("wrote %s (%s, %zu lines), %s (%d tools) and %s\n", out, d.name, lines, tbl,
               prog.n_tools, sheet);
        printf("operations %d; index moves %d (plan order %d); tool changes %d (plan order %d)",
               prog.n_ops, prog.index_out, prog.index_plan, prog.tc_out, prog.tc_plan);
        if (prog.n_setups == 2)
            printf("; set-ups 2 (the part turned 180 deg about %c)", prog.flip_axis ? 'Y' : 'X');
        if (prog.n_setup_stops)
            printf("; set-up stops %d", prog.n_setup_stops);
        if (prog.n_snapped)
            printf("; orientations snapped %d", prog.n_snapped);
        if (prog.n_arcs)
            printf("; arcs %d", prog.n_arcs);
        printf("; estimated cycle time %.2f min\n", prog.cycle_s / 60);
    }
    post_buf_free(&buf);
    canon_free(&prog);
    plan_free(&plan);
    tools_free(&lib);
    return rc < 0 ? cli_fail("post", rc) : 0;
}
