"""SampledTrajectory -> JointTrajectory (controller format) and JointTrajectory -> arrays."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.trajectory import (
    duration_to_seconds,
    joint_trajectory_to_arrays,
    sampled_to_joint_trajectory,
    seconds_to_duration,
)

NAMES = ("j1", "j2", "j3")


def _sampled(K=11, t0=0.0, T=2.0, final_speed=0.0):
    """A duck-typed sampled trajectory: q_j(t) = a_j (1 - cos(pi t / T)), at rest at both ends."""
    times = t0 + np.linspace(0.0, T, K)
    a = np.array([0.5, -0.3, 0.2])
    s = (times - t0)[:, None]
    positions = a * (1.0 - np.cos(np.pi * s / T))
    velocities = a * np.pi / T * np.sin(np.pi * s / T)
    velocities[-1] += final_speed
    return SimpleNamespace(
        times=times, positions=positions, velocities=velocities, joint_names=NAMES, manipulability=None
    )


def _seconds(point):
    return duration_to_seconds(point.time_from_start)


def test_controller_format():
    traj = _sampled(t0=3.25)
    msg = sampled_to_joint_trajectory(traj)
    assert msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0
    assert list(msg.joint_names) == list(NAMES)
    assert len(msg.points) == len(traj.times)
    times = np.array([_seconds(p) for p in msg.points])
    assert times[0] == 0.0
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(times, traj.times - traj.times[0], atol=1e-9)
    for k, point in enumerate(msg.points):
        np.testing.assert_array_equal(point.positions, traj.positions[k])
        assert len(point.accelerations) == 0 and len(point.effort) == 0
        if k < len(msg.points) - 1:
            np.testing.assert_array_equal(point.velocities, traj.velocities[k])
    assert list(msg.points[-1].velocities) == [0.0, 0.0, 0.0]


def test_real_sampled_trajectory_if_available():
    trajectory = pytest.importorskip("manip_planner.trajectory.curve")
    base = _sampled()
    real = trajectory.SampledTrajectory(
        times=base.times, positions=base.positions, velocities=base.velocities, joint_names=NAMES
    )
    msg = sampled_to_joint_trajectory(real)
    assert len(msg.points) == len(base.times)


def test_not_at_rest_rejected():
    with pytest.raises(InvalidInputError, match="at rest") as err:
        sampled_to_joint_trajectory(_sampled(final_speed=0.5))
    assert err.value.field == "trajectory.velocities[-1]"
    msg = sampled_to_joint_trajectory(_sampled(final_speed=0.5), final_velocity_tol=None)
    np.testing.assert_allclose(msg.points[-1].velocities, [0.5, 0.5, 0.5], atol=1e-12)  # as planned


def test_final_velocity_zeroed_only_below_numerical_rest():
    msg = sampled_to_joint_trajectory(_sampled(final_speed=5e-5))
    assert list(msg.points[-1].velocities) == [0.0, 0.0, 0.0]
    msg = sampled_to_joint_trajectory(_sampled(final_speed=3e-3))  # braking up to the end: kept
    np.testing.assert_allclose(msg.points[-1].velocities, [3e-3] * 3, atol=1e-12)


def test_a_tiny_last_interval_is_merged():
    s = _sampled(K=11)
    times = np.append(s.times[:-1], [s.times[-2] + 1e-3, s.times[-1] + 1e-3])  # last interval 1 ms
    times[-2], times[-1] = s.times[-1], s.times[-1] + 1e-3
    s2 = SimpleNamespace(
        times=times,
        positions=np.vstack([s.positions, s.positions[-1]]),
        velocities=np.vstack([s.velocities, np.zeros(3)]),
        joint_names=NAMES,
    )
    msg = sampled_to_joint_trajectory(s2)
    assert len(msg.points) == 11 and _seconds(msg.points[-1]) == pytest.approx(2.001)
    assert _seconds(msg.points[-2]) == pytest.approx(1.8)
    # tiny numerical residue is rounded to exactly zero
    msg = sampled_to_joint_trajectory(_sampled(final_speed=1e-9))
    assert list(msg.points[-1].velocities) == [0.0, 0.0, 0.0]


def test_forward_validation():
    traj = _sampled()
    bad = SimpleNamespace(**vars(traj))
    bad.times = traj.times.copy()
    bad.times[3] = bad.times[2] + 1e-12  # closer than 1 ns
    with pytest.raises(InvalidInputError, match="1 ns"):
        sampled_to_joint_trajectory(bad)
    bad = SimpleNamespace(**vars(traj))
    bad.positions = traj.positions.copy()
    bad.positions[2, 1] = math.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        sampled_to_joint_trajectory(bad)
    bad = SimpleNamespace(**vars(traj))
    bad.joint_names = ("j1", "j1", "j3")
    with pytest.raises(InvalidInputError, match="unique"):
        sampled_to_joint_trajectory(bad)
    bad = SimpleNamespace(times=traj.times, positions=traj.positions, joint_names=NAMES)
    with pytest.raises(InvalidInputError, match="velocities"):
        sampled_to_joint_trajectory(bad)


def test_round_trip_any_order():
    traj = _sampled()
    msg = sampled_to_joint_trajectory(traj)
    times, q, qd = joint_trajectory_to_arrays(msg, NAMES)
    np.testing.assert_allclose(times, traj.times, atol=1e-9)
    np.testing.assert_array_equal(q, traj.positions)
    np.testing.assert_array_equal(qd[:-1], traj.velocities[:-1])
    # the expected order differs from the message's: columns follow the expected order
    order = ("j3", "j1", "j2")
    _, q2, qd2 = joint_trajectory_to_arrays(msg, order)
    np.testing.assert_array_equal(q2, traj.positions[:, [2, 0, 1]])
    np.testing.assert_array_equal(qd2[:-1], traj.velocities[:-1, [2, 0, 1]])


def _traj(names, points):
    msg = JointTrajectory()
    msg.joint_names = list(names)
    for t, pos, vel in points:
        p = JointTrajectoryPoint()
        p.positions = [float(v) for v in pos]
        p.velocities = [float(v) for v in vel]
        p.time_from_start = seconds_to_duration(t)
        msg.points.append(p)
    return msg


def test_positions_only_gives_no_velocities():
    times, q, qd = joint_trajectory_to_arrays(_traj(NAMES, [(0.5, [0, 0, 0], []), (1.0, [1, 2, 3], [])]))
    assert qd is None
    np.testing.assert_array_equal(times, [0.5, 1.0])


@pytest.mark.parametrize(
    "names, points, field, match",
    [
        (("j1", "j2", "jX"), [(1.0, [0, 0, 0], [])], "trajectory.joint_names", "unknown joints"),
        (("j1", "j2"), [(1.0, [0, 0], [])], "trajectory.joint_names", "missing joints"),
        ((), [], "trajectory.joint_names", "no joints"),
        (NAMES, [], "trajectory.points", "no points"),
        (NAMES, [(1.0, [0, 0], [])], "trajectory.points[0].positions", "2 entries"),
        (NAMES, [(1.0, [0, 0, 0], [0, 0])], "trajectory.points[0].velocities", "2 entries"),
        (NAMES, [(1.0, [0, math.nan, 0], [])], "trajectory.points[0].positions", "NaN"),
        (NAMES, [(1.0, [0, 0, 0], [0, math.inf, 0])], "trajectory.points[0].velocities", "NaN"),
        (
            NAMES,
            [(1.0, [0, 0, 0], []), (1.0, [1, 1, 1], [])],
            "trajectory.points[1].time_from_start",
            "strictly greater",
        ),
        (
            NAMES,
            [(1.0, [0, 0, 0], []), (0.5, [1, 1, 1], [])],
            "trajectory.points[1].time_from_start",
            "strictly greater",
        ),
        (NAMES, [(1.0, [0, 0, 0], [0, 0, 0]), (2.0, [1, 1, 1], [])], "trajectory.points", "every point"),
    ],
)
def test_reverse_validation(names, points, field, match):
    with pytest.raises(InvalidInputError, match=match) as err:
        joint_trajectory_to_arrays(_traj(names, points), NAMES)
    assert err.value.field == field


def test_negative_time_rejected():
    msg = _traj(NAMES, [(1.0, [0, 0, 0], [])])
    msg.points[0].time_from_start = Duration(sec=-1, nanosec=0)
    with pytest.raises(InvalidInputError, match=">= 0"):
        joint_trajectory_to_arrays(msg, NAMES)


def test_duration_helpers():
    d = seconds_to_duration(1.25)
    assert (d.sec, d.nanosec) == (1, 250_000_000)
    assert duration_to_seconds(d) == 1.25
    with pytest.raises(InvalidInputError):
        seconds_to_duration(-0.1)


def test_message_carries_exactly_the_checked_points():
    from array import array

    from manip_planner.msg_adapters.trajectory import points_to_joint_trajectory
    from manip_planner.trajectory.limit_check import executable_points

    sampled = _sampled(K=201, t0=1.5, T=2.0)
    points = executable_points(sampled)
    msg = points_to_joint_trajectory(points, frame_id="base_link")
    assert msg.header.frame_id == "base_link" and msg.header.stamp.sec == 0 and list(msg.joint_names) == list(NAMES)
    assert isinstance(msg.points[0].positions, array) and msg.points[0].positions.typecode == "d"
    times, q, qd = joint_trajectory_to_arrays(msg)
    np.testing.assert_array_equal(times, points.times)
    np.testing.assert_array_equal(q, points.positions)
    np.testing.assert_array_equal(qd, points.velocities)
    ns = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in msg.points]
    assert ns == points.time_ns.tolist()
    assert all(len(p.accelerations) == 0 and len(p.effort) == 0 for p in msg.points)
    # the same message as point-by-point construction with the generated setters
    reference = JointTrajectory(joint_names=list(NAMES))
    reference.header.frame_id = "base_link"
    reference.points = [
        JointTrajectoryPoint(
            positions=points.positions[k].tolist(),
            velocities=points.velocities[k].tolist(),
            time_from_start=Duration(sec=int(n // 1_000_000_000), nanosec=int(n % 1_000_000_000)),
        )
        for k, n in enumerate(points.time_ns)
    ]
    assert msg == reference
