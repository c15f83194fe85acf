"""The sweep layer without the chapters: spaces and seeds, spec checks, the store, the serial
driver (statuses, resume, retries, kept runs), figures and the command line. The run builder
is the toy of ``test_sweep_toy.py`` (milliseconds per run)."""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hydrobs.sweep import SpecError, Store, SweepSpec, run_sweep
from hydrobs.sweep import cli as sweep_cli
from hydrobs.sweep.space import (LogUniform, Normal, Space, Uniform, run_seed, unit_samples)
from hydrobs.sweep.params import Param, check_value

HERE = Path(__file__).resolve().parent
TOY = "test_sweep_toy:build"


def toy_spec(**over) -> dict:
    d = {"sweep": {"name": "toy", "builder": TOY, "seed": 7,
                   "metrics": ["basic", "test_sweep_toy:final_error"]},
         "parameters": {"t_end": 0.1},
         "grid": {"kp": [400.0, 1000.0, -1e12]},
         "random": {"n": 3, "method": "lhs", "k": {"dist": "uniform", "low": 50.0, "high": 150.0}}}
    for k, v in over.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


@pytest.fixture(autouse=True)
def _toy_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))


# ============================================================================ spaces and seeds
def test_grid_times_draws_in_draw_order():
    sp = Space.from_spec(None, fixed={"a": 1}, grid={"g": [10, 20], "h": ["x", "y", "z"]},
                         random={"r": {"dist": "uniform", "low": 0.0, "high": 1.0}}, n=4,
                         seed=3)
    pts = sp.points()
    assert len(pts) == len(sp) == 4 * 6
    assert [p.index for p in pts] == list(range(24))
    assert [p.draw for p in pts] == [i for i in range(4) for _ in range(6)]
    first = [(p.params["g"], p.params["h"]) for p in pts[:6]]
    assert first == [(10, "x"), (10, "y"), (10, "z"), (20, "x"), (20, "y"), (20, "z")]
    # runs of one draw share the draw's values and (seed_per = "draw") its seed
    for i in range(4):
        ps = pts[6 * i:6 * i + 6]
        assert len({p.params["r"] for p in ps}) == 1 and len({p.seed for p in ps}) == 1
    assert len({p.seed for p in pts}) == 4
    per_run = Space.from_spec(None, grid={"g": [1, 2]}, random={"r": {"dist": "uniform",
                              "low": 0.0, "high": 1.0}}, n=3, seed=3, seed_per="run").points()
    assert len({p.seed for p in per_run}) == 6


def test_latin_hypercube_fills_every_stratum_once():
    U = unit_samples(20, 3, "lhs", seed=11)
    for j in range(3):
        assert sorted((U[:, j] * 20).astype(int).tolist()) == list(range(20))
    # the same seed gives the same design, another seed another one
    assert np.array_equal(U, unit_samples(20, 3, "lhs", seed=11))
    assert not np.array_equal(U, unit_samples(20, 3, "lhs", seed=12))


def test_random_draws_keep_their_values_when_n_grows():
    a = unit_samples(5, 2, "random", seed=4)
    b = unit_samples(50, 2, "random", seed=4)
    assert np.array_equal(a, b[:5])


def test_run_seeds_are_derived_and_distinct():
    s = [run_seed(1, k) for k in range(100)]
    assert len(set(s)) == 100 and all(0 <= v < 2 ** 63 for v in s)
    assert s == [run_seed(1, k) for k in range(100)]
    assert s[0] != run_seed(2, 0)


def test_distributions_map_quantiles_and_stay_in_bounds():
    u = np.linspace(0.0, 1.0, 1001)[:-1]
    assert np.allclose(Uniform(2.0, 4.0).ppf(u), 2.0 + 2.0 * u)
    lu = LogUniform(0.5, 2.0).ppf(u)
    assert np.allclose(np.log(lu), np.log(0.5) + u * np.log(4.0))
    n = Normal(1.0, 2.0).ppf(np.array([0.5, 0.8413447460685429]))
    assert np.allclose(n, [1.0, 3.0], atol=1e-9)
    t = Normal(0.0, 1.0, low=-0.5, high=2.0).ppf(u)
    assert t.min() >= -0.5 and t.max() <= 2.0
    # inverse CDF of the truncated law: the median of N(0,1) on [0, inf) is 0.674...
    assert abs(Normal(0.0, 1.0, low=0.0).ppf(np.array([0.5]))[0] - 0.6744897501960817) < 1e-9


@pytest.mark.parametrize("spec, needle", [
    ({"dist": "uniform", "low": 2.0, "high": 1.0}, "low = 2 must be below high = 1"),
    ({"dist": "loguniform", "low": 0.0, "high": 1.0}, "0 < low"),
    ({"dist": "normal", "mean": 0.0, "std": -1.0}, "std = -1 must be > 0"),
    ({"dist": "gauss", "mean": 0.0}, "dist = 'gauss' is not valid"),
    ({"dist": "uniform", "low": 0.0}, "needs 'high'"),
    ({"dist": "uniform", "low": 0.0, "high": 1.0, "mean": 3}, "key 'mean' is not valid"),
    ({"dist": "uniform", "low": -1.0, "high": 1.0}, "outside the valid range [0, 10]"),
    ({"dist": "normal", "mean": 5.0, "std": 1.0}, "truncate it with low/high"),
])
def test_bad_distributions_are_named(spec, needle):
    table = {"w": Param(1.0, "float", "m", "", 0.0, 10.0)}
    with pytest.raises(SpecError) as ei:
        Space.from_spec(table, random={"w": spec}, n=2)
    assert needle in str(ei.value) and "w" in str(ei.value)


def test_param_values_are_checked():
    p = Param(1.0, "float", "Pa", "", 0.0, 5.0)
    assert check_value("x", p, 3) == 3.0
    for bad, needle in ((7.0, "outside the valid range [0, 5] Pa"), ("3", "must be a number"),
                        (True, "must be a number"), (float("nan"), "finite")):
        with pytest.raises(SpecError, match=needle.replace("[", r"\[").replace("]", r"\]")):
            check_value("x", p, bad)
    w = Param(None, "window", "s", "", 0.0, 10.0)
    assert check_value("w", w, [1, 2]) == (1.0, 2.0)
    with pytest.raises(SpecError):
        check_value("w", w, [2, 1])
    s = Param("a", "str", choices=("a", "b"))
    with pytest.raises(SpecError, match="one of 'a', 'b'"):
        check_value("s", s, "c")


def test_grid_ranges():
    sp = Space.from_spec(None, grid={"w": {"logspace": [1.0, 1000.0, 4]},
                                     "d": {"linspace": [0.0, 1.0, 3]}})
    assert np.allclose(sp.grid["w"], [1.0, 10.0, 100.0, 1000.0])
    assert sp.grid["d"] == [0.0, 0.5, 1.0]
    with pytest.raises(SpecError, match="must be a list"):
        Space.from_spec(None, grid={"w": 3.0})


# ============================================================================ specs
def test_spec_with_a_typo_fails_before_any_run(tmp_path):
    d = toy_spec()
    d["random"]["kk"] = d["random"].pop("k")
    with pytest.raises(SpecError) as ei:
        SweepSpec.from_dict(d)
    msg = str(ei.value)
    assert "unknown parameter 'kk' in [random]" in msg and "did you mean 'k'" in msg
    assert ("valid names: c, fail, gate_file, gate_kp, hang_file, k, kd, kp, m, noise, r, "
            "sleep_s, t_end") in msg
    assert "\n" not in msg


@pytest.mark.parametrize("patch, needle", [
    ({"parameters": {"t_end": -1.0}}, "t_end = -1.0 (in [parameters]) is outside the valid "
                                      "range [0.001, 100] s"),
    ({"grid": {"kp": [1.0], "m": [0.0]}}, "m = 0.0 (in grid) is outside the valid range"),
    ({"sweep": {"name": "x", "builder": TOY, "metric": ["basic"]}}, "unknown key 'metric' in "
                                                                    "[sweep]"),
    ({"sweep": {"name": "x", "builder": "nope"}}, "builder = 'nope' is not known"),
    ({"sweep": {"name": "x", "builder": TOY, "metrics": ["ch9"]}}, "metric 'ch9' is not known"),
    ({"sweep": {"name": "x", "builder": TOY, "keep_runs": "some"}}, "keep_runs = 'some'"),
    ({"griid": {"kp": [1.0]}}, "unknown table [griid]"),
    ({"parameters": {"kp": 1.0}}, "'kp' is set in both [parameters] and [grid]"),
    ({"random": {"n": 0, "k": {"dist": "uniform", "low": 1.0, "high": 2.0}}}, "n = 0"),
    ({"report": {"box": [{"metric": "basic.t_final", "by": "kpp"}]}},
     "unknown parameter 'kpp' in [report.box]"),
])
def test_spec_errors_name_the_entry(patch, needle):
    d = toy_spec(**patch)
    with pytest.raises(SpecError) as ei:
        SweepSpec.from_dict(d)
    assert needle in str(ei.value), str(ei.value)


def test_run_hash_is_stable_and_changes_with_any_parameter():
    a = SweepSpec.from_dict(toy_spec()).tasks()
    b = SweepSpec.from_dict(toy_spec()).tasks()
    assert [t.id for t in a] == [t.id for t in b] and len({t.id for t in a}) == 9
    c = SweepSpec.from_dict(toy_spec(parameters={"t_end": 0.1, "c": 2.0})).tasks()
    assert not ({t.id for t in a} & {t.id for t in c})
    # defaults are part of the identity (full parameters)
    assert a[0].params["m"] == 1.0 and a[0].params["t_end"] == 0.1


# ============================================================================ the store
def test_store_rows_columns_and_exports(tmp_path):
    pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    st = Store(tmp_path / "s.sqlite")
    rec = {"id": "h1", "status": "ok", "metrics": {"a.b": 1.5, "flag": True, "none": None},
           "resolved": {"rho": [1.0, 2.0]}, "wall_s": 0.1}
    st.add(rec, sweep="s", sweep_id=1, point=0, draw=0, seed=5, builder="b",
           params={"x": 1.0, "w": (0.0, 1.0), "rho": None, "name": "FTC"})
    st.add({"id": "h2", "status": "failed", "message": "boom", "metrics": {"c": 3}},
           sweep="s", sweep_id=1, point=1, draw=0, seed=5, builder="b", params={"x": 2.0})
    cols = st.columns()
    for c in ("p.x", "p.w.0", "p.w.1", "p.rho.0", "p.rho.1", "p.name", "m.a.b", "m.flag", "m.c"):
        assert c in cols
    assert st.counts() == {"ok": 1, "diverged": 0, "failed": 1}
    assert st.stored() == {"h1", "h2"} and st.stored(("ok",)) == {"h1"}
    # a retried run replaces its row
    st.add({"id": "h2", "status": "ok", "metrics": {"c": 4}}, sweep="s", sweep_id=2, point=1,
           draw=0, seed=5, builder="b", params={"x": 2.0}, attempts=2)
    rows = st.rows()
    assert len(rows) == 2 and rows[1]["m.c"] == 4 and rows[1]["attempts"] == 2
    assert rows[0]["p.rho.1"] == 2.0 and json.loads(rows[0]["params_json"])["w"] == [0.0, 1.0]
    df = st.to_dataframe()
    assert list(df["m.a.b"].iloc[:1]) == [1.5]
    st.to_csv(tmp_path / "r.csv")
    st.to_parquet(tmp_path / "r.parquet")
    import pyarrow.parquet as pq
    t = pq.read_table(tmp_path / "r.parquet")
    assert t.num_rows == 2 and t.column("m.c").to_pylist() == [None, 4]
    import csv
    with open(tmp_path / "r.csv", newline="") as f:
        got = list(csv.DictReader(f))
    assert got[1]["m.c"] == "4" and got[0]["m.c"] == ""
    st.close()
    ro = Store(tmp_path / "s.sqlite", readonly=True)
    assert len(ro) == 2
    with pytest.raises(sqlite3.OperationalError):
        ro.conn.execute("DELETE FROM runs")
    ro.close()


# ============================================================================ serial sweeps
def test_serial_sweep_rows_statuses_resume_and_retry(tmp_path):
    d = toy_spec(sweep={"name": "toy", "builder": TOY, "seed": 7, "keep_runs": "failed",
                        "metrics": ["basic", "test_sweep_toy:final_error"]})
    d["grid"]["fail"] = [False, True]
    d["grid"]["kp"] = [400.0, -1e12]
    d["parameters"]["t_end"] = 0.4
    spec = SweepSpec.from_dict(d)
    res = run_sweep(spec, executor="serial", out=tmp_path, progress=False)
    assert res.status == "complete" and res.n_run == 12 == len(spec)
    assert res.counts == {"ok": 3, "diverged": 3, "failed": 6}
    with res.store() as st:
        rows = st.rows()
    assert [r["point"] for r in rows] == list(range(12))
    for r in rows:
        assert r["hydrobs_version"] and r["worker"] and r["wall_s"] > 0 and r["cpu_s"] > 0
        assert r["seed"] == run_seed(7, r["draw"])
        if r["status"] == "ok":
            assert r["p.kp"] == 400.0 and r["m.t_final"] == pytest.approx(0.4)
            assert r["m.final_error.final"] == pytest.approx(1.0 - 400.0 / (r["p.k"] + 400.0),
                                                             abs=0.05)
            assert r["run_path"] is None
        elif r["status"] == "diverged":
            assert r["p.kp"] == -1e12 and not r["p.fail"]
            assert "non-finite" in r["message"] and 0 < r["t_sim_s"] < 0.4
            assert r["error_type"] == "SimulationDivergedError"
            assert r["m.t_final"] == r["t_sim_s"]                 # metrics of the partial run
            assert (tmp_path / r["run_path"]).is_file()          # kept: not ok
        else:
            assert r["p.fail"] and r["error_type"] == "RuntimeError"
            assert "asked to fail" in r["message"] and "Traceback" in r["traceback"]
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["status"] == "complete" and man["counts"] == res.counts
    assert (tmp_path / "results.csv").is_file()
    # the same spec again: everything is stored, nothing runs
    again = run_sweep(spec, executor="serial", out=tmp_path, progress=False)
    assert again.n_run == 0 and again.n_stored_before == 12
    # retry the failed ones: they run again and replace their rows (still 12 rows)
    retry = run_sweep(spec, executor="serial", out=tmp_path, progress=False, retry_failed=True)
    assert retry.n_run == 6
    with retry.store() as st:
        assert len(st) == 12 and len(st.sweeps()) == 3


def test_the_seed_reaches_the_run_and_draws_share_it(tmp_path):
    d = toy_spec(parameters={"t_end": 0.05, "noise": 0.01}, grid={"kp": [400.0, 500.0]},
                 random={"n": 2, "k": {"dist": "uniform", "low": 50.0, "high": 150.0}})
    res = run_sweep(SweepSpec.from_dict(d), executor="serial", out=tmp_path, progress=False)
    with res.store() as st:
        rows = st.rows()
    # the same seed and parameters give the same noisy run; another draw another noise
    a = run_sweep(SweepSpec.from_dict(d), executor="serial", out=tmp_path / "b",
                  progress=False).store().rows()
    assert [r["m.final_error.rms"] for r in rows] == [r["m.final_error.rms"] for r in a]
    assert rows[0]["seed"] == rows[1]["seed"] != rows[2]["seed"]


# ============================================================================ figures
def test_figures_and_tables_from_a_store(tmp_path):
    from hydrobs.sweep import figures as F
    d = toy_spec(grid={"kp": [200.0, 400.0, -1e12], "c": [0.5, 1.0]},
                 random={"n": 4, "k": {"dist": "uniform", "low": 50.0, "high": 150.0}})
    d["grid"]["fail"] = [False]
    d["report"] = {"box": [{"metric": "final_error.rms", "by": "kp"}],
                   "heatmap": [{"x": "kp", "y": "c", "metric": "final_error.rms"}],
                   "quantiles": {"metrics": ["final_error.rms"], "by": "kp"},
                   "wins": [{"metric": "final_error.rms", "by": "kp", "a": 400.0, "b": 200.0}]}
    res = run_sweep(SweepSpec.from_dict(d), executor="serial", out=tmp_path, progress=False)
    files = res.files["report"]
    for p in files["box"] + files["heatmap"]:
        assert (tmp_path / p).stat().st_size > 5000
    w = files["wins"][0]
    assert w["pairs"] == 8 and w["a_better"] == 8       # the higher P gain tracks better
    rows = res.store().rows()
    tab = F.quantile_table(rows, ["final_error.rms"], by="kp", q=(0.5, 0.95))
    by = {r["group"]: r for r in tab}
    v = F.values(rows, "final_error.rms", where={"kp": 200.0})
    assert by[200.0]["n"] == 8 and by[200.0]["q0.5"] == pytest.approx(np.quantile(v, 0.5))
    assert by[-1e12]["n"] == 0 and by[-1e12]["diverged"] == 8
    assert "| 200 | final_error.rms | 8 | 0 | 0 |" in (tmp_path / "quantiles.md").read_text()
    assert F.plot_distribution(rows, "final_error.rms", by="kp", kind="violin",
                               path=tmp_path / "v.png").stat().st_size > 5000
    with pytest.raises(SpecError, match="no metric 'nope'"):
        F.plot_heatmap(rows, "kp", "c", "nope")


def test_an_edited_spec_reports_and_exports_only_its_own_runs(tmp_path):
    """The same name, another spec (t_end changed) into the same folder: the store keeps
    both versions' rows (nothing computed is lost), but the exports and the report of the
    second run hold only its own runs: an output folder never mixes two versions of a spec."""
    import csv
    d = toy_spec(grid={"kp": [400.0, 1000.0]})
    d["report"] = {"wins": [{"metric": "final_error.rms", "by": "kp", "a": 1000.0, "b": 400.0}]}
    first = run_sweep(SweepSpec.from_dict(d), executor="serial", out=tmp_path, progress=False)
    d["parameters"] = {"t_end": 0.2}
    spec = SweepSpec.from_dict(d)
    second = run_sweep(spec, executor="serial", out=tmp_path, progress=False)
    assert first.n_run == second.n_run == 6 and second.n_stored_before == 0
    st = second.store()
    assert len(st.rows(sweep="toy")) == 12                       # both versions kept
    mine = {t.id for t in spec.tasks()}
    assert {r["run_hash"] for r in st.rows(sweep="toy", runs=mine)} == mine
    with open(tmp_path / "results.csv", newline="") as f:
        exported = [r["run_hash"] for r in csv.DictReader(f)]
    assert sorted(exported) == sorted(mine)
    assert second.files["report"]["wins"][0]["pairs"] == 3      # not 6: its own draws only
    assert "not drawn" not in str(second.files["report"])


# ============================================================================ command line
def _cli(argv):
    p = argparse.ArgumentParser(prog="hydrobs")
    sub = p.add_subparsers(dest="command")
    sweep_cli.add_parser(sub)
    args = p.parse_args(argv)
    assert args.command == "sweep"
    return sweep_cli.run(args)


def _write(tmp_path, d) -> Path:
    lines = []

    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    for table, body in d.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {val(v)}" for k, v in body.items()]
    path = tmp_path / "spec.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_check_run_and_typo(tmp_path, capsys):
    spec = _write(tmp_path, toy_spec())
    out = tmp_path / "out"
    assert _cli(["sweep", str(spec), "--check", "--out", str(out)]) == 0
    assert "9 runs = 3 draws x 3 grid points" in capsys.readouterr().out
    assert not out.exists()
    assert _cli(["sweep", str(spec), "--executor", "serial", "--out", str(out),
                 "--no-progress"]) == 0
    assert "6 ok, 3 diverged, 0 failed" in capsys.readouterr().out
    assert _cli(["sweep", str(spec), "--report", "--out", str(out)]) == 0
    d = toy_spec()
    d["parameters"]["t_endd"] = 1.0
    bad = _write(tmp_path, d)
    assert _cli(["sweep", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown parameter 't_endd'" in err and "t_end" in err
    assert not (tmp_path / "o2").exists()
    assert _cli(["sweep", "--params", TOY]) == 0
    assert "sleep_s" in capsys.readouterr().out
    assert _cli(["sweep", str(spec), "--scheduler", "tcp://x:1"]) == 2


def test_python_dash_m_runs_a_spec(tmp_path):
    spec = _write(tmp_path, toy_spec(random=None, grid={"kp": [400.0]}))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH",
                                                                                 "")]))
    r = subprocess.run([sys.executable, "-m", "hydrobs.sweep", str(spec), "--executor",
                        "serial", "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "1 ok, 0 diverged, 0 failed" in r.stdout


def test_import_stays_light():
    code = ("import sys, hydrobs.sweep, hydrobs.sweep.cli; heavy = [m for m in ('numba', "
            "'pinocchio', 'matplotlib', 'dask', 'distributed', 'pandas', 'pyarrow', 'scipy') "
            "if m in sys.modules]; print(heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr
