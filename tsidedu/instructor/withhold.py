"""References withheld, not detected: the package a grading kernel imports lacks them.

While lecture ``NN_name`` is graded, the kernel imports the copy :func:`prepare_package`
writes: the package's source with the body of every reference implementation that the
lecture's exercises are graded against replaced by a stub that raises
``NotImplementedError("<name> is not available while grading NN_name: write it yourself")``
(an :mod:`ast` transformation, so the code is not there to be found, aliased, wrapped,
reloaded or called from a thread), and a start-up overlay (``tsidedu/_withheld.py``,
imported by the copy's ``__init__``) that replaces the third-party equivalents a test names
(``control.c2d`` for the ZOH exercise) the same way.

What is withheld is derived from the test cells (:func:`references`): the ``tsidedu``
functions and methods a test cell's reference is built on -- passed as ``reference_fn`` to
``check_function`` or called inside a test-cell function passed so -- minus :data:`NEEDED`
(what the lecture's own simulations and worked examples run on, e.g. the robot models'
dynamics), plus the third-party calls of the lecture's answer table. The test cells themselves run in the grader
(:mod:`tsidedu.instructor.verdict`) with the full package.

Each exercise's answer, not only the function its test names: the lecture's table in
:mod:`tsidedu.instructor.answers` lists the package calls that compute each exercise's
answer; every one the worked examples do not need is withheld too (:func:`withheld`), the
kept ones are flagged for review (:mod:`tsidedu.instructor.review`), and the grader never
computes an exercise's own calls during its test (:func:`granted`). The judges of the
visible tests (``tsidedu.grading.exercises.lNN_name``, which run in the grader) are
stubbed in every grading kernel (:func:`judges`): a reference a judge builds is an answer.
"""
from __future__ import annotations

import ast
import functools
import importlib
import inspect
import shutil
from pathlib import Path

import nbformat

from . import answers

__all__ = ["prepare_package", "references", "withheld", "withheld_names", "judges", "granted", "lectures",
           "NEEDED", "INVITED"]

PACKAGE = Path(__file__).resolve().parents[1]
SOLUTIONS = PACKAGE.parent / "solutions"

#: references a test is built on that its exercise invites the answer to use (granted in that test cell only)
INVITED = {
    "05_operational_space": {"os_null_space_test": ("tsidedu.control.task_inertia",)},
}

#: references the rest of the package or the lecture's own notebook runs on: not withheld
#: (an answer that calls one is plagiarism of the package, not a grading question)
NEEDED = {
    "tsidedu.robots": ("Planar2R.*", "PinRobot.*"),         # every simulation and view of the arms
    "tsidedu.motor": ("DCMotorLink.*",),                      # the motor of lecture 01's worked examples
    "tsidedu.sim": ("*",),
    "tsidedu.trajectory": ("PiecewisePolynomial.*",),         # the trajectories every lecture tracks
    "tsidedu.control": ("force_control", "hybrid_force_position", "impedance"),   # 06's simulations and examples
    "tsidedu.qp": ("id_qp", "IDQPResult.*"),                  # 07's worked examples (limits, KKT, timing)
}


def lectures(solutions=SOLUTIONS):
    """The lectures whose test cells :func:`references` can read (``solutions/NN_name/NN_name.ipynb``)."""
    return sorted(p.parent.name for p in Path(solutions).glob("[0-9][0-9]_*/*.ipynb") if p.stem == p.parent.name)


def references(lecture, solutions=SOLUTIONS):
    """``{module: {qualified name}}`` of the package references ``lecture``'s test cells grade against."""
    path = Path(solutions) / lecture / f"{lecture}.ipynb"
    st = path.stat()
    return {module: set(names) for module, names in _references(str(path), st.st_mtime_ns, st.st_size).items()}


@functools.lru_cache(maxsize=32)
def _references(path, mtime_ns, size):
    """:func:`references` of the notebook at ``path`` as it is at ``mtime_ns``/``size`` (read once per version)."""
    nb = nbformat.read(path, as_version=4)
    found = {}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "code" and meta.get("grade") and not meta.get("solution"):
            for module, name in _cell_references(cell.source):
                found.setdefault(module, set()).add(name)
    return found


def withheld(lecture, solutions=SOLUTIONS):
    """What the kernel's package lacks while grading ``lecture``: :func:`references` minus :data:`NEEDED`,
    plus the calls of the lecture's answer table that its worked examples do not need
    (:func:`tsidedu.instructor.answers.withheld_calls`)."""
    out = {}
    for module, names in references(lecture, solutions).items():
        keep = NEEDED.get(module, ())
        names = {n for n in names if not any(_matches(n, pattern) for pattern in keep)}
        if names:
            out[module] = names
    for dotted in answers.withheld_calls(lecture):
        module, name = _split(dotted)
        out.setdefault(module, set()).add(name)
    return out


def _split(dotted):
    """(module, qualified name) of a dotted package name: the longest prefix that is a module of the package."""
    parts = dotted.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        if _is_module(".".join(parts[:cut])):
            return ".".join(parts[:cut]), ".".join(parts[cut:])
    raise ValueError(f"{dotted!r} names nothing in a module of the package (expected tsidedu.<module>.<name>)")


def judges(package=PACKAGE):
    """``{module: {qualified name}}`` of every function of the visible tests' judges (``tsidedu.grading.exercises``).

    They run in the grader (the test cells do); in the kernel a judge's reference would be an
    answer (``l01_dc_motor.reference_J`` is ``reflected_inertia``), so every grading kernel lacks them.
    """
    out = {}
    for path in sorted((Path(package) / "grading" / "exercises").glob("l[0-9][0-9]_*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
        names |= {f"{c.name}.{m.name}" for c in tree.body if isinstance(c, ast.ClassDef)
                  for m in c.body if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef))}
        if names:
            out[f"tsidedu.grading.exercises.{path.stem}"] = names
    return out


def granted(lecture, source, grade_id="", solutions=SOLUTIONS):
    """Dotted names of ``lecture``'s withheld references the grader may compute while the test ``source`` runs.

    Not those the test is graded against (its references), nor the calls that compute its
    own exercise's answer (:func:`tsidedu.instructor.answers.exercise_calls`), unless the
    exercise invites them (:data:`INVITED`); a judge, never.
    """
    names = withheld_names(lecture, solutions)
    own = set(answers.exercise_calls(lecture, grade_id)) if lecture in answers.LECTURES else set()
    cut = {f"{m}.{n}" for m, n in _cell_references(source)} | own
    invited = set(INVITED.get(lecture, {}).get(grade_id, ()))
    return (names - cut) | (names & invited)


def withheld_names(lecture, solutions=SOLUTIONS):
    """:func:`withheld` as dotted names (``"tsidedu.trajectory.cubic"``)."""
    return {f"{module}.{name}" for module, names in withheld(lecture, solutions).items() for name in names}


def _matches(name, pattern):
    return pattern == "*" or name == pattern or (pattern.endswith(".*") and name.startswith(pattern[:-1]))


def _cell_references(source):
    """(module, qualified name) pairs of the package code a test cell's references call."""
    tree = ast.parse(source)
    imports = {}                       # local name -> (module, name or None for a module)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tsidedu") \
                and not node.module.startswith("tsidedu.grading"):
            for alias in node.names:
                target = f"{node.module}.{alias.name}"
                local = alias.asname or alias.name
                imports[local] = (target, None) if _is_module(target) else (node.module, alias.name)
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    roots = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "check_function" and len(node.args) > 1:
            roots.append(node.args[1])
    out, seen = set(), set()
    while roots:
        node = roots.pop()
        if isinstance(node, ast.Name) and node.id in functions and node.id not in seen:
            seen.add(node.id)
            roots.append(functions[node.id])
            continue
        for sub in ast.walk(node):
            out |= _reference_of(sub, imports)
            if isinstance(sub, ast.Call) and isinstance(sub.func, ast.Name) and sub.func.id in functions \
                    and sub.func.id not in seen:
                seen.add(sub.func.id)
                roots.append(functions[sub.func.id])
    return out


def _reference_of(node, imports):
    """The package (module, name) ``node`` names: f, module.f, Class(...).method, Class.method."""
    if isinstance(node, ast.Name) and node.id in imports and imports[node.id][1] is not None:
        module, name = imports[node.id]
        return set() if name[:1].isupper() else {(module, name)}
    if isinstance(node, ast.Attribute):
        base = node.value
        if isinstance(base, ast.Name) and base.id in imports:
            module, name = imports[base.id]
            if name is None:
                return set() if node.attr[:1].isupper() else {(module, node.attr)}     # module.f, not a class
            return {(module, f"{name}.{node.attr}")}
        if isinstance(base, ast.Call) and isinstance(base.func, ast.Name) and base.func.id in imports:
            module, name = imports[base.func.id]
            if name is not None and name[:1].isupper():
                return {(module, f"{name}.{node.attr}")}
    return set()


def _is_module(dotted):
    return (PACKAGE.parent / Path(*dotted.split("."))).with_suffix(".py").exists() or \
        (PACKAGE.parent / Path(*dotted.split("."))).is_dir()


def prepare_package(lecture, dest, package=PACKAGE, solutions=SOLUTIONS):
    """Write ``dest/tsidedu``: the package with ``lecture``'s references withheld; return that folder.

    Each withheld function or method keeps its signature and docstring; its body becomes
    ``return withheld(name, lecture, locals())`` (:func:`tsidedu.grading.channel.withheld`),
    which raises "... is not available while grading ``lecture``: write it yourself" -- unless
    the grader, during a test cell that is not graded against it, computes it on its side
    (a worked step an exercise invites, e.g. ``task_inertia`` inside the null-space projector).
    """
    names = withheld(lecture, solutions)
    for module, qualnames in judges(package).items():
        names.setdefault(module, set()).update(qualnames)
    out = Path(dest) / "tsidedu"
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(package, out, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "instructor"))
    by_file = {}
    for module, qualnames in names.items():
        for qualname in qualnames:
            source, defined = _defined_in(module, qualname)
            by_file.setdefault(source, {})[defined] = f"{module}.{qualname}"
    for source, stubs in by_file.items():
        path = out / source.relative_to(PACKAGE)        # the imported package's file, in the copy of ``package``
        tree = ast.parse(path.read_text(encoding="utf-8"))
        missing = _Stub(stubs, lecture).apply(tree)
        if missing:
            raise ValueError(f"{lecture}: {source.name} has no {sorted(missing)[0]} to withhold (renamed?)")
        path.write_text(ast.unparse(ast.fix_missing_locations(tree)) + "\n", encoding="utf-8")
    third = answers.third_party(lecture)
    (out / "_withheld.py").write_text(_OVERLAY.format(lecture=lecture, names=third), encoding="utf-8")
    init = out / "__init__.py"
    init.write_text(init.read_text(encoding="utf-8") + "\nfrom tsidedu import _withheld  # noqa: E402,F401\n",
                    encoding="utf-8")
    return out


def _defined_in(module, qualname):
    """(source file, qualified name there) of the package object ``module.qualname`` (re-exports followed)."""
    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    owner = qualname.split(".")[0]
    defining = inspect.unwrap(getattr(importlib.import_module(module), owner))     # past a deprecation alias
    source = Path(inspect.getsourcefile(defining)).resolve()
    return source, f"{defining.__qualname__}{qualname[len(owner):]}"


class _Stub(ast.NodeTransformer):
    """Replace the bodies of the named top-level functions and class methods of one file."""

    def __init__(self, stubs, lecture):
        self.stubs, self.todo, self.lecture = stubs, set(stubs), lecture

    def apply(self, tree):
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                self._stub(node, node.name)
            elif isinstance(node, ast.ClassDef):
                for item in node.body:
                    if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        self._stub(item, f"{node.name}.{item.name}")
        return self.todo

    def _stub(self, node, qualname):
        if qualname not in self.todo:
            return
        self.todo.discard(qualname)
        doc = [node.body[0]] if node.body and isinstance(node.body[0], ast.Expr) \
            and isinstance(getattr(node.body[0], "value", None), ast.Constant) else []
        call = ast.parse(f"return __import__('tsidedu.grading.channel', fromlist=['withheld']).withheld("
                         f"{self.stubs[qualname]!r}, {self.lecture!r}, locals())").body
        node.body = doc + call


_OVERLAY = '''"""Third-party equivalents of the references of {lecture}, withheld while it is graded."""
import importlib

_NAMES = {names!r}


def _withhold(dotted):
    parts = dotted.split(".")
    for split in range(len(parts) - 1, 0, -1):
        try:
            owner = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for attr in parts[split:-1]:
            owner = getattr(owner, attr, None)
        if owner is None or not hasattr(owner, parts[-1]):
            return

        def stub(*args, **kwargs):
            from tsidedu.grading.channel import Withheld

            raise Withheld(f"{{dotted}} is not available while grading {lecture}: write it yourself")

        stub.__name__ = parts[-1]
        setattr(owner, parts[-1], stub)
        return


for _name in _NAMES:
    _withhold(_name)
'''
