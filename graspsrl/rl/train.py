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
from graspsrl.rl import encoders
from graspsrl.rl.adder import n_step_transitions
from graspsrl.rl.config import RLConfig, learner_threads, success_rule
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
        self.split = dict.fromkeys(("update", "handle", "wait", "checkpoint"), 0.0)
        """Seconds of the driver's time per part since the last learner row."""
        self._mark = (time.perf_counter(), self.learner.steps, self.online_transitions)

    @property
    def prefill_transitions(self) -> int:
        return int((self.state.get("prefill") or {}).get("transitions", 0))

    @property
    def online_transitions(self) -> int:
        """Transitions the robots inserted (the curves' x-axis); prefill excluded."""
        return self.replay.inserted - self.prefill_transitions

    def insert(self, transitions: dict[str, Any]) -> None:
        """One episode's one-step transitions through the adder into the replay."""
        self.replay.extend(n_step_transitions(transitions, self.config.n_step, self.config.gamma))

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
            self.insert(msg["transitions"])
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
                "target_successes": int(msg.get("target_successes", msg["successes"])),
                "any_successes": int(msg.get("any_successes", msg["successes"])),
                "trials": int(msg["trials"]),
                "online_transitions": self.online_transitions,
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
        t0 = time.perf_counter()
        metrics = self.learner.sgd_step(self.replay.sample(self.config.batch_size))
        self.split["update"] += time.perf_counter() - t0
        step = self.learner.steps
        row = None
        if step % self.config.log_every == 0 or step == self.config.steps:
            row = self._learner_row(step, metrics)
            self._write(row)
        if step % self.config.checkpoint_every == 0 or step == self.config.steps:
            t1 = time.perf_counter()
            self.checkpoint()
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
            "train_success_rate": w["successes"] / w["episodes"] if w["episodes"] else None,
            "scripted_fraction": w["scripted"] / w["episodes"] if w["episodes"] else None,
            "updates_per_s": round((step - step_mark) / window_s, 3),
            "transitions_per_s": round((self.online_transitions - online_mark) / window_s, 3),
            "time_split": split,
            **metrics,
        }
        self._window = {"episodes": 0, "successes": 0, "scripted": 0}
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
    """The SRL run (None for ``pure`` without one, and for the truth/random baselines)."""
    spec: EncoderSpec | None
    """The trained conv of ``interleaved`` / ``pure``; None for ``frozen``."""
    has_checkpoint: bool
    encoder: dict[str, Any]
    """``config.json``'s encoder description (:mod:`graspsrl.rl.encoders`)."""
    meta: dict[str, Any]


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
    return _Run(
        config,
        world,
        None if run is None else str(run),
        spec,
        checkpoint.exists(),
        dict(meta["encoder"]),
        meta,
    )


def _prepare_run(
    config: RLConfig,
    encoder: str | Path | None,
    out: Path,
    world: WorldConfig | None,
    resume: bool,
    network: str = "tiny",
) -> _Run:
    """Validate and create (or reopen) the run directory; returns what the run uses."""
    if (out / CONFIG_FILE).is_file():
        if not resume:
            raise ArtifactError(f"{out} already holds an RL run; pass --resume to continue it")
        return _reopen_run(config, out)
    if encoder is None and config.variant == "frozen":
        raise ConfigError(
            "variant 'frozen' needs --encoder RUN (the frozen SRL encoder), random or truth"
        )
    baseline = str(encoder) in ("truth", "random")
    if baseline and config.variant != "frozen":
        raise ConfigError(f"--encoder {encoder} is a frozen baseline; use --variant frozen")
    # The paper's L0 rule: any object counts, set from the level unless given.
    config = dataclasses.replace(config, any_object_success=success_rule(config))
    world = world if world is not None else world_config("tiny")
    world = dataclasses.replace(world, any_object_success=bool(config.any_object_success))
    if config.variant == "frozen":
        description = encoders.describe(
            encoder, level=config.level, network=network, seed=config.seed, run_dir=out
        )
    elif encoder is not None:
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
        "prefill": None,
        "versions": package_versions(),
    }
    _write_json(out / CONFIG_FILE, meta)
    return _Run(config, world, description["run"], spec, False, description, meta)


def _new_learner(run: _Run, device: torch.device) -> tuple[Learner, RingReplay]:
    """The variant's fresh learner and empty replay."""
    cfg = run.config
    if run.spec is None:
        dim = encoders.latent_dim(run.encoder)
        return make_learner(cfg, device=device, latent_dim=dim), Replay(
            cfg.replay_capacity, warmup=cfg.warmup, seed=cfg.seed, latent_dim=dim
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
    prefill: str | Path | None = None,
    network: str = "tiny",
) -> TrainResult:
    """Train ``config.algo`` (``config.variant``) with SRL run ``encoder`` into ``out``.

    ``encoder`` is the frozen encoder (``frozen``), the SRL model whose loss is added
    (``interleaved``), or the source of the conv's preset (``pure``; None when
    ``config.encoder_network`` names one). ``world`` is the robots' world (default: the
    ``tiny`` world); its ``split`` is set per use (train objects for training, test
    objects for evaluation). ``encoder`` may also be ``"truth"`` or ``"random"`` (the
    baselines of :mod:`graspsrl.rl.encoders`; ``network`` is the random encoder's preset).
    ``prefill`` is a dataset of scripted episodes inserted into the replay before any robot
    acts (:mod:`graspsrl.rl.prefill`; a new run only). See the module doc for the run
    directory, resuming and the backends.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    run_dir = Path(out)
    if prefill is not None and not (run_dir / CONFIG_FILE).is_file():
        from graspsrl.datasets import open_dataset

        prefill_ds = open_dataset(prefill)  # a bad dataset fails before the run exists
    run = _prepare_run(config, encoder, run_dir, world, resume, network)
    config = run.config
    device = resolve_device(config.device)
    threads_before = torch.get_num_threads()
    robots_in_process = 0 if backend == "serial" else config.robots
    torch.set_num_threads(learner_threads(config, robots=robots_in_process))
    if run.has_checkpoint:
        ckpt = run_dir / CHECKPOINT_DIR
        learner, replay = _restored_learner(run, ckpt, device)
        state = json.loads((ckpt / STATE_FILE).read_text())
        state["generation"] = int(state["generation"]) + 1
        _trim_metrics(run_dir / METRICS_FILE, learner.steps)
    else:
        learner, replay = _new_learner(run, device)
        state = _new_state(config.robots)
        if prefill is not None and not run.has_checkpoint and run.spec is None:
            state["prefill"] = _prefill(replay, run, prefill_ds, run_dir)
        elif prefill is not None:
            raise ConfigError("--prefill fills a latent replay: use it with --variant frozen")
    state["learner_threads"] = torch.get_num_threads()
    driver = _Driver(config, run_dir, learner, replay, state, callback)
    if state.get("prefill") and learner.steps == 0 and not run.has_checkpoint:
        record = state["prefill"]  # prefilled episodes are scripted experience in the mix
        driver._window = {
            "episodes": record["episodes"],
            "successes": record["successes"],
            "scripted": record["episodes"],
        }
        driver.checkpoint()  # a resume never encodes the dataset again
    try:
        if not driver.finished:
            if backend == "serial":
                timings = _serial_loop(driver, run)
            else:
                timings = _process_loop(driver, run)
            driver.timings.update(timings)
            for worker in sorted(driver.timings):  # where the robots' time went
                row = {"event": "robot_timings", "worker": worker, "step": learner.steps}
                driver._write({**row, **driver.timings[worker]})
        driver.checkpoint()
    except KeyboardInterrupt:
        driver.checkpoint()
        raise
    finally:
        driver.close()
        torch.set_num_threads(threads_before)
    return TrainResult(
        run_dir=run_dir,
        steps=learner.steps,
        transitions=replay.inserted,
        episodes=state["episodes"],
        mean_success_rate=driver.mean_success_rate(),
        elapsed_s=driver.elapsed(),
        robot_timings=[driver.timings[i] for i in sorted(driver.timings)],
    )


def _prefill(replay: RingReplay, run: _Run, dataset: Any, run_dir: Path) -> dict[str, Any]:
    """Insert ``dataset``'s episodes (through the adder) and record what went in."""
    from graspsrl.rl.prefill import prefill_episodes

    cfg = run.config
    episodes = successes = 0
    t0 = time.perf_counter()
    for ep in prefill_episodes(
        dataset,
        run.encoder,
        cfg.level,
        run.world,
        any_object=bool(cfg.any_object_success),
    ):
        replay.extend(n_step_transitions(ep.transitions, cfg.n_step, cfg.gamma))
        episodes += 1
        successes += int(ep.success)
    record = {
        "dataset_id": dataset.id,
        "url": str(dataset.url),
        "episodes": episodes,
        "transitions": replay.inserted,
        "successes": successes,
        "any_object_relabelled": bool(cfg.any_object_success),
        "seconds": round(time.perf_counter() - t0, 3),
    }
    meta = dict(run.meta)
    meta["prefill"] = record
    _write_json(run_dir / CONFIG_FILE, meta)
    return record


def _serial_loop(driver: _Driver, run: _Run) -> dict[int, dict[str, float]]:
    """Robots take turns in this process: one episode each, then the updates it allows."""

    cfg, state = driver.config, driver.state
    robots: list[RLRobot] = []
    try:
        for i in range(cfg.robots):
            observer = None
            if run.spec is None:
                observer = encoders.make_observer(run.encoder, cfg.level)
            robot = RLRobot(
                cfg,
                run.world,
                None,
                robot_id=i,
                generation=state["generation"],
                attempts=state["attempts"][i],
                spec=run.spec,
                latent_dim=encoders.latent_dim(run.encoder),
                observer=observer,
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
            run.encoder if run.spec is None else None,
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
