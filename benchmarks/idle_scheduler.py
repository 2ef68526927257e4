"""What Dask costs while it waits: the CPU of an idle local cluster, Dask's defaults vs ``QUIET_DASK``.

    .venv/bin/python benchmarks/idle_scheduler.py [--seconds 20] [--repeats 3]

A grading run's local cluster (:func:`tsidedu.instructor.jobs.dask_client`, two workers) is
started with Dask's default diagnostics and with :data:`~tsidedu.instructor.jobs.QUIET_DASK`,
alternately, ``--repeats`` times each; for ``--seconds`` with nothing to do it measures the CPU
of this process (which holds the local scheduler, as the grading process does) and of the
workers and their nannies, in milliseconds of CPU per second. This cost is paid for as long as
a run lasts, whatever it grades. Medians are printed; nothing is asserted (say the load).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time


def idle_cpu(seconds, quiet):
    """(this process, the workers and nannies): ms of CPU per s of an idle 2-worker local cluster."""
    import psutil

    from tsidedu.instructor import jobs

    saved = jobs.QUIET_DASK
    jobs.QUIET_DASK = saved if quiet else {}
    try:
        with jobs.dask_client(2):
            time.sleep(3)                                  # past the start-up
            children = psutil.Process().children(recursive=True)
            t0, c0 = time.process_time(), sum(_cpu(p) for p in children)
            time.sleep(seconds)
            t1, c1 = time.process_time(), sum(_cpu(p) for p in children)
    finally:
        jobs.QUIET_DASK = saved
    return 1e3 * (t1 - t0) / seconds, 1e3 * (c1 - c0) / seconds


def _cpu(process):
    times = process.cpu_times()
    return times.user + times.system


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rows = {"Dask's defaults": [], "QUIET_DASK": []}
    for _ in range(args.repeats):
        for name in rows:
            rows[name].append(idle_cpu(args.seconds, quiet=name == "QUIET_DASK"))
    print(f"idle 2-worker local cluster, {args.seconds:g} s, median of {args.repeats}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'':<18}{'grading process ms/s':>22}{'workers + nannies ms/s':>25}")
    for name, runs in rows.items():
        print(f"{name:<18}{statistics.median(r[0] for r in runs):>22.1f}{statistics.median(r[1] for r in runs):>25.1f}")


if __name__ == "__main__":
    main()
