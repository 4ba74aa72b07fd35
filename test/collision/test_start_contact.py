"""Starts whose capsules overlap, decided on the collision meshes (METHOD.md section 26)."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.collision.start_contact import LinkMeshDistance, StartContacts, decide_start, self_clearance_along
from manip_planner.exceptions import InvalidInputError, StartInSelfCollisionError
from manip_planner.io.collision_meshes import load_collision_meshes
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import START_CONTACT_APART, START_CONTACT_TOUCHING

#: UR10 starts in capsule contact (METHOD.md section 26).
APART = list(START_CONTACT_APART.start_q)
APART_GOAL = list(START_CONTACT_APART.goal_position)
TOUCHING = list(START_CONTACT_TOUCHING.start_q)


@pytest.fixture(scope="module")
def robot():
    from manip_planner.kinematics.robot_model import RobotModel

    return load_joint_limits("", RobotModel.ur10())


@pytest.fixture(scope="module")
def meshes(robot):
    return load_collision_meshes(robot)


@pytest.fixture(scope="module")
def planner(robot, meshes):
    return Planner(robot, collision_meshes=meshes)


def _pinocchio_pair_distance(robot, geom, q, link_a, link_b):
    """The same distance through pinocchio's own computeDistances (an independent path)."""
    g = geom.copy()
    model = robot.pin_model
    joint = {name: model.frames[model.getFrameId(name)].parentJoint for name in (link_a, link_b)}
    objs = {name: [k for k, o in enumerate(g.geometryObjects) if o.parentJoint == joint[name]] for name in joint}
    for i in objs[link_a]:
        for j in objs[link_b]:
            g.addCollisionPair(pin.CollisionPair(i, j))
    gd = pin.GeometryData(g)
    pin.computeDistances(model, model.createData(), g, gd, np.asarray(q, float))
    return min(r.min_distance for r in gd.distanceResults)


def test_link_mesh_distance_matches_pinocchio(robot, meshes, rng):
    dist = LinkMeshDistance(robot, meshes)
    lo, hi = np.maximum(robot.limits.lower, -np.pi), np.minimum(robot.limits.upper, np.pi)
    Q = rng.uniform(lo, hi, size=(5, robot.n_dof))
    for a, b in (("forearm_link", "wrist_3_link"), ("base_link", "upper_arm_link"), ("shoulder_link", "wrist_2_link")):
        d = dist.distances(Q, a, b)
        assert d.shape == (5,)
        for q, dk in zip(Q, d):
            assert dk == pytest.approx(_pinocchio_pair_distance(robot, meshes, q, a, b), abs=1e-9)


def test_link_mesh_distance_rejects_bad_input(robot, meshes):
    with pytest.raises(InvalidInputError):
        LinkMeshDistance(robot, "meshes.urdf")
    dist = LinkMeshDistance(robot, meshes)
    with pytest.raises(InvalidInputError):
        dist.distances(np.zeros(5), "forearm_link", "wrist_3_link")
    with pytest.raises(InvalidInputError):
        dist.distances(np.zeros(6), "forearm_link", "no_such_link")


def test_decide_start(planner):
    sc, data = planner.self_checker, planner._data
    assert (
        sc.min_clearance(data, APART)[0]
        < 0.0
        < planner.mesh_distance.distances(APART, "forearm_link", "wrist_2_link")[0]
    )
    # without meshes: refused as before
    with pytest.raises(StartInSelfCollisionError) as info:
        decide_start(sc, None, data, np.array(APART))
    assert info.value.mesh_distance_m is None
    contacts = decide_start(sc, planner.mesh_distance, data, np.array(APART))
    assert frozenset(("forearm_link", "wrist_2_link")) in contacts.link_pairs
    assert all(v > 0.0 for v in contacts.start_mesh_distance.values())
    for k in contacts.capsule_pairs:
        assert frozenset(sc.pair_names[k]) in contacts.link_pairs
    # the meshes touch: refused, with the mesh distance in the error
    with pytest.raises(StartInSelfCollisionError) as info:
        decide_start(sc, planner.mesh_distance, data, np.array(TOUCHING))
    assert info.value.mesh_distance_m is not None and info.value.mesh_distance_m <= 0.0
    assert "so do their meshes" in str(info.value)
    # a start clear of every capsule needs no decision
    assert decide_start(sc, planner.mesh_distance, data, np.array([0.0, -1.2, 1.0, -1.4, -1.5, 0.0])) is None


def test_self_clearance_along_uses_meshes_only_where_the_start_pair_overlaps(planner):
    sc, data = planner.self_checker, planner._data
    req = PlanRequest(start_q=APART, goal_position=APART_GOAL, use_singularity=False, allowed_planning_time=120.0)
    contacts = planner.prepare(req).start_contacts
    Q = planner.plan(req).sampled.positions
    plain = sc.min_clearance_along(data, Q)
    assert self_clearance_along(sc, data, Q, None) == plain
    judged = self_clearance_along(sc, data, Q, contacts)
    assert plain[0] < 0.0 <= judged[0]
    d, _ = sc.signed_distances_batch(data, Q, with_jacobian=False)
    cols = list(contacts.capsule_pairs)
    over = np.any(d[:, cols] < 0.0, axis=1)
    assert over[0] and not over[-1]
    # expected: capsule distances, with the mesh distance where a start pair's capsules overlap
    expected = d.copy()
    a, b = sc.pair_names[cols[0]]
    dm = planner.mesh_distance.distances(Q[over], a, b)
    for c in cols:
        expected[np.flatnonzero(over), c] = dm
    assert judged[0] == pytest.approx(expected.min(), abs=1e-12)


def test_a_start_pair_whose_meshes_touch_keeps_its_capsule_distance(planner):
    sc, data = planner.self_checker, planner._data
    key = frozenset(("forearm_link", "wrist_3_link"))
    cols = [k for k, names in enumerate(sc.pair_names) if frozenset(names) == key]
    contacts = StartContacts([key], cols, {key: 0.01}, planner.mesh_distance)
    q = np.array(TOUCHING)
    assert planner.mesh_distance.distances(q, *sorted(key))[0] <= 0.0
    assert self_clearance_along(sc, data, q[None, :], contacts) == sc.min_clearance_along(data, q[None, :])
    assert sc.min_clearance(data, q)[0] < 0.0


def test_planner_plans_a_start_whose_meshes_are_apart(robot, planner):
    req = PlanRequest(start_q=APART, goal_position=APART_GOAL, use_singularity=False, allowed_planning_time=120.0)
    with pytest.raises(StartInSelfCollisionError):
        Planner(robot).plan(req)
    problem = planner.prepare(req)
    assert problem.start_contacts is not None
    result = planner.plan(req)
    assert result.success, result.message
    assert result.min_self_clearance_m >= 0.0
    # the start pair's capsules do overlap along the first samples: the meshes decided them
    clear, *_ = planner.self_checker.min_clearance_along(planner._data, result.sampled.positions)
    assert clear < 0.0
    # the mesh distance of the start pair never drops below zero on the samples
    dm = planner.mesh_distance.distances(result.sampled.positions, "forearm_link", "wrist_2_link")
    assert dm.min() > 0.0
    # variants keep the meshes
    assert planner.with_config(planner.config).collision_meshes is planner.collision_meshes
    assert planner.with_obstacles(()).collision_meshes is planner.collision_meshes
