"""SRL training throughput: the Zarr dataset through the reader vs in-memory tensors.

    python bench/srl.py [--data DATASET] [--presets tiny,cpu] [--models beta_vae,fm_ae]
                        [--workers 1] [--steps 12] [--threads 1]

Prints one JSON object: for each (preset, model), training samples/s of ``graspsrl.srl.train``
streaming the level from the store (``num_workers`` DataLoader workers) and the same run
with the level loaded into RAM first (``in_memory``, no workers), and their ``ratio``
(streaming / in-memory; the target is >= 0.9). Rates come from the run's own train rows
after the first logging interval (so worker start-up and warm-up are excluded) and
cover optimisation only, not validation or checkpoints. Both sides use the same number
of torch threads. Without ``--data`` a tiny dataset is collected and preprocessed into a
temporary folder first.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from graspsrl.srl import srl_config, train


def make_tiny_dataset(root: Path) -> str:
    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    path = root / "data"
    collect(collect_config("tiny"), path)
    preprocess(PreprocessConfig(workers=1), path)
    return str(path)


def rate(data: str, out: Path, preset: str, model: str, steps: int, **overrides: Any) -> float:
    """Mean training samples/s over the train rows after the first one."""
    log_every = max(1, steps // 3)
    cfg = dataclasses.replace(
        srl_config(preset),
        model=model,
        steps=steps,
        log_every=log_every,
        eval_every=steps,
        checkpoint_every=steps,
        val_batches=1,
        grid_samples=1,
        device="cpu",
        **overrides,
    )
    train(cfg, data, out)
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    rates = [r["samples_per_s"] for r in rows if r["split"] == "train"][1:]
    return sum(rates) / len(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="a preprocessed dataset (default: collect a tiny one)")
    ap.add_argument("--presets", default="tiny,cpu")
    ap.add_argument("--models", default="beta_vae,fm_ae")
    ap.add_argument("--level", default="L3")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--batch-size", type=int, default=None, help="default: the preset's")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        data = args.data or make_tiny_dataset(root)
        made = None if args.data else round(time.perf_counter() - t0, 1)
        results: dict[str, Any] = {
            "data": data,
            "dataset_build_s": made,
            "level": args.level,
            "threads": args.threads,
            "workers": args.workers,
            "steps": args.steps,
            "runs": [],
        }
        for preset in args.presets.split(","):
            for model in args.models.split(","):
                extra: dict[str, Any] = {"level": args.level}
                if args.batch_size:
                    extra["batch_size"] = args.batch_size
                name = f"{preset}-{model}"
                mem = rate(
                    data,
                    root / f"{name}-mem",
                    preset,
                    model,
                    args.steps,
                    in_memory=True,
                    num_workers=0,
                    **extra,
                )
                zarr = rate(
                    data,
                    root / f"{name}-zarr",
                    preset,
                    model,
                    args.steps,
                    in_memory=False,
                    num_workers=args.workers,
                    **extra,
                )
                results["runs"].append(
                    {
                        "preset": preset,
                        "model": model,
                        "batch_size": args.batch_size or srl_config(preset).batch_size,
                        "memory_samples_per_s": round(mem, 2),
                        "zarr_samples_per_s": round(zarr, 2),
                        "ratio": round(zarr / mem, 3),
                    }
                )
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
