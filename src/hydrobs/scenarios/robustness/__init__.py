"""Robustness studies under real sensors, one module per chapter (``hydrobs reproduce <chapter>
--robustness``, :func:`hydrobs.scenarios.registry.with_robustness`).

Each study module gives ``jobs(quick) -> list[Job]`` (names ``robustness-*``; each job runs a
slice of the study's grid and returns its rows) and a report ``report(robustness_dir, results, *,
quick) -> dict`` in :mod:`hydrobs.report.chapters.robustness` (the chapter's ``CHAPTER`` names
them as ``robustness_jobs`` and, by reference, ``robustness_report``). Shared here: the
realistic sensor sets of the hydraulic leg and their sources.

Realistic sensors of the HyQ leg (what "a realistic sensor set" means in the studies):

===========  ==================================================================================
signal       sensor
===========  ==================================================================================
q [rad]      17-bit absolute encoder: 2^17 counts/rev, step 4.79e-5 rad (the resolution is the
             definition of the encoder class, not a reading)
P1, P2 [Pa]  pressure transducer 0..250 bar, total error 0.25 % of span read as 2 sigma of
             white noise (0.31 bar std), 16-bit ADC (the middle of the 0.1-0.5 % class of
             industrial transmitters; sources in :meth:`hydrobs.sim.Sensor.pressure_transducer`;
             the span covers the 160 bar supply of Table 3-2 with margin)
F [N]        load cell +-5 kN, noise 0.02 % of capacity (1 N std), 16-bit ADC
===========  ==================================================================================
"""

from __future__ import annotations

from pathlib import Path

BAR = 1e5
PRESSURE_SPAN = 250 * BAR
LOAD_CELL_CAPACITY = 5000.0
ENCODER_BITS = 17


def leg_sensors(seed: int = 0, *, encoder_bits: int = ENCODER_BITS, pressure_noise=None,
                pressure_bias: float = 0.0, load_cell_noise=None, keys=("q", "P1", "P2", "F")):
    """The realistic sensor set of the leg (module docstring) as a
    :class:`hydrobs.sim.SensorSet`; ``pressure_noise`` [Pa] / ``load_cell_noise`` [N] replace
    the preset's noise std, ``pressure_bias`` [Pa] adds an offset to both chambers."""
    from ...sim import Sensor, SensorSet
    p_kw = {"bias": pressure_bias}
    if pressure_noise is not None:
        p_kw["noise_std"] = pressure_noise
    f_kw = {} if load_cell_noise is None else {"noise_std": load_cell_noise}
    pressure = Sensor.pressure_transducer(PRESSURE_SPAN, **p_kw)
    all_ = {"q": Sensor.encoder(encoder_bits), "P1": pressure, "P2": pressure,
            "F": Sensor.load_cell(LOAD_CELL_CAPACITY, **f_kw)}
    return SensorSet({k: all_[k] for k in keys}, seed=seed)


def study_in_process(jobs, rows_for, report, out_dir, *, quick: bool = False) -> dict:
    """A study without the runner (by hand, in this process): ``rows_for(**job.kwargs)`` for
    each job, then ``report`` (a callable or a ``"module:function"`` hook,
    :func:`hydrobs.runner.resolve_hook`) into ``out_dir/robustness``; returns the report's
    document."""
    from ...runner import resolve_hook
    report = resolve_hook(report, "robustness_report")
    results = {j.name: rows_for(**j.kwargs) for j in jobs}
    return report(Path(out_dir) / "robustness", results, quick=quick)


