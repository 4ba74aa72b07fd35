"""A PNG plot of a planner_node run log: manipulability and joint positions of its plans.

``python -m manip_planner.ros.run_plot BAG OUT.png``

Every JointTrajectory of the log is drawn (by default those sent to the controller and
those returned by the ``~/plan`` service): the manipulability along it (computed from
its positions with the robot model, over the robot's lambda_max) in the top panel, its
joint positions below. The label of each curve says where it came from and whether
singularity avoidance was on (from the diagnostics record of the plan).
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional, Sequence

from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
from manip_planner.msg_adapters.trajectory import joint_trajectory_to_arrays

__all__ = ["RunPlan", "load_plans", "plot_run", "main"]


class RunPlan:
    """One logged trajectory.

    Attributes
    ----------
    topic : str
    times : np.ndarray
        Shape (K,), s from the trajectory start.
    positions : np.ndarray
        Shape (K, n), rad.
    use_singularity : bool or None
        From the plan's diagnostics record.
    label : str
    """

    def __init__(self, topic, times, positions, use_singularity, label):
        self.topic = topic
        self.times = times
        self.positions = positions
        self.use_singularity = use_singularity
        self.label = label


def load_plans(bag: str, joint_names: Sequence[str]) -> List[RunPlan]:
    """The trajectories of a run log, each with the options of its diagnostics record."""
    from manip_planner.ros.bag_log import read_bag

    plans: List[RunPlan] = []
    pending: List[RunPlan] = []
    for topic, msg, _ in read_bag(bag):
        type_name = type(msg).__name__
        if type_name == "JointTrajectory":
            times, positions, _ = joint_trajectory_to_arrays(msg, joint_names)
            pending.append(RunPlan(topic, times, positions, None, topic))
        elif type_name == "DiagnosticArray" and pending:
            for status in diagnostics_to_dicts(msg):
                use = status.get("use_singularity_avoidance")
                method = status.get("method") or ""
                for plan in pending:
                    plan.use_singularity = use
                    kind = "singularity-aware" if use else "plain GPMP2"
                    where = "service reply" if plan.topic.endswith("/plan/trajectory") else "executed"
                    plan.label = f"{kind} ({method}, {where})"
            plans.extend(pending)
            pending = []
    plans.extend(pending)
    # The node logs an executed service plan twice (service reply and controller topic).
    unique, seen = [], set()
    for plan in plans:
        key = (plan.times.size, float(plan.positions.sum()))
        if key not in seen:
            seen.add(key)
            unique.append(plan)
    return unique


def plot_run(bag: str, out_png: str, robot=None, title: Optional[str] = None) -> str:
    """Write the plot of ``bag`` to ``out_png`` and return its path.

    Parameters
    ----------
    bag : str
        Run-log folder or ``.mcap`` file.
    out_png : str
    robot : RobotModel, optional
        Default: the UR10 of example-robot-data.
    title : str, optional
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from manip_planner.kinematics.manipulability import ManipulabilityModel
    from manip_planner.kinematics.robot_model import RobotModel

    robot = robot if robot is not None else RobotModel.ur10()
    model = ManipulabilityModel(robot)
    data = robot.create_data()
    plans = load_plans(bag, robot.joint_names)
    fig, (ax_m, ax_q) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for plan in plans:
        lam = model.values(data, plan.positions) / model.lambda_max
        style = "-" if plan.use_singularity or plan.use_singularity is None else "--"
        (line,) = ax_m.plot(plan.times, lam, style, label=plan.label)
        for j in range(plan.positions.shape[1]):
            ax_q.plot(plan.times, plan.positions[:, j], style, color=line.get_color(), linewidth=1.0, alpha=0.8)
    ax_m.set_ylabel("manipulability / lambda_max")
    ax_m.set_ylim(bottom=0.0)
    ax_m.grid(True, alpha=0.3)
    if plans:
        ax_m.legend(fontsize=8)
    ax_q.set_xlabel("time from trajectory start [s]")
    ax_q.set_ylabel("joint positions [rad]")
    ax_q.grid(True, alpha=0.3)
    fig.suptitle(title or f"planner_node run log: {len(plans)} trajectories")
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m manip_planner.ros.run_plot BAG OUT.png``."""
    p = argparse.ArgumentParser(prog="run_plot", description="Plot a planner_node run log.")
    p.add_argument("bag")
    p.add_argument("out_png")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    print(plot_run(args.bag, args.out_png))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
