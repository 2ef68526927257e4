"""Hidden tests keep the notebook's promises.

A hidden (graded) check may not be stricter than what the student was told. For every
graded test cell of every solution notebook this reads, from the part after
``### BEGIN HIDDEN TESTS`` (and from helper functions that only the hidden part calls),

- the tolerances of ``check_function`` / ``check_value`` (``rtol``, ``atol``, their defaults
  when omitted) and of ``check_threshold`` (``margin``);
- the input ranges: ``random_inputs(..., name=(low, high[, shape]))`` and
  ``rng.uniform(low, high)`` / ``rng.integers(low, high)``, named by the keyword or the
  variable they are assigned to;

The judges a test cell calls from ``tsidedu.grading.exercises`` and ``tsidedu.instructor.hidden``
are read too, following their calls into those modules: a judge reached only from the hidden
part is hidden, one the visible part reaches states what it uses (it ships with the edition).
A call that passes ``rtol`` / ``atol`` / ``margin`` to a judge counts as that tolerance.

and asserts that each one is stated: by the exercise's markdown (the cells since the previous
test cell), written as ``rtol=1e-8`` and ``name in [low, high]`` (several names may share one
range: "`v0`, `vf` in [-60, 60]"; LaTeX as the student reads it, ``$\\theta$ in $[-2\\pi, 2\\pi]$``,
``$[10^{-4}, 3\\cdot 10^{-3}]$``, "30 %"), or by the visible part of the same test cell. A hidden
tolerance must be at least the smallest stated one of its kind, a named range must lie
inside a stated range of that name, and an unnamed range's end points must be numbers the
markdown or the visible test states.
"""
from __future__ import annotations

import ast
import copy
import math
import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
SOLUTIONS = sorted(p for p in REPO.glob("solutions/[0-9][0-9]_*/*.ipynb") if p.stem == p.parent.name)
BEGIN, END = "### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"
DEFAULTS = {"check_function": {"rtol": 1e-6, "atol": 1e-8}, "check_value": {"rtol": 1e-6, "atol": 1e-8},
            "check_threshold": {"margin": 0.02}}


_NUMBER = r"[-−]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+−]?\d+)?"
_TOKEN = rf"(?:{_NUMBER}|[-−]?\\pi|[-−]?π)"


@dataclass
class Promises:
    """Tolerances ``{kind: [values]}``, named ranges ``{name: [(low, high)]}``, loose numbers."""

    tolerances: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    unnamed: list = field(default_factory=list)
    numbers: set = field(default_factory=set)

    def add_tolerance(self, kind, value):
        self.tolerances.setdefault(kind, []).append(value)

    def add_range(self, name, low, high):
        if name is None:
            self.unnamed.append((low, high))
        else:
            self.ranges.setdefault(name, []).append((low, high))

    def merge(self, other):
        for kind, values in other.tolerances.items():
            self.tolerances.setdefault(kind, []).extend(values)
        for name, spans in other.ranges.items():
            self.ranges.setdefault(name, []).extend(spans)
        self.unnamed += other.unnamed
        self.numbers |= other.numbers
        for spans in [*other.ranges.values(), other.unnamed]:
            for low, high in spans:
                self.numbers |= {low, high}


# ---------------------------------------------------------------- reading the markdown
def _value(token):
    token = token.replace("−", "-")
    if token.lstrip("-") in ("\\pi", "π"):
        return -math.pi if token.startswith("-") else math.pi
    return float(token)


def plain(text):
    """The markdown as a student reads it: LaTeX numbers, names and intervals as plain text.

    ``$J$`` and ``$\\theta$`` become `` `J` `` and `` `theta` ``, ``$[10^{-4}, 3\\cdot 10^{-3}]$`` becomes
    ``[1e-4, 3e-3]``, ``2\\pi`` a number, and a percentage also states its fraction (``30 %`` states 0.3).
    """
    text = re.sub(rf"({_NUMBER})\s*\\(?:cdot|times)\s*10\^\{{?([-−]?\d+)\}}?", r"\1e\2", text)
    text = re.sub(r"(?<![\d.])10\^\{?([-−]?\d+)\}?", r"1e\1", text)
    text = re.sub(r"(?<![\w.])(\d+\.?\d*)\s*\\pi", lambda m: repr(float(m.group(1)) * math.pi), text)
    text = re.sub(r"\$\\?([A-Za-z]\w*)\$", r"`\1`", text)
    text = re.sub(r"\$(\[[^$\]]*\])\$", r"\1", text)
    percents = [float(x.replace("−", "-")) / 100.0 for x in re.findall(rf"({_NUMBER})\s*(?:\\,)?\s*\\?%", text)]
    return text + "".join(f" {x!r}" for x in percents)


def stated_in_markdown(text):
    """The promises a markdown text states: ``rtol=...``, ``name in [a, b]`` and every number."""
    text = plain(text)
    out = Promises()
    for kind, number in re.findall(rf"\b(rtol|atol|margin)\s*=\s*({_NUMBER})", text):
        out.add_tolerance(kind, _value(number))
    for names, low, high in re.findall(
            rf"((?:`\w+`\s*(?:,|and)?\s*)+)\s*(?:in|∈|\\in)\s*\[\s*({_TOKEN})\s*,\s*({_TOKEN})\s*\]", text):
        for name in re.findall(r"`(\w+)`", names):
            out.add_range(name, _value(low), _value(high))
    out.numbers |= {_value(t) for t in re.findall(_TOKEN, text)}
    out.numbers |= {10.0 ** int(k.replace("−", "-")) for k in re.findall(r"10\^\{?([-−]?\d+)\}?", text)}
    return out


# ---------------------------------------------------------------- reading the test code
def _number(node):
    """The value of a constant numeric expression (``1e-6``, ``-90``, ``np.pi / 2``), else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Attribute) and node.attr == "pi" or isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        x = _number(node.operand)
        return None if x is None else (-x if isinstance(node.op, ast.USub) else x)
    if isinstance(node, ast.BinOp):
        a, b = _number(node.left), _number(node.right)
        ops = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
               ast.Div: lambda: a / b, ast.Pow: lambda: a ** b}
        if a is not None and b is not None and type(node.op) in ops:
            return float(ops[type(node.op)]())
    return None


def _called(node):
    func = node.func
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None


def _parents(tree):
    parents = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[child] = node
    return parents


def _name_of_draw(node, parents):
    """The name a drawn value gets: its keyword, or the variable it is assigned to."""
    parent = parents.get(node)
    if isinstance(parent, ast.keyword):
        return parent.arg
    if isinstance(parent, ast.Assign) and len(parent.targets) == 1 and isinstance(parent.targets[0], ast.Name):
        return parent.targets[0].id
    if isinstance(parent, ast.Tuple) and isinstance(parents.get(parent), ast.Assign):
        target = parents[parent].targets[0]
        if isinstance(target, ast.Tuple) and len(target.elts) == len(parent.elts):
            slot = target.elts[parent.elts.index(node)]
            return slot.id if isinstance(slot, ast.Name) else None
    return None


def in_code(tree):
    """The tolerances and input ranges a piece of test code uses."""
    out, parents = Promises(), _parents(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            out.numbers.add(float(node.value))
        if not isinstance(node, ast.Call):
            continue
        called, keywords = _called(node), {k.arg: k.value for k in node.keywords if k.arg}
        for kind in ("rtol", "atol", "margin"):
            default = DEFAULTS.get(called, {}).get(kind)
            value = _number(keywords[kind]) if kind in keywords else default
            if value is not None:
                out.add_tolerance(kind, value)
        if called == "random_inputs":
            for name, spec in keywords.items():
                if isinstance(spec, ast.Tuple) and len(spec.elts) in (2, 3):
                    low, high = _number(spec.elts[0]), _number(spec.elts[1])
                    if low is not None and high is not None:
                        out.add_range(name, low, high)
        if called in ("uniform", "integers") and isinstance(node.func, ast.Attribute) and len(node.args) >= 2:
            low, high = _number(node.args[0]), _number(node.args[1])
            if low is not None and high is not None:
                out.add_range(_name_of_draw(node, parents), low, high - 1 if called == "integers" else high)
    return out


# ---------------------------------------------------------------- following the judges
JUDGE_PACKAGES = ("tsidedu.grading.exercises", "tsidedu.instructor.hidden")


def _is_judge_module(name):
    return any(name == p or name.startswith(p + ".") for p in JUDGE_PACKAGES)


def _bindings(tree):
    """``{local name: ("function", module, name) | ("module", module)}`` for the judge imports of a tree."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                local = alias.asname or alias.name
                if _is_judge_module(f"{node.module}.{alias.name}") and node.module in JUDGE_PACKAGES:
                    out[local] = ("module", f"{node.module}.{alias.name}")
                elif _is_judge_module(node.module):
                    out[local] = ("function", node.module, alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if _is_judge_module(alias.name) and alias.asname:
                    out[alias.asname] = ("module", alias.name)
    return out


class Judges:
    """The functions of the judge modules, read from their source (``sources`` plants other text)."""

    def __init__(self, sources=None):
        self.sources, self._modules = dict(sources or {}), {}

    def module(self, name):
        """(top-level functions by name, judge imports) of the module ``name``."""
        if name not in self._modules:
            path = REPO / (name.replace(".", "/") + ".py")
            source = self.sources[name] if name in self.sources else path.read_text() if path.exists() else ""
            tree = ast.parse(source)
            defs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
            self._modules[name] = (defs, _bindings(tree))
        return self._modules[name]

    def reached(self, tree, bindings, module=None):
        """``{(module, function): its FunctionDef}`` that ``tree`` reaches, calls followed through the modules."""
        found, todo = {}, [(tree, bindings, module)]
        while todo:
            node, names, here = todo.pop()
            for sub in ast.walk(node):
                target = None
                if isinstance(sub, ast.Name):
                    bound = names.get(sub.id)
                    if bound and bound[0] == "function":
                        target = bound[1:]
                    elif here is not None and sub.id in self.module(here)[0]:
                        target = (here, sub.id)
                elif isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name):
                    bound = names.get(sub.value.id)
                    if bound and bound[0] == "module":
                        target = (bound[1], sub.attr)
                if target is None or target in found:
                    continue
                defs, module_names = self.module(target[0])
                if target[1] in defs:
                    found[target] = defs[target[1]]
                    todo.append((defs[target[1]], module_names, target[0]))
        return found


def _parse(code):
    code = textwrap.dedent(code)
    try:
        return ast.parse(code)
    except SyntaxError:
        return ast.parse("if True:\n" + textwrap.indent(code, "    "))


def split_test_cell(source):
    """(visible code, hidden code) of a test cell."""
    lines = source.splitlines()
    starts = [i for i, line in enumerate(lines) if BEGIN in line]
    ends = [i for i, line in enumerate(lines) if END in line]
    if not starts:
        return source, ""
    begin, end = starts[0], (ends[0] if ends else len(lines))
    hidden = "\n".join(lines[begin + 1:end])
    visible = "\n".join(lines[:begin] + lines[end + 1:])
    return visible, hidden


def _visible_tree(visible):
    """The visible code; a ``try:`` left empty by the cut becomes valid with a ``pass``."""
    try:
        return ast.parse(visible)
    except SyntaxError:
        return ast.parse(re.sub(r"^(\s*)(finally:|except.*:)", r"\1    pass\n\1\2", visible, count=1, flags=re.M))


def cell_promises(markdown, source, judges=None):
    """(hidden: what the hidden part uses, stated: what the markdown and the visible part state)."""
    judges = judges or Judges()
    visible, hidden = split_test_cell(source)
    visible_tree, hidden_tree = _visible_tree(visible), _parse(hidden)
    bindings = {**_bindings(visible_tree), **_bindings(hidden_tree)}
    from_visible = judges.reached(visible_tree, bindings)
    from_hidden = judges.reached(hidden_tree, bindings)
    used_hidden = {n.id for n in ast.walk(hidden_tree) if isinstance(n, ast.Name)}
    used_visible = {n.id for n in ast.walk(visible_tree) if isinstance(n, ast.Name)}
    hidden_out = in_code(hidden_tree)
    for node in visible_tree.body:            # helpers only the hidden part calls are hidden too
        if isinstance(node, ast.FunctionDef) and node.name in used_hidden - used_visible:
            hidden_out.merge(in_code(node))
    stated = stated_in_markdown(markdown)
    visible_only = copy.deepcopy(visible_tree)
    visible_only.body = [node for node in visible_only.body
                         if not (isinstance(node, ast.FunctionDef) and node.name in used_hidden - used_visible)]
    stated.merge(in_code(visible_only))
    for key, function in from_hidden.items():
        if key not in from_visible:
            hidden_out.merge(in_code(function))
    for function in from_visible.values():
        stated.merge(in_code(function))
    return hidden_out, stated


def _close(a, b):
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300)


def broken_promises(hidden, stated):
    """What the hidden checks use that nothing stated covers (empty when the promises hold)."""
    out = []
    for kind, values in hidden.tolerances.items():
        floor = min(stated.tolerances.get(kind, [math.inf]))
        out += [f"hidden {kind}={v:g} is stricter than any stated {kind}" +
                (f" (smallest stated {floor:g})" if floor < math.inf else " (none stated)")
                for v in values if v < floor and not _close(v, floor)]
    for name, spans in hidden.ranges.items():
        for low, high in spans:
            inside = [s for s in stated.ranges.get(name, []) if s[0] <= low + 1e-12 * abs(low) and
                      high <= s[1] + 1e-12 * abs(s[1])]
            numbers_stated = all(any(_close(x, n) for n in stated.numbers) for x in (low, high))
            if not inside and not (name not in stated.ranges and numbers_stated):
                out.append(f"hidden range {name} in [{low:g}, {high:g}] is not within a stated range of "
                           f"{name} {stated.ranges.get(name, 'none stated')}")
    for low, high in hidden.unnamed:
        missing = [x for x in (low, high) if not any(_close(x, n) for n in stated.numbers)]
        if missing:
            out.append(f"hidden draw in [{low:g}, {high:g}]: {missing} stated nowhere")
    return out


def notebook_report(nb, judges=None):
    """``{grade_id: [broken promises]}`` over the graded test cells of a notebook."""
    report, markdown, judges = {}, [], judges or Judges()
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if cell.cell_type == "markdown":
            markdown.append(cell.source)
        elif meta.get("grade") and not meta.get("solution"):
            if BEGIN in cell.source:
                broken = broken_promises(*cell_promises("\n".join(markdown), cell.source, judges))
                if broken:
                    report[meta.get("grade_id", "?")] = broken
            markdown = []
    return report


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.parent.name)
def test_hidden_tests_stay_within_what_the_notebook_states(path):
    report = notebook_report(nbformat.read(path, as_version=4))
    assert report == {}, "\n".join(f"{gid}: {why}" for gid, items in report.items() for why in items)


# ---------------------------------------------------------------- the check can fail
EXERCISE = """### Exercise 1 — reflected inertia

*Tested:* `Jm` in [1e-6, 1e-3], `n` in [0.002, 0.3]; within `rtol=1e-6`, `atol=1e-12`."""
TEST = """check_function(f, g, [(2e-5, 0.01)], names=("Jm", "n"), rtol=1e-6, atol=1e-12)
### BEGIN HIDDEN TESTS
check_function(f, g, random_inputs(random_state(), 20, Jm=(1e-6, 1e-3), n=(0.002, 0.3)), rtol=1e-6, atol=1e-12)
### END HIDDEN TESTS"""


def doctored(test_source):
    nb = nbformat.v4.new_notebook()
    test = nbformat.v4.new_code_cell(test_source)
    test.metadata["nbgrader"] = {"grade": True, "solution": False, "grade_id": "ex1_test", "points": 1}
    nb.cells = [nbformat.v4.new_markdown_cell(EXERCISE), test]
    return nb


def test_a_notebook_that_keeps_its_promises_passes():
    assert notebook_report(doctored(TEST)) == {}


@pytest.mark.parametrize("change, why", [
    (("n=(0.002, 0.3)", "n=(0.002, 0.9)"), "hidden range n in [0.002, 0.9]"),
    (("1e-6, atol=1e-12)\n### END", "1e-9, atol=1e-12)\n### END"), "hidden rtol=1e-09 is stricter"),
    (("atol=1e-12)\n### END", "atol=1e-13)\n### END"), "hidden atol=1e-13 is stricter"),
    (("### END HIDDEN TESTS", "x = rng.uniform(-5.0, 5.0)\n### END HIDDEN TESTS"), "hidden range x in [-5, 5]"),
    (("### END HIDDEN TESTS", "g(rng.uniform(0.5, 7.0))\n### END HIDDEN TESTS"), "hidden draw in [0.5, 7]"),
], ids=["range-widened", "rtol-tightened", "atol-tightened", "unstated-variable", "unstated-draw"])
def test_a_doctored_notebook_fails(change, why):
    report = notebook_report(doctored(TEST.replace(*change)))
    assert list(report) == ["ex1_test"] and any(why in item for item in report["ex1_test"]), report


def test_a_real_notebook_doctored_fails():
    """01_dc_motor with the hidden gear range of its first exercise widened beyond the text."""
    nb = nbformat.read(REPO / "solutions" / "01_dc_motor" / "01_dc_motor.ipynb", as_version=4)
    cell = next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == "dc_reflected_inertia_test")
    assert "n=(0.002, 0.3)" in cell.source.split(BEGIN)[1]
    cell.source = cell.source.replace("n=(0.002, 0.3))", "n=(0.002, 0.5))")
    assert notebook_report(nb) == {"dc_reflected_inertia_test": [
        "hidden range n in [0.002, 0.5] is not within a stated range of n [(0.002, 0.3)]"]}


# ---------------------------------------------------------------- the judges are read too
JUDGE_EXERCISE = """### Exercise 2 — a design

*Tested:* `K_e` in [1e3, 5e4] N/m; within `rtol=1e-6`."""
JUDGE_TEST = """from tsidedu.grading.exercises import lxx_planted as judge
judge.check_design(f, 1e4)
### BEGIN HIDDEN TESTS
from tsidedu.instructor.hidden.lxx_planted import hidden_case
judge.check_design(f, hidden_case(random_state()))
### END HIDDEN TESTS"""
PLANTED = {
    "tsidedu.grading.exercises.lxx_planted": """
from tsidedu.grading.checks import check_value

def check_design(f, K_e):
    check_value(f(K_e), reference(K_e), rtol=1e-6)

def reference(K_e):
    return 2.0 * K_e
""",
    "tsidedu.instructor.hidden.lxx_planted": """
from tsidedu.grading.checks import check_value
from tsidedu.instructor.hidden.lxx_other import stiffness

def hidden_case(rng):
    return stiffness(rng)
""",
    "tsidedu.instructor.hidden.lxx_other": """
def stiffness(rng):
    K_e = rng.uniform(1e3, 5e4)
    return K_e
""",
}


def judged(planted):
    nb = doctored(JUDGE_TEST)
    nb.cells[0].source = JUDGE_EXERCISE
    return notebook_report(nb, Judges(planted))


def test_judges_that_keep_the_promises_pass():
    assert judged(PLANTED) == {}


@pytest.mark.parametrize("module, change, why", [
    ("tsidedu.instructor.hidden.lxx_other", ("1e3, 5e4", "1e3, 9e4"), "hidden range K_e in [1000, 90000]"),
    ("tsidedu.instructor.hidden.lxx_other", ("K_e = rng.uniform(1e3", "return rng.uniform(2e3"),
     "hidden draw in [2000, 50000]: [2000.0] stated nowhere"),
    ("tsidedu.instructor.hidden.lxx_planted", ("return stiffness(rng)",
                                               "check_value(1.0, 1.0, rtol=1e-9)\n    return stiffness(rng)"),
     "hidden rtol=1e-09 is stricter"),
], ids=["range-in-a-module-two-calls-deep", "unnamed-draw-in-a-module", "tolerance-in-a-hidden-module"])
def test_a_planted_broken_promise_in_a_judge_fails(module, change, why):
    planted = dict(PLANTED)
    planted[module] = planted[module].replace(*change)
    report = judged(planted)
    assert list(report) == ["ex1_test"] and any(why in item for item in report["ex1_test"]), report


def test_a_judge_the_visible_test_reaches_states_its_tolerance():
    """rtol=1e-9 in the shipped judge the visible test calls is shown to the student: not a broken promise."""
    planted = dict(PLANTED)
    name = "tsidedu.grading.exercises.lxx_planted"
    planted[name] = planted[name].replace("rtol=1e-6", "rtol=1e-9")
    assert judged(planted) == {}


def test_a_real_hidden_module_doctored_fails():
    """06 with the hidden impedance stiffnesses of tsidedu/instructor/hidden drawn beyond what the text states."""
    name = "tsidedu.instructor.hidden.l06_hybrid_force_position"
    source = (REPO / (name.replace(".", "/") + ".py")).read_text()
    assert "rng.uniform(200.0, 5000.0, m)" in source
    nb = nbformat.read(REPO / "solutions" / "06_hybrid_force_position" / "06_hybrid_force_position.ipynb",
                       as_version=4)
    assert notebook_report(nb) == {}
    report = notebook_report(nb, Judges({name: source.replace("uniform(200.0, 5000.0", "uniform(200.0, 9000.0")}))
    assert report == {"hf_impedance_contact_test": ["hidden draw in [200, 9000]: [9000.0] stated nowhere"]}, report
