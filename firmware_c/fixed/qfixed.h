/* Integer arithmetic of the fixed-point cores (mirror of the helpers of firmware_py/core/fixed/model_fdi_q.py).
 *
 * Integer only: this build has no float type (docs/porting.md, "The C fixed-point build"). Every state and
 * calibration word is an int32_t; arithmetic in int64_t. The one rounding rule is (x m + 2^(s-1)) >> s (round half
 * up); the right shift of a negative int64_t is taken to be arithmetic (GCC, Clang and the Arm compilers define it
 * so). Left shifts of values that can be negative are written as products (a left shift of a negative signed
 * value is undefined in C). */
#ifndef IDQ_QFIXED_H
#define IDQ_QFIXED_H

#include <stdint.h>

#include "qlayout.h"

#define IDQ_I32_MAX ((int32_t)0x7FFFFFFF)
#define IDQ_TRUE ((int32_t)1)
#define IDQ_FALSE ((int32_t)0)
#define IDQ_P2_30 ((int64_t)1073741824) /* 2^30 */
#define IDQ_P2_31 ((int64_t)2147483648) /* 2^31 */

/* x m 2^-sh rounded half up; |x m| < 2^63 by the formats (docs/porting.md, "Fixed point"). */
static inline int64_t idq_mulr(int64_t x, int64_t m, int32_t sh)
{
    const uint32_t s1 = (uint32_t)sh - 1u;
    const uint64_t uhalf = (uint64_t)1u << s1;
    const int64_t half = (int64_t)uhalf;
    return ((x * m) + half) >> sh; /* arithmetic shift of a signed value: the MISRA 10.1 deviation */
}

/* The same for an x that the declared ranges bound in int32 (a stored value, or a sum of stored values whose
 * ranges add up below 2^31: docs/porting.md, "Fixed point"): one 32 x 32 -> 64 multiply-accumulate (SMLAL on the
 * Cortex-M3) in place of a 64 x 64 product; the same value. */
static inline int64_t idq_mulr32(int32_t x, int32_t m, int32_t sh)
{
    const uint32_t s1 = (uint32_t)sh - 1u;
    const uint64_t uhalf = (uint64_t)1u << s1;
    const int64_t half = (int64_t)uhalf;
    return (((int64_t)x * (int64_t)m) + half) >> sh; /* arithmetic shift of a signed value: the MISRA 10.1 deviation */
}

/* x 2^-sh rounded half up. */
static inline int64_t idq_rshr(int64_t x, int32_t sh)
{
    const uint32_t s1 = (uint32_t)sh - 1u;
    const uint64_t uhalf = (uint64_t)1u << s1;
    const int64_t half = (int64_t)uhalf;
    return (x + half) >> sh; /* arithmetic shift of a signed value: the MISRA 10.1 deviation */
}

/* x saturated to [lo, hi]. */
static inline int64_t idq_sat(int64_t x, int64_t lo, int64_t hi)
{
    int64_t r = x;
    if (x > hi) {
        r = hi;
    } else if (x < lo) {
        r = lo;
    } else {
        /* inside */
    }
    return r;
}

/* a counter x in [0, INT32_MAX] plus n >= 0, saturated at INT32_MAX (csem.sat_add). */
static inline int32_t idq_sat_add(int32_t x, int64_t n)
{
    int32_t r;
    if (n >= ((int64_t)IDQ_I32_MAX - (int64_t)x)) {
        r = IDQ_I32_MAX;
    } else {
        r = (int32_t)((int64_t)x + n);
    }
    return r;
}

/* a value already inside a declared int32 range, stored. */
static inline int32_t idq_w(int64_t x)
{
    return (int32_t)x;
}

#endif
