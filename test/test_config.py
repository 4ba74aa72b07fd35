import math

import pytest

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError


def test_defaults_are_the_papers():
    c = PlannerConfig()
    assert c.qc == 1e3
    assert c.sigma_singularity == 0.01
    assert math.isclose(c.sigma_obstacle**2, 1e-3)
    assert c.dt == pytest.approx(0.2)
    assert c.singularity_stages() == (1.0, 0.1, 0.01)


def test_stages_end_with_the_final_sigma():
    assert PlannerConfig(sigma_singularity=0.1).singularity_stages() == (1.0, 0.1)
    assert PlannerConfig(sigma_singularity=2.0).singularity_stages() == (2.0,)


@pytest.mark.parametrize(
    "field,value",
    [
        ("n_support", 0),
        ("n_support", 2.5),
        ("n_interp", -1),
        ("duration", 0.0),
        ("duration", float("nan")),
        ("qc", -1.0),
        ("solver", "adam"),
        ("manipulability", "rotation"),
        ("velocity_limit_margin", 1.0),
        ("epsilon", -0.1),
        ("max_iterations", 0),
        ("sigma_singularity", "x"),
        ("n_support", True),
    ],
)
def test_invalid_values_name_the_field(field, value):
    with pytest.raises(InvalidInputError) as err:
        PlannerConfig(**{field: value})
    assert err.value.field == field
    assert field in str(err.value)


def test_unknown_key_rejected():
    with pytest.raises(InvalidInputError, match="unknown planner setting"):
        PlannerConfig.from_dict({"n_supports": 3})


def test_from_dict_and_frozen():
    c = PlannerConfig.from_dict({"n_support": 20, "solver": "dogleg"})
    assert c.n_support == 20 and c.solver == "dogleg"
    with pytest.raises(AttributeError):
        c.n_support = 3


@pytest.mark.parametrize(
    "field, value",
    [
        ("initializations", 0),
        ("initializations", 1.5),
        ("initialization_seeds", -1),
        ("initialization_gain", 0.9),
        ("initialization_gain", math.nan),
        ("initialization_search_below", 0.0),
        ("initialization_search_below", 1.2),
        ("initialization_search_end_below", 0.0),
        ("initialization_search_end_below", 1.5),
        ("initialization_search_end_below", math.inf),
    ],
)
def test_invalid_initialization_settings_name_the_field(field, value):
    with pytest.raises(InvalidInputError) as info:
        PlannerConfig().with_changes(**{field: value})
    assert info.value.field == field


def test_initialization_defaults():
    cfg = PlannerConfig()
    assert (cfg.initializations, cfg.initialization_seeds) == (2, 16)
    assert cfg.initialization_gain == 1.25 and cfg.initialization_search_below == 0.7
    assert cfg.initialization_search_end_below == 0.8
    assert PlannerConfig().with_changes(initializations=1).initializations == 1
