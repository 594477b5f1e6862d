"""The packages of src/plans_py depend on each other without cycles (docs/architecture.md, "Package graph").

The graph is built from the source at test time, so code moved between packages is judged as it is now.
A node is a top-level package (`dsl`, `envs`, ...) or a top-level module (`files`, `guards`, ...) of
plans_py. Every import counts, at module level and inside functions alike: a function-level import is
still a dependency (the function cannot run without the other package), and deferring an import into a
function is the usual way a cycle gets hidden, not removed. Imports under `if TYPE_CHECKING:` count too
(there are none today): a type a package names is part of what it depends on.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import plans_py

ROOT = Path(plans_py.__file__).parent

Edges = dict[str, dict[str, list[str]]]  # package -> imported package -> files of the package importing it


def _node(parts: tuple[str, ...]) -> str:
    """The graph node of a module path inside plans_py: its first component (a package or a module)."""
    return parts[0].removesuffix(".py")


def _imported(node: ast.AST, module: tuple[str, ...]) -> Iterator[tuple[str, ...]]:
    """The plans_py-relative module paths one import statement names (relative imports resolved)."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            parts = tuple(alias.name.split("."))
            if parts[0] == "plans_py" and len(parts) > 1:
                yield parts[1:]
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            # `module` is the importing file's package path: level 1 is that package, 2 its parent, ...
            base = module[: len(module) - node.level + 1]
            parts = (*base, *(node.module.split(".") if node.module else ()))
        else:
            parts = tuple((node.module or "").split("."))
            if parts[0] != "plans_py":
                return
            parts = parts[1:]
        if parts:
            yield parts
        else:  # `from plans_py import files, dsl`: the names are the modules
            for alias in node.names:
                yield (alias.name,)


def package_graph(root: Path) -> Edges:
    """Edges between the top-level packages and modules of the package at `root` (self-edges left out)."""
    edges: Edges = {}
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root)
        source = _node(relative.parts)
        package = relative.parts[:-1]  # the importing file's package, relative to root
        edges.setdefault(source, {})
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            for parts in _imported(node, package):
                target = _node(parts)
                if target != source:
                    edges[source].setdefault(target, [])
                    if str(relative) not in edges[source][target]:
                        edges[source][target].append(str(relative))
    return edges


def find_cycle(edges: Edges) -> list[str] | None:
    """One cycle of the graph as [a, b, ..., a], or None if it is a DAG (depth-first search)."""
    state: dict[str, str] = {}  # "open" while on the DFS path, "done" once all it reaches is explored
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        path.append(node)
        for target in sorted(edges.get(node, {})):
            if state.get(target) == "open":
                return [*path[path.index(target):], target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        path.pop()
        state[node] = "done"
        return None

    for node in sorted(edges):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def describe(cycle: list[str], edges: Edges) -> str:
    return "\n".join(
        f"  {a} -> {b}  ({', '.join(edges[a][b])})" for a, b in zip(cycle, cycle[1:], strict=False)
    )


def test_plans_py_packages_form_a_dag():
    edges = package_graph(ROOT)
    assert {"dsl", "envs", "data"} <= set(edges), "the graph was not built from src/plans_py"
    cycle = find_cycle(edges)
    assert cycle is None, f"import cycle between packages of plans_py:\n{describe(cycle, edges)}"


def test_interpreter_imports_no_environment():
    """dsl/ is the bottom layer: environments implement its `World` protocol, never the other way round."""
    edges = package_graph(ROOT)
    assert set(edges["dsl"]) == set(), f"dsl imports {sorted(edges['dsl'])}"


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text, encoding="utf-8")
    return root


def test_a_cycle_through_a_function_level_import_is_found(tmp_path):
    root = _write(tmp_path / "pkg", {
        "__init__.py": "",
        "a/__init__.py": "",
        "a/x.py": "from plans_py.b.y import f\n",
        "b/__init__.py": "",
        "b/y.py": "def f():\n    from plans_py.a import x\n    return x\n",
        "c.py": "import plans_py.a.x\n",
    })
    edges = package_graph(root)
    assert edges["a"] == {"b": ["a/x.py"]} and edges["b"] == {"a": ["b/y.py"]} and edges["c"] == {"a": ["c.py"]}
    cycle = find_cycle(edges)
    assert cycle == ["a", "b", "a"]
    assert "b -> a  (b/y.py)" in describe(cycle, edges)


def test_relative_and_from_package_imports_count(tmp_path):
    root = _write(tmp_path / "pkg", {
        "a/__init__.py": "from . import x\n",
        "a/x.py": "from ..b import y\n",
        "b/y.py": "from plans_py import c\n",
        "c.py": "",
    })
    edges = package_graph(root)
    assert set(edges["a"]) == {"b"} and set(edges["b"]) == {"c"}
    assert find_cycle(edges) is None
