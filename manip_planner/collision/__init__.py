"""Collision: obstacles, the arm's capsules and exact distances, self-collision."""
