"""Build the Meshcat scene of a run: the robot, its overlays and one animation.

:class:`RunScene` takes a run (a :class:`hydrobs.sim.SimResult` or any object with ``t``,
``x``, ``labels``, ``meta``, ``logs``, ``truth``), the robot that produced it and a
``meshcat.Visualizer`` (live, through :class:`hydrobs.viz.server.MeshcatServer`, or offline,
through :class:`hydrobs.viz.offline.RecordingWindow`). :meth:`RunScene.draw` sends the static
part (robot meshes through ``pinocchio.visualize.MeshcatVisualizer``, wall, target surface,
camera, background); :meth:`RunScene.animation` returns a ``meshcat.animation.Animation``
sampled at ``fps`` frames per second of playback, where playback second ``s`` shows run time
``t0 + speed * s``.

Coordinates: the thesis plane (x forward, y up) is the world x-z plane, so a thesis point or
force (x, y) is drawn at world (x, 0, y). Robot placements come from Pinocchio's forward
kinematics of the recorded joint angles (state labels ``q1``, ``q2``, ...), linearly
interpolated at the frame times.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .._validation import check_positive
from ..errors import ParameterError, ShapeError
from .overlays import OverlayData, read_overlays

# colours (0xRRGGBB) and opacities of the overlays; the HTML legend uses the same table
COLORS = {
    "force_true": 0x2CA02C,   # green: true contact force
    "force_est": 0xFF7F0E,    # orange: estimated contact force
    "wall": 0x7F7F7F,
    "surface": 0x8C564B,      # brown: target surface (soil below it)
    "band": 0xFFD000,         # yellow: prescribed contouring band +-k_n(t)
    "trace": 0x1F77B4,        # blue: traced task-point (foot / bucket-tip) path
    "p_ref": 0x9467BD,        # purple: task-space reference point and path
    "ghost": 0x6FA8DC,        # light blue: joint-space reference (ghost robot)
    "fault_onset": 0xFF9900,  # amber: fault active (from its onset)
    "fault_detected": 0xD62728,  # red: fault detected
}
LABELS = {
    "force_true": "true external force (task point)", "force_est": "estimated force",
    "wall": "wall", "surface": "target surface", "band": "prescribed band +-k_n(t)",
    "trace": "task-point path", "p_ref": "task reference", "ghost": "joint reference (ghost)",
    "fault_onset": "fault active", "fault_detected": "fault detected",
}
MAX_FRAMES = 6000
#: Valid playback speeds (run seconds per playback second): a 1000 s run plays in one second
#: at the top, one second of run lasts about 17 minutes at the bottom.
SPEED_RANGE = (1e-3, 1e3)
#: Largest animation frame rate [frames per playback second].
MAX_FPS = 1000.0
MAX_TRACE_SEGMENTS = 240
ARROW_HEAD = 0.07   # arrow head length / scene size
GHOST_MIN_ERROR = 0.01   # [rad]: smallest joint tracking error for which the ghost is drawn


def _hex(c: int) -> str:
    return f"#{c:06x}"


def to_world(p2: np.ndarray) -> np.ndarray:
    """Thesis-plane points (..., 2) -> world points (..., 3) = (x, 0, y)."""
    p2 = np.asarray(p2, dtype=float)
    out = np.zeros(p2.shape[:-1] + (3,))
    out[..., 0] = p2[..., 0]
    out[..., 2] = p2[..., 1]
    return out


def _rot_y_to(d: np.ndarray) -> np.ndarray:
    """Rotation matrix that takes the local y axis (three.js cylinder axis) to unit d."""
    y = np.array([0.0, 1.0, 0.0])
    c = float(np.dot(y, d))
    if c < -1.0 + 1e-12:          # opposite: half turn about x
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(y, d)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _frame_of_line(point_w: np.ndarray, direction_w: np.ndarray, normal_w: np.ndarray,
                   ) -> np.ndarray:
    """Homogeneous transform whose x axis is the line direction and z axis its normal."""
    T = np.eye(4)
    T[:3, 0] = direction_w
    T[:3, 2] = normal_w
    T[:3, 1] = np.cross(normal_w, direction_w)
    T[:3, 3] = point_w
    return T


@dataclass
class RobotView:
    """What the scene needs of a robot."""
    name: str
    model: Any                      # pinocchio.Model
    visual_model: Any               # pinocchio.GeometryModel
    task_frame: str | None
    joint_names: list[str]

    @classmethod
    def from_manipulator(cls, robot) -> "RobotView":
        vm = robot.visual_model() if callable(getattr(robot, "visual_model", None)) \
            else getattr(robot, "visual_model")
        return cls(name=str(getattr(robot, "name", "robot")), model=robot.model,
                   visual_model=vm, task_frame=getattr(robot, "task_frame", None),
                   joint_names=list(getattr(robot, "joint_names",
                                            [str(n) for n in list(robot.model.names)[1:]])))


def robot_name_of(result) -> str | None:
    """The robot a run was made with: ``meta["robot"]``, else ``params["plant"]["robot"]``."""
    name = getattr(result, "robot", None)
    if isinstance(name, str) and name:
        return name
    meta = getattr(result, "meta", None) or {}
    if isinstance(meta.get("robot"), str):
        return meta["robot"]
    plant = (getattr(result, "params", None) or {}).get("plant")
    if isinstance(plant, dict) and isinstance(plant.get("robot"), str):
        return plant["robot"]
    return None


def robot_from_run(name: str, run_file=None):
    """What a robot name read from a run may load: a registered robot name (see
    :func:`hydrobs.available_robots`; the example-robot-data names too, which then ask for that
    package), or a ``.urdf`` file inside the folder of the run file ``run_file`` (a relative
    name is taken from that folder; symbolic links are followed before the check). Returns the
    name or the resolved path for :func:`hydrobs.load_robot`.

    A run file is data: a path it names anywhere else (``/dev/zero``, ``../../secret.urdf``,
    a folder in the current directory) is refused with a :class:`ParameterError`, and so is
    any path named by a run made in this process (no file). A robot passed explicitly
    (``robot=`` / ``hydrobs play --robot``) is not restricted."""
    from .. import robot as robot_mod
    registered = set(robot_mod.available_robots()) | set(getattr(robot_mod, "_ERD_ROBOTS", {}))
    if name in registered:
        return name
    fix = ("pass the robot yourself (robot='hyq_leg' or robot='path/to/robot.urdf'; on the "
           "command line hydrobs play RUN.npz --robot NAME_OR_URDF), or keep the URDF in the "
           "run file's folder")
    known = sorted(robot_mod.available_robots())
    if run_file is None:
        raise ParameterError(f"the run names its robot {name!r}, which is not a registered "
                             f"robot ({', '.join(known)}), and the run has no file whose "
                             f"folder could hold its URDF; {fix}")
    folder = Path(run_file).resolve().parent
    cand = Path(name)
    target = (cand if cand.is_absolute() else folder / cand).resolve()
    inside = target.is_relative_to(folder)
    if not (inside and target.suffix.lower() == ".urdf" and target.is_file()):
        why = ("is not inside the run file's folder " + repr(str(folder)) if not inside else
               "is not an existing .urdf file")
        raise ParameterError(f"the run file names its robot {name!r}, which is not a "
                             f"registered robot ({', '.join(known)}) and as a path "
                             f"({str(target)!r}) {why}; hydrobs loads a robot path a run file "
                             f"names only from the run file's own folder: {fix}")
    _check_meshes_inside(target, folder, name, fix)
    return str(target)


def _check_meshes_inside(urdf: Path, folder: Path, name: str, fix: str) -> None:
    """Every ``<mesh filename=...>`` of a URDF a run file names must be a file inside the run
    file's folder or inside the installed robot data (hydrobs's own robots, example-robot-data):
    a relative path (from the URDF's folder), a ``file://`` URI, or a ``package://PKG/PATH``
    found as ``PKG/PATH`` under one of those folders (or ``PATH`` under the run's folder).
    Checked on the XML before Pinocchio reads any mesh, so a crafted URDF cannot make the viewer
    read (and the HTML export embed) a file elsewhere."""
    import xml.etree.ElementTree as ET

    from ..robot import example_robot_data_share, robots_dir
    roots = [folder] + [Path(r).resolve() for r in (robots_dir(), example_robot_data_share())
                        if r is not None]
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ParameterError(f"the run file names its robot {name!r}: {str(urdf)!r} is not "
                             f"readable XML ({exc}); {fix}") from None
    for mesh in root.iter("mesh"):
        uri = (mesh.get("filename") or "").strip()
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            cands = [r / rest for r in roots] + [folder / rest.partition("/")[2]]
        else:
            path = Path(uri[len("file://"):] if uri.startswith("file://") else uri).expanduser()
            cands = [path if path.is_absolute() else urdf.parent / path]
        if not any(c.resolve().is_file() and any(c.resolve().is_relative_to(r) for r in roots)
                   for c in cands):
            raise ParameterError(f"the run file names its robot {name!r}, whose URDF refers to "
                                 f"the mesh {uri!r}, which is not a file inside the run file's "
                                 f"folder {str(folder)!r} or the installed robot data; hydrobs "
                                 f"reads the meshes of a robot a run file names only from there"
                                 f": {fix}")


def resolve_robot(result, robot=None) -> RobotView:
    """``robot``: None (use the run's robot name, as far as :func:`robot_from_run` lets it
    load), a name or URDF path for :func:`hydrobs.load_robot`, a :class:`hydrobs.Manipulator`,
    or a :class:`RobotView`."""
    if isinstance(robot, RobotView):
        return robot
    if robot is None:
        name = robot_name_of(result)
        if name is None:
            raise ParameterError(
                "the run does not name its robot (no meta['robot'] and no "
                "params['plant']['robot']); pass robot='hyq_leg' (or another name or a URDF "
                "path), or set result.meta['robot'] when the run is made")
        robot = robot_from_run(name, getattr(result, "source", None))
        if Path(robot).suffix.lower() == ".urdf":    # a URDF in the run's folder: its
            from ..robot import load_robot           # relative meshes are found beside it
            robot = load_robot(robot, package_dirs=[Path(robot).parent])
    if isinstance(robot, str) or hasattr(robot, "__fspath__"):
        from ..robot import load_robot
        robot = load_robot(robot)
    return RobotView.from_manipulator(robot)


def joint_trajectory(result, nq: int) -> np.ndarray:
    """Joint angles (N, nq) from the state columns labelled q1..q<nq> (in the order of their
    numbers); without labels, the first nq columns of the state."""
    x = np.asarray(result.x, dtype=float)
    t = np.asarray(result.t, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise ShapeError(f"result.x must have shape (len(t), nx) = ({t.shape[0]}, nx), got "
                         f"{x.shape}")
    labels = getattr(result, "labels", None) or {}
    xl = list(labels.get("x", [])) if isinstance(labels, dict) else list(labels)
    idx = sorted(((int(m.group(1)), i) for i, lab in enumerate(xl)
                  if (m := re.fullmatch(r"q(\d+)", str(lab)))))
    if idx:
        cols = [i for _, i in idx]
        if len(cols) != nq:
            raise ShapeError(f"the run has {len(cols)} joint-angle columns "
                             f"{[xl[i] for i in cols]} but the robot has nq = {nq}; play it "
                             "with the robot that made it (robot=...)")
    else:
        if x.shape[1] < nq:
            raise ShapeError(f"the run's state has {x.shape[1]} columns and no q1.. labels; "
                             f"the robot needs nq = {nq} joint angles")
        cols = list(range(nq))
    q = x[:, cols]
    return q


def check_speed(speed) -> float:
    """``speed`` as a float within :data:`SPEED_RANGE`, else a :class:`ParameterError`."""
    lo, hi = SPEED_RANGE
    ok = isinstance(speed, numbers.Real) and not isinstance(speed, bool)
    v = float(speed) if ok else math.nan
    if not lo <= v <= hi:
        raise ParameterError(f"speed = {speed!r} is outside the valid range [{lo:g}, {hi:g}]: "
                             "it is the playback speed factor (1 plays at real time, 2 twice "
                             "as fast, 0.5 at half speed)")
    return v


def check_fps(fps) -> float:
    """``fps`` as a float in (0, :data:`MAX_FPS`], else a :class:`ParameterError`."""
    v = check_positive("fps", fps, "1/s")
    if v > MAX_FPS:
        raise ParameterError(f"fps = {v:g} 1/s is outside the valid range (0, {MAX_FPS:g}] 1/s "
                             "(animation frames per playback second; 30 is smooth)")
    return v


def frame_count(t0: float, t1: float, speed: float, fps: float) -> int:
    """Number of frames :func:`frame_times` returns for a run from ``t0`` to ``t1``, computed
    without allocating them."""
    n = int(math.floor((t1 - t0) / speed * fps + 1e-9)) + 1
    return n + (t0 + (n - 1) * (speed / fps) < t1 - 1e-12)


def frame_times(t: np.ndarray, speed: float, fps: float) -> np.ndarray:
    """Run times shown by the animation frames: t0, t0 + speed/fps, ... up to t_end
    (the last sample is always included)."""
    t0, t1 = float(t[0]), float(t[-1])
    n = int(math.floor((t1 - t0) / speed * fps + 1e-9)) + 1
    tf = t0 + np.arange(n) * (speed / fps)
    if tf[-1] < t1 - 1e-12:
        tf = np.append(tf, t1)
    return tf


def interp_rows(t: np.ndarray, a: np.ndarray, tf: np.ndarray) -> np.ndarray:
    """Column-wise linear interpolation of (N, k) samples at the times tf."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        return np.interp(tf, t, a)
    return np.stack([np.interp(tf, t, a[:, j]) for j in range(a.shape[1])], axis=1)


@dataclass
class SceneInfo:
    """What was drawn: for messages, the HTML legend and tests."""
    robot: str
    t0: float
    t1: float
    speed: float
    fps: float
    n_frames: int
    duration_s: float               # playback length [s]
    overlays: list[str] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)   # {"t": s, "text": ...}
    center: list[float] = field(default_factory=list)
    extent: float = 1.0


class RunScene:
    """The scene of one run; see the module docstring.

    Parameters
    ----------
    result : the run.
    robot : see :func:`resolve_robot`.
    speed : playback speed in [0.001, 1000] (:data:`SPEED_RANGE`): 1 is real time, 2 twice as
        fast.
    fps : animation frames per second of playback, in (0, 1000]; a long run is thinned to at
        most :data:`MAX_FRAMES` frames (the frame count is computed before any is allocated).
    """

    def __init__(self, result, *, robot=None, speed: float = 1.0, fps: float = 30.0) -> None:
        import pinocchio as pin
        self.speed = check_speed(speed)
        self.fps = check_fps(fps)
        t = np.asarray(result.t, dtype=float)
        if t.ndim != 1 or t.shape[0] < 1:
            raise ShapeError(f"result.t must be a non-empty 1-D array, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("result.t must be finite and strictly increasing")
        self.result = result
        self.robot = resolve_robot(result, robot)
        self.model = self.robot.model
        q = joint_trajectory(result, self.model.nq)
        finite = np.all(np.isfinite(q), axis=1)
        if not finite.any():
            raise ParameterError("the run has no finite joint-angle sample to show")
        # a diverged run: show it up to its last finite sample
        last = int(np.flatnonzero(finite)[-1])
        self.t, self.q = t[: last + 1], q[: last + 1]
        if len(self.t) == 1:
            self.t = np.array([self.t[0], self.t[0] + 1.0 / self.fps])
            self.q = np.vstack([self.q, self.q])
        n_frames = frame_count(float(self.t[0]), float(self.t[-1]), self.speed, self.fps)
        if n_frames > MAX_FRAMES:
            self.fps = self.fps * MAX_FRAMES / n_frames
        tf = frame_times(self.t, self.speed, self.fps)
        self.tf = tf
        self.qf = interp_rows(self.t, self.q, tf)
        self.data = self.model.createData()
        self.task_id = (self.model.getFrameId(self.robot.task_frame)
                        if self.robot.task_frame and self.model.existFrame(self.robot.task_frame)
                        else len(self.model.frames) - 1)
        self.ov: OverlayData = read_overlays(result, nq=self.model.nq,
                                             joint_names=self.robot.joint_names)
        n = len(self.t)
        # task point (world) and joint origins at the frame times
        self.p_task = np.zeros((tf.size, 3))
        self.p_joint = np.zeros((tf.size, self.model.njoints, 3))
        for k, qk in enumerate(self.qf):
            pin.framesForwardKinematics(self.model, self.data, qk)
            self.p_task[k] = self.data.oMf[self.task_id].translation
            for j in range(self.model.njoints):
                self.p_joint[k, j] = self.data.oMi[j].translation
        self._geometry_points = self._visual_bounds()
        self._bounds()
        if self.ov.wall is not None and self.ov.wall_side_from_start:
            # wall given as a coordinate only: its free side is where the task point starts
            w = self.ov.wall
            p0 = np.array([self.p_task[0, 0], self.p_task[0, 2]])
            if np.dot(p0 - w.point, w.normal) < 0:
                from .overlays import Line2
                self.ov.wall = Line2(point=w.point, direction=-w.direction, normal=-w.normal)
        self._n_samples = n

    # ------------------------------------------------------------------ geometry helpers
    def _visual_bounds(self) -> np.ndarray:
        """World points bounding the visuals at the first, middle and last frame."""
        import pinocchio as pin
        vm = self.robot.visual_model
        vd = pin.GeometryData(vm)
        pts = []
        for k in sorted({0, len(self.tf) // 2, len(self.tf) - 1}):
            pin.forwardKinematics(self.model, self.data, self.qf[k])
            pin.updateGeometryPlacements(self.model, self.data, vm, vd)
            for i, g in enumerate(vm.geometryObjects):
                M = vd.oMg[i]
                lo = hi = None
                try:
                    geom = g.geometry
                    geom.computeLocalAABB()
                    lo, hi = np.array(geom.aabb_local.min_), np.array(geom.aabb_local.max_)
                    lo, hi = lo * np.asarray(g.meshScale), hi * np.asarray(g.meshScale)
                except Exception:
                    pass
                if lo is None or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) \
                        or np.any(np.abs(hi - lo) > 50):
                    pts.append(np.array(M.translation))
                    continue
                for c in range(8):
                    corner = np.where([(c >> b) & 1 for b in range(3)], hi, lo)
                    pts.append(M.rotation @ corner + M.translation)
        return np.array(pts)

    def _bounds(self) -> None:
        pts = [self.p_task, self.p_joint.reshape(-1, 3), self._geometry_points]
        ov = self.ov
        if ov.p_ref is not None:
            pts.append(to_world(ov.p_ref))
        lo = np.min(np.vstack(pts), axis=0)
        hi = np.max(np.vstack(pts), axis=0)
        self.center = 0.5 * (lo + hi)
        self.extent = float(max(hi[0] - lo[0], hi[2] - lo[2], 0.3))
        self.floor_z = float(lo[2])

    def _line_extent(self, line) -> tuple[np.ndarray, float]:
        """Centre (thesis plane) and length of a drawn wall or surface: the span of the task
        point's path along the line, plus 0.4 of the scene size on each side."""
        p2 = self.p_task[:, [0, 2]]
        s = (p2 - line.point) @ line.direction
        lo, hi = float(s.min()) - 0.4 * self.extent, float(s.max()) + 0.4 * self.extent
        return line.point + 0.5 * (lo + hi) * line.direction, hi - lo

    # ------------------------------------------------------------------ static scene
    def draw(self, vis) -> SceneInfo:
        """Send the static scene (robot, overlays, camera, background) to ``vis``."""
        from .offline import import_meshcat
        import_meshcat()
        import meshcat.geometry as mg
        import meshcat.transformations as tf
        from pinocchio.visualize import MeshcatVisualizer

        E = self.extent
        vis.delete()
        self.viz = MeshcatVisualizer(self.model, None, self.robot.visual_model,
                                     data=self.model.createData())
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName="robot")
        self.viz.display(self.qf[0])
        self.ghost = None
        ov = self.ov
        overlays: list[str] = []
        if ov.q_ref is not None and ov.ghost and self._ghost_useful():
            self.ghost = self._draw_ghost(vis)
            overlays.append("ghost")

        def mat(name, opacity=1.0):
            return mg.MeshLambertMaterial(color=COLORS[name], opacity=opacity,
                                          transparent=opacity < 1.0)

        ov_root = vis["overlays"]

        def slab(name, line, thick, opacity):
            """A slab of the given thickness on the solid side of a line (wall, surface)."""
            c, L = self._line_extent(line)
            T = _frame_of_line(to_world(c - 0.5 * thick * line.normal),
                               to_world(line.direction), to_world(line.normal))
            ov_root[name].set_object(mg.Box([L, 0.6 * E, thick]), mat(name, opacity))
            ov_root[name].set_transform(T)
            overlays.append(name)
            return c, L

        if ov.wall is not None:
            slab("wall", ov.wall, 0.02 * E, 0.45)
        if ov.surface is not None:
            c, L = slab("surface", ov.surface, 0.03 * E, 0.6)
            if ov.band is not None:
                Tb = _frame_of_line(to_world(c), to_world(ov.surface.direction),
                                    to_world(ov.surface.normal))
                ov_root["band"].set_transform(Tb)
                ov_root["band/slab"].set_object(mg.Box([L, 0.62 * E, 1.0]), mat("band", 0.35))
                overlays.append("band")
        for key in ("force_true", "force_est"):
            if getattr(ov, key) is None:
                continue
            # the true force wide and translucent, the estimate thin and solid inside it
            r, op = (0.016 * E, 0.45) if key == "force_true" else (0.008 * E, 1.0)
            node = ov_root[key]
            node["shaft/geom"].set_object(mg.Cylinder(1.0, r), mat(key, op))
            node["shaft/geom"].set_transform(tf.translation_matrix([0, 0.5, 0]))
            node["head/geom"].set_object(
                mg.Cylinder(ARROW_HEAD * E, radiusTop=0.0, radiusBottom=2.2 * r), mat(key, op))
            node["head/geom"].set_transform(tf.translation_matrix([0, 0.5 * ARROW_HEAD * E, 0]))
            overlays.append(key)
        if ov.trace:
            self._trace_idx = self._trace_points()
            r = 0.004 * E
            pts = self.p_task[self._trace_idx]
            self._trace_segments = []
            for i in range(len(pts) - 1):
                d = pts[i + 1] - pts[i]
                L = float(np.linalg.norm(d))
                if L < 1e-6 * E:
                    continue
                T = np.eye(4)
                T[:3, :3] = _rot_y_to(d / L)
                T[:3, 3] = pts[i]
                T[:3, :3] = T[:3, :3] @ np.diag([1.0, L, 1.0])
                name = f"trace/s{i:03d}"
                ov_root[name + "/geom"].set_object(mg.Cylinder(1.0, r), mat("trace"))
                ov_root[name + "/geom"].set_transform(tf.translation_matrix([0, 0.5, 0]))
                ov_root[name].set_transform(T)
                self._trace_segments.append((name, float(self.tf[self._trace_idx[i + 1]])))
            if self._trace_segments:
                overlays.append("trace")
        if ov.p_ref is not None:
            pw = to_world(ov.p_ref)
            ov_root["p_ref/path"].set_object(
                mg.Line(mg.PointsGeometry(pw[:: max(1, len(pw) // 2000)].T.astype(np.float32)),
                        mg.LineBasicMaterial(color=COLORS["p_ref"])))
            ov_root["p_ref/marker"].set_object(mg.Sphere(0.02 * E), mat("p_ref", 0.6))
            overlays.append("p_ref")
        for f in ov.faults:
            base = f"faults/j{f.joint}"
            ov_root[base + "/onset"].set_object(mg.Sphere(0.045 * E), mat("fault_onset", 0.9))
            ov_root[base + "/detected"].set_object(mg.Sphere(0.08 * E),
                                                   mat("fault_detected", 0.35))
        if ov.faults:
            overlays.append("faults")

        self._camera(vis)
        info = SceneInfo(robot=self.robot.name, t0=float(self.tf[0]), t1=float(self.tf[-1]),
                         speed=self.speed, fps=self.fps, n_frames=int(self.tf.size),
                         duration_s=float((self.tf[-1] - self.tf[0]) / self.speed),
                         overlays=overlays, center=[float(v) for v in self.center],
                         extent=self.extent)
        for f in ov.faults:
            jn = self.robot.joint_names[f.joint]
            if f.onset is not None:
                info.events.append({"t": f.onset, "kind": "fault_onset",
                                    "text": f"{f.label} ({jn}) starts"})
            if f.detected is not None:
                early = f.onset is not None and f.detected < f.onset
                info.events.append({"t": f.detected, "kind": "fault_detected",
                                    "text": f"{f.label} ({jn}) detected"
                                    + (" before its onset (false alarm)" if early else "")})
        info.events.sort(key=lambda e: e["t"])
        self.info = info
        return info

    def _ghost_useful(self) -> bool:
        """The ghost is drawn only where it shows something: when the joints leave their
        reference by more than GHOST_MIN_ERROR somewhere in the run (otherwise it would just
        tint the robot)."""
        e = np.abs(self.ov.q_ref[: len(self.t)] - self.q)
        return bool(np.nanmax(e) > GHOST_MIN_ERROR)

    def _draw_ghost(self, vis):
        """A translucent copy of the robot's visuals (meshes re-read with a plain material,
        since Collada files keep their own colours otherwise). Returns (geometry model,
        geometry data, node names, pinocchio data)."""
        from pathlib import Path

        import pinocchio as pin

        from .._optional import require
        mg = require("meshcat.geometry", "viz", "hydrobs.viz")
        vm = self.robot.visual_model
        vd = pin.GeometryData(vm)
        material = mg.MeshLambertMaterial(color=COLORS["ghost"], opacity=0.25, transparent=True)
        readers = {".dae": mg.DaeMeshGeometry, ".stl": mg.StlMeshGeometry,
                   ".obj": mg.ObjMeshGeometry}
        names = []
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, interp_rows(self.t, self.ov.q_ref, self.tf[:1])[0])
        pin.updateGeometryPlacements(self.model, data, vm, vd)
        for i, g in enumerate(vm.geometryObjects):
            name = f"ghost/{g.name}"
            geom = None
            ext = Path(g.meshPath).suffix.lower() if g.meshPath else ""
            if ext in readers and Path(g.meshPath).is_file():
                geom = readers[ext].from_file(g.meshPath)
            else:
                try:
                    geom = self.viz.loadPrimitive(g)
                except Exception:
                    geom = None
            if geom is None:
                continue
            vis[name].set_object(geom, material)
            vis[name].set_transform(vd.oMg[i].homogeneous @ np.diag(
                list(np.asarray(g.meshScale, dtype=float)) + [1.0]))
            names.append((i, name))
        return vm, vd, names, data

    def _trace_points(self) -> np.ndarray:
        n = len(self.tf)
        m = min(n, MAX_TRACE_SEGMENTS + 1)
        return np.unique(np.round(np.linspace(0, n - 1, m)).astype(int))

    def _camera(self, vis) -> None:
        from .._optional import require
        tf = require("meshcat.transformations", "viz", "hydrobs.viz")
        E = self.extent
        # meshcat's orbit controls always look at the world origin: move the scene so that
        # its centre is there, instead of moving the camera target
        vis.set_transform(tf.translation_matrix(-np.asarray(self.center)))
        vis["/Cameras/default"].set_transform(np.eye(4))
        # camera offset in world coordinates: in front of the x-z plane (at -y), a little to
        # the right and above, so that the plane is seen almost face-on
        d = 1.05 * E
        off = np.array([0.12 * d, -d, 0.08 * d])
        # the camera node is y-up (three.js): world (x, y, z) -> (x, z, -y)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(off[0]), float(off[2]), float(-off[1])])
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [0.97, 0.97, 0.98])
        vis["/Background"].set_property("bottom_color", [0.80, 0.83, 0.87])

    # ------------------------------------------------------------------ animation
    def animation(self, times: Sequence[float] | None = None) -> "PackedAnimation":
        """The animation over the frame times (default: the whole run), or over the given
        run ``times`` (one frame each, for a still view)."""
        import pinocchio as pin

        if times is None:
            tf_, qf, p_task, p_joint = self.tf, self.qf, self.p_task, self.p_joint
        else:
            tf_ = np.clip(np.asarray(times, dtype=float).reshape(-1), self.t[0], self.t[-1])
            qf = interp_rows(self.t, self.q, tf_)
            p_task = np.zeros((tf_.size, 3))
            p_joint = np.zeros((tf_.size, self.model.njoints, 3))
            for k, qk in enumerate(qf):
                pin.framesForwardKinematics(self.model, self.data, qk)
                p_task[k] = self.data.oMf[self.task_id].translation
                for j in range(self.model.njoints):
                    p_joint[k, j] = self.data.oMi[j].translation
        K = tf_.size
        frames = np.arange(K, dtype=float)
        anim = PackedAnimation(self.fps)
        vis = self.viz.viewer
        ov = self.ov
        E = self.extent

        def path(node) -> str:
            return vis[node].path.lower()

        def robot_frames(vm, vd, data, names, qs):
            pos = np.zeros((len(names), K, 3))
            rot = np.zeros((len(names), K, 3, 3))
            for k, qk in enumerate(qs):
                pin.forwardKinematics(self.model, data, qk)
                pin.updateGeometryPlacements(self.model, data, vm, vd)
                for a, (i, _) in enumerate(names):
                    M = vd.oMg[i]
                    pos[a, k] = M.translation
                    rot[a, k] = M.rotation
            for a, (_, nm) in enumerate(names):
                anim.transforms(path(nm), frames, pos[a], rot[a])

        vm = self.viz.visual_model
        robot_frames(vm, self.viz.visual_data, self.viz.data,
                     [(i, self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL))
                      for i, g in enumerate(vm.geometryObjects)], qf)
        if self.ghost is not None:
            gvm, gvd, gnames, gdata = self.ghost
            robot_frames(gvm, gvd, gdata, gnames, interp_rows(self.t, ov.q_ref, tf_))

        if "band" in self.info.overlays:
            band = np.interp(tf_, self.t, ov.band[: len(self.t)])
            sc = np.ones((K, 3))
            sc[:, 2] = np.maximum(2.0 * band, 1e-4)
            anim.track(path("overlays/band"), "scale", "vector3", frames, sc)

        forces = {}
        for key in ("force_true", "force_est"):
            if key in self.info.overlays:
                forces[key] = to_world(interp_rows(self.t, getattr(ov, key)[: len(self.t)], tf_))
        if forces:
            fmax = max(float(np.max(np.linalg.norm(F, axis=1))) for F in forces.values())
            scale = ov.force_scale or (0.3 * E / fmax if fmax > 0 else 0.0)
            head = ARROW_HEAD * E
            for key, F in forces.items():
                mag = np.linalg.norm(F, axis=1)
                L = mag * scale
                show = L > 1e-3 * E
                R = np.array([_rot_y_to(Fk / m) if m > 0 else np.eye(3)
                              for Fk, m in zip(F, mag)])
                Ls = np.where(show, np.maximum(L - head, 1e-4), 1e-4)
                sc = np.ones((K, 3))
                sc[:, 1] = Ls
                for part in ("shaft", "head"):
                    anim.booleans(path(f"overlays/{key}/{part}"), "visible", frames, show)
                anim.transforms(path(f"overlays/{key}/shaft"), frames, p_task, R)
                anim.track(path(f"overlays/{key}/shaft"), "scale", "vector3", frames, sc)
                anim.transforms(path(f"overlays/{key}/head"), frames,
                                p_task + R[:, :, 1] * Ls[:, None], R)

        if "trace" in self.info.overlays:
            for name, t_on in self._trace_segments:
                anim.booleans(path("overlays/" + name), "visible", frames, tf_ >= t_on - 1e-12)

        if "p_ref" in self.info.overlays:
            pr = to_world(interp_rows(self.t, ov.p_ref[: len(self.t)], tf_))
            anim.track(path("overlays/p_ref/marker"), "position", "vector3", frames, pr)

        for f in ov.faults:
            pj = p_joint[:, f.joint + 1]          # Pinocchio joint 0 is the universe
            for part, t_on in (("onset", f.onset), ("detected", f.detected)):
                node = path(f"overlays/faults/j{f.joint}/{part}")
                on = np.zeros(K, dtype=bool) if t_on is None else tf_ >= t_on
                anim.track(node, "position", "vector3", frames, pj)
                anim.booleans(node, "visible", frames, on)
        return anim

    def still(self, vis, t: float) -> None:
        """Show the run frozen at run time ``t``: an animation of two equal frames (three.js
        skips clips of zero duration), playing, so that the mixer keeps applying it over the
        static transforms a browser receives after the animation when it connects."""
        anim = self.animation([t, t])
        anim.fps = 1.0 / 3600.0       # the two equal frames an hour apart: held, not replayed
        vis.set_animation(anim, play=True)


class PackedAnimation:
    """A meshcat animation (what ``meshcat.animation.Animation.lower`` sends: one three.js
    AnimationClip per node) whose keyframe times and values travel as Float32Arrays (msgpack
    extension 0x17, as meshcat packs geometry) in three.js's flat track form
    ``{"name", "type", "times", "values"}`` instead of one ``{"time", "value"}`` map per key:
    about 5x smaller and 10x faster to pack. Boolean tracks keep plain lists, and only the
    keys where the value changes (three.js holds boolean keys)."""

    def __init__(self, fps: float) -> None:
        self.fps = float(fps)
        self.clips: dict[str, dict[str, tuple[str, np.ndarray, object]]] = {}

    def track(self, path: str, prop: str, jstype: str, frames, values) -> None:
        """Keyframes of one property: ``frames`` (K,) frame numbers, ``values`` (K, d)."""
        self.clips.setdefault(path, {})[prop] = (jstype, np.asarray(frames, dtype=float),
                                                 np.asarray(values, dtype=float))

    def transforms(self, path: str, frames, position, rotation) -> None:
        """Position (K, 3) and rotation matrices (K, 3, 3) of a node."""
        import pinocchio as pin
        quat = np.array([pin.Quaternion(np.asarray(R)).coeffs() for R in rotation])  # x y z w
        self.track(path, "position", "vector3", frames, position)
        self.track(path, "quaternion", "quaternion", frames, quat)

    def booleans(self, path: str, prop: str, frames, values) -> None:
        frames = np.asarray(frames, dtype=float)
        v = np.asarray(values, dtype=bool)
        keep = np.ones(v.size, dtype=bool)
        keep[1:] = v[1:] != v[:-1]
        self.clips.setdefault(path, {})[prop] = ("boolean", frames[keep], v[keep])

    def keys(self, path_suffix: str, prop: str) -> tuple[np.ndarray, np.ndarray]:
        """(frames, values) of a track, for inspection and tests."""
        for p, props in self.clips.items():
            if p.endswith(path_suffix) and prop in props:
                return props[prop][1], props[prop][2]
        raise KeyError(f"no {prop!r} track on a node ending in {path_suffix!r}")

    def lower(self) -> list[dict]:
        import umsgpack

        def f32(a) -> "umsgpack.Ext":
            return umsgpack.Ext(0x17, np.ascontiguousarray(a, dtype="<f4").tobytes())

        out = []
        for p, props in self.clips.items():
            tracks = []
            for prop, (jstype, frames, values) in props.items():
                if jstype == "boolean":
                    vals = [bool(v) for v in values]
                    tracks.append({"name": "." + prop, "type": "boolean",
                                   "times": [float(f) for f in frames], "values": vals})
                else:
                    tracks.append({"name": "." + prop, "type": jstype, "times": f32(frames),
                                   "values": f32(values.reshape(-1))})
            out.append({"path": p, "clip": {"fps": self.fps, "name": "default",
                                            "tracks": tracks}})
        return out
