"""Tests of pyclik._jit: every kernel is cached, so only the first process compiles."""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import numba

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "pyclik"

# In a fresh process: every compiled entry point the demo, the CLI and the tests call, with
# the argument types they call it with, then each dispatcher's cache hits and misses.
USE_EVERY_KERNEL = """
import json, sys
import numba
import numpy as np
from pathlib import Path
from pyclik.control import compiled, compiled_sns
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.objectives import Manipulability
from pyclik.paper import ellipse_trajectory, tradeoff
from pyclik.paper.humanoid import humanoid_arm
from pyclik.sim import batch
from pyclik.sim.batch import simulate_batch
from pyclik.sim.plants import FirstOrderServoPlant
from pyclik.sim.stream import simulate_to_csv

arm = humanoid_arm("right")
limited = arm.with_limits(velocity_limits=[0.5] * 7)
trajectory = ellipse_trajectory(duration=0.2)
controllers = [
    ClikController(arm, solver="pinv"),
    ClikController(arm, objectives=[Manipulability(1.0)]),
    ClikController(limited, solver="sns"),
]
q = np.full(7, 0.1)
for controller in controllers:
    CompiledController(controller).step(q, trajectory.sample(0.1), q.copy(), 0.01, np.zeros(7))
    simulate_to_csv(controller, trajectory, Path(sys.argv[1]))
simulate_batch(controllers, trajectory)
run = simulate_batch(controllers, trajectory, plants=FirstOrderServoPlant(30.0), record=True)
tradeoff.tradeoff_floor(limited, run.run(0), np.array([0.2, 0.8]))
stats = {}
for module in (compiled, compiled_sns, batch, tradeoff):
    for name, value in vars(module).items():
        if isinstance(value, numba.core.registry.CPUDispatcher) and value.signatures:
            s = value.stats
            stats[name] = [sum(s.cache_hits.values()), sum(s.cache_misses.values())]
print(json.dumps(stats))
"""


def kernel_modules() -> list[str]:
    """The pyclik modules that compile kernels with pyclik._jit."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module == "pyclik._jit":
                parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
                found.append(".".join(parts))
                break
    return found


def test_every_kernel_is_cached() -> None:
    dispatchers = {
        f"{module}.{name}": value
        for module in kernel_modules()
        for name, value in vars(importlib.import_module(module)).items()
        if isinstance(value, numba.core.registry.CPUDispatcher)
    }
    assert len(dispatchers) > 50  # every helper of the compiled step is one
    # numba reports no cache path for a function compiled without cache=True.
    uncached = [name for name, jit in dispatchers.items() if jit.stats.cache_path is None]
    assert uncached == []


def test_a_later_process_compiles_nothing(tmp_path: Path) -> None:
    def use_every_kernel() -> dict[str, list[int]]:
        done = subprocess.run(
            [sys.executable, "-c", USE_EVERY_KERNEL, str(tmp_path / "run.csv")],
            capture_output=True,
            text=True,
            check=True,
            timeout=1800,
        )
        stats: dict[str, list[int]] = json.loads(done.stdout.splitlines()[-1])
        return stats

    use_every_kernel()  # compiles what the cache lacks (nothing after a first test run)
    later = use_every_kernel()
    entry_points = {"packed_clik_step", "packed_hard_step", "run_steps", "_jacobians"}
    assert entry_points | {"_pose_errors"} <= set(later)
    compiled = {name: misses for name, (_, misses) in later.items() if misses}
    assert compiled == {}
    assert all(later[name][0] >= 1 for name in entry_points)
