"""The levels L0–L3: exact pixel geometry on synthetic scenes, edge cases, and properties."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from graspsrl.datasets.disentangle import (
    LEVEL_CHANNELS,
    LEVEL_VIEW_NAMES,
    LEVELS,
    Box,
    bounding_box,
    disentangle,
    disentangle_many,
    expand_box,
    level_views,
    output_box,
)
from graspsrl.errors import ConfigError

ROBOT = (3, 4)
TARGET = 7


def identity_scene() -> tuple[np.ndarray, np.ndarray]:
    """64² scene (rendered at output size, so resizing is the identity) with known boxes.

    robot body 3: rows 5:20, cols 30:40; robot body 4: rows 20:25, cols 28:45
    -> robot box rows 5:25, cols 28:45 (20 × 17)
    target 7: rows 40:50, cols 10:16 -> with margin 3 the focused region is rows 37:53, 7:19
    clutter 9: rows 0:64, cols 0:5 (touches the focused region's rows, not its columns)
    clutter 8: rows 30:60, cols 12:40 under the target (inside and outside the region)
    """
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)  # never pure white
    mask = np.full((64, 64), -1, np.int16)
    mask[30:60, 12:40] = 8
    mask[:, 0:5] = 9
    mask[40:50, 10:16] = TARGET
    mask[5:20, 30:40] = 3
    mask[20:25, 28:45] = 4
    return rgb, mask


def masked(rgb: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(H,W,3): ``rgb`` where ``keep``, white elsewhere."""
    return np.where(keep[..., None], rgb, np.uint8(255)).astype(np.uint8)


def chw(image: np.ndarray) -> np.ndarray:
    return image.transpose(2, 0, 1)


def region_mask(shape: tuple[int, int], box: Box) -> np.ndarray:
    keep = np.zeros(shape, bool)
    keep[box.top : box.bottom, box.left : box.right] = True
    return keep


def reference(rgb, mask, robot_ids, target_id, level, size, margin):
    """A slow, literal version of L0–L2: compose at source resolution, then resize."""
    robot = np.isin(mask, [i for i in robot_ids if i >= 0])
    target = mask == target_id if target_id >= 0 else np.zeros(mask.shape, bool)
    keep = np.zeros(mask.shape, bool)
    if target.any():
        ys, xs = np.nonzero(target)
        y0, y1 = max(0, ys.min() - margin), ys.max() + 1 + margin
        x0, x1 = max(0, xs.min() - margin), xs.max() + 1 + margin
        keep[y0:y1, x0:x1] = True

    def resize(image: np.ndarray) -> np.ndarray:
        return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)

    if level == "L0":
        images = [resize(rgb)]
    elif level == "L1":
        images = [resize(masked(rgb, robot | keep))]
    else:
        images = [resize(masked(rgb, robot)), resize(masked(rgb, keep))]
    return np.concatenate([chw(im) for im in images])


@pytest.mark.parametrize("level", LEVELS)
def test_shape_dtype_and_contiguity(level: str) -> None:
    rgb, mask = identity_scene()
    x = disentangle(rgb, mask, robot_ids=ROBOT, target_id=TARGET, level=level, size=32)
    assert x.shape == (LEVEL_CHANNELS[level], 32, 32)
    assert x.dtype == np.uint8 and x.flags.c_contiguous


def test_identity_scale_l0_l1_l2_exact_geometry() -> None:
    rgb, mask = identity_scene()
    kw = dict(robot_ids=ROBOT, target_id=TARGET, size=64, margin=3)
    robot = np.isin(mask, ROBOT)
    region = region_mask(mask.shape, Box(37, 7, 53, 19))
    np.testing.assert_array_equal(disentangle(rgb, mask, level="L0", **kw), chw(rgb))
    l1 = disentangle(rgb, mask, level="L1", **kw)
    np.testing.assert_array_equal(l1, chw(masked(rgb, robot | region)))
    l2 = disentangle(rgb, mask, level="L2", **kw)
    np.testing.assert_array_equal(l2[:3], chw(masked(rgb, robot)))
    np.testing.assert_array_equal(l2[3:], chw(masked(rgb, region)))
    # the clutter under the target is kept inside the region only
    assert (l2[3:, 30:37, 12:40] == 255).all()
    np.testing.assert_array_equal(l2[3:, 37:53, 12:19], chw(rgb)[:, 37:53, 12:19])


def test_identity_scale_l3_exact_geometry() -> None:
    rgb, mask = identity_scene()
    x = disentangle(rgb, mask, robot_ids=ROBOT, target_id=TARGET, level="L3", size=64, margin=3)
    views = dict(level_views(x, "L3"))
    assert list(views) == list(LEVEL_VIEW_NAMES["L3"])
    robot_pos = np.full((64, 64, 3), 255, np.uint8)
    robot_pos[5:25, 28:45] = 0
    np.testing.assert_array_equal(views["robot_position"], robot_pos)
    # robot box 20 × 17 moved so that its centre is the image centre: offset (22, 23)
    internal = masked(rgb, np.isin(mask, ROBOT))
    appearance = np.full((64, 64, 3), 255, np.uint8)
    appearance[22:42, 23:40] = internal[5:25, 28:45]
    np.testing.assert_array_equal(views["robot_appearance"], appearance)
    world_pos = np.full((64, 64, 3), 255, np.uint8)
    world_pos[37:53, 7:19] = 0
    np.testing.assert_array_equal(views["world_position"], world_pos)
    crop = rgb[37:53, 7:19]  # 16 × 12, enlarged -> INTER_LINEAR
    expected = cv2.resize(crop, (64, 64), interpolation=cv2.INTER_LINEAR)
    np.testing.assert_array_equal(views["world_appearance"], expected)
    # channel order: robot position, robot appearance, world position, world appearance
    np.testing.assert_array_equal(x[0:3], chw(robot_pos))
    np.testing.assert_array_equal(x[9:12], chw(expected))


def test_centring_leaves_odd_leftover_bottom_right() -> None:
    rgb = np.zeros((10, 10, 3), np.uint8)
    mask = np.full((10, 10), -1, np.int16)
    mask[0:3, 0:2] = 1  # 3 × 2 box in a 10² image: offsets ((10-3)//2, (10-2)//2) = (3, 4)
    x = disentangle(rgb, mask, robot_ids=(1,), target_id=5, level="L3", size=10)
    black = np.argwhere(x[3] == 0)
    assert black.min(axis=0).tolist() == [3, 4] and black.max(axis=0).tolist() == [5, 5]


def test_robot_box_spanning_the_image_fills_the_appearance() -> None:
    rgb, _ = identity_scene()
    mask = np.full((64, 64), 3, np.int16)
    x = disentangle(rgb, mask, robot_ids=(3,), target_id=TARGET, level="L3", size=64)
    np.testing.assert_array_equal(x[3:6], chw(rgb))
    assert (x[0:3] == 0).all()


def scene_360(seed: int = 0, n_objects: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A 360² clutter scene: random rectangles for objects, a two-body robot arm."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (360, 360, 3), dtype=np.uint8)
    mask = np.full((360, 360), -1, np.int16)
    for body in range(2, 2 + n_objects):
        y, x = rng.integers(0, 340, 2)
        h, w = rng.integers(8, 60, 2)
        mask[y : y + h, x : x + w] = body
    mask[0:150, 170:200] = 0
    mask[150:181, 158:215] = 1
    return rgb, mask


@pytest.mark.parametrize("level", ["L0", "L1", "L2"])
@pytest.mark.parametrize("target", [5, 12, 21])
def test_360_to_128_is_compose_then_resize(level: str, target: int) -> None:
    rgb, mask = scene_360()
    x = disentangle(rgb, mask, robot_ids=(0, 1), target_id=target, level=level)
    np.testing.assert_array_equal(x, reference(rgb, mask, (0, 1), target, level, 128, 15))


def test_output_box_rounding_by_hand() -> None:
    # 360 -> 128: rows [100, 200) -> [floor(35.56), ceil(71.11)) = [35, 72);
    # cols [45, 46) -> [16, ceil(16.36)) = [16, 17)
    assert output_box(Box(100, 45, 200, 46), 360, 360, 128) == Box(35, 16, 72, 17)
    assert output_box(Box(0, 0, 360, 360), 360, 360, 128) == Box(0, 0, 128, 128)
    assert output_box(Box(0, 0, 0, 0), 360, 360, 128).empty
    rgb = np.zeros((360, 360, 3), np.uint8)
    mask = np.full((360, 360), -1, np.int16)
    mask[100:200, 45] = 2
    x = disentangle(rgb, mask, robot_ids=(2,), target_id=9, level="L3")
    expected = np.full((128, 128), 255, np.uint8)
    expected[35:72, 16:17] = 0
    for c in range(3):
        np.testing.assert_array_equal(x[c], expected)


def test_position_box_covers_every_resized_robot_pixel() -> None:
    rgb, mask = scene_360(3)
    x = disentangle(rgb, mask, robot_ids=(0, 1), target_id=4, level="L3")
    internal = disentangle(rgb, mask, robot_ids=(0, 1), target_id=4, level="L2")[:3]
    touched = (internal != 255).any(axis=0)
    black = x[0] == 0
    assert bounding_box(touched) == bounding_box(black)  # tight on the output grid
    assert not (touched & ~black).any()
    # the appearance holds exactly the internal image's box, centred
    box = bounding_box(black)
    top, left = (128 - box.height) // 2, (128 - box.width) // 2
    np.testing.assert_array_equal(
        x[3:6, top : top + box.height, left : left + box.width],
        internal[:, box.top : box.bottom, box.left : box.right],
    )


def test_world_appearance_shrinks_with_inter_area() -> None:
    rgb, mask = scene_360()
    mask[100:300, 40:250] = 30  # a 200 × 210 target -> 230 × 240 region, shrunk to 128²
    x = disentangle(rgb, mask, robot_ids=(0, 1), target_id=30, level="L3")
    crop = rgb[85:315, 25:265]
    np.testing.assert_array_equal(
        x[9:12], chw(cv2.resize(crop, (128, 128), interpolation=cv2.INTER_AREA))
    )
    # the world position: rows [85, 315) -> [30, 112), cols [25, 265) -> [8, 95)
    assert bounding_box(x[6] == 0) == Box(30, 8, 112, 95)


def test_target_partly_outside_the_image_is_clipped() -> None:
    rgb, mask = identity_scene()
    mask[60:64, 50:64] = 11  # touches the bottom-right corner
    x = disentangle(rgb, mask, robot_ids=ROBOT, target_id=11, level="L3", size=64, margin=3)
    assert expand_box(Box(60, 50, 64, 64), 3, 64, 64) == Box(57, 47, 64, 64)
    assert bounding_box(x[6] == 0) == Box(57, 47, 64, 64)
    crop = rgb[57:64, 47:64]
    np.testing.assert_array_equal(
        x[9:12], chw(cv2.resize(crop, (64, 64), interpolation=cv2.INTER_LINEAR))
    )


@pytest.mark.parametrize("target", [99, -1, 40000, -(2**40)])
def test_absent_target_gives_white_world_images(target: int) -> None:
    rgb, mask = identity_scene()
    kw = dict(robot_ids=ROBOT, target_id=target, size=64, margin=3)
    internal = masked(rgb, np.isin(mask, ROBOT))
    np.testing.assert_array_equal(disentangle(rgb, mask, level="L1", **kw), chw(internal))
    l2 = disentangle(rgb, mask, level="L2", **kw)
    np.testing.assert_array_equal(l2[:3], chw(internal))
    assert (l2[3:] == 255).all()
    l3 = disentangle(rgb, mask, level="L3", **kw)
    assert (l3[6:] == 255).all() and (l3[:3] != 255).any()


def test_fully_occluded_target_equals_absent_target() -> None:
    rgb, mask = identity_scene()
    occluded = mask.copy()
    occluded[occluded == TARGET] = 8  # the clutter covers it
    for level in LEVELS:
        a = disentangle(rgb, occluded, robot_ids=ROBOT, target_id=TARGET, level=level)
        b = disentangle(rgb, mask, robot_ids=ROBOT, target_id=99, level=level)
        np.testing.assert_array_equal(a, b)


def test_region_larger_than_the_image_keeps_the_whole_frame() -> None:
    rgb, mask = scene_360()
    kw = dict(robot_ids=(0, 1), target_id=5, margin=1000)
    l0 = disentangle(rgb, mask, level="L0", **kw)
    np.testing.assert_array_equal(disentangle(rgb, mask, level="L1", **kw), l0)
    np.testing.assert_array_equal(disentangle(rgb, mask, level="L2", **kw)[3:], l0)
    l3 = disentangle(rgb, mask, level="L3", **kw)
    assert (l3[6:9] == 0).all()
    np.testing.assert_array_equal(l3[9:], l0)  # the whole image, shrunk with INTER_AREA


@pytest.mark.parametrize("robot_ids", [(), (50,), (-1, -7), (2**20,)])
def test_robot_out_of_view_gives_white_robot_images(robot_ids: tuple[int, ...]) -> None:
    rgb, mask = identity_scene()
    kw = dict(robot_ids=robot_ids, target_id=TARGET, size=64, margin=3)
    region = region_mask(mask.shape, Box(37, 7, 53, 19))
    np.testing.assert_array_equal(
        disentangle(rgb, mask, level="L1", **kw), chw(masked(rgb, region))
    )
    assert (disentangle(rgb, mask, level="L2", **kw)[:3] == 255).all()
    l3 = disentangle(rgb, mask, level="L3", **kw)
    assert (l3[:6] == 255).all() and (l3[6:9] == 0).any()


def test_background_is_never_the_robot() -> None:
    rgb, mask = identity_scene()
    a = disentangle(rgb, mask, robot_ids=(-1, 3, 4), target_id=TARGET, level="L2")
    b = disentangle(rgb, mask, robot_ids=(3, 4), target_id=TARGET, level="L2")
    np.testing.assert_array_equal(a, b)


def test_many_robot_ids_match_few() -> None:
    rgb, mask = scene_360()
    many = (0, 1, *range(100, 120))  # more than 8 ids takes the np.isin path
    for level in LEVELS:
        a = disentangle(rgb, mask, robot_ids=many, target_id=6, level=level)
        b = disentangle(rgb, mask, robot_ids=[1, 0], target_id=6, level=level)
        np.testing.assert_array_equal(a, b)


def test_many_levels_equal_single_calls_and_inputs_are_untouched() -> None:
    rgb, mask = scene_360()
    rgb0, mask0 = rgb.copy(), mask.copy()
    kw = dict(robot_ids=np.array([0, 1]), target_id=np.int16(6))
    many = disentangle_many(rgb, mask, levels=LEVELS, **kw)
    assert list(many) == list(LEVELS)
    for level in LEVELS:
        np.testing.assert_array_equal(many[level], disentangle(rgb, mask, level=level, **kw))
    np.testing.assert_array_equal(rgb, rgb0)
    np.testing.assert_array_equal(mask, mask0)


def test_strided_views_are_accepted() -> None:
    rgb, mask = scene_360()
    bgr_view = rgb[..., ::-1]  # negative strides, e.g. a BGR <-> RGB flip
    for level in LEVELS:
        a = disentangle(bgr_view, mask[:, :], robot_ids=(0, 1), target_id=6, level=level)
        b = disentangle(bgr_view.copy(), mask, robot_ids=(0, 1), target_id=6, level=level)
        np.testing.assert_array_equal(a, b)


def test_non_square_input_and_int32_mask() -> None:
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    mask = np.full((240, 320), -1, np.int32)
    mask[10:100, 100:150] = 1
    mask[150:170, 200:240] = 2
    for level in ("L1", "L2"):
        x = disentangle(rgb, mask, robot_ids=(1,), target_id=2, level=level)
        np.testing.assert_array_equal(x, reference(rgb, mask, (1,), 2, level, 128, 15))
    x = disentangle(rgb, mask, robot_ids=(1,), target_id=2, level="L3")
    # robot rows [10,100) cols [100,150): rows -> [5, 54), cols -> [40, 60)
    assert bounding_box(x[0] == 0) == Box(5, 40, 54, 60)


def test_level_views_names_and_content() -> None:
    rgb, mask = identity_scene()
    for level in LEVELS:
        x = disentangle(rgb, mask, robot_ids=ROBOT, target_id=TARGET, level=level, size=16)
        views = level_views(x, level)
        assert [name for name, _ in views] == list(LEVEL_VIEW_NAMES[level])
        for k, (_, image) in enumerate(views):
            assert image.shape == (16, 16, 3) and image.flags.c_contiguous
            np.testing.assert_array_equal(image, x[3 * k : 3 * k + 3].transpose(1, 2, 0))
    assert [n for n, _ in level_views(np.zeros((6, 8, 8), np.uint8), "L2")] == ["robot", "world"]
    with pytest.raises(ConfigError, match="L3 tensor must have shape"):
        level_views(np.zeros((6, 8, 8), np.uint8), "L3")


def one_line(exc: pytest.ExceptionInfo[ConfigError]) -> str:
    message = str(exc.value)
    assert "\n" not in message
    return message


def test_unknown_level_lists_the_known_ones() -> None:
    rgb, mask = identity_scene()
    with pytest.raises(ConfigError) as exc:
        disentangle(rgb, mask, robot_ids=ROBOT, target_id=TARGET, level="L4")
    assert one_line(exc) == "unknown level 'L4'; known: L0, L1, L2, L3"
    with pytest.raises(ConfigError, match="unknown level"):
        level_views(np.zeros((3, 4, 4), np.uint8), "l0")


@pytest.mark.parametrize(
    ("rgb", "mask", "match"),
    [
        (np.zeros((8, 8, 3), np.float32), np.zeros((8, 8), np.int16), "rgb must be"),
        (np.zeros((8, 8), np.uint8), np.zeros((8, 8), np.int16), "rgb must be"),
        (np.zeros((8, 8, 4), np.uint8), np.zeros((8, 8), np.int16), "rgb must be"),
        (np.zeros((0, 8, 3), np.uint8), np.zeros((0, 8), np.int16), "rgb must be"),
        ([[0]], np.zeros((8, 8), np.int16), "rgb must be"),
        (np.zeros((8, 8, 3), np.uint8), np.zeros((8, 9), np.int16), r"mask must be .*\(8, 8\)"),
        (np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8), np.float32), "mask must be"),
        (np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8), bool), "mask must be"),
    ],
)
def test_malformed_frames_raise_config_error(rgb, mask, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as exc:
        disentangle(rgb, mask, robot_ids=(1,), target_id=2, level="L0")
    one_line(exc)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(size=0), "size must be an integer >= 1"),
        (dict(size=12.5), "size must be"),
        (dict(margin=-1), "margin must be an integer >= 0"),
        (dict(target_id="7"), "target_id must be an integer, got '7'"),
        (dict(target_id=7.0), "target_id must be an integer, got 7.0"),
        (dict(target_id=True), "target_id must be an integer"),
        (dict(robot_ids=("a",)), "robot_ids must be an iterable of integers"),
        (dict(robot_ids=5), "robot_ids must be an iterable of integers"),
        (dict(robot_ids=(3, 4.0)), "robot_ids must be an iterable of integers"),
        (dict(robot_ids=np.array(3)), "robot_ids must be an iterable of integers"),
    ],
)
def test_bad_parameters_raise_config_error(kw: dict, match: str) -> None:
    rgb, mask = identity_scene()
    args = dict(robot_ids=ROBOT, target_id=TARGET, level="L3") | kw
    with pytest.raises(ConfigError, match=match) as exc:
        disentangle(rgb, mask, **args)
    one_line(exc)


# ----------------------------------------------------------------------------- properties

ids = st.integers(-(2**31), 2**31)
small_ids = st.integers(-3, 12)


@st.composite
def frames(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    h = draw(st.integers(1, 40))
    w = draw(st.integers(1, 40))
    rgb = draw(hnp.arrays(np.uint8, (h, w, 3)))
    values = st.one_of(small_ids, st.sampled_from([-32768, 32767]))
    mask = draw(hnp.arrays(np.int16, (h, w), elements=values))
    return rgb, mask


def test_enlarging_crop_matches_the_full_resize() -> None:
    """A frame smaller than the output: INTER_AREA's enlarging rounding is not periodic.

    Found by the property below: a 14x3 frame to 18x18, target on rows 7 and 13. The
    period-aligned crop (rows 7:14 -> output rows 9:18) put source row 7 on output row 9,
    where the full resize samples row 6 (white). Enlarging now composes the whole frame.
    """
    rgb = np.random.default_rng(0).integers(0, 256, (14, 3, 3), dtype=np.uint8)
    mask = np.full((14, 3), 5, np.int16)
    mask[[7, 13], 1] = 0
    out = disentangle_many(rgb, mask, robot_ids=[], target_id=0, levels=("L1", "L2"), size=18,
                           margin=0)  # fmt: skip
    for level in ("L1", "L2"):
        np.testing.assert_array_equal(out[level], reference(rgb, mask, [], 0, level, 18, 0))
    assert (out["L1"][:, 9] == 255).all()  # output row 9 samples source row 6: white


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    frame=frames(),
    robot_ids=st.lists(st.one_of(small_ids, ids), max_size=12),
    target_id=st.one_of(small_ids, ids),
    size=st.integers(1, 48),
    margin=st.integers(0, 50),
)
def test_any_frame_gives_uint8_levels_without_error(frame, robot_ids, target_id, size, margin):
    rgb, mask = frame
    out = disentangle_many(
        rgb, mask, robot_ids=robot_ids, target_id=target_id, levels=LEVELS, size=size,
        margin=margin,
    )  # fmt: skip
    for level, x in out.items():
        assert x.shape == (LEVEL_CHANNELS[level], size, size) and x.dtype == np.uint8
    for level in ("L0", "L1", "L2"):
        expected = reference(rgb, mask, robot_ids, target_id, level, size, margin)
        np.testing.assert_array_equal(out[level], expected)
    l3 = out["L3"]
    assert set(np.unique(l3[[0, 1, 2, 6, 7, 8]])) <= {0, 255}  # position images are binary
    assert (l3[0:3] == 0).any() == bool(np.isin(mask, [i for i in robot_ids if i >= 0]).any())
    assert (l3[6:9] == 0).any() == bool(target_id >= 0 and (mask == target_id).any())
