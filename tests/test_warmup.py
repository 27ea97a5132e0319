"""``pyclik warmup``: after it, a process that does what a new user does first compiles nothing."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pyclik.warmup import KERNEL_MODULES
from test_jit import kernel_modules

# A new user's first calls, through the front ends, then every kernel's compilations (cache
# misses) in this process, by dispatcher.
FIRST_CALLS = """
import json, sys
import numba
import numpy as np
from importlib import import_module
from pathlib import Path
from pyclik import humanoid_arm, simulate_batch, solve_ik_batch, ClikController, forward_kinematics
from pyclik.cli import main
from pyclik.paper import ellipse_trajectory
from pyclik.paper.humanoid import humanoid_tree

out = Path(sys.argv[1])
modules = sys.argv[2].split(",")
# --keep-going: a short run on the ellipse may end degraded (exit 1); what counts is that it
# runs without compiling.
calls = [
    ["simulate", "--keep-going", "--duration", "1", "--out", str(out / "dls")],
    ["simulate", "--keep-going", "--duration", "1", "--solver", "pinv", "--out", str(out / "pinv")],
    ["simulate", "--keep-going", "--duration", "1", "--solver", "sns", "--limit", "joint1=0:0.05",
     "--velocity-limit", "1", "--out", str(out / "sns")],
    ["simulate", "--keep-going", "--duration", "1", "--solver", "qp", "--limit", "joint1=0:0.05",
     "--velocity-limit", "1", "--priority", "position,orientation", "--out", str(out / "qp")],
    ["simulate", "--keep-going", "--duration", "1", "--plant", "mujoco", "--solver", "sns",
     "--out", str(out / "twin")],
    ["ik", "--position", "0.3", "-0.4", "-0.1", "--rpy", "0", "1.57", "0"],
    ["reproduce", "--no-sweep", "--no-animation", "--duration", "2", "--out", str(out / "rep")],
]
for argv in calls:
    assert main(argv) == 0, argv
arm = humanoid_arm("right")
target = forward_kinematics(arm, np.full(7, 0.1)).matrix
solve_ik_batch(arm, np.array([target] * 3))
controllers = [ClikController(arm), ClikController(arm, solver="pinv")]
simulate_batch(controllers, ellipse_trajectory(0.1), record=True, kernel_min_runs=1)
tree = humanoid_tree()
tree.frame_jacobian(tree.neutral(), "right_tool")
from pyclik.paper.dual_arm import box_stack, dual_arm_tree
from pyclik.sim.stack_run import simulate_stack
for solver in ("sns", "qp"):
    simulate_stack(box_stack(dual_arm_tree(), ellipse_trajectory(0.2)), solver=solver)
compiled = {}
for module in modules:
    for name, value in vars(import_module(module)).items():
        if isinstance(value, numba.core.registry.CPUDispatcher):
            misses = sum(value.stats.cache_misses.values())
            if misses:
                compiled[f"{module}.{name}"] = misses
print(json.dumps(compiled))
"""


def test_the_warmup_names_every_module_with_kernels() -> None:
    assert sorted(KERNEL_MODULES) == sorted(kernel_modules())


@pytest.mark.heavy
def test_after_warmup_a_new_process_compiles_nothing(tmp_path: Path) -> None:
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def pyclik(*args: str) -> str:
        done = subprocess.run(
            [sys.executable, "-m", "pyclik", *args],
            env=env,
            capture_output=True,
            text=True,
            timeout=1800,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        return done.stdout

    first = pyclik("warmup")
    assert "numba cache: " + str(tmp_path / "cache") in first
    assert re.search(r"physics twin servos +\d+ compiled", first), first
    assert compiled_count(first) > 0  # a fresh cache: it had to compile
    done = subprocess.run(
        [sys.executable, "-c", FIRST_CALLS, str(tmp_path), ",".join(KERNEL_MODULES)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == {}
    assert compiled_count(pyclik("warmup")) == 0


def compiled_count(output: str) -> int:
    """The kernels ``pyclik warmup`` says it compiled."""
    found = re.search(r"Done in [\d.]+ s: (\d+) kernels compiled", output)
    assert found, output
    return int(found.group(1))
