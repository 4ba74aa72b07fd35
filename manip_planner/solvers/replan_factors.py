"""The factor bookkeeping of the iSAM2 replanner (METHOD.md section 6).

:class:`ReplanFactors` is the part of :class:`~manip_planner.solvers.replanner.Replanner` that
knows which factor is which: the factors held by iSAM2 (type and hinge rows by iSAM2 index),
the changes queued for it (factors to add, indices to remove), the factors of the past left
out before a pinned support, and :meth:`ReplanFactors.current_graph`, the problem's factors
(applied and queued) as a batch graph. A change only queues; iSAM2 sees the queue when an
update takes iSAM2 steps (``_apply_pending``).
"""

from __future__ import annotations

from typing import List, Optional

import gtsam

from manip_planner.solvers.chain_lm import LinearHinge
from manip_planner.solvers.replan_steps import active_graph
from manip_planner.solvers.trajectory_graph import TrajectoryGraph

__all__ = ["ReplanFactors", "PAST_KINDS", "SOLVER_KINDS"]

#: Factor types that a pin at support k removes from the intervals before t_k (the past).
PAST_KINDS = ("start", "limits", "acceleration_limits", "singularity", "collision", "self_collision")
#: Factor types that belong to the update iterations, not to the problem.
SOLVER_KINDS = ("proximal",)


class ReplanFactors:
    """Factor bookkeeping mixed into the replanner (it sets the attributes in its constructor)."""

    def current_graph(self) -> TrajectoryGraph:
        """The problem's active factors as a batch graph (after the last :meth:`update`).

        The proximal priors of the update iterations are not part of the problem and
        are left out; the limit factors keep their hinge rows (``hinges``), so a batch
        solve of this graph is the same problem the update solved.
        """
        if self._graph_cache is None:
            factors = self._isam.getFactorsUnsafe()
            drop = self._removed.union(self._pending_remove)
            entries = [
                (factors.at(i), kind, self._hinges.get(i))
                for i, kind in enumerate(self._types)
                if i not in drop and kind not in ("",) + SOLVER_KINDS
            ]
            entries += [
                (self._pending.at(j), kind, hinge)
                for j, (kind, hinge) in enumerate(zip(self._pending_types, self._pending_hinges))
                if kind not in SOLVER_KINDS
            ]
            self._graph_cache = active_graph(entries, self._templates)
        return self._graph_cache

    def _apply_pending(self, relinearize: bool = True) -> None:
        remove = sorted(set(self._pending_remove))
        structural = any(kind not in SOLVER_KINDS for kind in self._pending_types) or any(
            self._types[i] not in SOLVER_KINDS for i in remove
        )
        if relinearize:
            res = self._isam.update(self._pending, gtsam.Values(), remove)
        else:
            res = self._isam.update(self._pending, gtsam.Values(), remove, None, self._all_keys)
        self._removed.update(remove)
        self._register(res, self._pending_types, self._pending_hinges)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_types, self._pending_hinges, self._pending_remove = [], [], []
        if structural:
            self._changed()

    def _changed(self) -> None:
        """Forget :meth:`current_graph` and its terms (the problem's factors changed)."""
        self._graph_cache = self._problem_cache = None

    def _remove(self, indices) -> None:
        """Queue the removal of iSAM2 factors (those not removed or queued already)."""
        done = self._removed.union(self._pending_remove)
        new = [int(i) for i in indices if int(i) not in done]
        self._pending_remove.extend(new)
        if any(self._types[i] not in SOLVER_KINDS for i in new):
            self._changed()

    def _is_past(self, factor) -> bool:
        """Whether ``factor`` only concerns the trajectory before the pinned support t_k."""
        k = getattr(self, "_fixed_support", 0)
        if k <= 0:
            return False
        indices = {gtsam.Symbol(key).index() for key in factor.keys()}
        return max(indices) <= k and indices != {k}

    def _set_past(self) -> None:
        """Remove the factors of the past (``PAST_KINDS``), restoring those no longer past."""
        restore, self._past = self._past, []
        for factor, kind, hinge in restore:
            self._queue(factor, kind, hinge)  # re-filed as past when it still is
        keep = []
        for j, kind in enumerate(self._pending_types):  # queued factors that are past now
            factor = self._pending.at(j)
            if kind in PAST_KINDS and self._is_past(factor):
                self._past.append((factor, kind, self._pending_hinges[j]))
            else:
                keep.append(j)
        self._keep_pending(keep)
        graph = self._isam.getFactorsUnsafe()
        pending = set(self._pending_remove)
        for i, kind in enumerate(self._types):
            if kind not in PAST_KINDS or i in self._removed or i in pending:
                continue
            factor = graph.at(i)
            if factor is not None and self._is_past(factor):
                self._remove([i])
                self._past.append((factor, kind, self._hinges.get(i)))
                if i in self._collision_indices:
                    self._collision_indices.remove(i)

    def _queue(self, factor, kind: str, hinge: Optional[LinearHinge] = None) -> None:
        if kind in PAST_KINDS and self._is_past(factor):
            self._past.append((factor, kind, hinge))
            return
        self._pending.add(factor)
        self._pending_types.append(kind)
        self._pending_hinges.append(hinge)
        if kind not in SOLVER_KINDS:
            self._changed()

    def _drop_pending(self, kind: str) -> None:
        """Forget queued factors of one type (a newer change replaces them)."""
        self._keep_pending([i for i, k in enumerate(self._pending_types) if k != kind])

    def _keep_pending(self, keep: List[int]) -> None:
        """Keep only the queued factors ``keep`` (positions in the queue)."""
        if len(keep) == len(self._pending_types):
            return
        graph = gtsam.NonlinearFactorGraph()
        for i in keep:
            graph.add(self._pending.at(i))
        self._pending = graph
        self._pending_types = [self._pending_types[i] for i in keep]
        self._pending_hinges = [self._pending_hinges[i] for i in keep]
        self._changed()

    def _register(self, res, kinds: List[str], hinges: List[Optional[LinearHinge]]) -> None:
        indices = list(res.getNewFactorsIndices())
        for index, kind, hinge in zip(indices, kinds, hinges):
            while len(self._types) <= index:
                self._types.append("")
            self._types[index] = kind
            if hinge is not None:
                self._hinges[index] = hinge
            if kind == "goal":
                self._goal_indices.append(index)
            elif kind == "fixed_state":
                self._fixed_index = index
            elif kind == "collision":
                self._collision_indices.append(index)
            elif kind == "proximal":
                self._prox_indices.append(index)
