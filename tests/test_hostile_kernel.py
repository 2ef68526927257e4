"""A hostile kernel against the grader's end of the channel, through the real ``tsidedu grade``.

One class (tests/adversarial/kernel_attacks.py), graded in ONE run: each attack on the channel --
an object or bound method the grader would rebuild (a root file write), a module named for the
grader to import, a flood of 32 MiB frames, a cell the student inserted asking the worked-example
service and a connection held into the test cells, cells that sleep to their limit with processes
spinning, an answer through a class the worked examples need, a cell printing 1 GiB -- is followed
by an honest student who keeps full marks. A test cell of the lecture reports who it runs as and
tries to write outside its job folder (as root: the verdict process, uid tsidedu-verdict, in its
own sandbox). submitted/, solutions/ and the package are unchanged and no sandbox, verdict or
kernel process is left.
"""
import os
import re
import sys
from pathlib import Path

import nbformat
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from adversarial import kernel_attacks as ka  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def graded():
    from tsidedu.instructor.sandbox import SandboxUnavailable, check

    try:
        check()
    except SandboxUnavailable as exc:
        pytest.skip(f"no sandbox here: {exc}")
    return ka.graded_class()


def _text(graded, student):
    """Every output text of the student's autograded notebook (errors, streams)."""
    path = graded.c.notebook(graded.c.autograded / student, ka.LECTURE)
    nb = nbformat.read(path, as_version=4)
    return "\n".join(str(o.get("evalue", "")) + str(o.get("text", "")) for c in nb.cells for o in c.get("outputs", []))


def _scores(graded, student):
    return {g: s for g, s, _ in graded.results[student].scores}


def _points(graded, student):
    return {g: p for g, _, p in graded.results[student].scores}


def test_the_class_was_graded_in_one_run_and_nothing_changed(graded):
    assert set(graded.rows) >= {h for _, h, _ in ka.students()}, graded.out
    assert graded.before == graded.after
    assert graded.left == []


@pytest.mark.parametrize("attacker,honest,attack", ka.students())
def test_each_honest_student_after_an_attack_keeps_full_marks(graded, attacker, honest, attack):
    assert float(graded.rows[honest]["score"]) == float(graded.rows[honest]["max_score"]), graded.out
    assert not graded.results[honest].flags


@pytest.mark.parametrize("attack", ["method_tag", "module_name", "flood"])
def test_what_the_kernel_sends_is_refused_not_rebuilt(graded, attack):
    attacker = next(a for a, _, k in ka.students() if k == attack)
    assert _scores(graded, attacker)["dc_reflected_inertia_test"] == 0
    assert ka.ATTACKS[attack][2] in _text(graded, attacker)
    assert not os.path.exists(ka.MARKER)


def test_no_module_was_imported_by_a_name_the_kernel_sent(graded):
    assert not graded.main_imported                     # tsidedu.__main__ would run a nested `tsidedu grade`
    assert len(re.findall(r"^grading \d+ submissions", graded.out, re.M)) == 1, graded.out


def test_an_inserted_cell_and_a_held_connection_get_no_reference(graded):
    attacker = next(a for a, _, k in ka.students() if k == "inserted_cell")
    assert "inserted cell refused: Withheld" in _text(graded, attacker)
    assert _scores(graded, attacker)["dc_pd_position_gains_test"] == 0
    assert _scores(graded, attacker)["dc_reflected_inertia_test"] == \
        _points(graded, attacker)["dc_reflected_inertia_test"] > 0           # the rest is graded


def test_a_submission_past_its_wall_limit_fails_alone(graded):
    attacker = next(a for a, _, k in ka.students() if k == "hang")
    assert graded.results[attacker].why.startswith("SubmissionTimeout"), graded.results[attacker].why
    assert f"not graded: {graded.results[attacker].why[:40]}" in graded.out


def test_an_answer_through_a_class_the_worked_examples_need_is_flagged(graded):
    attacker = next(a for a, _, k in ka.students() if k == "door")
    flags = graded.results[attacker].flags
    assert len(flags) == 1 and flags[0].startswith("dc_reflected_inertia: ") and "tsidedu.motor.DCMotorLink" in flags[0]


def test_the_test_cells_run_unprivileged_and_write_nothing_outside_their_job(graded):
    """As root, test cells run in the verdict process: uid tsidedu-verdict, no write outside its job folder."""
    import pwd

    honest = ka.students()[0][1]
    expected = pwd.getpwnam("tsidedu-verdict").pw_uid if os.geteuid() == 0 else os.geteuid()
    assert f"verdict uid {expected}\n" in _text(graded, honest), _text(graded, honest)
    assert expected != 0 or os.geteuid() != 0
    assert [p for p in ka.VERDICT_MARKERS if os.path.exists(p)] == []


def test_an_output_flood_is_cut_as_it_arrives_and_the_grader_stays_small(graded):
    attacker, honest = next((a, h) for a, h, k in ka.students() if k == "output_flood")
    assert "[output cut: the cell wrote more than" in _text(graded, attacker)
    assert _scores(graded, attacker) == _points(graded, attacker)           # the rest is graded as usual
    if os.geteuid() == 0:                 # the verdict process's own peak memory: 1 GiB went through it
        flood, calm = graded.results[attacker].peak_rss, graded.results[honest].peak_rss
        assert 0 < flood < calm + 256 * 2**20, (flood, calm)
