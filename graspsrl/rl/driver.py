"""The driver: ``train(config, encoder, out)`` — K robots, one replay, one learner.

Acme's seams, one file each: the robots are :mod:`graspsrl.rl.actors` (the worker
function), episodes reach the replay through :mod:`graspsrl.rl.adder`, the learner loop is
:class:`~graspsrl.rl.learner_loop.LearnerLoop`, the run directory and its checkpoint are
:mod:`graspsrl.rl.run_dir`. This module wires them: robots run
:func:`~graspsrl.rl.actors.run_robot` as spawn processes (``backend="process"``, the
default; a reader thread moves their messages onto a local queue so the loop takes
learner updates between messages), as Ray actors (``backend="ray"``, local or on the
cluster at ``address``: the same loop over :class:`~graspsrl.core.pool.Pool`'s ray
backend; weights reach the robots through Ray's object store, ``ray.put`` once per
message; a robot lost mid-run is restarted by Ray up to ``max_restarts`` times, default
:data:`ROBOT_RESTARTS`, and a ``{"event": "robot_restarted", "worker", "restarts",
"step", "time_s"}`` row goes to ``metrics.jsonl`` while the learner goes on) or one after
another in this process (``backend="serial"``: deterministic, for tests and debugging).

``config.variant`` picks the learner: ``frozen`` trains D4PG/DDPG on the encoder's latents
(:class:`~graspsrl.rl.replay.Replay`); ``interleaved`` and ``pure`` train the conv too,
from level images (:class:`~graspsrl.rl.replay.ImageReplay`,
:class:`~graspsrl.rl.pixel_variants.PixelLearner`). ``pure`` may run without an SRL run
when ``config.encoder_network`` names the conv's preset.

``resume=True`` continues from the run's checkpoint: the saved config is kept (a larger
``steps`` extends the run; ``device`` is taken from the caller), the replay and learner
come back exactly, robots continue their attempt counts with fresh seeds
(``generation`` + 1), and metrics rows after the checkpoint's step are dropped. A learner
killed at any instant (SIGKILL included) resumes from its last checkpoint: it loses at
most ``checkpoint_every`` updates.
"""

from __future__ import annotations

import queue as queue_mod
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import torch

from graspsrl.collect import WorldConfig
from graspsrl.core.device import resolve_device
from graspsrl.core.files import trim_jsonl, write_json_atomic
from graspsrl.core.lock import writer_locked
from graspsrl.core.pool import Pool, WorkerError
from graspsrl.errors import ConfigError
from graspsrl.rl import encoders
from graspsrl.rl.actors import RLRobot, robot_payload, run_robot
from graspsrl.rl.adder import NStepAdder
from graspsrl.rl.config import RLConfig, learner_threads
from graspsrl.rl.learner_loop import LearnerLoop, TrainProgress
from graspsrl.rl.replay import RingReplay
from graspsrl.rl.run_dir import (
    CONFIG_FILE,
    METRICS_FILE,
    RunSpec,
    new_learner,
    new_state,
    prepare_run,
    read_checkpoint,
)

BACKENDS = ("process", "serial", "ray")
ROBOT_RESTARTS = 3
"""Restarts Ray grants a lost robot on the ray backend when none are asked for."""


class TrainResult(NamedTuple):
    run_dir: Path
    steps: int
    transitions: int
    episodes: int
    mean_success_rate: float | None
    elapsed_s: float
    robot_timings: list[dict[str, float]]
    """Per robot: seconds in env (physics + render), disentangle, encode, act, and steps."""


@writer_locked("out")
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
    coord_conv: bool = False,
    address: str | None = None,
    max_restarts: int | None = None,
) -> TrainResult:
    """Train ``config.algo`` (``config.variant``) with SRL run ``encoder`` into ``out``.

    ``encoder`` is the frozen encoder (``frozen``), the SRL model whose loss is added
    (``interleaved``), or the source of the conv's preset (``pure``; None when
    ``config.encoder_network`` names one). ``world`` is the robots' world (default: the
    ``tiny`` world); its ``split`` is set per use (train objects for training, test
    objects for evaluation). ``encoder`` may also be ``"truth"`` or ``"random"`` (the
    baselines of :mod:`graspsrl.rl.encoders`; ``network`` is the random encoder's preset,
    ``coord_conv`` whether it reads two coordinate channels more).
    ``prefill`` is a dataset of scripted episodes inserted into the replay before any robot
    acts (:mod:`graspsrl.rl.prefill`), unless the run resumes from a checkpoint, whose
    replay already holds it. See the module doc for the run
    directory, resuming and the backends (``address``, ``max_restarts``: ray only).
    """
    pool_options = _pool_options(backend, address, max_restarts)
    run_dir = Path(out)
    from graspsrl.datasets import open_dataset

    prefill_ds = None
    if prefill is not None and not (run_dir / CONFIG_FILE).is_file():
        prefill_ds = open_dataset(prefill)  # a bad dataset fails before the run exists
    _check_new_run(config, encoder, prefill, run_dir, coord_conv)
    run = prepare_run(config, encoder, run_dir, world, resume, network, coord_conv)
    config = run.config
    run = _standardize_truth(run, prefill_ds, prefill, run_dir)
    device = resolve_device(config.device)
    threads_before = torch.get_num_threads()
    robots_in_process = 0 if backend == "serial" else config.robots
    torch.set_num_threads(learner_threads(config, robots=robots_in_process))
    if run.has_checkpoint:
        learner, replay, state = read_checkpoint(run, run_dir, device)
        trim_jsonl(run_dir / METRICS_FILE, learner.steps)  # logged again after the checkpoint
    else:
        learner, replay = new_learner(run, device)
        state = new_state(config.robots)
        # No checkpoint yet: a new run, or one killed before its first checkpoint (during
        # the prefill itself), which fills the replay again from the start.
        if prefill is not None and prefill_ds is None:
            prefill_ds = open_dataset(prefill)
        if prefill_ds is not None and run.spec is None:
            state["prefill"] = _prefill(replay, run, prefill_ds, run_dir)
        elif prefill_ds is not None:
            raise ConfigError("--prefill fills a latent replay: use it with --variant frozen")
    state["learner_threads"] = torch.get_num_threads()
    driver = LearnerLoop(config, run_dir, learner, replay, state, callback)
    if state.get("prefill") and learner.steps == 0 and not run.has_checkpoint:
        record = state["prefill"]  # prefilled episodes are scripted experience in the mix
        driver.seed_window(record["episodes"], record["successes"])
        driver.checkpoint()  # a resume never encodes the dataset again
    try:
        if not driver.finished:
            if backend == "serial":
                timings = _serial_loop(driver, run)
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
    return TrainResult(
        run_dir=run_dir,
        steps=learner.steps,
        transitions=replay.inserted,
        episodes=state["episodes"],
        mean_success_rate=driver.mean_success_rate(),
        elapsed_s=driver.elapsed(),
        robot_timings=[driver.timings[i] for i in sorted(driver.timings)],
    )


def _pool_options(backend: str, address: str | None, max_restarts: int | None) -> dict[str, Any]:
    """The robots' :class:`Pool` options of ``backend`` (checked: one-line errors)."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if backend != "ray" and (address is not None or max_restarts is not None):
        raise ConfigError("--address and --max-restarts need --backend ray")
    if max_restarts is not None and max_restarts < 0:
        raise ConfigError(f"--max-restarts must be >= 0, got {max_restarts}")
    if backend != "ray":
        return {"backend": "process"}
    from graspsrl.core.ray_backend import connect

    connect(address)  # no Ray, or no cluster at ``address``: fail before the run dir exists
    restarts = ROBOT_RESTARTS if max_restarts is None else max_restarts
    return {"backend": "ray", "address": address, "max_restarts": restarts}


def _check_new_run(
    config: RLConfig,
    encoder: str | Path | None,
    prefill: str | Path | None,
    run_dir: Path,
    coord_conv: bool = False,
) -> None:
    """Refuse a new run's ``truth_standardize`` without its encoder or data, and
    ``coord_conv`` on anything but ``--encoder random``, before the run directory exists."""
    if (run_dir / CONFIG_FILE).is_file():
        return
    if coord_conv and str(encoder) != "random":
        raise ConfigError(
            "--coord-conv is for --encoder random; an SRL run's encoder keeps its own"
        )
    if not config.truth_standardize:
        return
    if str(encoder) != "truth":
        raise ConfigError("truth_standardize is for --encoder truth runs")
    if prefill is None:
        raise ConfigError(
            "truth_standardize needs --prefill DATASET (its frames give the mean and std)"
        )


def _standardize_truth(
    run: RunSpec, dataset: Any, prefill: str | Path | None, run_dir: Path
) -> RunSpec:
    """A ``truth_standardize`` run's encoder description with the prefill's statistics.

    Computed once, when the run is new, and written into config.json before any robot
    acts; a resumed run reads them back with the rest of its description.
    """
    if not run.config.truth_standardize or run.encoder.get("standardize"):
        return run
    if encoders.kind(run.encoder) != "truth" or prefill is None:
        raise ConfigError(
            "truth_standardize needs --encoder truth and --prefill DATASET (its frames give "
            "the mean and std)"
        )
    from graspsrl.datasets import open_dataset
    from graspsrl.rl.prefill import truth_statistics_of

    ds = dataset if dataset is not None else open_dataset(prefill)
    desc = {**run.encoder, "standardize": truth_statistics_of(ds)}
    meta = {**run.meta, "encoder": desc}
    write_json_atomic(run_dir / CONFIG_FILE, meta)
    return run._replace(encoder=desc, meta=meta)


def _prefill(replay: RingReplay, run: RunSpec, dataset: Any, run_dir: Path) -> dict[str, Any]:
    """Insert ``dataset``'s episodes (through the adder) and record what went in."""
    from graspsrl.rl.prefill import prefill_episodes

    cfg = run.config
    episodes = successes = 0
    adder = NStepAdder(replay, n_step=cfg.n_step, gamma=cfg.gamma)
    t0 = time.perf_counter()
    for ep in prefill_episodes(
        dataset,
        run.encoder,
        cfg.level,
        run.world,
        any_object=bool(cfg.any_object_success),
    ):
        adder.add_episode(ep.transitions, scripted=True)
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
    write_json_atomic(run_dir / CONFIG_FILE, meta)
    return record


def _serial_loop(driver: LearnerLoop, run: RunSpec) -> dict[int, dict[str, float]]:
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


def _process_loop(
    driver: LearnerLoop, run: RunSpec, pool_options: dict[str, Any]
) -> dict[int, dict[str, float]]:
    """Robots in spawn processes or Ray actors (``pool_options``, :class:`Pool`'s); the
    driver alternates messages and learner updates."""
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
