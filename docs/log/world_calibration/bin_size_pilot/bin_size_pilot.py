"""Pilot (2026-12-23): does a smaller bin separate the expert from the script?

The bin's size is not a WorldConfig field; this study patches ``world.BIN_INNER``, the bin's URDF,
the workspace (3 cm inside the walls) and the script's workspace in each worker. 20 paired test
bins per row, tiny preset. ``second-expert/`` holds the second expert's records; the expert's
records here are an intermediate expert's (tool points moved along the pads at every yaw, and
a first version of the clearing), not the third expert's. Run from the repository root:

    python docs/log/world_calibration/bin_size_pilot/bin_size_pilot.py ROWS 20
    python docs/log/world_calibration/bin_size_pilot/bin_size_pilot.py report
"""

import json
import multiprocessing as mp
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROWS = {
    "b30-n20-m03": (0.30, {"num_objects": 20, "drop_margin": 0.03}),
    "b30-n25-m03": (0.30, {"num_objects": 25, "drop_margin": 0.03}),
    "b34-n27-m03": (0.34, {"num_objects": 27, "drop_margin": 0.03}),
    "b26-n15-m03": (0.26, {"num_objects": 15, "drop_margin": 0.03}),
}
"""Row: (the bin's inside width [m], the v2 fields changed)."""
POL = tuple(os.environ.get("POL", "expert,scripted,scripted-clean").split(","))
OUT = Path(__file__).parent  # the records lie beside this script


def patch(size: float) -> None:
    """Make this process's world a bin ``size`` [m] wide inside (not a WorldConfig field)."""
    from graspsrl.collect import scripted, world

    world.BIN_INNER = size
    folder = Path(tempfile.gettempdir()) / "graspsrl-bin-pilot"
    folder.mkdir(exist_ok=True)
    urdf = folder / f"bin_{size}.urdf"
    urdf.write_text(world.bin_urdf())
    world.BIN_URDF = str(urdf)  # ASSETS / an absolute path is that path
    base = world.Workspace
    world.workspace = lambda level: base(z_low=float(level), half_extent=size / 2 - 0.03)
    scripted.ScriptedPolicy.__init__.__defaults__ = (0, base(half_extent=size / 2 - 0.03))


def task(args: tuple[str, str, int]) -> str:
    row, pol, bins = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    size, fields = ROWS[row]
    patch(size)
    from graspsrl.collect import ClutterGraspEnv, world_config
    from graspsrl.collect.rollout import play_bins
    from graspsrl.config import replace

    cfg = replace(world_config("tiny"), {"split": "test", **fields})
    path = OUT / f"{row}.{pol}.jsonl"
    done = sum(1 for _ in path.open()) if path.exists() else 0
    env = ClutterGraspEnv(config=cfg)
    try:
        while done < bins:
            n = min(5, bins - done)
            records = play_bins(cfg, pol, bins=n, seed=7, first_bin=done, env=env)
            with path.open("a") as f:
                f.writelines(json.dumps(r) + "\n" for r in records)
            done += n
    finally:
        env.close()
    return f"{row} {pol} {bins}"


def report() -> None:
    for row in ROWS:
        cells = []
        for pol in ("expert", "scripted", "scripted-clean"):
            path = OUT / f"{row}.{pol}.jsonl"
            if not path.exists():
                cells.append(f"{pol}: -")
                continue
            records = [json.loads(line) for line in path.open()]
            wins = sum(r["success"] for r in records)
            fails = dict(Counter(r["outcome"] for r in records if not r["success"]))
            reach = ""
            if pol == "expert":
                reach = f" reach {sum(bool(r['reachable']) for r in records)}/{len(records)}"
            cells.append(f"{pol}: {wins}/{len(records)} {fails}{reach}")
        print(row, " | ".join(cells))


if __name__ == "__main__":
    if sys.argv[1] == "report":
        report()
        sys.exit()
    rows, n_bins = sys.argv[1].split(","), int(sys.argv[2])
    with mp.get_context("spawn").Pool(2) as pool:
        for line in pool.imap_unordered(task, [(r, p, n_bins) for r in rows for p in POL]):
            print(line, flush=True)
