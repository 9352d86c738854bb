/* drive.c: battery, L298 and DC gear motors, electrically (see drive.h). */
#include "drive.h"

#include <math.h>

drive_params_t drive_default_params(void)
{
	drive_params_t p = {
		.r_a_ohm = 4.0,
		.k_t_nm_per_a = 0.0107,
		.gear_ratio = 34.0,
		.gear_eff = 0.75,
		.coulomb_nm = 0.0018,
		.viscous_nms = 3.1e-7,
		.drop_v = 1.8,
		.drop_v_per_a = 1.4,
		.batt_v = 11.1,
		.batt_r_ohm = 0.15,
	};
	return p;
}

double drive_coulomb_at_wheel_nm(const drive_params_t *p)
{
	return p->gear_eff * p->gear_ratio * p->coulomb_nm;
}

/* In region c (-1: i <= -1 A, 0: |i| <= 1 A, +1: i >= 1 A) the drop is
 * alpha + beta i, so a driven wheel's current is linear in V_t:
 * i = pv V_t + q. Returns 0 when the region has no solution (R_a + d beta <= 0). */
static int linear_current(const drive_params_t *p, double d, double emf_v, int c,
		double *pv, double *q)
{
	double alpha = p->drop_v - p->drop_v_per_a * (c != 0);
	double beta = p->drop_v_per_a * c;
	double den = p->r_a_ohm + d * beta;
	if (den <= 0.0)
		return 0;
	*pv = d / den;
	*q = -(d * alpha + emf_v) / den;
	return 1;
}

static int in_region(double i, int c)
{
	const double tol = 1e-12;
	if (c > 0)
		return i >= 1.0 - tol;
	if (c < 0)
		return i <= -1.0 + tol;
	return fabs(i) <= 1.0 + tol;
}

/* Solve for regions c[2]; returns 1 if the currents fall in them. */
static int try_regions(const drive_params_t *p, const drive_in_t *in, const double emf_v[2],
		const int c[2], drive_out_t *out)
{
	double pv[2] = {0, 0}, q[2] = {0, 0}, supply[2] = {0, 0};
	for (int k = 0; k < 2; k++) {
		if (in->mode[k] == DRIVE_ON) {
			if (!linear_current(p, in->duty[k], emf_v[k], c[k], &pv[k], &q[k]))
				return 0;
			supply[k] = in->duty[k]; /* the bridge draws d i from the battery */
		} else if (in->mode[k] == DRIVE_BRAKE) {
			q[k] = -in->duty[k] * emf_v[k] / p->r_a_ohm;
		}
	}
	/* V_t = V_batt - R_int sum d_k (pv_k V_t + q_k) */
	double num = p->batt_v - p->batt_r_ohm * (supply[0] * q[0] + supply[1] * q[1]);
	double den = 1.0 + p->batt_r_ohm * (supply[0] * pv[0] + supply[1] * pv[1]);
	double vt = num / den;
	for (int k = 0; k < 2; k++) {
		out->i_a[k] = pv[k] * vt + q[k];
		if (in->mode[k] == DRIVE_ON && !in_region(out->i_a[k], c[k]))
			return 0;
	}
	out->v_term_v = vt;
	out->i_batt_a = supply[0] * out->i_a[0] + supply[1] * out->i_a[1];
	return 1;
}

void drive_solve(const drive_params_t *p, const drive_in_t *in, double w_rel_rps,
		int region[2], drive_out_t *out)
{
	const double w[2] = {w_rel_rps, w_rel_rps};
	drive_solve_each(p, in, w, region, out);
}

void drive_solve_each(const drive_params_t *p, const drive_in_t *in, const double w_rel_rps[2],
		int region[2], drive_out_t *out)
{
	double w_motor[2], emf_v[2];
	for (int k = 0; k < 2; k++) {
		w_motor[k] = p->gear_ratio * w_rel_rps[k];
		emf_v[k] = p->k_t_nm_per_a * w_motor[k];
	}
	if (!try_regions(p, in, emf_v, region, out)) {
		int found = 0;
		for (int a = -1; a <= 1 && !found; a++)
			for (int b = -1; b <= 1 && !found; b++) {
				int c[2] = {a, b};
				if (try_regions(p, in, emf_v, c, out)) {
					region[0] = a;
					region[1] = b;
					found = 1;
				}
			}
		if (!found) {
			/* Only for non-physical parameters (a drop growing faster than
			 * R_a): take the fixed drop. */
			region[0] = region[1] = 0;
			int c0[2] = {0, 0};
			try_regions(p, in, emf_v, c0, out);
			out->v_term_v = p->batt_v;
		}
	}
	for (int k = 0; k < 2; k++) {
		double v = 0.0;
		if (in->mode[k] == DRIVE_ON)
			v = p->r_a_ohm * out->i_a[k] + emf_v[k];
		else if (in->mode[k] == DRIVE_BRAKE)
			v = 0.0;
		else
			v = emf_v[k]; /* open: the terminals show the back-EMF */
		out->v_motor_v[k] = v;
		out->tau_wheel_nm[k] = p->gear_eff * p->gear_ratio
			* (p->k_t_nm_per_a * out->i_a[k] - p->viscous_nms * w_motor[k]);
	}
}
