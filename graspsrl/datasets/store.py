"""Where a dataset lives: a local directory or an fsspec URL (``s3://``, ``gs://``, ``https://``).

One place turns a dataset location into a Zarr store or an fsspec filesystem, so every
stage (collect, preprocess, inspect, validate, srl, export) takes the same URLs.

**Endpoint and credentials** come, in this order, from:

1. ``--storage-options '{"endpoint_url": "...", "key": "...", "secret": "..."}'`` on the
   command line, which the CLI hands to :func:`set_storage_options` (kept in the process
   environment as ``GRASPSRL_STORAGE_OPTIONS`` so spawned workers see it too);
2. the standard AWS environment variables, read by s3fs/botocore themselves
   (``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``,
   ``AWS_DEFAULT_REGION``), and ``AWS_ENDPOINT_URL_S3`` / ``AWS_ENDPOINT_URL`` for an
   S3-compatible endpoint (MinIO, Ceph, moto), passed on as s3fs's ``endpoint_url``.

Neither is ever written into a dataset, a run or a log line: a dataset records its URL's
scheme and path, and error messages name the URL, never the options.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from graspsrl.core.storage import ENV_OPTIONS, storage_options  # noqa: F401 - re-exported
from graspsrl.errors import DatasetError


def is_url(location: str | Path) -> bool:
    """True for ``scheme://…`` locations other than ``file://`` (local directories)."""
    text = str(location)
    return "://" in text and not text.startswith("file://")


def local_path(location: str | Path) -> Path:
    """The local directory of a non-URL location (``file://`` stripped)."""
    text = str(location)
    return Path(text[len("file://") :] if text.startswith("file://") else text)


def set_storage_options(text: str | None) -> None:
    """Parse ``--storage-options`` JSON and make it this process tree's default.

    Raises a one-line :class:`DatasetError` for text that is not a JSON object (the text
    itself is not echoed: it may hold a secret).
    """
    if text is None or not text.strip():
        return
    try:
        value = json.loads(text)
    except ValueError:
        raise DatasetError("--storage-options must be a JSON object (it did not parse)") from None
    if not isinstance(value, dict):
        raise DatasetError("--storage-options must be a JSON object, e.g. '{\"anon\": true}'")
    os.environ[ENV_OPTIONS] = json.dumps(value)


def filesystem(url: str) -> tuple[Any, str]:
    """``(fsspec filesystem, root path inside it)`` of a URL, with :func:`storage_options`."""
    import fsspec

    try:
        return fsspec.core.url_to_fs(url, **storage_options(url))
    except ImportError as exc:
        raise DatasetError(f"cannot open {url}: {exc}") from None
    except ValueError as exc:
        raise DatasetError(f"cannot open {url}: {exc}") from None


def open_store(location: str | Path, *, read_only: bool = False) -> Any:
    """A Zarr v3 store at ``location``: ``LocalStore`` for a directory, else ``FsspecStore``."""
    import zarr

    if not is_url(location):
        return zarr.storage.LocalStore(str(local_path(location)), read_only=read_only)
    url = str(location)
    try:
        return zarr.storage.FsspecStore.from_url(
            url, storage_options=storage_options(url) or None, read_only=read_only
        )
    except Exception as exc:  # noqa: BLE001 - any fsspec failure is one line
        raise DatasetError(f"cannot open {url}: {type(exc).__name__}: {exc}") from None


def exists(location: str | Path, key: str = "") -> bool:
    """Whether ``location/key`` exists (a file or a directory/prefix)."""
    if not is_url(location):
        p = local_path(location)
        return (p / key).exists() if key else p.exists()
    fs, root = filesystem(str(location))
    path = f"{root.rstrip('/')}/{key}" if key else root
    try:
        return bool(fs.exists(path)) or (not key and bool(fs.ls(path, detail=False)))
    except FileNotFoundError:
        return False
    except Exception as exc:  # noqa: BLE001 - unreachable store: one line
        raise DatasetError(f"cannot reach {location}: {type(exc).__name__}: {exc}") from None


def object_size(location: str | Path, key: str) -> int:
    """Bytes of the object ``location/key``, 0 when it does not exist."""
    if not is_url(location):
        f = local_path(location) / key
        return f.stat().st_size if f.is_file() else 0
    fs, root = filesystem(str(location))
    try:
        return int(fs.size(f"{root.rstrip('/')}/{key}"))
    except FileNotFoundError:
        return 0


def write_bytes(location: str | Path, key: str, data: bytes) -> None:
    """Write one object. Local: beside, then renamed in; object store: one PUT (atomic)."""
    if not is_url(location):
        path = local_path(location) / key
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)
        return
    fs, root = filesystem(str(location))
    fs.pipe_file(f"{root.rstrip('/')}/{key}", data)


def remove(location: str | Path, key: str) -> None:
    """Delete the object ``location/key`` if present."""
    if not is_url(location):
        (local_path(location) / key).unlink(missing_ok=True)
        return
    fs, root = filesystem(str(location))
    with contextlib.suppress(FileNotFoundError):
        fs.rm_file(f"{root.rstrip('/')}/{key}")


def remove_tree(location: str | Path) -> None:
    """Delete everything under ``location`` (``--overwrite`` of a dataset)."""
    import shutil

    if not is_url(location):
        shutil.rmtree(local_path(location))
        return
    fs, root = filesystem(str(location))
    with contextlib.suppress(FileNotFoundError):
        fs.rm(root, recursive=True)
