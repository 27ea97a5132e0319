"""Output folders and files written all or nothing, checked before any compute.

:func:`check_folder` and :func:`check_file` raise :class:`~pyclik.errors.PyclikError`
before a command computes anything: a target that is a file (or a folder), lies under a
file, or cannot be written. :func:`replace_folder` writes into a temporary folder beside the
target and swaps it in at once, so the target holds either the old run or the new one at
every instant, never a mix; :func:`replace_file` does the same for one file.
:class:`ProgressBar` shows long work on the terminal.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import glob
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import cast

from pyclik.errors import PyclikError


def _check_parent(target: Path, name: str) -> None:
    """Raise unless the nearest existing folder above ``target`` is a writable folder."""
    for ancestor in target.absolute().parents:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise PyclikError(f"{name} {target}: {ancestor} is a file, not a folder")
            if not os.access(ancestor, os.W_OK | os.X_OK):
                raise PyclikError(f"{name} {target}: cannot write in {ancestor}")
            return


def check_folder(target: Path, name: str = "--out") -> None:
    """Raise unless ``target`` can be created or replaced as an output folder.

    Args:
        target: The folder.
        name: What the user called it, for the message.
    """
    if target.exists() and not target.is_dir():
        raise PyclikError(f"{name} {target}: expected a folder, got a file")
    _check_parent(target, name)


def check_file(target: Path, name: str = "--out") -> None:
    """Raise unless ``target`` can be created or replaced as an output file."""
    if target.is_dir():
        raise PyclikError(f"{name} {target}: expected a file, got a folder")
    _check_parent(target, name)


def _find_renameat2() -> Callable[..., int] | None:
    """Linux's ``renameat2`` from the C library (glibc 2.28 and later), or ``None``."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p]
    renameat2.argtypes += [ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    return cast(Callable[..., int], renameat2)


_RENAMEAT2 = _find_renameat2()
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_CANNOT_EXCHANGE = {errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP}
"""What ``renameat2`` answers where the system or the file system cannot exchange."""


def _exchange(first: Path, second: Path) -> None:
    """Swap the two paths in one step (``renameat2(RENAME_EXCHANGE)``).

    Raises:
        FileNotFoundError: If either is missing.
        OSError: Of an errno in :data:`_CANNOT_EXCHANGE` where this cannot be done.
    """
    if _RENAMEAT2 is None:
        raise OSError(errno.ENOSYS, "renameat2 is not available")
    if _RENAMEAT2(_AT_FDCWD, bytes(first), _AT_FDCWD, bytes(second), _RENAME_EXCHANGE):
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), str(first), None, str(second))


@contextlib.contextmanager
def _locked(folder: Path, blocking: bool = True) -> Iterator[bool]:
    """An exclusive ``flock`` of ``folder`` while in the block; yields whether it holds it.

    Without ``blocking``, a folder locked by another process yields ``False`` at once. A
    folder that is gone, or on a file system without locks (some network ones), yields
    ``False`` too.
    """
    try:
        handle = os.open(folder, os.O_RDONLY)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
            held = True
        except OSError:
            held = False
        yield held
    finally:
        os.close(handle)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the block is done, then act as they would have.

    At Python's level, where their handlers run (in the main thread, whichever thread the
    system gave the signal to); off the main thread, which cannot set handlers, they do not
    wait.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []

    def arrive(signum: int, frame: FrameType | None) -> None:
        arrived.append(signum)

    previous = {
        signum: signal.signal(signum, arrive)
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    }
    try:
        yield
    finally:
        for signum, handler in previous.items():
            # None: a handler set outside Python, which cannot be put back; the default's.
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        for waited in arrived:
            signal.raise_signal(waited)


def _recover(target: Path) -> None:
    """Undo what writers of ``target`` that died left behind; under the folder's lock.

    A temporary folder whose writer holds no lock on it any more is removed. An old run
    set aside by a two-step swap that was cut between its steps is put back if the target
    is missing, else removed. (A writer that is alive holds its folder's lock; the parent
    folder's lock keeps out the two-step swaps and the creation of temporary folders.)
    """
    pattern = glob.escape(f".{target.name}.")
    for aside in sorted(target.parent.glob(f"{pattern}prev-*")):
        if target.exists():
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.rename(aside, target)
    for staging in target.parent.glob(f"{pattern}new-*"):
        with _locked(staging, blocking=False) as abandoned:
            pass
        if abandoned:
            shutil.rmtree(staging, ignore_errors=True)


def _swap_in(staging: Path, target: Path) -> None:
    """Put ``staging`` at ``target`` at once; ``staging`` then holds the old target, if any.

    One exchange of the two where the system can: at every instant ``target`` holds the
    old run or the new one. A writer that made ``target`` meanwhile is exchanged with.
    """
    while True:
        try:
            _exchange(staging, target)
            return
        except FileNotFoundError:
            pass  # no target yet
        except OSError as exc:
            if exc.errno not in _CANNOT_EXCHANGE:
                raise
            _swap_in_two_steps(staging, target)
            return
        try:
            os.rename(staging, target)
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise


def _swap_in_two_steps(staging: Path, target: Path) -> None:
    """:func:`_swap_in` where nothing exchanges two folders: old run aside, new run in.

    Under the folder's lock, so that writers take turns, and with the signals that end a
    command held, so that only a kill can cut it between its steps; :func:`_recover`
    then puts the old run back at the next start.
    """
    with _locked(target.parent), _signals_held():
        if not target.exists():
            os.rename(staging, target)
            return
        aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.prev-", dir=target.parent))
        os.rename(target, aside)
        os.rename(staging, target)
        os.rename(aside, staging)


def describe(exc: OSError) -> str:
    """What the system said of a failed operation, and of which file if it said so."""
    return f"{exc.strerror}: {exc.filename}" if exc.filename else str(exc.strerror or exc)


@contextlib.contextmanager
def _failures_named(target: Path, name: str) -> Iterator[None]:
    """A failure to write ``target`` (a full disk) as a :class:`PyclikError` naming it."""
    try:
        yield
    except BrokenPipeError:
        raise  # stdout's, not the target's
    except OSError as exc:
        raise PyclikError(f"{name} {target}: cannot write ({describe(exc)})") from exc


@contextlib.contextmanager
def replace_folder(target: Path, name: str = "--out") -> Iterator[Path]:
    """A temporary folder to write into; on success it replaces ``target`` as a whole.

    The swap is one step (see :func:`_swap_in`); any number of processes may replace one
    target at once, and the last to finish stays. On an exception (SIGTERM and SIGHUP
    among them, where the CLI turns them into exceptions) the temporary folder is removed
    and ``target`` is left as it was. A writer killed outright leaves its temporary
    folder, which the next writer of ``target`` removes.

    Args:
        target: The folder to replace.
        name: What the user called it, for the messages.

    Raises:
        PyclikError: If writing the folder failed (a full disk), naming ``target``.
    """
    target = target.absolute()
    with _failures_named(target, name):
        target.parent.mkdir(parents=True, exist_ok=True)
        with _locked(target.parent):
            _recover(target)
            staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=target.parent))
            # Locked until the swap: what tells another writer's _recover this one lives.
            claim = os.open(staging, os.O_RDONLY)
            with contextlib.suppress(OSError):  # no locks on this file system
                fcntl.flock(claim, fcntl.LOCK_EX)
        try:
            yield staging
            _swap_in(staging, target)
        finally:
            # The unfinished run, or the old one swapped out.
            shutil.rmtree(staging, ignore_errors=True)
            os.close(claim)


@contextlib.contextmanager
def replace_file(target: Path, name: str = "--out") -> Iterator[Path]:
    """A temporary path beside ``target`` (same suffix); on success it replaces ``target``.

    Raises:
        PyclikError: If writing the file failed (a full disk), naming ``target``.
    """
    with _failures_named(target, name):
        target.absolute().parent.mkdir(parents=True, exist_ok=True)
        handle, path = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=target.suffix, dir=target.absolute().parent
        )
        os.close(handle)
        staging = Path(path)
        try:
            yield staging
            os.replace(staging, target)
        finally:
            staging.unlink(missing_ok=True)


class ProgressBar:
    """A progress bar on stderr, drawn only on a terminal and once a task has run a while.

    Args:
        task: What is shown before the bar.
        unit: What ``done`` and ``total`` count.
    """

    DELAY = 2.0
    """Seconds before the bar appears: short tasks print nothing [s]."""

    def __init__(self, task: str, unit: str) -> None:
        self.task = task
        self.unit = unit
        self.started = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        """Draw the bar at ``done`` of ``total`` units."""
        if not sys.stderr.isatty():
            return
        if not self.shown and time.perf_counter() - self.started < self.DELAY and done < total:
            return
        self.shown = True
        width = 30
        filled = round(width * done / total)
        end = "\n" if done == total else ""
        bar = "#" * filled + "." * (width - filled)
        line = f"\r  {self.task} [{bar}] {done:,}/{total:,} {self.unit}"
        print(line, end=end, file=sys.stderr, flush=True)
