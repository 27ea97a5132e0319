"""Quick start: the paper's humanoid arm tracks its ellipse, and a figure of the run.

The right arm of the paper's humanoid (7 joints, Table I) follows the ellipse of Table II
for 10 s under closed-loop inverse kinematics: damped least squares with the paper's
gains K_p2, at 100 Hz on an ideal plant.

    python quickstart.py [OUT]      # writes OUT/quickstart.png (OUT: default .)
"""

import argparse
from pathlib import Path

from pyclik import ClikController, humanoid_arm, plot_run, simulate
from pyclik.paper import GAINS_KP2, ellipse_trajectory


def main() -> None:
    """Simulate, print the metrics, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    arm = humanoid_arm("right")
    controller = ClikController(arm, solver="dls", gains=GAINS_KP2, damping_sq=1e-3)
    run = simulate(controller, ellipse_trajectory(duration=10.0), rate_hz=100.0)

    metrics = run.metrics()
    print(f"{arm.name}: {run.time.shape[0]} samples over {run.time[-1]:g} s")
    print(f"  max position error {metrics.position_error_max:.3e} m")
    print(f"  max angle error    {metrics.angle_error_max:.3e} rad")
    print(f"  max joint speed    {metrics.max_joint_speed:.3f} rad/s")
    out.mkdir(parents=True, exist_ok=True)
    print(f"Wrote {plot_run(run, out / 'quickstart.png', title='Quick start: the ellipse')}")


if __name__ == "__main__":
    main()
