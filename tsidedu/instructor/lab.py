"""``make lab``: the instructor's JupyterLab, not as root when that can be avoided.

Formgrader shows students' notebooks; whatever slipped through would run with the rights of the
lab's server. Run by root, :func:`lab_command` therefore starts the lab as the system user
:data:`INSTRUCTOR_USER` (created on first use: ``useradd --system --user-group --create-home``),
after giving it the course folder and the release folder (``chown -R``: it writes the gradebook,
``autograded/``, ``feedback/``, ``exchange/`` and, from Formgrader, ``lectures/``). When that
user cannot reach the course (a folder above it is closed to others, e.g. a checkout under
``/root``) or cannot be created, the lab runs as root with ``--allow-root`` and says why.
Run by anyone else, the lab runs as that user.

``python -m tsidedu.instructor.lab [jupyter lab arguments]`` (the Makefile's ``lab`` target) runs
it from ``course/`` with ``course/jupyter`` as its Jupyter configuration.
"""
from __future__ import annotations

import os
import pwd
import subprocess
import sys
from pathlib import Path

__all__ = ["INSTRUCTOR_USER", "lab_command", "main"]

INSTRUCTOR_USER = "tsidedu-instructor"


def lab_command(course, args=(), euid=None):
    """``(command, environment, note)`` that starts the lab on ``course``; ``note`` says who it runs as."""
    course = Path(course).resolve()
    venv_bin = Path(sys.executable).parent
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(course / "jupyter"),
               PATH=os.pathsep.join([str(venv_bin), os.environ.get("PATH", "")]))
    cmd = [str(venv_bin / "jupyter"), "lab", *args]
    if (os.geteuid() if euid is None else euid) != 0:
        return cmd, env, f"the lab runs as {pwd.getpwuid(os.geteuid()).pw_name}"
    why = _instructor_account(course)
    if why:
        return cmd + ["--allow-root"], env, f"the lab runs AS ROOT: {why}"
    user = pwd.getpwnam(INSTRUCTOR_USER)
    env.update(HOME=user.pw_dir, USER=INSTRUCTOR_USER, LOGNAME=INSTRUCTOR_USER)
    for name in ("JUPYTER_RUNTIME_DIR", "JUPYTER_DATA_DIR", "XDG_RUNTIME_DIR"):
        env.pop(name, None)
    switch = ["setpriv", f"--reuid={user.pw_uid}", f"--regid={user.pw_gid}", "--init-groups", "--"]
    return switch + cmd, env, f"the lab runs as {INSTRUCTOR_USER} (uid {user.pw_uid}), not root"


def _instructor_account(course):
    """Create :data:`INSTRUCTOR_USER` if needed and hand it the course; "" or why the lab must run as root."""
    try:
        pwd.getpwnam(INSTRUCTOR_USER)
    except KeyError:
        made = subprocess.run(["useradd", "--system", "--user-group", "--create-home", "--home-dir",
                               f"/var/lib/{INSTRUCTOR_USER}", "--shell", "/usr/sbin/nologin", INSTRUCTOR_USER],
                              capture_output=True, text=True)
        if made.returncode:
            return f"could not create the user {INSTRUCTOR_USER}: {made.stderr.strip() or made.returncode}"
    needed = [*course.parents, *Path(sys.prefix).resolve().parents, *Path(os.path.realpath(sys.executable)).parents]
    closed = [str(p) for p in needed if p.exists() and not os.stat(p).st_mode & 0o001]
    if closed:
        return (f"{INSTRUCTOR_USER} cannot reach the course or the environment: {', '.join(sorted(set(closed)))} "
                "closed to other users (chmod o+x them, or move the checkout)")
    release = _release_folder(course)
    for folder in (course, release):
        if folder is not None and folder.exists():
            subprocess.run(["chown", "-R", f"{INSTRUCTOR_USER}:{INSTRUCTOR_USER}", str(folder)], check=True)
    return ""


def _release_folder(course):
    from .course import load

    try:
        return load(course).release
    except ValueError:
        return None


def main(argv=None):
    """Start the lab in ``course/`` (or ``$TSIDEDU_COURSE``); print who it runs as first."""
    course = Path(os.environ.get("TSIDEDU_COURSE", "course"))
    cmd, env, note = lab_command(course, sys.argv[1:] if argv is None else argv)
    print(f"make lab: {note}", flush=True)
    os.chdir(course)
    os.execvpe(cmd[0], cmd, env)


if __name__ == "__main__":
    main()
