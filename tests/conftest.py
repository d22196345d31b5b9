"""Shared fixtures: a real tiny dataset (collected in pybullet, preprocessed L0..L3)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> str:
    """Path of a real tiny dataset: 8 scripted episodes in 2 shards, levels L0..L3."""
    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    path = tmp_path_factory.mktemp("tiny") / "data"
    cfg = collect_config("tiny")
    collect(cfg, path)
    preprocess(PreprocessConfig(workers=1), path)
    return str(path)
