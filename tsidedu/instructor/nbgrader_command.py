"""nbgrader as a subprocess: ``sys.executable -m nbgrader`` with the environment's ``bin/`` on PATH
(nbgrader's gradebook calls the ``alembic`` executable) and ``NBGRADER_EXECUTION`` set; a failure
reported as the most specific line of its log."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

__all__ = ["STEP_TIMEOUT", "environment", "nbgrader", "reason"]

STEP_TIMEOUT = 1800.0   # s, one nbgrader command


def environment():
    """The environment of nbgrader subprocesses: the venv's ``bin/`` on PATH, ``NBGRADER_EXECUTION``."""
    env = dict(os.environ, NBGRADER_EXECUTION="1")
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def nbgrader(args, cwd, timeout=STEP_TIMEOUT):
    """Run ``python -m nbgrader ARGS`` in ``cwd``; return (ok, reason) with reason "" when ok."""
    proc = subprocess.Popen([sys.executable, "-m", "nbgrader", *args], cwd=cwd, env=environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return False, f"nbgrader {args[0]} did not finish within {timeout:.0f} s"
    if proc.returncode == 0:
        return True, ""
    return False, reason(out + err) or f"nbgrader {args[0]} exited with status {proc.returncode}"


def reason(log):
    """The most specific error line of an nbgrader log (the last exception, else the first ERROR), shortened.

    >>> reason("[ERROR] no such file\\nTraceback ...\\nValueError: bad cell")
    'ValueError: bad cell'
    """
    lines = [line.strip() for line in log.splitlines()]
    exceptions = [line for line in lines
                  if ":" in line and line.split(":")[0].rsplit(".", 1)[-1].endswith(("Error", "Exception"))
                  and " " not in line.split(":")[0] and "NbGraderException" not in line.split(":")[0]]
    errors = [line.split("ERROR]", 1)[1].strip() for line in lines if "ERROR]" in line]
    why = exceptions[-1] if exceptions else errors[0] if errors else ""
    short = why.split("\\n")[0][:100]           # a quoted file excerpt ends at its first newline
    return short if short == why else short + "..."
