"""An RL run directory: created or reopened, and its checkpoint written and read back.

The directory's files are listed in :mod:`graspsrl.rl.run` (``config.json`` is the
:class:`~graspsrl.rl.run.RLRun`, written and read there alone). The checkpoint::

    checkpoint/   learner.safetensors + learner.json, replay/ (index.json + seg_*.safetensors:
                  latent or image replay; an older run's replay.safetensors still loads),
                  state.json {"step", "episodes", "attempts": [per robot], "generation",
                              "latest_eval": [per robot], "elapsed_s", "learner_threads",
                              "prefill"}

A checkpoint is written into ``checkpoint.tmp/``, flushed and swapped in whole
(:func:`graspsrl.core.checkpoint.commit_dir`). Resuming keeps the saved run (a larger
``steps`` extends it; ``device`` and the backend are the caller's).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any, NamedTuple

from graspsrl.config import to_dict
from graspsrl.core.checkpoint import commit_dir
from graspsrl.core.device import resolve_device
from graspsrl.core.files import recover_swap, trim_jsonl, write_json_atomic
from graspsrl.datasets import open_dataset
from graspsrl.errors import ArtifactError
from graspsrl.rl.agent.encoders import save_random_encoder
from graspsrl.rl.agent.learning import Learner
from graspsrl.rl.agent.replay import RingReplay
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.run import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    METRICS_FILE,
    REPLAY_DIR,
    SNAPSHOT_FILE,
    STATE_FILE,
    RLRun,
    list_snapshots,
    read_run,
    snapshot_path,
    write_run,
)


class OpenedRun(NamedTuple):
    """A run directory ready to train: the run as recorded, its learner, replay and state."""

    run: RLRun
    learner: Learner
    replay: RingReplay
    state: dict[str, Any]
    """The driver state (see the module doc); ``"prefill"``: what the prefill inserted."""


def open_run(run: RLRun, out: Path, *, resume: bool) -> OpenedRun:
    """Create the run directory ``out`` for ``run``, or reopen it (``resume``), and give the
    learner, replay and driver state it trains with.

    A new run opens its prefill dataset before anything is written (a bad dataset leaves
    nothing behind), draws its encoder if it is ``--encoder random``, and has its builder
    fill the replay; ``config.json`` is written once that is done, so a run killed during
    its prefill starts again from the beginning. A reopened run keeps its saved config (a
    larger ``steps`` extends it; ``device``, the backend and a nonzero ``snapshot_every``
    are the caller's) and comes
    back from its checkpoint, if it has one, with fresh robot seeds (``generation`` + 1).
    """
    fresh = not (out / CONFIG_FILE).is_file()
    if not fresh and not resume:
        raise ArtifactError(f"{out} already holds an RL run; pass --resume to continue it")
    dataset = None
    if fresh and run.prefill is not None:
        dataset = open_dataset(run.prefill.url)
    if fresh:
        out.mkdir(parents=True, exist_ok=True)
        run = dataclasses.replace(run, encoder=save_random_encoder(run.encoder, out))
    else:
        saved = read_run(out)
        steps = max(run.rl.steps, saved.rl.steps)
        # what the run keeps, not what it learns: the caller's snapshots if it asks for any
        snapshots = run.rl.snapshot_every or saved.rl.snapshot_every
        rl = dataclasses.replace(
            saved.rl, steps=steps, device=run.rl.device, snapshot_every=snapshots
        )
        run = dataclasses.replace(saved, rl=rl, backend=run.backend)
    checkpoint = out / CHECKPOINT_DIR
    recover_swap(checkpoint)  # a swap was interrupted: the previous one is whole
    variant = variant_of(run)
    device = resolve_device(run.rl.device)
    state: dict[str, Any] = {
        "step": 0,
        "episodes": 0,
        "attempts": [0] * run.rl.robots,
        "latest_eval": [None] * run.rl.robots,
        "generation": 0,
        "elapsed_s": 0.0,
    }
    if checkpoint.exists():
        learner, replay = variant.restore(checkpoint, device)
        learner.config = run.rl  # a larger ``steps`` extends the run
        state = json.loads((checkpoint / STATE_FILE).read_text())
        state["generation"] = int(state["generation"]) + 1
        trim_jsonl(out / METRICS_FILE, learner.steps)  # logged again after the checkpoint
        drop_snapshots_after(out, learner.steps)  # taken again, on this resume's timeline
    else:
        if run.prefill is not None and dataset is None:  # killed before its first checkpoint
            dataset = open_dataset(run.prefill.url)
        run, learner, replay = variant.build(run, device, dataset)
        if run.prefill is not None:
            state["prefill"] = to_dict(run.prefill)
    write_run(out, run)
    return OpenedRun(run, learner, replay, state)


def write_checkpoint(
    run_dir: Path, learner: Learner, replay: RingReplay, state: dict[str, Any]
) -> None:
    """Learner, replay and ``state`` into ``checkpoint.tmp/``, then swapped in whole.

    The replay writes only the segments changed since the last checkpoint and links the
    rest from it (:meth:`~graspsrl.rl.agent.replay.RingReplay.save_segments`), so the time
    is the new rows', not the replay's; the swap keeps one complete checkpoint at any instant.
    """
    final = run_dir / CHECKPOINT_DIR
    tmp = final.with_name(CHECKPOINT_DIR + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    learner.save(tmp)
    replay.save_segments(tmp / REPLAY_DIR, previous=final / REPLAY_DIR)
    write_json_atomic(tmp / STATE_FILE, state)
    commit_dir(tmp, final)  # flushed, then swapped in whole


def write_snapshot(run_dir: Path, learner: Learner, info: dict[str, Any]) -> Path:
    """The learner's weights (no replay) and ``info`` (its ``step``, the run's ``time_s``,
    its transitions) at :func:`snapshot_path`, written into ``.tmp`` and swapped in whole;
    ``snapshot.json`` is written last, so a snapshot without it is incomplete."""
    final = snapshot_path(run_dir, learner.steps)
    tmp = final.with_name(final.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    learner.save(tmp)
    write_json_atomic(tmp / SNAPSHOT_FILE, {**info, "step": learner.steps})
    commit_dir(tmp, final)
    return final


def drop_snapshots_after(run_dir: Path, step: int) -> None:
    """Remove the snapshots past ``step`` (a resumed run's checkpoint): they belong to the
    killed run's lost updates, and the resumed run takes its own."""
    for s, d in list_snapshots(run_dir):
        if s > step:
            shutil.rmtree(d)
