"""``manip-plan`` argument handling: negative joint angles after an option."""

import json
import subprocess
import sys

import pytest

from manip_planner.cli.main import COMMANDS, _attach_negative_values, build_parser, main


def test_negative_values_are_attached_to_their_option():
    argv = ["plan", "--start", "-1.2,0.3,-0.001", "--goal", "-.5,0.2,0.6", "--json", "--duration", "2"]
    fixed = _attach_negative_values(argv)
    assert fixed == ["plan", "--start=-1.2,0.3,-0.001", "--goal=-.5,0.2,0.6", "--json", "--duration", "2"]
    args = build_parser().parse_args(fixed)
    assert args.start == "-1.2,0.3,-0.001" and args.goal == "-.5,0.2,0.6"


def test_options_are_not_swallowed():
    assert _attach_negative_values(["plan", "--json", "--no-singularity"]) == ["plan", "--json", "--no-singularity"]


@pytest.mark.parametrize("value", ["-1.2,0.3,-0.001,-1.2,0.001,0", "-1.2", "-.5,1,2", "-1e-3,0,2.5E+1"])
def test_negative_number_lists_reach_the_parser_as_values(value):
    args = build_parser().parse_args(_attach_negative_values(["plan", "--start", value, "--goal", value]))
    assert args.start == value and args.goal == value


def test_unknown_options_are_still_refused(capsys):
    assert main(["plan", "--start", "0,0,0,0,0,0", "--goal", "1,0,0", "--bogus", "--json"]) == 2
    assert json.loads(capsys.readouterr().out)["status"] == "invalid_input"


def test_a_missing_value_is_still_refused(capsys):
    # "--goal" directly after "--start": the option, not a value, so --start has none.
    assert main(["plan", "--start", "--goal", "1,0,0", "--json"]) == 2
    assert "expected one argument" in json.loads(capsys.readouterr().out)["message"]


def test_plan_with_a_negative_start_without_equals_sign(capsys):
    code = main(["plan", "--start", "-0.0,-1.2,0.001,-1.2,0.001,0", "--goal", "1.035,0.595,0.212", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out["message"]
    assert out["status"] == "ok"
    assert out["positions"][0][1] == pytest.approx(-1.2, abs=1e-6)


def test_parser_of_one_command_parses_as_the_full_parser():
    argv = ["plan", "--start", "-1.2,0,0,0,0,0", "--goal", "1,0,0", "--support", "12", "--json"]
    argv = _attach_negative_values(argv)
    assert vars(build_parser("plan").parse_args(argv)) == vars(build_parser().parse_args(argv))
    full = build_parser()
    sub = next(a for a in full._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)


def test_exit_now_flushes_and_runs_exit_handlers():
    code = (
        "import atexit, sys\n"
        "from manip_planner.cli.main import exit_now\n"
        "atexit.register(lambda: sys.stderr.write('handler ran'))\n"
        "sys.stdout.write('buffered output')\n"
        "exit_now(3)\n"
        "sys.stdout.write('never')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3
    assert proc.stdout == "buffered output"
    assert proc.stderr == "handler ran"
