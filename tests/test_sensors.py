"""The sensor layer (hydrobs.sim.sensors): quantization exact in counts, delay exact in whole
periods, noise statistics within confidence bounds, same seed same run, faults at their
onsets, and no effect at all when absent or ideal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.sim import Controller, Plant, Sensor, SensorFault, SensorSet, simulate


class Ramp(Plant):
    """q1 = t, q2 = 2 + sin(3 t) exactly (the state is the time): known true values."""

    state_labels = ("s",)
    input_labels = ("u",)

    def deriv(self, t, x, u):
        return np.array([1.0])

    def measure(self, t, x):
        s = float(x[0])
        return {"q": np.array([s, 2.0 + math.sin(3.0 * s)]), "P": np.array([1e7])}


class Seen(Controller):
    """Records every measurement it is given (and returns a zero input)."""

    dt = 1e-3

    def reset(self, t0, y0):
        self.seen = []

    def step(self, t, y):
        self.seen.append({k: np.array(v, dtype=float) for k, v in y.items()})
        return np.zeros(1), {}


def run(sensors=None, t_end=0.2):
    c = Seen()
    res = simulate(Ramp(), c, t_end=t_end, x0=[0.0], sensors=sensors)
    return res, np.array([s["q"] for s in c.seen]), np.array([s["P"] for s in c.seen])


def truth(res):
    """The true q at the ticks, from the recorded state (s = t up to round-off)."""
    s = res.x[:, 0]
    return np.stack([s, 2.0 + np.sin(3.0 * s)], axis=1)


def test_quantization_is_exact_in_counts():
    enc = Sensor.encoder(12)
    assert enc.step == 2 * math.pi / 4096
    res, q, _ = run(SensorSet({"q": enc}))
    tr = truth(res)
    n = np.round(tr / enc.step)                        # the counts, computed here
    assert np.array_equal(q, enc.step * n)
    assert np.array_equal(np.round(q / enc.step) * enc.step, q)      # q is a whole count
    assert np.max(np.abs(q - tr)) <= enc.step / 2 + 1e-15
    assert len(np.unique(q[:, 0])) < len(q)           # 1 ms of q1 = t is below one count
    assert np.array_equal(res.y["q"], q)                # the result records what was seen


def test_adc_has_2_to_the_bits_codes_over_its_range():
    adc = Sensor.adc(8, 0.0, 0.1)
    assert adc.step == 0.1 / 256 and adc.range == (0.0, 255 * 0.1 / 256)
    res, q, _ = run(SensorSet({"q": adc}))
    codes = np.round(q / adc.step)
    assert np.array_equal(q, adc.step * codes)
    assert codes.min() == 0 and codes.max() == 255                  # q2 = 2 + ... saturates
    assert np.array_equal(codes[:, 1], np.full(len(q), 255.0))
    assert np.array_equal(codes[:, 0], np.round(np.clip(truth(res)[:, 0], 0, adc.range[1])
                                                / adc.step))


def test_delay_is_exact_in_whole_controller_periods():
    res, q, _ = run(SensorSet({"q": Sensor(delay=3)}))
    tr = truth(res)
    assert np.array_equal(q[3:], tr[:-3])
    assert np.array_equal(q[:3], np.repeat(tr[:1], 3, axis=0))      # before: the first sample


def test_noise_statistics_within_confidence_bounds():
    sigma = 0.01
    res, q, _ = run(SensorSet({"q": Sensor(noise_std=sigma)}, seed=5), t_end=2.0)
    e = (q - truth(res)).ravel()
    n = e.size                                                       # 4000 draws
    assert abs(e.mean()) < 4.0 * sigma / math.sqrt(n)
    # std: the sample variance's 4-sigma band, var(s^2) = 2 sigma^4 / (n - 1)
    assert abs(e.var(ddof=1) - sigma ** 2) < 4.0 * sigma ** 2 * math.sqrt(2.0 / (n - 1))
    # independent between ticks and entries: lag-1 correlation within 4 / sqrt(n)
    a = e.reshape(-1, 2)
    assert abs(np.corrcoef(a[1:, 0], a[:-1, 0])[0, 1]) < 4.0 / math.sqrt(a.shape[0])
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 4.0 / math.sqrt(a.shape[0])


def test_same_seed_same_run_other_seed_other_run():
    s = Sensor(noise_std=0.01)
    _, q1, _ = run(SensorSet({"q": s}, seed=1))
    _, q2, _ = run(SensorSet({"q": s}, seed=1))
    _, q3, _ = run(SensorSet({"q": s}, seed=2))
    assert np.array_equal(q1, q2) and not np.array_equal(q1, q3)


def test_bias_and_drift():
    res, q, _ = run(SensorSet({"q": Sensor(bias=0.5, drift=2.0)}))
    assert np.allclose(q - truth(res), 0.5 + 2.0 * res.t[:, None], rtol=0, atol=1e-14)


@pytest.mark.parametrize("kind,value", [("stuck", 0.0), ("dropout", 0.0), ("bias", 0.25),
                                        ("gain", 0.5)])
def test_sensor_faults_start_at_the_stated_time(kind, value):
    t_on = 0.1
    res, q, _ = run(SensorSet({"q": Sensor(faults=(SensorFault(kind, t_on, value,
                                                                  entries=(1,)),))}))
    tr = truth(res)
    before, after = res.t < t_on - 1e-12, res.t >= t_on - 1e-12
    assert np.array_equal(q[before], tr[before])                    # nothing before
    assert np.array_equal(q[:, 0], tr[:, 0])                        # the other entry untouched
    k_on = int(np.flatnonzero(after)[0])
    assert res.t[k_on] == pytest.approx(t_on)
    want = {"stuck": np.full(after.sum(), tr[k_on, 1]), "dropout": np.zeros(after.sum()),
            "bias": tr[after, 1] + 0.25, "gain": 0.5 * tr[after, 1]}[kind]
    assert np.allclose(q[after, 1], want, rtol=0, atol=1e-15)


def test_absent_or_ideal_sensors_change_nothing_bit_for_bit():
    ref, q_ref, p_ref = run()
    for ss in (SensorSet({}), SensorSet({"q": Sensor()}),
               # not ideal (a fault that never starts): the bound path, still transparent
               SensorSet({"q": Sensor(faults=(SensorFault("bias", 1e9, 1.0),)),
                          "P": Sensor(faults=(SensorFault("gain", 1e9, 2.0),))})):
        res, q, p = run(ss)
        assert np.array_equal(q, q_ref) and np.array_equal(p, p_ref)
        assert np.array_equal(res.x, ref.x) and np.array_equal(res.u, ref.u)
        assert res.meta["sensors"]["seed"] == 0
    assert "sensors" not in ref.meta


def test_the_description_is_recorded_with_the_run():
    ss = SensorSet({"P": Sensor.pressure_transducer(250e5)}, seed=9)
    res, _, p = run(ss)
    d = res.meta["sensors"]
    assert d["seed"] == 9 and d["sensors"]["P"]["noise_std"] == pytest.approx(0.0025 * 250e5 / 2)
    assert "0.25 % of span" in d["sensors"]["P"]["source"]
    assert np.all(p != 1e7)                                       # noisy


def test_presets_figures():
    assert Sensor.encoder(17).step == pytest.approx(4.7937e-5, rel=1e-4)
    lc = Sensor.load_cell(2000.0)
    assert lc.noise_std == pytest.approx(0.4) and lc.step == 4000.0 / 2 ** 16
    assert lc.range == (-2000.0, -2000.0 + (2 ** 16 - 1) * lc.step)


@pytest.mark.parametrize("build,needle", [
    (lambda: Sensor(noise_std=-1.0), "noise_std"),
    (lambda: Sensor(noise_std="0.1"), "'0.1'"),
    (lambda: Sensor(delay=1.5), "1.5"),
    (lambda: Sensor(delay=True), "True"),
    (lambda: Sensor(range=(1.0, 0.0)), "range"),
    (lambda: SensorFault("melted", 0.1), "'melted'"),
    (lambda: SensorFault("stuck", -1.0), "-1"),
    (lambda: SensorFault("stuck", 0.1, entries=()), "entries"),
    (lambda: Sensor.encoder(0), "bits"),
    (lambda: SensorSet({"q": 0.01}), "Sensor"),
    (lambda: SensorSet({}, seed=-1), "seed"),
])
def test_bad_sensor_settings_are_named(build, needle):
    with pytest.raises(ParameterError) as exc:
        build()
    assert needle in str(exc.value)


def test_a_key_the_plant_does_not_measure_is_refused_before_any_tick():
    c = Seen()
    with pytest.raises(ParameterError, match="'v'"):
        simulate(Ramp(), c, t_end=0.01, x0=[0.0], sensors=SensorSet({"v": Sensor(noise_std=1.0)}))
    assert getattr(c, "seen", []) == []
    with pytest.raises(ParameterError, match="SensorSet"):
        simulate(Ramp(), c, t_end=0.01, x0=[0.0], sensors={"q": Sensor()})
