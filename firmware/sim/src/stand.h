/*
 * stand.h: the wheels of a lifted robot, each turning on its own.
 *
 * Held in the air (wip.h's lifted configuration: x and phi still), the two
 * wheels no longer share the floor, so each turns with its own motor: per
 * wheel k, relative to the body,
 *
 *   j w_k' = tau_k(w_k) - sign * eta G coulomb,   j = J_w / 2 + G^2 J_r
 *
 * (J_w is both wheels' inertia, J_r one rotor's, geared up by G^2), tau_k
 * the drive's torque at that wheel (drive.h, with the viscous friction),
 * the battery shared by both. The Coulomb friction sticks per wheel as in
 * wip.h: a wheel at rest stays still while its drive is within the
 * friction; a wheel whose speed crosses zero within a step stops there if
 * the friction can hold it. RK4 at a fixed step, the inputs held over it.
 * Driving one motor turns one wheel: what bring-up's motor step expects.
 * Pure C, no simavr.
 */
#ifndef SIM_STAND_H
#define SIM_STAND_H

#include "drive.h"
#include "wip.h"

typedef struct stand_t {
	double th_rad[2];         /* each wheel's turn relative to the body since lifted */
	double w_rps[2];          /* each wheel's speed relative to the body */
	int stuck[2];             /* the friction holds the wheel to the body */
	int slip_dir[2];          /* +-1: the slip over this step (the friction opposes it) */
	int region[2];            /* drive_solve_each's hint */
	drive_out_t out;          /* at the current state and inputs */
	double tau_nm[2];         /* torque at each wheel, the friction included */
} stand_t;

/* Lifted now: both wheels still, their turn counted from here. */
void stand_reset(stand_t *st);

/* One RK4 step of dt_s with the L298 inputs in held. */
void stand_step(stand_t *st, const wip_params_t *p, const drive_in_t *in, double dt_s);

/* Recompute the currents and torques for the current state and inputs. */
void stand_update(stand_t *st, const wip_params_t *p, const drive_in_t *in);

#endif
