"""The channel between the grader and the student's kernel: plain data only, as strict JSON.

While the grader runs a test cell (:mod:`tsidedu.instructor.verdict`), the kernel runs
:func:`serve`: a loop that reads requests through the kernel's stdin channel
(``input()``, Jupyter's ``input_request``/``input_reply``) and answers in the next prompt.
A request calls a notebook function, reads an attribute or describes notebook names; while
the student's code runs, a callable the grader passed (a reference policy, a trajectory, a
robot it cannot rebuild) calls back the same way, so both sides nest calls freely.

What crosses is :func:`encode`'s JSON: numbers, strings, None, bools, lists, and tagged
objects for tuples, dicts with other keys, numeric numpy arrays (their bytes, base64),
handles (an object that stays on its side, named by a number) and -- from the grader to the
kernel only -- package objects described by their state. The grader decodes
(:func:`decode` without ``rebuild``) numbers, arrays, strings, lists, tuples, dicts, None,
bools and handles of kernel objects, which stay proxies that only send messages: no
pickle, no eval, no object rebuilt, no method looked up, no module imported by a name the
kernel sends. A message is at most :data:`MAX_MESSAGE` bytes and :data:`MAX_ITEMS` JSON
values, so decoding one costs a few times its size in memory.
"""
from __future__ import annotations

import base64
import builtins
import dataclasses
import importlib
import json
import math
import sys
import traceback
import types

import numpy as np

__all__ = ["encode", "decode", "loads", "serve", "withheld", "Withheld", "ChannelError", "MAX_MESSAGE",
           "MAX_ITEMS", "REFERENCE_SOCKET"]

MAX_MESSAGE = 16 * 1024**2          # bytes (and characters) of one message
MAX_ITEMS = 250_000                 # JSON values of one message (lists/dicts of numbers: send an array)
_DTYPES = {"b": "bool", "i": "int64", "u": "int64", "f": "float64", "c": "complex128"}
_WIRE = {"bool": "|b1", "int64": "<i8", "float64": "<f8", "complex128": "<c16"}   # the bytes of an array


class ChannelError(ValueError):
    """A message that is not the channel's plain data (too large, malformed, an unknown tag)."""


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
        answer = _ACTIVE[-1].exchange({"callback": {"op": "reference", "name": name,
                                                    "arguments": _ACTIVE[-1].send(dict(arguments))}})
        if "error" in answer:
            raise Withheld(message)
        return decode(answer["ok"], _ACTIVE[-1].handle, rebuild=True)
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

    def ask(text):
        send_frame(sock, text)
        return recv_frame(sock)

    agent = _Kernel(sys.modules["__main__"].__dict__, ask)
    _ACTIVE.append(agent)
    try:
        answer = agent.exchange({"callback": {"op": "reference", "name": name, "arguments": agent.send(arguments)}})
        if "ok" not in answer:
            return _UNSERVED
        value = decode(answer["ok"], agent.handle, rebuild=True)
    except (ChannelError, OSError, _End):
        return _UNSERVED
    finally:
        _ACTIVE.remove(agent)
        sock.close()
    if name not in _NOTED:
        _NOTED.add(name)
        print(f"[grading] {name}, which you write in this lecture, is computed by the grader for this worked example")
    return value


class Handle:
    """An object that stays on the other side: attributes and calls go through the channel."""

    def __init__(self, peer, side, number, callable_, text):
        self._peer, self._side, self._number, self._callable, self._text = peer, side, number, callable_, text
        self.__name__ = text.rsplit(" ", 1)[-1]

    def __call__(self, *args, **kwargs):
        if not self._callable:
            raise TypeError(f"{self._text} is not callable")
        return self._peer.call(self, args, kwargs)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return self._peer.getattr(self, name)

    def __repr__(self):
        return f"<{self._text} (in the other process)>"


def encode(value, handles, side, rebuildable=False):
    """JSON text of ``value``; objects that are not plain data become handles via ``handles(obj)``.

    ``side`` ("kernel" or "grader") names where those objects stay; ``rebuildable``:
    describe package objects (and ``tsidedu`` dataclasses) by their state, for the kernel to
    rebuild (the grader's side only: the grader rebuilds nothing).
    """
    text = json.dumps(_encode(value, (handles, side), rebuildable, 0), allow_nan=True, separators=(",", ":"))
    if len(text) > MAX_MESSAGE:
        raise ChannelError(f"a value of {len(text)} characters is too large to send (limit {MAX_MESSAGE})")
    return text


def _encode(v, handles, rebuildable, depth):
    if depth > 50:
        raise ChannelError("a value nested more than 50 levels deep cannot be sent")
    enc = lambda x: _encode(x, handles, rebuildable, depth + 1)  # noqa: E731
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, Handle):
        return {"$": "handle", "side": v._side, "id": v._number, "callable": v._callable, "text": v._text}
    if isinstance(v, (int, np.integer)) and not isinstance(v, np.bool_):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, (complex, np.complexfloating)):
        return {"$": "complex", "v": [v.real, v.imag]}
    if isinstance(v, np.ndarray) and v.dtype.kind in _DTYPES:
        dtype = _DTYPES[v.dtype.kind]
        data = np.ascontiguousarray(v, dtype=_WIRE[dtype]).tobytes()
        return {"$": "nd", "dtype": dtype, "shape": list(v.shape), "b64": base64.b64encode(data).decode("ascii")}
    if type(v) is list:
        return [enc(x) for x in v]
    if type(v) is tuple:
        return {"$": "tuple", "items": [enc(x) for x in v]}
    if type(v) is dict:
        if all(type(k) is str for k in v) and "$" not in v:
            return {k: enc(x) for k, x in v.items()}
        return {"$": "dict", "items": [[enc(k), enc(x)] for k, x in v.items()]}
    if rebuildable:
        described = _describe_object(v, enc)
        if described is not None:
            return described
    if rebuildable and dataclasses.is_dataclass(v) and not isinstance(v, type) \
            and type(v).__module__.startswith("tsidedu."):
        try:
            fields = {f.name: enc(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        except ChannelError:
            fields = None
        if fields is not None and all(not (isinstance(x, dict) and x.get("$") == "handle") for x in fields.values()):
            return {"$": "dataclass", "class": _path(type(v)), "fields": fields}
    keep, side = handles
    return {"$": "handle", "side": side, "id": keep(v), "callable": callable(v), "text": _text(v)}


def _describe_object(v, enc):
    """A package object (or a bound method of one) as its class and state, or None."""
    if isinstance(v, types.MethodType) and not isinstance(v.__self__, type):
        owner = _describe_object(v.__self__, enc)
        return None if owner is None else {"$": "method", "self": owner, "name": v.__func__.__name__}
    cls = type(v)
    if not cls.__module__.startswith("tsidedu.") or not hasattr(v, "__dict__") or isinstance(v, type):
        return None
    try:
        state = {k: enc(x) for k, x in vars(v).items()}
    except ChannelError:
        return None
    if any(_has_handle(x) for x in state.values()):
        return None
    return {"$": "object", "class": _path(cls), "state": state}


def _has_handle(x):
    if isinstance(x, dict):
        return x.get("$") == "handle" or any(_has_handle(y) for y in x.values())
    if isinstance(x, list):
        return any(_has_handle(y) for y in x)
    return False


def _path(cls):
    return f"{cls.__module__}:{cls.__qualname__}"


def _text(v):
    name = getattr(v, "__qualname__", None) or getattr(v, "__name__", None)
    return f"{type(v).__name__} {name}" if isinstance(name, str) else f"{type(v).__name__} object"


def decode(text, handles, rebuild=False):
    """The value of a message of :func:`encode`; ``handles(tag)`` turns a handle tag into an object.

    ``rebuild``: accept package objects and dataclasses described by their state (the
    kernel's side only, for what the grader sends). Raises :class:`ChannelError` on
    anything else.
    """
    return _decode(loads(text), handles, rebuild, 0)


def loads(text):
    """The JSON value of one message, refused (:class:`ChannelError`) above :data:`MAX_MESSAGE`
    characters or :data:`MAX_ITEMS` values, before it is parsed."""
    if not isinstance(text, str) or len(text) > MAX_MESSAGE:
        raise ChannelError(f"a message must be a text of at most {MAX_MESSAGE} characters")
    items = text.count(",") + text.count("[") + text.count("{")       # an upper bound of the values in it
    if items > MAX_ITEMS:
        raise ChannelError(f"a message of about {items} values is too large (limit {MAX_ITEMS}; "
                           "send numbers as a numpy array)")
    try:
        return json.loads(text, parse_constant=_constant)
    except (ValueError, RecursionError) as exc:
        raise ChannelError(f"a message is not valid JSON: {exc}") from None


def _constant(name):
    return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[name]


def _decode(v, handles, rebuild, depth):
    if depth > 60:
        raise ChannelError("a value nested too deeply")
    dec = lambda x: _decode(x, handles, rebuild, depth + 1)  # noqa: E731
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, list):
        return [dec(x) for x in v]
    if not isinstance(v, dict):
        raise ChannelError(f"unexpected JSON value {type(v).__name__}")
    tag = v.get("$")
    if tag is None:
        return {k: dec(x) for k, x in v.items()}
    try:
        if tag == "tuple":
            return tuple(dec(x) for x in _list(v["items"]))
        if tag == "dict":
            return {_key(dec(k)): dec(x) for k, x in _list(v["items"])}
        if tag == "complex":
            re, im = _list(v["v"])
            return complex(_real(re), _real(im))
        if tag == "nd":
            return _array(v)
        if tag == "handle":
            return handles(v)
        if rebuild and tag == "dataclass":
            return _dataclass(v["class"], {str(k): dec(x) for k, x in dict(v["fields"]).items()})
        if rebuild and tag == "object":
            return _rebuild(v["class"], {str(k): dec(x) for k, x in dict(v["state"]).items()})
        if rebuild and tag == "method":
            return getattr(dec(v["self"]), str(v["name"]))
    except (KeyError, TypeError) as exc:
        raise ChannelError(f"a malformed {tag!r} value: {exc}") from None
    raise ChannelError(f"unknown tag {tag!r}")


def _list(x):
    if not isinstance(x, list):
        raise ChannelError("expected a list")
    return x


def _real(x):
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ChannelError("expected a number")
    return float(x)


def _key(k):
    if isinstance(k, (str, int, float, bool, tuple)) or k is None:
        return k
    raise ChannelError(f"a dict key must be a number, a string or a tuple, got {type(k).__name__}")


def _array(v):
    """A numeric array from its dtype, shape and bytes (base64); nothing but these is read."""
    dtype, shape, data = v["dtype"], _list(v["shape"]), v["b64"]
    if dtype not in _WIRE or len(shape) > 32 or not all(type(n) is int and n >= 0 for n in shape) \
            or not isinstance(data, str):
        raise ChannelError(f"an array must be numeric with a valid shape, got dtype {dtype!r}, shape {shape}")
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError:
        raise ChannelError("array data must be base64") from None
    wire = np.dtype(_WIRE[dtype])
    if len(raw) != math.prod(shape) * wire.itemsize:
        raise ChannelError(f"array data of {len(raw)} bytes does not fill shape {shape} of {dtype}")
    return np.frombuffer(raw, dtype=wire).astype(dtype).reshape(shape)


def _class(path):
    """The package class ``module:qualname`` the grader described (the kernel's side only)."""
    module, _, qualname = str(path).partition(":")
    if not module.startswith("tsidedu.") or "__main__" in module.split(".") or not qualname:
        raise ChannelError(f"only tsidedu classes can be rebuilt, got {path!r}")
    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise ChannelError(f"{path!r} is not a class")
    return obj


def _dataclass(path, fields):
    """A tsidedu dataclass built through its own constructor (which checks the values)."""
    cls = _class(path)
    if not dataclasses.is_dataclass(cls):
        raise ChannelError(f"{path!r} is not a dataclass")
    try:
        return cls(**fields)
    except (TypeError, ValueError) as exc:
        raise ChannelError(f"{path}: {exc}") from None


def _rebuild(path, state):
    cls = _class(path)
    obj = cls.__new__(cls)
    obj.__dict__.update(state)
    return obj


# --- the kernel's side ----------------------------------------------------------------------

class _End(Exception):
    pass


class _Kernel:
    """The kernel's end: notebook objects by handle, calls into the grader's callables."""

    def __init__(self, namespace, ask):
        self.namespace, self.ask, self.objects, self.bound = namespace, ask, {}, []

    def keep(self, obj):
        self.objects[id(obj)] = obj
        return id(obj)

    def handle(self, tag):
        if tag.get("side") == "grader":
            return Handle(self, "grader", int(tag["id"]), bool(tag.get("callable")), str(tag.get("text")))
        return self.objects[int(tag["id"])]

    def send(self, value):
        return encode(value, self.keep, "kernel")

    def exchange(self, message):
        """Send ``message`` (a dict) in a prompt; serve requests until an answer comes back."""
        text = json.dumps(message, allow_nan=True, separators=(",", ":"))
        while True:
            answer = json.loads(self.ask(text), parse_constant=_constant)
            if "op" not in answer:
                return answer
            if answer["op"] == "end":
                raise _End
            text = json.dumps({"reply": self.answer(answer)}, allow_nan=True, separators=(",", ":"))

    def answer(self, request):
        try:
            return {"ok": self.run(request)}
        except _End:
            raise
        except BaseException as exc:            # the student's code: report any failure as data
            return {"error": error_data(exc)}

    def run(self, r):
        op = r["op"]
        if op == "describe":
            return self.send({name: self.describe(name) for name in r["names"]})
        if op == "call":
            target = self.target(r["target"])
            args = decode(r["args"], self.handle, rebuild=True)
            kwargs = decode(r["kwargs"], self.handle, rebuild=True)
            return self.send(target(*args, **kwargs))
        if op == "getattr":
            return self.send(getattr(self.target(r["target"]), r["name"]))
        if op == "bind":
            return self.bind(self.target(r["target"]), decode(r["values"], self.handle, rebuild=True))
        if op == "unset":
            namespace = getattr(getattr(self.target(r["target"]), "__func__", None), "__globals__", None) or \
                getattr(self.target(r["target"]), "__globals__", self.namespace)
            namespace.pop(r["name"], None)
            return self.send(None)
        if op == "unbind":
            namespace, saved = self.bound.pop()
            namespace.update(saved)
            return self.send(None)
        raise ValueError(f"unknown request {op!r}")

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
        return self.send(None)

    def call(self, handle, args, kwargs):
        return self.callback({"op": "call", "target": handle._number, "args": self.send(args),
                              "kwargs": self.send(kwargs)})

    def getattr(self, handle, name):
        return self.callback({"op": "getattr", "target": handle._number, "name": name})

    def callback(self, request):
        answer = self.exchange({"callback": request})
        if "error" in answer:
            raise RuntimeError(f"the grader's {answer['error'].get('evalue', '')}")
        return decode(answer["ok"], self.handle, rebuild=True)


def error_data(exc):
    """An exception as data: its type, message, and whether it says 'not implemented'."""
    frames = traceback.extract_tb(exc.__traceback__)
    student = [f for f in frames if not f.filename.endswith(("channel.py",))]
    where = f"{student[-1].name}, line {student[-1].lineno}" if student else ""
    return {"ename": type(exc).__name__, "evalue": str(exc)[:2000], "where": where,
            "not_implemented": isinstance(exc, NotImplementedError)}


def send_frame(sock, text):
    """One message on a stream socket: its length (8 bytes, big-endian), then UTF-8 text."""
    data = text.encode("utf-8")
    sock.sendall(len(data).to_bytes(8, "big") + data)


def recv_frame(sock):
    """The next message of :func:`send_frame`; ChannelError on a closed socket or an oversized frame."""
    size = int.from_bytes(_recv_exactly(sock, 8), "big")
    if size > MAX_MESSAGE:
        raise ChannelError(f"a message of {size} bytes is too large (limit {MAX_MESSAGE})")
    try:
        return _recv_exactly(sock, size).decode("utf-8")
    except UnicodeDecodeError:
        raise ChannelError("a message is not UTF-8 text") from None


def _recv_exactly(sock, n):
    chunks, left = [], n
    while left:
        chunk = sock.recv(min(left, 1 << 20))
        if not chunk:
            raise ChannelError("the other side closed the channel")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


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

        def ask(text):
            send_frame(sock, text)
            return recv_frame(sock)
    else:
        ask = builtins.input
    agent = _Kernel(namespace, ask)
    _ACTIVE.append(agent)
    try:
        agent.exchange({"ready": True})
    except _End:
        pass
    finally:
        _ACTIVE.remove(agent)
        while agent.bound:
            ns, saved = agent.bound.pop()
            ns.update(saved)
        if sock is not None:
            sock.close()
