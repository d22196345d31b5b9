"""Where an SRL run is read from: a run directory, a packed run (``RUN.zip``) or a pushed one
(``hf://USER/NAME[@REVISION]``), always as a directory for the duration
(:func:`run_directory`). The formats are drawn in :mod:`graspsrl.srl.share`; this module
imports no other part of ``srl``, so the checkpoint reader can use it.
"""

from __future__ import annotations

import re
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from graspsrl.errors import ArtifactError, one_line

HF_PREFIX = "hf://"
CARD = "README.md"
MEMBERS = ("config.json", "checkpoint.safetensors", CARD)
"""The files of a packed or pushed run, in this order."""
REPO_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


def _unpack(pack: Path, into: Path) -> Path:
    """Extract a packed run's members (nothing else, no paths) into ``into``."""
    try:
        with zipfile.ZipFile(pack) as z:
            names = set(z.namelist())
            missing = [m for m in MEMBERS[:2] if m not in names]
            if missing or names - set(MEMBERS):
                raise ArtifactError(
                    f"{pack} is not a packed SRL run (expected {', '.join(MEMBERS)})"
                )
            for name in names:
                (into / name).write_bytes(z.read(name))
    except zipfile.BadZipFile:
        raise ArtifactError(f"{pack} is not a packed SRL run (not a zip)") from None
    return into


def _download(ref: str) -> Path:
    """The local snapshot folder of ``hf://USER/NAME[@REVISION]``."""
    repo_id, _, revision = ref[len(HF_PREFIX) :].partition("@")
    if not REPO_ID.match(repo_id):
        raise ArtifactError(f"expected hf://user/name[@revision], got {ref!r}")
    try:
        from huggingface_hub import snapshot_download

        path = snapshot_download(
            repo_id, repo_type="model", revision=revision or None,
            allow_patterns=list(MEMBERS[:2]),
        )  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - offline and not cached, 404, auth: one line
        raise ArtifactError(f"cannot fetch {ref}: {one_line(exc)}") from None
    return Path(path)


@contextmanager
def run_directory(ref: str | Path) -> Iterator[Path]:
    """A run directory for ``ref``: the run itself, a packed run's members in a temporary
    folder, or the downloaded snapshot of ``hf://USER/NAME[@REVISION]``."""
    text = str(ref)
    if text.startswith(HF_PREFIX):
        yield _download(text)
        return
    path = Path(text)
    if path.is_file() and path.suffix == ".zip":
        with tempfile.TemporaryDirectory(prefix="graspsrl-run-") as tmp:
            yield _unpack(path, Path(tmp))
        return
    yield path
