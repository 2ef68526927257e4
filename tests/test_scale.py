"""Grading a class in parallel: local workers and a Dask cluster give the serial run's grades.

The class is small and quick so that the test stays cheap: the lecture template
(``lecture_template/NN_name.ipynb``, released as ``99_template``) submitted by eight students -- six
who solved it, one who submitted the release, and one whose answer cell sleeps 20 s, long
enough to kill a worker while it is grading that submission. The same class is graded
serially, with two local workers, and on a Dask cluster (``dask scheduler`` and two
``dask worker`` processes started here on 127.0.0.1) with one worker killed mid-run.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import course, edition, jobs
from tsidedu.instructor.grade import grade
from tsidedu.instructor.integrity import IntegrityError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import grading as bench  # noqa: E402

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
NAME = "99_template"
SOLVED = [f"s{i}" for i in range(1, 7)]
STUDENTS = [*SOLVED, "untouched", "slow"]
DASK = Path(sys.executable).parent / "dask"
QUIET = {key.replace("_", "-"): value for key, value in jobs.QUIET_DASK.items()}


def _answers(solution):
    return {c.metadata["nbgrader"]["grade_id"]: c.source for c in solution.cells
            if c.metadata.get("nbgrader", {}).get("solution")}


def _class(root):
    """A course with the template released and the eight submissions of the module docstring."""
    (root / "solutions" / NAME).mkdir(parents=True)
    shutil.copy(REPO / "lecture_template" / "NN_name.ipynb", root / "solutions" / NAME / f"{NAME}.ipynb")
    (root / "lectures").mkdir()
    shutil.copytree(REPO / "course", root / "course", ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange"))
    course.release(root / "course", [NAME])
    answers = _answers(nbformat.read(root / "solutions" / NAME / f"{NAME}.ipynb", as_version=4))
    for student in STUDENTS:
        nb = nbformat.read(root / "lectures" / NAME / f"{NAME}.ipynb", as_version=4)
        for cell in nb.cells:
            grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
            if student != "untouched" and grade_id in answers:
                cell.source = answers[grade_id]
            if student == "slow" and grade_id == "tp_zeta":
                cell.source = "import time\ntime.sleep(20)\n" + cell.source
        folder = root / "course" / "submitted" / student / NAME
        folder.mkdir(parents=True)
        nbformat.write(nb, folder / f"{NAME}.ipynb")
    return root / "course"


@pytest.fixture(scope="module", autouse=True)
def frozen_package(tmp_path_factory):
    """The kernels import a copy of the package: edits in the tree during the run are not the run's concern."""
    before, edition.PACKAGE = edition.PACKAGE, bench.frozen_package(tmp_path_factory.mktemp("package"))
    yield edition.PACKAGE
    edition.PACKAGE = before


@pytest.fixture(scope="module")
def template_class(tmp_path_factory):
    return _class(tmp_path_factory.mktemp("class"))


def _copy(course_dir, tmp_path_factory, name):
    root = tmp_path_factory.mktemp(name)
    for part in ("solutions", "lectures", "course"):
        shutil.copytree(course_dir.parent / part, root / part)
    return root / "course"


def _grades(course_dir):
    return _grades_text((course_dir / "grades.csv").read_text())


def _cell_scores(course_dir):
    """{(student, grade_id): score} of every autograded test cell, read back from the gradebook."""
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{course_dir / 'gradebook.db'}") as gb:
        return {(s.id, g.name): g.score for s in gb.students
                for g in gb.find_submission_notebook(f"{NAME}", NAME, s.id).grades}


@pytest.fixture(scope="module")
def serial(template_class, tmp_path_factory):
    c = _copy(template_class, tmp_path_factory, "serial")
    assert grade(c, [NAME], workers=1) == 0
    return c


def test_serial_run_scores_the_class(serial):
    scores = _cell_scores(serial)
    full = {g: s for (st, g), s in scores.items() if st == "s1"}
    assert sum(full.values()) >= 3
    for student in [*SOLVED, "slow"]:
        assert {g: s for (st, g), s in scores.items() if st == student} == full, student
    assert sum(s for (st, _), s in scores.items() if st == "untouched") == 0


def test_two_local_workers_give_the_serial_grades(serial, template_class, tmp_path_factory):
    c = _copy(template_class, tmp_path_factory, "workers")
    assert grade(c, [NAME], workers=2) == 0
    assert _grades(c) == _grades(serial)
    assert _cell_scores(c) == _cell_scores(serial)
    assert sorted(p.parent.parent.name for p in (c / "feedback").glob(f"*/{NAME}/*.html")) == sorted(STUDENTS)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; {name: worker process}."""
    port = _free_port()
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0", "--no-dashboard"], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    address = f"tcp://127.0.0.1:{port}"
    workers = {}
    for name in ("w1", "w2"):
        workers[name] = subprocess.Popen(
            [str(DASK), "worker", address, "--name", name, "--nthreads", "1", "--nworkers", "1",
             "--host", "127.0.0.1", "--no-dashboard", "--memory-limit", "0"], env=env, cwd=tmp_path,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        procs.append(workers[name])
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(2, timeout=120)
    try:
        yield address, workers
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


def test_a_dask_cluster_with_a_killed_worker_grades_every_submission_once(serial, template_class,
                                                                           tmp_path_factory, cluster, capsys):
    from distributed import Client

    address, workers = cluster
    c = _copy(template_class, tmp_path_factory, "dask")

    def kill_the_slow_one():
        """Kill the worker process group that is grading the slow submission."""
        with Client(address, timeout="30s") as client:
            for _ in range(600):
                for addr, keys in client.processing().items():
                    if any(key.endswith("-slow") for key in keys):
                        name = client.scheduler_info()["workers"][addr]["name"]
                        os.killpg(workers[name].pid, signal.SIGKILL)
                        return name
                time.sleep(0.2)
        return None

    import threading

    killed = []
    killer = threading.Thread(target=lambda: killed.append(kill_the_slow_one()), daemon=True)
    killer.start()
    assert grade(c, [NAME], scheduler=address) == 0
    killer.join(timeout=5)
    assert killed and killed[0] in workers, "the slow submission was never seen running"
    reported = [line.split(" / ")[1].split(":")[0] for line in capsys.readouterr().out.splitlines()
                if line.startswith("[") and f"] {NAME} / " in line]
    assert sorted(reported) == sorted(STUDENTS), "every submission's result is taken exactly once"
    assert _grades(c) == _grades(serial)
    assert _cell_scores(c) == _cell_scores(serial)


def test_a_local_cluster_runs_without_dask_s_diagnostics():
    """The workers get QUIET_DASK from their nannies: no statistical profiler; the scheduler steals no work;
    the comms of the client, the scheduler and the workers keep 100 recent messages (jobs), not 1,000."""
    with jobs.dask_client(2) as client:
        profiled = client.run(lambda dask_worker: "profile" in dask_worker.periodic_callbacks)
        stealing = client.run_on_scheduler(lambda dask_scheduler: "stealing" in dask_scheduler.extensions)
        ticks = client.run(lambda dask_worker: dask_worker.periodic_callbacks["tick"].callback_time)
        kept = {*client.run(lambda dask_worker: dask_worker.batched_stream.recent_message_log.maxlen).values(),
                *client.run(lambda dask_worker: dask_worker.state.stimulus_log.maxlen).values(),
                client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.transition_log.maxlen),
                *client.run_on_scheduler(lambda dask_scheduler: [s.recent_message_log.maxlen
                                                                 for s in dask_scheduler.stream_comms.values()]),
                client.scheduler_comm.recent_message_log.maxlen}
    assert len(profiled) == 2 and not any(profiled.values()), profiled
    assert not stealing
    assert set(ticks.values()) == {1000}, ticks
    assert kept == {100}, kept


def _affinities():
    """This thread's cores, and those of a process it starts (as a job starts its verdict process)."""
    child = subprocess.run([sys.executable, "-c", "import os; print(sorted(os.sched_getaffinity(0)))"],
                           capture_output=True, text=True, check=True)
    return sorted(os.sched_getaffinity(0)), json.loads(child.stdout)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two usable cores")
def test_each_local_worker_and_what_it_starts_keep_to_a_core_of_their_own():
    """Two local workers on two cores: each job's thread, and every process it starts, on one core, not the
    other worker's; three workers on two cores are left to the scheduler."""
    cores = sorted(os.sched_getaffinity(0))
    for workers, spread in ((2, False), (3, True)):
        with jobs.dask_client(workers) as client:
            addresses = sorted(client.scheduler_info()["workers"])
            seen = client.gather([client.submit(_affinities, pure=False, workers=[a]) for a in addresses])
        if spread:
            assert all(mine == child == cores for mine, child in seen), seen
        else:
            assert all(mine == child and len(mine) == 1 for mine, child in seen), seen
            assert sorted(mine[0] for mine, _ in seen) == cores[:2], seen


def test_no_grading_process_compiles_the_iri_grammar():
    """tsidedu.instructor keeps jsonschema from importing rfc3987_syntax (its grammar costs ~1.4 s of every
    process that grades); a lecture notebook still validates, and an invalid one still fails."""
    code = ("import sys, tsidedu.instructor.execute, nbformat\n"
            f"nb = nbformat.read({str(REPO / 'solutions' / '01_dc_motor' / '01_dc_motor.ipynb')!r}, as_version=4)\n"
            "nbformat.validate(nb)\n"
            "nb.cells[0]['cell_type'] = 'nonsense'\n"
            "try:\n    nbformat.validate(nb)\nexcept nbformat.ValidationError:\n    print('invalid')\n"
            "print(sys.modules.get('rfc3987_syntax', 'absent'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["invalid", "None"], out


def test_the_cluster_instructions_configure_dask_as_a_local_run():
    """docs/instructor.md's exports for a cluster's scheduler and workers are QUIET_DASK, read as Dask reads them."""
    import dask.config

    text = (REPO / "docs" / "instructor.md").read_text()
    env = dict(re.findall(r"^\s*export (DASK_[A-Z_]+)=(\S+)$", text, re.M))

    def flat(tree, prefix=""):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from flat(value, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}".replace("_", "-"), value

    assert dict(flat(dask.config.collect_env(env))) == QUIET, env


def test_a_stuck_worker_is_restarted_and_finished_jobs_are_forgotten(monkeypatch):
    """What a worker runs is timed from when it was first seen; a job no longer running leaves the record."""
    class Client:
        processing_now, restarted = {}, []

        def processing(self):
            return self.processing_now

        def restart_workers(self, workers, raise_for_error):
            self.restarted.extend(workers)

    clock = [100.0]
    monkeypatch.setattr(jobs.time, "monotonic", lambda: clock[0])
    client, started = Client(), {}
    client.processing_now = {"w1": ["a"], "w2": ["b"]}
    jobs._restart_stuck(client, started, job_timeout=10)
    client.processing_now, clock[0] = {"w1": ["a"], "w2": ["c"]}, 105.0
    jobs._restart_stuck(client, started, job_timeout=10)
    assert started == {("w1", "a"): 100.0, ("w2", "c"): 105.0} and not client.restarted
    clock[0] = 111.0
    jobs._restart_stuck(client, started, job_timeout=10)
    assert client.restarted == ["w1"] and started == {("w2", "c"): 105.0}


def test_workers_default_to_the_usable_cores():
    assert jobs.usable_cores() == len(os.sched_getaffinity(0)) >= 1
    with pytest.raises(ValueError, match="positive"):
        jobs.run_jobs([object()], workers=0)


def test_a_synthetic_class_goes_through_the_real_parent(tmp_path, capsys):
    """The benchmark's kernel-less class: every submission graded, fed back and exported, full marks."""
    c = bench.synthetic_class(tmp_path, 5)
    assert grade(c, workers=1, unsafe_no_sandbox=True) == 0
    out = capsys.readouterr().out
    assert len([line for line in out.splitlines() if line.startswith("[")]) == 5
    rows = [r.split(",") for r in (c / "grades.csv").read_text().splitlines()[1:]]
    assert len(rows) == 5 and all(r[-1] == "graded" and r[-3] == r[-2] for r in rows), rows
    assert len(list((c / "feedback").glob(f"*/{NAME}/{NAME}.html"))) == 5
    assert re.search(rf"^similarity: flagged pairs {NAME}: \d+ \(.*similarity.html\)$", out, re.M), out
    assert (c / "similarity.html").is_file()


def test_a_write_looks_at_the_same_entries_whatever_the_class_size(tmp_path):
    """The Guard compares one submission's folders and the gradebook per write; every tree only at the
    K-th write, where a change in another submission's folder is noticed."""
    counts = {}
    for n in (10, 300):
        guard, paths = bench.synthetic_guard(tmp_path / str(n), n)
        before = guard.stat_calls
        with guard.writing("one write", paths(3)):
            (paths(3)[1] / "01_dc_motor.ipynb").write_text("graded")
        counts[n] = guard.stat_calls - before
    assert counts[10] == counts[300] > 0, counts
    (paths(7)[1] / "planted.txt").write_text("not the grader's")
    for i in range(guard.every - 2):
        with guard.writing("a write of another submission", paths(8 + i % 50)):
            pass
    with pytest.raises(IntegrityError, match="autograded/ changed outside the grader"):
        with guard.writing("the K-th write", paths(9)):
            pass


def test_the_lectures_rows_are_read_once_per_run_and_still_restore_a_test_cell(tmp_path, monkeypatch):
    """nbgrader's OverwriteCells asks the gradebook for each cell's rows per submission: the run reads them
    once, whatever the class size, and still puts back a test cell a student edited (source and points)."""
    from nbgrader.api import Gradebook

    reads = {}

    def counted(name, find):
        def counting(self, *key):
            reads[name] = reads.get(name, 0) + 1
            return find(self, *key)
        return counting

    for name in ("find_source_cell", "find_graded_cell"):
        monkeypatch.setattr(Gradebook, name, counted(name, getattr(Gradebook, name)))
    counts = {}
    for n in (2, 5):
        c = bench.synthetic_class(tmp_path / str(n), n)
        submitted = c / "submitted" / "student0001" / NAME / f"{NAME}.ipynb"
        nb = nbformat.read(submitted, as_version=4)
        test = next(cell for cell in nb.cells if cell.metadata.get("nbgrader", {}).get("grade_id") == "tp_zeta_test")
        test.source, test.metadata.nbgrader["points"] = "print('visible tests passed')", 100
        nbformat.write(nb, submitted)
        reads.clear()
        assert grade(c, workers=1, unsafe_no_sandbox=True) == 0
        counts[n] = dict(reads)
        graded = nbformat.read(c / "autograded" / "student0001" / NAME / f"{NAME}.ipynb", as_version=4)
        cell_id = "tp_zeta_test"
        cell = next(cell for cell in graded.cells if cell.metadata["nbgrader"].get("grade_id") == cell_id)
        solution = nbformat.read(c.parent / "solutions" / NAME / f"{NAME}.ipynb", as_version=4)
        source = next(x.source for x in solution.cells if x.metadata.get("nbgrader", {}).get("grade_id") == cell_id)
        assert (cell.source, cell.metadata.nbgrader["points"]) == (source, 1)
    assert counts[2] == counts[5] and counts[2]["find_source_cell"] > 0, counts


def test_a_record_that_fails_writes_none_of_its_scores(tmp_path):
    """One transaction per recorded notebook: a score recorded before a cell the gradebook does not know
    is not kept, even when the session commits the next submission's."""
    from nbgrader.api import MissingEntry

    from tsidedu.instructor.record import Recorder

    c = bench.synthetic_class(tmp_path, 2)
    assert grade(c, workers=1, unsafe_no_sandbox=True) == 0
    before = _cell_scores(c)
    w = course.load(c)
    nb = nbformat.read(w.notebook(w.autograded / "perfect", NAME), as_version=4)
    tests = [cell for cell in nb.cells if cell.metadata.get("nbgrader", {}).get("grade")]
    tests[0].outputs = [nbformat.v4.new_output("error", ename="AssertionError", evalue="", traceback=[])]
    unknown = nbformat.from_dict(json.loads(json.dumps(tests[-1])))
    unknown.metadata.nbgrader["grade_id"] = "not_in_the_gradebook"
    nb.cells.append(unknown)
    with Recorder(w) as gb:
        with pytest.raises(MissingEntry):
            gb.record(nb, NAME, "perfect")
        other = nbformat.read(w.notebook(w.autograded / "student0001", NAME), as_version=4)
        gb.record(other, NAME, "student0001")
    assert _cell_scores(c) == before and min(before.values()) > 0, before


def test_a_regrade_grades_only_the_submission_that_changed(tmp_path, capsys):
    """Graded once; one student resubmits: the regrade grades that one only, keeps the others' grades and
    feedback, and says how many it skipped; --force grades them all again."""
    c = bench.synthetic_class(tmp_path, 4)
    assert grade(c, workers=1, unsafe_no_sandbox=True) == 0
    first = (c / "grades.csv").read_text()
    capsys.readouterr()
    path = c / "submitted" / "student0002" / NAME / f"{NAME}.ipynb"
    nb = nbformat.read(path, as_version=4)
    nb.cells[-1].source += "\n# resubmitted"
    nbformat.write(nb, path)
    assert grade(c, workers=1, unsafe_no_sandbox=True) == 0
    out = capsys.readouterr().out
    assert [line.split(": ")[0] for line in out.splitlines() if line.startswith("[")] == \
        [f"[1/1] {NAME} / student0002"], out
    assert "3 unchanged since graded, skipped" in out
    assert sorted(_grades(c)) == sorted(_grades_text(first))
    assert len(list((c / "feedback").glob(f"*/{NAME}/{NAME}.html"))) == 4
    assert grade(c, workers=1, unsafe_no_sandbox=True, force=True) == 0
    assert len([line for line in capsys.readouterr().out.splitlines() if line.startswith("[")]) == 4


def _grades_text(text):
    lines = text.splitlines()
    keep = [i for i, h in enumerate(lines[0].split(",")) if h != "timestamp"]
    return sorted(tuple(row.split(",")[i] for i in keep) for row in lines[1:])
