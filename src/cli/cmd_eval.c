/* cmd_eval.c — `cncnet eval TARGET RESULT`: the CNC-Net §4.2 metrics of a result mesh against
 * a target (IoU, F1, Chamfer ×1000, normal consistency), as a table or JSON (docs/metrics.md).
 * Exit 0 when both meshes were read and evaluated; 2 for a bad file or usage; 3 at run time. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "metrics/metrics.h"
#include "voxel/voxel.h"

#include <cjson/cJSON.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *CMD = "eval";

static void eval_help(void)
{
    printf("usage: cncnet eval TARGET RESULT [--json] [--units U] [--res N] [--points N]\n"
           "                  [--seed N] [--left [--tool-d MM]]\n\n"
           "Compares the RESULT mesh (e.g. a carved part) with the TARGET mesh by the CNC-Net\n"
           "paper's metrics (section 4.2). Both meshes are normalised by the TARGET's transform\n"
           "(bounding-box centre to the origin, unit bounding-box diagonal), then:\n"
           "  IoU  intersection over union of the inside cells of an N^3 grid over [-0.5,0.5]^3\n"
           "  F1   volumetric Dice score 2|A n B| / (|A| + |B|) on the same cells\n"
           "  CD   symmetric Chamfer distance x 1000: mean squared distance from each result\n"
           "       sample to the nearest target sample, plus the other way round\n"
           "  NC   normal consistency: mean |cos| between each sample's face normal and its\n"
           "       nearest neighbour's, averaged over both directions\n"
           "Higher IoU, F1, NC and lower CD are better; a mesh against itself gives 1, 1, 0, 1.\n\n"
           "options:\n"
           "  --json       print one JSON object (keys iou f1 cd nc res points seed seconds\n"
           "               target result) instead of the table\n"
           "  --units U    units of both files: mm (default), cm, m or in (the metrics are\n"
           "               unit-free: both meshes are scaled by the target's transform)\n"
           "  --res N      grid resolution for IoU and F1, %d..%d (default 256, the paper's)\n"
           "  --points N   surface samples per mesh for CD and NC, 1..10000000 (default 8192)\n"
           "  --seed N     sampling seed, 0..2^63-1 (default 1); both meshes are sampled with\n"
           "               the same seed, so the figures are reproducible\n"
           "  --left       also say where material is left (docs/metrics.md \"Material left\"):\n"
           "               the stock-alone IoU, the six-direction reachability bound (what a\n"
           "               cutter of vanishing radius along +-X +-Y +-Z could reach), the volume\n"
           "               left and over-cut in mm^3, that volume on floors, walls, angled\n"
           "               faces, narrow gaps (holes, slots), inside corners and undercuts, and\n"
           "               the thickness left on the result's surface (max, 95th percentile),\n"
           "               in the files' units on an N^3-like grid over the target's box\n"
           "  --tool-d MM  with --left: the smallest mill's diameter; gaps narrower count as\n"
           "               narrow, corners within half of it as corners (default 3)\n"
           "  -h, --help   this help\n\n"
           "exit status: 0 evaluated, 2 unreadable mesh or bad usage, 3 runtime failure.\n"
           "See docs/metrics.md.\n",
           CNC_RES_MIN, CNC_RES_MAX);
}

static void left_json(cJSON *j, const metrics_left_t *L)
{
    cJSON *o = cJSON_AddObjectToObject(j, "left");
    if (!o)
        return;
    cJSON_AddNumberToObject(o, "stock_iou", L->stock_iou);
    cJSON_AddNumberToObject(o, "bound_iou", L->bound_iou);
    cJSON_AddNumberToObject(o, "part_mm3", L->part_mm3);
    cJSON_AddNumberToObject(o, "stock_mm3", L->stock_mm3);
    cJSON_AddNumberToObject(o, "left_mm3", L->left_mm3);
    cJSON_AddNumberToObject(o, "over_mm3", L->over_mm3);
    cJSON_AddNumberToObject(o, "left_max_mm", L->left_max_mm);
    cJSON_AddNumberToObject(o, "left_p95_mm", L->left_p95_mm);
    cJSON_AddNumberToObject(o, "left_p95_reach_mm", L->left_p95_reach_mm);
    cJSON_AddNumberToObject(o, "over_max_mm", L->over_max_mm);
    cJSON *c = cJSON_AddObjectToObject(o, "where_mm3");
    for (int k = 0; c && k < METRICS_LEFT_N; k++)
        cJSON_AddNumberToObject(c, metrics_left_class_name(k), L->class_mm3[k]);
}

static int eval_json(const char *target, const char *result, const metrics_opts_t *o,
                     const metrics_t *m, const metrics_left_t *L, double seconds)
{
    cJSON *j = cJSON_CreateObject();
    if (!j)
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory building JSON"));
    if (L)
        left_json(j, L);
    cJSON_AddNumberToObject(j, "iou", m->iou);
    cJSON_AddNumberToObject(j, "f1", m->f1);
    cJSON_AddNumberToObject(j, "cd", m->cd);
    cJSON_AddNumberToObject(j, "nc", m->nc);
    cJSON_AddNumberToObject(j, "res", o->res);
    cJSON_AddNumberToObject(j, "points", o->n_points);
    cJSON_AddNumberToObject(j, "seed", (double)o->seed);
    cJSON_AddNumberToObject(j, "seconds", seconds);
    cJSON_AddStringToObject(j, "target", target);
    cJSON_AddStringToObject(j, "result", result);
    char *txt = cJSON_Print(j);
    cJSON_Delete(j);
    if (!txt)
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory printing JSON"));
    printf("%s\n", txt);
    free(txt);
    return 0;
}

static void eval_table(const char *target, const char *result, const mesh_t *t, const mesh_t *r,
                       const metrics_opts_t *o, const metrics_t *m, double seconds)
{
    printf("target   %s (%d triangles)\n", target, t->nt);
    printf("result   %s (%d triangles)\n", result, r->nt);
    printf("IoU      %.6f   (%d^3 cell centres of [-0.5,0.5]^3, target's frame)\n", m->iou, o->res);
    printf("F1       %.6f   (volumetric Dice)\n", m->f1);
    printf("CD       %.6f   (x1000, squared, %d points per surface, seed %llu)\n", m->cd,
           o->n_points, (unsigned long long)o->seed);
    printf("NC       %.6f\n", m->nc);
    printf("seconds  %.3f\n", seconds);
}

static void left_table(const metrics_left_t *L)
{
    printf("stock    IoU %.4f (the part against its uncut stock)\n", L->stock_iou);
    printf("bound    IoU %.4f (what a cutter of no radius along +-X +-Y +-Z could reach)\n",
           L->bound_iou);
    printf("left     %.1f mm^3 of %.1f to remove; over-cut %.1f mm^3\n", L->left_mm3,
           L->stock_mm3 - L->part_mm3, L->over_mm3);
    printf("where   ");
    for (int k = 0; k < METRICS_LEFT_N; k++)
        printf(" %s %.1f", metrics_left_class_name(k), L->class_mm3[k]);
    printf(" (mm^3)\n");
    printf("thick    max %.3f mm, p95 %.3f mm (p95 where reachable %.3f); deepest over-cut %.3f "
           "mm\n",
           L->left_max_mm, L->left_p95_mm, L->left_p95_reach_mm, L->over_max_mm);
}

int cmd_eval(int argc, char **argv)
{
    const char *pos[2] = {NULL, NULL};
    int npos = 0, json = 0, left = 0, tool_d_given = 0;
    metrics_left_opts_t lo;
    metrics_left_opts_default(&lo);
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    metrics_opts_t mo;
    metrics_opts_default(&mo);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        long x;
        if (cli_is_help(a)) {
            eval_help();
            return 0;
        } else if (strcmp(a, "--json") == 0) {
            json = 1;
        } else if (strcmp(a, "--left") == 0) {
            left = 1;
        } else if (strcmp(a, "--tool-d") == 0) {
            if (!(v = cli_value(CMD, argc, argv, &i)))
                return 2;
            tool_d_given = 1;
            if (cnc_parse_double(v, "--tool-d", &lo.tool_d_mm) < 0)
                return cli_fail(CMD, CNC_EINVAL);
            if (!(lo.tool_d_mm > 0 && lo.tool_d_mm <= 1000))
                return cli_usage(CMD, "--tool-d %s: the diameter must be in (0, 1000] mm", v);
        } else if (strcmp(a, "--units") == 0) {
            if (!(v = cli_value(CMD, argc, argv, &i)))
                return 2;
            if (mesh_units_parse(v, &ro.mm_per_unit) < 0)
                return cli_fail(CMD, CNC_EINVAL);
        } else if (strcmp(a, "--res") == 0) {
            if (!(v = cli_value(CMD, argc, argv, &i)))
                return 2;
            if (cnc_parse_res(v, &x) < 0)
                return cli_fail(CMD, CNC_EINVAL);
            mo.res = (int)x;
        } else if (strcmp(a, "--points") == 0) {
            if (!(v = cli_value(CMD, argc, argv, &i)))
                return 2;
            if (cnc_parse_int(v, "--points", 1, 10000000, &x) < 0)
                return cli_fail(CMD, CNC_EINVAL);
            mo.n_points = (int)x;
        } else if (strcmp(a, "--seed") == 0) {
            if (!(v = cli_value(CMD, argc, argv, &i)))
                return 2;
            if (cnc_parse_int(v, "--seed", 0, LONG_MAX, &x) < 0)
                return cli_fail(CMD, CNC_EINVAL);
            mo.seed = (uint64_t)x;
        } else if (a[0] == '-' && a[1] != 0) {
            return cli_usage(CMD, "unknown option '%s'", a);
        } else if (npos < 2) {
            pos[npos++] = a;
        } else {
            return cli_usage(CMD, "too many arguments ('%s'): expected TARGET RESULT", a);
        }
    }
    if (npos < 2)
        return cli_usage(CMD, "expected two meshes: TARGET RESULT");
    if (!left && tool_d_given)
        return cli_usage(CMD, "--tool-d is an option of --left");

    double t0 = cnc_now();
    mesh_t target = {0}, result = {0};
    int rc = mesh_read(pos[0], &ro, &target, NULL);
    if (rc >= 0)
        rc = mesh_read(pos[1], &ro, &result, NULL);
    /* An open mesh has no inside: its IoU and F1 are 0 whatever it looks like. Say so (one
     * warning line each) instead of printing a silent 0. */
    for (int k = 0; rc >= 0 && k < 2; k++) {
        char why[256];
        int solid = mesh_check_solid(k ? &result : &target, why, sizeof why);
        if (solid == 0)
            fprintf(stderr, "cncnet eval: warning: %s: %s\n", pos[k], why);
    }
    metrics_t m;
    metrics_left_t L;
    if (rc >= 0)
        rc = metrics_eval(&target, &result, &mo, &m);
    if (rc >= 0 && left) {
        lo.res = mo.res, lo.seed = mo.seed;
        rc = metrics_left(&target, &result, &lo, &L);
    }
    double seconds = cnc_now() - t0;
    int status;
    if (rc < 0)
        status = cli_fail(CMD, rc);
    else if (json)
        status = eval_json(pos[0], pos[1], &mo, &m, left ? &L : NULL, seconds);
    else {
        eval_table(pos[0], pos[1], &target, &result, &mo, &m, seconds);
        if (left)
            left_table(&L);
        status = 0;
    }
    mesh_free(&target);
    mesh_free(&result);
    return status;
}
