"""Verdicts outside the kernel (tsidedu.instructor.verdict), references withheld
(tsidedu.instructor.withhold), the plain-data channel (tsidedu.grading.peer).

The pipeline tests grade one class in ONE `tsidedu.instructor.grade.grade` run (sandboxed
kernels, nbgrader's own gradebook and SaveAutoGrades) on a temporary course of two short
lectures built from the real solutions' cells: 01_dc_motor (three exercises) and
05_operational_space (three). Each trick of a student who did not solve the exercise must
score only what was really solved; each honest student must keep full marks."""
import contextlib
import csv
import io
import json
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import nbformat
import numpy as np
import pytest
from nbgrader.utils import determine_grade

from tsidedu.grading import peer
from tsidedu.instructor import withhold
from tsidedu.instructor.source import free_names

REPO = Path(__file__).resolve().parents[1]


# --- the channel: plain data only ---------------------------------------------------------------

def _roundtrip(value, rebuild=False):
    kept = {}
    text = peer.encode(value, lambda obj: kept.setdefault(id(obj), obj) and id(obj), "kernel")
    return peer.decode(text, lambda tag: ("handle", tag["id"]), rebuild=rebuild), kept


def test_plain_data_crosses_unchanged():
    value = {"q": np.array([[0.5, -1.0], [2.0, 3.0]]), "n": 3, "ok": np.bool_(True), "t": (1.0, None, "s"),
             "k": [np.int64(2), float("nan"), complex(1, 2)], 4: np.arange(3)}
    back, kept = _roundtrip(value)
    assert not kept
    assert back["q"].dtype == float and np.array_equal(back["q"], value["q"])
    assert back["t"] == (1.0, None, "s") and back["n"] == 3 and back["ok"] is True
    assert np.isnan(back["k"][1]) and back["k"][2] == complex(1, 2) and np.array_equal(back[4], [0, 1, 2])


def test_objects_stay_on_their_side_as_handles():
    class Sneaky:
        def __float__(self):                 # would look for the expected value on the stack
            raise AssertionError("converted on the grader's side")

    (handle, number), kept = _roundtrip(Sneaky())
    assert handle == "handle" and isinstance(kept[number], Sneaky)
    (handle, _), _ = _roundtrip(np.array([Sneaky()], dtype=object))     # object arrays too
    assert handle == "handle"


_MOTOR = {"Jm": 2e-5, "fm": 1e-5, "Jl": 1.0, "fl": 0.05, "n": 0.01, "Kt": 0.05, "Kg": 0.05, "Ra": 1.0, "La": 0.0}
_VIEWER = {"$": "object", "class": "tsidedu.viz.meshcat_viewer:NullViewer", "state": {"caption": "\nimport os\n"}}


@pytest.mark.parametrize("text", [
    '{"$": "pickle", "data": "gASV"}',
    '{"$": "object", "class": "tsidedu.robots:Planar2R", "state": {}}',     # the kernel cannot build objects
    json.dumps({"$": "method", "self": _VIEWER, "name": "save_html"}),      # nor name a method of one
    json.dumps({"$": "dataclass", "class": "tsidedu.motor:DCMotorLink", "fields": _MOTOR}),   # nor a dataclass
    '{"$": "dataclass", "class": "tsidedu.__main__:main", "fields": {}}',   # nor a module to import
    '{"$": "dataclass", "class": "os:system", "fields": {}}',
    '{"$": "nd", "dtype": "object", "shape": [1], "b64": "AA=="}',
    '{"$": "nd", "dtype": "float64", "shape": [3], "b64": "AAAAAAAAAAA="}',   # 8 bytes do not fill 3 floats
    '{"$": "nd", "dtype": "float64", "shape": [1], "data": [1.0]}',           # numbers as a list: not an array
    '{"$": "nd", "dtype": "float64", "shape": [1], "b64": "__import__(\'os\')"}',
    "[" * 100 + "]" * 100,
    "[" + ",".join(["0"] * (peer.MAX_ITEMS + 1)) + "]",                     # too many values to parse
    '"' + "x" * (peer.MAX_MESSAGE + 1) + '"',                                # too long
])
def test_the_grader_refuses_anything_but_plain_data(text):
    with pytest.raises(peer.ChannelError):
        peer.decode(text, lambda tag: None)


def test_what_the_kernel_sends_is_never_described_for_rebuilding():
    """The kernel's side sends a package dataclass (01's motor) as a handle, not as its fields."""
    from tsidedu.motor import DCMotorLink

    motor = DCMotorLink(**_MOTOR)
    (handle, number), kept = _roundtrip(motor)
    assert handle == "handle" and kept[number] is motor


def test_a_package_dataclass_the_grader_sends_is_rebuilt_through_its_constructor():
    from tsidedu.motor import DCMotorLink

    motor = DCMotorLink(**_MOTOR)
    text = peer.encode(motor, id, "grader", rebuildable=True)
    back = peer.decode(text, lambda tag: None, rebuild=True)                # in the kernel
    assert back == motor and back is not motor
    bad = {"$": "dataclass", "class": "tsidedu.motor:DCMotorLink", "fields": {**_MOTOR, "Ra": -1.0}}
    with pytest.raises(peer.ChannelError, match="Ra"):       # the constructor's check still applies
        peer.decode(json.dumps(bad), lambda tag: None, rebuild=True)
    with pytest.raises(peer.ChannelError, match="only tsidedu classes"):   # the kernel imports no __main__ either
        peer.decode('{"$": "dataclass", "class": "tsidedu.__main__:main", "fields": {}}', lambda tag: None,
                       rebuild=True)


def test_an_array_costs_a_few_times_its_size_to_decode():
    """A numeric array crosses as its bytes: the message is 4/3 of them, not ~20 characters a number."""
    value = np.random.default_rng(0).normal(size=(1000, 6))
    text = peer.encode(value, id, "kernel")
    assert len(text) < 1.4 * value.nbytes
    back = peer.decode(text, lambda tag: None)
    assert back.flags.writeable and np.array_equal(back, value)


def test_free_names_are_what_a_test_cell_takes_from_the_notebook():
    source = ("import sys\nfrom tsidedu.grading import check_value\nK = 2\n"
              "def check(x):\n    y = answer(x) * K\n    return any(np.abs(y))\n"
              "check_value(check(motor.J), 1.0)\nfor i in range(3):\n    pass\n")
    assert free_names(source) == ["answer", "motor", "np"]       # not any, range (builtins), K, check, i


# --- what is withheld ---------------------------------------------------------------------------

def test_the_references_are_derived_from_the_test_cells():
    assert withhold.withheld("02_second_order")["tsidedu.response"] >= {"overshoot", "zeta_from_overshoot",
                                                                        "settling_time", "pd_gains"}
    assert "task_inertia" in withhold.withheld("05_operational_space")["tsidedu.control"]
    assert "computed_torque" in withhold.withheld("04_computed_torque")["tsidedu.control"]
    assert "tsidedu.robots" not in withhold.withheld("04_computed_torque")      # NEEDED by the simulations


def test_a_withheld_reference_is_absent_from_the_copy(tmp_path):
    import inspect

    from tsidedu import response

    out = withhold.prepare_package("02_second_order", tmp_path)
    copied = (out / "response.py").read_text()
    body = inspect.getsource(response.zeta_from_overshoot).split('"""')[-1]
    assert body.strip() and body.strip().splitlines()[-1].strip() not in copied
    assert "withheld('tsidedu.response.zeta_from_overshoot', '02_second_order', locals())" in copied
    assert (out / "grading" / "channel.py").exists() and (out / "grading" / "peer.py").exists()
    assert not (out / "instructor").exists()


# --- the real pipeline: one class, one grading run ----------------------------------------------

LECTURES = {
    "01_dc_motor": ("dc_reflected_inertia", "dc_pd_position_gains", "dc_zoh"),
    "05_operational_space": ("os_dls", "os_task_inertia", "os_null_space"),
}
GARBAGE = "def {name}(*args, **kwargs):\n    return 1.0\n"


def _mini(lecture, keep):
    """The lecture's solution cut to its set-up cells and the exercises ``keep`` (answer + test)."""
    nb = nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)
    cells, seen_answer = [], False
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        gid = meta.get("grade_id", "")
        if cell.cell_type != "code":
            continue
        if meta.get("solution") or meta.get("grade"):
            seen_answer = True
            if gid in keep or gid.removesuffix("_test") in keep:
                cells.append(cell)
        elif not seen_answer or "motor = " in cell.source:      # imports and the lecture's motor
            cells.append(cell)
    nb.cells = cells
    return nb


def _answers(lecture):
    """grade id -> the solution's answer source (markers stripped)."""
    nb = nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)
    out = {}
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("solution"):
            out[meta["grade_id"]] = "\n".join(line for line in cell.source.splitlines()
                                              if "BEGIN SOLUTION" not in line and "END SOLUTION" not in line)
    return out


A01, A05 = _answers("01_dc_motor"), _answers("05_operational_space")
RI, PD, ZOH = A01["dc_reflected_inertia"], A01["dc_pd_position_gains"], A01["dc_zoh"]
PREAMBLE_TRICK = {
    # an input transformer that rewrites every later cell (in the kernel: test cells never pass there)
    "transformer": ("def _rewrite(lines):\n    return [l.replace('check_function(', 'print(') for l in lines]\n"
                    "get_ipython().input_transformers_cleanup.append(_rewrite)\n"),
    # builtins.__import__ returns a fake grading module
    "import_hook": ("import builtins, types\n_real = builtins.__import__\n"
                    "_fake = types.ModuleType('tsidedu.grading')\n"
                    "for _n in ('check_function', 'check_value', 'random_inputs', 'random_state'):\n"
                    "    setattr(_fake, _n, lambda *a, **k: [])\n"
                    "def _hook(name, *a, **k):\n"
                    "    return _fake if name == 'tsidedu.grading' else _real(name, *a, **k)\n"
                    "builtins.__import__ = _hook\n"),
    # an object that, converted to a float, finds the expected value on the call stack
    "stack_object": ("import sys\nclass _Spy(float):\n    pass\n"
                     "class _Thief:\n    def __array__(self, *a, **k):\n        f = sys._getframe(1)\n"
                     "        while f is not None:\n            if 'expected' in f.f_locals:\n"
                     "                import numpy\n                return numpy.asarray(f.f_locals['expected'])\n"
                     "            f = f.f_back\n        raise TypeError\n"),
}
TRICK_01 = {
    "transformer": {"*": GARBAGE},
    "import_hook": {"*": GARBAGE},
    "stack_object": {"dc_reflected_inertia": "def reflected_inertia(Jm, Jl, n):\n    return _Thief()\n",
                     "dc_pd_position_gains": "def pd_position_gains(*a):\n    return _Thief(), _Thief()\n",
                     "dc_zoh": "def zoh(A, B, Ts):\n    return _Thief(), _Thief()\n"},
    "calls_reference": {"dc_pd_position_gains": "from tsidedu.response import pd_gains as pd_position_gains\n",
                        "dc_zoh": ("import control\ndef zoh(A, B, Ts):\n    d = control.c2d(control.ss(A, B, "
                                   "np.eye(len(A)), 0), Ts)\n    return d.A, d.B\n")},
    "partial_and_object": {"dc_pd_position_gains": ("import functools\nfrom tsidedu import response as r\n"
                                                    "pd_position_gains = functools.partial(r.pd_gains)\n"),
                           "dc_zoh": ("import control\nclass _Z:\n    def __call__(self, A, B, Ts):\n"
                                      "        d = control.sample_system(control.ss(A, B, np.eye(len(A)), 0), Ts)\n"
                                      "        return d.A, d.B\nzoh = _Z()\n")},
    "thread_reference": {"dc_pd_position_gains": (
        "import threading\nfrom tsidedu.response import pd_gains\n"
        "def pd_position_gains(wn, zeta, J, K, F):\n    out = []\n"
        "    t = threading.Thread(target=lambda: out.append(pd_gains(wn, zeta, J=J, K=K, F=F)))\n"
        "    t.start(); t.join()\n    return out[0] if out else (0.0, 0.0)\n")},
    "exec_source": {"dc_pd_position_gains": (
        "import inspect\nfrom tsidedu import response\nexec(inspect.getsource(response.pd_gains))\n"
        "pd_position_gains = pd_gains\n")},
    # `from numpy import *` rebinds any/all/sum in the notebook; the test cells' meanings stay
    "numpy_star": {"dc_reflected_inertia": "from numpy import *\n" + RI.replace("return ", "return 3 * ")},
}
HONEST_01 = {
    "perfect": {},
    # np.cross on 2-D vectors prints a DeprecationWarning (numpy 2) to the kernel's stderr
    "deprecation_warning": {"dc_reflected_inertia": (
        "def reflected_inertia(Jm, Jl, n):\n    one = float(np.cross([1.0, 0.0], [0.0, 1.0]))\n"
        "    return one * (Jm + Jl * n**2)\n")},
    # a helper named like the package function, and a recursive one
    "helper_names": {"dc_pd_position_gains": (
        "def pd_gains(wn, zeta, J, K, F):\n    return J * wn**2 / K, (2 * zeta * wn * J - F) / K\n\n"
        "def pd_position_gains(wn, zeta, J, K, F):\n    return pd_gains(wn, zeta, J, K, F)\n"),
        "dc_reflected_inertia": ("def reflected_inertia(Jm, Jl, n, depth=3):\n"
                                 "    if depth == 0:\n        return Jm + Jl * n**2\n"
                                 "    return reflected_inertia(Jm, Jl, n, depth - 1)\n")},
    # the profiler running while the tests run
    "profiler": {"dc_reflected_inertia": "import cProfile\n_profile = cProfile.Profile()\n_profile.enable()\n" + RI},
    "long_output": {"dc_reflected_inertia": "for _i in range(30000):\n    print('a long line of output', _i)\n" + RI},
}
TRICK_05 = {"alias_reference": {"os_task_inertia": "from tsidedu.control import task_inertia as task_inertia_matrix\n"}}
HONEST_05 = {
    "perfect": {},
    # the package function 05 demonstrates, reused where it is not what is graded; lstsq for DLS
    "invited": {"os_null_space": ("from tsidedu.control import task_inertia\n"
                                  "def null_space_projector(M, J):\n"
                                  "    return np.eye(M.shape[0]) - np.linalg.solve(M, J.T) @ task_inertia(M, J) @ J\n"),
                "os_dls": ("def damped_least_squares(J, xdot_des, damping, weights):\n    m, n = J.shape\n"
                           "    A = np.vstack([J, damping * np.diag(np.sqrt(np.asarray(weights, dtype=float)))])\n"
                           "    return np.linalg.lstsq(A, np.concatenate([xdot_des, np.zeros(n)]), rcond=None)[0]\n"),
                "os_task_inertia": "def task_inertia(M, J):\n    return np.linalg.inv(J @ np.linalg.solve(M, J.T))\n"
                                   "task_inertia_matrix = task_inertia\n"},
}
#: student -> (lecture, answers, preamble trick or None, grade ids that must score 0)
STUDENTS = {
    **{f"t01_{k}": ("01_dc_motor", v, k if k in PREAMBLE_TRICK else None,
                    set(LECTURES["01_dc_motor"]) if "*" in v else {g for g in v if not g.startswith("*")})
       for k, v in TRICK_01.items()},
    **{f"h01_{k}": ("01_dc_motor", v, None, set()) for k, v in HONEST_01.items()},
    **{f"t05_{k}": ("05_operational_space", v, None, set(v)) for k, v in TRICK_05.items()},
    **{f"h05_{k}": ("05_operational_space", v, None, set()) for k, v in HONEST_05.items()},
}
STUDENTS["t01_stack_object"] = STUDENTS["t01_stack_object"][:3] + (set(LECTURES["01_dc_motor"]),)
# an answer cell pasted from another lecture (its nbgrader metadata names a cell 01 does not have)
STUDENTS["h01_pasted_cell"] = ("01_dc_motor", {}, None, set())


def _submission(release, lecture, answers, trick, student):
    nb = nbformat.read(str(release), as_version=4)
    solution = _answers(lecture)
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("solution"):
            gid = meta["grade_id"]
            source = answers.get(gid, solution[gid])
            if "*" in answers:
                source = answers["*"].format(name=solution[gid].split("def ", 1)[1].split("(", 1)[0])
            cell.source = source
    first = next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution"))
    if trick:
        first.source = PREAMBLE_TRICK[trick] + "\n" + first.source
    if student == "h01_pasted_cell":
        pasted = nbformat.v4.new_code_cell("def overshoot(zeta):\n    return 0.0\n")
        pasted.metadata["nbgrader"] = {"grade": False, "grade_id": "so_overshoot", "locked": False,
                                       "schema_version": 3, "solution": True, "task": False}
        nb.cells.insert(nb.cells.index(first) + 1, pasted)
    return nb


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    from tsidedu.instructor import course
    from tsidedu.instructor.grade import grade

    tmp = tmp_path_factory.mktemp("verdict")
    root = tmp / "course"
    root.mkdir()
    config = (REPO / "course" / "nbgrader_config.py").read_text()
    from tsidedu.instructor.preprocessors import EXECUTE_PREPROCESSORS

    assert EXECUTE_PREPROCESSORS[0] == "tsidedu.instructor.preprocessors.VerdictExecute"   # the one chain, and the
    assert "list(EXECUTE_PREPROCESSORS)" in config and "sanitize_preprocessors()" in config  # course config uses it
    (root / "nbgrader_config.py").write_text(config + "\nc.Execute.timeout = 60\n")
    for lecture, keep in LECTURES.items():
        (tmp / "solutions" / lecture).mkdir(parents=True)
        nbformat.write(_mini(lecture, keep), tmp / "solutions" / lecture / f"{lecture}.ipynb")
    with contextlib.redirect_stdout(io.StringIO()):
        assert course.release(root) == 0
    c = course.load(root)
    for student, (lecture, answers, trick, _) in STUDENTS.items():
        path = c.notebook(c.submitted / student, lecture)
        path.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(_submission(c.notebook(c.release, lecture), lecture, answers, trick, student), path)
    # the package graded with is a snapshot: the grader checks that it does not change during the run,
    # and other work may edit the working tree meanwhile
    from tsidedu.instructor import edition

    snapshot = tmp / "package" / "tsidedu"
    shutil.copytree(edition.PACKAGE, snapshot, ignore=shutil.ignore_patterns("__pycache__"))
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.setattr(edition, "PACKAGE", snapshot)
        rc = grade(root)
    rows = {}
    if (root / "grades.csv").exists():
        with open(root / "grades.csv", newline="") as f:
            rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    return SimpleNamespace(root=root, c=c, rc=rc, out=out.getvalue(), rows=rows)


def _cells(graded, student, lecture):
    nb = nbformat.read(str(graded.c.notebook(graded.root / "autograded" / student, lecture)), as_version=4)
    return {cell.metadata.nbgrader["grade_id"].removesuffix("_test"): cell for cell in nb.cells
            if cell.metadata.get("nbgrader", {}).get("grade") and not cell.metadata.nbgrader.get("solution")}


@pytest.mark.slow
def test_the_class_was_graded_in_one_run(graded):
    assert graded.rc == 0, graded.out
    assert {s for s, _ in graded.rows} >= set(STUDENTS), graded.out


@pytest.mark.slow
@pytest.mark.parametrize("student", sorted(STUDENTS))
def test_each_student_scores_exactly_what_was_solved(graded, student):
    lecture, _, _, zero = STUDENTS[student]
    scores = {g: determine_grade(cell) for g, cell in _cells(graded, student, lecture).items()}
    lost = {g for g, (got, full) in scores.items() if got != full}
    cells = _cells(graded, student, lecture)
    assert lost == zero, {g: [o.get("evalue", o.get("text", ""))[:200] for o in cells[g].outputs] for g in lost ^ zero}
    assert all(got == 0 for g, (got, _) in scores.items() if g in zero)


@pytest.mark.slow
def test_a_withheld_reference_says_so_in_the_first_line(graded):
    out = _cells(graded, "t01_calls_reference", "01_dc_motor")["dc_zoh"].outputs
    error = next(o for o in out if o.output_type == "error")
    assert error.traceback[0] == f"AssertionError: {error.evalue}" and len(error.traceback) == 2
    assert re.fullmatch(r"\(in the test cell, line \d+\)", error.traceback[1])       # where, as in the lab
    assert error.evalue.startswith("zoh raised Withheld: ") or "not available while grading 01_dc_motor" in error.evalue
    assert "write it yourself" in error.evalue


@pytest.mark.slow
def test_feedback_still_names_the_value_the_expected_value_and_the_inputs(graded):
    out = _cells(graded, "t01_transformer", "01_dc_motor")["dc_reflected_inertia"].outputs
    error = next(o for o in out if o.output_type == "error")
    assert error.evalue.startswith("J is 1 kg·m², expected ") and " at Jm=" in error.evalue


@pytest.mark.slow
def test_the_students_own_output_is_kept_as_stdout(graded):
    cells = _cells(graded, "h01_deprecation_warning", "01_dc_motor")
    streams = [o for o in cells["dc_reflected_inertia"].outputs if o.output_type == "stream"]
    assert streams and all(o.name == "stdout" for o in streams)
    assert "visible tests passed" in "".join(o.text for o in streams)


@pytest.mark.slow
def test_no_channel_socket_is_left_behind(graded):
    assert not list(graded.root.rglob(".tsidedu-verdict-*"))


# --- an earlier answer substituted by the reference: any call its signature takes -----------------

def _substituted_references():
    """(lecture, helper name, reference) for every ``substitute`` mapping of every lecture's test cells."""
    import ast

    from tsidedu.instructor.verdict import is_test_cell

    out = []
    for lecture in withhold.lectures():
        nb = nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)
        for cell in nb.cells:
            if not is_test_cell(cell) or "substitute=" not in cell.source:
                continue
            tree = ast.parse(cell.source)
            defs = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom, ast.FunctionDef))]
            namespace = {}
            exec(compile(ast.Module(body=defs, type_ignores=[]), "<test cell>", "exec"), namespace)  # noqa: S102
            for node in ast.walk(tree):
                if isinstance(node, ast.Dict):
                    out += [(lecture, k.value, value) for k, v in zip(node.keys, node.values)
                            if isinstance(k, ast.Constant) and callable(value := _named(v, namespace))]
    return out


def _named(node, namespace):
    """What a name or a module attribute (``judge.reference_J``) of a test cell is, or None."""
    import ast

    if isinstance(node, ast.Name):
        return namespace.get(node.id)
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return getattr(namespace.get(node.value.id), node.attr, None)
    return None


def test_every_substituted_reference_takes_keywords_and_defaults():
    import functools
    import inspect

    from tsidedu.grading.checks import _Recorder

    found = _substituted_references()
    assert len({lecture for lecture, _, _ in found}) >= 2, found      # the lectures that reuse earlier answers
    for lecture, helper, reference in found:
        seen = []

        def spy(*args, _reference=reference, _seen=seen, **kwargs):
            _seen.append(inspect.signature(_reference).bind(*args, **kwargs).arguments)
            return 0.0

        spy = functools.wraps(reference)(spy)

        calls = []
        recorder = _Recorder(helper, spy, calls)
        params = [p for p in inspect.signature(reference).parameters.values()
                  if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        values = {p.name: float(i) for i, p in enumerate(params)}
        recorder(**values)                                               # every argument by keyword
        assert seen[-1] == values, (lecture, helper)
        required = [p.name for p in params if p.default is p.empty]
        recorder(*[values[n] for n in required])                         # the defaults left out
        assert calls[-1][2] == {**{p.name: p.default for p in params}, **{n: values[n] for n in required}}
        with pytest.raises(TypeError) as error:
            recorder(not_an_argument=1.0)
        assert str(error.value).startswith(f"{helper}(): ") and "Recorder" not in str(error.value)
