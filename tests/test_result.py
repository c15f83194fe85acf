"""SimResult: save/load round trip, atomic writes, helpers, to_dataframe."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import hydrobs.sim.result as result_mod
from hydrobs.errors import ParameterError
from hydrobs.sim import Controller, Plant, SimResult, simulate


class Osc(Plant):
    state_labels = ("q1", "q2", "v1", "v2")
    input_labels = ("tau1", "tau2")

    def deriv(self, t, x, u):
        return np.concatenate((x[2:], -x[:2] + u))

    def measure(self, t, x):
        return {"q": x[:2].copy(), "F": np.array(x[0] + x[1])}

    def truth(self, t, x, u):
        return {"d": np.array([np.sin(t), 0.0])}

    def params(self):
        return {"robot": "hyq_leg", "k": np.float64(1.0), "gains": np.array([1.0, 2.0])}


class PD(Controller):
    dt = 1e-3

    def reset(self, t0, y0):
        self.n = 0

    def step(self, t, y):
        self.n += 1
        return -2.0 * y["q"], {"d_hat": y["q"] * 0.5, "mode": self.n > 5}

    def params(self):
        return {"kp": 2.0}


@pytest.fixture()
def res():
    return simulate(Osc(), PD(), t_end=0.02, x0=[0.1, -0.2, 0.0, 0.0], name="demo",
                    meta={"wall_x": 0.2, "k_n": [0.2, 0.005]})


def _same(a: SimResult, b: SimResult):
    for f in ("t", "x", "u", "u_cmd", "x_final"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    for g in ("y", "logs", "truth"):
        assert list(getattr(a, g)) == list(getattr(b, g))
        for k in getattr(a, g):
            assert np.array_equal(getattr(a, g)[k], getattr(b, g)[k])
            assert getattr(a, g)[k].dtype == getattr(b, g)[k].dtype
    for f in ("labels", "status", "message", "counters", "params", "versions", "meta", "name",
              "t_final"):
        assert getattr(a, f) == getattr(b, f), f


def test_save_load_round_trip(tmp_path, res):
    p = res.save(tmp_path / "runs" / "demo")          # .npz appended, folder created
    assert p.name == "demo.npz" and p.is_file()
    back = SimResult.load(p)
    res.params = json.loads(json.dumps(result_mod.jsonable(res.params)))
    _same(res, back)
    assert back.robot == "hyq_leg" and back.meta["wall_x"] == 0.2
    assert back.params["plant"]["gains"] == [1.0, 2.0]
    assert back.params["controller"] == {"kp": 2.0}
    assert "numpy" in back.versions and "hydrobs" in back.versions
    assert list(tmp_path.joinpath("runs").iterdir()) == [p]       # no temporary left


def test_interrupted_save_leaves_no_truncated_file(tmp_path, res, monkeypatch):
    target = tmp_path / "run.npz"

    def crash(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(result_mod.np, "savez_compressed", crash)
    with pytest.raises(OSError, match="disk full"):
        res.save(target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    # an older good file under the final name survives a crashed rewrite
    monkeypatch.undo()
    res.save(target)
    good = target.read_bytes()
    monkeypatch.setattr(result_mod.np, "savez_compressed", crash)
    with pytest.raises(OSError):
        res.save(target)
    assert target.read_bytes() == good and list(tmp_path.iterdir()) == [target]


def test_load_rejects_foreign_npz(tmp_path):
    p = tmp_path / "foreign.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(ParameterError, match="not a hydrobs run"):
        SimResult.load(p)
    with pytest.raises(FileNotFoundError):
        SimResult.load(tmp_path / "missing.npz")


def test_helpers(res):
    assert np.array_equal(res.signal("logs", "d_hat"), res.logs["d_hat"])
    assert np.array_equal(res.signal("x", "v2"), res.x[:, 3])
    assert np.array_equal(res.signal("u_cmd", "tau1"), res.u_cmd[:, 0])
    assert np.array_equal(res.state("q2"), res.x[:, 1])
    assert np.array_equal(res.q, res.x[:, :2])
    assert res.window(0.005, 0.01).sum() == 6
    with pytest.raises(KeyError, match="d_hat"):
        res.signal("truth", "d_hat")
    with pytest.raises(KeyError):
        res.signal("x", "q9")
    assert "demo" in repr(res) and res.ok


def test_to_dataframe(res, monkeypatch):
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"hydrobs\[parquet\]"):
            res.to_dataframe()
    else:
        df = res.to_dataframe()
        assert list(df.index) == list(res.t)
        assert {"q1", "v2", "u.tau1", "u_cmd.tau2", "y.q.0", "y.F", "logs.mode",
                "truth.d.1"} <= set(df.columns)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match="needs pandas"):
        res.to_dataframe()


def test_jsonable():
    out = result_mod.jsonable({"a": np.arange(3), "b": (np.float32(1.5), float("nan")),
                               "c": lambda: 0, 3: np.bool_(True)})
    assert out["a"] == [0, 1, 2] and out["b"] == [1.5, "nan"] and out["3"] is True
    assert isinstance(out["c"], str)
    json.dumps(out, allow_nan=False)


@pytest.mark.parametrize("compress", [True, False])
def test_save_every_and_compress(tmp_path, res, compress):
    """every=m keeps rows 0, m, 2m, ... of every sampled array, the final state whole; the
    metadata records m and the format version; both file forms load."""
    p = res.save(tmp_path / "dec", every=3, compress=compress)
    back = SimResult.load(p)
    assert back.every == 3 and res.every == 1
    for f in ("t", "x", "u", "u_cmd"):
        assert np.array_equal(getattr(back, f), getattr(res, f)[::3])
    for g in ("y", "logs", "truth"):
        for k, v in getattr(res, g).items():
            assert np.array_equal(getattr(back, g)[k], v[::3])
            assert getattr(back, g)[k].dtype == v.dtype
    assert np.array_equal(back.x_final, res.x_final) and back.t_final == res.t_final
    assert back.counters == json.loads(json.dumps(result_mod.jsonable(res.counters)))
    with np.load(p) as z:
        md = json.loads(bytes(z["__meta__"]).decode())
    assert md["every"] == 3 and md["format_version"] == result_mod.FORMAT_VERSION
    # saving a decimated result again composes the factors
    again = SimResult.load(back.save(tmp_path / "dec2", every=2))
    assert again.every == 6 and np.array_equal(again.t, res.t[::6])


def test_compress_false_writes_a_plain_zip_and_bad_every(tmp_path, res):
    import zipfile
    small = res.save(tmp_path / "a", compress=True)
    plain = res.save(tmp_path / "b", compress=False)
    with zipfile.ZipFile(plain) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}
    with zipfile.ZipFile(small) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ParameterError, match="every"):
            res.save(tmp_path / "c", every=bad)
    assert not (tmp_path / "c.npz").exists()


def test_plant_rate_record_is_decimated_too(tmp_path):
    r = simulate(Osc(), PD(), t_end=0.01, x0=[0.1, -0.2, 0.0, 0.0], record_plant_rate=True)
    back = SimResult.load(r.save(tmp_path / "p", every=4))
    assert np.array_equal(back.t_plant, r.t_plant[::4])
    assert np.array_equal(back.x_plant, r.x_plant[::4])


def test_loads_format_version_1(tmp_path, res):
    """A file of format version 1 (no ``every``) loads with every == 1."""
    p = res.save(tmp_path / "v1")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    md = json.loads(bytes(arrays["__meta__"]).decode())
    md["format_version"] = 1
    del md["every"]
    arrays["__meta__"] = np.frombuffer(json.dumps(md).encode(), dtype=np.uint8)
    np.savez(tmp_path / "old.npz", **arrays)
    back = SimResult.load(tmp_path / "old.npz")
    assert back.every == 1 and np.array_equal(back.x, res.x)
    md["format_version"] = 99
    arrays["__meta__"] = np.frombuffer(json.dumps(md).encode(), dtype=np.uint8)
    np.savez(tmp_path / "future.npz", **arrays)
    with pytest.raises(ParameterError, match="format version"):
        SimResult.load(tmp_path / "future.npz")
