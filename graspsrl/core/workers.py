"""What every worker backend shares: the worker's guard, its queues, and the inline turns.

A worker is ``target(index, payload, outbox, inbox)`` (see :mod:`graspsrl.core.pool`).
:func:`guarded` runs it and reports its end (``{"event": "done"}``) or its error
(``{"event": "error"}``) on ``outbox``; the process and ray backends
(:mod:`graspsrl.core.ray_backend`) both call it, so a target is written once.

:class:`InlineWorker` runs a target in the calling process, in turns: the worker runs only
while the driver waits for it, and gives the turn back whenever it reads an empty inbox
(``get_nowait``, or ``get`` with nothing to read). A driver that resumes its workers one
after another therefore sees the same messages in the same order every time: the inline
backend is deterministic. A worker that never reads its inbox (collection, preprocessing)
runs to its end in its first turn.
"""

from __future__ import annotations

import os
import queue as queue_mod
import threading
import traceback
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from graspsrl.errors import GraspSRLError


class WorkerError(GraspSRLError):
    """A worker died or raised; committed work is kept."""

    exit_code = 1


class Outbox(Protocol):
    def put(self, item: Any) -> None: ...


WorkerTarget = Callable[[int, Any, Any, Any], None]


def _exit_with_parent(parent: int) -> None:
    """In a worker process: exit as soon as the driver is gone (killed or crashed)."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="graspsrl-parent-watch", daemon=True).start()


def normal_scheduling() -> None:
    """Put the calling thread back on the normal scheduler (SCHED_OTHER).

    libsvtav1 (lerobot's AV1 encoder), run as root, switches the thread that encodes to
    SCHED_FIFO 99; every process spawned after that inherits it, and real-time robots then
    starve their own driver on a 2-core machine. Workers and the video exporter call this.
    """
    import os

    if hasattr(os, "sched_setscheduler"):
        try:
            if os.sched_getscheduler(0) != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def guarded(
    target: WorkerTarget,
    index: int,
    payload: Any,
    outbox: Any,
    inbox: Any,
    parent: int | None = None,
) -> None:
    normal_scheduling()  # never inherit a real-time policy from the driver
    if parent is not None:
        _exit_with_parent(parent)
    try:
        target(index, payload, outbox, inbox)
    except GraspSRLError as exc:
        outbox.put({"event": "error", "worker": index, "message": str(exc)})
    except _Abandoned:
        raise
    except BaseException as exc:  # noqa: BLE001 - report everything to the driver
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        outbox.put({"event": "error", "worker": index, "message": last})
    else:
        outbox.put({"event": "done", "worker": index})


Handler = Callable[[dict[str, Any], set[int]], Iterator[dict[str, Any]]]


def poll(outbox: Any, timeout: float) -> Any:
    """The next message of ``outbox`` within ``timeout`` seconds, or None."""
    try:
        return outbox.get(timeout=timeout)
    except queue_mod.Empty:
        return None


def drain(outbox: Any, handle: Handler, running: set[int]) -> Iterator[dict[str, Any]]:
    """``handle`` every message already in ``outbox`` (what a dead worker sent last)."""
    while True:
        try:
            msg = outbox.get_nowait()
        except queue_mod.Empty:
            return
        yield from handle(msg, running)


class ListQueue:
    """A plain FIFO with the queue methods workers use (``put``, ``get_nowait``)."""

    def __init__(self) -> None:
        self.items: list[Any] = []

    def put(self, item: Any) -> None:
        self.items.append(item)

    def get_nowait(self) -> Any:
        if not self.items:
            raise queue_mod.Empty
        return self.items.pop(0)


class _Abandoned(BaseException):
    """Raised inside an inline worker whose pool closed before it ended: it unwinds."""


class _TurnOutbox(ListQueue):
    """An inline worker's outbox: it notes that the worker sent something this turn."""

    def __init__(self) -> None:
        super().__init__()
        self.sent = False

    def put(self, item: Any) -> None:
        super().put(item)
        self.sent = True


class _TurnInbox:
    """An inline worker's inbox: read empty after the worker sent something this turn, it
    gives the turn back to the driver (whose answers are there on the next turn)."""

    def __init__(self, worker: InlineWorker) -> None:
        self.items = ListQueue()
        self.worker = worker

    def put(self, item: Any) -> None:
        self.items.put(item)

    def get_nowait(self) -> Any:
        try:
            return self.items.get_nowait()
        except queue_mod.Empty:
            if not self.worker.outbox.sent:
                raise
            self.worker.yield_turn()
            return self.items.get_nowait()  # what the driver sent meanwhile, or Empty

    def get(self, timeout: float | None = None) -> Any:
        while True:
            try:
                return self.items.get_nowait()
            except queue_mod.Empty:
                self.worker.yield_turn()


class InlineWorker:
    """One worker of the inline backend: a thread that runs only during its turns."""

    def __init__(self, target: WorkerTarget, index: int, payload: Any) -> None:
        self.outbox = _TurnOutbox()
        self.inbox = _TurnInbox(self)
        self.done = False
        self._abandoned = False
        self._go = threading.Semaphore(0)
        self._back = threading.Semaphore(0)
        self._thread = threading.Thread(
            target=self._main,
            args=(target, index, payload),
            name=f"graspsrl-inline-{index}",
            daemon=True,
        )

    def _main(self, target: WorkerTarget, index: int, payload: Any) -> None:
        self._go.acquire()
        try:
            if not self._abandoned:
                guarded(target, index, payload, self.outbox, self.inbox)
        finally:
            self.done = True
            self._back.release()

    def yield_turn(self) -> None:
        """Inside the worker: hand the turn to the driver and wait for the next one."""
        self.outbox.sent = False
        self._back.release()
        self._go.acquire()
        if self._abandoned:
            raise _Abandoned

    def turn(self) -> Iterator[dict[str, Any]]:
        """Run the worker until it gives the turn back (or ends); yield what it sent."""
        if self.done:
            return
        if not self._thread.is_alive():
            self._thread.start()
        self._go.release()
        self._back.acquire()
        while True:
            try:
                yield self.outbox.get_nowait()
            except queue_mod.Empty:
                return

    def abandon(self) -> None:
        """End a worker that has not ended: its next inbox read raises and it unwinds."""
        if self.done:
            return
        self._abandoned = True
        if not self._thread.is_alive():
            self.done = True
            return
        self._go.release()
        self._back.acquire()
