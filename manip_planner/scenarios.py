"""The paper's UR10 experiments (METHOD.md section 7) as data.

Both scenarios start from a configuration in which the elbow is straight and the
wrist nearly singular (lambda ~ 2e-7 with the full 6 x 6 Jacobian, lambda_max ~ 0.35),
so that the straight-line initialization is nearly singular throughout, and reach a
Cartesian goal position about 1.2 m away. Positions are in the UR10's ``base_link``
frame (example-robot-data URDF), rad and m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Tuple

import numpy as np

from manip_planner.collision.obstacles import Box

__all__ = [
    "Scenario",
    "UNCONSTRAINED",
    "TABLE",
    "SINGULAR_FAR",
    "SCENARIOS",
    "BENCH_SCENARIOS",
    "START_CONTACT_APART",
    "START_CONTACT_TOUCHING",
]


@dataclass(frozen=True)
class Scenario:
    """A named planning problem.

    Attributes
    ----------
    name : str
    start_q : tuple of float
        Start configuration, rad (UR10 joint order).
    goal_position : tuple of float
        Goal of the tool origin in ``base_link``, m.
    obstacles : tuple
        Obstacles in ``base_link``.
    config : dict
        PlannerConfig overrides of the scenario (the paper's Sigma_S and Q_c).
    """

    name: str
    start_q: Tuple[float, ...]
    goal_position: Tuple[float, ...]
    obstacles: Tuple = ()
    config: Dict[str, float] = field(default_factory=dict)

    @property
    def start(self) -> np.ndarray:
        """Start configuration as an array, shape (6,), rad."""
        return np.array(self.start_q, dtype=float)

    @property
    def goal(self) -> np.ndarray:
        """Goal position as an array, shape (3,), m."""
        return np.array(self.goal_position, dtype=float)


#: Elbow straight, wrist nearly singular: lambda(start) ~ 1.8e-7.
UR10_SINGULAR_START = (0.0, -1.2, 0.001, -1.2, 0.001, 0.0)
#: About 1.27 m from the start's tool position (0.508, 0.256, 1.316).
UR10_GOAL = (1.035, 0.595, 0.212)

UNCONSTRAINED = Scenario(
    name="unconstrained",
    start_q=UR10_SINGULAR_START,
    goal_position=UR10_GOAL,
    config={"sigma_singularity": 1e-2, "qc": 1e3},
)

#: A 0.6 x 0.6 x 0.05 m table top at 0.5 m height that the straight-line
#: initialization passes through (its arm shapes penetrate it by up to 0.10 m).
TABLE = Scenario(
    name="table",
    start_q=UR10_SINGULAR_START,
    goal_position=UR10_GOAL,
    obstacles=(Box(center=(0.8, -0.1, 0.5), size=(0.6, 0.6, 0.05), name="table_top"),),
    config={"sigma_singularity": 0.1, "qc": 1e3, "sigma_obstacle": float(np.sqrt(1e-3))},
)

#: A harder singular start for the benchmarks (not one of the paper's experiments): elbow
#: straight and wrist singular (both at 5e-4 rad, lambda(start) ~ 2.5e-8), other joints away
#: from the paper's start, goal 1.38 m from the start's tool position (0.375, 0.087, 1.371).
SINGULAR_FAR = Scenario(
    name="singular_far",
    start_q=(-0.5, -1.4, 0.0005, -0.9, 0.0005, 1.0),
    goal_position=(0.9, -0.6, 0.3),
    config={"sigma_singularity": 1e-2, "qc": 1e3},
)

#: The paper's experiments.
SCENARIOS = {s.name: s for s in (UNCONSTRAINED, TABLE)}
#: What ``manip-plan bench`` times: the paper's experiments and the harder singular start.
BENCH_SCENARIOS = {s.name: s for s in (UNCONSTRAINED, SINGULAR_FAR, TABLE)}

#: Starts whose self-collision capsules overlap (METHOD.md section 26), two UR10 starts of
#: ``manip-plan random --seed 0``. Apart: the forearm and wrist_2 capsules overlap by 5.5 mm
#: while their meshes are 11.2 mm apart, so the start is planned.
START_CONTACT_APART = Scenario(
    name="start_contact_apart",
    start_q=(
        -0.44377702214662884,
        -2.2822584591202926,
        0.9957185181103152,
        1.5705182953814445,
        -2.1115105837343426,
        1.1894178921033083,
    ),
    goal_position=(-0.5031836174144823, 0.7710199233599141, 0.3877398517205932),
)
#: Touching: the forearm and wrist_3 capsules overlap by 10 mm and their meshes touch, so the
#: start is refused (same goal).
START_CONTACT_TOUCHING = Scenario(
    name="start_contact_touching",
    start_q=(
        1.912533706201752,
        -1.6259933934399624,
        -0.3639802347220261,
        0.9938497447921478,
        3.013572132267023,
        1.9655664484867819,
    ),
    goal_position=START_CONTACT_APART.goal_position,
)
