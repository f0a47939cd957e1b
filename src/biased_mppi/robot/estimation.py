"""State estimation from poses alone, as the paper did with motion capture: velocities from successive
poses.

``VelocityEstimator`` keeps the poses of the last ``window`` seconds and returns their least-squares
slope (a straight line fitted through them over time): with pose noise of standard deviation sigma
and N evenly spaced poses over a window W, the slope's standard deviation is about
sigma sqrt(12 / N) / W, against sigma sqrt(2) / dt for the difference of the last two. A longer window
is smoother and lags more (a velocity step shows fully after one window). Angles (the yaw) are
unwrapped before the fit.

Conventions: times in seconds (any origin, increasing); a pose is [d] (e.g. [x, y] or [x, y, yaw]);
``angular`` says which components are angles. NumPy only (no JAX: it runs on the host per message).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

__all__ = ["VelocityEstimator"]


class VelocityEstimator:
    """Velocity [d] of a pose [d] from its recent history (module docstring).

    Args:
      window: seconds of history in the fit (> 0).
      angular: indices of the components that are angles (unwrapped before the fit).
      min_poses: poses needed before a velocity is given (>= 2); fewer give zero velocity.
    """

    def __init__(self, window: float = 0.1, angular: Sequence[int] = (), min_poses: int = 2):
        if not (window > 0):
            raise ValueError(f"window must be positive seconds, got {window!r}")
        if min_poses < 2:
            raise ValueError(f"min_poses must be at least 2 (a slope needs two poses), got {min_poses}")
        self.window, self.angular, self.min_poses = float(window), tuple(int(i) for i in angular), int(min_poses)
        self._times: deque = deque()
        self._poses: deque = deque()

    def reset(self) -> None:
        self._times.clear()
        self._poses.clear()

    def update(self, t: float, pose) -> np.ndarray:
        """Add the pose [d] measured at time t; returns the pose with its angles unwrapped against the
        previous one. A pose at a time not after the last one restarts the history (a clock reset, a
        restarted publisher)."""
        pose = np.asarray(pose, np.float64).reshape(-1)
        if self._times and not (t > self._times[-1]):
            self.reset()
        if self._poses and self.angular:
            last = self._poses[-1]
            pose = pose.copy()
            for i in self.angular:
                pose[i] = last[i] + (pose[i] - last[i] + np.pi) % (2 * np.pi) - np.pi
        self._times.append(float(t))
        self._poses.append(pose)
        while len(self._times) > self.min_poses and self._times[-1] - self._times[0] > self.window:
            self._times.popleft()
            self._poses.popleft()
        return pose

    @property
    def count(self) -> int:
        """Poses in the window."""
        return len(self._times)

    def velocity(self) -> np.ndarray:
        """The least-squares slope of the poses in the window [d per second] (zeros with too few)."""
        if len(self._times) < self.min_poses:
            return np.zeros_like(self._poses[-1]) if self._poses else np.zeros(0)
        t = np.asarray(self._times)
        t = t - t.mean()
        p = np.stack(self._poses)
        return (t @ (p - p.mean(axis=0))) / (t @ t)
