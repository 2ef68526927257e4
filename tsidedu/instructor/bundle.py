"""A lecture's bundle: all a grading job takes from the lecture's source, built by the parent once per run.

A worker grades with what its job ships and nothing else -- never ``solutions/``, never a folder
beside its installed package -- so a worker machine needs the pinned environment with ``tsidedu``
installed (``pip install .``) and no checkout. :func:`build` (in ``tsidedu grade``, once per
lecture graded) makes a :class:`LectureBundle` of plain bytes, shared by every job of the lecture:

- ``package`` -- a zip of the package the kernels import, the lecture's references withheld
  (:func:`tsidedu.instructor.withhold.prepare_package`);
- ``source`` -- JSON of what the grader takes from the lecture's source notebook: the dotted
  names withheld (computed in the grader for its worked examples), the worked examples' cell keys
  (:func:`tsidedu.instructor.source.worked_example_keys`), the assignments of its instructor values
  (:func:`tsidedu.instructor.source.assignment_sources`) and, per test cell, the withheld references
  the grader may compute while it runs (:func:`tsidedu.instructor.withhold.granted`);
- ``settings`` -- JSON of the lecture's execution settings (the course's traitlets sections: cell
  limits, output caps, the kernels' sandbox limits);
- ``sha256`` -- the digest of the three (:func:`digest`).

:func:`refusal` is the worker's check before anything runs, and it fails closed: a job without a
bundle, whose bundle's digest does not match its bytes, whose bundle is another lecture's, whose
lecture has no withheld package, or whose own settings override the bundle's, is not executed --
it is reported "not graded" with that reason, never graded with references in the kernel. The
digest tells a bundle that is not the one the parent built (corrupted, cut, another lecture's)
from the right one; it is not a signature: the connection to the scheduler is the grader's own
(on a shared network, Dask's TLS).
"""
from __future__ import annotations

import hashlib
import io
import json
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import nbformat

from . import source, withhold

__all__ = ["LectureBundle", "build", "digest", "refusal", "facts"]


@dataclass(frozen=True)
class LectureBundle:
    """A lecture's withheld package, source facts and settings, as bytes, with their digest (module docstring)."""

    lecture: str
    package: bytes
    source: bytes
    settings: bytes
    sha256: str


def digest(lecture, package, source_json, settings):
    """SHA-256 hex of a bundle's lecture name and bytes (each part length-prefixed: no two bundles share one)."""
    h = hashlib.sha256(b"tsidedu lecture bundle 1\0")
    for part in (lecture.encode("utf-8"), package, source_json, settings):
        h.update(len(part).to_bytes(8, "big"))
        h.update(part)
    return h.hexdigest()


def build(lecture, solutions, settings=None, package=withhold.PACKAGE):
    """The :class:`LectureBundle` of ``solutions/lecture/lecture.ipynb`` (the parent, once per lecture and run).

    ``settings``: the lecture's execution settings, ``{section: {trait: value}}`` of plain data;
    ``package``: the ``tsidedu`` folder the kernels' copy is made from. ValueError when the
    lecture has no source notebook there.
    """
    solutions = Path(solutions)
    notebook = solutions / lecture / f"{lecture}.ipynb"
    if not notebook.is_file():
        raise ValueError(f"no source notebook of {lecture!r} at {notebook}: the lecture's references cannot be "
                         "withheld (expected solutions/NN_name/NN_name.ipynb)")
    with tempfile.TemporaryDirectory(prefix="tsidedu-bundle-") as tmp:
        zipped = _zipped(withhold.prepare_package(lecture, tmp, package=package, solutions=solutions))
    tests = [(c.metadata["nbgrader"].get("grade_id", ""), c.source)
             for c in nbformat.read(notebook, as_version=4).cells if _is_test(c)]
    facts = {"lecture": lecture,
             "withheld": sorted(withhold.withheld_names(lecture, solutions)),
             "worked": sorted(list(key) for key in source.worked_example_keys(lecture, solutions)),
             "values": source.assignment_sources(lecture, solutions),
             "granted": {gid: sorted(withhold.granted(lecture, text, gid, solutions)) for gid, text in tests}}
    source_json = _json(facts)
    settings_json = _json(settings or {})
    return LectureBundle(lecture, zipped, source_json, settings_json,
                         digest(lecture, zipped, source_json, settings_json))


def refusal(job):
    """Why ``job`` must not be executed ("" when its bundle is whole and its lecture's; module docstring)."""
    bundle = getattr(job, "bundle", None)
    if not isinstance(bundle, LectureBundle):
        return (f"the job of {job.assignment!r} carries no lecture bundle: nothing says what to withhold from "
                "the kernel, so it is not graded with the lecture's references in reach")
    if bundle.lecture != job.assignment:
        return f"the job of {job.assignment!r} carries the bundle of {bundle.lecture!r}"
    parts = (bundle.lecture, bundle.package, bundle.source, bundle.settings)
    if not all(isinstance(p, bytes) for p in parts[1:]) or digest(*parts) != bundle.sha256:
        return (f"the lecture bundle of {job.assignment!r} does not match its SHA-256 ({str(bundle.sha256)[:12]}...): "
                "it is not the one the grader built")
    if not bundle.package:
        return f"the lecture bundle of {job.assignment!r} has no withheld package for the kernels"
    try:
        facts(bundle)
        settings = json.loads(bundle.settings)
    except ValueError as error:
        return f"the lecture bundle of {job.assignment!r} cannot be read: {error}"[:300]
    overridden = sorted(set(job.config) & set(settings))
    if overridden:
        return f"the job of {job.assignment!r} overrides its lecture's settings ({', '.join(overridden)})"
    return ""


def facts(bundle):
    """The ``source`` of a bundle as a dict, checked for shape (ValueError otherwise)."""
    value = json.loads(bundle.source)
    shape = {"lecture": str, "withheld": list, "worked": list, "values": dict, "granted": dict}
    if not isinstance(value, dict) or any(not isinstance(value.get(k), t) for k, t in shape.items()):
        raise ValueError(f"the source facts must be a dict of {', '.join(shape)}")
    if value["lecture"] != bundle.lecture:
        raise ValueError(f"the source facts are those of {value['lecture']!r}, not {bundle.lecture!r}")
    return value


def _zipped(folder):
    """The ``tsidedu`` folder ``folder`` as zip bytes (``tsidedu/...`` names, sorted: the same bytes every build)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(f"tsidedu/{path.relative_to(folder).as_posix()}", date_time=(1980, 1, 1, 0, 0, 0))
            z.writestr(info, path.read_bytes(), zipfile.ZIP_DEFLATED)
    return buffer.getvalue()


def _json(value):
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _is_test(cell):
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return cell.cell_type == "code" and meta.get("grade") and not meta.get("solution")
