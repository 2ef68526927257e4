"""Judges of lecture 03's tests (Module 7, lecture 6, Lyapunov's method; Mathiassen, Motion control, section 8.5.1):
V(t) along simulations of the 2R and the pendulum's energy levels, each taking the answer first."""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from tsidedu.control import pd_gravity
from tsidedu.grading.checks import check_value
from tsidedu.lyapunov import pd_lyapunov, pendulum_energy
from tsidedu.sim import simulate
from tsidedu.trajectory import quintic


def tracking_run(robot, qa, qb, T, offset, Kp, Kd, T_sim=0.6, dt=1e-3):
    """PD + gravity compensation (Mathiassen, eq. 8.51, on the tracking error) along the quintic qa -> qb in T s,
    from qa + offset at rest, RK4 at ``dt``: the log, the reference at each sample, and the numerical dV/dt of
    V = 1/2 v^T M v + 1/2 e^T Kp e, e = q_ref(t) - q (``np.gradient``)."""
    move = quintic(qa, qb, T)

    def reference(t):
        q, v, _ = move(min(t, T))
        return q, (v if t < T else 0.0 * v)

    def policy(t, q, v):
        q_ref, v_ref = reference(t)
        return pd_gravity(robot.g(q), q, v, q_ref, v_ref, Kp, Kd)

    log = simulate(robot, policy, np.asarray(qa, dtype=float) + offset, np.zeros(robot.nv), T=T_sim, dt=dt,
                   method="rk4")
    refs = [reference(t) for t in log.t]
    V = np.array([pd_lyapunov(robot, q, v, r[0], Kp) for q, v, r in zip(log.q, log.v, refs)])
    return log, refs, np.gradient(V, log.t)


def check_vdot(pd_vdot, robot, qa, qb, T, offset, Kp, Kd, tol=0.03, stride=5):
    """The answer's Vdot(q, v, q_ref, v_ref) matches the simulation's dV/dt at every ``stride``-th logged state
    within ``tol`` of the largest |dV/dt|."""
    log, refs, Vdot = tracking_run(robot, qa, qb, T, offset, Kp, Kd)
    where = (f"along the quintic {np.round(qa, 3)} -> {np.round(qb, 3)} rad in {T:.3g} s from {np.round(offset, 3)} "
             f"rad off it, Kp={np.round(np.diag(Kp), 1)}, Kd={np.round(np.diag(Kd), 1)}, {robot}")
    scale = np.abs(Vdot[1:-1]).max()
    for k in range(1, len(log.t) - 1, stride):
        got = pd_vdot(robot, log.q[k].copy(), log.v[k].copy(), refs[k][0].copy(), refs[k][1].copy(), Kp.copy(),
                      Kd.copy())
        assert np.ndim(got) == 0, f"pd_vdot must return one number (W), got {got!r}"
        check_value(float(got), Vdot[k], rtol=0.0, atol=tol * scale, units="W",
                    label=f"dV/dt at t = {log.t[k]:.3f} s (the simulation's, within {tol:.0%} of max |dV/dt| = "
                          f"{scale:.4g} W) {where}:")


def saddle_level(m, l, g, Kp):
    """V(theta*, 0) of the damped pendulum with the spring Kp (theta_d = 0) at its nearest other equilibrium theta*,
    the smallest positive root of Kp theta + m g l sin(theta) (Kp <= 0.2 m g l: theta* in [pi, 3 pi / 2))."""
    if Kp == 0:
        theta = np.pi
    else:
        theta = brentq(lambda th: Kp * th + m * g * l * np.sin(th), np.pi, 1.5 * np.pi, xtol=1e-14)
    return pendulum_energy(theta, 0.0, m, l, g, Kp=Kp)
