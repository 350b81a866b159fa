"""Every dependency points down (docs/architecture.md): the simulator imports nothing of the
deploy runtime, the evaluation, training or the command line, and no module of the package
reaches itself again through its imports.

The graph is read from the source with ``ast``: every ``import`` statement, at module level,
inside functions and under ``if TYPE_CHECKING:``, relative imports resolved. ``import a.b.c``
is an edge to the module ``a.b.c``; ``from a.b import c`` an edge to the module ``a.b.c`` when
there is one, else to ``a.b`` (for a package: its ``__init__``). A package does not depend on
its submodules by being their parent, only by importing them. Imports by name through
``importlib`` (the format readers, the CLI's command modules) are not edges.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
UPPER = ("xembody.deploy", "xembody.eval", "xembody.train", "xembody.cli")


def modules(src: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package) for every ``.py`` file below ``src``."""
    found = {}
    for file in sorted(src.rglob("*.py")):
        parts = list(file.relative_to(src).with_suffix("").parts)
        package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if package else parts)] = (file, package)
    return found


def _targets(node: ast.AST, package: str) -> list[str]:
    """The dotted names an import statement in a module of ``package`` may refer to."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:
        parts = package.split(".")
        base = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
    else:
        base = node.module
    return [base] + [f"{base}.{alias.name}" for alias in node.names]


def import_graph(src: Path) -> dict[str, dict[str, int]]:
    """Module -> {module it imports: line of the first such import} inside the package."""
    known = modules(src)
    graph: dict[str, dict[str, int]] = {}
    for name, (file, package) in known.items():
        edges = graph.setdefault(name, {})
        here = name if package else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(file.read_text(), str(file))):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            targets = _targets(node, here)
            if isinstance(node, ast.ImportFrom):
                submodules = [t for t in targets[1:] if t in known]
                # names that are not submodules come from the module (or package) itself
                targets = submodules + ([targets[0]] if len(submodules) < len(node.names) else [])
            for target in targets:
                while target and target not in known:  # `import a.b.c` of a name inside a.b
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.setdefault(target, node.lineno)
    return graph


def upward_edges(graph: dict[str, dict[str, int]], below: str = "xembody.sim",
                 upper: tuple[str, ...] = UPPER) -> list[str]:
    """``module:line -> target`` for every import of an ``upper`` package by ``below``."""
    def inside(name: str, package: str) -> bool:
        return name == package or name.startswith(package + ".")

    return [f"{module}:{line} -> {target}" for module, edges in sorted(graph.items())
            if inside(module, below) for target, line in sorted(edges.items())
            if any(inside(target, p) for p in upper)]


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected group of modules."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups = []

    def visit(v: str) -> None:  # Tarjan's algorithm (recursive: a few hundred modules)
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(set(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    found = []
    for group in groups:  # a shortest way back to the group's first module
        start = min(group)
        paths, seen = [[start]], {start}
        while paths:
            path = paths.pop(0)
            nxt = [w for w in sorted(graph[path[-1]]) if w in group]
            if start in nxt:
                found.append(path + [start])
                break
            for w in nxt:
                if w not in seen:
                    seen.add(w)
                    paths.append(path + [w])
    return sorted(found)


def _describe(graph, cycle: list[str]) -> str:
    """``a:line -> b:line -> ... -> a``, each module with the line that imports the next."""
    return " -> ".join(f"{a}:{graph[a][b]}" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"


def test_the_simulator_imports_no_runtime_evaluation_training_or_cli():
    bad = upward_edges(import_graph(SRC))
    assert not bad, ("modules of xembody.sim import xembody.deploy / eval / train / cli "
                     "(move the shared part below both):\n" + "\n".join(bad))


def test_no_import_cycle():
    graph = import_graph(SRC)
    found = cycles(graph)
    assert not found, "import cycles:\n" + "\n".join(_describe(graph, c) for c in found)


def test_the_checks_see_function_level_relative_and_type_only_imports(tmp_path):
    """The two checks above on a planted package: a cycle through a relative import inside a
    function and a type-only import, and a simulator module importing the runtime."""
    files = {
        "xembody/__init__.py": "",
        "xembody/sim/__init__.py": "",
        "xembody/sim/a.py": "def f():\n    from . import b\n",
        "xembody/sim/b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                            "    from xembody.sim.c import C\n",
        "xembody/sim/c.py": "import xembody.sim.a\nclass C: ...\n",
        "xembody/sim/d.py": "def g():\n    from ..deploy.robot import Robot\n",
        "xembody/deploy/__init__.py": "",
        "xembody/deploy/robot.py": "from xembody.sim import d\nclass Robot: ...\n",
    }
    for path, text in files.items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(text)
    graph = import_graph(tmp_path)
    assert upward_edges(graph) == ["xembody.sim.d:2 -> xembody.deploy.robot"]
    assert cycles(graph) == [["xembody.deploy.robot", "xembody.sim.d", "xembody.deploy.robot"],
                             ["xembody.sim.a", "xembody.sim.b", "xembody.sim.c", "xembody.sim.a"]]
    assert "xembody.sim.b:3 -> xembody.sim.c:1 ->" in _describe(graph, cycles(graph)[1])
