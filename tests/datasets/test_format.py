"""Dataset format version: 1.1 written, 1.0 read, newer minor warned, other major refused."""

from __future__ import annotations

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


def test_collected_datasets_are_format_1_1_with_held_id(tiny_dataset: str) -> None:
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
