"""The RL stage's typed config: one frozen dataclass, three presets.

Paper values (Kim et al., "Parameters" and "Data collection"): Adam at 1e-4 (actor) and
1e-3 (critic), γ = 0.99, soft target updates τ = 0.01, five robots sharing one replay,
Gaussian exploration noise σ = 0.05 on both the scripted policy and the actor, the scripted
policy chosen with a probability decaying linearly from 1 to 0.05, an evaluation of 10
trials per robot after every 50 grasp attempts, a 51-atom categorical critic for D4PG.

Choices where the paper is silent (each also in the field's docstring):

- **Support of the categorical critic.** A step costs −0.05 and a successful grasp ends
  the episode with +1; an episode lasts at most T = 15 steps and its last step is
  terminal. The discounted return therefore lies in
  ``[−0.05·(1−γ^15)/(1−γ), 1] = [−0.6997, 1.0]`` (see :func:`return_bounds`). We pad
  it to ``[v_min, v_max] = [−0.8, 1.2]``: 51 atoms 0.04 apart, room for a reward variant
  without re-tuning, and nothing a real return can fall outside of.
- **Network sizes.** ``paper``: 400-300 for actor and critic, the DDPG paper's sizes
  (Lillicrap et al. 2016), which this paper cites for its actor/critic figure. ``cpu``:
  256-256 (the common SAC/TD3 size; ``bench/rl.py`` measures ~70–85 D4PG updates/s at batch 256
  on 2 cores). ``tiny``: 64-64.
- **Schedule unit.** The scripted-policy probability decays over ``scripted_horizon``
  *learner updates* (the step number robots receive with each weight refresh): the
  paper's x-axis is training steps, and tying exploration to learning means the actor
  takes over only once it has been trained. Before warm-up ends the learner is at step 0
  and every episode is scripted.
- **Robots.** 5 (the paper) for ``paper``; 2 for ``cpu`` and ``tiny``, which target a
  2-core machine that also runs the learner.
- **Replay ratio.** The learner may take ``updates_per_transition`` updates per transition
  inserted after warm-up, and waits when ahead. ``paper``: 0.25 (its ~300k updates for
  ~200k grasps of ≤ 7 scripted steps ≈ 0.2; 64 samples per insert at batch 256, Acme's
  D4PG uses 32); ``cpu``/``tiny``: 1.0, since an hour of 2-core robots yields few
  transitions and each should be replayed more.
- **Schedule horizon.** ``paper``: the scripted probability reaches 0.05 after 100k of
  the 300k updates (a third of the run); ``cpu``: 10k of 20k.

The two variants that train the encoder (:mod:`graspsrl.rl.agent.pixel`, paper Eq. 10 and
Fig. 5(f)) replay level images instead of latents. Their fields:

- ``srl_weight_actor`` / ``srl_weight_critic``: the paper's w_a = w_c = 1.
- ``init_from_encoder`` (interleaved only): False by default — the paper learns SRL and
  D4PG *simultaneously*, so the shared conv, decoder and forward net start from the
  seeded initialisation; True starts them from the ``--encoder`` run's trained weights.
- ``actor_trains_encoder``: True by default — the paper's conv is shared by actor and
  critic, so each of ``L_actor^Itlv`` and ``L_critic^Itlv`` is minimised over it (and
  ``w_a·L_SRL`` only means something if the actor's optimiser owns the conv). False is
  SAC-AE/DrQ's rule: the actor reads detached features, only the critic trains the conv.
- ``encoder_network``: the conv's size preset for ``pure``; ``auto`` takes the
  ``--encoder`` run's. ``interleaved`` always uses the run's model and network.
- ``image_replay_capacity``: C·128·128·2 bytes per transition (393 KB at L3):
  ``paper`` 50k (19.7 GB at L3), ``cpu`` 10k (3.9 GB), ``tiny`` 1k (393 MB, allocated
  lazily: a short run touches only what it fills).
"""

from __future__ import annotations

from dataclasses import dataclass

from graspsrl.config import PRESETS, check_preset, require
from graspsrl.core.levels import LEVELS as LEVELS  # re-export: one definition

ALGOS = ("d4pg", "ddpg")
VARIANTS = ("frozen", "interleaved", "pure")
BC_SOURCES = ("all", "scripted", "scripted-success", "success")
"""``bc_source`` values: which replay rows the behaviour-cloning term clones."""
EXPLORE_POLICIES = ("scripted", "expert")
"""``explore_policy`` values: which policy plays the schedule's exploring episodes."""

LATENT_DIM = 256
"""Size of the SRL encoder's latent mean (the paper: 256)."""
STATE_DIM = 2
"""Gripper state: (open flag 0/1, height above the bin floor in m)."""
ACTION_DIM = 6
"""Action: (x, y, z, yaw, gripper, terminate), each in [-1, 1]."""

#: The task's reward and horizon (the paper's MDP paragraph).
STEP_REWARD = -0.05
SUCCESS_REWARD = 1.0
MAX_STEPS = 15


def return_bounds(
    *,
    step_reward: float = STEP_REWARD,
    success_reward: float = SUCCESS_REWARD,
    max_steps: int = MAX_STEPS,
    gamma: float = 0.99,
) -> tuple[float, float]:
    """Exact ``(min, max)`` discounted return of an episode of this task.

    The worst episode pays ``step_reward`` on each of ``max_steps`` steps and never
    succeeds: ``step_reward · Σ_{k<T} γ^k``. The best succeeds on its first step:
    ``success_reward`` (with the step penalty counted on that step or not, the maximum is
    at most ``success_reward``). Units: reward units.
    """
    low = step_reward * sum(gamma**k for k in range(max_steps))
    high = max(success_reward, 0.0)
    return min(low, 0.0), high


@dataclass(frozen=True)
class RLConfig:
    """Online RL on SRL encoders: D4PG or DDPG, K robots, one learner, one replay."""

    algo: str = "d4pg"
    """Learner: ``d4pg`` (51-atom categorical critic) or ``ddpg`` (scalar critic, MSE)."""
    variant: str = "frozen"
    """``frozen`` encoder (main), ``interleaved`` (conv trained with RL + SRL losses), ``pure``."""
    level: str = "L3"
    """Disentanglement level of the robots' images (must match the encoder's)."""
    robots: int = 5
    """Robot processes acting in parallel, each with its own env and seed."""
    steps: int = 300_000
    """Learner updates (SGD steps) of the whole run."""
    batch_size: int = 256
    """Transitions per learner update."""
    replay_capacity: int = 1_000_000
    """Transitions the latent replay (``frozen``) holds; the oldest are overwritten first."""
    image_replay_capacity: int = 50_000
    """Transitions the image replay (``interleaved``, ``pure``) holds: C·128·128·2 bytes each."""
    warmup: int = 10_000
    """Transitions in the replay before the learner's first update."""
    updates_per_transition: float = 0.25
    """Learner updates allowed per transition inserted after warm-up; the learner waits when
    ahead, robots never wait (the paper's ~300k updates for ~200k grasps ≈ 1.4M steps ≈ 0.2)."""
    lr_actor: float = 1e-4
    """Adam learning rate of the actor."""
    lr_critic: float = 1e-3
    """Adam learning rate of the critic."""
    gamma: float = 0.99
    """Discount factor γ."""
    tau: float = 0.01
    """Soft target update: θ' ← (1 − τ) θ' + τ θ after every learner update."""
    num_atoms: int = 51
    """Atoms of the D4PG categorical critic (unused by DDPG)."""
    v_min: float = -0.8
    """Lowest atom (return units); the exact lowest return is −0.6997 (see module doc)."""
    v_max: float = 1.2
    """Highest atom (return units); the exact highest return is 1.0 (see module doc)."""
    actor_hidden: tuple[int, ...] = (400, 300)
    """Widths of the actor's hidden FC layers (each FC → BatchNorm → ReLU)."""
    critic_hidden: tuple[int, ...] = (400, 300)
    """Widths of the critic's hidden FC layers (each FC → BatchNorm → ReLU)."""
    batch_norm: bool = True
    """BatchNorm on every FC layer but the last, as the paper states; False drops it."""
    critic_layer_norm: bool = False
    """LayerNorm after every hidden FC layer of the critic (and its target), in place of
    BatchNorm (so it needs ``batch_norm: false``): the normalised critic that lets
    sample-efficient off-policy RL take many updates per transition without the critic's
    values running away on a small replay (Ball et al. 2023, "Efficient online RL with
    offline data", RLPD; Hiraoka et al. 2022, DroQ). The actor is left as it is. Not in the
    paper: False (off) in every preset."""
    noise_sigma: float = 0.05
    """Std of the Gaussian noise added to every action (scripted and actor), in action units."""
    yaw_turn_prob: float = 0.0
    """Probability that a training episode of the actor's own (not the script's) turns the
    wrist a quarter turn from what the actor asks, at every step of the episode: the parallel
    gripper's other grasp axis (the yaw action is ±90° at ±1, a half turn is the same grasp,
    so the turn is ``a_yaw + 1`` wrapped into [-1, 1)). Structured exploration of the yaw,
    with no expert: near a wall the actor's own yaw opens the fingers towards it (see
    docs/results.md), and Gaussian noise of σ 0.05 (4.5°) never tries the other axis. The
    stored transition holds the turned action. Not in the paper: 0 (off) in every preset;
    at 0 no draw is made, so a run's episodes are as before the field."""
    bc_turned: bool = False
    """With ``yaw_turn_prob`` > 0: the turned episodes' rows carry the replay's scripted mark
    (bit 0) as an exploring policy's do, so that ``bc_source: scripted`` or
    ``scripted-success`` clones them too (Q-filtered). A deterministic policy gradient only
    follows Q's slope at the actor's own yaw, and the turn's yaw lies a quarter turn away (the
    other grasp axis): the BC term is what can carry the actor across. The episodes still
    count as the actor's in ``scripted_fraction``; ``turned_fraction`` and
    ``turned_success_rate`` in the learner rows count them. Not in the paper: False (off) in
    every preset."""
    explore_policy: str = "scripted"
    """The policy that plays the exploring episodes the schedule draws (``scripted_start`` →
    ``scripted_end``): ``scripted``, the paper's π_scripted (σ 0.05 built in), or ``expert``,
    the world's privileged grasp planner (:class:`~graspsrl.collect.ExpertPolicy`, which reads
    the ground truth, with σ ``noise_sigma`` on its actions). Its episodes carry the replay's
    scripted mark (bit 0) as the script's do, so BC with ``bc_source: scripted-success``
    clones the expert's successes, and ``scripted_fraction`` counts them.
    ``expert`` is not in the paper and breaks the rule that a learner goes past its *weak*
    exploration policy: an arm that sets it uses the expert and must be labelled as such (it
    measures whether the learner can hold the expert's skill, not whether it can find it).
    ``scripted`` in every preset."""
    scripted_start: float = 1.0
    """Probability of choosing the scripted policy for an episode at learner step 0."""
    scripted_end: float = 0.05
    """Probability of the scripted policy once ``scripted_horizon`` is reached, and after."""
    scripted_horizon: int = 100_000
    """Learner updates over which the scripted probability decays linearly."""
    policy_refresh_steps: int = 100
    """Env steps a robot takes between fetches of the learner's newest actor weights."""
    eval_every_attempts: int = 50
    """Grasp attempts (episodes) per robot between two evaluations."""
    eval_trials: int = 10
    """Evaluation episodes per robot on test objects, actor only and noise-free."""
    checkpoint_every: int = 10_000
    """Learner updates between two checkpoints (learner, replay and run state)."""
    snapshot_every: int = 0
    """Learner updates between two kept snapshots of the learner's weights
    (``RUN/snapshots/step_NNNNNNN/``, a few MB each for a frozen-encoder run, no replay),
    which ``graspsrl rl curve`` evaluates on paired test bins for a learning curve with
    intervals; the last update always gets one. 0 (every preset): none kept. It changes
    what a run keeps, not what it learns, so an experiment's run key leaves it out."""
    log_every: int = 500
    """Learner updates between two ``learner`` rows of ``metrics.jsonl``."""
    srl_weight_actor: float = 1.0
    """``interleaved``: w_a in L_actor^Itlv = L_actor + w_a·L_SRL (paper: 1)."""
    srl_weight_critic: float = 1.0
    """``interleaved``: w_c in L_critic^Itlv = L_critic + w_c·L_SRL (paper: 1)."""
    init_from_encoder: bool = False
    """``interleaved``: start the shared conv and SRL heads from the --encoder run's weights
    (False: from scratch, as the paper trains them simultaneously)."""
    actor_trains_encoder: bool = True
    """``interleaved``/``pure``: the actor's loss also trains the shared conv (the paper's
    shared network); False: the actor reads detached features (SAC-AE, DrQ)."""
    encoder_network: str = "auto"
    """``pure``: conv size preset tiny|cpu|paper; auto = the --encoder run's network."""
    bc_weight: float = 0.0
    """λ of a Q-filtered behaviour-cloning term in the actor's loss (Nair et al. 2018,
    "Overcoming exploration in RL with demonstrations"): ``L(θ) = −E[Q(s, π(s))] +
    λ·E[1[Q(s, a) > Q(s, π(s))]·‖π(s) − a‖²]`` over replay transitions, so the actor copies a
    stored action (the scripted policy's, mostly) only where the critic rates it above its
    own. Not in the paper: 0 (off) in every preset; the learning experiment sets it."""
    bc_filter: bool = True
    """With ``bc_weight`` > 0: True keeps Nair et al.'s Q filter; False clones every replay
    action (TD3+BC's unfiltered term, Fujimoto & Gu 2021), which an overestimating critic
    cannot switch off."""
    bc_source: str = "all"
    """With ``bc_weight`` > 0, which replay rows the BC term clones: ``all`` (every row, the
    actor's own online transitions included) or ``scripted`` (only rows a scripted episode
    wrote: the ``--prefill`` dataset and the online scripted episodes, as Nair et al. clone
    only their demonstrations; the mean is then over those rows), or ``scripted-success``
    (only the rows of scripted episodes that succeeded: success-filtered BC, so that the
    actor copies what worked of the script's random yaws and offsets, not the script
    itself; a replay saved before successes were marked has no such rows), or ``success``
    (the rows of every episode that succeeded, the script's and the actor's own:
    self-imitation, Oh et al. 2018, "Self-Imitation Learning", so that the actor keeps
    copying its own best grasps once the script stops exploring; still no expert)."""
    truth_standardize: bool = False
    """``--encoder truth`` only: standardise each of the 12 truth dimensions by its mean and
    std over the ``--prefill`` dataset's frames (frozen at the run's start, stored in
    config.json's ``"encoder"``). The truth state is in metres, so without it the target's
    few-cm offsets are small inputs next to its other dimensions. Not in the paper (its
    encoders' latents are already standardised by the SRL losses): off in every preset."""
    n_step: int = 1
    """Steps per TD target (:mod:`graspsrl.rl.agent.adder`); Acme's D4PG uses 5, the paper does
    not say, so every preset keeps 1."""
    any_object_success: bool | None = None
    """Success rule of training: holding *any* object (the paper's L0: "the robot gets
    reward 1 if the gripper holds an any object") or the target. None = from the level
    (L0 → any object, L1–L3 → the target); the run's config.json records the resolved rule."""
    learner_threads: int = 0
    """torch threads of the learner process; 0 = one per core the robots leave free
    (``max(1, cores − robots)``): robots run one thread each, and two threads fighting two
    robot processes measured 2.5 updates/s against ~70 with one."""
    log: str = "tensorboard"
    """Mirror of ``metrics.jsonl``: ``tensorboard`` (event files in ``RUN/tensorboard``) or
    ``none``."""
    seed: int = 0
    """Seeds the networks' initialisation, the replay's sampling and every robot."""
    device: str = "cpu"
    """Learner's torch device: cpu, cuda, cuda:N or auto (robots always act on the CPU)."""

    def __post_init__(self) -> None:
        require(self.algo in ALGOS, f"unknown algo {self.algo!r}; known: {', '.join(ALGOS)}")
        require(
            self.variant in VARIANTS,
            f"unknown variant {self.variant!r}; known: {', '.join(VARIANTS)}",
        )
        require(self.level in LEVELS, f"unknown level {self.level!r}; known: {', '.join(LEVELS)}")
        for name in (
            "robots",
            "steps",
            "batch_size",
            "replay_capacity",
            "image_replay_capacity",
            "scripted_horizon",
            "policy_refresh_steps",
            "eval_every_attempts",
            "checkpoint_every",
            "log_every",
        ):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.num_atoms >= 2, f"num_atoms must be >= 2, got {self.num_atoms}")
        require(1 <= self.n_step <= 15, f"n_step must be in 1..15, got {self.n_step}")
        require(
            self.log in ("tensorboard", "none"),
            f"unknown log {self.log!r}; known: tensorboard, none",
        )
        require(
            self.learner_threads >= 0, f"learner_threads must be >= 0, got {self.learner_threads}"
        )
        require(self.warmup >= 0, f"warmup must be >= 0, got {self.warmup}")
        require(self.eval_trials >= 0, f"eval_trials must be >= 0, got {self.eval_trials}")
        require(self.snapshot_every >= 0, f"snapshot_every must be >= 0, got {self.snapshot_every}")
        frozen = self.variant == "frozen"
        capacity_field = "replay_capacity" if frozen else "image_replay_capacity"
        capacity = getattr(self, capacity_field)
        require(
            self.warmup <= capacity,
            f"warmup ({self.warmup}) must not exceed {capacity_field} ({capacity})",
        )
        require(
            self.batch_size <= capacity,
            f"batch_size ({self.batch_size}) must not exceed {capacity_field} ({capacity})",
        )
        self._check_variant()
        for name in ("lr_actor", "lr_critic"):
            require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        require(0.0 <= self.gamma <= 1.0, f"gamma must be in [0, 1], got {self.gamma}")
        require(0.0 < self.tau <= 1.0, f"tau must be in (0, 1], got {self.tau}")
        require(
            self.v_min < self.v_max,
            f"v_min ({self.v_min}) must be below v_max ({self.v_max})",
        )
        for name in ("actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            require(
                len(widths) >= 1 and all(w >= 1 for w in widths),
                f"{name} must list one or more positive widths, got {list(widths)}",
            )
        require(
            self.updates_per_transition > 0,
            f"updates_per_transition must be > 0, got {self.updates_per_transition}",
        )
        require(
            self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:"),
            f"device must be auto, cpu, cuda or cuda:N, got {self.device!r}",
        )
        require(self.bc_weight >= 0, f"bc_weight must be >= 0, got {self.bc_weight}")
        require(
            self.bc_source in BC_SOURCES,
            f"bc_source must be one of {', '.join(BC_SOURCES)}, got {self.bc_source!r}",
        )
        require(self.noise_sigma >= 0, f"noise_sigma must be >= 0, got {self.noise_sigma}")
        for name in ("scripted_start", "scripted_end", "yaw_turn_prob"):
            value = getattr(self, name)
            require(0.0 <= value <= 1.0, f"{name} must be a probability, got {value}")
        require(
            self.explore_policy in EXPLORE_POLICIES,
            f"explore_policy must be one of {', '.join(EXPLORE_POLICIES)}, "
            f"got {self.explore_policy!r}",
        )
        require(
            not (self.critic_layer_norm and self.batch_norm),
            "critic_layer_norm replaces the critic's BatchNorm: set batch_norm false with it",
        )
        require(
            not self.bc_turned or self.yaw_turn_prob > 0,
            "bc_turned needs yaw_turn_prob > 0 (there are no turned episodes to clone)",
        )

    def _check_variant(self) -> None:
        for name in ("srl_weight_actor", "srl_weight_critic"):
            value = getattr(self, name)
            require(value >= 0, f"{name} must be >= 0, got {value}")
        require(
            self.encoder_network in ("auto", *PRESETS),
            f"unknown encoder_network {self.encoder_network!r}; known: auto, {', '.join(PRESETS)}",
        )
        require(
            not self.init_from_encoder or self.variant == "interleaved",
            f"init_from_encoder applies to variant 'interleaved' only, not {self.variant!r}",
        )


def success_rule(config: RLConfig) -> bool:
    """Whether training uses any-object success: the explicit setting, else ``level == L0``."""
    if config.any_object_success is not None:
        return bool(config.any_object_success)
    return config.level == "L0"


def learner_threads(config: RLConfig, robots: int | None = None, cores: int | None = None) -> int:
    """The learner's torch thread count: the explicit setting, else the cores robots leave."""
    import os

    if config.learner_threads > 0:
        return config.learner_threads
    cores = cores if cores is not None else (os.cpu_count() or 1)
    robots = config.robots if robots is None else robots
    return max(1, cores - robots)


#: The reduced presets side by side: field -> (cpu, tiny); ``paper`` is the dataclass as is.
_PRESET_TABLE: dict[str, tuple[object, object]] = {
    "robots": (2, 2),
    "steps": (20_000, 200),
    "batch_size": (256, 32),
    "replay_capacity": (200_000, 5_000),
    "image_replay_capacity": (10_000, 1_000),
    "warmup": (2_000, 64),
    "updates_per_transition": (1.0, 1.0),
    "actor_hidden": ((256, 256), (64, 64)),
    "critic_hidden": ((256, 256), (64, 64)),
    "scripted_horizon": (10_000, 150),
    "policy_refresh_steps": (100, 20),
    "eval_every_attempts": (50, 5),
    "eval_trials": (10, 2),
    "checkpoint_every": (2_000, 100),
    "log_every": (100, 20),
}


def rl_config(preset: str) -> RLConfig:
    """The ``tiny`` | ``cpu`` | ``paper`` preset of the RL stage."""
    check_preset(preset)
    if preset == "paper":
        return RLConfig()
    column = ("cpu", "tiny").index(preset)
    return RLConfig(**{k: v[column] for k, v in _PRESET_TABLE.items()})  # type: ignore[arg-type]
