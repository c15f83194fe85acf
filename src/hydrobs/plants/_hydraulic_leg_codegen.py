"""Generated pure-Python hot paths of :class:`~hydrobs.plants.hydraulic_leg.HydraulicLeg`
(private): ``truth_floats`` and the load cell of every plant, and ``deriv_floats`` of a plant
whose options the numba kernel (``_hydraulic_leg_numba.py``) does not cover.

The plant's right-hand side is written once, readably, in
``HydraulicLeg._deriv_floats_reference`` (the law of eqs. 3.1-3.8, 4.1 on plain floats). This
module writes the *same* arithmetic again as Python source specialised to one plant instance
and compiles it once at construction (as ``collections.namedtuple`` and the simulator's
unrolled RK4 do):

* every parameter is a literal constant in the code (no attribute or tuple look-ups);
* options the plant does not have (no leakage fault, no matched disturbance, no contact, no
  friction, no end stops, unregularised valve root) generate no code;
* the friction laws of :mod:`hydrobs.actuators.friction` are inlined (other laws are called);
* the inputs of ``pin.aba`` are written into preallocated arrays through memoryviews (about
  half the cost of numpy item assignment); ``pin.aba`` is still called once per derivative;
* the time signals are cached for the last t in closure variables (RK4 asks for each stage
  time twice).

Each generated line keeps the reference's operation order; constants are folded only where
that is exact (a sign, a factor 2, or the leading product of a left-to-right chain). With
``full=True`` every term of the reference is kept (zero-valued ones as literal 0.0) and the
results are bit-identical to the reference. The default (``full=False``) leaves out the terms
that are identically zero for this plant (``+ w`` without a matched disturbance, ``- F_a``
without friction, ``+ F_c`` without contact); that can only change the sign of a zero result
(``-0.0 + 0.0`` is ``+0.0``), so every value still compares equal (``==``); it also writes
single-use intermediates into the expressions that use them (no change in the operations).
``tests/test_hydraulic_leg_fast.py`` checks both at random and wild states for the option
combinations, and whole simulations (bit for bit) against one that integrates the reference on
the array path. The equations and symbols are those of :mod:`hydrobs.plants.hydraulic_leg`.

``truth_floats(t, x, u)`` is the specialisation of the reference's ``_detail`` branch (every
term kept, no ``pin.aba``): a flat tuple of the true signals in the order of
:data:`TRUTH_LAYOUT`.
"""

from __future__ import annotations

import math

import pinocchio as pin

from ..actuators.friction import _SQRT_2E, SimscapeFriction, TanhViscousFriction

#: (name, length) of the entries of ``truth_floats``, in order (HydraulicLeg.truth's keys).
TRUTH_LAYOUT = (("F_d", 2), ("F_contact", 2), ("F_ext", 2), ("penetration", 1), ("C_t", 2),
                ("w1", 2), ("w2", 2), ("x3", 2), ("F_a", 2), ("F_stop", 2), ("tau_ext", 2),
                ("d", 2), ("x3_dot", 2), ("f", 2), ("f_w", 2))

class _Src:
    """Source text with indentation and a namespace of the non-literal objects it uses."""

    def __init__(self, ns: dict) -> None:
        self.lines: list[str] = []
        self.ns = ns
        self.ind = 1

    def __call__(self, line: str) -> None:
        self.lines.append("    " * self.ind + line)

    def lit(self, v) -> str:
        """A float as an exact literal (repr round-trips), or a namespace name if not finite."""
        v = float(v)
        if math.isfinite(v):
            return repr(v)
        name = f"_K{len(self.ns)}"
        self.ns[name] = v
        return name

    def obj(self, prefix: str, o) -> str:
        name = f"{prefix}{len(self.ns)}"
        self.ns[name] = o
        return name


def _signed(sign: float, expr: str) -> str:
    """``sign * (expr)`` for sign = +-1 (exact: only the sign bit changes)."""
    return f"({expr})" if sign > 0 else f"(-({expr}))"


def _mul(S: _Src, c, expr: str) -> str:
    """``c * expr`` (1.0 * y is exactly y)."""
    return expr if float(c) == 1.0 else f"{S.lit(c)} * {expr}"


def _div(S: _Src, expr: str, c) -> str:
    """``expr / c`` (y / 1.0 is exactly y)."""
    return expr if float(c) == 1.0 else f"{expr} / {S.lit(c)}"


def _friction_expr(S: _Src, law, var: str, tmp: str) -> str:
    """``law.force_scalar(var)`` as one expression (a Simscape law first sets ``tmp``)."""
    if type(law) is TanhViscousFriction:
        return (f"{S.lit(law.d_v)} * {var} + "
                f"{_mul(S, law.d_c, f'_tanh({_div(S, var, law.v_s)})')}")
    if type(law) is SimscapeFriction:
        S(f"{tmp} = {var} / {S.lit(law.v_St)}")
        return (f"{S.lit(_SQRT_2E * (law.F_brk - law.F_c))} * _exp(-{tmp} * {tmp}) * {tmp} + "
                f"{_mul(S, law.F_c, f'_tanh({_div(S, var, law.v_Coul)})')} + "
                f"{S.lit(law.f_v)} * {var}")
    return f"{S.obj('_fr', law.force_scalar)}({var})"


def _clip_and_mounting(S: _Src, P: dict) -> None:
    """State and input unpacking, input clipping, mounting kinematics (both bodies)."""
    lit = S.lit
    S("q1, q2, v1, v2, p11, p12, p21, p22 = x")
    S("u1, u2 = u")
    for j, um in ((1, P["umax"][0]), (2, P["umax"][1])):
        S(f"if u{j} > {lit(um)}:")
        S(f"    u{j} = {lit(um)}")
        S(f"elif u{j} < {lit(-um)}:")
        S(f"    u{j} = {lit(-um)}")
    # mounting kinematics: c = sqrt(a^2 + b^2 - 2ab cos th), J_a = sign ab sin th / c
    mc = P["mc"]
    for j in (1, 2):
        sa, ab, th0, sg, cm = mc[5 * (j - 1): 5 * j]
        S(f"th = {lit(th0)} {'+' if sg > 0 else '-'} q{j}")        # th0 + sg q, sg = +-1
        S(f"c{j} = _sqrt({lit(sa)} - {lit(2.0 * ab)} * _cos(th))")
        S(f"J{j} = {lit(sg * ab)} * _sin(th) / c{j}")
    S("cd1 = J1 * v1")
    S("cd2 = J2 * v2")


def _signals(S: _Src, P: dict) -> None:
    """The time signals (functions of t only), cached for the last t (both bodies)."""
    sig = P["sig_vars"]
    if not sig:
        return
    S("if t == _sig_t:")
    for v in sig:
        S(f"    {v} = _s_{v}")
    S("else:")
    S.ind += 1
    for j, (fn, _c) in enumerate(P["leak"], start=1):
        if fn is not None:
            S(f"Ct{j} = {S.obj('_lk', fn)}(t)")
    if P["w_fn"] is not None:
        S(f"(w11, w12), (w21, w22) = {S.obj('_w', P['w_fn'])}(t)")
        if not P["w_native"]:       # MatchedDisturbance gives plain floats already
            for v in ("w11", "w12", "w21", "w22"):
                S(f"{v} = float({v})")
    if P["Fd_fn"] is not None:
        name = S.obj("_Fd", P["Fd_fn"])
        if P["Fd_native"]:          # FootLoad gives plain floats already
            S(f"Fdx, Fdy = {name}(t)")
        else:
            S(f"_r = {name}(t)")
            S("Fdx = float(_r[0])")
            S("Fdy = float(_r[1])")
    S("_sig_t = t")
    for v in sig:
        S(f"_s_{v} = {v}")
    S.ind -= 1


def _rot(S: _Src, a: str, ca: float, b: str, cb: float) -> str:
    """``a ca + b cb`` as the reference's ``a * ca - b * (-cb)`` (or ``+ b * cb``) computes it,
    leaving out a term whose coefficient is exactly zero (+-0.0 + y is y, up to the sign of a
    zero result; y * (-c) is exactly -(y * c))."""
    if ca == 0.0 and cb != 0.0:
        return f"{b} * {S.lit(cb)}"
    if cb == 0.0 and ca != 0.0:
        return f"{a} * {S.lit(ca)}"
    if cb < 0.0 or (cb == 0.0 and math.copysign(1.0, cb) < 0):
        return f"{a} * {S.lit(ca)} - {b} * {S.lit(-cb)}"
    return f"{a} * {S.lit(ca)} + {b} * {S.lit(cb)}"


def _root_expr(d: str, dl: float, S: _Src) -> str:
    """The signed (optionally regularised) root of valve.py, as an expression of ``d``."""
    if dl > 0.0:
        return f"({d} / _sqrt(_sqrt({d} * {d} + {S.lit(dl)})))"
    return f"(_sqrt({d}) if {d} >= 0.0 else -_sqrt(-{d}))"


def _end_stop(S: _Src, j: int, st, L: float) -> None:
    """Emit the end-stop force ``Fs{j}`` of cylinder j (``Fs{j} = 0.0`` already emitted):
    a spring-damper past either stop that only pushes back, max(f, 0.0) / min(f, 0.0) written
    out (same result, NaN included)."""
    lit = S.lit
    k_st, d_st = st[2 * (j - 1)], st[2 * (j - 1) + 1]
    S(f"if xp{j} < 0.0:")
    S(f"    Fs{j} = {lit(-k_st)} * xp{j} - {lit(d_st)} * cd{j}")
    S(f"    if 0.0 > Fs{j}:")
    S(f"        Fs{j} = 0.0")
    S(f"elif xp{j} > {lit(L)}:")
    S(f"    Fs{j} = {lit(-k_st)} * (xp{j} - {lit(L)}) - {lit(d_st)} * cd{j}")
    S(f"    if 0.0 < Fs{j}:")
    S(f"        Fs{j} = 0.0")


def _body_fast(S: _Src, P: dict) -> None:
    """The right-hand side of one plant, as code: the reference's operations in the
    reference's order, with the single-use intermediates written into the expressions that use
    them (no temporaries) and the identically-zero terms left out."""
    lit = S.lit
    _clip_and_mounting(S, P)
    mc, cyl, val, st = P["mc"], P["cyl"], P["val"], P["stops"]

    # piston positions and chamber volumes (cylinder.py): V1 = V01 + A1 y, V2 = V02 - A2 y
    for j in (1, 2):
        xr = cyl[6 * (j - 1) + 4]
        if st is not None:
            S(f"xp{j} = c{j} - {lit(mc[5 * (j - 1) + 4])}")
            S(f"_y{j} = xp{j} - {lit(xr)}")
        else:
            S(f"_y{j} = c{j} - {lit(mc[5 * (j - 1) + 4])} - {lit(xr)}")

    # valve flows, eq. 3.8: Q = k u r(dp) (the roots are written into the pressure rates)
    for j in (1, 2):
        k, Ps, Pr, _dl = val[4 * (j - 1): 4 * j]
        S(f"_ku{j} = {lit(k)} * u{j}")
        S(f"if u{j} >= 0.0:")
        S(f"    da{j} = {lit(Ps)} - p1{j}")
        S(f"    db{j} = p2{j} - {lit(Pr)}")
        S("else:")
        S(f"    da{j} = p1{j} - {lit(Pr)}")
        S(f"    db{j} = {lit(Ps)} - p2{j}")

    _signals(S, P)

    # internal leakage, eq. 3.7
    for j, C0 in ((1, P["C0"][0]), (2, P["C0"][1])):
        fn, c = P["leak"][j - 1]
        if fn is not None:
            S(f"dP{j} = p1{j} - p2{j}")
            S(f"qL{j} = {lit(C0)} * dP{j} + (Ct{j} * _sqrt(dP{j}) if dP{j} >= 0.0 else "
              f"-Ct{j} * _sqrt(-dP{j}))")
        elif c != 0.0:
            S(f"dP{j} = p1{j} - p2{j}")
            S(f"qL{j} = {lit(C0)} * dP{j} + ({lit(c)} * _sqrt(dP{j}) if dP{j} >= 0.0 else "
              f"{lit(-c)} * _sqrt(-dP{j}))")
        else:       # C_t = 0: C0 dP + (+-0.0) is exactly C0 dP
            S(f"qL{j} = {lit(C0)} * (p1{j} - p2{j})")

    # cylinder forces: tau = J_a (x3 - F_a + F_stop) - tau_f
    for j in (1, 2):
        A1, A2, _V1, _V2, _xr, L = cyl[6 * (j - 1): 6 * j]
        e = f"{lit(A1)} * p1{j} - {lit(A2)} * p2{j}"
        law = P["cf"][j - 1]
        if law is not None:
            e += f" - ({_friction_expr(S, law, f'cd{j}', f'_xa{j}')})"
        if st is not None:
            S(f"Fs{j} = 0.0")
            _end_stop(S, j, st, L)
            e += f" + Fs{j}"
        line = f"tau{j} = J{j} * ({e})"
        law = P["jf"][j - 1]
        if law is not None:
            line += f" - ({_friction_expr(S, law, f'v{j}', f'_xj{j}')})"
        S(line)

    # force on the foot through the task Jacobian (closed-form planar chain)
    if P["has_foot"]:
        u1x, u1y, u2x, u2y, s, phx, phy = P["leg"]
        S(f"_c1 = _cos({_signed(s, 'q1')})")
        S(f"_s1 = _sin({_signed(s, 'q1')})")
        S(f"_c2 = _cos({_signed(s, 'q1 + q2')})")
        S(f"_s2 = _sin({_signed(s, 'q1 + q2')})")
        r1x = f"({_rot(S, '_c1', u1x, '_s1', -u1y)})"
        r1y = f"({_rot(S, '_s1', u1x, '_c1', u1y)})"
        S(f"r2x = {_rot(S, '_c2', u2x, '_s2', -u2y)}")
        S(f"r2y = {_rot(S, '_s2', u2x, '_c2', u2y)}")
        contact = P["contact"]
        has_fd = P["Fd_fn"] is not None or P["Fd_const"] != (0.0, 0.0)
        if P["Fd_fn"] is None:
            fdx, fdy = lit(P["Fd_const"][0]), lit(P["Fd_const"][1])
        else:
            fdx, fdy = "Fdx", "Fdy"
        if contact is not None:
            S(f"r1x = {r1x}")
            S(f"r1y = {r1y}")
            S(f"j11 = {_signed(-s, 'r1y + r2y')}")
            S(f"j12 = {_signed(-s, 'r2y')}")
            S(f"j21 = {_signed(s, 'r1x + r2x')}")
            S(f"j22 = {_signed(s, 'r2x')}")
            phx, phy = P["leg"][5], P["leg"][6]
            S(f"Fcx, Fcy, pen = {S.obj('_contact', contact.force_scalar)}("
              f"{lit(phx)} + r1x + r2x, {lit(phy)} + r1y + r2y, j11 * v1 + j12 * v2, "
              f"j21 * v1 + j22 * v2)")
            if has_fd:
                S(f"Fx = {fdx} + Fcx")
                S(f"Fy = {fdy} + Fcy")
            else:                      # no foot load: 0.0 + F_c
                S("Fx = Fcx")
                S("Fy = Fcy")
            S("tau1 += j11 * Fx + j21 * Fy")
            S("tau2 += j12 * Fx + j22 * Fy")
        else:                          # no contact: F = F_d + 0.0
            S(f"tau1 += {_signed(-s, f'{r1y} + r2y')} * {fdx} + "
              f"{_signed(s, f'{r1x} + r2x')} * {fdy}")
            S(f"tau2 += {_signed(-s, 'r2y')} * {fdx} + {_signed(s, 'r2x')} * {fdy}")

    S("_qm[0] = q1")
    S("_qm[1] = q2")
    S("_vm[0] = v1")
    S("_vm[1] = v2")
    S("_tm[0] = tau1")
    S("_tm[1] = tau2")
    S("a0, a1 = _aba(_model, _data, _qb, _vb, _tb).tolist()")

    # pressure dynamics, eq. 3.6: P1_dot = beta / V1 (-A1 c_dot - q_L + Q1) + w1, ...
    beta = P["beta"]
    rates = {}
    w = P["w_fn"] is not None
    for j in (1, 2):
        A1, A2, V01, V02 = cyl[6 * (j - 1): 6 * (j - 1) + 4]
        dl = val[4 * (j - 1) + 3]
        rates[1, j] = (f"{lit(beta)} / ({lit(V01)} + {lit(A1)} * _y{j}) * ({lit(-A1)} * cd{j} - "
                       f"qL{j} + _ku{j} * {_root_expr(f'da{j}', dl, S)})"
                       + (f" + w1{j}" if w else ""))
        rates[2, j] = (f"{lit(beta)} / ({lit(V02)} - {lit(A2)} * _y{j}) * ({lit(A2)} * cd{j} + "
                       f"qL{j} - _ku{j} * {_root_expr(f'db{j}', dl, S)})"
                       + (f" + w2{j}" if w else ""))
    S("return (v1, v2, a0, a1,")
    S(f"        {rates[1, 1]},")
    S(f"        {rates[1, 2]},")
    S(f"        {rates[2, 1]},")
    S(f"        {rates[2, 2]})")


def _body(S: _Src, P: dict, truth: bool) -> None:
    """The right-hand side (or, with ``truth``, the true signals) of one plant, as code, with
    every term of the reference (bit-identical to it)."""
    lit = S.lit
    _clip_and_mounting(S, P)
    mc = P["mc"]

    # chamber volumes (cylinder.py)
    cyl = P["cyl"]
    for j in (1, 2):
        A1, A2, V01, V02, xr, _L = cyl[6 * (j - 1): 6 * j]
        S(f"xp{j} = c{j} - {lit(mc[5 * (j - 1) + 4])}")
        S(f"_y = xp{j} - {lit(xr)}")
        S(f"V1{j} = {lit(V01)} + {lit(A1)} * _y")
        S(f"V2{j} = {lit(V02)} - {lit(A2)} * _y")

    # valve flows, eq. 3.8 (signed root)
    val = P["val"]
    for j in (1, 2):
        k, Ps, Pr, dl = val[4 * (j - 1): 4 * j]
        S(f"_ku = {lit(k)} * u{j}")
        S(f"if u{j} >= 0.0:")
        S(f"    da = {lit(Ps)} - p1{j}")
        S(f"    db = p2{j} - {lit(Pr)}")
        S("else:")
        S(f"    da = p1{j} - {lit(Pr)}")
        S(f"    db = {lit(Ps)} - p2{j}")
        if dl > 0.0:
            S(f"Q1{j} = _ku * (da / _sqrt(_sqrt(da * da + {lit(dl)})))")
            S(f"Q2{j} = _ku * (db / _sqrt(_sqrt(db * db + {lit(dl)})))")
        else:
            S(f"Q1{j} = _ku * (_sqrt(da) if da >= 0.0 else -_sqrt(-da))")
            S(f"Q2{j} = _ku * (_sqrt(db) if db >= 0.0 else -_sqrt(-db))")

    _signals(S, P)
    for j, (fn, c) in enumerate(P["leak"], start=1):
        if fn is None:
            S(f"Ct{j} = {lit(c)}")
    if P["w_fn"] is None:
        S("w11 = w12 = w21 = w22 = 0.0")
    if P["Fd_fn"] is None:
        S(f"Fdx = {lit(P['Fd_const'][0])}")
        S(f"Fdy = {lit(P['Fd_const'][1])}")

    # internal leakage, eq. 3.7
    for j, C0 in ((1, P["C0"][0]), (2, P["C0"][1])):
        S(f"dP{j} = p1{j} - p2{j}")
        S(f"qL{j} = {lit(C0)} * dP{j} + (Ct{j} * _sqrt(dP{j}) if dP{j} >= 0.0 else "
          f"-Ct{j} * _sqrt(-dP{j}))")

    # pressure dynamics, eq. 3.6
    beta = P["beta"]
    for j in (1, 2):
        A1, A2 = cyl[6 * (j - 1)], cyl[6 * (j - 1) + 1]
        S(f"P1{j}d = {lit(beta)} / V1{j} * ({lit(-A1)} * cd{j} - qL{j} + Q1{j}) + w1{j}")
        S(f"P2{j}d = {lit(beta)} / V2{j} * ({lit(A2)} * cd{j} + qL{j} - Q2{j}) + w2{j}")

    # cylinder forces: hydraulic - friction + end stop; joint friction
    st = P["stops"]
    for j in (1, 2):
        A1, A2, _V1, _V2, _xr, L = cyl[6 * (j - 1): 6 * j]
        S(f"x3{j} = {lit(A1)} * p1{j} - {lit(A2)} * p2{j}")
        law = P["cf"][j - 1]
        if law is not None:
            S(f"Fa{j} = {_friction_expr(S, law, f'cd{j}', '_x')}")
        else:
            S(f"Fa{j} = 0.0")
        S(f"Fs{j} = 0.0")
        if st is not None:
            _end_stop(S, j, st, L)
        law = P["jf"][j - 1]
        if law is not None:
            S(f"tf{j} = {_friction_expr(S, law, f'v{j}', '_x')}")
        else:
            S(f"tf{j} = 0.0")
    for j in (1, 2):
        S(f"tau{j} = J{j} * (x3{j} - Fa{j} + Fs{j}) - tf{j}")

    # force on the foot through the task Jacobian (closed-form planar chain)
    contact = P["contact"]
    S("Fcx = Fcy = 0.0")
    S("pen = 0.0")
    if P["has_foot"]:
        u1x, u1y, u2x, u2y, s, phx, phy = P["leg"]
        S(f"_a = {_signed(s, 'q1')}")
        S("cs = _cos(_a)")
        S("sn = _sin(_a)")
        S(f"r1x = cs * {lit(u1x)} - sn * {lit(u1y)}")
        S(f"r1y = sn * {lit(u1x)} + cs * {lit(u1y)}")
        S(f"_a = {_signed(s, 'q1 + q2')}")
        S("cs = _cos(_a)")
        S("sn = _sin(_a)")
        S(f"r2x = cs * {lit(u2x)} - sn * {lit(u2y)}")
        S(f"r2y = sn * {lit(u2x)} + cs * {lit(u2y)}")
        S(f"j11 = {_signed(-s, 'r1y + r2y')}")
        S(f"j12 = {_signed(-s, 'r2y')}")
        S(f"j21 = {_signed(s, 'r1x + r2x')}")
        S(f"j22 = {_signed(s, 'r2x')}")
        if contact is not None:
            S(f"Fcx, Fcy, pen = {S.obj('_contact', contact.force_scalar)}("
              f"{lit(phx)} + r1x + r2x, {lit(phy)} + r1y + r2y, j11 * v1 + j12 * v2, "
              f"j21 * v1 + j22 * v2)")
        S("Fx = Fdx + Fcx")
        S("Fy = Fdy + Fcy")
        S("tau1 += j11 * Fx + j21 * Fy")
        S("tau2 += j12 * Fx + j22 * Fy")

    if not truth:
        S("_qm[0] = q1")
        S("_qm[1] = q2")
        S("_vm[0] = v1")
        S("_vm[1] = v2")
        S("_tm[0] = tau1")
        S("_tm[1] = tau2")
        S("a0, a1 = _aba(_model, _data, _qb, _vb, _tb).tolist()")
        S("return (v1, v2, a0, a1, P11d, P12d, P21d, P22d)")
        return

    # the true signals (the reference's _detail branch and HydraulicLeg.truth)
    for j in (1, 2):
        A1, A2 = cyl[6 * (j - 1)], cyl[6 * (j - 1) + 1]
        k, Ps, Pr, _dl = val[4 * (j - 1): 4 * j]
        C0 = P["C0"][j - 1]
        S(f"g1 = {lit(A1 * beta)} / V1{j}")
        S(f"g2 = {lit(A2 * beta)} / V2{j}")
        S(f"xd{j} = {lit(A1)} * P1{j}d - {lit(A2)} * P2{j}d")
        # R = sqrt(max(., 0.0)) written out (same result, NaN and -0.0 included)
        S(f"if u{j} >= 0.0:")
        S(f"    ra = {lit(Ps)} - p1{j}")
        S(f"    rb = p2{j} - {lit(Pr)}")
        S("else:")
        S(f"    ra = p1{j} - {lit(Pr)}")
        S(f"    rb = {lit(Ps)} - p2{j}")
        S("R1 = _sqrt(0.0 if 0.0 > ra else ra)")
        S("R2 = _sqrt(0.0 if 0.0 > rb else rb)")
        S(f"f1u = (g1 * R1 + g2 * R2) * {lit(k)} * u{j}")
        S(f"f2 = g1 * ({lit(A1)} * cd{j} + {lit(C0)} * dP{j}) + "
          f"g2 * ({lit(A2)} * cd{j} + {lit(C0)} * dP{j})")
        S(f"ff{j} = xd{j} - f1u + f2")
        S(f"te{j} = tau{j} - J{j} * (x3{j} - Fa{j} + Fs{j}) + tf{j}")
    S("return (Fdx, Fdy, Fcx, Fcy, Fdx + Fcx, Fdy + Fcy, pen, Ct1, Ct2, w11, w12, w21, w22, "
      "x31, x32, Fa1, Fa2, Fs1, Fs2, te1, te2, "
      "J1 * (Fa1 - Fs1) + tf1 - te1, J2 * (Fa2 - Fs2) + tf2 - te2, "
      f"xd1, xd2, ff1, ff2, {lit(cyl[0])} * w11 - {lit(cyl[1])} * w21, "
      f"{lit(cyl[6])} * w12 - {lit(cyl[7])} * w22)")


def _load_cell_body(S: _Src, P: dict) -> None:
    """The load-cell forces x3 - F_a (+ F_stop beyond a stop) of HydraulicLeg._load_cell."""
    lit = S.lit
    mc, cyl, st = P["mc"], P["cyl"], P["stops"]
    S("q1, q2, v1, v2, p11, p12, p21, p22 = x")
    for j in (1, 2):
        sa, ab, th0, sg, cm = mc[5 * (j - 1): 5 * j]
        A1, A2, _V1, _V2, _xr, L = cyl[6 * (j - 1): 6 * j]
        S(f"th = {lit(th0)} {'+' if sg > 0 else '-'} q{j}")
        S(f"c = _sqrt({lit(sa)} - {lit(2.0 * ab)} * _cos(th))")
        S(f"cd = {lit(sg * ab)} * _sin(th) / c * v{j}")
        law = P["cf"][j - 1]
        if law is not None:
            S(f"F{j} = {lit(A1)} * p1{j} - {lit(A2)} * p2{j} - "
              f"({_friction_expr(S, law, 'cd', '_x')})")
        else:       # x - 0.0 is exactly x
            S(f"F{j} = {lit(A1)} * p1{j} - {lit(A2)} * p2{j}")
        if st is not None:
            k_st, d_st = st[2 * (j - 1)], st[2 * (j - 1) + 1]
            S(f"xp = c - {lit(cm)}")
            S("if xp < 0.0:")
            S(f"    _f = {lit(-k_st)} * xp - {lit(d_st)} * cd")
            S(f"    F{j} += 0.0 if 0.0 > _f else _f")
            S(f"elif xp > {lit(L)}:")
            S(f"    _f = {lit(-k_st)} * (xp - {lit(L)}) - {lit(d_st)} * cd")
            S(f"    F{j} += 0.0 if 0.0 < _f else _f")
    S("return F1, F2")


def build_fast_paths(P: dict, *, full: bool = False):
    """Compile ``(deriv_floats, truth_floats, load_cell_floats, source)`` for one plant's
    parameters ``P`` (the dict HydraulicLeg._fast_params() gives). The first two share one
    time-signal cache; ``deriv_floats`` uses the ``pin.aba`` buffers ``P["qb"]``, ...
    ``load_cell_floats(x)`` -> (F_1, F_2) is HydraulicLeg._load_cell."""
    ns = {"_sqrt": math.sqrt, "_sin": math.sin, "_cos": math.cos, "_tanh": math.tanh,
          "_exp": math.exp, "_nan": math.nan, "_aba": pin.aba, "_model": P["model"],
          "_data": P["data"], "_qb": P["qb"], "_vb": P["vb"], "_tb": P["tb"],
          "_qm": memoryview(P["qb"]), "_vm": memoryview(P["vb"]), "_tm": memoryview(P["tb"])}
    sig = []
    for j, (fn, _c) in enumerate(P["leak"], start=1):
        if fn is not None:
            sig.append(f"Ct{j}")
    if P["w_fn"] is not None:
        sig += ["w11", "w12", "w21", "w22"]
    if P["Fd_fn"] is not None:
        sig += ["Fdx", "Fdy"]
    P = dict(P, sig_vars=sig)
    cells = ["_sig_t"] + [f"_s_{v}" for v in sig] if sig else []

    parts = []
    for fname, truth in (("deriv_floats", False), ("truth_floats", True)):
        S = _Src(ns)
        if truth or full:
            _body(S, P, truth)
        else:
            _body_fast(S, P)
        head = f"    def {fname}(t, x, u):\n"
        if cells:
            head += f"        nonlocal {', '.join(cells)}\n"
        parts.append(head + "\n".join("    " + line for line in S.lines))
    S = _Src(ns)
    _load_cell_body(S, P)
    parts.append("    def load_cell_floats(x):\n" + "\n".join("    " + line for line in S.lines))
    init = "".join(f"    {c} = _nan\n" for c in cells)
    src = ("def _make():\n" + init + "\n".join(parts)
           + "\n    return deriv_floats, truth_floats, load_cell_floats\n")
    exec(compile(src, "<hydrobs HydraulicLeg generated hot path>", "exec"), ns)
    deriv_floats, truth_floats, load_cell_floats = ns["_make"]()
    return deriv_floats, truth_floats, load_cell_floats, src


__all__ = ["build_fast_paths", "TRUTH_LAYOUT"]
