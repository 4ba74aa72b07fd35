"""Loading collision meshes at the edge, and the retry of a capsule-refused start (METHOD.md section 26)."""

import os

import pytest

from manip_planner.exceptions import InvalidInputError, RobotModelError, StartInSelfCollisionError
from manip_planner.io.collision_meshes import (
    default_package_dirs,
    load_collision_meshes,
    mesh_retry_planner,
    meshes_key,
)
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path
from manip_planner.planner import Planner


def _xml_with_package(name):
    return open(default_ur10_urdf_path()).read().replace("package://example-robot-data/", f"package://{name}/")


def test_a_robot_description_resolves_its_packages_through_the_ament_prefix_path(tmp_path, monkeypatch):
    robot = RobotModel.from_urdf_string(_xml_with_package("my_description"))
    share = tmp_path / "prefix" / "share"
    share.mkdir(parents=True)
    os.symlink(os.path.join(default_package_dirs()[0], "example-robot-data"), share / "my_description")
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", "/nonexistent")
    with pytest.raises(RobotModelError, match="collision meshes cannot be loaded"):
        load_collision_meshes(robot, package_dirs=[])
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    geometry = load_collision_meshes(robot, package_dirs=[])
    assert geometry.ngeoms == load_collision_meshes(RobotModel.ur10()).ngeoms


def test_mesh_retry_planner():
    robot = RobotModel.ur10()
    planner = Planner(robot)
    refused = StartInSelfCollisionError(-0.005, "forearm_link", "wrist_2_link")
    retry, warning = mesh_retry_planner(planner, refused)
    assert warning is None and retry.collision_meshes is not None
    assert retry.self_checker.pairs == planner.self_checker.pairs and retry.lambda_max == planner.lambda_max
    # not a capsule refusal, or already decided on meshes: no retry
    assert mesh_retry_planner(planner, InvalidInputError("x", 1, "bad")) == (None, None)
    assert mesh_retry_planner(retry, refused) == (None, None)
    # meshes that cannot be found: no retry, and why
    lost = Planner(RobotModel.from_urdf_string(_xml_with_package("no_such_pkg")))
    retry, warning = mesh_retry_planner(lost, refused)
    assert retry is None and "collision meshes cannot be loaded" in warning
    assert meshes_key(lost.robot) != meshes_key(robot)
