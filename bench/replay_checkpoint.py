"""Replay checkpoint seconds against the replay's size: the single file vs segments.

For each size N (latent replay, 256-d latents: ~2.1 KB per transition) the replay is
filled with N transitions and then, per mode:

- ``single_s``: :meth:`RingReplay.save` — every filled row into one safetensors file (what
  each checkpoint wrote before segments);
- ``segments_first_s``: :meth:`RingReplay.save_segments` into an empty directory (a run's
  first checkpoint, or the first after resuming an old single-file checkpoint);
- ``segments_next_s``: ``--new`` transitions later (the ``cpu`` preset's checkpoint
  interval: 2000 updates at 1 update per transition), the next checkpoint with the
  previous one as ``previous`` — what every later checkpoint costs.

Each time is the best of ``--repeat``. The image replay's figure is extrapolated from the
bytes written (L3: 393 KB per transition). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from graspsrl.rl.agent.replay import Replay

IMAGE_L3_BYTES = 12 * 128 * 128 * 2 + 48


def _fill(replay: Replay, start: int, n: int, rng: np.random.Generator) -> None:
    d = replay._fields["latent"][0][0]
    for lo in range(start, start + n, 10_000):
        m = min(10_000, start + n - lo)
        replay.extend(
            {
                "latent": rng.standard_normal((m, d), dtype=np.float32),
                "state": rng.random((m, 2), dtype=np.float32),
                "action": rng.random((m, 6), dtype=np.float32),
                "reward": np.full(m, -0.05, np.float32),
                "discount": np.ones(m, np.float32),
                "next_latent": rng.standard_normal((m, d), dtype=np.float32),
                "next_state": rng.random((m, 2), dtype=np.float32),
            }
        )


def _best(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(size: int, new: int, repeat: int, root: Path) -> dict[str, float | int]:
    rng = np.random.default_rng(size)
    replay = Replay(1_000_000, latent_dim=256, seed=0)
    _fill(replay, 0, size, rng)
    single = _best(lambda: replay.save(root / "replay.safetensors"), repeat)

    def first() -> None:
        shutil.rmtree(root / "a", ignore_errors=True)
        replay._saved_index = None  # nothing to link from
        replay._dirty.clear()
        replay.save_segments(root / "a")

    segments_first = _best(first, repeat)
    times, written = [], 0
    for i in range(repeat):  # each repeat: `new` more transitions, then the next checkpoint
        _fill(replay, size + i * new, new, rng)
        prev, cur = root / f"c{i}", root / f"c{i + 1}"
        if i == 0:
            shutil.rmtree(root / "c0", ignore_errors=True)
            (root / "a").rename(prev)
        t0 = time.perf_counter()
        written = replay.save_segments(cur, previous=prev)
        times.append(time.perf_counter() - t0)
        shutil.rmtree(prev)
    shutil.rmtree(root / f"c{repeat}")
    segments_next = min(times)
    row_bytes = replay.nbytes_per_transition
    return {
        "transitions": size,
        "bytes": size * row_bytes,
        "single_s": round(single, 4),
        "segments_first_s": round(segments_first, 4),
        "segments_next_s": round(segments_next, 4),
        "segments_written_next": written,
        "segment_rows": replay.segment_rows,
        "speedup_next_vs_single": round(single / max(segments_next, 1e-9), 1),
        "image_l3_single_s_extrapolated": round(single * IMAGE_L3_BYTES / row_bytes, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,50000,100000")
    parser.add_argument("--new", type=int, default=2000, help="transitions between checkpoints")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="graspsrl-bench-") as tmp:
        rows = [measure(int(s), args.new, args.repeat, Path(tmp)) for s in args.sizes.split(",")]
    print(
        json.dumps(
            {"replay": "latent (256-d)", "new_per_checkpoint": args.new, "sizes": rows}, indent=2
        )
    )


if __name__ == "__main__":
    main()
