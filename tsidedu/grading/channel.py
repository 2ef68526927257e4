"""The kernel's end of the channel to the grader (:mod:`tsidedu.grading.peer`: the protocol).

While the grader runs a test cell (:mod:`tsidedu.instructor.verdict`), the kernel runs
:func:`serve`: a loop that reads requests through the grader's unix socket or the kernel's
stdin channel (``input()``, Jupyter's ``input_request``/``input_reply``) and answers in the
next message. A request calls a notebook function, reads an attribute, describes notebook
names or binds grader callables in a function's globals; while the student's code runs, a
callable the grader passed (a reference policy, a trajectory, a robot it cannot rebuild)
calls back the same way, so both sides nest calls freely. A withheld reference
(:func:`withheld`) asks the grader for its value, during a test cell or, over a connection of
its own (:data:`REFERENCE_SOCKET`), during a worked example
(:mod:`tsidedu.instructor.worked_examples`).

The kernel imports this module at start-up (``course/nbgrader_config.py``), before any
student code runs.
"""
from __future__ import annotations

import sys
import types

from tsidedu.grading.peer import ChannelError, End, InputTransport, Peer, RemoteError, SocketTransport

__all__ = ["serve", "withheld", "Withheld", "REFERENCE_SOCKET"]


class Withheld(RuntimeError):
    """A reference implementation called while its lecture is graded (it is not in the kernel)."""


_ACTIVE = []            # the kernel's agent while the grader runs a test cell (or serves a worked example)
_NOTED = set()          # withheld references the grader computed for a worked example (said once each)
_UNSERVED = object()

#: the environment variable naming the grader's socket for worked examples (set in grading kernels only)
REFERENCE_SOCKET = "TSIDEDU_REFERENCE_SOCKET"


def withheld(name, lecture, arguments):
    """What a withheld reference does (its body in the grading kernel's package copy).

    During a test cell the grader may compute it on its side -- when that test is not graded
    against it (a worked step an exercise invites). During a worked example (a cell that is
    neither an answer nor a test) the grader computes it, and the cell says so once. Otherwise,
    and in answer cells, :class:`Withheld`.
    """
    message = f"{name} is not available while grading {lecture}: write it yourself"
    if _ACTIVE:
        agent = _ACTIVE[-1]
        try:
            return agent.request({"op": "reference", "name": name, "arguments": agent.send(dict(arguments))})
        except RemoteError:
            raise Withheld(message) from None
    value = _worked_example(name, dict(arguments))
    if value is _UNSERVED:
        raise Withheld(message)
    return value


def _worked_example(name, arguments):
    """``name(**arguments)`` computed by the grader for a worked example, or ``_UNSERVED``."""
    import os
    import socket

    path = os.environ.get(REFERENCE_SOCKET)
    if not path:
        return _UNSERVED
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.connect(path)
    except OSError:
        sock.close()
        return _UNSERVED
    agent = _Kernel(sys.modules["__main__"].__dict__, SocketTransport(sock))
    _ACTIVE.append(agent)
    try:
        value = agent.request({"op": "reference", "name": name, "arguments": agent.send(arguments)})
    except (RemoteError, ChannelError, OSError, End):
        return _UNSERVED
    finally:
        _ACTIVE.remove(agent)
        sock.close()
    if name not in _NOTED:
        _NOTED.add(name)
        print(f"[grading] {name}, which you write in this lecture, is computed by the grader for this worked example")
    return value


class _Kernel(Peer):
    """The kernel's end: notebook objects by handle, the grader's objects rebuilt or called back.

    On the wire its request is ``{"callback": request}`` and its reply ``{"reply": reply}``;
    the grader's are the request and the reply themselves.
    """

    side, other = "kernel", "grader"
    rebuild = True
    reported = BaseException                    # the student's code: report any failure as data

    def __init__(self, namespace, transport):
        super().__init__(transport)
        self.namespace, self.bound = namespace, []

    def wrap(self, kind, body):
        return {"callback": body} if kind == "request" else {"reply": body}

    def unwrap(self, message):
        if "op" not in message:
            return "reply", message
        if message["op"] == "end":
            raise End
        return "request", message

    def run(self, r):
        op = r["op"]
        if op == "describe":
            return {name: self.describe(name) for name in r["names"]}
        if op == "bind":
            return self.bind(self.target(r["target"]), self.decode(r["values"]))
        if op == "unset":
            target = self.target(r["target"])
            namespace = getattr(getattr(target, "__func__", None), "__globals__", None) or \
                getattr(target, "__globals__", self.namespace)
            namespace.pop(r["name"], None)
            return None
        if op == "unbind":
            return self.unbind()
        return super().run(r)

    def target(self, ref):
        return self.namespace[ref] if isinstance(ref, str) else self.objects[int(ref)]

    def describe(self, name):
        if name not in self.namespace:
            return {"kind": "missing"}
        obj = self.namespace[name]
        if isinstance(obj, types.ModuleType):
            return {"kind": "module", "name": obj.__name__}
        return {"kind": "value", "value": obj}

    def bind(self, fn, values):
        namespace = getattr(getattr(fn, "__func__", fn), "__globals__", self.namespace)
        saved = {name: namespace[name] for name in values if name in namespace}
        self.bound.append((namespace, saved))
        namespace.update(values)

    def unbind(self):
        """Undo the last :meth:`bind`."""
        namespace, saved = self.bound.pop()
        namespace.update(saved)

    def restore(self):
        """Undo every binding the grader left (a test cell that ended early)."""
        while self.bound:
            self.unbind()


def serve(path=None, namespace=None):
    """Answer the grader's requests until it ends the test cell (run in the student's kernel).

    ``path``: the grader's unix socket (fast: one frame each way per call); without it the
    kernel's stdin channel (``input()``) carries the messages.
    """
    if namespace is None:
        namespace = sys.modules["__main__"].__dict__
    sock = None
    if path is not None:
        import socket

        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.connect(path)
    agent = _Kernel(namespace, InputTransport() if sock is None else SocketTransport(sock))
    _ACTIVE.append(agent)
    try:
        agent.exchange({"ready": True})
    except End:
        pass
    finally:
        _ACTIVE.remove(agent)
        agent.restore()
        if sock is not None:
            sock.close()
