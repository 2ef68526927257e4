"""Answers to review: an answer cell that uses package code the lecture's worked examples need.

Withholding (:mod:`tsidedu.instructor.withhold`) removes from the kernel the references an
exercise is graded against; what the worked examples run on stays (01's ``DCMotorLink``, whose
``.J`` is :func:`reflected_inertia`'s answer). :func:`review_flags` names, for each answer cell
that uses such a package name (:data:`~tsidedu.instructor.withhold.DOORS`) -- imported
anywhere in the notebook, or an object a worked example built from one (01's ``motor``) -- as
a global name (not a parameter or a local of its own), so the instructor reviews it; the score
is not changed.
"""
from __future__ import annotations

import ast

__all__ = ["review_flags"]


def review_flags(nb, lecture=""):
    """``("grade_id: the answer uses tsidedu.motor.DCMotorLink ...; review it", ...)`` for ``nb``'s answer cells."""
    from .withhold import DOORS

    doors = DOORS.get(lecture, ())
    if not doors:
        return ()
    cells = [(cell, _parse(cell.source)) for cell in nb.cells if cell.get("cell_type") == "code"]
    package = {}                                  # local name -> what it is in the package
    for _cell, tree in cells:
        package.update(_package_names(tree))
    for cell, tree in cells:
        if not _is_answer(cell):
            package.update(_package_objects(tree, package))
    flags = []
    for cell, tree in cells:
        if not _is_answer(cell):
            continue
        gid = cell.metadata["nbgrader"].get("grade_id", "?")
        own = {**package, **_package_names(tree)}
        used = sorted(u for u in _used(cell.source, tree, own) if any(door in u for door in doors))
        if used:
            flags.append(f"{gid}: the answer uses {', '.join(used)} (package code that may compute the "
                         "exercise's answer): review it")
    return tuple(flags)


def _is_answer(cell):
    return bool(cell.get("metadata", {}).get("nbgrader", {}).get("solution"))


def _parse(source):
    lines = [line for line in str(source).splitlines() if not line.lstrip().startswith(("%", "!"))]
    try:
        return ast.parse("\n".join(lines))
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
            func = node.value.func
            made = package.get(func.id, "") if isinstance(func, ast.Name) else ""
            if made and " (a " not in made:
                for target in node.targets:
                    if isinstance(target, ast.Name):
                        out[target.id] = f"{target.id} (a {made})"
    return out


def _used(source, tree, package):
    """What the cell reads of ``package`` as globals: ``tsidedu.motor.DCMotorLink`` (or
    ``tsidedu.trajectory.cubic`` for ``traj.cubic``); a parameter or local of that name is not it."""
    from .verdict import free_names

    try:
        names = set(free_names("\n".join(l for l in source.splitlines() if not l.lstrip().startswith(("%", "!")))))
    except SyntaxError:
        return set()
    names |= set(_package_names(tree))            # imported in the cell itself
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in names \
                and node.value.id in package and " (a " not in package[node.value.id]:
            out.add(f"{package[node.value.id]}.{node.attr}")
    return out | {package[n] for n in names if n in package}
