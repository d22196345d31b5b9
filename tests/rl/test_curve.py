"""Snapshots of the learner every N updates, and the learning curve they give on paired bins."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import Backend, new_run, rl_config, train
from graspsrl.rl.run import list_snapshots, snapshot_path
from graspsrl.rl.use.curve import curve, curve_path, read_curve
from graspsrl.rl.use.evaluate import evaluate
from tests.worlds import light_world


def _graspsrl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "graspsrl", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def _config(**over: object) -> object:
    return dataclasses.replace(
        rl_config("tiny"), robots=1, steps=20, warmup=16, log_every=5, eval_every_attempts=50,
        eval_trials=0, checkpoint_every=10, snapshot_every=8, **over,
    )  # fmt: skip


@pytest.fixture(scope="module")
def snap_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("curve") / "run"
    train(new_run(_config(), "truth", world=light_world(), backend=Backend("inline")), out)
    return out


def test_snapshots_every_n_updates_and_the_last(snap_run: Path) -> None:
    got = list_snapshots(snap_run)
    assert [step for step, _ in got] == [8, 16, 20]  # every 8 updates, and the last
    info = json.loads((snapshot_path(snap_run, 16) / "snapshot.json").read_text())
    assert info["step"] == 16
    assert info["time_s"] > 0 and info["transitions"] >= 16  # the warm-up came first
    last = json.loads((snapshot_path(snap_run, 20) / "snapshot.json").read_text())
    assert last["time_s"] >= info["time_s"] and last["transitions"] >= info["transitions"]
    assert not (snapshot_path(snap_run, 8) / "replay").exists()  # weights only


def test_curve_plays_each_snapshot_on_the_same_bins_and_resumes(snap_run: Path) -> None:
    said: list[str] = []
    got = curve(snap_run, episodes=2, seed=7, say=said.append)
    assert [p["step"] for p in got["points"]] == [8, 16, 20]
    assert len(said) == 3
    for p in got["points"]:
        assert p["episodes"] == 2 and 0.0 <= p["success_rate"] <= 1.0
        assert p["ci95"][0] <= p["success_rate"] <= p["ci95"][1]
    # the last snapshot is the final checkpoint's learner: the same outcome on every bin
    final = evaluate(snap_run, episodes=2, seed=7, record=False).to_json()
    point = json.loads((snap_run / "curve" / "n2-s7" / "step_0000020.json").read_text())
    assert point["per_episode"] == final["per_episode"]
    assert point["learner_step"] == final["learner_step"] == 20
    bins = {tuple(json.loads(f.read_text())["per_episode"]["bin_seed"])
            for f in (snap_run / "curve" / "n2-s7").glob("step_*.json")}  # fmt: skip
    assert len(bins) == 1  # paired: every snapshot on the same bins
    # a second call reads the points back instead of playing them, and keeps the file
    before = curve_path(snap_run, 2, 7).read_bytes()
    again = curve(snap_run, episodes=2, seed=7, say=said.append)
    assert len(said) == 3 and again["points"] == got["points"]
    assert curve_path(snap_run, 2, 7).read_bytes() == before
    assert read_curve(curve_path(snap_run, 2, 7))["points"] == got["points"]
    thin = curve(snap_run, episodes=2, seed=7, every=2)
    assert [p["step"] for p in thin["points"]] == [8, 20]  # every other, and the last


def test_resume_drops_the_snapshots_of_lost_updates(snap_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(snap_run, run)
    shutil.copytree(snapshot_path(run, 20), snapshot_path(run, 999))  # past the checkpoint
    shutil.rmtree(run / "curve", ignore_errors=True)
    train(new_run(_config(), "truth", world=light_world(), backend=Backend("inline")), run,
          resume=True)  # fmt: skip
    assert [step for step, _ in list_snapshots(run)] == [8, 16, 20]


def test_curve_cli_draws_and_refuses_a_run_without_snapshots(
    snap_run: Path, tmp_path: Path
) -> None:
    png = tmp_path / "curve.png"
    res = _graspsrl("rl", "curve", str(snap_run), "-n", "2", "--out", str(png),
                    "--line", "scripted=0.3", "--json")  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert png.stat().st_size > 10_000
    assert [p["step"] for p in json.loads(res.stdout)["run"]["points"]] == [8, 16, 20]
    bare = tmp_path / "bare"
    cfg = dataclasses.replace(_config(), snapshot_every=0, steps=4, warmup=8)
    train(new_run(cfg, "truth", world=light_world(), backend=Backend("inline")), bare)
    res = _graspsrl("rl", "curve", str(bare), "-n", "2")
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "snapshot_every" in lines[0], res.stderr
    with pytest.raises(ArtifactError, match="no snapshots"):
        curve(bare, episodes=2)
    # an archive keeps the run's config, metrics and curve, not its weights: the curve
    # it played is read back (and drawn), one it did not play is still refused
    kept = tmp_path / "archived"
    kept.mkdir()
    for name in ("config.json", "metrics.jsonl"):
        shutil.copy(snap_run / name, kept / name)
    played = curve(snap_run, episodes=2, seed=7)
    (kept / "curve").mkdir()
    shutil.copy(curve_path(snap_run, 2, 7), curve_path(kept, 2, 7))
    assert curve(kept, episodes=2, seed=7)["points"] == played["points"]
    res = _graspsrl("rl", "curve", str(kept), "-n", "2", "--out", str(tmp_path / "k.png"))
    assert res.returncode == 0 and (tmp_path / "k.png").stat().st_size > 10_000, res.stderr
    with pytest.raises(ArtifactError, match="no snapshots"):
        curve(kept, episodes=3, seed=7)


def test_snapshot_every_is_checked_and_left_out_of_experiment_keys() -> None:
    with pytest.raises(ConfigError, match="snapshot_every must be >= 0"):
        dataclasses.replace(rl_config("tiny"), snapshot_every=-1)
    from graspsrl.experiment.plan import Plan, load_experiment

    exp = load_experiment("round21")
    cell = exp.cells(scale="tiny")[0]
    plain = Plan(exp, "tiny", Path("/nonexistent")).configs(cell)
    kept = dataclasses.replace(exp, rl={**exp.rl, "snapshot_every": 10})
    with_snaps = Plan(kept, "tiny", Path("/nonexistent")).configs(cell)
    assert with_snaps.rl.snapshot_every == 10 and plain.rl.snapshot_every == 0
    assert with_snaps.rl_dir == plain.rl_dir  # what a run keeps does not change its key


def test_a_resumed_run_keeps_snapshots_when_the_caller_asks(tmp_path: Path) -> None:
    run = tmp_path / "run"
    bare = dataclasses.replace(_config(), snapshot_every=0, steps=4, warmup=8, checkpoint_every=4)
    train(new_run(bare, "truth", world=light_world(), backend=Backend("inline")), run)
    assert list_snapshots(run) == []
    more = dataclasses.replace(bare, steps=12, snapshot_every=4)
    train(new_run(more, "truth", world=light_world(), backend=Backend("inline")), run,
          resume=True)  # fmt: skip
    assert [step for step, _ in list_snapshots(run)] == [8, 12]
    # resuming again without asking keeps the run's own setting
    on = dataclasses.replace(bare, steps=16)
    train(new_run(on, "truth", world=light_world(), backend=Backend("inline")), run, resume=True)
    assert [step for step, _ in list_snapshots(run)] == [8, 12, 16]


def test_many_curves_get_their_own_colours_and_a_legend_under_the_panels(
    tmp_path: Path,
) -> None:
    """Twelve curves (more than matplotlib's ten-colour cycle) and three baselines: each
    curve is drawn in its own colour, and the legend sits below both panels (the PNG grows
    taller for it), not over the curves."""
    import cv2
    import numpy as np

    from graspsrl.rl.use.curve import plot_curves

    curves = {
        f"run{k}": {"episodes": 10, "points": [
            {"step": s, "time_s": 60.0 * s, "success_rate": 0.05 * k + 0.01 * s,
             "ci95": [0.05 * k, 0.05 * k + 0.05]} for s in (1, 2, 3)]}
        for k in range(12)
    }  # fmt: skip
    png = plot_curves(curves, tmp_path / "c.png", baselines={"a": 0.1, "b": 0.2, "c": 0.3})
    image = cv2.imread(str(png))
    height, width = image.shape[:2]
    assert width == 1280 and height > 540 + 8 * 19  # 15 entries in 2 columns below the panels
    few = cv2.imread(str(plot_curves(dict(list(curves.items())[:2]), tmp_path / "f.png")))
    assert few.shape[0] < height
    # every curve's own tab20 colour is on the figure (the default cycle has ten)
    import matplotlib

    rgb = image[..., ::-1].reshape(-1, 3).astype(int)  # cv2 reads BGR
    for k in range(12):
        want = np.round(np.array(matplotlib.colormaps["tab20"](k)[:3]) * 255).astype(int)
        assert (np.abs(rgb - want).max(axis=1) <= 2).sum() > 100, f"curve {k}'s colour"
