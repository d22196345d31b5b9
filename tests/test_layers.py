"""The package's layers, read from the source (ast): imports never run upward, no cycle.

Bottom up (``docs/architecture.md``): the shared module ``core`` (with the top-level
``config``, ``errors`` and ``versions``) → ``datasets`` → ``collect``, ``srl`` → ``rl`` →
``pipeline``, ``experiment``, ``cli``. Inside ``rl``: ``config`` and ``run`` → ``agent`` →
``loop`` and ``use``, and using a run (``use``) never imports training (``loop``). Every
import counts, the lazy ones inside functions included. No two modules import each other,
however indirectly, and no module imports another stage's private (underscore) names.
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
    """``graspsrl.rl.loop.driver`` → ``rl``; ``graspsrl`` itself → ``__init__``."""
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


# -- module by module ----------------------------------------------------------------------


def _module_graph() -> dict[str, set[str]]:
    """``module -> the graspsrl modules it imports`` (a name imported from a package is the
    submodule of that name when there is one, else the package's ``__init__``)."""
    modules = {_dotted(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        out: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in modules:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    out.add(sub if sub in modules else str(node.module))
        graph[module] = out - {module}
    return graph


def _dotted(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


GRAPH = _module_graph()


def _reach(start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for nxt in GRAPH.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


KNOWN_CYCLES = [
    # Fixed by the torch-data-path work (issue 33), which owns these three files.
    {"graspsrl.datasets.reader", "graspsrl.datasets.fastread", "graspsrl.datasets.torchdata"},
]


def test_no_import_cycle_between_modules() -> None:
    """No module reaches itself through its imports (Tarjan's strongly connected parts)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[set[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in sorted(GRAPH[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            part = set()
            while True:
                top = stack.pop()
                part.add(top)
                if top == node:
                    break
            if len(part) > 1:
                cycles.append(part)

    for node in sorted(GRAPH):
        if node not in index:
            visit(node)
    assert len(GRAPH) > 80  # the scan sees every module
    assert [c for c in cycles if c not in KNOWN_CYCLES] == []


def test_using_a_run_never_imports_training() -> None:
    """Evaluation, the policy object, plots, diagnostics and the wrappers (``rl.use``) never
    reach the driver, the learner loop, the robots or the run directory (``rl.loop``)."""
    use = sorted(m for m in GRAPH if m.startswith("graspsrl.rl.use."))
    assert {"graspsrl.rl.use.evaluate", "graspsrl.rl.use.policy", "graspsrl.rl.use.plot",
            "graspsrl.rl.use.wrappers"} <= set(use)  # fmt: skip
    reached = {m: sorted(r for r in _reach(m) if r.startswith("graspsrl.rl.loop")) for m in use}
    assert {m: r for m, r in reached.items() if r} == {}


def test_the_agent_imports_neither_its_loop_nor_its_use() -> None:
    """``rl.agent`` (networks, learners, replays, builders) stands below ``rl.loop`` and
    ``rl.use``; ``rl.config`` and ``rl.run`` stand below all three."""
    for module in sorted(m for m in GRAPH if m.startswith("graspsrl.rl.agent")):
        above = [r for r in _reach(module) if r.startswith(("graspsrl.rl.loop", "graspsrl.rl.use"))]
        assert above == [], module
    for module in ("graspsrl.rl.config", "graspsrl.rl.run"):
        assert not any(
            r.startswith(("graspsrl.rl.agent", "graspsrl.rl.loop", "graspsrl.rl.use"))
            for r in _reach(module)
        ), module
