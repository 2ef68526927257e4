"""Grading time per submission with and without the kernel sandbox, side by side.

    .venv/bin/python benchmarks/sandbox.py [--lecture 01_dc_motor] [--repeats 3]
    .venv/bin/python benchmarks/sandbox.py --fairness [--repeats 3]

Executes the lecture's solution (answers filled in, as a perfect student submits it) through
``tsidedu.instructor.execute.execute_submission`` -- the step ``tsidedu grade`` runs per
submission -- alternately sandboxed (bubblewrap, grading user, hard limits) and with
``sandbox=False`` (the same limits, no bwrap/setpriv), and prints the medians and their ratio.

``--verdict``: the per-job cost of the unprivileged verdict process (as root): a one-cell
notebook through ``execute_submission`` (the chain in ``python -m tsidedu.instructor.runner``
as ``tsidedu-verdict``, kernels started by the job's supervisor) and the same chain run in
this process as before (``execute.run_chain``, kernels sandboxed alike), alternating; the
medians and their difference. ``--flood``: the peak memory of the process that runs the chain
while a cell prints 1 GiB, with the output caps (verdict process) and without them (this
process, caps off).

``--fairness``: an honest sandboxed kernel times one CPU-bound cell alone, then while a second
sandboxed kernel spins 8 processes (``os.fork`` loops), with each kernel in a CPU group of its
own (``cpu_share``, the default as root) and without; prints the medians and the ratio
beside / alone (target <= 1.5x). Nothing is asserted.
"""
import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


WORK = ("import time\n_t = time.perf_counter()\nsum(i * i for i in range(10**7))\n"
        "_elapsed = time.perf_counter() - _t\n")
SPIN = "import os\nfor _ in range(8):\n    if os.fork() == 0:\n        while True:\n            pass\n"


def _kernel(folder, cpu_share):
    from jupyter_client.blocking import BlockingKernelClient
    from jupyter_core.utils import run_sync

    from tsidedu.instructor.sandbox import SandboxedKernelManager

    km = SandboxedKernelManager(kernel_name="python3", cpu_share=cpu_share)
    run_sync(km.start_kernel)(cwd=folder)
    kc = BlockingKernelClient(parent=km)         # alive while its process is (no heartbeat under load)
    kc.load_connection_info(km.get_connection_info(session=False))
    kc.start_channels()
    kc.wait_for_ready(timeout=120)
    return km, kc


def _stop(km, kc):
    from jupyter_core.utils import run_sync

    kc.stop_channels()
    run_sync(km.shutdown_kernel)(now=True)


def _timed(kc):
    reply = kc.execute_interactive(WORK, timeout=600, output_hook=lambda m: None,
                                   user_expressions={"e": "_elapsed"})
    return float(reply["content"]["user_expressions"]["e"]["data"]["text/plain"])


def fairness(repeats):
    """Median time of :data:`WORK` alone and beside a spinning kernel, with and without CPU groups."""
    import tempfile
    import time

    folder = tempfile.mkdtemp(prefix="tsidedu-fair-")
    os.chmod(folder, 0o777)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}; {repeats} runs each")
    print(f"{'CPU groups':<12}{'alone s':>10}{'beside s':>10}{'ratio':>8}")
    for cpu_share in (True, False):
        honest = _kernel(folder, cpu_share)
        grouped = "yes" if honest[0]._group is not None else "no"
        try:
            alone = statistics.median([_timed(honest[1]) for _ in range(repeats)])
            spinner = _kernel(folder, cpu_share)
            try:
                spinner[1].execute(SPIN)
                time.sleep(2.0)
                beside = statistics.median([_timed(honest[1]) for _ in range(repeats)])
            finally:
                _stop(*spinner)
        finally:
            _stop(*honest)
        print(f"{grouped:<12}{alone:>10.2f}{beside:>10.2f}{beside / alone:>8.2f}x")


ONE_CELL = "x = 1\nprint(x + 1)\n"
FLOOD = "for _ in range(1024):\n    print('x' * 2**20, flush=True)\n"


def _notebook(source):
    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    nb = new_notebook(cells=[new_code_cell(source)])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nbformat.writes(nb).encode()


def _in_process(job, config):
    """The chain run in this process, as ``execute_submission`` did before the verdict process; seconds."""
    import tempfile
    import time

    import nbformat
    from traitlets.config import Config

    from tsidedu.instructor.runner import run_chain

    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tsidedu-bench-") as tmp:
        work = Path(tmp) / job.assignment
        work.mkdir()
        run_chain(nbformat.reads(job.notebook.decode(), as_version=4), job.preprocessors, Config(config), work)
    return time.perf_counter() - start


def _job(source, config, lecture="01_dc_motor"):
    """A job of one cell ``source`` run by RobustExecute with the execution ``config``, carrying the bundle
    of ``lecture`` (its withheld package; ``config`` as the lecture's settings), as every job must."""
    from tsidedu.instructor import bundle
    from tsidedu.instructor.edition import PACKAGE
    from tsidedu.instructor.execute import Job

    return Job(lecture, "bench", _notebook(source), bundle=bundle.build(lecture, REPO / "solutions", config, PACKAGE),
               preprocessors=("tsidedu.instructor.preprocessors.RobustExecute",))


def verdict(repeats):
    """Median seconds of a one-cell job, confined (verdict process) and in this process."""
    from tsidedu.instructor.execute import execute_submission

    config = {"Execute": {"timeout": 60, "kernel_name": "python3"}}
    job = _job(ONE_CELL, config)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}; a one-cell job, {repeats} runs per mode, alternating")
    confined, here = [], []
    for _ in range(repeats):
        result = execute_submission(job)
        if result.why:
            sys.exit(f"the job did not run: {result.why}")
        confined.append(result.seconds)
        here.append(_in_process(job, config))
    a, b = statistics.median(confined), statistics.median(here)
    print(f"verdict process (tsidedu-verdict): {a:.2f} s   " + " ".join(f"{t:.1f}" for t in confined))
    print(f"in this process (root, before):    {b:.2f} s   " + " ".join(f"{t:.1f}" for t in here))
    print(f"per-job overhead: {a - b:+.2f} s, ratio {a / b:.2f}x; load now {os.getloadavg()[0]:.1f}")


def flood():
    """Peak resident memory of the chain's process while a cell prints 1 GiB, caps on and off."""
    import resource

    from tsidedu.instructor.execute import execute_submission

    config = {"Execute": {"timeout": 300, "kernel_name": "python3"}}
    job = _job(FLOOD, config)
    result = execute_submission(job)
    print(f"load {os.getloadavg()[0]:.1f}; a cell printing 1 GiB in 1 MiB lines")
    print(f"verdict process, output caps:  peak {result.peak_rss / 2**20:.0f} MiB ({result.why or 'graded'})")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    off = {**config, "RobustExecute": {"max_cell_output": 2**40, "max_cell_outputs": 2**40,
                                       "max_notebook_output": 2**40}}
    _in_process(job, off)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"this process, no output caps:  peak {after / 2**20:.0f} MiB (it was {before / 2**20:.0f} MiB before)")


def main():
    sys.path.insert(0, str(REPO))
    from tsidedu.instructor import bundle
    from tsidedu.instructor.course import execute_preprocessors, execution_config, load
    from tsidedu.instructor.edition import PACKAGE
    from tsidedu.instructor.execute import Job, execute_submission

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lecture", default="01_dc_motor", help="lecture whose solution is executed")
    parser.add_argument("--repeats", type=int, default=3, help="runs per mode (alternating)")
    parser.add_argument("--fairness", action="store_true", help="CPU share beside a spinning kernel")
    parser.add_argument("--verdict", action="store_true", help="per-job cost of the verdict process (root)")
    parser.add_argument("--flood", action="store_true", help="peak memory under an output flood, caps on/off")
    args = parser.parse_args()
    if args.flood:
        flood()
        return
    if args.fairness or args.verdict:
        (fairness if args.fairness else verdict)(args.repeats)
        return
    c = load(REPO / "course")
    notebook = c.notebook(c.source, args.lecture).read_bytes()
    lecture = bundle.build(args.lecture, c.source, execution_config(c), PACKAGE)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}; {args.lecture}, {args.repeats} runs per mode, alternating")
    times = {True: [], False: []}
    for _ in range(args.repeats):
        for sandbox in (True, False):
            job = Job(args.lecture, "bench", notebook, bundle=lecture, preprocessors=execute_preprocessors(c),
                      sandbox=sandbox)
            result = execute_submission(job)
            if result.why:
                sys.exit(f"{args.lecture} did not run: {result.why}")
            times[sandbox].append(result.seconds)
    sandboxed, bare = statistics.median(times[True]), statistics.median(times[False])
    print(f"{'mode':<34}{'median s':>10}   runs")
    print(f"{'sandbox (bwrap, user, limits)':<34}{sandboxed:>10.2f}   " + " ".join(f"{t:.1f}" for t in times[True]))
    print(f"{'--unsafe-no-sandbox (limits)':<34}{bare:>10.2f}   " + " ".join(f"{t:.1f}" for t in times[False]))
    print(f"ratio sandbox / no sandbox: {sandboxed / bare:.2f}x (target <= 1.2x)")


if __name__ == "__main__":
    main()
