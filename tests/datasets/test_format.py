"""Dataset format version: 1.4 written, 1.0 read, newer minor warned, other major refused."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets import open_dataset, schema
from graspsrl.datasets.validate import validate
from graspsrl.errors import DatasetError


def _copy(src: str, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _set_root_attrs(path: Path, **changes: object) -> None:
    meta_file = path / "zarr.json"
    meta = json.loads(meta_file.read_text())
    attrs = meta["attributes"][schema.META_KEY]
    for key, value in changes.items():
        if value is None:
            attrs.pop(key, None)
        else:
            attrs[key] = value
    meta_file.write_text(json.dumps(meta))


def _as_1_2(src: str, dst: Path) -> Path:
    """A copy of ``src`` as a format 1.2 dataset (no ``terminated``), its card rewritten as
    a real 1.2 dataset's would match its store."""
    from graspsrl.datasets.card import write_card

    path = _copy(src, dst)
    _set_root_attrs(path, format="graspsrl.dataset/1.2")
    for shard in (path / "shards").iterdir():
        if shard.is_dir():
            shutil.rmtree(shard / "terminated")
    write_card(path)
    return path


def test_collected_datasets_are_the_current_format_with_held_id(tiny_dataset: str) -> None:
    ds = open_dataset(tiny_dataset)
    assert ds.meta["format"] == schema.FORMAT
    assert ds.format_version == schema.FORMAT_VERSION
    assert "truth/held_id" in ds.frame_arrays
    ep = ds.episodes[0]
    held = ds.episode_arrays(ep.index, ["truth/held_id"])["truth/held_id"]
    assert held.dtype == np.int32 and held.shape == (ep.length + 1,)
    assert held[0] == -1  # nothing is held at reset
    grasped = ds.episode_arrays(ep.index, ["truth/grasped"])["truth/grasped"]
    assert not (grasped & (held < 0)).any()  # a grasped target is a held body


def test_a_future_major_version_is_refused_in_one_line(tiny_dataset: str, tmp_path: Path, capsys):
    path = _copy(tiny_dataset, tmp_path / "future")
    _set_root_attrs(path, format="graspsrl.dataset/2.0")
    ours = "{}.{}".format(*schema.FORMAT_VERSION)
    with pytest.raises(DatasetError, match=rf"format 2\.0; this graspsrl reads format {ours}"):
        open_dataset(path)
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(path)])
    assert exit_info.value.code != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "2.0" in err and ours in err



def test_each_episode_records_its_policy_and_the_world_version(tmp_path: Path) -> None:
    """Format 1.3: a mixed-quality dataset says who played each episode; a dataset from before
    (no policy column, no world version) reads as the script's episodes in world v1."""
    from graspsrl.collect.collector import CollectConfig, collect
    from graspsrl.collect.config import world_config

    out = tmp_path / "mixed"
    world = dataclasses.replace(world_config("tiny"), num_objects=6, max_steps=8)
    cfg = CollectConfig(world=world, episodes=4, workers=1, backend="inline",
                        policy="expert,scripted-clean", seed=3)  # fmt: skip
    collect(cfg, out)
    ds = open_dataset(out)
    assert ds.world_version == "v4" and ds.meta["world_version"] == "v4"
    assert ds.policies == [{"name": "expert", "noise": 0.0}, {"name": "scripted-clean",
                                                              "noise": 0.0}]  # fmt: skip
    labels = [e.policy for e in ds.episodes]
    assert set(labels) <= {"expert", "scripted-clean"} and len(labels) == 4
    # Each episode's policy is drawn from its seed: the same on a second collection.
    collect(cfg, tmp_path / "again")
    assert [e.policy for e in open_dataset(tmp_path / "again").episodes] == labels
    # An older dataset: no policy column, no policies list, no world version anywhere.
    old = tmp_path / "old"
    shutil.copytree(out, old)
    for shard in (old / "shards").iterdir():
        if shard.is_dir():
            shutil.rmtree(shard / "episodes" / "policy")
    meta_file = old / "zarr.json"
    meta = json.loads(meta_file.read_text())
    attrs = meta["attributes"][schema.META_KEY]
    attrs.pop("policies"), attrs.pop("world_version"), attrs["config"]["world"].pop("world_version")
    meta_file.write_text(json.dumps(meta))
    ds_old = open_dataset(old)
    assert [e.policy for e in ds_old.episodes] == ["scripted"] * 4
    assert ds_old.world_version == "v1"


def test_a_newer_minor_opens_with_a_warning(tiny_dataset: str, tmp_path: Path, caplog) -> None:
    path = _copy(tiny_dataset, tmp_path / "newer")
    _set_root_attrs(path, format="graspsrl.dataset/1.7")
    with caplog.at_level(logging.WARNING, logger="graspsrl"):
        ds = open_dataset(path)
    assert ds.format_version == (1, 7) and len(ds.episodes) > 0
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "1.7" in warnings[0] and "\n" not in warnings[0]


def test_a_1_0_dataset_without_held_id_still_opens_and_validates(
    tiny_dataset: str, tmp_path: Path
) -> None:
    path = _copy(tiny_dataset, tmp_path / "old")
    _set_root_attrs(path, format=None)  # written before the format string existed
    for shard in (path / "shards").iterdir():
        if shard.is_dir():
            shutil.rmtree(shard / "truth" / "held_id")
    ds = open_dataset(path)
    assert ds.format_version == (1, 0)
    assert "truth/held_id" not in ds.frame_arrays
    frame = ds.frame(0)
    assert "truth/held_id" not in frame and "truth/grasped" in frame
    assert validate(str(path))["ok"]


def test_a_malformed_format_string_is_refused(tiny_dataset: str, tmp_path: Path) -> None:
    path = _copy(tiny_dataset, tmp_path / "bad")
    _set_root_attrs(path, format="someone.else/1.0")
    with pytest.raises(DatasetError, match="unknown format"):
        open_dataset(path)


def test_terminated_is_recorded_and_tells_truncations_apart(tiny_dataset: str) -> None:
    """1.4: ``terminated`` marks a stop, a success or a collision; a done step without it is
    a timeout. The env's own flags agree with what was stored."""
    ds = open_dataset(tiny_dataset)
    assert "terminated" in ds.frame_arrays
    max_steps = ds.slot_frames - 1
    for ep in ds.episodes:
        steps, source = ds.terminated(ep.index)
        arrs = ds.episode_arrays(ep.index, ["done", "terminated", "action"])
        assert source == "recorded" and steps.shape == (ep.length,)
        assert not (steps & ~arrs["done"][: ep.length]).any()  # only where done
        assert not steps[:-1].any() and arrs["terminated"][ep.length] == steps[-1]
        stop = arrs["action"][ep.length - 1, 5] > 0.5
        if stop or ep.success or ep.length < max_steps:
            assert steps[-1]
        # what an older reader derives agrees wherever it can tell
        end, known = schema.derive_terminated(arrs["action"], ep.success, ep.length, max_steps)
        if known:
            assert end == steps[-1]
    assert validate(tiny_dataset)["ok"]


def test_a_1_2_dataset_derives_terminated_and_says_where_it_cannot(
    tiny_dataset: str, tmp_path: Path
) -> None:
    path = _as_1_2(tiny_dataset, tmp_path / "old12")
    ds = open_dataset(path)
    assert "terminated" not in ds.frame_arrays and "terminated" not in ds.frame(0)
    new = open_dataset(tiny_dataset)
    for ep in ds.episodes:
        steps, source = ds.terminated(ep.index)
        assert source in ("derived", "unknown")
        if source == "derived":
            assert np.array_equal(steps, new.terminated(ep.index)[0])
        else:  # a full-length episode without stop or success: read as a timeout
            assert ep.length == ds.slot_frames - 1 and not ep.success and not steps.any()
    assert validate(str(path))["ok"]


def test_derive_terminated_cases() -> None:
    stop = np.zeros((3, 6), np.float32)
    stop[-1, 5] = 1.0
    go = np.zeros((3, 6), np.float32)
    assert schema.derive_terminated(stop, False, 3, 3) == (True, True)  # the policy's stop
    assert schema.derive_terminated(go, True, 3, 3) == (True, True)  # a success
    assert schema.derive_terminated(go, False, 3, 5) == (True, True)  # early end: a collision
    assert schema.derive_terminated(go, False, 3, 3) == (False, False)  # timeout or collision


def test_datasets_of_an_older_format_merge_into_that_format(
    tiny_dataset: str, tmp_path: Path
) -> None:
    from graspsrl.datasets.merge import merge

    path = _as_1_2(tiny_dataset, tmp_path / "old12")
    merge([str(path), str(path)], tmp_path / "merged")
    ds = open_dataset(tmp_path / "merged")
    assert ds.format_version == (1, 2) and "terminated" not in ds.frame_arrays
    assert len(ds.episodes) == 2 * len(open_dataset(path).episodes)
    assert validate(str(tmp_path / "merged"))["ok"]
