"""The optional parts are extras: hydrobs works with the core only.

``pip install hydrobs`` installs Pinocchio, numpy, scipy, yourdfpy and example-robot-data; numba
(``[fast]``), meshcat (``[viz]``), matplotlib (``[plots]``), Jupyter (``[notebooks]``),
dask (``[dask]``) and pandas / pyarrow (``[parquet]``) are extras. Here a child process makes
every optional package unimportable (a ``sys.meta_path`` finder that raises
``ModuleNotFoundError``, as a machine without them would), then imports every module of hydrobs,
runs the CLI, a short simulation and every part that needs an extra: each part that needs a
missing package raises :class:`hydrobs.errors.MissingExtraError` naming its extra in one line,
and without numba the compiled laws run as Python with one warning and the same numbers.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the optional packages and the extra that installs each
BLOCKED = {"numba": "fast", "meshcat": "viz", "matplotlib": "plots", "IPython": "notebooks",
           "dask": "dask", "distributed": "dask", "pandas": "parquet", "pyarrow": "parquet"}

CORE = {"pin", "numpy", "scipy", "yourdfpy", "example-robot-data"}
RUNTIME_EXTRAS = ("fast", "viz", "plots", "notebooks", "dask", "parquet")

_BLOCKER = """
import sys
BLOCKED = %r

class _Blocker:
    '''Makes the optional packages unimportable, as on a machine without them.'''

    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by test_extras)",
                                      name=name)
        return None

for _m in [m for m in sys.modules if m.partition(".")[0] in BLOCKED]:
    del sys.modules[_m]
sys.meta_path.insert(0, _Blocker())
""" % (sorted(BLOCKED),)

# A hydraulic leg (its right-hand side and the integrator stages are compiled kernels when numba
# is there) held by a constant valve command for 5 ms: 50 plant steps of RK4.
_SIM = """
import numpy as np
import hydrobs
from hydrobs.plants.hydraulic_leg import HydraulicLeg
from hydrobs.sim import Controller, simulate

class Hold(Controller):
    dt = 1e-3
    def reset(self, t0, y0):
        pass
    def step(self, t, y):
        return np.array([0.5, -0.3]), {}

plant = HydraulicLeg(hydrobs.load_robot("hyq_leg"))
res = simulate(plant, Hold(), t_end=0.005, x0=plant.static_state([-0.2, 1.4]))
SIM = {"hot_path": plant.hot_path, "x": res.x.tolist(), "x_final": res.x_final.tolist()}
"""

_CHILD = _BLOCKER + """
import contextlib, importlib, io, json, pkgutil, tempfile, traceback
from pathlib import Path

import hydrobs
from hydrobs.errors import MissingExtraError

out = {"modules": {}, "parts": {}}
for info in pkgutil.walk_packages(hydrobs.__path__, "hydrobs.",
                                  onerror=lambda name: None):
    if info.name.rpartition(".")[2] == "__main__":   # entry points: run below as the CLI
        continue
    try:
        importlib.import_module(info.name)
        out["modules"][info.name] = ["ok"]
    except MissingExtraError as e:
        out["modules"][info.name] = ["missing", e.package, e.extra, str(e)]
    except BaseException as e:
        out["modules"][info.name] = ["error", traceback.format_exc()]

from hydrobs.cli import main
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    try:
        main(["--help"])
    except SystemExit as e:
        out["cli_exit"] = e.code
out["cli_help"] = buf.getvalue()
""" + _SIM + """
out["sim"] = SIM
from hydrobs import _jit
out["jit_enabled"] = _jit.jit_enabled()

def part(name, fn):
    try:
        fn()
        out["parts"][name] = ["ok"]
    except MissingExtraError as e:
        out["parts"][name] = ["missing", e.package, e.extra, str(e)]
    except BaseException as e:
        out["parts"][name] = ["error", traceback.format_exc()]

tmp = Path(tempfile.mkdtemp())

def store_rows():
    from hydrobs.sweep.store import Store
    return Store(tmp / "s.sqlite")

def dask_executor():
    from hydrobs.sweep.executors import DaskExecutor
    DaskExecutor(jobs=1)

from hydrobs.report import figures as RF
from hydrobs.sweep import figures as SF
from hydrobs import viz
part("report.figures.new_figure", lambda: RF.new_figure())
part("sweep.figures.plot_heatmap",
     lambda: SF.plot_heatmap([{"p.a": 1.0, "p.b": 2.0, "m.e": 1.0, "status": "ok"}],
                             "a", "b", "e"))
part("viz.export_html", lambda: viz.export_html(res, tmp / "run.html"))
part("viz.MeshcatServer", lambda: viz.MeshcatServer())
part("viz.notebook_view", lambda: viz.notebook_view(res))
part("SimResult.to_dataframe", lambda: res.to_dataframe())
part("Store.to_dataframe", lambda: store_rows().to_dataframe())
part("Store.to_parquet", lambda: store_rows().to_parquet(tmp / "r.parquet"))
part("DaskExecutor", dask_executor)

def reproduce_quick():
    # fails before any job runs: nothing is written under the output folder
    from hydrobs import runner
    from hydrobs.scenarios import registry
    try:
        runner.reproduce([registry.get("ch2")], tmp / "out", quick=True)
    finally:
        out["reproduce_wrote"] = sorted(str(p.relative_to(tmp)) for p in (tmp / "out").rglob("*")
                                        if p.is_file()) if (tmp / "out").exists() else []
part("runner.reproduce", reproduce_quick)
out["imported_blocked"] = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)
print("JSON" + json.dumps(out))
"""

#: the part of hydrobs each check exercises, and the extra its message must name
PARTS = {"report.figures.new_figure": "plots", "sweep.figures.plot_heatmap": "plots",
         "viz.export_html": "viz", "viz.MeshcatServer": "viz", "viz.notebook_view": "notebooks",
         "SimResult.to_dataframe": "parquet", "Store.to_dataframe": "parquet",
         "Store.to_parquet": "parquet", "DaskExecutor": "dask", "runner.reproduce": "plots"}


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "HYDROBS_JIT"}   # numba's own path
    env["PYTHONWARNINGS"] = "default::RuntimeWarning"
    return env


def _run(code: str) -> tuple[dict, str]:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=_env(), cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("JSON")][-1]
    return json.loads(line[4:]), r.stderr


@pytest.fixture(scope="module")
def core_only():
    """What the child process without the optional packages saw, and its stderr."""
    return _run(_CHILD)


def test_every_module_imports_with_the_core_only(core_only):
    out, _ = core_only
    mods = out["modules"]
    assert len(mods) > 50 and "hydrobs.viz.scene" in mods and "hydrobs._jit" in mods
    bad = {}
    for name, r in mods.items():
        if r[0] == "error":
            bad[name] = r[1]
        elif r[0] == "missing" and BLOCKED.get(r[1]) != r[2]:
            bad[name] = f"names the extra {r[2]!r} for {r[1]}"
    assert not bad, "\n".join(f"{k}: {v}" for k, v in bad.items())
    # nothing of an optional package got imported past the blocker
    assert out["imported_blocked"] == []


def test_cli_help_runs_with_the_core_only(core_only):
    out, _ = core_only
    assert out["cli_exit"] in (0, None)
    assert "reproduce" in out["cli_help"]


def test_each_part_that_needs_an_extra_names_it_in_one_line(core_only):
    out, _ = core_only
    for part, extra in PARTS.items():
        r = out["parts"][part]
        assert r[0] == "missing", f"{part}: {r}"
        _, package, got, message = r
        assert got == extra and BLOCKED[package] == extra, (part, r)
        assert f"pip install 'hydrobs[{extra}]'" in message and "\n" not in message, message
        assert message.startswith(("hydrobs.", "hydrobs ", "SimResult.", "Store.", "the dask")), message
    assert out["parts"]["viz.export_html"][3] == "hydrobs.viz needs meshcat: pip install 'hydrobs[viz]'"
    assert not [p for p in out["reproduce_wrote"] if "runs" in p or p.endswith(".npz")]
    assert out["parts"]["report.figures.new_figure"][3] == (
        "hydrobs.report.figures needs matplotlib: pip install 'hydrobs[plots]'")


def test_without_numba_the_laws_run_as_python_with_one_warning_line(core_only):
    out, stderr = core_only
    assert out["jit_enabled"] is False
    assert out["sim"]["hot_path"].startswith("python")
    lines = [ln for ln in stderr.splitlines() if "numba" in ln]
    # once per process although every module (hundreds of laws) was imported, on one line
    # (no source line echoed under it)
    assert len(lines) == 1, stderr[-3000:]
    assert "RuntimeWarning" in lines[0] and "pip install 'hydrobs[fast]'" in lines[0]
    i = stderr.splitlines().index(lines[0])
    rest = stderr.splitlines()[i + 1:i + 2]
    assert not rest or not rest[0].startswith(" "), stderr[-3000:]


def test_hydrobs_jit_0_disables_numba_without_a_warning():
    code = ("import warnings; warnings.simplefilter('error')\n"
            "import hydrobs.actuators.laws; from hydrobs import _jit\n"
            "print('JSON' + str(int(_jit.jit_enabled())))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**_env(), "HYDROBS_JIT": "0"}, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "JSON0", r.stderr[-2000:]


def test_simulation_without_numba_gives_the_compiled_numbers(core_only):
    from hydrobs._jit import numba_available
    if not numba_available():
        pytest.skip("numba not installed: nothing compiled to compare with")
    out, _ = core_only
    code = _SIM + "\nimport json; print('JSON' + json.dumps(SIM))"
    fast, _ = _run(code)
    assert fast["hot_path"] == "compiled"
    import numpy as np
    x_py, x_nb = np.array(out["sim"]["x"]), np.array(fast["x"])
    assert x_py.shape == x_nb.shape == (5, 8)
    # rtol 1e-12 (pressures ~6e6 Pa, so ~1e-5 Pa; angles ~1e-12 rad): the kernels compile the
    # same law source with IEEE semantics and no fastmath, so the same operations round the same
    # (tests/test_hydraulic_leg_fast.py checks one derivative bit for bit); the margin is for a
    # last-bit difference of a libm call between numba and Python. A wrong term or branch in
    # either path moves the state by far more in 50 RK4 steps (a 1e-3 relative change of one
    # cylinder's flow moves its pressure by ~1e-4 relative).
    np.testing.assert_allclose(x_py, x_nb, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(out["sim"]["x_final"], fast["x_final"], rtol=1e-12, atol=0.0)
    # the run is not trivial: the pressures moved
    assert np.abs(x_nb[-1, 4:] - x_nb[0, 4:]).max() > 1e3


# ------------------------------------------------------------------------ pyproject
def _pyproject() -> dict:
    try:
        import tomllib
    except ImportError:                       # Python 3.10
        import tomli as tomllib
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _name(req: str) -> str:
    return re.match(r"[A-Za-z0-9._-]+", req).group(0).lower()


def _resolved(extras: dict, name: str, seen=()) -> set[str]:
    """The requirement names of extra ``name``, its ``hydrobs[...]`` self-references expanded."""
    out = set()
    for req in extras[name]:
        m = re.match(r"hydrobs\[([^\]]+)\]", req)
        if m:
            for sub in m.group(1).split(","):
                assert sub.strip() not in seen, f"extra {name} refers to itself"
                out |= _resolved(extras, sub.strip(), seen + (name,))
        else:
            out.add(_name(req))
    return out


def test_core_dependencies_are_the_five_core_packages():
    deps = _pyproject()["project"]["dependencies"]
    names = [_name(d) for d in deps]
    assert set(names) - {"tomli"} == CORE and len(names) == len(set(names))
    tomli = [d for d in deps if _name(d) == "tomli"]
    assert len(tomli) == 1 and "python_version < '3.11'" in tomli[0]


def test_all_holds_every_runtime_extra_and_test_holds_all():
    extras = _pyproject()["project"]["optional-dependencies"]
    assert set(RUNTIME_EXTRAS) | {"all", "demo", "docs", "test"} == set(extras)
    all_ = _resolved(extras, "all")
    for e in RUNTIME_EXTRAS:
        assert _resolved(extras, e) <= all_, e
    assert all_ <= _resolved(extras, "test")
    # fast: numba, and Eigen's headers for the Pinocchio bridge of compiled kernels
    assert {"numba", "cmeel-eigen"} == _resolved(extras, "fast")
    assert {"meshcat"} == _resolved(extras, "viz")
    assert {"matplotlib"} == _resolved(extras, "plots")
    from hydrobs._optional import EXTRAS
    assert set(EXTRAS) == set(RUNTIME_EXTRAS)
    assert "pip_install,.[all$(comma)test]" in (ROOT / "Makefile").read_text(encoding="utf-8")


def test_the_demo_extra_holds_what_the_main_job_requires():
    """`make demo` installs only [demo]: every extra that `hydrobs reproduce` and the
    playback of its runs require is in it, and none of the heavy ones (notebooks, dask,
    parquet)."""
    extras = _pyproject()["project"]["optional-dependencies"]
    demo = _resolved(extras, "demo")
    assert demo == _resolved(extras, "fast") | _resolved(extras, "plots") | _resolved(extras,
                                                                                    "viz")
    for name in ("runner.py", "cli.py"):
        for m in re.finditer(r'require\(\s*"([\w.]+)"\s*,\s*"(\w+)"',
                             (ROOT / "src" / "hydrobs" / name).read_text(encoding="utf-8")):
            assert _resolved(extras, m.group(2)) <= demo, (name, m.groups())
    make = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert "pip_install,.[demo]" in make and "demo: $(DEMO_STAMP)" in make


#: the distributions of an extra that provide an import name (others: the same name)
_PROVIDERS = {"ipython": {"ipykernel", "jupyterlab"}, "distributed": {"dask"},
              "tornado": {"meshcat"}, "zmq": {"meshcat"}}


def test_every_require_in_the_sources_names_an_extra_that_installs_the_package():
    extras = _pyproject()["project"]["optional-dependencies"]
    calls = []
    for path in (ROOT / "src" / "hydrobs").rglob("*.py"):
        for m in re.finditer(r'require\(\s*(?:dep|"([\w.]+)")\s*,\s*"(\w+)"',
                             path.read_text(encoding="utf-8")):
            calls.append((path.name, m.group(1), m.group(2)))
    assert len(calls) >= 10
    for file, module, extra in calls:
        assert extra in RUNTIME_EXTRAS, (file, module, extra)
        if module is None:                    # a loop over meshcat's own dependencies
            continue
        top = module.partition(".")[0].lower()
        assert _PROVIDERS.get(top, {top}) & _resolved(extras, extra), (file, module, extra)


def test_missing_extra_error_is_an_import_error_that_survives_a_worker():
    import pickle

    from hydrobs._optional import require
    from hydrobs.errors import HydrobsError, MissingExtraError
    with pytest.raises(MissingExtraError) as info:
        require("hydrobs_no_such_package.sub", "viz", "hydrobs.viz")
    e = info.value
    assert isinstance(e, ImportError) and isinstance(e, HydrobsError)
    assert str(e) == "hydrobs.viz needs hydrobs_no_such_package: pip install 'hydrobs[viz]'"
    assert (e.package, e.extra, e.name) == ("hydrobs_no_such_package", "viz",
                                            "hydrobs_no_such_package")
    back = pickle.loads(pickle.dumps(e))       # raised in a worker process, read in the parent
    assert type(back) is MissingExtraError and str(back) == str(e)
    assert (back.package, back.extra) == ("hydrobs_no_such_package", "viz")
    with pytest.raises(ValueError, match="not one of"):
        require("hydrobs_no_such_package", "sweep", "hydrobs.sweep")
