"""Samplers: how the Gaussian-type perturbations of the plan are drawn.

A sampler produces unit-scale noise ``z`` [T, m, N] for the N perturbed samples of one step; the
controller turns it into perturbations eps_t = L z_t with Sigma_s = L L' (Cholesky; sqrt of the
diagonal when Sigma_s is diagonal) and samples V = clip(U + eps). The ancillary samples and the
un-perturbed plan sample never pass through a sampler.

Every sampler here draws each input's noise independently, with the same temporal structure:
Cov(z_t, z_s) = C[t, s] I_m (per input i, ``temporal_covariance(T, m)[i]``), so the perturbation has

    Cov(eps_t, eps_s) = C[t, s] Sigma_s        (marginal per step: C[t, t] Sigma_s)

Samplers (factories return frozen dataclasses):

* ``white(generator)``: independent N(0, 1) at every step. C = I.
* ``knots(spacing | num_knots, kind, normalize)``: N(0, 1) at n knots over the horizon, interpolated
  to the T steps by a fixed matrix W [T, n] (``linear``; ``cubic``: Catmull-Rom, C1; ``rbf``: a
  Gaussian-kernel interpolant). C = W W'. With ``normalize`` (default) each row of W is scaled to
  unit norm, so C[t, t] = 1 and the marginal is exactly Sigma_s at every step. Draws n/T as many
  normals as white.
  Rank n < T: no density on R^T, so the classic weighting refuses it.
* ``coloured(beta)``: stationary Gaussian noise with a power-law spectrum S(f) ~ f^-beta (beta per
  input; 0 is white, 1 pink, 2 brown). The spectrum is that of a period-2T signal (lowest
  frequency 1/(2T) per step, no wrap-around between the plan's ends); C is its autocorrelation, a
  Toeplitz matrix with C[t, t] = 1, drawn as z = C^(1/2) w with white w.
* ``halton_spline(reuse, ...)``: N scrambled Halton points
  in [0, 1)^(n m) (n = T // 2 knots), mapped to normals by the inverse normal CDF, and smoothed per
  input and sample by a linear smoothing spline (FITPACK ``splrep(k=1, s=0.5)``) evaluated at the T
  steps. ``reuse=True``: one set computed once and reused at every step (deterministic; the key is
  ignored). ``reuse=False``: each step applies a random Cranley-Patterson shift (u + s mod 1, s
  uniform from the key) to the same points and interpolates the knots linearly (no smoothing
  spline). Quasi-random, not Gaussian: no density. The per-step variance is not normalised; C is
  estimated by ``temporal_covariance``.

Adding a sampler needs no change to the controller: any object with the methods of ``Sampler`` can
be passed as ``MPPIConfig(sampler=...)``. Where each scheme comes from and why: ``docs/core.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Literal, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.noise import NOISE_GENERATORS, standard_normal

__all__ = [
    "Sampler", "White", "Knots", "Coloured", "HaltonSpline", "white", "knots", "coloured", "halton_spline",
    "sample_noise",
]


@runtime_checkable
class Sampler(Protocol):
    """What the controller needs from a sampler.

    ``sample(key, horizon, control_dim, num) -> z`` [T, m, N] float32, pure (the same key gives the
    same noise), traceable (called inside the controller's jitted step).
    ``temporal_covariance(horizon, control_dim) -> C`` [m, T, T]: Cov(z[t, i], z[s, i]) (NumPy).
    ``temporal_precision(horizon, control_dim) -> P`` [m, T, T] = C^-1 where z has a Gaussian density
    on R^T per input, else None (the classic weighting needs it and refuses samplers without one).
    ``validate(horizon, control_dim)``: raise ``ValueError`` with a fix if the sampler cannot serve
    this horizon / input dimension (called when the config is built).
    """

    def sample(self, key, horizon: int, control_dim: int, num: int): ...

    def temporal_covariance(self, horizon: int, control_dim: int) -> np.ndarray: ...

    def temporal_precision(self, horizon: int, control_dim: int) -> np.ndarray | None: ...

    def validate(self, horizon: int, control_dim: int) -> None: ...


def _is_int(value) -> bool:
    """A Python or NumPy integer (not a bool): what a step count or a knot count may be."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _check_generator(generator: str) -> None:
    if generator not in NOISE_GENERATORS:
        raise ValueError(f"generator must be one of {NOISE_GENERATORS}, got {generator!r}")


# ---------------------------------------------------------------------------------------------- white
@dataclasses.dataclass(frozen=True)
class White:
    """Independent N(0, 1) per step and input; ``generator``: ``"hash"`` (fast) or ``"jax"``."""

    generator: str = "hash"

    def validate(self, horizon, control_dim):
        _check_generator(self.generator)

    def sample(self, key, horizon, control_dim, num):
        return standard_normal(key, (horizon, control_dim, num), self.generator)

    def temporal_covariance(self, horizon, control_dim):
        return np.broadcast_to(np.eye(horizon), (control_dim, horizon, horizon)).copy()

    def temporal_precision(self, horizon, control_dim):
        return self.temporal_covariance(horizon, control_dim)


def white(generator: str = "hash") -> White:
    """White noise (the default sampler)."""
    _check_generator(generator)
    return White(generator)


# ---------------------------------------------------------------------------------------------- knots
KnotKind = Literal["linear", "cubic", "rbf"]


def _knot_positions(horizon: int, spacing: int | None, num_knots: int | None) -> np.ndarray:
    if spacing is not None:
        count = -(-(horizon - 1) // spacing) + 1  # the last knot at or beyond step T - 1
        return np.arange(count, dtype=np.float64) * spacing
    return np.linspace(0.0, horizon - 1, num_knots)


@functools.lru_cache(maxsize=64)
def _interpolation_matrix(horizon: int, positions: tuple, kind: str, normalize: bool) -> np.ndarray:
    """W [T, n]: z_t = sum_j W[t, j] knot_j for knots at ``positions`` (in steps, uniform spacing)."""
    p = np.asarray(positions)
    n = len(p)
    t = np.arange(horizon, dtype=np.float64)
    w = np.zeros((horizon, n))
    if kind == "rbf":
        scale = p[1] - p[0]
        kernel = lambda a, b: np.exp(-0.5 * ((a[:, None] - b[None, :]) / scale) ** 2)  # noqa: E731
        w = kernel(t, p) @ np.linalg.inv(kernel(p, p) + 1e-9 * np.eye(n))
    else:
        h = p[1] - p[0]
        seg = np.minimum((t // h).astype(int), n - 2)
        a = (t - p[seg]) / h
        if kind == "linear":
            w[np.arange(horizon), seg] = 1.0 - a
            w[np.arange(horizon), seg + 1] = a
        else:  # uniform Catmull-Rom; ghost knots k_-1 = 2 k_0 - k_1 and k_n = 2 k_{n-1} - k_{n-2}
            coef = np.stack([(-a**3 + 2 * a**2 - a), (3 * a**3 - 5 * a**2 + 2), (-3 * a**3 + 4 * a**2 + a),
                             (a**3 - a**2)], axis=1) / 2.0
            for j, offset in enumerate((-1, 0, 1, 2)):
                idx = seg + offset
                for row in range(horizon):
                    i, c = idx[row], coef[row, j]
                    if i < 0:
                        w[row, 0] += 2 * c
                        w[row, 1] -= c
                    elif i > n - 1:
                        w[row, n - 1] += 2 * c
                        w[row, n - 2] -= c
                    else:
                        w[row, i] += c
    if normalize:
        w = w / np.linalg.norm(w, axis=1, keepdims=True)
    w[np.abs(w) < 1e-12] = 0.0
    return w


def _interpolate(weights: np.ndarray, values):
    """values [n, m, N] at the knots -> [T, m, N] (a few gathers when W is banded, else a matmul)."""
    width = int(np.max(np.count_nonzero(weights, axis=1)))
    if width > 4:
        return jnp.einsum("tk,kmn->tmn", jnp.asarray(weights, values.dtype), values)
    order = np.argsort(weights == 0.0, axis=1, kind="stable")[:, :width]  # the non-zeros first
    coef = np.take_along_axis(weights, order, axis=1)
    out = 0.0
    for j in range(width):
        out = out + jnp.asarray(coef[:, j], values.dtype)[:, None, None] * values[order[:, j]]
    return out


@dataclasses.dataclass(frozen=True)
class Knots:
    """N(0, 1) at knots, interpolated over the horizon (see the module docstring)."""

    spacing: int | None = None
    num_knots: int | None = None
    kind: KnotKind = "linear"
    normalize: bool = True
    generator: str = "hash"

    def validate(self, horizon, control_dim):
        _check_generator(self.generator)
        if (self.spacing is None) == (self.num_knots is None):
            raise ValueError("knots: give exactly one of spacing (steps between knots) or num_knots")
        if self.spacing is not None and not (_is_int(self.spacing) and 1 <= self.spacing < horizon):
            raise ValueError(f"knots: spacing must be an integer in [1, T - 1] = [1, {horizon - 1}], got {self.spacing!r}")
        if self.num_knots is not None and not (_is_int(self.num_knots) and 2 <= self.num_knots <= horizon):
            raise ValueError(f"knots: num_knots must be an integer in [2, T] = [2, {horizon}], got {self.num_knots!r}")
        if self.kind not in ("linear", "cubic", "rbf"):
            raise ValueError(f"knots: kind must be 'linear', 'cubic' or 'rbf', got {self.kind!r}")

    def positions(self, horizon) -> np.ndarray:
        """Knot positions in steps [n]."""
        return _knot_positions(horizon, self.spacing, self.num_knots)

    def matrix(self, horizon) -> np.ndarray:
        """The interpolation matrix W [T, n]."""
        return _interpolation_matrix(horizon, tuple(self.positions(horizon)), self.kind, self.normalize)

    def sample(self, key, horizon, control_dim, num):
        w = self.matrix(horizon)
        values = standard_normal(key, (w.shape[1], control_dim, num), self.generator)
        return _interpolate(w, values)

    def temporal_covariance(self, horizon, control_dim):
        w = self.matrix(horizon)
        return np.broadcast_to(w @ w.T, (control_dim, horizon, horizon)).copy()

    def temporal_precision(self, horizon, control_dim):
        return None  # rank n < T: the noise lives in a subspace, no density on R^T


def knots(spacing: int | None = None, *, num_knots: int | None = None, kind: KnotKind = "linear",
          normalize: bool = True, generator: str = "hash") -> Knots:
    """Knot noise: ``knots(5)`` puts a knot every 5 steps; ``knots(num_knots=10)`` spreads 10 evenly."""
    if (spacing is None) == (num_knots is None):
        raise ValueError("knots: give exactly one of spacing (steps between knots) or num_knots")
    _check_generator(generator)
    return Knots(spacing, num_knots, kind, normalize, generator)


# ------------------------------------------------------------------------------------------ coloured
@functools.lru_cache(maxsize=64)
def _powerlaw_correlation(horizon: int, beta: float) -> np.ndarray:
    """C [T, T]: the autocorrelation of power-law noise S(f) ~ f^-beta over a period of 2T steps."""
    period = 2 * horizon
    k = np.arange(period // 2 + 1, dtype=np.float64)
    spectrum = np.empty_like(k)
    spectrum[1:] = (k[1:] / period) ** (-beta)
    spectrum[0] = spectrum[1]  # the low-frequency cutoff, as in iCEM's colorednoise
    weight = np.ones_like(k)
    weight[0] = weight[-1] = 0.5  # the one-sided sum of a real periodic signal's spectrum
    lag = np.arange(horizon)
    r = (weight * spectrum) @ np.cos(2 * np.pi * np.outer(k, lag) / period)
    r = r / r[0]
    return r[np.abs(lag[:, None] - lag[None, :])]


@functools.lru_cache(maxsize=64)
def _powerlaw_root(horizon: int, beta: float) -> np.ndarray:
    """The symmetric square root [T, T] of ``_powerlaw_correlation(horizon, beta)``."""
    vals, vecs = np.linalg.eigh(_powerlaw_correlation(horizon, beta))
    return (vecs * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T


MAX_BETA = 20.0
"""The largest exponent ``coloured`` accepts: by 20 the correlation over any horizon has stopped changing
(the two lowest frequencies carry all the power), and far beyond it the spectrum overflows."""


def _check_betas(beta) -> tuple[float, ...]:
    """beta (a number or one per input) as a tuple of floats in [0, MAX_BETA], or a ValueError naming it."""
    try:
        betas = tuple(float(b) for b in np.atleast_1d(np.asarray(beta, dtype=np.float64)).ravel())
    except (TypeError, ValueError):
        raise ValueError(f"coloured: beta must be a number (0 white, 1 pink, 2 brown) or one number per input, "
                         f"got {beta!r}") from None
    if not betas or any(not (math.isfinite(b) and 0 <= b <= MAX_BETA) for b in betas):
        raise ValueError(f"coloured: every beta must be >= 0 and <= {MAX_BETA:g} (0 is white, 1 pink, 2 brown; "
                         f"beyond {MAX_BETA:g} the noise no longer changes), got {beta!r}")
    return betas


@dataclasses.dataclass(frozen=True)
class Coloured:
    """Power-law (coloured) noise, exponent ``beta`` per input (see the module docstring)."""

    beta: tuple[float, ...] = (1.0,)
    generator: str = "hash"

    def _betas(self, control_dim) -> tuple[float, ...]:
        return self.beta * control_dim if len(self.beta) == 1 else self.beta

    def validate(self, horizon, control_dim):
        _check_generator(self.generator)
        betas = _check_betas(self.beta)
        if len(betas) not in (1, control_dim):
            raise ValueError(f"coloured: beta must be a scalar or have one exponent per input ({control_dim}), "
                             f"got {len(betas)}")
        for b in set(betas):
            try:
                root = _powerlaw_root(int(horizon), b)
            except np.linalg.LinAlgError as e:
                root, reason = None, str(e)
            else:
                reason = "not finite"
            if root is None or not np.all(np.isfinite(root)):
                raise ValueError(f"coloured: the noise covariance for beta={b:g} over T={horizon} steps has no usable "
                                 f"square root ({reason}): choose a smaller beta")

    def temporal_covariance(self, horizon, control_dim):
        return np.stack([_powerlaw_correlation(horizon, float(b)) for b in self._betas(control_dim)])

    def _roots(self, horizon, control_dim) -> np.ndarray:
        return np.stack([_powerlaw_root(horizon, float(b)) for b in self._betas(control_dim)])  # [m, T, T]

    def sample(self, key, horizon, control_dim, num):
        w = standard_normal(key, (horizon, control_dim, num), self.generator)
        if all(b == 0 for b in self.beta):
            return w
        roots = jnp.asarray(self._roots(horizon, control_dim), w.dtype)  # [m, T, T], symmetric
        # z[t, i, n] = sum_s roots[i, t, s] w[s, i, n], contracted with the samples leading and s last in
        # both operands: inside the controller's lax.scan XLA's CPU dot runs several times faster in this
        # layout than in [T, m, N] (benchmarks/bench_samplers.py); the same numbers up to float rounding.
        z = jnp.einsum("nis,its->nit", jnp.transpose(w, (2, 1, 0)), roots)
        return jnp.transpose(z, (2, 1, 0))

    def temporal_precision(self, horizon, control_dim):
        cov = self.temporal_covariance(horizon, control_dim)
        if max(np.linalg.cond(c) for c in cov) > 1e8:
            return None  # numerically singular: treat as having no density
        return np.linalg.inv(cov)


def coloured(beta=1.0, generator: str = "hash") -> Coloured:
    """Coloured noise with spectrum f^-beta: a scalar beta for every input, or one per input."""
    betas = _check_betas(beta)
    _check_generator(generator)
    return Coloured(betas, generator)


# ------------------------------------------------------------------------------------- Halton spline
@functools.lru_cache(maxsize=16)
def _halton_points(dim: int, num: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    points = qmc.Halton(d=dim, scramble=True, seed=seed).random(num)  # [N, dim] in [0, 1)
    return points


@functools.lru_cache(maxsize=8)
def _halton_spline_set(horizon: int, control_dim: int, num: int, num_knots: int, smoothing: float,
                       seed: int) -> np.ndarray:
    """The authors' fixed set [T, m, N] (computed once per shape; a few seconds at the largest sizes)."""
    from scipy import interpolate, special

    u = np.clip(_halton_points(num_knots * control_dim, num, seed), 1e-7, 1 - 1e-7)
    values = (np.sqrt(2.0) * special.erfinv(2.0 * u - 1.0)).reshape(num, num_knots, control_dim)
    x_knots = np.linspace(0.0, horizon - 1, num_knots)
    t = np.arange(horizon, dtype=np.float64)
    out = np.empty((horizon, control_dim, num))
    for k in range(num):
        for i in range(control_dim):
            tck = interpolate.splrep(x_knots, values[k, :, i], k=1, s=smoothing)
            out[:, i, k] = interpolate.splev(t, tck)
    return out


@dataclasses.dataclass(frozen=True)
class HaltonSpline:
    """The authors' Halton-spline noise (see the module docstring)."""

    reuse: bool = True
    num_knots: int | None = None  # None: T // 2, the authors' choice
    smoothing: float = 0.5
    seed: int = 0

    def knot_count(self, horizon) -> int:
        return self.num_knots if self.num_knots is not None else max(2, horizon // 2)

    def validate(self, horizon, control_dim):
        _check_halton(self.reuse, self.seed)
        n = self.knot_count(horizon)
        if not (_is_int(n) and 2 <= n <= horizon):
            raise ValueError(f"halton_spline: num_knots must be an integer in [2, T] = [2, {horizon}], got {n!r}")
        if not (math.isfinite(self.smoothing) and self.smoothing >= 0):
            raise ValueError(f"halton_spline: smoothing must be >= 0, got {self.smoothing!r}")
        if horizon < 2:
            raise ValueError("halton_spline needs a horizon of at least 2 steps")

    def sample(self, key, horizon, control_dim, num):
        n = self.knot_count(horizon)
        if self.reuse:
            del key
            return jnp.asarray(_halton_spline_set(horizon, control_dim, num, n, float(self.smoothing), self.seed),
                               jnp.float32)
        points = jnp.asarray(_halton_points(n * control_dim, num, self.seed), jnp.float32)  # [N, n m]
        shift = jax.random.uniform(key, (n * control_dim,), jnp.float32)
        u = jnp.clip(jnp.mod(points + shift, 1.0), 1e-7, 1.0 - 1e-7)
        values = jax.scipy.special.ndtri(u).reshape(num, n, control_dim).transpose(1, 2, 0)  # [n, m, N]
        w = _interpolation_matrix(horizon, tuple(np.linspace(0.0, horizon - 1, n)), "linear", False)
        return _interpolate(w, values)

    def temporal_covariance(self, horizon, control_dim, num: int = 4096):
        """Estimated from ``num`` points of the set (the set is quasi-random: there is no closed form)."""
        z = np.asarray(self.sample(jax.random.key(0), horizon, control_dim, num), np.float64)
        return np.stack([np.cov(z[:, i, :]) for i in range(control_dim)])

    def temporal_precision(self, horizon, control_dim):
        return None  # deterministic quasi-random points: no density


def halton_spline(reuse: bool = True, *, num_knots: int | None = None, smoothing: float = 0.5,
                  seed: int = 0) -> HaltonSpline:
    """The authors' Halton-spline noise; ``reuse=True`` is their setting. ``seed``: a non-negative integer,
    the scrambling of the Halton points."""
    _check_halton(reuse, seed)
    try:
        smoothing = float(smoothing)
    except (TypeError, ValueError):
        raise ValueError(f"halton_spline: smoothing must be a number >= 0, got {smoothing!r}") from None
    return HaltonSpline(reuse, num_knots, smoothing, int(seed))


def _check_halton(reuse, seed) -> None:
    if not isinstance(reuse, (bool, np.bool_)):
        raise ValueError(f"halton_spline: reuse must be True or False, got {reuse!r}")
    if not (_is_int(seed) and seed >= 0):
        raise ValueError(f"halton_spline: seed must be a non-negative integer (it scrambles the Halton points), "
                         f"got {seed!r}")


def sample_noise(sampler, key, horizon: int, control_dim: int, num: int):
    """``sampler.sample`` with its output checked: [T, m, N], float (for the controller and tests)."""
    z = sampler.sample(key, horizon, control_dim, num)
    if tuple(z.shape) != (horizon, control_dim, num):
        raise ValueError(f"{type(sampler).__name__}.sample must return [T, m, N] = {(horizon, control_dim, num)}, "
                         f"got {tuple(z.shape)}")
    return z
