"""An RL run directory: created or reopened, and its checkpoint written and read back.

The directory's files are listed in :mod:`graspsrl.rl.run` (``config.json`` is the
:class:`~graspsrl.rl.run.RLRun`, written and read there alone). The checkpoint::

    checkpoint/   learner.safetensors + learner.json, replay/ (index.json + seg_*.safetensors:
                  latent or image replay; an older run's replay.safetensors still loads),
                  state.json {"step", "episodes", "attempts": [per robot], "generation",
                              "latest_eval": [per robot], "elapsed_s", "learner_threads",
                              "prefill"}

A checkpoint is written into ``checkpoint.tmp/`` and swapped in whole
(:func:`graspsrl.core.files.swap_dir`). Resuming keeps the saved run (a larger ``steps``
extends it; ``device`` and the backend are the caller's).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file

from graspsrl.core.files import recover_swap, swap_dir, write_json_atomic
from graspsrl.errors import ArtifactError
from graspsrl.rl.agent.encoders import random_encoder
from graspsrl.rl.agent.learning import Learner
from graspsrl.rl.agent.replay import RingReplay
from graspsrl.rl.agent.variants import Variant
from graspsrl.rl.run import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    RANDOM_ENCODER_FILE,
    REPLAY_DIR,
    STATE_FILE,
    RLRun,
    read_run,
    write_run,
)


def open_run(run: RLRun, out: Path, *, resume: bool) -> tuple[RLRun, bool]:
    """Create the run directory ``out`` for ``run``, or reopen it (``resume``).

    Returns the run as it is recorded there and whether it holds a checkpoint. A new
    ``--encoder random`` run draws its encoder here and keeps its weights in the run.
    """
    if (out / CONFIG_FILE).is_file():
        if not resume:
            raise ArtifactError(f"{out} already holds an RL run; pass --resume to continue it")
        saved = read_run(out)
        rl = dataclasses.replace(
            saved.rl, steps=max(run.rl.steps, saved.rl.steps), device=run.rl.device
        )
        saved = dataclasses.replace(saved, rl=rl, backend=run.backend)
        write_run(out, saved)
        checkpoint = out / CHECKPOINT_DIR
        recover_swap(checkpoint)  # a swap was interrupted: the previous one is whole
        return saved, checkpoint.exists()
    out.mkdir(parents=True, exist_ok=True)
    enc = run.encoder
    if enc.kind == "random":
        module = random_encoder(str(enc.network), enc.level, int(enc.seed or 0), enc.coord_conv)
        path = out / RANDOM_ENCODER_FILE
        save_file({k: v.contiguous() for k, v in module.state_dict().items()}, str(path))
        enc = dataclasses.replace(enc, weights=str(path.resolve()))
        run = dataclasses.replace(run, encoder=enc)
    write_run(out, run)
    return run, False


def new_state(robots: int) -> dict[str, Any]:
    """The driver state of a new run (see the module doc)."""
    return {
        "step": 0,
        "episodes": 0,
        "attempts": [0] * robots,
        "latest_eval": [None] * robots,
        "generation": 0,
        "elapsed_s": 0.0,
    }


def restore_checkpoint(
    run: RLRun, run_dir: Path, variant: Variant, device: torch.device
) -> tuple[Learner, RingReplay, dict[str, Any]]:
    """The learner, replay and driver state as ``RUN/checkpoint/`` holds them; the state's
    ``generation`` is advanced (fresh robot seeds), the learner takes the run's config."""
    ckpt = run_dir / CHECKPOINT_DIR
    learner, replay = variant.restore(ckpt, device)
    learner.config = run.rl
    state = json.loads((ckpt / STATE_FILE).read_text())
    state["generation"] = int(state["generation"]) + 1
    return learner, replay, state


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
    swap_dir(tmp, final)
