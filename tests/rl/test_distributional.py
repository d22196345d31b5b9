"""The categorical projection against hand-computed cases."""

from __future__ import annotations

import pytest
import torch

from graspsrl.rl import project_distribution
from graspsrl.rl.config import return_bounds, rl_config

# Five atoms 0.5 apart, all exactly representable in binary floating point.
ATOMS = torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0])
PROBS = torch.tensor([[0.1, 0.2, 0.3, 0.2, 0.2]])


def project(reward: float, discount: float, probs: torch.Tensor = PROBS) -> torch.Tensor:
    batch = probs.shape[0]
    return project_distribution(
        probs, torch.full((batch,), reward), torch.full((batch,), discount), ATOMS
    )


def test_hand_computed_five_atoms() -> None:
    # T̂z = 0.1 + 0.5 z = (-0.4, -0.15, 0.1, 0.35, 0.6) → atom positions (1.2, 1.7, 2.2, 2.7, 3.2):
    # atom 1: 0.1·0.8 + 0.2·0.3 = 0.14; atom 2: 0.1·0.2 + 0.2·0.7 + 0.3·0.8 + 0.2·0.3 = 0.46
    # atom 3: 0.3·0.2 + 0.2·0.7 + 0.2·0.8 = 0.36; atom 4: 0.2·0.2 = 0.04.
    out = project(0.1, 0.5)
    torch.testing.assert_close(out, torch.tensor([[0.0, 0.14, 0.46, 0.36, 0.04]]))
    # Inside the support, linear interpolation keeps the mean: Σ p_j T̂z_j = 0.15.
    assert float((out * ATOMS).sum()) == pytest.approx(0.15, abs=1e-6)


def test_target_exactly_on_an_atom() -> None:
    # r = 0.5, γ_t = 1 shifts every atom up by one; the top one clamps to v_max.
    torch.testing.assert_close(project(0.5, 1.0), torch.tensor([[0.0, 0.1, 0.2, 0.3, 0.4]]))
    # r = 0.5, γ_t = 0: everything on atom 3, nothing leaks to its neighbours.
    assert project(0.5, 0.0).tolist() == [[0.0, 0.0, 0.0, 1.0, 0.0]]


def test_targets_beyond_the_support_clamp_to_the_edge_atoms() -> None:
    assert project(5.0, 0.9).tolist() == [[0.0, 0.0, 0.0, 0.0, 1.0]]
    assert project(-5.0, 0.9).tolist() == [[1.0, 0.0, 0.0, 0.0, 0.0]]
    # r = 0.8, γ_t = 1: T̂z = (-0.2, 0.3, 0.8, 1.3→1, 1.8→1); the last two land on v_max.
    torch.testing.assert_close(project(0.8, 1.0), torch.tensor([[0.0, 0.04, 0.14, 0.24, 0.58]]))


@pytest.mark.parametrize(
    ("reward", "expected"),
    [
        (0.25, [0.0, 0.0, 0.5, 0.5, 0.0]),  # halfway between atoms 2 and 3
        (0.1, [0.0, 0.0, 0.8, 0.2, 0.0]),  # 0.2 of the way from 0 to 0.5
        (-0.95, [0.9, 0.1, 0.0, 0.0, 0.0]),
        (1.0, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ],
)
def test_terminal_step_puts_all_mass_at_the_reward(reward: float, expected: list[float]) -> None:
    # γ_t = 0: the next state's distribution must not matter at all.
    for probs in (PROBS, torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.0]])):
        torch.testing.assert_close(project(reward, 0.0, probs), torch.tensor([expected]))


def test_rows_sum_to_one_on_the_task_support() -> None:
    cfg = rl_config("paper")
    atoms = torch.linspace(cfg.v_min, cfg.v_max, cfg.num_atoms)
    gen = torch.Generator().manual_seed(0)
    probs = torch.softmax(torch.randn(512, cfg.num_atoms, generator=gen) * 3, dim=-1)
    rewards = torch.rand(512, generator=gen) * 6 - 3  # well beyond [v_min, v_max]
    discounts = cfg.gamma * (torch.rand(512, generator=gen) < 0.8).float()
    out = project_distribution(probs, rewards, discounts, atoms)
    assert out.shape == (512, cfg.num_atoms)
    assert float(out.min()) >= 0.0
    torch.testing.assert_close(out.sum(dim=-1), torch.ones(512))


def test_rows_are_independent() -> None:
    probs = torch.cat([PROBS, torch.tensor([[0.0, 0.0, 1.0, 0.0, 0.0]])])
    out = project_distribution(probs, torch.tensor([0.1, -0.25]), torch.tensor([0.5, 1.0]), ATOMS)
    torch.testing.assert_close(out[0], project(0.1, 0.5)[0])
    torch.testing.assert_close(out[1], torch.tensor([0.0, 0.5, 0.5, 0.0, 0.0]))


def test_default_support_contains_every_return_of_the_task() -> None:
    cfg = rl_config("paper")
    low, high = return_bounds(gamma=cfg.gamma)
    assert low == pytest.approx(-0.05 * (1 - 0.99**15) / 0.01)  # −0.6997
    assert high == 1.0
    assert cfg.v_min < low and high < cfg.v_max


@pytest.mark.parametrize(
    ("probs", "rewards", "discounts", "atoms"),
    [
        (torch.ones(2, 5) / 5, torch.zeros(2), torch.zeros(2), torch.zeros(4)),
        (torch.ones(2, 5) / 5, torch.zeros(3), torch.zeros(2), ATOMS),
        (torch.ones(2, 5) / 5, torch.zeros(2), torch.zeros(2, 1), ATOMS),
        (torch.ones(5) / 5, torch.zeros(2), torch.zeros(2), ATOMS),
    ],
)
def test_mismatched_shapes_are_refused(
    probs: torch.Tensor, rewards: torch.Tensor, discounts: torch.Tensor, atoms: torch.Tensor
) -> None:
    with pytest.raises(ValueError, match="must be"):
        project_distribution(probs, rewards, discounts, atoms)
