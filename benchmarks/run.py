"""Per-step cost of the control loops, as ratios to their floors (printed, never asserted).

    .venv/bin/python benchmarks/run.py [--quick]      (also: make bench)

(1) UR5 computed torque (control.ComputedTorqueController) inside tsidedu.sim.simulate,
    per step, vs the bare pin.rnea + pin.aba calls in a Python loop      target <= 2.5x
(2) IDQPController.solve with active torque limits vs quadprog.solve_qp alone on the
    same arrays (G, a_des, C, b), per call                               target <= 1.3x
(3) the ID-QP-controlled simulation loop vs the computed-torque loop    target <= 2x

Each timing is the median of several repeats (time.perf_counter); the two sides of a
ratio are measured alternately so that machine load hits both alike.  The reference (a
1 s quintic of all six joints) is sampled once on the time grid and looked up by both
loops, so neither pays for evaluating polynomials.  In (3) each joint's torque limit is
its gravity torque along the motion plus half the rest of its computed-torque peak: the
arm can still hold itself, and some limit binds in most steps (the share is printed).
A breakdown of (1) follows the table.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pinocchio as pin
import quadprog

from tsidedu.control import ComputedTorqueController
from tsidedu.qp import IDQPController
from tsidedu.robots import PinRobot
from tsidedu.sim import simulate
from tsidedu.trajectory import quintic

DT, KP, KD, TF = 1e-3, 400.0, 40.0, 1.0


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


def alternate(a, b, repeats):
    """Median per-unit time (us) of a() and b(), each returning (seconds, units), run alternately."""
    ta, tb = [], []
    for _ in range(repeats):
        for f, out in ((a, ta), (b, tb)):
            seconds, units = f()
            out.append(seconds / units * 1e6)
    return statistics.median(ta), statistics.median(tb)


def timed(fn, units):
    def run():
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0, units
    return run


class Lookup:
    """The reference sampled on the simulation grid t_k = k dt: t -> (q, v, a) by index."""

    def __init__(self, traj):
        self.t = np.arange(int(round(TF / DT)) + 1) * DT
        self.Q, self.V, self.A = (np.ascontiguousarray(x) for x in traj(self.t))

    def __call__(self, t):
        k = int(t / DT + 0.5)
        return self.Q[k], self.V[k], self.A[k]


def setup():
    robot = PinRobot.ur5()
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    qf = q0 + np.array([1.0, -0.6, 0.8, 1.0, 1.2, -1.0])
    return robot, q0, Lookup(quintic(q0, qf, TF))


def bench_ct_sim(robot, q0, ref, T, repeats):
    """(1): computed torque in simulate vs bare rnea + aba."""
    model, data = robot.model, robot.data
    steps = int(round(T / DT))
    policy = ComputedTorqueController(robot, KP, KD).policy(ref)

    def bare():
        for k in range(steps):
            tau = pin.rnea(model, data, ref.Q[k], ref.V[k], ref.A[k])
            pin.aba(model, data, ref.Q[k], ref.V[k], tau)
    sim = timed(lambda: simulate(robot, policy, q0, np.zeros(6), T, DT), steps)
    return (*alternate(sim, timed(bare, steps), repeats), policy)


def qp_problems(robot, count, rng):
    """UR5 states whose desired accelerations overrun the URDF torque limits."""
    model, data = robot.model, robot.data
    out = []
    for _ in range(count):
        q, v = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-1, 1, 6)
        out.append((pin.crba(model, data, q), pin.nonLinearEffects(model, data, q, v),
                    rng.normal(0.0, 150.0, 6)))
    return out


def bench_qp(robot, repeats, count, rng):
    """(2): IDQPController.solve vs quadprog.solve_qp on the arrays the controller built."""
    ctrl = IDQPController(robot, -robot.tau_max, robot.tau_max)
    problems = qp_problems(robot, count, rng)
    arrays, active = [], 0
    for M, h, a in problems:
        res = ctrl.solve(M, h, a)
        active += any(res.active[name].any() for name in ("tau_min", "tau_max"))
        arrays.append((ctrl.G, a, ctrl.C.copy(), ctrl.b.copy()))

    def controller():
        for M, h, a in problems:
            ctrl.solve(M, h, a)

    def bare():
        for G, a, C, b in arrays:
            quadprog.solve_qp(G, a, C, b)
    t_ctrl, t_bare = alternate(timed(controller, count), timed(bare, count), repeats)
    return t_ctrl, t_bare, active / count


def bench_qp_sim(robot, q0, ref, T, repeats, ct_policy):
    """(3): the ID-QP policy in simulate vs the computed-torque policy."""
    steps = int(round(T / DT))
    peak = np.abs(simulate(robot, ct_policy, q0, np.zeros(6), TF, DT).tau).max(axis=0)
    hold = np.abs([robot.g(q) for q in ref.Q]).max(axis=0)
    limit = hold + 0.5 * (peak - hold)
    ctrl = IDQPController(robot, -limit, limit)
    policy = ctrl.policy(ref, KP, KD)
    qp_sim = timed(lambda: simulate(robot, policy, q0, np.zeros(6), T, DT), steps)
    ct_sim = timed(lambda: simulate(robot, ct_policy, q0, np.zeros(6), T, DT), steps)
    t_qp, t_ct = alternate(qp_sim, ct_sim, repeats)
    recorded = IDQPController(robot, -limit, limit).policy(ref, KP, KD, record=True)
    simulate(robot, recorded, q0, np.zeros(6), T, DT)
    share = np.mean([any(r.active[n].any() for n in ("tau_min", "tau_max")) for _, r in recorded.results])
    return t_qp, t_ct, share


def breakdown(robot, q0, ref, T, repeats, ct_policy):
    """Where a step of (1) goes: each piece alone, per step."""
    model, data = robot.model, robot.data
    steps = int(round(T / DT))
    tau0 = np.zeros(6)
    rows = []
    hold = timed(lambda: simulate(robot, lambda t, q, v: tau0, q0, np.zeros(6), T, DT), steps)
    policy = timed(lambda: [ct_policy(ref.t[k], ref.Q[k], ref.V[k]) for k in range(steps)], steps)
    aba = timed(lambda: [pin.aba(model, data, ref.Q[k], ref.V[k], tau0) for k in range(steps)], steps)
    rnea = timed(lambda: [pin.rnea(model, data, ref.Q[k], ref.V[k], ref.A[k]) for k in range(steps)], steps)
    t_hold, t_policy = alternate(hold, policy, repeats)
    t_aba, t_rnea = alternate(aba, rnea, repeats)
    rows.append(("simulate, constant-torque policy (integration, logging, aba)", t_hold))
    rows.append(("  of which simulate's own loop (the above less pin.aba)", t_hold - t_aba))
    rows.append(("ComputedTorqueController policy call alone (PD + rnea)", t_policy))
    rows.append(("pin.aba alone", t_aba))
    rows.append(("pin.rnea alone", t_rnea))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few repeats, short runs (for tests)")
    args = parser.parse_args(argv)
    repeats, T, count = (3, 0.2, 50) if args.quick else (15, TF, 400)
    rng = np.random.default_rng(5114)
    robot, q0, ref = setup()

    t_sim, t_bare, ct_policy = bench_ct_sim(robot, q0, ref, T, repeats)
    t_ctrl, t_qp, active = bench_qp(robot, repeats, count, rng)
    t_qpsim, t_ctsim, share = bench_qp_sim(robot, q0, ref, T, repeats, ct_policy)
    rows = [
        ("(1) UR5 computed torque + simulate, per step", t_sim, "bare pin.rnea + pin.aba loop", t_bare, 2.5, ""),
        ("(2) IDQPController.solve, active torque limits", t_ctrl, "quadprog.solve_qp, same arrays", t_qp, 1.3,
         f"limits active in {active:.0%} of the problems"),
        ("(3) ID-QP policy + simulate, per step", t_qpsim, "computed torque + simulate", t_ctsim, 2.0,
         f"limits active in {share:.0%} of the steps"),
    ]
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
        cells = (name, f"{t:.2f}", base, f"{tb:.2f}", f"{ratio:.2f}x", f"<={target}x",
                 "yes" if ratio <= target else "no")
        print("  ".join(c.ljust(w) for c, w in zip(cells, widths)) + (f"  {note}" if note else ""))
    print("\nbreakdown of (1), microseconds per step")
    for name, t in breakdown(robot, q0, ref, T, repeats, ct_policy):
        print(f"  {name:<64} {t:8.2f}")


if __name__ == "__main__":
    main()
