"""A census of bad inputs to hydrobs's public API and CLI, each classified as a user meets it.

Every entry is one wrong value handed to one public entry point (a constructor, a function, a
file, a CLI option), grouped in the categories of a probe: numbers given as bools or strings,
non-finite or out-of-range numbers, shapes, unknown names, physical start states, URDF models,
run files and the command line. :func:`classify` runs an entry and says

* ``clear``: a :class:`hydrobs.errors.HydrobsError` (for the CLI: exit code 2 and one line on
  stderr, no traceback) whose message names the bad value, and, for a simulation, no controller
  tick ran;
* ``obscure``: another exception, a message that does not name the value, a traceback, or a
  simulation that started;
* ``silent``: nothing refused the value.

``tests/test_bad_input_census.py`` asserts that every entry is clear; ``python
tests/bad_input_census.py`` prints the counts per category as JSON (the figure the issue asks
for, against its 106 probes).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hydrobs.sim import Controller

BAR = 1e5


@dataclass(frozen=True)
class Probe:
    category: str
    name: str
    call: Callable            # call(ctx) -> None; raises when refused
    needle: str               # text the message must contain (the bad value as shown)
    cli: bool = False         # call returns (exit_code, stderr)
    also: tuple = ()          # other exception types that are a clear refusal here


class Ctx:
    """Shared, lazily built fixtures (robots, plants, a saved run, a temp folder)."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = Path(tmp)
        self._cache: dict = {}

    def _get(self, key, build):
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    @property
    def ur5(self):
        import hydrobs
        return self._get("ur5", lambda: hydrobs.load_robot("ur5"))

    @property
    def leg_robot(self):
        import hydrobs
        return self._get("leg", lambda: hydrobs.load_robot("hyq_leg"))

    @property
    def leg(self):
        from hydrobs.plants import HydraulicLeg
        return self._get("legp", lambda: HydraulicLeg(self.leg_robot))

    @property
    def arm(self):
        from hydrobs.plants import TorqueDrivenArm
        return self._get("arm", lambda: TorqueDrivenArm(self.ur5))

    @property
    def leg_urdf_text(self) -> str:
        from hydrobs.robot import robots_dir
        return (robots_dir() / "hyq_leg" / "hyq_leg.urdf").read_text()

    def urdf(self, name: str, edit: Callable[[str], str]) -> str:
        p = self.tmp / f"{name}.urdf"
        p.write_text(edit(self.leg_urdf_text))
        return str(p)

    @property
    def run_file(self) -> Path:
        return self._get("run", self._save_run)

    def _save_run(self) -> Path:
        from hydrobs.sim import simulate
        res = simulate(self.arm, Still(self.ur5.model.nv), t_end=0.01,
                       x0=np.zeros(2 * self.ur5.model.nv))
        p = self.tmp / "good.npz"
        res.save(p)
        return p


class Still(Controller):
    """A controller giving zero input that counts its ticks (0 after a refused start)."""

    dt = 1e-3

    def __init__(self, n: int) -> None:
        self.n = n
        self.ticks = 0

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        self.ticks += 1
        return np.zeros(self.n), {}


def _sim(ctx: Ctx, *, plant=None, **kw):
    """``simulate`` on the UR5 arm with one keyword changed; a refused start runs no tick."""
    from hydrobs.sim import simulate
    plant = plant if plant is not None else ctx.arm
    n = plant.robot.model.nv if hasattr(plant, "robot") else ctx.ur5.model.nv
    c = Still(n)
    args = dict(t_end=0.01, x0=np.zeros(2 * ctx.ur5.model.nv))
    args.update(kw)
    try:
        simulate(plant, c, **args)
    finally:
        if c.ticks:
            raise AssertionError(f"the simulation started: {c.ticks} controller ticks ran")


def _leg_sim(ctx: Ctx, x0_edit: Callable[[np.ndarray, object], None], plant=None):
    leg = plant or ctx.leg
    x0 = np.array(leg.static_state(np.array([0.6, 1.2])), dtype=float)
    x0_edit(x0, leg)
    _sim(ctx, plant=leg, x0=x0)


def _cli(argv: list[str]) -> tuple[int, str]:
    from hydrobs import cli
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 2
    return int(rc), err.getvalue()


def _probes() -> list[Probe]:
    P = Probe
    from hydrobs import estimation as est
    from hydrobs import sim
    from hydrobs.timesignals import Onset
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    from hydrobs.actuators import (Cylinder, Fluid, ServoValve, SimscapeFriction,
                                   TanhViscousFriction, hyq_actuators, hyq_valve)
    from hydrobs.plants import JointFriction, TorqueDrivenArm
    out: list[Probe] = []
    add = out.append

    # ----------------------------------------------------------- simulate's arguments
    for label, kw, needle in [
        ("t_end=True", {"t_end": True}, "True"),
        ("t_end='1'", {"t_end": "1"}, "'1'"),
        ("t_end=-1", {"t_end": -1.0}, "-1"),
        ("t_end=nan", {"t_end": math.nan}, "nan"),
        ("t_end=inf", {"t_end": math.inf}, "inf"),
        ("dt_plant=0", {"dt_plant": 0.0}, "dt_plant"),
        ("dt_plant=True", {"dt_plant": True}, "True"),
        ("dt_ctrl=-1e-3", {"dt_ctrl": -1e-3}, "-0.001"),
        ("dt_ctrl not a multiple of dt_plant", {"dt_ctrl": 1.5e-4}, "0.00015"),
        ("x0 wrong length", {"x0": np.zeros(3)}, "(3,)"),
        ("x0 with NaN", {"x0": np.r_[np.nan, np.zeros(11)]}, "nan"),
        ("x0 a string", {"x0": "zeros"}, "zeros"),
    ]:
        add(P("simulate", label, lambda c, kw=kw: _sim(c, **kw), needle))

    # ----------------------------------------------------------- observers: numbers
    def eso(c, **kw):
        a = dict(omega=150.0, dt=1e-3)
        a.update(kw)
        est.ESO(c.ur5, **a)

    def esmo(c, **kw):
        a = dict(omega=150.0, eta=1.0, dt=1e-3)
        a.update(kw)
        est.ESMO(c.ur5, **a)

    def smo(c, **kw):
        a = dict(omega=150.0, eta=1.0, dt=1e-3)
        a.update(kw)
        est.SMO(c.ur5, **a)

    def levant(c, **kw):
        a = dict(L=10.0, dt=1e-3)
        a.update(kw)
        est.LevantDifferentiator(**a)

    def matched(c, **kw):
        a = dict(omega=100.0, dt=1e-3, n=2)
        a.update(kw)
        est.MatchedDisturbanceObserver(**a)

    def momentum(c, **kw):
        a = dict(K_O=[50.0] * 6, dt=1e-3)
        a.update(kw)
        est.MomentumObserver(c.ur5, **a)

    for obs, fn, cases in [
        ("ESO", eso, [("omega", True, "True"), ("omega", "150", "'150'"), ("omega", -1.0, "-1"),
                      ("omega", 0.0, "omega"), ("omega", math.nan, "nan"), ("dt", 0.0, "dt"),
                      ("dt", "1e-3", "'1e-3'"), ("method", "rk5", "'rk5'"),
                      ("omega", 1e4, "10000")]),
        ("ESMO", esmo, [("omega", True, "True"), ("eta", -1.0, "-1"), ("eps", -0.1, "-0.1"),
                        ("dt", None, "dt"), ("eta", "1", "'1'"), ("method", "zoh2", "'zoh2'")]),
        ("SMO", smo, [("eta", True, "True"), ("tau_f", -1.0, "-1"), ("dt", 0.0, "dt"),
                      ("omega", "150", "'150'")]),
        ("LevantDifferentiator", levant, [("L", -1.0, "-1"), ("order", 0, "0"),
                                          ("order", 9, "9"), ("order", True, "True"),
                                          ("lambdas", (1.1,), "(1.1,)"), ("dt", 0.0, "dt"),
                                          ("method", "x", "'x'"), ("order", 1.5, "1.5")]),
        ("MatchedDisturbanceObserver", matched, [("n", 0, "0"), ("n", True, "True"),
                                                 ("n", 2.5, "2.5"), ("omega", 1e5, "100000"),
                                                 ("omega", "100", "'100'")]),
        ("MomentumObserver", momentum, [("K_O", [-1.0] * 6, "-1"), ("K_O", [50.0] * 3, "3"),
                                        ("K_O", "50", "'50'"), ("dt", -1e-3, "-0.001")]),
    ]:
        for arg, val, needle in cases:
            add(P(f"observer {obs}", f"{arg}={val!r}",
                  lambda c, fn=fn, arg=arg, val=val: fn(c, **{arg: val}), needle))
    add(P("observer ESMO", "ESMO(ur5, 150., 1.0, 1e-3) positional",
          lambda c: est.ESMO(c.ur5, 150.0, 1.0, 1e-3), "positional", also=(TypeError,)))

    # ----------------------------------------------------------- integrators and metrics
    add(P("integrators", "RK4(dt=0)", lambda c: sim.RK4(dt=0.0), "dt"))
    add(P("integrators", "RK4(dt=True)", lambda c: sim.RK4(dt=True), "True"))
    add(P("integrators", "DormandPrince54(rtol=0)", lambda c: sim.DormandPrince54(rtol=0.0),
          "rtol"))
    add(P("integrators", "DormandPrince54(atol=-1)", lambda c: sim.DormandPrince54(atol=-1.0),
          "-1"))
    add(P("integrators", "DormandPrince54(max_steps=0)",
          lambda c: sim.DormandPrince54(max_steps=0), "max_steps"))
    add(P("integrators", "DormandPrince54(h_max=-1)",
          lambda c: sim.DormandPrince54(h_max=-1.0), "-1"))
    t = np.linspace(0.0, 1.0, 11)
    add(P("metrics", "error_metrics window reversed",
          lambda c: sim.error_metrics(t, t, window=(0.8, 0.2)), "0.8"))
    add(P("metrics", "error_metrics e shorter than t",
          lambda c: sim.error_metrics(t, t[:5]), "5"))
    add(P("metrics", "error_metrics scale=0", lambda c: sim.error_metrics(t, t, scale=0.0),
          "scale"))
    add(P("metrics", "time_to_band band=-0.05",
          lambda c: sim.time_to_band(t, t, 1.0, band=-0.05), "-0.05"))
    add(P("metrics", "first_crossing direction='sideways'",
          lambda c: sim.first_crossing(t, t, 0.5, direction="sideways"), "'sideways'"))
    add(P("metrics", "run_health clamp_share_limit=2",
          lambda c: sim.run_health(sim.SimResult.load(c.run_file), clamp_share_limit=2.0), "2"))

    # ----------------------------------------------------------- robots and URDF files
    import hydrobs
    add(P("robot", "unknown robot name", lambda c: hydrobs.load_robot("no_such_robot"),
          "no_such_robot"))
    add(P("robot", "missing URDF path",
          lambda c: hydrobs.load_robot(str(c.tmp / "missing.urdf")), "missing.urdf"))
    add(P("robot", "load_robot(123)", lambda c: hydrobs.load_robot(123), "123"))
    add(P("robot", "mimic='bogus'", lambda c: hydrobs.load_robot("ur5", mimic="bogus"),
          "'bogus'"))
    add(P("robot", "task_frame='nope'", lambda c: hydrobs.load_robot("ur5", task_frame="nope"),
          "nope"))

    def _kfe(src):
        i = src.index('<joint name="kfe"')
        return i, src.index("</joint>", i)

    def mimic(src):
        _, j = _kfe(src)
        return src[:j] + '<mimic joint="hfe"/>\n' + src[j:]

    def zero_axis(src):
        i, j = _kfe(src)
        return src[:i] + src[i:j].replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>') + src[j:]

    def typo(src):
        return src.replace("</robot>", "</robt>")

    def bad_limit(src):
        i, j = _kfe(src)
        return src[:i] + src[i:j].replace('lower="', 'lower="abc', 1) + src[j:]
    add(P("URDF", "<mimic> joint", lambda c: hydrobs.load_robot(c.urdf("mimic", mimic)),
          "kfe"))
    add(P("URDF", "zero joint axis", lambda c: hydrobs.load_robot(c.urdf("axis", zero_axis)),
          "kfe"))
    add(P("URDF", "XML typo", lambda c: hydrobs.load_robot(c.urdf("typo", typo)), "line 9"))
    add(P("URDF", "not a number in a limit",
          lambda c: hydrobs.load_robot(c.urdf("limit", bad_limit)), "abc"))

    # ----------------------------------------------------------- plants
    add(P("plant TorqueDrivenArm", "tau_limit negative",
          lambda c: TorqueDrivenArm(c.ur5, tau_limit=[-1.0] * 6), "-1"))
    add(P("plant TorqueDrivenArm", "tau_limit wrong length",
          lambda c: TorqueDrivenArm(c.ur5, tau_limit=[1.0] * 2), "2"))
    add(P("plant TorqueDrivenArm", "measure_velocity='yes'",
          lambda c: TorqueDrivenArm(c.ur5, measure_velocity="yes"), "'yes'"))
    add(P("plant JointFriction", "viscous negative",
          lambda c: JointFriction(viscous=-1.0), "-1"))
    add(P("plant JointFriction", "v_s=0", lambda c: JointFriction(v_s=0.0), "v_s"))
    add(P("plant JointFriction", "coulomb='1'", lambda c: JointFriction(coulomb="1"), "'1'"))

    add(P("start state HydraulicLeg", "P1 = -500 bar",
          lambda c: _leg_sim(c, lambda x, leg: _set_state(x, leg, "P1", -500 * BAR)), "-500"))
    add(P("start state HydraulicLeg", "P2 above the supply",
          lambda c: _leg_sim(c, lambda x, leg: _set_state(x, leg, "P2", 1000 * BAR)), "1000"))
    add(P("start state HydraulicLeg", "knee angle far outside its limits",
          lambda c: _leg_sim(c, lambda x, leg: _set_state(x, leg, "q", 3.0, joint=1)), "3"))
    add(P("start state HydraulicLeg", "velocity NaN",
          lambda c: _leg_sim(c, lambda x, leg: _set_state(x, leg, "v", math.nan)), "nan"))
    add(P("plant HydraulicLeg", "foot_force returns NaN",
          lambda c: _leg_foot(c, lambda t: np.array([math.nan, 0.0])), "foot_force"))
    add(P("plant HydraulicLeg", "foot_force of wrong shape",
          lambda c: _leg_foot(c, lambda t: np.zeros(5)), "(5,)"))

    # ----------------------------------------------------------- actuator parameters
    add(P("timesignals", "Onset t_on=-1",
          lambda c: Onset(1e-12, t_on=-1.0), "-1"))
    add(P("plant HydraulicLeg", "leakage Onset amplitude=-1e-12",
          lambda c: HydraulicLeg(c.leg_robot, leakage=(Onset(-1e-12, t_on=1.0), None)), "-1e-12"))
    add(P("timesignals", "Onset rate=0",
          lambda c: Onset(1e-12, t_on=1.0, rate=0.0), "rate"))
    add(P("actuators", "Cylinder A1=0",
          lambda c: Cylinder(A1=0.0, A2=1e-4, V01=1e-5, V02=1e-5, stroke=0.1), "A1"))
    add(P("actuators", "Cylinder stroke=-0.1",
          lambda c: Cylinder(A1=2e-4, A2=1e-4, V01=1e-5, V02=1e-5, stroke=-0.1), "-0.1"))
    add(P("actuators", "Cylinder A1='2e-4'",
          lambda c: Cylinder(A1="2e-4", A2=1e-4, V01=1e-5, V02=1e-5, stroke=0.1), "'2e-4'"))
    add(P("actuators", "ServoValve P_s below P_r",
          lambda c: ServoValve(k_q=1e-8, k_u=1.0, P_s=1e5, P_r=2e5), "100000"))
    add(P("actuators", "ServoValve u_max=0",
          lambda c: ServoValve(k_q=1e-8, k_u=1.0, P_s=200e5, P_r=1e5, u_max=0.0), "u_max"))
    add(P("actuators", "Fluid beta_e=0", lambda c: Fluid(beta_e=0.0), "beta_e"))
    add(P("actuators", "Fluid beta_e=True", lambda c: Fluid(beta_e=True), "True"))
    add(P("actuators", "TanhViscousFriction v_s=0",
          lambda c: TanhViscousFriction(d_c=1.0, d_v=1.0, v_s=0.0), "v_s"))
    add(P("actuators", "SimscapeFriction F_brk below F_c",
          lambda c: SimscapeFriction(F_brk=1.0, F_c=2.0, f_v=1.0, v_brk=0.1), "F_brk"))
    add(P("actuators", "hyq_actuators(chapter=6)", lambda c: hyq_actuators(chapter=6), "6"))
    add(P("actuators", "hyq_valve(chapter='3')", lambda c: hyq_valve(chapter="3"), "'3'"))

    # ----------------------------------------------------------- controllers
    from hydrobs.control.admittance_filter import AdmittanceFilter, AdmittanceParams
    from hydrobs.control.backstepping_ftc import BacksteppingFTC, BacksteppingFTCGains
    from hydrobs.control.contouring_blf import ContouringGains, PrescribedBound
    add(P("controller FTC", "gains k_1=0", lambda c: BacksteppingFTCGains(k_1=0.0), "k_1"))
    add(P("controller FTC", "Gamma=True", lambda c: BacksteppingFTCGains(Gamma=True), "True"))
    add(P("controller FTC", "mode='PID'",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), lambda t: None, mode="PID"),
          "'PID'"))
    add(P("controller FTC", "reference not callable",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), [0.0, 0.0]), "reference"))
    add(P("controller FTC", "dt=0",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), _ftc_ref, dt=0.0), "dt"))
    add(P("controller FTC", "velocity_source='radar'",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), _ftc_ref, rho=[1e9, 1e9],
                                    velocity_source="radar"), "'radar'"))
    add(P("controller FTC", "rho of wrong length",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), _ftc_ref, rho=[1.0] * 3),
          "(3,)"))
    add(P("controller FTC", "rho='1e9'",
          lambda c: BacksteppingFTC(c.leg_robot, hyq_actuators(), _ftc_ref, rho="1e9"),
          "'1e9'"))
    add(P("controller admittance", "M_d not positive definite",
          lambda c: AdmittanceParams(M_d=[-2.0, 2.0], C_d=[40.0, 40.0], K_d=[100.0, 100.0]),
          "M_d"))
    add(P("controller admittance", "C_d of another size",
          lambda c: AdmittanceParams(M_d=[2.0, 2.0], C_d=[40.0] * 3, K_d=[100.0, 100.0]),
          "C_d"))
    add(P("controller admittance", "AdmittanceFilter dt=0",
          lambda c: AdmittanceFilter(AdmittanceParams.thesis(), dt=0.0), "dt"))
    add(P("controller admittance", "AdmittanceFilter method='rk9'",
          lambda c: AdmittanceFilter(AdmittanceParams.thesis(), dt=1e-3, method="rk9"),
          "'rk9'"))
    add(P("controller contouring", "PrescribedBound k_0 < k_inf",
          lambda c: PrescribedBound(k_0=0.001, k_inf=0.005), "0.001"))
    add(P("controller contouring", "ContouringGains k1=-1",
          lambda c: ContouringGains(k1=-1.0), "-1"))
    add(P("controller contouring", "ContouringGains k2='150'",
          lambda c: ContouringGains(k2="150"), "'150'"))

    # ----------------------------------------------------------- run files
    def load(c, name, data: bytes):
        p = c.tmp / name
        p.write_bytes(data)
        sim.SimResult.load(p)

    add(P("run file", "a metrics.json handed to load",
          lambda c: load(c, "metrics.json", b'{"chapter": "ch3"}'), "metrics.json"))
    add(P("run file", "a truncated .npz",
          lambda c: load(c, "trunc.npz", c.run_file.read_bytes()[:200]), "trunc.npz"))
    add(P("run file", "missing file", lambda c: sim.SimResult.load(c.tmp / "nope.npz"),
          "nope.npz"))
    add(P("run file", "random bytes", lambda c: load(c, "rand.npz", bytes(range(256)) * 4),
          "rand.npz"))

    # ----------------------------------------------------------- command line
    def cli(argv):
        return lambda c: _cli([a.format(tmp=c.tmp, run=c.run_file) for a in argv])

    for label, argv, needle in [
        ("reproduce unknown chapter", ["reproduce", "ch9", "--out", "{tmp}/o"], "ch9"),
        ("reproduce --jobs 0", ["reproduce", "ch2", "--jobs", "0"], "0"),
        ("reproduce --jobs abc", ["reproduce", "ch2", "--jobs", "abc"], "abc"),
        ("reproduce --runs-hz -1", ["reproduce", "ch2", "--runs-hz", "-1"], "-1"),
        ("reproduce --runs-hz inf", ["reproduce", "ch2", "--runs-hz", "inf"], "inf"),
        ("reproduce --out is a regular file",
         ["reproduce", "ch2", "--quick", "--out", "{run}"], "good.npz"),
        ("play missing file", ["play", "{tmp}/none.npz"], "none.npz"),
        ("play metrics.json", ["play", "{tmp}/metrics.json"], "metrics.json"),
        ("play --speed 0", ["play", "{run}", "--speed", "0"], "0"),
        ("play --speed 1e-9", ["play", "{run}", "--speed", "1e-9"], "1e-09"),
        ("play --speed abc", ["play", "{run}", "--speed", "abc"], "abc"),
        ("play --port 70000", ["play", "{run}", "--port", "70000"], "70000"),
        ("play --host 8.8.8.8", ["play", "{run}", "--host", "8.8.8.8"], "8.8.8.8"),
        ("play --robot unknown", ["play", "{run}", "--robot", "no_robot",
                                  "--html", "{tmp}/x.html"], "no_robot"),
        ("sweep missing spec", ["sweep", "{tmp}/none.toml"], "none.toml"),
        ("unknown command", ["frobnicate"], "frobnicate"),
    ]:
        add(P("CLI", label, cli(argv), needle, cli=True))
    return out


def _set_state(x, leg, what, value, joint=0):
    n = leg.robot.model.nv
    lay = {"q": 0, "v": n, "P1": 2 * n, "P2": 3 * n}
    x[lay[what] + joint] = value


def _ftc_ref(t):
    z = np.zeros(2)
    return np.array([0.6, 1.2]), z, z, z


def _leg_foot(ctx, force):
    from hydrobs.plants import HydraulicLeg
    leg = HydraulicLeg(ctx.leg_robot, foot_force=force)
    _leg_sim(ctx, lambda x, p: None, plant=leg)


def classify(p: Probe, ctx: Ctx) -> tuple[str, str]:
    """``(verdict, what was seen)`` for one probe (module docstring)."""
    from hydrobs.errors import HydrobsError
    if p.cli:
        try:
            rc, err = p.call(ctx)
        except Exception as exc:        # noqa: BLE001 - an escaping exception is a traceback
            return "obscure", f"raised {type(exc).__name__}: {exc}"
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        if rc != 2:
            return ("silent" if rc == 0 else "obscure"), f"exit code {rc}: {err.strip()[-300:]}"
        if "Traceback" in err:
            return "obscure", "a traceback: " + err.strip()[-300:]
        text = " ".join(lines)
        if p.needle.lower() not in text.lower():
            return "obscure", f"exit 2 but the message does not name {p.needle!r}: {text}"
        return "clear", text
    try:
        p.call(ctx)
    except AssertionError as exc:
        return "obscure", str(exc)
    except (HydrobsError, FileNotFoundError, *p.also) as exc:  # a missing file: Python's own
        msg = str(exc)
        if p.needle.lower() not in msg.lower():
            return "obscure", f"{type(exc).__name__} not naming {p.needle!r}: {msg}"
        return "clear", f"{type(exc).__name__}: {msg}"
    except Exception as exc:            # noqa: BLE001 - the census records what escapes
        return "obscure", f"{type(exc).__name__}: {exc}"
    return "silent", "accepted"


def census(tmp: Path) -> dict:
    ctx = Ctx(tmp)
    rows = []
    for p in _probes():
        v, seen = classify(p, ctx)
        rows.append({"category": p.category, "probe": p.name, "verdict": v, "seen": seen})
    counts = {k: sum(r["verdict"] == k for r in rows) for k in ("clear", "obscure", "silent")}
    return {"probes": len(rows), **counts, "rows": rows}


if __name__ == "__main__":                    # pragma: no cover - a report, not a test
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        doc = census(Path(d))
    if "-v" in sys.argv:
        print(json.dumps(doc, indent=1))
    else:
        print(json.dumps({k: v for k, v in doc.items() if k != "rows"}))
        for r in doc["rows"]:
            if r["verdict"] != "clear":
                print(f"{r['verdict']:8s} {r['category']}: {r['probe']}: {r['seen'][:200]}")
