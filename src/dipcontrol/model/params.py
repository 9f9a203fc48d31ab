"""Physical parameters of the double inverted pendulum on a cart.

One parameterisation covers the three seeds: the paper's point-like links (``l = L``, small
``J``), the Japanese derivation's uniform rods (half lengths ``l = L/2``, ``J = m L^2 / 12``) and
the course report's general links (``l``, ``L`` and ``J`` independent).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dipcontrol.errors import ParameterError
from dipcontrol.formats import read_toml

_PRESETS: dict[str, str] = {
    "habib-ayankoso": "Habib & Ayankoso, Table I, with the geometry of eqs. (5)-(6): l = L, J = 0.005 kg m^2",
    "uniform-rods": "Table I masses and lengths as uniform slender rods: l = L/2, J = m L^2/12 "
    "(the Japanese derivation's convention)",
}


@dataclass(frozen=True)
class Params:
    """Physical parameters of the cart and both links (SI units).

    The defaults are the ``habib-ayankoso`` preset.

    Parameters
    ----------
    M, m1, m2 : float
        Masses of the cart and of links 1 and 2 (kg), > 0.
    L1, L2 : float
        Link lengths (m), > 0: hinge 2 sits at distance ``L1`` from hinge 1; ``L2`` places the tip.
    l1, l2 : float
        Distance from each link's hinge to its centre of mass (m), >= 0.
    J1, J2 : float
        Inertia of each link about its own centre of mass (kg m^2), >= 0.
    g : float
        Gravitational acceleration (m/s^2), > 0.
    b0 : float
        Viscous friction of the cart (N s/m), >= 0.
    b1 : float
        Viscous friction of joint 1, on ``theta1`` (N m s/rad), >= 0.
    b2 : float
        Viscous friction of joint 2, on the relative angle ``theta2 - theta1`` (N m s/rad), >= 0.

    Raises
    ------
    ParameterError
        When a value is not a finite number or breaks its rule.
    """

    M: float = 0.7
    m1: float = 0.5
    m2: float = 0.3
    L1: float = 0.45
    L2: float = 0.35
    l1: float = 0.45
    l2: float = 0.35
    J1: float = 0.005
    J2: float = 0.005
    g: float = 9.8
    b0: float = 0.0
    b1: float = 0.0
    b2: float = 0.0

    def __post_init__(self) -> None:
        rules = (
            (("M", "m1", "m2"), lambda v: v > 0, "a mass must be > 0 kg"),
            (("L1", "L2"), lambda v: v > 0, "a link length must be > 0 m"),
            (("l1", "l2"), lambda v: v >= 0, "a centre-of-mass distance must be >= 0 m"),
            (("J1", "J2"), lambda v: v >= 0, "an inertia must be >= 0 kg m^2"),
            (("g",), lambda v: v > 0, "gravity must be > 0 m/s^2 (it points down)"),
            (("b0", "b1", "b2"), lambda v: v >= 0, "friction must be >= 0"),
        )
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter {field.name}={value!r} is not a number; give a float")
            if not math.isfinite(value):
                raise ParameterError(f"parameter {field.name}={value!r} must be finite")
            object.__setattr__(self, field.name, float(value))
        for names, ok, rule in rules:
            for name in names:
                if not ok(getattr(self, name)):
                    raise ParameterError(f"parameter {name}={getattr(self, name)!r}: {rule}")
        for i in (1, 2):
            if getattr(self, f"J{i}") == 0 and getattr(self, f"l{i}") == 0:
                raise ParameterError(
                    f"parameters J{i}=0 and l{i}=0: link {i} has no inertia about its hinge "
                    f"(the mass matrix is singular); make J{i} > 0 or l{i} > 0"
                )

    # ---------------------------------------------------------------- constructors
    @classmethod
    def presets(cls) -> dict[str, str]:
        """Names of the presets with a one-line description each."""
        return dict(_PRESETS)

    @classmethod
    def preset(cls, name: str) -> Params:
        """Build a named preset (see :meth:`presets`)."""
        if name == "habib-ayankoso":
            return cls()
        if name == "uniform-rods":
            base = cls()
            return cls.uniform_rods(M=base.M, m1=base.m1, m2=base.m2, L1=base.L1, L2=base.L2, g=base.g)
        raise ParameterError(f"unknown preset {name!r}; known presets: {', '.join(sorted(_PRESETS))}")

    @classmethod
    def uniform_rods(
        cls,
        *,
        M: float,
        m1: float,
        m2: float,
        L1: float,
        L2: float,
        g: float = 9.8,
        b0: float = 0.0,
        b1: float = 0.0,
        b2: float = 0.0,
    ) -> Params:
        """Links as uniform slender rods: ``l = L/2``, ``J = m L^2 / 12``."""
        return cls(
            M=M,
            m1=m1,
            m2=m2,
            L1=L1,
            L2=L2,
            l1=L1 / 2,
            l2=L2 / 2,
            J1=m1 * L1**2 / 12,
            J2=m2 * L2**2 / 12,
            g=g,
            b0=b0,
            b1=b1,
            b2=b2,
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Params:
        """Build from a mapping of field names; an optional ``preset`` key gives the base.

        Keys not given keep the base's values (the ``habib-ayankoso`` preset without ``preset``).
        Unknown keys are an error.
        """
        if not isinstance(data, dict):
            raise ParameterError(f"parameters must be a table of name = value, got {data!r}")
        data = dict(data)
        base = cls.preset(data.pop("preset")) if "preset" in data else cls()
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(unknown)}; known: preset, {', '.join(known)}"
            )
        return dataclasses.replace(base, **data)

    @classmethod
    def from_toml(cls, path: str | Path) -> Params:
        """Read a TOML file holding the parameters at top level or in a ``[params]`` table.

        The file is read by :func:`read_toml` (regular files up to 10 MiB; ParameterError).
        """
        data = read_toml(path, "parameter file", error=ParameterError)
        if set(data) == {"params"}:
            data = data["params"]
        return cls.from_dict(data)

    # ---------------------------------------------------------------- views
    def to_dict(self) -> dict[str, float]:
        """All fields as a plain dict (round-trips through :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    def as_tuple(self) -> tuple[float, ...]:
        """Field values in the order of :data:`dipcontrol.model.symbolic.PARAM_NAMES`."""
        return dataclasses.astuple(self)
