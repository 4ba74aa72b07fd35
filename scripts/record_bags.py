#!/usr/bin/env python3
"""Record the small committed run logs of ``bags/`` with the real nodes.

``.venv/bin/python scripts/record_bags.py [--out bags]``

Each recording starts ``sim_arm`` and ``planner_node`` as processes (as ``ros2 run``
would; build first with ``bash scripts/setup_env.sh``), drives them from a probe
node and keeps the planner's MCAP run log as ``<out>/<name>/``:

``ur10_singular_start``
    the paper's UR10 problem (:mod:`manip_planner.scenarios`) from the nearly singular
    start on ``/goal_point``, a goal moved while the arm executes (an iSAM2 replan), a
    plain-GPMP2 service plan of the original problem and a NaN goal (rejected);
``ur10_goal_sequence``
    four goals in a row, each executed to the end, then a service plan with
    ``execute`` and its own duration.

The bags are what ``test/ros/test_replay.py`` replays; re-record them after an
intended change of the planner's results.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from bench_node import Probe  # noqa: E402  (the benchmark's probe node)

from manip_planner.scenarios import UNCONSTRAINED  # noqa: E402

START = list(UNCONSTRAINED.start_q)
GOAL = tuple(UNCONSTRAINED.goal_position)
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]


def _arrived(probe, timeout=10.0) -> bool:
    """Until the last published trajectory's end is reached and the arm is at rest."""
    with probe.lock:
        final = np.array(probe.trajectories[-1][1].points[-1].positions)

    def at_end():
        msg = probe.js
        index = {n: i for i, n in enumerate(msg.name)}
        q = np.array([msg.position[index[n]] for n in JOINTS])
        qd = np.array([msg.velocity[index[n]] for n in JOINTS])
        return np.max(np.abs(q - final)) < 1e-6 and np.max(np.abs(qd)) < 1e-6

    return probe.wait(at_end, timeout)


def _goal_and_wait(probe, goal, timeout=20.0):
    probe.publish_goal(goal)
    if not probe.wait(lambda: probe.diag_for(goal) is not None, timeout):
        raise RuntimeError(f"no plan for goal {goal}")
    return probe.diag_for(goal)[1]


def singular_start(probe):
    d = _goal_and_wait(probe, GOAL)
    print(f"  goal 1: {d['method']} {d['status']}")
    time.sleep(0.6)
    d = _goal_and_wait(probe, (1.0, 0.6, 0.25))
    print(f"  moved goal: {d['method']} {d['status']} fixed_index={d.get('fixed_index')}")
    _arrived(probe)
    from manip_planner.msg_adapters.goal import goal_to_point_stamped
    from manip_planner.msg_adapters.joint_state import arrays_to_joint_state

    request = probe.PlanTrajectory.Request()
    request.start = arrays_to_joint_state(JOINTS, START)
    request.goal = goal_to_point_stamped(GOAL, "base_link")
    request.use_singularity_avoidance = False
    future = probe.client.call_async(request)
    probe.wait(future.done, 20.0)
    print(f"  plain GPMP2 service plan: success={future.result().success}")
    probe.publish_goal((math.nan, 0.0, 0.5))
    time.sleep(0.5)


def goal_sequence(probe):
    for goal in (GOAL, (0.6, -0.5, 0.6), (0.7, -0.3, 0.5), (0.5, 0.4, 0.7)):
        d = _goal_and_wait(probe, goal)
        print(f"  goal {goal}: {d['method']} {d['status']} {d.get('error_code') or ''}")
        if d.get("executed"):
            _arrived(probe)
    from manip_planner.msg_adapters.goal import goal_to_point_stamped

    request = probe.PlanTrajectory.Request()
    request.goal = goal_to_point_stamped((0.6, -0.5, 0.6), "base_link")
    request.duration = 3.0
    request.execute = True
    future = probe.client.call_async(request)
    probe.wait(future.done, 20.0)
    print(f"  service plan with execute, 3 s: success={future.result().success}")
    time.sleep(0.2)
    _arrived(probe)


def record(name, scenario, out: Path, domain: int) -> Path:
    from manip_planner.ros.demo import _stop, child_environment, find_package_prefix, start_executable

    prefix = find_package_prefix()
    env = child_environment(prefix, domain)
    work = Path(tempfile.mkdtemp(prefix=f"record_{name}_"))
    start = "[" + ", ".join(repr(v) for v in START) + "]"
    sim = start_executable(prefix, "sim_arm", ["-p", f"initial_positions:={start}"], env, work / "sim_arm.log")
    planner = start_executable(
        prefix, "planner_node", ["-p", f"log_directory:={work / 'logs'}"], env, work / "planner_node.log"
    )
    probe = Probe(domain)
    try:
        if not (
            probe.wait(
                lambda: (
                    probe.client.service_is_ready()
                    and probe.js is not None
                    and probe.goal_pub.get_subscription_count() > 0
                ),
                60.0,
            )
            and probe.wait_planner_has_joint_states()
        ):
            raise RuntimeError(f"nodes did not come up; see {work}")
        print(f"recording {name}")
        scenario(probe)
    finally:
        probe.close()
        _stop(planner)
        _stop(sim)
    bags = sorted((work / "logs").glob("planner_node_*"))
    target = out / name
    if target.exists():
        shutil.rmtree(target)
    shutil.move(str(bags[-1]), str(target))
    size = sum(f.stat().st_size for f in target.iterdir())
    print(f"  -> {target} ({size / 1024:.0f} KiB)")
    return target


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(REPO / "bags"))
    p.add_argument("--domain-id", type=int, default=42)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record("ur10_singular_start", singular_start, out, args.domain_id)
    record("ur10_goal_sequence", goal_sequence, out, args.domain_id)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
