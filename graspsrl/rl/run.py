"""One RL run as one value: :class:`RLRun` is exactly what ``RUN/config.json`` stores.

A run is its algorithm's config (:class:`~graspsrl.rl.config.RLConfig`), the encoder that
stands in the latent's place (:class:`EncoderDesc`), the robots' world
(:class:`~graspsrl.collect.WorldConfig`), the dataset its replay was prefilled from
(:class:`Prefill`), the conv it trains (:class:`EncoderSpec`, the ``interleaved`` and
``pure`` variants) and the backend its robots run on (:class:`Backend`). :func:`new_run`
builds one from what a user gives (``rl train``'s flags) and checks it before any directory
exists; :func:`write_run` and :func:`read_run` are the only writer and reader of
``config.json``::

    RUN/
      config.json    {"format": "graspsrl.rl.run/2", "rl", "encoder", "world", "prefill",
                      "network", "backend", "versions"}: to_dict of each RLRun field
      random_encoder.safetensors   the untrained encoder of an ``--encoder random`` run
      metrics.jsonl  rows of graspsrl.rl.loop.learner_loop
      checkpoint/    learner.safetensors + learner.json, replay/ (segments), state.json
      episodes*/     the recordings of ``rl eval`` (graspsrl datasets)

Runs written before :class:`RLRun` (format ``graspsrl.rl.run/1``: the conv under
``"spec"``, no ``"backend"``, encoder descriptions without a ``"kind"``) read the same way.
The layers of ``graspsrl.rl`` are drawn in ``docs/architecture.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspsrl.collect import WorldConfig, world_config
from graspsrl.config import PRESETS, check_preset, from_dict, require, to_dict
from graspsrl.core.files import read_run_json, write_json_atomic
from graspsrl.core.pool import BACKENDS
from graspsrl.datasets import LEVEL_CHANNELS
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.config import LATENT_DIM, RLConfig, success_rule
from graspsrl.versions import package_versions

RUN_FORMAT = "graspsrl.rl.run/2"
OLD_RUN_FORMATS = ("graspsrl.rl.run/1",)
"""Formats :func:`read_run` still reads (runs written before :class:`RLRun`)."""
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
CHECKPOINT_DIR = "checkpoint"
REPLAY_DIR = "replay"
"""The replay's segment directory inside ``checkpoint/``."""
REPLAY_FILE = "replay.safetensors"
"""The single-file replay of runs before segments (read, not written)."""
STATE_FILE = "state.json"
SNAPSHOT_DIR = "snapshots"
"""The learner's kept weights, one ``step_NNNNNNN/`` each (``RLConfig.snapshot_every``)."""
SNAPSHOT_FILE = "snapshot.json"
"""A snapshot's step, run time and transitions, written last: a snapshot without it is
incomplete (killed while written) and is skipped."""
RANDOM_ENCODER_FILE = "random_encoder.safetensors"


def snapshot_path(run_dir: str | Path, step: int) -> Path:
    """``RUN/snapshots/step_NNNNNNN``: the learner's weights kept at update ``step``."""
    return Path(run_dir) / SNAPSHOT_DIR / f"step_{step:07d}"


def list_snapshots(run_dir: str | Path) -> list[tuple[int, Path]]:
    """The run's complete snapshots (those with their ``snapshot.json``) as ``(step,
    directory)``, by step."""
    root = Path(run_dir) / SNAPSHOT_DIR
    found = []
    for d in root.glob("step_*") if root.is_dir() else ():
        if d.is_dir() and d.name[5:].isdigit() and (d / SNAPSHOT_FILE).is_file():
            found.append((int(d.name[5:]), d))
    return sorted(found)


ENCODER_KINDS = ("srl", "random", "truth", "none")
"""What stands in the latent's place: an SRL run's encoder, an untrained one, the ground
truth, or nothing (``pure`` without an SRL run: its conv is :attr:`RLRun.network`)."""
TRUTH_DIM = 12
"""Size of the ``truth`` baseline's state (:func:`graspsrl.rl.agent.encoders.truth_state`)."""
TRUTH_SCENE_DIM = 60
"""Size of the ``truth-scene`` baseline's state: the truth state and the expert's 48 inputs
(:func:`graspsrl.rl.agent.encoders.truth_scene_state`)."""
TRUTH_PLAN_DIM = 68
"""Size of the ``truth-plan`` baseline's state: the ``truth-scene`` state and the grasp plan's 8
numbers in the action's units (:func:`graspsrl.collect.truth.grasp_plan`)."""
SCENE_SOURCES = ("truth-scene", "truth-plan")
"""The ``--encoder`` names whose robots read the scene truth from ``info`` (no dataset holds
it, so they are never prefilled)."""
TRUTH_SOURCES = ("truth", *SCENE_SOURCES)
"""The ``--encoder`` names of the ground-truth baselines (both of kind ``truth``)."""


@dataclass(frozen=True)
class EncoderDesc:
    """The encoder of a run, as ``config.json``'s ``"encoder"`` records it."""

    kind: str = "srl"
    """One of :data:`ENCODER_KINDS` (runs written before kinds are ``srl``)."""
    run: str | None = None
    """The SRL run directory (kind ``srl``; also the SRL model of ``interleaved``)."""
    model: str | None = None
    """The SRL run's model (ae … fm_beta_vae), None for the baselines."""
    level: str = "L3"
    """The level its images are disentangled to."""
    in_channels: int = 12
    """Channels of the level image it reads (0 for ``truth``: no image)."""
    latent_dim: int = LATENT_DIM
    """Size of the vector the actor reads: 256, or 12 for ``truth`` (11 in runs made before
    the held flag), 60 for ``truth-scene``, 68 for ``truth-plan``."""
    network: str | None = None
    """The encoder's size preset (tiny, cpu, paper); ``random`` draws one of it."""
    coord_conv: bool = False
    """The encoder reads two coordinate channels more."""
    seed: int | None = None
    """``random``: the seed of its initialisation."""
    weights: str | None = None
    """``random``: its safetensors file (the run's own ``random_encoder.safetensors``)."""
    standardize: dict[str, Any] | None = None
    """``truth`` with ``truth_standardize``: ``{"mean": [12], "std": [12], "dataset_id",
    "frames"}`` of the prefill's frames."""

    def __post_init__(self) -> None:
        require(
            self.kind in ENCODER_KINDS,
            f"unknown encoder kind {self.kind!r}; known: {', '.join(ENCODER_KINDS)}",
        )


@dataclass(frozen=True)
class EncoderSpec:
    """The shared conv of a pixel variant and, for ``interleaved``, the SRL model around it."""

    network: str = "tiny"
    """Size preset of the conv (and SRL heads): tiny, cpu or paper (``graspsrl.srl``)."""
    channels: int = 12
    """Level channels C of the images it reads: 3 (L0, L1), 6 (L2), 12 (L3)."""
    srl_model: str | None = None
    """``interleaved``: the SRL model whose loss is added (ae … fm_beta_vae); None: pure."""
    beta: float = 0.1
    """β of the SRL model (beta_vae, fm_beta_vae), from the SRL run's config."""
    alpha: float = 0.1
    """α of the SRL model (fm_ae, fm_beta_vae), from the SRL run's config."""
    coord_conv: bool = False
    """Table I's conv reads two coordinate channels more (the SRL run's ``coord_conv``)."""

    def __post_init__(self) -> None:
        from graspsrl.srl.config import MODELS

        require(
            self.network in PRESETS,
            f"unknown network {self.network!r}; known: {', '.join(PRESETS)}",
        )
        require(self.channels >= 1, f"channels must be >= 1, got {self.channels}")
        require(
            self.srl_model is None or self.srl_model in MODELS,
            f"unknown SRL model {self.srl_model!r}; known: {', '.join(MODELS)}",
        )


@dataclass(frozen=True)
class Prefill:
    """The dataset whose scripted episodes fill the replay before any robot acts."""

    url: str = ""
    """The dataset's location (a path or an fsspec URL)."""
    dataset_id: str | None = None
    """Its id, once its episodes are in the replay (None before)."""
    episodes: int = 0
    transitions: int = 0
    successes: int = 0
    """Episodes, transitions and successes (under the run's rule) inserted."""
    any_object_relabelled: bool = False
    """Rewards relabelled to the any-object rule (L0)."""
    seconds: float = 0.0
    """Time the prefill took."""

    @property
    def done(self) -> bool:
        return self.dataset_id is not None


@dataclass(frozen=True)
class Backend:
    """Where the robots run: ``process`` (spawn processes), ``inline`` (in turn, in the
    calling process: deterministic) or ``ray`` (Ray actors, local or at ``address``)."""

    name: str = "process"
    """One of :data:`graspsrl.core.pool.BACKENDS` (``serial``, its old name, reads as
    ``inline``)."""
    address: str | None = None
    """``ray``: ``auto`` or ``ray://HOST:PORT`` (None: a local Ray)."""
    max_restarts: int | None = None
    """``ray``: times Ray restarts a lost robot (None: the driver's default)."""

    def __post_init__(self) -> None:
        if self.name == "serial":
            object.__setattr__(self, "name", "inline")
        require(
            self.name in BACKENDS,
            f"unknown backend {self.name!r}; known: {', '.join(BACKENDS)}",
        )
        require(
            self.name == "ray" or (self.address is None and self.max_restarts is None),
            "--address and --max-restarts need --backend ray",
        )
        require(
            self.max_restarts is None or self.max_restarts >= 0,
            f"--max-restarts must be >= 0, got {self.max_restarts}",
        )


@dataclass(frozen=True)
class RLRun:
    """Everything a run is; ``config.json`` holds ``to_dict`` of each field."""

    rl: RLConfig
    encoder: EncoderDesc
    world: WorldConfig
    prefill: Prefill | None = None
    network: EncoderSpec | None = None
    """The conv ``interleaved`` and ``pure`` train; None for ``frozen``."""
    backend: Backend = field(default_factory=Backend)
    versions: dict[str, str] = field(default_factory=dict)
    """Package versions of the process that created the run."""

    @property
    def variant(self) -> str:
        return self.rl.variant

    def to_json(self) -> dict[str, Any]:
        """``config.json``'s content (also a robot's payload: plain JSON values)."""
        out: dict[str, Any] = {"format": RUN_FORMAT}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = to_dict(value) if dataclasses.is_dataclass(value) else value
        return out

    @classmethod
    def from_json(cls, meta: dict[str, Any]) -> RLRun:
        """Inverse of :meth:`to_json`; a format-1 ``config.json`` reads as well."""
        network = meta.get("network", meta.get("spec"))  # format 1: "spec"
        prefill = meta.get("prefill")
        return cls(
            rl=from_dict(RLConfig, meta["rl"]),
            encoder=from_dict(EncoderDesc, meta["encoder"]),
            world=from_dict(WorldConfig, meta["world"]),
            prefill=None if prefill is None else from_dict(Prefill, prefill),
            network=None if network is None else from_dict(EncoderSpec, network),
            backend=from_dict(Backend, meta.get("backend") or {}),
            versions=dict(meta.get("versions") or {}),
        )


def read_run(run_dir: str | Path) -> RLRun:
    """The :class:`RLRun` of ``RUN/config.json``; anything else is one-line ArtifactError.

    A random-encoder run's weights are its own ``RUN/random_encoder.safetensors`` when that
    file is there, wherever the run was written, so a moved or copied run loads them.
    """
    path = Path(run_dir) / CONFIG_FILE
    meta = read_run_json(run_dir, CONFIG_FILE, (RUN_FORMAT, *OLD_RUN_FORMATS), "RL")
    try:
        run = RLRun.from_json(meta)
    except (KeyError, TypeError, ConfigError) as exc:
        raise ArtifactError(f"{path} is not a valid RL run config: {exc}") from None
    own = Path(run_dir) / RANDOM_ENCODER_FILE
    if run.encoder.kind == "random" and own.is_file():
        encoder = dataclasses.replace(run.encoder, weights=str(own.resolve()))
        run = dataclasses.replace(run, encoder=encoder)
    return run


def write_run(run_dir: str | Path, run: RLRun) -> None:
    """Write ``RUN/config.json`` (atomically): the one writer of a run's config."""
    meta = run.to_json()
    write_json_atomic(Path(run_dir) / CONFIG_FILE, meta)


def new_run(
    config: RLConfig,
    encoder: str | Path | None,
    *,
    world: WorldConfig | None = None,
    prefill: str | Path | None = None,
    network: str = "tiny",
    coord_conv: bool = False,
    backend: Backend | None = None,
) -> RLRun:
    """The run ``rl train`` asks for, checked (one-line ConfigErrors) before anything exists.

    ``encoder`` is an SRL run directory, ``"truth"``, ``"random"`` (an untrained encoder of
    preset ``network``, with two coordinate channels more if ``coord_conv``) or None
    (``pure`` with ``config.encoder_network`` set). ``world`` defaults to the ``tiny``
    world; the success rule (any object on L0) is resolved into both configs here.
    """
    source = None if encoder is None else str(encoder)
    frozen = config.variant == "frozen"
    require(
        source is not None or not frozen,
        "variant 'frozen' needs --encoder RUN (the frozen SRL encoder), random, truth, "
        "truth-scene or truth-plan",
    )
    require(
        source not in (*TRUTH_SOURCES, "random") or frozen,
        f"--encoder {source} is a frozen baseline; use --variant frozen",
    )
    require(
        not coord_conv or source == "random",
        "--coord-conv is for --encoder random; an SRL run's encoder keeps its own",
    )
    require(
        not config.truth_standardize or source == "truth",
        "truth_standardize is for --encoder truth runs",
    )
    require(
        not config.truth_standardize or prefill is not None,
        "truth_standardize needs --prefill DATASET (its frames give the mean and std)",
    )
    require(
        prefill is None or frozen,
        "--prefill fills a latent replay: use it with --variant frozen",
    )
    require(
        prefill is None or source not in SCENE_SOURCES,
        f"--encoder {source} cannot be prefilled: datasets hold no scene truth",
    )
    check_preset(network)
    # The paper's L0 rule: any object counts, set from the level unless given.
    config = dataclasses.replace(config, any_object_success=success_rule(config))
    world = world if world is not None else world_config("tiny")
    world = dataclasses.replace(world, any_object_success=bool(config.any_object_success))
    if source in SCENE_SOURCES:  # its robots read the expert's inputs from info
        world = dataclasses.replace(world, scene_truth=True)
    if source in TRUTH_SOURCES:  # its robots read info only: no camera to render
        world = dataclasses.replace(world, render_images=False)
    desc = describe_encoder(
        source, config.level, network=network, seed=config.seed, coord_conv=coord_conv
    )
    return RLRun(
        rl=config,
        encoder=desc,
        world=world,
        prefill=None if prefill is None else Prefill(url=str(prefill)),
        network=None if frozen else encoder_spec(config, source),
        backend=backend if backend is not None else Backend(),
        versions=package_versions(),
    )


def describe_encoder(
    source: str | None, level: str, *, network: str, seed: int, coord_conv: bool = False
) -> EncoderDesc:
    """The :class:`EncoderDesc` of ``--encoder source`` on ``level`` (an SRL run's level is
    checked against it)."""
    channels = LEVEL_CHANNELS[level]
    if source is None:
        return EncoderDesc(kind="none", level=level, in_channels=channels)
    if source == "truth":
        return EncoderDesc(kind="truth", level=level, in_channels=0, latent_dim=TRUTH_DIM)
    if source == "truth-scene":
        return EncoderDesc(kind="truth", level=level, in_channels=0, latent_dim=TRUTH_SCENE_DIM)
    if source == "truth-plan":
        return EncoderDesc(kind="truth", level=level, in_channels=0, latent_dim=TRUTH_PLAN_DIM)
    if source == "random":
        return EncoderDesc(
            kind="random",
            level=level,
            in_channels=channels,
            network=network,
            coord_conv=coord_conv,
            seed=seed,
        )
    from graspsrl.srl.checkpoint import read_run_info

    info = read_run_info(source)
    if info.config.level != level:
        raise ConfigError(
            f"encoder {source} was trained on {info.config.level}, not {level}; "
            f"pass --level {info.config.level}"
        )
    return EncoderDesc(
        kind="srl",
        run=str(Path(source).resolve()),
        model=info.config.model,
        level=level,
        in_channels=info.in_channels,
        network=info.config.network,
        coord_conv=info.config.coord_conv,
    )


def encoder_spec(config: RLConfig, encoder_run: str | None) -> EncoderSpec:
    """The conv a pixel variant trains: the SRL run's model (``interleaved``, which needs
    the run: its model, network, β and α define L_SRL) or a bare conv (``pure``: of
    ``config.encoder_network``, or of the run's preset when that is ``auto``)."""
    channels = LEVEL_CHANNELS[config.level]
    if config.variant == "interleaved":
        if encoder_run is None:
            raise ConfigError("variant 'interleaved' needs --encoder RUN (its SRL model)")
        from graspsrl.srl.checkpoint import read_run_info

        info = read_run_info(encoder_run)
        srl = info.config
        return EncoderSpec(
            srl.network, info.in_channels, srl.model, srl.beta, srl.alpha, srl.coord_conv
        )
    if config.encoder_network != "auto":
        return EncoderSpec(config.encoder_network, channels)
    if encoder_run is None:
        raise ConfigError(
            "variant 'pure' needs --encoder RUN (for its network preset) or "
            "encoder_network tiny|cpu|paper"
        )
    from graspsrl.srl.checkpoint import read_run_info

    srl = read_run_info(encoder_run).config
    return EncoderSpec(srl.network, channels, coord_conv=srl.coord_conv)
