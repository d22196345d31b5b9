"""Running an experiment: every unfinished stage of its cells, then the baselines.

``process`` runs the cells one after another (each stage with its own worker processes);
``ray`` runs independent cells in parallel as Ray tasks (the dataset first, shared; each
distinct SRL artifact once). A stage whose marker is written is never redone
(:mod:`graspsrl.experiment.plan` keys every artifact by its resolved config).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from graspsrl.config import to_dict
from graspsrl.core.files import write_json_atomic
from graspsrl.core.lock import writer_locked
from graspsrl.errors import ConfigError
from graspsrl.experiment.plan import CellConfigs, Plan, done_marker, load_experiment, mark_done
from graspsrl.experiment.spec import BASELINE_MODELS, BASELINES, SCENE_MODELS, Cell, needs_data


def ensure_data(
    plan: Plan,
    levels: Sequence[str],
    workers: int,
    backend: str,
    say: Callable[[str], None],
    cfg: Any = None,
) -> Path:
    """Collect the dataset of ``cfg`` (default: the train dataset), or resume it, and
    materialize ``levels``; returns its path."""
    from graspsrl.collect.collector import collect
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    base = cfg if cfg is not None else plan.collect_config()
    data_dir = plan.data_dir(base)
    marker = done_marker(data_dir) or {}
    have = set(marker.get("levels", []))
    need = sorted(set(levels) - have)
    if marker and not need:
        return data_dir
    cfg = dataclasses.replace(base, workers=workers, backend=backend)
    if not marker:
        say(f"data: collecting {cfg.episodes} {cfg.world.split} episodes → {data_dir}")
        data_dir.parent.mkdir(parents=True, exist_ok=True)
        collect(cfg, data_dir, resume=(data_dir / "zarr.json").exists())
    if need:
        say(f"data: materializing {', '.join(need)}")
        preprocess(PreprocessConfig(levels=tuple(need), workers=workers, backend=backend), data_dir)
    mark_done(data_dir, to_dict(cfg), cfg.seed, levels=sorted(have | set(need)))
    return data_dir


def ensure_srl(plan: Plan, cell: Cell, say: Callable[[str], None]) -> Path | None:
    """Train (or resume) the SRL model ``cell`` stands on, unless done, then its probes on the
    probe dataset; its directory. Cells of one (model, level, seed) share it (e.g. fig_f's
    frozen and interleaved)."""
    from graspsrl.srl.evaluate import evaluate as srl_evaluate
    from graspsrl.srl.train import train as srl_train

    c = plan.configs(cell)
    if c.srl_dir is None or c.srl is None:
        return None
    if not done_marker(c.srl_dir):
        say(f"{cell.id}: srl train {c.srl.model} on {cell.level}")
        c.srl_dir.parent.mkdir(parents=True, exist_ok=True)  # its lock sits beside it
        resume = (c.srl_dir / "config.json").is_file()
        srl_train(c.srl, c.data_dir, c.srl_dir, resume=resume)
        mark_done(c.srl_dir, to_dict(c.srl), c.srl.seed)
    if not c.probe_files:
        return c.srl_dir
    probe_data = plan.data_dir(plan.probe_config())
    for fit, path in zip(plan.probe()["fit"], c.probe_files, strict=True):
        if not path.is_file():
            say(f"{cell.id}: srl eval on {probe_data} (probes fit on {fit})")
            got = srl_evaluate(
                c.srl_dir, probe_data, fit_data=c.data_dir if fit == "train" else None
            )
            got.update(srl_run=str(c.srl_dir), fit=fit, cell=cell.id)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_json_atomic(path, got)
    return c.srl_dir


def _train_rl(plan: Plan, cell: Cell, rl: Any, out: Path, backend: str) -> None:
    """Train (or resume) one RL run of ``cell`` with config ``rl`` into ``out``, unless done."""
    from graspsrl.rl import Backend, new_run
    from graspsrl.rl import train as rl_train

    c = plan.configs(cell)
    if done_marker(out):
        return
    encoder: str | Path = c.srl_dir if c.srl_dir is not None else cell.model.model
    prefill = c.data_dir if (plan.exp.prefill and cell.variant == "frozen") else None
    if cell.model.model in SCENE_MODELS:  # datasets hold no scene truth to prefill from
        prefill = None
    run = new_run(
        rl,
        encoder,
        world=c.collect.world,
        prefill=prefill,  # used only until the run's first checkpoint
        network=c.srl.network if c.srl is not None else c.network,
        coord_conv=c.coord_conv,
        backend=Backend(plan.exp.rl_backend if backend == "process" else "inline"),
    )
    out.parent.mkdir(parents=True, exist_ok=True)  # its lock sits beside it
    rl_train(run, out, resume=(out / "config.json").is_file())
    mark_done(out, to_dict(rl), rl.seed, cell=cell.id)


def _extend_from(base: Path, out: Path) -> None:
    """Start run ``out`` as a copy of the finished run ``base`` (its checkpoint, config,
    metrics and snapshots; ``base``'s evaluation stays where it is)."""
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    names = ("checkpoint", "config.json", "metrics.jsonl", "random_encoder.safetensors",
             "snapshots")  # fmt: skip
    for name in names:
        src = base / name
        if src.is_dir():
            shutil.copytree(src, tmp / name)
        elif src.is_file():
            shutil.copy2(src, tmp / name)
    tmp.replace(out)


def run_cell(plan: Plan, cell: Cell, say: Callable[[str], None], backend: str = "process") -> dict:
    """Run the unfinished stages of ``cell``; returns its evaluation (JSON), or for an
    SRL-only cell (``train: srl``) its probes."""
    from graspsrl.rl.use.evaluate import evaluate as rl_evaluate

    c = plan.configs(cell)
    if c.eval_file.is_file():
        ensure_curve(c, cell, say)
        return dict(json.loads(c.eval_file.read_text()))
    ensure_srl(plan, cell, say)
    if cell.model.train == "srl":
        return {"cell": cell.id, "probes": [json.loads(f.read_text()) for f in c.probe_files]}
    if not done_marker(c.rl_dir):
        fresh = not (c.rl_dir / "config.json").is_file()
        if fresh and c.base_rl is not None and c.base_rl_dir is not None:
            say(f"{cell.id}: rl train {cell.algo} to {c.base_rl.steps} updates first")
            _train_rl(plan, cell, c.base_rl, c.base_rl_dir, backend)
            _extend_from(c.base_rl_dir, c.rl_dir)
        say(f"{cell.id}: rl train {cell.algo} ({cell.variant})")
        _train_rl(plan, cell, c.rl, c.rl_dir, backend)
    p = c.protocol
    say(f"{cell.id}: rl eval, {p.episodes} paired test episodes")
    result = rl_evaluate(
        c.rl_dir, episodes=p.episodes, seed=p.seed, bin_trials=p.bin_trials, record=False
    ).to_json()
    result.update(cell=cell.id, group=cell.group, rl_run=str(c.rl_dir))
    c.eval_file.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(c.eval_file, result)
    ensure_curve(c, cell, say)
    return result


def ensure_curve(c: CellConfigs, cell: Cell, say: Callable[[str], None]) -> None:
    """The cell's learning curve (``curve_episodes``), after its final evaluation: each
    snapshot on the first ``curve_episodes`` of its paired bins; resumes where it stopped."""
    from graspsrl.rl.run import list_snapshots
    from graspsrl.rl.use.curve import curve

    if c.curve_file is None or c.curve_file.is_file():
        return
    if not list_snapshots(c.rl_dir):  # trained before it kept snapshots: nothing to draw
        say(f"{cell.id}: no snapshots in {c.rl_dir}, so no curve")
        return
    say(f"{cell.id}: curve, {c.curve_episodes} paired test episodes a snapshot")
    p = c.protocol
    curve(c.rl_dir, episodes=c.curve_episodes, seed=p.seed, bin_trials=p.bin_trials, say=say)


def run_baselines(
    plan: Plan,
    any_run: Path,
    say: Callable[[str], None],
    cells: Sequence[Cell] | None = None,
    evaluate: bool = True,
) -> dict[str, dict]:
    """The world's policies (:data:`BASELINES`: both scripts and the expert, the world's
    ceiling) on the same paired bins as ``cells`` (once per world and protocol). Keyed by
    policy, or ``policy@n…-s…`` for every protocol after the first. ``evaluate=False``
    evaluates none: only those already under the plan's root are returned."""
    from graspsrl.rl.use.evaluate import evaluate as rl_evaluate

    out = {}
    for i, p in enumerate(plan.protocols(list(cells) if cells is not None else None)):
        for policy in BASELINES:
            path = plan.baseline_file(policy, p)
            if not path.is_file() and not evaluate:
                continue
            if not path.is_file():
                say(f"baseline: {policy}, {p.episodes} paired test episodes ({p.tag})")
                res = rl_evaluate(any_run, episodes=p.episodes, policy=policy, seed=p.seed,
                                  bin_trials=p.bin_trials, record=False)  # fmt: skip
                path.parent.mkdir(parents=True, exist_ok=True)
                write_json_atomic(path, res.to_json())
            out[policy if i == 0 else f"{policy}@{p.tag}"] = dict(json.loads(path.read_text()))
    return out


@writer_locked("root")
def run_experiment(
    name: str | Path,
    *,
    scale: str = "tiny",
    root: str | Path = "runs/experiments",
    cells: Sequence[str] | None = None,
    backend: str = "process",
    workers: int = 2,
    address: str | None = None,
    say: Callable[[str], None] = lambda line: None,
    baselines: bool = True,
) -> dict[str, Any]:
    """Run every missing stage of the experiment's cells; returns ``{"cells": {...}}``.

    ``baselines``: then evaluate both scripts and the expert on the RL cells' bins (once per
    world and protocol under ``root``; ``False`` leaves them for a later run, and the result's
    ``"baselines"`` holds only those already there).

    ``backend``: ``process`` runs the cells one after another (each stage with its own
    worker processes); ``ray`` runs independent cells in parallel as Ray tasks (the dataset
    first, shared).
    """
    if backend not in ("process", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; known: process, ray")
    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    todo = exp.cells(cells, scale)
    levels = sorted({c.level for c in todo if c.model.model not in BASELINE_MODELS} or {"L3"})
    data_backend = "ray" if backend == "ray" else "process"
    # a finished cell (its evaluation there, e.g. from an archive copied into a fresh root)
    # needs no dataset: only the unfinished ones decide whether one is collected
    unfinished = [c for c in todo if plan.state(c) != "done"]
    if needs_data(exp, unfinished):
        ensure_data(plan, levels, workers, data_backend, say)
    if plan.probe() and any(c.model.model not in BASELINE_MODELS for c in unfinished):
        ensure_data(plan, levels, workers, data_backend, say, cfg=plan.probe_config())
    results: dict[str, dict[str, Any]] = {}
    if backend == "ray":
        results = _run_cells_on_ray(plan, todo, address, say)
    else:
        for cell in todo:
            results[cell.id] = run_cell(plan, cell, say)
    rl_cells = [c for c in todo if c.model.train == "rl"]
    done: dict[str, dict] = {}
    if rl_cells:
        any_run = plan.configs(rl_cells[0]).rl_dir
        done = run_baselines(plan, any_run, say, rl_cells, evaluate=baselines)
    return {"experiment": exp.name, "scale": scale, "cells": results, "baselines": done}


def _run_cells_on_ray(
    plan: Plan, cells: Sequence[Cell], address: str | None, say: Callable[[str], None]
) -> dict[str, dict[str, Any]]:
    from graspsrl.core.ray_backend import connect

    ray = connect(address)

    @ray.remote(num_cpus=1)
    def srl(index: int) -> str | None:
        import torch

        torch.set_num_threads(1)
        path = ensure_srl(plan, cells[index], lambda line: None)
        return None if path is None else str(path)

    @ray.remote(num_cpus=1)
    def one(index: int, _srl: str | None = None) -> dict[str, Any]:
        import torch

        torch.set_num_threads(1)
        return run_cell(plan, cells[index], lambda line: None, backend="inline")

    # One SRL task per distinct artifact (cells sharing one, fig_f's frozen and interleaved at
    # a seed, must not train it twice at once); a cell's RL task takes its SRL task's result
    # as an argument, so Ray starts it as soon as that encoder is trained, and at once for a
    # cell with no SRL stage (truth, random) or a trained one.
    srl_refs: dict[Path, Any] = {}
    for i, cell in enumerate(cells):
        srl_dir = plan.configs(cell).srl_dir
        if srl_dir is not None and not done_marker(srl_dir) and srl_dir not in srl_refs:
            srl_refs[srl_dir] = srl.remote(i)
    refs = {}
    for i, cell in enumerate(cells):
        srl_dir = plan.configs(cell).srl_dir
        after = srl_refs.get(srl_dir) if srl_dir is not None else None
        refs[cell.id] = one.remote(i, after)
    for path in ray.get(list(srl_refs.values())):
        say(f"srl: {path} done")
    out = {}
    for cid, ref in refs.items():
        out[cid] = ray.get(ref)
        say(f"{cid}: done")
    return out


def cell_states(name: str | Path, *, scale: str, root: str | Path = "runs/experiments",
                cells: Sequence[str] | None = None) -> list[tuple[str, str]]:  # fmt: skip
    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    return [(c.id, plan.state(c)) for c in exp.cells(cells, scale)]
