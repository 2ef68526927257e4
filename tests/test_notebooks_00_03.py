"""Lectures 00-03: one vocabulary and one error sign, and hidden tests that are fair and strong.

The hidden part of a test cell is run in this process, many times with fixed seeds, on the
solution's answer (it must always pass: a correct answer never loses points to a draw) and on
plausible wrong answers (each must fail in at least 99 % of gradings). The notebook's setup
cell and answer cells are executed once per lecture to give the test cells what the kernel
would hold (``motor``, ``np``, the answers).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import nbformat
import numpy as np
import pytest

import tsidedu.grading

REPO = Path(__file__).resolve().parents[1]
LECTURES = ("00_trajectories", "01_dc_motor", "02_second_order", "03_lyapunov")
BEGIN = "### BEGIN HIDDEN TESTS"


def notebook(lecture):
    return nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)


def grade_id(cell):
    return cell.metadata.get("nbgrader", {}).get("grade_id")


def python(source):
    """A cell's code without IPython magics."""
    return "\n".join(line for line in source.splitlines() if not line.lstrip().startswith("%"))


# ---------------------------------------------------------------- one vocabulary, one sign
# the one place a deck's name may appear: the note that maps it to ours
DECK_NOTE = re.compile(r"(?i)the deck's \$K_v\$ is our \$K_d\$|(the slide's|its design is) \$K_v = 2\\sqrt\{K_p\}\$")
KV = re.compile(r"\bKv|K_v\b|K_\{v")
OTHER_SIGN = [re.compile(p) for p in (
    r"\be\s*=\s*q\s*-\s*q(_ref|\^r|\^\{r\}|_d)\b",                  # e = q - q_ref (Del Prete's sign)
    r"\be\s*=\s*x\s*-\s*x(_ref|\^r|_d)\b",
    r"K_?p\w*\s*(@|\*)?\s*\(\s*q\s*-\s*q(_ref|\^r)\s*\)",            # Kp (q - q_ref): the spring of the other sign
    r"-\s*K_pe\b",                                                 # tau = ... - Kp e
)]


@pytest.mark.parametrize("lecture", LECTURES)
def test_no_kv_and_one_error_sign(lecture):
    found = []
    for i, cell in enumerate(notebook(lecture).cells):
        text = DECK_NOTE.sub("", cell.source)
        found += [(i, m.group()) for m in KV.finditer(text)]
        found += [(i, m.group()) for pattern in OTHER_SIGN for m in pattern.finditer(text)]
    assert found == [], f"{lecture}: Kv or the other error sign in cells {found[:8]}"


def test_the_scan_finds_what_it_looks_for():
    samples = ["Kp_pd, Kv_pd = gains", r"$K_v = 2\sqrt{K_p}$ here", r"$K_{v_i}\dot\theta_i$", "e = q - q_ref",
               r"$\tau = g - K_pe - K_dv$", "arm.g(q) - Kp_arm @ (q - q_ref)"]
    assert all(KV.search(s) or any(p.search(s) for p in OTHER_SIGN) for s in samples)
    assert not KV.search(DECK_NOTE.sub("", r"(the deck's $K_v$ is our $K_d$) Kd = 2"))


# ---------------------------------------------------------------- test cells leave the lecture's names alone
def _top_level_names(tree, ctx):
    """Names a cell's own scope loads or stores (comprehensions, lambdas and functions have their own scope)."""
    found, todo = set(), list(ast.iter_child_nodes(tree))
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef, ast.ListComp,
                             ast.SetComp, ast.DictComp, ast.GeneratorExp)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and ctx is ast.Store:
                found.add(node.name)
            continue
        if isinstance(node, ast.Name) and isinstance(node.ctx, ctx):
            found.add(node.id)
        todo.extend(ast.iter_child_nodes(node))
    return found


@pytest.mark.parametrize("lecture", LECTURES)
def test_a_visible_test_assigns_no_name_a_later_teaching_cell_reads(lecture):
    # the visible part runs in the student's kernel: a loop variable named q_ref would change the worked examples
    cells = [c for c in notebook(lecture).cells if c.cell_type == "code"]
    clashes = []
    for i, cell in enumerate(cells):
        nbg = cell.metadata.get("nbgrader", {})
        if not nbg.get("grade"):
            continue
        stored = _top_level_names(ast.parse(python(cell.source).split(BEGIN)[0]), ast.Store)
        for later in cells[i + 1:]:
            if later.metadata.get("nbgrader", {}).get("grade") or later.metadata.get("nbgrader", {}).get("solution"):
                continue
            tree = ast.parse(python(later.source))
            needed = _top_level_names(tree, ast.Load) - _top_level_names(tree, ast.Store)
            clashes += [(nbg["grade_id"], name) for name in stored & needed]
    assert clashes == [], f"{lecture}: test cells assign names later teaching cells read: {sorted(set(clashes))}"


# ---------------------------------------------------------------- running hidden tests in-process
_KERNELS = {}


def kernel(lecture):
    """The globals a kernel holds after the setup cell and every answer cell of the solution."""
    if lecture not in _KERNELS:
        nb = notebook(lecture)
        ns = {"__name__": "__main__", "display": lambda *a, **k: None}
        setup = next(c for c in nb.cells if c.cell_type == "code")
        with np.printoptions():                  # the setup cell's print options stay in this kernel's cells
            exec(compile(python(setup.source), f"{lecture}:setup", "exec"), ns)
            for cell in nb.cells:
                if cell.metadata.get("nbgrader", {}).get("solution"):
                    exec(compile(python(cell.source), f"{lecture}:{grade_id(cell)}", "exec"), ns)
        _KERNELS[lecture] = ns
    return _KERNELS[lecture]


def hidden_verdict(lecture, test_id, answers, seed, monkeypatch):
    """None if the hidden part of ``test_id`` passes with ``answers`` ({name: function}), else the first message line.

    The visible part runs first with the solution (it defines the cell's helpers); the hidden part's
    ``random_state()`` draws from ``seed``."""
    source = next(c.source for c in notebook(lecture).cells if grade_id(c) == test_id)
    visible, hidden = source.split(BEGIN)
    ns = dict(kernel(lecture))
    exec(compile(visible, f"{test_id}:visible", "exec"), ns)
    ns.update(answers)
    seeded = lambda s=None: np.random.default_rng(seed if s is None else s)     # noqa: E731
    monkeypatch.setattr(tsidedu.grading, "random_state", seeded)
    ns["random_state"] = seeded
    try:
        exec(compile(hidden, f"{test_id}:hidden", "exec"), ns)
    except AssertionError as exc:
        return str(exc).splitlines()[0] if str(exc) else "AssertionError"
    return None


def scores_zero_share(lecture, test_id, answers, seeds, monkeypatch):
    return np.mean([hidden_verdict(lecture, test_id, answers, seed, monkeypatch) is not None for seed in seeds])


# wrong answers that must score 0 in >= 99 % of gradings, and the seeds of the gradings
def friction_in_the_denominator(J, F, K, n, Kp, Kd, Tl):
    return -n * Tl / (K * Kp + F)


def first_order_robustness(K0, x, y):
    return (x / y - 1.0) / K0


def time_constant_only(J, F, K, tau_max, Td, max_drop, Omega_d, V_max):
    Kp = (J / tau_max - F) / K                 # the load specification forgotten
    return None if Kp * abs(Omega_d) > V_max else Kp


def never_none(J, F, K, tau_max, Td, max_drop, Omega_d, V_max):
    return max(J / tau_max - F, abs(Td) / max_drop - F) / K      # the supply forgotten


def set_point_vdot(robot, q, v, q_ref, v_ref, Kp, Kd):
    return float(-v @ Kd @ v)


def spring_only_vdot(robot, q, v, q_ref, v_ref, Kp, Kd):
    return float(-v @ Kd @ v + (q_ref - q) @ Kp @ v_ref)


def upright_level(m, l, g, Kp):
    return 2.0 * m * g * l                     # section 2's level without the spring


def load_only_rho(M, v, f_max, d_max):
    return float(np.sqrt(len(v)) * d_max / np.linalg.eigvalsh(M)[0])        # the friction forgotten


def identity_p_layer(Kp, Kd, rho, dt):
    return rho * (1.0 / Kp + 1.0) / (2.0 * Kd) / (2.0 / dt - Kd)            # section 8's P = I, not diag(Kp, 1)


WRONG = [
    ("02_second_order", "so_pd_load_error_test", {"pd_load_error": friction_in_the_denominator}, range(100)),
    ("01_dc_motor", "dc_kp_for_robustness_test", {"kp_for_robustness": first_order_robustness}, range(100)),
    ("01_dc_motor", "dc_speed_loop_gain_test", {"speed_loop_gain": time_constant_only}, range(100)),
    ("01_dc_motor", "dc_speed_loop_gain_test", {"speed_loop_gain": never_none}, range(100)),
    ("03_lyapunov", "ly_attraction_level_test", {"attraction_level": upright_level}, range(100)),
    ("03_lyapunov", "ly_thinnest_layer_test", {"thinnest_layer": identity_p_layer}, range(100)),
]
WRONG_SLOW = [
    ("03_lyapunov", "ly_pd_vdot_test", {"pd_vdot": set_point_vdot}, range(3)),
    ("03_lyapunov", "ly_pd_vdot_test", {"pd_vdot": spring_only_vdot}, range(3)),
    ("03_lyapunov", "ly_robust_rho_test", {"robust_rho": load_only_rho}, range(3)),
]


@pytest.mark.parametrize("lecture, test_id, answers, seeds", WRONG,
                         ids=[f"{t}-{next(iter(a.values())).__name__}" for _, t, a, _ in WRONG])
def test_a_plausible_wrong_answer_scores_zero_in_99_percent_of_gradings(lecture, test_id, answers, seeds,
                                                                        monkeypatch):
    assert scores_zero_share(lecture, test_id, answers, seeds, monkeypatch) >= 0.99


@pytest.mark.slow
@pytest.mark.parametrize("lecture, test_id, answers, seeds", WRONG_SLOW,
                         ids=[f"{t}-{next(iter(a.values())).__name__}" for _, t, a, _ in WRONG_SLOW])
def test_a_wrong_vdot_fails_every_simulated_draw(lecture, test_id, answers, seeds, monkeypatch):
    assert scores_zero_share(lecture, test_id, answers, seeds, monkeypatch) == 1.0


# the solution never loses points to a draw
FAIR = [
    ("02_second_order", "so_pd_load_error_test", range(100)),
    ("01_dc_motor", "dc_kp_for_robustness_test", range(100)),
    ("03_lyapunov", "ly_attraction_level_test", range(100)),
    ("03_lyapunov", "ly_thinnest_layer_test", range(100)),
    ("00_trajectories", "tr_quintic_duration_test", range(50)),
    ("01_dc_motor", "dc_best_gear_ratio_test", range(30)),
    ("01_dc_motor", "dc_kp_for_damping_test", range(30)),
    ("01_dc_motor", "dc_euler_step_limit_test", range(30)),
    ("02_second_order", "so_critical_ki_test", range(20)),
    ("02_second_order", "so_count_voltage_jump_test", range(10)),
]
FAIR_SLOW = [
    ("03_lyapunov", "ly_critical_kp_test", range(3)),
    ("03_lyapunov", "ly_pd_vdot_test", range(4)),
    ("03_lyapunov", "ly_kp_for_rest_error_test", range(4)),
    ("03_lyapunov", "ly_robust_rho_test", range(3)),
    ("02_second_order", "so_pd_design_test", range(10)),
    ("01_dc_motor", "dc_speed_loop_gain_test", range(10)),
]


@pytest.mark.parametrize("lecture, test_id, seeds", FAIR, ids=[t for _, t, _ in FAIR])
def test_the_solution_passes_every_hidden_draw(lecture, test_id, seeds, monkeypatch):
    failures = {s: v for s in seeds if (v := hidden_verdict(lecture, test_id, {}, s, monkeypatch)) is not None}
    assert failures == {}


@pytest.mark.slow
@pytest.mark.parametrize("lecture, test_id, seeds", FAIR_SLOW, ids=[t for _, t, _ in FAIR_SLOW])
def test_the_solution_passes_every_hidden_draw_of_a_simulated_design(lecture, test_id, seeds, monkeypatch):
    failures = {s: v for s in seeds if (v := hidden_verdict(lecture, test_id, {}, s, monkeypatch)) is not None}
    assert failures == {}


# ---------------------------------------------------------------- design exercises get >= 3 hidden draws
DESIGNS = {
    "00_trajectories": ("tr_quintic_duration", "tr_c2_via_velocity", "tr_line_duration", "tr_slerp_peak_speed"),
    "01_dc_motor": ("dc_best_gear_ratio", "dc_kp_for_robustness", "dc_speed_error", "dc_speed_loop_gain",
                    "dc_pd_position_gains", "dc_euler_step_limit", "dc_kp_for_damping"),
    "02_second_order": ("so_pd_design", "so_pd_load_error", "so_critical_ki", "so_modified_set_point"),
    "03_lyapunov": ("ly_kp_for_rest_error", "ly_critical_kp", "ly_pd_vdot", "ly_attraction_level", "ly_robust_rho",
                    "ly_thinnest_layer"),
}
ANSWER_NAME = re.compile(r"^def (\w+)\(", re.M)


@pytest.mark.slow
@pytest.mark.parametrize("lecture, exercise", [(lec, ex) for lec, exs in DESIGNS.items() for ex in exs])
def test_every_design_exercise_has_at_least_3_hidden_draws(lecture, exercise, monkeypatch):
    nb = notebook(lecture)
    name = ANSWER_NAME.search(next(c.source for c in nb.cells if grade_id(c) == exercise)).group(1)
    ns, calls = kernel(lecture), []
    # the counting stand-in lives in the kernel's globals, where the grader's substitution of reused answers looks
    ns.update(_calls=calls, _solution=ns[name])
    exec("def _counted(*args, **kwargs):\n    _calls.append(args)\n    return _solution(*args, **kwargs)", ns)
    assert hidden_verdict(lecture, f"{exercise}_test", {name: ns["_counted"]}, 0, monkeypatch) is None
    assert len(calls) >= 3, f"{exercise}: the hidden part calls {name} {len(calls)} times"
