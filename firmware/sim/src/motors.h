/*
 * motors.h: the L298 and the wheel encoders, as the firmware sees them.
 *
 * Motors (hardware contract): ENA = OC0A (PD6), ENB = OC0B (PD5), Timer0
 * fast PWM; direction IN1/IN2 = PD7/PB0 (left), IN3/IN4 = PB1/PB2 (right);
 * forward IN1=1 IN2=0, backward IN1=0 IN2=1, both 1 brake, both 0 coast.
 * The duty is read from the registers each plant step (the PWM IRQ fires
 * only when OCR changes): OCR0x/255 while COM0x1 connects the pin and
 * Timer0 runs, else the PORT bit as a plain GPIO (0 or 1). motors_inputs()
 * gives the L298's state per wheel for the DC drive (drive.h);
 * motors_force_n() is the ideal force source instead: the force on the cart
 * is the mean of both wheels, u = sign * duty/255 * u_max_n, optionally
 * with a back-EMF (vnl_mps).
 *
 * Encoders: quadrature x4, enc_cpr counts per wheel revolution, positive
 * rolling forward, A leading B when counting up (A,B: 00 10 11 01 00 ...).
 * Left A/B = PD2/PD4, right A/B = PD3/PC0 (PCINT18/20, PCINT19/8). An
 * encoder measures the wheel relative to the motor housing on the body
 * (x/r + phi on the floor: rolling forward, body leaning backward both turn
 * the wheel forward relative to the body); the caller gives that angle.
 * Edges are spread evenly over the plant step by a cycle timer, so a
 * pin-change ISR sees every one. The encoder outputs drive the pins as
 * push-pull outputs: they are declared to simavr as "external" levels,
 * which win over the pull-ups the firmware enables (else every PORTD write
 * would force them back to 1).
 *
 * Miswiring (a robot built wrong, the firmware not told): a motor with its
 * leads swapped (motor_sign -1) turns its wheel backward for the pins'
 * "forward"; an encoder wired backwards (sign -1: A and B swapped) counts
 * down rolling forward. Both default to +1, the hardware contract.
 */
#ifndef SIM_MOTORS_H
#define SIM_MOTORS_H

#include <stdint.h>

#include "drive.h"
#include "sim_avr.h"

typedef struct encoder_t {
	struct avr_t *avr;
	struct motors_t *m;
	avr_irq_t *pin_a, *pin_b;
	char port_a, port_b;
	uint8_t bit_a, bit_b;
	int64_t emitted;         /* count already on the pins */
	int64_t target;          /* count to reach */
	avr_cycle_count_t spacing;
	uint8_t a, b;            /* pin levels now */
	int force;               /* drive both pins on the next update */
	int enabled;             /* 0: dead (unplugged): the pins stay where they are */
	int sign;                /* +1, or -1 for an encoder wired backwards (A and B swapped) */
	double offset;           /* counts: keeps the pins still across a reset or a re-plug */
} encoder_t;

typedef struct motors_t {
	struct avr_t *avr;
	double u_max_n;
	double enc_cpr;
	encoder_t enc[2];        /* left, right */
	uint8_t ext_c, ext_d;    /* encoder levels driven on ports C and D */
	double duty_left, duty_right;   /* signed, -1..1, as the pins command it */
	double vnl_mps;          /* DC motor no-load wheel speed; 0 = ideal force source */
	int motor_sign[2];       /* +1, or -1 for a motor whose leads are swapped (left, right) */
} motors_t;

/* Motor and encoder signs +1 (the contract's wiring); set motor_sign[] and
 * motors_encoder_reverse() after this for a miswired robot. */
void motors_init(struct avr_t *avr, motors_t *m, double u_max_n, double enc_cpr);

/* Wire encoder `wheel` (0 left, 1 right) backwards (reversed = 1) or right
 * (0), before the first update: its count runs against the wheel's angle. */
void motors_encoder_reverse(motors_t *m, int wheel, int reversed);

/* Read the L298 inputs now: per wheel DRIVE_ON with the signed duty the
 * motor gets (the pins' times motor_sign), DRIVE_BRAKE with the enable
 * share, or DRIVE_COAST (enable off or both inputs low). Also sets
 * duty_left/right (the pins' duty). */
void motors_inputs(motors_t *m, drive_in_t *in);

/* Read the L298 inputs now; returns the force on the cart in N for a wheel
 * rim speed v_rel_mps relative to the body (x_dot + r phi_dot). With
 * vnl_mps > 0, each driven wheel is a DC motor with back-EMF:
 * F = u_max (d - v_rel / vnl) (stall force u_max at full duty, zero force at
 * the no-load speed), an undriven wheel (IN1 = IN2 = 0, enable off) coasts
 * (F = 0), IN1 = IN2 = 1 brakes (F = -u_max v_rel / vnl). */
double motors_force_n(motors_t *m, double v_rel_mps);

/* Move each encoder to its wheel's angle wheel_rad[] (left, right; relative
 * to the body) within step_cycles. */
void motors_encoders_update(motors_t *m, const double wheel_rad[2], avr_cycle_count_t step_cycles);

/* Let the encoders' pins stay where they are for wheel angle wheel_rad
 * (reset: the robot was lifted, not rolled). */
void motors_encoders_jump(motors_t *m, double wheel_rad);

/* Kill (enabled = 0) or revive an encoder (wheel 0 left, 1 right): a dead one
 * emits no edges; revived, it counts on from where it stopped (no burst of
 * edges for the motion it missed), as a re-plugged encoder would. */
void motors_encoder_enable(motors_t *m, int wheel, int enabled, double wheel_rad);

#endif
