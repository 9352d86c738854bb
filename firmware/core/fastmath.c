/*
 * fastmath.c - see fastmath.h.
 */
#include "fastmath.h"

#include <string.h>

uint32_t fm_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

uint8_t fm_abs_gt(float v, float limit)
{
    return (fm_bits(v) & 0x7FFFFFFFUL) > fm_bits(limit);
}

/*
 * atan(t) ~ t (c1 + c3 t^2 + c5 t^4 + c7 t^6) on [0, 1]: minimax (Lawson
 * iterations on a dense grid), max |error| 8.14e-5 rad; pre-scaled to degrees.
 */
#define FM_C1 (0.99921388f * FM_DEG_PER_RAD)
#define FM_C3 (-0.32117568f * FM_DEG_PER_RAD)
#define FM_C5 (0.14626621f * FM_DEG_PER_RAD)
#define FM_C7 (-0.03898768f * FM_DEG_PER_RAD)

float fm_atan2_deg(int16_t y, int16_t x)
{
    /* int32 so that -32768 has a magnitude */
    const int32_t ay = y < 0 ? -(int32_t)y : (int32_t)y;
    const int32_t ax = x < 0 ? -(int32_t)x : (int32_t)x;
    if (ax == 0 && ay == 0) {
        return 0.0f;
    }
    /* Reduce to t = min/max in [0, 1] so the polynomial stays on its interval. */
    const uint8_t steep = ay > ax;
    const float t = steep ? (float)ax / (float)ay : (float)ay / (float)ax;
    const float t2 = t * t;
    float a = t * (FM_C1 + t2 * (FM_C3 + t2 * (FM_C5 + t2 * FM_C7)));
    if (steep) {
        a = 90.0f - a; /* atan(1/t) = 90 - atan(t) for t > 0 */
    }
    if (x < 0) {
        a = 180.0f - a;
    }
    return y < 0 ? -a : a;
}
