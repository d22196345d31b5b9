"""The cost of deterministic rendering: a seeded reset and a step with each renderer at 360².

``egl`` builds each seeded bin on a fresh pybullet client (the EGL plugin keeps state across
``resetSimulation``, so a third seeded reset in one client rendered differently; a fresh client
is byte-identical), ``egl-shared`` is the old way (one client, not deterministic), ``tiny`` is
TinyRenderer (deterministic in one client). The three take turns on the same seeds, so all see
the same load on a shared machine. Prints JSON::

    {"preset", "bins", "steps_per_bin", "objects",
     "egl": {"reset_ms", "step_ms"}, "egl-shared": {...}, "tiny": {...},
     "ratio": {"reset_egl_vs_shared", "step_egl_vs_tiny", "episode_egl_vs_tiny"}}

where ``episode`` is one seeded reset and ``steps_per_bin`` steps (the paired evaluation's unit).

Usage: ``python bench/world_speed.py [--bins 6] [--steps 7] [--preset cpu]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from graspsrl.collect import ClutterGraspEnv, world_config
from graspsrl.collect.policies import bin_seed, make_policy


class _SharedClientEnv(ClutterGraspEnv):
    """The old EGL way: every build in one client (``resetSimulation`` only)."""

    def _build(self, fresh_client: bool = False) -> None:
        super()._build(fresh_client=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bins", type=int, default=6)
    ap.add_argument("--steps", type=int, default=7)
    ap.add_argument("--preset", default="cpu")
    args = ap.parse_args()
    base = world_config(args.preset)
    envs = {
        "egl": ClutterGraspEnv(config=dataclasses.replace(base, renderer="egl")),
        "egl-shared": _SharedClientEnv(config=dataclasses.replace(base, renderer="egl")),
        "tiny": ClutterGraspEnv(config=dataclasses.replace(base, renderer="tiny")),
    }
    times: dict[str, dict[str, list[float]]] = {k: {"reset": [], "step": []} for k in envs}
    try:
        for k in range(args.bins):
            for name, env in envs.items():
                t0 = time.perf_counter()
                obs, info = env.reset(seed=bin_seed(7, k))
                times[name]["reset"].append(time.perf_counter() - t0)
                agent = make_policy("scripted", env, k)
                for _ in range(args.steps):
                    t0 = time.perf_counter()
                    obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
                    times[name]["step"].append(time.perf_counter() - t0)
                    if terminated or truncated:
                        break
    finally:
        for env in envs.values():
            env.close()
    mean = {
        n: {f"{k}_ms": 1000 * float(np.mean(v)) for k, v in t.items()} for n, t in times.items()
    }
    ep = {n: m["reset_ms"] + args.steps * m["step_ms"] for n, m in mean.items()}
    print(json.dumps({
        "preset": args.preset, "bins": args.bins, "steps_per_bin": args.steps,
        "objects": base.num_objects, **mean,
        "ratio": {
            "reset_egl_vs_shared": mean["egl"]["reset_ms"] / mean["egl-shared"]["reset_ms"],
            "step_egl_vs_tiny": mean["egl"]["step_ms"] / mean["tiny"]["step_ms"],
            "episode_egl_vs_tiny": ep["egl"] / ep["tiny"],
        },
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
