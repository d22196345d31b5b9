"""Shared CLI rendering: progress bars, JSON output, images."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def _console() -> Console:
    """Rich's console on stderr. Piped (not a terminal), it neither wraps nor cuts: tables
    keep their natural width (rich would squeeze them into 80 columns: "418.…")."""
    probe = Console(stderr=True)
    return probe if probe.is_terminal else Console(stderr=True, width=10_000, soft_wrap=True)


console = _console()

SET_HELP = (
    "KEY=VALUE override of one config field, after --config and before the flags; dotted "
    "keys reach sections (world.gripper_force=12). Repeatable."
)
"""Help of ``--set``, taken wherever ``--config`` is."""


def progress(transient: bool = False) -> Progress:
    """A rich progress bar (on stderr) with count, rate text, elapsed and ETA; shown only on
    a terminal (piped or redirected, it prints nothing)."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=transient,
        disable=not console.is_terminal,
    )


def episode_task(bar: Progress, label: str, episodes: int) -> Callable[[int, bool], None]:
    """A task of ``episodes`` on ``bar``; returns the ``on_episode(index, success)`` callback
    that advances it and shows the successes so far."""
    task = bar.add_task(label, total=episodes, info="")
    wins = {"n": 0}

    def on_episode(index: int, success: bool) -> None:
        wins["n"] += int(success)
        bar.update(task, advance=1, info=f"success {wins['n']}/{index + 1}")

    return on_episode


@contextlib.contextmanager
def counting(label: str, info: str = "") -> Iterator[Callable[[int, int], None]]:
    """A transient progress bar for whole-dataset work; yields ``on_progress(done, total)``
    for the library call's callback (nothing is drawn off a terminal)."""
    with progress(transient=True) as bar:
        task = bar.add_task(label, total=None, info=info)

        def on_progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=max(total, 1))

        yield on_progress


def print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, sort_keys=False, default=float))


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H,W,3) RGB uint8 image as PNG; the parent directory must exist."""
    import cv2

    from graspsrl.errors import GraspSRLError

    p = Path(path)
    if p.suffix.lower() != ".png":
        raise GraspSRLError(f"{p}: expected a .png path")
    if not p.parent.exists():
        raise GraspSRLError(f"directory does not exist: {p.parent}")
    cv2.imwrite(str(p), np.ascontiguousarray(image[..., ::-1]))
    return p
