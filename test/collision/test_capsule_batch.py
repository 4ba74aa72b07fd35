"""ChainKinematics: batched placements and WORLD joint Jacobians against pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.collision.capsule_batch import ChainKinematics, shared_chain_kinematics
from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.kinematics.robot_model import RobotModel


def _mixed_chain() -> pin.Model:
    """Revolute and prismatic joints about every axis, with offset joint placements."""
    model = pin.Model()
    rng = np.random.default_rng(3)
    parent = 0
    joints = (pin.JointModelRZ(), pin.JointModelPX(), pin.JointModelRY(), pin.JointModelPZ(), pin.JointModelRX())
    for k, joint in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
        parent = model.addJoint(parent, joint, placement, f"j{k}")
    return model


@pytest.mark.parametrize("which", ["ur10", "panda", "mixed"])
def test_placements_and_jacobians_match_pinocchio(which):
    model = {"ur10": lambda: RobotModel.ur10().pin_model, "panda": lambda: RobotModel.panda().pin_model}.get(
        which, _mixed_chain
    )()
    kin = ChainKinematics(model)
    assert kin.supported
    rng = np.random.default_rng(4)
    Q = rng.uniform(-2.0, 2.0, size=(7, model.nq))
    T = kin.placements_of(Q)
    J = kin.world_jacobians(T, model.nv)
    rows = np.array([5, 0, 5])
    np.testing.assert_array_equal(kin.world_jacobians(T, model.nv, rows), J[rows])
    data = model.createData()
    for k, q in enumerate(Q):
        pin.computeJointJacobians(model, data, q)
        for j in range(model.njoints):
            np.testing.assert_allclose(T[k, j], data.oMi[j].homogeneous, atol=1e-12)
        np.testing.assert_allclose(J[k], data.J, atol=1e-12)


def test_shared_kinematics_exist_once_a_checker_is_built():
    robot = RobotModel.ur10()
    assert shared_chain_kinematics(robot) is None
    checker = SelfCollisionChecker.for_robot(robot)
    placements, chain = shared_chain_kinematics(robot)
    Q = np.random.default_rng(5).uniform(-2.0, 2.0, size=(4, robot.n_dof))
    assert placements(Q) is checker._kin.placements(Q.copy())  # one forward pass for both
    assert chain is checker._kin._kin
