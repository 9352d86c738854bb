/*
 * main.c - wires the HAL to the portable core: one robot_step per tick.
 *
 * Order per iteration: wait for the tick (Timer2; its ISR has already started
 * the next IMU burst read), kick the watchdog, take the previous tick's
 * sample, read the encoders and the battery, run the core, drive the motors, then the slow
 * chores the core asked for (timer rate, EEPROM, IMU re-init, reboot).
 * loop_us is measured with Timer1 from the tick to the end of the work and
 * reported in the next TELEMETRY frame.
 */
#include <avr/interrupt.h>
#include <stddef.h>

#include "hal.h"
#include "params.h"
#include "robot.h"

static robot_t robot;

static uint8_t uart_rx(void *ctx, uint8_t *b)
{
    (void)ctx;
    return hal_uart_rx(b);
}

static uint8_t uart_tx(void *ctx, const uint8_t *buf, uint8_t len)
{
    (void)ctx;
    return hal_uart_tx(buf, len);
}

/* The EEPROM image is needed only here: in its own frame, its bytes are not kept off the
 * loop's stack for the robot's whole life (main never returns). */
static __attribute__((noinline)) void boot(uint8_t reset_cause, uint8_t imu)
{
    uint8_t image[PARAMS_IMAGE_LEN];
    hal_eeprom_read(PARAMS_EEPROM_ADDR, image, sizeof image);
    static const robot_io_t io = {uart_rx, uart_tx, NULL};
    robot_init(&robot, &io, image, reset_cause, imu, 2000u);
}

int main(void)
{
    hal_motors_init(); /* first: the L298 inputs low before anything else runs */
    const uint8_t reset_cause = hal_reset_cause();
    hal_clock_init();
    hal_uart_init();
    hal_enc_init();
    hal_batt_init();
    sei();
    hal_wdt_start();

    boot(reset_cause, hal_imu_init());
    robot_set_period(&robot, hal_tick_start(robot.params.loop_hz));

    robot_in_t in;
    robot_out_t out;
    uint16_t loop_us = 0;
    for (;;) {
        uint8_t late;
        const uint16_t ticks = hal_tick_wait(&late);
        const uint32_t t0 = hal_time_us();
        hal_wdt_kick();

        hal_imu_sample_t s;
        in.imu_status = hal_imu_take(&s);
        in.ax = s.ax;
        in.ay = s.ay;
        in.az = s.az;
        in.gx = s.gx;
        in.gy = s.gy;
        in.gz = s.gz;
        in.t_us = in.imu_status == HAL_IMU_OK ? s.t_us : t0;
        hal_enc_read(&in.enc_left, &in.enc_right);
        in.ticks = ticks;
        in.late = late;
        in.loop_us_prev = loop_us;
        in.batt_adc = hal_batt_read();

        robot_step(&robot, &in, &out);
        hal_motors_set(out.motors_on, out.duty_left, out.duty_right);

        if (out.new_loop_hz) {
            robot_set_period(&robot, hal_tick_start(out.new_loop_hz));
        }
        if (out.save) {
            hal_eeprom_write_start(PARAMS_EEPROM_ADDR, robot.image, PARAMS_IMAGE_LEN);
        }
        const uint8_t ee = hal_eeprom_poll();
        if (ee == HAL_EEPROM_DONE || ee == HAL_EEPROM_FAILED) {
            robot_eeprom_done(&robot, ee == HAL_EEPROM_DONE);
        }
        if (out.imu_reinit) {
            /* DISARMED after an IMU fault: the blocking set-up (~41 ms) is fine here. */
            robot_imu_reinit(&robot, hal_imu_init());
        }
        if (out.reboot) {
            hal_reboot();
        }
        loop_us = (uint16_t)(hal_time_us() - t0);
    }
}
