/*
 * wip.h: the nonlinear wheeled inverted pendulum driven by DC gear motors.
 *
 * A two-wheeled robot's motors sit in the body: their torque turns the
 * wheels, its reaction turns the body, and the rotors spin with the wheels
 * relative to the body (geared up by G). Generalised coordinates x (axle
 * position, m, positive forward) and phi (body pitch, rad, positive = top
 * leaning backward, toward -x), wheels rolling without slip (wheel angle
 * x / r). In the forward-pitch sense the body turns by -phi, a wheel by x/r,
 * so a wheel relative to the body by x/r + phi (what the encoders count)
 * and a rotor absolutely by G (x/r + phi) - phi. Kinetic and potential energy:
 *
 *   T = 1/2 a x'^2 - c(phi) x' phi' + 1/2 d phi'^2,   V = m g l cos(phi)
 *   a = M + m + (J_w + 2 G^2 J_r) / r^2
 *   c(phi) = m l cos(phi) - 2 G (G - 1) J_r / r
 *   d = I + m l^2 + 2 (G - 1)^2 J_r
 *
 * The motors' total torque tau at the wheels does virtual work
 * tau (dx / r + dphi), rolling friction -b x' dx; Lagrange gives
 *
 *   a x'' - c(phi) phi'' + m l sin(phi) phi'^2 = tau / r - b x'
 *   d phi'' - c(phi) x'' - m g l sin(phi)      = tau
 *
 * Linearised at upright with u = tau / r: a x'' - c phi'' = u - b x',
 * d phi'' - m g l phi - c x'' = u r, so A21 = m g l / (d - c^2/a) and
 * B2 = (r + c/a) / (d - c^2/a). With G = 1 or J_r = 0 and J_w = 0 and tau
 * replaced by a force on the axle with no reaction, it is the paper's cart.
 *
 * The planar model has one wheel speed: the two motors' torques are summed
 * (a difference between the wheels would yaw the robot, which is not
 * modelled). tau = sum of drive.h's wheel torques + the Coulomb friction of
 * both motors at the wheels, which sticks: while the wheels do not turn
 * relative to the body and the friction needed to keep them so is within
 * 2 eta G coulomb_nm, they stay locked (the robot then moves as one rigid
 * body rolling on its wheels); once it is exceeded they slip with the
 * friction opposing the motion; a slipping wheel whose relative speed
 * crosses zero within a step is stopped there (a friction impulse) if the
 * friction can then hold it, else (a drive reversing it) it slips on.
 *
 * Other configurations: fallen (the body on the floor at fall_limit_rad,
 * still; the wheels roll it along: a x'' = tau / r - b x') and lifted (a
 * hand holds the body in the air, x and phi still; the wheels turn freely:
 * (J_w + 2 G^2 J_r) w' = tau). RK4 at a fixed step, the inputs held over it.
 * Pure C, no simavr.
 */
#ifndef SIM_WIP_H
#define SIM_WIP_H

#include <stddef.h>

#include "drive.h"
#include "plant.h"

typedef struct wip_params_t {
	plant_params_t body;      /* M, m, l, I, g, b, fall limit: as the cart's */
	double r_m;               /* wheel radius: 0.0325 */
	double j_w_kgm2;          /* both wheels about the axle: 3.2e-5 */
	double j_r_kgm2;          /* one motor's rotor: 5e-7 */
	drive_params_t drive;
} wip_params_t;

typedef struct wip_t {
	wip_params_t p;
	plant_state_t s;          /* phi, phi_dot, x, x_dot */
	double lift_rad;          /* wheel turn relative to the body beyond x/r + phi (while lifted) */
	double lift_rps;          /* the wheels' relative speed while lifted */
	int fallen;               /* the body lies on the floor */
	int lifted;               /* held in the air: the wheels spin freely */
	int stuck;                /* the Coulomb friction holds the wheels to the body */
	int slip_dir;             /* +-1: the wheels' slip over this step (the friction opposes it) */
	int region[2];            /* drive_solve's hint */
	drive_in_t in;            /* the L298's inputs (set by the caller, held over a step) */
	/* at the current state and inputs: */
	double x_ddot_mps2, phi_ddot_rps2;
	drive_out_t out;
	double tau_nm;            /* total torque at the wheels, friction included */
} wip_t;

/* paper.toml's robot: the paper's Table 1 body and base, wheel and rotor
 * inertia, b = 0.1 N s/m, drive_default_params(). */
wip_params_t wip_default_params(void);

/* Set parameters and state (at rest relative to the floor or not); motors coast. */
void wip_init(wip_t *w, const wip_params_t *p, const plant_state_t *s);

/* Replace the state (reset, tilt, push); the wheels may slip again. Clears
 * "fallen" if |phi| < limit; keeps lift_rad (the encoders do not jump). */
void wip_set_state(wip_t *w, const plant_state_t *s);

/* Lift (1: the body is held in the air where it is, the wheels free) or put
 * down (0: the wheels stop relative to the body at once). */
void wip_set_lifted(wip_t *w, int lifted);

/* One RK4 step of dt_s with w->in held. */
void wip_step(wip_t *w, double dt_s);

/* Recompute accelerations, currents and torque for the current state and
 * inputs (after changing w->in without stepping). */
void wip_update(wip_t *w);

/* Wheel angle relative to the body (rad): x / r + phi + lift_rad. */
double wip_wheel_rel_rad(const wip_t *w);

/* Wheel speed relative to the body (rad/s). */
double wip_wheel_rel_rps(const wip_t *w);

/* The ground configuration's accelerations for a given total torque at the
 * wheels (no friction logic, no drive): the model above, for tests. */
void wip_accel(const wip_params_t *p, const plant_state_t *s, double tau_nm,
		double *x_ddot, double *phi_ddot);

/* The mass-matrix constants a, c (at phi = 0), d of the model above. */
void wip_constants(const wip_params_t *p, double *a, double *c, double *d);

/* Total mechanical energy (J): body, base, wheels and rotors, potential. */
double wip_energy(const wip_params_t *p, const plant_state_t *s);

/* Momentum conjugate to x, a x' - c(phi) phi' (kg m/s): conserved with
 * tau = 0 and b = 0 (the contact force does no work on it). */
double wip_momentum(const wip_params_t *p, const plant_state_t *s);

/* sizeof plant_params_t, drive_params_t, wip_params_t, drive_out_t, wip_t,
 * plant_t for which = 0..5 (0 otherwise): lets a foreign binding check its
 * layout. */
size_t wip_sizeof(int which);

#endif
