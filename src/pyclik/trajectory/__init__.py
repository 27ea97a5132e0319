"""Task-space trajectories: time scalings, paths, pose trajectories and motion files.

Built on :mod:`pyclik.geometry` and :mod:`pyclik.robot`; knows nothing of controllers.
"""
