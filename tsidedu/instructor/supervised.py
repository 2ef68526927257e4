"""The verdict process's end of its job's kernel supervisor (:mod:`tsidedu.instructor.supervisor`).

:class:`SupervisorClient` sends the supervisor its plain commands over the job's unix socket;
:class:`SupervisedProvisioner` is the jupyter_client provisioner of the verdict process's
kernel managers (:class:`~tsidedu.instructor.sandbox.SandboxedKernelManager` with
``supervisor`` set): the kernel's connection file and ports are made as by jupyter_client's
local provisioner, and its start, poll and kill are commands to the supervisor, which builds
the kernel's command and sandbox itself.
"""
from __future__ import annotations

import asyncio
import json
import signal
import socket
import threading

from jupyter_client.provisioning import LocalProvisioner
from traitlets import Any, Unicode

__all__ = ["SupervisorClient", "SupervisedProvisioner", "REFERENCE_NAME"]

#: the worked-example socket's name in a kernel's folder (the verdict process listens there)
REFERENCE_NAME = "reference.sock"


class SupervisorClient:
    """The verdict process's connection to its job's :class:`KernelSupervisor` (one per process)."""

    _shared = {}

    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.connect(path)
        self.reader = self.sock.makefile("rb")
        self._lock, self._count = threading.Lock(), 0

    @classmethod
    def shared(cls, path):
        if path not in cls._shared:
            cls._shared[path] = cls(path)
        return cls._shared[path]

    def call(self, op, kernel):
        """Send one command; its ``ok`` value, or RuntimeError with the supervisor's reason."""
        with self._lock:
            self.sock.sendall(json.dumps({"op": op, "kernel": kernel}).encode() + b"\n")
            reply = json.loads(self.reader.readline(64 * 1024) or b"{}")
        if "error" in reply or "ok" not in reply:
            raise RuntimeError(f"the kernel supervisor refused {op}: {reply.get('error', 'no answer')}")
        return reply["ok"]

    def open(self):
        """A new kernel of this job: its folder made by the supervisor."""
        with self._lock:
            self._count += 1
            name = f"k{self._count}"
        return _Supervised(self, name, self.call("open", name))


class _Supervised:
    def __init__(self, client, name, folder):
        self.client, self.name, self.folder = client, name, folder

    def provisioner(self, km):
        return SupervisedProvisioner(kernel_id=km.kernel_id, kernel_spec=km.kernel_spec, parent=km,
                                     client=self.client, name=self.name)


class SupervisedProvisioner(LocalProvisioner):
    """A jupyter_client provisioner whose kernel the job's :class:`KernelSupervisor` starts, polls and kills.

    The connection file and the ports are made as by jupyter_client's local provisioner; the
    kernel command it formats is not used (the supervisor builds its own).
    """

    client = Any()
    name = Unicode()
    _running = False

    @property
    def has_process(self):
        return self._running

    async def launch_kernel(self, cmd, **kwargs):
        self.client.call("start", self.name)
        self._running = True
        return self.connection_info

    async def poll(self):
        return self.client.call("poll", self.name) if self._running else 0

    async def wait(self):
        while (code := await self.poll()) is None:
            await asyncio.sleep(0.1)
        self._running = False
        return code

    async def send_signal(self, signum):
        if signum in (signal.SIGKILL, signal.SIGTERM):   # SIGINT: interrupts go over the control channel
            self.client.call("kill", self.name)

    async def kill(self, restart=False):
        self.client.call("kill", self.name)

    async def terminate(self, restart=False):
        self.client.call("kill", self.name)

    async def cleanup(self, restart=False):
        if not restart:
            self.client.call("cleanup", self.name)
