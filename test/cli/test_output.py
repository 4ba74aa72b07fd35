"""``manip-plan`` output: one JSON object, NaN/inf as null."""

import json
import math

from manip_planner.cli.output import emit, finite


def test_non_finite_numbers_become_null(capsys):
    obj = {"a": [1.0, math.nan, (2.5, -math.inf)], "b": {"c": math.inf, "d": "text"}, "e": None, "f": 3}
    emit(obj, True)
    out = capsys.readouterr().out
    assert out.endswith("\n") and out.count("\n") == 1
    assert json.loads(out) == {"a": [1.0, None, [2.5, None]], "b": {"c": None, "d": "text"}, "e": None, "f": 3}
    assert finite(obj) == json.loads(out)


def test_finite_payload_is_printed_unchanged(capsys):
    obj = {"x": [0.1, 1e-300, -2.0], "status": "ok"}
    emit(obj, True)
    assert capsys.readouterr().out == json.dumps(obj) + "\n"


def test_without_json_status_and_message_go_to_stderr(capsys):
    emit({"status": "failed", "message": "why"}, False)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == "failed: why\n"
