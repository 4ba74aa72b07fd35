"""Measurements of the collision distances and of the self-collision factors.

Usage (from the repository root, with the project's venv)::

    .venv/bin/python scripts/bench_collision.py distances          # us per state, obstacle and self pairs
    .venv/bin/python scripts/bench_collision.py kernels [--cases 300] [--seed 0]
                                                 # batched closed forms vs pinocchio+coal vs python-fcl on
                                                 # random obstacle sets and configurations: CPU us per state,
                                                 # largest distance difference on separated pairs
    .venv/bin/python scripts/bench_collision.py plans [--runs 7]    # plan time without / with self-collision
    .venv/bin/python scripts/bench_collision.py random [--n 20] [--seed 1]
                                                 # random UR10/Panda problems: self-collision of ok plans,
                                                 # without (before) and with the self-collision factors,
                                                 # checked on the collision meshes

Timings are medians (or best of repeats for the per-state figures) measured in one
process, interleaved, so ratios are side by side; absolute values depend on the load
(``kernels`` reports process CPU time, less sensitive to other processes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from manip_planner.cli.mesh_check import mesh_self_collision
from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import ManipPlannerError
from manip_planner.io.srdf_file import load_srdf
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import TABLE, UNCONSTRAINED


def _best_us(fn, items, reps=3):
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        for x in items:
            fn(x)
        best = min(best, (time.perf_counter() - t) / len(items))
    return best * 1e6


def distances() -> None:
    robot = RobotModel.ur10()
    caps = derive_link_capsules(robot)
    data = robot.create_data()
    rng = np.random.default_rng(0)
    Q = [robot.random_configuration(rng) for _ in range(500)]
    sets = {
        "table (1 box)": list(TABLE.obstacles),
        "box+sphere+cylinder": [
            Box((0.75, -0.15, 0.85), (0.6, 1.0, 0.05)),
            Sphere((0.5, 0.3, 0.4), 0.2),
            Cylinder((0.5, -0.3, 0.4), 0.15, 0.7),
        ],
    }
    print("| obstacles | pairs | d + Jacobian, us/state | d only, us/state |")
    print("|---|---|---|---|")
    for name, obs in sets.items():
        checker = ArmCollisionChecker(robot, caps, obs)
        with_j = _best_us(lambda q, c=checker: c.signed_distances(data, q), Q)
        only = _best_us(lambda q, c=checker: c.signed_distances(data, q, False), Q)
        print(f"| {name} | {checker.n_pairs} | {with_j:.1f} | {only:.1f} |")
    print()
    print("| self-collision | pairs | single state | batches of 4 | batches of 50 (a trajectory) |")
    print("|---|---|---|---|---|")
    for r in (robot, RobotModel.panda()):
        sc = SelfCollisionChecker.for_robot(r, srdf_xml=load_srdf("", r))
        d = r.create_data()
        Qr = np.array([r.random_configuration(rng) for _ in range(500)])
        single = _best_us(lambda q, c=sc, w=d: c.signed_distances(w, q), Qr)
        b4 = _best_us(lambda k, c=sc, w=d, X=Qr: c.signed_distances_batch(w, X[k : k + 4]), range(0, 500, 4)) / 4
        b50 = _best_us(lambda k, c=sc, w=d, X=Qr: c.signed_distances_batch(w, X[k : k + 50]), range(0, 500, 50)) / 50
        print(f"| {r.name} | {sc.n_pairs} | {single:.1f} us | {b4:.1f} us | {b50:.1f} us |")


def _cpu_us(fn, reps: int = 5, number: int = 3) -> float:
    """Best process CPU time of ``number`` calls of ``fn`` over ``reps`` repeats, us per call."""
    best = float("inf")
    for _ in range(reps):
        t = time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - t) / number)
    return best * 1e6


def _random_obstacles(rng, count: int):
    """Obstacles of random kind, size and place in the UR10's reach (base frame)."""
    out = []
    for k in range(count):
        c = rng.uniform([-0.9, -0.9, -0.1], [0.9, 0.9, 1.2])
        kind = k % 3
        if kind == 0:
            out.append(Box(c, rng.uniform(0.05, 0.6, size=3), name=f"box{k}"))
        elif kind == 1:
            out.append(Sphere(c, rng.uniform(0.05, 0.3), name=f"sphere{k}"))
        else:
            out.append(Cylinder(c, rng.uniform(0.05, 0.25), rng.uniform(0.1, 0.9), name=f"cylinder{k}"))
    return out


def _fcl_distances(robot, data, caps, obstacles, q):
    """python-fcl distances (capsule GJK) of every (capsule, obstacle) pair at q, capsule-major."""
    import fcl

    robot.forward(data, q)
    out = []
    objs = [o.fcl_object() for o in obstacles]
    for c in caps:
        bMf = robot.bMframe(data, c.frame_id)
        a, b = bMf.act(np.asarray(c.p0, dtype=float)), bMf.act(np.asarray(c.p1, dtype=float))
        length = float(np.linalg.norm(b - a))
        if length > 0.0:
            z = (b - a) / length
            x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
            x /= np.linalg.norm(x)
            R = np.column_stack((x, np.cross(z, x), z))
            geom = fcl.Capsule(c.radius, length)
        else:
            R, geom = np.eye(3), fcl.Sphere(c.radius)
        cap = fcl.CollisionObject(geom, fcl.Transform(R, 0.5 * (a + b)))
        for o in objs:
            out.append(fcl.distance(cap, o, fcl.DistanceRequest(), fcl.DistanceResult()))
    return np.array(out)


def _obstacle_row(robot, caps, data, obstacles, Q) -> str:
    checker = ArmCollisionChecker(robot, caps, obstacles)
    Q50 = Q[:50]
    exact = checker.evaluate(Q).d
    coal_d = np.array([checker.signed_distances(data, q, with_jacobian=False)[0] for q in Q])
    n_fcl = min(Q.shape[0], 60)
    fcl_d = np.array([_fcl_distances(robot, data, caps, obstacles, q) for q in Q[:n_fcl]])
    sep, sep_f = exact > 1e-3, exact[:n_fcl] > 1e-3
    cells = [
        _cpu_us(lambda: checker.evaluate(Q50)) / 50,
        _cpu_us(lambda: checker.evaluate(Q50, cutoff=0.05)) / 50,
        _cpu_us(lambda: checker.distances_and_jacobians(Q50)) / 50,
        _cpu_us(lambda: [checker.signed_distances(data, q) for q in Q50], 3, 1) / 50,
        _cpu_us(lambda: [checker.signed_distances(data, q, with_jacobian=False) for q in Q50], 3, 1) / 50,
        _cpu_us(lambda: [_fcl_distances(robot, data, caps, obstacles, q) for q in Q50[:10]], 3, 1) / 10,
    ]
    diff_coal = np.abs(exact - coal_d)[sep].max()
    diff_fcl = np.abs(exact[:n_fcl] - fcl_d)[sep_f].max()
    times = " | ".join(f"{c:.1f}" for c in cells)
    return f"| {len(obstacles)} random | {checker.n_pairs} | {times} | {diff_coal:.1e} m | {diff_fcl:.1e} m |"


def _self_row(robot, rng) -> str:
    sc = SelfCollisionChecker.for_robot(robot, srdf_xml=load_srdf("", robot))
    Q = np.array([robot.random_configuration(rng) for _ in range(50)])
    data = robot.create_data()
    cells = [
        _cpu_us(lambda: sc.evaluate(Q)) / 50,
        _cpu_us(lambda: sc.evaluate(Q, cutoff=0.01)) / 50,
        _cpu_us(lambda: [sc.signed_distances(data, q) for q in Q], 3, 1) / 50,
    ]
    return f"| {robot.name} | {sc.n_pairs} | " + " | ".join(f"{c:.1f}" for c in cells) + " |"


def kernels(cases: int, seed: int) -> None:
    """Batched closed forms against pinocchio + coal and python-fcl on random cases."""
    robot = RobotModel.ur10()
    caps = derive_link_capsules(robot)
    data = robot.create_data()
    rng = np.random.default_rng(seed)
    print(f"UR10, {len(caps)} capsules; {cases} random configurations per obstacle set; CPU us per state")
    print()
    print(
        "| obstacles | pairs | batched, 50 states (d) | batched, 50 states (d, hinge cutoff 5 cm) | "
        "batched, 50 states (d + all Jacobian rows) | one state (d + Jacobian) | pinocchio+coal computeDistances "
        "(d, one state) | python-fcl (d, one state) | max abs diff vs coal, separated pairs | vs python-fcl |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for count in (1, 3, 6):
        obstacles = _random_obstacles(rng, count)
        Q = np.array([robot.random_configuration(rng) for _ in range(cases)])
        print(_obstacle_row(robot, caps, data, obstacles, Q))
    print()
    print(
        "| self-collision | pairs | batched, 50 states (d) | batched, 50 states (d, cutoff 1 cm) | one state (d + J) |"
    )
    print("|---|---|---|---|---|")
    for r in (robot, RobotModel.panda()):
        print(_self_row(r, rng))


def plans(runs: int) -> None:
    robot = RobotModel.ur10()
    srdf = load_srdf("", robot)
    print("| scenario | planner | without self-collision | with | ratio | iterations (without/with), status |")
    print("|---|---|---|---|---|---|")
    for sc in (UNCONSTRAINED, TABLE):
        planners = {
            flag: Planner(robot, PlannerConfig(self_collision=flag, **sc.config), obstacles=sc.obstacles, srdf_xml=srdf)
            for flag in (False, True)
        }
        for sing in (False, True):
            req = PlanRequest(start_q=sc.start, goal_position=sc.goal, use_singularity=sing)
            times = {False: [], True: []}
            res = {}
            for _ in range(runs):
                for flag, p in planners.items():
                    t = time.perf_counter()
                    res[flag] = p.plan(req)
                    times[flag].append(time.perf_counter() - t)
            off, on = np.median(times[False]), np.median(times[True])
            print(
                f"| {sc.name} | {'singularity-aware' if sing else 'GPMP2'} | {off * 1e3:.1f} ms | {on * 1e3:.1f} ms "
                f"| {on / off:.2f} | {res[False].iterations}/{res[True].iterations}, {res[True].status.value} |"
            )


def random_problems(n: int, seed: int) -> None:
    print("| robot | planner | problems | ok | ok with mesh self-collision | ok with capsule contact | statuses |")
    print("|---|---|---|---|---|---|---|")
    for name in ("ur10", "panda"):
        robot = RobotModel.ur10() if name == "ur10" else RobotModel.panda()
        srdf = load_srdf("", robot)
        before = Planner(robot, PlannerConfig(self_collision=False))
        after = Planner(robot, srdf_xml=srdf)
        sc = after.self_checker
        data = robot.create_data()
        rng = np.random.default_rng(seed)
        stats = {k: {"ok": 0, "mesh": 0, "caps": 0, "status": {}} for k in ("before", "after")}
        done = 0
        while done < n:
            q0, qg = robot.random_configuration(rng), robot.random_configuration(rng)
            if sc.min_clearance(data, q0)[0] < 0.0 or sc.min_clearance(data, qg)[0] < 0.0:
                continue
            if not mesh_self_collision(robot, np.vstack([q0, qg]))[0]:
                continue
            req = PlanRequest(start_q=q0, goal_position=robot.tool_position(data, qg), duration=3.0)
            for key, planner in (("before", before), ("after", after)):
                st = stats[key]
                try:
                    res = planner.plan(req)
                except ManipPlannerError as exc:
                    st["status"][exc.code] = st["status"].get(exc.code, 0) + 1
                    continue
                st["status"][res.status.value] = st["status"].get(res.status.value, 0) + 1
                if res.success:
                    st["ok"] += 1
                    st["mesh"] += not mesh_self_collision(robot, res.sampled.positions)[0]
                    st["caps"] += sc.min_clearance_along(data, res.sampled.positions)[0] < 0.0
            done += 1
        for key, st in stats.items():
            print(f"| {name} | {key} | {n} | {st['ok']} | {st['mesh']} | {st['caps']} | {st['status']} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("distances")
    k = sub.add_parser("kernels")
    k.add_argument("--cases", type=int, default=300)
    k.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("plans")
    p.add_argument("--runs", type=int, default=7)
    r = sub.add_parser("random")
    r.add_argument("--n", type=int, default=20)
    r.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    if args.what == "distances":
        distances()
    elif args.what == "kernels":
        kernels(args.cases, args.seed)
    elif args.what == "plans":
        plans(args.runs)
    else:
        random_problems(args.n, args.seed)


if __name__ == "__main__":
    main()
