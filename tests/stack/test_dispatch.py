"""Tests of pyclik.stack.dispatch: the checked-in module is the registries', and a task or a
limit added outside pyclik (docs/architecture.md's HeightTask, a floor under a frame here;
one file plus its registration each) runs in the compiled step as pyclik's own do."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from helpers import limited_humanoid_tree
from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox, Limit, register_limit, registered_limit_kinds
from pyclik.robot.configuration import Configuration
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.dispatch import (
    builtin_kinds,
    builtin_limit_kinds,
    dispatch_module,
    dispatch_source,
)
from pyclik.tasks import FrameTask, PostureTask
from pyclik.tasks.base import register_task, registered_kinds
from pyclik.typing import FloatArray

ROOT = Path(__file__).resolve().parents[2]
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def test_the_checked_in_dispatch_module_is_generated_from_the_registry() -> None:
    written = (ROOT / "src" / "pyclik" / "stack" / "_dispatch.py").read_text()
    expected = dispatch_source(builtin_kinds(), builtin_limit_kinds())
    assert written == expected, "run python -m pyclik.stack.dispatch"
    assert tuple(kind for kind, _ in builtin_kinds()) == builtin.KINDS
    assert set(builtin.KINDS) == {"com", "frame", "joint", "relative_frame"}
    assert tuple(kind for kind, _ in builtin_limit_kinds()) == builtin.LIMIT_KINDS
    assert set(builtin.LIMIT_KINDS) == {"collision", "linear", "support_polygon"}


def test_a_kind_registered_to_another_module_is_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"registered to pyclik\.tasks\.frame already"):
        register_task("frame", "somewhere.else")
    assert ("frame", "pyclik.tasks.frame") in registered_kinds()
    with pytest.raises(InvalidInputError, match=r"register_limit: kind 'linear' is registered"):
        register_limit("linear", "somewhere.else")
    with pytest.raises(InvalidInputError, match=r"register_limit: expected an identifier"):
        register_limit("a floor", "somewhere.else")
    assert ("linear", "pyclik.limits.linear") in registered_limit_kinds()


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


def height_stack(height_task: ModuleType) -> tuple[Stack, FloatArray]:
    """docs/architecture.md's HeightTask 5 cm above the right tool, with the left tool's
    pose and a posture below it, at a seeded configuration; its Jacobian checked first."""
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
    return stack, q


def test_a_task_added_in_its_own_file_gets_a_dispatch_module_of_its_own(
    height_task: ModuleType, tmp_path: Path
) -> None:
    stack, _ = height_stack(height_task)
    compiled = CompiledStack(stack)
    module = dispatch_module({"height"})
    assert compiled._kernels is module
    assert module.__name__ != builtin.__name__
    assert "height" in module.KINDS
    assert Path(str(module.__file__)).parent == tmp_path / "cache" / "dispatch"
    # Stacks of pyclik's own kinds keep the checked-in module.
    own = CompiledStack(Stack(stack.tree, [[FrameTask("left_tool")]], limits=[JointBox()]))
    assert own._kernels is builtin


# Compiles the whole step anew for the new kind: minutes, so in make test-heavy.
@pytest.mark.heavy
def test_a_task_added_in_its_own_file_runs_in_the_compiled_step(height_task: ModuleType) -> None:
    stack, q = height_stack(height_task)
    reference = stack.solve(Configuration(stack.tree, q), 0.01)
    compiled = CompiledStack(stack)
    np.testing.assert_allclose(compiled.step(q, 0.01), reference.joint_velocity, atol=1e-10)
    np.testing.assert_allclose(compiled.last.task_errors[0], [0.05], atol=1e-12)


FLOOR_LIMIT = '''"""FloorLimit: a frame's origin kept above a height [m], one period ahead."""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik.limits.base import Limit, register_limit
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray


class FloorLimit(Limit):
    """``z + J_z v dt >= floor``: the row ``-J_z v <= (z - floor) / dt``."""

    kind = "floor"

    def __init__(self, frame: str, floor: float) -> None:
        super().__init__(f"{frame} floor")
        self.frame = frame
        self.floor = float(floor)

    def check(self, tree: KinematicTree) -> None:
        tree.frame_index(self.frame)

    @property
    def rows(self) -> int:
        return 1

    def inequalities(self, configuration: Configuration, dt: float) -> Any:
        height = configuration.frame_pose(self.frame)[2, 3]
        row = -configuration.frame_jacobian(self.frame)[2:3]
        return row, np.array([(height - self.floor) / dt])

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        return (tree.frame_index(self.frame),)

    def kernel_floats(self) -> FloatArray:
        return np.array([self.floor])


@inline_jit
def fill_rows(
    kinematics: Any,
    ints: IntArray,
    floats: FloatArray,
    dt: float,
    matrix: FloatArray,
    bound: FloatArray,
) -> None:
    _, floating, parents, axes, frame_joints, _, _, joint_poses, frame_poses, scratch, _ = (
        kinematics
    )
    frame = ints[0]
    kernels.frame_jacobian(
        frame, floating, parents, axes, frame_joints, joint_poses, frame_poses, scratch
    )
    for c in range(matrix.shape[1]):
        matrix[0, c] = -scratch[2, c]
    bound[0] = (frame_poses[frame, 2, 3] - floats[0]) / dt


register_limit(FloorLimit.kind, __name__)
'''


@pytest.fixture
def floor_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """A user's own row limit in its own file, generated kernels in tmp."""
    (tmp_path / "floor_limit.py").write_text(FLOOR_LIMIT)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYCLIK_CACHE_DIR", str(tmp_path / "cache"))
    return importlib.import_module("floor_limit")


def floor_stack(floor_limit: ModuleType) -> tuple[Stack, FloatArray, Any]:
    """A floor 1 cm below the right tool, which a task asks to go 5 cm down."""
    tree = limited_humanoid_tree()
    q = np.full(tree.n_q, 0.2)
    here = Configuration(tree, q).frame_pose("right_tool")
    goal = here.copy()
    goal[2, 3] -= 0.05
    floor = floor_limit.FloorLimit("right_tool", here[2, 3] - 0.01)
    stack = Stack(tree, [[FrameTask("right_tool", goal, gain=20.0)]], limits=[JointBox(), floor])
    return stack, q, floor


def test_a_limit_added_in_its_own_file_holds_and_gets_a_dispatch_module_of_its_own(
    floor_limit: ModuleType, tmp_path: Path
) -> None:
    stack, q, floor = floor_stack(floor_limit)
    compiled = CompiledStack(stack, "qp")
    assert "floor" in compiled._kernels.LIMIT_KINDS
    assert Path(str(compiled._kernels.__file__)).parent == tmp_path / "cache" / "dispatch"
    for _ in range(20):
        reference = stack.solve(Configuration(stack.tree, q), 0.01, solver="qp")
        q = stack.tree.integrate(q, reference.joint_velocity * 0.01)
    assert reference.active_inequalities == (0,)
    assert Configuration(stack.tree, q).frame_pose("right_tool")[2, 3] >= floor.floor - 1e-6


# Compiles the whole QP step anew for the new kind: minutes, so in make test-heavy.
@pytest.mark.heavy
def test_a_limit_added_in_its_own_file_runs_in_the_compiled_qp(floor_limit: ModuleType) -> None:
    stack, q, floor = floor_stack(floor_limit)
    compiled = CompiledStack(stack, "qp")
    for _ in range(20):
        reference = stack.solve(Configuration(stack.tree, q), 0.01, solver="qp")
        v = compiled.step(q, 0.01)
        np.testing.assert_allclose(v, reference.joint_velocity, atol=1e-8)
        assert compiled.last.active_inequalities == reference.active_inequalities
        q = stack.tree.integrate(q, v * 0.01)
    assert reference.active_inequalities == (0,)
    assert Configuration(stack.tree, q).frame_pose("right_tool")[2, 3] >= floor.floor - 1e-6


def test_a_row_limit_without_a_kind_is_refused_by_name() -> None:
    class Unkerneled(Limit):
        def check(self, tree: object) -> None:
            del tree

    tree = limited_humanoid_tree()
    stack = Stack(tree, [[FrameTask("right_tool")]], limits=[Unkerneled("no kernel")])
    with pytest.raises(InvalidInputError, match=r"limit 'no kernel' \(Unkerneled\) .* no kernel"):
        CompiledStack(stack, "qp")
