"""Capsules fitted to the collision meshes of arms without a shipped table (manip_planner.io.mesh_capsules)."""

import json

import numpy as np
import pytest

from manip_planner.cli.arm_sweep import ARMS, load_arm
from manip_planner.collision.capsules import derive_link_capsules, links_without_table
from manip_planner.io import mesh_capsules as mc
from manip_planner.io.cache_files import NO_CACHE_ENV
from manip_planner.io.collision_meshes import load_collision_meshes
from manip_planner.io.settings import capsules_from_settings, load_settings
from manip_planner.kinematics.robot_model import RobotModel


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty cache directory (through XDG_CACHE_HOME)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(NO_CACHE_ENV, raising=False)
    return tmp_path / "manip_planner"


def _segment_distance(P, a, b):
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(P)) if denom == 0.0 else np.clip((P - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


@pytest.mark.parametrize("arm", ["ur5", "kinova_j2s6s200", "xarm7", "z1", "so100", "tiago_arm"])
def test_every_mesh_vertex_is_inside_its_links_capsule(arm, fresh):
    robot = load_arm(ARMS[arm])
    vertices = mc.link_vertices(robot, load_collision_meshes(robot))
    table = mc.load_or_fit_capsules(robot)
    capsules = derive_link_capsules(robot, fitted=table)
    moving = {c.link for c in capsules}
    assert moving and moving <= set(table), "a moving link kept a heuristic capsule"
    for link, P in vertices.items():
        if link not in moving:
            continue  # fixed to the base: no obstacle shape
        (cap,) = [c for c in capsules if c.link == link]
        excess = _segment_distance(P, cap.p0, cap.p1) - cap.radius
        assert excess.max() <= 0.0, f"{arm} {link}: a vertex {excess.max():.2e} m outside"


def test_fit_contains_random_points_and_is_near_the_enclosing_cylinder():
    rng = np.random.default_rng(3)
    # points of a rod of radius 0.05 and length 0.4 along a tilted axis
    u = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    e1 = np.cross(u, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    ang = rng.uniform(0, 2 * np.pi, 2000)
    P = np.outer(rng.uniform(-0.2, 0.2, 2000), u) + 0.05 * (np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2))
    p0, p1, r = mc.fit_capsule(P + [0.3, -0.1, 0.2])
    assert _segment_distance(P + [0.3, -0.1, 0.2], np.array(p0), np.array(p1)).max() <= r
    assert r < 0.06
    assert abs(abs(np.subtract(p1, p0) @ u) / np.linalg.norm(np.subtract(p1, p0)) - 1.0) < 1e-3


def test_a_single_point_gives_a_tiny_sphere():
    p0, p1, r = mc.fit_capsule(np.array([[0.1, 0.2, 0.3]]))
    assert p0 == p1 and np.allclose(p0, [0.1, 0.2, 0.3]) and 0 < r < 1e-5


def test_cache_is_written_then_read_without_fitting(fresh, monkeypatch):
    robot = load_arm(ARMS["ur5"])
    first = mc.load_or_fit_capsules(robot)
    files = list(fresh.glob("mesh_capsules-*.json"))
    assert len(files) == 1

    def fail(*args, **kwargs):
        raise AssertionError("fitted although a valid cache file exists")

    monkeypatch.setattr(mc, "fit_mesh_capsules", fail)
    assert mc.load_or_fit_capsules(robot) == first


def test_a_corrupted_or_foreign_cache_file_is_fitted_again(fresh):
    robot = load_arm(ARMS["ur5"])
    first = mc.load_or_fit_capsules(robot)
    (path,) = fresh.glob("mesh_capsules-*.json")
    path.write_text("{not json")
    assert mc.load_or_fit_capsules(robot) == first
    entry = json.loads(path.read_text())
    entry["capsules"] = {"no_such_link": [[[0, 0, 0], [0, 0, 0], 0.1]]}
    path.write_text(json.dumps(entry))
    assert mc.load_or_fit_capsules(robot) == first


def test_cache_off_fits_and_writes_nothing(fresh, monkeypatch):
    monkeypatch.setenv(NO_CACHE_ENV, "1")
    assert mc.load_or_fit_capsules(load_arm(ARMS["ur5"])) is not None
    assert not fresh.exists() or not list(fresh.glob("mesh_capsules-*.json"))


def test_ur10_and_panda_keep_their_shipped_tables(ur10, fresh):
    from manip_planner.cli.mesh_check import _panda

    for robot in (ur10, _panda()):
        assert links_without_table(robot, include_fixed=False) == ()
        assert mc.default_fitted_capsules(robot) == (None, None)
        settings = load_settings()
        assert capsules_from_settings(robot, settings) == derive_link_capsules(robot)
    assert not fresh.exists()  # nothing read or fitted


def test_explicit_link_capsules_win_over_fitted(fresh):
    robot = load_arm(ARMS["ur5"])
    table = mc.load_or_fit_capsules(robot)
    caps = derive_link_capsules(
        robot, fitted=table, overrides={"forearm_link": {"p0": [0, 0, 0], "p1": [0, 0, 0.3], "radius": 0.07}}
    )
    (forearm,) = [c for c in caps if c.link == "forearm_link"]
    assert forearm.radius == 0.07 and np.allclose(forearm.p1, [0, 0, 0.3])
    (upper,) = [c for c in caps if c.link == "upper_arm_link"]
    assert upper.radius == table["upper_arm_link"][0][2]


def test_without_meshes_the_heuristic_stays_with_a_warning(fresh):
    robot = load_arm(ARMS["ur5"])
    from_text = RobotModel.from_urdf_string(robot.urdf_xml, base_frame="base_link", tool_frame="tool0")
    table, warning = mc.default_fitted_capsules(from_text)
    assert table is None and "heuristic" in warning
    unresolved = mc.load_or_fit_capsules(robot, package_dirs=[str(fresh)])
    assert unresolved is None


@pytest.mark.parametrize("arm", ["pr2_left", "tiago_arm"])
def test_self_collision_shapes_of_base_links_contain_their_meshes(arm, fresh):
    from manip_planner.collision.self_collision import self_collision_shapes
    from manip_planner.planner import Planner

    robot = load_arm(ARMS[arm])
    vertices = mc.link_vertices(robot, load_collision_meshes(robot))
    table, _ = mc.default_fitted_capsules(robot)
    moving = derive_link_capsules(robot, fitted=table)
    shapes = self_collision_shapes(robot, moving, table)
    model = robot.pin_model
    base = [c for c in shapes if model.frames[c.frame_id].parentJoint == 0]
    assert base, f"{arm} has no base link with collision geometry"
    for cap in base:
        excess = _segment_distance(vertices[cap.link], cap.p0, cap.p1) - cap.radius
        assert excess.max() <= 0.0, f"{arm} {cap.link}: a vertex {excess.max():.2e} m outside"
    # the planner's checker has exactly these shapes (and its variants keep them)
    planner = Planner(robot, capsules=moving, fitted_capsules=table)
    assert planner.self_checker.capsules == shapes
    assert planner.with_obstacles(()).self_checker.capsules == shapes
