r"""A counter-based random generator that C reproduces bit for bit (the camera's noise).

numpy's PCG64 normals (ziggurat) cannot be mirrored by a small C99 core, so the camera
draws from this generator instead. Every draw is a pure function of (key, index): no
hidden state, the camera keeps only the count of its measurements.

* **Bits** — SplitMix64 (Steele, Lea & Flood, OOPSLA 2014) evaluated at a position:

  .. math::
      b(k, n) = \mathrm{mix}(k + (n + 1)\,\gamma \bmod 2^{64}),\qquad
      \gamma = \mathtt{0x9E3779B97F4A7C15}

  with :math:`\mathrm{mix}(z)`: ``z ^= z >> 30; z *= 0xBF58476D1CE4E5B9;
  z ^= z >> 27; z *= 0x94D049BB133111EB; z ^= z >> 31`` (all mod :math:`2^{64}`).
* **Streams** — the key of stream :math:`j` for seed :math:`\sigma` is
  :math:`k = \mathrm{mix}(\mathrm{mix}(\sigma \bmod 2^{64}) + j\gamma \bmod 2^{64})`;
  one stream per purpose (:data:`NOISE`, :data:`DROPOUT`), so a change in how many
  draws one purpose makes never shifts the other.
* **Uniform** — :math:`u(k, n) = \lfloor b(k, n) / 2^{11} \rfloor \, 2^{-53} \in [0, 1)`
  (53 bits, exact in a double).
* **Normal** — Box-Muller on two uniforms, cosine branch only:

  .. math::
      z(k, n) = \sqrt{-2 \ln(1 - u(k, 2n))}\,\cos(2\pi\, u(k, 2n + 1))

  (:math:`1 - u \in (0, 1]`, so the logarithm is finite; ``2*pi`` is the double
  6.283185307179586). ``log``, ``sqrt`` and ``cos`` are the C library's (Python's
  :mod:`math` calls them), so the C core in ``plant_models/BicyclePlant/native/bp_rng.c``
  gives the same doubles on the same platform.
"""

from __future__ import annotations

import math

MASK64 = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15
#: Stream numbers of the camera.
NOISE, DROPOUT = 1, 2
TWO_PI = 6.283185307179586


def mix64(z: int) -> int:
    """SplitMix64's finaliser on a 64-bit unsigned integer."""
    z &= MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def stream_key(seed: int, stream: int) -> int:
    """Key of stream ``stream`` for ``seed`` (any int, taken mod 2**64)."""
    return mix64(mix64(seed & MASK64) + ((stream * GAMMA) & MASK64))


def bits(key: int, n: int) -> int:
    """64 random bits at position ``n`` (>= 0) of the stream ``key``."""
    return mix64(key + (((n + 1) * GAMMA) & MASK64))


def uniform(key: int, n: int) -> float:
    """Uniform double in [0, 1) at position ``n``."""
    return (bits(key, n) >> 11) * (1.0 / 9007199254740992.0)


def normal(key: int, n: int) -> float:
    """Standard normal at position ``n`` (uses uniforms 2n and 2n + 1)."""
    u1 = uniform(key, 2 * n)
    u2 = uniform(key, 2 * n + 1)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(TWO_PI * u2)
