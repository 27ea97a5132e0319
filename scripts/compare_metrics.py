"""Compare two ``metrics.json`` files of ``pyclik reproduce``, ignoring wall times.

Usage: ``python scripts/compare_metrics.py BEFORE/metrics.json AFTER/metrics.json``.
Exits 0 and prints ``identical`` when every value other than the timing keys is equal
(floats bit for bit), 1 with the differing keys otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

TIMING_KEYS = frozenset({"wall_time_s", "written_at"})
"""Keys whose values are wall-clock times [s] or the time of writing, different in every run."""


def differences(before: object, after: object, path: str = "") -> list[str]:
    """The dotted paths where ``before`` and ``after`` differ, timing keys left out."""
    if isinstance(before, dict) and isinstance(after, dict):
        found = []
        for key in sorted(set(before) | set(after)):
            if key in TIMING_KEYS:
                continue
            where = f"{path}.{key}" if path else key
            if key not in before or key not in after:
                found.append(f"{where}: only in {'after' if key in after else 'before'}")
            else:
                found += differences(before[key], after[key], where)
        return found
    if isinstance(before, list) and isinstance(after, list):
        if len(before) != len(after):
            return [f"{path}: {len(before)} items before, {len(after)} after"]
        return [
            d
            for i, (b, a) in enumerate(zip(before, after, strict=True))
            for d in differences(b, a, f"{path}[{i}]")
        ]
    return [] if before == after else [f"{path}: {before!r} before, {after!r} after"]


def main(argv: list[str]) -> int:
    """Compare the two files named in ``argv``; print the verdict."""
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    before, after = (json.loads(Path(name).read_text()) for name in argv)
    found = differences(before, after)
    print("identical" if not found else "\n".join(found))
    return 0 if not found else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
