/* model_internal.h — what checkpoint.c and trainer.c need of model.c's private state. */
#ifndef MODEL_INTERNAL_H
#define MODEL_INTERNAL_H
#include "train/model.h"
size_t model_slab_n(const model_t *m);
nn_real *model_slab(model_t *m, int which); /* 0 params, 1 Adam m, 2 Adam v */
void model_set_iterations(model_t *m, long iters, long adam_step);
long model_adam_step(const model_t *m);
/* For the planner's verdict (trainer.c): whether the exact gouge check is on
 * (model_target_set_gouge_check), and one more step it refused (model_target_gouges_refused). */
int model_target_gouge_check_on(const model_target_t *t);
void model_target_count_gouge(model_target_t *t);
#endif
