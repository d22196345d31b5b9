"""The learner loop: robot messages in, learner updates, metrics rows, checkpoints.

:class:`LearnerLoop` owns the learner, the replay and the adder. It inserts every training
episode's transitions (through :class:`~graspsrl.rl.agent.adder.NStepAdder`), answers weight
requests with the newest actor, and takes learner updates while
``updates ≤ updates_per_transition × (transitions − warmup)``; it is finished at
``config.steps`` updates. Which process the robots run in is the driver's business
(:mod:`graspsrl.rl.loop.driver`).

:meth:`LearnerLoop.serve` runs the robots on a :class:`~graspsrl.core.pool.Pool` and plays
their messages against learner updates: on the ``process`` and ``ray`` backends a reader
thread moves the pool's messages onto a local queue so updates go on between messages; on
the ``inline`` backend the robots take turns with the learner (one robot's episode, then the
updates it allows), so a run is repeatable.

``metrics.jsonl`` rows::

    {"event": "learner", "step", "time_s", "transitions", "online_transitions",
     "prefill_transitions", "episodes", "replay_size", "replay_scripted_fraction",
     "train_success_rate", "scripted_fraction", "turned_fraction", "turned_success_rate",
     "updates_per_s", "transitions_per_s", "time_split", "critic_loss", "actor_loss", "q",
     "target_q"}                                                       every log_every

``replay_scripted_fraction`` is the share of the replay's rows that carry the scripted mark
(prefill included; with ``bc_turned`` the turned episodes' too); ``scripted_fraction`` the
share of the window's online episodes the script played, ``turned_fraction`` the share the
actor played turned (``yaw_turn_prob``) and ``turned_success_rate`` how many of those
succeeded (None without one).
    {"event": "eval", "step" (learner step of the weights), "worker", "attempt",
     "successes", "target_successes", "any_successes", "trials", "online_transitions",
     "success_rate", "mean_success_rate" (mean of each robot's latest), "time_s"}
    {"event": "robot_timings", "worker", "step", ...seconds per part}  at the end
    {"event": "robot_restarted", "worker", "restarts", "step", "time_s"}  ray backend: a
     robot lost mid-run came back (:mod:`graspsrl.rl.loop.driver`)
"""

from __future__ import annotations

import json
import queue as queue_mod
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from graspsrl.core.pool import Pool, WorkerError, WorkerTarget
from graspsrl.core.stats import wilson_interval
from graspsrl.core.tblog import MetricsLog
from graspsrl.errors import ArtifactError
from graspsrl.rl.agent.adder import NStepAdder
from graspsrl.rl.agent.learning import Learner
from graspsrl.rl.agent.replay import MARKS, RingReplay
from graspsrl.rl.config import RLConfig, learner_threads
from graspsrl.rl.loop.run_dir import write_checkpoint, write_snapshot
from graspsrl.rl.run import METRICS_FILE


class TrainProgress(NamedTuple):
    """What the callback sees after each learner update or evaluation."""

    step: int
    total: int
    transitions: int
    episodes: int
    mean_success_rate: float | None
    """Mean over robots of their latest evaluation success rate (None before any)."""
    row: dict[str, Any] | None
    """The metrics row just written, if any."""


class RLTrainResult(NamedTuple):
    """What a run's training returns (:func:`graspsrl.rl.train`)."""

    run_dir: Path
    steps: int
    transitions: int
    episodes: int
    mean_success_rate: float | None
    elapsed_s: float
    robot_timings: list[dict[str, float]]
    """Per robot: seconds in env (physics + render), disentangle, encode, act, and steps."""


class LearnerLoop:
    """Learner + replay + adder + bookkeeping: robot messages in, updates, logs, checkpoints."""

    def __init__(
        self,
        config: RLConfig,
        run_dir: Path,
        learner: Learner,
        replay: RingReplay,
        state: dict[str, Any],
        callback: Callable[[TrainProgress], None] | None,
    ) -> None:
        if config.bc_weight > 0 and config.bc_source in MARKS and not replay.marks_known:
            raise ArtifactError(
                f"bc_source {config.bc_source} needs the replay's scripted marks; {run_dir}'s "
                "replay was "
                "saved before they existed: start a new run"
            )
        self.config = config
        self.run_dir = run_dir
        self.learner = learner
        self.replay = replay
        self.state = state
        self.callback = callback
        self.start = time.perf_counter() - float(state["elapsed_s"])
        self._window = _empty_window()
        prefill = state.get("prefill")
        if prefill and learner.steps == 0:  # prefilled episodes: scripted experience in the mix
            episodes = int(prefill["episodes"])
            self._window = _empty_window(episodes, int(prefill["successes"]), episodes)
        self.timings: dict[int, dict[str, float]] = {}
        self.split = dict.fromkeys(("update", "handle", "wait", "checkpoint"), 0.0)
        """Seconds of the driver's time per part since the last learner row."""
        self._mark = (
            time.perf_counter(),
            learner.steps,
            replay.inserted - self.prefill_transitions,
        )
        self.adder = NStepAdder(replay, n_step=config.n_step, gamma=config.gamma)
        self.metrics = (run_dir / METRICS_FILE).open("a")
        self.tb = MetricsLog(run_dir, config.log)

    @property
    def prefill_transitions(self) -> int:
        return int((self.state.get("prefill") or {}).get("transitions", 0))

    @property
    def online_transitions(self) -> int:
        """Transitions the robots inserted (the curves' x-axis); prefill excluded."""
        return self.replay.inserted - self.prefill_transitions

    def insert(
        self, transitions: dict[str, Any], *, scripted: bool = False, success: bool = False
    ) -> None:
        """One episode's one-step transitions through the adder into the replay, marked as a
        scripted episode's and as a successful one's."""
        self.adder.add_episode(transitions, scripted=scripted, success=success)

    def seed_window(self, episodes: int, successes: int) -> None:
        """Count ``episodes`` scripted episodes (a prefill) in the next learner row's mix."""
        self._window = _empty_window(episodes, successes, episodes)

    @property
    def finished(self) -> bool:
        return self.learner.steps >= self.config.steps

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def mean_success_rate(self) -> float | None:
        latest = [r for r in self.state["latest_eval"] if r is not None]
        return float(np.mean(latest)) if latest else None

    def weights_message(self) -> dict[str, Any]:
        weights = {k: v.numpy() for k, v in self.learner.get_policy_weights().items()}
        return {"event": "weights", "step": self.learner.steps, "weights": weights}

    def handle(self, msg: dict[str, Any]) -> list[tuple[int, dict[str, Any]]]:
        """Apply one robot message; return ``(worker, reply)`` pairs to send."""
        event, worker = msg.get("event"), int(msg.get("worker", -1))
        if event == "want_weights":
            return [(worker, self.weights_message())]
        if event == "episode":
            turned = bool(msg.get("turned", False))
            explored = bool(msg["scripted"]) or (turned and self.config.bc_turned)
            self.insert(msg["transitions"], scripted=explored, success=bool(msg["success"]))
            self.state["episodes"] += 1
            self.state["attempts"][worker] = int(msg["attempt"])
            self._window["episodes"] += 1
            self._window["successes"] += int(msg["success"])
            self._window["scripted"] += int(msg["scripted"])
            self._window["turned"] += int(turned)
            self._window["turned_successes"] += int(turned and bool(msg["success"]))
        elif event == "eval":
            rate = msg["successes"] / msg["trials"]
            self.state["latest_eval"][worker] = rate
            row = {
                "event": "eval",
                "step": int(msg["learner_step"]),
                "worker": worker,
                "attempt": int(msg["attempt"]),
                "successes": int(msg["successes"]),
                "target_successes": int(msg.get("target_successes", msg["successes"])),
                "any_successes": int(msg.get("any_successes", msg["successes"])),
                "trials": int(msg["trials"]),
                "online_transitions": self.online_transitions,
                "success_rate": rate,
                "mean_success_rate": self.mean_success_rate(),
                "time_s": round(self.elapsed(), 3),
            }
            self.write(row)
        elif event == "timings":
            self.timings[worker] = {k: v for k, v in msg.items() if k not in ("event", "worker")}
        return []

    def can_update(self) -> bool:
        if self.finished or not self.replay.ready:
            return False
        fresh = self.replay.inserted - self.config.warmup
        return self.learner.steps < self.config.updates_per_transition * fresh

    def update(self) -> None:
        t0 = time.perf_counter()
        if self.config.bc_weight > 0 and self.config.bc_source in MARKS:
            batch, marks = self.replay.sample_marked(self.config.batch_size, self.config.bc_source)
            metrics = self.learner.sgd_step(batch, bc_mask=marks)
        else:
            metrics = self.learner.sgd_step(self.replay.sample(self.config.batch_size))
        self.split["update"] += time.perf_counter() - t0
        step = self.learner.steps
        row = None
        if step % self.config.log_every == 0 or step == self.config.steps:
            row = self._learner_row(step, metrics)
            self.write(row)
        if step % self.config.checkpoint_every == 0 or step == self.config.steps:
            t1 = time.perf_counter()
            self.checkpoint()
            self.split["checkpoint"] += time.perf_counter() - t1
        every = self.config.snapshot_every
        if every and (step % every == 0 or step == self.config.steps):
            t1 = time.perf_counter()
            self.snapshot()
            self.split["checkpoint"] += time.perf_counter() - t1
        if self.callback is not None:
            self.callback(self._progress(row))

    def _learner_row(self, step: int, metrics: dict[str, float]) -> dict[str, Any]:
        """A ``learner`` row: losses, Q, the mix, rates and where the driver's time went."""
        w = self._window
        now = time.perf_counter()
        t_mark, step_mark, online_mark = self._mark
        window_s = max(now - t_mark, 1e-9)
        busy = sum(self.split.values())
        split = {k: round(v / window_s, 4) for k, v in self.split.items()}
        split["other"] = round(max(0.0, 1.0 - busy / window_s), 4)
        row = {
            "event": "learner",
            "step": step,
            "time_s": round(self.elapsed(), 3),
            "transitions": self.replay.inserted,
            "online_transitions": self.online_transitions,
            "prefill_transitions": self.prefill_transitions,
            "episodes": self.state["episodes"],
            "replay_size": len(self.replay),
            "replay_scripted_fraction": (
                round(self.replay.scripted_rows / len(self.replay), 4) if len(self.replay) else None
            ),
            "train_success_rate": w["successes"] / w["episodes"] if w["episodes"] else None,
            "scripted_fraction": w["scripted"] / w["episodes"] if w["episodes"] else None,
            "turned_fraction": w["turned"] / w["episodes"] if w["episodes"] else None,
            "turned_success_rate": w["turned_successes"] / w["turned"] if w["turned"] else None,
            "updates_per_s": round((step - step_mark) / window_s, 3),
            "transitions_per_s": round((self.online_transitions - online_mark) / window_s, 3),
            "time_split": split,
            **metrics,
        }
        self._window = _empty_window()
        self.split = dict.fromkeys(self.split, 0.0)
        self._mark = (now, step, self.online_transitions)
        return row

    def _progress(self, row: dict[str, Any] | None) -> TrainProgress:
        return TrainProgress(
            self.learner.steps,
            self.config.steps,
            self.replay.inserted,
            self.state["episodes"],
            self.mean_success_rate(),
            row,
        )

    def write(self, row: dict[str, Any]) -> None:
        """Append ``row`` to ``metrics.jsonl`` (flushed); an eval row reaches the callback."""
        self.metrics.write(json.dumps(row) + "\n")
        self.metrics.flush()
        if row["event"] == "eval":  # success with its Wilson 95 % interval
            low, high = wilson_interval(int(row["successes"]), int(row["trials"]))
            row = {**row, "success_ci95_low": low, "success_ci95_high": high}
        self.tb.row(row, prefix=str(row["event"]))
        if row["event"] == "eval" and self.callback is not None:
            self.callback(self._progress(row))

    def checkpoint(self) -> None:
        """Learner, replay and state, swapped in whole (:func:`.run_dir.write_checkpoint`)."""
        self.state["step"] = self.learner.steps
        self.state["elapsed_s"] = round(self.elapsed(), 3)
        write_checkpoint(self.run_dir, self.learner, self.replay, self.state)

    def snapshot(self) -> None:
        """The learner's weights at this update, kept (:func:`.run_dir.write_snapshot`)."""
        write_snapshot(
            self.run_dir,
            self.learner,
            {
                "time_s": round(self.elapsed(), 3),
                "transitions": self.replay.inserted,
                "online_transitions": self.online_transitions,
                "episodes": self.state["episodes"],
            },
        )

    def close(self) -> None:
        """Close ``metrics.jsonl`` and the TensorBoard mirror."""
        self.metrics.close()
        self.tb.close()

    def __enter__(self) -> LearnerLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- serving the robots --------------------------------------------------------------

    def serve(
        self,
        target: WorkerTarget,
        payloads: Sequence[dict[str, Any]],
        pool_options: dict[str, Any],
    ) -> RLTrainResult:
        """Run the robots (``target`` with one payload each, on a :class:`Pool` of
        ``pool_options``) until ``config.steps`` updates and return the result."""
        if self.finished:
            return self.result()
        threads_before = torch.get_num_threads()
        inline = pool_options.get("backend") == "inline"
        torch.set_num_threads(learner_threads(self.config, robots=0 if inline else None))
        self.state["learner_threads"] = torch.get_num_threads()
        try:
            with Pool(target, payloads, **pool_options) as pool:
                return self._play(pool, inline=inline)
        finally:
            torch.set_num_threads(threads_before)

    def result(self) -> RLTrainResult:
        """What the run has done so far."""
        return RLTrainResult(
            run_dir=self.run_dir,
            steps=self.learner.steps,
            transitions=self.replay.inserted,
            episodes=self.state["episodes"],
            mean_success_rate=self.mean_success_rate(),
            elapsed_s=self.elapsed(),
            robot_timings=[self.timings[i] for i in sorted(self.timings)],
        )

    def _robot_timings(self) -> None:
        """One ``robot_timings`` row per robot: where its time went."""
        for worker in sorted(self.timings):
            row = {"event": "robot_timings", "worker": worker, "step": self.learner.steps}
            self.write({**row, **self.timings[worker]})

    def _dispatch(self, pool: Pool, message: dict[str, Any]) -> None:
        if message["event"] == "_all_done":
            raise WorkerError("every robot stopped before the learner finished")
        if message["event"] == "worker_restarted":  # Ray brought a lost robot back
            self._restarted(message)
            return
        for worker, reply in self.handle(message):
            pool.send(worker, reply)

    def _play(self, pool: Pool, *, inline: bool) -> RLTrainResult:
        """Checkpoint (a prefilled replay is then never encoded again), serve the pool's
        robots to the end, checkpoint (also when interrupted) and return the result."""
        self.checkpoint()
        try:
            if inline:
                self._take_turns(pool)
            else:
                self._alternate(pool)
            self._robot_timings()
        finally:
            self.checkpoint()
        return self.result()

    def _take_turns(self, pool: Pool) -> None:
        """Inline: each robot's turn (its episode's messages); after each episode, the
        updates it allows (so every robot plays before the learner's first update)."""
        for message in pool.messages():
            self._dispatch(pool, message)
            while message["event"] == "episode" and self.can_update():
                self.update()
            if self.finished:
                break
        else:
            raise WorkerError("every robot stopped before the learner finished")
        pool.broadcast({"event": "stop"})
        for message in pool.messages():  # each robot sends its timings and ends
            self.handle(message)

    def _alternate(self, pool: Pool) -> None:
        """Processes or Ray actors: messages as they come, updates in between."""
        reader = _Reader(pool)
        try:
            while not self.finished:
                handled = False
                while (message := reader.get()) is not None:
                    self._dispatch(pool, message)
                    handled = True
                if self.can_update():
                    self.update()
                elif not handled and (message := reader.get(timeout=0.5)) is not None:
                    self._dispatch(pool, message)
        finally:
            pool.broadcast({"event": "stop"})
        deadline = time.monotonic() + 120.0  # robots finish their episode, then stop
        while reader.thread.is_alive() and time.monotonic() < deadline:
            message = reader.get(timeout=0.5)
            if message is not None and message["event"] == "timings":
                self.handle(message)
            elif message is not None and message["event"] == "worker_restarted":
                self._restarted(message)
                pool.send(int(message["worker"]), {"event": "stop"})  # its stop was lost

    def _restarted(self, message: dict[str, Any]) -> None:
        """Log a robot Ray restarted: it plays again from its payload (same seeds, attempts)."""
        row = {
            "event": "robot_restarted",
            "worker": int(message["worker"]),
            "restarts": int(message["restarts"]),
            "step": self.learner.steps,
            "time_s": round(self.elapsed(), 3),
        }
        self.write(row)


def _empty_window(episodes: int = 0, successes: int = 0, scripted: int = 0) -> dict[str, int]:
    """The episode counts of the next ``learner`` row: episodes, successes, the script's, and
    the actor's turned ones (``yaw_turn_prob``) with their successes."""
    return {
        "episodes": episodes,
        "successes": successes,
        "scripted": scripted,
        "turned": 0,
        "turned_successes": 0,
    }


class _Reader:
    """Moves a pool's messages onto a local queue from a thread (the loop never blocks on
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
        except BaseException as exc:  # noqa: BLE001 - re-raised in the loop's thread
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
