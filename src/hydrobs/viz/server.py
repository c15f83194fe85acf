"""A Meshcat viewer server on loopback, owned by the process that starts it.

:class:`MeshcatServer` starts ``python -m hydrobs.viz._meshcat_server`` (meshcat's
ZeroMQ-to-WebSocket bridge listening on a loopback address only, 127.0.0.1 by default, on
ports the system picks unless given, and refusing with 403 any request whose ``Host`` or
``Origin`` header is not this server: see :func:`hydrobs.viz._loopback.refusal`), waits
at most ``timeout`` seconds for it to print its addresses, and gives a
:class:`meshcat.Visualizer` connected to it whose requests time out instead of hanging.
:meth:`MeshcatServer.close` (or leaving the ``with`` block) stops it; the server also stops by
itself when its parent process exits. Every failure raises :class:`ViewerError` (a :class:`hydrobs.HydrobsError`), which says
what went wrong and what to try; nothing the caller passed in is modified.
"""

from __future__ import annotations

import ipaddress
import os
import subprocess
import sys
import tempfile
import time
from urllib.parse import urlparse

from ..errors import HydrobsError, ParameterError
from ._loopback import LOOPBACK, loopback_host

#: Seconds to wait for the server to start, and for each request to it to be answered.
DEFAULT_TIMEOUT_S = 20.0


class ViewerError(HydrobsError, RuntimeError):
    """The Meshcat viewer could not be started or stopped answering. Simulation results are
    never touched by the viewer; they stay valid and can be exported with
    :func:`hydrobs.viz.export_html` (no server needed)."""


def _is_loopback(url: str) -> bool:
    host = urlparse(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _check_port(name: str, port) -> int | None:
    """None (a free port) or a port number 1..65535."""
    if port is None:
        return None
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ParameterError(f"{name} = {port!r} must be a port number in 1..65535, or None "
                             "for a free port the system picks")
    return int(port)


class MeshcatServer:
    """Start a loopback Meshcat server as a child process.

    Parameters
    ----------
    host : str
        Loopback address to listen on (default 127.0.0.1; ``localhost`` is 127.0.0.1; ``::1``
        works where IPv6 does). Any other address is refused: the viewer has no
        authentication (forward the port with ``ssh -L`` to view it from elsewhere).
    port : int | None
        Port of the web page and WebSocket (1..65535); None (default): a free port.
    zmq_port : int | None
        Port of the ZeroMQ command socket; None (default): a free port.
    timeout : float
        Seconds [s] to wait for the server to start and for each later request (> 0).
    python : str
        Interpreter that runs the server (default: the current one).

    Attributes
    ----------
    zmq_url, web_url : str
        The ZeroMQ address the client talks to and the page a browser opens, both on the
        loopback ``host``.
    """

    def __init__(self, *, host: str = LOOPBACK, port: int | None = None,
                 zmq_port: int | None = None, timeout: float = DEFAULT_TIMEOUT_S,
                 python: str | None = None) -> None:
        from .._validation import check_positive
        from .offline import import_meshcat
        import_meshcat()          # MissingExtraError naming [viz] before a server is started
        self.timeout = check_positive("timeout", timeout, "s")
        try:
            self.host = loopback_host(host)
        except ValueError as e:
            raise ParameterError(str(e)) from None
        self.port = _check_port("port", port)
        self.zmq_port = _check_port("zmq_port", zmq_port)
        self.zmq_url = ""
        self.web_url = ""
        self._vis = None
        self._log = tempfile.TemporaryFile(mode="w+b")
        cmd = [python or sys.executable, "-u", "-m", "hydrobs.viz._meshcat_server",
               "--parent-pid", str(os.getpid()), "--host", self.host,
               "--port", str(self.port or 0), "--zmq-port", str(self.zmq_port or 0)]
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log,
                                          stderr=subprocess.STDOUT, start_new_session=True)
        except OSError as e:
            self._log.close()
            raise ViewerError(f"could not start the Meshcat viewer server ({cmd[0]}: {e}); "
                              "check that the Python interpreter exists and has meshcat "
                              "installed. The simulation results are untouched; export them "
                              "with hydrobs.viz.export_html(result, 'run.html') instead."
                              ) from None
        try:
            self._wait_for_addresses()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ start-up
    def _output(self) -> str:
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def _wait_for_addresses(self) -> None:
        deadline = time.monotonic() + self.timeout
        while True:
            lines = self._output().splitlines()
            zmq = [ln[len("zmq_url="):].strip() for ln in lines if ln.startswith("zmq_url=")]
            web = [ln[len("web_url="):].strip() for ln in lines if ln.startswith("web_url=")]
            if zmq and web:
                self.zmq_url, self.web_url = zmq[0], web[0]
                break
            if self._proc.poll() is not None:
                tail = "\n".join(lines[-8:])
                raise ViewerError(
                    f"the Meshcat viewer server exited with code {self._proc.returncode} "
                    f"before it was ready. Its last output:\n{tail}\nCheck that meshcat is "
                    f"installed (pip install 'hydrobs[viz]') and that the ports asked for on "
                    f"{self.host} are free (leave port= out for a free one). The simulation "
                    "results are untouched; export them with "
                    "hydrobs.viz.export_html(result, 'run.html') instead.")
            if time.monotonic() > deadline:
                raise ViewerError(
                    f"the Meshcat viewer server did not start within {self.timeout:g} s; "
                    "the machine may be overloaded or loopback sockets blocked. Retry with "
                    "a larger timeout. The simulation results are untouched; export them "
                    "with hydrobs.viz.export_html(result, 'run.html') instead.")
            time.sleep(0.05)
        for url in (self.zmq_url, self.web_url):
            if not _is_loopback(url):
                raise ViewerError(f"the Meshcat server reported the non-loopback address "
                                  f"{url!r}; hydrobs only serves the viewer on loopback")

    # ------------------------------------------------------------------ client
    @property
    def pid(self) -> int:
        """Process id of the server."""
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def visualizer(self):
        """A :class:`meshcat.Visualizer` connected to this server (created once)."""
        if self._vis is None:
            import zmq

            from .offline import import_meshcat
            meshcat = import_meshcat()
            from meshcat.visualizer import ViewerWindow

            timeout_ms = int(self.timeout * 1000)

            class _TimeoutWindow(ViewerWindow):
                """meshcat's client window whose requests time out instead of hanging."""

                def connect_zmq(self):
                    self.zmq_socket = self.context.socket(zmq.REQ)
                    self.zmq_socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
                    self.zmq_socket.setsockopt(zmq.SNDTIMEO, timeout_ms)
                    self.zmq_socket.setsockopt(zmq.LINGER, 0)
                    self.zmq_socket.connect(self.zmq_url)

                def close(self):
                    self.zmq_socket.close(linger=0)

            try:
                window = _TimeoutWindow(zmq_url=self.zmq_url, start_server=False,
                                        server_args=[])
            except zmq.ZMQError as e:
                raise ViewerError(f"the Meshcat server at {self.zmq_url} does not answer "
                                  f"({e}); it may have crashed. The simulation results are "
                                  "untouched.") from None
            self._vis = meshcat.Visualizer(window=window)
        return self._vis

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Stop the server (terminate, then kill after 5 s) and release the client socket.
        Safe to call twice."""
        if self._vis is not None:
            try:
                self._vis.window.close()
            except Exception:
                pass
            self._vis = None
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)
        if not self._log.closed:
            self._log.close()

    def __enter__(self) -> "MeshcatServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        state = "running" if getattr(self, "_proc", None) and self.alive else "stopped"
        return f"MeshcatServer({self.web_url or '?'}, {state})"
