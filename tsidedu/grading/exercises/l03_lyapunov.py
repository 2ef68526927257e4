"""Judges of lecture 03's tests (Module 7, lecture 6, Lyapunov's method; Mathiassen, Motion control, sections 8.5.1
and 8.5.3): V(t) along simulations of the 2R, rest points, the pendulum's energy levels and the robust term, each
taking the answer first."""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import brentq

from tsidedu.control import pd_gravity
from tsidedu.grading.checks import check_function, check_threshold, check_value, substituted
from tsidedu.lyapunov import pd_equilibrium, pd_lyapunov, pendulum_energy
from tsidedu.sim import simulate
from tsidedu.trajectory import quintic


def christoffel_N(robot, C, q, v, eps):
    """N = Mdot - 2 C(q, v) without finite differences: Mdot = C_c + C_c^T, C_c the robot's Christoffel matrix
    (Mathiassen, eq. (7.47))."""
    Cc = robot.C(q, v)
    return Cc + Cc.T - 2.0 * np.asarray(C(q, v), dtype=float)


def same_Cv(robot, a, b):
    """C(q, v) + a b_perp^T with b_perp orthogonal to v: the same C v as ``robot.C``, another matrix."""
    def C(q, v):
        v = np.asarray(v, dtype=float)
        b_perp = b - (b @ v) / (v @ v) * v
        return robot.C(q, v) + np.outer(a, b_perp)
    return C


def check_vdot_along(V_and_Vdot, reference, robot, q0, q_ref, Kp, Kd, T, rtol=1e-6, atol=1e-6, tol=0.03):
    """The answer's (V(t), dV/dt) along a PD + gravity run of ``robot`` (RK4, 1 ms) match ``reference``, and its
    dV/dt is -v^T Kd v (Mathiassen, eq. (8.52)) within ``tol`` of the largest |v^T Kd v|."""
    policy = lambda t, q, v: pd_gravity(robot.g(q), q, v, q_ref, np.zeros(robot.nv), Kp, Kd)       # noqa: E731
    log = simulate(robot, policy, q0, np.zeros(robot.nv), T=T, dt=1e-3, method="rk4")
    V = lambda q, v: pd_lyapunov(robot, q, v, q_ref, Kp)                                          # noqa: E731
    check_function(V_and_Vdot, reference, [(log, V)], names=("log", "V"), rtol=rtol, atol=atol, units=("J", "W"),
                   label=("V(t) at sample {}", "dV/dt at sample {}"))
    _, Vdot = V_and_Vdot(log, V)
    predicted = -np.einsum("ki,ij,kj->k", log.v, Kd, log.v)
    check_value(np.abs(Vdot - predicted)[1:-1].max() / np.abs(predicted).max(), 0.0, atol=tol,
                label="largest |dV/dt + v^T Kd v|, relative to max |v^T Kd v|,")


def check_rest_point(pd_rest_point, reference, robot, q_ref, Kp, rtol=1e-6, atol=1e-8, residual=1e-6):
    """The answer's rest point matches ``reference`` and has Kp (q_ref - q) - g(q) = 0 within ``residual`` N·m."""
    check_function(pd_rest_point, reference, [(robot, q_ref, Kp)], names=("robot", "q_ref", "Kp"), rtol=rtol,
                   atol=atol, units="rad", label="rest point q[{}]")
    q = np.asarray(pd_rest_point(robot, q_ref, Kp), dtype=float)
    check_value(Kp @ (q_ref - q) - robot.g(q), np.zeros(robot.nv), atol=residual, units="N·m",
                label="residual Kp (q_ref - q) - g(q) on joint {}")


def check_rest_gain(k, rest_point, robot, q_ref, eps, rtol=1e-6, waste=0.25):
    """With Kp = k I the rest point (``rest_point``, the reference) is within eps of q_ref on every joint, and k is at
    most (1 + waste) times the smallest such gain (found by bisection)."""
    where = f"at q_ref={np.round(q_ref, 4)} rad, eps={eps:.4g} rad, {robot}"
    assert np.ndim(k) == 0 and np.isfinite(k) and k > 0, f"k must be one positive finite gain, got {k!r} {where}"
    k = float(k)

    def error(gain):
        return float(np.abs(rest_point(robot, q_ref, gain * np.eye(robot.nv)) - q_ref).max())

    first = np.abs(robot.g(q_ref)).max() / eps
    k_min = brentq(lambda x: error(x) - eps, 0.5 * first, 2.0 * first, xtol=1e-6 * first)
    assert error(k) <= eps * (1 + rtol), (f"with k = {k:.5g} N·m/rad the arm rests {error(k):.4g} rad from q_ref, more "
                                          f"than eps {where} (the smallest k that meets eps is {k_min:.5g} N·m/rad)")
    assert k <= (1 + waste) * k_min, (f"k = {k:.5g} N·m/rad meets eps but is more than {waste:.0%} above the smallest "
                                      f"gain that does, {k_min:.5g} N·m/rad {where}")


def check_rest_gain_answer(kp_for_rest_error, robot, q_ref, eps):
    """Exercise 6 on one arm: the gain of ``kp_for_rest_error``, run with the reference ``pd_equilibrium`` in place of
    the notebook's ``pd_rest_point`` (exercise 5), passes :func:`check_rest_gain` (relative 1e-6, 25 % waste)."""
    with substituted(kp_for_rest_error, {"pd_rest_point": pd_equilibrium}):
        k = kp_for_rest_error(robot, q_ref.copy(), eps)
    check_rest_gain(k, pd_equilibrium, robot, q_ref, eps, rtol=1e-6, waste=0.25)


def pendulum_rest_points(Kp, m, l, g, theta_d):
    """Roots of Kp (theta - theta_d) + m g l sin(theta), by sign changes on a fine grid (all lie within m g l / Kp
    of theta_d)."""
    reach = m * g * l / Kp + 0.1
    theta = theta_d + np.linspace(-reach, reach, 20000)       # even count: theta_d itself is not a node
    f = Kp * (theta - theta_d) + m * g * l * np.sin(theta)
    theta, s = theta[f != 0.0], np.sign(f[f != 0.0])
    return theta[1:][s[1:] != s[:-1]]


def check_critical_gain(critical_kp, m, l, g, margin=0.005):
    """Just above the answer's gain every set point in [0, 2 pi] has one rest point, just below some have several."""
    Kc = critical_kp(m, l, g)
    assert np.ndim(Kc) == 0, f"critical_kp must return one number, got {Kc!r}"
    Kc = float(Kc)
    assert Kc > 0, f"a critical gain must be > 0 N·m/rad, got {Kc} at m={m:.4g}, l={l:.4g}, g={g:.4g}"
    set_points = np.linspace(0.0, 2 * np.pi, 181)          # includes pi; other theta_d repeat by 2 pi
    for theta_d in set_points:
        roots = pendulum_rest_points((1 + margin) * Kc, m, l, g, theta_d)
        assert len(roots) == 1, (
            f"with Kp = {1 + margin:g} x your value = {(1 + margin) * Kc:.4g} N·m/rad (m={m:.4g}, l={l:.4g}, "
            f"g={g:.4g}) the set point theta_d = {theta_d:.4g} rad has {len(roots)} rest points "
            f"{np.round(roots, 3)}: your critical gain is too small")
    several = any(len(pendulum_rest_points((1 - margin) * Kc, m, l, g, theta_d)) > 1 for theta_d in set_points)
    assert several, (
        f"with Kp = {1 - margin:g} x your value = {(1 - margin) * Kc:.4g} N·m/rad (m={m:.4g}, l={l:.4g}, "
        f"g={g:.4g}) every set point still has a single rest point: your critical gain is too large")


def simulated_rest(m, l, g, Kp, theta_d):
    """Final angle of the damped link released at rest at theta_d under Kp (theta_d - theta) - Kd theta' (about
    critically damped), integrated (LSODA) for 40 slowest time constants."""
    I = m * l**2
    Kd = 2.0 * np.sqrt((Kp + m * g * l) * I)
    rate = np.sqrt((Kp - m * g * l) / I)              # the slowest linearised rate is above this
    T = 40.0 / min(rate, Kd / (2 * I))
    f = lambda t, x: [x[1], (Kp * (theta_d - x[0]) - Kd * x[1] - m * g * l * np.sin(x[0])) / I]   # noqa: E731
    sol = solve_ivp(f, (0.0, T), [theta_d, 0.0], method="LSODA", rtol=1e-10, atol=1e-12)
    return float(sol.y[0, -1])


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


# ---------------------------------------------------------------- robust control (Mathiassen, section 8.5.3)
def worst_eta(M, v, f_max, d_max):
    """The largest |eta| = |M^-1 (F v + d)| (eq. (8.66) with the exact inertia) over friction F = diag(f),
    0 <= f_i <= f_max, and load |d_i| <= d_max: the norm of an affine function of (f, d) is convex, so its
    maximum over the box is at one of the box's corners (all enumerated)."""
    M, v = np.asarray(M, dtype=float), np.asarray(v, dtype=float)
    n = len(v)
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * (2 * n), indexing="ij")).reshape(2 * n, -1).T
    f, d = f_max * corners[:, :n], d_max * (2.0 * corners[:, n:] - 1.0)
    return float(np.linalg.norm(np.linalg.solve(M, (f * v + d).T), axis=0).max())


def check_rho_bound(robust_rho, M, v, f_max, d_max, factor=10.0, rtol=1e-6):
    """The answer's rho at (M, v) bounds |eta| for every friction and load within the bounds, and is at most
    ``factor`` times the largest |eta| they can produce."""
    rho = robust_rho(np.array(M, dtype=float), np.array(v, dtype=float), f_max, d_max)
    where = f"(v={np.round(v, 3)} rad/s, M eigenvalues {np.round(np.linalg.eigvalsh(M), 3)} kg·m², f_max={f_max:.4g} " \
            f"N·m·s/rad, d_max={d_max:.4g} N·m)"
    assert np.ndim(rho) == 0 and np.isfinite(rho), f"robust_rho must return one finite number, got {rho!r} {where}"
    worst = worst_eta(M, v, f_max, d_max)
    assert rho >= worst * (1 - rtol), (f"rho = {float(rho):.4g} rad/s² is below |eta| = {worst:.4g} rad/s², which a "
                                       f"friction and load within the bounds produce {where}")
    assert rho <= factor * worst, (f"rho = {float(rho):.4g} rad/s² is more than {factor:g} x the largest |eta| "
                                   f"{worst:.4g} rad/s² the bounds allow {where}: a bound that loose only adds chatter")


def robust_run(rho, robot, qa, qb, T, f, d, Kp=100.0, Kd=20.0, eps=0.0, T_sim=1.0, dt=1e-3):
    """The 2R along the quintic qa -> qb in T s under u = M y + h, y = qdd_d + Kd de + Kp e + w,
    w = rho(M, v) z / max(|z|, eps), z = D^T Q xi (H^T Q + Q H = -diag(Kp I, I)), e = q_d - q, with the
    friction f (N·m·s/rad per joint) and the load d (N·m) it does not model; ``simulate`` at ``dt``
    (semi-implicit Euler, the torque held). Returns the log and the largest joint error at each sample."""
    n = robot.nv
    Q = solve_continuous_lyapunov(np.array([[0.0, 1.0], [-Kp, -Kd]]).T, -np.diag([Kp, 1.0]))   # joint by joint
    move = quintic(qa, qb, T)

    def desired(t):
        q, v, a = move(min(t, T))
        return (q, v, a) if t < T else (q, 0.0 * v, 0.0 * a)

    def policy(t, q, v):
        q_d, v_d, a_d = desired(t)
        e, de = q_d - q, v_d - v
        z = Q[0, 1] * e + Q[1, 1] * de
        M = robot.M(q)
        size = rho(M, v.copy())
        w = size * z / max(float(np.linalg.norm(z)), eps) if np.any(z) else np.zeros(n)
        return M @ (a_d + Kd * de + Kp * e + w) + robot.h(q, v)

    log = simulate(robot, policy, np.asarray(qa, dtype=float), np.zeros(n), T=T_sim, dt=dt,
                   disturbance=lambda t, q, v: -(f * v + d))
    return log, np.array([np.abs(desired(t)[0] - q).max() for t, q in zip(log.t, log.q)])


def check_robust_tracking(robust_rho, robot, qa, qb, T, f, d, f_max, d_max, rtol=0.05, last=0.2):
    """With the answer's rho (and w = rho z/|z|) the largest joint error over the ``last`` seconds of 1 s is at
    most ``rtol`` times the one the same run leaves with w = 0."""
    samples = int(round(last / 1e-3)) + 1
    _, plain = robust_run(lambda M, v: 0.0, robot, qa, qb, T, f, d)
    _, robust = robust_run(lambda M, v: float(robust_rho(M, v, f_max, d_max)), robot, qa, qb, T, f, d)
    check_value(robust[-samples:].max(), 0.0, rtol=0.0, atol=rtol * plain[-samples:].max(), units="rad",
                label=f"largest joint error over the last {last:g} s with your rho (w = 0 leaves "
                      f"{plain[-samples:].max():.3g} rad; friction {np.round(f, 2)} N·m·s/rad, load {np.round(d, 2)} "
                      f"N·m, f_max={f_max:.3g}, d_max={d_max:.3g})")


def sampled_layer_radius(Kp, Kd, rho, eps, dt):
    """Spectral radius of one joint's error loop inside the boundary layer, sampled every dt with y held:
    e'' = -(Kp e + Kd e' + (rho/eps) z_k) between samples, z = q12 e + q22 e' (Q of P = diag(Kp, 1))."""
    Q = solve_continuous_lyapunov(np.array([[0.0, 1.0], [-Kp, -Kd]]).T, -np.diag([Kp, 1.0]))
    gains = np.array([Kp, Kd]) + rho / eps * Q[1]
    step = np.array([[1.0, dt], [0.0, 1.0]]) - np.outer([dt**2 / 2.0, dt], gains)   # double integrator, input held
    return float(np.abs(np.linalg.eigvals(step)).max())


def check_layer(thinnest_layer, Kp, Kd, rho, dt, margin=0.02):
    """Below the answer's eps* the sampled loop inside the layer is unstable (w chatters), above it it is stable."""
    eps = thinnest_layer(Kp, Kd, rho, dt)

    def chatters(x):
        radius = sampled_layer_radius(Kp, Kd, rho, x, dt)
        return radius > 1.0, f"spectral radius of the sampled loop {radius:.5f}"

    check_threshold(eps, chatters, margin=margin, label="thinnest layer eps*", below="chattering", above="smooth",
                    where=f"for Kp={Kp:.4g}, Kd={Kd:.4g}, rho={rho:.4g} rad/s², dt={dt:.3g} s")
