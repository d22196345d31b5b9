"""An experiment's config: ``experiments/<name>.yaml`` read into an :class:`Experiment`.

An experiment names the dataset it needs, the SRL models and their settings, the levels, the
RL algorithms and variants, the seeds, and per-scale overrides (``tiny`` | ``cpu`` |
``paper``). A **cell** is one (model, level, algo, variant, seed). Baselines are models too:
``truth`` (the ground-truth state), ``truth-scene`` (that and the expert's inputs; never
prefilled, since datasets hold no scene truth), ``truth-plan`` (``truth-scene`` and the same
geometry in the action's units) and ``random`` (an untrained encoder) skip the SRL stage.
This module only reads and checks names; :func:`graspsrl.experiment.plan.load_experiment`
also resolves every cell's stage configs at every scale.

A model entry is a name, or a mapping that may set, for its cells only, what the experiment
sets for all (an *arm* of a study round): ``label``, ``model``, ``levels``, ``train`` (``rl``,
the default, or ``srl``: the cell ends with its SRL stage and probes), the stage settings
``srl`` and ``rl``, ``seeds``, the evaluation keys, ``extends`` and per-scale ``scales``.
Settings are layered, later over earlier: the stage's preset, the experiment's, the model's,
the experiment's at the scale, the model's at the scale. So the ``tiny`` scale of an
experiment shrinks every arm, and an arm's own size at one scale goes in its ``scales``.

``extends: N``: the cell's RL run is trained on from a copy of the same cell's run at ``N``
updates (trained first, or found done), so the shorter run and its evaluation stay. An SRL
run needs no such thing: a run trained to ``N`` steps and resumed equals one trained
straight through (``graspsrl.srl.train``), so a longer SRL run is just more ``steps``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspsrl.config import PRESETS, check_preset
from graspsrl.errors import ConfigError

BASELINE_MODELS = ("truth", "truth-scene", "truth-plan", "random")
"""Models that stand in for an SRL encoder and skip the SRL stage."""
SCENE_MODELS = ("truth-scene", "truth-plan")
"""Baselines that read the scene truth online, which no dataset holds: never prefilled (the
same names as :data:`graspsrl.rl.run.SCENE_SOURCES`; this module stays free of torch)."""
BASELINES = ("scripted", "scripted-clean", "expert")
"""The policies every experiment reports beside its learned ones, on the same paired bins."""
SCALE_KEYS = (
    "seeds", "dataset", "srl", "rl", "eval_episodes", "eval_seed", "eval_bin_trials", "probe",
    "extends", "curve_episodes",
)  # fmt: skip
"""The keys a scale (``scales: {tiny: {...}}``) may set; ``dataset`` and ``probe`` are the
experiment's alone, the others a model may set for its own cells too."""
MODEL_SETTINGS = ("seeds", "eval_episodes", "eval_seed", "eval_bin_trials", "extends",
                  "curve_episodes")  # fmt: skip
"""The scalar settings a model entry may give its own cells."""
MODEL_KEYS = ("label", "model", "levels", "train", "scales", *(k for k in SCALE_KEYS
              if k not in ("dataset", "probe")))  # fmt: skip
TOP_KEYS = (
    "name", "title", "models", "levels", "algos", "variants", "paper", "paper_ordering",
    "prefill", "rl_backend", "scales", *SCALE_KEYS,
)  # fmt: skip
"""The keys an experiment file may hold."""
RL_BACKENDS = ("process", "inline")
"""``rl_backend``: how a cell's robots run under ``experiment run --backend process``
(``inline``: in turn with the learner, one core per run, as the study rounds ran)."""
TRAIN = ("rl", "srl")
"""A model's ``train``: up to RL (and its evaluation), or up to SRL (and its probes)."""


@dataclass(frozen=True)
class Model:
    """One SRL model of a panel (an arm of a round): the name it is plotted under, what it
    trains, and the settings it layers over the experiment's (see the module doc)."""

    label: str
    model: str
    srl: dict[str, Any] = field(default_factory=dict)
    rl: dict[str, Any] = field(default_factory=dict)
    levels: tuple[str, ...] | None = None
    """Its own levels (None: the experiment's)."""
    train: str = "rl"
    """``rl`` (the default) or ``srl``: the cell ends with its SRL stage and probes."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Its unscaled scalar settings: ``seeds``, ``eval_*``, ``extends``."""
    scales: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Its settings at each scale (the same keys, and ``srl``/``rl``)."""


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
    rl_backend: str = "process"
    """How a cell's robots run under the process backend (:data:`RL_BACKENDS`)."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Its unscaled scalar settings: ``eval_*``, ``probe``, ``extends``."""

    def layers(self, model: Model, scale: str | None) -> list[dict[str, Any]]:
        """The setting layers of ``model``'s cells at ``scale``, earlier under later."""
        top = {"srl": self.srl, "rl": self.rl, "seeds": self.seeds, **self.settings}
        layers = [top, {"srl": model.srl, "rl": model.rl, **model.settings}]
        if scale is not None:
            layers += [self.scales.get(scale, {}), model.scales.get(scale, {})]
        return layers

    def cells(self, only: Sequence[str] | None = None, scale: str | None = None) -> list[Cell]:
        """Every cell (the seeds of ``scale`` where it lists its own), or those of ``only``."""
        cells = []
        for m in self.models:
            seeds = [lay["seeds"] for lay in self.layers(m, scale) if lay.get("seeds") is not None]
            levels = m.levels or self.levels
            cells += [
                Cell(m, lv, a, v, int(s))
                for lv, a, v, s in itertools.product(levels, self.algos, self.variants, seeds[-1])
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
    models = [_model(entry, path) for entry in raw.get("models") or []]
    for where, scale in (raw.get("scales") or {}).items():
        _check_keys(scale or {}, SCALE_KEYS, f"{path}: scale {where}")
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
        rl_backend=str(raw.get("rl_backend", "process")),
        settings={k: raw[k] for k in SCALE_KEYS if k in raw and k not in _SECTIONS},
    )
    check_names(exp)
    return exp


_SECTIONS = ("seeds", "dataset", "srl", "rl")
"""The scale keys an :class:`Experiment` holds as fields of their own."""


def _check_keys(raw: dict[str, Any], allowed: Sequence[str], where: str) -> None:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping")
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; known: {', '.join(allowed)}")


def _model(entry: Any, path: Path) -> Model:
    """A ``models:`` entry: a name, or a mapping of :data:`MODEL_KEYS`."""
    if isinstance(entry, str):
        return Model(label=entry, model=entry)
    if not isinstance(entry, dict) or "model" not in entry:
        raise ConfigError(f"{path}: a model is a name or {{model: NAME, label:, srl:, rl:, …}}")
    label = str(entry.get("label", entry["model"]))
    _check_keys(entry, MODEL_KEYS, f"{path}: model {label}")
    scales = {str(k): dict(v or {}) for k, v in (entry.get("scales") or {}).items()}
    for where, scale in scales.items():
        _check_keys(scale, [k for k in MODEL_KEYS if k in SCALE_KEYS], f"{path}: {label} {where}")
    levels = entry.get("levels")
    return Model(
        label=label,
        model=str(entry["model"]),
        srl=dict(entry.get("srl") or {}),
        rl=dict(entry.get("rl") or {}),
        levels=None if levels is None else tuple(str(lv) for lv in levels),
        train=str(entry.get("train", "rl")),
        settings={k: entry[k] for k in MODEL_SETTINGS if k in entry},  # fmt: skip
        scales=scales,
    )


def check_names(exp: Experiment) -> None:
    """Every model, level, algo, variant and scale the experiment names is a known one."""
    from graspsrl.core.levels import LEVELS
    from graspsrl.rl.config import ALGOS, VARIANTS
    from graspsrl.srl.config import MODELS

    if not exp.models:
        raise ConfigError(f"{exp.source}: an experiment needs at least one model")
    ids = [c.id for c in exp.cells()]
    twice = sorted({x for x in ids if ids.count(x) > 1})
    if twice:
        raise ConfigError(f"{exp.source}: two models give the cell {twice[0]!r}; label them apart")
    for m in exp.models:
        if m.model not in (*MODELS, *BASELINE_MODELS):
            known = ", ".join((*MODELS, *BASELINE_MODELS))
            raise ConfigError(f"{exp.source}: unknown model {m.model!r}; known: {known}")
        if m.train not in TRAIN or (m.train == "srl" and m.model in BASELINE_MODELS):
            raise ConfigError(f"{exp.source}: {m.label}: train must be rl, or srl for an SRL model")
    if exp.rl_backend not in RL_BACKENDS:
        raise ConfigError(
            f"{exp.source}: unknown rl_backend {exp.rl_backend!r}; known: {', '.join(RL_BACKENDS)}"
        )
    levels = [lv for m in exp.models for lv in (m.levels or ())]
    choices: tuple[tuple[Sequence[str], Sequence[str], str], ...] = (
        (exp.levels + tuple(levels), LEVELS, "level"),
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


def needs_data(exp: Experiment, cells: Sequence[Cell]) -> bool:
    """Whether any of ``cells`` reads the train dataset: an SRL model trains on it, or a
    frozen run prefills its replay from it (``prefill: true``; never ``truth-scene`` or
    ``truth-plan``, whose scene truth no dataset holds). Cells of those alone, or of baselines
    without a prefill, collect nothing."""
    if any(c.model.model not in BASELINE_MODELS for c in cells):
        return True
    return bool(exp.prefill) and any(
        c.variant == "frozen" and c.model.model not in SCENE_MODELS for c in cells
    )
