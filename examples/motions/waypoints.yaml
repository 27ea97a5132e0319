# A short motion for examples/ros_nodes.py: the right arm goes from where it is through
# three waypoints 3 cm apart, reaching each at its time, and turns back along a line.
description: right arm, three waypoints then back
right:
  start: current
  segments:
    - path: waypoints
      points: [[0.386, -0.295, -0.244], [0.386, -0.295, -0.214], [0.386, -0.325, -0.214]]
      times: [1.0, 2.0, 3.0]          # [s] from the segment's start
    - path: line
      goal: {position: [0.386, -0.325, -0.244]}
      timing: quintic
      duration: 1.5
