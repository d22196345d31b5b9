"""Fault injection at every write: the harness behind ``tests/datasets/test_faults.py``.

Two real fault sources, no wrapper inside graspsrl:

- **local**: a Python audit hook (``sys.addaudithook``) that, once armed, raises a real
  ``OSError(ENOSPC)`` at the k-th write under a directory and at every write after it (a
  disk that stays full). A write is an ``open`` for writing, a new directory, a removal.
  Audit hooks cannot be removed, so the local cases run in their own interpreter
  (``python -m tests.datasets.faults local ...``), which prints its counts as JSON.
- **S3**: :class:`FaultyS3`, a loopback HTTP server in front of moto (its WSGI app,
  wrapped, in its own process) that answers the k-th write request (PUT, POST, DELETE)
  and every later one with an S3 error that clients do not retry (``403 AccessDenied``).

Each case: a base dataset of ``BASE`` committed episodes is copied; ``graspsrl collect
--resume --episodes BASE+1`` runs with the fault armed at write k (in process, through the
CLI's ``main``) and must exit non-zero with one ``error:`` line on stderr (beside the
progress bar's) and no traceback (one exception: when only the lock's release fails,
after the work is committed, the run says so in a warning and exits 0); the committed episodes'
objects must be byte-identical to the base's; a plain ``--resume`` then completes to
exactly BASE+1 episodes and ``validate`` says ok.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

SMALL_WORLD = {
    "world": {
        "num_objects": 3,
        "max_steps": 3,
        "width": 32,
        "height": 32,
        "move_substeps": 8,
        "grip_substeps": 4,
        "reset_substeps": 8,
        "waypoints": 2,
        "renderer": "tiny",
    },
    "workers": 1,
    "backend": "inline",
}
"""A world small enough that one collected episode costs well under a second."""
BASE = 2


def write_config(path: Path) -> Path:
    path.write_text(json.dumps(SMALL_WORLD))
    return path


def run_cli(argv: list[str]) -> tuple[int, list[str]]:
    """``graspsrl ARGV`` in this process: (exit code, non-empty stderr lines)."""
    import logging

    from graspsrl.cli.main import main

    err, out = io.StringIO(), io.StringIO()
    code = 0
    said = logging.StreamHandler(err)  # what the CLI's warnings print (pytest takes the rest)
    logging.getLogger("graspsrl").addHandler(said)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                main(argv)
            except SystemExit as exc:
                code = int(exc.code or 0)
    finally:
        logging.getLogger("graspsrl").removeHandler(said)
    return code, [line for line in err.getvalue().splitlines() if line.strip()]


def committed_objects(url: str) -> dict[str, str]:
    """sha256 of every stored object of the committed episodes: each frame array's slot
    objects, and their decoded table rows."""
    from graspsrl.datasets import schema
    from graspsrl.datasets.reader import open_dataset

    ds = open_dataset(url)
    out: dict[str, str] = {}
    keys = []
    for ep in ds.episodes:
        g = ds._shards[ep.shard]
        keys += [schema.slot_key(schema.array(g, name), ep.slot) for name in ds.frame_arrays]
        row = (ep.length, ep.success, ep.target, ep.objects, ep.seed, ep.checksum)
        out[f"{ep.shard}/episodes/{ep.slot}"] = repr(row)
    for key, data in zip(keys, read_files(ds, keys), strict=True):
        out[key] = hashlib.sha256(data or b"").hexdigest()
    return out


def read_files(ds: Any, keys: list[str]) -> list[bytes | None]:
    """``ds.read_file`` of every key, read concurrently (one round trip on an object store
    instead of one per object)."""
    import asyncio

    from zarr.core.buffer import default_buffer_prototype
    from zarr.core.sync import sync

    async def read_all() -> list[Any]:
        proto = default_buffer_prototype()
        return await asyncio.gather(*(ds.root.store.get(k, prototype=proto) for k in keys))

    return [None if buf is None else buf.to_bytes() for buf in sync(read_all())]


# -- local: the audit hook -------------------------------------------------------------------


class DiskFull:
    """The audit hook: counts writes under ``root`` and fails the k-th and later ones."""

    def __init__(self) -> None:
        self.root = ""
        self.fail_at = 0  # 0: count only
        self.count = 0
        self.armed = False
        sys.addaudithook(self.hook)

    def arm(self, root: Path, fail_at: int) -> None:
        self.root, self.fail_at, self.count, self.armed = str(root), fail_at, 0, True

    def disarm(self) -> int:
        self.armed = False
        return self.count

    def hook(self, event: str, args: tuple[Any, ...]) -> None:
        if not self.armed:
            return
        if event == "open":
            path, mode, flags = args
            writing = (mode is not None and any(c in str(mode) for c in "wax+")) or (
                mode is None and isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR)
            )
        elif event == "os.mkdir":
            path, writing = args[0], not os.path.exists(args[0])
        elif event in ("os.remove", "os.rmdir"):
            path, writing = args[0], True
        else:
            return
        if not writing or not isinstance(path, str | os.PathLike):
            return
        if not os.fspath(path).startswith(self.root):
            return
        self.count += 1
        if self.fail_at and self.count >= self.fail_at:
            raise OSError(errno.ENOSPC, "No space left on device (injected)", os.fspath(path))


def local_cases(work: Path) -> dict[str, Any]:
    """Every k over one episode's writes on a local dataset (run in its own interpreter)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    disk = DiskFull()
    cfg = str(write_config(work / "small.json"))
    base = work / "base"
    code, err = run_cli(["collect", str(base), "--config", cfg, "--episodes", str(BASE)])
    assert code == 0, err
    want = committed_objects(str(base))
    probe = work / "probe"
    shutil.copytree(base, probe)
    disk.arm(work, 0)
    code, err = run_cli(_resume(probe, cfg))
    writes = disk.disarm()
    assert code == 0, err
    return _cases(work, base, cfg, want, writes, disk)


def _resume(path: Path | str, cfg: str) -> list[str]:
    return ["collect", str(path), "--config", cfg, "--episodes", str(BASE + 1), "--resume"]


def run_library(url: str) -> tuple[int, list[str]]:
    """``collect(..., resume=True)`` to BASE+1 as the CLI calls it: (2 for a refusal or 1 for
    any other exception as the CLI exits, its one-line message + warnings), (0, warnings)."""
    import dataclasses
    import logging

    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.config import replace
    from graspsrl.errors import GraspSRLError

    cfg = dataclasses.replace(replace(collect_config("tiny"), SMALL_WORLD), episodes=BASE + 1)
    err = io.StringIO()
    said = logging.StreamHandler(err)
    logging.getLogger("graspsrl").addHandler(said)
    try:
        collect(cfg, url, resume=True)
        code, lines = 0, []
    except GraspSRLError as exc:
        code, lines = exc.exit_code, [f"error: {exc}"]
    except Exception as exc:  # noqa: BLE001 - what the CLI prints as one line
        code, lines = 1, [f"error: {type(exc).__name__}: {exc}"]
    finally:
        logging.getLogger("graspsrl").removeHandler(said)
    if any("\n" in line for line in lines):
        lines = lines[0].splitlines()  # more than one line: check_case says so
    return code, [line for line in err.getvalue().splitlines() if line.strip()] + lines


def resume_and_validate(url: str) -> list[str]:
    """``collect(..., resume=True)`` to exactly BASE+1, then ``validate``: what went wrong."""
    import dataclasses

    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.config import replace
    from graspsrl.datasets.validate import validate
    from graspsrl.errors import GraspSRLError

    cfg = dataclasses.replace(replace(collect_config("tiny"), SMALL_WORLD), episodes=BASE + 1)
    try:
        result = collect(cfg, url, resume=True)
    except GraspSRLError as exc:
        return [f"resume failed: {exc}"]
    checked = validate(url)
    problems = [] if checked["ok"] else [f"validate: {checked['problems'][:3]}"]
    if result.episodes != BASE + 1 or checked["episodes"] != BASE + 1:
        problems.append(f"resume ended with {checked['episodes']} episodes, not {BASE + 1}")
    return problems


def _cases(
    work: Path, base: Path, cfg: str, want: dict[str, str], writes: int, disk: DiskFull
) -> dict[str, Any]:
    report: dict[str, Any] = {"writes": writes, "tried": 0, "survived": 0, "failures": []}
    for k in range(1, writes + 1):
        case = work / f"k{k:03d}" / "data"
        shutil.copytree(base, case)
        disk.arm(case.parent, k)
        code, err = run_cli(_resume(case, cfg))
        disk.disarm()
        problems = check_case(str(case), code, err, want) + resume_and_validate(str(case))
        tally(report, k, problems)
        shutil.rmtree(case.parent)
    return report


def check_case(url: str, code: int, err: list[str], want: dict[str, str]) -> list[str]:
    """What a faulted run did wrong: exit 0, not one line, committed objects changed."""
    problems = []
    errors = [line for line in err if line.startswith("error:")]  # beside the progress bar
    if any("Traceback" in line for line in err):
        problems.append(f"a traceback: {err[-3:]}")
    if code == 0:  # only the lock's release may fail after the work is done: said, not fatal
        if not any("could not release the lock" in line for line in err):
            problems.append(f"exit 0 under a fault: {err[-2:]}")
    elif len(errors) != 1:
        problems.append(f"{len(errors)} error lines: {err[-3:]}")
    got = committed_objects(url)
    changed = [k for k, v in want.items() if got.get(k) != v]
    if changed:
        problems.append(f"committed objects changed: {changed[:3]}")
    return problems


# -- S3: a faulty front for moto -------------------------------------------------------------


class FaultyS3:
    """moto's S3 app behind a loopback server that can fail the k-th write request.

    Runs in its own process (:func:`serve`), so moto's work does not share the client's
    GIL; the client arms and disarms it through ``/_fault/arm`` and ``/_fault/disarm``.
    """

    WRITES = ("PUT", "POST", "DELETE")

    def __init__(self) -> None:
        from moto.server import DomainDispatcherApplication, create_backend_app

        self.app = DomainDispatcherApplication(create_backend_app)
        self.fail_at = 0
        self.count = 0
        self.armed = False
        self.prefix = ""

    @staticmethod
    def copy(bucket: str, src: str, dst: str) -> None:
        """Every object of ``bucket`` under prefix ``src`` copied under ``dst`` by moto's own
        CopyObject, in this process: what a client's copy does, less a request per object."""
        from moto.core import DEFAULT_ACCOUNT_ID
        from moto.s3.models import s3_backends

        backend = s3_backends[DEFAULT_ACCOUNT_ID]["aws"]
        objects = backend.get_bucket(bucket).keys
        for name in [n for n in objects if n.startswith(src)]:
            backend.copy_object(objects[name], bucket, dst + name[len(src) :])

    def wsgi(self, environ: dict[str, Any], start_response: Any) -> Any:
        from urllib.parse import parse_qs

        path = environ.get("PATH_INFO", "")
        if path.startswith("/_fault/"):
            query = parse_qs(environ.get("QUERY_STRING", ""))
            if path == "/_fault/arm":
                self.prefix, self.fail_at = query["prefix"][0], int(query["k"][0])
                self.count, self.armed = 0, True
            elif path == "/_fault/copy":
                self.copy(query["bucket"][0], query["src"][0], query["dst"][0])
            else:
                self.armed = False
            start_response("200 OK", [("Content-Type", "text/plain")])
            return [str(self.count).encode()]
        if self.armed and environ["REQUEST_METHOD"] in self.WRITES and path.startswith(self.prefix):
            self.count += 1
            if self.fail_at and self.count >= self.fail_at:
                body = (
                    b'<?xml version="1.0" encoding="UTF-8"?><Error><Code>AccessDenied</Code>'
                    b"<Message>injected fault</Message></Error>"
                )
                start_response("403 Forbidden", [("Content-Type", "application/xml")])
                return [body]
        return self.app(environ, start_response)


def serve(port_file: str) -> None:
    """Run a :class:`FaultyS3` on a free loopback port; its port goes into ``port_file``."""
    import logging

    from werkzeug.serving import make_server

    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    front = FaultyS3()
    server = make_server("127.0.0.1", 0, front.wsgi, threaded=True)
    Path(port_file).write_text(str(server.server_address[1]))
    server.serve_forever()


class FaultyFront:
    """The client side of a :func:`serve` process."""

    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint

    def _call(self, path: str) -> int:
        from urllib.request import urlopen

        with urlopen(f"{self.endpoint}{path}", timeout=30) as reply:
            return int(reply.read())

    def arm(self, prefix: str, fail_at: int) -> None:
        from urllib.parse import quote

        self._call(f"/_fault/arm?prefix={quote(prefix)}&k={fail_at}")

    def disarm(self) -> int:
        return self._call("/_fault/disarm")

    def copy(self, bucket: str, src: str, dst: str) -> None:
        """Copy the objects of ``s3://bucket/src/`` to ``s3://bucket/dst/`` on the server."""
        from urllib.parse import quote

        self._call(f"/_fault/copy?bucket={quote(bucket)}&src={quote(src)}/&dst={quote(dst)}/")


@contextlib.contextmanager
def faulty_s3(bucket: str, work: Path) -> Iterator[tuple[FaultyFront, Any]]:
    """A :func:`serve` process with ``bucket`` made, the AWS variables pointed at it."""
    import subprocess
    import time

    import s3fs

    port_file = work / "s3.port"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.datasets.faults", "serve", str(port_file)],
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        for _ in range(300):
            if port_file.is_file() and port_file.read_text():
                break
            time.sleep(0.05)
        endpoint = f"http://127.0.0.1:{port_file.read_text()}"
        env = {
            "AWS_ACCESS_KEY_ID": "fault-key",
            "AWS_SECRET_ACCESS_KEY": "fault-secret",
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_ENDPOINT_URL": endpoint,
        }
        saved = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            fs = s3fs.S3FileSystem(endpoint_url=endpoint)
            fs.mkdir(bucket)
            yield FaultyFront(endpoint), fs
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def tally(report: dict[str, Any], k: int, problems: list[str]) -> None:
    """Count case ``k`` of a sweep: survived when it found no problem, else a failure."""
    report["tried"] += 1
    if problems:
        report["failures"].append({"k": k, "problems": problems})
    else:
        report["survived"] += 1


def s3_cases(work: Path, bucket: str) -> dict[str, Any]:
    """Every k over one episode's write requests on a dataset in moto (this process)."""
    import s3fs

    cfg = str(write_config(work / "small.json"))
    with faulty_s3(bucket, work) as (front, fs):
        base = f"s3://{bucket}/base"
        code, err = run_cli(["collect", base, "--config", cfg, "--episodes", str(BASE)])
        assert code == 0, err
        want = committed_objects(base)
        front.copy(bucket, "base", "probe")
        front.arm(f"/{bucket}/", 0)
        code, err = run_cli(_resume(f"s3://{bucket}/probe", cfg))
        writes = front.disarm()
        assert code == 0, err
        report: dict[str, Any] = {"writes": writes, "tried": 0, "survived": 0, "failures": []}
        for k in range(1, writes + 1):
            url = f"s3://{bucket}/k{k:03d}/data"
            front.copy(bucket, "base", f"k{k:03d}/data")
            fs.invalidate_cache()
            front.arm(f"/{bucket}/k{k:03d}/", k)
            code, err = run_library(url)  # the CLI's rendering of it: the local sweep
            front.disarm()
            s3fs.S3FileSystem.clear_instance_cache()
            problems = check_case(url, code, err, want) + resume_and_validate(url)
            tally(report, k, problems)
    return report


def level_objects(url: str, levels: tuple[str, ...]) -> dict[str, str]:
    """sha256 of the level slot objects of every episode the levels record as done."""
    from graspsrl.datasets import schema
    from graspsrl.datasets.reader import open_dataset

    ds = open_dataset(url)
    out: dict[str, str] = {}
    for ep in ds.episodes:
        g = ds._shards[ep.shard]
        for lv in levels:
            try:
                arr = schema.array(g, f"levels/{lv}")
            except KeyError:
                continue
            if ep.slot < int(dict(arr.attrs[schema.LEVEL_KEY])["episodes"]):  # type: ignore[arg-type]
                key = schema.slot_key(arr, ep.slot)
                out[key] = hashlib.sha256(ds.read_file(key) or b"").hexdigest()
    return out


def preprocess_cases(work: Path, disk: DiskFull) -> dict[str, Any]:
    """Every k over the writes of a ``preprocess`` that adds one episode's levels."""
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
    from graspsrl.datasets.validate import validate

    levels = ("L0", "L3")
    argv = ["preprocess", "", "--levels", ",".join(levels), "--workers", "1"]
    cfg = str(write_config(work / "small.json"))
    base = work / "pre-base"
    assert run_cli(["collect", str(base), "--config", cfg, "--episodes", str(BASE)])[0] == 0
    preprocess(PreprocessConfig(levels=levels, workers=1), base)
    assert run_cli(_resume(base, cfg))[0] == 0  # one more episode, its levels still to make
    want = {**committed_objects(str(base)), **level_objects(str(base), levels)}
    probe = work / "pre-probe"
    shutil.copytree(base, probe)
    disk.arm(work, 0)
    code, err = run_cli([argv[0], str(probe), *argv[2:]])
    writes = disk.disarm()
    assert code == 0, err
    report: dict[str, Any] = {"writes": writes, "tried": 0, "survived": 0, "failures": []}
    for k in range(1, writes + 1):
        case = work / f"p{k:03d}" / "data"
        shutil.copytree(base, case)
        disk.arm(case.parent, k)
        code, err = run_cli([argv[0], str(case), *argv[2:]])
        disk.disarm()
        problems = check_case(str(case), code, err, {})
        got = {**committed_objects(str(case)), **level_objects(str(case), levels)}
        changed = [key for key, v in want.items() if got.get(key) != v]
        if changed:
            problems.append(f"committed objects changed: {changed[:3]}")
        preprocess(PreprocessConfig(levels=levels, workers=1), case)
        from graspsrl.datasets.reader import open_dataset

        made = open_dataset(str(case)).levels
        checked = validate(str(case))
        if not checked["ok"] or set(made) != set(levels):
            problems.append(f"rerun: levels {made}, {checked['problems'][:3]}")
        tally(report, k, problems)
        shutil.rmtree(case.parent)
    return report


def checkpoint_cases(work: Path, disk: DiskFull) -> dict[str, Any]:
    """Every k over the writes of an RL checkpoint (learner, replay segments, state): the
    failed write raises and the previous checkpoint still loads whole, or (a fault only in
    the cleanup after the swap) the new one does."""
    import numpy as np
    import torch

    from graspsrl.core.files import recover_swap
    from graspsrl.rl.agent.learning import load_learner, make_learner
    from graspsrl.rl.agent.replay import Replay
    from graspsrl.rl.config import RLConfig
    from graspsrl.rl.loop.run_dir import write_checkpoint
    from graspsrl.rl.run import CHECKPOINT_DIR, REPLAY_DIR, STATE_FILE

    torch.manual_seed(0)
    learner = make_learner(RLConfig(algo="ddpg"), latent_dim=8)
    replay = Replay(32, latent_dim=8)
    rng = np.random.default_rng(0)

    def grow(n: int) -> None:
        for _ in range(n):
            z = rng.standard_normal(8).astype(np.float32)
            state, action = np.zeros(2, np.float32), np.zeros(6, np.float32)
            replay.add(z, state, action, 0.0, 1.0, z, state)

    def fingerprint(ckpt: Path) -> tuple[int, float, int]:
        state = json.loads((ckpt / STATE_FILE).read_text())
        loaded = load_learner(ckpt)
        total = float(sum(float(p.sum()) for p in loaded.state_dict()[0].values()))
        return int(state["step"]), round(total, 4), len(Replay.load_any(ckpt / REPLAY_DIR))

    base = work / "ckpt-base"
    base.mkdir()
    grow(10)
    write_checkpoint(base, learner, replay, {"step": 1, "generation": 0})
    before = fingerprint(base / CHECKPOINT_DIR)
    grow(10)
    with torch.no_grad():
        for p in learner.actor.parameters():
            p.add_(0.5)
    probe = work / "ckpt-probe"
    shutil.copytree(base, probe)
    disk.arm(probe, 0)
    write_checkpoint(probe, learner, replay, {"step": 2, "generation": 0})
    writes = disk.disarm()
    after = fingerprint(probe / CHECKPOINT_DIR)
    report: dict[str, Any] = {"writes": writes, "tried": 0, "survived": 0, "failures": []}
    for k in range(1, writes + 1):
        case = work / f"c{k:03d}"
        shutil.copytree(base, case)
        disk.arm(case, k)
        failed = ""
        try:
            write_checkpoint(case, learner, replay, {"step": 2, "generation": 0})
        except OSError as exc:
            failed = str(exc)
        disk.disarm()
        recover_swap(case / CHECKPOINT_DIR)  # what resuming does first
        try:
            got = fingerprint(case / CHECKPOINT_DIR)
        except Exception as exc:  # noqa: BLE001 - the failure this test looks for
            got = (-1, 0.0, 0)
            failed += f" / unloadable: {exc}"
        ok = got == before if failed else got == after
        tally(report, k, [] if ok else [failed or "no error", str(got)])
        shutil.rmtree(case)
    return report


if __name__ == "__main__":
    kind, work = sys.argv[1], Path(sys.argv[2])
    if kind == "local":
        print(json.dumps(local_cases(work)))
    elif kind == "checkpoint":
        print(json.dumps(checkpoint_cases(work, DiskFull())))
    elif kind == "preprocess":
        print(json.dumps(preprocess_cases(work, DiskFull())))
    elif kind == "serve":
        serve(sys.argv[2])
