/* mesh_om.h — private C interface of the OpenMesh adapter (mesh_openmesh.cpp), used by mesh.c.
 *
 * The adapter is the only C++ in the project; it knows nothing about units, welding or
 * statistics. It just moves vertices and triangles between OpenMesh's readers/writers and
 * plain arrays, and keeps OpenMesh's chatter off the terminal (counted instead).
 */
#ifndef MESH_OM_H
#define MESH_OM_H

#include "mesh/mesh.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int n_warnings;  /* lines OpenMesh wrote to omerr/omlog/omout during the call */
    int n_bad_faces; /* faces the importer refused: fewer than 3 corners or an index out of range */
    int n_polygons;  /* faces delivered by the reader (before fan triangulation) */
} mesh_om_report_t;

/* Read `path` with OpenMesh's reader for `ext` ("stl", "obj", "off", "ply") into *out
 * (raw: no welding, no checks on the values). `binary` is only used for STL (1 binary, 0 ASCII;
 * decided by mesh.c, not by OpenMesh's size guess). CNC_EFORMAT when the reader fails. */
int mesh_om_read(const char *path, const char *ext, int binary, mesh_t *out,
                 mesh_om_report_t *rep);

/* Write `m` to `path` (the temporary path; the caller renames it) in format `ext`;
 * `binary` selects binary STL. Faces OpenMesh's TriMesh refuses (non-manifold) get their own
 * vertex copies, so every triangle is written. *n_split (may be NULL) = faces so treated. */
int mesh_om_write(const char *path, const char *ext, const mesh_t *m, int binary, int *n_split);

#ifdef __cplusplus
}
#endif
#endif
