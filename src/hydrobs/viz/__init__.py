"""3D playback of runs in the Meshcat viewer (Pinocchio's ``MeshcatVisualizer``).

Public API
----------
``play(result, speed=1.0, host="127.0.0.1", port=None)``
    Serve a live viewer on loopback (a free port unless ``port`` is given; requests whose
    ``Host`` or ``Origin`` is not the viewer itself get 403) playing the run (returns a
    :class:`Player`: ``.url``, ``.still(t)``, ``.replay()``, ``.wait()``, ``.close()``; also a
    context manager).
``export_html(result, path, fps=30, speed=1.0)``
    One self-contained HTML file that plays offline (``file.html#t=4.5`` opens it paused at
    run time 4.5 s).
``notebook_view(result, height=420)``
    The same page embedded in a notebook cell.
``snapshot(result, "frame.png", t=2.5)``
    A PNG of one instant, rendered by headless Chromium from the exported page.
``main_play(args)``
    ``hydrobs play RUN.npz [--speed S] [--html OUT.html] [--robot R] [--host H] [--port P]``.

meshcat and Pinocchio are imported only when a scene is built: ``import hydrobs.viz`` is
light, and ``import hydrobs`` never imports it.

What is drawn, and from which signals
-------------------------------------
The robot moves along the recorded joint angles (state labels ``q1``, ``q2``, ...), loaded from
the ``robot=`` argument, else from ``meta["robot"]`` (else ``params["plant"]["robot"]``): a
name the run holds loads only a registered robot, or a ``.urdf`` inside the folder of the file
the run was loaded from (:func:`hydrobs.viz.scene.robot_from_run`). Strings from the run
(name, labels) are escaped wherever the exported page uses them
(:func:`hydrobs.viz.html.script_json`).
Overlays are chosen from the run's data. A sampled overlay (forces, references, band, fault
flags, leakage) is found through the run's declared signals (``result.signals``, see
:mod:`hydrobs.contracts.signals`) by its ``role``, never by guessing a key; a scene fact comes
from ``meta``. A missing signal or key means no overlay; a malformed one gives an
``OverlayWarning`` and is skipped. Thesis-plane quantities (x forward, y up) are drawn in the
world x-z plane: (x, y) -> world (x, 0, y). Arrays have one row per sample of ``result.t``.

================================ =============================== ================================
declared role, or meta key       form (SI units)                 drawn as
================================ =============================== ================================
``meta["robot"]``                name, or URDF path in the run   the robot (``hydrobs.load_robot``)
                                 file's folder
role ``contact_force``           (2,) or more [N] per sample:    green arrow at the task point
                                 the first two are used          (foot, bucket tip): the true
                                                                 external force on the robot
role ``contact_force_estimate``  the same                        orange arrow: the estimate
``meta["wall"]``                 {"point": [x, y], "normal":     grey wall slab; the normal points
                                 [nx, ny]} [m]                   to the free side
``meta["wall_x"]`` /             x or y of a vertical / flat     the same; free side = where the
``meta["wall_y"]``               wall [m]                        task point starts
``meta["target_surface"]``       {"point": [x, y], "angle": rad} brown slab below the target line
                                 (or "x0", "y0"; "theta": rad;   (the soil)
                                 "slope_deg": deg)
role ``contour_bound``           scalar [m] per sample           yellow band of half-width k_n(t)
                                                                 about the target surface
``meta["k_n"]``                  {"k_0": m, "k_inf": m,          the same band, k_n(t) =
                                 "l" or "rate": 1/s}             (k_0 - k_inf) exp(-l t) + k_inf
                                                                 (the declared signal wins)
role ``task_reference``          (2,) or more [m]                purple marker at the reference
                                                                 point and the reference path
role ``joint_reference``         (nq,) [rad]                     translucent "ghost" robot at the
                                                                 joint reference (only if the
                                                                 joints leave it by > 0.01 rad)
``meta["faults"]``               [{"joint": index or name,       amber sphere on the joint from
                                 "onset": s, "label": str}, ..]  the onset on; legend event
role ``leakage``                 (n_joints,) [m^3/(s Pa^0.5)]    without ``meta["faults"]``: a
                                                                 fault onset where the true
                                                                 leakage coefficient rises
role ``fault_detection``         scalar or (n_joints,), 0/1      red halo from the first sample
                                                                 > 0.5
``meta["fault_detections"]``     [{"joint": .., "time": s}, ..]  the same, given as times (wins)
``meta["viz"]``                  {"force_scale": m/N, "trace":   display options: arrow length
                                 bool, "ghost": bool}            per newton (default: longest
                                                                 arrow 0.3 x the scene size),
                                                                 task-point path and ghost on/off
================================ =============================== ================================

The task-point path (foot, bucket tip; blue) is traced as the animation runs for every robot
with a task frame. A run saved before signals were declared (format 1 or 2) has no sampled
overlays; the robot still plays.
"""

from __future__ import annotations

from .html import export_html, notebook_view, scene_html, snapshot
from .overlays import OverlayWarning, read_overlays
from .play import Player, main_play, play
from .scene import RunScene, SceneInfo
from .server import MeshcatServer, ViewerError

__all__ = ["play", "Player", "export_html", "notebook_view", "scene_html", "snapshot", "main_play",
           "RunScene", "SceneInfo", "MeshcatServer", "ViewerError", "OverlayWarning",
           "read_overlays"]
