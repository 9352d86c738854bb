/*
 * mmcu.c - tells simavr the MCU and clock (the .mmcu section of the ELF).
 *
 * Built without LTO (see the Makefile): the tag's name and frequency records
 * are referenced by nothing, and LTO would drop them; the linker keeps the
 * whole .mmcu input section because of --undefined=_mmcu. It is not loaded
 * into the chip (avr-objcopy -R .mmcu).
 */
#include "avr_mcu_section.h"

AVR_MCU(F_CPU, "atmega328p");
