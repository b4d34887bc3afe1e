/* adam.c — Adam over the whole parameter slab (nn.h), with PyTorch's torch.optim.Adam semantics
 * (no weight decay, no amsgrad): the step counter is advanced first, and
 *   m ← β1·m + (1 − β1)·g,   v ← β2·v + (1 − β2)·g²,
 *   p ← p − (lr / (1 − β1^t)) · m / (sqrt(v) / sqrt(1 − β2^t) + eps),
 * i.e. eps is added to sqrt(v̂), not inside the root. The reference trains with lr 1e-4 and
 * betas (0.5, 0.999) (reference-code §4); the caller sets them. */
#include "nn/nn.h"

#include <math.h>

void nn_adam_init(nn_adam_t *a, double lr, double beta1, double beta2, double eps)
{
    a->lr = lr;
    a->beta1 = beta1;
    a->beta2 = beta2;
    a->eps = eps;
    a->step = 0;
}

void nn_adam_update(nn_adam_t *a, nn_real *params, const nn_real *grads, nn_real *m, nn_real *v,
                    size_t n)
{
    a->step++;
    double bc1 = 1.0 - pow(a->beta1, (double)a->step);
    double bc2_sqrt = sqrt(1.0 - pow(a->beta2, (double)a->step));
    /* constants in the slab's precision, so that the float build does float arithmetic */
    const nn_real b1 = (nn_real)a->beta1, b2 = (nn_real)a->beta2;
    const nn_real omb1 = (nn_real)(1.0 - a->beta1), omb2 = (nn_real)(1.0 - a->beta2);
    const nn_real step_size = (nn_real)(a->lr / bc1), inv_bc2 = (nn_real)(1.0 / bc2_sqrt);
    const nn_real eps = (nn_real)a->eps;
    /* element-wise, so the split over threads cannot change the result */
#pragma omp parallel for schedule(static) if (n > 65536)
    for (size_t i = 0; i < n; i++) {
        nn_real g = grads[i];
        m[i] = b1 * m[i] + omb1 * g;
        v[i] = b2 * v[i] + omb2 * g * g;
        params[i] -= step_size * m[i] / (sqrt(v[i]) * inv_bc2 + eps);
    }
}
