"""Shared fixtures: a real tiny dataset (collected in pybullet, preprocessed L0..L3)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

SLOW_FIRST = (
    "tests/datasets/test_faults.py",
    "tests/test_experiment.py",
    "tests/datasets/test_s3.py",
    "tests/cli/test_pipeline.py",
    "tests/collect/test_presets_same_task.py",
    "tests/test_ray_backend.py",
    "tests/datasets/test_collect.py",
    "tests/rl/test_baselines.py",
    "tests/core/test_lock.py",
    "tests/srl/test_models.py",
)
"""The slowest test files (the ``--durations`` of recent runs), longest first. ``--dist
loadfile`` hands files to the two workers in collection order, so the long ones go out
first and the short ones fill in behind them, rather than one long file ending the run
alone on one worker."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Collect :data:`SLOW_FIRST`'s files first, in its order; the rest keep theirs."""
    rank = {path: i for i, path in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))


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
def other_dataset(tmp_path_factory) -> str:
    """A second real tiny dataset, another seed (3 episodes, 1 shard), levels L0..L3."""
    import dataclasses

    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    path = tmp_path_factory.mktemp("other") / "data"
    cfg = dataclasses.replace(collect_config("tiny"), episodes=3, workers=1, seed=7)
    collect(cfg, path)
    preprocess(PreprocessConfig(workers=1), path)
    return str(path)


@pytest.fixture(scope="session")
def s3_server():
    """A real S3 protocol server (moto's server mode) on 127.0.0.1, with one bucket.

    Yields ``{"endpoint": url, "bucket": name, "env": {...}}``: the AWS variables a client
    (s3fs in this process or a ``graspsrl`` subprocess) needs to reach it.
    """
    from tests.s3_server import s3_server as serve

    with serve("graspsrl-test", "graspsrl-test-key", "graspsrl-test-SECRET-value") as server:
        yield server


@pytest.fixture()
def bad_input(capsys):
    """``bad_input(argv)`` runs ``graspsrl argv`` in this process, asserts exit 2 and one
    ``error:`` line on stderr (after typer's usage line, for a usage error), and returns
    that line."""
    from graspsrl.cli.main import main

    def run(argv: list[str], *, usage: bool = False) -> str:
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == (2 if usage else 1), lines
        if usage:
            assert lines[0].startswith("Usage: "), lines
        assert lines[-1].startswith("error: "), lines
        return lines[-1]

    return run
