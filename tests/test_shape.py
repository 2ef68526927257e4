"""The package's shape, read from its source: no import cycles, no private name across modules,
one vocabulary where a machine can check it (docs/conventions.md).

The import graph is built from the AST of every module of tsidedu/, function bodies included
(an import inside a function is still an arrow), plus ``importlib.import_module("tsidedu...")``
calls with a literal name. Importing ``a.b.c`` runs ``a/b/__init__.py`` first, so an import
also points at the packages above its target, except those above the importer itself (a
package that imports its own submodules is the usual layout, not a cycle).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import tsidedu

PACKAGE = Path(tsidedu.__file__).resolve().parent
ROOT = PACKAGE.parent


def _module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py")) if "__pycache__" not in p.parts}


def _resolve(importer, module, level, packages=()):
    """The absolute name of ``from <level dots><module> import ...`` written in ``importer``
    (``packages``: the modules that are packages, ``__init__.py``)."""
    if not level:
        return module or ""
    base = importer.split(".") if importer in packages else importer.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


PACKAGES = {name for name, path in MODULES.items() if path.name == "__init__.py"}


def _imports(name, tree, known=MODULES, packages=PACKAGES):
    """(target module, line) of every import in the module ``name``, anywhere in its tree."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(name, node.module, node.level, packages)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                yield (sub if sub in known else target), node.lineno
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) ==
              "import_module" and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            yield node.args[0].value, node.lineno


def import_graph():
    """{module: {imported tsidedu module: first line}} of the whole package."""
    graph = {}
    for name, path in MODULES.items():
        edges = graph.setdefault(name, {})
        own = {".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 2)}
        for target, line in _imports(name, ast.parse(path.read_text(encoding="utf-8"))):
            parts = target.split(".")
            for k in range(1, len(parts) + 1):
                dep = ".".join(parts[:k])
                if dep in MODULES and dep not in own and dep != name:
                    edges.setdefault(dep, line)
    return graph


def cycles(graph):
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _describe(component, graph):
    return "; ".join(f"{a} -> {b} (line {graph[a][b]})" for a in component for b in component if b in graph[a])


def test_the_graph_sees_imports_inside_functions():
    """The walker is the test's independent source: check it on code with a known cycle."""
    fake = {"tsidedu.a": "def f():\n    from .b import g\n", "tsidedu.b": "from . import a\n"}
    graph = {name: {t for t, _ in _imports(name, ast.parse(src), fake, ()) if t in fake}
             for name, src in fake.items()}
    assert graph == {"tsidedu.a": {"tsidedu.b"}, "tsidedu.b": {"tsidedu.a"}}
    assert cycles(graph) == [["tsidedu.a", "tsidedu.b"]]
    assert _resolve("tsidedu.qp.solve", "limits", 1, PACKAGES) == "tsidedu.qp.limits"
    assert _resolve("tsidedu.qp", "solve", 1, PACKAGES) == "tsidedu.qp.solve"
    assert _resolve("tsidedu.qp.controllers", "control._feedback", 2, PACKAGES) == "tsidedu.control._feedback"


def test_no_import_cycles():
    graph = import_graph()
    assert "tsidedu.qp.controllers" in graph["tsidedu.qp"]          # the graph is not empty
    found = cycles(graph)
    assert not found, "import cycles in tsidedu/ (module -> module it imports, with the line):\n" + \
        "\n".join(_describe(c, graph) for c in found)


def _private(name):
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(name, tree, known=MODULES, packages=PACKAGES):
    """``(line, what)`` of each private name (``_x``, not a module) that module ``name`` takes from
    another module: ``from m import _x`` or ``m._x`` with ``m`` an imported tsidedu module."""
    found, modules = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(name, node.module, node.level, packages)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in known:
                    modules[alias.asname or alias.name] = sub
                elif _private(alias.name) and target.startswith("tsidedu") and target != name:
                    found.append((node.lineno, f"from {target} import {alias.name}"))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    modules[alias.asname or alias.name.split(".")[0]] = alias.asname and alias.name
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name)
                and modules.get(node.value.id)):
            found.append((node.lineno, f"{modules[node.value.id]}.{node.attr}"))
    return sorted(found)


def test_the_private_name_check_finds_both_forms():
    fake = {"tsidedu.a": "", "tsidedu.b": "from .a import _hidden, public\nfrom . import a\nx = a._secret\n"}
    assert private_imports("tsidedu.b", ast.parse(fake["tsidedu.b"]), fake, ()) == [
        (1, "from tsidedu.a import _hidden"), (3, "tsidedu.a._secret")]
    assert private_imports("tsidedu.b", ast.parse("from ._checks import as_vector\n"), MODULES, ()) == []


def test_no_private_name_crosses_a_module_boundary():
    found = {name: hits for name, path in MODULES.items()
             if (hits := private_imports(name, ast.parse(path.read_text(encoding="utf-8"))))}
    assert not found, f"private names imported across modules: {found}"


# ------------------------------------------------------------------ one grading chain
def test_the_course_configures_the_packages_one_chain():
    """``course/nbgrader_config.py`` sets exactly the chains of ``instructor/preprocessors.py``, which
    ``tsidedu grade`` runs when nothing is configured: the code's default and the configured chain are one."""
    from nbgrader.converters import Autograde
    from nbgrader.preprocessors import OverwriteCells
    from traitlets.config.loader import PyFileConfigLoader

    from tsidedu.instructor import preprocessors

    config = PyFileConfigLoader("nbgrader_config.py", path=str(ROOT / "course")).load_config()
    assert tuple(config.TsideduCourse.execute_preprocessors) == preprocessors.EXECUTE_PREPROCESSORS
    assert config.Autograde.autograde_preprocessors == preprocessors.autograde_preprocessors()
    assert config.Autograde.sanitize_preprocessors == preprocessors.sanitize_preprocessors()
    assert preprocessors.autograde_preprocessors()[0] is preprocessors.VerdictExecute   # verdicts in the grader
    nbgraders = Autograde.class_traits()["sanitize_preprocessors"].default()
    assert OverwriteCells in nbgraders and OverwriteCells not in preprocessors.sanitize_preprocessors()
    assert len(preprocessors.sanitize_preprocessors()) == len(nbgraders)


# ------------------------------------------------------------------ the vocabulary (docs/conventions.md)
#: the derivative gain is Kd (the force loop's Kdf), never the slides' Kv
KV = re.compile(r"\bKvf?\b")
#: an error written actual - reference (e = q - q_ref, e_f = f - f_d, e' = v - v_r): the other sign
WRONG_SIGN = re.compile(r"\be(?:_f|_x)?'?\s*=\s*([A-Za-z]\w*?)\s*-\s*\1_?(?:ref|r|d|des)\b")
RIGHT_SIGN = re.compile(r"\be(?:_f|_x)?'?\s*=\s*([A-Za-z]\w*?)_?(?:ref|r|d|des)\s*-\s*\1\b")


def _lines(pattern):
    return {name: [(i, line.strip()) for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
                   if pattern.search(line)] for name, path in MODULES.items()}


def test_the_sign_patterns_tell_the_two_signs_apart():
    for text in ("e = q - q_ref", "e' = v - v_r", "e_f = f - f_d", "e = x - x_ref"):
        assert WRONG_SIGN.search(text) and not RIGHT_SIGN.search(text), text
    for text in ("e = q_ref - q", "e' = v_ref - v", "e_f = f_ref - f", "e = x_ref - x"):
        assert RIGHT_SIGN.search(text) and not WRONG_SIGN.search(text), text
    assert not WRONG_SIGN.search("d = x - x_ref")          # impedance's deflection is another name
    assert KV.search("Kv=1") and KV.search("(Kvf)") and not KV.search("K_v, Kd, Kvalue")


def test_one_error_sign_and_kd_in_the_package():
    right = {name: hits for name, hits in _lines(RIGHT_SIGN).items() if hits}
    assert "tsidedu.control._feedback" in right                           # the sign the laws share
    found = {name: hits for pattern in (KV, WRONG_SIGN) for name, hits in _lines(pattern).items() if hits}
    assert not found, f"Kv or an error written actual - reference (docs/conventions.md): {found}"


# ------------------------------------------------------------------ no shims, citations (CONTRIBUTING's standards)
DEPRECATIONS = {"DeprecationWarning", "PendingDeprecationWarning", "FutureWarning"}


def deprecation_warnings(tree):
    """Lines of the ``warnings.warn(..., DeprecationWarning)`` calls (any of :data:`DEPRECATIONS`) of a module."""
    return sorted(node.lineno for node in ast.walk(tree)
                  if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "warn"
                  and any(getattr(arg, "id", getattr(arg, "attr", None)) in DEPRECATIONS
                          for arg in [*node.args, *(k.value for k in node.keywords)]))


def test_the_deprecation_check_finds_a_warning():
    src = ("import warnings\nwarnings.warn('old', DeprecationWarning)\nwarnings.simplefilter('ignore', FutureWarning)\n"
           "warn('x', category=builtins.FutureWarning)\nwarnings.warn('fine', RuntimeWarning)\n")
    assert deprecation_warnings(ast.parse(src)) == [2, 4]


def test_no_deprecated_name_is_kept_alive():
    """Until the first release a renamed function is renamed everywhere (docs/conventions.md): nothing warns."""
    found = {name: lines for name, path in MODULES.items()
             if (lines := deprecation_warnings(ast.parse(path.read_text(encoding="utf-8"))))}
    assert not found, f"deprecation warnings in tsidedu/ (module: lines): {found}"


#: a docstring or lecture cites the decks by author and title, never the OCR of a deck, its seed number,
#: the course's spec or one of this project's issues (an upstream tracker, "nbgrader issue #917", is a source)
UNCITED = re.compile(r"\bseed \d{3}\b|\bSPEC\b|\bOCR\b|\b[Ii]ssue \d+")


def test_the_citation_pattern():
    for text in ("see seed 112", "as the SPEC says", "the OCR of the deck", "(issue 20)", "Issue 7 asks"):
        assert UNCITED.search(text), text
    for text in ("nbgrader issue #917", "the specification", "random_state(seed=112)", "(Del Prete, Joint-Space "
                 "Control, eq. 3)", "seed 0"):
        assert not UNCITED.search(text), text


def test_the_package_and_the_lectures_cite_the_decks():
    import nbformat

    found = {name: hits for name, hits in _lines(UNCITED).items() if hits}
    for path in sorted((ROOT / "solutions").glob("[0-9][0-9]_*/*.ipynb")):
        text = "\n".join(cell.source for cell in nbformat.read(path, as_version=4).cells)
        found |= {path.name: hits} if (hits := UNCITED.findall(text)) else {}
    assert not found, f"citations of the OCR, a seed, the spec or an issue (cite the deck): {found}"
