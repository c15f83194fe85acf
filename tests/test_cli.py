"""The hydrobs command: list, reproduce (end to end with a test-only chapter registered by
monkeypatching the registry), play delegation; chapter auto-discovery."""

from __future__ import annotations

import subprocess
import sys
import types

import numpy as np
import pytest

import hydrobs.scenarios
from hydrobs import cli
from hydrobs.report import figures, tables
from hydrobs.scenarios import registry
from hydrobs.scenarios.registry import Chapter
from hydrobs.sim import SimResult, metrics, simulate
from toy_loop import PD, Osc



def _run_test_chapter(out_dir, *, quick, progress):
    t_end = 0.2 if quick else 2.0
    cases = {"step": {"controllers": {}, "thesis": {"PD high": {"joint1": {"all": {
        "max": 1.0, "unit": "rad"}}}}}}
    fig, axes = figures.new_figure(1, 1, title="step")
    for name, kp in (("PD low", 20.0), ("PD high", 80.0)):
        res = simulate(Osc(), PD(kp), t_end=t_end, x0=[0.0, 0.0], progress=progress, name=name)
        res.save(out_dir / "runs" / f"{name.replace(' ', '_')}.npz")
        e = 1.0 - res.x[:, 0]
        cases["step"]["controllers"][name] = {"joint1": {"all": metrics.error_metrics(
            res.t, e, unit="rad")}}
        figures.plot_signals(axes[0], res.t, {name: e}, ylabel="e [rad]")
    figures.save_figure(fig, out_dir / "figures" / "step.png")
    tables.write_tables_md(out_dir / "tables.md", "chtest", cases)
    return tables.write_metrics_json(out_dir / "metrics.json", "chtest", cases)


def _broken_chapter(out_dir, *, quick, progress):
    raise RuntimeError("this chapter is broken on purpose")


@pytest.fixture()
def fake_registry(monkeypatch):
    chs = {"chtest": Chapter(id="chtest", title="Test chapter", run=_run_test_chapter,
                             description="two PD gains on an oscillator")}
    monkeypatch.setattr(registry, "_discover", lambda: (dict(chs), {}))
    return chs


def test_reproduce_quick_end_to_end(tmp_path, fake_registry, capsys):
    rc = cli.main(["reproduce", "chtest", "--quick", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 0, err
    d = tmp_path / "chtest"
    doc = tables.load_metrics_json(d / "metrics.json")
    assert set(doc["cases"]["step"]["controllers"]) == {"PD low", "PD high"}
    assert "| PD high | joint1 | all |" in (d / "tables.md").read_text()
    assert (d / "figures" / "step.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = SimResult.load(d / "runs" / "PD_high.npz")
    assert run.t_final == 0.2 and run.params["controller"] == {"kp": 80.0}
    assert "PD high:" in err and "100.0 %" in err          # progress on the terminal
    assert "1 ok, 0 failed" in err


def test_reproduce_all_continues_after_a_failure(tmp_path, fake_registry, capsys):
    fake_registry["chbad"] = Chapter(id="chbad", title="Broken", run=_broken_chapter)
    rc = cli.main(["reproduce", "all", "--quick", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1
    assert (tmp_path / "chtest" / "metrics.json").is_file()
    assert "broken on purpose" in err and "1 ok, 1 failed" in err


def test_reproduce_unknown_chapter_and_list(fake_registry, capsys):
    assert cli.main(["reproduce", "ch99"]) == 2
    assert "chtest" in capsys.readouterr().err
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert "chtest" in out and "Test chapter" in out and "two PD gains" in out


def test_discovery_of_ch_modules(tmp_path, monkeypatch, capsys):
    (tmp_path / "ch97.py").write_text(
        "from hydrobs.scenarios.registry import Chapter\n"
        "CHAPTER = Chapter(id='ch97', title='Discovered', run=lambda out_dir, **kw: {})\n")
    (tmp_path / "ch98.py").write_text("raise ImportError('missing dependency xyz')\n")
    (tmp_path / "helpers.py").write_text("raise RuntimeError('not a chapter, never imported')\n")
    monkeypatch.setattr(hydrobs.scenarios, "__path__", [*hydrobs.scenarios.__path__,
                                                        str(tmp_path)])
    for m in ("ch97", "ch98"):
        monkeypatch.delitem(sys.modules, f"hydrobs.scenarios.{m}", raising=False)
    chs = registry.chapters()
    assert chs["ch97"].title == "Discovered"
    assert "missing dependency xyz" in registry.import_errors()["ch98"]
    assert "helpers" not in registry.import_errors()
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert "ch97" in out and "ch98" in out and "cannot be imported" in out
    # a chapter that runs without writing metrics.json is a failure
    rc = cli.main(["reproduce", "ch97", "--out", str(tmp_path / "out")])
    assert rc == 1 and "without writing" in capsys.readouterr().err
    # an import failure counts as a failure of `reproduce all`
    monkeypatch.setattr(registry, "_discover", lambda: ({}, {"ch98": "ImportError: xyz"}))
    assert cli.main(["reproduce", "all", "--out", str(tmp_path / "out")]) == 1


def test_play_delegates_lazily(tmp_path, monkeypatch, capsys):
    assert cli.main(["play", str(tmp_path / "none.npz")]) == 2
    assert "no run file" in capsys.readouterr().err
    run = tmp_path / "r.npz"
    run.write_bytes(b"x")
    seen = {}
    fake = types.ModuleType("hydrobs.viz.play")
    fake.main_play = lambda args: seen.update(vars(args)) or 0
    monkeypatch.setitem(sys.modules, "hydrobs.viz.play", fake)
    assert cli.main(["play", str(run), "--speed", "2", "--html", str(tmp_path / "o.html")]) == 0
    assert seen["speed"] == 2.0 and seen["run"] == run and seen["html"] == tmp_path / "o.html"

    real_import = cli.importlib.import_module

    def missing(name, *a):
        if name == "hydrobs.viz.play":
            raise ModuleNotFoundError("No module named 'hydrobs.viz.play'", name=name)
        return real_import(name, *a)

    monkeypatch.setattr(cli.importlib, "import_module", missing)
    assert cli.main(["play", str(run)]) == 2
    assert "not available" in capsys.readouterr().err


def test_command_line_entry_points():
    for argv in (["-m", "hydrobs", "list"], ["-m", "hydrobs", "--version"]):
        p = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
    p = subprocess.run([sys.executable, "-m", "hydrobs"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "reproduce" in p.stdout


def test_sweep_subcommand_is_wired(tmp_path, capsys):
    """`hydrobs sweep` reaches hydrobs.sweep.cli: the builder's parameter table, a spec error
    as one line with exit code 2 before any run."""
    assert cli.main(["sweep", "--params", "ch3"]) == 0
    out = capsys.readouterr().out
    assert "beta_e" in out or "bulk" in out
    spec = tmp_path / "bad.toml"
    spec.write_text('[sweep]\nname = "bad"\nbuilder = "ch3"\n[grid]\nno_such_parameter = [1.0, 2.0]\n')
    assert cli.main(["sweep", str(spec), "--executor", "serial",
                     "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no_such_parameter" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "sweep.sqlite").exists()
