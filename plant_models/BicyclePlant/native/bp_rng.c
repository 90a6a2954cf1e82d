/* Counter-based generator (see bp_rng.h and src/lanekeep/counter_rng.py). */
#include "bp_rng.h"

#include <math.h>

#define BP_GAMMA UINT64_C(0x9E3779B97F4A7C15)
#define BP_TWO_PI 6.283185307179586

uint64_t bp_mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

uint64_t bp_stream_key(uint64_t seed, uint64_t stream)
{
    return bp_mix64(bp_mix64(seed) + stream * BP_GAMMA);
}

uint64_t bp_bits(uint64_t key, uint64_t n)
{
    return bp_mix64(key + (n + 1u) * BP_GAMMA);
}

double bp_uniform(uint64_t key, uint64_t n)
{
    return (double)(bp_bits(key, n) >> 11) * (1.0 / 9007199254740992.0);
}

double bp_normal(uint64_t key, uint64_t n)
{
    double u1 = bp_uniform(key, 2u * n);
    double u2 = bp_uniform(key, 2u * n + 1u);
    return sqrt(-2.0 * log(1.0 - u1)) * cos(BP_TWO_PI * u2);
}
