"""Safetensors checkpoints with optimizer state, in one key scheme for every stage.

An optimizer's state is split in two: its tensors (Adam's moments) go into the safetensors
file under ``"<prefix>/<param index>/<slot>"`` (e.g. ``optim/3/exp_avg``,
``critic_opt/0/exp_avg_sq``), and its JSON-able rest (``step`` counters kept as numbers,
the param groups) into the checkpoint's JSON metadata as
``{"param_groups": [...], "scalars": {"<param index>": {slot: value}}}``.
Tensors keep their saved dtype on load. No pickle anywhere.

A checkpoint of several files is staged in ``NAME.tmp/`` and made current by
:func:`commit_dir`: every staged file and the folder are flushed to disk first, then the
folder is swapped in whole (:func:`graspsrl.core.files.swap_dir`) and the parent flushed, so
a kill, a full disk or a power cut at any instant leaves the previous checkpoint loadable
(a swap killed between its renames leaves ``NAME.old``, which
:func:`graspsrl.core.files.recover_swap` puts back).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file
from torch import Tensor

from graspsrl.core.files import swap_dir, tmp_path


def optimizer_state(
    optimizer: torch.optim.Optimizer, prefix: str
) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """``(tensors, meta)`` of ``optimizer``: tensors keyed ``prefix/pid/slot``, JSON meta."""
    state = optimizer.state_dict()
    tensors: dict[str, Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, entry in state["state"].items():
        for slot, value in entry.items():
            if isinstance(value, Tensor):
                tensors[f"{prefix}/{pid}/{slot}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[slot] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def load_optimizer_state(
    optimizer: torch.optim.Optimizer,
    tensors: Mapping[str, Tensor],
    meta: Mapping[str, Any],
    prefix: str,
) -> None:
    """Restore what :func:`optimizer_state` wrote under ``prefix``."""
    state: dict[int, dict[str, Any]] = {}
    head = f"{prefix}/"
    for key, value in tensors.items():
        if key.startswith(head):
            pid, slot = key[len(head) :].split("/", 1)
            state.setdefault(int(pid), {})[slot] = value
    for pid, entry in meta["scalars"].items():
        state.setdefault(int(pid), {}).update(entry)
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def save_safetensors_atomic(
    path: str | Path, tensors: dict[str, Tensor], metadata: dict[str, str] | None = None
) -> None:
    """Write ``tensors`` (and string ``metadata``) to ``path`` through ``path.tmp``."""
    p = Path(path)
    tmp = tmp_path(p)
    save_file(tensors, str(tmp), metadata=metadata)
    os.replace(tmp, p)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def commit_dir(tmp: Path, final: Path) -> None:
    """Make the staged checkpoint folder ``tmp`` the current ``final`` (see module doc)."""
    for top, _dirs, files in os.walk(tmp):
        for name in files:
            _fsync(Path(top) / name)
        _fsync(Path(top))
    swap_dir(tmp, final)
    _fsync(final.parent)
