"""The student edition (``tsidedu student --out DIR``, ``make student``) and the package grading kernels import.

:func:`student_edition` writes ``DIR/tsidedu-student/`` and ``DIR/tsidedu-student.zip`` (for an
LMS) holding what students get and nothing else:

- ``lectures/`` -- the released notebooks (solutions replaced by stubs, hidden tests removed);
- ``tsidedu/`` -- the package without its instructor-only parts (:data:`INSTRUCTOR_ONLY`:
  this subpackage);
- ``environment.txt`` (the slim student lock :data:`STUDENT_LOCK`: what the lectures import and the
  lab needs), ``README.md`` (how to work and check), ``Makefile`` (``make lab``, also as root;
  ``make test`` = the Validate button's check with one line per exercise first, failing while a test fails);
- ``nbgrader_config.py`` (Validate runs cells with the grader's time limit and reports one line per
  exercise first) and ``jupyter/`` (the lab's configuration: nbgrader's instructor extensions --
  Formgrader, Create Assignment, the course and assignment lists and their menu -- are switched
  off; the Validate button stays).

Never ``solutions/``, hidden tests, ``course/`` (submissions, gradebook, grades). The kernels of
a grading run import a read-only copy of the package with the lecture's references withheld
(:func:`tsidedu.instructor.bundle.build`).
"""
from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import tsidedu

__all__ = ["student_edition", "package_files", "INSTRUCTOR_ONLY", "STUDENT_LOCK"]

PACKAGE = Path(tsidedu.__file__).resolve().parent
REPO = PACKAGE.parent
INSTRUCTOR_ONLY = ("instructor",)
EDITION = "tsidedu-student"

README = """\
# tsidedu — robot motion control: the student edition

The lectures of the course as notebooks, and the `tsidedu` package they use.

1. `make lab` (the first run creates `.venv` and installs `environment.txt`, Python 3.11; as root,
   e.g. in a container, it says so and passes JupyterLab `--allow-root`) starts JupyterLab on
   127.0.0.1; open the `http://127.0.0.1:8888/lab?token=…` link it prints.
2. Open `lectures/01_dc_motor/01_dc_motor.ipynb` (or any lecture) and run it top to bottom
   (Run › Run All Cells): every cell runs; the test of an exercise you have not done yet says
   "`NAME` is not implemented yet (exercise N)" and the run goes on.
3. In each exercise cell replace `raise NotImplementedError()` with your code, then run the test
   cell below it: a failing test says what is wrong and where.
4. Before you submit, press **Validate** in the notebook toolbar, or run
   `make test LECTURE=01_dc_motor` (all lectures: `make test`): it runs the notebook the way the
   grader does and prints first one line per exercise (pass or FAIL, its title and points, the first
   line of the error), then the details of each failing test; `make test` fails while a test fails.
   At grading, hidden tests check your functions again on fresh random inputs.
5. Don't edit or delete the read-only cells, keep the file name, and submit the `.ipynb`.
"""

MAKEFILE = """\
# tsidedu student edition: `make lab` to work, `make test` to check a lecture before submitting.
PYTHON  ?= python3
VENV    := .venv
STAMP   := $(VENV)/.installed
LECTURE ?= *
# JupyterLab refuses to start as root unless told: containers and fresh cloud machines run as root
ROOT    := $(if $(filter 0,$(shell id -u)),--allow-root)

.PHONY: lab test

$(STAMP): environment.txt
\ttest -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
\t$(VENV)/bin/python -m pip install -q --no-compile -r environment.txt
\t$(VENV)/bin/python slim_env.py
\techo "$(CURDIR)" > "$$($(VENV)/bin/python -c 'import site; print(site.getsitepackages()[0])')/tsidedu-student.pth"
\ttouch $@

lab: $(STAMP)   ## JupyterLab on 127.0.0.1 in this folder
\t@$(if $(ROOT),echo "make lab: running as root: JupyterLab is started with --allow-root",true)
\tJUPYTER_CONFIG_DIR=$(CURDIR)/jupyter $(VENV)/bin/jupyter lab --ip=127.0.0.1 --no-browser \\
\t    --ServerApp.root_dir=$(CURDIR) $(ROOT)

test: $(STAMP)  ## run your notebooks as the grader does, one line per exercise first; LECTURE=01_dc_motor checks one
\t$(VENV)/bin/python -m tsidedu.grading.validation lectures/$(LECTURE)/$(LECTURE).ipynb
"""

# Run by `make lab`/`make test` once after installing: the student's environment is then about 40 %
# of the course's (760 MB instead of 1.9 GB; the C++ headers and 40 robot models are 600 MB of it).
SLIM_ENV = """\
\"\"\"Remove from this folder's .venv what the course never uses: the C++ headers and CMake files
of the robotics libraries (nothing is compiled here) and every robot model of example-robot-data
but the UR5's (the lectures load only the UR5).\"\"\"
import shutil
from pathlib import Path

for packages in sorted((Path(__file__).resolve().parent / ".venv" / "lib").glob("python3*/site-packages")):
    prefix = packages / "cmeel.prefix"
    robots = prefix / "share" / "example-robot-data" / "robots"
    for path in sorted(robots.iterdir()) if robots.is_dir() else []:
        if path.name != "ur_description":
            shutil.rmtree(path)
    for path in (prefix / "include", prefix / "share" / "cmake", prefix / "share" / "doc"):
        shutil.rmtree(path, ignore_errors=True)
"""

# Validate in the student's lab runs like the grader: the same time limit per cell, interrupted when
# it is over, and reports one line per exercise first (tsidedu.grading.validation).
NBGRADER_CONFIG = """\
from tsidedu.grading.validation import use_summary_validator

c = get_config()  # noqa: F821
c.Execute.timeout = 120
c.Execute.interrupt_on_timeout = True
use_summary_validator()
"""

# nbgrader's lab plugins that only an instructor uses; the student keeps "@jupyter/nbgrader:validate-assignment".
# The "Nbgrader" menu only opens those lists: without them it would be empty.
INSTRUCTOR_PLUGINS = ("@jupyter/nbgrader:formgrader", "@jupyter/nbgrader:create-assignment",
                      "@jupyter/nbgrader:course-list", "@jupyter/nbgrader:assignment-list",
                      "@jupyter/nbgrader:menu")
#: the student edition's lock: what the lectures import and the lab needs (environment.txt has the rest)
STUDENT_LOCK = "environment-student.txt"


def package_files(package=None):
    """``{"tsidedu/<path>": bytes}`` of the package (``PACKAGE``) without :data:`INSTRUCTOR_ONLY` parts or caches."""
    package = PACKAGE if package is None else package
    files = {}
    for path in sorted(Path(package).rglob("*")):
        rel = path.relative_to(package)
        if not path.is_file() or rel.parts[0] in INSTRUCTOR_ONLY or "__pycache__" in rel.parts \
                or path.suffix in (".pyc", ".pyo"):
            continue
        files[f"tsidedu/{rel.as_posix()}"] = path.read_bytes()
    return files



def student_edition(out, repo=REPO):
    """Write ``out/tsidedu-student/`` and ``out/tsidedu-student.zip``; return the folder.

    Requires ``repo/lectures/`` to hold every lecture (``make release``). Replaces a previous edition.
    """
    repo, out = Path(repo).resolve(), Path(out).resolve()
    lectures = sorted(p for p in (repo / "lectures").glob("[0-9][0-9]_*/*.ipynb") if p.stem == p.parent.name)
    if not lectures:
        raise ValueError(f"no released lectures in {repo / 'lectures'}: run `make release` first")
    folder = out / EDITION
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for nb in lectures:
        (folder / "lectures" / nb.parent.name).mkdir(parents=True)
        shutil.copy2(nb, folder / "lectures" / nb.parent.name / nb.name)
    for name, data in package_files(repo / "tsidedu").items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    shutil.copy2(repo / STUDENT_LOCK, folder / "environment.txt")
    (folder / "README.md").write_text(README, encoding="utf-8")
    (folder / "Makefile").write_text(MAKEFILE, encoding="utf-8")
    (folder / "slim_env.py").write_text(SLIM_ENV, encoding="utf-8")
    (folder / "nbgrader_config.py").write_text(NBGRADER_CONFIG, encoding="utf-8")
    (folder / "jupyter" / "labconfig").mkdir(parents=True)
    (folder / "jupyter" / "labconfig" / "page_config.json").write_text(
        json.dumps({"disabledExtensions": {name: True for name in INSTRUCTOR_PLUGINS}}, indent=1) + "\n",
        encoding="utf-8")
    with zipfile.ZipFile(out / f"{EDITION}.zip", "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(out))
    return folder


def main(out="build", repo=REPO):
    """``tsidedu student``: write the edition and print what it holds."""
    folder = student_edition(out, repo)
    files = [p for p in folder.rglob("*") if p.is_file()]
    lectures = len(list(folder.glob("lectures/*/*.ipynb")))
    print(f"student edition: {folder} ({_count(len(files), 'file')}: {_count(lectures, 'lecture')}, the tsidedu "
          f"package, environment.txt, README.md, Makefile) and {folder.parent / (EDITION + '.zip')}")
    return 0


def _count(n, noun):
    """``"1 lecture"``, ``"8 lectures"``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")
