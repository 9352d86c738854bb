/*
 * ctrl.c - see ctrl.h.
 */
#include "ctrl.h"

#include <stddef.h>

#include "fastmath.h"

static void set_mode(ctrl_t *c, uint8_t mode, uint8_t fault)
{
    if (c->mode == mode && c->fault == fault) {
        return;
    }
    c->mode = mode;
    c->fault = fault;
    if (c->notify != NULL) {
        c->notify(c->ctx, mode, fault);
    }
}

void ctrl_init(ctrl_t *c, ctrl_notify_fn notify, void *ctx)
{
    c->mode = PROTO_MODE_DISARMED;
    c->fault = PROTO_FAULT_NONE;
    c->overrun_streak = 0;
    c->calib_n = 0;
    c->calib_len = 0;
    c->calib_bias_dps = 0.0f;
    c->calib_angle_deg = 0.0f;
    c->notify = notify;
    c->ctx = ctx;
}

void ctrl_fault(ctrl_t *c, uint8_t fault)
{
    if (c->mode != PROTO_MODE_FAULT) {
        set_mode(c, PROTO_MODE_FAULT, fault);
    }
}

static void calib_restart(ctrl_t *c)
{
    c->calib_n = 0;
    c->calib_rate_sum = 0.0f;
    c->calib_angle_sum = 0.0f;
}

uint8_t ctrl_calibrate(ctrl_t *c, uint16_t calib_len)
{
    if (c->mode == PROTO_MODE_FAULT) {
        return PROTO_CMD_STATUS_REFUSED_FAULT;
    }
    if (c->mode == PROTO_MODE_ARMED) {
        return PROTO_CMD_STATUS_REFUSED_MODE;
    }
    c->calib_len = calib_len ? calib_len : 1u;
    calib_restart(c);
    set_mode(c, PROTO_MODE_CALIBRATING, PROTO_FAULT_NONE);
    return PROTO_CMD_STATUS_OK;
}

uint8_t ctrl_arm(ctrl_t *c, float angle_deg, float window_deg)
{
    if (c->mode == PROTO_MODE_FAULT) {
        return PROTO_CMD_STATUS_REFUSED_FAULT;
    }
    if (c->mode != PROTO_MODE_READY) {
        return PROTO_CMD_STATUS_REFUSED_MODE;
    }
    /* Written so that a NaN angle is refused too. */
    if (!(angle_deg <= window_deg && angle_deg >= -window_deg)) {
        return PROTO_CMD_STATUS_REFUSED_TILT;
    }
    c->overrun_streak = 0;
    set_mode(c, PROTO_MODE_ARMED, PROTO_FAULT_NONE);
    return PROTO_CMD_STATUS_OK;
}

void ctrl_disarm(ctrl_t *c)
{
    c->overrun_streak = 0;
    set_mode(c, PROTO_MODE_DISARMED, PROTO_FAULT_NONE);
}

uint8_t ctrl_calib_sample(ctrl_t *c, float gyro_rate_dps, float acc_angle_deg)
{
    if (c->mode != PROTO_MODE_CALIBRATING) {
        return 0;
    }
    if (c->calib_n == 0) {
        c->calib_rate_min = gyro_rate_dps;
        c->calib_rate_max = gyro_rate_dps;
    }
    if (gyro_rate_dps < c->calib_rate_min) {
        c->calib_rate_min = gyro_rate_dps;
    }
    if (gyro_rate_dps > c->calib_rate_max) {
        c->calib_rate_max = gyro_rate_dps;
    }
    /* Moved during the window (or a NaN): the mean would not be the bias. Start over. */
    if (!(c->calib_rate_max - c->calib_rate_min <= CTRL_CALIB_MAX_SPREAD_DPS)) {
        calib_restart(c);
        return 0;
    }
    c->calib_rate_sum += gyro_rate_dps;
    c->calib_angle_sum += acc_angle_deg;
    if (++c->calib_n < c->calib_len) {
        return 0;
    }
    const float inv_n = 1.0f / (float)c->calib_n; /* once per calibration, not per loop */
    c->calib_bias_dps = c->calib_rate_sum * inv_n;
    c->calib_angle_deg = c->calib_angle_sum * inv_n;
    set_mode(c, PROTO_MODE_READY, PROTO_FAULT_NONE);
    return 1;
}

void ctrl_check_tilt(ctrl_t *c, float angle_deg, float cutoff_deg)
{
    if (c->mode == PROTO_MODE_ARMED && fm_abs_gt(angle_deg, cutoff_deg)) { /* NaN trips it too */
        ctrl_fault(c, PROTO_FAULT_TILT);
    }
}

void ctrl_loop_timing(ctrl_t *c, uint8_t late)
{
    if (!late) {
        c->overrun_streak = 0;
        return;
    }
    if (c->overrun_streak < 255u) {
        c->overrun_streak++;
    }
    if (c->overrun_streak >= CTRL_OVERRUN_STREAK) {
        ctrl_fault(c, PROTO_FAULT_OVERRUN);
    }
}
