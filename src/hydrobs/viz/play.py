"""Live playback of a run in the Meshcat viewer, and the ``hydrobs play`` command.

:func:`play` validates the run and builds its scene first (so a bad run fails before any
process starts), then starts a loopback :class:`~hydrobs.viz.server.MeshcatServer`, draws the
robot and overlays through ``pinocchio.visualize.MeshcatVisualizer`` and loads the animation,
which plays in the browser at ``speed`` times real time (meshcat's panel can pause, scrub
and change the speed). It returns a :class:`Player`; open ``player.url`` in a browser.
If the server cannot start, :class:`~hydrobs.viz.server.ViewerError` says why and the run is
left as it was.

``hydrobs play RUN.npz [--speed S] [--html OUT.html] [--robot R] [--host H] [--port P]``
calls :func:`main_play`: with ``--html`` it only writes the self-contained page (no server);
otherwise it serves the viewer until Ctrl-C.

The run file is data: its robot name (``meta["robot"]``) loads only a registered robot or a
URDF inside the run file's own folder (:func:`hydrobs.viz.scene.robot_from_run`); any other
robot must be given with ``--robot`` / ``robot=``. The speed is checked against
:data:`hydrobs.viz.scene.SPEED_RANGE` before the file is read.
"""

from __future__ import annotations

import sys
import time
import webbrowser

from ..errors import HydrobsError
from .scene import RunScene, SceneInfo, check_fps, check_speed
from .server import DEFAULT_TIMEOUT_S, LOOPBACK, MeshcatServer, ViewerError


class Player:
    """A run playing in a live Meshcat viewer (see :func:`play`).

    Attributes
    ----------
    url : str
        The viewer page (http://127.0.0.1:<port>/static/ by default).
    info : SceneInfo
        What is drawn (overlays, events, frame count, playback duration).
    """

    def __init__(self, result, *, robot=None, speed: float = 1.0, fps: float = 30.0,
                 timeout: float = DEFAULT_TIMEOUT_S, host: str = LOOPBACK,
                 port: int | None = None) -> None:
        self.scene = RunScene(result, robot=robot, speed=speed, fps=fps)
        self.server = MeshcatServer(host=host, port=port, timeout=timeout)
        try:
            self.vis = self.server.visualizer()
            self.info: SceneInfo = self.scene.draw(self.vis)
            self._animation = self.scene.animation()
            self.vis.set_animation(self._animation, play=True, repetitions=1)
        except BaseException as e:
            self.server.close()
            import zmq
            if isinstance(e, zmq.ZMQError):
                raise ViewerError(f"the Meshcat server stopped answering while the scene was "
                                  f"sent ({e}); the run is untouched, export it with "
                                  "hydrobs.viz.export_html instead") from None
            raise

    @property
    def url(self) -> str:
        return self.server.web_url

    def replay(self) -> None:
        """Start the animation again from the beginning in every open viewer."""
        self.vis.set_animation(self._animation, play=True, repetitions=1)

    def still(self, t: float) -> None:
        """Stop the animation and show the run frozen at run time ``t`` [s]."""
        self.scene.still(self.vis, t)

    def open(self) -> None:
        """Open the viewer page in the system's web browser."""
        webbrowser.open(self.url, new=2)

    def wait(self, seconds: float | None = None) -> None:
        """Keep serving until Ctrl-C (or for ``seconds``)."""
        end = None if seconds is None else time.monotonic() + seconds
        try:
            while end is None or time.monotonic() < end:
                if not self.server.alive:
                    raise ViewerError("the Meshcat viewer server exited")
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass

    def close(self) -> None:
        """Stop the server."""
        self.server.close()

    def __enter__(self) -> "Player":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Player({self.info.robot}, {self.info.n_frames} frames, "
                f"{self.info.duration_s:.1f} s at x{self.info.speed:g}, {self.url})")


def play(result, speed: float = 1.0, *, fps: float = 30.0, robot=None,
         open_browser: bool = False, timeout: float = DEFAULT_TIMEOUT_S, host: str = LOOPBACK,
         port: int | None = None) -> Player:
    """Play a run in a live, loopback Meshcat viewer; return the :class:`Player`.

    Parameters
    ----------
    result : a :class:`hydrobs.sim.SimResult` (or an object with its fields).
    speed : playback speed in [0.001, 1000], 1 = real time.
    fps : animation frames per playback second, in (0, 1000].
    robot : the robot, if the run does not name it in ``meta["robot"]`` (or names one it may
        not load, see the module docstring): a name, a URDF path or a
        :class:`hydrobs.Manipulator`.
    open_browser : also open the page in the system browser.
    timeout : seconds [s] to wait for the server, and for each request to it.
    host : loopback address the viewer listens on (default 127.0.0.1).
    port : its port (default None: a free port).
    """
    player = Player(result, robot=robot, speed=speed, fps=fps, timeout=timeout, host=host,
                    port=port)
    if open_browser:
        player.open()
    return player


def _run_path(args):
    for name in ("run", "path", "file", "npz", "RUN"):
        v = getattr(args, name, None)
        if v:
            return v
    raise HydrobsError("hydrobs play needs the run file: hydrobs play RUN.npz")


def main_play(args) -> int:
    """``hydrobs play RUN.npz [--speed S] [--html OUT.html] [--robot R] [--host H]
    [--port P]``; returns the exit code.

    ``args`` (an argparse Namespace) is read for: the run path (``run``), ``speed``
    (default 1), ``html`` (write the page there and exit), and, when present, ``fps``,
    ``robot`` (a robot name or URDF path, which overrides the run's own), ``host`` and
    ``port`` (where the viewer listens; default 127.0.0.1 and a free port), ``open`` (open a
    browser) and ``serve_seconds`` (stop serving after that long, for scripts). The speed and
    frame rate are checked before the run file is read."""
    from ..sim.result import SimResult
    try:
        speed = getattr(args, "speed", None)
        speed = check_speed(1.0 if speed is None else speed)
        fps = getattr(args, "fps", None)
        fps = check_fps(30.0 if fps is None else fps)
        robot = getattr(args, "robot", None)
        robot = str(robot) if robot is not None else None
        host = getattr(args, "host", None) or LOOPBACK
        port = getattr(args, "port", None) or None
        path = _run_path(args)
        result = SimResult.load(path)
        html = getattr(args, "html", None)
        if html:
            from .html import export_html
            out = export_html(result, html, speed=speed, fps=fps, robot=robot)
            print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): open it in a browser, "
                  "no server needed")
            return 0
        with play(result, speed=speed, fps=fps, robot=robot, host=host, port=port,
                  open_browser=bool(getattr(args, "open", False))) as player:
            i = player.info
            print(f"playing {path}: {i.robot}, run time {i.t0:g}..{i.t1:g} s at x{i.speed:g} "
                  f"({i.duration_s:.1f} s), overlays: {', '.join(i.overlays) or 'none'}")
            print(f"open {player.url} in a browser (Ctrl-C to stop)", flush=True)
            player.wait(getattr(args, "serve_seconds", None))
        return 0
    except (HydrobsError, FileNotFoundError) as e:
        print(f"hydrobs play: {e}", file=sys.stderr)
        return 2
