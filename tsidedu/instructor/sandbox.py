"""The grading kernel's sandbox: bubblewrap, an unprivileged user, hard resource limits.

:class:`SandboxedKernelManager` is a jupyter_client kernel manager: every kernel an execute
preprocessor starts through it (nbclient's ``kernel_manager_class``; :class:`RobustExecute
<tsidedu.instructor.preprocessors.RobustExecute>` and its subclasses use it by default) runs as

    bwrap --unshare-all --die-with-parent --new-session  (mounts below)
      prlimit --as=M:M --nproc=P:P --fsize=F:F --cpu=C:C --core=0:0
        setpriv --reuid=UID --regid=tsidedu-grader --clear-groups
                --inh-caps=-all --bounding-set=-all --no-new-privs
          python -m ipykernel_launcher -f CONNECTION_FILE

- **Files.** Read-only: ``/usr`` (and the ``/bin``, ``/lib``, ``/lib64``, ``/etc`` system
  folders), the Python installation and the virtual environment, and the package the kernel
  imports -- a read-only copy (``package``, put first on ``PYTHONPATH``), never the repository --
  and matplotlib's font list, built once by the grader (:mod:`~tsidedu.instructor.fonts`).
  Writable: the notebook's working folder (``cwd``) and a private ``/tmp`` (a tmpfs of
  ``tmp_size`` bytes). Nothing else exists in the sandbox: not the repository, ``solutions/``,
  the gradebook, ``submitted/``, other students' folders, ``/root`` or ``/home``.
- **Processes.** Its own PID namespace and a fresh ``/proc`` (the grader's processes are
  invisible); ``--die-with-parent``: when the kernel manager kills the kernel (shutdown,
  restart) every process the notebook started dies with it, ``setsid`` or not.
- **Network.** Its own network namespace (loopback only). The kernel talks to the grader
  over ZMQ's ``ipc`` transport, unix sockets in a private folder bound into the sandbox, so
  no TCP port is opened and ipykernel's "running over TCP without encryption" warning is moot.
- **Limits.** Hard = soft, set before the user switch, so the notebook cannot raise them:
  address space ``memory`` bytes, ``processes`` (threads count), ``file_size``
  bytes per file, ``cpu_seconds`` of CPU time, no core dumps.
- **User.** A uid of its own per kernel (:data:`KERNEL_UIDS`, no capabilities, ``no_new_privs``)
  in the group of ``user`` (a system account without login, created by :func:`grader_user` when
  missing and run as root): the process limit, counted per uid, is the kernel's alone. Without
  root, bwrap maps the caller's own user in a user namespace.

- **CPU share.** As root, each kernel runs in a CPU control group of its own (cgroup v1
  ``cpu.shares`` or v2 ``cpu.weight``, :func:`cpu_group`), all of equal weight: a kernel that
  spins many threads or processes gets one kernel's share of the cores, not one per thread,
  so the kernel graded next to it keeps its pace.

Interrupts go over the control channel (``interrupt_request``): bwrap does not forward SIGINT.
With ``sandbox = False`` (``tsidedu grade --unsafe-no-sandbox``, a trusted class) the kernel
keeps the limits but runs as the grader's user with the grader's files in reach.
"""
from __future__ import annotations

import contextlib
import os
import pwd
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import zmq
from jupyter_client.manager import AsyncKernelManager
from traitlets import Bool, Dict, Integer, Unicode

__all__ = ["SandboxedKernelManager", "GRADER_USER", "SandboxUnavailable", "check", "grader_user", "wait_exit",
           "INSTALL_HELP", "bounded_messages", "kernel_environment", "give", "sandbox_command"]

GRADER_USER = "tsidedu-grader"
KERNEL_UIDS = (2_000_000_000, 1_000_000)   # first uid and count of the per-kernel uids (no passwd entry)
BWRAP = "/usr/bin/bwrap"
INSTALL_HELP = ("install bubblewrap (Debian/Ubuntu: `apt-get install bubblewrap`) and grade as root, "
                f"which creates the system user {GRADER_USER!r} on first use (or create it: "
                f"`useradd --system --user-group --no-create-home --shell /usr/sbin/nologin {GRADER_USER}`); "
                "for a trusted class only: `tsidedu grade --unsafe-no-sandbox`")
SANDBOX_HOME = "/tmp"          # HOME, IPython and matplotlib folders live in the private /tmp
MATPLOTLIB_DIR = f"{SANDBOX_HOME}/matplotlib"     # MPLCONFIGDIR in the sandbox
PACKAGE_MOUNT = "/opt/tsidedu"  # the read-only package copy, first on PYTHONPATH
#: one BLAS/OpenMP thread per kernel: a grading worker is one core (two kernels of 2-thread OpenBLAS
#: on 2 cores spin against each other), and one thread sums in one order on every worker
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
SYSTEM = ("/usr", "/etc", "/bin", "/lib", "/lib64", "/sbin")
#: (cgroup root holding the kernels' CPU groups, weight file, the default weight there) for cgroup v1 and v2:
#: each kernel's group sits at the root, weighted as one ordinary process
CPU_GROUPS = (("/sys/fs/cgroup/cpu", "cpu.shares", "1024"), ("/sys/fs/cgroup", "cpu.weight", "100"))


class SandboxUnavailable(RuntimeError):
    """The kernel sandbox cannot run on this machine; the message says how to install it."""


def grader_user(name=GRADER_USER, create=True, role="grading kernels run as"):
    """``(uid, gid)`` of the grading user, created as a system account if missing (root only)."""
    try:
        entry = pwd.getpwnam(name)
    except KeyError:
        if not create or os.geteuid() != 0:
            raise SandboxUnavailable(f"the grading user {name!r} does not exist; {INSTALL_HELP}") from None
        subprocess.run(["useradd", "--system", "--user-group", "--no-create-home", "--home-dir", "/nonexistent",
                        "--shell", "/usr/sbin/nologin", name], check=True, capture_output=True)
        print(f"created the system user {name!r} that {role}", flush=True)
        entry = pwd.getpwnam(name)
    if entry.pw_uid == 0:
        raise SandboxUnavailable(f"the grading user {name!r} must not be root")
    return entry.pw_uid, entry.pw_gid


def kernel_ids(user=GRADER_USER):
    """``(uid, gid)`` of a new kernel: a uid of its own from :data:`KERNEL_UIDS`, the grading user's group.

    A uid per kernel keeps the process limit (per uid in Linux) of one sandbox from starving another.
    """
    return KERNEL_UIDS[0] + secrets.randbelow(KERNEL_UIDS[1]), grader_user(user)[1]


def check(user=GRADER_USER):
    """Raise :class:`SandboxUnavailable` unless a sandboxed process can start here.

    Runs ``/bin/true`` through the same bwrap/prlimit/setpriv chain as a kernel.
    """
    if not os.access(BWRAP, os.X_OK):
        raise SandboxUnavailable(f"the grading sandbox needs {BWRAP}: {INSTALL_HELP}")
    for tool in ("prlimit", "setpriv"):
        if shutil.which(tool) is None:
            raise SandboxUnavailable(f"the grading sandbox needs `{tool}` (util-linux): {INSTALL_HELP}")
    ids = kernel_ids(user) if os.geteuid() == 0 else None
    with tempfile.TemporaryDirectory(prefix="tsidedu-check-") as tmp:
        cmd = sandbox_command(["/bin/true"], cwd=tmp, binds=[], package=None, ids=ids,
                              limits=dict(memory=2**30, processes=16, file_size=2**20, cpu_seconds=10),
                              tmp_size=2**20)
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        raise SandboxUnavailable(f"bubblewrap cannot start a sandbox here ({proc.stderr.strip()[:200]}): "
                                 f"{INSTALL_HELP}")


def sandbox_command(cmd, cwd, binds, package, ids, limits, tmp_size, read_only=(), font_list=None):
    """The bwrap/prlimit/setpriv command line that runs ``cmd`` sandboxed (see the module docstring).

    ``package``: the ``tsidedu`` folder the kernel imports (bound read-only), or None;
    ``binds``: extra folders bound writable at the same path (the ipc socket folder);
    ``read_only``: folders bound read-only at the same path;
    ``ids``: ``(uid, gid)`` to switch to, or None (not root: bwrap's user namespace);
    ``font_list``: matplotlib's font list (:func:`tsidedu.instructor.fonts.font_list`), bound
    read-only into the sandbox's matplotlib folder (which stays writable), or None.
    """
    # every namespace; as root not the user namespace, in which the grading user would not exist
    spaces = ["--unshare-all"] if ids is None else ["--unshare-ipc", "--unshare-pid", "--unshare-net",
                                                    "--unshare-uts", "--unshare-cgroup-try"]
    args = [BWRAP, *spaces, "--die-with-parent", "--new-session", "--proc", "/proc", "--dev", "/dev"]
    for path in SYSTEM:
        if os.path.islink(path):
            args += ["--symlink", os.readlink(path), path]
        elif os.path.isdir(path):
            args += ["--ro-bind", path, path]
    # the private /tmp first: a Python or venv that lives under /tmp is bound on top of it, not hidden by it
    args += ["--perms", "01777", "--size", str(tmp_size), "--tmpfs", "/tmp"]
    if font_list is not None:
        args += ["--perms", "01777", "--dir", MATPLOTLIB_DIR,
                 "--ro-bind", str(font_list), f"{MATPLOTLIB_DIR}/{Path(font_list).name}"]
    prefixes = sorted(p for p in {sys.base_prefix, sys.prefix, *_python_roots()}
                      if not any(p.startswith(s + "/") for s in SYSTEM))
    args += _parents(prefixes)
    for prefix in prefixes:
        args += ["--ro-bind", prefix, prefix]
    args += ["--setenv", "JPY_PARENT_PID", "1"]   # its parent is bwrap's init: no parent poller, no banner
    mounts = [str(p) for p in [*binds, cwd]]
    args += _parents([*mounts, *map(str, read_only), *([f"{PACKAGE_MOUNT}/tsidedu"] if package is not None else [])])
    if package is not None:
        args += ["--ro-bind", str(package), f"{PACKAGE_MOUNT}/tsidedu"]
    for path in read_only:
        args += ["--ro-bind", str(path), str(path)]
    for path in mounts:
        args += ["--bind", path, path]
    args += ["--chdir", str(cwd), "--"]
    args += ["prlimit", f"--as={limits['memory']}:{limits['memory']}",
             f"--nproc={limits['processes']}:{limits['processes']}",
             f"--fsize={limits['file_size']}:{limits['file_size']}",
             f"--cpu={limits['cpu_seconds']}:{limits['cpu_seconds']}", "--core=0:0", "--"]
    if ids is not None:
        args += ["setpriv", f"--reuid={ids[0]}", f"--regid={ids[1]}", "--clear-groups",
                 "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--"]
    return args + list(cmd)


def cpu_group(name):
    """A new CPU control group ``name`` for one kernel, weighted as one process at the root, or None.

    All of a kernel's threads and processes share that one weight, so a kernel that spins
    many of them competes as one process. Needs root and a writable cgroup file system with
    the cpu controller (v1, or v2 with ``cpu`` in ``cgroup.controllers``); elsewhere kernels
    share the CPU as plain processes.
    """
    if os.geteuid() != 0:
        return None
    for root, weight, value in CPU_GROUPS:
        if not os.path.isdir(root) or (weight == "cpu.weight" and "cpu" not in _read(
                os.path.join(root, "cgroup.controllers")).split()):
            continue
        try:
            if weight == "cpu.weight":
                with open(os.path.join(root, "cgroup.subtree_control"), "w") as f:
                    f.write("+cpu")
            _remove_stale(root)
            group = os.path.join(root, name)
            os.mkdir(group)
            with open(os.path.join(group, weight), "w") as f:
                f.write(value)
            return group
        except OSError:
            continue
    return None


def _remove_stale(root):
    """Remove the empty kernel groups of grading processes that are gone (killed before their clean-up)."""
    for entry in os.listdir(root):
        parts = entry.split("-")
        if entry.startswith("tsidedu-kernel-") and len(parts) == 4 and parts[2].isdigit() \
                and not os.path.exists(f"/proc/{parts[2]}"):
            with contextlib.suppress(OSError):
                os.rmdir(os.path.join(root, entry))


def _read(path):
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return ""


def in_group(cmd, group):
    """``cmd`` started inside the CPU control group ``group`` (the shell joins it, then execs)."""
    if group is None:
        return list(cmd)
    return ["/bin/sh", "-c", 'echo $$ > "$0/cgroup.procs" && exec "$@"', group, *cmd]


def wait_exit(proc, timeout):
    """``proc``'s exit code once it has exited, woken by its exit (a pidfd), not by polling;
    :class:`subprocess.TimeoutExpired` after ``timeout`` seconds.

    :meth:`subprocess.Popen.wait` with a timeout sleeps up to 50 ms between looks (CPython 3.11),
    which a job's core spends idle at every hand-over to a child that has already exited.
    """
    import select

    if proc.poll() is not None:                   # reaped: its pid may be another process's by now
        return proc.returncode
    try:
        fd = os.pidfd_open(proc.pid)              # a zombie's too: readable at once
    except ProcessLookupError:                    # reaped meanwhile by another thread's poll()
        return proc.wait()
    try:
        if not select.select([fd], [], [], timeout)[0]:
            raise subprocess.TimeoutExpired(proc.args, timeout)
    finally:
        os.close(fd)
    return proc.wait()


def remove_group(group):
    """Remove a kernel's CPU group once its processes are gone (a few tries: they exit asynchronously)."""
    import time

    for _ in range(50):
        try:
            os.rmdir(group)
            return
        except FileNotFoundError:
            return
        except OSError:
            time.sleep(0.1)


def _parents(paths):
    """``--dir`` arguments for the parents of mount points, mode 0755 (bwrap would copy a host 0700)."""
    parents = sorted({str(q) for p in paths for q in Path(p).parents if str(q) not in ("/", "/tmp")}, key=len)
    return [arg for parent in parents for arg in ("--perms", "0755", "--dir", parent)]


def _python_roots():
    """Folders the interpreter resolves through symlinks (``.venv/bin/python`` -> a pyenv build)."""
    real = Path(os.path.realpath(sys.executable)).parent.parent
    return [str(real)]


def limits_command(cmd, limits):
    """``prlimit`` alone around ``cmd`` (the unsafe mode keeps the hard limits)."""
    return ["prlimit", f"--as={limits['memory']}:{limits['memory']}",
            f"--nproc={limits['processes']}:{limits['processes']}",
            f"--fsize={limits['file_size']}:{limits['file_size']}",
            f"--cpu={limits['cpu_seconds']}:{limits['cpu_seconds']}", "--core=0:0", "--", *cmd]


class SandboxedKernelManager(AsyncKernelManager):
    """A kernel manager whose kernels run in the bubblewrap sandbox of this module.

    Configurable (``c.SandboxedKernelManager.*``): ``sandbox``, ``package``, ``user``,
    ``memory``, ``processes``, ``file_size``, ``cpu_seconds``, ``tmp_size``, ``cpu_share``.
    With ``supervisor`` set (the unprivileged verdict process of a job run as root,
    :mod:`tsidedu.instructor.runner`), this manager starts nothing itself: its provisioner asks
    the job's :class:`~tsidedu.instructor.supervisor.KernelSupervisor` to start, poll and kill
    the kernel, which builds the sandbox from the job's own settings.
    """

    sandbox = Bool(True, help="run kernels in the bubblewrap sandbox (False: only the limits)").tag(config=True)
    package = Unicode("", help="the copy of the tsidedu package folder the kernel imports, bound read-only "
                               "('': the installed package, bound read-only)").tag(config=True)
    user = Unicode(GRADER_USER, help="the unprivileged user kernels run as (when the grader is root)").tag(config=True)
    memory = Integer(4 * 1024**3, help="bytes of address space per kernel (hard limit)").tag(config=True)
    processes = Integer(512, help="processes and threads of the grading user (hard limit)").tag(config=True)
    file_size = Integer(64 * 1024**2, help="bytes per file the kernel writes (hard limit)").tag(config=True)
    cpu_seconds = Integer(900, help="CPU seconds per kernel (hard limit)").tag(config=True)
    tmp_size = Integer(256 * 1024**2, help="bytes of the kernel's private /tmp").tag(config=True)
    kernel_env = Dict(help="more environment variables for the kernel (the grader's worked-example socket)")
    cpu_share = Bool(True, help="run each kernel in a CPU control group of its own, all of equal weight "
                                "(root and a writable cgroup file system only)").tag(config=True)
    supervisor = Unicode("", help="the unix socket of the job's kernel supervisor ('': start kernels here)"
                         ).tag(config=True)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.transport = "ipc"
        self._socket_dir = self._ids = self._group = self._supervised = None
        bounded_messages(self.context)            # the control socket's replies, unread, queue here

    def limits(self):
        return dict(memory=self.memory, processes=self.processes, file_size=self.file_size,
                    cpu_seconds=self.cpu_seconds)

    @property
    def socket_folder(self):
        """The kernel's private folder (its ipc sockets, the grader's channel sockets), seen at the same
        path inside the sandbox; created on first use, kept across restarts."""
        if self._socket_dir is None:
            if self.supervisor:
                from .supervised import SupervisorClient

                self._supervised = SupervisorClient.shared(self.supervisor).open()
                self._socket_dir = self._supervised.folder
            else:
                self._ids = kernel_ids(self.user) if self.sandbox and os.geteuid() == 0 else None
                self._socket_dir = tempfile.mkdtemp(prefix="tsidedu-kernel-")
                if self._ids is not None:
                    os.chown(self._socket_dir, *self._ids)
            self.ip = os.path.join(self._socket_dir, "kernel")
            self.connection_file = os.path.join(self._socket_dir, "connection.json")
        return self._socket_dir

    def client(self, **kwargs):
        """A client whose sockets refuse oversized messages and queue few (:func:`bounded_messages`)."""
        kc = super().client(**kwargs)
        bounded_messages(kc.context)
        return kc

    async def _async_pre_start_kernel(self, **kw):
        self.socket_folder                        # noqa: B018 - created on first use
        if self._supervised is not None:          # the supervisor builds the sandbox and the command
            self.kernel_id = self.kernel_id or kw.pop("kernel_id", None) or secrets.token_hex(16)
            if self.provisioner is None:
                self.provisioner = self._supervised.provisioner(self)
            return await super()._async_pre_start_kernel(**kw)
        cwd = os.path.realpath(kw.get("cwd") or os.getcwd())
        kw["env"] = kernel_environment(kw.get("env") or os.environ, self.sandbox, self.package, self.user,
                                       self.kernel_env)
        cmd, kw = await super()._async_pre_start_kernel(**kw)
        ids = self._ids
        if ids is not None:
            os.chown(self.connection_file, *ids)
            give(cwd, ids)
        if self.sandbox:
            cmd = sandbox_command(cmd, cwd, [self._socket_dir], self.package or installed_package(), ids,
                                  self.limits(), self.tmp_size)
        else:
            cmd = limits_command(cmd, self.limits())
        if self.cpu_share and self._group is None:
            self._group = cpu_group(f"tsidedu-kernel-{os.getpid()}-{secrets.token_hex(6)}")
        return in_group(cmd, self._group), kw

    async def _async_interrupt_kernel(self):
        """Interrupt over the control channel (a signal would reach bwrap, not the kernel)."""
        if self.has_kernel:
            self._connect_control_socket()
            self.session.send(self._control_socket, self.session.msg("interrupt_request", content={}))
        else:
            await super()._async_interrupt_kernel()

    # AsyncKernelManager binds interrupt_kernel to KernelManager's function, not to an override
    interrupt_kernel = _async_interrupt_kernel

    async def _async_cleanup_resources(self, restart=False):
        await super()._async_cleanup_resources(restart=restart)
        if not restart and self._socket_dir is not None:
            if self._supervised is None:          # the supervisor removes the folders it made
                shutil.rmtree(self._socket_dir, ignore_errors=True)
            self._socket_dir = self._supervised = None
        if not restart and self._group is not None:
            remove_group(self._group)
            self._group = None


#: the most bytes of one kernel message the grader receives (a larger one is dropped by ZMQ, unread), and
#: the messages it queues per socket: a kernel that floods output costs the grader at most their product
MAX_MESSAGE_BYTES = 16 * 1024**2
RECEIVE_QUEUE = 64


def bounded_messages(context):
    """Make every socket ``context`` creates from now on refuse messages over :data:`MAX_MESSAGE_BYTES`
    and queue at most :data:`RECEIVE_QUEUE` of them (ZMQ drops the rest of a flood, not the grader)."""
    context.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
    context.setsockopt(zmq.RCVHWM, RECEIVE_QUEUE)
    return context


def kernel_environment(env, sandbox, package, user, extra):
    """A kernel's environment: in the sandbox nothing of ``env`` but what a kernel needs.

    ``package``: the package copy the kernel imports ('' for the installed one), ``user``: the
    grading user's name, ``extra``: more variables (the worked-example socket).
    """
    if not sandbox:
        python_path = [str(Path(package).parent)] if package else []
        return {**env, "PYTHONPATH": os.pathsep.join(python_path), "MPLBACKEND": "Agg", **ONE_THREAD, **extra}
    keep = {k: env[k] for k in ("LANG", "LC_ALL", "TZ", "NBGRADER_EXECUTION", "TSIDEDU_HEADLESS") if k in env}
    path = os.pathsep.join([os.path.dirname(sys.executable), "/usr/local/bin", "/usr/bin", "/bin"])
    return {**keep, "PATH": path, "HOME": SANDBOX_HOME, "USER": user, "LOGNAME": user,
            "PYTHONPATH": PACKAGE_MOUNT, "PYTHONDONTWRITEBYTECODE": "1", "MPLBACKEND": "Agg",
            "MPLCONFIGDIR": MATPLOTLIB_DIR, "IPYTHONDIR": f"{SANDBOX_HOME}/ipython", **ONE_THREAD,
            **extra}


def installed_package():
    """The folder of the installed ``tsidedu`` package (bound read-only when no copy is given)."""
    import tsidedu

    return Path(tsidedu.__file__).resolve().parent


def give(folder, ids):
    """Make ``folder`` and what it holds ``ids``' (root), never following a link.

    The folder is the kernel's working folder, written by an earlier kernel of the same
    notebook before a restart: a link it left (``x -> /etc/shadow``) is itself changed, not
    its target, and the walk goes by open descriptors, so no path is resolved twice.
    """
    for _root, _dirs, files, fd in os.fwalk(folder, follow_symlinks=False):
        os.chown(fd, *ids)
        for name in files:
            os.chown(name, *ids, dir_fd=fd, follow_symlinks=False)
