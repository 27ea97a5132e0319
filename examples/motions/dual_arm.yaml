# A dual-arm task: both arms start where they are, move 4 cm forward (+x) with a quintic
# time scaling, then the right arm draws a 3 cm circle in the Y-Z plane through its start
# while the left arm goes back along two waypoints.
description: both arms forward, then a circle (right) and waypoints (left)
right:
  start: current
  segments:
    - path: line
      goal: {position: [0.346, -0.325, -0.244]}
      timing: quintic
      duration: 3
    - path: circle
      radius: 0.03
      first_axis: [0, 1, 0]
      second_axis: [0, 0, 1]
      timing: quintic
      duration: 5
left:
  start: current
  segments:
    - path: line
      goal: {position: [0.346, 0.325, -0.244]}
      timing: quintic
      duration: 3
    - path: waypoints
      points: [[0.36, 0.30, -0.23], [0.386, 0.325, -0.244]]
      goal: {rpy: [0, 1.5707963267948966, 0]}
      timing: quintic
      duration: 5
