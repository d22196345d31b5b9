"""One way to run workers: a backend starts ``target(index, payload, outbox, inbox)`` per worker.

Collection workers and RL robots are both written as such a function (the layering rules
are in ``docs/architecture.md``).
A worker reports through ``outbox.put(dict)``; it must finish with
``{"event": "done"}``, and any exception it raises is sent as ``{"event": "error"}``.
``inbox`` carries messages from the driver (e.g. fresh policy weights, "stop").

Backends:
- ``"process"`` (default): one ``multiprocessing`` *spawn* process per worker; a worker that
  dies (SIGKILL, OOM) is detected and reported as :class:`WorkerError` naming it.
- ``"inline"``: workers run in the calling process, in turns (:class:`InlineWorker`): a
  worker runs until it reads an empty inbox, then the next one; deterministic, for tests,
  debugging and repeatable RL runs.
- ``"ray"``: one Ray actor per worker (:mod:`graspsrl.core.ray_backend`), on a local Ray
  or a cluster (``address``), each asking ``cpus_per_worker`` CPUs; the queues live in a
  mailbox actor and driver messages travel through Ray's object store. A lost actor
  (killed, node removed) is the same :class:`WorkerError`; with ``max_restarts > 0`` Ray
  restarts it, its target runs again from its payload, and the pool yields
  ``{"event": "worker_restarted", "worker", "restarts"}`` instead. Only the transport
  differs: each worker's arguments are plain JSON-able payloads and queue messages.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Iterator, Sequence
from typing import Any

from graspsrl.core.workers import (
    InlineWorker,
    WorkerError,
    WorkerTarget,
    drain,
    guarded,
    normal_scheduling,
    poll,
)
from graspsrl.errors import GraspSRLError

__all__ = ["BACKENDS", "Pool", "WorkerError", "WorkerTarget", "normal_scheduling"]

_QUIET_TRACKER = "ignore:resource_tracker:UserWarning"

BACKENDS = ("process", "inline", "ray")


class Pool:
    """Runs workers and yields their messages; ``send(i, msg)`` writes to worker i's inbox.

    Use as a context manager; leaving it terminates any worker still alive. ``address``
    (None: a local Ray; ``"auto"``, ``"ray://host:port"``), ``cpus_per_worker`` and
    ``max_restarts`` apply to the ``ray`` backend only.
    """

    def __init__(
        self,
        target: WorkerTarget,
        payloads: Sequence[Any],
        *,
        backend: str = "process",
        address: str | None = None,
        cpus_per_worker: float = 1.0,
        max_restarts: int = 0,
    ):
        if backend not in BACKENDS:
            raise GraspSRLError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
        if backend != "ray" and (address is not None or max_restarts):
            raise GraspSRLError("an address and restarts need the ray backend")
        self.target = target
        self.payloads = list(payloads)
        self.backend = backend
        self.ray_options: dict[str, Any] = {
            "address": address,
            "cpus_per_worker": cpus_per_worker,
            "max_restarts": max_restarts,
        }
        self._ray: Any = None
        self._procs: list[Any] = []
        self._inboxes: list[Any] = []
        self._outbox: Any = None
        self._inline: list[InlineWorker] = []

    def __enter__(self) -> Pool:
        n = len(self.payloads)
        if self.backend == "process":
            # A worker killed mid-run can strand one of the queues' semaphores; the
            # resource tracker still unlinks it at shutdown, but would also print a
            # two-line UserWarning under the one-line error. The tracker is started
            # with the interpreter's -W options, so the filter goes there.
            if _QUIET_TRACKER not in sys.warnoptions:
                sys.warnoptions.append(_QUIET_TRACKER)
            ctx = mp.get_context("spawn")
            self._outbox = ctx.Queue()
            self._inboxes = [ctx.Queue() for _ in range(n)]
            for i, payload in enumerate(self.payloads):
                proc = ctx.Process(
                    target=guarded,
                    args=(self.target, i, payload, self._outbox, self._inboxes[i], os.getpid()),
                    name=f"graspsrl-worker-{i}",
                    daemon=True,
                )
                proc.start()
                self._procs.append(proc)
        elif self.backend == "ray":
            from graspsrl.core.ray_backend import RayWorkers

            self._ray = RayWorkers(self.target, self.payloads, **self.ray_options)
        else:
            self._inline = [InlineWorker(self.target, i, p) for i, p in enumerate(self.payloads)]
            self._inboxes = [w.inbox for w in self._inline]
        return self

    def __exit__(self, *exc: object) -> None:
        for worker in self._inline:
            worker.abandon()  # an inline worker still waiting for a turn unwinds
        self._inline = []
        if self._ray is not None:
            self._ray.close()
            self._ray = None
        for proc in self._procs:
            if proc.is_alive():
                proc.terminate()
        for proc in self._procs:
            proc.join(timeout=5)
        for q in [*self._inboxes, self._outbox]:
            if hasattr(q, "close"):
                q.close()
                q.join_thread()
        # Drop the queues now: an exception's traceback keeps this pool alive until
        # exit, and queues still referenced then are reported by multiprocessing's
        # resource tracker as leaked semaphores on stderr.
        self._procs, self._inboxes, self._outbox = [], [], None

    def send(self, index: int, message: Any) -> None:
        if self._ray is not None:
            self._ray.send(index, message)
            return
        self._inboxes[index].put(message)

    def broadcast(self, message: Any) -> None:
        if self._ray is not None:
            self._ray.broadcast(message)  # one object-store copy for every worker
            return
        for i in range(len(self._inboxes)):
            self.send(i, message)

    def messages(self, poll_s: float = 0.2) -> Iterator[dict[str, Any]]:
        """Yield worker messages until every worker is done; raise WorkerError on a failure."""
        if self.backend == "inline":
            yield from self._inline_messages()
            return
        if self._ray is not None:
            yield from self._ray.messages(self._handle, poll_s)
            return
        running = set(range(len(self._procs)))
        while running:
            msg = poll(self._outbox, poll_s)
            if msg is not None:
                yield from self._handle(msg, running)
                continue
            for i in sorted(running):
                proc = self._procs[i]
                if not proc.is_alive():
                    yield from self._drain(running)  # what it sent before dying
                    if i in running:
                        raise WorkerError(
                            f"worker {i} died (exit code {proc.exitcode}); committed work is kept"
                        )

    def _drain(self, running: set[int]) -> Iterator[dict[str, Any]]:
        yield from drain(self._outbox, self._handle, running)

    @staticmethod
    def _handle(msg: dict[str, Any], running: set[int]) -> Iterator[dict[str, Any]]:
        event = msg.get("event")
        if event == "error":
            raise WorkerError(f"worker {msg['worker']} failed: {msg['message']}")
        if event == "done":
            running.discard(msg["worker"])
            return
        yield msg

    def _inline_messages(self) -> Iterator[dict[str, Any]]:
        """The inline workers' messages, one turn of each worker after another."""
        running = set(range(len(self._inline)))
        while running:
            for i, worker in enumerate(self._inline):
                if i not in running:
                    continue
                for msg in worker.turn():
                    yield from self._handle(msg, running)
                if worker.done:
                    running.discard(i)
