"""Batch simulation: the paper's ellipse under 200 position gains at once, in compiled code.

simulate_batch runs every controller of a list in one compiled loop (over the CPU
cores for large batches) and gives each run's metrics; here the largest position error
against the gain K_p, with the paper's K_p1 and K_p2 marked.

    python batch_simulation.py [OUT]    # writes OUT/batch_simulation.png
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pyclik import ClikController, humanoid_arm, simulate_batch
from pyclik.paper import GAINS_KP1, GAINS_KP2, ellipse_trajectory


def main() -> None:
    """Run the batch, print the best gain, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    arm = humanoid_arm("right")
    gains = np.geomspace(0.5, 200.0, 200)
    controllers = [ClikController(arm, gains=gain) for gain in gains]
    started = time.perf_counter()
    batch = simulate_batch(controllers, ellipse_trajectory(duration=10.0))
    elapsed = time.perf_counter() - started

    errors = batch.metrics.position_error_max
    best = int(np.argmin(errors))
    print(f"{len(controllers)} runs of 10 s at 100 Hz in {elapsed:.2f} s")
    print(f"  smallest max position error {errors[best]:.3e} m at K_p = {gains[best]:.3g} 1/s")
    print(f"  at K_p = 1 1/s: {errors[np.argmin(abs(gains - 1.0))]:.3e} m")

    figure, axis = plt.subplots(figsize=(7, 4), layout="constrained")
    axis.loglog(gains, errors)
    for name, paper in (("K_p1", GAINS_KP1), ("K_p2", GAINS_KP2)):
        axis.axvline(paper[0], linestyle=":", color="grey")
        axis.annotate(name, (paper[0], errors.max()), rotation=90, va="top")
    axis.set_xlabel("K_p (position and orientation) [1/s]")
    axis.set_ylabel("max position error [m]")
    axis.set_title("The paper's ellipse, one run per gain")
    out.mkdir(parents=True, exist_ok=True)
    figure.savefig(out / "batch_simulation.png", dpi=100)
    print(f"Wrote {out / 'batch_simulation.png'}")


if __name__ == "__main__":
    main()
