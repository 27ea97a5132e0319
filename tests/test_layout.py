"""The layering rule: each layer imports only the layers below it, never the paper or a front end.

Read from the sources (not by importing them), so a lazy import inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "pyclik"

# The core library, lowest first; a module may import its own rank and the ranks below.
# Input checks (_validation) project rotations, and geometry's checked fronts (the shapes'
# distances) use the checks: the two share a rank.
RANKS = (
    # Where chunks of runs execute (this process or Ray) is below every layer that has any.
    ("errors", "typing", "_jit", "_registry", "cluster"),
    ("geometry", "_validation"),
    ("files",),
    ("robot",),
    ("trajectory",),
    ("control",),
    # Tasks and limits on trees use the control layer's kernels (the box, the solvers).
    ("tasks", "limits"),
    ("stack",),
    # The single arm's controller is a stack of one tool task; its compiled twin packs it,
    # and IK iterates the compiled twin's kernels. pyclik.ik re-exports pyclik.control.ik.
    ("control.controller", "control.compiled", "control.ik", "ik"),
    ("sim",),
)
RANK = {part: rank for rank, parts in enumerate(RANKS) for part in parts}
CORE_LAYERS = ("geometry", "robot", "trajectory", "control", "tasks", "limits", "stack", "sim")
FRONT_ENDS = (
    "paper",
    "tuning",
    "plotting",
    "config",
    "cli",
    "output",
    "ros",
    "stress",
    "stress_stack",
    "stress_wholebody",
    "stress_collision",
    "view",
    "warmup",
    # The docs' measured tables, written by the benchmark scripts and the stress suites.
    "_benchmark_page",
)


def imported_modules(path: Path) -> set[str]:
    """Every ``pyclik`` module that ``path`` imports, at any depth of its code."""
    modules: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            modules.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules.add(node.module)
            # ``from pyclik import paper`` imports the module pyclik.paper.
            if node.module == "pyclik":
                modules.update(f"pyclik.{alias.name}" for alias in node.names)
    return {module for module in modules if module.split(".")[0] == "pyclik"}


def part_of(module: str) -> str:
    """The part of pyclik a module belongs to: its top level (``pyclik.robot.chain`` → robot),
    or the module itself where :data:`RANKS` ranks it apart (``control.controller``)."""
    parts = module.split(".")
    if len(parts) > 2 and ".".join(parts[1:3]) in RANK:
        return ".".join(parts[1:3])
    return parts[1] if len(parts) > 1 else "pyclik"


def core_files() -> list[Path]:
    layers = sorted(path for layer in CORE_LAYERS for path in (PACKAGE / layer).rglob("*.py"))
    basics = [PACKAGE / f"{part}.py" for part in RANK if part.split(".")[0] not in CORE_LAYERS]
    return basics + layers


def test_every_core_layer_exists() -> None:
    for layer in CORE_LAYERS:
        assert (PACKAGE / layer / "__init__.py").is_file(), layer


@pytest.mark.parametrize("path", core_files(), ids=lambda path: str(path.relative_to(PACKAGE)))
def test_core_imports_only_its_own_and_lower_ranks(path: Path) -> None:
    relative = path.relative_to(PACKAGE).with_suffix("")
    part = part_of("pyclik." + ".".join(relative.parts))
    wrong = sorted(m for m in imported_modules(path) if RANK.get(part_of(m), 99) > RANK[part])
    assert not wrong, (
        f"{path.relative_to(PACKAGE)} imports {wrong}, above its rank {RANKS[RANK[part]]}"
    )


def test_the_rule_catches_an_upward_import(tmp_path: Path) -> None:
    # The check must be able to fail: a lazy import of the paper inside a function.
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from pyclik.paper import GAINS_KP2\n    from pyclik import cli\n")
    assert {part_of(m) for m in imported_modules(bad)} == {"paper", "cli", "pyclik"}
    assert all(RANK.get(part_of(m), 99) > RANK["sim"] for m in imported_modules(bad))


def test_every_module_is_in_a_known_part() -> None:
    known = set(RANK) | set(FRONT_ENDS) | {"__init__", "__main__"}
    for path in PACKAGE.iterdir():
        if path.suffix == ".py" or (path / "__init__.py").is_file():
            assert path.stem in known, f"{path.name} is in no layer of tests/test_layout.py"
