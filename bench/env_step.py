"""Cost of one ``ClutterGraspEnv.step``: physics substeps, the render and the rest.

Plays the scripted policy (resets are not timed) and prints JSON::

    {"preset", "renderer", "width", "height", "objects", "steps", "substeps_per_step",
     "step_ms", "physics_ms", "render_ms", "rest_ms", "render_floor_ms", "ratio"}

``physics_ms`` and ``render_ms`` are measured inside the step (means per step);
``render_floor_ms`` is the median of bare renders of the same scene;
``ratio = step_ms / (render_floor_ms + physics_ms)`` is what a step costs over the floor of
one render plus the same substeps (target <= 1.15).

Usage: ``python bench/env_step.py [--preset paper] [--steps 60] [--seed 0]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, world_config


class TimedEnv(ClutterGraspEnv):
    """The env with stopwatches around its substep loop and its render [s, accumulated]."""

    physics_s = 0.0
    render_s = 0.0

    def _substeps(self, n: int) -> bool:
        t = time.perf_counter()
        touched = super()._substeps(n)
        self.physics_s += time.perf_counter() - t
        return touched

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        t = time.perf_counter()
        out = super()._render()
        self.render_s += time.perf_counter() - t
        return out


def measure(preset: str, steps: int, seed: int) -> dict[str, object]:
    cfg = world_config(preset)
    env = TimedEnv(config=cfg)
    policy = ScriptedPolicy(seed=seed)
    obs, info = env.reset(seed=seed)
    step_s = physics_s = render_s = 0.0
    for _ in range(steps):
        action = policy.act(obs, info)
        env.physics_s = env.render_s = 0.0
        t = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        step_s += time.perf_counter() - t
        physics_s += env.physics_s
        render_s += env.render_s
        if terminated or truncated:
            obs, info = env.reset()
    floor = []
    for _ in range(10):
        t = time.perf_counter()
        ClutterGraspEnv._render(env)
        floor.append(time.perf_counter() - t)
    env.close()
    step_ms, physics_ms, render_ms = (1e3 * v / steps for v in (step_s, physics_s, render_s))
    render_floor_ms = 1e3 * float(np.median(floor))
    return {
        "preset": preset,
        "renderer": cfg.renderer,
        "width": cfg.width,
        "height": cfg.height,
        "objects": cfg.num_objects,
        "steps": steps,
        "substeps_per_step": cfg.move_substeps + cfg.grip_substeps,
        "step_ms": round(step_ms, 2),
        "physics_ms": round(physics_ms, 2),
        "render_ms": round(render_ms, 2),
        "rest_ms": round(step_ms - physics_ms - render_ms, 2),
        "render_floor_ms": round(render_floor_ms, 2),
        "ratio": round(step_ms / (render_floor_ms + physics_ms), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description="Cost of one ClutterGraspEnv step.")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(measure(args.preset, args.steps, args.seed)))


if __name__ == "__main__":
    main()
