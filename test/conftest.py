"""Shared fixtures: the UR10 robot model (built once per session)."""

import numpy as np
import pytest

from manip_planner.kinematics.robot_model import RobotModel


@pytest.fixture(scope="session")
def ur10():
    """The default UR10 model (base ``base_link``, tool ``tool0``); immutable, so shared."""
    return RobotModel.ur10()


@pytest.fixture
def ur10_data(ur10):
    """A fresh pinocchio work buffer for the UR10."""
    return ur10.create_data()


@pytest.fixture
def rng():
    """A seeded random generator (deterministic tests)."""
    return np.random.default_rng(12345)
