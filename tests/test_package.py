"""The package namespace: lazy layers listed by dir() and reachable, without importing them
eagerly."""

from __future__ import annotations

import subprocess
import sys


def test_dir_lists_the_lazy_layers_and_each_resolves():
    code = ("import sys, hydrobs; names = dir(hydrobs); "
            "lazy = ['actuators', 'plants', 'estimation', 'control', 'sim', 'scenarios', "
            "'report', 'viz', 'sweep', 'runner', 'load_robot', 'simulate']; "
            "missing = [n for n in lazy if n not in names]; assert not missing, missing; "
            "assert 'hydrobs.sweep' not in sys.modules and 'hydrobs.runner' not in sys.modules; "
            "import types; "
            "assert all(isinstance(getattr(hydrobs, n), types.ModuleType) for n in lazy[:10])")
    subprocess.run([sys.executable, "-c", code], check=True)
