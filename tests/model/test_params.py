"""Parameter presets, conversions and validation (every rule has a test), for 2 and N links."""

from __future__ import annotations

import dataclasses
import math
import pickle

import pytest

from dipcontrol import ParameterError, Params
from dipcontrol.model.params import Link, param_names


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
    assert set(names) == {"habib-ayankoso", "uniform-rods", "cartpole", "triple"}
    assert all(isinstance(v, str) and v for v in names.values())
    with pytest.raises(ParameterError, match="known presets: cartpole, habib-ayankoso, triple, uniform-rods"):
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


def test_single_and_triple_presets():
    """cartpole: Gymnasium's CartPole-v1 (Barto, Sutton & Anderson 1983): 1 kg cart, 0.1 kg, half-length
    0.5 m, g = 9.8; triple: three 0.4 m, 0.1 kg uniform rods on a 1 kg cart."""
    c = Params.preset("cartpole")
    assert c.n_links == 1 and (c.M, c.g, c.b0) == (1.0, 9.8, 0.0)
    assert (c.m1, c.L1, c.l1, c.b1) == (0.1, 1.0, 0.5, 0.0) and pytest.approx(0.1 / 12) == c.J1
    t = Params.preset("triple")
    assert t.n_links == 3 and (t.M, t.g, t.b0) == (1.0, 9.81, 0.0)
    for i in (1, 2, 3):
        assert (getattr(t, f"m{i}"), getattr(t, f"L{i}"), getattr(t, f"l{i}")) == (0.1, 0.4, 0.2)
        assert getattr(t, f"J{i}") == pytest.approx(0.1 * 0.16 / 12) and getattr(t, f"b{i}") == 0.0
    assert Params().n_links == 2 and Params.preset("uniform-rods").n_links == 2


def test_double_names_are_views_of_the_links():
    p = Params(M=1.1, m1=0.4, L2=0.6, b2=0.02)
    assert p.links[0] == Link(m=0.4, L=0.45, l=0.45, J=0.005, b=0.0)
    assert p.links[1] == Link(m=0.3, L=0.6, l=0.35, J=0.005, b=0.02)
    assert Params(M=1.1, links=p.links) == p and hash(Params(M=1.1, links=p.links)) == hash(p)
    assert Params(*p.as_tuple()) == p == Params.from_tuple(p.as_tuple())
    assert p.as_tuple() == tuple(p.to_dict().values()) and tuple(p.to_dict()) == param_names(2)
    assert repr(Params()).startswith("Params(M=0.7, m1=0.5, m2=0.3, L1=0.45, L2=0.35, l1=0.45,")
    assert dataclasses.replace(p, m2=0.9, M=2.0) == Params(M=2.0, m1=0.4, m2=0.9, L2=0.6, b2=0.02)
    assert pickle.loads(pickle.dumps(p)) == p
    with pytest.raises(AttributeError, match="no m3"):
        _ = p.m3


def test_n_link_dict_and_toml_round_trip(tmp_path):
    t = Params.preset("triple")
    d = t.to_dict()
    assert (
        list(d) == ["M", "g", "b0", "links"] and len(d["links"]) == 3 and set(d["links"][0]) == set("mLlJb")
    )
    assert Params.from_dict(d) == t and Params.from_tuple(t.as_tuple()) == t
    assert len(t.as_tuple()) == 18 and param_names(3)[:4] == ("M", "m1", "m2", "m3")
    assert Params.from_dict({"preset": "triple", "L3": 0.5}).links[2].L == 0.5
    f = tmp_path / "single.toml"
    f.write_text("M = 2.0\n[[links]]\nm = 0.2\nL = 0.8\nl = 0.4\nJ = 0.01\n")
    single = Params.from_toml(f)
    assert single.n_links == 1 and (single.M, single.m1, single.J1, single.b1, single.g) == (
        2.0,
        0.2,
        0.01,
        0.0,
        9.8,
    )
    pickle.loads(pickle.dumps(t))  # the links travel to worker processes


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (
            lambda: Params(links=(Link(0.1, 0.4, 0.2, 0.001),) * 2 + (Link(0.1, 0.4, -0.2, 0.001),)),
            r"links\[2\]\.l",
        ),
        (
            lambda: Params(links=(Link(0.1, 0.4, 0.2, 0.001), Link(0.0, 0.4, 0.2, 0.001), Link(1, 1, 1, 1))),
            r"links\[1\]\.m",
        ),
        (lambda: Params(links=(Link(0.1, 0.4, 0.0, 0.0),)), r"links\[0\]\.J=0 and links\[0\]\.l=0"),
        (lambda: Params(links=(Link(0.1, "long", 0.2, 0.001),)), r"links\[0\]\.L='long' is not a number"),
        (lambda: Params(links=()), "non-empty sequence of Link"),
        (lambda: Params(links=({"m": 1},)), r"links\[0\] must be a Link"),
        (lambda: Params(m3=0.1), "have 2 link"),
        (lambda: Params(mass=0.1), "unknown parameter"),
        (lambda: Params.from_dict({"links": [{"m": 1.0, "L": 1.0}]}), r"links\[0\] needs.*missing l, J"),
        (lambda: Params.from_dict({"links": [{"m": 1, "L": 1, "l": 1, "J": 1, "k": 2}]}), "unknown k"),
        (lambda: Params.from_dict({"links": 3}), "list of tables"),
        (lambda: Params.from_tuple((1.0,) * 12), "5 N \\+ 3 entries"),
    ],
)
def test_n_link_validation_names_the_field(make, message):
    with pytest.raises(ParameterError, match=message) as info:
        make()
    assert "\n" not in str(info.value)
