"""Gymnasium: dipcontrol's plant as an environment, and dipcontrol controllers on Gymnasium's envs.

``import dipcontrol.interop.gym`` registers ``dipcontrol/DoublePendulumCart-v0``
(:class:`DoublePendulumCartEnv`, 1000 steps per episode); without the import,
``gymnasium.make("dipcontrol.interop.gym:dipcontrol/DoublePendulumCart-v0")`` imports it for you.

:class:`ControllerPolicy` lets a dipcontrol controller drive a Gymnasium env through an adapter
(observation -> state, force -> action): :class:`StateObservation` for this env,
:class:`InvertedPendulumAdapter` and :class:`InvertedDoublePendulumAdapter` for Gymnasium's
MuJoCo ``InvertedPendulum`` (the single) and ``InvertedDoublePendulum`` (the double).

``gymnasium`` is an optional dependency (``pip install 'dipcontrol[gym]'``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from dipcontrol.errors import ConfigError

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - the gym extra is absent
    raise ImportError("dipcontrol.interop.gym needs gymnasium: pip install 'dipcontrol[gym]'") from None

from dipcontrol.control.contract import Controller, require_controller
from dipcontrol.model.integration import rk4_step
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim.outcome import classify
from dipcontrol.sim.rig import RigEffects
from dipcontrol.sim.trajectory import Trajectory
from dipcontrol.viz.animation import Animator

__all__ = [
    "ENV_ID",
    "ControllerPolicy",
    "DoublePendulumCartEnv",
    "EnvAdapter",
    "InvertedDoublePendulumAdapter",
    "InvertedPendulumAdapter",
    "StateObservation",
    "default_q",
]

ENV_ID = "dipcontrol/DoublePendulumCart-v0"
"""The id under which ``import dipcontrol.interop.gym`` registers :class:`DoublePendulumCartEnv`."""
DEFAULT_Q = (1.0, 0.1, 10.0, 0.1, 10.0, 0.1)
"""The double's default weights of the reward's quadratic cost (state order of the package):
1 on the cart, 10 on every angle, 0.1 on every rate (:func:`default_q` for N links)."""
DEFAULT_R = 1e-3
"""Default force weight of the reward's quadratic cost, 1/N^2."""


def default_q(n_links: int) -> tuple[float, ...]:
    """The reward's default state weights (2N+2,): 1 on the cart, 10 per angle, 0.1 per rate."""
    return (1.0, 0.1, *(10.0, 0.1) * n_links)


class DoublePendulumCartEnv(gymnasium.Env):
    """dipcontrol's nonlinear cart-pendulum (any number of links N) as a Gymnasium environment.

    Parameters
    ----------
    params : Params, optional
        The plant, any N; default ``Params()`` (the ``habib-ayankoso`` double).
    preset : str, optional
        Or a preset's name (not both).
    dt : float, optional
        Control period (s); default 0.02.
    u_max : float, optional
        Force limit (N), the action space; default 20.
    x_max : float, optional
        Track half-length (m); default 1.
    fall_angle : float, optional
        ``|theta_i|`` beyond which a link has fallen (rad); default pi/2, as ``simulate``.
    setpoint : float, optional
        Cart set-point (m); default 0.
    Q : array_like, shape (2N+2,) or (2N+2, 2N+2), optional
        State weight of the reward's cost (a diagonal, or the matrix); default
        :func:`default_q` (``DEFAULT_Q`` for the double).
    R : float, optional
        Force weight of the reward's cost (1/N^2); default ``DEFAULT_R``.
    healthy_reward : float, optional
        Reward per step while not terminated; default 1.
    reset_noise_scale : float, optional
        Spread of the initial state about upright (m, rad; m/s, rad/s); default 0.05.
    observation : {"state", "output"}, optional
        The state (2N+2,), or the measurement ``y`` (N+1,) through ``rig``'s sensor effects.
    rig : RigEffects, optional
        Sensor effects only (noise, quantisation); its seed is not used: the env's
        ``np_random`` draws the noise.
    render_mode : {None, "rgb_array"}, optional
        Rendering mode.
    render_dpi : float, optional
        Resolution of the frames; dpi 80 (default) gives 512 x 288.
    integration_step : float, optional
        Largest RK4 step (s); default 1e-3.

    Raises
    ------
    ConfigError
        On a bad argument, or a rig with delay or actuator lag (those need
        :func:`dipcontrol.simulate`).

    Notes
    -----
    - **observation**: the state ``[x, xdot, theta1, theta1dot, ..., thetaN, thetaNdot]`` (m,
      m/s, rad, rad/s; angles absolute from upright), or with ``observation="output"`` the
      measurement ``y = [x, theta1, ..., thetaN]`` through :meth:`RigEffects.measure
      <dipcontrol.sim.rig.RigEffects.measure>` (noise and encoder quantisation, drawn from the
      env's seeded ``np_random``);
    - **action**: the force on the cart in N, a ``Box(-u_max, u_max, (1,))``;
    - **step**: the force is held for ``dt`` while the plant is integrated by
      :func:`~dipcontrol.model.integration.rk4_step` in ``ceil(dt / integration_step)`` equal
      steps;
    - **termination**: a link beyond ``fall_angle`` from upright, the cart beyond
      ``|x| > x_max``, or a non-finite state (the statuses "fell", "left_track", "diverged" of
      :func:`dipcontrol.simulate`);
    - **reward** (as Gymnasium's MuJoCo envs: an alive bonus minus a quadratic cost)
      ``r = healthy_reward * (not terminated) - dt * ((s - s_ref)' Q (s - s_ref) + R u^2)``, with
      the terms in ``info`` (``reward_survive``, ``state_cost``, ``control_cost``);
    - **reset**: upright plus uniform noise of ``+-reset_noise_scale`` on the positions and
      Gaussian noise of that standard deviation on the velocities, or ``options={"x0": [...]}``;
    - ``render_mode="rgb_array"``: the frame dipcontrol's
      :class:`~dipcontrol.viz.animation.Animator` draws (cart, links, tip trail, force arrow) on a
      fixed view of the track.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        params: Params | None = None,
        preset: str | None = None,
        dt: float = 0.02,
        u_max: float = 20.0,
        x_max: float = 1.0,
        fall_angle: float = math.pi / 2,
        setpoint: float = 0.0,
        Q: Any = None,
        R: float = DEFAULT_R,
        healthy_reward: float = 1.0,
        reset_noise_scale: float = 0.05,
        observation: str = "state",
        rig: RigEffects | None = None,
        render_mode: str | None = None,
        render_dpi: float = 80,
        integration_step: float = 1e-3,
    ) -> None:
        if params is not None and preset is not None:
            raise ConfigError("give params or preset, not both")
        self.params = Params.preset(preset) if preset is not None else (params or Params())
        self.plant = plant_for(self.params)
        n = self.plant.n_states
        for name, value in (
            ("dt", dt),
            ("u_max", u_max),
            ("x_max", x_max),
            ("fall_angle", fall_angle),
            ("integration_step", integration_step),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        self.dt, self.u_max, self.x_max, self.fall_angle = (
            float(dt),
            float(u_max),
            float(x_max),
            float(fall_angle),
        )
        self.n_sub = max(1, math.ceil(self.dt / integration_step - 1e-9))
        Qm = np.array(default_q(self.params.n_links) if Q is None else Q, dtype=float)
        self.Q = np.diag(Qm) if Qm.shape == (n,) else Qm
        if self.Q.shape != (n, n) or not np.all(np.isfinite(self.Q)):
            raise ConfigError(
                f"Q must be {n} diagonal entries or a {n}x{n} matrix (2N+2 states for "
                f"{self.params.n_links} link(s)), got shape {Qm.shape}"
            )
        self.R, self.healthy_reward = float(R), float(healthy_reward)
        self.reset_noise_scale = float(reset_noise_scale)
        self.x_ref = np.zeros(n)
        self.x_ref[0] = float(setpoint)
        if observation not in ("state", "output"):
            raise ConfigError(f"observation must be 'state' or 'output', got {observation!r}")
        if rig is not None and (rig.delay or rig.actuator_tau or rig.actuator_effects or rig.velocity_tau):
            raise ConfigError(
                "the environment applies a rig's sensor effects only (noise, quantisation); delay, "
                "actuator lag, force noise, a response law, pushes and a velocity filter need "
                "dipcontrol.simulate"
            )
        self.observation, self.rig = observation, rig or RigEffects()
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode, self.render_dpi = render_mode, render_dpi
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self.action_space = spaces.Box(-self.u_max, self.u_max, shape=(1,), dtype=np.float32)
        n_obs = n if observation == "state" else self.params.n_links + 1
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self.state = np.zeros(n)
        self.t = 0.0
        self._history: list[tuple[float, np.ndarray, float]] = []
        self._status = ""

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: seed the env's generator, draw (or take) the initial state.

        Parameters
        ----------
        seed : int, optional
            Seed of ``np_random``.
        options : dict, optional
            ``{"x0": [2N+2 numbers]}`` to start from that state instead of a random one.

        Returns
        -------
        observation : ndarray, shape (2N+2,) or (N+1,)
            The first observation.
        info : dict
            ``state`` (2N+2,) and ``t`` (0 s).
        """
        super().reset(seed=seed)
        options = options or {}
        n = self.state.size
        if "x0" in options:
            x0 = np.array(options["x0"], dtype=float)
            if x0.shape != (n,) or not np.all(np.isfinite(x0)):
                raise ConfigError(f"options['x0'] must be {n} finite numbers, got {options['x0']!r}")
        else:
            s = self.reset_noise_scale
            x0 = np.zeros(n)
            x0[0::2] = self.np_random.uniform(-s, s, n // 2)
            x0[1::2] = s * self.np_random.standard_normal(n // 2)
        self.state, self.t, self._status = x0, 0.0, ""
        self._history = [(0.0, x0.copy(), 0.0)]
        return self._observe(), {"state": x0.copy(), "t": 0.0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the force ``action`` (N, clipped to ``+-u_max``) for ``dt`` seconds.

        Returns
        -------
        observation : ndarray, shape (2N+2,) or (N+1,)
            The next observation (non-finite entries zeroed if the state diverged).
        reward : float
            As in the class Notes; -1e9 if it is not finite.
        terminated : bool
            The link fell, the cart left the track or the state diverged.
        truncated : bool
            Always False (the registered env's time limit truncates).
        info : dict
            ``state``, ``t``, ``force``, the reward's terms and, when terminated, ``status``.
        """
        u = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -self.u_max, self.u_max))
        h = self.dt / self.n_sub
        x = self.state
        with np.errstate(all="ignore"):
            for _ in range(self.n_sub):
                x = rk4_step(lambda t, z: self.plant.dynamics(z, u), self.t, x, h)
        self.t += self.dt
        self.state = x
        failure = classify(x, self.fall_angle, self.x_max)
        terminated = failure is not None
        diverged = terminated and failure[0] == "diverged"
        if terminated:
            self._status = failure[0]
        e = x - self.x_ref
        state_cost = self.dt * float(e @ self.Q @ e) if not diverged else math.inf
        control_cost = self.dt * self.R * u * u
        survive = 0.0 if terminated else self.healthy_reward
        reward = survive - state_cost - control_cost
        self._history.append((self.t, x.copy(), u))
        info = {
            "state": x.copy(),
            "t": self.t,
            "force": u,
            "reward_survive": survive,
            "state_cost": state_cost,
            "control_cost": control_cost,
        }
        if terminated:
            info["status"] = self._status
        obs = self._observe() if not diverged else np.nan_to_num(self._observe())
        return obs, float(reward) if math.isfinite(reward) else -1e9, terminated, False, info

    def render(self) -> np.ndarray | None:
        """The current frame as a (height, width, 3) uint8 array (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        keep = [h for h in self._history if h[0] >= self.t - 1.0 - 1e-9]  # the last second
        t = np.array([h[0] for h in keep])
        traj = Trajectory(
            t=t,
            x=np.array([h[1] for h in keep]),
            u=np.array([h[2] for h in keep]),
            status=self._status,
            message="",
            t_event=self.t if self._status else math.nan,
            integrals={},
            inputs={"x_ref": self.x_ref, "u_max": self.u_max},
        )
        fps = 1.0 / self.dt if len(t) > 1 else 1.0
        animator = Animator(
            traj, self.plant, fps=fps, dpi=self.render_dpi, trail=min(1.0, float(t[-1] - t[0]))
        )
        size = sum(link.L for link in self.params.links)
        animator.ax.set_xlim(-self.x_max - 0.5 * size, self.x_max + 0.5 * size)
        animator.ax.set_ylim(-1.1 * size, 1.3 * size)
        frame = next(animator.frames([animator.n_frames - 1]))
        out = np.array(frame[..., :3])
        animator.figure.clear()
        return out

    def _observe(self) -> np.ndarray:
        if self.observation == "state":
            return self.state.copy()
        return self.rig.measure(self.state, self.np_random)


class EnvAdapter(Protocol):
    """How a controller talks to an env: its observation -> dipcontrol state, a force -> action."""

    def state(self, observation: np.ndarray) -> np.ndarray:
        """The dipcontrol state (2N+2,) of an env's observation."""
        ...

    def action(self, force: float) -> np.ndarray:
        """The env's action for a force (N)."""
        ...


@dataclass(frozen=True)
class StateObservation:
    """The adapter of :class:`DoublePendulumCartEnv` with ``observation="state"``.

    Parameters
    ----------
    u_max : float, optional
        Clip the force to ``+-u_max`` (N) in the action; None (default): no clipping.
    """

    u_max: float | None = None

    def state(self, observation: np.ndarray) -> np.ndarray:
        """The observation itself: it is the state (2N+2,)."""
        return np.asarray(observation, dtype=float)

    def action(self, force: float) -> np.ndarray:
        """The force (N), clipped to ``+-u_max`` when given, as a (1,) float32 action."""
        u = force if self.u_max is None else min(max(force, -self.u_max), self.u_max)
        return np.array([u], dtype=np.float32)


@dataclass(frozen=True)
class InvertedPendulumAdapter:
    """Gymnasium's ``InvertedPendulum`` (v4, v5), or any MuJoCo cart env observing ``[qpos, qvel]``,
    seen in dipcontrol's terms.

    The observation is MuJoCo's ``qpos`` then ``qvel`` (the slide joint and the N hinges, hinge
    i > 1 relative to link i-1); the action is the motor's ``ctrl`` (force / gear, in [-3, 3]
    for InvertedPendulum). The state follows the model's layout, its hinge signs and the angle
    of each link at ``qpos = 0`` (InvertedPendulum's pole leans by atan(0.001 / 0.6)).

    Attributes
    ----------
    params : Params
        The plant, from :func:`dipcontrol.interop.mujoco.params_from_model`.
    layout : ModelLayout
        The model's layout (:class:`dipcontrol.interop.mujoco.ModelLayout`).
    dt : float
        The env's step (s): timestep x frame_skip.
    """

    params: Params
    layout: Any
    dt: float

    @classmethod
    def from_env(cls, env: gymnasium.Env) -> InvertedPendulumAdapter:
        """Read the parameters, layout and period of the env's MuJoCo model (wrapped or not);
        called on a subclass, an instance of that subclass."""
        from dipcontrol.interop.mujoco import model_layout, params_from_model

        base = env.unwrapped
        model = getattr(base, "model", None)
        if model is None:
            raise ConfigError(f"{type(base).__name__} is not a MuJoCo env (it has no model)")
        layout = model_layout(model)
        if layout.force_per_ctrl is None:
            raise ConfigError("assumption failed: a motor actuator on the cart's slide joint")
        return cls(params_from_model(model), layout, float(base.dt))

    def state(self, observation: np.ndarray) -> np.ndarray:
        """The dipcontrol state (2N+2,) of ``[qpos (N+1), qvel (N+1)]``: absolute angles from upright."""
        obs = np.asarray(observation, dtype=float)
        n = self.layout.n_links + 1
        return self.layout.state(obs[:n], obs[n : 2 * n])

    def action(self, force: float) -> np.ndarray:
        """The motor's ``ctrl`` (1,) for a force (N): force / gear, clipped to the control range."""
        ctrl = self.layout.signs[0] * force / self.layout.force_per_ctrl
        if self.layout.ctrl_range is not None:
            ctrl = min(max(ctrl, self.layout.ctrl_range[0]), self.layout.ctrl_range[1])
        return np.array([ctrl], dtype=np.float32)


@dataclass(frozen=True)
class InvertedDoublePendulumAdapter(InvertedPendulumAdapter):
    """Gymnasium's ``InvertedDoublePendulum`` (v4, v5) seen in dipcontrol's terms.

    Its observation is ``[x, sin q1, sin q2, cos q1, cos q2, xdot, q1dot, q2dot, constraint]``
    with MuJoCo's joint angles ``q`` (hinge 2 relative to link 1; signs from the model's axes)
    and velocities clipped to +-10; its action is the motor's ``ctrl`` in [-1, 1]
    (force / gear). Attributes and :meth:`from_env` as :class:`InvertedPendulumAdapter`.
    """

    def state(self, observation: np.ndarray) -> np.ndarray:
        """The dipcontrol state (2N+2,): absolute angles from upright, from the sines and cosines."""
        obs = np.asarray(observation, dtype=float)
        n = self.layout.n_links
        qpos = np.r_[obs[0], np.arctan2(obs[1 : 1 + n], obs[1 + n : 1 + 2 * n])]
        return self.layout.state(qpos, obs[1 + 2 * n : 2 + 3 * n])


class ControllerPolicy:
    """A dipcontrol state-feedback controller acting on a Gymnasium env through an adapter.

    ``policy(observation)`` returns the action. Time advances by ``dt`` per call from the last
    :meth:`reset` (a time-varying law needs it).

    Parameters
    ----------
    controller : Controller
        A state-feedback controller (no estimator); its ``sample_time``, if any, must be ``dt``.
    adapter : EnvAdapter
        Observation to state, force to action.
    dt : float
        The env's step (s).

    Raises
    ------
    ConfigError
        When the controller has an estimator or was designed for another period.
    """

    def __init__(self, controller: Controller, adapter: EnvAdapter, dt: float) -> None:
        require_controller(controller)
        if controller.estimator is not None:
            raise ConfigError("ControllerPolicy runs state feedback (not an LQG)")
        st = controller.sample_time
        if st is not None and abs(st - dt) > 1e-9 * dt:
            raise ConfigError(
                f"the controller was designed for a {st} s period but the env "
                f"steps {dt} s; design it at the env's period"
            )
        self.controller, self.adapter, self.dt = controller, adapter, float(dt)
        self.t = 0.0

    def reset(self) -> None:
        """Set the policy's time back to 0 (at the start of an episode)."""
        self.t = 0.0

    def force(self, observation: np.ndarray) -> float:
        """The controller's force (N) for an observation (no time step)."""
        return float(np.asarray(self.controller(self.t, self.adapter.state(observation))).reshape(-1)[0])

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action for ``observation``; advances the policy's time by ``dt``."""
        action = self.adapter.action(self.force(observation))
        self.t += self.dt
        return action


if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID, entry_point="dipcontrol.interop.gym:DoublePendulumCartEnv", max_episode_steps=1000
    )
