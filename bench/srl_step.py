"""SRL step cost: a plain torch loop against ``graspsrl.srl.train``, same model and batch.

    python bench/srl_step.py [--data DATASET] [--networks tiny,cpu] [--model fm_ae]
                             [--batch-size 32] [--steps 8] [--threads N] [--workers W]
                             [--in-memory] [--rounds 1] [--write-costs]

Prints one JSON object. For each network preset: samples/s of a plain loop (the same model
built by ``graspsrl.srl.train.init_model``, Adam, one fixed real batch of the level already
scaled to float and held in RAM, ``loss → zero_grad → backward → step``, nothing else) and
of ``graspsrl.srl.train`` with the ``cpu`` preset's loader settings (``--workers``,
``--in-memory`` override them), their ``ratio`` (train / plain; 1.0 means the trainer adds
nothing), and the torch thread count both sides ran with (``train_threads``: the config's
``threads``, by default the usable cores minus the loader workers). Both are timed in this one
process, alternately (``--rounds`` pairs), over steady-state steps only: the first
``--warmup`` steps of each side, the trainer's start-up and its final validation and
checkpoint are excluded. Without ``--data`` a tiny dataset is collected and preprocessed
into a temporary folder first (see ``bench/srl.py``). ``--write-costs``: each network's
trainer rate becomes the dry run's ``srl_samples_per_s`` in ``experiments/costs.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from graspsrl.experiment.costs import WRITE_COSTS_HELP, bench_command, record_cost
from graspsrl.srl import srl_config, train
from graspsrl.srl.config import SRLConfig
from graspsrl.srl.data import evenly_spaced, load_all, open_source
from graspsrl.srl.models import uses_transitions
from graspsrl.srl.train import (
    Progress,
    init_model,
    input_channels,
    level_dataset,
    train_threads,
)


def bench_config(args: argparse.Namespace, network: str) -> SRLConfig:
    """The ``cpu`` preset with ``network``'s nets; validation and checkpoint only at the end."""
    base = srl_config("cpu")
    overrides: dict[str, Any] = {
        "network": network,
        "model": args.model,
        "level": args.level,
        "steps": args.steps,
        "log_every": args.steps,
        "eval_every": args.steps,
        "checkpoint_every": args.steps,
        "val_batches": 1,
        "grid_samples": 1,
        "device": "cpu",
    }
    if args.batch_size:
        overrides["batch_size"] = args.batch_size
    if args.workers is not None:
        overrides["num_workers"] = args.workers
    if args.in_memory:
        overrides["in_memory"], overrides["num_workers"] = True, 0
    if args.threads is not None:
        overrides["threads"] = args.threads
    return dataclasses.replace(base, **overrides)


def plain_rate(cfg: SRLConfig, data: str, warmup: int) -> float:
    """Samples/s of the bare optimisation loop on one fixed batch (float, in RAM)."""
    ds = open_source(data)
    kind = "transitions" if uses_transitions(cfg.model) else "frames"
    episodes = sorted(int(e.index) for e in ds.episodes)
    dataset = level_dataset(ds, cfg.level, kind, episodes)
    batch = next(
        load_all(dataset, evenly_spaced(len(dataset), cfg.batch_size), cfg.batch_size)  # type: ignore[arg-type]
    )
    torch.set_num_threads(train_threads(cfg))  # what train uses
    model = init_model(cfg, input_channels(dataset))
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    model.train()
    gen = torch.Generator().manual_seed(0)
    stamps = []
    for _ in range(cfg.steps):
        loss = model.loss(batch, gen).loss
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        stamps.append(time.perf_counter())
    n = cfg.steps - warmup
    return n * cfg.batch_size / (stamps[-1] - stamps[warmup - 1])


def train_rate(cfg: SRLConfig, data: str, out: Path, warmup: int) -> float:
    """Samples/s of ``train`` between the end of step ``warmup`` and the end of the last-but-one
    step (the last one carries the final validation and checkpoint)."""
    stamps: dict[int, float] = {}

    def tick(p: Progress) -> None:
        stamps[p.step] = time.perf_counter()

    train(cfg, data, out, callback=tick)
    last = cfg.steps - 1
    return (last - warmup) * cfg.batch_size / (stamps[last] - stamps[warmup])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="a preprocessed dataset (default: collect a tiny one)")
    ap.add_argument("--networks", default="tiny,cpu")
    ap.add_argument("--model", default="fm_ae")
    ap.add_argument("--level", default="L3")
    ap.add_argument("--batch-size", type=int, default=None, help="default: the cpu preset's")
    ap.add_argument("--steps", type=int, default=8, help="steps per timed run (>= warmup + 3)")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1, help="alternating plain/train pairs")
    ap.add_argument("--threads", type=int, default=None, help="SRLConfig.threads")
    ap.add_argument("--workers", type=int, default=None, help="default: the cpu preset's")
    ap.add_argument("--in-memory", action="store_true", help="train from RAM, no workers")
    ap.add_argument("--write-costs", action="store_true", help=WRITE_COSTS_HELP)
    args = ap.parse_args()
    if args.steps < args.warmup + 3:
        ap.error("--steps must be at least --warmup + 3")
    default_threads = torch.get_num_threads()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.data:
            data = args.data
        else:
            from bench.srl import make_tiny_dataset  # noqa: PLC0415

            data = make_tiny_dataset(root)
        results: dict[str, Any] = {"data": data, "model": args.model, "level": args.level}
        runs = []
        for network in args.networks.split(","):
            cfg = bench_config(args, network)
            plain, trained = [], []
            for r in range(args.rounds):
                plain.append(plain_rate(cfg, data, args.warmup))
                trained.append(train_rate(cfg, data, root / f"{network}-{r}", args.warmup))
            p, t = statistics.median(plain), statistics.median(trained)
            runs.append(
                {
                    "network": network,
                    "batch_size": cfg.batch_size,
                    "num_workers": cfg.num_workers,
                    "in_memory": cfg.in_memory,
                    "threads": train_threads(cfg),
                    "torch_default_threads": default_threads,
                    "plain_samples_per_s": round(p, 2),
                    "train_samples_per_s": round(t, 2),
                    "ratio": round(t / p, 3),
                    "plain_rounds": [round(v, 2) for v in plain],
                    "train_rounds": [round(v, 2) for v in trained],
                }
            )
        results["runs"] = runs
    if args.write_costs:
        for run in runs:
            note = (
                f"{args.model} {args.level}, batch {run['batch_size']}, {run['threads']} thread(s)"
            )
            record_cost("srl_samples_per_s", run["network"], run["train_samples_per_s"],
                        unit="samples/s", command=bench_command(), note=note)  # fmt: skip
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
