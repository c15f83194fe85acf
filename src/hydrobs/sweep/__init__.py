"""Sweeps and Monte Carlo studies: many runs, every result kept.

A sweep is a run builder (a chapter case, or any function ``params -> (plant, controller, x0,
simulation options)``), a parameter space (fixed values, grids, seeded random draws of named
distributions or a Latin hypercube) and the metrics to keep (functions of the
:class:`~hydrobs.sim.SimResult`; the chapter metrics come ready). The runs go to an executor
(serial, a pool of processes by default, or Dask distributed) and every finished run is one
row of a transactional SQLite store: parameters, seed, status ("ok", "diverged", "failed")
with its message and time, every metric flattened, wall time, hydrobs version and commit, the
path of the saved run if kept. A killed sweep keeps every row already stored; rerunning the
same spec resumes.

::

    from hydrobs.sweep import load_spec, run_sweep
    res = run_sweep(load_spec("examples/sweeps/ch3_robustness.toml"), executor="processes")
    df = res.store().to_dataframe()          # needs pandas

or ``hydrobs sweep examples/sweeps/ch3_robustness.toml``. Modules:

=============  ===========================================================================
module         role
=============  ===========================================================================
params         :class:`Param` (declared parameters with units and ranges), :class:`SpecError`
space          grids, distributions (uniform, normal, log-uniform, choice), LHS, seeds
builders       :class:`RunBuilder`, :func:`builder`, the chapter builders ch2, ch3, ch5
metrics        metric sets (basic, ch2, ch3, ch5) and flattening
spec           :class:`SweepSpec`, :func:`load_spec` (TOML), run hashes
worker         :func:`execute`: one run -> one record (the same in every executor)
executors      serial, processes, dask
store          :class:`Store` (SQLite), CSV / Parquet / DataFrame export
runner         :func:`run_sweep` (resume, contexts, progress, interrupts, manifest)
figures        distributions per group, heat maps with diverged/failed cells, quantiles,
               paired wins
cli            ``hydrobs sweep``
=============  ===========================================================================

``import hydrobs.sweep`` imports none of pinocchio, numba, matplotlib, dask, pandas or
pyarrow; each is imported where it is used, and a missing optional one is a one-line error
naming the extra (``pip install 'hydrobs[dask]'``, ``'hydrobs[parquet]'``).
"""

from __future__ import annotations

from .builders import BUILDERS, RunBuilder, RunSetup, builder, resolve_builder
from .params import Param, SpecError
from .runner import SweepInterrupted, SweepResult, make_report, run_sweep
from .space import Choice, LogUniform, Normal, Space, Uniform
from .spec import SweepSpec, load_spec
from .store import Store

__all__ = ["BUILDERS", "RunBuilder", "RunSetup", "builder", "resolve_builder", "Param",
           "SpecError", "SweepInterrupted", "SweepResult", "make_report", "run_sweep", "Choice",
           "LogUniform", "Normal", "Space", "Uniform", "SweepSpec", "load_spec", "Store"]
