"""Viewer (hydrobs.viz) without a browser: overlay keys, animation content against Pinocchio's
kinematics, the offline page against meshcat's server page, the loopback server, errors and
the ``hydrobs play`` entry point. The browser tests are in test_viz_browser.py."""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

from hydrobs.errors import HydrobsError, ParameterError, ShapeError
from hydrobs.sim.result import SimResult

FPS = 30.0


def _sig(name, role, shape=None):
    from hydrobs.contracts import Signal
    return Signal(name, (f"{name}_cols",) if shape is None else shape, "1", role=role)


def standard_signals():
    """Declarations of the keys these tests log, with the roles the viewer looks up (the
    viewer finds overlays by role only; the names are free)."""
    from hydrobs.contracts import SignalSet
    return SignalSet(
        truth=(_sig("F_c", "contact_force"), _sig("C_t", "leakage")),
        logs=(_sig("F_c_hat", "contact_force_estimate"), _sig("q_d", "joint_reference"),
              _sig("p_d", "task_reference"), _sig("k_n", "contour_bound", ()),
              _sig("fault_detected", "fault_detection"), _sig("s", "fault_detection")))


def make_run(robot="hyq_leg", t_end=2.0, *, meta=None, logs=None, truth=None, q=None,
             dt=1e-3, name="viz-test", signals="standard"):
    """A hand-made run with a smooth joint trajectory (state [q, v]); ``signals`` its
    declarations ("standard": :func:`standard_signals`)."""
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    if q is None:
        q = np.stack([-0.2 + 0.4 * np.sin(2 * np.pi * t / t_end),
                      1.4 + 0.4 * np.sin(2 * np.pi * t / t_end)], axis=1)
    nq = q.shape[1]
    x = np.hstack([q, np.gradient(q, t, axis=0)])
    labels = {"x": [f"q{i + 1}" for i in range(nq)] + [f"v{i + 1}" for i in range(nq)],
              "u": [f"u{i + 1}" for i in range(nq)]}
    m = {"robot": robot} if robot else {}
    m.update(meta or {})
    return SimResult(t=t, x=x, u=np.zeros((len(t), nq)), u_cmd=np.zeros((len(t), nq)),
                     logs=dict(logs or {}), truth=dict(truth or {}), labels=labels, meta=m,
                     name=name, t_final=float(t[-1]),
                     signals=standard_signals() if signals == "standard" else signals)


def keys(anim, path_suffix, prop):
    """(frames, values) of one animated property of the node whose path ends with
    path_suffix, checked against the lowered form the browser receives."""
    frames, values = anim.keys(path_suffix, prop)
    lowered = next(c for c in anim.lower() if c["path"].endswith(path_suffix))
    tr = next(t for t in lowered["clip"]["tracks"] if t["name"] == "." + prop)
    if tr["type"] == "boolean":
        assert tr["values"] == [bool(v) for v in values]
    else:
        assert tr["values"].type == 0x17        # Float32Array
        np.testing.assert_allclose(np.frombuffer(tr["values"].data, "<f4"),
                                   np.asarray(values).reshape(-1), rtol=1e-6, atol=1e-6)
    return frames, values


def built_scene(result, **kw):
    from hydrobs.viz.offline import offline_visualizer
    from hydrobs.viz.scene import RunScene
    scene = RunScene(result, fps=FPS, **kw)
    vis = offline_visualizer()
    info = scene.draw(vis)
    return scene, vis, info


# ----------------------------------------------------------------------------- light import
def test_import_hydrobs_and_viz_do_not_import_meshcat():
    code = ("import sys, hydrobs, hydrobs.viz, hydrobs.sim; "
            "print('meshcat' in sys.modules, 'pinocchio.visualize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    assert out == ["False", "False"]


# ----------------------------------------------------------------------------- geometry
def test_thesis_plane_maps_to_world_xz_and_rotations_are_proper():
    from hydrobs.viz.scene import _frame_of_line, _rot_y_to, to_world
    np.testing.assert_array_equal(to_world(np.array([[1.0, 2.0], [-3.0, 0.5]])),
                                  [[1.0, 0.0, 2.0], [-3.0, 0.0, 0.5]])
    rng = np.random.default_rng(3)
    dirs = [rng.normal(size=3) for _ in range(20)] + [np.array([0, -1.0, 0]),
                                                      np.array([0, 1.0, 0])]
    for d in dirs:
        d = d / np.linalg.norm(d)
        R = _rot_y_to(d)
        np.testing.assert_allclose(R @ [0, 1, 0], d, atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
    a = 0.7
    T = _frame_of_line(np.zeros(3), to_world(np.array([np.cos(a), np.sin(a)])),
                       to_world(np.array([-np.sin(a), np.cos(a)])))
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_joint_trajectory_uses_q_labels_in_number_order():
    from hydrobs.viz.scene import joint_trajectory
    r = make_run()
    r.labels["x"] = ["v1", "q2", "v2", "q1"]
    r.x = np.arange(12.0).reshape(3, 4)
    r.t = np.arange(3.0)
    np.testing.assert_array_equal(joint_trajectory(r, 2), r.x[:, [3, 1]])
    with pytest.raises(ShapeError, match="nq = 3"):
        joint_trajectory(r, 3)


def test_frame_times_scale_with_speed_and_end_at_the_last_sample():
    from hydrobs.viz.scene import frame_times
    t = np.linspace(0.0, 3.0, 3001)
    f1, f2 = frame_times(t, 1.0, 30.0), frame_times(t, 2.0, 30.0)
    assert f1.size == 91 and f2.size == 46
    np.testing.assert_allclose(np.diff(f2), 2.0 / 30.0)
    assert f1[-1] == pytest.approx(3.0) and f2[-1] == pytest.approx(3.0)
    f3 = frame_times(np.linspace(0.0, 1.01, 102), 1.0, 10.0)
    assert f3[-1] == pytest.approx(1.01) and f3[-2] == pytest.approx(1.0)


# ----------------------------------------------------------------------------- overlay keys
def test_missing_keys_give_no_overlay():
    from hydrobs.viz.overlays import read_overlays
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ov = read_overlays(make_run(), nq=2, joint_names=["hfe", "kfe"])
    assert ov.names() == []
    assert ov.trace and ov.ghost and ov.faults == []


def test_every_documented_key_gives_its_overlay():
    from hydrobs.viz.overlays import read_overlays
    r0 = make_run()
    n = len(r0.t)
    t = r0.t
    det = np.zeros((n, 2))
    det[t >= 1.25, 1] = 1.0
    r = make_run(meta={"wall": {"point": [0.0, -0.6], "normal": [0.0, 2.0]},
                       "target_surface": {"point": [0.0, -0.6], "angle": 0.3},
                       "k_n": {"k_0": 0.2, "k_inf": 0.005, "l": 5.0},
                       "faults": [{"joint": "kfe", "onset": 1.0, "label": "KFE leakage"}],
                       "viz": {"force_scale": 0.01}},
                 truth={"F_c": np.ones((n, 2))},
                 logs={"F_c_hat": np.ones((n, 3)), "q_d": r0.q, "p_d": np.zeros((n, 2)),
                       "fault_detected": det})
    ov = read_overlays(r, nq=2, joint_names=["hfe", "kfe"])
    assert set(ov.names()) == {"wall", "surface", "band", "force_true", "force_est", "q_ref",
                               "p_ref", "faults"}
    np.testing.assert_allclose(ov.wall.normal, [0.0, 1.0])
    assert abs(np.dot(ov.wall.direction, ov.wall.normal)) < 1e-15
    np.testing.assert_allclose(ov.surface.direction, [np.cos(0.3), np.sin(0.3)])
    np.testing.assert_allclose(ov.surface.normal, [-np.sin(0.3), np.cos(0.3)])
    np.testing.assert_allclose(ov.band, 0.195 * np.exp(-5.0 * t) + 0.005)
    assert ov.force_est.shape == (n, 2) and ov.force_scale == 0.01
    (f,) = ov.faults
    assert (f.joint, f.onset, f.label) == (1, 1.0, "KFE leakage")
    assert f.detected == pytest.approx(t[np.flatnonzero(t >= 1.25)[0]])


def test_chapter5_forms_of_surface_and_bound_are_read():
    from hydrobs.viz.overlays import read_overlays
    r = make_run(robot=None, meta={"target_surface": {"theta": np.pi / 4, "x0": 2.0, "y0": 0.5},
                                   "k_n": {"k_0": 0.2, "k_inf": 0.005, "rate": 5.0}})
    ov = read_overlays(r, nq=2, joint_names=["a", "b"])
    np.testing.assert_allclose(ov.surface.point, [2.0, 0.5])
    np.testing.assert_allclose(ov.surface.direction, [np.sqrt(0.5), np.sqrt(0.5)])
    assert ov.band[0] == pytest.approx(0.2)
    # a logged k_n wins over the formula
    r.logs["k_n"] = np.full(len(r.t), 0.05)
    assert np.all(read_overlays(r, nq=2, joint_names=["a", "b"]).band == 0.05)


@pytest.mark.parametrize("meta, key", [
    ({"wall": {"point": [0.0], "normal": [0, 1]}}, r"meta\['wall'\]\['point'\]"),
    ({"wall": [0, 1]}, r"meta\['wall'\]"),
    ({"target_surface": {"point": [0, 0]}}, r"meta\['target_surface'\]"),
    ({"k_n": {"k_0": 0.2}, "target_surface": {"point": [0, 0], "angle": 0}}, r"meta\['k_n'\]"),
    ({"faults": [{"joint": "elbow", "onset": 1.0}]}, r"meta\['faults'\]\[0\]\['joint'\]"),
    ({"viz": {"force_scale": -1}}, "force_scale"),
])
def test_malformed_key_warns_with_its_name_and_is_skipped(meta, key):
    from hydrobs.viz.overlays import OverlayWarning, read_overlays
    with pytest.warns(OverlayWarning, match=key):
        ov = read_overlays(make_run(meta=meta), nq=2, joint_names=["hfe", "kfe"])
    assert ov.wall is None and ov.band is None and not ov.faults
    assert ov.surface is None or "angle" in str(meta.get("target_surface"))
    assert ov.force_scale is None


def test_malformed_array_warns_and_is_skipped():
    from hydrobs.viz.overlays import OverlayWarning, read_overlays
    r = make_run(truth={"F_c": np.ones((5, 2))}, logs={"q_d": np.ones((2001, 3))})
    with pytest.warns(OverlayWarning) as rec:
        ov = read_overlays(r, nq=2, joint_names=["hfe", "kfe"])
    text = " ".join(str(w.message) for w in rec)
    assert "truth['F_c']" in text and "logs['q_d']" in text
    assert ov.force_true is None and ov.q_ref is None


def test_fault_onset_from_true_leakage_and_detection_from_switching_signal():
    from hydrobs.viz.overlays import read_overlays
    r = make_run()
    t = r.t
    c = np.zeros((len(t), 2))
    c[:, 0] = 1e-15 + np.where(t >= 0.6, 1.5e-9 * (1 - np.exp(-0.5 * (t - 0.6))), 0.0)
    s = np.zeros((len(t), 2))
    s[t >= 0.9, 0] = 1.0
    r.truth["C_t"] = c
    r.logs["s"] = s
    (f,) = read_overlays(r, nq=2, joint_names=["hfe", "kfe"]).faults
    assert f.joint == 0
    assert 0.6 <= f.onset <= 0.6 + 1e-3 + 1e-12     # the first sample after the rise starts
    assert f.detected == pytest.approx(0.9, abs=1e-9)
    # a non-binary signal declared as detection flags is refused with a warning
    from hydrobs.viz.overlays import OverlayWarning
    r.logs["s"] = s * 0.3 + 0.2
    with pytest.warns(OverlayWarning, match="fault_detection"):
        (f,) = read_overlays(r, nq=2, joint_names=["hfe", "kfe"]).faults
    assert f.detected is None


# ----------------------------------------------------------------------------- animation
def test_animation_places_the_robot_by_forward_kinematics_at_the_frame_times():
    import pinocchio as pin
    r = make_run(t_end=1.0)
    scene, vis, info = built_scene(r, speed=0.5)
    anim = scene.animation()
    vm = scene.robot.visual_model
    data = scene.model.createData()
    gd = pin.GeometryData(vm)
    assert info.n_frames == 61 and info.duration_s == pytest.approx(2.0)
    for gi, g in enumerate(vm.geometryObjects):
        frames, pos = keys(anim, "/robot/visuals/" + g.name, "position")
        _, quat = keys(anim, "/robot/visuals/" + g.name, "quaternion")
        assert len(frames) == info.n_frames
        for k in (0, 17, 60):
            tk = k * 0.5 / FPS
            qk = np.array([np.interp(tk, r.t, r.q[:, j]) for j in range(2)])
            pin.forwardKinematics(scene.model, data, qk)
            pin.updateGeometryPlacements(scene.model, data, vm, gd)
            assert frames[k] == k
            np.testing.assert_allclose(pos[k], gd.oMg[gi].translation, atol=1e-9)
            qx, qy, qz, qw = quat[k]
            R = pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()
            np.testing.assert_allclose(R, gd.oMg[gi].rotation, atol=1e-9)


def test_force_arrow_starts_at_the_task_point_and_points_along_the_thesis_force():
    n = 2001
    F = np.tile([3.0, 4.0], (n, 1))            # thesis plane: 3 N forward, 4 N up
    r = make_run(truth={"F_c": F}, logs={"F_c_hat": 0.5 * F})
    scene, vis, info = built_scene(r)
    anim = scene.animation()
    k = 10
    _, quat = keys(anim, "/overlays/force_true/shaft", "quaternion")
    qx, qy, qz, qw = quat[k]
    import pinocchio as pin
    R = pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()
    np.testing.assert_allclose(R[:, 1], [0.6, 0.0, 0.8], atol=1e-12)   # world (x, 0, y)
    _, pos = keys(anim, "/overlays/force_true/shaft", "position")
    np.testing.assert_allclose(pos[k], scene.p_task[k], atol=1e-12)
    # automatic scale: the largest force is 0.3 x the scene size long (shaft + head)
    from hydrobs.viz.scene import ARROW_HEAD
    E = scene.extent
    L_shaft = keys(anim, "/overlays/force_true/shaft", "scale")[1][k][1]
    assert L_shaft + ARROW_HEAD * E == pytest.approx(0.3 * E)
    tip = keys(anim, "/overlays/force_true/head", "position")[1][k]
    np.testing.assert_allclose(tip, scene.p_task[k] + L_shaft * np.array([0.6, 0, 0.8]),
                               atol=1e-12)
    L_est = keys(anim, "/overlays/force_est/shaft", "scale")[1][k][1]
    assert L_est + ARROW_HEAD * E == pytest.approx(0.15 * E)
    frames, shown = keys(anim, "/overlays/force_est/head", "visible")
    assert list(frames) == [0] and list(shown) == [True]


def test_band_thickness_is_twice_k_n_and_trace_and_fault_markers_appear_in_time():
    r = make_run(meta={"target_surface": {"point": [0.0, -0.6], "angle": 0.0},
                       "k_n": {"k_0": 0.2, "k_inf": 0.005, "l": 5.0},
                       "faults": [{"joint": 0, "onset": 1.0}],
                       "fault_detections": [{"joint": 0, "time": 1.5}]})
    scene, vis, info = built_scene(r)
    assert {"surface", "band", "trace", "faults"} <= set(info.overlays)
    assert [e["kind"] for e in info.events] == ["fault_onset", "fault_detected"]
    anim = scene.animation()
    _, band = keys(anim, "/overlays/band", "scale")
    for k in (0, 7, 59):
        tk = k / FPS
        # k_n is sampled every 1 ms and interpolated linearly at the frame times: relative
        # error <= dt^2/8 max|k_n''| / k_n < 5e-6
        assert band[k][2] == pytest.approx(2 * (0.195 * np.exp(-5 * tk) + 0.005), rel=1e-5)
    name, t_on = scene._trace_segments[len(scene._trace_segments) // 2]
    frames, shown = keys(anim, "/overlays/" + name, "visible")
    assert list(shown) == [False, True]
    assert frames[1] / FPS == pytest.approx(t_on, abs=0.5 / FPS)
    for part, t_ev in (("onset", 1.0), ("detected", 1.5)):
        frames, shown = keys(anim, f"/overlays/faults/j0/{part}", "visible")
        assert list(shown) == [False, True]
        assert frames[1] == int(np.ceil(t_ev * FPS - 1e-9))
        # the marker sits on the joint (HFE at the hip, the world origin)
        np.testing.assert_allclose(keys(anim, f"/overlays/faults/j0/{part}", "position")[1][5],
                                   [0, 0, 0], atol=1e-12)


def test_generic_urdf_robot_plays():
    q = np.zeros((501, 6))
    q[:, 1] = np.linspace(-1.0, -0.3, 501)
    r = make_run(robot="ur5", t_end=0.5, q=q)
    scene, vis, info = built_scene(r)
    assert info.robot == "ur5" and info.n_frames == 16 and "trace" in info.overlays


def test_run_without_robot_name_or_with_bad_speed_fails_before_anything_starts(monkeypatch):
    import importlib
    play_mod = importlib.import_module("hydrobs.viz.play")   # hydrobs.viz.play is the function
    started = []
    monkeypatch.setattr(play_mod, "MeshcatServer", lambda **kw: started.append(kw))
    with pytest.raises(ParameterError, match="robot="):
        play_mod.play(make_run(robot=None))
    with pytest.raises(ParameterError, match="speed"):
        play_mod.play(make_run(), speed=0.0)
    assert started == []


def test_diverged_run_is_shown_up_to_its_last_finite_sample():
    r = make_run(t_end=1.0)
    r.x[600:, 0] = np.nan
    r.status = "diverged"
    scene, vis, info = built_scene(r)
    assert info.t1 == pytest.approx(r.t[599])


# ----------------------------------------------------------------------------- export
def test_exported_page_is_self_contained_and_carries_the_scene(tmp_path):
    from hydrobs.viz import export_html
    r = make_run(meta={"faults": [{"joint": 0, "onset": 1.0, "label": "HFE leakage"}]})
    out = export_html(r, tmp_path / "run", speed=2.0)
    assert out.name == "run.html" and out.is_absolute()
    page = out.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    assert len(page_commands(page)) > 10
    cfg = json.loads(re.search(r"var cfg = (\{.*?\});\n", page).group(1))
    assert cfg["speed"] == 2.0 and cfg["robot"] == "hyq_leg"
    assert cfg["events"][0]["text"].startswith("HFE leakage")
    assert "<title>hydrobs: hyq_leg: viz-test</title>" in page


def page_commands(page: str) -> list[dict]:
    """The meshcat commands of an exported page, decoded, in the order the page hands them
    to the viewer."""
    import umsgpack
    body = page[page.index("})([") + 4:page.index("]);", page.index("})(["))]
    return [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'"([A-Za-z0-9+/=]+)"',
                                                                        body)]


def test_offline_page_holds_meshcat_servers_commands_in_order():
    """Two forms of one thing: the RecordingWindow's page and meshcat's server page for the
    same commands hold the same commands and the same viewer script; the page hands them to
    the viewer synchronously (no fetch, whose completion order is not the page's order) with
    every animation after every object and transform."""
    import umsgpack
    from hydrobs.viz.offline import RecordingWindow
    from hydrobs.viz.scene import RunScene
    from hydrobs.viz.server import MeshcatServer
    import meshcat

    class Tee:
        def __init__(self, a, b):
            self.a, self.b = a, b

        def send(self, command):
            self.a.send(command)
            self.b.send(command)

    r = make_run(t_end=0.3, truth={"F_c": np.ones((301, 2))},
                 meta={"wall": {"point": [0, -0.6], "normal": [0, 1]}})
    with MeshcatServer() as server:
        live = server.visualizer()
        rec = RecordingWindow()
        vis = meshcat.Visualizer(window=Tee(rec, live.window))
        scene = RunScene(r, fps=FPS)
        scene.draw(vis)
        vis.set_animation(scene.animation(), play=True)
        ours, theirs = rec.static_html(), live.static_html()
    mine = page_commands(ours)
    served = [umsgpack.unpackb(base64.b64decode(c)) for c in
              re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"',
                         theirs)]
    key = lambda c: umsgpack.packb(c)   # noqa: E731
    assert len(mine) == len(served) > 10
    assert sorted(map(key, mine)) == sorted(map(key, served))
    kinds = [c["type"] for c in mine]
    assert kinds.count("set_animation") == 1 and kinds[-1] == "set_animation"
    assert served[0]["type"] == "set_animation"    # meshcat's page: the animation first
    assert "fetch(" not in ours.split("</script>", 1)[1]
    script = lambda p: p[p.index("<script>"):p.index("</script>")]   # noqa: E731
    assert script(ours) == script(theirs)          # the same viewer (main.min.js)


# ----------------------------------------------------------------------------- server
def _listening_addresses(port: int) -> set[str]:
    addrs = set()
    for fname in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(fname).read().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            local, _, state = ln.split()[1:4]
            ip, p = local.split(":")
            if int(p, 16) == port and state == "0A":      # LISTEN
                addrs.add(ip)
    return addrs


def test_server_listens_on_loopback_only_and_stops():
    from urllib.parse import urlparse
    from hydrobs.viz.server import MeshcatServer
    import os
    if not os.path.exists("/proc/net/tcp"):
        pytest.skip("no /proc/net/tcp to inspect listening sockets")
    with MeshcatServer() as server:
        assert urlparse(server.web_url).hostname == "127.0.0.1"
        assert urlparse(server.zmq_url).hostname == "127.0.0.1"
        for url in (server.web_url, server.zmq_url):
            addrs = _listening_addresses(urlparse(url).port)
            assert addrs == {"0100007F"}, f"{url} listens on {addrs}"
        pid = server.pid
    assert not server.alive
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_server_that_cannot_start_gives_a_viewer_error_and_leaves_the_run_alone(
        tmp_path, monkeypatch):
    from hydrobs.viz import ViewerError, play
    r = make_run(t_end=0.5)
    path = r.save(tmp_path / "run.npz")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    loaded = SimResult.load(path)
    x_before = loaded.x.copy()
    monkeypatch.setattr(sys, "executable", "/bin/false")
    with pytest.raises(ViewerError, match="exited with code 1") as exc:
        play(loaded)
    assert isinstance(exc.value, HydrobsError) and "export_html" in str(exc.value)
    np.testing.assert_array_equal(loaded.x, x_before)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-such-python"))
    with pytest.raises(ViewerError, match="could not start"):
        play(loaded)


# ----------------------------------------------------------------------------- CLI
def test_main_play_writes_html_serves_and_reports_errors(tmp_path, capsys):
    from hydrobs.viz.play import main_play
    r = make_run(t_end=0.5)
    path = r.save(tmp_path / "run.npz")
    out = tmp_path / "page.html"
    assert main_play(argparse.Namespace(run=path, speed=2.0, html=out)) == 0
    assert out.is_file() and "wrote" in capsys.readouterr().out
    assert main_play(argparse.Namespace(run=path, speed=1.0, html=None,
                                        serve_seconds=0.3)) == 0
    text = capsys.readouterr().out
    assert "http://127.0.0.1:" in text and "overlays: trace" in text
    assert main_play(argparse.Namespace(run=tmp_path / "missing.npz", speed=1.0,
                                        html=None)) == 2
    assert "no run file" in capsys.readouterr().err
    assert main_play(argparse.Namespace(run=path, speed=-1.0, html=out)) == 2
    assert "speed" in capsys.readouterr().err


def test_hydrobs_play_command_writes_the_page(tmp_path):
    from hydrobs.cli import main
    path = make_run(t_end=0.5).save(tmp_path / "run.npz")
    out = tmp_path / "cli.html"
    assert main(["play", str(path), "--speed", "2", "--html", str(out)]) == 0
    cfg = json.loads(re.search(r"var cfg = (\{.*?\});\n", out.read_text()).group(1))
    assert cfg["speed"] == 2.0 and cfg["t1"] == pytest.approx(0.5)


def test_notebook_view_embeds_the_page_and_false_alarms_are_named():
    from hydrobs.viz import notebook_view
    r = make_run(t_end=0.5, meta={"faults": [{"joint": 1, "onset": 0.4, "label": "KFE leak"}],
                                  "fault_detections": [{"joint": 1, "time": 0.1}]})
    html = notebook_view(r, height=300).data
    assert html.startswith('<div style="height:300px') and '<iframe srcdoc="' in html
    scene, vis, info = built_scene(r)
    assert [e["text"] for e in info.events] == [
        "KFE leak (kfe) detected before its onset (false alarm)", "KFE leak (kfe) starts"]
