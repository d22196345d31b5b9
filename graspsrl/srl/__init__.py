"""State representation learning: the paper's encoder/decoder and seven models.

Public face::

    make_encoder(preset, in_channels)  # (B,C,128,128) in [-1,1] -> (mean, log_sigma), (B,256) each
    make_decoder(preset, out_channels) # (B,256) -> (B,C,128,128) in [-1,1]
    build_model(name, network=..., channels=...)  # ae, vae, beta_vae, sae, fm, fm_ae, fm_beta_vae
    train(srl_config(preset), data, out)          # a resumable run directory
    evaluate(run, data)                           # psnr, mse, probe R², KNN-MSE, FM error
    load_encoder(run)                             # frozen: level tensor -> latent mean (B,256)
"""

from __future__ import annotations

from graspsrl.srl.checkpoint import LatentEncoder, load_encoder, load_model
from graspsrl.srl.config import LEVELS, MODELS, SRLConfig, srl_config
from graspsrl.srl.evaluate import evaluate
from graspsrl.srl.models import LossOutput, SRLModel, build_model, known_models
from graspsrl.srl.networks import (
    LATENT_DIM,
    Decoder,
    Encoder,
    NetSpec,
    SpatialEncoder,
    make_decoder,
    make_encoder,
    make_spatial_encoder,
    net_spec,
)
from graspsrl.srl.train import Progress, TrainResult, train

__all__ = [
    "LATENT_DIM",
    "LEVELS",
    "MODELS",
    "Decoder",
    "Encoder",
    "LatentEncoder",
    "LossOutput",
    "NetSpec",
    "Progress",
    "SRLConfig",
    "SRLModel",
    "SpatialEncoder",
    "TrainResult",
    "build_model",
    "evaluate",
    "known_models",
    "load_encoder",
    "load_model",
    "make_decoder",
    "make_encoder",
    "make_spatial_encoder",
    "net_spec",
    "srl_config",
    "train",
]
