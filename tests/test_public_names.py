"""pyclik/__init__.py names its public API three times: they must agree.

``__all__`` (what ``from pyclik import *`` and the API reference take), the lazy table
``_MODULES`` (where each name loads from on first use) and the imports under
``TYPE_CHECKING`` (what type checkers see). Read from the source, so that a name missing
from one list fails here rather than in a user's import or a type checker's.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import pyclik

INIT = Path(pyclik.__file__)


def name_lists(source: str) -> tuple[list[str], dict[str, str], dict[str, str]]:
    """``__all__``, the lazy table and the ``TYPE_CHECKING`` imports, by name → module."""
    tree = ast.parse(source)
    listed: list[str] = []
    lazy: dict[str, str] = {}
    typed: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            target = node.targets[0].id
            if target == "__all__":
                listed = list(ast.literal_eval(node.value))
            elif target == "_MODULES":
                table = ast.literal_eval(node.value)
                for module, names in table.items():
                    for name in names:
                        assert name not in lazy, f"{name} twice in _MODULES"
                        lazy[name] = module
        elif isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for statement in node.body:
                assert isinstance(statement, ast.ImportFrom), ast.unparse(statement)
                for alias in statement.names:
                    typed[alias.asname or alias.name] = str(statement.module)
    return listed, lazy, typed


def disagreements(source: str) -> list[str]:
    """Where the three lists of ``source`` disagree, one line each; empty if they agree."""
    listed, lazy, typed = name_lists(source)
    found = []
    if len(set(listed)) != len(listed):
        found.append("__all__ has a name twice")
    public = set(listed) - {"__version__"}
    for name in sorted(public - set(lazy)):
        found.append(f"{name}: in __all__, not in _MODULES")
    for name in sorted(set(lazy) - public):
        found.append(f"{name}: in _MODULES, not in __all__")
    for name in sorted(public ^ set(typed)):
        found.append(f"{name}: in {'__all__' if name in public else 'TYPE_CHECKING'} only")
    for name in sorted(set(lazy) & set(typed)):
        if lazy[name] != typed[name]:
            found.append(f"{name}: from {lazy[name]} lazily, from {typed[name]} when typed")
    return found


def test_all_the_lazy_table_and_the_typing_imports_agree() -> None:
    assert disagreements(INIT.read_text()) == []


def test_every_public_name_loads_from_the_module_the_table_names() -> None:
    _, lazy, _ = name_lists(INIT.read_text())
    for name, module in lazy.items():
        assert getattr(pyclik, name) is getattr(importlib.import_module(module), name)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('    "tune",\n', "", "tune: in _MODULES, not in __all__"),
        ('"pyclik.tuning": ("tune",),', "", "tune: in __all__, not in _MODULES"),
        ("    from pyclik.tuning import tune\n", "", "tune: in __all__ only"),
        (
            '"pyclik.tuning": ("tune",),',
            '"pyclik.plotting_": ("tune",),',
            "tune: from pyclik.plotting_ lazily, from pyclik.tuning when typed",
        ),
    ],
    ids=["all", "lazy", "typing", "module"],
)
def test_a_name_missing_from_one_list_is_found(old: str, new: str, expected: str) -> None:
    source = INIT.read_text()
    assert old in source
    assert expected in disagreements(source.replace(old, new, 1))
