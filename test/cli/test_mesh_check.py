"""The independent mesh self-collision check (pinocchio GeometryModel + coal, SRDF pairs)."""

import numpy as np
import pinocchio as pin
import pytest

from manip_planner.cli.mesh_check import MeshCollisionChecker, default_srdf_path
from manip_planner.exceptions import RobotModelError
from manip_planner.robot_model import RobotModel


@pytest.fixture(scope="module")
def ur10_mesh(ur10):
    return MeshCollisionChecker(ur10)


def test_srdf_pairs_and_adjacent_links_are_not_checked(ur10_mesh):
    pairs = {frozenset(p) for p in ur10_mesh.pairs}
    assert frozenset(("upper_arm_link", "forearm_link")) not in pairs  # adjacent, disabled in the SRDF
    assert frozenset(("forearm_link", "wrist_1_link")) not in pairs
    assert frozenset(("base_link", "forearm_link")) in pairs
    assert frozenset(("upper_arm_link", "wrist_2_link")) in pairs


def test_without_srdf_only_jointed_links_are_skipped(ur10):
    mesh = MeshCollisionChecker(ur10, srdf_path="")
    pairs = {frozenset(p) for p in mesh.pairs}
    assert frozenset(("upper_arm_link", "forearm_link")) not in pairs
    assert frozenset(("forearm_link", "wrist_2_link")) in pairs  # the UR SRDF disables it; without it, checked


def test_collision_agrees_with_the_mesh_distances(ur10, ur10_mesh, rng):
    """Collision iff some checked pair's coal distance is <= 0 (coal reports 0 or less for
    intersecting meshes), on random configurations."""
    m, geom = ur10_mesh.model, ur10_mesh.geom
    data, gdata = m.createData(), pin.GeometryData(geom)
    found = 0
    for k in range(100):
        q = ur10.random_configuration(rng)
        if k % 2:  # elbow nearly folded: many self-collisions
            q[2] = rng.choice([-1, 1]) * rng.uniform(2.6, 3.14)
        pin.computeDistances(m, data, geom, gdata, ur10_mesh.full_configuration(q))
        dmin = min(r.min_distance for r in gdata.distanceResults)
        if 0.0 < dmin < 1e-6:
            continue  # touching: either answer is right
        assert ur10_mesh.in_collision(q) == (dmin <= 0.0), dmin
        found += dmin <= 0.0
    assert found >= 10  # the check was exercised on colliding states


def test_folded_arms_collide_and_stretched_ones_do_not(ur10_mesh):
    assert ur10_mesh.in_collision(np.array([0.0, -1.0, 3.1, 0.0, 0.0, 0.0]))
    assert ur10_mesh.colliding_pairs(np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])) == []


def test_panda_uses_its_srdf_and_locks_the_fingers():
    panda = RobotModel.panda()
    mesh = MeshCollisionChecker(panda)
    assert mesh.srdf_path == default_srdf_path(panda) and mesh.srdf_path.endswith("panda.srdf")
    q_ready = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    assert not mesh.in_collision(q_ready)
    assert mesh.full_configuration(q_ready).size == mesh.model.nq


def test_a_robot_without_urdf_file_is_refused(ur10):
    robot = RobotModel.from_urdf_string(open(ur10.urdf_path).read(), base_frame="base_link")
    with pytest.raises(RobotModelError, match="URDF file"):
        MeshCollisionChecker(robot)
