/* cmd_info.c — `cncnet info MESH`: counts, bounding box, area, volume and defects of a mesh.
 * A readable mesh exits 0 whatever its defects (they are reported, not errors); a file that
 * cannot be read as a mesh exits 2 with one line saying why (docs/mesh.md). */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *CMD = "info";

static void info_help(void)
{
    printf("usage: cncnet info MESH [--units U] [--weld TOL] [--scale-to MM] [--json] [-o OUT]\n\n"
           "Reads a mesh (.stl ASCII or binary, .obj, .off, .ply), welds its vertices and reports\n"
           "vertex and triangle counts (raw and welded), the bounding box, surface area, signed\n"
           "volume, boundary / non-manifold / inconsistently oriented edges, degenerate triangles,\n"
           "edge-connected components, whether it is watertight, and how many warnings OpenMesh's\n"
           "reader produced (suppressed). A part under 2 mm or over 2000 mm across gets a units\n"
           "hint (\"units_hint\" in --json, null otherwise).\n\n"
           "options:\n"
           "  --units U    units of the file: mm (default), cm, m or in; all figures are in mm\n"
           "  --weld TOL   merge vertices closer than TOL mm; 0 merges exact duplicates only;\n"
           "               default: 1e-6 x the bounding-box diagonal\n"
           "  --scale-to MM  scale the mesh uniformly (after --units) so that its longest side\n"
           "               is MM mm (0 < MM <= 100000); the figures are of the scaled mesh\n"
           "  -o OUT       also write the welded (and scaled) mesh in mm to OUT (.stl binary,\n"
           "               .obj, .off or .ply), e.g. to plan a part at a stated size\n"
           "  --json       print one JSON object instead of the table\n"
           "  -h, --help   this help\n\n"
           "exit status: 0 the mesh was read (defects are reported, not errors), 2 bad file or\n"
           "usage, 3 runtime failure. See docs/mesh.md for every error message.\n");
}

static cJSON *vec3(const double *v)
{
    return cJSON_CreateDoubleArray(v, 3);
}

static int info_json(const char *path, const char *units, double mm, const mesh_stats_t *s)
{
    double size[3];
    for (int k = 0; k < 3; k++)
        size[k] = s->bbmax[k] - s->bbmin[k];
    cJSON *o = cJSON_CreateObject();
    cJSON *bb = cJSON_CreateObject();
    if (!o || !bb) {
        cJSON_Delete(o);
        cJSON_Delete(bb);
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory building JSON"));
    }
    cJSON_AddStringToObject(o, "file", path);
    cJSON_AddStringToObject(o, "units", units);
    cJSON_AddNumberToObject(o, "mm_per_unit", mm);
    cJSON_AddNumberToObject(o, "weld_tol_mm", s->weld_tol);
    cJSON_AddNumberToObject(o, "vertices_raw", s->nv_raw);
    cJSON_AddNumberToObject(o, "triangles_raw", s->nt_raw);
    cJSON_AddNumberToObject(o, "vertices", s->nv);
    cJSON_AddNumberToObject(o, "triangles", s->nt);
    cJSON_AddNumberToObject(o, "welded", s->n_welded);
    cJSON_AddNumberToObject(o, "dropped", s->n_dropped);
    cJSON_AddItemToObject(bb, "min", vec3(s->bbmin));
    cJSON_AddItemToObject(bb, "max", vec3(s->bbmax));
    cJSON_AddItemToObject(bb, "size", vec3(size));
    cJSON_AddItemToObject(o, "bbox_mm", bb);
    cJSON_AddNumberToObject(o, "area_mm2", s->area);
    cJSON_AddNumberToObject(o, "volume_mm3", s->volume);
    cJSON_AddNumberToObject(o, "boundary_edges", s->n_boundary_edges);
    cJSON_AddNumberToObject(o, "nonmanifold_edges", s->n_nonmanifold_edges);
    cJSON_AddNumberToObject(o, "inconsistent_edges", s->n_inconsistent_edges);
    cJSON_AddNumberToObject(o, "degenerate_triangles", s->n_degenerate);
    cJSON_AddNumberToObject(o, "components", s->n_components);
    cJSON_AddBoolToObject(o, "watertight",
                          s->n_boundary_edges == 0 && s->n_nonmanifold_edges == 0);
    cJSON_AddBoolToObject(o, "consistently_oriented", s->n_inconsistent_edges == 0);
    cJSON_AddNumberToObject(o, "reader_warnings", s->n_reader_warnings);
    const char *hint = mesh_units_hint(size);
    if (hint)
        cJSON_AddStringToObject(o, "units_hint", hint);
    else
        cJSON_AddNullToObject(o, "units_hint");
    char *txt = cJSON_Print(o);
    cJSON_Delete(o);
    if (!txt)
        return cli_fail(CMD, cnc_error_set(CNC_ENOMEM, "out of memory printing JSON"));
    printf("%s\n", txt);
    free(txt);
    return 0;
}

static void info_table(const char *path, const char *units, double mm, const mesh_stats_t *s)
{
    int watertight = s->n_boundary_edges == 0 && s->n_nonmanifold_edges == 0;
    printf("file                 %s\n", path);
    printf("units                %s (x %g to mm)\n", units, mm);
    printf("vertices             %d raw, %d welded (%d merged within %.3g mm)\n", s->nv_raw, s->nv,
           s->n_welded, s->weld_tol);
    printf("triangles            %d raw, %d kept", s->nt_raw, s->nt);
    if (s->n_dropped)
        printf(" (%d more dropped by the reader: repeated corners or bad indices)", s->n_dropped);
    printf("\n");
    printf("bbox min (mm)        %.6g %.6g %.6g\n", s->bbmin[0], s->bbmin[1], s->bbmin[2]);
    printf("bbox max (mm)        %.6g %.6g %.6g\n", s->bbmax[0], s->bbmax[1], s->bbmax[2]);
    printf("bbox size (mm)       %.6g %.6g %.6g\n", s->bbmax[0] - s->bbmin[0],
           s->bbmax[1] - s->bbmin[1], s->bbmax[2] - s->bbmin[2]);
    printf("area (mm^2)          %.6g\n", s->area);
    printf("volume (mm^3)        %.6g%s\n", s->volume, watertight ? "" : " (mesh not closed)");
    printf("boundary edges       %d\n", s->n_boundary_edges);
    printf("non-manifold edges   %d\n", s->n_nonmanifold_edges);
    printf("inconsistent edges   %d\n", s->n_inconsistent_edges);
    printf("degenerate triangles %d\n", s->n_degenerate);
    printf("components           %d\n", s->n_components);
    printf("watertight           %s\n", watertight ? "yes" : "no");
    printf("reader warnings      %d (suppressed)\n", s->n_reader_warnings);
    /* a part under 2 mm or over 2000 mm across was most likely read in the wrong units */
    double size[3];
    for (int k = 0; k < 3; k++)
        size[k] = s->bbmax[k] - s->bbmin[k];
    const char *hint = mesh_units_hint(size);
    if (hint)
        printf("units hint           %s\n", hint);
}

int cmd_info(int argc, char **argv)
{
    const char *path = NULL, *units = "mm", *out_path = NULL;
    int json = 0;
    double weld_mm = -1, scale_to = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (cli_is_help(a)) {
            info_help();
            return 0;
        } else if (strcmp(a, "--json") == 0) {
            json = 1;
        } else if (strcmp(a, "-o") == 0 || strcmp(a, "--output") == 0) {
            if (!(out_path = cli_value(CMD, argc, argv, &i)))
                return 2;
        } else if (strcmp(a, "--scale-to") == 0) {
            const char *v = cli_value(CMD, argc, argv, &i);
            if (!v)
                return 2;
            if (cnc_parse_double(v, "--scale-to", &scale_to) < 0)
                return cli_usage(CMD, "%s", cnc_last_error());
            if (!(scale_to > 0 && scale_to <= 1e5))
                return cli_usage(CMD, "--scale-to %s: must be in (0, 100000] mm", v);
        } else if (strcmp(a, "--units") == 0) {
            if (!(units = cli_value(CMD, argc, argv, &i)))
                return 2;
        } else if (strcmp(a, "--weld") == 0) {
            const char *v = cli_value(CMD, argc, argv, &i);
            if (!v)
                return 2;
            if (cnc_parse_double(v, "--weld", &weld_mm) < 0)
                return cli_usage(CMD, "%s", cnc_last_error());
            if (weld_mm < 0)
                return cli_usage(CMD, "--weld: %g must be >= 0 (mm)", weld_mm);
        } else if (a[0] == '-' && a[1]) {
            return cli_usage(CMD, "unknown option '%s'", a);
        } else if (path) {
            return cli_usage(CMD, "one MESH only ('%s' and '%s')", path, a);
        } else {
            path = a;
        }
    }
    if (!path)
        return cli_usage(CMD, "missing MESH");

    mesh_read_opts_t o;
    mesh_read_opts_default(&o);
    if (mesh_units_parse(units, &o.mm_per_unit) < 0)
        return cli_usage(CMD, "%s", cnc_last_error());
    if (weld_mm >= 0)
        o.weld_tol = weld_mm / o.mm_per_unit; /* mesh_read takes file units */
    o.scale_to_mm = scale_to;

    mesh_t m;
    mesh_stats_t s;
    int rc = mesh_read(path, &o, &m, &s);
    if (rc < 0)
        return cli_fail(CMD, rc);
    if (out_path)
        rc = mesh_write(out_path, &m, 0);
    mesh_free(&m);
    if (rc < 0)
        return cli_fail(CMD, rc);
    if (json)
        return info_json(path, units, o.mm_per_unit, &s);
    info_table(path, units, o.mm_per_unit, &s);
    return 0;
}
