"""The factor graph of one problem with the bookkeeping of which factor is which (METHOD.md section 5).

:class:`TrajectoryGraph` is what :class:`~manip_planner.solvers.graph.FactorBuilder` builds
and iSAM2, gtsam's optimizers and the error reports use; :meth:`TrajectoryGraph.deferred`
creates its factors only when one of them is needed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Dict, List, Optional

import gtsam

from manip_planner.solvers.chain_lm import LinearHinge

__all__ = ["TrajectoryGraph", "FactorType"]

FactorType = str  # one of manip_planner.solvers.graph.FACTOR_TYPES


class TrajectoryGraph:
    """A factor graph plus the bookkeeping of which factor is which.

    Attributes
    ----------
    graph : gtsam.NonlinearFactorGraph
    types : list of str
        ``types[i]`` is the factor type of ``graph.at(i)``.
    goal_indices : list of int
        Indices of the goal factor(s) in ``graph``.
    hinges : list of LinearHinge
        The joint-limit factors as linear hinge rows (their ``index`` in ``graph``),
        which the batch solver evaluates exactly (:mod:`manip_planner.solvers.chain_lm`).
    batched : list
        Batched evaluations of groups of factors of ``graph`` (the singularity factors
        as one :class:`~manip_planner.factors.singularity.SingularityBatch`, the obstacle
        and the self-collision hinges as one
        :class:`~manip_planner.factors.collision_batch.CollisionBatch` each), which the batch
        solver uses in their place; iSAM2 uses the gtsam factors themselves.

    Notes
    -----
    :meth:`deferred` makes a graph whose factors are created on first use (the batch
    solver works on :class:`~manip_planner.solvers.chain_terms.ChainProblem` terms and
    never needs them; iSAM2, gtsam's optimizers and error reports do).
    """

    def __init__(self):
        self._graph = gtsam.NonlinearFactorGraph()
        self._types: List[FactorType] = []
        self._goal_indices: List[int] = []
        self._hinges: List[LinearHinge] = []
        self._batched: list = []
        self._build: Optional[Callable[[], TrajectoryGraph]] = None

    @classmethod
    def deferred(cls, build: Callable[[], TrajectoryGraph]) -> TrajectoryGraph:
        """A graph that is ``build()`` (called once, on first access of any attribute)."""
        tg = cls()
        tg._build = build
        return tg

    @property
    def is_built(self) -> bool:
        """False while a :meth:`deferred` graph has not been created yet."""
        return self._build is None

    def _ensure(self) -> None:
        if self._build is not None:
            build, self._build = self._build, None
            other = build()
            self._graph, self._types, self._goal_indices = other.graph, other.types, other.goal_indices
            self._hinges, self._batched = other.hinges, other.batched

    @property
    def graph(self) -> gtsam.NonlinearFactorGraph:
        self._ensure()
        return self._graph

    @property
    def types(self) -> List[FactorType]:
        self._ensure()
        return self._types

    @property
    def goal_indices(self) -> List[int]:
        self._ensure()
        return self._goal_indices

    @property
    def hinges(self) -> List[LinearHinge]:
        self._ensure()
        return self._hinges

    @property
    def batched(self) -> list:
        self._ensure()
        return self._batched

    @batched.setter
    def batched(self, value) -> None:
        self._ensure()
        self._batched = list(value)

    def add(self, factor, kind: FactorType, hinge: Optional[LinearHinge] = None) -> int:
        """Append ``factor`` of type ``kind``; returns its index.

        ``hinge`` describes the factor as linear hinge rows (its ``index`` is replaced
        by the factor's index here).
        """
        self._ensure()
        self._graph.add(factor)
        self._types.append(kind)
        index = len(self._types) - 1
        if hinge is not None:
            self._hinges.append(replace(hinge, index=index))
        return index

    def error_by_type(self, values: gtsam.Values) -> Dict[str, float]:
        """Graph error 0.5 * ||whitened residual||^2 summed per factor type."""
        out: Dict[str, float] = {}
        for i, kind in enumerate(self.types):
            factor = self.graph.at(i)
            if factor is None:
                continue
            out[kind] = out.get(kind, 0.0) + float(factor.error(values))
        return out
