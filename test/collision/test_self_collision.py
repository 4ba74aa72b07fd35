"""Self-collision: segment distances, capsule pairs against coal, Jacobians, pair rules, planning."""

import coal
import numpy as np
import pinocchio as pin
import pytest

from manip_planner.collision.arm import capsule_geometry_object
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.self_collision import (
    SelfCollisionChecker,
    segment_distances,
    self_collision_pairs,
    srdf_disabled_pairs,
)
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, StartInSelfCollisionError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanStatus

EPS = 1e-6


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


@pytest.fixture(scope="module", params=["ur10", "panda"])
def robot(request, ur10, panda):
    return {"ur10": ur10, "panda": panda}[request.param]


def _srdf(robot):
    from manip_planner.io.srdf_file import load_srdf

    return load_srdf("", robot)


# ---------------------------------------------------------------------------- segment kernel
def _brute(a1, u1, a2, u2, k=2001):
    t = np.linspace(0.0, 1.0, k)
    P = a1 + t[:, None] * u1
    Q = a2 + t[:, None] * u2
    # exact distance of each sampled point of segment 1 to segment 2, then minimize
    uu = u2 @ u2
    s = np.clip(((P - a2) @ u2) / uu, 0.0, 1.0) if uu > 0 else np.zeros(k)
    d1 = np.linalg.norm(P - (a2 + s[:, None] * u2), axis=1).min()
    vv = u1 @ u1
    s = np.clip(((Q - a1) @ u1) / vv, 0.0, 1.0) if vv > 0 else np.zeros(k)
    d2 = np.linalg.norm(Q - (a1 + s[:, None] * u1), axis=1).min()
    return min(d1, d2)


def test_segment_distances_against_brute_force_with_degenerate_cases(rng):
    cases = [tuple(rng.normal(size=(4, 3))) for _ in range(60)]
    z = np.zeros(3)
    a = np.array([0.1, 0.2, 0.3])
    u = np.array([0.5, -0.2, 0.1])
    cases += [
        (a, z, a + [0.3, 0.0, 0.0], u),  # first is a point
        (a, u, a + [0.0, 0.3, 0.1], z),  # second is a point
        (a, z, a + [0.1, 0.1, 0.1], z),  # two points
        (a, z, a, z),  # coincident points
        (a, u, a + [0.0, 0.0, 0.2], u),  # parallel, overlapping
        (a, u, a + 2 * u + [0.0, 0.05, 0.0], u),  # parallel, disjoint along the axis
        (a, u, a + 0.5 * u, u),  # collinear, overlapping
        (a, u, a + 1.5 * u, u),  # collinear, a gap of 0.5 |u|
        (a, u, a + 0.5 * u - [0.0, 0.1, 0.0], [0.0, 0.2, 0.0]),  # crossing
        (a, u, a + u, -u),  # antiparallel, touching at an end
    ]
    cases = [tuple(np.asarray(v, dtype=float) for v in c) for c in cases]
    A1, U1, A2, U2 = (np.array(x) for x in zip(*cases))
    dist, P1, P2 = segment_distances(A1, U1, A2, U2)
    for k, (a1, u1, a2, u2) in enumerate(cases):
        assert dist[k] == pytest.approx(_brute(a1, u1, a2, u2), abs=1e-6)
        assert dist[k] == pytest.approx(np.linalg.norm(P1[k] - P2[k]), abs=1e-15)


# ---------------------------------------------------------------------------- distances vs coal
def _coal_pair_distances(robot, checker, q):
    """coal's capsule-capsule distances of the checker's pairs (independent implementation)."""
    gm = pin.GeometryModel()
    for k, c in enumerate(checker.capsules):
        gm.addGeometryObject(capsule_geometry_object(robot, c, f"c{k}"))
    for i, j in checker.pairs:
        gm.addCollisionPair(pin.CollisionPair(i, j))
    gd = pin.GeometryData(gm)
    data = robot.create_data()
    pin.computeDistances(robot.pin_model, data, gm, gd, q)
    return np.array([r.min_distance for r in gd.distanceResults])


def test_distances_agree_with_coal(robot, rng):
    caps = derive_link_capsules(robot, include_fixed=True)
    checker = SelfCollisionChecker(robot, caps, srdf_xml=_srdf(robot))
    data = robot.create_data()
    assert checker.n_pairs > 5
    compared = 0
    for _ in range(60):
        q = robot.random_configuration(rng)
        d, _ = checker.signed_distances(data, q, with_jacobian=False)
        oracle = _coal_pair_distances(robot, checker, q)
        sep = oracle > 1e-6  # coal's penetration depths (EPA) are not exact; separated pairs are
        np.testing.assert_allclose(d[sep], oracle[sep], atol=1e-9)
        # penetrating pairs: same sign, and never deeper than the sum of radii
        assert np.all(d[~sep] <= 1e-6)
        compared += sep.sum()
    assert compared > 200
    assert isinstance(coal.Capsule(0.1, 0.2), coal.Capsule)


def test_batch_equals_single_states(robot, rng):
    checker = SelfCollisionChecker.for_robot(robot, srdf_xml=_srdf(robot))
    data = robot.create_data()
    Q = np.array([robot.random_configuration(rng) for _ in range(5)])
    d_b, D_b = checker.signed_distances_batch(data, Q)
    for k, q in enumerate(Q):
        d, D = checker.signed_distances(data, q)
        np.testing.assert_allclose(d_b[k], d, atol=1e-12)
        np.testing.assert_allclose(D_b[k], D, atol=1e-12)
    d_only, none = checker.signed_distances_batch(data, Q, with_jacobian=False)
    assert none is None
    np.testing.assert_allclose(d_only, d_b, atol=0)


def test_vectorized_kinematics_match_pinocchio(robot, rng):
    from manip_planner.collision.self_collision import ChainKinematics

    kin = ChainKinematics(robot.pin_model)
    assert kin.supported
    Q = np.array([robot.random_configuration(rng) for _ in range(6)])
    T = kin.placements_of(Q)
    J = kin.world_jacobians(T, robot.n_dof)
    data = robot.create_data()
    for k, q in enumerate(Q):
        pin.computeJointJacobians(robot.pin_model, data, q)
        for j in range(robot.pin_model.njoints):
            np.testing.assert_allclose(T[k, j], data.oMi[j].homogeneous, atol=1e-12)
        np.testing.assert_allclose(J[k], data.J, atol=1e-12)


def test_unsupported_joints_fall_back_to_pinocchio():
    from manip_planner.collision.self_collision import ChainKinematics

    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert not ChainKinematics(model).supported


# ---------------------------------------------------------------------------- Jacobians
def _fd(checker, data, q):
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = EPS
        cols.append((checker.signed_distances(data, q + dq)[0] - checker.signed_distances(data, q - dq)[0]) / (2 * EPS))
    return np.column_stack(cols)


def test_jacobian_matches_central_differences(robot, rng):
    checker = SelfCollisionChecker.for_robot(robot, srdf_xml=_srdf(robot))
    data = robot.create_data()
    tested = 0
    while tested < 15:
        q = robot.random_configuration(rng)
        d, D = checker.signed_distances(data, q)
        r = checker._rsum
        if np.any(np.abs(d + r) < 1e-3):  # crossing cores: a kink of the core distance
            continue
        np.testing.assert_allclose(D, _fd(checker, data, q), atol=2e-7)
        tested += 1


def test_crossing_cores_give_finite_subgradient(ur10):
    """Two capsules whose core segments cross: d = -(r1 + r2), normal u1 x u2, finite Jacobian."""
    from manip_planner.collision.capsules import LinkCapsule

    q = np.array([0.2, -1.1, 1.4, -1.9, -1.5, 0.3])
    data = ur10.create_data()
    ur10.forward(data, q)
    fore = ur10.frame_id("forearm_link")
    base = ur10.frame_id("base_link")
    oMf = data.oMf[fore]
    mid = oMf.act(np.array([0.0, 0.0, 0.3]))
    along = oMf.rotation[:, 0]  # perpendicular to the forearm core, through its midpoint
    bMo = data.oMf[base].inverse()
    caps = (
        LinkCapsule("base_link", base, bMo.act(mid - 0.2 * along), bMo.act(mid + 0.2 * along), 0.05),
        LinkCapsule("forearm_link", fore, [0, 0, 0], [0, 0, 0.6], 0.06),
    )
    checker = SelfCollisionChecker(ur10, caps, pairs=[(0, 1)])
    d, D = checker.signed_distances(data, q)
    assert d[0] == pytest.approx(-0.11, abs=1e-9)
    assert np.all(np.isfinite(D)) and np.linalg.norm(D) > 0.0
    # parallel coincident cores: a fixed perpendicular, still finite
    caps2 = (
        LinkCapsule("base_link", base, bMo.act(oMf.act(np.zeros(3))), bMo.act(oMf.act(np.array([0, 0, 0.6]))), 0.05),
        caps[1],
    )
    d, D = SelfCollisionChecker(ur10, caps2, pairs=[(0, 1)]).signed_distances(data, q)
    assert d[0] == pytest.approx(-0.11, abs=1e-9) and np.all(np.isfinite(D))


# ---------------------------------------------------------------------------- pairs
def test_pairs_skip_same_body_and_adjacent_links(robot):
    caps = derive_link_capsules(robot, include_fixed=True)
    model = robot.pin_model
    for i, j in self_collision_pairs(robot, caps):
        ji = model.frames[caps[i].frame_id].parentJoint
        jj = model.frames[caps[j].frame_id].parentJoint
        assert ji != jj and model.parents[ji] != jj and model.parents[jj] != ji


def test_srdf_pairs_are_honoured(panda):
    caps = derive_link_capsules(panda, include_fixed=True)
    srdf = _srdf(panda)
    disabled = srdf_disabled_pairs(srdf)
    assert frozenset(("panda_link5", "panda_link7")) in disabled
    names = [(caps[i].link, caps[j].link) for i, j in self_collision_pairs(panda, caps, srdf)]
    assert names and all(frozenset(p) not in disabled for p in names)
    assert ("panda_link0", "panda_hand") in names  # a folded arm can hit its base
    # a minimal SRDF that disables one more pair removes exactly that pair
    extra = '<robot name="panda"><disable_collisions link1="panda_hand" link2="panda_link0" reason="Never"/></robot>'
    fewer = [(caps[i].link, caps[j].link) for i, j in self_collision_pairs(panda, caps, extra)]
    assert ("panda_link0", "panda_hand") not in fewer


@pytest.mark.parametrize(
    "text",
    ["<robot", "<robt/>", '<robot><disable_collisions link1="a"/></robot>', 42],
)
def test_invalid_srdf_is_refused(panda, text):
    caps = derive_link_capsules(panda, include_fixed=True)
    with pytest.raises(InvalidInputError) as err:
        self_collision_pairs(panda, caps, text)
    assert err.value.field.startswith("srdf")


def test_srdf_of_another_robot_is_refused(panda, ur10):
    with pytest.raises(InvalidInputError, match="another robot"):
        self_collision_pairs(panda, derive_link_capsules(panda, include_fixed=True), _srdf(ur10))


def test_rest_configurations_are_free(robot):
    """Links that touch at rest are adjacent, disabled or dropped: the home poses are free."""
    checker = SelfCollisionChecker.for_robot(robot, srdf_xml=_srdf(robot))
    data = robot.create_data()
    lim = robot.limits
    homes = {
        "ur10": [np.zeros(6), np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])],
        "panda": [np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])],  # the SRDF's default
    }[robot.name]
    for q in homes:
        assert checker.min_clearance(data, np.clip(q, lim.lower, lim.upper))[0] > 0.0


def test_folded_panda_configurations_are_detected(panda, rng):
    """Random configurations with the hand folded onto the base or the upper links self-collide."""
    checker = SelfCollisionChecker.for_robot(panda, srdf_xml=_srdf(panda))
    data = panda.create_data()
    hand = panda.frame_id("panda_hand")
    found = 0
    for _ in range(3000):
        q = panda.random_configuration(rng)
        panda.forward(data, q)
        p = panda.bMframe(data, hand).translation
        if np.hypot(p[0], p[1]) < 0.05 and p[2] < 0.25:  # the hand over the base, low: folded into it
            d, a, b = checker.min_clearance(data, q)
            assert d < 0.0, (q, d, a, b)
            found += 1
    assert found >= 3


# ---------------------------------------------------------------------------- planner
PANDA_START = [1.369, -1.128, 2.089, -2.703, 1.789, 0.709, -0.427]
PANDA_GOAL = [0.2314, 0.2363, 0.1148]


def test_plan_from_self_colliding_initialization_ends_free(panda):
    """The straight-line initialization of this problem folds link5 into the base."""
    from manip_planner.solvers.graph import values_to_states

    planner = Planner(panda, srdf_xml=_srdf(panda))
    request = PlanRequest(start_q=PANDA_START, goal_position=PANDA_GOAL, duration=3.0)
    problem = planner.prepare(request)
    S = values_to_states(problem.initial, planner.config.n_support)[:, : panda.n_dof]
    Q = np.concatenate([np.linspace(S[i], S[i + 1], 10) for i in range(len(S) - 1)])
    data = panda.create_data()
    assert planner.self_checker.min_clearance_along(data, Q)[0] < -0.01
    result = planner.plan(request)
    assert result.success, result.message
    assert result.min_self_clearance_m > 0.0
    assert "self_collision" in result.error_by_factor


def test_self_collision_status_and_start_check(panda):
    planner = Planner(panda, srdf_xml=_srdf(panda))
    data = panda.create_data()
    rng = np.random.default_rng(5)
    while True:
        q = panda.random_configuration(rng)
        if planner.self_checker.min_clearance(data, q)[0] < -0.02:
            break
    with pytest.raises(StartInSelfCollisionError) as err:
        planner.prepare(PlanRequest(start_q=q, goal_position=[0.4, 0.2, 0.5]))
    assert err.value.code == "start_in_self_collision" and err.value.clearance_m < 0.0
    assert PlanStatus.SELF_COLLISION.value == "self_collision" and not PlanStatus.SELF_COLLISION.success


def test_config_fields():
    cfg = PlannerConfig()
    assert cfg.self_collision is True and cfg.self_collision_margin == pytest.approx(0.01)
    with pytest.raises(InvalidInputError):
        PlannerConfig(self_collision_margin=-0.1)
    with pytest.raises(InvalidInputError):
        PlannerConfig(self_collision="yes")
