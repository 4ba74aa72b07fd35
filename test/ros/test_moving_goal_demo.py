"""scripts/moving_goal_demo.py: the node replans for a goal moving at 20 Hz and the arm follows."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_moving_goal_demo_replans_and_the_arm_follows(colcon_install, ros_harness, ros_domain):
    run = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "moving_goal_demo.py"),
            "--seconds",
            "3",
            "--speed",
            "0.2",
            "--plan-duration",
            "0.6",
            "--domain-id",
            str(ros_domain),
            "--json",
        ],
        env=ros_harness.ros_run_env(),
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["goals_sent"] == 61  # 20 Hz for 3 s, both ends
    # the node planned some of these goals (under load it plans the newest goal only) ...
    assert summary["plans"] >= 1
    assert sum(n for m, n in summary["plans_by_method"].items() if not m.startswith("failed")) >= 1
    assert summary["latency_p50_s"] > 0.0
    # ... and the arm executed them: the tool left its start and its joint states were seen throughout
    assert summary["joint_states"] >= 50
    assert summary["tool_moved_max_m"] > 0.01
    assert summary["tracking_error_max_m"] < 1.0
    assert "| plans by |" in run.stdout and "tracking error over" in run.stdout
