"""Joint-space and Cartesian trajectories (Module 7, lecture 1: motion planning).

Equation numbers are those of the Module 7 slides: (1) cubic, (2) boundary
conditions, (3) cubic coefficients, (4) non-dimensional form u = t/t_f (derived
in :func:`cubic`), (5) straight line,
(6) cubic time law of the line.  Via points, the circular arc ({CIRC} frame) and
orientation are on unnumbered slides and are cited by slide title.

Every function returns a trajectory ``traj`` with

* ``traj(t) -> (q, qd, qdd)``, vectorised over ``t``: a scalar ``t`` gives one
  point, an array ``t`` gives arrays whose first axes are those of ``t``.
  Outside ``[traj.times[0], traj.times[-1]]`` the trajectory *holds*: ``q`` stays
  at its end value and ``qd = qdd = 0``.
* ``traj.coeffs`` (a0 first, time local to each segment), ``traj.times`` (segment
  boundaries) and ``traj.duration``.

Units are whatever you pass in (degrees in, degrees out); the lecture's
30 deg -> 60 deg in 3 s example is used throughout.
"""
from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P
from scipy.sparse import lil_array
from scipy.sparse.linalg import spsolve
from scipy.spatial.transform import Rotation, Slerp

from ._checks import as_array, as_finite_scalar, as_matrix, as_positive, as_robot, as_vector

__all__ = ["PiecewisePolynomial", "TimeLawPath", "CircleArc", "Orientation", "Sampled",
           "piecewise_linear", "cubic", "quintic", "via_points", "line", "circle_arc", "slerp",
           "sampled", "joint_reference"]


class PiecewisePolynomial:
    """q(t) = sum_j coeffs[i, j] (t - times[i])**j on segment i (Module 7, eq. 1).

    ``coeffs`` has shape ``(n_segments, degree + 1) + joint_shape`` with
    ``joint_shape`` ``()`` for one joint and ``(n,)`` for n joints (or n Cartesian
    coordinates).  Evaluation uses numpy's ``polyval``, i.e. the nested (Horner)
    form of the slide, a0 + t (a1 + t (a2 + a3 t)) with t local to the segment.

    >>> traj = PiecewisePolynomial([0.0, 1.0, 3.0], [[0.0, 2.0], [2.0, -1.0]])
    >>> [float(x) for x in traj(2.0)]      # second segment: 2 - 1 * (2 - 1)
    [1.0, -1.0, 0.0]
    >>> traj(5.0)[:2]                      # after t_f: hold, zero velocity
    (array(0.), array(0.))
    """

    def __init__(self, times, coeffs):
        self.times = _increasing_times(times, "times")
        self.coeffs = as_array(coeffs, "coeffs")
        if self.coeffs.ndim < 2 or self.coeffs.shape[0] != self.times.size - 1:
            raise ValueError(f"coeffs must have shape (n_segments={self.times.size - 1}, degree+1, ...),"
                             f" got {self.coeffs.shape}")
        self._derivs = [self.coeffs, P.polyder(self.coeffs, 1, axis=1), P.polyder(self.coeffs, 2, axis=1)]

    @property
    def duration(self):
        return float(self.times[-1] - self.times[0])

    def __call__(self, t):
        """(q, qd, qdd) at t, shape t.shape + joint_shape; held at the end values outside the times."""
        t = as_array(t, "t")
        tc = np.clip(t, self.times[0], self.times[-1]).ravel()
        seg = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, self.times.size - 2)
        joint_shape = self.coeffs.shape[2:]
        tau = (tc - self.times[seg]).reshape((-1,) + (1,) * len(joint_shape))   # local time
        inside = ((t >= self.times[0]) & (t <= self.times[-1])).reshape(t.shape + (1,) * len(joint_shape))
        out = [P.polyval(tau, np.moveaxis(c[seg], 1, 0), tensor=False).reshape(t.shape + joint_shape)
               for c in self._derivs]
        return out[0], np.where(inside, out[1], 0.0), np.where(inside, out[2], 0.0)


class TimeLawPath:
    """A geometric path p(s) driven by a scalar time law s(t) (a PiecewisePolynomial).

    ``coeffs``, ``times`` and ``duration`` are those of the time law ``law``;
    subclasses implement ``_path(s, sd, sdd) -> (p, pd, pdd)`` (chain rule).
    """

    def __init__(self, law):
        if not isinstance(law, PiecewisePolynomial):
            raise ValueError(f"law must be a PiecewisePolynomial time law (e.g. cubic(0, 1, tf)), "
                             f"got {type(law).__name__}")
        self.law = law

    coeffs = property(lambda self: self.law.coeffs)
    times = property(lambda self: self.law.times)
    duration = property(lambda self: self.law.duration)

    def __call__(self, t):
        return self._path(*self.law(t))


def piecewise_linear(times, positions):
    """Straight segments through the points (Module 7, slide "Piece-wise linear").

    theta(t) = (theta_f - theta_0) / (t_f - t_0) (t - t_f) + theta_f on each segment;
    ``coeffs`` has shape (n_segments, 2, ...).  Not even C^1: ``qdd`` is 0 (the
    impulses at the knots are not represented).

    >>> traj = piecewise_linear([0, 2, 3], [30, 55, 60])
    >>> traj.coeffs
    array([[30. , 12.5],
           [55. ,  5. ]])
    """
    times, q = _points(times, positions)
    slope = np.diff(q, axis=0) / _per_joint(np.diff(times), q)
    return PiecewisePolynomial(times, np.stack([q[:-1], slope], axis=1))


def cubic(q0, qf, tf, v0=0.0, vf=0.0):
    """Cubic from (q0, v0) at t = 0 to (qf, vf) at t = tf (Module 7, eqs. 1-4).

    In the non-dimensional time u = t/tf (eq. (4)) the coefficients are
    b0 = q0, b1 = tf v0, b2 = 3 (qf - q0) - tf (2 v0 + vf), b3 = -2 (qf - q0) + tf (v0 + vf),
    and a_j = b_j / tf**j gives eq. (3).  Vectors give one cubic per joint;
    ``coeffs`` has shape (1, 4) + joint_shape.

    >>> traj = cubic(30, 60, 3, v0=10, vf=-30)          # the slide example
    >>> traj.coeffs.round(2)
    array([[30.  , 10.  , 13.33, -4.44]])
    >>> float(traj(3.0)[0])
    60.0
    """
    tf = as_positive(tf, "tf")
    q0, qf, v0, vf = _broadcast(q0=q0, qf=qf, v0=v0, vf=vf)
    return PiecewisePolynomial([0.0, tf], _cubic_coeffs(q0, qf, tf, v0, vf)[None])


def _cubic_coeffs(q0, qf, T, v0, vf):
    """Eq. (3)/(4), vectorised: arrays of segments/joints -> shape (4,) + broadcast shape."""
    h = qf - q0
    b = [q0, T * v0, 3 * h - T * (2 * v0 + vf), -2 * h + T * (v0 + vf)]
    return _dimensional(b, T)


def _dimensional(b, T):
    """Coefficients in u = t/T -> coefficients in t: a_j = b_j / T**j (eq. (4))."""
    return np.stack([bj / T**j for j, bj in enumerate(b)])


def quintic(q0, qf, tf, v0=0.0, vf=0.0, a0=0.0, af=0.0):
    """Quintic that also sets the end accelerations (Module 7, slide after eq. (4)).

    Solving the six conditions q, q', q'' at u = 0 and u = 1 (u = t/tf, h = qf - q0) gives
    b3 = 10 h - tf (6 v0 + 4 vf) - tf^2 (3 a0 - af)/2,
    b4 = -15 h + tf (8 v0 + 7 vf) + tf^2 (3 a0 - 2 af)/2,
    b5 = 6 h - 3 tf (v0 + vf) + tf^2 (af - a0)/2, with b0 = q0, b1 = tf v0, b2 = tf^2 a0/2,
    and a_j = b_j / tf**j.  ``coeffs`` has shape (1, 6) + joint_shape.

    >>> traj = quintic(0, 1, 1)                           # rest to rest: 10 t^3 - 15 t^4 + 6 t^5
    >>> traj.coeffs
    array([[  0.,   0.,   0.,  10., -15.,   6.]])
    """
    tf = as_positive(tf, "tf")
    q0, qf, v0, vf, a0, af = _broadcast(q0=q0, qf=qf, v0=v0, vf=vf, a0=a0, af=af)
    h, T = qf - q0, tf
    b = [q0, T * v0, T**2 * a0 / 2,
         10 * h - T * (6 * v0 + 4 * vf) - T**2 * (3 * a0 - af) / 2,
         -15 * h + T * (8 * v0 + 7 * vf) + T**2 * (3 * a0 - 2 * af) / 2,
         6 * h - 3 * T * (v0 + vf) + T**2 * (af - a0) / 2]
    return PiecewisePolynomial([0.0, tf], _dimensional(b, T)[None])


def via_points(times, positions, velocities=None, v0=0.0, vf=0.0):
    """Piecewise cubic through k via points (Module 7, slides "Cubic trajectory with via points").

    * Case 1, ``velocities`` given (one per point, ends included): each segment is
      the cubic of eq. (3) between its end points; C^1, acceleration jumps at the vias.
    * Case 2, ``velocities=None``: end velocities ``v0``, ``vf``; the velocity at the
      vias is free and chosen so that velocity *and acceleration* are continuous.
      For k vias that is the sparse 4 + 4k linear system of the slide (positions at
      both ends of each segment, v0, vf, continuity of qd and qdd at each via),
      solved with ``scipy.sparse.linalg.spsolve``.

    ``positions`` has shape (n_points,) or (n_points, n_joints); ``coeffs`` has shape
    (n_points - 1, 4) + joint_shape, time local to each segment.

    >>> via_points([0, 2, 3], [30, 55, 60], velocities=[10, -10, -30]).coeffs   # case 1
    array([[ 30.  ,  10.  ,  13.75,  -6.25],
           [ 55.  , -10.  ,  65.  , -50.  ]])
    >>> via_points([0, 2, 3], [30, 55, 60], v0=10, vf=-30).coeffs.round(2)      # case 2
    array([[ 30.  ,  10.  ,  -1.04,   1.15],
           [ 55.  ,  19.58,   5.83, -20.42]])
    """
    times, q = _points(times, positions)
    if velocities is None:
        v0, vf = _joint_like(v0, "v0", q.shape[1:]), _joint_like(vf, "vf", q.shape[1:])
        return PiecewisePolynomial(times, _continuous_acceleration_coeffs(np.diff(times), q, v0, vf))
    if np.any(np.asarray(v0) != 0) or np.any(np.asarray(vf) != 0):
        raise ValueError("v0/vf are only used when velocities is None; put the end velocities in velocities")
    v = as_vector(velocities, "velocities", q.shape[0]) if q.ndim == 1 else as_matrix(velocities, "velocities", q.shape)
    T = _per_joint(np.diff(times), q)
    return PiecewisePolynomial(times, np.moveaxis(_cubic_coeffs(q[:-1], q[1:], T, v[:-1], v[1:]), 0, 1))


def _continuous_acceleration_coeffs(T, q, v0, vf):
    """Case 2 system A x = b, x = (a0_1, a1_1, a2_1, a3_1, a0_2, ...), one column of b per joint."""
    m = T.size
    A, b = lil_array((4 * m, 4 * m)), np.zeros((4 * m,) + q.shape[1:])
    for i in range(m):                                   # positions at both ends of segment i
        A[2 * i, 4 * i] = 1.0
        A[2 * i + 1, 4 * i:4 * i + 4] = T[i] ** np.arange(4)
        b[2 * i], b[2 * i + 1] = q[i], q[i + 1]
    r = 2 * m
    A[r, 1], b[r] = 1.0, v0                              # initial velocity
    A[r + 1, 4 * m - 3:], b[r + 1] = [1.0, 2 * T[-1], 3 * T[-1] ** 2], vf  # final velocity
    for i in range(m - 1):                               # via i+1: qd and qdd continuous (b = 0)
        A[r + 2 + 2 * i, 4 * i + 1:4 * i + 4] = [1.0, 2 * T[i], 3 * T[i] ** 2]
        A[r + 2 + 2 * i, 4 * i + 5] = -1.0
        A[r + 3 + 2 * i, 4 * i + 2:4 * i + 4] = [2.0, 6 * T[i]]
        A[r + 3 + 2 * i, 4 * i + 6] = -2.0
    x = spsolve(A.tocsc(), b.reshape(4 * m, -1))
    return np.asarray(x).reshape((m, 4) + q.shape[1:])


def line(p0, pf, tf, v0=0.0, vf=0.0, law="cubic"):
    """Straight line p(t) = p0 + s(t) (pf - p0)/|pf - p0| (Module 7, eqs. 5-6).

    The slide's eq. (5) writes y and z as functions of x, which divides by
    x_f - x_0 and fails for a line along y or z.  Here the line is parameterised by
    the travelled length s(t), a ``law`` ("cubic", eq. (6), or "quintic") from 0 to
    L = |pf - p0| with path speeds ``v0``, ``vf``.  The result is a polynomial in each
    coordinate: ``coeffs`` has shape (1, 4 or 6, dim).

    >>> traj = line([0, 0, 0], [0, 0, 2], 1)              # vertical
    >>> traj(0.5)[0]
    array([0., 0., 1.])
    """
    p0 = as_vector(p0, "p0")
    pf = as_vector(pf, "pf", p0.size)
    length = np.linalg.norm(pf - p0)
    if length == 0.0:
        raise ValueError("pf must differ from p0 (a line needs two distinct points)")
    s = _time_law(law, length, tf, v0, vf)
    coeffs = s.coeffs[..., None] * ((pf - p0) / length)
    coeffs[:, 0] += p0
    return PiecewisePolynomial(s.times, coeffs)


class CircleArc(TimeLawPath):
    """Arc of centre ``centre``, radius ``radius`` in the plane of ``rotation`` = [X Y n] ({CIRC}).

    p = centre + r (cos phi X + sin phi Y); the time law is phi(t) (``coeffs`` of phi).
    """

    def __init__(self, law, centre, radius, rotation):
        super().__init__(law)
        self.centre = as_vector(centre, "centre")
        self.radius = as_positive(radius, "radius")
        self.rotation = as_matrix(rotation, "rotation", (3, 3))

    def _path(self, phi, dphi, ddphi):
        axes = self.rotation[:self.centre.size, :2].T     # rows: X and Y of {CIRC} in {0}
        radial = np.stack([np.cos(phi), np.sin(phi)], axis=-1) @ axes
        tangent = np.stack([-np.sin(phi), np.cos(phi)], axis=-1) @ axes
        r, dphi, ddphi = self.radius, dphi[..., None], ddphi[..., None]
        return self.centre + r * radial, r * dphi * tangent, r * (ddphi * tangent - dphi**2 * radial)


def circle_arc(p1, p2, p3, times):
    """Circular arc through p1, p2, p3 (2-D or 3-D), reached at ``times`` (Module 7, "Circular motion").

    Algorithm of the slides: n = (p2 - p1) x (p3 - p1) / |.|, X = (p2 - p1)/|p2 - p1|,
    Y = n x X define {CIRC} (origin at p1 here, so the points are (0, 0), (d, 0),
    (x3, y3)); the centre is then a = d/2, b = (x3^2 + y3^2 - d x3) / (2 y3), r = |(a, b)|;
    phi_i is the angle of p_i - centre from X, and phi(t) is a C^2 via-point cubic
    (case 2, at rest at both ends) through phi_1, phi_2, phi_3.  ``coeffs`` has shape
    (2, 4): the cubic segments of phi(t).

    >>> arc = circle_arc([1, 0], [0, 1], [-1, 0], [0, 1, 2])   # upper half of the unit circle
    >>> arc.centre.round(12) + 0.0, round(arc.radius, 12)
    (array([0., 0.]), 1.0)
    >>> arc(1.0)[0].round(12) + 0.0
    array([0., 1.])
    """
    p1 = as_vector(p1, "p1")
    if p1.size not in (2, 3):
        raise ValueError(f"p1 must be a 2-D or 3-D point, got {p1.size} entries")
    p2, p3 = as_vector(p2, "p2", p1.size), as_vector(p3, "p3", p1.size)
    times = as_vector(times, "times", 3)
    d12, d13 = np.pad(p2 - p1, (0, 3 - p1.size)), np.pad(p3 - p1, (0, 3 - p1.size))
    for name, d in (("p2", d12), ("p3", d13), ("p3", d13 - d12)):
        if np.linalg.norm(d) == 0.0:
            raise ValueError(f"{name} coincides with another point; the arc needs 3 distinct points")
    normal = np.cross(d12, d13)
    if np.linalg.norm(normal) <= 1e-9 * np.linalg.norm(d12) * np.linalg.norm(d13):
        raise ValueError("p1, p2, p3 are collinear; a circle needs 3 non-collinear points")
    Z = normal / np.linalg.norm(normal)
    X = d12 / np.linalg.norm(d12)
    R = np.column_stack([X, np.cross(Z, X), Z])           # {CIRC} axes in {0}
    d, (x3, y3, _) = np.linalg.norm(d12), R.T @ d13
    ab = np.array([d / 2, (x3**2 + y3**2 - d * x3) / (2 * y3)])
    pts = np.array([[0.0, 0.0], [d, 0.0], [x3, y3]]) - ab
    phi = np.arctan2(pts[:, 1], pts[:, 0])
    phi[1:] = phi[0] + np.cumsum(np.mod(np.diff(phi), 2 * np.pi))   # counter-clockwise about n
    return CircleArc(via_points(times, phi), p1 + R[:p1.size, :2] @ ab, float(np.hypot(*ab)), R)


class Orientation(TimeLawPath):
    """Rotation about the fixed axis of R0^T R1 at angle sigma(t) theta, sigma from 0 to 1.

    ``__call__(t)`` returns (quaternion (x, y, z, w), angular velocity, angular
    acceleration), both in the world frame: omega = sigma_dot theta k.
    """

    def __init__(self, law, r0, r1):
        super().__init__(law)
        for name, r in (("r0", r0), ("r1", r1)):
            if not isinstance(r, Rotation):
                raise ValueError(f"{name} must be a scipy Rotation (see slerp() for quaternions), "
                                 f"got {type(r).__name__}")
        self.key_quaternions = np.vstack([r0.as_quat(), r1.as_quat()])     # plain state: (x, y, z, w) rows
        self.axis_angle = r0.apply((r0.inv() * r1).as_rotvec())   # theta k in {0}

    def _path(self, sigma, dsigma, ddsigma):
        slerp_ = Slerp([0.0, 1.0], Rotation.from_quat(self.key_quaternions))
        quat = slerp_(np.clip(np.ravel(sigma), 0.0, 1.0)).as_quat().reshape(np.shape(sigma) + (4,))
        return quat, dsigma[..., None] * self.axis_angle, ddsigma[..., None] * self.axis_angle


def slerp(q0, q1, tf, law="cubic"):
    """Orientation from unit quaternion q0 to q1, (x, y, z, w) order (Module 7, "Trajectory planning for orientation").

    The slide interpolates the Euler parameters and must keep
    eps1^2 + eps2^2 + eps3^2 + eps4^2 = 1 at all t.  Spherical linear interpolation
    (scipy ``Slerp``) does so exactly: q(sigma) = q0 (q0^-1 q1)^sigma, on the
    shortest path, with a scalar time law sigma(t) from 0 to 1 (``law`` "cubic" or
    "quintic", at rest at both ends; ``coeffs`` are those of sigma).  The end value
    is q1 or -q1 (the same rotation).

    >>> traj = slerp([0, 0, 0, 1], [0, 0, np.sqrt(0.5), np.sqrt(0.5)], 2.0)   # 90 deg about z
    >>> q, w, _ = traj(1.0)                               # half way: 45 deg, peak speed 0.75 * pi/2
    >>> q.round(6), w.round(6)
    (array([0.      , 0.      , 0.382683, 0.92388 ]), array([0.      , 0.      , 1.178097]))
    """
    r0, r1 = _unit_quaternion(q0, "q0"), _unit_quaternion(q1, "q1")
    return Orientation(_time_law(law, 1.0, tf, 0.0, 0.0), r0, r1)


# ---------------------------------------------------------------- input helpers
def _time_law(law, length, tf, v0, vf):
    laws = {"cubic": cubic, "quintic": quintic}
    if law not in laws:
        raise ValueError(f"law must be one of {sorted(laws)}, got {law!r}")
    return laws[law](0.0, length, tf, as_finite_scalar(v0, "v0"), as_finite_scalar(vf, "vf"))


def _unit_quaternion(q, name):
    q = as_vector(q, name, 4)
    if abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise ValueError(f"{name} must be a unit quaternion (x, y, z, w), got norm {np.linalg.norm(q)}")
    return Rotation.from_quat(q)


def _broadcast(**values):
    """Finite joint values (scalars or 1-D vectors) broadcast to one shape; errors name the argument."""
    arrays, shape = {}, ()
    for name, x in values.items():
        a = as_vector(x, name).reshape(np.shape(x))
        try:
            shape = np.broadcast_shapes(shape, a.shape)
        except ValueError:
            raise ValueError(f"{name} has shape {a.shape}, expected a scalar or shape {shape}") from None
        arrays[name] = a
    return [np.broadcast_to(a, shape).astype(float) for a in arrays.values()]


def _joint_like(x, name, shape):
    """A scalar or an array of the joint shape ``shape`` (broadcast to it)."""
    a = as_vector(x, name).reshape(np.shape(x))
    try:
        return np.broadcast_to(a, shape)
    except ValueError:
        raise ValueError(f"{name} must be a scalar or have shape {shape}, got shape {a.shape}") from None


def _increasing_times(times, name):
    times = as_vector(times, name)
    if times.size < 2 or np.any(np.diff(times) <= 0):
        raise ValueError(f"{name} must hold at least 2 strictly increasing values (no duplicates), got {times}")
    return times


def _points(times, positions):
    """times (N,), positions (N,) or (N, n_joints), checked against each other."""
    times = _increasing_times(times, "times")
    try:
        two_d = np.ndim(positions) == 2
    except ValueError:                      # ragged nested lists
        raise ValueError("positions must be an (n_points,) or (n_points, n_joints) array") from None
    q = as_matrix(positions, "positions") if two_d else as_vector(positions, "positions")
    if q.shape[0] != times.size:
        raise ValueError(f"positions must have one row per time ({times.size}), got {q.shape[0]}")
    return times, q


def _samples(x, name, shape):
    """``x`` as a float array of ``shape`` (the samples of one derivative)."""
    a = as_array(x, name)
    if a.size != np.prod(shape):
        raise ValueError(f"{name} must have shape {shape} (one row per sample), got {a.shape}")
    return a.reshape(shape)


def _per_joint(x, q):
    """Reshape a per-segment array so it broadcasts against rows of q."""
    return x.reshape((-1,) + (1,) * (q.ndim - 1))


# ---------------------------------------------------------------- sampled references
class Sampled:
    """A reference sampled on the simulation grid t_k = k dt: ``ref(t) -> (q, qd, qdd)``.

    The simulator calls a policy at exactly the grid times, so a reference evaluated
    once there turns every per-step call into a lookup. A time between samples gets
    the nearest sample (at exactly half a step the later one, for a float and an array of
    times alike); before the first and after the last sample the reference
    *holds* (first or last q, zero qd and qdd), like the trajectories above.
    Vectorised over ``t`` like them. Unpacks as its arrays: ``Q, V, A = ref``.

    >>> ref = Sampled(0.5, [[0.0], [1.0], [2.0]], [[2.0], [2.0], [2.0]], [[0.0], [0.0], [0.0]])
    >>> ref(0.5)
    (array([1.]), array([2.]), array([0.]))
    >>> ref(9.0)                            # after the last sample: hold
    (array([2.]), array([0.]), array([0.]))
    >>> ref(np.array([0.0, 1.0]))[0]
    array([[0.],
           [2.]])
    """

    def __init__(self, dt, q, qd, qdd):
        self.dt = as_positive(dt, "dt")
        self.q = as_array(q, "q")
        if self.q.ndim == 1:
            self.q = self.q[:, None]
        if self.q.ndim != 2 or self.q.shape[0] < 1:
            raise ValueError(f"q must have shape (n_samples, n), got {self.q.shape}")
        self.qd, self.qdd = _samples(qd, "qd", self.q.shape), _samples(qdd, "qdd", self.q.shape)
        self.t = np.arange(self.q.shape[0]) * self.dt
        self._last = self.q.shape[0] - 1
        self._zero = np.zeros(self.q.shape[1])

    @property
    def duration(self):
        return float(self.t[-1])

    def __iter__(self):
        return iter((self.q, self.qd, self.qdd))

    def __call__(self, t):
        if isinstance(t, float):               # the simulator's scalar call: a lookup
            x = t / self.dt + 0.5
            if 0.5 <= x < self._last + 1.0:              # 0 <= t < (last + 1/2) dt
                k = int(x)
                return self.q[k], self.qd[k], self.qdd[k]
            end = self.q[0] if as_finite_scalar(t, "t") < 0.0 else self.q[-1]
            return end, self._zero, self._zero
        x = as_array(t, "t") / self.dt + 0.5          # the scalar rule: a half step goes to the later sample
        inside = ((x >= 0.5) & (x < self._last + 1.0))[..., None]
        k = np.clip(np.floor(x).astype(int), 0, self._last)
        return self.q[k], np.where(inside, self.qd[k], 0.0), np.where(inside, self.qdd[k], 0.0)


def sampled(reference, T, dt=1e-3):
    """``reference(t) -> (q, qd, qdd)`` evaluated once at t = 0, dt, ..., T: a :class:`Sampled`.

    >>> ref = sampled(cubic([0.0, 0.0], [1.0, 2.0], 1.0), T=1.0, dt=0.01)
    >>> bool(np.allclose(ref(0.37)[0], cubic([0.0, 0.0], [1.0, 2.0], 1.0)(0.37)[0]))
    True
    """
    if not callable(reference):
        raise ValueError(f"reference must be callable t -> (q, qd, qdd), got {type(reference).__name__}")
    dt, T = as_positive(dt, "dt"), as_positive(T, "T")
    t = np.arange(int(round(T / dt)) + 1) * dt
    q, qd, qdd = (np.asarray(x, dtype=float).reshape(t.size, -1) for x in reference(t))
    return Sampled(dt, q, qd, qdd)


def joint_reference(robot, path, t, q_guess=None, **ik_options):
    """Joint reference of a tip path (Module 7, the 2R simulation study: "desired theta_i(t) and
    derivatives obtained using inverse kinematics")::

        q_k = robot.ik(p(t_k), q_guess=q_{k-1}),   qd = J^-1 p',   qdd = J^-1 (p'' - J' qd)

    ``path(t) -> (p, p', p'')`` is a Cartesian trajectory, ``t`` a uniform grid starting
    at 0 (e.g. ``np.arange(N + 1) * dt``). ``J`` is ``robot.jacobian`` when it is square;
    for a tip position of a 6-joint arm it is the 6 x 6 ``robot.frame_jacobian`` with zero
    angular velocity and acceleration: the orientation is held, so ``rotation=`` (the 3 x 3
    orientation, passed to ``robot.ik``) is required whenever the arm has more joints than the
    tip position has coordinates (without it the IK leaves the orientation free to drift while
    qd assumes it fixed, and qd would not be dq/dt).
    Returns a :class:`Sampled` reference (``Q, V, A = joint_reference(...)`` unpacks it).

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> ref = joint_reference(arm, line([1.5, 0.0], [0.5, 1.0], 1.0), np.linspace(0.0, 1.0, 101))
    >>> bool(np.allclose(arm.fk(ref(0.5)[0]), line([1.5, 0.0], [0.5, 1.0], 1.0)(0.5)[0]))
    True
    """
    as_robot(robot, needs=("nq", "nv", "ik", "jacobian", "dJv"))
    if not callable(path):
        raise ValueError(f"path must be callable t -> (p, pd, pdd), got {type(path).__name__}")
    t = as_vector(t, "t")
    if (t.size < 2 or abs(t[0]) > 1e-12 or t[1] <= t[0]
            or not np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0.0)):
        raise ValueError("t must be a uniform grid from 0 with at least 2 points, e.g. np.arange(N + 1) * dt")
    p, pd, pdd = (np.asarray(x, dtype=float).reshape(t.size, -1) for x in path(t))
    square = robot.jacobian(robot.ik(p[0], q_guess=q_guess, **ik_options)).shape[0] == robot.nv
    if not square and ik_options.get("rotation") is None:
        raise ValueError(f"rotation= (the tip orientation to hold, 3 x 3) is required: the robot has "
                         f"{robot.nv} joints and the path {p.shape[1]} coordinates, so the IK alone leaves the "
                         f"orientation free while qd assumes it fixed")
    jac, bias = (robot.jacobian, robot.dJv) if square else (robot.frame_jacobian, robot.frame_dJv)
    pad = np.zeros(robot.nv - p.shape[1])
    q, qd, qdd = (np.empty((t.size, robot.nv)) for _ in range(3))
    guess = q_guess
    for k in range(t.size):
        q[k] = guess = robot.ik(p[k], q_guess=guess, **ik_options)
        J = jac(q[k])
        try:
            qd[k] = np.linalg.solve(J, np.concatenate([pd[k], pad]))
        except np.linalg.LinAlgError:
            raise ValueError(f"path: the tip p(t={t[k]:.4g}) = {p[k]} is at a singular configuration "
                             f"q = {q[k]}; expected a path that keeps J invertible") from None
        qdd[k] = np.linalg.solve(J, np.concatenate([pdd[k], pad]) - bias(q[k], qd[k]))
    return Sampled(t[1] - t[0], q, qd, qdd)
