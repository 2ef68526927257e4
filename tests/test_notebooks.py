"""The lecture notebooks: the solutions run clean under nbgrader, committed notebooks carry no
outputs and the python3 kernelspec, and lectures/ is exactly what nbgrader generates from solutions/."""
import shutil
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import course

REPO = Path(__file__).resolve().parents[1]
COURSE = course.load(REPO / "course")
ASSIGNMENTS = COURSE.assignments


def committed_notebooks():
    """Every notebook of the tree, the sample submissions included (not the corrupt one)."""
    paths = [*REPO.glob("solutions/*/*.ipynb"), *REPO.glob("lectures/*/*.ipynb"),
             *REPO.glob("course/submitted/*/*/*.ipynb")]
    return sorted(p for p in paths if "corrupt" not in p.parts and ".ipynb_checkpoints" not in p.parts)


def cell_signature(nb):
    """What a release must reproduce: per cell its type, source and nbgrader metadata."""
    return [(cell.cell_type, cell.source, dict(cell.metadata.get("nbgrader", {}))) for cell in nb.cells]


@pytest.mark.slow
@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_solution_runs_clean_and_passes_every_test_under_nbgrader(assignment, capsys):
    run = course.run_notebook(COURSE.notebook(COURSE.source, assignment), COURSE.root)
    with capsys.disabled():
        print(f"\n    {assignment}: {run.seconds:.1f} s under nbgrader's Execute "
              f"({run.score:g}/{run.points:g} points)", end="")
    assert len(run.grades) >= 4, "a lecture has at least 4 autograded exercises"
    assert [g for g in run.grades if g[1] != g[2]] == []
    assert run.errors == []
    assert run.seconds < 120.0, "sanity bound; the budget is 60 s on 2 cores (README)"


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_every_exercise_is_tested_with_hidden_randomised_cases(assignment):
    nb = nbformat.read(COURSE.notebook(COURSE.source, assignment), as_version=4)
    tests = [cell for cell in nb.cells if cell.metadata.get("nbgrader", {}).get("grade")
             and not cell.metadata.nbgrader.get("solution")]
    answers = [cell for cell in nb.cells if cell.metadata.get("nbgrader", {}).get("solution")]
    assert len(answers) >= 4 and len(tests) >= len(answers)
    assert all(cell.metadata.nbgrader.get("locked") for cell in tests)
    assert all("### BEGIN HIDDEN TESTS" in cell.source for cell in tests), "every test cell has hidden cases"
    ids = [cell.metadata.nbgrader["grade_id"] for cell in nb.cells if "nbgrader" in cell.metadata]
    assert len(ids) == len(set(ids)), "nbgrader grade_ids must be unique"


@pytest.mark.parametrize("path", committed_notebooks(), ids=lambda p: str(p.relative_to(REPO)))
def test_committed_notebook_has_no_outputs_and_the_python3_kernelspec(path):
    nb = nbformat.read(path, as_version=4)
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3"
    dirty = [i for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
             and (cell.outputs or cell.execution_count is not None)]
    assert dirty == [], f"cells {dirty} carry outputs: clear them before committing"


def instructor_cells(nb):
    """Sources of the cells tagged ``instructor`` (e.g. the answers to "What to try")."""
    return [cell.source for cell in nb.cells if "instructor" in cell.metadata.get("tags", [])]


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_instructor_answers_stay_out_of_the_release(assignment):
    solution = nbformat.read(COURSE.notebook(COURSE.source, assignment), as_version=4)
    release = nbformat.read(COURSE.notebook(COURSE.release, assignment), as_version=4)
    texts = [cell.source for cell in release.cells]
    leaked = [text[:60] for text in instructor_cells(solution) if any(text in t for t in texts)]
    assert instructor_cells(release) == [] and leaked == []


# One plausible mistake per lecture: it costs its own exercise's points and nothing else (no cascade).
MISTAKES = {
    "00_trajectories": ("tr_cubic_coefficients", "-2 * h / tf**3", "+2 * h / tf**3", "tr_cubic_coefficients_test"),
    "01_dc_motor": ("dc_speed_gain", "return K0 * Kp / (1.0 + K0 * Kp)", "return K0 * Kp / (1.0 - K0 * Kp)",
                    "dc_speed_gain_test"),
}


@pytest.mark.slow
@pytest.mark.parametrize("assignment", sorted(MISTAKES))
def test_a_wrong_answer_costs_only_its_own_points(assignment, tmp_path):
    grade_id, old, new, test_id = MISTAKES[assignment]
    source = COURSE.notebook(COURSE.source, assignment)
    nb = nbformat.read(source, as_version=4)
    answer = next(cell for cell in nb.cells if cell.metadata.get("nbgrader", {}).get("grade_id") == grade_id)
    assert old in answer.source
    answer.source = answer.source.replace(old, new)
    (tmp_path / assignment).mkdir()
    nbformat.write(nb, tmp_path / assignment / source.name)
    run = course.run_notebook(tmp_path / assignment / source.name, COURSE.root)
    lost = {g[0]: g[2] - g[1] for g in run.grades if g[1] != g[2]}
    points = dict((g[0], g[2]) for g in run.grades)
    assert lost == {test_id: points[test_id]}, [g for g in run.grades if g[1] != g[2]]


@pytest.mark.slow
@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_the_untouched_release_scores_zero(assignment):
    run = course.run_notebook(COURSE.notebook(COURSE.release, assignment), COURSE.root)
    assert run.grades and sum(g[1] for g in run.grades) == 0, [g for g in run.grades if g[1]]


@pytest.fixture(scope="module")
def fresh_lectures(tmp_path_factory):
    """lectures/ regenerated by `tsidedu.instructor.course.release` from a copy of solutions/."""
    tmp = tmp_path_factory.mktemp("release")
    (tmp / "course").mkdir()
    shutil.copy2(REPO / "course" / "nbgrader_config.py", tmp / "course")
    shutil.copytree(COURSE.source, tmp / "solutions",
                    ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__"))
    assert course.release(tmp / "course") == 0
    return tmp / "lectures"


def files(folder):
    """``{relative path: bytes}`` of the files below ``folder`` (checkpoints excluded)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in Path(folder).rglob("*")
            if p.is_file() and ".ipynb_checkpoints" not in p.parts}


def test_lectures_hold_only_released_assignments():
    folders = sorted(p.name for p in COURSE.release.iterdir() if p.is_dir()) if COURSE.release.is_dir() else []
    assert set(folders) <= set(ASSIGNMENTS), "lectures/ holds a lecture that solutions/ no longer has"


@pytest.mark.slow
@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_lecture_equals_a_fresh_release_of_its_solution(assignment, fresh_lectures):
    fresh, committed = files(fresh_lectures / assignment), files(COURSE.release / assignment)
    assert sorted(committed) == sorted(fresh), \
        f"lectures/{assignment} differs from solutions/{assignment}: run `make release` and commit it"
    for name in fresh:
        if not name.endswith(".ipynb"):
            assert committed[name] == fresh[name], f"lectures/{assignment}/{name} is stale"
            continue
        a, b = (nbformat.reads(x.decode(), as_version=4) for x in (committed[name], fresh[name]))
        assert a.metadata.get("kernelspec") == b.metadata.get("kernelspec")
        stale = [i for i, (x, y) in enumerate(zip(cell_signature(a), cell_signature(b))) if x != y]
        assert len(a.cells) == len(b.cells) and stale == [], \
            f"lectures/{assignment}/{name} differs from its release (cells {stale[:5]}): run `make release`"
