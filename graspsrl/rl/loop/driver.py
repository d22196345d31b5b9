"""The driver: ``train(run, out)`` — K robots, one replay, one learner.

Acme's seams: the robots are :mod:`graspsrl.rl.loop.robots` (the worker function), episodes
reach the replay through :mod:`graspsrl.rl.agent.adder`, the learner loop is
:class:`~graspsrl.rl.loop.learner_loop.LearnerLoop`, the run directory and its checkpoint
are :mod:`graspsrl.rl.loop.run_dir`, and what the learner, replay, policy and observer
are is the run's variant's (:mod:`graspsrl.rl.agent.variants`). This module wires them.
``run.backend`` says where the robots run: spawn processes (``process``, the default; a
reader thread moves their messages onto a local queue so the loop takes learner updates
between messages), Ray actors (``ray``, local or on the cluster at ``address``: the same
loop over :class:`~graspsrl.core.pool.Pool`'s ray backend; weights reach the robots
through Ray's object store, ``ray.put`` once per message; a robot lost mid-run is
restarted by Ray up to ``max_restarts`` times, default :data:`ROBOT_RESTARTS`, and a
``{"event": "robot_restarted", "worker", "restarts", "step", "time_s"}`` row goes to
``metrics.jsonl`` while the learner goes on) or in turn in this process (``inline``:
deterministic, for tests and debugging).

``resume=True`` continues from the run's checkpoint: the saved run is kept (a larger
``steps`` extends it; ``device`` and the backend are taken from the caller), the replay
and learner come back exactly, robots continue their attempt counts with fresh seeds
(``generation`` + 1), and metrics rows after the checkpoint's step are dropped. A learner
killed at any instant (SIGKILL included) resumes from its last checkpoint: it loses at
most ``checkpoint_every`` updates. A run killed before its first checkpoint (during the
prefill, say) fills its replay again from the start.
"""

from __future__ import annotations

import queue as queue_mod
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import torch

from graspsrl.config import to_dict
from graspsrl.core.device import resolve_device
from graspsrl.core.files import trim_jsonl
from graspsrl.core.pool import Pool, WorkerError
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.config import learner_threads
from graspsrl.rl.loop.learner_loop import LearnerLoop, TrainProgress
from graspsrl.rl.loop.prefill import prefill_replay, standardized
from graspsrl.rl.loop.robots import RLRobot, robot_payload, run_robot
from graspsrl.rl.loop.run_dir import new_state, open_run, restore_checkpoint
from graspsrl.rl.run import CONFIG_FILE, METRICS_FILE, Backend, RLRun, write_run

ROBOT_RESTARTS = 3
"""Restarts Ray grants a lost robot on the ray backend when none are asked for."""


class RLTrainResult(NamedTuple):
    """What :func:`train` returns."""

    run_dir: Path
    steps: int
    transitions: int
    episodes: int
    mean_success_rate: float | None
    elapsed_s: float
    robot_timings: list[dict[str, float]]
    """Per robot: seconds in env (physics + render), disentangle, encode, act, and steps."""


def train(
    run: RLRun,
    out: str | Path,
    *,
    resume: bool = False,
    callback: Callable[[TrainProgress], None] | None = None,
) -> RLTrainResult:
    """Train ``run`` (:func:`graspsrl.rl.run.new_run` builds one) into directory ``out``.

    A ``run.prefill`` dataset fills the replay before any robot acts, unless the run
    resumes from a checkpoint, whose replay already holds it. See the module doc for the
    run directory, resuming and the backends.
    """
    run_dir = Path(out)
    pool_options = _pool_options(run.backend)
    dataset = None
    if run.prefill is not None and not (run_dir / CONFIG_FILE).is_file():
        from graspsrl.datasets import open_dataset

        dataset = open_dataset(run.prefill.url)  # a bad dataset fails before the run exists
        run = standardized(run, dataset)
    run, has_checkpoint = open_run(run, run_dir, resume=resume)
    variant = variant_of(run)
    device = resolve_device(run.rl.device)
    threads_before = torch.get_num_threads()
    robots_in_process = 0 if run.backend.name == "inline" else run.rl.robots
    torch.set_num_threads(learner_threads(run.rl, robots=robots_in_process))
    if has_checkpoint:
        learner, replay, state = restore_checkpoint(run, run_dir, variant, device)
        trim_jsonl(run_dir / METRICS_FILE, learner.steps)  # logged again after the checkpoint
    else:
        learner, replay = variant.build(run, device)
        state = new_state(run.rl.robots)
    prefilled = False
    if run.prefill is not None and not has_checkpoint:
        if dataset is None:
            from graspsrl.datasets import open_dataset

            dataset = open_dataset(run.prefill.url)
        run = prefill_replay(replay, run, dataset)
        write_run(run_dir, run)
        state["prefill"] = to_dict(run.prefill)
        prefilled = True
    state["learner_threads"] = torch.get_num_threads()
    driver = LearnerLoop(run.rl, run_dir, learner, replay, state, callback)
    if prefilled and run.prefill is not None:
        # prefilled episodes are scripted experience in the mix
        driver.seed_window(run.prefill.episodes, run.prefill.successes)
        driver.checkpoint()  # a resume never encodes the dataset again
    try:
        if not driver.finished:
            if run.backend.name == "inline":
                timings = _inline_loop(driver, run)
            else:
                timings = _process_loop(driver, run, pool_options)
            driver.timings.update(timings)
            for worker in sorted(driver.timings):  # where the robots' time went
                row = {"event": "robot_timings", "worker": worker, "step": learner.steps}
                driver.write({**row, **driver.timings[worker]})
        driver.checkpoint()
    except KeyboardInterrupt:
        driver.checkpoint()
        raise
    finally:
        driver.close()
        torch.set_num_threads(threads_before)
    return RLTrainResult(
        run_dir=run_dir,
        steps=learner.steps,
        transitions=replay.inserted,
        episodes=state["episodes"],
        mean_success_rate=driver.mean_success_rate(),
        elapsed_s=driver.elapsed(),
        robot_timings=[driver.timings[i] for i in sorted(driver.timings)],
    )


def _pool_options(backend: Backend) -> dict[str, Any]:
    """The robots' :class:`Pool` options (``ray``: connected first, so no Ray, or no cluster
    at the address, fails before the run directory exists)."""
    if backend.name != "ray":
        return {"backend": "process"}
    from graspsrl.core.ray_backend import connect

    connect(backend.address)
    restarts = ROBOT_RESTARTS if backend.max_restarts is None else backend.max_restarts
    return {"backend": "ray", "address": backend.address, "max_restarts": restarts}


def _inline_loop(driver: LearnerLoop, run: RLRun) -> dict[int, dict[str, float]]:
    """Robots take turns in this process: one episode each, then the updates it allows."""
    state = driver.state
    robots: list[RLRobot] = []
    try:
        for i in range(run.rl.robots):
            robot = RLRobot(run, i, generation=state["generation"], attempts=state["attempts"][i])
            robots.append(robot)
            robot.receive(driver.weights_message())
        while not driver.finished:
            for robot in robots:
                for message in robot.work():
                    for worker, reply in driver.handle(message):
                        robots[worker].receive(reply)
                while driver.can_update():
                    driver.update()
                if driver.finished:
                    break
        return {r.robot_id: r.timings.as_dict() for r in robots}
    finally:
        for robot in robots:
            robot.close()


class _Reader:
    """Moves a pool's messages onto a local queue from a thread (the driver never blocks on
    the pool, so it can take learner updates between messages)."""

    def __init__(self, pool: Pool) -> None:
        self.queue: queue_mod.Queue[dict[str, Any]] = queue_mod.Queue()
        self.pool = pool
        self.thread = threading.Thread(target=self._pump, name="graspsrl-rl-reader", daemon=True)
        self.thread.start()

    def _pump(self) -> None:
        try:
            for message in self.pool.messages():
                self.queue.put(message)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the driver's thread
            self.queue.put({"event": "_failed", "error": exc})
        else:
            self.queue.put({"event": "_all_done"})

    def get(self, timeout: float | None = None) -> dict[str, Any] | None:
        """The next message (None if none within ``timeout``; ``timeout=None``: no wait)."""
        try:
            if timeout is None:
                message = self.queue.get_nowait()
            else:
                message = self.queue.get(timeout=timeout)
        except queue_mod.Empty:
            return None
        if message["event"] == "_failed":
            raise message["error"]
        return message


def _process_loop(
    driver: LearnerLoop, run: RLRun, pool_options: dict[str, Any]
) -> dict[int, dict[str, float]]:
    """Robots in spawn processes or Ray actors (``pool_options``, :class:`Pool`'s); the
    driver alternates messages and learner updates."""
    state = driver.state
    payloads = [
        robot_payload(run, generation=state["generation"], attempts=state["attempts"][i])
        for i in range(run.rl.robots)
    ]
    with Pool(run_robot, payloads, **pool_options) as pool:
        reader = _Reader(pool)

        def dispatch(message: dict[str, Any]) -> None:
            if message["event"] == "_all_done":
                raise WorkerError("every robot stopped before the learner finished")
            if message["event"] == "worker_restarted":  # Ray brought a lost robot back
                _restarted(driver, message)
                return
            for worker, reply in driver.handle(message):
                pool.send(worker, reply)

        try:
            while not driver.finished:
                handled = False
                while (message := reader.get()) is not None:
                    dispatch(message)
                    handled = True
                if driver.can_update():
                    driver.update()
                elif not handled and (message := reader.get(timeout=0.5)) is not None:
                    dispatch(message)
        finally:
            pool.broadcast({"event": "stop"})
        deadline = time.monotonic() + 120.0  # robots finish their episode, then stop
        while reader.thread.is_alive() and time.monotonic() < deadline:
            message = reader.get(timeout=0.5)
            if message is not None and message["event"] == "timings":
                driver.handle(message)
            elif message is not None and message["event"] == "worker_restarted":
                _restarted(driver, message)
                pool.send(int(message["worker"]), {"event": "stop"})  # its stop was lost
    return {}


def _restarted(driver: LearnerLoop, message: dict[str, Any]) -> None:
    """Log a robot Ray restarted: it plays again from its payload (same seeds, attempts)."""
    row = {
        "event": "robot_restarted",
        "worker": int(message["worker"]),
        "restarts": int(message["restarts"]),
        "step": driver.learner.steps,
        "time_s": round(driver.elapsed(), 3),
    }
    driver.write(row)
