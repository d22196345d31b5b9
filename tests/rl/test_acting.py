"""Acting: the scripted-policy schedule, exploration noise, the robot's actor policy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspsrl.errors import ConfigError
from graspsrl.rl import ActorPolicy, perturb, rl_config, scripted_probability, use_scripted


@pytest.mark.parametrize(
    ("step", "expected"),
    [(0, 1.0), (250, 0.7625), (500, 0.525), (1000, 0.05), (5000, 0.05)],
)
def test_scripted_probability_decays_linearly_then_holds(step: int, expected: float) -> None:
    assert scripted_probability(step, 1000) == pytest.approx(expected)


def test_scripted_probability_custom_ends_and_bad_input() -> None:
    assert scripted_probability(5, 10, start=0.5, end=0.0) == pytest.approx(0.25)
    with pytest.raises(ConfigError, match="horizon"):
        scripted_probability(0, 0)
    with pytest.raises(ConfigError, match="step"):
        scripted_probability(-1, 10)


def test_use_scripted_follows_the_schedule() -> None:
    cfg = dataclasses.replace(rl_config("tiny"), scripted_horizon=100)
    rng = np.random.default_rng(0)
    assert all(use_scripted(rng, 0, cfg) for _ in range(200))  # p = 1
    late = np.mean([use_scripted(rng, 10_000, cfg) for _ in range(20_000)])
    assert late == pytest.approx(0.05, abs=0.01)
    mid = np.mean([use_scripted(rng, 50, cfg) for _ in range(20_000)])
    assert mid == pytest.approx(0.525, abs=0.02)


def test_perturb_adds_sigma_noise_and_clips() -> None:
    rng = np.random.default_rng(0)
    noisy = np.stack([perturb(np.zeros(6), 0.05, rng) for _ in range(20_000)])
    assert noisy.dtype == np.float32 and noisy.shape == (20_000, 6)
    assert noisy.std() == pytest.approx(0.05, rel=0.03)
    assert abs(noisy.mean()) < 0.002
    edge = np.stack([perturb(np.ones(6), 0.05, rng) for _ in range(1000)])
    assert edge.max() == 1.0 and edge.min() < 1.0
    clipped = perturb(np.array([2.0, -3.0, 0.3]), 0.0, rng)
    np.testing.assert_array_equal(clipped, np.array([1.0, -1.0, 0.3], np.float32))


def test_actor_policy_acts_on_one_sample_in_range() -> None:
    cfg = rl_config("tiny")
    policy = ActorPolicy(cfg, seed=1)
    latent, state = np.zeros(256, np.float32), np.array([1.0, 0.2], np.float32)
    clean = policy.act(latent, state, noise=False)
    assert clean.shape == (6,) and np.all(np.abs(clean) <= 1.0)
    assert np.all(np.abs(clean) < 0.05)  # DDPG's small final-layer init: actions start near 0
    noisy = np.stack([policy.act(latent, state) for _ in range(2000)])
    assert noisy.std(axis=0) == pytest.approx(np.full(6, 0.05), rel=0.1)
    first, second = ActorPolicy(cfg, seed=2), ActorPolicy(cfg, seed=2)  # same seed, same noise
    np.testing.assert_array_equal(first.act(latent, state), second.act(latent, state))
    assert not np.array_equal(
        ActorPolicy(cfg, seed=3).act(latent, state), second.act(latent, state)
    )
