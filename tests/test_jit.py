"""Tests of pyclik._jit: every kernel is cached, so only the first process compiles."""

from __future__ import annotations

import ast
import importlib
import json
import os
import random
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest

from helpers import in_mount_namespace
from pyclik._jit import packed_view
from pyclik.typing import FloatArray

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


# The smallest command that runs a compiled kernel (one, _ik_kernel; 8 s to compile cold).
IK = [sys.executable, "-m", "pyclik.cli", "ik", "--position", "0.3", "-0.4", "-0.1"]
IK += ["--rpy", "0", "1.57", "0"]
# What makes numba cache elsewhere than beside the sources.
CACHE_VARIABLES = ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")


def run(command: Sequence[str], **env: str) -> subprocess.CompletedProcess[str]:
    """``command`` in a fresh process with ``env`` added to (or, as "", removed from) ours."""
    environment = {**os.environ, **env}
    environment = {name: value for name, value in environment.items() if value}
    return subprocess.run(
        command, capture_output=True, text=True, env=environment, timeout=1800, check=False
    )


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A numba cache folder that holds ``pyclik ik``'s kernel, and what the command prints."""
    folder = tmp_path_factory.mktemp("numba-cache")
    done = run(IK, NUMBA_CACHE_DIR=str(folder))
    assert done.returncode == 0, done.stderr
    return folder, done.stdout


DAMAGES: dict[str, tuple[str, Callable[[bytes], bytes]]] = {
    "empty index": ("nbi", lambda data: b""),
    "random index": ("nbi", lambda data: random.Random(0).randbytes(len(data))),
    "truncated data": ("1.nbc", lambda data: data[: len(data) // 2]),
}


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_cache_file_is_compiled_again_with_one_warning(
    damage: str, warm_cache: tuple[Path, str], tmp_path: Path
) -> None:
    cached, solved = warm_cache
    cache = tmp_path / "cache"
    shutil.copytree(cached, cache)
    suffix, spoil = DAMAGES[damage]
    [damaged] = cache.rglob(f"ik._ik_kernel-*.{suffix}")
    damaged.write_bytes(spoil(damaged.read_bytes()))
    first = run(IK, NUMBA_CACHE_DIR=str(cache))
    assert (first.returncode, first.stdout) == (0, solved), first.stderr
    [warning] = first.stderr.splitlines()
    assert warning.startswith("pyclik: warning: numba's cache of _ik_kernel")
    assert str(damaged.parent) in warning
    # The kernel compiled again replaced the damaged file: the next run loads it, silent.
    second = run(IK, NUMBA_CACHE_DIR=str(cache))
    assert (second.returncode, second.stdout, second.stderr) == (0, solved, "")


def read_only(folders: Sequence[Path], command: Sequence[str]) -> list[str]:
    """``command`` run where ``folders`` are mounted read-only (root writes past permissions)."""
    mounts = [
        f"mount --bind {folder} {folder} && mount -o remount,bind,ro {folder}"
        for folder in map(shlex.quote, map(str, folders))
    ]
    return in_mount_namespace(" && ".join([*mounts, f"exec {shlex.join(command)}"]))


def test_a_read_only_install_runs_uncached_with_one_warning_and_reads_its_cache(
    tmp_path: Path,
) -> None:
    # A copy of the sources, without their cache, read-only, and a read-only home.
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "pyclik", ignore=shutil.ignore_patterns("__pycache__"))
    home = tmp_path / "home"
    home.mkdir()
    env = {"PYTHONPATH": str(site), "HOME": str(home)} | dict.fromkeys(CACHE_VARIABLES, "")
    uncached = run(read_only([site, home], IK), **env)
    assert uncached.returncode == 0, uncached.stderr
    [warning] = uncached.stderr.splitlines()
    assert warning.startswith("pyclik: warning: cannot write numba's cache")
    assert "NUMBA_CACHE_DIR" in warning
    assert not list(site.rglob("*.nbi"))
    # Installed with the cache beside the sources (as by a first run before it is made
    # read-only), the read-only install loads it: nothing to compile, nothing to warn of.
    writable = run(IK, **env)
    assert (writable.returncode, writable.stdout, writable.stderr) == (0, uncached.stdout, "")
    cached = run(read_only([site, home], IK), NUMBA_DEBUG_CACHE="1", **env)
    lines = cached.stdout.splitlines(keepends=True)
    printed = "".join(line for line in lines if not line.startswith("[cache]"))
    assert (cached.returncode, printed, cached.stderr) == (0, uncached.stdout, "")
    assert any(line.startswith("[cache] data loaded from") for line in lines)


NO_SOURCE_FILE = """
from pyclik._jit import jit
namespace = {}
exec("def double(x):\\n    return 2 * x\\n", namespace)
print(jit(namespace["double"])(21))
"""


def test_a_function_with_no_place_to_cache_runs_uncached_with_one_warning() -> None:
    # numba finds no cache folder for code without a source file.
    done = run([sys.executable, "-c", NO_SOURCE_FILE])
    assert (done.returncode, done.stdout) == (0, "42\n"), done.stderr
    assert done.stderr.count("Warning: ") == 1
    assert "no folder to cache numba's compiled code for double" in done.stderr


# In a fresh process with an empty cache: both SNS kernels on one small problem, then each
# signature compiled that another of the same kernel covers (the same types, or the literal
# of one where the other has the ordinary type): a compilation that bought nothing.
COMPILE_SNS = """
import json
import numba
import numpy as np
from numba.core import types
from pyclik.control import compiled_sns
from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ, DEFAULT_THRESHOLD
from pyclik.stack import null_space
from pyclik.stack.null_space import null_space_sns, workspace_size

n = 3
jacobian = np.eye(n)[:2].copy()
task = np.array([0.5, -2.0])
ends = np.array([1, 2], dtype=np.int64)
bound = np.ones(n)
for solve, extra in ((sns_kernel, ()), (null_space_sns, (np.zeros(workspace_size(n, 1, 2)),))):
    outputs = (np.empty(n), np.empty(3), np.empty(n, dtype=np.int64), np.empty(3))
    solve(jacobian, task, ends, -bound, bound, np.zeros(n), False, DEFAULT_THRESHOLD,
          DEFAULT_MAX_DAMPING_SQ, 0, *outputs, *extra)

def covers(general, specific):
    return general != specific and all(
        g == s or (isinstance(s, types.Literal) and types.unliteral(s) == g)
        for g, s in zip(general, specific, strict=True)
    )

needless = []
for module in (compiled_sns, null_space):
    for name, kernel in vars(module).items():
        if isinstance(kernel, numba.core.registry.CPUDispatcher):
            signatures = kernel.signatures
            needless += [
                f"{name}{specific}"
                for specific in signatures
                if any(len(general) == len(specific) and covers(general, specific)
                       for general in signatures)
            ]
print(json.dumps(needless))
"""


def test_no_kernel_compiles_a_literal_beside_its_ordinary_signature() -> None:
    # The project's own cache: a process lists only the signatures it loads or compiles.
    done = run([sys.executable, "-c", COMPILE_SNS])
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == []


CALLER = """
from pyclik._jit import jit
{import_line}

@jit
def outer(x):
    return {call}(x) + 1

print(outer(1))
"""

REACHED = {
    "by name": ("from callee import inner", "inner"),
    "by module": ("import callee", "callee.inner"),
}
"""How the caller reaches the kernel it calls: its import line and the call."""


@pytest.mark.parametrize("reached", REACHED)
@pytest.mark.parametrize("inlined", [False, True])
def test_a_cached_kernel_is_compiled_again_when_a_kernel_it_calls_changes(
    tmp_path: Path, inlined: bool, reached: str
) -> None:
    # numba's own stamp is the caller's file: the edit of a callee in another module would
    # leave the caller's cached machine code, the old callee built into it, running.
    decorator = "inline_jit" if inlined else "jit"
    callee = tmp_path / "callee.py"
    import_line, call = REACHED[reached]
    (tmp_path / "caller.py").write_text(CALLER.format(import_line=import_line, call=call))
    env = os.environ | {"PYTHONPATH": f"{tmp_path}{os.pathsep}{PACKAGE.parent}"}
    env.pop("NUMBA_CACHE_DIR", None)

    def printed(body: str) -> str:
        callee.write_text(f"from pyclik._jit import {decorator}\n\n@{decorator}\n{body}")
        done = subprocess.run(
            [sys.executable, str(tmp_path / "caller.py")],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        return done.stdout

    assert printed("def inner(x):\n    return 10 * x\n") == "11\n"
    assert list(tmp_path.rglob("caller*.nbi"))
    assert printed("def inner(x):\n    return 100 * x\n") == "101\n"


def _views(flat: FloatArray, start: int) -> tuple[FloatArray, FloatArray]:
    return packed_view(flat, start, (2, 3, 4)), packed_view(flat, start + 24, (5, 2))


def _entries(flat: FloatArray, start: int) -> tuple[float, float, float]:
    grid = packed_view(flat, start, (2, 3, 4))
    pairs = packed_view(flat, start + 24, (5, 2))
    return grid[1, 2, 3], pairs[4, 1], grid[0, 0, 0]


def test_a_packed_view_is_the_reshaped_slice_and_shares_its_memory() -> None:
    # Uncached (numba's own njit): these test kernels leave no cache beside the tests.
    views: Any = numba.njit(_views)
    # Without numba's runtime, as the collision limit's loops carve them (a private option).
    without_runtime: dict[str, Any] = {"_nrt": False}
    entries: Any = numba.njit(**without_runtime)(_entries)
    flat = np.arange(40.0)
    grid, pairs = views(flat, 3)
    np.testing.assert_array_equal(grid, flat[3:27].reshape(2, 3, 4))
    np.testing.assert_array_equal(pairs, flat[27:37].reshape(5, 2))
    assert grid.flags.c_contiguous
    assert np.shares_memory(grid, flat)
    del flat
    grid[0, 0, 0] = -1.0  # the views keep the memory alive
    assert entries(np.arange(40.0), 3) == (26.0, 36.0, 3.0)


STEP_MODULES = (
    *sorted(PACKAGE.glob("tasks/*.py")),
    *sorted(PACKAGE.glob("limits/*.py")),
    PACKAGE / "stack" / "kernels.py",
    PACKAGE / "stack" / "hold_kernels.py",
    PACKAGE / "robot" / "tree_kernels.py",
    PACKAGE / "geometry" / "rotation_kernels.py",
    PACKAGE / "geometry" / "distance_kernels.py",
    PACKAGE / "control" / "bounds.py",
)
"""The modules whose kernels the compiled stack's steps call."""

KERNEL_DECORATORS = {"jit", "inline_jit", "no_allocation_jit"}
ALLOCATIONS = {"empty", "zeros", "ones", "full", "eye", "array", "copy"}
ALLOCATIONS |= {f"{name}_like" for name in ("empty", "zeros", "ones", "full")}


def allocating_kernels(path: Path) -> list[str]:
    """``module.function: call`` of each compiled function in ``path`` that makes an array."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.FunctionDef):
            continue
        decorators = {d.id for d in node.decorator_list if isinstance(d, ast.Name)}
        if not decorators & KERNEL_DECORATORS:
            continue
        for call in ast.walk(node):
            if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)):
                continue
            numpy_call = isinstance(call.func.value, ast.Name) and call.func.value.id == "np"
            if call.func.attr in ALLOCATIONS and (numpy_call or call.func.attr == "copy"):
                found.append(f"{path.stem}.{node.name}: {ast.unparse(call)}")
    return found


def test_no_kernel_that_the_compiled_stack_step_calls_allocates() -> None:
    # The steps run without numba's runtime: an inlined or no_allocation_jit kernel that
    # makes an array does not compile, and a jit one would allocate in every step.
    assert [found for path in STEP_MODULES for found in allocating_kernels(path)] == []


WITHOUT_RUNTIME_FIRST = """
import numpy as np
from pyclik._jit import no_allocation_jit
from pyclik.geometry.rotation_kernels import so3_log_of_product
from pyclik.geometry.rotations import rotation_error, so3_exp

@no_allocation_jit
def log_of_product(desired, actual, out):
    so3_log_of_product(desired, actual, out)

out = np.empty(3)
for angle in (1e-9, 0.7, np.pi - 1e-7):
    desired = so3_exp(angle * np.array([0.6, 0.0, 0.8]))
    log_of_product(desired, np.eye(3), out)
    print(float(np.max(np.abs(out - rotation_error(desired, np.eye(3))))))
"""


def test_the_log_map_compiles_first_in_a_step_without_the_runtime(tmp_path: Path) -> None:
    # A fresh cache and a caller without the runtime first, as a new machine's first
    # compiled stack step with a frame task.
    done = run([sys.executable, "-c", WITHOUT_RUNTIME_FIRST], NUMBA_CACHE_DIR=str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert [float(line) for line in done.stdout.split()] == pytest.approx([0.0] * 3, abs=1e-12)


ALLOCATING_CALLEE_FIRST = """
import numpy as np
from pyclik._jit import jit, no_allocation_jit

@jit
def doubled_total(x):
    doubled = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        doubled[i] = 2.0 * x[i]
    return doubled.sum()

@no_allocation_jit
def caller(x):
    return doubled_total(x)

print(caller(np.arange(4.0)))
"""


def test_a_kernel_that_allocates_compiles_first_under_a_caller_without_the_runtime() -> None:
    # numba compiles a callee with its caller's runtime setting where the callee gives
    # none: the SNS kernel, first compiled by a fresh cache's first stack step, failed so.
    done = run([sys.executable, "-W", "ignore", "-c", ALLOCATING_CALLEE_FIRST])
    assert done.returncode == 0, done.stderr
    assert float(done.stdout.split()[-1]) == 12.0
