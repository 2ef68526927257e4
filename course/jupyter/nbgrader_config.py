"""nbgrader settings that only the instructor's lab needs (read after ``course/nbgrader_config.py``).

nbgrader's lab extensions look for the exchange even when a course is graded locally:
give them one inside the course (git-ignored), so Formgrader does not warn about it.
JupyterHub courses set their own exchange (docs/jupyterhub.md). Validate reports one line per
exercise first, as in the student edition (tsidedu.grading.validation).
"""
from pathlib import Path

from tsidedu.grading.validation import use_summary_validator

c = get_config()  # noqa: F821 (provided by traitlets when nbgrader loads this file)

exchange = Path(__file__).resolve().parents[1] / "exchange"
exchange.mkdir(exist_ok=True)
c.Exchange.root = str(exchange)
use_summary_validator()
