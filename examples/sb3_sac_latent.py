"""SB3's SAC on the paper's observation: a frozen SRL encoder's latent (``ClutterGraspLatent-v0``).

    python examples/sb3_sac_latent.py --run runs/demo/srl --steps 3000 --out runs/sac_latent

``--run`` is any SRL run (``graspsrl srl train``, e.g. the one ``graspsrl pipeline`` writes at
``OUT/srl``); the world is that run's level, rendered by the preset's world (``--preset``).
SB3 reads the Dict observation (``latent`` (256,) float32, ``state`` (2,)) with its
``MultiInputPolicy``. Episode returns go to ``OUT/monitor.csv`` (SB3's Monitor) and the model
to ``OUT/sac.zip``. Install the extra first: ``pip install -e ".[examples]"``.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import gymnasium
import torch

import graspsrl  # noqa: F401 - registers graspsrl/ClutterGraspLatent-v0


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="SRL run directory (the frozen encoder)")
    parser.add_argument("--steps", type=int, default=3000, help="environment steps")
    parser.add_argument("--preset", default="tiny", help="world preset: tiny, cpu or paper")
    parser.add_argument("--out", default="runs/sac_latent", help="output directory")
    parser.add_argument("--learning-starts", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from stable_baselines3 import SAC
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = gymnasium.make("graspsrl/ClutterGraspLatent-v0", run=args.run, preset=args.preset)
    env = Monitor(env, str(out / "monitor.csv"))
    model = SAC(
        "MultiInputPolicy",
        env,
        learning_starts=min(args.learning_starts, args.steps),
        batch_size=64,
        buffer_size=max(args.steps, 1000),
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=args.steps)
    model.save(out / "sac.zip")
    env.close()
    with (out / "monitor.csv").open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    returns = [float(r["r"]) for r in rows]
    summary = {
        "episodes": float(len(returns)),
        "mean_return": sum(returns) / len(returns) if returns else math.nan,
        "successes": float(sum(r > 0 for r in returns)),
    }
    print(summary)
    return summary


if __name__ == "__main__":
    main()
