"""Every exercise's answer is withheld from the grading kernel, or flagged for review: the tables (``ANSWERS`` of
tsidedu/instructor/hidden/lNN_name.py, gathered by tsidedu/instructor/answers.py) against the solution notebooks,
the kernel's package copy and the guide.

No kernel runs here: the package copy (``withhold.prepare_package``) is read as source, the
review flags are computed on notebooks built from the solutions. The same calls through the real
grading pipeline are in tests/test_adversarial.py (``door_probe``).
"""
import ast
import importlib
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import answers, withhold
from tsidedu.instructor.review import review_flags

REPO = Path(__file__).resolve().parents[1]
LECTURES = withhold.lectures()


def solution(lecture):
    return nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4)


def answer_ids(nb):
    return [c.metadata.nbgrader["grade_id"] for c in nb.cells
            if c.cell_type == "code" and c.get("metadata", {}).get("nbgrader", {}).get("solution")]


def resolve(dotted):
    """The object a dotted name of the tables names (a module attribute chain), imported here."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def test_every_lecture_has_a_table_of_every_exercise():
    assert sorted(answers.LECTURES) == LECTURES and len(LECTURES) == 8
    for lecture in LECTURES:
        table = answers.LECTURES[lecture]
        assert list(table.exercises) == answer_ids(solution(lecture)), lecture      # in the notebook's order
        assert {g for g, calls in table.exercises.items() if not calls} == set(table.why_none), lecture
        used = {c for calls in table.exercises.values() for c in calls}
        assert set(table.kept) <= used and all(table.kept.values()), lecture


def test_every_call_of_the_tables_exists():
    for lecture in LECTURES:
        for calls in answers.LECTURES[lecture].exercises.values():
            for dotted in calls:
                assert callable(resolve(dotted)), dotted


def _body(path, qualname):
    """The statements of ``qualname``'s definition in the file at ``path`` (after its docstring)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    scope = tree.body
    for part in qualname.split("."):
        node = next(n for n in scope if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == part)
        scope = node.body
    return [s for s in scope if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))]


def _copy_file(copy, module, qualname):
    """The file of the package copy that defines ``module.qualname`` (followed through re-exports)."""
    obj = importlib.import_module(module)
    owner = getattr(obj, qualname.split(".")[0])
    source = Path(importlib.import_module(owner.__module__).__file__)
    return copy / source.relative_to(REPO / "tsidedu"), f"{owner.__qualname__}{qualname[len(qualname.split('.')[0]):]}"


def _stubbed(copy, dotted):
    module, qualname = withhold._split(dotted)
    path, defined = _copy_file(copy, module, qualname)
    body = _body(path, defined)
    return len(body) == 1 and isinstance(body[0], ast.Return) and f"withheld({dotted!r}" in ast.unparse(body[0])


@pytest.mark.parametrize("lecture", LECTURES)
def test_the_kernel_package_lacks_every_withheld_call_and_every_judge(lecture, tmp_path):
    copy = withhold.prepare_package(lecture, tmp_path)
    table = answers.LECTURES[lecture]
    cut = {c for calls in table.exercises.values() for c in calls if c.startswith("tsidedu.") and c not in table.kept}
    assert cut == answers.withheld_calls(lecture)
    assert [c for c in sorted(cut) if not _stubbed(copy, c)] == []
    judges = {f"{m}.{n}" for m, names in withhold.judges().items() for n in names}
    assert {"tsidedu.grading.exercises.l01_dc_motor.reference_J", "tsidedu.grading.exercises.l07_qp_limits.check_tsid",
            "tsidedu.grading.exercises.l04_computed_torque.reference_M"} <= judges
    assert [j for j in sorted(judges) if not _stubbed(copy, j)] == []
    overlay = (copy / "_withheld.py").read_text(encoding="utf-8")
    third = {c for calls in table.exercises.values() for c in calls if not c.startswith("tsidedu.")}
    assert all(repr(c) in overlay for c in third), overlay
    for door in table.kept:                       # what the worked examples need is still there
        if "." in door.rsplit(".", 1)[-1] or not callable(resolve(door)) or isinstance(resolve(door), type):
            continue
        assert not _stubbed(copy, door), door


def test_what_the_worked_examples_keep_is_never_withheld_and_the_rest_is():
    for lecture in LECTURES:
        assert not withhold.withheld_names(lecture) & set(answers.kept(lecture)), lecture
    assert "tsidedu.control.feedforward" in withhold.withheld_names("04_computed_torque")    # the "outer" variant
    assert {"control.damp", "control.c2d"} <= set(answers.third_party("01_dc_motor"))
    assert "tsidedu.motor.DCMotorLink" in answers.kept("01_dc_motor")
    with pytest.raises(ValueError, match="no answer table for lecture '99_x'"):
        answers.exercise_calls("99_x", "g")


def _tests(nb):
    return [(c.metadata.nbgrader["grade_id"], c.source) for c in nb.cells if c.cell_type == "code"
            and c.metadata.get("nbgrader", {}).get("grade") and not c.metadata.nbgrader.get("solution")]


@pytest.mark.parametrize("lecture", LECTURES)
def test_the_grader_never_computes_an_exercises_own_calls_during_its_test(lecture):
    judges = {f"{m}.{n}" for m, names in withhold.judges().items() for n in names}
    withheld = withhold.withheld_names(lecture)
    for grade_id, source in _tests(solution(lecture)):
        granted = withhold.granted(lecture, source, grade_id)
        own = set(answers.exercise_calls(lecture, grade_id))
        invited = set(withhold.INVITED.get(lecture, {}).get(grade_id, ()))
        assert granted <= withheld and not granted & judges, grade_id
        assert not (granted & own) - invited, grade_id
    if lecture == "05_operational_space":         # a building block of another exercise stays available
        source = dict(_tests(solution(lecture)))["os_osc_posture_test"]
        assert "tsidedu.control.task_inertia" in withhold.granted(lecture, source, "os_osc_posture_test")


def test_no_solution_and_no_release_is_flagged():
    assert {lecture: review_flags(solution(lecture), lecture) for lecture in LECTURES} == {l: () for l in LECTURES}
    released = {lecture: nbformat.read(REPO / "lectures" / lecture / f"{lecture}.ipynb", as_version=4)
                for lecture in LECTURES}
    assert {lecture: review_flags(nb, lecture) for lecture, nb in released.items()} == {l: () for l in LECTURES}


def test_a_cell_the_student_inserted_that_uses_a_kept_call_is_flagged():
    from nbformat.v4 import new_code_cell

    nb = nbformat.read(REPO / "lectures" / "01_dc_motor" / "01_dc_motor.ipynb", as_version=4)
    nb.cells.insert(3, new_code_cell("J_of_the_motor = motor.J"))
    edited = next(c for c in nb.cells if c.cell_type == "code" and "motor.F" in c.source
                  and not c.metadata.get("nbgrader", {}).get("solution"))
    edited.source += "\nK_of_the_motor = motor.K"
    flags = review_flags(nb, "01_dc_motor")
    assert len(flags) == 2 and all("(not a cell of the lecture): the cell uses " in f for f in flags), flags
    assert "motor.J (a tsidedu.motor.DCMotorLink)" in flags[0] and "motor.K (a tsidedu.motor.DCMotorLink)" in flags[1]


@pytest.mark.parametrize("lecture", [name for name in LECTURES if answers.kept(name)])
def test_an_answer_that_uses_a_kept_call_is_flagged_naming_it(lecture):
    nb = solution(lecture)
    expected = {}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        doors = [c for c in answers.exercise_calls(lecture, meta.get("grade_id", "")) if c in answers.kept(lecture)]
        if cell.cell_type != "code" or not meta.get("solution") or not doors:
            continue
        grade_id = meta["grade_id"]
        module, name = doors[0].rsplit(".", 1)
        cell.source = f"from {module} import {name}\n\n\ndef answer(*args):\n    return {name}(*args)\n"
        expected[grade_id] = doors[0]
    flags = review_flags(nb, lecture)
    assert {f.split(":")[0]: f.split("uses ")[1].split(",")[0] for f in flags} == expected, flags
    assert all("review it" in f for f in flags)


def test_the_instructor_guide_lists_every_exercise_from_the_tables():
    guide = (REPO / "docs" / "instructor.md").read_text(encoding="utf-8")
    assert answers.markdown_table() in guide


_CALL_EACH = """
import importlib, inspect, json, sys
import tsidedu.grading.channel                   # first, as the grading kernel's start-up line does
out = {}
for dotted in json.loads(sys.argv[1]):
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
            break
        except ImportError:
            continue
    for attr in parts[cut:]:
        obj = getattr(obj, attr)
    try:
        params = inspect.signature(obj).parameters.values()
        obj(*[None for p in params if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)])
        out[dotted] = "returned"
    except Exception as error:                    # the stub's message, or what the real code raised
        out[dotted] = f"{type(error).__name__}: {error}"
print(json.dumps({"package": __import__("tsidedu").__file__, "calls": out}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("lecture", LECTURES)
def test_calling_a_withheld_call_in_the_kernels_package_says_it_is_not_available(lecture, tmp_path):
    """The copy imported as a grading kernel imports it (a fresh interpreter, the copy first on the path)."""
    import json
    import subprocess
    import sys

    copy = withhold.prepare_package(lecture, tmp_path)
    calls = sorted(answers.withheld_calls(lecture) | set(answers.third_party(lecture))
                   | {"tsidedu.grading.exercises.l01_dc_motor.reference_J"})
    run = subprocess.run([sys.executable, "-c", _CALL_EACH, json.dumps(calls)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.splitlines()[-1])
    assert report["package"] == str(copy / "__init__.py")
    assert {c: why for c, why in report["calls"].items()
            if f"is not available while grading {lecture}: write it yourself" not in why} == {}


@pytest.mark.slow
def test_a_worker_importing_withhold_loads_no_table():
    """The tables are read on first use: a grading worker (execute -> bundle -> withhold -> answers) never
    imports the lectures' hidden grader modules nor python-control, which they import."""
    import subprocess
    import sys

    code = ("import sys; import tsidedu.instructor.withhold; "
            "print(sorted(m for m in sys.modules if m.startswith('tsidedu.instructor.hidden.') or m == 'control'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout
    assert answers.LECTURES["01_dc_motor"].kept                     # and the first use reads them
