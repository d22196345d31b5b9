"""The fast read path: engines agree byte for byte, buffered shuffle yields every item once
per epoch, and no reader ever touches a frame past the committed ones."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import zarr

from graspsrl.datasets import open_dataset
from graspsrl.datasets.fastread import SlabReader, pick_engine
from graspsrl.datasets.torchdata import loader

ENGINES = ("tensorstore", "zarrs", "zarr")


def _digest(x: torch.Tensor) -> list[bytes]:
    return sorted(r.numpy().tobytes() for r in x)


@pytest.mark.parametrize("engine", ENGINES)
def test_engines_byte_identical(tiny_dataset: str, engine: str) -> None:
    ds = open_dataset(tiny_dataset)
    ref = np.stack([ds.level("L3", i) for i in range(ds.num_frames)])
    td = ds.torch_dataset("L3", engine=engine)
    order = np.random.default_rng(0).permutation(len(td))
    batch = td.__getitems__(order.tolist())
    assert batch["x"].dtype == torch.uint8
    assert np.array_equal(batch["x"].numpy(), ref[order])
    one = td[int(order[0])]
    assert np.array_equal(one["x"].numpy(), ref[order[0]])
    assert np.array_equal(one["state"].numpy(), ds.frame(int(order[0]))["state"])


@pytest.mark.parametrize("kind", ["frames", "transitions"])
def test_buffered_shuffle_every_item_once_per_epoch(tiny_dataset: str, kind: str) -> None:
    ds = open_dataset(tiny_dataset)
    exact = ds.torch_dataset("L3", kind=kind)
    ref = exact.__getitems__(list(range(len(exact))))
    stream = ds.torch_stream("L3", kind=kind, batch_size=8, buffer=24, unit_frames=16, seed=3)
    orders = []
    for epoch in (0, 1):
        stream.set_epoch(epoch)
        batches = list(loader(stream))
        assert all(b["x"].dtype == torch.uint8 for b in batches)
        x = torch.cat([b["x"] for b in batches])
        assert x.shape[0] == len(exact)
        assert _digest(x) == _digest(ref["x"])  # every item exactly once
        if kind == "transitions":
            assert _digest(torch.cat([b["x_next"] for b in batches])) == _digest(ref["x_next"])
        orders.append(torch.cat([b["episode"] for b in batches]))
    assert not torch.equal(orders[0], orders[1])  # reshuffled per epoch
    assert len(stream.units) > 24 // 16  # the buffer holds a fraction of the dataset


def test_persistent_workers_follow_set_epoch(tiny_dataset: str) -> None:
    """Two persistent spawned workers serve every frame once per epoch, each epoch in the
    order its seed deals: a new epoch reshuffles, the same epoch again repeats itself."""
    ds = open_dataset(tiny_dataset)
    stream = ds.torch_stream("L3", batch_size=8, buffer=16, unit_frames=8, seed=5)
    dl = loader(stream, workers=2)
    assert dl.persistent_workers
    ref = ds.torch_dataset("L3")
    every = ref.__getitems__(list(range(len(ref))))
    by_x = {every["x"][i].numpy().tobytes(): i for i in range(len(ref))}
    orders = {}
    for epoch in (0, 1, 2, 1):
        stream.set_epoch(epoch)
        batches = list(dl)
        x = torch.cat([b["x"] for b in batches])
        assert x.shape[0] == len(ref)
        assert _digest(x) == _digest(every["x"])
        for b in batches:  # a worker's batch is one shared block; its fields stay paired
            assert b["x"].is_shared() and b["x"].is_contiguous()
            assert b["state"].untyped_storage().data_ptr() == b["x"].untyped_storage().data_ptr()
            at = [by_x[row.numpy().tobytes()] for row in b["x"]]
            for key in ("state", "gripper_pos", "target_pos", "episode"):
                assert torch.equal(b[key], every[key][at]), key
        order = torch.cat([b["episode"] for b in batches])
        if epoch in orders:
            assert torch.equal(order, orders[epoch])  # the workers saw epoch 1 again
        orders[epoch] = order
    assert not torch.equal(orders[0], orders[1]) and not torch.equal(orders[1], orders[2])
    copied = copy.deepcopy(stream)
    assert copied.epoch == 1 and isinstance(copied._epoch, int)  # a copy holds the value


def _poison(path: Path) -> None:
    """Write 255 into every L3 row past an episode's committed frames (the rest of its
    slot) and garbage bytes where the next, uncommitted slot's shard would be."""
    ds = open_dataset(path)
    s = ds.slot_frames
    for shard in ds.shards:
        arr = zarr.open_array(zarr.storage.LocalStore(str(path)), path=f"shards/{shard}/levels/L3")
        eps = [e for e in ds.episodes if e.shard == shard]
        for e in eps:
            lo = e.slot * s + e.length + 1
            if lo < (e.slot + 1) * s:
                arr[lo : (e.slot + 1) * s] = 255
        nxt = len(eps)
        assert arr.shape[0] > (nxt + 1) * s  # pre-allocated beyond the committed slots
        arr[nxt * s : (nxt + 1) * s] = 255
        key = Path(path) / f"shards/{shard}/levels/L3/c/{nxt}/0/0/0"
        assert key.is_file()
        key.write_bytes(b"not a shard" * 7)


@pytest.mark.parametrize("engine", ENGINES)
def test_readers_never_read_past_committed_frames(
    tiny_dataset: str, tmp_path_factory: pytest.TempPathFactory, engine: str
) -> None:
    path = tmp_path_factory.getbasetemp() / "poisoned"
    if not path.exists():
        shutil.copytree(tiny_dataset, path)
        _poison(path)
    clean = open_dataset(tiny_dataset)
    ref = np.stack([clean.level("L3", i) for i in range(clean.num_frames)])
    ds = open_dataset(path)
    reader = SlabReader(ds, engine)
    for ep in ds.episodes:
        x = reader.episode(ep, "levels/L3")
        assert np.array_equal(x, ref[ep.start : ep.start + ep.length + 1])
    for kind in ("frames", "transitions"):
        td = ds.torch_dataset("L3", kind=kind, engine=engine)
        got = td.__getitems__(list(range(len(td))))
        want = clean.torch_dataset("L3", kind=kind).__getitems__(list(range(len(td))))
        for key in want.stacked:
            assert torch.equal(got[key], want[key]), key
        stream = ds.torch_stream("L3", kind=kind, batch_size=8, buffer=16, engine=engine)
        x = torch.cat([b["x"] for b in loader(stream)])
        assert _digest(x) == _digest(want["x"])


def test_engine_choice_and_fallback_note(tiny_dataset: str, tmp_path: Path) -> None:
    assert pick_engine(tiny_dataset)[0] == "tensorstore"
    assert pick_engine("http://127.0.0.1:1/data") == ("tensorstore", "tensorstore")
    engine, note = pick_engine("s3://bucket/data")
    assert engine == "zarr" and "fallback" in note
    packed = tmp_path / "d.zip"
    packed.write_bytes(b"")
    assert pick_engine(str(packed))[0] == "zarr"


def test_views_keep_their_episodes_when_a_worker_reopens_a_grown_dataset(tmp_path: Path) -> None:
    """A DataLoader worker unpickles the view and reopens the store; episodes committed
    since (a collection still running) shift the positions of the later shards' episodes,
    and the worker must still serve the parent's items."""
    import pickle

    from graspsrl.datasets.writer import ShardWriter

    from .synthetic import SLOT, H, W, make_episode, write_dataset

    write_dataset(tmp_path / "d", (3, 2))
    ds = open_dataset(tmp_path / "d")
    views = {
        kind: (
            ds.torch_dataset(None, kind=kind),
            ds.torch_stream(None, kind=kind, batch_size=4, buffer=8, unit_frames=6, seed=1),
        )
        for kind in ("frames", "transitions")
    }
    want = {
        kind: (td.__getitems__(list(range(len(td)))), list(st)) for kind, (td, st) in views.items()
    }
    w = ShardWriter(tmp_path / "d", worker=0, height=H, width=W, slot_frames=SLOT, max_objects=4)
    w.append(make_episode(7, length=4))  # shard w000 grows: w001's episodes move up one
    assert len(open_dataset(tmp_path / "d").episodes) == len(ds.episodes) + 1
    for kind, (td, st) in views.items():
        td2, st2 = pickle.loads(pickle.dumps(td)), pickle.loads(pickle.dumps(st))
        got = td2.__getitems__(list(range(len(td2))))
        assert len(td2) == len(td)
        for key, value in want[kind][0].items():
            assert torch.equal(got[key], value), (kind, key)
        batches = list(st2)
        assert len(batches) == len(want[kind][1])
        for b, ref in zip(batches, want[kind][1], strict=True):
            for key, value in ref.items():
                assert torch.equal(b[key], value), (kind, key)
