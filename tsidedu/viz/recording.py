"""A meshcat scene as one self-contained HTML page: the recordings of ``Viewer.save_html``.

meshcat's ``static_html()`` inlines each scene command as a ``fetch("data:...")`` whose
promises resolve in any order, and sends the animation (kept at the scene's root) before the
objects it moves. :func:`page` replays the same commands in order, the objects, properties and
poses first and the animations last, so the arm is assembled from the first frame, and adds
what a lecture hall and a phone need: a viewport meta tag, a title box with the legend, a
play/pause button and the camera distance for the viewport's shape (a phone upright sees the
whole motion too).
"""
from __future__ import annotations

import base64
import json
import os
import re
from html import escape
from pathlib import Path

__all__ = ["page", "page_commands", "scene_commands", "replay_order", "write"]

_FETCH = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
                    r'\.then\(res => res\.arrayBuffer\(\)\)\s*'
                    r'\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);')

#: the page's styles: the title box and the button scale with the viewport, never wider than it
STYLE = """
html, body { margin: 0; overflow: hidden; }
#tsidedu-header { position: absolute; top: 8px; left: 8px; z-index: 10; box-sizing: border-box;
  max-width: calc(100vw - 16px); font: clamp(14px, 1.6vw, 24px)/1.3 sans-serif;
  background: rgba(255,255,255,0.88); padding: 6px 10px; border-radius: 4px; pointer-events: none; }
#tsidedu-header .title { font-weight: bold; font-size: 1.2em; }
#tsidedu-header .swatch { display: inline-block; width: 1.8em; height: 0.45em; vertical-align: middle;
  margin-right: 0.4em; }
#tsidedu-play { position: absolute; left: 12px; bottom: 12px; z-index: 10; min-width: 48px; height: 48px;
  padding: 0 16px; font: bold 20px sans-serif; border: 0; border-radius: 24px; color: #fff;
  background: rgba(0,0,0,0.7); cursor: pointer; }
@media (max-width: 700px) { #tsidedu-header { top: 36px; } }
.dg.main .close-button { height: 32px !important; line-height: 32px !important; font-size: 16px !important; }
"""

#: the page's script: the commands in order, the camera for the viewport's shape, play/pause
SCRIPT = """
const tsideduCommands = COMMANDS, tsideduCamera = CAMERA;
for (const data of tsideduCommands) {
  viewer.handle_command_bytearray(Uint8Array.from(atob(data), c => c.charCodeAt(0)));
}
function tsideduFrame() {
  if (!tsideduCamera) return;
  const aspect = window.innerWidth / Math.max(1, window.innerHeight);
  let eye = tsideduCamera[0][1];
  for (const [a, e] of tsideduCamera) { if (a >= aspect) eye = e; }
  viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", eye);
  viewer.set_dirty();
}
tsideduFrame();
window.addEventListener("resize", tsideduFrame);
const tsideduButton = document.getElementById("tsidedu-play");
function tsideduLabel() {
  tsideduButton.textContent = viewer.animator.playing ? "\\u275a\\u275a pause" : "\\u25b6 play";
}
tsideduButton.addEventListener("click", () => {
  if (viewer.animator.playing) { viewer.animator.pause(); } else { viewer.animator.play(); }
  tsideduLabel();
});
setInterval(tsideduLabel, 500);
"""


def scene_commands(static_html):
    """The scene commands (msgpack bytes) that meshcat's ``static_html()`` inlines, in its order."""
    found = [base64.b64decode(data) for data in _FETCH.findall(static_html)]
    if not found and "MeshCat.Viewer" not in static_html:
        raise ValueError("static_html must be a page of meshcat's static_html(), got something else")
    return found


def page_commands(html):
    """The scene commands (msgpack bytes) that a recording of :func:`page` replays, in its order."""
    found = re.search(r"const tsideduCommands = (\[[^\]]*\])", html)
    if found is None:
        raise ValueError("html must be a recording written by tsidedu.viz.recording.page")
    return [base64.b64decode(data) for data in json.loads(found.group(1))]


def replay_order(commands):
    """``commands`` with every ``set_animation`` moved to the end (objects and poses first)."""
    import umsgpack

    def is_animation(data):
        return umsgpack.unpackb(data).get("type") == "set_animation"

    return [c for c in commands if not is_animation(c)] + [c for c in commands if is_animation(c)]


def page(static_html, title=None, caption=None, legend=(), reference_color=None, camera=None):
    """The recording: meshcat's page with its commands replayed in order (:func:`replay_order`),
    ``title`` (also the page's <title>), ``caption``, one ``legend`` swatch per ``(label, colour,
    what is drawn in it)`` and one for the reference tip path (``reference_color``), a play/pause button, and
    ``camera`` = ``[(aspect, eye), ...]`` (meshcat's y-up camera coordinates) from the widest
    aspect down: the page takes the eye of the narrowest aspect that is still >= its own.
    """
    commands = [base64.b64encode(c).decode("ascii") for c in replay_order(scene_commands(static_html))]
    start = static_html.index("var viewer = new MeshCat.Viewer")
    end = static_html.index("</script>", start)
    viewer_line = static_html[start:static_html.index(";", start) + 1]
    script = viewer_line + SCRIPT.replace("COMMANDS", json.dumps(commands)).replace(
        "CAMERA", json.dumps(None if camera is None else [[float(a), [float(x) for x in e]] for a, e in camera]))
    html = static_html[:start] + script + static_html[end:]
    name = escape(title or "tsidedu recording")
    head = (f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{name}</title><style>{STYLE}</style>")
    html = re.sub(r"<title>MeshCat</title>", head, html, count=1)
    box = _header(name if (title or legend) else None, caption, legend, reference_color)
    button = '<button id="tsidedu-play" type="button" aria-label="play or pause the motion">\u25b6 play</button>'
    return html.replace("<body>", "<body>" + box + button, 1)


def _header(name, caption, legend, reference_color):
    if name is None:
        return ""
    rows = [f"<div class='title'>{name}</div>"]
    if caption:
        rows.append(f"<div style='max-width:46em'>{escape(caption)}</div>")
    for label, color, kind in legend:
        rows.append(f"<div class='tsidedu-legend'><span class='swatch' style='background:#{color:06x}'></span>"
                    f"{escape(label)} <span style='color:#555'>({kind})</span></div>")
    if legend and reference_color is not None:
        rows.append(f"<div class='tsidedu-legend'><span class='swatch' style='background:#{reference_color:06x}'>"
                    "</span>reference tip path</div>")
    return "<div id='tsidedu-header'>" + "".join(rows) + "</div>"


def write(html, path):
    """Write the page ``html`` to ``path`` (folders created; it opens offline from file://)."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path must be a file name (str or pathlib.Path), got {type(path).__name__}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html, encoding="utf-8")
    return path
