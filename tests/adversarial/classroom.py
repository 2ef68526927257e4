"""One class graded once per test session: shared by tests/test_course.py and tests/test_adversarial.py.

A temporary course with two lectures, graded by one ``tsidedu.instructor.grade.grade`` run through
the real pipeline (nbgrader, the bubblewrap sandbox):

- ``01_dc_motor``: the sample class (``make_samples``) and one student per trick of
  :mod:`adversarial.submissions`;
- ``90_probe`` (:mod:`adversarial.probe`): per attack on the grading run, ``pNNa_<attack>``
  followed by the honest ``pNNb_honest`` (graded right after it); per attack on how the grader
  reads a submission folder and renders what the instructor opens, ``rNNa_<attack>`` followed by
  ``rNNb_honest``.

The kernels import a frozen copy of the package (``tsidedu.instructor.edition.PACKAGE`` points at
it during the run), so the run's "package unchanged" check is not disturbed by edits in the tree.
"""
import atexit
import contextlib
import csv
import functools
import hashlib
import io
import os
import shutil
import tempfile
from pathlib import Path
from types import SimpleNamespace

import nbformat

from tsidedu.instructor import edition
from tsidedu.instructor.course import load, release
from tsidedu.instructor.grade import grade
from tsidedu.instructor.samples import SAMPLE_STUDENTS, make_samples
from tsidedu.instructor.sandbox import KERNEL_UIDS

from . import probe
from . import submissions as adv

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 45          # s per cell (the course allows 120): the endless cells cost less


def tree_hash(folder):
    h = hashlib.sha256()
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def copy_class(source, target, *skip):
    """Copy a graded class, leaving out ``skip`` names and whatever is not a folder or a regular file.

    (The attack folders hold a device file that reads forever, a FIFO and links.)
    """
    def ignore(folder, names):
        return [n for n in names if n in skip or os.path.islink(os.path.join(folder, n))
                or not (os.path.isdir(os.path.join(folder, n)) or os.path.isfile(os.path.join(folder, n)))]

    shutil.copytree(source, target, ignore=ignore)


def probe_students():
    """``[(attacker, honest, attack)]`` in grading order."""
    return [(f"p{i:02d}a_{attack}", f"p{i:02d}b_honest", attack) for i, attack in enumerate(probe.ATTACKS, 1)]


def attack_processes():
    """Host processes that escaped a sandbox: a kernel uid's outside a bwrap, or with the attack marker.

    (Kernels of other grading runs on the machine have kernel uids too, inside their bwrap.)
    """
    first, count = KERNEL_UIDS
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            owner = os.stat(f"/proc/{pid}").st_uid
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if (first <= owner < first + count and b"bwrap" not in _parent_cmdline(pid)) or probe.MARKER in cmdline:
            left.append((int(pid), owner, cmdline[:120]))
    return left


def _parent_cmdline(pid):
    try:
        ppid = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1]
        return Path(f"/proc/{ppid}/cmdline").read_bytes()
    except (OSError, IndexError):
        return b""


def build(tmp, students_01):
    """Write the course under ``tmp``: config, solutions, release, submissions."""
    root = tmp / "course"
    root.mkdir()
    config = (REPO / "course" / "nbgrader_config.py").read_text()
    (root / "nbgrader_config.py").write_text(config + f"\nc.Execute.timeout = {TIMEOUT}\n")
    shutil.copytree(REPO / "solutions" / adv.ASSIGNMENT, tmp / "solutions" / adv.ASSIGNMENT)
    probe.write_solution(tmp / "solutions")
    with contextlib.redirect_stdout(io.StringIO()):
        assert release(root) == 0
    make_samples(root, released=tmp / "lectures")
    c = load(root)
    for sample in SAMPLE_STUDENTS:
        shutil.rmtree(c.submitted / sample / probe.LECTURE)
    perfect = nbformat.read(c.notebook(c.submitted / "perfect", adv.ASSIGNMENT), as_version=4)
    handout = nbformat.read(c.notebook(c.release, adv.ASSIGNMENT), as_version=4)
    for student in students_01:
        adv.write(adv.BUILDERS[student](perfect, handout), c.notebook(c.submitted / student, adv.ASSIGNMENT))
    probe_release = nbformat.read(c.notebook(c.release, probe.LECTURE), as_version=4)
    for attacker, honest, attack in probe_students():
        adv.write(probe.attacker(probe_release, attack), c.notebook(c.submitted / attacker, probe.LECTURE))
        adv.write(probe.honest(probe_release), c.notebook(c.submitted / honest, probe.LECTURE))
    probe.write_refused(probe_release, c.submitted, c.source, adv.write)
    return c


def run_grade(root, package, **kw):
    """``grade`` with the kernels importing ``package``; (rc, printed report)."""
    out, before = io.StringIO(), edition.PACKAGE
    edition.PACKAGE = package
    try:
        with contextlib.redirect_stdout(out):
            rc = grade(root, **kw)
    finally:
        edition.PACKAGE = before
    return rc, out.getvalue()


def graded_class():
    """Build and grade the class once; return what the tests look at (a failure is raised again)."""
    if isinstance(_graded_class(), Exception):
        raise _graded_class()
    return _graded_class()


@functools.cache
def _graded_class():
    try:
        return _grade_class()
    except Exception as error:
        return error


def _grade_class():
    tmp = Path(tempfile.mkdtemp(prefix="tsidedu-class-")).resolve()
    atexit.register(shutil.rmtree, tmp, True)
    students_01 = [s for s in {**adv.EXPECTED, **adv.PIPELINE} if s not in SAMPLE_STUDENTS]
    c = build(tmp, students_01)
    package = tmp / "package" / "tsidedu"
    shutil.copytree(edition.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    before = {name: tree_hash(path) for name, path in
              (("submitted", c.submitted), ("solutions", c.source), ("package", package))}
    rc, out = run_grade(c.root, package)
    print(out)
    assert (c.root / "grades.csv").is_file(), out     # functools.cache keeps no failure: say it once
    after = {name: tree_hash(path) for name, path in
             (("submitted", c.submitted), ("solutions", c.source), ("package", package))}
    with open(c.root / "grades.csv", newline="") as f:
        rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    return SimpleNamespace(tmp=tmp, root=c.root, c=c, rc=rc, out=out, rows=rows, before=before, after=after,
                           left=attack_processes(), package=package, students_01=students_01)
