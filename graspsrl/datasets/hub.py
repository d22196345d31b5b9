"""``push(data, repo_id)``: upload a dataset, or its one-file pack, to a Hugging Face dataset
repository with ``huggingface_hub``'s ``upload_folder`` / ``upload_file``.

- The store as is (default): the directory's files at the repository root, so the card
  (``README.md``) is the repository's card and the dataset opens in place through fsspec:
  ``open_dataset("hf://datasets/USER/NAME")`` (huggingface_hub's ``HfFileSystem``; no
  directory listing is needed, the root's shard manifest names the shards).
- ``pack=True`` (or a ``.zip`` given as ``data``): ``NAME.zip`` and ``NAME.zip.sha256``,
  with the card and its sheet beside them at the root (the card cannot hold the pack's
  hash, the sidecar does). One file per dataset: the answer to hubs' files-per-folder
  limits. Download it (``hf_hub_download``) and ``open_dataset("NAME.zip")``.

- ``fmt="lerobot"``: the dataset exported by :func:`graspsrl.datasets.export_lerobot.export_lerobot`
  (lossless: PNG images, the mask, the target and the truth) into a temporary folder, then
  pushed the LeRobot way (``LeRobotDataset.push_to_hub``: the folder without its
  ``images/`` staging, lerobot's dataset card, the ``v3.0`` codebase tag), so the Hub's
  dataset viewer and ``LeRobotDataset(repo_id)`` open it.

``dry_run=True`` lists what would be uploaded and touches no network.

:func:`pull` is the way back: ``snapshot_download`` of a pushed store (or pack) into a local
dataset directory, checked by opening it. ``HF_HUB_OFFLINE=1`` pulls from the local hub
cache only.
"""

from __future__ import annotations

import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from graspsrl.datasets import schema
from graspsrl.errors import DatasetError, GraspSRLError, one_line

_REPO_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")
FORMATS = ("zarr", "lerobot")
"""What ``push --format`` uploads: the graspsrl store itself, or a LeRobot export of it."""


@dataclass
class PushPlan:
    repo_id: str
    files: list[tuple[str, int]]  # (path in repo, bytes)
    mode: str  # "folder" or "pack"
    uploaded: bool = False
    url: str | None = None

    @property
    def bytes(self) -> int:
        return sum(n for _, n in self.files)


def _folder_files(src: Path) -> list[tuple[str, int]]:
    from graspsrl.datasets.pack import _members

    return [(f.relative_to(src).as_posix(), f.stat().st_size) for f in _members(src)]


def _card_from_pack(zpath: Path, into: Path) -> list[Path]:
    out = []
    with zipfile.ZipFile(zpath) as z:
        for name in (schema.CARD, schema.SHEET):
            if name in z.namelist():
                (into / name).write_bytes(z.read(name))
                out.append(into / name)
    return out


def push(
    data: str | Path,
    repo_id: str,
    *,
    pack: bool = False,
    dry_run: bool = False,
    private: bool = False,
    token: str | None = None,
    fmt: str = "zarr",
) -> PushPlan:
    """Upload local dataset (or pack) ``data`` to dataset repo ``repo_id`` (see module doc)."""
    from graspsrl.datasets.reader import open_dataset

    if not _REPO_ID.match(repo_id):
        raise DatasetError(f"--repo-id must look like user/name, got {repo_id!r}")
    if fmt not in FORMATS:
        raise DatasetError(f"unknown push format {fmt!r}; known: {', '.join(FORMATS)}")
    if fmt == "lerobot":
        if pack:
            raise DatasetError("--pack uploads the graspsrl store; not with --format lerobot")
        return _push_lerobot(data, repo_id, dry_run=dry_run, private=private, token=token)
    src = Path(data)
    if "://" in str(data) or not src.exists():
        raise DatasetError(f"push needs a local dataset directory or .zip pack, got {data}")
    open_dataset(src)  # a dataset we can read, card and all
    is_pack = src.is_file() and src.suffix == ".zip"
    if not is_pack and not pack:
        plan = PushPlan(repo_id, _folder_files(src), "folder")
        return plan if dry_run else _upload(plan, src, None, private, token)
    with tempfile.TemporaryDirectory(prefix="graspsrl-push-") as tmp:
        if is_pack:
            from graspsrl.datasets.pack import verify

            verify(src)  # the sidecar must be there and match
            zpath = src
        elif dry_run:
            files = [(f"{src.name}.zip", sum(n for _, n in _folder_files(src))),
                     (f"{src.name}.zip.sha256", 64 + 3 + len(src.name) + 4)]  # fmt: skip
            card = [(n, (src / n).stat().st_size) for n in (schema.CARD, schema.SHEET)
                    if (src / n).is_file()]  # fmt: skip
            return PushPlan(repo_id, card + files, "pack")
        else:
            from graspsrl.datasets.pack import pack as make_pack

            zpath = make_pack(src, Path(tmp) / f"{src.name}.zip").out
        side = zpath.with_name(zpath.name + ".sha256")
        extra = _card_from_pack(zpath, Path(tmp))
        files = [(p.name, p.stat().st_size) for p in (*extra, zpath, side)]
        plan = PushPlan(repo_id, files, "pack")
        if dry_run:
            return plan
        return _upload(plan, None, [*extra, zpath, side], private, token)


def _upload(
    plan: PushPlan, folder: Path | None, files: list[Path] | None, private: bool, token: str | None
) -> PushPlan:
    try:
        from huggingface_hub import HfApi

        api = HfApi(token=token)
        api.create_repo(plan.repo_id, repo_type="dataset", exist_ok=True, private=private)
        msg = f"graspsrl push ({plan.mode})"
        if folder is not None:
            info = api.upload_folder(
                folder_path=str(folder), repo_id=plan.repo_id, repo_type="dataset",
                commit_message=msg, ignore_patterns=[".*", "**/.*"],
            )  # fmt: skip
        else:
            for f in files or []:
                info = api.upload_file(
                    path_or_fileobj=str(f), path_in_repo=f.name, repo_id=plan.repo_id,
                    repo_type="dataset", commit_message=msg,
                )  # fmt: skip
    except GraspSRLError:
        raise
    except Exception as exc:  # noqa: BLE001 - offline, auth, quota: one line
        raise DatasetError(f"push to {plan.repo_id} failed: {one_line(exc)}") from None
    plan.uploaded = True
    plan.url = str(info)
    return plan


LEROBOT_IGNORE = ("images/",)
"""What ``LeRobotDataset.push_to_hub`` leaves out of the folder (its PNG staging)."""


def _push_lerobot(
    data: str | Path, repo_id: str, *, dry_run: bool, private: bool, token: str | None
) -> PushPlan:
    """Export ``data`` as a LeRobot dataset named ``repo_id`` and push it lerobot's way."""
    from graspsrl.datasets.export_lerobot import LeRobotExportConfig, export_lerobot

    with tempfile.TemporaryDirectory(prefix="graspsrl-push-lerobot-") as tmp:
        out = Path(tmp) / repo_id.split("/")[-1]
        export_lerobot(LeRobotExportConfig(repo_id=repo_id), data, out)
        files = [(n, size) for n, size in _folder_files(out)
                 if not n.startswith(LEROBOT_IGNORE)]  # fmt: skip
        plan = PushPlan(repo_id, files, "lerobot")  # + lerobot's card and tag, made at push
        if dry_run:
            return plan
        try:
            from lerobot.datasets.lerobot_dataset import LeRobotDataset

            if token is not None:
                import os

                os.environ.setdefault("HF_TOKEN", token)
            lr = LeRobotDataset(repo_id, root=out)
            lr.push_to_hub(tags=["graspsrl", "LeRobot"], license="cc-by-4.0", private=private)
        except Exception as exc:  # noqa: BLE001 - offline, auth, quota: one line
            raise DatasetError(f"push to {repo_id} failed: {one_line(exc)}") from None
        plan.uploaded = True
        plan.url = f"https://huggingface.co/datasets/{repo_id}"
        return plan


@dataclass
class PullResult:
    repo_id: str
    out: Path
    mode: str  # "folder" (the store's files) or "pack" (a .zip unpacked)
    episodes: int
    frames: int


def pull(
    repo_id: str, out: str | Path, *, revision: str | None = None, token: str | None = None
) -> PullResult:
    """Download dataset repo ``repo_id`` (pushed by :func:`push`) into the local dataset
    directory ``out`` (must not exist): the store's files, or its pack unpacked (checked
    against the pack's sha256). Offline (``HF_HUB_OFFLINE=1``), from the local hub cache.

    Raises :class:`DatasetError` for a bad id, a repo that is not reachable or cached, or
    one that holds no graspsrl dataset (a LeRobot push is opened with LeRobotDataset).
    """
    from graspsrl.datasets.reader import open_dataset

    if not _REPO_ID.match(repo_id):
        raise DatasetError(f"repo id must look like user/name, got {repo_id!r}")
    target = Path(out)
    if target.exists():
        raise DatasetError(f"{target} already exists (choose a new directory)")
    try:
        from huggingface_hub import snapshot_download

        snap = Path(snapshot_download(repo_id, repo_type="dataset", revision=revision,
                                      token=token))  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - offline and not cached, 404, auth: one line
        raise DatasetError(f"pull {repo_id} failed: {one_line(exc)}") from None
    packs = sorted(snap.glob("*.zip"))
    if (snap / "zarr.json").is_file():
        mode = "folder"
        staging = target.with_name(f".{target.name}.pulling")
        shutil.rmtree(staging, ignore_errors=True)
        # the cache holds symlinks to its blobs: copy the files themselves
        shutil.copytree(snap, staging, symlinks=False, ignore=shutil.ignore_patterns(".*"))
        staging.rename(target)
    elif len(packs) == 1:
        from graspsrl.datasets.pack import unpack

        mode = "pack"
        unpack(packs[0], target)
    elif (snap / "meta" / "info.json").is_file():
        raise DatasetError(
            f"{repo_id} is a LeRobot dataset, not a graspsrl store: open it with "
            f"LeRobotDataset({repo_id!r})"
        )
    else:
        raise DatasetError(f"{repo_id} holds no graspsrl dataset (no zarr.json, no one .zip)")
    ds = open_dataset(target)
    return PullResult(repo_id, target, mode, len(ds.episodes), ds.num_frames)
