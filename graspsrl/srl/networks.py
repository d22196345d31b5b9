"""The paper's encoder (Table I) and decoder (Table II), plus smaller presets.

Shapes (every preset): the encoder maps a level tensor ``(B, C, 128, 128)`` float in
``[-1, 1]`` to ``(mean, log_sigma)``, each ``(B, 256)``; the decoder maps ``(B, 256)`` to
``(B, C, 128, 128)`` in ``[-1, 1]`` (tanh). ``C`` is 3 (L0, L1), 6 (L2) or 12 (L3).

Building blocks, as in the paper's "Structures of Deep Neural Networks" paragraph:

* every convolution is followed by batch normalisation and ReLU, except the last
  convolution of a network (the 1×1 heads of the encoder, the 1×1 output conv of the
  decoder);
* a residual block is Darknet-53's: 1×1 conv to half the width, 3×3 conv back to the full
  width, identity added (``x + f(x)``);
* stride-2 convolutions (``3×3/2``, padding 1) halve the size; the decoder's transposed
  convolutions (``3×3/2``, padding 1, output padding 1) double it and use leaky ReLU
  (slope 0.1, Darknet's); the convolutions inside the decoder's residual blocks keep
  BN + ReLU;
* the encoder's heads are a 1×1 convolution to 256 channels followed by a global average
  pool, one for the mean and one for log σ.

Decision (the paper is silent or self-contradictory):

* Table II's first row, "Deconvolutional 512 3×3/8 → 8×8", starts from a latent vector.
  A 3×3 kernel cannot turn a 1×1 map into an 8×8 one with every output pixel depending on
  the latent, so the latent is viewed as ``(B, 256, 1, 1)`` and mapped by a transposed
  convolution with kernel 8 and stride 8 (equivalently a fully connected layer to
  ``512·8·8`` reshaped): the "/8" upsampling of the table, with full spatial freedom.
* The SAE encoder (see :class:`SpatialEncoder`) reuses Table I's trunk up to its
  128-filter stage.

Presets keep the structure and change only widths and repeat counts; the latent size is
256 in every preset because the RL stage consumes ``(B, 256)``.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from graspsrl.config import check_preset, require

LATENT_DIM = 256
IMAGE_SIZE = 128
LEAKY_SLOPE = 0.1


@dataclass(frozen=True)
class NetSpec:
    """Widths and repeat counts of the encoder/decoder; ``paper`` is Tables I–II."""

    stem: int
    """Filters of the encoder's first 3×3 convolution (Table I: 16)."""
    widths: tuple[int, int, int, int, int]
    """Filters of the five stride-2 convolutions (Table I: 32, 64, 128, 256, 512)."""
    enc_repeats: tuple[int, int, int, int, int]
    """Residual blocks after each stride-2 convolution (Table I: 1, 2, 8, 8, 4)."""
    dec_widths: tuple[int, int, int, int, int]
    """Filters of the decoder's five upsampling deconvolutions (Table II: 512 … 32)."""
    dec_repeats: tuple[int, int, int, int, int]
    """Residual blocks after each deconvolution (Table II: 4, 8, 8, 8, 4)."""
    dec_final: int
    """Filters of the decoder's last 3×3 deconvolution (Table II: 16). Kept at 16 in every
    preset: the 1×1 output conv mixes these maps into C <= 12 channels, and fewer maps
    would make L3's four images linear combinations of a handful of shared maps."""
    sae_kernel: int = 4
    """Kernel of the SAE's first (stride-2) convolution (see :class:`SpatialEncoder`)."""

    def __post_init__(self) -> None:
        require(self.stem >= 1 and self.dec_final >= 1, "network widths must be >= 1")
        require(
            all(w >= 2 for w in self.widths + self.dec_widths),
            "network stage widths must be >= 2 (residual blocks halve them)",
        )
        require(
            all(r >= 1 for r in self.enc_repeats + self.dec_repeats),
            "residual repeat counts must be >= 1",
        )
        require(self.sae_kernel in (3, 4), "sae_kernel must be 3 or 4")


Widths = tuple[int, int, int, int, int]
#: Each preset's (stem, widths, enc_repeats, dec_widths, dec_repeats) of :class:`NetSpec`.
_NET_SPECS: dict[str, tuple[int, Widths, Widths, Widths, Widths]] = {
    "paper": (16, (32, 64, 128, 256, 512), (1, 2, 8, 8, 4), (512, 256, 128, 64, 32),
              (4, 8, 8, 8, 4)),
    "cpu": (8, (16, 32, 64, 128, 256), (1, 1, 2, 2, 1), (256, 128, 64, 32, 16), (1, 2, 2, 2, 1)),
    "tiny": (4, (4, 8, 16, 32, 64), (1, 1, 1, 1, 1), (64, 32, 16, 8, 8), (1, 1, 1, 1, 1)),
}  # fmt: skip


def net_spec(preset: str) -> NetSpec:
    """``paper``: Tables I–II exactly; ``cpu``: half the widths, fewer blocks; ``tiny``: an
    eighth of the widths, one block per stage. ``dec_final`` is 16 in all three."""
    stem, widths, enc_repeats, dec_widths, dec_repeats = _NET_SPECS[check_preset(preset)]
    return NetSpec(
        stem=stem,
        widths=widths,
        enc_repeats=enc_repeats,
        dec_widths=dec_widths,
        dec_repeats=dec_repeats,
        dec_final=16,
    )


def conv_bn_relu(c_in: int, c_out: int, kernel: int, stride: int = 1) -> nn.Sequential:
    """Conv (no bias) + BN + ReLU; ``kernel // 2`` padding (a stride-2 3×3 halves the size)."""
    pad = (kernel - 1) // 2 if kernel % 2 else kernel // 2 - 1
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=pad, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


def deconv_bn_leaky(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    """3×3 transposed conv + BN + leaky ReLU; stride 2 doubles the size, stride 1 keeps it."""
    return nn.Sequential(
        nn.ConvTranspose2d(
            c_in, c_out, 3, stride=stride, padding=1, output_padding=stride - 1, bias=False
        ),
        nn.BatchNorm2d(c_out),
        nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
    )


class Residual(nn.Module):
    """Darknet block: ``x + relu(bn(conv3x3(relu(bn(conv1x1(x))))))``; (B,c,H,W) -> same."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            conv_bn_relu(channels, channels // 2, 1),
            conv_bn_relu(channels // 2, channels, 3),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + self.body(x)


def residual_stack(channels: int, repeats: int) -> nn.Sequential:
    return nn.Sequential(*[Residual(channels) for _ in range(repeats)])


class LatentToMap(nn.Module):
    """(B,latent) -> (B,c,size,size): a transposed conv with kernel = stride = ``size`` on the
    latent viewed as a 1×1 map, computed as the equivalent bias-free linear layer."""

    def __init__(self, latent: int, channels: int, size: int) -> None:
        super().__init__()
        self.channels, self.size = channels, size
        self.linear = nn.Linear(latent, channels * size * size, bias=False)

    def forward(self, z: Tensor) -> Tensor:
        return self.linear(z).reshape(z.shape[0], self.channels, self.size, self.size)


class Head(nn.Module):
    """1×1 conv to ``out`` channels (no BN/ReLU: a last conv) + global average pool -> (B,out)."""

    def __init__(self, c_in: int, out: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, out, 1)

    def forward(self, x: Tensor) -> Tensor:
        return self.conv(x).mean(dim=(2, 3))


def coordinate_channels(size: int) -> Tensor:
    """(2, size, size): x (along the width) and y (along the height), each in [-1, 1]."""
    axis = torch.linspace(-1.0, 1.0, size)
    ys, xs = torch.meshgrid(axis, axis, indexing="ij")
    return torch.stack((xs, ys))


class Encoder(nn.Module):
    """Table I: (B,C,128,128) in [-1,1] -> (mean, log_sigma), each (B,256).

    ``rows`` holds the table's rows in order (``conv0``, ``conv1``, ``res1``, …, ``res5``);
    each row's output size is listed by :func:`encoder_rows`.

    ``coord_conv`` (not in the paper; off by default) appends the two
    :func:`coordinate_channels` to the input before ``conv0`` (CoordConv, Liu et al. 2018),
    so ``conv0`` reads ``C + 2`` channels. Table I ends in a global average pool, which
    leaves a position to the padding's edge effects; with the coordinates in the input a
    few filters can carry ``mask · x`` and ``mask · y``, whose pooled means are the
    centroid of what the mask shows.
    """

    def __init__(self, spec: NetSpec, in_channels: int, *, coord_conv: bool = False) -> None:
        super().__init__()
        require(in_channels >= 1, f"in_channels must be >= 1, got {in_channels}")
        self.in_channels = in_channels
        self.coord_conv = coord_conv
        if coord_conv:  # computed, not stored: the checkpoint holds the weights only
            self.register_buffer("coords", coordinate_channels(IMAGE_SIZE), persistent=False)
        c_in = in_channels + (2 if coord_conv else 0)
        rows: dict[str, nn.Module] = {"conv0": conv_bn_relu(c_in, spec.stem, 3)}
        c = spec.stem
        for i, (w, r) in enumerate(zip(spec.widths, spec.enc_repeats, strict=True), start=1):
            rows[f"conv{i}"] = conv_bn_relu(c, w, 3, stride=2)
            rows[f"res{i}"] = residual_stack(w, r)
            c = w
        self.rows = nn.Sequential(OrderedDict(rows))
        self.mean = Head(c, LATENT_DIM)
        self.log_sigma = Head(c, LATENT_DIM)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        if self.coord_conv:
            grid: Tensor = self.coords  # type: ignore[assignment]  # a buffer
            coords = grid.to(x.dtype).expand(x.shape[0], -1, -1, -1)
            x = torch.cat((x, coords), dim=1)  # (B, C+2, 128, 128)
        h = self.rows(x)  # (B, 512, 4, 4) in the paper preset
        return self.mean(h), self.log_sigma(h)


class Decoder(nn.Module):
    """Table II: (B,256) -> (B,C,128,128) in [-1,1].

    ``rows``: ``deconv1`` (the latent as a 1×1 map, kernel-8 stride-8 transposed conv → 8×8,
    computed as the equivalent linear layer; see :class:`LatentToMap`),
    ``res1``, ``deconv2`` … ``res5``, then ``final`` (3×3 deconv + BN + leaky ReLU) and
    ``out`` (1×1 conv to C, tanh).
    """

    def __init__(self, spec: NetSpec, out_channels: int) -> None:
        super().__init__()
        require(out_channels >= 1, f"out_channels must be >= 1, got {out_channels}")
        self.out_channels = out_channels
        w0 = spec.dec_widths[0]
        rows: dict[str, nn.Module] = {
            "deconv1": nn.Sequential(
                LatentToMap(LATENT_DIM, w0, 8),
                nn.BatchNorm2d(w0),
                nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
            ),
            "res1": residual_stack(w0, spec.dec_repeats[0]),
        }
        c = w0
        for i in range(1, 5):
            w = spec.dec_widths[i]
            rows[f"deconv{i + 1}"] = deconv_bn_leaky(c, w, stride=2)
            rows[f"res{i + 1}"] = residual_stack(w, spec.dec_repeats[i])
            c = w
        rows["final"] = deconv_bn_leaky(c, spec.dec_final, stride=1)
        rows["out"] = nn.Sequential(nn.Conv2d(spec.dec_final, out_channels, 1), nn.Tanh())
        self.rows = nn.Sequential(OrderedDict(rows))

    def forward(self, z: Tensor) -> Tensor:
        return self.rows(z)


class SpatialEncoder(nn.Module):
    """SAE encoder: (B,C,128,128) -> 256 feature-point coordinates (B,256) in [-1,1].

    The paper: "four filters with a stride of two for the first convolutional layer and
    filters with a stride of one for the other convolutional layers. Thus, the input
    dimensions for the softmax layer are 64 × 64 × 128." Our reading: the first convolution
    has **4×4 kernels** ("four filters") with stride 2 (128 → 64, exact with padding 1) and
    Table I's 16 filters; every other convolution of Table I's trunk keeps stride 1, and
    the trunk stops after its third stage (``conv3``/``res3``), where Table I has 128
    filters. Reading "four" as a filter *count* would put a 4-channel bottleneck in front
    of a 12-channel L3 input, which nothing else in the paper suggests.

    The softmax input is produced by a 1×1 convolution to 128 channels without BN/ReLU —
    the counterpart of Table I's 1×1 heads (the "last convolution" of the network), so the
    softmax sees unconstrained logits and the smaller presets still give 128 maps, hence
    256 coordinates = the latent size. Spatial softmax (Finn et al. 2016) per channel with
    a learnable positive temperature ``exp(log_temperature)``; the expected ``(x, y)`` in
    ``[-1, 1]`` (x along width) are interleaved: ``(x_0, y_0, x_1, y_1, …)``.
    """

    def __init__(self, spec: NetSpec, in_channels: int) -> None:
        super().__init__()
        require(in_channels >= 1, f"in_channels must be >= 1, got {in_channels}")
        self.in_channels = in_channels
        rows: dict[str, nn.Module] = {
            "conv0": conv_bn_relu(in_channels, spec.stem, spec.sae_kernel, stride=2)
        }
        c = spec.stem
        for i in range(3):
            rows[f"conv{i + 1}"] = conv_bn_relu(c, spec.widths[i], 3, stride=1)
            rows[f"res{i + 1}"] = residual_stack(spec.widths[i], spec.enc_repeats[i])
            c = spec.widths[i]
        rows["keypoints"] = nn.Conv2d(c, LATENT_DIM // 2, 1)
        self.rows = nn.Sequential(OrderedDict(rows))
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def softmax_input(self, x: Tensor) -> Tensor:
        """(B,C,128,128) -> the spatial softmax's logits (B,128,64,64)."""
        return self.rows(x)

    def forward(self, x: Tensor) -> Tensor:
        return spatial_soft_argmax(self.softmax_input(x), self.log_temperature.exp())


def spatial_soft_argmax(logits: Tensor, temperature: Tensor) -> Tensor:
    """(B,K,H,W) logits, scalar temperature > 0 -> (B,2K) expected (x, y) in [-1, 1]."""
    b, k, h, w = logits.shape
    p = torch.softmax(logits.reshape(b, k, h * w) / temperature, dim=-1).reshape(b, k, h, w)
    xs = torch.linspace(-1.0, 1.0, w, device=logits.device, dtype=logits.dtype)
    ys = torch.linspace(-1.0, 1.0, h, device=logits.device, dtype=logits.dtype)
    ex = (p.sum(dim=2) * xs).sum(dim=-1)  # (B, K)
    ey = (p.sum(dim=3) * ys).sum(dim=-1)  # (B, K)
    return torch.stack((ex, ey), dim=-1).reshape(b, 2 * k)


def make_encoder(preset: str, in_channels: int, *, coord_conv: bool = False) -> Encoder:
    """Table I encoder of ``preset`` for ``in_channels`` (3, 6 or 12); see :class:`Encoder`
    for ``coord_conv``."""
    return Encoder(net_spec(preset), in_channels, coord_conv=coord_conv)


def make_decoder(preset: str, out_channels: int) -> Decoder:
    """Table II decoder of ``preset`` for ``out_channels`` (3, 6 or 12)."""
    return Decoder(net_spec(preset), out_channels)


def make_spatial_encoder(preset: str, in_channels: int) -> SpatialEncoder:
    """SAE encoder of ``preset``: (B,C,128,128) -> (B,256) feature points."""
    return SpatialEncoder(net_spec(preset), in_channels)


def encoder_rows(spec: NetSpec) -> list[tuple[str, int, int]]:
    """Table I as ``(row, channels, size)``: the output expected after each encoder row."""
    rows = [("conv0", spec.stem, IMAGE_SIZE)]
    size = IMAGE_SIZE
    for i, w in enumerate(spec.widths, start=1):
        size //= 2
        rows += [(f"conv{i}", w, size), (f"res{i}", w, size)]
    return rows


def decoder_rows(spec: NetSpec, out_channels: int) -> list[tuple[str, int, int]]:
    """Table II as ``(row, channels, size)``: the output expected after each decoder row."""
    rows: list[tuple[str, int, int]] = []
    size = 8
    for i, w in enumerate(spec.dec_widths, start=1):
        rows += [(f"deconv{i}", w, size), (f"res{i}", w, size)]
        size *= 2
    return rows + [("final", spec.dec_final, IMAGE_SIZE), ("out", out_channels, IMAGE_SIZE)]
