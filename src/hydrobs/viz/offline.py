"""A Meshcat "window" that needs no server: it records the scene and writes the static page.

:class:`RecordingWindow` stands in for meshcat's ``ViewerWindow`` (the object a
``meshcat.Visualizer`` sends its commands to). It keeps the scene tree exactly as meshcat's
server does (``meshcat.servers.zmqserver.ZMQWebSocketBridge.handle_zmq``: an object, a list
of properties, a transform and an animation per node, ``delete`` drops a subtree) and
:meth:`RecordingWindow.static_html` emits a self-contained page (the viewer's ``main.min.js``
inline plus the recorded commands), so a scene can be exported to HTML without starting a
process or opening a port.

The page differs from meshcat's own ``get_scene`` page in one way, on purpose: meshcat's page
hands each command to the viewer from its own ``fetch`` of a ``data:`` URL, so the commands
are handled in whatever order the fetches finish. A node's animation then can arrive before
the robot's meshes and transforms; a transform handled after the page has seeked (``#t=``) or
after the animation has ended puts a link back at its initial pose (seen on a loaded machine:
the leg drawn still at every time). Here the scene's commands are decoded and handled
synchronously, in the tree's order, and the animations follow once that scene has been drawn.
A test checks the page holds the same commands as meshcat's server page for one scene, in
that order.
"""

from __future__ import annotations

import base64
import os

# The page of meshcat's server (ZMQWebSocketBridge.handle_zmq("get_scene"), meshcat 0.3.2),
# with its commands handled in order (see the module's docstring).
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

    from .._optional import require
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated",
                                category=DeprecationWarning)
        meshcat = require("meshcat", "viz", "hydrobs.viz")
        require("meshcat.visualizer", "viz", "hydrobs.viz")
    return meshcat


def _viewer_root() -> str:
    """meshcat's viewer assets (``meshcat/viewer/dist``), as its server finds them."""
    meshcat = import_meshcat()
    return os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist")


# Hands the recorded scene commands (base64 msgpack) to the viewer one after the other, in
# order, while the page loads; the animations follow once the complete scene has been drawn
# (two animation frames later), so that an animation that plays on load starts its clock on
# a scene on screen, not while the browser is still compiling it. A command that fails is
# reported on the console and does not stop the others.
_HANDLE = """
(function (scene, animations) {
  function handle(commands) {
    commands.forEach(function (c) {
      var s = atob(c), b = new Uint8Array(s.length);
      for (var i = 0; i < s.length; i++) { b[i] = s.charCodeAt(i); }
      try { viewer.handle_command_bytearray(b); } catch (e) { console.error(e); }
    });
  }
  handle(scene);
  requestAnimationFrame(function () { requestAnimationFrame(function () {
    handle(animations); }); });
})([
__SCENE__
], [
__ANIMATIONS__
]);
"""


def _b64_list(packed: list[bytes]) -> str:
    return ",\n".join('"' + base64.b64encode(p).decode("ascii") + '"' for p in packed)


def page_commands(scene: list[bytes], animations: list[bytes]) -> str:
    """The script that hands ``scene`` (msgpack-encoded meshcat commands) to the page's
    ``viewer`` synchronously and in this order, then ``animations`` once it is drawn."""
    return (_HANDLE.replace("__SCENE__", _b64_list(scene))
            .replace("__ANIMATIONS__", _b64_list(animations)))


class RecordingWindow:
    """Drop-in for ``meshcat.visualizer.ViewerWindow`` that records instead of sending."""

    web_url = ""

    def __init__(self) -> None:
        import_meshcat()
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

    def commands(self) -> tuple[list[bytes], list[bytes]]:
        """The recorded scene as msgpack-encoded commands, in the order the page handles
        them: per node (tree order) its object, properties and transform; then, apart, every
        node's animation, so that an animation starts on a scene that is complete."""
        from meshcat.servers.tree import walk
        scene, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                scene.append(node.object)
            scene.extend(node.properties)
            if node.transform is not None:
                scene.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return scene, animations

    def static_html(self) -> str:
        with open(os.path.join(_viewer_root(), "main.min.js"), "r") as f:
            mainminjs = f.read()
        return _PAGE.format(mainminjs=mainminjs, commands=page_commands(*self.commands()))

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
