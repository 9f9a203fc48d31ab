"""MuJoCo models in and out: :func:`params_from_model`, :func:`to_mjcf` and a MuJoCo engine.

A MuJoCo cart-double-pendulum (Gymnasium's ``inverted_double_pendulum.xml``, or what
:func:`to_mjcf` writes) has three joints: a slide joint of the cart along x and two parallel
hinges, the second on link 1, so that MuJoCo's second angle is **relative**
(``qpos = [x, theta1, theta2 - theta1]`` for hinge axes along +y). A hinge about +y turns +z
towards +x, which is dipcontrol's positive direction; a hinge about -y counts the other way and
its sign is kept in :class:`ModelLayout`. Joint damping maps one to one onto ``b0``, ``b1`` and
``b2`` (``b2`` acts on the relative angle, as MuJoCo's second hinge does).

:func:`params_from_model` checks the assumptions that make the two models the same and names
the one that fails (one ``ConfigError`` line): one slide joint along x and two hinges along y
(parallel, perpendicular to the slide and to gravity: planar motion), the links upright at
``qpos = 0``, each centre of mass on its link's line, gravity along -z, exactly three degrees
of freedom, no other body on the chain, and no joint stiffness, armature, friction loss,
gravity compensation or fluid forces, which dipcontrol does not model. Joint limits are not an
assumption: the slide range is reported as the track (``ModelLayout.track``).

``mujoco`` is an optional dependency (``pip install 'dipcontrol[mujoco]'``), imported on first
use, so that ``import dipcontrol`` does not need it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dipcontrol.control.contract import Controller, require_controller
from dipcontrol.errors import ConfigError, ParameterError
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim.closed_loop import ClosedLoop
from dipcontrol.sim.options import SimOptions
from dipcontrol.sim.trajectory import Trajectory

if TYPE_CHECKING:
    import mujoco as mj

__all__ = [
    "ModelLayout",
    "load_model",
    "model_layout",
    "params_from_file",
    "params_from_model",
    "simulate",
    "to_mjcf",
]

GEOMETRY_TOL = 1e-9
"""Relative tolerance of the geometric checks (axes, upright links, centres of mass on the line)."""
GRAVITY_TILT_TOL = 1e-4
"""Largest horizontal share of gravity accepted as "along -z" (Gymnasium's model has 1e-5 / 9.81)."""
DEFAULT_TIMESTEP = 1e-3
"""Default integration step of the MuJoCo engine and of :func:`to_mjcf` (s)."""


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise ConfigError(
            "MuJoCo support needs the mujoco package: pip install 'dipcontrol[mujoco]'"
        ) from None
    return mujoco


@dataclass(frozen=True)
class ModelLayout:
    """Where dipcontrol's state and force live in a MuJoCo model.

    Attributes
    ----------
    cart, links : body names of the cart and of links 1, 2;  tip : the site at the tip of link 2
    qpos, dof : addresses of the slide joint and the two hinges in ``qpos`` and ``qvel``
    signs : (3,) +1 or -1: ``x = s0 qpos[0]``, ``theta1 = s1 qpos[1]``,
        ``theta2 = theta1 + s2 qpos[2]`` (a hinge about -y, or a slide along -x, counts backwards)
    actuator : index of the actuator that pushes the cart (a motor on the slide joint), or None
    force_per_ctrl : N of cart force per unit of that actuator's ``ctrl`` (gear x gain), or None
    ctrl_range : (low, high) of that actuator's ``ctrl`` when it is limited, else None
    track : (low, high) range of the slide joint in m when it is limited, else None
    timestep : the model's integration step, s
    """

    cart: str
    links: tuple[str, str]
    tip: str
    qpos: tuple[int, int, int]
    dof: tuple[int, int, int]
    signs: tuple[float, float, float]
    actuator: int | None
    force_per_ctrl: float | None
    ctrl_range: tuple[float, float] | None
    track: tuple[float, float] | None
    timestep: float

    def state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """dipcontrol's state (6,) ``[x, xdot, theta1, theta1dot, theta2, theta2dot]`` from
        MuJoCo's ``qpos`` and ``qvel`` (m, rad, m/s, rad/s)."""
        s0, s1, s2 = self.signs
        q = [float(qpos[i]) for i in self.qpos]
        v = [float(qvel[i]) for i in self.dof]
        th1, w1 = s1 * q[1], s1 * v[1]
        return np.array([s0 * q[0], s0 * v[0], th1, w1, th1 + s2 * q[2], w1 + s2 * v[2]])

    def set_state(self, data: mj.MjData, x: np.ndarray) -> None:
        """Write the state (6,) into ``data.qpos`` and ``data.qvel`` (the inverse of :meth:`state`)."""
        s0, s1, s2 = self.signs
        x = np.asarray(x, dtype=float)
        for i, value in zip(self.qpos, (s0 * x[0], s1 * x[2], s2 * (x[4] - x[2])), strict=True):
            data.qpos[i] = value
        for i, value in zip(self.dof, (s0 * x[1], s1 * x[3], s2 * (x[5] - x[3])), strict=True):
            data.qvel[i] = value

    def cart_force(self, u: float) -> float:
        """The generalised force (N) on the slide joint for a cart force ``u`` along +x (N)."""
        return self.signs[0] * float(u)


def load_model(path: str | Path) -> mj.MjModel:
    """Compile an MJCF (or MJB) file into an ``MjModel``; a file MuJoCo refuses is a ConfigError."""
    mujoco = _mujoco()
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"MuJoCo model file {path} does not exist or is not a file")
    try:
        if path.suffix.lower() == ".mjb":
            return mujoco.MjModel.from_binary_path(str(path))
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ConfigError(f"MuJoCo cannot compile {path}: {' '.join(str(exc).split())}") from None


def _name(mujoco, model: mj.MjModel, kind: Any, index: int) -> str:
    return mujoco.mj_id2name(model, kind, index) or f"#{index}"


def _body_id(mujoco, model: mj.MjModel, name: str) -> int:
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if index < 0:
        raise ConfigError(f"the MuJoCo model has no body named {name!r}")
    return index


def _joint_of(mujoco, model: mj.MjModel, body: int, kind: Any, what: str) -> int:
    """The one joint of ``body``, which must be of type ``kind``."""
    joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
    name = _name(mujoco, model, mujoco.mjtObj.mjOBJ_BODY, body)
    if len(joints) != 1 or model.jnt_type[joints[0]] != kind:
        raise ConfigError(
            f"assumption failed: {what} body {name!r} must have exactly one "
            f"{'slide' if kind == mujoco.mjtJoint.mjJNT_SLIDE else 'hinge'} joint "
            f"(it has {len(joints)} joint(s))"
        )
    return joints[0]


def _find_bodies(mujoco, model, cart, links) -> tuple[int, int, int]:
    slide, hinge = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
    if cart is None:
        slides = [j for j in range(model.njnt) if model.jnt_type[j] == slide]
        if len(slides) != 1:
            raise ConfigError(
                f"assumption failed: the model must have one slide joint (the cart), "
                f"it has {len(slides)}; name the cart body with cart=..."
            )
        b0 = int(model.jnt_bodyid[slides[0]])
    else:
        b0 = _body_id(mujoco, model, cart)
    if links is None:
        hinges = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if model.jnt_type[j] == hinge]
        b1s = [b for b in hinges if model.body_parentid[b] == b0]
        b2s = [b for b in hinges if b1s and model.body_parentid[b] == b1s[0]]
        if len(b1s) != 1 or len(b2s) != 1:
            raise ConfigError(
                "assumption failed: the model must have a hinge body on the cart and "
                "a hinge body on that one (the two links); name them with links=(...)"
            )
        b1, b2 = b1s[0], b2s[0]
    else:
        if len(links) != 2:
            raise ConfigError(f"links must name two bodies (link 1, link 2), got {links!r}")
        b1, b2 = (_body_id(mujoco, model, n) for n in links)
        if model.body_parentid[b1] != b0 or model.body_parentid[b2] != b1:
            raise ConfigError(
                "assumption failed: link 1 must be a child body of the cart and link 2 a child body of link 1"
            )
    return b0, b1, b2


def _tip_site(mujoco, model, b2: int, tip: str | None) -> int:
    if tip is not None:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tip)
        if site < 0 or model.site_bodyid[site] != b2:
            raise ConfigError(f"assumption failed: link 2 has no site named {tip!r} (its tip)")
        return site
    sites = [s for s in range(model.nsite) if model.site_bodyid[s] == b2]
    named = [s for s in sites if _name(mujoco, model, mujoco.mjtObj.mjOBJ_SITE, s) == "tip"]
    if named or len(sites) == 1:
        return (named or sites)[0]
    raise ConfigError(
        "assumption failed: link 2 needs a site at its tip (named 'tip', or its "
        f"only site) to give L2; it has {len(sites)} sites; name it with tip=..."
    )


def _inspect(
    model: mj.MjModel, cart: str | None, links: tuple[str, str] | None, tip: str | None
) -> tuple[Params, ModelLayout]:
    mujoco = _mujoco()
    if not isinstance(model, mujoco.MjModel):
        raise ConfigError(f"expected a compiled mujoco.MjModel, got {type(model).__name__}")
    b0, b1, b2 = _find_bodies(mujoco, model, cart, links)
    names = [_name(mujoco, model, mujoco.mjtObj.mjOBJ_BODY, b) for b in (b0, b1, b2)]
    j0 = _joint_of(mujoco, model, b0, mujoco.mjtJoint.mjJNT_SLIDE, "the cart")
    j1 = _joint_of(mujoco, model, b1, mujoco.mjtJoint.mjJNT_HINGE, "link 1")
    j2 = _joint_of(mujoco, model, b2, mujoco.mjtJoint.mjJNT_HINGE, "link 2")
    joints = (j0, j1, j2)
    if model.nv != 3 or model.nq != 3:
        raise ConfigError(
            f"assumption failed: exactly 3 degrees of freedom (the slide and two "
            f"hinges); the model has nq = {model.nq}, nv = {model.nv}"
        )
    extra = [
        _name(mujoco, model, mujoco.mjtObj.mjOBJ_BODY, b)
        for b in range(model.nbody)
        if model.body_parentid[b] in (b0, b1, b2) and b not in (b1, b2)
    ]
    if extra:
        raise ConfigError(
            f"assumption failed: no other body on the cart or the links; found "
            f"{', '.join(extra)} (merge it into its parent body)"
        )
    qpos = tuple(int(model.jnt_qposadr[j]) for j in joints)
    dof = tuple(int(model.jnt_dofadr[j]) for j in joints)
    for j, d in zip(joints, dof, strict=True):
        jname = _name(mujoco, model, mujoco.mjtObj.mjOBJ_JOINT, j)
        for label, value in (
            ("stiffness", model.jnt_stiffness[j]),
            ("armature (rotor inertia)", model.dof_armature[d]),
            ("frictionloss (Coulomb friction)", model.dof_frictionloss[d]),
            ("ref (qpos0)", model.qpos0[model.jnt_qposadr[j]]),
        ):
            if value != 0:
                raise ConfigError(
                    f"assumption failed: joint {jname!r} has {label} {value:g}; "
                    "dipcontrol models none (set it to 0)"
                )
    for b, label in zip((b0, b1, b2), names, strict=True):
        if model.body_gravcomp[b] != 0:
            raise ConfigError(f"assumption failed: body {label!r} has gravcomp; dipcontrol models none")
    if model.opt.density != 0 or model.opt.viscosity != 0:
        raise ConfigError("assumption failed: no fluid forces (option density and viscosity must be 0)")
    gravity = np.array(model.opt.gravity, dtype=float)
    g = -float(gravity[2])
    if not (g > 0 and math.hypot(gravity[0], gravity[1]) <= GRAVITY_TILT_TOL * g):
        raise ConfigError(f"assumption failed: gravity along -z; the model has {gravity.tolist()}")

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    axes = [np.array(data.xaxis[j]) for j in joints]
    signs = []
    for axis, unit, label in zip(
        axes,
        (ex, ey, ey),
        (
            "the slide joint along x",
            "hinge 1 along y (planar motion)",
            "hinge 2 along y, parallel to hinge 1",
        ),
        strict=True,
    ):
        sign = 1.0 if axis @ unit >= 0 else -1.0
        if np.abs(axis - sign * unit).max() > GEOMETRY_TOL:
            raise ConfigError(f"assumption failed: {label}; its axis is {axis.round(12).tolist()}")
        signs.append(sign)
    # Differences are formed in the bodies' own frames and then turned into world axes, so that
    # the numbers to_mjcf wrote come back bit for bit (no world positions subtracted).
    rot1, rot2 = (np.array(data.xmat[b]).reshape(3, 3) for b in (b1, b2))
    hinge2_in_1 = np.array(model.body_pos[b2]) + rot1.T @ rot2 @ np.array(model.jnt_pos[j2])
    link1 = rot1 @ (hinge2_in_1 - np.array(model.jnt_pos[j1]))
    L1 = float(link1[2])
    if not (L1 > 0 and abs(link1[0]) <= GEOMETRY_TOL * L1):
        raise ConfigError(
            "assumption failed: link 1 upright at qpos = 0 (hinge 2 straight above "
            f"hinge 1); hinge 2 - hinge 1 = {link1.round(12).tolist()} m"
        )
    site = _tip_site(mujoco, model, b2, tip)
    to_tip = rot2 @ (np.array(model.site_pos[site]) - np.array(model.jnt_pos[j2]))
    L2 = float(to_tip[2])
    if not (L2 > 0 and abs(to_tip[0]) <= GEOMETRY_TOL * L2):
        raise ConfigError(
            "assumption failed: link 2 upright at qpos = 0 (its tip site straight "
            f"above hinge 2); tip - hinge 2 = {to_tip.round(12).tolist()} m"
        )
    coms, inertias = [], []
    for b, j, rot, length, i in ((b1, j1, rot1, L1, 1), (b2, j2, rot2, L2, 2)):
        com = rot @ (np.array(model.body_ipos[b]) - np.array(model.jnt_pos[j]))
        if com[2] < 0 or abs(com[0]) > GEOMETRY_TOL * length:
            raise ConfigError(
                f"assumption failed: the centre of mass of link {i} on the line from "
                f"its hinge towards its end; com - hinge = {com.round(12).tolist()} m"
            )
        coms.append(float(com[2]))
        principal = np.array(data.ximat[b]).reshape(3, 3)  # principal axes of the body's inertia
        inertias.append(float(principal[1] ** 2 @ np.array(model.body_inertia[b])))  # e_y' I e_y
    damping = [float(model.dof_damping[d]) for d in dof]

    actuator = force_per_ctrl = ctrl_range = None
    for a in range(model.nu):
        if (
            model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and model.actuator_trnid[a, 0] == j0
            and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        ):
            actuator = a
            force_per_ctrl = float(model.actuator_gear[a, 0] * model.actuator_gainprm[a, 0])
            if model.actuator_ctrllimited[a]:
                ctrl_range = (float(model.actuator_ctrlrange[a, 0]), float(model.actuator_ctrlrange[a, 1]))
            break
    track = (float(model.jnt_range[j0, 0]), float(model.jnt_range[j0, 1])) if model.jnt_limited[j0] else None
    try:
        params = Params(
            M=float(model.body_mass[b0]),
            m1=float(model.body_mass[b1]),
            m2=float(model.body_mass[b2]),
            L1=L1,
            L2=L2,
            l1=coms[0],
            l2=coms[1],
            J1=inertias[0],
            J2=inertias[1],
            g=g,
            b0=damping[0],
            b1=damping[1],
            b2=damping[2],
        )
    except ParameterError as exc:
        raise ConfigError(f"the MuJoCo model gives invalid parameters: {exc}") from None
    layout = ModelLayout(
        cart=names[0],
        links=(names[1], names[2]),
        tip=_name(mujoco, model, mujoco.mjtObj.mjOBJ_SITE, site),
        qpos=qpos,
        dof=dof,
        signs=tuple(signs),
        actuator=actuator,
        force_per_ctrl=force_per_ctrl,
        ctrl_range=ctrl_range,
        track=track,
        timestep=float(model.opt.timestep),
    )
    return params, layout


def params_from_model(
    model: mj.MjModel, cart: str | None = None, links: tuple[str, str] | None = None, tip: str | None = None
) -> Params:
    """:class:`Params` of a compiled MuJoCo cart-double-pendulum (see the module docstring).

    Parameters
    ----------
    model : mujoco.MjModel
        A compiled model.
    cart : str, optional
        Name of the cart body; default the body of the model's one slide joint.
    links : tuple of (str, str), optional
        Names of the bodies of links 1 and 2 (e.g. Gymnasium's ``("pole", "pole2")``); default
        the hinge body on the cart and the hinge body on that one.
    tip : str, optional
        Name of the site at the tip of link 2 (gives ``L2``); default ``"tip"`` or link 2's only
        site.

    Returns
    -------
    Params
        The masses are the bodies' masses (kg), ``l1, l2`` the heights of the centres of mass
        above their hinges and ``L1`` that of hinge 2 above hinge 1 at ``qpos = 0`` (m),
        ``J1, J2`` the inertias about the pitch axis through each centre of mass (kg m^2),
        ``g = -gravity_z`` (m/s^2), and ``b0, b1, b2`` the joint damping (N s/m, N m s/rad).

    Raises
    ------
    ConfigError
        One line naming the assumption about the model that fails.
    """
    return _inspect(model, cart, links, tip)[0]


def model_layout(
    model: mj.MjModel, cart: str | None = None, links: tuple[str, str] | None = None, tip: str | None = None
) -> ModelLayout:
    """The :class:`ModelLayout` of a model (same arguments and checks as :func:`params_from_model`)."""
    return _inspect(model, cart, links, tip)[1]


def params_from_file(path: str | Path, **names: Any) -> Params:
    """:func:`params_from_model` of an MJCF file (``names``: ``cart``, ``links``, ``tip``)."""
    return params_from_model(load_model(path), **names)


def _f(value: float) -> str:
    return repr(float(value))  # the shortest text that reads back as the same double


#: Display colours of the links' capsules (RGBA), link 1 first; repeated beyond the last.
LINK_COLOURS = ("0.12 0.47 0.71 1", "1 0.5 0.05 1", "0.17 0.63 0.17 1", "0.84 0.15 0.16 1")


def _link_bodies(params: Params, link: float) -> list[str]:
    """The nested ``<body>`` lines of the links, link 1 (``pole``) outermost, with the tip site."""
    n = params.n_links
    lines: list[str] = []
    for i, k in enumerate(params.links, start=1):
        pad = "  " * (i + 2)
        suffix = "" if i == 1 else str(i)
        pos = "" if i == 1 else f' pos="0 0 {_f(params.links[i - 2].L)}"'
        inertia = " ".join([_f(k.J)] * 3)
        lines += [
            f'{pad}<body name="pole{suffix}"{pos}>',
            f'{pad}  <joint name="hinge{suffix}" type="hinge" axis="0 1 0" damping="{_f(k.b)}"/>',
            f'{pad}  <inertial pos="0 0 {_f(k.l)}" mass="{_f(k.m)}" diaginertia="{inertia}"/>',
            f'{pad}  <geom name="pole{suffix}" type="capsule" fromto="0 0 0 0 0 {_f(k.L)}" size="{_f(link)}"',
            f'{pad}        rgba="{LINK_COLOURS[(i - 1) % len(LINK_COLOURS)]}"/>',
        ]
        if i == n:
            lines.append(f'{pad}  <site name="tip" pos="0 0 {_f(k.L)}" size="{_f(link)}"/>')
    lines += ["  " * (i + 2) + "</body>" for i in range(n, 0, -1)]
    return lines


def to_mjcf(
    params: Params,
    *,
    timestep: float = DEFAULT_TIMESTEP,
    u_max: float | None = None,
    x_max: float | None = None,
    name: str = "dipcontrol",
) -> str:
    """An MJCF model (XML text) with the dynamics of ``params`` (any number of links N).

    Bodies ``cart``, ``pole``, ``pole2``, ... ``poleN`` (Gymnasium's names for the double) with
    joints ``slider`` (along x, damping ``b0``), ``hinge``, ``hinge2``, ... (about +y, damping
    ``b1``, ``b2``, ...; hinge i > 1 is relative to link i-1, as ``b_i`` is), explicit
    ``<inertial>`` elements (``J`` about every axis of the link), a ``tip`` site at ``L_N`` on the
    last link, gravity ``(0, 0, -g)``, RK4 at ``timestep`` (s) and a motor ``force`` on the slider
    whose ``ctrl`` is the force in N (limited to ``u_max`` when given). ``x_max`` (m) limits the
    slide joint. Geoms are for display only (no mass, no contacts). MuJoCo needs every moving body
    to have an inertia > 0, so every ``J_i`` must be > 0.
    """
    if not isinstance(params, Params):
        raise ConfigError(f"to_mjcf needs Params, got {type(params).__name__}")
    for i, k in enumerate(params.links, start=1):
        if k.J <= 0:
            raise ParameterError(
                f"parameter J{i}=0: MuJoCo needs every moving body to have an "
                f"inertia > 0; give J{i} > 0 to write an MJCF model"
            )
    if not (timestep > 0 and math.isfinite(timestep)):
        raise ConfigError(f"timestep must be > 0 s, got {timestep!r}")
    p = params
    size = sum(k.L for k in p.links)
    rail = _f(x_max if x_max else size)
    slider_range = f' range="{_f(-x_max)} {_f(x_max)}"' if x_max else ""
    ctrl = f' ctrlrange="{_f(-u_max)} {_f(u_max)}"' if u_max else ""
    link = 0.02 * size
    qpos = ", ".join(["x", "theta1", *(f"theta{i} - theta{i - 1}" for i in range(2, p.n_links + 1))])
    bodies = "\n".join(_link_bodies(p, link))
    return f"""<mujoco model="{name}">
  <!-- written by dipcontrol.interop.mujoco.to_mjcf: state [{qpos}] in qpos -->
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 0 {_f(-p.g)}"/>
  <default>
    <geom contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <geom name="rail" type="capsule" fromto="-{rail} 0 0 {rail} 0 0" size="{_f(0.2 * link)}"
          rgba="0.3 0.3 0.3 1"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="{_f(p.b0)}"{slider_range}/>
      <inertial pos="0 0 0" mass="{_f(p.M)}" diaginertia="1 1 1"/>
      <geom name="cart" type="box" size="{_f(0.15 * size)} {_f(0.05 * size)} {_f(0.06 * size)}"
            rgba="0.7 0.7 0.7 1"/>
{bodies}
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1"{ctrl}/>
  </actuator>
</mujoco>
"""


def simulate(
    plant: Params | mj.MjModel,
    controller: Controller,
    x0: Any,
    t_final: float,
    options: SimOptions | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    **keywords: Any,
) -> Trajectory:
    """The closed loop simulated by MuJoCo (``mj_step``, RK4) instead of dipcontrol's integrators.

    Parameters
    ----------
    plant : Params or mujoco.MjModel
        Params (simulated as :func:`to_mjcf` of them), or a compiled model that passes
        :func:`params_from_model` (its own options and limits kept, its integrator set to RK4).
    controller : Controller
        A state-feedback controller (``estimator is None``), as for :func:`dipcontrol.simulate`.
    x0 : array_like, shape (6,)
        Initial state, as for :func:`dipcontrol.simulate`.
    t_final : float
        End time (s).
    options : SimOptions, optional
        As for :func:`dipcontrol.simulate`; the integrator's options (``method``, ``dt``,
        ``rtol``, ``atol``) do not apply, and ``effects`` must be inactive.
    timestep : float, optional
        MuJoCo's step (s); a sampled controller's period is split into whole steps.
    **keywords
        :class:`~dipcontrol.sim.options.SimOptions` fields, each replacing that field of
        ``options``.

    Returns
    -------
    Trajectory
        The run; its terminal events and status are those of :func:`dipcontrol.simulate`.

    Raises
    ------
    ConfigError
        When ``effects`` are active, or the controller has an estimator (an output-feedback
        controller such as LQG needs the fixed-step loop of :func:`dipcontrol.simulate`).

    Notes
    -----
    The force, saturated, is applied to the slide joint as ``qfrc_applied``: a sampled law's is
    computed from MuJoCo's state at each sample and held (zero-order hold); a continuous law is
    evaluated at every stage of MuJoCo's RK4 step (through ``mjcb_control``, set for the run and
    cleared after it). The cost integrals use the trapezoid rule on the steps.
    """
    mujoco = _mujoco()
    require_controller(controller)
    opts = SimOptions.resolve(options, keywords)
    if opts.effects is not None and opts.effects.active:
        raise ConfigError(
            "the MuJoCo engine simulates no rig effects; simulate them with dipcontrol.simulate"
        )
    if controller.estimator is not None:
        raise ConfigError("the MuJoCo engine runs state feedback; simulate an LQG with dipcontrol.simulate")
    if isinstance(plant, Params):
        model = mujoco.MjModel.from_xml_string(to_mjcf(plant, timestep=timestep))
        params = plant
    else:
        params = params_from_model(plant)
        model = plant.__copy__()
    layout = model_layout(model)
    loop = ClosedLoop.build(DoublePendulumCart(params), controller, x0, t_final, **opts.loop_keywords())
    Ts = loop.controller.sample_time
    n_sub = 1 if Ts is None else max(1, math.ceil(Ts / timestep - 1e-9))
    h = timestep if Ts is None else Ts / n_sub
    model.opt.timestep = h
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    layout.set_state(data, loop.x0)
    mujoco.mj_forward(model, data)
    n_steps = math.ceil(loop.t_final / h - 1e-9)
    every = max(1, round(loop.dt_out / h))
    fns = loop.event_functions()

    def running_cost(t: float, x: np.ndarray, u: float) -> np.ndarray:
        e = x - loop.ref
        return np.array([u * u, t * (e * loop.W) @ e, e @ loop.Q @ e + loop.R * u * u])

    ts, zs, us = [], [], []
    z = np.concatenate([loop.x0, np.zeros(3)])
    status = message = None
    t_event = float("nan")
    u = loop.force(0.0, loop.x0)
    t = 0.0

    def continuous_law(m: mj.MjModel, d: mj.MjData) -> None:
        # MuJoCo calls this at every stage of its RK4 step: the law sees the stage's state
        d.qfrc_applied[layout.dof[0]] = layout.cart_force(loop.force(d.time, layout.state(d.qpos, d.qvel)))

    if Ts is None:
        mujoco.set_mjcb_control(continuous_law)
    try:
        for k in range(n_steps):
            t = k * h
            if time.monotonic() > loop.deadline:
                status, message, t_event = "diverged", "the wall-time budget ran out", t
                break
            if k % n_sub == 0:
                u = loop.force(t, z[:6])
            if k % every == 0:
                ts.append(t)
                zs.append(z.copy())
                us.append(u)
            data.qfrc_applied[layout.dof[0]] = layout.cart_force(u)
            hk = min(h, loop.t_final - t)
            model.opt.timestep = hk
            start = running_cost(t, z[:6], u)
            mujoco.mj_step(model, data)
            t += hk
            x = layout.state(data.qpos, data.qvel)
            if Ts is None:
                u = loop.force(t, x)
            z = np.concatenate([x, z[6:] + hk / 2 * (start + running_cost(t, x, u))])
            if any(fn(t, z) < 0 for fn in fns):
                status, message = loop.classify(z)
                t_event = t
                break
    finally:
        if Ts is None:
            mujoco.set_mjcb_control(None)
    ts.append(t)
    zs.append(z.copy())
    us.append(u)
    inputs = {"engine": "mujoco", "method": "mujoco-rk4", "dt": h, "mujoco_version": mujoco.__version__}
    return loop.finish(ts, zs, us, status, message, t_event, **inputs)
