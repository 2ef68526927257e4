"""The verdict process: a grading job's conversation with its kernels, without root.

When the grader runs as root (``make grade``), :func:`execute_confined` runs a job's
preprocessor chain -- the test cells judged in the grader, the channel decoding, the
worked-example service -- not in the root process but in ``python -m tsidedu.instructor.runner
JOBDIR``, started as

    bwrap --unshare-ipc --unshare-pid --unshare-net --unshare-uts --unshare-cgroup-try
          --die-with-parent --new-session  (read-only system, Python and the installed package --
          never ``solutions/``: what the grader takes from the lecture comes in the job's bundle;
          a private /tmp; the job folder bound writable)
      prlimit (memory, processes, file size, CPU time, no core)
        setpriv --reuid=tsidedu-verdict --regid=tsidedu-verdict --clear-groups
                --inh-caps=-all --bounding-set=-all --no-new-privs
          python -m tsidedu.instructor.runner JOBDIR

with a clean environment. ``tsidedu-verdict`` is a system user without login, created on
first use (:data:`VERDICT_USER`). Of the job folder, it may write only ``verdict/`` (its
input and output files) and the kernels' folders ``kernels/kN`` (group-writable, where the
ipc sockets are); the kernels' working folder and the package copy are root's and the
kernels'. Its kernel managers start nothing themselves: they ask the job's
:class:`~tsidedu.instructor.supervisor.KernelSupervisor` (a thread of the root process), which
builds every kernel's sandbox from the job's own settings.

Back come three files of ``verdict/``, read by the root process without following links and
with size caps: the executed notebook (parsed as nbformat; the scores are recomputed from
it here), ``outcome.json`` (why it was not graded, the review flags, its peak memory) and
the feedback bytes. A verdict process still running :data:`WALL_MARGIN` s after the
submission's own limit (``c.RobustExecute.submission_timeout``) is killed with its kernels,
and the submission is "not graded".
"""
from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import stat
import subprocess
import sys
from pathlib import Path

import nbformat

from . import sandbox
from .fonts import font_list
from .supervisor import KernelSupervisor

__all__ = ["VERDICT_USER", "execute_confined", "verdict_command", "main", "run_chain", "why_not", "WALL_MARGIN"]

VERDICT_USER = "tsidedu-verdict"
#: seconds the verdict process may run past the submission's wall limit (start-up, shut-down)
WALL_MARGIN = 120.0
#: hard limits of the verdict process (it decodes what the kernel sends: a flood ends it, not the grader)
LIMITS = dict(memory=8 * 1024**3, processes=256, file_size=64 * 1024**2, cpu_seconds=7200)
TMP_SIZE = 256 * 1024**2
MAX_OUTCOME = 1024**2
MAX_FEEDBACK = 64 * 1024**2
MAX_LOG = 64 * 1024
#: how the verdict process starts (``python -m`` would import this module a second time as ``__main__``)
BOOT = "import sys; from tsidedu.instructor.runner import main; sys.exit(main())"


def verdict_ids():
    """``(uid, gid)`` of :data:`VERDICT_USER`, created as a system account on first use (root)."""
    return sandbox.grader_user(VERDICT_USER, role="talks to grading kernels as")


def verdict_command(jobdir, ids, font_list=None):
    """The bwrap/prlimit/setpriv command line of the verdict process of ``jobdir`` (module docstring);
    ``font_list``: matplotlib's (:mod:`~tsidedu.instructor.fonts`), or None."""
    import tsidedu

    cmd = [sys.executable, "-c", BOOT, str(jobdir)]
    return sandbox.sandbox_command(cmd, Path(jobdir) / "verdict", [jobdir], None, ids, LIMITS, TMP_SIZE,
                                   read_only=[Path(tsidedu.__file__).resolve().parent], font_list=font_list)


def _environment():
    """The verdict process's environment: what Python, nbclient and matplotlib need, nothing of root's."""
    import tsidedu

    keep = {k: os.environ[k] for k in ("LANG", "LC_ALL", "TZ", "TSIDEDU_HEADLESS") if k in os.environ}
    path = os.pathsep.join([os.path.dirname(sys.executable), "/usr/local/bin", "/usr/bin", "/bin"])
    return {**keep, "PATH": path, "HOME": sandbox.SANDBOX_HOME, "USER": VERDICT_USER, "LOGNAME": VERDICT_USER,
            "PYTHONPATH": str(Path(tsidedu.__file__).resolve().parent.parent), "PYTHONDONTWRITEBYTECODE": "1",
            "MPLBACKEND": "Agg", "MPLCONFIGDIR": sandbox.MATPLOTLIB_DIR,
            "IPYTHONDIR": f"{sandbox.SANDBOX_HOME}/ipython", "JUPYTER_PLATFORM_DIRS": "1",
            "NBGRADER_EXECUTION": "autograde", **sandbox.ONE_THREAD}


def execute_confined(job, jobdir, workdir, config, result):
    """Run ``job``'s chain in the verdict process (root only); fill ``result`` from what it wrote back.

    ``jobdir``: the job folder (root's), ``workdir``: the kernels' working folder in it (the
    job's files written), ``config``: the job's traitlets Config (the withheld package and the lecture's
    source facts set, :func:`~tsidedu.instructor.execute.execute_submission`).
    """
    ids = verdict_ids()
    jobdir = Path(jobdir)
    os.chmod(jobdir, 0o711)                       # the verdict process reaches its folders, lists nothing
    own = jobdir / "verdict"
    own.mkdir(mode=0o700)
    (own / "submission.ipynb").write_bytes(job.notebook)
    settings = sandbox.SandboxedKernelManager(config=config)
    fonts = font_list(jobdir)
    supervisor = KernelSupervisor(jobdir, workdir, ids, settings, _extra_arguments(config), fonts)
    spec = {"assignment": job.assignment, "preprocessors": list(job.preprocessors), "workdir": str(workdir),
            "config": _plain(config), "supervisor": supervisor.path, "max_notebook_bytes": job.max_notebook_bytes}
    (own / "job.json").write_text(json.dumps(spec))
    for path in (own, own / "submission.ipynb", own / "job.json"):
        os.chown(path, *ids)
    log = os.open(jobdir / "verdict.log", os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    wall = float(config.RobustExecute.get("submission_timeout", 1500.0)) + WALL_MARGIN
    try:
        proc = subprocess.Popen(verdict_command(jobdir, ids, fonts), env=_environment(), stdin=subprocess.DEVNULL,
                                stdout=log, stderr=log, start_new_session=True, cwd="/")
        try:
            code = sandbox.wait_exit(proc, wall)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            result.why = (f"the grading process was still running after {wall:g} s, the submission's limit "
                          f"and {WALL_MARGIN:g} s more: it was killed with its kernels")
            return result
    finally:
        os.close(log)
        supervisor.close()
    _relay(jobdir / "verdict.log")
    outcome = _read_json(own, "outcome.json")
    if outcome is None:
        result.why = (f"the grading process ended (exit code {code}) without a verdict: "
                      f"{_last_line(jobdir / 'verdict.log')}")[:300]
        return result
    result.peak_rss = int(outcome.get("peak_rss", 0)) if isinstance(outcome.get("peak_rss"), int) else 0
    if outcome.get("why"):
        result.why = str(outcome["why"])[:300]
        return result
    text = _read(own, "executed.ipynb", job.max_notebook_bytes)
    if text is None:
        result.why = f"no executed notebook of at most {job.max_notebook_bytes / 2**20:.1f} MiB came back"
        return result
    result.notebook = text                        # parsed, and scored, by the caller
    flags = outcome.get("flags", [])
    result.flags = tuple(str(f)[:1000] for f in flags[:100]) if isinstance(flags, list) else ()
    result.feedback = _read(own, "feedback", MAX_FEEDBACK) or b""
    return result


def run_chain(nb, preprocessors, config, workdir):
    """Run the dotted ``preprocessors`` in order on ``nb`` (kernels working in ``workdir``); ``(nb, resources)``."""
    from nbgrader.utils import setenv

    resources = {"metadata": {"path": str(workdir)}}
    with setenv(NBGRADER_EXECUTION="autograde"):
        for name in preprocessors:
            nb, resources = import_dotted(name)(config=config).preprocess(nb, resources)
    return nb, resources


def import_dotted(dotted):
    """The object a dotted name names (a preprocessor class of the job's chain)."""
    import importlib

    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def why_not(error):
    """The one-line reason a submission was not graded, from the exception that stopped it."""
    return f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"[:300]


def over_cap(size, cap):
    return f"the executed notebook is {size / 2**20:.1f} MiB, over the cap of {cap / 2**20:.1f} MiB"


def _extra_arguments(config):
    """The kernel's options of the job's execute config (``c.Execute.extra_arguments``)."""
    args = []
    for section in ("ExecutePreprocessor", "Execute", "RobustExecute", "VerdictExecute"):
        args = list(config[section].get("extra_arguments", args)) if section in config else args
    return [str(a) for a in args]


def _plain(config):
    """A traitlets Config as JSON-able nested dicts."""
    return json.loads(json.dumps({k: dict(v) for k, v in config.items()}, default=str))


def _read(folder, name, cap):
    """The bytes of ``folder/name`` (a regular file, no link followed), or None if missing or over ``cap``."""
    try:
        dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)
    except OSError:
        return None
    finally:
        os.close(dir_fd)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        data = f.read(cap + 1)
    return data if len(data) <= cap else None


def _read_json(folder, name):
    data = _read(folder, name, MAX_OUTCOME)
    try:
        value = json.loads(data) if data is not None else None
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _tail(path):
    with open(path, "rb") as f:
        f.seek(max(0, os.fstat(f.fileno()).st_size - MAX_LOG))
        text = f.read(MAX_LOG).decode("utf-8", "replace")
    return ["".join(ch for ch in line if ch.isprintable()) for line in text.splitlines()]


def _relay(path):
    """The verdict process's log (warnings: a restarted kernel), printable characters only, to stderr."""
    for line in _tail(path)[-200:]:
        print(line, file=sys.stderr)


def _last_line(path):
    lines = [line for line in _tail(path) if line.strip()]
    return lines[-1] if lines else "no message"


# -- the verdict process ----------------------------------------------------------------------
def main(argv=None):
    """``python -m tsidedu.instructor.runner JOBDIR``: run the chain of ``JOBDIR/verdict/job.json``."""
    import logging

    from traitlets.config import Config

    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    own = Path((argv or sys.argv)[1]) / "verdict"
    spec = json.loads((own / "job.json").read_text())
    config = Config(spec["config"])
    config.SandboxedKernelManager.supervisor = spec["supervisor"]
    outcome = {}
    try:
        nb = nbformat.reads((own / "submission.ipynb").read_text(encoding="utf-8"), as_version=4)
        nb, resources = run_chain(nb, spec["preprocessors"], config, spec["workdir"])
    except Exception as error:                    # the submission is reported not graded, never lost
        outcome["why"] = why_not(error)
    else:
        text = (nbformat.writes(nb) + "\n").encode("utf-8")
        if len(text) > spec["max_notebook_bytes"]:
            outcome["why"] = over_cap(len(text), spec["max_notebook_bytes"])
        else:
            (own / "executed.ipynb").write_bytes(text)
            (own / "feedback").write_bytes(bytes(resources.get("feedback", b""))[:MAX_FEEDBACK])
            outcome["flags"] = [str(flag) for flag in resources.get("review_flags", ())]
    outcome["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    (own / "outcome.json").write_text(json.dumps(outcome))
    return 0


if __name__ == "__main__":
    sys.exit(main())
