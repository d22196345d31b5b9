"""load_policy(RUN) on raw and wrapped observations; `graspsrl rollout --policy RUN|random`."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import graspsrl  # noqa: F401 - registers the ids
from graspsrl.cli.main import main
from graspsrl.collect import ClutterGraspEnv
from graspsrl.datasets import open_dataset
from graspsrl.rl import Backend, load_policy, new_run, rl_config, train
from tests.worlds import LIGHT_SET, light_world

WORLD = light_world()
"""The light world (:mod:`tests.worlds`): what these tests check is the policy's plumbing,
not the bin."""


@pytest.fixture(scope="module")
def truth_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = dataclasses.replace(
        rl_config("tiny"), robots=1, steps=20, warmup=16, eval_trials=0, checkpoint_every=20
    )
    out = tmp_path_factory.mktemp("policy") / "truth"
    train(new_run(cfg, "truth", world=WORLD, backend=Backend("inline")), out)
    return out


def test_loaded_policy_acts_alike_on_raw_and_wrapped_observations(truth_run: Path) -> None:
    policy = load_policy(truth_run)
    assert policy.learner_step == 20
    raw_env = ClutterGraspEnv(config=WORLD)
    wrapped = gymnasium.make("graspsrl/ClutterGraspTruth-v0", config=WORLD)
    try:
        obs, info = raw_env.reset(seed=4)
        wobs, winfo = wrapped.reset(seed=4)
        a_raw, a_wrapped = policy.act(obs, info), policy.act(wobs)
        assert a_raw.shape == (6,) and a_raw.dtype == np.float32
        assert np.all(np.abs(a_raw) <= 1.0)
        np.testing.assert_allclose(a_raw, a_wrapped, atol=1e-6)
        np.testing.assert_array_equal(policy(obs, info), a_raw)  # deterministic, noise-free
    finally:
        raw_env.close()
        wrapped.close()


def test_rollout_plays_a_run_and_records_it(truth_run: Path, tmp_path: Path, capsys) -> None:
    rec = tmp_path / "rec"
    main(["rollout", "--policy", str(truth_run), "--episodes", "2", "--seed", "3", "--json",
          "--paired", "--record", str(rec)])  # fmt: skip
    row = json.loads(capsys.readouterr().out)
    assert row["episodes"] == 2 and row["paired"] is True
    for key in ("success_rate", "ci95", "target_success_rate", "any_success_rate"):
        assert key in row
    assert len(open_dataset(rec).episodes) == 2


def test_rollout_random_and_unknown_policy(capsys) -> None:
    main(["rollout", "--policy", "random", "--episodes", "1", "--preset", "tiny", *LIGHT_SET,
          "--json"])  # fmt: skip
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    with pytest.raises(SystemExit) as err:
        main(["rollout", "--policy", "nonsense", "--episodes", "1", "--preset", "tiny"])
    assert err.value.code == 2
    assert "unknown policy" in capsys.readouterr().err
