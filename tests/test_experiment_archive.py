"""``graspsrl experiment archive``: an experiment's results in a folder small enough to
commit, that a report reads on any machine and that a fresh root goes on from."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from graspsrl.errors import ArtifactError
from graspsrl.experiment import Plan, load_experiment
from graspsrl.experiment.archive import MANIFEST, archive, check_archive
from tests.worlds import LIGHT_SECTION

# Two truth-scene cells (no dataset, no SRL stage): cheap, and each a real run and evaluation.
SPEC = """\
name: arch
title: an archived round
levels: [L3]
prefill: false
rl_backend: inline
models: [truth-scene]
seeds: [0, 1]
scales:
  tiny:
    seeds: [0, 1]
    dataset: {world: LIGHT_SECTION}
    rl: {steps: 12, warmup: 8, scripted_horizon: 8, checkpoint_every: 6, log_every: 4}
    eval_episodes: 2
""".replace("LIGHT_SECTION", json.dumps(LIGHT_SECTION))
S0, S1 = "truth-scene/L3/d4pg/frozen/s0", "truth-scene/L3/d4pg/frozen/s1"


def _graspsrl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspsrl", *args],
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_an_archive_reports_anywhere_and_a_fresh_root_goes_on_from_it(tmp_path):
    spec = tmp_path / "arch.yaml"
    spec.write_text(SPEC)
    first, out = tmp_path / "machine1", tmp_path / "archive"
    r = _graspsrl("experiment", "run", str(spec), "--cells", S0, "--root", str(first))
    assert r.returncode == 0, r.stderr[-3000:]

    r = _graspsrl("experiment", "archive", str(spec), "--root", str(first), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "not evaluated yet, left out: " + S1 in r.stdout + r.stderr
    manifest = json.loads((out / MANIFEST).read_text())
    assert list(manifest["cells"]) == [S0] and len(manifest["baselines"]) == 3
    assert "torch" in manifest["versions"]
    # the evaluation, the run's config and curve, the baselines: never a checkpoint or data
    plan = Plan(load_experiment(spec), "tiny", first)
    c0 = plan.configs(load_experiment(spec).cells([S0])[0])
    rel = c0.rl_dir.relative_to(first)
    assert sorted(p.name for p in (out / rel).iterdir()) == ["config.json", "metrics.jsonl"]
    assert not (out / "data").exists()
    archived_eval = out / c0.eval_file.relative_to(first)
    assert archived_eval.read_bytes() == c0.eval_file.read_bytes()
    assert len(json.loads(archived_eval.read_text())["per_episode"]["success"]) == 2
    assert check_archive(out) == []

    # the first machine is gone: the report draws from the archive alone
    shutil.rmtree(first)
    png = tmp_path / "arch.png"
    r = _graspsrl("experiment", "report", str(spec), "--root", str(out), "--out", str(png))
    assert r.returncode == 0, r.stderr
    md = png.with_suffix(".md").read_text()
    assert "| truth-scene L3 d4pg frozen | 1 |" in md and "expert" in md

    # a fresh root seeded from the archive runs the missing cell only
    second = tmp_path / "machine2"
    shutil.copytree(out, second)
    stamp = (second / archived_eval.relative_to(out)).stat().st_mtime_ns
    r = _graspsrl("experiment", "run", str(spec), "--root", str(second))
    assert r.returncode == 0, r.stderr[-3000:]
    assert (second / archived_eval.relative_to(out)).stat().st_mtime_ns == stamp
    assert not (second / rel / "checkpoint").exists(), "the archived cell was trained again"
    got = archive(spec, out, root=second)
    assert list(got["cells"]) == [S0, S1] and got["skipped"] == []
    assert check_archive(out) == []

    # an archived result is never overwritten; a changed file is found and named
    archived_eval.write_text(archived_eval.read_text().replace('"episodes"', '"episodes" ', 1))
    assert check_archive(out) == [archived_eval.relative_to(out).as_posix()]
    r = _graspsrl("experiment", "archive", str(spec), "--out", str(out), "--verify")
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "1 archived files" in r.stderr
    with pytest.raises(ArtifactError, match="already archived with other content"):
        archive(spec, out, root=second)


def test_archive_errors_are_one_line(tmp_path):
    spec = tmp_path / "arch.yaml"
    spec.write_text(SPEC)
    for args, words in (
        (["--root", str(tmp_path / "nowhere")], "does not exist"),
        (["--root", str(tmp_path)], "holds no evaluated cell of arch"),
    ):
        r = _graspsrl("experiment", "archive", str(spec), "--out", str(tmp_path / "o"), *args)
        assert r.returncode != 0 and words in r.stderr and r.stderr.count("\n") == 1, r.stderr
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / MANIFEST).write_text(json.dumps({"format": 1, "experiment": "fig_c",
                                                       "scale": "cpu"}))  # fmt: skip
    with pytest.raises(ArtifactError, match="archives fig_c at scale cpu, not arch"):
        archive(spec, tmp_path / "o", root=tmp_path)


def test_an_experiment_draws_its_cells_snapshot_curves_and_archives_them(tmp_path):
    from graspsrl.experiment import report, run_experiment

    spec = tmp_path / "arch.yaml"
    spec.write_text(SPEC.replace("log_every: 4}", "log_every: 4, snapshot_every: 6}\n"
                                 "    curve_episodes: 2"))  # fmt: skip
    root, out = tmp_path / "root", tmp_path / "archive"
    said: list[str] = []
    # without the baselines first (--no-baselines): the cell is done, no script has played
    got = run_experiment(spec, root=root, cells=[S0], say=said.append, baselines=False)
    assert got["baselines"] == {} and not any(s.startswith("baseline:") for s in said)
    assert not list((root / "eval").glob("*scripted*")) and got["cells"][S0]["episodes"] > 0
    assert any("curve, 2 paired test episodes a snapshot" in s for s in said)
    said.clear()  # then with them: the cell is reused, only the baselines are evaluated
    got = run_experiment(spec, root=root, cells=[S0], say=said.append)
    assert sorted(got["baselines"]) == ["expert", "scripted", "scripted-clean"]
    assert [s.split(",")[0] for s in said] == [
        "baseline: scripted", "baseline: scripted-clean", "baseline: expert"]  # fmt: skip
    c0 = Plan(load_experiment(spec), "tiny", root).configs(load_experiment(spec).cells([S0])[0])
    assert c0.curve_file is not None and c0.curve_file.is_file()
    points = json.loads(c0.curve_file.read_text())["points"]
    assert [p["step"] for p in points] == [6, 12]
    # the last snapshot is the final learner: its point is the final evaluation's first bins
    final = json.loads(c0.eval_file.read_text())["per_episode"]
    last = json.loads((c0.curve_file.with_suffix("") / "step_0000012.json").read_text())
    assert last["per_episode"]["success"] == final["success"][:2]
    # the same cell without snapshot_every has the same key: the run is found, not redone
    (tmp_path / "plain.yaml").write_text(SPEC)
    plain = load_experiment(tmp_path / "plain.yaml")
    assert Plan(plain, "tiny", root).configs(plain.cells([S0])[0]).rl_dir == c0.rl_dir

    got = archive(spec, out, root=root)
    files = set(got["files"])
    assert c0.curve_file.relative_to(root).as_posix() in files
    assert (c0.curve_file.with_suffix("") / "step_0000006.json").relative_to(
        root
    ).as_posix() in files
    shutil.rmtree(root)
    res = report(spec, tmp_path / "arch.png", root=out)
    assert res["curve_png"] is not None and (tmp_path / "arch-curve.png").stat().st_size > 10_000
    md = (tmp_path / "arch.md").read_text()
    assert "## Learning curves on paired test bins" in md and "| 12 |" in md
