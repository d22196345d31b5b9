"""An experiment's results as a folder small enough to commit (``graspsrl experiment archive``).

A fresh machine has none of ``runs/``, and an experiment's cells take hours each, so what a
report and a paired comparison need must outlive the machine that ran them. That is small:
each evaluated cell's evaluation file (its rates and per-episode outcomes, ~20 kB for 300
bins), its run's ``config.json`` and ``metrics.jsonl`` (the learning curve), the baselines on
the same bins, and the SRL probes. :func:`archive` copies them from an experiment root into
``OUT`` *in the root's own layout*, with no weights and no datasets, so that

- ``graspsrl experiment report NAME --scale S --root OUT`` draws the same report;
- ``graspsrl compare --a OUT/eval/… --b OUT/eval/…`` pairs its evaluations bin by bin;
- copying ``OUT`` into a fresh root (``cp -r OUT/. runs/experiments/``) lets ``experiment
  run`` go on with the cells not yet run: a cell whose evaluation is there is finished, and
  is never redone.

Archiving again adds to ``OUT``: its manifest ``archive.json`` keeps every cell archived so
far, with the SHA-256 of every file. An archived file is never overwritten with other
content (the artifacts are keyed by their resolved config, so the same path is the same
result); a clash is a one-line error that names the file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path
from typing import Any

from graspsrl.core.files import write_json_atomic
from graspsrl.errors import ArtifactError
from graspsrl.experiment.plan import Plan, load_experiment
from graspsrl.experiment.spec import BASELINES
from graspsrl.versions import package_versions

MANIFEST = "archive.json"
"""The archive's manifest: the experiment, its scale, its cells and every file's SHA-256."""
ARCHIVE_FORMAT = 1
RUN_FILES = ("config.json", "metrics.jsonl")
"""What an RL run contributes: its resolved config (the reward rule, the seeds, the package
versions) and its learning curve; never its checkpoint."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_manifest(out: Path) -> dict[str, Any]:
    path = out / MANIFEST
    if not path.is_file():
        return {}
    try:
        got = json.loads(path.read_text())
    except ValueError as exc:
        raise ArtifactError(f"{path} is not a valid archive manifest: {exc}") from None
    if not isinstance(got, dict) or got.get("format") != ARCHIVE_FORMAT:
        raise ArtifactError(f"{path} is not an archive manifest of format {ARCHIVE_FORMAT}")
    return got


def archive(
    name: str | Path,
    out: str | Path,
    *,
    scale: str = "tiny",
    root: str | Path = "runs/experiments",
) -> dict[str, Any]:
    """Copy the results of experiment ``name`` at ``scale`` under ``root`` into ``out``.

    Returns the manifest: ``{"format", "experiment", "scale", "cells": {cell id: {"files",
    "success_rate", "episodes"}}, "baselines": [file, …], "files": {path: sha256}, "versions",
    "updated"}`` (paths relative to ``out``). Cells not yet evaluated are left out (and
    listed under ``"skipped"`` in the return value); one-line ArtifactError when ``root``
    does not exist or holds no evaluated cell of the experiment.
    """
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise ArtifactError(f"experiment root {root} does not exist")
    exp = load_experiment(name)
    plan = Plan(exp, scale, root)
    manifest = _read_manifest(out)
    if manifest and (manifest.get("experiment"), manifest.get("scale")) != (exp.name, scale):
        raise ArtifactError(
            f"{out} archives {manifest.get('experiment')} at scale {manifest.get('scale')}, "
            f"not {exp.name} at scale {scale}: archive into another folder"
        )
    cells: dict[str, dict[str, Any]] = dict(manifest.get("cells", {}))
    found, skipped = _evaluated(plan, scale)
    if not found:
        raise ArtifactError(
            f"{root} holds no evaluated cell of {exp.name} at scale {scale}: run "
            f"`graspsrl experiment run {exp.name} --scale {scale} --root {root}` first"
        )
    cells.update(found)
    baselines = set(manifest.get("baselines", []))
    for protocol in plan.protocols():
        for policy in BASELINES:
            path = plan.baseline_file(policy, protocol)
            if path.is_file():
                baselines.add(path.relative_to(root).as_posix())
    wanted = sorted(baselines | {f for cell in found.values() for f in cell["files"]})
    digests: dict[str, str] = dict(manifest.get("files", {}))
    for rel in wanted:
        digests[rel] = _copy(root / rel, out / rel)
    manifest = {
        "format": ARCHIVE_FORMAT,
        "experiment": exp.name,
        "scale": scale,
        "cells": dict(sorted(cells.items())),
        "baselines": sorted(baselines),
        "files": dict(sorted(digests.items())),
        "versions": package_versions(),
        "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / MANIFEST, manifest)
    return {**manifest, "skipped": skipped, "out": str(out)}


def _evaluated(plan: Plan, scale: str) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The cells of ``plan`` with results under its root, each with its files (relative to
    the root) and rate, and the ids of the cells without."""
    found: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []

    def rel(path: Path) -> str:
        return path.relative_to(plan.root).as_posix()

    for cell in plan.exp.cells(scale=scale):
        c = plan.configs(cell)
        probes = [rel(p) for p in c.probe_files if p.is_file()]
        if cell.model.train == "srl":
            if probes:
                found[cell.id] = {"files": probes}
            else:
                skipped.append(cell.id)
        elif c.eval_file.is_file():
            runs = [rel(c.rl_dir / f) for f in RUN_FILES if (c.rl_dir / f).is_file()]
            result = json.loads(c.eval_file.read_text())
            curve = c.curve_file
            if curve is not None and curve.is_file():  # the summary and each point
                runs += [
                    rel(curve),
                    *(rel(f) for f in sorted(curve.with_suffix("").glob("*.json"))),
                ]
            found[cell.id] = {"files": [rel(c.eval_file), *probes, *runs],
                              "success_rate": result.get("success_rate"),
                              "episodes": result.get("episodes")}  # fmt: skip
        else:
            skipped.append(cell.id)
    return found, skipped


def _copy(src: Path, dest: Path) -> str:
    """Copy ``src`` to ``dest`` (atomically) unless it is there with the same content; its
    SHA-256. One-line ArtifactError when ``dest`` holds other content."""
    digest = _sha256(src)
    if dest.is_file():
        if _sha256(dest) != digest:
            raise ArtifactError(
                f"{dest} is already archived with other content than {src}: archive into "
                "another folder (an archived result is never overwritten)"
            )
        return digest
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.copyfile(src, tmp)
    tmp.replace(dest)
    return digest


def check_archive(out: str | Path) -> list[str]:
    """The files of archive ``out`` that are missing or whose content differs from its
    manifest (empty when the archive is whole)."""
    out = Path(out)
    manifest = _read_manifest(out)
    if not manifest:
        raise ArtifactError(f"{out} is not an experiment archive (no {MANIFEST})")
    bad = []
    for rel, digest in manifest["files"].items():
        path = out / rel
        if not path.is_file() or _sha256(path) != digest:
            bad.append(rel)
    return bad
