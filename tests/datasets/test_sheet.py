"""The level sheet and the mask overlay: layout, content, colours and outline."""

from __future__ import annotations

import numpy as np
import pytest

from graspsrl.datasets.disentangle import LEVELS, disentangle, level_views
from graspsrl.datasets.sheet import (
    BACKGROUND,
    TARGET_OUTLINE,
    body_colours,
    level_sheet,
    overlay_mask,
)
from graspsrl.errors import ConfigError


def scene() -> tuple[np.ndarray, np.ndarray]:
    """120² scene: robot bodies 1, 2; target 5; clutter 6 and 300; background -1."""
    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 255, (120, 120, 3), dtype=np.uint8)
    mask = np.full((120, 120), -1, np.int16)
    mask[60:110, 10:50] = 6
    mask[0:5, 100:120] = 300
    mask[70:90, 20:40] = 5
    mask[0:50, 55:65] = 1
    mask[50:60, 50:70] = 2
    return rgb, mask


# tile x positions for size s: margin 8, pad 6 inside a level, gap 18 between levels
def tile_lefts(size: int) -> list[int]:
    lefts, x = [], 8
    for n in (1, 1, 2, 4):
        for _ in range(n):
            lefts.append(x)
            x += size + 6
        x += 18 - 6
    return lefts


@pytest.mark.parametrize("size", [64, 128])
def test_sheet_layout_and_tiles_are_the_levels(size: int) -> None:
    rgb, mask = scene()
    sheet = level_sheet(rgb, mask, robot_ids=(1, 2), target_id=5, size=size)
    assert sheet.dtype == np.uint8
    assert sheet.shape == (16 + 20 + 16 + size, 16 + 8 * size + 4 * 6 + 3 * 18, 3)
    views = [
        image
        for level in LEVELS
        for _, image in level_views(
            disentangle(rgb, mask, robot_ids=(1, 2), target_id=5, level=level, size=size),
            level,
        )
    ]
    top = 8 + 20 + 16
    for left, image in zip(tile_lefts(size), views, strict=True):
        np.testing.assert_array_equal(sheet[top : top + size, left : left + size], image)
        # a dark 1 px border around each tile, so that white images stand out
        assert (sheet[top - 1, left : left + size] < 60).all()
        assert (sheet[top : top + size, left + size] < 60).all()
    # labels: ink in the header rows above every tile; plain background in the margin
    for left in tile_lefts(size):
        band = sheet[8 : top - 2, left : left + size]
        assert (band != BACKGROUND).any(axis=-1).sum() > 20
    assert (sheet[: 8 - 1] == BACKGROUND).all() and (sheet[-6:] == BACKGROUND).all()


def test_sheet_of_a_frame_without_robot_or_target() -> None:
    rgb, mask = scene()
    sheet = level_sheet(rgb, mask, robot_ids=(), target_id=99, size=32)
    assert sheet.shape == (16 + 20 + 16 + 32, 16 + 8 * 32 + 4 * 6 + 3 * 18, 3)
    top = 8 + 20 + 16
    for left in tile_lefts(32)[1:]:  # everything but the raw image is white
        assert (sheet[top : top + 32, left : left + 32] == 255).all()


def test_sheet_rejects_a_malformed_frame() -> None:
    rgb, mask = scene()
    with pytest.raises(ConfigError, match="mask must be"):
        level_sheet(rgb, mask[:10], robot_ids=(1,), target_id=5)


def test_body_colours_are_deterministic_and_distinct() -> None:
    a = body_colours(np.arange(40))
    np.testing.assert_array_equal(a, body_colours(np.arange(40)))
    assert a.shape == (40, 3) and a.dtype == np.uint8
    assert len({tuple(c) for c in a}) == 40
    np.testing.assert_array_equal(body_colours(np.array([7, 3]))[0], a[7])


def test_overlay_blends_bodies_and_leaves_background() -> None:
    rgb, mask = scene()
    out = overlay_mask(rgb, mask, alpha=0.45)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    background = mask < 0
    np.testing.assert_array_equal(out[background], rgb[background])
    body = ~background
    expected = np.round(
        0.55 * rgb[body].astype(np.float32) + 0.45 * body_colours(mask[body]).astype(np.float32)
    )
    np.testing.assert_array_equal(out[body], expected.astype(np.uint8))
    np.testing.assert_array_equal(overlay_mask(rgb, mask, alpha=0.0), rgb)
    full = overlay_mask(rgb, mask, alpha=1)
    np.testing.assert_array_equal(full[mask == 300], body_colours(np.array([300] * 100)))


def test_overlay_outlines_the_target() -> None:
    rgb, mask = scene()
    plain = overlay_mask(rgb, mask)
    out = overlay_mask(rgb, mask, target_id=5)
    changed = (out != plain).any(axis=-1)
    ys, xs = np.nonzero(changed)
    # only around the target's boundary (rows 70:90, cols 20:40), a few px wide
    assert ys.min() >= 70 - 4 and ys.max() < 90 + 4 and xs.min() >= 20 - 4 and xs.max() < 40 + 4
    assert not changed[76:84, 26:34].any()  # the interior keeps its tint
    assert (out == TARGET_OUTLINE).all(axis=-1).sum() > 4 * 20
    for absent in (99, -1, 10**9):
        np.testing.assert_array_equal(overlay_mask(rgb, mask, target_id=absent), plain)


@pytest.mark.parametrize("alpha", [-0.1, 1.5, "0.4", True])
def test_overlay_rejects_bad_alpha(alpha: object) -> None:
    rgb, mask = scene()
    with pytest.raises(ConfigError, match="alpha must be a number in"):
        overlay_mask(rgb, mask, alpha=alpha)  # type: ignore[arg-type]
