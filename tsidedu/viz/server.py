"""One meshcat server per process (kernel), bound to 127.0.0.1, closed at exit.

meshcat-python's ``ZMQWebSocketBridge`` (the ``meshcat-server`` command) binds its
ZMQ socket to ``host`` (127.0.0.1) but starts its web/websocket server with
``app.listen(port)``, which listens on *every* interface (0.0.0.0 and ::); its
command line has no host option. The ``LocalBridge`` of :func:`main` passes ``address=host`` to
``listen``, so both sockets are local unless the caller asks for another host.

``python -m tsidedu.viz.server --host 127.0.0.1 --parent PID`` runs the bridge; it
prints ``zmq_url=...`` and ``web_url=...`` and exits when its parent process has gone
(a killed kernel does not leave a server behind). :func:`get_server` starts it once
per process and reuses it; :func:`headless` says when no server may start at all.
"""
from __future__ import annotations

import argparse
import atexit
import contextlib
import functools
import io
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings

from .._checks import as_positive

__all__ = ["headless", "get_server", "close_servers", "MeshcatServer"]

_SERVERS = {}


def _checked_host(host):
    if not isinstance(host, str) or not host:
        raise ValueError(f"host must be an interface name or address such as '127.0.0.1', got {host!r}")
    return host


def meshcat_package():
    """The meshcat package (its import of pyzmq's deprecated ioloop silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.servers.tree
        import meshcat.servers.zmqserver
    return meshcat


def headless():
    """True when viewers must not start a server: nbgrader runs (``NBGRADER_EXECUTION``
    set) or headless tests (``TSIDEDU_HEADLESS`` = 1/true/yes).

    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"TSIDEDU_HEADLESS": "1"}):
    ...     headless()
    True
    """
    if os.environ.get("NBGRADER_EXECUTION"):
        return True
    return os.environ.get("TSIDEDU_HEADLESS", "").strip().lower() in ("1", "true", "yes")


class MeshcatServer:
    """A meshcat server subprocess on ``host`` and a ``meshcat.Visualizer`` connected to it.

    ``url`` is the page to open (``http://127.0.0.1:7000/static/`` for the first one),
    ``pid`` the server's process id, ``visualizer`` the client. ``close()`` stops it.
    """

    def __init__(self, host="127.0.0.1", timeout=30.0):
        import zmq

        self.host = _checked_host(host)
        timeout = as_positive(timeout, "timeout")
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "tsidedu.viz.server", "--host", host, "--parent", str(os.getpid())],
            stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            urls = dict(self._read_line().split("=", 1) for _ in range(2))
            self.zmq_url, self.url = urls["zmq_url"], urls["web_url"]
        except Exception:
            self.close()
            raise
        with contextlib.redirect_stdout(io.StringIO()):     # meshcat prints the URL itself
            self.visualizer = meshcat_package().Visualizer(zmq_url=self.zmq_url)
        socket = self.visualizer.window.zmq_socket
        socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))   # a dead server raises, never hangs
        socket.setsockopt(zmq.LINGER, 0)

    @property
    def pid(self):
        return self.process.pid

    def _read_line(self):
        line = self.process.stdout.readline().decode().strip()
        if not line:
            self.process.wait(timeout=10)
            self._log.seek(0)
            raise RuntimeError(f"the meshcat server exited (code {self.process.returncode}):\n"
                               + self._log.read().decode(errors="replace")[-2000:])
        return line

    def alive(self):
        return self.process.poll() is None

    def clients(self):
        """Number of browser pages connected to the server now."""
        socket = self.visualizer.window.zmq_socket
        socket.send(b"clients")
        return int(socket.recv())

    def wait_for_clients(self, timeout=20.0):
        """Wait until a browser page is connected (True) or ``timeout`` seconds have passed (False)."""
        deadline = time.monotonic() + timeout
        while self.clients() == 0:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.2)
        return True

    def claim(self, label):
        """A new view for a viewer of ``label`` that takes over the scene; returns the view's page.

        The page (``/tsidedu/view/N`` on this server) shows the scene while this claim is the
        last one; once a later viewer claims the server it says so (naming that viewer's
        robot) instead of showing another robot.
        """
        if not isinstance(label, str) or not label:
            raise ValueError(f"label must be a non-empty name of what the view shows, got {label!r}")
        socket = self.visualizer.window.zmq_socket
        socket.send_multipart([b"claim", label.encode()])
        view = int(socket.recv())
        return f"{page_root(self.url)}tsidedu/view/{view}"

    def close(self):
        """Stop the server process (idempotent)."""
        if self.alive():
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process.stdout.close()
        self._log.close()

    def __repr__(self):
        return f"MeshcatServer(url={self.url!r}, pid={self.pid}, alive={self.alive()})"


def page_root(url, environ=None):
    """Where the browser finds the server of ``url`` (``http://127.0.0.1:PORT/static/``): that
    server, or, in a kernel of a JupyterHub user's server (``JUPYTERHUB_SERVICE_PREFIX`` set),
    the path ``{prefix}proxy/PORT/`` under the lab's own address (jupyter-server-proxy), since
    127.0.0.1 in the student's browser is the student's machine, not the hub's.

    >>> page_root("http://127.0.0.1:7000/static/", {})
    'http://127.0.0.1:7000/'
    >>> page_root("http://127.0.0.1:7000/static/", {"JUPYTERHUB_SERVICE_PREFIX": "/user/ada/"})
    '/user/ada/proxy/7000/'
    """
    environ = os.environ if environ is None else environ
    server = url.rsplit("/static/", 1)[0]
    prefix = environ.get("JUPYTERHUB_SERVICE_PREFIX", "")
    if not prefix:
        return server + "/"
    return f"{prefix.rstrip('/')}/proxy/{server.rsplit(':', 1)[1]}/"


def get_server(host="127.0.0.1"):
    """The process's meshcat server on ``host``: started on first use, then reused.

    Bound to 127.0.0.1 unless ``host`` says otherwise (e.g. "0.0.0.0" to serve a
    classroom network, explicitly). Stopped by :func:`close_servers` at exit.

    >>> server = get_server()                 # doctest: +ELLIPSIS
    meshcat viewer: http://127.0.0.1:.../static/
    >>> get_server() is server, server.alive()
    (True, True)
    >>> close_servers(); server.alive()
    False
    """
    server = _SERVERS.get(_checked_host(host))
    if server is None or not server.alive():
        server = _SERVERS[host] = MeshcatServer(host)
        print(f"meshcat viewer: {server.url}")
    return server


@atexit.register
def close_servers():
    """Stop every server this process started (registered with ``atexit``)."""
    while _SERVERS:
        _SERVERS.popitem()[1].close()


#: a viewer's page: the meshcat scene, replaced by a notice once a later viewer claims the server
VIEW_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>tsidedu meshcat view</title>
<style>html, body { margin: 0; height: 100%; overflow: hidden; }
iframe { border: 0; width: 100%; height: 100%; }
.tsidedu-replaced { display: none; box-sizing: border-box; height: 100%; padding: 1.5em;
  font: 16px/1.4 sans-serif; color: #333; background: #f4f4f4; }
#tsidedu-play { position: absolute; left: 10px; bottom: 10px; min-width: 44px; height: 44px; padding: 0 14px;
  font: bold 18px sans-serif; border: 0; border-radius: 22px; color: #fff; background: rgba(0,0,0,0.7);
  cursor: pointer; display: none; }</style></head>
<body><iframe src="../scene" title="meshcat scene"></iframe><div class="tsidedu-replaced"></div>
<button id="tsidedu-play" type="button" aria-label="play or pause the motion"></button>
<script>
const button = document.getElementById("tsidedu-play");
function animator() {
  const frame = document.querySelector("iframe");
  const viewer = frame && frame.contentWindow && frame.contentWindow.viewer;
  return viewer && viewer.animator && viewer.animator.duration > 0 ? viewer.animator : null;
}
function label() {
  const a = animator();
  button.style.display = a ? "block" : "none";
  if (a) button.textContent = a.playing ? "\u275a\u275a pause" : "\u25b6 play";
}
button.addEventListener("click", () => {
  const a = animator();
  if (!a) return;
  if (a.playing) { a.pause(); } else { if (a.time >= a.duration) a.reset(); a.play(); }
  label();
});
setInterval(label, 500);
const view = VIEW, shows = SHOWS;
async function look() {
  let owner;
  try { owner = await (await fetch("../owner", {cache: "no-store"})).json(); } catch (e) { return; }
  if (owner.view === view) return;
  clearInterval(timer);
  document.querySelector("iframe").remove();
  const note = document.querySelector(".tsidedu-replaced");
  note.textContent = "This view of " + shows + " was replaced: a later viewer (" + owner.shows +
    ") now uses this meshcat server. Run this cell again to see " + shows + " here.";
  note.style.display = "block";
}
const timer = setInterval(look, 1000);
look();
</script></body></html>
"""


#: meshcat's page, connected to the websocket under the page's own path (also behind a proxy such as
#: jupyter-server-proxy's ``{base_url}proxy/PORT/``; meshcat's own page connects to the host's root)
SCENE_PAGE = r"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>MeshCat</title><style>body { margin: 0; } #meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
</style></head>
<body><div id="meshcat-pane"></div>
<script src="../static/main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
const root = location.pathname.replace(/tsidedu\/scene\/?$/, "");
viewer.connect((location.protocol === "https:" ? "wss://" : "ws://") + location.host + root);
</script></body></html>
"""


def paused(animation):
    """A packed meshcat ``set_animation`` command with ``play`` off (the motion waits at its first frame)."""
    import umsgpack

    command = umsgpack.unpackb(animation)
    command["options"] = {**command.get("options", {}), "play": False}
    return umsgpack.packb(command)


def main(argv=None):
    """Run a ``LocalBridge`` until killed or until the parent process exits."""
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.tree import walk
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LocalBridge(ZMQWebSocketBridge):
        """``ZMQWebSocketBridge`` whose web server listens on ``host`` only, which answers
        ``clients`` with the number of connected browser pages, and ``claim LABEL`` with the
        number N of a new view: ``/tsidedu/view/N`` shows the scene until a later claim."""

        def make_app(self):
            self.views = {}                       # view number -> what it shows
            app = super().make_app()
            app.add_handlers(r".*", [(r"/tsidedu/owner", OwnerHandler, {"bridge": self}),
                                     (r"/tsidedu/scene", SceneHandler, {"bridge": self}),
                                     (r"/tsidedu/view/([0-9]+)", ViewHandler, {"bridge": self})])
            app.listen = functools.partial(app.listen, address=self.host)
            return app

        def send_scene(self, websocket):
            """A page that connects gets the scene's objects and poses first, then the last motion,
            paused at its first frame (meshcat sends the motion first, before the arm it moves,
            and plays it: a page opened later showed the arm in pieces)."""
            nodes = list(walk(self.tree))
            for node in nodes:
                for data in [node.object, *node.properties, node.transform]:
                    if data is not None:
                        websocket.write_message(data, binary=True)
            for node in nodes:
                if node.animation is not None:
                    websocket.write_message(paused(node.animation), binary=True)

        def handle_zmq(self, frames):
            if frames[0] == b"clients":
                self.zmq_socket.send(str(len(self.websocket_pool)).encode())
            elif frames[0] == b"claim" and len(frames) == 2:
                self.views[len(self.views) + 1] = frames[1].decode(errors="replace")
                self.zmq_socket.send(str(len(self.views)).encode())
            else:
                super().handle_zmq(frames)

    class OwnerHandler(tornado.web.RequestHandler):
        def initialize(self, bridge):
            self.bridge = bridge

        def get(self):
            views = self.bridge.views
            self.set_header("Cache-Control", "no-store")
            self.write({"view": len(views), "shows": views.get(len(views), "")})

    class SceneHandler(OwnerHandler):
        def get(self):
            self.set_header("Cache-Control", "no-store")
            self.write(SCENE_PAGE)

    class ViewHandler(OwnerHandler):
        def get(self, view):
            view = int(view)
            if view not in self.bridge.views:
                raise tornado.web.HTTPError(404)
            shows = json.dumps(self.bridge.views[view]).replace("<", "\\u003c")   # a label cannot close the script
            self.write(VIEW_PAGE.replace("VIEW", str(view)).replace("SHOWS", shows))

    parser = argparse.ArgumentParser(description="meshcat server bound to one host")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--parent", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)
    bridge = LocalBridge(host=args.host)
    print(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}", flush=True)
    sys.stdout = sys.stderr                                 # nobody reads stdout any more
    if args.parent is not None:
        def watch():
            if os.getppid() != args.parent:
                tornado.ioloop.IOLoop.current().stop()
        tornado.ioloop.PeriodicCallback(watch, 1000).start()
    bridge.run()


if __name__ == "__main__":
    main()
