"""What an experiment costs: measured figures read from ``experiments/costs.json``.

The figures are data, not code: each bench that measures one writes it into the file
(``--write-costs``), with the date, the machine, the world version where it matters and the
command, and ``graspsrl experiment run --dry-run`` reads them. A figure nobody measured is
*unknown*: the plan leaves that part of a cell's hours out, says which cost is missing and
prints the command that measures it (:data:`MEASURE`). The file::

    {"format": "graspsrl.experiment.costs/1",
     "costs": {KIND: {KEY: {"value", "unit", "measured", "machine", "command", "world"?,
                            "note"?}}}}

Kinds (:data:`MEASURE`) and their keys: ``env_step_s`` (seconds of one core per env step,
physics and render, by world preset), ``srl_samples_per_s`` (SRL training samples/s at one
thread, by SRL network), ``rl_updates_per_s`` (latent D4PG updates/s at one thread, by RL
preset), ``pixel_update_s`` (seconds per update of a conv-training variant, by
``variant/network/batch``), ``preprocess_frames_per_s`` (frames/s per core, by preset), and
the scalars ``eval_share`` (share of robot time the paper's evaluation protocol takes inside
``rl train``), ``scripted_episode_steps`` (mean scripted episode length) and
``gpu_speedup`` (an *assumption*: no GPU was measured), each under the key ``*``.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from graspsrl.core.files import write_json_atomic
from graspsrl.errors import ArtifactError
from graspsrl.experiment.plan import Plan, load_experiment
from graspsrl.experiment.spec import Cell, experiments_dir, needs_data

COSTS_FILE = "costs.json"
COSTS_FORMAT = "graspsrl.experiment.costs/1"
ANY = "*"
"""The key of a scalar cost (one figure for every preset)."""

MEASURE: dict[str, str] = {
    "env_step_s": "python bench/env_step.py --preset {key} --write-costs",
    "srl_samples_per_s": (
        "python bench/srl_step.py --networks {key} --threads 1 --in-memory --write-costs"
    ),
    "rl_updates_per_s": (
        "python bench/rl.py --preset {key} --threads 1 --variant-updates 0 --write-costs"
    ),
    "pixel_update_s": (
        "python bench/rl.py --preset cpu --threads 1 --updates 20 --variant-updates 3 "
        "--variant-nets {network} --variant-batch {batch} --write-costs"
    ),
    "preprocess_frames_per_s": "python bench/preprocess.py --preset {key} --write-costs",
    "eval_share": "the share of robot time `rl eval` rows take in a cpu-scale run's metrics.jsonl",
    "scripted_episode_steps": "`graspsrl inspect DATA --json` of a collected dataset (mean length)",
    "gpu_speedup": "an assumption until a GPU run is timed: edit experiments/costs.json",
}
"""Each cost kind and the command that measures it (``{key}``: the missing key)."""


def costs_path() -> Path:
    """``experiments/costs.json`` (beside the experiment configs)."""
    return experiments_dir() / COSTS_FILE


def read_costs(path: str | Path | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """``{kind: {key: entry}}`` of the costs file (an empty table if there is none)."""
    import json

    path = Path(path) if path is not None else costs_path()
    if not path.is_file():
        return {}
    try:
        raw = json.loads(path.read_text())
    except ValueError as exc:
        raise ArtifactError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(raw, dict) or raw.get("format") != COSTS_FORMAT:
        raise ArtifactError(f"{path} is not a costs file (format {COSTS_FORMAT})")
    return {str(k): dict(v) for k, v in dict(raw.get("costs") or {}).items()}


WRITE_COSTS_HELP = "also write the measured figure into experiments/costs.json (the dry run's)"


def bench_command() -> str:
    """The command line of the running bench, as a costs entry records it."""
    import sys

    return " ".join(["python", *sys.argv])


def record_cost(
    kind: str,
    key: str,
    value: float,
    *,
    unit: str,
    command: str,
    world: str | None = None,
    note: str | None = None,
    path: str | Path | None = None,
) -> dict[str, Any]:
    """Write one measured figure into the costs file (the benches' ``--write-costs``)."""
    if kind not in MEASURE:
        raise ArtifactError(f"unknown cost {kind!r}; known: {', '.join(MEASURE)}")
    path = Path(path) if path is not None else costs_path()
    table = read_costs(path)
    entry: dict[str, Any] = {
        "value": round(float(value), 4),
        "unit": unit,
        "measured": time.strftime("%Y-%m-%d"),
        "machine": f"{os.cpu_count()} cores, {platform.machine()}",
        "command": command,
    }
    if world is not None:
        entry["world"] = world
    if note is not None:
        entry["note"] = note
    table.setdefault(kind, {})[str(key)] = entry
    ordered = {k: dict(sorted(table[k].items())) for k in sorted(table)}
    write_json_atomic(path, {"format": COSTS_FORMAT, "costs": ordered})
    return entry


class Costs:
    """Lookups into the costs table that remember what was unknown."""

    def __init__(self, table: dict[str, dict[str, dict[str, Any]]]) -> None:
        self.table = table
        self.unknown: list[dict[str, str]] = []

    def get(self, kind: str, key: str = ANY, **fmt: Any) -> float | None:
        """The figure, or None (noted in :attr:`unknown` with its command)."""
        entry = self.table.get(kind, {}).get(key)
        if entry is not None and entry.get("value") is not None:
            return float(entry["value"])
        missing = {"cost": f"{kind}[{key}]", "measure": MEASURE[kind].format(key=key, **fmt)}
        if missing not in self.unknown:
            self.unknown.append(missing)
        return None

    def pixel_update_s(self, variant: str, network: str, batch: int) -> tuple[float | None, str]:
        """Seconds of one core per update of a conv-training variant at ``batch``: the
        nearest measured batch of (``variant``, ``network``), scaled linearly; how it was had."""
        prefix = f"{variant}/{network}/"
        measured = {
            int(k[len(prefix) :]): float(v["value"])
            for k, v in self.table.get("pixel_update_s", {}).items()
            if k.startswith(prefix) and v.get("value") is not None
        }
        if not measured:
            self.get("pixel_update_s", f"{prefix}{batch}", network=network, batch=batch)
            return None, f"{variant} {network} conv: not measured"
        near = min(measured, key=lambda b: abs(b - batch))
        seconds = measured[near] * batch / near
        how = f"{variant} {network} conv"
        if near != batch:
            how += f", batch {batch} scaled from {near}"
        return seconds, f"{how}: {seconds:.2f} s/update"


def estimate(plan: Plan, cell: Cell, costs: Costs) -> dict[str, Any]:
    """CPU-hours of each stage of ``cell`` (None where a cost is unknown; the dataset is
    counted once per experiment, in :func:`data_estimate`), and GPU-hours under the
    assumed speed-up of SRL steps and learner updates."""
    c = plan.configs(cell)
    step_s = costs.get("env_step_s", plan.scale)
    share = costs.get("eval_share")
    notes: list[str] = []
    srl_h: float | None = 0.0
    if c.srl is not None:
        rate = costs.get("srl_samples_per_s", c.srl.network)
        srl_h = None if rate is None else c.srl.steps * c.srl.batch_size / rate / 3600
    if cell.model.train == "srl":  # an SRL-only cell: no RL stage (its probes are cheap)
        return {"cell": cell.id, "srl_cpu_h": _round(srl_h), "robots_cpu_h": 0.0,
                "learner_cpu_h": 0.0, "eval_cpu_h": 0.0, "cpu_h": _round(srl_h or 0.0),
                "cpu_h_with_gpu": 0.0, "gpu_h_assumed": None, "complete": srl_h is not None,
                "notes": ["SRL only"]}  # fmt: skip
    transitions = c.rl.steps / c.rl.updates_per_transition
    robot_h = None if step_s is None or share is None else transitions * step_s * (1 + share) / 3600
    if cell.variant == "frozen":
        upd = costs.get("rl_updates_per_s", plan.scale)
        learner_h = None if upd is None else c.rl.steps / upd / 3600
    else:
        net = c.srl.network if c.srl is not None else "tiny"
        per_update, note = costs.pixel_update_s(cell.variant, net, c.rl.batch_size)
        learner_h = None if per_update is None else c.rl.steps * per_update / 3600
        notes.append(note)
    # the actor (~10 steps an episode) and as many for its baselines
    eval_h = None if step_s is None else c.eval_episodes * 2 * 10 * step_s / 3600
    speedup = costs.get("gpu_speedup")
    known = [h for h in (srl_h, robot_h, learner_h, eval_h) if h is not None]
    trained = [h for h in (srl_h, learner_h) if h is not None]
    return {
        "cell": cell.id,
        "srl_cpu_h": _round(srl_h),
        "robots_cpu_h": _round(robot_h),
        "learner_cpu_h": _round(learner_h),
        "eval_cpu_h": _round(eval_h),
        "cpu_h": round(sum(known), 2),
        "cpu_h_with_gpu": None if robot_h is None or eval_h is None else round(robot_h + eval_h, 2),
        "gpu_h_assumed": (
            None if speedup is None or len(trained) < 2 else round(sum(trained) / speedup, 2)
        ),
        "complete": len(known) == 4,
        "notes": notes,
    }


def _round(hours: float | None) -> float | None:
    return None if hours is None else round(hours, 2)


def data_estimate(plan: Plan, costs: Costs) -> dict[str, Any]:
    """CPU-hours of collecting the experiment's dataset and materializing its levels."""
    cfg = plan.collect_config()
    step_s = costs.get("env_step_s", plan.scale)
    steps = costs.get("scripted_episode_steps")
    rate = costs.get("preprocess_frames_per_s", plan.scale)
    collect_h = pre_h = None
    if step_s is not None and steps is not None:
        collect_h = round(cfg.episodes * steps * step_s / 3600, 2)
    if rate is not None and steps is not None:
        frames = cfg.episodes * (steps + 1) * len(set(plan.exp.levels))
        pre_h = round(frames / rate / 3600, 2)
    return {"episodes": cfg.episodes, "collect_cpu_h": collect_h, "preprocess_cpu_h": pre_h}


def plan_table(name: str | Path, *, scale: str, root: str | Path = "runs/experiments",
               cells: Sequence[str] | None = None,
               costs_file: str | Path | None = None) -> dict[str, Any]:  # fmt: skip
    """The plan of a dry run: each cell's state and CPU/GPU-hour estimate, the dataset's,
    the totals (``complete`` False when a cost is unknown) and the ``unknown`` costs, each
    with the command that measures it."""
    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    costs = Costs(read_costs(costs_file))
    rows = []
    for cell in exp.cells(cells, scale):
        est = estimate(plan, cell, costs)
        rows.append({**est, "state": plan.state(cell), "rl_dir": str(plan.configs(cell).rl_dir)})
    todo = exp.cells(cells, scale)
    data = data_estimate(plan, costs)
    if not needs_data(exp, todo):  # no cell reads the train dataset: none is collected
        data = {"episodes": 0, "collect_cpu_h": 0.0, "preprocess_cpu_h": 0.0}
    data_h = [h for h in (data["collect_cpu_h"], data["preprocess_cpu_h"]) if h is not None]
    gpu = [r["gpu_h_assumed"] for r in rows if r["gpu_h_assumed"] is not None]
    return {
        "experiment": exp.name,
        "scale": scale,
        "cells": rows,
        "dataset": data,
        "total_cpu_h": round(sum(r["cpu_h"] for r in rows) + sum(data_h), 1),
        "total_gpu_h_assumed": round(sum(gpu), 1) if gpu else None,
        "complete": not costs.unknown,
        "unknown": costs.unknown,
        "assumptions": {
            "costs_file": str(Path(costs_file) if costs_file else costs_path()),
            "gpu_speedup_assumed": costs.get("gpu_speedup"),
            "note": "GPU-hours are assumed: SRL steps and learner updates at gpu_speedup "
            "times one CPU core; robots and evaluation stay on the CPU.",
        },
    }
