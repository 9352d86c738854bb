/*
 * imu.h: what the MPU6050 on the body measures (physics and noise, no bus).
 *
 * Frames (hardware contract): chip X forward, Y to the left, Z up along the
 * body; the chip sits l_imu_m above the axle. Leaning backward by phi turns
 * chip X to (cos phi, sin phi) and chip Z to (-sin phi, cos phi) in the
 * world (x forward, z up).
 *
 * Accelerometer: specific force f = a_p - g_vec at the mount point
 * p = (x - l_imu sin phi, l_imu cos phi), so
 *   a_p = (x'' - l_imu (phi'' cos phi - phi'^2 sin phi),
 *          -l_imu (phi'' sin phi + phi'^2 cos phi)),  f = a_p + (0, g),
 *   ax = f . X,  az = f . Z      (at rest: ax = g sin phi, az = g cos phi)
 * so cart acceleration x'' enters ax and corrupts atan2(ax, az).
 * Gyro: chip +Y points left; phi growing (leaning backward) is a negative
 * rotation about +Y, so gy = -phi_dot (+ bias + noise).
 *
 * Noise: white, at the datasheet densities (accelerometer 400 ug/sqrt(Hz),
 * gyro 0.005 deg/s/sqrt(Hz)), sampled at the plant rate and passed with the
 * signal through the chip's digital low-pass (CONFIG DLPF_CFG, modelled as
 * a first-order filter at the datasheet bandwidth, which also gives its
 * delay). Per-sample std after the filter: density * sqrt(pi/2 * f_c) for
 * f_c << f_s (the filter's noise-equivalent bandwidth); imu_expected_sigma()
 * gives the exact discrete value. Gyro bias: an initial value per axis plus
 * a random walk. Vibration: extra accelerometer noise proportional to the
 * motor duty. Full scale and LSB size follow ACCEL_CONFIG / GYRO_CONFIG.
 *
 * Mounting: the frames above are the robot's (body-fixed: X forward, Y
 * left, Z up along the body) and the chip's when it is mounted as the
 * contract says ("standard"). A chip mounted another way round (one of the
 * 24 axis-aligned orientations of protocol/imu_mount.py, by name) measures
 * the same specific force and rate in its own axes: reading i = axes[i] . v,
 * where axes[i] is the direction of chip axis i in the robot frame and v
 * the robot-frame vector. Noise and bias belong to the chip's axes and are
 * added after the rotation.
 */
#ifndef SIM_IMU_H
#define SIM_IMU_H

#include <stdint.h>

#include "plant.h"
#include "rng.h"

typedef struct imu_params_t {
	double l_imu_m;              /* chip height above the axle: 0.08 */
	double accel_density_ug;     /* ug/sqrt(Hz): 400 */
	double gyro_density_mdps;    /* millideg/s/sqrt(Hz): 5 */
	double gyro_bias_dps[3];     /* initial bias on chip X, Y, Z: 0.8, 1.5, -0.4 */
	double gyro_bias_rw_dps;     /* bias random walk, deg/s/sqrt(s): 0.005 */
	double vib_g;                /* accel noise std at full duty, g: 0 */
	double temp_c;               /* die temperature: 25 */
	int gravity_only;            /* idealised: the accelerometer senses gravity only (no
	                              * cart or body acceleration): what the Kalman design assumes */
	int axes[3][3];              /* chip X, Y, Z in robot axes (a signed permutation,
	                              * det +1): the identity as the contract mounts it */
} imu_params_t;

typedef struct imu_t {
	imu_params_t p;
	rng_t rng;
	double lp[7];                /* low-pass state: ax ay az temp gx gy gz in g / deg/s / degC */
	int primed;                  /* lp[] initialised from the first sample */
	double bias_dps[3];
	int16_t raw[7];              /* latest sample, register order */
} imu_t;

/* Datasheet-like defaults (see the struct), mounted as the contract says. */
imu_params_t imu_default_params(void);

/* Set axes to the mounting called name (lower case, as
 * protocol/imu_mount.py names them: "standard", "x_backward", ...; the table
 * is the generated PROTO_IMU_MOUNT_TABLE). Returns its code, or -1 (axes
 * untouched) when no mounting has that name. */
int imu_mount_named(const char *name, int axes[3][3]);

/* The table's name for code (upper case, as the C header spells it), "" if none. */
const char *imu_mount_name(int code);

void imu_init(imu_t *imu, const imu_params_t *p, uint64_t seed);

/* DLPF bandwidth (Hz) of the accelerometer / gyro for CONFIG DLPF_CFG. */
double imu_dlpf_hz(int dlpf_cfg, int gyro);

/* One sample at the plant rate: state s with accelerations (x'', phi''),
 * duty_share in [0, 1] (for vibration), the chip's CONFIG, GYRO_CONFIG and
 * ACCEL_CONFIG registers. Updates imu->raw. */
void imu_sample(imu_t *imu, const plant_params_t *pp, const plant_state_t *s,
		double x_ddot, double phi_ddot, double duty_share, double dt_s,
		uint8_t config, uint8_t gyro_config, uint8_t accel_config);

/* The noise-free accelerometer angle atan2(ax, az) in deg (for truth). */
double imu_true_acc_angle_deg(const imu_t *imu, const plant_params_t *pp,
		const plant_state_t *s, double x_ddot, double phi_ddot);

/* Per-sample noise std after the DLPF, in LSB at full-scale setting 0:
 * accel (gyro = 0) or gyro (gyro = 1). */
double imu_expected_sigma_lsb(const imu_t *imu, int gyro, int dlpf_cfg, double dt_s);

#endif
