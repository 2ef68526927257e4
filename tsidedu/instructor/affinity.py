"""Local Dask workers on a core each: :class:`OwnCore`.

A grading job is a chain of processes that take turns -- the worker, the job's verdict process,
its kernels -- and every hand-over wakes the other one up. Left to the scheduler, two jobs on two
cores hand their processes back and forth between the cores; with each local worker (and so every
process it starts: the affinity mask is inherited) on a core of its own, a job's turns stay on one
core and the two jobs never share one. :func:`tsidedu.instructor.jobs.dask_client` registers it for a
local cluster of at most as many workers as this process may use cores; a cluster's workers are
placed by whoever runs them (Slurm gives each job its cores).
"""
from __future__ import annotations

import contextlib
import os

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["OwnCore"]


class OwnCore(WorkerPlugin):
    """Local worker ``i`` (its name) and all it starts on ``cores[i]`` alone (``cores``: sorted CPU numbers)."""

    name = "tsidedu-own-core"

    def __init__(self, cores):
        self.cores = tuple(sorted(cores))
        if not self.cores:
            raise ValueError("OwnCore needs at least one CPU number, got none")

    def setup(self, worker):
        core = self.cores[int(worker.name) % len(self.cores)]
        for thread in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError):       # a thread that ended meanwhile
                os.sched_setaffinity(int(thread), {core})
