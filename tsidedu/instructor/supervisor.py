"""The root part of a grading job: start, poll and kill its sandboxed kernels on plain commands.

When the grader runs as root, the process that talks to a student's kernel (the verdict
process, :mod:`tsidedu.instructor.runner`) runs as the unprivileged ``tsidedu-verdict``; only
what needs root stays here, in :class:`KernelSupervisor`, a thread of the job's root process
listening on a unix socket in the job folder. It takes one JSON object per line, at most
:data:`MAX_LINE` bytes, from the verdict user only (``SO_PEERCRED``):

- ``{"op": "open", "kernel": "k1"}`` -- make the kernel's private folder ``kernels/k1`` (owned
  by a new kernel uid, group of the verdict user, setgid, 2770) and answer its path; at most
  :data:`MAX_KERNELS` per job;
- ``{"op": "start", "kernel": "k1"}`` -- read the connection file the verdict process wrote
  there (opened without following links, a regular file of at most 4 KiB, the ``ipc``
  transport with every socket inside that folder), give it and the working folder to the
  kernel uid (:func:`~tsidedu.instructor.sandbox.give`: no link followed), and start
  ``python -m ipykernel_launcher -f <that file>`` in the sandbox and CPU group of
  :mod:`tsidedu.instructor.sandbox`, built here from the job's own settings: nothing of the
  command, its environment or its mounts comes from the client; at most :data:`MAX_STARTS`
  starts per job (restarts included);
- ``{"op": "poll", ...}`` (its exit code or null), ``{"op": "kill", ...}`` (SIGKILL to its
  process group: bwrap, and with it the sandbox's whole PID namespace) and
  ``{"op": "cleanup", ...}`` (kill, wait, remove its CPU group and its folder).

Anything else is refused with ``{"error": "..."}``. :meth:`KernelSupervisor.close` kills
every kernel of the job. The verdict process's end is :mod:`tsidedu.instructor.supervised`.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import socket
import stat
import struct
import subprocess
import sys
import threading

from tsidedu.grading.channel import REFERENCE_SOCKET

from . import sandbox
from .supervised import REFERENCE_NAME

__all__ = ["KernelSupervisor", "check_connection_file", "MAX_LINE", "MAX_KERNELS", "MAX_STARTS"]

MAX_LINE = 1024
MAX_KERNELS = 4
MAX_STARTS = 200
MAX_CONNECTION_FILE = 4096
MAX_CLIENTS = 4
OPS = ("open", "start", "poll", "kill", "cleanup")
KERNEL_NAME = re.compile(r"k[0-9]{1,3}\Z")
_PORTS = ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")
_STRINGS = ("key", "kernel_name", "jupyter_session", "curve_publickey", "curve_secretkey")


class _Kernel:
    def __init__(self, folder, ids):
        self.folder, self.ids, self.proc, self.group = folder, ids, None, None


class KernelSupervisor:
    """Start, poll and kill one job's sandboxed kernels on plain commands (see the module docstring).

    ``jobdir``: the job folder (root's; ``kernels/`` is made here), ``workdir``: the kernels'
    working folder, ``client_ids``: ``(uid, gid)`` of the verdict user (the only peer accepted;
    its group owns the kernel folders), ``settings``: a
    :class:`~tsidedu.instructor.sandbox.SandboxedKernelManager` configured for the job (its
    limits, package, user, CPU share), ``extra_arguments``: the kernel's own options
    (``c.Execute.extra_arguments``), ``font_list``: matplotlib's font list for the kernels
    (:mod:`~tsidedu.instructor.fonts`), or None.
    """

    def __init__(self, jobdir, workdir, client_ids, settings, extra_arguments=(), font_list=None):
        self.jobdir, self.workdir = os.path.realpath(jobdir), os.path.realpath(workdir)
        self.client_ids, self.settings, self.extra_arguments = client_ids, settings, list(extra_arguments)
        self.font_list = font_list
        self.kernels_dir = os.path.join(self.jobdir, "kernels")
        os.mkdir(self.kernels_dir, 0o755)
        self.path = os.path.join(self.jobdir, "supervisor.sock")
        self._kernels, self._cleaned, self._opened, self._starts = {}, set(), 0, 0
        self._lock, self._stop = threading.Lock(), threading.Event()
        self._clients = threading.BoundedSemaphore(MAX_CLIENTS)
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind(self.path)
        os.chmod(self.path, 0o666)                # who may talk is decided by SO_PEERCRED
        self.listener.listen(MAX_CLIENTS)
        self._thread = threading.Thread(target=self._accept, name="tsidedu-kernel-supervisor", daemon=True)
        self._thread.start()

    # -- the socket --------------------------------------------------------------------------
    def _accept(self):
        self.listener.settimeout(0.2)
        while not self._stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except (TimeoutError, OSError):
                continue
            if not self._clients.acquire(blocking=False) or not self._peer_allowed(conn):
                conn.close()
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _peer_allowed(self, conn):
        creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        _pid, uid, _gid = struct.unpack("3i", creds)
        if uid in (self.client_ids[0], os.geteuid()):
            return True
        self._clients.release()
        return False

    def _serve(self, conn):
        try:
            with contextlib.closing(conn):
                buffer = b""
                while not self._stop.is_set():
                    chunk = conn.recv(MAX_LINE + 1)
                    if not chunk:
                        return
                    buffer += chunk
                    while b"\n" in buffer:
                        line, buffer = buffer.split(b"\n", 1)
                        conn.sendall(json.dumps(self.command(line)).encode() + b"\n")
                    if len(buffer) > MAX_LINE:
                        conn.sendall(json.dumps({"error": f"a command is at most {MAX_LINE} bytes"}).encode() + b"\n")
                        return
        except OSError:
            return
        finally:
            self._clients.release()

    # -- the commands ------------------------------------------------------------------------
    def command(self, line):
        """The reply (a dict) to one command line (bytes): ``{"ok": ...}`` or ``{"error": "..."}``."""
        try:
            if len(line) > MAX_LINE:
                raise ValueError(f"a command is at most {MAX_LINE} bytes")
            request = json.loads(line)
            if not isinstance(request, dict) or set(request) != {"op", "kernel"}:
                raise ValueError('a command is {"op": ..., "kernel": ...}')
            op, name = request["op"], request["kernel"]
            if op not in OPS:
                raise ValueError(f"unknown op {op!r}, expected one of {', '.join(OPS)}")
            if not isinstance(name, str) or not KERNEL_NAME.match(name):
                raise ValueError(f"a kernel is named k<number>, got {name!r}")
            with self._lock:
                return {"ok": getattr(self, f"_{op}")(name)}
        except (ValueError, OSError, subprocess.SubprocessError) as error:
            return {"error": f"{type(error).__name__}: {error}"[:300]}

    def _kernel(self, name):
        if name not in self._kernels:
            raise ValueError(f"no kernel {name!r} was opened")
        return self._kernels[name]

    def _open(self, name):
        if name in self._kernels or name in self._cleaned:
            raise ValueError(f"kernel {name!r} was opened already")
        if self._opened >= MAX_KERNELS:
            raise ValueError(f"a job has at most {MAX_KERNELS} kernels")
        ids = sandbox.kernel_ids(self.settings.user)
        folder = os.path.join(self.kernels_dir, name)
        os.mkdir(folder, 0o700)
        os.chown(folder, ids[0], self.client_ids[1])
        os.chmod(folder, 0o2770)                  # the verdict group creates its sockets; theirs are its group's
        self._opened += 1
        self._kernels[name] = _Kernel(folder, ids)
        return folder

    def _start(self, name):
        kernel = self._kernel(name)
        if kernel.proc is not None and kernel.proc.poll() is None:
            raise ValueError(f"kernel {name!r} is running")
        if self._starts >= MAX_STARTS:
            raise ValueError(f"a job starts at most {MAX_STARTS} kernels")
        self._starts += 1
        connection = os.path.join(kernel.folder, "connection.json")
        check_connection_file(kernel.folder, (self.client_ids[0], kernel.ids[0]), kernel.ids[0], self.client_ids[1])
        sandbox.give(self.workdir, kernel.ids)
        settings = self.settings
        if settings.cpu_share and kernel.group is None:
            kernel.group = sandbox.cpu_group(f"tsidedu-kernel-{os.getpid()}-{name}-{os.urandom(4).hex()}")
        cmd = [sys.executable, "-m", "ipykernel_launcher", "-f", connection, *self.extra_arguments]
        cmd = sandbox.sandbox_command(cmd, self.workdir, [kernel.folder], settings.package or
                                      sandbox.installed_package(), kernel.ids, settings.limits(),
                                      settings.tmp_size, font_list=self.font_list)
        env = sandbox.kernel_environment({**os.environ, "NBGRADER_EXECUTION": "autograde"}, True, settings.package,
                                         settings.user, {REFERENCE_SOCKET: os.path.join(kernel.folder, REFERENCE_NAME)})
        kernel.proc = subprocess.Popen(sandbox.in_group(cmd, kernel.group), env=env, cwd=self.workdir,
                                       stdin=subprocess.DEVNULL, start_new_session=True, umask=0o007)
        return True

    def _poll(self, name):
        proc = self._kernel(name).proc
        return None if proc is None else proc.poll()

    def _kill(self, name):
        proc = self._kernel(name).proc
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        return True

    def _cleanup(self, name):
        if name in self._cleaned:                 # jupyter_client may clean up twice
            return True
        kernel = self._kernel(name)
        self._cleaned.add(name)
        self._end(kernel)
        shutil.rmtree(kernel.folder, ignore_errors=True)
        del self._kernels[name]
        return True

    def _end(self, kernel):
        if kernel.proc is not None:
            if kernel.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(kernel.proc.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                sandbox.wait_exit(kernel.proc, 10)
        if kernel.group is not None:
            sandbox.remove_group(kernel.group)
            kernel.group = None

    def close(self):
        """Stop listening; kill every kernel of the job and remove its CPU group."""
        self._stop.set()
        self._thread.join()
        self.listener.close()
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with self._lock:
            for kernel in self._kernels.values():
                self._end(kernel)


def check_connection_file(folder, owners, kernel_uid, group):
    """Validate ``folder/connection.json`` and give it to ``kernel_uid``; its content (a dict).

    Opened through a descriptor of ``folder`` without following a link, refused unless it is
    a regular file of one of ``owners`` (uids), with one name, of at most
    :data:`MAX_CONNECTION_FILE` bytes, the ``ipc`` transport, ``hmac-sha256``, integer ports,
    and ``ip`` exactly ``folder/kernel`` (every socket inside the folder); then changed on the
    same descriptor to ``kernel_uid:group``, mode 0640.
    """
    dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    try:
        try:
            fd = os.open("connection.json", os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)
        except OSError as error:
            raise ValueError(f"the connection file must be a regular file in {folder}, not a link ({error})") from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1 or st.st_uid not in owners:
                raise ValueError("the connection file must be a regular file of the verdict user, with one name")
            if st.st_size > MAX_CONNECTION_FILE:
                raise ValueError(f"the connection file must be at most {MAX_CONNECTION_FILE} bytes")
            info = json.loads(os.read(fd, MAX_CONNECTION_FILE + 1))
            _check_connection(info, os.path.join(folder, "kernel"))
            os.fchown(fd, kernel_uid, group)
            os.fchmod(fd, 0o640)
            return info
        finally:
            os.close(fd)
    finally:
        os.close(dir_fd)


def _check_connection(info, ip):
    if not isinstance(info, dict) or not set(info) <= {*_PORTS, *_STRINGS, "ip", "transport", "signature_scheme"}:
        raise ValueError("the connection file must hold only a kernel's connection fields")
    if info.get("transport") != "ipc":
        raise ValueError(f"the kernel's transport must be ipc, got {info.get('transport')!r}")
    if info.get("ip") != ip:
        raise ValueError(f"the kernel's sockets must be {ip}-<n> in its own folder, got {info.get('ip')!r}")
    if info.get("signature_scheme") != "hmac-sha256":
        raise ValueError("the connection must be signed with hmac-sha256")
    for port in _PORTS:
        if type(info.get(port)) is not int or not 0 < info[port] < 65536:
            raise ValueError(f"{port} must be an integer 1..65535")
    for name in _STRINGS:
        if name in info and (not isinstance(info[name], str) or len(info[name]) > 256):
            raise ValueError(f"{name} must be a string of at most 256 characters")
