"""Reconstruction grids: inputs beside their reconstructions, one PNG per evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image
from torch import Tensor

GAP = 2


def to_uint8(x: Tensor) -> np.ndarray:
    """(…) float in [-1, 1] -> uint8 ``round((x + 1) · 127.5)`` clipped, as numpy."""
    return ((x.detach().cpu().float().clamp(-1, 1) + 1) * 127.5).round().byte().numpy()


def _tiles(image: np.ndarray) -> list[np.ndarray]:
    """(C,H,W) uint8 -> RGB tiles (H,W,3): one per 3-channel group, else one per channel."""
    c = image.shape[0]
    if c % 3 == 0:
        return [image[i : i + 3].transpose(1, 2, 0) for i in range(0, c, 3)]
    return [np.repeat(image[i][:, :, None], 3, axis=2) for i in range(c)]


def recon_grid(x: Tensor, x_hat: Tensor) -> np.ndarray:
    """(N,C,H,W) inputs and reconstructions in [-1,1] -> (rows, cols, 3) uint8 image.

    Row n shows sample n: each 3-channel group of the input (L3: robot position, robot
    appearance, target position, target appearance) followed by the same groups decoded.
    """
    a, b = to_uint8(x), to_uint8(x_hat)
    rows = []
    for n in range(a.shape[0]):
        tiles = _tiles(a[n]) + _tiles(b[n])
        h = tiles[0].shape[0]
        sep = np.full((h, GAP, 3), 128, np.uint8)
        row = [t if i == 0 else np.concatenate((sep, t), axis=1) for i, t in enumerate(tiles)]
        rows.append(np.concatenate(row, axis=1))
    width = rows[0].shape[1]
    sep = np.full((GAP, width, 3), 128, np.uint8)
    out = [r if i == 0 else np.concatenate((sep, r), axis=0) for i, r in enumerate(rows)]
    return np.concatenate(out, axis=0)


def save_recon_grid(x: Tensor, x_hat: Tensor, path: str | Path) -> Path:
    """Write :func:`recon_grid` as a PNG at ``path`` (parent folders created)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(recon_grid(x, x_hat)).save(p)
    return p
