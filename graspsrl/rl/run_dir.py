"""An RL run directory: its config, its checkpoint, and the learner and replay they rebuild.

::

    RUN/
      config.json         {"format", "rl": RLConfig, "world": WorldConfig, "encoder": {run,
                           model, level, in_channels} (run/model None: pure without one),
                           "spec": EncoderSpec (interleaved, pure) or None, "prefill",
                           "versions"}
      metrics.jsonl       rows of :mod:`graspsrl.rl.learner_loop`
      checkpoint/         learner.safetensors + learner.json, replay/ (index.json +
                          seg_*.safetensors: latent or image replay; an older run's
                          replay.safetensors still loads), state.json
                          {"step", "episodes", "attempts": [per robot], "generation",
                           "latest_eval": [per robot], "elapsed_s", "learner_threads",
                           "prefill"}

A checkpoint is written into ``checkpoint.tmp/``, flushed and swapped in whole
(:func:`graspsrl.core.checkpoint.commit_dir`). Resuming keeps the saved config (a larger
``steps`` extends the run; ``device`` is the caller's).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any, NamedTuple

import torch

from graspsrl.collect import WorldConfig, world_config
from graspsrl.config import from_dict, to_dict
from graspsrl.core.checkpoint import commit_dir
from graspsrl.core.files import read_run_json, recover_swap, write_json_atomic
from graspsrl.datasets import LEVEL_CHANNELS
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import encoders
from graspsrl.rl.config import RLConfig, success_rule
from graspsrl.rl.learning import Learner, load_learner, make_learner
from graspsrl.rl.pixel_variants import (
    EncoderSpec,
    encoder_spec,
    load_pixel_learner,
    make_pixel_learner,
)
from graspsrl.rl.replay import ImageReplay, Replay, RingReplay
from graspsrl.versions import package_versions

RUN_FORMAT = "graspsrl.rl.run/1"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
CHECKPOINT_DIR = "checkpoint"
REPLAY_DIR = "replay"
"""The replay's segment directory inside ``checkpoint/``."""
REPLAY_FILE = "replay.safetensors"
"""The single-file replay of runs before segments (read, not written, by runs)."""
STATE_FILE = "state.json"


def read_run_config(run: str | Path) -> dict[str, Any]:
    """``RUN/config.json`` of an RL run; anything else is an :class:`ArtifactError`.

    A random-encoder run keeps its encoder's weights in ``RUN/random_encoder.safetensors``;
    when that file is there, the description points at it, wherever the run was written, so
    a moved or copied run loads its own weights.
    """
    meta = read_run_json(run, CONFIG_FILE, RUN_FORMAT, "RL")
    enc = meta.get("encoder")
    own = Path(run) / encoders.RANDOM_ENCODER_FILE
    if isinstance(enc, dict) and encoders.kind(enc) == "random" and own.is_file():
        meta["encoder"] = {**enc, "weights": str(own.resolve())}
    return meta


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


def new_state(robots: int) -> dict[str, Any]:
    """The driver state of a new run (see the module doc)."""
    return {
        "step": 0,
        "episodes": 0,
        "attempts": [0] * robots,
        "latest_eval": [None] * robots,
        "generation": 0,
        "elapsed_s": 0.0,
    }


class RunSpec(NamedTuple):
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


def reopen_run(config: RLConfig, out: Path) -> RunSpec:
    """Resume: the saved config (a larger ``steps`` extends it; ``device`` is the caller's)."""
    meta = read_run_config(out)
    saved = from_dict(RLConfig, meta["rl"])
    steps = max(config.steps, saved.steps)
    config = dataclasses.replace(saved, steps=steps, device=config.device)
    world = from_dict(WorldConfig, meta["world"])
    run = meta["encoder"]["run"]
    spec = None if meta.get("spec") is None else from_dict(EncoderSpec, meta["spec"])
    meta["rl"] = to_dict(config)
    write_json_atomic(out / CONFIG_FILE, meta)
    checkpoint = out / CHECKPOINT_DIR
    recover_swap(checkpoint)  # a swap was interrupted: the previous one is whole
    return RunSpec(
        config,
        world,
        None if run is None else str(run),
        spec,
        checkpoint.exists(),
        dict(meta["encoder"]),
        meta,
    )


def prepare_run(
    config: RLConfig,
    encoder: str | Path | None,
    out: Path,
    world: WorldConfig | None,
    resume: bool,
    network: str = "tiny",
    coord_conv: bool = False,
) -> RunSpec:
    """Validate and create (or reopen) the run directory; returns what the run uses."""
    if (out / CONFIG_FILE).is_file():
        if not resume:
            raise ArtifactError(f"{out} already holds an RL run; pass --resume to continue it")
        return reopen_run(config, out)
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
            encoder,
            level=config.level,
            network=network,
            seed=config.seed,
            run_dir=out,
            coord_conv=coord_conv,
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
    write_json_atomic(out / CONFIG_FILE, meta)
    return RunSpec(config, world, description["run"], spec, False, description, meta)


def new_learner(run: RunSpec, device: torch.device) -> tuple[Learner, RingReplay]:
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


def read_checkpoint(
    run: RunSpec, run_dir: Path, device: torch.device
) -> tuple[Learner, RingReplay, dict[str, Any]]:
    """The variant's learner, replay and driver state as ``RUN/checkpoint/`` holds them.

    The replay is the segment directory ``replay/``, or an older run's single
    ``replay.safetensors``. The state's ``generation`` is advanced (fresh robot seeds).
    """
    ckpt = run_dir / CHECKPOINT_DIR
    learner: Learner
    replay_cls: type[RingReplay]
    if run.spec is None:
        learner, replay_cls = load_learner(ckpt, device=device), Replay
    else:
        learner, replay_cls = load_pixel_learner(ckpt, device=device), ImageReplay
    segments = ckpt / REPLAY_DIR
    replay = replay_cls.load_any(segments if segments.is_dir() else ckpt / REPLAY_FILE)
    learner.config = run.config
    state = json.loads((ckpt / STATE_FILE).read_text())
    state["generation"] = int(state["generation"]) + 1
    return learner, replay, state


def write_checkpoint(
    run_dir: Path, learner: Learner, replay: RingReplay, state: dict[str, Any]
) -> None:
    """Learner, replay and ``state`` into ``checkpoint.tmp/``, then swapped in whole.

    The replay writes only the segments changed since the last checkpoint and links the
    rest from it (:meth:`~graspsrl.rl.replay.RingReplay.save_segments`), so the time is
    the new rows', not the replay's; the swap keeps one complete checkpoint at any instant.
    """
    final = run_dir / CHECKPOINT_DIR
    tmp = final.with_name(CHECKPOINT_DIR + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    learner.save(tmp)
    replay.save_segments(tmp / REPLAY_DIR, previous=final / REPLAY_DIR)
    write_json_atomic(tmp / STATE_FILE, state)
    commit_dir(tmp, final)  # flushed, then swapped in whole
