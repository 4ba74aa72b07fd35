"""Factors of the trajectory factor graph (METHOD.md section 5).

Linear factors (:mod:`.linear`) are pre-whitened ``gtsam.JacobianFactor``s wrapped in
``gtsam.LinearContainerFactor``; the nonlinear ones are ``gtsam.CustomFactor``s whose
Python error functions take their measurements bound with ``functools.partial``.
Every state value is ``x_i = [q_i; qd_i]``, a numpy vector of shape (2n,), rad and
rad/s, under the key ``gtsam.symbol('x', i)``.

| factor | keys | residual | module |
|---|---|---|---|
| GP prior | x_i, x_j | Phi x_i - x_j (cov Q) | :mod:`.linear` |
| state prior | x_k | x_k - x | :mod:`.linear` |
| end at rest | x_N | qd_N | :mod:`.linear` |
| singularity | x_i / (x_i, x_j) interpolated | ln(lambda_max / lambda(q)) | :mod:`.singularity` |
| goal | x_N | p_tool - p_goal (and log(R_goal^T R_tool)) | :mod:`.goal` |
| joint limits | x_i / (x_i, x_j) interpolated | hinge outside [lo, hi] | :mod:`.limits` |
| collision | x_i / (x_i, x_j) interpolated | max(0, eps - d) | :mod:`.collision` |
| collision, batched | all of a trajectory | the same, one kernel call | :mod:`.collision_batch` |
"""

from manip_planner.factors.collision import collision_factor, interpolated_collision_factor
from manip_planner.factors.goal import goal_pose_factor, goal_position_factor
from manip_planner.factors.limits import interpolated_limit_factor, limit_factor
from manip_planner.factors.linear import (
    end_velocity_factor,
    gp_prior_factor,
    linear_container_factor,
    state_prior_factor,
)
from manip_planner.factors.singularity import interpolated_singularity_factor, singularity_factor

__all__ = [
    "gp_prior_factor",
    "state_prior_factor",
    "end_velocity_factor",
    "linear_container_factor",
    "singularity_factor",
    "interpolated_singularity_factor",
    "goal_position_factor",
    "goal_pose_factor",
    "limit_factor",
    "interpolated_limit_factor",
    "collision_factor",
    "interpolated_collision_factor",
]
