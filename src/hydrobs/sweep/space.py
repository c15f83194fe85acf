"""Parameter spaces of a sweep: fixed values, grids, and seeded random draws.

A sweep's space has three parts, each naming parameters of the run builder (no name in two
parts):

* ``fixed``: one value per name, the same in every run;
* ``grid``: a list of values per name; every combination is run (the Cartesian product, in
  the order the names are given);
* ``random``: ``n`` draws of named distributions (:class:`Uniform`, :class:`Normal`,
  :class:`LogUniform`, :class:`Choice`), either independent (``method = "random"``) or a
  Latin hypercube (``method = "lhs"``, :class:`scipy.stats.qmc.LatinHypercube`).

Every draw is combined with every grid point: ``n`` draws x ``G`` grid points = ``n G`` runs,
enumerated draw by draw (point index ``i G + g``), so that the runs of one draw (for example
the three controllers on the same plant) finish close together and can be compared in pairs.

Random numbers, all from the one integer ``seed`` of the spec (numpy ``SeedSequence``):

* the draws: a ``(n, d)`` array of uniform numbers ``U`` from ``SeedSequence(seed,
  spawn_key=(0,))`` (independent: ``Generator.random``; LHS: the engine seeded with that
  generator), mapped through each distribution's inverse CDF (:meth:`Uniform.ppf` ...), column
  j for the j-th random name in the order given. With ``method = "random"`` the first ``n``
  rows do not depend on ``n``: growing ``n`` keeps the draws already run (and resume skips
  them); a Latin hypercube of another ``n`` is another design.
* each run's own seed (handed to the builder for its own randomness, e.g. sensor noise, and
  recorded in the store): the first 63 bits of ``SeedSequence(seed, spawn_key=(1, k))``, with
  ``k`` the draw index (``seed_per = "draw"``, default: the runs of one draw share their random
  numbers, common random numbers for paired comparisons) or the point index
  (``seed_per = "run"``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .params import Param, SpecError, check_value

__all__ = ["Uniform", "Normal", "LogUniform", "Choice", "Point", "Space", "distribution",
           "grid_values", "unit_samples", "run_seed", "DISTRIBUTIONS", "METHODS"]

METHODS = ("random", "lhs")


def _num(name: str, key: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise SpecError(f"{name}: {key} = {v!r} must be a finite number")
    return float(v)


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high]."""

    low: float
    high: float

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.low + u * (self.high - self.low)

    def bounds(self) -> tuple[float, float]:
        return self.low, self.high

    def to_dict(self) -> dict:
        return {"dist": "uniform", "low": self.low, "high": self.high}


@dataclass(frozen=True)
class LogUniform:
    """Log-uniform on [low, high], 0 < low < high: log x uniform."""

    low: float
    high: float

    def ppf(self, u: np.ndarray) -> np.ndarray:
        a, b = math.log(self.low), math.log(self.high)
        return np.exp(a + u * (b - a))

    def bounds(self) -> tuple[float, float]:
        return self.low, self.high

    def to_dict(self) -> dict:
        return {"dist": "loguniform", "low": self.low, "high": self.high}


@dataclass(frozen=True)
class Normal:
    """Normal(mean, std), optionally truncated to [low, high] (inverse-CDF sampling of the
    truncated law, so the draws stay inside)."""

    mean: float
    std: float
    low: float | None = None
    high: float | None = None

    def ppf(self, u: np.ndarray) -> np.ndarray:
        from scipy.special import ndtr, ndtri
        a = 0.0 if self.low is None else float(ndtr((self.low - self.mean) / self.std))
        b = 1.0 if self.high is None else float(ndtr((self.high - self.mean) / self.std))
        p = a + u * (b - a)
        x = self.mean + self.std * ndtri(np.clip(p, 1e-300, 1.0 - 1e-16))
        lo = -np.inf if self.low is None else self.low
        hi = np.inf if self.high is None else self.high
        return np.clip(x, lo, hi)

    def bounds(self) -> tuple[float, float]:
        lo = self.mean - 6.0 * self.std if self.low is None else self.low
        hi = self.mean + 6.0 * self.std if self.high is None else self.high
        return lo, hi

    def to_dict(self) -> dict:
        d = {"dist": "normal", "mean": self.mean, "std": self.std}
        if self.low is not None:
            d["low"] = self.low
        if self.high is not None:
            d["high"] = self.high
        return d


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each with probability 1/len(values)."""

    values: tuple

    def ppf(self, u: np.ndarray) -> np.ndarray:
        idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
        return np.array(self.values, dtype=object)[idx]

    def bounds(self):
        return None

    def to_dict(self) -> dict:
        return {"dist": "choice", "values": list(self.values)}


DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                 "normal": ("mean", "std", "low", "high"), "choice": ("values",)}


def distribution(name: str, spec: Any, p: Param | None):
    """A distribution object from its spec form (a Uniform/... object or a dict such as
    ``{"dist": "uniform", "low": 1, "high": 2}``), checked against the parameter ``p``."""
    if isinstance(spec, (Uniform, LogUniform, Normal, Choice)):
        spec = spec.to_dict()
    if not isinstance(spec, Mapping) or "dist" not in spec:
        raise SpecError(f"random parameter {name} = {spec!r} must be a table with 'dist' (one of "
                        f"{', '.join(DISTRIBUTIONS)}), e.g. {{ dist = \"uniform\", low = 1.0, "
                        f"high = 2.0 }}")
    kind = spec["dist"]
    if kind not in DISTRIBUTIONS:
        raise SpecError(f"random parameter {name}: dist = {kind!r} is not valid; use one of "
                        f"{', '.join(DISTRIBUTIONS)}")
    allowed = DISTRIBUTIONS[kind]
    for k in spec:
        if k != "dist" and k not in allowed:
            raise SpecError(f"random parameter {name}: key {k!r} is not valid for dist = "
                            f"{kind!r}; valid keys: {', '.join(allowed)}")
    for k in allowed:
        if k not in spec and not (kind == "normal" and k in ("low", "high")):
            raise SpecError(f"random parameter {name}: dist = {kind!r} needs {k!r} "
                            f"(keys: {', '.join(allowed)})")
    if kind == "choice":
        vals = spec["values"]
        if not isinstance(vals, (list, tuple)) or not vals:
            raise SpecError(f"random parameter {name}: values = {vals!r} must be a non-empty list")
        d = Choice(tuple(check_value(name, p, v, "random") if p else v for v in vals))
        return d
    if p is not None and not p.numeric:
        raise SpecError(f"random parameter {name} is a {p.kind} parameter; only numbers can be "
                        f"drawn from dist = {kind!r} (use dist = \"choice\" with values)")
    if kind in ("uniform", "loguniform"):
        lo, hi = _num(name, "low", spec["low"]), _num(name, "high", spec["high"])
        if not lo < hi:
            raise SpecError(f"random parameter {name}: low = {lo:g} must be below high = {hi:g}")
        if kind == "loguniform" and lo <= 0.0:
            raise SpecError(f"random parameter {name}: loguniform needs 0 < low, got low = {lo:g}")
        d = Uniform(lo, hi) if kind == "uniform" else LogUniform(lo, hi)
    else:
        mean, std = _num(name, "mean", spec["mean"]), _num(name, "std", spec["std"])
        if not std > 0.0:
            raise SpecError(f"random parameter {name}: std = {std:g} must be > 0")
        lo = None if spec.get("low") is None else _num(name, "low", spec["low"])
        hi = None if spec.get("high") is None else _num(name, "high", spec["high"])
        if lo is not None and hi is not None and not lo < hi:
            raise SpecError(f"random parameter {name}: low = {lo:g} must be below high = {hi:g}")
        d = Normal(mean, std, lo, hi)
    if p is not None:
        lo, hi = d.bounds()
        for v, which in ((lo, "lower"), (hi, "upper")):
            try:
                check_value(name, p, int(round(v)) if p.kind == "int" else v, "random")
            except SpecError:
                extra = (" (a normal's draws reach mean +- 6 std: truncate it with low/high)"
                         if kind == "normal" else "")
                raise SpecError(f"random parameter {name}: the {which} end {v:g} of "
                                f"{d.to_dict()} is outside the valid range {p.range_text()}"
                                f"{extra}") from None
    return d


def grid_values(name: str, spec: Any, p: Param | None) -> list:
    """The list of values of a grid parameter: a list, or ``{linspace = [a, b, n]}`` /
    ``{logspace = [a, b, n]}`` (``n`` values from a to b, evenly or geometrically spaced;
    a and b are the values themselves, not exponents)."""
    if isinstance(spec, Mapping):
        if len(spec) != 1 or next(iter(spec)) not in ("linspace", "logspace"):
            raise SpecError(f"grid parameter {name} = {dict(spec)!r}: give a list of values or "
                            f"{{ linspace = [a, b, n] }} / {{ logspace = [a, b, n] }}")
        key, arg = next(iter(spec.items()))
        if (not isinstance(arg, (list, tuple)) or len(arg) != 3 or isinstance(arg[2], bool)
                or not isinstance(arg[2], int) or arg[2] < 1):
            raise SpecError(f"grid parameter {name}: {key} = {arg!r} must be [a, b, n] with an "
                            f"integer n >= 1")
        a, b = _num(name, key, arg[0]), _num(name, key, arg[1])
        if key == "logspace":
            if a <= 0.0 or b <= 0.0:
                raise SpecError(f"grid parameter {name}: logspace needs a, b > 0, got {a:g}, {b:g}")
            vals = np.geomspace(a, b, arg[2]).tolist()
        else:
            vals = np.linspace(a, b, arg[2]).tolist()
        if p is not None and p.kind == "int":
            vals = sorted(set(int(round(v)) for v in vals))
    elif isinstance(spec, (list, tuple)):
        vals = list(spec)
        if not vals:
            raise SpecError(f"grid parameter {name} has no values; give a non-empty list")
    else:
        raise SpecError(f"grid parameter {name} = {spec!r} must be a list of values (a single "
                        f"value belongs in [parameters])")
    if p is not None:
        vals = [check_value(name, p, v, "grid") for v in vals]
    return vals


def unit_samples(n: int, d: int, method: str, seed: int) -> np.ndarray:
    """``(n, d)`` uniform numbers in [0, 1) for the draws (module docstring)."""
    if method not in METHODS:
        raise SpecError(f"random method = {method!r} is not valid; use one of {list(METHODS)}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
    if d == 0:
        return np.zeros((n, 0))
    if method == "random":
        return rng.random((n, d))
    from scipy.stats import qmc
    try:
        engine = qmc.LatinHypercube(d=d, rng=rng)
    except TypeError:          # scipy < 1.15 names it seed
        engine = qmc.LatinHypercube(d=d, seed=rng)
    return engine.random(n)


def run_seed(seed: int, k: int) -> int:
    """The 63-bit seed of draw (or run) ``k`` (module docstring)."""
    s = np.random.SeedSequence(seed, spawn_key=(1, int(k))).generate_state(1, np.uint64)[0]
    return int(s >> np.uint64(1))


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its index, draw, parameters (as the spec gave them, before the
    builder's defaults) and its own seed."""

    index: int
    draw: int
    params: dict
    seed: int


@dataclass
class Space:
    """fixed x grid x random (module docstring); build it with :meth:`from_spec`."""

    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    n: int = 1
    method: str = "random"
    seed: int = 0
    seed_per: str = "draw"

    @classmethod
    def from_spec(cls, table: Mapping[str, Param] | None, *, fixed=None, grid=None, random=None,
                  n: int | None = None, method: str = "random", seed: int = 0,
                  seed_per: str = "draw") -> "Space":
        """Check every name and value against the builder's parameter ``table`` (None: any
        name accepted, values unchecked) and return the space."""
        from .params import check_names
        fixed, grid, random = dict(fixed or {}), dict(grid or {}), dict(random or {})
        if table is not None:
            check_names(fixed, table, "[parameters]")
            check_names(grid, table, "[grid]")
            check_names(random, table, "[random]")
        seen: dict[str, str] = {}
        for part, names in (("[parameters]", fixed), ("[grid]", grid), ("[random]", random)):
            for nm in names:
                if nm in seen:
                    raise SpecError(f"parameter {nm!r} is set in both {seen[nm]} and {part}; set "
                                    f"it in one place")
                seen[nm] = part
        P = (lambda nm: table[nm]) if table is not None else (lambda nm: None)
        fixed_c = {k: (check_value(k, P(k), v, "[parameters]") if table is not None else v)
                   for k, v in fixed.items()}
        grid_c = {k: grid_values(k, v, P(k)) for k, v in grid.items()}
        rand_c = {k: distribution(k, v, P(k)) for k, v in random.items()}
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SpecError(f"seed = {seed!r} must be an integer >= 0")
        if seed_per not in ("draw", "run"):
            raise SpecError(f"seed_per = {seed_per!r} is not valid; use 'draw' or 'run'")
        if rand_c:
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise SpecError(f"[random] n = {n!r} must be an integer >= 1 (the number of "
                                f"draws)")
        elif n not in (None, 1):
            raise SpecError(f"[random] n = {n!r} is given but no parameter is drawn")
        if method not in METHODS:
            raise SpecError(f"[random] method = {method!r} is not valid; use one of "
                            f"{list(METHODS)}")
        return cls(fixed_c, grid_c, rand_c, int(n) if rand_c else 1, method, seed, seed_per)

    @property
    def n_grid(self) -> int:
        return int(np.prod([len(v) for v in self.grid.values()])) if self.grid else 1

    def __len__(self) -> int:
        return self.n * self.n_grid

    def draws(self) -> list[dict]:
        """The ``n`` draws of the random parameters, as dicts of plain Python numbers."""
        names = list(self.random)
        U = unit_samples(self.n, len(names), self.method, self.seed)
        cols = {nm: self.random[nm].ppf(U[:, j]) for j, nm in enumerate(names)}
        out = []
        for i in range(self.n):
            d = {}
            for nm in names:
                v = cols[nm][i]
                d[nm] = v.item() if hasattr(v, "item") else v
            out.append(d)
        return out

    def points(self, table: Mapping[str, Param] | None = None) -> list[Point]:
        """Every run of the space, draw by draw (module docstring). Int parameters of
        ``table`` drawn from a continuous distribution are rounded to the nearest integer."""
        combos = list(itertools.product(*self.grid.values())) if self.grid else [()]
        gnames = list(self.grid)
        pts = []
        for i, draw in enumerate(self.draws()):
            if table is not None:
                draw = {k: (int(round(v)) if table[k].kind == "int" and isinstance(v, float)
                            else v) for k, v in draw.items()}
            for g, combo in enumerate(combos):
                k = i * len(combos) + g
                params = {**self.fixed, **dict(zip(gnames, combo)), **draw}
                seed = run_seed(self.seed, i if self.seed_per == "draw" else k)
                pts.append(Point(k, i, params, seed))
        return pts

    def to_dict(self) -> dict:
        return {"fixed": self.fixed, "grid": self.grid,
                "random": {k: v.to_dict() for k, v in self.random.items()}, "n": self.n,
                "method": self.method, "seed": self.seed, "seed_per": self.seed_per}
