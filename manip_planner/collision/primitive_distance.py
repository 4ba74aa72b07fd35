"""Closed-form nearest points of a segment and a primitive (box, sphere, upright cylinder).

The kernels behind :class:`~manip_planner.collision.arm.ArmCollisionChecker` (its module
docstring gives the method). Each takes one segment ``a + t u``, ``t in [0, 1]``
(3-lists of floats, m) in the obstacle's own frame (origin at its centre, axes of the
robot's base) and returns the parameter ``t`` of its point nearest the obstacle, or,
for a segment that intersects a box, the exact signed distance with its witness
(:func:`box_deep`). Plain floats: for the handful of pairs of an arm, scalar Python is
several times faster than small-array numpy. Every loop is bounded (breakpoints of a
box, at most ``NEWTON_ITERATIONS`` safeguarded Newton steps for a cylinder).
"""

from __future__ import annotations

import math

__all__ = [
    "BOX",
    "SPHERE",
    "CYLINDER",
    "nearest_parameter",
    "closest_on_obstacle",
    "box_deep",
    "cylinder_deep",
    "perpendicular",
]

NEWTON_ITERATIONS = 60
_NEWTON_TOL = 1e-15


def perpendicular(u) -> list:
    """A fixed unit vector perpendicular to ``u`` (3-list); e_z when ``u`` is zero."""
    ux, uy, uz = u
    if ux == 0.0 and uy == 0.0 and uz == 0.0:
        return [0.0, 0.0, 1.0]
    k = min(range(3), key=lambda i: abs(u[i]))
    e = [0.0, 0.0, 0.0]
    e[k] = 1.0
    v = [uy * e[2] - uz * e[1], uz * e[0] - ux * e[2], ux * e[1] - uy * e[0]]
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return [v[0] / norm, v[1] / norm, v[2] / norm]


def box_deep(a, u, h):
    """Signed distance of the segment ``a + t u`` to the box ``[-h, h]`` when they intersect.

    Returns ``(sd, t, n)``: ``sd <= 0`` (m), the witness parameter ``t`` on the segment
    and the unit normal ``n`` (3-list, from the box towards the segment), all in the
    box's frame. Exact: the maximum of ``min_S n.x - max_B n.y`` over facet normals of
    ``S - B`` (module docstring).
    """
    b = [a[0] + u[0], a[1] + u[1], a[2] + u[2]]
    best = (-math.inf, 0.0, [0.0, 0.0, 1.0])
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    for k in range(3):
        for sign in (1.0, -1.0):
            # face normal sign * e_k
            pa, pb = sign * a[k], sign * b[k]
            value = min(pa, pb) - h[k]
            if value > best[0]:
                n = [0.0, 0.0, 0.0]
                n[k] = sign
                t = 0.0 if pa < pb else (1.0 if pb < pa else 0.5)
                best = (value, t, n)
        # edge normals e_k x u
        ek = [0.0, 0.0, 0.0]
        ek[k] = 1.0
        c = [ek[1] * u[2] - ek[2] * u[1], ek[2] * u[0] - ek[0] * u[2], ek[0] * u[1] - ek[1] * u[0]]
        cn = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        if cn <= 1e-12 * math.sqrt(uu):
            continue
        for sign in (1.0, -1.0):
            n = [sign * c[0] / cn, sign * c[1] / cn, sign * c[2] / cn]
            na = n[0] * a[0] + n[1] * a[1] + n[2] * a[2]  # n is perpendicular to u: n.a = n.b
            support = abs(n[0]) * h[0] + abs(n[1]) * h[1] + abs(n[2]) * h[2]
            value = na - support
            if value > best[0]:
                # Witness: the segment point nearest the box edge along e_k through the
                # box's support point in direction n (n_k = 0 there).
                e0 = [math.copysign(h[i], n[i]) if i != k else 0.0 for i in range(3)]
                w = [a[0] - e0[0], a[1] - e0[1], a[2] - e0[2]]
                # min |w + t u - s e_k|: eliminate s (s = w_k + t u_k) -> 2D problem
                num = sum(-w[i] * u[i] for i in range(3) if i != k)
                den = sum(u[i] * u[i] for i in range(3) if i != k)
                t = num / den if den > 0.0 else 0.5
                best = (value, min(max(t, 0.0), 1.0), n)
    return best


def _t_sphere(a, u) -> float:
    """Nearest segment point to the sphere's centre (the origin)."""
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    if uu == 0.0:
        return 0.0
    t = -(a[0] * u[0] + a[1] * u[1] + a[2] * u[2]) / uu
    return 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)


def _box_slope(t: float, a, u, h) -> float:
    """f'(t)/2 of ``f(t) = sum_i max(|a_i + t u_i| - h_i, 0)^2``."""
    g = 0.0
    for ai, ui, hi in zip(a, u, h):
        x = ai + t * ui
        if x > hi:
            g += (x - hi) * ui
        elif x < -hi:
            g += (x + hi) * ui
    return g


def _t_box(a, u, h) -> float:
    """Minimizer of the squared segment-box distance ``f`` (box ``[-h, h]``).

    ``f`` is convex and piecewise quadratic, so ``f'`` is continuous, nondecreasing and
    linear between the breakpoints ``t = (+-h_i - a_i) / u_i``: the root of ``f'`` is
    found exactly by walking the breakpoints and interpolating on the piece where ``f'``
    changes sign.
    """
    g0 = _box_slope(0.0, a, u, h)
    if g0 >= 0.0:
        return 0.0
    if _box_slope(1.0, a, u, h) <= 0.0:
        return 1.0
    knots = []
    for ai, ui, hi in zip(a, u, h):
        if ui != 0.0:
            for k in ((hi - ai) / ui, (-hi - ai) / ui):
                if 0.0 < k < 1.0:
                    knots.append(k)
    knots.sort()
    knots.append(1.0)
    t0 = 0.0
    for k in knots:
        g1 = _box_slope(k, a, u, h)
        if g1 >= 0.0:
            return t0 - g0 * (k - t0) / (g1 - g0) if g1 > g0 else k
        t0, g0 = k, g1
    return 1.0


def _cylinder_slope(t: float, a, u, radius: float, half: float):
    """f'(t)/2 and f''(t)/2 of ``f = max(rho - R, 0)^2 + max(|z| - h, 0)^2``."""
    x = a[0] + t * u[0]
    y = a[1] + t * u[1]
    z = a[2] + t * u[2]
    g1 = g2 = 0.0
    rho = math.hypot(x, y)
    if rho > radius:
        drho = (x * u[0] + y * u[1]) / rho
        phi = rho - radius
        g1 += phi * drho
        g2 += drho * drho + phi * (u[0] * u[0] + u[1] * u[1] - drho * drho) / rho
    if z > half:
        g1 += (z - half) * u[2]
        g2 += u[2] * u[2]
    elif z < -half:
        g1 += (z + half) * u[2]
        g2 += u[2] * u[2]
    return g1, g2


def _t_cylinder(a, u, radius: float, half: float) -> float:
    """Minimizer of the squared segment-cylinder distance (axis z, ``|z| <= half``).

    The squared distance is convex and C1 in ``t`` (the cylinder is a disk times an
    interval), so its minimum on [0, 1] is an end point or the root of ``f'``, found by
    Newton steps kept inside a shrinking bisection bracket.
    """
    if _cylinder_slope(0.0, a, u, radius, half)[0] >= 0.0:
        return 0.0
    if _cylinder_slope(1.0, a, u, radius, half)[0] <= 0.0:
        return 1.0
    lo, hi, t = 0.0, 1.0, 0.5
    for _ in range(NEWTON_ITERATIONS):
        g1, g2 = _cylinder_slope(t, a, u, radius, half)
        if g1 == 0.0:
            return t
        if g1 < 0.0:
            lo = t
        else:
            hi = t
        t_new = t - g1 / g2 if g2 > 0.0 else 0.5 * (lo + hi)
        if not lo < t_new < hi:
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) <= _NEWTON_TOL:
            return t_new
        t = t_new
    return t


def closest_on_obstacle(kind: int, s, params):
    """Point of the obstacle nearest ``s`` (its own frame), as a 3-list; a sphere's centre.

    A sphere is its centre inflated by its radius, so the signed distance of a capsule
    to it is ``|s - centre| - radius - r`` whether apart or penetrating, however deep.
    """
    if kind == BOX:
        return [min(max(si, -hi), hi) for si, hi in zip(s, params)]
    if kind == SPHERE:
        return [0.0, 0.0, 0.0]  # the centre: sphere distances are |s - centre| - radius
    radius, half = params
    rho = math.hypot(s[0], s[1])
    scale = radius / rho if rho > radius else 1.0
    return [s[0] * scale, s[1] * scale, min(max(s[2], -half), half)]


BOX, SPHERE, CYLINDER = 0, 1, 2


def nearest_parameter(kind: int, a, u, params) -> float:
    if kind == BOX:
        return _t_box(a, u, params)
    if kind == SPHERE:
        return _t_sphere(a, u)
    return _t_cylinder(a, u, params[0], params[1])


#: Samples and golden-section steps of the bounded 1D search of :func:`cylinder_deep`.
CIRCLE_SAMPLES = 256
GOLDEN_STEPS = 60


def _cylinder_support(n, radius: float, half: float) -> float:
    return radius * math.hypot(n[0], n[1]) + half * abs(n[2])


def _face_candidates(p, radius: float, half: float):
    """Depths of a point inside the cylinder below each of its faces (side, top, bottom), with
    the outward normals: the local minima of ``h(n) - n.p`` over unit ``n``."""
    rho = math.hypot(p[0], p[1])
    side = [p[0] / rho, p[1] / rho, 0.0] if rho > 0.0 else [1.0, 0.0, 0.0]
    return ((radius - rho, side), (half - p[2], [0.0, 0.0, 1.0]), (half + p[2], [0.0, 0.0, -1.0]))


def cylinder_deep(a, u, radius: float, half: float):
    """Signed distance of the segment ``a + t u`` to the upright cylinder when they intersect.

    The cylinder has radius ``radius`` and spans ``|z| <= half`` (its own frame). Returns
    ``(sd, t, n)`` as :func:`box_deep`. The penetration depth of the segment is
    ``min_n f(n)`` over unit ``n`` with ``f(n) = h(n) - min(n.a, n.b)`` (``h`` the
    cylinder's support function, ``b = a + u``): on the region where ``n.a < n.b`` the
    local minima are the depths of the end point ``a`` below the side, top and bottom
    (closed form, kept when in the region), likewise for ``b``, and on the great circle
    ``n.u = 0`` between them it is found by ``CIRCLE_SAMPLES`` samples and ``GOLDEN_STEPS``
    golden-section steps around the best
    (bounded work; exact to rounding where the minimum is smooth).
    """
    b = [a[0] + u[0], a[1] + u[1], a[2] + u[2]]
    best = None
    for t, p in ((0.0, a), (1.0, b)):
        for depth, n in _face_candidates(p, radius, half):
            na = n[0] * a[0] + n[1] * a[1] + n[2] * a[2]
            nb = n[0] * b[0] + n[1] * b[1] + n[2] * b[2]
            if ((na <= nb) if t == 0.0 else (nb <= na)) and (best is None or depth < best[0]):
                best = (depth, t, n)
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    if uu > 0.0:
        norm = math.sqrt(uu)
        w = [u[0] / norm, u[1] / norm, u[2] / norm]
        e1 = perpendicular(w)
        e2 = [w[1] * e1[2] - w[2] * e1[1], w[2] * e1[0] - w[0] * e1[2], w[0] * e1[1] - w[1] * e1[0]]

        def f(phi):
            c, s = math.cos(phi), math.sin(phi)
            n = [c * e1[0] + s * e2[0], c * e1[1] + s * e2[1], c * e1[2] + s * e2[2]]
            return _cylinder_support(n, radius, half) - (n[0] * a[0] + n[1] * a[1] + n[2] * a[2]), n

        step = 2.0 * math.pi / CIRCLE_SAMPLES
        k_best = min(range(CIRCLE_SAMPLES), key=lambda k: f(k * step)[0])
        lo, hi = (k_best - 1) * step, (k_best + 1) * step
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1)[0], f(x2)[0]
        for _ in range(GOLDEN_STEPS):
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)[0]
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)[0]
        depth, n = f(0.5 * (lo + hi))
        if best is None or depth < best[0]:
            # witness: the segment point facing the cylinder's support point in direction n
            rho = math.hypot(n[0], n[1])
            y = [radius * n[0] / rho, radius * n[1] / rho, 0.0] if rho > 1e-12 else [0.0, 0.0, 0.0]
            y[2] = math.copysign(half, n[2]) if abs(n[2]) > 1e-12 else 0.0
            x = [y[i] - depth * n[i] for i in range(3)]
            uxy = u[0] * u[0] + u[1] * u[1]
            if abs(n[2]) <= 1e-12 and uxy > 0.0:
                # side contact: the support set is a vertical line; the witness is the
                # segment point over it (closest point of the two lines)
                t = ((x[0] - a[0]) * u[0] + (x[1] - a[1]) * u[1]) / uxy
            else:
                t = sum((x[i] - a[i]) * u[i] for i in range(3)) / uu
            best = (depth, min(max(t, 0.0), 1.0), n)
    depth, t, n = best
    return -depth, t, n  # n: from the cylinder towards the segment (moving along it separates)
