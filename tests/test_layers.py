"""The package's layers, read from the source (ast): imports never run upward, no stage cycle.

Bottom up (DESIGN.md): the shared module ``core`` (with the top-level ``config``, ``errors``
and ``versions``) → ``datasets`` → ``collect``, ``srl`` → ``rl`` → ``pipeline``, ``cli``.
Every import counts, the lazy ones inside functions included. No module imports another
stage's private (underscore) names.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

import graspsrl

ROOT = Path(graspsrl.__file__).parent
LAYER = {
    "core": 0,
    "config": 0,
    "errors": 0,
    "versions": 0,
    "datasets": 1,
    "collect": 2,
    "srl": 2,
    "rl": 3,
    "pipeline": 4,
    "experiment": 4,
    "cli": 4,
    "__main__": 5,
    "__init__": 5,
}


def _stage(module: str) -> str:
    """``graspsrl.rl.train`` → ``rl``; ``graspsrl`` itself → ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1] if len(parts) > 2 else [*parts[:-1], "__init__"]
    return ".".join(parts)


def _imports(path: Path) -> Iterator[tuple[str, list[str], int]]:
    """``(imported module, imported names, line)`` for every graspsrl import in ``path``."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("graspsrl"):
                    yield alias.name, [], node.lineno
        elif (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and (node.module or "").startswith("graspsrl")
        ):
            yield str(node.module), [a.name for a in node.names], node.lineno


def _edges() -> list[tuple[str, str, str, list[str], int]]:
    """``(importer stage, imported stage, file, names, line)`` across stage boundaries."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        src = _stage(_module_name(path))
        for module, names, line in _imports(path):
            if module == "graspsrl":
                continue
            dst = _stage(module)
            if dst != src:
                out.append((src, dst, str(path.relative_to(ROOT)), names, line))
    return out


EDGES = _edges()


def test_every_stage_has_a_layer() -> None:
    stages = {_stage(_module_name(p)) for p in ROOT.rglob("*.py")}
    assert stages <= set(LAYER), f"unlayered: {sorted(stages - set(LAYER))}"
    assert len(EDGES) > 20  # the scan sees the real imports


SAME_LAYER = {
    ("core", "errors"),
    ("core", "config"),
    ("config", "errors"),
    ("cli", "pipeline"),
    ("cli", "experiment"),
}
"""The imports allowed within one layer (collect and srl, for one, never import each other)."""


def test_no_import_runs_upward() -> None:
    upward = [
        f"{file}:{line} ({src} → {dst})"
        for src, dst, file, _, line in EDGES
        if LAYER[dst] > LAYER[src] or (LAYER[dst] == LAYER[src] and (src, dst) not in SAME_LAYER)
    ]
    assert upward == []


def test_no_cycle_between_stage_packages() -> None:
    graph: dict[str, set[str]] = {}
    for src, dst, *_ in EDGES:
        graph.setdefault(src, set()).add(dst)
    seen: dict[str, int] = {}  # 1 on the path, 2 done

    def visit(node: str, path: list[str]) -> None:
        seen[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if seen.get(nxt) == 1:
                pytest.fail(f"import cycle: {' → '.join([*path, node, nxt])}")
            if nxt not in seen:
                visit(nxt, [*path, node])
        seen[node] = 2

    for node in sorted(graph):
        if node not in seen:
            visit(node, [])


def test_no_stage_imports_another_stages_private_names() -> None:
    private = [
        f"{file}:{line} {name} from {dst}"
        for src, dst, file, names, line in EDGES
        for name in names
        if name.startswith("_")
    ]
    assert private == []
