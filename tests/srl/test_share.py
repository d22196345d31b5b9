"""Shared encoders: a packed run and an ``hf://`` one load back to identical latents."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.cli.main import main
from graspsrl.datasets.reader import open_dataset
from graspsrl.srl import load_encoder
from graspsrl.srl.share import pack_run
from graspsrl.srl.sources import MEMBERS

COMMIT = "fedcba9876543210fedcba9876543210fedcba98"


def _latents(encoder, x: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        return encoder(x).numpy()


@pytest.fixture(scope="module")
def frames(tiny_dataset: str) -> torch.Tensor:
    ds = open_dataset(tiny_dataset)
    return torch.from_numpy(np.stack([ds.level("L3", i) for i in range(4)]))  # (4,12,128,128)


def test_a_packed_run_loads_back_to_identical_latents(
    srl_run, frames: torch.Tensor, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = srl_run("ae").run_dir
    out = tmp_path / "enc.zip"
    main(["srl", "pack", str(run), str(out)])
    assert "packed" in capsys.readouterr().err
    with zipfile.ZipFile(out) as z:
        assert z.namelist() == list(MEMBERS)
        assert "library_name: graspsrl" in z.read("README.md").decode()
    assert out.stat().st_size < (run / "checkpoint.safetensors").stat().st_size  # no Adam
    want = _latents(load_encoder(run), frames)
    assert want.shape == (4, 256)
    np.testing.assert_array_equal(_latents(load_encoder(out), frames), want)
    with pytest.raises(SystemExit) as info:  # exists already
        main(["srl", "pack", str(run), str(out)])
    assert info.value.code == 2


def test_srl_push_dry_run_and_an_hf_id_from_the_hub_cache(
    srl_run, frames: torch.Tensor, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    import huggingface_hub.constants as hub

    run = srl_run("ae").run_dir
    main(["srl", "push", str(run), "--repo-id", "me/tiny-ae-l3", "--dry-run", "--json"])
    plan = json.loads(capsys.readouterr().out)
    assert [f for f, _ in plan["files"]] == list(MEMBERS) and not plan["uploaded"]

    # the repo as a download leaves it in the hub cache, read offline
    cache = tmp_path / "hub"
    repo = cache / "models--me--tiny-ae-l3"
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(COMMIT)
    snap = repo / "snapshots" / COMMIT
    snap.mkdir(parents=True)
    with zipfile.ZipFile(pack_run(run, tmp_path / "enc.zip")) as z:
        z.extractall(snap)
    monkeypatch.setattr(hub, "HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(hub, "HF_HUB_OFFLINE", True)
    want = _latents(load_encoder(run), frames)
    np.testing.assert_array_equal(_latents(load_encoder("hf://me/tiny-ae-l3"), frames), want)

    from graspsrl.errors import ArtifactError

    with pytest.raises(ArtifactError, match="cannot fetch hf://me/absent"):
        load_encoder("hf://me/absent")
    with pytest.raises(SystemExit) as info:
        main(["srl", "push", str(tmp_path), "--repo-id", "me/x", "--dry-run"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an SRL run" in err[0]
