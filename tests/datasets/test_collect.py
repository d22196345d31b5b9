"""Real collection in the tiny pybullet world: determinism, crash safety, resume, CLI errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graspsrl.collect.collector import collect, collect_config, plan_quotas
from graspsrl.datasets import disentangle, open_dataset
from graspsrl.datasets.validate import validate
from graspsrl.errors import DatasetError


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "graspsrl", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_tiny_dataset_contents(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    assert len(ds.episodes) == 8 and len(ds.shards) == 2
    assert ds.levels == ("L0", "L1", "L2", "L3")
    assert ds.robot_ids and all(e.length >= 1 for e in ds.episodes)
    f = ds.frame(0)
    assert f["rgb"].dtype == np.uint8 and f["rgb"].shape == (128, 128, 3)
    assert f["mask"].dtype == np.int16
    assert set(ds.robot_ids) <= set(np.unique(f["mask"]).tolist())  # the robot is in view
    assert int(f["target"]) == ds.episodes[0].target
    rewards = [ds.frame(e.start + e.length - 1)["reward"] for e in ds.episodes]
    for e, r in zip(ds.episodes, rewards, strict=True):
        assert float(r) == pytest.approx(0.95 if e.success else -0.05)
    assert validate(tiny_dataset)["ok"]


def test_materialized_levels_equal_disentangle_bit_for_bit(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    for i in range(0, ds.num_frames, 3):
        f = ds.frame(i)
        for level in ds.levels:
            online = disentangle(
                f["rgb"], f["mask"], robot_ids=ds.robot_ids, target_id=int(f["target"]), level=level
            )
            np.testing.assert_array_equal(ds.level(level, i), online)


def test_level_transitions_and_torch_dataset(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    tr = next(ds.transitions(level="L3"))
    assert tr.obs.shape == (12, 128, 128) and tr.next_obs.shape == (12, 128, 128)
    tds = ds.torch_dataset(level="L2", kind="transitions")
    assert len(tds) == sum(e.length for e in ds.episodes)
    item = tds[0]
    assert tuple(item["x"].shape) == (6, 128, 128) and tuple(item["x_next"].shape) == (6, 128, 128)
    np.testing.assert_array_equal(item["x_next"].numpy(), ds.level("L2", 1))


def test_same_config_and_seed_give_identical_bytes(tmp_path):
    cfg = collect_config("tiny").__class__(
        world=collect_config("tiny").world, episodes=3, workers=1, backend="inline", seed=5
    )
    collect(cfg, tmp_path / "a")
    collect(cfg, tmp_path / "b")
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    assert [e.checksum for e in a.episodes] == [e.checksum for e in b.episodes]
    for i in range(a.num_frames):
        fa, fb = a.frame(i), b.frame(i)
        for k in fa:
            np.testing.assert_array_equal(fa[k], fb[k])


def test_plan_quotas_reach_exactly_n():
    assert plan_quotas(10, 3, {}) == [4, 3, 3]
    assert plan_quotas(10, 2, {0: 5, 1: 2}) == [2, 1]
    assert sum(plan_quotas(7, 3, {0: 7})) == 0


def test_sigkill_at_random_moments_then_resume(tmp_path):
    """Kill the whole command (driver + workers) several times; resume to exactly N."""
    out = tmp_path / "d"
    n = 10
    rng = np.random.default_rng(0)
    # v2's full bins: the collection must outlast the kills (with 5 objects a bin it had all
    # 10 episodes before the second, and the third kill found no process)
    args = ["collect", str(out), "--episodes", str(n), "--workers", "2", "--preset", "tiny"]
    for _attempt in range(3):
        extra = ["--resume"] if out.exists() else []
        proc = subprocess.Popen(
            [sys.executable, "-m", "graspsrl", *args, *extra],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        time.sleep(float(rng.uniform(2.5, 6.0)))
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if out.exists() and (out / "zarr.json").exists():
            ds = open_dataset(out)  # opens after every kill, no torn episode
            assert len(ds.episodes) <= n
            assert validate(str(out))["ok"], validate(str(out))["problems"]
    done = _cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    ds = open_dataset(out)
    assert len(ds.episodes) == n
    keys = {(e.shard, e.slot) for e in ds.episodes}
    assert len(keys) == n  # no duplicates
    assert len({e.checksum for e in ds.episodes}) == n
    assert ds.num_frames == sum(e.length + 1 for e in ds.episodes)
    assert validate(str(out))["ok"]


def test_killed_worker_is_reported_and_resume_completes(tmp_path):
    out = tmp_path / "d"
    args = ["collect", str(out), "--episodes", "8", "--workers", "2", "--preset", "tiny"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspsrl", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 60
    worker = None
    while time.time() < deadline and worker is None:
        kids = subprocess.run(
            ["pgrep", "-P", str(proc.pid)], capture_output=True, text=True
        ).stdout.split()
        # spawn start: a resource tracker plus the workers; kill the newest child
        if len(kids) >= 2 and (out / "shards" / "w001").exists():
            worker = int(kids[-1])
        time.sleep(0.2)
    assert worker is not None, "workers did not start"
    os.kill(worker, signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "died" in err and "Traceback" not in err and len(err.strip().splitlines()) <= 3
    done = _cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    assert len(open_dataset(out).episodes) == 8
    assert validate(str(out))["ok"]


def test_preprocess_resumes_and_processes_only_new_episodes(tmp_path):
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    cfg = collect_config("tiny")
    base = cfg.__class__(world=cfg.world, episodes=2, workers=1, backend="inline")
    out = tmp_path / "d"
    collect(base, out)
    first = preprocess(PreprocessConfig(levels=("L3",), workers=1), out)
    assert first.episodes == 2
    again = preprocess(PreprocessConfig(levels=("L3",), workers=1), out)
    assert again.episodes == 0  # idempotent
    grown = cfg.__class__(world=cfg.world, episodes=3, workers=1, backend="inline")
    collect(grown, out, resume=True)
    third = preprocess(PreprocessConfig(levels=("L3",), workers=1), out)
    assert third.episodes == 1
    ds = open_dataset(out)
    assert ds.levels == ("L3",)
    with pytest.raises(DatasetError, match="margin"):
        preprocess(PreprocessConfig(levels=("L3",), margin=5, workers=1), out)


def test_cli_errors_are_one_line(tmp_path, tiny_dataset):
    cases = [
        (["inspect", str(tmp_path / "missing")], "dataset not found"),
        (["validate", str(tmp_path)], "not a graspsrl dataset"),
        (["collect", tiny_dataset, "--episodes", "2"], "already exists"),
        (["collect", str(tmp_path / "x"), "--workers", "0"], "workers must be"),
        (["collect", str(tmp_path / "x"), "--preset", "huge"], "unknown preset"),
        (["collect", str(tmp_path / "x"), "--split", "val"], "split must be"),
        (["preprocess", tiny_dataset, "--levels", "L9"], "unknown level"),
    ]
    for args, needle in cases:
        res = _cli(*args)
        assert res.returncode == 2, (args, res.stderr)
        assert needle in res.stderr, (args, res.stderr)
        assert "Traceback" not in res.stderr
        assert len([ln for ln in res.stderr.splitlines() if ln.startswith("error")]) == 1


def test_inspect_json_and_validate_corruption(tmp_path, tiny_dataset):
    res = _cli("inspect", tiny_dataset, "--json")
    info = json.loads(res.stdout)
    for key in ("episodes", "frames", "shards", "success_rate", "bytes_per_frame"):
        assert key in info
    assert info["episodes"] == 8 and info["shards"] == 2
    sheet = tmp_path / "sheet.png"
    assert _cli("inspect", tiny_dataset, "--sheet", str(sheet)).returncode == 0
    assert sheet.stat().st_size > 1000
    # corrupt a copy: zero one rgb shard file
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny_dataset, bad)
    victim = next(p for p in sorted((bad / "shards/w000/rgb/c").rglob("*")) if p.is_file())
    victim.write_bytes(b"\0" * victim.stat().st_size)
    t0 = time.time()
    res = _cli("validate", str(bad))
    assert res.returncode == 1 and "w000" in res.stdout and "episode 0" in res.stdout
    assert time.time() - t0 < 60


def test_workers_exit_when_the_driver_is_killed(tmp_path):
    out = tmp_path / "d"
    args = ["collect", str(out), "--episodes", "40", "--workers", "2", "--preset", "tiny"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspsrl", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "shards" / "w001").exists():
        time.sleep(0.2)
    kids = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    workers = [int(k) for k in kids.stdout.split()]
    assert workers
    os.kill(proc.pid, signal.SIGKILL)  # the driver alone
    proc.wait()
    deadline = time.time() + 20
    alive = workers
    while alive and time.time() < deadline:
        time.sleep(0.5)
        alive = [
            w
            for w in workers
            if os.path.exists(f"/proc/{w}")
            and "Z" not in Path(f"/proc/{w}/stat").read_text().split()[2]
        ]
    assert not alive, f"orphaned workers still running: {alive}"
    assert validate(str(out))["ok"]  # what they committed is intact
