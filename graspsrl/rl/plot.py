"""Success curves of RL runs, drawn like the paper's results figure (Pillow, no matplotlib).

For each run the ``eval`` rows of ``metrics.jsonl`` give one point per evaluation:
x = learner step of the evaluated weights, y = the mean over robots of their latest
success rate (the paper's "average of the last success rates produced by each robot").
Each run is drawn twice in one colour: the raw curve, light, and a moving average, bold.
An optional horizontal dashed line marks a baseline (e.g. the scripted policy's success
on the same test objects).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from graspsrl.errors import ArtifactError
from graspsrl.rl.train import METRICS_FILE, read_run_config

_COLOURS = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14)]
_SIZE = (960, 600)
_MARGIN = (80, 30, 30, 60)  # left, top, right, bottom [px]


def eval_curve(run: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(steps (N,), mean success rate (N,))`` of a run's evaluations, in logged order."""
    path = Path(run) / METRICS_FILE
    read_run_config(run)
    if not path.is_file():
        raise ArtifactError(f"RL run {run} has no {METRICS_FILE}")
    steps, rates = [], []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        if row.get("event") == "eval" and row.get("mean_success_rate") is not None:
            steps.append(float(row["step"]))
            rates.append(float(row["mean_success_rate"]))
    return np.asarray(steps), np.asarray(rates)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` points (fewer at the start): ``(N,) -> (N,)``."""
    if len(values) == 0:
        return values
    csum = np.cumsum(np.insert(values.astype(np.float64), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_runs(
    runs: Sequence[str | Path],
    out: str | Path,
    *,
    baseline: float | None = None,
    window: int | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """Draw the runs' success curves into PNG ``out``; returns its path.

    ``window``: points in the moving average (default: a tenth of the longest curve, >= 1).
    """
    if not runs:
        raise ArtifactError("plot needs at least one RL run")
    curves = [eval_curve(r) for r in runs]
    names = list(labels) if labels is not None else [_label(r) for r in runs]
    longest = max(len(x) for x, _ in curves)
    window = window or max(1, longest // 10)
    x_max = max([float(x.max()) for x, _ in curves if len(x)] + [1.0])
    y_max = max([float(y.max()) for _, y in curves if len(y)] + [baseline or 0.0, 0.1])
    y_max = min(1.0, float(np.ceil(y_max * 1.1 * 10) / 10))

    image = Image.new("RGB", _SIZE, "white")
    draw = ImageDraw.Draw(image, "RGBA")
    font = ImageFont.load_default()
    left, top, right, bottom = _MARGIN
    width, height = _SIZE[0] - left - right, _SIZE[1] - top - bottom

    def to_px(x: np.ndarray, y: np.ndarray) -> list[tuple[float, float]]:
        px = left + x / x_max * width
        py = top + height - y / y_max * height
        return list(zip(px.tolist(), py.tolist(), strict=True))

    _axes(draw, font, x_max, y_max, (left, top, width, height))
    for k, ((x, y), name) in enumerate(zip(curves, names, strict=True)):
        colour = _COLOURS[k % len(_COLOURS)]
        if len(x) >= 2:
            draw.line(to_px(x, y), fill=(*colour, 90), width=1)
            draw.line(to_px(x, moving_average(y, window)), fill=(*colour, 255), width=3)
        elif len(x) == 1:
            ((cx, cy),) = to_px(x, y)
            draw.ellipse((cx - 3, cy - 3, cx + 3, cy + 3), fill=colour)
        draw.line(
            (left + 12, top + 12 + 16 * k, left + 36, top + 12 + 16 * k), fill=colour, width=3
        )
        draw.text(
            (left + 42, top + 6 + 16 * k), f"{name} ({len(x)} evals)", fill="black", font=font
        )
    if baseline is not None:
        ((_, by),) = to_px(np.array([0.0]), np.array([baseline]))
        for x0 in range(left, left + width, 12):
            draw.line((x0, by, min(x0 + 6, left + width), by), fill=(90, 90, 90), width=2)
        draw.text(
            (left + width - 150, by - 14), f"scripted {baseline:.1%}", fill="black", font=font
        )
    out_path = Path(out)
    if out_path.suffix.lower() != ".png":
        raise ArtifactError(f"{out_path}: expected a .png path")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    image.save(out_path)
    return out_path


def _label(run: str | Path) -> str:
    meta = read_run_config(run)
    rl, enc = meta["rl"], meta["encoder"]
    return f"{Path(run).name}: {rl['algo']} {enc.get('model', '?')} {rl['level']}"


def _axes(
    draw: ImageDraw.ImageDraw,
    font: ImageFont.ImageFont | ImageFont.FreeTypeFont,
    x_max: float,
    y_max: float,
    box: tuple[int, int, int, int],
) -> None:
    left, top, width, height = box
    draw.rectangle((left, top, left + width, top + height), outline="black")
    for i in range(6):
        y = y_max * i / 5
        py = top + height - height * i / 5
        draw.line((left, py, left + width, py), fill=(0, 0, 0, 30))
        draw.text((left - 45, py - 6), f"{y:.0%}", fill="black", font=font)
        x = x_max * i / 5
        px = left + width * i / 5
        draw.text((px - 15, top + height + 8), f"{x:,.0f}", fill="black", font=font)
    draw.text((left + width // 2 - 40, top + height + 30), "learner steps", fill="black", font=font)
    draw.text((10, top + height // 2), "success", fill="black", font=font)
