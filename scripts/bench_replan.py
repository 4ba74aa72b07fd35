"""In-process benchmark of iSAM2 replanning on moved goals under the shipped joint limits.

``.venv/bin/python scripts/bench_replan.py [--problems 6] [--moves 4] [--move 0.02] [--seed 1]``

For each of ``--problems`` random UR10 goals (tool positions of random configurations near
the node benchmark's start, as ``scripts/bench_node.py`` draws them), a batch plan with the
shipped acceleration limits (``config/joint_limits_ur10.yaml``, 10 rad/s^2) is kept in a
:class:`~manip_planner.solvers.replanner.Replanner`; then, as the node does during execution, the
goal moves ``--moves`` times by ``--move`` m (in a new direction each time) while execution
advances 0.15 s per move: the support at the execution time is pinned to the trajectory's
state there and the replanner updates. Three ways of making the same change are timed side
by side in one run:

* ``isam2``: the replanner as shipped (iSAM2 updates, exact polish, feasibility rounds);
* ``isam2, polish<=2``: the same with ``max_polish_iterations=2`` (a latency budget for
  continuous replanning: each result still passes the limit check and reaches the goal);
* ``isam2, no polish``: the iSAM2 iterations alone (``Replanner(polish=False)``: the
  behaviour before the polish);
* ``batch``: ``Planner.plan`` from scratch from the pinned state to the moved goal.

An iSAM2 result counts as taken when it is ok and its samples from the pinned support pass
the one limit check (what the node requires before publishing it); a chain stops at its
first failure (the node then re-plans in batch). Also printed: the 5 cm goal move of
``manip-plan bench`` (paper scenario, no pin) with the shipped limits.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_node import START, goal_set  # noqa: E402

from manip_planner.io.joint_limits_file import load_joint_limits  # noqa: E402
from manip_planner.kinematics.robot_model import RobotModel  # noqa: E402
from manip_planner.planner import Planner  # noqa: E402
from manip_planner.problem import PlanRequest  # noqa: E402
from manip_planner.scenarios import UNCONSTRAINED  # noqa: E402
from manip_planner.solvers.replanner import Replanner  # noqa: E402
from manip_planner.trajectory.limit_check import check_limits  # noqa: E402


def taken(planner, rp, result, k) -> bool:
    if not result.success:
        return False
    s = planner.sample(result.trajectory, 0.01, t_start=float(rp.times[k]))
    return check_limits(planner.robot.limits, s.joint_names, s.times, s.positions, s.velocities) is None


def moved_goals(planner, args):
    goals = goal_set(args.problems + 30, seed=args.seed)
    rows = {"isam2": [], "isam2, polish<=2": [], "isam2, no polish": [], "batch": []}
    rounds = []
    for b in range(args.problems):
        base = np.array(goals[21 + b])
        request = PlanRequest(start_q=np.array(START), goal_position=base)
        reps = {
            "isam2": Replanner(planner, request),
            "isam2, polish<=2": Replanner(planner, request, max_polish_iterations=2),
            "isam2, no polish": Replanner(planner, request, polish=False),
        }
        alive = {name: rp.result.success for name, rp in reps.items()}
        ref = reps["isam2"]
        for i in range(args.moves):
            t = 0.15 * (i + 1)
            angle = 2.0 * np.pi * (i + b) / 8
            goal = base + args.move * np.array([np.cos(angle), np.sin(angle), 0.0])
            for name, rp in reps.items():
                if not alive[name]:
                    continue
                k = rp.support_index_at(t)
                q, qd = rp.result.trajectory.state_at(t)
                rp.fix_state(k, q, qd)
                rp.move_goal(goal)
                t0 = time.perf_counter()
                res = rp.update()
                elapsed = time.perf_counter() - t0
                ok = taken(planner, rp, res, k)
                rows[name].append((ok, elapsed))
                if name == "isam2":
                    rounds.append(res.extras.get("feasibility_rounds", 0))
                alive[name] = ok
            q, qd = ref.result.trajectory.state_at(t)
            t0 = time.perf_counter()
            batch = planner.plan(PlanRequest(start_q=q, start_qd=qd, goal_position=goal))
            rows["batch"].append((batch.success, time.perf_counter() - t0))
    print(f"moved goals ({args.move * 100:.0f} cm, {args.problems} problems x up to {args.moves} moves, pinned state):")
    for name, r in rows.items():
        r = np.array(r)
        print(
            f"  {name:17s} ok {int(r[:, 0].sum()):3d}/{len(r):3d}   time p50 {1e3 * np.median(r[:, 1]):6.1f} ms"
            f"   p95 {1e3 * np.percentile(r[:, 1], 95):6.1f} ms"
        )
    print(f"  feasibility rounds of the iSAM2 updates: {np.bincount(rounds).tolist()} (count of 0, 1, ... rounds)")
    isam = np.median([e for _, e in rows["isam2"]])
    print(f"  ratio batch / isam2 (p50): {np.median([e for _, e in rows['batch']]) / isam:.2f}x")


def bench_move(planner, runs: int):
    rows = {"isam2": [], "isam2, polish<=2": [], "isam2, no polish": [], "batch": []}
    req = PlanRequest(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)
    for k in range(runs):
        goal = UNCONSTRAINED.goal + np.array([0.05, 0.0, 0.0]) * (1 if k % 2 == 0 else -1)
        for name, kw in (
            ("isam2", {}),
            ("isam2, polish<=2", {"max_polish_iterations": 2}),
            ("isam2, no polish", {"polish": False}),
        ):
            rp = Replanner(planner, req, **kw)
            rp.move_goal(goal)
            t0 = time.perf_counter()
            res = rp.update()
            rows[name].append((res.success, time.perf_counter() - t0))
        t0 = time.perf_counter()
        batch = planner.plan(PlanRequest(start_q=UNCONSTRAINED.start, goal_position=goal))
        rows["batch"].append((batch.success, time.perf_counter() - t0))
    print(f"paper scenario, 5 cm goal move (manip-plan bench's change), {runs} runs:")
    for name, r in rows.items():
        r = np.array(r)
        print(f"  {name:17s} ok {int(r[:, 0].sum())}/{len(r)}   time p50 {1e3 * np.median(r[:, 1]):6.1f} ms")
    isam = np.median([e for _, e in rows["isam2"]])
    print(f"  ratio batch / isam2 (p50): {np.median([e for _, e in rows['batch']]) / isam:.2f}x")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problems", type=int, default=6)
    p.add_argument("--moves", type=int, default=4)
    p.add_argument("--move", type=float, default=0.02, help="goal move, m")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--runs", type=int, default=6, help="runs of the 5 cm move")
    p.add_argument("--joint-limits", default="", help='joint_limits.yaml ("" = the shipped UR10 file)')
    args = p.parse_args(argv)
    planner = Planner(load_joint_limits(args.joint_limits, RobotModel.ur10()))
    moved_goals(planner, args)
    bench_move(planner, args.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
