"""The paper's levels of disentanglement of a raw input image, L0–L3, as one pure function.

``disentangle(rgb, mask, *, robot_ids, target_id, level)`` maps one camera frame
(``rgb (H,W,3) uint8``, ``mask (H,W) int16`` pybullet body id per pixel, ``-1`` background)
to a ``(C,size,size) uint8`` level tensor. The same function runs offline (``preprocess``
materializes ``levels/Lk``) and online (the RL robots), so the two agree bit for bit.

Levels (section "Disentanglement of a Raw Input Image" and the experiments paragraph):

=====  ====  ===============================================================================
level  C     channels (each a 3-channel RGB image, channels-first)
=====  ====  ===============================================================================
L0     3     the raw image resized to ``size``\\ ²
L1     3     visual attention: the robot's pixels and the focused region kept, all else white
L2     6     internal (robot pixels on white), external (white with only the focused region)
L3     12    robot position, robot appearance, world position, world appearance
=====  ====  ===============================================================================

Definitions, all in the *source* image's pixels (rows ``y``, columns ``x``; boxes half-open):

- *robot pixels*: ``mask`` in ``robot_ids`` (negative ids are ignored: ``-1`` is background).
- *robot box*: the tightest box around the robot pixels (``np.any`` over rows and columns).
- *focused region*: the target's minimum bounding box (its visible pixels, ``mask ==
  target_id``) expanded by ``margin`` px on every side, then clipped to the image. Its
  content is the raw image (everything inside it, the gripper included when it is there).

Order of operations: every image is composed at source resolution (pixels outside what a
level keeps are set to white, 255) and *then* resized to ``size``\\ ² with ``cv2.INTER_AREA``
(pixel-area averaging, the standard choice for shrinking 360 → 128). Masking before resizing
keeps the kept objects' colours exact and gives edge pixels a blend with white, never with
discarded clutter. (Only the part of the image that is not white is resized, on a crop
aligned to the resize's period, which gives exactly the full resize, much faster.)

Position images (L3) are drawn directly at output resolution: a box ``[y0,y1) × [x0,x1)`` in
source pixels becomes the output pixels whose area footprint overlaps it,
``[floor(y0·s/H), ceil(y1·s/H)) × [floor(x0·s/W), ceil(x1·s/W))`` with ``s = size`` — the
smallest output box that contains every pixel the resized object touches. Pixels in the box
are 0 (black), all others 255.

Robot appearance: the robot's output box cut from the resized internal image (robot pixels
on white) and pasted, same scale, with its centre at the image centre; the offset is
``((size - h) // 2, (size - w) // 2)``, so an odd leftover leaves the extra white row/column
at the bottom/right. The box lies inside the image, so it always fits (never clipped).

World appearance: the focused region cropped from the raw image and resized to
``size × size`` (aspect ratio not kept, as in the paper): ``cv2.INTER_AREA`` when the crop
shrinks on both axes, else ``cv2.INTER_LINEAR``.

Degenerate frames never raise:

- target partly outside the image: its visible pixels define the bounding box; the region
  is clipped to the image.
- region larger than the image: clipped to the image (then L1/L2 keep the whole frame).
- target fully occluded, absent from ``mask``, or ``target_id < 0``: the focused region is
  empty, so the external image, the world position and the world appearance are all white,
  and L1 keeps the robot only.
- robot out of view (no robot pixels, or ``robot_ids`` empty): the internal image, the robot
  position and the robot appearance are all white.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from functools import cached_property
from typing import NamedTuple, TypeGuard

import cv2
import numpy as np

from graspsrl.core.levels import LEVELS as LEVELS  # re-export: one definition
from graspsrl.errors import ConfigError

LEVEL_CHANNELS = {"L0": 3, "L1": 3, "L2": 6, "L3": 12}
"""Channels of each level's ``(C,size,size)`` tensor."""

LEVEL_VIEW_NAMES: dict[str, tuple[str, ...]] = {
    "L0": ("raw",),
    "L1": ("attention",),
    "L2": ("robot", "world"),
    "L3": ("robot_position", "robot_appearance", "world_position", "world_appearance"),
}
"""Names of a level's 3-channel images, in channel order."""

WHITE = 255
BLACK = 0


class Box(NamedTuple):
    """An axis-aligned half-open box in pixels: rows ``top:bottom``, columns ``left:right``."""

    top: int
    left: int
    bottom: int
    right: int

    @property
    def empty(self) -> bool:
        return self.bottom <= self.top or self.right <= self.left

    @property
    def height(self) -> int:
        return max(0, self.bottom - self.top)

    @property
    def width(self) -> int:
        return max(0, self.right - self.left)

    def union(self, other: Box) -> Box:
        if self.empty:
            return other
        if other.empty:
            return self
        return Box(
            min(self.top, other.top),
            min(self.left, other.left),
            max(self.bottom, other.bottom),
            max(self.right, other.right),
        )


EMPTY_BOX = Box(0, 0, 0, 0)


def check_level(level: str) -> str:
    """Return ``level`` if it is a known level name, else raise :class:`ConfigError`."""
    if level not in LEVEL_CHANNELS:
        raise ConfigError(f"unknown level {level!r}; known: {', '.join(LEVELS)}")
    return level


def bounding_box(pixels: np.ndarray) -> Box:
    """Tightest box around the ``True`` pixels of ``pixels (H,W) bool``; empty if none."""
    rows = np.flatnonzero(pixels.any(axis=1))
    if rows.size == 0:
        return EMPTY_BOX
    cols = np.flatnonzero(pixels.any(axis=0))
    return Box(int(rows[0]), int(cols[0]), int(rows[-1]) + 1, int(cols[-1]) + 1)


def expand_box(box: Box, margin: int, height: int, width: int) -> Box:
    """``box`` grown by ``margin`` px on every side and clipped to a ``height × width`` image."""
    if box.empty:
        return EMPTY_BOX
    return Box(
        max(0, box.top - margin),
        max(0, box.left - margin),
        min(height, box.bottom + margin),
        min(width, box.right + margin),
    )


def output_box(box: Box, height: int, width: int, size: int) -> Box:
    """The output pixels (of a ``size × size`` resize) whose area footprint overlaps ``box``.

    ``box`` is in source pixels of a ``height × width`` image; exact integer arithmetic:
    ``[floor(top·size/height), ceil(bottom·size/height))`` and likewise for columns.
    """
    if box.empty:
        return EMPTY_BOX
    return Box(
        box.top * size // height,
        box.left * size // width,
        -(-box.bottom * size // height),
        -(-box.right * size // width),
    )


def _period(src: int, dst: int) -> tuple[int, int]:
    """(source px, output px) after which a ``src → dst`` resize's weights repeat."""
    g = math.gcd(src, dst)
    return src // g, dst // g


def aligned_crop(box: Box, height: int, width: int, size: int) -> tuple[Box, Box]:
    """The crop enclosing ``box`` that a ``height × width → size × size`` resize maps exactly.

    Returns ``(source box, output box)``: the source box's edges are multiples of the
    resize's period (e.g. 45 px for 360 → 128, which maps to 16 output px), so ``INTER_AREA``
    applied to the crop gives the output box's pixels exactly as the full resize does. An
    image that is white outside ``box`` therefore needs only this crop resized (area
    averages of white are exactly 255).
    """
    if box.empty:
        return EMPTY_BOX, EMPTY_BOX
    sy, oy = _period(height, size)
    sx, ox = _period(width, size)
    y0, y1 = box.top // sy, -(-box.bottom // sy)
    x0, x1 = box.left // sx, -(-box.right // sx)
    return Box(y0 * sy, x0 * sx, y1 * sy, x1 * sx), Box(y0 * oy, x0 * ox, y1 * oy, x1 * ox)


def _slices(box: Box, origin: Box = EMPTY_BOX) -> tuple[slice, slice]:
    """Row and column slices of ``box``, relative to ``origin``'s top-left corner."""
    return (
        slice(box.top - origin.top, box.bottom - origin.top),
        slice(box.left - origin.left, box.right - origin.left),
    )


def _position_image(box: Box, size: int) -> np.ndarray:
    """``(size,size)`` grey plane (the same in R, G, B): white, ``box`` (output pixels) black."""
    out = np.full((size, size), WHITE, np.uint8)
    out[box.top : box.bottom, box.left : box.right] = BLACK
    return out


def _centred(image: np.ndarray, box: Box, size: int) -> np.ndarray:
    """``image[box]`` pasted with its centre at the centre of a white ``size × size`` image."""
    out = np.full((size, size, 3), WHITE, np.uint8)
    if box.empty:
        return out
    h, w = box.height, box.width
    top, left = (size - h) // 2, (size - w) // 2
    out[top : top + h, left : left + w] = image[box.top : box.bottom, box.left : box.right]
    return out


def _resize_crop(rgb: np.ndarray, box: Box, size: int) -> np.ndarray:
    """``rgb[box]`` resized to ``size × size`` (INTER_AREA shrinking, INTER_LINEAR else)."""
    if box.empty:
        return np.full((size, size, 3), WHITE, np.uint8)
    crop = rgb[box.top : box.bottom, box.left : box.right]
    shrink = box.height >= size and box.width >= size
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(crop, (size, size), interpolation=interp)


def check_frame(rgb: object, mask: object) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(rgb, mask)`` if they are a ``(H,W,3) uint8`` image and its ``(H,W)`` integer
    mask, else raise :class:`ConfigError` naming the problem."""
    if not (
        isinstance(rgb, np.ndarray)
        and rgb.dtype == np.uint8
        and rgb.ndim == 3
        and rgb.shape[2] == 3
        and rgb.shape[0] > 0
        and rgb.shape[1] > 0
    ):
        got = _describe(rgb)
        raise ConfigError(f"rgb must be a non-empty (H,W,3) uint8 array, got {got}")
    if not (
        isinstance(mask, np.ndarray) and mask.dtype.kind in "iu" and mask.shape == rgb.shape[:2]
    ):
        got = _describe(mask)
        raise ConfigError(f"mask must be an integer array of shape {rgb.shape[:2]}, got {got}")
    return np.ascontiguousarray(rgb), mask


def _describe(a: object) -> str:
    if isinstance(a, np.ndarray):
        return f"shape {a.shape} dtype {a.dtype}"
    return type(a).__name__


def _is_int(value: object) -> TypeGuard[int | np.integer]:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _check_int(name: str, value: object, minimum: int | None = None) -> int:
    if not _is_int(value) or (minimum is not None and int(value) < minimum):
        bound = "" if minimum is None else f" >= {minimum}"
        raise ConfigError(f"{name} must be an integer{bound}, got {value!r}")
    return int(value)


def _as_ids(robot_ids: Iterable[int]) -> tuple[int, ...]:
    message = f"robot_ids must be an iterable of integers, got {robot_ids!r}"
    try:
        items: tuple[object, ...] = tuple(robot_ids)
    except TypeError:
        raise ConfigError(message) from None
    ids = tuple(int(i) for i in items if _is_int(i))
    if len(ids) != len(items):
        raise ConfigError(message)
    return ids


class _Frame:
    """One frame's intermediate images, each computed once and only when a level needs it."""

    def __init__(
        self,
        rgb: np.ndarray,
        mask: np.ndarray,
        robot_ids: Sequence[int],
        target_id: int,
        size: int,
        margin: int,
    ) -> None:
        self.rgb = rgb
        self.mask = mask
        self.size = size
        self.margin = margin
        self.height, self.width = mask.shape
        info = np.iinfo(mask.dtype)
        # ids the mask cannot hold (negative = background, or beyond its dtype) never match
        self.robot_ids = sorted({i for i in robot_ids if 0 <= i <= info.max})
        self.target_id = target_id if 0 <= target_id <= info.max else None

    @cached_property
    def robot(self) -> np.ndarray:
        """(H,W) bool: the robot's pixels."""
        ids = self.robot_ids
        if not ids:
            return np.zeros(self.mask.shape, bool)
        if len(ids) > 8:
            return np.isin(self.mask, np.asarray(ids, self.mask.dtype))
        hit = self.mask == ids[0]
        for i in ids[1:]:
            hit |= self.mask == i
        return hit

    @cached_property
    def robot_box(self) -> Box:
        return bounding_box(self.robot)

    @cached_property
    def region(self) -> Box:
        """The focused region in source pixels (empty when the target is not visible)."""
        if self.target_id is None:
            return EMPTY_BOX
        target_box = bounding_box(self.mask == self.target_id)
        return expand_box(target_box, self.margin, self.height, self.width)

    def _on_white(self, *, robot: bool, region: bool) -> np.ndarray:
        """(size,size,3): the robot's pixels and/or the focused region on white, resized.

        Equal to composing the full ``(H,W,3)`` source image and resizing it with
        ``INTER_AREA``. When the frame shrinks (the usual case, e.g. 360 → 128), only the
        aligned crop around what is kept is composed and resized.
        """
        out = np.full((self.size, self.size, 3), WHITE, np.uint8)
        rb = self.robot_box if robot else EMPTY_BOX
        fr = self.region if region else EMPTY_BOX
        kept = rb.union(fr)
        if kept.empty:
            return out
        if self.height >= self.size and self.width >= self.size:
            src, dst = aligned_crop(kept, self.height, self.width, self.size)
        else:
            # Enlarging (in either axis), INTER_AREA samples by floating-point position, and
            # its rounding is not periodic: a crop can shift an edge row or column by one.
            # Frames smaller than the output are cheap, so compose the whole frame instead.
            src, dst = Box(0, 0, self.height, self.width), Box(0, 0, self.size, self.size)
        canvas = np.full((src.height, src.width, 3), WHITE, np.uint8)
        if not rb.empty:
            local = _slices(rb, src)
            canvas[local] = cv2.copyTo(
                self.rgb[_slices(rb)], self.robot[_slices(rb)].view(np.uint8), canvas[local]
            )
        if not fr.empty:
            canvas[_slices(fr, src)] = self.rgb[_slices(fr)]
        out[_slices(dst)] = cv2.resize(
            canvas, (dst.width, dst.height), interpolation=cv2.INTER_AREA
        )
        return out

    @cached_property
    def raw(self) -> np.ndarray:
        """(size,size,3) L0: the raw image resized."""
        return cv2.resize(self.rgb, (self.size, self.size), interpolation=cv2.INTER_AREA)

    @cached_property
    def attention(self) -> np.ndarray:
        """(size,size,3) L1: robot pixels and focused region on white, resized."""
        return self._on_white(robot=True, region=True)

    @cached_property
    def internal(self) -> np.ndarray:
        """(size,size,3) L2 robot: the robot's pixels on white, resized."""
        return self._on_white(robot=True, region=False)

    @cached_property
    def external(self) -> np.ndarray:
        """(size,size,3) L2 world: white with only the focused region, resized."""
        return self._on_white(robot=False, region=True)

    def out_box(self, box: Box) -> Box:
        return output_box(box, self.height, self.width, self.size)

    def level(self, level: str) -> np.ndarray:
        """(C,size,size) uint8 tensor of ``level``."""
        images: list[np.ndarray]
        if level == "L0":
            images = [self.raw]
        elif level == "L1":
            images = [self.attention]
        elif level == "L2":
            images = [self.internal, self.external]
        else:
            robot_box = self.out_box(self.robot_box)
            images = [
                _position_image(robot_box, self.size),
                _centred(self.internal, robot_box, self.size),
                _position_image(self.out_box(self.region), self.size),
                _resize_crop(self.rgb, self.region, self.size),
            ]
        out = np.empty((3 * len(images), self.size, self.size), np.uint8)
        for k, image in enumerate(images):
            if image.ndim == 2:  # a grey plane: the same in R, G and B
                out[3 * k : 3 * k + 3] = image
            else:  # (size,size,3) -> 3 planes; cv2.split is ~3x faster than a transpose copy
                for c, plane in enumerate(cv2.split(image)):
                    out[3 * k + c] = plane
        return out


def disentangle_many(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    robot_ids: Iterable[int],
    target_id: int,
    levels: Iterable[str],
    size: int = 128,
    margin: int = 15,
) -> dict[str, np.ndarray]:
    """Several levels of one frame at once, sharing the work: ``{level: (C,size,size) uint8}``.

    Each value equals ``disentangle(..., level=level)`` exactly.
    """
    names = [check_level(lv) for lv in levels]
    rgb, mask = check_frame(rgb, mask)
    frame = _Frame(
        rgb,
        mask,
        _as_ids(robot_ids),
        _check_int("target_id", target_id),
        _check_int("size", size, 1),
        _check_int("margin", margin, 0),
    )
    return {name: frame.level(name) for name in names}


def disentangle(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    robot_ids: Iterable[int],
    target_id: int,
    level: str,
    size: int = 128,
    margin: int = 15,
) -> np.ndarray:
    """One frame's level tensor: ``rgb (H,W,3) uint8, mask (H,W) int16 -> (C,size,size) uint8``.

    Args:
        rgb: the camera image, RGB, ``(H,W,3) uint8``.
        mask: pybullet body id per pixel, ``(H,W)`` integer (``int16``), ``-1`` background.
        robot_ids: body ids that belong to the robot (arm and gripper).
        target_id: body id of the target object.
        level: ``"L0" | "L1" | "L2" | "L3"``; ``C = LEVEL_CHANNELS[level]``.
        size: output side in pixels (the paper: 128).
        margin: focused-region margin around the target's bounding box, in source pixels
            (the paper: 15).

    Never raises for any mask content, target id or robot ids (see the module docstring for
    the degenerate cases); raises :class:`ConfigError` for an unknown level, a malformed
    ``rgb``/``mask`` or a bad ``size``/``margin``.
    """
    return disentangle_many(
        rgb,
        mask,
        robot_ids=robot_ids,
        target_id=target_id,
        levels=(check_level(level),),
        size=size,
        margin=margin,
    )[level]


def level_views(x: np.ndarray, level: str) -> list[tuple[str, np.ndarray]]:
    """Split a level tensor ``x (C,size,size) uint8`` into its named ``(size,size,3)`` images.

    Names per level are :data:`LEVEL_VIEW_NAMES` (e.g. L2 → ``robot``, ``world``).
    """
    names = LEVEL_VIEW_NAMES[check_level(level)]
    if not (isinstance(x, np.ndarray) and x.ndim == 3 and x.shape[0] == 3 * len(names)):
        raise ConfigError(
            f"a {level} tensor must have shape ({3 * len(names)},H,W), got {_describe(x)}"
        )
    return [
        (name, np.ascontiguousarray(x[3 * k : 3 * k + 3].transpose(1, 2, 0)))
        for k, name in enumerate(names)
    ]
