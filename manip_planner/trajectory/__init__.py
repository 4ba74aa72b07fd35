"""Trajectories: the GP prior and interpolation, the continuous trajectory, limits over time."""
