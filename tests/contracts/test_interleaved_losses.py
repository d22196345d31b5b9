"""The interleaved variant's losses (the paper's Eq. Interleaving) with w_a, w_c ≠ 1:

    L_critic^Itlv = L_critic + w_c·L_SRL   over (ω, φ, ψ)
    L_actor^Itlv  = L_actor  + w_a·L_SRL   over (θ, φ, ψ)

Adam normalises a gradient's scale, so a weight on L_SRL barely shows in the parameters
after one step. The tests therefore read the gradients each Adam is about to apply (a
step pre-hook) and compare them with the gradients of the equations above, computed by
hand on a copy of the networks taken at that moment. L_SRL is FM+AE's
``L_FM + α·L_AE`` written out in plain torch, L_critic the cross-entropy to the C51
projection, L_actor = −E[Σ_k softmax_k z_k].
"""

from __future__ import annotations

import copy
import dataclasses

import pytest
import torch

from graspsrl.rl.agent.pixel import EncoderSpec, PixelLearner
from graspsrl.rl.agent.replay import ImageBatch
from graspsrl.rl.config import rl_config
from tests.contracts.equations import (
    c51_projection,
    cross_entropy,
    expected_value,
    l_ae,
    l_fm,
)

W_ACTOR, W_CRITIC, ALPHA = 0.3, 2.5, 0.23
B, C = 4, 3


def make_batch() -> ImageBatch:
    g = torch.Generator().manual_seed(21)
    obs = torch.randint(0, 256, (B, C, 128, 128), generator=g, dtype=torch.uint8)
    next_obs = torch.randint(0, 256, (B, C, 128, 128), generator=g, dtype=torch.uint8)
    return ImageBatch(
        obs=obs,
        state=torch.rand(B, 2, generator=g),
        action=torch.rand(B, 6, generator=g) * 2 - 1,
        reward=torch.tensor([-0.05, 0.95, -0.05, 0.3]),
        discount=torch.tensor([1.0, 0.0, 1.0, 1.0]),
        next_obs=next_obs,
        next_state=torch.rand(B, 2, generator=g),
    )


def make_learner() -> PixelLearner:
    cfg = dataclasses.replace(
        rl_config("tiny"),
        variant="interleaved",
        srl_weight_actor=W_ACTOR,
        srl_weight_critic=W_CRITIC,
    )
    learner = PixelLearner(cfg, EncoderSpec("tiny", C, "fm_ae", beta=0.1, alpha=ALPHA))
    with torch.no_grad():  # critics far from uniform, so the RL terms carry weight too
        g = torch.Generator().manual_seed(4)
        for critic in (learner.rl.critic, learner.rl.target_critic):
            last = critic.body[-1]
            last.weight.copy_(0.3 * torch.randn(last.weight.shape, generator=g))
    return learner


def scaled(batch: ImageBatch) -> tuple[torch.Tensor, torch.Tensor]:
    return batch.obs.float() / 127.5 - 1.0, batch.next_obs.float() / 127.5 - 1.0


def hand_srl(nets: dict, x, x_next, batch: ImageBatch) -> torch.Tensor:
    """FM+AE: ‖f_ω(f_θ(x_t), state, a_t) − sg(f_θ(x_t+1))‖² + α‖f_φ(f_θ(x_t)) − x_t‖²."""
    srl = nets["srl"]
    mean = srl.encoder(x)[0]
    with torch.no_grad():
        target = srl.encoder(x_next)[0]
    fm = l_fm(srl.forward_net(mean, batch.state, batch.action), target)
    return fm + ALPHA * l_ae(srl.decoder(mean), x)


def hand_critic(nets: dict, gamma: float, x, x_next, batch: ImageBatch) -> torch.Tensor:
    rl_critic, atoms = nets["critic"], nets["critic"].atoms
    s = nets["srl"].encoder(x)[0]
    with torch.no_grad():
        s_next = nets["target_encoder"](x_next)[0]
        a_next = nets["target_actor"](s_next, batch.next_state)
        logits_next = nets["target_critic"](s_next, batch.next_state, a_next)
        next_probs = torch.softmax(logits_next, dim=1)
    m = c51_projection(next_probs, batch.reward, gamma * batch.discount, atoms)
    return cross_entropy(m, rl_critic(s, batch.state, batch.action).double())


def hand_actor(nets: dict, x, batch: ImageBatch) -> torch.Tensor:
    s = nets["srl"].encoder(x)[0]
    logits = nets["critic"](s, batch.state, nets["actor"](s, batch.state))
    return -expected_value(logits, nets["critic"].atoms).mean()


def snapshot(learner: PixelLearner) -> dict:
    rl = learner.rl
    return copy.deepcopy(
        {
            "actor": rl.actor,
            "critic": rl.critic,
            "target_actor": rl.target_actor,
            "target_critic": rl.target_critic,
            "srl": learner.srl,
            "target_encoder": learner.target_encoder,
        }
    )


def assert_grads_match(live: list, ref_params: list, loss: torch.Tensor) -> None:
    want = torch.autograd.grad(loss, ref_params, allow_unused=True)
    assert len(live) == len(want)
    for g, w, p in zip(live, want, ref_params, strict=True):
        g = torch.zeros_like(p) if g is None else g
        w = torch.zeros_like(p) if w is None else w.to(p.dtype)
        scale = float(w.abs().max()) + 1e-12
        torch.testing.assert_close(g, w, rtol=1e-3, atol=1e-4 * scale)


def test_paper_default_weights_are_one() -> None:
    cfg = rl_config("paper")
    assert (cfg.srl_weight_actor, cfg.srl_weight_critic) == (1.0, 1.0)


def test_interleaved_losses_weigh_srl_by_w_c_and_w_a() -> None:
    learner, batch = make_learner(), make_batch()
    x, x_next = scaled(batch)
    gamma = learner.config.gamma
    checked: list[str] = []

    def params_of(opt) -> list:
        return [p for group in opt.param_groups for p in group["params"]]

    def on_critic_step(opt, args, kwargs) -> None:
        nets = snapshot(learner)
        for m in (nets["critic"], nets["srl"]):
            m.train()
        ref = list(nets["critic"].parameters()) + list(nets["srl"].parameters())
        total = hand_critic(nets, gamma, x, x_next, batch) + W_CRITIC * hand_srl(
            nets, x, x_next, batch
        )
        assert_grads_match([p.grad for p in params_of(opt)], ref, total)
        checked.append("critic")

    def on_actor_step(opt, args, kwargs) -> None:
        nets = snapshot(learner)
        nets["actor"].train(), nets["srl"].train(), nets["critic"].eval()
        ref = list(nets["actor"].parameters()) + list(nets["srl"].parameters())
        total = hand_actor(nets, x, batch) + W_ACTOR * hand_srl(nets, x, x_next, batch)
        assert_grads_match([p.grad for p in params_of(opt)], ref, total)
        checked.append("actor")

    learner.rl.critic_opt.register_step_pre_hook(on_critic_step)
    learner.rl.actor_opt.register_step_pre_hook(on_actor_step)
    before = snapshot(learner)
    before["srl"].train(), before["critic"].train()
    want_critic = float(hand_critic(before, gamma, x, x_next, batch).detach())
    want_srl = float(hand_srl(before, x, x_next, batch).detach())
    metrics = learner.sgd_step(batch)
    assert checked == ["critic", "actor"]
    # the reported critic loss is the TD part alone; srl_loss the unweighted L_SRL
    assert metrics["critic_loss"] == pytest.approx(want_critic, rel=1e-4)
    assert metrics["srl_loss"] == pytest.approx(want_srl, rel=1e-4)
