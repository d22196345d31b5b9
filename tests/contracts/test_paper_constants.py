"""Every ``paper``-preset constant, one row each, with the paper's sentence or our reason.

A row's ``source`` is either a verbatim quote of the paper's LaTeX source (checked
against the paper when its text is available beside the checkout, in
``../shared/seed/``) or starts with ``project choice:`` and says why. The paper is
silent on the batch sizes and the atoms' range, and contradicts itself on the
exploration decay ("decreases linearly" and "inversely proportional to the current
timestep"): we decay linearly, over learner updates.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import pytest

from graspsrl.collect.config import world_config
from graspsrl.collect.scripted import NOISE_STD
from graspsrl.datasets.disentangle import disentangle, disentangle_many
from graspsrl.datasets.preprocess import PreprocessConfig
from graspsrl.rl import config as rl
from graspsrl.rl.agent.acting import scripted_probability
from graspsrl.srl.config import srl_config
from graspsrl.srl.models import build_model

PAPER = Path(__file__).resolve().parents[2].parent / "shared/seed/000_25dfb42e12db6f85.txt"
PROJECT = "project choice:"


class Row(NamedTuple):
    name: str
    actual: Callable[[], Any]
    expected: Any
    source: str


RL = rl.rl_config("paper")
SRL = srl_config("paper")
WORLD = world_config("paper")
WORLD_V1 = world_config("paper", version="v1")
"""The paper's bin (20 objects) is the v1 world's; v2 fills a denser bin by design (its
calibration, docs/world.md: the density is what makes the paper's blind script weak)."""

ROWS = [
    Row("gamma", lambda: RL.gamma, 0.99,
        r"We used $\gamma$ = 0.99 for the discount factor"),
    Row("tau", lambda: RL.tau, 0.01,
        r"$\tau$ = 0.01 for the soft target updates"),
    Row("lr_actor", lambda: RL.lr_actor, 1e-4,
        r"at learning rates of $10^{-4}$ and $10^{-3}$ for the actor and critic, respectively"),
    Row("lr_critic", lambda: RL.lr_critic, 1e-3,
        r"at learning rates of $10^{-4}$ and $10^{-3}$ for the actor and critic, respectively"),
    Row("lr_srl", lambda: SRL.lr, 1e-4,
        r"For all SRL algorithms, we also used Adam, and the learning rate was set to $10^{-4}$"),
    Row("num_atoms", lambda: RL.num_atoms, 51,
        "For D4PG, the size of the last fully connected (FC) layer is set to 51"),
    Row("v_min", lambda: RL.v_min, -0.8,
        f"{PROJECT} the paper gives no support; the exact return range is "
        "[-0.05(1-γ^15)/(1-γ), 1] = [-0.6997, 1], padded to [-0.8, 1.2] (0.04 per atom)"),
    Row("v_max", lambda: RL.v_max, 1.2,
        f"{PROJECT} as v_min; the padding leaves room for a reward variant"),
    Row("rl_batch", lambda: RL.batch_size, 256,
        f"{PROJECT} the paper is silent; 256 is DDPG/D4PG's usual batch (Acme uses 256)"),
    Row("srl_batch", lambda: SRL.batch_size, 32,
        f"{PROJECT} the paper is silent; 32 fits the paper-size nets on one GPU"),
    Row("T_world", lambda: WORLD.max_steps, 15,
        "within a fixed number of timesteps (T = 15)"),
    Row("T_rl", lambda: rl.MAX_STEPS, 15,
        "the maximum number of grasping steps was set to 15"),
    Row("step_penalty_world", lambda: WORLD.step_penalty, 0.05,
        r"a small penalty $r(\textbf{s}_{t}, \textbf{a}_{t}) = -0.05$ for all timesteps"),
    Row("step_reward_rl", lambda: rl.STEP_REWARD, -0.05,
        r"a small penalty $r(\textbf{s}_{t}, \textbf{a}_{t}) = -0.05$ for all timesteps"),
    Row("success_reward", lambda: WORLD.success_reward, 1.0,
        "The reward is 1 at the end of the episode if the gripper contains a target object"),
    Row("margin_disentangle", lambda: inspect.signature(disentangle).parameters["margin"].default,
        15, "then expanded by 15 pixels in all directions"),
    Row("margin_disentangle_many",
        lambda: inspect.signature(disentangle_many).parameters["margin"].default,
        15, "then expanded by 15 pixels in all directions"),
    Row("margin_preprocess", lambda: PreprocessConfig().margin, 15,
        "then expanded by 15 pixels in all directions"),
    Row("level_size", lambda: PreprocessConfig().size, 128,
        r"At L1, the 360 $\times$ 360 image is resized to 128 $\times$ 128"),
    Row("alpha", lambda: SRL.alpha, 0.1,
        r"We trained $\beta$-VAE with $\beta=0.1$ and FM+AE with $\alpha=0.1$"),
    Row("beta", lambda: SRL.beta, 0.1,
        r"We trained $\beta$-VAE with $\beta=0.1$ and FM+AE with $\alpha=0.1$"),
    Row("beta_of_vae", lambda: build_model("vae", network="tiny", channels=3).beta, 1.0,
        r"VAE ($\beta$=1)"),
    Row("beta_of_ae", lambda: build_model("ae", network="tiny", channels=3).beta, None,
        r"AE ($\beta$=0)"),  # None: no KL term at all, and the mean is decoded
    Row("w_a", lambda: RL.srl_weight_actor, 1.0,
        r"$w_{a}$ and $w_{c}$ in Equation~\ref{eq:Interleaving} were both set to 1"),
    Row("w_c", lambda: RL.srl_weight_critic, 1.0,
        r"$w_{a}$ and $w_{c}$ in Equation~\ref{eq:Interleaving} were both set to 1"),
    Row("actor_noise_sigma", lambda: RL.noise_sigma, 0.05,
        "with zero mean and a standard deviation of 0.05"),
    Row("scripted_noise_sigma", lambda: NOISE_STD, 0.05,
        "with zero mean and a standard deviation of 0.05"),
    Row("scripted_start", lambda: RL.scripted_start, 1.0,
        r"Initially, $\pi_{scripted}$ is selected with a probability of 1"),
    Row("scripted_end", lambda: RL.scripted_end, 0.05,
        r"the probability of $\pi_{scripted}$ decreases linearly until 0.05"),
    Row("scripted_halfway", lambda: scripted_probability(50_000, RL.scripted_horizon), 0.525,
        f"{PROJECT} the paper says both 'decreases linearly' and 'inversely proportional to "
        "the current timestep'; we decay linearly: halfway is (1 + 0.05)/2"),
    Row("scripted_after", lambda: scripted_probability(250_000, RL.scripted_horizon), 0.05,
        f"{PROJECT} after the horizon the probability stays at 0.05 ('until 0.05')"),
    Row("scripted_horizon", lambda: RL.scripted_horizon, 100_000,
        f"{PROJECT} the paper gives no horizon; a third of the 300k learner updates"),
    Row("eval_every_attempts", lambda: RL.eval_every_attempts, 50,
        "After every 50 grasp attempts, 20 objects were randomly chosen from the test dataset"),
    Row("eval_test_objects", lambda: WORLD_V1.num_objects, 20,
        "After every 50 grasp attempts, 20 objects were randomly chosen from the test dataset"),
    Row("eval_trials", lambda: RL.eval_trials, 10,
        "Each robot performed 10 grasping trials"),
    Row("train_objects_per_bin", lambda: WORLD_V1.num_objects, 20,
        "20 objects were randomly chosen from the training dataset for each robot"),
    Row("default_objects_per_bin", lambda: WORLD.num_objects, 55,
        f"{PROJECT} the v3 and v4 worlds' denser bin (docs/world.md); v2 has 35, v1 keeps 20"),
    Row("train_object_set", lambda: WORLD.num_train_objects, 200,
        "We used 200 objects for training and 100 objects for testing"),
    Row("test_object_set", lambda: WORLD.num_test_objects, 100,
        "We used 200 objects for training and 100 objects for testing"),
    Row("robots", lambda: RL.robots, 5,
        "five robots operated in parallel"),
    Row("rl_steps", lambda: RL.steps, 300_000,
        "Most tests continued until the number of training steps reached approximately 300k"),
    Row("n_step", lambda: getattr(RL, "n_step", 1), 1,  # one-step TD (field may be absent)
        "we implemented D4PG by only including the distributional critic update"),
    Row("algo", lambda: RL.algo, "d4pg",
        "We mainly used D4PG as the RL algorithm"),
]  # fmt: skip


@pytest.mark.parametrize("row", ROWS, ids=[r.name for r in ROWS])
def test_paper_preset_constant(row: Row) -> None:
    actual = row.actual()
    if isinstance(row.expected, float):
        assert actual == pytest.approx(row.expected, rel=1e-12, abs=1e-15), row.source
    else:
        assert actual == row.expected, row.source


def _normalise(text: str) -> str:
    return re.sub(r"\s+", " ", text)


@pytest.mark.parametrize("row", ROWS, ids=[r.name for r in ROWS])
def test_row_cites_the_paper_or_says_why(row: Row) -> None:
    if row.source.startswith(PROJECT):
        assert len(row.source) > len(PROJECT) + 20, "a project choice must say why"
        return
    if not PAPER.is_file():
        pytest.skip(f"paper text not found at {PAPER}")
    assert _normalise(row.source) in _normalise(PAPER.read_text()), row.source


def test_atom_support_covers_every_return() -> None:
    """The project-chosen support contains the task's exact return range with γ, T, r."""
    low, high = rl.return_bounds(gamma=RL.gamma)
    assert low == pytest.approx(-0.05 * (1 - 0.99**15) / (1 - 0.99))
    assert RL.v_min < low and high <= RL.v_max
    assert (RL.v_max - RL.v_min) / (RL.num_atoms - 1) == pytest.approx(0.04)
