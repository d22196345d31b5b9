"""robomimic-layout HDF5 export: structure, and a round trip equal to the source."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.export_hdf5 import (
    ENV_NAME,
    HDF5ExportConfig,
    demo_name,
    export_hdf5,
    split_episodes,
)
from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
from graspsrl.datasets.reader import open_dataset
from graspsrl.errors import ConfigError, DatasetError
from tests.datasets.synthetic import write_dataset


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> str:
    """5 synthetic episodes (32² frames, random masks) in 2 shards with L2 and L3."""
    path = tmp_path_factory.mktemp("syn") / "data"
    write_dataset(path, (3, 2))
    preprocess(PreprocessConfig(levels=("L2", "L3"), workers=1), path)
    return str(path)


def _assert_round_trip(f: h5py.File, src: str, levels: tuple[str, ...]) -> None:
    """Every demo equals its source episode: obs x_t, next_obs x_{t+1}, actions, rewards, dones."""
    ds = open_dataset(src)
    data = f["data"]
    assert sorted(data.keys(), key=lambda n: int(n[5:])) == [
        demo_name(e.index) for e in ds.episodes
    ]
    assert data.attrs["total"] == sum(e.length for e in ds.episodes)
    for ep in ds.episodes:
        g = data[demo_name(ep.index)]
        n = ep.length
        assert g.attrs["num_samples"] == n
        assert (g.attrs["episode"], bool(g.attrs["success"]), g.attrs["seed"]) == (
            ep.index,
            ep.success,
            ep.seed,
        )
        assert json.loads(g.attrs["objects"]) == list(ep.objects)
        src_arrs = ds.episode_arrays(
            ep.index,
            ("rgb", "mask", "state", "action", "reward", "done")
            + tuple(f"levels/{lv}" for lv in levels),
        )
        frames = {
            "agentview_image": src_arrs["rgb"],
            "mask": src_arrs["mask"],
            "state": src_arrs["state"],
        }
        frames |= {lv: src_arrs[f"levels/{lv}"].transpose(0, 2, 3, 1) for lv in levels}
        assert sorted(g["obs"].keys()) == sorted(frames) == sorted(g["next_obs"].keys())
        for key, x in frames.items():
            assert g[f"obs/{key}"].dtype == x.dtype
            np.testing.assert_array_equal(g[f"obs/{key}"][:], x[:n])
            np.testing.assert_array_equal(g[f"next_obs/{key}"][:], x[1 : n + 1])
        np.testing.assert_array_equal(g["actions"][:], src_arrs["action"][:n])
        np.testing.assert_array_equal(g["rewards"][:], src_arrs["reward"][:n])
        np.testing.assert_array_equal(g["dones"][:], src_arrs["done"][:n].astype(np.uint8))
        assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0  # episode boundary


@pytest.mark.parametrize("compression", ["gzip", "lzf", "none"])
def test_round_trip_equals_source(synthetic, tmp_path, compression):
    out = tmp_path / "d.hdf5"
    r = export_hdf5(HDF5ExportConfig(compression=compression), synthetic, out)
    assert r.keys == ("agentview_image", "mask", "state", "L2", "L3")  # every materialized level
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.hdf5"]  # no partial file left
    with h5py.File(out, "r") as f:
        _assert_round_trip(f, synthetic, ("L2", "L3"))
        image = f["data/demo_0/obs/agentview_image"]
        assert image.chunks == (1, 32, 32, 3)
        assert image.compression == (None if compression == "none" else compression)


def test_real_dataset_round_trip_and_robomimic_attrs(tiny_dataset, tmp_path):
    out = tmp_path / "tiny.hdf5"
    r = export_hdf5(HDF5ExportConfig(levels=("L3",)), tiny_dataset, out)
    ds = open_dataset(tiny_dataset)
    assert (r.demos, r.samples) == (len(ds.episodes), ds.num_frames - len(ds.episodes))
    with h5py.File(out, "r") as f:
        _assert_round_trip(f, tiny_dataset, ("L3",))
        env_args = json.loads(f["data"].attrs["env_args"])
        assert env_args["env_name"] == ENV_NAME and env_args["type"] == 2
        assert env_args["env_kwargs"]["height"] == 128
        assert json.loads(f["data"].attrs["graspsrl"])["source"] == tiny_dataset
        train = [n.decode() for n in f["mask/train"][:]]
        valid = [n.decode() for n in f["mask/valid"][:]]
    assert sorted(train + valid, key=lambda n: int(n[5:])) == [demo_name(k) for k in range(8)]
    assert len(valid) == 1 and (tuple(train), tuple(valid)) == (r.train, r.valid)


def test_split_is_deterministic_and_by_episode():
    assert split_episodes(10, 0.1, 0) == split_episodes(10, 0.1, 0)
    train, valid = split_episodes(10, 0.2, 3)
    assert (
        len(valid) == 2 and sorted(train + valid) == list(range(10)) and not set(train) & set(valid)
    )
    assert split_episodes(10, 0.2, 4) != (train, valid)  # another seed, another split
    assert split_episodes(1, 0.1, 0) == ([0], [])  # one episode: nothing to validate on
    assert len(split_episodes(3, 0.1, 0)[1]) == 1  # a positive fraction gives at least one
    assert split_episodes(5, 0.0, 0) == ([0, 1, 2, 3, 4], [])


def test_rl_run_source(synthetic, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    shutil.copytree(synthetic, run / "episodes")
    r = export_hdf5(HDF5ExportConfig(levels=()), run, tmp_path / "run.hdf5")
    assert r.keys == ("agentview_image", "mask", "state") and r.demos == 5


def test_errors(synthetic, tmp_path, capsys):
    with pytest.raises(DatasetError, match="level L0 is not materialized"):
        export_hdf5(HDF5ExportConfig(levels=("L0",)), synthetic, tmp_path / "x.hdf5")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ConfigError, match="unknown compression"):
        HDF5ExportConfig(compression="zstd")
    with pytest.raises(ConfigError, match="valid_fraction"):
        HDF5ExportConfig(valid_fraction=1.0)
    existing = tmp_path / "e.hdf5"
    existing.write_bytes(b"keep me")
    for argv, msg in [
        (["export", "hdf5", synthetic, "--out", str(existing)], "already exists"),
        (
            ["export", "hdf5", str(tmp_path / "none"), "--out", str(tmp_path / "n.hdf5")],
            "source not found",
        ),
        (
            ["export", "hdf5", synthetic, "--out", str(tmp_path / "n.hdf5"), "--levels", "L1"],
            "not materialized",
        ),
    ]:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err.strip()
        assert exc.value.code == 2 and len(err.splitlines()) == 1 and msg in err, err
    assert existing.read_bytes() == b"keep me"


def test_cli_writes_the_file(synthetic, tmp_path, capsys):
    out = Path(tmp_path / "cli.hdf5")
    main(["export", "hdf5", synthetic, "--out", str(out), "--levels", "L3", "--compression", "lzf"])
    assert "exported 5 demos" in capsys.readouterr().err
    with h5py.File(out, "r") as f:
        assert sorted(f["data/demo_0/obs"].keys()) == ["L3", "agentview_image", "mask", "state"]
        assert f["data/demo_0/obs/L3"].shape[1:] == (128, 128, 12)
