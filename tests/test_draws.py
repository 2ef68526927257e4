"""tsidedu validate --draws: failures over many seeded draws found and reproducible, margins measured, test cells
judged as the grader judges them, only the cells a judge needs run, and every lecture's hidden tests fair to their
solutions over 5 fixed-seed draws each."""
from pathlib import Path

import nbformat
import numpy as np
import pytest

from tsidedu.cli import main
from tsidedu.instructor import course
from tsidedu.instructor.course import graded_cells
from tsidedu.instructor.draws import cells_to_run, run_draws

REPO = Path(__file__).resolve().parents[1]
DRAWS = 20
UNFAIR = ("from tsidedu.grading import random_state\n"
          "assert random_state().uniform() < 0.7, 'an unlucky draw'")
MARGIN = ("from tsidedu.grading import check_function, random_inputs, random_state\n"
          "check_function(twice, lambda x: 2.0 * x, random_inputs(random_state(), 4, x=(0.5, 1.0)),\n"
          "               rtol=1e-6, atol=1e-8)")


def cell(source, gid=None, test=False):
    """A code cell: a worked example, or with ``gid`` an answer (or a test, ``test=True``)."""
    meta = {"nbgrader": {"grade": test, "solution": not test, "grade_id": gid, "points": 1}} if gid else {}
    return nbformat.v4.new_code_cell(source, metadata=meta)


def write(folder, cells):
    path = folder / "99_draws" / "99_draws.ipynb"
    path.parent.mkdir(parents=True)
    nbformat.write(nbformat.v4.new_notebook(cells=cells), path)
    return path


def notebook(folder):
    """A solution notebook: an answer 1e-7 off in relative terms, a fair test, and an unfair one."""
    return write(folder, [cell("import numpy as np"), cell("def twice(x):\n    return 2.0 * x * (1 + 1e-7)", "answer"),
                          cell(MARGIN, "fair_test", True), cell(UNFAIR, "unfair_test", True)])


@pytest.mark.slow
def test_seeded_draws_find_the_unfair_test_reproducibly_and_measure_margins(tmp_path):
    path = notebook(tmp_path)
    result = run_draws(path, DRAWS, seed=3)
    fair, unfair = result.cells
    assert result.errors == [] and result.observable
    # the failing runs, computed independently from the seeding rule (seed, cell index, run, call)
    expected = [run + 1 for run in range(DRAWS)
                if np.random.default_rng(np.random.SeedSequence([3, 3, run, 1])).uniform() >= 0.7]
    assert expected, "the seed must give at least one unlucky draw"
    assert [r for r, _ in unfair.failures] == expected
    assert all("an unlucky draw" in why for _, why in unfair.failures)
    assert fair.failures == []
    # |2x(1+1e-7) - 2x| / (1e-8 + 1e-6 * 2x) = 2e-7 x / (1e-8 + 2e-6 x) for x in [0.5, 1]: 0.0990 to 0.0995
    assert 0.0990 <= fair.worst_margin <= 0.0996
    again = run_draws(path, DRAWS, seed=3).cells
    assert again[1].failures == unfair.failures and again[0].runs == fair.runs


@pytest.mark.slow
def test_a_test_cell_is_judged_as_the_grader_judges_it(tmp_path):
    """The grader (tsidedu.instructor.verdict) runs a test cell in a namespace of its own: the lecture's own
    values rebuilt by their assignment, nothing the test binds left in the notebook, its stderr not an error."""
    path = write(tmp_path, [
        cell("motor = [1.0, 2.0]"),
        cell("def twice(x):\n    return 2.0 * x", "answer"),
        cell("motor.append(3.0)"),                             # a worked example changes the lecture's value
        cell("import sys\nprint('a warning', file=sys.stderr)\nassert motor == [1.0, 2.0], motor\nseen = twice(1)",
             "own_value_test", True),
        cell("assert 'seen' not in globals(), 'a test binding reached the notebook'", "no_leak_test", True),
        cell("total = seen + 1"),                               # reads a name only a test bound: raises, as graded
        cell("assert total", "reads_total_test", True)])
    result = run_draws(path, 2, seed=0)
    assert [(c.grade_id, c.failures) for c in result.cells[:2]] == [("own_value_test", []), ("no_leak_test", [])]
    assert result.errors == [(5, "NameError: name 'seen' is not defined")]
    assert [why.split(":")[0] for _, why in result.cells[2].failures] == ["NameError", "NameError"]


def test_only_the_cells_a_judge_reads_from_run():
    cells = [cell("import numpy as np\nimport matplotlib.pyplot as plt"),      # 0 kept: np, read by 2 and 7
             cell("G = 9.81\nparams = []"),                                   # 1 kept: G, read by 2's body
             cell("def fall(t):\n    return 0.5 * G * t**2", "answer"),        # 2 answer
             cell("plt.plot(np.arange(3), fall(np.arange(3)))"),              # 3 skipped: a plot
             cell("%matplotlib inline\nshown = fall(2.0)\nprint(shown)"),      # 4 skipped: binds shown, unread
             cell("params.append(3.0)"),                                      # 5 kept: changes params in place
             cell("def broken(:"),                                            # 6 kept: does not parse
             cell("assert np.isclose(fall(1.0), 4.905)\nassert params", "fall_test", True)]   # 7 test
    assert cells_to_run(nbformat.v4.new_notebook(cells=cells)) == [0, 1, 2, 5, 6, 7]


ASSIGNMENTS = course.load(REPO / "course").assignments


@pytest.mark.slow
@pytest.mark.parametrize("lecture", ASSIGNMENTS)
def test_every_hidden_test_passes_five_seeded_draws(lecture, capsys):
    """CI's fixed-seed run (``tsidedu validate --draws 5 --seed 0 NN_name``), each lecture's figures in the log."""
    rc = main(["validate", "--draws", "5", "--seed", "0", "--course", str(REPO / "course"), lecture])
    out = capsys.readouterr().out
    head = next(line for line in out.splitlines() if line.startswith(f"{lecture}: "))
    with capsys.disabled():
        print(f"\n    {head}", end="")
    assert rc == 0, out
    cells = int(head.split()[1])
    assert cells == len(graded_cells(nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", 4)))
    assert out.count(" 5/5 pass") == cells, out


def test_bad_draws_are_clear_errors(tmp_path):
    path = notebook(tmp_path)
    with pytest.raises(ValueError, match="draws must be a positive integer"):
        run_draws(path, 0)
    with pytest.raises(ValueError, match="seed must be None or a non-negative integer"):
        run_draws(path, 2, seed=-1)
    with pytest.raises(SystemExit):
        main(["validate", "--draws", "0"])
    with pytest.raises(SystemExit, match="--seed goes with --draws"):
        main(["validate", "--seed", "1", "--course", str(REPO / "course"), "01_dc_motor"])
