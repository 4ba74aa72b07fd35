"""lambda_max cached across processes in the user cache directory (manip_planner.io.lambda_cache)."""

import json
import os
import tempfile

import numpy as np
import pytest

from manip_planner.io import lambda_cache
from manip_planner.kinematics import manipulability as manip_mod
from manip_planner.kinematics.manipulability import ManipulabilityModel, lambda_max_key
from manip_planner.kinematics.robot_model import RobotModel


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty cache directory (through XDG_CACHE_HOME) and an empty process cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(lambda_cache.NO_CACHE_ENV, raising=False)
    manip_mod.clear_lambda_max_cache()
    yield tmp_path / "manip_planner"
    manip_mod.clear_lambda_max_cache()


def _no_estimate(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("lambda_max was estimated although a valid cache file exists")

    monkeypatch.setattr(manip_mod, "estimate_lambda_max", fail)


def test_cache_directory_follows_xdg(fresh, monkeypatch, tmp_path):
    assert lambda_cache.cache_directory() == fresh
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")  # not absolute: ignored, as the spec says
    assert lambda_cache.cache_directory() == lambda_cache.pathlib.Path.home() / ".cache" / "manip_planner"


def test_first_call_estimates_and_writes_then_a_new_process_reads(ur10, fresh, monkeypatch):
    expected = manip_mod.estimate_lambda_max(ur10)[0]
    lam = lambda_cache.load_or_estimate(ur10)
    assert lam == expected
    path = lambda_cache.cache_path(ur10)
    entry = json.loads(path.read_text())
    assert entry["key"] == lambda_max_key(ur10) and entry["lambda_max"] == expected
    manip_mod.clear_lambda_max_cache()  # as in a new process
    _no_estimate(monkeypatch)
    assert lambda_cache.load_or_estimate(ur10) == expected
    model = ManipulabilityModel(ur10)  # the process cache was filled from the file
    assert model.lambda_max == expected
    np.testing.assert_allclose(model.lambda_max_configuration, entry["q_max"])


def test_key_covers_limits_frames_kind_and_urdf(ur10):
    key = lambda_max_key(ur10)
    assert lambda_max_key(ur10, "translation") != key
    narrower = ur10.with_limits(ur10.limits.replace(upper=ur10.limits.upper * 0.5))
    assert lambda_max_key(narrower) != key
    other_tool = RobotModel.ur10(tool_frame="wrist_3_link")
    assert lambda_max_key(other_tool) != key
    assert lambda_max_key(RobotModel.ur10()) == key  # deterministic across instances


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"{not json",
        b"\xff\xfe\x00garbage",
        json.dumps({"format": 1, "key": "wrong", "lambda_max": 0.3, "q_max": [0.0] * 6}).encode(),
        json.dumps({"format": 1, "lambda_max": -1.0, "q_max": [0.0] * 6}).encode(),
        json.dumps({"format": 1, "lambda_max": "nan", "q_max": [0.0] * 6}).encode(),
        json.dumps([1, 2, 3]).encode(),
    ],
)
def test_corrupted_or_mismatching_file_is_recomputed_and_rewritten(ur10, fresh, content):
    expected = manip_mod.estimate_lambda_max(ur10)[0]
    path = lambda_cache.cache_path(ur10)
    path.parent.mkdir(parents=True)
    if b"wrong" not in content and b"format" in content:  # right key, bad values
        entry = json.loads(content)
        entry["key"] = lambda_max_key(ur10)
        content = json.dumps(entry).encode()
    path.write_bytes(content)
    assert lambda_cache.load_or_estimate(ur10) == expected
    assert json.loads(path.read_text())["lambda_max"] == expected


def test_wrong_length_configuration_is_recomputed(ur10, fresh):
    expected = manip_mod.estimate_lambda_max(ur10)[0]
    path = lambda_cache.cache_path(ur10)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"format": 1, "key": lambda_max_key(ur10), "lambda_max": 0.1, "q_max": [0.0] * 5}))
    assert lambda_cache.load_or_estimate(ur10) == expected


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes read-only directories")
def test_unwritable_directory_falls_back_to_computing(ur10, fresh):
    fresh.mkdir(parents=True)
    fresh.chmod(0o500)
    try:
        assert lambda_cache.load_or_estimate(ur10) == manip_mod.estimate_lambda_max(ur10)[0]
        assert not any(fresh.iterdir())
    finally:
        fresh.chmod(0o700)


def test_cache_path_that_is_not_a_directory_falls_back_to_computing(ur10, fresh):
    fresh.parent.mkdir(parents=True, exist_ok=True)
    fresh.write_text("a file where the cache directory should be")
    assert lambda_cache.load_or_estimate(ur10) == manip_mod.estimate_lambda_max(ur10)[0]
    assert fresh.read_text().startswith("a file")


def test_disabled_by_environment(ur10, fresh, monkeypatch):
    monkeypatch.setenv(lambda_cache.NO_CACHE_ENV, "1")
    assert lambda_cache.load_or_estimate(ur10) == manip_mod.estimate_lambda_max(ur10)[0]
    assert not fresh.exists()


def test_remember_rejects_bad_values(ur10):
    from manip_planner.exceptions import InvalidInputError

    with pytest.raises(InvalidInputError):
        manip_mod.remember_lambda_max(ur10, "full", -1.0, np.zeros(6))
    with pytest.raises(InvalidInputError):
        manip_mod.remember_lambda_max(ur10, "full", 0.3, np.zeros(5))


def test_write_errors_fall_back_to_computing(ur10, fresh, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    assert lambda_cache.load_or_estimate(ur10) == manip_mod.estimate_lambda_max(ur10)[0]
    assert not lambda_cache.cache_path(ur10).exists()


def test_unreadable_file_is_recomputed(ur10, fresh, monkeypatch):
    path = lambda_cache.cache_path(ur10)
    path.mkdir(parents=True)  # a directory where the file should be: open() fails with an OSError
    assert lambda_cache.load_or_estimate(ur10) == manip_mod.estimate_lambda_max(ur10)[0]
