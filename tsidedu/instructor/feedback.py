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
"""
from __future__ import annotations

import functools
from pathlib import Path

import nbformat
from nbgrader.preprocessors import NbGraderPreprocessor
from traitlets import Dict

__all__ = ["FeedbackCells", "exercise_titles", "hide_tests", "hidden_lines", "BEGIN_HIDDEN", "END_HIDDEN"]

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

