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
    # stop_on_error=False: the KeyboardInterrupt does not make ipykernel abort the requests that follow
    # (it aborts those that reach its shell thread before it finishes the error: a race under load)
    loop = kc.execute("while True:\n    pass", stop_on_error=False)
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


# --- the job's kernel supervisor (root): plain, bounded commands only -----------------------------

@pytest.fixture
def supervisor(tmp_path):
    import os

    from tsidedu.instructor.supervisor import KernelSupervisor

    if os.geteuid() != 0:
        pytest.skip("the kernel supervisor runs as root")
    work = tmp_path / "work"
    work.mkdir()
    sup = KernelSupervisor(tmp_path, work, (os.geteuid(), os.getegid()), sandbox.SandboxedKernelManager())
    try:
        yield sup
    finally:
        sup.close()


def _command(sup, op, kernel="k1"):
    import json

    return sup.command(json.dumps({"op": op, "kernel": kernel}).encode())


def _connection(folder, **change):
    import json

    from jupyter_client.connect import write_connection_file

    path = folder / "connection.json"
    write_connection_file(str(path), ip=str(folder / "kernel"), transport="ipc", key=b"k" * 32)
    info = {**json.loads(path.read_text()), **change}
    path.write_text(json.dumps(info))
    return path


def test_the_supervisor_makes_a_kernel_folder_for_the_verdict_group(supervisor):
    import os
    import stat as st

    folder = _command(supervisor, "open")["ok"]
    mode = os.stat(folder)
    assert os.path.dirname(folder) == os.path.join(supervisor.jobdir, "kernels")
    assert st.S_IMODE(mode.st_mode) == 0o2770 and mode.st_gid == os.getegid()
    assert sandbox.KERNEL_UIDS[0] <= mode.st_uid < sum(sandbox.KERNEL_UIDS)
    assert "error" in _command(supervisor, "open")          # once per name


@pytest.mark.parametrize("bad, why", [
    ("link", "not a link"), ("tcp", "transport must be ipc"), ("outside", "in its own folder"),
    ("unsigned", "hmac-sha256"), ("extra", "only a kernel's connection fields"), ("big", "at most 4096 bytes")])
def test_the_supervisor_refuses_a_connection_file_it_cannot_trust(supervisor, tmp_path, bad, why):
    from pathlib import Path

    folder = Path(_command(supervisor, "open")["ok"])
    if bad == "link":
        target = _connection(tmp_path)                      # a valid file elsewhere, linked in
        (folder / "connection.json").symlink_to(target)
    else:
        change = {"tcp": {"transport": "tcp"}, "outside": {"ip": str(tmp_path / "kernel")},
                  "unsigned": {"signature_scheme": "hmac-md5"}, "extra": {"argv": ["/bin/sh"]},
                  "big": {"kernel_name": "x" * 5000}}[bad]
        _connection(folder, **change)
    reply = _command(supervisor, "start")
    assert why in reply.get("error", ""), reply
    assert _command(supervisor, "poll") == {"ok": None}      # nothing was started


def test_the_supervisor_refuses_unknown_commands_long_lines_and_too_many_kernels(supervisor):
    import socket

    from tsidedu.instructor.supervisor import MAX_KERNELS, MAX_LINE

    assert "unknown op 'exec'" in _command(supervisor, "exec")["error"]
    assert "named k<number>" in _command(supervisor, "open", "../etc")["error"]
    assert "no kernel 'k7'" in _command(supervisor, "start", "k7")["error"]
    assert "error" in supervisor.command(b'{"op": "open", "kernel": "k1", "argv": ["/bin/sh"]}')
    for k in range(1, MAX_KERNELS + 1):
        assert "ok" in _command(supervisor, "open", f"k{k}")
    assert f"at most {MAX_KERNELS} kernels" in _command(supervisor, "open", f"k{MAX_KERNELS + 1}")["error"]
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:      # through the socket itself
        s.connect(supervisor.path)
        reader = s.makefile("rb")
        s.sendall(b'{"op": "poll", "kernel": "k1"}\n')
        assert reader.readline() == b'{"ok": null}\n'
        s.sendall(b"x" * (MAX_LINE + 1))                   # no newline within the bound
        assert f"at most {MAX_LINE} bytes".encode() in reader.readline()
        assert reader.readline() == b""                    # and the connection is closed


@pytest.mark.slow
def test_a_link_left_by_a_dead_kernel_is_not_followed_and_nothing_of_the_job_is_left(tmp_path):
    """The working folder is given to the restarted kernel without following the links the last one left
    (root once changed their targets' owner), and no process of the job outlives it."""
    import os

    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    from tsidedu.instructor import bundle, withhold
    from tsidedu.instructor.execute import Job, execute_submission

    try:
        sandbox.check()
    except sandbox.SandboxUnavailable as exc:
        pytest.skip(f"no sandbox here: {exc}")
    target = tmp_path / "roots-file"
    target.write_text("root's")
    owner = os.stat(target).st_uid
    nb = new_notebook(cells=[new_code_cell(f"import os\nos.symlink({str(target)!r}, 'link')\nprint(os.getcwd())"),
                             new_code_cell("os._exit(1)"), new_code_cell("import os\nprint(sorted(os.listdir('.')))")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    lecture = "02_second_order"                 # a job carries a lecture's bundle (its withheld package)
    job = Job(lecture, "s", nbformat.writes(nb).encode(),
              bundle=bundle.build(lecture, withhold.SOLUTIONS, {"Execute": {"timeout": 120}}),
              preprocessors=("tsidedu.instructor.preprocessors.RobustExecute",))
    result = execute_submission(job)
    assert result.why == "", result.why
    cells = nbformat.reads(result.notebook.decode(), as_version=4).cells
    assert cells[1].outputs[0]["ename"] == "DeadKernelError"          # the kernel was restarted ...
    assert "['link']" in cells[2].outputs[0]["text"]                   # ... on the folder holding the link
    assert os.stat(target).st_uid == owner and target.read_text() == "root's"
    job_folder = cells[0].outputs[0]["text"].strip().rsplit("/work/", 1)[0]
    assert not os.path.exists(job_folder)
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if job_folder.encode() in f.read():
                    left.append(pid)
        except OSError:
            continue
    assert left == []


@pytest.mark.parametrize("command, code", [(["true"], 0), (["sh", "-c", "sleep 0.2; exit 3"], 3)])
def test_a_child_is_waited_for_by_its_exit_not_by_sleeping_between_looks(monkeypatch, command, code):
    """The job's hand-overs to its children (the verdict process, a killed kernel) do not sleep between
    looks at them, as :meth:`subprocess.Popen.wait` with a timeout does."""
    import subprocess

    proc = subprocess.Popen(command)
    monkeypatch.setattr(time, "sleep", lambda seconds: pytest.fail(f"slept {seconds} s"))
    assert sandbox.wait_exit(proc, 30) == code
    assert sandbox.wait_exit(proc, 30) == code                     # and again, once reaped


def test_waiting_for_a_child_ends_at_its_timeout():
    import subprocess

    proc = subprocess.Popen(["sleep", "30"])
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            sandbox.wait_exit(proc, 0.2)
        assert proc.poll() is None
    finally:
        proc.kill()
        proc.wait()


#: in a sandbox: where matplotlib took its font list from (its own log), and whether the list can be changed
FONT_PROBE = """
import logging, os
logging.basicConfig(level=logging.DEBUG, format="%(message)s")
import matplotlib.font_manager as fm
name = f"/tmp/matplotlib/fontlist-v{fm.FontManager.__version__}.json"
print("writable:", os.access(name, os.W_OK), "fonts:", len(fm.fontManager.ttflist) > 0)
"""


def test_a_sandbox_reads_the_font_list_built_once_and_cannot_change_it(tmp_path):
    """The font list :func:`~tsidedu.instructor.fonts.font_list` built is what matplotlib loads in the sandbox
    (it scans no fonts), read-only there, while its folder stays matplotlib's own (writable)."""
    import os
    import subprocess
    import sys

    from tsidedu.instructor import fonts

    try:
        sandbox.check()
    except sandbox.SandboxUnavailable as exc:
        pytest.skip(f"no sandbox here: {exc}")
    tmp_path.chmod(0o755)
    listed = fonts.font_list(tmp_path)
    assert listed is not None and listed.name.startswith("fontlist-v")
    ids = sandbox.kernel_ids() if os.geteuid() == 0 else None
    env = {"PATH": os.environ["PATH"], "HOME": "/tmp", "MPLCONFIGDIR": sandbox.MATPLOTLIB_DIR, "MPLBACKEND": "Agg"}
    limits = dict(memory=4 * 2**30, processes=64, file_size=2**26, cpu_seconds=60)
    runs = {}
    for given in (listed, None):
        cmd = sandbox.sandbox_command([sys.executable, "-c", FONT_PROBE], cwd=tmp_path, binds=[], package=None,
                                      ids=ids, limits=limits, tmp_size=2**26, font_list=given)
        runs[given] = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
        assert runs[given].returncode == 0, runs[given].stderr[-2000:]
    seeded, fresh = runs[listed], runs[None]
    assert f"Using fontManager instance from /tmp/matplotlib/{listed.name}" in seeded.stderr
    assert "generated new fontManager" not in seeded.stderr
    assert "writable: False fonts: True" in seeded.stdout
    assert "generated new fontManager" in fresh.stderr and "writable: True fonts: True" in fresh.stdout


@pytest.mark.slow
def test_a_grading_job_gives_its_kernels_the_font_list():
    """Through a real job (the verdict process, the supervisor): the kernel loads the job's font list."""
    import os

    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    from tsidedu.instructor import bundle, withhold
    from tsidedu.instructor.execute import Job, execute_submission

    if os.geteuid() != 0:
        pytest.skip("the verdict process and its supervisor run for root only")
    try:
        sandbox.check()
    except sandbox.SandboxUnavailable as exc:
        pytest.skip(f"no sandbox here: {exc}")
    nb = new_notebook(cells=[new_code_cell(FONT_PROBE.replace('format="%(message)s"', 'format="%(message)s", '
                                                              'stream=__import__("sys").stdout'))])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    lecture = "02_second_order"
    job = Job(lecture, "s", nbformat.writes(nb).encode(),
              bundle=bundle.build(lecture, withhold.SOLUTIONS, {"Execute": {"timeout": 120}}),
              preprocessors=("tsidedu.instructor.preprocessors.RobustExecute",))
    result = execute_submission(job)
    assert result.why == "", result.why
    outputs = nbformat.reads(result.notebook.decode(), as_version=4).cells[0].outputs
    text = "".join(out.get("text", "") for out in outputs)
    assert "Using fontManager instance from /tmp/matplotlib/fontlist-v" in text, text[-2000:]
    assert "writable: False fonts: True" in text, text[-2000:]
