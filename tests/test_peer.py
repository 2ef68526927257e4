"""One channel protocol with two ends (tsidedu.grading.peer): the kernel's end (tsidedu.grading.channel.serve)
and the grader's (tsidedu.instructor.verdict.GraderPeer) over a unix socket, calls nested both ways, and the
bounds the grader's end keeps; then a test cell against a real kernel over the socket and over stdin."""
import json
import socket
import tempfile
import threading
import time

import numpy as np
import pytest

from tsidedu.grading import channel, peer
from tsidedu.instructor import verdict


class Script(peer.Transport):
    """A transport that reads the given messages and records what is sent."""

    def __init__(self, *messages):
        self.messages, self.sent = list(messages), []

    def send(self, text):
        self.sent.append(json.loads(text))

    def receive(self):
        return self.messages.pop(0)


@pytest.fixture
def kernel_end():
    """(the grader's end, the kernel's namespace): channel.serve in a thread on a socket the grader listens on."""
    folder = tempfile.mkdtemp(prefix="tsidedu-peer-")
    listener, path = verdict.listen(folder)
    namespace = {"np": np, "twice": lambda x: 2 * x, "apply": lambda f, *a: f(*a) + 1,
                 "boom": lambda: 1 / 0}
    thread = threading.Thread(target=channel.serve, args=(path, namespace), daemon=True)
    thread.start()
    conn, _ = listener.accept()
    conn.settimeout(30)
    grader = verdict.GraderPeer(peer.SocketTransport(conn), time.monotonic() + 30)
    assert grader.receive() == {"ready": True}
    yield grader, namespace
    grader.post({"op": "end"})
    thread.join(10)
    assert not thread.is_alive()
    conn.close()
    listener.close()


def test_calls_nest_both_ways(kernel_end):
    grader, namespace = kernel_end
    names = grader.request({"op": "describe", "names": ["twice", "apply", "np", "nothing"]})
    assert names["np"] == {"kind": "module", "name": "numpy"} and names["nothing"] == {"kind": "missing"}
    twice, apply = names["twice"]["value"], names["apply"]["value"]
    assert isinstance(twice, verdict.KernelProxy) and twice(np.arange(3)).tolist() == [0, 2, 4]
    # grader -> kernel (apply) -> grader (the lambda) -> kernel (twice): 2 * 3 + 1, then + 1 in apply
    assert apply(lambda x: twice(x) + 1, 3) == 8
    with pytest.raises(verdict.KernelError, match="the grader's division by zero"):   # a grader callable failed
        apply(lambda x: x / 0, 1)
    with pytest.raises(verdict.KernelError, match="division by zero") as error:        # the kernel's own failure
        grader.request({"op": "describe", "names": ["boom"]})["boom"]["value"]()
    assert type(error.value).__name__ == "ZeroDivisionError"
    assert namespace["twice"](2) == 4                                       # the kernel's objects are untouched


def test_the_grader_refuses_what_it_did_not_give():
    grader = verdict.GraderPeer(None, time.monotonic() + 30)
    with pytest.raises(peer.ChannelError, match="the kernel named an object the grader did not give it"):
        grader.handle({"side": "grader", "id": 12345})
    secret = grader.keep(type("Robot", (), {"_key": 1, "mass": 2.0})())
    assert grader.answer({"op": "getattr", "target": secret, "name": "mass"}) == {"ok": "2.0"}
    assert grader.answer({"op": "getattr", "target": secret, "name": "_key"})["error"]["ename"] == "ValueError"
    refused = grader.answer({"op": "reference", "name": "tsidedu.response.pd_gains", "arguments": "{}"})
    assert refused["error"]["ename"] == "PermissionError"                   # not granted to this conversation
    with pytest.raises(peer.ChannelError, match="unknown tag 'dataclass'"):  # nothing is rebuilt here
        grader.decode('{"$": "dataclass", "class": "tsidedu.motor:DCMotorLink", "fields": {}}')


def test_the_grader_bounds_the_conversation():
    grader = verdict.GraderPeer(Script("{}", "[1]", '{"surprise": 1}'), time.monotonic() + 30,
                                messages=verdict.MAX_REQUESTS - 3)
    assert grader.receive() == {}
    with pytest.raises(peer.ChannelError, match="not the channel's data"):
        grader.receive()
    with pytest.raises(peer.ChannelError, match="out of turn"):
        grader.exchange({"op": "describe", "names": []})
    with pytest.raises(peer.ChannelError, match=f"more than {verdict.MAX_REQUESTS} messages"):
        verdict.GraderPeer(Script("{}"), 0.0, messages=verdict.MAX_REQUESTS).receive()


def test_a_frame_over_the_limit_is_refused_at_its_header():
    a, b = socket.socketpair()
    with a, b:
        a.sendall((peer.MAX_MESSAGE + 1).to_bytes(8, "big"))
        with pytest.raises(peer.ChannelError, match="too large"):
            peer.recv_frame(b)


@pytest.mark.parametrize("transport", ["socket", "stdin"])
def test_a_test_cell_runs_in_the_grader_against_a_real_kernel(transport):
    from jupyter_client.manager import start_new_kernel

    km, kc = start_new_kernel(kernel_name="python3")
    try:
        kc.execute_interactive("import tsidedu.grading.channel\ndef f(x):\n    print('in the kernel')\n"
                               "    return 2 * x\n", timeout=60)
        workdir = tempfile.mkdtemp(prefix="tsidedu-peer-") if transport == "socket" else None
        source = "import numpy as np\nassert np.array_equal(f(np.arange(3)), [0, 2, 4])\nf(1.5)\n"
        outputs = verdict.run_test_cell(source, km.get_connection_info(session=False), timeout=60,
                                        workdir=workdir)
        assert [o["output_type"] for o in outputs] == ["stream", "execute_result"], outputs
        assert outputs[0]["text"].count("in the kernel") == 2 and outputs[1]["data"]["text/plain"] == "3.0"
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)


def test_a_worked_example_gets_every_withheld_call_it_makes_answered(tmp_path, monkeypatch):
    """One worked-example cell calling a withheld reference twice: both calls answered by the grader (two
    connections in one window), the values the package's own; outside the window the call is Withheld."""
    from nbformat.v4 import new_code_cell

    from tsidedu.instructor.source import cell_key
    from tsidedu.instructor.worked_examples import WorkedExamples
    from tsidedu.response import overshoot

    cell = new_code_cell("overshoot(0.5), overshoot(0.7)")
    worked = WorkedExamples(str(tmp_path), {"tsidedu.response.overshoot"}, {cell_key(cell)})
    monkeypatch.setenv(channel.REFERENCE_SOCKET, worked.path)
    socket.setdefaulttimeout(10.0)        # a call left unanswered fails (Withheld) instead of waiting for ever
    try:
        with worked.open(cell, 20.0):
            values = [channel.withheld("tsidedu.response.overshoot", "02_second_order", {"zeta": z})
                      for z in (0.5, 0.7, 0.9)]
        assert values == [overshoot(0.5), overshoot(0.7), overshoot(0.9)]
        with pytest.raises(channel.Withheld):
            channel.withheld("tsidedu.response.overshoot", "02_second_order", {"zeta": 0.5})
    finally:
        socket.setdefaulttimeout(None)
        worked.close()


def test_a_fault_answering_one_withheld_call_leaves_the_next_answered(tmp_path, monkeypatch, caplog):
    """An unexpected error in the grader's end of one call: that call is Withheld and the error logged; the
    service goes on and answers the next call of the same worked example."""
    from nbformat.v4 import new_code_cell

    from tsidedu.instructor import worked_examples
    from tsidedu.instructor.source import cell_key
    from tsidedu.response import overshoot

    serve, calls = worked_examples.ReferencePeer.serve, []

    def faulty_once(peer):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("a bug of the grader's end")
        return serve(peer)

    monkeypatch.setattr(worked_examples.ReferencePeer, "serve", faulty_once)
    cell = new_code_cell("overshoot(0.5)")
    worked = worked_examples.WorkedExamples(str(tmp_path), {"tsidedu.response.overshoot"}, {cell_key(cell)})
    monkeypatch.setenv(channel.REFERENCE_SOCKET, worked.path)
    socket.setdefaulttimeout(10.0)
    try:
        with worked.open(cell, 20.0):
            with pytest.raises(channel.Withheld):
                channel.withheld("tsidedu.response.overshoot", "02_second_order", {"zeta": 0.5})
            value = channel.withheld("tsidedu.response.overshoot", "02_second_order", {"zeta": 0.7})
        assert value == overshoot(0.7) and len(calls) == 2
        assert "a bug of the grader's end" in caplog.text
    finally:
        socket.setdefaulttimeout(None)
        worked.close()
