"""Seeded random mutations of valid inputs, run through the command line, and their judge.

The CLI promises three outcomes (``pyclik.cli.main``): exit 0 with finite outputs, exit 1
with a verdict (a run that did not track, an IK target with no solution), or exit 2 with
one line on stderr. Anything else — a traceback, another exit status, a hang, a NaN in a
written ``metrics.json`` — breaks it. :func:`cases` draws commands on mutated copies of
files the project ships or writes (a simulation file, motion files through ``simulate``'s
neighbours, a URDF, a run's CSV and ``metrics.json``) and hostile flag values;
:class:`Runner` runs each in a process of its own and :func:`judge` says what broke.

Each case runs in a child forked from one warm server process (``python tests/fuzzing.py
--serve``), which imported pyclik and loaded its compiled kernels once: a case then costs
its own work, not the 1–2 s of a fresh interpreter. The child is a real process (its exit
status, its stderr, its signals), with its address space capped so that an allocation that
would take the machine ends in MemoryError, which the judge sees as the traceback it is.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import resource
import select
import shutil
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

MEMORY_CAP = 6 * 1024**3
"""Address-space limit of a case [bytes]: past it an allocation raises MemoryError."""

CASE_TIMEOUT = 90.0
"""A case still running after this long [s] is a hang."""

HOSTILE_NUMBERS = (
    "nan",
    ".nan",
    "inf",
    "-inf",
    ".inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "-1",
    "1e12",
    "1e9",
    "1e-9",
    "3",
    "0x10",
    "1_000",
    "'12'",
    "true",
    "null",
    "[]",
    "{}",
    "[1, 2]",
    "-" * 1000 + "1",
    "+".join(["1"] * 20_000),
    "(" * 500 + "1" + ")" * 500,
    "2**2**2**2**2",
    "'" + "x" * 200_000 + "'",
    "\u00e9\u00e8",
)
"""Values a careless or hostile file or flag may hold where a number belongs."""

HOSTILE_BYTES = (b"\xff", b"\x00", b"\n", b",", b'"', b"\t", b"- ", b"{", b"]", b"\xc3(")


@dataclass(frozen=True)
class Case:
    """One command on files written into a fresh folder.

    Attributes:
        name: What was mutated, for the report.
        argv: The arguments of ``pyclik`` (relative paths inside the case's folder).
        files: File name → content, written before the run.
        out: The output folder a successful run writes, if any (relative).
    """

    name: str
    argv: tuple[str, ...]
    files: dict[str, bytes] = field(default_factory=dict)
    out: str | None = None


@dataclass(frozen=True)
class Outcome:
    """What a case did: its exit status (None for a hang), stdout, stderr and its folder."""

    status: int | None
    stdout: str
    stderr: str
    folder: Path
    seconds: float


def _mutate_yaml(text: str, rng: random.Random) -> str:
    """One to three token-level changes of a YAML document."""
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        kind = rng.random()
        index = rng.randrange(len(lines))
        line = lines[index]
        numbers = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", line))
        if kind < 0.5 and numbers:
            match = rng.choice(numbers)
            value = rng.choice(HOSTILE_NUMBERS)
            lines[index] = line[: match.start()] + value + line[match.end() :]
        elif kind < 0.6:
            del lines[index]
        elif kind < 0.7:
            lines.insert(index, line)  # a duplicated key or item
        elif kind < 0.8 and ":" in line:
            key, _, _ = line.partition(":")
            lines[index] = f"{key}: {rng.choice(HOSTILE_NUMBERS)}"
        elif kind < 0.9:
            lines[index] = "  " * rng.randint(0, 4) + line.lstrip()
        else:
            cut = rng.randrange(len(line) + 1)
            lines[index] = line[:cut] + rng.choice(HOSTILE_BYTES).decode("latin-1") + line[cut:]
    return "\n".join(lines) + "\n"


def _mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    """Byte-level damage: a cut, a flipped or inserted byte, a duplicated or dropped span."""
    buffer = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        kind = rng.random()
        where = rng.randrange(len(buffer) + 1)
        if kind < 0.2:
            del buffer[where:]
        elif kind < 0.45 and buffer:
            buffer[min(where, len(buffer) - 1)] ^= 1 << rng.randrange(8)
        elif kind < 0.7:
            buffer[where:where] = rng.choice(HOSTILE_BYTES)
        elif kind < 0.85:
            span = buffer[where : where + rng.randint(1, 200)]
            buffer[where:where] = span
        else:
            del buffer[where : where + rng.randint(1, 200)]
        if not buffer:
            break
    return bytes(buffer)


def _mutate_csv(text: str, rng: random.Random) -> str:
    """Cell-level damage of a run CSV: hostile cells, rows, times, headers."""
    lines = text.splitlines()
    header, rows = lines[0], lines[1:]
    kind = rng.random()
    if kind < 0.3 and rows:
        index = rng.randrange(len(rows))
        cells = rows[index].split(",")
        cells[rng.randrange(len(cells))] = rng.choice(
            ("nan", "inf", "-inf", "", "x", "1e999", "9" * 400, "\u00e9")
        )
        rows[index] = ",".join(cells)
    elif kind < 0.4 and rows:
        rows = rows[::-1]  # time runs backwards
    elif kind < 0.5 and rows:
        rows = [rows[0]] * len(rows)  # a constant time
    elif kind < 0.6:
        names = header.split(",")
        names[rng.randrange(len(names))] = rng.choice(names)
        header = ",".join(names)  # a duplicated (or lost) column
    elif kind < 0.7 and rows:
        rows = rows[: rng.randrange(len(rows))]
    elif kind < 0.8 and rows:
        index = rng.randrange(len(rows))
        rows[index] = ",".join(rows[index].split(",")[: rng.randint(0, 5)])
    else:
        return _mutate_bytes((header + "\n" + "\n".join(rows) + "\n").encode(), rng).decode(
            "latin-1"
        )
    return header + "\n" + "\n".join(rows) + "\n"


FLAG_VALUES: dict[str, tuple[str, ...]] = {
    "--rate": ("nan", "inf", "0", "-100", "1e-6", "1e9", "1e12", "abc"),
    "--duration": ("nan", "inf", "0", "-1", "1e12", "1e-9"),
    "--time": ("nan", "inf", "-1", "1e12", "0"),
    "--gains": ("nan", "inf", "-1", "1e12", "kp3", "1 2", "0"),
    "--damping-sq": ("nan", "inf", "-1", "1e300"),
    "--velocity-limit": ("nan", "0", "-1", "inf", "1e-300"),
    "--acceleration-limit": ("nan", "0", "-1", "inf"),
    "--bandwidth": ("nan", "0", "-5", "inf", "1e300"),
    "--limit": ("joint1=nan:1", "joint1=1:0", "joint9=0:1", "joint1=0", "joint1=-" * 3 + "1:2"),
}
"""Hostile values of ``pyclik simulate``'s number flags (some need others to apply)."""


def _simulate_flags(rng: random.Random) -> tuple[str, ...]:
    flag = rng.choice(sorted(FLAG_VALUES))
    value = rng.choice(FLAG_VALUES[flag])
    extra: tuple[str, ...] = ()
    if flag in ("--bandwidth",):
        extra = ("--plant", "servo")
    if flag == "--acceleration-limit":
        extra = ("--solver", "sns")
    values = tuple(value.split(" ")) if flag == "--gains" else (value,)
    return ("simulate", "--out", "out", "--time", "1", *extra, flag, *values)


def _panda_urdf() -> bytes:
    """The Panda's URDF from example-robot-data (a test dependency, on disk)."""
    from helpers import PANDA_URDF

    return PANDA_URDF.read_bytes()


def cases(count: int, seed: int, run_folder: Path) -> Iterator[Case]:
    """``count`` cases drawn from ``seed``: mutated files and flags, through the CLI.

    Args:
        count: How many.
        seed: The draw's seed: the same seed, the same cases.
        run_folder: A run written by ``pyclik simulate`` (``timeseries.csv``,
            ``metrics.json``), whose files the run-file cases mutate.
    """
    rng = random.Random(seed)
    config = (EXAMPLES / "paper_set2_kp2.yaml").read_text()
    csv_text = (run_folder / "timeseries.csv").read_text()
    metrics = (run_folder / "metrics.json").read_bytes()
    urdf = _panda_urdf()
    makers: list[Callable[[], Case]] = [
        lambda: Case(
            "config",
            ("simulate", "--config", "sim.yaml", "--out", "out", "--time", "1"),
            {"sim.yaml": _mutate_yaml(config, rng).encode("latin-1", "replace")},
            "out",
        ),
        lambda: Case(
            "config bytes",
            ("simulate", "--config", "sim.yaml", "--out", "out", "--time", "1"),
            {"sim.yaml": _mutate_bytes(config.encode(), rng)},
            "out",
        ),
        lambda: Case("flags", _simulate_flags(rng), {}, "out"),
        lambda: Case(
            "run csv",
            ("plot", "run.csv", "--out", "run.png"),
            {"run.csv": _mutate_csv(csv_text, rng).encode("latin-1", "replace")},
        ),
        lambda: Case(
            "run folder",
            ("animate", "run", "--out", "still.png"),
            {
                "run/timeseries.csv": _mutate_csv(csv_text, rng).encode("latin-1", "replace"),
                "run/metrics.json": _mutate_bytes(metrics, rng) if rng.random() < 0.5 else metrics,
            },
        ),
    ]
    makers.append(
        lambda: Case(
            "urdf",
            (
                "ik",
                "--urdf",
                "robot.urdf",
                "--base",
                "panda_link0",
                "--tip",
                "panda_link8",
                "--position",
                "0.4",
                "0.1",
                "0.5",
                "--rpy",
                "3.1",
                "0",
                "0",
            ),
            {
                "robot.urdf": _mutate_bytes(urdf, rng)
                if rng.random() < 0.5
                else _mutate_yaml(urdf.decode(), rng).encode("latin-1", "replace")
            },
        )
    )
    for _ in range(count):
        yield rng.choice(makers)()


def judge(case: Case, outcome: Outcome) -> str | None:
    """What ``outcome`` broke of the CLI's promise, or None when it kept it."""
    if outcome.status is None:
        return f"hang (still running after {CASE_TIMEOUT:g} s)"
    if "Traceback (most recent call last)" in outcome.stderr:
        return "traceback:\n" + outcome.stderr[-3000:]
    lines = [
        line
        for line in outcome.stderr.splitlines()
        if line.strip() and not line.startswith("pyclik: warning:")
    ]
    if outcome.status == 2:
        usage = [line for line in lines if line.startswith("usage:") or line.startswith(" ")]
        errors = [line for line in lines if line not in usage]
        if len(errors) != 1 or "error" not in errors[0]:
            return f"exit 2 without one error line: {lines[:8]}"
        return None
    if outcome.status == 1:
        if "Verdict:" in outcome.stdout or any(line.startswith("pyclik: ") for line in lines):
            return None
        return f"exit 1 without a verdict: stderr {lines[:8]}"
    if outcome.status != 0:
        return f"exit {outcome.status}: {lines[-8:]}"
    if lines:
        return f"exit 0 with stderr lines: {lines[:8]}"
    if case.out is not None:
        path = outcome.folder / case.out / "metrics.json"
        if not path.is_file():
            return "exit 0 without metrics.json"
        text = path.read_text()
        if re.search(r"\b(NaN|Infinity)\b", text):
            return "exit 0 with a non-finite number in metrics.json"
        if not _all_finite(json.loads(text)):
            return "exit 0 with a non-finite number in metrics.json"
    return None


def _all_finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_all_finite(v) for v in value)
    return True


class Runner:
    """A warm server process that forks one child per case (module docstring).

    Args:
        folder: Where each case gets a folder of its own.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.folder.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT / "src"))
        self._server = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--serve", str(folder)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        ready = self._read_line(600.0)
        if ready != "ready":
            raise RuntimeError(f"the fuzz server did not start: {ready!r}")
        self._count = 0

    def _read_line(self, timeout: float) -> str:
        assert self._server.stdout is not None
        readable, _, _ = select.select([self._server.stdout], [], [], timeout)
        if not readable:
            raise RuntimeError("the fuzz server did not answer")
        return self._server.stdout.readline().strip()

    def run(self, case: Case) -> Outcome:
        """Run ``case`` in a fresh folder; the server kills it after :data:`CASE_TIMEOUT`."""
        self._count += 1
        folder = self.folder / f"case{self._count:05d}"
        folder.mkdir()
        for name, content in case.files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(content)
        assert self._server.stdin is not None
        self._server.stdin.write(json.dumps({"folder": str(folder), "argv": case.argv}) + "\n")
        self._server.stdin.flush()
        answer = json.loads(self._read_line(CASE_TIMEOUT + 60.0))
        return Outcome(
            status=answer["status"],
            stdout=(folder / ".stdout").read_text(errors="replace"),
            stderr=(folder / ".stderr").read_text(errors="replace"),
            folder=folder,
            seconds=answer["seconds"],
        )

    def close(self) -> None:
        """End the server."""
        if self._server.stdin is not None:
            self._server.stdin.close()
        try:
            self._server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._server.kill()
            self._server.wait()


def _child(folder: Path, argv: list[str]) -> None:
    """In the forked child: run ``pyclik argv`` in ``folder`` as the console script would."""
    os.chdir(folder)
    for fd, name in ((1, ".stdout"), (2, ".stderr")):
        handle = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(handle, fd)
        os.close(handle)
    sys.stdin = open(os.devnull)  # noqa: SIM115  # the child's whole life
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from pyclik.cli import main

    try:
        status: object = main(argv)
    except SystemExit as exc:
        status = exc.code
    except BaseException:
        traceback.print_exc()
        status = 1
    if status is None:
        status = 0
    elif not isinstance(status, int):
        print(status, file=sys.stderr)
        status = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _warm_up(folder: Path) -> None:
    """Load what the cases run (the compiled kernels, matplotlib) once, before forking."""
    from pyclik.cli import main

    warm = folder / "warm-up"
    with open(os.devnull, "w") as sink:
        saved = os.dup(1), os.dup(2)
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            main(["simulate", "--out", str(warm), "--time", "0.5"])
            main(["simulate", "--out", str(warm), "--time", "0.5", "--solver", "sns"])
            main(["plot", str(warm / "timeseries.csv"), "--out", str(warm / "again.png")])
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
    shutil.rmtree(warm, ignore_errors=True)


def serve(folder: Path) -> None:
    """The server's loop: a case per line of stdin, its status per line of stdout."""
    _warm_up(folder)
    print("ready", flush=True)
    for line in sys.stdin:
        request = json.loads(line)
        started = time.monotonic()
        pid = os.fork()
        if pid == 0:
            try:
                _child(Path(request["folder"]), list(request["argv"]))
            finally:
                os._exit(70)
        status: int | None = None
        while True:
            done, code = os.waitpid(pid, os.WNOHANG)
            if done:
                status = os.waitstatus_to_exitcode(code)
                break
            if time.monotonic() - started > CASE_TIMEOUT:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                break
            time.sleep(0.01)
        seconds = time.monotonic() - started
        print(json.dumps({"status": status, "seconds": seconds}), flush=True)


def _fix_the_clock(path: Path) -> None:
    """Give the seed run's metrics.json a fixed time of writing, so a seed draws the same cases."""
    record = json.loads(path.read_text())
    record["written_at"] = "2026-01-01T00:00:00+00:00"
    path.write_text(json.dumps(record, indent=2) + "\n")


def fuzz(count: int, seed: int, folder: Path, progress: bool = False) -> list[str]:
    """Run ``count`` cases of ``seed`` in ``folder``; return a line per broken promise."""
    runner = Runner(folder)
    failures = []
    try:
        seed_run = runner.run(Case("seed", ("simulate", "--out", "out", "--time", "2")))
        if seed_run.status != 0:
            raise RuntimeError(f"the seed run failed: {seed_run.stderr}")
        _fix_the_clock(seed_run.folder / "out" / "metrics.json")
        for number, case in enumerate(cases(count, seed, seed_run.folder / "out"), 1):
            outcome = runner.run(case)
            problem = judge(case, outcome)
            if problem is not None:
                failures.append(f"{case.name}: pyclik {' '.join(case.argv)[:200]}\n  {problem}")
            else:
                shutil.rmtree(outcome.folder, ignore_errors=True)
            if progress and number % 50 == 0:
                print(f"{number}/{count} cases, {len(failures)} broke the promise", flush=True)
    finally:
        runner.close()
    return failures


def main() -> int:
    """``python tests/fuzzing.py --cases N [--seed S] [--folder F]``: fuzz, print, exit 1 on any."""
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--folder", help="keep the failing cases' folders here")
    parser.add_argument("--serve", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(Path(args.serve))
        return 0
    folder = Path(args.folder or tempfile.mkdtemp(prefix="pyclik-fuzz-"))
    failures = fuzz(args.cases, args.seed, folder, progress=True)
    for line in failures:
        print(line)
    print(f"{len(failures)} of {args.cases} cases broke the promise; folders in {folder}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
