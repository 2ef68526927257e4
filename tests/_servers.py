"""Servers that a test starts and stops: a process group, ready when a URL answers."""

import contextlib
import os
import signal
import subprocess
import time

import requests


@contextlib.contextmanager
def serving(cmd, *, ready, log, headers=None, cwd=None, env=None, timeout=120.0):
    """Run ``cmd`` in its own process group until the ``with`` block ends.

    Waits until ``ready`` (a URL) answers 2xx with ``headers``, failing with the end of ``log``
    (the server's output) if it exits or does not answer within ``timeout`` seconds; then
    yields the process. On exit the whole group gets SIGTERM, then SIGKILL after 60 s.
    """
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                if requests.get(ready, headers=headers, timeout=2).ok:
                    break
            except requests.ConnectionError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{cmd[0]} did not start:\n{open(log).read()[-3000:]}")
            time.sleep(0.5)
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
