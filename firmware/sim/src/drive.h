/*
 * drive.h: the robot's drive, electrically: a battery with internal
 * resistance, the L298 dual H-bridge, and two DC gear motors (one a wheel).
 *
 * Per wheel k (inductance neglected: its L/R of ~1 ms is 8 PWM periods, so
 * the current is continuous and the averaged model holds):
 *
 *   V_motor = d (V_t - V_drop(|i|))        d: the signed duty (IN pins give the sign)
 *   V_motor = R_a i + k_e G w_rel          w_rel: the wheel's speed relative to the body
 *   V_drop  = drop_v + drop_v_per_a max(0, |i| - 1 A)    the L298's saturation drop
 *   V_t     = V_batt - R_int I_batt,  I_batt = sum_k d_k i_k (the bridge's supply current)
 *
 * The loop (V_drop on i, V_t on both currents) is piecewise linear: it is
 * solved exactly, region by region. Coast (IN1 = IN2, enable off or both
 * inputs 0): i = 0. Brake (IN1 = IN2 = 1, enable on for a share d): the
 * motor is shorted for that share, i = -d k_e G w_rel / R_a, drawing nothing
 * from the battery.
 *
 * Torque at the wheel (both gears alike): tau = eta G (k_t i - b_v G w_rel);
 * the Coulomb friction at the shaft (coulomb_nm, eta G coulomb_nm at the
 * wheel) is not in tau: it sticks, so the mechanics (wip.h) apply it.
 * k_e = k_t (SI units). Pure C, no simavr.
 */
#ifndef SIM_DRIVE_H
#define SIM_DRIVE_H

typedef struct drive_params_t {
	double r_a_ohm;           /* armature resistance: 4.0 */
	double k_t_nm_per_a;      /* torque constant = back-EMF constant (V s/rad): 0.0107 */
	double gear_ratio;        /* G, motor turns per wheel turn: 34 */
	double gear_eff;          /* eta: 0.75 */
	double coulomb_nm;        /* Coulomb friction at the motor shaft: 0.0018 */
	double viscous_nms;       /* viscous friction at the motor shaft, N m s/rad: 3.1e-7 */
	double drop_v;            /* L298 drop (source + sink) up to 1 A: 1.8 */
	double drop_v_per_a;      /* its growth above 1 A, V/A: 1.4 */
	double batt_v;            /* battery open-circuit voltage: 11.1 */
	double batt_r_ohm;        /* battery internal resistance: 0.15 */
} drive_params_t;

/* What one L298 channel does with its motor. */
enum { DRIVE_COAST = 0, DRIVE_ON = 1, DRIVE_BRAKE = 2 };

typedef struct drive_in_t {
	int mode[2];              /* left, right: DRIVE_COAST / DRIVE_ON / DRIVE_BRAKE */
	double duty[2];           /* DRIVE_ON: signed duty, -1..1; DRIVE_BRAKE: enable share, 0..1 */
} drive_in_t;

typedef struct drive_out_t {
	double i_a[2];            /* motor currents, A (positive drives forward) */
	double v_motor_v[2];      /* averaged motor terminal voltages */
	double v_term_v;          /* battery terminal voltage */
	double i_batt_a;          /* battery current (negative: regenerating) */
	double tau_wheel_nm[2];   /* torque at each wheel, Coulomb friction excluded */
} drive_out_t;

/* The 25GA370 34:1 at 12 V, the L298 and a 3S LiPo (groundstation/robots/paper.toml). */
drive_params_t drive_default_params(void);

/* Currents, terminal voltage and wheel torques for the inputs at wheel
 * speed w_rel_rps (relative to the body, both wheels alike). region[2] is a
 * hint kept between calls (start with zeros): the solve tries the last
 * region first. */
void drive_solve(const drive_params_t *p, const drive_in_t *in, double w_rel_rps,
		int region[2], drive_out_t *out);

/* The same with each wheel at its own speed (left, right): the wheels of a
 * lifted robot, which turn independently. */
void drive_solve_each(const drive_params_t *p, const drive_in_t *in, const double w_rel_rps[2],
		int region[2], drive_out_t *out);

/* Coulomb friction of one motor, at its wheel: eta G coulomb_nm. */
double drive_coulomb_at_wheel_nm(const drive_params_t *p);

#endif
