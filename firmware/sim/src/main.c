/*
 * main.c: robot-sim, the simulated balancing robot.
 *
 * Runs an unmodified ATmega328P ELF in the (patched) simavr core and wires
 * virtual hardware to it: an MPU6050 on TWI fed by the plant (imu.h): the
 * wheeled inverted pendulum on DC gear motors, an L298 and a battery
 * (wip.h, drive.h; --motor-model dc), or the paper's cart-pendulum pushed by
 * an ideal force source (plant.h; --motor-model ideal_force); the L298
 * motor inputs and wheel encoders (motors.h), the battery voltage on ADC1,
 * UART0 on a pty (pty_bridge.h), and a scenario socket (control.h). The
 * plant steps in lock-step with the AVR cycle counter: one cycle timer
 * every 1/plant_hz of simulated time, where simulated time =
 * AVR cycles / F_CPU, the clock of the firmware's t_us. Every 1 ms of
 * simulated time the pty and the socket are serviced and, unless free
 * running, the wall clock is matched. Part of groundstation (GPL-3.0+:
 * links simavr).
 *
 * stdout carries one JSON line at start-up ("ready": pty path, socket,
 * noise figures) and one at exit ("exit": statistics); logs go to stderr.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_twi.h"
#include "sim_avr.h"
#include "sim_elf.h"

#include "control.h"
#include "drive.h"
#include "imu.h"
#include "motors.h"
#include "mpu6050.h"
#include "plant.h"
#include "pty_bridge.h"
#include "stand.h"
#include "twi_monitor.h"
#include "wip.h"

#define DEG (M_PI / 180.0)
#define AVCC_MV 5000u         /* the ATmega328P's AVcc: the ADC reference the drive reads against */

enum { MODEL_IDEAL_FORCE = 0, MODEL_DC = 1 };

typedef struct options_t {
	const char *elf;
	const char *pty_link;
	const char *control_path;
	uint64_t seed;
	double tilt_deg;
	int hold;                 /* hold at tilt until the motors drive */
	double speed;             /* 1 = real time, 0 = free running */
	double duration_s;        /* simulated seconds, 0 = until stopped */
	double plant_hz;
	double truth_hz;
	double u_max_n, enc_cpr, wheel_radius_m;
	double motor_vnl_mps;
	int motor_model;          /* MODEL_IDEAL_FORCE or MODEL_DC */
	double batt_divider;      /* V_batt / V_pin on ADC1; 0: not wired */
	int selftest;
	int motor_reversed[2];    /* miswiring: a motor's leads swapped (left, right) */
	int encoder_reversed[2];  /* miswiring: an encoder's A and B swapped */
	int imu_mount;            /* miswiring: the chip's mounting, a code of the table */
	plant_params_t plant;
	wip_params_t wip;         /* the DC model's wheels, rotors and drive (its body: plant) */
	imu_params_t imu;
} options_t;

typedef struct sim_t {
	options_t o;
	avr_t *avr;
	plant_t plant;            /* ideal_force: the cart-pendulum */
	wip_t wip;                /* dc: the wheeled robot */
	stand_t stand;            /* dc, lifted: each wheel on its own motor */
	double lift_base_rad;     /* the wheels' angle (relative to the body) when lifted */
	avr_irq_t *adc1;
	uint32_t adc1_mv;         /* fed to simavr's ADC1 input */
	imu_t imu;
	mpu6050_t mpu;
	twi_monitor_t twi;
	motors_t motors;
	pty_bridge_t pty;
	control_t ctl;
	avr_cycle_count_t step_cycles;
	uint64_t steps;
	int io_every;             /* plant steps per 1 ms service */
	int truth_every;          /* plant steps per truth record, 0 = off */
	int held;
	int guided;               /* dc: a hand holds the pitch, the wheels roll it on the floor */
	double force_n;           /* truth "u": the force (ideal), the motors' torque at the wheels / r (dc) */
	double delivered_n;       /* truth "u_delivered": what acts on the plant, friction included */
	double hold_x_m;
	/* A hand turning the held or lifted body smoothly from p0 to p1 between
	 * t0 and t1 (simulated s): phi = p0 + (p1 - p0) (1 - cos(pi tau)) / 2,
	 * tau = (t - t0) / (t1 - t0); rate and acc are that profile's phi' and
	 * phi'' now, what the gyro and the accelerometer sense. */
	struct {
		int on;
		double t0, t1, p0, p1, rate, acc;
	} turn;
	/* pacing */
	uint64_t wall0_ns;
	avr_cycle_count_t cycle0;
	uint64_t start_ns;
	avr_cycle_count_t start_cycle;
	double max_lag_s;
	unsigned resets;          /* AVR resets (watchdog) since start */
	pid_t parent;             /* who started us; a change means we were orphaned */
} sim_t;

static volatile int g_stop;

static void on_signal(int sig)
{
	(void)sig;
	g_stop = 1;
}

static uint64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static double cpu_s(void)
{
	struct rusage ru;
	getrusage(RUSAGE_SELF, &ru);
	return (double)ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6
		+ (double)ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
}

static double sim_time_s(const sim_t *s)
{
	return (double)s->avr->cycle / (double)s->avr->frequency;
}

/* simavr's default sleep callback usleeps to wall time; pacing is ours. */
static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr;
	(void)how_long;
}

/* simavr logs to stdout; stdout is our JSON channel: warnings and errors
 * go to stderr, the rest (loader chatter) is dropped. */
static void logger(avr_t *avr, const int level, const char *format, va_list ap)
{
	(void)avr;
	if (level <= LOG_WARNING)
		vfprintf(stderr, format, ap);
}

static void reset_pacing(sim_t *s)
{
	s->wall0_ns = now_ns();
	s->cycle0 = s->avr->cycle;
}

static void pace(sim_t *s)
{
	if (s->o.speed <= 0)
		return;
	double sim_dt = (double)(s->avr->cycle - s->cycle0) / (double)s->avr->frequency;
	uint64_t target = s->wall0_ns + (uint64_t)(sim_dt / s->o.speed * 1e9);
	uint64_t now = now_ns();
	if (now < target) {
		struct timespec ts = {(time_t)(target / 1000000000ull), (long)(target % 1000000000ull)};
		clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
	} else {
		double lag = (double)(now - target) * 1e-9;
		if (lag > s->max_lag_s)
			s->max_lag_s = lag;
		/* Far behind (a stall, a loaded machine): follow the wall clock from
		 * here instead of running fast to catch up. */
		if (lag > 0.1)
			reset_pacing(s);
	}
}

static int is_dc(const sim_t *s)
{
	return s->o.motor_model == MODEL_DC;
}

/* The active model's state, floor contact and parameters (for the IMU: g). */
static const plant_state_t *state_now(const sim_t *s)
{
	return is_dc(s) ? &s->wip.s : &s->plant.s;
}

/* Guided, the wheeled model runs its "body still, the wheels roll it"
 * configuration (wip.h's fallen one) at the hand's pitch: not a fall. */
static int fallen_now(const sim_t *s)
{
	return is_dc(s) ? s->wip.fallen && !s->guided : s->plant.fallen;
}

static int lifted_now(const sim_t *s)
{
	return is_dc(s) && s->wip.lifted;
}

/* The drive's currents and battery now: the stand's while lifted. */
static const drive_out_t *drive_now(const sim_t *s)
{
	return lifted_now(s) ? &s->stand.out : &s->wip.out;
}

/* Wheel k's angle relative to the body: what its encoder counts. On the
 * floor both wheels turn alike (x / r + phi); lifted each on its own. */
static double wheel_rad_of(const sim_t *s, int k)
{
	if (lifted_now(s))
		return s->lift_base_rad + s->stand.th_rad[k];
	if (is_dc(s))
		return wip_wheel_rel_rad(&s->wip);
	return s->plant.s.x_m / s->o.wheel_radius_m + s->plant.s.phi_rad;
}

static void update_encoders(sim_t *s)
{
	const double rad[2] = {wheel_rad_of(s, 0), wheel_rad_of(s, 1)};
	motors_encoders_update(&s->motors, rad, s->step_cycles);
}

static void put_down(sim_t *s);

/* Lift the body where it is (dc): the wheels free, still, each counted from here. */
static void lift_up(sim_t *s)
{
	put_down(s);
	s->lift_base_rad = wheel_rad_of(s, 0);
	wip_set_lifted(&s->wip, 1);
	stand_reset(&s->stand);
	stand_update(&s->stand, &s->wip.p, &s->wip.in);
}

/* Put a lifted body down: the wheels stop relative to the body at once and
 * turn together again; the encoders' pins stay where they are. */
static void put_down(sim_t *s)
{
	if (!lifted_now(s))
		return;
	wip_set_lifted(&s->wip, 0);
	motors_encoders_jump(&s->motors, wheel_rad_of(s, 0));
}

/* Guide the body (dc): held at phi_rad by a hand, at rest, rolling freely on
 * its wheels: a x'' = tau / r - b x', the hand taking the reaction. */
static void guide_at(sim_t *s, double phi_rad)
{
	put_down(s);
	plant_state_t st = {phi_rad, 0.0, s->wip.s.x_m, 0.0};
	wip_set_state(&s->wip, &st);
	s->wip.fallen = 1;
	wip_update(&s->wip);
	s->guided = 1;
}

/* Let go of a guided body: the model back on the floor at its pitch. */
static void unguide(sim_t *s)
{
	if (!s->guided)
		return;
	s->guided = 0;
	plant_state_t st = s->wip.s;
	wip_set_state(&s->wip, &st);
}

static const plant_params_t *body_params(const sim_t *s)
{
	return is_dc(s) ? &s->wip.p.body : &s->plant.p;
}

static void set_state(sim_t *s, const plant_state_t *st)
{
	if (is_dc(s))
		wip_set_state(&s->wip, st);
	else
		plant_set_state(&s->plant, st);
}


/* Accelerations now: zero while a hand holds the body still (or lifted),
 * the turn's while the hand turns it. */
static void accel_now(const sim_t *s, double *x_ddot, double *phi_ddot)
{
	int still = s->held || (is_dc(s) && s->wip.lifted);
	*x_ddot = still ? 0.0 : (is_dc(s) ? s->wip.x_ddot_mps2 : s->plant.x_ddot_mps2);
	*phi_ddot = still ? (s->turn.on ? s->turn.acc : 0.0)
		: (is_dc(s) ? s->wip.phi_ddot_rps2 : s->plant.phi_ddot_rps2);
}

/* The body's motion as the IMU feels it: the lifted model keeps phi' at 0
 * (it does not integrate a hand's turn), the turn knows the rate. */
static plant_state_t sensed_state(const sim_t *s)
{
	plant_state_t st = *state_now(s);
	if (s->turn.on)
		st.phi_dot_rps = s->turn.rate;
	return st;
}

/* The battery's terminal voltage through the divider on ADC1 (PC1). simavr
 * 1.6 converts mV to counts as mV * 1023 / AVcc (truncated) where the chip
 * gives V * 1024 / AVcc: feed the smallest mV that simavr turns into the
 * chip's count. */
static void update_adc(sim_t *s)
{
	double v_batt = is_dc(s) ? drive_now(s)->v_term_v : s->o.wip.drive.batt_v;
	double pin_mv = s->o.batt_divider > 0.0 ? v_batt / s->o.batt_divider * 1000.0 : 0.0;
	if (pin_mv < 0.0)
		pin_mv = 0.0;
	double counts = floor(pin_mv * 1024.0 / AVCC_MV);
	if (counts > 1023.0)
		counts = 1023.0;
	uint32_t mv = (uint32_t)ceil(counts * AVCC_MV / 1023.0);
	if (mv != s->adc1_mv) {
		s->adc1_mv = mv;
		avr_raise_irq(s->adc1, mv);
	}
}

static void sample_sensors(sim_t *s)
{
	double duty = 0.5 * (fabs(s->motors.duty_left) + fabs(s->motors.duty_right));
	double xdd, pdd;
	accel_now(s, &xdd, &pdd);
	plant_state_t st = sensed_state(s);
	imu_sample(&s->imu, body_params(s), &st, xdd, pdd,
			duty, 1.0 / s->o.plant_hz, s->mpu.regs[MPU_REG_CONFIG],
			s->mpu.regs[MPU_REG_GYRO_CONFIG], s->mpu.regs[MPU_REG_ACCEL_CONFIG]);
	mpu6050_set_sample(&s->mpu, s->imu.raw);
}

static void emit_truth(sim_t *s)
{
	char line[640];
	plant_state_t sensed = sensed_state(s);
	const plant_state_t *st = &sensed;
	double xdd, pdd;
	accel_now(s, &xdd, &pdd);
	const drive_out_t *d = drive_now(s);
	int dc = is_dc(s);
	snprintf(line, sizeof(line),
		"{\"type\":\"truth\",\"t\":%.6f,\"phi\":%.7g,\"phi_dot\":%.7g,\"x\":%.7g,"
		"\"x_dot\":%.7g,\"x_ddot\":%.7g,\"u\":%.5g,\"acc_deg\":%.6g,\"held\":%d,\"fallen\":%d,"
		"\"duty_left\":%.5g,\"duty_right\":%.5g,\"i_left\":%.5g,\"i_right\":%.5g,"
		"\"v_batt\":%.5g,\"u_delivered\":%.5g,\"lifted\":%d,\"guided\":%d}",
		sim_time_s(s), st->phi_rad, st->phi_dot_rps, st->x_m, st->x_dot_mps, xdd, s->force_n,
		imu_true_acc_angle_deg(&s->imu, body_params(s), st, xdd, pdd),
		s->held, fallen_now(s), s->motors.duty_left, s->motors.duty_right,
		dc ? d->i_a[0] : 0.0, dc ? d->i_a[1] : 0.0,
		dc ? d->v_term_v : s->o.wip.drive.batt_v, s->delivered_n, dc ? s->wip.lifted : 0,
		s->guided);
	control_stream(&s->ctl, line);
}

static void event(sim_t *s, const char *what)
{
	char line[160];
	snprintf(line, sizeof(line), "{\"type\":\"event\",\"event\":\"%s\",\"t\":%.6f}", what,
		sim_time_s(s));
	control_stream(&s->ctl, line);
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
		if (s->ctl.c[i].fd >= 0 && !s->ctl.c[i].truth)
			control_send(&s->ctl, i, line);
	fprintf(stderr, "robot-sim: %s at t=%.3f s\n", what, sim_time_s(s));
}

static void hold_at(sim_t *s, double tilt_deg)
{
	unguide(s);
	put_down(s);
	plant_state_t st = {tilt_deg * DEG, 0.0, state_now(s)->x_m, 0.0};
	set_state(s, &st);
	s->hold_x_m = st.x_m;
	s->held = 1;
}

/* Start turning the held or lifted body from where it is to p1_rad in
 * dur_s (simulated). */
static void turn_to(sim_t *s, double p1_rad, double dur_s)
{
	s->turn.on = 1;
	s->turn.t0 = sim_time_s(s);
	s->turn.t1 = s->turn.t0 + dur_s;
	s->turn.p0 = state_now(s)->phi_rad;
	s->turn.p1 = p1_rad;
	s->turn.rate = s->turn.acc = 0.0;
}

/* The turn's pitch now (and its rate and acceleration); ends it at t1. */
static double turn_phi(sim_t *s)
{
	double T = s->turn.t1 - s->turn.t0, d = s->turn.p1 - s->turn.p0;
	double tau = (sim_time_s(s) - s->turn.t0) / T;
	if (tau >= 1.0) {
		s->turn.on = 0;
		s->turn.rate = s->turn.acc = 0.0;
		return s->turn.p1;
	}
	s->turn.rate = d * M_PI / (2.0 * T) * sin(M_PI * tau);
	s->turn.acc = d * M_PI * M_PI / (2.0 * T * T) * cos(M_PI * tau);
	return s->turn.p0 + d * (1.0 - cos(M_PI * tau)) / 2.0;
}

/* Place the lifted body at phi_rad: its wheels go with it (the gearboxes'
 * friction holds them to the body in the air), so their angle relative to
 * the body, what the encoders count, does not change (wheel_rad_of). */
static void lifted_pitch(sim_t *s, double phi_rad)
{
	plant_state_t st = {phi_rad, 0.0, s->wip.s.x_m, 0.0};
	wip_set_state(&s->wip, &st);
}

static void handle(void *ctx, int id, char *line);
static avr_cycle_count_t plant_tick(avr_t *avr, avr_cycle_count_t when, void *param);

static sim_t g_sim; /* large (rings): static, not on the stack */
static void (*g_core_reset)(avr_t *avr);

/* A watchdog reset (the firmware's REBOOT) runs avr_reset(), which empties
 * simavr's cycle-timer pool: re-arm the plant step (and let the encoder
 * edges restart), or the plant, pacing and pty would stop. Simulated time
 * (avr->cycle) runs on, as a real clock would; the firmware restarts. */
static void on_avr_reset(avr_t *avr)
{
	if (g_core_reset)
		g_core_reset(avr);
	sim_t *s = &g_sim;
	for (int w = 0; w < 2; w++)
		s->motors.enc[w].target = s->motors.enc[w].emitted;
	avr_cycle_timer_register(avr, s->step_cycles, plant_tick, s);
	s->adc1_mv = UINT32_MAX; /* feed ADC1 again at the next step */
	s->resets++;
}

static void poll_control(void *ctx)
{
	sim_t *s = (sim_t *)ctx;
	control_poll(&s->ctl, handle, s);
}

static void service(sim_t *s)
{
	/* A station killed with -9 cannot stop us, and nobody would read the
	 * pty again: without this check an orphan runs at a third of a core
	 * until the machine reboots. */
	if (getppid() != s->parent)
		g_stop = 1;
	pty_bridge_service(&s->pty, &g_stop);
	control_poll(&s->ctl, handle, s);
	pace(s);
}

static avr_cycle_count_t plant_tick(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	sim_t *s = (sim_t *)param;
	double dt = 1.0 / s->o.plant_hz;
	int driven;
	if (is_dc(s)) {
		motors_inputs(&s->motors, &s->wip.in);
		driven = s->wip.in.mode[0] != DRIVE_COAST || s->wip.in.mode[1] != DRIVE_COAST;
	} else {
		s->force_n = motors_force_n(&s->motors,
				s->plant.s.x_dot_mps + s->o.wheel_radius_m * s->plant.s.phi_dot_rps);
		driven = s->force_n != 0.0;
	}
	if (s->held && driven) {
		s->held = 0; /* the firmware drives the motors: it armed */
		event(s, "released");
	}
	int lifted = lifted_now(s);
	if (!s->held && !lifted)
		s->turn.on = 0; /* let go mid-turn: the body swings on by itself */
	int was_fallen = fallen_now(s);
	if (s->held) {
		double phi = s->turn.on ? turn_phi(s) : state_now(s)->phi_rad;
		plant_state_t st = {phi, s->turn.rate, s->hold_x_m, 0.0};
		set_state(s, &st);
	} else if (lifted) {
		stand_step(&s->stand, &s->wip.p, &s->wip.in, dt);
		if (s->turn.on)
			lifted_pitch(s, turn_phi(s));
	} else if (is_dc(s)) {
		wip_step(&s->wip, dt);
	} else {
		plant_step(&s->plant, s->force_n, dt);
	}
	if (is_dc(s)) {
		const drive_params_t *dp = &s->wip.p.drive;
		const drive_out_t *d = drive_now(s);
		double i_sum = d->i_a[0] + d->i_a[1];
		double tau = lifted ? s->stand.tau_nm[0] + s->stand.tau_nm[1] : s->wip.tau_nm;
		s->force_n = dp->gear_eff * dp->gear_ratio * dp->k_t_nm_per_a * i_sum / s->wip.p.r_m;
		s->delivered_n = s->held ? 0.0 : tau / s->wip.p.r_m;
	} else {
		s->delivered_n = s->force_n;
	}
	if (fallen_now(s) && !was_fallen)
		event(s, "fallen");
	update_encoders(s);
	update_adc(s);
	sample_sensors(s);
	s->steps++;
	if (s->truth_every && s->steps % (uint64_t)s->truth_every == 0)
		emit_truth(s);
	if (s->steps % (uint64_t)s->io_every == 0)
		service(s);
	if (s->o.duration_s > 0 && sim_time_s(s) >= s->o.duration_s)
		g_stop = 1;
	if (s->o.selftest && (s->twi.bursts > 0 || sim_time_s(s) > 2.0))
		g_stop = 1;
	return when + s->step_cycles;
}

static int format_status(sim_t *s, char *out, int cap)
{
	double wall = (double)(now_ns() - s->start_ns) * 1e-9;
	double simt = (double)(s->avr->cycle - s->start_cycle) / (double)s->avr->frequency;
	return snprintf(out, (size_t)cap,
		"\"t\":%.6f,\"cycles\":%llu,\"held\":%d,\"fallen\":%d,\"imu_connected\":%d,"
		"\"pty_attached\":%d,\"bytes_out\":%llu,\"bytes_written\":%llu,\"bytes_dropped\":%llu,"
		"\"bytes_in\":%llu,\"overflows\":%llu,\"stalls\":%llu,\"stall_s\":%.3f,"
		"\"wall_s\":%.3f,\"realtime_factor\":%.4f,\"sim_mhz\":%.3f,\"cpu_share\":%.4f,"
		"\"max_lag_s\":%.4f,\"mpu_reads\":%u,\"avr_resets\":%u,\"enc_left\":%lld,\"enc_right\":%lld,"
		"\"enc_left_on\":%d,\"enc_right_on\":%d,\"guided\":%d",
		sim_time_s(s), (unsigned long long)s->avr->cycle, s->held, fallen_now(s),
		s->mpu.connected, s->pty.attached, (unsigned long long)s->pty.bytes_out,
		(unsigned long long)s->pty.bytes_written, (unsigned long long)s->pty.bytes_dropped,
		(unsigned long long)s->pty.bytes_in, (unsigned long long)s->pty.overflows,
		(unsigned long long)s->pty.stalls, (double)s->pty.stall_ns * 1e-9, wall,
		wall > 0 ? simt / wall : 0.0, wall > 0 ? simt * (double)s->avr->frequency / wall * 1e-6 : 0.0,
		wall > 0 ? cpu_s() / wall : 0.0, s->max_lag_s, s->mpu.reads, s->resets,
		(long long)s->motors.enc[0].emitted, (long long)s->motors.enc[1].emitted,
		s->motors.enc[0].enabled, s->motors.enc[1].enabled, s->guided);
}

static void set_truth_rate(sim_t *s, double hz)
{
	if (hz <= 0) {
		s->truth_every = 0;
		return;
	}
	int every = (int)lrint(s->o.plant_hz / hz);
	s->truth_every = every < 1 ? 1 : every;
}

static void reply(sim_t *s, int id, const char *cmd, const char *extra)
{
	char line[1024];
	snprintf(line, sizeof(line), "{\"type\":\"ok\",\"cmd\":\"%s\",\"t\":%.6f%s%s}", cmd,
		sim_time_s(s), extra[0] ? "," : "", extra);
	control_send(&s->ctl, id, line);
}

static void reply_error(sim_t *s, int id, const char *msg)
{
	char line[300];
	snprintf(line, sizeof(line), "{\"type\":\"error\",\"msg\":\"%s\"}", msg);
	control_send(&s->ctl, id, line);
}

static void handle(void *ctx, int id, char *line)
{
	sim_t *s = (sim_t *)ctx;
	char cmd[32] = "";
	double a = 0, b = 0;
	int n = sscanf(line, "%31s %lf %lf", cmd, &a, &b);
	char extra[900] = "";
	if (n < 1)
		return;
	if (!strcmp(cmd, "push") && n >= 2) {
		/* An instant change of phi_dot (a tap on the body). */
		if (s->held) {
			reply_error(s, id, "push while held: release first");
			return;
		}
		if (is_dc(s) && s->wip.lifted) {
			reply_error(s, id, "push while lifted: release first");
			return;
		}
		if (s->guided) {
			reply_error(s, id, "push while guided: release first");
			return;
		}
		plant_state_t st = *state_now(s);
		st.phi_dot_rps += a;
		set_state(s, &st);
		snprintf(extra, sizeof(extra), "\"phi_dot\":%.7g", st.phi_dot_rps);
		reply(s, id, "push", extra);
	} else if (!strcmp(cmd, "reset")) {
		/* Picked up and put back at the set tilt; the encoders keep counting
		 * from where they were (no edges for the jump). */
		plant_state_t st = {s->o.tilt_deg * DEG, 0.0, 0.0, 0.0};
		unguide(s);
		put_down(s);
		s->turn.on = 0;
		set_state(s, &st);
		motors_encoders_jump(&s->motors, wheel_rad_of(s, 0));
		s->hold_x_m = 0.0;
		s->held = s->o.hold;
		reply(s, id, "reset", "");
	} else if (!strcmp(cmd, "tilt") && n >= 2) {
		s->turn.on = 0;
		unguide(s);
		s->o.tilt_deg = a;
		const plant_state_t *now = state_now(s);
		int still = s->held || (is_dc(s) && s->wip.lifted);
		plant_state_t st = {a * DEG, 0.0, now->x_m, still ? 0.0 : now->x_dot_mps};
		set_state(s, &st);
		reply(s, id, "tilt", "");
	} else if (!strcmp(cmd, "hold") && n >= 3) {
		/* Held where it is, then turned by hand to DEG over S seconds. */
		if (!(b > 0.0) || b > 60.0) {
			reply_error(s, id, "hold DEG S: S must be in (0, 60] seconds");
			return;
		}
		hold_at(s, state_now(s)->phi_rad / DEG);
		turn_to(s, a * DEG, b);
		reply(s, id, "hold", "");
	} else if (!strcmp(cmd, "hold")) {
		s->turn.on = 0;
		hold_at(s, n >= 2 ? a : s->o.tilt_deg);
		reply(s, id, "hold", "");
	} else if (!strcmp(cmd, "release")) {
		s->held = 0;
		s->turn.on = 0;
		unguide(s);
		put_down(s); /* the wheels stop at once */
		reply(s, id, "release", "");
	} else if (!strcmp(cmd, "lift")) {
		/* Held in the air at DEG (default: where it is), the wheels free. */
		if (!is_dc(s)) {
			reply_error(s, id, "lift needs --motor-model dc (the ideal force source has no wheels)");
			return;
		}
		if (n >= 3 && (!(b > 0.0) || b > 60.0)) {
			reply_error(s, id, "lift DEG S: S must be in (0, 60] seconds");
			return;
		}
		s->held = 0;
		s->turn.on = 0;
		unguide(s);
		lift_up(s);
		if (n >= 3)
			turn_to(s, a * DEG, b); /* lifted where it is, then turned by hand */
		else if (n >= 2)
			lifted_pitch(s, a * DEG);
		reply(s, id, "lift", "");
	} else if (!strcmp(cmd, "guide")) {
		/* A hand holds the body at DEG (default: where it is), the wheels on
		 * the floor: a driven wheel rolls the robot along (the accelerometer
		 * feels it, the encoders count it); the motors do not release it. */
		if (!is_dc(s)) {
			reply_error(s, id, "guide needs --motor-model dc (the ideal force source has no wheels)");
			return;
		}
		s->held = 0;
		s->turn.on = 0;
		guide_at(s, n >= 2 ? a * DEG : s->wip.s.phi_rad);
		reply(s, id, "guide", "");
	} else if (!strcmp(cmd, "truth")) {
		s->ctl.c[id].truth = n >= 2 && a > 0;
		if (n >= 2)
			set_truth_rate(s, a);
		reply(s, id, "truth", "");
	} else if (!strcmp(cmd, "noise") && n >= 3) {
		s->imu.p.accel_density_ug = a;
		s->imu.p.gyro_density_mdps = b;
		reply(s, id, "noise", "");
	} else if (!strcmp(cmd, "bias") && n >= 2) {
		s->imu.bias_dps[1] = a;
		reply(s, id, "bias", "");
	} else if (!strcmp(cmd, "vib") && n >= 2) {
		s->imu.p.vib_g = a;
		reply(s, id, "vib", "");
	} else if (!strcmp(cmd, "imu") && n >= 1) {
		int on = !strstr(line, "off");
		mpu6050_set_connected(&s->mpu, on);
		reply(s, id, "imu", on ? "\"connected\":1" : "\"connected\":0");
	} else if (!strcmp(cmd, "encoders")) {
		/* "encoders off|on [left|right]": kill or revive the wheel encoders (both by default). */
		char state[8] = "", which[8] = "";
		int k = sscanf(line, "%*s %7s %7s", state, which);
		int on = !strcmp(state, "on");
		int wl = k < 2 || !strcmp(which, "left") || !strcmp(which, "both");
		int wr = k < 2 || !strcmp(which, "right") || !strcmp(which, "both");
		if (k < 1 || (!on && strcmp(state, "off")) || (!wl && !wr)) {
			reply_error(s, id, "usage: encoders off|on [left|right|both]");
			return;
		}
		for (int w = 0; w < 2; w++)
			if (w == 0 ? wl : wr)
				motors_encoder_enable(&s->motors, w, on, wheel_rad_of(s, w));
		snprintf(extra, sizeof(extra), "\"left\":%d,\"right\":%d", s->motors.enc[0].enabled,
			s->motors.enc[1].enabled);
		reply(s, id, "encoders", extra);
	} else if (!strcmp(cmd, "twi")) {
		int k = twi_monitor_format(&s->twi, &s->twi.last_burst, extra, sizeof(extra) - 40);
		snprintf(extra + k, sizeof(extra) - (size_t)k, ",\"expected\":%d",
			twi_monitor_is_expected_burst(&s->twi.last_burst));
		reply(s, id, "twi", extra);
	} else if (!strcmp(cmd, "status")) {
		format_status(s, extra, sizeof(extra));
		reply(s, id, "status", extra);
	} else if (!strcmp(cmd, "quit")) {
		g_stop = 1;
		reply(s, id, "quit", "");
	} else {
		reply_error(s, id, "unknown request");
	}
}

static void usage(FILE *f)
{
	fputs("usage: robot-sim [options] FIRMWARE.elf\n"
	      "  --pty-link PATH     symlink to the pty slave (the serial port to open)\n"
	      "  --control PATH      scenario socket (Unix stream, text in, JSON lines out)\n"
	      "  --seed N            noise seed (default 1)\n"
	      "  --tilt DEG          initial tilt, + = leaning backward (default 5)\n"
	      "  --no-hold           release at once (default: hold until the motors drive)\n"
	      "  --speed F           simulated/wall time (default 1; 0 = free running)\n"
	      "  --fast              same as --speed 0\n"
	      "  --duration S        stop after S simulated seconds\n"
	      "  --plant-hz HZ       RK4 step rate (default 1000, >= 1000)\n"
	      "  --truth-hz HZ       initial truth stream rate (default 0; see 'truth')\n"
	      "  --accel-density UG  accelerometer noise, ug/sqrt(Hz) (default 400)\n"
	      "  --gyro-density MDPS gyro noise, mdeg/s/sqrt(Hz) (default 5)\n"
	      "  --gyro-bias DPS     initial bias on chip Y (default 1.5)\n"
	      "  --bias-rw DPS       bias random walk, deg/s/sqrt(s) (default 0.005)\n"
	      "  --vib G             accel vibration std at full duty (default 0)\n"
	      "  --l-imu M           chip height above the axle (default 0.08)\n"
	      "  --accel-gravity-only  idealised accelerometer: gravity only, no cart or body\n"
	      "                      acceleration (what the Kalman design assumes; for comparison)\n"
	      " the robot (defaults: groundstation/robots/paper.toml):\n"
	      "  --mass-body KG      body (pendulum) mass m (default 0.285)\n"
	      "  --mass-base KG      base (wheels, motors, axle) mass M (default 0.285)\n"
	      "  --com-height M      axle to the body's centre of mass l (default 0.0565)\n"
	      "  --body-inertia KGM2 body inertia about its centre of mass I (default 0.003639165)\n"
	      "  --friction B        rolling friction b, N s/m (default 0.1)\n"
	      "  --wheel-radius M    (default 0.0325)\n"
	      "  --enc-cpr N         encoder counts per wheel revolution (default 1496)\n"
	      "  --motor-model M     dc (default): the wheeled robot on DC gear motors, an L298 and\n"
	      "                      a battery; ideal_force: the paper's cart pushed by\n"
	      "                      F = signed duty * --u-max, no wheels, no reaction on the body\n"
	      "  --u-max N           ideal_force: the force at full duty (default 10)\n"
	      "  --motor-vnl MPS     ideal_force: a back-EMF, F = u_max (duty - v_rim / MPS); default 0\n"
	      "  --wheel-inertia KGM2  dc: both wheels about the axle J_w (default 3.2e-5)\n"
	      "  --rotor-inertia KGM2  dc: one motor's rotor J_r (default 5e-7)\n"
	      "  --gear-ratio G      dc: motor turns per wheel turn (default 34)\n"
	      "  --gear-eff ETA      dc: gearbox efficiency (default 0.75)\n"
	      "  --motor-r OHM       dc: armature resistance (default 4.0)\n"
	      "  --motor-kt NM_PER_A dc: torque constant = back-EMF constant (default 0.0107)\n"
	      "  --motor-coulomb NM  dc: Coulomb friction at the shaft, sticks (default 0.0018)\n"
	      "  --motor-viscous NMS dc: viscous friction at the shaft, N m s/rad (default 3.1e-7)\n"
	      "  --drop-v V          dc: L298 drop up to 1 A (default 1.8)\n"
	      "  --drop-v-per-a V_PER_A  dc: the drop's growth above 1 A (default 1.4)\n"
	      "  --batt-v V          battery open-circuit voltage (default 11.1)\n"
	      "  --batt-r OHM        dc: battery internal resistance (default 0.15)\n"
	      "  --batt-divider R    V_batt / V_pin on ADC1 (PC1; AVcc 5 V); 0 = not wired (default 4)\n"
	      " miswiring (a robot built wrong; the firmware is not told):\n"
	      "  --motor-left-reversed, --motor-right-reversed\n"
	      "                      that motor's leads are swapped: its wheel turns backward\n"
	      "                      when the pins say forward\n"
	      "  --encoder-left-reversed, --encoder-right-reversed\n"
	      "                      that encoder's A and B are swapped: it counts down rolling forward\n"
	      "  --imu-mount NAME    how the chip is mounted, a name of protocol/imu_mount.py's table\n"
	      "                      (e.g. x_backward: turned 180 deg about its z; upside_down);\n"
	      "                      default standard (chip X forward, Y left, Z up)\n"
	      "  --selftest          run until the first 14-byte TWI burst, check it, exit\n",
	      f);
}

/* One numeric option: the whole argument must be a finite number. */
static int number(const char *name, const char *arg, double *v)
{
	char *end = NULL;
	errno = 0;
	*v = strtod(arg, &end);
	if (end == arg || *end != 0 || errno || !isfinite(*v)) {
		fprintf(stderr, "robot-sim: --%s: not a number: '%s'\n", name, arg);
		return -1;
	}
	return 0;
}

/* A range check of an option's value: lo < v (lo_open) or lo <= v, and v <= hi. */
static int in_range(const char *name, double v, double lo, int lo_open, double hi)
{
	if (v < lo || (lo_open && v == lo) || v > hi) {
		if (hi < INFINITY)
			fprintf(stderr, "robot-sim: --%s must be in %c%g, %g], not %g\n", name,
				lo_open ? '(' : '[', lo, hi, v);
		else
			fprintf(stderr, "robot-sim: --%s must be %s %g, not %g\n", name,
				lo_open ? ">" : ">=", lo, v);
		return -1;
	}
	return 0;
}

static int parse(int argc, char **argv, options_t *o)
{
	*o = (options_t){
		.seed = 1, .tilt_deg = 5.0, .hold = 1, .speed = 1.0, .plant_hz = 1000.0,
		.u_max_n = 10.0, .enc_cpr = 1496.0, .wheel_radius_m = 0.0325,
		.motor_model = MODEL_DC, .batt_divider = 4.0,
		.plant = plant_default_params(), .wip = wip_default_params(), .imu = imu_default_params(),
	};
	enum { O_PTY = 256, O_CTL, O_SEED, O_TILT, O_NOHOLD, O_SPEED, O_FAST, O_DUR, O_PHZ,
		O_THZ, O_AD, O_GD, O_GB, O_RW, O_VIB, O_LIMU, O_B, O_UMAX, O_CPR, O_WR, O_SELF,
		O_VNL, O_GRAV, O_MODEL, O_MB, O_MM, O_COM, O_BI, O_JW, O_JR, O_G, O_ETA, O_RA, O_KT,
		O_COUL, O_VISC, O_DROP, O_DROPA, O_BV, O_BR, O_DIV, O_MLR, O_MRR, O_ELR, O_ERR,
		O_MOUNT, O_HELP };
	static const struct option opts[] = {
		{"pty-link", 1, 0, O_PTY}, {"control", 1, 0, O_CTL}, {"seed", 1, 0, O_SEED},
		{"tilt", 1, 0, O_TILT}, {"no-hold", 0, 0, O_NOHOLD}, {"speed", 1, 0, O_SPEED},
		{"fast", 0, 0, O_FAST}, {"duration", 1, 0, O_DUR}, {"plant-hz", 1, 0, O_PHZ},
		{"truth-hz", 1, 0, O_THZ}, {"accel-density", 1, 0, O_AD},
		{"gyro-density", 1, 0, O_GD}, {"gyro-bias", 1, 0, O_GB}, {"bias-rw", 1, 0, O_RW},
		{"vib", 1, 0, O_VIB}, {"l-imu", 1, 0, O_LIMU}, {"friction", 1, 0, O_B},
		{"u-max", 1, 0, O_UMAX}, {"enc-cpr", 1, 0, O_CPR}, {"wheel-radius", 1, 0, O_WR},
		{"motor-vnl", 1, 0, O_VNL}, {"accel-gravity-only", 0, 0, O_GRAV},
		{"motor-model", 1, 0, O_MODEL}, {"mass-body", 1, 0, O_MB}, {"mass-base", 1, 0, O_MM},
		{"com-height", 1, 0, O_COM}, {"body-inertia", 1, 0, O_BI},
		{"wheel-inertia", 1, 0, O_JW}, {"rotor-inertia", 1, 0, O_JR},
		{"gear-ratio", 1, 0, O_G}, {"gear-eff", 1, 0, O_ETA}, {"motor-r", 1, 0, O_RA},
		{"motor-kt", 1, 0, O_KT}, {"motor-coulomb", 1, 0, O_COUL},
		{"motor-viscous", 1, 0, O_VISC}, {"drop-v", 1, 0, O_DROP},
		{"drop-v-per-a", 1, 0, O_DROPA}, {"batt-v", 1, 0, O_BV}, {"batt-r", 1, 0, O_BR},
		{"batt-divider", 1, 0, O_DIV},
		{"motor-left-reversed", 0, 0, O_MLR}, {"motor-right-reversed", 0, 0, O_MRR},
		{"encoder-left-reversed", 0, 0, O_ELR}, {"encoder-right-reversed", 0, 0, O_ERR},
		{"imu-mount", 1, 0, O_MOUNT},
		{"selftest", 0, 0, O_SELF}, {"help", 0, 0, O_HELP}, {0, 0, 0, 0},
	};
	drive_params_t *dp = &o->wip.drive;
	int c, idx = -1;
	while ((c = getopt_long(argc, argv, "", opts, &idx)) != -1) {
		double v = 0.0;
		if (optarg && c != O_PTY && c != O_CTL && c != O_SEED && c != O_MODEL && c != O_MOUNT) {
			const char *name = "?";
			for (int i = 0; opts[i].name; i++)
				if (opts[i].val == c)
					name = opts[i].name;
			if (number(name, optarg, &v))
				return -1;
		}
		switch (c) {
		case O_PTY: o->pty_link = optarg; break;
		case O_CTL: o->control_path = optarg; break;
		case O_SEED: o->seed = strtoull(optarg, NULL, 0); break;
		case O_TILT: o->tilt_deg = v; break;
		case O_NOHOLD: o->hold = 0; break;
		case O_SPEED: o->speed = v; break;
		case O_FAST: o->speed = 0; break;
		case O_DUR: o->duration_s = v; break;
		case O_PHZ: o->plant_hz = v; break;
		case O_THZ: o->truth_hz = v; break;
		case O_AD: o->imu.accel_density_ug = v; break;
		case O_GD: o->imu.gyro_density_mdps = v; break;
		case O_GB: o->imu.gyro_bias_dps[1] = v; break;
		case O_RW: o->imu.gyro_bias_rw_dps = v; break;
		case O_VIB: o->imu.vib_g = v; break;
		case O_LIMU: o->imu.l_imu_m = v; break;
		case O_B: o->plant.b_nspm = v; break;
		case O_UMAX: o->u_max_n = v; break;
		case O_CPR: o->enc_cpr = v; break;
		case O_WR: o->wheel_radius_m = v; break;
		case O_VNL: o->motor_vnl_mps = v; break;
		case O_GRAV: o->imu.gravity_only = 1; break;
		case O_MODEL:
			if (!strcmp(optarg, "dc")) {
				o->motor_model = MODEL_DC;
			} else if (!strcmp(optarg, "ideal_force")) {
				o->motor_model = MODEL_IDEAL_FORCE;
			} else {
				fprintf(stderr, "robot-sim: --motor-model must be dc or ideal_force, not '%s'\n",
					optarg);
				return -1;
			}
			break;
		case O_MB: o->plant.m_kg = v; break;
		case O_MM: o->plant.M_kg = v; break;
		case O_COM: o->plant.l_m = v; break;
		case O_BI: o->plant.I_kgm2 = v; break;
		case O_JW: o->wip.j_w_kgm2 = v; break;
		case O_JR: o->wip.j_r_kgm2 = v; break;
		case O_G: dp->gear_ratio = v; break;
		case O_ETA: dp->gear_eff = v; break;
		case O_RA: dp->r_a_ohm = v; break;
		case O_KT: dp->k_t_nm_per_a = v; break;
		case O_COUL: dp->coulomb_nm = v; break;
		case O_VISC: dp->viscous_nms = v; break;
		case O_DROP: dp->drop_v = v; break;
		case O_DROPA: dp->drop_v_per_a = v; break;
		case O_BV: dp->batt_v = v; break;
		case O_BR: dp->batt_r_ohm = v; break;
		case O_DIV: o->batt_divider = v; break;
		case O_MLR: o->motor_reversed[0] = 1; break;
		case O_MRR: o->motor_reversed[1] = 1; break;
		case O_ELR: o->encoder_reversed[0] = 1; break;
		case O_ERR: o->encoder_reversed[1] = 1; break;
		case O_MOUNT:
			o->imu_mount = imu_mount_named(optarg, o->imu.axes);
			if (o->imu_mount < 0) {
				fprintf(stderr, "robot-sim: --imu-mount '%s' is not a mounting of "
						"protocol/imu_mount.py (e.g. standard, x_backward, upside_down)\n",
					optarg);
				return -1;
			}
			break;
		case O_SELF: o->selftest = 1; o->speed = 0; break;
		case O_HELP: usage(stdout); exit(0);
		default: usage(stderr); return -1;
		}
	}
	if (optind != argc - 1) {
		usage(stderr);
		return -1;
	}
	o->elf = argv[optind];
	if (o->plant_hz < 1000.0 || o->plant_hz > 100000.0) {
		fprintf(stderr, "robot-sim: --plant-hz must be in [1000, 100000]\n");
		return -1;
	}
	if (o->u_max_n <= 0 || o->enc_cpr <= 0 || o->wheel_radius_m <= 0 || o->speed < 0) {
		fprintf(stderr, "robot-sim: --u-max, --enc-cpr, --wheel-radius must be > 0, --speed >= 0\n");
		return -1;
	}
	/* Physical bounds: a bad robot is one line, never a silent NaN plant. */
	if (in_range("mass-body", o->plant.m_kg, 0, 1, INFINITY)
		|| in_range("mass-base", o->plant.M_kg, 0, 1, INFINITY)
		|| in_range("com-height", o->plant.l_m, 0, 1, INFINITY)
		|| in_range("body-inertia", o->plant.I_kgm2, 0, 0, INFINITY)
		|| in_range("friction", o->plant.b_nspm, 0, 0, INFINITY)
		|| in_range("wheel-inertia", o->wip.j_w_kgm2, 0, 0, INFINITY)
		|| in_range("rotor-inertia", o->wip.j_r_kgm2, 0, 0, INFINITY)
		|| in_range("gear-ratio", dp->gear_ratio, 1, 0, INFINITY)
		|| in_range("gear-eff", dp->gear_eff, 0, 1, 1)
		|| in_range("motor-r", dp->r_a_ohm, 0, 1, INFINITY)
		|| in_range("motor-kt", dp->k_t_nm_per_a, 0, 1, INFINITY)
		|| in_range("motor-coulomb", dp->coulomb_nm, 0, 0, INFINITY)
		|| in_range("motor-viscous", dp->viscous_nms, 0, 0, INFINITY)
		|| in_range("drop-v", dp->drop_v, 0, 0, INFINITY)
		|| in_range("drop-v-per-a", dp->drop_v_per_a, 0, 0, INFINITY)
		|| in_range("batt-v", dp->batt_v, 0, 1, INFINITY)
		|| in_range("batt-r", dp->batt_r_ohm, 0, 0, INFINITY)
		|| in_range("batt-divider", o->batt_divider, 0, 0, INFINITY))
		return -1;
	if (o->motor_model == MODEL_DC && o->motor_vnl_mps != 0.0) {
		fprintf(stderr, "robot-sim: --motor-vnl is the ideal force source's back-EMF; "
				"--motor-model dc models the motors\n");
		return -1;
	}
	o->wip.body = o->plant;
	o->wip.r_m = o->wheel_radius_m;
	return 0;
}

int main(int argc, char **argv)
{
	sim_t *s = &g_sim;
	s->parent = getppid();
	if (parse(argc, argv, &s->o))
		return 2;
	avr_global_logger_set(logger);
	elf_firmware_t fw;
	memset(&fw, 0, sizeof(fw));
	if (access(s->o.elf, R_OK) != 0 || elf_read_firmware(s->o.elf, &fw) != 0) {
		fprintf(stderr, "robot-sim: cannot read firmware ELF %s\n", s->o.elf);
		return 1;
	}
	if (!fw.mmcu[0])
		strcpy(fw.mmcu, "atmega328p");
	if (!fw.frequency)
		fw.frequency = 16000000;
	s->avr = avr_make_mcu_by_name(fw.mmcu);
	if (!s->avr) {
		fprintf(stderr, "robot-sim: unknown MCU %s\n", fw.mmcu);
		return 1;
	}
	avr_init(s->avr);
	s->avr->log = LOG_WARNING;
	avr_load_firmware(s->avr, &fw);
	s->avr->sleep = no_sleep;

	plant_state_t st0 = {s->o.tilt_deg * DEG, 0.0, 0.0, 0.0};
	plant_init(&s->plant, &s->o.plant, &st0);
	wip_init(&s->wip, &s->o.wip, &st0);
	s->held = s->o.hold;
	imu_init(&s->imu, &s->o.imu, s->o.seed);
	mpu6050_init(s->avr, &s->mpu, MPU6050_ADDR);
	mpu6050_attach(s->avr, &s->mpu, AVR_IOCTL_TWI_GETIRQ(0));
	twi_monitor_init(s->avr, &s->twi, AVR_IOCTL_TWI_GETIRQ(0));
	motors_init(s->avr, &s->motors, s->o.u_max_n, s->o.enc_cpr);
	s->motors.vnl_mps = s->o.motor_vnl_mps;
	for (int w = 0; w < 2; w++) {
		s->motors.motor_sign[w] = s->o.motor_reversed[w] ? -1 : 1;
		motors_encoder_reverse(&s->motors, w, s->o.encoder_reversed[w]);
	}
	motors_encoders_jump(&s->motors, wheel_rad_of(s, 0));
	/* The ADC's references: AVcc (and Vcc) at 5 V; AREF is not wired. */
	s->avr->avcc = s->avr->vcc = AVCC_MV;
	s->adc1 = avr_io_getirq(s->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC1);
	s->adc1_mv = UINT32_MAX;
	update_adc(s);
	if (pty_bridge_init(s->avr, &s->pty, '0') != 0) {
		fprintf(stderr, "robot-sim: cannot open a pty: %s\n", strerror(errno));
		return 1;
	}
	if (s->o.pty_link) {
		unlink(s->o.pty_link);
		if (symlink(s->pty.slave_path, s->o.pty_link) != 0) {
			fprintf(stderr, "robot-sim: cannot link %s: %s\n", s->o.pty_link, strerror(errno));
			return 1;
		}
	}
	s->ctl.listen_fd = -1;
	s->pty.idle = poll_control;
	s->pty.idle_ctx = s;
	if (s->o.control_path && control_open(&s->ctl, s->o.control_path) != 0) {
		fprintf(stderr, "robot-sim: cannot listen on %s: %s\n", s->o.control_path,
			strerror(errno));
		return 1;
	}
	s->step_cycles = (avr_cycle_count_t)llround((double)s->avr->frequency / s->o.plant_hz);
	s->io_every = (int)lrint(s->o.plant_hz / 1000.0);
	set_truth_rate(s, s->o.truth_hz);
	sample_sensors(s);
	avr_cycle_timer_register(s->avr, s->step_cycles, plant_tick, s);
	g_core_reset = s->avr->reset;
	s->avr->reset = on_avr_reset;

	struct sigaction sa = {.sa_handler = on_signal};
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGHUP, &sa, NULL);
	signal(SIGPIPE, SIG_IGN);

	double dt = 1.0 / s->o.plant_hz;
	printf("{\"type\":\"ready\",\"pty\":\"%s\",\"link\":\"%s\",\"control\":\"%s\",\"mcu\":\"%s\","
	       "\"f_cpu\":%u,\"plant_hz\":%.0f,\"seed\":%llu,\"tilt_deg\":%.3f,"
	       "\"sigma_accel_lsb\":%.4f,\"sigma_gyro_lsb\":%.4f,\"dlpf_cfg_assumed\":3,"
	       "\"motor_model\":\"%s\",\"imu_mount\":%d,\"motor_reversed\":[%d,%d],"
	       "\"encoder_reversed\":[%d,%d]}\n",
	       s->pty.slave_path, s->o.pty_link ? s->o.pty_link : "",
	       s->o.control_path ? s->o.control_path : "", fw.mmcu, fw.frequency, s->o.plant_hz,
	       (unsigned long long)s->o.seed, s->o.tilt_deg,
	       imu_expected_sigma_lsb(&s->imu, 0, 3, dt), imu_expected_sigma_lsb(&s->imu, 1, 3, dt),
	       is_dc(s) ? "dc" : "ideal_force", s->o.imu_mount,
	       s->o.motor_reversed[0], s->o.motor_reversed[1], s->o.encoder_reversed[0],
	       s->o.encoder_reversed[1]);
	fflush(stdout);

	s->start_ns = now_ns();
	s->start_cycle = s->avr->cycle;
	reset_pacing(s);
	int state = cpu_Running;
	while (!g_stop) {
		state = avr_run(s->avr);
		if (state == cpu_Done || state == cpu_Crashed)
			break;
	}
	int rc = 0;
	char stats[900];
	format_status(s, stats, sizeof(stats));
	if (state == cpu_Crashed) {
		fprintf(stderr, "robot-sim: the AVR crashed at pc 0x%x\n", s->avr->pc);
		rc = 1;
	} else if (state == cpu_Done) {
		fprintf(stderr, "robot-sim: the firmware stopped (returned from main or slept forever)\n");
		rc = 1;
	}
	if (s->o.selftest) {
		char twi[400];
		twi_monitor_format(&s->twi, &s->twi.last_burst, twi, sizeof(twi));
		/* 17 bytes of 9 bits (SLA+W, register, SLA+R, 14 data) at the SCL
		 * period the firmware set, plus at most 25 % of firmware overhead. */
		unsigned twbr = s->avr->data[0xB8], twps = s->avr->data[0xB9] & 3;
		unsigned long bit = 16ul + 2ul * twbr * (1ul << (2 * twps));
		unsigned long bus = 17ul * 9ul * bit;
		unsigned long long cyc = s->twi.last_burst.end_cycle - s->twi.last_burst.start_cycle;
		int ok = s->twi.bursts > 0 && twi_monitor_is_expected_burst(&s->twi.last_burst)
			&& cyc >= bus && cyc <= bus + bus / 4;
		printf("{\"type\":\"selftest\",\"ok\":%d,\"twbr\":%u,\"twps\":%u,\"bus_cycles\":%lu,%s}\n",
			ok, twbr, twps, bus, twi);
		if (!ok)
			rc = 1;
	}
	printf("{\"type\":\"exit\",\"state\":%d,%s}\n", state, stats);
	fflush(stdout);
	control_close(&s->ctl);
	pty_bridge_close(&s->pty);
	if (s->o.pty_link)
		unlink(s->o.pty_link);
	avr_terminate(s->avr);
	return rc;
}
