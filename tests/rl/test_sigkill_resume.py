"""A real ``graspsrl rl train`` killed with SIGKILL resumes, losing at most one interval.

The learner process is killed at an arbitrary instant (possibly inside a checkpoint's
write); what it leaves must be one complete checkpoint, from which ``--resume`` finishes
the run. The work lost is what came after that checkpoint: at most ``checkpoint_every``
updates (the metrics rows logged after it are dropped and logged again).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from graspsrl.rl import Replay
from graspsrl.rl.run import CHECKPOINT_DIR, METRICS_FILE, REPLAY_DIR, STATE_FILE
from tests.worlds import LIGHT_SET

EVERY = 10
STEPS = 60


def _train(out: Path, config: Path, *extra: str) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable, "-m", "graspsrl", "rl", "train",
        "--encoder", "truth", "--level", "L1", "--algo", "ddpg", "--out", str(out),
        "--backend", "inline", "--robots", "1", "--steps", str(STEPS), "--config", str(config),
        *LIGHT_SET, *extra,
    ]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def _checkpoint_step(out: Path) -> int:
    try:
        return int(json.loads((out / CHECKPOINT_DIR / STATE_FILE).read_text())["step"])
    except (OSError, ValueError, KeyError):
        return 0


def test_sigkilled_learner_resumes_from_its_last_checkpoint(tmp_path: Path) -> None:
    config = tmp_path / "rl.json"
    config.write_text(
        json.dumps(
            {
                "warmup": 16,
                "batch_size": 8,
                "checkpoint_every": EVERY,
                "log_every": 1,
                "eval_every_attempts": 1000,
                "replay_capacity": 24,  # the ring wraps before the kill
            }
        )
    )
    out = tmp_path / "run"
    proc = _train(out, config)
    deadline = time.monotonic() + 240
    while _checkpoint_step(out) < 2 * EVERY and proc.poll() is None:
        assert time.monotonic() < deadline, "no second checkpoint within 240 s"
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
    time.sleep(0.3)  # kill somewhere after it, maybe inside the next checkpoint
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    logged = [json.loads(line) for line in (out / METRICS_FILE).read_text().splitlines()]
    last_logged = max(r["step"] for r in logged if r["event"] == "learner")

    ckpt = out / CHECKPOINT_DIR
    if not ckpt.exists():  # killed between the swap's two renames: the old one is kept
        assert (out / (CHECKPOINT_DIR + ".old")).is_dir()
        saved = int(json.loads((out / (CHECKPOINT_DIR + ".old") / STATE_FILE).read_text())["step"])
    else:
        saved = _checkpoint_step(out)
        replay = Replay.load_any(ckpt / REPLAY_DIR)  # complete and consistent
        assert len(replay) == 24 and replay.inserted > 24
    assert saved % EVERY == 0 and saved >= 2 * EVERY
    assert last_logged - saved <= EVERY  # at most one interval is lost

    resumed = _train(out, config, "--resume")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err.decode()
    rows = [json.loads(line) for line in (out / METRICS_FILE).read_text().splitlines()]
    steps = [r["step"] for r in rows if r["event"] == "learner"]
    assert steps == list(range(1, STEPS + 1))  # the lost rows logged again, none twice
    state = json.loads((ckpt / STATE_FILE).read_text())
    assert state["step"] == STEPS and state["generation"] == 1
