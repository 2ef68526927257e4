"""Grading many submissions at once: local worker processes or a Dask cluster.

Every submission is an independent :class:`~tsidedu.instructor.execute.Job` (plain data in, a
:class:`~tsidedu.instructor.execute.Result` out), executed by
:func:`~tsidedu.instructor.execute.execute_submission` in its own sandbox. :func:`run_jobs`
hands them to Dask's distributed scheduler -- a :class:`distributed.LocalCluster` of
``workers`` processes on this machine, or the cluster at ``scheduler``
(``tcp://HOST:8786``, started with ``dask scheduler`` and ``dask worker``, or by
dask-jobqueue on Slurm) -- and calls ``on_result`` in this process as each result comes
back, so the gradebook keeps one writer. Jobs are drawn one at a time from an iterator and
handed out as they come, so this process prepares and records submissions while the workers
execute others.

A submission is never lost:

- a worker that dies (killed, out of memory) takes its jobs with it; the scheduler runs them
  again on another worker, once (``allowed_failures=1``), then the submission is reported
  "not graded" with the reason;
- a job still running ``job_timeout`` seconds after a worker took it is treated the same way:
  its worker is restarted (its sandboxes die with it), the job runs once more, then it is
  reported.

``on_result`` is called exactly once per job, whatever happened. A progress bar (tqdm, on
stderr) shows done/total, the rate and the time left.
"""
from __future__ import annotations

import contextlib
import os
import time

from tqdm import tqdm

from .execute import Result, execute_submission

__all__ = ["run_jobs", "usable_cores", "JOB_TIMEOUT"]

JOB_TIMEOUT = 1800.0     # s: a job running longer than this is stuck (cells have their own limits)
POLL = 2.0               # s between looks at what the workers are running


def usable_cores():
    """The CPU cores this process may run on (its affinity mask, not the machine's count)."""
    return len(os.sched_getaffinity(0))


def run_jobs(jobs, on_result=None, workers=None, scheduler=None, job_timeout=JOB_TIMEOUT, progress=True,
             total=None):
    """Execute ``jobs`` on Dask workers; call ``on_result(job, result)`` here as each finishes.

    ``jobs`` may be an iterator: each job is handed to the cluster as soon as it is drawn, and
    results are taken in between, so preparing the next job (nbgrader's sanitize step) and
    recording the last result overlap with the workers' execution. ``total``: how many jobs
    at most (for the progress bar and the number of local workers; default ``len(jobs)``).
    ``workers``: local worker processes (default: :func:`usable_cores`), ignored with a
    ``scheduler`` address. Returns the results in the order of ``jobs``.
    """
    import dask
    from distributed import Client, LocalCluster

    total = len(jobs) if total is None else total
    if not total:
        return []
    workers = usable_cores() if workers is None else workers
    if workers < 1:
        raise ValueError(f"workers must be a positive number of processes, got {workers}")
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0,   # one job per worker at a time
                          "distributed.worker.memory.terminate": False,
                          "distributed.logging.distributed": "error"}):
        if scheduler:
            with Client(scheduler, timeout="30s") as client:
                return _collect(client, jobs, total, on_result, job_timeout, progress)
        with LocalCluster(n_workers=min(workers, total), threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None, memory_limit=0) as cluster, \
                Client(cluster) as client:
            return _collect(client, jobs, total, on_result, job_timeout, progress)


def _collect(client, jobs, total, on_result, job_timeout, progress):
    """Submit each job as it is drawn, hand each result to ``on_result`` once, restart stuck workers."""
    from distributed import as_completed, wait

    todo, submitted, results, started = iter(jobs), {}, [], {}
    done = as_completed()
    bar = tqdm(total=total, unit="submission", desc="grading", disable=not progress, smoothing=0.1)
    with bar:
        while todo is not None or not done.is_empty():
            job = next(todo, None) if todo is not None else None
            if job is None and todo is not None:          # every job is out: the bar's total is now known
                todo, bar.total = None, len(submitted)
                bar.refresh()
            if job is not None:
                future = client.submit(execute_submission, job, pure=False,
                                       key=f"grade-{len(submitted)}-{job.assignment}-{job.student}")
                submitted[future] = (len(submitted), job)
                results.append(None)
                done.add(future)
            for future in done.next_batch(block=False) or ():
                i, finished = submitted[future]
                results[i] = _result(future, finished)
                if on_result is not None:
                    with tqdm.external_write_mode():
                        on_result(finished, results[i])
                bar.update()
            _restart_stuck(client, started, job_timeout)
            if todo is None and not done.is_empty() and not done.has_ready():
                waiting = [f for f, (i, _) in submitted.items() if results[i] is None]
                with contextlib.suppress(TimeoutError):      # wake at the first result, or look again
                    wait(waiting, timeout=POLL, return_when="FIRST_COMPLETED")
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
    """Restart every worker that has been running one job for more than ``job_timeout`` seconds."""
    now = time.monotonic()
    stuck = []
    for worker, keys in client.processing().items():
        for key in keys:
            first = started.setdefault((worker, key), now)
            if now - first > job_timeout:
                stuck.append(worker)
    for worker in set(stuck):
        client.restart_workers([worker], raise_for_error=False)
        for item in [item for item in started if item[0] == worker]:
            del started[item]
