"""Feedback pages worth handing back: exercise titles, outcomes instead of hidden tests.

nbgrader's ``generate_feedback`` renders the autograded notebook as it is, so the page showed
every ``### BEGIN HIDDEN TESTS`` block to the student (nbgrader issue #917) and named each graded
cell "Test cell". :class:`FeedbackCells`, run by ``generate_feedback`` after ``GetGrades``:

- in each test cell, every hidden block is replaced by one comment line with its outcome,
  ``# hidden test: passed`` or ``# hidden test: failed — <first line of the error>``; every error
  keeps its ``Name: message`` first line only (a traceback, nbclient's timeout and dead-kernel
  messages quote the cell's source), and no output of any cell keeps a line of a hidden block;
- cells tagged ``instructor`` are left out;
- each graded cell gets its exercise's title (:func:`exercise_titles`: the last heading before
  it in the lecture's own notebook), shown with its points by the page's table of contents.

:class:`FeedbackPage`, the last step of each grading job, renders the page on the worker, so
the grading process only writes its bytes.
"""
from __future__ import annotations

import copy
import functools
from pathlib import Path

import nbformat
from nbgrader.preprocessors import NbGraderPreprocessor
from traitlets import Dict, Float, List, Unicode

__all__ = ["FeedbackCells", "FeedbackPage", "exercise_titles", "hide_tests", "hidden_lines", "BEGIN_HIDDEN",
           "END_HIDDEN"]

BEGIN_HIDDEN, END_HIDDEN = "### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"


@functools.lru_cache(maxsize=64)
def _titles(path, mtime):
    nb = nbformat.read(path, as_version=4)
    titles, heading = {}, ""
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            lines = [line.lstrip("#").strip() for line in cell.source.splitlines() if line.startswith("#")]
            heading = lines[-1] if lines else heading
        grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
        if cell.metadata.get("nbgrader", {}).get("grade") and grade_id:
            titles[grade_id] = heading or grade_id
    return titles


def exercise_titles(source_notebook):
    """``{grade_id: title}`` of the graded cells of the lecture's own notebook (the heading above each)."""
    path = Path(source_notebook)
    return dict(_titles(str(path), path.stat().st_mtime_ns))


def hide_tests(source, outcome):
    """``source`` with each hidden block (markers included) replaced by the line ``# hidden test: <outcome>``."""
    out, hidden = [], False
    for line in source.splitlines():
        if line.strip().startswith(BEGIN_HIDDEN):
            hidden = True
            out.append(line[:len(line) - len(line.lstrip())] + f"# hidden test: {outcome}")
        elif hidden and line.strip().startswith(END_HIDDEN):
            hidden = False
        elif not hidden:
            out.append(line)
    return "\n".join(out)


class FeedbackCells(NbGraderPreprocessor):
    """Hidden tests replaced by their outcome, instructor cells out, graded cells titled (see the module)."""

    titles = Dict(help="{grade_id: exercise title} of the lecture's graded cells").tag(config=True)

    def preprocess(self, nb, resources):
        from .course import first_error, why_zero
        from .execute import is_test

        nb.cells = [cell for cell in nb.cells if "instructor" not in cell.metadata.get("tags", [])]
        hidden = hidden_lines(cell.source for cell in nb.cells if is_test(cell))
        for cell in nb.cells:
            for output in cell.get("outputs", []):
                _scrub(output, hidden)
            meta = cell.metadata.get("nbgrader", {})
            if meta.get("grade"):
                meta["title"] = self.titles.get(meta.get("grade_id"), meta.get("grade_id", ""))
            if not is_test(cell):
                continue
            passed = meta.get("score") is not None and float(meta["score"]) >= float(meta.get("points", 0))
            why = (why_zero(cell) or first_error(cell)).splitlines()
            cell.source = hide_tests(cell.source, "passed" if passed else
                                     f"failed — {why[0] if why else 'no points'}")
        return nb, resources


def hidden_lines(sources):
    """The non-blank lines (stripped) of every hidden block of these test-cell sources."""
    lines, hidden = set(), False
    for source in sources:
        for line in source.splitlines():
            if line.strip().startswith(BEGIN_HIDDEN):
                hidden = True
            elif line.strip().startswith(END_HIDDEN):
                hidden = False
            elif hidden and line.strip():
                lines.add(line.strip())
    return lines


def _scrub(output, hidden):
    """An output without a line of a hidden test: an error keeps its ``Name: first line`` only (a traceback,
    or nbclient's timeout and dead-kernel messages, quote the cell's source); other text loses those lines."""
    def keep(text):
        return "\n".join(line for line in text.splitlines() if line.strip() not in hidden)

    if output.get("output_type") == "error":
        first = keep(str(output.get("evalue", ""))).strip().splitlines()
        output["evalue"] = first[0] if first else ""
        output["traceback"] = [f"{output.get('ename', '')}: {output['evalue']}"]
    elif output.get("output_type") == "stream":
        output["text"] = keep(output.get("text", ""))
    else:
        for kind, value in output.get("data", {}).items():
            if isinstance(value, str) and kind.startswith("text/"):
                output["data"][kind] = keep(value)


# --- the page: nbgrader's feedback template, named exercises, math as MathML, no script ----------

MATH_TAGS = {"math", "mrow", "mi", "mn", "mo", "ms", "mtext", "mspace", "msub", "msup", "msubsup", "mfrac",
             "msqrt", "mroot", "mover", "munder", "munderover", "mtable", "mtr", "mtd", "mstyle", "mpadded",
             "mphantom", "menclose", "semantics", "annotation", "merror"}
MATH_ATTRIBUTES = {"display", "mathvariant", "stretchy", "fence", "separator", "lspace", "rspace", "columnalign",
                   "rowspacing", "columnspacing", "accent", "accentunder", "movablelimits", "largeop", "symmetric",
                   "displaystyle", "scriptlevel", "width", "height", "depth", "linethickness", "notation",
                   "encoding", "minsize", "maxsize", "form", "xmlns"}
TEMPLATES = Path(__file__).parent / "templates"     # tsidedu_feedback/page.html.j2: the page (nbconvert)


def markdown_to_html(source):
    """Markdown to HTML for the page: math as MathML (no MathJax, no network), the result through nh3."""
    import latex2mathml.converter
    import nh3
    from markdown_it import MarkdownIt
    from mdit_py_plugins.dollarmath import dollarmath_plugin

    def math(tex, display):
        try:
            return latex2mathml.converter.convert(tex, display="block" if display else "inline")
        except Exception:                       # TeX it cannot read stays TeX, as text
            return f"<code>{nh3.clean_text(tex)}</code>"

    md = MarkdownIt("commonmark", {"html": True}).enable("table").use(dollarmath_plugin, double_inline=True)
    md.add_render_rule("math_inline", lambda self, tokens, i, options, env: math(tokens[i].content, False))
    md.add_render_rule("math_inline_double", lambda self, tokens, i, options, env: math(tokens[i].content, True))
    md.add_render_rule("math_block", lambda self, tokens, i, options, env: math(tokens[i].content, True))
    md.add_render_rule("math_block_label", lambda self, tokens, i, options, env: math(tokens[i].content, True))
    attributes = {tag: set(values) for tag, values in nh3.ALLOWED_ATTRIBUTES.items()}
    attributes.update({tag: attributes.get(tag, set()) | MATH_ATTRIBUTES for tag in MATH_TAGS})
    return nh3.clean(md.render(source), tags=nh3.ALLOWED_TAGS | MATH_TAGS, attributes=attributes,
                     url_schemes={"http", "https", "mailto"})



# --- the page, rendered on the worker at the end of the job ------------------------------------

class FeedbackPage(NbGraderPreprocessor):
    """The last step of a grading job, on the worker: the executed notebook made inert, its page rendered.

    The notebook is cleaned in place (:func:`~tsidedu.instructor.sanitize.clean_notebook`, the
    lecture's own markdown kept): that is what comes back to be recorded. Its feedback page goes to
    ``resources["feedback"]`` (UTF-8 bytes), rendered from a copy: scores and comments as nbgrader's
    ``GetGrades`` reads them back after a fresh autograde, the late penalty of ``seconds_late`` by the
    course's ``AssignLatePenalties`` plugin, :class:`FeedbackCells`, then the ``tsidedu_feedback``
    template (no script, math as MathML) -- without nbconvert's BeautifulSoup pass over the page.
    """

    notebook = Unicode(help="the notebook's name (the lecture), the page's title").tag(config=True)
    titles = Dict(help="{grade_id: exercise title} of the lecture's graded cells").tag(config=True)
    course_sources = List(Unicode(), help="markdown sources of the lecture's own notebook, kept").tag(config=True)
    seconds_late = Float(0.0, help="how late the submission is (nbgrader's total_seconds_late)").tag(config=True)

    def preprocess(self, nb, resources):
        from .sanitize import clean_notebook

        clean_notebook(nb, self.course_sources)
        page = copy.deepcopy(nb)
        score, max_score = _read_back_grades(page)
        penalty = self._late_penalty(score)
        page, _ = FeedbackCells(titles=self.titles).preprocess(page, {})
        html, _ = _exporter().from_notebook_node(page, resources={"nbgrader": {
            "notebook": self.notebook, "score": score - penalty, "max_score": max_score, "late_penalty": penalty}})
        resources["feedback"] = html.encode("utf-8")
        return nb, resources

    def _late_penalty(self, score):
        """nbgrader's ``AssignLatePenalties`` arithmetic: the plugin's penalty, kept within [0, score]."""
        if self.seconds_late <= 0:
            return 0.0
        from nbgrader.preprocessors import AssignLatePenalties

        late = AssignLatePenalties(parent=self)
        late.init_plugin()
        penalty = late.plugin_inst.late_submission_penalty("", score, self.seconds_late)
        return 0.0 if penalty is None else min(max(float(penalty), 0.0), score)


def _read_back_grades(nb):
    """Each graded cell's ``score``/``points`` and each answer's ``comment`` in its metadata, as nbgrader's
    ``GetGrades`` finds them in the gradebook after ``SaveAutoGrades``; returns (score, max score)."""
    from nbgrader import utils

    score = max_score = 0.0
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if utils.is_solution(cell) or utils.is_task(cell):
            unchanged = meta.get("checksum") == utils.compute_checksum(cell) and not utils.is_task(cell)
            meta["comment"] = "No response." if unchanged else None
        if utils.is_grade(cell) or utils.is_task(cell):
            auto, points = utils.determine_grade(cell)
            meta["score"], meta["points"] = auto, points
            score, max_score = score + float(auto or 0), max_score + float(points or 0)
    return score, max_score


@functools.lru_cache(maxsize=1)
def _exporter():
    """The page's exporter (built once per process: loading the template is the slow part)."""
    import nbgrader
    from nbconvert.exporters import HTMLExporter, TemplateExporter
    from nbconvert.filters.highlight import Highlight2HTML
    from nbconvert.filters.widgetsdatatypefilter import WidgetsDataTypeFilter
    from nbconvert.preprocessors import CSSHTMLHeaderPreprocessor
    from traitlets.config import Config

    class PageExporter(HTMLExporter):
        def from_notebook_node(self, nb, resources=None, **kw):
            """HTMLExporter's, but for its final BeautifulSoup pass (alt texts, tab stops) over the page."""
            info = nb.metadata.get("language_info", {})
            self.register_filter("highlight_code", Highlight2HTML(
                pygments_lexer=info.get("pygments_lexer", info.get("name")), parent=self))
            resources = self._init_resources(resources)
            self.register_filter("filter_data_type", WidgetsDataTypeFilter(
                notebook_metadata=self._nb_metadata, parent=self, resources=resources))
            return TemplateExporter.from_notebook_node(self, nb, resources, **kw)

    templates = Path(nbgrader.__file__).parent / "server_extensions" / "formgrader" / "templates"
    exporter = PageExporter(config=Config({"HTMLExporter": {
        "template_name": "tsidedu_feedback", "template_file": "page.html.j2",
        "extra_template_basedirs": [str(TEMPLATES), str(templates)], "filters": {"markdown2html": markdown_to_html}}}))
    exporter.register_preprocessor(CSSHTMLHeaderPreprocessor(), enabled=True)
    return exporter
