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
