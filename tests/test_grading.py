"""tsidedu.grading: the helpers behind the notebooks' test cells."""
from types import SimpleNamespace

import nbformat
import numpy as np
import pytest

from tsidedu import grading
from tsidedu.control import computed_torque, pd
from tsidedu.grading import (
    check_function,
    check_limits,
    check_tracking,
    check_value,
    random_inputs,
    random_state,
)
from tsidedu.grading.display import error_lines
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate


def reflected_inertia(Jm, Jl, n):
    """J = Jm + Jl / n^2 (Module 7, gear reduction), written independently of the package."""
    return Jm + Jl / n**2


def gravity_2r(q):
    return Planar2R().g(q)


def student_gravity(q):
    """The 2R gravity torque in closed form (an answer written without the package)."""
    arm = SimpleNamespace(m1=12.456, m2=12.456, r1=0.773, r2=0.583, l1=1.0, g=9.81)
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return arm.g * np.array([(arm.m1 * arm.r1 + arm.m2 * arm.l1) * c1 + arm.m2 * arm.r2 * c12,
                             arm.m2 * arm.r2 * c12])


def test_random_state_fixed_seed_repeats_and_fresh_differs():
    assert random_state(7).uniform() == random_state(7).uniform()
    assert random_state().uniform() != random_state().uniform()


def test_random_inputs_ranges_shapes_and_callables():
    cases = random_inputs(random_state(3), 50, Jm=(1e-4, 1e-3), q=(-1.0, 1.0, 2),
                          n=lambda rng: int(rng.integers(5, 10)))
    assert len(cases) == 50 and list(cases[0]) == ["Jm", "q", "n"]
    assert all(1e-4 <= c["Jm"] <= 1e-3 and c["q"].shape == (2,) and 5 <= c["n"] < 10 for c in cases)
    assert all(np.all(abs(c["q"]) <= 1.0) for c in cases)


def test_check_function_passes_on_equal_functions_and_random_inputs():
    cases = random_inputs(random_state(), 20, Jm=(1e-5, 1e-3), Jl=(0.1, 2.0), n=(5.0, 200.0))
    check_function(lambda Jm, Jl, n: Jm + Jl * n**-2, reflected_inertia, cases, units="kg·m²")


def test_check_function_message_names_the_entry_value_and_inputs():
    wrong = lambda q: student_gravity(q) * [1.0, 1.1]
    with pytest.raises(AssertionError) as info:
        check_function(wrong, gravity_2r, [(np.array([0.3, -0.2]),)], names=("q",),
                       units="N·m", label="torque on joint {}")
    expected = gravity_2r(np.array([0.3, -0.2]))[1]
    assert str(info.value) == (f"torque on joint 2 is {1.1 * expected:.4g} N·m, expected "
                               f"{expected:.4g} N·m at q=[0.3, -0.2]")


def test_check_function_dict_inputs_name_the_arguments():
    with pytest.raises(AssertionError, match=r"^J is 0\.5 kg·m², expected 0\.0004 kg·m² at Jm=0\.0002, Jl=0\.5, n=50$"):
        check_function(lambda Jm, Jl, n: Jl, reflected_inertia, [dict(Jm=2e-4, Jl=0.5, n=50)],
                       units="kg·m²", label="J")


def test_check_function_tolerances():
    check_function(lambda x: x * (1 + 1e-7), lambda x: x, [(3.0,)])
    with pytest.raises(AssertionError):
        check_function(lambda x: x * (1 + 1e-5), lambda x: x, [(3.0,)])
    check_function(lambda x: x * (1 + 1e-5), lambda x: x, [(3.0,)], rtol=1e-4)
    check_function(lambda x: x + 1e-3, lambda x: x, [(0.0,)], atol=1e-2)


def test_check_function_unindexed_label_for_arrays_and_matrix_placeholders():
    M = lambda q: np.array([[3.0, 1.0], [1.0, 1.0]]) + q[0]
    wrong = lambda q: np.array([[3.0, 2.0], [1.0, 1.0]]) + q[0]
    with pytest.raises(AssertionError, match=r"^M\[0, 1\] is"):
        check_function(wrong, M, [(np.zeros(2),)], names=("q",), label="M")
    with pytest.raises(AssertionError, match=r"^M_12 is"):
        check_function(wrong, M, [(np.zeros(2),)], names=("q",), label="M_{}{}")


def test_check_function_student_errors_become_readable_failures():
    def stub(q):
        raise NotImplementedError()

    with pytest.raises(NotImplementedError, match="^`stub` is not implemented yet$"):
        check_function(stub, gravity_2r, [(np.zeros(2),)])

    def forgot_return(q):
        student_gravity(q)

    with pytest.raises(AssertionError, match=r"forgot_return returned None at x1=\[0, 0\]: did you forget"):
        check_function(forgot_return, gravity_2r, [(np.zeros(2),)])
    with pytest.raises(AssertionError, match=r"<lambda> raised ZeroDivisionError: float division by zero at x1=0"):
        check_function(lambda x: 1 / x, lambda x: x, [(0.0,)])
    with pytest.raises(AssertionError, match=r"has shape \(3,\), expected shape \(2,\) at"):
        check_function(lambda q: np.zeros(3), gravity_2r, [(np.zeros(2),)])
    with pytest.raises(AssertionError, match="must be a number or an array of numbers, got str"):
        check_function(lambda x: "1.0 kg", lambda x: 1.0, [(0.0,)])
    with pytest.raises(AssertionError, match=r"^result is nan, expected 1"):
        check_function(lambda x: float("nan"), lambda x: 1.0, [(0.0,)])


def test_check_function_silences_warnings_of_a_correct_answer(recwarn):
    def noisy(x):
        import warnings
        warnings.warn("ill-conditioned", RuntimeWarning, stacklevel=2)
        return 2 * x

    check_function(noisy, lambda x: 2 * x, [(1.0,)])
    assert len(recwarn) == 0          # nbgrader scores a test cell that prints to stderr 0


def test_check_function_rejects_the_reference_itself():
    with pytest.raises(AssertionError, match="the reference function itself"):
        check_function(gravity_2r, gravity_2r, [(np.zeros(2),)])


def test_check_function_gives_each_side_its_own_copy_of_the_inputs():
    def vandal(q):
        q[:] = 0.0          # modifies its input in place
        return student_gravity(q)

    # the reference runs first on its own copy: the vandalised input cannot make them agree
    with pytest.raises(AssertionError):
        check_function(vandal, gravity_2r, [(np.array([0.4, 0.9]),)])
    inputs = [(np.array([0.4, 0.9]),)]
    with pytest.raises(AssertionError):
        check_function(vandal, gravity_2r, inputs)
    assert inputs[0][0].tolist() == [0.4, 0.9]
    def list_vandal(q):
        q[0] = q[1] = 0.0
        return student_gravity(np.array(q))

    cases = [([0.4, 0.9],)]                                   # lists are copied too
    with pytest.raises(AssertionError, match=r"^result\[0\] is .* at x1=\[0\.4, 0\.9\]$"):
        check_function(list_vandal, lambda q: gravity_2r(np.array(q)), cases)
    assert cases[0][0] == [0.4, 0.9]


def test_check_function_tuple_results_with_per_item_labels_and_units():
    ref = lambda t: (t**2, 2 * t)
    check_function(lambda t: (t * t, t + t), ref, [(1.5,)])
    with pytest.raises(AssertionError, match=r"^velocity is 1\.5 rad/s, expected 3 rad/s at t=1\.5$"):
        check_function(lambda t: (t * t, t), ref, [(1.5,)], names=("t",),
                       label=("position", "velocity"), units=("rad", "rad/s"))
    check_function(lambda t: [t * t, 2 * t], ref, [(1.5,)])            # any sequence of 2 will do
    check_function(lambda t: np.array([t * t, 2 * t]), ref, [(1.5,)])
    with pytest.raises(AssertionError, match="expected a tuple of 2 results"):
        check_function(lambda t: t, ref, [(1.5,)])


def test_check_value():
    check_value(np.array([1.0, 2.0]), [1.0, 2.0 + 1e-9])
    with pytest.raises(AssertionError, match=r"^overshoot\[1\] is 0\.2, expected 0\.25 \(tolerance 2\.6e-07\)$"):
        check_value([0.1, 0.2], [0.1, 0.25], label="overshoot")


def _run(policy, T=1.0):
    arm = Planar2R(payload=2.5)
    q_ref = lambda t: np.array([0.5 * np.sin(t), 0.3 * np.cos(t)])
    return arm, q_ref, simulate(arm, lambda t, q, v: policy(arm, t, q, v), q_ref(0.0), [0.5, 0.0], T)


def _reference(t):
    t = np.asarray(t, dtype=float)
    q = np.stack([0.5 * np.sin(t), 0.3 * np.cos(t)], axis=-1)
    v = np.stack([0.5 * np.cos(t), -0.3 * np.sin(t)], axis=-1)
    a = np.stack([-0.5 * np.sin(t), -0.3 * np.cos(t)], axis=-1)
    return q, v, a


def _computed_torque(arm, t, q, v):
    q_r, v_r, a_r = _reference(t)
    return computed_torque(arm.M(q), arm.h(q, v), q, v, q_r, v_r, a_r, Kp=400.0, Kd=40.0)


def _pd_only(arm, t, q, v):
    q_r, v_r, _ = _reference(t)
    return pd(q, v, q_r, v_r, Kp=400.0, Kd=40.0)


def test_check_tracking_accepts_computed_torque_and_rejects_pd_without_gravity():
    _, _, log = _run(_computed_torque)
    check_tracking(log, _reference, bound=1e-3)                   # trajectory-style reference
    check_tracking(log, lambda t: _reference(t)[0], bound=[1e-3, 1e-3])
    check_tracking(log, _reference(log.t)[0], bound=1e-3)         # array reference
    _, _, log = _run(_pd_only)
    # PD without gravity compensation sags: the static error g/Kp is well above 1 cm
    with pytest.raises(AssertionError, match=r"^tracking error on joint 1 reaches \d\.\d+ rad at t="):
        check_tracking(log, _reference, bound=0.01, after=0.5)


def test_check_limits_on_a_saturated_simulation():
    arm, _, log = _run(_computed_torque, T=0.3)
    peak = np.abs(log.tau).max(axis=0)
    check_limits(log, -peak, peak)
    check_limits(log, None, peak)
    with pytest.raises(AssertionError,
                       match=r"^torque on joint \d is -?\d+(\.\d+)? N·m at t=\d.*(above|below) the limit"):
        check_limits(log, -0.5 * peak, 0.5 * peak)
    check_limits(log, -arm.v_max if np.isfinite(arm.v_max).all() else None, None, field="v")
    with pytest.raises(AssertionError,
                       match=r"^velocity of joint 1 is 0\.5 rad/s at t=0 s, above the limit 0\.1 rad/s$"):
        check_limits(log, None, [0.1, 10.0], field="v", units="rad/s", label="velocity of joint {}")


def test_grading_exports_the_documented_api():
    assert set(grading.__all__) == {"random_state", "random_inputs", "random_spd", "check_function",
                                    "check_value", "check_threshold", "check_constraint_rows", "check_tracking",
                                    "check_limits"}
    assert all(callable(getattr(grading, name)) for name in grading.__all__)


def test_an_unimplemented_exercise_is_one_line_without_a_chained_traceback():
    def stub(q):
        raise NotImplementedError()

    with pytest.raises(NotImplementedError) as info:
        check_function(stub, gravity_2r, [(np.zeros(2),)])
    assert str(info.value) == "`stub` is not implemented yet"
    assert info.value.__cause__ is None and info.value.__suppress_context__

    def withheld(q):                          # a NotImplementedError with a message keeps it, and says where
        raise NotImplementedError("gravity_2r is not available while grading: write it yourself")

    with pytest.raises(NotImplementedError, match=r"^withheld raised NotImplementedError: gravity_2r is not "
                                                  r"available while grading: write it yourself at x1=\[0, 0\]$"):
        check_function(withheld, gravity_2r, [(np.zeros(2),)])


STUB_CELL = "def speed_gain(Kp):\n    # YOUR CODE HERE\n    raise NotImplementedError()\n"


def _lab_error(source, namespace, number):
    """display.error_lines of ``source`` run as cell ``number`` of an ipykernel (one folder per kernel)."""
    try:
        exec(compile(source, f"/tmp/ipykernel_1/{number}.py", "exec"), namespace)   # noqa: S102
    except Exception as exc:                                                     # noqa: BLE001
        return error_lines(type(exc), exc, exc.__traceback__.tb_next)          # from the cell down, as in IPython
    raise AssertionError(f"cell {number} passed")


def test_an_unfinished_exercise_fails_the_same_way_called_directly_or_by_a_check(tmp_path, monkeypatch):
    """The stub's own error (a test cell that calls it) and a check's report of it: one type, one line,
    with the exercise's number from the notebook's heading above the stub."""
    cells = [nbformat.v4.new_markdown_cell("### Exercise 3 (1 point) — the speed gain"),
             nbformat.v4.new_code_cell(STUB_CELL)]
    nbformat.write(nbformat.v4.new_notebook(cells=cells), tmp_path / "01_dc_motor.ipynb")
    monkeypatch.chdir(tmp_path)
    namespace = {"check_function": check_function}
    exec(compile(STUB_CELL, "/tmp/ipykernel_1/1.py", "exec"), namespace)          # noqa: S102
    direct = _lab_error("gain = speed_gain(2.0)\nassert gain > 0\n", namespace, 2)
    checked = _lab_error("check_function(speed_gain, lambda Kp: 2 * Kp, [(2.0,)])\n", namespace, 3)
    assert direct == checked == ["NotImplementedError: `speed_gain` is not implemented yet (exercise 3)",
                                 "(in the test cell, line 1)"]


# --- random_spd, threshold and constraint-row checks, no-cascade substitution ---------------

def test_random_spd_is_symmetric_with_eigenvalues_in_range():
    rng = random_state(4)
    for n in (1, 2, 6):
        M = grading.random_spd(rng, n, eig_range=(0.5, 3.0))
        eig = np.linalg.eigvalsh(M)
        assert M.shape == (n, n) and np.array_equal(M, M.T)
        assert eig.min() >= 0.5 - 1e-12 and eig.max() <= 3.0 + 1e-12
        np.linalg.cholesky(M)                      # independent test of positive definiteness
    with pytest.raises(ValueError, match="eig_range"):
        grading.random_spd(rng, 2, eig_range=(0.0, 1.0))
    with pytest.raises(ValueError, match="n must be a positive integer"):
        grading.random_spd(rng, 0)


def test_check_threshold_on_the_critical_gain_of_a_third_order_loop():
    # s^3 + 2 s^2 + 2 s + Ki is stable iff Ki < 4 (Routh: a1 a2 > a0 a3)
    stable = lambda Ki: bool(np.all(np.roots([1.0, 2.0, 2.0, Ki]).real < 0))
    grading.check_threshold(4.0, stable, label="Ki*", below="stable", above="unstable")
    with pytest.raises(AssertionError, match=r"^Ki\* 3\.5 is too small: at 1\.02 x 3\.5 = 3\.57 it is not unstable"):
        grading.check_threshold(3.5, stable, label="Ki*", below="stable", above="unstable")
    with pytest.raises(AssertionError, match="must be a positive finite number"):
        grading.check_threshold(float("nan"), stable)


def test_check_constraint_rows_accepts_exactly_the_torque_box():
    M, h = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([1.0, -0.5])
    lo, hi = np.array([-2.0, -1.0]), np.array([2.0, 1.0])
    inside = lambda x: bool(np.all((M @ x + h >= lo) & (M @ x + h <= hi)))
    points = random_state(2).uniform(-4.0, 4.0, (300, 2))
    right = np.hstack([M.T, -M.T]), np.concatenate([lo - h, h - hi])
    grading.check_constraint_rows(*right, points, inside)
    sign_error = np.hstack([M.T, -M.T]), np.concatenate([lo + h, h - hi])
    with pytest.raises(AssertionError, match=r"^constraints C\^T x >= b (accept|reject) x = \["):
        grading.check_constraint_rows(*sign_error, points, inside)


def jacobian_2r(q, l1=1.0, l2=1.0):
    """The planar 2R tip Jacobian in closed form (Module 7, the 2R kinematics)."""
    s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def test_jacobian_2r_closed_form_matches_the_package():
    q = np.array([0.3, 1.2])
    assert np.allclose(jacobian_2r(q), Planar2R().jacobian(q))


def test_substitute_grades_an_answer_without_the_cascade_of_a_wrong_helper(capsys):
    namespace = {"np": np}
    exec("def jacobian(q):\n    return np.eye(2) * 2.0\n\n"           # a wrong earlier answer
         "def tip_velocity(q, v):\n    return jacobian(q) @ v\n", namespace)
    reference_J = jacobian_2r
    reference = lambda q, v: jacobian_2r(q) @ v
    cases = [(np.array([0.3, 1.2]), np.array([1.0, -0.5]))]
    with pytest.raises(AssertionError, match="xdot"):
        check_function(namespace["tip_velocity"], reference, cases, names=("q", "v"), label="xdot")
    check_function(namespace["tip_velocity"], reference, cases, names=("q", "v"), label="xdot",
                   substitute={"jacobian": reference_J})
    assert "tip_velocity is right with the reference jacobian; your jacobian is wrong" in capsys.readouterr().out
    assert namespace["jacobian"] is not reference_J and namespace["jacobian"].__name__ == "jacobian"  # restored


def test_substitute_grades_an_answer_whose_helper_is_still_a_stub(capsys):
    namespace = {"np": np}
    exec("def jacobian(q):\n    raise NotImplementedError()\n\n"
         "def tip_velocity(q, v):\n    return jacobian(q) @ v\n", namespace)
    cases = [(np.array([0.3, 1.2]), np.array([1.0, -0.5]))]
    check_function(namespace["tip_velocity"], lambda q, v: jacobian_2r(q) @ v, cases, names=("q", "v"),
                   substitute={"jacobian": jacobian_2r})
    assert capsys.readouterr().out == ("note: tip_velocity is right with the reference jacobian; "
                                       "`jacobian` is not implemented yet\n")


def test_substitute_says_the_error_is_in_the_answer_itself():
    namespace = {"np": np}
    exec("def jacobian(q):\n    return np.eye(2)\n\n"
         "def tip_velocity(q, v):\n    return -jacobian(q) @ v\n", namespace)
    with pytest.raises(AssertionError) as info:
        check_function(namespace["tip_velocity"], lambda q, v: jacobian_2r(q) @ v,
                       [(np.array([0.3, 1.2]), np.array([1.0, -0.5]))], names=("q", "v"), label="xdot",
                       substitute={"jacobian": jacobian_2r})
    message = str(info.value)
    assert message.startswith("xdot[0] is ")
    assert "with the reference jacobian in place of yours, so the error is in tip_velocity itself" in message
    assert "your jacobian is wrong: jacobian[0, 0] is 1" in message
