"""The package's import graph, built from the source (ast over granjax/**/*.py): no cycles,
and one owner per name among the data layer and the LAMMPS modules."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "granjax"


def _modules() -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's __init__)."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (never run)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


def _ancestors(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def import_graph() -> dict[str, set[str]]:
    """Module -> the granjax modules its imports run, at module level or inside a function
    (a lazy import is an edge too); importing ``a.b.c`` also runs the packages ``a`` and
    ``a.b`` (edges to a module's own packages are left out: Python runs those first)."""
    modules = _modules()
    graph = {}
    for name, (path, is_package) in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        package = name if is_package else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:
                    sub = f"{module}.{alias.name}"
                    targets.add(sub if sub in modules else module)
        edges = set()
        for target in targets:
            for t in {target} | _ancestors(target):
                if t in modules and t != name and t not in _ancestors(name):
                    edges.add(t)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                return stack[stack.index(w):] + [w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return None


def test_the_graph_sees_imports_of_every_kind():
    graph = import_graph()
    assert "granjax.io._files" in graph["granjax.io._snapshot"]  # from granjax.io._files import
    assert "granjax.io" in graph["granjax.lammps"]  # from granjax import io
    assert "granjax.io._runs" in graph["granjax.runs"]
    # a lazy import inside a function is an edge (granjax.dem.lammps imports the engine there)
    assert "granjax.dem.engine" in graph["granjax.dem.lammps"]


def test_find_cycle_finds_one_and_only_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_cycles_in_granjax():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def _top_level_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.name for n in tree.body
            if isinstance(n, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))}


def test_one_owner_per_function_among_the_data_and_lammps_modules():
    files = [PACKAGE / "lammps.py", PACKAGE / "dem" / "lammps.py",
             *sorted((PACKAGE / "io").glob("*.py"))]
    seen: dict[str, Path] = {}
    for path in files:
        for name in _top_level_names(path):
            assert name not in seen, f"{name} is defined in {seen.get(name)} and {path}"
            seen[name] = path
