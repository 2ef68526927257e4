"""``tsidedu similarity``: answer cells compared across the class and with the package's own source.

Per lecture and exercise (an answer cell, by its nbgrader ``grade_id``), every student's answer is
fingerprinted with copydetect (the winnowing of MOSS: Schleimer, Wilkerson and Aiken, "Winnowing:
local algorithms for document fingerprinting") and compared with every classmate's answer to the
same exercise and with the references: the source of the ``tsidedu`` functions the lecture's test
cells grade against (:func:`tsidedu.instructor.withhold.references`) and of any package function of
the same name as one the answer defines. copydetect's tokenizer replaces identifiers by one letter
and drops comments and whitespace, so renamed variables and re-commented code still match; the
fingerprints of the release's stub and of the code the lecture prints (its locked code cells and
the code blocks of its text) are boilerplate and never count.

A pair is *flagged* when the larger of its two copydetect similarities (the share of a side's
fingerprinted code found in the other) is at least :data:`THRESHOLD` and the matching code is at
least :data:`MIN_MATCH` filtered characters long (an honest one-line answer matches everyone's).
Results: a ranked table in the terminal and ``similarity.html`` next to ``grades.csv``, each
flagged pair side by side with the matching code highlighted. Every student text in the page is
HTML-escaped (copydetect's ``highlight_overlap(escape_html=True)`` and :func:`html.escape`).
"""
from __future__ import annotations

import ast
import functools
import html
import importlib
import inspect
import io
import re
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path

import nbformat
import numpy as np

__all__ = ["Pair", "answers", "boilerplate", "reference_sources", "compare", "similarity", "grade_line",
           "write_html", "THRESHOLD", "MIN_MATCH", "NOISE", "WINDOW"]

NOISE = 12          # copydetect k: filtered characters per fingerprinted k-gram
WINDOW = 1          # winnowing window (1: every k-gram; answer cells are short)
THRESHOLD = 0.6     # flagged: max(similarity of either side) >= this ...
MIN_MATCH = 40      # ... and at least this many filtered characters match
REFERENCE = "package:"   # prefix of a reference's name in a pair
FENCE = re.compile(r"```(?:python|py)?\n(.*?)```", re.S)


@dataclass
class Pair:
    """Two answers to one exercise (``b`` may be a reference, ``package:<qualified name>``)."""

    lecture: str
    exercise: str
    a: str
    b: str
    score: float                     # max of the two sides' similarities
    matched: int                     # filtered characters matching
    flagged: bool
    prints: tuple = field(default=(), repr=False)     # the two copydetect fingerprints

    def highlighted(self):
        """The two sources as escaped HTML with the matching code in ``<mark>`` (copydetect's slices)."""
        from copydetect.detector import compare_files

        fa, fb = self.prints
        return _highlight(fa, fb, compare_files(fa, fb)[2])


def _fingerprint(code, name, boiler=None):
    from copydetect import CodeFingerprint

    return CodeFingerprint(name, NOISE, WINDOW, boilerplate=boiler, language="python", fp=io.StringIO(code))


def answers(nb):
    """``{grade_id: source}`` of a notebook's answer cells (nbgrader ``solution`` code cells)."""
    out = {}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "code" and meta.get("solution") and meta.get("grade_id"):
            out[meta["grade_id"]] = cell.source
    return out


def boilerplate(release_nb):
    """The release's stubs and printed code: its locked code cells and the code blocks of its text."""
    parts = list(answers(release_nb).values())
    for cell in release_nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "code" and not meta.get("solution"):
            parts.append(cell.source)
        elif cell.cell_type == "markdown":
            parts.extend(FENCE.findall(cell.source))
    return parts


def reference_sources(lecture, defined=(), solutions=None):
    """``{qualified name: source}`` of the package functions ``lecture`` grades against, and of any
    package function named as one in ``defined`` (the function names the answers define)."""
    from . import withhold

    names = {f"{module}.{name}" for module, qual in
             withhold.references(lecture, **({"solutions": solutions} if solutions else {})).items()
             for name in qual}
    wanted = set(defined)
    for module, functions in _package_functions().items():
        names.update(f"{module}.{name}" for name in functions & wanted)
    out = {}
    for dotted in sorted(names):
        obj = _resolve(dotted)
        obj = getattr(obj, "fget", obj)           # a property: its getter
        try:
            source = inspect.getsource(obj)
        except (OSError, TypeError):
            continue
        if source not in out.values():            # a function re-exported by its package: once
            out[dotted] = source
    return out


@functools.cache
def _package_functions():
    """``{module: {top-level function names}}`` of the package (not ``tsidedu.instructor``), read with
    :mod:`ast` (importing every module to look for a name would load the robot models and viewers)."""
    import tsidedu

    root = Path(tsidedu.__file__).parent
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if "instructor" in parts or any(p.startswith("_") and p != "__init__" for p in parts):
            continue
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        out[module] = {n.name for n in tree.body if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")}
    return out


def _resolve(dotted):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = inspect.getattr_static(obj, attr) if isinstance(obj, type) else getattr(obj, attr)
        return obj
    raise ValueError(f"cannot import {dotted}")


def compare(lecture, by_student, references=None, boiler=(), top=None):
    """Every pair of answers per exercise, and each answer against each reference; pairs ranked.

    ``by_student``: ``{student: {grade_id: source}}``; ``references``: ``{name: source}``;
    ``boiler``: sources whose fingerprints never count. Returns the pairs with any match, highest
    score first (``top``: keep at most that many); pairs that cannot be flagged (:func:`_may_flag`)
    are left out.
    """
    boiler_hashes = np.array(sorted(set().union(*[_fingerprint(b, "boilerplate").hashes for b in boiler]))
                             if boiler else [], dtype=np.int64)
    refs = {REFERENCE + name: _fingerprint(src, name) for name, src in (references or {}).items()}
    pairs = []
    exercises = sorted({g for answered in by_student.values() for g in answered})
    for exercise in exercises:
        prints = {}
        for student, answered in sorted(by_student.items()):
            if exercise in answered:
                fp = _fingerprint(answered[exercise], student, boiler_hashes)
                if fp.hashes:
                    prints[student] = fp
        candidates = list(combinations(sorted(prints), 2)) + [(s, r) for s in sorted(prints) for r in refs]
        scored = {}                       # (filtered code, filtered code): (matched, score); equal codes score once
        for a, b in candidates:
            fa, fb = prints[a], prints.get(b) or refs[b]
            reference = b.startswith(REFERENCE)
            key = (fa.filtered_code, fb.filtered_code, reference)
            if key not in scored:
                scored[key] = _score(fa, fb, reference) if _may_flag(fa, fb, reference) else None
            if scored[key] is None:
                continue
            matched, score = scored[key]
            pairs.append(Pair(lecture, exercise, a, b, score, matched,
                              bool(score >= THRESHOLD and matched >= MIN_MATCH), (fa, fb)))
    pairs.sort(key=lambda p: (-p.flagged, -p.score, -p.matched, p.exercise, p.a, p.b))
    return pairs[:top] if top else pairs


def _score(fa, fb, reference):
    """``(matched characters, score)`` of a pair: copydetect's overlap and similarities (those of
    :func:`copydetect.detector.compare_files`, without mapping the slices back to the raw code)."""
    from copydetect.utils import find_fingerprint_overlap, get_copied_slices

    idx_a, idx_b = find_fingerprint_overlap(fa.hashes, fb.hashes, fa.hash_idx, fb.hash_idx)
    sa, sb = get_copied_slices(idx_a, fa.k), get_copied_slices(idx_b, fb.k)
    matched = int(np.sum(sa[1] - sa[0]))
    sim_a = matched / fa.token_coverage
    return matched, (sim_a if reference else max(sim_a, float(np.sum(sb[1] - sb[0])) / fb.token_coverage))


def _may_flag(fa, fb, reference):
    """Whether the pair can reach the flag (an exact bound, without copydetect's comparison).

    copydetect merges the positions of the shared fingerprints into slices at most ``NOISE``
    characters per position long, so a side matches at most ``NOISE`` x its positions of shared
    fingerprints: below :data:`MIN_MATCH`, or below :data:`THRESHOLD` of its fingerprinted
    code on the side(s) that count, the pair cannot be flagged.
    """
    shared = fa.hashes & fb.hashes
    if not shared:
        return False
    bound_a = NOISE * sum(len(fa.hash_idx[h]) for h in shared)
    if bound_a < MIN_MATCH:
        return False
    if bound_a >= THRESHOLD * fa.token_coverage or reference:
        return bound_a >= THRESHOLD * fa.token_coverage
    return NOISE * sum(len(fb.hash_idx[h]) for h in shared) >= THRESHOLD * fb.token_coverage


def _highlight(fa, fb, slices):
    """The two raw sources as escaped HTML with the matching code in ``<mark>``."""
    from copydetect.utils import highlight_overlap

    out = []
    for fp, sl in zip((fa, fb), slices):
        if np.size(sl) == 0:
            out.append(html.escape(fp.raw_code))
            continue
        text, _ = highlight_overlap(fp.raw_code, np.asarray(sl), "<mark>", "</mark>", escape_html=True)
        out.append(text)
    return tuple(out)


# --- the course -----------------------------------------------------------------------------------

def class_answers(c, lecture):
    """``({student: {grade_id: source}}, [unreadable notebooks])`` of ``course/submitted``."""
    by_student, unreadable = {}, []
    for student in c.students():
        path = c.notebook(c.submitted / student, lecture)
        if not path.is_file():
            continue
        try:
            by_student[student] = answers(nbformat.read(path, as_version=4))
        except Exception as error:          # not JSON, not a notebook: reported, never fatal
            unreadable.append(f"{student}: {type(error).__name__}")
    return by_student, unreadable


def lecture_pairs(c, lecture):
    """The ranked pairs of one lecture of the course ``c``, and the unreadable notebooks."""
    by_student, unreadable = class_answers(c, lecture)
    release = nbformat.read(c.notebook(c.release, lecture), as_version=4)
    defined = {n for answered in by_student.values() for src in answered.values()
               for n in re.findall(r"^def (\w+)", src, re.M)}
    refs = reference_sources(lecture, defined, solutions=c.source)
    return compare(lecture, by_student, refs, boilerplate(release)), unreadable


def similarity(course="course", lectures=(), top=20):
    """Compare the answers of ``lectures`` (all); print the ranked table, write ``similarity.html``.

    Returns 0 (1 when no lecture had submissions).
    """
    from .course import load, pick, rel

    c = load(course)
    results, any_class = {}, False
    for lecture in pick(c, lectures):
        if not c.notebook(c.release, lecture).is_file():
            raise ValueError(f"{rel(c.notebook(c.release, lecture))} is missing: run `tsidedu release {lecture}`")
        pairs, unreadable = lecture_pairs(c, lecture)
        any_class = any_class or bool(pairs) or any(
            c.notebook(c.submitted / s, lecture).is_file() for s in c.students())
        results[lecture] = (pairs, unreadable)
        print_table(lecture, pairs, unreadable, top)
    out = c.root / "similarity.html"
    write_html(results, out)
    print(f"\nsimilarity report: {rel(out)} (flagged: similarity >= {THRESHOLD:g} and >= {MIN_MATCH} "
          "matching characters after normalising identifiers and comments)")
    return 0 if any_class else 1


def grade_line(course, lectures):
    """One line for the grade report: the flagged pairs per lecture and where the page is."""
    from .course import load, pick, rel

    c = load(course)
    results = {a: lecture_pairs(c, a) for a in pick(c, lectures) if c.notebook(c.release, a).is_file()}
    out = c.root / "similarity.html"
    write_html(results, out)
    counts = ", ".join(f"{a}: {sum(p.flagged for p in pairs)}" for a, (pairs, _) in results.items())
    return f"similarity: flagged pairs {counts or 'none'} ({rel(out)})"


def print_table(lecture, pairs, unreadable=(), top=20):
    """The ranked table of one lecture: flagged pairs, then the highest others up to ``top`` rows."""
    flagged = [p for p in pairs if p.flagged]
    print(f"\n{lecture}: {len(flagged)} flagged pair(s) of {len(pairs)} with any match")
    rows = pairs[:max(top, len(flagged))]
    if rows:
        wa = max(len("student"), *(len(p.a) for p in rows))
        wb = max(len("similar to"), *(len(p.b) for p in rows))
        we = max(len("exercise"), *(len(p.exercise) for p in rows))
        print(f"  {'exercise':<{we}}  {'student':<{wa}}  {'similar to':<{wb}}  score  chars  flag")
        for p in rows:
            print(f"  {p.exercise:<{we}}  {p.a:<{wa}}  {p.b:<{wb}}  {p.score:5.2f}  {p.matched:5d}  "
                  f"{'FLAG' if p.flagged else ''}")
    for why in unreadable:
        print(f"  not compared (unreadable notebook): {why}")


STYLE = """body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}td,th{border:1px solid #ccc;
padding:2px 6px}pre{margin:0;white-space:pre-wrap;font-size:12px}mark{background:#fd6}.pair td{vertical-align:top;
width:50%}"""


def write_html(results, path, side_by_side=200):
    """The report page: per lecture the ranked table, then each flagged pair (at most
    ``side_by_side``) with the two answers side by side. Every text is escaped."""
    e = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; style-src 'unsafe-inline'\">",
             f"<title>similarity</title><style>{STYLE}</style></head><body><h1>Similarity of answers</h1>",
             f"<p>Flagged: similarity &ge; {THRESHOLD:g} and &ge; {MIN_MATCH} matching characters after "
             "normalising identifiers and comments (copydetect). <code>package:</code> is the package's own source."
             "</p>"]
    for lecture, (pairs, unreadable) in results.items():
        flagged = [p for p in pairs if p.flagged]
        parts.append(f"<h2>{e(lecture)}: {len(flagged)} flagged pair(s)</h2><table><tr><th>exercise</th>"
                     "<th>student</th><th>similar to</th><th>score</th><th>characters</th></tr>")
        for i, p in enumerate(flagged):
            parts.append(f"<tr><td>{e(p.exercise)}</td><td><a href='#{e(lecture)}-{i}'>{e(p.a)}</a></td>"
                         f"<td>{e(p.b)}</td><td>{p.score:.2f}</td><td>{p.matched}</td></tr>")
        parts.append("</table>")
        parts += [f"<p>not compared (unreadable notebook): {e(u)}</p>" for u in unreadable]
        for i, p in enumerate(flagged[:side_by_side]):
            html_a, html_b = p.highlighted()
            parts.append(f"<h3 id='{e(lecture)}-{i}'>{e(p.exercise)}: {e(p.a)} / {e(p.b)} ({p.score:.2f})</h3>"
                         f"<table class='pair'><tr><th>{e(p.a)}</th><th>{e(p.b)}</th></tr><tr>"
                         f"<td><pre>{html_a}</pre></td><td><pre>{html_b}</pre></td></tr></table>")
    parts.append("</body></html>")
    Path(path).write_text("\n".join(parts), encoding="utf-8")
    return Path(path)
