"""Where chunks of independent runs execute: in this process, or over a Ray cluster.

A long job (the stress suite's groups of runs, IK over a large target set) is cut into
chunks, each a compiled batch that depends on its arguments alone, its seeds included. So
the same chunks give the same results bit for bit wherever they run, and an executor only
decides where: :class:`LocalExecutor` runs them one after the other in this process (each
batch spread over the cores by numba), :class:`RayExecutor` sends them to the workers of a
Ray cluster, one CPU each, and gathers the results as they finish.

Ray is an extra (``pip install 'pyclik[cluster]'``), imported only when a
:class:`RayExecutor` is made. Its nodes need pyclik installed (the same version) and, so
that the first chunk of each worker loads the compiled kernels rather than compiling them,
``pyclik warmup`` run once on each node after the install.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, Protocol, Self, TypeVar

from pyclik.errors import ClusterError, InvalidInputError, PyclikError

Result = TypeVar("Result")

ChunkProgress = Callable[[int, int], None]
"""Called with the chunks done and the chunks in all, as each chunk finishes."""

EXTRA = "pip install 'pyclik[cluster]'"
"""How to install Ray with the version pyclik needs."""

LOCAL = "local"
"""The address that starts Ray on this machine instead of joining a running cluster."""

CONNECT_TIMEOUT = 10.0
"""Longest wait for a cluster's address to accept a connection [s]."""

MAX_RETRIES = 3
"""Times a chunk is run again after its worker or node died under it."""

TASK_CPUS = 1
"""CPUs each chunk takes on a worker; its batch runs on that many threads."""


class Executor(Protocol):
    """Runs a function over chunks of arguments and returns the results in chunk order."""

    def map(
        self,
        function: Callable[..., Result],
        chunks: Sequence[tuple[Any, ...]],
        *,
        progress: ChunkProgress | None = None,
    ) -> list[Result]:
        """``[function(*chunk) for chunk in chunks]``, wherever the executor runs them.

        Args:
            function: A module-level function (the workers import it by name).
            chunks: Its arguments, one tuple per chunk.
            progress: Called with (chunks done, chunks in all) as each one finishes.
        """
        ...

    def close(self) -> None:
        """Let go of what the executor holds (a Ray connection); map is refused after."""
        ...


class _ClosedOnExit:
    """``with executor:`` closes it on leaving the block, whatever happened inside."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class LocalExecutor(_ClosedOnExit):
    """Each chunk in this process, one after the other: what runs without ``--cluster``."""

    def map(
        self,
        function: Callable[..., Result],
        chunks: Sequence[tuple[Any, ...]],
        *,
        progress: ChunkProgress | None = None,
    ) -> list[Result]:
        """``[function(*chunk) for chunk in chunks]``, ``progress`` called after each."""
        results = []
        for done, chunk in enumerate(chunks, start=1):
            results.append(function(*chunk))
            if progress is not None:
                progress(done, len(chunks))
        return results

    def close(self) -> None:
        """Nothing to let go of."""


def import_ray() -> Any:
    """The ``ray`` module.

    Raises:
        ClusterError: Ray is not installed; the message names the extra that brings it.
    """
    try:
        import ray
    except ImportError as exc:
        raise ClusterError(f"--cluster: Ray is not installed; install it with {EXTRA}") from exc
    return ray


def parse_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of a Ray cluster's ``HOST:PORT`` (the head's GCS port).

    Raises:
        ClusterError: Not of that form, or a port outside 1 to 65535.
    """
    host, colon, port = address.rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ClusterError(
            f"--cluster: expected {LOCAL!r} or a head's HOST:PORT (port 1 to 65535), "
            f"got {address!r}"
        )
    return host.strip("[]"), int(port)


def _check_reachable(address: str, timeout: float) -> None:
    """Raise :class:`ClusterError` unless ``address`` accepts a connection within ``timeout``.

    Ray's own connect retries for minutes on an address where nothing listens; a plain
    connection first says within the timeout whether anything is there.
    """
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise ClusterError(
            f"--cluster {address}: no answer within {timeout:g} s; is a Ray head running "
            "there (ray start --head)?"
        ) from None
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ClusterError(
            f"--cluster {address}: cannot connect ({reason}); is a Ray head running there "
            "(ray start --head)?"
        ) from None


def _first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (Ray's run to several)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


class RayExecutor(_ClosedOnExit):
    """Chunks as Ray tasks over a cluster's workers, retried where a worker dies.

    ``address`` :data:`LOCAL` starts Ray on this machine with ``cpus`` workers (no
    dashboard) and stops it on :meth:`close`; ``HOST:PORT`` joins a running cluster (its
    head's ``ray start --head --port``) and leaves it running. Each chunk is one task on
    :data:`TASK_CPUS` CPUs, its batch on that many numba threads, so a node runs as many
    chunks at once as it has CPUs. A task whose worker process or node dies is run again,
    up to ``max_retries`` times; each chunk's result is kept once, by its index.

    Args:
        address: :data:`LOCAL`, or the ``HOST:PORT`` of a running cluster's head.
        cpus: With :data:`LOCAL`, the CPUs Ray may use (default: every core here).
        max_retries: Runs of a chunk after the first, when its worker dies.
        connect_timeout: Longest wait for the address to accept a connection [s].

    Raises:
        ClusterError: Ray is not installed, Ray is already connected in this process,
            the address is malformed or unreachable, or Ray refused the connection.
    """

    def __init__(
        self,
        address: str = LOCAL,
        *,
        cpus: int | None = None,
        max_retries: int = MAX_RETRIES,
        connect_timeout: float = CONNECT_TIMEOUT,
    ) -> None:
        if cpus is not None and cpus < 1:
            raise ClusterError(f"--cluster: expected at least 1 CPU, got {cpus}")
        if max_retries < 0:
            raise ClusterError(f"--cluster: expected max_retries >= 0, got {max_retries}")
        if address != LOCAL:
            _check_reachable(address, connect_timeout)
        self._ray = import_ray()
        if self._ray.is_initialized():
            raise ClusterError("--cluster: Ray is already connected in this process")
        self.address = address
        self.max_retries = max_retries
        # Each chunk's batch on as many numba threads as the task has CPUs: more would
        # contend with the node's other chunks for the same cores.
        settings: dict[str, Any] = {
            "runtime_env": {"env_vars": {"NUMBA_NUM_THREADS": str(TASK_CPUS)}},
            "logging_level": logging.WARNING,
            "log_to_driver": False,
        }
        try:
            if address == LOCAL:
                self._ray.init(
                    num_cpus=cpus or os.cpu_count() or 1, include_dashboard=False, **settings
                )
            else:
                self._ray.init(address=address, **settings)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ClusterError(f"--cluster {address}: {_first_line(exc)}") from None
        self._open = True

    @property
    def cpus(self) -> int:
        """CPUs of the cluster's nodes alive now, each running one chunk at a time."""
        return int(self._ray.cluster_resources().get("CPU", 0))

    def map(
        self,
        function: Callable[..., Result],
        chunks: Sequence[tuple[Any, ...]],
        *,
        progress: ChunkProgress | None = None,
    ) -> list[Result]:
        """``[function(*chunk) for chunk in chunks]``, the chunks as tasks on the cluster.

        At most two chunks per CPU are out at once, so a sweep of many chunks holds little
        in the object store and the driver's bookkeeping stays short.

        Raises:
            ClusterError: The executor is closed, or a chunk failed on every retry.
            PyclikError: As ``function`` raises it (not retried: it would raise again).
        """
        if not self._open:
            raise ClusterError("RayExecutor: closed; make a new one")
        ray = self._ray
        remote = ray.remote(function).options(num_cpus=TASK_CPUS, max_retries=self.max_retries)
        in_flight = 2 * max(self.cpus, 1)
        waiting = iter(enumerate(chunks))
        pending: dict[Any, int] = {}
        results: dict[int, Result] = {}

        def submit() -> None:
            for index, chunk in waiting:
                pending[remote.remote(*chunk)] = index
                if len(pending) >= in_flight:
                    return

        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for reference in ready:
                index = pending.pop(reference)
                results[index] = self._get(reference, index)
                if progress is not None:
                    progress(len(results), len(chunks))
            submit()
        return [results[index] for index in range(len(chunks))]

    def _get(self, reference: Any, index: int) -> Any:
        """A finished chunk's result; its own error raised as it is, a lost one named."""
        exceptions = self._ray.exceptions
        try:
            return self._ray.get(reference)
        except exceptions.RayTaskError as exc:
            if isinstance(exc.cause, PyclikError):
                raise exc.cause from None
            raise
        except exceptions.RayError as exc:
            raise ClusterError(
                f"--cluster {self.address}: chunk {index} lost after {self.max_retries} "
                f"retries ({_first_line(exc)})"
            ) from None

    def close(self) -> None:
        """Disconnect from the cluster; with :data:`LOCAL`, stop this machine's Ray."""
        if self._open:
            self._ray.shutdown()
            self._open = False


def executor_for(address: str | None, *, cpus: int | None = None) -> LocalExecutor | RayExecutor:
    """The executor of a ``--cluster`` option: in this process without one, else Ray's.

    Args:
        address: None (this process), :data:`LOCAL` or a head's ``HOST:PORT``.
        cpus: With :data:`LOCAL`, the CPUs Ray may use (default: every core here).

    Raises:
        ClusterError: As :class:`RayExecutor`.
    """
    if address is None:
        return LocalExecutor()
    return RayExecutor(address, cpus=cpus)


def chunk_ranges(count: int, size: int, name: str = "chunk size") -> list[range]:
    """``range(count)`` cut into consecutive ranges of ``size`` (the last one shorter).

    Raises:
        InvalidInputError: ``size`` below 1; the message calls it ``name``.
    """
    if size < 1:
        raise InvalidInputError(f"{name}: expected at least 1, got {size}")
    return [range(start, min(start + size, count)) for start in range(0, count, size)]
