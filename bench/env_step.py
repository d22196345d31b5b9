"""Cost of one ``ClutterGraspEnv.step`` and ``reset``: today's world against the legacy one.

Runs the same preset twice, side by side in one process: ``new`` (``world_config(preset)``)
and ``legacy`` (``world_config(preset, legacy=True)``: pybullet's default 50 solver iterations
and TinyRenderer, the settings before the world was made faster; ``bench/world_legacy.yaml``).
Both play the scripted policy with the same seeds; the two worlds take turns, a few steps at a
time, so that both see the same load on a shared machine. Prints JSON::

    {"preset", "steps", "rounds",
     "new": {...}, "legacy": {...},
     "speedup": {"step", "step_cpu", "physics", "render", "reset", "build"}}

where each world's entry holds ``renderer, solver_iterations, width, height, objects,
substeps_per_step``, the means per step ``step_ms``, ``physics_ms`` (the substep loops, bin
contact checks included), ``render_ms`` and ``rest_ms`` (IK, motor commands, sensing, info),
``render_floor_ms`` (median of bare renders of the same scene), ``ratio = step_ms /
(render_floor_ms + physics_ms)``, ``reset_ms`` (mean of the between-episode ``reset()``
calls, refills included), ``step_cpu_ms`` (CPU time of the process per step, all its threads:
what a step costs a core, so a renderer that spreads over both cores cannot look cheaper
than it is), ``refill_resets`` (how many of them rebuilt the bin) and
``build_ms`` (mean ``reset(seed=...)``: a fresh scene, 20 objects dropped and settled).
``speedup`` is legacy / new of each mean.

Usage: ``python bench/env_step.py [--preset paper] [--steps 60] [--seed 0] [--builds 2]
[--write-costs]`` (``--write-costs``: the new world's ``step_cpu_ms`` becomes the dry run's
``env_step_s`` of the preset in ``experiments/costs.json``)
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, world_config
from graspsrl.collect.config import WorldConfig
from graspsrl.collect.env import TimedEnv
from graspsrl.experiment.costs import WRITE_COSTS_HELP, bench_command, record_cost

CHUNK = 5
"""Steps one world plays before the other takes its turn."""


class Runner:
    """One world playing the scripted policy, a chunk of steps at a time, with its tallies."""

    def __init__(self, cfg: WorldConfig, seed: int) -> None:
        self.cfg = cfg
        self.env = TimedEnv(config=cfg)
        self.policy = ScriptedPolicy(seed=seed)
        self.step_s = self.physics_s = self.render_s = self.cpu_s = 0.0
        self.steps = 0
        self.reset_s: list[float] = []
        self.refills = 0
        self.obs, self.info = self.env.reset(seed=seed)

    def play(self, steps: int) -> None:
        env = self.env
        for _ in range(steps):
            action = self.policy.act(self.obs, self.info)
            env.physics_s = env.render_s = 0.0
            t, cpu = time.perf_counter(), time.process_time()
            self.obs, _, terminated, truncated, self.info = env.step(action)
            self.step_s += time.perf_counter() - t
            self.cpu_s += time.process_time() - cpu
            self.physics_s += env.physics_s
            self.render_s += env.render_s
            self.steps += 1
            if terminated or truncated:
                t = time.perf_counter()
                self.obs, self.info = env.reset()
                self.reset_s.append(time.perf_counter() - t)
                self.refills += int(self.info["respawned"])

    def builds(self, seeds: list[int]) -> list[float]:
        out = []
        for s in seeds:
            t = time.perf_counter()
            self.obs, self.info = self.env.reset(seed=s)
            out.append(time.perf_counter() - t)
        return out

    def render_floor(self) -> float:
        floor = []
        for _ in range(10):
            t = time.perf_counter()
            ClutterGraspEnv._render(self.env)
            floor.append(time.perf_counter() - t)
        return float(np.median(floor))

    def summary(self, build_s: list[float], floor_s: float) -> dict[str, object]:
        cfg, n = self.cfg, max(self.steps, 1)
        step_ms, physics_ms, render_ms = (
            1e3 * v / n for v in (self.step_s, self.physics_s, self.render_s)
        )
        floor_ms = 1e3 * floor_s
        return {
            "renderer": cfg.renderer,
            "solver_iterations": cfg.solver_iterations,
            "width": cfg.width,
            "height": cfg.height,
            "objects": cfg.num_objects,
            "substeps_per_step": cfg.move_substeps + cfg.grip_substeps,
            "steps": self.steps,
            "step_ms": round(step_ms, 2),
            "step_cpu_ms": round(1e3 * self.cpu_s / n, 2),
            "physics_ms": round(physics_ms, 2),
            "render_ms": round(render_ms, 2),
            "rest_ms": round(step_ms - physics_ms - render_ms, 2),
            "render_floor_ms": round(floor_ms, 2),
            "ratio": round(step_ms / (floor_ms + physics_ms), 3),
            "resets": len(self.reset_s),
            "refill_resets": self.refills,
            "reset_ms": round(1e3 * float(np.mean(self.reset_s)), 2) if self.reset_s else None,
            "build_ms": round(1e3 * float(np.mean(build_s)), 2) if build_s else None,
        }


def measure(preset: str, steps: int, seed: int, builds: int = 2) -> dict[str, object]:
    runners = {
        "new": Runner(world_config(preset), seed),
        "legacy": Runner(world_config(preset, legacy=True), seed),
    }
    rounds = 0
    while min(r.steps for r in runners.values()) < steps:
        for r in runners.values():
            r.play(min(CHUNK, steps - r.steps))
        rounds += 1
    build_seeds = [seed + 1000 + k for k in range(builds)]
    build_s: dict[str, list[float]] = {k: [] for k in runners}
    for s in build_seeds:  # interleaved too
        for k, r in runners.items():
            build_s[k] += r.builds([s])
    out: dict[str, object] = {"preset": preset, "steps": steps, "rounds": rounds}
    for k, r in runners.items():
        out[k] = r.summary(build_s[k], r.render_floor())
        r.env.close()
    new, old = out["new"], out["legacy"]
    assert isinstance(new, dict) and isinstance(old, dict)

    def ratio(key: str) -> float | None:
        a, b = old.get(key), new.get(key)
        return round(float(a) / float(b), 3) if a and b else None

    out["speedup"] = {
        "step": ratio("step_ms"),
        "step_cpu": ratio("step_cpu_ms"),
        "physics": ratio("physics_ms"),
        "render": ratio("render_ms"),
        "reset": ratio("reset_ms"),
        "build": ratio("build_ms"),
    }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description="Cost of one ClutterGraspEnv step: new vs legacy.")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--builds", type=int, default=2, help="timed reset(seed=...) per world")
    parser.add_argument("--write-costs", action="store_true", help=WRITE_COSTS_HELP)
    args = parser.parse_args()
    out = measure(args.preset, args.steps, args.seed, args.builds)
    if args.write_costs:
        new = out["new"]
        assert isinstance(new, dict)
        record_cost(
            "env_step_s", args.preset, float(new["step_cpu_ms"]) / 1e3, unit="s/step",
            command=bench_command(), world=world_config(args.preset).world_version,
            note="CPU time of one step (physics and render), today's world",
        )  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
