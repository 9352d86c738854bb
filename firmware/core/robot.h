/*
 * robot.h - one control-loop iteration, hardware-free.
 *
 * The AVR main loop (app/main.c) gathers the inputs (IMU sample, encoder
 * counts, timing), calls robot_step once per tick and applies the outputs
 * (motor duty and direction, timer rate, EEPROM save, reboot). Everything in
 * between lives here, so the host tests drive exactly the code the robot
 * runs:
 *   1. a pending PARAM_SET: checked in the iteration after its receipt (a
 *      rejected one answered then), applied atomically at the start of the
 *      next; its hash, PARAM_ACK and PARAMS_APPLIED follow in the next three
 *   2. the sample, turned into the robot's axes (imu_mount; the encoders'
 *      directions, wiring_reversed): accelerometer angle, gyro rate, Kalman
 *      predict + correct
 *   3. interlocks: IMU, loop timing, calibration, tilt
 *   4. received frames: COMMAND, PARAM_SET, PARAM_GET
 *   5. LQR u plus the identification excitation, saturation, the runaway
 *      guard, the drive's two duties (drive.h; a reversed motor's negated as
 *      they leave); J while ARMED
 *   6. TELEMETRY; HELLO (and TX_OVERFLOW) once per second
 * The motors are driven only when the mode after steps 1-4 is ARMED, so any
 * exit from ARMED stops them in the same iteration.
 */
#ifndef ROBOT_H
#define ROBOT_H

#include <stdint.h>

#include "accel_comp.h"
#include "ctrl.h"
#include "drive.h"
#include "kalman.h"
#include "link.h"
#include "lqr.h"
#include "params.h"
#include "proto_gen.h"

#define FW_MAJOR 1u
#define FW_MINOR 0u
#define FW_PATCH 0u

/* Sensor scales fixed by the hardware contract (ACCEL_CONFIG 0, GYRO_CONFIG 0). */
#define ROBOT_GYRO_LSB_PER_DPS 131.0f
/* Bytes of received data decoded per iteration at most: protocol/c's decoder costs ~230 AVR
 * cycles a byte, so this bounds it to ~350 us (a PARAM_SET frame arrives over 5 iterations). */
#define ROBOT_RX_BUDGET 24u
/*
 * Encoder fault: in position hold, a wheel whose count did not change over
 * 1/4 s (loop_hz / 4 iterations, not necessarily consecutive) of hard drive,
 * |u_sat| >= u_max / 2, is dead: EVENT ENCODER_FALLBACK and the 2-state law
 * (robot.c watch_encoders). A wheel on the ground moves a count within a
 * few ms at that force, so healthy encoders never get near it. In the
 * fallback, 1/4 s of hard drive on end is FAULT ENCODER (the robot is lost).
 *
 * Runaway guard: while ARMED, an up/down count of the iterations in which
 * either wheel turned faster than wheel_speed_max_mps (+1 beyond, -1 within,
 * never below 0) reaching runaway_ms worth of iterations is FAULT RUNAWAY.
 * Counting down instead of restarting keeps a speed that hovers at the limit
 * (its count per tick alternating around it) from resetting the guard.
 *
 * Excitation for identification (excite_amp_n > 0): while ARMED, u gets
 * +-excite_amp_n from a maximal-length 16-bit Galois LFSR (taps 0xB400, one
 * bit per excite_bit_ms rounded to whole periods, the bit is its low bit after
 * the shift: 1 -> +, 0 -> -). It restarts from excite_seed at every ARM, and
 * stops with ARMED (DISARM or any fault). TELEMETRY.u includes it.
 */

/* What the IMU read of this iteration gave. */
enum robot_imu_status {
    ROBOT_IMU_OK = 0,      /* a fresh sample */
    ROBOT_IMU_NONE = 1,    /* no read was due yet (first tick after boot) */
    ROBOT_IMU_TIMEOUT = 2, /* the read did not complete, NACK or bus error */
    ROBOT_IMU_WHOAMI = 3   /* init only: the chip is not an MPU6050 */
};

typedef struct {
    uint8_t imu_status;        /* enum robot_imu_status */
    int16_t ax, ay, az;        /* raw accelerometer counts */
    int16_t gx, gy, gz;        /* raw gyro counts */
    uint32_t t_us;             /* MCU clock when the sample was taken */
    int32_t enc_left, enc_right;
    uint16_t ticks;            /* timer ticks since the previous iteration (1 = on time) */
    uint8_t late;              /* the tick was already due when the loop got to it (overrun) */
    uint16_t loop_us_prev;     /* CPU time of the previous iteration */
    uint16_t batt_adc;         /* ADC1 (battery divider), 0..1023, of the previous iteration */
} robot_in_t;

typedef struct {
    uint8_t motors_on; /* 0: duty 0 and all direction pins low */
    int16_t duty_left, duty_right; /* -255..255: |duty| on ENA/ENB, > 0 IN1/IN3 high (toward +x) */
    uint16_t new_loop_hz; /* non-zero: reprogram the tick, then robot_set_period */
    uint8_t save;      /* start writing robot_t.image to EEPROM, then robot_eeprom_done */
    uint8_t reboot;    /* drain TX, then reset through the watchdog */
    uint8_t imu_reinit; /* set up the IMU again, then robot_imu_reinit */
} robot_out_t;

typedef struct {
    /* Read one received byte into *b; 1 when there was one. */
    uint8_t (*rx)(void *ctx, uint8_t *b);
    link_write_fn tx;
    void *ctx;
} robot_io_t;

typedef struct {
    proto_params_t params; /* applied */
    uint32_t param_hash;   /* FNV-1a of params (kept: ~7000 cycles to compute) */
    /*
     * A received PARAM_SET: the next iteration checks it (a rejected one is
     * answered then), the one after applies it. Its payload is in the frame decoder's buffer,
     * which stays put because no byte is fed until it has been handled (the
     * RX loop stops at it). NULL: none.
     */
    const uint8_t *pending_payload;
    uint8_t pending_checked; /* it passed the check last iteration: apply it now */
    /*
     * After a PARAM_SET is applied its follow-up is spread over the next
     * iterations, each well inside the period: 1 = compute the new hash,
     * 2 = send PARAM_ACK, 3 = send PARAMS_APPLIED, 4 = done. RX pauses meanwhile.
     */
    uint8_t param_stage;
    uint16_t param_request;
    uint8_t saving;
    uint8_t param_source, reset_cause;
    uint8_t imu_fault_latched;
    kf_t kf;
    ctrl_t ctrl;
    link_t link;                         /* also holds the io context */
    uint8_t (*rx)(void *ctx, uint8_t *b); /* from robot_io_t */
    float dt_s;
    drive_t drive; /* u -> the two duties through the motor model */
    /*
     * The LQR in loop units, so the loop does no unit conversion: state =
     * (x: left + right counts, xdot: their change per tick, phi: deg,
     * phidot: deg/s); gains and weights scaled to match, weights times dt.
     */
    lqr_gains_t k_loop;
    lqr_weights_t w_loop;
    uint8_t use_x; /* any of k_x, k_xdot, q_x, q_xdot non-zero: position hold wanted */
    int32_t enc_sum_prev;
    /*
     * Position hold (see robot_step, step 5). x is measured from x_zero, the
     * encoder sum where the x terms entered the law: set at ARM, and again
     * when use_x turns on while ARMED, so the switch is bumpless.
     * x_held: the last iteration drove the motors with the x terms.
     */
    int32_t x_zero;
    uint8_t x_held;
    /*
     * Encoder watch while x_held: per wheel, the hard-driven iterations
     * (|u_sat| >= u_max / 2) since its count last changed. enc_fallback: the
     * wheels found dead (bit 0 left, bit 1 right); non-zero = the 2-state law
     * until the robot leaves ARMED.
     */
    uint8_t enc_seen_left, enc_seen_right; /* low bytes of the counts last seen */
    uint8_t enc_stuck_left, enc_stuck_right;
    uint8_t enc_fallback;
    uint8_t lost_n; /* in the fallback: consecutive hard-driven iterations (FAULT ENCODER) */
    accomp_t accomp; /* wheel acceleration taken out of ax before the filter */
    /*
     * Wiring (derive_wiring): the chip axis read as robot ax, as az and as gy, each the
     * byte offset of its robot_in_t member and a sign (imu_neg bit 0 ax, 1 az, 2 gy:
     * negate), and params.wiring_reversed's bits.
     */
    uint8_t imu_ax, imu_az, imu_gy, imu_neg;
    uint8_t reversed;
    /* Runaway guard (robot.h above): counts per tick allowed, iterations it may last. */
    uint16_t run_prev_left, run_prev_right; /* low 16 bits of the last iteration's counts */
    int16_t run_lim;
    uint16_t run_len, run_n;
    /* Excitation: the LFSR, iterations per bit, iterations left of this bit, its force. */
    uint16_t ex_lfsr, ex_bit_len, ex_bit_n;
    uint8_t ex_on; /* excite_amp_n != 0 */
    float ex_u;
    /* Motor test (bring-up): the motor driven (0 none, 1 left, 2 right), its duty (+ forward,
     * -255..255), iterations left, and how many one command gives (PROTO_MOTOR_TEST_HOLD_MS). */
    uint8_t mt_side;
    int16_t mt_duty;
    uint16_t mt_left, mt_hold;
    float u, J;
    uint16_t period_us;
    uint16_t hello_ticks;       /* ticks until the next heartbeat */
    uint16_t overruns;
    uint16_t tx_dropped_reported;
    uint32_t uptime_us_frac;    /* sub-millisecond remainder of the uptime */
    uint32_t uptime_ms;
    uint8_t image[PARAMS_IMAGE_LEN]; /* EEPROM image being saved */
} robot_t;

/*
 * Boot: parameters from the EEPROM image (or defaults), HELLO + BOOT event,
 * then CALIBRATING, or FAULT for a bad IMU (imu_status TIMEOUT/WHOAMI) or a
 * watchdog reset. period_us is the tick period the timer runs at.
 */
void robot_init(robot_t *r, const robot_io_t *io, const uint8_t *eeprom_image,
                uint8_t reset_cause, uint8_t imu_status, uint16_t period_us);

/* The actual tick period after (re)programming the timer for params.loop_hz. */
void robot_set_period(robot_t *r, uint16_t period_us);

/* One control-loop iteration. */
void robot_step(robot_t *r, const robot_in_t *in, robot_out_t *out);

/* The EEPROM write requested by out->save finished (ok: read back equal). */
void robot_eeprom_done(robot_t *r, uint8_t ok);

/* Result of the IMU set-up requested by out->imu_reinit (enum robot_imu_status). */
void robot_imu_reinit(robot_t *r, uint8_t imu_status);

#endif
