"""docs/own_robot.md ("Bring your own robot") runs as written: its Python blocks, in order, in
one namespace; then its claims are checked: the user URDF loads, the loop completes, the arm
reaches its reference and the ESO's estimate matches the true lumped disturbance."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

PAGE = Path(__file__).resolve().parents[1] / "docs" / "own_robot.md"


def test_the_page_runs_and_its_loop_does_what_it_says():
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 4
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(PAGE), "exec"), ns)        # noqa: S102 (the page's own code)
    arm, res, ctrl, plant = ns["arm"], ns["res"], ns["ctrl"], ns["plant"]
    assert arm.nv == 2 and not str(ns["path"]).startswith(str(PAGE.parent))
    assert res.status == "completed" and res.t[-1] > 2.99
    # the arm holds its reference through the unknown friction and the 3 N m step at 1.5 s
    assert np.all(np.degrees(np.abs(res.q[-1] - ctrl.q_ref)) < 0.1)
    # the ESO's lumped disturbance equals the true one (friction + step) at the end
    tau_true = sum(term.torque(res.t[-1], res.q[-1], res.x[-1, 2:], arm) for term in plant.terms)
    assert abs(tau_true[1] - 3.0) < 0.1                   # the step dominates on the elbow
    np.testing.assert_allclose(res.logs["tau_d_hat"][-1], tau_true, rtol=0.0, atol=0.01)
    assert ns["path"].with_suffix(".png").stat().st_size > 10_000
