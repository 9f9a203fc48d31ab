"""Parameter presets, conversions and validation (every rule has a test)."""

from __future__ import annotations

import math

import pytest

from dipcontrol import ParameterError, Params


def test_paper_preset_is_table_one():
    p = Params.preset("habib-ayankoso")
    assert (p.M, p.m1, p.m2, p.g) == (0.7, 0.5, 0.3, 9.8)
    assert (p.L1, p.l1, p.L2, p.l2, p.J1, p.J2) == (0.45, 0.45, 0.35, 0.35, 0.005, 0.005)
    assert (p.b0, p.b1, p.b2) == (0.0, 0.0, 0.0)


def test_uniform_rods():
    p = Params.preset("uniform-rods")
    assert p.l1 == pytest.approx(0.225) and p.l2 == pytest.approx(0.175)
    assert pytest.approx(0.5 * 0.45**2 / 12) == p.J1 and pytest.approx(0.3 * 0.35**2 / 12) == p.J2
    q = Params.uniform_rods(M=2, m1=1, m2=1, L1=1, L2=0.5, b0=0.1)
    assert (q.l1, q.l2, q.J1, q.J2, q.b0) == (0.5, 0.25, pytest.approx(1 / 12), pytest.approx(0.25 / 12), 0.1)


def test_presets_listing_and_unknown():
    names = Params.presets()
    assert set(names) == {"habib-ayankoso", "uniform-rods"}
    assert all(isinstance(v, str) and v for v in names.values())
    with pytest.raises(ParameterError, match="known presets: habib-ayankoso, uniform-rods"):
        Params.preset("nope")


def test_dict_round_trip_and_preset_base():
    p = Params(M=1.2, b2=0.01)
    assert Params.from_dict(p.to_dict()) == p
    q = Params.from_dict({"preset": "uniform-rods", "M": 2.0})
    assert q.M == 2.0 and q.l1 == pytest.approx(0.225)


def test_unknown_key_is_an_error():
    with pytest.raises(ParameterError, match=r"unknown parameter.*mass"):
        Params.from_dict({"mass": 1.0})


def test_from_toml(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('preset = "uniform-rods"\nM = 1.5\n')
    assert Params.from_toml(f).M == 1.5
    g = tmp_path / "q.toml"
    g.write_text("[params]\nm1 = 0.6\n")
    assert Params.from_toml(g).m1 == 0.6
    bad = tmp_path / "bad.toml"
    bad.write_text("M = = 1")
    with pytest.raises(ParameterError, match="not valid TOML"):
        Params.from_toml(bad)
    with pytest.raises(ParameterError, match="cannot read"):
        Params.from_toml(tmp_path / "missing.toml")
    h = tmp_path / "h.toml"
    h.write_text("M = 1\nfoo = 2\n")
    with pytest.raises(ParameterError, match="foo"):
        Params.from_toml(h)


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("M", 0.0, "mass must be > 0"),
        ("m1", -1.0, "mass must be > 0"),
        ("m2", 0.0, "mass must be > 0"),
        ("L1", 0.0, "length must be > 0"),
        ("L2", -0.1, "length must be > 0"),
        ("l1", -0.01, "centre-of-mass distance"),
        ("l2", -1.0, "centre-of-mass distance"),
        ("J1", -1e-3, "inertia must be >= 0"),
        ("J2", -1.0, "inertia must be >= 0"),
        ("g", 0.0, "gravity must be > 0"),
        ("g", -9.8, "gravity must be > 0"),
        ("b0", -0.1, "friction"),
        ("b1", -0.1, "friction"),
        ("b2", -0.1, "friction"),
        ("M", math.nan, "finite"),
        ("g", math.inf, "finite"),
        ("m1", "heavy", "not a number"),
        ("m2", True, "not a number"),
    ],
)
def test_validation_rules(field, value, rule):
    with pytest.raises(ParameterError, match=rule) as info:
        Params(**{field: value})
    assert field in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("i", [1, 2])
def test_link_without_inertia_about_hinge(i):
    with pytest.raises(ParameterError, match=f"J{i}=0 and l{i}=0"):
        Params(**{f"J{i}": 0.0, f"l{i}": 0.0})
    Params(**{f"J{i}": 0.0})  # a point mass off the hinge is fine


def test_parameter_error_is_value_error():
    assert issubclass(ParameterError, ValueError)
    p = Params()
    with pytest.raises(AttributeError):
        p.M = 2.0  # frozen
