"""The paper's dual-arm task: the humanoid carries a box with both hands.

The box's frame (held at the right hand) follows the paper's ellipse with its rotation,
the left hand holds its pose relative to the box, and the joint limits are hard (SNS on
both arms' 14 joints in one compiled solve). Prints how well the hands' relative pose is
held (the goal: within 0.1 mm and 1 mrad) and how the box tracks beside what one arm
achieves today on the same ellipse, and saves a figure.

Run: ``python examples/dual_arm_box.py [--out dual_arm_box.png]``. The same task is the
simulation file ``pyclik/data/dual_arm_box.yaml`` (``pyclik simulate --config``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pyclik.paper import ellipse_trajectory
from pyclik.paper.dual_arm import HELD_ANGLE, HELD_DISTANCE, carry_box, plot_carried_box
from pyclik.paper.runs import HARD_POSE, ExperimentSettings, hard_runs, simulate_specs


def main() -> None:
    """Run both, print the numbers side by side, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("dual_arm_box.png"), help="figure")
    out = parser.parse_args().out

    settings = ExperimentSettings()
    result = carry_box(settings.dimensions, settings.duration, settings.timing, settings.rate_hz)
    one_arm_spec = [spec for spec in hard_runs(settings) if spec.key == HARD_POSE]
    one_arm = simulate_specs(one_arm_spec, ellipse_trajectory(), settings.rate_hz)[HARD_POSE]
    single = one_arm.metrics()

    held = "held" if result.grip_held else "NOT held"
    print(
        f"hands' relative pose: max {result.grip_distance_max * 1e3:.4f} mm, "
        f"{result.grip_angle_max * 1e3:.4f} mrad ({held}: goal "
        f"{HELD_DISTANCE * 1e3:g} mm, {HELD_ANGLE * 1e3:g} mrad)"
    )
    print(
        f"box on the ellipse:   max {result.box_distance_max * 1e3:.3f} mm, "
        f"{result.box_angle_max * 1e3:.3f} mrad"
    )
    print(
        f"one arm, same task:   max {single.position_distance_max * 1e3:.3f} mm, "
        f"{single.angle_error_max * 1e3:.3f} mrad ({one_arm.label})"
    )
    verdict = result.run.verdict
    print(f"verdict: {verdict.verdict}" + "".join(f"\n  {reason}" for reason in verdict.reasons))
    print(f"Wrote {plot_carried_box(result, one_arm, out)}")


if __name__ == "__main__":
    main()
