/*
 * Counter-based generator of the camera noise: SplitMix64 at a position, 53-bit uniforms,
 * Box-Muller normals (cosine branch). The definition, operation by operation, is the
 * docstring of src/lanekeep/counter_rng.py; the two give the same doubles on one platform.
 */
#ifndef BP_RNG_H
#define BP_RNG_H

#include <stdint.h>

#define BP_STREAM_NOISE 1u
#define BP_STREAM_DROPOUT 2u

/* SplitMix64's finaliser. */
uint64_t bp_mix64(uint64_t z);
/* Key of stream `stream` for `seed` (taken mod 2^64). */
uint64_t bp_stream_key(uint64_t seed, uint64_t stream);
/* 64 bits at position n of the stream `key`. */
uint64_t bp_bits(uint64_t key, uint64_t n);
/* Uniform in [0, 1) at position n: (bits >> 11) * 2^-53. */
double bp_uniform(uint64_t key, uint64_t n);
/* Standard normal at position n: sqrt(-2 ln(1 - u(2n))) cos(2 pi u(2n + 1)). */
double bp_normal(uint64_t key, uint64_t n);

#endif
