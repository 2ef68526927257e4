"""Bad input across the package: every public callable, every argument.

Every public callable of tsidedu (each module's ``__all__``, and the public methods of
its classes) has a row in ``CASES``: a valid call, then bad variants of each argument --
wrong shape, NaN, inf, wrong type (a string, None where an array is required), negative
physical parameters, non-positive-definite gains, inconsistent limits, infeasible QPs.
Each bad variant must raise ValueError/TypeError whose message names the argument and
says what was expected, or return/raise the documented status ("infeasible",
QPInfeasible, SimulationDiverged, a grading AssertionError) -- never a silent number.

``test_every_public_callable_is_in_the_table`` fails for a public callable that has no row
(nor a reason in ``EXEMPT`` / ``UNCHECKED``), so a new function needs its bad-input cases.
Hot paths (``UNCHECKED``) skip the checks by design after a checked construction; their
docstrings must say so. PinRobot with wrong-size arrays runs in a subprocess once, to show
that pinocchio never aborts the interpreter.
"""
from __future__ import annotations

import functools
import importlib
import inspect
import re
import subprocess
import sys
import tempfile
import textwrap
import types
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tsidedu import contact, control, grading, lecture, lyapunov, motor, plants, qp, response, sim, trajectory, viz
from tsidedu.contact import SpringWall
from tsidedu.qp import QPInfeasible
from tsidedu.robots import PinRobot, Planar2R
from tsidedu.sim import SimulationDiverged
from tsidedu.viz import NullViewer, RecordingWindow, Viewer
from tsidedu.viz import server as viz_server
from tsidedu.viz import widgets as viz_widgets
from tsidedu.viz.arm import draw_arm

MODULES = ("robots", "trajectory", "sim", "contact", "plants", "lecture", "motor", "response", "control", "lyapunov",
           "qp", "viz", "viz.arm", "viz.meshcat_viewer", "viz.plots", "viz.scene", "viz.server", "viz.widgets",
           "grading")
NAN, INF = float("nan"), float("inf")
#: a fast path may compute with a NaN/inf (and warn) before its checked fallback names the argument
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")
#: a message must say what was expected, not only that something is wrong (the documented
#: statuses say what happened: the limits "admit no" acceleration, the simulation "diverged")
EXPECTED = re.compile(r"must|expected|needs|required|requires|only used|admit no|diverged", re.I)


@pytest.fixture(autouse=True)
def _headless(monkeypatch):
    """Viewers never start a server; figures are closed after each case."""
    monkeypatch.setenv("TSIDEDU_HEADLESS", "1")
    yield
    plt.close("all")


# ------------------------------------------------------------------ the public API
def _canonical(obj):
    return f"{obj.__module__.removeprefix('tsidedu.')}.{obj.__qualname__}"


def public_api():
    """{qualified name: callable} of every public function, class and public method."""
    api = {}
    for module in MODULES:
        mod = importlib.import_module(f"tsidedu.{module}")
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not callable(obj):
                continue                                  # constants (BOUNDS, STYLE, ...)
            qual = _canonical(obj)
            api[qual] = obj
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if (attr.startswith("_") and attr != "__call__") or isinstance(member, (property, type)):
                        continue
                    if isinstance(member, (types.FunctionType, classmethod, staticmethod)):
                        api[f"{qual}.{attr}"] = getattr(obj, attr)
    return api


def _takes_no_input(obj):
    """Callables without parameters (e.g. ``speed_tf(self)``, ``headless()``) have nothing to check."""
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return False
    params = [p for name, p in inspect.signature(obj).parameters.items() if name not in ("self", "cls")]
    return not params


# ------------------------------------------------------------------ argument specs
@dataclass
class Arg:
    """A valid value of one argument and its bad variants {label: value}."""

    valid: object
    bad: dict = field(default_factory=dict)


def _set(a, index, value):
    a = np.array(a, dtype=float)
    a.flat[index] = value
    return a


def vec(valid, sized=True, none=True, broadcast=False, two_d=True):
    """A float vector; ``sized``: its length is fixed by the others (short/long are wrong);
    ``broadcast``: one entry is fine (a scalar for every joint); ``two_d=False``: a matrix is
    meaningful (one column per joint)."""
    a = np.asarray(valid, dtype=float)
    bad = {"nan": _set(a, 0, NAN), "inf": _set(a, -1, -INF), "str": "abc"}
    if two_d:
        bad["2d"] = np.outer(a, [1.0, 1.0])
    if sized:
        bad |= {"long": np.append(a, 0.0)} | ({} if broadcast else {"short": a[:-1]})
    if none:
        bad["none"] = None
    return Arg(a, bad)


def times(valid):
    """Strictly increasing times."""
    arg = vec(valid, sized=False)
    arg.bad |= {"decreasing": arg.valid[::-1], "repeated": np.repeat(arg.valid[:1], 2)}
    return arg


def scalar(valid, low=None, strict=True, none=True, array=True):
    """A finite float; ``low=0``: > 0 (``strict``) or >= 0 (physical parameters);
    ``array=False``: the function is vectorised (an array is fine)."""
    bad = {"nan": NAN, "inf": INF, "str": "abc"} | ({"array": [1.0, 2.0]} if array else {})
    if none:
        bad["none"] = None
    if low is not None:
        bad["negative"] = -1.0
        if strict:
            bad["zero"] = 0.0
    return Arg(valid, bad)


def pos(valid, none=True):
    return scalar(valid, 0.0, True, none)


def nonneg(valid, none=True):
    return scalar(valid, 0.0, False, none)


def real(valid, none=True):
    return scalar(valid, None, none=none)


def gain(valid, n, semidefinite=False):
    """A gain: scalar, vector (diagonal) or symmetric (semi-)definite n x n matrix."""
    bad = {"negative": -1.0, "negative_entry": _set(np.ones(n), -1, -2.0), "nan": NAN, "inf": INF,
           "str": "abc", "wrong_size": np.ones(n + 1), "indefinite": np.diag([1.0] * (n - 1) + [-1.0])}
    if n > 1:
        bad["nonsymmetric"] = np.eye(n) + np.triu(np.ones((n, n)), 1)
    if not semidefinite:
        bad |= {"zero": 0.0, "singular": np.zeros((n, n))}
    return Arg(valid, bad | {"none": None})


def mat(valid, sized=True, spd=False):
    """A float matrix; ``spd``: symmetric positive definite (an inertia matrix)."""
    a = np.asarray(valid, dtype=float)
    bad = {"nan": _set(a, 0, NAN), "inf": _set(a, -1, INF), "str": "abc", "none": None, "1d": a.ravel()}
    if sized:
        bad["wrong_shape"] = np.zeros((a.shape[0] + 1, a.shape[1]))
    if spd:
        bad |= {"negative_mass": -a, "nonsymmetric": a + np.triu(np.ones_like(a), 1)}
    return Arg(a, bad)


def fn(valid):
    return Arg(valid, {"not_callable": 3.0, "none": None})


def choice(valid):
    return Arg(valid, {"unknown": "nonsense", "none": None})


def robot(valid):
    return Arg(valid, {"str": "abc", "none": None, "number": 3.0})


def limit(valid, n):
    """A bound: scalar or n-vector (inf allowed where it means 'no bound')."""
    bad = {"nan": NAN, "str": "abc", "wrong_size": np.ones(n + 1), "2d": np.ones((n, 2))}
    return Arg(valid, bad)


# ------------------------------------------------------------------ expectations
@dataclass(frozen=True)
class Raises:
    """ValueError/TypeError (or ``exc``) whose message names ``name`` and says what was expected."""

    name: str
    exc: type | tuple = (ValueError, TypeError)

    def check(self, call):
        with pytest.raises(self.exc) as info:
            call()
        msg = str(info.value)
        assert re.search(rf"(?<![\w]){re.escape(self.name)}(?!\w)", msg), \
            f"{type(info.value).__name__} does not name {self.name!r}: {msg!r}"
        assert EXPECTED.search(msg), f"the message does not say what was expected: {msg!r}"


@dataclass(frozen=True)
class Status:
    """The documented status of an infeasible program: no torque, no acceleration."""

    status: str

    def check(self, call):
        res = call()
        assert res.status == self.status
        assert res.tau is None and res.dv is None and res.kkt_residual is None


@dataclass(frozen=True)
class Fails:
    """Grading: a wrong answer fails the test cell with an AssertionError saying what was wrong."""

    pattern: str

    def check(self, call):
        with pytest.raises(AssertionError, match=self.pattern):
            call()


@dataclass
class Case:
    call: object
    args: dict
    extra: list                       # (label, overrides, expectation)
    no_bad: str = ""                  # reason when there is no argument to spoil
    skip_valid: str = ""              # reason when the valid call cannot run in a test


CASES: dict[str, Case] = {}


def case(qual, call, *extra, no_bad="", skip_valid="", **args):
    """Register ``qual``: ``call(**valid)`` must work, each bad variant must fail as expected."""
    assert qual not in CASES, qual
    args = {k: a if isinstance(a, Arg) else Arg(a) for k, a in args.items()}
    CASES[qual] = Case(call, args, list(extra), no_bad, skip_valid)


#: names with no bad-input row, and why
EXEMPT = {
    "sim.SimulationDiverged": "exception class: the documented error of simulate",
    "_quadprog.QPInfeasible": "exception class: the documented error of infeasible programs",
    "robots.Robot": "typing.Protocol: the interface Planar2R and PinRobot implement (both have rows)",
    **{f"robots.Robot.{name}": "typing.Protocol method (the implementations have rows)"
       for name in ("C", "M", "aba", "dJv", "dynamics", "energy", "fk", "forward_dynamics", "g", "h", "ik",
                    "inverse_dynamics", "jacobian", "joint_positions", "perturbed", "rnea", "with_payload")},
    "contact.Environment": "typing.Protocol: the interface SpringWall and SpringDisc implement (both have rows)",
    "contact.Environment.force": "typing.Protocol method (the implementations have rows)",
    "sim.SimLog": "result record built by simulate (its consumers vdot_along, plots, check_* are checked)",
    "motor.MotorResponse": "result record built by DCMotorLink.simulate",
    "qp.result.IDQPResult": "result record built by id_qp/tsid_qp and the controllers",
    "viz.scene.RecordingWindow.send": "meshcat's window protocol, called by meshcat.Visualizer",
    "viz.scene.RecordingWindow.forward_to_websockets": "meshcat's window protocol (no-op)",
    "viz.server.MeshcatServer.wait_for_clients": "needs a live server and a browser (tests/test_browser.py)",
    "viz.meshcat_viewer.Viewer.wait_for_browser": "without a server it is False at once, whatever the timeout",
    "viz.meshcat_viewer.NullViewer.wait_for_browser": "no server: False at once, whatever the timeout",
    **{f"viz.meshcat_viewer.NullViewer.{name}": "records only; the arguments are checked when replayed "
       "(NullViewer.replay case below)" for name in ("display", "play", "show_path", "show_frame", "frame", "set_title",
                                                     "show_wall", "set_camera", "clear")},
}

#: hot paths: unchecked by design after a checked construction (their docstrings must say so)
UNCHECKED = {
    "control.joint_space.ComputedTorqueController.__call__": "control.joint_space.computed_torque",
    "qp.controllers.IDQPController.__call__": "qp.solve.id_qp (its row skips the one variant the fast path misses)",
    "contact.SpringWall.force": "contact.SpringWall (called by the simulator every step)",
    "contact.SpringWall.penetration": "contact.SpringWall (called by the simulator every step)",
    "contact.SpringDisc.force": "contact.SpringDisc (called by the simulator every step)",
    "contact.SpringDisc.penetration": "contact.SpringDisc (called by the simulator every step)",
    "contact.SpringDisc.normal": "contact.SpringDisc (called by the controller every step)",
    "robots.Planar2R.dynamics": "robots.Planar2R.M and .h (the fast tier of per-step loops)",
    "robots.Planar2R.rnea": "robots.Planar2R.inverse_dynamics (the fast tier of per-step loops)",
    "robots.Planar2R.aba": "robots.Planar2R.forward_dynamics (the fast tier of per-step loops)",
    "robots.PinRobot.rnea": "robots.PinRobot.inverse_dynamics (the fast tier of per-step loops)",
    "robots.PinRobot.aba": "robots.PinRobot.forward_dynamics (the fast tier of per-step loops)",
    "plants.MassSpring.aba": "plants.MassSpring.forward_dynamics (the simulator's per-step call)",
    "contact.MassSpringContact.aba": "plants.MassSpring.forward_dynamics (the simulator's per-step call)",
    "contact.SpringSlot.force": "contact.SpringSlot (called by the simulator every step)",
    "robots.PinRobot.dynamics": "robots.PinRobot.M and .h (the fast tier of per-step loops)",
}


# ------------------------------------------------------------------ shared objects
ARM = Planar2R()
Q, V = np.array([0.3, -0.6]), np.array([0.5, -0.2])
Z2, I2 = np.zeros(2), np.eye(2)
M2 = np.array([[2.0, 0.5], [0.5, 1.0]])
J2 = np.array([[1.0, 0.2], [0.0, 1.0]])


def hold(t, q, v):
    return ARM.g(q)


LOG = sim.simulate(ARM, hold, Q, Z2, T=0.02, dt=1e-2)
TMP = Path(tempfile.gettempdir()) / "tsidedu_test_bad_input"     # the valid save_html calls write here


@functools.cache
def pin2r():
    return PinRobot.planar2r()


@functools.cache
def ur5():
    return PinRobot.ur5()


@functools.cache
def viewer2r():
    return Viewer(ARM, window=RecordingWindow())


def _wrong_log(**fields):
    return types.SimpleNamespace(**({"t": LOG.t, "q": LOG.q, "v": LOG.v, "tau": LOG.tau} | fields))


BAD_LOG = {"str": "abc", "none": None, "short_q": _wrong_log(q=LOG.q[:-1]), "no_q": types.SimpleNamespace(t=LOG.t)}


# ================================================================== robots
_ARM_PARAMS = dict(l1=pos(1.0), l2=pos(1.0), r1=nonneg(0.773), r2=nonneg(0.583), m1=pos(12.456),
                   m2=pos(12.456), I1=nonneg(1.042), I2=nonneg(1.042), payload=nonneg(0.0), g=nonneg(9.81))
case("robots.Planar2R", Planar2R, **_ARM_PARAMS)
case("robots.PinRobot.planar2r", PinRobot.planar2r, **_ARM_PARAMS)
case("robots.PinRobot.ur5", lambda frame: ur5() if frame == "tool0" else PinRobot.ur5(frame),
     frame=Arg("tool0", {"unknown": "no_such_frame", "none": None, "number": 3}))
case("robots.PinRobot", PinRobot,
     ("model_str", {"model": "abc"}, Raises("model")),
     ("model_none", {"model": None}, Raises("model")),
     model=Arg(pin2r().model), frame=Arg("tip", {"unknown": "no_such_frame", "none": None, "number": 3}))

_STATE = {"q": vec(Q), "v": vec(V), "a": vec(Z2), "tau": vec(Z2)}
_METHODS = {"M": "q", "C": "qv", "g": "q", "h": "qv", "inverse_dynamics": "qva", "forward_dynamics": ("q", "v", "tau"),
            "energy": "qv", "fk": "q", "jacobian": "q", "dJv": "qv"}
for _cls, _get in (("Planar2R", lambda: ARM), ("PinRobot", pin2r)):
    for _method, _params in {**_METHODS, **({"pose": "q"} if _cls == "PinRobot" else {})}.items():
        case(f"robots.{_cls}.{_method}", lambda _m=_method, _g=_get, **kw: getattr(_g(), _m)(**kw),
             **{p: _STATE[p] for p in _params})
case("robots.Planar2R.ik", ARM.ik,
     ("unreachable", {"x": [2.5, 0.0]}, Raises("x")),
     x=vec([1.0, 1.0]), elbow_up=True, q_guess=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "short": [0.0]}))
for _cls, _get in (("Planar2R", lambda: ARM), ("PinRobot", pin2r)):
    case(f"robots.{_cls}.joint_positions", lambda _g=_get, **kw: _g().joint_positions(**kw), q=vec(Q))
    case(f"robots.{_cls}.perturbed", lambda _g=_get, **kw: _g().perturbed(**kw),
         mass_scale=pos(1.1), com_scale=pos(1.05))
    case(f"robots.{_cls}.with_payload", lambda _g=_get, **kw: _g().with_payload(**kw), mass=nonneg(2.5))
case("robots.PinRobot.frame_jacobian", lambda **kw: pin2r().frame_jacobian(**kw), q=vec(Q))
case("robots.PinRobot.frame_dJv", lambda **kw: pin2r().frame_dJv(**kw), q=vec(Q), v=vec(V))
case("robots.PinRobot.ik", lambda **kw: ur5().ik(**kw),
     ("unreachable", {"x": [3.0, 0.0, 0.0]}, Raises("x")),
     x=vec([0.4, 0.2, 0.3]), q_guess=Arg(None, {"nan": [NAN] * 6, "str": "abc", "short": [0.0] * 5}),
     rotation=Arg(None, {"nan": np.full((3, 3), NAN), "str": "abc", "wrong_shape": np.eye(2)}),
     iterations=50, tol=1e-10)


# ================================================================== trajectory
_CUBIC = dict(q0=vec([0.0, 1.0], sized=False), qf=vec([1.0, 2.0], broadcast=True), tf=pos(2.0),
              v0=vec(Z2, none=False, broadcast=True), vf=vec(Z2, none=False, broadcast=True))
case("trajectory.cubic", trajectory.cubic, **_CUBIC)
case("trajectory.quintic", trajectory.quintic, **_CUBIC, a0=vec(Z2, none=False, broadcast=True),
     af=vec(Z2, none=False, broadcast=True))
case("trajectory.PiecewisePolynomial", trajectory.PiecewisePolynomial,
     ("too_few_segments", {"coeffs": [[0.0, 1.0]]}, Raises("coeffs")),
     times=times([0.0, 1.0, 3.0]), coeffs=mat([[0.0, 2.0], [2.0, -1.0]], sized=True))
_TRAJ = trajectory.cubic([0.0, 1.0], [1.0, 2.0], 2.0)
case("trajectory.PiecewisePolynomial.__call__", _TRAJ,
     t=Arg(np.linspace(0.0, 2.0, 5), {"nan": [0.0, NAN], "inf": INF, "str": "abc", "none": None}))
case("trajectory.piecewise_linear", trajectory.piecewise_linear,
     ("positions_rows", {"positions": [30.0, 55.0]}, Raises("positions")),
     times=times([0.0, 2.0, 3.0]), positions=vec([30.0, 55.0, 60.0], two_d=False))
case("trajectory.via_points", trajectory.via_points,
     ("v0_with_velocities", {"velocities": [0.0, 0.0, 0.0], "v0": 1.0}, Raises("v0")),
     ("velocities_wrong_size", {"velocities": [0.0, 0.0]}, Raises("velocities")),
     ("velocities_nan", {"velocities": [0.0, NAN, 0.0]}, Raises("velocities")),
     ("velocities_str", {"velocities": "abc"}, Raises("velocities")),
     times=times([0.0, 2.0, 3.0]), positions=vec([30.0, 55.0, 60.0], two_d=False), v0=real(0.0, none=False),
     vf=real(0.0, none=False))
case("trajectory.line", trajectory.line,
     ("same_points", {"pf": [0.0, 0.0, 0.0]}, Raises("pf")),
     p0=vec([0.0, 0.0, 0.0], sized=False), pf=vec([0.0, 0.0, 2.0]), tf=pos(1.0),
     v0=real(0.0, none=False), vf=real(0.0, none=False), law=choice("cubic"))
case("trajectory.circle_arc", trajectory.circle_arc,
     ("collinear", {"p3": [-1.0, 2.0]}, Raises("p1")),
     ("same_points", {"p2": [1.0, 0.0]}, Raises("p2")),
     ("4d", {"p1": [1.0, 0, 0, 0], "p2": [0, 1.0, 0, 0], "p3": [-1.0, 0, 0, 0]}, Raises("p1")),
     p1=vec([1.0, 0.0], sized=False), p2=vec([0.0, 1.0]), p3=vec([-1.0, 0.0]), times=times([0.0, 1.0, 2.0]))
_ARC = trajectory.circle_arc([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, 1.0, 2.0])
case("trajectory.TimeLawPath.__call__", _ARC,
     t=Arg(1.0, {"nan": NAN, "inf": INF, "str": "abc", "none": None}))
case("trajectory.TimeLawPath", trajectory.TimeLawPath,
     law=Arg(_ARC.law, {"str": "abc", "none": None, "callable": lambda t: t}))
case("trajectory.CircleArc", trajectory.CircleArc,
     law=Arg(_ARC.law, {"str": "abc", "none": None}), centre=vec(Z2, sized=False), radius=pos(1.0),
     rotation=mat(np.eye(3)))
_QX, _QZ = [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]
case("trajectory.slerp", trajectory.slerp,
     ("not_unit", {"q1": [0.0, 0.0, 1.0, 1.0]}, Raises("q1")),
     q0=vec(_QX), q1=vec(_QZ), tf=pos(2.0), law=choice("cubic"))
_SAMPLES = np.zeros((3, 2))
case("trajectory.Sampled", trajectory.Sampled,
     ("qd_wrong_rows", {"qd": np.zeros((2, 2))}, Raises("qd")),
     dt=pos(0.1),
     q=Arg(_SAMPLES, {"nan": _set(_SAMPLES, 0, NAN), "str": "abc", "none": None, "3d": np.zeros((3, 2, 1))}),
     qd=Arg(_SAMPLES, {"nan": _set(_SAMPLES, 0, NAN), "str": "abc"}),
     qdd=Arg(_SAMPLES, {"inf": _set(_SAMPLES, 1, INF)}))
case("trajectory.Sampled.__call__", trajectory.Sampled(0.1, _SAMPLES, _SAMPLES, _SAMPLES),
     t=Arg(0.1, {"nan": NAN, "str": "abc", "none": None}))
case("trajectory.sampled", trajectory.sampled,
     reference=fn(trajectory.cubic(0.0, 1.0, 1.0)), T=pos(1.0), dt=pos(0.1))
case("trajectory.joint_reference", trajectory.joint_reference,
     ("unreachable", {"path": trajectory.line([1.5, 0.0], [3.0, 0.0], 1.0)}, Raises("x")),
     ("singular", {"path": trajectory.line([1.5, 0.0], [2.0, 0.0], 1.0)}, Raises("path")),
     ("t_uneven", {"t": [0.0, 0.1, 0.3]}, Raises("t")),
     robot=robot(ARM), path=fn(trajectory.line([1.5, 0.0], [1.0, 0.5], 1.0)), t=times(np.linspace(0.0, 1.0, 5)),
     q_guess=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "short": [0.0]}))
case("trajectory.Orientation", trajectory.Orientation,
     law=Arg(_ARC.law, {"str": "abc", "none": None}),
     r0=Arg(Rotation.identity(), {"quaternion": _QX, "none": None}),
     r1=Arg(Rotation.from_quat(_QZ), {"quaternion": _QZ, "none": None}))


# ================================================================== sim
case("contact.SpringDisc", contact.SpringDisc,
     centre=vec([1.3, 0.2], sized=False), radius=pos(0.3), stiffness=pos(1e4), damping=nonneg(10.0))
case("contact.SpringWall", SpringWall,
     ("zero_normal", {"normal": [0.0, 0.0]}, Raises("normal")),
     point=vec([1.0, 0.0], sized=False), normal=vec([-1.0, 0.0]), stiffness=pos(1e4), damping=nonneg(10.0))
case("contact.SpringSlot", contact.SpringSlot, x_s=real(1.0), y_hole=real(0.0), width=pos(0.004),
     depth=pos(0.02), stiffness=pos(1e4))
_WALL = SpringWall([1.9, 0.0], [-1.0, 0.0], 1e4)
_BIG = lambda t, q, v: -1e9 * q  # noqa: E731  (an unstable closed loop)
case("sim.simulate", sim.simulate,
     ("dt_above_T", {"dt": 1.0, "T": 0.1}, Raises("dt")),
     ("policy_wrong_size", {"policy": lambda t, q, v: np.zeros(3)}, Raises("policy")),
     ("policy_nan", {"policy": lambda t, q, v: np.full(2, NAN)}, Raises("policy")),
     ("policy_str", {"policy": lambda t, q, v: "abc"}, Raises("policy")),
     ("policy_none", {"policy": lambda t, q, v: None}, Raises("policy")),
     ("diverges", {"policy": _BIG, "T": 1.0}, Raises("dt", SimulationDiverged)),
     ("diverges_rk4", {"policy": _BIG, "T": 1.0, "method": "rk4", "environment": None},
      Raises("dt", SimulationDiverged)),
     ("diverges_checked_policy", {"policy": lambda t, q, v: ARM.g(q) - 1e9 * q, "T": 1.0, "environment": None},
      Raises("dt", SimulationDiverged)),
     ("tau_limits_inverted", {"tau_limits": ([10.0, 10.0], [-10.0, -10.0])}, Raises("tau_min")),
     ("tau_limits_unknown", {"tau_limits": "nonsense"}, Raises("tau_limits")),
     ("tau_limits_nan", {"tau_limits": [NAN, 1.0]}, Raises("tau_limits")),
     ("tau_limits_wrong_size", {"tau_limits": [1.0, 1.0, 1.0]}, Raises("tau_limits")),
     ("tau_limits_negative", {"tau_limits": [-1.0, 1.0]}, Raises("tau_min")),
     robot=robot(ARM), policy=fn(hold), q0=vec(Q), v0=vec(Z2), T=pos(0.02), dt=pos(1e-2),
     method=choice("euler"),
     disturbance=Arg(None, {"wrong_size": [1.0, 2.0, 3.0], "nan": [NAN, 0.0], "str": "abc"}),
     environment=Arg(_WALL, {"str": "abc", "number": 3.0}))
case("lecture.limits_for", lecture.limits_for,
     ("fraction_above_one", {"fraction": 1.5}, Raises("fraction")),
     robot=robot(ARM), reference=fn(trajectory.quintic([0.0, 0.0], [1.0, 0.5], 1.0)), T=pos(1.0),
     fraction=real(0.5), samples=pos(11))
case("viz.arm.draw_arm", lambda **kw: draw_arm(plt.gca(), **kw), robot=robot(ARM), q=vec(Q))
case("sim.SimLog.every", lambda **kw: LOG.every(**kw),
     k=Arg(2, {"zero": 0, "negative": -1, "float": 2.5, "bool": True, "str": "abc", "none": None}))
case("sim.torque_limits", sim.torque_limits,
     ("inverted_pair", {"tau_limits": ([1.0, 1.0], [-1.0, -1.0])}, Raises("tau_min")),
     ("negative", {"tau_limits": [-1.0, 1.0]}, Raises("tau_min")),
     robot=robot(ARM), tau_limits=Arg([100.0, 50.0], {"unknown": "nonsense", "nan": [NAN, 1.0], "none": None,
                                                      "wrong_size": [1.0, 2.0, 3.0]}))


# ================================================================== motor
_MOTOR = dict(Jm=nonneg(2e-4), fm=nonneg(1e-4), Jl=nonneg(1.0), fl=nonneg(0.5), n=pos(0.01), Kt=pos(0.05),
              Kg=nonneg(0.05), Ra=pos(1.0), La=nonneg(0.0))
case("motor.DCMotorLink", motor.DCMotorLink,
     ("no_inertia", {"Jm": 0.0, "Jl": 0.0}, Raises("Jm")), **_MOTOR)
MOTOR = motor.DCMotorLink(Jm=1.0, fm=0.5, Jl=0.0, fl=0.0, n=1.0, Kt=2.0, Kg=0.0, Ra=1.0)
case("motor.DCMotorLink.closed_loop_speed_tf", MOTOR.closed_loop_speed_tf, Kp=pos(1.0))
case("motor.DCMotorLink.closed_loop_position_tf", MOTOR.closed_loop_position_tf, Kp=pos(2.0), Kd=nonneg(0.0))
case("motor.DCMotorLink.discretize", MOTOR.discretize, Ts=pos(1e-3))
case("motor.DCMotorLink.disturbance_torque", MOTOR.disturbance_torque,
     Tl=Arg(2.0, {"nan": NAN, "inf": [INF, 0.0], "str": "abc", "none": None}))
case("motor.DCMotorLink.sensitivity", MOTOR.sensitivity, Kp=pos(24.75))
case("motor.DCMotorLink.steady_state_speed", MOTOR.steady_state_speed,
     Omega_d=real(1.0), Kp=pos(1.0), Td=real(0.0), feedback=True)
_T = np.linspace(0.0, 1.0, 11)
case("motor.DCMotorLink.simulate", MOTOR.simulate,
     ("t_uneven", {"t": [0.0, 0.1, 0.3]}, Raises("t")),
     ("Va_wrong_size", {"Va": np.ones(5)}, Raises("Va")),
     t=times(_T), Va=Arg(1.0, {"nan": NAN, "str": "abc", "none": None, "2d": np.ones((11, 2))}),
     Td=Arg(0.0, {"nan": NAN, "str": "abc", "wrong_size": np.ones(3)}),
     x0=Arg(None, {"wrong_size": [0.0, 0.0, 0.0], "nan": [NAN, 0.0], "str": "abc"}))


# ================================================================== response
_ZETA, _WN = scalar(0.5, 0.0, strict=False, array=False), scalar(2.0, 0.0, array=False)
_MISMATCH = ("shape_mismatch", {"zeta": [0.5, 0.6], "wn": [1.0, 2.0, 3.0]}, Raises("wn"))
case("response.overshoot", response.overshoot, zeta=_ZETA)
case("response.zeta_from_overshoot", response.zeta_from_overshoot,
     ("one", {"Mp": 1.0}, Raises("Mp")), ("above_one", {"Mp": 1.5}, Raises("Mp")),
     Mp=scalar(0.163, 0.0, array=False))
case("response.peak_time", response.peak_time, _MISMATCH, zeta=_ZETA, wn=_WN)
case("response.settling_time", response.settling_time, _MISMATCH,
     ("tol_one", {"tol": 1.0}, Raises("tol")), zeta=_ZETA, wn=_WN, tol=pos(0.02), exact=True)
case("response.rise_time", response.rise_time, _MISMATCH,
     ("limits_inverted", {"limits": (0.9, 0.1)}, Raises("limits")),
     ("limits_above_one", {"limits": (0.1, 1.5)}, Raises("limits")),
     zeta=_ZETA, wn=_WN, limits=Arg((0.1, 0.9), {"str": "abc", "none": None, "triple": (0.1, 0.5, 0.9)}))
case("response.step_response", response.step_response,
     ("negative_time", {"t": [-1.0, 0.0]}, Raises("t")), zeta=_ZETA, wn=_WN, t=times([0.0, 1.0]))
case("response.pd_gains", response.pd_gains, ("shape_mismatch", {"wn": [1.0, 2.0], "zeta": [0.5, 0.6, 0.7]},
                                               Raises("zeta")),
     wn=_WN, zeta=_ZETA, J=pos(1.0), K=pos(1.0), F=nonneg(0.0))
_TS = np.linspace(0.0, 10.0, 201)
case("response.step_metrics", response.step_metrics,
     ("y_wrong_size", {"y": np.ones(5)}, Raises("y")),
     t=times(_TS), y=vec(response.step_response(0.5, 1.0, _TS), sized=False), yfinal=Arg(1.0, {"nan": NAN,
                                                                                               "str": "abc"}),
     SettlingTimeThreshold=Arg(0.02, {"zero": 0.0, "one": 1.0, "nan": NAN}),
     RiseTimeLimits=Arg((0.1, 0.9), {"inverted": (0.9, 0.1), "str": "abc"}))


# ================================================================== control: joint space
_PD = dict(q=vec(Q, sized=False), v=vec(V), q_ref=vec(Z2), v_ref=vec(Z2), Kp=gain(100.0, 2),
           Kd=gain(20.0, 2, semidefinite=True))
case("control.joint_space.pd", control.pd, **_PD)
case("control.joint_space.pd_gravity", control.pd_gravity, g=vec([5.0, 1.0]), **_PD)
_CT = dict(M=mat(M2, spd=True), h=vec([1.0, 0.0]), q=vec(Q, sized=False), v=vec(V), q_ref=vec(Z2),
           v_ref=vec(Z2), a_ref=vec([1.0, 1.0]), Kp=gain(100.0, 2), Kd=gain(20.0, 2))
case("control.joint_space.computed_torque", control.computed_torque, **_CT, variant=choice("inner"))
case("control.joint_space.feedforward", control.feedforward,
     **{("M_ref" if k == "M" else "h_ref" if k == "h" else k): a for k, a in _CT.items() if k != "Kd"},
     Kd=gain(20.0, 2, semidefinite=True))
case("control.joint_space.model_uncertainty", control.model_uncertainty,
     ("M_singular", {"M": np.zeros((2, 2))}, Raises("M")),
     M=mat(I2, spd=True), h=vec(Z2), M_hat=mat(1.1 * I2, spd=True), h_hat=vec([0.5, 0.0]),
     y=vec([1.0, 2.0], sized=False))
_PID = dict(Kp=gain(100.0, 2), Ki=gain(10.0, 2), Kd=gain(20.0, 2), n=Arg(2, {"zero": 0, "negative": -1,
                                                                              "str": "abc", "float": 2.5}))
case("control.joint_space.PID", control.PID,
     ("tau_min_above_tau_max", {"tau_min": [10.0, 10.0], "tau_max": [1.0, 1.0]}, Raises("tau_min")),
     ("tau_min_alone", {"tau_min": [-1.0, -1.0], "tau_max": None}, Raises("tau_max")),
     ("Kb_without_limits", {"Kb": 1.0, "tau_max": None}, Raises("Kb")),
     ("n_missing", {"Kp": 1.0, "Ki": 1.0, "Kd": 1.0, "n": None}, Raises("n")),
     **_PID, tau_max=Arg([50.0, 50.0], {"nan": [NAN, 1.0], "str": "abc", "wrong_size": [1.0, 2.0, 3.0]}),
     integral_limit=Arg(None, {"negative": -1.0, "nan": NAN, "str": "abc"}),
     Kb=Arg(0.0, {"negative": -1.0, "negative_entry": [1.0, -1.0], "nan": NAN, "str": "abc", "wrong_size": [1.0] * 3}))
case("control.joint_space.PID.__call__", lambda **kw: control.PID(100.0, 10.0, 20.0, n=2)(**kw),
     q=vec(Q), v=vec(V), q_ref=vec(Z2), v_ref=vec(Z2), dt=pos(1e-3),
     tau_ff=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "wrong_size": [1.0]}))
case("control.joint_space.PID.policy", control.PID(100.0, 10.0, 20.0, n=2).policy,
     reference=fn(lambda t: (Z2, Z2, Z2)), dt=pos(1e-3))
case("control.joint_space.ComputedTorqueController", control.ComputedTorqueController,
     robot=robot(ARM), Kp=gain(100.0, 2), Kd=gain(20.0, 2), variant=choice("inner"))
_CTC = control.ComputedTorqueController(ARM, 100.0, 20.0)
case("control.joint_space.ComputedTorqueController.policy", _CTC.policy, reference=fn(lambda t: (Q, Z2, Z2)))
case("control.joint_space.reference_policy", control.reference_policy,
     controller=fn(_CTC), reference=fn(lambda t: (Q, Z2, Z2)))
case("control.task_space.task_policy", control.task_policy,
     ("environment_unused", {"law": control.operational_space}, Raises("environment")),
     law=fn(control.hybrid_force_position), robot=robot(ARM),
     reference=fn(trajectory.line([1.2, -0.3], [1.2, 0.5], 1.0)),
     environment=Arg(_WALL, {"str": "abc", "number": 3.0}), dt=Arg(1e-2, {"zero": 0.0, "nan": NAN, "str": "abc"}))


# ================================================================== control: task space
_TASK = dict(M=mat(M2, spd=True), h=vec([0.0, 1.0]), J=mat(J2, sized=False), dJv=vec(Z2), x=vec([0.1, 0.0]),
             xdot=vec(Z2), x_ref=vec(Z2), xdot_ref=vec(Z2), xddot_ref=vec(Z2))
_POSTURE = (("q_posture_without_q", {"q_posture": Z2}, Raises("q")),
            ("Kp_posture_negative", {"q_posture": Z2, "q": Q, "v": V, "Kp_posture": -1.0}, Raises("Kp_posture")),
            ("q_posture_nan", {"q_posture": [NAN, 0.0], "q": Q, "v": V}, Raises("q_posture")),
            ("q_wrong_size", {"q_posture": Z2, "q": [0.0], "v": V}, Raises("q")))
_SINGULAR = ("J_singular", {"J": [[1.0, 1.0], [1.0, 1.0]]}, Raises("J"))
case("control.task_space.jacobian_transpose", control.jacobian_transpose,
     ("Kd_joint_without_v", {"Kd_joint": 1.0}, Raises("v")),
     ("Kd_joint_negative", {"Kd_joint": -1.0, "v": V}, Raises("Kd_joint")),
     ("v_wrong_size", {"Kd_joint": 1.0, "v": [0.0]}, Raises("v")),
     J=mat(J2, sized=False), g=vec([1.0, 2.0]), x=vec([0.1, 0.0]), x_ref=vec(Z2), xdot=vec(Z2),
     Kp=gain(100.0, 2), Kd=gain(10.0, 2))
case("control.task_space.task_inverse_dynamics", control.task_inverse_dynamics, *_POSTURE,
     **_TASK, Kp=gain(100.0, 2), Kd=gain(20.0, 2), damping=nonneg(0.0))
case("control.task_space.task_inertia", control.task_inertia, _SINGULAR, M=mat(M2, spd=True), J=mat(J2, sized=False))
case("control.task_space.operational_space", control.operational_space, *_POSTURE, _SINGULAR,
     **_TASK, Kp=gain(100.0, 2), Kd=gain(20.0, 2))
case("control.force.impedance", control.impedance, *_POSTURE, _SINGULAR,
     ("M_d_without_f_ext", {"M_d": 1.0, "f_ext": None}, Raises("f_ext")),
     ("M_d_negative", {"M_d": -1.0}, Raises("M_d")),
     ("f_ext_nan", {"M_d": 1.0, "f_ext": [NAN, 0.0]}, Raises("f_ext")),
     ("f_ext_wrong_size", {"M_d": 1.0, "f_ext": [0.0]}, Raises("f_ext")),
     **_TASK, K=gain(100.0, 2), D=gain(20.0, 2), M_d=Arg(None), f_ext=Arg(Z2))
case("control.force.hybrid_force_position", control.hybrid_force_position, *_POSTURE, _SINGULAR,
     **_TASK, f=vec([8.0, 0.0]), f_ref=vec([10.0, 0.0]),
     S=Arg([0.0, 1.0], {"not_01": [0.5, 1.0], "nan": [NAN, 1.0], "wrong_size": [0.0, 1.0, 1.0], "str": "abc",
                        "full": [[0.0, 1.0], [1.0, 0.0]]}),
     Kp=gain(100.0, 2), Kd=gain(20.0, 2), Kpf=gain(50.0, 2), Kdf=gain(10.0, 2), K_e=gain(1000.0, 2),
     R=Arg(None, {"not_rotation": 2.0 * I2, "reflection": np.diag([1.0, -1.0]), "nan": [[NAN, 0.0], [0.0, 1.0]],
                  "str": "abc"}))
case("plants.MassSpring", plants.MassSpring, m=pos(2.0), K_e=pos(1000.0))
_PLANT = plants.MassSpring(2.0, 1000.0)
case("plants.MassSpring.forward_dynamics", _PLANT.forward_dynamics, q=vec([0.01]), v=vec([0.0]), tau=vec([30.0]))
case("plants.MassSpring.force", _PLANT.force, q=Arg([0.01], {"nan": [NAN], "inf": INF, "str": "abc", "none": None}))
case("contact.MassSpringContact", contact.MassSpringContact, m=pos(2.0), K_e=pos(1000.0))
_CONTACT = contact.MassSpringContact(2.0, 1000.0)
case("contact.MassSpringContact.force", _CONTACT.force,
     q=Arg([-0.01, 0.02], {"nan": [NAN], "inf": INF, "str": "abc", "none": None}))
case("control.force.force_control", control.force_control,
     ("Kif_without_e_int", {"Kif": 1.0}, Raises("e_int")),
     ("Kif_negative", {"Kif": -1.0, "e_int": [0.0]}, Raises("Kif")),
     f_e=vec([5.0]), f_ref=vec([10.0], sized=False), xdot=vec([0.0]), m=gain(1.0, 1), K_e=gain(1000.0, 1),
     Kpf=gain(100.0, 1), Kdf=gain(20.0, 1))


# ================================================================== QP (qp; re-exported by control)
_LIMITS = (("tau_min_above_tau_max", {"tau_min": 5.0, "tau_max": 1.0}, Raises("tau_min")),
           ("tau_min_plus_inf", {"tau_min": INF}, Raises("tau_min")),
           ("tau_max_minus_inf", {"tau_max": -INF}, Raises("tau_max")),
           ("i_max_without_k_tau", {"i_max": 1.0}, Raises("k_tau")),
           ("k_tau_negative", {"i_max": 1.0, "k_tau": -1.0}, Raises("k_tau")),
           ("k_tau_nan", {"i_max": 1.0, "k_tau": NAN}, Raises("k_tau")),
           ("i_min_above_i_max", {"i_min": 2.0, "i_max": 1.0, "k_tau": 1.0}, Raises("i_min")),
           ("v_max_without_dt", {"v_max": 1.0}, Raises("dt")),
           ("dt_negative", {"v_max": 1.0, "dt": -1e-3}, Raises("dt")),
           ("v_min_above_v_max", {"v_min": 2.0, "v_max": 1.0, "dt": 1e-3}, Raises("v_min")),
           ("q_min_above_q_max", {"q_min": 2.0, "q_max": 1.0, "dt": 1e-3}, Raises("q_min")))
_STATE_LIMITS = (("v_max_without_v", {"v_max": 1.0, "dt": 1e-3}, Raises("v")),
                 ("q_max_without_q", {"q_max": 1.0, "dt": 1e-3, "v": Z2}, Raises("q")),
                 ("v_nan", {"v_max": 1.0, "dt": 1e-3, "v": [NAN, 0.0]}, Raises("v")),
                 ("q_wrong_size", {"q_max": 1.0, "dt": 1e-3, "v": Z2, "q": [0.0]}, Raises("q")))
# Del Prete, Joint-Space Control, eq. 15: naive position limits that the torque limits cannot honour
_INFEASIBLE = {"tau_min": 1.0, "tau_max": 2.0, "q": Z2, "v": [1.0, 0.0], "q_max": 0.0, "dt": 1e-3}
_QP_STATUS = (("infeasible", _INFEASIBLE, Status("infeasible")),
              ("infeasible_raise", _INFEASIBLE | {"raise_on_infeasible": True}, Raises("limits", QPInfeasible)))
_BOUNDS = {k: limit(None, 2) for k in ("tau_min", "tau_max")}
case("qp.solve.id_qp", qp.id_qp, *_LIMITS, *_STATE_LIMITS, *_QP_STATUS,
     M=mat(M2, spd=True), h=vec([1.0, 0.0]), a_des=vec([1.0, 1.0]), **_BOUNDS)
_TSID_EXTRA = (("w_posture_zero_rank_deficient", {"J": [[1.0, 1.0]], "dJv": [0.0], "xddot_des": [1.0],
                                                  "w_posture": 0.0}, Raises("w_posture")),
               ("J_wrong_columns", {"J": np.ones((2, 3))}, Raises("J")))
case("qp.solve.tsid_qp", qp.tsid_qp, *_LIMITS, *_STATE_LIMITS, *_QP_STATUS, *_TSID_EXTRA,
     M=mat(M2, spd=True), h=vec(Z2), J=mat(J2, sized=False), dJv=vec(Z2), xddot_des=vec([3.0, 1.0]),
     a_posture=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "wrong_size": [0.0]}), **_BOUNDS,
     w_task=pos(1.0), w_posture=nonneg(1e-3))
case("qp.controllers.IDQPController", qp.IDQPController, *_LIMITS, robot=robot(ARM), **_BOUNDS)
case("qp.controllers.TSIDController", qp.TSIDController, *_LIMITS, robot=robot(ARM), **_BOUNDS,
     w_task=pos(1.0), w_posture=nonneg(1e-3))
_IDC = qp.IDQPController(ARM, tau_min=-1000.0, tau_max=1000.0)
_IDC_V = qp.IDQPController(ARM, tau_min=-1.0, tau_max=1.0, v_max=10.0, q_max=0.0, dt=1e-3)
_Q_LONG = vec(Q)
del _Q_LONG.bad["long"]             # documented: the 2R model reads q[0], q[1] on the fast path
case("qp.controllers.IDQPController.__call__", _IDC, q=_Q_LONG, v=vec(V), a_des=vec(Z2))
case("qp.controllers.IDQPController.solve", _IDC_V.solve,
     ("infeasible", {"v": [1.0, 0.0]}, Status("infeasible")),
     M=mat(M2, spd=False), h=vec(Z2), a_des=vec(Z2), v=vec(Z2), q=vec(Z2))
case("qp.controllers.IDQPController.policy", _IDC.policy,
     reference=Arg(Q, {"nan": [NAN, 0.0], "str": "abc", "wrong_size": [0.0]}), Kp=gain(100.0, 2),
     Kd=gain(20.0, 2), dt=Arg(None, {"negative": -1.0, "nan": NAN, "str": "abc"}))
_TSC = qp.TSIDController(ARM, tau_min=-1000.0, tau_max=1000.0)
case("qp.controllers.TSIDController.__call__", _TSC, q=vec(Q), v=vec(V), xddot_des=vec(Z2),
     a_posture=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "wrong_size": [0.0]}))
case("qp.controllers.TSIDController.solve", _TSC.solve, M=mat(M2), h=vec(Z2), J=mat(J2, sized=False), dJv=vec(Z2),
     xddot_des=vec(Z2))
case("qp.controllers.TSIDController.policy", _TSC.policy,
     reference=Arg(ARM.fk(Q), {"nan": [NAN, 0.0], "str": "abc", "wrong_size": [0.0, 0.0, 0.0]}),
     Kp=gain(100.0, 2), Kd=gain(20.0, 2), q_posture=Arg(None, {"nan": [NAN, 0.0], "wrong_size": [0.0]}),
     Kp_posture=gain(100.0, 2), Kd_posture=gain(20.0, 2))
case("control.task_space.diff_ik", control.diff_ik,
     ("infeasible", {"method": "qp", "q": [2.0, 0.0], "q_max": 1.0, "v_max": 1.0, "dt": 1e-2},
      Raises("q_min", QPInfeasible)),
     ("v_max_negative", {"method": "qp", "v_max": -1.0}, Raises("v_max")),
     ("q_max_without_q", {"method": "qp", "q_max": 1.0}, Raises("q")),
     ("q_min_above_q_max", {"method": "qp", "q": Z2, "dt": 1e-2, "q_min": 1.0, "q_max": 0.0}, Raises("q_min")),
     ("damping_negative", {"method": "dls", "damping": -1.0}, Raises("damping")),
     ("damping_zero_dls", {"method": "dls", "damping": 0.0}, Raises("damping")),
     ("damping_zero_rank_deficient", {"method": "qp", "damping": 0.0, "J": [[1.0, 1.0]], "xdot_des": [1.0]},
      Raises("damping")),
     J=mat(J2, sized=False), xdot_des=vec([1.0, 0.0]), method=choice("pinv"))


# ================================================================== lyapunov
case("lyapunov.pendulum_energy", lyapunov.pendulum_energy,
     theta=Arg([0.0, 1.0], {"nan": [NAN, 0.0], "inf": INF, "str": "abc", "none": None}),
     omega=Arg([1.0, 2.0], {"nan": [NAN, 0.0], "str": "abc", "none": None}),
     m=pos(2.0), l=pos(0.5), g=nonneg(9.81), Kp=nonneg(0.0))
case("lyapunov.pd_lyapunov", lyapunov.pd_lyapunov, robot=robot(ARM), q=vec(Q), v=vec(V), q_ref=vec(Z2),
     Kp=gain(100.0, 2))
case("lyapunov.vdot_along", lyapunov.vdot_along,
     ("one_sample", {"log": types.SimpleNamespace(t=LOG.t[:1], q=LOG.q[:1], v=LOG.v[:1])}, Raises("log")),
     log=Arg(LOG, BAD_LOG), V=fn(lambda q, v: float(q @ q)))
case("lyapunov.check_skew_symmetry", lyapunov.check_skew_symmetry, robot=robot(ARM), q=vec(Q), v=vec(V),
     eps=pos(1e-6), C=Arg(None, {"not_callable": 3.0}))
case("lyapunov.pd_equilibrium", lyapunov.pd_equilibrium, robot=robot(ARM), q_ref=vec(Z2),
     Kp=gain(5000.0, 2), q0=Arg(None, {"nan": [NAN, 0.0], "wrong_size": [0.0], "str": "abc"}))


# ================================================================== viz
_VIEW = dict(robot=robot(ARM), geometry=choice("auto"), q0=Arg(None, {"nan": [NAN, 0.0], "wrong_size": [0.0],
                                                                   "str": "abc"}))
case("viz.meshcat_viewer.viewer", viz.viewer,
     ("skeleton_robot", {"geometry": "meshes"}, Raises("geometry")), **_VIEW)
case("viz.meshcat_viewer.Viewer", lambda **kw: Viewer(window=RecordingWindow(), **kw),
     ("meshes_without_visual_model", {"geometry": "meshes"}, Raises("geometry")), **_VIEW)
case("viz.meshcat_viewer.NullViewer", NullViewer, robot=robot(ARM))
case("viz.meshcat_viewer.NullViewer.replay",
     lambda q: (lambda v: (v.display(q), v.replay()))(NullViewer(ARM)), q=vec(Q))
case("viz.meshcat_viewer.NullViewer.html", NullViewer(ARM).html, no_bad="bool option only", loop=True)
case("viz.meshcat_viewer.NullViewer.save_html", lambda path: NullViewer(ARM).save_html(path),
     path=Arg(TMP / "null_viewer.html", {"none": None, "number": 3.0}))
case("viz.meshcat_viewer.NullViewer.show", NullViewer(ARM).show, no_bad="the page is a fixed notice", height=400)
case("viz.meshcat_viewer.Viewer.display", lambda q: viewer2r().display(q), q=vec(Q))
case("viz.meshcat_viewer.Viewer.poses", lambda q: viewer2r().poses(q), q=vec(Q))
case("viz.meshcat_viewer.Viewer.play", lambda **kw: viewer2r().play(**kw),
     log=Arg(LOG, BAD_LOG), speed=pos(1.0), fps=pos(30), wait=False)
case("viz.meshcat_viewer.Viewer.show_path", lambda **kw: viewer2r().show_path(**kw),
     points=Arg(np.zeros((3, 2)), {"nan": [[NAN, 0.0], [0.0, 0.0]], "one_point": [[0.0, 0.0]], "str": "abc",
                                   "none": None, "4d": np.zeros((3, 4))}))
case("viz.meshcat_viewer.Viewer.frame", lambda **kw: viewer2r().frame(**kw),
     qs=Arg(np.zeros((2, 2)), {"nan": np.full((2, 2), NAN), "str": "abc", "wrong_joints": np.zeros((2, 3))}))
case("viz.meshcat_viewer.Viewer.set_title", lambda **kw: viewer2r().set_title(**kw),
     title=Arg("2R", {"number": 3.0, "none": None}), caption=Arg(None, {"number": 3.0}))
case("viz.meshcat_viewer.Viewer.show_frame", lambda **kw: viewer2r().show_frame(**kw),
     pose=Arg([1.0, 1.0], {"nan": [NAN, 0.0], "str": "abc", "none": None, "3x3": np.eye(3)}),
     scale=Arg(None, {"negative": -1.0, "nan": NAN, "str": "abc"}))
case("viz.meshcat_viewer.Viewer.show_wall", lambda **kw: viewer2r().show_wall(**kw),
     wall=Arg(_WALL, {"str": "abc", "none": None, "number": 3.0}), size=Arg(None, {"negative": -1.0, "nan": NAN}))
case("viz.meshcat_viewer.Viewer.set_camera", lambda **kw: viewer2r().set_camera(**kw),
     preset=Arg(None, {"unknown": "nonsense", "number": 3.0}),
     target=Arg(None, {"nan": [NAN, 0.0], "str": "abc", "4d": [0.0, 0.0, 0.0, 0.0]}),
     distance=Arg(None, {"negative": -1.0, "zero": 0.0, "nan": NAN, "str": "abc"}))
case("viz.meshcat_viewer.Viewer.to_world", lambda points: viewer2r().to_world(points),
     points=Arg(np.zeros((3, 2)), {"nan": [[NAN, 0.0]], "str": "abc", "none": None, "4d": np.zeros((3, 4))}))
case("viz.meshcat_viewer.Viewer.html", lambda loop: viewer2r().html(loop), no_bad="bool option only", loop=True)
case("viz.meshcat_viewer.Viewer.save_html", lambda path: viewer2r().save_html(path),
     path=Arg(TMP / "viewer.html", {"none": None, "number": 3.0}))
case("viz.meshcat_viewer.Viewer.show", lambda height: viewer2r().show(height),
     height=Arg(400, {"negative": -1, "zero": 0, "nan": NAN, "str": "abc"}))
_SERVER = "it would start a meshcat server (tests/test_viz.py does)"


def _no_server(make):
    """``make(**kw)`` with subprocess.Popen refused: bad input must fail before a server starts."""
    def call(**kw):
        def refuse(*args, **kwargs):
            raise AssertionError("a meshcat server was started for bad input")
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(viz_server.subprocess, "Popen", refuse)
            return make(**kw)
    return call


case("viz.server.get_server", _no_server(viz_server.get_server), skip_valid=_SERVER,
     host=Arg("127.0.0.1", {"number": 3.0, "empty": "", "none": None, "list": ["127.0.0.1"]}))
case("viz.server.MeshcatServer", _no_server(viz_server.MeshcatServer), skip_valid=_SERVER,
     host=Arg("127.0.0.1", {"number": 3.0, "empty": "", "none": None}),
     timeout=Arg(30.0, {"negative": -1.0, "zero": 0.0, "nan": NAN, "str": "abc"}))
case("viz.server.MeshcatServer.claim", lambda label: object.__new__(viz_server.MeshcatServer).claim(label),
     skip_valid="it needs a running server (tests/test_viz.py claims views on one)",
     label=Arg("Planar2R", {"empty": "", "none": None, "number": 3.0, "bytes": b"ur5"}))


def _series(field):
    """Bad ``logs`` of the plots that read ``t`` and ``field``."""
    return {"str": "abc", "none": None, "empty_dict": {}, f"short_{field}": _wrong_log(**{field: LOG.q[:-1]}),
            "no_t": types.SimpleNamespace(**{field: getattr(LOG, field)}),
            "dict_entry": {"pd": LOG, "bad": _wrong_log(**{field: LOG.q[:-1]})}}


_SERIES = _series("q")
_QREF = np.tile(Q, (len(LOG), 1))
_PREF = np.array([ARM.fk(q) for q in LOG.q])
_REF_BAD = {"nan": np.full_like(_QREF, NAN), "wrong_rows": _QREF[:-1], "str": "abc", "none": None}
case("viz.plots.use_style", viz.use_style, name=Arg("notebook", {"unknown": "beamer", "int": 3, "list": [1]}))
case("viz.plots.plot_tracking_error", viz.plot_tracking_error, logs=Arg(LOG, _SERIES), q_ref=Arg(_QREF, _REF_BAD),
     fig=Arg(None, {"str": "abc", "number": 3.0}))
case("viz.plots.plot_cartesian_error", viz.plot_cartesian_error, logs=Arg(LOG, _SERIES),
     p_ref=Arg(_PREF, _REF_BAD), robot=robot(ARM), fig=Arg(None, {"str": "abc"}))
case("viz.plots.plot_torques", viz.plot_torques, logs=Arg(LOG, _series("tau")),
     tau_max=Arg([500.0, INF], {"negative": -1.0, "nan": NAN, "str": "abc", "wrong_size": [1.0, 2.0, 3.0]}),
     fig=Arg(None, {"str": "abc"}))
case("viz.plots.plot_tracking", viz.plot_tracking, logs=Arg(LOG, _SERIES), q_ref=Arg(_QREF, _REF_BAD),
     p_ref=Arg(_PREF, _REF_BAD), robot=robot(ARM), tau_max=Arg(None, {"negative": -1.0, "nan": NAN}))
case("viz.plots.plot_step_response", viz.plot_step_response,
     ("y_wrong_size", {"y": np.ones(5)}, Raises("y")),
     t=times(_TS), y=vec(response.step_response(0.5, 1.0, _TS), sized=False),
     yfinal=Arg(None, {"nan": NAN, "str": "abc"}), tol=Arg(0.02, {"zero": 0.0, "one": 1.0, "nan": NAN, "str": "abc"}),
     fig=Arg(None, {"str": "abc"}))
_SLIDER_BAD = {"str": "abc", "three_strings": ("a", "b", "c"), "value_outside": (5.0, 10.0, 20.0),
               "nan": (NAN, 0.0, 1.0), "two": (1.0, 2.0)}
for _qual, _make in (("viz.widgets.gain_sliders", viz.gain_sliders),
                     ("viz.widgets.GainSliders", viz_widgets.GainSliders)):
    case(_qual, _make, simulate_fn=fn(lambda wn: wn), plot_fn=Arg(None, {"not_callable": 3.0}),
         viewer=Arg(None, {"str": "abc", "number": 3.0}), labels=Arg(None, {"str": "abc", "number_label": {"wn": 3.0}}),
         wn=Arg((20.0, 1.0, 100.0), _SLIDER_BAD))


# ================================================================== grading
# Teacher-side arguments (references, tolerances, bounds) must raise ValueError naming the
# argument; student-side ones (the answer, the student's log) fail the test cell with an
# AssertionError that says what was wrong (Fails), never a crash message or a pass.
_RNG = grading.random_state(0)
_STUDENT_LOG = (("log_str", {"log": "abc"}, Fails("log")), ("log_none", {"log": None}, Fails("log")),
                ("log_nan", {"log": _wrong_log(q=np.full_like(LOG.q, NAN), tau=np.full_like(LOG.tau, NAN))},
                 Fails("joint 1")))
case("grading.inputs.random_state", grading.random_state, seed=Arg(0, {"negative": -1, "str": "abc", "float": 1.5}))
case("grading.inputs.random_inputs", lambda rng, count, **ranges: grading.random_inputs(rng, count, **ranges),
     ("range_str", {"x": "abc"}, Raises("x")),
     ("range_inverted", {"x": (1.0, 0.0)}, Raises("x")),
     ("range_nan", {"x": (NAN, 1.0)}, Raises("x")),
     rng=Arg(_RNG, {"str": "abc", "none": None}), count=Arg(2, {"negative": -1, "str": "abc", "float": 1.5}),
     x=Arg((0.0, 1.0)))
_SQUARE = lambda x: x * x  # noqa: E731
case("grading.checks.check_function", grading.check_function,
     ("answer_wrong", {"student_fn": lambda x: x + 1.0}, Fails("expected")),
     ("answer_not_callable", {"student_fn": 3.0}, Fails("must be a function")),
     ("answer_nan", {"student_fn": lambda x: NAN}, Fails("expected")),
     ("answer_none", {"student_fn": lambda x: None}, Fails("return")),
     ("names_wrong_count", {"names": ("a", "b")}, Raises("names")),
     student_fn=Arg(lambda x: x * x), reference_fn=fn(_SQUARE), inputs=Arg([(2.0,)], {"none": None, "number": 3.0}),
     rtol=nonneg(1e-6), atol=nonneg(1e-8))
case("grading.checks.check_value", grading.check_value,
     ("answer_wrong", {"value": 2.0}, Fails("expected")),
     ("answer_str", {"value": "abc"}, Fails("must be a number")),
     ("answer_nan", {"value": NAN}, Fails("expected")),
     ("answer_wrong_shape", {"value": [1.0, 1.0]}, Fails("shape")),
     value=Arg(1.0), expected=Arg(1.0, {"nan": NAN, "str": "abc", "none": None}), rtol=nonneg(1e-6),
     atol=nonneg(1e-8))
case("grading.behaviour.check_tracking", grading.check_tracking, *_STUDENT_LOG,
     ("off_track", {"bound": 1e-9, "reference": np.zeros_like(LOG.q)}, Fails("tracking error")),
     ("after_end", {"after": 10.0}, Raises("after")),
     log=Arg(LOG), reference=Arg(LOG.q, {"wrong_shape": np.zeros((3, 3)), "str": "abc"}),
     bound=scalar(1e-6, 0.0, strict=False, array=False), after=real(0.0))
case("grading.behaviour.check_limits", grading.check_limits, *_STUDENT_LOG,
     ("beyond", {"high": 0.0}, Fails("above the limit")),
     ("low_above_high", {"low": 1e4, "high": -1e4}, Raises("low")),
     log=Arg(LOG), low=Arg(-1e4, {"nan": NAN, "str": "abc", "wrong_size": [0.0] * 3}),
     high=Arg(1e4, {"nan": NAN, "str": "abc"}), field=Arg("tau", {"unknown": "nonsense", "number": 3.0}),
     tol=nonneg(1e-9))
case("grading.inputs.random_spd", grading.random_spd,
     rng=Arg(_RNG, {"str": "abc", "none": None}), n=Arg(2, {"zero": 0, "str": "abc", "float": 1.5}),
     eig_range=Arg((0.5, 5.0), {"zero_low": (0.0, 1.0), "inverted": (2.0, 1.0), "nan": (NAN, 1.0), "str": "abc"}))
case("grading.checks.check_threshold", grading.check_threshold,
     ("too_large", {"value": 3.0}, Fails("too large")),
     ("answer_nan", {"value": NAN}, Fails("positive finite")),
     ("answer_str", {"value": "abc"}, Fails("one number")),
     value=Arg(2.0), holds=fn(lambda x: x < 2.0), margin=nonneg(0.02, none=False))
case("grading.checks.check_constraint_rows", grading.check_constraint_rows,
     ("rows_wrong", {"b": -np.full(4, 3.0)}, Fails("accept")),
     ("answer_str", {"C": "abc"}, Fails("arrays of numbers")),
     ("answer_wrong_shape", {"b": np.zeros(3)}, Fails("m entries")),
     C=Arg(np.hstack([np.eye(2), -np.eye(2)])), b=Arg(-np.ones(4)), points=Arg([np.array([0.0, 1.5]), np.zeros(2)]),
     inside=fn(lambda x: bool(np.all(np.abs(x) < 1.0))))

#: bad-input gaps of tsidedu/grading.py (owned by another engineer right now): reported, to be
#: fixed there; test_known_gaps_are_still_open turns red the day one is fixed -- then delete it here.
_NOT_NAMED = "numpy/Python error that does not name the argument"
_WRONG_VERDICT = "a bad teacher-side value gives a misleading AssertionError (or a pass) instead of ValueError"
KNOWN_GAPS = {
}


# ------------------------------------------------------------------ the tests
def _valid(qual, overrides=None):
    c = CASES[qual]
    kwargs = {k: a.valid.copy() if isinstance(a.valid, np.ndarray) else a.valid for k, a in c.args.items()}
    return kwargs | (overrides or {})


def _gap(test_id):
    return next((key for key in KNOWN_GAPS if test_id == key or test_id.startswith(f"{key}-")), None)


def _rows():
    """(test id, qualified name, overrides, expectation) of every bad variant."""
    for qual, c in CASES.items():
        rows = [(f"{p}-{label}", {p: value}, Raises(p))
                for p, a in c.args.items() for label, value in a.bad.items()]
        for label, overrides, expect in rows + c.extra:
            yield f"{qual}-{label}", qual, overrides, expect


BAD = [pytest.param(qual, overrides, expect, id=test_id)
       for test_id, qual, overrides, expect in _rows() if not _gap(test_id)]
GAPS = [row for row in _rows() if _gap(row[0])]


def test_every_public_callable_is_in_the_table():
    """A new public function, class or method without bad-input cases fails here."""
    api = public_api()
    missing = sorted(q for q, obj in api.items()
                     if q not in CASES and q not in EXEMPT and q not in UNCHECKED and not _takes_no_input(obj))
    assert not missing, f"public callables without bad-input cases in tests/test_bad_input.py: {missing}"
    stale = sorted((set(CASES) | set(EXEMPT) | set(UNCHECKED)) - set(api))
    assert not stale, f"rows for names that are not public (renamed or removed?): {stale}"


def test_every_row_has_bad_variants():
    empty = sorted(q for q, c in CASES.items() if not c.no_bad and not c.extra
                   and not any(a.bad for a in c.args.values()))
    assert not empty, f"rows without any bad variant: {empty}"


@pytest.mark.parametrize("qual", sorted(UNCHECKED))
def test_hot_paths_say_they_are_unchecked(qual):
    obj = public_api()[qual]
    owner = public_api()[qual.rsplit(".", 1)[0]]
    doc = (inspect.getdoc(obj) or "") + (inspect.getdoc(owner) or "")
    assert re.search(r"not\W*check|unchecked|no (argument|input) checks", doc, re.I), \
        f"{qual} skips the input checks: its docstring must say so (checked counterpart: {UNCHECKED[qual]})"


@pytest.mark.parametrize("qual", sorted(q for q, c in CASES.items() if not c.skip_valid))
def test_valid_call(qual):
    """The row's valid arguments work, so each bad variant fails because of its one change."""
    CASES[qual].call(**_valid(qual))


@pytest.mark.parametrize("qual, overrides, expect", BAD)
def test_bad_input(qual, overrides, expect):
    expect.check(lambda: CASES[qual].call(**_valid(qual, overrides)))


def test_known_gaps_are_still_open():
    """Each KNOWN_GAPS row still misses its expectation (one test rather than a wall of xfails);
    when the owner fixes one, this fails: delete its entry so the row joins test_bad_input."""
    fixed = []
    for test_id, qual, overrides, expect in GAPS:
        try:
            expect.check(lambda: CASES[qual].call(**_valid(qual, overrides)))  # noqa: B023 (called at once)
        except (Exception, pytest.fail.Exception):
            continue
        fixed.append(test_id)
    assert not fixed, f"fixed gaps: remove them from KNOWN_GAPS: {fixed}"
    unused = sorted(set(KNOWN_GAPS) - {_gap(row[0]) for row in GAPS})
    assert not unused, f"KNOWN_GAPS entries that match no row: {unused}"


# ------------------------------------------------------------------ pinocchio never aborts
_PIN_SCRIPT = textwrap.dedent("""
    import numpy as np
    from tsidedu.robots import PinRobot
    from tsidedu.qp import IDQPController, TSIDController
    from tsidedu.control import ComputedTorqueController

    arm = PinRobot.ur5()
    ok = np.zeros(6)
    wrong = [np.zeros(5), np.zeros(7), np.zeros(0), np.zeros((6, 1)), [0.0] * 6 + [1.0]]
    calls = {"M": "q", "C": "qv", "g": "q", "h": "qv", "inverse_dynamics": "qva", "forward_dynamics": "qva",
             "energy": "qv", "pose": "q", "fk": "q", "jacobian": "q", "dJv": "qv"}
    count = 0
    for name, params in calls.items():
        for bad in wrong:
            for p in params:
                args = [bad if x == p else ok for x in params]
                try:
                    getattr(arm, name)(*args)
                except ValueError as exc:
                    assert p in str(exc), (name, p, str(exc))
                    count += 1
                else:
                    raise AssertionError(f"{name} accepted {p} of shape {np.shape(bad)}")
    # the hot paths hand arrays to pinocchio unchecked: a wrong size must raise, not abort
    id_ctrl, tsid_ctrl = IDQPController(arm, tau_max=arm.tau_max), TSIDController(arm, tau_max=arm.tau_max)
    ct = ComputedTorqueController(arm, 100.0, 20.0)
    for bad in wrong[:3]:
        for call in (lambda: arm.rnea(bad, ok, ok), lambda: arm.aba(ok, bad, ok),
                     lambda: id_ctrl(bad, ok, ok), lambda: id_ctrl(ok, bad, ok), lambda: tsid_ctrl(bad, ok, ok[:3]),
                     lambda: ct(bad, ok, ok, ok, ok)):
            try:
                call()
            except (ValueError, TypeError):
                count += 1
            else:
                raise AssertionError("a wrong-size array reached a result")
    print("survived", count)
""")


@pytest.mark.slow
def test_pinrobot_wrong_sizes_never_abort_the_interpreter():
    """A pinocchio size assertion could abort the process: run the wrong sizes in a child."""
    out = subprocess.run([sys.executable, "-c", _PIN_SCRIPT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"exit code {out.returncode}\n{out.stdout}\n{out.stderr[-3000:]}"
    assert "survived" in out.stdout


def test_substituted_names_what_it_expects():
    """The judges' substitution of reused answers (not in grading's cell API, so not in the table)."""
    from tsidedu.grading.checks import substituted

    def answer(x):
        return x

    for bad, what in (({"helper": 3.0}, "substitute must map helper names"), ("helper", "substitute must map"),
                      ({"not a name": abs}, "substitute must map")):
        with pytest.raises(ValueError, match=what):
            substituted(answer, bad)
    with pytest.raises(ValueError, match="calls must map each substituted helper name to a list"):
        substituted(answer, {"helper": abs}, {"helper": None})
    with pytest.raises(ValueError, match="a function defined in the notebook"), substituted(3.0, {"helper": abs}):
        pass
