"""A dataset or run from a stranger: checked before any array is read, never executed."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.reader import open_dataset
from graspsrl.errors import GraspSRLError
from tests.datasets import synthetic

COMMANDS = (["inspect"], ["validate"], ["export", "hdf5"])


@pytest.fixture
def clean(tmp_path: Path) -> Path:
    """A small valid dataset (synthetic frames, real writer), with its shard manifest."""
    from graspsrl.datasets.writer import name_shards

    path = tmp_path / "clean"
    synthetic.write_dataset(path, (2, 1))
    name_shards(path, ["w000", "w001"])
    return path


def _refused(path: Path | str, capsys, tmp_path: Path, *needles: str) -> None:
    """Every reader refuses ``path`` in one line with exit 2, the line naming ``needles``."""
    with pytest.raises(GraspSRLError) as info:
        open_dataset(path)
    for needle in needles:
        assert needle in str(info.value), str(info.value)
    for argv in COMMANDS:
        extra = ["--out", str(tmp_path / "x.h5")] if argv[0] == "export" else []
        with pytest.raises(SystemExit) as exit_info:
            main([*argv, str(path), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert exit_info.value.code == 2 and len(err) == 1, (argv, err)
        assert "Traceback" not in err[0]
    assert not (tmp_path / "x.h5").exists()


def _edit(path: Path, key: str, change) -> None:
    doc_path = path / key
    doc = json.loads(doc_path.read_text())
    change(doc)
    doc_path.write_text(json.dumps(doc))


def test_a_huge_array_in_crafted_metadata_is_refused(clean: Path, capsys, tmp_path) -> None:
    """A zarr.json asking for a 10¹² × 10¹² array is refused before anything is allocated."""

    def huge(doc: dict) -> None:
        doc["shape"] = [10**12, 10**12]
        doc["chunk_grid"]["configuration"]["chunk_shape"] = [10**12, 10**12]

    _edit(clean, "shards/w000/state/zarr.json", huge)
    _refused(clean, capsys, tmp_path, "shards/w000/state/zarr.json", "beyond the format's bounds")


def test_a_huge_chunk_is_refused(clean: Path, capsys, tmp_path) -> None:
    def big_chunk(doc: dict) -> None:
        doc["chunk_grid"]["configuration"]["chunk_shape"] = [1 << 24, 16]  # 1 GiB

    _edit(clean, "shards/w001/state/zarr.json", big_chunk)
    _refused(clean, capsys, tmp_path, "exceed 256 MiB")


def test_an_unknown_codec_is_refused(clean: Path, capsys, tmp_path) -> None:
    def codec(doc: dict) -> None:
        doc["codecs"].insert(1, {"name": "numcodecs.pickle", "configuration": {}})

    _edit(clean, "shards/w000/action/zarr.json", codec)
    _refused(clean, capsys, tmp_path, "unknown codec 'numcodecs.pickle'")


def test_a_wrong_dtype_for_a_known_array_is_refused(clean: Path, capsys, tmp_path) -> None:
    _edit(clean, "shards/w000/rgb/zarr.json", lambda d: d.update(data_type="float64"))
    _refused(clean, capsys, tmp_path, "rgb", "float64", "uint8")


def test_a_huge_metadata_document_is_not_read_whole(clean: Path, capsys, tmp_path) -> None:
    doc = json.loads((clean / "shards/w000/zarr.json").read_text())
    doc["attributes"]["padding"] = "x" * (2 << 20)
    (clean / "shards/w000/zarr.json").write_text(json.dumps(doc))
    _refused(clean, capsys, tmp_path, "over 1024 KiB")


@pytest.mark.parametrize("name", ["../../outside", "/etc", "w000/../../x", "a\\b"])
def test_a_shard_name_that_leaves_the_store_is_refused(clean: Path, capsys, tmp_path, name) -> None:
    outside = tmp_path / "outside"
    shutil.copytree(clean / "shards" / "w000", outside)  # a real shard group, out of reach

    def manifest(doc: dict) -> None:
        doc["attributes"]["graspsrl"]["shards"] = ["w000", name]

    _edit(clean, "zarr.json", manifest)
    _refused(clean, capsys, tmp_path, "is not a plain name")


def test_a_chunk_that_is_a_link_out_of_the_store_is_refused(clean: Path, capsys, tmp_path) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(b"not yours")
    chunk = next((clean / "shards/w000/state/c").rglob("*"))
    while chunk.is_dir():
        chunk = next(chunk.iterdir())
    chunk.unlink()
    os.symlink(secret, chunk)
    _refused(clean, capsys, tmp_path, "a symbolic link")


def test_a_key_with_dot_dot_never_reaches_the_store(clean: Path) -> None:
    from graspsrl.datasets.safety import check_key

    for key in ("../x", "shards/../../etc/passwd", "/abs", "a//b", "c\\d"):
        with pytest.raises(GraspSRLError, match="leaves the store"):
            check_key(str(clean), key)
    (clean.parent / "secret.bin").write_bytes(b"not yours")
    assert open_dataset(clean).read_file("../secret.bin") is None  # refused, read as absent


def _pack_with(clean: Path, out: Path, name: str, *, link: bool = False) -> Path:
    with zipfile.ZipFile(out, "w") as z:
        for f in sorted(clean.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(clean).as_posix())
        info = zipfile.ZipInfo(name)
        if link:
            info.external_attr = 0o120777 << 16
        z.writestr(info, "/etc/passwd" if link else "payload")
    return out


@pytest.mark.parametrize(
    ("member", "link"),
    [("../escaped.txt", False), ("/tmp/abs.txt", False), ("shards/w000/evil", True)],
    ids=["dot-dot", "absolute", "symlink"],
)
def test_a_pack_member_that_leaves_the_pack_is_refused(
    clean: Path, tmp_path: Path, capsys, member: str, link: bool
) -> None:
    pack = _pack_with(clean, tmp_path / "evil.zip", member, link=link)
    with pytest.raises(GraspSRLError, match="pack member"):
        open_dataset(pack)
    with pytest.raises(SystemExit) as exit_info:
        main(["unpack", str(pack), str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(err) == 1 and "pack member" in err[0]
    assert not (tmp_path / "out").exists() and not (tmp_path / "escaped.txt").exists()


# -- no code from a dataset or a run is ever executed ------------------------------------


def run_quiet(argv: list[str]) -> int:
    try:
        main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


class _Payload:
    """Unpickling this creates MARKER: proof that code from a file ran."""

    marker = ""

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _marker(tmp_path: Path) -> Path:
    _Payload.marker = str(tmp_path / "EXECUTED")
    return tmp_path / "EXECUTED"


def test_no_format_we_read_runs_code(clean: Path, tmp_path: Path, capsys) -> None:
    """Payloads that would run code (a pickle, a YAML python tag) in every format graspsrl
    reads: Zarr metadata and attributes, JSON, YAML configs, safetensors checkpoints, packs,
    and the HDF5 and LeRobot files its exporters write (graspsrl imports neither: handed
    one as a dataset, it refuses it). Each is refused or read as plain data; none runs."""
    marker = _marker(tmp_path)
    blob = pickle.dumps(_Payload())
    cases: list[list[str]] = []

    # Zarr metadata: a pickle codec, and a pickled fill value in an object dtype
    zarr_codec = tmp_path / "zarr_codec"
    shutil.copytree(clean, zarr_codec)
    _edit(zarr_codec, "shards/w000/state/zarr.json", lambda d: d.update(data_type="object"))
    cases.append(["validate", str(zarr_codec)])
    # JSON attributes holding a pickle (read as a string, never loaded)
    attrs = tmp_path / "attrs"
    shutil.copytree(clean, attrs)
    _edit(attrs, "zarr.json", lambda d: d["attributes"]["graspsrl"].update(payload=blob.hex()))
    readable = ["inspect", str(attrs)]  # plain data: read, never loaded
    assert open_dataset(attrs).meta["payload"] == blob.hex()
    # a YAML config with a python tag
    yaml_cfg = tmp_path / "evil.yaml"
    yaml_cfg.write_text(f"world: !!python/object/apply:builtins.open ['{marker}', 'w']\n")
    cases.append(["collect", str(tmp_path / "c"), "--config", str(yaml_cfg), "--episodes", "1"])
    # a pickle posing as a checkpoint, in an SRL run and an RL run
    for kind in ("srl", "rl"):
        run = tmp_path / f"{kind}_run"
        run.mkdir()
        (run / "encoder.safetensors").write_bytes(blob)
        (run / "checkpoint").mkdir()
        (run / "checkpoint" / "learner.safetensors").write_bytes(blob)
        (run / "config.json").write_text(json.dumps({"format": f"graspsrl.{kind}.run/1"}))
    cases.append(["srl", "eval", str(tmp_path / "srl_run"), str(clean)])
    cases.append(["rl", "eval", str(tmp_path / "rl_run"), "--episodes", "1"])
    from graspsrl.rl.agent.learning import load_learner
    from graspsrl.srl.checkpoint import read_checkpoint

    with pytest.raises(GraspSRLError, match="safetensors"):
        read_checkpoint(tmp_path / "srl_run" / "encoder.safetensors")
    with pytest.raises(GraspSRLError):
        load_learner(tmp_path / "rl_run" / "checkpoint")
    # HDF5 with a pickled object attribute, and a LeRobot directory, handed over as datasets
    import h5py
    import numpy as np

    h5 = tmp_path / "evil.h5"
    with h5py.File(h5, "w") as f:
        f.attrs["payload"] = np.void(blob)
    cases.append(["inspect", str(h5)])
    lerobot = tmp_path / "lerobot"
    (lerobot / "meta").mkdir(parents=True)
    (lerobot / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v3.0"}))
    (lerobot / "data.pkl").write_bytes(blob)
    cases.append(["validate", str(lerobot)])

    for argv in cases:
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert exit_info.value.code != 0, argv
        assert err and "Traceback" not in "\n".join(err), (argv, err)
        assert not marker.exists(), f"code ran: {argv}"
    assert run_quiet(readable) == 0 and not marker.exists()
    # a pack with a pickled member: plain bytes to the reader (a stray object, not data)
    pack = _pack_with(clean, tmp_path / "pickled.zip", "shards/w000/state/c/9/0")
    with pack.open("ab"):
        pass
    with zipfile.ZipFile(pack, "a") as z:
        z.writestr("payload.pkl", blob)
    assert open_dataset(pack).episodes and not marker.exists()
