"""Lectures 04-07: the hidden tests are strong enough and keep the text's promises, nothing leaks.

The judges the test cells call live in ``tsidedu.grading.exercises.lNN_*`` (visible, shipped) and
``tsidedu.instructor.hidden.lNN_*`` (hidden only); these tests call them directly, with answers
written here: the coupling-blind feasibility answer, designs that pass the visible case only, the
worked example's controller, and the designs the text says must pass.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import nbformat
import numpy as np
import pytest

from tsidedu.control import ComputedTorqueController
from tsidedu.grading.exercises import l04_computed_torque as l04
from tsidedu.grading.exercises import l05_operational_space as l05
from tsidedu.instructor.hidden import l04_computed_torque as h04
from tsidedu.instructor.hidden import l07_qp_limits as h07
from tsidedu.robots import PinRobot, Planar2R

REPO = Path(__file__).resolve().parents[1]
LECTURES = ("04_computed_torque", "05_operational_space", "06_hybrid_force_position", "07_qp_limits")


def limited_joint(q_max):
    return int(np.flatnonzero(np.isfinite(q_max))[0])


def allowed(q, v, q_max, dt):
    j = limited_joint(q_max)
    return 2.0 * (q_max[j] - q[j] - dt * v[j]) / dt**2


def joint_alone(M, h, q, v, q_max, tau_min, tau_max, dt):
    """Coupling-blind: the limited joint brakes as if it were alone with inertia M_jj."""
    j = limited_joint(q_max)
    return (tau_min[j] - h[j]) / M[j, j] <= allowed(q, v, q_max, dt)


def others_hold(M, h, q, v, q_max, tau_min, tau_max, dt):
    """Coupling-blind: the joint's own torque through (M^-1)_jj, the other joints holding (tau_k = h_k)."""
    j = limited_joint(q_max)
    return np.linalg.inv(M)[j, j] * (tau_min[j] - h[j]) <= allowed(q, v, q_max, dt)


def every_torque(M, h, q, v, q_max, tau_min, tau_max, dt):
    """The coupled answer: each torque at the end of its box that brakes the limited joint most."""
    row = np.linalg.solve(M.T, np.eye(len(h))[limited_joint(q_max)])
    return np.minimum(row * (tau_min - h), row * (tau_max - h)).sum() <= allowed(q, v, q_max, dt)


@pytest.mark.slow
def test_the_coupling_blind_feasibility_answers_score_zero_in_99_percent_of_gradings():
    robots = (Planar2R(), PinRobot.ur5())
    gradings, full = 200, {joint_alone: 0, others_hold: 0, every_torque: 0}
    for seed in range(gradings):
        cases = h07.naive_feasibility_cases(np.random.default_rng(seed), robots)
        truth = [h07.boundary_margin(*case) <= 0.0 for case in cases]        # by an LP over the torques
        for answer in full:
            full[answer] += all(bool(answer(*case)) == t for case, t in zip(cases, truth))
    assert full[every_torque] == gradings
    assert full[joint_alone] <= 0.01 * gradings and full[others_hold] <= 0.01 * gradings, full


def test_the_feasibility_cases_agree_with_id_qp():
    from tsidedu.grading.exercises.l07_qp_limits import reference_feasible
    cases = h07.naive_feasibility_cases(np.random.default_rng(7), (Planar2R(), PinRobot.ur5()))
    assert len(cases) == 26
    assert [reference_feasible(*case) for case in cases] == [float(h07.boundary_margin(*c) <= 0.0) for c in cases]
    assert 0 < sum(reference_feasible(*case) for case in cases) < len(cases)


def test_a_wrong_ranking_fails_without_the_measured_order():
    with pytest.raises(AssertionError) as failure:
        h04.check_ranking(["PD", "PD + gravity", "feedforward", "computed torque"], 1.0, 1.0, l04.RANKING_NAMES,
                          "with the exact model")
    message = str(failure.value)
    assert "mrad" not in message and "'computed torque', 'feedforward'" not in message, message
    h04.check_ranking(["computed torque", "PD + gravity", "feedforward"], 0.9, 0.95, l04.RANKING_NAMES[1:], "")


@pytest.mark.slow
def test_gains_tuned_on_the_visible_case_fail_a_hidden_corner_the_solution_passes():
    l04.check_gain_design(38.0, 1.0, 1.1, 1.05, [0.01, -0.01])                # the visible case passes
    with pytest.raises(AssertionError, match="torque"):
        l04.check_gain_design(38.0, 1.0, 1.1, 1.05, [0.02, -0.02])            # its hidden corner does not
    for scales, offset in (((1.1, 1.05), [0.02, -0.02]), ((0.9, 0.95), [-0.02, 0.02])):
        l04.check_gain_design(31.0, 1.0, *scales, offset)                      # the notebook's design


def ramped_gains(model, reference):
    """Computed torque with wn growing from 20 to 200 rad/s over 0.25 s (a design the text invites)."""
    def policy(t, q, v):
        wn = 20.0 + 180.0 * min(t / 0.25, 1.0)
        q_ref, v_ref, a_ref = reference(t)
        return model.inverse_dynamics(q, v, a_ref + 2.0 * wn * (v_ref - v) + wn**2 * (q_ref - q))
    return policy


@pytest.mark.slow
def test_the_worked_example_controller_no_longer_passes_the_tracking_design():
    nominal, heavy = Planar2R(payload=2.5), Planar2R(m1=13.7, m2=13.7, r1=0.812, r2=0.612, payload=2.5)
    args = (nominal, heavy, [0.0, 0.55], [0.0, 1.45], 2.0, [0.01, -0.01])
    study = lambda model, ref: ComputedTorqueController(model, np.array([85.0, 75.0]) ** 2,
                                                       4.0 * np.array([85.0, 75.0])).policy(ref)
    with pytest.raises(AssertionError, match="torque"):
        l04.check_tracking_policy(study, *args)
    l04.check_tracking_policy(ramped_gains, *args)


@pytest.mark.slow
def test_a_damping_bisected_on_the_visible_case_fails_a_hidden_one_the_solution_passes():
    l05.check_damping(0.2, 0.3)                                               # visible: passes
    with pytest.raises(AssertionError, match="tip error"):
        l05.check_damping(0.2, 0.4, wn=15.0)                                  # softer hidden gains: fails
    for y0, wn in ((0.4, 15.0), (0.2, 25.0)):
        l05.check_damping(0.15, y0, wn=wn)                                    # the notebook's design


def posture_law(tau0):
    """Khatib's law for the task plus N^T tau0(M, h, q, v, q_posture) (any posture task)."""
    def law(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, q, v, q_posture):
        Minv_Jt = np.linalg.solve(M, J.T)
        Lam = np.linalg.inv(J @ Minv_Jt)
        J_bar = Minv_Jt @ Lam
        F = Lam @ (xddot_ref + Kd @ (xdot_ref - xdot) + Kp @ (x_ref - x) - dJv) + J_bar.T @ h
        return J.T @ F + (np.eye(len(q)) - J_bar @ J).T @ tau0(M, h, q, v, q_posture)
    return law


@pytest.mark.slow
def test_a_torque_level_posture_task_passes_as_the_text_promises_and_none_fails():
    torque_pd = posture_law(lambda M, h, q, v, q_p: 300.0 * (q_p - q) - 30.0 * v + h)
    for payload, x0, wn in ((0.0, 0.5, 15.0), (2.5, 0.5, 25.0)):             # the hidden range's corners
        l05.check_posture(torque_pd, payload, x0, wn)
    with pytest.raises(AssertionError):
        l05.check_posture(posture_law(lambda M, h, q, v, q_p: np.zeros(2)), 2.5, 0.4, 20.0)


def released(lecture):
    return nbformat.read(REPO / "lectures" / lecture / f"{lecture}.ipynb", as_version=4)


def test_the_release_of_07_does_not_give_the_gear_current_factors():
    text = "\n".join(cell.source for cell in released("07_qp_limits").cells)
    assert "0.1 and 0.4" not in text and "[0.1, 0.4]" not in text and "n / Kt" not in text


@pytest.mark.parametrize("lecture", LECTURES)
def test_visible_test_cells_call_judges_and_define_none(lecture):
    test_cells = [cell for cell in released(lecture).cells
                  if cell.metadata.get("nbgrader", {}).get("grade") and not cell.metadata.nbgrader.get("solution")]
    assert test_cells and all("raises-exception" in cell.metadata.get("tags", []) for cell in test_cells)
    for cell in test_cells:
        tree = ast.parse(cell.source)
        defined = [node.name for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.ClassDef))]
        handlers = [node for node in ast.walk(tree) if isinstance(node, ast.ExceptHandler)]
        assert defined == [] and handlers == [], (cell.metadata.nbgrader["grade_id"], defined)


@pytest.mark.parametrize("lecture", LECTURES)
def test_the_shipped_judges_do_not_import_the_instructor_side(lecture):
    module = REPO / "tsidedu" / "grading" / "exercises" / f"l{lecture}.py"
    imports = [node for node in ast.walk(ast.parse(module.read_text())) if isinstance(node, ast.ImportFrom)]
    assert imports and not any(node.module.startswith("tsidedu.instructor") for node in imports)


# one vocabulary, one error sign (docs/conventions.md): the deck's names and signs appear only in the notes
# that map them to ours -- "the deck's $K_v$ is our $K_d$" and a parenthesis that says what Del Prete writes
DECK_NOTES = re.compile(r"the deck's \$K_v\$ is our \$K_d\$|\([^()]*Del Prete's slides? writes?[^()]*\)")
KV = re.compile(r"\bKv\b|K_v\b|K_\{v")
OTHER_SIGN = [re.compile(p) for p in (
    r"\be\s*=\s*q\s*-\s*q(_ref|\^r|\^\{r\}|_d)\b", r"\be\s*=\s*x\s*-\s*x(_ref|\^r|_d)\b",
    r"K_?p\w*\s*(@|\*)?\s*\(\s*[qx]\s*-\s*[qx](_ref|\^r|_r)\s*\)", r"-\s*K_pe\b", r"-\s*K_d\\dot e\b")]


@pytest.mark.parametrize("lecture", LECTURES)
def test_one_error_sign_and_kd_in_text_and_code(lecture):
    nb = nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)
    found = []
    for i, cell in enumerate(nb.cells):
        text = DECK_NOTES.sub("", cell.source)
        found += [(i, m.group()) for pattern in (KV, *OTHER_SIGN) for m in pattern.finditer(text)]
    assert found == [], found


def test_the_sign_scan_finds_what_it_looks_for():
    samples = ["Kp, Kv = gains", r"$K_v = 2\xi\omega$", "e = q - q_ref", r"$\tau = -K_d\dot e - K_pe$",
               "a_des = a_r - Kd6 * (v - v_r) - Kp6 * (q - q_r)",
               r"a_x = xddot_ref - Kd @ (xdot - xdot_ref) - Kp @ (x - x_ref)"]
    assert all(any(p.search(s) for p in (KV, *OTHER_SIGN)) for s in samples)
    assert not any(p.search(DECK_NOTES.sub("", r"(Del Prete's slides write $e = q - q^r$, the same law)"))
                   for p in OTHER_SIGN)


# ---------------------------------------------------------------- 06: anti-windup and peg-in-hole stages 2-4
def clamped_pi(sensor, m, K_e, f_d, Kpf, Kdf, Kif, f_max, dt, anti_windup="clamp"):
    """(F1) with integral action: "clamp" (the integral's force within the headroom f_max - f_d, frozen while
    saturated), "naive" (charged every step), "back" (back-calculation only), "none" (no integral)."""
    from tsidedu.control import force_control
    limit, state = (f_max - f_d) * K_e / (m * Kif), {"e_int": 0.0}

    def policy(t, q, v):
        f_e = sensor(q)
        if anti_windup == "none":
            return force_control(f_e, f_d, v, m, K_e, Kpf, Kdf)
        f = force_control(f_e, f_d, v, m, K_e, Kpf, Kdf, Kif=Kif, e_int=[state["e_int"]])
        e_f = f_d - f_e[0]
        if anti_windup == "naive":
            state["e_int"] += dt * e_f
        elif anti_windup == "back":
            excess = np.clip(f[0], -f_max, f_max) - f[0]
            state["e_int"] += dt * (e_f + excess * K_e / (m * Kif) * np.sqrt(Kpf + K_e / m))
        elif not (abs(f[0]) >= f_max and np.sign(f[0]) == np.sign(e_f)):
            state["e_int"] = float(np.clip(state["e_int"] + dt * e_f, -limit, limit))
        return f
    return policy


def antiwindup_draws(seed):
    """The hidden test's three draws (its cell's ranges)."""
    rng = np.random.default_rng(seed)
    return [dict(m=rng.uniform(5.0, 15.0), K_e=rng.uniform(5e3, 2e4), f_d=rng.uniform(30.0, 60.0),
                 gap=rng.uniform(0.01, 0.03), f_dist=rng.uniform(5.0, 15.0)) for _ in range(3)]


def passes(check, *args, **kwargs):
    try:
        check(*args, **kwargs)
    except AssertionError:
        return False
    return True


@pytest.mark.slow
def test_the_naive_integrator_winds_up_on_every_hidden_draw_a_clamped_one_passes():
    from functools import partial

    from tsidedu.grading.exercises.l06_hybrid_force_position import check_antiwindup
    check_antiwindup(clamped_pi, 10.0, 1e4, 50.0, 0.02, 10.0)                  # the visible case
    draws = [d for seed in range(6) for d in antiwindup_draws(seed)]
    assert all(passes(check_antiwindup, clamped_pi, **d) for d in draws)
    for baseline in ("naive", "back", "none"):                                 # windup, saturation only, no integral
        answer = partial(clamped_pi, anti_windup=baseline)
        assert not passes(check_antiwindup, answer, 10.0, 1e4, 50.0, 0.02, 10.0), baseline
        assert not any(passes(check_antiwindup, answer, **d) for d in draws), baseline


def slide_to_nominal(robot, sensor, F_c, y_hole):
    """Stage 2 only: press with F_c and slide to the nominal y_hole (a position loop in y), never switching."""
    from tsidedu.control import hybrid_force_position
    from tsidedu.trajectory import line
    start = {}

    def policy(t, q, v):
        J = robot.jacobian(q)
        x = robot.fk(q)
        start.setdefault("x", x.copy())
        x_r, xd_r, xdd_r = line(start["x"], [start["x"][0], y_hole], 1.0, law="quintic")(t)
        return hybrid_force_position(robot.M(q), robot.h(q, v), J, robot.dJv(q, v), x, J @ v, x_r, xd_r, xdd_r,
                                     sensor(q, v), np.array([F_c, 0.0]), [0, 1], 400.0, 40.0, 100.0, 83.0, 1e4)
    return policy


@pytest.mark.slow
def test_sliding_to_the_nominal_hole_fails_a_hidden_run_of_every_grading():
    """The slot beyond y_hole (hidden run 0) is never found by a slide to y_hole; the solution finds it."""
    from tsidedu.grading.exercises.l06_hybrid_force_position import check_insert
    from tsidedu.instructor.hidden.l06_hybrid_force_position import insert_case
    nb = nbformat.read(REPO / "solutions" / "06_hybrid_force_position" / "06_hybrid_force_position.ipynb",
                       as_version=4)
    answer = next(c.source for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == "hf_insert_policy")
    namespace = {}
    exec("import numpy as np\nfrom tsidedu.control import hybrid_force_position\n"
         "from tsidedu.trajectory import line\n" + answer, namespace)
    assert not passes(check_insert, slide_to_nominal, 1.2, 0.05, 0.004, -0.015, 0.02, 10.0)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        cases = [insert_case(rng, k) for k in range(3)]
        assert not passes(check_insert, slide_to_nominal, *cases[0]), cases[0]
        assert all(passes(check_insert, namespace["insert_policy"], *case) for case in cases), cases
