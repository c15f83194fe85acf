"""A Meshcat "window" that needs no server: it records the scene and writes the static page.

:class:`RecordingWindow` stands in for meshcat's ``ViewerWindow`` (the object a
``meshcat.Visualizer`` sends its commands to). It keeps the scene tree exactly as meshcat's
server does (``meshcat.servers.zmqserver.ZMQWebSocketBridge.handle_zmq``: an object, a list
of properties, a transform and an animation per node, ``delete`` drops a subtree) and
:meth:`RecordingWindow.static_html` emits the same self-contained page as the server's
``get_scene`` (the viewer's ``main.min.js`` inline plus one base64 ``fetch`` per command), so
a scene can be exported to HTML without starting a process or opening a port. A test checks
the two pages agree for one scene.
"""

from __future__ import annotations

import base64
import os

# The page meshcat's server builds in ZMQWebSocketBridge.handle_zmq("get_scene") (meshcat
# 0.3.2), byte for byte, so that both routes give the same file.
_PAGE = """
                <!DOCTYPE html>
                <html>
                    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
                    <body>
                        <div id="meshcat-pane">
                        </div>
                        <script>
                            {mainminjs}
                        </script>
                        <script>
                            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
                            {commands}
                        </script>
                         <style>
                            body {{margin: 0; }}
                            #meshcat-pane {{
                                width: 100vw;
                                height: 100vh;
                                overflow: hidden;
                            }}
                        </style>
                        <script id="embedded-json"></script>
                    </body>
                </html>
            """


def import_meshcat():
    """Import meshcat without its import-time DeprecationWarning from pyzmq
    (``zmq.eventloop.ioloop is deprecated``, raised by meshcat's own server module, which
    ``meshcat.visualizer`` imports); returns the module."""
    import warnings
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated",
                                category=DeprecationWarning)
        import meshcat
        import meshcat.visualizer  # noqa: F401
    return meshcat


def _viewer_root() -> str:
    """meshcat's viewer assets (``meshcat/viewer/dist``), as its server finds them."""
    import meshcat
    return os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist")


def create_command(data: bytes) -> str:
    """One drawing command of the page (as meshcat.servers.zmqserver.create_command; copied
    so that exporting does not import the server's tornado/zmq stack)."""
    return """
fetch("data:application/octet-binary;base64,{}")
    .then(res => res.arrayBuffer())
    .then(buffer => viewer.handle_command_bytearray(new Uint8Array(buffer)));
    """.format(base64.b64encode(data).decode("utf-8"))


class RecordingWindow:
    """Drop-in for ``meshcat.visualizer.ViewerWindow`` that records instead of sending."""

    web_url = ""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree
        self.tree = SceneTree()
        self.n_commands = 0

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node
        data = command.lower()
        cmd = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        self.n_commands += 1
        node = find_node(self.tree, path)
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "set_animation":
            node.animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ValueError(f"RecordingWindow cannot record a {cmd!r} command")

    def get_scene(self) -> str:
        """The self-contained page (what ``meshcat.Visualizer.static_html`` returns)."""
        return self.static_html()

    def static_html(self) -> str:
        from meshcat.servers.tree import walk
        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            for p in node.properties:
                commands.append(create_command(p))
            if node.transform is not None:
                commands.append(create_command(node.transform))
            if node.animation is not None:
                commands.append(create_command(node.animation))
        with open(os.path.join(_viewer_root(), "main.min.js"), "r") as f:
            mainminjs = f.read()
        return _PAGE.format(mainminjs=mainminjs, commands="".join(commands))

    def close(self) -> None:
        pass

    # meshcat.Visualizer calls these on a real window; offline they have no meaning.
    def get_image(self):
        raise RuntimeError("an offline (recording) Meshcat window has no browser to capture; "
                           "use hydrobs.viz.browser.screenshot on the exported HTML")

    def open(self):
        return self

    def wait(self):
        return ""


def offline_visualizer():
    """A ``meshcat.Visualizer`` over a :class:`RecordingWindow`."""
    meshcat = import_meshcat()
    return meshcat.Visualizer(window=RecordingWindow())
