"""``srl encode``: cached latents beside the levels (or in a side store), used by the prefill."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.collect import world_config
from graspsrl.datasets import open_dataset
from graspsrl.datasets.pack import pack
from graspsrl.srl import load_encoder
from graspsrl.srl.encode import encode, find_latents, run_id


def test_encode_writes_latents_and_prefill_uses_them(
    srl_run, tiny_dataset: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import graspsrl.rl.agent.prefill as prefill

    run = srl_run("ae").run_dir
    data = tmp_path / "data"
    shutil.copytree(tiny_dataset, data)
    ds = open_dataset(data)
    result = encode(run, data)
    rid = run_id(run)
    assert result.run_id == rid and result.frames == ds.num_frames
    assert Path(result.store) == data
    assert (data / f"shards/{ds.episodes[0].shard}/latents/{rid}/zarr.json").is_file()
    assert encode(run, data).frames == 0  # idempotent
    cached = find_latents(open_dataset(data), run, "L3")
    assert cached is not None and cached.run_id == rid
    info = cached.info(ds.episodes[0].shard)
    assert info["run"] == str(Path(run).resolve()) and info["config"]["model"] == "ae"

    enc = load_encoder(run)
    ep = ds.episodes[-1]
    images = ds.episode_arrays(ep.index, ["levels/L3"])["levels/L3"]
    with torch.no_grad():
        want = enc(torch.from_numpy(images)).numpy()
    np.testing.assert_allclose(cached.episode(ep), want, rtol=1e-5, atol=1e-5)

    def no_encoder(desc):  # the prefill must not encode when the cache holds the run
        raise AssertionError("encoded although latents are cached")

    monkeypatch.setattr(prefill, "load_frozen", no_encoder)
    from graspsrl.rl.run import EncoderDesc

    desc = EncoderDesc(kind="srl", run=str(run))
    rows = list(prefill.prefill_episodes(ds, desc, "L3", world_config("tiny"), any_object=False))
    last = rows[-1].transitions
    np.testing.assert_allclose(last["latent"], want[:-1], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(last["next_latent"], want[1:], rtol=1e-5, atol=1e-5)

    # A read-only source (a zip pack) gets a local side store keyed by the dataset id.
    monkeypatch.setenv("GRASPSRL_CACHE", str(tmp_path / "cache"))
    packed = tmp_path / "d.zip"
    pack(tiny_dataset, packed)
    zds = open_dataset(str(packed))
    assert find_latents(zds, run) is None
    side = encode(run, str(packed))
    assert Path(side.store) == tmp_path / "cache" / "latents" / zds.id
    again = find_latents(open_dataset(str(packed)), run)
    assert again is not None and again.where == "side store"
    np.testing.assert_allclose(again.episode(zds.episodes[-1]), want, rtol=1e-5, atol=1e-5)
