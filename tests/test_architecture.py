"""The layers of the code (imports only go down, no cycles, robot code off the test bench).

Every import counts, also those inside functions: a cycle through a function-level import
still ties two modules together, and robot code that imports the simulator inside a
function still needs the simulator installed.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("encomp", "planners", "learned")
#: the test bench: the robot side never imports these
BENCH = ("encomp.sim", "encomp.evaluation", "encomp.bench", "encomp.cli", "encomp.__main__", "encomp.plots",
         "encomp.envs")
#: comparison with an independent peer implementation, run only by the evaluation
PEER_MODULES = ("learned.peer_compare",)


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Modules of the three packages that ``name`` imports (anywhere in the file), and every
    other top-level package it imports (``numpy``, ``matplotlib``, ...)."""
    out = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".") if is_pkg else name.split(".")[:-1]
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            m = t
            while m and m not in MODULES and "." in m:
                m = m.rpartition(".")[0]
            out.add(m if m in MODULES else t.split(".")[0])
    out.discard(name)
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _robot_side(m: str) -> bool:
    return not any(m == b or m.startswith(b + ".") for b in BENCH) and m not in PEER_MODULES


def test_no_import_cycles():
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in MODULES:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert cycles == []


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _robot_side(m)))
def test_robot_code_does_not_import_the_test_bench(module):
    bad = sorted(d for d in GRAPH[module] if not _robot_side(d) and d in MODULES)
    assert bad == [], f"{module} imports {bad}"


def test_only_the_plots_import_matplotlib():
    users = sorted(m for m, deps in GRAPH.items() if "matplotlib" in deps)
    assert users and all(m.startswith("encomp.plots") for m in users), users


def test_the_package_root_imports_nothing_above_the_pipeline():
    assert not any(d.startswith(BENCH) for d in GRAPH["encomp"] if d in MODULES)


def test_no_module_reaches_into_a_navigators_private_state():
    offenders = []
    for m, p in MODULES.items():
        if m == "encomp.navigator":
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id in ("nav", "navigator", "policy")):
                offenders.append(f"{m}:{node.lineno} {node.value.id}.{node.attr}")
    assert offenders == []
