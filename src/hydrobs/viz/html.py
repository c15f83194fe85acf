"""Export a run's animation as one self-contained HTML file (no server, opens from disk).

The scene is recorded offline (:class:`hydrobs.viz.offline.RecordingWindow`, same page as
meshcat's ``static_html()``) and a small script is added that

* shows a legend of the overlays drawn, the run time of the frame on screen and the run's
  events (fault onsets and detections, highlighted once they have happened);
* accepts ``#t=<seconds>`` in the address (run time): the page opens paused at that time,
  e.g. ``run.html#t=4.5``;
* exposes ``window.hydrobs.seek(t)``, ``.time()`` (run time on screen) and ``.ready``.

Meshcat's own controls (play, pause, reset, time scrubber, speed) stay in the panel at the
top right ("Open Controls").
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .scene import COLORS, LABELS, RunScene, SceneInfo, _hex

_HUD = """
<div id="hydrobs-hud" style="position:absolute;left:10px;top:8px;font:13px/1.35 sans-serif;
 color:#222;background:rgba(255,255,255,0.72);padding:6px 9px;border-radius:4px;
 max-width:46vw;pointer-events:none"></div>
<script>
(function () {
  var cfg = __CONFIG__;
  var hud = document.getElementById("hydrobs-hud");
  var api = {ready: false, config: cfg};
  window.hydrobs = api;
  function esc(s) { return String(s).replace(/[&<>]/g, function (c) {
    return {"&": "&amp;", "<": "&lt;", ">": "&gt;"}[c]; }); }
  function animTime(a) {
    return a.actions.reduce(function (m, x) { return Math.max(m, x.time); }, 0); }
  function shownTime(a) {
    // while playing: the actions' time; after the end meshcat resets the actions (the last
    // frame stays on screen) and keeps the last time in a.time, which seek also sets
    return a.playing ? animTime(a) : a.time; }
  function draw(a) {
    var tr = cfg.t0 + cfg.speed * shownTime(a);
    var h = "<b>" + esc(cfg.title) + "</b><br>t = " + tr.toFixed(2) + " s of " +
            cfg.t1.toFixed(2) + " s" + (cfg.speed != 1 ? " (x" + cfg.speed + ")" : "");
    cfg.legend.forEach(function (l) {
      h += "<br><span style='display:inline-block;width:10px;height:10px;background:" +
           l.color + ";margin-right:5px'></span>" + esc(l.label); });
    cfg.events.forEach(function (e) {
      var on = tr >= e.t - 1e-9;
      h += "<br><span style='color:" + (on ? e.color : "#999") + "'>" +
           (on ? "&#9679; " : "&#9675; ") + e.t.toFixed(2) + " s: " + esc(e.text) + "</span>"; });
    hud.innerHTML = h;
  }
  function start(a) {
    api.seek = function (t) {
      var ta = Math.max(0, Math.min(a.duration, (t - cfg.t0) / cfg.speed));
      a.pause(); a.seek(ta); a.display_progress(ta); draw(a); };
    api.time = function () { return cfg.t0 + cfg.speed * shownTime(a); };
    var m = window.location.hash.match(/[#&]t=([-+0-9.eE]+)/);
    if (m) { api.seek(parseFloat(m[1])); }
    api.ready = true;
    document.title = "hydrobs: " + cfg.title;
    (function loop() { draw(a); requestAnimationFrame(loop); })();
  }
  (function wait() {
    var a = (typeof viewer !== "undefined") ? viewer.animator : null;
    if (!a || a.actions.length == 0) { setTimeout(wait, 30); return; }
    start(a);
  })();
})();
</script>
"""


def hud_config(info: SceneInfo, title: str) -> dict:
    """The legend/time/events data the page's script shows."""
    legend = []
    for key in info.overlays:
        if key == "faults":
            for k in ("fault_onset", "fault_detected"):
                legend.append({"label": LABELS[k], "color": _hex(COLORS[k])})
        elif key in LABELS:
            legend.append({"label": LABELS[key], "color": _hex(COLORS[key])})
    events = [{"t": e["t"], "text": e["text"], "color": _hex(COLORS[e["kind"]])}
              for e in info.events]
    return {"title": title, "robot": info.robot, "t0": info.t0, "t1": info.t1,
            "speed": info.speed, "fps": info.fps, "duration": info.duration_s,
            "legend": legend, "events": events}


def scene_html(result, *, robot=None, speed: float = 1.0, fps: float = 30.0,
               title: str | None = None, play: bool = True) -> tuple[str, SceneInfo]:
    """The self-contained page of a run's animation and what it shows."""
    from .offline import offline_visualizer
    scene = RunScene(result, robot=robot, speed=speed, fps=fps)
    vis = offline_visualizer()
    info = scene.draw(vis)
    vis.set_animation(scene.animation(), play=play, repetitions=1)
    page = vis.window.static_html()
    name = getattr(result, "name", "") or ""
    title = title or (f"{info.robot}: {name}" if name else info.robot)
    hud = _HUD.replace("__CONFIG__", script_json(hud_config(info, title)))
    cut = page.rfind("</body>")
    page = page[:cut] + hud + page[cut:]
    page = page.replace("<title>MeshCat</title>",
                        f"<title>hydrobs: {_html_escape(title)}</title>", 1)
    return page, info


_SCRIPT_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026",
                   "\u2028": "\\u2028", "\u2029": "\\u2029"}


def script_json(obj) -> str:
    """``obj`` as a JavaScript literal that is safe inside an HTML ``<script>`` element: JSON
    with ``<``, ``>``, ``&`` and the line separators U+2028 / U+2029 written as ``\\uXXXX``
    escapes, so that no run name, label or event text can close the script (``</script>``),
    open an HTML comment (``<!--``, which with ``<script`` makes the parser swallow the
    page's closing tag) or end a line inside a string. ``json.loads`` reads it back
    unchanged."""
    text = json.dumps(obj, ensure_ascii=True)
    for ch, esc in _SCRIPT_ESCAPES.items():
        text = text.replace(ch, esc)
    return text


def _html_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def export_html(result, path: str | os.PathLike, *, fps: float = 30.0, speed: float = 1.0,
                robot=None, title: str | None = None) -> Path:
    """Write the run's animation to ``path`` (``.html`` appended if missing) as one file that
    plays offline in a browser; return the path.

    Parameters
    ----------
    result : a :class:`hydrobs.sim.SimResult` (or an object with its fields).
    path : output file.
    fps : animation frames per playback second, in (0, 1000]; a long run is thinned to at most
        6000 frames.
    speed : playback speed in [0.001, 1000], 1 = real time.
    robot : the robot, if the run does not name it (see :func:`hydrobs.viz.scene.resolve_robot`).
    title : shown in the page (default: robot and run name).
    """
    from ..sim.result import atomic_write
    path = Path(path).expanduser().resolve()
    if path.suffix.lower() not in (".html", ".htm"):
        path = path.with_name(path.name + ".html")
    page, _ = scene_html(result, robot=robot, speed=speed, fps=fps, title=title)
    data = page.encode("utf-8")
    return atomic_write(path, lambda f: f.write(data))


def notebook_view(result, *, height: int = 420, **kwargs):
    """An ``IPython.display.HTML`` that embeds the run's animation in a notebook cell
    (an iframe holding the exported page, so it needs no server and survives in the saved
    notebook). ``kwargs`` as for :func:`export_html`."""
    from .._optional import require
    HTML = require("IPython.display", "notebooks", "hydrobs.viz.notebook_view").HTML
    page, _ = scene_html(result, **kwargs)
    src = page.replace("&", "&amp;").replace('"', "&quot;")
    return HTML(f'<div style="height:{int(height)}px;width:100%;resize:both;overflow:hidden">'
                f'<iframe srcdoc="{src}" style="width:100%;height:100%;border:none"></iframe>'
                "</div>")


def snapshot(result, out, *, t: float | None = None, size: tuple[int, int] = (800, 600),
             budget_ms: int = 5000, **kwargs) -> Path:
    """A PNG of the run at run time ``t`` (default: its end), rendered by headless Chromium
    from the exported page (for reports and notebooks that must work without JavaScript).
    ``kwargs`` as for :func:`export_html`. Needs Chromium (:func:`hydrobs.viz.browser.
    find_chromium`); raises :class:`hydrobs.viz.ViewerError` without it."""
    import tempfile

    from .browser import screenshot
    with tempfile.TemporaryDirectory(prefix="hydrobs-snapshot-") as d:
        page = export_html(result, Path(d) / "run.html", **kwargs)
        t_show = float(result.t[-1]) if t is None else float(t)
        return screenshot(page.as_uri() + f"#t={t_show!r}", out, size=size,
                          budget_ms=budget_ms)
