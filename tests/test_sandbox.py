"""The sandboxed kernel manager itself: an interrupt reaches the kernel inside bubblewrap.

(The whole grading sandbox is attacked through the real pipeline in tests/test_adversarial.py.)
"""
import time

import pytest
from jupyter_client.blocking import BlockingKernelClient
from jupyter_core.utils import run_sync

from tsidedu.instructor import sandbox

pytestmark = pytest.mark.slow     # a kernel inside bubblewrap


@pytest.fixture
def kernel(tmp_path):
    try:
        sandbox.check()
    except sandbox.SandboxUnavailable as exc:
        pytest.skip(f"no sandbox here: {exc}")
    tmp_path.chmod(0o777)
    km = sandbox.SandboxedKernelManager(kernel_name="python3")
    run_sync(km.start_kernel)(cwd=str(tmp_path))
    kc = BlockingKernelClient(parent=km)         # alive while its process is (no heartbeat under load)
    kc.load_connection_info(km.get_connection_info(session=False))
    kc.start_channels()
    try:
        kc.wait_for_ready(timeout=60)
        yield km, kc
    finally:
        kc.stop_channels()
        run_sync(km.shutdown_kernel)(now=True)


def reply_to(kc, msg_id, timeout):
    end = time.monotonic() + timeout
    while True:
        reply = kc.get_shell_msg(timeout=max(0.0, end - time.monotonic()))
        if reply["parent_header"].get("msg_id") == msg_id:
            return reply["content"]


def test_interrupt_breaks_an_endless_loop_and_keeps_the_notebook_state(kernel):
    km, kc = kernel
    assert reply_to(kc, kc.execute("answer = 42"), 30)["status"] == "ok"
    loop = kc.execute("while True:\n    pass")
    time.sleep(1.0)
    run_sync(km.interrupt_kernel)()           # a signal would reach bwrap, not the kernel: the control channel
    content = reply_to(kc, loop, 10)
    assert content["status"] == "error" and content["ename"] == "KeyboardInterrupt"
    check = kc.execute("assert answer == 42")
    assert reply_to(kc, check, 30)["status"] == "ok"


def test_the_kernel_runs_one_blas_thread(kernel):
    """A grading worker is one core: the kernel's OpenBLAS (numpy's own copy) must not start a
    thread per core (here it would run 2, as it does outside the sandbox on this machine)."""
    _, kc = kernel
    code = ("import ctypes, glob, os, numpy\n"
            "blas = ctypes.CDLL(glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, 'numpy.libs',"
            " 'libscipy_openblas*.so'))[0])\n"
            "threads = blas.scipy_openblas_get_num_threads64_()")
    reply = kc.execute_interactive(code, timeout=60, output_hook=lambda m: None, user_expressions={"t": "threads"})
    assert reply["content"]["status"] == "ok", reply["content"]
    assert reply["content"]["user_expressions"]["t"]["data"]["text/plain"] == "1"


def test_each_kernel_has_a_cpu_group_of_its_own(kernel):
    """As root with a writable cgroup file system, the kernel's processes are in a CPU group of equal
    weight (so a kernel spinning many threads gets one kernel's share); the group goes with the kernel."""
    km, _ = kernel
    group = km._group
    if group is None:
        pytest.skip("no writable cgroup cpu controller here (or not root)")
    pid = km.provisioner.process.pid
    with open(f"/proc/{pid}/cgroup") as f:
        lines = f.read().splitlines()
    assert any(line.endswith("/" + group.rsplit("/", 1)[1]) for line in lines), lines
    with open(f"{group}/cgroup.procs") as f:
        assert str(pid) in f.read().split()
    run_sync(km.shutdown_kernel)(now=True)
    assert not sandbox.os.path.exists(group)
