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


@pytest.fixture(scope="session")
def s3_server():
    """A real S3 protocol server (moto's server mode) on 127.0.0.1, with one bucket.

    Yields ``{"endpoint": url, "bucket": name, "env": {...}}``: the AWS variables a client
    (s3fs in this process or a ``graspsrl`` subprocess) needs to reach it.
    """
    import socket

    from moto.server import ThreadedMotoServer

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    env = {
        "AWS_ACCESS_KEY_ID": "graspsrl-test-key",
        "AWS_SECRET_ACCESS_KEY": "graspsrl-test-SECRET-value",
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL": endpoint,
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    import s3fs

    fs = s3fs.S3FileSystem(endpoint_url=endpoint)
    fs.mkdir("graspsrl-test")
    try:
        yield {"endpoint": endpoint, "bucket": "graspsrl-test", "env": env, "fs": fs}
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        server.stop()
