"""Rigid-body layer: :func:`load_robot` and :class:`Manipulator`, all through Pinocchio.

The joint-space dynamics of every robot in hydrobs is

    M(q) q_ddot + C(q, q_dot) q_dot + G(q) = tau + J^T(q) f_ext                       (2.1, 5.4)

with M the joint-space inertia matrix (Pinocchio's CRBA), C the Coriolis matrix (Pinocchio's
``computeCoriolisMatrix``, the Christoffel-symbol factorisation, so dM/dt - 2C is skew-symmetric),
G the generalized gravity, nle = C q_dot + G, and forward dynamics by the articulated-body
algorithm (ABA). ``f_ext`` is an external force *acting on the robot* at its task point, in task
coordinates; it enters as ``J^T f_ext`` with J the task Jacobian. (The thesis writes a load that
the robot carries, ``+J^T F_d`` on the left of eq. 5.4: that is ``f_ext = -F_d`` here.)

Task coordinates (thesis plane: x forward, y up = world z; counter-clockwise = about world -y):

========================  =====================================================================
robot                     task_pose(q)
========================  =====================================================================
``hyq_leg``               foot position (x, y) [m], hip HFE axis at the origin (chapters 3-4)
``mini_excavator``        bucket tip r = (x, y, phi) of eq. 5.1 [m, m, rad], boom pin at origin
other robots / URDFs      position (x, y, z) [m] of the task frame, world frame
========================  =====================================================================

Symbols: q ``q``, q_dot ``v``, q_ddot ``a`` / ``qdd``, tau ``tau``, M ``M``, C ``C``, G ``G``,
J ``task_jacobian``, J_dot q_dot ``task_jacobian_dot_v``.

Each :class:`Manipulator` owns its ``pin.Data``; ``copy()`` gives one with a fresh model copy and
fresh data (for a second simulation thread or a nominal/true model pair). Public methods check
their arguments (:class:`~hydrobs.errors.ShapeError`, :class:`~hydrobs.errors.NonFiniteError`)
and then make one Pinocchio call; hot paths may call Pinocchio directly on ``robot.model`` and
``robot.data`` to skip the checks. Every returned array is a copy (Pinocchio reuses its buffers).

URDFs are checked before Pinocchio builds the model (:mod:`hydrobs._urdf_checks`): Pinocchio
accepts negative or NaN masses, zero joint axes and ``<mimic>`` joints (as independent joints)
silently; a URDF that urdfdom rejects is reported with urdfdom's own message (which it prints
only on stderr). ``load_robot(..., mimic=...)`` chooses what a mimic joint does.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import os
import sys
import sysconfig
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from ._urdf_checks import build_pinocchio_model, check_urdf
from ._validation import as_vector
from .errors import ModelError, ParameterError

__all__ = ["load_robot", "Manipulator", "available_robots", "example_robot_data_share",
           "robots_dir"]

_ERD = "example-robot-data"

# Robots of this repository: name -> (file under robots/urdf/, task frame, task kind)
_LOCAL_ROBOTS: dict[str, tuple[str, str, str]] = {
    "hyq_leg": ("hyq_leg/hyq_leg.urdf", "foot", "planar_point"),
    "mini_excavator": ("mini_excavator/mini_excavator.urdf", "bucket_tip", "planar_pose"),
}

# Fixed-base robots of example-robot-data 6: name -> (file under .../robots/, task frame).
# Loaded with a fixed base (no free flyer). Each one passes the URDF checks (tested).
_ERD_ROBOTS: dict[str, tuple[str, str | None]] = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "kinova": ("kinova_description/robots/kinova.urdf", None),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", None),
    "z1": ("z1_description/urdf/z1.urdf", None),
    "so100": ("so_arm_description/urdf/so100.urdf", None),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", None),
}

# Name-table robots whose <mimic> joints are loaded as independent joints (``mimic=
# "independent"``): panda's second finger joint mimics the first; both are joints (nv = 9).
_MIMIC_INDEPENDENT = frozenset({"panda"})

_TASK_KINDS = ("planar_point", "planar_pose", "point")


def _vector(name: str, x, n: int) -> np.ndarray:
    """``as_vector`` with a fast path for the common case (a finite float64 array of the right
    shape, passed through without a copy); anything else goes through ``as_vector``, which
    raises the named ShapeError / NonFiniteError. (``np.isfinite`` never emits floating-point
    warnings, so this is safe under ``numpy.errstate(all="raise")``.)"""
    if type(x) is np.ndarray and x.shape == (n,) and x.dtype == np.float64 \
            and np.isfinite(x).all():
        return x
    return as_vector(name, x, n)


# --------------------------------------------------------------------------- locating data
def robots_dir() -> Path:
    """Directory holding this project's robots (``<name>/<name>.urdf``).

    The installed wheel carries them as ``hydrobs/_robots/urdf``; a source checkout has them at
    ``<repository root>/robots/urdf``. The package copy is looked up first.
    """
    here = Path(__file__).resolve().parent
    for cand in (here / "_robots" / "urdf", here.parents[1] / "robots" / "urdf"):
        if cand.is_dir():
            return cand
    raise ModelError("hydrobs robot data not found: neither the package directory "
                     f"{here / '_robots' / 'urdf'} nor the repository's robots/urdf exists; "
                     "reinstall hydrobs (the wheel includes robots/urdf)")


@functools.lru_cache(maxsize=1)
def example_robot_data_share() -> Path | None:
    """The ``share`` directory of the installed example-robot-data (the Pinocchio package dir).

    example-robot-data 6 ships data only, under ``<site-packages>/cmeel.prefix/share/
    example-robot-data/robots``; mesh URIs read ``package://example-robot-data/robots/...``, so
    the directory to give Pinocchio is ``<site-packages>/cmeel.prefix/share``. Found at run time
    from the installed distribution, then from ``sys.path``; None if it is not installed.
    """
    cands: list[Path] = []
    try:
        dist = importlib.metadata.distribution(_ERD)
        cands.append(Path(str(dist.locate_file("cmeel.prefix/share"))))
    except importlib.metadata.PackageNotFoundError:
        pass
    for key in ("purelib", "platlib"):
        p = sysconfig.get_paths().get(key)
        if p:
            cands.append(Path(p) / "cmeel.prefix" / "share")
    cands.extend(Path(p) / "cmeel.prefix" / "share" for p in sys.path if p)
    for c in cands:
        if (c / _ERD / "robots").is_dir():
            return c
    return None


def available_robots() -> list[str]:
    """Names :func:`load_robot` understands (the example-robot-data ones only if installed)."""
    names = list(_LOCAL_ROBOTS)
    if example_robot_data_share() is not None:
        names += list(_ERD_ROBOTS)
    return names


def _resolve(name_or_path: str | os.PathLike) -> tuple[Path, str, str | None, str]:
    """Return (urdf path, name, task frame, task kind)."""
    key = str(name_or_path)
    if key in _LOCAL_ROBOTS:
        rel, frame, kind = _LOCAL_ROBOTS[key]
        return robots_dir() / rel, key, frame, kind
    if key in _ERD_ROBOTS:
        share = example_robot_data_share()
        if share is None:
            raise ModelError(f"robot {key!r} comes from example-robot-data, which is not "
                             "installed; pip install example-robot-data")
        rel, frame = _ERD_ROBOTS[key]
        return share / _ERD / "robots" / rel, key, frame, "point"
    p = Path(key).expanduser()
    if p.suffix.lower() == ".urdf" or p.exists() or os.sep in key:
        return p, p.stem, None, "point"
    raise ModelError(f"unknown robot {key!r}: give a URDF path or one of "
                     f"{available_robots()}")


# --------------------------------------------------------------------------- loading
def load_robot(name_or_path: str | os.PathLike, *, package_dirs: Sequence[str | os.PathLike]
               | None = None, task_frame: str | None = None,
               mimic: str | None = None) -> "Manipulator":
    """Load a robot by name (see :func:`available_robots`) or URDF path as a :class:`Manipulator`.

    Parameters
    ----------
    name_or_path : "hyq_leg", "mini_excavator", "ur5", "panda", ... or a path to a .urdf file.
    package_dirs : extra directories in which ``package://`` mesh URIs are resolved (the
        example-robot-data share directory is always added).
    task_frame : frame whose position is the task for generic robots (default: the robot's
        end-effector frame from the name table, or the last frame of the kinematic tree).
        The two thesis robots have fixed task frames ("foot", "bucket_tip").
    mimic : {"refuse", "independent"} or None
        What a URDF ``<mimic>`` joint does: "refuse" (a :class:`ModelError` naming the joint)
        or "independent" (loaded as an independent joint, the coupling dropped: Pinocchio's
        ABA does not support mimic joints). None: "independent" for the name-table robots
        that have mimic joints ("panda"), "refuse" otherwise.

    Raises
    ------
    ModelError : unknown name, missing file, or a physically invalid URDF (see
        :mod:`hydrobs._urdf_checks`).
    """
    path, name, frame, kind = _resolve(name_or_path)
    if task_frame is not None:
        if kind != "point":
            raise ModelError(f"robot {name!r} has the thesis task frame {frame!r}; task_frame "
                             "can only be chosen for generic robots")
        frame = task_frame
    if mimic is None:
        mimic = "independent" if name in _MIMIC_INDEPENDENT and str(name_or_path) == name \
            else "refuse"
    return Manipulator(path, name=name, task_frame=frame, task_kind=kind,
                       package_dirs=package_dirs, mimic=mimic)


class Manipulator:
    """A fixed-base robot with its Pinocchio model and its own Pinocchio data.

    Attributes
    ----------
    name : str
    urdf_path : pathlib.Path
    model : pinocchio.Model (treat as constant; ``copy()`` duplicates it)
    data : pinocchio.Data (scratch space of this instance)
    nq, nv : int, configuration and velocity dimensions
    joint_names : list[str], moving joints in model order
    q_min, q_max : (nq,) joint position limits [rad or m] from the URDF
    v_max : (nv,) velocity limits [rad/s or m/s]; tau_max : (nv,) effort limits [N m or N]
    task_frame : str | None ; task_dim : int ; package_dirs : list[str]
    """

    def __init__(self, urdf_path: str | os.PathLike, *, name: str | None = None,
                 task_frame: str | None = None, task_kind: str = "point",
                 package_dirs: Sequence[str | os.PathLike] | None = None,
                 _model: pin.Model | None = None, mimic: str = "refuse") -> None:
        self.urdf_path = Path(urdf_path)
        self.name = name if name is not None else self.urdf_path.stem
        if task_kind not in _TASK_KINDS:
            raise ModelError(f"task_kind = {task_kind!r} is not one of {_TASK_KINDS}")
        dirs = [str(Path(d)) for d in (package_dirs or ())]
        share = example_robot_data_share()
        if share is not None and str(share) not in dirs:
            dirs.append(str(share))
        self.package_dirs = dirs
        if _model is None:
            check_urdf(self.urdf_path, mimic=mimic)
            _model = build_pinocchio_model(self.urdf_path)   # ModelError with urdfdom's cause
        else:
            _model = pin.Model(_model)
        self.model = _model
        self.data = self.model.createData()
        self.nq, self.nv = int(self.model.nq), int(self.model.nv)
        if self.nv == 0:
            raise ModelError(f"{str(self.urdf_path)!r} has no moving joint")
        self.joint_names = [str(n) for n in list(self.model.names)[1:]]
        self.q_min = self._frozen(self.model.lowerPositionLimit)
        self.q_max = self._frozen(self.model.upperPositionLimit)
        self.v_max = self._frozen(self.model.velocityLimit)
        self.tau_max = self._frozen(self.model.effortLimit)
        self._a0 = np.zeros(self.nv)
        self._task_kind = task_kind
        if task_frame is None:
            task_frame = self._default_task_frame()
        if not self.model.existFrame(task_frame):
            frames = [f.name for f in self.model.frames]
            raise ModelError(f"task frame {task_frame!r} is not a frame of {self.name!r}; "
                             f"frames: {frames}")
        self.task_frame = task_frame
        self._task_id = self.model.getFrameId(task_frame)
        if task_kind == "planar_point":
            self.task_dim = 2
            self._rows = np.array([0, 2])
        elif task_kind == "planar_pose":
            self.task_dim = 3
            self._rows = np.array([0, 2])
            self._init_planar_angle()
        else:
            self.task_dim = 3
            self._rows = np.array([0, 1, 2])

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _frozen(a) -> np.ndarray:
        out = np.array(a, dtype=float)
        out.setflags(write=False)
        return out

    def _default_task_frame(self) -> str:
        # the last frame attached to the deepest joint (URDF leaf), e.g. an end-effector link
        best = max(range(len(self.model.frames)),
                   key=lambda i: (self.model.frames[i].parentJoint, i))
        return self.model.frames[best].name

    def _init_planar_angle(self) -> None:
        """phi = phi_0 + s^T q for a planar chain whose joints all turn about world +-y."""
        if self.nq != self.nv:
            raise ModelError(f"{self.name!r}: planar task pose needs nq == nv")
        q0 = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q0)
        J = pin.computeFrameJacobian(self.model, self.data, q0, self._task_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        w = J[3:, :]
        s = -w[1, :]  # counter-clockwise in the thesis plane = about world -y
        if not (np.allclose(w[0], 0.0) and np.allclose(w[2], 0.0)
                and np.allclose(np.abs(s), 1.0)):
            raise ModelError(f"{self.name!r}: every joint must be revolute about world +-y for "
                             "a planar task pose")
        R = self.data.oMf[self._task_id].rotation
        self._phi_sign = s
        self._phi0 = math.atan2(R[2, 0], R[0, 0]) - float(s @ q0)

    def _q(self, q) -> np.ndarray:
        return _vector("q", q, self.nq)

    def _v(self, v, name: str = "v") -> np.ndarray:
        return _vector(name, v, self.nv)

    def _frame_id(self, frame) -> int:
        if isinstance(frame, (int, np.integer)):
            if not 0 <= int(frame) < len(self.model.frames):
                raise ModelError(f"frame index {frame} out of range [0, "
                                 f"{len(self.model.frames) - 1}] for {self.name!r}")
            return int(frame)
        if not self.model.existFrame(str(frame)):
            raise ModelError(f"frame {frame!r} is not a frame of {self.name!r}; frames: "
                             f"{[f.name for f in self.model.frames]}")
        return self.model.getFrameId(str(frame))

    # ------------------------------------------------------------------ dynamics
    def M(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q), (nv, nv), symmetric (CRBA)."""
        return pin.crba(self.model, self.data, self._q(q)).copy()

    def C(self, q, v) -> np.ndarray:
        """Coriolis matrix C(q, v), (nv, nv), with C v the Coriolis/centrifugal torque and
        dM/dt - 2C skew-symmetric."""
        return pin.computeCoriolisMatrix(self.model, self.data, self._q(q), self._v(v)).copy()

    def G(self, q) -> np.ndarray:
        """Generalized gravity G(q), (nv,) [N m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._q(q)).copy()

    def nle(self, q, v) -> np.ndarray:
        """Non-linear effects C(q, v) v + G(q), (nv,)."""
        return pin.nonLinearEffects(self.model, self.data, self._q(q), self._v(v)).copy()

    def rnea(self, q, v, a) -> np.ndarray:
        """Inverse dynamics tau = M a + C v + G (RNEA), (nv,)."""
        return pin.rnea(self.model, self.data, self._q(q), self._v(v),
                        self._v(a, "a")).copy()

    def forward_dynamics(self, q, v, tau, f_ext=None) -> np.ndarray:
        """Joint acceleration q_ddot = M^-1 (tau + J^T f_ext - C v - G) by ABA, (nv,).

        ``f_ext`` (task_dim,): external force acting on the robot at the task point, in task
        coordinates (leg [Fx, Fy] N; excavator [Fx, Fy, Mz] N, N, N m, Mz counter-clockwise;
        generic [Fx, Fy, Fz] N in the world frame).
        """
        q = self._q(q)
        tau = self._v(tau, "tau")
        if f_ext is not None:
            f = as_vector("f_ext", f_ext, self.task_dim)
            tau = tau + self.task_jacobian(q).T @ f
        return pin.aba(self.model, self.data, q, self._v(v), tau).copy()

    # ------------------------------------------------------------------ kinematics
    def frame_position(self, q, frame) -> np.ndarray:
        """World position (3,) [m] of ``frame`` (name or index)."""
        fid = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self._q(q))
        return pin.updateFramePlacement(self.model, self.data, fid).translation.copy()

    def frame_jacobian(self, q, frame) -> np.ndarray:
        """Frame Jacobian (6, nv), LOCAL_WORLD_ALIGNED: rows (v_x, v_y, v_z, w_x, w_y, w_z)."""
        fid = self._frame_id(frame)
        return pin.computeFrameJacobian(self.model, self.data, self._q(q), fid,
                                        pin.LOCAL_WORLD_ALIGNED).copy()

    def task_pose(self, q) -> np.ndarray:
        """Task coordinates (task_dim,): see the module docstring."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, q)
        p = pin.updateFramePlacement(self.model, self.data, self._task_id).translation
        if self._task_kind == "planar_pose":
            return np.array([p[0], p[2], self._phi0 + float(self._phi_sign @ q)])
        return p[self._rows].copy()

    def task_jacobian(self, q) -> np.ndarray:
        """Task Jacobian J = d task_pose / dq, (task_dim, nv)."""
        J = pin.computeFrameJacobian(self.model, self.data, self._q(q), self._task_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        if self._task_kind == "planar_pose":
            return np.vstack((J[self._rows], -J[4:5]))
        return J[self._rows].copy()

    def task_jacobian_dot_v(self, q, v) -> np.ndarray:
        """J_dot(q, v) v, (task_dim,): the task acceleration at zero joint acceleration."""
        q = self._q(q)
        v = self._v(v)
        pin.forwardKinematics(self.model, self.data, q, v, self._a0)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self._task_id,
                                                pin.LOCAL_WORLD_ALIGNED)
        lin = acc.linear
        if self._task_kind == "planar_pose":
            return np.array([lin[0], lin[2], -acc.angular[1]])
        return lin[self._rows].copy()

    def inverse_kinematics(self, p, q0, *, tol: float = 1e-13, max_iter: int = 50) -> np.ndarray:
        """Joint angles q with ``task_pose(q) = p``, by Newton iterations
        ``q <- q + J(q)^-1 (p - task_pose(q))`` from ``q0`` (which picks the branch, e.g. the
        knee-positive one of a leg), until the largest residual is <= ``tol`` (task units: m,
        and rad for an orientation row). Needs a square task Jacobian (task_dim = nv).
        Raises :class:`ParameterError` if ``p`` is not reached in ``max_iter`` iterations (out of
        reach, or a singular start)."""
        if self.task_dim != self.nv:
            raise ParameterError(f"inverse_kinematics needs as many task coordinates as joints; "
                                 f"{self.name!r} has task_dim = {self.task_dim}, nv = {self.nv}")
        p = _vector("p", p, self.task_dim)
        q = self._q(q0).copy()
        for _ in range(int(max_iter)):
            dp = p - self.task_pose(q)
            if float(np.max(np.abs(dp))) <= tol:
                return q
            q = q + np.linalg.solve(self.task_jacobian(q), dp)
        raise ParameterError(f"inverse_kinematics: task point {p.tolist()} not reached from "
                             f"q0 = {np.asarray(q0, dtype=float).tolist()} in {max_iter} Newton "
                             f"iterations (residual {np.max(np.abs(p - self.task_pose(q))):.3g});"
                             " it may be out of the robot's reach: check p, or start nearer")

    # ------------------------------------------------------------------ utilities
    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits (infinite limits: +-pi)."""
        if not isinstance(rng, np.random.Generator):
            raise ParameterError("rng must be a numpy.random.Generator, e.g. "
                             "numpy.random.default_rng(0)")
        if self.nq == self.nv:
            lo = np.where(np.isfinite(self.q_min) & (np.abs(self.q_min) < 1e10),
                          self.q_min, -np.pi)
            hi = np.where(np.isfinite(self.q_max) & (np.abs(self.q_max) < 1e10),
                          self.q_max, np.pi)
            return rng.uniform(lo, hi)
        return pin.integrate(self.model, pin.neutral(self.model),
                             rng.uniform(-np.pi, np.pi, self.nv))

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration (q = 0 for revolute joints)."""
        return pin.neutral(self.model)

    def copy(self) -> "Manipulator":
        """A Manipulator with a copy of the model and fresh data (no shared mutable state)."""
        kind = self._task_kind
        return Manipulator(self.urdf_path, name=self.name, task_frame=self.task_frame,
                           task_kind=kind, package_dirs=self.package_dirs, _model=self.model)

    def visual_model(self) -> pin.GeometryModel:
        """Pinocchio visual GeometryModel, meshes resolved through ``package_dirs``."""
        return self._geometry(pin.GeometryType.VISUAL)

    def collision_model(self) -> pin.GeometryModel:
        """Pinocchio collision GeometryModel, meshes resolved through ``package_dirs``."""
        return self._geometry(pin.GeometryType.COLLISION)

    def _geometry(self, kind) -> pin.GeometryModel:
        try:
            return pin.buildGeomFromUrdf(self.model, str(self.urdf_path), kind,
                                         package_dirs=self.package_dirs)
        except Exception as exc:
            raise ModelError(f"cannot build the {kind} geometry of {self.name!r} from "
                             f"{str(self.urdf_path)!r} (package dirs {self.package_dirs}): "
                             f"{exc}") from exc

    def __repr__(self) -> str:
        return (f"Manipulator({self.name!r}, nq={self.nq}, nv={self.nv}, "
                f"task_frame={self.task_frame!r}, task_dim={self.task_dim})")
