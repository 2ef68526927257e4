"""``tsidedu validate --draws N``: are the hidden tests fair to the model solution over many draws?

Hidden test cells draw fresh random inputs at every run (``random_state()``), so one passing
``validate`` says little about a test that fails the model solution one draw in twenty. Here each
solution notebook runs top to bottom in one kernel, and every test cell is executed ``N`` times
in place (right where it stands, with the state the cells above it left), each time with new
draws. Per test cell the report gives the runs that failed (with the first message) and the worst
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

__all__ = ["CellDraws", "run_draws", "validate_draws", "SETUP"]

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
        compare = messages._compare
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
        if name.startswith("tsidedu.grading") and getattr(module, "_compare", None) is compare:
            module._compare = probe
    return state, True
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


def _execute(kc, code, timeout=CELL_TIMEOUT):
    """Run ``code`` in the kernel; "" if it passed, else the error (or stderr, which nbgrader scores 0)."""
    errors, stderr = [], []

    def hook(msg):
        content = msg["content"]
        if msg["msg_type"] == "error":
            errors.append(f"{content['ename']}: {content['evalue']}")
        elif msg["msg_type"] == "stream" and content.get("name") == "stderr":
            stderr.append(content.get("text", ""))

    reply = kc.execute_interactive(code, store_history=False, timeout=timeout, output_hook=hook)
    if reply["content"]["status"] != "ok":
        return errors[0] if errors else f"{reply['content'].get('ename', 'error')}: " \
                                        f"{reply['content'].get('evalue', '')}"
    return ("wrote to stderr: " + "".join(stderr).strip()[:200]) if stderr else ""


def _value(kc, expression):
    """The repr of ``expression`` evaluated in the kernel (via user_expressions)."""
    reply = kc.execute_interactive("", store_history=False, user_expressions={"x": expression}, timeout=60,
                                   output_hook=lambda msg: None)
    out = reply["content"]["user_expressions"]["x"]
    return out["data"]["text/plain"] if out.get("status") == "ok" else None


def run_draws(path, draws, seed=None):
    """Execute the notebook at ``path`` with each test cell run ``draws`` times in place.

    Returns ``([CellDraws], [(cell index, error)] of other cells, margins observable, seconds)``.
    """
    from jupyter_client.manager import start_new_kernel

    from .execute import is_test

    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"draws must be a positive integer, got {draws!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tsidedu-draws-") as tmp:
        work = Path(tmp) / path.parent.name
        shutil.copytree(path.parent, work, ignore=shutil.ignore_patterns(".ipynb_checkpoints", "*.ipynb"))
        env = dict(os.environ, MPLBACKEND="Agg", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        km, kc = start_new_kernel(kernel_name="python3", cwd=str(work), env=env, stderr=subprocess.DEVNULL)
        try:
            _execute(kc, SETUP + f"\n_tsidedu_state, _tsidedu_margins = _tsidedu_draws({seed!r})\n")
            observable = _value(kc, "_tsidedu_margins") == "True"
            cells, errors = [], []
            for index, cell in enumerate(nb.cells):
                if cell.cell_type != "code":
                    continue
                if not is_test(cell):
                    why = _execute(kc, cell.source)
                    if why:
                        errors.append((index, why))
                    continue
                result = CellDraws(cell.metadata.nbgrader.get("grade_id", f"cell {index}"))
                t0 = time.perf_counter()
                for run in range(draws):
                    _execute(kc, f"_tsidedu_state.update(cell={index}, run={run}, calls=0, margin=None)")
                    why = _execute(kc, cell.source)
                    margin = _value(kc, "_tsidedu_state['margin']")
                    result.runs.append((why, None if margin in (None, "None") else float(margin)))
                result.seconds = time.perf_counter() - t0
                cells.append(result)
        finally:
            kc.stop_channels()
            km.shutdown_kernel(now=True)
    return cells, errors, observable, time.perf_counter() - start


def validate_draws(course="course", lectures=(), draws=20, seed=None):
    """``tsidedu validate --draws N [--seed S]``: print per lecture and test cell; 0, or 1 on any failure."""
    from .course import load, pick, rel

    c = load(course)
    bad = 0
    for a in pick(c, lectures):
        path = c.notebook(c.source, a)
        if not path.is_file():
            raise ValueError(f"{rel(path)} is missing: expected the solution notebook of {a}")
        cells, errors, observable, seconds = run_draws(path, draws, seed)
        bad += print_draws(a, cells, errors, observable, seconds, draws, seed)
    print("validate --draws: OK" if not bad else f"validate --draws: {bad} test cell(s) or cell(s) FAILED")
    return 1 if bad else 0


def print_draws(lecture, cells, errors, observable, seconds, draws, seed):
    """One lecture's lines; returns the number of failing test cells and other cells that raised."""
    mode = f"seed {seed}" if seed is not None else "fresh draws"
    print(f"{lecture}: {len(cells)} test cells x {draws} runs ({mode}), {seconds:.1f} s"
          + ("" if observable else " (margins not observable: the tolerance check was not found)"))
    width = max([len("test cell")] + [len(c.grade_id) for c in cells])
    for c in cells:
        margin = "-" if c.worst_margin is None else f"{c.worst_margin:.3g}"
        fails = c.failures
        line = (f"  {c.grade_id:<{width}}  {len(c.runs) - len(fails):>3}/{len(c.runs)} pass  worst margin "
                f"{margin:>8}  {c.seconds / max(len(c.runs), 1):.2f} s/run")
        if fails:
            line += f"  FAILED runs {', '.join(str(r) for r, _ in fails[:10])}: {fails[0][1][:160]}"
        print(line)
    for index, why in errors:
        print(f"  cell {index} raised {why[:160]}")
    return sum(1 for c in cells if c.failures) + len(errors)
