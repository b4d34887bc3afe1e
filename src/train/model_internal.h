/* model_internal.h — what checkpoint.c needs of model.c's private state. */
#ifndef MODEL_INTERNAL_H
#define MODEL_INTERNAL_H
#include "train/model.h"
size_t model_slab_n(const model_t *m);
nn_real *model_slab(model_t *m, int which); /* 0 params, 1 Adam m, 2 Adam v */
void model_set_iterations(model_t *m, long iters, long adam_step);
long model_adam_step(const model_t *m);
#endif
