/*
 * fastmath.c - see fastmath.h.
 */
#include "fastmath.h"

/* A&S 4.4.49 coefficients for atan(t), 0 <= t <= 1, pre-scaled to degrees. */
#define FM_A1 (0.9998660f * FM_DEG_PER_RAD)
#define FM_A3 (-0.3302995f * FM_DEG_PER_RAD)
#define FM_A5 (0.1801410f * FM_DEG_PER_RAD)
#define FM_A7 (-0.0851330f * FM_DEG_PER_RAD)
#define FM_A9 (0.0208351f * FM_DEG_PER_RAD)

float fm_atan2_deg(float y, float x)
{
    const float ay = y < 0.0f ? -y : y;
    const float ax = x < 0.0f ? -x : x;
    if (ax == 0.0f && ay == 0.0f) {
        return 0.0f;
    }
    /* Reduce to t = min/max in [0, 1] so the polynomial stays on its interval. */
    const int steep = ay > ax;
    const float t = steep ? ax / ay : ay / ax;
    const float t2 = t * t;
    float a = t * (FM_A1 + t2 * (FM_A3 + t2 * (FM_A5 + t2 * (FM_A7 + t2 * FM_A9))));
    if (steep) {
        a = 90.0f - a; /* atan(1/t) = 90 - atan(t) for t > 0 */
    }
    if (x < 0.0f) {
        a = 180.0f - a;
    }
    return y < 0.0f ? -a : a;
}
