"""Issue 6 through the real node processes: faults injected into the planning worker, hostile
inputs on every entry, duplicates, freshness, and a bounded random fuzz of service and topics.

Each case checks: the node answers within bounds with a clear code, stays alive, and a valid
plan succeeds right after. The planner's worker misbehaves on chosen goals through the test
hook ``MANIP_PLANNER_WORKER_FAULT`` (see :mod:`manip_planner.ros.plan_worker`).
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import numpy as np
import pytest

from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.msg_adapters.plan_service import ERROR_CODES
from manip_planner.msg_adapters.trajectory import duration_to_seconds
from manip_planner.ros.plan_worker import FAULT_ENV
from manip_planner.trajectory.limit_check import check_limits

from .test_planner_node import GOAL, JOINTS, START, VELOCITY_ONLY_LIMITS

HANG_GOAL = (0.81, 0.41, 0.31)  # the worker sleeps in native code holding the GIL
BUSY_GOAL = (0.82, 0.42, 0.32)  # the worker spins in Python forever
CRASH_GOAL = (0.83, 0.43, 0.33)  # the worker segfaults
FAULTS = f"hold_gil@{','.join(map(str, HANG_GOAL))};busy@{','.join(map(str, BUSY_GOAL))};" + (
    f"crash@{','.join(map(str, CRASH_GOAL))}"
)
GRACE = 0.2  # planner_node.PLANNING_GRACE_S
#: Slack on top of a deadline for the answer to travel back on a loaded 2-core machine, s.
SLACK = 1.5
LIMITS = load_joint_limits(VELOCITY_ONLY_LIMITS, RobotModel.ur10()).limits


@pytest.fixture(scope="module")
def node(colcon_install, ros_harness, tmp_path_factory):
    logs = tmp_path_factory.mktemp("fault_logs")
    with ros_harness.planner_system(
        {"log_directory": str(logs), "joint_limits": VELOCITY_ONLY_LIMITS, "allowed_planning_time": 5.0},
        arm_params={"initial_positions": START, "joint_limits": VELOCITY_ONLY_LIMITS},
        env={FAULT_ENV: FAULTS},
        ready=lambda p: p.param_client.service_is_ready(),
    ) as node:
        yield node


def _ok_after(node):
    """The node is alive and a valid plan succeeds."""
    assert node.planner.running(), node.planner.output
    response = node.probe.call(goal=GOAL, start=START)
    assert response.success, response.message
    _check_ok_plan(response, LIMITS)


def _check_ok_plan(response, limits):
    """An ok plan must be executable: the core limit check on its points and the curve between them."""
    traj = response.trajectory
    times = np.array([duration_to_seconds(p.time_from_start) for p in traj.points])
    q = np.array([p.positions for p in traj.points])
    qd = np.array([p.velocities for p in traj.points])
    violation = check_limits(limits, list(traj.joint_names), times, q, qd)
    assert violation is None, violation.message
    assert response.goal_error <= 1e-3 + 1e-9


def _call_async(probe, **kwargs):
    req = probe.request(**kwargs)
    return time.monotonic(), probe.client.call_async(req)


def _set_params_timed(probe, **values):
    t0 = time.monotonic()
    results = probe.set_params(**values)
    return results, time.monotonic() - t0


# ---------------------------------------------------------------------- liveness
@pytest.mark.parametrize("goal", [HANG_GOAL, BUSY_GOAL], ids=["native_hang_holding_the_gil", "python_busy_loop"])
def test_a_hung_worker_times_out_while_parameters_and_topics_are_served(node, goal):
    probe = node.probe
    allowed = 3.0
    t0, future = _call_async(probe, goal=goal, start=START, allowed_planning_time=allowed)
    probe.spin_for(0.3)
    assert not future.done()
    results, took = _set_params_timed(probe, sample_rate=100.0)  # the executor is free meanwhile:
    assert results[0].successful and took < 2.0  # answered well before the hung plan's deadline
    assert not future.done()
    assert probe.spin_until(future.done, allowed + GRACE + SLACK + 5.0)
    elapsed = time.monotonic() - t0
    response = future.result()
    assert (response.success, response.error_code) == (False, "timeout"), response.message
    assert "restarted" in response.message
    assert elapsed < allowed + GRACE + SLACK, elapsed
    node.planner.wait_for_line(r"\[worker\] service planning worker replaced", timeout=5.0)
    _ok_after(node)


def test_a_crashing_worker_is_replaced(node):
    response = node.probe.call(goal=CRASH_GOAL, start=START, allowed_planning_time=3.0)
    assert (response.success, response.error_code) == (False, "planner_crashed"), response.message
    assert "SIGSEGV" in response.message
    assert response.elapsed < 3.0 + GRACE + SLACK
    _ok_after(node)


def test_a_hung_topic_goal_does_not_block_the_service(node):
    probe = node.probe
    start = len(node.planner.lines())
    assert probe.set_params(allowed_planning_time=1.5)[0].successful
    try:
        probe.publish_goal(HANG_GOAL)
        probe.spin_for(0.3)
        during = probe.call(goal=GOAL, start=START)  # the service's worker is not the hung one
        assert during.success, during.message
        assert during.elapsed < 1.5
        line = node.planner.wait_for_line(r"\[timeout\] topic", timeout=1.5 + GRACE + SLACK + 5.0, start=start)
        assert "restarted" in line
    finally:
        assert probe.set_params(allowed_planning_time=5.0)[0].successful
    assert probe.spin_until(
        lambda: any(d.get("error_code") == "timeout" and d.get("source") == "topic" for d in probe.diagnostics), 5.0
    )
    _ok_after(node)


def test_the_python_fcl_freeze_repro_is_answered_in_bounds(node):
    """Issue 6 case 1: a goal exactly at a sphere obstacle's centre (python-fcl's capsule-sphere
    distance looped forever holding the GIL). Whatever the core does with it, the node answers
    within the deadline with a clear code and keeps serving."""
    probe = node.probe
    goal = (1.035, 0.595, 0.212)
    sphere = "{type: sphere, name: target, center: [1.035, 0.595, 0.212], radius: 0.1}"
    results = probe.set_params(obstacles=[sphere])
    try:
        if results[0].successful:
            allowed = 2.0
            response = probe.call(
                goal=goal, start=[0.0, -1.2, 0.001, -1.2, 0.001, 0.0], allowed_planning_time=allowed, timeout=20.0
            )
            assert response.elapsed < allowed + GRACE + SLACK
            assert response.error_code in set(ERROR_CODES) | {"", "timeout"}
            if response.success:
                _check_ok_plan(response, LIMITS)
        else:
            assert "obstacles" in results[0].reason
    finally:
        assert probe.set_params(obstacles=[""])[0].successful
    _ok_after(node)


def test_sigint_ends_the_node_while_a_worker_hangs(colcon_install, ros_harness):
    domain, lock = ros_harness.reserve_domain()
    planner = ros_harness.start_executable(
        "planner_node", domain, {"log_directory": "", "joint_limits": VELOCITY_ONLY_LIMITS}, env={FAULT_ENV: FAULTS}
    )
    probe = ros_harness.PlannerProbe(domain)
    try:
        line = planner.wait_for_line("planner_node.*ready", timeout=60.0)
        pids = [int(p) for p in re.search(r"planning workers \[([0-9, ]+)\]", line).group(1).split(",")]
        assert probe.spin_until(probe.client.service_is_ready, 30.0)
        _, future = _call_async(probe, goal=HANG_GOAL, start=START, allowed_planning_time=60.0)
        probe.spin_for(0.5)
        assert not future.done()
        t0 = time.monotonic()
        planner.proc.send_signal(signal.SIGINT)
        assert planner.wait(timeout=10.0) == 0
        assert time.monotonic() - t0 < 5.0
        time.sleep(0.5)
        for pid in pids:  # no orphaned worker
            assert not os.path.exists(f"/proc/{pid}") or "zombie" in open(f"/proc/{pid}/status").read().lower()
    finally:
        probe.close()
        planner.stop()
        ros_harness.release_domain(lock)


# ---------------------------------------------------------------------- validation on set
@pytest.mark.parametrize(
    "value, words",
    [
        ("{no_such_link: {radius: 0.1}}", "no_such_link"),
        ("{forearm_link: {radius: -0.1}}", "radius"),
        ("{forearm_link: {colour: red}}", "colour"),
        ("{forearm_link: {p0: [0.0, 0.1]}}", "p0"),
    ],
    ids=["unknown_link", "negative_radius", "unknown_key", "two_element_p0"],
)
def test_invalid_link_capsules_are_refused_on_set(node, value, words):
    results = node.probe.set_params(link_capsules=value)
    assert not results[0].successful, "accepted on set (it would fail every plan)"
    assert "link_capsules" in results[0].reason and words in results[0].reason
    _ok_after(node)


@pytest.mark.parametrize(
    "values, words",
    [
        (dict(allowed_planning_time=-1.0), "allowed_planning_time"),
        (dict(allowed_planning_time=7200.0), "allowed_planning_time"),
        (dict(duration=7200.0), "duration"),
        (dict(duration=300.0), "trajectory points"),
        (dict(replan_max_state_age=-0.1), "replan_max_state_age"),
        (dict(future_stamp_tolerance=math.inf), "future_stamp_tolerance"),
        (dict(obstacles=["{type: box, center: [0, 0, 0], size: [1e300, 1e300, 1e300]}"]), "obstacles"),
    ],
    ids=[
        "negative_deadline",
        "huge_deadline",
        "huge_duration",
        "too_many_points",
        "negative_age",
        "inf_tolerance",
        "box_1e300",
    ],
)
def test_out_of_range_parameters_are_refused(node, values, words):
    results = node.probe.set_params(**values)
    if "obstacles" in values and results[0].successful:  # accepted: then planning with it must be safe
        try:
            response = node.probe.call(goal=GOAL, start=START, allowed_planning_time=2.0)
            assert response.error_code in set(ERROR_CODES) | {""} and response.elapsed < 2.0 + GRACE + SLACK
        finally:
            assert node.probe.set_params(obstacles=[""])[0].successful
    else:  # (set_parameters sets its parameters one by one: the last one is the refused one)
        assert not results[-1].successful
        assert words in results[-1].reason, results[-1].reason
        assert len(results[-1].reason) < 600  # no 300-digit numbers
    if len(values) > 1:
        assert node.probe.set_params(duration=2.0, sample_rate=100.0)[0].successful
    _ok_after(node)


def test_a_bad_joint_limits_file_is_refused_and_the_last_good_limits_stay(node, tmp_path):
    probe = node.probe
    bad = tmp_path / "bad_limits.yaml"
    bad.write_text("joint_limits:\n  elbow_joint:\n    has_velocity_limits: true\n    max_velocity: -1.0\n")
    results = probe.set_params(joint_limits=str(bad))
    assert not results[0].successful
    assert "joint_limits.elbow_joint.max_velocity" in results[0].reason
    not_yaml = tmp_path / "not_yaml.yaml"
    not_yaml.write_text("joint_limits: [unclosed\n")
    results = probe.set_params(joint_limits=str(not_yaml))
    assert not results[0].successful and "joint_limits" in results[0].reason
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("joint_limits:\n  no_such_joint:\n    has_velocity_limits: true\n    max_velocity: 1.0\n")
    results = probe.set_params(joint_limits=str(unknown))
    assert not results[0].successful and "no_such_joint" in results[0].reason
    _ok_after(node)  # still planning with the velocity-only limits it had


def test_joint_limits_with_accelerations_apply_to_the_next_plan(node, tmp_path):
    probe = node.probe
    slow = tmp_path / "slow_limits.yaml"
    slow.write_text(
        "default_velocity_scaling_factor: 1.0\ndefault_acceleration_scaling_factor: 1.0\njoint_limits:\n"
        + "".join(f"  {j}:\n    has_velocity_limits: true\n    max_velocity: 0.5\n" for j in JOINTS)
    )
    assert probe.set_params(joint_limits=str(slow))[0].successful
    try:
        response = probe.call(goal=GOAL, start=START, duration=2.0)
        slow_limits = load_joint_limits(str(slow), RobotModel.ur10()).limits
        if response.success:  # an ok plan keeps the new limits
            _check_ok_plan(response, slow_limits)
        else:
            assert response.error_code in ("limit_violation", "duration_infeasible", "goal_not_reached")
    finally:
        assert probe.set_params(joint_limits=VELOCITY_ONLY_LIMITS)[0].successful
    _ok_after(node)


# ---------------------------------------------------------------------- validation of requests
@pytest.mark.parametrize(
    "fields, code, words",
    [
        (dict(duration=7200.0), "invalid_duration", "duration="),
        (dict(duration=1e300), "invalid_duration", "duration=1e+300"),
        (dict(allowed_planning_time=math.nan), "invalid_request", "allowed_planning_time"),
        (dict(allowed_planning_time=1e6), "invalid_request", "allowed_planning_time"),
        (dict(velocity_scaling_factor=1.5), "invalid_request", "velocity_scaling_factor"),
        (dict(acceleration_scaling_factor=-0.5), "invalid_request", "acceleration_scaling_factor"),
    ],
    ids=["duration_7200", "duration_1e300", "nan_deadline", "huge_deadline", "scaling_above_1", "negative_scaling"],
)
def test_request_numbers_are_held_to_their_ranges(node, fields, code, words):
    response = node.probe.call(goal=GOAL, start=START, **fields)
    assert (response.success, response.error_code) == (False, code), response.message
    assert words in response.message and len(response.message) < 600
    assert response.elapsed < 2.0
    _ok_after(node)


def test_start_velocities_are_checked(node):
    probe = node.probe
    req = probe.request(goal=GOAL, start=START)
    req.start.velocity = [0.0, 0.0, 0.0, 9.0, 0.0, 0.0]  # wrist_1 limit 3.2 rad/s
    future = probe.client.call_async(req)
    assert probe.spin_until(future.done, 10.0)
    response = future.result()
    assert (response.success, response.error_code) == (False, "start_out_of_limits"), response.message
    assert "wrist_1_joint" in response.message and "start.velocity" in response.message
    req = probe.request(goal=GOAL)
    req.start.velocity = [0.1] * 6  # velocities only: not a silent "use joint_states"
    future = probe.client.call_async(req)
    assert probe.spin_until(future.done, 10.0)
    response = future.result()
    assert (response.success, response.error_code) == (False, "invalid_joint_state"), response.message
    assert "start.name" in response.message
    _ok_after(node)


def test_a_start_stamped_in_the_future_is_refused(node):
    probe = node.probe
    req = probe.request(goal=GOAL, start=START)
    now = probe.node.get_clock().now().nanoseconds + 5_000_000_000
    req.start.header.stamp.sec, req.start.header.stamp.nanosec = divmod(now, 1_000_000_000)
    future = probe.client.call_async(req)
    assert probe.spin_until(future.done, 10.0)
    response = future.result()
    assert (response.success, response.error_code) == (False, "invalid_joint_state"), response.message
    assert "start.header.stamp" in response.message and "future" in response.message
    _ok_after(node)


def test_tiny_durations_never_give_a_false_success(node):
    for duration in (0.001, 0.0015, 0.01):
        response = node.probe.call(goal=GOAL, start=START, duration=duration)
        if response.success:
            _check_ok_plan(response, LIMITS)
        else:
            assert response.error_code in ERROR_CODES, response.error_code
    _ok_after(node)


# ---------------------------------------------------------------------- freshness, duplicates
def test_a_stale_state_is_not_pinned_into_a_live_replan(node):
    probe = node.probe
    assert probe.set_params(replan_max_state_age=0.0)[0].successful  # every measured state is "too old"
    try:
        first, moved = (0.6, -0.5, 0.6), (0.62, -0.48, 0.6)
        n_traj = len(probe.trajectories)
        start_q = probe.position()
        probe.publish_goal(first)
        assert probe.spin_until(lambda: len(probe.trajectories) > n_traj, 60.0), node.planner.output
        assert probe.spin_until(lambda: np.linalg.norm(probe.position() - start_q) > 0.01, 30.0)
        probe.publish_goal(moved)
        assert probe.spin_until(lambda: probe.topic_record(moved) is not None, 60.0), node.planner.output
        record = probe.topic_record(moved)
        assert record["isam2_status"] == "stale_state" and record["method"].startswith("batch"), record
        assert "replan_max_state_age" in record["isam2_message"]
        assert probe.spin_until(lambda: len(probe.trajectories) > n_traj + 1, 30.0)
        final = np.array(probe.trajectories[n_traj + 1].points[-1].positions)
        assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-6), 30.0), (
            f"{final} vs {probe.position()}; arm:\n{node.arm.output[-2000:]}"
        )
    finally:
        assert probe.set_params(replan_max_state_age=0.03)[0].successful


def test_a_second_planner_on_the_same_names_is_reported(node):
    probe = node.probe
    start = len(node.planner.lines())
    since = len(probe.diagnostics)
    other = node.h.start_executable(
        "planner_node", node.domain, {"log_directory": "", "joint_limits": VELOCITY_ONLY_LIMITS}
    )
    try:
        other.wait_for_line("planner_node.*ready", timeout=60.0)
        line = node.planner.wait_for_line(r"\[duplicate_planner\]", timeout=15.0, start=start)
        assert "/planner_node" in line
        other.wait_for_line(r"\[duplicate_planner\]", timeout=15.0)
        assert probe.spin_until(
            lambda: any(d["name"].endswith(": duplicates") and d["level"] == 1 for d in probe.diagnostics[since:]), 10.0
        )
    finally:
        other.stop()
    _ok_after(node)


# ---------------------------------------------------------------------- load
def test_goals_arriving_while_the_service_plans_wait_for_its_answer(node):
    """Serialized planning under load (issue 6): topic goals yield to the service. Goals published
    while a service request is served are taken only after its answer (they wait in the reader
    queue, latest kept), so no topic plan starts meanwhile; the flood's last goal is still planned.
    (The latency figure under a 200 Hz flood is measured by ``scripts/bench_node.py``.)"""
    import threading

    probe = node.probe
    since = len(probe.diagnostics)
    stop = threading.Event()
    published = []

    def flood():  # ~200 Hz from a second thread while the test thread spins on the service call
        i = 0
        while not stop.is_set() and i < 2000:
            goal = (0.55 + 1e-4 * (i % 500), -0.45, 0.6 + 1e-6 * i)
            probe.publish_goal(goal)
            published.append(goal)
            i += 1
            time.sleep(0.005)

    calling = threading.Event()
    stopped_seen = []  # per sample while a call is out: the node's planning processes stopped (SIGSTOP)

    def watch():
        while not stop.is_set():
            if calling.is_set():
                stopped_seen.append(len(_stopped_descendants(node.planner.pid)))
            time.sleep(0.003)

    threads = [threading.Thread(target=flood, daemon=True), threading.Thread(target=watch, daemon=True)]
    for t in threads:
        t.start()
    try:
        probe.spin_for(0.3)  # topic plans under way
        answers = []
        for k in range(3):
            calling.set()
            answers.append(probe.call(goal=(0.6, -0.55, 0.55 + 0.01 * k), duration=2.0))
            calling.clear()
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5.0)
    assert all(a.success for a in answers), [a.message for a in answers]
    # the topic goals' planning process is stopped while the service plans (no GIL or CPU shared with it)
    assert stopped_seen and max(stopped_seen) == 1, stopped_seen
    last = published[-1]
    assert probe.spin_until(lambda: probe.topic_record(last, since) is not None, 60.0), (
        "the flood's last goal was not planned"
    )
    probe.spin_for(0.5)
    records = probe.diagnostics[since:]
    served = []  # (first, last) node-clock ns during which each service request held the service
    for k in range(3):
        goal = (0.6, -0.55, 0.55 + 0.01 * k)
        d = next(
            r
            for r in records
            if r.get("source") == "service" and (r.get("goal_x"), r.get("goal_y"), r.get("goal_z")) == goal
        )
        taken = d["goal_received_ns"] - int(d["queued_s"] * 1e9)
        served.append((taken, taken + int(d["in_node_s"] * 1e9)))
    topic = [r for r in records if r.get("source") == "topic"]
    inside = [(r["goal_received_ns"], a, b) for r in topic for a, b in served if a < r["goal_received_ns"] < b]
    assert not inside, f"{len(inside)} topic goals were taken while a service request was being served"
    assert len(topic) < len(published)  # coalesced
    assert probe.spin_until(lambda: not _stopped_descendants(node.planner.pid), 5.0), "a worker stayed stopped"


def _stopped_descendants(pid: int) -> list:
    """Pids of the processes below ``pid`` in state T (stopped), from /proc."""
    children, states = {}, {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="utf-8") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        states[int(entry)] = fields[0]
        children.setdefault(int(fields[1]), []).append(int(entry))
    found, todo = [], list(children.get(pid, []))
    while todo:
        p = todo.pop()
        if states.get(p) == "T":
            found.append(p)
        todo += children.get(p, [])
    return found


# ---------------------------------------------------------------------- random fuzz
def _random_request(rng):
    """A random service request: mostly plausible, often hostile."""
    kind = rng.random()
    fields = {}
    goal = rng.uniform([-1.2, -1.2, -0.3], [1.2, 1.2, 1.3])
    if kind < 0.08:
        goal[rng.integers(3)] = rng.choice([math.nan, math.inf, -math.inf, 1e300, -1e300])
    frame = "base_link" if rng.random() < 0.9 else rng.choice(["world", "", "map", "base_link "])
    start = None
    names = JOINTS
    if rng.random() < 0.7:
        start = np.array(START) + rng.normal(0.0, 0.3, 6)
        r = rng.random()
        if r < 0.05:
            start[rng.integers(6)] = rng.choice([math.nan, math.inf, 1e300, 7.0])
        elif r < 0.08:
            start = start[: rng.integers(0, 6)]
        elif r < 0.10:
            names = list(rng.permutation(JOINTS))[:5] + ["gripper_joint"]
    r = rng.random()
    if r < 0.5:
        fields["duration"] = float(rng.uniform(0.5, 4.0))
    elif r < 0.6:
        fields["duration"] = float(rng.choice([0.0, 1e-4, 0.001, 0.0015, 600.0, 7200.0, -1.0, math.nan, 1e300]))
    else:
        fields["duration"] = float(rng.uniform(1.0, 3.0))
    if rng.random() < 0.1:
        fields["allowed_planning_time"] = float(rng.choice([0.05, 0.2, 1.0, -1.0, math.nan, 1e9]))
    else:
        fields["allowed_planning_time"] = 1.0
    if rng.random() < 0.1:
        fields["velocity_scaling_factor"] = float(rng.choice([0.3, 1.0, 0.0, 2.0, -1.0, math.nan]))
    if rng.random() < 0.05:
        fields["use_singularity_avoidance"] = False
    return dict(goal=goal, frame=frame, start=start, names=names, **fields)


def test_random_requests_and_goals_never_hang_crash_or_fool_the_node(node):
    """>= 500 random service requests (fixed seed) plus a 200 Hz random goal stream."""
    probe = node.probe
    rng = np.random.default_rng(20261215)
    codes = {}
    n_requests, n_ok = 500, 0
    worst = 0.0
    t_start = time.monotonic()
    for i in range(n_requests):
        spec = _random_request(rng)
        allowed = spec.get("allowed_planning_time", 1.0)
        bound = (allowed if math.isfinite(allowed) and 0 < allowed <= 600 else 5.0) + GRACE + SLACK
        try:
            answer = probe.call(timeout=bound + 10.0, **spec)
        except AssertionError:
            pytest.fail(f"request {i} ({spec}) got no answer; node output:\n{node.planner.output[-3000:]}")
        worst = max(worst, answer.elapsed - (allowed if math.isfinite(allowed) and 0 < allowed <= 600 else 5.0))
        assert answer.elapsed < bound, (i, spec, answer.elapsed)
        code = answer.error_code
        codes[code] = codes.get(code, 0) + 1
        if answer.success:
            n_ok += 1
            scaling = spec.get("velocity_scaling_factor", 0.0)
            limits = LIMITS.replace(velocity_scaling=scaling) if 0.0 < scaling <= 1.0 else LIMITS
            _check_ok_plan(answer, limits)
        else:
            assert code in ERROR_CODES or code in ("duration_infeasible", "self_collision"), (i, spec, code)
            assert answer.message, (i, code)
        if i % 10 == 9:  # the random goal stream on the topic, at 200 Hz
            for _ in range(20):
                g = rng.uniform(-1.5, 1.5, 3)
                if rng.random() < 0.1:
                    g[rng.integers(3)] = math.nan
                probe.publish_goal(g, frame="base_link" if rng.random() < 0.9 else "elsewhere")
                probe.spin_for(0.005)
        if i % 50 == 49:
            assert node.planner.running(), node.planner.output[-3000:]
            _ok_after(node)
    wall = time.monotonic() - t_start
    print(f"fuzz: {n_requests} requests in {wall:.1f} s, {n_ok} ok, codes {codes}, worst overrun {worst:.3f} s")
    assert n_ok > 50 and len(codes) > 5  # the fuzz reaches both planning and many rejections
    assert "internal_error" not in codes, node.planner.output[-5000:]
    _ok_after(node)


# ---------------------------------------------------------------------- namespaces (issue 7)
def test_two_arms_in_their_own_namespaces_do_not_talk_to_each_other(colcon_install, ros_harness):
    """Two planners and two sim arms under /arm1 and /arm2 on one domain: each plans from its own
    arm's joint states, commands only its own arm, and neither reports a duplicate."""
    domain, lock = ros_harness.reserve_domain()
    starts = {"/arm1": START, "/arm2": [0.3, -1.4, 1.2, -1.0, 0.6, 0.2]}
    procs = []
    probes = {}
    try:
        for ns, start in starts.items():
            remap = {"__ns": ns}
            procs.append(
                ros_harness.start_executable(
                    "sim_arm",
                    domain,
                    {"initial_positions": start, "joint_limits": VELOCITY_ONLY_LIMITS},
                    remaps=remap,
                )
            )
            procs.append(
                ros_harness.start_executable(
                    "planner_node",
                    domain,
                    {"log_directory": "", "joint_limits": VELOCITY_ONLY_LIMITS},
                    remaps=remap,
                )
            )
        for proc in procs[1::2]:
            line = proc.wait_for_line("planner_node.*ready", timeout=60.0)
            ns = "/arm1" if "/arm1/joint_states" in line else "/arm2"
            assert f"goals on {ns}/goal_point" in line and f"{ns}/joint_trajectory_controller" in line, line
            assert f"service {ns}/planner_node/plan" in line, line
        for ns in starts:
            probes[ns] = ros_harness.PlannerProbe(domain, ns=ns)
            probe = probes[ns]
            assert probe.spin_until(lambda p=probe: p.client.service_is_ready() and len(p.states) > 2, 30.0)
        for ns, start in starts.items():  # each plans from its own arm's state
            probe = probes[ns]
            deadline = time.monotonic() + 20.0
            while (answer := probe.call(goal=GOAL)).error_code == "no_joint_state":
                assert time.monotonic() < deadline
                probe.spin_for(0.1)
            assert answer.success, answer.message
            np.testing.assert_allclose(answer.trajectory.points[0].positions, start, atol=1e-4)
        # a goal for arm1 moves arm1 only
        arm2_before = probes["/arm2"].position()
        probes["/arm1"].publish_goal((0.6, -0.5, 0.6))
        assert probes["/arm1"].spin_until(lambda: len(probes["/arm1"].trajectories) > 0, 60.0)
        final = np.array(probes["/arm1"].trajectories[0].points[-1].positions)
        assert probes["/arm1"].spin_until(lambda: np.allclose(probes["/arm1"].position(), final, atol=1e-6), 30.0)
        probes["/arm2"].spin_for(0.5)
        assert not probes["/arm2"].trajectories
        np.testing.assert_array_equal(probes["/arm2"].position(), arm2_before)
        records = [d for d in probes["/arm1"].diagnostics if d["name"].endswith(": plan")]
        assert {d["name"] for d in records} <= {"/arm1/planner_node: plan", "/arm2/planner_node: plan"}
        for proc in procs[1::2]:
            assert "[duplicate_planner]" not in proc.output
    finally:
        for probe in probes.values():
            probe.close()
        for proc in procs:
            proc.stop()
        ros_harness.release_domain(lock)


# ---------------------------------------------------------------------- the shipped joint limits (issue 8)
def test_shipped_limits_auto_duration_and_scaling_end_to_end(colcon_install, ros_harness):
    """Default joint limits (config/joint_limits_ur10.yaml: 10 rad/s^2): a service plan with
    duration 0 (the shortest feasible) and a velocity scaling factor is within the limits by the
    core check, reports its duration, and the sim arm (enforcing the same limits) executes it."""
    domain, lock = ros_harness.reserve_domain()
    arm = ros_harness.start_executable("sim_arm", domain, {"initial_positions": START})
    planner = ros_harness.start_executable("planner_node", domain, {"log_directory": ""})
    probe = ros_harness.PlannerProbe(domain)
    shipped = load_joint_limits("", RobotModel.ur10()).limits
    assert np.all(np.isfinite(shipped.acceleration))
    try:
        line = planner.wait_for_line("planner_node.*ready", timeout=60.0)
        assert "acceleration limits on" in line
        assert probe.spin_until(lambda: probe.client.service_is_ready() and len(probe.states) > 2, 30.0)
        deadline = time.monotonic() + 20.0
        while (auto := probe.call(goal=GOAL, duration=0.0, allowed_planning_time=20.0)).error_code == "no_joint_state":
            assert time.monotonic() < deadline
            probe.spin_for(0.1)
        assert auto.success, auto.message
        _check_ok_plan(auto, shipped)
        assert 0.0 < auto.duration == pytest.approx(duration_to_seconds(auto.trajectory.points[-1].time_from_start))
        slow = probe.call(goal=GOAL, duration=0.0, velocity_scaling_factor=0.5, allowed_planning_time=20.0)
        if slow.success:
            _check_ok_plan(slow, shipped.replace(velocity_scaling=0.5))
            assert slow.duration >= auto.duration * 0.99
        else:
            assert slow.error_code in ERROR_CODES, slow.error_code
        too_short = probe.call(goal=GOAL, duration=0.05)
        assert (too_short.success, too_short.error_code) == (False, "duration_infeasible"), too_short.message
        start = len(arm.lines())
        executed = probe.call(goal=GOAL, duration=0.0, execute=True, allowed_planning_time=20.0)
        assert executed.success, executed.message
        arm.wait_for_line("accepted trajectory", timeout=10.0, start=start)
        final = np.array(executed.trajectory.points[-1].positions)
        assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-6), 30.0)
    finally:
        probe.close()
        planner.stop()
        arm.stop()
        ros_harness.release_domain(lock)
