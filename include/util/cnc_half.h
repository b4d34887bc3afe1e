/* cnc_half.h — IEEE 754 binary16 ("half precision") <-> binary32, by hand: the weights-only
 * checkpoints (model_save_fp16, docs/checkpoint.md) store the parameters this way, and C11 has
 * no half type. Bit patterns only: no FPU mode, so the same weights give the same file on every
 * host. */
#ifndef CNC_HALF_H
#define CNC_HALF_H

#include <stdint.h>

#define CNC_HALF_MAX 65504.0f /* the largest finite half */

/* f rounded to the nearest half, ties to even (IEEE's default rounding): subnormal halves are
 * produced (down to 2^-24), magnitudes that round past CNC_HALF_MAX become infinity, a NaN stays
 * a (quiet) NaN with its sign. */
uint16_t cnc_float_to_half(float f);
/* Exact: every half is a float. */
float cnc_half_to_float(uint16_t h);
/* 1 if h is infinite or NaN (exponent bits all ones). */
int cnc_half_is_nonfinite(uint16_t h);

#endif
