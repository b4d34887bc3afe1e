/* cmd_gen.c — `cncnet gen --kind KIND --seed N -o PART`: write a procedural CAD-like part
 * (docs/gen.md). The part is watertight and in mm; (kind, seed) always gives the same file. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "gen/gen.h"
#include "mesh/mesh.h"

#include <cjson/cJSON.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *CMD = "gen";

static void print_kinds(FILE *f, const char *indent)
{
    for (const char *const *k = gen_kinds(); *k; k++)
        fprintf(f, "%s%-8s %s\n", indent, *k, gen_kind_help(*k));
}

static void gen_help(void)
{
    printf("usage: cncnet gen --kind KIND [--seed N] -o PART [--ascii] [--json]\n"
           "       cncnet gen --list\n\n"
           "Writes a procedural CAD-like part: a plate, block, stepped block or L-bracket with\n"
           "holes, pockets, slots and bosses, some on the side faces (machining those needs a\n"
           "workpiece rotation). The mesh is watertight (every edge shared by two triangles,\n"
           "outward-facing), in mm, with its bounding box starting at the origin. The same kind\n"
           "and seed always give the same part. Sizes and features of each kind: docs/gen.md.\n\n"
           "kinds:\n");
    print_kinds(stdout, "  ");
    printf("\noptions:\n"
           "  --kind KIND  the family of part (above)\n"
           "  --seed N     integer 0..%lld selecting the part within its kind (default 1)\n"
           "  -o PART      output mesh; the format follows the extension: .stl (binary unless\n"
           "               --ascii), .obj, .off, .ply. Written atomically\n"
           "  --ascii      write ASCII instead of binary STL\n"
           "  --json       print a JSON description of the part (base, sizes, every feature with\n"
           "               its face normal, size, depth, through or blind, rotation needed)\n"
           "               instead of the one-line summary\n"
           "  --list       print the kinds, one per line, and exit\n"
           "  -h, --help   this help\n\n"
           "exit status: 0 written, 2 bad usage (unknown kind, missing -o, bad seed),\n"
           "3 the file could not be written.\n",
           (long long)LONG_MAX);
}

static cJSON *vec(const double *v, int n)
{
    return cJSON_CreateDoubleArray(v, n);
}

static int print_json(const char *path, const gen_info_t *in, const mesh_t *m,
                      const double lo[3], const double hi[3])
{
    cJSON *o = cJSON_CreateObject(), *fs = cJSON_CreateArray();
    if (!o || !fs) {
        cJSON_Delete(o);
        cJSON_Delete(fs);
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory building JSON"));
    }
    double size[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
    cJSON_AddStringToObject(o, "file", path);
    cJSON_AddStringToObject(o, "kind", in->kind);
    cJSON_AddNumberToObject(o, "seed", (double)in->seed);
    cJSON_AddStringToObject(o, "base", in->base);
    cJSON_AddItemToObject(o, "base_size_mm", vec(in->base_size, 3));
    cJSON_AddItemToObject(o, "bbox_size_mm", vec(size, 3));
    cJSON_AddNumberToObject(o, "vertices", m->nv);
    cJSON_AddNumberToObject(o, "triangles", m->nt);
    for (int k = 0; k < in->n_features; k++) {
        const gen_feature_t *f = &in->feat[k];
        cJSON *j = cJSON_CreateObject();
        if (!j)
            break;
        cJSON_AddNumberToObject(j, "index", k);
        cJSON_AddStringToObject(j, "type", f->type);
        cJSON_AddStringToObject(j, "shape", f->shape);
        cJSON_AddNumberToObject(j, "parent", f->parent);
        cJSON_AddBoolToObject(j, "through", f->through);
        cJSON_AddBoolToObject(j, "additive", f->additive);
        cJSON_AddItemToObject(j, "center_mm", vec(f->center, 3));
        cJSON_AddItemToObject(j, "normal", vec(f->normal, 3));
        cJSON_AddItemToObject(j, "size_mm", vec(f->size, 2));
        cJSON_AddNumberToObject(j, "corner_radius_mm", f->corner_r);
        cJSON_AddNumberToObject(j, "angle_deg", f->angle_deg);
        cJSON_AddNumberToObject(j, "depth_mm", f->depth);
        cJSON_AddBoolToObject(j, "needs_rotation", f->needs_rotation);
        cJSON_AddItemToArray(fs, j);
    }
    cJSON_AddItemToObject(o, "features", fs);
    char *txt = cJSON_Print(o);
    cJSON_Delete(o);
    if (!txt)
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory printing JSON"));
    printf("%s\n", txt);
    free(txt);
    return 0;
}

int cmd_gen(int argc, char **argv)
{
    const char *kind = NULL, *out = NULL, *seed_s = NULL;
    int ascii = 0, json = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (cli_is_help(a)) {
            gen_help();
            return 0;
        } else if (!strcmp(a, "--list")) {
            print_kinds(stdout, "");
            return 0;
        } else if (!strcmp(a, "--kind")) {
            if (!(kind = cli_value(CMD, argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--seed")) {
            if (!(seed_s = cli_value(CMD, argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            if (!(out = cli_value(CMD, argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--ascii")) {
            ascii = 1;
        } else if (!strcmp(a, "--json")) {
            json = 1;
        } else {
            return cli_usage(CMD, "unknown argument '%s'", a);
        }
    }
    if (!kind)
        return cli_usage(CMD, "missing --kind KIND (--list prints the kinds)");
    /* Checked here rather than left to gen_part so the message can list the kinds and the
     * exit status is 2 before anything is generated or written. */
    if (!gen_kind_help(kind)) {
        char list[256] = "";
        for (const char *const *k = gen_kinds(); *k; k++)
            snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s",
                     k == gen_kinds() ? "" : ", ", *k);
        return cli_usage(CMD, "unknown kind '%s'; the kinds are: %s", kind, list);
    }
    if (!out)
        return cli_usage(CMD, "missing -o PART (the output mesh file)");
    /* Seeds are non-negative longs: what a shell loop (seq) produces, and what fits JSON's
     * exactly representable integers for the usual corpus sizes. */
    long seed = 1;
    if (seed_s) {
        int rc = cnc_parse_int(seed_s, "--seed", 0, LONG_MAX, &seed);
        if (rc < 0)
            return cli_fail(CMD, rc);
    }
    mesh_t m = {0};
    /* gen_info_t holds up to GEN_MAX_FEATURES features (~5 kB): keep it off the stack. */
    gen_info_t *info = cnc_calloc(1, sizeof *info);
    if (!info)
        return cli_fail(CMD, CNC_ENOMEM);
    int rc = gen_part_info(kind, (uint64_t)seed, &m, info);
    if (rc == 0)
        rc = mesh_write(out, &m, ascii);
    if (rc < 0) {
        free(info);
        mesh_free(&m);
        return cli_fail(CMD, rc);
    }
    double lo[3], hi[3];
    mesh_bbox(&m, lo, hi);
    int st = 0;
    if (json) {
        st = print_json(out, info, &m, lo, hi);
    } else {
        int nrot = 0;
        for (int k = 0; k < info->n_features; k++)
            nrot += info->feat[k].needs_rotation;
        printf("%s: %s seed %ld, %d triangles, %.1f x %.1f x %.1f mm, %d features "
               "(%d need a rotation)\n",
               out, kind, seed, m.nt, hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2],
               info->n_features, nrot);
    }
    free(info);
    mesh_free(&m);
    return st;
}
