"""``tsidedu validate --draws N``: are the hidden tests fair to the model solution over many draws?

Hidden test cells draw fresh random inputs at every run (``random_state()``), so one passing
``validate`` says little about a test that fails the model solution one draw in twenty. Here
each solution notebook runs in one kernel, once, and each test cell is judged ``N`` times
right where it stands, each time with new draws, the way ``tsidedu grade`` judges it
(:mod:`tsidedu.instructor.verdict`): in a fresh namespace holding only the names the cell
reads without binding them (:func:`~tsidedu.instructor.source.free_names`) -- the values
the lecture's own cells assign rebuilt by that assignment
(:func:`~tsidedu.instructor.source.instructor_values`), plain data copied, the rest (the
answers) the notebook's own objects -- executed by the grader's own ``execute_source``, the
test's stderr counted as its stdout. So the test cell's bindings never reach the notebook,
and the judge drawn is the one that grades.

A draw costs what the judge costs (a closed-loop simulation of the model policy for the
behavioural tests); the notebook is not executed again. Of the notebook only the answer
cells, the test cells and the worked examples these read from are run
(:func:`cells_to_run`): a cell that only plots or prints what others computed is skipped.

Per test cell the report gives the runs that failed (with the first message) and the worst
margin: the largest ``|got - expected| / (atol + rtol |expected|)`` over the cell's tolerance
comparisons (those of ``check_function`` and ``check_value``; 1 is the limit). Cells that judge
by behaviour (tracking bounds, thresholds) report failures only: their margin is shown as ``-``.

``seed`` (``--seed S``): every unseeded ``numpy.random.default_rng()`` in the kernel -- which is
what ``random_state()`` of a hidden test calls -- is seeded from ``(S, test cell, run, call)``,
so a run is reproducible (CI), and still different for every run and cell. The kernel is the
instructor's own (not sandboxed): it runs the solutions, with the whole package.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

__all__ = ["CellDraws", "LectureDraws", "run_draws", "cells_to_run", "validate_draws", "print_draws", "SETUP"]

CELL_TIMEOUT = 300.0        # s per cell execution

#: run once in the kernel: the seeding of unseeded generators and the margin probe on the tolerance check
SETUP = r'''
def _tsidedu_draws(seed):
    import sys
    import numpy as np
    import numpy.random as npr

    state = {"cell": 0, "run": 0, "calls": 0, "margin": None}
    if seed is not None:
        fresh = npr.default_rng

        def default_rng(s=None):
            if s is None:
                state["calls"] += 1
                s = npr.SeedSequence([seed, state["cell"], state["run"], state["calls"]])
            return fresh(s)

        npr.default_rng = default_rng
    try:
        import tsidedu.grading.messages as messages
        compare = messages.compare
    except (ImportError, AttributeError):
        return state, False

    def probe(got, expected, rtol, atol, *rest):
        if not isinstance(expected, tuple):
            try:
                g, e = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
                if g.shape == e.shape and e.size:
                    with np.errstate(all="ignore"):          # the probe never writes to stderr
                        err, tol = np.abs(g - e), atol + rtol * np.abs(e)
                        ratio = np.where(tol > 0, err / np.where(tol > 0, tol, 1.0), np.where(err > 0, np.inf, 0.0))
                    r = float(np.nanmax(ratio)) if np.isfinite(ratio).any() or np.isinf(ratio).any() else None
                    if r is not None:
                        state["margin"] = r if state["margin"] is None else max(state["margin"], r)
            except (TypeError, ValueError):
                pass
        return compare(got, expected, rtol, atol, *rest)

    for name, module in list(sys.modules.items()):
        if name.startswith("tsidedu.grading") and getattr(module, "compare", None) is compare:
            module.compare = probe
    return state, True


def _tsidedu_judge(source, names, lecture, solutions):
    """Judge a test cell as the grader does: a fresh namespace of the names it reads, its stderr as stdout."""
    import builtins
    import contextlib
    import copy
    import sys

    import numpy as np

    from tsidedu.instructor.source import instructor_values
    from tsidedu.instructor.verdict import execute_source

    try:
        own = instructor_values(lecture, names, solutions)
    except (OSError, ValueError):
        own = {}
    notebook = globals()
    namespace = {"__name__": "__main__", "__builtins__": builtins}
    for name in names:
        if name in notebook and name not in own:
            value = notebook[name]
            if isinstance(value, (list, tuple, dict, set, np.ndarray)):     # plain data crosses as a copy
                with contextlib.suppress(Exception):
                    value = copy.deepcopy(value)
            namespace[name] = value
    namespace.update(own)
    with contextlib.redirect_stderr(sys.stdout):
        execute_source(source, namespace)
'''


@dataclass
class CellDraws:
    """One test cell's ``runs``: per run, (failure message or "", margin or None)."""

    grade_id: str
    runs: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def failures(self):
        return [(i + 1, why) for i, (why, _) in enumerate(self.runs) if why]

    @property
    def worst_margin(self):
        margins = [m for _, m in self.runs if m is not None]
        return max(margins) if margins else None


@dataclass
class LectureDraws:
    """One notebook's draws: its test cells, the other cells that raised ``(cell index, error)``,
    whether margins were observable, and the seconds (wall) of the whole run and of the notebook's
    own cells, and the kernel's CPU seconds."""

    lecture: str
    draws: int
    seed: int | None
    cells: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    observable: bool = False
    seconds: float = 0.0
    notebook_seconds: float = 0.0
    cpu_seconds: float = 0.0

    @property
    def failures(self):
        """Failing test cells and other cells that raised."""
        return sum(1 for c in self.cells if c.failures) + len(self.errors)


def _execute(kc, code, timeout=CELL_TIMEOUT):
    """Run ``code`` in the kernel; "" if it passed, else the error.

    Text on stderr is no failure: the grader shows a test's stderr as its stdout, and nbgrader
    scores only a test cell.
    """
    errors = []

    def hook(msg):
        if msg["msg_type"] == "error":
            errors.append(f"{msg['content']['ename']}: {msg['content']['evalue']}")

    reply = kc.execute_interactive(code, store_history=False, timeout=timeout, output_hook=hook)
    if reply["content"]["status"] != "ok":
        return errors[0] if errors else f"{reply['content'].get('ename', 'error')}: " \
                                        f"{reply['content'].get('evalue', '')}"
    return ""


def _value(kc, expression):
    """The repr of ``expression`` evaluated in the kernel (via user_expressions)."""
    reply = kc.execute_interactive("", store_history=False, user_expressions={"x": expression}, timeout=60,
                                   output_hook=lambda msg: None)
    out = reply["content"]["user_expressions"]["x"]
    return out["data"]["text/plain"] if out.get("status") == "ok" else None


def cells_to_run(nb):
    """Indexes of the code cells a draw needs: answers, tests, and the worked examples they read.

    Walking back from the last cell, a worked example is kept when it binds a name (assigns,
    imports, defines, or changes in place: ``x[i] = ...``, ``x.attr = ...``, ``x.method(...)``
    as a statement, unless ``x`` is only ever bound by imports: ``plt.plot(...)``) that a kept
    cell after it reads; a cell that cannot be parsed, or that imports ``*``, is kept. The rest
    (plots, prints, demonstrations) is skipped.
    """
    from .execute import is_test

    names = {i: _names(c.source) for i, c in enumerate(nb.cells) if c.cell_type == "code"}
    parsed = [n for n in names.values() if n is not None]
    imported = set().union(*(n.imported for n in parsed)) - set().union(*(n.bound - n.imported for n in parsed))
    keep, needed = [], set()
    for index in sorted(names, reverse=True):
        cell, n = nb.cells[index], names[index]
        graded = is_test(cell) or cell.get("metadata", {}).get("nbgrader", {}).get("solution", False)
        if graded or n is None or (n.bound | (n.changed - imported)) & needed:
            keep.append(index)
            needed |= n.read if n is not None else set()
    return sorted(keep)


@dataclass(frozen=True)
class _CellNames:
    bound: frozenset        # assigned, imported, defined at top level
    imported: frozenset     # of those, bound by an import
    changed: frozenset      # changed in place at top level
    read: frozenset         # needed from the cells before


def _names(source):
    """The global names of a cell's code (IPython magics left out), None if it does not parse.

    ``read``: the names the cell needs from before it: read at top level before the cell binds them
    (or never bound there), and the globals its functions read that the cell does not bind.
    """
    import ast
    import symtable

    code = "\n".join(line for line in source.splitlines() if not line.lstrip().startswith(("%", "!")))
    try:
        tree, table = ast.parse(code), symtable.symtable(code, "<cell>", "exec")
    except SyntaxError:
        return None
    if any(isinstance(n, ast.ImportFrom) and any(a.name == "*" for a in n.names) for n in ast.walk(tree)):
        return None
    bound = {s.get_name() for s in table.get_symbols() if s.is_assigned() or s.is_imported() or s.is_namespace()}
    first_read, first_bound = _first_uses(tree)
    read = {name for name, at in first_read.items() if at < first_bound.get(name, float("inf"))}
    stack = list(table.get_children())
    while stack:                                 # functions and classes read globals when they run
        child = stack.pop()
        stack += child.get_children()
        read.update(s.get_name() for s in child.get_symbols()
                    if s.is_global() and s.is_referenced() and s.get_name() not in bound)
        bound.update(s.get_name() for s in child.get_symbols() if s.is_declared_global() and s.is_assigned())
    changed = set()
    for node in tree.body:                       # changed in place at top level: x[i] = ..., x.a = ..., x.m(...)
        targets = (node.targets if isinstance(node, ast.Assign) else [node.target]
                   if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else
                   [node.value.func] if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) else [])
        for target in targets:
            while isinstance(target, (ast.Attribute, ast.Subscript)):
                target = target.value
                if isinstance(target, ast.Name):
                    changed.add(target.id)
    imported = {s.get_name() for s in table.get_symbols() if s.is_imported()}
    return _CellNames(frozenset(bound), frozenset(imported), frozenset(changed), frozenset(read))


def _first_uses(tree):
    """``({name: first read}, {name: first binding})`` in evaluation order at the cell's top level
    (function, class, lambda and comprehension bodies are their own scopes): ``x = f(x)`` and
    ``x += 1`` read ``x`` before they bind it."""
    import ast
    import itertools

    first_read, first_bound, clock = {}, {}, itertools.count()

    def note(table, name):
        table.setdefault(name, next(clock))

    def visit(node):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            for child in [*node.decorator_list, *getattr(node, "bases", [])]:
                visit(child)
            if not isinstance(node, ast.ClassDef):
                for default in [*node.args.defaults, *node.args.kw_defaults]:
                    if default is not None:
                        visit(default)
            note(first_bound, node.name)
        elif isinstance(node, ast.Lambda):
            for default in [*node.args.defaults, *node.args.kw_defaults]:
                if default is not None:
                    visit(default)
        elif isinstance(node, (ast.ListComp, ast.SetComp, ast.DictComp, ast.GeneratorExp)):
            visit(node.generators[0].iter)        # evaluated in the cell's scope; the rest is the comprehension's
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign, ast.NamedExpr)):
            if getattr(node, "value", None) is not None:
                visit(node.value)
            if isinstance(node, ast.AugAssign) and isinstance(node.target, ast.Name):
                note(first_read, node.target.id)
            for target in getattr(node, "targets", None) or [node.target]:
                visit(target)
        elif isinstance(node, (ast.For, ast.AsyncFor)):
            visit(node.iter)
            visit(node.target)
            for child in [*node.body, *node.orelse]:
                visit(child)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                note(first_bound, (alias.asname or alias.name).split(".")[0])
        elif isinstance(node, ast.Name):
            note(first_read if isinstance(node.ctx, ast.Load) else first_bound, node.id)
        else:
            for child in ast.iter_child_nodes(node):
                visit(child)

    visit(tree)
    return first_read, first_bound


def run_draws(path, draws, seed=None):
    """Run the notebook at ``path`` once (:func:`cells_to_run`) and judge each test cell ``draws`` times.

    Returns a :class:`LectureDraws`.
    """
    import psutil
    from jupyter_client.manager import start_new_kernel

    from .execute import is_test
    from .source import free_names

    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"draws must be a positive integer, got {draws!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    path = Path(path).resolve()
    nb = nbformat.read(path, as_version=4)
    out = LectureDraws(path.parent.name, draws, seed)
    solutions = str(path.parent.parent)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tsidedu-draws-") as tmp:
        work = Path(tmp) / path.parent.name
        shutil.copytree(path.parent, work, ignore=shutil.ignore_patterns(".ipynb_checkpoints", "*.ipynb"))
        env = dict(os.environ, MPLBACKEND="Agg", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        km, kc = start_new_kernel(kernel_name="python3", cwd=str(work), env=env, stderr=subprocess.DEVNULL)
        try:
            kernel = psutil.Process(km.provisioner.pid)
            _execute(kc, SETUP + f"\n_tsidedu_state, _tsidedu_margins = _tsidedu_draws({seed!r})\n")
            out.observable = _value(kc, "_tsidedu_margins") == "True"
            for index in cells_to_run(nb):
                cell = nb.cells[index]
                if not is_test(cell):
                    t0 = time.perf_counter()
                    why = _execute(kc, cell.source)
                    out.notebook_seconds += time.perf_counter() - t0
                    if why:
                        out.errors.append((index, why))
                    continue
                result = CellDraws(cell.metadata.nbgrader.get("grade_id", f"cell {index}"))
                judge = f"_tsidedu_judge({cell.source!r}, {free_names(cell.source)!r}, {out.lecture!r}, {solutions!r})"
                t0 = time.perf_counter()
                for run in range(draws):
                    _execute(kc, f"_tsidedu_state.update(cell={index}, run={run}, calls=0, margin=None)")
                    why = _execute(kc, judge)
                    margin = _value(kc, "_tsidedu_state['margin']")
                    result.runs.append((why, None if margin in (None, "None") else float(margin)))
                result.seconds = time.perf_counter() - t0
                out.cells.append(result)
            times = kernel.cpu_times()
            out.cpu_seconds = times.user + times.system
        finally:
            kc.stop_channels()
            km.shutdown_kernel(now=True)
    out.seconds = time.perf_counter() - start
    return out


def validate_draws(course="course", lectures=(), draws=20, seed=None):
    """``tsidedu validate --draws N [--seed S]``: print per lecture and test cell; 0, or 1 on any failure."""
    from .course import load, pick, rel

    c = load(course)
    bad = 0
    for a in pick(c, lectures):
        path = c.notebook(c.source, a)
        if not path.is_file():
            raise ValueError(f"{rel(path)} is missing: expected the solution notebook of {a}")
        result = run_draws(path, draws, seed)
        print_draws(result)
        bad += result.failures
    print("validate --draws: OK" if not bad else f"validate --draws: {bad} test cell(s) or cell(s) FAILED")
    return 1 if bad else 0


def print_draws(result):
    """One lecture's lines (a :class:`LectureDraws`)."""
    r = result
    mode = f"seed {r.seed}" if r.seed is not None else "fresh draws"
    print(f"{r.lecture}: {len(r.cells)} test cells x {r.draws} runs ({mode}), {r.seconds:.1f} s "
          f"(notebook {r.notebook_seconds:.1f} s; kernel CPU {r.cpu_seconds:.1f} s)"
          + ("" if r.observable else " (margins not observable: the tolerance check was not found)"))
    width = max([len("test cell")] + [len(c.grade_id) for c in r.cells])
    for c in r.cells:
        margin = "-" if c.worst_margin is None else f"{c.worst_margin:.3g}"
        fails = c.failures
        line = (f"  {c.grade_id:<{width}}  {len(c.runs) - len(fails):>3}/{len(c.runs)} pass  worst margin "
                f"{margin:>8}  {c.seconds / max(len(c.runs), 1):.2f} s/run")
        if fails:
            line += f"  FAILED runs {', '.join(str(run) for run, _ in fails[:10])}: {fails[0][1][:160]}"
        print(line)
    for index, why in r.errors:
        print(f"  cell {index} raised {why[:160]}")
