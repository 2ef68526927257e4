"""Grading time per submission with and without the kernel sandbox, side by side.

    .venv/bin/python benchmarks/sandbox.py [--lecture 01_dc_motor] [--repeats 3]
    .venv/bin/python benchmarks/sandbox.py --fairness [--repeats 3]

Executes the lecture's solution (answers filled in, as a perfect student submits it) through
``tsidedu.instructor.execute.execute_submission`` -- the step ``tsidedu grade`` runs per
submission -- alternately sandboxed (bubblewrap, grading user, hard limits) and with
``sandbox=False`` (the same limits, no bwrap/setpriv), and prints the medians and their ratio.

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


def main():
    sys.path.insert(0, str(REPO))
    from tsidedu.instructor.course import execute_preprocessors, execution_config, load
    from tsidedu.instructor.edition import kernel_package
    from tsidedu.instructor.execute import Job, execute_submission

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lecture", default="01_dc_motor", help="lecture whose solution is executed")
    parser.add_argument("--repeats", type=int, default=3, help="runs per mode (alternating)")
    parser.add_argument("--fairness", action="store_true", help="CPU share beside a spinning kernel")
    args = parser.parse_args()
    if args.fairness:
        fairness(args.repeats)
        return
    c = load(REPO / "course")
    notebook = c.notebook(c.source, args.lecture).read_bytes()
    package = kernel_package()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}; {args.lecture}, {args.repeats} runs per mode, alternating")
    times = {True: [], False: []}
    for _ in range(args.repeats):
        for sandbox in (True, False):
            job = Job(args.lecture, "bench", notebook, package=package, config=execution_config(c),
                      preprocessors=execute_preprocessors(c), sandbox=sandbox)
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
