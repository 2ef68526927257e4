"""Lyapunov functions: energy along simulations, skew symmetry, PD rest point (Module 7; Mathiassen, Motion control)."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tsidedu.control import pd, pd_gravity
from tsidedu.lyapunov import check_skew_symmetry, pd_equilibrium, pd_lyapunov, pendulum_energy, vdot_along
from tsidedu.sim import simulate

Q0, QREF = np.array([-0.2, 0.9]), np.array([0.3, 0.4])
KP, KD = np.array([3000.0, 1000.0]), np.array([600.0, 150.0])


@pytest.mark.parametrize("c, Kp", [(0.0, 0.0), (0.7, 0.0), (0.7, 5.0)])
def test_pendulum_energy_rate(c, Kp):
    """Module 7 single link: along theta'' = -(g/l) sin theta - c theta' - Kp theta / (m l^2),
    V' = -m l^2 c omega^2 (0 without damping: V is conserved), checked on a scipy solution."""
    m, l, g = 1.5, 0.8, 9.81

    def f(t, x):
        return [x[1], -(g / l) * np.sin(x[0]) - c * x[1] - Kp * x[0] / (m * l**2)]

    sol = solve_ivp(f, (0.0, 3.0), [1.0, 0.5], rtol=1e-11, atol=1e-12, dense_output=True)
    t = np.linspace(0.0, 3.0, 3001)
    theta, omega = sol.sol(t)
    V = pendulum_energy(theta, omega, m, l, g, Kp)
    Vdot = np.gradient(V, t)
    expected = -m * l**2 * c * omega**2
    np.testing.assert_allclose(Vdot[1:-1], expected[1:-1], atol=1e-4 * max(1.0, np.abs(expected).max()))
    assert V.min() >= 0.0


def pd_gravity_log(robot, dt=1e-3, method="euler"):
    return simulate(robot, lambda t, q, v: pd_gravity(robot.g(q), q, v, QREF, np.zeros(2), KP, KD),
                    Q0, np.zeros(2), T=2.0, dt=dt, method=method)


def test_v_decreases_along_pd_gravity(arm2r):
    """Mathiassen, Motion control, eqs. 8.51-8.52: V = 1/2 v^T M v + 1/2 e^T Kp e has V' = -v^T Kd v <= 0.
    Numerically V' <= 1e-3 max|V'| (measured: never above 0) and equals -v^T Kd v up to the
    zero-order hold, an O(dt) effect (4.2 % of max|V'| at dt = 1 ms, halving with dt)."""
    mismatch = []
    for dt in (1e-3, 5e-4):
        log = pd_gravity_log(arm2r, dt)
        V, Vdot = vdot_along(log, lambda q, v: pd_lyapunov(arm2r, q, v, QREF, KP))
        assert V[0] == pytest.approx(0.5 * (Q0 - QREF) @ (KP * (Q0 - QREF)))
        assert Vdot.max() <= 1e-3 * np.abs(Vdot).max()
        assert V[-1] < 1e-6 * V[0]
        predicted = -np.einsum("ij,j,ij->i", log.v, KD, log.v)
        mismatch.append(np.abs(Vdot - predicted)[1:-1].max() / np.abs(predicted).max())
    assert mismatch[0] < 0.06
    assert mismatch[1] / mismatch[0] == pytest.approx(0.5, abs=0.1)


def test_pd_without_gravity_rests_at_pd_equilibrium(arm2r):
    """PD without gravity compensation converges to Kp (q_ref - q) = g(q), not to q_ref; the
    energy-based V (with U(q)) still decreases, V' = -v^T Kd v (RK4 plant)."""
    log = simulate(arm2r, lambda t, q, v: pd(q, v, QREF, np.zeros(2), KP, KD), Q0, np.zeros(2), T=3.0,
                   method="rk4")
    q_eq = pd_equilibrium(arm2r, QREF, KP)
    np.testing.assert_allclose(log.q[-1], q_eq, atol=1e-5)            # measured 2e-7 rad
    assert np.abs(log.q[-1] - QREF).min() > 0.05                       # steady-state error 0.107, 0.084 rad
    V, Vdot = vdot_along(log, lambda q, v: pd_lyapunov(arm2r, q, v, QREF, KP, gravity=True))
    assert Vdot.max() <= 1e-3 * np.abs(Vdot).max()
    predicted = -np.einsum("ij,j,ij->i", log.v, KD, log.v)
    assert np.abs(Vdot - predicted)[1:-1].max() < 0.03 * np.abs(predicted).max()


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_pd_equilibrium_balances_gravity(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    n = robot.nq
    q_ref = rng.uniform(-1.0, 1.0, n)
    errors = []
    for scale in (1.0, 10.0):
        Kp = scale * (np.full(n, 2000.0) if n == 2 else np.array([500.0, 2000.0, 1000.0, 200.0, 200.0, 50.0]))
        q = pd_equilibrium(robot, q_ref, Kp)
        np.testing.assert_allclose(Kp * (q_ref - q), robot.g(q), atol=1e-8 * np.abs(robot.g(q)).max())
        errors.append(np.abs(q - q_ref).max())
    assert errors[1] / errors[0] == pytest.approx(0.1, rel=0.1)      # error ~ Kp^-1 g for stiff gains


@pytest.mark.parametrize("robot_name", ["arm2r", "pin2r", "ur5"])
def test_skew_symmetry_of_mdot_minus_2c(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, robot.nq), rng.uniform(-2, 2, robot.nv)
        assert check_skew_symmetry(robot, q, v) < 1e-7              # measured 1e-8 (2R), 1e-9 (UR5)


def test_skew_symmetry_fails_for_a_non_christoffel_c(arm2r, rng):
    """C' = [[-2 b s2 v2, -b s2 v2], [b s2 v1, 0]] gives the same C v (a valid equation of motion)
    and v^T N v = 0, but N = Mdot - 2C' is not skew."""
    def C_alt(q, v):
        bs2 = arm2r.beta * np.sin(q[1])
        return np.array([[-2 * bs2 * v[1], -bs2 * v[1]], [bs2 * v[0], 0.0]])

    q, v = np.array([0.3, 0.5]), np.array([1.0, -2.0])
    np.testing.assert_allclose(C_alt(q, v) @ v, arm2r.C(q, v) @ v, atol=1e-12)
    Mdot = (arm2r.M(q + 1e-6 * v) - arm2r.M(q - 1e-6 * v)) / 2e-6
    assert abs(v @ (Mdot - 2 * C_alt(q, v)) @ v) < 1e-6
    assert check_skew_symmetry(arm2r, q, v, C=C_alt) > 10.0        # measured 37.4


def test_bad_input(arm2r):
    with pytest.raises(ValueError, match="m must be > 0"):
        pendulum_energy(0.1, 0.0, m=0.0, l=1.0)
    with pytest.raises(ValueError, match="theta and omega must be finite"):
        pendulum_energy(np.nan, 0.0, m=1.0, l=1.0)
    with pytest.raises(ValueError, match="Kp must be positive definite"):
        pd_lyapunov(arm2r, Q0, Q0, QREF, Kp=[1.0, -1.0])
    with pytest.raises(ValueError, match="q must have 2"):
        pd_lyapunov(arm2r, [0.0], Q0, QREF, Kp=1.0)
    with pytest.raises(ValueError, match="V must be callable"):
        vdot_along(pd_gravity_log(arm2r), 3.0)
    with pytest.raises(ValueError, match="eps must be > 0"):
        check_skew_symmetry(arm2r, Q0, Q0, eps=0.0)
    with pytest.raises(ValueError, match="C must be callable"):
        check_skew_symmetry(arm2r, Q0, Q0, C=np.eye(2))
    with pytest.raises(ValueError, match="q_ref must be finite"):
        pd_equilibrium(arm2r, [np.nan, 0.0], 100.0)
