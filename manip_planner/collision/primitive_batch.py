r"""Segment-primitive nearest points, vectorized over many segments (METHOD.md sections 15, 17).

The array versions of the scalar kernels of :mod:`manip_planner.collision.primitive_distance`
(same formulas, same operation order, tested against them): each takes M segments
``a + t u``, ``t in [0, 1]`` (arrays of shape (M, 3), m) in their obstacle's own frame
(origin at its centre) and returns the parameter ``t`` (M,) of the point nearest the
obstacle, or the obstacle point nearest a given point. Every loop is bounded: the box
kernel evaluates its at most six breakpoints at once; the cylinder kernel runs at most
:data:`~manip_planner.collision.primitive_distance.NEWTON_ITERATIONS` safeguarded Newton
steps, on the rows that have not converged. The deep-penetration cases (the core
touches the obstacle) are left to the scalar exact formulas, row by row (they are rare
and have no nearest-point pair).
"""

from __future__ import annotations

import numpy as np

from manip_planner.collision.primitive_distance import _NEWTON_TOL, NEWTON_ITERATIONS

__all__ = ["sphere_parameters", "box_parameters", "cylinder_parameters", "closest_on_boxes", "closest_on_cylinders"]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def sphere_parameters(a: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Parameters (M,) of the segment points nearest the origin (a sphere's centre)."""
    uu = _dot(u, u)
    ok = uu != 0.0
    t = -_dot(a, u) / np.where(ok, uu, 1.0)
    return np.where(ok, np.clip(t, 0.0, 1.0), 0.0)


def _box_slopes(t: np.ndarray, a: np.ndarray, u: np.ndarray, h: np.ndarray) -> np.ndarray:
    """f'(t)/2 of ``f(t) = sum_i max(|a_i + t u_i| - h_i, 0)^2`` for t (M, L): shape (M, L)."""
    x = a[:, None, :] + t[..., None] * u[:, None, :]
    hh = h[:, None, :]
    ex = np.where(x > hh, x - hh, np.where(x < -hh, x + hh, 0.0))
    g = ex * u[:, None, :]
    return g[..., 0] + g[..., 1] + g[..., 2]


def box_parameters(a: np.ndarray, u: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Minimizers (M,) of the squared segment-box distance (boxes ``[-h, h]``, h (M, 3)).

    ``f`` is convex and piecewise quadratic, so ``f'`` is continuous, nondecreasing and
    linear between its breakpoints ``t = (+-h_i - a_i) / u_i``: the root is interpolated
    on the first piece where ``f'`` becomes >= 0 (all breakpoints evaluated at once).
    """
    M = a.shape[0]
    ends = _box_slopes(np.tile([0.0, 1.0], (M, 1)), a, u, h)
    g0, g1 = ends[:, 0], ends[:, 1]
    nz = u != 0.0
    us = np.where(nz, u, 1.0)
    knots = np.concatenate(((h - a) / us, (-h - a) / us), axis=1)  # (M, 6)
    valid = np.concatenate((nz, nz), axis=1) & (knots > 0.0) & (knots < 1.0)
    knots = np.sort(np.where(valid, knots, 1.0), axis=1)
    knots = np.concatenate((knots, np.ones((M, 1))), axis=1)  # (M, 7), the last is t = 1
    slopes = _box_slopes(knots, a, u, h)
    first = np.argmax(slopes >= 0.0, axis=1)  # exists wherever g(1) > 0
    rows = np.arange(M)
    k, gk = knots[rows, first], slopes[rows, first]
    prev = np.maximum(first - 1, 0)
    t0 = np.where(first > 0, knots[rows, prev], 0.0)
    gp = np.where(first > 0, slopes[rows, prev], g0)
    rising = gk > gp
    t = np.where(rising, t0 - gp * (k - t0) / np.where(rising, gk - gp, 1.0), k)
    return np.where(g0 >= 0.0, 0.0, np.where(g1 <= 0.0, 1.0, t))


def _cylinder_slopes(t, a, u, radius, half):
    """f'(t)/2 and f''(t)/2 of ``f = max(rho - R, 0)^2 + max(|z| - h, 0)^2``, per row."""
    x = a[:, 0] + t * u[:, 0]
    y = a[:, 1] + t * u[:, 1]
    z = a[:, 2] + t * u[:, 2]
    rho = np.hypot(x, y)
    out = rho > radius
    rs = np.where(out, rho, 1.0)
    drho = (x * u[:, 0] + y * u[:, 1]) / rs
    phi = rho - radius
    g1 = np.where(out, phi * drho, 0.0)
    g2 = np.where(out, drho * drho + phi * (u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1] - drho * drho) / rs, 0.0)
    above, below = z > half, z < -half
    uz2 = u[:, 2] * u[:, 2]
    g1 = g1 + np.where(above, (z - half) * u[:, 2], np.where(below, (z + half) * u[:, 2], 0.0))
    g2 = g2 + np.where(above | below, uz2, 0.0)
    return g1, g2


def cylinder_parameters(a: np.ndarray, u: np.ndarray, radius: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Minimizers (M,) of the squared segment-cylinder distance (axis z, ``|z| <= half``).

    Convex and C1 in ``t``: an end point, or the root of ``f'`` by Newton steps kept inside
    a shrinking bisection bracket (the scalar kernel's iteration, on all unfinished rows at
    once, at most ``NEWTON_ITERATIONS`` steps).
    """
    M = a.shape[0]
    g_lo = _cylinder_slopes(np.zeros(M), a, u, radius, half)[0]
    g_hi = _cylinder_slopes(np.ones(M), a, u, radius, half)[0]
    t = np.where(g_lo >= 0.0, 0.0, 1.0)
    rows = np.flatnonzero((g_lo < 0.0) & (g_hi > 0.0))
    if rows.size == 0:
        return t
    a, u, radius, half = a[rows], u[rows], radius[rows], half[rows]
    lo, hi, tc = np.zeros(rows.size), np.ones(rows.size), np.full(rows.size, 0.5)
    live = np.arange(rows.size)
    for _ in range(NEWTON_ITERATIONS):
        g1, g2 = _cylinder_slopes(tc[live], a[live], u[live], radius[live], half[live])
        zero = g1 == 0.0
        lo[live] = np.where(g1 < 0.0, tc[live], lo[live])
        hi[live] = np.where(g1 > 0.0, tc[live], hi[live])
        mid = 0.5 * (lo[live] + hi[live])
        newton = g2 > 0.0
        t_new = np.where(newton, tc[live] - g1 / np.where(newton, g2, 1.0), mid)
        t_new = np.where((lo[live] < t_new) & (t_new < hi[live]), t_new, mid)
        done = zero | (np.abs(t_new - tc[live]) <= _NEWTON_TOL)
        tc[live] = np.where(zero, tc[live], t_new)
        live = live[~done]
        if live.size == 0:
            break
    t[rows] = tc
    return t


def closest_on_boxes(s: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Points (M, 3) of boxes ``[-h, h]`` nearest the points ``s`` (M, 3)."""
    return np.minimum(np.maximum(s, -h), h)


def closest_on_cylinders(s: np.ndarray, radius: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Points (M, 3) of upright cylinders nearest the points ``s`` (M, 3)."""
    rho = np.hypot(s[:, 0], s[:, 1])
    out = rho > radius
    scale = np.where(out, radius / np.where(out, rho, 1.0), 1.0)
    return np.stack((s[:, 0] * scale, s[:, 1] * scale, np.minimum(np.maximum(s[:, 2], -half), half)), axis=1)
