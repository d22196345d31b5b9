"""``run_pipeline``: every stage end to end, each artifact under one directory.

```
DIR/
├── data/        the collected dataset (train objects), levels materialized
├── srl/         the SRL run (frozen encoder)
├── rl/          the RL run; rl/episodes = its recorded evaluation episodes (test objects)
├── rl_random/   the same RL on an untrained encoder (the reference the learned one must beat)
├── lerobot/     rl/episodes exported with lerobot
└── summary.json each stage's figures, the resolved configs, versions
```

Every stage goes through its public library function (``collect``, ``preprocess``,
``srl.train``, ``rl.train``, ``rl.evaluate``, ``export_lerobot``) with the preset's configs.
``resume=True`` continues an interrupted pipeline: each stage resumes or is skipped when its
artifact is complete.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspsrl.config import check_preset, require, to_dict
from graspsrl.errors import ConfigError
from graspsrl.versions import package_versions

STAGES = ("collect", "preprocess", "srl", "rl", "random", "eval", "export")

STAGE_SECTIONS = ("collect", "srl", "rl")
"""The stage configs a pipeline's ``overrides`` (``--config FILE``) may set, over the preset's
(``collect_config``, ``srl_config``, ``rl_config``): keys of those dataclasses, sections
(``collect: {world: {...}}``) merged as a file's keys are."""

MAIN_JOB: dict[str, dict[str, Any]] = {
    # ≤ 30 min on 2 cores, and an actor that learns (docs/results.md, "The main job"): 300
    # scripted episodes; 1,000 FM+AE steps; D4PG from the dataset's replay with an unfiltered
    # behaviour-cloning term (λ 10), 4 updates per online transition, 3,000 updates, one robot;
    # 100 paired test bins for each of the four policies.
    "tiny": {
        "collect": {"episodes": 300},
        "srl": {"steps": 1000, "batch_size": 16, "in_memory": True, "threads": 1},
        "rl": {
            "robots": 1,
            "steps": 3000,
            "warmup": 1000,
            "updates_per_transition": 4.0,
            "batch_size": 128,
            "actor_hidden": (256, 256),
            "critic_hidden": (256, 256),
            "batch_norm": False,
            "bc_weight": 10.0,
            "bc_filter": False,
            "scripted_horizon": 1500,
            "eval_trials": 0,
            "replay_capacity": 100_000,
            "learner_threads": 1,
            "checkpoint_every": 1000,
            "log_every": 250,
        },
        "eval_episodes": 100,
    },
    "cpu": {"eval_episodes": 100},
    "paper": {"eval_episodes": 100},
}
"""The main job's own budget at each preset: its stage sections over the stage presets (which
stay the smoke tests' and every other command's), and its test episodes. Then the file's
``overrides``, then the flags."""


@dataclass(frozen=True)
class PipelineConfig:
    """What ``graspsrl pipeline`` runs; each stage's own config comes from ``preset``."""

    preset: str = "tiny"
    """Preset of every stage (tiny, cpu, paper)."""
    model: str = "fm_ae"
    """SRL model (the paper's best: fm_ae)."""
    level: str = "L3"
    """Level of disentanglement the SRL model and the RL robots read."""
    algo: str = "d4pg"
    """RL algorithm: d4pg or ddpg."""
    episodes: int | None = None
    """Collected episodes (None: the preset's)."""
    srl_steps: int | None = None
    """SRL optimizer steps (None: the preset's)."""
    rl_steps: int | None = None
    """RL learner updates (None: the preset's)."""
    eval_episodes: int | None = None
    """Test episodes of the final evaluation (recorded and exported; None: the main job's
    :data:`MAIN_JOB` budget)."""
    workers: int = 2
    """Collection/preprocessing worker processes."""
    seed: int = 0
    """Seed of every stage."""
    overrides: dict[str, Any] = field(default_factory=dict)
    """Stage settings over the main job's budget (``--config FILE``): ``{"collect": {...},
    "srl": {...}, "rl": {...}}`` (:data:`STAGE_SECTIONS`)."""
    random_encoder: bool = True
    """Also train the same RL on an untrained encoder of the same network and level
    (``rl train --encoder random``, the S-RL Toolbox's reference) and evaluate it on the same
    test bins: the learned actor's success is read against it, paired bin by bin."""

    def __post_init__(self) -> None:
        check_preset(self.preset)
        require(self.level in ("L0", "L1", "L2", "L3"), f"unknown level {self.level!r}")
        require(self.algo in ("d4pg", "ddpg"), f"algo must be d4pg or ddpg, got {self.algo!r}")
        require(self.eval_episodes is None or self.eval_episodes >= 1, "eval_episodes must be >= 1")
        require(self.workers >= 1, "workers must be >= 1")
        for name in ("episodes", "srl_steps", "rl_steps"):
            v = getattr(self, name)
            require(v is None or v >= 1, f"{name} must be >= 1, got {v}")
        for key, value in self.overrides.items():
            require(
                key in STAGE_SECTIONS,
                f"unknown pipeline config section {key!r}; known: {', '.join(STAGE_SECTIONS)}",
            )
            require(isinstance(value, dict), f"pipeline config section {key!r} must be a mapping")

    def stage(self, name: str, preset_config: Any) -> Any:
        """``preset_config`` (the stage's preset dataclass) with the main job's budget and then
        :attr:`overrides`' section ``name`` applied (unknown keys: one-line ConfigErrors)."""
        from graspsrl.config import replace

        cfg = replace(preset_config, MAIN_JOB[self.preset].get(name, {}), prefix=f"{name}.")
        return replace(cfg, self.overrides.get(name, {}), prefix=f"{name}.")

    @property
    def test_episodes(self) -> int:
        """Test episodes of the final evaluation: ``eval_episodes``, else the main job's."""
        return int(self.eval_episodes or MAIN_JOB[self.preset]["eval_episodes"])


StageCallback = Callable[[str, str, float | None], None]
"""``on_stage(stage, event, fraction)``: event is "start", "progress" or "done"."""


def run_pipeline(
    cfg: PipelineConfig,
    out: str | Path,
    *,
    resume: bool = False,
    on_stage: StageCallback | None = None,
) -> dict[str, Any]:
    """Run collect → preprocess → srl train → rl train (and on a random encoder) → rl eval →
    export lerobot into ``out``."""
    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.export_lerobot import LeRobotExportConfig, export_lerobot
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
    from graspsrl.rl import new_run, rl_config
    from graspsrl.rl import train as rl_train
    from graspsrl.srl.config import srl_config
    from graspsrl.srl.train import train as srl_train

    root = Path(out)
    if root.exists() and any(root.iterdir()) and not resume:
        raise ConfigError(f"{root} already exists; pass --resume to continue it")
    root.mkdir(parents=True, exist_ok=True)
    say: StageCallback = on_stage or (lambda stage, event, fraction: None)
    summary: dict[str, Any] = {"config": to_dict(cfg), "versions": package_versions()}
    times: dict[str, float] = {}

    def stage(name: str) -> Callable[[float | None], None]:
        say(name, "start", 0.0)
        times[name] = time.perf_counter()
        return lambda fraction: say(name, "progress", fraction)

    def done(name: str, **figures: Any) -> None:
        figures["seconds"] = round(time.perf_counter() - times[name], 2)
        summary[name] = figures
        say(name, "done", 1.0)

    # collect
    data = root / "data"
    ccfg = cfg.stage("collect", collect_config(cfg.preset))
    ccfg = dataclasses.replace(
        ccfg, episodes=cfg.episodes or ccfg.episodes, workers=cfg.workers, seed=cfg.seed
    )
    tick = stage("collect")
    count = {"n": 0}

    def on_episode(msg: dict) -> None:
        count["n"] += 1
        tick(count["n"] / ccfg.episodes)

    res = collect(ccfg, data, resume=data.exists(), on_episode=on_episode)
    done("collect", episodes=res.episodes, success_rate=_success_rate(data))

    # preprocess
    tick = stage("preprocess")
    pre = preprocess(
        PreprocessConfig(levels=(cfg.level,), workers=cfg.workers),
        data,
        on_block=lambda d, t: tick(d / t if t else 1.0),
    )
    done("preprocess", level=cfg.level, frames=pre.frames)

    # srl train
    scfg = cfg.stage("srl", srl_config(cfg.preset))
    scfg = dataclasses.replace(
        scfg, model=cfg.model, level=cfg.level, steps=cfg.srl_steps or scfg.steps, seed=cfg.seed
    )
    tick = stage("srl")
    srl_run = root / "srl"
    sres = srl_train(
        scfg, data, srl_run, resume=srl_run.exists(), callback=lambda p: tick(p.step / p.steps)
    )
    done("srl", model=cfg.model, steps=sres.step, val=sres.val)

    # rl train
    rcfg = cfg.stage("rl", rl_config(cfg.preset))
    rcfg = dataclasses.replace(
        rcfg, algo=cfg.algo, level=cfg.level, steps=cfg.rl_steps or rcfg.steps, seed=cfg.seed
    )
    tick = stage("rl")
    rl_run = root / "rl"
    run = new_run(rcfg, srl_run, world=ccfg.world, prefill=data)
    rres = rl_train(
        run,
        rl_run,
        resume=(rl_run / "config.json").exists(),
        callback=lambda p: tick(p.step / max(p.total, 1)),
    )
    done(
        "rl",
        algo=cfg.algo,
        steps=rres.steps,
        episodes=rres.episodes,
        mean_success_rate=rres.mean_success_rate,
    )

    # the reference: the same RL, the same prefill, on an untrained encoder
    random_run = root / "rl_random"
    if cfg.random_encoder:
        tick = stage("random")
        rrun = new_run(rcfg, "random", world=ccfg.world, prefill=data, network=scfg.network)
        rres = rl_train(
            rrun,
            random_run,
            resume=(random_run / "config.json").exists(),
            callback=lambda p: tick(p.step / max(p.total, 1)),
        )
        done("random", steps=rres.steps, episodes=rres.episodes)

    # rl eval (recorded into rl/episodes), the random encoder's actor (rl_random/episodes)
    # and the scripted baselines, on the same test bins: episode k of each policy starts from
    # the same seeded test bin. The evaluations are independent: cfg.workers processes play
    # them side by side.
    tick = stage("eval")
    n = cfg.test_episodes
    jobs = [("actor", str(rl_run), "actor", True)]
    if cfg.random_encoder:
        jobs.append(("random", str(random_run), "actor", True))
    jobs += [(p, str(rl_run), p, False) for p in ("scripted", "scripted-clean")]
    results = _evaluate_all(jobs, n, cfg.seed, cfg.workers, tick)
    reference: dict[str, Any] = {}
    if cfg.random_encoder:
        from graspsrl.rl.use.compare import compare

        paired = compare([str(rl_run / "episodes")], [str(random_run / "episodes")])
        reference = {
            "random": results["random"],
            "learned_minus_random": {
                k: paired[k]
                for k in ("bins", "difference", "difference_ci95", "discordant")
                if k in paired
            },
            # the two actors' 95 % intervals do not overlap: the learned one's lies above
            "apart": results["actor"]["ci95"][0] > results["random"]["ci95"][1],
        }
    done(
        "eval",
        actor=results["actor"],
        **reference,
        scripted=results["scripted"],
        scripted_clean=results["scripted-clean"],
    )

    # export lerobot
    tick = stage("export")
    export_dir = root / "lerobot"
    if export_dir.exists():
        import shutil

        shutil.rmtree(export_dir)  # the recording was just replaced: export it anew
    ex = export_lerobot(
        LeRobotExportConfig(), rl_run, export_dir, on_episode=lambda d, t: tick(d / t)
    )
    done("export", repo_id=ex.repo_id, episodes=ex.episodes, frames=ex.frames)

    (root / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


Job = tuple[str, str, str, bool]
"""An evaluation of the final test: (name, RL run, policy, record)."""


def _evaluate_one(job: Job, episodes: int, seed: int) -> dict[str, Any]:
    """One evaluation's JSON (:meth:`graspsrl.rl.use.evaluate.EvalResult.to_json`), on one
    torch thread (a worker process of :func:`_evaluate_all` is one core)."""
    import torch

    from graspsrl.rl.use.evaluate import evaluate

    torch.set_num_threads(1)
    _, run, policy, record = job
    return evaluate(run, episodes=episodes, policy=policy, seed=seed, record=record).to_json()


def _evaluate_all(
    jobs: list[Job], episodes: int, seed: int, workers: int, tick: Callable[[float | None], None]
) -> dict[str, dict[str, Any]]:
    """Every job's JSON by name: in this process when ``workers`` is 1, else in up to
    ``workers`` spawned processes side by side (a job's failure is raised here)."""
    if workers <= 1 or len(jobs) == 1:
        out = {}
        for k, job in enumerate(jobs):
            out[job[0]] = _evaluate_one(job, episodes, seed)
            tick((k + 1) / len(jobs))
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    out = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
        futures = {pool.submit(_evaluate_one, job, episodes, seed): job[0] for job in jobs}
        for k, future in enumerate(as_completed(futures)):
            out[futures[future]] = future.result()
            tick((k + 1) / len(jobs))
    return out


def _success_rate(data: Path) -> float:
    from graspsrl.datasets import open_dataset

    eps = open_dataset(data).episodes
    return sum(e.success for e in eps) / len(eps) if eps else 0.0
