"""ArmCollisionChecker: signed distances against analytic ones, Jacobians against finite differences."""

import fcl
import numpy as np
import pytest

from manip_planner.collision.arm import CORE_CONTACT_TOL, ArmCollisionChecker
from manip_planner.collision.capsules import LinkCapsule, derive_link_capsules
from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel

EPS = 1e-6  # rad, central differences
TOL = 1e-7  # m/rad: distances are exact to rounding, FD truncation ~ EPS^2 / radius

TABLE = Box(center=(0.75, -0.15, 0.85), size=(0.6, 1.0, 0.05), name="table_top")


@pytest.fixture(scope="module")
def capsules(ur10):
    return derive_link_capsules(ur10)


def _world(robot, data, q, link, p):
    robot.forward(data, q)
    return robot.bMframe(data, robot.frame_id(link)).act(np.asarray(p, dtype=float))


def _fd(checker, data, q, eps=EPS):
    """Central differences of the closed-form distances (the Jacobian path; coal's GJK
    distances of the distance-only path agree to ~5e-11 m, which FD would amplify)."""
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = eps
        cols.append((checker.signed_distances(data, q + dq)[0] - checker.signed_distances(data, q - dq)[0]) / (2 * eps))
    return np.column_stack(cols)


def _seg_point_distance(p, a, b):
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + t * (b - a)))


# ---------------------------------------------------------------------------- analytic distances
def test_capsule_and_sphere_arm_vs_sphere_obstacle(ur10, ur10_data, rng):
    arm = (
        LinkCapsule("forearm_link", ur10.frame_id("forearm_link"), [0, 0, 0], [0, 0, 0.5723], 0.06),
        LinkCapsule("wrist_3_link", ur10.frame_id("wrist_3_link"), [0, 0.0922, 0], [0, 0.0922, 0], 0.04),
    )
    ball = Sphere((0.4, 0.3, 0.5), 0.15, name="ball")
    checker = ArmCollisionChecker(ur10, arm, [ball])
    for _ in range(20):
        q = ur10.random_configuration(rng)
        d, D = checker.signed_distances(ur10_data, q)
        a = _world(ur10, ur10_data, q, "forearm_link", arm[0].p0)
        b = _world(ur10, ur10_data, q, "forearm_link", arm[0].p1)
        tip = _world(ur10, ur10_data, q, "wrist_3_link", arm[1].p0)
        assert d[0] == pytest.approx(_seg_point_distance(ball.center, a, b) - 0.15 - 0.06, abs=1e-12)
        assert d[1] == pytest.approx(np.linalg.norm(tip - ball.center) - 0.15 - 0.04, abs=1e-12)
        # Jacobian of the sphere pair: n^T J_p with n the unit vector centre -> tip.
        n = (tip - ball.center) / np.linalg.norm(tip - ball.center)
        ur10.compute_joint_jacobians(ur10_data, q)
        Jp = ur10.frame_point_jacobian(ur10_data, ur10.frame_id("wrist_3_link"), tip)
        np.testing.assert_allclose(D[1], n @ Jp, atol=1e-12)


def test_sphere_arm_vs_box_face_and_edge(ur10, ur10_data):
    tip = LinkCapsule("wrist_3_link", ur10.frame_id("wrist_3_link"), [0, 0.0922, 0], [0, 0.0922, 0], 0.03)
    q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
    p = _world(ur10, ur10_data, q, "wrist_3_link", tip.p0)
    data = ur10.create_data()
    # Face: a wide box whose top face lies 0.2 m below the tip.
    below = Box(center=p - [0.0, 0.0, 0.2 + 0.05], size=(1.0, 1.0, 0.1), name="below")
    # Edge: a box whose nearest feature is the edge parallel to z at (x0, y0).
    edge = Box(center=p + [0.1 + 0.2, 0.1 + 0.3, 0.0], size=(0.4, 0.6, 2.0), name="edge")
    checker = ArmCollisionChecker(ur10, [tip], [below, edge])
    d, D = checker.signed_distances(data, q)
    assert d[0] == pytest.approx(0.2 - 0.03, abs=1e-12)
    assert d[1] == pytest.approx(np.hypot(0.1, 0.1) - 0.03, abs=1e-12)
    ur10.compute_joint_jacobians(data, q)
    Jp = ur10.frame_point_jacobian(data, tip.frame_id, p)
    np.testing.assert_allclose(D[0], Jp[2], atol=1e-12)  # normal +z
    np.testing.assert_allclose(D[1], -(Jp[0] + Jp[1]) / np.sqrt(2), atol=1e-12)


def test_sphere_arm_vs_cylinder(ur10, ur10_data, rng):
    tip = LinkCapsule("wrist_3_link", ur10.frame_id("wrist_3_link"), [0, 0.0922, 0], [0, 0.0922, 0], 0.03)
    post = Cylinder((0.3, -0.4, 0.6), 0.1, 0.5, name="post")
    checker = ArmCollisionChecker(ur10, [tip], [post])
    for _ in range(20):
        q = ur10.random_configuration(rng)
        v = _world(ur10, ur10_data, q, "wrist_3_link", tip.p0) - post.center
        radial = max(np.hypot(v[0], v[1]) - 0.1, 0.0)
        axial = max(abs(v[2]) - 0.25, 0.0)
        if radial == 0.0 and axial == 0.0:
            continue
        d, _ = checker.signed_distances(ur10_data, q, with_jacobian=False)
        assert d[0] == pytest.approx(np.hypot(radial, axial) - 0.03, abs=1e-12)


@pytest.mark.parametrize(
    "obstacle",
    [TABLE, Sphere((0.5, 0.3, 0.4), 0.2, name="ball"), Cylinder((0.5, -0.3, 0.4), 0.15, 0.7, name="post")],
    ids=["box", "sphere", "cylinder"],
)
def test_sphere_arm_distances_equal_python_fcl(ur10, ur10_data, obstacle, rng):
    """fcl's unsigned sphere-primitive distances are exact: ours must agree to rounding."""
    tip = LinkCapsule("wrist_3_link", ur10.frame_id("wrist_3_link"), [0, 0.0922, 0], [0, 0.0922, 0], 0.05)
    checker = ArmCollisionChecker(ur10, [tip], [obstacle])
    request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=False)
    compared = 0
    for _ in range(30):
        q = ur10.random_configuration(rng)
        p = _world(ur10, ur10_data, q, tip.link, tip.p0)
        probe = fcl.CollisionObject(fcl.Sphere(tip.radius), fcl.Transform(np.eye(3), p))
        d_fcl = fcl.distance(probe, obstacle.fcl_object(), request, fcl.DistanceResult())
        if d_fcl > 0.0:
            d, _ = checker.signed_distances(ur10_data, q, with_jacobian=False)
            assert d[0] == pytest.approx(d_fcl, abs=1e-12)
            compared += 1
    assert compared > 10


@pytest.mark.parametrize(
    "obstacle",
    [TABLE, Sphere((0.5, 0.3, 0.4), 0.2, name="ball"), Cylinder((0.5, -0.3, 0.4), 0.15, 0.7, name="post")],
    ids=["box", "sphere", "cylinder"],
)
def test_capsule_distances_agree_with_python_fcl(ur10, ur10_data, capsules, obstacle, rng):
    """Independent check: fcl's GJK (accurate to ~1e-4 m for capsules) on separated pairs."""
    checker = ArmCollisionChecker(ur10, capsules, [obstacle])
    request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
    for _ in range(20):
        q = ur10.random_configuration(rng)
        d, _ = checker.signed_distances(ur10_data, q, with_jacobian=False)
        ur10.forward(ur10_data, q)
        for k, cap in enumerate(capsules):
            a = _world(ur10, ur10_data, q, cap.link, cap.p0)
            b = _world(ur10, ur10_data, q, cap.link, cap.p1)
            axis = b - a
            if np.linalg.norm(axis) == 0.0:  # a sphere (python-fcl crashes on a zero-length capsule)
                obj = fcl.CollisionObject(fcl.Sphere(cap.radius), fcl.Transform(np.eye(3), a))
                d_fcl = fcl.distance(obj, obstacle.fcl_object(), request, fcl.DistanceResult())
                if d_fcl > 0.01:
                    assert d[k] == pytest.approx(d_fcl, abs=2e-4)
                continue
            z = axis / np.linalg.norm(axis)
            x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
            x /= np.linalg.norm(x)
            R = np.column_stack((x, np.cross(z, x), z))
            obj = fcl.CollisionObject(fcl.Capsule(cap.radius, np.linalg.norm(axis)), fcl.Transform(R, 0.5 * (a + b)))
            d_fcl = fcl.distance(obj, obstacle.fcl_object(), request, fcl.DistanceResult())
            if d_fcl > 0.01:
                assert d[k] == pytest.approx(d_fcl, abs=2e-4)


# ---------------------------------------------------------------------------- Jacobians
def _well_separated(checker, data, q, margin=1e-3):
    d, _ = checker.signed_distances(data, q, with_jacobian=False)
    return np.all(d > margin)


@pytest.mark.parametrize(
    "obstacles",
    [
        [TABLE],
        [Sphere((0.5, 0.3, 0.4), 0.2, name="ball")],
        [Cylinder((0.5, -0.3, 0.4), 0.15, 0.7, name="post")],
        [TABLE, Sphere((-0.4, 0.2, 0.3), 0.1, name="ball"), Cylinder((0.0, 0.8, 0.0), 0.2, 2.0, name="post")],
    ],
    ids=["box", "sphere", "cylinder", "mixed"],
)
def test_jacobian_matches_finite_differences_with_clearance(ur10, ur10_data, capsules, obstacles, rng):
    checker = ArmCollisionChecker(ur10, capsules, obstacles)
    tested = 0
    while tested < 15:
        q = ur10.random_configuration(rng)
        if not _well_separated(checker, ur10_data, q):
            continue
        d, D = checker.signed_distances(ur10_data, q)
        assert D.shape == (checker.n_pairs, 6)
        np.testing.assert_allclose(D, _fd(checker, ur10_data, q), atol=TOL)
        tested += 1


def test_jacobian_in_shallow_penetration(ur10, ur10_data, capsules, rng):
    """Boxes and spheres placed so that one capsule penetrates by less than its radius."""
    tested = 0
    while tested < 10:
        q = ur10.random_configuration(rng)
        cap = capsules[rng.integers(1, 3)]  # upper arm or forearm
        mid = _world(ur10, ur10_data, q, cap.link, 0.5 * (cap.p0 + cap.p1))
        depth = rng.uniform(0.2, 0.8) * cap.radius
        # A thin wide slab under the core midpoint: its top face is radius - depth below
        # the core, unless the segment is too steep for the slab to stay below it.
        slab = Box(center=mid - [0, 0, cap.radius - depth + 0.01], size=(0.08, 0.08, 0.02), name="slab")
        ball = Sphere(mid + [0.0, cap.radius - depth + 0.1, 0.0], 0.1, name="ball")
        checker = ArmCollisionChecker(ur10, [cap], [slab, ball])
        d, D = checker.signed_distances(ur10_data, q)
        if not (np.all(d < -1e-3) and np.all(d > -cap.radius + 1e-3)):
            continue
        assert d[1] <= -depth + 1e-12  # the core comes at least this close to the ball
        np.testing.assert_allclose(D, _fd(checker, ur10_data, q), atol=TOL)
        tested += 1


def test_deep_penetration_stays_finite_and_signed(ur10, ur10_data, capsules):
    q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
    fore = capsules[2]
    mid = _world(ur10, ur10_data, q, fore.link, 0.5 * (fore.p0 + fore.p1))
    block = Box(center=mid + [0.0, 0.0, 0.02], size=(0.3, 0.3, 0.3), name="block")  # swallows the core
    checker = ArmCollisionChecker(ur10, [fore], [block])
    d, D = checker.signed_distances(ur10_data, q)
    assert d[0] < -fore.radius and np.all(np.isfinite(D))
    assert np.abs(D).max() > 0.0
    # Moving along the gradient reduces the penetration (first order; exact closed form).
    step = 1e-3 * D[0] / np.linalg.norm(D[0])
    d_plus, _ = checker.signed_distances(ur10_data, q + step, False)
    assert d_plus[0] > d[0]


def test_jacobian_finite_when_touching(ur10, ur10_data):
    tip = LinkCapsule("wrist_3_link", ur10.frame_id("wrist_3_link"), [0, 0.0922, 0], [0, 0.0922, 0], 0.03)
    q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
    p = _world(ur10, ur10_data, q, "wrist_3_link", tip.p0)
    # The sphere's centre on the box's top face: core distance 0 -> deep-penetration path.
    box = Box(center=p - [0.0, 0.0, 0.05], size=(0.4, 0.4, 0.1), name="box")
    checker = ArmCollisionChecker(ur10, [tip], [box])
    d, D = checker.signed_distances(ur10_data, q)
    assert d[0] == pytest.approx(-0.03, abs=1e-6) and np.all(np.isfinite(D))
    assert CORE_CONTACT_TOL > 0.0


def test_far_obstacle(ur10, ur10_data, capsules, rng):
    far = Sphere((50.0, 0.0, 0.0), 1.0, name="far")
    checker = ArmCollisionChecker(ur10, capsules, [far])
    q = ur10.random_configuration(rng)
    d, D = checker.signed_distances(ur10_data, q)
    assert np.all(d > 47.0) and np.all(d < 50.0) and np.all(np.isfinite(D))
    np.testing.assert_allclose(D, _fd(checker, ur10_data, q), atol=TOL)


def test_rotated_base_gives_the_same_distances(ur10, capsules, rng):
    rotated = RobotModel.ur10(base_frame="base")  # base_link turned by 180 deg about z
    caps_r = derive_link_capsules(rotated)
    Rz = np.diag([-1.0, -1.0, 1.0])
    obstacles = [TABLE, Cylinder((0.5, -0.3, 0.4), 0.15, 0.7, name="post")]
    moved = [
        Box(Rz @ TABLE.center, TABLE.size, name="table_top"),
        Cylinder(Rz @ obstacles[1].center, 0.15, 0.7, name="post"),
    ]
    checker = ArmCollisionChecker(ur10, capsules, obstacles)
    checker_r = ArmCollisionChecker(rotated, caps_r, moved)
    data, data_r = ur10.create_data(), rotated.create_data()
    for _ in range(10):
        q = ur10.random_configuration(rng)
        d, D = checker.signed_distances(data, q)
        d_r, D_r = checker_r.signed_distances(data_r, q)
        np.testing.assert_allclose(d_r, d, atol=1e-12)
        np.testing.assert_allclose(D_r, D, atol=1e-10)


# ---------------------------------------------------------------------------- bookkeeping
def test_empty_obstacle_list(ur10, ur10_data, capsules):
    checker = ArmCollisionChecker(ur10, capsules, [])
    d, D = checker.signed_distances(ur10_data, np.zeros(6))
    assert d.shape == (0,) and D.shape == (0, 6) and checker.n_pairs == 0 and checker.pair_names == []
    d, D = checker.signed_distances(ur10_data, np.zeros(6), with_jacobian=False)
    assert d.shape == (0,) and D is None
    assert checker.min_clearance(ur10_data, np.zeros(6)) == (float("inf"), "", "")


def test_pair_order_min_clearance_and_with_obstacles(ur10, ur10_data, capsules):
    ball = Sphere((0.5, 0.3, 0.4), 0.2, name="ball")
    checker = ArmCollisionChecker(ur10, capsules, [TABLE, ball])
    assert checker.n_pairs == 2 * len(capsules)
    assert checker.pair_names[:3] == [
        ("shoulder_link", "table_top"),
        ("shoulder_link", "ball"),
        ("upper_arm_link", "table_top"),
    ]
    q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
    d, D = checker.signed_distances(ur10_data, q, with_jacobian=True)
    d2, none = checker.signed_distances(ur10_data, q, with_jacobian=False)
    assert none is None
    np.testing.assert_allclose(d, d2, atol=1e-10)  # closed form vs coal's GJK
    clearance, link, obstacle = checker.min_clearance(ur10_data, q)
    k = int(np.argmin(d2))
    assert clearance == d2[k] and (link, obstacle) == checker.pair_names[k]
    only_ball = checker.with_obstacles([ball])
    assert only_ball.pair_names == [(c.link, "ball") for c in capsules]
    np.testing.assert_allclose(only_ball.signed_distances(ur10_data, q)[0], d[1::2], atol=0)


def test_invalid_inputs(ur10, ur10_data, capsules):
    checker = ArmCollisionChecker(ur10, capsules, [TABLE])
    for bad in (np.zeros(5), np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])):
        with pytest.raises(InvalidInputError):
            checker.signed_distances(ur10_data, bad)
    with pytest.raises(InvalidInputError):
        ArmCollisionChecker(ur10, capsules, ["box:1,2,3,1,1,1"])
    with pytest.raises(InvalidInputError):
        ArmCollisionChecker(ur10, [LinkCapsule("forearm_link", 3, [0, 0, 0], [0, 0, 1], 0.1)], [TABLE])
    with pytest.raises(InvalidInputError):
        ArmCollisionChecker(
            ur10, [LinkCapsule("base_link", ur10.frame_id("base_link"), [0, 0, 0], [0, 0, 1], 0.1)], [TABLE]
        )
