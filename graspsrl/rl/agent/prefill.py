"""``rl train --prefill DATASET``: the stored scripted experience as the replay's warm-up.

A collected dataset already holds what the paper's warm-up collects: episodes of the
scripted policy on train objects. :func:`prefill_episodes` turns each committed episode of
``L`` steps into ``L`` transitions, with the observation computed by the run's own frozen
function (:func:`graspsrl.rl.agent.encoders.encode_frames`): the materialized ``levels/Lk``
through the SRL (or random) encoder, in batches, or the truth vector from ``truth/*``.

Row ``t`` of an episode is ``(z_t, s_t, a_t, r_t, d_t, z_{t+1}, s_{t+1})`` with ``z`` the
latent of frame ``t``, ``s`` its ``state``, ``d_t = 0`` when the step ended the episode,
so the last step (frame ``L`` = x_T) is included.

Latents cached by ``graspsrl srl encode RUN DATASET`` (``latents/<run id>``, in the dataset
or its local side store, see :mod:`graspsrl.srl.encode`) are used instead of encoding when
they were made by the same run (same run id, i.e. the same checkpoint) on the same level.

Rewards: as stored (target success), or, for a run on the any-object rule (the paper's
L0), relabelled: ``r_t = −step_penalty`` every step plus ``success_reward`` on the last step
when the episode ended without collision holding *any* object (``truth/held_id`` of frame
``L`` ≥ 0) with the tool point at least ``lift_height`` above the floor (``state[L, 1]``).
A collision is recognised as an early end without the terminate command
(``a_{L−1}[5] ≤ 0.5`` and ``L < T``). Relabelling needs ``truth/held_id`` (format ≥ 1.1).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspsrl.collect import WorldConfig
from graspsrl.config import from_dict, to_dict
from graspsrl.errors import ArtifactError, DatasetError
from graspsrl.rl.agent.adder import NStepAdder
from graspsrl.rl.agent.encoders import encode_frames, load_frozen, truth_statistics
from graspsrl.rl.agent.replay import RingReplay
from graspsrl.rl.run import EncoderDesc, Prefill, RLRun

#: World fields that may differ between the dataset and the run: which objects (the
#: dataset must be train objects anyway), which success rule (relabelled here) and whether
#: the run renders its camera (a truth run does not; the task is the same).
_FREE_FIELDS = ("split", "any_object_success", "render_images")


@dataclass(frozen=True)
class PrefillEpisode:
    transitions: dict[str, np.ndarray]
    """Fields of :class:`~graspsrl.rl.agent.replay.Batch`, stacked (L, ...), float32."""
    success: bool
    """Success under the run's rule (target, or any object when relabelled)."""


def check_world(
    dataset_world: Mapping[str, Any],
    world: WorldConfig,
    url: str,
    format_version: tuple[int, int] = (1, 1),
) -> None:
    """Refuse a dataset recorded in another world than the run's (one line naming a field).

    Datasets of format 1.0 predate ``solver_iterations`` and were all simulated with the
    legacy world's settings, so a missing field is read as the legacy value, not today's.
    """
    from graspsrl.collect.config import LEGACY

    recorded = dict(dataset_world)
    if format_version < (1, 1):
        recorded = {**LEGACY, "world_version": "legacy", **recorded}
    version = str(recorded.get("world_version", "v1"))
    if version != world.world_version:
        raise DatasetError(
            f"--prefill {url} was collected in world {version}, the run's world is "
            f"{world.world_version} (give the run that world with --world FILE holding "
            f"world_version: {version}, or collect the prefill in {world.world_version})"
        )
    theirs = to_dict(from_dict(WorldConfig, recorded))
    ours = to_dict(world)
    for key in ours:
        if key in _FREE_FIELDS:
            continue
        if theirs.get(key) != ours[key]:
            raise DatasetError(
                f"--prefill {url} was collected in another world: {key} = {theirs.get(key)!r}, "
                f"the run's is {ours[key]!r} (give the run that world with --world FILE)"
            )
    if dataset_world.get("split", "train") != "train":
        raise DatasetError(
            f"--prefill {url} holds {dataset_world.get('split')} objects; "
            "prefill from a dataset of train objects"
        )


def any_object_rewards(
    arrays: Mapping[str, np.ndarray], length: int, world: WorldConfig
) -> tuple[np.ndarray, bool]:
    """The any-object rule's rewards ``(L,)`` and success of one stored episode (see module)."""
    held = int(arrays["truth/held_id"][length])
    height = float(arrays["state"][length, 1])
    terminated_by_choice = float(arrays["action"][length - 1, 5]) > 0.5
    collision = not terminated_by_choice and length < world.max_steps
    success = (not collision) and held >= 0 and height >= world.lift_height
    reward = np.full(length, -world.step_penalty, np.float32)
    if success:
        reward[-1] += world.success_reward
    return reward, success


def prefill_replay(replay: RingReplay, run: RLRun, dataset: Any) -> RLRun:
    """Insert ``dataset``'s episodes into ``replay`` (through the adder); returns the run
    with its :class:`~graspsrl.rl.run.Prefill` record filled in (and, for a
    ``truth_standardize`` run, its encoder's statistics, computed first: the prefilled rows
    and the robots use them alike)."""
    run = standardized(run, dataset)
    cfg = run.rl
    episodes = successes = 0
    adder = NStepAdder(replay, n_step=cfg.n_step, gamma=cfg.gamma)
    t0 = time.perf_counter()
    rule = bool(cfg.any_object_success)
    for ep in prefill_episodes(dataset, run.encoder, cfg.level, run.world, any_object=rule):
        adder.add_episode(ep.transitions, scripted=True, success=bool(ep.success))
        episodes += 1
        successes += int(ep.success)
    record = Prefill(
        url=str(dataset.url),
        dataset_id=dataset.id,
        episodes=episodes,
        transitions=replay.inserted,
        successes=successes,
        any_object_relabelled=rule,
        seconds=round(time.perf_counter() - t0, 3),
    )
    return dataclasses.replace(run, prefill=record)


def standardized(run: RLRun, dataset: Any) -> RLRun:
    """A ``truth_standardize`` run with its encoder's statistics from the prefill ``dataset``
    (computed once, before the run exists; any other run unchanged)."""
    if not run.rl.truth_standardize or run.encoder.standardize:
        return run
    stats = truth_statistics_of(dataset)
    return dataclasses.replace(run, encoder=dataclasses.replace(run.encoder, standardize=stats))


def prefill_episodes(
    dataset: Any,
    encoder_desc: EncoderDesc,
    level: str,
    world: WorldConfig,
    *,
    any_object: bool,
    batch_size: int = 256,
) -> Iterator[PrefillEpisode]:
    """Every committed episode of ``dataset`` (a :class:`GraspDataset`) as replay rows.

    Frames of several episodes are encoded together, ``batch_size`` at a time.
    """
    check_world(dataset.config.get("world", {}), world, dataset.url, dataset.format_version)
    truth = encoder_desc.kind == "truth"
    if not truth and level not in dataset.levels:
        have = ", ".join(dataset.levels) or "none"
        raise DatasetError(
            f"--prefill {dataset.url} has no level {level} (have: {have}); "
            f"run `graspsrl preprocess {dataset.url} --levels {level}`"
        )
    if any_object or truth:
        _require_held_id(dataset, "the any-object (L0) reward and the truth state need it")
    cached = None if truth else cached_latents(dataset, encoder_desc, level)
    encoder = None if truth or cached is not None else load_frozen(encoder_desc)
    names = ["state", "action", "reward", "done"]
    if truth:
        names += ["truth/gripper_pose", "truth/target_pose"]
    elif cached is None:
        names.append(f"levels/{level}")
    if any_object or truth:
        names.append("truth/held_id")
    pending: list[tuple[Any, dict[str, np.ndarray]]] = []
    frames = 0
    for ep in dataset.episodes:
        arrays = dataset.episode_arrays(ep.index, names)
        if cached is not None:
            arrays["latent"] = cached.episode(ep)  # (L+1, 256) float32
        pending.append((ep, arrays))
        frames += ep.length + 1
        if frames >= batch_size:
            yield from _flush(pending, encoder, encoder_desc, level, world, any_object, batch_size)
            pending, frames = [], 0
    yield from _flush(pending, encoder, encoder_desc, level, world, any_object, batch_size)


def _require_held_id(dataset: Any, why: str) -> None:
    """Refuse a dataset older than format 1.1, which lacks ``truth/held_id`` (one line)."""
    if "truth/held_id" not in dataset.frame_arrays:
        major, minor = dataset.format_version
        raise DatasetError(
            f"--prefill {dataset.url} is format {major}.{minor} without truth/held_id: "
            f"{why}; collect it again"
        )


def truth_statistics_of(dataset: Any) -> dict[str, Any]:
    """The ``"standardize"`` entry of a truth run whose prefill is ``dataset``.

    Mean and std (:func:`~graspsrl.rl.agent.encoders.truth_statistics`) of the truth state over
    every stored frame of every committed episode, with the dataset's id and frame count.
    """
    _require_held_id(dataset, "the truth state needs it")
    names = ["state", "truth/gripper_pose", "truth/target_pose", "truth/held_id"]
    parts = [
        encode_frames(None, dataset.episode_arrays(ep.index, names), "L0")
        for ep in dataset.episodes
    ]
    if not parts:
        raise DatasetError(f"--prefill {dataset.url} holds no committed episode")
    states = np.concatenate(parts)
    return {**truth_statistics(states), "dataset_id": dataset.id, "frames": int(len(states))}


def cached_latents(dataset: Any, encoder_desc: EncoderDesc, level: str) -> Any:
    """The ``srl encode`` latents of an SRL encoder's run over ``dataset``, or None."""
    if encoder_desc.kind != "srl" or encoder_desc.run is None:
        return None
    from graspsrl.srl.encode import find_latents

    try:
        return find_latents(dataset, encoder_desc.run, level)
    except (OSError, ArtifactError):
        return None


def _flush(
    pending: list[tuple[Any, dict[str, np.ndarray]]],
    encoder: Any,
    desc: EncoderDesc,
    level: str,
    world: WorldConfig,
    any_object: bool,
    batch_size: int,
) -> Iterator[PrefillEpisode]:
    if not pending:
        return
    keys = pending[0][1].keys()
    stacked = {k: np.concatenate([a[k] for _, a in pending]) for k in keys}
    if "latent" in stacked:
        latents = stacked["latent"]
    else:
        latents = encode_frames(encoder, stacked, level, batch_size=batch_size, desc=desc)
    lo = 0
    for ep, arrays in pending:
        n = ep.length
        z = latents[lo : lo + n + 1]
        lo += n + 1
        state = arrays["state"].astype(np.float32)
        if any_object:
            reward, success = any_object_rewards(arrays, n, world)
        else:
            reward, success = arrays["reward"][:n].astype(np.float32), bool(ep.success)
        done = arrays["done"][:n].astype(bool)
        yield PrefillEpisode(
            {
                "latent": z[:n],
                "state": state[:n],
                "action": arrays["action"][:n].astype(np.float32),
                "reward": reward,
                "discount": np.where(done, 0.0, 1.0).astype(np.float32),
                "next_latent": z[1 : n + 1],
                "next_state": state[1 : n + 1],
            },
            success,
        )
