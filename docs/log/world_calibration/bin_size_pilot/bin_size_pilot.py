"""Pilot (2026-12-23): does a smaller bin separate the expert from the script?

The bin's size is not a WorldConfig field; this study patches ``world.BIN_INNER``, the bin's URDF,
the workspace (3 cm inside the walls) and the script's workspace in each worker. 20 paired test
bins per row, tiny preset. ``second-expert/`` holds the second expert's records; the expert's
records here are an intermediate expert's (tool points moved along the pads at every yaw, and
a first version of the clearing), not the third expert's. Run from the repository root:

    python docs/log/world_calibration/bin_size_pilot/bin_size_pilot.py ROWS 20
    python docs/log/world_calibration/bin_size_pilot/bin_size_pilot.py report
"""
import json, multiprocessing as mp, os, sys
from pathlib import Path
ROWS = {
    "b30-n20-m03": (0.30, {"num_objects": 20, "drop_margin": 0.03}),
    "b30-n25-m03": (0.30, {"num_objects": 25, "drop_margin": 0.03}),
    "b34-n27-m03": (0.34, {"num_objects": 27, "drop_margin": 0.03}),
    "b26-n15-m03": (0.26, {"num_objects": 15, "drop_margin": 0.03}),
}
POL = tuple(os.environ.get("POL", "expert,scripted,scripted-clean").split(","))
OUT = Path(__file__).parent  # the records lie beside this script

def patch(size):
    from graspsrl.collect import world
    world.BIN_INNER = size
    import tempfile
    d = Path(tempfile.gettempdir()) / "graspsrl-bin-pilot"; d.mkdir(exist_ok=True)
    f = d / f"bin_{size}.urdf"; f.write_text(world.bin_urdf())
    world.BIN_URDF = str(f)
    orig = world.Workspace
    world.workspace = lambda tl: orig(z_low=float(tl), half_extent=size / 2 - 0.03)
    from graspsrl.collect import scripted
    scripted.ScriptedPolicy.__init__.__defaults__ = (0, orig(half_extent=size / 2 - 0.03))

def task(args):
    row, pol, bins = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    size, fields = ROWS[row]
    patch(size)
    from graspsrl.collect import ClutterGraspEnv, world_config
    from graspsrl.config import replace
    from graspsrl.collect.rollout import play_bins
    cfg = replace(world_config("tiny"), {"split": "test", **fields})
    path = OUT / f"{row}.{pol}.jsonl"; OUT.mkdir(exist_ok=True, parents=True)
    done = sum(1 for _ in path.open()) if path.exists() else 0
    env = ClutterGraspEnv(config=cfg)
    try:
        while done < bins:
            n = min(5, bins - done)
            recs = play_bins(cfg, pol, bins=n, seed=7, first_bin=done, env=env)
            with path.open("a") as fh:
                for r in recs: fh.write(json.dumps(r) + "\n")
            done += n
    finally:
        env.close()
    return f"{row} {pol} {bins}"

def report():
    from collections import Counter
    for row in ROWS:
        cells = []
        for pol in POL:
            path = OUT / f"{row}.{pol}.jsonl"
            if not path.exists(): cells.append(f"{pol}: -"); continue
            rs = [json.loads(l) for l in path.open()]
            k = sum(r["success"] for r in rs)
            c = Counter(r["outcome"] for r in rs if not r["success"])
            extra = ""
            if pol == "expert":
                extra = f" reach {sum(bool(r['reachable']) for r in rs)}/{len(rs)}"
            cells.append(f"{pol}: {k}/{len(rs)} {dict(c)}{extra}")
        print(row, " | ".join(cells))

if __name__ == "__main__":
    if sys.argv[1] == "report":
        report(); sys.exit()
    bins = int(sys.argv[2]); rows = sys.argv[1].split(",")
    with mp.get_context("spawn").Pool(2) as pool:
        for line in pool.imap_unordered(task, [(r, p, bins) for r in rows for p in POL]):
            print(line, flush=True)
