"""Judges of lecture 04's tests (Schöner, *Motor control*; Del Prete, *Joint-Space Control*; Mathiassen,
*8. Motion control: centralized control*): references built on :class:`tsidedu.robots.Planar2R` and
closed-loop checks of a design on the 2R study of Module 7, each taking the answer first."""
from __future__ import annotations

import numpy as np

from tsidedu.control import ComputedTorqueController
from tsidedu.grading.behaviour import check_limits, check_tracking
from tsidedu.grading.checks import check_value
from tsidedu.grading.inputs import random_inputs, random_spd
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate
from tsidedu.trajectory import joint_reference, sampled, via_points

NAMES_2R = ("q", "l1", "l2", "r1", "r2", "m1", "m2", "I1", "I2", "payload")
NAMES_GRAVITY = ("q", "l1", "l2", "r1", "r2", "m1", "m2", "payload", "g")
NAMES_CT = ("M", "h", "q", "v", "q_ref", "v_ref", "a_ref", "Kp", "Kd", "variant")
RANKING_NAMES = ("PD", "PD + gravity", "feedforward", "computed torque")
P_LOW, P_HIGH = (0.0, 0.55), (0.0, 1.45)


def reference_M(q, l1, l2, r1, r2, m1, m2, I1, I2, payload):
    """M(q) of the package's 2R with these parameters."""
    return Planar2R(l1=l1, l2=l2, r1=r1, r2=r2, m1=m1, m2=m2, I1=I1, I2=I2, payload=payload).M(q)


def reference_g(q, l1, l2, r1, r2, m1, m2, payload, g):
    """g(q) of the package's 2R with these parameters."""
    return Planar2R(l1=l1, l2=l2, r1=r1, r2=r2, m1=m1, m2=m2, payload=payload, g=g).g(q)


def computed_torque_cases(rng, count, n, variant):
    """``count`` argument sets of the computed-torque law (Del Prete eqs. (3)-(4)) for ``n`` joints."""
    return random_inputs(rng, count, M=lambda r: random_spd(r, n, eig_range=(0.5, 50.0)), h=(-50.0, 50.0, n),
                         q=(-3.0, 3.0, n), v=(-2.0, 2.0, n), q_ref=(-3.0, 3.0, n), v_ref=(-2.0, 2.0, n),
                         a_ref=(-5.0, 5.0, n), Kp=lambda r: np.diag(r.uniform(10.0, 1000.0, n)),
                         Kd=lambda r: np.diag(r.uniform(1.0, 100.0, n)), variant=lambda r: variant)


def reference_wn_zeta(Kp, Kd, m, b):
    """wn and zeta of the PD loop on inertia m with viscous friction b, from the two roots s1, s2 of
    m s^2 + (Kd + b) s + Kp: wn^2 = s1 s2, 2 zeta wn = -(s1 + s2)."""
    s1, s2 = np.roots([m, Kd + b, Kp])
    wn = np.sqrt((s1 * s2).real)
    return wn, -(s1 + s2).real / (2.0 * wn)


def check_eta_acceleration(model_error_eta, true_arm, estimate, q, v, y):
    """The true arm under tau = M_hat y + h_hat accelerates by y - eta (Mathiassen, eq. (8.65))."""
    eta = model_error_eta(true_arm.M(q), true_arm.h(q, v), estimate.M(q), estimate.h(q, v), y)
    a = true_arm.forward_dynamics(q, v, estimate.M(q) @ y + estimate.h(q, v))
    check_value(np.asarray(y - eta, dtype=float), a, rtol=1e-6, atol=1e-9, units="rad/s²",
                label="acceleration y - eta")


def checked_ranking(value, allowed, name):
    """``value`` as a list: it must hold each name of ``allowed`` once (any order)."""
    assert isinstance(value, (list, tuple)) and len(value) == len(allowed) and set(value) == set(allowed), (
        f"{name} must be a list of the {len(allowed)} names {list(allowed)} in some order, got {value!r}")
    return list(value)


def study_reference(robot, dt=1e-3, T=2.0):
    """The fast motion of the Module 7 study, (0, 0.55) -> (0, 1.45) -> (0, 0.55) m in T, on the dt grid."""
    path = via_points([0.0, T / 2, T], [P_LOW, P_HIGH, P_LOW], velocities=np.zeros((3, 2)))
    return joint_reference(robot, path, np.arange(int(round(T / dt)) + 1) * dt)


def design_gains(wn, zeta):
    """Kp = wn^2, Kd = 2 zeta wn per joint (Mathiassen, after eq. (8.59)); wn, zeta scalars or 2-vectors."""
    wn, zeta = (np.broadcast_to(np.asarray(x, dtype=float), (2,)) for x in (wn, zeta))
    assert np.all(np.isfinite(wn)) and np.all(wn > 0) and np.all(np.isfinite(zeta)) and np.all(zeta > 0), (
        f"WN and ZETA must be positive numbers (a scalar or one per joint), got WN={wn}, ZETA={zeta}")
    return wn**2, 2.0 * zeta * wn


def check_gain_design(wn, zeta, mass_scale, com_scale, offset, tau_max=600.0, bound=2.5e-3, after=0.5):
    """Computed torque (3) with the gains of (wn, zeta) and a model with these scales, on the fast study
    motion from rest at q_ref(0) + offset: torques within tau_max, error within bound from t = after."""
    true_arm = Planar2R(payload=2.5)
    ref = study_reference(true_arm)
    Kp, Kd = design_gains(wn, zeta)
    policy = ComputedTorqueController(true_arm.perturbed(mass_scale, com_scale), Kp, Kd).policy(ref)
    log = simulate(true_arm, policy, ref.q[0] + np.asarray(offset, dtype=float), np.zeros(2), 2.0)
    where = (f"(model masses x {mass_scale:.3f}, CoM x {com_scale:.3f}, "
             f"start offset {np.round(1e3 * np.asarray(offset))} mrad)")
    check_limits(log, -tau_max, tau_max, label="torque on joint {} " + where)
    check_tracking(log, ref.q, bound, after=after, label=f"tracking error on joint {{}} after {after:g} s " + where)


def check_tracking_policy(tracking_policy, true_arm, model, p_a, p_b, T, offset, tau_max=350.0, bound=5e-4, after=0.3):
    """The answer's policy on the true arm, knowing only ``model``: up from ``p_a`` to ``p_b`` and back in T
    (a joint-space cubic between their inverse kinematics), from rest at q_ref(0) + offset; torques
    within tau_max at all times, joint error within bound from t = after."""
    q_a, q_b = model.ik(p_a), model.ik(p_b)
    reference = sampled(via_points([0.0, T / 2, T], [q_a, q_b, q_a], velocities=np.zeros((3, 2))), T)
    policy = tracking_policy(model, reference)
    assert callable(policy), f"tracking_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(true_arm, policy, q_a + np.asarray(offset, dtype=float), np.zeros(2), T, dt=1e-3)
    where = (f"(true masses {true_arm.m1:.2f}, {true_arm.m2:.2f} kg, payload {true_arm.payload:.2f} kg, "
             f"{T:.2f} s, start offset {np.round(1e3 * np.asarray(offset), 1)} mrad)")
    check_limits(log, -tau_max, tau_max, label="torque on joint {} " + where)
    check_tracking(log, reference, bound, after=after, units="rad",
                   label=f"tracking error on joint {{}} after {after:g} s " + where)
