"""tsidedu validate --draws: failures over many seeded draws found and reproducible, margins measured, the cheap
lectures' hidden tests fair to their solutions over 5 fixed-seed draws each."""
from pathlib import Path

import nbformat
import numpy as np
import pytest

from tsidedu.cli import main
from tsidedu.instructor.course import graded_cells
from tsidedu.instructor.draws import run_draws

REPO = Path(__file__).resolve().parents[1]
DRAWS = 20
UNFAIR = ("from tsidedu.grading import random_state\n"
          "assert random_state().uniform() < 0.7, 'an unlucky draw'")
MARGIN = ("from tsidedu.grading import check_function, random_inputs, random_state\n"
          "check_function(twice, lambda x: 2.0 * x, random_inputs(random_state(), 4, x=(0.5, 1.0)),\n"
          "               rtol=1e-6, atol=1e-8)")


def notebook(folder):
    """A solution notebook: an answer 1e-7 off in relative terms, a fair test, and an unfair one."""
    def cell(source, gid=None, test=False):
        meta = {"nbgrader": {"grade": test, "solution": not test, "grade_id": gid, "points": 1}} if gid else {}
        return nbformat.v4.new_code_cell(source, metadata=meta)

    nb = nbformat.v4.new_notebook(cells=[cell("import numpy as np"),
                                         cell("def twice(x):\n    return 2.0 * x * (1 + 1e-7)", "answer"),
                                         cell(MARGIN, "fair_test", True), cell(UNFAIR, "unfair_test", True)])
    path = folder / "99_draws" / "99_draws.ipynb"
    path.parent.mkdir(parents=True)
    nbformat.write(nb, path)
    return path


@pytest.mark.slow
def test_seeded_draws_find_the_unfair_test_reproducibly_and_measure_margins(tmp_path):
    path = notebook(tmp_path)
    (fair, unfair), errors, observable, _ = run_draws(path, DRAWS, seed=3)
    assert errors == [] and observable
    # the failing runs, computed independently from the seeding rule (seed, cell index, run, call)
    expected = [run + 1 for run in range(DRAWS)
                if np.random.default_rng(np.random.SeedSequence([3, 3, run, 1])).uniform() >= 0.7]
    assert expected, "the seed must give at least one unlucky draw"
    assert [r for r, _ in unfair.failures] == expected
    assert all("an unlucky draw" in why for _, why in unfair.failures)
    assert fair.failures == []
    # |2x(1+1e-7) - 2x| / (1e-8 + 1e-6 * 2x) = 2e-7 x / (1e-8 + 2e-6 x) for x in [0.5, 1]: 0.0990 to 0.0995
    assert 0.0990 <= fair.worst_margin <= 0.0996
    again = run_draws(path, DRAWS, seed=3)[0]
    assert again[1].failures == unfair.failures and again[0].runs == fair.runs


#: the lectures whose hidden tests CI runs over 5 seeded draws: the cheap ones (about 45 s each on a loaded
#: 2-core machine); 03-07 cost 2-5 min each (simulations), see `make draws` in docs/instructor.md
CI_LECTURES = ("00_trajectories", "01_dc_motor", "02_second_order")


@pytest.mark.slow
def test_the_hidden_tests_of_the_cheap_lectures_pass_five_seeded_draws(capsys):
    """CI's fixed-seed run (``tsidedu validate --draws 5 --seed 0`` on :data:`CI_LECTURES`)."""
    rc = main(["validate", "--draws", "5", "--seed", "0", "--course", str(REPO / "course"), *CI_LECTURES])
    out = capsys.readouterr().out
    assert rc == 0, out
    for lecture in CI_LECTURES:
        head = next(line for line in out.splitlines() if line.startswith(f"{lecture}: "))
        cells = int(head.split()[1])
        assert cells == len(graded_cells(nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", 4)))
    assert out.count(" 5/5 pass") == sum(int(line.split()[1]) for line in out.splitlines()
                                          if line.split(":")[0] in CI_LECTURES), out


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
