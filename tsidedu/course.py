"""The instructor pipeline under its old name: ``from tsidedu import course`` keeps working.

Everything lives in :mod:`tsidedu.instructor` (see there); this module re-exports it.
"""
from .instructor.course import Course, NotebookRun, generate, graded_cells, load, release, run_notebook, validate  # noqa: F401
from .instructor.course import environment as _environment  # noqa: F401
from .instructor.course import generate as _generate  # noqa: F401
from .instructor.grade import grade  # noqa: F401
from .instructor.samples import SAMPLE_STUDENTS, make_samples  # noqa: F401

__all__ = ["Course", "load", "release", "grade", "validate", "make_samples", "run_notebook",
           "graded_cells", "SAMPLE_STUDENTS"]
