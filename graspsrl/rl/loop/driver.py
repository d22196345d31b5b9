"""The driver: ``train(run, out)`` — K robots, one replay, one learner.

Acme's seams: the robots are :mod:`graspsrl.rl.loop.robots` (the worker function), episodes
reach the replay through :mod:`graspsrl.rl.agent.adder`, the learner loop is
:class:`~graspsrl.rl.loop.learner_loop.LearnerLoop`, the run directory and its checkpoint
are :mod:`graspsrl.rl.loop.run_dir`, and what the learner, replay, policy and observer
are is the run's variant's (:mod:`graspsrl.rl.agent.variants`). This module wires them.
``run.backend`` says where the robots run, always through :class:`~graspsrl.core.pool.Pool`
and the one worker function :func:`~graspsrl.rl.loop.robots.run_robot`: spawn processes
(``process``, the default), Ray actors (``ray``, local or on the cluster at ``address``: the same
loop over :class:`~graspsrl.core.pool.Pool`'s ray backend; weights reach the robots
through Ray's object store, ``ray.put`` once per message; a robot lost mid-run is
restarted by Ray up to ``max_restarts`` times, default :data:`ROBOT_RESTARTS`, and a
``{"event": "robot_restarted", "worker", "restarts", "step", "time_s"}`` row goes to
``metrics.jsonl`` while the learner goes on) or in turns in this process (``inline``: one
robot's episode, then the updates it allows; deterministic, for tests and debugging).

``resume=True`` continues from the run's checkpoint: the saved run is kept (a larger
``steps`` extends it; ``device`` and the backend are taken from the caller), the replay
and learner come back exactly, robots continue their attempt counts with fresh seeds
(``generation`` + 1), and metrics rows after the checkpoint's step are dropped. A learner
killed at any instant (SIGKILL included) resumes from its last checkpoint: it loses at
most ``checkpoint_every`` updates. A run killed before its first checkpoint (during the
prefill, say) fills its replay again from the start.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from graspsrl.core.lock import writer_locked
from graspsrl.rl.loop.learner_loop import LearnerLoop, RLTrainResult, TrainProgress
from graspsrl.rl.loop.robots import robot_payloads, run_robot
from graspsrl.rl.loop.run_dir import open_run
from graspsrl.rl.run import Backend, RLRun

ROBOT_RESTARTS = 3
"""Restarts Ray grants a lost robot on the ray backend when none are asked for."""


@writer_locked("out")
def train(
    run: RLRun,
    out: str | Path,
    *,
    resume: bool = False,
    callback: Callable[[TrainProgress], None] | None = None,
) -> RLTrainResult:
    """Train ``run`` (:func:`graspsrl.rl.run.new_run` builds one) into directory ``out``.

    A ``run.prefill`` dataset fills the replay before any robot acts, unless the run
    resumes from a checkpoint, whose replay already holds it. See the module doc for the
    run directory, resuming and the backends.
    """
    pool_options = _pool_options(run.backend)
    run, learner, replay, state = open_run(run, Path(out), resume=resume)
    payloads = robot_payloads(run, state)
    with LearnerLoop(run.rl, Path(out), learner, replay, state, callback) as loop:
        return loop.serve(run_robot, payloads, pool_options)


def _pool_options(backend: Backend) -> dict[str, Any]:
    """The robots' :class:`~graspsrl.core.pool.Pool` options (``ray``: connected first, so
    no Ray, or no cluster at the address, fails before the run directory exists)."""
    if backend.name != "ray":
        return {"backend": backend.name}
    from graspsrl.core.ray_backend import connect

    connect(backend.address)
    restarts = ROBOT_RESTARTS if backend.max_restarts is None else backend.max_restarts
    return {"backend": "ray", "address": backend.address, "max_restarts": restarts}
