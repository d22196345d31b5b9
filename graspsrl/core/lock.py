"""One writer at a time: an exclusive lock on what a command writes. Readers take none.

>>> with writer_lock("data/train", what="dataset") as lock:   # refused at once if held
...     spec = lock.fence                                     # handed to the workers
...     check_fence(spec)                                     # before each commit

**Where the lock lives.** Beside its target, as ``.NAME.lock`` in the same directory or
object-store prefix (``data/.train.lock``, ``s3://bucket/runs/.r1.lock``), so it exists
before the target does and an ``--overwrite`` of the target leaves it alone.

**Local paths**: ``fcntl.flock(LOCK_EX | LOCK_NB)`` on the lock file, which keeps a JSON
record of its holder (host, boot id, pid, the pid's start time, start time, command,
fencing token). The kernel drops a flock when its holder dies, however it dies, so a lock
left by a killed process is free: the next writer takes it, and because the record still
names a holder (a clean release clears it) it says that it took over a stale lock, and
whose. A clean release deletes the file while still holding the flock; a writer that
locked the deleted inode sees it is no longer the file at the path and starts over, so two
writers never hold two inodes. Local tokens are ``max(previous + 1, time_ns)``: unique
across clean releases, which leave no record.

**Object stores** (``s3://``): a *lease*, the same JSON record in the lock object,
created with a conditional write (``If-None-Match: *``), renewed every ``ttl/3`` seconds
by a heartbeat thread (``If-Match`` on the ETag it last wrote) and expiring ``ttl``
seconds after its last renewal (:data:`LEASE_TTL_S`). Another writer takes it over with a
conditional put on the old lease's ETag (``If-Match``), which only one contender can win,
when it has expired, when it was released, or at once when its holder is a process of this
host (same boot) that no longer runs. Expiry compares the holder's clock with the
contender's: clocks must agree to well within ``ttl``. A store that cannot do conditional
writes (``memory://``, ``gs://`` through fsspec, an S3 clone without them) gets one warning
line and no lock.

**Fencing.** Each acquisition carries a token above the previous holder's. A writer
that lost its lock (an orphaned Ray worker whose driver was killed, a worker still running
in the second before it notices its parent died) is refused at its next commit:
:func:`check_fence` reads the lock record and raises :class:`LockError` unless the token is
still its own. The check precedes the commit write; the window between the two is one
object write, the best an object store without multi-object transactions allows.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import logging
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

from graspsrl.errors import LockError

LEASE_TTL_S = 60.0
"""Seconds an object-store lease lives after its last renewal (renewed every third of it)."""
_log = logging.getLogger("graspsrl")
_HELD: dict[str, Lock] = {}  # lock location -> the lock this process holds (re-entrant)
_HELD_GUARD = threading.Lock()
F = TypeVar("F", bound=Callable[..., Any])


def lock_location(target: str | Path) -> str:
    """The lock file or object of ``target``: ``.NAME.lock`` beside it."""
    text = str(target)
    if text.startswith("file://"):
        text = text[len("file://") :]
    if "://" in text:
        scheme, _, rest = text.partition("://")
        rest = rest.rstrip("/")
        if "/" not in rest:  # a bucket root: the lock goes inside
            return f"{scheme}://{rest}/.graspsrl.lock"
        parent, _, name = rest.rpartition("/")
        return f"{scheme}://{parent}/.{name}.lock"
    p = Path(text).absolute()
    return str(p.with_name(f".{p.name}.lock"))


def _now_text() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def _pid_start(pid: int) -> str:
    """The start time of process ``pid`` in clock ticks since boot ("" when unknown/gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    return stat.rpartition(")")[2].split()[19]


def holder_gone(record: dict[str, Any]) -> bool:
    """Whether the holder named in ``record`` is a process of this host that no longer runs
    (same host name and boot id; its pid absent or started at another time)."""
    if record.get("host") != socket.gethostname():
        return False
    boot = record.get("boot") or ""
    if boot and boot != _boot_id():
        return True  # this host rebooted since: every process of then is gone
    try:
        pid = int(record.get("pid", 0))
    except (TypeError, ValueError):
        return False
    if pid <= 0:
        return False
    started = _pid_start(pid)
    return not started or (bool(record.get("pid_start")) and started != record["pid_start"])


def _ours(record: dict[str, Any]) -> bool:
    """Whether ``record`` names this very process (a lease it failed to release: the caller
    holds no lock of that location, or :func:`acquire` would not be asking)."""
    pid = os.getpid()
    return (
        record.get("host") == socket.gethostname()
        and record.get("pid") == pid
        and record.get("pid_start") == _pid_start(pid)
    )


def describe(record: dict[str, Any]) -> str:
    """``host H, pid P, since T`` (+ the command) of a lock record, for one-line messages."""
    text = (
        f"host {record.get('host', '?')}, pid {record.get('pid', '?')}, "
        f"since {record.get('started', '?')}"
    )
    if record.get("command"):
        text += f" ({record['command']})"
    return text


def _command() -> str:
    args = [Path(sys.argv[0]).name, *sys.argv[1:3]] if sys.argv and sys.argv[0] else []
    return " ".join(a for a in args if a)[:120]


def new_record(token: int, ttl: float | None) -> dict[str, Any]:
    """The holder record of this process with fencing ``token`` (``expires`` for leases)."""
    pid = os.getpid()
    record: dict[str, Any] = {
        "host": socket.gethostname(),
        "boot": _boot_id(),
        "pid": pid,
        "pid_start": _pid_start(pid),
        "started": _now_text(),
        "command": _command(),
        "token": token,
    }
    if ttl is not None:
        record["ttl"] = ttl
        record["expires"] = time.time() + ttl
    return record


def _parse(data: bytes) -> dict[str, Any]:
    try:
        value = json.loads(data) if data.strip() else {}
    except (ValueError, RecursionError):
        return {"garbled": True}
    return value if isinstance(value, dict) else {"garbled": True}


def _token(record: dict[str, Any]) -> int:
    try:
        return int(record.get("token", 0))
    except (TypeError, ValueError):
        return 0


@dataclass
class Lock:
    """A held writer lock. ``fence`` is the JSON-able spec :func:`check_fence` checks."""

    target: str
    location: str
    token: int
    kind: str  # "file", "lease" or "none" (a store without conditional writes)
    took_over: dict[str, Any] | None = None
    why: str = "is gone"  # what became of the holder taken over from
    depth: int = 1
    _fd: int | None = None
    _etag: str | None = None
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    lost: str | None = None

    @property
    def fence(self) -> dict[str, Any]:
        return {"kind": self.kind, "location": self.location, "token": self.token}


# -- local files -----------------------------------------------------------------------------


def _write_fd(fd: int, record: dict[str, Any]) -> None:
    data = (json.dumps(record) + "\n").encode()
    os.pwrite(fd, data, 0)
    os.ftruncate(fd, len(data))
    os.fsync(fd)


def _acquire_file(target: str, location: str) -> Lock:
    path = Path(location)
    if not path.parent.is_dir():
        raise LockError(f"cannot lock {target}: directory {path.parent} does not exist")
    import fcntl

    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LockError(f"cannot lock {target}: {exc.strerror} ({path})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            record = _parse(_read_fd(fd))
            os.close(fd)
            raise LockError(f"{target} is being written by {describe(record)}") from None
        # Still the file at ``path``? (a foreign tool may have replaced it meanwhile)
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    previous = _parse(_read_fd(fd))
    token = max(_token(previous) + 1, time.time_ns())  # unique even after a clean release
    lock = Lock(target, location, token, "file", _fd=fd)
    if previous.get("pid") is not None or previous.get("garbled"):
        lock.took_over = previous
    _write_fd(fd, new_record(lock.token, None))
    return lock


def _read_fd(fd: int) -> bytes:
    return os.pread(fd, 1 << 16, 0)


def _release_file(lock: Lock) -> None:
    """Delete the lock file, then drop the flock (a writer waiting on the deleted file sees
    it is no longer the one at the path and opens the new one: see :func:`_acquire_file`)."""
    assert lock._fd is not None
    try:
        os.unlink(lock.location)
    except FileNotFoundError:
        pass
    except OSError as exc:  # the flock still goes with the close; the record says "stale"
        _log.warning(
            "warning: could not release the lock on %s (%s): the next writer takes it over",
            lock.target,
            exc,
        )
    os.close(lock._fd)  # closing drops the flock
    lock._fd = None


def _read_file_record(location: str) -> dict[str, Any]:
    for _ in range(3):  # a holder rewriting its record in place: read again
        try:
            record = _parse(Path(location).read_bytes())
        except FileNotFoundError:
            return {}
        if not record.get("garbled"):
            return record
        time.sleep(0.01)
    return record


# -- object stores ---------------------------------------------------------------------------


class _NoConditional(Exception):
    """The store cannot do conditional writes."""


class _Conflict(Exception):
    """A conditional write lost (412 Precondition Failed / 409 conflict)."""


def _object_store(location: str) -> tuple[Any, str, str]:
    """``(s3fs filesystem, bucket, key)`` of an ``s3://`` lock object."""
    import fsspec

    from graspsrl.core.storage import storage_options

    fs, path = fsspec.core.url_to_fs(location, **storage_options(location))
    bucket, _, key = path.partition("/")
    return fs, bucket, key


def _error_code(exc: BaseException) -> tuple[str, int]:
    """(S3 error code, HTTP status) of a botocore/s3fs error, ("", 0) if none."""
    cause: Any = exc
    for _ in range(4):
        response = getattr(cause, "response", None)
        if isinstance(response, dict):
            err = response.get("Error", {})
            status = response.get("ResponseMetadata", {}).get("HTTPStatusCode", 0)
            return str(err.get("Code", "")), int(status or 0)
        cause = cause.__cause__ or cause.__context__
        if cause is None:
            break
    return "", 0


def _put(fs: Any, bucket: str, key: str, record: dict[str, Any], **cond: str) -> str:
    """Conditionally PUT ``record``; returns the new ETag."""
    body = (json.dumps(record) + "\n").encode()
    try:
        out = fs.call_s3("put_object", Bucket=bucket, Key=key, Body=body, **cond)
    except Exception as exc:  # noqa: BLE001 - classified below
        code, status = _error_code(exc)
        if status in (409, 412) or code in ("PreconditionFailed", "ConditionalRequestConflict"):
            raise _Conflict(code) from None
        if code in ("NotImplemented", "InvalidArgument") or status == 501:
            raise _NoConditional(code) from None
        if isinstance(exc, FileNotFoundError) and "IfMatch" in cond:
            raise _Conflict("NoSuchKey") from None  # the lease vanished: someone else's now
        raise
    return str(out.get("ETag", ""))


def _get(fs: Any, bucket: str, key: str) -> tuple[dict[str, Any], str] | None:
    """``(record, ETag)`` of the lock object, None when there is none (one GET)."""
    from fsspec.asyn import sync

    async def get() -> tuple[bytes, str]:
        out = await fs._call_s3("get_object", Bucket=bucket, Key=key)
        return await out["Body"].read(), str(out.get("ETag", ""))

    try:
        data, etag = sync(fs.loop, get)
    except FileNotFoundError:
        return None
    except Exception as exc:  # noqa: BLE001
        code, status = _error_code(exc)
        if code == "NoSuchKey" or status == 404:
            return None
        raise
    return _parse(data[: 1 << 16]), etag


def _acquire_lease(target: str, location: str, ttl: float) -> Lock:
    fs, bucket, key = _object_store(location)
    try:
        etag = _put(fs, bucket, key, new_record(1, ttl), IfNoneMatch="*")
        lock = Lock(target, location, 1, "lease", _etag=etag)
    except _Conflict:
        lock = _take_over(fs, bucket, key, target, location, ttl)
    _start_heartbeat(lock, fs, bucket, key, ttl)
    return lock


def _take_over(fs: Any, bucket: str, key: str, target: str, location: str, ttl: float) -> Lock:
    got = _get(fs, bucket, key)
    if got is None:  # released and deleted by a foreign tool meanwhile: one more try
        etag = _put(fs, bucket, key, new_record(1, ttl), IfNoneMatch="*")
        return Lock(target, location, 1, "lease", _etag=etag)
    previous, old_etag = got
    released = previous.get("pid") is None and not previous.get("garbled")
    try:
        expired = float(previous.get("expires", 0)) < time.time()
    except (TypeError, ValueError):
        expired = True
    if not (released or expired or holder_gone(previous) or _ours(previous)):
        until = time.strftime("%H:%M:%SZ", time.gmtime(float(previous.get("expires", 0))))
        raise LockError(
            f"{target} is being written by {describe(previous)}; its lease runs to {until} "
            "unless renewed"
        )
    token = _token(previous) + 1
    try:
        etag = _put(fs, bucket, key, new_record(token, ttl), IfMatch=old_etag)
    except _Conflict:
        raise LockError(f"{target}: another writer took the lock at the same moment") from None
    why = "is gone" if holder_gone(previous) or _ours(previous) else "let its lease lapse"
    return Lock(
        target,
        location,
        token,
        "lease",
        _etag=etag,
        took_over=None if released else previous,
        why=why,
    )


def _start_heartbeat(lock: Lock, fs: Any, bucket: str, key: str, ttl: float) -> None:
    def beat() -> None:
        while not lock._stop.wait(ttl / 3):
            record = new_record(lock.token, ttl)
            try:
                assert lock._etag is not None
                lock._etag = _put(fs, bucket, key, record, IfMatch=lock._etag)
            except _Conflict:
                lock.lost = "another writer took it over"
                _log.warning("lost the lock on %s: another writer took it over", lock.target)
                return
            except Exception as exc:  # noqa: BLE001 - a failed renewal is retried next beat
                lock.lost = None
                _log.debug("lease renewal of %s failed: %s", lock.target, exc)

    lock._thread = threading.Thread(target=beat, name="graspsrl-lease", daemon=True)
    lock._thread.start()


def _release_lease(lock: Lock) -> None:
    lock._stop.set()
    if lock._thread is not None:
        lock._thread.join(timeout=5)
    if lock.lost or lock._etag is None:
        return
    fs, bucket, key = _object_store(lock.location)
    try:
        _put(fs, bucket, key, {"token": lock.token, "released": _now_text()}, IfMatch=lock._etag)
    except Exception as exc:  # noqa: BLE001 - the work is done; the lease only lingers
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _log.warning(
            "warning: could not release the lock on %s (%s): the next writer takes it over "
            "once it lapses (this host: at once)",
            lock.target,
            first,
        )


# -- the interface ---------------------------------------------------------------------------


def acquire(target: str | Path, *, ttl: float = LEASE_TTL_S) -> Lock:
    """Take the writer lock of ``target`` now, or raise :class:`LockError` naming its holder.

    Re-entrant within a process: a nested acquisition of a held lock shares it.
    """
    location = lock_location(target)
    text = str(target)
    with _HELD_GUARD:
        held = _HELD.get(location)
        if held is not None:
            held.depth += 1
            return held
        if "://" not in text or text.startswith("file://"):
            lock = _acquire_file(text, location)
        elif text.startswith(("s3://", "s3a://")):
            try:
                lock = _acquire_lease(text, location, ttl)
            except _NoConditional:
                lock = _no_lock(text, location, "its S3 endpoint refuses conditional writes")
        else:
            scheme = text.partition("://")[0]
            lock = _no_lock(text, location, f"{scheme}:// stores cannot do conditional writes")
        _HELD[location] = lock
    if lock.took_over is not None:
        _log.warning(
            "took over the stale lock on %s: its holder (%s) %s",
            text,
            describe(lock.took_over),
            lock.why,
        )
    return lock


def _no_lock(target: str, location: str, why: str) -> Lock:
    _log.warning("warning: %s is written without a lock: %s", target, why)
    return Lock(target, location, 0, "none")


def release(lock: Lock) -> None:
    """Release ``lock`` (the outermost release of a re-entrant lock frees it)."""
    with _HELD_GUARD:
        lock.depth -= 1
        if lock.depth > 0:
            return
        _HELD.pop(lock.location, None)
    if lock.kind == "file":
        _release_file(lock)
    elif lock.kind == "lease":
        _release_lease(lock)


@contextlib.contextmanager
def writer_lock(target: str | Path, *, ttl: float = LEASE_TTL_S) -> Iterator[Lock]:
    """Hold the writer lock of ``target`` for the ``with`` block (see the module doc)."""
    lock = acquire(target, ttl=ttl)
    try:
        yield lock
    finally:
        release(lock)


def read_record(location: str) -> dict[str, Any]:
    """The lock record at ``location`` (``{}`` when there is none)."""
    if "://" not in location:
        return _read_file_record(location)
    fs, bucket, key = _object_store(location)
    got = _get(fs, bucket, key)
    return {} if got is None else got[0]


def check_fence(fence: dict[str, Any] | None) -> None:
    """Raise :class:`LockError` unless the lock of ``fence`` still carries its token.

    ``fence`` is :attr:`Lock.fence` (None or kind ``"none"``: nothing to check).
    """
    if not fence or fence.get("kind") in (None, "none"):
        return
    held = _HELD.get(str(fence["location"]))
    if held is not None and held.token == fence["token"] and held.lost:
        raise LockError(f"lost the lock on {held.target}: {held.lost}; not committing")
    record = read_record(str(fence["location"]))
    if _token(record) != int(fence["token"]) or record.get("pid") is None:
        who = describe(record) if record.get("pid") is not None else "nobody (released)"
        raise LockError(
            f"this writer's lock (token {fence['token']}) was taken over: now held by {who}, "
            f"token {_token(record)}; not committing"
        )


def writer_locked(target: str | Callable[[dict[str, Any]], Any]) -> Callable[[F], F]:
    """Decorate a library function that writes: it runs holding the writer lock of its
    argument named ``target`` (or of ``target(arguments)`` for a callable), so a Python
    caller is refused like the CLI. A dataset object stands for its ``url``.
    """

    def decorate(func: F) -> F:
        signature = inspect.signature(func)

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            value = target(bound.arguments) if callable(target) else bound.arguments[target]
            if not isinstance(value, str | Path):
                value = getattr(value, "url", None) or getattr(value, "path", None)
            if value is None:  # an in-memory source: nothing on disk to lock
                return func(*args, **kwargs)
            with writer_lock(str(value)):
                return func(*args, **kwargs)

        return cast(F, wrapper)

    return decorate
