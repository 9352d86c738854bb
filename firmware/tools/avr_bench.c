/*
 * avr_bench.c - cycle counts of the hot paths on the ATmega328P (make bench).
 *
 * Runs each piece with interrupts off, timed with Timer1 at /1 (one count per
 * CPU cycle), and prints "name cycles" lines on the UART (polled), then
 * sleeps with interrupts off so simavr exits. Run it with
 *   simavr -m atmega328p -f 16000000 build/bench.elf
 * The numbers are pure CPU: no ISR (UART, TWI) is counted here.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "avr_mcu_section.h"
#include "fastmath.h"
#include "drive.h"
#include "kalman.h"
#include "lqr.h"
#include "proto_frame.h"
#include "robot.h"

AVR_MCU(F_CPU, "atmega328p");

static void putc_(char c)
{
    while (!(UCSR0A & _BV(UDRE0))) {
    }
    UDR0 = (uint8_t)c;
}

static void puts_(const char *s)
{
    while (*s) {
        putc_(*s++);
    }
}

/* The names stay in flash (PSTR): in RAM they would take the stack that bench_robot's
 * frames need (2 KiB in all). */
static void report(const char *name_P, uint16_t cycles)
{
    char buf[8];
    for (char c; (c = (char)pgm_read_byte(name_P)) != '\0'; name_P++) {
        putc_(c);
    }
    putc_(' ');
    utoa(cycles, buf, 10);
    puts_(buf);
    putc_('\n');
}

#define TIME(name, stmt)                                                                     \
    do {                                                                                     \
        TCNT1 = 0;                                                                           \
        stmt;                                                                                \
        const uint16_t t_ = TCNT1;                                                           \
        report(PSTR(name), t_ - overhead);                                                   \
    } while (0)

static volatile float sink;
static volatile int16_t raw_ax = 1400, raw_az = 16300, raw_gy = -200;
static uint8_t sink_tx(void *ctx, const uint8_t *b, uint8_t n)
{
    (void)ctx;
    (void)b;
    (void)n;
    return 1;
}
static uint8_t no_rx(void *ctx, uint8_t *b)
{
    (void)ctx;
    (void)b;
    return 0;
}

static robot_t robot;
uint16_t probe_t[8];

static uint16_t overhead;
static void bench_robot(void);

/* The filter once P has reached its fixed point (3,499 steps at the paper's tuning and
 * 500 Hz), in a frame of its own like the pieces below. */
static __attribute__((noinline)) void bench_kf_steady(void)
{
    kf_t kf;
    kf_tune(&kf, 0.001f, 0.003f, 1.0f);
    kf_reset(&kf, 0.0f, 0.0f);
    for (uint16_t i = 0; i < 5000u && !kf.steady; i++) {
        kf_step(&kf, 0.5f, 0.0f, 0.002f);
    }
    if (!kf.steady) {
        puts_("no fixed point: ");
    }
    TIME("kf_step (P at its fixed point)",
         sink = kf_step(&kf, 4.9f, (float)raw_gy * (-1.0f / 131.0f), 0.002f));
}

/*
 * fm_atan2_deg as the AVR compiles it (its int is 16 bits, the host's 32: an int product
 * that fits on the host can overflow here) against avr-libc's atan2f, over pseudo-random
 * raw pairs in every octant and the near-diagonal ones: the worst error in micro-degrees
 * (tests/firmware/test_avr_fastmath.py holds it to fastmath.h's bound).
 */
static __attribute__((noinline)) void check_atan2(void)
{
    uint32_t seed = 1u, worst_udeg = 0u;
    for (uint16_t i = 0; i < 3000u; i++) {
        seed = seed * 1103515245u + 12345u;
        const int16_t y = (int16_t)(seed >> 16);
        seed = seed * 1103515245u + 12345u;
        int16_t x = (int16_t)(seed >> 16);
        if ((i & 7u) == 0u) {
            x = (int16_t)(y + (int16_t)(i & 0x70u) - 56); /* near the diagonal: t near 1 */
        }
        float e = fm_atan2_deg(y, x) - atan2f((float)y, (float)x) * 57.2957795f;
        e = e < 0.0f ? -e : e;
        if (e > 180.0f) {
            e = 360.0f - e; /* +-180 are the same angle */
        }
        const uint32_t udeg = (uint32_t)(e * 1e6f);
        worst_udeg = udeg > worst_udeg ? udeg : worst_udeg;
    }
    char buf[12];
    puts_("fm_atan2_deg max error (udeg) ");
    ultoa(worst_udeg, buf, 10);
    puts_(buf);
    putc_('\n');
}

/* The pieces, in a frame of their own: with the robot's frames on top of it the stack would
 * run into .bss (2 KiB of RAM in all). */
static __attribute__((noinline)) void bench_parts(void)
{

    volatile float fa = 1.2345f, fb = 0.987f;
    volatile int16_t iv = 1234;
    float fr;
    TIME("float add", fr = fa + fb);
    sink = fr;
    TIME("float mul", fr = fa * fb);
    sink = fr;
    TIME("float div", fr = fa / fb);
    sink = fr;
    TIME("int16->float", fr = (float)iv);
    sink = fr;
    uint8_t cmp;
    TIME("float compare", cmp = fa < fb);
    sink = cmp;
    TIME("volatile load+store float", fr = fa);
    sink = fr;
    kf_t kf;
    kf_tune(&kf, 0.001f, 0.003f, 1.0f);
    kf_reset(&kf, 0.0f, 0.0f);
    float a = 0.0f;
    TIME("fm_atan2_deg", a = fm_atan2_deg(raw_ax, raw_az));
    sink = a;
    sink = kf_step(&kf, a, 0.0f, 0.002f); /* the first step after a tuning caches Q dt / r */
    TIME("kf_step", sink = kf_step(&kf, a, (float)raw_gy * (-1.0f / 131.0f), 0.002f));
    const lqr_gains_t k = {0.0f, 0.0f, 29.6942f, 4.1158f};
    const lqr_weights_t w = {0.0f, 0.0f, 1650.0f, 25.0f, 3.0f};
    lqr_state_t s = {0.01f, 0.02f, 0.05f, 0.1f};
    float u = 0.0f;
    TIME("lqr_u", u = lqr_u(&k, &s, 1));
    uint8_t fwd;
    int16_t residual64 = 0;
    TIME("lqr_saturate+duty", sink = lqr_duty(lqr_saturate(u, 10.0f), 1632.0f, &residual64, &fwd));
    TIME("lqr_cost_rate", sink = lqr_cost_rate(&w, &s, u, 1));
    {
        proto_params_t dp;
        proto_params_defaults(&dp);
        static drive_t dr;
        drive_init(&dr);
        dp.drive_mode = 0;
        drive_derive(&dr, &dp, 0.002f);
        drive_sense(&dr, 0, 0, 0, 570);
        TIME("drive_duty(mode 0)", drive_duty(&dr, 2.5f));
        dp.drive_mode = 1;
        drive_derive(&dr, &dp, 0.002f);
        drive_sense(&dr, 3, 5, 0, 570); /* the battery refresh (one division) */
        TIME("drive_sense", drive_sense(&dr, 6, 10, 0, 571));
        TIME("drive_duty(mode 1)", drive_duty(&dr, 2.5f));
        TIME("drive_derive", drive_derive(&dr, &dp, 0.002f));
        sink = dr.duty_left;
    }

    proto_telemetry_t t;
    memset(&t, 0x11, sizeof t);
    uint8_t payload[PROTO_TELEMETRY_LEN];
    uint8_t wire[PROTO_WIRE_MAX(PROTO_TELEMETRY_LEN)];
    TIME("proto_pack_telemetry", proto_pack_telemetry(&t, payload));
    TIME("proto_frame_encode(telemetry)",
         proto_frame_encode(PROTO_MSG_TELEMETRY, 1, payload, sizeof payload, wire, sizeof wire));
    uint16_t crc = PROTO_CRC_INIT;
    TIME("proto_crc16(62 B)", crc = proto_crc16(wire, 62));
    sink = crc;

    proto_params_t pp;
    proto_params_defaults(&pp);
    volatile uint32_t hh;
    TIME("params_hash", hh = params_hash(&pp));
    (void)hh;
    uint8_t fld;
    TIME("params_validate", sink = params_validate(&pp, &pp, PROTO_MODE_ARMED, &fld));
    uint8_t setp[PROTO_PARAM_SET_LEN];
    proto_param_set_t ps;
    ps.request_id = 5;
    ps.params = pp;
    proto_pack_param_set(&ps, setp);
    TIME("proto_unpack_param_set", proto_unpack_param_set(setp, sizeof setp, &ps));
    {
        uint8_t w[PROTO_WIRE_MAX(PROTO_PARAM_SET_LEN)];
        const size_t n = proto_frame_encode(PROTO_MSG_PARAM_SET, 1, setp, sizeof setp, w, sizeof w);
        proto_decoder_t d;
        proto_decoder_init(&d);
        proto_frame_t f;
        TIME("decode PARAM_SET frame", for (size_t i = 0; i < n; i++) proto_decoder_feed(&d, w[i], &f));
    }
    link_t l;
    link_init(&l, sink_tx, NULL);
    TIME("link_send_telemetry", link_send_telemetry(&l, &t));
    TIME("link_send(telemetry payload)", link_send(&l, PROTO_MSG_TELEMETRY, payload, sizeof payload));
}

/* Where the last robot_step's cycles went, between its ROBOT_PROBE points. */
static void report_parts(void)
{
    report(PSTR("  apply+timing"), probe_t[1] - probe_t[0]);
    report(PSTR("  sample+kalman+interlocks"), probe_t[2] - probe_t[1]);
    report(PSTR("  rx"), probe_t[3] - probe_t[2]);
    report(PSTR("  lqr+J+duty"), probe_t[4] - probe_t[3]);
    report(PSTR("  telemetry fill"), probe_t[5] - probe_t[4]);
    report(PSTR("  telemetry send"), probe_t[6] - probe_t[5]);
}

static __attribute__((noinline)) void bench_robot(void)
{
    const robot_io_t io = {no_rx, sink_tx, NULL};
    uint8_t img[PARAMS_IMAGE_LEN];
    memset(img, 0xFF, sizeof img);
    robot_init(&robot, &io, img, PROTO_RESET_POWER_ON, ROBOT_IMU_OK, 2000);
    robot_in_t in;
    memset(&in, 0, sizeof in);
    in.imu_status = ROBOT_IMU_OK;
    in.ax = raw_ax;
    in.az = raw_az;
    in.gy = raw_gy;
    in.ticks = 1;
    robot_out_t out;
    TIME("robot_set_period (derive_lqr + drive_derive)", robot_set_period(&robot, 2000u));
    TIME("robot_step(calibrating)", robot_step(&robot, &in, &out));
    /* READY then ARMED: the most expensive mode (J, duty). */
    for (int i = 0; i < 600; i++) {
        robot_step(&robot, &in, &out);
    }
    robot.ctrl.mode = PROTO_MODE_ARMED;
    TIME("robot_step(armed)", robot_step(&robot, &in, &out));
    report_parts();
    robot.use_x = 1; /* a 4-state design: x and xdot terms too */
    TIME("robot_step(armed, 4 states)", robot_step(&robot, &in, &out));
    robot.params.drive_mode = 1; /* the DC-motor drive */
    drive_derive(&robot.drive, &robot.params, robot.dt_s);
    robot_step(&robot, &in, &out); /* its battery refresh */
    TIME("robot_step(armed, 4 states, dc drive)", robot_step(&robot, &in, &out));
    report_parts();
}

int main(void)
{
    UCSR0A = _BV(U2X0);
    UBRR0 = 1;
    UCSR0B = _BV(TXEN0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    TCCR1A = 0;
    TCCR1B = _BV(CS10);
    cli();
    TCNT1 = 0;
    overhead = TCNT1;
    bench_parts();
    check_atan2();
    bench_kf_steady();
    bench_robot();
    puts_("done\n");
    sleep_enable();
    sleep_cpu();
    for (;;) {
    }
}
