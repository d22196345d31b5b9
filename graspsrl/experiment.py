"""The paper's result panels as experiments: configs in ``experiments/``, cells, artifacts.

An experiment (``experiments/fig_c.yaml``) names the dataset it needs, the SRL models and
their settings, the levels, the RL algorithms and variants, the seeds, and per-scale
overrides (``tiny`` | ``cpu`` | ``paper``). A **cell** is one (model, level, algo, variant,
seed); its stages are

    dataset (collected once, shared by every cell) → levels → srl train → rl train → rl eval

Every artifact lives under one root (default ``runs/experiments``) at a path keyed by the
hash of its *resolved* config and of the artifacts it stands on:

    ROOT/data/<collect key>/          the dataset; levels materialized as cells need them
    ROOT/srl/<model>-<level>-<key>/   an SRL run
    ROOT/rl/<cell>-<key>/             an RL run
    ROOT/eval/<rl key>.json           its paired final evaluation on test objects
    ROOT/eval/<policy>-<key>.json     the scripted baselines on the same bins

so two experiments (or two scales) that need the same artifact share it, a changed setting
makes a new one, and a rerun after a kill resumes the unfinished stages and never redoes a
finished one (a stage is finished when its ``.graspsrl-done.json`` marker, holding the
resolved config, seed and package versions, is written).

Baselines are models too: ``truth`` (the ground-truth state) and ``random`` (an untrained
encoder) skip the SRL stage.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspsrl.config import PRESETS, check_preset, replace, to_dict
from graspsrl.core.files import write_json_atomic
from graspsrl.core.lock import writer_locked
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.versions import package_versions

DONE = ".graspsrl-done.json"
BASELINE_MODELS = ("truth", "random")
STAGES = ("data", "srl", "rl", "eval")

#: Measured costs on the 2-core CPU machine class (docs/results.md gives each command):
#: seconds of one core per env step (physics + render), SRL samples/s at 1 thread per
#: network, D4PG updates/s at 1 thread per RL preset, preprocessing frames/s per core.
#: ``None`` marks what was not measured here (stated as such in a dry run).
COSTS: dict[str, dict[str, float | None]] = {
    "env_step_s": {"tiny": 0.10, "cpu": 0.12, "paper": 0.12},
    "srl_samples_per_s": {"tiny": 23.7, "cpu": 8.5, "paper": None},
    "rl_updates_per_s": {"tiny": 300.0, "cpu": 58.7, "paper": None},
    "preprocess_frames_per_s": {"tiny": 200.0, "cpu": 200.0, "paper": 200.0},
}
#: Seconds per learner update of the variants that train the conv (interleaved: FM+AE+D4PG;
#: pure: D4PG end to end), one thread, by (variant, conv network) and batch size:
#: ``python bench/rl.py --preset cpu --robot-steps 0 --variant-updates 3 --variant-batch B
#: --variant-nets tiny`` (B = 32 and 256). Other batches scale linearly from the nearest
#: measured one; other conv networks are extrapolated (4x tiny per step up, stated).
PIXEL_UPDATE_S: dict[tuple[str, str], dict[int, float]] = {
    ("interleaved", "tiny"): {32: 2.365, 256: 34.28},
    ("pure", "tiny"): {32: 0.404, 256: 4.742},
}
COST_SOURCES = (
    "env step: bench/env_step.py (paper world 120 ms of CPU per step with 2 processes; tiny "
    "from `graspsrl rollout --preset tiny`); SRL: bench/srl_step.py at 1 thread; learner: "
    "bench/rl.py --threads 1; preprocessing: bench/preprocess.py. Paper-size networks were "
    "not timed on this CPU: their SRL and learner costs are extrapolated from the cpu ones "
    "by the ratio of their multiply-adds (assumed 4x), and every GPU figure is an assumption."
)
#: Assumed speed-up of SRL steps and learner updates on one GPU over one CPU core: no
#: accelerator was lent to this project's measurements, so GPU-hours are an estimate only.
GPU_SPEEDUP_ASSUMED = 20.0
EVAL_SHARE = 0.22
"""Share of robot time the paper's evaluation protocol took inside ``rl train`` (measured)."""
SCRIPTED_EPISODE_STEPS = 6.5
"""Mean scripted episode length (steps) of the collected datasets (docs/results.md)."""


# -- the config ------------------------------------------------------------------------------


BASELINES = ("scripted", "scripted-clean", "expert")
"""The policies every experiment reports beside its learned ones, on the same paired bins."""

@dataclass(frozen=True)
class Model:
    """One SRL model of a panel: the name it is plotted under and its settings."""

    label: str
    model: str
    srl: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Cell:
    """One (model, level, algo, variant, seed) of an experiment."""

    model: Model
    level: str
    algo: str
    variant: str
    seed: int

    @property
    def id(self) -> str:
        return f"{self.model.label}/{self.level}/{self.algo}/{self.variant}/s{self.seed}"

    @property
    def group(self) -> str:
        """The cell without its seed: seeds of one group are aggregated in a report."""
        return f"{self.model.label} {self.level} {self.algo} {self.variant}"


@dataclass(frozen=True)
class Experiment:
    """A panel: its cells and how each stage is configured at each scale."""

    name: str
    title: str
    models: tuple[Model, ...]
    levels: tuple[str, ...]
    algos: tuple[str, ...]
    variants: tuple[str, ...]
    seeds: tuple[int, ...]
    dataset: dict[str, Any]
    srl: dict[str, Any]
    rl: dict[str, Any]
    scales: dict[str, dict[str, Any]]
    paper: dict[str, float]
    paper_ordering: str
    prefill: bool
    source: str

    def cells(self, only: Sequence[str] | None = None, scale: str | None = None) -> list[Cell]:
        """Every cell (the seeds of ``scale`` where it lists its own), or those of ``only``."""
        seeds = self.seeds
        if scale is not None and self.scales.get(scale, {}).get("seeds") is not None:
            seeds = tuple(int(x) for x in self.scales[scale]["seeds"])
        cells = [
            Cell(m, lv, a, v, s)
            for m, lv, a, v, s in itertools.product(
                self.models, self.levels, self.algos, self.variants, seeds
            )
        ]
        if not only:
            return cells
        known = {c.id: c for c in cells}
        missing = [c for c in only if c not in known]
        if missing:
            raise ConfigError(
                f"{self.name} has no cell {missing[0]!r}; cells look like {cells[0].id!r}"
            )
        return [known[c] for c in only]

    def scale(self, scale: str) -> dict[str, Any]:
        check_preset(scale)
        return dict(self.scales.get(scale, {}))


def experiments_dir() -> Path:
    """``experiments/`` of the working directory, else the one beside the package."""
    here = Path("experiments")
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[1] / "experiments"


def load_experiment(name: str | Path) -> Experiment:
    """Read ``experiments/<name>.yaml`` (or the YAML file ``name``) into an :class:`Experiment`."""
    import yaml

    path = Path(name)
    if not path.is_file():
        path = experiments_dir() / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in experiments_dir().glob("*.yaml"))
        raise ConfigError(f"no experiment {str(name)!r}; known: {', '.join(known) or 'none'}")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    unknown = set(raw) - {
        "name", "title", "models", "levels", "algos", "variants", "seeds", "dataset", "srl",
        "rl", "scales", "paper", "paper_ordering", "prefill",
    }  # fmt: skip
    if unknown:
        raise ConfigError(f"{path}: unknown key {sorted(unknown)[0]!r}")
    models = []
    for entry in raw.get("models") or []:
        if isinstance(entry, str):
            models.append(Model(label=entry, model=entry))
        elif isinstance(entry, dict) and "model" in entry:
            label = str(entry.get("label", entry["model"]))
            models.append(
                Model(label=label, model=str(entry["model"]), srl=dict(entry.get("srl") or {}))
            )
        else:
            raise ConfigError(f"{path}: a model is a name or {{model: NAME, label:, srl:}}")
    exp = Experiment(
        name=str(raw.get("name", path.stem)),
        title=str(raw.get("title", path.stem)),
        models=tuple(models),
        levels=tuple(raw.get("levels") or ("L3",)),
        algos=tuple(raw.get("algos") or ("d4pg",)),
        variants=tuple(raw.get("variants") or ("frozen",)),
        seeds=tuple(int(s) for s in (raw.get("seeds") or (0,))),
        dataset=dict(raw.get("dataset") or {}),
        srl=dict(raw.get("srl") or {}),
        rl=dict(raw.get("rl") or {}),
        scales={str(k): dict(v or {}) for k, v in (raw.get("scales") or {}).items()},
        paper={str(k): float(v) for k, v in (raw.get("paper") or {}).items()},
        paper_ordering=str(raw.get("paper_ordering", "")),
        prefill=bool(raw.get("prefill", True)),
        source=str(path),
    )
    _check(exp)
    return exp


def _check(exp: Experiment) -> None:
    from graspsrl.core.levels import LEVELS
    from graspsrl.rl.config import ALGOS, VARIANTS
    from graspsrl.srl.config import MODELS

    if not exp.models:
        raise ConfigError(f"{exp.source}: an experiment needs at least one model")
    for m in exp.models:
        if m.model not in (*MODELS, *BASELINE_MODELS):
            known = ", ".join((*MODELS, *BASELINE_MODELS))
            raise ConfigError(f"{exp.source}: unknown model {m.model!r}; known: {known}")
    choices: tuple[tuple[Sequence[str], Sequence[str], str], ...] = (
        (exp.levels, LEVELS, "level"),
        (exp.algos, ALGOS, "algo"),
        (exp.variants, VARIANTS, "variant"),
    )
    for values, allowed, what in choices:
        for v in values:
            if v not in allowed:
                names = ", ".join(allowed)
                raise ConfigError(f"{exp.source}: unknown {what} {v!r}; known: {names}")
    for scale in exp.scales:
        if scale not in PRESETS:
            raise ConfigError(f"{exp.source}: unknown scale {scale!r}; known: {', '.join(PRESETS)}")
    for cell in exp.cells():  # every cell's configs resolve at every scale
        for scale in PRESETS:
            Plan(exp, scale, Path("/nonexistent")).configs(cell)


# -- resolving a cell's stages --------------------------------------------------------------


def key_of(*parts: Any) -> str:
    """12 hex digits of the SHA-256 of ``parts`` as canonical JSON."""
    text = json.dumps(parts, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _done(path: Path) -> dict[str, Any] | None:
    marker = path / DONE if path.suffix != ".json" else path
    if not marker.is_file():
        return None
    try:
        return dict(json.loads(marker.read_text()))
    except ValueError:
        return None


def _mark(path: Path, config: dict[str, Any], seed: int, **extra: Any) -> None:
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
        if _done(c.rl_dir):
            return "rl"
        if c.srl_dir is not None and _done(c.srl_dir):
            return "srl"
        if _done(c.data_dir) and self._levels_done(c.data_dir, cell.level):
            return "srl" if c.srl_dir is None else "data"
        return "pending"

    @staticmethod
    def _levels_done(data_dir: Path, level: str) -> bool:
        marker = _done(data_dir) or {}
        return level in marker.get("levels", [])

    # -- running ------------------------------------------------------------------------

    def ensure_data(self, levels: Sequence[str], workers: int, backend: str,
                    say: Callable[[str], None]) -> Path:  # fmt: skip
        """Collect the dataset (or resume it) and materialize ``levels``; returns its path."""
        from graspsrl.collect.collector import collect
        from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

        data_dir = self.data_dir()
        marker = _done(data_dir) or {}
        have = set(marker.get("levels", []))
        need = sorted(set(levels) - have)
        if marker and not need:
            return data_dir
        cfg = dataclasses.replace(self.collect_config(), workers=workers, backend=backend)
        if not marker:
            say(f"data: collecting {cfg.episodes} episodes → {data_dir}")
            data_dir.parent.mkdir(parents=True, exist_ok=True)
            collect(cfg, data_dir, resume=(data_dir / "zarr.json").exists())
        if need:
            say(f"data: materializing {', '.join(need)}")
            preprocess(
                PreprocessConfig(levels=tuple(need), workers=workers, backend=backend), data_dir
            )
        _mark(data_dir, to_dict(cfg), cfg.seed, levels=sorted(have | set(need)))
        return data_dir

    def ensure_srl(self, cell: Cell, say: Callable[[str], None]) -> Path | None:
        """Train (or resume) the SRL model ``cell`` stands on, unless done; its directory.
        Cells of one (model, level, seed) share it (e.g. fig_f's frozen and interleaved)."""
        from graspsrl.srl.train import train as srl_train

        c = self.configs(cell)
        if c.srl_dir is None or c.srl is None:
            return None
        if not _done(c.srl_dir):
            say(f"{cell.id}: srl train {c.srl.model} on {cell.level}")
            resume = (c.srl_dir / "config.json").is_file()
            srl_train(c.srl, c.data_dir, c.srl_dir, resume=resume)
            _mark(c.srl_dir, to_dict(c.srl), c.srl.seed)
        return c.srl_dir

    def run_cell(self, cell: Cell, say: Callable[[str], None], backend: str = "process") -> dict:
        """Run the unfinished stages of ``cell``; returns its evaluation (JSON)."""
        from graspsrl.rl import Backend, new_run
        from graspsrl.rl import train as rl_train
        from graspsrl.rl.use.evaluate import evaluate as rl_evaluate

        c = self.configs(cell)
        if c.eval_file.is_file():
            return dict(json.loads(c.eval_file.read_text()))
        encoder: str | Path = cell.model.model
        network = str({**self.exp.srl, **dict(self.overrides.get("srl") or {}),
                       **cell.model.srl}.get("network", "tiny"))  # fmt: skip
        if c.srl_dir is not None and c.srl is not None:
            encoder = c.srl_dir
            self.ensure_srl(cell, say)
            network = c.srl.network
        if not _done(c.rl_dir):
            say(f"{cell.id}: rl train {cell.algo} ({cell.variant})")
            resume = (c.rl_dir / "config.json").is_file()
            prefill = c.data_dir if (self.exp.prefill and cell.variant == "frozen") else None
            run = new_run(
                c.rl,
                encoder,
                world=c.collect.world,
                prefill=prefill,  # used only until the run's first checkpoint
                network=network,
                backend=Backend("process" if backend == "process" else "inline"),
            )
            rl_train(run, c.rl_dir, resume=resume)
            _mark(c.rl_dir, to_dict(c.rl), c.rl.seed, cell=cell.id)
        say(f"{cell.id}: rl eval, {c.eval_episodes} paired test episodes")
        result = rl_evaluate(
            c.rl_dir, episodes=c.eval_episodes, seed=c.eval_seed, record=False
        ).to_json()
        result.update(cell=cell.id, group=cell.group, rl_run=str(c.rl_dir))
        c.eval_file.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(c.eval_file, result)
        return result

    def run_baselines(self, any_run: Path, say: Callable[[str], None]) -> dict[str, dict]:
        """The world's policies (:data:`BASELINES`: both scripts and the expert, the world's
        ceiling) on the same paired bins (evaluated once per world)."""
        from graspsrl.rl.use.evaluate import evaluate as rl_evaluate

        out = {}
        n = int(self.overrides.get("eval_episodes", 100))
        seed = int(self.overrides.get("eval_seed", 7))
        for policy in BASELINES:
            path = self.baseline_file(policy)
            if not path.is_file():
                say(f"baseline: {policy}, {n} paired test episodes")
                res = rl_evaluate(any_run, episodes=n, policy=policy, seed=seed, record=False)
                path.parent.mkdir(parents=True, exist_ok=True)
                write_json_atomic(path, res.to_json())
            out[policy] = dict(json.loads(path.read_text()))
        return out

    # -- estimating -----------------------------------------------------------------------

    def estimate(self, cell: Cell) -> dict[str, Any]:
        """CPU-hours of each stage of ``cell`` from :data:`COSTS` (the dataset counted once
        per experiment, so it is reported on its own), and GPU-hours under the assumption."""
        c = self.configs(cell)
        step_s = float(COSTS["env_step_s"][self.scale] or 0.12)
        srl_h = 0.0
        notes = []
        if c.srl is not None:
            rate = COSTS["srl_samples_per_s"].get(c.srl.network)
            if rate is None:
                rate = float(COSTS["srl_samples_per_s"]["cpu"] or 8.5) / 4
                notes.append(f"srl {c.srl.network} network: extrapolated (cpu / 4)")
            srl_h = c.srl.steps * c.srl.batch_size / float(rate) / 3600
        upd = COSTS["rl_updates_per_s"].get(self.scale)
        if upd is None:
            upd = float(COSTS["rl_updates_per_s"]["cpu"] or 58.7) / 4
            notes.append("learner at paper sizes: extrapolated (cpu / 4)")
        transitions = c.rl.steps / c.rl.updates_per_transition
        robot_h = transitions * step_s * (1 + EVAL_SHARE) / 3600
        learner_h = c.rl.steps / float(upd) / 3600
        if cell.variant != "frozen":
            net = c.srl.network if c.srl is not None else "tiny"
            per_update, note = pixel_update_s(cell.variant, net, c.rl.batch_size)
            learner_h = c.rl.steps * per_update / 3600
            notes.append(note)
        eval_h = c.eval_episodes * 2 * 10 * step_s / 3600  # actor ~10 steps + its baselines
        cpu_h = srl_h + robot_h + learner_h + eval_h
        gpu_h = (srl_h + learner_h) / GPU_SPEEDUP_ASSUMED
        return {
            "cell": cell.id,
            "srl_cpu_h": round(srl_h, 2),
            "robots_cpu_h": round(robot_h, 2),
            "learner_cpu_h": round(learner_h, 2),
            "eval_cpu_h": round(eval_h, 2),
            "cpu_h": round(cpu_h, 2),
            "cpu_h_with_gpu": round(robot_h + eval_h, 2),
            "gpu_h_assumed": round(gpu_h, 2),
            "notes": notes,
        }

    def data_estimate(self) -> dict[str, Any]:
        cfg = self.collect_config()
        step_s = float(COSTS["env_step_s"][self.scale] or 0.12)
        frames = cfg.episodes * (SCRIPTED_EPISODE_STEPS + 1)
        levels = len({lv for lv in self.exp.levels})
        pre = frames * levels / float(COSTS["preprocess_frames_per_s"][self.scale] or 200)
        return {
            "episodes": cfg.episodes,
            "collect_cpu_h": round(cfg.episodes * SCRIPTED_EPISODE_STEPS * step_s / 3600, 2),
            "preprocess_cpu_h": round(pre / 3600, 2),
        }


# -- the commands' library functions --------------------------------------------------------


def pixel_update_s(variant: str, network: str, batch: int) -> tuple[float, str]:
    """Seconds of one core per update of a conv-training variant, and how it was had."""
    order = ("tiny", "cpu", "paper")
    table = PIXEL_UPDATE_S.get((variant, network))
    factor, how = 1.0, f"{variant} {network} conv"
    if table is None:
        table = PIXEL_UPDATE_S[(variant, "tiny")]
        factor = 4.0 ** (order.index(network) if network in order else 1)
        how += f": extrapolated ({factor:g}x tiny)"
    near = min(table, key=lambda b: abs(b - batch))
    if near != batch:
        how += f", batch {batch} scaled from {near}"
    return table[
        near
    ] * batch / near * factor, f"{how}: {table[near] * batch / near * factor:.2f} s/update"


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
) -> dict[str, Any]:
    """Run every missing stage of the experiment's cells; returns ``{"cells": {...}}``.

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
    plan.ensure_data(levels, workers, data_backend, say)
    results: dict[str, dict[str, Any]] = {}
    if backend == "ray":
        results = _run_cells_on_ray(plan, todo, address, say)
    else:
        for cell in todo:
            results[cell.id] = plan.run_cell(cell, say)
    baselines = plan.run_baselines(plan.configs(todo[0]).rl_dir, say)
    return {"experiment": exp.name, "scale": scale, "cells": results, "baselines": baselines}


def _run_cells_on_ray(
    plan: Plan, cells: Sequence[Cell], address: str | None, say: Callable[[str], None]
) -> dict[str, dict[str, Any]]:
    from graspsrl.core.ray_backend import connect

    ray = connect(address)

    @ray.remote(num_cpus=1)
    def srl(index: int) -> str | None:
        import torch

        torch.set_num_threads(1)
        path = plan.ensure_srl(cells[index], lambda line: None)
        return None if path is None else str(path)

    @ray.remote(num_cpus=1)
    def one(index: int) -> dict[str, Any]:
        import torch

        torch.set_num_threads(1)
        return plan.run_cell(cells[index], lambda line: None, backend="inline")

    # The SRL stages first, one task per distinct artifact: cells sharing one (fig_f's
    # frozen and interleaved at a seed) must not train it twice at once.
    first: dict[Path, int] = {}
    for i, cell in enumerate(cells):
        srl_dir = plan.configs(cell).srl_dir
        if srl_dir is not None and not _done(srl_dir):
            first.setdefault(srl_dir, i)
    for path in ray.get([srl.remote(i) for i in first.values()]):
        say(f"srl: {path} done")
    refs = {cells[i].id: one.remote(i) for i in range(len(cells))}
    out = {}
    for cid, ref in refs.items():
        out[cid] = ray.get(ref)
        say(f"{cid}: done")
    return out


def plan_table(name: str | Path, *, scale: str, root: str | Path = "runs/experiments",
               cells: Sequence[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """The plan of a dry run: each cell's state and CPU/GPU-hour estimate."""
    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    rows = []
    for cell in exp.cells(cells, scale):
        est = plan.estimate(cell)
        rows.append({**est, "state": plan.state(cell), "rl_dir": str(plan.configs(cell).rl_dir)})
    data = plan.data_estimate()
    total_cpu = sum(r["cpu_h"] for r in rows) + data["collect_cpu_h"] + data["preprocess_cpu_h"]
    return {
        "experiment": exp.name,
        "scale": scale,
        "cells": rows,
        "dataset": data,
        "total_cpu_h": round(total_cpu, 1),
        "total_gpu_h_assumed": round(sum(r["gpu_h_assumed"] for r in rows), 1),
        "assumptions": {
            "costs": COSTS,
            "sources": COST_SOURCES,
            "gpu_speedup_assumed": GPU_SPEEDUP_ASSUMED,
            "eval_share": EVAL_SHARE,
        },
    }


def cell_states(name: str | Path, *, scale: str, root: str | Path = "runs/experiments",
                cells: Sequence[str] | None = None) -> list[tuple[str, str]]:  # fmt: skip
    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    return [(c.id, plan.state(c)) for c in exp.cells(cells, scale)]


def report(
    name: str | Path,
    out: str | Path,
    *,
    scale: str = "tiny",
    root: str | Path = "runs/experiments",
    window: int | None = None,
) -> dict[str, Any]:
    """Draw the panel (PNG ``out``) and write its table as markdown beside it (``.md``)."""
    from graspsrl.core.aggregate import markdown_section, seed_aggregate, success_rates
    from graspsrl.core.stats import wilson_interval
    from graspsrl.rl.use.plot import plot_groups

    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    groups: dict[str, list[Path]] = {}
    finals: dict[str, list[dict[str, Any]]] = {}
    unfinished: dict[str, str] = {}
    for cell in exp.cells(scale=scale):
        c = plan.configs(cell)
        if (c.rl_dir / "metrics.jsonl").is_file():
            groups.setdefault(cell.group, []).append(c.rl_dir)
        if c.eval_file.is_file():
            finals.setdefault(cell.group, []).append(json.loads(c.eval_file.read_text()))
        else:
            unfinished[cell.id] = plan.state(cell)
    if not groups:
        raise ArtifactError(
            f"{exp.name} at scale {scale} has no RL run under {root}: run "
            f"`graspsrl experiment run {exp.name} --scale {scale}` first"
        )
    baselines: dict[str, float] = {}
    baseline_ci: dict[str, list[float]] = {}
    for policy in BASELINES:
        path = plan.baseline_file(policy)
        if path.is_file():
            got = json.loads(path.read_text())
            baselines[policy] = float(got["success_rate"])
            baseline_ci[policy] = [float(x) for x in got.get("ci95", [])]
    png = plot_groups(groups, out, baselines=baselines, window=window,
                      title=f"{exp.title} — scale {scale}")  # fmt: skip
    rows = []
    for group in groups:
        evals = finals.get(group, [])
        k = sum(int(e["successes"]) for e in evals)
        n = sum(int(e["episodes"]) for e in evals)
        lo, hi = wilson_interval(k, n) if n else (float("nan"), float("nan"))
        key = "/".join(group.split(" ")[:4])
        target = sum(round(float(e["target_success_rate"]) * int(e["episodes"])) for e in evals)
        anyobj = sum(round(float(e["any_success_rate"]) * int(e["episodes"])) for e in evals)
        rule = "any object" if any(_any_object_run(r) for r in groups[group]) else "target"
        rows.append({
            "group": group, "seeds": len(groups[group]), "evaluated": len(evals),
            "successes": k, "episodes": n, "success_rate": k / n if n else None,
            "ci95": [lo, hi], "paper": exp.paper.get(key), "rule": rule,
            "target_success_rate": target / n if n else None,
            "any_success_rate": anyobj / n if n else None,
            **seed_aggregate(success_rates(evals)),
        })  # fmt: skip
    md = _markdown(exp, scale, rows, baselines, Path(png), root, unfinished, baseline_ci)
    md += markdown_section(rows)
    md_path = Path(out).with_suffix(".md")
    md_path.write_text(md)
    return {"png": str(png), "markdown": str(md_path), "rows": rows, "baselines": baselines,
            "unfinished": unfinished}  # fmt: skip


def _any_object_run(run_dir: Path) -> bool:
    """Whether an RL run trained (and is scored) on any-object success: L0's rule."""
    from graspsrl.rl import read_run
    from graspsrl.rl.config import success_rule

    return success_rule(read_run(run_dir).rl)


def _markdown(exp: Experiment, scale: str, rows: list[dict[str, Any]],
              baselines: Mapping[str, float], png: Path, root: str | Path,
              unfinished: Mapping[str, str] | None = None,
              baseline_ci: Mapping[str, Sequence[float]] | None = None) -> str:  # fmt: skip
    lines = [
        f"### {exp.title} (`{exp.name}`, scale `{scale}`)",
        "",
        f"![{exp.name}]({png.name})",
        "",
        f"Reproduce: `graspsrl experiment run {exp.name} --scale {scale} --root {root}` then "
        f"`graspsrl experiment report {exp.name} --scale {scale} --root {root} --out {png}`.",
        "",
        "| cell | seeds | final success (paired test bins, pooled over seeds) | 95% CI "
        "| success rule | target / any object | paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate = (
            "–"
            if r["success_rate"] is None
            else f"{r['success_rate']:.1%} ({r['successes']}/{r['episodes']})"
        )
        ci = "–" if r["success_rate"] is None else f"[{r['ci95'][0]:.1%}, {r['ci95'][1]:.1%}]"
        both = (
            "–"
            if r.get("target_success_rate") is None
            else f"{r['target_success_rate']:.0%} / {r['any_success_rate']:.0%}"
        )
        paper = "–" if r["paper"] is None else f"{r['paper']:.1%}"
        rule = r.get("rule", "target")
        lines.append(f"| {r['group']} | {r['seeds']} | {rate} | {ci} | {rule} | {both} | {paper} |")
    for name, value in baselines.items():
        got = list((baseline_ci or {}).get(name, []))
        ci = f"[{got[0]:.1%}, {got[1]:.1%}]" if len(got) == 2 else "–"
        lines.append(
            f"| {name} (no learning) | – | {value:.1%} | {ci} | target | – | ~15% (text) |"
        )
    if unfinished:
        states = ", ".join(f"`{cid}` ({state})" for cid, state in unfinished.items())
        lines += ["", f"Not yet evaluated (last finished stage): {states}. Curves of RL runs "
                  "still training are drawn as far as they go."]  # fmt: skip
    if exp.paper_ordering:
        lines += ["", f"The paper's ordering: {exp.paper_ordering}"]
    ordered = sorted((r for r in rows if r["success_rate"] is not None),
                     key=lambda r: -r["success_rate"])  # fmt: skip
    if ordered:
        text = f"{ordered[0]['group']} ({ordered[0]['success_rate']:.0%})"
        for prev, r in itertools.pairwise(ordered):
            sign = ">" if r["success_rate"] < prev["success_rate"] else "="
            text += f" {sign} {r['group']} ({r['success_rate']:.0%})"
        lines += ["", f"Measured ordering (point estimates): {text}"]
    return "\n".join(lines) + "\n"


def iter_cells(name: str | Path) -> Iterator[str]:
    """The cell ids of an experiment, in run order."""
    for c in load_experiment(name).cells():
        yield c.id
