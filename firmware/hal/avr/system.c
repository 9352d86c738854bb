/*
 * system.c - reset cause, watchdog, software reboot.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "hal.h"
#include "proto_gen.h"
#include "uart.h"

#define REBOOT_MAGIC 0xB007u

/*
 * All three live in .noinit: hal_early_init runs in .init3, before the C
 * start-up clears .bss (.init4), which would wipe what it recorded. The
 * marker also survives the watchdog reset: it tells a REBOOT from a hang.
 */
static uint8_t reset_flags __attribute__((section(".noinit")));
static uint8_t software_reboot __attribute__((section(".noinit")));
static uint16_t reboot_marker __attribute__((section(".noinit")));

/*
 * Runs before main (.init3): after a watchdog reset the watchdog stays on
 * with its shortest timeout, so it must be stopped before the C start-up has
 * a chance to take longer. MCUSR is read and cleared here. Optiboot clears
 * MCUSR itself and passes it in r2; use that when MCUSR reads 0.
 */
void hal_early_init(void) __attribute__((naked, used, section(".init3")));
void hal_early_init(void)
{
    uint8_t r2;
    __asm__ __volatile__("mov %0, r2" : "=r"(r2));
    reset_flags = MCUSR;
    MCUSR = 0;
    wdt_disable();
    if (reset_flags == 0) {
        reset_flags = r2 & 0x0Fu;
    }
    software_reboot = reboot_marker == REBOOT_MAGIC;
    reboot_marker = 0;
}

uint8_t hal_reset_cause(void)
{
    if (reset_flags & _BV(WDRF)) {
        return software_reboot ? PROTO_RESET_SOFTWARE : PROTO_RESET_WATCHDOG;
    }
    if (reset_flags & _BV(BORF)) {
        return PROTO_RESET_BROWN_OUT;
    }
    if (reset_flags & _BV(EXTRF)) {
        return PROTO_RESET_EXTERNAL;
    }
    if (reset_flags & _BV(PORF)) {
        return PROTO_RESET_POWER_ON;
    }
    return PROTO_RESET_UNKNOWN;
}

void hal_wdt_start(void)
{
    wdt_enable(WDTO_60MS);
}

void hal_wdt_kick(void)
{
    wdt_reset();
}

void hal_reboot(void)
{
    hal_motors_set(0, 0, 0);
    /* Let the COMMAND_ACK leave: 256 bytes take 2.6 ms at 1 Mbaud. */
    const uint32_t t0 = hal_time_us();
    uart_idle_begin();
    while (!hal_uart_tx_empty() && hal_time_us() - t0 < 5000u) {
        uart_idle_send();
    }
    reboot_marker = REBOOT_MAGIC;
    wdt_enable(WDTO_15MS);
    for (;;) {
    }
}
