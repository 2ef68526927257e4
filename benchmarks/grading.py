"""Grading throughput: a generated class graded serially, by local workers and on a Dask cluster.

    .venv/bin/python benchmarks/grading.py [--students 32] [--lectures 01_dc_motor 03_lyapunov]

A copy of the course gets ``--students`` submissions per lecture, each the solved
notebook (the sample class's ``perfect`` student, under other names). The same class is
graded three times through ``tsidedu.instructor.grade.grade`` -- the whole pipeline:
sandboxed execution, gradebook, feedback, grades.csv -- serially (``workers=1``), with
2 local workers, and on a Dask cluster (``dask scheduler`` + two ``dask worker``
processes on 127.0.0.1); it prints submissions per minute and the ratios to the serial
run side by side (target: >= 1.8x with 2 workers on 2 cores). Nothing is asserted.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tsidedu.instructor.grade import grade
from tsidedu.instructor.jobs import usable_cores
from tsidedu.instructor.samples import make_samples

REPO = Path(__file__).resolve().parents[1]


def generated_class(root, lectures, students):
    """``root`` holding solutions/, lectures/ and course/ with ``students`` solved submissions per lecture."""
    for part in ("solutions", "lectures"):
        shutil.copytree(REPO / part, root / part)
    shutil.copytree(REPO / "course", root / "course", ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange"))
    make_samples(root / "course", released=root / "lectures")
    submitted = root / "course" / "submitted"
    for kind in [p for p in submitted.iterdir() if p.name != "perfect"]:
        shutil.rmtree(kind)
    for lecture in [p for p in (submitted / "perfect").iterdir() if p.name not in lectures]:
        shutil.rmtree(lecture)
    for i in range(1, students):
        shutil.copytree(submitted / "perfect", submitted / f"student{i:03d}")
    return root / "course"


@contextlib.contextmanager
def dask_cluster(n_workers):
    """A ``dask scheduler`` and ``n_workers`` one-thread ``dask worker`` processes on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dask = Path(sys.executable).parent / "dask"
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True, "env": env}
    procs = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], **quiet)]
    procs += [subprocess.Popen([str(dask), "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                "--no-dashboard", "--memory-limit", "0"], **quiet) for _ in range(n_workers)]
    try:
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(n_workers, timeout=120)
        yield address
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def timed(course_dir, **how):
    """Seconds to grade the class at ``course_dir`` (a fresh copy of it) with ``how``."""
    with tempfile.TemporaryDirectory(prefix="tsidedu-bench-") as tmp:
        root = Path(tmp)
        for part in ("solutions", "lectures", "course"):
            shutil.copytree(course_dir.parent / part, root / part)
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()) as out:
            status = grade(root / "course", **how)
        seconds = time.perf_counter() - start
    if status != 0:
        raise RuntimeError(f"grading with {how} failed (status {status}):\n{out.getvalue()[-3000:]}")
    return seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=32, help="submissions per lecture (default: 32)")
    parser.add_argument("--lectures", nargs="+", default=["01_dc_motor", "03_lyapunov"],
                        help="lectures to grade (default: 01_dc_motor 03_lyapunov)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="tsidedu-class-") as tmp:
        course_dir = generated_class(Path(tmp), args.lectures, args.students)
        n = args.students * len(args.lectures)
        print(f"{n} submissions ({args.students} x {', '.join(args.lectures)}), "
              f"{usable_cores()} usable cores, load average {os.getloadavg()[0]:.1f}")
        serial = timed(course_dir, workers=1)
        local = timed(course_dir, workers=2)
        with dask_cluster(2) as address:
            cluster = timed(course_dir, scheduler=address)
    print(f"{'how':<28}{'s':>9}{'submissions/min':>18}{'vs serial':>11}")
    for name, seconds in [("serial (workers=1)", serial), ("2 local workers", local),
                          ("Dask cluster, 2 workers", cluster)]:
        print(f"{name:<28}{seconds:>9.1f}{60 * n / seconds:>18.1f}{serial / seconds:>10.2f}x")
    print("target: >= 1.8x with 2 workers on 2 cores")


if __name__ == "__main__":
    main()
