"""Answers to review: an answer cell that uses a package call the lecture's worked examples need and that
computes an exercise's answer.

Withholding (:mod:`tsidedu.instructor.withhold`) removes from the kernel every call that
computes an exercise's answer (:mod:`tsidedu.instructor.answers`) but those the worked
examples need (01's ``DCMotorLink``, whose ``.J`` is :func:`reflected_inertia`'s answer; the
robot models, whose ``jacobian`` is 05's ``jacobian_2r``). :func:`review_flags` names, for each
answer cell (or code cell the student inserted or edited) that uses such a call (``kept`` in the
lecture's table) -- imported anywhere in the notebook, or an object a worked example built from
one (01's ``motor``) -- as a global name (not a parameter or a local of its own), what it uses of
it, so the instructor reviews it; the score is not changed.
"""
from __future__ import annotations

import ast

from . import answers
from .source import cell_key, free_names, worked_example_keys

__all__ = ["review_flags"]


def review_flags(nb, lecture=""):
    """``("grade_id: the answer uses tsidedu.motor.DCMotorLink.J ...; review it", ...)`` for ``nb``'s answer cells."""
    doors = answers.kept(lecture)
    if not doors:
        return ()
    cells = [(cell, _parse(cell.source)) for cell in nb.cells if cell.get("cell_type") == "code"]
    package = {}                                  # local name -> what it is in the package
    for _cell, tree in cells:
        package.update(_package_names(tree))
    for cell, tree in cells:
        if not _is_answer(cell):
            package.update(_package_objects(tree, package))
    examples = _example_keys(lecture)
    flags = []
    for index, (cell, tree) in enumerate(cells):
        if _is_answer(cell):
            gid = cell.metadata["nbgrader"].get("grade_id", "?")
        elif examples is not None and not _is_test(cell) and cell_key(cell) not in examples:
            gid = f"code cell {index + 1} (not a cell of the lecture)"
        else:
            continue
        own = {**package, **_package_names(tree)}
        meant = answers.tools(lecture, gid)
        used = {u for u in _used(cell.source, tree, own) if _door(u, doors) and _door(u, doors) not in meant}
        used = sorted(u for u in used if not any(o != u and o.split(" (a ")[0].startswith(u.split(" (a ")[0] + ".")
                                                 for o in used))         # DCMotorLink.J, not DCMotorLink too
        if used:
            why = "; ".join(sorted({doors[_door(u, doors)] for u in used}))
            flags.append(f"{gid}: the {'answer' if _is_answer(cell) else 'cell'} uses {', '.join(used)}, package "
                         "code that may compute an exercise's "
                         f"answer and stays in the grading kernel ({why}): review it")
    return tuple(flags)


def _door(used, doors):
    """The kept call ``used`` is (or is an attribute of), else ""."""
    name = used.split(" (a ")[1].rstrip(")") if " (a " in used else used
    return next((d for d in doors if name == d or name.startswith(d + ".") or used.endswith(f"(a {d})")), "")


def _example_keys(lecture):
    """The lecture's worked-example cell keys, or None without its source notebook (nothing is inserted then)."""
    try:
        return worked_example_keys(lecture)
    except (OSError, ValueError):
        return None


def _is_test(cell):
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return bool(meta.get("grade")) and not meta.get("solution")


def _is_answer(cell):
    return bool(cell.get("metadata", {}).get("nbgrader", {}).get("solution"))


def _lines(source):
    return "\n".join(line for line in str(source).splitlines() if not line.lstrip().startswith(("%", "!")))


def _parse(source):
    try:
        return ast.parse(_lines(source))
    except SyntaxError:
        return ast.Module(body=[], type_ignores=[])


def _package_names(tree):
    """``{local name: dotted name}`` of what ``tree`` imports from ``tsidedu`` (not ``tsidedu.grading``)."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "tsidedu" \
                and not node.module.startswith("tsidedu.grading"):
            out.update({a.asname or a.name: f"{node.module}.{a.name}" for a in node.names})
        elif isinstance(node, ast.Import):
            out.update({a.asname or a.name.split(".")[0]: a.name if a.asname else a.name.split(".")[0]
                        for a in node.names if a.name.split(".")[0] == "tsidedu"})
    return out


def _package_objects(tree, package):
    """``{name: "name (a dotted class)"}`` for top-level ``name = Package(...)`` assignments of ``tree``."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            made = _dotted(node.value.func, package)
            if made and " (a " not in made:
                for target in node.targets:
                    if isinstance(target, ast.Name):
                        out[target.id] = f"{target.id} (a {made})"
    return out


def _dotted(node, package):
    """``tsidedu.qp.id_qp`` for ``qp.id_qp`` (``qp`` a package name), ``""`` for anything else."""
    attrs = []
    while isinstance(node, ast.Attribute):
        attrs.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name) or node.id not in package:
        return ""
    return ".".join([package[node.id], *reversed(attrs)])


def _used(source, tree, package):
    """What the cell reads of ``package`` as globals: ``tsidedu.motor.DCMotorLink``,
    ``tsidedu.motor.DCMotorLink.J`` for ``DCMotorLink(...).J``, ``motor.J (a tsidedu.motor.DCMotorLink)``;
    a parameter or local of that name is not it."""
    try:
        names = set(free_names(_lines(source)))
    except SyntaxError:
        return set()
    names |= set(_package_names(tree))            # imported in the cell itself
    mine = {n: package[n] for n in names if n in package}
    out = set(mine.values())
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        base = node.value.func if isinstance(node.value, ast.Call) else node.value
        root = base
        while isinstance(root, ast.Attribute):
            root = root.value
        if not isinstance(root, ast.Name) or root.id not in mine:
            continue
        if " (a " in mine[root.id]:               # an object a worked example built: motor.J
            if base is root:
                out.add(f"{root.id}.{node.attr} {mine[root.id][len(root.id) + 1:]}")
            continue
        out.add(f"{_dotted(base, mine)}.{node.attr}")
    return out
