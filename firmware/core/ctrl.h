/*
 * ctrl.h - the controller's mode machine and its interlocks.
 *
 *   DISARMED --CALIBRATE (or boot)--> CALIBRATING --still for 1 s--> READY
 *   READY --ARM, |phi| <= arm window--> ARMED
 *   ARMED --DISARM--> DISARMED
 *   any --fault--> FAULT (latched) --DISARM--> DISARMED
 *
 * Faults: TILT (|phi| beyond the cut-off while ARMED), IMU_TIMEOUT (a sample
 * did not arrive), IMU_WHOAMI (wrong chip id at init), OVERRUN (a streak of
 * CTRL_OVERRUN_STREAK late iterations), WATCHDOG (booted from a watchdog reset).
 * The motors may run only in ARMED (ctrl_motors_on); every transition calls
 * the notify hook so the caller can report it in the same iteration.
 */
#ifndef CTRL_H
#define CTRL_H

#include <stdint.h>

#include "proto_gen.h"

/* Consecutive late iterations that count as a broken loop. */
#define CTRL_OVERRUN_STREAK 10u
/* A still robot: the gyro rate stays within this band over the calibration window. */
#define CTRL_CALIB_MAX_SPREAD_DPS 4.0f

typedef void (*ctrl_notify_fn)(void *ctx, uint8_t mode, uint8_t fault);

typedef struct {
    uint8_t mode;  /* enum proto_mode */
    uint8_t fault; /* enum proto_fault, NONE unless mode is FAULT */
    uint8_t overrun_streak;
    uint16_t calib_n;   /* samples so far */
    uint16_t calib_len; /* samples needed (1 s at the loop rate) */
    float calib_rate_sum, calib_angle_sum, calib_rate_min, calib_rate_max;
    float calib_bias_dps;  /* result of the last calibration */
    float calib_angle_deg; /* mean accelerometer angle during it */
    ctrl_notify_fn notify;
    void *ctx;
} ctrl_t;

/* Start DISARMED; notify (may be NULL) is called on every later transition. */
void ctrl_init(ctrl_t *c, ctrl_notify_fn notify, void *ctx);

/* Enter FAULT with this code; a fault already latched is kept (the first cause wins). */
void ctrl_fault(ctrl_t *c, uint8_t fault);

/* Begin (or restart) a calibration of calib_len samples. Refused in ARMED and FAULT. */
uint8_t ctrl_calibrate(ctrl_t *c, uint16_t calib_len);

/* ARM: only from READY and only with |angle_deg| <= window_deg. Returns a CommandStatus. */
uint8_t ctrl_arm(ctrl_t *c, float angle_deg, float window_deg);

/* DISARM: from any mode (the only way out of FAULT). */
void ctrl_disarm(ctrl_t *c);

/* One calibration sample; returns 1 when the calibration completed (mode is READY). */
uint8_t ctrl_calib_sample(ctrl_t *c, float gyro_rate_dps, float acc_angle_deg);

/* Tilt interlock: in ARMED, |angle_deg| > cutoff_deg latches FAULT TILT. */
void ctrl_check_tilt(ctrl_t *c, float angle_deg, float cutoff_deg);

/* Loop timing: a streak of CTRL_OVERRUN_STREAK late iterations latches FAULT OVERRUN. */
void ctrl_loop_timing(ctrl_t *c, uint8_t late);

/* Motors may be driven only while ARMED. */
static inline uint8_t ctrl_motors_on(const ctrl_t *c)
{
    return c->mode == PROTO_MODE_ARMED;
}

#endif
