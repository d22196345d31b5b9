"""The latent replay: ring wrap, sampling, warm-up, persistence."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import Batch, Replay


def transitions(start: int, n: int, latent_dim: int = 4) -> dict[str, np.ndarray]:
    """N transitions whose every field encodes its insertion index i = start .. start+n-1."""
    i = np.arange(start, start + n, dtype=np.float32)
    return {
        "latent": np.repeat(i[:, None], latent_dim, axis=1),
        "state": np.stack([i, -i], axis=1),
        "action": np.repeat((i / 1000)[:, None], 6, axis=1),
        "reward": i,
        "discount": (i % 2 == 0).astype(np.float32),
        "next_latent": np.repeat(i[:, None] + 0.5, latent_dim, axis=1),
        "next_state": np.stack([i + 0.5, -i], axis=1),
    }


def small(capacity: int = 5, **kwargs: int) -> Replay:
    return Replay(capacity, latent_dim=4, **kwargs)


def test_ring_wraps_and_keeps_the_newest() -> None:
    replay = small(5)
    replay.add(**transitions(0, 3))
    assert len(replay) == 3
    replay.add(**transitions(3, 4))  # 7 inserted into 5 rows: 0 and 1 are overwritten
    assert len(replay) == 5 and replay.inserted == 7
    rewards = sorted(set(replay.sample(500).reward.tolist()))
    assert rewards == [2.0, 3.0, 4.0, 5.0, 6.0]
    replay.add(**transitions(7, 12))  # more than the capacity in one call
    assert sorted(set(replay.sample(500).reward.tolist())) == [14.0, 15.0, 16.0, 17.0, 18.0]


def test_single_transitions_and_rows_stay_aligned() -> None:
    replay = small(8)
    for i in range(8):
        one = {k: v[0] for k, v in transitions(i, 1).items()}
        replay.add(**one)
    batch = replay.sample(64)
    i = batch.reward  # (64,)
    torch.testing.assert_close(batch.latent, i[:, None].expand(-1, 4))
    torch.testing.assert_close(batch.state, torch.stack([i, -i], dim=1))
    torch.testing.assert_close(batch.next_latent, (i + 0.5)[:, None].expand(-1, 4))
    torch.testing.assert_close(batch.discount, (i % 2 == 0).float())


def test_sample_shapes_and_dtypes() -> None:
    replay = Replay(100, warmup=10, seed=0)
    assert not replay.ready
    replay.add(**transitions(0, 10, latent_dim=256))
    assert replay.ready
    batch = replay.sample(256)
    assert isinstance(batch, Batch)
    shapes = {k: tuple(v.shape) for k, v in batch._asdict().items()}
    assert shapes == {
        "latent": (256, 256),
        "state": (256, 2),
        "action": (256, 6),
        "reward": (256,),
        "discount": (256,),
        "next_latent": (256, 256),
        "next_state": (256, 2),
    }
    assert all(v.dtype == torch.float32 for v in batch)


def test_sampling_is_uniform_and_seeded() -> None:
    replay = small(10, seed=3)
    replay.add(**transitions(0, 10))
    counts = np.bincount(replay.sample(20_000).reward.numpy().astype(int), minlength=10)
    assert counts.min() > 1800 and counts.max() < 2200  # 2000 ± ~4.5σ
    a, b = small(10, seed=3), small(10, seed=3)
    for r in (a, b):
        r.add(**transitions(0, 10))
    assert torch.equal(a.sample(32).reward, b.sample(32).reward)


def test_save_load_round_trip_continues_the_same_samples(tmp_path: Path) -> None:
    replay = small(6, warmup=2, seed=1)
    replay.add(**transitions(0, 9))  # wrapped: cursor at 3
    replay.sample(7)
    replay.save(tmp_path / "replay.safetensors")
    loaded = Replay.load(tmp_path / "replay.safetensors")
    assert (len(loaded), loaded.capacity, loaded.warmup, loaded.inserted) == (6, 6, 2, 9)
    for x, y in zip(replay.sample(16), loaded.sample(16), strict=True):
        assert torch.equal(x, y)
    replay.add(**transitions(9, 2))
    loaded.add(**transitions(9, 2))  # the cursor came back: the same rows are overwritten
    for x, y in zip(replay.sample(64), loaded.sample(64), strict=True):
        assert torch.equal(x, y)


def test_bad_input_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="capacity"):
        Replay(0)
    with pytest.raises(ConfigError, match="warmup"):
        Replay(10, warmup=11)
    replay = small(5)
    with pytest.raises(ValueError, match="empty"):
        replay.sample(1)
    bad = transitions(0, 3)
    bad["action"] = bad["action"][:, :5]
    with pytest.raises(ValueError, match="action must have shape"):
        replay.add(**bad)
    with pytest.raises(ArtifactError, match="not found"):
        Replay.load(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(ArtifactError, match="cannot read"):
        Replay.load(junk)


def test_arrays_are_the_filled_rows_read_only() -> None:
    replay = small(4)
    replay.add(**transitions(0, 6))  # rows hold 4, 5, 2, 3
    arrays = replay.arrays()
    assert arrays["reward"].tolist() == [4.0, 5.0, 2.0, 3.0]
    assert arrays["latent"].shape == (4, 4)
    with pytest.raises(ValueError, match="read-only"):
        arrays["reward"][0] = 0.0


def _segmented(capacity: int = 10, rows: int = 4) -> Replay:
    replay = small(capacity, seed=3)
    replay.segment_rows = rows  # small segments: several per replay
    return replay


def _same(a: Replay, b: Replay) -> None:
    assert (len(a), a.inserted, a._cursor) == (len(b), b.inserted, b._cursor)
    for k, v in a.arrays().items():
        assert np.array_equal(v, b.arrays()[k]), k
    assert torch.equal(a.sample(16).latent, b.sample(16).latent)  # same sampling state


def test_segments_round_trip_and_continue_the_same_samples(tmp_path: Path) -> None:
    replay = _segmented()
    replay.extend(transitions(0, 7))
    replay.sample(3)
    assert replay.save_segments(tmp_path / "a") == 2  # rows 0-3, 4-6
    _same(Replay.load_segments(tmp_path / "a"), replay)
    assert Replay.load_any(tmp_path / "a").segment_rows == 4


def test_a_checkpoint_writes_only_the_segments_that_changed(tmp_path: Path) -> None:
    replay = _segmented(capacity=12)
    replay.extend(transitions(0, 9))  # segments 0, 1, 2 (row 8)
    assert replay.save_segments(tmp_path / "c1") == 3
    replay.extend(transitions(9, 2))  # rows 9, 10: segment 2 only
    assert replay.save_segments(tmp_path / "c2", previous=tmp_path / "c1") == 1
    for seg in ("seg_000000.safetensors", "seg_000001.safetensors"):  # linked, not copied
        assert (tmp_path / "c2" / seg).stat().st_ino == (tmp_path / "c1" / seg).stat().st_ino
    _same(Replay.load_segments(tmp_path / "c2"), replay)
    # nothing new: only the index (the sampling state) is written
    assert replay.save_segments(tmp_path / "c3", previous=tmp_path / "c2") == 0
    _same(Replay.load_segments(tmp_path / "c3"), replay)


def test_a_ring_that_wraps_rewrites_the_segments_it_overwrote(tmp_path: Path) -> None:
    replay = _segmented(capacity=10)
    replay.extend(transitions(0, 10))  # full: segments 0 (0-3), 1 (4-7), 2 (8-9)
    replay.save_segments(tmp_path / "c1")
    replay.extend(transitions(10, 3))  # overwrites rows 0, 1, 2: segment 0
    assert replay.save_segments(tmp_path / "c2", previous=tmp_path / "c1") == 1
    replay.extend(transitions(13, 6))  # rows 3..8: segments 0, 1, 2
    assert replay.save_segments(tmp_path / "c3", previous=tmp_path / "c2") == 3
    loaded = Replay.load_segments(tmp_path / "c3")
    _same(loaded, replay)
    assert sorted(loaded.arrays()["reward"].tolist()) == list(range(9, 19))


def test_a_replay_saved_before_its_first_transition_loads_and_fills(tmp_path: Path) -> None:
    """A run killed right after its first checkpoint (step 0) saved an empty replay: it loads
    with the same field shapes and sampling state, and fills as a fresh one would."""
    replay, fresh = _segmented(), _segmented()
    replay.save_segments(tmp_path / "c0")
    index = json.loads((tmp_path / "c0" / "index.json").read_text())
    assert index["segments"] == [] and index["fields"]["latent"] == {
        "shape": [4], "dtype": "float32"}  # fmt: skip
    loaded = Replay.load_segments(tmp_path / "c0")
    assert len(loaded) == 0 and loaded.nbytes_per_transition == fresh.nbytes_per_transition
    loaded.extend(transitions(0, 6))
    fresh.extend(transitions(0, 6))
    _same(loaded, fresh)
    # an empty save of an older version has no field record: one line saying what to do
    del index["fields"]
    (tmp_path / "c0" / "index.json").write_text(json.dumps(index))
    with pytest.raises(ArtifactError, match="empty replay saved without its field shapes"):
        Replay.load_segments(tmp_path / "c0")


def test_a_foreign_previous_directory_is_not_trusted(tmp_path: Path) -> None:
    other = _segmented()
    other.extend(transitions(100, 8))
    other.save_segments(tmp_path / "other")
    replay = _segmented()
    replay.extend(transitions(0, 8))
    replay.save_segments(tmp_path / "c1")
    # previous is another replay's checkpoint: every segment is written, none linked
    assert replay.save_segments(tmp_path / "c2", previous=tmp_path / "other") == 2
    _same(Replay.load_segments(tmp_path / "c2"), replay)


def test_old_single_file_checkpoints_still_load(tmp_path: Path) -> None:
    replay = _segmented()
    replay.extend(transitions(0, 6))
    replay.save(tmp_path / "replay.safetensors")
    loaded = Replay.load_any(tmp_path / "replay.safetensors")
    _same(loaded, replay)
    assert loaded.save_segments(tmp_path / "c1", previous=tmp_path) == 1  # all written


def test_a_replay_directory_without_its_index_is_refused(tmp_path: Path) -> None:
    replay = _segmented()
    replay.extend(transitions(0, 6))
    replay.save_segments(tmp_path / "c1")
    (tmp_path / "c1" / "index.json").unlink()
    with pytest.raises(ArtifactError, match="index"):
        Replay.load_segments(tmp_path / "c1")


# -- scripted marks (bc_source: scripted) ------------------------------------------------


def test_scripted_marks_follow_their_rows_through_the_ring_and_sampling() -> None:
    """Each row keeps the mark of the episode that wrote it; overwriting replaces the mark;
    sample_marked draws the rows sample would, with their marks."""
    replay = small(capacity=6, seed=3)
    replay.extend(transitions(0, 4), scripted=True)  # rows 0-3 scripted
    replay.extend(transitions(4, 4))  # rows 4, 5, then 0, 1 (actor): 2, 3 stay scripted
    assert replay.scripted_rows == 2
    twin = small(capacity=6, seed=3)
    twin.extend(transitions(0, 4), scripted=True)
    twin.extend(transitions(4, 4))
    batch, marks = replay.sample_marked(64)
    assert torch.equal(batch.reward, twin.sample(64).reward)  # the same draw
    assert marks.dtype == torch.float32 and marks.shape == (64,)
    # insertion indices 2 and 3 are the scripted rows left
    assert torch.equal(marks, ((batch.reward == 2) | (batch.reward == 3)).float())


def test_success_marks_pick_the_scripted_episodes_that_succeeded(tmp_path: Path) -> None:
    """bc_source scripted-success: only rows of scripted episodes that succeeded; an
    actor's success and a scripted failure are not cloned; the bits survive a save."""
    replay = _segmented(capacity=12)
    replay.extend(transitions(0, 3), scripted=True, success=True)  # 0-2: cloned
    replay.extend(transitions(3, 3), scripted=True)  # 3-5: a scripted failure
    replay.extend(transitions(6, 3), success=True)  # 6-8: the actor's success
    assert replay.scripted_rows == 6
    batch, marks = replay.sample_marked(256, "scripted-success")
    assert torch.equal(marks, (batch.reward <= 2).float())
    assert 0 < marks.sum() < 256
    batch, marks = replay.sample_marked(256, "scripted")
    assert torch.equal(marks, (batch.reward <= 5).float())
    # bc_source success (self-imitation): every episode that succeeded, the actor's too
    batch, marks = replay.sample_marked(256, "success")
    assert torch.equal(marks, ((batch.reward <= 2) | (batch.reward >= 6)).float())
    replay.save_segments(tmp_path / "c1")
    loaded = Replay.load_segments(tmp_path / "c1")
    a, want = replay.sample_marked(256, "scripted-success")
    b, got = loaded.sample_marked(256, "scripted-success")
    assert torch.equal(a.reward, b.reward) and torch.equal(got, want)
    a, want = replay.sample_marked(256, "success")
    b, got = loaded.sample_marked(256, "success")
    assert torch.equal(a.reward, b.reward) and torch.equal(got, want)


@pytest.mark.parametrize("layout", ["segments", "file"])
def test_scripted_marks_survive_save_and_load(tmp_path: Path, layout: str) -> None:
    replay = _segmented(capacity=12)
    replay.extend(transitions(0, 5), scripted=True)
    replay.extend(transitions(5, 4))
    if layout == "segments":
        replay.save_segments(tmp_path / "c1")
        loaded = Replay.load_segments(tmp_path / "c1")
    else:
        replay.save(tmp_path / "r.safetensors")
        loaded = Replay.load(tmp_path / "r.safetensors")
    assert loaded.marks_known and loaded.scripted_rows == 5
    _, marks = loaded.sample_marked(200)
    _, want = replay.sample_marked(200)
    assert torch.equal(marks, want)


def test_a_replay_saved_before_the_marks_loads_unmarked(tmp_path: Path) -> None:
    """Older checkpoints have no ``scripted`` tensor: they load with every mark 0 and
    marks_known False, and a later save that links their segments stays readable."""
    from safetensors.numpy import load_file, save_file

    replay = _segmented(capacity=12)
    replay.extend(transitions(0, 9), scripted=True)
    replay.save_segments(tmp_path / "c1")
    for seg in (tmp_path / "c1").glob("seg_*.safetensors"):  # as an older version wrote it
        arrays = load_file(str(seg))
        del arrays["scripted"]
        save_file(arrays, str(seg))
    old = Replay.load_segments(tmp_path / "c1")
    assert not old.marks_known and old.scripted_rows == 0 and len(old) == 9
    old.extend(transitions(9, 2), scripted=True)  # segment 2 rewritten, 0 and 1 linked
    old.save_segments(tmp_path / "c2", previous=tmp_path / "c1")
    again = Replay.load_segments(tmp_path / "c2")
    assert not again.marks_known and again.scripted_rows == 2  # rows 9, 10 (8 read as 0)
