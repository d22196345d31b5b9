"""Run directories: config, resume, workers, refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from graspsrl.errors import ArtifactError, ConfigError, DatasetError
from graspsrl.srl import SRLConfig, load_encoder, load_model, train
from graspsrl.srl.checkpoint import read_run_info
from graspsrl.srl.data import StepBatches, split_episodes

from .conftest import fast_config


def _rows(run: Path) -> list[dict]:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    for r in rows:
        r.pop("samples_per_s", None)  # timings differ between runs
        share = r.pop("data_wait_share", None)
        assert share is None or 0.0 <= share <= 1.0
    return rows


def test_resume_with_workers_equals_an_uninterrupted_run(tiny_dataset: str, tmp_path: Path) -> None:
    # fm_beta_vae: transitions, VAE noise and Adam state all have to survive the restart;
    # the resumed half streams through a DataLoader worker process.
    def cfg(steps: int, workers: int = 0) -> SRLConfig:
        every = {"log_every": 2, "eval_every": 2, "checkpoint_every": 2}
        return fast_config(
            "fm_beta_vae", steps=steps, in_memory=False, num_workers=workers, **every
        )

    whole, part = tmp_path / "whole", tmp_path / "part"
    assert train(cfg(4), tiny_dataset, whole).step == 4
    assert train(cfg(2), tiny_dataset, part).step == 2
    with (part / "metrics.jsonl").open("a") as f:  # a row logged after the checkpoint
        f.write('{"step": 3, "split": "train", "loss": 1.0}\n')
    assert train(cfg(4, workers=1), tiny_dataset, part, resume=True).step == 4

    a = load_file(str(whole / "checkpoint.safetensors"))
    b = load_file(str(part / "checkpoint.safetensors"))
    assert a.keys() == b.keys() and any(k.startswith("optim/") for k in a)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert _rows(whole) == _rows(part)
    assert [(r["step"], r["split"]) for r in _rows(part)] == [
        (2, "train"), (2, "val"), (4, "train"), (4, "val")
    ]  # fmt: skip
    assert read_run_info(part).config.num_workers == 1
    assert sorted(p.name for p in (part / "recon").iterdir()) == [
        "step_0000002.png", "step_0000004.png"
    ]  # fmt: skip


def test_run_directory_records_config_dataset_split_versions(
    tiny_dataset: str, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    train(fast_config("ae", steps=2, log_every=1), tiny_dataset, run)
    meta = json.loads((run / "config.json").read_text())
    assert meta["srl"]["model"] == "ae" and meta["srl"]["steps"] == 2 and meta["srl"]["lr"] == 1e-2
    assert meta["in_channels"] == 12
    assert meta["dataset"]["path"] == str(Path(tiny_dataset).resolve())
    assert meta["dataset"]["num_episodes"] == 8 and len(meta["dataset"]["id"]) == 16
    assert sorted(meta["split"]["train"] + meta["split"]["val"]) == list(range(8))
    assert len(meta["split"]["val"]) == 2  # ceil(0.2 · 8)
    assert {"python", "torch", "numpy", "safetensors"} <= set(meta["versions"])
    rows = _rows(run)
    assert [(r["step"], r["split"]) for r in rows] == [(1, "train"), (2, "train"), (2, "val")]

    with pytest.raises(ArtifactError, match="already holds a run"):
        train(fast_config("ae", steps=2), tiny_dataset, run)
    with pytest.raises(
        ConfigError, match=r"cannot resume with a different config \(model: 'ae' -> 'vae'"
    ):
        train(fast_config("vae", steps=4), tiny_dataset, run, resume=True)
    done = train(fast_config("ae", steps=2), tiny_dataset, run, resume=True)  # nothing left to do
    assert done.step == 2 and _rows(run) == rows


def test_loading_refuses_anything_but_safetensors(tiny_dataset: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(fast_config("sae", steps=2), tiny_dataset, run)
    pickled = run / "checkpoint.pt"
    torch.save({"x": torch.zeros(1)}, pickled)  # a pickle: must never be opened
    with pytest.raises(ArtifactError, match="only .safetensors checkpoints are read"):
        load_encoder(pickled)
    (run / "checkpoint.safetensors").write_bytes(b"\x80\x04garbage-not-a-header")
    with pytest.raises(ArtifactError, match="not a safetensors file"):
        load_model(run)
    with pytest.raises(ArtifactError, match="not an SRL run"):
        load_encoder(tmp_path)


def test_bad_inputs_are_one_line_errors(tiny_dataset: str, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="dataset not found"):
        train(fast_config("ae"), tmp_path / "missing", tmp_path / "r1")
    with pytest.raises(ConfigError, match="batch_size must be >= 2"):
        fast_config("ae", batch_size=1)
    with pytest.raises(DatasetError, match="fewer than batch size"):
        train(fast_config("ae", batch_size=4096), tiny_dataset, tmp_path / "r2")


def test_split_and_batches_are_seeded_functions() -> None:
    train_eps, val_eps = split_episodes(list(range(10)), 0.2, seed=3)
    assert (train_eps, val_eps) == split_episodes(list(range(10)), 0.2, seed=3)
    assert len(val_eps) == 2 and sorted(train_eps + val_eps) == list(range(10))
    with pytest.raises(DatasetError, match="at least 2"):
        split_episodes([0], 0.2, seed=0)
    full = list(StepBatches(10, 3, seed=1, start=0, steps=7))
    assert list(StepBatches(10, 3, seed=1, start=4, steps=7)) == full[4:]
    epoch0 = sum(full[:3], [])
    assert len(set(epoch0)) == 9  # one epoch = 3 disjoint batches, the remainder dropped


def test_training_threads_are_set_for_the_run_and_restored(
    tiny_dataset: str, tmp_path: Path
) -> None:
    seen: list[int] = []
    before = torch.get_num_threads()
    train(
        fast_config("ae", steps=2, threads=1),
        tiny_dataset,
        tmp_path / "run",
        callback=lambda p: seen.append(torch.get_num_threads()),
    )
    assert seen == [1, 1] and torch.get_num_threads() == before
    assert SRLConfig().threads == 1
    with pytest.raises(ConfigError, match="threads must be >= 0"):
        SRLConfig(threads=-1)


def test_a_coord_conv_run_reloads_with_its_coordinates(tiny_dataset: str, tmp_path: Path) -> None:
    run = tmp_path / "cc"
    train(fast_config("fm_ae", steps=2, coord_conv=True), tiny_dataset, run)
    meta = json.loads((run / "config.json").read_text())
    assert meta["srl"]["coord_conv"] is True
    model, info, _ = load_model(run)
    assert info.config.coord_conv and model.encoder.rows.conv0[0].weight.shape[1] == 14
    x = torch.randint(0, 256, (2, 12, 128, 128), dtype=torch.uint8)
    z = load_encoder(run)(x)
    assert z.shape == (2, 256)
    assert torch.allclose(z, model.encode(x.float() / 127.5 - 1.0), atol=1e-5)
    with pytest.raises(ConfigError, match="coord_conv"):  # the architecture is not resumable
        train(fast_config("fm_ae", steps=4), tiny_dataset, run, resume=True)
