"""The controller's configuration: static, immutable, validated when it is built.

Everything a step needs that does not change between steps is derived here once and cached on the
frozen instance: the [m, m] covariances, the bounds, the noise factor L, and the weighting's
control-cost term (``Weighting.bind``). The instance hashes by identity (a static jit argument).

Notation (used in every docstring of ``biased_mppi.core``):
  T  horizon (number of inputs in a plan)      K  total samples per step
  J  ancillary controllers (one sample each)   n  state dimension      m  input dimension
  Sigma_s  sampling covariance [m, m]          Sigma  natural covariance (classic weighting only)
  lambda   temperature                         eta  weight normaliser, sum_k exp(-(S_k - min S)/lambda)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import jax
import numpy as np

from biased_mppi.core.filters import PlanFilter
from biased_mppi.core.samplers import Sampler, White
from biased_mppi.core.stepping import check_conforms
from biased_mppi.core.temperature import FixedTemperature, TemperatureRule
from biased_mppi.core.weighting import WEIGHTINGS, ControlCost, Weighting

__all__ = ["MPPIConfig", "Weighting", "ShiftFill"]

ShiftFill = Literal["repeat", "zero"]

_SCALE_MARGIN = 1e6
"""How far below the dtype's largest number the noise scale must stay: room for ~6-sigma draws, the plan
added to them and sums over the horizon."""


def _as_cov(value, m: int, what: str) -> np.ndarray:
    """A scalar, [m] diagonal or [m, m] covariance as a validated [m, m] float64 matrix."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        cov = np.eye(m) * float(arr)
    elif arr.shape == (m,):
        cov = np.diag(arr)
    elif arr.shape == (m, m):
        cov = arr
    else:
        raise ValueError(
            f"{what} must be a scalar, a length-{m} diagonal or an {m}x{m} matrix "
            f"(control_dim={m}); got shape {arr.shape}"
        )
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{what} contains NaN or inf")
    if not np.allclose(cov, cov.T, atol=1e-12 * max(1.0, np.abs(cov).max())):
        raise ValueError(f"{what} must be symmetric")
    eig = np.linalg.eigvalsh(cov)
    if eig.min() <= 0:
        raise ValueError(
            f"{what} must be positive definite (every variance > 0); smallest eigenvalue is {eig.min():.3g}"
        )
    return cov


def _as_bound(value, m: int, fill: float, what: str) -> np.ndarray:
    if value is None:
        return np.full(m, fill)
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise ValueError(f"{what} must be a scalar or have shape ({m},) (control_dim={m}); got {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{what} contains NaN")
    return arr


@dataclasses.dataclass(frozen=True)
class MPPIConfig:
    """Static settings of one controller. Everything here fixes shapes or branches, so changing it
    recompiles; the temperature and the plan live in the state instead.

    Attributes:
      horizon: T, inputs per plan.
      num_samples: K, all samples per step, ancillary ones included (K >= J + 1).
      state_dim: n.   control_dim: m.
      noise_cov: Sigma_s, the sampling covariance: scalar, [m] diagonal or [m, m].
      lower, upper: input bounds, scalars or [m] (None: unbounded). Samples are clipped to them before
        the rollout, and the clipped sequences are averaged.
      temperature: the initial lambda (> 0).
      temperature_rule: ``FixedTemperature()``, ``EtaBand(eta_min, eta_max, ...)`` or any object with
        the ``TemperatureRule`` methods (``core.temperature``).
      weighting: ``"biased"`` (paper: w ~ exp(-S/lambda), no importance term, right for any mix of
        proposals), ``"classic"`` (information-theoretic MPPI, see ``core.weighting``), or any object
        with the ``Weighting`` attributes. A name is replaced by its built-in object, which still
        equals the name (``config.weighting == "classic"``); ``weighting_name`` is the name as a str.
      natural_cov: Sigma for ``"classic"``; None means Sigma = Sigma_s.
      shift_fill: how the plan's last input is filled after the one-step shift: ``"repeat"`` the last
        input, ``"zero"`` (zeros clipped into the bounds), or a length-m value.
      include_plan: the un-perturbed shifted plan is one of the K samples (sample J).
      sampler: how the Gaussian perturbations are drawn (``core.samplers``): ``white()`` (default,
        ``white("jax")`` for ``jax.random.normal``), ``knots(5)``, ``coloured(beta)``,
        ``halton_spline()``, or any object with the ``Sampler`` methods.
      plan_filter: optional smoothing of each new plan (``core.filters.SavitzkyGolay(9, 2)``, or any object
        with the ``PlanFilter`` methods), applied before the first input is taken; the filtered plan is
        clipped to the bounds again.
      dtype: ``"float32"`` (default) or ``"float64"`` (needs ``jax_enable_x64``).
      record_samples: also return every sampled input sequence and state rollout in the step info
        ([K, T, m] and [K, T + 1, n]); off by default, they are large.
      plan_states: roll the new plan out once more and return its state trajectory [T + 1, n].
    """

    horizon: int
    num_samples: int
    state_dim: int
    control_dim: int
    noise_cov: float | tuple | np.ndarray = 1.0
    lower: float | tuple | np.ndarray | None = None
    upper: float | tuple | np.ndarray | None = None
    temperature: float = 0.1
    temperature_rule: TemperatureRule = dataclasses.field(default_factory=FixedTemperature)
    weighting: Literal["biased", "classic"] | Weighting = "biased"
    natural_cov: float | tuple | np.ndarray | None = None
    shift_fill: ShiftFill | tuple | np.ndarray = "repeat"
    include_plan: bool = True
    sampler: Sampler = dataclasses.field(default_factory=White)
    plan_filter: PlanFilter | None = None
    dtype: Literal["float32", "float64"] = "float32"
    record_samples: bool = False
    plan_states: bool = True

    def __post_init__(self):
        for name in ("horizon", "num_samples", "state_dim", "control_dim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"MPPIConfig.{name} must be a positive integer, got {v!r}")
        m = int(self.control_dim)
        cov = _as_cov(self.noise_cov, m, "noise_cov (Sigma_s)")
        nat = cov if self.natural_cov is None else _as_cov(self.natural_cov, m, "natural_cov (Sigma)")
        lo = _as_bound(self.lower, m, -np.inf, "lower")
        hi = _as_bound(self.upper, m, np.inf, "upper")
        if np.any(lo > hi):
            i = int(np.argmax(lo > hi))
            raise ValueError(f"lower bound {lo[i]} is above upper bound {hi[i]} for input {i}; swap them")
        if not (isinstance(self.temperature, (int, float)) and math.isfinite(self.temperature)
                and self.temperature > 0):
            raise ValueError(f"temperature (lambda) must be a finite number > 0, got {self.temperature!r}")
        rule = self.temperature_rule
        check_conforms(rule, TemperatureRule, "temperature_rule",
                       "e.g. FixedTemperature() or EtaBand(eta_min, eta_max)")
        rule.validate()
        weighting = self.weighting
        if isinstance(weighting, str):
            if weighting not in WEIGHTINGS:
                raise ValueError(f"weighting must be one of {sorted(WEIGHTINGS)} or a Weighting object "
                                 f"(name, bind(config)), got {weighting!r}")
            weighting = WEIGHTINGS[weighting]
        else:
            check_conforms(weighting, Weighting, "weighting", "or use 'biased' or 'classic'")
        object.__setattr__(self, "weighting", weighting)
        if isinstance(self.shift_fill, str):
            if self.shift_fill not in ("repeat", "zero"):
                raise ValueError(f"shift_fill must be 'repeat', 'zero' or a length-{m} value, got {self.shift_fill!r}")
            fill = None
        else:
            fill = _as_bound(self.shift_fill, m, 0.0, "shift_fill")
            if not np.all(np.isfinite(fill)):
                raise ValueError("shift_fill must be finite")
        sampler = self.sampler
        if isinstance(sampler, str):
            raise ValueError(
                f"sampler must be a sampler object, got the string {sampler!r}: use biased_mppi.core.samplers, "
                "e.g. sampler=white('jax') or sampler=knots(5)"
            )
        check_conforms(sampler, Sampler, "sampler", "e.g. white(), knots(5) or coloured(1.0)")
        sampler.validate(int(self.horizon), m)
        if self.plan_filter is not None:
            check_conforms(self.plan_filter, PlanFilter, "plan_filter", "e.g. SavitzkyGolay(9, 2)")
            self.plan_filter.validate(int(self.horizon))
        low, high = getattr(rule, "min_temperature", None), getattr(rule, "max_temperature", None)
        if low is not None and high is not None and not (low <= self.temperature <= high):
            raise ValueError(
                f"temperature (lambda_0 = {self.temperature}) is outside the temperature rule's clip range "
                f"[{low}, {high}]; choose lambda_0 inside it or widen the range"
            )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}")
        if self.dtype == "float64" and not jax.config.jax_enable_x64:
            raise ValueError(
                "dtype='float64' needs 64-bit JAX: call jax.config.update('jax_enable_x64', True) first"
            )
        scale = math.sqrt(float(np.linalg.eigvalsh(cov).max()))
        if scale * _SCALE_MARGIN > float(np.finfo(self.dtype).max):
            raise ValueError(
                f"noise_cov (Sigma_s) is too large for {self.dtype}: its scale sqrt(largest eigenvalue) = {scale:.3g} "
                f"leaves no room below the dtype's largest number ({float(np.finfo(self.dtype).max):.3g}, margin "
                f"{_SCALE_MARGIN:g}), so the samples would overflow and every step fall back: use a smaller noise_cov "
                "(the bounds already limit the inputs)" + (" or dtype='float64'" if self.dtype == "float32" else "")
            )
        # Derived arrays, cached on the frozen instance (float64 NumPy; cast when used).
        object.__setattr__(self, "_sampling_cov", cov)
        object.__setattr__(self, "_natural_cov", nat)
        object.__setattr__(self, "_lower", lo)
        object.__setattr__(self, "_upper", hi)
        object.__setattr__(self, "_fill", fill)
        diagonal = np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
        object.__setattr__(self, "_noise_factor", np.sqrt(np.diag(cov)) if diagonal else np.linalg.cholesky(cov))
        # Last: a weighting's bind may read every derived array above.
        object.__setattr__(self, "_control_cost", weighting.bind(self))

    # Hashing by identity keeps the config usable as a static jit argument despite array fields.
    __hash__ = object.__hash__

    def __eq__(self, other):
        return self is other

    @property
    def sampling_cov(self) -> np.ndarray:
        """Sigma_s as [m, m]."""
        return self._sampling_cov

    @property
    def natural_cov_matrix(self) -> np.ndarray:
        """Sigma as [m, m] (equals Sigma_s unless natural_cov was given)."""
        return self._natural_cov

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower [m], upper [m]); -inf / +inf where unbounded."""
        return self._lower, self._upper

    @property
    def noise_factor(self) -> np.ndarray:
        """L with Sigma_s = L L': the square roots of the diagonal [m] when Sigma_s is diagonal, else the
        Cholesky factor [m, m] (float64)."""
        return self._noise_factor

    @property
    def weighting_name(self) -> str:
        """The weighting's name ("biased", "classic", or a custom weighting's ``name``)."""
        return self.weighting.name

    @property
    def control_cost(self) -> ControlCost | None:
        """The weighting's control-cost term bound to this config (``Weighting.bind``):
        ``control_cost(plan [T, m], samples [T, m, N], temperature []) -> [N]``, or None (no term)."""
        return self._control_cost

    @property
    def temporal_precision(self) -> np.ndarray | None:
        """The sampler's temporal precision [m, T, T] used by the classic weighting, in the config's dtype
        (None: white noise, or another weighting)."""
        return getattr(self._control_cost, "temporal_precision", None)

    @property
    def fill_value(self) -> np.ndarray | None:
        """The constant shift fill [m], or None for 'repeat' / 'zero'."""
        return self._fill
