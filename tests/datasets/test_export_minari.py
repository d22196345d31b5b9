"""Minari export: written by minari, loaded by ``minari.load_dataset``, equal to the source,
its env recovered in the dataset's own world."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.reader import open_dataset
from tests.datasets.synthetic import write_dataset

minari = pytest.importorskip("minari")


@pytest.fixture()
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _check_against_source(dataset, src: str) -> None:
    ds = open_dataset(src)
    episodes = list(dataset.iterate_episodes())
    assert len(episodes) == len(ds.episodes) == dataset.total_episodes
    for me, ep in zip(episodes, ds.episodes, strict=True):
        a = ds.episode_arrays(ep.index)
        n = ep.length
        assert me.id == ep.index and len(me) == n
        for key in ("rgb", "mask", "state"):  # x_0 .. x_T, lossless
            assert me.observations[key].dtype == a[key].dtype
            assert np.array_equal(me.observations[key], a[key])
        assert np.array_equal(me.actions, a["action"][:n])
        assert np.allclose(me.rewards, a["reward"][:n])
        terminated, _ = ds.terminated(ep.index)
        assert np.array_equal(me.terminations, terminated)
        assert np.array_equal(me.truncations, a["done"][:n] & ~terminated)
        assert bool(me.terminations[-1] or me.truncations[-1])  # every episode ends
        assert np.array_equal(me.infos["target_id"], np.full(n + 1, ep.target))
        assert np.array_equal(me.infos["gripper_pose"], a["truth/gripper_pose"])
        assert np.array_equal(me.infos["target_pose"], a["truth/target_pose"])
        assert np.array_equal(me.infos["grasped"], a["truth/grasped"])
        assert bool(me.infos["success"][-1]) == ep.success


def test_a_tiny_collection_exports_loads_and_recovers_its_env(
    tiny_dataset: str, minari_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    main(["export", "minari", tiny_dataset, "--out", "graspsrl/tiny-scripted-v0"])
    err = capsys.readouterr().err
    assert "minari.load_dataset('graspsrl/tiny-scripted-v0')" in err
    dataset = minari.load_dataset("graspsrl/tiny-scripted-v0")
    assert set(dataset.observation_space.spaces) == {"rgb", "mask", "state"}
    assert dataset.action_space.shape == (6,)
    _check_against_source(dataset, tiny_dataset)

    env = dataset.recover_environment()
    try:
        ds = open_dataset(tiny_dataset)
        world = ds.config["world"]
        cfg = env.unwrapped.config
        assert (cfg.width, cfg.height, cfg.num_objects, cfg.split) == (
            world["width"], world["height"], world["num_objects"], world["split"]
        )  # fmt: skip
        first = next(dataset.iterate_episodes())
        obs, info = env.reset(seed=int(ds.episodes[0].seed))  # the source's reset, replayed
        assert np.array_equal(obs["rgb"], first.observations["rgb"][0])
        assert info["target_id"] == first.infos["target_id"][0]
    finally:
        env.close()


def test_an_older_dataset_derives_terminations_and_counts_the_unknown(
    tmp_path: Path, minari_root: Path
) -> None:
    """Format < 1.4 (no ``terminated``): derived where the data allow, else a truncation."""
    import json

    from graspsrl.datasets import schema
    from graspsrl.datasets.export_minari import MinariExportConfig, export_minari

    src = tmp_path / "old"
    write_dataset(src, (6,))
    shutil.rmtree(src / "shards" / "w000" / "terminated")
    meta_file = src / "zarr.json"
    doc = json.loads(meta_file.read_text())
    doc["attributes"][schema.META_KEY]["format"] = "graspsrl.dataset/1.2"
    meta_file.write_text(json.dumps(doc))
    ds = open_dataset(src)
    unknown = sum(ds.terminated(k)[1] == "unknown" for k in range(len(ds.episodes)))
    r = export_minari(MinariExportConfig(dataset_id="test/old-v0"), src)
    assert r.episodes == 6 and r.unknown_terminations == unknown
    dataset = minari.load_dataset("test/old-v0")
    _check_against_source(dataset, str(src))
    if unknown:
        assert "cannot be told from a timeout" in dataset.storage.metadata["description"]


def test_bad_inputs_are_one_line_and_exit_2(
    tiny_dataset: str, tmp_path: Path, minari_root: Path, bad_input
) -> None:
    not_a_dataset = tmp_path / "plain"
    not_a_dataset.mkdir()
    cases = [
        ["export", "minari", str(not_a_dataset), "--out", "graspsrl/x-v0"],
        ["export", "minari", str(tmp_path / "missing"), "--out", "graspsrl/x-v0"],
        ["export", "minari", tiny_dataset, "--out", "no-version"],
        ["export", "minari", tiny_dataset, "--out", "graspsrl/x-v0", "--data-format", "csv"],
    ]
    for args in cases:
        bad_input(args)
    assert not (minari_root / "graspsrl" / "x-v0").exists()
