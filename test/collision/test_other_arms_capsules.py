"""Capsules of arms that are sub-chains of a bigger robot (links fixed to the base)."""

import numpy as np
import pinocchio as pin

from manip_planner.cli.arm_sweep import ARMS, load_arm
from manip_planner.collision.capsules import derive_link_capsules


def test_fixed_mesh_link_spans_to_its_own_child():
    # PR2's locked right arm: r_shoulder_pan_link is a mesh link fixed to the base; its
    # capsule runs to its child r_shoulder_lift_link, not to the planned left shoulder joint
    robot = load_arm(ARMS["pr2_left"])
    model = robot.pin_model
    caps = {c.link: c for c in derive_link_capsules(robot, include_fixed=True)}
    cap = caps["r_shoulder_pan_link"]
    frame = model.frames[model.getFrameId("r_shoulder_pan_link", pin.FrameType.BODY)]
    child = model.frames[model.getFrameId("r_shoulder_lift_link", pin.FrameType.BODY)]
    assert np.allclose(cap.p1, frame.placement.actInv(child.placement.translation))
    left_shoulder = frame.placement.actInv(model.jointPlacements[1].translation)
    assert np.linalg.norm(left_shoulder - cap.p1) > 0.3


def test_pr2_left_arm_is_clear_of_its_body_at_random_clear_configurations():
    from manip_planner.planner import Planner

    robot = load_arm(ARMS["pr2_left"])
    planner = Planner(robot)
    data = robot.create_data()
    rng = np.random.default_rng(0)
    clear = [planner.self_checker.min_clearance(data, robot.random_configuration(rng))[0] > 0 for _ in range(40)]
    # with the capsule to the left shoulder every configuration touched the right shoulder
    assert sum(clear) >= 10
