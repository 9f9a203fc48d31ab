"""``dipcontrol emulate`` and ``dipcontrol hil``: the device emulator and the hardware loop.

``emulate`` serves the emulated board of a hardware scenario on a UDP port (``--port 0``: a
free one, printed) until it is stopped (Ctrl-C or SIGTERM), then prints its counters and how
late it ran. ``hil`` designs the controller, runs the loop on ``--device`` and writes the run
folder; it prints the status, the event that ended the run and the timing. Both read the
scenario file of :mod:`dipcontrol.hardware.scenario`.
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from dipcontrol.cli.common import (
    add_controller_arguments,
    add_limit_arguments,
    add_output_arguments,
    command_line,
    controller_from_args,
    dumps,
)
from dipcontrol.errors import ConfigError
from dipcontrol.hardware.loop import STARTS
from dipcontrol.hardware.realtime import RealtimeRequest
from dipcontrol.hardware.realtime import describe as describe_realtime
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.interrupts import SignalGuard
from dipcontrol.io.results import default_out_dir


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``emulate`` and ``hil`` commands to the subparsers ``sub``."""
    e = sub.add_parser(
        "emulate",
        help="serve an emulated rig (plant, encoders, drive, watchdog) on a UDP port",
        description="Run the nonlinear plant behind an emulated board that speaks dipcontrol's wire "
        "protocol on udp://HOST:PORT, against the wall clock (or --lockstep: one period per read). "
        "Stop it with Ctrl-C.",
    )
    e.add_argument(
        "--port", type=_port, required=True, metavar="N", help="UDP port; 0 picks a free one and prints it"
    )
    e.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    e.add_argument(
        "--config", metavar="FILE", help="hardware scenario TOML ([params], [rig], [device], [emulator])"
    )
    e.add_argument("--lockstep", action="store_true", help="step on a simulated clock, one period per read")
    e.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of wall time")
    _add_realtime_arguments(e, "the first")
    e.set_defaults(handler=run_emulate)

    h = sub.add_parser(
        "hil",
        help="run a controller on a device (a rig's board or the emulator) and write the run folder",
        description="Design the controller, arm and zero the device, wait for the start condition, "
        "run at a fixed rate under latched safety limits, then zero and disarm whatever ends the "
        "run, and write trajectory.csv, commands.csv, timing.csv, events.csv, metrics.json and "
        "report.html into --out.",
    )
    h.add_argument(
        "--device", required=True, metavar="URL", help="udp://HOST:PORT or serial:///dev/PATH?baud=N"
    )
    h.add_argument("--config", metavar="FILE", help="hardware scenario TOML (flags override it)")
    add_controller_arguments(h, default=None)
    for action in h._actions:  # a hardware scenario's own default design (HilScenario)
        if action.dest == "controller":
            action.help = action.help.replace("else report", "else paper-q1")
    h.add_argument("--swingup", action="store_true", help="swing up from hanging: plan, TVLQR and an EKF")
    h.add_argument("--rate", type=float, metavar="HZ", help="loop rate (default 500)")
    h.add_argument("--duration", type=float, metavar="S", help="running time (default 10)")
    h.add_argument(
        "--start", choices=STARTS, help="start condition (default upright; hanging with --swingup)"
    )
    add_limit_arguments(
        h, x_max=False, u_help=" (clipped; a demand over three times it latches a fault; default 20)"
    )
    h.add_argument(
        "--x-limit", type=float, metavar="M", help="cart limit |x| that latches a fault (default 0.5)"
    )
    h.add_argument("--name", help="scenario name (default the file's, else hil)")
    add_output_arguments(h, "<name>", "print metrics.json instead of the summary")
    h.add_argument("--no-plots", action="store_true", help="skip timing.png and states.png")
    _add_realtime_arguments(h, "the last")
    h.set_defaults(handler=run_hil_command)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"takes a UDP port from 0 to 65535 (0: a free one), got {text!r}")
    return port


def _add_realtime_arguments(parser: argparse.ArgumentParser, core: str) -> None:
    """``--rt [PRIORITY]`` and ``--rt-optional`` (see :mod:`dipcontrol.hardware.realtime`)."""
    parser.add_argument(
        "--rt",
        type=int,
        nargs="?",
        const=50,
        metavar="PRIORITY",
        help=f"real-time: SCHED_FIFO at PRIORITY (1-99, default 50), memory locked, pinned to {core} "
        "core; refused, it is an error (exit 2)",
    )
    parser.add_argument(
        "--rt-optional", action="store_true", help="with --rt: if refused, go on at normal priority"
    )


def _realtime(args: argparse.Namespace, first_cpu: bool) -> RealtimeRequest | None:
    if args.rt is None:
        if args.rt_optional:
            raise ConfigError("--rt-optional goes with --rt; add --rt or drop it")
        return None
    return RealtimeRequest(args.rt, optional=args.rt_optional, first_cpu=first_cpu)


def _stop_on_sigterm() -> None:
    """SIGTERM stops the emulator like Ctrl-C does."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def run_emulate(args: argparse.Namespace) -> int:
    """Run ``dipcontrol emulate``; return the exit code (0 when stopped)."""
    from dipcontrol.workflows.hil import emulator_server

    scenario = HilScenario.from_toml(args.config)
    realtime = _realtime(args, first_cpu=True)
    server = emulator_server(scenario, args.port, args.host, lockstep=True if args.lockstep else None)
    mode = (
        f"lock-step, {server.emulator.config.period * 1e3:g} ms per read" if server.lockstep else "real time"
    )
    got = realtime.apply() if realtime is not None else None  # before the line that says it is ready
    print(f"emulating udp://{args.host}:{server.transport.port} ({mode})", flush=True)
    if got is not None:
        print(f"real-time: {describe_realtime(got)}", flush=True)
    _stop_on_sigterm()
    try:
        server.serve(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.transport.close()
    s, em = server.stats, server.emulator
    for line in s.log[:20]:
        print(line, file=sys.stderr)
    print(
        f"stopped after {em.t:.3f} s of plant time: {s.received} frames received, {s.rejected} rejected, "
        f"{em.commands} commands applied, {em.watchdog_trips} watchdog trip(s); latest wake-up "
        f"{max(0.0, s.late_max) * 1e3:.2f} ms late, {s.late_steps} sub-steps caught up",
        flush=True,
    )
    return 0


def scenario_from_args(args: argparse.Namespace) -> HilScenario:
    """The scenario file (if any) with the flags applied on top."""
    base = HilScenario.from_toml(args.config)
    swingup = args.swingup or base.swingup is not None
    changes: dict[str, Any] = {}
    controller = controller_from_args(args)
    if controller is not None and swingup:
        raise ConfigError("a swing-up runs its own plan's TVLQR; drop --controller or --swingup ([swingup])")
    if controller is not None:
        changes["controller"] = controller
    if args.swingup and base.swingup is None:
        changes["swingup"] = {}
    loop = {k: getattr(args, k) for k in ("rate", "duration", "start") if getattr(args, k) is not None}
    if swingup and args.start is None and args.config is None:
        loop["start"] = "hanging"
    if loop:
        changes["hil"] = loop
    limits = {k: v for k, v in (("u_max", args.u_max), ("x_limit", args.x_limit)) if v is not None}
    if limits:
        if "u_max" in limits:
            limits["u_fault"] = None  # the default, 3 u_max, follows the new force limit
        changes["limits"] = limits
    if args.name:
        changes["name"] = args.name
    return HilScenario.from_toml(args.config, changes) if changes else base


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_hil_command(args: argparse.Namespace) -> int:
    """Run ``dipcontrol hil``; return the exit code: 0, or 128 + the signal (130 SIGINT, 143
    SIGTERM) when one came after arming (the folder is written). A signal before arming raises
    :class:`~dipcontrol.interrupts.Interrupted` (nothing armed, nothing written)."""
    from dipcontrol.workflows.hil import run_hil

    with SignalGuard() as guard:  # from the loading on: a signal aborts, nothing armed
        scenario = scenario_from_args(args)
        out = args.out or default_out_dir(scenario.name)
        result = run_hil(
            scenario,
            args.device,
            out,
            force=args.force,
            command=command_line(args),
            plots=not args.no_plots,
            interrupts=guard,
            notify=_say,
            realtime=_realtime(args, first_cpu=False),
        )
    m = result.metrics
    if args.json:
        print(dumps(m))
    else:
        print(summary(m, str(result.out_dir)))
    return 128 + guard.first if guard.first is not None else 0


def summary(m: dict[str, Any], out_dir: str) -> str:
    """The lines ``dipcontrol hil`` prints."""
    t = m["timing"]

    def ms(row: dict[str, Any]) -> str:
        if row["p50_ms"] is None:
            return "n/a"
        return f"p50 {row['p50_ms']:.3f}, p99 {row['p99_ms']:.3f}, max {row['max_ms']:.3f} ms"

    o = m["outcome"]
    rejected = ", ".join(f"{k} {v}" for k, v in m["rejected"].items()) or "none"
    return "\n".join(
        [
            f"status: {m['status']} ({m['message']}) at t = {m['t_event']:.3f} s",
            f"controller {m['controller']['name']}; control outcome {o['status']}",
            f"{t['steps']} steps{' (lock-step)' if t['lockstep'] else ''}: jitter {ms(t['jitter'])}; "
            f"latency {ms(t['latency'])}; compute {ms(t['compute'])}; {t['overruns']} overrun(s), "
            f"{t['skipped']} skipped",
            f"rejected frames: {rejected}",
            f"wrote {out_dir}",
        ]
    )
