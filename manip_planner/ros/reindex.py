"""``reindex``: rebuild the summary and ``metadata.yaml`` of a bag whose writer died (like ``ros2 bag reindex``).

``ros2 run manip_planner reindex BAG [BAG ...]`` (or the ``reindex`` console script)

For each bag folder (or single ``.mcap`` file): files whose footer and summary are intact
are left as they are; a file cut short (a writer killed while writing, a full disk) is
rewritten with every complete record up to the first torn one and a new summary; then
``metadata.yaml`` is written from the files (see :mod:`manip_planner.ros.bag.reindex`).
planner_node's run logs keep their summary and ``metadata.yaml`` current after every
plan, so they normally need this only when the kill hit the write itself.

Exit status: 0 when every bag was reindexed, 2 when one could not be (missing, not
MCAP, unsupported storage, unwritable).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from manip_planner.exceptions import ManipPlannerError
from manip_planner.ros.bag.reindex import reindex_bag

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="reindex",
        description="Rebuild the MCAP summary and metadata.yaml of a rosbag2 MCAP bag whose writer died "
        "(like `ros2 bag reindex`). Intact files are left as they are; a torn file is rewritten with every "
        "complete record. Exit 0 when every bag was reindexed, 2 when one could not be.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 MCAP folder or .mcap file")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point; returns the exit status (0 done, 2 a bag could not be reindexed)."""
    if argv is None:
        argv = sys.argv[1:]
    try:  # drop ROS arguments that ros2 run may append
        from rclpy.utilities import remove_ros_args

        argv = remove_ros_args(["reindex"] + list(argv))[1:]
    except ImportError:
        pass
    args = _parser().parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            reports = reindex_bag(bag)
        except ManipPlannerError as exc:
            print(f"reindex: [{getattr(exc, 'code', 'error')}] {exc}", file=sys.stderr)
            status = 2
            continue
        for r in reports:
            if r.rewritten:
                print(
                    f"{r.path}: rebuilt ({r.reason}): {r.messages} messages kept, "
                    f"{r.dropped_bytes} bytes of a torn tail dropped"
                )
            else:
                print(f"{r.path}: summary intact, {r.messages} messages")
        if Path(bag).is_dir():
            total = sum(r.messages for r in reports)
            print(f"{Path(bag) / 'metadata.yaml'}: written ({total} messages in {len(reports)} file(s))")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
