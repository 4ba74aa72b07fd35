r"""The one joint-limit check of the package: planner, node and simulated arm use it (METHOD.md section 11).

A trajectory is executable when neither its points nor the curve a controller follows
between them leave a position, velocity or acceleration limit. Between two points
``(t_k, q_k, qd_k)`` and ``(t_{k+1}, q_{k+1}, qd_{k+1})``, ``h = t_{k+1} - t_k``, a
trajectory controller given positions and velocities follows the cubic Hermite curve
(:mod:`manip_planner.trajectory.hermite`); in the normalized time ``s = (t - t_k)/h`` in [0, 1]::

    q(s)   = a s^3 + b s^2 + c s + d
    a = 2 q_k + h qd_k - 2 q_{k+1} + h qd_{k+1},   b = -3 q_k - 2 h qd_k + 3 q_{k+1} - h qd_{k+1}
    c = h qd_k,                                     d = q_k
    qd(s)  = (3 a s^2 + 2 b s + c) / h
    qdd(s) = (6 a s + 2 b) / h^2

so each segment's extreme position is at its ends or at a root of ``qd(s) = 0`` in
(0, 1), its extreme velocity at its ends or at ``s* = -b / (3a)``, and its extreme
acceleration at one of its ends (``qdd`` is linear in s). :func:`check_limits` checks
all of these exactly, joint by joint, so nothing between two samples escapes it, however
short the segment (a 2-point plan over 1 ms implying 1554 rad/s fails here).

The planner's continuous trajectory (the constant-velocity GP mean) *is* the cubic
Hermite curve through its support states (METHOD.md section 4), so
:func:`check_trajectory_limits` checks it exactly with the same routine on the
supports.

What a controller receives is not exactly the samples: :func:`executable_points` turns a
sampled trajectory into the points of a ``JointTrajectory`` (times rounded to the
nanosecond from 0, a too-short last interval merged, numerically-zero final velocities
written as 0), and :func:`check_executable` checks the samples and those very points, so
that a message built from them (array by array, nothing recomputed) carries exactly what
was checked. The planning worker runs it; the node only converts the arrays.

Limits checked are the scaled ones, ``JointLimits.max_velocity`` and
``JointLimits.max_acceleration`` (scaling 1.0 gives the hardware limits); an infinite
limit is not checked. Tolerance: :data:`LIMIT_TOLERANCE`, absolute in rad for
positions, relative for velocities and accelerations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_array

__all__ = [
    "LIMIT_TOLERANCE",
    "LimitViolation",
    "check_limits",
    "check_trajectory_limits",
    "KINDS",
    "ExecutablePoints",
    "ExecutableCheck",
    "executable_points",
    "check_executable",
    "check_samples",
    "same_limits",
    "DEFAULT_FINAL_VELOCITY_TOL",
    "FINAL_VELOCITY_ZERO",
]

#: Slack of the check: rad for positions; a fraction of the limit for velocities and
#: accelerations.
LIMIT_TOLERANCE = 1e-6

#: Kinds of limit, in the order they are reported when several are violated.
KINDS = ("position", "velocity", "acceleration")

#: Largest final speed (rad/s) that :func:`executable_points` rounds to exactly zero; a
#: trajectory ending faster than this is not "at rest" and is rejected.
DEFAULT_FINAL_VELOCITY_TOL = 1e-2
#: Final velocities below this are written as exactly 0 (numerical rest), rad/s.
FINAL_VELOCITY_ZERO = 1e-4

_UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2"}


@dataclass(frozen=True)
class LimitViolation:
    """The worst violation of one kind of limit.

    Attributes
    ----------
    joint : str
        Joint name.
    kind : str
        ``"position"``, ``"velocity"`` or ``"acceleration"``.
    value : float
        The offending value (rad, rad/s or rad/s^2; signed).
    limit : float
        The bound it crosses (the lower or upper position limit; the signed speed or
        acceleration limit on the side of ``value``).
    time_s : float
        When, s (on the curve between points when the worst value lies there).
    """

    joint: str
    kind: str
    value: float
    limit: float
    time_s: float

    @property
    def message(self) -> str:
        """One line naming joint, time, value and limit."""
        unit = _UNITS.get(self.kind, "")
        if self.kind == "position":
            side = "above its upper" if self.value > self.limit else "below its lower"
            return (
                f"joint {self.joint!r} position {self.value:.4f} {unit} at t = {self.time_s:.4f} s is "
                f"{side} limit {self.limit:.4f} {unit}"
            )
        return (
            f"joint {self.joint!r} {self.kind} {abs(self.value):.4g} {unit} at t = {self.time_s:.4f} s is "
            f"above its limit {abs(self.limit):.4g} {unit}"
        )

    def __str__(self) -> str:
        return self.message


def _segment_coefficients(times, Q, QD):
    h = np.diff(times)[:, None]
    q0, q1, v0, v1 = Q[:-1], Q[1:], QD[:-1], QD[1:]
    a = 2.0 * q0 + h * v0 - 2.0 * q1 + h * v1
    b = -3.0 * q0 - 2.0 * h * v0 + 3.0 * q1 - h * v1
    c = h * v0
    return h, a, b, c, q0


def _cubic(a, b, c, d, s):
    return ((a * s + b) * s + c) * s + d


def _position_candidates(times, Q, QD):
    """Values and times of the extreme positions of every segment, shape (K, n) each, plus the points."""
    vals, ts = [Q], [np.broadcast_to(times[:, None], Q.shape)]
    if times.size < 2:
        return vals, ts
    h, a, b, c, d = _segment_coefficients(times, Q, QD)
    A, B, C = 3.0 * a, 2.0 * b, c
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4.0 * A * C
        sq = np.sqrt(np.maximum(disc, 0.0))
        quad = np.abs(A) > 1e-14 * (np.abs(B) + np.abs(C) + 1e-300)
        r1 = np.where(quad, (-B + sq) / (2.0 * A), np.where(B != 0, -C / B, -1.0))
        r2 = np.where(quad, (-B - sq) / (2.0 * A), -1.0)
        ok_disc = disc >= 0.0
    for r in (r1, r2):
        inside = ok_disc & np.isfinite(r) & (r > 0.0) & (r < 1.0)
        s = np.where(inside, r, 0.0)
        vals.append(np.where(inside, _cubic(a, b, c, d, s), d))
        ts.append(times[:-1, None] + s * h)
    return vals, ts


def _velocity_candidates(times, Q, QD):
    vals, ts = [QD], [np.broadcast_to(times[:, None], QD.shape)]
    if times.size < 2:
        return vals, ts
    h, a, b, c, _ = _segment_coefficients(times, Q, QD)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(a != 0.0, -b / (3.0 * a), -1.0)
    inside = np.isfinite(s) & (s > 0.0) & (s < 1.0)
    s = np.where(inside, s, 0.0)
    vals.append(np.where(inside, (3.0 * a * s * s + 2.0 * b * s + c) / h, QD[:-1]))
    ts.append(times[:-1, None] + s * h)
    return vals, ts


def _acceleration_candidates(times, Q, QD, QDD):
    vals, ts = [], []
    if QDD is not None:
        vals.append(QDD)
        ts.append(np.broadcast_to(times[:, None], QDD.shape))
    if times.size >= 2:
        h, a, b, _, _ = _segment_coefficients(times, Q, QD)
        vals += [2.0 * b / (h * h), (6.0 * a + 2.0 * b) / (h * h)]
        ts += [np.broadcast_to(times[:-1, None], a.shape), np.broadcast_to(times[1:, None], a.shape)]
    return vals, ts


def _worst_symmetric(vals, ts, limit, tolerance):
    """Worst relative excess of |value| over a symmetric limit (inf = unchecked)."""
    best = None
    finite = np.isfinite(limit)
    if not np.any(finite):
        return None
    lim = np.where(finite, limit, 1.0)
    for v, t in zip(vals, ts):
        ratio = np.where(finite[None, :], np.abs(v) / lim[None, :], 0.0)
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if ratio[k, j] > 1.0 + tolerance and (best is None or ratio[k, j] > best[0]):
            best = (float(ratio[k, j]), float(v[k, j]), float(np.copysign(limit[j], v[k, j])), float(t[k, j]), int(j))
    return best


def check_limits(
    limits,
    joint_names: Sequence[str],
    times,
    positions,
    velocities,
    accelerations=None,
    tolerance: float = LIMIT_TOLERANCE,
) -> Optional[LimitViolation]:
    """The worst limit violation of sampled points and of the cubic Hermite curve between them.

    Parameters
    ----------
    limits : JointLimits
        Position limits, and the scaled velocity and acceleration limits
        (``max_velocity``, ``max_acceleration``) that are checked.
    joint_names : sequence of str
        Length n, names used in the report.
    times : array_like
        Shape (K,), strictly increasing, s (K >= 1).
    positions, velocities : array_like
        Shape (K, n), rad and rad/s.
    accelerations : array_like, optional
        Shape (K, n), rad/s^2: the points' own accelerations (e.g. published ones),
        checked in addition to the curve's.
    tolerance : float
        See :data:`LIMIT_TOLERANCE`.

    Returns
    -------
    LimitViolation or None
        None when everything is within the limits; else the worst violation of the
        first kind violated in the order of :data:`KINDS`.

    Raises
    ------
    InvalidInputError
        On shapes that disagree, NaN or inf, or times not strictly increasing.
    """
    t = check_array("times", times, 1)
    Q = check_array("positions", positions, 2)
    QD = check_array("velocities", velocities, 2)
    n = Q.shape[1]
    if t.size < 1 or Q.shape[0] != t.size or QD.shape != Q.shape:
        raise InvalidInputError("positions", Q.shape, f"expected shape ({t.size}, n) like velocities {QD.shape}")
    if not np.all(np.diff(t) > 0.0):
        raise InvalidInputError("times", t.tolist()[:10], "must be strictly increasing")
    QDD = None
    if accelerations is not None:
        QDD = check_array("accelerations", accelerations, 2)
        if QDD.shape != Q.shape:
            raise InvalidInputError("accelerations", QDD.shape, f"expected shape {Q.shape}")
    names = tuple(joint_names)
    if len(names) != n or limits.lower.size != n:
        raise InvalidInputError("joint_names", names, f"expected {n} names matching limits of {limits.lower.size}")
    # positions
    vals, ts = _position_candidates(t, Q, QD)
    best = None
    for v, tt in zip(vals, ts):
        excess = np.maximum(limits.lower[None, :] - v, v - limits.upper[None, :])
        k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        if excess[k, j] > tolerance and (best is None or excess[k, j] > best[0]):
            bound = limits.upper[j] if v[k, j] > limits.upper[j] else limits.lower[j]
            best = (float(excess[k, j]), float(v[k, j]), float(bound), float(tt[k, j]), int(j))
    if best is not None:
        return LimitViolation(names[best[4]], "position", best[1], best[2], best[3])
    vals, ts = _velocity_candidates(t, Q, QD)
    best = _worst_symmetric(vals, ts, np.asarray(limits.max_velocity, dtype=float), tolerance)
    if best is not None:
        return LimitViolation(names[best[4]], "velocity", best[1], best[2], best[3])
    vals, ts = _acceleration_candidates(t, Q, QD, QDD)
    if vals:
        best = _worst_symmetric(vals, ts, np.asarray(limits.max_acceleration, dtype=float), tolerance)
        if best is not None:
            return LimitViolation(names[best[4]], "acceleration", best[1], best[2], best[3])
    return None


def check_trajectory_limits(trajectory, limits, tolerance: float = LIMIT_TOLERANCE) -> Optional[LimitViolation]:
    """The worst limit violation of the continuous GP trajectory (exact, METHOD.md section 11).

    Parameters
    ----------
    trajectory : Trajectory
        Support states; between them the GP mean is the cubic Hermite curve of the
        supports, so this is :func:`check_limits` on the supports.
    limits : JointLimits

    Returns
    -------
    LimitViolation or None
    """
    return check_limits(
        limits,
        trajectory.joint_names,
        trajectory.times,
        trajectory.positions,
        trajectory.velocities,
        tolerance=tolerance,
    )


# ---------------------------------------------------------------------- what the controller receives
@dataclass(frozen=True)
class ExecutablePoints:
    """The points of a ``JointTrajectory`` for a trajectory controller, as arrays.

    Attributes
    ----------
    joint_names : tuple of str
        Length n, unique.
    time_ns : np.ndarray
        Shape (K,), int64: ``time_from_start`` of each point, ns, 0 first, strictly increasing.
    positions, velocities : np.ndarray
        Shape (K, n), rad and rad/s: exactly the values the message carries.
    """

    joint_names: tuple
    time_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """``time_from_start`` in s, computed as a reader of the message does (``sec + nanosec * 1e-9``)."""
        sec, nanosec = np.divmod(self.time_ns, 1_000_000_000)
        return sec.astype(float) + nanosec.astype(float) * 1e-9


@dataclass(frozen=True)
class ExecutableCheck:
    """The outcome of :func:`check_executable`.

    Attributes
    ----------
    points : ExecutablePoints or None
        What to send (None when the samples cannot be turned into points, see ``problem``).
    problem : str
        Why the points must not be sent ("" = they may): a limit violation of the samples
        or of the points (joint, kind, value, limit, time) or a conversion error.
    limits : JointLimits or None
        The limits checked (None = not checked: points for inspection only).
    """

    points: Optional[ExecutablePoints]
    problem: str
    limits: Any = None

    @property
    def ok(self) -> bool:
        """True when the points were checked and may be sent."""
        return self.points is not None and self.limits is not None and not self.problem


def executable_points(sampled, final_velocity_tol: Optional[float] = DEFAULT_FINAL_VELOCITY_TOL) -> ExecutablePoints:
    """The points a controller is sent for ``sampled`` (see the module docstring).

    Parameters
    ----------
    sampled : SampledTrajectory or duck-typed equivalent
        ``times`` (K,) s, ``positions`` (K, n) rad, ``velocities`` (K, n) rad/s,
        ``joint_names`` (n,).
    final_velocity_tol : float or None
        When a velocity of the last point exceeds this (rad/s) the trajectory does not
        end at rest and is rejected; ``None``: no check. Final velocities below
        :data:`FINAL_VELOCITY_ZERO` become exactly 0; larger ones (a plan braking at its
        acceleration limits up to the end) are kept, so that the controller's curve stays
        the planned one. A last interval shorter than half the one before it is merged
        into that one (the sample before the end is dropped): a zero end velocity over a
        tiny interval would give the controller's cubic a large acceleration there.

    Returns
    -------
    ExecutablePoints

    Raises
    ------
    InvalidInputError
        For missing attributes, shapes that disagree, NaN / inf, times that are not
        strictly increasing (also after rounding to nanoseconds), empty or repeated joint
        names, or a final speed above ``final_velocity_tol``.
    """
    for attr in ("times", "positions", "velocities", "joint_names"):
        if not hasattr(sampled, attr):
            raise InvalidInputError("trajectory", type(sampled).__name__, f"has no attribute {attr!r}")
    times = check_array("trajectory.times", sampled.times, 1)
    positions = check_array("trajectory.positions", sampled.positions, 2)
    velocities = check_array("trajectory.velocities", sampled.velocities, 2)
    names = tuple(str(n) for n in sampled.joint_names)
    K = times.size
    if K < 1:
        raise InvalidInputError("trajectory.times", times.tolist(), "need at least one sample")
    if positions.shape[0] != K or positions.shape[1] != len(names):
        raise InvalidInputError(
            "trajectory.positions", positions.shape, f"expected shape ({K}, {len(names)}) (samples, joint_names)"
        )
    if velocities.shape != positions.shape:
        raise InvalidInputError("trajectory.velocities", velocities.shape, f"expected shape {positions.shape}")
    if not names:
        raise InvalidInputError("trajectory.joint_names", list(names), "no joints")
    if len(set(names)) != len(names):
        raise InvalidInputError("trajectory.joint_names", list(names), "joint names must be unique")
    rel_ns = np.round((times - times[0]) * 1e9).astype(np.int64)
    if np.any(np.diff(rel_ns) <= 0):
        k = int(np.argmax(np.diff(rel_ns) <= 0)) + 1
        raise InvalidInputError(
            "trajectory.times", times.tolist(), f"must be strictly increasing by at least 1 ns (sample {k})"
        )
    if K >= 3 and (times[-1] - times[-2]) < 0.5 * (times[-2] - times[-3]):
        keep = np.r_[0 : K - 2, K - 1]
        positions, velocities, rel_ns = positions[keep], velocities[keep], rel_ns[keep]
    final = velocities[-1]
    if final_velocity_tol is not None and np.max(np.abs(final)) > float(final_velocity_tol):
        raise InvalidInputError(
            "trajectory.velocities[-1]",
            final.tolist(),
            f"the trajectory does not end at rest (|qd| > {final_velocity_tol} rad/s)",
        )
    velocities[-1] = np.where(np.abs(final) < FINAL_VELOCITY_ZERO, 0.0, final)
    for arr in (rel_ns, positions, velocities):
        arr.setflags(write=False)
    return ExecutablePoints(names, rel_ns, positions, velocities)


def check_samples(sampled, limits) -> Optional[LimitViolation]:
    """:func:`check_limits` on a sampled trajectory (its accelerations too, when it has them).

    ``limits`` is a :class:`~manip_planner.kinematics.robot_model.JointLimits`.

    ``sampled`` has ``joint_names``, ``times`` (K,) s, ``positions`` and ``velocities`` (K, n)
    rad and rad/s, and optionally ``accelerations`` (K, n) rad/s^2.
    """
    return check_limits(
        limits,
        list(sampled.joint_names),
        sampled.times,
        sampled.positions,
        sampled.velocities,
        getattr(sampled, "accelerations", None),
    )


def check_executable(
    sampled, limits=None, final_velocity_tol: Optional[float] = DEFAULT_FINAL_VELOCITY_TOL
) -> ExecutableCheck:
    """The points to send for ``sampled`` and whether they may be sent (the one check, on exactly them).

    With ``limits``, :func:`check_limits` runs on the samples (positions, velocities, their
    accelerations when known, and the cubic Hermite curve between them) and then on the
    points of :func:`executable_points` (what the controller follows, curve included).
    A sample violation still returns points (built without the at-rest check) for
    inspection. Without ``limits`` the points are built for inspection only
    (no at-rest check, ``limits`` None in the result).

    Parameters
    ----------
    sampled : SampledTrajectory
    limits : JointLimits, optional
        The limits the plan was made for (with its request's scaling factors).
    final_velocity_tol : float or None
        See :func:`executable_points` (used only with ``limits``).

    Returns
    -------
    ExecutableCheck
    """

    def points_or_problem(tol):
        try:
            return executable_points(sampled, tol), ""
        except InvalidInputError as exc:
            return None, str(exc)

    if limits is None:
        points, problem = points_or_problem(None)
        return ExecutableCheck(points, problem, None)
    try:
        found = check_samples(sampled, limits)
    except InvalidInputError as exc:
        return ExecutableCheck(None, str(exc), limits)
    if found is not None:
        points, _ = points_or_problem(None)
        return ExecutableCheck(points, f"the plan exceeds a joint limit: {found.message}", limits)
    points, problem = points_or_problem(final_velocity_tol)
    if points is None:
        return ExecutableCheck(None, problem, limits)
    found = check_limits(limits, points.joint_names, points.times, points.positions, points.velocities)
    if found is not None:
        return ExecutableCheck(points, f"the published trajectory exceeds a joint limit: {found.message}", limits)
    return ExecutableCheck(points, "", limits)


def same_limits(a, b) -> bool:
    """True when two JointLimits check the same bounds (positions, scaled velocities and accelerations)."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in (
            (a.lower, b.lower),
            (a.upper, b.upper),
            (a.max_velocity, b.max_velocity),
            (a.max_acceleration, b.max_acceleration),
        )
    )
