"""Steps/s of ``gymnasium.make_vec(..., vectorization_mode="async")`` with K sub-envs vs one.

Each sub-env is one process with its own pybullet client; actions are random. Prints JSON::

    {"env_id", "preset", "steps", "runs": {"1": {"env_steps_per_s"}, "2": {...}},
     "ratio_2_vs_1"}

``env_steps_per_s`` counts the steps of all sub-envs (K per vector step), resets excluded
from nothing: autoreset happens inside the timed loop, as in training.

Usage: ``python bench/vector_env.py [--env graspsrl/ClutterGraspTruth-v0] [--preset tiny]
[--steps 60] [--envs 1,2]``
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium

import graspsrl  # noqa: F401 - registers the ids


def measure(env_id: str, preset: str, num_envs: int, steps: int) -> float:
    envs = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="async", preset=preset)
    try:
        envs.reset(seed=0)
        envs.action_space.seed(0)
        envs.step(envs.action_space.sample())  # warm up the workers
        t0 = time.perf_counter()
        for _ in range(steps):
            envs.step(envs.action_space.sample())
        return num_envs * steps / (time.perf_counter() - t0)
    finally:
        envs.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="graspsrl/ClutterGraspTruth-v0")
    parser.add_argument("--preset", default="tiny")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--envs", default="1,2")
    args = parser.parse_args()
    runs = {}
    for k in (int(x) for x in args.envs.split(",")):
        runs[str(k)] = {"env_steps_per_s": round(measure(args.env, args.preset, k, args.steps), 3)}
    out = {"env_id": args.env, "preset": args.preset, "steps": args.steps, "runs": runs}
    if "1" in runs and "2" in runs:
        out["ratio_2_vs_1"] = round(runs["2"]["env_steps_per_s"] / runs["1"]["env_steps_per_s"], 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
