"""Tests of pyclik.stack.dispatch: the checked-in module is the registry's, and a task added
outside pyclik (docs/architecture.md's HeightTask, one file plus its registration) runs in
the compiled step as pyclik's own do."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from helpers import limited_humanoid_tree
from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox
from pyclik.robot.configuration import Configuration
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.dispatch import builtin_kinds, dispatch_module, dispatch_source
from pyclik.tasks import FrameTask, PostureTask
from pyclik.tasks.base import register_task, registered_kinds

ROOT = Path(__file__).resolve().parents[2]
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def test_the_checked_in_dispatch_module_is_generated_from_the_registry() -> None:
    written = (ROOT / "src" / "pyclik" / "stack" / "_dispatch.py").read_text()
    assert written == dispatch_source(builtin_kinds()), "run python -m pyclik.stack.dispatch"
    assert tuple(kind for kind, _ in builtin_kinds()) == builtin.KINDS
    assert set(builtin.KINDS) == {"com", "frame", "joint", "relative_frame"}


def test_a_kind_registered_to_another_module_is_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"registered to pyclik\.tasks\.frame already"):
        register_task("frame", "somewhere.else")
    assert ("frame", "pyclik.tasks.frame") in registered_kinds()


def worked_example() -> str:
    """The Python block of docs/architecture.md that defines HeightTask."""
    blocks = re.findall(r"```python\n(.*?)```", ARCHITECTURE.read_text(), re.DOTALL)
    (example,) = [block for block in blocks if "class HeightTask" in block]
    return str(example)


@pytest.fixture
def height_task(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """docs/architecture.md's HeightTask, as a user's own file, generated kernels in tmp."""
    (tmp_path / "height_task.py").write_text(worked_example())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYCLIK_CACHE_DIR", str(tmp_path / "cache"))
    return importlib.import_module("height_task")


def test_the_worked_example_is_under_80_lines() -> None:
    assert len(worked_example().splitlines()) < 80


def test_a_task_added_in_its_own_file_runs_in_the_compiled_step(
    height_task: ModuleType, tmp_path: Path
) -> None:
    rng = np.random.default_rng(11)
    tree = limited_humanoid_tree()
    q = tree.random_configurations(1, rng)[0]
    at = Configuration(tree, q)
    height = height_task.HeightTask("right_tool", at.frame_pose("right_tool")[2, 3] + 0.05)
    # Its Jacobian is the derivative of its error (target fixed, error -J v to first order).
    v = rng.normal(size=tree.n_v)
    step = 1e-6
    ahead = height.error(Configuration(tree, q + step * v))
    behind = height.error(Configuration(tree, q - step * v))
    np.testing.assert_allclose((ahead - behind) / (2 * step), -height.jacobian(at) @ v, atol=1e-8)

    stack = Stack(
        tree,
        [[height, FrameTask("left_tool", at.frame_pose("left_tool"))], [PostureTask(tree)]],
        limits=[JointBox()],
    )
    compiled = CompiledStack(stack)
    module = dispatch_module({"height"})
    assert module.__name__ != builtin.__name__
    assert "height" in module.KINDS
    assert Path(str(module.__file__)).parent == tmp_path / "cache" / "dispatch"
    reference = stack.solve(at, 0.01)
    np.testing.assert_allclose(compiled.step(q, 0.01), reference.joint_velocity, atol=1e-10)
    np.testing.assert_allclose(compiled.last.task_errors[0], [0.05], atol=1e-12)
    # Stacks of pyclik's own kinds keep the checked-in module.
    own = CompiledStack(Stack(tree, [[FrameTask("left_tool")]], limits=[JointBox()]))
    assert own._kernels is builtin
