"""Peer QP solvers on the programs of benchmarks/run.py (benchmark only: tsidedu uses quadprog).

Each solver gets the ID program of Del Prete, *Joint-Space Control*, eqs. (7)-(10),

    minimise 1/2 a^T a - a_des^T a   subject to   tau_min - h <= M a <= tau_max - h,

in the form its Python API takes, built before the clock starts, so that a row times the
solver call alone:

* quadprog (Goldfarb-Idnani dual active set, C): one-sided columns C = [M; -M]^T,
  b = [lo; -hi], G = I passed as its own Cholesky factor (``factorized=True``), the call a
  user of quadprog's Python API makes;
* quadprog's routine alone (``qpgen2_``, which ``solve_qp`` wraps) on arrays allocated once,
  through :class:`tsidedu._quadprog.Workspace`, as IDQPController calls it: the same
  numbers without the wrapper's per-call copies;
* daqp (dual active set, C; https://github.com/darnstrom/daqp): two-sided rows
  ``blower <= M a <= bupper``, ``daqp.solve(H, f, A, bupper, blower, sense)``;
* proxsuite (ProxQP, proximal augmented Lagrangian, C++): a ``proxqp.dense.QP`` built once,
  then ``update(g, C, l, u)`` and ``solve()`` per problem, as a control loop would use it,
  with ``eps_abs = 1e-9``.

Solvers that are not installed are listed as such; none is imported by the package.
"""
from __future__ import annotations

import statistics
import time
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

import numpy as np
import quadprog

from tsidedu._quadprog import Workspace


def _quadprog(M, lo, hi):
    G, C, b = np.eye(M.shape[0]), np.vstack([M, -M]).T.copy(order="F"), np.concatenate([lo, -hi])
    return lambda a: quadprog.solve_qp(G, a, C, b, 0, True)[0]


def _routine(M, lo, hi):
    CT, G = np.vstack([M, -M]), np.eye(M.shape[0])
    ws = Workspace(M.shape[0], CT.T, np.concatenate([lo, -hi]), 0, True)
    return lambda a: ws.solve(G, a)


def _daqp(M, lo, hi):
    daqp = import_module("daqp")
    H, A, sense = np.eye(M.shape[0]), np.ascontiguousarray(M), np.zeros(M.shape[0], dtype=np.intc)
    return lambda a: daqp.solve(H, -a, A, hi, lo, sense)[0]


def _proxsuite():
    dense = import_module("proxsuite").proxqp.dense
    qps = {}

    def build(M, lo, hi):
        n = M.shape[0]
        if n not in qps:
            qp = dense.QP(n, 0, n)
            qp.settings.eps_abs, qp.settings.verbose = 1e-9, False
            qp.init(np.eye(n), np.zeros(n), None, None, M, lo, hi)
            qps[n] = qp
        qp = qps[n]

        def solve(a):
            qp.update(g=-a, C=M, l=lo, u=hi)
            qp.solve()
            return qp.results.x
        return solve
    return build


def solvers():
    """[(name, version or None if not installed, build(M, lo, hi) -> (a_des -> a))], quadprog first."""
    out = [("quadprog.solve_qp", version("quadprog"), _quadprog),
           ("quadprog qpgen2_ (Workspace)", version("quadprog"), _routine)]
    for name, dist, build in (("daqp.solve", "daqp", lambda: _daqp),
                              ("proxsuite proxqp.dense.QP", "proxsuite", _proxsuite)):
        try:
            out.append((name, version(dist), build()))
        except (ImportError, PackageNotFoundError):
            out.append((name, None, None))
    return out


def compare(problems, repeats):
    """Median time per QP (us) of each installed solver on ``problems`` [(M, lo, hi, a_des)], run
    alternately, and the largest deviation of its solutions from quadprog's.

    Returns [(name, version, us or None, max |a - a_quadprog| or None)].
    """
    table = solvers()
    calls = [[build(M, lo, hi) for M, lo, hi, _ in problems] if ver else None for _, ver, build in table]
    wants = [a for *_, a in problems]
    reference = [solve(a) for solve, a in zip(calls[0], wants)]
    times = [[] for _ in table]
    for _ in range(repeats):
        for k, solve_all in enumerate(calls):
            if solve_all is None:
                continue
            t0 = time.process_time()
            for solve, a in zip(solve_all, wants):
                solve(a)
            times[k].append((time.process_time() - t0) / len(problems) * 1e6)
    rows = []
    for (name, ver, _), solve_all, t in zip(table, calls, times):
        if solve_all is None:
            rows.append((name, None, None, None))
            continue
        dev = max(float(np.abs(solve(a) - x).max()) for solve, a, x in zip(solve_all, wants, reference))
        rows.append((name, ver, statistics.median(t), dev))
    return rows


def daqp_policy(robot, tau_min, tau_max, reference, Kp, Kd):
    """The ID-QP policy of IDQPController.policy with daqp in place of quadprog (benchmark only).

    PD on ``reference(t) -> (q, v, a)`` (Del Prete, Joint-Space Control, eq. (2)), M and h from
    ``robot.dynamics``, daqp on the two-sided rows, tau = M a + h; None if daqp is missing.
    """
    try:
        daqp = import_module("daqp")
    except ImportError:
        return None
    n = robot.nv
    H, sense = np.eye(n), np.zeros(n, dtype=np.intc)

    def policy(t, q, v):
        q_r, v_r, a_r = reference(t)
        a_des = a_r - Kd * (v - v_r) - Kp * (q - q_r)
        M, h = robot.dynamics(q, v)
        a, _, flag, _ = daqp.solve(H, -a_des, M, tau_max - h, tau_min - h, sense)
        if flag < 1:
            raise ValueError(f"daqp: exit flag {flag} at t={t}")
        return M @ a + h
    return policy
