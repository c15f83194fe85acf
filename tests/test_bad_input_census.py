"""Every probe of the bad-input census (``tests/bad_input_census.py``) is refused clearly: a
hydrobs error (or, for the CLI, exit code 2 and one line) naming the bad value, before any
controller tick. The census also counts itself: more than the issue's 106 probes."""

from __future__ import annotations

import pytest

import bad_input_census as census

PROBES = census._probes()


@pytest.fixture(scope="module")
def ctx(tmp_path_factory):
    return census.Ctx(tmp_path_factory.mktemp("census"))


@pytest.mark.parametrize("probe", PROBES, ids=[f"{p.category}: {p.name}" for p in PROBES])
def test_probe_is_refused_clearly(probe, ctx):
    verdict, seen = census.classify(probe, ctx)
    assert verdict == "clear", seen


def test_census_covers_every_category_of_the_probe():
    cats = {p.category.split()[0] for p in PROBES}
    assert {"simulate", "observer", "integrators", "metrics", "robot", "URDF", "plant", "start",
            "actuators", "controller", "run", "CLI"} <= cats
    assert len(PROBES) > 106


def test_classify_tells_the_three_verdicts_apart(ctx):
    from hydrobs.errors import ParameterError

    def clear(c):
        raise ParameterError("omega = -1 is not valid")

    def vague(c):
        raise ParameterError("bad value")

    def raw(c):
        raise ZeroDivisionError("division by zero")

    P = census.Probe
    assert census.classify(P("t", "clear", clear, "-1"), ctx)[0] == "clear"
    assert census.classify(P("t", "vague", vague, "-1"), ctx)[0] == "obscure"
    assert census.classify(P("t", "raw", raw, "-1"), ctx)[0] == "obscure"
    assert census.classify(P("t", "none", lambda c: None, "-1"), ctx)[0] == "silent"
    assert census.classify(P("t", "cli", lambda c: (2, "Traceback (most recent call last)\n"),
                             "x", cli=True), ctx)[0] == "obscure"
    assert census.classify(P("t", "cli", lambda c: (0, ""), "x", cli=True), ctx)[0] == "silent"
