"""Writer → reader round trips on synthetic episodes (real Zarr stores, no simulator)."""

from __future__ import annotations

import shutil

import fsspec
import numpy as np
import pytest

from graspsrl.datasets import open_dataset
from graspsrl.datasets.validate import validate
from graspsrl.datasets.writer import ShardWriter
from graspsrl.errors import DatasetError

from .synthetic import SLOT, H, W, make_episode, write_dataset


def test_round_trip_frames_and_table(tmp_path):
    eps = write_dataset(tmp_path / "d")
    ds = open_dataset(tmp_path / "d")
    assert [e.shard for e in ds.episodes] == ["w000"] * 3 + ["w001"] * 2
    assert ds.num_frames == sum(e.length + 1 for e in eps)
    for rec, ep in zip(ds.episodes, eps, strict=True):
        assert rec.length == ep.length and rec.success == ep.success and rec.target == ep.target
        assert rec.objects == (3, 4, 5)
        for t in range(ep.length + 1):
            f = ds.frame(rec.start + t)
            np.testing.assert_array_equal(f["rgb"], ep.rgb[t])
            np.testing.assert_array_equal(f["mask"], ep.mask[t])
            if t < ep.length:
                np.testing.assert_array_equal(f["action"], ep.action[t])
                assert bool(f["done"]) == bool(ep.done[t])
            else:  # the terminal observation frame
                assert bool(f["done"]) and not f["action"].any()
    assert validate(str(tmp_path / "d"))["ok"]


def test_transitions_cover_every_step_including_the_last(tmp_path):
    eps = write_dataset(tmp_path / "d")
    ds = open_dataset(tmp_path / "d")
    trs = list(ds.transitions())
    assert len(trs) == sum(e.length for e in eps)
    k = 0
    for i, ep in enumerate(eps):
        for t in range(ep.length):
            tr = trs[k]
            k += 1
            assert tr.episode == i
            np.testing.assert_array_equal(tr.obs, ep.rgb[t])
            np.testing.assert_array_equal(tr.next_obs, ep.rgb[t + 1])
            np.testing.assert_array_equal(tr.action, ep.action[t])
            assert tr.done == (t == ep.length - 1)


def test_uncommitted_rows_are_invisible_and_overwritten(tmp_path):
    path = tmp_path / "d"
    write_dataset(path, (2,))
    w = ShardWriter(path, worker=0, height=H, width=W, slot_frames=SLOT, max_objects=4)
    # A writer killed after its frames but before its commit record: simulate by writing
    # frames of slot 2 directly, without bumping `committed`.
    junk = make_episode(999).frames(SLOT)
    for name, buf in junk.items():
        w._arrays[name][2 * SLOT : 3 * SLOT] = buf
    ds = open_dataset(path)
    assert len(ds.episodes) == 2
    ep = make_episode(7)
    w2 = ShardWriter(path, worker=0, height=H, width=W, slot_frames=SLOT, max_objects=4)
    assert w2.committed == 2
    w2.append(ep)
    ds = open_dataset(path)
    assert len(ds.episodes) == 3
    np.testing.assert_array_equal(ds.frame(ds.episodes[2].start)["rgb"], ep.rgb[0])
    assert validate(str(path))["ok"]


@pytest.mark.parametrize("scheme", ["file", "memory"])
def test_opens_from_fsspec_urls(tmp_path, scheme):
    path = tmp_path / "d"
    eps = write_dataset(path, (2,))
    if scheme == "file":
        url = f"file://{path}"
    else:
        fs = fsspec.filesystem("memory")
        for f in path.rglob("*"):
            if f.is_file():
                fs.pipe(f"/mem-{tmp_path.name}/{f.relative_to(path)}", f.read_bytes())
        url = f"memory:///mem-{tmp_path.name}"
    ds = open_dataset(url)
    assert len(ds.episodes) == 2
    np.testing.assert_array_equal(ds.frame(0)["rgb"], eps[0].rgb[0])


def test_torch_dataset_of_raw_frames_and_transitions(tmp_path):
    eps = write_dataset(tmp_path / "d", (2,))
    ds = open_dataset(tmp_path / "d")
    frames = ds.torch_dataset(level=None, kind="frames")
    assert len(frames) == sum(e.length + 1 for e in eps)
    item = frames[0]
    assert tuple(item["x"].shape) == (H, W, 3) and item["state"].shape == (2,)
    trs = ds.torch_dataset(level=None, kind="transitions", episodes=[1])
    assert len(trs) == eps[1].length
    it = trs[0]
    np.testing.assert_array_equal(it["x_next"].numpy(), eps[1].rgb[1])
    np.testing.assert_array_equal(it["action"].numpy(), eps[1].action[0])


def test_missing_level_is_a_one_line_error(tmp_path):
    write_dataset(tmp_path / "d", (1,))
    ds = open_dataset(tmp_path / "d")
    with pytest.raises(DatasetError, match="level L3 is not materialized"):
        ds.torch_dataset(level="L3")


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        open_dataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a graspsrl dataset"):
        open_dataset(tmp_path / "empty")


def _chunk_files(path, name):
    return sorted(p for p in (path / "shards" / "w000" / name).rglob("c/*") if p.is_file())


def test_validate_reports_zeroed_and_truncated_chunks(tmp_path):
    path = tmp_path / "d"
    write_dataset(path, (3,))
    files = sorted(
        p for p in (path / "shards/w000/rgb").rglob("*") if p.is_file() and p.name != "zarr.json"
    )
    assert files, "expected shard files"
    files[0].write_bytes(b"\0" * files[0].stat().st_size)  # zeroed shard of episode 0
    data = files[1].read_bytes()
    files[1].write_bytes(data[: len(data) // 2])  # truncated shard of episode 1
    report = validate(str(path))
    assert not report["ok"]
    text = "\n".join(report["problems"])
    assert "episode 0" in text and "episode 1" in text and "episode 2" not in text


def test_validate_reports_missing_array(tmp_path):
    path = tmp_path / "d"
    write_dataset(path, (1,))
    shutil.rmtree(path / "shards/w000/mask")
    report = validate(str(path))
    assert not report["ok"] and any("mask" in p for p in report["problems"])


def test_a_shard_group_killed_during_creation_is_invisible_and_recreated(tmp_path):
    import zarr

    path = tmp_path / "d"
    write_dataset(path, (2,))
    root = zarr.open_group(zarr.storage.LocalStore(str(path)), mode="r+")
    half = root["shards"].create_group("w001")  # created, but killed before its attrs
    half.create_array("rgb", shape=(6, H, W, 3), dtype="uint8")
    ds = open_dataset(path)
    assert ds.shards == ("w000",) and len(ds.episodes) == 2
    assert validate(str(path))["ok"]
    w = ShardWriter(path, worker=1, height=H, width=W, slot_frames=SLOT, max_objects=4)
    w.append(make_episode(5))
    assert len(open_dataset(path).episodes) == 3
