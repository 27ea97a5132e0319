"""Tests of pyclik.output: an output folder is replaced whole and at once, whatever happens.

Writers race, or are killed at any step; readers must find the old run or the new one at
every instant, and the next writer must leave nothing but the target behind.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pyclik import output
from pyclik.output import replace_folder

# Replaces the folder argv[1] argv[3] times, each time with a whole run named argv[2].
WRITER = """
import sys
from pathlib import Path
from pyclik.output import replace_folder
target, label, rounds = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
for round in range(rounds):
    with replace_folder(target) as staging:
        (staging / "data").write_bytes(bytes(4096))
        (staging / "done").write_text(f"{label} {round}")
"""

# Reads argv[1]/done until argv[2] exists (once it has read it, it creates argv[3]); prints
# how many reads found it and how many did not.
READER = """
import json, sys
from pathlib import Path
done, stop, ready = Path(sys.argv[1]) / "done", Path(sys.argv[2]), Path(sys.argv[3])
found = missed = 0
while not stop.exists():
    try:
        done.read_text()
        found += 1
        ready.touch()
    except FileNotFoundError:
        missed += 1
print(json.dumps([found, missed]))
"""


def write_run(target: Path, label: str) -> None:
    with replace_folder(target) as staging:
        (staging / "data").write_bytes(bytes(4096))
        (staging / "done").write_text(label)


def test_racing_writers_all_succeed_and_a_reader_always_finds_a_whole_run(tmp_path: Path) -> None:
    target = tmp_path / "run"
    write_run(target, "first")
    stop, ready = tmp_path / "stop", tmp_path / "ready"
    reader = subprocess.Popen(
        [sys.executable, "-c", READER, str(target), str(stop), str(ready)],
        stdout=subprocess.PIPE,
        text=True,
    )
    while not ready.exists():
        assert reader.poll() is None
        time.sleep(0.01)
    writers = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER, str(target), label, "300"],
            stderr=subprocess.PIPE,
            text=True,
        )
        for label in ("a", "b")
    ]
    errors = [writer.communicate(timeout=600)[1] for writer in writers]
    stop.touch()
    found, missed = json.loads(reader.communicate(timeout=600)[0])
    assert [writer.returncode for writer in writers] == [0, 0], errors
    assert (found > 0, missed) == (True, 0)
    assert sorted(os.listdir(tmp_path)) == ["ready", "run", "stop"]
    assert (target / "done").read_text() in ("a 299", "b 299")


# Replaces argv[1] by a run "new", killing itself with SIGKILL before its argv[2]-th call
# into the system (os, fcntl, files and the exchange of folders); prints the calls it made.
# With argv[3] "no-exchange", as on a file system that cannot exchange two folders.
KILLED_WRITER = """
import errno, os, signal, sys
from pathlib import Path
from pyclik import output
target, kill_at = Path(sys.argv[1]), int(sys.argv[2])
calls = 0
def step():
    global calls
    if calls == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)
    calls += 1
def into_the_system(function):
    owner = getattr(function, "__self__", None)
    return function.__module__ in ("posix", "fcntl") or type(owner).__module__ == "_io"
def count(frame, event, function):
    if event == "c_call" and into_the_system(function):
        step()
if sys.argv[3] == "no-exchange":
    def cannot_exchange(first, second):
        raise OSError(errno.EINVAL, "Invalid argument")
    output._exchange = cannot_exchange
else:
    renameat2 = output._RENAMEAT2  # a C function, which the profiler does not see
    def counted_renameat2(*args):
        step()
        return renameat2(*args)
    output._RENAMEAT2 = counted_renameat2
sys.setprofile(count)
with output.replace_folder(target) as staging:
    (staging / "data").write_bytes(bytes(4096))
    (staging / "done").write_text("new")
sys.setprofile(None)
print(calls)
"""


@pytest.mark.parametrize("exchange", ["exchange", "no-exchange"])
@pytest.mark.parametrize("before", ["old", None], ids=["replacing", "creating"])
def test_a_writer_killed_at_any_step_loses_nothing_and_the_next_leaves_nothing(
    before: str | None, exchange: str, tmp_path: Path
) -> None:
    for kill_at in itertools.count():
        target = tmp_path / str(kill_at) / "run"
        if before is None:
            target.parent.mkdir()
        else:
            write_run(target, before)
        killed = subprocess.run(
            [sys.executable, "-c", KILLED_WRITER, str(target), str(kill_at), exchange],
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )
        if killed.returncode == 0:
            break
        assert killed.returncode == -signal.SIGKILL, killed.stderr
        left = (target / "done").read_text() if target.exists() else None
        if left is None and exchange == "no-exchange":
            # Cut between its two renames: the next writer puts the old run back before
            # anything else, even one that fails.
            with contextlib.suppress(RuntimeError), replace_folder(target):
                raise RuntimeError
            left = (target / "done").read_text() if target.exists() else None
        # The old run or the new one, whole: with an exchange, at every instant.
        assert left in ({before, "new"} if before else {None, "new"})
        if left is not None:
            assert sorted(os.listdir(target)) == ["data", "done"]
        write_run(target, "next")  # the next writer, which cleans up after the killed one
        assert os.listdir(target.parent) == ["run"]
    assert kill_at == int(killed.stdout) > 10  # every step was killed once


def test_a_ctrl_c_between_the_two_renames_of_a_swap_waits_for_the_second(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Where nothing exchanges two folders (as over NFS): the swap renames twice.
    def cannot_exchange(first: Path, second: Path) -> None:
        raise OSError(errno.EINVAL, "Invalid argument")

    rename = os.rename

    def ctrl_c_then_rename(source: Path, destination: Path) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        rename(source, destination)

    target = tmp_path / "run"
    write_run(target, "old")
    monkeypatch.setattr(output, "_exchange", cannot_exchange)
    monkeypatch.setattr(os, "rename", ctrl_c_then_rename)
    # Another thread, as numba's and the view's: the system may hand it the signal.
    done = threading.Event()
    other = threading.Thread(target=done.wait)
    other.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            write_run(target, "new")
    finally:
        done.set()
        other.join()
    monkeypatch.undo()
    assert (target / "done").read_text() == "new"
    assert os.listdir(tmp_path) == ["run"]
