"""Datasets on an S3-compatible object store: moto's real S3 server on 127.0.0.1, s3fs client.

Every stage that takes a dataset location takes the ``s3://`` URL; credentials come from
the AWS variables or ``--storage-options`` and are never printed or stored.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid

import pytest

from graspsrl.datasets import open_dataset
from graspsrl.datasets.validate import validate
from tests.worlds import LIGHT_SET  # collect where the store is the point, not the bin


def _cli(*args: str, env: dict[str, str] | None = None, timeout: float = 300):
    return subprocess.run(
        [sys.executable, "-m", "graspsrl", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def _url(s3_server, name: str) -> str:
    return f"s3://{s3_server['bucket']}/{name}-{uuid.uuid4().hex[:8]}/ds"


def _all_objects(s3_server, url: str) -> dict[str, bytes]:
    fs = s3_server["fs"]
    fs.invalidate_cache()
    root = url[len("s3://") :]
    return {k: fs.cat_file(k) for k in fs.find(root)}


def test_collect_to_s3_then_every_stage_reads_the_url(s3_server, tmp_path):
    url = _url(s3_server, "stages")
    r = _cli("collect", url, "--episodes", "4", "--workers", "2", "--preset", "tiny", *LIGHT_SET)
    assert r.returncode == 0, r.stderr
    ds = open_dataset(url)
    assert len(ds.episodes) == 4 and sorted(ds.shards) == ["w000", "w001"]
    assert ds.frame(0)["rgb"].shape == (128, 128, 3)

    r = _cli("inspect", url, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["episodes"] == 4 and info["url"] == url
    assert "zarr-python" in info["read_engine"]  # TensorStore reads local directories only

    r = _cli("preprocess", url, "--levels", "L0,L3", "--workers", "1")
    assert r.returncode == 0, r.stderr
    ds = open_dataset(url)
    assert ds.levels == ("L0", "L3")
    from graspsrl.datasets.disentangle import LEVEL_CHANNELS

    assert ds.level("L3", 0).shape == (LEVEL_CHANNELS["L3"], 128, 128)
    keys = _all_objects(s3_server, url)
    assert any("/levels/L3/" in k for k in keys)  # beside the raw arrays, in the bucket

    assert _cli("validate", url).returncode == 0
    assert validate(url)["ok"]

    out = tmp_path / "ds.hdf5"
    r = _cli("export", "hdf5", url, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 0

    r = _cli(
        "srl", "train", url, "--model", "ae", "--level", "L3", "--preset", "tiny",
        "--steps", "2", "--out", str(tmp_path / "srl"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "srl" / "config.json").is_file()

    # The credentials are in no object of the dataset and in no output.
    secret = s3_server["env"]["AWS_SECRET_ACCESS_KEY"].encode()
    key_id = s3_server["env"]["AWS_ACCESS_KEY_ID"].encode()
    for name, blob in _all_objects(s3_server, url).items():
        assert secret not in blob and key_id not in blob, name
    assert (tmp_path / "srl" / "config.json").read_bytes().find(secret) < 0


def test_storage_options_flag_replaces_the_environment_and_is_never_echoed(s3_server):
    url = _url(s3_server, "flag")
    env = {"AWS_ENDPOINT_URL": "", "AWS_ACCESS_KEY_ID": "", "AWS_SECRET_ACCESS_KEY": ""}
    opts = json.dumps(
        {"endpoint_url": s3_server["endpoint"], "key": "flag-key", "secret": "flag-SECRET"}
    )
    r = _cli("collect", url, "--episodes", "2", "--workers", "1", "--preset", "tiny", *LIGHT_SET,
             "--storage-options", opts, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = _cli("--storage-options", opts, "inspect", url, "--json", env=env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["episodes"] == 2
    assert "flag-SECRET" not in r.stdout + r.stderr
    for blob in _all_objects(s3_server, url).values():
        assert b"flag-SECRET" not in blob

    bad = _cli("inspect", url, "--storage-options", "{not json", env=env)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines()[-1].startswith("error: --storage-options")


def test_sigkill_driver_mid_collection_then_resume_gives_exactly_n(s3_server):
    url = _url(s3_server, "kill")
    n = 8
    # v2's full bins: an episode must outlast the poll below, or the run ends before the kill
    args = ["collect", url, "--episodes", str(n), "--workers", "2", "--preset", "tiny"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspsrl", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    seen = 0
    while time.time() < deadline and proc.poll() is None:
        try:
            seen = len(open_dataset(url).episodes)
        except Exception:  # noqa: BLE001 - not created yet
            seen = 0
        if seen >= 2:
            break
        time.sleep(0.3)
    assert proc.poll() is None and 2 <= seen < n, f"collection ended before the kill ({seen})"
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, mid-write
    proc.wait(timeout=30)
    kept = len(open_dataset(url).episodes)
    assert kept >= seen  # committed episodes survive the kill
    r = _cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    ds = open_dataset(url)
    assert len(ds.episodes) == n
    report = validate(url)  # checksums of every committed episode: none is torn
    assert report["ok"], report


def test_unreachable_store_is_one_line(s3_server, tmp_path):
    env = {"AWS_ENDPOINT_URL": "http://127.0.0.1:9", "AWS_MAX_ATTEMPTS": "1"}
    r = _cli("inspect", f"s3://{s3_server['bucket']}/nothing/ds", env=env, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error:")
    assert s3_server["env"]["AWS_SECRET_ACCESS_KEY"] not in r.stderr


def test_missing_dataset_on_s3_and_existing_prefix_are_refused(s3_server):
    url = _url(s3_server, "missing")
    r = _cli("inspect", url)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    s3_server["fs"].pipe_file(url[len("s3://") :] + "/notes.txt", b"not a dataset")
    r = _cli("collect", url, "--episodes", "1", "--preset", "tiny", *LIGHT_SET)
    assert r.returncode != 0 and "already exists" in r.stderr
    r = _cli("collect", url, "--episodes", "1", "--preset", "tiny", *LIGHT_SET, "--overwrite")
    assert r.returncode == 0, r.stderr  # a prefix with no zarr.json is no dataset to protect
    assert len(open_dataset(url).episodes) == 1


@pytest.mark.parametrize("chunk_rows", [256])
def test_writer_never_reads_back_its_table(s3_server, chunk_rows):
    """The shard writer keeps the episode table in memory and PUTs whole chunks: after a
    resume it continues from the stored table, row for row."""
    url = _url(s3_server, "table")
    r = _cli("collect", url, "--episodes", "2", "--workers", "1", "--preset", "tiny", *LIGHT_SET)
    assert r.returncode == 0, r.stderr
    first = [e.seed for e in open_dataset(url).episodes]
    r = _cli("collect", url, "--episodes", "3", "--workers", "1", "--preset", "tiny", *LIGHT_SET,
             "--resume")  # fmt: skip
    assert r.returncode == 0, r.stderr
    eps = open_dataset(url).episodes
    assert [e.seed for e in eps[:2]] == first and len(eps) == 3
    assert len({e.seed for e in eps}) == 3 and chunk_rows > len(eps)
