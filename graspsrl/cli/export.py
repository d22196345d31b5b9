"""``graspsrl export lerobot|hdf5|minari`` and ``graspsrl view``: share and look at episodes."""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import typer

from graspsrl.cli.common import console, counting

export_app = typer.Typer(
    help="Write episodes in formats other tools read: LeRobot, robomimic HDF5, Minari.",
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


def _export(
    label: str,
    info: str,
    src: str,
    episodes: str | None,
    success_only: bool,
    run: Callable[[str, Callable[[int, int], None]], Any],
) -> Any:
    """``run(chosen_source, on_episode)`` under a progress bar, on the subset asked for."""
    with counting(label, info) as on_episode, _subset(src, episodes, success_only) as chosen:
        return run(chosen, on_episode)


def _rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else 0.0


def _done(summary: str, *notes: str) -> None:
    """``exported SUMMARY`` in green, then each note on its own line."""
    console.print(f"[green]exported[/] {summary}")
    for note in notes:
        console.print(note)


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
    r = _export(
        "export lerobot", "images" if not video else "video", src, episodes, success_only,
        lambda chosen, tick: export_lerobot(cfg, chosen, out, on_episode=tick),
    )  # fmt: skip
    _done(
        f"{r.episodes} episodes, {r.frames} frames ({_rate(r.frames, r.seconds):.1f} frames/s) "
        f"→ {r.out}  repo id {r.repo_id}, {r.fps} fps",
        f"open: LeRobotDataset({r.repo_id!r}, root={str(r.out)!r})",
    )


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
    r = _export(
        "export hdf5", cfg.compression, data, episodes, success_only,
        lambda chosen, tick: export_hdf5(cfg, chosen, out, on_episode=tick),
    )  # fmt: skip
    _done(
        f"{r.demos} demos, {r.samples} samples ({_rate(r.samples, r.seconds):.1f} samples/s), "
        f"{r.bytes / 2**20:.1f} MiB → {r.out}",
        f"obs keys: {', '.join(r.keys)}; train {len(r.train)}, valid {len(r.valid)}",
    )


@export_app.command("minari")
def minari_cmd(
    data: str = typer.Argument(..., help="Dataset path/URL, or an RL run directory."),
    out: str = typer.Option(
        ..., "--out", "-o", help="Minari dataset id to create, (namespace/)name-vN."
    ),
    root: Path = typer.Option(
        None, "--root", help="Minari datasets directory (default: $MINARI_DATASETS_PATH)."
    ),
    data_format: str = typer.Option("hdf5", "--data-format", help="hdf5 or arrow."),
    author: str = typer.Option(None, "--author", help="Author recorded in the dataset."),
    author_email: str = typer.Option(None, "--author-email", help="Author's contact."),
    code_permalink: str = typer.Option(None, "--code-permalink", help="Link to the code."),
    episodes: str = typer.Option(None, "--episodes", help=_EPISODES_HELP),
    success_only: bool = typer.Option(False, "--success-only", help=_SUCCESS_HELP),
) -> None:
    """Export as a Minari dataset (offline RL: torchrl, tianshou, d3rlpy read it)."""
    from graspsrl.datasets.export_minari import MinariExportConfig, export_minari

    cfg = MinariExportConfig(
        dataset_id=out,
        root=None if root is None else str(root),
        data_format=data_format,
        author=author,
        author_email=author_email,
        code_permalink=code_permalink,
    )
    r = _export(
        "export minari", cfg.data_format, data, episodes, success_only,
        lambda chosen, tick: export_minari(cfg, chosen, on_episode=tick),
    )  # fmt: skip
    console.print(
        f"[green]exported[/] {r.episodes} episodes, {r.steps} steps in {r.seconds:.1f} s "
        f"→ {r.path}",
        highlight=False,
    )
    if r.unknown_terminations:
        console.print(
            f"note: {r.unknown_terminations} episodes (format < 1.4) ran max_steps without a "
            "stop or a success: exported as truncations (a last-step collision is not stored)"
        )
    env = "" if root is None else f"MINARI_DATASETS_PATH={root.resolve()} "
    console.print(f'open: {env}python -c "import minari; minari.load_dataset({r.dataset_id!r})"')


def view_cmd(
    data: str = typer.Argument(..., help="Dataset path/URL, or an RL run directory."),
    episode: int = typer.Option(0, "--episode", "-e", help="Episode index."),
    out: Path = typer.Option(
        None, "--out", "-o", help="Output .mp4, .gif or .png (contact sheet); not with --rerun."
    ),
    levels: str = typer.Option(
        None, "--levels", help="Levels drawn beside the scene, e.g. L3 (--rerun: all made)."
    ),
    fps: int = typer.Option(2, "--fps", help="Video frames per second."),
    rerun: bool = typer.Option(
        False, "--rerun", help="Log the episode to the rerun viewer (lossless, every array)."
    ),
    save: Path = typer.Option(None, "--save", help="With --rerun: write this .rrd file."),
) -> None:
    """Draw one episode: mask overlaid, target outlined, action and reward per step; or,
    with --rerun, log it to rerun (viewer on a display, else an .rrd file)."""
    from graspsrl.errors import ConfigError

    if rerun:
        if out is not None:
            raise ConfigError("--out draws a video or sheet; with --rerun use --save FILE.rrd")
        from graspsrl.datasets.view_rerun import RerunViewConfig, view_rerun

        cfg = RerunViewConfig(
            episode=episode,
            levels=_levels(levels) or None,
            save=None if save is None else str(save),
        )
        r = view_rerun(cfg, data)
        where = "the rerun viewer" if r.out is None else str(r.out)
        console.print(
            f"[green]episode {r.episode}[/]: {r.frames} frames, {len(r.entities)} entities "
            f"→ {where}",
            highlight=False,
        )
        if r.open_command is not None:
            console.print(f"open: {r.open_command}", highlight=False)
        return
    if save is not None:
        raise ConfigError("--save writes an .rrd file: it needs --rerun")
    if out is None:
        raise ConfigError("view needs --out FILE (.mp4, .gif or .png) or --rerun")
    from graspsrl.datasets.view import ViewConfig, write_view

    r2 = write_view(ViewConfig(episode=episode, levels=_levels(levels), fps=fps), data, out)
    console.print(
        f"[green]episode {r2.episode}[/]: {r2.panels} frames, {r2.width}×{r2.height} → {r2.out}"
    )


def register(app: typer.Typer) -> None:
    app.add_typer(export_app, name="export")
    app.command("view")(view_cmd)
