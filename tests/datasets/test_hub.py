"""``push --format lerobot`` (dry run: no hub is reachable) and ``pull`` from a local hub cache.

A pull is run as the README gives it (``graspsrl pull REPO_ID --out DIR``), in a subprocess
whose ``HF_HUB_CACHE`` holds the repo as ``huggingface_hub`` lays a download out
(``datasets--USER--NAME/refs/main`` naming a snapshot folder) and ``HF_HUB_OFFLINE=1``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.reader import open_dataset

COMMIT = "0123456789abcdef0123456789abcdef01234567"


def _cached_repo(cache: Path, repo_id: str) -> Path:
    """An (empty) snapshot folder of dataset repo ``repo_id`` in hub cache ``cache``."""
    repo = cache / f"datasets--{repo_id.replace('/', '--')}"
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(COMMIT)
    snap = repo / "snapshots" / COMMIT
    snap.mkdir(parents=True)
    return snap


def _pull(cache: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HF_HUB_CACHE": str(cache), "HF_HUB_OFFLINE": "1"}
    return subprocess.run(
        [sys.executable, "-m", "graspsrl", "pull", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=Path(__file__).resolve().parents[2],
    )


def _same_frames(a: str | Path, b: str | Path) -> None:
    x, y = open_dataset(a), open_dataset(b)
    assert [e.checksum for e in x.episodes] == [e.checksum for e in y.episodes]
    for i in (0, x.num_frames - 1):
        assert all(np.array_equal(x.frame(i)[k], y.frame(i)[k]) for k in x.frame_arrays)


def test_push_lerobot_dry_run_exports_and_lists_lerobots_files(
    tiny_dataset: str, capsys: pytest.CaptureFixture[str]
) -> None:
    main(["push", tiny_dataset, "--repo-id", "me/tiny", "--format", "lerobot", "--dry-run",
          "--json"])  # fmt: skip
    plan = json.loads(capsys.readouterr().out)
    names = [f for f, _ in plan["files"]]
    assert plan["mode"] == "lerobot" and not plan["uploaded"]
    assert "meta/info.json" in names and any(n.startswith("data/") for n in names)
    assert not any(n.startswith("images/") for n in names)  # lerobot's staging stays home
    with pytest.raises(SystemExit) as info:
        main(["push", tiny_dataset, "--repo-id", "me/tiny", "--format", "csv", "--dry-run"])
    assert info.value.code == 2
    assert "unknown push format 'csv'" in capsys.readouterr().err


def test_pull_a_pushed_store_and_a_pushed_pack_from_the_hub_cache(
    tiny_dataset: str, tmp_path: Path
) -> None:
    cache = tmp_path / "hub"
    shutil.copytree(tiny_dataset, _cached_repo(cache, "me/tiny"), dirs_exist_ok=True)
    res = _pull(cache, "me/tiny", "--out", str(tmp_path / "store"))
    assert res.returncode == 0, res.stderr
    assert "pulled me/tiny (folder)" in res.stderr
    _same_frames(tiny_dataset, tmp_path / "store")

    from graspsrl.datasets.pack import pack

    packed = pack(tiny_dataset, tmp_path / "tiny.zip").out
    snap = _cached_repo(cache, "me/tiny-pack")
    for f in (packed, packed.with_name(packed.name + ".sha256")):
        shutil.copy(f, snap / f.name)
    res = _pull(cache, "me/tiny-pack", "--out", str(tmp_path / "from_pack"))
    assert res.returncode == 0, res.stderr
    _same_frames(tiny_dataset, tmp_path / "from_pack")

    res = _pull(cache, "me/absent", "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "pull me/absent failed" in res.stderr and not (tmp_path / "x").exists()
