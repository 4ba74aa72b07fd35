"""`manip-plan paper` and `manip-plan bench` run end to end (small settings)."""

import os

from manip_planner.cli.main import main


def test_paper_writes_tables_and_figures(tmp_path, capsys):
    md = tmp_path / "paper.md"
    code = main(["paper", "--out", str(tmp_path), "--random", "2", "--interp-sweep", "0,2", "--markdown", str(md)])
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
