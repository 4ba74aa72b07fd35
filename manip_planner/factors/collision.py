r"""Obstacle-avoidance hinge factors on support and GP-interpolated states (METHOD.md sections 4, 5).

The factors take the signed distances as a plain callable, bound by the caller to its
collision checker (e.g. with ``functools.partial``)::

    distance_fn(q) -> (d, D)

with ``q`` shape (n,) rad, ``d`` shape (P,) the signed distances (m) of the P
checked pairs (arm shape, obstacle), negative in penetration, and ``D`` shape (P, n)
their Jacobian ``dd/dq`` (m/rad). P must be the same on every call, because a gtsam
factor has a fixed dimension. It is read from whichever of these are given, which
must agree: ``n_pairs``; ``sigma`` or ``epsilon`` given as length-P
vectors; an integer attribute ``n_pairs`` of ``distance_fn``, of the function a
``functools.partial`` wraps, or of the object a bound method belongs to (so
``partial(checker.signed_distances, data)`` works when ``checker.n_pairs`` exists).

An optional ``distance_only_fn(q) -> d`` (shape (P,)) is used when gtsam evaluates
the error without Jacobians (``error()``; gtsam 4.3 passes ``H=None`` there and a
list in ``linearize()``), to skip the Jacobian computation.

The interpolated factor also takes batched callables, which evaluate all interpolated
states of the interval in one call (one vectorized pass over states and pairs, as
:meth:`~manip_planner.collision.self_collision.SelfCollisionChecker.signed_distances_batch`)::

    batch_distance_fn(Q) -> (d (m, P), D (m, P, n)),   batch_distance_only_fn(Q) -> d (m, P)

The same residuals serve the obstacle pairs (arm, obstacle) and the self-collision
pairs (link, link) (METHOD.md section 15).

Trajectory batches (METHOD.md section 17): a
:class:`~manip_planner.factors.collision_batch.CollisionBatch` holds all hinge
factors of one distance kernel (the arm-obstacle pairs of an
:class:`~manip_planner.collision.arm.ArmCollisionChecker`, or the link pairs of a
:class:`~manip_planner.collision.self_collision.SelfCollisionChecker`) on every support
state and every GP-interpolated state of a trajectory: one kernel call evaluates all
K x P distances, a second one the Jacobian rows of the active pairs only. The batch
solver uses its ``error`` and ``add_normal``; the gtsam factors of its ``factors()``
(iSAM2, gtsam's optimizers) read
their rows from the same evaluation (keyed by the support states), so there is one
implementation of the cost.

Residual per pair: the hinge ``e_p = max(0, eps_p - d_p)`` (m), zero when the pair is
at least ``eps_p`` apart; Jacobian ``-D[p]`` where active (``d_p < eps_p``), else 0.
"""

from __future__ import annotations

from functools import partial
from typing import Callable, Optional, Tuple

import gtsam
import numpy as np

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import (
    check_callable,
    check_distinct_keys,
    check_interpolator,
    check_key,
    check_sigmas,
    noise_model,
)
from manip_planner.trajectory.gp import GPInterpolator

__all__ = ["collision_factor", "interpolated_collision_factor"]

DistanceFn = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]


def _declared_pairs(fn) -> Optional[int]:
    """``n_pairs`` declared by ``fn``, the function a partial wraps, or a bound method's owner."""
    for _ in range(8):  # nested partials, bounded
        if fn is None:
            return None
        for obj in (fn, getattr(fn, "__self__", None)):
            attr = getattr(obj, "n_pairs", None)
            if isinstance(attr, (int, np.integer)) and not isinstance(attr, bool) and attr >= 1:
                return int(attr)
        fn = getattr(fn, "func", None)
    return None


def _pair_count(distance_fn, epsilon, sigma, n_pairs: Optional[int]) -> int:
    candidates = {}
    for field, value in (("epsilon", epsilon), ("sigma", sigma)):
        size = np.size(value)
        if size > 1:
            candidates[field] = size
    if n_pairs is not None:
        if isinstance(n_pairs, bool) or not isinstance(n_pairs, (int, np.integer)) or n_pairs < 1:
            raise InvalidInputError("n_pairs", n_pairs, "must be an integer >= 1")
        candidates["n_pairs"] = int(n_pairs)
    declared = _declared_pairs(distance_fn)
    if declared is not None:
        candidates["distance_fn.n_pairs"] = declared
    if not candidates:
        raise InvalidInputError(
            "n_pairs",
            n_pairs,
            "the number of distance pairs P is unknown: pass n_pairs, or sigma/epsilon with P entries",
        )
    sizes = set(candidates.values())
    if len(sizes) != 1:
        raise InvalidInputError("n_pairs", candidates, "inconsistent numbers of distance pairs")
    return sizes.pop()


def _epsilons(epsilon, P: int) -> np.ndarray:
    try:
        eps = np.asarray(epsilon, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("epsilon", epsilon, "must be a number or vector (m)") from None
    if eps.size == 1:
        eps = np.full(P, eps[0])
    if eps.size != P or not np.all(np.isfinite(eps)) or np.any(eps < 0.0):
        raise InvalidInputError("epsilon", epsilon, f"must be a finite scalar or {P} values, each >= 0 (m)")
    eps.setflags(write=False)
    return eps


def _distances(distance_fn: DistanceFn, q: np.ndarray, P: int, n: int):
    d, D = distance_fn(q)
    d = np.asarray(d, dtype=float)
    D = np.asarray(D, dtype=float)
    if d.shape != (P,) or D.shape != (P, n):
        raise InvalidInputError(
            "distance_fn", (d.shape, D.shape), f"must return d of shape ({P},) and D of shape ({P}, {n})"
        )
    return d, D


def _distances_only(distance_fn: DistanceFn, distance_only_fn, q: np.ndarray, P: int, n: int) -> np.ndarray:
    if distance_only_fn is None:
        return _distances(distance_fn, q, P, n)[0]
    d = np.asarray(distance_only_fn(q), dtype=float)
    if d.shape != (P,):
        raise InvalidInputError("distance_only_fn", d.shape, f"must return d of shape ({P},)")
    return d


def _support_error(
    key: int,
    distance_fn: DistanceFn,
    distance_only_fn,
    eps: np.ndarray,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H,
) -> np.ndarray:
    x = values.atVector(key)
    n = x.size // 2
    if H is None:
        return np.maximum(eps - _distances_only(distance_fn, distance_only_fn, x[:n], eps.size, n), 0.0)
    d, D = _distances(distance_fn, x[:n], eps.size, n)
    gap = eps - d
    e = np.maximum(gap, 0.0)
    Hx = np.zeros((eps.size, 2 * n))
    Hx[:, :n] = np.where((gap > 0.0)[:, None], -D, 0.0)
    H[0] = Hx
    return e


def collision_factor(
    key: int,
    distance_fn: DistanceFn,
    epsilon,
    sigma,
    n_pairs: Optional[int] = None,
    distance_only_fn: Optional[Callable[[np.ndarray], np.ndarray]] = None,
) -> gtsam.CustomFactor:
    r"""Collision hinge at one support state (METHOD.md section 5).

    Residual ``e_p = max(0, eps_p - d_p(q_i))``, shape (P,), m, noise with standard
    deviation ``sigma`` (``Sigma_obs = sigma^2``).

    Parameters
    ----------
    key : int
        Key of ``x_i = [q_i; qd_i]``, shape (2n,).
    distance_fn : callable
        ``distance_fn(q) -> (d (P,), D (P, n))``, m and m/rad.
    epsilon : float or array_like
        Safety distance, m (>= 0), scalar or shape (P,).
    sigma : float or array_like
        Standard deviation, m (> 0), scalar or shape (P,).
    n_pairs : int, optional
        P; see the module notes for the other ways to give it.
    distance_only_fn : callable, optional
        ``distance_only_fn(q) -> d (P,)``, used when no Jacobian is requested.

    Returns
    -------
    gtsam.CustomFactor
        Jacobian ``H = [-D (active rows, else 0), 0]``, shape (P, 2n).
    """
    key = check_key("key", key)
    check_callable("distance_fn", distance_fn)
    check_callable("distance_only_fn", distance_only_fn, optional=True)
    P = _pair_count(distance_fn, epsilon, sigma, n_pairs)
    eps = _epsilons(epsilon, P)
    noise = noise_model(check_sigmas("sigma", sigma, P))
    return gtsam.CustomFactor(
        noise,
        [key],
        partial(_support_error, key, distance_fn, distance_only_fn, eps),
    )


def _interpolated_error(
    key_i: int,
    key_j: int,
    interpolator: GPInterpolator,
    distance_fn: DistanceFn,
    distance_only_fn,
    eps: np.ndarray,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H,
    batch=None,
) -> np.ndarray:
    Q = interpolator.interpolate_positions(values.atVector(key_i), values.atVector(key_j))
    m, n = Q.shape
    P = eps.size
    if batch is not None:
        return _interpolated_batch(interpolator, batch, eps, Q, H)
    E = np.empty((m, P))
    if H is None:
        for k in range(m):
            E[k] = np.maximum(eps - _distances_only(distance_fn, distance_only_fn, Q[k], P, n), 0.0)
        return E.reshape(-1)
    dE = np.empty((m, P, n))
    for k in range(m):
        d, D = _distances(distance_fn, Q[k], P, n)
        gap = eps - d
        E[k] = np.maximum(gap, 0.0)
        dE[k] = np.where((gap > 0.0)[:, None], -D, 0.0)
    # de_k/dx_i = de_k/dq_k Lambda_q(tau_k); likewise with Psi for x_j.
    H[0] = np.matmul(dE, interpolator.Lambdas_q).reshape(m * P, 2 * n)
    H[1] = np.matmul(dE, interpolator.Psis_q).reshape(m * P, 2 * n)
    return E.reshape(-1)


def _interpolated_batch(interpolator: GPInterpolator, batch, eps: np.ndarray, Q: np.ndarray, H) -> np.ndarray:
    batch_fn, batch_only_fn = batch
    m, n = Q.shape
    P = eps.size
    if H is None and batch_only_fn is not None:
        d = np.asarray(batch_only_fn(Q), dtype=float)
        if d.shape != (m, P):
            raise InvalidInputError("batch_distance_only_fn", d.shape, f"must return d of shape ({m}, {P})")
        return np.maximum(eps[None, :] - d, 0.0).reshape(-1)
    d, D = batch_fn(Q)
    d = np.asarray(d, dtype=float)
    D = np.asarray(D, dtype=float)
    if d.shape != (m, P) or D.shape != (m, P, n):
        raise InvalidInputError(
            "batch_distance_fn", (d.shape, D.shape), f"must return d of shape ({m}, {P}) and D of shape ({m}, {P}, {n})"
        )
    return _interpolated_hinge(interpolator, eps, d, D, H)


def _interpolated_hinge(interpolator: GPInterpolator, eps: np.ndarray, d: np.ndarray, D, H) -> np.ndarray:
    """Hinge residuals (m P,) of interpolated distances d (m, P) and, into ``H``, their Jacobians."""
    m, P = d.shape
    gap = eps[None, :] - d
    E = np.maximum(gap, 0.0)
    if H is not None:
        n = D.shape[2]
        dE = np.where((gap > 0.0)[:, :, None], -D, 0.0)
        H[0] = np.matmul(dE, interpolator.Lambdas_q).reshape(m * P, 2 * n)
        H[1] = np.matmul(dE, interpolator.Psis_q).reshape(m * P, 2 * n)
    return E.reshape(-1)


def interpolated_collision_factor(
    key_i: int,
    key_j: int,
    interpolator: GPInterpolator,
    distance_fn: Optional[DistanceFn],
    epsilon,
    sigma,
    n_pairs: Optional[int] = None,
    distance_only_fn: Optional[Callable[[np.ndarray], np.ndarray]] = None,
    batch_distance_fn: Optional[Callable] = None,
    batch_distance_only_fn: Optional[Callable] = None,
) -> gtsam.CustomFactor:
    r"""Collision hinge at the GP-interpolated states of one interval (METHOD.md sections 4, 5).

    Residual: ``e[k P + p] = max(0, eps_p - d_p(q(tau_k)))`` for every ``tau_k`` of
    ``interpolator`` and pair p, shape (n_interp * P,), m, with
    ``q(tau_k) = Lambda_q(tau_k) x_i + Psi_q(tau_k) x_j``.

    Parameters
    ----------
    key_i, key_j : int
        Keys of the interval's support states, shape (2n,) each.
    interpolator : GPInterpolator
        Interpolation of the interval.
    distance_fn, epsilon, sigma, n_pairs, distance_only_fn
        As in :func:`collision_factor` (``sigma`` repeated for every interpolated state).
        ``distance_fn`` may be None when ``batch_distance_fn`` is given.
    batch_distance_fn : callable, optional
        ``Q (m, n) -> (d (m, P), D (m, P, n))``: all interpolated states in one call;
        used instead of ``distance_fn``.
    batch_distance_only_fn : callable, optional
        ``Q (m, n) -> d (m, P)``, used when no Jacobian is requested.
    Returns
    -------
    gtsam.CustomFactor
        Jacobians, shape (n_interp * P, 2n) each: block k is
        ``-D_active(q_k) Lambda_q(tau_k)`` for ``x_i`` and ``-D_active(q_k) Psi_q(tau_k)``
        for ``x_j``.
    """
    key_i, key_j = check_key("key_i", key_i), check_key("key_j", key_j)
    check_distinct_keys(key_i, key_j)
    interpolator = check_interpolator(interpolator)
    check_callable("batch_distance_fn", batch_distance_fn, optional=True)
    check_callable("batch_distance_only_fn", batch_distance_only_fn, optional=True)
    check_callable("distance_fn", distance_fn, optional=batch_distance_fn is not None)
    check_callable("distance_only_fn", distance_only_fn, optional=True)
    P = _pair_count(distance_fn if distance_fn is not None else batch_distance_fn, epsilon, sigma, n_pairs)
    eps = _epsilons(epsilon, P)
    sigmas = np.tile(check_sigmas("sigma", sigma, P), interpolator.n_interp)
    batch = (batch_distance_fn, batch_distance_only_fn) if batch_distance_fn is not None else None
    return gtsam.CustomFactor(
        noise_model(sigmas),
        [key_i, key_j],
        partial(
            _interpolated_error,
            key_i,
            key_j,
            interpolator,
            distance_fn,
            distance_only_fn,
            eps,
            batch=batch,
        ),
    )
