"""Plan monitor: one report per optimizer iteration, cooperative stop, isolation per thread."""

import threading

import numpy as np
import pytest

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import PlanningCanceledError
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.solvers.progress import PlanMonitor, monitoring, summary_monitor

REQUEST = PlanRequest(start_q=[0, -1.2, 0.001, -1.2, 0.001, 0], goal_position=[1.035, 0.595, 0.212])


@pytest.fixture(scope="module")
def planner(ur10):
    return Planner(ur10)


def test_one_report_per_iteration(planner):
    infos = []
    with monitoring(PlanMonitor(on_iteration=infos.append)) as monitor:
        result = planner.plan(REQUEST)
    assert result.success
    assert len(infos) == result.iterations == monitor.iterations
    assert [i.iteration for i in infos] == list(range(1, result.iterations + 1))
    n = planner.config.n_support
    for info in infos:
        assert info.states.shape == (n + 1, 2 * planner.robot.n_dof)
        assert np.isfinite(info.cost) and info.cost >= 0
        assert not info.states.flags.writeable
    # Levenberg-Marquardt accepts only steps that lower the error of the stage's graph
    stages = [i.stage for i in infos]
    assert stages[-1] == f"sigma_S={planner.config.sigma_singularity:g}"
    for a, b in zip(infos, infos[1:]):
        if a.stage == b.stage:
            assert b.cost <= a.cost * (1 + 1e-12)
    np.testing.assert_allclose(infos[-1].states[-1, :6], result.trajectory.positions[-1], atol=1e-9)
    assert all(b.elapsed_s >= a.elapsed_s for a, b in zip(infos, infos[1:]))


def test_stop_after_the_third_iteration(planner):
    infos = []
    with monitoring(PlanMonitor(should_stop=lambda: len(infos) >= 3, on_iteration=infos.append)):
        with pytest.raises(PlanningCanceledError, match="optimizer, after 3 optimizer iterations") as err:
            planner.plan(REQUEST)
    assert err.value.code == "canceled"
    assert len(infos) == 3


def test_stop_before_planning(planner):
    with monitoring(PlanMonitor(should_stop=lambda: True)):
        with pytest.raises(PlanningCanceledError, match="validation"):
            planner.plan(REQUEST)


def test_failing_callback_does_not_stop_the_plan(planner):
    def boom(info):
        raise RuntimeError("publisher gone")

    with monitoring(PlanMonitor(on_iteration=boom)) as monitor:
        result = planner.plan(REQUEST)
    assert result.success
    assert isinstance(monitor.callback_error, RuntimeError)


def test_gtsam_solvers_report_once_per_stage(ur10):
    planner = Planner(ur10, PlannerConfig(solver="gtsam_lm"))
    infos = []
    with monitoring(PlanMonitor(on_iteration=infos.append)) as monitor:
        result = planner.plan(REQUEST)
    assert result.success
    assert len(infos) == len(planner.config.singularity_stages())
    assert monitor.iterations == result.iterations


def test_monitor_is_per_thread(planner):
    """A stop requested for one thread's plan does not touch a plan in another thread."""
    other = {}

    def plan_elsewhere():
        other["result"] = planner.plan(REQUEST)

    with monitoring(PlanMonitor(should_stop=lambda: True)):
        thread = threading.Thread(target=plan_elsewhere)
        thread.start()
        thread.join()
    assert other["result"].success
    assert planner.plan(REQUEST).success  # no monitor left installed


def test_summary_monitor_reports_the_manipulability_of_the_supports(planner):
    summaries = []
    with monitoring(summary_monitor(planner, summaries.append)):
        result = planner.plan(REQUEST)
    assert [s.iteration for s in summaries] == list(range(1, result.iterations + 1))
    lam = planner.manipulability.values(planner.robot.create_data(), result.trajectory.positions)
    assert summaries[-1].mean_manipulability == pytest.approx(float(np.mean(lam)), rel=1e-9)
    assert summaries[-1].min_manipulability == pytest.approx(float(np.min(lam)), rel=1e-9)
    # the optimizer raises the manipulability from the nearly singular straight line
    assert summaries[-1].mean_manipulability > summaries[0].mean_manipulability
