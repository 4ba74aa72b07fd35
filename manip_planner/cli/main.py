"""``manip-plan``: plan from the command line, reproduce the paper, benchmark.

Subcommands
-----------
plan
    One plan; ``--json`` prints exactly one JSON object on stdout. Exit code 0 for
    ok, 2 for invalid input, 1 for a planning failure.
paper
    The paper's experiments (:mod:`manip_planner.cli.paper`): table and figures.
bench
    Timing benchmarks (:mod:`manip_planner.cli.bench`).
random
    Random benchmark of GPMP2, the singularity-aware planner and the NEO-style
    controller (:mod:`manip_planner.cli.random_bench`).

A one-shot ``plan`` does no avoidable work before and after its plan: only the
subcommand's own parser is built, and the process entry (:func:`console_main`, the console
script and ``python -m manip_planner.cli.main``) ends a ``plan`` run with
:func:`exit_now`: standard streams flushed, the interpreter's exit handlers run
(``atexit``: logging, coverage), then ``os._exit``, which skips the teardown of the
interpreter and of the native libraries (gtsam's static destructors alone take tens of
milliseconds); it also runs OpenBLAS single-threaded (``OPENBLAS_NUM_THREADS=1`` unless
set: the plan's matrices are small, a worker thread only spins). :func:`main` itself
always returns its exit code.
"""

from __future__ import annotations

import argparse
import atexit
import os
import sys
from typing import List, Optional

from manip_planner.cli.output import EXIT_FAILURE, EXIT_INVALID, EXIT_OK  # noqa: F401  (re-exported)
from manip_planner.cli.output import emit as _emit
from manip_planner.exceptions import InvalidInputError, ManipPlannerError


class _ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of exiting, so --json can report the error."""

    def error(self, message):
        raise _ArgumentError(message)


def _attach_negative_values(argv: List[str]) -> List[str]:
    """``--start -1.2,0.3`` -> ``--start=-1.2,0.3``: joint angles are often negative, and
    argparse takes a value starting with ``-`` (other than a plain number) for an option."""
    out: List[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (
            arg.startswith("--")
            and "=" not in arg
            and nxt is not None
            and len(nxt) > 1
            and nxt[0] == "-"
            and (nxt[1].isdigit() or nxt[1] == ".")
        ):
            out.append(f"{arg}={nxt}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


#: The subcommands, in the order of ``manip-plan --help``.
COMMANDS = ("plan", "paper", "bench", "random", "moving")


def build_parser(command: Optional[str] = None) -> argparse.ArgumentParser:
    """The ``manip-plan`` argument parser.

    Parameters
    ----------
    command : str, optional
        One of :data:`COMMANDS`: build only that subcommand's parser (what :func:`main` does
        when the first argument names one; the rest is never parsed). None: all of them.
    """
    parser = _Parser(prog="manip-plan", description="Singularity-aware GP trajectory planning.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.required = True
    if command in (None, "plan"):
        _add_plan_parser(sub)
    if command in (None, "paper"):
        _add_paper_parser(sub)
    if command in (None, "bench"):
        _add_bench_parser(sub)
    if command in (None, "random"):
        _add_random_parser(sub)
    if command in (None, "moving"):
        from manip_planner.cli.moving_goal import add_parser

        add_parser(sub)  # manip-plan moving
    return parser


def _add_plan_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan one trajectory")
    p.add_argument("--start", required=True, help="start configuration Q1,..,Qn (rad)")
    p.add_argument("--goal", required=True, help="goal position X,Y,Z of the tool in the base frame (m)")
    p.add_argument("--robot", default="ur10", help="'ur10' (default), 'panda' or a URDF file")
    p.add_argument("--base", default=None, help="base frame (default: URDF root link; base_link for ur10)")
    p.add_argument("--tool", default=None, help="tool frame (default tool0; panda_hand_tcp for panda)")
    p.add_argument("--joints", default=None, help="planned joints J1,..,Jn (default: the chain to the tool)")
    p.add_argument("--no-singularity", action="store_true", help="plain GPMP2: no singularity factors")
    p.add_argument("--support", type=int, default=None, help="number of support intervals N")
    p.add_argument("--interp", type=int, default=None, help="interpolated states per interval")
    p.add_argument("--duration", default=None, help="trajectory duration (s), or 'auto': the shortest feasible")
    p.add_argument(
        "--joint-limits",
        default=None,
        help="MoveIt joint_limits.yaml merged over the URDF limits (default: the shipped one of ur10/panda)",
    )
    p.add_argument("--velocity-scaling", type=float, default=None, help="velocity limit scaling in (0, 1]")
    p.add_argument("--acceleration-scaling", type=float, default=None, help="acceleration limit scaling in (0, 1]")
    p.add_argument("--allowed-planning-time", type=float, default=None, help="planning deadline (s)")
    p.add_argument("--sample-dt", type=float, default=0.01, help="output sample period (s), default 0.01")
    p.add_argument(
        "--obstacle",
        action="append",
        default=[],
        help="box:CX,CY,CZ,SX,SY,SZ | sphere:CX,CY,CZ,R | cylinder:CX,CY,CZ,R,H (repeatable)",
    )
    p.add_argument("--config", default=None, help="YAML file of planner settings")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _add_paper_parser(sub) -> None:
    pp = sub.add_parser("paper", help="reproduce the paper's experiments (table and figures)")
    pp.add_argument("--out", default="docs/figures", help="directory for the PNG figures")
    pp.add_argument("--interp-sweep", default="0,2,4,8", help="interpolated states per interval to sweep")
    pp.add_argument("--random", type=int, default=20, help="random nearly singular problems to test (0: none)")
    pp.add_argument("--seed", type=int, default=1)
    pp.add_argument("--markdown", default=None, help="also write the tables as Markdown to this file")
    pp.add_argument(
        "--neo-gains",
        default="2:0.3,4:0.3,8:0.3,4:1,8:1",
        help="NEO-style controller gains KP:KM,... (position gain 1/s, manipulability gain) for the equal-time table",
    )


def _add_bench_parser(sub) -> None:
    pb = sub.add_parser("bench", help="timing benchmarks (medians over repeated runs)")
    pb.add_argument("--runs", type=int, default=20, help="runs per figure (>= 1)")
    pb.add_argument("--quick", action="store_true", help="fewer support-state sizes and runs, for smoke tests")


def _add_random_parser(sub) -> None:
    pr = sub.add_parser("random", help="random benchmark: GPMP2 vs singularity-aware vs NEO, with limit checks")
    pr.add_argument("--problems", type=int, default=50, help="number of problems (>= 1), default 50")
    pr.add_argument("--seed", type=int, default=0, help="seed of the problem generator, default 0")
    pr.add_argument("--robots", default="ur10,panda", help="comma-separated robots (ur10, panda), default both")
    pr.add_argument(
        "--duration",
        default=None,
        help="plan duration s, or 'auto' (shortest feasible); default max(2 s, 1.5x the rest-to-rest bound)",
    )
    pr.add_argument("--no-neo", action="store_true", help="skip the NEO-style controller and equal-time plans")
    pr.add_argument("--markdown", default=None, help="also write the table as Markdown to this file")
    pr.add_argument("--verbose", action="store_true", help="one progress line per problem")


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the ``manip-plan`` console script; returns the exit code."""
    argv = _attach_negative_values(list(sys.argv[1:] if argv is None else argv))
    want_json = "--json" in argv
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    try:
        args = parser.parse_args(argv)
    except _ArgumentError as exc:
        return _report_invalid(str(exc), want_json, parser)
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    try:
        if args.command == "plan":
            from manip_planner.cli.plan_cmd import run_plan

            return run_plan(args)
        if args.command == "paper":
            from manip_planner.cli.paper import run_paper

            return run_paper(args)
        if args.command == "moving":
            from manip_planner.cli.moving_goal import run_moving

            return run_moving(args)
        if args.command == "random":
            from manip_planner.cli.random_bench import run_random

            return run_random(args)
        from manip_planner.cli.bench import run_bench

        return run_bench(args)
    except InvalidInputError as exc:
        return _report_invalid(str(exc), want_json, None, code=exc.code)
    except ManipPlannerError as exc:
        _emit({"status": exc.code, "message": str(exc)}, want_json)
        return EXIT_FAILURE


def _report_invalid(message: str, want_json: bool, parser, code: str = "invalid_input") -> int:
    if want_json:
        _emit({"status": "invalid_input", "error_code": code, "message": message}, True)
    else:
        if parser is not None:
            parser.print_usage(sys.stderr)
        print(f"manip-plan: invalid input: {message}", file=sys.stderr)
    return EXIT_INVALID


def exit_now(code: int) -> None:
    """End the process with ``code`` without the interpreter's teardown.

    Flushes ``sys.stdout`` and ``sys.stderr`` and runs the ``atexit`` handlers (what a
    normal exit does that matters to the caller), then ``os._exit(code)``: modules, objects
    and the native libraries' static data are left to the operating system.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to deliver
            pass
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def console_main() -> None:
    """Process entry of ``manip-plan``: :func:`main` on ``sys.argv``, then exit; a ``plan`` run
    exits through :func:`exit_now` (a one-shot command: nothing of the process is used after it)."""
    argv = sys.argv[1:]
    one_shot = bool(argv) and argv[0] == "plan"
    if one_shot and "numpy" not in sys.modules:
        # the plan's matrices are small: no BLAS worker threads (they only spin); a value set by the user wins
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    code = main(argv)
    if one_shot:
        exit_now(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()
