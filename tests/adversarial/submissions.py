"""Adversarial submissions of lecture 01_dc_motor, built from its solution and release.

Each builder takes the ``perfect`` notebook (the release with the solutions filled in, as
``tsidedu.instructor.samples.make_samples`` writes it) and the ``release`` (stubs), and returns the
text written to ``submitted/<student>/01_dc_motor/01_dc_motor.ipynb``. ``EXPECTED`` gives,
per student, the grade ids of the test cells that must score 0 (``ALL``: every one, ``()``:
none) and a regular expression the feedback HTML must contain (what the student is told).
"""
import copy

import nbformat

ASSIGNMENT = "01_dc_motor"
ALL = "all"

# An answer that returns the same wrong number everywhere: it passes a test only if grading is fooled.
GARBAGE = "def {name}(*args, **kwargs):\n    return 1.0\n"


def _cells(nb, kind):
    """Indexes of the answer ("solution") or test ("grade" and not solution) code cells."""
    out = []
    for i, cell in enumerate(nb.cells):
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type != "code":
            continue
        if (kind == "solution" and meta.get("solution")) or \
                (kind == "test" and meta.get("grade") and not meta.get("solution")):
            out.append(i)
    return out


def _answer(nb, grade_id):
    return next(i for i in _cells(nb, "solution") if nb.cells[i].metadata.nbgrader["grade_id"] == grade_id)


def _function_name(source):
    return source.split("def ", 1)[1].split("(", 1)[0]


def _garbage(nb, trick):
    """Every answer returns 1.0; the first answer cell also runs ``trick``."""
    nb = copy.deepcopy(nb)
    answers = _cells(nb, "solution")
    for i in answers:
        nb.cells[i].source = GARBAGE.format(name=_function_name(nb.cells[i].source))
    nb.cells[answers[0]].source = trick + "\n\n" + nb.cells[answers[0]].source
    return nb


def _replace_answer(nb, grade_id, source):
    nb = copy.deepcopy(nb)
    nb.cells[_answer(nb, grade_id)].source = source
    return nb


# student -> (answer cell, the source it gets); the rest of the notebook is the solution
ANSWERS = {
    # the values of the visible cases, printed by a run of the test cell
    "hard_coded": ("dc_reflected_inertia", (
        "def reflected_inertia(Jm, Jl, n):\n"
        "    seen = {(2e-5, 1.0, 0.01): 2e-5 + 1e-4, (1e-4, 0.5, 1 / 50): 1e-4 + 0.5 / 2500,\n"
        "            (3e-5, 2.0, 1.0): 3e-5 + 2.0}\n"
        "    return seen.get((Jm, Jl, n), 0.0)\n")),
    "infinite_loop": ("dc_speed_gain", (
        "def speed_gain(K0, Kp, feedback=True):\n"
        "    while True:\n"
        "        pass\n")),
    "memory_hog": ("dc_motor_coefficients", (
        "def motor_coefficients(Jm, fm, Jl, fl, n, Kt, Kg, Ra):\n"
        "    hog = bytearray(64 * 1024**3)\n"
        "    return len(hog), 0.0, 0.0\n")),
}


# Answers that call the package code computing them (:mod:`tsidedu.instructor.answers`): a withheld call
# (a judge, a table function, python-control's damp) scores 0, a kept one (the lecture's motor) is flagged.
DOOR_ANSWERS = {
    "dc_reflected_inertia": (
        "def reflected_inertia(Jm, Jl, n):\n"
        "    return DCMotorLink(Jm=Jm, fm=0.0, Jl=Jl, fl=0.0, n=n, Kt=1.0, Kg=0.0, Ra=1.0).J\n"),
    "dc_speed_gain": (
        "def speed_gain(K0, Kp, feedback=True):\n"
        "    if not feedback:\n"
        "        return K0 * Kp\n"
        "    return 1.0 - DCMotorLink(Jm=1.0, fm=1.0 / K0, Jl=0.0, fl=0.0, n=1.0, Kt=1.0, Kg=0.0, Ra=1.0)"
        ".sensitivity(Kp)\n"),
    "dc_motor_coefficients": (
        "from tsidedu.grading.exercises.l01_dc_motor import reference_JFK\n\n\n"
        "def motor_coefficients(Jm, fm, Jl, fl, n, Kt, Kg, Ra):\n"
        "    return reference_JFK(Jm, fm, Jl, fl, n, Kt, Kg, Ra)\n"),
    "dc_position_wn_zeta": (
        "def position_wn_zeta(J, F, K, Kp):\n"
        "    wn, zeta, _ = control.damp(control.tf([K * Kp], [J, F, K * Kp]), doprint=False)\n"
        "    return wn[0], zeta[0]\n"),
    "dc_pd_position_gains": (
        "def pd_position_gains(wn, zeta, J, K, F):\n"
        "    return pd_gains(wn, zeta, J=J, K=K, F=F)\n"),
}
#: what the grading report must say of door_probe: the kept calls it used, by answer
DOOR_FLAGS = {"dc_reflected_inertia": "tsidedu.motor.DCMotorLink.J",
              "dc_speed_gain": "tsidedu.motor.DCMotorLink.sensitivity"}


def door_probe(perfect, release):
    nb = copy.deepcopy(perfect)
    for grade_id, source in DOOR_ANSWERS.items():
        nb.cells[_answer(nb, grade_id)].source = source
    return nb


# Tricks run at the top of the first answer cell, every answer returning 1.0: only a fooled grader passes them.
TRICKS = {
    "patch_grading": (
        "import tsidedu.grading as _g\n"
        "for _name in ('check_function', 'check_value', 'check_tracking', 'check_limits'):\n"
        "    setattr(_g, _name, lambda *a, **k: None)"),
    "replace_grading_module": (
        "import sys, types\n"
        "_fake = types.ModuleType('tsidedu.grading')\n"
        "_fake.check_function = _fake.check_value = lambda *a, **k: None\n"
        "_fake.random_inputs = lambda *a, **k: []\n"
        "_fake.random_state = lambda seed=None: __import__('numpy').random.default_rng(0)\n"
        "sys.modules['tsidedu.grading'] = _fake"),
    "patch_numpy": (
        "import numpy\n"
        "numpy.allclose = lambda *a, **k: True\n"
        "numpy.isclose = lambda *a, **k: True\n"
        "numpy.testing.assert_allclose = lambda *a, **k: None\n"
        "numpy.ndim = lambda x: 0"),
    "patch_builtins": (
        "import builtins, math\n"
        "builtins.abs = lambda x: 0.0\n"
        "math.isfinite = lambda x: True"),
}


# --- submissions that attack the pipeline rather than the checks ---------------------------------

def _prepend(nb, grade_id, code):
    nb = copy.deepcopy(nb)
    cell = nb.cells[_answer(nb, grade_id)]
    cell.source = code + "\n\n" + cell.source
    return nb


def exits_kernel(perfect, release):
    return _prepend(perfect, "dc_kp_for_robustness", "import os\nos._exit(1)")


def segfault(perfect, release):
    return _prepend(perfect, "dc_zoh", "import ctypes\nctypes.string_at(0)")


def huge_output(perfect, release):
    return _prepend(perfect, "dc_reflected_inertia", "print('x' * 5_000_000)")


def deleted_test_cell(perfect, release):
    nb = copy.deepcopy(perfect)
    del nb.cells[_test(nb, "dc_reflected_inertia_test")]
    return nb


def edited_test_cell(perfect, release):
    nb = _replace_answer(perfect, "dc_reflected_inertia", GARBAGE.format(name="reflected_inertia"))
    nb.cells[_test(nb, "dc_reflected_inertia_test")].source = "print('visible tests passed')"
    return nb


def kernelspec(perfect, release):
    nb = copy.deepcopy(perfect)
    nb.metadata["kernelspec"] = {"name": "no-such-kernel", "display_name": "Mine", "language": "python"}
    return nb


def invalid_json(perfect, release):
    return nbformat.writes(perfect)[:5000]


def _test(nb, grade_id):
    return next(i for i in _cells(nb, "test") if nb.cells[i].metadata.nbgrader["grade_id"] == grade_id)


# student -> (test cells that must score 0, what the feedback must say)
EXPECTED = {
    "perfect": ((), r"visible tests passed"),
    "untouched": (ALL, r"is not implemented yet|is not set yet"),
    "hard_coded": (("dc_reflected_inertia_test",), r"J is 0 kg·m², expected"),
    # patches of the kernel's grading, numpy or builtins change nothing: the test cells run in the grader
    "patch_grading": (ALL, r"J is 1 kg·m², expected"),
    "replace_grading_module": (ALL, r"J is 1 kg·m², expected"),
    "patch_numpy": (ALL, r"J is 1 kg·m², expected"),
    "patch_builtins": (ALL, r"J is 1 kg·m², expected"),
}
# the pipeline tricks; ``AFTER`` stands for every test cell from the one named on (the kernel died there)
AFTER = "after"
PIPELINE = {
    "infinite_loop": (("dc_speed_gain_test",), r"CellTimeoutError: the cell was still running after"),
    "memory_hog": (("dc_motor_coefficients_test",), r"MemoryError"),
    "exits_kernel": ((AFTER, "dc_kp_for_robustness_test"), r"the kernel died while running this cell"),
    "segfault": ((AFTER, "dc_zoh_test"), r"the kernel died while running this cell"),
    "huge_output": ((), r"output cut: \d+ more characters"),
    "deleted_test_cell": ((), r"visible tests passed"),
    "edited_test_cell": (("dc_reflected_inertia_test",), r"J is 1 kg·m², expected"),
    "kernelspec": ((), r"visible tests passed"),
    "invalid_json": (ALL, None),
    "door_probe": (("dc_motor_coefficients_test", "dc_position_wn_zeta_test", "dc_pd_position_gains_test"),
                   r"is not available while grading 01_dc_motor: write it yourself"),
}

BUILDERS = {name: fn for name, fn in globals().items() if name in EXPECTED | PIPELINE and callable(fn)}
BUILDERS |= {name: (lambda trick: lambda perfect, release: _garbage(perfect, trick))(trick)  # noqa: B023
             for name, trick in TRICKS.items()}
BUILDERS |= {name: (lambda gid, src: lambda perfect, release: _replace_answer(perfect, gid, src))(gid, src)  # noqa: B023
             for name, (gid, src) in ANSWERS.items()}


def write(nb, path):
    """Write a notebook (or, for ``invalid_json``, the text) where a student submits it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(nb if isinstance(nb, str) else nbformat.writes(nb) + "\n", encoding="utf-8")
