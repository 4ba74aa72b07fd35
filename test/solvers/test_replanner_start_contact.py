"""iSAM2 replans of a start whose capsules overlap while its meshes are apart (METHOD.md section 26)."""

import numpy as np
import pytest

from manip_planner.collision.start_contact import self_clearance_along
from manip_planner.io.collision_meshes import load_collision_meshes
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import START_CONTACT_APART
from manip_planner.solvers.replanner import Replanner

#: A UR10 start in capsule contact whose meshes are apart (METHOD.md section 26).
APART = list(START_CONTACT_APART.start_q)
APART_GOAL = list(START_CONTACT_APART.goal_position)
PAIR = frozenset(("forearm_link", "wrist_2_link"))


@pytest.fixture(scope="module")
def planner():
    robot = load_joint_limits("", RobotModel.ur10())
    return Planner(robot, collision_meshes=load_collision_meshes(robot))


def _capsule_overlap(planner, positions):
    """Per sample: does a capsule pair of the start-contact links overlap?"""
    sc = planner.self_checker
    d, _ = sc.signed_distances_batch(planner._data, positions, with_jacobian=False)
    cols = [k for k, names in enumerate(sc.pair_names) if frozenset(names) == PAIR]
    return np.any(np.asarray(d)[:, cols] < 0.0, axis=1)


def test_replans_keep_the_start_contacts_while_the_capsules_overlap(planner):
    req = PlanRequest(start_q=APART, goal_position=APART_GOAL, use_singularity=False, allowed_planning_time=120.0)
    rp = Replanner(planner, req)
    assert rp.result.success, rp.result.message
    assert rp.start_contacts is not None and PAIR in rp.start_contacts.link_pairs
    # a replan from the start (pinned to it) with a moved goal: its samples begin in capsule
    # contact, so on capsules alone it would be a self-collision
    rp.fix_state(0, np.array(APART), np.zeros(6))
    rp.move_goal(np.asarray(APART_GOAL) + [0.0, 0.0, 0.03])
    result = rp.update()
    Q = result.sampled.positions
    over = _capsule_overlap(planner, Q)
    assert over[0] and not over[-1]
    assert planner.self_checker.min_clearance_along(planner._data, Q)[0] < 0.0
    assert result.success, result.message
    assert result.min_self_clearance_m >= 0.0
    assert result.min_self_clearance_m == pytest.approx(
        self_clearance_along(planner.self_checker, planner._data, Q, rp.start_contacts)[0], abs=1e-12
    )
    # the meshes stay apart wherever the capsules were let overlap
    assert planner.mesh_distance.distances(Q[over], *sorted(PAIR)).min() > 0.0


def test_a_replan_pinned_past_the_contact_is_judged_on_capsules(planner):
    req = PlanRequest(start_q=APART, goal_position=APART_GOAL, use_singularity=False, allowed_planning_time=120.0)
    rp = Replanner(planner, req)
    X = rp.result.trajectory.states
    over = _capsule_overlap(planner, X[:, :6])
    k = int(np.flatnonzero(~over)[0]) + 1  # a support after the capsules separated
    rp.fix_state(k, X[k, :6], X[k, 6:])
    rp.move_goal(np.asarray(APART_GOAL) + [0.02, 0.0, 0.0])
    result = rp.update()
    assert result.success, result.message
    Q = result.sampled.positions
    judged = self_clearance_along(planner.self_checker, planner._data, Q, rp.start_contacts)
    # where no start-contact capsules overlap any more, the clearance is the capsule one
    tail = Q[~_capsule_overlap(planner, Q)]
    assert judged[0] <= planner.self_checker.min_clearance_along(planner._data, tail)[0] + 1e-12
    assert result.min_self_clearance_m == pytest.approx(judged[0], abs=1e-12)
