"""One writer at a time: the local file lock, the S3 lease, takeovers and fencing."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from graspsrl.core import lock as L
from graspsrl.errors import LockError
from tests.datasets.faults import SMALL_WORLD, run_cli

ROOT = Path(__file__).resolve().parents[2]


def _env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", **(extra or {})}
    return env


def _graspsrl(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "graspsrl", *args],
        cwd=ROOT,
        env=env or _env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


@contextlib.contextmanager
def held_elsewhere(target: str | Path, env: dict[str, str] | None = None) -> Iterator[int]:
    """Another process holds ``target``'s lock inside the block (released cleanly after)."""
    code = (
        "import sys, graspsrl.core.lock as L\n"
        f"lock = L.acquire({str(target)!r})\n"
        "print('held', flush=True)\n"
        "sys.stdin.read()\n"
        "L.release(lock)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=env or _env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        yield proc.pid
    finally:
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait(timeout=60)


def _wait_for_holder(location: str, pid: int, timeout: float = 60.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        record = L.read_record(location)
        if record.get("pid") == pid:
            return record
        time.sleep(0.05)
    raise AssertionError(f"{pid} never took the lock {location}")


def _episodes(url: str) -> int:
    from graspsrl.datasets.reader import open_dataset

    return len(open_dataset(url).episodes)


@pytest.fixture
def small_config(tmp_path: Path) -> str:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL_WORLD))
    return str(path)


def _base(url: str, config: str, episodes: int = 4) -> None:
    code, err = run_cli(["collect", url, "--config", config, "--episodes", str(episodes)])
    assert code == 0, err


# -- local --------------------------------------------------------------------------------


def test_a_second_local_writer_is_refused_naming_the_holder(tmp_path: Path) -> None:
    target = tmp_path / "data"
    with L.writer_lock(target) as held:
        assert held.kind == "file" and held.token > 0
        other = subprocess.run(
            [
                sys.executable,
                "-c",
                f"from graspsrl.core.lock import acquire; acquire({str(target)!r})",
            ],
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
        )
        assert other.returncode != 0
        line = other.stderr.strip().splitlines()[-1]
        assert f"pid {os.getpid()}" in line and "host " in line and "since 20" in line
        with L.writer_lock(target) as again:  # re-entrant within one process
            assert again is held
    assert not Path(L.lock_location(target)).exists()  # a clean release leaves nothing


def test_the_concurrent_resume_of_the_issue_is_refused(tmp_path: Path, small_config: str) -> None:
    """Two `collect DS --episodes 20 --resume` (1 and 2 workers) at once on a 4-episode
    dataset: the second is refused in one line with exit 2; the first ends at exactly 20."""
    ds = str(tmp_path / "ds")
    _base(ds, small_config)
    common = ("collect", ds, "--config", small_config, "--episodes", "20", "--resume")
    first = _graspsrl(*common, "--workers", "1")
    _wait_for_holder(L.lock_location(ds), first.pid)
    second = _graspsrl(*common, "--workers", "2")
    _, err2 = second.communicate(timeout=120)
    _, err1 = first.communicate(timeout=300)
    assert first.returncode == 0, err1
    assert second.returncode == 2
    errors = [line for line in err2.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err2
    assert f"pid {first.pid}" in errors[0] and "is being written by host" in errors[0]
    assert _episodes(ds) == 20
    code, out = run_cli(["validate", ds])
    assert code == 0


def test_a_stale_local_lock_is_taken_over_after_sigkill(tmp_path: Path, small_config: str) -> None:
    ds = str(tmp_path / "ds")
    _base(ds, small_config, episodes=2)
    args = ("collect", ds, "--config", small_config, "--episodes", "12", "--resume")
    victim = _graspsrl(*args)
    _wait_for_holder(L.lock_location(ds), victim.pid)
    while _episodes(ds) < 3:  # readers need no lock
        time.sleep(0.05)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    code, err = run_cli(list(args))
    assert code == 0, err
    said = [line for line in err if "took over the stale lock" in line]
    assert len(said) == 1 and f"pid {victim.pid}" in said[0]
    assert _episodes(ds) == 12
    assert run_cli(["validate", ds])[0] == 0


@pytest.mark.parametrize(
    "argv",
    [
        ["preprocess", "{ds}", "--levels", "L0", "--workers", "1"],
        ["card", "{ds}"],
        ["collect", "{ds}", "--episodes", "9", "--resume", "--backend", "inline"],
    ],
    ids=["preprocess", "card", "collect"],
)
def test_writer_commands_are_refused_while_readers_go_on(
    tiny_dataset: str, tmp_path: Path, argv: list[str]
) -> None:
    ds = str(shutil.copytree(tiny_dataset, tmp_path / "ds"))
    with held_elsewhere(ds) as holder:
        code, err = run_cli([a.format(ds=ds) for a in argv])
        errors = [line for line in err if line.startswith("error:")]
        assert code == 2 and len(errors) == 1 and f"pid {holder}" in errors[0], err
        assert run_cli(["validate", ds])[0] == 0  # a reader takes no lock
        assert run_cli(["inspect", ds, "--json"])[0] == 0


def test_export_and_merge_lock_their_output(tiny_dataset: str, tmp_path: Path) -> None:
    from graspsrl.datasets.merge import merge

    out = tmp_path / "merged"
    with held_elsewhere(out):
        with pytest.raises(LockError, match="is being written by"):
            merge([tiny_dataset], out)
        code, err = run_cli(["export", "hdf5", tiny_dataset, "--out", str(tmp_path / "x.h5")])
        assert code == 0, err  # another target: not locked
        code, err = run_cli(["merge", tiny_dataset, "--out", str(out)])
        assert code == 2 and "is being written by" in err[-1]
    assert not out.exists()


# -- object store (moto) -----------------------------------------------------------------


def _forge(url: str, record: dict) -> None:
    """Write a lease record as another host's writer would have left it."""
    fs, bucket, key = L._object_store(L.lock_location(url))
    fs.call_s3("put_object", Bucket=bucket, Key=key, Body=json.dumps(record).encode())


def test_a_lease_is_refused_while_live_and_taken_over_once_expired(s3_server, caplog) -> None:
    url = f"s3://{s3_server['bucket']}/leases/a"
    live = {"host": "elsewhere", "pid": 7, "started": "2026-01-01T00:00:00Z", "token": 4}
    _forge(url, {**live, "expires": time.time() + 60})
    with pytest.raises(LockError, match=r"host elsewhere, pid 7, since 2026-01-01T00:00:00Z"):
        L.acquire(url)
    _forge(url, {**live, "expires": time.time() - 1})
    with caplog.at_level(logging.WARNING, logger="graspsrl"), L.writer_lock(url, ttl=30) as lock:
        assert lock.kind == "lease" and lock.token == 5
        assert L.read_record(lock.location)["pid"] == os.getpid()
    said = [r.getMessage() for r in caplog.records if "took over" in r.getMessage()]
    assert len(said) == 1 and "host elsewhere, pid 7" in said[0] and "lapse" in said[0]
    record = L.read_record(L.lock_location(url))
    assert record["token"] == 5 and "released" in record and "pid" not in record


def test_the_heartbeat_renews_the_lease(s3_server) -> None:
    url = f"s3://{s3_server['bucket']}/leases/beat"
    with L.writer_lock(url, ttl=1.5) as lock:
        first = L.read_record(lock.location)["expires"]
        time.sleep(2.0)  # longer than the ttl: alive only through renewals
        record = L.read_record(lock.location)
        assert record["expires"] > first and record["token"] == lock.token
        other = subprocess.run(
            [sys.executable, "-c", f"from graspsrl.core.lock import acquire; acquire({url!r})"],
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
        )
        assert other.returncode != 0 and "is being written by" in other.stderr
        L.check_fence(lock.fence)


def test_a_writer_that_lost_its_lease_commits_nothing(s3_server) -> None:
    """The fencing token: writer A's lease lapses (its heartbeat stopped, as in a partitioned
    or orphaned worker), B takes it over; A's next commit is refused, nothing changes."""
    from graspsrl.datasets.reader import open_dataset
    from tests.datasets import synthetic

    url = f"s3://{s3_server['bucket']}/leases/fenced"
    from graspsrl.datasets.writer import ShardWriter, create_dataset

    create_dataset(url, synthetic.meta())
    lock_a = L.acquire(url, ttl=1.0)
    lock_a._stop.set()  # A's heartbeat stops
    writer = ShardWriter(
        url,
        worker=0,
        height=synthetic.H,
        width=synthetic.W,
        slot_frames=synthetic.SLOT,
        max_objects=4,
        fence=lock_a.fence,
    )
    writer.append(synthetic.make_episode(1))
    time.sleep(1.2)
    b = subprocess.run(
        [
            sys.executable,
            "-c",
            f"from graspsrl.core.lock import acquire; print(acquire({url!r}).token)",
        ],
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
    )
    assert b.returncode == 0, b.stderr
    assert int(b.stdout.split()[-1]) == lock_a.token + 1
    with pytest.raises(LockError, match="was taken over"):
        writer.append(synthetic.make_episode(2))
    assert len(open_dataset(url).episodes) == 1
    L._HELD.pop(lock_a.location, None)


def test_a_stale_lease_is_taken_over_after_sigkill(s3_server, small_config: str) -> None:
    url = f"s3://{s3_server['bucket']}/sigkill/ds"
    _base(url, small_config, episodes=2)
    args = ("collect", url, "--config", small_config, "--episodes", "10", "--resume")
    victim = _graspsrl(*args, env=_env(s3_server["env"]))
    _wait_for_holder(L.lock_location(url), victim.pid, timeout=120)
    while _episodes(url) < 3:
        time.sleep(0.1)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    assert L.read_record(L.lock_location(url))["pid"] == victim.pid  # the lease outlives it
    code, err = run_cli(list(args))
    assert code == 0, err
    said = [line for line in err if "took over the stale lock" in line]
    assert len(said) == 1 and f"pid {victim.pid}" in said[0]
    assert _episodes(url) == 10
    assert run_cli(["validate", url])[0] == 0


def test_a_store_without_conditional_writes_says_so_and_goes_on(caplog) -> None:
    with caplog.at_level(logging.WARNING, logger="graspsrl"), L.writer_lock("memory://n/d") as lock:
        assert lock.kind == "none"
        L.check_fence(lock.fence)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "without a lock" in lines[0] and "memory://n/d" in lines[0]
