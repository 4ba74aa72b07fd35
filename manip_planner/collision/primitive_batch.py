r"""Segment-primitive nearest points, vectorized over many segments (METHOD.md sections 15, 17).

The array versions of the scalar kernels of :mod:`manip_planner.collision.primitive_distance`
(same formulas, same operation order, tested against them): each takes M segments
``a + t u``, ``t in [0, 1]`` (arrays of shape (M, 3), m) in their obstacle's own frame
(origin at its centre) and returns the parameter ``t`` (M,) of the point nearest the
obstacle, or the obstacle point nearest a given point. Every loop is bounded: the box
kernel evaluates the slope at its at most six breakpoints at once; the cylinder kernel runs at most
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
    g = (x - np.minimum(np.maximum(x, -hh), hh)) * u[:, None, :]
    return g[..., 0] + g[..., 1] + g[..., 2]


def box_parameters(a: np.ndarray, u: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Minimizers (M,) of the squared segment-box distance (boxes ``[-h, h]``, h (M, 3)).

    ``f`` is convex and piecewise quadratic, so ``f'`` is continuous, nondecreasing and
    linear between its breakpoints ``t = (+-h_i - a_i) / u_i``. With ``f'`` evaluated at
    ``t = 0``, ``t = 1`` and every breakpoint inside (0, 1) at once, the root lies
    between the largest of these points with ``f' < 0`` and the smallest with
    ``f' >= 0``, consecutive breakpoints, where it is interpolated exactly.
    """
    M = a.shape[0]
    us = np.where(u != 0.0, u, np.inf)  # a zero axis has no breakpoint: +-0 below, excluded
    k = np.concatenate((np.zeros((M, 1)), np.ones((M, 1)), (h - a) / us, (-h - a) / us), axis=1)  # (M, 8)
    knots = np.where((k > 0.0) & (k < 1.0), k, 1.0)
    knots[:, 0] = 0.0
    g = _box_slopes(knots, a, u, h)
    neg = g < 0.0
    rows = np.arange(M)
    i_lo = np.argmax(np.where(neg, knots, -1.0), axis=1)
    i_hi = np.argmin(np.where(neg, 2.0, knots), axis=1)
    t0, g0 = knots[rows, i_lo], g[rows, i_lo]
    t1, g1 = knots[rows, i_hi], g[rows, i_hi]
    rising = g1 > g0
    t = np.where(rising, t0 - g0 * (t1 - t0) / np.where(rising, g1 - g0, 1.0), t1)
    return np.where(neg[:, 0], np.where(neg[:, 1] | (g[:, 1] == 0.0), 1.0, t), 0.0)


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


def box_deep_batch(a: np.ndarray, u: np.ndarray, h: np.ndarray):
    """:func:`~manip_planner.collision.primitive_distance.box_deep` of M segments that intersect their boxes.

    Returns ``(sd (M,), t (M,), n (M, 3))``: the exact signed distance (<= 0, m), the
    witness parameter and the unit normal from the box towards the segment, in the box's
    frame. The twelve candidate normals (faces ``+-e_k``, edges ``+-e_k x u / |e_k x u|``)
    in the scalar kernel's order, the first best one kept, as there.
    """
    M = a.shape[0]
    b = a + u
    uu = _dot(u, u)
    values = np.full((M, 12), -np.inf)
    ts = np.zeros((M, 12))
    normals = np.zeros((M, 12, 3))
    rows = np.arange(M)
    for k in range(3):
        for s_i, sign in enumerate((1.0, -1.0)):
            col = 4 * k + s_i
            pa, pb = sign * a[:, k], sign * b[:, k]
            values[:, col] = np.minimum(pa, pb) - h[:, k]
            normals[:, col, k] = sign
            ts[:, col] = np.where(pa < pb, 0.0, np.where(pb < pa, 1.0, 0.5))
        ek = np.zeros(3)
        ek[k] = 1.0
        c = np.cross(ek, u)  # (M, 3)
        cn = np.sqrt(_dot(c, c))
        ok = cn > 1e-12 * np.sqrt(uu)
        others = [i for i in range(3) if i != k]
        den = u[:, others[0]] * u[:, others[0]] + u[:, others[1]] * u[:, others[1]]
        for s_i, sign in enumerate((1.0, -1.0)):
            col = 4 * k + 2 + s_i
            n = sign * c / np.where(ok, cn, 1.0)[:, None]
            value = _dot(n, a) - (np.abs(n[:, 0]) * h[:, 0] + np.abs(n[:, 1]) * h[:, 1] + np.abs(n[:, 2]) * h[:, 2])
            values[:, col] = np.where(ok, value, -np.inf)
            normals[:, col] = n
            # witness: the segment point nearest the box edge along e_k through the support point
            e0 = np.where(np.arange(3) == k, 0.0, np.copysign(h, n))
            w = a - e0
            num = -(w[:, others[0]] * u[:, others[0]] + w[:, others[1]] * u[:, others[1]])
            t = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.5)
            ts[:, col] = np.clip(t, 0.0, 1.0)
    best = np.argmax(values, axis=1)
    return values[rows, best], ts[rows, best], normals[rows, best]
