/* cnc_half.c — binary16 <-> binary32 (cnc_half.h). */
#include "util/cnc_half.h"

#include <math.h>
#include <string.h>

uint16_t cnc_float_to_half(float f)
{
    uint32_t x;
    memcpy(&x, &f, sizeof x);
    uint16_t sign = (uint16_t)((x >> 16) & 0x8000u);
    uint32_t exp = (x >> 23) & 0xffu, man = x & 0x7fffffu;
    if (exp == 0xffu) /* inf stays inf; a NaN keeps its top payload bits and is made quiet */
        return (uint16_t)(sign | 0x7c00u | (man ? 0x200u | (man >> 13) : 0));
    int e = (int)exp - 127 + 15; /* the half's biased exponent */
    if (e >= 31)
        return (uint16_t)(sign | 0x7c00u);
    if (e <= 0) {
        /* a subnormal half h * 2^-24: h = the 24-bit significand >> (14 - e); below 2^-25 (e <
         * -10) everything rounds to zero, including the float's own subnormals (exp 0) */
        if (e < -10)
            return sign;
        man |= 0x800000u;
        int shift = 14 - e; /* 14 .. 24 */
        uint32_t h = man >> shift, rem = man & ((1u << shift) - 1), halfway = 1u << (shift - 1);
        if (rem > halfway || (rem == halfway && (h & 1u)))
            h++; /* may become the smallest normal (0x400): still the right bits */
        return (uint16_t)(sign | h);
    }
    uint32_t h = ((uint32_t)e << 10) | (man >> 13), rem = man & 0x1fffu;
    if (rem > 0x1000u || (rem == 0x1000u && (h & 1u)))
        h++; /* a carry out of the significand bumps the exponent, up to infinity (0x7c00) */
    return (uint16_t)(sign | h);
}

float cnc_half_to_float(uint16_t h)
{
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16, exp = (h >> 10) & 0x1fu, man = h & 0x3ffu, x;
    if (exp == 0) { /* zero or subnormal: man * 2^-24, exact in a float */
        float v = ldexpf((float)man, -24);
        return sign ? -v : v;
    }
    if (exp == 31)
        x = sign | 0x7f800000u | (man << 13);
    else
        x = sign | ((exp + 112u) << 23) | (man << 13);
    float f;
    memcpy(&f, &x, sizeof f);
    return f;
}

int cnc_half_is_nonfinite(uint16_t h)
{
    return (h & 0x7c00u) == 0x7c00u;
}
