/* plant.c: the nonlinear cart-pendulum (see plant.h for the equations). */
#include "plant.h"

#include <math.h>

plant_params_t plant_default_params(void)
{
	plant_params_t p = {
		.M_kg = 0.285,
		.m_kg = 0.285,
		.l_m = 0.0565,
		.I_kgm2 = 0.003639165,
		.g_mps2 = 9.8,
		.b_nspm = 0.1,
		.fall_limit_rad = 80.0 * M_PI / 180.0,
	};
	return p;
}

void plant_accel(const plant_params_t *p, const plant_state_t *s, double F_n,
		double *x_ddot, double *phi_ddot)
{
	double sn = sin(s->phi_rad), cs = cos(s->phi_rad);
	double ml = p->m_kg * p->l_m;
	double Mt = p->M_kg + p->m_kg;
	double J = p->I_kgm2 + ml * p->l_m;
	/* Right-hand sides of the two equations, then Cramer's rule on
	 * [[Mt, -ml cos], [-ml cos, J]] [x'', phi''] = [r1, r2]. */
	double r1 = F_n - p->b_nspm * s->x_dot_mps - ml * s->phi_dot_rps * s->phi_dot_rps * sn;
	double r2 = ml * p->g_mps2 * sn;
	double det = Mt * J - ml * ml * cs * cs;
	*x_ddot = (r1 * J + ml * cs * r2) / det;
	*phi_ddot = (Mt * r2 + ml * cs * r1) / det;
}

static void deriv(const plant_t *pl, const plant_state_t *s, double F_n, plant_state_t *d)
{
	double xdd, pdd;
	if (pl->fallen) {
		/* Lying on the floor: the body is still, the cart rolls on. */
		xdd = (F_n - pl->p.b_nspm * s->x_dot_mps) / (pl->p.M_kg + pl->p.m_kg);
		pdd = 0.0;
	} else {
		plant_accel(&pl->p, s, F_n, &xdd, &pdd);
	}
	d->phi_rad = pl->fallen ? 0.0 : s->phi_dot_rps;
	d->phi_dot_rps = pdd;
	d->x_m = s->x_dot_mps;
	d->x_dot_mps = xdd;
}

static plant_state_t axpy(const plant_state_t *a, double h, const plant_state_t *d)
{
	plant_state_t r = {
		a->phi_rad + h * d->phi_rad,
		a->phi_dot_rps + h * d->phi_dot_rps,
		a->x_m + h * d->x_m,
		a->x_dot_mps + h * d->x_dot_mps,
	};
	return r;
}

static void update_accel(plant_t *pl, double F_n)
{
	plant_state_t d;
	deriv(pl, &pl->s, F_n, &d);
	pl->x_ddot_mps2 = d.x_dot_mps;
	pl->phi_ddot_rps2 = d.phi_dot_rps;
}

void plant_init(plant_t *pl, const plant_params_t *p, const plant_state_t *s)
{
	pl->p = *p;
	pl->fallen = 0;
	plant_set_state(pl, s);
}

void plant_set_state(plant_t *pl, const plant_state_t *s)
{
	pl->s = *s;
	pl->fallen = fabs(s->phi_rad) >= pl->p.fall_limit_rad;
	if (pl->fallen)
		pl->s.phi_dot_rps = 0.0;
	update_accel(pl, 0.0);
}

void plant_step(plant_t *pl, double F_n, double dt_s)
{
	plant_state_t k1, k2, k3, k4, t;
	deriv(pl, &pl->s, F_n, &k1);
	t = axpy(&pl->s, dt_s / 2, &k1);
	deriv(pl, &t, F_n, &k2);
	t = axpy(&pl->s, dt_s / 2, &k2);
	deriv(pl, &t, F_n, &k3);
	t = axpy(&pl->s, dt_s, &k3);
	deriv(pl, &t, F_n, &k4);
	plant_state_t *s = &pl->s;
	s->phi_rad += dt_s / 6 * (k1.phi_rad + 2 * k2.phi_rad + 2 * k3.phi_rad + k4.phi_rad);
	s->phi_dot_rps += dt_s / 6 * (k1.phi_dot_rps + 2 * k2.phi_dot_rps + 2 * k3.phi_dot_rps + k4.phi_dot_rps);
	s->x_m += dt_s / 6 * (k1.x_m + 2 * k2.x_m + 2 * k3.x_m + k4.x_m);
	s->x_dot_mps += dt_s / 6 * (k1.x_dot_mps + 2 * k2.x_dot_mps + 2 * k3.x_dot_mps + k4.x_dot_mps);
	if (!pl->fallen && fabs(s->phi_rad) >= pl->p.fall_limit_rad) {
		/* The body hits the floor: an inelastic stop. */
		s->phi_rad = copysign(pl->p.fall_limit_rad, s->phi_rad);
		s->phi_dot_rps = 0.0;
		pl->fallen = 1;
	}
	update_accel(pl, F_n);
}

double plant_energy(const plant_params_t *p, const plant_state_t *s)
{
	double ml = p->m_kg * p->l_m;
	double cs = cos(s->phi_rad);
	double v2 = s->x_dot_mps * s->x_dot_mps;
	double w = s->phi_dot_rps;
	/* body centre: (x - l sin phi, l cos phi); its speed squared is
	 * x'^2 - 2 l cos(phi) x' phi' + l^2 phi'^2. */
	double T = 0.5 * p->M_kg * v2
		+ 0.5 * p->m_kg * (v2 - 2 * p->l_m * cs * s->x_dot_mps * w + p->l_m * p->l_m * w * w)
		+ 0.5 * p->I_kgm2 * w * w;
	return T + ml * p->g_mps2 * cs;
}

double plant_momentum(const plant_params_t *p, const plant_state_t *s)
{
	return (p->M_kg + p->m_kg) * s->x_dot_mps - p->m_kg * p->l_m * cos(s->phi_rad) * s->phi_dot_rps;
}
