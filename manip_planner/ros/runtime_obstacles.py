"""The obstacles added at runtime (an ``obstacles`` topic), beside the configured static ones.

:class:`RuntimeObstacles` keeps the runtime set (name -> Box / Sphere / Cylinder, base
frame) for the node: each converted ``ObstacleArray``
(:class:`~msg_adapters.obstacle_msgs.ObstacleUpdate`) is applied atomically and returns
an :class:`ObstacleChange` saying what changed and which add/remove operations bring a
live iSAM2 graph (:class:`~manip_planner.solvers.replanner.Replanner`) from the old set to the
new one. The static obstacles (the ``obstacles`` parameter) cannot be replaced or
removed through the topic: an update naming one is refused whole.

No ROS imports: replay and tests use it as the node does.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Iterable, Tuple

from manip_planner.exceptions import ObstacleSpecError
from manip_planner.execution import obstacle_ops

__all__ = ["ObstacleChange", "RuntimeObstacles", "obstacle_ops"]


@dataclass(frozen=True)
class ObstacleChange:
    """What one update changed.

    Attributes
    ----------
    added, replaced, removed : tuple of str
        Names, sorted.
    before, after : tuple
        The runtime obstacles before and after, sorted by name.
    revision : int
        The set's revision after the update (incremented only when something changed).
    """

    added: Tuple[str, ...]
    replaced: Tuple[str, ...]
    removed: Tuple[str, ...]
    before: tuple
    after: tuple
    revision: int

    @property
    def changed(self) -> bool:
        return bool(self.added or self.replaced or self.removed)

    def replanner_ops(self) -> Tuple[tuple, ...]:
        """``("remove", name)`` and ``("add", obstacle)`` operations, removals first, for a live graph."""
        return obstacle_ops(self.before, self.after)

    def summary(self) -> str:
        """e.g. ``added ['box1'], removed ['ball']; 3 runtime obstacles``."""
        parts = [f"{what} {list(names)}" for what, names in self._parts() if names]
        return (", ".join(parts) or "no change") + f"; {len(self.after)} runtime obstacles"

    def _parts(self):
        return (("added", self.added), ("replaced", self.replaced), ("removed", self.removed))


class RuntimeObstacles:
    """Thread-safe runtime obstacle set.

    Attributes
    ----------
    revision : int
        Incremented by every update that changes the set (part of the planner's key).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._obstacles: dict = {}
        self.revision = 0

    def snapshot(self) -> Tuple[int, tuple]:
        """``(revision, obstacles sorted by name)``."""
        with self._lock:
            return self.revision, tuple(self._obstacles[name] for name in sorted(self._obstacles))

    def apply(self, update, static_names: Iterable[str] = ()) -> ObstacleChange:
        """Apply a converted ObstacleArray (all of it or, on error, nothing).

        Parameters
        ----------
        update : ObstacleUpdate
        static_names : iterable of str
            Names of the configured static obstacles (refused in the update).

        Raises
        ------
        ObstacleSpecError
            When an entry adds or removes a static obstacle's name.
        """
        static = set(static_names)
        for i, op in enumerate(update.ops):
            if op.name in static:
                raise ObstacleSpecError(
                    f"obstacles[{i}].name",
                    op.name,
                    "is a static obstacle of the obstacles parameter; runtime obstacles need other names",
                )
        with self._lock:
            before = dict(self._obstacles)
            after = update.apply(before)
            added = tuple(sorted(set(after) - set(before)))
            removed = tuple(sorted(set(before) - set(after)))
            replaced = tuple(sorted(n for n in set(after) & set(before) if after[n] != before[n]))
            if added or removed or replaced:
                self._obstacles = after
                self.revision += 1
            revision = self.revision
        return ObstacleChange(
            added,
            replaced,
            removed,
            tuple(before[n] for n in sorted(before)),
            tuple(after[n] for n in sorted(after)),
            revision,
        )
