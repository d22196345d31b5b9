"""The ``ray`` backend of Pool on a real local Ray (and a real two-node Ray cluster).

Every test runs real workers: the tiny pybullet world for collection, the tiny RL run for
robots. The two-node cluster test runs first, before the module's single-node Ray starts,
so that only one Ray is up at a time on a small machine.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import ray  # the `ray` extra, which CI installs: a missing Ray fails here, it is not skipped

from graspsrl.core.pool import Pool, WorkerError
from graspsrl.core.ray_backend import connect
from graspsrl.datasets import open_dataset
from graspsrl.datasets.validate import validate
from tests.datasets.test_collect import _cli
from tests.worlds import LIGHT_SET


def _count(index: int, payload: dict[str, Any], outbox: Any, inbox: Any) -> None:
    """Tiny target: reads the note sent before the run, reports ``n`` items, maybe fails."""
    note = inbox.get_nowait()
    for k in range(payload["n"]):
        outbox.put({"event": "item", "worker": index, "k": k, "sum": float(note["x"].sum())})
    if payload.get("fail"):
        raise ValueError("boom")


def _sleeper(index: int, payload: dict[str, Any], outbox: Any, inbox: Any) -> None:
    """Reports twice and its pid, then works until killed (worker 0) or finishes."""
    outbox.put({"event": "item", "worker": index, "k": 0})
    outbox.put({"event": "item", "worker": index, "k": 1})
    outbox.put({"event": "pid", "worker": index, "pid": os.getpid()})
    time.sleep(payload["sleep"])


# -- (d) a worker node lost mid-collection: one-line error, then --resume ------------------


def test_lost_node_is_one_line_error_then_resume_completes(tmp_path: Path) -> None:
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    try:
        node = cluster.add_node(num_cpus=2)
        out = tmp_path / "d"
        args = ["collect", str(out), "--episodes", "8", "--workers", "2", "--preset", "tiny"]
        proc = subprocess.Popen(
            [sys.executable, "-m", "graspsrl", *args, "--backend", "ray"]
            + ["--address", cluster.address],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.time() + 90
        while time.time() < deadline and proc.poll() is None:
            shards = out / "shards"
            if (shards / "w000").exists() and (shards / "w001").exists():
                try:
                    if len(open_dataset(out).episodes) >= 1:
                        break
                except Exception:  # noqa: BLE001 - the dataset is being written
                    pass
            time.sleep(0.3)
        assert proc.poll() is None, proc.communicate()[1]
        cluster.remove_node(node)  # both workers' node: its raylet and actors are gone
        _, err = proc.communicate(timeout=60)
        lines = err.strip().splitlines()  # the progress bar, then the error
        errors = [line for line in lines if line.startswith("error:")]
        assert proc.returncode == 1, err
        assert len(errors) == 1 and len(lines) <= 3 and "Traceback" not in err, err
        assert errors[0].startswith("error: worker ") and "died (" in errors[0], err
        assert errors[0].endswith("; committed work is kept")
        committed = len(open_dataset(out).episodes)
        assert committed < 8
        done = _cli(*args, "--resume")  # the process backend finishes what is left
        assert done.returncode == 0, done.stderr
        assert len(open_dataset(out).episodes) == 8
        assert validate(str(out))["ok"]
    finally:
        cluster.shutdown()


@pytest.fixture(scope="module")
def local_ray() -> Any:
    """One local Ray for the module: 2 CPUs, the backend's own capped init."""
    if ray.is_initialized():
        ray.shutdown()
    connect(None, num_cpus=2)
    yield ray
    ray.shutdown()


# -- (a) same messages as inline ---------------------------------------------------------


def test_ray_pool_yields_what_inline_yields(local_ray: Any) -> None:
    note = {"x": np.arange(100_000, dtype=np.float64)}  # 800 kB: through the object store
    payloads = [{"n": 3}, {"n": 2}]
    got: dict[str, list[dict[str, Any]]] = {}
    for backend in ("inline", "ray"):
        with Pool(_count, payloads, backend=backend) as pool:
            pool.broadcast(note)
            got[backend] = list(pool.messages())
    by_worker = {b: sorted(m, key=lambda r: (r["worker"], r["k"])) for b, m in got.items()}
    assert by_worker["ray"] == by_worker["inline"]
    assert len(got["ray"]) == 5 and got["ray"][0]["sum"] == float(note["x"].sum())
    for backend in ("inline", "ray"):  # a raising target is the same one-line error
        with Pool(_count, [{"n": 1}, {"n": 1, "fail": True}], backend=backend) as pool:
            pool.broadcast(note)
            with pytest.raises(WorkerError, match=r"^worker 1 failed: ValueError: boom$"):
                list(pool.messages())


# -- (b) a killed worker is a WorkerError naming it ----------------------------------------


def test_killed_worker_is_reported_after_its_messages(local_ray: Any) -> None:
    seen: list[dict[str, Any]] = []
    pool = Pool(_sleeper, [{"sleep": 60}, {"sleep": 0}], backend="ray")
    with pool, pytest.raises(WorkerError) as info:
        for msg in pool.messages():
            seen.append(msg)
            if msg["event"] == "pid" and msg["worker"] == 0:
                os.kill(msg["pid"], signal.SIGKILL)  # the actor's process, as an OOM kill
    text = str(info.value)
    assert text.startswith("worker 0 died (") and text.endswith("; committed work is kept")
    assert "\n" not in text
    assert [m["k"] for m in seen if m["worker"] == 0 and m["event"] == "item"] == [0, 1]


# -- (c) collect on the ray backend --------------------------------------------------------


def test_cli_collect_on_ray_writes_exactly_n_valid_episodes(local_ray: Any, tmp_path: Path):
    out = tmp_path / "c"
    address = local_ray.get_runtime_context().gcs_address  # the module's Ray, no second one
    args = ["collect", str(out), "--episodes", "4", "--workers", "2", "--preset", "tiny",
            *LIGHT_SET]  # fmt: skip
    done = _cli(*args, "--backend", "ray", "--address", address)
    assert done.returncode == 0, done.stderr
    ds = open_dataset(out)
    assert len(ds.episodes) == 4 and len(ds.shards) == 2
    assert _cli("validate", str(out)).returncode == 0
    bad = _cli(*args, "--address", "auto")  # an address without the ray backend
    assert bad.returncode == 2 and bad.stderr.strip() == "error: --address needs --backend ray"


# -- (e) an RL robot killed mid-run is restarted and logged --------------------------------


def test_rl_robot_killed_is_restarted_and_the_run_finishes(local_ray: Any, tmp_path: Path):
    from graspsrl.cli.main import main

    run = tmp_path / "rl"
    config = tmp_path / "rl.json"
    config.write_text(
        json.dumps({"warmup": 16, "eval_every_attempts": 2, "eval_trials": 1, "log_every": 10})
    )
    killed: dict[str, Any] = {}

    def kill_robot_0() -> None:
        deadline = time.time() + 120
        while time.time() < deadline:
            metrics = run / "metrics.jsonl"
            rows = metrics.read_text().splitlines() if metrics.exists() else []
            if any(json.loads(r)["event"] == "eval" for r in rows):  # robots are playing
                names = [n for n in ray.util.list_named_actors() if "graspsrl-worker-0-" in n]
                if names:
                    ray.kill(ray.get_actor(names[0]), no_restart=False)  # Ray may restart it
                    killed["at"] = time.time()
                    return
            time.sleep(0.2)

    killer = threading.Thread(target=kill_robot_0, daemon=True)
    killer.start()
    # the light world: the run still outlasts the restart (measured: the row ~1 s after the
    # kill, the run ending 3.3 s after the row; 2 s and 7.7 s on a loaded machine)
    argv = ["rl", "train", "--encoder", "truth", "--level", "L3", "--algo", "ddpg", *LIGHT_SET]
    main(
        [*argv, "--out", str(run), "--robots", "2", "--steps", "80"]
        + ["--config", str(config), "--backend", "ray"]
    )
    killer.join(timeout=1)
    assert "at" in killed, "the robot was never killed"
    rows = [json.loads(r) for r in (run / "metrics.jsonl").read_text().splitlines()]
    restarted = [r for r in rows if r["event"] == "robot_restarted"]
    assert restarted and restarted[0]["worker"] == 0 and restarted[0]["restarts"] == 1
    assert max(r["step"] for r in rows if r["event"] == "learner") == 80
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert state["step"] == 80
