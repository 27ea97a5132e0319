# The humanoid upper body of the paper, Table I (modified DH, Craig's convention).
# Right arm: joints 1-7 (d1 = +l1); left arm: joints 8-14 (d8 = -l1).
# Link lengths per docs/paper.md: l1 = 0.325, l2 = 0.244, l3 = 0.236, l4 = 0.150 [m]
# (l3 + l4 = 0.386 is fixed by P_i; the split is a default).
#
# Joint limits: the paper prints none, apart from the test range [0, 0.05] rad of θ1 in one
# experiment (Set 2, which builds its arm in code with that range). The limits below are a
# choice, not the paper's: ±2.9 rad and 2 rad/s, the same for every joint, values typical
# of 7-DOF arms (the widest joints of the Franka Panda and the KUKA LBR iiwa span about
# ±2.9 rad; their joints turn at about 1.5 to 2.6 rad/s). The ROS nodes use them by default;
# the paper's experiments (pyclik reproduce) and `builtin: humanoid` models build the arm
# in code, without them.
chains:
  right_arm:
    convention: modified
    joints:
      - {name: joint1, a: 0, alpha: pi/2, d: 0.325, theta_offset: pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint2, a: 0, alpha: pi/2, d: 0, theta_offset: -pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint3, a: 0, alpha: pi/2, d: 0.244, theta_offset: pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint4, a: 0, alpha: -pi/2, d: 0, theta_offset: -pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint5, a: 0, alpha: -pi/2, d: 0.236, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint6, a: 0, alpha: pi/2, d: 0, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint7, a: 0, alpha: -pi/2, d: 0.150, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
  left_arm:
    convention: modified
    joints:
      - {name: joint8, a: 0, alpha: pi/2, d: -0.325, theta_offset: pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint9, a: 0, alpha: pi/2, d: 0, theta_offset: -pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint10, a: 0, alpha: pi/2, d: 0.244, theta_offset: pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint11, a: 0, alpha: -pi/2, d: 0, theta_offset: -pi/2,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint12, a: 0, alpha: -pi/2, d: 0.236, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint13, a: 0, alpha: pi/2, d: 0, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
      - {name: joint14, a: 0, alpha: -pi/2, d: 0.150, theta_offset: 0,
         lower: -2.9, upper: 2.9, velocity_limit: 2}
