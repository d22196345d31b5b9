"""Markdown table of the learning experiment's runs and baselines (docs/results.md).

    python scripts/learning_table.py runs/learn truth_s0 truth2_s0 ...

Per run: encoder, level, success rule, online transitions, learner updates, the inline
protocol's last three evaluations (10 trials each), and the final paired evaluation on 100
test bins (``RUN/eval_actor.json``): success under the run's rule, target and any-object
success with Wilson 95 % intervals, termination and close rates, mean length. The scripted
baselines come from ``OUT/eval_scripted.json`` and ``OUT/eval_scripted-clean.json`` (the
same bins).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def pct(rate: float, ci: list[float] | None = None) -> str:
    return f"{rate:.0%}" + (f" [{ci[0]:.0%}, {ci[1]:.0%}]" if ci else "")


def row(out: Path, name: str) -> str:
    run = out / name
    meta = json.loads((run / "config.json").read_text())
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    evals = [r for r in rows if r["event"] == "eval"]
    learner = [r for r in rows if r["event"] == "learner"]
    last = learner[-1] if learner else {}
    enc = meta["encoder"]
    kind = enc.get("kind") or "srl"
    label = kind if kind != "srl" else f"{enc.get('model')}"
    rule = "any" if meta["rl"].get("any_object_success") else "target"
    tail = ", ".join(f"{r['successes']}/{r['trials']}" for r in evals[-3:]) or "–"
    cells = [name, label, meta["rl"]["level"], rule, f"{last.get('online_transitions', 0):,}",
             f"{last.get('step', 0):,}", tail]  # fmt: skip
    path = run / "eval_actor.json"
    if path.is_file():
        e = json.loads(path.read_text())
        cells[5] = f"{e['learner_step']:,} (of {last.get('step', 0):,} logged)"
        cells += [
            pct(e["success_rate"], e["ci95"]),
            pct(e["target_success_rate"], e["target_ci95"]),
            pct(e["any_success_rate"], e["any_ci95"]),
            pct(e["termination_rate"]),
            pct(e["close_rate"]),
            f"{e['mean_length']:.1f}",
        ]
    else:
        cells += ["not evaluated"] + [""] * 5
    return "| " + " | ".join(cells) + " |"


def baseline(out: Path, policy: str) -> str:
    path = out / f"eval_{policy}.json"
    if not path.is_file():
        return f"| {policy} | – | – | – | – | – | – | not evaluated | | | | | |"
    e = json.loads(path.read_text())
    return "| " + " | ".join([
        policy, "script", "–", "target", "–", "–", "–",
        pct(e["success_rate"], e["ci95"]), pct(e["target_success_rate"], e["target_ci95"]),
        pct(e["any_success_rate"], e["any_ci95"]), pct(e["termination_rate"]),
        pct(e["close_rate"]), f"{e['mean_length']:.1f}",
    ]) + " |"  # fmt: skip


def main() -> None:
    out, names = Path(sys.argv[1]), sys.argv[2:]
    print(
        "| run | encoder | level | rule | online transitions (logged) | updates evaluated "
        "| last 3 inline evals | paired success (rule) | target | any object | terminates "
        "| closes | length |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        if (out / name / "metrics.jsonl").is_file():
            print(row(out, name))
    for policy in ("scripted", "scripted-clean"):
        print(baseline(out, policy))


if __name__ == "__main__":
    main()
