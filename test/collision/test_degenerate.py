"""Degenerate geometry: every distance query returns (bounded work), finite, and right.

Each query runs in a forked child process with a deadline, so a routine that loops
forever (as python-fcl's capsule-sphere distance does for coincident centres, holding
the GIL) fails the test instead of hanging the suite. Penetration depths are checked
against an independent oracle: the support-function formula
``sd = max_n [min_{x in A} n.x - max_{y in O} n.y]`` maximized over unit directions
(dense sampling, then a local refinement).
"""

import multiprocessing as mp

import numpy as np
import pytest
from scipy.optimize import minimize

from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.collision.capsules import LinkCapsule
from manip_planner.collision.obstacles import Box, Cylinder, Sphere

Q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
DEADLINE_S = 20.0
EPS = 1e-6
CUTOFF = 0.05  # m, a hinge margin


def _in_child(fn, *args):
    """``fn(*args)`` in a forked process; fails when it does not return within the deadline."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def run():
        try:
            child.send(("ok", fn(*args)))
        except Exception as exc:  # reported in the parent
            child.send(("error", repr(exc)))

    proc = ctx.Process(target=run)
    proc.start()
    proc.join(DEADLINE_S)
    if proc.is_alive():
        proc.kill()
        proc.join()
        pytest.fail(f"distance query did not return within {DEADLINE_S} s")
    assert parent.poll(), f"child exited with code {proc.exitcode} and no answer"
    status, value = parent.recv()
    assert status == "ok", value
    return value


def _world(robot, data, link, p):
    robot.forward(data, Q)
    return robot.bMframe(data, robot.frame_id(link)).act(np.asarray(p, dtype=float))


def _capsule(ur10, p0=(0, 0, 0), p1=(0, 0, 0.5723), radius=0.06):
    return LinkCapsule("forearm_link", ur10.frame_id("forearm_link"), p0, p1, radius)


def _query(robot, capsule, obstacle):
    checker = ArmCollisionChecker(robot, [capsule], [obstacle])
    data = robot.create_data()
    d, D = checker.signed_distances(data, Q)
    d_only, _ = checker.signed_distances(data, Q, with_jacobian=False)
    fd = []
    for k in range(Q.size):
        dq = np.zeros_like(Q)
        dq[k] = EPS
        fd.append((checker.signed_distances(data, Q + dq)[0][0] - checker.signed_distances(data, Q - dq)[0][0]) / 2e-6)
    # the batched kernel of the collision groups: with the hinge cutoff, and two states at once
    geometry = checker.evaluate(np.stack((Q, Q)), cutoff=CUTOFF)
    assert np.array_equal(geometry.d[0], geometry.d[1])
    if d[0] < CUTOFF:  # exact, with the Jacobian row of the per-state query
        rows = checker.jacobian_rows(geometry, np.array([0, 1]), np.array([0, 0]))
        assert geometry.d[0, 0] == d[0] and np.array_equal(rows[0], rows[1])
        np.testing.assert_array_equal(rows[0], D[0])
    else:  # beyond the cutoff: a lower bound
        assert d[0] >= geometry.d[0, 0] >= CUTOFF
    return float(d[0]), D[0], float(d_only[0]), np.array(fd)


def _support(obstacle, n):
    if isinstance(obstacle, Box):
        return n @ obstacle.center + np.abs(n) @ (0.5 * obstacle.size)
    if isinstance(obstacle, Sphere):
        return n @ obstacle.center + obstacle.radius
    return n @ obstacle.center + obstacle.radius * np.hypot(n[0], n[1]) + 0.5 * obstacle.length * abs(n[2])


def _oracle(a, b, r, obstacle):
    """Signed distance of the capsule [a, b] + r to ``obstacle`` by the support-function formula."""

    def sep(angles):
        th, ph = angles
        n = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        return min(n @ a, n @ b) - r - _support(obstacle, n)

    k = np.arange(20000) + 0.5
    th, ph = np.arccos(1 - 2 * k / k.size), np.pi * (1 + 5**0.5) * k
    values = [sep(x) for x in zip(th, ph)]
    best = max(values)
    for i in np.argsort(values)[-8:]:  # refine the best few samples (the maximum may be at a kink)
        res = minimize(
            lambda x: -sep(x), [th[i], ph[i]], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15}
        )
        best = max(best, -res.fun)
    return best


def _check(ur10, capsule, obstacle, expected=None, tol=1e-9):
    d, D, d_only, fd = _in_child(_query, ur10, capsule, obstacle)
    data = ur10.create_data()
    a = _world(ur10, data, capsule.link, capsule.p0)
    b = _world(ur10, data, capsule.link, capsule.p1)
    oracle = _oracle(a, b, capsule.radius, obstacle)
    assert np.all(np.isfinite(D)) and np.isfinite(d)
    assert d == pytest.approx(oracle, abs=1e-7)
    assert d_only == pytest.approx(d, abs=tol)
    if expected is not None:
        assert d == pytest.approx(expected, abs=tol)
    return d, D, fd


def test_capsule_core_through_sphere_centre(ur10):
    """The reported freeze: the core passes exactly through the sphere's centre."""
    cap = _capsule(ur10)
    data = ur10.create_data()
    centre = _world(ur10, data, cap.link, 0.5 * (cap.p0 + cap.p1))
    d, D, _ = _check(ur10, cap, Sphere(centre, 0.1), expected=-0.1 - 0.06)
    assert np.linalg.norm(D) > 0.0  # a usable (sub)gradient


def test_sphere_capsule_at_sphere_centre(ur10):
    """Zero-length segment (a sphere) with coincident centres."""
    cap = _capsule(ur10, p0=(0, 0, 0.3), p1=(0, 0, 0.3))
    data = ur10.create_data()
    centre = _world(ur10, data, cap.link, cap.p0)
    _check(ur10, cap, Sphere(centre, 0.1), expected=-0.16)


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_zero_length_segment_inside_and_outside(ur10, kind):
    cap = _capsule(ur10, p0=(0, 0, 0.3), p1=(0, 0, 0.3), radius=0.05)
    data = ur10.create_data()
    p = _world(ur10, data, cap.link, cap.p0)
    for offset in (np.array([0.01, -0.02, 0.015]), np.array([0.3, 0.1, -0.2])):
        c = p + offset
        obstacle = {
            "box": Box(c, (0.2, 0.3, 0.25)),
            "cylinder": Cylinder(c, 0.12, 0.3),
            "sphere": Sphere(c, 0.1),
        }[kind]
        d, D, fd = _check(ur10, cap, obstacle)
        np.testing.assert_allclose(D, fd, atol=1e-6)


def test_touching_sphere_and_box_face(ur10):
    """d == 0 exactly: a sphere capsule tangent to a box's top face, and its core on the face."""
    cap = _capsule(ur10, p0=(0, 0, 0.3), p1=(0, 0, 0.3), radius=0.05)
    data = ur10.create_data()
    p = _world(ur10, data, cap.link, cap.p0)
    d, D, fd = _check(ur10, cap, Box(p - [0.0, 0.0, 0.05 + 0.1], (0.4, 0.4, 0.2)), expected=0.0)
    np.testing.assert_allclose(D, fd, atol=1e-6)
    d, D, fd = _check(ur10, cap, Box(p - [0.0, 0.0, 0.1], (0.4, 0.4, 0.2)), expected=-0.05)
    np.testing.assert_allclose(D, fd, atol=1e-6)


def test_capsule_axis_inside_box(ur10, rng):
    """Core swallowed by a box, at several offsets: exact penetration depth and FD Jacobian."""
    cap = _capsule(ur10)
    data = ur10.create_data()
    mid = _world(ur10, data, cap.link, 0.5 * (cap.p0 + cap.p1))
    for _ in range(6):
        box = Box(mid + rng.uniform(-0.05, 0.05, 3), rng.uniform(0.5, 0.9, 3))
        d, D, fd = _check(ur10, cap, box)
        assert d < -cap.radius
        np.testing.assert_allclose(D, fd, atol=1e-6)


def test_capsule_crossing_thin_box_edge_normal(ur10):
    """A thin slab pierced by the core: the exact depth needs the edge normals, not only faces."""
    cap = _capsule(ur10)
    data = ur10.create_data()
    a = _world(ur10, data, cap.link, cap.p0)
    b = _world(ur10, data, cap.link, cap.p1)
    mid = 0.5 * (a + b)
    slab = Box(mid + [0.02, 0.0, 0.0], (0.3, 0.3, 0.02))
    d, D, fd = _check(ur10, cap, slab)
    assert d < -cap.radius
    np.testing.assert_allclose(D, fd, atol=1e-6)


def test_core_parallel_to_box_face(ur10):
    """Segment parallel to the nearest face (a continuum of nearest points), apart and touching."""
    cap = _capsule(ur10)
    data = ur10.create_data()
    a = _world(ur10, data, cap.link, cap.p0)
    b = _world(ur10, data, cap.link, cap.p1)
    u = (b - a) / np.linalg.norm(b - a)
    # a box axis-aligned in the base frame cannot be made parallel to an arbitrary core;
    # take the configuration's core direction and a wide box below the lowest end point
    low = a if a[2] < b[2] else b
    for gap in (0.1, 0.0):
        box = Box(low - [0.0, 0.0, cap.radius + gap + 0.5], (3.0, 3.0, 1.0))
        _check(ur10, cap, box, expected=gap)
    assert np.isfinite(u).all()


def test_capsule_axis_inside_cylinder(ur10, rng):
    """Deep penetration of a cylinder: coal's EPA (bounded), checked against the oracle."""
    cap = _capsule(ur10)
    data = ur10.create_data()
    mid = _world(ur10, data, cap.link, 0.5 * (cap.p0 + cap.p1))
    for _ in range(4):
        post = Cylinder(mid + rng.uniform(-0.03, 0.03, 3), rng.uniform(0.3, 0.5), rng.uniform(0.8, 1.2))
        d, D, _ = _check(ur10, cap, post, tol=1e-7)
        assert d < -cap.radius and np.linalg.norm(D) > 0.0


def test_planner_goal_at_sphere_centre_returns(ur10):
    """The reported repro, end to end: a plan whose goal is a sphere obstacle's centre returns."""
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest

    def plan():
        ball = Sphere((1.035, 0.595, 0.212), 0.1)
        result = Planner(ur10, obstacles=[ball]).plan(
            PlanRequest(start_q=[0, -1.2, 0.001, -1.2, 0.001, 0], goal_position=ball.center)
        )
        return result.status.value

    status = _in_child(plan)
    assert status == "in_collision"


@pytest.mark.parametrize(
    "obstacle",
    [Cylinder((0.5, -0.3, 0.4), 0.15, 0.7, name="post"), Box((0.5, -0.3, 0.4), (0.3, 0.25, 0.7), name="block")],
    ids=["cylinder", "box"],
)
def test_deep_penetrations_at_random_configurations(ur10, obstacle, rng):
    """Cores inside the obstacle at random arm configurations: depth against the oracle, FD Jacobian."""
    from manip_planner.collision.capsules import derive_link_capsules

    caps = derive_link_capsules(ur10)
    checker = ArmCollisionChecker(ur10, caps, [obstacle])
    data = ur10.create_data()
    found = 0
    for _ in range(3000):
        q = ur10.random_configuration(rng)
        d, D = checker.signed_distances(data, q)
        deep = [k for k, c in enumerate(caps) if d[k] < -c.radius - 1e-3]
        if not deep:
            continue
        ur10.forward(data, q)
        for k in deep:
            c = caps[k]
            a = ur10.bMframe(data, c.frame_id).act(c.p0)
            b = ur10.bMframe(data, c.frame_id).act(c.p1)
            assert d[k] == pytest.approx(_oracle(a, b, c.radius, obstacle), abs=1e-7)
        d_only, _ = checker.signed_distances(data, q, with_jacobian=False)
        np.testing.assert_allclose(d_only, d, atol=1e-9)
        fd = np.column_stack(
            [
                (checker.signed_distances(data, q + EPS * e)[0] - checker.signed_distances(data, q - EPS * e)[0])
                / (2 * EPS)
                for e in np.eye(6)
            ]
        )
        np.testing.assert_allclose(D[deep], fd[deep], atol=1e-5)
        found += 1
        if found >= 8:
            break
    assert found >= 4
