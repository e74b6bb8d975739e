/*
 * A small seeded PRNG (xoshiro256** seeded through splitmix64) for everything that must
 * be reproducible: rim candidates, the random strategy, simulator noise. State is a
 * plain struct owned by the caller; no hidden globals.
 */
#ifndef NBV_RNG_H
#define NBV_RNG_H

#include <stdint.h>

struct rng {
	uint64_t s[4];
	double spare; /* second Gaussian of the last Box-Muller pair */
	int has_spare;
};

void rng_seed(struct rng *r, uint64_t seed);
uint64_t rng_next(struct rng *r);
/* Uniform in [0, 1). */
double rng_uniform(struct rng *r);
/* Uniform in [lo, hi). */
double rng_range(struct rng *r, double lo, double hi);
/* Uniform integer in [0, n) (n > 0; returns 0 for n == 0). */
uint32_t rng_below(struct rng *r, uint32_t n);
/* Standard normal deviate (mean 0, deviation 1). */
double rng_gauss(struct rng *r);

#endif
