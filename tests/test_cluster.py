"""A grading job is self-contained and fails closed (tsidedu.instructor.bundle).

The unit tests hand ``execute_submission`` jobs whose lecture bundle is missing, altered, another
lecture's or without a withheld package: none is executed, each says why (no kernel starts). The
cluster test grades a small 02 class on a ``dask scheduler`` and ``dask worker`` started from a
virtual environment in another temporary folder -- the main environment's packages hard-linked
into it, ``tsidedu`` installed there non-editable from a copy of the package's sources
(``pip install --no-deps --no-build-isolation --no-index``), so the worker has no checkout and no
``solutions/`` beside its package -- and compares it with a local run of the same submissions: the
same grades, the perfect student full marks, the student whose ``overshoot`` calls the lecture's
reference 0 on that exercise.
"""

import contextlib
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import bundle
from tsidedu.instructor.course import execution_config, load
from tsidedu.instructor.execute import Job, execute_submission
from tsidedu.instructor.grade import grade

sys.path.insert(0, str(Path(__file__).resolve().parent))
from instructor_course import course as make_course  # noqa: E402
from instructor_course import solution_answers, submit  # noqa: E402

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
LECTURE = "02_second_order"
CHEAT = ("def overshoot(zeta):\n"
         "    from tsidedu.response import overshoot as the_reference\n"
         "    return the_reference(zeta)\n")


@pytest.fixture(scope="module")
def lecture_bundle():
    c = load(REPO / "course")
    return bundle.build(LECTURE, c.source, execution_config(c))


def _job(lecture_bundle, **change):
    notebook = (REPO / "solutions" / LECTURE / f"{LECTURE}.ipynb").read_bytes()
    return Job(**{"assignment": LECTURE, "student": "s", "notebook": notebook, "bundle": lecture_bundle, **change})


def _refused(job):
    result = execute_submission(job)
    assert not result.notebook and not result.scores and not result.feedback
    return result.why


def test_a_bundle_is_the_same_bytes_every_build(lecture_bundle):
    again = bundle.build(LECTURE, load(REPO / "course").source, execution_config(load(REPO / "course")))
    assert again == lecture_bundle
    assert bundle.refusal(_job(lecture_bundle)) == ""
    facts = bundle.facts(lecture_bundle)
    assert "tsidedu.response.overshoot" in facts["withheld"]
    assert "tsidedu.response.overshoot" not in facts["granted"]["so_overshoot_test"]   # graded against it


def test_a_job_without_a_bundle_is_not_executed(lecture_bundle):
    assert "carries no lecture bundle" in _refused(_job(lecture_bundle, bundle=None))


@pytest.mark.parametrize("change", [{"package": b"PK\x05\x06" + bytes(18)}, {"sha256": "0" * 64},
                                    {"source": b'{"lecture": "02_second_order"}'}, {"settings": b"{}"}])
def test_a_bundle_that_does_not_match_its_digest_is_not_executed(lecture_bundle, change):
    assert "does not match its SHA-256" in _refused(_job(lecture_bundle, bundle=dataclasses.replace(lecture_bundle,
                                                                                                     **change)))


def test_another_lectures_bundle_is_not_executed(lecture_bundle):
    assert f"carries the bundle of '{LECTURE}'" in _refused(_job(lecture_bundle, assignment="01_dc_motor"))


def test_a_bundle_without_a_withheld_package_is_not_executed(lecture_bundle):
    b = lecture_bundle
    empty = bundle.LectureBundle(LECTURE, b"", b.source, b.settings, bundle.digest(LECTURE, b"", b.source, b.settings))
    assert "has no withheld package" in _refused(_job(b, bundle=empty))


def test_a_job_may_not_override_its_lectures_sandbox_settings(lecture_bundle):
    why = _refused(_job(lecture_bundle, config={"SandboxedKernelManager": {"memory": 2**40}}))
    assert "overrides its lecture's settings (SandboxedKernelManager)" in why


def test_the_verdict_preprocessor_refuses_to_run_without_its_lectures_facts(tmp_path):
    from traitlets.config import Config

    from tsidedu.instructor.preprocessors import NotGraded
    from tsidedu.instructor.runner import run_chain

    nb = nbformat.read(REPO / "solutions" / LECTURE / f"{LECTURE}.ipynb", as_version=4)
    (tmp_path / LECTURE).mkdir()
    with pytest.raises(NotGraded, match="no lecture bundle of '02_second_order'"):
        run_chain(nb, ("tsidedu.instructor.preprocessors.VerdictExecute",), Config(), tmp_path / LECTURE)


# --- a worker without a checkout --------------------------------------------------------------

def _site_packages(prefix):
    return Path(prefix) / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"


@pytest.fixture(scope="module")
def worker_machine(tmp_path_factory):
    """A virtual environment in another folder: the environment's packages, ``tsidedu`` installed non-editable."""
    root = tmp_path_factory.mktemp("worker-machine")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = _site_packages(venv)
    shutil.rmtree(site)
    try:            # the main environment's files (packages, jupyter's data), hard-linked, not copied
        subprocess.run(["cp", "-al", str(_site_packages(sys.prefix)), str(site)], check=True, capture_output=True)
        for data in ("share", "etc"):
            if (Path(sys.prefix) / data).is_dir():
                subprocess.run(["cp", "-al", str(Path(sys.prefix) / data), str(venv / data)], check=True,
                               capture_output=True)
    except subprocess.CalledProcessError as error:
        pytest.skip(f"cannot hard-link the environment into {root}: {error.stderr.decode()[:200]}")
    for editable in [*site.glob("__editable__*"), *site.glob("tsidedu-*.dist-info")]:
        (shutil.rmtree if editable.is_dir() else os.unlink)(editable)
    source = root / "src"
    shutil.copytree(REPO / "tsidedu", source / "tsidedu", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, source / name)
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--no-index", "--no-compile", str(source)], check=True, cwd=root, capture_output=True)
    shutil.rmtree(source)
    for folder in (root, venv):
        os.chmod(folder, 0o755)            # the sandboxed kernels and the verdict user read the environment
    return venv


@pytest.fixture(scope="module")
def cluster(worker_machine):
    """``dask scheduler`` and one ``dask worker`` of the worker machine's environment on 127.0.0.1."""
    python = str(worker_machine / "bin" / "python")
    home = worker_machine.parent
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "DASK_"))}
    env.update(PATH=f"{worker_machine / 'bin'}:/usr/bin:/bin", DASK_LOGGING__DISTRIBUTED="error")
    file = home / "scheduler.json"
    procs = [subprocess.Popen([python, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(file)], env=env, cwd=home,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        for _ in range(600):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        procs.append(subprocess.Popen(
            [python, "-m", "distributed.cli.dask_worker", address, "--name", "checkoutless", "--nthreads", "1",
             "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", "--memory-limit", "0"],
            env=env, cwd=home, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=120)
            probe = client.run(eval, "(__import__('tsidedu').__file__, __import__('sys').prefix)")
        yield address, next(iter(probe.values()))
    finally:
        for p in procs:                           # each started here, stopped by its process group
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _class(tmp):
    tmp.mkdir()
    c = make_course(tmp, [LECTURE])
    submit(c, "perfect", LECTURE, solution_answers(LECTURE))
    submit(c, "cheat", LECTURE, {**solution_answers(LECTURE), "so_overshoot": CHEAT})
    return c


def _cell_scores(c):
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{c.root / 'gradebook.db'}") as gb:
        return {(s.id, g.name): (g.score, g.max_score) for s in gb.students
                for g in gb.find_submission_notebook(LECTURE, LECTURE, s.id).grades}


def test_a_worker_without_a_checkout_grades_as_a_local_run_and_withholds_the_references(cluster, tmp_path,
                                                                                        monkeypatch):
    from tsidedu.instructor import edition

    address, (package_file, prefix) = cluster
    installed = Path(package_file).resolve().parent
    assert Path(prefix).resolve() in installed.parents and REPO not in installed.parents
    assert not (installed.parent / "solutions").exists()
    on_cluster, local = _class(tmp_path / "cluster"), _class(tmp_path / "local")
    frozen = tmp_path / "package" / "tsidedu"          # the tree may be edited while the class is graded
    shutil.copytree(edition.PACKAGE, frozen, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(edition, "PACKAGE", frozen)
    assert grade(on_cluster.root, [LECTURE], scheduler=address) == 0
    assert grade(local.root, [LECTURE], workers=1) == 0
    scores = _cell_scores(on_cluster)
    assert scores == _cell_scores(local)
    assert (on_cluster.root / "grades.csv").read_text() == (local.root / "grades.csv").read_text()
    perfect = {g: s for (student, g), s in scores.items() if student == "perfect"}
    assert all(score == points > 0 for score, points in perfect.values())
    cheat = {g: s for (student, g), s in scores.items() if student == "cheat"}
    assert cheat["so_overshoot_test"] == (0, 2)
    assert {g: s for g, s in cheat.items() if g != "so_overshoot_test"} == \
        {g: s for g, s in perfect.items() if g != "so_overshoot_test"}
