"""Pictures of a frame for people: the levels side by side, and the body mask over the image.

``level_sheet`` draws one frame's raw image (L0), L1, the L2 pair and the four L3 images in
one row, grouped by level and labelled, like the paper's figure of the levels.
``overlay_mask`` colours every body of the segmentation mask over the RGB image and outlines
the target. Both return RGB ``uint8`` images (write them with e.g. ``cv2.imwrite(path,
img[..., ::-1])``, OpenCV expects BGR).
"""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from graspsrl.datasets.disentangle import (
    LEVELS,
    check_frame,
    disentangle_many,
    level_views,
)
from graspsrl.errors import ConfigError

BACKGROUND = (228, 228, 228)
"""Sheet background (RGB), light grey so that white level images stand out."""

INK = (20, 20, 20)
"""Label and tile-border colour (RGB)."""

TARGET_OUTLINE = (255, 235, 0)
"""Bright yellow outline of the target in ``overlay_mask`` (RGB)."""

VIEW_LABELS = {
    "raw": "raw",
    "attention": "attention",
    "robot": "robot",
    "world": "world",
    "robot_position": "robot position",
    "robot_appearance": "robot appearance",
    "world_position": "world position",
    "world_appearance": "world appearance",
}

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_PAD = 6  # px between tiles of one level
_GROUP_GAP = 18  # px between levels
_MARGIN = 8  # px around the sheet
_HEADER = 20  # px of the level-name row
_LABEL = 16  # px of the image-name row


def _fit_scale(text: str, width: int, scale: float, thickness: int) -> float:
    """Largest font scale <= ``scale`` at which ``text`` fits in ``width`` px."""
    while scale > 0.2:
        (w, _), _ = cv2.getTextSize(text, _FONT, scale, thickness)
        if w <= width:
            break
        scale -= 0.05
    return scale


def _put_centred(
    img: np.ndarray, text: str, x0: int, x1: int, baseline_y: int, scale: float, thickness: int
) -> None:
    """Draw ``text`` centred between columns ``x0`` and ``x1`` of ``img`` (in place)."""
    scale = _fit_scale(text, x1 - x0, scale, thickness)
    (w, _), _ = cv2.getTextSize(text, _FONT, scale, thickness)
    x = x0 + max(0, (x1 - x0 - w) // 2)
    cv2.putText(img, text, (x, baseline_y), _FONT, scale, INK, thickness, cv2.LINE_AA)


def level_sheet(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    robot_ids: Iterable[int],
    target_id: int,
    size: int = 128,
    margin: int = 15,
) -> np.ndarray:
    """One frame's L0, L1, L2 pair and L3 quadruple in one labelled row: ``(h,w,3) uint8`` RGB.

    ``rgb (H,W,3) uint8`` and ``mask (H,W) int16`` as for
    :func:`graspsrl.datasets.disentangle.disentangle`; each image is a ``size × size`` tile
    with a 1 px border, under its level's name and its own name.
    ``h = 2·8 + 20 + 16 + size`` and ``w = 2·8 + 8·size + 4·6 + 3·18`` px.
    """
    robot_ids = tuple(robot_ids)
    levels = disentangle_many(
        rgb, mask, robot_ids=robot_ids, target_id=target_id, levels=LEVELS,
        size=size, margin=margin,
    )  # fmt: skip
    groups = [(level, level_views(levels[level], level)) for level in LEVELS]
    n_tiles = sum(len(views) for _, views in groups)
    width = 2 * _MARGIN + n_tiles * size + (n_tiles - len(groups)) * _PAD
    width += (len(groups) - 1) * _GROUP_GAP
    height = 2 * _MARGIN + _HEADER + _LABEL + size
    sheet = np.empty((height, width, 3), np.uint8)
    sheet[:] = BACKGROUND
    top = _MARGIN + _HEADER + _LABEL
    x = _MARGIN
    for level, views in groups:
        group_x0 = x
        for name, image in views:
            sheet[top : top + size, x : x + size] = image
            cv2.rectangle(sheet, (x - 1, top - 1), (x + size, top + size), INK, 1)
            _put_centred(sheet, VIEW_LABELS[name], x, x + size, top - 4, 0.4, 1)
            x += size + _PAD
        x -= _PAD
        _put_centred(sheet, level, group_x0, x, _MARGIN + _HEADER - 6, 0.55, 2)
        x += _GROUP_GAP
    return sheet


def body_colours(ids: np.ndarray) -> np.ndarray:
    """Deterministic, well-spread colours for body ids: ``ids (N,) int -> (N,3) uint8`` RGB.

    Hue steps by the golden ratio per id (saturation 0.85, value 0.95), so neighbouring ids
    get clearly different colours and an id always gets the same colour.
    """
    hue = (np.asarray(ids, np.float64) * 0.6180339887498949) % 1.0
    s, v = 0.85, 0.95
    k = (np.array([5.0, 3.0, 1.0]) + hue[:, None] * 6.0) % 6.0
    rgb = v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return np.round(rgb * 255).astype(np.uint8)


def overlay_mask(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    target_id: int | None = None,
    alpha: float = 0.45,
    robot_ids: tuple[int, ...] = (),
) -> np.ndarray:
    """Each body of ``mask`` tinted with its colour over ``rgb``, the target outlined.

    ``rgb (H,W,3) uint8``, ``mask (H,W)`` integer body ids (negative: background, left as
    is) ``-> (H,W,3) uint8`` RGB: ``(1-alpha)·rgb + alpha·colour`` on every body pixel
    (colours from :func:`body_colours`), and, when ``target_id`` is given and visible, a
    bright yellow outline (black-edged, ``max(2, min(H,W)//120)`` px) around it. The bodies
    of ``robot_ids`` (the arm and gripper) are tinted white.
    """
    rgb, mask = check_frame(rgb, mask)
    if isinstance(alpha, bool) or not isinstance(alpha, int | float) or not 0 <= alpha <= 1:
        raise ConfigError(f"alpha must be a number in [0, 1], got {alpha!r}")
    body = mask >= 0
    out = rgb.copy()
    if body.any():
        colour = body_colours(mask[body]).astype(np.float32)  # (N,3)
        colour[np.isin(mask[body], robot_ids)] = 255.0
        tinted = (1.0 - alpha) * rgb[body].astype(np.float32) + alpha * colour
        out[body] = np.round(tinted).astype(np.uint8)
    if target_id is not None:
        target = mask == target_id if 0 <= target_id <= np.iinfo(mask.dtype).max else None
        if target is not None and target.any():
            contours, _ = cv2.findContours(
                target.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
            )
            thickness = max(2, min(mask.shape) // 120)
            cv2.drawContours(out, contours, -1, (0, 0, 0), thickness + 2, cv2.LINE_AA)
            cv2.drawContours(out, contours, -1, TARGET_OUTLINE, thickness, cv2.LINE_AA)
    return out
