/*
 * robot.c - one control-loop iteration, see robot.h.
 */
#include "robot.h"

#include <stddef.h>
#include <string.h>

#include "fastmath.h"
#include "lqr.h"

/* Cycle probes for the AVR bench build (tools/avr_bench.c); nothing otherwise. */
#ifdef ROBOT_PROBE
extern uint16_t probe_t[8];
#else
#define ROBOT_PROBE(i) ((void)0)
#endif

/* The nine LQR floats of PARAMS (k_x .. r) in order, and the loop's gains + weights. */
#define ROBOT_LQR_FLOATS 9u
typedef char robot_lqr_layout_check[(offsetof(proto_params_t, r) - offsetof(proto_params_t, k_x) ==
                                     (ROBOT_LQR_FLOATS - 1u) * sizeof(float) &&
                                     sizeof(lqr_gains_t) + sizeof(lqr_weights_t) ==
                                         ROBOT_LQR_FLOATS * sizeof(float))
                                        ? 1
                                        : -1];

/* Keeps LTO from copying a cold function into every caller (flash is the AVR's scarce
 * resource; -Os alone inlines derive() twice). */
#ifdef __GNUC__
#define ROBOT_COLD __attribute__((noinline))
#else
#define ROBOT_COLD
#endif

/*
 * The IMU mountings (proto_gen.h's table), two bytes each: the forward and left chip axes
 * + 3 in three bits each, the up axis + 3. In flash on the AVR (read at a parameter change
 * only).
 */
#if defined(__AVR__)
#define ROBOT_FLASH __attribute__((__progmem__))
static uint8_t robot_rom(const uint8_t *a)
{
    uint8_t v;
    __asm__("lpm %0, Z" : "=r"(v) : "z"(a));
    return v;
}
#else
#define ROBOT_FLASH
#define robot_rom(a) (*(a))
#endif
#define ROBOT_MOUNT(code, name, f, l, u) \
    {(uint8_t)(((f) + 3) | (((l) + 3) << 3)), (uint8_t)((u) + 3)},
static const ROBOT_FLASH uint8_t robot_mounts[PROTO_IMU_MOUNT_COUNT][2] = {
    PROTO_IMU_MOUNT_TABLE(ROBOT_MOUNT)};

/*
 * EVENT frames carry no text: string literals would live in the AVR's RAM
 * (.data), and code + arg say it all; the station renders the words.
 */
static void event(robot_t *r, uint8_t code, uint8_t level, int32_t arg, float value)
{
    link_send_event(&r->link, code, level, arg, value, NULL);
}

/* ctrl's hook: every transition is reported in the iteration it happens. */
static void on_mode(void *ctx, uint8_t mode, uint8_t fault)
{
    robot_t *r = (robot_t *)ctx;
    r->enc_fallback = 0; /* an encoder fallback lasts until the robot leaves ARMED */
    r->lost_n = 0;
    drive_off(&r->drive); /* the duties' roundings start afresh */
    r->run_n = 0;
    r->ex_u = 0.0f; /* the excitation runs only while ARMED */
    if (mode == PROTO_MODE_ARMED) {
        r->drive.sat = 0; /* saturation is counted per balancing run */
        r->ex_lfsr = r->params.excite_seed; /* each run the same sequence */
        r->ex_bit_n = 0;
    }
    event(r, PROTO_EVENT_MODE_CHANGE, PROTO_LEVEL_INFO, mode, 0.0f);
    if (mode == PROTO_MODE_FAULT) {
        event(r, PROTO_EVENT_FAULT, PROTO_LEVEL_ERROR, fault, 0.0f);
        r->imu_fault_latched =
            (fault == PROTO_FAULT_IMU_TIMEOUT || fault == PROTO_FAULT_IMU_WHOAMI);
    }
}

/* derive_wiring addresses a chip axis as ax or gx plus 2 per axis index. */
typedef char robot_in_axes_check[(offsetof(robot_in_t, ay) == offsetof(robot_in_t, ax) + 2u &&
                                  offsetof(robot_in_t, az) == offsetof(robot_in_t, ax) + 4u &&
                                  offsetof(robot_in_t, gy) == offsetof(robot_in_t, gx) + 2u &&
                                  offsetof(robot_in_t, gz) == offsetof(robot_in_t, gx) + 4u)
                                     ? 1
                                     : -1];

/* Whole loop periods in ms_ milliseconds, at least 1. */
static uint16_t iterations(const robot_t *r, uint16_t ms_)
{
    const uint32_t n = ((uint32_t)ms_ * 1000u + r->period_us / 2u) / r->period_us;
    return n == 0u ? 1u : n > 0xFFFFu ? 0xFFFFu : (uint16_t)n;
}

/* The IMU axes and the reversed leads and encoders of the parameters (robot_t, robot.h). */
static ROBOT_COLD void derive_wiring(robot_t *r)
{
    const uint8_t code = (uint8_t)r->params.imu_mount; /* < PROTO_IMU_MOUNT_COUNT: validated */
    const uint8_t fl = robot_rom(&robot_mounts[code][0]);
    const int8_t fwd = (int8_t)((fl & 7u) - 3), left = (int8_t)(((fl >> 3) & 7u) - 3);
    const int8_t up = (int8_t)(robot_rom(&robot_mounts[code][1]) - 3);
    /* ax along forward, az along up; phi's rate is about robot y, which is left. */
    r->imu_ax = (uint8_t)(offsetof(robot_in_t, ax) + 2u * (uint8_t)((fwd < 0 ? -fwd : fwd) - 1));
    r->imu_az = (uint8_t)(offsetof(robot_in_t, ax) + 2u * (uint8_t)((up < 0 ? -up : up) - 1));
    r->imu_gy =
        (uint8_t)(offsetof(robot_in_t, gx) + 2u * (uint8_t)((left < 0 ? -left : left) - 1));
    r->imu_neg = (uint8_t)((fwd < 0) | ((up < 0) << 1) | ((left < 0) << 2));
    r->reversed = (uint8_t)r->params.wiring_reversed;
}

/*
 * The LQR gains and J weights in loop units (see robot_t.k_loop): the
 * conversions happen here, once per parameter or rate change, instead of
 * four multiplications per iteration.
 *   x_m = sum * m,  xdot = dsum * m / dt,  phi_rad = deg * c,  c = pi / 180
 *   u = -(k_x m sum + k_xdot m/dt dsum + k_phi c deg + k_phidot c dps)
 *   J += (q_x m^2 dt sum^2 + q_xdot m^2/dt dsum^2 + q_phi c^2 dt deg^2 + ...)
 */
static ROBOT_COLD void derive_lqr(robot_t *r)
{
    const proto_params_t *p = &r->params;
    /* x = mean(left, right) / cpr * 2 pi R = (left + right) * pi R / cpr */
    const float m = FM_PI_F * p->wheel_radius_m / (float)p->enc_cpr;
    const float c = FM_RAD_PER_DEG;
    const float dt = r->dt_s;
    const float inv_dt = 1e6f / (float)r->period_us;
    const float mm = m * m, cc_dt = c * c * dt;
    /* k_x .. k_phidot, q_x .. q_phidot, r: nine consecutive floats in PARAMS, scaled one by
     * one in a loop (a third of the flash of nine written-out products). */
    const float scale[ROBOT_LQR_FLOATS] = {m, m * inv_dt, c, c, mm * dt, mm * inv_dt,
                                           cc_dt, cc_dt, dt};
    float v[ROBOT_LQR_FLOATS];
    memcpy(v, (const uint8_t *)p + offsetof(proto_params_t, k_x), sizeof v);
    for (uint8_t i = 0; i < ROBOT_LQR_FLOATS; i++) {
        v[i] *= scale[i];
    }
    memcpy(&r->k_loop, v, sizeof r->k_loop);
    memcpy(&r->w_loop, v + 4, sizeof r->w_loop);
    r->use_x = p->k_x != 0.0f || p->k_xdot != 0.0f || p->q_x != 0.0f || p->q_xdot != 0.0f;
    accomp_set_scale(&r->accomp, m, inv_dt, p->wheel_radius_m);
    drive_derive(&r->drive, p, dt);
    /* Runaway: one wheel's counts per tick at wheel_speed_max_mps, v dt cpr / (2 pi R)
     * (x = mean(left, right) * pi R / cpr per count pair, so one wheel's is m * 2). */
    const float lim = p->wheel_speed_max_mps * dt / (2.0f * m);
    r->run_lim = lim < 32767.0f ? (int16_t)lim : (int16_t)32767;
    r->run_len = iterations(r, p->runaway_ms);
    r->ex_bit_len = iterations(r, p->excite_bit_ms);
    r->ex_on = p->excite_amp_n != 0.0f; /* a byte test in the loop, not a float compare */
    r->mt_hold = iterations(r, PROTO_MOTOR_TEST_HOLD_MS);
}

/* Constants derived from the parameters, so the loop multiplies instead of dividing. */
static ROBOT_COLD void derive(robot_t *r)
{
    kf_tune(&r->kf, r->params.kf_q_angle, r->params.kf_q_bias, r->params.kf_r);
    derive_wiring(r);
    derive_lqr(r);
}

void robot_set_period(robot_t *r, uint16_t period_us)
{
    r->period_us = period_us ? period_us : 1u;
    r->dt_s = (float)r->period_us * 1e-6f;
    derive_lqr(r);
}

static void send_hello(robot_t *r)
{
    proto_hello_t h;
    h.proto_version = PROTO_VERSION;
    h.fw_major = FW_MAJOR;
    h.fw_minor = FW_MINOR;
    h.fw_patch = FW_PATCH;
    h.spec_hash = PROTO_SPEC_HASH;
    h.param_hash = r->param_hash;
    h.loop_hz = r->params.loop_hz;
    h.uptime_ms = r->uptime_ms;
    h.param_source = r->param_source;
    h.reset_cause = r->reset_cause;
    h.mode = r->ctrl.mode;
    h.fault = r->ctrl.fault;
    link_send_hello(&r->link, &h);
}

static void send_param_ack(robot_t *r, uint16_t request_id, uint8_t status, uint8_t field)
{
    proto_param_ack_t a;
    a.request_id = request_id;
    a.status = status;
    a.field = field;
    a.params = r->params;
    a.param_hash = r->param_hash;
    link_send_param_ack(&r->link, &a);
}

void robot_init(robot_t *r, const robot_io_t *io, const uint8_t *eeprom_image,
                uint8_t reset_cause, uint8_t imu_status, uint16_t period_us)
{
    r->rx = io->rx;
    link_init(&r->link, io->tx, io->ctx);
    ctrl_init(&r->ctrl, on_mode, r);
    r->param_source = params_image_load(eeprom_image, &r->params);
    r->param_hash = params_hash(&r->params);
    r->param_stage = 0;
    r->reset_cause = reset_cause;
    r->pending_payload = NULL;
    r->pending_checked = 0;
    r->saving = 0;
    r->imu_fault_latched = 0;
    r->u = 0.0f;
    r->J = 0.0f;
    r->enc_sum_prev = 0;
    r->x_held = 0;
    r->enc_fallback = 0;
    r->lost_n = 0;
    r->run_prev_left = 0u;
    r->run_prev_right = 0u;
    r->run_n = 0;
    r->ex_lfsr = 1u;
    r->ex_bit_n = 0;
    r->ex_u = 0.0f;
    drive_init(&r->drive);
    accomp_reset(&r->accomp);
    r->overruns = 0;
    r->tx_dropped_reported = 0;
    r->uptime_us_frac = 0;
    r->uptime_ms = 0;
    kf_reset(&r->kf, 0.0f, 0.0f);
    r->period_us = period_us ? period_us : 1u;
    r->dt_s = (float)r->period_us * 1e-6f;
    derive(r);
    r->hello_ticks = r->params.loop_hz;

    send_hello(r);
    event(r, PROTO_EVENT_BOOT, PROTO_LEVEL_INFO, reset_cause, 0.0f);
    if (r->param_source != PROTO_PARAM_SOURCE_EEPROM) {
        /* corrupt or an older layout: saved values were lost, which the user should see */
        const uint8_t corrupt = r->param_source != PROTO_PARAM_SOURCE_DEFAULTS;
        event(r, PROTO_EVENT_EEPROM_DEFAULTS, corrupt ? PROTO_LEVEL_WARNING : PROTO_LEVEL_INFO,
              r->param_source, 0.0f);
    }
    if (imu_status == ROBOT_IMU_WHOAMI) {
        ctrl_fault(&r->ctrl, PROTO_FAULT_IMU_WHOAMI);
    } else if (imu_status != ROBOT_IMU_OK) {
        ctrl_fault(&r->ctrl, PROTO_FAULT_IMU_TIMEOUT);
    } else if (reset_cause == PROTO_RESET_WATCHDOG) {
        /* The loop hung last time: stay off until someone has looked (DISARM). */
        ctrl_fault(&r->ctrl, PROTO_FAULT_WATCHDOG);
    } else {
        ctrl_calibrate(&r->ctrl, r->params.loop_hz);
    }
}

void robot_imu_reinit(robot_t *r, uint8_t imu_status)
{
    if (imu_status == ROBOT_IMU_WHOAMI) {
        ctrl_fault(&r->ctrl, PROTO_FAULT_IMU_WHOAMI);
    } else if (imu_status != ROBOT_IMU_OK) {
        ctrl_fault(&r->ctrl, PROTO_FAULT_IMU_TIMEOUT);
    }
}

void robot_eeprom_done(robot_t *r, uint8_t ok)
{
    r->saving = 0;
    event(r, PROTO_EVENT_EEPROM_SAVED, ok ? PROTO_LEVEL_INFO : PROTO_LEVEL_ERROR, ok ? 0 : -1,
          0.0f);
}

/*
 * NUDGE: the position setpoint moves by arg metres (+ forward). x is measured from
 * x_zero, so the setpoint moves by shifting x_zero by arg in loop units
 * (x_m = sum * pi R / cpr, see derive_lqr); the law then drives to it.
 */
static uint8_t nudge(robot_t *r, float arg_m)
{
    if (!r->x_held) {
        return PROTO_CMD_STATUS_REFUSED_MODE; /* not ARMED, paper mode, or encoder fallback */
    }
    /* |arg| > max on the IEEE bits: NaN and +-inf have every exponent bit set, so they are
     * above any finite bound and refused, never rounded. */
    if (fm_abs_gt(arg_m, PROTO_NUDGE_MAX_M)) {
        return PROTO_CMD_STATUS_INVALID_ARG;
    }
    const float sum = arg_m * (float)r->params.enc_cpr / (FM_PI_F * r->params.wheel_radius_m);
    /* Rounded half away from zero (the sign off the bits: 14 B less than a float compare);
     * |sum| <= 0.1 * 60000 / (pi * 0.005) ~ 3.8e5 counts, so an int32 holds it. */
    r->x_zero += (int32_t)(sum + ((int32_t)fm_bits(sum) < 0 ? -0.5f : 0.5f));
    return PROTO_CMD_STATUS_OK;
}

/* Bring-up's motor test: one motor alone, the robot not armed, for mt_hold iterations. */
static uint8_t motor_test(robot_t *r, uint8_t cmd, float arg)
{
    if (r->ctrl.mode != PROTO_MODE_READY && r->ctrl.mode != PROTO_MODE_DISARMED) {
        r->mt_left = 0;
        return PROTO_CMD_STATUS_REFUSED_MODE; /* ARMED or CALIBRATING (FAULT: above) */
    }
    if (fm_abs_gt(arg, PROTO_MOTOR_TEST_DUTY_MAX)) { /* NaN and inf too, as NUDGE's */
        r->mt_left = 0;
        return PROTO_CMD_STATUS_INVALID_ARG;
    }
    const float duty = arg * 255.0f; /* |duty| <= 127.5: an int16 holds it */
    r->mt_duty = (int16_t)(duty + ((int32_t)fm_bits(duty) < 0 ? -0.5f : 0.5f));
    r->mt_side = cmd == PROTO_CMD_MOTOR_TEST_LEFT ? 1u : 2u;
    r->mt_left = r->mt_hold;
    return PROTO_CMD_STATUS_OK;
}

static uint8_t command(robot_t *r, uint8_t cmd, float arg, robot_out_t *out)
{
    /* PING changes nothing, so it is answered in every mode (liveness probe); the heartbeat
     * is due at once, so a station that reopened its port gets a HELLO within an iteration. */
    if (cmd == PROTO_CMD_PING) {
        r->hello_ticks = 0;
        return PROTO_CMD_STATUS_OK;
    }
    if (cmd != PROTO_CMD_MOTOR_TEST_LEFT && cmd != PROTO_CMD_MOTOR_TEST_RIGHT) {
        r->mt_left = 0; /* any other command stops a motor test (DISARM first of all) */
    }
    if (r->ctrl.mode == PROTO_MODE_FAULT && cmd != PROTO_CMD_DISARM) {
        return cmd >= PROTO_CMD_ARM && cmd <= PROTO_CMD_MOTOR_TEST_RIGHT
                   ? PROTO_CMD_STATUS_REFUSED_FAULT
                   : PROTO_CMD_STATUS_UNKNOWN_COMMAND;
    }
    switch (cmd) {
    case PROTO_CMD_ARM: {
        /* Never-checked wiring can make the first ARM a fall: only with the override. */
        if (r->ctrl.mode == PROTO_MODE_READY && !r->params.wiring_confirmed &&
            arg != PROTO_ARM_ARG_UNCONFIRMED_WIRING) {
            return PROTO_CMD_STATUS_REFUSED_WIRING;
        }
        const uint8_t st = ctrl_arm(&r->ctrl, r->kf.angle_deg, r->params.arm_window_deg);
        if (st == PROTO_CMD_STATUS_OK) {
            r->J = 0.0f; /* J measures one balancing run */
        }
        return st;
    }
    case PROTO_CMD_DISARM:
        if (r->ctrl.mode == PROTO_MODE_FAULT && r->imu_fault_latched) {
            out->imu_reinit = 1; /* the next iteration's sample tells whether it is back */
        }
        r->imu_fault_latched = 0;
        ctrl_disarm(&r->ctrl);
        return PROTO_CMD_STATUS_OK;
    case PROTO_CMD_CALIBRATE:
        return ctrl_calibrate(&r->ctrl, r->params.loop_hz);
    case PROTO_CMD_RESET_J:
        r->J = 0.0f;
        return PROTO_CMD_STATUS_OK;
    case PROTO_CMD_NUDGE:
        return nudge(r, arg);
    case PROTO_CMD_MOTOR_TEST_LEFT:
    case PROTO_CMD_MOTOR_TEST_RIGHT:
        return motor_test(r, cmd, arg);
    case PROTO_CMD_SAVE_PARAMS:
        if (r->ctrl.mode == PROTO_MODE_ARMED) {
            return PROTO_CMD_STATUS_REFUSED_MODE; /* EEPROM writes take ~250 ms */
        }
        if (r->saving) {
            return PROTO_CMD_STATUS_EEPROM_ERROR; /* the previous save is still running */
        }
        params_image_build(&r->params, r->image);
        r->saving = 1;
        out->save = 1;
        return PROTO_CMD_STATUS_OK;
    case PROTO_CMD_REBOOT:
        if (r->ctrl.mode == PROTO_MODE_ARMED) {
            return PROTO_CMD_STATUS_REFUSED_MODE;
        }
        out->reboot = 1;
        return PROTO_CMD_STATUS_OK;
    default:
        return PROTO_CMD_STATUS_UNKNOWN_COMMAND;
    }
}

/* Returns 1 when the rest of the received bytes must wait for the next iteration. */
static uint8_t handle_frame(robot_t *r, const proto_frame_t *f, robot_out_t *out)
{
    switch (f->msg_id) {
    case PROTO_MSG_COMMAND: {
        proto_command_t c;
        if (proto_unpack_command(f->payload, f->len, &c) != 0) {
            return 0;
        }
        proto_command_ack_t a;
        a.request_id = c.request_id;
        a.command = c.command;
        a.status = command(r, c.command, c.arg, out);
        a.mode = r->ctrl.mode;
        link_send_command_ack(&r->link, &a);
        return 0;
    }
    case PROTO_MSG_PARAM_GET: {
        proto_param_get_t g;
        if (proto_unpack_param_get(f->payload, f->len, &g) == 0) {
            send_param_ack(r, g.request_id, PROTO_PARAM_STATUS_OK, PROTO_FIELD_NONE);
        }
        return 0;
    }
    case PROTO_MSG_PARAM_SET:
        if (f->len != PROTO_PARAM_SET_LEN) {
            return 0;
        }
        /* Checked and applied (or rejected) at the start of the next iteration: the frame's
         * last bytes, its CRC and COBS pass and the check (~6,000 cycles over the 102-byte
         * block) would not all fit in the iteration that received it. */
        r->pending_payload = f->payload;
        return 1; /* one set per iteration, and no feed until it is handled (see robot_t) */
    default:
        return 0; /* robot -> station ids echoed back: ignore */
    }
}

static void apply_pending(robot_t *r, robot_out_t *out)
{
    /* The follow-up of the set applied one or two iterations ago (see robot_t.param_stage). */
    /*
     * One frame per iteration, so the TX buffer drains in the idle time
     * instead of by interrupt during the next iteration's work.
     */
    if (r->param_stage == 4u) {
        r->param_stage = 0; /* RX again from this iteration on */
    } else if (r->param_stage == 3u) {
        r->param_stage = 4;
        event(r, PROTO_EVENT_PARAMS_APPLIED, PROTO_LEVEL_INFO, (int32_t)r->param_hash, 0.0f);
    } else if (r->param_stage == 2u) {
        r->param_stage = 3;
        send_param_ack(r, r->param_request, PROTO_PARAM_STATUS_OK, PROTO_FIELD_NONE);
    } else if (r->param_stage == 1u) {
        r->param_hash = params_hash(&r->params); /* ~6500 cycles: an iteration of its own */
        r->param_stage = 2;
    }
    if (r->pending_payload == NULL) {
        return;
    }
    proto_param_set_t set;
    proto_unpack_param_set(r->pending_payload, PROTO_PARAM_SET_LEN, &set);
    uint8_t field;
    /* The check (~6,000 cycles) and the apply with its derived constants (~8,000) in
     * iterations of their own: together they would not fit beside the loop's work. The
     * bounds, and loop_hz against the mode (ARMED: refused): RX is paused meanwhile, so
     * nothing can change the mode to ARMED between the check and the apply. */
    if (!r->pending_checked) {
        const uint8_t st = params_validate(&set.params, &r->params, r->ctrl.mode, &field);
        if (st != PROTO_PARAM_STATUS_OK) {
            r->pending_payload = NULL;
            send_param_ack(r, set.request_id, st, field);
            event(r, PROTO_EVENT_PARAMS_REJECTED, PROTO_LEVEL_WARNING, field, 0.0f);
        } else {
            r->pending_checked = 1;
        }
        return;
    }
    r->pending_payload = NULL;
    r->pending_checked = 0;
    if (set.params.loop_hz != r->params.loop_hz) {
        out->new_loop_hz = set.params.loop_hz;
    }
    /* Another mounting turns the chip's axes under the filter: its angle and gyro bias were
     * learnt on other axes, so it learns them again (ARMED: refused above; in FAULT
     * ctrl_calibrate refuses, and the CALIBRATE that READY needs after DISARM does it). */
    const uint8_t remount = set.params.imu_mount != r->params.imu_mount;
    r->params = set.params; /* from here on this iteration runs on the new set */
    derive(r);
    if (remount) {
        (void)ctrl_calibrate(&r->ctrl, r->params.loop_hz);
    }
    r->param_request = set.request_id;
    r->param_stage = 1;
}

/*
 * Encoder fault detection while the x terms drive the motors: a wheel that
 * does not count through ROBOT_ENC_FAULT_S of hard drive is dead. Either
 * wheel trips it (x and xdot are their mean: one dead wheel halves them);
 * from the next iteration the law runs without the x terms. EVENT
 * ENCODER_FALLBACK once: arg = the dead wheels (1 left, 2 right, 3 both),
 * value = u_sat (N) of the iteration that tripped.
 */
static void watch_encoders(robot_t *r, int32_t enc_left, int32_t enc_right, float u_sat,
                           uint8_t hard, uint8_t limit)
{
    /* The low byte of a count tells whether it changed: a wheel cannot move by a multiple of
     * 256 counts in one period (that is ~100 m/s at 1496 counts per revolution). */
    const uint8_t left = (uint8_t)enc_left, right = (uint8_t)enc_right;
    if (left != r->enc_seen_left) {
        r->enc_seen_left = left;
        r->enc_stuck_left = 0;
    } else {
        r->enc_stuck_left += hard;
    }
    if (right != r->enc_seen_right) {
        r->enc_seen_right = right;
        r->enc_stuck_right = 0;
    } else {
        r->enc_stuck_right += hard;
    }
    const uint8_t dead = (uint8_t)((r->enc_stuck_left >= limit) |
                                   ((r->enc_stuck_right >= limit) << 1));
    if (dead) {
        r->enc_fallback = dead;
        event(r, PROTO_EVENT_ENCODER_FALLBACK, PROTO_LEVEL_WARNING, dead, u_sat);
    }
}

/* The robot_in_t member at byte offset off (one of ax .. gz), negated when neg; -32768
 * becomes +32767. Read through the bytes: one offset per axis, chosen at a parameter
 * change, instead of copying all six readings into arrays every iteration. */
static int16_t chip_axis(const robot_in_t *in, uint8_t off, uint8_t neg)
{
    int16_t v;
    memcpy(&v, (const uint8_t *)in + off, sizeof v);
    if (!neg) {
        return v;
    }
    return v == INT16_MIN ? INT16_MAX : (int16_t)-v;
}

/* |counts this tick| > lim for the runaway guard; 16 bits wrap-safe (|d| < 2^15 a tick). */
static uint8_t beyond(int32_t now, uint16_t *prev, int16_t lim)
{
    const int16_t d = (int16_t)(uint16_t)((uint16_t)now - *prev);
    *prev = (uint16_t)now;
    return d > lim || d < -lim;
}

void robot_step(robot_t *r, const robot_in_t *in, robot_out_t *out)
{
    out->motors_on = 0;
    out->duty_left = 0;
    out->duty_right = 0;
    out->new_loop_hz = 0;
    out->save = 0;
    out->reboot = 0;
    out->imu_reinit = 0;

    ROBOT_PROBE(0);
    /* 1. parameters received last iteration take effect now, all at once */
    apply_pending(r, out);

    /* timing: a missed tick is an overrun; uptime advances by the ticks that passed */
    const uint16_t ticks = in->ticks ? in->ticks : 1u;
    const uint8_t late = in->late || ticks > 1u;
    if (late) {
        r->overruns++;
    }
    r->uptime_us_frac += (uint32_t)ticks * r->period_us;
    while (r->uptime_us_frac >= 1000u) {
        r->uptime_us_frac -= 1000u;
        r->uptime_ms++;
    }
    ctrl_loop_timing(&r->ctrl, late);

    ROBOT_PROBE(1);
    /* 2. the sample in the robot's axes: the chip's as mounted (imu_mount), the wheels'
     *    counts + forward (wiring_reversed); everything below sees only these */
    const int16_t ax = chip_axis(in, r->imu_ax, r->imu_neg & 1u);
    const int16_t az = chip_axis(in, r->imu_az, r->imu_neg & 2u);
    const int16_t gy = chip_axis(in, r->imu_gy, r->imu_neg & 4u);
    /* negated as unsigned: modulo 2^32 like every count difference below, never overflow */
    const int32_t enc_left = (r->reversed & PROTO_WIRING_ENCODER_LEFT)
                                 ? (int32_t)(0u - (uint32_t)in->enc_left)
                                 : in->enc_left;
    const int32_t enc_right = (r->reversed & PROTO_WIRING_ENCODER_RIGHT)
                                  ? (int32_t)(0u - (uint32_t)in->enc_right)
                                  : in->enc_right;
    /*    tilt from gravity, rate from the gyro, fused by the Kalman filter */
    float acc_angle_deg = 0.0f;
    float gyro_rate_dps = 0.0f;
    /* the chip's own acceleration (wheels and tangential), which it also senses (accel_comp.h) */
    const int32_t chip_acc = accomp_step_fixed(&r->accomp, enc_left + enc_right, gy);
    if (in->imu_status == ROBOT_IMU_OK) {
        /* Leaning backward by phi gives ax = +g sin(phi), az = g cos(phi) (hardware contract);
         * the chip's acceleration comes off the angle, linearly (accel_comp.h says why). */
        acc_angle_deg = fm_fixed_to_float(fm_atan2_fixed(ax, az) - chip_acc, FM_ANGLE_FRAC_BITS);
        /* phi positive backward is a negative rotation about the robot's +y axis. */
        gyro_rate_dps = (float)gy * (-1.0f / ROBOT_GYRO_LSB_PER_DPS);
        kf_step(&r->kf, acc_angle_deg, gyro_rate_dps, r->dt_s);
        /* 3. interlocks that need a sample */
        if (ctrl_calib_sample(&r->ctrl, gyro_rate_dps, acc_angle_deg)) {
            kf_reset(&r->kf, r->ctrl.calib_angle_deg, r->ctrl.calib_bias_dps);
            event(r, PROTO_EVENT_CALIBRATION_DONE, PROTO_LEVEL_INFO, 0, r->ctrl.calib_bias_dps);
        }
        ctrl_check_tilt(&r->ctrl, r->kf.angle_deg, r->params.tilt_cutoff_deg);
    } else if (in->imu_status == ROBOT_IMU_TIMEOUT || in->imu_status == ROBOT_IMU_WHOAMI) {
        ctrl_fault(&r->ctrl, in->imu_status == ROBOT_IMU_WHOAMI ? PROTO_FAULT_IMU_WHOAMI
                                                               : PROTO_FAULT_IMU_TIMEOUT);
    }

    ROBOT_PROBE(2);
    /* 4. what the station sent: at most ROBOT_RX_BUDGET bytes, one PARAM_SET, none while a
     *    PARAM_SET waits (its payload is in the decoder's buffer) or its follow-up runs */
    for (uint8_t n = 0; n < ROBOT_RX_BUDGET && r->param_stage == 0u && r->pending_payload == NULL;
         n++) {
        uint8_t b;
        proto_frame_t f;
        if (!r->rx(r->link.ctx, &b)) {
            break;
        }
        if (link_feed(&r->link, b, &f) && handle_frame(r, &f, out)) {
            break;
        }
    }

    ROBOT_PROBE(3);
    /* 5. the balance law, computed in every mode so the station sees what it would do */
    lqr_state_t st; /* loop units, see derive_lqr */
    const int32_t enc_sum = enc_left + enc_right;
    /* Position hold, unless the encoders were found dead (then the paper's 2-state law). */
    const uint8_t with_x = r->use_x && !r->enc_fallback;
    if (!r->x_held) {
        /* The x terms enter the law now (ARM, or position hold switched on while ARMED): x
         * starts at 0 here, so u does not jump, and the encoder watch starts afresh. */
        r->x_zero = enc_sum;
        r->enc_seen_left = (uint8_t)enc_left;
        r->enc_seen_right = (uint8_t)enc_right;
        r->enc_stuck_left = 0;
        r->enc_stuck_right = 0;
    }
    st.x_m = 0.0f; /* without x gains and weights: the paper's reduced (phi, phi_dot) design */
    st.xdot_mps = 0.0f;
    if (with_x) {
        st.x_m = (float)(enc_sum - r->x_zero);
        st.xdot_mps = (float)(enc_sum - r->enc_sum_prev);
    }
    r->enc_sum_prev = enc_sum;
    /* the drive's wheel speeds and battery, every iteration so they are current at ARM */
    drive_sense(&r->drive, enc_left, enc_right, r->enc_fallback, in->batt_adc);
    st.phi_rad = r->kf.angle_deg;
    st.phidot_radps = gyro_rate_dps - r->kf.bias_dps;
    r->u = lqr_u(&r->k_loop, &st, with_x);
    if (r->ex_on && ctrl_motors_on(&r->ctrl)) {
        /* the identification's PRBS (robot.h): a new bit every ex_bit_len iterations */
        if (r->ex_bit_n == 0u) {
            r->ex_lfsr = (uint16_t)((r->ex_lfsr >> 1) ^ (-(r->ex_lfsr & 1u) & 0xB400u));
            r->ex_u = (r->ex_lfsr & 1u) ? r->params.excite_amp_n : -r->params.excite_amp_n;
            r->ex_bit_n = r->ex_bit_len;
        }
        r->ex_bit_n--;
        r->u += r->ex_u;
    }
    const float u_sat = lqr_saturate(r->u, r->params.u_max);
    /* runaway guard (robot.h): either wheel's counts this tick beyond run_lim */
    const uint8_t fast = (uint8_t)(beyond(enc_left, &r->run_prev_left, r->run_lim) |
                                   beyond(enc_right, &r->run_prev_right, r->run_lim));
    int16_t duty_left = 0, duty_right = 0; /* + forward, before a reversed lead's flip */
    r->x_held = 0;
    if (ctrl_motors_on(&r->ctrl) && in->imu_status == ROBOT_IMU_OK) {
        /* |u_sat| >= u_max / 2 on the IEEE bits: halving a normal float is one off its exponent. */
        const uint8_t hard =
            (fm_bits(u_sat) & 0x7FFFFFFFUL) >= fm_bits(r->params.u_max) - 0x00800000UL;
        const uint8_t limit = (uint8_t)(r->params.loop_hz >> 2); /* 1/4 s, <= 250 iterations */
        if (r->enc_fallback) {
            /* After a fallback, 1/4 s of hard drive on end: without encoders the 2-state law
             * has lost the robot too (lying on the floor with the wheels spinning, or running
             * away; see README "Encoder fault fallback"): FAULT ENCODER, motors off now. */
            r->lost_n = (uint8_t)((r->lost_n + 1u) & -hard); /* +1 while hard, else 0 */
            if (r->lost_n >= limit) {
                ctrl_fault(&r->ctrl, PROTO_FAULT_ENCODER);
            }
        }
        if (fast) {
            if (++r->run_n >= r->run_len) {
                ctrl_fault(&r->ctrl, PROTO_FAULT_RUNAWAY); /* motors off in this iteration */
            }
        } else if (r->run_n) {
            r->run_n--;
        }
        if (ctrl_motors_on(&r->ctrl)) {
            r->J += lqr_cost_rate(&r->w_loop, &st, u_sat, with_x); /* weights carry dt */
            drive_duty(&r->drive, u_sat); /* the duties' roundings carry over (lqr_quantise64) */
            duty_left = r->drive.duty_left;
            duty_right = r->drive.duty_right;
            /* a motor with swapped leads turns the other way for the same pins */
            out->duty_left = (r->reversed & PROTO_WIRING_MOTOR_LEFT) ? (int16_t)-duty_left
                                                                      : duty_left;
            out->duty_right = (r->reversed & PROTO_WIRING_MOTOR_RIGHT) ? (int16_t)-duty_right
                                                                        : duty_right;
            out->motors_on = 1;
            if (with_x) {
                r->x_held = 1;
                watch_encoders(r, enc_left, enc_right, u_sat, hard, limit);
            }
        }
    } else if (r->mt_left) {
        /* a motor test: READY or DISARMED (a mode change or any command ends it at once) */
        if (r->ctrl.mode == PROTO_MODE_READY || r->ctrl.mode == PROTO_MODE_DISARMED) {
            r->mt_left--;
            if (r->mt_side == 1u) {
                duty_left = r->mt_duty;
                out->duty_left = (r->reversed & PROTO_WIRING_MOTOR_LEFT) ? (int16_t)-duty_left
                                                                          : duty_left;
            } else {
                duty_right = r->mt_duty;
                out->duty_right = (r->reversed & PROTO_WIRING_MOTOR_RIGHT)
                                      ? (int16_t)-duty_right
                                      : duty_right;
            }
            out->motors_on = 1;
        } else {
            r->mt_left = 0;
        }
    }

    ROBOT_PROBE(4);
    /* 6. one TELEMETRY frame per iteration */
    proto_telemetry_t t;
    t.t_us = in->t_us;
    t.ax = in->ax;
    t.ay = in->ay;
    t.az = in->az;
    t.gx = in->gx;
    t.gy = in->gy;
    t.gz = in->gz;
    t.acc_angle_deg = acc_angle_deg;
    t.gyro_rate_dps = gyro_rate_dps;
    t.kf_angle_deg = r->kf.angle_deg;
    t.kf_bias_dps = r->kf.bias_dps;
    t.enc_left = enc_left;
    t.enc_right = enc_right;
    t.u = r->u;
    t.J = r->J;
    t.mode = r->ctrl.mode;
    t.fault = r->ctrl.fault;
    t.loop_us = in->loop_us_prev;
    t.overruns = r->overruns;
    t.tx_dropped = r->link.tx_dropped;
    t.drive_sat = r->drive.sat;
    t.batt_mv = r->drive.batt_mv;
    t.duty_left = duty_left;
    t.duty_right = duty_right;
    ROBOT_PROBE(5);
    link_send_telemetry(&r->link, &t);
    ROBOT_PROBE(6);

    /* heartbeat once per second of ticks, and the drops since the last one */
    if (r->hello_ticks <= ticks) {
        r->hello_ticks = r->params.loop_hz;
        send_hello(r);
        if (r->link.tx_dropped != r->tx_dropped_reported) {
            r->tx_dropped_reported = r->link.tx_dropped;
            event(r, PROTO_EVENT_TX_OVERFLOW, PROTO_LEVEL_WARNING, r->link.tx_dropped, 0.0f);
        }
    } else {
        r->hello_ticks -= ticks;
    }
}
