"""tsidedu similarity: planted copies found, honest answers not, student text escaped, the command's outputs."""
import importlib.util
import re
from pathlib import Path

import pytest
from instructor_course import course, solution_answers, submit

from tsidedu.cli import main
from tsidedu.instructor import similarity, withhold

REPO = Path(__file__).resolve().parents[1]


def _benchmark():
    spec = importlib.util.spec_from_file_location("similarity_benchmark", REPO / "benchmarks" / "similarity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_planted_copies_are_found_and_honest_answers_are_not():
    recall, flagged, honest, missed, wrong = _benchmark().measure()
    assert honest >= 90, "the planted set must hold enough honest pairs to measure a 5 % rate"
    assert recall >= 0.9, f"missed planted copies: {missed}"
    assert flagged / honest <= 0.05, f"honest pairs flagged: {wrong}"


def test_the_pasted_source_is_the_package_reference():
    planted = _benchmark().planted()["01_dc_motor"][0]["paste_dc_pd_position_gains"]["dc_pd_position_gains"]
    refs = similarity.reference_sources("01_dc_motor", ["overshoot"])
    graded_against = {f"{m}.{n}" for m, names in withhold.references("01_dc_motor").items() for n in names}
    assert set(refs) == graded_against | {"tsidedu.response.overshoot"}
    assert "tsidedu.response.pd_gains" in refs
    body = refs["tsidedu.response.pd_gains"].split('"""')[-1]
    assert body.strip() and body in planted


def test_renaming_and_comments_do_not_hide_a_copy_but_the_stub_alone_matches_nothing():
    stub = 'def f(a, b):\n    """Doc."""\n    # YOUR CODE HERE\n    raise NotImplementedError()'
    original = ('def f(a, b):\n    """Doc."""\n    total = a + 2.0 * b\n    scaled = np.sqrt(total) / a\n'
                '    limit = np.minimum(scaled, 3.0 * b)\n    return scaled * total, total - b + limit')
    renamed = re.sub(r"\btotal\b", "s", re.sub(r"\bscaled\b", "q", original))
    renamed = renamed.replace("    s = a", "    # my own way\n    s = a")
    pairs = similarity.compare("L", {"ann": {"ex": original}, "bob": {"ex": renamed}, "cy": {"ex": stub}},
                               boiler=[stub])
    assert [(p.a, p.b, p.flagged) for p in pairs] == [("ann", "bob", True)]
    assert pairs[0].score >= 0.9


def test_the_report_escapes_every_student_text(tmp_path):
    attack = ('def f(a, b):\n    """</pre><script>alert(1)</script>"""\n    x = "<img src=x onerror=alert(2)>"\n'
              '    total = a + 2.0 * b\n    scaled = np.sqrt(total) / a\n    return scaled * total, x')
    pairs = similarity.compare("L<script>", {"<b>ann</b>": {"ex": attack}, "bob": {"ex": attack}})
    assert pairs and pairs[0].flagged
    page = similarity.write_html({"L<script>": (pairs, ["<i>eve</i>: NotJSONError"])},
                                 tmp_path / "s.html").read_text()
    for raw in ("<script", "<img", "<b>ann", "<i>eve"):
        assert raw not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "&lt;img src=x" in page
    assert "<mark>" in page and "Content-Security-Policy" in page


def test_the_command_ranks_a_copy_first_and_writes_the_page_next_to_grades(tmp_path, capsys):
    c = course(tmp_path, ["01_dc_motor"])
    sol = solution_answers("01_dc_motor")
    copied = re.sub(r"\bblock\b", "big", sol["dc_zoh"]).replace("### BEGIN SOLUTION", "# mine")
    submit(c, "ada", "01_dc_motor", sol)
    submit(c, "ben", "01_dc_motor", {"dc_zoh": copied})
    submit(c, "cyd", "01_dc_motor")                                       # the untouched release
    submit(c, "dan", "01_dc_motor", text="{not json")
    assert main(["similarity", "--course", str(c.root), "01_dc_motor"]) == 0
    out = capsys.readouterr().out
    first = out.split("FLAG")[0].splitlines()[-1].split()
    assert first[:3] == ["dc_zoh", "ada", "ben"], out
    assert "not compared (unreadable notebook): dan: NotJSONError" in out
    assert "cyd" not in out.split("not compared")[0]              # the stub is boilerplate: no match
    page = (c.root / "similarity.html").read_text()
    assert "ada" in page and "<mark>" in page
    (c.root / "similarity.html").unlink()
    line = similarity.grade_line(c.root, ["01_dc_motor"])          # the line of the grade report
    assert line.startswith("similarity: flagged pairs 01_dc_motor: 1 (") and line.endswith("similarity.html)")
    assert (c.root / "similarity.html").is_file()


def test_a_lecture_without_its_release_is_a_clear_error(tmp_path):
    c = course(tmp_path, ["01_dc_motor"])
    (c.notebook(c.release, "01_dc_motor")).unlink()
    with pytest.raises(ValueError, match="release 01_dc_motor"):
        similarity.similarity(c.root, ["01_dc_motor"])
