r"""Piecewise cubic Hermite interpolation of joint waypoints (positions and velocities).

This is how a trajectory controller follows a ``JointTrajectory`` that carries positions
and velocities: between waypoints ``i`` and ``i + 1`` (times ``t_i < t_{i+1}``, step
``h = t_{i+1} - t_i``, normalized time ``s = (t - t_i) / h`` in [0, 1]) each joint follows
the cubic with the given end positions and end velocities,

.. math::

    q(s) = h_{00}(s)\,q_i + h_{10}(s)\,h\,\dot q_i + h_{01}(s)\,q_{i+1} + h_{11}(s)\,h\,\dot q_{i+1}

    h_{00} = 2s^3 - 3s^2 + 1,\quad h_{10} = s^3 - 2s^2 + s,\quad
    h_{01} = -2s^3 + 3s^2,\quad h_{11} = s^3 - s^2

and its derivative ``dq/dt = q'(s) / h``. Without velocities the curve is piecewise
linear (what a controller does with positions only). Before the first waypoint the
curve holds the first position, after the last one the last position, both at rest.

Pure numpy: used by the simulated arm (``manip_planner.ros.sim_arm``) and usable from
any script.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_array

__all__ = ["HermiteSpline"]


class HermiteSpline:
    """Piecewise cubic Hermite curve through joint waypoints.

    Parameters
    ----------
    times : array_like
        Shape (K,), strictly increasing waypoint times, s.
    positions : array_like
        Shape (K, n), waypoint positions, rad (or m).
    velocities : array_like, optional
        Shape (K, n), waypoint velocities, rad/s. ``None``: piecewise linear.

    Raises
    ------
    InvalidInputError
        When shapes disagree, a value is NaN or inf, or the times are not strictly
        increasing.

    Examples
    --------
    >>> spline = HermiteSpline([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]])
    >>> q, qd = spline.evaluate(0.5)
    >>> float(q[0]), float(qd[0])
    (0.5, 1.5)
    """

    def __init__(self, times, positions, velocities=None):
        t = check_array("times", times, 1)
        q = check_array("positions", positions, 2)
        if t.size < 1:
            raise InvalidInputError("times", times, "need at least one waypoint")
        if q.shape[0] != t.size or q.shape[1] < 1:
            raise InvalidInputError("positions", q.shape, f"expected shape ({t.size}, n) with n >= 1")
        if np.any(np.diff(t) <= 0.0):
            bad = int(np.argmax(np.diff(t) <= 0.0)) + 1
            raise InvalidInputError(
                "times", t.tolist(), f"must be strictly increasing (waypoint {bad}: {t[bad]} <= {t[bad - 1]})"
            )
        if velocities is None:
            qd = None
        else:
            qd = check_array("velocities", velocities, 2)
            if qd.shape != q.shape:
                raise InvalidInputError("velocities", qd.shape, f"expected shape {q.shape}")
        self._t = t
        self._q = q
        self._qd = qd
        for arr in (self._t, self._q, self._qd):
            if arr is not None:
                arr.setflags(write=False)

    # ------------------------------------------------------------------ accessors
    @property
    def times(self) -> np.ndarray:
        """Waypoint times, shape (K,), s."""
        return self._t

    @property
    def positions(self) -> np.ndarray:
        """Waypoint positions, shape (K, n), rad."""
        return self._q

    @property
    def velocities(self) -> Optional[np.ndarray]:
        """Waypoint velocities, shape (K, n), rad/s, or ``None`` (piecewise linear)."""
        return self._qd

    @property
    def n_dof(self) -> int:
        """Number of joints n."""
        return self._q.shape[1]

    @property
    def start_time(self) -> float:
        """Time of the first waypoint, s."""
        return float(self._t[0])

    @property
    def end_time(self) -> float:
        """Time of the last waypoint, s."""
        return float(self._t[-1])

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: float) -> Tuple[np.ndarray, np.ndarray]:
        """Position and velocity at time ``t``.

        Parameters
        ----------
        t : float
            Query time, s. Before the first waypoint: the first position, after the
            last: the last position, both at zero velocity.

        Returns
        -------
        q, qd : np.ndarray
            Shape (n,) each, rad and rad/s.
        """
        Q, QD = self.evaluate_many(np.array([float(t)]))
        return Q[0], QD[0]

    def evaluate_many(self, ts) -> Tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at the times ``ts`` (shape (M,), s): two (M, n) arrays."""
        ts = np.asarray(ts, dtype=float).reshape(-1)
        K, n = self._q.shape
        Q = np.empty((ts.size, n))
        QD = np.zeros((ts.size, n))
        before = ts < self._t[0]
        after = ts >= self._t[-1]
        inside = ~(before | after)
        Q[before] = self._q[0]
        Q[after] = self._q[-1]
        if not np.any(inside):
            return Q, QD
        t_in = ts[inside]
        idx = np.clip(np.searchsorted(self._t, t_in, side="right") - 1, 0, K - 2)
        h = (self._t[idx + 1] - self._t[idx])[:, None]
        s = ((t_in - self._t[idx])[:, None]) / h
        q0, q1 = self._q[idx], self._q[idx + 1]
        if self._qd is None:
            Q[inside] = q0 + s * (q1 - q0)
            QD[inside] = (q1 - q0) / h
            return Q, QD
        v0, v1 = self._qd[idx], self._qd[idx + 1]
        s2, s3 = s * s, s * s * s
        Q[inside] = (
            (2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * h * v1
        )
        QD[inside] = (
            (6 * s2 - 6 * s) * q0 / h + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * q1 / h + (3 * s2 - 2 * s) * v1
        )
        return Q, QD

    # ------------------------------------------------------------------ bounds
    def max_abs_velocity(self) -> np.ndarray:
        """Exact largest ``|dq/dt|`` of each joint over the whole curve, shape (n,), rad/s.

        Notes
        -----
        On a cubic segment ``dq/dt`` is a quadratic in ``s``; its extremes over [0, 1] lie
        at the ends or where ``d^2q/dt^2 = 0`` (linear in ``s``), so the bound is exact.
        """
        K, n = self._q.shape
        if K == 1:
            return np.zeros(n) if self._qd is None else np.abs(self._qd[0])
        h = np.diff(self._t)[:, None]
        dq = np.diff(self._q, axis=0)
        if self._qd is None:
            return np.max(np.abs(dq / h), axis=0)
        v0, v1 = self._qd[:-1], self._qd[1:]
        # dq/dt(s) = a s^2 + b s + v0 with a = 3(v0 + v1) - 6 dq/h, b = 6 dq/h - 4 v0 - 2 v1.
        a = 3.0 * (v0 + v1) - 6.0 * dq / h
        b = 6.0 * dq / h - 4.0 * v0 - 2.0 * v1
        best = np.maximum(np.abs(v0), np.abs(v1))
        with np.errstate(divide="ignore", invalid="ignore"):
            s_star = np.where(np.abs(a) > 1e-300, -b / (2.0 * a), -1.0)
        interior = (s_star > 0.0) & (s_star < 1.0)
        v_star = np.where(interior, a * s_star**2 + b * s_star + v0, 0.0)
        best = np.maximum(best, np.abs(v_star))
        return np.max(best, axis=0)

    def position_range(self) -> Tuple[np.ndarray, np.ndarray]:
        """Exact smallest and largest position of each joint over the curve.

        Returns
        -------
        lower, upper : np.ndarray
            Shape (n,) each, rad.

        Notes
        -----
        The extremes of a cubic segment lie at its ends or where ``dq/dt = 0`` (roots of
        the quadratic of :meth:`max_abs_velocity`).
        """
        lo = np.min(self._q, axis=0)
        hi = np.max(self._q, axis=0)
        K = self._q.shape[0]
        if K == 1 or self._qd is None:
            return lo, hi
        h = np.diff(self._t)[:, None]
        dq = np.diff(self._q, axis=0)
        v0, v1 = self._qd[:-1], self._qd[1:]
        a = 3.0 * (v0 + v1) - 6.0 * dq / h
        b = 6.0 * dq / h - 4.0 * v0 - 2.0 * v1
        c = v0
        q0, q1 = self._q[:-1], self._q[1:]
        disc = b * b - 4.0 * a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
            quad = np.abs(a) > 1e-300
            r1 = np.where(quad, (-b + sq) / (2.0 * a), np.where(np.abs(b) > 1e-300, -c / b, np.nan))
            r2 = np.where(quad, (-b - sq) / (2.0 * a), np.nan)
        for s in (r1, r2):
            ok = np.isfinite(s) & (s > 0.0) & (s < 1.0)
            s_c = np.where(ok, s, 0.0)
            s2, s3 = s_c * s_c, s_c * s_c * s_c
            q = (2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s_c) * h * v0 + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * h * v1
            lo = np.minimum(lo, np.min(np.where(ok, q, np.inf), axis=0))
            hi = np.maximum(hi, np.max(np.where(ok, q, -np.inf), axis=0))
        return lo, hi

    def shifted(self, dt: float) -> HermiteSpline:
        """The same curve delayed by ``dt`` seconds."""
        return HermiteSpline(self._t + float(dt), self._q, self._qd)

    def __repr__(self) -> str:
        kind = "linear" if self._qd is None else "cubic"
        return (
            f"HermiteSpline({kind}, n_dof={self.n_dof}, waypoints={self._t.size}, "
            f"t=[{self.start_time:g}, {self.end_time:g}] s)"
        )
