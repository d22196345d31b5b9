"""The world's calibration study: which world settings let grasping skill pay?

Each row is a world (v2's settings with a few fields changed). On the same paired fresh test
bins (bin k starts from ``reset(seed=bin_seed(SEED, k))``, tiny preset: the physics is the same
in every preset) it plays the privileged expert, the paper's script as collected (σ 0.05) and
the noise-free script, and records each episode's outcome class, the expert's clearance and
whether a clear top-down grasp of the target exists (the reachable share).

    python scripts/world_calibration.py run --stage screen --bins 20      # a first pass
    python scripts/world_calibration.py run --stage screen --bins 60      # every row to 60
    python scripts/world_calibration.py run --stage confirm --rows a,b,c --bins 300
    python scripts/world_calibration.py report > table.md
    python scripts/world_calibration.py frontier     # docs/world_frontier.png
    # a row's records as evaluation JSONs, paired by `graspsrl compare` with an RL run's
    python scripts/world_calibration.py evals --stage confirm --rows a --to runs/cal_evals
    # the paper's protocol: 10 trials in each of 30 bins, the pile persisting, cpu preset
    python scripts/world_calibration.py run --stage protocol-cpu --rows v2 --bins 30 \
        --bin-trials 10 --preset cpu
    # train objects, and fresh bins past the confirm's (a chosen row's unbiased figure)
    python scripts/world_calibration.py run --stage confirm-train --rows a --split train
    python scripts/world_calibration.py run --stage fresh --rows a --first-bin 300 --bins 300

The v3 world is the row ``mu1.5-stroke11-scale0.9-n55-hull``.

Results go to ``runs/world_calibration/<stage>/<row>.<policy>.jsonl``, one line per episode,
appended as bins finish: a killed run resumes where it stopped. The table is in docs/world.md.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import sys
from pathlib import Path

SEED = 7
POLICIES = ("expert", "scripted", "scripted-clean")
CHUNK = 5

V3_ROW: dict[str, object] = {"finger_friction": 1.5, "stroke": 0.11, "object_scale": 0.9,
                             "num_objects": 55, "object_collision": "hull"}  # fmt: skip
"""The v3 world's row (``mu1.5-stroke11-scale0.9-n55-hull``), the fifth pass's base."""

ROWS: dict[str, dict[str, object]] = {
    "v2": {},
    "n45": {"num_objects": 45},
    "n20": {"num_objects": 20},
    "stroke10": {"stroke": 0.10},
    "stroke10-scale0.9": {"stroke": 0.10, "object_scale": 0.9},
    "stroke11-scale1.0": {"stroke": 0.11, "object_scale": 1.0},
    "table1.0": {"table_level": 0.010},
    "scale0.9": {"object_scale": 0.9},
    "spin0.1": {"pad_spinning_friction": 0.1},
    "visible0": {"target_min_pixels": 0},
    "n45-table1.0": {"num_objects": 45, "table_level": 0.010},
    "stroke10-scale0.9-n45": {"stroke": 0.10, "object_scale": 0.9, "num_objects": 45},
    "settled": {"drop_mode": "settled"},
    "scale0.7": {"object_scale": 0.7},
    "table2.5": {"table_level": 0.025},
    "force20": {"gripper_force": 20.0},
    "spin0.002": {"pad_spinning_friction": 0.002},
    "mu0.7": {"finger_friction": 0.7},
    "fits": {"object_selection": "fits", "object_scale": 0.7},
    "v1": {"world_version": "v1"},
    "n55": {"num_objects": 55},
    "force80": {"gripper_force": 80.0},
    "mu1.5": {"finger_friction": 1.5},
    "n45-settled": {"num_objects": 45, "drop_mode": "settled"},
    "f60-mu1.2-spin0.05": {"gripper_force": 60.0, "finger_friction": 1.2,
                           "pad_spinning_friction": 0.05},
    # second pass: a taller pile (the script closes blind at table level, under a target on
    # top of it) and better-seen targets, on the widest gap so far
    "stroke10-scale0.9-n55": {"stroke": 0.10, "object_scale": 0.9, "num_objects": 55},
    "stroke10-scale0.9-n45-vis30": {"stroke": 0.10, "object_scale": 0.9, "num_objects": 45,
                                    "target_min_pixels": 30},
    "stroke10-scale1.0-n45": {"stroke": 0.10, "object_scale": 1.0, "num_objects": 45},
    "n55-vis30": {"num_objects": 55, "target_min_pixels": 30},
    # third pass: shapes that fit the stroke at some yaws only (the script's wrist is random)
    "elongated-scale0.7": {"object_selection": "elongated", "object_scale": 0.7},
    "elongated-scale0.7-n45": {"object_selection": "elongated", "object_scale": 0.7,
                               "num_objects": 45},
    "stroke10-elongated-scale0.8": {"stroke": 0.10, "object_selection": "elongated",
                                    "object_scale": 0.8},
    # targets by the walls: the script's collisions are its fingers on a wall's top, beside a
    # target within ~6 cm of it (v2 drops over the middle 32 cm only)
    "margin0.02": {"drop_margin": 0.02},
    # the widest gap with the grip that loses the fewest targets in the lift
    "mu1.5-stroke10-scale0.9-n45": {"finger_friction": 1.5, "stroke": 0.10,
                                    "object_scale": 0.9, "num_objects": 45},
    "margin0.02-n45": {"drop_margin": 0.02, "num_objects": 45},
    "margin0.02-elongated-scale0.7": {"drop_margin": 0.02, "object_selection": "elongated",
                                      "object_scale": 0.7},
    # a heap: drops over the middle of the bin only, so the visible targets lie on top of a
    # tall pile that the script's blind descent to table level goes through
    "margin0.10": {"drop_margin": 0.10},
    "margin0.14": {"drop_margin": 0.14},
    "margin0.10-n45": {"drop_margin": 0.10, "num_objects": 45},
    "margin0.14-n25": {"drop_margin": 0.14, "num_objects": 25},
    # the densest rows with the grip that loses the fewest targets in the lift
    "mu1.5-n55": {"finger_friction": 1.5, "num_objects": 55},
    "mu1.5-stroke10-scale0.9-n55": {"finger_friction": 1.5, "stroke": 0.10,
                                    "object_scale": 0.9, "num_objects": 55},
    "mu1.5-n65": {"finger_friction": 1.5, "num_objects": 65},
    # the speed change (objects collide as their mesh's hull vertices only): the same task?
    "v2-hull": {"object_collision": "hull"},
    "mu1.5-stroke10-scale0.9-n55-hull": {"finger_friction": 1.5, "stroke": 0.10,
                                         "object_scale": 0.9, "num_objects": 55,
                                         "object_collision": "hull"},
    "mu1.5-stroke11-scale0.9-n55-hull": {"finger_friction": 1.5, "stroke": 0.11,
                                         "object_scale": 0.9, "num_objects": 55,
                                         "object_collision": "hull"},
    "mu1.5-stroke10-scale0.9-n55-margin0.04-hull": {
        "finger_friction": 1.5, "stroke": 0.10, "object_scale": 0.9, "num_objects": 55,
        "drop_margin": 0.04, "object_collision": "hull"},
    # fifth pass: a wider stroke still (Robotiq's 2F-140 opens 14 cm), and v3 denser
    "mu1.5-stroke12-scale0.9-n55-hull": {**V3_ROW, "stroke": 0.12},
    # sixth pass: the frontier between the 11 cm stroke (the script 0.7 points over the
    # fallback's 35 %) and the 12 cm one (the expert 1.7 points under its 80 %)
    "mu1.5-stroke11.5-scale0.9-n55-hull": {**V3_ROW, "stroke": 0.115},
    "mu1.5-stroke13-scale0.9-n55-hull": {**V3_ROW, "stroke": 0.13},
    "mu1.5-stroke11-scale0.9-n62-hull": {**V3_ROW, "num_objects": 62},
    # v4's speed change undone: the same world with the objects colliding as their meshes
    # (issue 31's must-show 7: the task must not change; v2's twin was v2-hull)
    "mu1.5-stroke11.5-scale0.9-n55-mesh": {**V3_ROW, "stroke": 0.115, "object_collision": "mesh"},
}  # fmt: skip


def world(row: str, preset: str = "tiny", split: str = "test"):  # type: ignore[no-untyped-def]
    from graspsrl.collect import world_config
    from graspsrl.config import replace

    # Every row is v2 with a few fields changed (v1 names its version), whatever the default.
    return replace(world_config(preset, version="v2"), {"split": split, **ROWS[row]})


def _task(args: tuple[str, str, str, str, int, str, int, str, int]) -> str:
    """Play one row's policy on bins [done, bins), ``trials`` episodes per bin (the paper's
    protocol when > 1: the pile persists between them), appending one line per episode."""
    out, stage, row, policy, bins, preset, trials, split, first = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from graspsrl.collect import ClutterGraspEnv
    from graspsrl.collect.rollout import play_bins

    path = Path(out) / stage / f"{row}.{policy}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = sum(1 for _ in path.open()) if path.exists() else 0
    done = lines // trials  # whole bins only: a killed bin is played again
    if lines % trials:
        kept = path.read_text().splitlines()[: done * trials]
        path.write_text("".join(line + "\n" for line in kept))
    cfg = world(row, preset, split)
    env = ClutterGraspEnv(config=cfg)
    chunk = CHUNK if trials == 1 else 1
    try:
        while done < bins:
            n = min(chunk, bins - done)
            records = play_bins(
                cfg,
                policy,
                bins=n,
                seed=SEED,
                first_bin=first + done,
                env=env,
                bin_trials=trials,
            )
            with path.open("a") as f:
                for r in records:
                    f.write(json.dumps(r) + "\n")
            done += n
    finally:
        env.close()
    return f"{stage} {row} {policy}: {bins} bins"


OUT = "runs/world_calibration"


def run(
    stage: str,
    rows: list[str],
    bins: int,
    workers: int,
    policies: tuple[str, ...] = POLICIES,
    preset: str = "tiny",
    trials: int = 1,
    split: str = "test",
    first: int = 0,
) -> None:
    import signal

    tasks = [
        (OUT, stage, r, pol, bins, preset, trials, split, first) for r in rows for pol in policies
    ]
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # the pool's workers go with it
    with mp.get_context("spawn").Pool(workers) as pool:
        for line in pool.imap_unordered(_task, tasks):
            print(line, flush=True)


def _wilson(k: int, n: int) -> tuple[float, float]:
    from graspsrl.core.stats import wilson_interval

    return wilson_interval(k, n)


def summary(stage: str, row: str) -> dict[str, object] | None:
    out: dict[str, object] = {"row": row}
    for policy in POLICIES:
        path = Path(OUT) / stage / f"{row}.{policy}.jsonl"
        if not path.exists():
            return None
        recs = [json.loads(line) for line in path.open()]
        n = len(recs)
        out["bins"] = min(n, int(out.get("bins", n)))  # type: ignore[call-overload]
        wins = sum(r["success"] for r in recs)
        classes = {c: sum(r["outcome"] == c for r in recs) for c in
                   ("empty", "other", "lost", "collision")}  # fmt: skip
        out[policy] = {"n": n, "wins": wins, "rate": wins / n, "ci": _wilson(wins, n), **classes}
        if policy == "expert":
            out["reachable"] = sum(bool(r["reachable"]) for r in recs) / n
            out["clearance_cm"] = 100 * statistics.median(r["clearance"] for r in recs)
    return out


def report(stage: str) -> None:
    unit = "episodes" if stage.startswith("protocol") else "bins"
    print(
        f"| row ({stage}) | {unit} | expert | script σ 0.05 | noise-free script | reachable | "
        "clearance a side (median) | expert fails e/o/l/c | script fails e/o/l/c |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for row in ROWS:
        s = summary(stage, row)
        if s is None:
            continue

        def cell(pol: str, s: dict = s) -> str:  # type: ignore[type-arg]
            d = s[pol]
            lo, hi = d["ci"]
            return f"{100 * d['rate']:.1f} % [{100 * lo:.0f}, {100 * hi:.0f}]"

        def fails(pol: str, s: dict = s) -> str:  # type: ignore[type-arg]
            d = s[pol]
            return "/".join(str(d[c]) for c in ("empty", "other", "lost", "collision"))

        changes = ", ".join(f"{k}={v}" for k, v in ROWS[row].items()) or "v2 defaults"
        print(
            f"| {row}: {changes} | {s['bins']} | {cell('expert')} | "  # type: ignore[index]
            f"{cell('scripted')} | {cell('scripted-clean')} | {100 * s['reachable']:.0f} % | "
            f"{s['clearance_cm']:.2f} cm | {fails('expert')} | {fails('scripted')} |"
        )


def frontier(stage: str, out_png: str, min_bins: int, overlay: str | None = None) -> None:
    """Every row's expert rate against its collected script's (Wilson 95 % bars), with the
    issue's target box (expert ≥ 80 %, script 10–25 %) and its fallback (script ≤ 35 %);
    ``overlay`` draws a second stage's rows (for example the confirm's 300 bins) in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 6))
    ax.add_patch(plt.Rectangle((10, 80), 15, 20, color="tab:green", alpha=0.15, label="target"))
    ax.add_patch(plt.Rectangle((25, 80), 10, 20, color="tab:olive", alpha=0.12, label="fallback"))
    layers = [(stage, min_bins, "o", "tab:blue")]
    if overlay:
        layers.append((overlay, 1, "s", "tab:red"))
    for layer, least, marker, colour in layers:
        first = True
        for row in ROWS:
            s = summary(layer, row)
            if s is None or int(s["bins"]) < least:  # type: ignore[call-overload]
                continue
            e, c = s["expert"], s["scripted"]  # type: ignore[index]
            x, y = 100 * c["rate"], 100 * e["rate"]
            ax.errorbar(
                x, y,
                xerr=[[x - 100 * c["ci"][0]], [100 * c["ci"][1] - x]],
                yerr=[[y - 100 * e["ci"][0]], [100 * e["ci"][1] - y]],
                fmt=marker, ms=4, lw=0.6, alpha=0.7, color=colour,
                label=f"{layer} ({s['bins']} bins)" if first else None,
            )  # fmt: skip
            first = False
            ax.annotate(row, (x, y), fontsize=6, xytext=(3, 2), textcoords="offset points")
    ax.set_xlim(0, 80)
    ax.set_ylim(40, 100)
    ax.set_xlabel("paper's script, σ 0.05: target success [%]")
    ax.set_ylabel("privileged expert: target success [%]")
    ax.set_title(f"The world's frontier ({stage}, rows with ≥ {min_bins} paired test bins)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out_png, dpi=130)
    print(out_png)


def evals(stage: str, row: str, to: str) -> list[str]:
    """Write each policy's records of ``row`` in ``stage`` as an evaluation JSON that
    ``graspsrl compare`` pairs bin by bin with ``rl eval``'s and an experiment's
    (``per_episode``: each episode's bin seed ``bin_seed(SEED, bin)``, 0/1 outcome and class,
    in bin and trial order); ``TO/<stage>.<row>.<policy>.json``. Returns the paths."""
    from graspsrl.collect.policies import bin_seed
    from graspsrl.collect.rollout import OUTCOMES
    from graspsrl.core.files import write_json_atomic

    written = []
    for policy in POLICIES:
        path = Path(OUT) / stage / f"{row}.{policy}.jsonl"
        if not path.is_file():
            continue
        recs = sorted(map(json.loads, path.read_text().splitlines()),
                      key=lambda r: (r["bin"], r.get("trial", 0)))  # fmt: skip
        trials = {r.get("trial", 0) for r in recs}
        wins = [int(bool(r["success"])) for r in recs]
        n, k = len(recs), sum(wins)
        body = {
            "policy": policy, "source": f"world calibration {stage}/{row}", "episodes": n,
            "successes": k, "success_rate": k / n, "ci95": list(_wilson(k, n)),
            "target_success_rate": k / n, "target_ci95": list(_wilson(k, n)),
            "collisions": sum(r["outcome"] == "collision" for r in recs),
            "outcomes": {c: sum(r["outcome"] == c for r in recs) for c in OUTCOMES},
            "paired": True, "seed": SEED, "bin_trials": len(trials),
            "per_episode": {"bin_seed": [int(bin_seed(SEED, r["bin"])) for r in recs],
                            "success": wins, "target": wins,
                            "outcome": [r["outcome"] for r in recs]},
        }  # fmt: skip
        out = Path(to) / f"{stage}.{row}.{policy}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out, body)
        written.append(str(out))
    return written


def main() -> None:
    global OUT
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--stage", default="screen")
    r.add_argument("--rows", default=",".join(ROWS))
    r.add_argument("--bins", type=int, default=60)
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--out", default=OUT)
    r.add_argument(
        "--policies", default=",".join(POLICIES), help="a subset of " + ",".join(POLICIES)
    )
    r.add_argument("--preset", default="tiny", help="tiny, cpu or paper (the same physics)")
    r.add_argument("--split", default="test", help="the objects: test (default) or train")
    r.add_argument(
        "--first-bin", type=int, default=0,
        help="the stage's bins are first-bin .. first-bin + bins - 1 (fresh bins: past 300)",
    )  # fmt: skip
    r.add_argument(
        "--bin-trials", type=int, default=1,
        help="K > 1: the paper's protocol, K trials per bin with the pile persisting",
    )  # fmt: skip
    q = sub.add_parser("report")
    q.add_argument("--stage", default="screen")
    q.add_argument("--out", default=OUT)
    f = sub.add_parser("frontier", help="plot every row's expert against its script")
    f.add_argument("--stage", default="screen")
    f.add_argument("--out", default=OUT)
    f.add_argument("--png", default="docs/world_frontier.png")
    f.add_argument("--min-bins", type=int, default=60)
    f.add_argument("--overlay", default=None, help="a second stage drawn in red (e.g. confirm)")
    v = sub.add_parser("evals", help="a row's records as evaluation JSONs for graspsrl compare")
    v.add_argument("--stage", default="confirm")
    v.add_argument("--rows", required=True)
    v.add_argument("--out", default=OUT)
    v.add_argument("--to", required=True, help="folder of the JSONs")
    args = ap.parse_args()
    OUT = args.out
    if args.cmd == "run":
        rows = args.rows.split(",")
        unknown = [x for x in rows if x not in ROWS]
        if unknown:
            sys.exit(f"error: unknown rows {unknown}; known: {', '.join(ROWS)}")
        policies = tuple(args.policies.split(","))
        if not set(policies) <= set(POLICIES):
            sys.exit(f"error: unknown policies in {args.policies}; known: {', '.join(POLICIES)}")
        if args.bin_trials < 1 or args.preset not in ("tiny", "cpu", "paper"):
            sys.exit("error: --bin-trials must be >= 1 and --preset one of tiny, cpu, paper")
        if args.split not in ("train", "test"):
            sys.exit(f"error: --split must be train or test, got {args.split!r}")
        run(
            args.stage, rows, args.bins, args.workers, policies, args.preset, args.bin_trials,
            args.split, args.first_bin,
        )  # fmt: skip
    elif args.cmd == "evals":
        for row in args.rows.split(","):
            got = evals(args.stage, row, args.to)
            if not got:
                sys.exit(f"error: no records of row {row!r} in {Path(OUT) / args.stage}")
            print("\n".join(got))
    elif args.cmd == "frontier":
        frontier(args.stage, args.png, args.min_bins, args.overlay)
    else:
        report(args.stage)


if __name__ == "__main__":
    main()
