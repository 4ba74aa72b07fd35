"""The planner node's caches of what its settings build: robot models, planner specs, goal frames.

Thread-safe; bounded (the oldest entry goes). The one check of the robot parameters
(:meth:`PlannerCache.robot`) is used at configure and on every parameter set.
"""

from __future__ import annotations

import threading
from typing import Any, Dict, Tuple

from manip_planner.exceptions import ManipPlannerError, PlannerUnavailableError
from manip_planner.io.frame_settings import goal_frames
from manip_planner.io.settings import NodeSettings, capsules_from_settings, robot_from_settings
from manip_planner.msg_adapters.pose_goal import tf2_frame_lookup
from manip_planner.ros.plan_worker import PlannerSpec, spec_of

__all__ = ["PlannerCache", "static_key"]


def static_key(key: tuple) -> tuple:
    """A planner key without its runtime-obstacle revision (what a live iSAM2 graph must match)."""
    return key[:-1]


class PlannerCache:
    """Robot models, planner specs and goal frames of settings (see the module docstring).

    Parameters
    ----------
    runtime_obstacles : RuntimeObstacles
        Its snapshot joins the configured obstacles in every spec.
    """

    def __init__(self, runtime_obstacles):
        self._runtime_obstacles = runtime_obstacles
        self._robot_lock = threading.Lock()
        self._robots: Dict[tuple, Tuple[Any, tuple, int]] = {}
        self._robot_revision = 0
        self._specs: Dict[tuple, PlannerSpec] = {}
        self._frames_lock = threading.Lock()
        self._frames: Dict[tuple, Any] = {}

    def robot(self, settings: NodeSettings, fresh: bool = False) -> Tuple[Any, tuple, int]:
        """``(robot, collision capsules, revision)`` of ``settings``; validates them.

        The one check of the robot parameters (URDF, frames, joints, capsules, joint
        limits file), used at start-up and on every set (``fresh``: files are read
        again, so re-setting ``joint_limits`` reloads an edited file). ``revision``
        changes with every fresh build.

        Raises
        ------
        ManipPlannerError
            Naming the parameter and value (unknown frame or link, bad capsule, the joint
            and field of a bad joint-limits entry, ...).
        """
        key = settings.robot_key
        with self._robot_lock:
            entry = None if fresh else self._robots.get(key)
        if entry is None:
            robot = robot_from_settings(settings)
            capsules = tuple(capsules_from_settings(robot, settings))
            with self._robot_lock:
                self._robot_revision += 1
                entry = (robot, capsules, self._robot_revision)
                if len(self._robots) >= 4 and key not in self._robots:
                    self._robots.pop(next(iter(self._robots)))
                self._robots[key] = entry
        return entry

    def spec(self, settings: NodeSettings) -> Tuple[tuple, Any, PlannerSpec]:
        """``(planner key, robot, PlannerSpec)`` of ``settings`` for the planning workers.

        The spec's obstacles are the configured ones and the current runtime obstacles; the
        key's last entry is the runtime set's revision (:func:`static_key` drops it).
        """
        try:
            robot, capsules, revision = self.robot(settings)
        except ManipPlannerError as exc:
            raise PlannerUnavailableError(f"the robot model cannot be built from the parameters: {exc}") from None
        runtime_revision, runtime = self._runtime_obstacles.snapshot()
        key = settings.planner_key() + (revision, ("runtime_obstacles", runtime_revision))
        with self._robot_lock:
            spec = self._specs.get(key)
            if spec is None:
                spec = spec_of(robot, settings.planner, tuple(settings.obstacles) + runtime, capsules)
                if len(self._specs) >= 8:
                    self._specs.pop(next(iter(self._specs)))
                self._specs[key] = spec
        return key, robot, spec

    def goal_frames(self, settings: NodeSettings, robot, tf2=None):
        """The :class:`~manip_planner.kinematics.frames.GoalFrames` of ``robot`` with the frame parameters (cached).

        Raises
        ------
        InvalidInputError
            ``world_frame`` naming a link of the robot's URDF.
        """
        key = (settings.robot_key, settings.frames)
        with self._frames_lock:
            entry = self._frames.get(key)
        if entry is None or entry[0] is not robot:
            lookup = None
            if tf2 is not None:
                lookup = tf2_frame_lookup(tf2[0], robot.base_frame, settings.frames.tf2_timeout)
            entry = (robot, goal_frames(robot, settings.frames, lookup))
            with self._frames_lock:
                if len(self._frames) >= 8 and key not in self._frames:
                    self._frames.pop(next(iter(self._frames)))
                self._frames[key] = entry
        return entry[1]
