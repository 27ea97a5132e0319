"""Seeded mutations of valid files and flags through the CLI keep its three outcomes.

A hundred cases here (``PYCLIK_FUZZ_CASES``, default 100); ``make fuzz`` runs thousands.
The cases and the judge are in tests/fuzzing.py.
"""

from __future__ import annotations

import os
from pathlib import Path

from fuzzing import fuzz

CASES = int(os.environ.get("PYCLIK_FUZZ_CASES", "100"))
SEED = int(os.environ.get("PYCLIK_FUZZ_SEED", "20261224"))


def test_mutated_inputs_end_in_a_verdict_or_one_line(tmp_path: Path) -> None:
    failures = fuzz(CASES, SEED, tmp_path)
    assert not failures, f"{len(failures)} of {CASES} cases broke the promise:\n" + "\n".join(
        failures[:15]
    )
