"""A single link driven by a permanent-magnet DC motor through a gear (Module 7, lecture 2).

Conventions of the slides ("Control of a single link", eqs. (7)-(8)):

* the gear ratio is ``n = theta_l / theta_m`` (load angle over motor angle, ``n << 1``,
  about 0.01 for a 100:1 reduction);
* every state, input and transfer function of this module is on the **motor side**:
  ``theta = theta_m``, ``Omega = dtheta_m/dt``. The link angle is ``theta_l = n * theta``.

Derivation of eq. (7): gear 1, ``Jm thdd_m + fm thd_m + T1 = Tm``; link + gear 2,
``Jl thdd_l + fl thd_l = T2 + Tl``; lossless teeth ``T1 thd_m = T2 thd_l`` so ``T1 = n T2``.
Eliminating ``T1, T2`` with ``theta_l = n theta_m``::

    (Jm + n^2 Jl) thdd_m + (fm + n^2 fl) thd_m = Tm + n Tl               (7)

With ``Tm = Kt i_a`` and the armature ``La di_a/dt + Ra i_a + Kg thd_m = Va``, setting
``La = 0`` gives ``i_a = (Va - Kg Omega) / Ra`` and eq. (8)::

    J dOmega/dt + F Omega = K Va + Td,  J = Jm + n^2 Jl,  F = fm + n^2 fl + Kt Kg / Ra,
                                        K = Kt / Ra,      Td = n Tl                    (8)

Units: SI (kg m^2, N m s/rad, N m/A, V s/rad, ohm, H, V, rad, rad/s).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import control
import numpy as np

from ._checks import as_array, as_finite_scalar, as_positive, as_vector

__all__ = ["DCMotorLink", "MotorResponse"]


class MotorResponse(NamedTuple):
    """Time histories returned by :meth:`DCMotorLink.simulate` (motor side)."""

    t: np.ndarray  #: time [s]
    theta: np.ndarray  #: motor angle theta_m [rad] (link angle = n * theta)
    omega: np.ndarray  #: motor speed Omega [rad/s]
    current: np.ndarray  #: armature current i_a [A] (motor torque = Kt * current)


@dataclass(frozen=True)
class DCMotorLink:
    """Link of inertia ``Jl`` driven by a DC motor through a gear ``n = theta_l/theta_m``.

    Module 7, lecture 2, eqs. 7-8. All quantities refer to the motor shaft (see the
    module docstring). ``La = 0`` (the slides' assumption for small servo motors) makes
    the model first order in ``Omega``; ``La > 0`` keeps the armature current as a state.
    Parameters are validated (``ValueError`` naming the argument) and frozen: build a
    perturbed motor with ``dataclasses.replace(motor, Kt=...)``.

    >>> m = DCMotorLink(Jm=2e-4, fm=1e-4, Jl=1.0, fl=0.5, n=0.01, Kt=0.05, Kg=0.05, Ra=1.0)
    >>> round(m.J, 9), round(m.F, 9), m.K        # J = Jm + n^2 Jl, F = fm + n^2 fl + Kt Kg/Ra
    (0.0003, 0.00265, 0.05)
    """

    Jm: float  #: motor rotor inertia [kg m^2]
    fm: float  #: viscous friction at the motor shaft [N m s/rad]
    Jl: float  #: load (link + gear 2) inertia [kg m^2]
    fl: float  #: viscous friction at the load [N m s/rad]
    n: float  #: gear ratio theta_l / theta_m (< 1 for a reduction)
    Kt: float  #: torque constant [N m/A]
    Kg: float  #: back-emf constant [V s/rad]
    Ra: float  #: armature resistance [ohm]
    La: float = 0.0  #: armature inductance [H]; 0 neglects it (slides)

    def __post_init__(self):
        for name in ("Jm", "fm", "Jl", "fl", "Kg", "La"):
            object.__setattr__(self, name, as_positive(getattr(self, name), name, strict=False))
        for name in ("n", "Kt", "Ra"):
            object.__setattr__(self, name, as_positive(getattr(self, name), name))
        if self.J <= 0.0:
            raise ValueError("Jm and Jl must not both be 0 (J = Jm + n**2 * Jl must be > 0)")

    # -- eq. (8) coefficients --------------------------------------------------------
    @property
    def J(self):
        """Inertia seen by the motor, ``J = Jm + n^2 Jl`` (Module 7, eq. 8)."""
        return self.Jm + self.n**2 * self.Jl

    @property
    def f(self):
        """Mechanical viscous friction seen by the motor, ``fm + n^2 fl`` (Module 7, eq. 7)."""
        return self.fm + self.n**2 * self.fl

    @property
    def F(self):
        """Total damping ``F = fm + n^2 fl + Kt Kg / Ra`` (Module 7, eq. 8); back emf adds damping."""
        return self.f + self.Kt * self.Kg / self.Ra

    @property
    def K(self):
        """Voltage-to-torque gain ``K = Kt / Ra`` (Module 7, eq. 8)."""
        return self.Kt / self.Ra

    @property
    def K0(self):
        """Open-loop DC gain of the speed, ``K0 = K / F`` (Module 7: ``Omega = (K/F) Va = K0 Va``).

        >>> round(DCMotorLink(1.0, 0.5, 0.0, 0.0, 1.0, 2.0, 0.0, 1.0).K0, 6)
        4.0
        """
        return self.K / self.F

    def disturbance_torque(self, Tl):
        """Disturbance torque on the motor shaft ``Td = n Tl`` (Module 7, eq. 8).

        ``Tl`` is the external torque acting on the link; the gear divides it by ``1/n``.

        >>> round(float(DCMotorLink(1e-4, 0, 1.0, 0, 0.01, 0.05, 0.05, 1.0).disturbance_torque(2.0)), 6)
        0.02
        """
        return self.n * as_array(Tl, "Tl")

    # -- transfer functions -----------------------------------------------------------
    def _char_poly(self):
        """``(J s + f)(tau_e s + 1) + Kt Kg / Ra`` with ``tau_e = La / Ra``; ``J s + F`` if La = 0."""
        tau_e = self.La / self.Ra
        poly = np.polyadd(np.polymul([self.J, self.f], [tau_e, 1.0]), [self.Kt * self.Kg / self.Ra])
        return np.trim_zeros(poly, "f")

    def speed_tf(self):
        """Speed per armature voltage ``Omega(s)/Va(s) = K / (J s + F)`` (Module 7, lecture 2).

        With ``La > 0`` the exact ``K / ((J s + f)(tau_e s + 1) + Kt Kg/Ra)``, ``tau_e = La/Ra``,
        which reduces to the slide formula for ``La = 0``.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> G = m.speed_tf()
        >>> G.num[0][0], G.den[0][0]          # 2 / (s + 0.5)
        (array([2.]), array([1. , 0.5]))
        """
        return control.tf([self.K], self._char_poly())

    def disturbance_tf(self):
        """Speed per disturbance torque ``Omega(s)/Td(s) = 1 / (J s + F)`` (Module 7, lecture 2).

        With ``La > 0``: ``(tau_e s + 1) / ((J s + f)(tau_e s + 1) + Kt Kg/Ra)``.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> float(m.disturbance_tf().dcgain())     # 1 / F
        2.0
        """
        return control.tf(np.trim_zeros([self.La / self.Ra, 1.0], "f"), self._char_poly())

    def position_tf(self):
        """Motor angle per voltage ``theta(s)/Va(s) = K / (s (J s + F))`` (Module 7, lecture 2).

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.position_tf().den[0][0]             # s (s + 0.5)
        array([1. , 0.5, 0. ])
        """
        return control.tf([self.K], np.polymul(self._char_poly(), [1.0, 0.0]))

    # -- state space --------------------------------------------------------------------
    def state_space(self):
        """State-space model, inputs ``(Va, Td)``, outputs ``(theta, omega)`` (Module 7, lecture 2).

        ``La > 0``: states ``(theta, omega, i)`` from eq. (7) with ``Tm = Kt i`` and
        ``La di/dt = Va - Ra i - Kg omega``. ``La = 0``: the current equation becomes
        algebraic, ``i = (Va - Kg omega) / Ra``; substituting it gives eq. (8) and the states
        are ``(theta, omega)`` only (the ``La -> 0`` limit of the 3-state model).

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.state_space().A                   # [[0, 1], [0, -F/J]]
        array([[ 0. ,  1. ],
               [ 0. , -0.5]])
        """
        J, Kt, Kg, Ra, La = self.J, self.Kt, self.Kg, self.Ra, self.La
        if La == 0.0:
            A = [[0.0, 1.0], [0.0, -self.F / J]]
            B = [[0.0, 0.0], [self.K / J, 1.0 / J]]
            states = ["theta", "omega"]
        else:
            A = [[0.0, 1.0, 0.0], [0.0, -self.f / J, Kt / J], [0.0, -Kg / La, -Ra / La]]
            B = [[0.0, 0.0], [0.0, 1.0 / J], [1.0 / La, 0.0]]
            states = ["theta", "omega", "i"]
        C = np.eye(2, len(states))
        return control.ss(A, B, C, np.zeros((2, 2)), states=states,
                          inputs=["Va", "Td"], outputs=["theta", "omega"])

    def discretize(self, Ts):
        """Exact zero-order-hold discretisation of :meth:`state_space` with period ``Ts``.

        Module 7 "Digital control": the D/A converter holds ``Va`` constant over each sample,
        so ``x[k+1] = Ad x[k] + Bd u[k]`` with ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] Ts)``
        (computed by ``control.c2d(sys, Ts, 'zoh')``).

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> d = m.discretize(1e-3)
        >>> d.dt, round(float(d.A[1, 1]), 9)     # exp(-F/J Ts)
        (0.001, 0.999500125)
        """
        return control.c2d(self.state_space(), as_positive(Ts, "Ts"), "zoh")

    def simulate(self, t, Va, Td=0.0, x0=None):
        """Response to an armature voltage ``Va(t)`` and disturbance ``Td(t)`` (motor side).

        Integrates :meth:`state_space` with ``control.forced_response`` (inputs linear between
        samples). ``t``: equally spaced increasing times; ``Va``, ``Td``: scalars or arrays
        like ``t``; ``x0``: initial ``(theta, omega[, i])``, zero by default. With ``La = 0``
        the current is ``(Va - Kg omega) / Ra``.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> r = m.simulate(np.linspace(0.0, 20.0, 2001), Va=1.0)
        >>> round(float(r.omega[-1]), 3)         # -> K0 * Va = 4 (1 - e^-10)
        4.0
        """
        t = as_vector(t, "t")
        dt = np.diff(t)
        if t.size < 2 or np.any(dt <= 0) or not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
            raise ValueError("t must be an equally spaced, increasing vector of at least 2 times")
        Va, Td = (self._signal(u, name, t.size) for u, name in ((Va, "Va"), (Td, "Td")))
        sys = self.state_space()
        x0 = np.zeros(sys.nstates) if x0 is None else as_vector(x0, "x0", sys.nstates)
        res = control.forced_response(sys, timepts=t, inputs=np.vstack([Va, Td]), initial_state=x0)
        theta, omega = res.outputs
        current = res.states[2] if sys.nstates == 3 else (Va - self.Kg * omega) / self.Ra
        return MotorResponse(t, theta, omega, current)

    @staticmethod
    def _signal(u, name, size):
        u = as_vector(u, name)
        if u.size == 1:
            return np.full(size, u[0])
        if u.size != size:
            raise ValueError(f"{name} must be a scalar or have one entry per time in t "
                             f"({size}), got {u.size}")
        return u

    # -- feedback (Module 7, "Analysis - s-domain approach") ---------------------------------
    def closed_loop_speed_tf(self, Kp):
        """``Omega/Omega_d`` for ``Va = Kp (Omega_d - Omega)``: ``K Kp / (J s + F + K Kp)`` (Module 7).

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.closed_loop_speed_tf(Kp=1.0).poles().real   # -(F + K Kp) / J
        array([-2.5])
        """
        return control.feedback(as_positive(Kp, "Kp") * self.speed_tf(), 1)

    def closed_loop_position_tf(self, Kp, Kd=0.0):
        """``theta/theta_d`` for ``Va = Kp e + Kd de/dt``, ``e = theta_d - theta`` (Module 7, PD control).

        ``(K Kp + s K Kd) / (J s^2 + (F + K Kd) s + K Kp)``; with ``Kd = 0`` this is the slide's
        ``w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)``, ``w_n^2 = K Kp / J``, ``zeta = F / (2 sqrt(J K Kp))``.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.closed_loop_position_tf(Kp=2.0).den[0][0]   # s^2 + 0.5 s + 4
        array([1. , 0.5, 4. ])
        """
        D = control.tf([as_positive(Kd, "Kd", strict=False), as_positive(Kp, "Kp")], [1.0])
        return control.feedback(D * self.position_tf(), 1)

    def steady_state_speed(self, Omega_d, Kp, Td=0.0, feedback=True):
        """Steady-state speed under the proportional speed controller (Module 7, lecture 2).

        ``feedback=True`` (``Va = Kp (Omega_d - Omega)``)::

            Omega = K0 Kp / (1 + K0 Kp) Omega_d + K0 / (1 + K0 Kp) (Td / K)

        ``feedback=False`` (open loop ``Va = Kp Omega_d``): ``Omega = K0 Kp Omega_d + K0 Td / K``.
        Independent of ``La`` and ``J``.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.steady_state_speed(Omega_d=1.0, Kp=1.0)     # K0 Kp = 4 -> 4/5
        0.8
        >>> m.steady_state_speed(Omega_d=1.0, Kp=0.25, feedback=False)   # Kp = 1/K0
        1.0
        """
        Omega_d = as_finite_scalar(Omega_d, "Omega_d")
        Kp = as_positive(Kp, "Kp")
        Td = as_finite_scalar(Td, "Td")
        loop = 1.0 + self.K0 * Kp if feedback else 1.0
        return (self.K0 * Kp * Omega_d + self.K0 * Td / self.K) / loop

    def sensitivity(self, Kp):
        """Sensitivity of the closed-loop steady speed to ``K0``: ``1 / (1 + K0 Kp)`` (Module 7).

        Slide: ``dOmega'/Omega' = 1/(1 + K0 Kp) * dK0/K0`` -- an x % change of ``K0 = K/F``
        changes the closed-loop speed by ``x/(1 + K0 Kp)`` %, against x % in open loop.

        >>> m = DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
        >>> m.sensitivity(Kp=24.75)                       # 1 / (1 + 4 * 24.75)
        0.01
        """
        return 1.0 / (1.0 + self.K0 * as_positive(Kp, "Kp"))
