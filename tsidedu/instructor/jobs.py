"""Grading many submissions at once: local worker processes or a Dask cluster.

Every submission is an independent :class:`~tsidedu.instructor.execute.Job` (plain data in, a
:class:`~tsidedu.instructor.execute.Result` out), executed by
:func:`~tsidedu.instructor.execute.execute_submission` in its own sandbox. :func:`run_jobs`
runs them one after the other in this process (one worker), or hands them to Dask's
distributed scheduler -- a :class:`distributed.LocalCluster` of
``workers`` processes on this machine, or the cluster at ``scheduler``
(``tcp://HOST:8786``, started with ``dask scheduler`` and ``dask worker``, or by
dask-jobqueue on Slurm) -- and calls ``on_result`` in this process as each result comes
back, so the gradebook keeps one writer. Jobs are drawn lazily from an iterator, at most two
per worker out at a time, so this process prepares and records submissions while the workers
execute others, and neither it nor the scheduler ever holds the whole class.

A submission is never lost:

- a worker that dies (killed, out of memory) takes its jobs with it; the scheduler runs them
  again on another worker, once (``allowed_failures=1``), then the submission is reported
  "not graded" with the reason;
- a job still running ``job_timeout`` seconds after a worker took it is treated the same way:
  its worker is restarted (its sandboxes die with it), the job runs once more, then it is
  reported.

``on_result`` is called exactly once per job, whatever happened. Local worker processes log
Dask's errors only (the caller's own log handlers take the rest).
"""
from __future__ import annotations

import contextlib
import os
import time

from .execute import Result, execute_submission

__all__ = ["run_jobs", "dask_client", "usable_cores", "JOB_TIMEOUT", "QUIET_DASK"]

JOB_TIMEOUT = 1800.0     # s: a job running longer than this is stuck (cells have their own limits)
POLL = 2.0               # s between looks at what the workers are running
IN_FLIGHT = 2            # jobs out per worker at most (one running, one waiting)
QUIET_WORKERS = "DASK_LOGGING__DISTRIBUTED"   # the log level of local worker processes
#: Dask's diagnostics, for its dashboard and its debugging stories, off or short, in the local
#: scheduler (which lives in the grading process) and the workers (the nanny hands them this
#: configuration): the statistical profiler sampling every thread every 10 ms, the event-loop
#: tick every 20 ms, the system monitor every 0.5 s; no work stealing (jobs are paced here,
#: IN_FLIGHT per worker). An idle 2-worker cluster (benchmarks/idle_scheduler.py, 2 cores): the
#: grading process 58 -> 10 ms of CPU per second, the workers and their nannies 82 -> 7. The
#: logs of recent messages and transitions keep 100 entries, not 1,000: each comm kept the last
#: thousand jobs it sent, every one with its notebook and the lecture's bundle (~170-400 KB), so
#: the grading process grew by that much per submission up to a thousand of them.
QUIET_DASK = {"distributed.worker.profile.enabled": False,
              "distributed.admin.tick.interval": "1s",
              "distributed.admin.system-monitor.interval": "5s",
              "distributed.admin.low-level-log-length": 100,
              "distributed.scheduler.work-stealing": False}


def usable_cores():
    """The CPU cores this process may run on (its affinity mask, not the machine's count)."""
    return len(os.sched_getaffinity(0))


def run_jobs(jobs, on_result=None, workers=None, scheduler=None, job_timeout=JOB_TIMEOUT, total=None):
    """Execute ``jobs``; call ``on_result(job, result)`` here as each finishes; return the results in order.

    The one place where the jobs of a grading run are executed: serially in this process when
    ``workers`` is 1 and there is no ``scheduler``, else on Dask workers -- ``workers`` local
    processes (default: :func:`usable_cores`), or the cluster at the ``scheduler`` address
    (``workers`` is then ignored). ``jobs`` may be an iterator: it is drawn lazily, at most
    :data:`IN_FLIGHT` jobs per worker being out at a time (backpressure: the scheduler never
    holds the whole class), and results are taken in between, so preparing the next job and
    recording the last result overlap with the workers' execution. ``total``: how many jobs at
    most (sizes the local cluster; default ``len(jobs)``). With an ``on_result``, each result's
    ``notebook`` and ``feedback`` bytes are dropped once it returned, so the memory of a run does
    not grow with the class; without one the results keep them.
    """
    workers = usable_cores() if workers is None else workers
    if workers < 1:
        raise ValueError(f"workers must be a positive number of processes, got {workers}")
    if workers == 1 and not scheduler:
        return [_taken(job, execute_submission(job), on_result) for job in jobs]
    total = len(jobs) if total is None else total
    if not total:
        return []
    with dask_client(min(workers, total), scheduler) as client:
        return _collect(client, jobs, on_result, job_timeout)


@contextlib.contextmanager
def dask_client(workers, scheduler=None):
    """A :class:`distributed.Client` of the cluster at ``scheduler``, or of a local cluster of ``workers``
    processes (one thread each, on 127.0.0.1, no dashboard; each on a core of its own,
    :class:`~tsidedu.instructor.affinity.OwnCore`, when there are as many cores), configured for
    grading: a job runs again once when its worker dies, one job per worker at a time, :data:`QUIET_DASK`."""
    import dask
    from distributed import Client, LocalCluster

    from .affinity import OwnCore

    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0,   # one job per worker at a time
                          "distributed.worker.memory.terminate": False,
                          "logging.distributed": "error", **QUIET_DASK}), _quiet_local_workers():
        if scheduler:
            with Client(scheduler, timeout="30s") as client:
                yield client
            return
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, memory_limit=0) as cluster, Client(cluster) as client:
            cores = os.sched_getaffinity(0)
            if workers <= len(cores):
                client.register_plugin(OwnCore(cores))
            yield client


@contextlib.contextmanager
def _quiet_local_workers():
    """Local worker processes log Dask's errors only (they read it from the environment when they start)."""
    before = os.environ.get(QUIET_WORKERS)
    os.environ[QUIET_WORKERS] = "error"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(QUIET_WORKERS, None)
        else:
            os.environ[QUIET_WORKERS] = before


def _taken(job, result, on_result):
    """``result`` after ``on_result`` had it, its bytes dropped (see :func:`run_jobs`)."""
    if on_result is not None:
        on_result(job, result)
        result.notebook = result.feedback = b""
    return result


def _collect(client, jobs, on_result, job_timeout):
    """Submit jobs as they are drawn (at most :data:`IN_FLIGHT` per worker out), take each result once,
    restart stuck workers."""
    from distributed import as_completed, wait

    todo, running, results, started = iter(jobs), {}, [], {}
    done, drawn_all = as_completed(), False
    while not drawn_all or running:
        while not drawn_all and len(running) < IN_FLIGHT * max(1, len(client.scheduler_info()["workers"])):
            job = next(todo, None)
            if job is None:
                drawn_all = True
                break
            future = client.submit(execute_submission, job, pure=False,
                                   key=f"grade-{len(results)}-{job.assignment}-{job.student}")
            running[future] = (len(results), job)
            results.append(None)
            done.add(future)
        ready = done.next_batch(block=False) or ()
        for future in ready:
            i, finished = running.pop(future)
            results[i] = _taken(finished, _result(future, finished), on_result)
        _restart_stuck(client, started, job_timeout)
        if running and not ready:
            with contextlib.suppress(TimeoutError):      # wake at the first result, or look again
                wait(list(running), timeout=POLL, return_when="FIRST_COMPLETED")
    return results


def _result(future, job):
    """The job's result, or a "not graded" result saying why the job failed twice."""
    try:
        return future.result()
    except Exception as error:                     # KilledWorker after a second death, or a bug
        why = str(error).splitlines()[0] if str(error) else ""
        return Result(job.assignment, job.student,
                      why=f"its worker failed twice ({type(error).__name__}: {why[:200]})")


def _restart_stuck(client, started, job_timeout):
    """Restart every worker that has been running one job for more than ``job_timeout`` seconds.

    ``started``: when each (worker, job) was first seen running; only those still running stay in it.
    """
    now = time.monotonic()
    stuck = []
    running = {(worker, key) for worker, keys in client.processing().items() for key in keys}
    for item in set(started) - running:
        del started[item]
    for worker, key in running:
        first = started.setdefault((worker, key), now)
        if now - first > job_timeout:
            stuck.append(worker)
    for worker in set(stuck):
        client.restart_workers([worker], raise_for_error=False)
        for item in [item for item in started if item[0] == worker]:
            del started[item]
