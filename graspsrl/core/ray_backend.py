"""The ``"ray"`` backend of :class:`~graspsrl.core.pool.Pool`: workers as Ray actors.

Only the transport changes: each worker is an actor whose ``run`` method calls the same
``guarded(target, index, payload, outbox, inbox)`` as the process backend, so a target is
written once. Ray is imported only when this backend is chosen (``pip install
'graspsrl[ray]'``).

- **Workers**: one actor per payload, asking ``num_cpus=cpus_per_worker`` of Ray's resource
  accounting (default 1), named ``graspsrl-worker-{i}-{token}`` (visible in ``ray list
  actors``). An actor is killed as soon as its worker is done, so its CPU goes to a worker
  still waiting for one.
- **Queues**: one asyncio *mailbox* actor (``num_cpus=0``, pinned to the driver's node,
  so losing a worker node never loses a message) holds the shared outbox
  and one inbox per worker; :class:`RayBox` is the ``put``/``get``/``get_nowait`` handle a
  target sees (``get`` raises :class:`queue.Empty` like :mod:`multiprocessing` queues).
  A worker's ``put`` returns once the message is in the mailbox, so what it sent before
  dying is yielded before its death is reported. Driver → worker messages (``send``,
  ``broadcast``: policy weights) go through Ray's object store: the message is
  ``ray.put`` once and every inbox receives its reference; the worker's ``get`` fetches it.
- **Failure**: ``messages()`` polls the actors' ``run()`` references with
  ``ray.wait(..., timeout=0)``; one that fails (process killed, node lost, owner died)
  is the same one-line :class:`~graspsrl.core.pool.WorkerError` as a dead process.
- **Restarts**: with ``max_restarts > 0`` a lost actor is restarted by Ray (actor option
  ``max_restarts`` plus ``max_task_retries``) and its ``run`` re-runs the target from its
  payload; the pool then yields ``{"event": "worker_restarted", "worker": i, "restarts": k}``
  instead of raising. Only a target that keeps no state of its own should allow this (the
  RL robots: the learner in the driver holds everything).
- **Connecting**: ``address=None`` starts a local Ray sized for this machine (object store
  capped to 1 GiB or a quarter of RAM, no dashboard, quiet logs); ``"auto"`` or
  ``"ray://host:port"`` joins a running cluster; a Ray already initialised is reused.
  Workers on other nodes must reach the dataset or run paths (a shared file system).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import queue as queue_mod
import re
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

from graspsrl.core.workers import Handler, WorkerError, WorkerTarget, drain, guarded, poll
from graspsrl.errors import GraspSRLError

STARTED = "_started"
"""Sent by a worker actor as it starts: a second one means Ray restarted it."""

_OUT = 0  # mailbox box of the shared outbox; worker i's inbox is box i + 1


def import_ray() -> Any:
    """``ray``, or a one-line error telling how to install it."""
    try:
        import ray
    except ImportError:
        raise GraspSRLError("the ray backend needs Ray: pip install 'graspsrl[ray]'") from None
    return ray


def object_store_bytes() -> int:
    """The local object store: 1 GiB, or a quarter of RAM where that is less."""
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError):
        ram = 4 << 30
    return int(min(1 << 30, ram // 4))


def connect(address: str | None = None, *, num_cpus: int | None = None) -> Any:
    """Initialise Ray (or reuse the running one) and return the ``ray`` module.

    ``address=None`` starts a local Ray (``num_cpus``: default all cores) with a capped
    object store, no dashboard and warning-level logs; ``"auto"`` or ``"ray://..."`` joins
    a cluster. A worker's own output is not forwarded: workers report through messages.
    """
    ray = import_ray()
    if ray.is_initialized():
        return ray
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    quiet: dict[str, Any] = {
        "logging_level": logging.WARNING,
        "log_to_driver": False,
        "configure_logging": True,
    }
    try:
        if address is None:
            ray.init(
                num_cpus=num_cpus,
                object_store_memory=object_store_bytes(),
                include_dashboard=False,
                _system_config={"worker_niceness": 0},  # as the process backend's workers
                **quiet,
            )
        else:
            ray.init(address=address, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GraspSRLError(f"cannot start or reach Ray at {address or 'local'}: {first}") from None
    return ray


class RayBox:
    """One mailbox box seen as a queue: ``put``, ``get(timeout=)``, ``get_nowait``."""

    def __init__(self, mailbox: Any, box: int) -> None:
        self.mailbox = mailbox
        self.box = box

    def put(self, item: Any) -> None:
        import ray

        ray.get(self.mailbox.put.remote(self.box, item))

    def get(self, block: bool = True, timeout: float | None = None) -> Any:
        import ray

        found, item = ray.get(self.mailbox.get.remote(self.box, timeout if block else 0))
        if not found:
            raise queue_mod.Empty
        if isinstance(item, _ByRef):
            return ray.get(item.ref)
        return item

    def get_nowait(self) -> Any:
        return self.get(block=False)


class _ByRef:
    """A message in the object store: a nested reference, which Ray does not resolve."""

    def __init__(self, ref: Any) -> None:
        self.ref = ref


class _Mailbox:
    """Every queue of one pool in one asyncio actor (box 0: the outbox; i + 1: inbox i)."""

    def __init__(self, boxes: int) -> None:
        self.queues: list[asyncio.Queue[Any]] = [asyncio.Queue() for _ in range(boxes)]

    async def put(self, box: int, item: Any) -> None:
        self.queues[box].put_nowait(item)

    async def get(self, box: int, timeout: float | None) -> tuple[bool, Any]:
        q = self.queues[box]
        if timeout is not None and timeout <= 0:
            return (True, q.get_nowait()) if not q.empty() else (False, None)
        try:
            return True, await asyncio.wait_for(q.get(), timeout)
        except TimeoutError:
            return False, None


class _Worker:
    """A worker actor: it announces each (re)start, and ``run`` runs the guarded target.

    Ray starts workers at nice 15 (``worker_niceness``); on a busy machine they then starve
    behind every other process, so the actor takes the driver's niceness back where it may.
    """

    def __init__(self, index: int, outbox: RayBox, niceness: int) -> None:
        with contextlib.suppress(OSError, AttributeError):
            if os.getpriority(os.PRIO_PROCESS, 0) > niceness:
                os.setpriority(os.PRIO_PROCESS, 0, niceness)
        outbox.put({"event": STARTED, "worker": index})  # again on every restart

    def run(self, target: WorkerTarget, index: int, payload: Any, outbox: Any, inbox: Any) -> int:
        guarded(target, index, payload, outbox, inbox)
        return index


def _reason(exc: BaseException) -> str:
    """A short cause of an actor's failure, e.g. ``ActorDiedError: its node has died``."""
    text = " ".join(str(exc).split())
    found = re.search(r"because (?:of )?([^.]*?)(?:\.|$)", text)
    detail = found.group(1).strip() if found else ""
    return f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__


class RayWorkers:
    """The ray backend's state for one :class:`~graspsrl.core.pool.Pool` (see module doc)."""

    def __init__(
        self,
        target: WorkerTarget,
        payloads: Sequence[Any],
        *,
        address: str | None = None,
        cpus_per_worker: float = 1.0,
        max_restarts: int = 0,
    ) -> None:
        if cpus_per_worker < 0:
            raise GraspSRLError(f"cpus_per_worker must be >= 0, got {cpus_per_worker}")
        if max_restarts < 0:
            raise GraspSRLError(f"max_restarts must be >= 0, got {max_restarts}")
        self.ray = ray = connect(address)
        n = len(payloads)
        self.mailbox = ray.remote(_Mailbox).options(num_cpus=0, **_near_driver(ray)).remote(n + 1)
        self.outbox = RayBox(self.mailbox, _OUT)
        self.inboxes = [RayBox(self.mailbox, i + 1) for i in range(n)]
        token = uuid.uuid4().hex[:8]
        worker_cls = ray.remote(_Worker)
        self.actors: list[Any] = []
        self.runs: list[Any] = []
        for i, payload in enumerate(payloads):
            actor = worker_cls.options(
                name=f"graspsrl-worker-{i}-{token}",
                num_cpus=cpus_per_worker,
                max_restarts=max_restarts,
                max_task_retries=max_restarts,
            ).remote(i, self.outbox, _niceness())
            self.actors.append(actor)
            self.runs.append(actor.run.remote(target, i, payload, self.outbox, self.inboxes[i]))
        self.starts = [0] * n
        self.finished: set[int] = set()  # reported done: close() lets run() return first

    def send(self, index: int, message: Any) -> None:
        self.inboxes[index].put(_ByRef(self.ray.put(message)))

    def broadcast(self, message: Any) -> None:
        held = _ByRef(self.ray.put(message))  # one copy in the object store for every worker
        for box in self.inboxes:
            box.put(held)

    def messages(self, handle: Handler, poll_s: float) -> Iterator[dict[str, Any]]:
        """Worker messages until every worker is done; ``handle`` is Pool's ``_handle``."""
        ray = self.ray
        running = set(range(len(self.actors)))
        pending = {ref: i for i, ref in enumerate(self.runs)}
        while running:
            msg = poll(self.outbox, poll_s)
            if msg is not None:
                yield from self._on(msg, running, handle)
                continue
            if not pending:
                continue
            ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
            for ref in ready:
                i = pending.pop(ref)
                yield from self._drain(running, handle)  # what it sent before dying
                try:
                    ray.get(ref)
                except ray.exceptions.RayError as exc:
                    if i in running:
                        raise WorkerError(
                            f"worker {i} died ({_reason(exc)}); committed work is kept"
                        ) from None
                ray.kill(self.actors[i], no_restart=True)  # its CPU goes to a waiting worker
                if i in running:
                    raise WorkerError(f"worker {i} stopped without reporting done")

    def _drain(self, running: set[int], handle: Handler) -> Iterator[dict[str, Any]]:
        yield from drain(self.outbox, lambda msg, run: self._on(msg, run, handle), running)

    def _on(
        self, msg: dict[str, Any], running: set[int], handle: Handler
    ) -> Iterator[dict[str, Any]]:
        if msg.get("event") == STARTED:
            i = int(msg["worker"])
            self.starts[i] += 1
            if self.starts[i] > 1:
                yield {"event": "worker_restarted", "worker": i, "restarts": self.starts[i] - 1}
            return
        if msg.get("event") == "done":
            self.finished.add(int(msg["worker"]))
        yield from handle(msg, running)

    def close(self) -> None:
        returning = [self.runs[i] for i in self.finished]
        if returning:  # killed while returning, Ray would log a task failure
            self.ray.wait(returning, num_returns=len(returning), timeout=5.0)
        for actor in [*self.actors, self.mailbox]:
            with contextlib.suppress(Exception):  # already gone (node lost, cluster down)
                self.ray.kill(actor, no_restart=True)
        self.actors, self.runs = [], []


def _niceness() -> int:
    try:
        return os.getpriority(os.PRIO_PROCESS, 0)
    except (OSError, AttributeError):
        return 0


def _near_driver(ray: Any) -> dict[str, Any]:
    """Scheduling on the driver's node (none where it cannot be known).

    Hard affinity: Ray's soft affinity placed a zero-CPU actor on another node, and losing
    that node would lose the messages of every worker.
    """
    try:
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        node = ray.get_runtime_context().get_node_id()
    except Exception:  # noqa: BLE001 - e.g. Ray Client: let Ray place it
        return {}
    return {"scheduling_strategy": NodeAffinitySchedulingStrategy(node, soft=False)}
