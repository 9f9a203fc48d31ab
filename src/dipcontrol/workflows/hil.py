"""The hardware use cases: serve the emulator, run the loop on a device, compare with ``simulate``.

- :func:`emulator_server` builds the emulated board of a hardware scenario behind a UDP port
  (``dipcontrol emulate``);
- :func:`build_controller_for` designs the scenario's controller **before** anything is armed:
  a balancing design of the ``[controller]`` table (LQR, LQG, NMPC, ...), or with ``[swingup]``
  a plan from hanging, its TVLQR and an extended Kalman filter at the loop's period;
- :func:`run_hil` runs :class:`~dipcontrol.hardware.loop.HilLoop` on a device and writes the
  run folder through :func:`dipcontrol.io.results.write_results` (kind ``hil``):
  ``trajectory.csv`` (the estimate and force, then the measurement and the loop's state),
  ``commands.csv``, ``timing.csv``, ``events.csv``, ``timing.png``, ``states.png``,
  ``metrics.json``, ``scenario.toml`` and ``report.html``. The folder is written after the
  device is safe, whatever ended the run;
- :func:`simulate_like` runs the same scenario in :func:`dipcontrol.simulate` with the matching
  rig effects, for the side-by-side comparison.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from dipcontrol.control.contract import Controller
from dipcontrol.errors import ConfigError
from dipcontrol.formats import compact_toml_arrays
from dipcontrol.hardware.emulator import Emulator
from dipcontrol.hardware.loop import STATES, HilLoop, HilRecord
from dipcontrol.hardware.realtime import RealtimeRequest, current_policy
from dipcontrol.hardware.realtime import describe as describe_realtime
from dipcontrol.hardware.remote import RemoteDevice
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.hardware.server import EmulatorServer
from dipcontrol.hardware.transport import UdpTransport
from dipcontrol.interrupts import SignalGuard
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.io.results import check_out_dir, write_results
from dipcontrol.model.chain import state_names
from dipcontrol.model.plant import plant_for
from dipcontrol.sim import RigEffects, Trajectory
from dipcontrol.sim.outcome import ANGLE_TOL, CART_TOL, band_settling_times, final_status


def emulator_server(
    scenario: HilScenario, port: int = 0, host: str = "127.0.0.1", lockstep: bool | None = None
) -> EmulatorServer:
    """The emulator of ``scenario`` bound to ``udp://host:port`` (port 0: a free one, see
    ``server.transport.port``); ``lockstep`` overrides the ``[emulator]`` table's."""
    config = scenario.emulator
    if lockstep is not None:
        config = dataclasses.replace(config, lockstep=lockstep)
    emulator = Emulator(scenario.params, scenario.device, config, scenario.rig, scenario.x0)
    return EmulatorServer(emulator, UdpTransport(host, port, bind=True))


@dataclass(frozen=True, eq=False)
class HilController:
    """The designed controller and, for a swing-up, its plan (whose end state is the goal)."""

    controller: Controller
    x_goal: np.ndarray
    plan: Any = None


def _sensor_variance(scenario: HilScenario) -> np.ndarray:
    """Variance of one measurement (N + 1,) (m^2, rad^2): the rig's noise and the counts' rounding."""
    q = 1.0 / scenario.device.scale
    noise = np.asarray(scenario.rig.noise_std or np.zeros(q.size))
    return noise**2 + q**2 / 12


def build_controller_for(scenario: HilScenario) -> HilController:
    """Design the scenario's controller (see the module docstring); nothing is armed yet."""
    period = scenario.loop.period
    lim = scenario.limits
    if scenario.swingup is None:
        lin = plant_for(scenario.params).linearize()  # any number of links
        ctrl = build_controller(
            scenario.controller, lin, x_ref=scenario.x_ref, limits=(lim.u_max, lim.x_limit)
        )
        return HilController(ctrl, scenario.x_ref)
    from dipcontrol.estimation.ekf import ExtendedKalmanFilter
    from dipcontrol.estimation.output_feedback import OutputFeedback
    from dipcontrol.planning.plan import PlanningError, plan_swingup

    opts = {"from": None, "u_max": lim.u_max, "x_max": 0.5, "N": 50, "starts": 3, "seed": 0, "T": None}
    opts.update(scenario.swingup)
    try:
        plan = plan_swingup(
            scenario.params,
            x0=opts["from"],
            u_max=opts["u_max"],
            x_max=opts["x_max"],
            T=opts["T"],
            N=opts["N"],
            starts=opts["starts"],
            seed=opts["seed"],
        )
    except PlanningError as exc:
        raise ConfigError(str(exc)) from None
    ekf = ExtendedKalmanFilter(scenario.params, V=_sensor_variance(scenario), dt=period)
    ctrl = OutputFeedback(plan.controller(), ekf, name="swingup-tvlqr+ekf")
    return HilController(ctrl, np.asarray(plan.x_goal, dtype=float), plan)


@dataclass(frozen=True, eq=False)
class HilRun:
    """A loop run written to its folder: the record, the metrics (metrics.json), the folder."""

    record: HilRecord
    metrics: dict[str, Any]
    out_dir: Path
    trajectory: Trajectory | None


def running_trajectory(record: HilRecord, controller: Controller, x_goal: np.ndarray) -> Trajectory | None:
    """The running part of ``record`` as a Trajectory (the estimate, the force sent; t from the
    start of running), with the final status of :func:`dipcontrol.sim.outcome.final_status`;
    None when it never ran."""
    run = (record.state == STATES.index("running")) & np.isfinite(record.u)
    if not np.any(run):
        return None
    t = record.t[run] - record.t_run
    x, u = record.x_hat[run], record.u[run]
    status, message = final_status(t, x, x_goal, float(t[-1]))
    inputs = {"x_ref": x_goal, "controller": controller.describe()}
    return Trajectory(t, x, u, status, message, float("nan"), {}, inputs)


def outcome(traj: Trajectory | None, x_goal: np.ndarray, faulted: bool = False) -> dict[str, Any]:
    """The control outcome: final status ("faulted" when the loop ended in a fault: what the
    states did until then is no result), the time it entered the 1 cm / 0.5 deg bands of the
    goal for good (NaN: it did not), max |u|, max |x| and the final state."""
    if traj is None:
        return {"status": "not_run", "t_caught": None}
    bands = np.full(x_goal.size, np.inf)
    bands[0], bands[2::2] = CART_TOL, ANGLE_TOL
    inside = np.all(np.abs(traj.x[-1] - x_goal) <= bands)
    caught = float(band_settling_times(traj.t, traj.x, x_goal, bands).max()) if inside else float("nan")
    return {
        "status": "faulted" if faulted else traj.status,
        "t_caught": caught,
        "max_abs_u": float(np.abs(traj.u).max()),
        "max_abs_x": float(np.abs(traj.x[:, 0]).max()),
        "final_state": traj.x[-1].tolist(),
        "duration": float(traj.t[-1]),
    }


def simulate_like(scenario: HilScenario, built: HilController, t_final: float | None = None) -> Trajectory:
    """The same scenario in :func:`dipcontrol.simulate`: the rig effects of the emulator (noise,
    the counts' quantisation, lag, delay) and the loop's velocity filter at the loop's period,
    the same controller and limits."""
    from dipcontrol.sim import simulate

    rig, dev = scenario.rig, scenario.device
    effects = RigEffects(
        sample_time=scenario.loop.period,
        noise_std=rig.noise_std,
        counts_per_rev=dev.counts_per_rev,
        cart_resolution=1.0 / dev.counts_per_metre,
        delay=rig.delay,
        actuator_tau=rig.actuator_tau,
        seed=rig.seed,
        velocity_tau=scenario.loop.velocity_tau,
    )
    lim = scenario.limits
    t_final = scenario.loop.duration if t_final is None else t_final
    return simulate(
        plant_for(scenario.params),
        built.controller,
        scenario.x0,
        t_final,
        effects=effects,
        u_max=lim.u_max,
        x_max=scenario.emulator.track,
        fall_angle=None if built.plan is not None else math.pi / 2,
        x_ref=built.x_goal if built.plan is None else None,
    )


def _csv(path: Path, header: str, columns: list[np.ndarray]) -> None:
    table = np.column_stack(columns) if columns[0].size else np.zeros((0, len(columns)))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.10g")


def run_hil(
    scenario: HilScenario,
    device: str | Any,
    out_dir: str | Path,
    *,
    force: bool = False,
    command: str | None = None,
    plots: bool = True,
    built: HilController | None = None,
    interrupts: SignalGuard | None = None,
    notify: Callable[[str], None] | None = None,
    realtime: RealtimeRequest | None = None,
) -> HilRun:
    """Design, arm, run and write (see the module docstring). ``device`` is a URL or a Device;
    ``built`` a controller already designed for ``scenario`` (:func:`build_controller_for`);
    ``interrupts`` the process's signal guard (:mod:`dipcontrol.interrupts`): a signal
    before arming raises :class:`~dipcontrol.interrupts.Interrupted` with nothing
    armed; ``notify`` is told the slow phases and the loop's lines; ``realtime`` the real-time
    scheduling to ask for after the design, before the device is opened (its refusal is a
    ConfigError unless optional); what the process got is recorded either way.

    An exception inside the loop is re-raised after the device is safe and the folder written.
    """
    say = notify or (lambda line: None)
    guard = interrupts or SignalGuard()  # a guard not entered: it records nothing
    out_dir = check_out_dir(out_dir, force)
    if built is None:  # solvers and plans before anything is armed
        if scenario.swingup is not None:
            say("planning the swing-up (a signal now aborts: nothing is armed)")
        built = build_controller_for(scenario)
    guard.check()  # a signal a solver swallowed
    if realtime is not None:  # after the design: a CPU-bound plan at FIFO priority is throttled
        got = realtime.apply()
        say(f"real-time: {describe_realtime(got)}")
    else:
        got = {**current_policy(), "memory_locked": False, "requested": False, "refused": ""}
    dev = RemoteDevice(device) if isinstance(device, str) else device
    url = device if isinstance(device, str) else repr(dev)
    dev.open()
    try:
        loop = HilLoop(
            dev, scenario.device, built.controller, scenario.limits, scenario.loop, interrupts, notify
        )
        record = loop.run()
        info = dev.hello(timeout=0.2)
    finally:
        dev.close()
    traj = running_trajectory(record, built.controller, built.x_goal)
    metrics = {
        "status": record.status,
        "message": record.message,
        "t_event": record.t_event,
        "command": command or f"dipcontrol hil --device {url} --config {out_dir / 'scenario.toml'}",
        "scenario": scenario.name,
        "device": {"url": url, "info_at_end": info, "offsets": record.offsets},
        "controller": built.controller.describe(),
        "timing": record.timing(),
        "rejected": record.rejected,
        "events": [dict(zip(("t", "step", "from", "to", "cause"), e, strict=True)) for e in record.events],
        "limits": dataclasses.asdict(scenario.limits),
        "loop": dataclasses.asdict(scenario.loop),
        "outcome": outcome(traj, built.x_goal, faulted=record.status == "fault"),
        "realtime": got,
    }
    inputs = compact_toml_arrays(tomli_w.dumps(scenario.to_dict()))
    with write_results(out_dir, kind="hil", document=metrics, inputs=inputs, force=force) as tmp:
        _write_tables(tmp, record)
        if plots:
            from dipcontrol.viz.hil import plot_hil_states, plot_timing
            from dipcontrol.viz.plots import save_figure

            save_figure(
                plot_timing(record.jitter, record.latency, record.compute, scenario.loop.period),
                tmp / "timing",
            )
            save_figure(plot_hil_states(record.t, record.y, record.x_hat, record.u), tmp / "states")
    if record.error is not None:
        raise record.error
    return HilRun(record, metrics, out_dir, traj)


def _write_tables(folder: Path, rec: HilRecord) -> None:
    """trajectory.csv, commands.csv, timing.csv and events.csv of a record."""
    t = rec.t
    names = state_names(rec.y.shape[1] - 1)
    measured = [f"{name}_measured" for name in names[0::2]]
    _csv(
        folder / "trajectory.csv",
        ",".join(("t", *names, "u", *measured, "state")),
        [t, *rec.x_hat.T, rec.u, *rec.y.T, rec.state.astype(float)],
    )
    steps = np.arange(rec.n, dtype=float)
    _csv(folder / "commands.csv", "step,t,u_demand,u,command", [steps, t, rec.u_demand, rec.u, rec.command])
    _csv(
        folder / "timing.csv",
        "step,t,t_device,jitter,latency,compute,overrun",
        [steps, t, rec.t_device, rec.jitter, rec.latency, rec.compute, rec.overrun.astype(float)],
    )
    lines = ["t,step,from,to,cause"]
    for time_, step, before, after, cause in rec.events:
        lines.append(f'{time_:.6f},{step},{before},{after},"{cause.replace(chr(34), chr(39))}"')
    (folder / "events.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
