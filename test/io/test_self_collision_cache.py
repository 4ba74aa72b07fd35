"""The self-collision pair selection cached across processes (manip_planner.io.self_collision_cache)."""

import json
import pathlib
from dataclasses import replace

import numpy as np
import pytest

from manip_planner.collision import self_collision as sc_mod
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.self_collision import self_collision_pairs, self_collision_shapes
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError
from manip_planner.io import self_collision_cache as cache
from manip_planner.io.cache_files import NO_CACHE_ENV
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest

SRDF = (pathlib.Path(__file__).resolve().parents[2] / "config" / "ur10.srdf").read_text()


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty cache directory (through XDG_CACHE_HOME) and an empty process cache of contacts."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(NO_CACHE_ENV, raising=False)
    monkeypatch.setattr(sc_mod, "_CONTACT_CACHE", {})
    return tmp_path / "manip_planner"


def _no_selection(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("the pairs were selected although a valid cache file exists")

    monkeypatch.setattr(cache, "self_collision_pairs", fail)


@pytest.mark.parametrize("srdf", [None, SRDF])
def test_first_call_selects_and_writes_then_a_new_process_reads(ur10, fresh, monkeypatch, srdf):
    capsules = derive_link_capsules(ur10)
    expected = self_collision_pairs(ur10, self_collision_shapes(ur10, capsules), srdf)
    assert len(expected) > 0
    assert cache.load_or_select_pairs(ur10, capsules, srdf) == expected
    files = list(fresh.glob("self_collision_pairs-*.json"))
    assert len(files) == 1
    entry = json.loads(files[0].read_text())
    assert entry["links"] == [c.link for c in self_collision_shapes(ur10, capsules)]
    _no_selection(monkeypatch)
    assert cache.load_or_select_pairs(ur10, capsules, srdf) == expected


def test_planner_with_cached_pairs_plans_as_without(ur10, fresh):
    cfg = PlannerConfig(n_support=10, n_interp=2)
    capsules = derive_link_capsules(ur10)
    pairs = cache.load_or_select_pairs(ur10, capsules)
    with_pairs = Planner(ur10, cfg, capsules=capsules, self_collision_pairs=pairs)
    without = Planner(ur10, cfg, capsules=capsules)
    assert with_pairs.self_checker.pairs == without.self_checker.pairs == pairs
    req = PlanRequest(start_q=[0, -1.2, 0.001, -1.2, 0.001, 0], goal_position=[0.6, -0.6, 0.5])
    a, b = with_pairs.plan(req), without.plan(req)
    assert a.status == b.status and a.iterations == b.iterations
    np.testing.assert_array_equal(a.trajectory.states, b.trajectory.states)


def test_key_covers_shapes_srdf_and_limits(ur10):
    shapes = self_collision_shapes(ur10)
    key = cache.pairs_key(ur10, shapes)
    assert cache.pairs_key(ur10, shapes, SRDF) != key
    fatter = self_collision_shapes(ur10, [replace(c, radius=c.radius * 1.5) for c in derive_link_capsules(ur10)])
    assert cache.pairs_key(ur10, fatter) != key
    narrower = ur10.with_limits(ur10.limits.replace(upper=ur10.limits.upper * 0.5))
    assert cache.pairs_key(narrower, self_collision_shapes(narrower)) != key
    assert cache.pairs_key(ur10, self_collision_shapes(ur10)) == key  # deterministic


@pytest.mark.parametrize(
    "content",
    [
        "not json",
        "[1, 2]",
        '{"format": 1, "key": "other", "links": [], "pairs": []}',
        None,  # right key, pair index out of range
        "links",  # right key, other links
    ],
)
def test_corrupted_or_mismatching_file_selects_again(ur10, fresh, content):
    capsules = derive_link_capsules(ur10)
    shapes = self_collision_shapes(ur10, capsules)
    expected = self_collision_pairs(ur10, shapes)
    key = cache.pairs_key(ur10, shapes)
    path = cache.pairs_cache_path(key)
    path.parent.mkdir(parents=True)
    links = [c.link for c in shapes]
    if content is None:
        content = json.dumps({"format": 1, "key": key, "links": links, "pairs": [[0, len(shapes)]]})
    elif content == "links":
        content = json.dumps({"format": 1, "key": key, "links": links[::-1], "pairs": [[0, 1]]})
    path.write_text(content)
    assert cache.load_or_select_pairs(ur10, capsules) == expected
    assert json.loads(path.read_text())["pairs"] == [list(p) for p in expected]  # rewritten


def test_no_cache_env_and_unwritable_directory(ur10, fresh, monkeypatch, tmp_path):
    expected = self_collision_pairs(ur10, self_collision_shapes(ur10))
    monkeypatch.setenv(NO_CACHE_ENV, "1")
    assert cache.load_or_select_pairs(ur10) == expected
    assert not fresh.exists()
    monkeypatch.delenv(NO_CACHE_ENV)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cache.load_or_select_pairs(ur10, directory=blocker / "sub") == expected  # not writable: skipped


def test_invalid_srdf_raises_and_writes_nothing(ur10, fresh):
    with pytest.raises(InvalidInputError):
        cache.load_or_select_pairs(ur10, srdf_xml="<robot><disable_collisions link1='a'/></robot>")
    assert not list(fresh.glob("self_collision_pairs-*.json"))
