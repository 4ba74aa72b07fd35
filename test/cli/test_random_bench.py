"""The random benchmark harness: problems, checks that can fail, the summary, the CLI."""

from dataclasses import replace

import numpy as np
import pytest

from manip_planner.cli import random_bench as rb
from manip_planner.cli.main import main
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.planner import Planner


@pytest.fixture(scope="module")
def robots():
    return {name: rb.load_bench_robot(name) for name in ("ur10", "panda")}


@pytest.fixture(scope="module")
def meshes(robots):
    return {name: rb.independent_mesh_checker(robot) for name, robot in robots.items()}


@pytest.fixture(scope="module")
def outcomes(robots, meshes):
    """Three problems: UR10 and Panda nearly singular, UR10 generic; each planned both ways and by NEO."""
    problems = rb.make_problems(robots, 3, seed=7, mesh_checkers=meshes)
    planners = {name: Planner(robot) for name, robot in robots.items()}
    return [rb.run_problem(planners[p.robot], p, meshes[p.robot]) for p in problems]


def test_problems_are_deterministic_valid_and_mixed(robots, meshes):
    a = rb.make_problems(robots, 8, seed=3, mesh_checkers=meshes)
    b = rb.make_problems(robots, 8, seed=3, mesh_checkers=meshes)
    assert [p.robot for p in a] == ["ur10", "panda"] * 4
    assert {p.start_kind for p in a} == {"near-singular", "generic"}
    for p, q in zip(a, b):
        assert np.array_equal(p.start, q.start) and np.array_equal(p.goal, q.goal)
    for p in a:
        robot = robots[p.robot]
        assert robot.limits.contains(p.start)
        assert not meshes[p.robot].in_collision(p.start)
        manip = ManipulabilityModel(robot)
        ratio = manip.value(robot.create_data(), p.start) / manip.lambda_max
        assert ratio == pytest.approx(p.start_lambda_ratio)
        if p.start_kind == "near-singular":
            assert ratio < rb.NEAR_SINGULAR_FRACTION
    c = rb.make_problems(robots, 8, seed=4, mesh_checkers=meshes)
    assert not np.array_equal(a[0].start, c[0].start)


def test_obstacle_problems_keep_clear_of_the_start(robots):
    problems = rb.make_problems(robots, 12, seed=5)
    with_obstacles = [p for p in problems if p.obstacles]
    assert 2 <= len(with_obstacles) <= 6
    for p in with_obstacles:
        sphere = p.obstacles[0]
        clearance = rb.MeshSphereClearance(robots[p.robot]).clearance(p.start, sphere.center, sphere.radius)
        assert clearance > rb.OBSTACLE_CLEARANCE


def test_mesh_sphere_clearance_shrinks_with_the_radius(robots):
    robot = robots["ur10"]
    meter = rb.MeshSphereClearance(robot)
    q = np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])
    far = meter.clearance(q, np.array([0.5, 0.2, 0.5]), 0.1)
    near = meter.clearance(q, np.array([0.5, 0.2, 0.5]), 0.2)
    assert far > 0.1 and near == pytest.approx(far - 0.1, abs=1e-6)
    tool = robot.tool_position(robot.create_data(), q)
    assert meter.clearance(q, tool, 0.05) < 0.0  # a sphere around the flange touches the wrist


def test_harness_runs_and_reports_every_figure(outcomes):
    text = rb.summary_markdown(outcomes, seed=7)
    for key in ("GPMP2 ok", "singularity-aware ok", "speed / acceleration limits",
                "self-collision", "mean-lambda ratio", "plan time", "NEO arrived"):  # fmt: skip
        assert key in text
    for o in outcomes:
        for record in (o.gpmp2, o.aware):
            assert (record.check is not None) == (record.result is not None)
        assert o.neo is not None and o.neo_check is not None  # no obstacles in these three
    assert any(o.gpmp2.ok for o in outcomes)
    n_ok = sum(o.gpmp2.ok for o in outcomes)
    assert _line(text, "GPMP2 ok").split("|")[-2].strip() == f"{n_ok}/3"


def _line(text, key):
    return next(line for line in text.splitlines() if line.startswith(f"| {key} |"))


def test_a_trajectory_over_a_speed_limit_is_counted(robots, outcomes):
    o = next(o for o in outcomes if o.gpmp2.ok)
    robot = robots[o.problem.robot]
    s = o.gpmp2.result.sampled
    original = rb.check_samples(robot, robot.limits, s.times, s.positions, s.velocities)
    assert original.within_limits and original.max_speed_ratio <= 1.0
    # the same path in less time: its speed exceeds a limit by 20 %
    k = 1.2 / original.max_speed_ratio
    fast = rb.check_samples(robot, robot.limits, s.times / k, s.positions, s.velocities * k)
    assert fast.violation is not None and fast.violation.kind == "velocity"
    assert fast.max_speed_ratio == pytest.approx(1.2)
    broken = [replace(o, gpmp2=replace(o.gpmp2, check=fast))] + [x for x in outcomes if x is not o]
    text = rb.summary_markdown(broken, seed=7)
    n = sum(x.gpmp2.ok for x in broken)
    cell = _line(text, "GPMP2 ok plans within position / speed / acceleration limits (core limit check, 100 Hz)")
    assert cell.split("|")[-2].strip() == f"{n}/{n}, {n - 1}/{n}, {n}/{n}"
    assert "ok but the limit check finds" in text


def test_a_velocity_jump_breaks_the_acceleration_limit(robots):
    robot = robots["ur10"]
    times = np.arange(5) * 0.01
    qd = np.zeros((5, 6))
    qd[3:, 0] = 0.5  # 0.5 rad/s within 10 ms: 50 rad/s^2 and more on the Hermite curve
    q = np.cumsum(qd * 0.01, axis=0)
    check = rb.check_samples(robot, robot.limits, times, q, qd)
    assert check.violation is not None and check.violation.kind == "acceleration"
    assert check.max_acceleration_ratio > 5.0


def test_a_position_beyond_its_limit_is_counted(robots):
    robot = robots["panda"]
    q = np.tile(np.clip(np.zeros(7), robot.limits.lower, robot.limits.upper), (3, 1))
    q[1, 3] = robot.limits.upper[3] + 0.05
    check = rb.check_samples(robot, robot.limits, np.arange(3) * 0.01, q, np.zeros((3, 7)))
    assert check.violation is not None and check.violation.kind == "position"


def test_self_collision_is_found_by_the_mesh_check(robots, meshes):
    robot, mesh = robots["ur10"], meshes["ur10"]
    folded = np.array([0.0, -1.0, 3.1, 0.0, 0.0, 0.0])  # forearm folded onto the upper arm
    straight = np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])
    assert mesh.in_collision(folded) and not mesh.in_collision(straight)
    times = np.arange(3) * 0.01
    Q = np.vstack([straight, straight, folded])
    check = rb.check_samples(robot, robot.limits, times, Q, np.zeros((3, 6)), mesh=mesh)
    assert not check.collision_free and "t = 0.020 s" in check.self_collision


def test_hermite_accelerations_are_exact_for_a_quadratic():
    t = np.linspace(0.0, 1.0, 11)
    q = (1.5 * t**2)[:, None]
    qd = (3.0 * t)[:, None]
    assert np.allclose(rb.hermite_accelerations(t, q, qd), 3.0)


def test_cli_writes_the_markdown_table(tmp_path, capsys):
    md = tmp_path / "random.md"
    code = main(["random", "--problems", "2", "--seed", "1", "--robots", "ur10", "--no-neo", "--markdown", str(md)])
    out = capsys.readouterr().out
    assert code in (0, 1)
    text = md.read_text()
    assert "Random benchmark: 2 problems, seed 1" in text and "| ur10 | all |" in text
    assert text.strip() in out


@pytest.mark.parametrize(
    "args",
    [["--problems", "0"], ["--robots", "kuka"], ["--duration", "-1"], ["--duration", "soon"]],
)
def test_cli_refuses_bad_arguments(args, capsys):
    assert main(["random", *args]) == 2
    assert "invalid input" in capsys.readouterr().err


def test_the_independent_check_uses_example_robot_data_srdfs(meshes):
    ur10 = {frozenset(p) for p in meshes["ur10"].pairs}
    # ur5.srdf disables these (adjacent or never touching) ...
    assert frozenset(("upper_arm_link", "forearm_link")) not in ur10
    assert frozenset(("forearm_link", "wrist_2_link")) not in ur10
    # ... and keeps these, which the planner's own SRDF may skip
    assert frozenset(("base_link", "wrist_1_link")) in ur10
    assert frozenset(("upper_arm_link", "wrist_2_link")) in ur10
    assert len(meshes["panda"].pairs) > 10


def test_the_mesh_check_agrees_with_mesh_distances(robots, meshes, rng):
    """Collision (coal's boolean test) iff the smallest mesh distance is <= 0, on random states."""
    robot, mesh = robots["ur10"], meshes["ur10"]
    found = 0
    for k in range(60):
        q = robot.random_configuration(rng)
        if k % 2:  # elbow nearly folded: many self-collisions
            q[2] = rng.choice([-1, 1]) * rng.uniform(2.6, 3.14)
        d, _ = mesh.min_distance(q)
        if 0.0 < d < 1e-6:
            continue  # touching: either answer is right
        assert mesh.in_collision(q) == (d <= 0.0), d
        found += d <= 0.0
    assert found >= 5


def test_ratio_distribution_rows_are_consistent(outcomes):
    text = rb.summary_markdown(outcomes, seed=7)
    both = [o for o in outcomes if o.gpmp2.ok and o.aware.ok]
    ratios = [o.aware.mean_lambda / o.gpmp2.mean_lambda for o in both]
    cells = _line(text, "same ratio: 10th / 25th / 50th / 75th / 90th percentile").split("|")[-2].strip()
    assert [float(x) for x in cells.split(" / ")] == pytest.approx(
        np.percentile(ratios, [10, 25, 50, 75, 90]), abs=6e-3
    )
    assert _line(text, "problems with the ratio >= 3 (both ok)").split("|")[-2].strip() == (
        f"{sum(r >= 3 for r in ratios)}/{len(ratios)}"
    )
    ceiling = _line(text, "largest possible ratio, lambda_max / GPMP2 mean lambda (both ok)").split("|")[-2]
    assert float(ceiling.split()[0]) >= float(
        _line(text, "mean-lambda ratio singularity-aware / GPMP2 (both ok)").split("|")[-2].split()[0]
    )
    assert "singularity-aware ok plans from another end configuration" in text


def test_a_refused_start_names_the_mesh_distance_of_its_pair(robots):
    robot = robots["ur10"]
    q = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    text = rb.pair_mesh_distance(robot, q, "forearm_link", "wrist_3_link")
    assert text.startswith("their collision meshes are ") and text.endswith(" mm apart")
    assert float(text.split()[4]) > 0.0
    assert "not a checked pair" in rb.pair_mesh_distance(robot, q, "forearm_link", "no_such_link")


def test_the_shipped_srdf_check_covers_the_pairs_the_ur5_srdf_disables(robots, meshes):
    strict = rb._shipped_srdf_check(robots["ur10"])
    pairs = {frozenset(p) for p in strict.pairs}
    independent = {frozenset(p) for p in meshes["ur10"].pairs}
    for pair in (("forearm_link", "wrist_2_link"), ("forearm_link", "wrist_3_link")):
        assert frozenset(pair) in pairs and frozenset(pair) not in independent


def test_reachable_lambda_bound_bounds_the_plans(robots, outcomes):
    """The bound is no lower than any plan's mean lambda (it bounds every trajectory within the limits)."""
    for o in outcomes:
        assert 0.0 < o.lambda_bound <= 1.0
        for rec in (o.gpmp2, o.aware):
            if rec.ok:
                assert rec.mean_lambda / o.lambda_max <= o.lambda_bound + 1e-9
    robot = robots["ur10"]
    planner = Planner(robot)
    start = np.array([0.0, -1.2, 0.001, -1.2, 0.001, 0.0])
    manip = planner.manipulability
    short = rb.reachable_lambda_bound(manip, planner._data, start, robot.limits, 0.5)
    long = rb.reachable_lambda_bound(manip, planner._data, start, robot.limits, 4.0)
    assert short < long < 1.0  # longer plans spend a smaller share of their time escaping
    # slower joints reach less in the same time
    slow = robot.limits.replace(acceleration_scaling=0.1)
    assert rb.reachable_lambda_bound(manip, planner._data, start, slow, 2.0) < rb.reachable_lambda_bound(
        manip, planner._data, start, robot.limits, 2.0
    )


def test_the_summary_reports_the_bound_and_the_start_contacts(outcomes):
    text = rb.summary_markdown(outcomes, seed=7)
    assert "reachable-box bound" in text
    assert "starts whose capsules overlap" in text
