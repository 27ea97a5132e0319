"""A URDF arm on a waypoint path, inside its position and velocity limits (needs pyclik[urdf]).

The arm is pyclik_arm.urdf beside this file (7 joints, no meshes); point ``--urdf`` at
your own robot with ``--base`` and ``--tip``. The tool starts at its pose at mid-limits
and goes through the corners of a square 10 cm wide, reaching each at its time, under the
SNS solver, which keeps every joint inside the URDF's limits.

    python urdf_waypoints.py [OUT] [--urdf FILE --base LINK --tip LINK]
"""

import argparse
from pathlib import Path

import numpy as np

from pyclik import (
    ClikController,
    SerialChain,
    forward_kinematics,
    plot_run,
    simulate,
    waypoint_trajectory,
)


def main() -> None:
    """Build the chain and the path, simulate, print, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    parser.add_argument("--urdf", default=str(Path(__file__).with_name("pyclik_arm.urdf")))
    parser.add_argument("--base", default="base_link", help="the chain's base link")
    parser.add_argument("--tip", default="tool", help="the chain's tip link (the tool)")
    args = parser.parse_args()
    out = Path(args.out)

    arm = SerialChain.from_urdf(args.urdf, base=args.base, tip=args.tip, name=Path(args.urdf).stem)
    q0 = (arm.lower + arm.upper) / 2.0
    tool = forward_kinematics(arm, q0)
    # The corners of a square in the base's y-z plane, the first one 10 cm to the side.
    corners = tool.position + 0.1 * np.array([[0, 1, 0], [0, 1, 1], [0, 0, 1], [0, 0, 0]])
    trajectory = waypoint_trajectory(
        tool.position, corners, tool.rotation, times=[2.0, 4.0, 6.0, 8.0]
    )
    controller = ClikController(arm, solver="sns", priorities=["position", "orientation"])
    run = simulate(controller, trajectory, q0, label="square")

    m = run.metrics()
    for t, corner in zip([2.0, 4.0, 6.0, 8.0], corners, strict=True):
        k = int(np.searchsorted(run.time, t))
        miss = np.linalg.norm(run.actual_positions[k] - corner)
        print(f"  t = {t:g} s: {miss * 1e6:.3f} µm from corner {np.round(corner, 3).tolist()}")
    print(
        f"{arm.name}: max position error {m.position_error_max:.3e} m, max |θ̇| "
        f"{m.max_joint_speed:.3f} rad/s, {m.limit_violation_samples} samples past a limit"
    )
    out.mkdir(parents=True, exist_ok=True)
    print(f"Wrote {plot_run(run, out / 'urdf_waypoints.png', title=f'{arm.name}: waypoints')}")


if __name__ == "__main__":
    main()
