"""The Meshcat viewer server, bound to loopback only, answering only loopback pages.

Run as ``python -m hydrobs.viz._meshcat_server [--host H] [--port P] [--zmq-port Z]``.

meshcat's own ``meshcat.servers.zmqserver`` lets tornado listen for the web page on every
interface (``Application.listen(port)`` with no address), takes the first free port from 6000
(ZeroMQ) and 7000 (web) up, and answers any ``Host`` and ``Origin``. This wrapper keeps its
bridge (scene tree, ZeroMQ commands, WebSocket fan-out) and changes three things:

* both sockets listen on ``--host``, a loopback address (default 127.0.0.1; ``localhost``
  means 127.0.0.1), on ``--port`` / ``--zmq-port`` or, by default (0), on a free port the
  system picks;
* every HTTP request, the WebSocket upgrade included, must name this server in its ``Host``
  header (a loopback name or address and the port served), and an ``Origin`` header, when
  sent, must be a page of this server (:func:`hydrobs.viz._loopback.refusal`); anything else
  gets ``403 Forbidden``. A
  web page from elsewhere, including one whose domain is made to resolve to 127.0.0.1 (DNS
  rebinding), can therefore neither read the viewer nor connect to its WebSocket;
* it stops itself when the parent process that started it is gone (``--parent-pid``), so that
  a crashed notebook or test never leaves a server behind.

It prints the same two lines as meshcat's server (``zmq_url=...``, ``web_url=...``) for the
parent to read.
"""

from __future__ import annotations

import argparse
import os
import sys

from ._loopback import LOOPBACK, loopback_host, refusal, url_host

def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return os.getppid() == pid


def _port(text: str) -> int:
    p = int(text)
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port {p} is not in 0..65535 (0: a free port)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default=LOOPBACK,
                        help="loopback address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=_port, default=0,
                        help="web page / WebSocket port (default 0: a free port)")
    parser.add_argument("--zmq-port", type=_port, default=0,
                        help="ZeroMQ command port (default 0: a free port)")
    parser.add_argument("--parent-pid", type=int, default=None,
                        help="stop when this process no longer exists")
    args = parser.parse_args(argv)
    try:
        address = loopback_host(args.host)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 2

    from .._optional import require
    from .offline import import_meshcat
    import_meshcat()                   # meshcat first: the one-line error names [viz]
    for dep in ("tornado.httpserver", "tornado.ioloop", "tornado.netutil", "tornado.web", "zmq"):
        require(dep, "viz", "hydrobs.viz")
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import tornado.web
    import zmq
    from zmq.eventloop.zmqstream import ZMQStream
    from meshcat.servers import zmqserver
    from meshcat.servers.tree import SceneTree

    class Refused(tornado.web.RequestHandler):
        def initialize(self, reason: str) -> None:
            self.reason = reason

        def prepare(self) -> None:
            self.set_status(403)
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish(f"hydrobs viewer: request refused: {self.reason}\n")

    class GuardedApplication(tornado.web.Application):
        bound_port = 0

        def find_handler(self, request, **kwargs):
            reason = refusal(request.headers, address, self.bound_port)
            if reason is not None:
                return self.get_handler_delegate(request, Refused, {"reason": reason})
            return super().find_handler(request, **kwargs)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        """meshcat's bridge on ``address`` and the given (or free) ports."""

        def __init__(self, port: int, zmq_port: int) -> None:   # replaces meshcat's
            self.host = address
            self.websocket_pool = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket, self.zmq_stream, self.zmq_url = self.setup_zmq(
                f"tcp://{url_host(address)}:{zmq_port or '*'}")
            sockets = tornado.netutil.bind_sockets(port, address=address)
            self.fileserver_port = sockets[0].getsockname()[1]
            self.app.bound_port = self.fileserver_port
            self.http_server = tornado.httpserver.HTTPServer(self.app)
            self.http_server.add_sockets(sockets)
            self.web_url = f"http://{url_host(address)}:{self.fileserver_port}/static/"
            self.tree = SceneTree()

        def make_app(self):
            return GuardedApplication([
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])

        def setup_zmq(self, url):
            sock = self.context.socket(zmq.REP)
            if ":" in address:
                sock.setsockopt(zmq.IPV6, 1)
            sock.bind(url)
            stream = ZMQStream(sock)
            stream.on_recv(self.handle_zmq)
            return sock, stream, sock.getsockopt_string(zmq.LAST_ENDPOINT)

    try:
        bridge = LoopbackBridge(args.port, args.zmq_port)
    except (OSError, zmq.ZMQError) as e:
        print(f"error: cannot listen on {url_host(address)} (web port {args.port or 'free'}, "
              f"ZeroMQ port {args.zmq_port or 'free'}): {e}; choose other ports or leave "
              "them out for free ones", file=sys.stderr, flush=True)
        return 2
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    if args.parent_pid is not None:
        def watch():
            if not _parent_alive(args.parent_pid):
                tornado.ioloop.IOLoop.current().stop()
        tornado.ioloop.PeriodicCallback(watch, 1000).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
