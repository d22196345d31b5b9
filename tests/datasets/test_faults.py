"""Faults injected at every write of a collect (local and moto S3), of a preprocess and of
an RL checkpoint, and a real file-size limit (RLIMIT_FSIZE); see :mod:`tests.datasets.faults`."""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

from tests.datasets import faults

ROOT = Path(__file__).resolve().parents[2]


def _sweep(kind: str, work: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "tests.datasets.faults", kind, str(work)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _assert_all_survived(report: dict, at_least: int) -> None:
    print(f"cases tried {report['tried']}, survived {report['survived']}")  # -s shows the counts
    assert report["writes"] >= at_least
    assert report["tried"] == report["writes"]
    assert report["survived"] == report["tried"], report["failures"][:3]


def test_every_local_write_of_one_episode_fails_cleanly(tmp_path: Path) -> None:
    """ENOSPC at the k-th write (and after) for every k over one episode's writes."""
    _assert_all_survived(_sweep("local", tmp_path), at_least=20)


def test_every_s3_write_of_one_episode_fails_cleanly(tmp_path: Path) -> None:
    """An S3 error answer to the k-th write request (and after), for every k."""
    _assert_all_survived(faults.s3_cases(tmp_path, "faults"), at_least=15)


def test_every_local_write_of_a_preprocess_fails_cleanly(tmp_path: Path) -> None:
    """The Python-level writes of ``preprocess`` (level arrays' creation and commit records,
    the card); its level data go through the zarrs pipeline (Rust), which the file-size
    limit below reaches instead."""
    _assert_all_survived(_sweep("preprocess", tmp_path), at_least=4)


def test_every_write_of_an_rl_checkpoint_leaves_one_loadable(tmp_path: Path) -> None:
    """ENOSPC at each write of ``write_checkpoint`` (learner, replay, state): it raises, and
    the previous checkpoint loads whole (SIGKILL at any instant: tests/rl/test_sigkill_resume)."""
    _assert_all_survived(_sweep("checkpoint", tmp_path), at_least=5)


def _limited(argv: list[str], limit: int) -> subprocess.CompletedProcess:
    """``graspsrl ARGV`` in a process whose files cannot grow past ``limit`` bytes."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "graspsrl", *argv],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=cap,
    )


def _errors(stderr: str) -> list[str]:
    assert "Traceback" not in stderr
    return [line for line in stderr.splitlines() if line.startswith("error:")]


def test_a_real_file_size_limit_mid_collect_and_mid_preprocess(tmp_path: Path) -> None:
    """RLIMIT_FSIZE below the size of one episode's frame shard (above every metadata
    document a resume rewrites): the kernel fails the write (EFBIG) part way; committed
    data stay as they were, and the rerun without the limit completes."""
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
    from graspsrl.datasets.validate import validate

    world = {**faults.SMALL_WORLD["world"], "width": 128, "height": 128}  # shards > metadata
    cfg_path = tmp_path / "world.json"
    cfg_path.write_text(json.dumps({**faults.SMALL_WORLD, "world": world}))
    cfg = str(cfg_path)
    data = tmp_path / "data"
    code, err = faults.run_cli(["collect", str(data), "--config", cfg, "--episodes", "2"])
    assert code == 0, err
    docs = max(p.stat().st_size for p in (data / "shards").rglob("zarr.json"))  # rewritten
    frames = max(p.stat().st_size for p in (data / "shards/w000/rgb/c").rglob("*") if p.is_file())
    assert frames > docs + 512, (frames, docs)
    limit = (frames + docs) // 2
    want = faults.committed_objects(str(data))
    done = _limited(faults._resume(data, cfg), limit)
    assert done.returncode != 0 and len(_errors(done.stderr)) == 1, done.stderr[-500:]
    assert "File too large" in _errors(done.stderr)[0]
    assert faults.committed_objects(str(data)) == want
    code, err = faults.run_cli(faults._resume(data, cfg))
    assert code == 0 and validate(str(data))["ok"], err
    assert faults.committed_objects(str(data)).items() >= want.items()

    shutil.rmtree(data / "shards/w000/levels", ignore_errors=True)
    levels = ["preprocess", str(data), "--levels", "L3", "--workers", "1"]
    want = faults.committed_objects(str(data))
    done = _limited(levels, limit)
    assert done.returncode != 0 and len(_errors(done.stderr)) == 1, done.stderr[-500:]
    assert faults.committed_objects(str(data)) == want
    assert faults.level_objects(str(data), ("L3",)) == {}  # no level slot became visible
    preprocess(PreprocessConfig(levels=("L3",), workers=1), data)
    result = validate(str(data))
    assert result["ok"], result["problems"]
