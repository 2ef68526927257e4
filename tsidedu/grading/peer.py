"""One channel protocol with two ends: the grader and the student's kernel, plain data only.

While the grader runs a test cell (:mod:`tsidedu.instructor.verdict`) or serves a worked
example (:mod:`tsidedu.instructor.worked_examples`), it talks with the kernel's
:mod:`tsidedu.grading.channel`. Both ends are a :class:`Peer` over a :class:`Transport` (a unix
socket of length-prefixed frames, :class:`SocketTransport`; or the kernel's stdin channel,
``input()`` on the kernel's side, :class:`InputTransport`): each keeps its own objects by handle
and sends requests -- call a function, read an attribute -- whose answers may come only after the
other side's own nested requests (a reference policy the grader passed, called back while the
student's code runs), served by the one loop :meth:`Peer.exchange`.

What crosses is :func:`encode`'s JSON: numbers, strings, None, bools, lists, and tagged
objects for tuples, dicts with other keys, numeric numpy arrays (their bytes, base64),
handles (an object that stays on its side, named by a number) and -- from the grader to the
kernel only -- package objects described by their state. The grader decodes
(:func:`decode` without ``rebuild``) numbers, arrays, strings, lists, tuples, dicts, None,
bools and handles of kernel objects, which stay proxies that only send messages: no
pickle, no eval, no object rebuilt, no method looked up, no module imported by a name the
kernel sends. A message is at most :data:`MAX_MESSAGE` bytes and :data:`MAX_ITEMS` JSON
values, so decoding one costs a few times its size in memory.

This module is shipped to the kernel and imported at its start-up: it imports numpy and the
standard library only.
"""
from __future__ import annotations

import base64
import builtins
import dataclasses
import importlib
import json
import math
import traceback
import types

import numpy as np

__all__ = ["Peer", "Transport", "SocketTransport", "InputTransport", "Handle", "encode", "decode", "loads",
           "error_data", "send_frame", "recv_frame", "ChannelError", "RemoteError", "End", "MAX_MESSAGE",
           "MAX_ITEMS"]

# --- the wire format -----------------------------------------------------------------------

MAX_MESSAGE = 16 * 1024**2          # bytes (and characters) of one message
MAX_ITEMS = 250_000                 # JSON values of one message (lists/dicts of numbers: send an array)
_DTYPES = {"b": "bool", "i": "int64", "u": "int64", "f": "float64", "c": "complex128"}
_WIRE = {"bool": "|b1", "int64": "<i8", "float64": "<f8", "complex128": "<c16"}   # the bytes of an array


class ChannelError(ValueError):
    """A message that is not the channel's plain data (too large, malformed, an unknown tag)."""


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


def error_data(exc):
    """An exception as data (a failed request's reply): its type, message, and whether it says 'not implemented'."""
    frames = traceback.extract_tb(exc.__traceback__)
    student = [f for f in frames if not f.filename.endswith(("channel.py", "peer.py"))]
    where = f"{student[-1].name}, line {student[-1].lineno}" if student else ""
    return {"ename": type(exc).__name__, "evalue": str(exc)[:2000], "where": where,
            "not_implemented": isinstance(exc, NotImplementedError)}


# --- the frames of a stream socket ---------------------------------------------------------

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


# --- the transports -------------------------------------------------------------------------

class Transport:
    """One message at a time each way, as text: :meth:`send`, then :meth:`receive` the other side's."""

    def send(self, text):
        raise NotImplementedError

    def receive(self):
        raise NotImplementedError


class SocketTransport(Transport):
    """A connected stream socket (:func:`send_frame`, :func:`recv_frame`); ``wait(sock)`` before each read."""

    def __init__(self, sock, wait=None):
        self.sock, self.wait = sock, wait

    def send(self, text):
        send_frame(self.sock, text)

    def receive(self):
        if self.wait is not None:
            self.wait(self.sock)
        return recv_frame(self.sock)


class InputTransport(Transport):
    """The kernel's stdin channel from the kernel's side: a message is the prompt of ``input()``, the
    other side's message what it returns (Jupyter's ``input_request``/``input_reply``)."""

    def __init__(self):
        self.prompt = ""

    def send(self, text):
        self.prompt = text

    def receive(self):
        return builtins.input(self.prompt)


# --- the peer -------------------------------------------------------------------------------

class End(Exception):
    """The other side ended the conversation (``{"op": "end"}``)."""


class RemoteError(RuntimeError):
    """A request failed on the other side: its message."""


class Peer:
    """One end of a conversation: its objects by handle, requests both ways over one :class:`Transport`.

    A request is a dict with an ``op``; its reply ``{"ok": encoded value}`` or ``{"error":
    error_data}``. The subclass says where its objects stay (``side``, ``other``), how a request
    and a reply are written on the wire (:meth:`wrap`, :meth:`unwrap`), which ops it runs
    (:meth:`run`; ``call`` and ``getattr`` of a public name here), what the other side's objects
    become (``proxy``), whether it describes package objects to be rebuilt (``describes``, the
    grader) or rebuilds them (``rebuild``, the kernel; never the grader), and at most how many
    messages it reads (``limit``).
    """

    side, other = "", ""
    proxy = Handle
    describes = rebuild = False
    limit = None
    reported = Exception                        # what a failing request answers as data

    def __init__(self, transport):
        self.transport, self.objects = transport, {}
        self.received = 0                       # messages read in this conversation
        self.waiting = False                    # the other side waits for a message of this end

    # -- values ---------------------------------------------------------------------------------
    def keep(self, obj):
        self.objects[id(obj)] = obj
        return id(obj)

    def handle(self, tag):
        """A handle the other side sent: one of the objects this end gave it, or a proxy of one of its own."""
        if tag.get("side") == self.side:
            if not isinstance(tag.get("id"), int) or tag["id"] not in self.objects:
                raise ChannelError(f"the {self.other} named an object the {self.side} did not give it")
            return self.objects[tag["id"]]
        return self.proxy(self, self.other, int(tag["id"]), bool(tag.get("callable")), str(tag.get("text", "")))

    def send(self, value):
        """``value`` as a message's JSON text (:func:`encode`)."""
        return encode(value, self.keep, self.side, self.describes)

    def decode(self, text):
        return decode(text, self.handle, rebuild=self.rebuild)

    # -- messages -------------------------------------------------------------------------------
    def post(self, message):
        """Send ``message`` (a dict)."""
        self.transport.send(json.dumps(message, allow_nan=True, separators=(",", ":")))
        self.waiting = False

    def receive(self):
        """The other side's next message (a dict); ChannelError past ``limit`` messages or on anything else."""
        text = self.transport.receive()
        self.received += 1
        if self.limit is not None and self.received > self.limit:
            raise ChannelError(f"the {self.other} sent more than {self.limit} messages in one cell")
        message = loads(text)
        self.waiting = True
        if not isinstance(message, dict):
            raise ChannelError(f"the {self.other} answered with something that is not the channel's data")
        return message

    def wrap(self, kind, body):
        """The wire message of a ``"request"`` or a ``"reply"``."""
        raise NotImplementedError

    def unwrap(self, message):
        """``(kind, body)`` of a message of the other side (:meth:`wrap`'s inverse there)."""
        raise NotImplementedError

    def exchange(self, message):
        """Send ``message``; answer the other side's requests until its reply comes; that reply."""
        while True:
            self.post(message)
            kind, body = self.unwrap(self.receive())
            if kind == "reply":
                return body
            message = self.wrap("reply", self.answer(body))

    def request(self, request):
        """The other side's answer to ``request`` (decoded); what failed there raised (:meth:`failure`)."""
        reply = self.exchange(self.wrap("request", request))
        if not isinstance(reply, dict):
            raise ChannelError(f"the {self.other} answered with something that is not the channel's data")
        if "error" in reply:
            raise self.failure(reply["error"] if isinstance(reply["error"], dict) else {})
        return self.decode(reply.get("ok"))

    def failure(self, error):
        """The exception a failed request raises here (``error``: the other side's :func:`error_data`)."""
        return RemoteError(f"the {self.other}'s {error.get('evalue', '')}")

    def answer(self, request):
        """Run the other side's ``request`` here: ``{"ok": encoded value}`` or ``{"error": ...}``."""
        try:
            return {"ok": self.send(self.run(request))}
        except End:
            raise
        except self.reported as exc:            # the code a request runs: report any failure as data
            return {"error": error_data(exc)}

    def run(self, request):
        op = request["op"]
        if op == "call":
            target = self.target(request["target"])
            return target(*self.decode(request["args"]), **self.decode(request["kwargs"]))
        if op == "getattr" and not str(request["name"]).startswith("_"):
            return getattr(self.target(request["target"]), str(request["name"]))
        raise ValueError(f"unknown request {op!r}")

    def target(self, ref):
        """The object of this end a request names."""
        return self.objects[int(ref)]

    # -- what a proxy of the other side's object asks (Handle) --------------------------------
    def call(self, handle, args, kwargs):
        return self.request({"op": "call", "target": handle._number, "args": self.send(tuple(args)),
                             "kwargs": self.send(dict(kwargs))})

    def getattr(self, handle, name):
        return self.request({"op": "getattr", "target": handle._number, "name": name})
