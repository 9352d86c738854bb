/*
 * rng.h: a small seeded random source for the simulated sensors.
 *
 * xoshiro256** seeded through splitmix64 (Blackman and Vigna), so that a
 * given --seed reproduces a run bit for bit; Gaussian samples by the polar
 * Box-Muller method. Part of the groundstation simulated robot (GPL-3.0+).
 */
#ifndef SIM_RNG_H
#define SIM_RNG_H

#include <stdint.h>

typedef struct rng_t {
	uint64_t s[4];
	double spare;      /* the second polar Box-Muller sample */
	int has_spare;
} rng_t;

/* Seed the generator; equal seeds give equal sequences. */
void rng_seed(rng_t *r, uint64_t seed);

/* Uniform 64-bit word. */
uint64_t rng_next(rng_t *r);

/* Uniform in [0, 1). */
double rng_uniform(rng_t *r);

/* Standard normal N(0, 1). */
double rng_gauss(rng_t *r);

#endif
