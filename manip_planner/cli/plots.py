"""Figures of the experiments (matplotlib lives here, never in the math core)."""

from __future__ import annotations

import os
from typing import Dict, List

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["paper_figures", "tool_path", "equal_time_figure"]

COLORS = {"GPMP2": "tab:red", "singularity-aware": "tab:blue", "reactive": "tab:green"}
LABELS = {"reactive": "NEO-style QP (best arrived)"}


def tool_path(robot, positions: np.ndarray) -> np.ndarray:
    """Tool positions (K, 3) of joint positions (K, n), base frame, m."""
    data = robot.create_data()
    return np.array([robot.tool_position(data, q) for q in positions])


def _box_edges(ax, box):
    c, s = np.asarray(box.center), np.asarray(box.size) / 2
    corners = np.array(
        [[c[0] + sx * s[0], c[1] + sy * s[1], c[2] + sz * s[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(np.abs(corners[i] - corners[j]) > 1e-12) == 1:
                ax.plot(*zip(corners[i], corners[j]), color="0.4", lw=1)


def paper_figures(
    robot,
    results: Dict[str, Dict[str, tuple]],
    sweep: List[int],
    sweep_data: Dict[str, List[float]],
    reactive,
    out: str,
) -> List[str]:
    """Write the paper-style figures; returns the written paths.

    ``results[scenario][method] = (planner, PlanResult, TrajectoryMetrics)``.
    """
    written = []
    names = list(results)
    # 1. Normalized manipulability over time.
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 3.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        curves = {label: (r.sampled.times, r.sampled.manipulability) for label, (_, r, _) in results[name].items()}
        if name == "unconstrained" and reactive is not None:
            keep = reactive.times <= curves["GPMP2"][0][-1] + 1e-9
            curves["reactive"] = (reactive.times[keep], reactive.manipulability[keep])
        top = max(float(np.max(v)) for _, v in curves.values())
        for label, (t, v) in curves.items():
            ax.plot(t, v / top, label=LABELS.get(label, label), color=COLORS[label])
        ax.set_title(f"{name}: manipulability / max observed")
        ax.set_xlabel("t [s]")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
        ax.legend()
    path = os.path.join(out, "manipulability.png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    # 2. Tool paths in 3D.
    fig = plt.figure(figsize=(5.5 * len(names), 4.8))
    for k, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), k + 1, projection="3d")
        for label, (planner, r, _) in results[name].items():
            p = tool_path(robot, r.sampled.positions)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], label=label, color=COLORS[label])
            ax.scatter(*p[0], color="k", s=12)
            ax.scatter(*p[-1], color=COLORS[label], marker="*", s=50)
            for obstacle in planner.obstacles:
                if hasattr(obstacle, "size"):
                    _box_edges(ax, obstacle)
        ax.set_title(f"{name}: tool path (base_link, m)")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.legend()
    path = os.path.join(out, "tool_path.png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    # 3. Joint trajectories.
    n = robot.n_dof
    fig, axes = plt.subplots(len(names), n, figsize=(2.6 * n, 2.4 * len(names)), squeeze=False, sharex=True)
    for row, name in enumerate(names):
        for label, (_, r, _) in results[name].items():
            for j in range(n):
                axes[row, j].plot(r.sampled.times, r.sampled.positions[:, j], color=COLORS[label], label=label)
        for j in range(n):
            axes[row, j].set_title(f"{name}: {robot.joint_names[j]}", fontsize=8)
            axes[row, j].grid(alpha=0.3)
        axes[row, 0].set_ylabel("q [rad]")
    axes[0, 0].legend(fontsize=7)
    for j in range(n):
        axes[-1, j].set_xlabel("t [s]")
    path = os.path.join(out, "joints.png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    # 4. Interpolation sweep.
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, means in sweep_data.items():
        ax.plot(sweep, means, marker="o", label=name)
    ax.set_xlabel("interpolated states per interval")
    ax.set_ylabel("time-mean manipulability")
    ax.grid(alpha=0.3)
    ax.legend()
    path = os.path.join(out, "interp_sweep.png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written


def equal_time_figure(pairs, out: str) -> str:
    """Manipulability over time of each NEO-style controller run and of the plan with its arrival time.

    ``pairs``: ``(label, ReactiveResult, PlanResult or None)``. Returns the written path.
    """
    fig, axes = plt.subplots(1, max(len(pairs), 1), figsize=(3.6 * max(len(pairs), 1), 3.2), squeeze=False)
    for ax, (label, run, plan) in zip(axes[0], pairs):
        ax.plot(run.times, run.manipulability, color=COLORS["reactive"], label="NEO-style QP")
        if plan is not None:
            ax.plot(plan.sampled.times, plan.sampled.manipulability, color=COLORS["singularity-aware"], label="plan")
            ax.set_title(f"{label}: T = {run.arrival_time_s:.2f} s", fontsize=9)
        else:
            ax.set_title(f"{label}: not arrived", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("manipulability")
    axes[0, 0].legend(fontsize=7)
    path = os.path.join(out, "equal_time.png")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
