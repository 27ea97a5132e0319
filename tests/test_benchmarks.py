"""The benchmark scripts run end to end on tiny sizes and write their tables into the docs.

No timing is asserted. The page's sections are written by :mod:`pyclik._benchmark_page`,
tested here on small pages; every section a script writes must be on its page once.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pyclik import _benchmark_page as page
from pyclik.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "bench.py"

WRITERS = [
    ROOT / "benchmarks" / name
    for name in (
        "bench.py",
        "bench_hard_limits.py",
        "bench_ik.py",
        "bench_qp.py",
        "bench_stack.py",
        "bench_tasks.py",
        "bench_tree.py",
    )
] + [
    ROOT / "scripts" / "measure_animate.py",
    ROOT / "scripts" / "measure_twin_ros.py",
    ROOT / "scripts" / "measure_view.py",
    ROOT / "src" / "pyclik" / "stress.py",
    ROOT / "src" / "pyclik" / "stress_stack.py",
]
"""Every script whose table is in the docs."""

PAGE = """# Benchmarks

Intro with a non-ASCII µ and a CRLF line\r
<!-- first: begin -->
old first table
<!-- first: end -->

Between the sections, kept.

<!-- second: begin -->
old second
<!-- second: end -->
after, without a final newline"""


def section(text: str, name: str) -> str:
    """What is between section ``name``'s markers in ``text``."""
    begin, end = page.markers(name)
    return text.split(begin, 1)[1].split(end, 1)[0]


def test_a_section_is_replaced_and_the_rest_of_the_page_kept_byte_for_byte(
    tmp_path: Path,
) -> None:
    docs = tmp_path / "benchmarks.md"
    docs.write_bytes(PAGE.encode())
    page.write_section(docs, "first", "| new | table |\n| --- | --- |\n")
    written = docs.read_bytes().decode()
    assert section(written, "first") == "\n| new | table |\n| --- | --- |\n"
    # Everything outside the replaced block, CRLF and the missing final newline included.
    assert written.replace(section(written, "first"), "") == PAGE.replace(
        section(PAGE, "first"), ""
    )
    page.write_section(docs, "first", "again")
    assert section(docs.read_text(), "first") == "\nagain\n"
    assert section(docs.read_text(), "second") == "\nold second\n"


@pytest.mark.parametrize(
    ("text", "complaint"),
    [
        (PAGE.replace("<!-- first: begin -->", ""), "<!-- first: begin --> is missing"),
        (PAGE.replace("<!-- first: end -->", ""), "<!-- first: end --> is missing"),
        (PAGE + "\n<!-- first: begin -->\n", "<!-- first: begin --> is there 2 times"),
        (PAGE.replace("second: end", "first: end"), "<!-- first: end --> is there 2 times"),
        (
            PAGE.replace("first: begin", "swap").replace("first: end", "first: begin")
            .replace("swap", "first: end"),
            "<!-- first: end --> comes before <!-- first: begin -->",
        ),
        ("# Benchmarks\n", "<!-- first: begin --> is missing"),
    ],
)
def test_a_page_without_its_markers_once_each_is_refused_and_left_unchanged(
    tmp_path: Path, text: str, complaint: str
) -> None:
    docs = tmp_path / "benchmarks.md"
    docs.write_bytes(text.encode())
    with pytest.raises(ConfigError, match=re.escape(f"{docs}: the marker {complaint}")):
        page.write_section(docs, "first", "new")
    with pytest.raises(ConfigError, match=re.escape(complaint)):
        page.check_section(docs, "first")
    assert docs.read_bytes() == text.encode()


def test_a_missing_page_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=re.escape(str(tmp_path / "absent.md"))):
        page.check_section(tmp_path / "absent.md", "first")


def written_sections(script: Path) -> list[tuple[str, Path]]:
    """The ``(name, page)`` of every :func:`open_section` call in ``script``'s source."""
    found = []
    for node in ast.walk(ast.parse(script.read_text(), str(script))):
        if not (isinstance(node, ast.Call) and ast.unparse(node.func).endswith("open_section")):
            continue
        name = node.args[1]
        assert isinstance(name, ast.Constant), f"{script.name}: a section name not literal"
        pages = [ast.unparse(k.value) for k in node.keywords if k.arg == "page"]
        chosen = pages[0].rsplit(".", 1)[-1] if pages else "BENCHMARKS_PAGE"
        found.append((str(name.value), getattr(page, chosen)))
    return found


@pytest.mark.parametrize("script", WRITERS, ids=lambda script: script.name)
def test_every_section_a_script_writes_is_on_its_page_once(script: Path) -> None:
    sections = written_sections(script)
    assert sections, f"{script.name} writes no section"
    for name, docs in sections:
        text = docs.read_text()
        for marker in page.markers(name):
            assert text.count(marker) == 1, f"{script.name}: {marker} in {docs.name}"


def test_no_two_scripts_write_one_section() -> None:
    names = [name for script in WRITERS for name, _ in written_sections(script)]
    assert len(names) == len(set(names)), names


def test_benchmark_prints_each_case_with_a_reference() -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--rounds", "1", "--runs", "4", "--repeats", "1"],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    out = result.stdout
    assert re.search(r"pyclik compiled\s+\d+\.\d+", out)
    assert re.search(r"pyclik reference \(numpy\)\s+\d+\.\d+\s+\d+\.\d×", out)
    assert re.search(r"Pinocchio \+ numpy\s+(not installed|\d+\.\d+\s+\d+\.\d×)", out)
    assert re.search(r"pyclik simulate_batch\s+[\d,]+", out)
    assert re.search(r"reference simulate\(\)\s+[\d,]+\s+batch is \d+×", out)
    assert "python -c 'import numpy'" in out
    disagreement = re.search(r"disagreement between implementations: (\S+) rad/s", out)
    assert disagreement is not None
    assert float(disagreement.group(1)) < 1e-9


HARD_LIMITS = SCRIPT.parent / "bench_hard_limits.py"


def test_hard_limit_benchmark_prints_the_cases_the_floor_and_the_batch() -> None:
    result = subprocess.run(
        [sys.executable, str(HARD_LIMITS), "--rounds", "20", "--runs", "4"],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    out = result.stdout
    agreement = re.search(r"compiled vs numpy: (\S+) rad/s", out)
    assert agreement is not None
    assert float(agreement.group(1)) < 1e-9
    assert re.search(r"pyclik compiled step \(fused\)\s+\d+\.\d+\s+\d+\.\d+\s+1\.0×", out)
    for case in ("daqp on the same QP", "pink solve_ik \\(daqp\\)"):
        assert re.search(rf"{case}\s+(not installed|\d+\.\d+\s+\d+\.\d+\s+\d+\.\d×)", out)
    assert re.search(r"pyclik numpy reference step\s+\d+\.\d+", out)
    for piece in (
        "numba dispatch, 14 arguments",
        "numba dispatch, 21 arguments",
        "shape checks",
        "soft compiled step",
        "in-kernel: FK \\+ Jacobian",
        "in-kernel: SNS solve alone",
        "in-kernel: whole SNS step",
    ):
        assert re.search(rf"{piece}.*\s\d+\.\d+\n", out), piece
    assert re.search(r"N = 4 × 1,001 steps: [\d,]+ arm-steps/s \([\d,]+ per CPU-second", out)


STACK = SCRIPT.parent / "bench_stack.py"


def test_stack_benchmark_prints_the_dual_arm_step_beside_the_single_arm() -> None:
    result = subprocess.run(
        [sys.executable, str(STACK), "--rounds", "20"],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    out = result.stdout
    for case in (
        r"stack, CompiledStack\.step from Python",
        r"stack, compiled loop",
        r"stack, numpy reference",
        r"single arm, CompiledController\.step",
    ):
        assert re.search(case + r"\s+\d+\.\d+ µs", out), case
    agreement = re.search(r"compiled step vs numpy reference: (\S+) rad/s", out)
    assert agreement is not None
    assert float(agreement.group(1)) < 1e-10


TASKS = SCRIPT.parent / "bench_tasks.py"


def test_tasks_benchmark_writes_both_problems_between_the_markers(tmp_path: Path) -> None:
    page = tmp_path / "benchmarks.md"
    page.write_text(
        "# Benchmarks\n\n<!-- bench_tasks: begin -->\nold\n<!-- bench_tasks: end -->\nafter\n"
    )
    result = subprocess.run(
        [sys.executable, str(TASKS), "--targets", "1", "--steps", "20", "--docs", str(page)],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    written = page.read_text()
    assert "old" not in written
    assert written.endswith("<!-- bench_tasks: end -->\nafter\n")
    table = written.split("<!-- bench_tasks: begin -->")[1].split("<!-- bench_tasks: end -->")[0]
    assert table.strip() in result.stdout
    assert "`python benchmarks/bench_tasks.py --targets 1 --steps 20" in table
    for problem in ("dual arm: humanoid, 14 joints", "Panda, 7 joints"):
        assert f"| {problem} |" in table, problem
    for library in ("pyclik SNS", "pyclik QP", "pink", "mink"):
        rows = re.findall(rf"\| {library} \| (\d+\.\d) µs \|.*\| (\d+) / (\d+) \|", table)
        assert len(rows) == 2, library  # one per problem
        assert all(row[1:] == ("0", "0") for row in rows), library  # no sample past a limit
    assert re.search(r"\| pyclik SNS, numba loop \| \d+\.\d µs \|", table)
