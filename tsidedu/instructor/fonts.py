"""Matplotlib's font list, built once per process that starts sandboxes, read by every sandbox.

A sandbox's matplotlib folder lives in its private, empty ``/tmp``
(:data:`~tsidedu.instructor.sandbox.SANDBOX_HOME`), so each kernel and verdict process that
imports matplotlib (the notebooks, python-control) would scan the system's fonts again and
write the same ``fontlist-v*.json``: about 0.3 s of CPU, twice per job. :func:`font_list` builds
that file once per process -- in a child process with a fresh matplotlib folder and home, so
it lists the system's and matplotlib's own fonts only, which the sandbox sees at the same
paths -- and writes it into a job's folder, from where
:func:`~tsidedu.instructor.sandbox.sandbox_command` binds it read-only into the sandbox's
matplotlib folder. Where it cannot be built, nothing is bound and matplotlib builds its own.
"""
from __future__ import annotations

import functools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["font_list"]

#: builds matplotlib's font list (``fontlist-v<version>.json``) in $MPLCONFIGDIR, as importing it does
BUILD = "import matplotlib.font_manager"


def font_list(folder):
    """Matplotlib's font list written into ``folder`` (readable by all); its path, or None."""
    built = _built()
    if built is None:
        return None
    name, data = built
    path = Path(folder) / name
    path.write_bytes(data)
    path.chmod(0o644)
    return path


@functools.lru_cache(maxsize=1)
def _built():
    """``(file name, bytes)`` of the font list a fresh matplotlib folder gets, or None."""
    with tempfile.TemporaryDirectory(prefix="tsidedu-fonts-") as tmp:
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": tmp, "MPLCONFIGDIR": tmp,
               "MPLBACKEND": "Agg"}
        try:
            subprocess.run([sys.executable, "-c", BUILD], env=env, cwd=tmp, check=True, timeout=120,
                           stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except (OSError, subprocess.SubprocessError):
            return None
        lists = sorted(Path(tmp).glob("fontlist-v*.json"))
        return (lists[0].name, lists[0].read_bytes()) if len(lists) == 1 else None
