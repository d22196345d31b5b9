"""``graspsrl view``: one episode as a video (``.mp4``/``.gif``) or a contact sheet (``.png``).

Every frame ``t = 0 .. L`` of the episode (its ``L`` steps and the terminal observation)
is drawn as one panel (:func:`render_frame`)::

    ┌──────────────────────┬──────────────┐
    │ raw RGB, bodies      │ level views  │   scene upscaled (nearest) to >= 256 px tall;
    │ tinted, target       │ (optional),  │   each level a block of 128 px tiles, two
    │ outlined in yellow   │ labelled     │   rows (L3: 2×2, L2: robot over world)
    ├──────────────────────┴──────────────┤
    │ ep 3  t 2/7  target 5  success      │   caption: the step, then the action a_t
    │ a = (x, y, z, yaw, grip, term)      │   and reward r_t taken from this frame
    │ r = -0.050   return -0.100          │   (the terminal frame: "final", the return)
    └─────────────────────────────────────┘

``.mp4`` is H.264 (yuv420p, crf 18, PyAV), ``.gif`` an endless PIL animation, both at
``fps`` panels per second; ``.png`` is every panel of the episode in a grid of ``cols``
columns, in step order. Images are RGB ``uint8`` throughout.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from graspsrl.config import require
from graspsrl.datasets.disentangle import LEVELS, level_views
from graspsrl.datasets.export_lerobot import open_source, require_levels
from graspsrl.datasets.reader import GraspDataset
from graspsrl.datasets.sheet import BACKGROUND, INK, VIEW_LABELS, overlay_mask
from graspsrl.errors import ConfigError, DatasetError

SUFFIXES = (".mp4", ".gif", ".png")
MIN_SCENE = 256
"""The scene is upscaled by an integer factor to at least this height [px]."""
GAP = 6
"""Pixels between the scene and level blocks, and between tiles."""
LINE = 15
"""Height of one caption line [px]."""
CAPTION_LINES = 3
LABEL = 13
"""Rows at the top of each level tile given to its label."""
_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class ViewConfig:
    """What ``graspsrl view`` draws."""

    episode: int = 0
    """Index of the episode to draw."""
    levels: tuple[str, ...] = ()
    """Materialized levels whose views are drawn beside the scene."""
    fps: int = 2
    """Panels per second of a video."""
    cols: int = 4
    """Columns of the ``.png`` contact sheet."""

    def __post_init__(self) -> None:
        require(self.episode >= 0, f"episode must be >= 0, got {self.episode}")
        for lv in self.levels:
            require(lv in LEVELS, f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
        require(len(set(self.levels)) == len(self.levels), "levels must not repeat")
        require(1 <= self.fps <= 60, f"fps must be in 1..60, got {self.fps}")
        require(1 <= self.cols <= 32, f"cols must be in 1..32, got {self.cols}")


@dataclass(frozen=True)
class ViewResult:
    """What ``write_view`` wrote."""

    out: Path
    episode: int
    panels: int
    width: int
    height: int


def _text(img: np.ndarray, text: str, x: int, y: int, width: int, scale: float = 0.4) -> None:
    """Draw ``text`` with its baseline at ``(x, y)``, shrunk until it fits ``width`` px."""
    while scale > 0.25 and cv2.getTextSize(text, _FONT, scale, 1)[0][0] > width:
        scale -= 0.02
    cv2.putText(img, text, (x, y), _FONT, scale, INK, 1, cv2.LINE_AA)


def _level_block(x: np.ndarray, level: str) -> np.ndarray:
    """A level tensor ``(C,s,s)`` as labelled tiles in two rows: ``(2s+GAP, k·s+.., 3)``."""
    views = level_views(x, level)
    s = x.shape[-1]
    cols = (len(views) + 1) // 2
    block = np.empty((2 * s + GAP, cols * s + (cols - 1) * GAP, 3), np.uint8)
    block[:] = BACKGROUND
    for j, (name, image) in enumerate(views):
        c, r = divmod(j, 2)
        y0, x0 = r * (s + GAP), c * (s + GAP)
        tile = image.copy()
        band = tile[:LABEL]  # the label is drawn (and clipped) inside the top rows only
        band[:] = 255
        _text(band, f"{level} {VIEW_LABELS[name]}", 2, LABEL - 4, s - 4, 0.33)
        block[y0 : y0 + s, x0 : x0 + s] = tile
    return block


def _action_text(a: np.ndarray) -> str:
    return "a = (" + ", ".join(f"{v:+.2f}" for v in np.asarray(a, float)) + ")"


def render_frame(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    target_id: int,
    caption: Sequence[str],
    levels: Sequence[tuple[str, np.ndarray]] = (),
) -> np.ndarray:
    """One panel: ``rgb (H,W,3) uint8`` with ``mask (H,W)`` overlaid, target outlined, the
    ``levels`` (name, ``(C,s,s)`` tensor) beside it and up to three caption lines below.

    Returns ``(h, w, 3) uint8`` RGB: ``h = max(k·H, 2s+6) + 6 + 3·15``, ``w = k·W +
    Σ(6 + block width)`` with ``k = ceil(256 / H)``.
    """
    scene = overlay_mask(rgb, mask, target_id=target_id)
    k = max(1, -(-MIN_SCENE // scene.shape[0]))
    if k > 1:
        scene = cv2.resize(scene, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
    blocks = [_level_block(x, name) for name, x in levels]
    top = max([scene.shape[0]] + [b.shape[0] for b in blocks])
    width = scene.shape[1] + sum(GAP + b.shape[1] for b in blocks)
    panel = np.empty((top + GAP + CAPTION_LINES * LINE, width, 3), np.uint8)
    panel[:] = BACKGROUND
    panel[: scene.shape[0], : scene.shape[1]] = scene
    x = scene.shape[1]
    for b in blocks:
        panel[: b.shape[0], x + GAP : x + GAP + b.shape[1]] = b
        x += GAP + b.shape[1]
    for i, line in enumerate(caption[:CAPTION_LINES]):
        _text(panel, line, 4, top + GAP + (i + 1) * LINE - 4, width - 8)
    return panel


def render_episode(ds: GraspDataset, k: int, levels: Sequence[str] = ()) -> list[np.ndarray]:
    """The ``L + 1`` panels of episode ``k`` (see the module docstring), all one size."""
    if not 0 <= k < len(ds.episodes):
        raise DatasetError(f"episode {k} out of range ({ds.url} has {len(ds.episodes)} episodes)")
    levels = tuple(levels)
    require_levels(ds, levels)
    ep = ds.episodes[k]
    names = ("rgb", "mask", "action", "reward", "target") + tuple(f"levels/{lv}" for lv in levels)
    arrs = ds.episode_arrays(k, names)
    outcome = "success" if ep.success else "failure"
    returns = np.concatenate([[0.0], np.cumsum(arrs["reward"][: ep.length], dtype=np.float64)])
    panels = []
    for t in range(ep.length + 1):
        head = f"ep {ep.index}  t {t}/{ep.length}  target {int(arrs['target'][t])}  ({outcome})"
        if t < ep.length:
            reward = f"r = {float(arrs['reward'][t]):+.3f}   return {returns[t + 1]:+.3f}"
            caption = [head, _action_text(arrs["action"][t]), reward]
        else:
            caption = [head, "final observation x_T (no action)", f"return {returns[t]:+.3f}"]
        panels.append(
            render_frame(
                arrs["rgb"][t],
                arrs["mask"][t],
                target_id=int(arrs["target"][t]),
                caption=caption,
                levels=[(lv, arrs[f"levels/{lv}"][t]) for lv in levels],
            )
        )
    return panels


def episode_sheet(panels: Sequence[np.ndarray], cols: int = 4) -> np.ndarray:
    """Equal-size ``panels`` in a grid of ``cols`` columns (row-major, GAP apart): RGB uint8."""
    if not panels:
        raise ConfigError("no panels to arrange")
    h, w = panels[0].shape[:2]
    cols = min(cols, len(panels))
    rows = -(-len(panels) // cols)
    sheet = np.empty((rows * h + (rows + 1) * GAP, cols * w + (cols + 1) * GAP, 3), np.uint8)
    sheet[:] = 255
    for j, p in enumerate(panels):
        r, c = divmod(j, cols)
        y, x = GAP + r * (h + GAP), GAP + c * (w + GAP)
        sheet[y : y + h, x : x + w] = p
    return sheet


@contextlib.contextmanager
def _quiet_libav() -> Iterator[None]:
    """x264 prints statistics when a file closes; show libav's errors only, then restore."""
    import av.logging

    av.logging.set_libav_level(av.logging.ERROR)
    try:
        yield
    finally:
        av.logging.set_libav_level(av.logging.INFO)  # FFmpeg's default threshold


def write_mp4(path: Path, panels: Sequence[np.ndarray], fps: int) -> None:
    """H.264 ``.mp4`` (yuv420p, crf 18) of ``panels``; odd sizes are padded by one row/column."""
    import av

    h, w = panels[0].shape[:2]
    he, we = h + h % 2, w + w % 2
    with _quiet_libav(), av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fps, options={"crf": "18"})
        stream.width, stream.height, stream.pix_fmt = we, he, "yuv420p"
        for p in panels:
            padded = np.full((he, we, 3), 255, np.uint8)
            padded[:h, :w] = p
            frame = av.VideoFrame.from_ndarray(padded, format="rgb24")
            container.mux(stream.encode(frame))
        container.mux(stream.encode())


def write_gif(path: Path, panels: Sequence[np.ndarray], fps: int) -> None:
    """Endless GIF of ``panels`` (each quantized to its own 256-colour palette)."""
    from PIL import Image

    images = [Image.fromarray(p) for p in panels]
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
    )


def write_view(cfg: ViewConfig, src: str | Path, out: str | Path) -> ViewResult:
    """Draw episode ``cfg.episode`` of ``src`` (dataset or RL run) to ``out``.

    The suffix of ``out`` picks the kind: ``.mp4``/``.gif`` (a video of the panels) or
    ``.png`` (their contact sheet). An existing ``out`` is replaced; its directory must exist.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise ConfigError(f"unsupported output {out.name!r}; expected {', '.join(SUFFIXES)}")
    if not out.parent.is_dir():
        raise ConfigError(f"directory does not exist: {out.parent}")
    ds = open_source(src)
    panels = render_episode(ds, cfg.episode, cfg.levels)
    if suffix == ".mp4":
        write_mp4(out, panels, cfg.fps)
        h, w = panels[0].shape[:2]
    elif suffix == ".gif":
        write_gif(out, panels, cfg.fps)
        h, w = panels[0].shape[:2]
    else:
        sheet = episode_sheet(panels, cfg.cols)
        cv2.imwrite(str(out), np.ascontiguousarray(sheet[..., ::-1]))
        h, w = sheet.shape[:2]
    return ViewResult(out=out, episode=cfg.episode, panels=len(panels), width=w, height=h)
