"""What judging test cells outside the kernel costs (tsidedu.instructor.verdict).

Three ratios, printed side by side (medians of repeats; the machine may be busy, so read
the ratios, not the absolute times):

1. one call of a notebook function: in the kernel itself vs from the grader through the
   channel (unix socket; the kernel's stdin channel as the fallback);
2. a closed-loop simulation (Planar2R, computed torque, 1 s at 1 ms): in the kernel vs in the
   grader calling the student's policy once per step through the channel;
3. a whole lecture's grading (``course/submitted/perfect``, sandboxed): nbgrader's execute
   with every cell in the kernel (RobustExecute) vs VerdictExecute.

``--memory`` instead measures what a flooding kernel costs the grader: in a fresh process,
the grader's end reads frames from a unix socket (``recv_frame``, then ``loads`` and
``decode`` as a test cell's reply is read) and the peak resident memory above the start is
printed per kind of frame, with the frame's size (the kernel may send at most
``MAX_MESSAGE`` bytes).

    .venv/bin/python benchmarks/verdict.py [--repeat 3] [--lectures 01_dc_motor 04_computed_torque]
    .venv/bin/python benchmarks/verdict.py --memory
"""
import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from jupyter_client.manager import start_new_kernel

from tsidedu.instructor.execute import Job, execute_submission
from tsidedu.instructor.preprocessors import EXECUTE_PREPROCESSORS
from tsidedu.instructor.verdict import KernelPeer

REPO = Path(__file__).resolve().parents[1]
SETUP = """
import time, numpy as np
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate
from tsidedu.control import computed_torque
arm = Planar2R(payload=2.5)
def f(x):
    return x
def make_policy(model):
    def policy(t, q, v):
        return computed_torque(model.M(q), model.h(q, v), q, v, np.zeros(2), np.zeros(2), np.zeros(2),
                               np.full(2, 400.0), np.full(2, 40.0))
    return policy
def timed(fn, n):
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n
"""


def _kernel_value(kc, expression):
    reply = kc.execute_interactive(f"_bench = {expression}", timeout=600, output_hook=lambda m: None,
                                   user_expressions={"v": "_bench"})
    return float(reply["content"]["user_expressions"]["v"]["data"]["text/plain"])


def channel_costs(repeat, calls=300):
    import numpy as np

    from tsidedu.robots import Planar2R
    from tsidedu.sim import simulate

    km, kc = start_new_kernel(kernel_name="python3")
    try:
        kc.execute_interactive(SETUP, timeout=120)
        info = km.get_connection_info(session=False)
        rows = {"call in kernel": [], "call via socket": [], "call via stdin": [],
                "simulation in kernel": [], "simulation in grader": []}
        for _ in range(repeat):
            rows["call in kernel"].append(_kernel_value(kc, f"timed(lambda: f(np.zeros(6)), {calls})"))
            for name, workdir in (("call via socket", os.getcwd()), ("call via stdin", None)):
                peer = KernelPeer(info, time.monotonic() + 600, workdir)
                peer.start()
                fn = peer.namespace(["f"])["f"]
                t = time.perf_counter()
                for _ in range(calls):
                    fn(np.zeros(6))
                rows[name].append((time.perf_counter() - t) / calls)
                peer.stop()
            rows["simulation in kernel"].append(_kernel_value(
                kc, "timed(lambda: simulate(arm, make_policy(arm), np.array([0.3, 0.2]), np.zeros(2), 1.0), 1)"))
            peer = KernelPeer(info, time.monotonic() + 600, os.getcwd())
            peer.start()
            make_policy = peer.namespace(["make_policy"])["make_policy"]
            arm = Planar2R(payload=2.5)
            t = time.perf_counter()
            simulate(arm, make_policy(arm), np.array([0.3, 0.2]), np.zeros(2), 1.0)
            rows["simulation in grader"].append(time.perf_counter() - t)
            peer.stop()
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)
    return {k: statistics.median(v) for k, v in rows.items()}


def lecture_times(lectures, repeat):
    config = {"Execute": {"timeout": 300, "kernel_name": "python3", "startup_timeout": 120,
                          "extra_arguments": ["--HistoryManager.hist_file=:memory:",
                                              "--IPKernelApp.exec_lines=import tsidedu.grading"]}}
    out = {}
    for lecture in lectures:
        nb = (REPO / "course" / "submitted" / "perfect" / lecture / f"{lecture}.ipynb").read_bytes()
        for name in ("tsidedu.instructor.preprocessors.RobustExecute",
                     "tsidedu.instructor.preprocessors.VerdictExecute"):
            pre = (name, *EXECUTE_PREPROCESSORS[1:])
            times, score = [], None
            for _ in range(repeat):
                t = time.perf_counter()
                r = execute_submission(Job(lecture, "perfect", nb, config=config, preprocessors=pre))
                times.append(time.perf_counter() - t)
                score = (sum(s for _, s, _ in r.scores), sum(p for *_, p in r.scores), r.why)
            out[(lecture, name.rsplit(".", 1)[1])] = (statistics.median(times), score)
    return out


FLOODS = {   # kind -> (frame text of about `mib` MiB, how many frames, mib): what a kernel may send
    "3 frames of a 32 MiB list of numbers": (lambda size: "[" + "0.5," * (size // 4 - 1) + "0.5]", 3, 32),
    "a 16 MiB list of numbers": (lambda size: "[" + "0.5," * (size // 4 - 8) + "0.5]", 1, 16),
    "a 16 MiB list of empty dicts": (lambda size: "[" + "{}," * (size // 3 - 8) + "{}]", 1, 16),
    "a 16 MiB string": (lambda size: '"' + "x" * (size - 64) + '"', 1, 16),
    "a 11 MiB float array (15 MiB frame)": (None, 1, 11),
}


def _flood_child(kind):
    """In a fresh process: peak RSS (MiB) above the start while the grader's end reads ``kind``'s frames.

    The kernel's end is a forked process of its own, so only the reading side is measured.
    """
    import resource
    import socket

    import numpy as np

    from tsidedu.grading import peer

    make, count, mib = FLOODS[kind]
    grader, kernel = socket.socketpair()
    if os.fork() == 0:                                     # the kernel: build and send, then leave
        grader.close()
        text = peer.encode(np.zeros(mib * 2**20 // 8), id, "kernel") if make is None else make(mib * 2**20)
        for _ in range(count):
            peer.send_frame(kernel, text)
        os._exit(0)
    kernel.close()
    start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    outcome, size = "accepted", 0
    for _ in range(count):
        try:
            text = peer.recv_frame(grader)
            size = len(text)
            peer.decode(text, lambda tag: None)
            del text
        except peer.ChannelError as error:
            outcome = "refused: " + str(error)[:70]
            break
    grader.close()                                       # a kernel still sending stops
    os.wait()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{peak - start:.0f} {size / 2**20:.1f} {outcome}")


def flood_memory():
    """Run :func:`_flood_child` for each kind in its own process and print the table."""
    import subprocess

    print(f"{'what the kernel sends':<40}{'read MiB':>10}{'grader +MiB':>13}   outcome")
    for kind in FLOODS:
        out = subprocess.run([sys.executable, __file__, "--flood-child", kind], capture_output=True, text=True,
                             check=True).stdout.split(maxsplit=2)
        print(f"{kind:<40}{out[1]:>10}{out[0]:>13}   {out[2].strip()}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--lectures", nargs="*", default=["01_dc_motor", "04_computed_torque"])
    parser.add_argument("--memory", action="store_true", help="measure the grader's memory under a flood")
    parser.add_argument("--flood-child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.flood_child:
        _flood_child(args.flood_child)
        return 0
    if args.memory:
        flood_memory()
        return 0
    os.chdir(tempfile.mkdtemp(prefix="tsidedu-bench-"))
    costs = channel_costs(args.repeat)
    base = costs["call in kernel"]
    print(f"{'one call of f(np.zeros(6))':<34}{'seconds':>12}{'ratio':>10}")
    for name in ("call in kernel", "call via socket", "call via stdin"):
        print(f"  {name:<32}{costs[name]:>12.2e}{costs[name] / base:>10.1f}")
    base = costs["simulation in kernel"]
    print(f"{'closed loop, 1000 steps':<34}{'seconds':>12}{'ratio':>10}")
    for name in ("simulation in kernel", "simulation in grader"):
        print(f"  {name:<32}{costs[name]:>12.2f}{costs[name] / base:>10.2f}")
    print(f"  per step through the channel: "
          f"{(costs['simulation in grader'] - costs['simulation in kernel']) / 1000:.2e} s")
    times = lecture_times(args.lectures, args.repeat)
    print(f"{'whole lecture (perfect, sandboxed)':<34}{'RobustExecute':>15}{'VerdictExecute':>16}{'ratio':>8}"
          f"   scores")
    for lecture in args.lectures:
        (a, sa), (b, sb) = times[(lecture, "RobustExecute")], times[(lecture, "VerdictExecute")]
        print(f"  {lecture:<32}{a:>14.1f}s{b:>15.1f}s{b / a:>8.2f}   {sa[0]:g}/{sa[1]:g} vs {sb[0]:g}/{sb[1]:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
