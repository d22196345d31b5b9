"""``graspsrl export lerobot|hdf5`` and ``graspsrl view``: share and look at episodes."""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import typer

from graspsrl.cli.common import console, progress

T = TypeVar("T")

export_app = typer.Typer(
    help="Write episodes in formats other tools read: LeRobot, robomimic HDF5.",
    no_args_is_help=True,
)


@contextlib.contextmanager
def _subset(src: str, episodes: str | None, success_only: bool) -> Iterator[str]:
    """``src``, or (with ``--episodes``/``--success-only``) a temporary subset of it made by
    :func:`graspsrl.datasets.merge.merge` (slots copied, provenance in its root attrs)."""
    if episodes is None and not success_only:
        yield src
        return
    from graspsrl.datasets.export_lerobot import open_source
    from graspsrl.datasets.merge import merge, parse_range

    rng = parse_range(episodes)
    url = open_source(src).url
    with tempfile.TemporaryDirectory(prefix="graspsrl-subset-") as tmp:
        out = Path(tmp) / "subset"
        merge([url], out, episodes=rng, success_only=success_only)
        yield str(out)


def _exporting(
    label: str,
    info: str,
    src: str,
    selection: tuple[str | None, bool],
    export: Callable[[str, Callable[[int, int], None]], T],
) -> T:
    """Run ``export(chosen, on_episode)`` on ``src`` (or the subset ``selection`` =
    (``--episodes``, ``--success-only``) picks) under a progress bar of episodes."""
    with progress(transient=True) as bar:
        task = bar.add_task(label, total=None, info=info)

        def on_episode(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        with _subset(src, *selection) as chosen:
            return export(chosen, on_episode)


_EPISODES_HELP = "LO:HI: export only these episodes (e.g. 0:100)."
_SUCCESS_HELP = "Export only successful episodes."


def _levels(text: str | None) -> tuple[str, ...]:
    """``"l2, L3"`` -> ``("L2", "L3")`` (validated by the configs)."""
    if not text:
        return ()
    return tuple(t.strip().upper() for t in text.split(",") if t.strip())


@export_app.command("lerobot")
def lerobot_cmd(
    src: str = typer.Argument(..., help="Dataset path/URL, or an RL run directory."),
    out: Path = typer.Option(..., "--out", "-o", help="LeRobot dataset directory to create."),
    video: bool = typer.Option(
        False, "--video/--images", help="Lossy videos, or lossless PNG images (default)."
    ),
    levels: str = typer.Option(None, "--levels", help="Levels to add as views, e.g. L2,L3."),
    fps: int = typer.Option(None, "--fps", help="Frames per second (default: control rate)."),
    repo_id: str = typer.Option(None, "--repo-id", help="owner/name (default: graspsrl/<out>)."),
    vcodec: str = typer.Option("libsvtav1", "--vcodec", help="With --video: libsvtav1 or h264."),
    terminal_frame: bool = typer.Option(
        False, "--terminal-frame", help="Also emit each episode's final observation x_T."
    ),
    episodes: str = typer.Option(None, "--episodes", help=_EPISODES_HELP),
    success_only: bool = typer.Option(False, "--success-only", help=_SUCCESS_HELP),
) -> None:
    """Export a dataset (or an RL run's episodes) as a LeRobot dataset, written by lerobot."""
    from graspsrl.datasets.export_lerobot import LeRobotExportConfig, export_lerobot

    cfg = LeRobotExportConfig(
        video=video,
        levels=_levels(levels),
        fps=fps,
        repo_id=repo_id,
        vcodec=vcodec,
        terminal_frame=terminal_frame,
    )
    r = _exporting(
        "export lerobot", "video" if video else "images", src, (episodes, success_only),
        lambda chosen, on_episode: export_lerobot(cfg, chosen, out, on_episode=on_episode),
    )  # fmt: skip
    rate = r.frames / r.seconds if r.seconds > 0 else 0.0
    console.print(
        f"[green]exported[/] {r.episodes} episodes, {r.frames} frames ({rate:.1f} frames/s) "
        f"→ {r.out}  repo id {r.repo_id}, {r.fps} fps"
    )
    console.print(f"open: LeRobotDataset({r.repo_id!r}, root={str(r.out)!r})")


@export_app.command("hdf5")
def hdf5_cmd(
    data: str = typer.Argument(..., help="Dataset path/URL, or an RL run directory."),
    out: Path = typer.Option(..., "--out", "-o", help="HDF5 file to create."),
    levels: str = typer.Option(None, "--levels", help="Levels to include (default: all made)."),
    compression: str = typer.Option("gzip", "--compression", help="gzip, lzf or none."),
    valid_fraction: float = typer.Option(0.1, "--valid-fraction", help="Share in mask/valid."),
    episodes: str = typer.Option(None, "--episodes", help=_EPISODES_HELP),
    success_only: bool = typer.Option(False, "--success-only", help=_SUCCESS_HELP),
) -> None:
    """Export a dataset in robomimic's HDF5 layout (data/demo_i, mask/train|valid)."""
    from graspsrl.datasets.export_hdf5 import HDF5ExportConfig, export_hdf5

    cfg = HDF5ExportConfig(
        levels=_levels(levels) or None,
        compression=compression,
        valid_fraction=valid_fraction,
    )
    r = _exporting(
        "export hdf5", cfg.compression, data, (episodes, success_only),
        lambda chosen, on_episode: export_hdf5(cfg, chosen, out, on_episode=on_episode),
    )  # fmt: skip
    rate = r.samples / r.seconds if r.seconds > 0 else 0.0
    console.print(
        f"[green]exported[/] {r.demos} demos, {r.samples} samples ({rate:.1f} samples/s), "
        f"{r.bytes / 2**20:.1f} MiB → {r.out}"
    )
    console.print(f"obs keys: {', '.join(r.keys)}; train {len(r.train)}, valid {len(r.valid)}")


def view_cmd(
    data: str = typer.Argument(..., help="Dataset path/URL, or an RL run directory."),
    episode: int = typer.Option(0, "--episode", "-e", help="Episode index."),
    out: Path = typer.Option(..., "--out", "-o", help="Output .mp4, .gif or .png (contact sheet)."),
    levels: str = typer.Option(None, "--levels", help="Levels drawn beside the scene, e.g. L3."),
    fps: int = typer.Option(2, "--fps", help="Video frames per second."),
) -> None:
    """Draw one episode: mask overlaid, target outlined, action and reward per step."""
    from graspsrl.datasets.view import ViewConfig, write_view

    r = write_view(ViewConfig(episode=episode, levels=_levels(levels), fps=fps), data, out)
    console.print(
        f"[green]episode {r.episode}[/]: {r.panels} frames, {r.width}×{r.height} → {r.out}"
    )


def register(app: typer.Typer) -> None:
    app.add_typer(export_app, name="export")
    app.command("view")(view_cmd)
