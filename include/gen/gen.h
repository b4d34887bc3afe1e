/* gen.h — procedural CAD-like parts for training, tests and samples (docs/gen.md).
 *
 * Each kind is a family of parts (a plate with holes, a bracket, a stepped block, ...) whose
 * dimensions and features are drawn from a seeded RNG, so (kind, seed) always gives the same
 * part. Output is a closed, consistently oriented triangle mesh in millimetres.
 */
#ifndef GEN_H
#define GEN_H

#include <stdint.h>
#include "mesh/mesh.h"

#define GEN_MAX_FEATURES 40

/* One feature of a generated part, as the generator built it (the ground truth of the
 * operations that machine it). */
typedef struct {
    const char *type;   /* "hole", "counterbore", "pocket", "slot", "window", "boss" */
    const char *shape;  /* outline: "circle", "rect" (rounded corners), "obround" */
    int parent;         /* index of the feature it sits in or on (a hole in a pocket floor or a
                           boss top), or -1 if it starts on a face of the base */
    int through;        /* runs through the material and exits on the opposite face */
    int additive;       /* material added (a boss) instead of removed */
    double center[3];   /* centre of the outline where the feature starts (mm) */
    double normal[3];   /* outward normal of the face it starts on; cuts go along -normal */
    double size[2];     /* outline extents in its own frame: length, width (circle: d, d) */
    double corner_r;    /* corner radius (circle: its radius; obround: width / 2) */
    double angle_deg;   /* rotation of the outline in its face */
    double depth;       /* mm along -normal (a boss: height along +normal) */
    int segments;       /* polygon vertices of the outline in the mesh */
    int needs_rotation; /* 1 unless normal is +z: a top-down tool cannot reach it unrotated */
} gen_feature_t;

typedef struct {
    const char *kind; /* static strings */
    unsigned long long seed;
    const char *base;    /* "plate", "block", "step", "bracket" */
    double base_size[3]; /* extents of the base before features: x, y, z (mm) */
    int n_features;
    gen_feature_t feat[GEN_MAX_FEATURES];
} gen_info_t;

/* The kinds, NULL-terminated. */
const char *const *gen_kinds(void);
/* One line describing a kind, or NULL if unknown. */
const char *gen_kind_help(const char *kind);
/* Generate a part. CNC_EINVAL naming the kind if it is unknown. */
int gen_part(const char *kind, uint64_t seed, mesh_t *out);
/* The same, and (if info is non-NULL) the description of the part's base and features. */
int gen_part_info(const char *kind, uint64_t seed, mesh_t *out, gen_info_t *info);

#endif
