"""Layers import downwards only (docs/architecture.md, "Layers"): every module's imports, those
inside functions included, are parsed with ``ast`` and each must name a module of the same
layer or a lower one; and no import, lazy or not, closes a cycle between modules.

The layer of a module is that of the longest prefix in LAYERS, so a module that moves keeps
its layer by its package, and a new module of a package needs no new line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())
PACKAGE = ROOT / "src" / "sphfluid"

#: bottom first; the same order as the diagram of docs/architecture.md
ORDER = [
    # the vocabularies and helpers everything may use
    ["_version", "vocabulary", "indexing", "parallel", "units", "logs", "safenames", "colormaps"],
    ["kernels", "params"],
    ["neighbors", "state"],
    # the solids, with the reflection muller2003's integrator inlines
    ["boundary", "physics.collide"],
    ["physics"],
    ["solvers"],
    ["scenes"],
    ["guard", "overlap", "monitor", "preflight", "probes", "simulation"],
    ["io"],
    ["validation", "bench", "sweep", "results", "notebook"],
    ["viewer"],
    ["cli", "__main__", ""],  # "": the package's own __init__, the public facade
]
LAYERS = {prefix: rank for rank, prefixes in enumerate(ORDER) for prefix in prefixes}

#: (importer, imported) pairs allowed to point upwards, each with its reason; keep it short
EXCEPTIONS: dict[tuple[str, str], str] = {}


def layer_of(module: str) -> int:
    """The rank of the longest matching prefix of ``module`` (dotted, without ``sphfluid.``)."""
    parts = module.split(".") if module else []
    for n in range(len(parts), -1, -1):
        prefix = ".".join(parts[:n])
        if prefix in LAYERS:
            return LAYERS[prefix]
    raise AssertionError(f"module {module!r} has no layer: add it to ORDER in {__file__}")


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _runtime_nodes(tree: ast.AST):
    """Every node except those under ``if TYPE_CHECKING:`` (annotations only, never executed)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))


def _imports(module: str, path: Path) -> list[tuple[str, int]]:
    """The sphfluid modules ``module`` imports, with line numbers (a name of a package that is
    a submodule counts as that submodule)."""
    is_package = path.name == "__init__.py"
    here = module.split(".") if module else []
    out = []
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "sphfluid" or alias.name.startswith("sphfluid."):
                    out.append((alias.name.removeprefix("sphfluid").lstrip("."), node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here if is_package else here[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and (node.module == "sphfluid" or node.module.startswith("sphfluid.")):
                target = node.module.removeprefix("sphfluid").lstrip(".")
            else:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}" if target else alias.name
                out.append((sub if sub in MODULES else target, node.lineno))
    return [(t, line) for t, line in out if t != module]


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


@pytest.mark.parametrize("module", sorted(MODULES), ids=lambda m: m or "sphfluid")
def test_imports_point_downwards(module):
    mine = layer_of(module)
    upward = [f"line {line}: {target or 'sphfluid'} (layer {layer_of(target)} > {mine})"
              for target, line in GRAPH[module]
              if layer_of(target) > mine and (module, target) not in EXCEPTIONS]
    assert not upward, f"{module} imports a layer above it: " + "; ".join(upward)


def _package_chain(module: str) -> set[str]:
    """The packages Python imports before ``module`` itself (its parents)."""
    parts = module.split(".")
    return {".".join(parts[:n]) for n in range(1, len(parts))}


def test_no_import_closes_a_cycle():
    # a package's __init__ importing its own submodules is how packages work; an edge from a
    # submodule up to its own package (``from .. import x`` where x is not a module) is not
    edges = {m: {t for t, _ in imports if t not in _package_chain(m) and not m.startswith(t + ".")}
             for m, imports in GRAPH.items()}
    edges[""] = set()  # the facade imports everything; nothing may import it (test above)
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges.get(m, ())):
            if state.get(t) == 1:
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(cycles)


def test_the_rule_catches_an_upward_import(tmp_path):
    # the checker itself: a physics module importing the solver registry is refused
    assert layer_of("solvers.dfsph") > layer_of("physics.shifting")
    assert layer_of("io.formats") > layer_of("scenes.scene")
    assert layer_of("params") < layer_of("solvers")
    fake = tmp_path / "shifting.py"
    fake.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..simulation import Simulation\n"
                    "def f():\n    from ..solvers import get\n")
    assert _imports("physics.shifting", fake) == [("solvers", 5)]


def _solver_probes(tree):
    """hasattr/getattr calls on anything named like a solver: a capability looked up by name."""
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("hasattr", "getattr")
                and node.args and "solver" in ast.unparse(node.args[0]).lower()):
            found.append((node.lineno, ast.unparse(node)))
    return found


@pytest.mark.parametrize("module", sorted(MODULES), ids=lambda m: m or "sphfluid")
def test_solver_capabilities_are_called_not_probed(module):
    # they are declared on solvers.base.Solver with defaults (docs/architecture.md, "Layers")
    probes = _solver_probes(ast.parse(MODULES[module].read_text()))
    assert not probes, f"{module}: " + "; ".join(f"line {n}: {src}" for n, src in probes)


def test_the_probe_check_catches_a_lookup():
    tree = ast.parse('k = getattr(sim.solver, "kernel", None)\nok = getattr(sim, "solver", None)\n')
    assert _solver_probes(tree) == [(1, "getattr(sim.solver, 'kernel', None)")]
