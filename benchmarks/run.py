"""Per-step cost of the control loops, as ratios to their floors (printed, never asserted).

    .venv/bin/python benchmarks/run.py [--quick]      (also: make bench)

(1) UR5 computed torque (control.ComputedTorqueController) inside tsidedu.sim.simulate,
    per step, vs the bare pin.rnea + pin.aba calls in a Python loop      target <= 2.5x
(2) IDQPController.solve with active torque limits vs quadprog.solve_qp alone on the
    same arrays, the call a user of quadprog's Python API makes for this program (G = I
    as its own Cholesky factor, a_des, C, b, meq, factorized=True), per call
                                                                         target <= 1.3x
    and, without a target, vs quadprog's routine alone on those arrays (qpgen2_, which
    solve_qp wraps, through tsidedu._quadprog.Workspace: what the controller calls)
(3) the ID-QP-controlled simulation loop vs the computed-torque loop    target <= 2.3x
    (the floor with solve_qp: computed torque plus the bare solve_qp calls, about 1.93x;
    with the routine alone it is printed after the peer tables)

(2) and (3) are also measured for the qp package as it was at commit --before (default
BEFORE; loaded from git as a package of this run): an in-process A/B, old and new
controller taking turns in one process, so that machine load hits both alike.

Each timing is the median of several repeats of this process's CPU time
(time.process_time: the time other processes hold the cores does not count, their
pressure on the caches still does); the two sides of a ratio are measured alternately so
that machine load hits both alike.  The reference (a
1 s quintic of all six joints) is sampled once on the time grid (trajectory.sampled) and
looked up by both loops, so neither pays for evaluating polynomials.  In (3) each joint's torque limit is
its gravity torque along the motion plus half the rest of its computed-torque peak: the
arm can still hold itself, and some limit binds in most steps (the share is printed).
A breakdown of (1) follows the table,
then the peer QP solvers of benchmarks/qp_peers.py on the programs of (2) and (3), and
loop (3) with daqp in place of quadprog.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import statistics
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pinocchio as pin
import qp_peers
import quadprog

from tsidedu._quadprog import Workspace
from tsidedu.control import ComputedTorqueController
from tsidedu.qp import IDQPController
from tsidedu.robots import PinRobot
from tsidedu.sim import simulate
from tsidedu.trajectory import quintic, sampled

DT, KP, KD, TF = 1e-3, 400.0, 40.0, 1.0
ROOT = Path(__file__).resolve().parents[1]


#: the qp package before it called quadprog's routine on preallocated arrays (tsidedu._quadprog.Workspace)
BEFORE = "c2b6faa"
#: its modules in import order (each imports only those before it)
BEFORE_MODULES = ("limits", "result", "program", "solve", "controllers")


def before_qp(rev=BEFORE):
    """The tsidedu.qp package as git has it at ``rev``, loaded as the package ``tsidedu.qp_before``
    of this run (its relative imports find its own modules, the rest of tsidedu is today's), or
    None without git."""
    package = "tsidedu.qp_before"
    sources = {}
    try:
        for name in BEFORE_MODULES:
            sources[name] = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:tsidedu/qp/{name}.py"],
                                           capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    root = importlib.util.module_from_spec(importlib.util.spec_from_loader(package, loader=None, is_package=True))
    sys.modules[package] = root
    for name, source in sources.items():
        module = importlib.util.module_from_spec(importlib.util.spec_from_loader(f"{package}.{name}", loader=None))
        module.__package__ = package
        sys.modules[module.__name__] = module
        exec(compile(source, f"{rev}:tsidedu/qp/{name}.py", "exec"), module.__dict__)
        setattr(root, name, module)
    return root.controllers


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine():
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return [("platform", platform.platform()),
            ("cpu", f"{cpu_model()}, {len(os.sched_getaffinity(0))} usable cores, load average {load}"),
            ("python", platform.python_version()), ("numpy", np.__version__),
            ("pinocchio", pin.__version__), ("quadprog", version("quadprog"))]


def alternate(*runs, repeats):
    """Median per-unit time (us) of each run() -> (seconds, units), the runs taken in turn."""
    times = [[] for _ in runs]
    for _ in range(repeats):
        for f, out in zip(runs, times):
            seconds, units = f()
            out.append(seconds / units * 1e6)
    return [statistics.median(t) for t in times]


def timed(fn, units):
    def run():
        t0 = time.process_time()
        fn()
        return time.process_time() - t0, units
    return run


def setup():
    robot = PinRobot.ur5()
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    qf = q0 + np.array([1.0, -0.6, 0.8, 1.0, 1.2, -1.0])
    return robot, q0, sampled(quintic(q0, qf, TF), TF, DT)


def bench_ct_sim(robot, q0, ref, T, repeats):
    """(1): computed torque in simulate vs bare rnea + aba."""
    model, data = robot.model, robot.data
    steps = int(round(T / DT))
    policy = ComputedTorqueController(robot, KP, KD).policy(ref)

    def bare():
        for k in range(steps):
            tau = pin.rnea(model, data, ref.q[k], ref.qd[k], ref.qdd[k])
            pin.aba(model, data, ref.q[k], ref.qd[k], tau)
    sim = timed(lambda: simulate(robot, policy, q0, np.zeros(6), T, DT), steps)
    return (*alternate(sim, timed(bare, steps), repeats=repeats), policy)


def qp_problems(robot, count, rng):
    """UR5 states whose desired accelerations overrun the URDF torque limits."""
    out = []
    for _ in range(count):
        q, v = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-1, 1, 6)
        out.append((*robot.dynamics(q, v), rng.normal(0.0, 150.0, 6)))
    return out


def bench_qp(robot, repeats, count, rng, before):
    """(2): IDQPController.solve vs quadprog.solve_qp and vs quadprog's routine alone on the arrays the
    controller built (and the old controller)."""
    ctrl = IDQPController(robot, -robot.tau_max, robot.tau_max)
    meq = ctrl._solver.program.meq
    problems = qp_problems(robot, count, rng)
    arrays, active = [], 0
    for M, h, a in problems:
        res = ctrl.solve(M, h, a)
        active += any(res.active[name].any() for name in ("tau_min", "tau_max"))
        arrays.append((ctrl.G, a, ctrl.C.copy(order="F"), ctrl.b.copy()))   # the layout the controller has

    def controller(c):
        def run():
            for M, h, a in problems:
                c.solve(M, h, a)
        return run

    def bare():
        for G, a, C, b in arrays:
            quadprog.solve_qp(G, a, C, b, meq, True)
    spaces = [(Workspace(6, C, b, meq, True), G, a) for G, a, C, b in arrays]

    def routine():
        for ws, G, a in spaces:
            ws.solve(G, a)
    runs = [timed(controller(ctrl), count), timed(bare, count), timed(routine, count)]
    if before is not None:
        runs.append(timed(controller(before.IDQPController(robot, -robot.tau_max, robot.tau_max)), count))
    times = alternate(*runs, repeats=repeats) + [None]
    peers = [(M, -robot.tau_max - h, robot.tau_max - h, a) for M, h, a in problems]
    return times[:4], active / count, peers


def qp_limits(robot, ref, ct_policy, q0):
    """Torque limits of (3): gravity along the motion plus half the rest of the computed-torque peak."""
    peak = np.abs(simulate(robot, ct_policy, q0, np.zeros(6), TF, DT).tau).max(axis=0)
    hold = np.abs([robot.g(q) for q in ref.q]).max(axis=0)
    return hold + 0.5 * (peak - hold)


def bench_qp_sim(robot, q0, ref, T, repeats, ct_policy, before):
    """(3): the ID-QP policy in simulate vs the computed-torque policy, the old controller's, daqp's."""
    steps = int(round(T / DT))
    limit = qp_limits(robot, ref, ct_policy, q0)
    policies = [IDQPController(robot, -limit, limit).policy(ref, KP, KD), ct_policy,
                None if before is None else before.IDQPController(robot, -limit, limit).policy(ref, KP, KD),
                qp_peers.daqp_policy(robot, -limit, limit, ref, KP, KD)]
    runs = [timed(lambda p=p: simulate(robot, p, q0, np.zeros(6), T, DT), steps) for p in policies if p is not None]
    measured = iter(alternate(*runs, repeats=repeats))
    times = [None if p is None else next(measured) for p in policies]
    recorded = IDQPController(robot, -limit, limit).policy(ref, KP, KD, record=True)
    log = simulate(robot, recorded, q0, np.zeros(6), T, DT)
    results = [r for _, r in recorded.results]
    share = np.mean([any(r.active[n].any() for n in ("tau_min", "tau_max")) for r in results])
    peers = []
    for t, q, v in zip(log.t, log.q, log.v):
        M, h = robot.dynamics(q, v)
        q_r, v_r, a_r = ref(t)
        peers.append((M, -limit - h, limit - h, a_r - KD * (v - v_r) - KP * (q - q_r)))
    return times, share, peers


def breakdown(robot, q0, ref, T, repeats, ct_policy):
    """Where a step of (1) goes: each piece alone, per step."""
    model, data = robot.model, robot.data
    steps = int(round(T / DT))
    tau0 = np.zeros(6)
    rows = []
    hold = timed(lambda: simulate(robot, lambda t, q, v: tau0, q0, np.zeros(6), T, DT), steps)
    policy = timed(lambda: [ct_policy(ref.t[k], ref.q[k], ref.qd[k]) for k in range(steps)], steps)
    aba = timed(lambda: [pin.aba(model, data, ref.q[k], ref.qd[k], tau0) for k in range(steps)], steps)
    rnea = timed(lambda: [pin.rnea(model, data, ref.q[k], ref.qd[k], ref.qdd[k]) for k in range(steps)], steps)
    t_hold, t_policy = alternate(hold, policy, repeats=repeats)
    t_aba, t_rnea = alternate(aba, rnea, repeats=repeats)
    rows.append(("simulate, constant-torque policy (integration, logging, aba)", t_hold))
    rows.append(("  of which simulate's own loop (the above less pin.aba)", t_hold - t_aba))
    rows.append(("ComputedTorqueController policy call alone (PD + rnea)", t_policy))
    rows.append(("pin.aba alone", t_aba))
    rows.append(("pin.rnea alone", t_rnea))
    return rows


def print_peers(title, problems, repeats):
    """Print qp_peers.compare's table; returns its rows."""
    print(f"\n{title}")
    rows = qp_peers.compare(problems, repeats)
    base = rows[0][2]
    for name, ver, us, dev in rows:
        if us is None:
            print(f"  {name:<36} not installed")
        else:
            print(f"  {name + ' ' + ver:<36} {us:8.2f} us  {us / base:5.2f}x quadprog  "
                  f"max |a - a_quadprog| {dev:.1e}")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few repeats, short runs (for tests)")
    parser.add_argument("--before", default=BEFORE, help=f"git revision of the old qp package (default {BEFORE})")
    args = parser.parse_args(argv)
    repeats, T, count = (3, 0.2, 50) if args.quick else (15, TF, 400)
    rng = np.random.default_rng(5114)
    robot, q0, ref = setup()

    before = before_qp(args.before)
    t_sim, t_bare, ct_policy = bench_ct_sim(robot, q0, ref, T, repeats)
    (t_ctrl, t_qp, t_routine, t_ctrl_before), active, problems2 = bench_qp(robot, repeats, count, rng, before)
    (t_qpsim, t_ctsim, t_before_sim, t_daqpsim), share, problems3 = bench_qp_sim(
        robot, q0, ref, T, repeats, ct_policy, before)
    rows = [
        ("(1) UR5 computed torque + simulate, per step", t_sim, "bare pin.rnea + pin.aba loop", t_bare, 2.5, ""),
        ("(2) IDQPController.solve, active torque limits", t_ctrl, "quadprog.solve_qp, same arrays", t_qp, 1.3,
         f"limits active in {active:.0%} of the problems"),
        ("    the same calls", t_ctrl, "quadprog's routine alone, same", t_routine, None,
         "qpgen2_ on preallocated arrays (tsidedu._quadprog.Workspace)"),
        ("(3) ID-QP policy + simulate, per step", t_qpsim, "computed torque + simulate", t_ctsim, 2.3,
         f"limits active in {share:.0%} of the steps"),
    ]
    if before is not None:
        label = f"    the qp package at {args.before} (in-process A/B)"
        rows.insert(3, (label, t_ctrl_before, "quadprog.solve_qp, same arrays", t_qp, 1.3, "loaded from git"))
        rows.append((label, t_before_sim, "computed torque + simulate", t_ctsim, 2.3, "loaded from git"))
    if t_daqpsim is not None:
        rows.append(("    the same loop, daqp instead of quadprog", t_daqpsim, "computed torque + simulate",
                     t_ctsim, 2.3, "benchmark only: benchmarks/qp_peers.py"))
    print("machine")
    for key, value in machine():
        print(f"  {key:<10} {value}")
    print(f"\nmedians of {repeats} repeats, microseconds per step (or per QP)"
          f"{'  [--quick: indicative only]' if args.quick else ''}\n")
    head = ("benchmark", "us", "baseline", "us", "ratio", "target", "met")
    widths = (48, 8, 32, 8, 7, 7, 4)
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    for name, t, base, tb, target, note in rows:
        ratio = t / tb
        cells = (name, f"{t:.2f}", base, f"{tb:.2f}", f"{ratio:.2f}x", "-" if target is None else f"<={target}x",
                 "-" if target is None else "yes" if ratio <= target else "no")
        print("  ".join(c.ljust(w) for c, w in zip(cells, widths)) + (f"  {note}" if note else ""))
    print("\nbreakdown of (1), microseconds per step")
    for name, t in breakdown(robot, q0, ref, T, repeats, ct_policy):
        print(f"  {name:<64} {t:8.2f}")
    print_peers("peer QP solvers on the programs of (2), per QP (benchmarks/qp_peers.py)", problems2, repeats)
    rows3 = print_peers("peer QP solvers on the programs of (3), per QP", problems3, repeats)
    print(f"\nfloor of (3), computed torque plus one QP a step on the programs of (3): quadprog's routine alone "
          f"{(t_ctsim + rows3[1][2]) / t_ctsim:.2f}x, quadprog.solve_qp {(t_ctsim + rows3[0][2]) / t_ctsim:.2f}x "
          f"(indicative: timed apart from the loop)")


if __name__ == "__main__":
    main()
