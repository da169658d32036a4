"""The packages of usmdrive import one another one way: no package-level cycle.

Every ``import`` of the source tree counts, those inside functions and under
``TYPE_CHECKING`` too (a type-only import is still a dependency a reader follows). A
module belongs to its innermost package (``usmdrive.bench.can`` is a package of its
own, beside ``usmdrive.bench``); the top-level modules (``cli``, ``errors``, ...) are
each a node of their own.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import usmdrive

ROOT = Path(usmdrive.__file__).parent


def _packages() -> set[str]:
    return {
        ".".join(("usmdrive", *p.parent.relative_to(ROOT).parts)).rstrip(".")
        for p in ROOT.rglob("__init__.py")
    }


def _owner(module: str, packages: set[str]) -> str:
    """The innermost package holding ``module`` (a top-level module is its own node)."""
    parts = module.split(".")
    for end in range(len(parts), 1, -1):
        name = ".".join(parts[:end])
        if name in packages and name != "usmdrive":
            return name
    return module if module != "usmdrive" else "usmdrive"


def _module_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(("usmdrive", *parts))


def _imported(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute names of the usmdrive modules (or packages) ``tree`` imports."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "usmdrive"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != "usmdrive":
                continue
            # ``from usmdrive.pkg import sub`` may name a subpackage or module
            out |= {f"{name}.{a.name}" for a in node.names} | {name}
    return out


def package_graph() -> dict[str, set[str]]:
    """Package -> the packages its modules import (itself left out)."""
    packages = _packages()
    modules = {_module_of(p) for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = defaultdict(set)
    for path in ROOT.rglob("*.py"):
        module = _module_of(path)
        source = _owner(module, packages)
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for name in _imported(tree, module, path.name == "__init__.py"):
            if name not in modules and name not in packages:
                continue  # a name imported from a module, not a module
            target = _owner(name, packages)
            if target not in (source, "usmdrive"):
                graph[source].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_package_level_import_cycle() -> None:
    graph = package_graph()
    assert "usmdrive.sim" in graph["usmdrive.commands"]  # the walk sees imports at all
    assert cycles(graph) == []


def test_faults_and_firmware_never_import_the_engine() -> None:
    graph = package_graph()
    assert "usmdrive.sim" not in graph["usmdrive.faults"]
    assert "usmdrive.sim" not in graph["usmdrive.firmware_model"]
    assert "usmdrive.faults" in graph["usmdrive.sim"]  # the engine drives the injector
