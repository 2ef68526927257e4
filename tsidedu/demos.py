"""Live lecture demos: ``tsidedu demo NAME`` (``make demo``, ``DEMO=name make demo``).

A demo simulates its controllers, shows the arm in meshcat (prints the URL when a
server runs, opens a browser when there is a display), plays the motion at real
speed, prints the key numbers (peak joint and tip errors, peak torques), writes the
meshcat recording as a self-contained HTML page and the plots as a PNG under
``out/`` in the projector style (1920 x 1080 px, text >= 24 px: :func:`tsidedu.viz.use_style`)
and exits. It completes the same way on a machine with no display, or when
viewers are off (``TSIDEDU_HEADLESS=1``): then nothing starts and only the files are written.

Demos (``DEMOS``, names in ``NAMES``, the default ``DEFAULT``):

* ``2r-computed-torque`` -- the fast case of the 2R simulation study (Module 7).
* ``ur5-circle`` -- the UR5 tracking a Cartesian circle, IK + computed torque.
* ``ur5-torque-limits`` -- a fast UR5 move beyond its torque limits: clipping vs the ID QP.
"""
from __future__ import annotations

import os
import sys
import webbrowser
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import viz
from .control import ComputedTorqueController, pd, pd_gravity, reference_policy
from .robots import PinRobot, Planar2R
from .sim import simulate
from .trajectory import CircleArc, joint_reference, quintic, via_points

__all__ = ["DEMOS", "NAMES", "DEFAULT", "Demo", "DemoResult", "demo", "run"]


@dataclass
class Demo:
    """A registered demo: ``build()`` returns the :class:`Scenario` to simulate and show."""

    name: str
    summary: str
    build: object


@dataclass
class Scenario:
    """What a demo shows: robot, joint and tip references, logs per controller."""

    robot: object
    q_ref: object                    # t -> (q, qd, qdd)
    p_ref: object                    # t -> (p, pd, pdd), tip
    logs: dict                       # label -> SimLog; the first one is played
    tau_max: object = None
    targets: list = field(default_factory=list)   # positions or 4x4 poses shown as frames


@dataclass
class DemoResult:
    """The outcome of :func:`demo`: logs, key numbers per controller, files written, the viewer
    and the (closed) figure of the plots."""

    name: str
    logs: dict
    numbers: dict
    files: dict
    viewer: object
    figure: object

    @property
    def url(self):
        return self.viewer.url


DEMOS = {}
#: the demo ``tsidedu demo`` (and ``make demo``) runs without a name
DEFAULT = "2r-computed-torque"


def _register(name):
    def add(build):
        DEMOS[name] = Demo(name, build.__doc__.strip().splitlines()[0], build)
        return build
    return add


# ---------------------------------------------------------------- references
def _gains(wn, zeta):
    """Kp = wn^2, Kd = 2 zeta wn (Module 7: gains from the natural frequency and damping)."""
    wn = np.asarray(wn, dtype=float)
    return wn**2, 2.0 * zeta * wn


def _pd_policy(Kp, Kd, ref, g=None):
    """PD (``g=None``) or PD + gravity compensation on a joint reference."""
    if g is None:
        law = lambda q, v, qr, vr, ar: pd(q, v, qr, vr, Kp, Kd)   # noqa: E731
    else:
        law = lambda q, v, qr, vr, ar: pd_gravity(g(q), q, v, qr, vr, Kp, Kd)   # noqa: E731
    return reference_policy(law, ref)


# ---------------------------------------------------------------- the demos
@_register("2r-computed-torque")
def _two_link():
    """2R of the Module 7 simulation study, fast case: computed torque vs PD (and with a 10 % / 5 % model error).

    Tip from (0, 0.55) to (0, 1.45) m and back in 2 s (Cartesian cubics), payload
    2.5 kg, omega = (85, 75) rad/s, zeta = 2, Kp = omega^2, Kd = 2 zeta omega; the
    joint reference by inverse kinematics (``robot.ik``).
    """
    robot = Planar2R(payload=2.5)
    low, high = [0.0, 0.55], [0.0, 1.45]
    path = via_points([0.0, 1.0, 2.0], [low, high, low], velocities=np.zeros((3, 2)))
    T, dt = 2.0, 1e-3
    ref = joint_reference(robot, path, np.arange(int(round(T / dt)) + 1) * dt)
    Kp, Kd = _gains([85.0, 75.0], 2.0)
    q0, v0 = ref.q[0], ref.qd[0]
    laws = {"computed torque": ComputedTorqueController(robot, Kp, Kd).policy(ref),
            "computed torque, 10 % mass / 5 % CoM error":
                ComputedTorqueController(robot.perturbed(), Kp, Kd).policy(ref),
            "PD": _pd_policy(Kp, Kd, ref)}
    logs = {label: simulate(robot, law, q0, v0, T, dt) for label, law in laws.items()}
    return Scenario(robot, ref, path, logs, targets=[low, high])


@_register("ur5-circle")
def _ur5_circle():
    """UR5 tracking a 15 cm circle in 3 s: IK + computed torque vs decentralised PD + gravity.

    Horizontal circle through the start point, constant tool orientation; the joint
    reference by Newton IK on the 6-D pose. Computed torque: omega = 30 rad/s, zeta = 1
    on every joint; PD + gravity: the same per joint with the inertia M_ii(q0) of the
    start (Mathiassen, Motion control: centralized control), Kp_i = M_ii omega^2, Kd_i = 2 zeta omega M_ii.
    """
    robot = PinRobot.ur5()
    q_start = np.array([0.0, -1.2, 1.5, -1.9, -np.pi / 2, 0.0])
    start = robot.pose(q_start)
    radius, T, dt = 0.15, 3.0, 1e-3
    centre = start[:3, 3] - [radius, 0.0, 0.0]
    path = CircleArc(quintic(0.0, 2 * np.pi, T), centre, radius, np.eye(3))
    ref = joint_reference(robot, path, np.arange(int(round(T / dt)) + 1) * dt, q_guess=q_start,
                          rotation=start[:3, :3])
    Kp, Kd = _gains(np.full(6, 30.0), 1.0)
    inertia = np.diag(robot.M(q_start))
    laws = {"computed torque": ComputedTorqueController(robot, Kp, Kd).policy(ref),
            "PD + gravity": _pd_policy(inertia * Kp, inertia * Kd, ref, g=robot.g)}
    logs = {label: simulate(robot, law, ref.q[0], ref.qd[0], T, dt) for label, law in laws.items()}
    centre_frame = start.copy()
    centre_frame[:3, 3] = centre
    return Scenario(robot, ref, path, logs, targets=[start, centre_frame])


@_register("ur5-torque-limits")
def _ur5_torque_limits():
    """UR5 with a 5 kg payload, fast move beyond its torque limits: ID QP vs clipped computed torque.

    Pan, shoulder and elbow move (0.8, -0.8, 0.4) rad in 0.5 s (quintic, within the
    3.15 rad/s velocity limits), the arm stretched out with its rated 5 kg payload:
    computed torque asks for up to 1.5 times the URDF's 150 N m. Clipping each joint's
    torque distorts the acceleration; the inverse-dynamics QP with the torque limits
    (Del Prete, Joint-Space Control, eqs. (7)-(10)) applies the feasible acceleration closest to the desired one.
    omega = 30 rad/s, zeta = 1.
    """
    from .qp import IDQPController

    robot = PinRobot.ur5().with_payload(5.0)
    q0 = np.array([0.0, -0.2, 0.2, -np.pi / 2, -np.pi / 2, 0.0])
    qf = q0 + [0.8, -0.8, 0.4, 0.0, 0.0, 0.0]
    T_move, T, dt = 0.5, 1.2, 1e-3
    ref = quintic(q0, qf, T_move)
    Kp, Kd = _gains(np.full(6, 30.0), 1.0)
    limits = robot.tau_max
    ct = ComputedTorqueController(robot, Kp, Kd).policy(ref)
    qp = IDQPController(robot, tau_min=-limits, tau_max=limits).policy(ref, Kp, Kd, dt=dt)
    zero = np.zeros(6)
    logs = {"ID QP, torque limits": simulate(robot, qp, q0, zero, T, dt),
            "computed torque, clipped": simulate(robot, ct, q0, zero, T, dt, tau_limits="robot"),
            "computed torque, no limits": simulate(robot, ct, q0, zero, T, dt)}
    return Scenario(robot, ref, _TipPath(robot, ref), logs, tau_max=limits,
                    targets=[robot.pose(q0), robot.pose(qf)])


class _TipPath:
    """Tip position of a joint reference, ``path(t) -> (p, None, None)`` (for plots and lines)."""

    def __init__(self, robot, ref):
        self.robot, self.ref = robot, ref

    def __call__(self, t):
        q = np.asarray(self.ref(np.atleast_1d(t))[0])
        return np.array([self.robot.fk(qk) for qk in q]), None, None


# ---------------------------------------------------------------- running
def _numbers(robot, log, q_ref, p_ref):
    """Peak joint error [rad], peak tip error [m], peak |tau| per joint [N m]."""
    q_r = np.asarray(q_ref(log.t)[0]).reshape(log.q.shape)
    p = np.array([robot.fk(q) for q in log.q])
    p_r = np.asarray(p_ref(log.t)[0]).reshape(p.shape)
    return {"max_joint_error": float(np.abs(log.q - q_r).max()),
            "max_tip_error": float(np.linalg.norm(p - p_r, axis=1).max()),
            "max_torque": np.abs(log.tau).max(axis=0)}


#: the registered demo names, in the order they are listed
NAMES = tuple(DEMOS)


def _has_display():
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _show(name, summary, scenario, out):
    """Viewer: every controller side by side (the first drives the arm, the others ghost arms),
    the reference and each tip path, the targets, a title and a caption; the camera fits what moves."""
    robot = scenario.robot
    v = viz.viewer(robot)
    if v.live:       # get_server printed the URL
        print("  (the live view lasts while the demo runs; the HTML recording below stays)")
        if _has_display() and webbrowser.open(v.url, new=2):
            v.wait_for_browser(timeout=20.0)      # the page receives the whole recording on connection
    labels = list(scenario.logs)
    v.set_title(f"tsidedu demo {name}", f"{summary} -- compared: " + "; ".join(labels) + ".")
    p_ref = np.asarray(scenario.p_ref(scenario.logs[labels[0]].t)[0])
    v.show_path(p_ref, "reference")
    for k, target in enumerate(scenario.targets):
        v.show_frame(target, f"target{k}")
    v.play(scenario.logs)
    return v, v.save_html(out / f"{name}.html")


def _report(name, summary, numbers, tau_max):
    print(f"{name}: {summary}")
    print(f"  {'controller':44s} {'max |e_q| [rad]':>16s} {'max |e_p| [mm]':>15s}  max |tau| per joint [N m]")
    for label, n in numbers.items():
        torques = ", ".join(f"{x:.0f}" for x in n["max_torque"])
        print(f"  {label:44s} {n['max_joint_error']:16.3g} {1e3 * n['max_tip_error']:15.3g}  [{torques}]")
    if tau_max is not None:
        print(f"  {'torque limits':44s} {'':16s} {'':15s}  [{', '.join(f'{x:.0f}' for x in tau_max)}]")


def demo(name=DEFAULT, out="build"):
    """Run demo ``name`` (see :data:`DEMOS`) and write ``out/NAME.html`` and ``out/NAME.png``.

    Returns a :class:`DemoResult`. An unknown name raises ``ValueError`` listing the demos.

    >>> sorted(DEMOS)
    ['2r-computed-torque', 'ur5-circle', 'ur5-torque-limits']
    """
    if name not in DEMOS:
        raise ValueError(f"unknown demo {name!r}; expected one of {sorted(DEMOS)}")
    import matplotlib.pyplot as plt

    entry = DEMOS[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenario = entry.build()
    viewer, html = _show(name, entry.summary, scenario, out)
    numbers = {label: _numbers(scenario.robot, log, scenario.q_ref, scenario.p_ref)
               for label, log in scenario.logs.items()}
    _report(name, entry.summary, numbers, scenario.tau_max)
    with viz.use_style("projector"):
        fig = viz.plot_tracking(scenario.logs, scenario.q_ref, scenario.p_ref, scenario.robot,
                                scenario.tau_max, title=entry.summary)
    png = out / f"{name}.png"
    fig.savefig(png)
    plt.close(fig)
    print(f"  wrote {html} (open it in a browser: the 3-D replay, offline)\n  wrote {png} (the plots)")
    return DemoResult(name, scenario.logs, numbers, {"html": html, "png": png}, viewer, fig)


def run(name=DEFAULT, out="build"):
    """``tsidedu demo NAME --out DIR``: :func:`demo`, exit status 0."""
    demo(name, out)
    return 0
