/*
 * plant.h: the nonlinear cart-pendulum of the paper, equations (3) and (6).
 *
 * State: phi (body pitch from upright, rad, positive = top leaning backward,
 * toward -x), phi_dot (rad/s), x (cart position, m, positive forward),
 * x_dot (m/s). Input: F (horizontal force on the cart, N, positive forward).
 * With theta = pi + phi in (3) and (6), wheel friction b from (1), and I the
 * body's moment of inertia about its centre of mass (the "l + ml^2" of the
 * printed (6) is I + m l^2: the linearisation (15) has that denominator):
 *
 *   (M+m) x'' + b x' - m l cos(phi) phi'' + m l phi'^2 sin(phi) = F
 *   (I + m l^2) phi'' - m g l sin(phi)                          = m l cos(phi) x''
 *
 * For small phi this is the paper's A21 = m g l (M+m) / q = 38.5447 and
 * B2 = m l / q = 6.9002 with q = I (M+m) + M m l^2 (Table 1 values).
 * The body lies on the floor at |phi| = fall_limit_rad (an inelastic stop).
 * Integrated with classical RK4 at a fixed step. Pure C, no simavr.
 */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

typedef struct plant_params_t {
	double M_kg;          /* cart (wheels, motors) mass: 0.285 */
	double m_kg;          /* body (pendulum) mass: 0.285 */
	double l_m;           /* axle to body centre of mass: 0.0565 */
	double I_kgm2;        /* body inertia about its centre of mass: m L^2 = 0.003639165 */
	double g_mps2;        /* 9.8 */
	double b_nspm;        /* wheel friction, N s/m (not in the paper): 0.1 */
	double fall_limit_rad;/* body on the floor: 80 deg */
} plant_params_t;

typedef struct plant_state_t {
	double phi_rad;
	double phi_dot_rps;
	double x_m;
	double x_dot_mps;
} plant_state_t;

typedef struct plant_t {
	plant_params_t p;
	plant_state_t s;
	double x_ddot_mps2;   /* accelerations at the current state and input */
	double phi_ddot_rps2;
	int fallen;           /* 1 once the body lies on the floor */
} plant_t;

/* The paper's Table 1 with b = 0.1 N s/m and an 80 deg floor. */
plant_params_t plant_default_params(void);

/* Set parameters and state; accelerations are computed for F = 0. */
void plant_init(plant_t *pl, const plant_params_t *p, const plant_state_t *s);

/* Replace the state (reset, set tilt, push); clears "fallen" if |phi| < limit. */
void plant_set_state(plant_t *pl, const plant_state_t *s);

/* One RK4 step of dt_s with the force F_n held constant (zero-order hold). */
void plant_step(plant_t *pl, double F_n, double dt_s);

/* Accelerations (x'', phi'') of state s under force F_n. */
void plant_accel(const plant_params_t *p, const plant_state_t *s, double F_n,
		double *x_ddot, double *phi_ddot);

/* Total mechanical energy (J): kinetic of cart and body plus body potential. */
double plant_energy(const plant_params_t *p, const plant_state_t *s);

/* Horizontal momentum (kg m/s): conserved when F = 0 and b = 0. */
double plant_momentum(const plant_params_t *p, const plant_state_t *s);

#endif
