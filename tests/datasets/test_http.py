"""Read-only access over HTTP: a real aiohttp static server on loopback, no listings."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.cli.main import main
from graspsrl.datasets import open_dataset, schema
from graspsrl.datasets.inspection import summary
from graspsrl.datasets.validate import validate
from graspsrl.errors import DatasetError
from tests.datasets.http_server import StaticServer


@pytest.fixture(scope="module")
def served(tiny_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("www")
    shutil.copytree(tiny_dataset, root / "ds.zarr")
    with StaticServer(root) as srv:
        yield srv, root


def _cli_json(capsys, *argv: str) -> dict:
    capsys.readouterr()
    main(list(argv))
    return json.loads(capsys.readouterr().out)


def test_inspect_over_http_agrees_with_local_but_url(served, capsys) -> None:
    srv, root = served
    url = f"{srv.url}/ds.zarr"
    remote = _cli_json(capsys, "inspect", url, "--json")
    local = _cli_json(capsys, "inspect", str(root / "ds.zarr"), "--json")
    assert remote.pop("url") == url and local.pop("url") == str(root / "ds.zarr")
    # TensorStore reads both (its http kvstore over the same Range requests)
    assert remote["read_engine"] == local["read_engine"] == "tensorstore"
    assert remote == local
    assert remote["levels"] == ["L0", "L1", "L2", "L3"] and remote["bytes_per_frame"] > 0


def test_frames_levels_and_validate_over_http_without_listings(served) -> None:
    srv, root = served
    srv.reset()
    remote = open_dataset(f"{srv.url}/ds.zarr")
    local = open_dataset(root / "ds.zarr")
    assert remote.episodes == local.episodes and remote.levels == local.levels
    for i in (0, remote.num_frames // 2, remote.num_frames - 1):
        a, b = remote.frame(i), local.frame(i)
        assert all(np.array_equal(a[k], b[k]) for k in a)
        assert np.array_equal(remote.level("L3", i), local.level("L3", i))
    assert 403 not in srv.statuses  # nothing asked the server for a directory listing
    assert any(s == 206 for s in srv.statuses)  # chunks come as Range responses
    assert validate(f"{srv.url}/ds.zarr") == {**validate(str(root / "ds.zarr"))}


def test_view_and_export_over_http(served, tmp_path, capsys) -> None:
    srv, _ = served
    url = f"{srv.url}/ds.zarr"
    main(["view", url, "--episode", "0", "--out", str(tmp_path / "ep.png")])
    assert (tmp_path / "ep.png").stat().st_size > 0
    main(["export", "hdf5", url, "--out", str(tmp_path / "d.hdf5"), "--episodes", "0:2"])
    import h5py

    with h5py.File(tmp_path / "d.hdf5") as f:
        assert len(f["data"]) == 2


def test_srl_train_reads_over_http(served, tmp_path) -> None:
    srv, _ = served
    main(["srl", "train", f"{srv.url}/ds.zarr", "--model", "ae", "--level", "L1",
          "--out", str(tmp_path / "run"), "--steps", "2", "--workers", "0"])  # fmt: skip
    assert any((tmp_path / "run").iterdir())


def test_a_dataset_without_manifest_over_http_fails_in_one_line(served, capsys) -> None:
    srv, root = served
    old = root / "old.zarr"
    shutil.copytree(root / "ds.zarr", old)
    meta = json.loads((old / "zarr.json").read_text())
    del meta["attributes"][schema.META_KEY][schema.MANIFEST]
    (old / "zarr.json").write_text(json.dumps(meta))
    assert open_dataset(old).shards  # locally it is listed
    with pytest.raises(DatasetError, match="no shard manifest"):
        open_dataset(f"{srv.url}/old.zarr")
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", f"{srv.url}/missing.zarr"])
    assert exit_info.value.code != 0
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_manifest_and_shard_bytes_are_written_at_commit(tiny_dataset) -> None:
    ds = open_dataset(tiny_dataset)
    assert ds.meta[schema.MANIFEST] == list(ds.shards)
    for shard in ds.shards:
        rec = ds.shard_info(shard)["bytes"]
        on_disk = sum(
            f.stat().st_size
            for f in (Path(tiny_dataset) / "shards" / shard / "rgb" / "c").rglob("*")
            if f.is_file()
        )
        assert rec["rgb"] == on_disk
    assert summary(tiny_dataset)["bytes_per_frame"] > 0


def test_slab_reads_over_http_match_local_through_tensorstore(served, monkeypatch) -> None:
    """The fast reader's batches over HTTP are the local bytes, via TensorStore's http
    kvstore (Range requests, no listings); with fsspec options set for the URL (headers,
    auth, which TensorStore would not send) it falls back to zarr-python and says so."""
    srv, root = served
    url = f"{srv.url}/ds.zarr"
    remote, local = open_dataset(url), open_dataset(root / "ds.zarr")
    a, b = remote.torch_dataset("L3"), local.torch_dataset("L3")
    order = np.random.default_rng(1).permutation(len(a)).tolist()
    assert a.reader.engine == "tensorstore"
    srv.reset()
    got = a.__getitems__(order)
    assert 403 not in srv.statuses and any(s == 206 for s in srv.statuses)
    want = b.__getitems__(order)
    assert all(torch.equal(got[k], want[k]) for k in want.stacked)
    monkeypatch.setenv("GRASPSRL_STORAGE_OPTIONS", '{"headers": {"X-Token": "t"}}')
    fallback = open_dataset(url).torch_dataset("L3")
    assert fallback.reader.engine == "zarr" and "fallback" in fallback.reader.note
    assert torch.equal(fallback.__getitems__(order[:8])["x"], want["x"][:8])
