"""Vectorized segment-primitive kernels and the batched checkers against the scalar kernels and coal."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.collision import primitive_batch as pb
from manip_planner.collision import primitive_distance as sd
from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.collision.capsule_batch import CapsuleKinematics, cross_rows
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.collision.self_collision import SelfCollisionChecker

EPS = 1e-6  # rad, central differences


def _segments(rng, M, spread=1.0):
    """Random segments with degenerate ones mixed in: zero length, axis-parallel, along an axis."""
    a = rng.uniform(-spread, spread, size=(M, 3))
    u = rng.normal(scale=0.6, size=(M, 3))
    u[::7] = 0.0  # points
    u[1::7, rng.integers(0, 3)] = 0.0  # parallel to a face
    u[2::7, :2] = 0.0  # along z
    a[3::7, 0] = 0.25  # starting on a face plane of the box [-0.25, 0.25] x ...
    return a, u


def _scalar_distance(kind, a, u, params, t):
    s = [a[i] + t * u[i] for i in range(3)]
    c = sd.closest_on_obstacle(kind, s, params)
    return float(np.linalg.norm(np.subtract(s, c)))


@pytest.mark.parametrize("kind", [sd.BOX, sd.SPHERE, sd.CYLINDER])
def test_nearest_parameters_equal_the_scalar_kernels(kind, rng):
    a, u = _segments(rng, 700)
    M = a.shape[0]
    if kind == sd.BOX:
        params = np.tile([0.25, 0.4, 0.1], (M, 1))
        t = pb.box_parameters(a, u, params)
    elif kind == sd.SPHERE:
        params = np.tile([0.3], (M, 1))
        t = pb.sphere_parameters(a, u)
    else:
        params = np.tile([0.2, 0.35], (M, 1))
        t = pb.cylinder_parameters(a, u, params[:, 0], params[:, 1])
    assert np.all((t >= 0.0) & (t <= 1.0))
    for k in range(M):
        p = params[k].tolist()
        t_ref = sd.nearest_parameter(kind, a[k].tolist(), u[k].tolist(), p)
        # the minimizer is unique up to flat pieces: compare the distances it gives
        assert _scalar_distance(kind, a[k], u[k], p, t[k]) == pytest.approx(
            _scalar_distance(kind, a[k], u[k], p, t_ref), abs=1e-12
        )


def test_closest_points_equal_the_scalar_kernels(rng):
    s = rng.uniform(-1, 1, size=(300, 3))
    h = np.tile([0.25, 0.4, 0.1], (300, 1))
    R, half = np.full(300, 0.2), np.full(300, 0.35)
    box, cyl = pb.closest_on_boxes(s, h), pb.closest_on_cylinders(s, R, half)
    for k in range(300):
        np.testing.assert_allclose(box[k], sd.closest_on_obstacle(sd.BOX, s[k].tolist(), h[k].tolist()), atol=1e-15)
        np.testing.assert_allclose(cyl[k], sd.closest_on_obstacle(sd.CYLINDER, s[k].tolist(), [0.2, 0.35]), atol=1e-15)


def test_box_deep_batch_equals_the_scalar_formula(rng):
    h = np.array([0.25, 0.4, 0.1])
    a = rng.uniform(-1, 1, size=(500, 3)) * h  # start inside the box
    u = rng.normal(scale=0.5, size=(500, 3))
    u[::5, 1:] = 0.0  # along x
    u[1::5] = 0.0  # a point inside
    value, t, n = pb.box_deep_batch(a, u, np.tile(h, (500, 1)))
    for k in range(500):
        v_ref, t_ref, n_ref = sd.box_deep(a[k].tolist(), u[k].tolist(), h.tolist())
        assert value[k] == pytest.approx(v_ref, abs=1e-15) and value[k] <= 0.0
        assert t[k] == pytest.approx(t_ref, abs=1e-12)
        np.testing.assert_allclose(n[k], n_ref, atol=1e-15)


def test_cross_rows():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 3))
    np.testing.assert_allclose(cross_rows(a, b), np.cross(a, b), atol=1e-15)


# ---------------------------------------------------------------------------- batched checkers
OBSTACLES = (
    Box(center=(0.6, -0.1, 0.5), size=(0.6, 0.6, 0.05), name="table"),
    Sphere(center=(0.4, 0.4, 0.7), radius=0.15, name="ball"),
    Cylinder(center=(0.2, -0.6, 0.4), radius=0.1, length=0.8, name="post"),
)


@pytest.fixture(scope="module")
def arm(ur10):
    return ArmCollisionChecker(ur10, derive_link_capsules(ur10), OBSTACLES)


def _reference_pair(robot, data, capsule, obstacle, q):
    """Closed-form distance of one capsule-obstacle pair with pinocchio kinematics and the scalar kernels."""
    robot.forward(data, q)
    a = robot.bMframe(data, capsule.frame_id).act(np.asarray(capsule.p0, dtype=float))
    b = robot.bMframe(data, capsule.frame_id).act(np.asarray(capsule.p1, dtype=float))
    a_o, u = (a - obstacle.center).tolist(), (b - a).tolist()
    if isinstance(obstacle, Box):
        kind, params, offset = sd.BOX, (0.5 * obstacle.size).tolist(), 0.0
    elif isinstance(obstacle, Sphere):
        kind, params, offset = sd.SPHERE, [obstacle.radius], obstacle.radius
    else:
        kind, params, offset = sd.CYLINDER, [obstacle.radius, 0.5 * obstacle.length], 0.0
    t = sd.nearest_parameter(kind, a_o, u, params)
    return _scalar_distance(kind, a_o, u, params, t) - offset - capsule.radius


def test_evaluate_equals_scalar_closed_forms_and_coal(ur10, arm, rng):
    Q = np.array([ur10.random_configuration(rng) for _ in range(60)])
    d = arm.evaluate(Q).d
    data = ur10.create_data()
    C, O = len(arm.capsules), len(arm.obstacles)
    checked = 0
    for k in range(Q.shape[0]):
        coal = arm.signed_distances(data, Q[k], with_jacobian=False)[0]  # pinocchio + coal, separated pairs
        for p in range(C * O):
            ref = _reference_pair(ur10, data, arm.capsules[p // O], arm.obstacles[p % O], Q[k])
            if ref > 1e-3:  # apart: the core does not touch the obstacle, closed form and coal both exact
                assert d[k, p] == pytest.approx(ref, abs=1e-12)
                assert d[k, p] == pytest.approx(coal[p], abs=1e-9)
                checked += 1
    assert checked > 500


def test_jacobian_rows_match_central_differences(ur10, arm, rng):
    tested = 0
    while tested < 8:
        q = ur10.random_configuration(rng)
        geometry = arm.evaluate(q[None])
        if np.min(np.abs(geometry.d)) < 1e-3:  # keep clear of contact kinks
            continue
        P = arm.n_pairs
        rows = arm.jacobian_rows(geometry, np.zeros(P, dtype=int), np.arange(P))
        fd = np.column_stack(
            [
                (arm.evaluate((q + EPS * e)[None]).d[0] - arm.evaluate((q - EPS * e)[None]).d[0]) / (2 * EPS)
                for e in np.eye(q.size)
            ]
        )
        np.testing.assert_allclose(rows, fd, atol=1e-7)
        tested += 1


def test_self_jacobian_rows_match_central_differences(ur10, rng):
    checker = SelfCollisionChecker.for_robot(ur10)
    tested = 0
    while tested < 8:
        Q = np.array([ur10.random_configuration(rng) for _ in range(3)])
        geometry = checker.evaluate(Q)
        if np.min(np.abs(geometry.d + checker._rsum)) < 1e-3:  # crossing cores: a kink
            continue
        states, pairs = np.divmod(np.arange(Q.shape[0] * checker.n_pairs), checker.n_pairs)
        rows = checker.jacobian_rows(geometry, states, pairs).reshape(Q.shape[0], checker.n_pairs, -1)
        for j in range(Q.shape[1]):
            dq = np.zeros(Q.shape[1])
            dq[j] = EPS
            fd = (checker.evaluate(Q + dq).d - checker.evaluate(Q - dq).d) / (2 * EPS)
            np.testing.assert_allclose(rows[:, :, j], fd, atol=2e-7)
        tested += 1


def test_rotated_base_batch_equals_per_state(rng):
    """A base frame rotated in pinocchio's world: the batched kernel rotates obstacles like the scalar path."""
    robot = RobotModelRotated.make()
    caps = derive_link_capsules(robot)
    checker = ArmCollisionChecker(robot, caps, OBSTACLES)
    assert checker._rotated
    data = robot.create_data()
    Q = np.array([robot.random_configuration(rng) for _ in range(20)])
    d = checker.evaluate(Q, cutoff=0.1).d
    for k in range(Q.shape[0]):
        coal = checker.signed_distances(data, Q[k], with_jacobian=False)[0]
        near = coal < 0.1
        np.testing.assert_allclose(d[k, near], coal[near], atol=1e-9)
        assert np.all(d[k, ~near] >= 0.1 - 1e-9)


class RobotModelRotated:
    """The UR10 with its base frame rotated in pinocchio's world (a robot on a turntable mount)."""

    @staticmethod
    def make():
        from manip_planner.kinematics.robot_model import RobotModel

        ur10 = RobotModel.ur10()
        model = ur10.pin_model.copy()
        R = pin.utils.rpyToMatrix(0.3, -0.2, 0.9)
        model.jointPlacements[1] = pin.SE3(R, np.array([0.1, 0.2, 0.3])) * model.jointPlacements[1]
        frame = model.frames[ur10.base_frame_id]
        frame.placement = pin.SE3(R, np.array([0.1, 0.2, 0.3])) * frame.placement
        model.frames[ur10.base_frame_id] = frame
        return RobotModel(model, ur10.base_frame, ur10.tool_frame)


def test_kinematics_fall_back_to_pinocchio_for_other_joints(ur10, rng):
    """A joint axis ChainKinematics does not handle (unaligned revolute) goes through pinocchio."""
    from manip_planner.kinematics.robot_model import RobotModel

    urdf = ur10.urdf_xml.replace('<axis xyz="0 1 0"', '<axis xyz="0 0.6 0.8"', 1)
    robot = RobotModel.from_urdf_string(urdf, tool_frame=ur10.tool_frame)
    caps = derive_link_capsules(ur10)
    kin = CapsuleKinematics(robot, caps)
    assert not kin._kin.supported
    Q = np.array([ur10.random_configuration(rng) for _ in range(4)])
    T = kin.placements(Q)
    J = kin.joint_jacobians(T, Q)
    model, data = robot.pin_model, robot.create_data()
    for k in range(Q.shape[0]):
        pin.computeJointJacobians(model, data, Q[k])
        for jj in range(model.njoints):
            np.testing.assert_allclose(T[k, jj], data.oMi[jj].homogeneous, atol=1e-12)
        np.testing.assert_allclose(J[k], data.J, atol=1e-12)
    # and the checker's batched distances equal its per-state ones there
    checker = ArmCollisionChecker(robot, derive_link_capsules(robot), OBSTACLES)
    d, D = checker.signed_distances_batch(None, Q)
    for k in range(Q.shape[0]):
        d1, D1 = checker.signed_distances(data, Q[k])
        np.testing.assert_allclose(d[k], d1, atol=1e-15)
        np.testing.assert_allclose(D[k], D1, atol=1e-15)


def test_min_clearance_along_is_the_exact_minimum(ur10, arm, rng):
    data = ur10.create_data()
    q0, q1 = ur10.random_configuration(rng), ur10.random_configuration(rng)
    for positions in (
        np.linspace(q0, q1, 97),
        np.array([ur10.random_configuration(rng) for _ in range(40)]),
        np.linspace(q0, q0, 3),
    ):
        clearance, link, obstacle, k = arm.min_clearance_along(data, positions)
        d = arm.evaluate(positions).d
        assert clearance == d.min()
        p = int(np.argmin(d[k]))
        assert (link, obstacle) == arm.pair_names[p] and d[k, p] == clearance
    assert arm.min_clearance_along(data, np.zeros((0, ur10.n_dof)))[0] == np.inf
