"""Worked examples in the grader: the withheld references a lecture's worked examples call, computed here.

While ``make grade`` runs, the kernel's package lacks the references of the lecture graded
(:mod:`tsidedu.instructor.withhold`); a worked example of the source notebook that calls one
(:func:`tsidedu.grading.channel.withheld`) connects to :class:`WorkedExamples`' unix socket in
the kernel's private folder and gets the value from :class:`ReferencePeer`, the grader's end
of that one conversation (:class:`tsidedu.instructor.verdict.GraderPeer`: plain data only, the
kernel's callables called back as proxies), so the example shows what it shows in the lab.
:class:`tsidedu.instructor.preprocessors.VerdictExecute` opens the service around each cell.
"""
from __future__ import annotations

import contextlib
import logging
import os
import select
import threading
import time

from tsidedu.grading.peer import ChannelError, SocketTransport
from tsidedu.instructor.source import cell_key
from tsidedu.instructor.supervised import REFERENCE_NAME
from tsidedu.instructor.verdict import GraderPeer, listen

__all__ = ["WorkedExamples", "ReferencePeer", "FIRST_REQUEST"]

#: seconds from a worked example's connection to its request
FIRST_REQUEST = 2.0
log = logging.getLogger(__name__)


class ReferencePeer(GraderPeer):
    """The grader's end of one conversation a worked example's withheld call opens (a unix socket).

    The kernel's :func:`tsidedu.grading.channel.withheld` connects, asks for one reference
    (plain-data arguments; a callable or an object of the notebook is a proxy whose calls go
    back to the kernel) and gets its value; ``messages``: what the cell has sent already.
    """

    def __init__(self, conn, deadline, grant, messages=0):
        super().__init__(SocketTransport(conn, self.wait), deadline, grant, messages)

    def serve(self):
        """Answer the kernel's one request for a reference (through its callbacks).

        The request must come within :data:`FIRST_REQUEST` seconds of the connection (a
        withheld call asks at once): a connection held open unused does not block the cell's.
        """
        deadline, self.deadline = self.deadline, min(self.deadline, time.monotonic() + FIRST_REQUEST)
        first = self.receive()
        self.deadline = deadline
        request = first.get("callback")
        if not isinstance(request, dict) or request.get("op") != "reference":
            raise ChannelError("a worked example's connection must ask for a reference")
        self.post(self.answer(request))

    def wait(self, source):
        left = self.deadline - time.monotonic()
        if left <= 0 or not select.select([source], [], [], left)[0]:
            raise TimeoutError("the worked example was still running after the time limit")


class WorkedExamples:
    """Withheld references computed in the grader for a lecture's worked examples.

    While a worked example of the source notebook runs (:meth:`open`: a cell whose id and
    source are those of a cell of ``solutions/``, :func:`tsidedu.instructor.source.cell_key`),
    a withheld function it calls is computed here from the arguments the kernel sends (plain
    data; a notebook callable stays in the kernel and is called back), one connection at a
    time, at most :data:`~tsidedu.instructor.verdict.MAX_REQUESTS` messages per cell, so a worked example shows what it
    shows in the lab. Every connection is closed when the cell ends; one made before it
    opened is dropped. Any other cell -- an answer, a test, a cell the student inserted or
    edited -- has every connection closed unanswered (its call raises ``Withheld``).
    ``folder``: the kernel's private folder (the socket is ``reference.sock`` there, the
    kernel's ``TSIDEDU_REFERENCE_SOCKET``); ``names``: the dotted names withheld; ``keys``: the
    source's worked-example cell keys.
    """

    def __init__(self, folder, names, keys):
        self.listener, self.path = listen(folder, REFERENCE_NAME)
        self.names, self.keys = set(names), frozenset(keys)
        self._window = None                       # {"deadline", "messages"} while a worked example runs
        self._conn, self._lock, self._idle = None, threading.Lock(), threading.Event()
        self._idle.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tsidedu-worked-examples", daemon=True)
        if self.listener is not None:
            self.listener.setblocking(False)      # accept() never waits: two threads take from it
            self._thread.start()

    @contextlib.contextmanager
    def open(self, cell, timeout):
        """Serve the references while ``cell`` runs (at most ``timeout`` s), if it is a worked example of the source."""
        if self.listener is None or cell_key(cell) not in self.keys:
            yield
            return
        self._drop_pending()
        self._window = {"deadline": time.monotonic() + timeout, "messages": 0}
        try:
            yield
        finally:
            self._window = None
            with self._lock:
                if self._conn is not None:
                    with contextlib.suppress(OSError):
                        self._conn.shutdown(2)    # a conversation still open ends with its cell
            self._idle.wait()
            self._drop_pending()

    def _drop_pending(self):
        """Close every connection waiting to be accepted (made outside a worked example)."""
        with contextlib.suppress(OSError):
            while True:
                conn, _ = self.listener.accept()
                conn.close()

    def _run(self):
        while not self._stop.is_set():
            if not select.select([self.listener], [], [], 0.2)[0]:
                continue
            self._idle.clear()
            try:
                with contextlib.suppress(OSError):
                    conn, _ = self.listener.accept()
                    with contextlib.closing(conn):
                        self._serve(conn)
            except Exception:       # a fault of this end: that call goes unanswered, later ones are served
                log.exception("a worked example's withheld call could not be answered")
            finally:
                self._idle.set()

    def _serve(self, conn):
        window = self._window
        if window is None:
            return
        with self._lock:
            self._conn = conn
        peer = ReferencePeer(conn, window["deadline"], self.names, window["messages"])
        try:
            with contextlib.suppress(ChannelError, TimeoutError, OSError, ValueError, KeyError):
                peer.serve()
        finally:
            window["messages"] = peer.received
            with self._lock:
                self._conn = None

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self.listener is not None:
            self.listener.close()
            with contextlib.suppress(OSError):
                os.unlink(self.path)
