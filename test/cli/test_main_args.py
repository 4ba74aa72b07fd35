"""``manip-plan`` arguments: values starting with a minus sign are values, not options."""

import json

import pytest

from manip_planner.cli.main import build_parser, main


@pytest.mark.parametrize(
    "value",
    ["-1.2,0.3,-0.001,-1.2,0.001,0", "-1.2", "-.5,1,2", "-1e-3,0,2.5E+1", "-1.2, 0.3, -0.5"],
)
def test_negative_number_lists_are_option_values(value):
    args = build_parser().parse_args(["plan", "--start", value, "--goal", value])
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
