"""Chapter-4 mismatched observer with the measured actuator force (eqs. 4.7-4.9, 4.12): the
ESMO (proposed) or the ESO (ESOLCC, ESOC) on the mechanical channel of a hydraulic manipulator.

Model (eq. 4.7), with the load-cell force F (eq. 4.2: F = x3 - F_a)::

    x1' = x2
    x2' = F1(x1, x2) + F2(x1) F + x4,   F1 = -M^-1 (V + G),  F2 = M^-1 J_a^T
    x4' = h1,                           x4 = M^-1 (-tau_d + J^T F_c)

ESMO (eq. 4.8) with the smoothed switching of eq. 4.9::

    x1_hat' = x2_hat + v
    x2_hat' = F1(x1, x2_hat) + F2(x1) F + x4_hat + 2 w v
    x4_hat' = w^2 v,          v = eta (x1 - x1_hat) / (||x1 - x1_hat|| + eps)

ESO (ESOLCC): the same extended model with the linear injections 3w, 3w^2, w^3. ESOC drives the
same ESO with ``J_a^T x3`` (x3 = A1 P1 - A2 P2 from the pressures) instead of ``J_a^T F``, so
its x4 also carries the cylinder friction ``-M^-1 J_a^T F_a``.

The known acceleration ``F1(x1, x2_hat) + F2(x1) F = M^-1 (J_a^T F - V(x1, x2_hat) - G(x1))`` is
one ABA call, ``robot.forward_dynamics(q, x2_hat, tau)`` with ``tau = J_a^T F`` (or
``J_a^T x3``): this is all the chapter-4 variant adds to the joint-space
laws (the ESMO's :func:`hydrobs.estimation.esmo.esmo_rates` and
:func:`~hydrobs.estimation.esmo.esmo_update`, which :func:`~hydrobs.estimation.esmo.esmo_step`
also runs; the ESO's chain observer of :mod:`hydrobs.estimation.discretization`), which this
class drives.

Contact force (eq. 4.12): ``F_c_hat = J(x1)^-T M(x1) x4_hat``.

Laws: :func:`force_channel_rates` (the right-hand side, ESMO or ESO) and
:func:`force_channel_update` (one explicit-Euler step), jitable (:mod:`hydrobs._jit`) over
float arrays; the ESO's are :func:`~hydrobs.estimation.discretization.chain_observer_rates` and
:func:`~hydrobs.estimation.discretization.chain_observer_update` per joint, the ESMO's are
:func:`~hydrobs.estimation.esmo.esmo_rates` and :func:`~hydrobs.estimation.esmo.esmo_update`
(eqs. 2.12 = 4.8 with the switching of eq. 4.9, the norm over the joints).
:class:`ForceChannelObserver` calls them with the robot's checked forward dynamics; the
compiled chapter-4 controller tick (:mod:`hydrobs.control.admittance`) calls them with its own
Pinocchio terms.

Discretization: explicit Euler at ``dt / substeps`` with ``substeps`` sub-steps per controller
period; the torque ``tau`` is held over the period, the known acceleration is re-evaluated at
every sub-step with the current ``x2_hat`` (``substeps = 1`` is plain Euler at the controller
rate). The measured angle inside the period is, with ``hold="foh"`` (default), extrapolated
linearly from the last two samples, ``y_i = q_k + (i/N)(q_k - q_{k-1})``; with ``hold="zoh"``
it is held. Why it matters: a high-gain observer sub-stepped on a *held* angle tracks the
staircase, and read at the same phase of every period its estimates carry a bias
proportional to the velocity (seen at omega = 1500: about 2.5 N of contact-force error at
0.1 rad/s with load cells); the extrapolation removes the ramp part of it. Plain Euler at the
controller rate (N = 1) tracks a ramp without bias and needs no hold. The extrapolation is a
difference of samples, so it amplifies the highest frequencies (gain up to 3 at the Nyquist
frequency): with the lightly damped boundary layer of the ESMO at omega = 1500 a 2 kHz loop
diverged, a 5 kHz one did not (chapter-4 scenario). Why sub-steps exist: in its boundary layer
(``||e|| < eps``) the smoothed ESMO is the linear observer with gains
``(eta/eps, 2 w eta/eps, w^2 eta/eps)``; with eta/eps = 1000 and w = 1500 (chapter 4, case 2)
its poles are -793 and -103 +- 1681j, and explicit Euler is unstable for
``dt > 2 |Re s| / |s|^2 = 7.3e-5 s`` (spectral radius 1.9 at 1 ms), see
:func:`esmo_linearized_matrix` and the chapter-4 scenario.

Symbols
-------
=========  ===============  ============================================
thesis     code             meaning [unit]
=========  ===============  ============================================
x1_hat     ``x1_hat``       joint-angle estimate [rad]
x2_hat     ``x2_hat``       joint-velocity estimate [rad/s]
x4_hat     ``x4_hat``       lumped acceleration disturbance [rad/s^2]
F          ``tau / J_a``    load-cell cylinder force [N]
omega_e1   ``omega``        observer bandwidth [rad/s]
eta        ``eta``          switching gain [rad/s]
eps        ``eps``          smoothing constant of eq. 4.9 [rad]
F_c_hat    ``F_c_hat``      contact-force estimate [N]
=========  ===============  ============================================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import jitable
from .._validation import as_vector, check_nonnegative, check_positive
from ..contracts.observer import Observer
from ..contracts.signals import Signal
from ..errors import ObserverStateError, ParameterError
from .discretization import chain_matrices, chain_observer_rates, chain_observer_update
from .esmo import esmo_rates, esmo_update

__all__ = ["ForceChannelState", "ForceChannelRates", "ForceChannelEstimate",
           "ForceChannelObserver", "esmo_linearized_matrix",
           "contact_force_estimate", "force_channel_rates",
           "force_channel_update", "LAWS", "LAW_CODES"]

#: observer laws offered on the force channel
LAWS = ("esmo", "eso")
#: the laws' numeric codes in the jitable functions
LAW_CODES = {"esmo": 0.0, "eso": 1.0}
#: how the measured angle is extended over the sub-steps of one period: held ("zoh") or
#: extrapolated linearly from the last two samples ("foh")
HOLDS = ("zoh", "foh")


class ForceChannelState(NamedTuple):
    """Explicit state of :class:`ForceChannelObserver` (each (n,)): the observer's estimates
    and ``q_prev``, the measured angle of the previous sample [rad] (from which the ``"foh"``
    hold extrapolates inside a period; ``q0`` after ``init``)."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x4_hat: np.ndarray
    q_prev: np.ndarray


class ForceChannelRates(NamedTuple):
    """Time derivative of the observer's estimates (each (n,)): what
    :meth:`ForceChannelObserver.deriv` returns."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x4_hat: np.ndarray


class ForceChannelEstimate(NamedTuple):
    """The estimate of :class:`ForceChannelObserver` (each (n,)): x1_hat [rad], x2_hat
    [rad/s], x4_hat [rad/s^2] and the contact force F_c_hat = J^-T M x4_hat [N] of eq. 4.12 at
    the latest measured angle (NaN while x4_hat is not finite)."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x4_hat: np.ndarray
    F_c_hat: np.ndarray


def esmo_linearized_matrix(omega: float, eta: float, eps: float) -> np.ndarray:
    """Error-dynamics matrix of one channel of the smoothed ESMO inside its boundary layer
    (||e|| << eps, v = (eta/eps) e): gains (g, 2 w g, w^2 g) with g = eta/eps."""
    g = eta / eps
    return np.array([[-g, 1.0, 0.0], [-2.0 * omega * g, 0.0, 1.0], [-omega ** 2 * g, 0.0, 0.0]])


@jitable
def force_channel_rates(law, x1_hat, x2_hat, x4_hat, y, a_known, omega, eta, eps, gains):
    """(x1_hat', x2_hat', x4_hat') of the ESMO (law 0, eq. 4.8 with 4.9:
    :func:`~hydrobs.estimation.esmo.esmo_rates`) or the ESO (law 1, gains (3w, 3w^2, w^3))
    for the measured angle y and the known acceleration a_known: the rows of one (3, n)
    array."""
    if law == 0.0:
        return esmo_rates(x1_hat, x2_hat, x4_hat, y, a_known, omega, eta, eps)
    n = y.shape[0]
    d = np.empty((3, n))
    o = np.empty(3)
    for i in range(n):
        chain_observer_rates((x1_hat[i], x2_hat[i], x4_hat[i]), y[i], a_known[i], gains, o)
        d[0, i] = o[0]
        d[1, i] = o[1]
        d[2, i] = o[2]
    return d


@jitable
def force_channel_update(law, x1_hat, x2_hat, x4_hat, y, a_known, omega, eta, eps, gains, h,
                         Phi, g_a, g_y):
    """One explicit-Euler step of length h [s]: the new (x1_hat, x2_hat, x4_hat) as the rows of
    one (3, n) array. ESMO (law 0): :func:`~hydrobs.estimation.esmo.esmo_update`; ESO (law 1):
    the chain observer's Euler matrices (Phi, g_a, g_y) of
    :func:`~hydrobs.estimation.discretization.chain_matrices` at h."""
    if law == 0.0:
        return esmo_update(x1_hat, x2_hat, x4_hat, y, a_known, omega, eta, eps, h)
    n = y.shape[0]
    x = np.empty((3, n))
    o = np.empty(3)
    for i in range(n):
        chain_observer_update((x1_hat[i], x2_hat[i], x4_hat[i]), y[i], a_known[i], Phi, g_a,
                              g_y, o)
        x[0, i] = o[0]
        x[1, i] = o[1]
        x[2, i] = o[2]
    return x


def contact_force_estimate(J, M, x4_hat) -> np.ndarray:
    """Eq. 4.12: F_c_hat = J^-T M x4_hat (by
    :func:`hydrobs.estimation.contact_force.contact_force`)."""
    from .contact_force import contact_force
    return contact_force(J, M, x4_hat)


class ForceChannelObserver(Observer):
    """ESMO (eq. 4.8-4.9) or ESO on the mechanical channel, driven by a joint torque
    ``tau = J_a^T F`` computed by the caller from the load-cell force (or from x3).

    ``ForceChannelObserver(robot, actuators, *, law, omega, dt, eta=1.0, eps=1e-3, substeps=1,
    hold="foh")`` with ``law`` "esmo" or "eso"; the observer contract
    (:class:`hydrobs.contracts.Observer`) with ``y = q`` (n,) and ``u = tau`` (n,) [N m]:
    ``init(q0, v0=None, x40=None)``, ``step(state, q, tau)`` (one controller period, its own
    pure form: the sub-steps re-evaluate the robot's forward dynamics), ``estimate(state) ->
    ForceChannelEstimate``; class form ``reset`` / ``update(q, tau)`` / ``current``. Also
    ``deriv(q, tau)`` (right-hand side at the current state) and ``contact_force(q)``
    (eq. 4.12).
    """

    estimates = (
        Signal("x1_hat", ("n",), "rad", "\\hat{x}_1", "joint-angle estimate"),
        Signal("x2_hat", ("n",), "rad/s", "\\hat{x}_2", "joint-velocity estimate",
               role="joint_velocity_estimate"),
        Signal("x4_hat", ("n",), "rad/s^2", "\\hat{x}_4", "lumped acceleration disturbance"),
        Signal("F_c_hat", ("n",), "N", "\\hat{F}_c", "contact-force estimate (eq. 4.12)",
               role="contact_force_estimate"),
    )

    def __init__(self, robot, actuators, *, law: str, omega: float, dt: float,
                 eta: float = 1.0, eps: float = 1e-3, substeps: int = 1,
                 hold: str = "foh") -> None:
        if law not in LAWS:
            raise ParameterError(f"law = {law!r} is not valid: choose one of {list(LAWS)}")
        self.robot = robot
        self.actuators = actuators
        self.law = law
        self.omega = check_positive("omega", omega, "rad/s", "chapter 4 uses 20 (case 2: 1500)")
        self.dt = check_positive("dt", dt, "s", "the controller period, e.g. 1e-3")
        self.eta = check_positive("eta", eta, "rad/s", "chapter 4 uses eta = 1")
        self.eps = check_nonnegative("eps", eps, "rad", "chapter 4 uses eps = 0.001")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) \
                or substeps < 1:
            raise ParameterError(f"substeps = {substeps!r} must be an integer >= 1 (the Euler "
                                 "sub-steps per controller period)")
        self.substeps = int(substeps)
        if hold not in HOLDS:
            raise ParameterError(f"hold = {hold!r} is not valid: choose one of {list(HOLDS)}")
        self.hold = hold
        self.n = robot.nv
        self.state: ForceChannelState | None = None
        self._check_stability()
        from .eso import eso_gains
        self.law_code = LAW_CODES[law]
        self.gains = np.ascontiguousarray(eso_gains(self.omega), dtype=float)
        self.step_matrices = chain_matrices(3, self.omega, self.dt / self.substeps, "euler")

    # -- stability of the discretization --------------------------------------------------------
    def spectral_radius(self) -> float:
        """Spectral radius of the per-period transition matrix of the linear(ized) error
        dynamics with the chosen sub-stepping (ESMO: inside its boundary layer)."""
        from .discretization import spectral_radius, transition_matrix
        from .eso import eso_error_matrix
        if self.law == "esmo":
            if self.eps == 0.0:
                return float("nan")   # pure switching: no linear regime
            A = esmo_linearized_matrix(self.omega, self.eta, self.eps)
        else:
            A = eso_error_matrix(self.omega)
        Phi1 = transition_matrix(A, self.dt / self.substeps, "euler")
        return spectral_radius(np.linalg.matrix_power(Phi1, self.substeps))

    def _check_stability(self) -> None:
        rho = self.spectral_radius()
        if rho >= 1.0:
            raise ParameterError(
                f"the {self.law.upper()} with omega = {self.omega:g} rad/s"
                + (f", eta/eps = {self.eta / self.eps:g} 1/s" if self.law == "esmo" else "")
                + f" is unstable with explicit Euler at dt = {self.dt:g} s and substeps = "
                f"{self.substeps} (spectral radius {rho:.3g} >= 1 of the linear(ized) error "
                f"dynamics); increase substeps (sub-step dt/substeps must be small enough) or "
                f"lower omega")

    def _started_state(self, what: str):
        if self.state is None:
            raise ObserverStateError(
                f"ForceChannelObserver ({self.law}): {what} before reset(); call reset(q0) "
                "first, or use the pure form state = init(q0); state = step(state, q, tau)")
        return self.state

    # -- the contract ----------------------------------------------------------------------------
    def init(self, y0, *, v0=None, x40=None) -> ForceChannelState:
        """x1_hat = q0 (``y0``), x2_hat = v0, x4_hat = x40 (defaults 0), q_prev = q0."""
        n = self.n
        q0 = as_vector("q0", y0, n).copy()
        v0 = np.zeros(n) if v0 is None else as_vector("v0", v0, n).copy()
        x40 = np.zeros(n) if x40 is None else as_vector("x40", x40, n).copy()
        return ForceChannelState(q0, v0, x40, q0.copy())

    def step(self, state: ForceChannelState, y, u=None) -> ForceChannelState:
        """One controller period (explicit Euler, ``substeps`` sub-steps) with the measured
        ``y = q`` and the joint torque ``u = tau = J_a^T F`` held over the period. A state
        whose x2_hat is no longer finite is carried on unchanged (the caller stops the run)."""
        self._check_state(state, ForceChannelState)
        q = as_vector("q", y, self.n).copy()
        if u is None:
            raise ParameterError("ForceChannelObserver: step(state, q, tau) needs the joint "
                                 f"torque tau = J_a^T F ({self.n},) [N m] as u")
        tau = as_vector("tau", u, self.n)
        ns = self.substeps
        h = self.dt / ns
        st = ForceChannelRates(state.x1_hat, state.x2_hat, state.x4_hat)
        slope = (q - state.q_prev) / ns if (self.hold == "foh" and ns > 1) else 0.0 * q
        for i in range(ns):
            yi = q + i * slope
            if not np.all(np.isfinite(st.x2_hat)):
                # diverged: keep the non-finite state so the caller can stop the run
                break
            a = self.robot.forward_dynamics(yi, st.x2_hat, tau)
            st = self._core_step(st, yi, a, h)
        return ForceChannelState(st.x1_hat, st.x2_hat, st.x4_hat, q)

    def estimate(self, state: ForceChannelState) -> ForceChannelEstimate:
        """The estimates and F_c_hat (eq. 4.12) at the state's latest measured angle."""
        self._check_state(state, ForceChannelState)
        x4 = np.array(state.x4_hat, dtype=float)
        if np.all(np.isfinite(x4)):
            F_c = contact_force_estimate(self.robot.task_jacobian(state.q_prev),
                                         self.robot.M(state.q_prev), x4)
        else:
            F_c = np.full(self.n, np.nan)
        return ForceChannelEstimate(np.array(state.x1_hat, dtype=float),
                                    np.array(state.x2_hat, dtype=float), x4, F_c)

    def reset(self, y0, *, v0=None, x40=None) -> ForceChannelEstimate:
        """Start the class form at ``q0 = y0``; returns :attr:`current`."""
        return super().reset(y0, v0=v0, x40=x40)

    def update(self, y, u=None) -> ForceChannelEstimate:
        """Advance one controller period with ``q = y`` and ``tau = u``; returns
        :attr:`current`."""
        return super().update(y, u)

    @property
    def v_hat(self) -> np.ndarray:
        return self._started_state("v_hat").x2_hat

    @property
    def x4_hat(self) -> np.ndarray:
        return self._started_state("x4_hat").x4_hat

    def _core_deriv(self, st, q, a_known) -> ForceChannelRates:
        return ForceChannelRates(*force_channel_rates(
            self.law_code, st.x1_hat, st.x2_hat, st.x4_hat, np.asarray(q, dtype=float),
            np.asarray(a_known, dtype=float), self.omega, self.eta, self.eps, self.gains))

    def _core_step(self, st, q, a_known, h) -> ForceChannelRates:
        Phi, g_a, g_y = self.step_matrices
        return ForceChannelRates(*force_channel_update(
            self.law_code, st.x1_hat, st.x2_hat, st.x4_hat, np.asarray(q, dtype=float),
            np.asarray(a_known, dtype=float), self.omega, self.eta, self.eps, self.gains, h, Phi,
            g_a, g_y))

    def deriv(self, q, tau) -> ForceChannelRates:
        """Right-hand side of the observer at its current state for the held (q, tau)."""
        st = self._started_state("deriv()")
        a = self.robot.forward_dynamics(q, st.x2_hat, tau)
        return self._core_deriv(st, q, a)

    def contact_force(self, q) -> np.ndarray:
        """Eq. 4.12 at the measured q."""
        return contact_force_estimate(self.robot.task_jacobian(q), self.robot.M(q),
                                      self._started_state("contact_force()").x4_hat)
