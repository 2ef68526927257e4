"""Grading time per submission with and without the kernel sandbox, side by side.

    .venv/bin/python benchmarks/sandbox.py [--lecture 01_dc_motor] [--repeats 3]

Executes the lecture's solution (answers filled in, as a perfect student submits it) through
``tsidedu.instructor.execute.execute_submission`` -- the step ``tsidedu grade`` runs per
submission -- alternately sandboxed (bubblewrap, grading user, hard limits) and with
``sandbox=False`` (the same limits, no bwrap/setpriv), and prints the medians and their ratio.
Nothing is asserted.
"""
import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main():
    sys.path.insert(0, str(REPO))
    from tsidedu.instructor.course import execute_preprocessors, execution_config, load
    from tsidedu.instructor.edition import kernel_package
    from tsidedu.instructor.execute import Job, execute_submission

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lecture", default="01_dc_motor", help="lecture whose solution is executed")
    parser.add_argument("--repeats", type=int, default=3, help="runs per mode (alternating)")
    args = parser.parse_args()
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
