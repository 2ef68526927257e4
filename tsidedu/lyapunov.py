"""Lyapunov functions and their checks along simulations.

Module 7, "Stability analysis using Lyapunov's method" (single-link example, PD
scheme, model-based schemes) and Mathiassen, *8. Motion control: centralized control*,
sections 8.5.1 / 8.6.2 (PD with gravity
compensation, eqs. (8.50)-(8.53), the skew symmetry of N = Mdot - 2C, eq. (7.47)).
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import root

from ._checks import as_gain, as_positive, as_robot, as_vector

__all__ = ["pendulum_energy", "pd_lyapunov", "vdot_along", "check_skew_symmetry", "pd_equilibrium"]


def pendulum_energy(theta, omega, m, l, g=9.81, Kp=0.0):
    """Energy of the single link, V = 1/2 m (l omega)^2 + m g l (1 - cos theta) + 1/2 Kp theta^2.

    Module 7, single-link example: theta'' + (g/l) sin theta = u, theta measured from
    the hanging rest position, V = 0 only at theta = omega = 0. ``Kp`` > 0 adds the
    spring energy of the P controller tau = -Kp theta. Along the damped link
    (theta'' = -(g/l) sin theta - c omega) Vdot = -m l^2 c omega^2. Vectorised over
    ``theta`` and ``omega``.

    >>> float(pendulum_energy(np.pi, 0.0, m=1.0, l=1.0, g=10.0))          # upright: 2 m g l
    20.0
    >>> pendulum_energy([0.0, 0.0], [1.0, 2.0], m=2.0, l=0.5)              # 1/2 m l^2 omega^2
    array([0.25, 1.  ])
    """
    try:
        theta, omega = np.asarray(theta, dtype=float), np.asarray(omega, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"theta and omega must be numbers or arrays of numbers, "
                         f"got {theta!r} and {omega!r}") from exc
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(omega))):
        raise ValueError("theta and omega must be finite")
    m, l = as_positive(m, "m"), as_positive(l, "l")
    g, Kp = as_positive(g, "g", strict=False), as_positive(Kp, "Kp", strict=False)
    return 0.5 * m * (l * omega) ** 2 + m * g * l * (1.0 - np.cos(theta)) + 0.5 * Kp * theta**2


def pd_lyapunov(robot, q, v, q_ref, Kp, gravity=False):
    """V = 1/2 v^T M(q) v + 1/2 e^T Kp e, e = q_ref - q (Module 7, "PD control scheme"; Mathiassen,
    Motion control, section 8.5.1).

    Along PD + gravity compensation, tau = g + Kp e - Kd v (Mathiassen, Motion control, eq. 8.51),
    Vdot = -v^T Kd v (8.52). ``gravity=True`` adds the potential energy U(q) (the
    robot's ``energy(q, v)`` replaces the kinetic energy): the function for PD
    *without* gravity compensation, whose Vdot is also -v^T Kd v; its minimum is at
    :func:`pd_equilibrium`, not at q_ref.

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> round(pd_lyapunov(arm, [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0), 6)   # 1/2 100 0.1^2
    0.5
    """
    q = as_vector(q, "q", as_robot(robot, needs=("nq", "nv", "M", "energy")).nq)
    v = as_vector(v, "v", robot.nv)
    e = as_vector(q_ref, "q_ref", robot.nq) - q
    spring = 0.5 * float(e @ as_gain(Kp, "Kp", robot.nq) @ e)
    if gravity:
        return robot.energy(q, v) + spring
    return 0.5 * float(v @ robot.M(q) @ v) + spring


def vdot_along(log, V):
    """Values and time derivative of ``V(q, v)`` along a simulation log (Module 7, "V(t) along simulations").

    Returns ``(V_t, Vdot)``, both of length ``len(log)``: V at each logged state and
    dV/dt by second-order finite differences (``np.gradient`` over ``log.t``).

    >>> from types import SimpleNamespace
    >>> log = SimpleNamespace(t=np.linspace(0, 1, 5), q=np.linspace(0, 1, 5)[:, None], v=np.zeros((5, 1)))
    >>> vdot_along(log, lambda q, v: float(q[0] ** 2))[1]      # d(t^2)/dt = 2 t (ends one-sided)
    array([0.25, 0.5 , 1.  , 1.5 , 1.75])
    """
    if not callable(V):
        raise ValueError(f"V must be callable (q, v) -> float, got {type(V).__name__}")
    if not all(hasattr(log, attr) for attr in ("t", "q", "v")):
        raise ValueError(f"log must be a simulation log with t, q and v (tsidedu.sim.simulate), "
                         f"got {type(log).__name__}")
    t = as_vector(log.t, "log.t")
    if t.size < 2 or len(log.q) != t.size or len(log.v) != t.size:
        raise ValueError(f"log must hold at least 2 samples with as many q and v rows as t, got "
                         f"{t.size}, {len(log.q)} and {len(log.v)}")
    values = np.array([V(q, v) for q, v in zip(log.q, log.v)], dtype=float)
    return values, np.gradient(values, t)


def check_skew_symmetry(robot, q, v, eps=1e-6, C=None):
    """max |N + N^T| for N = Mdot(q, v) - 2 C(q, v) (Mathiassen, Motion control, eq. 7.47; Module 7,
    PD scheme).

    Mdot is the central difference (M(q + eps v) - M(q - eps v)) / (2 eps) (error
    O(eps^2)). ``C`` defaults to ``robot.C`` (Christoffel form: N is skew, the result
    is finite-difference noise); pass another factorisation ``C(q, v)`` to check it --
    one with the same C v but not of Christoffel form is not skew, although
    v^T N v = 0 still holds.

    >>> from tsidedu.robots import Planar2R
    >>> bool(check_skew_symmetry(Planar2R(), [0.3, 0.5], [1.0, -2.0]) < 1e-8)
    True
    """
    q = as_vector(q, "q", as_robot(robot, needs=("nq", "nv", "M", "C")).nq)
    v = as_vector(v, "v", robot.nv)
    eps = as_positive(eps, "eps")
    if C is None:
        C = robot.C
    elif not callable(C):
        raise ValueError(f"C must be callable (q, v) -> matrix, got {type(C).__name__}")
    Mdot = (robot.M(q + eps * v) - robot.M(q - eps * v)) / (2.0 * eps)
    N = Mdot - 2.0 * np.asarray(C(q, v), dtype=float)
    return float(np.abs(N + N.T).max())


def pd_equilibrium(robot, q_ref, Kp, q0=None):
    """Rest point of PD control without gravity compensation, tau = Kp (q_ref - q) - Kd v.

    At rest M q'' + h = tau gives Kp (q_ref - q) = g(q) (Module 7, "PD control
    scheme"; Mathiassen, Motion control, eq. 8.53 without the g(q) of the controller), solved with
    ``scipy.optimize.root`` from ``q0`` (default ``q_ref``). The steady-state error is
    q - q_ref = -Kp^-1 g(q). The equation may have several roots (Module 7: "f(X) = 0
    can have more than one solution"); the one nearest ``q0`` is returned.

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> q = pd_equilibrium(arm, [0.0, 0.0], Kp=5000.0)
    >>> bool(np.allclose(5000.0 * (0.0 - q), arm.g(q)))
    True
    """
    q_ref = as_vector(q_ref, "q_ref", as_robot(robot, needs=("nq", "g")).nq)
    Kp = as_gain(Kp, "Kp", robot.nq)
    start = q_ref if q0 is None else as_vector(q0, "q0", robot.nq)
    sol = root(lambda q: Kp @ (q - q_ref) + robot.g(q), start)
    if not sol.success:
        raise ValueError(f"pd_equilibrium: no rest point found from q0={start} ({sol.message}); "
                         f"try another q0 or a larger Kp")
    return sol.x
