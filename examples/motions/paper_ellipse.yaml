# The paper's task (Table II, Section III) as a motion file: the right arm runs the ellipse
# in the Y-Z plane at x = 0.386 m once in T = 10 s with s = t/T, while the tool turns from
# R_i to R_f along the geodesic. Centre, semi-axes and first axis are the defaults of an
# ellipse segment (pyclik.paper, with docs/paper.md's h = -0.405 m).
description: the paper's ellipse, right arm, 10 s
right:
  start:                      # P_i and R_i: the tool pose at q = 0
    position: [0.386, -0.325, -0.244]
    rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
  segments:
    - path: ellipse
      center: [0.386, -0.405, -0.244]
      semi_axes: [0.08, 0.05]
      first_axis: [0, 1, 0]
      goal:
        rotation: [[0, -0.174, 0.985], [0, 0.985, 0.174], [-1, 0, 0]]   # R_f, printed
      timing: linear
      duration: 10
