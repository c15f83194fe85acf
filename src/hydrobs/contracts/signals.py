"""Declared signals: what a plant reads in and measures, what it knows as truth, what a
controller or an observer records, each with its name, per-sample shape, unit and thesis symbol.

The simulator copies the declarations of a run's plant and controller into its
:class:`~hydrobs.sim.SimResult`; the report and the viewer find a signal by its declaration
(its ``role``), never by guessing a key.

Naming convention (checked by :func:`check_signal_name`, and over every class by a test):
a name is segments joined by ``_``; each segment is letters optionally followed by digits, so an
index attaches to its letter (``z1``, ``P2``, ``x4_hat``, ``alpha2_dot``), and decorations are
suffix segments (``_hat`` an estimate, ``_dot`` a time derivative, ``_d`` a desired value).
A segment of digits alone (``z_1``) is refused.

Roles (:data:`ROLES`): the small vocabulary by which the report and the viewer look a signal up
(:meth:`SignalSet.by_role`); a signal that plays none of these parts has ``role=None``.

Declaring and recording (the rule :class:`~hydrobs.sim.SimResult` applies): a part declares a
group (a plant its ``input_signals``, ``measurement_signals``, ``truth_signals``; a controller
its ``log_signals``) by giving a tuple of :class:`Signal`, possibly empty; ``None`` (the
default of the base classes) means "not declared", and so does a declaration inherited by a
subclass that overrides the method it describes (``measure``, ``truth``, ``step``) without
declaring again. In a declared group every declared signal must be recorded with its declared
per-sample shape (a dimension name such as ``"n"`` matches any size, the same size wherever it
appears in the group), else the run fails with a :class:`~hydrobs.errors.ShapeError` naming
the key; a recorded key that the group does not declare gives an
:class:`UndeclaredSignalWarning` and is kept, listed in :attr:`SignalSet.undeclared` (unit
``"?"``). In an undeclared group every key is kept and listed as undeclared, silently: user
parts need not declare anything, they only lose the lookups by role.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from ..errors import ParameterError, ShapeError

__all__ = ["Signal", "SignalSet", "check_signal_name", "SIGNAL_NAME_RULE", "ROLES", "GROUPS",
           "UndeclaredSignalWarning", "check_signals", "signal_problems"]

#: the roles a signal may play, looked up by the report and the viewer (one line each: what it
#: is, the form the readers expect)
ROLES: dict[str, str] = {
    "contact_force": "true external (contact) force on the task point [N], (2,) or more: the "
                     "first two entries in the thesis plane (x forward, y up)",
    "contact_force_estimate": "estimated contact force [N], same form as contact_force",
    "joint_reference": "joint-angle reference q_d [rad], (n,) one entry per joint",
    "task_reference": "task-point reference [m], (2,) or more: the first two in the thesis plane",
    "contour_bound": "prescribed contouring bound k_n(t) [m], scalar (half-width of the band "
                     "about the target surface)",
    "contour_error": "normal contouring error eps_n [m], scalar or the first entry",
    "fault_detection": "fault detection flags, 0/1, scalar (whole system) or one per joint",
    "leakage": "true internal leakage coefficient C_t, one per actuator",
    "leakage_estimate": "identified leakage coefficient C_t_hat, one per actuator",
    "tracking_error": "joint tracking error q - q_d [rad] (the first backstepping error z1)",
    "task_tracking_error": "task-space tracking error p - p_d [m]",
    "disturbance": "true lumped disturbance (the quantity an observer estimates)",
    "disturbance_estimate": "estimated lumped disturbance",
    "joint_angle": "measured joint angles q [rad], (n,)",
    "joint_velocity_estimate": "estimated joint velocities [rad/s], (n,)",
    "control_input": "the plant's input vector u (valve voltages, torques or forces)",
}

#: the declaration groups of a run and the result dict each one describes
GROUPS: dict[str, str] = {"inputs": "u", "measurements": "y", "truth": "truth", "logs": "logs"}


class UndeclaredSignalWarning(UserWarning):
    """A part that declares a group recorded a key its declaration does not list."""


#: one segment: letters, then optional digits; segments joined by single underscores
SIGNAL_NAME_RULE = re.compile(r"^[A-Za-z]+[0-9]*(_[A-Za-z]+[0-9]*)*$")


def check_signal_name(name: str) -> str:
    """Return ``name`` if it follows the naming convention (module docstring), else raise
    :class:`~hydrobs.errors.ParameterError` naming it and the fix."""
    if not isinstance(name, str) or not SIGNAL_NAME_RULE.match(name):
        raise ParameterError(
            f"signal name {name!r} does not follow the convention: segments of letters with "
            "optional trailing digits, joined by '_' (an index attaches to its letter: 'z1', "
            "'x4_hat', not 'z_1')")
    return name


@dataclass(frozen=True)
class Signal:
    """Declaration of one recorded or exchanged signal.

    Attributes
    ----------
    name : str
        key in the measurement, truth or log dict (naming convention in the module docstring)
    shape : tuple
        shape of one sample (``()`` a scalar); an entry is an int or the name of a dimension
        (``"n"`` joints, ``"m"`` actuators, ...) fixed by the instance
    unit : str
        SI unit of the stored values (``"rad"``, ``"N"``, ``"Pa"``, ``"m^3/(s Pa)"``, ``"1"``
        dimensionless)
    symbol : str
        the thesis's symbol, as plain text or LaTeX (``"\\hat{F}_c"``)
    doc : str
        one line of meaning
    role : str or None
        what the report and the viewer look the signal up by (for example
        ``"contact_force"``); None if it plays no such part
    """

    name: str
    shape: tuple = ()
    unit: str = "1"
    symbol: str = ""
    doc: str = ""
    role: str | None = None

    def __post_init__(self) -> None:
        check_signal_name(self.name)
        if not isinstance(self.shape, tuple) or not all(
                isinstance(d, str) or (isinstance(d, int) and not isinstance(d, bool) and d >= 0)
                for d in self.shape):
            raise ParameterError(f"signal {self.name!r}: shape must be a tuple of non-negative "
                                 f"ints or dimension names, got {self.shape!r}")
        if not isinstance(self.unit, str) or not self.unit:
            raise ParameterError(f"signal {self.name!r}: unit must be a non-empty string "
                                 f"(SI, '1' for dimensionless), got {self.unit!r}")
        if self.role is not None and self.role not in ROLES:
            raise ParameterError(f"signal {self.name!r}: role {self.role!r} is not one of "
                                 f"{sorted(ROLES)}; use one of them or None (add a new role "
                                 "to hydrobs.contracts.signals.ROLES with its meaning)")

    def as_dict(self) -> dict[str, Any]:
        """JSON form (``shape`` as a list)."""
        return {"name": self.name, "shape": list(self.shape), "unit": self.unit,
                "symbol": self.symbol, "doc": self.doc, "role": self.role}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Signal":
        """Inverse of :meth:`as_dict` (checked as the constructor checks)."""
        if not isinstance(d, Mapping) or not isinstance(d.get("shape"), list):
            raise ParameterError(f"a signal declaration must be a dict with a list 'shape', "
                                 f"got {d!r}")
        return cls(name=d.get("name"), shape=tuple(d["shape"]), unit=d.get("unit"),
                   symbol=str(d.get("symbol", "")), doc=str(d.get("doc", "")),
                   role=d.get("role"))


def _as_signals(what: str, value) -> tuple[Signal, ...] | None:
    if value is None:
        return None
    try:
        sigs = tuple(value)
    except TypeError:
        raise ParameterError(f"{what} must be a tuple of Signal or None, got "
                             f"{type(value).__name__}") from None
    names = set()
    for s in sigs:
        if not isinstance(s, Signal):
            raise ParameterError(f"{what} must hold Signal declarations, got {s!r}")
        if s.name in names:
            raise ParameterError(f"{what} declares {s.name!r} twice")
        names.add(s.name)
    return sigs


def _owner(obj, attr: str):
    """The class of ``obj``'s MRO whose body defines ``attr`` (None if none does)."""
    return next((k for k in type(obj).__mro__ if attr in vars(k)), None)


def _declaration(obj, attr: str, method: str):
    """``obj.attr`` if it describes ``obj.method`` (see :meth:`SignalSet.of`), else None."""
    value = getattr(obj, attr, None)
    if value is None or attr in getattr(obj, "__dict__", {}):
        return value
    decl, meth = _owner(obj, attr), _owner(obj, method)
    if decl is not None and meth is not None and not issubclass(decl, meth):
        return None
    return value


@dataclass(frozen=True)
class SignalSet:
    """The declarations of one run: the plant's inputs, measurements and truth, the
    controller's logs (each a tuple of :class:`Signal`, or None when the part declares
    nothing), and ``undeclared``: per group, the recorded keys no declaration covers.

    Lookups: :meth:`by_role`, :meth:`find`, :meth:`get`, :meth:`unit`."""

    inputs: tuple[Signal, ...] | None = None
    measurements: tuple[Signal, ...] | None = None
    truth: tuple[Signal, ...] | None = None
    logs: tuple[Signal, ...] | None = None
    undeclared: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for g in GROUPS:
            object.__setattr__(self, g, _as_signals(f"SignalSet.{g}", getattr(self, g)))
        und = {}
        for g, keys in dict(self.undeclared).items():
            if g not in GROUPS:
                raise ParameterError(f"SignalSet.undeclared has group {g!r}; groups are "
                                     f"{list(GROUPS)}")
            und[g] = tuple(str(k) for k in keys)
        object.__setattr__(self, "undeclared", und)

    @classmethod
    def of(cls, plant, controller) -> "SignalSet":
        """The declarations of ``plant`` and ``controller`` (attributes ``input_signals``,
        ``measurement_signals``, ``truth_signals``, ``log_signals``; absent = None).

        A declaration describes the method of its own class: when a subclass overrides
        ``measure`` (``truth``, ``step``) without declaring that group again (in its class
        body or on the instance), the group counts as undeclared."""
        return cls(inputs=getattr(plant, "input_signals", None),
                   measurements=_declaration(plant, "measurement_signals", "measure"),
                   truth=_declaration(plant, "truth_signals", "truth"),
                   logs=_declaration(controller, "log_signals", "step"))

    def declared(self, group: str) -> bool:
        """Whether the part owning ``group`` declared it."""
        return self._group(group) is not None

    def _group(self, group: str):
        if group not in GROUPS:
            raise KeyError(f"unknown signal group {group!r}; use one of {list(GROUPS)}")
        return getattr(self, group)

    def signals(self, group: str) -> tuple[Signal, ...]:
        """The declarations of ``group`` (empty if undeclared)."""
        return self._group(group) or ()

    def get(self, group: str, name: str) -> Signal | None:
        """The declaration of ``name`` in ``group``, or None."""
        return next((s for s in self.signals(group) if s.name == name), None)

    def by_role(self, role: str) -> list[tuple[str, Signal]]:
        """Every declared signal with this role, as ``(group, signal)`` in the order truth,
        logs, measurements, inputs (a true value first)."""
        if role not in ROLES:
            raise KeyError(f"unknown role {role!r}; roles are {sorted(ROLES)}")
        return [(g, s) for g in ("truth", "logs", "measurements", "inputs")
                for s in self.signals(g) if s.role == role]

    def find(self, role: str, groups: Iterable[str] | None = None) -> tuple[str, Signal] | None:
        """The first :meth:`by_role` match (restricted to ``groups``), or None."""
        for g, s in self.by_role(role):
            if groups is None or g in groups:
                return g, s
        return None

    def unit(self, name: str, group: str | None = None) -> str:
        """The declared unit of ``name`` (in ``group``, else the first group declaring it);
        ``"?"`` for an undeclared key."""
        for g in ([group] if group is not None else list(GROUPS)):
            s = self.get(g, name)
            if s is not None:
                return s.unit
        return "?"

    def as_dict(self) -> dict[str, Any]:
        """JSON form (saved with a run)."""
        d: dict[str, Any] = {g: None if getattr(self, g) is None
                             else [s.as_dict() for s in getattr(self, g)] for g in GROUPS}
        d["undeclared"] = {g: list(k) for g, k in self.undeclared.items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SignalSet":
        """Inverse of :meth:`as_dict`; raises ParameterError on a malformed document."""
        if not isinstance(d, Mapping):
            raise ParameterError(f"signal declarations must be a JSON object, got "
                                 f"{type(d).__name__}")
        groups = {}
        for g in GROUPS:
            v = d.get(g)
            if v is not None and not isinstance(v, list):
                raise ParameterError(f"signal declarations[{g!r}] must be a list or null")
            groups[g] = None if v is None else tuple(Signal.from_dict(x) for x in v)
        und = d.get("undeclared", {})
        if not isinstance(und, Mapping) or not all(
                isinstance(v, list) and all(isinstance(k, str) for k in v) for v in und.values()):
            raise ParameterError("signal declarations['undeclared'] must map groups to lists "
                                 "of names")
        return cls(**groups, undeclared=und)


def signal_problems(signals: SignalSet, recorded: Mapping[str, Mapping[str, tuple]], *,
                    missing: bool = True) -> tuple[list[str], dict[str, tuple[str, ...]]]:
    """Compare declarations with what a run recorded: ``recorded`` maps each group of
    :data:`GROUPS` to ``{key: per-sample shape}``. Returns ``(problems, undeclared)``: one line
    per declared signal missing (unless ``missing=False``) or of another shape, and per group
    the recorded keys without a declaration (module docstring: the rule)."""
    problems: list[str] = []
    undeclared: dict[str, tuple[str, ...]] = {}
    for g in GROUPS:
        rec = recorded.get(g, {})
        decl = signals._group(g)
        if decl is None:
            if rec:
                undeclared[g] = tuple(rec)
            continue
        names = {s.name for s in decl}
        extra = tuple(k for k in rec if k not in names)
        if extra:
            undeclared[g] = extra
        dims: dict[str, int] = {}
        for s in decl:
            if s.name not in rec:
                if missing:
                    problems.append(f"{g} {s.name!r} is declared but not recorded "
                                    f"(recorded: {sorted(rec)})")
                continue
            shape = tuple(rec[s.name])
            ok = len(shape) == len(s.shape)
            for want, got in zip(s.shape, shape) if ok else ():
                if isinstance(want, str):
                    ok = ok and dims.setdefault(want, got) == got
                else:
                    ok = ok and want == got
            if not ok:
                problems.append(f"{g} {s.name!r} is declared of shape {s.shape} but recorded "
                                f"of shape {shape}" + (f" (dimensions {dims})" if dims else ""))
    return problems, undeclared


def check_signals(signals: SignalSet, recorded: Mapping[str, Mapping[str, tuple]],
                  owner: str = "the run") -> SignalSet:
    """Apply the rule of the module docstring: raise :class:`~hydrobs.errors.ShapeError` for a
    declared signal missing or of another shape, warn (:class:`UndeclaredSignalWarning`) for
    an undeclared key of a declared group; return ``signals`` with ``undeclared`` filled."""
    problems, undeclared = signal_problems(signals, recorded)
    if problems:
        raise ShapeError(f"{owner}: the recorded signals differ from the declarations: "
                         + "; ".join(problems) + ". Fix the part's declarations "
                         "(input_signals, measurement_signals, truth_signals, log_signals) or "
                         "what it returns")
    for g, keys in undeclared.items():
        if signals._group(g) is not None:
            warnings.warn(f"{owner}: {g} {list(keys)} recorded but not declared (unit '?'); "
                          "add them to the part's declarations", UndeclaredSignalWarning,
                          stacklevel=3)
    return SignalSet(**{g: getattr(signals, g) for g in GROUPS}, undeclared=undeclared)
