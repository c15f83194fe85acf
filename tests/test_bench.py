"""Every benchmark of bench/ runs on its smallest setting and prints the JSON it documents (a
benchmark that no longer runs reports nothing: this is what keeps them alive). Slow: each one
compiles and times its loops in a subprocess."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow

#: script, smallest arguments, keys its JSON must hold (a dotted path: nested keys)
CASES = {
    "bench_leg.py": (["--quick", "--t-end", "0.05", "--repeat", "1"],
                     ["closed_loop.rtf", "replay.rtf", "replay.floor_ratio"]),
    "bench_ftc.py": (["--t-end", "0.05", "--python-t-end", "0.005", "--repeat", "1",
                      "--cal-t", "2.0", "--block", "100"],
                     ["step.compiled.median_us", "step_in_compiled_loop.median_us"]),
    "bench_ch45.py": (["--no-old", "--repeat", "1", "--ticks", "20"], ["new.ch4", "new.ch5"]),
    "bench_sim_loop.py": (["--t-end", "0.05", "--repeat", "1", "--skip-dp"], []),
    "bench_sweep.py": (["--quick", "--runs", "2", "--t-end", "0.05", "--repeats", "1",
                        "--skip-dask"], []),
}


def _get(doc, dotted):
    for k in dotted.split("."):
        assert isinstance(doc, dict) and k in doc, (dotted, k, list(doc)[:10])
        doc = doc[k]
    return doc


@pytest.mark.parametrize("script", sorted(CASES))
def test_benchmark_runs_and_prints_json(script, tmp_path):
    args, keys = CASES[script]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    p = subprocess.run([sys.executable, str(ROOT / "bench" / script), *args], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout)
    assert isinstance(doc, dict) and doc
    for k in keys:
        v = _get(doc, k)
        if isinstance(v, float):
            assert v > 0.0, (k, v)


def test_bench_reproduce_runs_one_quick_chapter(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_reproduce.py"), "ch2",
                        "--quick", "--jobs", "1", "--out", str(tmp_path / "out")],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads(p.stdout)
