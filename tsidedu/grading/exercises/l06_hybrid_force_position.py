"""Judges of lecture 06's tests (Module 7, force control and hybrid force/position control; Raibert and
Craig's selection matrices; Hogan's impedance): references built on the package's laws and contact
models, and closed-loop checks of a design, each taking the answer first."""
from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve

from tsidedu.contact import MassSpringContact, SpringDisc, SpringSlot, SpringWall
from tsidedu.control import force_control, hybrid_force_position, impedance, task_inertia
from tsidedu.grading.behaviour import check_limits
from tsidedu.grading.checks import check_value
from tsidedu.plants import MassSpring
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate
from tsidedu.trajectory import circle_arc, line

FORCE_LAW_NAMES = ("f_e", "f_ref", "xdot", "m", "K_e", "Kpf", "Kdf")
HYBRID_NAMES = ("M", "h", "J", "dJv", "x", "xdot", "x_ref", "xdot_ref", "xddot_ref", "f", "f_ref", "S", "R",
                "Kp", "Kd", "Kpf", "Kdf", "K_e")
IMPEDANCE_NAMES = ("K", "K_e", "n", "p_wall", "x_ref")
VEL = ("Vx", "Vy", "Vz", "wx", "wy", "wz")
FRC = ("fx", "fy", "fz", "nx", "ny", "nz")


def reference_force(f_e, f_ref, xdot, m, K_e, Kpf, Kdf):
    """The package's force law (F1) on a mass-spring, as a number."""
    return float(force_control(f_e, f_ref, xdot, m, K_e, Kpf, Kdf)[0])


def simulated_error(f_dist, m, K_e, Kpf, f_ref=50.0, T=2.0):
    """Final force error of the package's law (F1) on the package's plant, critically damped loop."""
    plant = MassSpring(m, K_e)
    Kdf = 2.0 * np.sqrt(Kpf + K_e / m)
    log = simulate(plant, lambda t, q, v: force_control(plant.force(q), f_ref, v, m, K_e, Kpf, Kdf),
                   [0.0], [0.0], T, dt=1e-3, disturbance=[-f_dist])
    return float(f_ref - plant.force(log.q[-1, 0]))


def antiwindup_gains(m, K_e):
    """(Kpf, Kdf, Kif) of the anti-windup exercise: Kpf = 100 1/s², a critically damped loop
    Kdf = 2 omega_f (omega_f² = Kpf + K_e/m), Kif a tenth of the Routh bound Kdf omega_f²."""
    w2 = 100.0 + K_e / m
    return 100.0, 2.0 * np.sqrt(w2), 0.2 * np.sqrt(w2) ** 3


def approach_run(antiwindup_policy, m, K_e, f_d, gap, f_dist, T=2.0, dt=2e-3):
    """The answer's force loop on the mass that starts ``gap`` in front of its spring, pushed away by
    ``f_dist``, the actuator saturated at f_max = 1.15 (f_d + f_dist): (log, f_e(t), f_max)."""
    plant = MassSpringContact(m, K_e)
    f_max = 1.15 * (f_d + f_dist)
    policy = antiwindup_policy(plant.force, m, K_e, f_d, *antiwindup_gains(m, K_e), f_max, dt)
    assert callable(policy), f"antiwindup_policy must return a function (t, q, v) -> f, got {policy!r}"
    log = simulate(plant, policy, [-gap], [0.0], T, dt=dt, tau_limits=[f_max], disturbance=[-f_dist])
    return log, plant.force(log.q[:, 0]), f_max


def check_antiwindup(antiwindup_policy, m, K_e, f_d, gap, f_dist):
    """The answer's PI force loop with anti-windup (Module 7's law (F1) with integral action): contact by
    1 s, the force peaks at most 30 % over f_d and is within 2 % of f_d from 0.8 s after the contact on."""
    log, f_e, f_max = approach_run(antiwindup_policy, m, K_e, f_d, gap, f_dist)
    setting = (f"m={m:.3g} kg, K_e={K_e:.4g} N/m, f_d={f_d:.3g} N, gap={100 * gap:.3g} cm, f_dist={f_dist:.3g} N, "
               f"f_max={f_max:.3g} N")
    touching = np.flatnonzero(f_e > 0.0)
    assert touching.size and log.t[touching[0]] <= 1.0, (
        "the mass must touch the spring by t = 1.0 s; " +
        (f"first contact at t={log.t[touching[0]]:.3f} s" if touching.size else "it never did") + f" ({setting})")
    k = int(np.argmax(f_e))
    assert f_e[k] <= 1.3 * f_d, (f"the force peaks at {f_e[k]:.2f} N at t={log.t[k]:.3f} s, allowed 1.3 f_d = "
                                 f"{1.3 * f_d:.2f} N ({setting})")
    late = np.flatnonzero(log.t >= log.t[touching[0]] + 0.8 - 1e-9)
    k = late[np.argmax(np.abs(f_e[late] - f_d))]
    assert abs(f_e[k] - f_d) <= 0.02 * f_d, (f"force {f_e[k]:.2f} N at t={log.t[k]:.3f} s, expected {f_d:.3g} N "
                                             f"+/- 2 % from 0.8 s after the first contact on ({setting})")


def check_task(selection_from_natural, natural, diagonal, task):
    """The answer's S for these natural constraints is diag(diagonal)."""
    S = np.asarray(selection_from_natural(list(natural)), dtype=float)
    assert S.shape == (6, 6), f"selection_from_natural must return a 6 x 6 matrix, got shape {S.shape} for {task}"
    check_value(S, np.diag(diagonal), atol=1e-12, label=f"S for {task} (natural: {sorted(natural)}), entry")


def check_raises(selection_from_natural, natural, why):
    """The answer raises ValueError on constraints that do not fix each direction once."""
    try:
        selection_from_natural(list(natural))
    except Exception as exc:                   # the answer's ValueError (by its type's name when graded)
        if isinstance(exc, ValueError) or type(exc).__name__ == "ValueError":
            return
        raise
    raise AssertionError(f"selection_from_natural({sorted(natural)}) must raise ValueError: {why}")


def rot2(a):
    """The planar rotation by a (rad)."""
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def package_projection(S, R):
    """Column j: the package's hybrid law on a unit-mass point (M = J = I, h = 0) with a position error
    -e_j, unit gains and no force error: tau = R S R^T e_j."""
    m = len(S)
    I, z = np.eye(m), np.zeros(m)
    return np.column_stack([hybrid_force_position(I, z, I, z, -I[j], z, z, z, z, z, z, S, 1.0, 1.0, 1.0, 1.0,
                                                  1.0, R=R) for j in range(m)])


def check_projectors(world_projectors, S, R):
    """The answer's (P, P') are the package's R S R^T and I - P."""
    where = f"for S={list(S)}, R={np.round(R, 3).tolist()}"
    out = world_projectors(np.array(S, dtype=float), R.copy())
    assert isinstance(out, (tuple, list)) and len(out) == 2, f"world_projectors must return (P, P_prime) {where}"
    P, Pp = (np.asarray(a, dtype=float) for a in out)
    m = len(S)
    assert P.shape == (m, m) and Pp.shape == (m, m), f"P and P_prime must be {m} x {m} {where}"
    check_value(P, package_projection(S, R), atol=1e-9, label=f"P {where}, entry")
    check_value(Pp, np.eye(m) - P, atol=1e-9, label=f"P_prime (must be I - P) {where}, entry")


def reference_hybrid(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, f, f_ref, S, R, Kp, Kd, Kpf, Kdf, K_e):
    """The package's hybrid force/position law with the constraint frame R."""
    return hybrid_force_position(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, f, f_ref, S,
                                 Kp, Kd, Kpf, Kdf, K_e, R=R)


def check_force_gains(force_gains, K_e_hat, K_true, F_d):
    """The answer's (Kpf, Kdf) in the hybrid law on the 2R sliding along the wall x = 1.2 m of stiffness
    K_true for 0.8 s: the normal force peaks at most 10 % over F_d and is within 5 % of it from 0.5 s."""
    robot = Planar2R()
    wall = SpringWall([1.2, 0.0], [-1.0, 0.0], K_true)
    ref = line([1.2, -0.3], [1.2, 0.5], 3.0, law="quintic")
    q0 = robot.ik([1.2, -0.3])
    Lam = task_inertia(robot.M(q0), robot.jacobian(q0))
    lam_n = 1.0 / (wall.normal @ np.linalg.solve(Lam, wall.normal))
    out = force_gains(lam_n, K_e_hat)
    assert isinstance(out, (tuple, list)) and len(out) == 2, f"force_gains must return (Kpf, Kdf), got {out!r}"
    Kpf, Kdf = (float(g) for g in out)
    setting = (f"K_e_hat={K_e_hat:.4g} N/m, true K_e={K_true:.4g} N/m, F_d={F_d:.3g} N, lam_n={lam_n:.3f} kg: "
               f"your Kpf={Kpf:.4g} 1/s², Kdf={Kdf:.4g} 1/s")
    assert Kpf > 0 and Kdf > 0, f"the gains must be positive ({setting})"

    def policy(t, q, v):
        x_r, xd_r, xdd_r = ref(t)
        J = robot.jacobian(q)
        x, xdot = robot.fk(q), J @ v
        return hybrid_force_position(robot.M(q), robot.h(q, v), J, robot.dJv(q, v), x, xdot, x_r, xd_r, xdd_r,
                                     -wall.force(x, xdot), -F_d * wall.normal, [0, 1], 400.0, 40.0, Kpf, Kdf, K_e_hat)

    log = simulate(robot, policy, q0, np.zeros(2), 0.8, dt=2e-3, environment=wall)
    f_n = -log.f_ext[:, 0]
    k = int(np.argmax(f_n))
    assert f_n[k] <= 1.10 * F_d, (f"normal force peaks at {f_n[k]:.2f} N at t={log.t[k]:.3f} s, allowed 1.10 F_d = "
                                  f"{1.1 * F_d:.2f} N ({setting})")
    late = np.flatnonzero(log.t >= 0.5 - 1e-9)
    k = late[np.argmax(np.abs(f_n[late] - F_d))]
    assert abs(f_n[k] - F_d) <= 0.05 * F_d, (f"normal force {f_n[k]:.2f} N at t={log.t[k]:.3f} s, expected "
                                             f"{F_d:.3g} N +/- 5 % from 0.5 s on ({setting})")


def check_peg(peg_policy, x_s, gap, F_c, y_hole):
    """Peg-in-hole stages 1 -> 2 on a wall x = x_s the answer does not know: contact by 1 s, force at most
    1.5 F_c, within 20 % of F_c from 0.5 s after contact, at the hole (2 mm) from 1.9 s."""
    robot = Planar2R()
    wall = SpringWall([x_s, 0.0], [-1.0, 0.0], 1e4)
    setting = f"surface x_s={x_s:.4g} m, start {100 * gap:.3g} cm in front, F_c={F_c:.3g} N, y_hole={y_hole:.3g} m"

    def sensor(q, v):
        return -wall.force(robot.fk(q), robot.jacobian(q) @ v)   # force of the tip on the surface

    policy = peg_policy(robot, sensor, F_c, y_hole)
    assert callable(policy), f"peg_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(robot, policy, robot.ik([x_s - gap, -0.3]), np.zeros(2), 2.0, dt=2e-3, environment=wall)
    f_n = -log.f_ext[:, 0]
    touching = np.flatnonzero(f_n > 0.0)
    assert touching.size and log.t[touching[0]] <= 1.0, (
        "the peg must touch the surface by t = 1.0 s; " +
        (f"first contact at t={log.t[touching[0]]:.3f} s" if touching.size else "it never did") + f" ({setting})")
    k = int(np.argmax(f_n))
    assert f_n[k] <= 1.5 * F_c, f"normal force {f_n[k]:.2f} N at t={log.t[k]:.3f} s, allowed 1.5 F_c ({setting})"
    late = np.flatnonzero(log.t >= log.t[touching[0]] + 0.5 - 1e-9)
    k = late[np.argmax(np.abs(f_n[late] - F_c))]
    assert abs(f_n[k] - F_c) <= 0.2 * F_c, (f"normal force {f_n[k]:.2f} N at t={log.t[k]:.3f} s, expected {F_c:.3g} N "
                                            f"+/- 20 % from 0.5 s after the first contact on ({setting})")
    y = np.array([robot.fk(q)[1] for q in log.q])
    end = np.flatnonzero(log.t >= 1.9 - 1e-9)
    k = end[np.argmax(np.abs(y[end] - y_hole))]
    assert abs(y[k] - y_hole) <= 2e-3, (f"tip at y={y[k]:.4f} m at t={log.t[k]:.3f} s, expected the hole at "
                                        f"y={y_hole:.4f} m +/- 2 mm from 1.9 s on ({setting})")


def insert_run(insert_policy, x_s, y_hole, hole_offset, start_offset, depth, F_c, T=2.0):
    """The answer's policy on the 2R at rest on the face x = x_s of a SpringSlot (4 mm wide, its centre at
    y_hole + hole_offset), starting at y_hole + start_offset: (log, slot, tip positions)."""
    robot = Planar2R()
    slot = SpringSlot(x_s, y_hole + hole_offset, 4e-3, depth, 1e4)

    def sensor(q, v):
        return -slot.force(robot.fk(q))                      # force of the tip on the part

    policy = insert_policy(robot, sensor, F_c, y_hole)
    assert callable(policy), f"insert_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(robot, policy, robot.ik([x_s, y_hole + start_offset]), np.zeros(2), T, dt=2e-3,
                   environment=slot)
    return log, slot, np.array([robot.fk(q) for q in log.q])


def check_insert(insert_policy, x_s, y_hole, hole_offset, start_offset, depth, F_c):
    """Peg-in-hole stages 2 -> 3 -> 4 (Module 7, Fig. 27): the force on the tip never above 2 F_c, and from
    1.7 s on the tip within 2 mm of the slot's bottom, pressing it with F_c +/- 20 %."""
    log, slot, tip = insert_run(insert_policy, x_s, y_hole, hole_offset, start_offset, depth, F_c)
    setting = (f"face x_s={x_s:.4g} m, nominal y_hole={y_hole:.4g} m, the slot's centre "
               f"{1e3 * hole_offset:+.2f} mm from it, start {1e3 * start_offset:+.1f} mm from it, "
               f"depth={1e3 * depth:.1f} mm, F_c={F_c:.3g} N")
    f = -log.f_ext
    f_abs = np.linalg.norm(f, axis=1)
    k = int(np.argmax(f_abs))
    assert f_abs[k] <= 2.0 * F_c, (f"the force on the tip is {f_abs[k]:.2f} N at t={log.t[k]:.3f} s, allowed "
                                   f"2 F_c = {2 * F_c:.2f} N ({setting})")
    end = np.flatnonzero(log.t >= 1.7 - 1e-9)
    k = end[np.argmax(np.abs(tip[end, 0] - slot.bottom))]
    assert abs(tip[k, 0] - slot.bottom) <= 2e-3, (
        f"tip at x={tip[k, 0]:.4f} m, y={tip[k, 1]:.4f} m at t={log.t[k]:.3f} s: not within 2 mm of the slot's "
        f"bottom x={slot.bottom:.4f} m from 1.7 s on ({setting})")
    k = end[np.argmax(np.abs(f[end, 0] - F_c))]
    assert abs(f[k, 0] - F_c) <= 0.2 * F_c, (f"force on the bottom {f[k, 0]:.2f} N at t={log.t[k]:.3f} s, expected "
                                             f"{F_c:.3g} N +/- 20 % from 1.7 s on ({setting})")


def package_rest(K, K_e, n, p_wall, x_ref):
    """The rest point of the package's impedance law (unit-mass point, M = J = I) against the package's wall."""
    m = len(x_ref)
    I, z = np.eye(m), np.zeros(m)
    wall = SpringWall(p_wall, n, K_e)

    def residual(x):
        return impedance(I, z, I, z, x, z, x_ref, z, z, K, 1.0) + wall.force(x, z)

    x, info, ier, msg = fsolve(residual, x_ref, xtol=1e-12, full_output=True)
    scale = np.abs(np.asarray(K, dtype=float)).max() * (1.0 + np.abs(x_ref).max())
    assert np.abs(residual(x)).max() <= 1e-9 * scale, \
        f"the reference equilibrium did not converge ({msg}): report this to the instructor"
    return x, -wall.force(x, z)


def check_disc(disc_policy, centre, radius, K_e, F_d, angles_deg, duration, tau_max=5000.0):
    """The answer's policy on the rim of a SpringDisc along an arc: torques within ±tau_max, and from 0.3 s
    contact, the normal force within 20 % of F_d and the arc-length error within 5 mm."""
    robot, disc = Planar2R(), SpringDisc(centre, radius, K_e)
    ref = circle_arc(*[disc.centre + radius * np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad(angles_deg)],
                     times=[0.0, duration / 2, duration])
    setting = (f"disc centre={np.round(centre, 3).tolist()}, radius={radius:.3g} m, K_e={K_e:.3g} N/m, "
               f"F_d={F_d:.3g} N, arc {np.round(angles_deg, 1).tolist()} deg in {duration:.3g} s")
    policy = disc_policy(robot, disc, F_d, ref)
    log = simulate(robot, policy, robot.ik(ref(0.0)[0]), np.zeros(2), T=duration + 0.5, dt=2e-3, environment=disc)
    check_limits(log, -tau_max, tau_max, label="torque on joint {} " + f"({setting})")
    tip = np.array([robot.fk(q) for q in log.q])
    f_n = np.array([np.linalg.norm(disc.force(p)) for p in tip])
    angle = lambda P: np.unwrap(np.arctan2(P[:, 1] - disc.centre[1], P[:, 0] - disc.centre[0]))
    e_s = radius * (angle(tip) - angle(ref(log.t)[0]))
    late = np.flatnonzero(log.t >= 0.3)
    k = late[np.argmin(f_n[late])]
    assert f_n[k] > 0.0, f"the tip lost contact with the rim at t={log.t[k]:.3f} s ({setting})"
    k = late[np.argmax(np.abs(f_n[late] - F_d))]
    assert abs(f_n[k] - F_d) <= 0.2 * F_d, (f"normal force {f_n[k]:.2f} N at t={log.t[k]:.3f} s, expected "
                                            f"{F_d:.3g} N +/- 20 % ({setting})")
    k = late[np.argmax(np.abs(e_s[late]))]
    assert abs(e_s[k]) <= 5e-3, (f"arc-length error {1e3 * e_s[k]:.2f} mm at t={log.t[k]:.3f} s, allowed 5 mm "
                                 f"({setting})")
