"""Corruption at random: a seeded property test flips, truncates or deletes chunk objects.

Over many trials on a real (format 1.5) dataset, ``validate`` names exactly the damaged
episodes, a reader raises a one-line error naming the episode for each of them and reads
every other episode exactly as written, and no trial hangs.
"""

from __future__ import annotations

import re
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest

from graspsrl.datasets.reader import open_dataset
from graspsrl.datasets.validate import validate
from graspsrl.errors import DatasetError
from tests.datasets import synthetic

TRIALS = 40
SEED = 20261223


@pytest.fixture(scope="module")
def damaged_world(tmp_path_factory) -> Path:
    """A dataset of 2 shards (3 + 2 episodes) with level L0, written by the real writer."""
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
    from graspsrl.datasets.writer import name_shards

    path = tmp_path_factory.mktemp("corrupt") / "data"
    synthetic.write_dataset(path, (3, 2))
    name_shards(path, ["w000", "w001"])
    preprocess(PreprocessConfig(levels=("L0",), size=16, workers=1), path)
    return path


def _objects(root: Path) -> list[tuple[Path, str, str, int | None]]:
    """(file, shard, array, slot or None for a table chunk) of every chunk object."""
    out = []
    for f in sorted((root / "shards").rglob("*")):
        if not f.is_file() or f.name == "zarr.json":
            continue
        rel = f.relative_to(root / "shards").as_posix()
        shard, _, rest = rel.partition("/")
        array, _, coords = rest.partition("/c/")
        first = int(coords.split("/")[0])
        out.append((f, shard, array, None if array.startswith("episodes/") else first))
    return out


def _named(problems: list[str], committed: dict[str, int]) -> set[tuple[str, int]]:
    named: set[tuple[str, int]] = set()
    for line in problems:
        if line.startswith("README.md"):
            continue  # the card, made from the table, disagrees with a damaged table
        m = re.match(r"^(w\d{3})(?:/[\w/]+)? episode (\d+):", line)
        if m:
            named.add((m.group(1), int(m.group(2))))
            continue
        m = re.search(r"episode table of shard (w\d{3})", line) or re.match(
            r"^(w\d{3})/episodes/\w+: unreadable", line
        )
        if m:
            named |= {(m.group(1), e) for e in range(committed[m.group(1)])}
            continue
        raise AssertionError(f"a problem that names no episode: {line}")
    return named


def _damage(rng: np.random.Generator, f: Path) -> str:
    data = f.read_bytes()
    kind = ("flip", "truncate", "delete")[int(rng.integers(3))]
    if kind == "flip":
        buf = bytearray(data)
        i = int(rng.integers(len(buf)))
        buf[i] ^= int(rng.integers(1, 256))
        f.write_bytes(bytes(buf))
    elif kind == "truncate":
        f.write_bytes(data[: int(rng.integers(len(data)))])
    else:
        f.unlink()
    return kind


class _Hang(Exception):
    pass


def _alarm(signum, frame):  # noqa: ARG001 - signal handler signature
    raise _Hang


def test_random_damage_is_always_named_never_read_silently(damaged_world: Path) -> None:
    ds = open_dataset(damaged_world)
    committed = {s: int(ds.shard_info(s)["committed"]) for s in ds.shards}
    original = {e.index: ds.episode_arrays(e.index) for e in ds.episodes}
    levels = {e.index: ds.level("L0", e.start) for e in ds.episodes}
    by_slot = {(e.shard, e.slot): e.index for e in ds.episodes}
    objects = _objects(damaged_world)
    rng = np.random.default_rng(SEED)
    counts = {"tried": 0, "named": 0, "flip": 0, "truncate": 0, "delete": 0}
    previous = signal.signal(signal.SIGALRM, _alarm)
    try:
        for _ in range(TRIALS):
            picks = rng.choice(len(objects), size=int(rng.integers(1, 4)), replace=False)
            saved = {objects[i][0]: objects[i][0].read_bytes() for i in picks}
            expect: set[tuple[str, int]] = set()
            for i in picks:
                f, shard, _, slot = objects[i]
                counts[_damage(rng, f)] += 1
                if slot is None:
                    expect |= {(shard, e) for e in range(committed[shard])}
                else:
                    expect.add((shard, slot))
            signal.alarm(60)  # no trial may hang
            try:
                result = validate(str(damaged_world))
                named = _named(result["problems"], committed)
                assert named == expect, (result["problems"], expect)
                _check_reader(damaged_world, expect, by_slot, original, levels)
            finally:
                signal.alarm(0)
                for f, data in saved.items():
                    f.write_bytes(data)
            counts["tried"] += 1
            counts["named"] += int(named == expect)
    finally:
        signal.signal(signal.SIGALRM, previous)
    print(f"corruption trials {counts}")
    assert counts["tried"] == counts["named"] == TRIALS
    assert validate(str(damaged_world))["ok"]  # restored


def _check_reader(root: Path, expect: set, by_slot: dict, original: dict, levels: dict) -> None:
    """Damaged episodes: a one-line DatasetError naming the episode. The rest: exact."""
    try:
        ds = open_dataset(root)
    except DatasetError as exc:  # a damaged episode table: the shard's episodes are named
        assert "episode table of shard" in str(exc) and "\n" not in str(exc)
        return
    damaged = {by_slot[k] for k in expect}
    for k, want in original.items():
        ep = ds.episodes[k]
        if k in damaged:
            with pytest.raises(DatasetError) as info:
                ds.episode_arrays(k)
                ds.level("L0", ep.start)
                for t in range(ep.length + 1):
                    ds.level("L0", ep.start + t)
            assert f"episode {k}" in str(info.value) and "\n" not in str(info.value)
            continue
        got = ds.episode_arrays(k)
        for name, arr in want.items():
            np.testing.assert_array_equal(got[name], arr, err_msg=f"episode {k} {name}")
        np.testing.assert_array_equal(ds.level("L0", ep.start), levels[k])


def test_an_older_dataset_says_what_validate_cannot_check(tmp_path: Path) -> None:
    """A dataset written before 1.5 (no crc32c): validate warns, in one line per dataset."""
    import json

    from graspsrl.datasets import schema

    path = tmp_path / "old"
    synthetic.write_dataset(path, (1,))
    for doc_path in (path / "shards").rglob("zarr.json"):
        doc = json.loads(doc_path.read_text())
        if doc.get("node_type") != "array":
            continue
        chains = [doc["codecs"]] + [
            c["configuration"]["codecs"] for c in doc["codecs"] if c["name"] == "sharding_indexed"
        ]
        for chain in chains:
            chain[:] = [c for c in chain if c["name"] != "crc32c"]
        doc_path.write_text(json.dumps(doc))
    shutil.rmtree(path / "shards/w000/rgb/c")  # rewrite the chunks without their checksums
    writer_free = open_dataset(path)
    assert not any(k.endswith("/rgb") for k in writer_free.root.store.checksummed)
    result = validate(str(path))
    said = [w for w in result["warnings"] if "per-chunk checksums" in w]
    assert len(said) == 1 and "w000" in said[0] and "cannot be seen" in said[0]
    assert schema.CHUNK_CHECKSUMS == (1, 5)
