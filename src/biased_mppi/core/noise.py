"""Standard-normal noise for the Gaussian samples, and the key of each control step.

Two generators, named by a sampler's ``generator`` (``core.samplers``: ``white()`` uses ``"hash"``,
``white("jax")`` the other):

* ``"jax"``: ``jax.random.normal`` with the step's key (threefry by default). Exact JAX semantics.
* ``"hash"`` (default): a counter-based generator. Two 32-bit seeds are hashed from the key's words
  (no threefry round); the i-th pair of 32-bit words is an integer hash (rounds of a 32-bit
  xor-shift-multiply finaliser) of the counter i and the seeds, and Box-Muller turns each pair into
  two normals: radius sqrt(-2 log u1) from 24 bits, angle from the other word (2 bits of quadrant,
  22 of offset, evaluated by the polynomials of ``numerics``). The tails are exact out to ~5.8 sigma.

Both take a key and return ``[*shape]`` float32 (cast by the caller); the same key gives the same
noise. ``step_key(key, step)`` derives step t's key from the controller's key by a counter-based hash.
Tests (moments, normality, independence across keys): ``tests/core/test_numerics_noise.py``
(``test_noise_is_standard_normal``, ``test_noise_keys``). Why a second generator: ``docs/core.md``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics

__all__ = ["standard_normal", "step_key", "NOISE_GENERATORS"]

NOISE_GENERATORS = ("hash", "jax")

_M1 = np.uint32(0x7FEB352D)
_M2 = np.uint32(0x846CA68B)
_INV_2_24 = 1.0 / 16777216.0
_INV_2_22 = 1.0 / 4194304.0


def _mix32(x):
    x = x ^ (x >> 16)
    x = x * _M1
    x = x ^ (x >> 15)
    x = x * _M2
    return x ^ (x >> 16)


def _key_words(key):
    """The key's raw 32-bit words [w] (typed keys and legacy uint32 keys alike)."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key).reshape(-1)
    return jnp.asarray(key, jnp.uint32).reshape(-1)


def step_key(key, step):
    """The key of control step ``step`` (int32 []) of a controller whose key is ``key``: a counter-based
    derivation (an integer hash of the key's words and the step), so no threefry round runs per step;
    the same (key, step) always gives the same key. Typed or legacy keys; the result has key's kind."""
    words = _key_words(key)
    salt = step.astype(jnp.uint32) * np.uint32(0x9E3779B9)
    mixed = _mix32(_mix32(words ^ salt) + jnp.arange(words.shape[0], dtype=jnp.uint32) * np.uint32(0x85EBCA6B))
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.wrap_key_data(mixed.reshape(jax.random.key_data(key).shape), impl=jax.random.key_impl(key))
    return mixed.reshape(key.shape)


def _hash_normal(key, shape):
    # Pairs of normals are split along the leading axis (rows [0, h) and [h, 2h) of each pair):
    # a leading-axis concatenate keeps the whole generator one vectorised loop; interleaving them
    # (stack + reshape) made XLA fall back to per-element index arithmetic, ~8x slower.
    lead = -(-shape[0] // 2)
    half = (lead, *shape[1:])
    words = _key_words(key)
    seeds = _mix32(words[:2] ^ np.array([0x3C6EF372, 0xA54FF53A], np.uint32) ^ _mix32(words[-1:]))
    counter = jnp.arange(math.prod(half), dtype=jnp.uint32).reshape(half)
    a = _mix32(_mix32(counter ^ seeds[0]) + seeds[1])
    b = _mix32(a ^ seeds[1])
    # The barrier keeps the integer hash and the floating-point transform in two loops: fused into
    # one, XLA vectorised neither (measured: ~25% slower for 200k normals).
    a, b = jax.lax.optimization_barrier((a, b))
    u1 = ((a >> 8).astype(jnp.float32) + 0.5) * _INV_2_24  # (0, 1)
    radius = jnp.sqrt(-2.0 * jnp.log(u1))
    # The angle 2 pi u2 as a quadrant (the top two bits of b) and an offset r in [-pi/4, pi/4) (the
    # next 22 bits): cos and sin of r need no range reduction and share r^2; the quadrant only swaps
    # and negates them. Exactly the distribution of (cos, sin) of a uniform angle on 2^24 points.
    r = ((b >> 8) & np.uint32(0x3FFFFF)).astype(jnp.float32) * _INV_2_22 - 0.5
    r = r * (0.5 * np.pi)
    c, s = numerics._cos_poly(r), numerics._sin_poly(r)
    quadrant = b >> 30
    swap = (quadrant & 1) == 1
    first, second = jnp.where(swap, -s, c), jnp.where(swap, c, s)
    sign = jnp.where(quadrant >= 2, -radius, radius)
    z = jnp.concatenate([sign * first, sign * second], axis=0)
    return z if z.shape[0] == shape[0] else z[: shape[0]]


def standard_normal(key, shape, generator: str = "hash"):
    """Independent N(0, 1) float32 draws of the given static shape."""
    if generator == "hash":
        return _hash_normal(key, tuple(shape))
    if generator == "jax":
        return jax.random.normal(key, tuple(shape), jnp.float32)
    raise ValueError(f"unknown noise generator {generator!r}; use one of {NOISE_GENERATORS}")
