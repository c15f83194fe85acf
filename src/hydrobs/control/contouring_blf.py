"""Proposed ESO-based contouring controller with a barrier Lyapunov function (eqs. 5.15-5.33).

Normal (contouring) channel, ``eps_n_ddot = u_3n + d_n`` (5.17), prescribed bound
``|eps_n(t)| < k_n(t)`` (5.18) with ``k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf``:

    u_3n     = alpha_dot - w eps_n / (k_n^2 - eps_n^2) + k_2 z              (5.19)
    z        = alpha - eps_n_dot
    alpha    = -(k_1 + lambda_n(t)) eps_n                                    (5.22)
    lambda_n = sqrt( (k_n_dot / k_n)^2 + beta )

``alpha_dot = -lambda_n_dot eps_n - (k_1 + lambda_n) eps_n_dot`` with ``lambda_n_dot =
(k_n_dot/k_n) d/dt(k_n_dot/k_n) / lambda_n``, ``d/dt(k_n_dot/k_n) = (k_n_ddot k_n -
k_n_dot^2)/k_n^2`` (analytic; ``eps_n_dot`` from the ESO velocities).

Barrier weight ``w`` [m^2/s^2]: the term ``eps_n/(k_n^2 - eps_n^2)`` has units 1/m, it is added to
an acceleration; the thesis writes no weight, i.e. ``w = 1 m^2/s^2`` in SI (default). Guard
(:class:`BarrierTerm`): ``"none"`` evaluates (5.19) literally (outside the bound the term changes
sign and pushes the error outward, as the continuous-time proof never needs to consider);
``"clip"`` evaluates the term at ``clip(eps_n, -rho k_n, rho k_n)``, so it stays finite, its
incremental gain is capped at ``w (1 + rho^2) / (k_n^2 (1 - rho^2)^2)`` and it always points
inward. ``"clip"`` is a named variant, not the thesis's law.

Tangential and orientation channels (5.32-5.33): ``u_3i = -k_di eps_i_dot - k_pi eps_i``,
``i = t, phi``.

Cylinder forces from ``u3`` by the decoupled law (5.15) of :mod:`hydrobs.control.task_frame`,
with ``v_hat`` and ``tau_f_hat = -M(q) x3_hat`` from the ESO of eqs. 5.10-5.12 (the core
:func:`hydrobs.estimation.eso.eso_step`, Euler at the controller period, known acceleration
``M^-1 (J_a^T u_sat - C(q, v_hat) v_hat - G(q))``; ``u_sat`` = the commanded force clipped at
the known limits of eq. 5.39, the force the plant will apply).

Order inside one controller period ``t_k``: estimates ``(v_hat_k, x3_hat_k)`` are the ESO state
predicted at the previous period (Euler step from ``t_{k-1}``); compute ``u_k``; then advance the
ESO with ``(q_k, u_sat_k)``.

Symbols
-------
==============  ====================  ============================================
thesis          code                  meaning [unit]
==============  ====================  ============================================
k_n(t)          ``PrescribedBound``   contouring bound [m]
k_1, k_2        ``k1``, ``k2``        backstepping gains [1/s]
beta (beta_1)   ``beta``              constant of lambda_n [1/s^2] (Table 5-3: 0.1)
lambda_n        ``lambda_n``          [1/s]
alpha, z        ``alpha``, ``z``      virtual control and its error [m/s]
k_pt, k_dt      ``k_pt``, ``k_dt``    tangential PD [1/s^2, 1/s]
k_pphi, k_dphi  ``k_pphi``, ``k_dphi``  orientation PD [1/s^2, 1/s]
omega_e         ``omega_e``           ESO bandwidth [rad/s] (Table 5-3: 200)
==============  ====================  ============================================
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Mapping, NamedTuple

import numpy as np

from .._validation import as_vector, check_positive, check_range
from ..errors import ParameterError
from ..estimation.filtered_difference import filtered_difference_step
from ..sim.interfaces import Controller
from .task_frame import TaskFrame, decoupled_input

#: Cylinder force limits of eq. 5.39 / Table 5-2 text [N]: boom, arm, bucket.
THESIS_FORCE_LIMITS = (50e3, 50e3, 40e3)


# ----------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class PrescribedBound:
    """``k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf`` (Table 5-3).

    Attributes
    ----------
    k_0 : float
        Bound at t = 0 [m] (0.2).
    k_inf : float
        Final bound [m] (0.005).
    rate : float
        Decay rate [1/s] (5).
    """

    k_0: float = 0.2
    k_inf: float = 0.005
    rate: float = 5.0

    def __post_init__(self) -> None:
        check_positive("k_inf", self.k_inf, "m")
        check_positive("k_0", self.k_0, "m")
        check_positive("rate", self.rate, "1/s")
        if self.k_0 < self.k_inf:
            raise ParameterError(f"k_0 = {self.k_0:g} m must be >= k_inf = {self.k_inf:g} m "
                                 "(the bound shrinks)")

    def value(self, t):
        """k_n(t) [m]."""
        return (self.k_0 - self.k_inf) * np.exp(-self.rate * np.asarray(t, float)) + self.k_inf

    def derivatives(self, t: float) -> tuple[float, float, float]:
        """(k_n, k_n_dot, k_n_ddot) at t."""
        e = (self.k_0 - self.k_inf) * math.exp(-self.rate * t)
        return e + self.k_inf, -self.rate * e, self.rate ** 2 * e


@dataclass(frozen=True)
class ContouringGains:
    """Gains of the decoupled contouring controllers (Table 5-3, same for DCC, ESO-DCC and the
    proposed controller).

    Attributes
    ----------
    k1, k2 : float
        Backstepping gains of the normal channel [1/s] (120, 150).
    k_pt, k_dt : float
        Tangential PD [1/s^2], [1/s] (5000, 500).
    k_pphi, k_dphi : float
        Orientation PD [1/s^2], [1/s] (15000, 2000).
    """

    k1: float = 120.0
    k2: float = 150.0
    k_pt: float = 5000.0
    k_dt: float = 500.0
    k_pphi: float = 15000.0
    k_dphi: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k_pt", "k_dt", "k_pphi", "k_dphi"):
            check_positive(name, getattr(self, name))


@dataclass(frozen=True)
class BarrierTerm:
    """How the barrier term ``w eps_n / (k_n^2 - eps_n^2)`` of (5.19) is evaluated.

    Attributes
    ----------
    weight : float
        ``w`` [m^2/s^2]; the thesis's law as printed in SI is ``w = 1``.
    guard : str
        ``"none"`` (literal 5.19) or ``"clip"`` (evaluate at ``eps_n`` clipped to
        ``+-rho k_n``).
    rho : float
        Clip ratio in (0, 1) for ``guard="clip"``.
    """

    weight: float = 1.0
    guard: str = "none"
    rho: float = 0.9

    def __post_init__(self) -> None:
        check_positive("weight", self.weight, "m^2/s^2")
        if self.guard not in ("none", "clip"):
            raise ParameterError(f"guard = {self.guard!r}; use 'none' (eq. 5.19 as printed) or "
                                 "'clip' (the term evaluated inside rho k_n)")
        check_range("rho", self.rho, 1e-6, 1.0 - 1e-9, hint="rho must lie in (0, 1)")

    def __call__(self, eps_n: float, k_n: float) -> float:
        e = eps_n
        if self.guard == "clip":
            lim = self.rho * k_n
            e = min(max(e, -lim), lim)
        den = k_n * k_n - e * e
        if den == 0.0:
            return math.copysign(math.inf, e) * self.weight
        return self.weight * e / den


# ----------------------------------------------------------------------------- pure laws
class BLFTerms(NamedTuple):
    """Terms of (5.19) at one sample."""

    u3n: float
    alpha: float
    alpha_dot: float
    z: float
    barrier: float
    lambda_n: float
    k_n: float


def blf_normal_law(t: float, eps_n: float, eps_n_dot: float, bound: PrescribedBound,
                   k1: float, k2: float, beta: float, barrier: BarrierTerm) -> BLFTerms:
    """The contouring law (5.19) at time ``t`` (pure function, see module docstring)."""
    k, kd, kdd = bound.derivatives(t)
    rho_k = kd / k
    rho_k_dot = (kdd * k - kd * kd) / (k * k)
    lam = math.sqrt(rho_k * rho_k + beta)
    lam_dot = rho_k * rho_k_dot / lam
    alpha = -(k1 + lam) * eps_n
    alpha_dot = -lam_dot * eps_n - (k1 + lam) * eps_n_dot
    z = alpha - eps_n_dot
    b = barrier(eps_n, k)
    return BLFTerms(alpha_dot - b + k2 * z, alpha, alpha_dot, z, b, lam, k)


def tangential_angular_pd(eps_i: float, eps_i_dot: float, k_p: float, k_d: float) -> float:
    """``u_3i = -k_di eps_i_dot - k_pi eps_i`` (5.33)."""
    return -k_d * eps_i_dot - k_p * eps_i


# ----------------------------------------------------------------------------- controllers
class TaskFrameContouringController(Controller):
    """Common frame of DCC, ESO-DCC and the proposed controller: eqs. 5.13-5.16 with 5.33.

    Subclasses give the normal-channel law :meth:`normal_law`.

    Parameters
    ----------
    robot : Manipulator
        Nominal rigid-body model (``hydrobs.load_robot("mini_excavator")``), task (x, y, phi).
    linkage : ExcavatorLinkage
        Cylinder geometry (J_a of eq. 5.6).
    reference : callable t -> ReferenceSample
        The trajectory generator (:class:`~hydrobs.control.surface_flattening.SurfaceFlatteningReference`).
    theta : float
        Slope of the target surface [rad] (the frame of eq. 5.14).
    gains : ContouringGains
    dt : float
        Controller period [s].
    velocity : {"eso", "difference"}
        Source of the joint velocities: the ESO (5.11) or a first-order filtered backward
        difference (DCC).
    compensate : bool
        Feed forward ``tau_f_hat`` of the ESO (False: DCC, no disturbance compensation).
    omega_e : float
        ESO bandwidth [rad/s] (Table 5-3: 200).
    velocity_filter : float
        Bandwidth [rad/s] of the filtered difference (``velocity="difference"``), or ``inf``
        for a plain backward difference.
    force_limits : (3,) [N]
        Saturation limits of eq. 5.39 the controller knows (for the ESO's input).
    bound : PrescribedBound
        The prescribed contouring bound k_n(t); logged (``k_n``, ``margin = k_n - |eps_n|``) for
        every controller so they can be compared against it; only the BLF law uses it.
    """

    name = "task-frame contouring"

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, dt: float = 1e-3, velocity: str = "eso", compensate: bool = True,
                 omega_e: float = 200.0, velocity_filter: float = 500.0,
                 force_limits=THESIS_FORCE_LIMITS, bound: PrescribedBound | None = None) -> None:
        self.robot = robot
        self.bound = bound if bound is not None else PrescribedBound()
        self.linkage = linkage
        self.reference = reference
        self.frame = TaskFrame(theta)
        self.gains = gains if gains is not None else ContouringGains()
        self.dt = check_positive("dt", dt, "s")
        if velocity not in ("eso", "difference"):
            raise ParameterError(f"velocity = {velocity!r}; use 'eso' or 'difference'")
        if compensate and velocity != "eso":
            raise ParameterError("compensate=True needs the ESO (velocity='eso'): the lumped "
                                 "disturbance estimate comes from the ESO")
        self.velocity = velocity
        self.compensate = bool(compensate)
        self.omega_e = check_positive("omega_e", omega_e, "rad/s")
        if velocity == "eso" and self.omega_e * self.dt >= 2.0:
            raise ParameterError(f"omega_e * dt = {self.omega_e * self.dt:g} >= 2: the Euler ESO "
                                 f"is unstable; use omega_e < {2.0 / self.dt:g} rad/s")
        self.velocity_filter = float(velocity_filter)
        if not self.velocity_filter > 0:
            raise ParameterError(f"velocity_filter = {velocity_filter!r} rad/s must be > 0 "
                                 "(inf for a plain backward difference)")
        self.force_limits = as_vector("force_limits", force_limits, 3)
        if np.any(self.force_limits <= 0):
            raise ParameterError(f"force_limits = {self.force_limits.tolist()} N must be > 0")
        self._eso = None
        self._q_hat = None
        self._q_prev = None
        self._v_f = None

    # -- hooks
    def normal_law(self, t: float, eps_n: float, eps_n_dot: float) -> tuple[float, dict]:
        raise NotImplementedError

    def check_start(self, t0: float, eps: np.ndarray) -> None:
        """Hook: validate the first error (the BLF controller checks the barrier)."""

    # -- Controller API
    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        from ..estimation.eso import ESOState
        q0 = as_vector("y0['q']", y0["q"], 3)
        ref = self.reference(t0)
        eps = self.frame.T @ (ref.r - self.robot.task_pose(q0))
        self.check_start(t0, eps)
        z = np.zeros(3)
        self._eso = ESOState(q0.copy(), z.copy(), z.copy())
        self._q_prev = q0.copy()
        self._v_f = z.copy()

    def _estimates(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.velocity == "eso":
            self._q_hat = self._eso.x1_hat
            return self._eso.x2_hat, self._eso.x3_hat
        self._q_hat = q
        self._v_f = filtered_difference_step(self._v_f, q, self._q_prev, self.dt,
                                             self.velocity_filter)
        self._q_prev = q.copy()
        return self._v_f, np.zeros(3)

    def step(self, t: float, y: Mapping[str, np.ndarray]):
        from ..estimation.eso import eso_step
        robot, g, T = self.robot, self.gains, self.frame.T
        q = np.asarray(y["q"], dtype=float)
        v_hat, x3_hat = self._estimates(q)
        ref = self.reference(t)
        J = robot.task_jacobian(q)
        eps = T @ (ref.r - robot.task_pose(q))
        eps_dot = T @ (ref.rd - J @ v_hat)
        u3n, nlog = self.normal_law(t, float(eps[0]), float(eps_dot[0]))
        u3 = np.array([u3n,
                       tangential_angular_pd(eps[1], eps_dot[1], g.k_pt, g.k_dt),
                       tangential_angular_pd(eps[2], eps_dot[2], g.k_pphi, g.k_dphi)])
        M = robot.M(q)
        nle = robot.nle(q, v_hat)
        tau_f_hat = -M @ x3_hat if self.compensate else np.zeros(3)
        J_a = self.linkage.jacobian(q)
        u = decoupled_input(M, nle, tau_f_hat, J, robot.task_jacobian_dot_v(q, v_hat), T, u3,
                            ref.rdd, J_a)
        lim = self.force_limits
        u_sat = np.clip(u, -lim, lim)
        if self.velocity == "eso":
            a_known = np.linalg.solve(M, J_a.T @ u_sat - nle)
            self._eso = eso_step(self._eso, q, a_known, self.omega_e, self.dt)
        k_n = float(self.bound.value(t))
        logs = {"eps": eps, "eps_dot": eps_dot, "u3": u3, "q_hat": np.array(self._q_hat),
                "v_hat": np.array(v_hat),
                "x3_hat": np.array(x3_hat), "tau_f_hat": tau_f_hat, "r_d": ref.r, "p_d": ref.r[:2],
                "q_d": ref.q,
                "k_n": k_n, "margin": k_n - abs(eps[0])}
        logs.update(nlog)
        return u, logs

    def params(self) -> dict:
        return {"name": self.name, "theta": self.frame.theta, "gains": asdict(self.gains),
                "dt": self.dt, "velocity": self.velocity, "compensate": self.compensate,
                "omega_e": self.omega_e if self.velocity == "eso" else None,
                "velocity_filter": self.velocity_filter if self.velocity == "difference" else None,
                "force_limits": self.force_limits.tolist(), "bound": asdict(self.bound)}


class BLFContouringController(TaskFrameContouringController):
    """The proposed controller: ESO + task frame + BLF contouring law (5.19) + PD (5.33).

    Extra parameters: ``bound`` (:class:`PrescribedBound`), ``beta`` (Table 5-3 beta_1 = 0.1)
    and ``barrier`` (:class:`BarrierTerm`, default the literal law with ``w = 1 m^2/s^2``).
    :meth:`reset` raises ParameterError when the start lies outside the barrier.
    """

    name = "Proposed controller"

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, bound: PrescribedBound | None = None, beta: float = 0.1,
                 barrier: BarrierTerm | None = None, dt: float = 1e-3, omega_e: float = 200.0,
                 force_limits=THESIS_FORCE_LIMITS) -> None:
        super().__init__(robot, linkage, reference, theta, gains, dt=dt, velocity="eso",
                         compensate=True, omega_e=omega_e, force_limits=force_limits, bound=bound)
        self.beta = check_positive("beta", beta, "1/s^2")
        self.barrier = barrier if barrier is not None else BarrierTerm()

    def check_start(self, t0: float, eps: np.ndarray) -> None:
        k0 = float(self.bound.value(t0))
        if not abs(eps[0]) < k0:
            raise ParameterError(
                f"the initial contouring error eps_n = {eps[0]:.6g} m lies outside the barrier "
                f"|eps_n| < k_n({t0:g}) = {k0:.6g} m of eq. 5.18; the BLF (5.20) is undefined "
                f"there. Start the bucket tip closer to the target line or enlarge k_0")

    def normal_law(self, t, eps_n, eps_n_dot):
        g = self.gains
        r = blf_normal_law(t, eps_n, eps_n_dot, self.bound, g.k1, g.k2, self.beta, self.barrier)
        return r.u3n, {"alpha": r.alpha, "z": r.z, "barrier": r.barrier, "lambda_n": r.lambda_n}

    def params(self):
        p = super().params()
        p.update({"beta": self.beta, "barrier": asdict(self.barrier)})
        return p
