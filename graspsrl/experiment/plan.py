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
from graspsrl.errors import ConfigError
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


def setting(layers: list[dict[str, Any]], key: str, default: Any = None) -> Any:
    """The value of ``key`` in the last layer that sets it, else ``default``."""
    for layer in reversed(layers):
        if layer.get(key) is not None:
            return layer[key]
    return default


def section(layers: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """The mapping ``key`` merged over every layer, later keys over earlier."""
    out: dict[str, Any] = {}
    for layer in layers:
        out.update(dict(layer.get(key) or {}))
    return out


@dataclass(frozen=True)
class Protocol:
    """The paired evaluation of a cell, and of the baselines beside it."""

    episodes: int = 100
    seed: int = 7
    bin_trials: int = 1
    """Trials per seeded bin (the paper's protocol: 10; 1 = one fresh bin per episode)."""

    @property
    def tag(self) -> str:
        trials = f"-b{self.bin_trials}" if self.bin_trials > 1 else ""
        return f"n{self.episodes}-s{self.seed}{trials}"


@dataclass(frozen=True)
class CellConfigs:
    """Everything one cell's stages need at one scale, and where their artifacts go."""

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
    protocol: Protocol = Protocol()
    network: str = "tiny"
    """The conv preset of a ``random`` encoder (an SRL run's is its own)."""
    coord_conv: bool = False
    """A ``random`` encoder reads two coordinate channels more."""
    base_rl: Any | None = None
    base_rl_dir: Path | None = None
    """``extends``: the shorter run this one is trained on from (a copy of it)."""
    probe_files: tuple[Path, ...] = ()
    """The SRL run's probes on the held-out probe dataset, one per fit (``probe.fit``)."""
    curve_episodes: int = 0
    """``curve_episodes`` N: after its final evaluation the run's snapshots (``rl:
    {snapshot_every: …}``) are each played on the first N of the same paired bins
    (:func:`graspsrl.rl.use.curve.curve`); 0: no curve."""

    @property
    def curve_file(self) -> Path | None:
        """The cell's curve (``RUN/curve/<tag>.json``), or None when it has none to draw."""
        if self.curve_episodes < 1 or not self.rl.snapshot_every:
            return None
        from graspsrl.rl.use.curve import curve_path

        p = self.protocol
        return curve_path(self.rl_dir, self.curve_episodes, p.seed, p.bin_trials)


UNKEYED_RL = ("snapshot_every",)
"""RL fields that change what a run keeps, not what it learns: left out of its key, so that
adding them keeps every earlier run's key (and an archive's paths) as they were."""

KEYED_WHEN_SET_RL = {
    "yaw_turn_prob": 0.0,
    "bc_turned": False,
    "explore_policy": "scripted",
    "critic_layer_norm": False,
}
"""RL fields added after runs were keyed, with the value that plays as before them: at that
value a field is left out of the run's key (every earlier key, and an archive's paths, hold);
set to anything else, it keys the run."""

PROBE_FITS = ("own", "train")
"""``probe.fit``: the probes fit on the probe dataset's own split, or on the train dataset."""


class Plan:
    """Resolves every artifact of an experiment at one scale under ``root``."""

    def __init__(self, exp: Experiment, scale: str, root: Path) -> None:
        check_preset(scale)
        self.exp, self.scale, self.root = exp, scale, Path(root)
        self.overrides = exp.scale(scale)

    def collect_config(self) -> Any:
        """The train dataset's collection config (every cell's SRL data and prefill)."""
        from graspsrl.collect.collector import collect_config

        cfg = collect_config(self.scale)
        data = {**self.exp.dataset, **dict(self.overrides.get("dataset") or {})}
        world = dict(data.pop("world", {}) or {})
        data.pop("test_episodes", None)
        cfg = replace(cfg, data) if data else cfg
        return dataclasses.replace(cfg, world=replace(cfg.world, world)) if world else cfg

    def probe(self) -> dict[str, Any]:
        """The probe dataset's settings (``probe: {episodes, seed, fit}``); {} for none."""
        got = {**dict(self.exp.settings.get("probe") or {}),
               **dict(self.overrides.get("probe") or {})}  # fmt: skip
        if not got or int(got.get("episodes", 0)) < 1:
            return {}
        unknown = sorted(set(got) - {"episodes", "seed", "fit"})
        fits = [str(f) for f in got.get("fit", ["own"])]
        if unknown or not set(fits) <= set(PROBE_FITS):
            raise ConfigError(
                f"{self.exp.source}: probe takes episodes, seed and fit ({', '.join(PROBE_FITS)})"
            )
        return {"episodes": int(got["episodes"]), "seed": int(got.get("seed", 1)), "fit": fits}

    def probe_config(self) -> Any:
        """The probe dataset's collection config: held-out test objects, the same world."""
        probe = self.probe()
        cfg = self.collect_config()
        return dataclasses.replace(
            cfg, episodes=probe["episodes"], seed=probe["seed"],
            world=dataclasses.replace(cfg.world, split="test"),
        )  # fmt: skip

    def data_dir(self, cfg: Any = None) -> Path:
        """The dataset of collection config ``cfg`` (default: the train dataset)."""
        got = to_dict(cfg if cfg is not None else self.collect_config())
        got.pop("workers", None)
        got.pop("backend", None)  # how it ran does not change what it holds
        return self.root / "data" / key_of("data", got)

    def configs(self, cell: Cell) -> CellConfigs:
        """Every stage config of ``cell`` and the paths its artifacts live at."""
        from graspsrl.rl.config import rl_config
        from graspsrl.srl.config import srl_config

        layers = self.exp.layers(cell.model, self.scale)
        ccfg = self.collect_config()
        data_dir = self.data_dir()
        data_key = data_dir.name
        srl_cfg = srl_dir = None
        srl_key = cell.model.model
        srl_over = section(layers, "srl")
        probes: tuple[Path, ...] = ()
        if cell.model.model not in BASELINE_MODELS:
            srl_cfg = replace(
                srl_config(self.scale),
                {**srl_over, "model": cell.model.model, "level": cell.level, "seed": cell.seed},
            )
            srl_key = key_of("srl", data_key, to_dict(srl_cfg))
            srl_dir = self.root / "srl" / f"{cell.model.model}-{cell.level}-{srl_key}"
            if self.probe():
                probe_key = self.data_dir(self.probe_config()).name
                probes = tuple(
                    self.root / "probe" / f"{srl_dir.name}-{probe_key}-{fit}.json"
                    for fit in self.probe()["fit"]
                )
        network = str(srl_over.get("network", srl_config(self.scale).network))
        coord_conv = bool(srl_over.get("coord_conv", False)) and cell.model.model == "random"
        rl_cfg = replace(
            rl_config(self.scale),
            {**section(layers, "rl"), "algo": cell.algo, "variant": cell.variant,
             "level": cell.level, "seed": cell.seed},
        )  # fmt: skip
        prefill = self.exp.prefill and cell.variant == "frozen"
        label = cell.id.replace("/", "-").replace(" ", "_")
        # what changes a run beyond its configs; the defaults add nothing to older keys
        extra: dict[str, Any] = {}
        if coord_conv:
            extra["coord_conv"] = True
        if self.exp.rl_backend != "process":
            extra["backend"] = self.exp.rl_backend

        def rl_key(cfg: Any, extends: int | None) -> str:
            more = {**extra, "extends": extends} if extends else extra
            keyed = {
                k: v for k, v in to_dict(cfg).items()
                if k not in UNKEYED_RL and KEYED_WHEN_SET_RL.get(k, object()) != v
            }  # fmt: skip
            parts = ("rl", srl_key, data_key, keyed, network, prefill)
            return key_of(*parts, more) if more else key_of(*parts)

        extends = setting(layers, "extends")
        base_rl = base_dir = None
        if extends:
            if not 0 < int(extends) < rl_cfg.steps:
                raise ConfigError(
                    f"{self.exp.source}: {cell.id}: extends ({extends}) must be below steps "
                    f"({rl_cfg.steps}) at scale {self.scale}"
                )
            base_rl = dataclasses.replace(rl_cfg, steps=int(extends))
            base_key = rl_key(base_rl, None)
            # the same run under another cell's label (round 13 extends round 12's runs)
            found = sorted((self.root / "rl").glob(f"*-{base_key}"))
            base_dir = found[0] if found else self.root / "rl" / f"{label}-{base_key}"
        key = rl_key(rl_cfg, int(extends) if extends else None)
        protocol = Protocol(
            int(setting(layers, "eval_episodes", 100)),
            int(setting(layers, "eval_seed", 7)),
            int(setting(layers, "eval_bin_trials", 1)),
        )
        return CellConfigs(
            collect=ccfg,
            test_world=dataclasses.replace(ccfg.world, split="test"),
            srl=srl_cfg,
            rl=rl_cfg,
            eval_episodes=protocol.episodes,
            eval_seed=protocol.seed,
            data_dir=data_dir,
            srl_dir=srl_dir,
            rl_dir=self.root / "rl" / f"{label}-{key}",
            eval_file=self.root / "eval" / f"{key}-{protocol.tag}.json",
            protocol=protocol,
            network=network,
            coord_conv=coord_conv,
            base_rl=base_rl,
            base_rl_dir=base_dir,
            probe_files=probes,
            curve_episodes=int(setting(layers, "curve_episodes", 0)),
        )

    def protocols(self, cells: list[Cell] | None = None) -> list[Protocol]:
        """The distinct evaluation protocols of the RL cells (each gets its baselines)."""
        cells = cells if cells is not None else self.exp.cells(scale=self.scale)
        out: list[Protocol] = []
        for cell in cells:
            got = self.configs(cell).protocol
            if cell.model.train == "rl" and got not in out:
                out.append(got)
        return out or [Protocol()]

    def baseline_file(self, policy: str, protocol: Protocol | None = None) -> Path:
        """Where ``policy``'s evaluation on the paired bins of ``protocol`` lives."""
        world = to_dict(self.collect_config().world)
        p = protocol if protocol is not None else self.protocols()[0]
        parts: tuple[Any, ...] = ("baseline", world, p.episodes, p.seed)
        if p.bin_trials > 1:
            parts += (p.bin_trials,)
        return self.root / "eval" / f"{policy}-{key_of(*parts)}.json"

    def state(self, cell: Cell) -> str:
        """The last finished stage of ``cell``: ``pending``, ``data``, ``srl``, ``rl``, ``done``."""
        c = self.configs(cell)
        if c.eval_file.is_file():
            return "done"
        if cell.model.train == "srl" and c.srl_dir is not None and done_marker(c.srl_dir):
            return "done" if all(f.is_file() for f in c.probe_files) else "srl"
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
