# The humanoid upper body of the paper, Table I (modified DH, Craig's convention).
# Right arm: joints 1-7 (d1 = +l1); left arm: joints 8-14 (d8 = -l1).
# Link lengths per READING.md: l1 = 0.325, l2 = 0.244, l3 = 0.236, l4 = 0.150 [m]
# (l3 + l4 = 0.386 is fixed by P_i; the split is a default). No joint limits are printed.
chains:
  right_arm:
    convention: modified
    joints:
      - {name: joint1, a: 0, alpha: pi/2, d: 0.325, theta_offset: pi/2}
      - {name: joint2, a: 0, alpha: pi/2, d: 0, theta_offset: -pi/2}
      - {name: joint3, a: 0, alpha: pi/2, d: 0.244, theta_offset: pi/2}
      - {name: joint4, a: 0, alpha: -pi/2, d: 0, theta_offset: -pi/2}
      - {name: joint5, a: 0, alpha: -pi/2, d: 0.236, theta_offset: 0}
      - {name: joint6, a: 0, alpha: pi/2, d: 0, theta_offset: 0}
      - {name: joint7, a: 0, alpha: -pi/2, d: 0.150, theta_offset: 0}
  left_arm:
    convention: modified
    joints:
      - {name: joint8, a: 0, alpha: pi/2, d: -0.325, theta_offset: pi/2}
      - {name: joint9, a: 0, alpha: pi/2, d: 0, theta_offset: -pi/2}
      - {name: joint10, a: 0, alpha: pi/2, d: 0.244, theta_offset: pi/2}
      - {name: joint11, a: 0, alpha: -pi/2, d: 0, theta_offset: -pi/2}
      - {name: joint12, a: 0, alpha: -pi/2, d: 0.236, theta_offset: 0}
      - {name: joint13, a: 0, alpha: pi/2, d: 0, theta_offset: 0}
      - {name: joint14, a: 0, alpha: -pi/2, d: 0.150, theta_offset: 0}
