/* imu.c: the MPU6050's measurements from the plant (see imu.h). */
#include "imu.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>

#include "proto_gen.h"

#define ACC_LSB_PER_G 16384.0   /* ACCEL_CONFIG AFS_SEL = 0 (+-2 g) */
#define GYRO_LSB_PER_DPS 131.0  /* GYRO_CONFIG FS_SEL = 0 (+-250 deg/s) */

imu_params_t imu_default_params(void)
{
	imu_params_t p = {
		.l_imu_m = 0.08,
		.accel_density_ug = 400.0,
		.gyro_density_mdps = 5.0,
		.gyro_bias_dps = {0.8, 1.5, -0.4},
		.gyro_bias_rw_dps = 0.005,
		.vib_g = 0.0,
		.temp_c = 25.0,
		.axes = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
	};
	return p;
}

/* The mounting table's names, as protocol/imu_mount.py spells them. */
#define MOUNT_NAME(code, NAME, fwd, left, up) #NAME,
static const char *const mount_names[] = {PROTO_IMU_MOUNT_TABLE(MOUNT_NAME)};
#define MOUNT_AXES(code, NAME, fwd, left, up) {fwd, left, up},
static const int mount_axes[][3] = {PROTO_IMU_MOUNT_TABLE(MOUNT_AXES)};

int imu_mount_named(const char *name, int axes[3][3])
{
	for (int code = 0; code < (int)PROTO_IMU_MOUNT_COUNT; code++) {
		const char *n = mount_names[code], *c = name;
		while (*n && *c && tolower((unsigned char)*n) == *c) {
			n++;
			c++;
		}
		if (*n || *c)
			continue;
		/* The table gives the signed chip axis along robot x, y, z (v_robot =
		 * R v_chip); the chip reads R^T v_robot: its axis i along robot r is
		 * R[r][i]. */
		for (int i = 0; i < 3; i++)
			for (int r = 0; r < 3; r++) {
				int a = mount_axes[code][r];
				axes[i][r] = abs(a) - 1 == i ? (a > 0 ? 1 : -1) : 0;
			}
		return code;
	}
	return -1;
}

const char *imu_mount_name(int code)
{
	return code >= 0 && code < (int)PROTO_IMU_MOUNT_COUNT ? mount_names[code] : "";
}

/* The robot-frame vector v in the chip's axes. */
static void to_chip(const int axes[3][3], const double v[3], double out[3])
{
	for (int i = 0; i < 3; i++)
		out[i] = axes[i][0] * v[0] + axes[i][1] * v[1] + axes[i][2] * v[2];
}

void imu_init(imu_t *imu, const imu_params_t *p, uint64_t seed)
{
	imu->p = *p;
	rng_seed(&imu->rng, seed);
	imu->primed = 0;
	for (int i = 0; i < 3; i++)
		imu->bias_dps[i] = p->gyro_bias_dps[i];
	for (int i = 0; i < 7; i++) {
		imu->lp[i] = 0.0;
		imu->raw[i] = 0;
	}
}

double imu_dlpf_hz(int dlpf_cfg, int gyro)
{
	/* MPU-6000/6050 register map, CONFIG: accelerometer / gyro bandwidth. */
	static const double acc[8] = {260, 184, 94, 44, 21, 10, 5, 260};
	static const double gyr[8] = {256, 188, 98, 42, 20, 10, 5, 256};
	return gyro ? gyr[dlpf_cfg & 7] : acc[dlpf_cfg & 7];
}

/* First-order low-pass coefficient for cut-off fc at sample step dt. */
static double lp_alpha(double fc_hz, double dt_s)
{
	return 1.0 - exp(-2.0 * M_PI * fc_hz * dt_s);
}

static void specific_force_g(const imu_t *imu, const plant_params_t *pp, const plant_state_t *s,
		double x_ddot, double phi_ddot, double *ax_g, double *az_g)
{
	double sn = sin(s->phi_rad), cs = cos(s->phi_rad);
	double w2 = s->phi_dot_rps * s->phi_dot_rps;
	double h = imu->p.l_imu_m;
	if (imu->p.gravity_only) {
		x_ddot = phi_ddot = w2 = 0.0;
	}
	double fx = x_ddot - h * (phi_ddot * cs - w2 * sn);
	double fz = -h * (phi_ddot * sn + w2 * cs) + pp->g_mps2;
	/* One chip "g" is the plant's g, so upright at rest reads 16384. */
	*ax_g = (fx * cs + fz * sn) / pp->g_mps2;
	*az_g = (-fx * sn + fz * cs) / pp->g_mps2;
}

double imu_true_acc_angle_deg(const imu_t *imu, const plant_params_t *pp,
		const plant_state_t *s, double x_ddot, double phi_ddot)
{
	double ax, az;
	specific_force_g(imu, pp, s, x_ddot, phi_ddot, &ax, &az);
	return atan2(ax, az) * 180.0 / M_PI;
}

static int16_t sat16(double v)
{
	if (v > 32767.0)
		return 32767;
	if (v < -32768.0)
		return -32768;
	return (int16_t)lrint(v);
}

double imu_expected_sigma_lsb(const imu_t *imu, int gyro, int dlpf_cfg, double dt_s)
{
	/* White noise of density d sampled at fs = 1/dt has per-sample variance
	 * d^2 fs / 2; a first-order filter y += a (x - y) scales the variance
	 * by a / (2 - a). */
	double a = lp_alpha(imu_dlpf_hz(dlpf_cfg, gyro), dt_s);
	double d = gyro ? imu->p.gyro_density_mdps * 1e-3 * GYRO_LSB_PER_DPS
			: imu->p.accel_density_ug * 1e-6 * ACC_LSB_PER_G;
	return d * sqrt(0.5 / dt_s) * sqrt(a / (2.0 - a));
}

void imu_sample(imu_t *imu, const plant_params_t *pp, const plant_state_t *s,
		double x_ddot, double phi_ddot, double duty_share, double dt_s,
		uint8_t config, uint8_t gyro_config, uint8_t accel_config)
{
	rng_t *r = &imu->rng;
	int dlpf = config & 7;
	double sq = sqrt(0.5 / dt_s);
	double sa = imu->p.accel_density_ug * 1e-6 * sq;         /* g per sample */
	double sg = imu->p.gyro_density_mdps * 1e-3 * sq;        /* deg/s per sample */
	double sv = imu->p.vib_g * (duty_share < 0 ? 0 : duty_share > 1 ? 1 : duty_share);
	double f_robot[3] = {0.0, 0.0, 0.0}, w_robot[3] = {0.0, 0.0, 0.0}, f[3], w[3];
	specific_force_g(imu, pp, s, x_ddot, phi_ddot, &f_robot[0], &f_robot[2]);
	w_robot[1] = -s->phi_dot_rps * 180.0 / M_PI;
	to_chip(imu->p.axes, f_robot, f);
	to_chip(imu->p.axes, w_robot, w);

	for (int i = 0; i < 3; i++)
		imu->bias_dps[i] += imu->p.gyro_bias_rw_dps * sqrt(dt_s) * rng_gauss(r);

	/* The draws keep their order (ax, ay, az, temp, gx, gy, gz), so a seed
	 * gives the same noise whatever the mounting. */
	double in[7];
	in[0] = f[0] + sa * rng_gauss(r) + sv * rng_gauss(r);
	in[1] = f[1] + sa * rng_gauss(r) + sv * rng_gauss(r);
	in[2] = f[2] + sa * rng_gauss(r) + sv * rng_gauss(r);
	in[3] = imu->p.temp_c + 0.02 * rng_gauss(r);
	in[4] = w[0] + imu->bias_dps[0] + sg * rng_gauss(r);
	in[5] = w[1] + imu->bias_dps[1] + sg * rng_gauss(r);
	in[6] = w[2] + imu->bias_dps[2] + sg * rng_gauss(r);

	double aa = lp_alpha(imu_dlpf_hz(dlpf, 0), dt_s);
	double ag = lp_alpha(imu_dlpf_hz(dlpf, 1), dt_s);
	if (!imu->primed) {
		/* Start the filter at the signal, not at zero: no power-on transient. */
		for (int i = 0; i < 7; i++)
			imu->lp[i] = in[i];
		imu->primed = 1;
	}
	for (int i = 0; i < 7; i++) {
		double a = (i < 3) ? aa : (i == 3 ? aa : ag);
		imu->lp[i] += a * (in[i] - imu->lp[i]);
	}
	double acc_lsb = ACC_LSB_PER_G / (double)(1 << ((accel_config >> 3) & 3));
	double gyr_lsb = GYRO_LSB_PER_DPS / (double)(1 << ((gyro_config >> 3) & 3));
	imu->raw[0] = sat16(imu->lp[0] * acc_lsb);
	imu->raw[1] = sat16(imu->lp[1] * acc_lsb);
	imu->raw[2] = sat16(imu->lp[2] * acc_lsb);
	/* Register map: T(degC) = TEMP_OUT / 340 + 36.53. */
	imu->raw[3] = sat16((imu->lp[3] - 36.53) * 340.0);
	imu->raw[4] = sat16(imu->lp[4] * gyr_lsb);
	imu->raw[5] = sat16(imu->lp[5] * gyr_lsb);
	imu->raw[6] = sat16(imu->lp[6] * gyr_lsb);
}
