"""TensorBoard logs beside ``metrics.jsonl`` (``--log tensorboard|none``), for every stage.

``metrics.jsonl`` stays the record; :class:`MetricsLog` mirrors each row into TensorBoard
event files under ``RUN/tensorboard/`` through ``torch.utils.tensorboard``: every numeric
field of a row becomes the scalar ``<prefix>/<field>`` at the row's ``step`` (nested dicts,
such as the RL learner's ``time_split``, become ``<prefix>/<field>/<key>``), and images
(the SRL reconstruction grids) go in as images. ``tensorboard --logdir RUN`` shows them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

LOG_KINDS = ("tensorboard", "none")
TENSORBOARD_DIR = "tensorboard"


def _scalars(row: Mapping[str, Any], prefix: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in row.items():
        if key in ("step", "event", "split"):
            continue
        if isinstance(value, Mapping):
            out.update(_scalars(value, f"{prefix}/{key}"))
        elif (
            isinstance(value, bool)
            or isinstance(value, int | float)
            and math.isfinite(float(value))
        ):
            out[f"{prefix}/{key}"] = float(value)
    return out


class MetricsLog:
    """Mirror of a run's metrics rows in TensorBoard (``kind="none"``: does nothing)."""

    def __init__(self, run_dir: str | Path, kind: str = "tensorboard") -> None:
        from graspsrl.errors import ConfigError

        if kind not in LOG_KINDS:
            raise ConfigError(f"unknown log {kind!r}; known: {', '.join(LOG_KINDS)}")
        self.kind = kind
        self.writer: Any = None
        if kind == "tensorboard":
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(Path(run_dir) / TENSORBOARD_DIR))

    def row(self, row: Mapping[str, Any], prefix: str, step: int | None = None) -> None:
        """Every numeric field of ``row`` as ``prefix/field`` at ``step`` (default row's)."""
        if self.writer is None:
            return
        at = int(row.get("step", 0) if step is None else step)
        for tag, value in _scalars(row, prefix).items():
            self.writer.add_scalar(tag, value, at)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.writer is not None and math.isfinite(float(value)):
            self.writer.add_scalar(tag, float(value), int(step))

    def image(self, tag: str, image: np.ndarray, step: int) -> None:
        """An (H, W, 3) uint8 image."""
        if self.writer is not None:
            self.writer.add_image(tag, np.asarray(image), int(step), dataformats="HWC")

    def image_file(self, tag: str, path: str | Path, step: int) -> None:
        """A PNG written by the run (e.g. a reconstruction grid), read back as an image."""
        if self.writer is None or not Path(path).is_file():
            return
        from PIL import Image

        self.image(tag, np.asarray(Image.open(path).convert("RGB")), step)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
