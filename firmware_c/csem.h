/* C semantics of the core's integer arithmetic (mirror of firmware_py/core/csem.py).
 *
 * The Python reference writes the places where Python and C disagree once; these are the same helpers in C:
 * - the millisecond clock is a 32-bit unsigned counter that wraps; times are compared only through
 *   idm_elapsed_ms(now, then), the difference read as a signed 32-bit value (negative: the clock went back);
 * - event counters are int32_t and saturate at INT32_MAX (idm_sat_add), never wrap;
 * - integer division and modulo only on non-negative operands (idm_mod_nonneg);
 * - rounding is floor(x + 0.5) (idm_round_half_up_d), written without <math.h> for the ranges it is used on.
 */
#ifndef IDM_CSEM_H
#define IDM_CSEM_H

#include <stdbool.h>
#include <stdint.h>
#if defined(__ARM_FEATURE_DSP) && defined(__GNUC__) /* the saturating add's intrinsic (idm_sat_add, below) */
#include <arm_acle.h>
#endif

#define IDM_I32_MAX ((int32_t)0x7FFFFFFF)

/* |x| of a float: one sign-bit operation (GCC's builtin; <math.h>'s fabsf, an inline instruction on the targets,
 * elsewhere). |x| > g is exactly (x > g) || (x < -g) for every x and g (negation is exact; NaN compares false
 * both ways): a test that bounds a value on both sides by the same limit reads it once. */
#if defined(__GNUC__)
#define IDM_FABSF(x) __builtin_fabsf(x)
#else
#include <math.h>
#define IDM_FABSF(x) fabsf(x)
#endif

/* now - then of two 32-bit wrapping clocks, as a signed 32-bit value (well defined for every input: no
 * implementation-defined unsigned-to-signed conversion). */
static inline int32_t idm_elapsed_ms(uint32_t now, uint32_t then)
{
    uint32_t d = now - then;
    int32_t r;
    if (d <= (uint32_t)IDM_I32_MAX) {
        r = (int32_t)d;
    } else {
        uint32_t back = 0xFFFFFFFFu - d; /* d > INT32_MAX: back < 2**31 */
        r = -(int32_t)back;
        r = r - 1;
    }
    return r;
}

/* a mod m in [0, m) for m > 0 and -m < a <= INT32_MAX - m (a difference of two counters in [0, m)):
 * (a + m) % m on non-negative operands (C and Python agree). s = a + m is in (0, INT32_MAX]; below m it is its own
 * remainder, below 2 m the remainder is s - m = a (the difference of two counters is always one of these), and
 * only a larger a takes the division: the same value as (a + m) % m for every such input, without a division
 * per frame. */
static inline int32_t idm_mod_nonneg(int32_t a, int32_t m)
{
    int32_t s = a + m;
    int32_t r;
    if (s < m) {
        r = s;
    } else if (a < m) {
        r = a;
    } else {
        r = s % m;
    }
    return r;
}

/* x + n saturated at INT32_MAX, for a counter x in [0, INT32_MAX] and n >= 0. Written as x > INT32_MAX - n (x + n
 * is INT32_MAX itself at equality): with n a constant, as at most calls, one comparison of x with a constant. On
 * an Arm core with the DSP extension (the Cortex-M4F) the compiler's intrinsic for QADD, the signed saturating
 * add: the same value for these operands (it saturates at INT32_MAX, and at INT32_MIN, which x + n >= 0 never
 * reaches), one instruction instead of a compare, a branch and an add at each of the core's counters. */
#if defined(__ARM_FEATURE_DSP) && defined(__GNUC__)
static inline int32_t idm_sat_add(int32_t x, int32_t n)
{
    return __qadd(x, n);
}
#else
static inline int32_t idm_sat_add(int32_t x, int32_t n)
{
    int32_t r;
    if (x > (IDM_I32_MAX - n)) {
        r = IDM_I32_MAX;
    } else {
        r = x + n;
    }
    return r;
}
#endif

#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
/* floor(y) of a finite double with |y| < 2**62 (callers check the range first). */
static inline int64_t idm_floor_d(double y)
{
    int64_t t = (int64_t)y; /* truncates towards zero */
    if ((double)t > y) {
        t -= 1;
    }
    return t;
}

/* floor(x + 0.5): the core's one rounding rule (x finite, |x| < 2**62). */
static inline int64_t idm_round_half_up_d(double x)
{
    return idm_floor_d(x + 0.5);
}

/* x is neither NaN nor +/-inf (no <math.h>: x - x is 0 only for finite x). */
static inline bool idm_isfinite_f(float x)
{
    return (x == x) && ((x - x) == 0.0f);
}
#endif

#endif
