"""Fast, vectorisable elementary functions for models and costs on the CPU.

The float32 versions are polynomial (Cody-Waite reduction to a quarter period, then minimax
polynomials with the classic single-precision coefficients), fully vectorised, with a maximum
absolute error below 2e-7 on |x| <= 1e3 (``tests/core/test_numerics_noise.py``, against NumPy in
float64). For other dtypes they defer to ``jnp``.

Functions:
  sin, cos:    drop-in for ``jnp.sin`` / ``jnp.cos``.
  wrap_angle:  maps an angle to [-pi, pi] without ``%`` (``x - 2 pi round(x / 2 pi)``; +-pi both
               possible at the boundary).

Rationale and measurements: docs/core.md.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["sin", "cos", "wrap_angle"]

# pi/2 split into three parts so that q * part is exact in float32 for |q| < 2**12.
_PIO2_HI = 1.5703125
_PIO2_MID = 4.837512969970703125e-4
_PIO2_LO = 7.549789948768648e-8
_TWO_OVER_PI = 2.0 / np.pi


def _reduce(x):
    q = jnp.round(x * _TWO_OVER_PI)
    r = x - q * _PIO2_HI
    r = r - q * _PIO2_MID
    r = r - q * _PIO2_LO
    return q.astype(jnp.int32), r


def _sin_poly(r):
    z = r * r
    return r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * (-1.9515295891e-4)))


def _cos_poly(r):
    z = r * r
    return 1.0 - 0.5 * z + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5))


def _is_f32(x) -> bool:
    return jnp.result_type(x) == jnp.float32


def sin(x):
    """sin(x), elementwise. x: any shape."""
    x = jnp.asarray(x)
    if not _is_f32(x):
        return jnp.sin(x)
    q, r = _reduce(x)
    v = jnp.where((q & 1) == 0, _sin_poly(r), _cos_poly(r))
    return jnp.where((q & 2) == 0, v, -v)


def cos(x):
    """cos(x), elementwise. x: any shape."""
    x = jnp.asarray(x)
    if not _is_f32(x):
        return jnp.cos(x)
    q, r = _reduce(x)
    v = jnp.where((q & 1) == 0, _cos_poly(r), -_sin_poly(r))
    return jnp.where((q & 2) == 0, v, -v)


def wrap_angle(x):
    """The angle x mapped to [-pi, pi] (elementwise; +-pi both possible at the boundary)."""
    x = jnp.asarray(x)
    return x - (2.0 * np.pi) * jnp.round(x * (0.5 / np.pi))
