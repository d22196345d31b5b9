"""One-file packs (Zarr's zip store, read in place), unpack, sha256 sidecar, push dry-run."""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets import open_dataset
from graspsrl.datasets.inspection import summary
from graspsrl.datasets.pack import pack
from graspsrl.datasets.validate import validate


@pytest.fixture(scope="module")
def packed(tiny_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pack") / "tiny.zip"
    main(["pack", tiny_dataset, str(out)])
    return out


def test_a_pack_opens_in_place_and_reads_like_the_directory(tiny_dataset, packed) -> None:
    z, d = open_dataset(packed), open_dataset(tiny_dataset)
    assert z.episodes == d.episodes and z.levels == d.levels
    for i in (0, d.num_frames - 1):
        assert all(np.array_equal(z.frame(i)[k], d.frame(i)[k]) for k in d.frame_arrays)
        assert np.array_equal(z.level("L3", i), d.level("L3", i))
    a, b = summary(str(packed)), summary(tiny_dataset)
    assert {**a, "url": None, "read_engine": None} == {**b, "url": None, "read_engine": None}
    assert validate(str(packed))["ok"]
    with zipfile.ZipFile(packed) as f:
        names = f.namelist()
        assert {"zarr.json", "README.md", "sheet.png"} <= set(names)
        assert all(i.compress_type == zipfile.ZIP_STORED for i in f.infolist())


def test_sha256_sidecar_and_reproducible_bytes(tiny_dataset, packed, tmp_path) -> None:
    digest, name = (packed.parent / "tiny.zip.sha256").read_text().split()
    assert name == "tiny.zip" and digest == hashlib.sha256(packed.read_bytes()).hexdigest()
    again = pack(tiny_dataset, tmp_path / "again.zip")
    assert again.sha256 == digest  # same store, same bytes


def test_unpack_round_trip_and_a_tampered_pack_is_refused(packed, tmp_path, capsys) -> None:
    main(["unpack", str(packed), str(tmp_path / "out")])
    assert validate(str(tmp_path / "out"))["ok"]
    bad = tmp_path / "bad.zip"
    data = bytearray(packed.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad.write_bytes(bytes(data))
    (tmp_path / "bad.zip.sha256").write_text((packed.parent / "tiny.zip.sha256").read_text())
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["unpack", str(bad), str(tmp_path / "never")])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code != 0 and len(err.splitlines()) == 1 and "sha256" in err
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["pack", "/nonexistent", "x.zip"],
        ["pack", "{data}", "{tmp}/x.tar"],
        ["pack", "{data}", "{pack}"],  # exists
        ["unpack", "{tmp}/none.zip", "{tmp}/o"],
        ["push", "{data}", "--repo-id", "not a repo", "--dry-run"],
        ["push", "{data}", "--repo-id", "me/tiny"],  # offline (HF_HUB_OFFLINE=1)
        ["card", "{pack}"],  # read-only
    ],
)
def test_bad_input_is_one_line(argv, tiny_dataset, packed, tmp_path, capsys) -> None:
    fill = {"data": tiny_dataset, "tmp": str(tmp_path), "pack": str(packed)}
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main([a.format(**fill) for a in argv])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code != 0 and len(err.splitlines()) == 1, err
    assert "Traceback" not in err


def test_push_dry_run_lists_the_store_or_the_pack(tiny_dataset, packed, capsys) -> None:
    capsys.readouterr()
    main(["push", tiny_dataset, "--repo-id", "me/tiny", "--dry-run", "--json"])
    plan = json.loads(capsys.readouterr().out)
    names = [f[0] for f in plan["files"]]
    assert plan["mode"] == "folder" and not plan["uploaded"]
    assert {"README.md", "sheet.png", "zarr.json"} <= set(names)
    main(["push", str(packed), "--repo-id", "me/tiny", "--dry-run", "--json"])
    plan = json.loads(capsys.readouterr().out)
    assert [f[0] for f in plan["files"]] == ["README.md", "sheet.png", "tiny.zip",
                                             "tiny.zip.sha256"]  # fmt: skip
