"""Standard-normal noise for the Gaussian samples.

Two generators, chosen by ``MPPIConfig.noise``:

* ``"jax"``: ``jax.random.normal`` with the state's key (threefry by default). Exact JAX semantics;
  on the CPU it is the largest single cost of a controller step (~0.3 ms for 50k float32 normals).
* ``"hash"`` (default): a counter-based generator. Two 32-bit seeds are drawn from the key with
  ``jax.random.bits``; the i-th pair of uniforms is an integer hash (two rounds of a 32-bit
  xor-shift-multiply finaliser) of the counter i and the seeds, and Box-Muller turns each pair into
  two normals using the vectorised ``numerics.sin``/``cos``. About 3x cheaper than threefry here;
  24-bit uniforms, so the tails are exact out to ~5.8 sigma. Its moments, independence across
  keys and normality are tested in ``tests/core/test_noise.py``.

Both take a key and return ``[*shape]`` float32 (cast by the caller); the same key gives the same
noise.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics

__all__ = ["standard_normal", "NOISE_GENERATORS"]

NOISE_GENERATORS = ("hash", "jax")

_M1 = np.uint32(0x7FEB352D)
_M2 = np.uint32(0x846CA68B)
_INV_2_24 = 1.0 / 16777216.0


def _mix32(x):
    x = x ^ (x >> 16)
    x = x * _M1
    x = x ^ (x >> 15)
    x = x * _M2
    return x ^ (x >> 16)


def _hash_normal(key, shape):
    # Pairs of normals are split along the leading axis (rows [0, h) from cos, [h, 2h) from sin):
    # a leading-axis concatenate keeps the whole generator one vectorised loop; interleaving them
    # (stack + reshape) made XLA fall back to per-element index arithmetic, ~8x slower.
    lead = -(-shape[0] // 2)
    half = (lead, *shape[1:])
    seeds = jax.random.bits(key, (2,), jnp.uint32)
    counter = jnp.arange(math.prod(half), dtype=jnp.uint32).reshape(half)
    a = _mix32(_mix32(counter ^ seeds[0]) + seeds[1])
    b = _mix32(a ^ seeds[1])
    u1 = ((a >> 8).astype(jnp.float32) + 0.5) * _INV_2_24  # (0, 1)
    u2 = (b >> 8).astype(jnp.float32) * _INV_2_24  # [0, 1)
    radius = jnp.sqrt(-2.0 * jnp.log(u1))
    angle = (2.0 * np.pi) * u2 - np.pi
    z = jnp.concatenate([radius * numerics.cos(angle), radius * numerics.sin(angle)], axis=0)
    return z if z.shape[0] == shape[0] else z[: shape[0]]


def standard_normal(key, shape, generator: str = "hash"):
    """Independent N(0, 1) float32 draws of the given static shape."""
    if generator == "hash":
        return _hash_normal(key, tuple(shape))
    if generator == "jax":
        return jax.random.normal(key, tuple(shape), jnp.float32)
    raise ValueError(f"unknown noise generator {generator!r}; use one of {NOISE_GENERATORS}")
