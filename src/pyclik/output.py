"""Output folders and files written all or nothing, checked before any compute.

:func:`check_folder` and :func:`check_file` raise :class:`~pyclik.errors.PyclikError`
before a command computes anything: a target that is a file (or a folder), lies under a
file, or cannot be written. :func:`replace_folder` writes into a temporary folder beside the
target and swaps it in by renames, so the target holds either the old run or the new one,
never a mix; :func:`replace_file` does the same for one file.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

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


@contextlib.contextmanager
def replace_folder(target: Path) -> Iterator[Path]:
    """A temporary folder to write into; on success it replaces ``target`` as a whole.

    On an exception the temporary folder is removed and ``target`` is left as it was.
    """
    target = target.absolute()
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=target.parent))
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if target.exists():
        retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.replace(target, retired / target.name)
        os.replace(staging, target)
        shutil.rmtree(retired, ignore_errors=True)
    else:
        os.replace(staging, target)


@contextlib.contextmanager
def replace_file(target: Path) -> Iterator[Path]:
    """A temporary path beside ``target`` (same suffix); on success it replaces ``target``."""
    target.absolute().parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=target.suffix, dir=target.absolute().parent
    )
    os.close(handle)
    staging = Path(name)
    try:
        yield staging
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    os.replace(staging, target)
