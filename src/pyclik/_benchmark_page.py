"""The measured tables of the docs, written by the scripts that measure them.

A page holds each script's table between two markers of the script's section name,
``<!-- NAME: begin -->`` and ``<!-- NAME: end -->``. A script opens its section before it
measures anything (:func:`open_section`: a page without that pair of markers, exactly once
each and in order, is refused then, not after minutes of measuring), formats its table
once, and :meth:`Section.publish` prints that text and writes it between the markers,
headed by the command, the date (UTC), the machine and its speed at the start and the end
(:func:`machine_reference_us`). Everything else on the page is kept byte for byte.

Shared by the scripts of ``benchmarks/`` and ``scripts/`` and by the package's stress
suites, which is why it lives in the package.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import NoReturn

import numpy as np

from pyclik.errors import ConfigError, PyclikError
from pyclik.files import read_text
from pyclik.output import replace_file

DOCS = Path(__file__).resolve().parents[2] / "docs"
"""The docs of the checkout this pyclik is imported from (absent in an installed wheel)."""

BENCHMARKS_PAGE = DOCS / "benchmarks.md"
"""The benchmarks page, where most sections are."""

ARCHITECTURE_PAGE = DOCS / "architecture.md"
"""The architecture page, whose design sections hold the measurements they argue from."""

PACKAGES = ("numpy", "numba")
"""The packages whose versions every heading names, before a script's own."""

REFERENCE_CALLS = 300
"""Timed calls of the machine reference's computation, whose median it is."""

REFERENCE_SIZE = 40
"""The side of the machine reference's square matrices."""


def machine_reference_us() -> float:
    """The machine's speed now: the median time [µs] of one fixed numpy computation.

    The benchmarks' machine is shared, and it runs in phases: for seconds to minutes every
    computation takes about 1.4 times as long. A step time alone cannot tell a run in such
    a phase from code that got slower; this reference, measured beside it, can: it is the
    same computation on the same inputs whatever pyclik's code does. The computation is a
    product of two seeded 40 × 40 matrices and the Cholesky factor of ``A Aᵀ + 40 I``,
    :data:`REFERENCE_CALLS` times after a few untimed calls (about 5 ms in all,
    :func:`median_us`).

    Returns:
        The median of the calls' times [µs].
    """
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((2, REFERENCE_SIZE, REFERENCE_SIZE))
    shift = REFERENCE_SIZE * np.eye(REFERENCE_SIZE)

    def computation() -> None:
        np.dot(a, b)
        np.linalg.cholesky(a @ a.T + shift)

    # Warm-up: the first calls pay for cold caches, not the machine's speed.
    return median_us(computation, REFERENCE_CALLS, warm_up=10)


def median_us(call: Callable[[], object], calls: int, warm_up: int = 5) -> float:
    """The median time [µs] of ``calls`` calls of ``call``, after ``warm_up`` untimed ones."""
    for _ in range(warm_up):
        call()
    samples = np.empty(calls)
    for k in range(calls):
        started = time.perf_counter_ns()
        call()
        samples[k] = time.perf_counter_ns() - started
    return float(np.median(samples)) / 1e3


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of section ``name``."""
    return f"<!-- {name}: begin -->", f"<!-- {name}: end -->"


def _marker_positions(document: str, name: str, page: Path) -> tuple[int, int]:
    """Where the begin marker starts and the end marker ends in ``document``.

    Raises:
        ConfigError: Unless each marker is there exactly once, the begin before the end.
    """
    begin, end = markers(name)
    for marker in (begin, end):
        count = document.count(marker)
        if count != 1:
            found = "is missing" if count == 0 else f"is there {count} times"
            raise ConfigError(f"{page}: the marker {marker} {found}; expected it once")
    start, stop = document.index(begin), document.index(end)
    if stop < start:
        raise ConfigError(f"{page}: the marker {end} comes before {begin}")
    return start, stop + len(end)


def replace_section(document: str, name: str, block: str, page: Path) -> str:
    """``document`` with what is between section ``name``'s markers replaced by ``block``.

    The markers stay, each on a line of its own around ``block``; the rest is unchanged.

    Args:
        document: The page's text.
        name: The section's name.
        block: Its new Markdown.
        page: The page's path, for the messages.

    Raises:
        ConfigError: Unless each marker is there exactly once, the begin before the end.
    """
    start, stop = _marker_positions(document, name, page)
    begin, end = markers(name)
    inside = block.strip("\n")
    return f"{document[:start]}{begin}\n{inside}\n{end}{document[stop:]}"


def check_section(page: Path, name: str) -> None:
    """Raise :class:`ConfigError` unless ``page`` has section ``name``'s markers once each."""
    _marker_positions(read_text(page, "Markdown"), name, page)


def write_section(page: Path, name: str, block: str) -> None:
    """Replace section ``name`` of ``page`` by ``block``, the page swapped in whole.

    Raises:
        ConfigError: If the page cannot be read or its markers are missing or repeated.
        PyclikError: If the page cannot be written.
    """
    text = replace_section(read_text(page, "Markdown"), name, block, page)
    with replace_file(page, "--docs") as staging:
        staging.write_bytes(text.encode("utf-8"))


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions(packages: Sequence[str]) -> str:
    """``name version`` of each distribution, or ``name not installed``, comma-separated."""
    found = []
    for package in packages:
        try:
            found.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:
            found.append(f"{package} not installed")
    return ", ".join(found)


def add_page_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--docs PATH`` and ``--no-write``, which :func:`open_section` reads."""
    parser.add_argument(
        "--docs",
        type=Path,
        help="the page the table is written into (default: this checkout's page for it)",
    )
    parser.add_argument("--no-write", action="store_true", help="print the table, write no page")


@dataclass
class Section:
    """Where one script's table goes, and what its heading says about the run.

    Attributes:
        name: The section's name in its markers.
        page: The page written, or None to print only.
        command: The command as typed, for the heading.
        packages: The distributions whose versions the heading names.
        started: When the run started (UTC).
        load_at_start: The 1-minute load average then.
        reference_at_start: :func:`machine_reference_us` then [µs].
        note: Why the page is not written, printed after the table; empty if it is.
    """

    name: str
    page: Path | None
    command: str
    packages: tuple[str, ...]
    started: datetime = field(default_factory=lambda: datetime.now(UTC))
    load_at_start: float = field(default_factory=lambda: os.getloadavg()[0])
    reference_at_start: float = field(default_factory=machine_reference_us)
    note: str = ""

    def heading(self) -> str:
        """The command, the start (UTC), the machine, its load and speed at the start and now.

        The speed is :func:`machine_reference_us`, measured again here (about 5 ms).
        """
        return (
            f"`{self.command}`, {self.started:%Y-%m-%d %H:%M} UTC, {cpu_model()}, "
            f"{os.cpu_count()} cores, Python {platform.python_version()}, "
            f"{versions(self.packages)}; load average {self.load_at_start:.1f} at the start, "
            f"{os.getloadavg()[0]:.1f} at the end; machine reference "
            f"{self.reference_at_start:.1f} µs at the start, {machine_reference_us():.1f} µs "
            "at the end (`pyclik._benchmark_page.machine_reference_us`)."
        )

    def publish(self, body: str, details: str = "") -> str:
        """Print the heading and ``body`` and write that same text into the page.

        Args:
            body: The section's Markdown (tables and notes), formatted once by the script.
            details: A sentence of the run's own settings, appended to the heading.

        Returns:
            The text printed and written.
        """
        heading = f"{self.heading()} {details}".rstrip()
        table = body.strip("\n")
        text = f"{heading}\n\n{table}\n"
        print(text, flush=True)
        if self.page is not None:
            try:
                write_section(self.page, self.name, text)
            except PyclikError as exc:
                _refuse(exc)
            print(f"written to {self.page} (section {self.name})")
        elif self.note:
            print(self.note)
        return text


def open_section(
    arguments: argparse.Namespace,
    name: str,
    command: str,
    argv: Sequence[str] | None = None,
    *,
    page: Path = BENCHMARKS_PAGE,
    packages: Sequence[str] = (),
) -> Section:
    """Section ``name`` of the page, checked before anything is measured.

    With ``--no-write`` nothing is written; with ``--docs PATH`` that page is; without
    either, ``page``, or nothing (with a note) when this pyclik is not a checkout with docs.
    A page without the section's markers, once each, ends the process: one line on stderr,
    exit status 2 (as does a page that cannot be written, after the table is printed).

    Args:
        arguments: The parsed arguments, with those of :func:`add_page_arguments`.
        name: The section's name in its markers.
        command: How the script is called, without its arguments
            (``python benchmarks/bench.py``).
        argv: The arguments it was given (default ``sys.argv[1:]``).
        page: The page the section is on in this checkout.
        packages: Distributions the heading names besides :data:`PACKAGES`.
    """
    given = sys.argv[1:] if argv is None else list(argv)
    section = Section(
        name,
        arguments.docs if arguments.docs is not None else page,
        shlex.join([*shlex.split(command), *given]),
        (*PACKAGES, *packages),
    )
    if arguments.no_write:
        section.page = None
    elif arguments.docs is None and not page.is_file():
        section.page, section.note = None, f"{page} does not exist: the table is not written"
    if section.page is not None:
        try:
            check_section(section.page, name)
        except PyclikError as exc:
            _refuse(exc)
    return section


def _refuse(exc: PyclikError) -> NoReturn:
    """End the process on a page it cannot write: one line on stderr, exit status 2."""
    print(f"error: {exc} (--no-write prints the table only)", file=sys.stderr)
    raise SystemExit(2)
