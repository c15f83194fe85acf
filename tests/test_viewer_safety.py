"""The viewer treats a run file as data and serves only its own loopback pages:

* the robot a run file names loads only as a registered robot or a URDF inside the run
  file's folder whose meshes lie in that folder or in the installed robot data; anything else
  is refused before any file is opened, unless the user names the robot (``robot=`` /
  ``--robot``);
* strings from the run (its name, fault labels) placed in the exported page's script stay
  strings, whatever they hold;
* the live server listens on loopback, on free ports unless told otherwise, and answers 403
  to a request whose Host or Origin is not itself (tested on a server the test starts);
* a playback speed outside [0.001, 1000] is refused before the run file is read and before
  any frame is allocated.
"""

from __future__ import annotations

import argparse
import base64
import http.client
import json
import os
import re
import shutil
import socket
import subprocess
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.sim.result import SimResult

REPO = Path(__file__).resolve().parents[1]
LEG_URDF = REPO / "robots" / "urdf" / "hyq_leg" / "hyq_leg.urdf"


def make_run(robot="hyq_leg", t_end=0.3, *, name="safety", meta=None, dt=1e-3):
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    q = np.stack([-0.2 + 0.3 * np.sin(t), 1.4 + 0.2 * np.sin(t)], axis=1)
    x = np.hstack([q, np.zeros_like(q)])
    m = {"robot": robot} if robot is not None else {}
    m.update(meta or {})
    return SimResult(t=t, x=x, u=np.zeros((len(t), 2)), u_cmd=np.zeros((len(t), 2)),
                     labels={"x": ["q1", "q2", "v1", "v2"], "u": ["u1", "u2"]}, meta=m,
                     name=name, t_final=float(t[-1]))


@pytest.fixture()
def no_robot_loading(monkeypatch):
    """Fail the test if hydrobs.load_robot is called at all."""
    import hydrobs.robot
    calls = []
    monkeypatch.setattr(hydrobs.robot, "load_robot", lambda *a, **k: calls.append(a) or
                        pytest.fail(f"load_robot{a} was called"))
    return calls


# ----------------------------------------------------------------------------- meta.robot
def outside_cases(tmp_path: Path) -> dict[str, str]:
    """Robot names a run file in tmp_path/run/ might hold, none of which may load."""
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(LEG_URDF, other / "robot.urdf")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "link.urdf").symlink_to(other / "robot.urdf")
    (run_dir / "notes.txt").write_text("<robot/>")
    (run_dir / "sub.urdf").mkdir()
    return {"absolute outside": str(other / "robot.urdf"),
            "relative outside": "../elsewhere/robot.urdf",
            "device": "/dev/zero",
            "system file": "/etc/passwd",
            "symlink leaving the folder": "link.urdf",
            "not a .urdf": "notes.txt",
            "a folder": "sub.urdf",
            "missing": "nothing.urdf",
            "home": "~/robot.urdf"}


@pytest.mark.parametrize("case", ["absolute outside", "relative outside", "device",
                                  "system file", "symlink leaving the folder", "not a .urdf",
                                  "a folder", "missing", "home"])
def test_a_robot_path_the_run_file_names_outside_its_folder_is_refused(
        tmp_path, case, no_robot_loading):
    from hydrobs.viz.scene import resolve_robot
    name = outside_cases(tmp_path)[case]
    run = SimResult.load(make_run(robot=name).save(tmp_path / "run" / "r.npz"))
    with pytest.raises(ParameterError) as exc:
        resolve_robot(run)
    msg = str(exc.value)
    assert repr(name) in msg and "--robot" in msg and "robot=" in msg
    assert no_robot_loading == []


def test_hydrobs_play_refuses_it_and_names_the_fix(tmp_path, capsys, no_robot_loading):
    from hydrobs.viz.play import main_play
    name = outside_cases(tmp_path)["absolute outside"]
    path = make_run(robot=name).save(tmp_path / "run" / "r.npz")
    out = tmp_path / "page.html"
    assert main_play(argparse.Namespace(run=path, speed=1.0, html=out)) == 2
    err = capsys.readouterr().err
    assert name in err and "--robot" in err and not out.exists()


def test_a_bare_unknown_name_is_not_looked_up_in_the_current_folder(tmp_path, monkeypatch,
                                                                    no_robot_loading):
    from hydrobs.viz.scene import resolve_robot
    (tmp_path / "cwd" / "myarm").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "cwd")
    run = SimResult.load(make_run(robot="myarm").save(tmp_path / "run" / "r.npz"))
    with pytest.raises(ParameterError, match="'myarm'.*not a registered robot"):
        resolve_robot(run)


def test_a_run_made_in_this_process_may_name_only_registered_robots(tmp_path,
                                                                    no_robot_loading):
    from hydrobs.viz.scene import resolve_robot
    with pytest.raises(ParameterError, match="no file"):
        resolve_robot(make_run(robot=str(LEG_URDF)))


@pytest.mark.parametrize("how", ["relative", "absolute", "subfolder"])
def test_a_urdf_inside_the_run_files_folder_loads(tmp_path, how):
    from hydrobs.viz.scene import resolve_robot
    run_dir = tmp_path / "run"
    target = run_dir / ("robots/leg.urdf" if how == "subfolder" else "leg.urdf")
    target.parent.mkdir(parents=True)
    shutil.copy(LEG_URDF, target)
    name = str(target) if how == "absolute" else str(target.relative_to(run_dir))
    run = SimResult.load(make_run(robot=name).save(run_dir / "r.npz"))
    view = resolve_robot(run)
    assert view.name == "leg" and view.model.nq == 2


FIRST_MESH = "package://example-robot-data/robots/hyq_description/meshes/leg/hipassembly.dae"


def _leg_with_mesh(run_dir: Path, uri: str) -> str:
    run_dir.mkdir(parents=True, exist_ok=True)
    text = LEG_URDF.read_text()
    assert FIRST_MESH in text
    (run_dir / "leg.urdf").write_text(text.replace(FIRST_MESH, uri, 1))
    return "leg.urdf"


@pytest.mark.parametrize("uri", ["/etc/passwd", "file:///etc/passwd", "../elsewhere/hip.dae",
                                 "package://example-robot-data/../../../../../../etc/passwd",
                                 "package://nowhere/hip.dae", "~/hip.dae", ""])
def test_a_run_folder_urdf_whose_mesh_lies_outside_is_refused_before_any_load(
        tmp_path, uri, no_robot_loading):
    from hydrobs.viz.scene import resolve_robot
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "hip.dae").write_text("<COLLADA/>")
    name = _leg_with_mesh(tmp_path / "run", uri)
    run = SimResult.load(make_run(robot=name).save(tmp_path / "run" / "r.npz"))
    with pytest.raises(ParameterError) as exc:
        resolve_robot(run)
    assert repr(uri) in str(exc.value) and "--robot" in str(exc.value)


def test_a_mesh_beside_the_run_or_in_the_robot_data_loads(tmp_path):
    from hydrobs.robot import example_robot_data_share
    from hydrobs.viz.scene import resolve_robot
    share = example_robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    src = share / FIRST_MESH[len("package://"):]
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    shutil.copy(src, run_dir / "hip.dae")
    for uri in ("hip.dae", f"file://{run_dir / 'hip.dae'}", FIRST_MESH):
        name = _leg_with_mesh(run_dir, uri)
        run = SimResult.load(make_run(robot=name).save(run_dir / "r.npz"))
        assert resolve_robot(run).model.nq == 2


def test_an_explicit_robot_is_the_users_choice(tmp_path, capsys):
    """--robot (robot=) loads any URDF the user names, and wins over the run's name."""
    from hydrobs.viz.play import main_play
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(LEG_URDF, other / "leg.urdf")
    path = make_run(robot="/dev/zero").save(tmp_path / "run" / "r.npz")
    out = tmp_path / "page.html"
    assert main_play(argparse.Namespace(run=path, speed=1.0, html=out,
                                        robot=other / "leg.urdf")) == 0, capsys.readouterr()
    cfg = json.loads(re.search(r"var cfg = (\{.*?\});\n", out.read_text()).group(1))
    assert cfg["robot"] == "leg"


# ----------------------------------------------------------------------------- HTML
NASTY = ["</script><script>alert(1)</script>", "<!--<script>", "x</SCRIPT >y",
         "a\u2028b\u2029c & <b>d</b>", "]]><![CDATA[ '\" `${1}`"]


def _cfg_literal(page: str) -> str:
    return re.search(r"var cfg = (\{.*?\});\n", page).group(1)


@pytest.mark.parametrize("name", NASTY)
def test_run_strings_stay_strings_in_the_exported_page(tmp_path, name):
    from hydrobs.viz import export_html
    label = "leak " + name
    meta = {"faults": [{"joint": 0, "onset": 0.1, "label": label}]}
    page = export_html(make_run(name=name, meta=meta), tmp_path / "nasty.html").read_text()
    plain = export_html(make_run(name="plain", meta={"faults": [{"joint": 0, "onset": 0.1,
                                                                "label": "leak"}]}),
                        tmp_path / "plain.html").read_text()
    lit = _cfg_literal(page)
    for ch in "<>&\u2028\u2029":
        assert ch not in lit, f"{ch!r} written raw into the page's script"
    cfg = json.loads(lit)
    assert cfg["title"].endswith(name) and cfg["events"][0]["text"].startswith(label)
    # the page has exactly the script elements and comments of a page with a plain name
    for tag in ("<script", "</script", "<!--"):
        assert page.lower().count(tag.lower()) == plain.lower().count(tag.lower()), tag
    title = re.search(r"<title>(.*?)</title>", page, re.S).group(1)
    assert "<" not in title and ">" not in title


def test_script_json_escapes_and_round_trips():
    from hydrobs.viz.html import script_json
    obj = {"s": "".join(NASTY), "n": [1.5, -2], "u": "\u00e9\u2028"}
    text = script_json(obj)
    assert not set(text) & set("<>&\u2028\u2029") and json.loads(text) == obj


def _dump_dom(url: str) -> str:
    from hydrobs.viz.browser import CHROMIUM_FLAGS, find_chromium
    exe = find_chromium()
    if exe is None:
        pytest.skip("headless Chromium is not installed (Debian: apt-get install chromium)")
    import tempfile
    with tempfile.TemporaryDirectory(prefix="hydrobs-dom-") as profile:
        proc = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                               "--virtual-time-budget=4000", "--dump-dom", url],
                              capture_output=True, timeout=120, start_new_session=True)
    return proc.stdout.decode("utf-8", "replace")


@pytest.mark.browser
def test_a_script_breaking_name_leaves_the_overlay_working_in_a_browser(tmp_path):
    """In Chromium the page's overlay script runs and shows the name as text; a raw
    ``<!--<script>`` in that script would make the parser swallow the page's closing tags,
    and the overlay would stay empty."""
    from hydrobs.viz import export_html
    name = "<!--<script>x</script>"
    page = export_html(make_run(name=name), tmp_path / "run.html")
    dom = _dump_dom(page.as_uri())
    hud = re.search(r'<div id="hydrobs-hud"[^>]*>(.*?)</div>', dom, re.S)
    assert hud is not None, dom[-2000:]
    assert "&lt;!--&lt;script&gt;x&lt;/script&gt;" in hud.group(1), hud.group(1)[:300]
    assert "t = " in hud.group(1)


# ----------------------------------------------------------------------------- server
def test_refusal_accepts_only_this_servers_host_and_origin():
    from hydrobs.viz._loopback import refusal
    ok = [{"Host": "127.0.0.1:7123"}, {"Host": "localhost:7123"}, {"Host": "LOCALHOST:7123"},
          {"Host": "127.0.0.1:7123", "Origin": "http://127.0.0.1:7123"},
          {"Host": "127.0.0.1:7123", "Origin": "http://localhost:7123"}]
    bad = [{}, {"Host": "evil.example:7123"}, {"Host": "evil.example"},
           {"Host": "127.0.0.1.nip.io:7123"}, {"Host": "127.0.0.1:7124"},
           {"Host": "127.0.0.1"}, {"Host": "localhost.:7123"}, {"Host": "user@127.0.0.1:7123"},
           {"Host": "127.0.0.1:7123/x"}, {"Host": "127.0.0.1:x"}, {"Host": "[::1]:7123"},
           {"Host": "127.0.0.1:7123", "Origin": "http://evil.example"},
           {"Host": "127.0.0.1:7123", "Origin": "null"},
           {"Host": "127.0.0.1:7123", "Origin": "http://127.0.0.1:7124"},
           {"Host": "127.0.0.1:7123", "Origin": "https://127.0.0.1:7123"},
           {"Host": "127.0.0.1:7123", "Origin": "file://"}]
    for h in ok:
        assert refusal(h, "127.0.0.1", 7123) is None, h
    for h in bad:
        assert refusal(h, "127.0.0.1", 7123), h
    assert refusal({"Host": "[::1]:7123"}, "::1", 7123) is None
    assert refusal({"Host": "localhost:7123"}, "::1", 7123)


def _request(url: str, host: str, origin: str | None = None, *, websocket=False):
    """Status of a GET of ``url`` sent with these Host / Origin headers."""
    u = urlparse(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    try:
        conn.putrequest("GET", "/" if websocket else u.path, skip_host=True,
                        skip_accept_encoding=True)
        conn.putheader("Host", host)
        if origin is not None:
            conn.putheader("Origin", origin)
        if websocket:
            conn.putheader("Upgrade", "websocket")
            conn.putheader("Connection", "Upgrade")
            conn.putheader("Sec-WebSocket-Version", "13")
            conn.putheader("Sec-WebSocket-Key", base64.b64encode(os.urandom(16)).decode())
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status
    finally:
        conn.close()


@pytest.fixture(scope="module")
def server():
    from hydrobs.viz.server import MeshcatServer
    with MeshcatServer() as s:
        yield s


def test_the_live_server_answers_its_own_host_only(server):
    port = urlparse(server.web_url).port
    own = f"127.0.0.1:{port}"
    assert _request(server.web_url, own) == 200
    assert _request(server.web_url, f"localhost:{port}") == 200
    assert _request(server.web_url, f"evil.example:{port}") == 403      # DNS rebinding
    assert _request(server.web_url, f"127.0.0.1:{port + 1}") == 403
    assert _request(server.web_url, own, "http://evil.example") == 403
    assert _request(server.web_url, own, f"http://{own}") == 200


def test_the_websocket_accepts_its_own_page_only(server):
    port = urlparse(server.web_url).port
    own = f"127.0.0.1:{port}"
    assert _request(server.web_url, own, f"http://{own}", websocket=True) == 101
    assert _request(server.web_url, own, "http://evil.example", websocket=True) == 403
    assert _request(server.web_url, f"evil.example:{port}", f"http://evil.example:{port}",
                    websocket=True) == 403


def test_default_ports_are_free_ports_the_system_picks(server):
    from hydrobs.viz.server import MeshcatServer
    rng = Path("/proc/sys/net/ipv4/ip_local_port_range")
    if not rng.exists():
        pytest.skip("no ip_local_port_range to compare with")
    lo, hi = map(int, rng.read_text().split())
    with MeshcatServer() as second:
        ports = {urlparse(u).port for u in (server.web_url, server.zmq_url, second.web_url,
                                            second.zmq_url)}
    assert len(ports) == 4 and all(lo <= p <= hi for p in ports), ports


def test_host_and_port_settings(monkeypatch):
    from hydrobs.viz import server as server_mod
    from hydrobs.viz.server import MeshcatServer
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with MeshcatServer(host="localhost", port=port) as srv:
        assert srv.web_url == f"http://127.0.0.1:{port}/static/"
        assert _request(srv.web_url, f"localhost:{port}") == 200
    monkeypatch.setattr(server_mod.subprocess, "Popen",
                        lambda *a, **k: pytest.fail("a server was started"))
    for host in ("0.0.0.0", "::", "192.168.1.7", "example.com"):
        with pytest.raises(ParameterError, match="loopback"):
            MeshcatServer(host=host)
    for bad in (0, -1, 70000, 80.5, "80", True):
        with pytest.raises(ParameterError, match="port"):
            MeshcatServer(port=bad)


def test_play_and_main_play_pass_the_settings_on(tmp_path, monkeypatch):
    import importlib
    play_mod = importlib.import_module("hydrobs.viz.play")
    seen = {}

    class FakeServer:
        def __init__(self, **kw):
            seen.update(kw)
            raise RuntimeError("stop here")

    monkeypatch.setattr(play_mod, "MeshcatServer", FakeServer)
    with pytest.raises(RuntimeError, match="stop here"):
        play_mod.play(make_run(), host="127.0.0.2", port=4321)
    assert seen["host"] == "127.0.0.2" and seen["port"] == 4321
    got = {}

    def fake_play(result, **kw):
        got.update(kw)
        raise ParameterError("stopped")

    monkeypatch.setattr(play_mod, "play", fake_play)
    path = make_run().save(tmp_path / "r.npz")
    assert play_mod.main_play(argparse.Namespace(run=path, speed=2.0, html=None,
                                                 robot="hyq_leg", host="localhost",
                                                 port=5555)) == 2
    assert got == {"speed": 2.0, "fps": 30.0, "robot": "hyq_leg", "host": "localhost",
                   "port": 5555, "open_browser": False}


# ----------------------------------------------------------------------------- speed
@pytest.mark.parametrize("speed", [0.0, -1.0, 1e-9, 9e-4, 1001.0, float("nan"),
                                   float("inf"), True])
def test_a_speed_outside_its_range_is_refused_before_the_file_is_read(tmp_path, monkeypatch,
                                                                      capsys, speed):
    import importlib
    play_mod = importlib.import_module("hydrobs.viz.play")
    path = make_run().save(tmp_path / "r.npz")
    monkeypatch.setattr(SimResult, "load",
                        classmethod(lambda cls, p, **k: pytest.fail("the run was read")))
    for html in (tmp_path / "o.html", None):
        assert play_mod.main_play(argparse.Namespace(run=path, speed=speed, html=html)) == 2
        err = capsys.readouterr().err
        assert "speed" in err and "[0.001, 1000]" in err
    monkeypatch.setattr(play_mod, "MeshcatServer",
                        lambda **kw: pytest.fail("a server was started"))
    with pytest.raises(ParameterError, match=r"speed.*\[0\.001, 1000\]"):
        play_mod.play(make_run(), speed=speed)


def test_the_range_ends_play(tmp_path):
    from hydrobs.viz.scene import SPEED_RANGE, check_speed
    assert check_speed(SPEED_RANGE[0]) == 1e-3 and check_speed(SPEED_RANGE[1]) == 1e3
    assert check_speed(1) == 1.0


def test_frames_are_counted_before_they_are_allocated(monkeypatch):
    """The slowest speed and the highest frame rate on a 2 s run ask for 4e6 frames: the
    scene is thinned to MAX_FRAMES before any frame time is computed."""
    from hydrobs.viz import scene as scene_mod
    rng = np.random.default_rng(1)
    for _ in range(200):
        t0, dur = rng.uniform(-5, 5), rng.uniform(1e-3, 20)
        speed, fps = 10 ** rng.uniform(-3, 3), rng.uniform(0.5, 1000)
        t = np.array([t0, t0 + dur])
        assert scene_mod.frame_count(t0, t0 + dur, speed, fps) == \
            scene_mod.frame_times(t, speed, fps).size
    sizes = []
    real = scene_mod.frame_times
    monkeypatch.setattr(scene_mod, "frame_times",
                        lambda t, s, f: sizes.append(real(t, s, f).size) or real(t, s, f))
    with pytest.raises(ParameterError, match="fps"):
        scene_mod.RunScene(make_run(), speed=1.0, fps=1e6)
    sc = scene_mod.RunScene(make_run(t_end=2.0), speed=1e-3, fps=1000.0)
    assert sizes and max(sizes) <= scene_mod.MAX_FRAMES + 1
    assert sc.tf.size <= scene_mod.MAX_FRAMES + 1
