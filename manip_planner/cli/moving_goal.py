"""``manip-plan moving``: iSAM2 replans vs batch re-solves vs the NEO-style controller on a moving target.

The experiment is :mod:`manip_planner.cli.following` (METHOD.md section 20); this module holds
the command's arguments, its table and its figures (``docs/figures/moving_goal_*.png``):

``manip-plan moving [--robots ur10,panda] [--paths 3] [--seed 0] [--duration 3] [--rate 20]
[--horizon 0.6] [--restart 0.25] [--max-polish-iterations K] [--out docs/figures] [--markdown F]``

Importing it is cheap (the experiment is imported when the command runs).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence, Tuple

__all__ = ["add_parser", "run_moving", "summarize", "table_markdown", "plot"]

METHODS = ("isam2", "batch", "neo")


def add_parser(sub) -> None:
    """Add the ``moving`` subcommand to the subparsers ``sub`` of ``manip-plan``."""
    p = sub.add_parser("moving", help="moving target: iSAM2 replans vs batch re-solves vs NEO (latency, tracking)")
    p.add_argument("--robots", default="ur10,panda", help="comma-separated robots (ur10, panda), default both")
    p.add_argument("--paths", type=int, default=3, help="random target paths per robot, default 3")
    p.add_argument("--seed", type=int, default=0, help="seed of the path generator, default 0")
    p.add_argument("--duration", type=float, default=3.0, help="length of each run, s, default 3")
    p.add_argument("--rate", type=float, default=20.0, help="goal updates per second, default 20")
    p.add_argument("--horizon", type=float, default=0.6, help="duration of each plan, s, default 0.6")
    p.add_argument(
        "--restart", type=float, default=0.25, help="isam2: new replanner when less than this is left after t_k, s"
    )
    p.add_argument(
        "--max-polish-iterations",
        type=int,
        default=None,
        help="isam2: bound on the polish iterations per update (default: polish to convergence)",
    )
    p.add_argument("--out", default=None, help="directory for moving_goal_latency.png and moving_goal_tracking.png")
    p.add_argument("--markdown", default=None, help="also write the table as Markdown to this file")
    p.add_argument("--verbose", action="store_true", help="one line per path and method")


def summarize(runs: Sequence) -> Dict[str, str]:
    """Table cells of one method over several paths (:class:`~manip_planner.cli.following.MethodRun`)."""
    import numpy as np

    lat = 1e3 * np.concatenate([np.asarray(r.latencies) for r in runs])
    err = 1e3 * np.concatenate([r.tracking_error for r in runs])
    bad = [r.violation for r in runs if r.violation]
    inc = np.concatenate([np.asarray(r.incremental, dtype=bool) for r in runs])
    if inc.size == lat.size and inc.any():
        li = lat[inc]
        incremental = f"{np.median(li):.1f} / {np.percentile(li, 95):.1f} / {li.max():.1f} ({inc.sum()})"
    else:
        incremental = "-"
    return {
        "updates": f"{lat.size}",
        "latency p50 / p95 / max (ms)": f"{np.median(lat):.1f} / {np.percentile(lat, 95):.1f} / {lat.max():.1f}",
        "updates from t_k alone p50 / p95 / max (ms) (count)": incremental,
        "restarts / failures": f"{sum(r.restarts for r in runs)} / {sum(r.failures for r in runs)}",
        "tracking error mean / p95 / max (mm)": f"{err.mean():.1f} / {np.percentile(err, 95):.1f} / {err.max():.1f}",
        "mean lambda/lambda_max": f"{np.mean([r.mean_lambda_ratio for r in runs]):.3f}",
        "limit violations": f"{len(bad)}/{len(runs)}" + (f" ({bad[0]})" if bad else ""),
    }


def table_markdown(results: Dict[Tuple[str, str], List]) -> str:
    """The Markdown table of :func:`run_moving` (rows robot x method)."""
    columns = None
    lines = []
    for (robot, method), runs in results.items():
        cells = summarize(runs)
        if columns is None:
            columns = list(cells)
            lines.append("| robot | method | " + " | ".join(columns) + " |")
            lines.append("|---" * (len(columns) + 2) + "|")
        lines.append(f"| {robot} | {method} | " + " | ".join(cells[c] for c in columns) + " |")
    return "\n".join(lines)


def ratio_lines(results: Dict[Tuple[str, str], List]) -> str:
    """Median latency ratios batch / isam2 per robot: all updates, and the updates from t_k alone."""
    import numpy as np

    lines = []
    for robot in sorted({r for r, _ in results}):
        if (robot, "isam2") not in results or (robot, "batch") not in results:
            continue
        med = {}
        for method in ("isam2", "batch"):
            lat = np.concatenate([np.asarray(r.latencies) for r in results[(robot, method)]])
            inc = np.concatenate([np.asarray(r.incremental, dtype=bool) for r in results[(robot, method)]])
            med[method] = (np.median(lat), np.median(lat[inc]) if inc.any() else float("nan"))
        lines.append(
            f"{robot}: batch / isam2 median latency {med['batch'][0] / med['isam2'][0]:.2f}x over all updates, "
            f"{med['batch'][1] / med['isam2'][1]:.2f}x over the updates from t_k"
        )
    return "\n".join(lines)


def plot(results: Dict[Tuple[str, str], List], out: Path) -> List[Path]:
    """``moving_goal_latency.png`` and ``moving_goal_tracking.png`` in ``out``."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    robots = sorted({r for r, _ in results})
    colors = {"isam2": "tab:blue", "batch": "tab:orange", "neo": "tab:green"}
    fig, axes = plt.subplots(1, len(robots), figsize=(5.5 * len(robots), 3.8), squeeze=False)
    for ax, robot in zip(axes[0], robots):
        for method in METHODS:
            runs = results.get((robot, method))
            if not runs:
                continue
            lat = np.sort(1e3 * np.concatenate([np.asarray(r.latencies) for r in runs]))
            ax.plot(lat, np.arange(1, lat.size + 1) / lat.size, label=method, color=colors[method])
        ax.axvline(50.0, color="gray", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("latency per update (ms; neo: per 10 ms control step)")
        ax.set_ylabel("fraction of updates")
        ax.set_title(f"{robot}: planning latency (goal updates at 20 Hz)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    latency_png = out / "moving_goal_latency.png"
    fig.savefig(latency_png, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(robots), figsize=(5.5 * len(robots), 6.0), squeeze=False, sharex="col")
    for col, robot in enumerate(robots):
        for method in METHODS:
            runs = results.get((robot, method))
            if not runs:
                continue
            r = runs[0]
            axes[0][col].plot(r.times, 1e3 * r.tracking_error, label=method, color=colors[method])
            axes[1][col].plot(r.times, r.lambda_ratio, label=method, color=colors[method])
        axes[0][col].set_ylabel("tool to target (mm)")
        axes[0][col].set_title(f"{robot}: first path")
        axes[1][col].set_ylabel("lambda / lambda_max")
        axes[1][col].set_xlabel("time (s)")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
            ax.legend()
    fig.tight_layout()
    tracking_png = out / "moving_goal_tracking.png"
    fig.savefig(tracking_png, dpi=110)
    plt.close(fig)
    return [latency_png, tracking_png]


def run_moving(args) -> int:
    """``manip-plan moving``: print the table (and write the figures)."""
    from manip_planner.cli.following import run_experiment
    from manip_planner.cli.output import EXIT_OK

    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    results = run_experiment(
        robots,
        args.paths,
        args.seed,
        args.duration,
        rate=args.rate,
        horizon=args.horizon,
        restart=args.restart,
        max_polish_iterations=args.max_polish_iterations,
        progress=print if args.verbose else None,
    )
    table = table_markdown(results)
    table += "\n\n" + ratio_lines(results)
    polish = "converged polish" if args.max_polish_iterations is None else f"polish <= {args.max_polish_iterations}"
    head = (
        f"moving target: {args.paths} paths per robot, seed {args.seed}, {args.duration:g} s each, goal updates at "
        f"{args.rate:g} Hz, horizon {args.horizon:g} s (isam2 restarts below {args.restart:g} s left, {polish})"
    )
    print(head + "\n\n" + table)
    if args.markdown:
        Path(args.markdown).write_text(head + "\n\n" + table + "\n")
    if args.out:
        for png in plot(results, Path(args.out)):
            print(f"wrote {png}")
    return EXIT_OK
