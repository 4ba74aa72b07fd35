"""RViz markers of a plan: the tool path colored by manipulability, the goal, obstacles.

:func:`plan_markers` builds a ``visualization_msgs/MarkerArray`` that first deletes
the previous plan's markers (``DELETEALL``) and then draws, in the base frame:

* ns ``tool_path``: a LINE_STRIP through the tool positions of the sampled
  trajectory, each vertex colored by its manipulability (:func:`manipulability_color`);
* ns ``goal``: a sphere at the goal point;
* ns ``info``: a text with the mean and final manipulability;
* ns ``obstacles``: one CUBE / SPHERE / CYLINDER per obstacle.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

__all__ = ["manipulability_color", "tool_path", "plan_markers", "obstacle_marker"]


def manipulability_color(value: float, full_scale: float, alpha: float = 1.0) -> ColorRGBA:
    """Color of a manipulability value: red (0) through yellow to green (>= full_scale).

    Parameters
    ----------
    value : float
        Manipulability (dimensionless).
    full_scale : float
        Value drawn fully green, e.g. the robot's lambda_max (> 0).
    alpha : float
        Opacity in [0, 1].
    """
    r = float(np.clip(value / full_scale, 0.0, 1.0)) if full_scale > 0 and np.isfinite(value) else 0.0
    return ColorRGBA(r=float(min(1.0, 2.0 * (1.0 - r))), g=float(min(1.0, 2.0 * r)), b=0.0, a=float(alpha))


def tool_path(robot, positions: np.ndarray) -> np.ndarray:
    """Tool origin at each configuration, via the robot model.

    Parameters
    ----------
    robot : RobotModel
    positions : np.ndarray
        Shape (K, n), rad.

    Returns
    -------
    np.ndarray
        Shape (K, 3), base frame, m.
    """
    data = robot.create_data()
    q = np.asarray(positions, dtype=float)
    return np.array([robot.tool_position(data, qk) for qk in q]).reshape(-1, 3)


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def obstacle_marker(obstacle, marker_id: int, frame_id: str, stamp) -> Optional[Marker]:
    """A Marker for a Box (``size``), Sphere (``radius``) or Cylinder (``radius``, ``length``).

    Boxes are axis-aligned and cylinders upright (axis along the base z axis), as in
    :mod:`manip_planner.collision.obstacles`. Returns None for an unknown shape.
    """
    kind = str(getattr(obstacle, "kind", type(obstacle).__name__)).lower()
    m = Marker(ns="obstacles", id=marker_id, action=Marker.ADD)
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    center = np.asarray(obstacle.center, dtype=float)
    m.pose.position = _point(center)
    m.pose.orientation.w = 1.0
    if kind == "box":
        size = np.asarray(obstacle.size, dtype=float)
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)
    elif kind == "sphere":
        m.type = Marker.SPHERE
        m.scale.x = m.scale.y = m.scale.z = 2.0 * float(obstacle.radius)
    elif kind == "cylinder":
        m.type = Marker.CYLINDER
        m.scale.x = m.scale.y = 2.0 * float(obstacle.radius)
        m.scale.z = float(getattr(obstacle, "length", getattr(obstacle, "height", 0.0)))
    else:
        return None
    m.color = ColorRGBA(r=0.5, g=0.5, b=0.6, a=0.6)
    m.text = str(getattr(obstacle, "name", ""))
    return m


def plan_markers(
    points: np.ndarray,
    manipulability: np.ndarray,
    frame_id: str,
    stamp,
    *,
    full_scale: float,
    goal: Optional[Sequence[float]] = None,
    obstacles: Sequence = (),
    line_width: float = 0.01,
    text: Optional[str] = None,
) -> MarkerArray:
    """Markers of one plan.

    Parameters
    ----------
    points : np.ndarray
        Shape (K, 3): tool path in ``frame_id``, m (:func:`tool_path`).
    manipulability : np.ndarray
        Shape (K,): manipulability at each point (dimensionless).
    frame_id : str
        The robot's base frame.
    stamp : builtin_interfaces.msg.Time
    full_scale : float
        Manipulability drawn green (e.g. lambda_max).
    goal : sequence of float, optional
        Shape (3,), m.
    obstacles : sequence
        Box / Sphere / Cylinder objects.
    line_width : float
        Width of the path line, m.
    text : str, optional
        Label at the path's end; default: mean and final manipulability over full_scale.

    Returns
    -------
    MarkerArray
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    lam = np.asarray(manipulability, dtype=float).reshape(-1)
    out = MarkerArray()
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    out.markers.append(clear)

    path = Marker(ns="tool_path", id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    path.header.frame_id = frame_id
    path.header.stamp = stamp
    path.pose.orientation.w = 1.0
    path.scale.x = float(line_width)
    path.points = [_point(p) for p in pts]
    path.colors = [manipulability_color(v, full_scale) for v in lam] if lam.size == pts.shape[0] else []
    path.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    out.markers.append(path)

    if goal is not None:
        g = Marker(ns="goal", id=0, type=Marker.SPHERE, action=Marker.ADD)
        g.header.frame_id = frame_id
        g.header.stamp = stamp
        g.pose.position = _point(goal)
        g.pose.orientation.w = 1.0
        g.scale.x = g.scale.y = g.scale.z = 0.04
        g.color = ColorRGBA(r=0.1, g=0.4, b=1.0, a=0.9)
        out.markers.append(g)

    if pts.shape[0] and lam.size:
        label = Marker(ns="info", id=0, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
        label.header.frame_id = frame_id
        label.header.stamp = stamp
        label.pose.position = _point(pts[-1] + np.array([0.0, 0.0, 0.08]))
        label.pose.orientation.w = 1.0
        label.scale.z = 0.05
        label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        if text is None:
            scale = full_scale if full_scale > 0 else 1.0
            text = f"manipulability/max: mean {float(np.mean(lam)) / scale:.2f}, final {float(lam[-1]) / scale:.2f}"
        label.text = text
        out.markers.append(label)

    for i, obstacle in enumerate(obstacles):
        m = obstacle_marker(obstacle, i, frame_id, stamp)
        if m is not None:
            out.markers.append(m)
    return out
