"""Tests of dipcontrol.analysis.metrics against closed forms, SciPy root finding and python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from dipcontrol.analysis.metrics import StepInfo, max_abs, steady_state_error, step_info

DT = 1e-3  # sample step of the fine grids; interpolated crossings are O(DT^2) accurate


def _grid(t_end: float, dt: float = DT) -> np.ndarray:
    return np.linspace(0.0, t_end, round(t_end / dt) + 1)


def _nmp(t):
    """Step response of (1 - s)/(s + 1)^2: partial fractions give 1 - (1 + 2t) e^-t."""
    return 1.0 - (1.0 + 2.0 * t) * np.exp(-t)


@pytest.mark.parametrize("yinit", [None, 0.0])
def test_first_order(yinit):
    tau = 0.7
    t = _grid(12 * tau)
    s = step_info(t, 1.0 - np.exp(-t / tau), yfinal=1.0, yinit=yinit)
    assert s.rise_time == pytest.approx(tau * math.log(9.0), abs=1e-6)
    # Both bands coincide here: max|y - 1| = |1 - 0| = 1.
    assert s.settling_time == pytest.approx(tau * math.log(50.0), abs=1e-6)
    assert s.transient_time == pytest.approx(tau * math.log(50.0), abs=1e-6)
    assert s.overshoot == 0.0
    assert s.undershoot == 0.0
    assert s.definition == ("classic" if yinit is None else "r2021b")


def test_underdamped_second_order_closed_forms():
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = _grid(15.0)
    y = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + math.acos(zeta))
    s = step_info(t, y, yfinal=1.0)
    decay = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert s.overshoot == pytest.approx(100 * decay, rel=1e-5)
    assert s.peak == pytest.approx(1 + decay, rel=1e-6)
    assert s.settling_max == pytest.approx(1 + decay, rel=1e-6)
    assert s.peak_time == pytest.approx(math.pi / wd, abs=DT)
    # After rising past 0.9 the lowest point is the first trough, at t = 2 pi / wd.
    assert s.settling_min == pytest.approx(1 - decay**2, rel=1e-6)

    # Settling: the last crossing of the 2 % band, refined on the closed form.
    def f(x):
        return 1 - math.exp(-zeta * wn * x) / math.sqrt(1 - zeta**2) * math.sin(wd * x + math.acos(zeta))

    k = np.nonzero(np.abs(y - 1) > 0.02)[0][-1]
    edge = 1 + 0.02 * np.sign(y[k] - 1)
    ts = brentq(lambda x: f(x) - edge, t[k], t[k + 1], xtol=1e-12)
    assert s.settling_time == pytest.approx(ts, abs=1e-6)


@pytest.mark.parametrize("a", [math.radians(5.0), -math.radians(5.0)])
@pytest.mark.parametrize("yinit_is_start", [False, True])
def test_decay_to_zero_from_a_nonzero_start(a, yinit_is_start):
    tau = 0.4
    t = _grid(10 * tau)
    s = step_info(t, a * np.exp(-t / tau), yfinal=0.0, yinit=a if yinit_is_start else None)
    # 90 % of the way from a to 0 at y = 0.1 a (t = tau ln 10), 10 % at y = 0.9 a.
    assert s.rise_time == pytest.approx(tau * math.log(10.0) - tau * math.log(1 / 0.9), abs=1e-6)
    assert s.settling_time == pytest.approx(tau * math.log(50.0), abs=1e-6)
    assert s.peak == pytest.approx(abs(a))
    assert s.peak_time == 0.0
    assert s.overshoot == 0.0
    assert s.undershoot == 0.0
    assert s.yinit == a


def test_non_minimum_phase_undershoot():
    t = _grid(20.0)
    s = step_info(t, _nmp(t), yfinal=1.0)
    # y' = (2t - 1) e^-t: the minimum is at t = 1/2, y = 1 - 2 e^-1/2.
    assert s.undershoot == pytest.approx(100 * (2 * math.exp(-0.5) - 1), rel=1e-6)
    assert s.overshoot == 0.0
    t10 = brentq(lambda x: _nmp(x) - 0.1, 0.5, 5.0, xtol=1e-12)
    t90 = brentq(lambda x: _nmp(x) - 0.9, 0.5, 10.0, xtol=1e-12)
    assert s.rise_time == pytest.approx(t90 - t10, abs=1e-6)


def test_definitions_differ_where_they_should():
    # Classic band: 2 % of max|y - 1| = 2 e^-1/2 (the undershoot); R2021b band: 2 % of |1 - 0|.
    t = _grid(20.0)
    y = _nmp(t)
    classic = step_info(t, y, yfinal=1.0)
    new = step_info(t, y, yfinal=1.0, yinit=0.0)
    ts_classic = brentq(lambda x: 1 - _nmp(x) - 0.02 * 2 * math.exp(-0.5), 1.0, 20.0, xtol=1e-12)
    ts_new = brentq(lambda x: 1 - _nmp(x) - 0.02, 1.0, 20.0, xtol=1e-12)
    assert classic.settling_time == pytest.approx(ts_classic, abs=1e-6)
    assert classic.transient_time == classic.settling_time
    assert new.settling_time == pytest.approx(ts_new, abs=1e-6)
    assert new.transient_time == pytest.approx(ts_classic, abs=1e-6)
    assert new.settling_time > classic.settling_time + 0.1


def test_definitions_differ_on_an_initial_offset():
    # y(0+) = 1/2 with nothing before the step (direct feedthrough): the classic definition
    # measures from y[0] = 1/2, the R2021b one from yinit = 0.
    t = _grid(10.0)
    y = 1 - 0.5 * np.exp(-t)
    classic = step_info(t, y)
    new = step_info(t, y, yinit=0.0)
    yf = y[-1]  # the default yfinal
    # Classic: y = 1/2 + 0.1 (yf - 1/2) and 1/2 + 0.9 (yf - 1/2); band 2 % of yf - 1/2.

    def t_of(level):
        return -math.log((1 - level) / 0.5)

    assert classic.rise_time == pytest.approx(
        t_of(0.5 + 0.9 * (yf - 0.5)) - t_of(0.5 + 0.1 * (yf - 0.5)), abs=1e-6
    )
    assert classic.settling_time == pytest.approx(t_of(yf - 0.02 * (yf - 0.5)), abs=1e-6)
    # R2021b: 10 % of the way from 0 is already passed at t = 0; band 2 % of yf - 0.
    assert new.rise_time == pytest.approx(t_of(0.9 * yf), abs=1e-6)
    assert new.settling_time == pytest.approx(t_of(yf - 0.02 * yf), abs=1e-6)
    assert new.transient_time == pytest.approx(classic.settling_time, abs=1e-12)
    assert new.yinit == 0.0
    assert classic.yinit == 0.5


@pytest.mark.parametrize("yinit", [None, 0.0])
def test_sustained_oscillation_does_not_settle(yinit):
    t = _grid(10.5)  # ends on a crest (y = 2), outside any 2 % band around 1
    s = step_info(t, 1 - np.cos(2 * np.pi * t), yfinal=1.0, yinit=yinit)
    assert math.isnan(s.settling_time)
    assert math.isnan(s.transient_time)


def test_record_ending_outside_the_band():
    t = _grid(2.0)
    y = 1 - np.exp(-t)  # still 13.5 % short of yfinal = 1 at t = 2, below 90 % (t = ln 10)
    s = step_info(t, y, yfinal=1.0)
    assert math.isnan(s.settling_time)
    assert math.isnan(s.rise_time)  # never risen: no 90 % crossing
    assert math.isnan(s.settling_min)
    assert math.isnan(s.settling_max)
    diverging = step_info(t, np.expm1(t), yfinal=1.0, yinit=0.0)
    assert diverging.rise_time == pytest.approx(math.log(1.9) - math.log(1.1), abs=1e-6)
    assert math.isnan(diverging.settling_time)


def test_constant_signal():
    t = _grid(1.0, 0.1)
    s = step_info(t, np.full(t.size, 2.0))
    for name in ("rise_time", "overshoot", "undershoot", "settling_min", "settling_max"):
        assert math.isnan(getattr(s, name)), name
    assert s.settling_time == 0.0  # never leaves the band
    assert s.peak == 2.0
    assert s.peak_time == 0.0


_SYSTEMS = {
    "underdamped": control.tf([4.0], [1.0, 1.2, 4.0]),
    "third order": control.tf([8.0, 18.0, 32.0], [1.0, 6.0, 14.0, 24.0]),
    "negative gain": control.tf([-3.0], [0.5, 1.0]),
    "non-minimum phase": control.tf([-1.0, 1.0], [1.0, 2.0, 1.0]),
}


@pytest.mark.parametrize("name", list(_SYSTEMS))
def test_against_python_control(name):
    """python-control reads times off sample indices and measures from 0 with band ST |yfinal|:
    our R2021b definition with yinit = 0. Times agree to one sample, levels exactly."""
    dt = 5e-3
    t = _grid(20.0, dt)
    y = control.step_response(_SYSTEMS[name], T=t).outputs
    ref = control.step_info(y, T=t)
    for ours in (step_info(t, y), step_info(t, y, yinit=0.0)):  # y[0] = 0 for these systems
        for key in ("Overshoot", "Undershoot", "Peak", "PeakTime", "SettlingMin", "SettlingMax"):
            assert ours.matlab_names()[key] == pytest.approx(ref[key], rel=1e-12, abs=1e-12), key
        assert abs(ours.rise_time - ref["RiseTime"]) < dt
    new = step_info(t, y, yinit=0.0)
    assert 0.0 < ref["SettlingTime"] - new.settling_time <= dt


def test_result_dicts():
    t = _grid(5.0, 0.01)
    s = step_info(t, 1 - np.exp(-t))
    assert isinstance(s, StepInfo)
    d = s.to_dict()
    assert set(d) == {
        "rise_time",
        "transient_time",
        "settling_time",
        "settling_min",
        "settling_max",
        "overshoot",
        "undershoot",
        "peak",
        "peak_time",
        "yinit",
        "yfinal",
        "definition",
        "settling_band",
    }
    assert all(type(v) is float for k, v in d.items() if k != "definition")
    assert d["definition"] == "classic"
    m = s.matlab_names()
    assert list(m) == [
        "RiseTime",
        "TransientTime",
        "SettlingTime",
        "SettlingMin",
        "SettlingMax",
        "Overshoot",
        "Undershoot",
        "Peak",
        "PeakTime",
    ]
    assert m["RiseTime"] == s.rise_time
    with pytest.raises(AttributeError):
        s.peak = 0.0  # frozen


def test_steady_state_error_and_max_abs():
    y = np.concatenate([np.zeros(90), np.full(10, 1.1)])
    assert steady_state_error(y, 1.0, tail=0.1) == pytest.approx(0.1)
    assert steady_state_error(y, 1.0, tail=0.2) == pytest.approx(abs(0.55 - 1.0))
    assert steady_state_error(y, 0.0, tail=1e-6) == pytest.approx(1.1)  # at least one sample
    batch = np.stack([y, -y])
    np.testing.assert_allclose(steady_state_error(batch, [1.0, -1.0], tail=0.1), [0.1, 0.1])
    assert max_abs([0.5, -3.0, 2.0]) == 3.0
    assert max_abs(np.array([[1.0, -4.0], [2.0, 0.0]])) == 4.0


_T = np.linspace(0.0, 1.0, 11)
_Y = 1 - np.exp(-5 * _T)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"t": _T[:-1]}, "same length"),
        ({"t": _T[:1], "y": _Y[:1]}, "at least 2 samples"),
        ({"t": _T[::-1]}, "strictly increasing"),
        ({"t": np.r_[_T[:5], _T[4:10]]}, "strictly increasing"),
        ({"t": _T.reshape(1, -1)}, "1-D"),
        ({"y": np.r_[_Y[:-1], np.nan]}, "NaN or inf"),
        ({"t": np.r_[_T[:-1], np.inf]}, "NaN or inf"),
        ({"y": ["a"] * 11}, "real numbers"),
        ({"yfinal": np.nan}, "yfinal must be finite"),
        ({"yfinal": [1.0, 2.0]}, "yfinal must be a scalar"),
        ({"yinit": "zero"}, "yinit must be a real number"),
        ({"settling_threshold": 0.0}, "settling_threshold"),
        ({"settling_threshold": 1.0}, "settling_threshold"),
        ({"rise_limits": (0.9, 0.1)}, "0 <= lo < hi <= 1"),
        ({"rise_limits": (-0.1, 0.9)}, "0 <= lo < hi <= 1"),
        ({"rise_limits": (0.1, 0.5, 0.9)}, "pair"),
    ],
)
def test_step_info_validation(kwargs, message):
    args = {"t": _T, "y": _Y, **kwargs}
    with pytest.raises(ValueError, match=message):
        step_info(**args)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: steady_state_error([], 0.0), "at least one sample"),
        (lambda: steady_state_error(3.0, 0.0), "at least one sample"),
        (lambda: steady_state_error([1.0, np.nan], 0.0), "finite"),
        (lambda: steady_state_error([1.0, 2.0], np.inf), "finite"),
        (lambda: steady_state_error([1.0, 2.0], 0.0, tail=0.0), "tail"),
        (lambda: steady_state_error([1.0, 2.0], 0.0, tail=1.5), "tail"),
        (lambda: steady_state_error(np.ones((2, 5)), [1.0, 2.0, 3.0]), "broadcast"),
        (lambda: max_abs([]), "empty"),
        (lambda: max_abs([1.0, np.inf]), "NaN or inf"),
    ],
)
def test_scalar_metric_validation(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize(
    ("num", "den", "published"),
    [
        # MathWorks "Numeric Values of Time-Domain System Characteristics" example.
        (
            [8.0, 18.0, 32.0],
            [1.0, 6.0, 14.0, 24.0],
            {
                "RiseTime": 0.2087,
                "SettlingTime": 3.4972,
                "SettlingMin": 1.1956,
                "SettlingMax": 1.6871,
                "Overshoot": 26.5302,
                "Peak": 1.6871,
                "PeakTime": 0.5987,
            },
        ),
        # MathWorks stepinfo reference page, "Step-Response Characteristics of Dynamic System".
        (
            [1.0, 5.0, 5.0],
            [1.0, 1.65, 5.0, 6.5, 2.0],
            {
                "RiseTime": 3.8456,
                "SettlingTime": 27.9762,
                "SettlingMin": 2.0689,
                "SettlingMax": 2.6873,
                "Overshoot": 7.4915,
                "Peak": 2.6873,
                "PeakTime": 8.0530,
            },
        ),
    ],
)
def test_against_matlab_published_examples(num, den, published):
    """MATLAB (R2021b+, yinit = 0, yfinal = DC gain) samples its own, coarser grid, so its peak
    sits slightly below the true one; tolerances allow for that, not for a different rule."""
    sys = control.tf(num, den)
    t = _grid(40.0)
    y = control.step_response(sys, T=t).outputs
    yf = float(control.dcgain(sys))
    for ours in (step_info(t, y, yfinal=yf, yinit=0.0), step_info(t, y, yfinal=yf)):
        got = ours.matlab_names()
        assert got["Undershoot"] == 0.0
        assert got["TransientTime"] == pytest.approx(published["SettlingTime"], rel=5e-4)
        for key in ("RiseTime", "SettlingTime", "SettlingMin", "SettlingMax", "Peak"):
            assert got[key] == pytest.approx(published[key], rel=1e-3), key
        assert got["Overshoot"] == pytest.approx(published["Overshoot"], rel=5e-3)
        assert got["PeakTime"] == pytest.approx(published["PeakTime"], abs=0.05)


def test_settling_band_is_the_band_the_settling_time_enters():
    t = _grid(5.0, 0.01)
    y = 1 - np.exp(-t)
    classic = step_info(t, y)
    assert classic.settling_band == pytest.approx(0.02 * np.max(np.abs(y - y[-1])))
    after = t > classic.settling_time
    assert np.all(np.abs(y[after] - y[-1]) <= classic.settling_band)
    modern = step_info(t, y, yinit=0.0, yfinal=1.0)
    assert modern.settling_band == pytest.approx(0.02)
