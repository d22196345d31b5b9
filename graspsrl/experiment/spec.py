"""An experiment's config: ``experiments/<name>.yaml`` read into an :class:`Experiment`.

An experiment names the dataset it needs, the SRL models and their settings, the levels, the
RL algorithms and variants, the seeds, and per-scale overrides (``tiny`` | ``cpu`` |
``paper``). A **cell** is one (model, level, algo, variant, seed). Baselines are models too:
``truth`` (the ground-truth state) and ``random`` (an untrained encoder) skip the SRL stage.
This module only reads and checks names; :func:`graspsrl.experiment.plan.load_experiment`
also resolves every cell's stage configs at every scale.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspsrl.config import PRESETS, check_preset
from graspsrl.errors import ConfigError

BASELINE_MODELS = ("truth", "random")
"""Models that stand in for an SRL encoder and skip the SRL stage."""
BASELINES = ("scripted", "scripted-clean", "expert")
"""The policies every experiment reports beside its learned ones, on the same paired bins."""
TOP_KEYS = (
    "name", "title", "models", "levels", "algos", "variants", "seeds", "dataset", "srl",
    "rl", "scales", "paper", "paper_ordering", "prefill",
)  # fmt: skip
"""The keys an experiment file may hold."""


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
    return Path(__file__).resolve().parents[2] / "experiments"


def read_spec(name: str | Path) -> Experiment:
    """Read ``experiments/<name>.yaml`` (or the YAML file ``name``) into an :class:`Experiment`;
    unknown keys and names are one-line ConfigErrors."""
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
    unknown = set(raw) - set(TOP_KEYS)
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
    check_names(exp)
    return exp


def check_names(exp: Experiment) -> None:
    """Every model, level, algo, variant and scale the experiment names is a known one."""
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
