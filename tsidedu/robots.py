"""Robot models: the closed-form planar 2R arm and any pinocchio model, behind one interface.

:class:`Robot` is the interface (a ``typing.Protocol``) that :class:`Planar2R` and
:class:`PinRobot` implement and that controllers (:mod:`tsidedu.control`), the simulator
(:mod:`tsidedu.sim`) and the viewer (:mod:`tsidedu.viz`) rely on. The dynamics are
M(q) v' + h(q, v) = tau with h = C(q, v) v + g(q) (Del Prete, Joint-Space Control, eq. 1).
The tip position is ``fk(q)``; ``jacobian(q)`` and ``dJv(q, v)`` are *its* Jacobian and
acceleration bias on every robot, p'' = J a + J' v (2-D on the 2R, 3-D on a pinocchio
model, whose 6-D frame Jacobian is :meth:`PinRobot.frame_jacobian`).

Two tiers, as in pinocchio's examples: the checked methods (``M``, ``h``,
``inverse_dynamics``, ...) validate their arguments; ``dynamics``, ``rnea`` and ``aba``
take float arrays of the right size unchecked, for per-step loops.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ._checks import as_matrix, as_positive, as_vector

__all__ = ["Robot", "Planar2R", "PinRobot"]


@runtime_checkable
class Robot(Protocol):
    """The robot interface: sizes, limits, dynamics (checked and fast tiers), tip kinematics,
    model variants and what a viewer needs to draw it.

    >>> isinstance(Planar2R(), Robot), isinstance("arm", Robot)
    (True, False)
    """

    nq: int
    nv: int
    tau_max: np.ndarray
    v_max: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    visual_model: object            # pinocchio GeometryModel of the meshes, or None (links and joints)

    def M(self, q): ...
    def C(self, q, v): ...
    def g(self, q): ...
    def h(self, q, v): ...
    def inverse_dynamics(self, q, v, a): ...
    def forward_dynamics(self, q, v, tau): ...
    def energy(self, q, v): ...
    def dynamics(self, q, v): ...
    def rnea(self, q, v, a): ...
    def aba(self, q, v, tau): ...
    def fk(self, q): ...
    def jacobian(self, q): ...
    def dJv(self, q, v): ...
    def ik(self, x, q_guess=None, **options): ...      # options: Planar2R elbow_up, PinRobot rotation
    def joint_positions(self, q): ...
    def perturbed(self, mass_scale=1.1, com_scale=1.05): ...
    def with_payload(self, mass): ...


class _RobotChecks:
    """Argument checks shared by both robot classes."""

    nq: int
    nv: int

    def _q(self, q):
        return as_vector(q, "q", self.nq)

    def _v(self, v, name="v"):
        return as_vector(v, name, self.nv)


class Planar2R(_RobotChecks):
    """Planar two-link arm in the vertical plane, closed-form dynamics (Schöner, Motor control; Module 7).

    Joint angles are measured from the +x axis (q2 relative to link 1),
    gravity acts along -y, ``payload`` is a point mass at the tip.
    Link i has length ``li``, centre of mass at ``ri`` from its joint, mass
    ``mi`` and inertia ``Ii`` about its centre of mass (z axis). The defaults are
    the arm of the Module 7 simulation study (its payload is 2.5 kg).

    From the Lagrangian (Schöner, Motor control, "two-link planar robot"), with
    s2 = sin q2, c2 = cos q2::

        alpha = I1 + I2 + m1 r1^2 + (m2 + mp) l1^2 + m2 r2^2 + mp l2^2
        beta  = (m2 r2 + mp l2) l1
        delta = I2 + m2 r2^2 + mp l2^2
        M = [[alpha + 2 beta c2, delta + beta c2], [delta + beta c2, delta]]
        C = [[-beta s2 v2, -beta s2 (v1 + v2)], [beta s2 v1, 0]]

    >>> arm = Planar2R()
    >>> np.round(arm.M([0.0, 0.0]), 3)
    array([[40.74 , 12.538],
           [12.538,  5.276]])
    >>> np.round(arm.g([0.0, 0.0]), 2)
    array([287.89,  71.24])
    """

    nq = nv = 2

    def __init__(self, l1=1.0, l2=1.0, r1=0.773, r2=0.583, m1=12.456, m2=12.456,
                 I1=1.042, I2=1.042, payload=0.0, g=9.81):
        self.l1, self.l2 = as_positive(l1, "l1"), as_positive(l2, "l2")
        self.r1, self.r2 = as_positive(r1, "r1", strict=False), as_positive(r2, "r2", strict=False)
        self.m1, self.m2 = as_positive(m1, "m1"), as_positive(m2, "m2")
        self.I1, self.I2 = as_positive(I1, "I1", strict=False), as_positive(I2, "I2", strict=False)
        self.payload = as_positive(payload, "payload", strict=False)
        self.gravity = as_positive(g, "g", strict=False)
        mp = self.payload
        self.alpha = (self.I1 + self.I2 + self.m1 * r1**2 + (self.m2 + mp) * l1**2
                      + self.m2 * r2**2 + mp * l2**2)
        self.beta = (self.m2 * r2 + mp * l2) * l1
        self.delta = self.I2 + self.m2 * r2**2 + mp * l2**2
        # gravity torque coefficients: g1 = k1 cos q1 + k2 cos(q1+q2), g2 = k2 cos(q1+q2)
        self._k1 = (self.m1 * r1 + (self.m2 + mp) * l1) * self.gravity
        self._k2 = (self.m2 * r2 + mp * l2) * self.gravity
        inf = np.full(2, np.inf)
        self.tau_max, self.v_max, self.q_min, self.q_max = inf, inf.copy(), -inf, inf.copy()

    def __repr__(self):
        return (f"Planar2R(l1={self.l1}, l2={self.l2}, r1={self.r1}, r2={self.r2}, "
                f"m1={self.m1}, m2={self.m2}, I1={self.I1}, I2={self.I2}, "
                f"payload={self.payload}, g={self.gravity})")

    visual_model = None           # drawn as links and joints (tsidedu.viz), no meshes

    def perturbed(self, mass_scale=1.1, com_scale=1.05):
        """An estimated model: link masses x ``mass_scale``, centre-of-mass distances x ``com_scale``.

        The defaults are the model error of the Module 7 2R simulation study ("10 % error
        in m_i and 5 % error in r_i"); inertias about the CoM, lengths and the payload are
        kept. The robot itself is not modified.

        >>> est = Planar2R().perturbed()
        >>> round(est.m1, 4), round(est.r1, 5)
        (13.7016, 0.81165)
        """
        ms, cs = as_positive(mass_scale, "mass_scale"), as_positive(com_scale, "com_scale")
        return Planar2R(self.l1, self.l2, self.r1 * cs, self.r2 * cs, self.m1 * ms, self.m2 * ms,
                        self.I1, self.I2, self.payload, self.gravity)

    def with_payload(self, mass):
        """The arm carrying ``mass`` (kg) more as a point mass at the tip.

        >>> Planar2R(payload=1.0).with_payload(1.5).payload
        2.5
        """
        mass = as_positive(mass, "mass", strict=False)
        return Planar2R(self.l1, self.l2, self.r1, self.r2, self.m1, self.m2, self.I1, self.I2,
                        self.payload + mass, self.gravity)

    # unchecked math on float arrays (used by the simulator's inner loop)
    def _M(self, q):
        c2 = np.cos(q[1])
        m12 = self.delta + self.beta * c2
        return np.array([[self.alpha + 2.0 * self.beta * c2, m12], [m12, self.delta]])

    def _C(self, q, v):
        bs2 = self.beta * np.sin(q[1])
        return np.array([[-bs2 * v[1], -bs2 * (v[0] + v[1])], [bs2 * v[0], 0.0]])

    def _g(self, q):
        c12 = self._k2 * np.cos(q[0] + q[1])
        return np.array([self._k1 * np.cos(q[0]) + c12, c12])

    def _h(self, q, v):
        return self._C(q, v) @ v + self._g(q)

    def rnea(self, q, v, a):
        """tau = M(q) a + h(q, v), unchecked: the fast tier (float arrays of ``nv``)."""
        return self._M(q) @ a + self._h(q, v)

    def aba(self, q, v, tau):
        """a = M(q)^-1 (tau - h(q, v)), unchecked: the fast tier (float arrays of ``nv``)."""
        return np.linalg.solve(self._M(q), tau - self._h(q, v))

    def dynamics(self, q, v):
        """(M(q), h(q, v)), unchecked: the fast tier of per-step loops (float arrays of ``nv``)."""
        return self._M(q), self._h(q, v)

    def M(self, q):
        """Joint-space inertia matrix M(q) (Schöner, Motor control, 2R example)."""
        return self._M(self._q(q))

    def C(self, q, v):
        """Coriolis/centrifugal matrix in Christoffel form, so that M' - 2C is skew (Schöner, Motor control)."""
        return self._C(self._q(q), self._v(v))

    def g(self, q):
        """Gravity torque g(q) = dU/dq for gravity along -y.

        >>> np.round(Planar2R().g([np.pi / 2, 0.0]), 12) + 0.0
        array([0., 0.])
        """
        return self._g(self._q(q))

    def h(self, q, v):
        """Nonlinear effects h(q, v) = C(q, v) v + g(q) (Del Prete, Joint-Space Control, eq. 1)."""
        return self._h(self._q(q), self._v(v))

    def inverse_dynamics(self, q, v, a):
        """tau = M(q) a + h(q, v) (Del Prete, Joint-Space Control, eq. 1)."""
        return self.rnea(self._q(q), self._v(v), self._v(a, "a"))

    def forward_dynamics(self, q, v, tau):
        """a = M(q)^-1 (tau - h(q, v)) (Del Prete, Joint-Space Control, eq. 1)."""
        return self.aba(self._q(q), self._v(v), self._v(tau, "tau"))

    def energy(self, q, v):
        """Mechanical energy 1/2 v^T M v + U(q), U = k1 sin q1 + k2 sin(q1 + q2) (Module 7, Lyapunov).

        >>> float(np.round(Planar2R().energy([0.0, 0.0], [1.0, 0.0]), 4))
        20.3701
        """
        q, v = self._q(q), self._v(v)
        return float(0.5 * v @ self._M(q) @ v + self._k1 * np.sin(q[0]) + self._k2 * np.sin(q[0] + q[1]))

    def fk(self, q):
        """Tip position (x, y).

        >>> Planar2R().fk([0.0, np.pi / 2])
        array([1., 1.])
        """
        q1, q2 = self._q(q)
        return np.array([self.l1 * np.cos(q1) + self.l2 * np.cos(q1 + q2),
                         self.l1 * np.sin(q1) + self.l2 * np.sin(q1 + q2)])

    def jacobian(self, q):
        """Tip Jacobian d fk / dq (2 x 2)."""
        q1, q2 = self._q(q)
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
        return np.array([[-self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
                         [self.l1 * c1 + self.l2 * c12, self.l2 * c12]])

    def dJv(self, q, v):
        """Tip acceleration bias J'(q, v) v, so that x'' = J a + J' v."""
        q1, q2 = self._q(q)
        v1, v2 = self._v(v)
        w1, w12 = v1**2, (v1 + v2) ** 2
        return np.array([-self.l1 * np.cos(q1) * w1 - self.l2 * np.cos(q1 + q2) * w12,
                         -self.l1 * np.sin(q1) * w1 - self.l2 * np.sin(q1 + q2) * w12])

    def ik(self, x, q_guess=None, *, elbow_up=True):
        """Joint angles reaching the tip position ``x`` (law of cosines).

        ``elbow_up=True`` picks q2 <= 0 (elbow above the line base-tip for a tip
        to the right of the base), ``False`` the mirror solution q2 >= 0.
        With ``q_guess`` each angle is shifted by a multiple of 2 pi to the one nearest
        the guess, so that a path sampled with the previous solution as guess stays
        continuous across the +-pi branch cut of ``arctan2``.
        Raises ``ValueError`` if ``x`` is outside the annulus |l1 - l2| <= |x| <= l1 + l2.

        >>> np.round(Planar2R().ik([1.0, 1.0], elbow_up=False), 6)
        array([0.      , 1.570796])
        >>> np.round(Planar2R().ik([-2.0, -1e-9], q_guess=[3.1, 0.0]), 6) + 0.0
        array([3.141593, 0.      ])
        """
        px, py = as_vector(x, "x", 2)
        r2 = px * px + py * py
        c2 = (r2 - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        if not -1.0 - 1e-12 <= c2 <= 1.0 + 1e-12:
            raise ValueError(
                f"x={np.array([px, py])} is outside the workspace: |x| = {np.sqrt(r2):.4g} m, "
                f"expected {abs(self.l1 - self.l2):.4g} <= |x| <= {self.l1 + self.l2:.4g} m")
        q2 = np.arccos(np.clip(c2, -1.0, 1.0))
        if elbow_up:
            q2 = -q2
        q1 = np.arctan2(py, px) - np.arctan2(self.l2 * np.sin(q2), self.l1 + self.l2 * np.cos(q2))
        q = np.array([q1, q2])
        if q_guess is not None:
            guess = as_vector(q_guess, "q_guess", 2)
            q = q + 2.0 * np.pi * np.round((guess - q) / (2.0 * np.pi))
        return q

    def joint_positions(self, q):
        """Base, elbow and tip as the rows of a 3 x 3 array (z = 0), for stick drawings.

        >>> Planar2R().joint_positions([0.0, np.pi / 2]).round(12) + 0.0
        array([[0., 0., 0.],
               [1., 0., 0.],
               [1., 1., 0.]])
        """
        q1, q2 = self._q(q)
        elbow = [self.l1 * np.cos(q1), self.l1 * np.sin(q1), 0.0]
        tip = [elbow[0] + self.l2 * np.cos(q1 + q2), elbow[1] + self.l2 * np.sin(q1 + q2), 0.0]
        return np.array([[0.0, 0.0, 0.0], elbow, tip])


class PinRobot(_RobotChecks):
    """Any fixed-base pinocchio model with a tip frame, behind the common robot interface.

    Explicit ``model``/``data`` as in pinocchio's examples; each method runs one
    algorithm. ``fk`` is the tip frame's position, ``jacobian``/``dJv`` its 3 x n Jacobian
    and bias (as on every :class:`Robot`); :meth:`frame_jacobian`/:meth:`frame_dJv` are the
    6-D ones (linear; angular) in the world-aligned frame at the tip
    (``pin.LOCAL_WORLD_ALIGNED``). Limits come from the model (URDF). ``payload`` (kg)
    records a point mass at the tip that the model already holds (:meth:`with_payload`), so
    that :meth:`perturbed` leaves it out of the model error.

    >>> import pinocchio as pin
    >>> arm = PinRobot.planar2r()
    >>> np.allclose(arm.M([0.3, -0.7]), Planar2R().M([0.3, -0.7]), atol=1e-10)
    True
    """

    def __init__(self, model, frame, visual_model=None, collision_model=None, name=None, payload=0.0):
        import pinocchio as pin

        if not isinstance(model, pin.Model):
            raise ValueError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        if not isinstance(frame, str):
            raise ValueError(f"frame must be the name (str) of a frame of the model, got {frame!r}")
        self._pin = pin
        self.model = model
        self.data = model.createData()
        if not model.existFrame(frame):
            raise ValueError(f"frame={frame!r} is not a frame of the model; "
                             f"expected one of {[f.name for f in model.frames]}")
        if model.nq != model.nv:
            raise ValueError(f"model must have nq == nv (revolute/prismatic joints), "
                             f"got nq={model.nq}, nv={model.nv}")
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.visual_model, self.collision_model = visual_model, collision_model
        self.name = name or model.name
        self.payload = as_positive(payload, "payload", strict=False)   # kg at the tip, part of model
        self.nq, self.nv = model.nq, model.nv
        self.tau_max = np.array(model.effortLimit, dtype=float)
        self.v_max = np.array(model.velocityLimit, dtype=float)
        self.q_min = np.array(model.lowerPositionLimit, dtype=float)
        self.q_max = np.array(model.upperPositionLimit, dtype=float)
        self._zero = np.zeros(self.nv)
        self._J = np.zeros((6, self.nv))

    def __repr__(self):
        return f"PinRobot({self.name!r}, nq={self.nq}, frame={self.frame!r})"

    # -- constructors -------------------------------------------------------
    @classmethod
    def planar2r(cls, l1=1.0, l2=1.0, r1=0.773, r2=0.583, m1=12.456, m2=12.456,
                 I1=1.042, I2=1.042, payload=0.0, g=9.81):
        """The :class:`Planar2R` arm built as a pinocchio model (same parameters).

        Two revolute z joints in the x-y plane, gravity along -y, the payload a
        point mass on link 2 at the tip, and a ``"tip"`` frame there.
        """
        import pinocchio as pin

        ref = Planar2R(l1, l2, r1, r2, m1, m2, I1, I2, payload, g)  # validates the numbers
        model = pin.Model()
        model.name = "planar2r"
        parent = 0
        for i, (offset, r, m, inertia) in enumerate(
                [(0.0, ref.r1, ref.m1, ref.I1), (ref.l1, ref.r2, ref.m2, ref.I2)]):
            placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
            parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
            body = pin.Inertia(m, np.array([r, 0.0, 0.0]), np.diag([inertia, inertia, inertia]))
            model.appendBodyToJoint(parent, body, pin.SE3.Identity())
        tip = pin.SE3(np.eye(3), np.array([ref.l2, 0.0, 0.0]))
        model.addFrame(pin.Frame("tip", parent, tip, pin.FrameType.OP_FRAME))
        model.gravity.linear = np.array([0.0, -ref.gravity, 0.0])
        n = model.nv
        model.effortLimit, model.velocityLimit = np.full(n, np.inf), np.full(n, np.inf)
        model.lowerPositionLimit, model.upperPositionLimit = np.full(n, -np.inf), np.full(n, np.inf)
        return cls(model, "tip", name="planar2r").with_payload(ref.payload)

    @classmethod
    def ur5(cls, frame="tool0"):
        """The UR5 arm from example-robot-data, with its URDF torque and velocity limits."""
        import example_robot_data

        robot = example_robot_data.load("ur5")
        return cls(robot.model, frame, robot.visual_model, robot.collision_model, name="ur5")

    # -- model variants -------------------------------------------------------
    def _tip_mass(self, mass):
        """A point mass at the tip frame, as the inertia of the frame's parent joint."""
        frame = self.model.frames[self.frame_id]
        return frame.parentJoint, self._pin.Inertia(mass, frame.placement.translation, np.zeros((3, 3)))

    def _variant(self, model, payload, name=None):
        return PinRobot(model, self.frame, self.visual_model, self.collision_model, name=name or self.name,
                        payload=payload)

    def with_payload(self, mass):
        """The robot carrying ``mass`` (kg) more as a point mass at its tip frame.

        >>> arm = PinRobot.planar2r().with_payload(2.5)
        >>> bool(np.allclose(arm.M([0.3, -0.7]), Planar2R(payload=2.5).M([0.3, -0.7]), atol=1e-10))
        True
        """
        mass = as_positive(mass, "mass", strict=False)
        model = self.model.copy()
        joint, point = self._tip_mass(mass)
        model.inertias[joint] = model.inertias[joint] + point
        return self._variant(model, self.payload + mass)

    def perturbed(self, mass_scale=1.1, com_scale=1.05):
        """An estimated model: every body's mass x ``mass_scale`` and CoM lever x ``com_scale``
        (rotational inertias about the CoM kept), the payload kept as it is -- the model error
        of the Module 7 2R simulation study, as :meth:`Planar2R.perturbed`.
        """
        ms, cs = as_positive(mass_scale, "mass_scale"), as_positive(com_scale, "com_scale")
        pin = self._pin
        model = self.model.copy()
        joint, point = self._tip_mass(self.payload)
        model.inertias[joint] = model.inertias[joint] - point
        for i, body in enumerate(model.inertias):
            model.inertias[i] = pin.Inertia(body.mass * ms, body.lever * cs, body.inertia)
        model.inertias[joint] = model.inertias[joint] + point
        return self._variant(model, self.payload, name=f"{self.name} (estimate)")

    # -- dynamics -------------------------------------------------------------
    def M(self, q):
        """Joint-space inertia matrix, pinocchio CRBA (upper triangle mirrored)."""
        M = self._pin.crba(self.model, self.data, self._q(q))
        return np.triu(M) + np.triu(M, 1).T

    def C(self, q, v):
        """Coriolis matrix (Christoffel form), ``pin.computeCoriolisMatrix``."""
        return self._pin.computeCoriolisMatrix(self.model, self.data, self._q(q), self._v(v)).copy()

    def g(self, q):
        """Generalized gravity g(q), ``pin.computeGeneralizedGravity``."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, self._q(q)).copy()

    def h(self, q, v):
        """Nonlinear effects C(q, v) v + g(q), ``pin.nonLinearEffects``."""
        return self._pin.nonLinearEffects(self.model, self.data, self._q(q), self._v(v)).copy()

    def rnea(self, q, v, a):
        """tau = M a + h, ``pin.rnea``, unchecked: the fast tier (float arrays of ``nv``)."""
        return self._pin.rnea(self.model, self.data, q, v, a)

    def aba(self, q, v, tau):
        """a = M^-1 (tau - h), ``pin.aba``, unchecked: the fast tier (float arrays of ``nv``)."""
        return self._pin.aba(self.model, self.data, q, v, tau)

    def dynamics(self, q, v):
        """(M(q), h(q, v)), unchecked: ``pin.crba`` (full matrix) and ``pin.nonLinearEffects``,
        the fast tier of per-step loops (float arrays of ``nv``)."""
        pin = self._pin
        return pin.crba(self.model, self.data, q), pin.nonLinearEffects(self.model, self.data, q, v)

    def inverse_dynamics(self, q, v, a):
        """tau = M a + h, ``pin.rnea`` (Del Prete, Joint-Space Control, eq. 1)."""
        return self._pin.rnea(self.model, self.data, self._q(q), self._v(v), self._v(a, "a")).copy()

    def forward_dynamics(self, q, v, tau):
        """a = M^-1 (tau - h), ``pin.aba`` (Del Prete, Joint-Space Control, eq. 1)."""
        return self._pin.aba(self.model, self.data, self._q(q), self._v(v), self._v(tau, "tau")).copy()

    def energy(self, q, v):
        """Mechanical energy 1/2 v^T M v + U(q), ``pin.computeMechanicalEnergy``."""
        return float(self._pin.computeMechanicalEnergy(self.model, self.data, self._q(q), self._v(v)))

    # -- kinematics -----------------------------------------------------------
    def pose(self, q):
        """4 x 4 homogeneous transform of the tip frame in the world."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        return self.data.oMf[self.frame_id].homogeneous.copy()

    def fk(self, q):
        """Tip frame position in the world (3-vector)."""
        return self.pose(q)[:3, 3]

    def frame_jacobian(self, q):
        """6 x n tip frame Jacobian (linear; angular) in the world-aligned frame,
        ``pin.computeFrameJacobian(..., pin.LOCAL_WORLD_ALIGNED)``."""
        pin = self._pin
        return pin.computeFrameJacobian(self.model, self.data, self._q(q), self.frame_id,
                                        pin.LOCAL_WORLD_ALIGNED).copy()

    def frame_dJv(self, q, v):
        """6-vector J'(q, v) v of :meth:`frame_jacobian`: the tip's classical acceleration
        (linear; angular) when a = 0, ``pin.getFrameClassicalAcceleration``."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self._q(q), self._v(v), self._zero)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.frame_id,
                                                pin.LOCAL_WORLD_ALIGNED)
        return acc.vector.copy()

    def jacobian(self, q):
        """3 x n Jacobian of the tip position :meth:`fk` (the linear rows of :meth:`frame_jacobian`)."""
        return self.frame_jacobian(q)[:3]

    def dJv(self, q, v):
        """3-vector J'v of the tip position, so that p'' = J a + J' v."""
        return self.frame_dJv(q, v)[:3]

    def joint_positions(self, q):
        """Base (if apart from the first joint), joint origins and tip: a (k + 1) x 3 array."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        points = [self.data.oMi[j].translation for j in range(1, self.model.njoints)]
        points.append(self.data.oMf[self.frame_id].translation)
        if np.linalg.norm(points[0]) > 1e-12:
            points.insert(0, np.zeros(3))
        return np.array(points)

    def ik(self, x, q_guess=None, *, rotation=None, iterations=50, tol=1e-10):
        """Joint angles placing the tip at position ``x`` (and, if given, orientation ``rotation``).

        Newton steps on the tip error, q <- q + J^+ e, from ``q_guess`` (default the
        model's neutral configuration): e = x - fk(q) with the 3 x n position Jacobian, or
        with ``rotation`` (3 x 3) e = (x - p, log3(R_d R^T)) with :meth:`frame_jacobian`
        (the pseudo-inverse: the least-norm step of a redundant arm). Raises
        ``ValueError`` if the error is not below ``tol`` after ``iterations`` steps.
        """
        pin = self._pin
        x = as_vector(x, "x", 3)
        R = None if rotation is None else as_matrix(rotation, "rotation", (3, 3))
        q = pin.neutral(self.model) if q_guess is None else as_vector(q_guess, "q_guess", self.nq).copy()
        for _ in range(iterations):
            T = self.pose(q)
            err = x - T[:3, 3]
            if R is not None:
                err = np.concatenate([err, pin.log3(R @ T[:3, :3].T)])
            if np.linalg.norm(err) < tol:
                return q
            J = self.frame_jacobian(q)[: err.size]
            q = q + np.linalg.lstsq(J, err, rcond=None)[0]
        raise ValueError(f"ik did not reach x={x} in {iterations} Newton steps: tip error "
                         f"{np.linalg.norm(err):.3g}, expected < tol={tol} (is x out of reach? try another q_guess)")

