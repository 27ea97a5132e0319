"""The view: a run of the humanoid's two arms in the browser (needs pyclik[view]).

BrowserView serves a 3-D view of the arms (joints coloured near a limit, desired and actual
tool paths, a time slider) on a local port, every asset from the installed package. By
default this saves a screenshot of the page as headless Chromium draws it (needs the
playwright package and Debian's chromium); ``--serve S`` serves it S seconds for your
browser instead.

    python view.py [OUT] [--serve SECONDS]    # writes OUT/view.png
"""

import argparse
import time
from pathlib import Path

from pyclik import ClikController, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.view.browser import BrowserView
from pyclik.view.scene import ArmTrack
from pyclik.view.screenshot import screenshot


def main() -> None:
    """Simulate both arms, show them, save the screenshot or serve a while."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the screenshot")
    parser.add_argument("--serve", type=float, metavar="S", help="serve S seconds, no screenshot")
    args = parser.parse_args()
    out = Path(args.out)

    tracks = []
    for side in ("right", "left"):
        arm = humanoid_arm(side)
        trajectory = ellipse_trajectory(duration=4.0, side=side)
        run = simulate(ClikController(arm, gains=GAINS_KP2), trajectory, label=side)
        tracks.append(ArmTrack.from_run(arm, run))
    view = BrowserView({track.name: track.chain for track in tracks}, port=0)
    try:
        view.show(tracks)
        view.time_slider.value = 2.0
        if args.serve is not None:
            print(f"View at {view.url} for {args.serve:g} s", flush=True)
            time.sleep(args.serve)
        else:
            out.mkdir(parents=True, exist_ok=True)
            screenshot(view.url, out / "view.png")
            print(f"Wrote {out / 'view.png'}: both arms at t = 2 s, drawn by Chromium")
    finally:
        view.close()


if __name__ == "__main__":
    main()
