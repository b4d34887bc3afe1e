/* gen.h — procedural CAD-like parts for training, tests and samples (docs/gen.md).
 *
 * Each kind is a family of parts (a plate with holes, a bracket, a stepped block, ...) whose
 * dimensions and features are drawn from a seeded RNG, so (kind, seed) always gives the same
 * part. Output is a closed, consistently oriented triangle mesh in millimetres.
 */
#ifndef GEN_H
#define GEN_H

#include <stdint.h>
#include "mesh.h"

/* The kinds, NULL-terminated. */
const char *const *gen_kinds(void);
/* One line describing a kind, or NULL if unknown. */
const char *gen_kind_help(const char *kind);
/* Generate a part. CNC_EINVAL naming the kind if it is unknown. */
int gen_part(const char *kind, uint64_t seed, mesh_t *out);

#endif
