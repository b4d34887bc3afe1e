/* cmd_voxel.c — `cncnet voxel MESH`: the inside/outside labels of a part (voxel.h), as the
 * training stage sees them (N³ over the bounding box) or as the evaluation does (--eval: 256³
 * over [-0.5, 0.5]³ after normalisation). */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "voxel/norm.h"
#include "voxel/voxel.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *help =
    "usage: cncnet voxel MESH [--res N] [--eval] [--units U] [-o LABELS.f32] [--json]\n\n"
    "Labels the cell centres of a grid as inside (-1) or outside (+1) the part (CNC-Net eq. 7)\n"
    "by ray parity along the grid's x, y and z columns with a 2-of-3 vote (deterministic, and\n"
    "tolerant of small holes in the mesh).\n\n"
    "options:\n"
    "  --res N      cells per axis (8..1016; default 64, or 256 with --eval)\n"
    "  --eval       the evaluation grid: [-0.5, 0.5]^3 after normalising the part to unit\n"
    "               bounding-box diagonal; default is N^3 over the part's bounding box\n"
    "  --units U    mesh units: mm (default), cm, m or in\n"
    "  -o FILE      write the labels as raw little-endian float32, x slowest, z fastest\n"
    "  --json       machine-readable summary\n";

int cmd_voxel(int argc, char **argv)
{
    const char *path = NULL, *out = NULL;
    long res = -1;
    int eval = 0, json = 0;
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        int rc = 0;
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        } else if (!strcmp(a, "--res")) {
            if (!(v = cli_value("voxel", argc, argv, &i)))
                return 2;
            rc = cnc_parse_res(v, &res);
        } else if (!strcmp(a, "--units")) {
            if (!(v = cli_value("voxel", argc, argv, &i)))
                return 2;
            rc = mesh_units_parse(v, &ro.mm_per_unit);
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            if (!(out = cli_value("voxel", argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--eval")) {
            eval = 1;
        } else if (!strcmp(a, "--json")) {
            json = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("voxel", "unknown option '%s'", a);
        } else if (!path) {
            path = a;
        } else {
            return cli_usage("voxel", "unexpected argument '%s'", a);
        }
        if (rc < 0)
            return cli_fail("voxel", rc);
    }
    if (!path)
        return cli_usage("voxel", "missing MESH");
    if (res < 0)
        res = eval ? 256 : 64;
    mesh_t m = {0};
    mesh_stats_t st;
    int rc = mesh_read(path, &ro, &m, &st);
    if (rc < 0)
        return cli_fail("voxel", rc);
    grid_t g;
    double cell_mm3;
    if (eval) {
        norm_t n;
        rc = norm_from_mesh(&m, &n);
        if (rc == 0) {
            norm_mesh_to_unit(&n, &m);
            double lo[3] = {-0.5, -0.5, -0.5}, hi[3] = {0.5, 0.5, 0.5};
            rc = grid_init_cube(&g, lo, hi, (int)res);
        }
        cell_mm3 = 1.0 / ((double)res * res * res) / (n.scale * n.scale * n.scale);
    } else {
        double lo[3], hi[3];
        mesh_bbox(&m, lo, hi);
        rc = grid_init_cube(&g, lo, hi, (int)res);
        cell_mm3 = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]) / ((double)res * res * res);
    }
    size_t cnt = rc == 0 ? grid_count(&g) : 0;
    float *labels = rc == 0 ? cnc_calloc(cnt, sizeof *labels) : NULL;
    double t0 = cnc_now();
    if (rc == 0)
        rc = labels ? voxel_labels(&m, &g, labels) : CNC_ENOMEM;
    double secs = cnc_now() - t0;
    if (rc == 0 && out) {
        cnc_afile_t f;
        rc = cnc_afile_open(&f, out, "wb");
        if (rc == 0) {
            fwrite(labels, sizeof *labels, cnt, f.fp);
            rc = cnc_afile_commit(&f);
        }
    }
    if (rc == 0) {
        size_t in = 0;
        for (size_t i = 0; i < cnt; i++)
            in += labels[i] < 0;
        double vol = (double)in * cell_mm3;
        if (json) {
            cJSON *o = cJSON_CreateObject();
            cJSON_AddNumberToObject(o, "res", (double)res);
            cJSON_AddStringToObject(o, "grid", eval ? "eval" : "bbox");
            cJSON_AddNumberToObject(o, "cells", (double)cnt);
            cJSON_AddNumberToObject(o, "inside", (double)in);
            cJSON_AddNumberToObject(o, "volume_mm3", vol);
            cJSON_AddNumberToObject(o, "mesh_volume_mm3", st.volume);
            cJSON_AddNumberToObject(o, "seconds", secs);
            char *s = cJSON_Print(o);
            puts(s);
            free(s);
            cJSON_Delete(o);
        } else {
            printf("grid        %ld^3 over %s\n", res, eval ? "[-0.5,0.5]^3 (normalised)" : "the bounding box");
            printf("inside      %zu of %zu cells (%.2f%%)\n", in, cnt, 100.0 * (double)in / (double)cnt);
            printf("volume      %.4g mm^3 by voxels, %.4g mm^3 by the mesh\n", vol, st.volume);
            printf("time        %.3f s\n", secs);
        }
    }
    free(labels);
    mesh_free(&m);
    return rc < 0 ? cli_fail("voxel", rc) : 0;
}
