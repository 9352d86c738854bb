/* stand.c: a lifted robot's wheels, each on its own motor (see stand.h). */
#include "stand.h"

#include <math.h>

static double wheel_inertia(const wip_params_t *p)
{
	double G = p->drive.gear_ratio;
	return 0.5 * p->j_w_kgm2 + G * G * p->j_r_kgm2;
}

void stand_reset(stand_t *st)
{
	*st = (stand_t){0};
}

/* Both wheels' accelerations at speeds w (the drive solved once: the
 * battery couples them), with the friction's direction of the step's start. */
static void accel(stand_t *st, const wip_params_t *p, const drive_in_t *in, const double w[2],
		double wdot[2], drive_out_t *out)
{
	drive_solve_each(&p->drive, in, w, st->region, out);
	double j = wheel_inertia(p), c = drive_coulomb_at_wheel_nm(&p->drive);
	for (int k = 0; k < 2; k++)
		wdot[k] = st->stuck[k] ? 0.0 : (out->tau_wheel_nm[k] - c * st->slip_dir[k]) / j;
}

/* Does a wheel at rest (or held) stick this step, or slip which way? */
static void decide_stuck(stand_t *st, const wip_params_t *p, const drive_in_t *in)
{
	drive_out_t out;
	drive_solve_each(&p->drive, in, st->w_rps, st->region, &out);
	double c = drive_coulomb_at_wheel_nm(&p->drive);
	for (int k = 0; k < 2; k++) {
		if (!st->stuck[k] && st->w_rps[k] != 0.0) {
			st->slip_dir[k] = st->w_rps[k] > 0.0 ? 1 : -1;
			continue;
		}
		double tau = out.tau_wheel_nm[k];
		st->stuck[k] = c > 0.0 && fabs(tau) <= c;
		if (st->stuck[k])
			st->w_rps[k] = 0.0;
		else
			st->slip_dir[k] = tau > 0.0 ? 1 : -1;
	}
}

void stand_update(stand_t *st, const wip_params_t *p, const drive_in_t *in)
{
	double wdot[2];
	accel(st, p, in, st->w_rps, wdot, &st->out);
	double c = drive_coulomb_at_wheel_nm(&p->drive);
	for (int k = 0; k < 2; k++)
		/* stuck: the friction balances the drive, no torque turns the wheel */
		st->tau_nm[k] = st->stuck[k] ? 0.0 : st->out.tau_wheel_nm[k] - c * st->slip_dir[k];
}

void stand_step(stand_t *st, const wip_params_t *p, const drive_in_t *in, double dt_s)
{
	decide_stuck(st, p, in);
	double w0[2] = {st->w_rps[0], st->w_rps[1]};
	double k1[2], k2[2], k3[2], k4[2], w[2];
	drive_out_t out;
	accel(st, p, in, w0, k1, &out);
	for (int k = 0; k < 2; k++)
		w[k] = w0[k] + dt_s / 2 * k1[k];
	accel(st, p, in, w, k2, &out);
	for (int k = 0; k < 2; k++)
		w[k] = w0[k] + dt_s / 2 * k2[k];
	accel(st, p, in, w, k3, &out);
	for (int k = 0; k < 2; k++)
		w[k] = w0[k] + dt_s * k3[k];
	accel(st, p, in, w, k4, &out);
	double c = drive_coulomb_at_wheel_nm(&p->drive);
	for (int k = 0; k < 2; k++) {
		/* th' = w: the same RK4 weights on the speeds of the stages */
		double wa = w0[k] + dt_s / 2 * k1[k], wb = w0[k] + dt_s / 2 * k2[k];
		double wc = w0[k] + dt_s * k3[k];
		st->th_rad[k] += dt_s / 6 * (w0[k] + 2 * wa + 2 * wb + wc);
		st->w_rps[k] = w0[k] + dt_s / 6 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k]);
		if (!st->stuck[k] && c > 0.0
			&& ((w0[k] > 0.0 && st->w_rps[k] <= 0.0) || (w0[k] < 0.0 && st->w_rps[k] >= 0.0))) {
			/* crossed zero within the step: stopped there if the friction
			 * can hold it (decided at the next step), else it slips on */
			double keep = st->w_rps[k];
			st->w_rps[k] = 0.0;
			st->stuck[k] = 1;
			decide_stuck(st, p, in);
			if (!st->stuck[k])
				st->w_rps[k] = keep;
		}
	}
	stand_update(st, p, in);
}
