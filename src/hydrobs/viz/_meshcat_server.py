"""The Meshcat viewer server, bound to loopback only.

Run as ``python -m hydrobs.viz._meshcat_server``.

meshcat's own ``meshcat.servers.zmqserver`` binds its ZeroMQ socket to 127.0.0.1 but lets
tornado listen for the web page on every interface (``Application.listen(port)`` with no
address). This wrapper makes the web server listen on 127.0.0.1 as well, prints the same two
lines as meshcat's server (``zmq_url=...``, ``web_url=...``) so that the parent can read them,
and stops itself when the parent process that started it is gone (``--parent-pid``), so that
a crashed notebook or test never leaves a server behind.
"""

from __future__ import annotations

import argparse
import os

LOOPBACK = "127.0.0.1"


def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return os.getppid() == pid


def main(argv: list[str] | None = None) -> None:
    import tornado.ioloop
    from meshcat.servers import zmqserver

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parent-pid", type=int, default=None,
                        help="stop when this process no longer exists")
    args = parser.parse_args(argv)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen

            def listen_loopback(port, address=None, **kwargs):
                return listen(port, address=LOOPBACK, **kwargs)

            app.listen = listen_loopback
            return app

    bridge = LoopbackBridge(host=LOOPBACK)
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


if __name__ == "__main__":
    main()
