"""The planning decisions shared by the node and replay (manip_planner.execution), without ROS."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import FutureStampError, StaleJointStateError
from manip_planner.execution import (
    ExecutionTimeline,
    LocalBackend,
    ReplanPolicy,
    check_state_age,
    is_live_handle,
    obstacle_ops,
    state_age,
)
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.results import PlanStatus
from manip_planner.scenarios import UNCONSTRAINED

S = 1_000_000_000  # ns per s
POLICY = ReplanPolicy(replan_during_execution=True, replan_max_state_age=0.03, sample_dt=0.05)


# ---------------------------------------------------------------------- fakes
def _result(duration=2.0, n_support=11, success=True):
    times = np.linspace(0.0, duration, n_support)
    trajectory = SimpleNamespace(times=times, duration=duration, n_support=n_support)
    status = PlanStatus.CONVERGED if success else PlanStatus.DIVERGED
    return SimpleNamespace(
        trajectory=trajectory, success=success, status=status, message="", sampled=f"batch{duration}"
    )


class FakeBackend:
    """Records the calls; batch plans keep a handle unless ``keep_fails``; replans answer ``replan_payload``."""

    def __init__(self, keep_fails=False, replan_payload="ok", replan_raises=None):
        self.calls = []
        self.keep_fails = keep_fails
        self.replan_payload = replan_payload
        self.replan_raises = replan_raises
        self.handles = 0

    def plan(self, request, keep, deadline):
        self.calls.append(("plan", request, keep))
        self.handles += 1
        handle = ("unavailable", "no iSAM2") if self.keep_fails else (1, self.handles)
        return _result(), handle, 0.001

    def replan(self, handle, t, q, qd, goal, rotation, ops, sample_dt, deadline):
        self.calls.append(("replan", handle, t, tuple(ops)))
        if self.replan_raises is not None:
            raise self.replan_raises
        if self.replan_payload == "ok":
            k = int(np.ceil(t / 0.2 - 1e-9))
            return (_result(), f"isam2@{k}", k, 0.2 * k, 2.0), 0.001
        return self.replan_payload, 0.001


def _committed(timeline, backend, t0_ns=0, key=("p",), obstacles=()):
    plan = timeline.plan_goal(
        backend, np.zeros(6), np.zeros(6), (np.ones(3), None), 0.0, t0_ns, key, obstacles, POLICY, 1e9
    )
    assert plan.method == "batch"
    return timeline.commit(plan, t0_ns, key, obstacles, (np.ones(3), None))


def _plan(timeline, backend, now_ns, age=0.0, key=("p",), obstacles=(), **kw):
    goal = (np.array([0.5, 0.2, 0.4]), None)
    return timeline.plan_goal(backend, np.zeros(6), np.zeros(6), goal, age, now_ns, key, obstacles, POLICY, 1e9, **kw)


# ---------------------------------------------------------------------- freshness
def test_state_age_uses_the_stamp_else_the_receive_time():
    assert state_age(2 * S, 1 * S, 3 * S) == pytest.approx(1.0)
    assert state_age(0, int(2.5 * S), 3 * S) == pytest.approx(0.5)


def test_check_state_age_refuses_stale_and_future_states_with_their_codes():
    assert check_state_age(0.5, 1.0, 0.1, "/js", "joint_state") == 0.5
    assert check_state_age(100.0, 0.0, 0.1, "/js", "joint_state") == 100.0  # 0 = never stale
    with pytest.raises(StaleJointStateError) as stale:
        check_state_age(1.5, 1.0, 0.1, "/arm/joint_states", "joint_state")
    assert stale.value.code == "stale_joint_state" and "/arm/joint_states" in str(stale.value)
    with pytest.raises(FutureStampError) as future:
        check_state_age(-0.2, 1.0, 0.1, "/js", "start")
    assert future.value.code == "invalid_joint_state" and future.value.field == "start.header.stamp"
    assert check_state_age(-0.05, 1.0, 0.1, "/js", "start") == -0.05  # within the tolerance


def test_obstacle_ops_remove_then_add_the_differences():
    a, b, b2, c = (SimpleNamespace(name=n, size=s) for n, s in (("a", 1), ("b", 1), ("b", 2), ("c", 1)))
    assert obstacle_ops([a, b], [b2, c]) == (("remove", "a"), ("remove", "b"), ("add", b2), ("add", c))
    assert obstacle_ops([a], [a]) == ()


def test_live_handles():
    assert is_live_handle((1, 2)) and is_live_handle(object())
    assert not is_live_handle(None) and not is_live_handle(("unavailable", "why"))


# ---------------------------------------------------------------------- replan or batch
def test_nothing_executing_plans_in_batch_and_keeps_the_replanner():
    timeline, backend = ExecutionTimeline(), FakeBackend()
    plan = _plan(timeline, backend, 0)
    assert plan.method == "batch" and plan.t_k == 0.0 and backend.calls[0][0] == "plan" and backend.calls[0][2]
    assert timeline.current is None  # nothing executes until committed


def test_a_goal_during_execution_is_replanned_at_the_execution_time():
    timeline, backend = ExecutionTimeline(), FakeBackend()
    first = _committed(timeline, backend, t0_ns=10 * S)
    plan = _plan(timeline, backend, 10 * S + int(0.5 * S))
    assert plan.method == "isam2" and backend.calls[-1][0] == "replan"
    assert backend.calls[-1][2] == pytest.approx(0.5)  # t_exec
    assert plan.info["t_exec_s"] == pytest.approx(0.5) and plan.info["fixed_index"] == 3
    assert plan.t_k == pytest.approx(0.6) and plan.handle == first.handle
    execution = timeline.commit(plan, 10 * S + int(0.52 * S), ("p",), (), plan.based_on.goal)
    # the sent trajectory starts at t_k: the timeline keeps the replanner's t = 0
    assert execution.t0_ns == 10 * S + int(0.52 * S) - int(0.6 * S)
    assert execution.generation == first.generation + 1


@pytest.mark.parametrize(
    "case, why",
    [
        ("finished", None),
        ("stale", "stale_state"),
        ("other_planner", None),
        ("replanning_off", None),
        ("no_isam2", None),
    ],
)
def test_batch_instead_of_isam2(case, why):
    timeline = ExecutionTimeline()
    backend = FakeBackend(keep_fails=case == "no_isam2")
    _committed(timeline, backend, t0_ns=0)
    now, age, key, policy = int(0.5 * S), 0.0, ("p",), POLICY
    if case == "finished":
        now = 3 * S
    elif case == "stale":
        age = 0.2
    elif case == "other_planner":
        key = ("q",)
    elif case == "replanning_off":
        policy = ReplanPolicy(False, 0.03, 0.05)
    goal = (np.ones(3), None)
    plan = timeline.plan_goal(backend, np.zeros(6), np.zeros(6), goal, age, now, key, (), policy, 1e9)
    assert plan.method == "batch" and [c[0] for c in backend.calls] == ["plan", "plan"]
    assert plan.info.get("isam2_status") == (why or ("unavailable" if case == "no_isam2" else None))


@pytest.mark.parametrize("failure", ["diverged", "raises", "limit", "past_the_end"])
def test_a_failed_isam2_update_falls_back_to_batch_and_drops_the_live_graph(failure):
    timeline = ExecutionTimeline()
    payload = "ok"
    if failure == "diverged":
        payload = (_result(success=False), None, 3, 0.6, 2.0)
    elif failure == "past_the_end":
        payload = None
    backend = FakeBackend(replan_payload=payload, replan_raises=RuntimeError("boom") if failure == "raises" else None)
    execution = _committed(timeline, backend)
    check = (lambda sampled: "joint 'a' too fast") if failure == "limit" else None
    plan = _plan(timeline, backend, int(0.5 * S), limit_violation=check)
    assert plan.method == "batch" and [c[0] for c in backend.calls] == ["plan", "replan", "plan"]
    assert "fixed_index" not in plan.info
    assert execution.handle is None  # later goals during this execution are planned in batch
    if failure != "past_the_end":
        assert plan.info["isam2_status"] in ("diverged", "error", "invalid_trajectory")
    assert timeline.commit(plan, int(0.6 * S), ("p",), (), None) is not None  # based on the same execution


def test_a_timeout_during_the_isam2_update_is_not_followed_by_a_batch_plan():
    class Timeout(Exception):
        pass

    timeline, backend = ExecutionTimeline(), FakeBackend(replan_raises=Timeout())
    _committed(timeline, backend)
    with pytest.raises(Timeout):
        _plan(timeline, backend, int(0.5 * S), timeout_errors=(Timeout,))
    assert [c[0] for c in backend.calls] == ["plan", "replan"]


def test_runtime_obstacle_changes_go_to_the_live_graph():
    a, b = SimpleNamespace(name="a"), SimpleNamespace(name="b")
    timeline, backend = ExecutionTimeline(), FakeBackend()
    _committed(timeline, backend, obstacles=(a,))
    plan = _plan(timeline, backend, int(0.5 * S), obstacles=(b,))
    assert backend.calls[-1][3] == (("remove", "a"), ("add", b))
    assert plan.info["isam2_obstacle_changes"] == 2


def test_obstacle_replan_goal_only_while_executing():
    timeline = ExecutionTimeline()
    assert timeline.obstacle_replan_goal(0) is None
    _committed(timeline, FakeBackend())
    assert timeline.obstacle_replan_goal(int(1.0 * S)) is not None
    assert timeline.obstacle_replan_goal(int(2.5 * S)) is None  # finished


def test_a_plan_made_against_a_replaced_execution_is_not_sent():
    timeline, backend = ExecutionTimeline(), FakeBackend()
    _committed(timeline, backend)
    plan = _plan(timeline, backend, int(0.5 * S))
    # meanwhile a service plan took over the arm
    timeline.commit(_result(), int(0.55 * S), ("p",), (), None, backend=backend, handle=(1, 9))
    sent = []
    assert timeline.commit(plan, int(0.6 * S), ("p",), (), None, send=lambda: sent.append(1)) is None
    assert sent == []


def test_commit_sends_under_the_lock_and_reads_the_clock_after_sending():
    timeline, order = ExecutionTimeline(), []
    execution = timeline.commit(
        _result(),
        lambda: order.append("clock") or 5 * S,
        ("p",),
        (),
        None,
        send=lambda: order.append("send"),
        backend=None,
        handle=None,
    )
    assert order == ["send", "clock"] and execution.t0_ns == 5 * S and execution.duration == 2.0


def test_concurrent_commits_count_every_generation():
    timeline = ExecutionTimeline()

    def run():
        for _ in range(200):
            timeline.commit(_result(), 0, ("p",), (), None)

    threads = [threading.Thread(target=run) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert timeline.current.generation == 800


# ---------------------------------------------------------------------- the real planner
@pytest.fixture(scope="module")
def local():
    robot = RobotModel.ur10()
    config = PlannerConfig(n_support=11, max_iterations=60)
    return LocalBackend(Planner(robot, config), sample_dt=0.05)


def test_local_backend_replans_the_executing_plan_on_isam2(local):
    scenario = UNCONSTRAINED
    q0 = np.asarray(scenario.start_q, dtype=float)
    goal = np.asarray(scenario.goal_position, dtype=float)
    timeline = ExecutionTimeline()
    policy = ReplanPolicy(True, 0.03, 0.05)
    first = timeline.plan_goal(local, q0, None, (goal, None), 0.0, 0, ("p",), (), policy, 1e9)
    assert first.method == "batch" and first.result.success and is_live_handle(first.handle)
    execution = timeline.commit(first, 0, ("p",), (), (goal, None))
    t_exec = 0.3 * execution.duration
    q, qd = first.result.trajectory.states_at(np.array([t_exec]))
    moved = goal + np.array([0.0, 0.05, 0.0])
    second = timeline.plan_goal(local, q[0], qd[0], (moved, None), 0.0, int(t_exec * S), ("p",), (), policy, 1e9)
    assert second.method == "isam2", second.info
    assert second.result.method == "isam2" and second.result.success
    assert second.t_k >= t_exec - 1e-9 and second.sampled.times[0] == pytest.approx(second.t_k)
    assert second.result.goal_error_m < 1e-3


def test_the_caller_keeps_the_isam2_findings_when_the_batch_plan_raises():
    class Failing(FakeBackend):
        def plan(self, request, keep, deadline):
            if self.calls:
                raise RuntimeError("batch failed")
            return super().plan(request, keep, deadline)

    timeline, backend = ExecutionTimeline(), Failing(replan_raises=ValueError("isam2 failed"))
    _committed(timeline, backend)
    info = {}
    with pytest.raises(RuntimeError):
        _plan(timeline, backend, int(0.5 * S), info=info)
    assert info["isam2_status"] == "error" and "isam2 failed" in info["isam2_message"]
