"""Run directories and checkpoints: safetensors + JSON only; anything else is refused.

A run directory::

    RUN/
      config.json               {"srl": resolved SRLConfig, "in_channels", "dataset": {path, id,
                                 num_episodes, num_frames}, "split": {"train": [...], "val": [...]},
                                 "versions": {...}, "format"}
      checkpoint.safetensors    latest state, replaced atomically: "model/<name>" weights and
                                buffers, "optim/<param>/<name>" Adam moments; the file's
                                metadata holds JSON: step, optimizer scalars and param groups
      metrics.jsonl             one row per log/eval: {"step", "split", "loss", ...parts}
      recon/step_0000100.png    reconstruction grids (val samples: input | reconstruction)

The optimizer's tensors live in the same safetensors file as the weights and its scalars
in that file's metadata, so one ``os.replace`` commits a consistent checkpoint: a killed
run resumes from the last complete one.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any, NamedTuple

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from torch import Tensor, nn

from graspsrl.config import from_dict
from graspsrl.core.checkpoint import load_optimizer_state as core_load_optimizer_state
from graspsrl.core.checkpoint import optimizer_state, save_safetensors_atomic
from graspsrl.core.files import read_run_json
from graspsrl.core.files import write_json_atomic as write_json_atomic  # re-export
from graspsrl.errors import ArtifactError, DatasetError
from graspsrl.srl.config import SRLConfig
from graspsrl.srl.data import scale_images
from graspsrl.srl.models import SRLModel, model_from_config
from graspsrl.srl.networks import IMAGE_SIZE, Encoder

RUN_FORMAT = "graspsrl.srl.run/1"
CKPT_FORMAT = "graspsrl.srl.checkpoint/1"
CONFIG_FILE = "config.json"
CHECKPOINT_FILE = "checkpoint.safetensors"
METRICS_FILE = "metrics.jsonl"
RECON_DIR = "recon"
OPTIM_PREFIX = "optim"
"""Key prefix of the Adam state (:mod:`graspsrl.core.checkpoint`'s scheme)."""


class RunInfo(NamedTuple):
    """What ``config.json`` says about a run."""

    config: SRLConfig
    in_channels: int
    dataset: dict[str, Any]
    split: dict[str, list[int]]
    meta: dict[str, Any]


def read_run_info(run: str | Path) -> RunInfo:
    """Parse ``RUN/config.json``; a missing or foreign run is an :class:`ArtifactError`."""
    meta = read_run_json(run, CONFIG_FILE, RUN_FORMAT, "SRL")
    return RunInfo(
        config=from_dict(SRLConfig, meta["srl"]),
        in_channels=int(meta["in_channels"]),
        dataset=dict(meta.get("dataset", {})),
        split={k: [int(i) for i in v] for k, v in meta.get("split", {}).items()},
        meta=meta,
    )


def _check_safetensors(path: Path) -> None:
    """Refuse anything that is not a safetensors file (suffix and header)."""
    if path.suffix != ".safetensors":
        raise ArtifactError(f"refusing to load {path.name}: only .safetensors checkpoints are read")
    if not path.is_file():
        raise ArtifactError(f"checkpoint not found: {path}")
    with path.open("rb") as f:
        head = f.read(9)
    if len(head) < 9:
        raise ArtifactError(f"{path} is not a safetensors file (too short)")
    (n,) = struct.unpack("<Q", head[:8])
    if head[8:9] != b"{" or n > path.stat().st_size - 8:
        raise ArtifactError(f"{path} is not a safetensors file (bad header)")


def read_checkpoint(path: str | Path) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """``(tensors, metadata)`` of a checkpoint written by :func:`save_checkpoint`."""
    p = Path(path)
    _check_safetensors(p)
    try:
        tensors = load_file(str(p))
        from safetensors import safe_open

        with safe_open(str(p), framework="pt") as f:
            raw = f.metadata() or {}
    except (SafetensorError, OSError) as exc:
        raise ArtifactError(f"cannot read checkpoint {p}: {exc}") from None
    if raw.get("format") != CKPT_FORMAT:
        raise ArtifactError(f"{p} is not a graspsrl SRL checkpoint ({CKPT_FORMAT})")
    meta = json.loads(raw["meta"])
    return tensors, meta


def save_checkpoint(
    path: str | Path, model: nn.Module, optimizer: torch.optim.Optimizer | None, step: int
) -> None:
    """Write weights (+ optimizer state) at ``step`` to ``path`` atomically."""
    p = Path(path)
    tensors = {f"model/{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    meta: dict[str, Any] = {"step": int(step), "optimizer": None}
    if optimizer is not None:
        optim_tensors, meta["optimizer"] = optimizer_state(optimizer, OPTIM_PREFIX)
        tensors.update(optim_tensors)
    save_safetensors_atomic(p, tensors, {"format": CKPT_FORMAT, "meta": json.dumps(meta)})


def load_model_state(model: nn.Module, tensors: dict[str, Tensor], source: Path) -> None:
    state = {k[len("model/") :]: v for k, v in tensors.items() if k.startswith("model/")}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise ArtifactError(f"checkpoint {source} does not fit its model: {first}") from None


def load_optimizer_state(
    optimizer: torch.optim.Optimizer, tensors: dict[str, Tensor], meta: dict[str, Any]
) -> None:
    """Restore what :func:`save_checkpoint` wrote; tensors keep their saved dtype."""
    saved = meta.get("optimizer")
    if saved is None:
        raise ArtifactError("checkpoint holds no optimizer state; cannot resume")
    core_load_optimizer_state(optimizer, tensors, saved, OPTIM_PREFIX)


def load_model(
    run: str | Path, *, device: str | torch.device = "cpu"
) -> tuple[SRLModel, RunInfo, int]:
    """``(model in eval mode, run info, step)`` from a run directory's latest checkpoint."""
    run = Path(run)
    if run.is_file():  # a checkpoint file given directly: its run is the folder holding it
        _check_safetensors(run)
        run = run.parent
    info = read_run_info(run)
    cfg = info.config
    model = model_from_config(cfg, info.in_channels)
    path = run / CHECKPOINT_FILE
    tensors, meta = read_checkpoint(path)
    load_model_state(model, tensors, path)
    model.to(device).eval()
    return model, info, int(meta["step"])


class LatentEncoder(nn.Module):
    """Frozen encoder for RL: uint8 or float (B,C,128,128) level tensor -> latent mean (B,256).

    uint8 input is scaled ``u / 127.5 - 1``; float input must already be on that scale.
    Always in eval mode (batch norm uses its running statistics) and without gradients.
    """

    def __init__(self, encoder: nn.Module, in_channels: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.in_channels = in_channels
        self.latent_dim = 256
        for p in self.encoder.parameters():
            p.requires_grad_(False)
        self.eval()

    def train(self, mode: bool = True) -> LatentEncoder:
        """Stays in eval mode: a frozen encoder's batch norm must not track new statistics."""
        return super().train(False)

    @torch.no_grad()
    def forward(self, x: Tensor) -> Tensor:
        if x.ndim != 4 or x.shape[1:] != (self.in_channels, IMAGE_SIZE, IMAGE_SIZE):
            raise DatasetError(
                f"encoder expects (B,{self.in_channels},{IMAGE_SIZE},{IMAGE_SIZE}), "
                f"got {tuple(x.shape)}"
            )
        device = next(self.encoder.parameters()).device
        h = scale_images(x.to(device))
        out = self.encoder(h)
        return out[0] if isinstance(self.encoder, Encoder) else out


def load_encoder(run: str | Path, *, device: str | torch.device = "cpu") -> LatentEncoder:
    """The run's encoder, frozen: (B,C,128,128) uint8/float -> latent mean (B,256).

    ``run``: a run directory, a packed run (``RUN.zip``, ``graspsrl srl pack``) or a pushed
    one, ``hf://USER/NAME[@REVISION]`` (see :mod:`graspsrl.srl.share`).
    """
    from graspsrl.srl.sources import run_directory

    with run_directory(run) as folder:
        model, info, _ = load_model(folder, device=device)
    encoder = model.encoder
    if not isinstance(encoder, nn.Module):
        raise ArtifactError(f"run {run} has no encoder")
    return LatentEncoder(encoder, info.in_channels)
