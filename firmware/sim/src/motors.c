/* motors.c: L298 inputs and quadrature encoder outputs (see motors.h). */
#include "motors.h"

#include <math.h>
#include <stdlib.h>

#include "avr_extint.h"
#include "avr_ioport.h"

/* ATmega328P data-space addresses. */
#define R_PORTB 0x25
#define R_DDRB 0x24
#define R_PORTD 0x2B
#define R_DDRD 0x2A
#define R_TCCR0A 0x44
#define R_TCCR0B 0x45
#define R_OCR0A 0x47
#define R_OCR0B 0x48

static int out_bit(struct avr_t *avr, int port, int ddr, int bit)
{
	/* A pin the firmware has not made an output floats: the L298 reads 0. */
	return (avr->data[ddr] >> bit) & (avr->data[port] >> bit) & 1;
}

static double enable_duty(struct avr_t *avr, int com1_bit, int ocr, int pin)
{
	uint8_t tccr0a = avr->data[R_TCCR0A];
	int running = (avr->data[R_TCCR0B] & 7) != 0;
	int pwm_mode = (tccr0a & 3) != 0; /* WGM01:0 != 0: a PWM or CTC mode */
	if (((tccr0a >> com1_bit) & 1) && running && pwm_mode)
		return ((avr->data[R_DDRD] >> pin) & 1) ? avr->data[ocr] / 255.0 : 0.0;
	return out_bit(avr, R_PORTD, R_DDRD, pin) ? 1.0 : 0.0;
}

/* +1 forward, -1 backward, 0 coast, 2 brake (both inputs high). */
static int direction(int fwd, int back)
{
	return fwd && !back ? 1 : (!fwd && back ? -1 : (fwd && back ? 2 : 0));
}

static double wheel_force(const motors_t *m, int dir, double duty, double v_rel_mps, double *signed_duty)
{
	if (dir == 2 || duty == 0.0) {
		*signed_duty = 0.0;
		if (dir == 2 && duty > 0.0 && m->vnl_mps > 0.0)
			return -m->u_max_n * duty * v_rel_mps / m->vnl_mps; /* short-circuit brake */
		return 0.0;
	}
	*signed_duty = dir * duty;
	if (dir == 0)
		return 0.0;
	if (m->vnl_mps <= 0.0)
		return *signed_duty * m->u_max_n;
	/* PWM at duty d averages the supply to d V: torque ~ (d V - k_e w). */
	return m->u_max_n * (*signed_duty - v_rel_mps / m->vnl_mps);
}

void motors_inputs(motors_t *m, drive_in_t *in)
{
	struct avr_t *avr = m->avr;
	double d[2] = {enable_duty(avr, 7, R_OCR0A, 6), enable_duty(avr, 5, R_OCR0B, 5)};
	int dir[2] = {
		direction(out_bit(avr, R_PORTD, R_DDRD, 7), out_bit(avr, R_PORTB, R_DDRB, 0)),
		direction(out_bit(avr, R_PORTB, R_DDRB, 1), out_bit(avr, R_PORTB, R_DDRB, 2)),
	};
	double pins[2] = {0.0, 0.0};
	for (int k = 0; k < 2; k++) {
		if (d[k] > 0.0 && (dir[k] == 1 || dir[k] == -1)) {
			in->mode[k] = DRIVE_ON;
			pins[k] = dir[k] * d[k];
			in->duty[k] = m->motor_sign[k] * pins[k];
		} else if (d[k] > 0.0 && dir[k] == 2) {
			in->mode[k] = DRIVE_BRAKE;
			in->duty[k] = d[k];
		} else {
			in->mode[k] = DRIVE_COAST; /* enable off, or both inputs low */
			in->duty[k] = 0.0;
		}
	}
	m->duty_left = pins[0];
	m->duty_right = pins[1];
}

double motors_force_n(motors_t *m, double v_rel_mps)
{
	struct avr_t *avr = m->avr;
	double dl = enable_duty(avr, 7, R_OCR0A, 6); /* COM0A1, OCR0A, PD6 */
	double dr = enable_duty(avr, 5, R_OCR0B, 5); /* COM0B1, OCR0B, PD5 */
	int sl = direction(out_bit(avr, R_PORTD, R_DDRD, 7), out_bit(avr, R_PORTB, R_DDRB, 0));
	int sr = direction(out_bit(avr, R_PORTB, R_DDRB, 1), out_bit(avr, R_PORTB, R_DDRB, 2));
	/* A motor with swapped leads turns the other way: its direction flips,
	 * braking (both inputs high) and coasting do not. */
	double fl = wheel_force(m, sl == 2 ? 2 : sl * m->motor_sign[0], dl, v_rel_mps, &m->duty_left);
	double fr = wheel_force(m, sr == 2 ? 2 : sr * m->motor_sign[1], dr, v_rel_mps, &m->duty_right);
	m->duty_left *= m->motor_sign[0]; /* the pins' duty, as motors_inputs() reports it */
	m->duty_right *= m->motor_sign[1];
	return 0.5 * (fl + fr);
}

#define ENC_MASK_C 0x01u                       /* PC0 */
#define ENC_MASK_D ((1u << 2) | (1u << 3) | (1u << 4)) /* PD2 PD3 PD4 */

/* Drive one encoder line: the external level (over any pull-up), then the
 * pin IRQ, which sets PINx and raises the pin-change interrupt. */
static void drive(encoder_t *e, char port, uint8_t bit, avr_irq_t *irq, uint8_t level)
{
	motors_t *m = e->m;
	uint8_t *ext = port == 'C' ? &m->ext_c : &m->ext_d;
	*ext = (uint8_t)((*ext & ~(1u << bit)) | ((unsigned)level << bit));
	avr_ioport_external_t x = {
		.mask = port == 'C' ? ENC_MASK_C : ENC_MASK_D,
		.value = *ext,
	};
	avr_ioctl(e->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), &x);
	avr_raise_irq(irq, level);
}

/* Gray code position of a count: (A, B) for count mod 4 = 0..3 is
 * 00, 10, 11, 01: counting up, A changes first (A leads B). */
static void put_pins(encoder_t *e, int64_t count)
{
	int q = (int)(((count % 4) + 4) % 4);
	static const uint8_t a[4] = {0, 1, 1, 0}, b[4] = {0, 0, 1, 1};
	/* Raise only the pin that changes: simavr raises the pin-change
	 * interrupt on every notify, changed or not. */
	if (e->a != a[q] || e->force) {
		e->a = a[q];
		drive(e, e->port_a, e->bit_a, e->pin_a, a[q]);
	}
	if (e->b != b[q] || e->force) {
		e->b = b[q];
		drive(e, e->port_b, e->bit_b, e->pin_b, b[q]);
	}
	e->force = 0;
}

static avr_cycle_count_t edge_timer(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	encoder_t *e = (encoder_t *)param;
	if (e->emitted == e->target)
		return 0;
	e->emitted += e->target > e->emitted ? 1 : -1;
	put_pins(e, e->emitted);
	return e->emitted == e->target ? 0 : when + e->spacing;
}

static double counts_of(const motors_t *m, const encoder_t *e, double wheel_rad)
{
	return e->sign * wheel_rad / (2.0 * M_PI) * m->enc_cpr + e->offset;
}

void motors_init(struct avr_t *avr, motors_t *m, double u_max_n, double enc_cpr)
{
	m->avr = avr;
	m->u_max_n = u_max_n;
	m->enc_cpr = enc_cpr;
	m->duty_left = m->duty_right = 0.0;
	m->vnl_mps = 0.0;
	m->motor_sign[0] = m->motor_sign[1] = 1;
	m->ext_c = m->ext_d = 0;
	/* PD2/PD3 are also INT0/INT1. simavr 1.6 polls a low INT pin every
	 * cycle for the (default) low-level trigger, even with the interrupt
	 * masked, and starts a new poller at each falling edge: a 5x slow-down
	 * with encoders toggling. Level triggering then acts as a falling edge;
	 * the firmware uses pin-change interrupts on these pins. */
	avr_extint_set_strict_lvl_trig(avr, 0, 0);
	avr_extint_set_strict_lvl_trig(avr, 1, 0);
	struct {
		char port;
		int pin;
	} pins[2][2] = {{{'D', 2}, {'D', 4}}, {{'D', 3}, {'C', 0}}};
	for (int w = 0; w < 2; w++) {
		encoder_t *e = &m->enc[w];
		e->avr = avr;
		e->m = m;
		e->port_a = pins[w][0].port;
		e->bit_a = (uint8_t)pins[w][0].pin;
		e->port_b = pins[w][1].port;
		e->bit_b = (uint8_t)pins[w][1].pin;
		e->pin_a = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins[w][0].port), pins[w][0].pin);
		e->pin_b = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins[w][1].port), pins[w][1].pin);
		e->emitted = e->target = 0;
		e->spacing = 1;
		e->force = 1;
		e->enabled = 1;
		e->sign = 1;
		e->offset = 0.0;
		put_pins(e, 0);
	}
}

void motors_encoder_reverse(motors_t *m, int wheel, int reversed)
{
	m->enc[wheel].sign = reversed ? -1 : 1;
}

void motors_encoders_update(motors_t *m, const double wheel_rad[2], avr_cycle_count_t step_cycles)
{
	for (int w = 0; w < 2; w++) {
		encoder_t *e = &m->enc[w];
		if (!e->enabled)
			continue;
		int64_t target = (int64_t)floor(counts_of(m, e, wheel_rad[w]));
		int64_t n = target - e->emitted;
		e->target = target;
		if (n == 0)
			continue;
		/* Spread the edges over the step; leave room for the last one. */
		e->spacing = step_cycles / (avr_cycle_count_t)(llabs(n) + 1);
		if (e->spacing < 1)
			e->spacing = 1;
		avr_cycle_timer_register(m->avr, e->spacing, edge_timer, e);
	}
}

void motors_encoders_jump(motors_t *m, double wheel_rad)
{
	/* Keep the pins where they are: shift the offset so that (x, phi) maps
	 * to the count already emitted (the robot was lifted, not rolled). */
	for (int w = 0; w < 2; w++) {
		encoder_t *e = &m->enc[w];
		e->offset = 0.0;
		e->offset = (double)e->emitted + 0.5 - counts_of(m, e, wheel_rad);
		avr_cycle_timer_cancel(m->avr, edge_timer, e);
		e->target = e->emitted;
	}
}

void motors_encoder_enable(motors_t *m, int wheel, int enabled, double wheel_rad)
{
	encoder_t *e = &m->enc[wheel];
	if (!enabled) {
		/* Dead at once: the edges still pending for this step are not emitted. */
		avr_cycle_timer_cancel(m->avr, edge_timer, e);
		e->target = e->emitted;
	} else if (!e->enabled) {
		e->offset = 0.0;
		e->offset = (double)e->emitted + 0.5 - counts_of(m, e, wheel_rad);
	}
	e->enabled = enabled;
}
