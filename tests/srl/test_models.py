"""Contract every SRL model must pass, on the real tiny dataset."""

from __future__ import annotations

import json
from collections.abc import Callable

import pytest
import torch

from graspsrl.config import resolve
from graspsrl.errors import ConfigError
from graspsrl.srl import MODELS, TrainResult, build_model, known_models, load_encoder, load_model
from graspsrl.srl.config import srl_config
from graspsrl.srl.data import scale_images
from graspsrl.srl.models import (
    TRANSITION_MODELS,
    kl_standard_normal,
    reconstruction_loss,
    uses_transitions,
)

# Stated factor: within 16 steps (tiny nets, batch 4, lr 1e-2; plain fm 1e-3) the mean
# training loss of steps 13–16 is at most 0.6 × that of steps 1–4.
LOSS_FACTOR = 0.6


def test_registry_matches_config_and_lists_known_names() -> None:
    assert known_models() == MODELS == (
        "ae", "vae", "beta_vae", "sae", "fm", "fm_ae", "fm_beta_vae"
    )  # fmt: skip
    with pytest.raises(ConfigError) as err:
        build_model("fmae", network="tiny", channels=12)
    assert str(err.value) == (
        "unknown model 'fmae'; known: ae, vae, beta_vae, sae, fm, fm_ae, fm_beta_vae"
    )
    with pytest.raises(ConfigError, match="unknown model 'fmae'; known: ae, vae"):
        resolve(srl_config, "tiny", None, {"model": "fmae"})


@pytest.mark.parametrize("name", MODELS)
def test_model_kinds(name: str) -> None:
    model = build_model(name, network="tiny", channels=3)
    assert model.name == name
    assert model.uses_transitions == uses_transitions(name) == (name in TRANSITION_MODELS)
    has_decoder = name != "fm"
    assert (model.reconstruct(torch.zeros(2, 3, 128, 128)) is not None) == has_decoder


def test_loss_normalisation() -> None:
    x = torch.zeros(2, 3, 128, 128)
    recon, mse = reconstruction_loss(x + 0.5, x)
    assert float(mse) == pytest.approx(0.25)
    assert float(recon) == pytest.approx(0.25 * 3 * 128 * 128)  # summed over pixels
    mean, log_sigma = torch.zeros(4, 256), torch.zeros(4, 256)
    assert float(kl_standard_normal(mean, log_sigma)) == 0.0
    assert float(kl_standard_normal(mean + 1.0, log_sigma)) == pytest.approx(0.5 * 256)


def _rows(run: TrainResult, split: str) -> list[dict]:
    lines = (run.run_dir / "metrics.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["split"] == split]


@pytest.mark.parametrize("name", MODELS)
def test_training_loss_falls(name: str, srl_run: Callable[[str], TrainResult]) -> None:
    run = srl_run(name)
    train_rows = _rows(run, "train")
    assert [r["step"] for r in train_rows] == [4, 8, 12, 16]
    first, last = train_rows[0]["loss"], train_rows[-1]["loss"]
    assert last <= LOSS_FACTOR * first, f"{name}: loss {first:.4g} -> {last:.4g}"
    (val,) = _rows(run, "val")
    assert val["step"] == 16 and val["loss"] > 0
    parts = {"fm"} if name == "fm" else {"recon", "mse"}
    assert parts <= set(train_rows[-1]) and parts <= set(val)
    assert ("kl" in val) == (name in ("vae", "beta_vae", "fm_beta_vae"))
    png = run.run_dir / "recon" / "step_0000016.png"
    assert png.is_file() == (name != "fm")


@pytest.mark.parametrize("name", MODELS)
@torch.no_grad()
def test_save_load_bit_identical(
    name: str, srl_run: Callable[[str], TrainResult], tiny_dataset: str
) -> None:
    run = srl_run(name)
    trained = run.model.eval()
    loaded, info, step = load_model(run.run_dir)
    assert step == 16 and info.config.model == name and info.in_channels == 12
    from graspsrl.datasets import open_dataset

    ds = open_dataset(tiny_dataset).torch_dataset(level="L3", kind="transitions")
    items = [ds[i] for i in (0, 5, 11)]
    u = torch.stack([it["x"] for it in items])
    x = scale_images(u)
    assert torch.equal(trained.encode(x), loaded.encode(x))
    if name != "fm":
        assert torch.equal(trained.reconstruct(x), loaded.reconstruct(x))
    if uses_transitions(name):
        state = torch.stack([it["state"] for it in items])
        action = torch.stack([it["action"] for it in items])
        z = trained.encode(x)
        assert torch.equal(
            trained.predict_next(z, state, action), loaded.predict_next(z, state, action)
        )
    encoder = load_encoder(run.run_dir)
    assert not encoder.training and not any(p.requires_grad for p in encoder.parameters())
    z_u8 = encoder(u)
    assert z_u8.shape == (3, 256) and not z_u8.requires_grad
    assert torch.equal(z_u8, trained.encode(x))
    assert torch.equal(encoder(x), z_u8)  # float input on the [-1, 1] scale
    encoder.train()
    assert not encoder.training
