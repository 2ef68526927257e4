"""Verdicts the student's code cannot reach: test cells run in the grader, not in the kernel.

:class:`~tsidedu.instructor.preprocessors.VerdictExecute` is the autograde execute preprocessor
(``course/nbgrader_config.py``), and this module its grader side: the grader's end of the
channel (:class:`GraderPeer`, a :class:`tsidedu.grading.peer.Peer`; :class:`KernelPeer` for a
test cell, over the kernel's unix socket or its stdin channel) and the test-cell runner
(:func:`run_test_cell`). The worked examples' end is :mod:`tsidedu.instructor.worked_examples`.
Answer cells and worked examples run in the student's (sandboxed) kernel as before. A test
cell (nbgrader ``grade=True, solution=False``) runs here, in the grader's own process:

- the names the cell uses without defining or importing them (read off its code with
  :mod:`symtable`): a value the lecture's own cells assign (01's ``motor``) is built here by
  that assignment (:func:`tsidedu.instructor.source.instructor_values`); the rest is looked
  up in the kernel: a module becomes the module of that name the grader has already
  imported (``np``; nothing is imported by a name the kernel sends), plain data is copied,
  and anything else -- the student's functions, classes, objects -- is a proxy that only
  sends messages to the kernel;
- only plain data crosses from the kernel (:mod:`tsidedu.grading.peer`: numbers, numeric
  arrays, strings, tuples/lists/dicts of those, strict JSON, bounded in size); nothing the
  kernel sends is rebuilt into an object here. A package object the test passes to the
  student (a robot, a trajectory) is rebuilt in the kernel from its state; a callable the
  test passes (a reference policy, a callable C(q, v)) stays here and is called back. What
  the student returns that is not plain data (a policy) stays in the kernel and is called
  through the channel, so a closed-loop simulation runs here and asks the kernel for one
  torque per step; a conversation is at most :data:`MAX_REQUESTS` messages;
- expected values, the hidden inputs drawn after the call, the tolerances and the
  comparison never exist in the kernel, so nothing the student's code does there (an
  input transformer, an import hook, a thread, an object that inspects the call stack)
  can reach them;
- the cell's outputs are what nbgrader expects of an executed cell: the kernel's text
  written during the test and the test's own prints as ``stdout`` (a warning of the
  student's numpy is not the test's stderr), an ``error`` output with ``ename``, ``evalue``
  and a one-line ``traceback`` when the test fails, an ``execute_result`` for a last
  expression -- so ``SaveAutoGrades`` scores it unchanged.

The student's Validate in the lab runs the same test cells in the kernel (nbgrader's own
Execute): the same grading functions, the same messages.
"""
from __future__ import annotations

import builtins
import contextlib
import importlib
import io
import os
import sys
import time

import zmq
from jupyter_client.blocking import BlockingKernelClient
from nbformat.v4 import new_output

from tsidedu.grading.display import not_implemented
from tsidedu.grading.peer import ChannelError, Handle, Peer, SocketTransport, Transport
from tsidedu.instructor.sandbox import bounded_messages
from tsidedu.instructor.source import free_names, values

__all__ = ["GraderPeer", "KernelPeer", "KernelStdin", "KernelProxy", "listen", "run_test_cell", "execute_source",
           "is_test_cell", "KernelError", "MAX_REQUESTS"]

#: messages of one conversation with the kernel (a test cell, or a worked example's cell)
MAX_REQUESTS = 200_000

SERVE = "__import__('tsidedu.grading.channel', fromlist=['serve']).serve({path!r})"
_TRUSTED_ROOTS = tuple(os.path.realpath(p) + os.sep for p in {sys.prefix, sys.base_prefix, sys.exec_prefix})
_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.realpath(__file__))) + os.sep


def is_test_cell(cell):
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return cell.get("cell_type") == "code" and bool(meta.get("grade")) and not meta.get("solution")


class KernelError(Exception):
    """An exception raised by the student's code in the kernel (its type name and message)."""


def _kernel_exception(error):
    """An exception instance of the kernel's type name, a subclass of the builtin of that name."""
    ename, evalue = str(error.get("ename", "Exception")), str(error.get("evalue", ""))
    if error.get("not_implemented"):
        return NotImplementedError(evalue or not_implemented(str(error.get("where", "")).partition(",")[0]))
    base = getattr(builtins, ename, None)
    bases = (KernelError,)
    if isinstance(base, type) and issubclass(base, Exception) and base.__init__ is Exception.__init__:
        bases = (base, KernelError)
    if not ename.isidentifier():
        ename = "KernelError"
    return type(ename, bases, {"__module__": "builtins"})(evalue)


class KernelProxy(Handle):
    """A notebook object in the kernel: calls and attributes go through the channel."""

    def _tsidedu_bind_globals(self, values):
        """Bind ``values`` (name -> grader callable) in the function's globals; returns the undo."""
        self._peer.request({"op": "bind", "target": self._number, "values": self._peer.send(values)})
        return lambda: self._peer.request({"op": "unbind"})

    def _tsidedu_global(self, name):
        return self._peer.value_of(name)

    @property
    def __globals__(self):
        """The function's globals in the kernel, for test cells that bind reused helpers themselves."""
        return _KernelGlobals(self)


class _KernelGlobals:
    """``fn.__globals__`` of a kernel function: read, update (grader callables bound) and pop names."""

    def __init__(self, fn):
        self.fn = fn

    def __contains__(self, name):
        return self.fn._peer.request({"op": "describe", "names": [name]})[name].get("kind") != "missing"

    def __getitem__(self, name):
        desc = self.fn._peer.request({"op": "describe", "names": [name]})[name]
        if desc.get("kind") == "missing":
            raise KeyError(name)
        return desc.get("value")

    def update(self, values):
        self.fn._peer.request({"op": "bind", "target": self.fn._number, "values": self.fn._peer.send(dict(values))})

    def pop(self, name, *default):
        self.fn._peer.request({"op": "unset", "target": self.fn._number, "name": name})


class GraderPeer(Peer):
    """The grader's end of one conversation with a kernel (a test cell, or a worked example's call).

    It rebuilds nothing the kernel sends (its objects stay :class:`KernelProxy`), answers the
    kernel's calls of the objects it gave it only, and computes a withheld reference only if its
    name was granted (:meth:`reference`); at most :data:`MAX_REQUESTS` messages, none after
    ``deadline`` (``time.monotonic()``), read ``messages`` already counted. On the wire its
    request and its reply are themselves; the kernel's come as ``{"callback": request}`` and
    ``{"reply": reply}`` (:mod:`tsidedu.grading.channel`).
    """

    side, other = "grader", "kernel"
    proxy = KernelProxy
    describes = True
    limit = MAX_REQUESTS

    def __init__(self, transport, deadline, grant=(), messages=0):
        super().__init__(transport)
        self.deadline, self.grant, self.received = deadline, set(grant), messages
        self.expired = False         # the deadline passed while waiting for the kernel

    def wrap(self, kind, body):
        return body

    def unwrap(self, message):
        if "reply" in message:
            return "reply", message["reply"]
        if "callback" in message:
            return "request", message["callback"]
        raise ChannelError("the kernel answered out of turn")

    def failure(self, error):
        return _kernel_exception(error)

    def run(self, request):
        """Run a callback of the kernel on a grader object (a reference policy, a robot) or a granted reference."""
        if request["op"] == "reference":
            return self.reference(str(request["name"]), self.decode(request["arguments"]))
        return super().run(request)

    def reference(self, name, arguments):
        """A withheld reference computed here, if this conversation may have it (its name was granted).

        ``arguments`` are plain data and proxies of kernel objects (decoded without rebuilding).
        """
        if name not in self.grant or not isinstance(arguments, dict) or not all(type(k) is str for k in arguments):
            raise PermissionError(name)
        module, qualname = _split(name)
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        return obj(**arguments)

    def value_of(self, name):
        desc = self.request({"op": "describe", "names": [name]})[name]
        return desc.get("value") if desc.get("kind") == "value" else None


class KernelStdin(Transport):
    """The kernel's stdin channel from the grader's side (a BlockingKernelClient): a message answers the
    kernel's ``input_request``, the kernel's message is the prompt of its next one; ``wait(socket)``
    before each read."""

    def __init__(self, kc, wait):
        self.kc, self.wait = kc, wait

    def send(self, text):
        self.kc.input(text)

    def receive(self):
        while True:
            self.wait(self.kc.stdin_channel.socket)
            msg = self.kc.get_stdin_msg(timeout=0)
            if msg["header"]["msg_type"] == "input_request":
                return msg["content"]["prompt"]


class KernelPeer(GraderPeer):
    """The grader's end of the channel for one test cell (a BlockingKernelClient on the kernel).

    ``workdir``: the kernel's private folder, where the unix socket goes (:func:`listen`);
    without it, or if it cannot, the kernel's stdin channel (:class:`KernelStdin`).
    """

    def __init__(self, connection_info, deadline, workdir=None, grant=()):
        super().__init__(None, deadline, grant)
        self.kc = BlockingKernelClient()
        self.kc.load_connection_info(connection_info)
        bounded_messages(self.kc.context)
        self.kc.start_channels()
        self.poller = zmq.Poller()
        self.poller.register(self.kc.stdin_channel.socket, zmq.POLLIN)
        self.poller.register(self.kc.shell_channel.socket, zmq.POLLIN)
        self.listener = listen(workdir) if workdir else (None, None)
        self.conn = self.msg_id = None

    def start(self):
        """Start the kernel's loop, on the unix socket when there is one, else on stdin."""
        sock, path = self.listener
        self.msg_id = self.kc.execute(SERVE.format(path=path), silent=False, store_history=False,
                                      allow_stdin=sock is None)
        self.transport = KernelStdin(self.kc, self.wait)
        if sock is not None:
            self.poller.register(sock, zmq.POLLIN)
            self.wait(sock)
            self.conn, _ = sock.accept()
            self.poller.unregister(sock)
            self.poller.register(self.conn, zmq.POLLIN)
            self.transport = SocketTransport(self.conn, self.wait)
        if not self.receive().get("ready"):
            raise ChannelError("the kernel did not start the grading channel")

    def stop(self):
        """End the kernel's loop; return the text the kernel printed during the test."""
        try:
            if self.waiting:
                self.post({"op": "end"})
            return self.drain()
        finally:
            self.close()

    def settle(self, seconds):
        """After an interrupt: end the kernel's loop; whether its reply came within ``seconds``."""
        if self.conn is not None:
            with contextlib.suppress(OSError):
                self.conn.shutdown(2)                 # a loop waiting for the grader ends (channel closed)
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                reply = self.kc.get_shell_msg(timeout=left)
            except Exception:                     # noqa: BLE001 - queue.Empty: no reply in time
                return False
            if reply["parent_header"].get("msg_id") == self.msg_id:
                return True
        return False

    def close(self):
        self.kc.stop_channels()
        for sock in (self.conn, self.listener[0]):
            if sock is not None:
                sock.close()
        if self.listener[1] is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.listener[1])

    def wait(self, source):
        """Until ``source`` is readable; ChannelError if the kernel's loop ended, TimeoutError."""
        key = source if isinstance(source, zmq.Socket) else source.fileno()     # zmq gives fds for sockets
        while True:
            left = self.deadline - time.monotonic()
            if left <= 0:
                self.expired = True
                raise TimeoutError("the test was still running after the time limit (an infinite loop?)")
            events = dict(self.poller.poll(min(left, 1.0) * 1000))
            if key in events:
                return
            if self.kc.shell_channel.socket in events:
                reply = self.kc.get_shell_msg(timeout=0)
                if reply["parent_header"].get("msg_id") == self.msg_id:
                    content = reply["content"]
                    why = f": {content.get('ename')}: {content.get('evalue')}" if content.get("status") == "error" \
                        else ""
                    raise ChannelError(f"the kernel stopped answering the grader{why}")

    def namespace(self, names):
        """The test cell's view of the notebook names it uses."""
        out = {}
        if not names:
            return out
        for name, desc in self.request({"op": "describe", "names": list(names)}).items():
            kind = desc.get("kind")
            if kind == "module":
                module = _trusted_module(str(desc.get("name")))
                if module is not None:
                    out[name] = module
            elif kind == "value":
                value = desc.get("value")
                if isinstance(value, KernelProxy):
                    value.__name__ = name                 # messages name it as the notebook does
                out[name] = value
        return out

    def drain(self):
        """Text the kernel wrote while the test ran (stdout and stderr), up to its idle status."""
        chunks, end = [], time.monotonic() + 5.0
        while time.monotonic() < end:
            try:
                msg = self.kc.get_iopub_msg(timeout=max(0.0, end - time.monotonic()))
            except Exception:                     # noqa: BLE001 - queue.Empty: nothing more came
                break
            if msg["parent_header"].get("msg_id") != self.msg_id:
                continue
            kind = msg["header"]["msg_type"]
            if kind == "stream":
                chunks.append(msg["content"].get("text", ""))
            elif kind == "error":
                chunks.append(f"{msg['content'].get('ename')}: {msg['content'].get('evalue')}\n")
            elif kind == "status" and msg["content"].get("execution_state") == "idle":
                break
        return "".join(chunks)


def _split(name):
    """("tsidedu.control", "task_inertia") of "tsidedu.control.task_inertia" (classes are capitalised)."""
    parts = name.split(".")
    k = next((i for i, p in enumerate(parts) if i > 0 and p[:1].isupper()), len(parts) - 1)
    return ".".join(parts[:k]), ".".join(parts[k:])


def listen(workdir, name=None):
    """(listening unix socket, its path) in the kernel's private folder, or (None, None).

    Bound through a descriptor of the folder opened without following links, so that a
    link the notebook planted cannot move the socket elsewhere; readable and writable by
    the sandbox's user. Unix socket paths are limited to 107 bytes: beyond, stdin is used.
    """
    import secrets
    import socket

    name = name or f".tsidedu-verdict-{secrets.token_hex(8)}.sock"
    path = os.path.join(os.path.realpath(workdir), name)
    if len(path.encode()) > 100:
        return None, None
    try:
        fd = os.open(workdir, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return None, None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    mask = os.umask(0)
    try:
        sock.bind(f"/proc/self/fd/{fd}/{name}")
        sock.listen(1)
    except OSError:
        sock.close()
        return None, None
    finally:
        os.umask(mask)
        os.close(fd)
    return sock, path


def _trusted_module(name):
    """The module ``name`` as the grader has already imported it (numpy), or None.

    Nothing is imported here by a name the kernel sends (a ``tsidedu.__main__`` would run the
    command line): a test cell that needs another module imports it itself.
    """
    module = sys.modules.get(name) if isinstance(name, str) else None
    if module is None or "__main__" in name.split("."):
        return None
    origin = os.path.realpath(getattr(module, "__file__", "") or "")
    return module if origin.startswith(_TRUSTED_ROOTS + (_PACKAGE_ROOT,)) else None


def run_test_cell(source, connection_info, timeout=120, restart=None, workdir=None, grant=(), assignments=None,
                  lecture=""):
    """Run one test cell's ``source`` here against the kernel; its nbformat outputs.

    ``workdir``: a folder of the kernel's sandbox (its private folder), where the channel's unix socket goes;
    ``grant``: the dotted names of the lecture's withheld references this cell may have computed here
    (it is not graded against them); ``assignments``: the lecture's instructor values, ``{name: source}``
    (:func:`tsidedu.instructor.source.values` builds those the cell uses here).
    """
    peer = KernelPeer(connection_info, time.monotonic() + timeout, workdir, grant)
    names = free_names(source)
    own = values(assignments or {}, names, lecture)
    stdout, outputs, kernel_text = io.StringIO(), [], ""
    try:
        peer.start()
        namespace = {"__name__": "__main__", "__builtins__": builtins}
        namespace.update(peer.namespace([n for n in names if n not in own]))
        namespace.update(own)
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stdout):
            result = execute_source(source, namespace)
        if result is not None:
            outputs.append(new_output("execute_result", data={"text/plain": repr(result)}, execution_count=None))
    except TimeoutError:
        pass                                      # said below, whoever caught it first
    except ChannelError as exc:
        outputs.append(_error_output("GradingChannelError", str(exc)))
    except Exception as exc:                      # noqa: BLE001 - the test failed: its message
        outputs.append(_error_output(type(exc).__name__, str(exc), exc))
    finally:
        if peer.expired:                          # the student's code ran past the limit (a check may have caught it)
            why = f"the cell was still running after the time limit ({timeout:g} s): an endless loop?"
            outputs = [_error_output("CellTimeoutError", why + " The kernel was interrupted")]
            try:
                if restart is not None:
                    restart(peer)
            finally:
                peer.close()
        else:
            with contextlib.suppress(Exception):
                kernel_text = peer.stop()
    text = kernel_text + stdout.getvalue()
    return ([new_output("stream", name="stdout", text=text)] if text else []) + outputs


def execute_source(source, namespace):
    """exec ``source`` in ``namespace``; the value of a last expression statement, as IPython shows."""
    import ast

    tree = ast.parse(source, "<test cell>")
    last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
    exec(compile(tree, "<test cell>", "exec"), namespace)                   # noqa: S102 - the instructor's test
    if last is None:
        return None
    return eval(compile(ast.Expression(last.value), "<test cell>", "eval"), namespace)  # noqa: S307


def _error_output(ename, evalue, exc=None):
    """An nbformat error output: the message first, then the line of the test cell that failed."""
    lines = [f"{ename}: {evalue}"]
    if exc is not None:                           # the same two lines as the lab (tsidedu.grading.display)
        import traceback

        cell_frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == "<test cell>"]
        if cell_frames:
            lines.append(f"(in the test cell, line {cell_frames[-1].lineno})")
    return new_output("error", ename=ename, evalue=evalue, traceback=lines)
