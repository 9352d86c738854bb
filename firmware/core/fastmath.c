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

/* The table lives in flash on the AVR (2 KiB of RAM could not spare 514 B): two LPM
 * loads per entry, what avr-libc's pgm_read_word does, without its header in the
 * portable core. */
#if defined(__AVR__)
#define FM_FLASH __attribute__((__progmem__))
static inline uint16_t fm_rom16(const uint16_t *a)
{
    uint16_t v;
    __asm__("lpm %A0, Z+\n\tlpm %B0, Z" : "=&r"(v), "+z"(a));
    return v;
}
#else
#define FM_FLASH
#define fm_rom16(a) (*(a))
#endif

/*
 * fm_atan_tab[i] = round(atan(i / 256) * 180 / pi * 1024), i = 0 .. 256: atan on [0, 1]
 * in 2^-10 degree (45 deg = 46080, so an entry fits 16 bits). Made by
 *   python3 -c "import math; print([round(math.degrees(math.atan(i / 256)) * 1024)
 *                                   for i in range(257)])"
 * and test_fastmath checks every entry against libm.
 */
static const uint16_t FM_FLASH fm_atan_tab[FM_ATAN_TAB_N + 1] = {
    0, 229, 458, 688, 917, 1146, 1375, 1604, 1833, 2062, 2291, 2519,
    2748, 2977, 3205, 3434, 3662, 3890, 4119, 4347, 4574, 4802, 5030, 5257,
    5484, 5711, 5938, 6165, 6392, 6618, 6844, 7070, 7296, 7522, 7747, 7972,
    8197, 8421, 8646, 8870, 9094, 9317, 9541, 9764, 9986, 10209, 10431, 10653,
    10875, 11096, 11317, 11537, 11758, 11977, 12197, 12416, 12635, 12854, 13072, 13290,
    13507, 13724, 13941, 14157, 14373, 14589, 14804, 15018, 15233, 15447, 15660, 15873,
    16086, 16298, 16510, 16721, 16932, 17142, 17352, 17561, 17771, 17979, 18187, 18395,
    18602, 18809, 19015, 19220, 19426, 19630, 19835, 20038, 20242, 20444, 20647, 20848,
    21049, 21250, 21450, 21650, 21849, 22048, 22246, 22443, 22640, 22837, 23032, 23228,
    23423, 23617, 23811, 24004, 24196, 24389, 24580, 24771, 24962, 25151, 25341, 25529,
    25718, 25905, 26092, 26279, 26465, 26650, 26835, 27019, 27203, 27386, 27568, 27750,
    27931, 28112, 28292, 28472, 28651, 28829, 29007, 29185, 29361, 29537, 29713, 29888,
    30062, 30236, 30409, 30582, 30754, 30926, 31096, 31267, 31437, 31606, 31774, 31942,
    32110, 32276, 32443, 32608, 32774, 32938, 33102, 33265, 33428, 33590, 33752, 33913,
    34073, 34233, 34393, 34551, 34710, 34867, 35024, 35181, 35337, 35492, 35647, 35801,
    35955, 36108, 36260, 36412, 36564, 36714, 36865, 37014, 37164, 37312, 37460, 37608,
    37755, 37901, 38047, 38192, 38337, 38481, 38625, 38768, 38911, 39053, 39194, 39335,
    39476, 39616, 39755, 39894, 40032, 40170, 40307, 40444, 40580, 40716, 40851, 40986,
    41120, 41253, 41386, 41519, 41651, 41783, 41914, 42044, 42174, 42304, 42433, 42562,
    42690, 42817, 42944, 43071, 43197, 43322, 43448, 43572, 43696, 43820, 43943, 44066,
    44188, 44310, 44431, 44552, 44672, 44792, 44911, 45030, 45149, 45267, 45384, 45501,
    45618, 45734, 45850, 45965, 46080,
};

uint16_t fm_atan_tab_entry(uint16_t i)
{
    return fm_rom16(fm_atan_tab + (i > FM_ATAN_TAB_N ? FM_ATAN_TAB_N : i));
}

/*
 * round(num * 2^16 / den) for 0 <= num < den <= 32768: restoring division, one quotient
 * bit per step (the library's 32-bit division would cost ~600 cycles for the same 16 bits;
 * den <= 2^15 keeps the doubled remainder inside 16 bits).
 */
static uint16_t frac_q16(uint16_t num, uint16_t den)
{
    uint16_t q = 0, rem = num;
    for (uint8_t i = 0; i < 16u; i++) {
        rem <<= 1;
        q <<= 1;
        if (rem >= den) {
            rem -= den;
            q |= 1u;
        }
    }
    /* rem / den is the fraction left over: round half up (q + 1 <= 65535 since num < den) */
    return (uint16_t)(q + (rem >= den - rem));
}

int32_t fm_atan2_fixed(int16_t y, int16_t x)
{
    /* uint16 magnitudes, so that -32768 has one */
    const uint16_t ay = y < 0 ? (uint16_t)-(uint16_t)y : (uint16_t)y;
    const uint16_t ax = x < 0 ? (uint16_t)-(uint16_t)x : (uint16_t)x;
    if ((ax | ay) == 0u) {
        return 0;
    }
    /* atan(t) with t = min / max in [0, 1], 2^-18 degree: 45 deg is 45 * 2^18 exactly at
     * t = 1, else the table's two neighbours of t, linearly (t in 1/65536: the index is its
     * high byte, the weight its low byte). */
    const uint8_t steep = ay > ax;
    uint32_t a;
    if (ax == ay) {
        a = 45UL << FM_ATAN_FRAC_BITS;
    } else {
        const uint16_t t = steep ? frac_q16(ax, ay) : frac_q16(ay, ax);
        const uint8_t i = (uint8_t)(t >> 8), w = (uint8_t)t;
        const uint16_t lo = fm_rom16(fm_atan_tab + i);
        /* neighbours differ by at most 229 units (at t = 0): an 8 x 8-bit product, unsigned
         * (uint8 * uint8 is an int product, 16 bits on the AVR: up to 58,395 overflows it) */
        const uint8_t d = (uint8_t)(fm_rom16(fm_atan_tab + i + 1) - lo);
        a = ((uint32_t)lo << 8) + (uint16_t)((uint16_t)d * w);
    }
    /* the octants: integer work on the magnitude; 180 deg = 47,185,920 units */
    if (steep) {
        a = (90UL << FM_ATAN_FRAC_BITS) - a; /* atan(1/t) = 90 - atan(t) for t > 0 */
    }
    if (x < 0) {
        a = (180UL << FM_ATAN_FRAC_BITS) - a;
    }
    /* rounded to the angle unit on the magnitude, so that the sign is symmetric */
    const uint32_t half = 1UL << (FM_ATAN_FRAC_BITS - FM_ANGLE_FRAC_BITS - 1);
    const int32_t m = (int32_t)((a + half) >> (FM_ATAN_FRAC_BITS - FM_ANGLE_FRAC_BITS));
    return y < 0 ? -m : m;
}

float fm_atan2_deg(int16_t y, int16_t x)
{
    return fm_fixed_to_float(fm_atan2_fixed(y, x), FM_ANGLE_FRAC_BITS);
}
