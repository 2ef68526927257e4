"""What judging test cells outside the kernel costs (tsidedu.instructor.verdict).

Three ratios, printed side by side (medians of repeats; the machine may be busy, so read
the ratios, not the absolute times):

1. one call of a notebook function: in the kernel itself vs from the grader through the
   channel (unix socket; the kernel's stdin channel as the fallback);
2. a closed-loop simulation (Planar2R, computed torque, 1 s at 1 ms): in the kernel vs in the
   grader calling the student's policy once per step through the channel;
3. a whole lecture's grading (``course/submitted/perfect``, sandboxed): nbgrader's execute
   with every cell in the kernel (RobustExecute) vs VerdictExecute.

    .venv/bin/python benchmarks/verdict.py [--repeat 3] [--lectures 01_dc_motor 04_computed_torque]
"""
import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from jupyter_client.manager import start_new_kernel

from tsidedu.instructor.execute import EXECUTE_PREPROCESSORS, Job, execute_submission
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
        for name in ("tsidedu.instructor.execute.RobustExecute", "tsidedu.instructor.verdict.VerdictExecute"):
            pre = tuple(name if p.endswith("RobustExecute") else p for p in EXECUTE_PREPROCESSORS)
            times, score = [], None
            for _ in range(repeat):
                t = time.perf_counter()
                r = execute_submission(Job(lecture, "perfect", nb, config=config, preprocessors=pre))
                times.append(time.perf_counter() - t)
                score = (sum(s for _, s, _ in r.scores), sum(p for *_, p in r.scores), r.why)
            out[(lecture, name.rsplit(".", 1)[1])] = (statistics.median(times), score)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--lectures", nargs="*", default=["01_dc_motor", "04_computed_torque"])
    args = parser.parse_args(argv)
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
