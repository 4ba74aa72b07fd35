"""`manip-plan paper` and `manip-plan bench` run end to end (small settings)."""

import os

import pytest

from manip_planner.cli.main import main


def test_paper_writes_tables_and_figures(tmp_path, capsys):
    md = tmp_path / "paper.md"
    code = main(
        ["paper", "--out", str(tmp_path), "--random", "2", "--interp-sweep", "2", "--markdown", str(md)]
        + ["--neo-gains", "4:0.3"]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    for name in ("manipulability.png", "tool_path.png", "joints.png", "interp_sweep.png", "equal_time.png"):
        assert os.path.getsize(tmp_path / name) > 10_000
    text = md.read_text()
    assert "unconstrained: singularity-aware" in text and "table: GPMP2" in text
    assert "random nearly singular problems" in text and "NEO-style QP controller vs plan at equal arrival time" in text


def test_bench_quick_prints_every_figure(capsys):
    assert main(["bench", "--runs", "1", "--quick"]) == 0
    out = capsys.readouterr().out
    for figure in ("full plan", "time per iteration", "iSAM2 replan", "batch re-solve", "ratio", "N = 20"):
        assert figure in out


def test_equal_time_comparison_plans_with_the_controllers_arrival_time():
    from manip_planner.cli.paper import EQUAL_TIME_TARGET, equal_time_comparison
    from manip_planner.cli.random_bench import load_bench_robot
    from manip_planner.scenarios import UNCONSTRAINED

    robot = load_bench_robot("ur10")
    pairs, lines = equal_time_comparison(robot, UNCONSTRAINED, 0.3578, gains=((4.0, 0.3),))
    (label, run, plan) = pairs[0]
    assert label == "k_p 4, k_m 0.3" and run.arrived
    assert plan.sampled.times[-1] == pytest.approx(run.arrival_time_s)
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines if line.startswith("| 4 | 0.3 |")]
    cells = next(r for r in rows if r[4] == "10")  # the scenario's N = 10 (pairs[0]); a denser one may follow
    row = " | ".join(cells)
    assert float(cells[2]) == pytest.approx(run.arrival_time_s, abs=0.005)
    ratio = plan.mean_manipulability / run.mean_manipulability
    assert float(cells[6]) == pytest.approx(ratio, abs=5e-4)
    assert cells[-1] == ("yes" if plan.success and ratio >= EQUAL_TIME_TARGET and "exceeded" not in row else "no")


def test_paper_refuses_bad_gains(capsys):
    assert main(["paper", "--neo-gains", "4"]) == 2
    assert main(["paper", "--neo-gains=-4:0.3"]) == 2
    assert "position_gain" in capsys.readouterr().err
