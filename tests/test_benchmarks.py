"""The benchmark script runs end to end on tiny sizes and prints every case (no timing asserted)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench.py"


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
    for solver in ("SNS", "QP"):
        for case in ("CompiledStack\\.step from Python", "compiled loop", "numpy reference"):
            assert re.search(rf"{solver}, {case}.*\s+\d+\.\d+ µs", out), (solver, case)
    assert re.search(r"single arm, CompiledController\.step\s+\d+\.\d+ µs", out)
    for solver in ("SNS", "QP"):
        agreement = re.search(rf"{solver} compiled step vs numpy reference.*: (\S+) rad/s", out)
        assert agreement is not None, solver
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
