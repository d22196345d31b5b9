"""A plain ``DataLoader(..., num_workers=2)`` over ``ds.torch_dataset`` and ``ds.torch_stream``
works under both start methods, ``fork`` (Linux's default, where TensorStore cannot run in a
worker forked after the parent used it: the worker reads with zarr-python) and ``spawn``."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from graspsrl.datasets import open_dataset
from graspsrl.datasets.fastread import FORK_NOTE, pick_engine


def _rows(x: torch.Tensor) -> list[bytes]:
    return sorted(r.numpy().tobytes() for r in x)


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_plain_dataloaders_with_workers_read_every_item(tiny_dataset: str, method: str) -> None:
    ds = open_dataset(tiny_dataset)
    td = ds.torch_dataset("L3")
    want = td.__getitems__(list(range(len(td))))  # the parent reads first (TensorStore)
    assert pick_engine(tiny_dataset)[0] == "tensorstore"

    got = list(DataLoader(td, batch_size=8, shuffle=True, num_workers=2,
                          multiprocessing_context=method))  # fmt: skip
    x = torch.cat([b["x"] for b in got])
    assert x.dtype == torch.uint8 and x.shape == want["x"].shape
    assert _rows(x) == _rows(want["x"])  # every frame once, bytes equal
    assert torch.equal(
        torch.sort(torch.cat([b["episode"] for b in got])).values,
        torch.sort(want["episode"]).values,
    )

    stream = ds.torch_stream("L3", batch_size=8, buffer=16)
    batches = list(DataLoader(stream, batch_size=None, num_workers=2,
                              multiprocessing_context=method))  # fmt: skip
    assert _rows(torch.cat([b["x"] for b in batches])) == _rows(want["x"])


def test_a_worker_forked_after_tensorstore_reads_with_zarr(tiny_dataset: str) -> None:
    ds = open_dataset(tiny_dataset)
    ds.torch_dataset("L3")[0]  # TensorStore runs in this process
    with multiprocessing.get_context("fork").Pool(1) as pool:
        engine, note = pool.apply(pick_engine, (tiny_dataset,))
    assert (engine, note) == ("zarr", FORK_NOTE)
    assert pick_engine(tiny_dataset)[0] == "tensorstore"  # here it still runs


def test_a_batch_is_items_and_stacked_tensors(tiny_dataset: str) -> None:
    td = open_dataset(tiny_dataset).torch_dataset("L3", kind="transitions")
    batch = td.__getitems__([3, 0, 5])
    assert len(batch) == 3 and batch["x"].shape == (3, 12, 128, 128)
    item = batch[1]
    assert set(item) == set(batch.keys()) and torch.equal(item["x"], td[0]["x"])
    assert np.array_equal(batch["action"][2].numpy(), td[5]["action"].numpy())
