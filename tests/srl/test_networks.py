"""Tables I–II, row by row, and the SAE's spatial softmax."""

from __future__ import annotations

import pytest
import torch

from graspsrl.errors import ConfigError
from graspsrl.srl.networks import (
    NetSpec,
    decoder_rows,
    encoder_rows,
    make_decoder,
    make_encoder,
    make_spatial_encoder,
    net_spec,
    spatial_soft_argmax,
)

# Table I: (row, filters, output size); Table II likewise (the last row's filters = C).
TABLE_I = [
    ("conv0", 16, 128), ("conv1", 32, 64), ("res1", 32, 64), ("conv2", 64, 32), ("res2", 64, 32),
    ("conv3", 128, 16), ("res3", 128, 16), ("conv4", 256, 8), ("res4", 256, 8),
    ("conv5", 512, 4), ("res5", 512, 4),
]  # fmt: skip
TABLE_II = [
    ("deconv1", 512, 8), ("res1", 512, 8), ("deconv2", 256, 16), ("res2", 256, 16),
    ("deconv3", 128, 32), ("res3", 128, 32), ("deconv4", 64, 64), ("res4", 64, 64),
    ("deconv5", 32, 128), ("res5", 32, 128), ("final", 16, 128),
]  # fmt: skip


def _trace(rows: torch.nn.Sequential, x: torch.Tensor) -> list[tuple[str, tuple[int, ...]]]:
    seen: list[tuple[str, tuple[int, ...]]] = []
    hooks = [
        m.register_forward_hook(lambda _m, _i, o, n=name: seen.append((n, tuple(o.shape))))
        for name, m in rows.named_children()
    ]
    try:
        rows(x)
    finally:
        for h in hooks:
            h.remove()
    return seen


def test_paper_spec_is_tables_i_and_ii() -> None:
    spec = net_spec("paper")
    assert encoder_rows(spec) == TABLE_I
    assert decoder_rows(spec, 12) == TABLE_II + [("out", 12, 128)]
    assert spec.enc_repeats == (1, 2, 8, 8, 4) and spec.dec_repeats == (4, 8, 8, 8, 4)


def test_paper_residual_counts_and_bottlenecks() -> None:
    enc = make_encoder("paper", 3)
    counts = [len(getattr(enc.rows, f"res{i}")) for i in range(1, 6)]
    assert counts == [1, 2, 8, 8, 4]
    block = enc.rows.res3[0].body  # 1×1 to half the width, then 3×3 back
    assert block[0][0].weight.shape == (64, 128, 1, 1)
    assert block[1][0].weight.shape == (128, 64, 3, 3)
    dec = make_decoder("paper", 3)
    assert [len(getattr(dec.rows, f"res{i}")) for i in range(1, 6)] == [4, 8, 8, 8, 4]


@pytest.mark.parametrize("channels", [3, 6, 12])
@torch.no_grad()
def test_paper_encoder_decoder_every_row(channels: int) -> None:
    enc, dec = make_encoder("paper", channels).eval(), make_decoder("paper", channels).eval()
    x = torch.rand(1, channels, 128, 128) * 2 - 1
    got = _trace(enc.rows, x)
    assert got == [(n, (1, c, s, s)) for n, c, s in TABLE_I]
    mean, log_sigma = enc(x)
    assert mean.shape == log_sigma.shape == (1, 256)
    z = torch.randn(1, 256)
    got = _trace(dec.rows, z)
    assert got == [(n, (1, c, s, s)) for n, c, s in TABLE_II + [("out", channels, 128)]]
    y = dec(z)
    assert y.shape == (1, channels, 128, 128)
    assert float(y.abs().max()) <= 1.0


@torch.no_grad()
def test_paper_sae_softmax_input_is_64x64x128_giving_256_coordinates() -> None:
    sae = make_spatial_encoder("paper", 12).eval()
    assert sae.rows.conv0[0].stride == (2, 2) and sae.rows.conv0[0].kernel_size == (4, 4)
    strides = [m.stride for m in sae.modules() if isinstance(m, torch.nn.Conv2d)][1:]
    assert set(strides) == {(1, 1)}
    x = torch.rand(1, 12, 128, 128) * 2 - 1
    assert sae.softmax_input(x).shape == (1, 128, 64, 64)
    points = sae(x)
    assert points.shape == (1, 256)
    assert float(points.abs().max()) <= 1.0


@pytest.mark.parametrize("preset", ["tiny", "cpu"])
@torch.no_grad()
def test_small_presets_keep_the_interface(preset: str) -> None:
    enc, dec = make_encoder(preset, 6).eval(), make_decoder(preset, 6).eval()
    sae = make_spatial_encoder(preset, 6).eval()
    x = torch.rand(2, 6, 128, 128) * 2 - 1
    mean, log_sigma = enc(x)
    assert mean.shape == log_sigma.shape == (2, 256)
    assert dec(mean).shape == (2, 6, 128, 128)
    assert sae.softmax_input(x).shape == (2, 128, 64, 64) and sae(x).shape == (2, 256)
    paper = sum(p.numel() for p in make_encoder("paper", 6).parameters())
    assert sum(p.numel() for p in enc.parameters()) < paper / 4


def test_spatial_soft_argmax_finds_peaks() -> None:
    logits = torch.full((1, 2, 64, 64), -1e4)
    logits[0, 0, 0, 63] = 0.0  # top right: x = +1, y = -1
    logits[0, 1, 32, 16] = 0.0
    pts = spatial_soft_argmax(logits, torch.tensor(1.0))
    lin = torch.linspace(-1, 1, 64)
    assert torch.allclose(pts, torch.tensor([[1.0, -1.0, float(lin[16]), float(lin[32])]]))
    flat = spatial_soft_argmax(torch.zeros(1, 1, 8, 8), torch.tensor(1.0))
    assert torch.allclose(flat, torch.zeros(1, 2), atol=1e-6)


def test_bad_presets_and_specs_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown preset 'huge'"):
        make_encoder("huge", 3)
    with pytest.raises(ConfigError, match="repeat counts"):
        NetSpec(4, (4, 8, 16, 32, 64), (1, 0, 1, 1, 1), (64, 32, 16, 8, 4), (1,) * 5, 4)
    with pytest.raises(ConfigError, match="in_channels"):
        make_encoder("tiny", 0)


def test_coordinate_channels_are_x_along_the_width_and_y_along_the_height() -> None:
    from graspsrl.srl.networks import coordinate_channels

    c = coordinate_channels(5)
    assert c.shape == (2, 5, 5)
    assert torch.allclose(c[0, 3], torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0]))  # x: a row
    assert torch.allclose(c[1, :, 2], torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0]))  # y: a column
    assert torch.equal(c[0, 0], c[0, 4]) and torch.equal(c[1, :, 0], c[1, :, 4])


def test_coord_conv_encoder_reads_two_more_channels_and_stores_no_grid() -> None:
    plain = make_encoder("tiny", 12).eval()
    cc = make_encoder("tiny", 12, coord_conv=True).eval()
    assert plain.rows.conv0[0].weight.shape == (4, 12, 3, 3)
    assert cc.rows.conv0[0].weight.shape == (4, 14, 3, 3)
    assert set(cc.state_dict()) == set(plain.state_dict())  # the grid is computed, not saved
    x = torch.rand(3, 12, 128, 128) * 2 - 1
    mean, log_sigma = cc(x)
    assert mean.shape == log_sigma.shape == (3, 256)
    # conv0 on [x, coords] is conv0's image part on x plus its coordinate part on the grid
    w = cc.rows.conv0[0].weight
    coords = cc.coords.expand(3, -1, -1, -1)
    split = torch.nn.functional.conv2d(x, w[:, :12], padding=1) + torch.nn.functional.conv2d(
        coords, w[:, 12:], padding=1
    )
    whole = cc.rows.conv0[0](torch.cat((x, coords), 1))
    assert torch.allclose(split, whole, atol=1e-5)


def test_coord_conv_is_refused_for_the_sae() -> None:
    from graspsrl.srl import SRLConfig
    from graspsrl.srl.models import build_model

    with pytest.raises(ConfigError, match="coord_conv applies to the Table I encoder"):
        SRLConfig(model="sae", coord_conv=True)
    with pytest.raises(ConfigError, match="coord_conv applies to the Table I encoder"):
        build_model("sae", network="tiny", channels=3, coord_conv=True)
    model = build_model("fm_ae", network="tiny", channels=6, coord_conv=True)
    assert model.encoder.rows.conv0[0].weight.shape[1] == 8
