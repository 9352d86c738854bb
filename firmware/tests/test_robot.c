/*
 * test_robot.c - the whole iteration through its frames: modes, interlocks,
 * commands, PARAM_SET/GET, EEPROM save, heartbeat and TX overflow.
 *
 * A fake station queues wire frames into the robot's RX and decodes every
 * byte the robot sends with the protocol library's decoder.
 */
#include <math.h>
#include <string.h>

#include "check.h"
#include "params.h"
#include "proto_frame.h"
#include "robot.h"
#include "vectors_gen.h"

#define MAX_MSGS 64

typedef struct {
    uint8_t msg_id;
    uint16_t seq;
    uint8_t len;
    uint8_t payload[PROTO_FRAME_MAX];
} msg_t;

typedef struct {
    robot_t r;
    robot_out_t out;
    uint8_t rx[2048];
    size_t rx_head, rx_tail;
    int tx_room; /* < 0: unlimited; else bytes the fake UART still accepts */
    proto_decoder_t dec;
    msg_t msgs[MAX_MSGS]; /* frames sent during the last call */
    int n_msgs;
    uint16_t station_seq;
    int32_t last_seq;
    int seq_gaps;
    uint16_t seen_new_loop_hz; /* last non-zero out.new_loop_hz */
} harness_t;

static uint8_t fake_rx(void *ctx, uint8_t *b)
{
    harness_t *h = ctx;
    if (h->rx_tail == h->rx_head) {
        return 0;
    }
    *b = h->rx[h->rx_tail++];
    return 1;
}

static uint8_t fake_tx(void *ctx, const uint8_t *buf, uint8_t len)
{
    harness_t *h = ctx;
    if (h->tx_room >= 0) {
        if (len > h->tx_room) {
            return 0;
        }
        h->tx_room -= len;
    }
    for (uint8_t i = 0; i < len; i++) {
        proto_frame_t f;
        if (proto_decoder_feed(&h->dec, buf[i], &f) == PROTO_FEED_FRAME) {
            CHECK(h->n_msgs < MAX_MSGS);
            if (h->n_msgs < MAX_MSGS) {
                msg_t *m = &h->msgs[h->n_msgs++];
                m->msg_id = f.msg_id;
                m->seq = f.seq;
                m->len = f.len;
                memcpy(m->payload, f.payload, f.len);
            }
            if (h->last_seq >= 0 && f.seq != (uint16_t)(h->last_seq + 1)) {
                h->seq_gaps++;
            }
            h->last_seq = f.seq;
        }
    }
    return 1;
}

static void station_send(harness_t *h, uint8_t msg_id, const uint8_t *payload, size_t len)
{
    uint8_t wire[PROTO_WIRE_MAX(PROTO_PARAM_SET_LEN)];
    const size_t n = proto_frame_encode(msg_id, h->station_seq++, payload, len, wire, sizeof wire);
    CHECK(n > 0);
    memcpy(h->rx + h->rx_head, wire, n);
    h->rx_head += n;
}

static void send_command(harness_t *h, uint16_t req, uint8_t cmd)
{
    proto_command_t c = {req, cmd, 0.0f};
    uint8_t p[PROTO_COMMAND_LEN];
    station_send(h, PROTO_MSG_COMMAND, p, proto_pack_command(&c, p));
}

static void send_command_arg(harness_t *h, uint16_t req, uint8_t cmd, float arg)
{
    proto_command_t c = {req, cmd, arg};
    uint8_t p[PROTO_COMMAND_LEN];
    station_send(h, PROTO_MSG_COMMAND, p, proto_pack_command(&c, p));
}

static void send_param_set(harness_t *h, uint16_t req, const proto_params_t *params)
{
    proto_param_set_t s;
    s.request_id = req;
    s.params = *params;
    uint8_t p[PROTO_PARAM_SET_LEN];
    station_send(h, PROTO_MSG_PARAM_SET, p, proto_pack_param_set(&s, p));
}

static const msg_t *find(const harness_t *h, uint8_t msg_id, int nth)
{
    for (int i = 0; i < h->n_msgs; i++) {
        if (h->msgs[i].msg_id == msg_id && nth-- == 0) {
            return &h->msgs[i];
        }
    }
    return NULL;
}

static int count(const harness_t *h, uint8_t msg_id)
{
    int n = 0;
    for (int i = 0; i < h->n_msgs; i++) {
        n += h->msgs[i].msg_id == msg_id;
    }
    return n;
}

static int has_event(const harness_t *h, uint8_t code, int32_t arg)
{
    for (int i = 0; i < h->n_msgs; i++) {
        proto_event_t e;
        if (h->msgs[i].msg_id == PROTO_MSG_EVENT &&
            proto_unpack_event(h->msgs[i].payload, h->msgs[i].len, &e) == 0 && e.code == code &&
            e.arg == arg) {
            return 1;
        }
    }
    return 0;
}

static proto_command_ack_t command_ack(const harness_t *h)
{
    proto_command_ack_t a;
    memset(&a, 0xEE, sizeof a);
    const msg_t *m = find(h, PROTO_MSG_COMMAND_ACK, 0);
    CHECK(m != NULL);
    if (m != NULL) {
        CHECK_EQ_INT(proto_unpack_command_ack(m->payload, m->len, &a), 0);
    }
    return a;
}

static proto_param_ack_t param_ack(const harness_t *h)
{
    proto_param_ack_t a;
    memset(&a, 0xEE, sizeof a);
    const msg_t *m = find(h, PROTO_MSG_PARAM_ACK, 0);
    CHECK(m != NULL);
    if (m != NULL) {
        CHECK_EQ_INT(proto_unpack_param_ack(m->payload, m->len, &a), 0);
    }
    return a;
}

static proto_telemetry_t telemetry(const harness_t *h)
{
    proto_telemetry_t t;
    memset(&t, 0xEE, sizeof t);
    const msg_t *m = find(h, PROTO_MSG_TELEMETRY, 0);
    CHECK(m != NULL);
    if (m != NULL) {
        CHECK_EQ_INT(proto_unpack_telemetry(m->payload, m->len, &t), 0);
    }
    return t;
}

/* A still robot tilted by angle_deg (backward positive) with gyro rate rate_dps. */
static robot_in_t sample(float angle_deg, float rate_dps)
{
    robot_in_t in;
    memset(&in, 0, sizeof in);
    in.imu_status = ROBOT_IMU_OK;
    const float a = angle_deg * 3.14159265f / 180.0f;
    in.ax = (int16_t)lrintf(16384.0f * sinf(a));
    in.az = (int16_t)lrintf(16384.0f * cosf(a));
    in.gy = (int16_t)lrintf(-rate_dps * 131.0f);
    in.ticks = 1;
    in.loop_us_prev = 700;
    return in;
}

static void step_keep(harness_t *h, const robot_in_t *in)
{
    robot_step(&h->r, in, &h->out);
    if (h->out.new_loop_hz) {
        h->seen_new_loop_hz = h->out.new_loop_hz;
    }
}

static void step(harness_t *h, const robot_in_t *in)
{
    h->n_msgs = 0;
    step_keep(h, in);
}

/*
 * Step until everything queued has been received and answered (RX takes
 * ROBOT_RX_BUDGET bytes per iteration; a PARAM_SET's ack follows two
 * iterations after it is applied), keeping the messages of all those steps.
 */
static int deliver(harness_t *h, const robot_in_t *in)
{
    h->n_msgs = 0;
    int n = 0;
    do {
        step_keep(h, in);
        n++;
    } while ((h->rx_tail != h->rx_head || h->r.pending_payload != NULL || h->r.param_stage != 0) &&
             n < 40);
    CHECK(n < 40);
    return n;
}

/* Step until a received PARAM_SET waits for the next iteration. */
static void step_until_pending(harness_t *h, const robot_in_t *in)
{
    for (int n = 0; n < 20 && h->r.pending_payload == NULL; n++) {
        step(h, in);
    }
    CHECK(h->r.pending_payload != NULL);
}

static void boot(harness_t *h, const uint8_t *img, uint8_t reset_cause, uint8_t imu)
{
    memset(h, 0, sizeof *h);
    h->tx_room = -1;
    h->last_seq = -1;
    proto_decoder_init(&h->dec);
    const robot_io_t io = {fake_rx, fake_tx, h};
    /* Without an image: what the simulated robot boots from, robot.elf's preset (the
     * defaults, wiring confirmed; params.h), on an otherwise blank EEPROM. */
    uint8_t preset[PARAMS_IMAGE_LEN];
    memset(preset, 0xFF, sizeof preset);
    preset[0] = PARAMS_PRESET_0;
    preset[1] = PARAMS_PRESET_1;
    robot_init(&h->r, &io, img ? img : preset, reset_cause, imu, 2000);
}

/* Boot and calibrate still at angle_deg with a 1.5 dps gyro offset: READY. */
static void boot_ready(harness_t *h, float angle_deg)
{
    boot(h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    const robot_in_t in = sample(angle_deg, 1.5f);
    for (int i = 0; i < 500; i++) {
        step(h, &in);
    }
    CHECK_EQ_INT(h->r.ctrl.mode, PROTO_MODE_READY);
}

static void boot_armed(harness_t *h)
{
    boot_ready(h, 0.0f);
    send_command(h, 1, PROTO_CMD_ARM);
    const robot_in_t in = sample(0.0f, 1.5f);
    step(h, &in);
    CHECK_EQ_INT(h->r.ctrl.mode, PROTO_MODE_ARMED);
}

static void test_boot_and_calibration(void)
{
    harness_t h;
    boot(&h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    /* HELLO first, then the BOOT event and the defaults notice (no saved image). */
    CHECK(h.n_msgs >= 3);
    CHECK_EQ_INT(h.msgs[0].msg_id, PROTO_MSG_HELLO);
    CHECK_EQ_INT(h.msgs[0].seq, 0);
    proto_hello_t hello;
    CHECK_EQ_INT(proto_unpack_hello(h.msgs[0].payload, h.msgs[0].len, &hello), 0);
    CHECK_EQ_INT(hello.proto_version, PROTO_VERSION);
    CHECK_EQ_INT(hello.spec_hash, PROTO_SPEC_HASH);
    CHECK_EQ_INT(hello.param_source, PROTO_PARAM_SOURCE_DEFAULTS);
    CHECK_EQ_INT(hello.reset_cause, PROTO_RESET_POWER_ON);
    CHECK_EQ_INT(hello.loop_hz, 500);
    proto_params_t d;
    proto_params_defaults(&d);
    CHECK_EQ_INT(hello.param_hash, proto_params_hash(&d));
    CHECK(has_event(&h, PROTO_EVENT_BOOT, PROTO_RESET_POWER_ON));
    CHECK(has_event(&h, PROTO_EVENT_EEPROM_DEFAULTS, PROTO_PARAM_SOURCE_DEFAULTS));
    CHECK(has_event(&h, PROTO_EVENT_MODE_CHANGE, PROTO_MODE_CALIBRATING));
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING);

    /* One second still at 2 deg with a +1.5 dps gyro offset. */
    const robot_in_t in = sample(2.0f, 1.5f);
    for (int i = 0; i < 499; i++) {
        step(&h, &in);
        CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING);
        CHECK(!h.out.motors_on);
        CHECK_EQ_INT(count(&h, PROTO_MSG_TELEMETRY), 1);
    }
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    CHECK(has_event(&h, PROTO_EVENT_MODE_CHANGE, PROTO_MODE_READY));
    CHECK(has_event(&h, PROTO_EVENT_CALIBRATION_DONE, 0));
    const float raw_rate = -(float)in.gy / 131.0f;
    CHECK_NEAR(h.r.kf.bias_dps, raw_rate, 1e-4);
    CHECK_NEAR(h.r.kf.angle_deg, 2.0, 0.01);
    /* The heartbeat: the 500th tick after boot sends the next HELLO. */
    CHECK_EQ_INT(count(&h, PROTO_MSG_HELLO), 1);
    CHECK_EQ_INT(h.seq_gaps, 0);
}

static void test_calibration_restarts_when_moved(void)
{
    harness_t h;
    boot(&h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    robot_in_t in = sample(0.0f, 0.0f);
    for (int i = 0; i < 400; i++) {
        step(&h, &in);
    }
    in = sample(0.0f, 30.0f); /* someone picks it up */
    step(&h, &in);
    in = sample(0.0f, 0.0f);
    for (int i = 0; i < 499; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING); /* a full still second again */
    step(&h, &in);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
}

static void test_arm_interlocks(void)
{
    harness_t h;
    boot(&h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    robot_in_t in = sample(0.0f, 1.5f);
    send_command(&h, 7, PROTO_CMD_ARM); /* still calibrating */
    step(&h, &in);
    proto_command_ack_t a = command_ack(&h);
    CHECK_EQ_INT(a.request_id, 7);
    CHECK_EQ_INT(a.command, PROTO_CMD_ARM);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(a.mode, PROTO_MODE_CALIBRATING);

    send_command(&h, 8, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);
    send_command(&h, 9, PROTO_CMD_ARM); /* DISARMED: needs a calibration first */
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);

    /* Calibrated at 12 deg: READY, but outside the +-10 deg arm window. */
    boot_ready(&h, 12.0f);
    in = sample(12.0f, 1.5f);
    send_command(&h, 10, PROTO_CMD_ARM);
    step(&h, &in);
    a = command_ack(&h);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_REFUSED_TILT);
    CHECK_EQ_INT(a.mode, PROTO_MODE_READY);
    CHECK(!h.out.motors_on);

    /* At -9 deg: inside. Motors run in the same iteration. */
    boot_ready(&h, -9.0f);
    in = sample(-9.0f, 1.5f);
    h.r.J = 123.0f;
    send_command(&h, 11, PROTO_CMD_ARM);
    step(&h, &in);
    a = command_ack(&h);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(a.mode, PROTO_MODE_ARMED);
    CHECK(has_event(&h, PROTO_EVENT_MODE_CHANGE, PROTO_MODE_ARMED));
    CHECK(h.out.motors_on);
    /* Leaning forward (phi < 0): u = -K phi > 0 drives forward, under the top. */
    CHECK(h.r.u > 0.0f);
    const float expect_u = -29.6942f * (-9.0f * 3.14159265f / 180.0f);
    CHECK_NEAR(h.r.u, expect_u, 0.02);
    /* Both wheels forward, equal (they stand still); with the force-source drive the duty is
     * u / u_max (test_dc_drive_per_wheel_duties_and_telemetry covers the DC-motor drive). */
    if (h.r.params.drive_mode == 0u) {
        CHECK_EQ_INT(h.out.duty_left, (int)lrintf(fminf(expect_u, 10.0f) / 10.0f * 255.0f));
    }
    CHECK(h.out.duty_left > 0);
    CHECK_EQ_INT(h.out.duty_right, h.out.duty_left);
    /* J restarted at ARM and counts this iteration only. */
    CHECK(h.r.J > 0.0f && h.r.J < 1.0f);
    send_command(&h, 12, PROTO_CMD_ARM); /* already ARMED */
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
}

static void test_disarm_stops_motors_same_iteration(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(0.0f, 1.5f + 20.0f); /* rotating backward at 20 dps */
    step(&h, &in);
    CHECK(h.out.motors_on);
    CHECK(h.out.duty_left < 0 && h.out.duty_right < 0); /* leaning backward: drive backward */
    CHECK_EQ_INT(telemetry(&h).duty_left, h.out.duty_left);
    send_command(&h, 2, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);
    CHECK(!h.out.motors_on);
    CHECK_EQ_INT(h.out.duty_left, 0);
    CHECK_EQ_INT(h.out.duty_right, 0);
    CHECK_EQ_INT(telemetry(&h).mode, PROTO_MODE_DISARMED);
    CHECK_EQ_INT(telemetry(&h).duty_left, 0);
}

static void test_tilt_fault_latches_until_disarm(void)
{
    harness_t h;
    boot_armed(&h);
    /* Fall backward: the Kalman angle follows the accelerometer and the gyro. */
    robot_in_t in = sample(0.0f, 1.5f);
    int iterations = 0;
    for (float a = 0.0f; h.r.ctrl.mode == PROTO_MODE_ARMED && iterations < 2000; a += 0.2f) {
        in = sample(a, 1.5f + 100.0f);
        step(&h, &in);
        iterations++;
        if (h.r.ctrl.mode == PROTO_MODE_ARMED) {
            CHECK(h.out.motors_on);
        }
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_TILT);
    CHECK(!h.out.motors_on); /* the iteration that saw the tilt */
    CHECK(h.r.kf.angle_deg > 45.0f);
    CHECK(has_event(&h, PROTO_EVENT_FAULT, PROTO_FAULT_TILT));
    CHECK_EQ_INT(telemetry(&h).fault, PROTO_FAULT_TILT);

    /* Back upright, FAULT stays; every command but DISARM (and PING) is refused. */
    in = sample(0.0f, 1.5f);
    const uint8_t refused[] = {PROTO_CMD_ARM, PROTO_CMD_CALIBRATE, PROTO_CMD_RESET_J,
                               PROTO_CMD_SAVE_PARAMS, PROTO_CMD_REBOOT, PROTO_CMD_NUDGE};
    for (unsigned i = 0; i < sizeof refused; i++) {
        send_command(&h, (uint16_t)(20 + i), refused[i]);
        step(&h, &in);
        const proto_command_ack_t a = command_ack(&h);
        CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_REFUSED_FAULT);
        CHECK_EQ_INT(a.mode, PROTO_MODE_FAULT);
        CHECK(!h.out.save && !h.out.reboot && !h.out.motors_on);
    }
    send_command(&h, 30, PROTO_CMD_PING);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    send_command(&h, 31, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_NONE);
    CHECK(!h.out.imu_reinit);
    /* And the way back to balancing: CALIBRATE, still second, ARM. */
    send_command(&h, 32, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 501; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
}

static void test_imu_timeout_fault(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(1.0f, 1.5f);
    step(&h, &in);
    CHECK(h.out.motors_on);
    in.imu_status = ROBOT_IMU_TIMEOUT;
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_TIMEOUT);
    CHECK(!h.out.motors_on);
    CHECK(has_event(&h, PROTO_EVENT_FAULT, PROTO_FAULT_IMU_TIMEOUT));
    /* DISARM clears it and asks the app to set the IMU up again ... */
    send_command(&h, 3, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);
    CHECK(h.out.imu_reinit);
    /* ... and while the sensor stays silent the next sample latches the fault again. */
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_TIMEOUT);
    send_command(&h, 4, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK(h.out.imu_reinit);
    robot_imu_reinit(&h.r, ROBOT_IMU_WHOAMI); /* answers, but is not an MPU6050 */
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_WHOAMI);
    send_command(&h, 5, PROTO_CMD_DISARM);
    step(&h, &in);
    robot_imu_reinit(&h.r, ROBOT_IMU_OK);
    in.imu_status = ROBOT_IMU_OK;
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);

    /* In READY too: a dead sensor is a fault in every mode. */
    boot_ready(&h, 0.0f);
    in = sample(0.0f, 1.5f);
    in.imu_status = ROBOT_IMU_TIMEOUT;
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_TIMEOUT);
}

static void test_boot_faults(void)
{
    harness_t h;
    boot(&h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_WHOAMI);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_WHOAMI);
    boot(&h, NULL, PROTO_RESET_POWER_ON, ROBOT_IMU_TIMEOUT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_IMU_TIMEOUT);
    boot(&h, NULL, PROTO_RESET_WATCHDOG, ROBOT_IMU_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_WATCHDOG);
    CHECK(has_event(&h, PROTO_EVENT_BOOT, PROTO_RESET_WATCHDOG));
    robot_in_t in = sample(0.0f, 0.0f);
    step(&h, &in);
    CHECK(!h.out.motors_on);
    CHECK_EQ_INT(telemetry(&h).fault, PROTO_FAULT_WATCHDOG);
    /* A REBOOT command's reset is not a hung loop. */
    boot(&h, NULL, PROTO_RESET_SOFTWARE, ROBOT_IMU_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING);
    /* The first tick after boot has no sample yet: no fault, no filter step. */
    in.imu_status = ROBOT_IMU_NONE;
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING);
    CHECK_EQ_INT(h.r.ctrl.calib_n, 0);
}

static void test_overrun_streak(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(0.0f, 1.5f);
    in.ticks = 2;
    for (unsigned i = 0; i < CTRL_OVERRUN_STREAK - 1u; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(telemetry(&h).overruns, CTRL_OVERRUN_STREAK - 1u);
    in.ticks = 1; /* one on time resets the streak */
    step(&h, &in);
    in.ticks = 3;
    for (unsigned i = 0; i < CTRL_OVERRUN_STREAK - 1u; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_OVERRUN);
    CHECK(!h.out.motors_on);
    CHECK_EQ_INT(telemetry(&h).overruns, 2u * CTRL_OVERRUN_STREAK - 1u);
    CHECK_EQ_INT(telemetry(&h).loop_us, 700);
}

static void test_param_set_applied_next_iteration(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(3.0f, 1.5f);
    proto_params_t p = h.r.params;
    const uint32_t old_hash = proto_params_hash(&p);
    p.k_phi = 46.5885f;
    p.k_phidot = 6.2051f;
    p.r = 1.0f;
    send_param_set(&h, 77, &p);
    step_until_pending(&h, &in); /* the whole frame is in, waiting for the next iteration */
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    CHECK_NEAR(h.r.params.k_phi, 29.6942, 1e-4);
    step(&h, &in); /* checked (its own iteration: the check and the apply would not fit one) */
    CHECK(h.r.pending_checked);
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    CHECK_NEAR(h.r.params.k_phi, 29.6942, 1e-4);
    const float u_before = h.r.u;
    step(&h, &in); /* applied at the start of this iteration, all at once */
    CHECK_NEAR(h.r.params.k_phi, 46.5885, 1e-4);
    CHECK_NEAR(h.r.params.r, 1.0, 0.0);
    /* The new gain is what this iteration used: u scales with k_phi (same state). */
    CHECK(fabsf(h.r.u) > fabsf(u_before) * 1.3f);
    CHECK_EQ_INT(h.out.new_loop_hz, 0);
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    step(&h, &in); /* the new hash */
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    step(&h, &in); /* the answer */
    const proto_param_ack_t a = param_ack(&h);
    CHECK(!has_event(&h, PROTO_EVENT_PARAMS_APPLIED, (int32_t)a.param_hash));
    step(&h, &in); /* and the event, one frame per iteration */
    CHECK_EQ_INT(a.request_id, 77);
    CHECK_EQ_INT(a.status, PROTO_PARAM_STATUS_OK);
    CHECK_EQ_INT(a.field, PROTO_FIELD_NONE);
    CHECK_NEAR(a.params.k_phi, 46.5885, 1e-4);
    CHECK_EQ_INT(a.param_hash, proto_params_hash(&p));
    CHECK(a.param_hash != old_hash);
    CHECK(has_event(&h, PROTO_EVENT_PARAMS_APPLIED, (int32_t)a.param_hash));
    CHECK_EQ_INT(h.r.param_hash, a.param_hash);
}

static void test_param_set_rejections_change_nothing(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    const proto_params_t cur = h.r.params;
    const uint32_t hash = proto_params_hash(&cur);
    struct {
        uint8_t field;
        float value;
        uint8_t status;
    } cases[] = {
        {PROTO_PARAM_K_PHI_INDEX, NAN, PROTO_PARAM_STATUS_NOT_FINITE},
        {PROTO_PARAM_K_PHIDOT_INDEX, INFINITY, PROTO_PARAM_STATUS_NOT_FINITE},
        {PROTO_PARAM_K_PHI_INDEX, -1.0f, PROTO_PARAM_STATUS_OUT_OF_BOUNDS},
        {PROTO_PARAM_U_MAX_INDEX, 0.05f, PROTO_PARAM_STATUS_OUT_OF_BOUNDS},
        {PROTO_PARAM_TILT_CUTOFF_DEG_INDEX, 90.0f, PROTO_PARAM_STATUS_OUT_OF_BOUNDS},
        {PROTO_PARAM_KF_R_INDEX, 0.0f, PROTO_PARAM_STATUS_OUT_OF_BOUNDS},
    };
    for (unsigned i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        proto_params_t p = cur;
        float *fields = &p.k_x; /* the 16 floats are consecutive members */
        fields[cases[i].field] = cases[i].value;
        send_param_set(&h, (uint16_t)(100 + i), &p);
        deliver(&h, &in); /* a rejection is answered in the iteration that completes the frame */
        const proto_param_ack_t a = param_ack(&h);
        CHECK_EQ_INT(a.request_id, 100 + i);
        CHECK_EQ_INT(a.status, cases[i].status);
        CHECK_EQ_INT(a.field, cases[i].field);
        CHECK_EQ_INT(a.param_hash, hash);
        CHECK_EQ_INT(proto_params_hash(&a.params), hash);
        CHECK(has_event(&h, PROTO_EVENT_PARAMS_REJECTED, cases[i].field));
        step(&h, &in);
        CHECK_EQ_INT(proto_params_hash(&h.r.params), hash);
    }
    /* u16 bounds */
    proto_params_t p = cur;
    p.enc_cpr = 0;
    send_param_set(&h, 200, &p);
    deliver(&h, &in);
    CHECK_EQ_INT(param_ack(&h).status, PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(param_ack(&h).field, PROTO_PARAM_ENC_CPR_INDEX);

    /* loop_hz: refused while ARMED, applied (and the timer reprogrammed) otherwise. */
    p = cur;
    p.loop_hz = 250;
    send_command(&h, 201, PROTO_CMD_ARM);
    send_param_set(&h, 202, &p);
    deliver(&h, &in);
    CHECK_EQ_INT(param_ack(&h).status, PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(param_ack(&h).field, PROTO_PARAM_LOOP_HZ_INDEX);
    send_command(&h, 203, PROTO_CMD_DISARM);
    send_param_set(&h, 204, &p);
    deliver(&h, &in);
    CHECK_EQ_INT(param_ack(&h).status, PROTO_PARAM_STATUS_OK);
    CHECK_EQ_INT(h.seen_new_loop_hz, 250);
    CHECK_EQ_INT(h.r.params.loop_hz, 250);
}

static void test_param_get_and_set_in_same_burst(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    proto_params_t p = h.r.params;
    p.arm_window_deg = 5.0f;
    send_param_set(&h, 1, &p);
    proto_param_get_t g = {2};
    uint8_t gp[PROTO_PARAM_GET_LEN];
    station_send(&h, PROTO_MSG_PARAM_GET, gp, proto_pack_param_get(&g, gp));
    step_until_pending(&h, &in); /* the set is pending; the GET waits in RX */
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    deliver(&h, &in); /* set applied + acked, then the GET answered with the new values */
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 2);
    proto_param_ack_t a1, a2;
    const msg_t *m1 = find(&h, PROTO_MSG_PARAM_ACK, 0), *m2 = find(&h, PROTO_MSG_PARAM_ACK, 1);
    CHECK(m1 && m2);
    if (m1 && m2) {
        proto_unpack_param_ack(m1->payload, m1->len, &a1);
        proto_unpack_param_ack(m2->payload, m2->len, &a2);
        CHECK_EQ_INT(a1.request_id, 1);
        CHECK_EQ_INT(a2.request_id, 2);
        CHECK_NEAR(a2.params.arm_window_deg, 5.0, 0.0);
        CHECK_EQ_INT(a2.status, PROTO_PARAM_STATUS_OK);
    }
}

static void test_commands_save_reboot_reset_j(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(2.0f, 1.5f);
    step(&h, &in);
    CHECK(h.r.J > 0.0f);
    send_command(&h, 1, PROTO_CMD_RESET_J);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK(h.r.J < 0.01f); /* reset, then one iteration's cost */
    send_command(&h, 2, PROTO_CMD_SAVE_PARAMS);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    CHECK(!h.out.save);
    send_command(&h, 3, PROTO_CMD_REBOOT);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    CHECK(!h.out.reboot);
    send_command(&h, 4, PROTO_CMD_CALIBRATE);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    send_command(&h, 5, 0x55);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_UNKNOWN_COMMAND);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);

    /* J does not accumulate outside ARMED. */
    send_command(&h, 6, PROTO_CMD_DISARM);
    step(&h, &in);
    const float j = h.r.J;
    step(&h, &in);
    CHECK_NEAR(h.r.J, j, 0.0);

    /* SAVE from DISARMED: an image the next boot loads. */
    proto_params_t p = h.r.params;
    p.k_phi = 34.847f;
    send_param_set(&h, 7, &p);
    deliver(&h, &in);
    send_command(&h, 8, PROTO_CMD_SAVE_PARAMS);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK(h.out.save);
    send_command(&h, 9, PROTO_CMD_SAVE_PARAMS); /* while the first is writing */
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_EEPROM_ERROR);
    robot_eeprom_done(&h.r, 1);
    uint8_t img[PARAMS_IMAGE_LEN];
    memcpy(img, h.r.image, sizeof img);
    boot(&h, img, PROTO_RESET_SOFTWARE, ROBOT_IMU_OK);
    CHECK_NEAR(h.r.params.k_phi, 34.847, 1e-5);
    CHECK_EQ_INT(h.r.param_source, PROTO_PARAM_SOURCE_EEPROM);
    CHECK(!has_event(&h, PROTO_EVENT_EEPROM_DEFAULTS, PROTO_PARAM_SOURCE_EEPROM));
    img[10] ^= 1;
    boot(&h, img, PROTO_RESET_SOFTWARE, ROBOT_IMU_OK);
    CHECK_EQ_INT(h.r.param_source, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);
    CHECK_NEAR(h.r.params.k_phi, 29.6942, 1e-4);
    CHECK(has_event(&h, PROTO_EVENT_EEPROM_DEFAULTS, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS));
    proto_hello_t hello;
    CHECK_EQ_INT(proto_unpack_hello(h.msgs[0].payload, h.msgs[0].len, &hello), 0);
    CHECK_EQ_INT(hello.param_source, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);
    CHECK_EQ_INT(hello.reset_cause, PROTO_RESET_SOFTWARE);

    /* REBOOT from READY-ish modes is accepted; the app does the reset. */
    send_command(&h, 10, PROTO_CMD_REBOOT);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK(h.out.reboot);
}

static void test_tx_full_drops_and_counts(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    const uint16_t seq_before = h.r.link.tx_seq;
    h.tx_room = 0; /* UART buffer full */
    for (int i = 0; i < 10; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.link.tx_dropped, 10);
    CHECK_EQ_INT(h.r.link.tx_seq, (uint16_t)(seq_before + 10));
    h.tx_room = -1;
    step(&h, &in);
    const proto_telemetry_t t = telemetry(&h);
    CHECK_EQ_INT(t.tx_dropped, 10);
    CHECK_EQ_INT(h.seq_gaps, 1); /* the station sees the hole */
    /* Reported once per heartbeat as TX_OVERFLOW with the total. */
    int seen = 0;
    for (int i = 0; i < 500; i++) {
        step(&h, &in);
        seen |= has_event(&h, PROTO_EVENT_TX_OVERFLOW, 10);
    }
    CHECK(seen);
}

static void test_hello_heartbeat_and_uptime(void)
{
    harness_t h;
    boot_ready(&h, 0.0f); /* 500 ticks = 1 s */
    robot_in_t in = sample(0.0f, 1.5f);
    int hellos = 0;
    for (int i = 0; i < 1500; i++) {
        step(&h, &in);
        hellos += count(&h, PROTO_MSG_HELLO);
    }
    CHECK_EQ_INT(hellos, 3);
    CHECK_EQ_INT(h.r.uptime_ms, 4000);
    /* A PING, right after a heartbeat, is acknowledged and then answered with a HELLO in the
     * same iteration (a reopened port must not wait a second), and the beat restarts there. */
    send_command(&h, 40, PROTO_CMD_PING);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(count(&h, PROTO_MSG_HELLO), 1);
    int ack_at = -1;
    int hello_at = -1;
    for (int i = 0; i < h.n_msgs; i++) {
        if (h.msgs[i].msg_id == PROTO_MSG_COMMAND_ACK) {
            ack_at = i;
        } else if (h.msgs[i].msg_id == PROTO_MSG_HELLO) {
            hello_at = i;
        }
    }
    CHECK(ack_at >= 0 && ack_at < hello_at);
    hellos = 0;
    for (int i = 0; i < 499; i++) {
        step(&h, &in);
        hellos += count(&h, PROTO_MSG_HELLO);
    }
    CHECK_EQ_INT(hellos, 0);
    step(&h, &in);
    CHECK_EQ_INT(count(&h, PROTO_MSG_HELLO), 1);
}

static void test_garbage_in_never_breaks_the_loop(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    uint32_t x = 12345u;
    for (int round = 0; round < 200; round++) {
        h.rx_head = h.rx_tail = 0;
        for (int i = 0; i < 300; i++) {
            x = x * 1103515245u + 12345u;
            h.rx[h.rx_head++] = (uint8_t)(x >> 16);
        }
        for (int k = 0; k < 3; k++) {
            step(&h, &in);
            CHECK_EQ_INT(count(&h, PROTO_MSG_TELEMETRY), 1);
        }
    }
    CHECK(h.r.ctrl.mode == PROTO_MODE_READY || h.r.ctrl.mode == PROTO_MODE_CALIBRATING ||
          h.r.ctrl.mode == PROTO_MODE_DISARMED);
}

static const proto_vector_t *vector(const char *name)
{
    for (unsigned i = 0; i < PROTO_VECTOR_COUNT; i++) {
        if (strcmp(proto_vectors[i].name, name) == 0) {
            return &proto_vectors[i];
        }
    }
    CHECK(0);
    return &proto_vectors[0];
}

static void push_raw(harness_t *h, const proto_vector_t *v)
{
    memcpy(h->rx + h->rx_head, v->frame, v->frame_len);
    h->rx_head += v->frame_len;
}

/* The station's golden frames, byte for byte, into the robot. */
static void test_golden_station_frames(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    push_raw(&h, vector("command_arm")); /* request 4, ARM */
    step(&h, &in);
    proto_command_ack_t a = command_ack(&h);
    CHECK_EQ_INT(a.request_id, 4);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    push_raw(&h, vector("param_get")); /* request 3 */
    step(&h, &in);
    proto_param_ack_t p = param_ack(&h);
    CHECK_EQ_INT(p.request_id, 3);
    CHECK_EQ_INT(p.status, PROTO_PARAM_STATUS_OK);
    /* The golden ack of the defaults carries the same hash the robot computes. */
    proto_param_ack_t golden;
    const proto_vector_t *g = vector("param_ack_ok_defaults");
    CHECK_EQ_INT(proto_unpack_param_ack((const uint8_t *)g->payload, g->payload_len, &golden), 0);
    CHECK_EQ_INT(p.param_hash, golden.param_hash);
    push_raw(&h, vector("param_set_max")); /* in bounds, but loop_hz 1000 while ARMED */
    deliver(&h, &in); /* a rejection is answered at once */
    p = param_ack(&h);
    CHECK_EQ_INT(p.request_id, 65535);
    CHECK_EQ_INT(p.status, PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(p.field, PROTO_PARAM_LOOP_HZ_INDEX);
    push_raw(&h, vector("command_ping_arg")); /* request 0xFFFF, PING with arg -1.5 */
    step(&h, &in);
    a = command_ack(&h);
    CHECK_EQ_INT(a.request_id, 65535);
    CHECK_EQ_INT(a.command, PROTO_CMD_PING);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_OK);
    push_raw(&h, vector("param_set_min")); /* in bounds, loop_hz 100: refused while ARMED */
    deliver(&h, &in);
    p = param_ack(&h);
    CHECK_EQ_INT(p.request_id, 2);
    CHECK_EQ_INT(p.status, PROTO_PARAM_STATUS_REFUSED_MODE);
    /* DISARMED, the same set is applied at the next iteration, with the timer reprogrammed. */
    send_command(&h, 9, PROTO_CMD_DISARM);
    step(&h, &in);
    push_raw(&h, vector("param_set_min"));
    step_until_pending(&h, &in);
    CHECK_EQ_INT(count(&h, PROTO_MSG_PARAM_ACK), 0);
    deliver(&h, &in);
    p = param_ack(&h);
    CHECK_EQ_INT(p.status, PROTO_PARAM_STATUS_OK);
    CHECK_EQ_INT(h.seen_new_loop_hz, 100);
    CHECK_NEAR(h.r.params.k_phi, 0.0, 0.0);
    CHECK_EQ_INT(proto_vector_check(0), 0); /* (and the header's own check stays used) */
}

/* ---- position hold: encoder fault fallback and the bumpless x reference ---- */

/* The discrete 4-state design for POSITION_HOLD_WEIGHTS (q = 0.1, 0, 1650, 25; R = 3; 500 Hz). */
static proto_params_t position_hold_params(void)
{
    proto_params_t p;
    proto_params_defaults(&p);
    p.k_x = -0.17742789f;
    p.k_xdot = -1.05734348f;
    p.k_phi = 30.63717866f;
    p.k_phidot = 4.35580933f;
    p.q_x = 0.1f;
    p.q_xdot = 0.0f;
    return p;
}

static void apply_params(harness_t *h, const proto_params_t *p, const robot_in_t *in)
{
    send_param_set(h, 1000, p);
    deliver(h, in);
    CHECK_EQ_INT(param_ack(h).status, PROTO_PARAM_STATUS_OK);
}

static int count_event(const harness_t *h, uint8_t code)
{
    int n = 0;
    for (int i = 0; i < h->n_msgs; i++) {
        proto_event_t e;
        n += h->msgs[i].msg_id == PROTO_MSG_EVENT &&
             proto_unpack_event(h->msgs[i].payload, h->msgs[i].len, &e) == 0 && e.code == code;
    }
    return n;
}

static proto_event_t first_event(const harness_t *h, uint8_t code)
{
    proto_event_t e;
    for (int i = 0; i < h->n_msgs; i++) {
        if (h->msgs[i].msg_id == PROTO_MSG_EVENT &&
            proto_unpack_event(h->msgs[i].payload, h->msgs[i].len, &e) == 0 && e.code == code) {
            return e;
        }
    }
    CHECK(0);
    memset(&e, 0, sizeof e);
    return e;
}

/* u of the paper's 2-state law (no x terms) for an iteration's telemetry, in N. */
static double u_two_state(const proto_params_t *p, const proto_telemetry_t *t)
{
    const double c = 3.14159265358979 / 180.0;
    return -(p->k_phi * c * t->kf_angle_deg +
             p->k_phidot * c * (t->gyro_rate_dps - t->kf_bias_dps));
}

/* Calibrated and ARMED at angle_deg with the position-hold gains and u_max = 6 N, so hard drive
 * is |u| >= 3 N, which a 9 deg lean gives (30.6 N/rad * 0.157 rad = 4.8 N). */
static proto_params_t boot_armed_position_hold(harness_t *h, float angle_deg, robot_in_t *in)
{
    boot_ready(h, angle_deg);
    *in = sample(angle_deg, 1.5f);
    in->enc_left = in->enc_right = 5000; /* counted thousands since boot */
    proto_params_t p = position_hold_params();
    p.u_max = 6.0f;
    apply_params(h, &p, in);
    send_command(h, 1, PROTO_CMD_ARM);
    step(h, in);
    CHECK_EQ_INT(h->r.ctrl.mode, PROTO_MODE_ARMED);
    return p;
}

static void test_encoder_fallback_after_quarter_second_of_hard_drive(void)
{
    harness_t h;
    robot_in_t in;
    const proto_params_t p = boot_armed_position_hold(&h, 9.0f, &in);
    /* The ARM iteration was the first hard-driven one without a count. */
    CHECK(fabsf(h.r.u) >= 0.5f * p.u_max);
    CHECK_EQ_INT(count_event(&h, PROTO_EVENT_ENCODER_FALLBACK), 0);
    const int limit = p.loop_hz / 4; /* 125 iterations = 0.25 s */
    int tripped_at = 0;
    for (int i = 2; i <= limit + 5 && tripped_at == 0; i++) {
        step(&h, &in);
        CHECK(h.out.motors_on);
        if (count_event(&h, PROTO_EVENT_ENCODER_FALLBACK) > 0) {
            tripped_at = i;
        }
    }
    CHECK_EQ_INT(tripped_at, limit);
    const proto_event_t e = first_event(&h, PROTO_EVENT_ENCODER_FALLBACK);
    CHECK_EQ_INT(e.arg, 3); /* both wheels */
    CHECK_EQ_INT(e.level, PROTO_LEVEL_WARNING);
    CHECK_NEAR(e.value, lqr_saturate(h.r.u, p.u_max), 1e-6); /* the drive that got no counts */
    CHECK_EQ_INT(count_event(&h, PROTO_EVENT_ENCODER_FALLBACK), 1);
    CHECK_EQ_INT(h.r.enc_fallback, 3);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* A PARAM_SET does not clear it (the encoders are still dead). */
    send_param_set(&h, 1001, &p);
    int since_trip = deliver(&h, &in);
    CHECK_EQ_INT(param_ack(&h).status, PROTO_PARAM_STATUS_OK);
    CHECK_EQ_INT(h.r.enc_fallback, 3);
    CHECK(h.out.motors_on);
    /* Still hard-driven without a count on the 2-state law: after 1/4 s of it on end the
     * robot is lost as well (on the floor, wheels spinning): FAULT ENCODER, motors off. The
     * fallback event is not repeated meanwhile. */
    int more = 0;
    while (h.r.ctrl.mode == PROTO_MODE_ARMED && since_trip < 1000) {
        step(&h, &in);
        since_trip++;
        more += count_event(&h, PROTO_EVENT_ENCODER_FALLBACK);
        CHECK_EQ_INT(h.out.motors_on, h.r.ctrl.mode == PROTO_MODE_ARMED);
    }
    CHECK_EQ_INT(more, 0);
    CHECK_EQ_INT(since_trip, limit);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_ENCODER);
    CHECK(!h.out.motors_on);
    CHECK(has_event(&h, PROTO_EVENT_FAULT, PROTO_FAULT_ENCODER));
    CHECK_EQ_INT(telemetry(&h).fault, PROTO_FAULT_ENCODER);
    /* DISARM clears both; calibrate and ARM run position hold again. */
    send_command(&h, 2, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_DISARMED);
    CHECK_EQ_INT(h.r.enc_fallback, 0);
    send_command(&h, 3, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 502; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    send_command(&h, 4, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(h.r.enc_fallback, 0);
    CHECK(h.r.x_held);
}

static void test_encoder_fallback_drops_the_x_terms(void)
{
    harness_t h;
    robot_in_t in;
    const proto_params_t p = boot_armed_position_hold(&h, 9.0f, &in);
    const double c = 3.14159265358979 / 180.0;
    const double m = 3.14159265358979 * p.wheel_radius_m / p.enc_cpr; /* m per count of the sum */
    /* The wheels rolled 1000 counts each (x = 0.14 m) within one period, then stuck. */
    in.enc_left = in.enc_right = 6000;
    step(&h, &in);
    proto_telemetry_t t = telemetry(&h);
    const double x_m = 2000.0 * m;
    CHECK_NEAR(t.u, u_two_state(&p, &t) - p.k_x * x_m - p.k_xdot * x_m * 500.0, 2e-3);
    while (h.r.enc_fallback == 0 && h.r.ctrl.mode == PROTO_MODE_ARMED) {
        step(&h, &in);
    }
    step(&h, &in); /* the iteration after the trip runs the 2-state law */
    t = telemetry(&h);
    CHECK(fabs(p.k_x * x_m) > 0.02); /* what the x term would still add */
    send_command_arg(&h, 50, PROTO_CMD_NUDGE, 0.05f); /* no position hold to move */
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    t = telemetry(&h);
    CHECK_NEAR(t.u, u_two_state(&p, &t), 1e-4);
    /* Counts that move again no longer enter u, nor J's x terms. */
    in.enc_left = in.enc_right = 20000;
    const float j0 = h.r.J;
    step(&h, &in);
    t = telemetry(&h);
    CHECK_NEAR(t.u, u_two_state(&p, &t), 1e-4);
    const double phi = c * t.kf_angle_deg, phidot = c * (t.gyro_rate_dps - t.kf_bias_dps);
    const double u_sat = fmin(fabs(t.u), p.u_max);
    const double dj =
        (p.q_phi * phi * phi + p.q_phidot * phidot * phidot + p.r * u_sat * u_sat) * 0.002;
    CHECK_NEAR(h.r.J - j0, dj, 1e-3 * dj);
}

static void test_no_false_trip_while_the_wheels_turn(void)
{
    harness_t h;
    robot_in_t in;
    boot_armed_position_hold(&h, 9.0f, &in);
    /* Hard drive for 4 s; each wheel counts every few iterations, as a slow wheel would. */
    for (int i = 0; i < 2000; i++) {
        in.enc_left += (i % 3) == 0;
        in.enc_right -= (i % 5) == 0;
        step(&h, &in);
        CHECK_EQ_INT(count_event(&h, PROTO_EVENT_ENCODER_FALLBACK), 0);
    }
    CHECK(fabsf(h.r.u) >= 3.0f);
    CHECK_EQ_INT(h.r.enc_fallback, 0);
    CHECK(h.r.x_held);
    /* Soft drive does not count toward the fault: upright with still wheels for 10 s. */
    boot_armed_position_hold(&h, 0.0f, &in);
    for (int i = 0; i < 5000; i++) {
        step(&h, &in);
    }
    CHECK(fabsf(h.r.u) < 1.0f);
    CHECK_EQ_INT(h.r.enc_fallback, 0);

    /* One dead wheel while the other counts: a fallback too (x is their mean), arg 1 = left. */
    boot_armed_position_hold(&h, 9.0f, &in);
    int events = 0;
    for (int i = 0; i < 200; i++) {
        in.enc_right += 2;
        step(&h, &in);
        if (count_event(&h, PROTO_EVENT_ENCODER_FALLBACK) > 0) {
            events++;
            CHECK_EQ_INT(first_event(&h, PROTO_EVENT_ENCODER_FALLBACK).arg, 1);
        }
    }
    CHECK_EQ_INT(events, 1);
    CHECK_EQ_INT(h.r.enc_fallback, 1);
}

static void test_fallback_balancing_with_pushes_does_not_fault(void)
{
    harness_t h;
    robot_in_t in;
    boot_armed_position_hold(&h, 9.0f, &in);
    while (h.r.enc_fallback == 0 && h.r.ctrl.mode == PROTO_MODE_ARMED) {
        step(&h, &in);
    }
    /* Hard drive in bursts shorter than 1/4 s (pushes caught), a soft iteration between:
     * the gyro's -63 deg/s cancels the lean's 4.8 N for one iteration. */
    const robot_in_t hard = in;
    robot_in_t soft = in;
    soft.gy = (int16_t)lrintf((63.0f - 1.5f) * 131.0f);
    for (int i = 1; i <= 1200; i++) {
        step(&h, i % 100 == 0 ? &soft : &hard);
        if (i % 100 == 0) {
            CHECK(fabsf(h.r.u) < 3.0f);
        }
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(h.r.enc_fallback, 3);
}

static void test_no_encoder_trip_in_two_state_mode(void)
{
    harness_t h;
    boot_ready(&h, 9.0f);
    robot_in_t in = sample(9.0f, 1.5f);
    in.enc_left = in.enc_right = 5000;
    proto_params_t p = h.r.params; /* the paper's 2-state defaults */
    p.u_max = 6.0f;
    apply_params(&h, &p, &in);
    send_command(&h, 1, PROTO_CMD_ARM);
    for (int i = 0; i < 1000; i++) {
        step(&h, &in);
        CHECK_EQ_INT(count_event(&h, PROTO_EVENT_ENCODER_FALLBACK), 0);
    }
    CHECK(fabsf(h.r.u) >= 3.0f); /* driven hard all along */
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(h.r.enc_fallback, 0);
}

static void test_position_hold_switch_while_armed_is_bumpless(void)
{
    harness_t h;
    boot_ready(&h, 1.0f);
    robot_in_t in = sample(1.0f, 1.5f);
    send_command(&h, 1, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* Paper mode: the robot drifts; the encoders count 30,000 each (4.1 m, at 2 m/s: within
     * the runaway guard's limit), then stand. */
    for (int i = 1; i <= 1000; i++) {
        in.enc_left = in.enc_right = 30 * i;
        step(&h, &in);
    }
    for (int i = 0; i < 3000; i++) { /* the stop's deceleration has left the filter */
        step(&h, &in);
    }
    const proto_params_t p2 = h.r.params;
    const proto_params_t p4 = position_hold_params();
    proto_telemetry_t t = telemetry(&h);
    const double u_before = t.u;
    CHECK_NEAR(u_before, u_two_state(&p2, &t), 1e-4);
    send_param_set(&h, 7, &p4);
    step_until_pending(&h, &in);
    step(&h, &in); /* checked */
    t = telemetry(&h);
    const double u_checked = t.u; /* the Kalman angle moves ~1e-3 deg a step: u with it */
    step(&h, &in); /* applied at the start of this iteration */
    CHECK_NEAR(h.r.params.k_x, p4.k_x, 0.0);
    t = telemetry(&h);
    /* x is 0 where the robot stands now: only the phi/phidot gains' change shows. */
    const double du_gains = u_two_state(&p4, &t) - u_two_state(&p2, &t);
    CHECK_NEAR(t.u - u_checked, du_gains, 5e-4); /* the Kalman angle still settles ~1e-3 deg a step */
    CHECK(fabs(t.u - u_before) < 0.05);
    /* Measured from boot, x would have jumped u by |k_x| * 4.1 m = 0.73 N. */
    const double m = 3.14159265358979 * p4.wheel_radius_m / p4.enc_cpr;
    CHECK(fabs(p4.k_x * 60000.0 * m) > 0.7);
    /* From here it holds this spot: rolling 200 counts forward (27 mm) is pushed back. */
    deliver(&h, &in);
    in.enc_left = in.enc_right = 30200;
    step(&h, &in);
    step(&h, &in);
    t = telemetry(&h);
    CHECK_NEAR(t.u - u_two_state(&p4, &t), -p4.k_x * 400.0 * m, 1e-4);

    /* And ARM zeroes x: position hold armed after the robot was carried 1 m. */
    send_command(&h, 8, PROTO_CMD_DISARM);
    step(&h, &in);
    in.enc_left = in.enc_right = 37500;
    send_command(&h, 9, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 502; i++) {
        step(&h, &in);
    }
    send_command(&h, 10, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    t = telemetry(&h);
    CHECK_NEAR(t.u, u_two_state(&p4, &t), 1e-4);
}

/* NUDGE's answer to one command, after the iteration that received it. */
static uint8_t nudge_status(harness_t *h, const robot_in_t *in, uint16_t req, float arg_m)
{
    send_command_arg(h, req, PROTO_CMD_NUDGE, arg_m);
    step(h, in);
    const proto_command_ack_t a = command_ack(h);
    CHECK_EQ_INT(a.request_id, req);
    CHECK_EQ_INT(a.command, PROTO_CMD_NUDGE);
    return a.status;
}

/* u's x terms (N) in the last iteration's telemetry: what the position loop adds. */
static double u_x_terms(const harness_t *h, const proto_params_t *p)
{
    const proto_telemetry_t t = telemetry(h);
    return t.u - u_two_state(p, &t);
}

static void test_nudge_moves_the_setpoint(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    in.enc_left = in.enc_right = 5000;
    const proto_params_t p4 = position_hold_params();
    const double m = 3.14159265358979 * p4.wheel_radius_m / p4.enc_cpr; /* m per count of the sum */
    /* READY: nothing drives, nothing to move. */
    CHECK_EQ_INT(nudge_status(&h, &in, 1, 0.05f), PROTO_CMD_STATUS_REFUSED_MODE);
    /* ARMED in the paper's 2-state mode: no position loop either. */
    send_command(&h, 2, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(nudge_status(&h, &in, 3, 0.05f), PROTO_CMD_STATUS_REFUSED_MODE);
    /* Position hold switched on while ARMED: it holds this spot (x = 0). */
    apply_params(&h, &p4, &in);
    for (int i = 0; i < 10; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.x_held, 1);
    CHECK_NEAR(u_x_terms(&h, &p4), 0.0, 1e-6);
    const int32_t zero = h.r.x_zero;

    /* +5 cm: x is measured from the new setpoint, 5 cm ahead (x = -0.05 m, xdot still 0), so
     * u changes by exactly -k_x * (-0.05) in the iteration that received it. */
    CHECK_EQ_INT(nudge_status(&h, &in, 4, 0.05f), PROTO_CMD_STATUS_OK);
    const int32_t shift = (int32_t)lround(0.05 / m); /* 732.6 -> 733 counts of the sum */
    CHECK_EQ_INT(h.r.x_zero - zero, shift);
    CHECK_NEAR(u_x_terms(&h, &p4), -p4.k_x * -0.05, 1e-5);
    CHECK(fabs(p4.k_x * 0.05) > 8e-3); /* (the change is three decades above the tolerance) */

    /* Not finite or beyond +-NUDGE_MAX_M: INVALID_ARG, the setpoint stays. */
    const float bad[] = {NAN, -NAN, INFINITY, -INFINITY, 1.0f, -1.0f,
                         nextafterf(PROTO_NUDGE_MAX_M, 1.0f), -nextafterf(PROTO_NUDGE_MAX_M, 1.0f)};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        CHECK_EQ_INT(nudge_status(&h, &in, (uint16_t)(10 + i), bad[i]),
                     PROTO_CMD_STATUS_INVALID_ARG);
        CHECK_EQ_INT(h.r.x_zero - zero, shift);
        CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    }
    CHECK_NEAR(u_x_terms(&h, &p4), -p4.k_x * -0.05, 1e-5);

    /* A second +5 cm adds up to 10 cm; the bound itself is accepted and takes it back. */
    CHECK_EQ_INT(nudge_status(&h, &in, 20, 0.05f), PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.x_zero - zero, 2 * shift);
    CHECK_NEAR(u_x_terms(&h, &p4), -p4.k_x * -0.10, 1e-5);
    CHECK_EQ_INT(nudge_status(&h, &in, 21, -PROTO_NUDGE_MAX_M), PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.x_zero - zero, 2 * shift - (int32_t)lround(0.1 / m)); /* 1466 - 1465 */
    CHECK_NEAR(u_x_terms(&h, &p4), -p4.k_x * -m, 1e-5);
    /* Rolling to the setpoint zeroes the x term (xdot left out: one still iteration after). */
    in.enc_left += 1;
    step(&h, &in);
    step(&h, &in);
    CHECK_NEAR(u_x_terms(&h, &p4), 0.0, 1e-6);

    /* DISARMED: refused again, and the next ARM holds where the robot is then. */
    send_command(&h, 30, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(nudge_status(&h, &in, 31, 0.05f), PROTO_CMD_STATUS_REFUSED_MODE);
}


/* ---- the DC-motor drive (drive_mode 1) in the iteration ---- */

static void test_dc_drive_per_wheel_duties_and_telemetry(void)
{
    harness_t h;
    boot_ready(&h, -4.0f);
    robot_in_t in = sample(-4.0f, 1.5f); /* leaning forward: u = 2.1 N */
    in.batt_adc = 570;                   /* 570 x 4 x 5 V / 1024 = 11.13 V through the divider */
    proto_params_t p = h.r.params;
    p.drive_mode = 1;
    apply_params(&h, &p, &in);
    CHECK_EQ_INT(h.r.drive.mode, 1);
    send_command(&h, 1, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* The right wheel rolls forward at 3 counts a tick, the left stands: the right one needs
     * the larger duty (its back-EMF), both forward. */
    for (int i = 0; i < 80; i++) {
        in.enc_right += 3;
        step(&h, &in);
    }
    CHECK_NEAR(h.r.u, 2.07, 0.05);
    CHECK(h.out.motors_on);
    CHECK(h.out.duty_left > 0 && h.out.duty_right > h.out.duty_left + 20);
    proto_telemetry_t t = telemetry(&h);
    CHECK_EQ_INT(t.duty_left, h.out.duty_left);
    CHECK_EQ_INT(t.duty_right, h.out.duty_right);
    CHECK_NEAR(t.batt_mv, 11133.0, 25.0);
    CHECK_EQ_INT(t.drive_sat, 0);
    /* Far beyond what the battery gives against the right wheel's back-EMF: clipped, counted. */
    for (int i = 0; i < 60; i++) {
        in.enc_right -= 30; /* the right wheel spun backward hard (125 rad/s) */
        step(&h, &in);
    }
    t = telemetry(&h);
    CHECK(t.drive_sat > 0);
    /* A forward force on a wheel spun backward beyond its no-load speed needs more than the
     * battery's full backward voltage: -255. */
    CHECK_EQ_INT(h.out.duty_right, -255);
    const uint16_t sat = t.drive_sat;
    /* Counted per balancing run: DISARM, CALIBRATE, ARM starts it at 0. */
    send_command(&h, 2, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_EQ_INT(h.out.duty_left, 0);
    CHECK_EQ_INT(h.out.duty_right, 0);
    CHECK_EQ_INT(telemetry(&h).drive_sat, sat); /* kept for the station to read after the run */
    send_command(&h, 3, PROTO_CMD_CALIBRATE);
    const robot_in_t still = sample(0.0f, 1.5f);
    for (int i = 0; i < 500; i++) {
        step(&h, &still);
    }
    send_command(&h, 4, PROTO_CMD_ARM);
    step(&h, &still);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(telemetry(&h).drive_sat, 0);
}

/* ---- wiring: IMU mounting, reversed leads and encoders, the ARM interlock ---- */

static proto_command_ack_t arm_with(harness_t *h, uint16_t req, float arg, const robot_in_t *in)
{
    send_command_arg(h, req, PROTO_CMD_ARM, arg);
    step(h, in);
    return command_ack(h);
}

static void test_unconfirmed_wiring_refuses_arm_unless_overridden(void)
{
    harness_t h;
    uint8_t blank[PARAMS_IMAGE_LEN];
    memset(blank, 0xFF, sizeof blank); /* a new robot: nothing saved, nothing checked */
    boot(&h, blank, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    CHECK_EQ_INT(h.r.params.wiring_confirmed, 0);
    CHECK_EQ_INT(h.r.param_source, PROTO_PARAM_SOURCE_DEFAULTS);
    const robot_in_t in = sample(0.0f, 1.5f);
    for (int i = 0; i < 500; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    proto_command_ack_t a = arm_with(&h, 1, 0.0f, &in);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_REFUSED_WIRING);
    CHECK_EQ_INT(a.mode, PROTO_MODE_READY);
    CHECK(!h.out.motors_on);
    /* Any other argument is not the override. */
    CHECK_EQ_INT(arm_with(&h, 2, 2.0f, &in).status, PROTO_CMD_STATUS_REFUSED_WIRING);
    /* The expert override arms with the wiring as it is. */
    a = arm_with(&h, 3, PROTO_ARM_ARG_UNCONFIRMED_WIRING, &in);
    CHECK_EQ_INT(a.status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(a.mode, PROTO_MODE_ARMED);
    CHECK(h.out.motors_on);
    send_command(&h, 4, PROTO_CMD_DISARM);
    step(&h, &in);
    /* A station that confirms the wiring (PARAM_SET, as for any parameter): ARM as usual. */
    send_command(&h, 5, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 500; i++) {
        step(&h, &in);
    }
    proto_params_t p = h.r.params;
    p.wiring_confirmed = 1;
    apply_params(&h, &p, &in);
    CHECK_EQ_INT(arm_with(&h, 6, 0.0f, &in).status, PROTO_CMD_STATUS_OK);
    /* Saved, it is this robot's from the next boot on. */
    send_command(&h, 7, PROTO_CMD_DISARM);
    step(&h, &in);
    send_command(&h, 8, PROTO_CMD_SAVE_PARAMS);
    step(&h, &in);
    CHECK(h.out.save);
    uint8_t img[PARAMS_IMAGE_LEN];
    memcpy(img, h.r.image, sizeof img);
    boot(&h, img, PROTO_RESET_POWER_ON, ROBOT_IMU_OK);
    CHECK_EQ_INT(h.r.param_source, PROTO_PARAM_SOURCE_EEPROM);
    CHECK_EQ_INT(h.r.params.wiring_confirmed, 1);
}

/* What a chip mounted as `code` reads for a robot-frame sample (the table's inverse). */
#define MOUNT_ROW(code, name, f, l, u) {f, l, u},
static const int8_t mount_axes[PROTO_IMU_MOUNT_COUNT][3] = {PROTO_IMU_MOUNT_TABLE(MOUNT_ROW)};

static robot_in_t mounted(uint8_t code, const robot_in_t *robot_frame)
{
    robot_in_t in = *robot_frame;
    const int16_t acc[3] = {robot_frame->ax, robot_frame->ay, robot_frame->az};
    const int16_t gyr[3] = {robot_frame->gx, robot_frame->gy, robot_frame->gz};
    int16_t chip_acc[3] = {0, 0, 0}, chip_gyr[3] = {0, 0, 0};
    for (int i = 0; i < 3; i++) {
        const int8_t axis = mount_axes[code][i];
        const int k = (axis < 0 ? -axis : axis) - 1;
        chip_acc[k] = (int16_t)(axis < 0 ? -acc[i] : acc[i]);
        chip_gyr[k] = (int16_t)(axis < 0 ? -gyr[i] : gyr[i]);
    }
    in.ax = chip_acc[0];
    in.ay = chip_acc[1];
    in.az = chip_acc[2];
    in.gx = chip_gyr[0];
    in.gy = chip_gyr[1];
    in.gz = chip_gyr[2];
    return in;
}

static void test_every_imu_mounting_gives_the_robots_tilt_and_rate(void)
{
    /* A robot leaning 7 deg backward, turning backward at 11 dps, some yaw and roll on the
     * other axes: with imu_mount set to how the chip sits, the angle and rate are the
     * standard chip's, and TELEMETRY keeps the chip's raw axes. */
    robot_in_t robot = sample(7.0f, 11.0f);
    robot.ay = 900;
    robot.gx = -300;
    robot.gz = 450;
    const robot_in_t upright = sample(0.0f, 1.5f);
    harness_t ref; /* the standard chip, through the same iterations */
    boot_ready(&ref, 0.0f);
    apply_params(&ref, &ref.r.params, &upright);
    for (int i = 0; i < 300; i++) { /* the accelerometer compensation's filters settle */
        step(&ref, &upright);
    }
    step(&ref, &robot);
    const proto_telemetry_t want = telemetry(&ref);
    for (uint8_t code = 0; code < PROTO_IMU_MOUNT_COUNT; code++) {
        harness_t h;
        boot_ready(&h, 0.0f);
        proto_params_t p = h.r.params;
        p.imu_mount = code;
        const robot_in_t calib = mounted(code, &upright);
        apply_params(&h, &p, &calib);
        for (int i = 0; i < 300; i++) {
            step(&h, &calib);
        }
        const robot_in_t in = mounted(code, &robot);
        step(&h, &in);
        const proto_telemetry_t t = telemetry(&h);
        /* 2e-3 deg: where the compensation's integer filters come to rest after the switch
         * (a wrong axis or sign would be degrees off) */
        CHECK_NEAR(t.acc_angle_deg, want.acc_angle_deg, 2e-3);
        CHECK_NEAR(t.gyro_rate_dps, want.gyro_rate_dps, 1e-4);
        CHECK_EQ_INT(t.ax, in.ax); /* raw, as the chip read it */
        CHECK_EQ_INT(t.gz, in.gz);
    }
}

static void test_reversed_encoders_and_motors_are_turned_round(void)
{
    harness_t h;
    boot_ready(&h, -4.0f);
    robot_in_t in = sample(-4.0f, 1.5f); /* leaning forward: both wheels driven forward */
    proto_params_t p = h.r.params;
    p.wiring_reversed = PROTO_WIRING_MOTOR_LEFT | PROTO_WIRING_ENCODER_RIGHT;
    apply_params(&h, &p, &in);
    send_command(&h, 1, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* Both wheels roll forward: the right encoder, wired backward, counts down. */
    for (int i = 0; i < 40; i++) {
        in.enc_left += 2;
        in.enc_right -= 2;
        step(&h, &in);
    }
    const proto_telemetry_t t = telemetry(&h);
    CHECK_EQ_INT(t.enc_left, in.enc_left);
    CHECK_EQ_INT(t.enc_right, -in.enc_right); /* + forward in the telemetry */
    CHECK(t.duty_left > 0 && t.duty_right > 0); /* the drive's duties: both forward */
    CHECK_EQ_INT(h.out.duty_left, -t.duty_left); /* the swapped leads get the opposite pins */
    CHECK_EQ_INT(h.out.duty_right, t.duty_right);
    /* Position hold sees the robot moving forward (x > 0 pulls it back: u lower than at
     * rest), not standing still as the raw sum (left + right = 0) would say. */
    CHECK(h.r.enc_sum_prev == 2 * in.enc_left);
}

/* ---- the runaway guard ---- */

static void test_runaway_guard_faults_a_wheel_beyond_the_speed_limit(void)
{
    harness_t h;
    boot_armed(&h);
    robot_in_t in = sample(0.0f, 1.5f);
    /* 2.5 m/s at R = 32.5 mm, 1496 counts/rev, 500 Hz: 36.6 counts a tick. */
    CHECK_EQ_INT(h.r.run_lim, 36);
    CHECK_EQ_INT(h.r.run_len, 250); /* 500 ms */
    /* Just within: never. */
    for (int i = 0; i < 600; i++) {
        in.enc_left += 36;
        in.enc_right += 36;
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* Hovering at the limit (37, 35, 37, ...: as often beyond as within): never either. */
    for (int i = 0; i < 600; i++) {
        in.enc_right += (i & 1) ? 35 : 37;
        in.enc_left += 30;
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    /* One wheel beyond (spinning on the spot counts too): FAULT RUNAWAY after 500 ms. */
    int n = 0;
    while (h.r.ctrl.mode == PROTO_MODE_ARMED && n < 1000) {
        in.enc_left -= 40;
        step(&h, &in);
        n++;
    }
    CHECK(n >= 250 && n <= 252); /* the hovering left at most a count or two */
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_FAULT);
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_RUNAWAY);
    CHECK(has_event(&h, PROTO_EVENT_FAULT, PROTO_FAULT_RUNAWAY));
    CHECK(!h.out.motors_on); /* off in the iteration that found it */
    CHECK_EQ_INT(telemetry(&h).fault, PROTO_FAULT_RUNAWAY);
}

static void test_runaway_guard_only_while_armed_and_restarts_at_arm(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    for (int i = 0; i < 400; i++) { /* wheels turned fast by hand while READY */
        in.enc_left += 80;
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    send_command(&h, 1, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    for (int i = 0; i < 248; i++) {
        in.enc_left += 80;
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED); /* 500 ms from ARM, not from READY */
    for (int i = 0; i < 3; i++) {
        in.enc_left += 80;
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.fault, PROTO_FAULT_RUNAWAY);
}

/* ---- the identification excitation ---- */

static void test_excitation_is_the_documented_prbs_while_armed(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    const robot_in_t in = sample(0.0f, 1.5f);
    proto_params_t p = h.r.params;
    p.excite_amp_n = 0.75f;
    p.excite_bit_ms = 10; /* 5 iterations a bit */
    p.excite_seed = 0xACE1u;
    apply_params(&h, &p, &in);
    /* Not ARMED: u is the law's alone (0 upright, still, calibrated). */
    step(&h, &in);
    CHECK_NEAR(telemetry(&h).u, 0.0, 1e-3);
    send_command(&h, 1, PROTO_CMD_ARM);
    uint16_t lfsr = 0xACE1u;
    float bit_u = 0.0f;
    int plus = 0, minus = 0;
    for (int i = 0; i < 400; i++) {
        step(&h, &in);
        if (i % 5 == 0) {
            lfsr = (uint16_t)((lfsr >> 1) ^ (-(lfsr & 1u) & 0xB400u));
            bit_u = (lfsr & 1u) ? 0.75f : -0.75f;
        }
        const proto_telemetry_t t = telemetry(&h);
        CHECK_NEAR(t.u, bit_u, 1e-3); /* the law gives ~0 for the still sample */
        CHECK((t.duty_left > 0) == (bit_u > 0)); /* and it is what drives the wheels */
        plus += bit_u > 0;
        minus += bit_u < 0;
    }
    CHECK(plus > 120 && minus > 120);
    /* DISARM stops it in the same iteration; the next ARM replays the same sequence. */
    send_command(&h, 2, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK_NEAR(telemetry(&h).u, 0.0, 1e-3);
    CHECK(!h.out.motors_on);
    send_command(&h, 3, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 500; i++) {
        step(&h, &in);
    }
    send_command(&h, 4, PROTO_CMD_ARM);
    step(&h, &in);
    lfsr = (uint16_t)((0xACE1u >> 1) ^ (-(0xACE1u & 1u) & 0xB400u));
    CHECK_NEAR(telemetry(&h).u, (lfsr & 1u) ? 0.75 : -0.75, 1e-3);
}

/* ---- bring-up's motor test ---- */

static void test_motor_test_drives_one_motor_briefly_and_only_when_not_armed(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    proto_params_t p = h.r.params;
    p.wiring_reversed = PROTO_WIRING_MOTOR_RIGHT; /* the flag turns the test round too */
    apply_params(&h, &p, &in);
    /* READY: the left motor alone at 0.3 (77/255), on the pins and in the telemetry */
    send_command_arg(&h, 1, PROTO_CMD_MOTOR_TEST_LEFT, 0.3f);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    CHECK(h.out.motors_on);
    CHECK_EQ_INT(h.out.duty_left, 77);
    CHECK_EQ_INT(h.out.duty_right, 0);
    CHECK_EQ_INT(telemetry(&h).duty_left, 77);
    /* it runs PROTO_MOTOR_TEST_HOLD_MS (125 iterations at 500 Hz) after the command, then
     * stops by itself: a station that went away stops the wheel */
    const int hold = (int)((uint32_t)PROTO_MOTOR_TEST_HOLD_MS * h.r.params.loop_hz / 1000u);
    for (int i = 1; i < hold; i++) {
        step(&h, &in);
        CHECK(h.out.motors_on);
    }
    step(&h, &in);
    CHECK(!h.out.motors_on);
    CHECK_EQ_INT(h.out.duty_left, 0);
    CHECK_EQ_INT(telemetry(&h).duty_left, 0);
    /* the right motor backward: its swapped leads get the opposite pins */
    send_command_arg(&h, 2, PROTO_CMD_MOTOR_TEST_RIGHT, -0.2f);
    step(&h, &in);
    CHECK_EQ_INT(telemetry(&h).duty_right, -51);
    CHECK_EQ_INT(h.out.duty_right, 51);
    CHECK_EQ_INT(h.out.duty_left, 0);
    /* any other command stops it in the same iteration: DISARM first */
    send_command(&h, 3, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK(!h.out.motors_on);
    /* DISARMED runs it too; beyond the bound, NaN or inf is refused and stops it */
    send_command_arg(&h, 4, PROTO_CMD_MOTOR_TEST_LEFT, 0.5f);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_OK);
    CHECK(h.out.motors_on);
    const float bad[] = {0.51f, -0.6f, NAN, INFINITY};
    for (unsigned i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        send_command_arg(&h, (uint16_t)(5 + i), PROTO_CMD_MOTOR_TEST_LEFT, bad[i]);
        step(&h, &in);
        CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_INVALID_ARG);
        CHECK(!h.out.motors_on);
    }
    /* ARMED: refused (the law drives the motors), and the test does not outlive an ARM */
    send_command(&h, 10, PROTO_CMD_CALIBRATE);
    for (int i = 0; i < 600; i++) {
        step(&h, &in);
    }
    send_command_arg(&h, 11, PROTO_CMD_MOTOR_TEST_LEFT, 0.3f);
    step(&h, &in);
    send_command(&h, 12, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_ARMED);
    CHECK_EQ_INT(h.r.mt_left, 0);
    send_command_arg(&h, 13, PROTO_CMD_MOTOR_TEST_LEFT, 0.3f);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    send_command(&h, 14, PROTO_CMD_DISARM);
    step(&h, &in);
    CHECK(!h.out.motors_on);
    /* CALIBRATING: refused; FAULT: refused as every command but DISARM */
    send_command(&h, 15, PROTO_CMD_CALIBRATE);
    step(&h, &in);
    send_command_arg(&h, 16, PROTO_CMD_MOTOR_TEST_LEFT, 0.3f);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    CHECK(!h.out.motors_on);
    ctrl_fault(&h.r.ctrl, PROTO_FAULT_TILT);
    send_command_arg(&h, 17, PROTO_CMD_MOTOR_TEST_RIGHT, 0.3f);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_FAULT);
    CHECK(!h.out.motors_on);
}

static void test_a_new_imu_mounting_recalibrates(void)
{
    harness_t h;
    boot_ready(&h, 0.0f);
    robot_in_t in = sample(0.0f, 1.5f);
    proto_params_t p = h.r.params;
    p.imu_mount = 4; /* x_backward */
    apply_params(&h, &p, &in);
    /* the filter's angle and bias were learnt on the old axes: calibrating again */
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_CALIBRATING);
    send_command(&h, 1, PROTO_CMD_ARM);
    step(&h, &in);
    CHECK_EQ_INT(command_ack(&h).status, PROTO_CMD_STATUS_REFUSED_MODE);
    for (int i = 0; i < 600; i++) {
        step(&h, &in);
    }
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
    /* a set that keeps the mounting (a gain) does not */
    p = h.r.params;
    p.k_phi += 1.0f;
    apply_params(&h, &p, &in);
    CHECK_EQ_INT(h.r.ctrl.mode, PROTO_MODE_READY);
}

int main(void)
{
    test_golden_station_frames();
    test_boot_and_calibration();
    test_calibration_restarts_when_moved();
    test_arm_interlocks();
    test_disarm_stops_motors_same_iteration();
    test_tilt_fault_latches_until_disarm();
    test_imu_timeout_fault();
    test_boot_faults();
    test_overrun_streak();
    test_param_set_applied_next_iteration();
    test_param_set_rejections_change_nothing();
    test_param_get_and_set_in_same_burst();
    test_commands_save_reboot_reset_j();
    test_tx_full_drops_and_counts();
    test_hello_heartbeat_and_uptime();
    test_garbage_in_never_breaks_the_loop();
    test_encoder_fallback_after_quarter_second_of_hard_drive();
    test_encoder_fallback_drops_the_x_terms();
    test_no_false_trip_while_the_wheels_turn();
    test_fallback_balancing_with_pushes_does_not_fault();
    test_no_encoder_trip_in_two_state_mode();
    test_position_hold_switch_while_armed_is_bumpless();
    test_nudge_moves_the_setpoint();
    test_dc_drive_per_wheel_duties_and_telemetry();
    test_unconfirmed_wiring_refuses_arm_unless_overridden();
    test_every_imu_mounting_gives_the_robots_tilt_and_rate();
    test_reversed_encoders_and_motors_are_turned_round();
    test_runaway_guard_faults_a_wheel_beyond_the_speed_limit();
    test_runaway_guard_only_while_armed_and_restarts_at_arm();
    test_excitation_is_the_documented_prbs_while_armed();
    test_motor_test_drives_one_motor_briefly_and_only_when_not_armed();
    test_a_new_imu_mounting_recalibrates();
    return check_exit("test_robot");
}
