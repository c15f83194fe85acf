"""How a plant takes its friction and contact laws (private): built-in law objects, a user's
law object (``law`` and ``record()``, e.g. :class:`~hydrobs.actuators.FrictionLaw`,
:class:`~hydrobs.plants.contact.ContactLaw`), a function, or an object with only
``force_scalar``, each turned into one law function and one record per joint, the form a
kernel calls (``law(record, v)``).

Friction, per category (the cylinders, the joints): with built-in laws only, the law is
:func:`~hydrobs.actuators.laws.friction_law` over
:class:`~hydrobs.actuators.laws.FrictionLawParams` records (the cached kernel); with user laws,
a chain of closures ``slot(record, v)`` over :class:`UserFrictionSlot` records that calls the
built-in law or the j-th user law (:func:`friction_laws`). A user's function ``f(v)`` becomes
the law ``law(record, v) = f(v)`` over :class:`NoParams`. Every law function made here is
made once per user law (so kernels built from them are memoised per law) and registered with
numba (:func:`hydrobs._jit.jitable`); whether numba can compile the user's own function is
known only when the kernel compiles, except for what is surely not compilable (a method, a
callable object: ``why_python``).
"""

from __future__ import annotations

import inspect
import math
from typing import Callable, NamedTuple

from .._jit import jitable
from ..actuators import laws
from ..actuators.friction import friction_law_params
from ..actuators.laws import friction_law, spring_wall
from ..errors import ParameterError


class NoParams(NamedTuple):
    """The record of a law without parameters (a user's ``f(v)``)."""

    unused: float = 0.0


class UserFrictionSlot(NamedTuple):
    """One joint's friction when the plant has user laws: ``which`` = 0 for a built-in law
    (``builtin``, a :class:`~hydrobs.actuators.laws.FrictionLawParams`), j >= 1 for the
    category's j-th user law with record ``params[j - 1]``."""

    which: float
    builtin: laws.FrictionLawParams
    params: tuple


_WRAPPED: dict = {}


def _law_of_callable(f, arity: int):
    """A law ``law(record, *args) = f(*args)`` for a user's function of ``arity`` arguments,
    made once per function."""
    key = (f, arity)
    if key not in _WRAPPED:
        if arity == 1:
            def law(rec, v):
                return f(v)
        else:
            def law(rec, p_x, p_y, v_x, v_y):
                return f(p_x, p_y, v_x, v_y)
        _WRAPPED[key] = jitable(law)
    return _WRAPPED[key]


def _chain(fns):
    """``slot(rec, v)``: the built-in friction law when ``rec.which == 0``, else user law
    ``fns[rec.which - 1]`` with record ``rec.params[rec.which - 1]``."""
    if not fns:
        @jitable
        def slot(rec, v):
            return friction_law(rec.builtin, v)
        return slot
    rest = _chain(fns[:-1])
    fn = fns[-1]
    j = len(fns)
    i = j - 1                    # a constant: records of different types index statically

    @jitable
    def slot(rec, v):
        if rec.which == j:
            return fn(rec.params[i], v)
        return rest(rec, v)
    return slot


_CHAINS: dict = {}


def _friction_chain(fns):
    if fns not in _CHAINS:
        _CHAINS[fns] = _chain(fns)
    return _CHAINS[fns]


def _compilable(fn) -> str | None:
    """None if numba may compile ``fn`` (a plain function or a numba dispatcher), else why
    not."""
    if inspect.isfunction(fn) or hasattr(fn, "py_func"):
        return None
    return f"{getattr(fn, '__qualname__', type(fn).__name__)} is not a plain function"


def _user_law(fn):
    """A user's law function, registered with numba when it is a plain function."""
    return fn if hasattr(fn, "py_func") or not inspect.isfunction(fn) else jitable(fn)


def _law_object(obj):
    """(law, record) of an object in the form of the built-in laws (``law`` and ``record()``,
    with any ``force_scalar`` defined no lower in its class tree than ``law``); else None."""
    if not (hasattr(obj, "law") and callable(getattr(obj, "record", None))):
        return None
    mro = type(obj).__mro__
    owner_law = next((k for k in mro if "law" in vars(k)), None)
    owner_fs = next((k for k in mro if "force_scalar" in vars(k)), None)
    if owner_law is None or (owner_fs is not None and owner_fs is not owner_law
                             and issubclass(owner_fs, owner_law)):
        return None
    return obj.law, obj.record()


def _check_law(name: str, obj, law, rec, args: tuple, n_out: int) -> None:
    """Call a user's law once (in Python) and check that it gives ``n_out`` finite numbers."""
    what = "a force" if n_out == 1 else "(F_x, F_y, delta)"
    try:
        out = law(rec, *args)
        vals = [float(out)] if n_out == 1 else [float(v) for v in out]
    except Exception as exc:
        raise ParameterError(f"{name}: the law {obj!r} at {args} failed ({type(exc).__name__}: "
                             f"{exc}); it must return {what} for float arguments") from exc
    if len(vals) != n_out or not all(math.isfinite(v) for v in vals):
        raise ParameterError(f"{name}: the law {obj!r} at {args} returned {out!r}; it must "
                             f"return {what} as finite numbers")


def _zero_record(rec):
    return type(rec)(*[0.0] * len(rec))


class Laws(NamedTuple):
    """One category's law, its records and why it cannot be compiled (or None)."""

    law: Callable            # the category's law(record, ...)
    records: tuple           # one record per slot (or the contact's record)
    why_python: str | None   # why the category cannot be compiled, or None
    desc: object             # JSON description


def friction_laws(name: str, value, n: int) -> Laws:
    """None, one friction law (used for every joint) or n of them -> the category's law and
    records (built-in laws: :func:`~hydrobs.actuators.laws.friction_law` over
    :class:`~hydrobs.actuators.laws.FrictionLawParams`; with user laws: a chain over
    :class:`UserFrictionSlot`)."""
    if value is None:
        items = (None,) * n
    else:
        items = tuple(value) if isinstance(value, (tuple, list)) else (value,) * n
        if len(items) != n:
            raise ParameterError(f"{name} must be one friction law or {n} of them (one per "
                                 f"joint), got {len(items)}")
    builtin_laws = (laws.tanh_viscous_friction, laws.simscape_friction)
    slots, fns, why = [], [], None
    for item in items:
        lr = None if item is None else _law_object(item)
        if item is None or (lr is not None and lr[0] in builtin_laws):
            slots.append((0, friction_law_params(item), None))
            continue
        if lr is not None:
            fn, rec = _user_law(lr[0]), lr[1]
            why = why or _compilable(lr[0])
        else:
            f = getattr(item, "force_scalar", item)
            if not callable(f):
                raise ParameterError(
                    f"{name}: {type(item).__name__} has no force_scalar(v) and is not a "
                    f"function f(v); use TanhViscousFriction or SimscapeFriction, a function "
                    f"f(v) -> force or FrictionLaw(fn, params)")
            why = why or _compilable(f)
            fn, rec = _law_of_callable(_user_law(f), 1), NoParams()
        _check_law(name, item, fn, rec, (0.1,), 1)
        if fn not in fns:
            fns.append(fn)
        slots.append((fns.index(fn) + 1, None, rec))
    desc = None if value is None else [it.to_dict() if hasattr(it, "to_dict") else repr(it)
                                       for it in items]
    if not fns:
        return Laws(friction_law, tuple(b for _, b, _ in slots), None, desc)
    # with user laws: one record type for every slot (each slot's own record at its law's
    # place, zero records of the other laws elsewhere)
    proto = [None] * len(fns)
    for which, _, rec in slots:
        if which and proto[which - 1] is None:
            proto[which - 1] = rec
    records = []
    for which, b, rec in slots:
        params = tuple(rec if j + 1 == which else _zero_record(proto[j])
                       for j in range(len(fns)))
        records.append(UserFrictionSlot(float(which), b if b is not None
                                        else friction_law_params(None), params))
    return Laws(_friction_chain(tuple(fns)), tuple(records), why, desc)


def contact_law(contact) -> tuple[Laws, bool]:
    """(the contact's law and record, whether there is a contact)."""
    if contact is None:
        return Laws(spring_wall, laws.SpringWallParams(0.0, 0.0, 0.0, 1.0, 0.0, 0.0), None,
                     None), False
    desc = contact.to_dict() if hasattr(contact, "to_dict") else repr(contact)
    lr = _law_object(contact)
    if lr is not None:
        if lr[0] is spring_wall:
            return Laws(spring_wall, lr[1], None, desc), True
        law = _user_law(lr[0])
        _check_law("contact", contact, law, lr[1], (0.0, 0.0, 0.0, 0.0), 3)
        return Laws(law, lr[1], _compilable(lr[0]), desc), True
    f = getattr(contact, "force_scalar", contact)
    if not callable(f):
        raise ParameterError(f"contact must be a contact environment such as SpringWall (or "
                             f"ContactLaw, or a function f(p_x, p_y, v_x, v_y) -> "
                             f"(F_x, F_y, delta)), got {type(contact).__name__}")
    law = _law_of_callable(_user_law(f), 4)
    _check_law("contact", contact, law, NoParams(), (0.0, 0.0, 0.0, 0.0), 3)
    return Laws(law, NoParams(), _compilable(f), desc), True


__all__ = ["NoParams", "UserFrictionSlot", "Laws", "friction_laws", "contact_law"]
