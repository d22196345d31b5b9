"""Atomic files: a write lands whole or not at all (``*.tmp`` then ``os.replace``).

- :func:`write_text_atomic` / :func:`write_json_atomic`: one file.
- :func:`swap_dir` / :func:`recover_swap`: a directory written as ``NAME.tmp/`` replaces
  ``NAME/`` whole (the previous one is kept as ``NAME.old/`` during the swap, so a kill at
  any instant leaves one complete directory, which :func:`recover_swap` puts back).
- :func:`trim_jsonl`: drop the rows of a metrics log written after a resumed checkpoint;
- :func:`read_run_json`: a run directory's ``config.json``, checked for its format.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from graspsrl.errors import ArtifactError


def tmp_path(path: Path) -> Path:
    """Where :func:`write_text_atomic` stages ``path`` (``NAME.tmp`` beside it)."""
    return path.with_name(path.name + ".tmp")


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``path.tmp`` and one ``os.replace``."""
    p = Path(path)
    tmp = tmp_path(p)
    tmp.write_text(text)
    os.replace(tmp, p)


def write_json_atomic(path: str | Path, data: Any, *, sort_keys: bool = False) -> None:
    """``data`` as indented JSON (trailing newline), written atomically."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=sort_keys) + "\n")


def swap_dir(tmp: Path, final: Path) -> None:
    """Replace directory ``final`` by the complete directory ``tmp`` (see module doc)."""
    old = final.with_name(final.name + ".old")
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        final.replace(old)
    tmp.replace(final)
    shutil.rmtree(old, ignore_errors=True)


def recover_swap(final: Path) -> None:
    """Put ``final.old`` back if a :func:`swap_dir` was killed between its two renames."""
    old = final.with_name(final.name + ".old")
    if not final.exists() and old.exists():
        old.replace(final)


def trim_jsonl(path: Path, step: int) -> None:
    """Keep the rows of JSON-lines ``path`` whose ``"step"`` is ≤ ``step`` (atomically).

    A resumed run logs again what came after its checkpoint; rows without a step count as 0.
    """
    if not path.is_file():
        return
    rows = [line for line in path.read_text().splitlines() if line.strip()]
    kept = [line for line in rows if json.loads(line).get("step", 0) <= step]
    write_text_atomic(path, "".join(f"{line}\n" for line in kept))


def read_run_json(
    run: str | Path, name: str, fmt: str | tuple[str, ...], kind: str
) -> dict[str, Any]:
    """``RUN/name`` of a ``kind`` run (e.g. ``"RL"``) whose ``"format"`` is ``fmt`` (or one of
    them: the current format first, then older ones still read).

    Missing, unreadable or foreign: an :class:`~graspsrl.errors.ArtifactError` in one line.
    """
    path = Path(run) / name
    if not path.is_file():
        raise ArtifactError(f"not an {kind} run (no {name}): {run}")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"unreadable {path}: {exc.msg}") from None
    formats = (fmt,) if isinstance(fmt, str) else fmt
    if not isinstance(meta, dict) or meta.get("format") not in formats:
        raise ArtifactError(f"{path} is not a graspsrl {kind} run config ({formats[0]})")
    return meta
