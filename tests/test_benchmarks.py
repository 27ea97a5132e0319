"""The benchmark scripts run end to end on tiny sizes and write their tables into the docs.

No timing is asserted. The page's sections are written by :mod:`pyclik._benchmark_page`,
tested here on small pages; every section a script writes must be on its page once.
"""

from __future__ import annotations

import ast
import importlib.util
import math
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from pyclik import _benchmark_page as page
from pyclik.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "bench.py"

WRITERS = [
    ROOT / "benchmarks" / name
    for name in (
        "bench.py",
        "bench_cluster.py",
        "bench_distance.py",
        "bench_hard_limits.py",
        "bench_ik.py",
        "bench_qp.py",
        "bench_stack.py",
        "bench_tasks.py",
        "bench_tree.py",
        "bench_tune.py",
    )
] + [
    ROOT / "scripts" / "measure_animate.py",
    ROOT / "scripts" / "measure_twin_ros.py",
    ROOT / "scripts" / "measure_view.py",
    ROOT / "src" / "pyclik" / "stress.py",
    ROOT / "src" / "pyclik" / "stress_stack.py",
    ROOT / "src" / "pyclik" / "stress_wholebody.py",
    ROOT / "src" / "pyclik" / "stress_collision.py",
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
            PAGE.replace("first: begin", "swap")
            .replace("first: end", "first: begin")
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


def run_writing(command: list[str], name: str, tmp_path: Path) -> tuple[str, str]:
    """Run ``command`` with ``--docs`` a small page holding section ``name``.

    Checks that the page outside the section is unchanged and that the section holds what
    the command printed, word for word.

    Returns:
        The command's output and the section's text.
    """
    docs = tmp_path / "page.md"
    begin, end = page.markers(name)
    before, after = "# Page\n\nkept above\n\n", "\n\nkept below\n"
    docs.write_text(f"{before}{begin}\nold\n{end}{after}")
    # A guard against a hang only: with numba's cache cold and the machine shared, the
    # stack benchmarks compile for over 15 min.
    result = subprocess.run(
        [*command, "--docs", str(docs)], capture_output=True, text=True, check=True, timeout=2400
    )
    written = docs.read_text()
    assert written.startswith(f"{before}{begin}\n"), written
    assert written.endswith(f"\n{end}{after}"), written
    text = section(written, name).strip("\n")
    assert "old" not in text
    assert text in result.stdout
    assert re.match(r"`python \S+.*`, \d{4}-\d\d-\d\d \d\d:\d\d UTC, .+, \d+ cores, Python ", text)
    assert re.search(
        r"numba \d+\.\d+.*; load average [\d.]+ at the start, [\d.]+ at the end; machine "
        r"reference \d+\.\d µs at the start, \d+\.\d µs at the end "
        r"\(`pyclik\._benchmark_page\.machine_reference_us`\)\.",
        text,
    )
    return result.stdout, text


def test_the_machine_reference_is_a_time() -> None:
    # No bound on its value: the machine's speed is reported, never asserted.
    reference = page.machine_reference_us()
    assert math.isfinite(reference)
    assert reference > 0.0


def test_benchmark_writes_each_case_with_a_reference(tmp_path: Path) -> None:
    _, table = run_writing(
        [sys.executable, str(SCRIPT), "--rounds", "1", "--runs", "4", "--repeats", "1"],
        "bench",
        tmp_path,
    )
    assert table.startswith("`python benchmarks/bench.py --rounds 1 --runs 4 --repeats 1 --docs ")
    assert re.search(
        r"\| full step, median of 1 × 1,001 \| \d+\.\d+ µs \(compiled\) "
        r"\| pyclik reference \(numpy\) \d+\.\d µs \| \d+\.\d× faster \|",
        table,
    )
    assert re.search(
        r"\| Pinocchio \+ numpy( \d+\.\d µs \| \d+\.\d× faster|: not installed \|) \|", table
    )
    assert re.search(
        r"\| batch, N = 4 × 1,001 steps, median of 1 \| [\d,]+ arm-steps/s "
        r"\| compiled step looped from Python [\d,]+/s \| \d+\.\d× \|",
        table,
    )
    assert re.search(r"\| reference `simulate` [\d,]+ steps/s \| \d+× \|", table)
    assert re.search(r'`python -c "import numpy"` \d+\.\d\d s \| \+-?\d+\.\d\d s \|', table)
    disagreement = re.search(r"The implementations agree to (\S+) rad/s", table)
    assert disagreement is not None
    assert float(disagreement.group(1)) < 1e-9


HARD_LIMITS = SCRIPT.parent / "bench_hard_limits.py"


def test_hard_limit_benchmark_writes_the_cases_the_floor_and_the_batch(tmp_path: Path) -> None:
    _, out = run_writing(
        [sys.executable, str(HARD_LIMITS), "--rounds", "20", "--runs", "4"],
        "bench_hard_limits",
        tmp_path,
    )
    agreement = re.search(r"compiled vs numpy: (\S+) rad/s", out)
    assert agreement is not None
    assert float(agreement.group(1)) < 1e-9
    number = r"\d+\.\d+ µs"
    assert re.search(rf"\| pyclik compiled step \(fused\) \| {number} \| {number} \| 1\.0× \|", out)
    for case in ("daqp on the same QP", "pink solve_ik \\(daqp\\)"):
        found = rf"\| {case} \| (not installed \| \| \||{number} \| {number} \| \d+\.\d× \|)"
        assert re.search(found, out), case
    assert re.search(rf"\| pyclik numpy reference step \| {number} \|", out)
    for piece in (
        "numba dispatch, 14 arguments",
        "numba dispatch, 21 arguments",
        "shape checks",
        "soft compiled step",
        "in-kernel: FK \\+ Jacobian",
        "in-kernel: SNS solve alone",
        "in-kernel: whole SNS step",
    ):
        assert re.search(rf"\| {piece}[^|]* \| {number} \|", out), piece
    assert re.search(r"N = 4 × 1,001 steps \| [\d,]+ arm-steps/s \([\d,]+ per CPU-second", out)


DISTANCE = SCRIPT.parent / "bench_distance.py"


def test_distance_benchmark_writes_every_pair_beside_coal(tmp_path: Path) -> None:
    _, table = run_writing(
        [sys.executable, str(DISTANCE), "--poses", "20", "--rounds", "3", "--repeats", "1"],
        "bench_distance",
        tmp_path,
    )
    time = r"\d+\.\d+ µs"
    for pair in ("capsule–capsule", "capsule–sphere", "capsule–box", "sphere–sphere", "sphere–box"):
        found = re.search(rf"\| {pair} \|( {time} \|){{5}} (\S+) m \|", table)
        assert found is not None, pair
        # coal's default tolerances: its distances within 1e-5 m of the exact ones.
        assert float(found.group(2)) < 1e-5, pair


TUNE = SCRIPT.parent / "bench_tune.py"


def test_tune_benchmark_writes_every_problem_sampler_and_the_goal(tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    command = [sys.executable, str(TUNE), "--trials", "60", "--seeds", "1", "--batch", "20"]
    _, table = run_writing(command, "bench_tune", tmp_path)
    cell = r"(\d+\.\d{3} mm|none feasible) \(\d+% feasible\)"
    for problem in ("Set 2", "Panda circle"):
        assert re.search(rf"\| {problem} \| 0 \|( {cell} \|){{3}} (yes|no) \|", table), problem
    for sampler in ("tpe", "cmaes", "random"):
        assert re.search(rf"\| {sampler} \| \d+\.\d s \| \d+\.\d× \|", table), sampler
    assert re.search(r"Goal \(TPE's .*\): (met|not met), \d of 2\.", table)


STACK = SCRIPT.parent / "bench_stack.py"


def test_stack_benchmark_writes_the_dual_arm_step_beside_the_single_arm(tmp_path: Path) -> None:
    _, out = run_writing([sys.executable, str(STACK), "--rounds", "20"], "bench_stack", tmp_path)
    for solver in ("SNS", "QP"):
        for case in ("CompiledStack\\.step from Python", "compiled loop", "numpy reference"):
            assert re.search(rf"\| {solver}, {case}[^|]* \| \d+\.\d+ µs \|", out), (solver, case)
    assert re.search(r"\| single arm, CompiledController\.step \| \d+\.\d+ µs \|", out)
    assert re.search(r"\| SNS stack / single arm, from Python \| \d+\.\d+× \|", out)
    for solver in ("SNS", "QP"):
        agreement = re.search(rf"{solver} compiled step vs numpy reference.*: (\S+) rad/s", out)
        assert agreement is not None, solver
        assert float(agreement.group(1)) < 1e-10


TASKS = SCRIPT.parent / "bench_tasks.py"


SHORT = [sys.executable, str(TASKS), "--targets", "1", "--steps", "20"]
"""``bench_tasks`` on one target and 20 steps per problem."""


def check_rounds(table: str, rounds: int, tables: int = 1) -> None:
    """Under each of the ``tables`` tables, the machine reference of each of ``rounds`` rounds.

    And the rounds agree: the runs are deterministic, only their times differ.
    """
    agreed = "The rounds reached the same results in every column but the step times."
    values = r"\d+\.\d" + r", \d+\.\d" * (rounds - 1)
    lines = re.findall(rf"^Machine reference per round \[µs\]: {values}\. (.*)$", table, re.M)
    assert lines == [agreed] * tables, table
    assert f"{rounds} rounds, each running every library once in the table's order" in table


def test_tasks_benchmark_writes_the_arms_problems_between_their_markers(tmp_path: Path) -> None:
    _, table = run_writing([*SHORT, "--problems", "box", "far", "panda"], "bench_tasks", tmp_path)
    assert table.startswith(
        "`python benchmarks/bench_tasks.py --targets 1 --steps 20 --problems box far panda --docs "
    )
    assert (
        "The box: one run of 20 steps; far targets and the Panda: 1 targets × 20 steps; dt = 10 ms"
    ) in table
    problems = (
        "dual-arm box: the paper's ellipse, 14 joints",
        "dual arm, far targets: humanoid, 14 joints",
        "Panda, 7 joints",
    )
    for problem in problems:
        assert f"| {problem} |" in table, problem
    for library in ("pyclik SNS", "pyclik QP", "pink", "mink"):
        rows = re.findall(rf"\| {library} \| (\d+\.\d) µs \|.*\| (\d+) / (\d+) \|", table)
        assert len(rows) == len(problems), library  # one per problem
        assert all(row[1:] == ("0", "0") for row in rows), library  # no sample past a limit
    assert re.search(r"\| pyclik SNS, numba loop \| \d+\.\d µs \|", table)
    assert len(re.findall(r"pyclik QP ÷ pyclik SNS, the same run: \d+\.\d\d×", table)) == 3
    check_rounds(table, 3, tables=len(problems))  # the default rounds
    assert "Talos" not in table


def test_tasks_benchmark_writes_talos_in_its_own_section(tmp_path: Path) -> None:
    _, table = run_writing(
        [*SHORT, "--problems", "talos", "--rounds", "2"], "bench_tasks_talos", tmp_path
    )
    assert "Talos: one run of 20 steps; dt = 10 ms" in table
    check_rounds(table, 2)
    assert len(re.findall(r"pyclik QP ÷ pyclik SNS, the same run: \d+\.\d\d×", table)) == 1
    number = r"[\d.]+(?:e[+-]\d+)?"
    for library in ("pyclik SNS", "pyclik QP", "pink", "mink"):
        row = re.search(
            rf"\| {library} \| \d+\.\d µs \| [^|]+ \| {number}, {number} / {number}, {number} "
            rf"\| {number}, {number} \| ({number}), ({number}) \| ({number}) "
            rf"\| (\d+) / (\d+) \({number}\) \|",
            table,
        )
        assert row is not None, library  # the Talos whole-body row
        sole_drift, sole_turn, com_outside, positions, speeds = map(float, row.groups())
        assert sole_drift < 1e-3, library  # [mm]: the soles are held hard
        assert sole_turn < 1e-3, library  # [mrad]
        assert com_outside == 0.0, library
        assert speeds == 0, library
        if library.startswith("pyclik"):
            assert positions == 0, library  # the box holds the grippers at their bound
    agreement = re.search(
        rf"against Stack\.solve over the first \d+ steps, [^:]+: pyclik SNS ({number}), "
        rf"pyclik QP ({number})\.",
        table,
    )
    assert agreement is not None
    assert max(map(float, agreement.groups())) < 1e-8
    assert "Reach: pink, the right arm alone" in table


def test_tasks_benchmark_writes_the_collision_problem_in_its_own_section(
    tmp_path: Path,
) -> None:
    _, table = run_writing(
        [sys.executable, str(TASKS), "--targets", "1", "--steps", "20", "--problems", "collision"],
        "bench_tasks_collision",
        tmp_path,
    )
    assert "The collision problem: 1 targets × 20 steps; dt = 10 ms" in table
    assert "| collision: hands crossing, humanoid, 14 joints, 23 pairs |" in table
    check_rounds(table, 3)
    number = r"[\d.]+(?:e[+-]\d+)?"
    closest = {}
    for library in ("pyclik SNS", "pyclik QP", "mink"):
        row = re.search(
            rf"\| {library} \| \d+\.\d µs \| {number}× \| (-?{number}) \([a-z0-9]+ and "
            rf"[a-z0-9]+\) \| {number} / {number} \| (\d+) / (\d+) \|",
            table,
        )
        assert row is not None, library
        closest[library] = float(row.group(1))
        assert row.groups()[1:] == ("0", "0"), library  # no sample past a joint limit
    for library in ("pyclik SNS", "pyclik QP"):
        assert closest[library] >= 20.0 - 1e-3, library  # [mm]: the margin, to 1 µm
    assert re.search(
        r"The goal, .*: pyclik SNS .*: (met|not met); pyclik QP .*: (met|not met)\.", table
    )


STRESS = [sys.executable, "-m", "pyclik.stress"]


def test_the_stress_suite_writes_its_table_and_exits_by_its_verdict(tmp_path: Path) -> None:
    _, table = run_writing([*STRESS, "--runs", "10", "--steps", "20"], "stress", tmp_path)
    assert table.startswith("`python -m pyclik.stress --runs 10 --steps 20 --docs ")
    assert "Exit 0." in table.splitlines()[0]
    for row in ("position violations", "velocity violations", "silent"):
        assert re.search(rf"\| {row}[^|]* \| 0 \|", table), row


def test_a_page_without_the_section_is_refused_before_anything_runs(tmp_path: Path) -> None:
    docs = tmp_path / "page.md"
    docs.write_text("# Page\n\n<!-- stress: begin -->\nold\n")
    result = subprocess.run(
        [*STRESS, "--runs", "10000", "--docs", str(docs)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2
    assert result.stdout == ""  # not one run drawn
    assert result.stderr.strip() == (
        f"error: {docs}: the marker <!-- stress: end --> is missing; expected it once "
        "(--no-write prints the table only)"
    )
    assert docs.read_text() == "# Page\n\n<!-- stress: begin -->\nold\n"


def bench_tasks_module() -> ModuleType:
    """``benchmarks/bench_tasks.py`` imported (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location("bench_tasks", TASKS)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # where its dataclasses look their annotations up
    spec.loader.exec_module(module)
    return module


def test_a_point_outside_the_polygon_is_at_its_distance() -> None:
    bench = bench_tasks_module()
    box = np.array([(-1, -1.5), (1, -1.5), (1, 1.5), (-1, 1.5)], dtype=float)
    assert bench.distance_outside(np.array([0.9, 1.4]), box) == 0.0
    assert bench.distance_outside(np.array([1.5, 0.0]), box) == pytest.approx(0.5)  # an edge
    assert bench.distance_outside(np.array([4.0, 5.5]), box) == pytest.approx(5.0)  # a corner


def test_talos_starts_at_half_sitting_with_its_soles_flat_on_the_ground() -> None:
    bench = bench_tasks_module()
    problem = bench.talos_problem()
    if problem is None:
        pytest.skip("example-robot-data is not installed")
    tree, q = problem.tree, problem.start
    # The SRDF's value, to the micro-radian the soles' levelling moves the knee by.
    assert q[7 + tree.joint_index("leg_left_4_joint")] == pytest.approx(0.859395, abs=1e-5)
    for sole in problem.feet:
        pose = tree.frame_pose(q, sole)
        assert abs(pose[2, 3]) < 1e-12
        # Level to 1.7 mrad: the SRDF's ankle rolls (leg_*_6_joint) are −0.001708 rad.
        assert np.allclose(pose[:3, :3], np.eye(3), atol=2e-3)
    assert problem.com_outside(q) == 0.0
    # The scenario's ellipse starts where the hand is at half-sitting (to its 6 decimals).
    start = tree.frame_pose(q, problem.hand.frame)
    np.testing.assert_allclose(problem.hand_target(0.0)[:3, 3], start[:3, 3], atol=1e-5)
