"""manip_planner: singularity-aware Gaussian-process trajectory optimization for robot arms.

The math core (robot model, manipulability, GP prior and interpolation, factors,
solvers, trajectory) lives in this package's top-level modules and imports neither
ROS, nor files, nor plotting. ROS nodes live in :mod:`manip_planner.ros`, the
command-line tools and plots in :mod:`manip_planner.cli`.
"""

__version__ = "0.1.0"
