"""Where an experiment's artifacts live: every cell's stage configs, keyed by content.

A cell's stages are

    dataset (collected once, shared by every cell) → levels → srl train → rl train → rl eval

Every artifact lives under one root (default ``runs/experiments``) at a path keyed by the
hash of its *resolved* config and of the artifacts it stands on:

    ROOT/data/<collect key>/          the dataset; levels materialized as cells need them
    ROOT/srl/<model>-<level>-<key>/   an SRL run
    ROOT/rl/<cell>-<key>/             an RL run
    ROOT/eval/<rl key>.json           its paired final evaluation on test objects
    ROOT/eval/<policy>-<key>.json     the baselines (:data:`BASELINES`) on the same bins

so two experiments (or two scales) that need the same artifact share it, a changed setting
makes a new one, and a rerun after a kill resumes the unfinished stages and never redoes a
finished one (a stage is finished when its ``.graspsrl-done.json`` marker, holding the
resolved config, seed and package versions, is written).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from graspsrl.config import PRESETS, check_preset, replace, to_dict
from graspsrl.core.files import write_json_atomic
from graspsrl.experiment.spec import BASELINE_MODELS, Cell, Experiment, read_spec
from graspsrl.versions import package_versions

DONE = ".graspsrl-done.json"


def load_experiment(name: str | Path) -> Experiment:
    """Read ``experiments/<name>.yaml`` (or the YAML file ``name``) and check that every
    cell's stage configs resolve at every scale (one-line ConfigErrors)."""
    exp = read_spec(name)
    for cell in exp.cells():
        for scale in PRESETS:
            Plan(exp, scale, Path("/nonexistent")).configs(cell)
    return exp


def key_of(*parts: Any) -> str:
    """12 hex digits of the SHA-256 of ``parts`` as canonical JSON."""
    text = json.dumps(parts, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def done_marker(path: Path) -> dict[str, Any] | None:
    """The finished stage's marker in directory ``path`` (or the JSON file ``path``), or None."""
    marker = path / DONE if path.suffix != ".json" else path
    if not marker.is_file():
        return None
    try:
        return dict(json.loads(marker.read_text()))
    except ValueError:
        return None


def mark_done(path: Path, config: dict[str, Any], seed: int, **extra: Any) -> None:
    """Write ``path``'s marker: the stage is finished, with its resolved config and seed."""
    write_json_atomic(
        path / DONE,
        {"config": config, "seed": seed, "versions": package_versions(),
         "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **extra},
    )  # fmt: skip


@dataclass(frozen=True)
class CellConfigs:
    collect: Any
    test_world: Any
    srl: Any | None
    rl: Any
    eval_episodes: int
    eval_seed: int
    data_dir: Path
    srl_dir: Path | None
    rl_dir: Path
    eval_file: Path


class Plan:
    """Resolves every artifact of an experiment at one scale under ``root``."""

    def __init__(self, exp: Experiment, scale: str, root: Path) -> None:
        check_preset(scale)
        self.exp, self.scale, self.root = exp, scale, Path(root)
        self.overrides = exp.scale(scale)

    def collect_config(self) -> Any:
        from graspsrl.collect.collector import collect_config

        cfg = collect_config(self.scale)
        data = {**self.exp.dataset, **dict(self.overrides.get("dataset") or {})}
        world = dict(data.pop("world", {}) or {})
        data.pop("test_episodes", None)
        cfg = replace(cfg, data) if data else cfg
        return dataclasses.replace(cfg, world=replace(cfg.world, world)) if world else cfg

    def data_dir(self) -> Path:
        cfg = to_dict(self.collect_config())
        cfg.pop("workers", None)
        cfg.pop("backend", None)  # how it ran does not change what it holds
        return self.root / "data" / key_of("data", cfg)

    def configs(self, cell: Cell) -> CellConfigs:
        from graspsrl.rl.config import rl_config
        from graspsrl.srl.config import srl_config

        ccfg = self.collect_config()
        data_dir = self.data_dir()
        data_key = data_dir.name
        srl_cfg = srl_dir = None
        srl_key = cell.model.model
        srl_over = {**self.exp.srl, **dict(self.overrides.get("srl") or {}), **cell.model.srl}
        if cell.model.model not in BASELINE_MODELS:
            srl_cfg = replace(
                srl_config(self.scale),
                {**srl_over, "model": cell.model.model, "level": cell.level, "seed": cell.seed},
            )
            srl_key = key_of("srl", data_key, to_dict(srl_cfg))
            srl_dir = self.root / "srl" / f"{cell.model.model}-{cell.level}-{srl_key}"
        network = str(srl_over.get("network", srl_config(self.scale).network))
        rl_over = {**self.exp.rl, **dict(self.overrides.get("rl") or {})}
        rl_cfg = replace(
            rl_config(self.scale),
            {**rl_over, "algo": cell.algo, "variant": cell.variant, "level": cell.level,
             "seed": cell.seed},
        )  # fmt: skip
        prefill = self.exp.prefill and cell.variant == "frozen"
        rl_key = key_of("rl", srl_key, data_key, to_dict(rl_cfg), network, prefill)
        label = cell.id.replace("/", "-").replace(" ", "_")
        rl_dir = self.root / "rl" / f"{label}-{rl_key}"
        n = int(self.overrides.get("eval_episodes", 100))
        eval_seed = int(self.overrides.get("eval_seed", 7))
        return CellConfigs(
            collect=ccfg,
            test_world=dataclasses.replace(ccfg.world, split="test"),
            srl=srl_cfg,
            rl=rl_cfg,
            eval_episodes=n,
            eval_seed=eval_seed,
            data_dir=data_dir,
            srl_dir=srl_dir,
            rl_dir=rl_dir,
            eval_file=self.root / "eval" / f"{rl_key}-n{n}-s{eval_seed}.json",
        )

    def baseline_file(self, policy: str) -> Path:
        world = to_dict(self.collect_config().world)
        n = int(self.overrides.get("eval_episodes", 100))
        seed = int(self.overrides.get("eval_seed", 7))
        return self.root / "eval" / f"{policy}-{key_of('baseline', world, n, seed)}.json"

    def state(self, cell: Cell) -> str:
        """The last finished stage of ``cell``: ``pending``, ``data``, ``srl``, ``rl``, ``done``."""
        c = self.configs(cell)
        if c.eval_file.is_file():
            return "done"
        if done_marker(c.rl_dir):
            return "rl"
        if c.srl_dir is not None and done_marker(c.srl_dir):
            return "srl"
        if done_marker(c.data_dir) and self._levels_done(c.data_dir, cell.level):
            return "srl" if c.srl_dir is None else "data"
        return "pending"

    @staticmethod
    def _levels_done(data_dir: Path, level: str) -> bool:
        marker = done_marker(data_dir) or {}
        return level in marker.get("levels", [])
