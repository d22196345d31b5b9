"""One-file packs: a dataset directory as one uncompressed zip that Zarr's zip store reads
in place (``open_dataset("OUT.zip")``), with its sha256 beside it (``OUT.zip.sha256``, in
``sha256sum`` format: ``sha256sum -c OUT.zip.sha256`` checks it).

Members are stored, not deflated (every chunk is already blosc-compressed), in sorted
order with a fixed timestamp, so the same dataset packs to the same bytes and hash. The
pack holds the card (``README.md``, ``sheet.png``); the card cannot hold the pack's hash.
A pack also answers hubs' limits on files per folder.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from graspsrl.core.lock import writer_locked
from graspsrl.datasets.writer import is_dataset
from graspsrl.errors import DatasetError

_EPOCH = (1980, 1, 1, 0, 0, 0)  # zip's earliest date: reproducible packs


@dataclass
class PackResult:
    out: Path
    sha256: str
    files: int
    bytes: int
    source_bytes: int
    seconds: float


def sha256_file(path: Path, block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def _members(src: Path) -> list[Path]:
    """Files of the store, sorted; temp files of atomic writes (``.name.tmp…``) left out."""
    out = []
    for dirpath, dirnames, filenames in os.walk(src):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in sorted(filenames):
            if not name.startswith("."):
                out.append(Path(dirpath) / name)
    return sorted(out, key=lambda p: p.relative_to(src).as_posix())


def pack(
    src: str | Path,
    out: str | Path,
    *,
    overwrite: bool = False,
    on_file: Callable[[int, int], None] | None = None,
) -> PackResult:
    """Write local dataset ``src`` as the zip ``out`` (and ``out.sha256``); ``on_file(done,
    total)`` after each member written."""
    from graspsrl.datasets.reader import open_dataset

    source, target = Path(src), Path(out)
    if "://" in str(src) or not source.is_dir():
        raise DatasetError(f"pack needs a local dataset directory, got {src}")
    if not is_dataset(source):
        raise DatasetError(f"{source} is not a graspsrl dataset (no graspsrl zarr.json)")
    open_dataset(source)  # refuses a foreign format before anything is written
    if target.suffix != ".zip":
        raise DatasetError(f"{target}: a pack's name must end in .zip")
    if target.exists() and not overwrite:
        raise DatasetError(f"{target} already exists (pass --overwrite to replace it)")
    if not target.parent.is_dir():
        raise DatasetError(f"directory does not exist: {target.parent}")
    t0 = time.perf_counter()
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    files = source_bytes = 0
    members = _members(source)
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as z:
        for f in members:
            info = zipfile.ZipInfo(f.relative_to(source).as_posix(), date_time=_EPOCH)
            info.external_attr = 0o644 << 16
            with open(f, "rb") as fh, z.open(info, "w", force_zip64=True) as dst:
                shutil.copyfileobj(fh, dst, 1 << 20)
            files += 1
            source_bytes += f.stat().st_size
            if on_file is not None:
                on_file(files, len(members))
    digest = sha256_file(tmp)
    os.replace(tmp, target)
    sidecar = target.with_name(target.name + ".sha256")
    sidecar.write_text(f"{digest}  {target.name}\n")
    return PackResult(
        target, digest, files, target.stat().st_size, source_bytes, time.perf_counter() - t0
    )


def read_sidecar(pack_path: Path) -> str | None:
    """The hash recorded in ``PACK.sha256``, None when there is no such file."""
    side = pack_path.with_name(pack_path.name + ".sha256")
    if not side.is_file():
        return None
    text = side.read_text().split()
    if not text or len(text[0]) != 64:
        raise DatasetError(f"{side} is not a sha256 file")
    return text[0].lower()


def verify(pack_path: str | Path) -> str:
    """Check ``PACK`` against ``PACK.sha256``; returns the hash (error when they differ or
    the sidecar is missing)."""
    p = Path(pack_path)
    if not p.is_file():
        raise DatasetError(f"pack not found: {p}")
    want = read_sidecar(p)
    if want is None:
        raise DatasetError(f"{p.name}.sha256 is missing beside {p}")
    got = sha256_file(p)
    if got != want:
        raise DatasetError(f"{p} does not match {p.name}.sha256 ({got[:12]}… != {want[:12]}…)")
    return got


@writer_locked("out")
def unpack(
    pack_path: str | Path, out: str | Path, *, on_file: Callable[[int, int], None] | None = None
) -> Path:
    """Extract ``PACK`` into the new directory ``out`` (checked against ``PACK.sha256`` when
    that file is beside it); the result opens like any dataset. ``on_file(done, total)``
    after each member extracted."""
    from graspsrl.datasets.reader import open_dataset

    p, target = Path(pack_path), Path(out)
    if not p.is_file():
        raise DatasetError(f"pack not found: {p}")
    if target.exists():
        raise DatasetError(f"{target} already exists (choose a new directory)")
    if read_sidecar(p) is not None:
        verify(p)
    try:
        z = zipfile.ZipFile(p)
    except zipfile.BadZipFile:
        raise DatasetError(f"{p} is not a zip file") from None
    tmp = target.with_name(f".{target.name}.unpacking-{os.getpid()}")
    with z:
        names = z.namelist()
        if "zarr.json" not in names:
            raise DatasetError(f"{p} is not a graspsrl pack (no zarr.json at its root)")
        from graspsrl.datasets.safety import check_pack_members

        check_pack_members(str(p), z.infolist())  # before anything is extracted
        for i, name in enumerate(names):
            z.extract(name, tmp)
            if on_file is not None:
                on_file(i + 1, len(names))
    os.replace(tmp, target)
    open_dataset(target)
    return target
