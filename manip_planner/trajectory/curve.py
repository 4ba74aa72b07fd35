"""Planned joint trajectories: support states queried anywhere by GP interpolation.

A :class:`Trajectory` holds the optimized support states ``x_i = [q_i; qd_i]`` at
strictly increasing times and evaluates the trajectory at any time in between with
the GP interpolation of METHOD.md section 4 (exact at the supports). A
:class:`SampledTrajectory` is its uniform sampling, e.g. at a controller's rate,
optionally with the manipulability at every sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional, Tuple, Union

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory.gp import check_qc, interpolation_coefficients
from manip_planner.validation import check_array

__all__ = ["Trajectory", "SampledTrajectory", "TIME_SLACK"]

#: Times this far (s) outside ``[t0, tN]`` are clamped instead of rejected.
TIME_SLACK = 1e-9

#: Largest number of samples :meth:`Trajectory.sample` will produce.
MAX_SAMPLES = 10_000_000


def _joint_names(value, n: int) -> tuple:
    try:
        names = tuple(value)
    except TypeError:
        raise InvalidInputError("joint_names", value, "must be a sequence of strings") from None
    if len(names) != n or not all(isinstance(s, str) for s in names):
        raise InvalidInputError("joint_names", value, f"expected {n} joint names (strings)")
    return names


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A continuous-time joint trajectory defined by GP support states.

    Attributes
    ----------
    times : np.ndarray
        Shape (N+1,): strictly increasing support times, s.
    states : np.ndarray
        Shape (N+1, 2n): support states ``[q_i; qd_i]``, rad and rad/s.
    qc : float or np.ndarray
        Power-spectral density of the prior, ``Q_c = qc I`` or ``diag(qc)`` with shape
        (n,), (rad/s^2)^2 s. Kept with the trajectory for reference; the interpolated
        mean does not depend on it.
    joint_names : tuple of str
        Length n, the order of the joints in ``q``.

    Raises
    ------
    InvalidInputError
        On construction, when shapes disagree, a value is not finite, fewer than two
        supports are given or the times are not strictly increasing.

    Notes
    -----
    Instances are immutable (arrays are read-only) and compare by identity.
    """

    times: np.ndarray
    states: np.ndarray
    qc: Union[float, np.ndarray]
    joint_names: tuple

    def __post_init__(self):
        times = check_array("times", self.times, 1, read_only=True)
        states = check_array("states", self.states, 2, read_only=True)
        if times.size < 2:
            raise InvalidInputError("times", self.times, "need at least two support times")
        if states.shape[0] != times.size:
            raise InvalidInputError("states", states.shape, f"expected {times.size} rows (one per support time)")
        if states.shape[1] < 2 or states.shape[1] % 2:
            raise InvalidInputError("states", states.shape, "rows must be [q; qd] of even length 2n >= 2")
        if not np.all(np.diff(times) > 0.0):
            raise InvalidInputError("times", self.times, "must be strictly increasing")
        n = states.shape[1] // 2
        qc = check_qc(self.qc, n)
        qc_value = float(qc[0]) if np.ndim(self.qc) == 0 or np.size(self.qc) == 1 else qc
        if isinstance(qc_value, np.ndarray):
            qc_value.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "qc", qc_value)
        object.__setattr__(self, "joint_names", _joint_names(self.joint_names, n))

    # ------------------------------------------------------------------ properties
    @property
    def n_dof(self) -> int:
        """Number of joints n."""
        return self.states.shape[1] // 2

    @property
    def n_support(self) -> int:
        """Number of support intervals N."""
        return self.times.size - 1

    @property
    def duration(self) -> float:
        """``tN - t0``, s."""
        return float(self.times[-1] - self.times[0])

    @property
    def positions(self) -> np.ndarray:
        """Support positions, shape (N+1, n), rad."""
        return self.states[:, : self.n_dof]

    @property
    def velocities(self) -> np.ndarray:
        """Support velocities, shape (N+1, n), rad/s."""
        return self.states[:, self.n_dof :]

    # ------------------------------------------------------------------ queries
    def state_at(self, t: float) -> Tuple[np.ndarray, np.ndarray]:
        """Position and velocity at time ``t`` (GP interpolation, exact at supports).

        Parameters
        ----------
        t : float
            Time, s, within ``[t0, tN]`` (up to :data:`TIME_SLACK`).

        Returns
        -------
        q, qd : np.ndarray
            Shape (n,) each, rad and rad/s.

        Raises
        ------
        InvalidInputError
            When ``t`` is not finite or outside the trajectory's time span.
        """
        if np.ndim(t) != 0:
            raise InvalidInputError("t", t, "must be a single time (s); use states_at for many")
        try:
            t_f = float(t)
        except (TypeError, ValueError):
            raise InvalidInputError("t", t, "must be a number (s)") from None
        Q, QD = self._evaluate("t", np.array([t_f]))
        return Q[0], QD[0]

    def states_at(self, ts) -> Tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at many times (vectorized :meth:`state_at`).

        Parameters
        ----------
        ts : array_like
            Shape (K,): times, s, each within ``[t0, tN]`` (up to :data:`TIME_SLACK`),
            in any order.

        Returns
        -------
        Q, QD : np.ndarray
            Shape (K, n) each, rad and rad/s.

        Raises
        ------
        InvalidInputError
            When a time is not finite or outside the trajectory's time span.
        """
        try:
            t = np.asarray(ts, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError("ts", ts, "must be a vector of times (s)") from None
        return self._evaluate("ts", t)

    def accelerations_at(self, ts) -> np.ndarray:
        """Accelerations of the GP mean at many times, shape (K, n), rad/s^2 (METHOD.md section 9).

        Within an interval the GP mean is a cubic, so its acceleration is linear in time;
        at a support time it is the acceleration of the interval that starts there (of
        the last interval at ``tN``).
        """
        try:
            t = np.asarray(ts, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError("ts", ts, "must be a vector of times (s)") from None
        return self._evaluate("ts", t, accelerations=True)[2]

    def _evaluate(self, field: str, t: np.ndarray, accelerations: bool = False):
        t0, tN = self.times[0], self.times[-1]
        if not np.all(np.isfinite(t)):
            raise InvalidInputError(field, t, "contains NaN or inf")
        if t.size and (t.min() < t0 - TIME_SLACK or t.max() > tN + TIME_SLACK):
            raise InvalidInputError(field, t if t.size > 1 else float(t[0]), f"must lie in [{t0}, {tN}] s")
        t = np.clip(t, t0, tN)
        n = self.n_dof
        idx = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.n_support - 1)
        t_i = self.times[idx]
        dt = self.times[idx + 1] - t_i
        lam, psi = interpolation_coefficients(t - t_i, dt)
        x_i = self.states[idx]
        x_j = self.states[idx + 1]
        q_i, qd_i = x_i[:, :n], x_i[:, n:]
        q_j, qd_j = x_j[:, :n], x_j[:, n:]
        Q = lam[:, 0, 0, None] * q_i + lam[:, 0, 1, None] * qd_i + psi[:, 0, 0, None] * q_j + psi[:, 0, 1, None] * qd_j
        QD = lam[:, 1, 0, None] * q_i + lam[:, 1, 1, None] * qd_i + psi[:, 1, 0, None] * q_j + psi[:, 1, 1, None] * qd_j
        if not accelerations:
            return Q, QD
        s = ((t - t_i) / dt)[:, None]
        h = dt[:, None]
        QDD = ((12 * s - 6) * (q_i - q_j) + (6 * s - 4) * h * qd_i + (6 * s - 2) * h * qd_j) / (h * h)
        return Q, QD, QDD

    def sample(self, dt: float, t_start: Optional[float] = None, knots: bool = False) -> SampledTrajectory:
        """Sample uniformly every ``dt`` from ``t_start`` and at the final time.

        Parameters
        ----------
        dt : float
            Sampling period, s (> 0).
        t_start : float, optional
            First sample time, s, in ``[t0, tN]``; default ``t0``.
        knots : bool
            Also sample the support times between the grid times (those farther than
            ``min(1e-9 s, 1e-6 dt)`` from every grid time). The GP mean is a cubic on
            each support interval, so with the knots the cubic Hermite curve a
            controller draws through the samples *is* the GP mean, its acceleration
            jumps included (METHOD.md section 11). When the support interval is a
            multiple of ``dt`` (e.g. T = 2 s, N = 10, dt = 0.01 s) no time is added.

        Returns
        -------
        SampledTrajectory
            Times ``t_start + k dt`` below ``tN``, then ``tN`` exactly; a grid time
            closer than ``min(1e-9 s, 1e-6 dt)`` to ``tN`` is replaced by ``tN`` so the
            times stay strictly increasing.

        Raises
        ------
        InvalidInputError
            When ``dt`` is not positive and finite, ``t_start`` is outside the time
            span, or more than ``MAX_SAMPLES`` samples would result.
        """
        try:
            dt_f = float(dt)
        except (TypeError, ValueError):
            raise InvalidInputError("dt", dt, "must be a number (s)") from None
        if not math.isfinite(dt_f) or dt_f <= 0.0:
            raise InvalidInputError("dt", dt, "must be finite and > 0 (s)")
        t0, tN = float(self.times[0]), float(self.times[-1])
        if t_start is None:
            start = t0
        else:
            try:
                start = float(t_start)
            except (TypeError, ValueError):
                raise InvalidInputError("t_start", t_start, "must be a number (s)") from None
            if not math.isfinite(start) or start < t0 - TIME_SLACK or start > tN + TIME_SLACK:
                raise InvalidInputError("t_start", t_start, f"must lie in [{t0}, {tN}] s")
            start = min(max(start, t0), tN)
        count = math.floor((tN - start) / dt_f) + 1
        if count > MAX_SAMPLES:
            raise InvalidInputError("dt", dt, f"would produce {count} samples (limit {MAX_SAMPLES})")
        grid = start + dt_f * np.arange(count)
        tol = min(1e-9, 1e-6 * dt_f)
        grid = grid[grid < tN - tol]
        times = np.append(grid, tN)
        if knots:
            inner = self.times[(self.times > start + tol) & (self.times < tN - tol)]
            near = np.abs(inner[:, None] - times[None, :]).min(axis=1) <= tol if inner.size else np.zeros(0, bool)
            times = np.sort(np.concatenate([times, inner[~near]]))
        Q, QD, QDD = self._evaluate("ts", times, accelerations=True)
        return SampledTrajectory(
            times=times, positions=Q, velocities=QD, joint_names=self.joint_names, accelerations=QDD
        )


@dataclass(frozen=True, eq=False)
class SampledTrajectory:
    """A trajectory sampled at discrete times.

    Attributes
    ----------
    times : np.ndarray
        Shape (K,): strictly increasing, s.
    positions : np.ndarray
        Shape (K, n), rad.
    velocities : np.ndarray
        Shape (K, n), rad/s.
    joint_names : tuple of str
        Length n.
    manipulability : np.ndarray or None
        Shape (K,): manipulability at each sample (dimensionless), if computed.
    accelerations : np.ndarray or None
        Shape (K, n): accelerations of the sampled curve, rad/s^2, if known
        (:meth:`Trajectory.sample` fills them from the GP mean).

    Raises
    ------
    InvalidInputError
        On construction, when shapes disagree, a value is not finite or the times are
        not strictly increasing.

    Notes
    -----
    Instances are immutable (arrays are read-only) and compare by identity.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    joint_names: tuple
    manipulability: Optional[np.ndarray] = None
    accelerations: Optional[np.ndarray] = None

    def __post_init__(self):
        times = check_array("times", self.times, 1, read_only=True)
        positions = check_array("positions", self.positions, 2, read_only=True)
        velocities = check_array("velocities", self.velocities, 2, read_only=True)
        if times.size < 1:
            raise InvalidInputError("times", self.times, "need at least one sample")
        if positions.shape[0] != times.size or positions.shape[1] < 1:
            raise InvalidInputError("positions", positions.shape, f"expected shape ({times.size}, n)")
        if velocities.shape != positions.shape:
            raise InvalidInputError("velocities", velocities.shape, f"expected shape {positions.shape}")
        if not np.all(np.diff(times) > 0.0):
            raise InvalidInputError("times", self.times, "must be strictly increasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "velocities", velocities)
        object.__setattr__(self, "joint_names", _joint_names(self.joint_names, positions.shape[1]))
        if self.manipulability is not None:
            m = check_array("manipulability", self.manipulability, 1, read_only=True)
            if m.size != times.size:
                raise InvalidInputError("manipulability", m.shape, f"expected {times.size} values")
            object.__setattr__(self, "manipulability", m)
        if self.accelerations is not None:
            a = check_array("accelerations", self.accelerations, 2, read_only=True)
            if a.shape != positions.shape:
                raise InvalidInputError("accelerations", a.shape, f"expected shape {positions.shape}")
            object.__setattr__(self, "accelerations", a)

    @property
    def n_dof(self) -> int:
        """Number of joints n."""
        return self.positions.shape[1]

    def __len__(self) -> int:
        return self.times.size

    def with_manipulability(self, values) -> SampledTrajectory:
        """A copy carrying ``values`` (shape (K,), dimensionless) as its manipulability."""
        return replace(self, manipulability=values)

    def max_speed(self) -> np.ndarray:
        """Largest absolute velocity of each joint over the samples, shape (n,), rad/s."""
        return np.max(np.abs(self.velocities), axis=0)
