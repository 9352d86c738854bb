/*
 * fuzz_robot.c - libFuzzer: arbitrary bytes from the "station" into whole
 * control-loop iterations, under ASan and UBSan (make fuzz).
 *
 * The input is split: the first byte picks how many bytes each iteration's
 * RX gets, the rest is the byte stream. Between bursts the IMU samples and
 * the tick count vary with the data, so every mode can be reached. Checked
 * besides memory safety: every iteration sends its TELEMETRY frame, and the
 * motors run only in ARMED.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "params.h"
#include "proto_frame.h"
#include "robot.h"

typedef struct {
    const uint8_t *data;
    size_t len, pos, burst_end;
    proto_decoder_t dec;
    int telemetry;
} fuzz_t;

static uint8_t fz_rx(void *ctx, uint8_t *b)
{
    fuzz_t *f = ctx;
    if (f->pos >= f->burst_end) {
        return 0;
    }
    *b = f->data[f->pos++];
    return 1;
}

static uint8_t fz_tx(void *ctx, const uint8_t *buf, uint8_t len)
{
    fuzz_t *f = ctx;
    for (uint8_t i = 0; i < len; i++) {
        proto_frame_t fr;
        if (proto_decoder_feed(&f->dec, buf[i], &fr) == PROTO_FEED_FRAME &&
            fr.msg_id == PROTO_MSG_TELEMETRY) {
            f->telemetry++;
        }
    }
    return len < 200u;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static robot_t r;
    fuzz_t f;
    memset(&f, 0, sizeof f);
    f.data = data;
    f.len = size;
    proto_decoder_init(&f.dec);
    uint8_t img[PARAMS_IMAGE_LEN];
    memset(img, 0xFF, sizeof img);
    if (size > PARAMS_IMAGE_LEN + 1u && (data[0] & 1u)) {
        memcpy(img, data + 1, PARAMS_IMAGE_LEN); /* a random EEPROM image too */
    }
    const robot_io_t io = {fz_rx, fz_tx, &f};
    robot_init(&r, &io, img, size ? data[0] % 6u : 0u, ROBOT_IMU_OK, 2000);
    const size_t burst = size ? 1u + data[0] % 97u : 1u;
    uint32_t it = 0;
    while (f.pos < f.len && it < 4000u) {
        f.burst_end = f.pos + burst < f.len ? f.pos + burst : f.len;
        robot_in_t in;
        memset(&in, 0, sizeof in);
        const uint8_t k = f.data[f.pos];
        in.imu_status = (k & 0x70u) == 0x70u ? ROBOT_IMU_TIMEOUT : ROBOT_IMU_OK;
        in.ax = (int16_t)((k & 0x0Fu) * 300 - 2000);
        in.az = 16000;
        in.gy = (int16_t)((int)(k >> 4) - 8);
        in.ticks = (k & 0x80u) ? 2u : 1u;
        in.enc_left = (int32_t)it * (k & 3u);
        in.enc_right = -(int32_t)it;
        robot_out_t out;
        const int before = f.telemetry;
        robot_step(&r, &in, &out);
        if (f.telemetry != before + 1) {
            abort(); /* every iteration sends exactly one TELEMETRY frame */
        }
        if (out.motors_on && r.ctrl.mode != PROTO_MODE_ARMED) {
            abort();
        }
        if (out.save) {
            robot_eeprom_done(&r, 1);
        }
        it++;
    }
    return 0;
}
