"""PlanRequest fields of the executable-plan contract, and refusal of infeasible durations."""

import pytest

from manip_planner.exceptions import InfeasibleDurationError, InvalidInputError
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanStatus
from manip_planner.scenarios import UNCONSTRAINED

REQ = dict(start_q=UNCONSTRAINED.start, goal_position=UNCONSTRAINED.goal)


def test_new_fields_default_and_validate():
    r = PlanRequest(**REQ)
    assert r.allowed_planning_time is None and r.velocity_scaling is None and r.acceleration_scaling is None
    assert not r.auto_duration and PlanRequest(duration=0.0, **REQ).auto_duration
    for field, bad in (
        ("allowed_planning_time", 0.0),
        ("allowed_planning_time", float("nan")),
        ("velocity_scaling", 1.5),
        ("acceleration_scaling", 0.0),
        ("duration", -1.0),
    ):
        with pytest.raises(InvalidInputError) as info:
            PlanRequest(**{field: bad}, **REQ)
        assert info.value.field == field
    assert PlanStatus.TIMEOUT.value == "timeout" and not PlanStatus.TIMEOUT.success


@pytest.mark.parametrize("duration", [0.001, 0.0015, 0.05])
def test_too_short_durations_are_refused(ur10, duration):
    # issue 6: 1 ms plans used to come back ok with 1554 rad/s implied
    with pytest.raises(InfeasibleDurationError) as info:
        Planner(ur10).plan(PlanRequest(duration=duration, **REQ))
    err = info.value
    assert err.code == "duration_infeasible" and err.minimum_s > duration
    assert f"{err.minimum_s:.4g}" in str(err) and err.joint in str(err)
