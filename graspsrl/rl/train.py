"""``train(config, encoder, out)``: K robots, one replay, one learner, the paper's protocol.

The driver (this process) owns the learner and the replay. Robots run
:func:`~graspsrl.rl.robot.run_robot` — as spawn processes (``backend="process"``, the
default) or one after another in this process (``backend="serial"``: deterministic, for
tests and debugging). The driver inserts every training episode's transitions, answers
weight requests with the newest actor, and takes learner updates while
``updates ≤ updates_per_transition × (transitions − warmup)``; it stops at
``config.steps`` updates.

``config.variant`` picks the learner: ``frozen`` trains D4PG/DDPG on the encoder's latents
(:class:`~graspsrl.rl.replay.Replay`); ``interleaved`` and ``pure`` train the conv too,
from level images (:class:`~graspsrl.rl.replay.ImageReplay`,
:class:`~graspsrl.rl.pixels.PixelLearner`). ``pure`` may run without an SRL run when
``config.encoder_network`` names the conv's preset.

A run directory::

    RUN/
      config.json         {"format", "rl": RLConfig, "world": WorldConfig, "encoder": {run,
                           model, level, in_channels} (run/model None: pure without one),
                           "spec": EncoderSpec (interleaved, pure) or None, "versions"}
      metrics.jsonl       {"event": "learner", "step", "time_s", "transitions", "episodes",
                           "replay_size", "train_success_rate", "scripted_fraction",
                           "critic_loss", "actor_loss", "q", "target_q"}    every log_every
                          {"event": "eval", "step" (learner step of the weights), "worker",
                           "attempt", "successes", "trials", "success_rate",
                           "mean_success_rate" (mean of each robot's latest), "time_s"}
      checkpoint/         learner.safetensors + learner.json, replay.safetensors (latent or
                          image replay), state.json
                          {"step", "episodes", "attempts": [per robot], "generation",
                           "latest_eval": [per robot], "elapsed_s"}

A checkpoint is written into ``checkpoint.tmp/`` and swapped in whole. ``resume=True``
continues from it: the saved config is kept (a larger ``steps`` extends the run; ``device``
is taken from the caller), the replay and learner come back exactly, robots continue their
attempt counts with fresh seeds (``generation`` + 1), and metrics rows after the
checkpoint's step are dropped.
"""

from __future__ import annotations

import dataclasses
import json
import queue as queue_mod
import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from graspsrl.collect import WorldConfig, world_config
from graspsrl.collect.pool import Pool, WorkerError
from graspsrl.config import from_dict, to_dict
from graspsrl.datasets import LEVEL_CHANNELS
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.config import RLConfig
from graspsrl.rl.learning import Learner, load_learner, make_learner
from graspsrl.rl.pixels import EncoderSpec, encoder_spec, load_pixel_learner, make_pixel_learner
from graspsrl.rl.replay import ImageReplay, Replay, RingReplay
from graspsrl.rl.robot import RLRobot, robot_payload, run_robot
from graspsrl.srl.train import resolve_device  # the SRL stage's auto/cpu/cuda rule
from graspsrl.versions import package_versions

RUN_FORMAT = "graspsrl.rl.run/1"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
CHECKPOINT_DIR = "checkpoint"
REPLAY_FILE = "replay.safetensors"
STATE_FILE = "state.json"
BACKENDS = ("process", "serial")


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


class TrainResult(NamedTuple):
    run_dir: Path
    steps: int
    transitions: int
    episodes: int
    mean_success_rate: float | None
    elapsed_s: float
    robot_timings: list[dict[str, float]]
    """Per robot: seconds in env (physics + render), disentangle, encode, act, and steps."""


def read_run_config(run: str | Path) -> dict[str, Any]:
    """``RUN/config.json`` of an RL run; anything else is an :class:`ArtifactError`."""
    path = Path(run) / CONFIG_FILE
    if not path.is_file():
        raise ArtifactError(f"not an RL run (no {CONFIG_FILE}): {run}")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"unreadable {path}: {exc.msg}") from None
    if not isinstance(meta, dict) or meta.get("format") != RUN_FORMAT:
        raise ArtifactError(f"{path} is not a graspsrl RL run config ({RUN_FORMAT})")
    return meta


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def describe_encoder(encoder_run: str | Path, level: str) -> dict[str, Any]:
    """Check the SRL run's level against ``level``; return its JSON description."""
    from graspsrl.srl.checkpoint import read_run_info

    info = read_run_info(encoder_run)
    if info.config.level != level:
        raise ConfigError(
            f"encoder {encoder_run} was trained on {info.config.level}, not {level}; "
            f"pass --level {info.config.level}"
        )
    return {
        "run": str(Path(encoder_run).resolve()),
        "model": info.config.model,
        "level": info.config.level,
        "in_channels": info.in_channels,
    }


class _Driver:
    """Learner + replay + bookkeeping; reacts to robot messages, takes updates, logs."""

    def __init__(
        self,
        config: RLConfig,
        run_dir: Path,
        learner: Learner,
        replay: RingReplay,
        state: dict[str, Any],
        callback: Callable[[TrainProgress], None] | None,
    ) -> None:
        self.config = config
        self.run_dir = run_dir
        self.learner = learner
        self.replay = replay
        self.state = state
        self.callback = callback
        self.metrics = (run_dir / METRICS_FILE).open("a")
        self.start = time.perf_counter() - float(state["elapsed_s"])
        self._window = {"episodes": 0, "successes": 0, "scripted": 0}
        self.timings: dict[int, dict[str, float]] = {}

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
            self.replay.extend(msg["transitions"])
            self.state["episodes"] += 1
            self.state["attempts"][worker] = int(msg["attempt"])
            self._window["episodes"] += 1
            self._window["successes"] += int(msg["success"])
            self._window["scripted"] += int(msg["scripted"])
        elif event == "eval":
            rate = msg["successes"] / msg["trials"]
            self.state["latest_eval"][worker] = rate
            row = {
                "event": "eval",
                "step": int(msg["learner_step"]),
                "worker": worker,
                "attempt": int(msg["attempt"]),
                "successes": int(msg["successes"]),
                "trials": int(msg["trials"]),
                "success_rate": rate,
                "mean_success_rate": self.mean_success_rate(),
                "time_s": round(self.elapsed(), 3),
            }
            self._write(row)
        elif event == "timings":
            self.timings[worker] = {k: v for k, v in msg.items() if k not in ("event", "worker")}
        return []

    def can_update(self) -> bool:
        if self.finished or not self.replay.ready:
            return False
        fresh = self.replay.inserted - self.config.warmup
        return self.learner.steps < self.config.updates_per_transition * fresh

    def update(self) -> None:
        metrics = self.learner.sgd_step(self.replay.sample(self.config.batch_size))
        step = self.learner.steps
        row = None
        if step % self.config.log_every == 0 or step == self.config.steps:
            w = self._window
            row = {
                "event": "learner",
                "step": step,
                "time_s": round(self.elapsed(), 3),
                "transitions": self.replay.inserted,
                "episodes": self.state["episodes"],
                "replay_size": len(self.replay),
                "train_success_rate": w["successes"] / w["episodes"] if w["episodes"] else None,
                "scripted_fraction": w["scripted"] / w["episodes"] if w["episodes"] else None,
                **metrics,
            }
            self._window = {"episodes": 0, "successes": 0, "scripted": 0}
            self._write(row)
        if step % self.config.checkpoint_every == 0 or step == self.config.steps:
            self.checkpoint()
        if self.callback is not None:
            self.callback(self._progress(row))

    def _progress(self, row: dict[str, Any] | None) -> TrainProgress:
        return TrainProgress(
            self.learner.steps,
            self.config.steps,
            self.replay.inserted,
            self.state["episodes"],
            self.mean_success_rate(),
            row,
        )

    def _write(self, row: dict[str, Any]) -> None:
        self.metrics.write(json.dumps(row) + "\n")
        self.metrics.flush()
        if row["event"] == "eval" and self.callback is not None:
            self.callback(self._progress(row))

    def checkpoint(self) -> None:
        """Write learner, replay and state into ``checkpoint.tmp`` and swap it in whole."""
        final = self.run_dir / CHECKPOINT_DIR
        tmp, old = (
            final.with_name(CHECKPOINT_DIR + ".tmp"),
            final.with_name(CHECKPOINT_DIR + ".old"),
        )
        shutil.rmtree(tmp, ignore_errors=True)
        self.learner.save(tmp)
        self.replay.save(tmp / REPLAY_FILE)
        self.state["step"] = self.learner.steps
        self.state["elapsed_s"] = round(self.elapsed(), 3)
        _write_json(tmp / STATE_FILE, self.state)
        if final.exists():
            final.replace(old)
        tmp.replace(final)
        shutil.rmtree(old, ignore_errors=True)

    def close(self) -> None:
        self.metrics.close()


def _new_state(robots: int) -> dict[str, Any]:
    return {
        "step": 0,
        "episodes": 0,
        "attempts": [0] * robots,
        "latest_eval": [None] * robots,
        "generation": 0,
        "elapsed_s": 0.0,
    }


def _trim_metrics(path: Path, step: int) -> None:
    """Drop rows logged after the checkpoint at ``step`` (they will be logged again)."""
    if not path.is_file():
        return
    rows = [line for line in path.read_text().splitlines() if line.strip()]
    kept = [line for line in rows if json.loads(line).get("step", 0) <= step]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(f"{line}\n" for line in kept))
    tmp.replace(path)


class _Run(NamedTuple):
    """What a (new or resumed) run uses, as its ``config.json`` records it."""

    config: RLConfig
    world: WorldConfig
    encoder_run: str | None
    """The SRL run (None only for ``pure`` without one)."""
    spec: EncoderSpec | None
    """The trained conv of ``interleaved`` / ``pure``; None for ``frozen``."""
    has_checkpoint: bool


def _reopen_run(config: RLConfig, out: Path) -> _Run:
    """Resume: the saved config (a larger ``steps`` extends it; ``device`` is the caller's)."""
    meta = read_run_config(out)
    saved = from_dict(RLConfig, meta["rl"])
    steps = max(config.steps, saved.steps)
    config = dataclasses.replace(saved, steps=steps, device=config.device)
    world = from_dict(WorldConfig, meta["world"])
    run = meta["encoder"]["run"]
    spec = None if meta.get("spec") is None else from_dict(EncoderSpec, meta["spec"])
    meta["rl"] = to_dict(config)
    _write_json(out / CONFIG_FILE, meta)
    checkpoint, old = out / CHECKPOINT_DIR, out / (CHECKPOINT_DIR + ".old")
    if not checkpoint.exists() and old.exists():
        old.replace(checkpoint)  # a swap was interrupted: the previous one is whole
    return _Run(config, world, None if run is None else str(run), spec, checkpoint.exists())


def _prepare_run(
    config: RLConfig,
    encoder: str | Path | None,
    out: Path,
    world: WorldConfig | None,
    resume: bool,
) -> _Run:
    """Validate and create (or reopen) the run directory; returns what the run uses."""
    if (out / CONFIG_FILE).is_file():
        if not resume:
            raise ArtifactError(f"{out} already holds an RL run; pass --resume to continue it")
        return _reopen_run(config, out)
    if encoder is None and config.variant == "frozen":
        raise ConfigError("variant 'frozen' needs --encoder RUN (the frozen SRL encoder)")
    world = world if world is not None else world_config("tiny")
    if encoder is not None:
        description = describe_encoder(encoder, config.level)
    else:  # pure on a conv of config.encoder_network: no SRL run behind it
        description = {
            "run": None,
            "model": None,
            "level": config.level,
            "in_channels": LEVEL_CHANNELS[config.level],
        }
    spec = None if config.variant == "frozen" else encoder_spec(config, encoder)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": RUN_FORMAT,
        "rl": to_dict(config),
        "world": to_dict(world),
        "encoder": description,
        "spec": None if spec is None else to_dict(spec),
        "versions": package_versions(),
    }
    _write_json(out / CONFIG_FILE, meta)
    return _Run(config, world, description["run"], spec, False)


def _new_learner(run: _Run, device: torch.device) -> tuple[Learner, RingReplay]:
    """The variant's fresh learner and empty replay."""
    cfg = run.config
    if run.spec is None:
        return make_learner(cfg, device=device), Replay(
            cfg.replay_capacity, warmup=cfg.warmup, seed=cfg.seed
        )
    learner = make_pixel_learner(cfg, run.spec, encoder_run=run.encoder_run, device=device)
    replay = ImageReplay(
        cfg.image_replay_capacity, channels=run.spec.channels, warmup=cfg.warmup, seed=cfg.seed
    )
    return learner, replay


def _restored_learner(run: _Run, ckpt: Path, device: torch.device) -> tuple[Learner, RingReplay]:
    """The variant's learner and replay as the checkpoint ``ckpt`` holds them."""
    learner: Learner
    replay: RingReplay
    if run.spec is None:
        learner, replay = load_learner(ckpt, device=device), Replay.load(ckpt / REPLAY_FILE)
    else:
        learner = load_pixel_learner(ckpt, device=device)
        replay = ImageReplay.load(ckpt / REPLAY_FILE)
    learner.config = run.config
    return learner, replay


def train(
    config: RLConfig,
    encoder: str | Path | None,
    out: str | Path,
    *,
    world: WorldConfig | None = None,
    resume: bool = False,
    backend: str = "process",
    callback: Callable[[TrainProgress], None] | None = None,
) -> TrainResult:
    """Train ``config.algo`` (``config.variant``) with SRL run ``encoder`` into ``out``.

    ``encoder`` is the frozen encoder (``frozen``), the SRL model whose loss is added
    (``interleaved``), or the source of the conv's preset (``pure``; None when
    ``config.encoder_network`` names one). ``world`` is the robots' world (default: the
    ``tiny`` world); its ``split`` is set per use (train objects for training, test
    objects for evaluation). See the module doc for the run directory, resuming and the
    backends.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    run_dir = Path(out)
    run = _prepare_run(config, encoder, run_dir, world, resume)
    config = run.config
    device = resolve_device(config.device)
    if run.has_checkpoint:
        ckpt = run_dir / CHECKPOINT_DIR
        learner, replay = _restored_learner(run, ckpt, device)
        state = json.loads((ckpt / STATE_FILE).read_text())
        state["generation"] = int(state["generation"]) + 1
        _trim_metrics(run_dir / METRICS_FILE, learner.steps)
    else:
        learner, replay = _new_learner(run, device)
        state = _new_state(config.robots)
    driver = _Driver(config, run_dir, learner, replay, state, callback)
    try:
        if not driver.finished:
            if backend == "serial":
                timings = _serial_loop(driver, run)
            else:
                timings = _process_loop(driver, run)
            driver.timings.update(timings)
        driver.checkpoint()
    except KeyboardInterrupt:
        driver.checkpoint()
        raise
    finally:
        driver.close()
    return TrainResult(
        run_dir=run_dir,
        steps=learner.steps,
        transitions=replay.inserted,
        episodes=state["episodes"],
        mean_success_rate=driver.mean_success_rate(),
        elapsed_s=driver.elapsed(),
        robot_timings=[driver.timings[i] for i in sorted(driver.timings)],
    )


def _serial_loop(driver: _Driver, run: _Run) -> dict[int, dict[str, float]]:
    """Robots take turns in this process: one episode each, then the updates it allows."""
    from graspsrl.srl import load_encoder

    cfg, state = driver.config, driver.state
    encoder = None
    if run.spec is None:
        assert run.encoder_run is not None
        encoder = load_encoder(run.encoder_run)
    robots: list[RLRobot] = []
    try:
        for i in range(cfg.robots):
            robot = RLRobot(
                cfg,
                run.world,
                encoder,
                robot_id=i,
                generation=state["generation"],
                attempts=state["attempts"][i],
                spec=run.spec,
            )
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


def _process_loop(driver: _Driver, run: _Run) -> dict[int, dict[str, float]]:
    """Robots in spawn processes; the driver alternates messages and learner updates."""
    cfg, state = driver.config, driver.state
    payloads = [
        robot_payload(
            cfg,
            run.world,
            run.encoder_run if run.spec is None else None,
            generation=state["generation"],
            attempts=state["attempts"][i],
            spec=run.spec,
        )
        for i in range(cfg.robots)
    ]
    with Pool(run_robot, payloads, backend="process") as pool:
        reader = _Reader(pool)

        def dispatch(message: dict[str, Any]) -> None:
            if message["event"] == "_all_done":
                raise WorkerError("every robot stopped before the learner finished")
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
    return {}
