"""The course website (``make book``): built once per test session into build/book/, then read.

(a) nothing of the instructor side is in any built file: no line of a solution, a hidden test
    or an ``instructor``-tagged cell, no file of solutions/ or course/, no page of
    tsidedu.instructor (as tests/test_student_edition.py checks the edition);
(b) one page per released lecture, executed: equations, plots and printed numbers, the
    exercises as stubs with their visible tests and no output, no traceback or "not
    implemented" anywhere; the notebook and the student edition to download, byte for byte;
    the arm lectures' 3-D recordings; every internal link and anchor resolves; nothing loads
    from the network; the reference documents every public name of the package;
(c) the build fails on a cell error and on a broken reference (a small book of its own);
(d) in headless Chromium, from file:// with every other request blocked (marked ``browser``):
    no horizontal scroll at 1280 x 800 and 390 x 844, images and iframes load, MathJax typesets,
    the 3-D recording draws and plays, the search finds lectures 04 and 07, the phone's body
    text is >= 14 px; screenshots of lecture 04 go to docs/img/book-lecture-*.png.
"""
import hashlib
import html
import importlib
import json
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from urllib.parse import unquote, urlsplit

import nbformat
import numpy as np
import pytest
from PIL import Image
from test_student_edition import notebook_lines, secret_lines

from tsidedu.instructor import book

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / book.OUT
LECTURES = sorted(p.stem for p in REPO.glob("lectures/[0-9][0-9]_*/*.ipynb"))
ARM_LECTURES = [name for name in LECTURES if name[:2] in ("04", "05", "06", "07")]
TAG = re.compile(r"<[^>]+>")
ALNUM = re.compile(r"[^0-9a-z]+")
ASSET = re.compile(r'<(?:script|link|img|iframe)[^>]+(?:src|href)="((?:https?:)?//[^"]+)"')   # from a server


@pytest.fixture(scope="session")
def site():
    """build/book/, built (or brought up to date) once; the seconds it took."""
    return OUT, book.build(REPO)


def _text(markup):
    """The text of an HTML page, one line per source line (code keeps its lines)."""
    return html.unescape(TAG.sub("", markup))


def _normal(text):
    return ALNUM.sub("", text.lower())


def instructor_cell_lines():
    """Lines of the solutions' ``instructor``-tagged cells that neither a lecture nor the package holds."""
    public = {line.strip() for p in REPO.glob("lectures/*/*.ipynb")
              for c in nbformat.read(p, as_version=4).cells for line in c.source.splitlines()}
    lines = {}
    for path in sorted(REPO.glob("solutions/[0-9][0-9]_*/*.ipynb")):
        for cell in nbformat.read(path, as_version=4).cells:
            if "instructor" in cell.metadata.get("tags", []):
                for line in cell.source.splitlines():
                    if line.strip() not in public and len(_normal(line)) >= 24:
                        lines.setdefault(line.strip(), path.relative_to(REPO))
    return lines


def leaks(files, secrets):
    """``(secret, where)`` for every secret line found in ``files`` ({name: text}): an HTML page
    line by line as text (markup and punctuation ignored, so a highlighted code line or a line of
    rendered Markdown still matches), every other file line by line, as the edition's test reads it."""
    found = []
    normal = {_normal(s): s for s in secrets if len(_normal(s)) >= 24}
    for name, text in files.items():
        if name.endswith(".html") and len(text) < 3_000_000:
            found += [(normal[n], name) for n in {_normal(line) for line in _text(text).splitlines()} & set(normal)]
        else:
            found += [(s, name) for s in notebook_lines(text) & set(secrets)]
    return found


def built_files(out):
    """``{name: text}`` of every file of the site, and of every member of a zip in it."""
    files = {}
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        name = str(path.relative_to(out))
        if path.suffix == ".zip":
            with zipfile.ZipFile(path) as z:
                files |= {f"{name}:{m}": z.read(m).decode("utf-8", "replace") for m in z.namelist()}
        else:
            files[name] = path.read_bytes().decode("utf-8", "replace")
    return files


def page(name):
    return (OUT / name).read_text(encoding="utf-8")


@pytest.mark.slow
def test_no_line_of_the_instructor_side_is_anywhere_on_the_site(site):
    out, _ = site
    secrets = secret_lines() | instructor_cell_lines()
    assert len(instructor_cell_lines()) >= 8 and len(secrets) > 100
    files = built_files(out)
    assert sum(name.endswith(".html") for name in files) > 20
    assert leaks(files, secrets) == []
    # the same scan sees a solution line shown as highlighted code, and an instructor note as Markdown
    line = next(s for s in secret_lines() if len(_normal(s)) >= 24 and "(" in s)
    code = '<pre><span class="n">' + html.escape(line).replace("(", '</span><span class="p">(</span>') + "</pre>"
    note = next(iter(instructor_cell_lines()))
    assert len(leaks({"x.html": code, "y.html": f"<p>{html.escape(note.replace('**', ''))}</p>"}, secrets)) == 2


@pytest.mark.slow
def test_no_file_of_solutions_or_course_and_no_page_of_the_instructor_package(site):
    out, _ = site
    private = {hashlib.sha256(p.read_bytes()).hexdigest(): p for folder in ("solutions", "course")
               for p in (REPO / folder).rglob("*") if p.is_file() and p.stat().st_size > 200}
    built = {hashlib.sha256(p.read_bytes()).hexdigest(): p for p in out.rglob("*") if p.is_file()}
    assert private and not set(private) & set(built)
    pages = [p for p in out.rglob("*.html")]
    assert not [p for p in pages if 'id="tsidedu.instructor' in p.read_text(encoding="utf-8")]
    assert not [p for p in out.rglob("*") if p.is_file() and {"solutions", "course", "_sources"} & set(p.parts)]


@pytest.mark.slow
def test_every_lecture_is_a_page_with_equations_plots_numbers_and_the_exercises_as_students_get_them(site):
    assert len(LECTURES) == 8
    for name in LECTURES:
        markup = page(f"lectures/{name}.html")
        nb = nbformat.read(REPO / "lectures" / name / f"{name}.ipynb", as_version=4)
        graded = [c for c in nb.cells if c.cell_type == "code"
                  and (c.metadata.get("nbgrader", {}).get("solution") or c.metadata.get("nbgrader", {}).get("grade"))]
        stubs = sum(c.source.count("raise NotImplementedError()") for c in nb.cells)
        cells = re.split(r'<div class="cell[ "]', markup)[1:]
        tagged = [c for c in cells if "tag_raises-exception" in c.split(">", 1)[0]]
        assert len(tagged) == len(graded), name          # every exercise and test cell is shown ...
        assert not [c for c in tagged if "cell_output" in c], name     # ... without its output
        assert _text(markup).count("raise NotImplementedError()") == stubs >= len(graded) // 2, name
        outputs = "".join(c.split("cell_output", 1)[1] for c in cells if "cell_output" in c)
        assert not re.search(r"Traceback|NotImplementedError|\w+Error:", _text(outputs)), name
        assert 'class="output traceback' not in markup and 'class="output stderr' not in markup, name
        assert markup.count('class="math') >= 5, name   # theory: MathJax equations
        assert len(re.findall(r'<img [^>]*src="\.\./_images/[^"]+\.png"', markup)) >= 2, name
        assert re.search(r"\d+\.\d+", _text(outputs)), name           # printed numbers
        assert "What to try" in _text(markup), name
        downloads = {Path(unquote(h)).name: h for h in re.findall(r'href="(\.\./_downloads/[^"]+)"', markup)}
        assert set(downloads) == {f"{name}.ipynb", "tsidedu-student.zip"}, name
        assert (OUT / "lectures" / downloads[f"{name}.ipynb"]).read_bytes() == \
            (REPO / "lectures" / name / f"{name}.ipynb").read_bytes()
    zipped = next(OUT.glob("_downloads/*/tsidedu-student.zip"))
    with zipfile.ZipFile(zipped) as z:
        assert {f"tsidedu-student/lectures/{n}/{n}.ipynb" for n in LECTURES} <= set(z.namelist())


@pytest.mark.slow
def test_the_arm_lectures_embed_their_3d_recording(site):
    for name in ARM_LECTURES:
        sources = re.findall(r'<iframe class="tsidedu-recording" src="([^"]+)"', page(f"lectures/{name}.html"))
        assert sources, name
        for src in sources:
            recording = (OUT / "lectures" / src).resolve()
            text = recording.read_text(encoding="utf-8")
            assert recording.stat().st_size > 100_000 and "three" in text.lower(), src    # meshcat's three.js inlined
            assert not re.search(r'(src|href)="(https?:)?//', text), src


def _links(out):
    """``(page, href)`` of every link and asset of every page, minus the outside world (http:, mailto:)."""
    for path in sorted(out.rglob("*.html")):
        if path.is_relative_to(out / "_static"):
            continue                      # the 3-D recordings: self-contained, checked above
        for href in re.findall(r'(?:href|src)="([^"]*)"', path.read_text(encoding="utf-8")):
            if not urlsplit(href).scheme and not href.startswith("//"):
                yield path, html.unescape(href)


@pytest.mark.slow
def test_every_internal_link_and_anchor_resolves_and_nothing_comes_from_the_network(site):
    out, _ = site
    ids = {}
    broken, external = [], []
    for path, href in _links(out):
        parts = urlsplit(href)
        target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
        if not target.exists():
            broken.append((str(path.relative_to(out)), href))
        elif parts.fragment and target.suffix == ".html":
            if target not in ids:
                ids[target] = set(re.findall(r'id="([^"]+)"', target.read_text(encoding="utf-8")))
            if unquote(parts.fragment) not in ids[target]:
                broken.append((str(path.relative_to(out)), href))
    assert broken == []
    assert len(ids) > 10
    for path in out.rglob("*.html"):
        if not path.is_relative_to(out / "_static"):
            external += [(path.name, u) for u in ASSET.findall(path.read_text(encoding="utf-8"))]
    assert external == []
    assert (out / "_static" / "mathjax" / "tex-svg.js").is_file()


@pytest.mark.slow
def test_the_reference_documents_every_public_name_and_nothing_else(site):
    ids = set()
    for path in OUT.glob("reference/*.html"):
        ids |= set(re.findall(r'id="(tsidedu\.[^"]+)"', path.read_text(encoding="utf-8")))
    missing = []
    for module_name in book.public_modules():
        module = importlib.import_module(module_name)
        names = getattr(module, "__all__", None)
        if names is None:
            names = [n for n, obj in vars(module).items() if not n.startswith("_") and callable(obj)
                     and getattr(obj, "__module__", None) == module_name]
        for n in names:
            obj = getattr(module, n)
            if not callable(obj):
                continue
            home = getattr(obj, "__module__", module_name)
            if f"{module_name}.{n}" not in ids and f"{home}.{getattr(obj, '__qualname__', n)}" not in ids:
                missing.append(f"{module_name}.{n}")
    assert missing == []
    assert {"tsidedu.robots.Planar2R", "tsidedu.control.joint_space.computed_torque", "tsidedu.qp.QPInfeasible"} <= ids
    assert not [i for i in ids if i.startswith(("tsidedu.instructor", "tsidedu.cli"))]


@pytest.mark.slow
def test_the_build_fails_on_a_cell_error_and_on_a_broken_reference(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "index.md").write_text("# Probe\n\nSee {py:func}`tsidedu.control.no_such_law`.\n\n"
                                  "```{toctree}\nprobe\n```\n", encoding="utf-8")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# A worked example"),
                                         nbformat.v4.new_code_cell("1 / 0")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, src / "probe.ipynb")
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-n", "-q",
                           "-c", str(REPO / "docs"), "-D", f"nb_execution_cache_path={tmp_path / 'cache'}",
                           "-D", "nb_execution_raise_on_error=0", str(src), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0
    assert "ZeroDivisionError" in proc.stderr and "no_such_law" in proc.stderr, proc.stderr[-3000:]


def test_the_book_copy_of_a_notebook_tags_the_exercise_and_test_cells_and_keeps_tags():
    nb = nbformat.read(REPO / "lectures" / LECTURES[4] / f"{LECTURES[4]}.ipynb", as_version=4)
    nb.cells[5].metadata["tags"] = ["raises-exception"]          # a source that already says so
    out = book.book_notebook(nb, LECTURES[4])
    graded = [c for c in out.cells if c.metadata.get("nbgrader", {}).get("solution")
              or c.metadata.get("nbgrader", {}).get("grade")]
    assert graded and all(c.metadata["tags"].count("raises-exception") == 1
                          and "remove-output" in c.metadata["tags"] for c in graded if c.cell_type == "code")
    others = [c for c in out.cells if c not in graded and c.cell_type == "code"][1:]
    assert others and not [c for c in others if "raises-exception" in c.metadata.get("tags", [])]
    assert [c.source for c in out.cells[1:2] + out.cells[3:]] == [c.source for c in nb.cells]
    assert "{download}" in out.cells[2].source and out.cells[2].cell_type == "markdown"
    assert "nbgrader" not in json.dumps(out.cells[0].metadata) and out.cells[0].metadata["tags"] == ["remove-cell"]
    with pytest.raises(ValueError, match="nb must be a notebook"):
        book.book_notebook({"cells": []}, "x")


# ---- in the browser -------------------------------------------------------------------------

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]
VIEWPORTS = {"desktop": (1280, 800), "phone": (390, 844)}
browser = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs /usr/bin/chromium (.ci/run installs it)")


@pytest.fixture(scope="module")
def chromium(site):
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=str(CHROMIUM), args=ARGS, headless=True)
        ctx.set_default_timeout(120_000)
        yield ctx
        ctx.close()


def _open(ctx, name, size, query=""):
    """``name`` of the site from file://, every request that is not a file blocked (listed in ``.blocked``)."""
    page = ctx.new_page()
    page.set_viewport_size({"width": size[0], "height": size[1]})
    page.blocked, page.failed = [], []
    page.route("**/*", lambda r: r.continue_() if r.request.url.startswith("file://")
               else (page.blocked.append(r.request.url), r.abort()))
    page.on("requestfailed", lambda r: page.failed.append(r.url))
    page.goto((OUT / name).as_uri() + query, wait_until="domcontentloaded")
    page.wait_for_function("() => !window.MathJax || (MathJax.startup && MathJax.startup.promise)")
    page.evaluate("() => window.MathJax ? MathJax.startup.promise : null")
    return page


@browser
@pytest.mark.browser
@pytest.mark.parametrize("viewport", sorted(VIEWPORTS))
def test_lecture_pages_fit_the_screen_load_everything_offline_and_typeset_the_equations(chromium, viewport):
    size = VIEWPORTS[viewport]
    for name in LECTURES:
        page = _open(chromium, f"lectures/{name}.html", size)
        page.wait_for_function("() => [...document.images].every(i => i.complete)")
        state = page.evaluate("""() => ({
            scroll: document.scrollingElement.scrollWidth, width: window.innerWidth,
            images: [...document.images].map(i => [i.currentSrc, i.naturalWidth]),
            math: document.querySelectorAll('mjx-container').length,
            raw: document.querySelector('article').innerText.includes('\\\\('),
            font: Math.min(...[...document.querySelectorAll('article p, article li')]
                          .map(e => parseFloat(getComputedStyle(e).fontSize))),
            iframes: document.querySelectorAll('iframe').length})""")
        assert state["scroll"] <= state["width"], (name, viewport, state["scroll"], state["width"])
        assert state["images"] and all(w > 0 for _, w in state["images"]), (name, state["images"])
        assert state["math"] >= 5 and not state["raw"], (name, state["math"])
        if viewport == "phone":
            assert state["font"] >= 14, (name, state["font"])
        frames = [f for f in page.frames if f != page.main_frame]
        assert len(frames) == state["iframes"] and (state["iframes"] > 0 or name not in ARM_LECTURES), name
        for frame in frames:
            frame.wait_for_load_state("load")
            assert frame.url.startswith("file://") and frame.evaluate("document.readyState") == "complete"
        assert page.blocked == [] and page.failed == [], (name, page.blocked, page.failed)
        if name.startswith("04"):
            shot = REPO / "docs" / "img" / f"book-lecture-{viewport}.png"
            page.evaluate("document.querySelector('article .cell_output img').scrollIntoView()")
            page.screenshot(path=str(shot))
        page.close()


@browser
@pytest.mark.browser
def test_the_embedded_3d_recording_draws_the_arm_and_plays(chromium, tmp_path):
    page = _open(chromium, f"lectures/{ARM_LECTURES[0]}.html", VIEWPORTS["desktop"])
    iframe = page.locator("iframe.tsidedu-recording").first
    iframe.scroll_into_view_if_needed()
    canvas = iframe.element_handle().content_frame().locator("canvas").first
    canvas.wait_for()
    box = canvas.bounding_box()
    assert box["width"] > 200 and box["height"] > 200
    shots = []
    for k in range(5):
        page.wait_for_timeout(1700)
        canvas.screenshot(path=str(tmp_path / f"{k}.png"))
        shots.append(np.asarray(Image.open(tmp_path / f"{k}.png").convert("RGB"), dtype=int))
    background = np.median(shots[-1].reshape(-1, 3), axis=0)
    drawn = (np.abs(shots[-1] - background).max(axis=2) > 40).mean()
    assert drawn > 0.005, drawn                                   # the arm and its paths, not a blank canvas
    moved = max((np.abs(a - b).max(axis=2) > 40).mean() for i, a in enumerate(shots) for b in shots[i + 1:])
    assert moved > 0.0005, moved                                  # the recording plays
    assert page.blocked == []


@browser
@pytest.mark.browser
@pytest.mark.parametrize(("query", "lecture"), [("computed torque", "04_computed_torque"),
                                                ("torque limits", "07_qp_limits")])
def test_the_site_search_finds_the_lecture(chromium, query, lecture):
    page = _open(chromium, "search.html", VIEWPORTS["desktop"], "?q=" + query.replace(" ", "+"))
    page.wait_for_selector("#search-results li a")
    hits = page.eval_on_selector_all("#search-results li a", "links => links.map(a => a.getAttribute('href'))")
    pages = [h.split("#")[0] for h in hits]
    assert f"lectures/{lecture}.html" in pages, pages         # the lecture is found (after the reference's entries)
    assert len(set(pages)) < len(list(OUT.rglob("*.html")))   # and not every page is
    assert page.blocked == []
