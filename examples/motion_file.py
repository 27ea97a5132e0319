"""A motion file: both arms of the humanoid run motions/dual_arm.yaml, as the ROS node would.

A motion file gives each arm a start (here ``current``: where the tool is) and segments:
lines, circles, ellipses and waypoints, each with its timing. load_motion checks the file
(every error names its line), build() turns an arm's part into a trajectory from the
tool's pose, and simulate() runs it.

    python motion_file.py [OUT] [--motion FILE]   # writes OUT/motion_file.png
"""

import argparse
from pathlib import Path

from pyclik import ClikController, forward_kinematics, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, SIDES, motion_path_defaults
from pyclik.plotting import plot_solver_comparison
from pyclik.trajectory.motion import load_motion


def main() -> None:
    """Load the motion, simulate each arm, print, save one figure of both."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    default = Path(__file__).parent / "motions" / "dual_arm.yaml"
    parser.add_argument("--motion", default=str(default), help="motion file (right and left)")
    args = parser.parse_args()
    out = Path(args.out)

    motion = load_motion(Path(args.motion), defaults=motion_path_defaults())
    print(f"{args.motion}: {motion.description or '(no description)'}")
    runs = []
    for side in SIDES:
        part = motion.arms[side]
        arm = humanoid_arm(side)
        trajectory = part.build(forward_kinematics(arm, [0.0] * arm.dof))
        run = simulate(ClikController(arm, gains=GAINS_KP2), trajectory, label=side)
        runs.append(run)
        m = run.metrics()
        print(
            f"  {side}: {len(trajectory.segments)} segments over {trajectory.duration:g} s, "
            f"max position error {m.position_error_max:.3e} m"
        )
    out.mkdir(parents=True, exist_ok=True)
    figure = plot_solver_comparison(runs[0], runs[1], out / "motion_file.png", motion.description)
    print(f"Wrote {figure}")


if __name__ == "__main__":
    main()
