"""The screenshot's dependencies: an extra of their own, named where one is missing."""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

import pytest

from pyclik.errors import PyclikError
from pyclik.view.screenshot import SCREENSHOT_EXTRA, screenshot

PYPROJECT = Path(__file__).parents[2] / "pyproject.toml"


def requirement_names(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0] for requirement in requirements}


def test_the_screenshot_extra_brings_the_view_and_playwright() -> None:
    extras = tomllib.loads(PYPROJECT.read_text())["project"]["optional-dependencies"]
    names = requirement_names(extras[SCREENSHOT_EXTRA])
    assert "playwright" in names
    assert requirement_names(extras["view"]) <= names
    # A user feature needs no test extra.
    assert "pytest" not in names


def test_without_playwright_the_error_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # As where it is not installed, whatever an earlier test of this process imported.
    monkeypatch.setitem(sys.modules, "playwright", None)
    monkeypatch.setitem(sys.modules, "playwright.sync_api", None)
    with pytest.raises(PyclikError, match=r"needs playwright: pip install 'pyclik\[screenshot\]'"):
        screenshot("http://127.0.0.1:9/", tmp_path / "view.png")
    assert not (tmp_path / "view.png").exists()
