"""What the grader does with a student's files and HTML, without running a kernel.

- :mod:`tsidedu.instructor.submission_files`: each kind of entry that is not a regular file or a
  folder is refused with its reason, without being followed or opened; the copy leaves it out;
- :mod:`tsidedu.instructor.sanitize`: the vectors of the XSS probe come out inert, checked by
  Python's own HTML parser; the course's markdown and plots come out unchanged;
- :mod:`tsidedu.instructor.feedback`: hidden blocks become their outcome; math becomes MathML.
"""
import html.parser
import os
import stat
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

sys.path.insert(0, str(Path(__file__).parent))
from adversarial import probe  # noqa: E402

from tsidedu.instructor import feedback, sanitize, submission_files  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


class Runnable(html.parser.HTMLParser):
    """Everything in an HTML text that a browser could run: event attributes, script URLs, scripts, frames."""

    def __init__(self, text):
        super().__init__()
        self.found = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.found += [f"{tag} {k}" for k, v in attrs if k.startswith("on")
                       or (v or "").strip().lower().startswith(("javascript:", "vbscript:", "data:text"))]
        self.found += [tag] if tag in ("script", "iframe", "object", "embed", "svg", "style", "base", "form") else []


@pytest.fixture
def submission(tmp_path):
    folder = tmp_path / "submitted" / "ada" / "01_dc_motor"
    folder.mkdir(parents=True)
    (folder / "01_dc_motor.ipynb").write_text("{}")
    (folder / "data").mkdir()
    (folder / "data" / "table.csv").write_text("1,2\n")
    return folder


def test_a_folder_of_regular_files_is_accepted_and_copied(submission, tmp_path):
    assert submission_files.refusal(submission) == ""
    submission_files.copy_tree(tmp_path / "submitted", tmp_path / "copy")
    assert (tmp_path / "copy" / "ada" / "01_dc_motor" / "data" / "table.csv").read_text() == "1,2\n"


SECRET = "solution, hidden tests"


@pytest.mark.parametrize("kind,plant,why", [
    ("symlink", lambda f, s: (f / "data" / "x.txt").symlink_to(s), r"contains a link: data/x.txt -> "),
    ("dangling symlink", lambda f, s: (f / "x").symlink_to("/nonexistent"), r"contains a link: x -> /nonexistent"),
    ("hard link", lambda f, s: os.link(s, f / "notes.txt"), r"notes.txt is a hard link \(2 names"),
    ("fifo", lambda f, s: os.mkfifo(f / "pipe"), r"contains a FIFO: pipe"),
    ("device", lambda f, s: os.mknod(f / "zero", stat.S_IFCHR | 0o600, os.makedev(1, 5)), r"device file: zero"),
    ("name", lambda f, s: (f / "<img onerror=x>.txt").write_text(""), r"file name with '<' '>'"),
    ("linked folder", lambda f, s: (f / "more").symlink_to(s.parent, target_is_directory=True), r"link: more -> "),
])
def test_links_and_special_files_are_refused_and_never_copied(submission, tmp_path, kind, plant, why):
    import re

    if kind == "device" and os.geteuid() != 0:
        pytest.skip("mknod of a device needs root")
    secret = tmp_path / "solutions.txt"
    secret.write_text(SECRET)
    plant(submission, secret)
    assert re.search(why, submission_files.refusal(submission)), submission_files.refusal(submission)
    submission_files.copy_tree(tmp_path / "submitted", tmp_path / "copy")      # returns: no FIFO or device read
    copied = [p for p in (tmp_path / "copy").rglob("*")]
    assert all(not p.is_symlink() and (p.is_dir() or p.is_file()) for p in copied)
    assert all(SECRET not in p.read_text(errors="replace") for p in copied if p.is_file())


def test_the_submission_folder_itself_may_not_be_a_link(tmp_path):
    real = tmp_path / "elsewhere" / "01_dc_motor"
    real.mkdir(parents=True)
    (tmp_path / "submitted" / "ada").mkdir(parents=True)
    (tmp_path / "submitted" / "ada" / "01_dc_motor").symlink_to(real)
    assert submission_files.refusal(tmp_path / "submitted" / "ada" / "01_dc_motor").startswith(
        "the submission contains a link: ada/01_dc_motor -> ")


def test_a_notebook_over_the_cap_is_refused(submission, monkeypatch):
    monkeypatch.setattr(submission_files, "MAX_NOTEBOOK_BYTES", 1)
    assert submission_files.refusal(submission).startswith("the notebook is 0.0 MiB, over the cap")


def xss_notebook():
    nb = probe.xss(probe.solution())
    nb.cells[2].outputs = [
        new_output("display_data", data={"text/html": "<b>XSSMARK</b><img src=x onerror=alert(1)>",
                                         "application/javascript": "alert(2)", "text/plain": "x"}),
        new_output("display_data", data={"image/svg+xml": "<svg onload=alert(3)></svg>"}),
        new_output("display_data", data={"text/markdown": "<img src=x onerror=alert(4)> **XSSMARK**"}),
        new_output("display_data", data={"image/png": "<script>alert(5)</script>"}),
        new_output("display_data", data={"text/latex": "<script>alert(6)</script>"}),
    ]
    return nb


def test_every_vector_of_the_probe_comes_out_inert():
    nb = xss_notebook()
    assert sanitize.clean_notebook(nb, ()) > 0
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            assert Runnable(cell.source).found == [], cell.source
            assert "javascript:" not in cell.source.lower()
        assert all("<" not in tag for tag in cell.metadata.get("tags", []))
        for out in cell.get("outputs", []):
            assert set(out.get("data", {})) <= {"text/plain", "text/html", "text/markdown", "image/png"}
            for kind in ("text/html", "text/markdown"):
                assert Runnable(out.get("data", {}).get(kind, "")).found == []
    assert "title" not in nb.metadata
    outputs = nb.cells[2].outputs
    assert "XSSMARK" in outputs[0].data["text/html"] and "XSSMARK" in outputs[2].data["text/markdown"]
    assert outputs[1].data["text/plain"].startswith("[output not shown: image/svg+xml")
    nbformat.validate(nb)


def test_the_course_markdown_and_plots_come_out_unchanged():
    source = nbformat.read(REPO / "solutions" / "01_dc_motor" / "01_dc_motor.ipynb", as_version=4)
    nb = nbformat.from_dict(source)
    png = "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg=="
    nb.cells[1].outputs = [new_output("display_data", data={"image/png": png, "text/plain": "<Figure>"})]
    own = {c.source for c in source.cells if c.cell_type == "markdown"}
    nb.metadata = {k: v for k, v in nb.metadata.items() if k in sanitize.NOTEBOOK_METADATA}
    for cell in nb.cells:
        cell.metadata = {k: v for k, v in cell.metadata.items() if k in ("nbgrader", "tags")}
    before = nbformat.writes(nb)
    assert sanitize.clean_notebook(nb, own) == 0 and nbformat.writes(nb) == before


def test_student_markdown_keeps_its_text_and_math():
    text = "The gain $K_p < 1/K_0$ & more:\n\n> a quote <b onclick=x>bold</b>\n\n```\ncode <x>\n```\n"
    clean = sanitize.clean_markdown(text)
    assert clean == text.replace("<b onclick=x>", "<b>")


def test_a_hidden_block_becomes_its_outcome():
    source = ("check(f)\n    ### BEGIN HIDDEN TESTS\n    check(f, secret=1)\n    ### END HIDDEN TESTS\nprint('ok')")
    assert feedback.hide_tests(source, "passed") == "check(f)\n    # hidden test: passed\nprint('ok')"


def test_the_preprocessor_hides_tests_drops_instructor_cells_and_names_exercises():
    nb = new_notebook(cells=[
        new_markdown_cell("### Exercise 1 (2 points) — double"),
        new_code_cell("assert double(3) == 6\n### BEGIN HIDDEN TESTS\nassert double(-2) == -4\n### END HIDDEN TESTS",
                      metadata={"nbgrader": {"grade": True, "solution": False, "grade_id": "t", "points": 2,
                                             "score": 0}},
                      outputs=[new_output("error", ename="AssertionError", evalue="double(-2) is 0\nmore",
                                          traceback=["Traceback", "assert double(-2) == -4"])]),
        new_markdown_cell("answers", metadata={"tags": ["instructor"]}),
    ])
    nb, _ = feedback.FeedbackCells(titles={"t": "Exercise 1 (2 points) — double"}).preprocess(nb, {})
    assert len(nb.cells) == 2 and nb.cells[1].metadata.nbgrader["title"] == "Exercise 1 (2 points) — double"
    assert "double(-2) == -4" not in nb.cells[1].source
    assert "# hidden test: failed — AssertionError: double(-2) is 0" in nb.cells[1].source
    assert nb.cells[1].outputs[0].traceback == ["AssertionError: double(-2) is 0"]


def test_no_output_keeps_a_line_of_a_hidden_test():
    """nbclient's timeout message previews the cell's source, a dying kernel's traceback quotes it."""
    hidden_line = "check_function(f, g, random_inputs(rng, 5, x=(0, 1)), label='y')"
    test = new_code_cell(f"check(f)\n### BEGIN HIDDEN TESTS\n{hidden_line}\n### END HIDDEN TESTS",
                         metadata={"nbgrader": {"grade": True, "solution": False, "grade_id": "t", "points": 1,
                                                "score": 0}},
                         outputs=[new_output("error", ename="CellTimeoutError",
                                             evalue=f"A cell timed out.\n-------\ncheck(f)\n{hidden_line}\n-------",
                                             traceback=["Traceback", hidden_line])])
    later = new_code_cell("print(1)", outputs=[new_output("stream", name="stderr", text=f"  {hidden_line}\nok\n")])
    nb, _ = feedback.FeedbackCells(titles={}).preprocess(new_notebook(cells=[test, later]), {})
    text = nbformat.writes(nb)
    assert "random_inputs(rng" not in text
    assert nb.cells[0].outputs[0].traceback == ["CellTimeoutError: A cell timed out."]
    assert nb.cells[1].outputs[0].text == "ok"


def test_math_in_feedback_is_mathml_and_nothing_runs():
    out = feedback.markdown_to_html("Inline $J = J_m + n^2 J_l$ and\n\n$$\\frac{a}{b}$$\n\n<img src=x onerror=y>")
    assert out.count("<math") == 2 and "<mfrac>" in out and Runnable(out).found == []


def test_a_link_that_nbgrader_collect_followed_is_refused_as_a_copy_of_the_solution(tmp_path):
    """nbgrader's exchange copies a submission with ``copytree`` following links: the link arrives as the file."""
    from nbgrader.coursedir import CourseDirectory
    from nbgrader.exchange.default.exchange import Exchange

    solutions = tmp_path / "solutions"
    (solutions / "90_probe").mkdir(parents=True)
    nbformat.write(probe.solution(), solutions / "90_probe" / "90_probe.ipynb")
    inbound = tmp_path / "inbound" / "ada+90_probe"
    inbound.mkdir(parents=True)
    (inbound / "90_probe.ipynb").symlink_to(solutions / "90_probe" / "90_probe.ipynb")
    folder = tmp_path / "submitted" / "ada" / "90_probe"
    Exchange(coursedir=CourseDirectory()).do_copy(str(inbound), str(folder))
    assert not (folder / "90_probe.ipynb").is_symlink()                   # collect brought the target in
    assert submission_files.refusal(folder) == ""                          # a plain file: nothing to see
    assert submission_files.refusal(folder, secrets=submission_files.secret_digests(solutions)) == (
        "the submission contains a copy of solutions/90_probe/90_probe.ipynb: 90_probe.ipynb "
        "(a link that nbgrader collect followed?)")
