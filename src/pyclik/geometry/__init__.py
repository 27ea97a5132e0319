"""Geometry: rotations in SO(3) (exponential, logarithm, errors, Euler angles).

The lowest layer: nothing here knows of robots, trajectories or controllers.
"""
