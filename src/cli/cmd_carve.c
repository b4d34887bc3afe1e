/* cmd_carve.c — `cncnet carve PLAN -o part.stl`: apply a plan to its stock (machine.h) and
 * write the machined part in the part's own units and placement. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh_decimate.h"
#include "plan/plan.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *help =
    "usage: cncnet carve PLAN -o RESULT [--res N] [--tolerance MM] [--ascii] [--quiet]\n\n"
    "Applies the plan's operations to its stock and writes the machined part as a mesh\n"
    "(STL, OBJ, OFF or PLY by extension) in millimetres, placed over the source part.\n"
    "The surface is extracted from the continuous carved field, so flat faces stay flat.\n\n"
    "options:\n"
    "  -o, --output FILE  the machined part (required; written atomically)\n"
    "  --res N            lattice cells along the stock's longest side (8..1016, default 256)\n"
    "  --tolerance MM     simplify the mesh (flat faces need few triangles) while keeping it\n"
    "                     closed and within MM of the extracted surface (a plane-quadric\n"
    "                     bound); 'auto' is 1e-4 x the part's bounding-box diagonal. Default:\n"
    "                     0.01 mm, or 1/20 of a lattice cell if that is less (a 100 mm part at\n"
    "                     256 cells: ~1 MB of STL instead of ~80 MB, a few seconds).\n"
    "                     --tolerance 0: keep every triangle of the extracted surface\n"
    "  --ascii            write ASCII STL instead of binary\n"
    "  --quiet            print nothing on success\n\n"
    "exit status: 0 written, 2 bad plan or option (or a result that cannot be written: no\n"
    "triangles left, non-finite vertices), 3 I/O failure.\n";

int cmd_carve(int argc, char **argv)
{
    const char *plan_path = NULL, *out = NULL;
    long res = 256;
    double tol = -2; /* -2: the default (mesh_decimate.h); -1: 'auto', relative to the part;
                      * 0: no simplification */
    int ascii = 0, quiet = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            if (!(out = cli_value("carve", argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--res")) {
            if (!(v = cli_value("carve", argc, argv, &i)))
                return 2;
            int rc = cnc_parse_res(v, &res);
            if (rc < 0)
                return cli_fail("carve", rc);
        } else if (!strcmp(a, "--tolerance")) {
            if (!(v = cli_value("carve", argc, argv, &i)))
                return 2;
            int rc = strcmp(v, "auto") ? cnc_parse_double(v, "--tolerance", &tol) : 0;
            if (rc < 0)
                return cli_fail("carve", rc);
            if (!strcmp(v, "auto"))
                tol = -1;
            else if (!(tol >= 0) || !isfinite(tol))
                return cli_usage("carve", "--tolerance must be 0, auto or a positive number of mm, "
                                          "not '%s'", v);
        } else if (!strcmp(a, "--ascii")) {
            ascii = 1;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("carve", "unknown option '%s'", a);
        } else if (!plan_path) {
            plan_path = a;
        } else {
            return cli_usage("carve", "unexpected argument '%s'", a);
        }
    }
    if (!plan_path)
        return cli_usage("carve", "missing PLAN");
    if (!out)
        return cli_usage("carve", "missing -o RESULT");
    plan_t plan;
    int rc = plan_read(plan_path, &plan);
    if (rc < 0)
        return cli_fail("carve", rc);
    double t0 = cnc_now();
    mesh_t m = {0};
    rc = plan_carve_mesh(&plan, (int)res, &m);
    int nt_carved = m.nt;
    /* an empty result (a plan that cuts the whole stock away) goes straight to mesh_write, which
     * refuses it with one line; there is nothing to simplify */
    if (rc == 0 && tol != 0 && m.nt > 0) {
        if (tol == -1) { /* auto, 1e-4 x diagonal: far below a lattice step (1/res of the side) */
            double lo[3], hi[3];
            mesh_bbox(&m, lo, hi);
            tol = 1e-4 * sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                              (hi[2] - lo[2]) * (hi[2] - lo[2]));
        }
        double size[3];
        plan_stock_size_mm(&plan, size);
        double cell = fmax(size[0], fmax(size[1], size[2])) / (double)res; /* the lattice step */
        /* the same call as plan's NAME.result.stl, so the two meshes are identical */
        if (mesh_simplify_result(&m, tol, cell, &tol) != 0)
            fprintf(stderr, "cncnet carve: %s: writing every triangle\n", cnc_last_error());
    }
    if (rc == 0)
        rc = mesh_write(out, &m, ascii);
    if (rc == 0 && !quiet) {
        double size[3];
        plan_stock_size_mm(&plan, size);
        printf("carved %d operations from %.3f x %.3f x %.3f mm stock at %ld cells: %d triangles",
               plan.n_ops, size[0], size[1], size[2], res, nt_carved);
        if (m.nt != nt_carved)
            printf(", %d after simplifying to %g mm", m.nt, tol);
        printf(" -> %s (%.2f s)\n", out, cnc_now() - t0);
    }
    mesh_free(&m);
    plan_free(&plan);
    return rc < 0 ? cli_fail("carve", rc) : 0;
}
