"""Encoders people can share: a run packed as one zip, pushed to a Hugging Face model repo,
and loaded back by :func:`graspsrl.srl.load_encoder` from either.

A *packed run* (``graspsrl srl pack RUN OUT.zip``) is an uncompressed zip of exactly::

    config.json               the run's config (model, level, network, dataset it saw, split)
    checkpoint.safetensors    the weights only ("model/<name>"; no optimizer state)
    README.md                 a model card (Hub metadata: library graspsrl, tags, the level)

A pushed run (``graspsrl srl push RUN --repo-id USER/NAME``) is the same three files at the
root of a *model* repository; ``load_encoder("hf://USER/NAME")`` (``@REVISION`` optional)
downloads them with ``huggingface_hub.snapshot_download`` (the local hub cache first, and
only it with ``HF_HUB_OFFLINE=1``). Loading reads safetensors and JSON only, never pickle.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from graspsrl.errors import ArtifactError, GraspSRLError, one_line
from graspsrl.srl.sources import CARD, REPO_ID

_EPOCH = (1980, 1, 1, 0, 0, 0)


@dataclass
class EncoderPushPlan:
    repo_id: str
    files: list[tuple[str, int]]  # (path in repo, bytes)
    uploaded: bool = False
    url: str | None = None


def model_card(run: str | Path) -> str:
    """The Hub model card of an SRL run (YAML front matter + how to load it)."""
    from graspsrl.srl.checkpoint import read_run_info

    info = read_run_info(run)
    cfg = info.config
    dataset = info.dataset
    return (
        "---\n"
        "library_name: graspsrl\n"
        f"tags: [graspsrl, robotics, state-representation-learning, {cfg.model}, {cfg.level}]\n"
        "---\n\n"
        f"# graspsrl SRL encoder: {cfg.model} on {cfg.level}\n\n"
        f"A frozen encoder (`{cfg.network}` network, {info.in_channels} input channels of "
        f"128x128 uint8) mapping a level-{cfg.level[1:]} image to a 256-d latent mean, trained "
        f"{cfg.steps} steps on graspsrl dataset `{dataset.get('id', '?')}` "
        f"({dataset.get('num_episodes', '?')} episodes).\n\n"
        "```python\n"
        "from graspsrl.srl import load_encoder\n"
        'encoder = load_encoder("hf://USER/NAME")   # (B, C, 128, 128) uint8 -> (B, 256)\n'
        "```\n\n"
        "Files: `config.json` (the run's resolved config), `checkpoint.safetensors` "
        "(weights only).\n"
    )


def _weights_only(run: Path, into: Path) -> Path:
    """The run's checkpoint without its optimizer state (the same weights, bit for bit)."""
    import torch  # noqa: F401 - safetensors.torch needs it

    from graspsrl.core.checkpoint import save_safetensors_atomic
    from graspsrl.srl.checkpoint import CHECKPOINT_FILE, CKPT_FORMAT, read_checkpoint

    tensors, meta = read_checkpoint(run / CHECKPOINT_FILE)
    weights = {k: v for k, v in tensors.items() if k.startswith("model/")}
    out = into / CHECKPOINT_FILE
    doc = {"step": int(meta["step"]), "optimizer": None}
    save_safetensors_atomic(out, weights, {"format": CKPT_FORMAT, "meta": json.dumps(doc)})
    return out


def _stage(run: str | Path, into: Path) -> list[Path]:
    """Write the three files of a shared run into ``into``; returns them in MEMBERS order."""
    from graspsrl.srl.checkpoint import CONFIG_FILE, read_run_info

    src = Path(run)
    read_run_info(src)  # a run we can read (one-line ArtifactError otherwise)
    shutil.copyfile(src / CONFIG_FILE, into / CONFIG_FILE)
    ckpt = _weights_only(src, into)
    (into / CARD).write_text(model_card(src))
    return [into / CONFIG_FILE, ckpt, into / CARD]


def pack_run(run: str | Path, out: str | Path, *, overwrite: bool = False) -> Path:
    """Write SRL run ``run`` as the packed run ``out`` (a ``.zip``; see the module doc)."""
    target = Path(out)
    if target.suffix != ".zip":
        raise ArtifactError(f"a packed run is a .zip, got {target}")
    if target.exists() and not overwrite:
        raise ArtifactError(f"{target} already exists (pass --overwrite to replace it)")
    if not target.parent.is_dir():
        raise ArtifactError(f"directory does not exist: {target.parent}")
    with tempfile.TemporaryDirectory(prefix="graspsrl-pack-run-") as tmp:
        files = _stage(run, Path(tmp))
        partial = target.with_name(f".{target.name}.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_STORED) as z:
            for f in files:
                z.writestr(zipfile.ZipInfo(f.name, _EPOCH), f.read_bytes())
        partial.replace(target)
    return target


def push_run(
    run: str | Path,
    repo_id: str,
    *,
    dry_run: bool = False,
    private: bool = False,
    token: str | None = None,
) -> EncoderPushPlan:
    """Upload SRL run ``run`` (weights only, config, card) to model repo ``repo_id``."""
    if not REPO_ID.match(repo_id):
        raise ArtifactError(f"--repo-id must look like user/name, got {repo_id!r}")
    with tempfile.TemporaryDirectory(prefix="graspsrl-push-run-") as tmp:
        files = _stage(run, Path(tmp))
        plan = EncoderPushPlan(repo_id, [(f.name, f.stat().st_size) for f in files])
        if dry_run:
            return plan
        try:
            from huggingface_hub import HfApi

            api = HfApi(token=token)
            api.create_repo(repo_id, repo_type="model", exist_ok=True, private=private)
            info = api.upload_folder(
                folder_path=tmp, repo_id=repo_id, repo_type="model",
                commit_message="graspsrl srl push",
            )  # fmt: skip
        except GraspSRLError:
            raise
        except Exception as exc:  # noqa: BLE001 - offline, auth, quota: one line
            raise ArtifactError(f"push to {repo_id} failed: {one_line(exc)}") from None
    plan.uploaded, plan.url = True, str(info)
    return plan
