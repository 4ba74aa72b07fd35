"""manip_planner: singularity-aware Gaussian-process trajectory optimization for robot arms.

The math core imports neither ROS, nor files, nor plotting: :mod:`~manip_planner.kinematics`
(robot model, limits, frames, manipulability, IK), :mod:`~manip_planner.collision`
(obstacles, capsules, distances, self-collision), :mod:`~manip_planner.trajectory` (GP prior
and interpolation, the continuous trajectory, limit checks), :mod:`~manip_planner.factors`,
:mod:`~manip_planner.solvers` (graph, batch and iSAM2 solvers, attempts) and the facade
:class:`~manip_planner.planner.Planner`. ROS nodes live in :mod:`manip_planner.ros`, the
command-line tools and plots in :mod:`manip_planner.cli`.
"""

__version__ = "0.1.0"
