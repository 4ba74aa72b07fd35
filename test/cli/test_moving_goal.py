"""``manip-plan moving``: target paths, the three ways of following them, the table and figures."""

import numpy as np
import pytest

from manip_planner.cli import following
from manip_planner.cli.main import main
from manip_planner.cli.moving_goal import table_markdown
from manip_planner.exceptions import InvalidInputError
from manip_planner.planner import Planner


@pytest.fixture(scope="module")
def ur10_path():
    return following.make_paths(["ur10"], 2, seed=3, duration=0.6)


def test_target_moves_at_its_speed_from_the_start_point(ur10_path):
    for path in ur10_path:
        np.testing.assert_allclose(path.position(0.0), path.p0, atol=1e-12)
        t = np.arange(0.0, 0.6, 0.01)
        p = np.array([path.position(float(x)) for x in t])
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.01
        assert following.SPEED_RANGE[0] <= path.speed <= following.SPEED_RANGE[1]
        np.testing.assert_allclose(speed, path.speed, rtol=0.02)
        # the path stays in its plane
        assert np.max(np.abs((p - path.p0) @ np.cross(path.u, path.v))) < 1e-9
    assert {p.kind for p in ur10_path} == {"circle", "figure-eight"}


@pytest.fixture(scope="module")
def runs(ur10_path):
    path = ur10_path[0]
    planner = Planner(following.load_bench_robot("ur10"))
    out = {
        m: following.follow_planned(planner, path, 0.5, 20.0, 0.6, 0.25, m, max_polish_iterations=None)
        for m in ("isam2", "batch")
    }
    out["neo"] = following.follow_neo(planner, path, 0.5, 20.0)
    return path, out


def test_each_method_follows_within_the_limits(runs):
    path, out = runs
    for method, run in out.items():
        assert run.violation == "", (method, run.violation)
        assert run.tracking_error[0] == pytest.approx(0.0, abs=1e-6)  # starts on the target
        assert np.all(np.isfinite(run.tracking_error)) and np.all(run.lambda_ratio > 0)
        assert run.times[-1] == pytest.approx(0.5)
        assert run.failures == 0
    assert len(out["isam2"].latencies) == len(out["batch"].latencies) == 10  # 20 Hz for 0.5 s
    assert len(out["neo"].latencies) == 50  # one QP per 10 ms control step
    # most goal updates are served incrementally (the horizon of 0.6 s lasts 0.35 s)
    assert sum(out["isam2"].incremental) >= 5
    # the reactive controller tracks (lag ~ speed / position gain); the plans reach each goal only
    # at the end of their horizon and pass through configurations of higher manipulability
    # first (METHOD.md section 19), so they are held only to staying near the target
    assert np.max(out["neo"].tracking_error) < 0.1
    for method in ("isam2", "batch"):
        assert np.max(out[method].tracking_error) < 0.5, method
        assert out[method].mean_lambda_ratio > out[method].lambda_ratio[0]


def test_isam2_and_batch_solve_the_same_changes(runs):
    _, out = runs
    # the same timeline: both restart at the same goal updates when no update fails
    restarts = [i for i, ok in enumerate(out["isam2"].incremental) if not ok]
    assert restarts == [i for i, ok in enumerate(out["batch"].incremental) if not ok]


def test_table_has_a_row_per_robot_and_method(runs):
    _, out = runs
    table = table_markdown({("ur10", m): [r] for m, r in out.items()})
    lines = table.splitlines()
    assert len(lines) == 2 + 3
    assert lines[2].startswith("| ur10 | isam2 | 10 |")


def test_invalid_arguments_are_reported():
    with pytest.raises(InvalidInputError):
        following.run_experiment(["kuka"], 1, 0, 1.0)
    with pytest.raises(InvalidInputError):
        following.run_experiment(["ur10"], 1, 0, 1.0, horizon=0.5, restart=0.6)
    assert main(["moving", "--robots", "ur10", "--rate", "-1"]) == 2


def test_command_writes_the_figures(tmp_path, capsys):
    code = main(
        ["moving", "--robots", "panda", "--paths", "1", "--duration", "0.3", "--out", str(tmp_path), "--seed", "2"]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "| panda | isam2 |" in out and "| panda | neo |" in out and "batch / isam2" in out
    for name in ("moving_goal_latency.png", "moving_goal_tracking.png"):
        assert (tmp_path / name).stat().st_size > 10_000
