"""Merging datasets collected with different seeds; subsets; mismatches refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets import open_dataset, schema
from graspsrl.datasets.merge import parse_range
from graspsrl.datasets.validate import validate
from graspsrl.errors import ConfigError


@pytest.fixture(scope="module")
def other(other_dataset: str) -> str:
    """The second tiny dataset (tests/conftest.py: another seed, 3 episodes)."""
    return other_dataset


@pytest.fixture(scope="module")
def merged(tiny_dataset, other, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("merged") / "both"
    main(["merge", tiny_dataset, other, "--out", str(out)])
    return out


def test_merge_adds_up_validates_and_copies_frames_exactly(tiny_dataset, other, merged):
    a, b, c = open_dataset(tiny_dataset), open_dataset(other), open_dataset(merged)
    assert validate(str(merged))["ok"]
    assert len(c.episodes) == len(a.episodes) + len(b.episodes)
    assert c.num_frames == a.num_frames + b.num_frames
    assert sum(e.success for e in c.episodes) == sum(e.success for e in a.episodes + b.episodes)
    assert c.levels == ("L0", "L1", "L2", "L3")
    assert len(c.shards) == len(a.shards) + len(b.shards)
    pairs = [(a, k) for k in range(len(a.episodes))] + [(b, k) for k in range(len(b.episodes))]
    for j, (src, k) in enumerate(pairs):
        x, y = src.episode_arrays(k), c.episode_arrays(j)
        assert all(np.array_equal(x[n], y[n]) for n in x)
        assert c.episodes[j].checksum == src.episodes[k].checksum
    last = c.episodes[-1].start
    assert np.array_equal(c.level("L3", last), b.level("L3", b.episodes[-1].start))
    prov = c.meta["merged_from"]
    assert [p["id"] for p in prov] == [a.id, b.id]
    assert [p["seed"] for p in prov] == [a.meta["seed"], b.meta["seed"]]
    assert c.shard_info("w000")["source"] == {"id": a.id, "shard": a.shards[0]}


def _edit_root(path: Path, edit) -> None:
    meta = json.loads((path / "zarr.json").read_text())
    edit(meta["attributes"][schema.META_KEY])
    (path / "zarr.json").write_text(json.dumps(meta))


def test_a_world_config_mismatch_is_refused_in_one_line(tiny_dataset, other, tmp_path, capsys):
    odd = tmp_path / "odd"
    shutil.copytree(other, odd)
    _edit_root(odd, lambda m: m["config"]["world"].update(num_objects=5))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["merge", tiny_dataset, str(odd), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code != 0 and len(err.splitlines()) == 1
    assert "world config differs" in err and "num_objects" in err
    assert not (tmp_path / "never").exists()


def test_level_params_mismatch_is_refused(tiny_dataset, other, tmp_path, capsys) -> None:
    odd = tmp_path / "odd"
    shutil.copytree(other, odd)
    f = odd / "shards" / "w000" / "levels" / "L2" / "zarr.json"
    doc = json.loads(f.read_text())
    doc["attributes"][schema.LEVEL_KEY]["margin"] = 3
    f.write_text(json.dumps(doc))
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["merge", tiny_dataset, str(odd), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err.strip()
    assert "level L2 params differ" in err and "margin" in err


def test_subsets_for_merge_and_export(tiny_dataset, merged, tmp_path, capsys) -> None:
    src = open_dataset(merged)
    main(["merge", str(merged), "--out", str(tmp_path / "sub"), "--episodes", "2:6"])
    sub = open_dataset(tmp_path / "sub")
    assert [e.checksum for e in sub.episodes] == [e.checksum for e in src.episodes[2:6]]
    assert sub.meta["merged_from"][0]["source_episodes"] == [2, 3, 4, 5]
    assert validate(str(tmp_path / "sub"))["ok"]
    wins = [e for e in src.episodes if e.success]
    if wins:
        main(["merge", str(merged), "--out", str(tmp_path / "ok"), "--success-only"])
        ok = open_dataset(tmp_path / "ok")
        assert [e.checksum for e in ok.episodes] == [e.checksum for e in wins]
    main(["export", "hdf5", str(merged), "--out", str(tmp_path / "d.hdf5"), "--episodes", ":3"])
    import h5py

    with h5py.File(tmp_path / "d.hdf5") as f:
        assert len(f["data"]) == 3


def test_parse_range() -> None:
    assert parse_range("0:100") == (0, 100)
    assert parse_range("5:") == (5, None)
    assert parse_range(":3") == (0, 3)
    assert parse_range("7") == (7, 8)
    for bad in ("a:b", "5:2", "-1:3"):
        with pytest.raises(ConfigError):
            parse_range(bad)
