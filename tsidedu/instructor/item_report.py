"""``tsidedu report``: where the class struggles, per lecture and exercise (test cell).

From the gradebook (:mod:`tsidedu.instructor.scores`) and the autograded notebooks' error
outputs, for each test cell of each lecture:

- the mean score (fraction of its points) over the graded submissions, and the shares that got
  full, partial and zero marks;
- its discrimination: the correlation across graded students of the cell's score with the rest
  of the lecture (the lecture's total minus this cell), the corrected item-total correlation of
  classical test theory; empty when either has no spread;
- its most frequent failure messages, grouped with the numbers masked (``J is 0.01 kg·m²,
  expected 0.00012 kg·m²`` and ``J is 2 kg·m², expected 0.5 kg·m²`` are one message, counted twice).

Ungraded submissions ("not graded: ...") are counted as such and left out of every figure, never
taken as zeros. The terminal gets the table; ``report.html`` next to ``grades.csv`` gets the same
tables and two plots (matplotlib, PNG embedded): the mean per exercise, and the histogram of the
lecture's totals. Every message in the page is HTML-escaped.
"""
from __future__ import annotations

import base64
import html
import io
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import numpy as np

__all__ = ["Item", "items", "mask", "failures", "report", "write_html"]

NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")   # not in a name
MESSAGES = 3          # failure messages shown per exercise


def mask(message):
    """The message with every number (not one inside a name) replaced by ``…`` and runs of them
    (arrays) folded into one; first line only.

    >>> mask("AssertionError: J is 0.01002 kg·m², expected 1.2e-04 kg·m² at Jm=2e-05, n=0.01")
    'AssertionError: J is … kg·m², expected … kg·m² at Jm=…, n=…'
    >>> mask("q2 is [0.1 -2.5  3], expected [1 2 3]")
    'q2 is […], expected […]'
    """
    line = NUMBER.sub("…", message.strip().split("\n")[0])
    return re.sub(r"…(?:[\s,;]+…)+", "…", line)[:200]


@dataclass
class Item:
    """One test cell's figures over the graded submissions of a lecture."""

    lecture: str
    cell: str
    points: float
    scores: list = field(default_factory=list)      # per graded student
    rest: list = field(default_factory=list)        # the lecture's total minus this cell, same order
    messages: Counter = field(default_factory=Counter)

    @property
    def mean(self):
        return float(np.mean(self.scores)) / self.points if self.scores and self.points else float("nan")

    def share(self, kind):
        """Share of graded submissions with ``kind`` "full", "partial" or "zero" marks."""
        if not self.scores:
            return float("nan")
        s = np.asarray(self.scores)
        hit = {"full": s >= self.points, "zero": s <= 0, "partial": (s > 0) & (s < self.points)}[kind]
        return float(np.mean(hit))

    @property
    def discrimination(self):
        """Pearson correlation of the cell with the rest of the lecture (nan without spread)."""
        s, r = np.asarray(self.scores, float), np.asarray(self.rest, float)
        if len(s) < 3 or np.ptp(s) == 0 or np.ptp(r) == 0:
            return float("nan")
        return float(np.corrcoef(s, r)[0, 1])


def failures(nb):
    """``{grade_id: message}`` of the failed test cells of an autograded notebook (error, else stderr)."""
    out = {}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type != "code" or not meta.get("grade") or meta.get("solution"):
            continue
        errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
        stderr = [o.get("text", "") for o in cell.get("outputs", [])
                  if o.get("output_type") == "stream" and o.get("name") == "stderr"]
        if errors:
            out[meta.get("grade_id", "?")] = f"{errors[0].get('ename', '')}: {errors[0].get('evalue', '')}"
        elif stderr:
            out[meta.get("grade_id", "?")] = "wrote to stderr: " + stderr[0].strip()
    return out


def items(c, t, lecture):
    """``([Item per test cell], counts)`` of one lecture of the table ``t``; counts: graded, ungraded,
    not submitted."""
    cells = t.points[lecture]
    result = {g: Item(lecture, g, p) for g, p in cells.items()}
    counts = Counter()
    for s in t.students:
        e = t.entry(s.id, lecture)
        counts["graded" if e.graded else "not submitted" if e.status == "not submitted" else "ungraded"] += 1
        if not e.graded:
            continue
        total = sum(e.cells.get(g, 0.0) for g in cells)
        for g, item in result.items():
            item.scores.append(e.cells.get(g, 0.0))
            item.rest.append(total - e.cells.get(g, 0.0))
        path = c.notebook(c.autograded / s.id, lecture)
        if path.is_file():
            try:
                why = failures(nbformat.read(path, as_version=4))
            except Exception:                 # an unreadable autograded notebook: scores still count
                why = {}
            for g, message in why.items():
                if g in result and e.cells.get(g, 0.0) < result[g].points:
                    result[g].messages[mask(message)] += 1
    return list(result.values()), counts


def report(course="course", lectures=()):
    """Print the per-exercise table of ``lectures`` (all graded) and write ``report.html``; returns 0."""
    from .course import load, rel
    from .scores import read

    c = load(course)
    t = read(c.root, lectures)
    results = {}
    for lecture in t.lectures:
        its, counts = items(c, t, lecture)
        totals = [t.entry(s.id, lecture).score for s in t.students if t.entry(s.id, lecture).graded]
        results[lecture] = (its, counts, totals)
        print_table(lecture, its, counts, t.max_score(lecture))
    out = write_html(results, c.root / "report.html", {a: t.max_score(a) for a in t.lectures})
    print(f"\nreport: {rel(out)}")
    return 0


def _counts_line(counts):
    return ", ".join(f"{counts[k]} {k}" for k in ("graded", "ungraded", "not submitted") if counts[k])


def _fmt(x, spec=".2f"):
    return "-" if x != x else format(x, spec)       # nan: "-"


def print_table(lecture, its, counts, max_score):
    """The terminal table of one lecture: a row per test cell, then its top failure messages."""
    print(f"\n{lecture} ({max_score:g} points): {_counts_line(counts)} (ungraded ones are not in the figures)")
    width = max([len("exercise")] + [len(i.cell) for i in its])
    print(f"  {'exercise':<{width}}  points  mean  full  partial  zero  discr.")
    for i in its:
        print(f"  {i.cell:<{width}}  {i.points:6g}  {_fmt(i.mean)}  {_fmt(i.share('full'), '4.0%')}  "
              f"{_fmt(i.share('partial'), '7.0%')}  {_fmt(i.share('zero'), '4.0%')}  {_fmt(i.discrimination, '+.2f')}")
    for i in its:
        for message, n in i.messages.most_common(MESSAGES):
            print(f"    {i.cell}: {n} x {message}")


def _png(fig):
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(lecture, its, totals, max_score):
    """(bar chart of the means, histogram of the totals) as base64 PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4, 0.5 * len(its)), 3))
    ax.bar(range(len(its)), [0 if i.mean != i.mean else i.mean for i in its], color="#4a7")
    ax.set_xticks(range(len(its)), [i.cell for i in its], rotation=60, ha="right", fontsize=7)
    ax.set_ylim(0, 1)
    ax.set_ylabel("mean score / points")
    ax.set_title(f"{lecture}: mean per exercise")
    bars = _png(fig)
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.hist(totals, bins=np.linspace(0, max_score or 1, 11), color="#47a")
    ax.set_xlabel(f"total (of {max_score:g})")
    ax.set_ylabel("students")
    ax.set_title(f"{lecture}: totals of the graded")
    return bars, _png(fig)


def write_html(results, path, max_scores):
    """``report.html``: per lecture the counts, the table, the failure messages and the two plots."""
    e = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>class report</title>",
             "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; img-src data:; "
             "style-src 'unsafe-inline'\">",
             "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}td,th{border:1px solid "
             "#ccc;padding:2px 6px;text-align:right}td:first-child{text-align:left}</style></head><body>",
             "<h1>Where the class struggles</h1>"]
    for lecture, (its, counts, totals) in results.items():
        bars, hist = _plots(lecture, its, totals, max_scores[lecture])
        parts.append(f"<h2>{e(lecture)}</h2><p>{e(_counts_line(counts))}; ungraded submissions are not in "
                     "the figures.</p><table><tr><th>exercise</th><th>points</th><th>mean</th><th>full</th>"
                     "<th>partial</th><th>zero</th><th>discrimination</th><th>most frequent failures</th></tr>")
        for i in its:
            msgs = "<br>".join(f"{n} &times; {e(m)}" for m, n in i.messages.most_common(MESSAGES))
            parts.append(f"<tr><td>{e(i.cell)}</td><td>{i.points:g}</td><td>{_fmt(i.mean)}</td>"
                         f"<td>{_fmt(i.share('full'), '.0%')}</td><td>{_fmt(i.share('partial'), '.0%')}</td>"
                         f"<td>{_fmt(i.share('zero'), '.0%')}</td><td>{_fmt(i.discrimination, '+.2f')}</td>"
                         f"<td style='text-align:left'>{msgs}</td></tr>")
        parts.append(f"</table><p><img alt='mean per exercise' src='data:image/png;base64,{bars}'>"
                     f"<img alt='histogram of totals' src='data:image/png;base64,{hist}'></p>")
    parts.append("</body></html>")
    Path(path).write_text("\n".join(parts), encoding="utf-8")
    return Path(path)
