"""Grading at class size: throughput, where the grading process's time goes, and a projection for a cluster.

    .venv/bin/python benchmarks/grading.py [--students 25] [--lectures NN_name ...] [--workers 2]
    .venv/bin/python benchmarks/grading.py --paired [--serial-students 2] [--rounds 1] [--lectures NN_name ...]
    .venv/bin/python benchmarks/grading.py --synthetic 100 1000
    .venv/bin/python benchmarks/grading.py --guard 100 1000 4000

Default mode: a copy of the course gets ``--students`` solved submissions per lecture (the sample
class's ``perfect`` student under other names; all 8 lectures unless ``--lectures``), graded in one
``tsidedu grade`` run on ``--workers`` local workers. Then each lecture is graded serially (one
worker) twice, with one submission and with ``1 + --serial-students``: the difference measures the
wall time and the CPU that executing one submission costs (this process and its kernels, less the
grading process's own bookkeeping), and the first run the fixed time of a run (start-up, the
gradebook, the release). Printed: submissions per minute, the grading process's CPU per submission
and its peak memory, the execution CPU and wall time per submission per lecture, the speedup over
grading each lecture serially in its own run (projected from those figures), and a projection for
4,000 submissions on 16, 64 and 256 workers from those rates, naming the bottleneck (the workers'
CPU, or the one grading process).

``--paired``: the speedup measured in one window, lecture by lecture. Each lecture is graded four
times in a row: serially with 1 and ``1 + --serial-students`` submissions, and on ``--workers``
workers with W and W x (1 + --serial-students) (alternating, serial first for every other lecture,
so a steady drift of the machine's speed shows in both alike). The differences give the wall and
CPU per additional submission of each; their ratio is the speedup of a large class (start-up paid
once), and the small runs add the start-up for the speedup of a whole run of 26 and of 500
submissions. The machine this was written on drifts in speed over tens of minutes, which the
default mode's serial runs, an hour after its parallel run, cannot tell from a speedup, and by
10-20 % from one minute to the next: ``--rounds R`` grades all lectures R times over (each
lecture's order turned every round) and averages each lecture's figures over the rounds; the
speedup of each round over all its lectures shows how far one round can be off.

``--synthetic N ...``: classes of N submissions of the lecture template whose jobs run no kernel
(an empty execute chain: the worker only checks the metadata and renders the feedback page), so
the grading process's own cost per submission shows, graded with 2 workers; it should stay flat
from 100 to 1,000 (O(N) per run). ``--guard N ...``: the integrity Guard alone on synthetic trees
of N submissions: seconds and entries looked at per write.

Each grading run is a child process (its CPU, peak memory and nothing else measured). The kernels
import a frozen copy of the package. Nothing is asserted; say the machine's load with the figures.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = "99_template"
PROJECTED, CLUSTERS = 4000, (16, 64, 256)


def generated_class(root, lectures, students):
    """``root`` holding solutions/, lectures/ and course/ with ``students`` solved submissions per lecture."""
    from tsidedu.instructor.samples import make_samples

    for lecture in lectures:
        for part in ("solutions", "lectures"):
            shutil.copytree(REPO / part / lecture, root / part / lecture)
    shutil.copytree(REPO / "course", root / "course", ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange", "grade.log"))
    make_samples(root / "course", released=root / "lectures")
    _clone_perfect(root / "course" / "submitted", students)
    return root / "course"


def synthetic_class(root, students):
    """``root`` with the lecture template released as ``99_template``, ``students`` solved submissions of it,
    and a course config whose jobs run no kernel (only the worker's metadata check and feedback page)."""
    from tsidedu.instructor.course import release
    from tsidedu.instructor.samples import make_samples

    (root / "solutions" / TEMPLATE).mkdir(parents=True)
    shutil.copy(REPO / "lecture_template" / "NN_name.ipynb",
                root / "solutions" / TEMPLATE / f"{TEMPLATE}.ipynb")
    shutil.copytree(REPO / "course", root / "course", ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange", "grade.log"))
    with open(root / "course" / "nbgrader_config.py", "a") as f:
        f.write("\nc.TsideduCourse.execute_preprocessors = []   # benchmarks/grading.py --synthetic: no kernel\n")
    with contextlib.redirect_stdout(io.StringIO()):
        release(root / "course", [TEMPLATE])
    make_samples(root / "course", released=root / "lectures")
    _clone_perfect(root / "course" / "submitted", students)
    return root / "course"


def _clone_perfect(submitted, students):
    for kind in [p for p in submitted.iterdir() if p.name != "perfect"]:
        shutil.rmtree(kind)
    for i in range(1, students):
        shutil.copytree(submitted / "perfect", submitted / f"student{i:04d}")


def frozen_package(root):
    """A copy of the package for the kernels (the tree may be edited while the benchmark runs)."""
    from tsidedu.instructor import edition

    shutil.copytree(edition.PACKAGE, root / "package" / "tsidedu", ignore=shutil.ignore_patterns("__pycache__"))
    return root / "package" / "tsidedu"


CPUACCT = Path("/sys/fs/cgroup/cpuacct")     # cgroup v1: the CPU of a process tree, reaped or not


def run_child(course, package, **how):
    """Grade ``course`` in a child process with ``how``: its wall time, CPU, peak memory, and ``tree_cpu``,
    the CPU of everything it started (workers, sandboxes, kernels) from a cpuacct cgroup of its own
    (``None`` where this process may not make one)."""
    group = _cpu_group()
    spec = json.dumps({"course": str(course), "package": str(package), "how": how})
    join = (lambda: (group / "cgroup.procs").write_text(str(os.getpid()))) if group else None
    out = subprocess.run([sys.executable, __file__, "--child", spec], capture_output=True, text=True,
                         check=False, preexec_fn=join)
    tree_cpu = int((group / "cpuacct.usage").read_text()) / 1e9 if group else None
    if group:
        _remove_group(group)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode or not lines:
        raise RuntimeError(f"grading {course} with {how} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}")
    return {**json.loads(lines[-1]), "tree_cpu": tree_cpu}


def _remove_group(group, wait=10.0):
    """Remove the run's cgroup once its last process has exited (they may still be exiting as the run
    returns); a process still in it after ``wait`` seconds is one the run left behind: RuntimeError."""
    deadline = time.monotonic() + wait
    while True:
        try:
            group.rmdir()
            return
        except OSError:
            if time.monotonic() > deadline:
                left = ", ".join((group / "cgroup.procs").read_text().split()) or "(exiting)"
                raise RuntimeError(f"the grading run left process(es) {left} behind") from None
            time.sleep(0.1)


def _cpu_group():
    try:
        group = CPUACCT / f"tsidedu-bench-{os.getpid()}-{time.monotonic_ns()}"
        group.mkdir()
        return group
    except OSError:
        return None


def _child(spec):
    """In the child: one ``grade`` run; print its measures as one JSON line."""
    from tsidedu.instructor import edition
    from tsidedu.instructor.grade import grade

    edition.PACKAGE = Path(spec["package"])
    start, cpu, main = time.perf_counter(), time.process_time(), time.thread_time()
    with contextlib.redirect_stdout(io.StringIO()) as report, _Memory() as memory:
        status = grade(spec["course"], **spec["how"])
    wall, cpu, main = time.perf_counter() - start, time.process_time() - cpu, time.thread_time() - main
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    if status != 0:
        print(report.getvalue()[-3000:])
        sys.exit(f"grade returned {status}")
    graded = [line for line in report.getvalue().splitlines() if line.startswith("[")]
    print(json.dumps({"wall": wall, "cpu": cpu, "main_cpu": main, "children_cpu": children.ru_utime + children.ru_stime,
                      "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "quarters_mib": memory.quarters(), "graded": len(graded)}))


class _Memory(threading.Thread):
    """This process's resident memory, sampled every second while the context lasts; :meth:`quarters`:
    the peak of each quarter of the run (bounded memory: the last quarter no higher than the second)."""

    def __init__(self):
        super().__init__(daemon=True)
        self.samples, self.stop = [], threading.Event()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.join()

    def run(self):
        while not self.stop.wait(1.0):
            with open("/proc/self/status") as f:
                rss = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
            self.samples.append(rss / 1024)

    def quarters(self):
        n = len(self.samples)
        return [max(self.samples[i * n // 4:(i + 1) * n // 4], default=0.0) for i in range(4)]


def class_benchmark(args):
    """The default mode (see the module docstring)."""
    from tsidedu.instructor.course import load

    lectures = args.lectures or load(REPO / "course").assignments
    k = args.serial_students
    with tempfile.TemporaryDirectory(prefix="tsidedu-bench-") as tmp:
        root = Path(tmp)
        course, package = generated_class(root / "class", lectures, args.students), frozen_package(root)
        n = args.students * len(lectures)
        print(f"{n} submissions ({args.students} x {len(lectures)} lectures), {args.workers} workers, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start")
        parallel = run_child(_copy(course, root / "parallel"), package, workers=args.workers)
        parent, bookkeeping = parallel["cpu"] / n, parallel["main_cpu"] / n
        one, more = generated_class(root / "one", lectures, 1), generated_class(root / "more", lectures, 1 + k)
        serial = {a: _serial(_copy(one, root / f"one-{a}"), _copy(more, root / f"more-{a}"), package, a, k)
                  for a in lectures}
    execution = {a: max(0.0, r["cpu"] - bookkeeping) for a, r in serial.items()}
    serial_wall = sum(r["fixed"] + args.students * r["wall"] for r in serial.values())
    print(f"\n{'lecture':<28}{'execution CPU s/submission':>28}{'serial wall s/submission':>26}{'fixed s':>9}")
    for a in lectures:
        print(f"{a:<28}{execution[a]:>28.1f}{serial[a]['wall']:>26.1f}{serial[a]['fixed']:>9.1f}")
    mean = sum(execution.values()) / len(execution)
    print(f"{'mean':<28}{mean:>28.1f}")
    print(f"\n{args.workers} workers: {parallel['wall']:.0f} s, {60 * n / parallel['wall']:.1f} submissions/min; "
          f"serial, each lecture in its own run (projected) {serial_wall:.0f} s: "
          f"speedup {serial_wall / parallel['wall']:.2f}x")
    if parallel["tree_cpu"] is not None:
        tree, serial_cpu = parallel["tree_cpu"] / n, sum(r["cpu"] for r in serial.values()) / len(serial)
        print(f"the parallel run's whole process tree: {tree:.1f} s CPU per submission; serially {serial_cpu:.1f}")
        if serial_cpu > tree:
            print("(a submission cost more CPU serially than in the parallel run: the machine ran slower while the "
                  "serial runs did, so the speedup above compares different machines; run again on a quiet host)")
    dask_rate = 1e3 * (parallel["cpu"] - parallel["main_cpu"]) / parallel["wall"]
    print(f"grading process: {parent:.3f} s CPU per submission: {bookkeeping:.3f} s in its main thread (start-up, "
          f"nbgrader's bookkeeping, the files, the Guard), {parent - bookkeeping:.3f} s in Dask's threads (the local "
          f"scheduler and the comms: {dask_rate:.0f} ms per second of the run, whatever it grades)")
    quarters = " / ".join(f"{q:.0f}" for q in parallel["quarters_mib"])
    print(f"grading process memory: peak {parallel['peak_mib']:.0f} MiB; peak per quarter of the run {quarters} MiB "
          f"(load average now {os.getloadavg()[0]:.1f})")
    if n < 100:
        print(f"(with {n} submissions the grading process's figure is mostly its start-up: its cost per "
              "submission is --synthetic's marginal figure)")
    print(f"\nprojection for {PROJECTED} submissions of these lectures (mean execution {mean:.1f} s CPU; the "
          f"grading process's main thread {bookkeeping:.3f} s each; a cluster's scheduler is its own process):")
    for cores in CLUSTERS:
        workers_limit, parent_limit = PROJECTED * mean / cores, PROJECTED * bookkeeping
        bottleneck = "the workers' CPU" if workers_limit >= parent_limit else "the grading process"
        print(f"  {cores:>3} workers: {max(workers_limit, parent_limit) / 60:7.1f} min "
              f"({max(workers_limit, parent_limit) / workers_limit:.2f}x the workers' own limit of "
              f"{workers_limit / 60:.1f} min); bottleneck: {bottleneck}")


def paired_benchmark(args):
    """``--paired`` (see the module docstring)."""
    from tsidedu.instructor.course import load

    lectures = args.lectures or load(REPO / "course").assignments
    k, w, rounds = args.serial_students, args.workers, args.rounds
    sizes = {"serial": (1, 1 + k), "parallel": (w, w * (1 + k))}
    runs = {}
    with tempfile.TemporaryDirectory(prefix="tsidedu-bench-") as tmp:
        root = Path(tmp)
        package = frozen_package(root)
        classes = {n: generated_class(root / f"class-{n}", lectures, n) for n in {*sizes["serial"], *sizes["parallel"]}}
        print(f"lecture by lecture, {rounds} round(s): serial runs of {' and '.join(map(str, sizes['serial']))} "
              f"submissions beside runs of {' and '.join(map(str, sizes['parallel']))} on {w} workers, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start")
        for r in range(rounds):
            for i, lecture in enumerate(lectures):
                order = [("serial", 0), ("parallel", 0), ("serial", 1), ("parallel", 1)]
                for mode, j in (order if (i + r) % 2 == 0 else [order[1], order[0], order[3], order[2]]):
                    n = sizes[mode][j]
                    course = _copy(classes[n], root / f"{lecture}-{mode}-{n}")
                    run = runs[lecture, mode, j, r] = run_child(course, package, workers=1 if mode == "serial" else w,
                                                                lectures=[lecture])
                    if run["graded"] != n:
                        raise RuntimeError(f"{lecture}: {run['graded']} of {n} graded ({mode})")
                    print(f"  round {r + 1}, {lecture}, {n} {mode}: {run['wall']:.1f} s, CPU {_all_cpu(run):.1f} s",
                          flush=True)
                    shutil.rmtree(course.parent)
    marginal = {(lecture, mode, r): _marginal(runs[lecture, mode, 0, r], runs[lecture, mode, 1, r], ns[1] - ns[0])
                for lecture in lectures for mode, ns in sizes.items() for r in range(rounds)}
    rows = {lecture: {mode: _mean([marginal[lecture, mode, r] for r in range(rounds)]) for mode in sizes}
            for lecture in lectures}
    _print_pairs(rows, w)
    if rounds > 1:
        each = [sum(marginal[lecture, "serial", r]["wall"] for lecture in lectures)
                / sum(marginal[lecture, "parallel", r]["wall"] for lecture in lectures) for r in range(rounds)]
        print(f"the speedup of each round over all its lectures: {', '.join(f'{x:.2f}x' for x in each)}")
    return rows


def _mean(figures):
    """The mean of each figure over rounds (the marginal figures of :func:`_marginal`)."""
    return {key: sum(f[key] for f in figures) / len(figures) for key in figures[0]}


def _marginal(small, large, extra):
    """Wall and CPU per submission of one more submission (``large`` graded ``extra`` more than ``small``),
    and the wall of the small run (the start-up and its first submissions)."""
    return {"wall": (large["wall"] - small["wall"]) / extra, "cpu": (_all_cpu(large) - _all_cpu(small)) / extra,
            "small": small["wall"], "main": (large["main_cpu"] - small["main_cpu"]) / extra}


def _print_pairs(rows, workers):
    """Per lecture: the wall per additional submission serially and on ``workers`` workers, their ratio
    (the speedup of a large class), the CPU per submission of each and its ratio (how much the jobs slow
    each other down), and the speedup of a whole run of 26 and of 500 submissions, start-up included."""
    print(f"\n{'lecture':<26}{'wall s/submission: serial':>26}{'parallel':>10}{'speedup':>9}"
          f"{'CPU s/submission: serial':>26}{'parallel':>10}{'ratio':>7}{'run of 26':>11}{'of 500':>8}")
    for lecture, r in rows.items():
        _print_pair(lecture, r["serial"], r["parallel"], workers)
    total = {mode: {key: sum(r[mode][key] for r in rows.values()) for key in ("wall", "cpu", "small")}
             for mode in ("serial", "parallel")}
    _print_pair("all (one of each lecture)", total["serial"], total["parallel"], workers)
    main = sum(r["parallel"]["main"] for r in rows.values()) / len(rows)
    print(f"the grading process's main thread: {main:.3f} s CPU per additional submission on {workers} workers; "
          f"load average now {os.getloadavg()[0]:.1f}")


def _print_pair(label, s, p, workers):
    """One row of :func:`_print_pairs`: serial figures ``s`` beside those on ``workers`` workers, ``p``."""
    print(f"{label:<26}{s['wall']:>26.2f}{p['wall']:>10.2f}{s['wall'] / p['wall']:>8.2f}x"
          f"{s['cpu']:>26.1f}{p['cpu']:>10.1f}{p['cpu'] / s['cpu']:>7.3f}"
          + "".join(f"{_run(s, n, 1) / _run(p, n, workers):>{width}.2f}x" for n, width in ((26, 10), (500, 7))))


def _run(m, n, size):
    """The wall of a run of ``n`` submissions (per lecture, for sums over lectures) from its marginal figures
    ``m``: the small run of ``size`` and the wall per additional submission."""
    return m["small"] + (n - size) * m["wall"]


def _serial(one, more, package, lecture, k):
    """Wall and CPU per submission of ``lecture`` graded serially, and the fixed wall time of such a run:
    the difference between a run of ``1 + k`` submissions and a run of one (their start-up is the same)."""
    first, second = (run_child(course, package, workers=1, lectures=[lecture]) for course in (one, more))
    if (first["graded"], second["graded"]) != (1, 1 + k):
        raise RuntimeError(f"{lecture}: {first['graded']} and {second['graded']} graded serially, not 1 and {1 + k}")
    wall = (second["wall"] - first["wall"]) / k
    return {"wall": wall, "fixed": first["wall"] - wall, "cpu": (_all_cpu(second) - _all_cpu(first)) / k}


def _all_cpu(run):
    """The CPU of a run and all it started (the cgroup's, or the reaped children's where there is none)."""
    return run["tree_cpu"] if run["tree_cpu"] is not None else run["cpu"] + run["children_cpu"]


def synthetic_benchmark(sizes, workers=2):
    """The grading process's CPU per submission for classes of ``sizes`` submissions that run no kernel."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="tsidedu-bench-") as tmp:
        root = Path(tmp)
        package = frozen_package(root)
        for n in sizes:
            course = synthetic_class(root / f"synthetic-{n}", n)
            r = run_child(course, package, workers=workers, unsafe_no_sandbox=True)
            rows.append((n, r))
            shutil.rmtree(root / f"synthetic-{n}")
    print(f"synthetic submissions (no kernel), {workers} workers, load average {os.getloadavg()[0]:.1f}")
    print(f"{'submissions':>12}{'graded':>8}{'wall s':>9}{'parent CPU s':>14}{'per submission':>16}"
          f"{'main thread':>13}{'peak MiB':>10}  peak MiB per quarter of the run")
    for n, r in rows:
        print(f"{n:>12}{r['graded']:>8}{r['wall']:>9.1f}{r['cpu']:>14.1f}{r['cpu'] / n:>16.3f}"
              f"{r['main_cpu'] / n:>13.3f}{r['peak_mib']:>10.0f}  " + " / ".join(f"{q:.0f}" for q in r["quarters_mib"]))
    if len(rows) > 1:
        (n0, r0), (n1, r1) = rows[0], rows[-1]
        print(f"marginal parent CPU per submission from {n0} to {n1}: {(r1['cpu'] - r0['cpu']) / (n1 - n0):.3f} s "
              f"(main thread {(r1['main_cpu'] - r0['main_cpu']) / (n1 - n0):.3f} s)")
    return rows


def guard_benchmark(sizes):
    """Seconds and entries looked at per :meth:`Guard.writing` on synthetic trees of ``sizes`` submissions,
    averaged over two rounds of the Guard's ``every`` writes (each round ends comparing every tree)."""
    rows = []
    for n in sizes:
        with tempfile.TemporaryDirectory(prefix="tsidedu-guard-") as tmp:
            guard, paths = synthetic_guard(Path(tmp), n)
            writes = 2 * guard.every
            before, start = guard.stat_calls, time.perf_counter()
            for i in range(writes):
                with guard.writing("benchmark", paths(i % n)):
                    pass
            rows.append((n, guard.every, (time.perf_counter() - start) / writes, (guard.stat_calls - before) / writes))
    print(f"Guard.writing on synthetic classes, mean of two rounds of K writes (the K-th compares every tree), "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'submissions':>12}{'K':>6}{'s per write':>14}{'entries per write':>19}")
    for n, every, seconds, entries in rows:
        print(f"{n:>12}{every:>6}{seconds:>14.5f}{entries:>19.1f}")
    return rows


def synthetic_guard(root, n):
    """A :class:`Guard` over ``n`` submissions (a notebook and a timestamp each, submitted and autograded)
    and a gradebook file; and ``paths(i)``: what the i-th submission's write touches."""
    from tsidedu.instructor.integrity import EVERY, Guard

    for tree in ("submitted", "autograded"):
        for i in range(n):
            folder = root / tree / f"s{i:04d}" / "01_dc_motor"
            folder.mkdir(parents=True)
            (folder / "01_dc_motor.ipynb").write_text("{}" * 100)
            (folder / "timestamp.txt").write_text("2026-12-23 12:00:00")
    (root / "feedback").mkdir()
    (root / "gradebook.db").write_bytes(b"\0" * 4096)
    guard = Guard({"submitted/": root / "submitted"}, {"the gradebook": root / "gradebook.db",
                  "autograded/": root / "autograded", "feedback/": root / "feedback"},
                  every=max(EVERY, n // 10))          # as tsidedu grade sets it

    def paths(i):
        return [root / tree / f"s{i:04d}" / "01_dc_motor" for tree in ("submitted", "autograded", "feedback")] + \
            [root / "gradebook.db"]
    return guard, paths


def _copy(course, target):
    for part in ("solutions", "lectures", "course"):
        shutil.copytree(course.parent / part, target / part)
    return target / "course"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=25, help="submissions per lecture (default: 25)")
    parser.add_argument("--lectures", nargs="+", default=None, help="lectures to grade (default: all 8)")
    parser.add_argument("--serial-students", type=int, default=2,
                        help="extra submissions per lecture of the serial runs that measure execution (default: 2)")
    parser.add_argument("--workers", type=int, default=2, help="local workers of the parallel run (default: 2)")
    parser.add_argument("--paired", action="store_true",
                        help="instead: the speedup lecture by lecture, serial runs beside each parallel one")
    parser.add_argument("--rounds", type=int, default=1,
                        help="--paired: grade every lecture's four runs this many times over, the order turned "
                             "each round (default: 1)")
    parser.add_argument("--synthetic", type=int, nargs="+", metavar="N",
                        help="instead: classes of N kernel-less submissions (e.g. 100 1000)")
    parser.add_argument("--guard", type=int, nargs="+", metavar="N",
                        help="instead: the Guard alone on N synthetic submissions (e.g. 100 1000 4000)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(json.loads(args.child))
    elif args.guard:
        guard_benchmark(args.guard)
    elif args.synthetic:
        synthetic_benchmark(args.synthetic, args.workers)
    elif args.paired:
        paired_benchmark(args)
    else:
        class_benchmark(args)


if __name__ == "__main__":
    main()
