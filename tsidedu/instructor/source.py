"""What the grader takes from a lecture's source notebook (``solutions/NN_name/NN_name.ipynb``), not the kernel.

- :func:`worked_example_keys` -- ``(cell id, SHA-256 of the source)`` of its worked examples (code
  cells that are neither an answer nor a test): only a submitted cell with one of these keys is a
  worked example, whose withheld calls the grader computes; a cell the student inserted or
  edited is not;
- :func:`instructor_values` -- the values that the lecture's own cells assign to names its test
  cells use (01's ``motor = DCMotorLink(...)``, 04's ``WN``): the grader runs that assignment
  (with the imports of its cell) itself, so a test cell uses the lecture's motor whatever the
  notebook rebound, and nothing of the kernel's is rebuilt in the grader (a grading job carries the
  assignments, :func:`assignment_sources`, in its lecture bundle and runs them with :func:`values`);
- :func:`free_names` -- the global names a cell's source reads and does not bind (what a test
  cell takes from the notebook, what an answer cell uses of the package).
"""
from __future__ import annotations

import ast
import builtins
import functools
import hashlib
import symtable
from pathlib import Path

import nbformat

from .withhold import SOLUTIONS

__all__ = ["worked_example_keys", "cell_key", "instructor_values", "assignment_sources", "values", "free_names"]


def free_names(source):
    """Global names ``source`` reads but never binds at module level (nor are builtins)."""
    top = symtable.symtable(source, "<cell>", "exec")
    bound = {s.get_name() for s in top.get_symbols() if s.is_assigned() or s.is_imported() or s.is_namespace()}
    used = {s.get_name() for s in top.get_symbols() if s.is_referenced()}
    scopes = list(top.get_children())
    while scopes:                              # a function's globals: read, or bound by a global statement
        scope = scopes.pop()
        scopes += scope.get_children()
        used |= {s.get_name() for s in scope.get_symbols() if s.is_global() and not s.is_declared_global()}
        bound |= {s.get_name() for s in scope.get_symbols() if s.is_declared_global() and s.is_assigned()}
    return sorted(n for n in used - bound if not hasattr(builtins, n))


def cell_key(cell):
    """``(cell id, SHA-256 hex of its source)`` of a notebook cell."""
    return str(cell.get("id", "")), hashlib.sha256(str(cell.get("source", "")).encode("utf-8")).hexdigest()


def _role(cell):
    meta = cell.get("metadata", {}).get("nbgrader", {})
    if meta.get("solution"):
        return "answer"
    return "test" if meta.get("grade") else "example"


def worked_example_keys(lecture, solutions=SOLUTIONS):
    """:func:`cell_key` of every worked example (code, neither answer nor test) of ``lecture``'s source."""
    return _worked(*_version(lecture, solutions))


def instructor_values(lecture, names, solutions=SOLUTIONS):
    """``{name: value}`` for the ``names`` a worked example of ``lecture`` assigns from literals and imports.

    An assignment counts when it runs alone with the imports of its cell (``motor =
    DCMotorLink(Jm=2e-5, ...)``, ``WN, ZETA = 10.0, 0.7``); one that needs other notebook state
    is left to the kernel. The last such assignment of the notebook wins, as when it runs.
    """
    return values(assignment_sources(lecture, solutions), names, lecture)


def assignment_sources(lecture, solutions=SOLUTIONS):
    """``{name: source}``: each name's last top-level assignment in a worked example of ``lecture``, with the
    imports of its cell (what :func:`values` runs; a grading job carries it in its lecture bundle)."""
    return {name: ast.unparse(tree) for name, tree in _assignments(*_version(lecture, solutions)).items()}


def values(assignments, names, lecture=""):
    """``{name: value}`` of the ``names`` whose :func:`assignment_sources` entry runs alone (see
    :func:`instructor_values`)."""
    out = {}
    for name in names:
        if name in assignments:
            namespace = {"__builtins__": __builtins__}
            try:
                exec(compile(assignments[name], f"<{lecture}>", "exec"), namespace)   # noqa: S102 - the lecture's own
            except Exception:                     # noqa: BLE001 - needs the notebook's state: not ours to build
                continue
            if name in namespace:
                out[name] = namespace[name]
    return out


def _version(lecture, solutions):
    path = Path(solutions) / lecture / f"{lecture}.ipynb"
    st = path.stat()
    return str(path), st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=32)
def _worked(path, mtime_ns, size):
    nb = nbformat.read(path, as_version=4)
    return frozenset(cell_key(c) for c in nb.cells if c.cell_type == "code" and _role(c) == "example")


@functools.lru_cache(maxsize=32)
def _assignments(path, mtime_ns, size):
    """``{name: module AST}``: each name's last top-level assignment in a worked example, with its imports."""
    nb = nbformat.read(path, as_version=4)
    out = {}
    for cell in nb.cells:
        if cell.cell_type != "code" or _role(cell) != "example":
            continue
        lines = [line for line in cell.source.splitlines() if not line.lstrip().startswith(("%", "!"))]
        try:
            tree = ast.parse("\n".join(lines))
        except SyntaxError:
            continue
        imports = {}                   # local name -> the import statement binding it alone
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for alias in node.names:
                    local = (alias.asname or alias.name).split(".")[0]
                    imports[local] = type(node)(**{**vars(node), "names": [alias]})
            elif isinstance(node, ast.Assign):
                used = {n.id for n in ast.walk(node.value) if isinstance(n, ast.Name)}
                body = [imports[n] for n in sorted(used) if n in imports] + [node]
                for name in {n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)}:
                    out[name] = ast.fix_missing_locations(ast.Module(body=body, type_ignores=[]))
    return out
