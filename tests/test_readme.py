import os
import re
from pathlib import Path

import pytest

README = Path(__file__).parent.parent / "README.md"


def python_block_after(heading: str) -> str:
    text = README.read_text()
    section = text.split(heading, 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert match, f"no python block after {heading!r}"
    return match.group(1)


def test_quick_start_runs_as_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = python_block_after("## Quick start")
    statements = [
        line
        for line in code.splitlines()
        if line.strip() and not line.startswith(("from", "import"))
    ]
    assert len(statements) <= 10
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {"__name__": "__quickstart__"})
    printed = capsys.readouterr().out
    error = float(re.search(r"max position error (\S+) m", printed).group(1))  # type: ignore[union-attr]
    assert 0.0 < error < 1e-3
    assert (tmp_path / "quickstart.png").stat().st_size > 10_000


def test_readme_commands_exist_in_makefile() -> None:
    makefile = (README.parent / "Makefile").read_text()
    text = README.read_text()
    for target in ("demo", "test"):
        assert f"make {target}" in text
        assert re.search(rf"^{target}:", makefile, re.MULTILINE)
    ci = (README.parent / ".ci" / "run").read_text()
    assert re.search(r"^make test$", ci, re.MULTILINE)
    assert os.access(README.parent / ".ci" / "run", os.X_OK)
