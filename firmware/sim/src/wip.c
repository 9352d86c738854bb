/* wip.c: the wheeled inverted pendulum on DC gear motors (see wip.h). */
#include "wip.h"

#include <math.h>
#include <stddef.h>

wip_params_t wip_default_params(void)
{
	wip_params_t p = {
		.body = plant_default_params(),
		.r_m = 0.0325,
		.j_w_kgm2 = 3.2e-5,
		.j_r_kgm2 = 5.0e-7,
		.drive = drive_default_params(),
	};
	return p;
}

void wip_constants(const wip_params_t *p, double *a, double *c, double *d)
{
	const plant_params_t *b = &p->body;
	double G = p->drive.gear_ratio, r = p->r_m;
	*a = b->M_kg + b->m_kg + (p->j_w_kgm2 + 2.0 * G * G * p->j_r_kgm2) / (r * r);
	*c = b->m_kg * b->l_m - 2.0 * G * (G - 1.0) * p->j_r_kgm2 / r;
	*d = b->I_kgm2 + b->m_kg * b->l_m * b->l_m + 2.0 * (G - 1.0) * (G - 1.0) * p->j_r_kgm2;
}

/* The extended state: the plant's four and the lifted wheels' angle and speed. */
typedef struct ystate_t {
	double phi, phi_dot, x, x_dot, th, th_dot;
} ystate_t;

/* Accelerations as affine functions of the total wheel torque tau:
 * acc = acc0 + tau acc_tau (x'', phi'', lifted wheels' w'), and the wheels'
 * relative speed w_rel with its rate w_rel' = k0 + k1 tau. */
typedef struct affine_t {
	double xdd0, xdd_t, pdd0, pdd_t, thdd0, thdd_t;
	double w_rel, k0, k1;
} affine_t;

static void affine(const wip_t *w, const ystate_t *y, affine_t *f)
{
	const wip_params_t *p = &w->p;
	const plant_params_t *b = &p->body;
	double r = p->r_m;
	double a, c0, d;
	wip_constants(p, &a, &c0, &d);
	*f = (affine_t){0};
	if (w->lifted) {
		double G = p->drive.gear_ratio;
		double j = p->j_w_kgm2 + 2.0 * G * G * p->j_r_kgm2;
		f->thdd_t = 1.0 / j;
		f->w_rel = y->th_dot;
		f->k1 = f->thdd_t;
		return;
	}
	if (w->fallen) {
		/* The body lies still; the wheels roll it along. */
		f->xdd0 = -b->b_nspm * y->x_dot / a;
		f->xdd_t = 1.0 / (r * a);
		f->w_rel = y->x_dot / r;
		f->k0 = f->xdd0 / r;
		f->k1 = f->xdd_t / r;
		return;
	}
	double sn = sin(y->phi), cs = cos(y->phi);
	double ml = b->m_kg * b->l_m;
	double c = c0 - ml + ml * cs; /* c(phi) = m l cos(phi) - 2 G (G - 1) J_r / r */
	double h1 = -b->b_nspm * y->x_dot - ml * sn * y->phi_dot * y->phi_dot;
	double h2 = ml * b->g_mps2 * sn;
	double det = a * d - c * c;
	/* [[a, -c], [-c, d]]^-1 = [[d, c], [c, a]] / det; the torque enters as (1/r, 1). */
	f->xdd0 = (d * h1 + c * h2) / det;
	f->pdd0 = (c * h1 + a * h2) / det;
	f->xdd_t = (d / r + c) / det;
	f->pdd_t = (c / r + a) / det;
	f->w_rel = y->x_dot / r + y->phi_dot;
	f->k0 = f->xdd0 / r + f->pdd0;
	f->k1 = f->xdd_t / r + f->pdd_t;
}

void wip_accel(const wip_params_t *p, const plant_state_t *s, double tau_nm,
		double *x_ddot, double *phi_ddot)
{
	wip_t w = {.p = *p};
	ystate_t y = {s->phi_rad, s->phi_dot_rps, s->x_m, s->x_dot_mps, 0.0, 0.0};
	affine_t f;
	affine(&w, &y, &f);
	*x_ddot = f.xdd0 + tau_nm * f.xdd_t;
	*phi_ddot = f.pdd0 + tau_nm * f.pdd_t;
}

static double coulomb_limit(const wip_t *w)
{
	return 2.0 * drive_coulomb_at_wheel_nm(&w->p.drive);
}

/* Total torque at the wheels for the configuration f: the motors' plus the
 * Coulomb friction (the lock's torque while stuck). */
static double torque(wip_t *w, const affine_t *f, drive_out_t *out)
{
	drive_solve(&w->p.drive, &w->in, f->w_rel, w->region, out);
	double tau_em = out->tau_wheel_nm[0] + out->tau_wheel_nm[1];
	if (w->stuck)
		return -f->k0 / f->k1; /* what keeps w_rel' = 0 (checked against the limit) */
	/* The friction's direction is that of the step's start (slip_dir): a
	 * sign flipping between the RK4 stages would average to nonsense (a
	 * wheel slowing to a stop would never reach zero). A crossing within
	 * the step is caught after it. */
	return tau_em - coulomb_limit(w) * w->slip_dir;
}

static void deriv(wip_t *w, const ystate_t *y, ystate_t *dy, double *tau, drive_out_t *out)
{
	affine_t f;
	affine(w, y, &f);
	double t = torque(w, &f, out);
	dy->phi = (w->fallen || w->lifted) ? 0.0 : y->phi_dot;
	dy->phi_dot = f.pdd0 + t * f.pdd_t;
	dy->x = w->lifted ? 0.0 : y->x_dot;
	dy->x_dot = f.xdd0 + t * f.xdd_t;
	dy->th = w->lifted ? y->th_dot : 0.0;
	dy->th_dot = f.thdd0 + t * f.thdd_t;
	if (tau)
		*tau = t;
}

static ystate_t ystate(const wip_t *w)
{
	ystate_t y = {w->s.phi_rad, w->s.phi_dot_rps, w->s.x_m, w->s.x_dot_mps, w->lift_rad,
		w->lift_rps};
	return y;
}

static ystate_t axpy(const ystate_t *a, double h, const ystate_t *d)
{
	ystate_t r = {
		a->phi + h * d->phi, a->phi_dot + h * d->phi_dot, a->x + h * d->x,
		a->x_dot + h * d->x_dot, a->th + h * d->th, a->th_dot + h * d->th_dot,
	};
	return r;
}

/* Do the wheels lock (or stay locked) to the body now? Only asked while
 * they are locked or at rest relative to the body. */
static void decide_stuck(wip_t *w)
{
	ystate_t y = ystate(w);
	affine_t f;
	affine(w, &y, &f);
	if (!w->stuck && f.w_rel != 0.0) {
		w->slip_dir = f.w_rel > 0.0 ? 1 : -1;
		return;
	}
	drive_out_t out;
	drive_solve(&w->p.drive, &w->in, f.w_rel, w->region, &out);
	double tau_em = out.tau_wheel_nm[0] + out.tau_wheel_nm[1];
	double tau_lock = -f.k0 / f.k1;
	double limit = coulomb_limit(w);
	if (limit > 0.0 && fabs(tau_lock - tau_em) <= limit) {
		w->stuck = 1;
	} else {
		w->stuck = 0;
		w->slip_dir = tau_em > tau_lock ? 1 : -1;
	}
}

void wip_update(wip_t *w)
{
	decide_stuck(w);
	ystate_t y = ystate(w), dy;
	deriv(w, &y, &dy, &w->tau_nm, &w->out);
	w->x_ddot_mps2 = dy.x_dot;
	w->phi_ddot_rps2 = dy.phi_dot;
}

void wip_init(wip_t *w, const wip_params_t *p, const plant_state_t *s)
{
	w->p = *p;
	w->in = (drive_in_t){{DRIVE_COAST, DRIVE_COAST}, {0.0, 0.0}};
	w->region[0] = w->region[1] = 0;
	w->lift_rad = w->lift_rps = 0.0;
	w->lifted = 0;
	wip_set_state(w, s);
}

void wip_set_state(wip_t *w, const plant_state_t *s)
{
	w->s = *s;
	w->stuck = 0;
	w->slip_dir = 0;
	w->fallen = !w->lifted && fabs(s->phi_rad) >= w->p.body.fall_limit_rad;
	if (w->fallen)
		w->s.phi_dot_rps = 0.0;
	wip_update(w);
}

void wip_set_lifted(wip_t *w, int lifted)
{
	w->lifted = lifted;
	w->lift_rps = 0.0;
	w->s.phi_dot_rps = 0.0;
	w->s.x_dot_mps = 0.0;
	w->stuck = 0;
	w->fallen = !lifted && fabs(w->s.phi_rad) >= w->p.body.fall_limit_rad;
	wip_update(w);
}

double wip_wheel_rel_rad(const wip_t *w)
{
	return w->s.x_m / w->p.r_m + w->s.phi_rad + w->lift_rad;
}

double wip_wheel_rel_rps(const wip_t *w)
{
	ystate_t y = ystate(w);
	affine_t f;
	affine(w, &y, &f);
	return f.w_rel;
}

/* Stop the wheels relative to the body: the friction impulse P that makes
 * w_rel = 0 changes the velocities by M^-1 (1/r, 1) P. */
static void lock_wheels(wip_t *w)
{
	ystate_t y = ystate(w);
	affine_t f;
	affine(w, &y, &f);
	double P = -f.w_rel / f.k1;
	w->s.x_dot_mps += f.xdd_t * P;
	w->s.phi_dot_rps += f.pdd_t * P;
	w->lift_rps += f.thdd_t * P;
	w->stuck = 1;
}

void wip_step(wip_t *w, double dt_s)
{
	decide_stuck(w);
	double w0 = wip_wheel_rel_rps(w);
	ystate_t y = ystate(w), k1, k2, k3, k4, t;
	drive_out_t out;
	deriv(w, &y, &k1, NULL, &out);
	t = axpy(&y, dt_s / 2, &k1);
	deriv(w, &t, &k2, NULL, &out);
	t = axpy(&y, dt_s / 2, &k2);
	deriv(w, &t, &k3, NULL, &out);
	t = axpy(&y, dt_s, &k3);
	deriv(w, &t, &k4, NULL, &out);
	double h = dt_s / 6;
	w->s.phi_rad += h * (k1.phi + 2 * k2.phi + 2 * k3.phi + k4.phi);
	w->s.phi_dot_rps += h * (k1.phi_dot + 2 * k2.phi_dot + 2 * k3.phi_dot + k4.phi_dot);
	w->s.x_m += h * (k1.x + 2 * k2.x + 2 * k3.x + k4.x);
	w->s.x_dot_mps += h * (k1.x_dot + 2 * k2.x_dot + 2 * k3.x_dot + k4.x_dot);
	w->lift_rad += h * (k1.th + 2 * k2.th + 2 * k3.th + k4.th);
	w->lift_rps += h * (k1.th_dot + 2 * k2.th_dot + 2 * k3.th_dot + k4.th_dot);
	if (w->fallen || w->lifted)
		w->s.phi_dot_rps = 0.0;
	if (w->lifted)
		w->s.x_dot_mps = 0.0;
	if (!w->fallen && !w->lifted && fabs(w->s.phi_rad) >= w->p.body.fall_limit_rad) {
		/* The body hits the floor: an inelastic stop. */
		w->s.phi_rad = copysign(w->p.body.fall_limit_rad, w->s.phi_rad);
		w->s.phi_dot_rps = 0.0;
		w->fallen = 1;
		w->stuck = 0;
	}
	double w1 = wip_wheel_rel_rps(w);
	if (!w->stuck && coulomb_limit(w) > 0.0 && ((w0 > 0.0 && w1 <= 0.0) || (w0 < 0.0 && w1 >= 0.0))) {
		/* The relative speed crossed zero within the step: stop it there if
		 * the friction can hold it; a drive strong enough to reverse the
		 * wheels slips on (the friction turns at the next step). */
		plant_state_t before = w->s;
		double lift_before = w->lift_rps;
		lock_wheels(w);
		decide_stuck(w);
		if (!w->stuck) {
			w->s = before;
			w->lift_rps = lift_before;
		}
	}
	ystate_t yn = ystate(w), dy;
	deriv(w, &yn, &dy, &w->tau_nm, &w->out);
	w->x_ddot_mps2 = dy.x_dot;
	w->phi_ddot_rps2 = dy.phi_dot;
}

double wip_energy(const wip_params_t *p, const plant_state_t *s)
{
	double a, c0, d;
	wip_constants(p, &a, &c0, &d);
	double ml = p->body.m_kg * p->body.l_m;
	double cs = cos(s->phi_rad);
	double c = c0 - ml + ml * cs;
	double v = s->x_dot_mps, om = s->phi_dot_rps;
	return 0.5 * a * v * v - c * v * om + 0.5 * d * om * om + ml * p->body.g_mps2 * cs;
}

double wip_momentum(const wip_params_t *p, const plant_state_t *s)
{
	double a, c0, d;
	wip_constants(p, &a, &c0, &d);
	double ml = p->body.m_kg * p->body.l_m;
	double c = c0 - ml + ml * cos(s->phi_rad);
	return a * s->x_dot_mps - c * s->phi_dot_rps;
}

size_t wip_sizeof(int which)
{
	/* For a binding's layout check (the Python tests' ctypes mirror). */
	switch (which) {
	case 0: return sizeof(plant_params_t);
	case 1: return sizeof(drive_params_t);
	case 2: return sizeof(wip_params_t);
	case 3: return sizeof(drive_out_t);
	case 4: return sizeof(wip_t);
	case 5: return sizeof(plant_t);
	default: return 0;
	}
}
