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

What is drawn, and from which keys
----------------------------------
The robot moves along the recorded joint angles (state labels ``q1``, ``q2``, ...), loaded from
the ``robot=`` argument, else from ``meta["robot"]`` (else ``params["plant"]["robot"]``): a
name the run holds loads only a registered robot, or a ``.urdf`` inside the folder of the file
the run was loaded from (:func:`hydrobs.viz.scene.robot_from_run`). Strings from the run
(name, labels) are escaped wherever the exported page uses them
(:func:`hydrobs.viz.html.script_json`).
Overlays are chosen from the run's data; a missing key means no overlay, a malformed one
gives an ``OverlayWarning`` and is skipped. Thesis-plane quantities (x forward, y up) are
drawn in the world x-z plane: (x, y) -> world (x, 0, y). Arrays have one row per sample of
``result.t``.

=========================== =============================== =====================================
key                         form (SI units)                 drawn as
=========================== =============================== =====================================
``meta["robot"]``           name, or URDF path in the run   the robot (``hydrobs.load_robot``)
                            file's folder
``truth["F_c"]``            (N, 2) [N] (more columns: the   green arrow at the task point (foot,
                            first two are used); else       bucket tip): the true external force
                            ``truth["F_ext"]`` (the leg's   on the robot, tail at the point
                            total foot force)
``logs["F_c_hat"]``         (N, 2) [N]                      orange arrow: the estimated force
``meta["wall"]``            {"point": [x, y], "normal":     grey wall slab; the normal points to
                            [nx, ny]} [m]                   the free side (where the robot is)
``meta["wall_x"]`` /        x or y of a vertical / flat     the same; free side = where the task
``meta["wall_y"]``          wall [m]                        point starts
``meta["target_surface"]``  {"point": [x, y], "angle": rad} brown slab below the target line
                            (or "x0", "y0"; "theta": rad;   (the soil)
                            "slope_deg": deg)
``logs["k_n"]``             (N,) [m]                        yellow band of half-width k_n(t)
                                                            about the target surface
``meta["k_n"]``             {"k_0": m, "k_inf": m,          the same band, k_n(t) =
                            "l" or "rate": 1/s}             (k_0 - k_inf) exp(-l t) + k_inf
                                                            (the log wins if both are given)
``logs["p_d"]``             (N, 2) [m] (more columns: the   purple marker at the reference point
                            first two)                      and the faint reference path
``logs["q_d"]``             (N, nq) [rad]                   translucent "ghost" robot at the
                                                            joint reference (only if the joints
                                                            leave it by > 0.01 rad somewhere)
``meta["faults"]``          [{"joint": index or name,       amber sphere on the joint from the
                            "onset": s, "label": str}, ..]  onset on; the event in the legend
``truth["C_t"]``            (N, n_joints) [m^3/(s Pa^0.5)]  without ``meta["faults"]``: a fault
                                                            onset where the true leakage
                                                            coefficient starts to rise
``logs["fault_detected"]``  (N,) or (N, n_joints), 0/1      red halo from the first sample > 0.5
                            (also ``logs["s"]``, eq. 3.33,
                            when it is all 0/1)
``meta["fault_detections"]`` [{"joint": .., "time": s}, ..] the same, given as times (wins)
``meta["viz"]``             {"force_scale": m/N, "trace":   display options: arrow length per
                            bool, "ghost": bool}            newton (default: longest arrow 0.3 x
                                                            the scene size), task-point path and
                                                            ghost on/off (default on)
=========================== =============================== =====================================

The task-point path (foot, bucket tip; blue) is traced as the animation runs for every robot
with a task frame. Aliases read as well (chapter code may already use them): ``F_contact``,
``F_env`` for the true force (truth, then logs); ``F_contact_hat``, ``F_hat``,
``F_ext_hat``; ``q_ref``, ``qd``; ``r_d`` (chapter 5), ``x_d``, ``p_ref``; ``fault_flag(s)``,
``alarm``.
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
