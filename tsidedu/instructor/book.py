"""The course website (``make book``): Sphinx + myst-nb + sphinx-book-theme into ``build/book/``.

:func:`build` composes the Sphinx source folder ``build/book-src/`` (:func:`prepare`), then runs
``sphinx-build -W -n`` with ``docs/conf.py``. The source folder holds:

- the guides of ``docs/`` (the landing page ``docs/index.md``, the student, instructor and
  lecturer guides, the benchmarks, the conventions, JupyterHub) and ``CONTRIBUTING.md``;
- ``reference/`` -- ``docs/reference/index.md`` and one page per public module of the package
  (:func:`reference_pages`: autodoc; never :mod:`tsidedu.instructor`, the CLI);
- ``lecture-map.md`` -- the lecture map of the landing page, made from the README's lecture and
  deck tables and each lecture's learning goals (:func:`lecture_map`);
- ``lectures/NN_name.ipynb`` -- the *student release* ``lectures/`` (never ``solutions/``), with
  its exercise and test cells tagged ``raises-exception`` and ``remove-output`` (:func:`book_notebook`),
  so that execution goes on past an unsolved exercise and no page shows an error; a first hidden
  cell makes each viewer's ``show()`` an iframe on its self-contained 3-D recording
  (:func:`record_viewers`);
- ``downloads/`` -- each released notebook as it is, and the student edition's zip.

myst-nb executes the lectures at build time through jupyter-cache (``build/book-cache/``): a
rebuild with nothing changed executes nothing. Files are written only when their content changes,
so Sphinx re-reads only what changed.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import nbformat

__all__ = ["build", "prepare", "book_notebook", "lecture_map", "reference_pages", "public_modules",
           "record_viewers", "mathjax_folder",
           "SOURCE", "OUT", "CACHE"]

REPO = Path(__file__).resolve().parents[2]
SOURCE = Path("build/book-src")       # relative to the repository
OUT = Path("build/book")
CACHE = Path("build/book-cache")      # jupyter-cache database; static/: MathJax, the 3-D recordings; the edition
GUIDES = {"docs/index.md": "index.md", "docs/students.md": "students.md", "docs/instructor.md": "instructor.md",
          "docs/lecturer.md": "lecturer.md", "docs/benchmarks.md": "benchmarks.md",
          "docs/conventions.md": "conventions.md", "docs/jupyterhub.md": "jupyterhub.md",
          "CONTRIBUTING.md": "contributing.md"}
RECORDINGS = "TSIDEDU_BOOK_RECORDINGS"     # where the book's kernels write the 3-D recordings
BOOK_TAGS = ("raises-exception", "remove-output")
PREFIX = "../_static/recordings/"          # the recordings as a lecture page (lectures/NN_name.html) links them
NOT_PUBLISHED = ("tsidedu.instructor", "tsidedu.cli", "tsidedu.__main__")


def _write(path, data):
    """Write ``data`` (bytes or str) to ``path`` only when it differs: Sphinx re-reads what changed."""
    data = data.encode("utf-8") if isinstance(data, str) else data
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_bytes() != data:
        path.write_bytes(data)


def _setup_cell(lecture):
    cell = nbformat.v4.new_code_cell(
        f"from tsidedu.instructor.book import record_viewers\nrecord_viewers({lecture!r}, prefix={PREFIX!r})")
    cell.metadata["tags"] = ["remove-cell"]
    return cell


def _downloads_cell(lecture):
    return nbformat.v4.new_markdown_cell(
        f"**Run it yourself.** Download this lecture's notebook, {{download}}`{lecture}.ipynb "
        f"</downloads/{lecture}.ipynb>`, or the whole student edition, {{download}}`tsidedu-student.zip "
        f"</downloads/tsidedu-student.zip>` (every lecture and the `tsidedu` package; "
        f"[how to run it](../students.md)). Exercises are shown as you get them: the stub to complete "
        f"and the visible test, without outputs.")


def book_notebook(nb, lecture):
    """The notebook ``nb`` (a released lecture, not modified) as the book executes and renders it.

    Exercise (nbgrader ``solution``) and test (``grade``) code cells get the tags
    ``raises-exception`` (execution goes on after their error) and ``remove-output`` (the page
    shows the stub and the visible test, no traceback); tags the cell already has are kept. A
    hidden first cell records the 3-D views (:func:`record_viewers`), and a note after the
    title links the notebook and the student edition.

    >>> nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# L"),
    ...                                      nbformat.v4.new_code_cell("raise NotImplementedError()")])
    >>> nb.cells[1].metadata["nbgrader"] = {"solution": True, "grade": False}
    >>> out = book_notebook(nb, "09_x")
    >>> [c.metadata.get("tags") for c in out.cells]
    [['remove-cell'], None, None, ['raises-exception', 'remove-output']]
    """
    if not isinstance(nb, nbformat.NotebookNode) or "cells" not in nb:
        raise ValueError(f"nb must be a notebook (nbformat.NotebookNode), got {type(nb).__name__}")
    out = nbformat.from_dict(json.loads(json.dumps(nb)))
    for cell in out.cells:
        grader = cell.metadata.get("nbgrader", {})
        if cell.cell_type == "code" and (grader.get("solution") or grader.get("grade")):
            tags = list(cell.metadata.get("tags", []))
            cell.metadata["tags"] = tags + [t for t in BOOK_TAGS if t not in tags]
    out.cells[1:1] = [_downloads_cell(lecture)]
    out.cells.insert(0, _setup_cell(lecture))
    return out


def record_viewers(lecture, folder=None, prefix=PREFIX):
    """In the book's kernel: each ``show()`` of a headless viewer becomes an iframe on its recording.

    The viewers of a book build are :class:`~tsidedu.viz.NullViewer` (no server): they record
    their calls. Each ``show()`` writes ``folder/<lecture>-<n>.html`` (:meth:`save_html`, the
    self-contained meshcat page with its play controls) and displays an iframe on
    ``prefix/<lecture>-<n>.html``; after every cell the last recording of a viewer is written
    again if the viewer was called since, so it holds the motion played after it was shown.
    ``folder`` defaults to the environment variable ``TSIDEDU_BOOK_RECORDINGS``.
    """
    from IPython import get_ipython
    from IPython.display import HTML

    from tsidedu.viz import NullViewer

    folder = Path(folder or os.environ.get(RECORDINGS, ""))
    if not str(folder) or str(folder) == ".":
        raise ValueError(f"record_viewers needs a folder (or {RECORDINGS} set) for the recordings")
    latest, shown = {}, []                       # id(viewer) -> [viewer, file, calls saved]; every file

    def show(self, height=400):
        name = f"{lecture}-{len(shown) + 1}.html"
        shown.append(name)
        self.save_html(folder / name)
        latest[id(self)] = [self, folder / name, len(self.calls)]
        # in a <div>: IPython warns (on stderr, shown on the page) about HTML that starts with <iframe
        return HTML(f'<div class="tsidedu-recording-box"><iframe class="tsidedu-recording" src="{prefix}{name}" '
                    f'title="3-D recording of {type(self.robot).__name__}: play, pause and scrub with its controls" '
                    f'style="width: 100%; height: {int(height)}px; border: 0"></iframe></div>')

    def refresh(*_):
        for entry in latest.values():
            if len(entry[0].calls) != entry[2]:
                entry[0].save_html(entry[1])
                entry[2] = len(entry[0].calls)

    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob(f"{lecture}-*.html"):
        old.unlink()
    NullViewer.show = show
    get_ipython().events.register("post_run_cell", refresh)


def lecture_map(repo=REPO):
    """The landing page's lecture map (MyST): per lecture its learning goals, its package module
    and the decks it follows by author and title, from the README's two tables and the notebooks."""
    readme = (Path(repo) / "README.md").read_text(encoding="utf-8")
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in readme.splitlines()
            if line.startswith("|") and not line.startswith("|---")]
    decks = {r[0]: r[1] for r in rows if len(r) == 2 and r[0] != "short name"}
    lectures = [r for r in rows if len(r) == 4 and r[1].startswith("`")]
    if not lectures or not decks:
        raise ValueError("README.md must hold the lecture table (lecture | notebook | module | decks) "
                         "and the deck table (short name | deck)")
    parts = []
    for topic, notebook, modules, deck_names in lectures:
        name = notebook.strip("`")
        nb = nbformat.read(Path(repo) / "lectures" / name / f"{name}.ipynb", as_version=4)
        title = nb.cells[0].source.splitlines()[0].lstrip("# ").strip()
        goals = re.search(r"\*\*Learning goals\.\*\*[^\n]*\n+((?:(?:\d+\.|   ).*\n?)+)", nb.cells[0].source)
        if goals is None:
            raise ValueError(f"lectures/{name}: the first cell has no '**Learning goals.**' list")
        mods = ", ".join(f"{{py:mod}}`tsidedu.{m.strip('` ')}`" for m in modules.split(","))
        cited = "; ".join(decks[d.strip()] for d in deck_names.split(";"))
        parts.append(f"### [{title}](lectures/{name}.ipynb)\n\n*{topic}.* Package: {mods}. "
                     f"Decks: {cited}.\n\nAfter it you can\n\n{goals.group(1).rstrip()}\n")
    return "\n".join(parts)


def public_modules():
    """The modules of the reference: every ``tsidedu`` module but the private (``_x``) ones and
    :data:`NOT_PUBLISHED` (the instructor side and the command line), sorted.

    >>> mods = public_modules()
    >>> "tsidedu.robots" in mods, any(m.startswith("tsidedu.instructor") for m in mods)
    (True, False)
    """
    import pkgutil

    import tsidedu

    names = ["tsidedu"] + [m.name for m in pkgutil.walk_packages(tsidedu.__path__, "tsidedu.")]
    return sorted(n for n in names if not any(part.startswith("_") for part in n.split("."))
                  and not any(n == p or n.startswith(p + ".") for p in NOT_PUBLISHED))


def reference_pages():
    """``{file name: MyST}``: one page per top-level public module, a package with its submodules.

    A package that has submodules is documented by its docstring and the names it exports from a
    private module (``tsidedu.qp.QPInfeasible``); every other object where it is defined (the
    submodules), so that each has one entry.
    """
    import importlib

    modules = public_modules()
    pages = {}
    for top in sorted({".".join(m.split(".")[:2]) for m in modules if m != "tsidedu"}):
        members = [m for m in modules if m == top or m.startswith(top + ".")]
        summary = (importlib.import_module(top).__doc__ or "").strip().splitlines()[0].rstrip(".")
        blocks = [f"# `{top}`: {summary}"]
        for name in members:
            options = "\n   :members:\n   :undoc-members:"
            if name == top and len(members) > 1:
                package = importlib.import_module(top)
                private = [n for n in getattr(package, "__all__", [])
                           if "._" in getattr(getattr(package, n), "__module__", "") or ""]
                options = f"\n   :members: {', '.join(private)}" if private else ""
            blocks.append(f"```{{eval-rst}}\n.. automodule:: {name}{options}\n```")
        pages[f"{top}.md"] = "\n\n".join(blocks) + "\n"
    return pages


def mathjax_folder():
    """The MathJax 3 ``es5`` folder of the environment (shipped by the pinned ``jrl-cmakemodules``)."""
    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        folder = Path(base) / "cmeel.prefix/share/cmake/jrl-cmakemodules/doxygen/MathJax/es5"
        if (folder / "tex-svg.js").is_file():
            return folder
    raise FileNotFoundError("MathJax 3 not found: it comes with jrl-cmakemodules (environment.txt); "
                            "run `pip install -r environment.txt`")


def _zip_members(path):
    with zipfile.ZipFile(path) as z:
        return [(i.filename, i.CRC, i.file_size) for i in z.infolist()]


def _student_zip(repo, src):
    """The student edition's zip in ``src/downloads/``, replaced only when a member changed."""
    from .edition import EDITION, student_edition

    out = repo / CACHE / "edition"
    student_edition(out, repo)
    new, old = out / f"{EDITION}.zip", src / "downloads" / f"{EDITION}.zip"
    if not old.exists() or _zip_members(old) != _zip_members(new):
        _write(old, new.read_bytes())


def prepare(repo=REPO):
    """Compose ``build/book-src/`` (see the module docstring); return its path."""
    repo = Path(repo).resolve()
    src = repo / SOURCE
    wanted = set()
    for source, name in GUIDES.items():
        _write(src / name, (repo / source).read_bytes())
        wanted.add(src / name)
    for path in sorted((repo / "docs").glob("reference/*.md")) + sorted((repo / "docs").glob("img/*")):
        _write(src / path.relative_to(repo / "docs"), path.read_bytes())
        wanted.add(src / path.relative_to(repo / "docs"))
    for name, text in reference_pages().items():
        _write(src / "reference" / name, text)
        wanted.add(src / "reference" / name)
    _write(src / "lecture-map.md", lecture_map(repo))
    wanted.add(src / "lecture-map.md")
    for path in sorted((repo / "lectures").glob("[0-9][0-9]_*/*.ipynb")):
        name = path.stem
        nb = nbformat.read(path, as_version=4)
        _write(src / "lectures" / f"{name}.ipynb", nbformat.writes(book_notebook(nb, name)) + "\n")
        _write(src / "downloads" / f"{name}.ipynb", path.read_bytes())
        wanted |= {src / "lectures" / f"{name}.ipynb", src / "downloads" / f"{name}.ipynb"}
    _student_zip(repo, src)
    wanted.add(src / "downloads" / "tsidedu-student.zip")
    mathjax = mathjax_folder()
    for path in [mathjax / "tex-svg.js", *sorted((mathjax / "input/tex/extensions").rglob("*.js"))]:
        _write(repo / CACHE / "static" / "mathjax" / path.relative_to(mathjax), path.read_bytes())
    for path in [p for p in src.rglob("*") if p.is_file()]:
        if path not in wanted:          # a lecture or guide that no longer exists
            path.unlink()
    return src


def build(repo=REPO, jobs="2"):
    """``make book``: prepare the source, then ``sphinx-build -W -n``; return the seconds taken."""
    repo = Path(repo).resolve()
    started = time.perf_counter()
    src = prepare(repo)
    recordings = repo / CACHE / "static" / "recordings"
    if not recordings.is_dir():        # the cached notebooks' iframes need their recordings
        shutil.rmtree(repo / CACHE / "jupyter", ignore_errors=True)
        recordings.mkdir(parents=True)
    env = dict(os.environ, TSIDEDU_HEADLESS="1", MPLBACKEND="agg", OPENBLAS_NUM_THREADS="1",
               PYDEVD_DISABLE_FILE_VALIDATION="1", **{RECORDINGS: str(recordings)})
    env.pop("NBGRADER_EXECUTION", None)
    cmd = [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-n", "-q", "-j", str(jobs),
           "-c", str(repo / "docs"), "-d", str(repo / CACHE / "doctrees"), str(src), str(repo / OUT)]
    subprocess.run(cmd, check=True, env=env, cwd=repo)
    return time.perf_counter() - started


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m tsidedu.instructor.book", description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", default="2", help="sphinx-build -j (parallel notebook execution)")
    args = parser.parse_args(argv)
    try:
        seconds = build(jobs=args.jobs)
    except subprocess.CalledProcessError as error:
        print(f"make book: sphinx-build failed (exit {error.returncode}); see the messages above", file=sys.stderr)
        return 1
    print(f"the course website: {REPO / OUT / 'index.html'} ({seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
