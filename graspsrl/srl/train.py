"""Train one SRL model on one level of a stored dataset; resumable, logged, checkpointed.

``train(config, data, out)`` reads the level tensors through the dataset reader
(``torch_dataset(level, kind, episodes)``), holds out ``val_fraction`` of the episodes
(seeded, recorded in ``config.json``), and runs Adam for ``config.steps`` steps. Frame
models read frames; forward models read (x_t, a_t, x_t+1) transitions within episodes.

Reproducibility: the model is initialised from ``seed`` inside a forked torch RNG (no
global state is touched), the batch of step ``s`` and its VAE noise are functions of
``(seed, s)``, and the checkpoint holds the optimizer state — so ``resume=True`` from a
checkpoint at step k ends in the same weights as an uninterrupted run (on one device).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch.utils.data import Dataset

from graspsrl.config import to_dict
from graspsrl.core.device import resolve_device as resolve_device  # re-export (older callers)
from graspsrl.core.files import trim_jsonl, write_json_atomic
from graspsrl.core.lock import writer_locked
from graspsrl.core.tblog import MetricsLog
from graspsrl.errors import ArtifactError, ConfigError, DatasetError
from graspsrl.srl.checkpoint import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    METRICS_FILE,
    RECON_DIR,
    RUN_FORMAT,
    load_model_state,
    load_optimizer_state,
    read_checkpoint,
    read_run_info,
    save_checkpoint,
)
from graspsrl.srl.config import SRLConfig
from graspsrl.srl.data import (
    DatasetLike,
    InMemoryDataset,
    SRLBatch,
    StepBatches,
    describe_source,
    episode_indices,
    evenly_spaced,
    load_all,
    make_loader,
    mix_seed,
    open_source,
    same_source,
    split_episodes,
    to_batch,
)
from graspsrl.srl.grid import save_recon_grid
from graspsrl.srl.models import SRLModel, model_from_config, uses_transitions
from graspsrl.srl.networks import IMAGE_SIZE
from graspsrl.versions import package_versions

# Keys a resumed run may change; every other config key must match the saved run.
RESUMABLE_KEYS = (
    "steps",
    "log_every",
    "eval_every",
    "checkpoint_every",
    "num_workers",
    "in_memory",
    "device",
    "log",
)
NOISE_TRAIN, NOISE_VAL = 1, 2


class Progress(NamedTuple):
    """Reported to the callback after every step."""

    step: int
    steps: int
    row: dict[str, Any] | None
    """The metrics row written at this step (train or val), else ``None``."""


class TrainResult(NamedTuple):
    run_dir: Path
    step: int
    model: SRLModel
    """The trained model (training mode); the run's checkpoint holds the same weights."""
    train: dict[str, Any] | None
    """Last train metrics row."""
    val: dict[str, Any] | None
    """Last validation metrics row."""


def train_threads(cfg: SRLConfig) -> int:
    """Torch threads for training: ``cfg.threads``, or torch's own count where it is 0."""
    return cfg.threads if cfg.threads > 0 else torch.get_num_threads()


def level_dataset(ds: DatasetLike, level: str, kind: str, episodes: list[int]) -> Dataset[Any]:
    """The reader's torch dataset for ``episodes``; an absent level is a DatasetError."""
    levels = getattr(ds, "levels", None)
    if levels is not None and level not in levels:
        have = ", ".join(levels) or "none"
        raise DatasetError(f"level {level} is not materialized in the dataset (have: {have})")
    return ds.torch_dataset(level=level, kind=kind, episodes=episodes)


def input_channels(dataset: Dataset[Any]) -> int:
    """C of the dataset's ``x`` (C,128,128); other image sizes are a DatasetError."""
    if len(dataset) == 0:  # type: ignore[arg-type]
        raise DatasetError("the training split holds no samples")
    x = dataset[0]["x"]
    if x.ndim != 3 or tuple(x.shape[1:]) != (IMAGE_SIZE, IMAGE_SIZE):
        raise DatasetError(
            f"level tensors must be (C,{IMAGE_SIZE},{IMAGE_SIZE}), got {tuple(x.shape)}"
        )
    return int(x.shape[0])


def init_model(cfg: SRLConfig, channels: int) -> SRLModel:
    """The config's model, initialised from ``cfg.seed`` without touching global RNG state."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        return model_from_config(cfg, channels)


def _merge_resumed(saved: SRLConfig, new: SRLConfig) -> SRLConfig:
    changed = [
        f.name
        for f in dataclasses.fields(SRLConfig)
        if f.name not in RESUMABLE_KEYS and getattr(saved, f.name) != getattr(new, f.name)
    ]
    if changed:
        diffs = ", ".join(f"{k}: {getattr(saved, k)!r} -> {getattr(new, k)!r}" for k in changed)
        raise ConfigError(f"cannot resume with a different config ({diffs})")
    return dataclasses.replace(saved, **{k: getattr(new, k) for k in RESUMABLE_KEYS})


class _Run(NamedTuple):
    cfg: SRLConfig
    split: dict[str, list[int]]
    resume: bool


def _prepare_run(
    cfg: SRLConfig, ds: DatasetLike, source: dict[str, Any], out: Path, resume: bool
) -> _Run:
    has_config = (out / CONFIG_FILE).is_file()
    if resume and has_config:
        info = read_run_info(out)
        if not same_source(info.dataset, source):
            raise DatasetError(
                f"run {out} was trained on {info.dataset.get('path')}, not {source['path']}"
            )
        return _Run(_merge_resumed(info.config, cfg), info.split, (out / CHECKPOINT_FILE).is_file())
    if has_config:
        raise ArtifactError(f"run directory {out} already holds a run; resume it or pick another")
    train_eps, val_eps = split_episodes(episode_indices(ds), cfg.val_fraction, cfg.seed)
    return _Run(cfg, {"train": train_eps, "val": val_eps}, False)


def _write_config(
    out: Path, cfg: SRLConfig, channels: int, source: dict[str, Any], split: dict[str, list[int]]
) -> None:
    write_json_atomic(
        out / CONFIG_FILE,
        {
            "format": RUN_FORMAT,
            "srl": to_dict(cfg),
            "in_channels": channels,
            "dataset": source,
            "split": split,
            "versions": package_versions(),
        },
        sort_keys=True,
    )


def _to_device(batch: SRLBatch, device: torch.device) -> SRLBatch:
    def move(t: torch.Tensor | None) -> torch.Tensor | None:
        return None if t is None else t.to(device, non_blocking=True)

    return SRLBatch(
        x=batch.x.to(device),
        state=batch.state.to(device),
        gripper_pos=batch.gripper_pos.to(device),
        target_pos=batch.target_pos.to(device),
        action=move(batch.action),
        x_next=move(batch.x_next),
    )


def _row(
    step: int, split: str, sums: dict[str, float], count: int, **extra: float
) -> dict[str, Any]:
    row: dict[str, Any] = {"step": step, "split": split}
    row.update({k: v / count for k, v in sums.items()})
    row.update(extra)
    return row


class _Validator:
    """Fixed, evenly spaced validation samples; val loss and the reconstruction grid."""

    def __init__(
        self, dataset: Dataset[Any], cfg: SRLConfig, device: torch.device, out: Path
    ) -> None:
        n = len(dataset)  # type: ignore[arg-type]
        self.dataset, self.cfg, self.device, self.out = dataset, cfg, device, out
        self.indices = evenly_spaced(n, cfg.val_batches * cfg.batch_size)
        self.grid_indices = evenly_spaced(n, cfg.grid_samples)

    @torch.no_grad()
    def __call__(self, model: SRLModel, step: int) -> dict[str, Any]:
        model.eval()
        gen = torch.Generator(device=self.device).manual_seed(mix_seed(self.cfg.seed, NOISE_VAL))
        sums: dict[str, float] = {}
        count = 0
        for batch in load_all(self.dataset, self.indices, self.cfg.batch_size):
            batch = _to_device(batch, self.device)
            out = model.loss(batch, gen)
            b = batch.x.shape[0]
            sums["loss"] = sums.get("loss", 0.0) + float(out.loss) * b
            for k, v in out.parts.items():
                sums[k] = sums.get(k, 0.0) + float(v) * b
            count += b
        grid = next(load_all(self.dataset, self.grid_indices, len(self.grid_indices)))
        x = grid.x.to(self.device)
        x_hat = model.reconstruct(x)
        if x_hat is not None:
            save_recon_grid(x, x_hat, self.out / RECON_DIR / f"step_{step:07d}.png")
        model.train()
        return _row(step, "val", sums, count)


@writer_locked("out")
def train(
    config: SRLConfig,
    data: str | Path | DatasetLike,
    out: str | Path,
    *,
    resume: bool = False,
    callback: Callable[[Progress], None] | None = None,
) -> TrainResult:
    """Train ``config.model`` on ``data``'s ``config.level`` into run directory ``out``.

    ``resume=True`` continues a run from its checkpoint (the saved config is kept; only
    ``steps`` and the logging/loader/device keys may change) or starts it if ``out`` holds
    none. Returns the run directory, the final step, the model and the last metrics rows.
    """
    ds = open_source(data)
    source = describe_source(data, ds)
    out = Path(out)
    run = _prepare_run(config, ds, source, out, resume)
    cfg = run.cfg
    device = resolve_device(cfg.device)
    kind = "transitions" if uses_transitions(cfg.model) else "frames"
    train_set = level_dataset(ds, cfg.level, kind, run.split["train"])
    val_set = level_dataset(ds, cfg.level, kind, run.split["val"])
    if cfg.in_memory:
        train_set, val_set = InMemoryDataset(train_set), InMemoryDataset(val_set)
    channels = input_channels(train_set)

    model = init_model(cfg, channels).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    start = 0
    if run.resume:
        tensors, meta = read_checkpoint(out / CHECKPOINT_FILE)
        load_model_state(model, tensors, out / CHECKPOINT_FILE)
        load_optimizer_state(optimizer, tensors, meta)
        start = int(meta["step"])
        if start > cfg.steps:
            raise ConfigError(f"run {out} is at step {start}, beyond steps={cfg.steps}")
    trim_jsonl(out / METRICS_FILE, start)  # rows after the checkpoint are logged again
    out.mkdir(parents=True, exist_ok=True)
    _write_config(out, cfg, channels, source, run.split)

    sampler = StepBatches(len(train_set), cfg.batch_size, cfg.seed, start, cfg.steps)  # type: ignore[arg-type]
    validate = _Validator(val_set, cfg, device, out)
    before = torch.get_num_threads()
    torch.set_num_threads(train_threads(cfg))
    try:
        return _loop(
            model,
            optimizer,
            make_loader(train_set, sampler, cfg.num_workers),
            validate,
            cfg,
            out,
            start,
            device,
            callback,
        )
    finally:
        torch.set_num_threads(before)


def _loop(
    model: SRLModel,
    optimizer: torch.optim.Optimizer,
    loader: Any,
    validate: _Validator,
    cfg: SRLConfig,
    out: Path,
    start: int,
    device: torch.device,
    callback: Callable[[Progress], None] | None,
) -> TrainResult:
    model.train()
    metrics = (out / METRICS_FILE).open("a")
    tb = MetricsLog(out, cfg.log)
    sums: dict[str, float] = {}
    count, tick = 0, time.perf_counter()
    last_train: dict[str, Any] | None = None
    last_val: dict[str, Any] | None = None
    step = start
    waited = 0.0  # seconds spent waiting on the loader in this logging window
    batches = iter(loader)
    try:
        while True:
            t_wait = time.perf_counter()
            items = next(batches, None)
            if items is None:
                break
            waited += time.perf_counter() - t_wait
            batch = _to_device(to_batch(items), device)
            gen = torch.Generator(device=device).manual_seed(mix_seed(cfg.seed, step, NOISE_TRAIN))
            result = model.loss(batch, gen)
            loss = float(result.loss.detach())
            if not math.isfinite(loss):
                raise ConfigError(f"loss became non-finite at step {step}; try a lower lr")
            optimizer.zero_grad(set_to_none=True)
            result.loss.backward()
            optimizer.step()
            step += 1
            sums["loss"] = sums.get("loss", 0.0) + loss
            for k, v in result.parts.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            count += 1
            row: dict[str, Any] | None = None
            final = step == cfg.steps
            if step % cfg.log_every == 0 or final:
                elapsed = time.perf_counter() - tick
                row = _row(
                    step,
                    "train",
                    sums,
                    count,
                    samples_per_s=count * cfg.batch_size / elapsed,
                    data_wait_share=waited / elapsed,
                )
                metrics.write(json.dumps(row) + "\n")
                tb.row(row, prefix="train")
                last_train, sums, count, tick = row, {}, 0, time.perf_counter()
                waited = 0.0
            if step % cfg.eval_every == 0 or final:
                row = last_val = validate(model, step)
                metrics.write(json.dumps(row) + "\n")
                tb.row(row, prefix="val")
                tb.image_file("val/reconstruction", out / RECON_DIR / f"step_{step:07d}.png", step)
                tick = time.perf_counter()
                waited = 0.0
            if step % cfg.checkpoint_every == 0 or final:
                metrics.flush()
                save_checkpoint(out / CHECKPOINT_FILE, model, optimizer, step)
                tick = time.perf_counter()
                waited = 0.0
            if callback is not None:
                callback(Progress(step, cfg.steps, row))
    finally:
        metrics.close()
        tb.close()
    return TrainResult(out, step, model, last_train, last_val)
