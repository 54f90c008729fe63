"""The package's shape (issue #17): no import cycles, no overlong functions, a data model that imports no algorithm.

These read gelnet's source with ``ast`` (nothing is imported), so they are independent of how Python resolves the
imports at run time.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

import gelnet

ROOT = Path(gelnet.__file__).resolve().parent

#: The longest a function may be (lines from ``def`` to its end, docstring excluded) without a "long:" comment.
MAX_FUNCTION_LINES = 120

#: Functions over the limit while the restructure of #17 is in progress (other areas are still being split); the
#: lead removes this list, and the xfail, after merging.
KNOWN_LONG: set = set()  # every function of issue #17's list is split or says why it is long

DATA_MODEL = ("gelnet.box", "gelnet.frame", "gelnet.errors", "gelnet._validation")
ALGORITHMS = ("gelnet.io", "gelnet.topology", "gelnet.mechanics", "gelnet.yielding", "gelnet.sim")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _import_time_statements(body):
    """Statements that run when the module is imported: module level, class bodies, if/try/with blocks (not
    function bodies, not ``if TYPE_CHECKING:``)."""
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        if isinstance(node, ast.If) and _is_type_checking(node):
            yield from _import_time_statements(node.orelse)
            continue
        yield node
        for field in ("body", "orelse", "finalbody", "handlers"):
            sub = getattr(node, field, None)
            if isinstance(sub, list) and sub and isinstance(sub[0], ast.AST):
                yield from _import_time_statements(sub)


def _imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """gelnet modules that ``name`` imports at import time (``from .x import y`` names y when y is a module)."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _import_time_statements(ast.parse(path.read_text()).body):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & modules.keys()
            out.update(subs)
            if node.module or len(subs) < len(node.names):  # ``from . import x``: the package only if x is no module
                out.add(target)
    return {m for m in out if m in modules and m != name}


def _import_graph() -> nx.DiGraph:
    modules = _modules()
    g = nx.DiGraph()
    g.add_nodes_from(modules)
    for name, path in modules.items():
        g.add_edges_from((name, dep) for dep in _imported_modules(name, path, modules))
    return g


def test_import_graph_sees_the_package():
    g = _import_graph()
    assert g.has_edge("gelnet.topology._contacts", "gelnet.lib.neighbours")
    assert g.has_edge("gelnet.frame", "gelnet.box")
    assert g.has_edge("gelnet.topology._classify", "gelnet.topology._bridges")  # ``from . import _bridges``
    assert not g.has_edge("gelnet.topology._classify", "gelnet.topology")
    assert not g.has_edge("gelnet.topology._percolation", "gelnet._trajectory_analysis")  # in a function only


def test_no_import_cycles():
    cycles = sorted(sorted(c) for c in nx.simple_cycles(_import_graph()))
    assert cycles == [], f"import cycles among gelnet's modules: {cycles}"


@pytest.mark.parametrize("module", DATA_MODEL)
def test_data_model_imports_no_algorithm(module):
    g = _import_graph()
    reached = nx.descendants(g, module)
    bad = sorted(m for m in reached if m.startswith(ALGORITHMS) or m.startswith("gelnet.lib"))
    assert bad == [], f"{module} imports {bad}: the data model must not depend on io/, the analyses or lib/"


def _long_functions(root: Path = ROOT):
    """(file::qualified name, lines) of every function over the limit without a "long:" comment in its body."""
    out = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text)
        stack = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    qual = f"{prefix}{child.name}"
                    stack.append((child, qual + "."))
                    if isinstance(child, ast.ClassDef):
                        continue
                    body = child.body
                    doc = 0
                    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                            and isinstance(body[0].value.value, str):
                        doc = body[0].end_lineno - body[0].lineno + 1
                    n = child.end_lineno - child.lineno + 1 - doc
                    src = "\n".join(lines[child.lineno - 1 : child.end_lineno])
                    if n > MAX_FUNCTION_LINES and "long:" not in src:
                        out.append((f"{path.relative_to(root.parent).as_posix()}::{qual}", n))
    return sorted(out)


def test_long_function_scan_finds_a_planted_case(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    body = "".join(f"    x{k} = {k}\n" for k in range(MAX_FUNCTION_LINES))
    doc = '    """' + "doc\n" * 50 + '    """\n'
    (pkg / "m.py").write_text(
        f"def long_one():\n{body}\n"  # 122 lines: over
        f"def documented():\n{doc}    x = 1\n"  # long only by its docstring: not counted
        f"def explained():\n    # long: one state machine, read top to bottom\n{body}\n"
        f"class C:\n    def method(self):\n{body.replace('    ', '        ')}\n"
    )
    assert [name for name, _ in _long_functions(pkg)] == ["pkg/m.py::C.method", "pkg/m.py::long_one"]


def test_no_new_long_functions():
    """Nothing over the limit beyond the known offenders (which other areas of #17 are splitting)."""
    new = [(name, n) for name, n in _long_functions() if name not in KNOWN_LONG]
    assert new == [], f"functions over {MAX_FUNCTION_LINES} lines without a 'long:' comment saying why: {new}"


def test_no_function_over_120_lines_without_a_reason():
    long = _long_functions()
    assert long == [], (
        f"functions over {MAX_FUNCTION_LINES} lines (docstring excluded) without a 'long:' comment saying why: {long}"
    )
