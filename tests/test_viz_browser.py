"""The viewer in a real browser (headless Chromium): a live loopback viewer and exported pages
opened from disk, for a short hydraulic-leg run against a spring wall (real simulator and
plant) and a short chapter-5 excavator run. Each test takes screenshots (saved under
test-artifacts/viz/ at the repository root, which git ignores) and checks that the robot is
drawn (many pixels differ from the background gradient) and that two animation frames differ.

Skipped, with the reason, when no Chromium is installed (Debian: apt-get install chromium).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydrobs.viz.browser import find_chromium

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(find_chromium() is None,
                                 reason="headless Chromium is not installed (Debian: apt-get "
                                        "install chromium); the viewer's browser tests need it")]

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts" / "viz"
SIZE = (800, 600)


# ----------------------------------------------------------------------------- runs
@pytest.fixture(scope="module")
def leg_run():
    """1.2 s of the hydraulic leg (HyQ meshes) pushed into a spring floor by a joint PD on the
    valve voltages (test-only controller; the thesis laws have their own tests)."""
    import hydrobs
    from hydrobs.plants.contact import SpringWall
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    from hydrobs.contracts import Signal
    from hydrobs.sim import Controller, simulate

    class JointPD(Controller):
        dt = 1e-3
        log_signals = (Signal("q_d", (2,), "rad", "q_d", "joint reference",
                              "joint_reference"),)

        def reset(self, t0, y0):
            pass

        def step(self, t, y):
            ramp = min(t / 0.8, 1.0)
            q_d = np.array([-0.2 + 0.3 * ramp, 1.4 - 0.9 * ramp])   # foot down into the floor
            # valve sign per joint found for the HyQ mounting: +hfe, -kfe
            u = np.clip(np.array([60.0, -60.0]) * (q_d - y["q"]), -12.0, 12.0)
            return u, {"q_d": q_d}

    robot = hydrobs.load_robot("hyq_leg")
    wall = {"point": [0.0, -0.60], "normal": [0.0, 1.0]}
    plant = HydraulicLeg(robot, contact=SpringWall(1e4, point=tuple(wall["point"]),
                                                   normal=tuple(wall["normal"])))
    x0 = np.array([-0.2, 1.4, 0.0, 0.0, 80e5, 80e5, 80e5, 80e5])
    res = simulate(plant, JointPD(), t_end=1.2, x0=x0, name="leg-wall",
                   meta={"robot": "hyq_leg", "wall": wall})
    assert res.ok and np.max(np.abs(res.truth["F_contact"][:, 1])) > 10.0  # it touches
    return res


@pytest.fixture(scope="module")
def excavator_run():
    """1 s of chapter 5, case 1 (proposed controller): target surface, k_n(t) band, tip path."""
    from hydrobs.scenarios import ch5
    setup = ch5.build_case("case1")
    res = ch5.run_one(setup, "Proposed controller", t_end=1.0)
    assert res.ok
    return res


# ----------------------------------------------------------------------------- pixels
def read_png(path) -> np.ndarray:
    import matplotlib.image as mpimg
    img = mpimg.imread(str(path))
    assert img.shape[:2] == (SIZE[1], SIZE[0]), img.shape
    return np.asarray(img[..., :3], dtype=float)


def scene_mask(img) -> np.ndarray:
    """Pixels outside the page's text boxes (legend at the top left, controls at the top
    right)."""
    m = np.ones(img.shape[:2], dtype=bool)
    m[:260, :270] = False
    m[:24, 540:] = False
    return m


def drawn(img) -> np.ndarray:
    """Pixels that differ from the background: the background is a vertical gradient, so
    each row's median is its background colour wherever the scene covers less than half of
    the row."""
    bg = np.median(img, axis=1, keepdims=True)
    return (np.max(np.abs(img - bg), axis=2) > 0.12) & scene_mask(img)


def check_drawn_and_different(a_png, b_png, *, min_drawn=0.01, min_changed=0.003):
    a, b = read_png(a_png), read_png(b_png)
    da, db = drawn(a), drawn(b)
    m = scene_mask(a)
    fa, fb = da.sum() / m.sum(), db.sum() / m.sum()
    assert fa > min_drawn and fb > min_drawn, (f"scene looks blank: {fa:.4f}, {fb:.4f} of the "
                                               f"pixels drawn ({a_png.name}, {b_png.name})")
    changed = (np.max(np.abs(a - b), axis=2) > 0.12) & m
    fc = changed.sum() / m.sum()
    assert fc > min_changed, f"the two frames are the same: {fc:.5f} of the pixels changed"
    return fa, fb, fc


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("which, t_a, t_b", [("leg", 0.0, 1.2), ("excavator", 0.0, 1.0)])
def test_live_viewer_draws_the_run_and_moves(which, t_a, t_b, leg_run, excavator_run):
    from hydrobs.viz import play
    from hydrobs.viz.browser import screenshot
    run = leg_run if which == "leg" else excavator_run
    shots = []
    with play(run, speed=1.0) as player:
        assert player.url.startswith("http://127.0.0.1:")
        for t in (t_a, t_b):
            player.still(t)
            out = ARTIFACTS / f"live_{which}_t{t:.1f}.png"
            shots.append(screenshot(player.url, out, size=SIZE, budget_ms=5000, timeout_s=60))
        assert player.server.alive
    assert not player.server.alive
    check_drawn_and_different(*shots)


@pytest.mark.parametrize("which, t_a, t_b", [("leg", 0.0, 1.2), ("excavator", 0.0, 1.0)])
def test_exported_page_opens_from_disk_and_shows_its_frames(which, t_a, t_b, leg_run,
                                                            excavator_run):
    from hydrobs.viz import export_html
    from hydrobs.viz.browser import screenshot
    run = leg_run if which == "leg" else excavator_run
    page = export_html(run, ARTIFACTS / f"{which}.html")
    shots = [screenshot(page.as_uri() + f"#t={t}", ARTIFACTS / f"html_{which}_t{t:.1f}.png",
                        size=SIZE, budget_ms=5000, timeout_s=60) for t in (t_a, t_b)]
    check_drawn_and_different(*shots)


def test_exported_page_plays_by_itself_offline(leg_run):
    """No #t: the animation starts on load; after 0.3 s and after 2.5 s of (virtual) time the
    page shows different frames (at speed 0.5 the 1.2 s run lasts 2.4 s)."""
    from hydrobs.viz import export_html
    from hydrobs.viz.browser import screenshot
    page = export_html(leg_run, ARTIFACTS / "leg_autoplay.html", speed=0.5)
    shots = [screenshot(page.as_uri(), ARTIFACTS / f"autoplay_leg_{ms}ms.png", size=SIZE,
                        budget_ms=ms, timeout_s=60) for ms in (300, 2500)]
    check_drawn_and_different(*shots)


def test_snapshot_renders_one_instant(excavator_run):
    from hydrobs.viz import snapshot
    out = snapshot(excavator_run, ARTIFACTS / "snapshot_excavator_t0.5.png", t=0.5, size=SIZE)
    img = read_png(out)
    assert drawn(img).sum() / scene_mask(img).sum() > 0.01
