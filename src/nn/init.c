/* init.c — seeded weight initialisation (nn.h), matching the reference's PyTorch defaults. */
#include "nn/nn.h"

#include <math.h>

/* torch.nn.init.xavier_uniform_ (gain 1): U(−a, a), a = sqrt(6 / (fan_in + fan_out)); the
 * reference encoder's convolutions (reference-code §2). */
void nn_init_xavier(nn_real *w, size_t n, int fan_in, int fan_out, cnc_rng_t *rng)
{
    double a = sqrt(6.0 / ((double)fan_in + (double)fan_out));
    for (size_t i = 0; i < n; i++) w[i] = (nn_real)cnc_rng_range(rng, -a, a);
}

/* PyTorch's default nn.Linear weight (kaiming_uniform with a = sqrt(5)) and bias, and every nn.LSTM
 * parameter (fan_in = hidden size there) all reduce to U(−1/sqrt(fan_in), 1/sqrt(fan_in)). */
void nn_init_uniform_fan(nn_real *w, size_t n, int fan_in, cnc_rng_t *rng)
{
    double a = 1.0 / sqrt((double)fan_in);
    for (size_t i = 0; i < n; i++) w[i] = (nn_real)cnc_rng_range(rng, -a, a);
}
