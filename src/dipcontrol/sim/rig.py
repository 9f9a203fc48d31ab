"""Everything a real rig does between the controller and the plant, in one value.

A leaf module: :class:`RigEffects` describes the effects, and the functions here are the one
implementation of what every loop shares: :func:`sensor_noise` (a measurement's noise draw),
:func:`force_noise_draw` (a run's force noise) and :func:`velocity_estimate` (velocities from
differences, optionally low-passed). The fixed-step loop (:mod:`dipcontrol.sim.sampled`), the
batch kernel (:mod:`dipcontrol.sim.batch`), the emulator and the hardware loop apply them, so
that controllers stay pure (as in dfki's double_pendulum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dipcontrol.errors import ConfigError, warn_deprecated
from dipcontrol.validation import count, positive


def sensor_noise(rng: np.random.Generator, std: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """One measurement's noise (ny,): ``rng.normal(0, 1, ny) * std`` (m, rad), ny = ``len(std)``.

    Successive calls on ``default_rng(seed)`` give the rows of ``default_rng(seed).normal(0, 1,
    (n_samples, ny)) * std``, the batch kernel's pre-drawn noise.
    """
    std = np.asarray(std, dtype=float)
    return rng.normal(0.0, 1.0, std.size) * std


def force_noise_draw(seed: int, std: float, n_samples: int) -> np.ndarray:
    """The force noise (n_samples,) N of a run: ``default_rng([seed, 1]).normal(0, std)`` per
    controller sample (its own stream, apart from the sensor noise drawn from ``seed``)."""
    return np.random.default_rng([seed, 1]).normal(0.0, 1.0, n_samples) * std


def velocity_estimate(vel: Any, y: Any, y_prev: Any, dt: float, tau: float) -> Any:
    """The next velocity estimate from two measurements ``dt`` seconds apart (scalars or arrays).

    The backward difference ``d = (y - y_prev) / dt`` when ``tau`` is 0, else ``d`` through a
    first-order low-pass of time constant ``tau`` (s): ``vel + dt / (tau + dt) (d - vel)``, from
    the previous estimate ``vel``. Plain arithmetic, so that the batch kernel compiles it too.
    """
    diff = (y - y_prev) / dt
    if tau == 0.0:
        return diff
    return vel + dt / (tau + dt) * (diff - vel)


Push = tuple[float, float, int, float]
"""A pulse ``(t_on, t_off, channel, size)``: from the first controller sample at ``t >= t_on`` to
the last before ``t_off`` (s), a force ``size`` (N) on the cart (channel 0) or a torque (N m) on
link k (channel k = 1..N, on its absolute angle), held over each sample."""

_OFF_BY_DEFAULT = {"force_noise_std": 0.0, "response": 1.0, "pushes": (), "velocity_tau": 0.0}
"""Fields that :meth:`RigEffects.to_dict` leaves out at these values (they are off)."""


def _checked_pushes(pushes: Any) -> tuple[Push, ...]:
    """``pushes`` as a tuple of :data:`Push` (ConfigError on a malformed pulse)."""
    rule = "pulses (t_on, t_off >= t_on (s), channel 0 (cart) or k >= 1 (link k), size (N or N m))"
    try:
        arr = np.asarray(pushes, dtype=float).reshape(-1, 4)
    except (TypeError, ValueError):
        raise ConfigError(f"pushes must be {rule}, got {pushes!r}") from None
    channel = arr[:, 2]
    whole = np.all(channel >= 0) and np.all(channel == np.floor(channel))
    if not (np.all(np.isfinite(arr)) and np.all(arr[:, 1] >= arr[:, 0]) and whole):
        raise ConfigError(f"pushes must be {rule}, got {pushes!r}")
    return tuple((float(a), float(b), int(c), float(d)) for a, b, c, d in arr)


@dataclass(frozen=True)
class RigEffects:
    """What a rig does between the controller and the plant (SI units); ``None`` or 0 means off.

    Plant side (:func:`dipcontrol.simulate`, :func:`~dipcontrol.sim.batch.simulate_batch` and the
    emulator apply them): sensor noise, quantisation, delay, actuator lag, force noise, the
    response law and pushes. Loop side (every loop, the hardware one too): the sample time and
    the velocity estimate.

    Parameters
    ----------
    sample_time : float, optional
        Controller period ``Ts`` (s); default the controller's own, else the loop's step ``dt``.
    noise_std : tuple of float, optional
        Standard deviations of the noise on the measured outputs ``[x, theta1, ..., thetaN]``
        (m, rad, ...), N + 1 numbers (3 for the double); a scalar is shared by the double's 3.
    counts_per_rev : int, optional
        Angle encoder counts per revolution (quantisation of every angle).
    cart_resolution : float, optional
        Cart encoder resolution (m per count).
    delay : float, optional
        Computation delay between sampling and applying the force (s), >= 0; default 0.
    actuator_tau : float, optional
        Time constant of a first-order actuator lag (s), >= 0; default 0.
    seed : int, optional
        Seed of the noise generators, >= 0; default 0: the sensor noise draws from
        ``default_rng(seed)`` (:func:`sensor_noise`), the force noise from
        ``default_rng([seed, 1])`` (:func:`force_noise_draw`).
    force_noise_std : float, optional
        Standard deviation of the noise added to the command at each controller sample, before
        the response law and the saturation (N), >= 0; default 0.
    response : float, optional
        Factor ``k`` in (0, inf) of the response law ``u = u_prev + k (u_des - u_prev)`` per
        controller sample, ``u_prev`` the last (saturated) command, 0 at the start; default 1
        (none).
    pushes : tuple of (t_on, t_off, channel, size), optional
        Pulses of force on the cart or torque on a link (:data:`Push`); default none.
    velocity_tau : float, optional
        Time constant of the low-pass on the differenced velocities (s), >= 0; default 0 (plain
        backward differences, :func:`velocity_estimate`).

    Raises
    ------
    ConfigError
        On a value out of range.
    """

    sample_time: float | None = None
    noise_std: tuple[float, ...] | None = None
    counts_per_rev: int | None = None
    cart_resolution: float | None = None
    delay: float = 0.0
    actuator_tau: float = 0.0
    seed: int = 0
    force_noise_std: float = 0.0
    response: float = 1.0
    pushes: tuple[Push, ...] = ()
    velocity_tau: float = 0.0

    def __post_init__(self) -> None:
        positive("sample_time", self.sample_time, allow_none=True, unit="s")
        count("seed", self.seed)
        if self.noise_std is not None:
            rule = "one number >= 0 per measured output [x, theta1, ..., thetaN] (m, rad, ...)"
            try:
                arr = np.asarray(self.noise_std, float)
                std = tuple(float(v) for v in (np.full(3, arr) if arr.ndim == 0 else arr.reshape(-1)))
            except (TypeError, ValueError):
                raise ConfigError(f"noise_std must be {rule}, got {self.noise_std!r}") from None
            valid = all(math.isfinite(v) and v >= 0 for v in std)
            if np.ndim(self.noise_std) > 1 or len(std) < 2 or not valid:
                raise ConfigError(f"noise_std must be {rule}, got {self.noise_std!r}")
            object.__setattr__(self, "noise_std", std)
        if self.counts_per_rev is not None and not (
            isinstance(self.counts_per_rev, int) and self.counts_per_rev > 0
        ):
            raise ConfigError(f"counts_per_rev must be a whole number > 0, got {self.counts_per_rev!r}")
        positive("cart_resolution", self.cart_resolution, allow_none=True, unit="m")
        positive("delay", self.delay, allow_zero=True, unit="s")
        positive("actuator_tau", self.actuator_tau, allow_zero=True, unit="s")
        positive("force_noise_std", self.force_noise_std, allow_zero=True, unit="N")
        positive("response", self.response)
        positive("velocity_tau", self.velocity_tau, allow_zero=True, unit="s")
        object.__setattr__(self, "pushes", _checked_pushes(self.pushes))

    @property
    def sensor_effects(self) -> bool:
        """Whether the measurement differs from the state: noise or quantisation."""
        return (
            bool(self.noise_std and any(self.noise_std))
            or self.counts_per_rev is not None
            or self.cart_resolution is not None
        )

    @property
    def measured(self) -> bool:
        """Whether a state-feedback controller sees measurements (positions and differenced
        velocities) rather than the state: sensor effects or a velocity filter."""
        return self.sensor_effects or self.velocity_tau > 0

    @property
    def actuator_effects(self) -> bool:
        """Whether the command or the plant is disturbed: force noise, a response law or pushes."""
        return self.force_noise_std > 0 or self.response != 1.0 or bool(self.pushes)

    @property
    def active(self) -> bool:
        """Whether any effect is on: measurements, actuator effects, delay, lag or a sample time."""
        return (
            self.measured
            or self.actuator_effects
            or self.delay > 0
            or self.actuator_tau > 0
            or self.sample_time is not None
        )

    def pushes_at(self, t: float, n_links: int) -> np.ndarray:
        """The pushes on at time t (s), summed per channel (N + 1,): cart force (N), link torques (N m)."""
        out = np.zeros(n_links + 1)
        for t_on, t_off, channel, size in self.pushes:
            if t_on <= t < t_off:
                out[channel] += size
        return out

    def measure(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """y = [x, theta1, ..., thetaN] of a state (2N+2,) with noise and quantisation."""
        y = x[0::2].copy()
        if self.noise_std is not None:
            if len(self.noise_std) != len(y):
                raise ConfigError(
                    f"noise_std has {len(self.noise_std)} entries but the plant measures {len(y)} "
                    "outputs [x, theta1, ..., thetaN]; give one standard deviation per output"
                )
            y += sensor_noise(rng, self.noise_std)
        if self.cart_resolution is not None:
            y[0] = np.round(y[0] / self.cart_resolution) * self.cart_resolution
        if self.counts_per_rev is not None:
            q = 2 * np.pi / self.counts_per_rev
            y[1:] = np.round(y[1:] / q) * q
        return y

    def to_dict(self) -> dict[str, Any]:
        """The fields that are set (not None; the actuator effects and the velocity filter only
        when on), as a dict."""
        return {
            k: v
            for k, v in self.__dict__.items()
            if v is not None and not (k in _OFF_BY_DEFAULT and v == _OFF_BY_DEFAULT[k])
        }


def effects_with_loose(
    where: str, effects: RigEffects | None, loose: dict[str, Any], names: tuple[str, ...]
) -> RigEffects | None:
    """``effects``, or the deprecated loose keywords ``loose`` (fields ``names`` of
    :class:`RigEffects`) of ``where`` as one, with a :class:`DeprecationWarning`.

    ConfigError when both are given; TypeError on a keyword that is not one of ``names``.
    """
    unknown = sorted(set(loose) - set(names))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument(s) {', '.join(unknown)}")
    if not loose:
        return effects
    if effects is not None:
        raise ConfigError(f"give {where} effects or {', '.join(sorted(loose))}, not both")
    warn_deprecated(f"{where}'s {', '.join(sorted(loose))}", "pass effects=RigEffects(...)", stacklevel=4)
    std = loose.get("noise_std")
    return RigEffects(**{**loose, "noise_std": tuple(std) if np.ndim(std) else std})
