"""Independent mesh self-collision check, and its consistency with the planner's capsules."""

import numpy as np
import pytest

from manip_planner.cli.mesh_check import (
    MeshCollisionChecker,
    _link_vertices,
    default_srdf_path,
    generate_srdf,
    mesh_self_collision,
)
from manip_planner.collision.capsules import ROBOT_LINK_CAPSULES, derive_link_capsules
from manip_planner.collision.self_collision import SelfCollisionChecker, srdf_disabled_pairs
from manip_planner.exceptions import InvalidInputError
from manip_planner.io.srdf_file import load_srdf
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


@pytest.fixture(scope="module", params=["ur10", "panda"])
def robot(request, ur10, panda):
    return {"ur10": ur10, "panda": panda}[request.param]


def _segment_distance(P, a, b):
    ab = b - a
    den = ab @ ab
    t = np.zeros(len(P)) if den == 0 else np.clip((P - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


def test_fitted_capsules_contain_every_mesh_vertex(robot):
    """Each vertex lies inside a capsule of its link (and each capsule contains its clipped slab)."""
    caps = derive_link_capsules(robot, include_fixed=True)
    table = ROBOT_LINK_CAPSULES[robot.name]
    for link, P in _link_vertices(robot).items():
        assert link in table
        mine = [c for c in caps if c.link == link]
        if not mine:  # dropped: contained in another capsule of the same body
            continue
        assert [(c.p0.tolist(), c.p1.tolist(), c.radius) for c in mine] == [
            (list(p0), list(p1), r) for p0, p1, r in table[link][1]
        ]
        outside = np.min([_segment_distance(P, c.p0, c.p1) - c.radius for c in mine], axis=0)
        assert np.max(outside) < 0.0


def test_signature_and_free_home(ur10):
    free, d_min, pair = mesh_self_collision(ur10, np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]))
    assert free is True and d_min > 0.0 and isinstance(pair, tuple) and len(pair) == 2
    free, d_min, pair = mesh_self_collision(ur10, np.zeros((3, 6)), srdf_path=None)
    assert isinstance(free, bool) and np.isfinite(d_min)
    with pytest.raises(InvalidInputError):
        mesh_self_collision(ur10, np.zeros(5))
    with pytest.raises(InvalidInputError):
        mesh_self_collision(ur10, np.zeros(6), srdf_path="/no/such.srdf")


def test_capsules_are_conservative_on_random_configurations(robot):
    """Both ways: mesh contact implies capsule contact (capsule-free implies mesh-free); and
    the share of capsule-only contacts (the price of convex capsules) is reported."""
    srdf = load_srdf("", robot)
    capsules = SelfCollisionChecker.for_robot(robot, srdf_xml=srdf)
    meshes = MeshCollisionChecker(robot, default_srdf_path(robot))
    data = robot.create_data()
    rng = np.random.default_rng(11)
    mesh_hits = capsule_only = mesh_only = 0
    N = 400
    for _ in range(N):
        q = robot.random_configuration(rng)
        c = capsules.min_clearance(data, q)[0] < 0.0
        m = meshes.in_collision(q)
        mesh_hits += m
        capsule_only += c and not m
        mesh_only += m and not c
    assert mesh_hits > 5  # the sample does contain self-collisions
    assert mesh_only == 0
    print(f"{robot.name}: {mesh_hits}/{N} mesh contacts, {capsule_only}/{N} capsule-only contacts")


def test_srdf_pairs_are_removed_and_adjacent_never_checked(panda):
    meshes = MeshCollisionChecker(panda, default_srdf_path(panda))
    disabled = srdf_disabled_pairs(load_srdf("", panda))
    assert meshes.pairs and all(frozenset(p) not in disabled for p in meshes.pairs)
    assert all(a != b for a, b in meshes.pairs)


def test_planned_trajectory_is_mesh_free_where_its_initialization_is_not(panda):
    """An ok plan has no self-collision on its dense trajectory, by the independent mesh check."""
    from manip_planner.solvers.graph import values_to_states

    planner = Planner(panda, srdf_xml=load_srdf("", panda))
    request = PlanRequest(
        start_q=[1.369, -1.128, 2.089, -2.703, 1.789, 0.709, -0.427],
        goal_position=[0.2314, 0.2363, 0.1148],
        duration=3.0,
    )
    problem = planner.prepare(request)
    S = values_to_states(problem.initial, planner.config.n_support)[:, : panda.n_dof]
    Q = np.concatenate([np.linspace(S[i], S[i + 1], 20) for i in range(len(S) - 1)])
    free, _, _ = mesh_self_collision(panda, Q)
    assert not free  # the straight line folds link 5 into the base meshes
    result = planner.plan(request)
    assert result.success, result.message
    free, d_min, pair = mesh_self_collision(panda, result.sampled.positions)
    assert free and d_min > 0.0, (d_min, pair)


def test_generated_srdf_is_an_srdf_of_the_robot(ur10):
    text = generate_srdf(ur10, samples=50)
    pairs = srdf_disabled_pairs(text)
    assert frozenset(("shoulder_link", "upper_arm_link")) in pairs  # adjacent
    shipped = srdf_disabled_pairs(load_srdf("", ur10))
    assert {p for p in shipped} <= pairs  # fewer samples: every "Never" of the shipped file stays never
