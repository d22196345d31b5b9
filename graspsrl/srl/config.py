"""The SRL stage's config: one frozen dataclass, presets ``tiny|cpu|paper``.

Resolved with ``graspsrl.config.resolve(srl_config, preset, file, overrides)`` and saved
as ``config.json`` in the run directory. The paper fixes Adam with learning rate 1e-4,
β = 0.1 for β-VAE and α = 0.1 for FM+AE; it is silent on the batch size and the number of
SRL steps, so the ``paper`` preset's 32 × 100k steps is our choice. ``cpu`` keeps the
paper's learning rate; ``tiny`` (micro networks, 200 steps, for tests and the demo) uses
1e-3 so that a run of a few hundred steps visibly learns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from graspsrl.config import check_preset, require
from graspsrl.core.levels import LEVELS as LEVELS  # re-export: one definition

MODELS = ("ae", "vae", "beta_vae", "sae", "fm", "fm_ae", "fm_beta_vae")


@dataclass(frozen=True)
class SRLConfig:
    """How one SRL model is trained on one level of a dataset."""

    model: str = "fm_ae"
    """Registered model name: ae, vae, beta_vae, sae, fm, fm_ae, fm_beta_vae."""
    level: str = "L3"
    """Materialized dataset level the model reads (L0..L3)."""
    network: str = "tiny"
    """Encoder/decoder size preset (tiny, cpu, paper = Tables I–II)."""
    steps: int = 200
    """Optimizer steps in total (a resumed run continues up to this count)."""
    batch_size: int = 8
    """Samples per step (frames, or (x_t, a_t, x_t+1) transitions for FM models)."""
    lr: float = 1e-4
    """Adam learning rate (paper: 1e-4)."""
    beta: float = 0.1
    """KL weight of beta_vae and fm_beta_vae (paper: 0.1; 2 for its comparison); vae uses 1."""
    alpha: float = 0.1
    """Weight of the reconstruction loss in fm_ae / fm_beta_vae: L_FM + alpha·L_AE (paper: 0.1)."""
    coord_conv: bool = False
    """Append x and y coordinate channels in [-1, 1] to the encoder's input (CoordConv, Liu
    et al. 2018; not in the paper, off in every preset). Table I's encoder ends in a global
    average pool; with the coordinates a position is one filter away. Not for ``sae``."""
    val_fraction: float = 0.2
    """Fraction of episodes held out for validation and evaluation (at least one)."""
    log_every: int = 10
    """Write a train metrics row (mean over the interval) every this many steps."""
    eval_every: int = 100
    """Validate, write a val row and a reconstruction grid every this many steps."""
    checkpoint_every: int = 100
    """Write the resumable checkpoint every this many steps (and at the end)."""
    val_batches: int = 4
    """Validation batches per evaluation during training."""
    num_workers: int = 0
    """DataLoader worker processes (0: load in the training process)."""
    in_memory: bool = False
    """Load the level tensors into RAM once instead of reading the store every step."""
    threads: int = 1
    """Torch intra-op threads while training (0: torch's default, one per core). Not resumable:
    the summation order, hence the weights, depend on it. 1 on the workstation presets: on 2
    cores shared with a loader worker or any other busy process, two OpenMP threads wait on
    each other at every op and run several times slower than one (``bench/srl_step.py``)."""
    grid_samples: int = 4
    """Validation samples shown in each reconstruction grid PNG."""
    log: str = "tensorboard"
    """Mirror of ``metrics.jsonl``: ``tensorboard`` (``RUN/tensorboard``: losses, samples/s,
    reconstruction grids) or ``none``."""
    seed: int = 0
    """Seeds initialisation, episode split, batch order and VAE noise."""
    device: str = "auto"
    """Torch device: auto (cuda when available, else cpu), cpu, cuda or cuda:N."""

    def __post_init__(self) -> None:
        require(self.model in MODELS, f"unknown model {self.model!r}; known: {', '.join(MODELS)}")
        require(self.level in LEVELS, f"unknown level {self.level!r}; known: {', '.join(LEVELS)}")
        check_preset(self.network)
        require(self.steps >= 1, f"steps must be >= 1, got {self.steps}")
        require(
            self.batch_size >= 2, f"batch_size must be >= 2 (batch norm), got {self.batch_size}"
        )
        require(self.lr > 0, f"lr must be > 0, got {self.lr}")
        require(
            self.log in ("tensorboard", "none"),
            f"unknown log {self.log!r}; known: tensorboard, none",
        )
        require(self.beta >= 0, f"beta must be >= 0, got {self.beta}")
        require(self.alpha >= 0, f"alpha must be >= 0, got {self.alpha}")
        require(
            not (self.coord_conv and self.model == "sae"),
            "coord_conv applies to the Table I encoder; sae has none",
        )
        require(
            0 < self.val_fraction < 1, f"val_fraction must be in (0, 1), got {self.val_fraction}"
        )
        for name in ("log_every", "eval_every", "checkpoint_every", "val_batches", "grid_samples"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.num_workers >= 0, f"num_workers must be >= 0, got {self.num_workers}")
        require(self.threads >= 0, f"threads must be >= 0, got {self.threads}")
        require(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        require(
            self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:"),
            f"device must be auto, cpu, cuda or cuda:N, got {self.device!r}",
        )


#: The presets side by side: field -> (paper, cpu, tiny); None keeps the dataclass default.
_PRESET_TABLE: dict[str, tuple[object, object, object]] = {
    "network": ("paper", "cpu", None),
    "steps": (100_000, 20_000, None),
    "batch_size": (32, 32, None),
    "lr": (None, None, 1e-3),
    "log_every": (50, 50, None),
    "eval_every": (2_000, 1_000, None),
    "checkpoint_every": (2_000, 1_000, None),
    "val_batches": (16, 8, 2),
    "num_workers": (4, 1, None),
    "threads": (0, None, None),
    "grid_samples": (8, 6, None),
}


def srl_config(preset: str) -> SRLConfig:
    """Preset: ``tiny`` (tests, demo), ``cpu`` (a workstation), ``paper`` (a GPU box)."""
    check_preset(preset)
    column = ("paper", "cpu", "tiny").index(preset)
    values: dict[str, Any] = {
        k: v[column] for k, v in _PRESET_TABLE.items() if v[column] is not None
    }
    return SRLConfig(**values)
